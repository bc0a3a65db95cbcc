"""Subsurface transport in texture space: irradiance per texel in, exitance per texel out.

Pure numpy/torch (no Mitsuba). Every representation (the measured data, GenSSS and each
baseline) has a *fast* transport, what a renderer would do with it, and one generic *oracle*,
:func:`gather`, that reads rows of R' through ``reconstruct`` (or the data's values) and adds
them up one by one in float64. The tests show that each fast transport equals the oracle.

Conventions (those of :class:`gensss.ScatteringData`):

- ``E`` has shape (3, H, W): channel, texel row y, texel column x; texel i = y·W + x;
- the offset d = x_o − x_i runs over a k × k kernel in row-major (dy, dx) order, column
  D // 2 is d = 0;
- ``area`` (H, W) is the world area A of every texel (None: all 1).

Units. R'(x_i, d) is the fraction of the power entering texel x_i that leaves through texel
x_i + d. With the power entering texel i, Φ_i = E_i A_i, the exitance (power leaving per
unit area) is

.. math:: B_o = \\frac{1}{A_o} \\sum_{d} Φ_{o-d}\\, R'(o - d, d),

where the sum runs over the offsets whose x_i = o − d lies on the sample (light entering off
the sample is not known), and a texel of zero area has B = 0. Hence
Σ_o B_o A_o = Σ_i Φ_i Σ_d R'(i, d) ≤ Σ_i Φ_i · (largest albedo): energy is conserved.

Reciprocity. With the area-weighted inner product ⟨u, v⟩_A = Σ u v A, the adjoint of the
transport is :func:`scatter`, (T* F)_i = Σ_d R'(i, d) F_{i+d}:
⟨T E₁, E₂⟩_A = ⟨E₁, T* E₂⟩_A for every E₁, E₂. For reciprocal data (R(x_i, x_o) =
R(x_o, x_i)) and equal areas, T* = T.

Fast transports (each equals :func:`gather` to round-off; tests/render/test_transport.py):

- measured data: direct gather, the k² shifted multiply-adds as torch ``fold`` (col2im) per
  block of texel rows, on the data re-laid out offset-major once (cached, same size as the
  data); cost N·D;
- GenSSS (ranged transformations 14, 15): per channel, K FFT convolutions of Φ f_j with
  s h_j restricted to the offsets outside the range (there R' = s clip(Σ_j f_j h_j, 0, 1)
  is linear but for the clip), a direct sum over the offsets within the range through
  ``Transform.inverse``, and the clip's correction s (clip(T) − T), kept as a sparse
  matrix where at most ``SPARSE_FRACTION`` of the entries clip, else recomputed per call
  (an N·D·K pass).
  A channel whose range holds more than ``EVAL_FRACTION`` of the offsets, and every
  channel of a transformation without a range (IDs 1-13), is evaluated per entry (matmul,
  inverse, fold): there is no linear part to convolve;
- SVD: K FFT convolutions per channel; homogeneous: one;
- NMF/Peers et al.: one FFT convolution per used cluster l and term j,
  (Φ w_j [l(x_i) = l]) * (P_l h_j);
- SubEdit: R = p_{x_i}(|d|) p_{x_o}(|d|) is a product at every radius, so per distinct
  radius ρ of the kernel: p(ρ) at the exit times the ring sum of Φ p(ρ) (D shifted adds in
  all; the profiles are piecewise linear in *log* r-space, so a hat-basis expansion of
  P itself would not be exact);
- Tucker: the intensity from its terms, then the per-texel Legendre colour polynomial of the
  row-normalized intensity and the clamp at 0, per entry in torch, then fold: the
  normalization by the row maximum, the polynomial and the clamp have no convolution form.

What is computed once. Every fast transport keeps, per model and device, the work that does
not depend on the light (kept with the model, :func:`clear_cache` drops it; no transport
time includes it): the measured data's offset-major copy, GenSSS's kernel spectra, sparse
clip correction and values within the range, SVD's and the homogeneous model's spectra, NMF's
cluster maps and spectra, SubEdit's p(ρ) of every texel and ring. Where that work is the
whole N·D reconstruction (Tucker, GenSSS without a range or evaluated per entry) it is done
per call: keeping it would be the measured data's gather.

FFTs are zero-padded (no wrap-around, see ``_Conv``); the default working precision is
float64. Results of representations whose R' is non-negative are clamped at 0 (FFT round-off
next to texels that receive nothing is ~1e-16 of max B, of either sign).

Extending. A representation provides its own transport either as a method
``rep.transport(E, *, area, device, dtype)`` (called with checked float64 arrays; ``area``
may be None) or by :func:`register_transport` ``(cls, fn)``, ``fn(rep, E, area, device,
dtype)``. Without either, :func:`transport` falls back to :func:`gather`.
"""

from __future__ import annotations

import numbers
import warnings
import weakref
from typing import Any, Callable

import numpy as np
import torch

from ..data import ScatteringData, exit_index, offsets
from ..runtime import as_tensor

__all__ = ["transport", "gather", "scatter", "register_transport", "transport_method",
           "check_irradiance", "range_modes", "gensss_plan", "clip_work", "gensss_transport",
           "clear_cache"]

#: representation class -> (fast transport function, one-line description of the method).
_REGISTRY: dict[type, tuple[Callable, str]] = {}

_BLOCK_BYTES = 64 << 20   # bound on the float64 rows the oracle holds at once


# ---- checks --------------------------------------------------------------------------------
def _geometry(rep: Any, who: str) -> tuple[int, int, int]:
    try:
        W, H, k = int(rep.width), int(rep.height), int(rep.kernel)
    except (AttributeError, TypeError, ValueError):
        raise TypeError(f"{who}: rep must be a ScatteringData or a representation with width, "
                        f"height, kernel and reconstruct(); got {type(rep).__name__}") from None
    return W, H, k


def _as_float_array(x: Any, name: str, who: str) -> np.ndarray:
    if isinstance(x, torch.Tensor):
        x = x.detach().cpu().numpy()
    a = np.asarray(x)
    if a.dtype == np.bool_ or not (np.issubdtype(a.dtype, np.floating)
                                   or np.issubdtype(a.dtype, np.integer)):
        raise TypeError(f"{who}: {name} must be a real numeric array, got dtype {a.dtype}")
    return a.astype(np.float64, copy=False)


