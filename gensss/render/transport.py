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

Extending. A representation provides its own transport either as a method
``rep.transport(E, *, area, device, dtype)`` (called with checked float64 arrays; ``area``
may be None) or by :func:`register_transport` ``(cls, fn)``, ``fn(rep, E, area, device,
dtype)``. Without either, :func:`transport` falls back to :func:`gather`.
"""

from __future__ import annotations

import numbers
from typing import Any, Callable

import numpy as np
import torch

from ..data import ScatteringData, offsets
from ..factor import as_tensor

__all__ = ["transport", "gather", "scatter", "register_transport", "transport_method",
           "check_irradiance"]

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


def _exits(W: int, H: int, k: int, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    d = offsets(k)
    ys, xs = np.divmod(rows, W)
    oy = ys[:, None] + d[None, :, 0]
    ox = xs[:, None] + d[None, :, 1]
    ok = (oy >= 0) & (oy < H) & (ox >= 0) & (ox < W)
    return np.where(ok, oy * W + ox, 0), ok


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
        o, ok = _exits(W, H, k, rows)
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
        o, ok = _exits(W, H, k, rows)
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
    if hit is not None:
        return hit[1].strip().splitlines()[0]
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
        twice as fast and agrees with the oracle to ~1e-5 relative).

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
    return B.astype(np.float64, copy=False)


# ---- shared torch kernels ------------------------------------------------------------------
def _phi(e: np.ndarray, a: np.ndarray | None, device: Any, dt: torch.dtype) -> torch.Tensor:
    p = e * a[None] if a is not None else e
    return as_tensor(p, device=device, dtype=dt)


def _finish(acc: torch.Tensor, a: np.ndarray | None) -> np.ndarray:
    """Crop nothing; divide by the exit area (B = 0 where A = 0)."""
    B = acc.to(torch.float64).cpu().numpy()
    return _divide_area(B, a)


def _measured(data: ScatteringData, e: np.ndarray, a: np.ndarray | None, device: Any,
              dt: torch.dtype) -> np.ndarray:
    """direct gather: per block of texel rows, the k^2 shifted multiply-adds as one col2im
    (torch fold) of Φ_i R'(i, d)"""
    W, H, k = data.width, data.height, data.kernel
    r = k // 2
    D = k * k
    phi = _phi(e, a, device, dt)                                        # (3, H, W)
    acc = torch.zeros((3, H + 2 * r, W + 2 * r), dtype=dt, device=phi.device)
    # rows of the image per block: bound the (3, D, rows*W) column block to ~32 MB
    ny = int(max(1, min(H, (32 << 20) // (3 * D * W * (4 if dt == torch.float32 else 8)))))
    for y0 in range(0, H, ny):
        y1 = min(H, y0 + ny)
        blk = as_tensor(np.asarray(data.values[:, y0 * W:y1 * W]), device=phi.device, dtype=dt)
        cols = blk * phi[:, y0:y1].reshape(3, -1, 1)                     # (3, n, D)
        cols = cols.transpose(1, 2).reshape(1, 3 * D, -1)
        # fold: the patch of incident texel (y, x) covers canvas rows y..y+k-1, i.e. image
        # rows y - r .. y + r, in (dy, dx) row-major order: exactly the offsets of R'.
        out = torch.nn.functional.fold(cols, output_size=(y1 - y0 + 2 * r, W + 2 * r),
                                       kernel_size=k)
        acc[:, y0:y1 + 2 * r] += out[0]
    return _finish(acc[:, r:r + H, r:r + W], a)


register_transport(ScatteringData, _measured)