def check_irradiance(rep: Any, E: Any, area: Any = None, *, who: str = "transport"
                     ) -> tuple[np.ndarray, np.ndarray | None]:
    """Check ``E`` (3, H, W) and ``area`` (H, W) against the representation's sample.

    Returns float64 arrays (``area`` stays None when None). Errors name the argument: a wrong
    shape, NaN or Inf, a negative irradiance or area.
    """
    W, H, _ = _geometry(rep, who)
    e = _as_float_array(E, "E", who)
    if e.shape != (3, H, W):
        raise ValueError(f"{who}: E must have shape (3, H, W) = (3, {H}, {W}) (channel, texel "
                         f"row y, texel column x) for the {W}x{H} sample; got {e.shape}")
    if not np.isfinite(e).all():
        c, y, x = np.argwhere(~np.isfinite(e))[0]
        raise ValueError(f"{who}: E holds NaN or Inf (first at channel {c}, row {y}, column "
                         f"{x})")
    if e.size and e.min() < 0:
        c, y, x = np.argwhere(e < 0)[0]
        raise ValueError(f"{who}: E must be non-negative (irradiance); E[{c}, {y}, {x}] = "
                         f"{e[c, y, x]:.3g}")
    if area is None:
        return e, None
    a = _as_float_array(area, "area", who)
    if a.shape != (H, W):
        raise ValueError(f"{who}: area must have shape (H, W) = ({H}, {W}) (world area of "
                         f"each texel); got {a.shape}")
    if not np.isfinite(a).all():
        y, x = np.argwhere(~np.isfinite(a))[0]
        raise ValueError(f"{who}: area holds NaN or Inf (first at row {y}, column {x})")
    if a.size and a.min() < 0:
        y, x = np.argwhere(a < 0)[0]
        raise ValueError(f"{who}: area must be non-negative; area[{y}, {x}] = {a[y, x]:.3g}")
    return e, a


def _check_block(rows_per_block: Any, N: int, D: int, who: str) -> int:
    if rows_per_block is None:
        return int(max(1, min(N, _BLOCK_BYTES // (24 * D))))
    if (isinstance(rows_per_block, bool) or not isinstance(rows_per_block, numbers.Integral)
            or rows_per_block <= 0):
        raise ValueError(f"{who}: rows_per_block must be a positive integer, got "
                         f"{rows_per_block!r}")
    return int(rows_per_block)


def _rows(rep: Any, rows: np.ndarray) -> np.ndarray:
    """R' of the given incident rows, (3, n, D) float64, through the representation."""
    if isinstance(rep, ScatteringData):
        return np.asarray(rep.values[:, rows], dtype=np.float64)
    return np.asarray(rep.reconstruct(rows), dtype=np.float64)


def _divide_area(acc: np.ndarray, area: np.ndarray | None) -> np.ndarray:
    if area is None:
        return acc
    a = area[None]
    return np.divide(acc, a, out=np.zeros_like(acc), where=a > 0)


# ---- the oracle ----------------------------------------------------------------------------
def gather(rep: Any, E: Any, *, area: Any = None, rows_per_block: int | None = None,
           device: Any = None) -> np.ndarray:
    """Exitance by the definition, row by row through ``reconstruct``: the oracle.

    Parameters
    ----------
    rep : ScatteringData or representation
        Anything with ``width``, ``height``, ``kernel`` and ``reconstruct(rows)`` (the data's
        own values for a ScatteringData).
    E : array of shape (3, H, W)
        Irradiance per texel, non-negative.
    area : array of shape (H, W), optional
        World area of each texel; None means all 1.
    rows_per_block : int, optional
        Incident texels reconstructed at once (default: about 64 MB of float64 rows).
    device : torch device, optional
        Where the float64 accumulation runs (``reconstruct`` itself runs where the
        representation computes).

    Returns
    -------
    B : ndarray of shape (3, H, W), float64
        Exitance (power per unit area) of every texel.

    Notes
    -----
    For each block of incident texels i, the rows R'(i, ·) are reconstructed and every
    entry whose exit texel o = i + d lies on the sample is added, Φ_i R'(i, d), into o
    (``index_add_`` in float64); the sum is divided by A_o at the end (see the module).
    Cost N·D, memory one block.
    """
    e, a = check_irradiance(rep, E, area, who="gather")
    W, H, k = _geometry(rep, "gather")
    N, D = W * H, k * k
    step = _check_block(rows_per_block, N, D, "gather")
    phi = (e * a[None]).reshape(3, N) if a is not None else e.reshape(3, N)
    dev = torch.device(device) if device is not None else torch.device("cpu")
    acc = torch.zeros((3, N), dtype=torch.float64, device=dev)
    phit = torch.as_tensor(phi, device=dev)
    for s in range(0, N, step):
        rows = np.arange(s, min(N, s + step))
        R = torch.as_tensor(_rows(rep, rows), device=dev)               # (3, n, D)
        o, ok = exit_index(W, H, k, rows)
        okt = torch.as_tensor(ok, device=dev)
        contrib = (phit[:, rows, None] * R)[:, okt]                     # (3, n_valid)
        acc.index_add_(1, torch.as_tensor(o[ok], device=dev), contrib)
    return _divide_area(acc.cpu().numpy().reshape(3, H, W), a)


def scatter(rep: Any, F: Any, *, area: Any = None, rows_per_block: int | None = None,
            device: Any = None) -> np.ndarray:
    """The adjoint of the transport (oracle, through ``reconstruct``).

    Parameters
    ----------
    rep, area, rows_per_block, device
        As in :func:`gather`.
    F : array of shape (3, H, W)
        A non-negative field on the exit texels (e.g. an importance).

    Returns
    -------
    S : ndarray of shape (3, H, W), float64
        S_i = Σ_d R'(i, d) F_{i+d}, over the offsets whose exit texel lies on the sample.

    Notes
    -----
    With ⟨u, v⟩_A = Σ u v A, ⟨gather(E), F⟩_A = ⟨E, scatter(F)⟩_A for all E, F (the area
    cancels: Σ_o A_o B_o F_o = Σ_i Σ_o E_i A_i R(i, o) F_o). For reciprocal data and equal
    areas scatter and gather are the same operator.
    """
    f, a = check_irradiance(rep, F, area, who="scatter")
    W, H, k = _geometry(rep, "scatter")
    N, D = W * H, k * k
    step = _check_block(rows_per_block, N, D, "scatter")
    dev = torch.device(device) if device is not None else torch.device("cpu")
    ft = torch.as_tensor(f.reshape(3, N), device=dev)
    out = torch.zeros((3, N), dtype=torch.float64, device=dev)
    for s in range(0, N, step):
        rows = np.arange(s, min(N, s + step))
        R = torch.as_tensor(_rows(rep, rows), device=dev)
        o, ok = exit_index(W, H, k, rows)
        Fo = ft[:, torch.as_tensor(o, device=dev)] * torch.as_tensor(ok, device=dev)
        out[:, s:s + len(rows)] = (R * Fo).sum(dim=2)
    return out.cpu().numpy().reshape(3, H, W)


# ---- dispatch ------------------------------------------------------------------------------
def register_transport(cls: type, fn: Callable, method: str = "") -> None:
    """Register ``fn(rep, E, area, device, dtype) -> (3, H, W)`` as the fast transport of
    instances of ``cls`` (and its subclasses); ``method`` says in a line how it works."""
    if not isinstance(cls, type) or not callable(fn):
        raise TypeError("register_transport(cls, fn): cls must be a class and fn callable")
    _REGISTRY[cls] = (fn, method or getattr(fn, "__doc__", "") or fn.__name__)


def _lookup(rep: Any) -> tuple[Callable, str] | None:
    for c in type(rep).__mro__:
        if c in _REGISTRY:
            return _REGISTRY[c]
    return None


def transport_method(rep: Any) -> str:
    """One line naming the transport :func:`transport` uses for ``rep``."""
    own = getattr(rep, "transport", None)
    if callable(own):
        return f"{type(rep).__name__}.transport (the representation's own)"
    hit = _lookup(rep)
    if hit is not None:  # the description's first paragraph (a docstring wraps it)
        return " ".join(hit[1].strip().split("\n\n")[0].split())
    return "generic gather through reconstruct (no fast transport registered)"


def _torch_dtype(dtype: Any) -> torch.dtype:
    if dtype is None:
        return torch.float64
    if isinstance(dtype, torch.dtype):
        t = dtype
    else:
        try:
            t = {np.dtype(np.float32): torch.float32,
                 np.dtype(np.float64): torch.float64}[np.dtype(dtype)]
        except (KeyError, TypeError):
            t = None
    if t not in (torch.float32, torch.float64):
        raise ValueError(f"transport: dtype must be float32 or float64, got {dtype!r}")
    return t


def transport(rep: Any, E: Any, *, area: Any = None, device: Any = None,
              dtype: Any = None) -> np.ndarray:
    """Exitance B from irradiance E by the representation's fast transport.

    Parameters
    ----------
    rep : ScatteringData or representation
        The measured data (direct gather: the reference), a GenSSSModel or a baseline; any
        other representation through its ``transport`` method, :func:`register_transport`,
        or else :func:`gather`.
    E : array of shape (3, H, W)
        Irradiance per texel, non-negative and finite.
    area : array of shape (H, W), optional
        World area of each texel; None means all 1.
    device : torch device, optional
        Where torch computes (default CPU).
    dtype : {None, float32, float64}
        Working precision of the convolutions and sums (default float64; float32 is about
        twice as fast and agrees with the oracle to ~1e-5 relative). Where a float32
        exitance stays below :data:`FLOAT32_FLOOR` under a positive irradiance, it is
        computed again in float64: there float32's products leave its normal range (data of
        1e-45 gave zeros, of 1e-40 errors of 3e-4).

    Returns
    -------
    B : ndarray of shape (3, H, W), float64
        Exitance per texel; see the module for the units.
    """
    e, a = check_irradiance(rep, E, area, who="transport")
    tdt = _torch_dtype(dtype)
    own = getattr(rep, "transport", None)
    if callable(own):
        B = own(e, area=a, device=device, dtype=tdt)
    else:
        hit = _lookup(rep)
        if hit is None:
            return gather(rep, e, area=a, device=device)
        B = hit[0](rep, e, a, device, tdt)
    B = B.detach().cpu().numpy() if isinstance(B, torch.Tensor) else np.asarray(B)
    W, H, _ = _geometry(rep, "transport")
    if B.shape != (3, H, W):
        raise RuntimeError(f"transport of {type(rep).__name__} returned shape {B.shape}, not "
                           f"(3, {H}, {W})")
    if tdt == torch.float32 and not float(np.max(B, initial=0.0)) >= FLOAT32_FLOOR and (
            float(np.max(e, initial=0.0)) > 0):
        return transport(rep, E, area=area, device=device, dtype=np.float64)
    return B.astype(np.float64, copy=False)


#: The smallest largest-exitance a float32 transport is trusted with: the products it sums
#: reach ~1e8 below the largest (a profile's tail), and float32's normal range ends at 1.2e-38.
FLOAT32_FLOOR = 1e-30


# ---- shared torch kernels ------------------------------------------------------------------
def _phi(e: np.ndarray, a: np.ndarray | None, device: Any, dt: torch.dtype) -> torch.Tensor:
    p = e * a[None] if a is not None else e
    return as_tensor(p, device=device, dtype=dt)


def _finish(acc: torch.Tensor, a: np.ndarray | None, *, nonneg: bool = False) -> np.ndarray:
    """Divide by the exit area (B = 0 where A = 0). ``nonneg``: the representation's R' is
    >= 0 everywhere, so a negative sum is FFT round-off (~1e-16 of max B, next to texels
    that receive nothing) and is set to 0."""
    B = acc.to(torch.float64).cpu().numpy()
    if nonneg:
        np.maximum(B, 0.0, out=B)
    return _divide_area(B, a)


def _fold_rows(W: int, H: int, k: int, phi: torch.Tensor,
               rows_fn: Callable[[int, int], torch.Tensor], *, fresh: bool = False
               ) -> torch.Tensor:
    """Σ_d Φ_{o-d} R'(o-d, d) for R' given per block of texel rows by ``rows_fn(y0, y1)`` in
    offset-major layout, (C, D, (y1 - y0)·W) tensors (C = phi.shape[0] channels): the k²
    shifted multiply-adds as one col2im (torch fold) per block. Returns the (C, H, W) sum
    (not yet divided by the area). ``fresh``: ``rows_fn`` returns new tensors, which are
    then scaled in place (one pass and one allocation less per block).

    Offset-major, because fold wants each offset's values over the texels contiguous: the
    data's own (texel-major) layout would need a transposing copy per block, which was 4x a
    plain copy here (measured)."""
    r, D = k // 2, k * k
    dt, C = phi.dtype, phi.shape[0]
    acc = torch.zeros((C, H + 2 * r, W + 2 * r), dtype=dt, device=phi.device)
    # image rows per block: bound the (C, D, rows*W) column block to ~32 MB
    ny = int(max(1, min(H, (32 << 20) // (C * D * W * (4 if dt == torch.float32 else 8)))))
    for y0 in range(0, H, ny):
        y1 = min(H, y0 + ny)
        blk = rows_fn(y0, y1)
        w = phi[:, None, y0:y1].reshape(C, 1, -1)
        cols = blk.mul_(w) if fresh and blk.dtype == dt else blk.to(dt) * w    # (C, D, n)
        # fold: the patch of incident texel (y, x) covers canvas rows y..y+k-1, i.e. image
        # rows y - r .. y + r, in (dy, dx) row-major order: exactly the offsets of R'.
        out = torch.nn.functional.fold(cols.reshape(1, C * D, -1),
                                       output_size=(y1 - y0 + 2 * r, W + 2 * r), kernel_size=k)
        acc[:, y0:y1 + 2 * r] += out[0]
    return acc[:, r:r + H, r:r + W]


def _offset_major(data: ScatteringData, device: Any) -> torch.Tensor:
    """The data re-laid out as (3, D, N) in their own dtype: what a renderer does once when it
    loads measured data (same size as the data)."""
    N, D = data.n_texels, data.n_offsets
    out = torch.empty((3, D, N), dtype=as_tensor(np.asarray(data.values[:, :1, :1])).dtype,
                      device=device)
    step = int(max(1, (16 << 20) // (3 * D * data.values.itemsize)))
    for s in range(0, N, step):
        out[:, :, s:s + step] = as_tensor(np.asarray(data.values[:, s:s + step]),
                                          device=device).transpose(1, 2)
    return out


def _measured(data: ScatteringData, e: np.ndarray, a: np.ndarray | None, device: Any,
              dt: torch.dtype) -> np.ndarray:
    """direct gather: k² shifted multiply-adds of Φᵢ·R'(i, d), as one col2im (torch fold)
    per block of texel rows, on the data re-laid out offset-major once"""
    W, H, k = data.width, data.height, data.kernel
    v = data.values
    # The data are read-only to gensss: the key is the array's identity, not its contents
    # (summing 1.4 GB on every call would cost more than the transport).
    key = ("measured", str(device), id(v), v.shape, str(v.dtype))
    Rom = _cached(data, key, lambda: _offset_major(data, device))
    phi = _phi(e, a, device, dt)
    return _finish(_fold_rows(W, H, k, phi, lambda y0, y1: Rom[:, :, y0 * W:y1 * W]), a)


# ---- caches of what a renderer precomputes once per representation -------------------------
_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _fingerprint(*arrays: Any) -> tuple:
    """Cheap identity of the arrays a cached precomputation was built from (a changed array,
    in place or replaced, gives a different key)."""
    out = []
    for x in arrays:
        x = np.asarray(x)
        out.append((id(x), x.shape, str(x.dtype), float(np.add.reduce(x, axis=None)),
                    x.tobytes()[:64]))
    return tuple(out)


def _cached(rep: Any, key: tuple, build: Callable[[], Any]) -> Any:
    try:
        store = _CACHE.setdefault(rep, {})
    except TypeError:           # not weak-referenceable: nothing is kept
        return build()
    if key not in store:
        if len(store) > 8:
            store.clear()
        store[key] = build()
    return store[key]


def clear_cache() -> None:
    """Drop every cached kernel spectrum and clip correction (they are rebuilt on use)."""
    _CACHE.clear()


# ---- FFT convolution -----------------------------------------------------------------------
def _good_size(n: int) -> int:
    """The smallest m >= n whose prime factors are 2, 3, 5, 7 (fast FFT sizes)."""
    m = max(1, int(n))
    while True:
        x = m
        for p in (2, 3, 5, 7):
            while x % p == 0:
                x //= p
        if x == 1:
            return m
        m += 1


class _Conv:
    """Linear (zero-padded, never wrapping) convolution of (H, W) images with k x k kernels
    whose centre is d = 0: out_o = Σ_d X_{o-d} K_d, by rfft2.

    The canvas is (Hp, Wp) with Hp >= max(H + k//2, k): the full linear convolution has
    length H + k - 1, and of it only the indices r .. r + H - 1 are kept; the circular
    result there equals the linear one as long as the tail that wraps, indices >= Hp,
    stays below r, i.e. Hp >= H + r (and the kernel must fit, Hp >= k).
    """

    CHUNK = 2  # terms transformed at once (see __call__)

    def __init__(self, H: int, W: int, k: int) -> None:
        self.H, self.W, self.r = H, W, k // 2
        self.s = (_good_size(max(H + self.r, k)), _good_size(max(W + self.r, k)))

    def spectrum(self, kern: torch.Tensor) -> torch.Tensor:
        """(..., k, k) kernels -> (..., Hp, Wp // 2 + 1) spectra."""
        return torch.fft.rfft2(kern, s=self.s)

    def __call__(self, X: torch.Tensor, Kf: torch.Tensor, sum_dims: tuple[int, ...]
                 ) -> torch.Tensor:
        """Σ over ``sum_dims`` of X * K; X (..., H, W), Kf broadcastable spectra.

        A sum over the terms (dim 1) is taken ``CHUNK`` terms at a time into one spectrum:
        the memory a call allocates then stays the same whatever the number of terms, and
        its time grows linearly with them (one batched transform of all K terms allocated
        a new buffer per call, whose page faults made the time jump with K)."""
        if sum_dims == (1,) and X.shape[1] > self.CHUNK and Kf.dim() == X.dim():
            Y = None
            for i in range(0, X.shape[1], self.CHUNK):
                j = slice(i, i + self.CHUNK)
                part = (torch.fft.rfft2(X[:, j], s=self.s) * Kf[:, j]).sum(dim=1)
                Y = part if Y is None else Y.add_(part)
        else:
            Y = torch.fft.rfft2(X, s=self.s) * Kf
            Y = Y.sum(dim=sum_dims) if sum_dims else Y
        y = torch.fft.irfft2(Y, s=self.s)
        return y[..., self.r:self.r + self.H, self.r:self.r + self.W].contiguous()


def _kernels(h: np.ndarray | torch.Tensor, k: int) -> torch.Tensor:
    """(..., D) offset-indexed values -> (..., k, k) kernels (row-major (dy, dx) = image)."""
    h = torch.as_tensor(h)
    return h.reshape(h.shape[:-1] + (k, k))


def _direct(phi: torch.Tensor, R: torch.Tensor, offs: np.ndarray) -> torch.Tensor:
    """Σ over a few offsets of Φ_{o-d} R(o-d, d): phi (H, W), R (N, n) for the offsets
    ``offs`` (n, 2); one fold over the smallest box holding them."""
    H, W = phi.shape
    if len(offs) == 0:
        return torch.zeros((H, W), dtype=phi.dtype, device=phi.device)
    q = int(np.abs(offs).max())
    kk = 2 * q + 1
    pos = torch.as_tensor((offs[:, 0] + q) * kk + offs[:, 1] + q, device=phi.device)
    cols = torch.zeros((kk * kk, H * W), dtype=phi.dtype, device=phi.device)
    cols[pos] = (R.to(phi.dtype) * phi.reshape(-1, 1)).T
    out = torch.nn.functional.fold(cols[None], output_size=(H + 2 * q, W + 2 * q),
                                   kernel_size=kk)
    return out[0, 0, q:q + H, q:q + W]


def _clip_matrix(src: torch.Tensor, dst: torch.Tensor, val: torch.Tensor, n: int,
                 device: Any) -> torch.Tensor:
    """The (entry i, exit o, value v) triples of a sparse correction as an n × n CSR matrix,
    row o, column i, int32 indices (8 or 12 bytes an entry): applying it is one
    matrix-vector product, parallel over the exits and without atomics. Measured on the
    paper-scale chessboard 4x4 fit at K = 5 (14 M entries in a channel, float32, 2
    threads): 0.020 s against 0.126 s for a scatter-add (``index_add_``) of the triples."""
    order = torch.argsort(dst, stable=True)
    crow = torch.zeros(n + 1, dtype=torch.int64)
    crow[1:] = torch.bincount(dst.to(torch.int64), minlength=n).cumsum(0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # "sparse CSR support is in beta"
        return torch.sparse_csr_tensor(crow.to(torch.int32), src[order].to(torch.int32),
                                       val[order], size=(n, n),
                                       check_invariants=False).to(device)


# ---- GenSSS ---------------------------------------------------------------------------------
def _gensss_inside(m: Any) -> list[np.ndarray]:
    """Per channel, the offset indices where the ranged transformation applies (|d| <= range),
    decided as ``Transform.inverse`` decides it (in the dtype of the model's factors); none
    where the genes make it the identity (``Transform.is_identity``: inside the range the
    inverse is then s·clip(T, 0, 1), as outside, equal to round-off)."""
    from ..data import radius

    r = torch.as_tensor(radius(m.kernel), dtype=torch.as_tensor(m.F[:0]).dtype)
    out = []
    for c in range(3):
        if m.transform.is_identity(m.genes[c]):
            out.append(np.zeros(0, dtype=np.int64))
            continue
        g = torch.as_tensor(np.asarray(m.genes[c], dtype=np.float64)[-1]).to(r.dtype)
        out.append(np.flatnonzero((r <= g).numpy()))
    return out


#: A channel whose range holds more than this fraction of the offsets is evaluated in
#: full (matmul, inverse transformation, direct gather): the direct sum over the range
#: would cost as much, and the FFT and the clip correction would be wasted.
EVAL_FRACTION = 0.25
#: Keep the clip correction of a channel as a sparse matrix (:func:`_clip_matrix`,
#: precomputed once per model, 8 bytes an entry in float32) only up to this fraction of
#: N·D, so it never outweighs a float32 channel of the measured data; above it the
#: correction is recomputed per call (an N·D·K pass). On the paper-scale chessboard 4x4
#: fit 12 % (K = 5) to 47 % (K = 10) of a channel's entries clip.
SPARSE_FRACTION = 0.5


def _clip_correction(Tm: torch.Tensor, normalized: bool, s: float) -> torch.Tensor:
    """s (clip(T, 0[, 1]) - T): what reconstruct's clip adds to the linear s T."""
    clipped = torch.clamp(Tm, min=0.0)
    if normalized:
        clipped = torch.clamp(clipped, max=1.0)
    return (clipped - Tm) * float(s)


def range_modes(m: Any) -> list[dict]:
    """Per channel of a ranged GenSSS model, how the transport treats its range, before any
    clip work (cheap: no product of the factors): ``n_inside``, the offsets within the
    range, and ``mode``, "eval" where they are more than :data:`EVAL_FRACTION` of the
    kernel (the model is then evaluated at every (x_i, d), dearer than the measured data's
    gather), else "fft" (K FFT convolutions plus the direct sum over the range)."""
    return _modes(_gensss_inside(m), m.kernel * m.kernel)


def _modes(inside: list[np.ndarray], D: int) -> list[dict]:
    return [{"mode": "eval" if len(i) > EVAL_FRACTION * D else "fft", "n_inside": len(i)}
            for i in inside]


def _gensss_prepare(m: Any, device: Any, dt: torch.dtype, clip: bool = True) -> dict:
    """What a renderer computes once per GenSSS model: per channel the mode ("fft" or
    "eval"), the offsets within the range, kernel spectra of the linear part, and the sparse
    correction where ``reconstruct`` clips."""
    W, H, k = m.width, m.height, m.kernel
    N, D, K = W * H, k * k, m.K
    t = m.transform
    inside = _gensss_inside(m)
    mode = [r["mode"] for r in _modes(inside, D)]
    fft = [c for c in range(3) if mode[c] == "fft"]
    conv = _Conv(H, W, k)
    scale = np.where(np.asarray(m.scale) > 0, np.asarray(m.scale), 1.0) \
        if t.normalized else np.ones(3)
    Hout = np.array(m.H, dtype=np.float64)                               # (3, K, D)
    for c in range(3):
        Hout[c][:, inside[c]] = 0.0
        Hout[c] *= scale[c]
    Kf = conv.spectrum(_kernels(torch.as_tensor(Hout[fft], dtype=dt, device=device), k)) \
        if fft else None
    # Outside the range reconstruct returns s * clip(T, 0, 1) (clip(T, 0) without the
    # normalization), not s * T: the difference is non-zero where a factorized value
    # leaves [0, 1]. Where at most SPARSE_FRACTION of N·D clip they are kept as a sparse
    # matrix (_clip_matrix), one matrix-vector product a call; else ("fft+clip" mode) the
    # correction is recomputed per call, block by block (an N·D·K pass).
    Ft = torch.as_tensor(np.asarray(m.F))
    Ht = torch.as_tensor(np.asarray(m.H))
    step = int(max(1, min(N, (32 << 20) // (8 * D))))
    budget = int(SPARSE_FRACTION * N * D)
    sparse = {}
    for c in (fft if clip else []):
        out_mask = np.ones(D, dtype=bool)
        out_mask[inside[c]] = False
        srcs, dsts, vals, n_nz = [], [], [], 0
        for s0 in range(0, N, step):
            rows = np.arange(s0, min(N, s0 + step))
            corr = _clip_correction(Ft[c][:, rows].T @ Ht[c], t.normalized, scale[c])
            o, ok = exit_index(W, H, k, rows)
            sel = torch.as_tensor(ok & out_mask[None]) & (corr != 0)
            ii, jj = torch.nonzero(sel, as_tuple=True)
            n_nz += len(ii)
            if n_nz > budget:
                break
            srcs.append(torch.as_tensor(rows, dtype=torch.int32)[ii])
            dsts.append(torch.as_tensor(o)[ii, jj].to(torch.int32))
            vals.append(corr[ii, jj].to(dt))
            del corr, sel, ii, jj
        if n_nz > budget:
            mode[c] = "fft+clip"
            continue
        sparse[c] = _clip_matrix(torch.cat(srcs), torch.cat(dsts), torch.cat(vals), N,
                                 device)
        del srcs, dsts, vals
    F4 = torch.as_tensor(np.asarray(m.F), dtype=dt, device=device).reshape(3, K, H, W)
    # R' at the offsets within the range (N x n_in a channel): the model's values there,
    # whatever the light
    from ..data import radius

    rad = radius(k)
    Rin = {}
    for c in range(3):
        idx = inside[c]
        if mode[c] != "eval" and len(idx):
            Tin = Ft[c].T.to(device) @ Ht[c][:, idx].to(device)                # (N, n_in)
            Rin[c] = t.inverse(Tin, m.genes[c], radius=rad[idx], scale=m.scale[c])
    return {"conv": conv, "Kf": Kf, "inside": inside, "mode": mode, "fft": fft,
            "offs": offsets(k), "sparse": sparse, "F": F4[fft], "scale": scale, "Rin": Rin}


def gensss_plan(m: Any, *, device: Any = None, dtype: Any = None) -> list[dict]:
    """Per channel, how :func:`transport` computes a GenSSS model: ``mode`` ("fft": K FFT
    convolutions + direct sum over the range + clip correction; "eval": the model evaluated
    per texel; "eval-all": a transformation without an identity region), ``n_inside``
    (offsets within the range) and ``n_clip`` (entries of the sparse clip correction; None
    where it is recomputed per call, mode "fft+clip"). The precomputation is the one
    :func:`transport` keeps for the same ``device`` and ``dtype``: after a call, free."""
    if not m.transform.ranged:
        return [{"mode": "eval-all", "n_inside": m.n_offsets, "n_clip": 0}] * 3
    p = _prepared(m, device, _torch_dtype(dtype), True)
    return [{"mode": p["mode"][c], "n_inside": len(p["inside"][c]),
             "n_clip": int(p["sparse"][c].values().numel()) if c in p["sparse"] else
             (0 if p["mode"][c] == "eval" else None)}
            for c in range(3)]


def clip_work(m: Any, *, device: Any = None, dtype: Any = None) -> tuple[int, int]:
    """The exact transport's work beyond its K convolutions, from :func:`gensss_plan`: the
    entries of the sparse clip correction over the three channels, and the number of
    channels whose correction is recomputed per call instead (an N·D·K pass each)."""
    plan = gensss_plan(m, device=device, dtype=dtype)
    return (sum(c["n_clip"] or 0 for c in plan), sum(c["n_clip"] is None for c in plan))


def gensss_transport(m: Any, E: Any, *, area: Any = None, device: Any = None,
                     dtype: Any = None, clip: bool = True) -> np.ndarray:
    """:func:`transport` of a GenSSS model, with the choice to leave out the clip.

    ``clip=True`` (what :func:`transport` does) equals ``reconstruct`` exactly.
    ``clip=False`` treats R' outside the range as the linear s·Σ_j f_j h_j, negative values
    and values above the channel maximum included, which is what a renderer built on the
    paper's description would do: K FFT convolutions and no per-entry pass. Its result
    differs from the model's reconstruction by Σ_d Φ_{o-d} s (clip(T) - T); the bench
    prints how much.
    """
    e, a = check_irradiance(m, E, area, who="gensss_transport")
    return _gensss(m, e, a, device, _torch_dtype(dtype), clip=bool(clip))


def _prepared(m: Any, device: Any, dt: torch.dtype, clip: bool) -> dict:
    """:func:`_gensss_prepare`, kept with the model while its arrays are unchanged."""
    t = m.transform
    key = ("gensss", str(device), dt, _fingerprint(m.F, m.H, m.genes, m.scale), t.id,
           t.reading, clip)
    return _cached(m, key, lambda: _gensss_prepare(m, device, dt, clip))


def _gensss(m: Any, e: np.ndarray, a: np.ndarray | None, device: Any, dt: torch.dtype,
            clip: bool = True) -> np.ndarray:
    """GenSSS: K FFT convolutions where the transformation is the identity, a direct sum over
    the offsets within its range, a correction where reconstruct clips (sparse, or
    recomputed per call where many entries clip); a channel whose range covers most of the
    kernel: the model evaluated per texel"""
    t = m.transform
    if not t.ranged:
        return _gensss_eval(m, e, a, device, dt)
    p = _prepared(m, device, dt, clip)
    phi = _phi(e, a, device, dt)                                           # (3, H, W)
    acc = torch.zeros_like(phi)
    fft = p["fft"]
    if fft:
        acc[fft] = p["conv"](phi[fft, None] * p["F"], p["Kf"], (1,))
    for c in range(3):
        if p["mode"][c] == "eval":
            acc[c] = _fold_rows(m.width, m.height, m.kernel, phi[c:c + 1],
                                _eval_rows_gensss(m, device, [c]), fresh=True)[0]
            continue
        idx = p["inside"][c]
        if c in p["Rin"]:
            acc[c] += _direct(phi[c], p["Rin"][c], p["offs"][idx])
        if not clip:
            continue
        if c in p["sparse"]:
            acc[c] += (p["sparse"][c] @ phi[c].reshape(-1, 1)).reshape(phi.shape[1:])
        else:
            acc[c] += _fold_rows(m.width, m.height, m.kernel, phi[c:c + 1] * p["scale"][c],
                                 _clip_rows(m, device, c, idx), fresh=True)[0]
    return _finish(acc, a, nonneg=clip)


def _clip_rows(m: Any, device: Any, c: int, inside: np.ndarray
               ) -> Callable[[int, int], torch.Tensor]:
    """Offset-major blocks of clip(T) - T of channel c outside the range, without the
    channel scale s (the caller folds it into Φ); entries whose exit leaves the sample fall
    into fold's margin and are dropped there."""
    Ft = torch.as_tensor(np.asarray(m.F[c]), device=device)
    Ht = torch.as_tensor(np.asarray(m.H[c]), device=device)
    ins = torch.as_tensor(inside, device=device)
    W, normalized = m.width, m.transform.normalized

    def rows(y0: int, y1: int) -> torch.Tensor:
        Tm = Ht.T @ Ft[:, y0 * W:y1 * W]
        corr = torch.clamp(Tm, 0.0, 1.0) if normalized else torch.clamp(Tm, min=0.0)
        corr.sub_(Tm)
        corr[ins] = 0.0
        return corr[None]
    return rows


def _eval_rows_gensss(m: Any, device: Any, channels: list[int] | None = None
                      ) -> Callable[[int, int], torch.Tensor]:
    from ..data import radius

    rad = radius(m.kernel)
    Ft = torch.as_tensor(np.asarray(m.F), device=device)
    Ht = torch.as_tensor(np.asarray(m.H), device=device)
    W = m.width
    chans = list(range(3)) if channels is None else channels

    def rows(y0: int, y1: int) -> torch.Tensor:          # (C, D, n), offset-major
        sl = slice(y0 * W, y1 * W)
        out = []
        for c in chans:
            Tm = Ht[c].T @ Ft[c][:, sl]
            # Transform.inverse reads the radius along the last axis: broadcast it over n
            rr = torch.as_tensor(rad, dtype=Tm.dtype)[:, None].expand(Tm.shape)
            out.append(m.transform.inverse(Tm, m.genes[c], radius=rr, scale=m.scale[c]))
        return out[0][None] if len(out) == 1 else torch.stack(out)
    return rows


def _gensss_eval(m: Any, e: np.ndarray, a: np.ndarray | None, device: Any, dt: torch.dtype
                 ) -> np.ndarray:
    """GenSSS with a transformation that applies at every offset (IDs 1-13: no linear part):
    the model evaluated per block of rows in torch, then the direct gather"""
    phi = _phi(e, a, device, dt)
    return _finish(_fold_rows(m.width, m.height, m.kernel, phi, _eval_rows_gensss(m, device)),
                   a)


# ---- baselines -----------------------------------------------------------------------------
def _svd(m: Any, e: np.ndarray, a: np.ndarray | None, device: Any, dt: torch.dtype
         ) -> np.ndarray:
    """SVD: K FFT convolutions per channel, (Φ f_j) * h_j summed over j (no transformation,
    so R' = Σ_j f_j h_j is linear everywhere)"""
    W, H, k = m.width, m.height, m.kernel

    def build() -> dict:
        conv = _Conv(H, W, k)
        return {"conv": conv,
                "Kf": conv.spectrum(_kernels(torch.as_tensor(m.H, dtype=dt, device=device), k)),
                "F": torch.as_tensor(m.F, dtype=dt, device=device).reshape(3, m.K, H, W)}

    p = _cached(m, ("svd", str(device), dt, _fingerprint(m.F, m.H)), build)
    phi = _phi(e, a, device, dt)
    return _finish(p["conv"](phi[:, None] * p["F"], p["Kf"], (1,)), a)


def _homogeneous(m: Any, e: np.ndarray, a: np.ndarray | None, device: Any, dt: torch.dtype
                 ) -> np.ndarray:
    """homogeneous: one FFT convolution per channel with the profile g(d)"""
    W, H, k = m.width, m.height, m.kernel

    def build() -> dict:
        conv = _Conv(H, W, k)
        return {"conv": conv,
                "Kf": conv.spectrum(_kernels(torch.as_tensor(m.g, dtype=dt, device=device), k))}

    p = _cached(m, ("homogeneous", str(device), dt, _fingerprint(m.g)), build)
    phi = _phi(e, a, device, dt)
    return _finish(p["conv"](phi, p["Kf"], ()), a, nonneg=bool(np.min(m.g) >= 0))


def _nmf(m: Any, e: np.ndarray, a: np.ndarray | None, device: Any, dt: torch.dtype
         ) -> np.ndarray:
    """NMF/Peers et al.: per cluster l and term j one FFT convolution,
    (Φ w_j [label = l]) * (P_l h_j), summed over l and j"""
    W, H, k = m.width, m.height, m.kernel
    used = np.unique(m.labels)                # clusters no texel belongs to cost nothing

    def build() -> dict:
        conv = _Conv(H, W, k)
        P = torch.as_tensor(m.profiles[used], dtype=dt, device=device)          # (C, 3, D)
        Hh = torch.as_tensor(m.H, dtype=dt, device=device)                       # (3, r, D)
        kern = P.transpose(0, 1)[:, :, None, :] * Hh[:, None, :, :]              # (3, C, r, D)
        lab = torch.as_tensor(m.labels, device=device)
        onehot = (lab[None, :] == torch.as_tensor(used, device=device)[:, None]).to(dt)
        Wt = torch.as_tensor(m.W, dtype=dt, device=device)                       # (3, N, r)
        X = onehot[None, :, None, :] * Wt.transpose(1, 2)[:, None, :, :]         # (3, C, r, N)
        return {"conv": conv, "Kf": conv.spectrum(_kernels(kern, k)),
                "X": X.reshape(3, len(used), m.rank, H, W)}

    p = _cached(m, ("nmf", str(device), dt, _fingerprint(m.profiles, m.labels, m.W, m.H)),
                build)
    phi = _phi(e, a, device, dt)
    return _finish(p["conv"](phi[:, None, None] * p["X"], p["Kf"], (1, 2)), a, nonneg=True)


def _subedit(m: Any, e: np.ndarray, a: np.ndarray | None, device: Any, dt: torch.dtype
             ) -> np.ndarray:
    """SubEdit: per distinct radius ρ of the kernel, p(ρ) = exp(log-profile at ρ) at the
    entry times the ring sum of Φ p(ρ) at the exit: R = p_{x_i}(ρ) p_{x_o}(ρ) is a product,
    so each ring costs one map and its shifted adds (D shifted adds in all)"""
    W, H, k = m.width, m.height, m.kernel
    r = k // 2
    d = offsets(k)
    key2 = d[:, 0] ** 2 + d[:, 1] ** 2                   # exact ring label |d|^2
    rings, first = np.unique(key2, return_index=True)

    def build() -> torch.Tensor:  # p(rho) of every texel and ring: the model's, not the light's
        # log-profile of each channel at each ring's radius; the channels may have different
        # sample counts S_c (logp[c, :, :S_c] with that channel's hat basis)
        L = torch.stack([torch.as_tensor(m.logp[c, :, :S], device=device) @ torch.as_tensor(
            hat[first].T, device=device)
            for c, (S, hat) in enumerate(zip(m._S, m._phi, strict=True))])  # (3, N, rings)
        return torch.exp(L).to(dt).permute(2, 0, 1).reshape(len(rings), 3, H, W)

    P = _cached(m, ("subedit", str(device), dt, _fingerprint(m.logp)), build)
    phi = _phi(e, a, device, dt)
    acc = torch.zeros((3, H, W), dtype=dt, device=phi.device)
    pad = torch.zeros((3, H + 2 * r, W + 2 * r), dtype=dt, device=phi.device)
    for q, ring in enumerate(rings):
        p = P[q]
        pad[:, r:r + H, r:r + W] = phi * p
        ring_sum = torch.zeros((3, H, W), dtype=dt, device=phi.device)
        for dy, dx in d[key2 == ring]:
            # B_o gathers U_{o-d}: canvas index o - d + r
            ring_sum += pad[:, r - dy:r - dy + H, r - dx:r - dx + W]
        acc += p * ring_sum
    return _finish(acc, a)


def _tucker(m: Any, e: np.ndarray, a: np.ndarray | None, device: Any, dt: torch.dtype
            ) -> np.ndarray:
    """Tucker: the model evaluated per block of rows in torch (Tucker terms for the
    intensity, then the per-texel Legendre colour polynomial of the row-normalized
    intensity and the clamp at 0, which have no convolution form), then the direct gather"""
    W, H, k = m.width, m.height, m.kernel
    A0 = torch.as_tensor(m.factors[0], device=device)                            # (N, r0)
    core = torch.as_tensor(m.core, device=device)
    G = torch.einsum("pqr,jq,lr->pjl", core, torch.as_tensor(m.factors[1], device=device),
                     torch.as_tensor(m.factors[2], device=device)).reshape(core.shape[0], -1)
    coeffs = torch.as_tensor(m.coeffs, device=device).transpose(1, 2)            # (3, P, N)
    deg = m.degree

    def rows(y0: int, y1: int) -> torch.Tensor:          # (3, D, n), offset-major
        sl = slice(y0 * W, y1 * W)
        Ih = G.T @ A0[sl].T                                                       # (D, n)
        mx = Ih.abs().amax(dim=0, keepdim=True)
        u = torch.where(mx > 0, Ih / torch.where(mx > 0, mx, 1.0), 0.0)
        x = 2.0 * u - 1.0
        cf = coeffs[:, :, sl]                                                      # (3, P, n)
        p_prev, p_cur = torch.ones_like(x), x
        out = cf[:, 0:1] * p_prev
        if deg >= 1:
            out = out + cf[:, 1:2] * p_cur
        for n in range(2, deg + 1):   # Legendre recurrence, as numpy's legvander
            p_prev, p_cur = p_cur, (p_cur * x * (2 * n - 1) - p_prev * (n - 1)) / n
            out = out + cf[:, n:n + 1] * p_cur
        return torch.clamp(out, min=0.0)

    phi = _phi(e, a, device, dt)
    return _finish(_fold_rows(W, H, k, phi, rows), a)


def _register_builtin() -> None:
    from ..baselines.homogeneous import HomogeneousModel
    from ..baselines.nmf import NMFModel
    from ..baselines.subedit import SubEditModel
    from ..baselines.svd import SVDModel
    from ..baselines.tucker import TuckerModel
    from ..model import GenSSSModel

    register_transport(ScatteringData, _measured)
    for cls, fn in ((GenSSSModel, _gensss), (SVDModel, _svd), (TuckerModel, _tucker),
                    (NMFModel, _nmf), (SubEditModel, _subedit),
                    (HomogeneousModel, _homogeneous)):
        register_transport(cls, fn)


_register_builtin()
