"""Heterogeneous synthesis: per-texel optical coefficients -> R'(x_i, d).

Model (a documented reconstruction: the paper's data are measured, not simulated)
---------------------------------------------------------------------------------
For every pair (x_i, x_o = x_i + d) inside the kernel the response is a homogeneous dipole
evaluated with *pair coefficients* (sigma_a, sigma_s', eta per channel) mixed from the two
endpoints or along the segment between them, integrated over the exit texel's footprint
(:mod:`gensss.synth.footprint`), and attenuated by light-blocking veins:

    R(x_i, x_o) = exp(-tau_c * L_vein(x_i, x_o)) * int_{texel x_o} R_d(|x - x_i|; c(x_i, x_o)) dA

- ``mixing="endpoints"``: c(x_i, x_o) = (c(x_i) + c(x_o)) / 2, the homogeneous model with
  coefficients averaged around the incident and exit points (Sone et al. 2017).
- ``mixing="segment"``: c is the mean of the coefficient map over S = 2 max(|dx|, |dy|) + 1
  equally spaced points of the segment x_i -> x_o, each rounded to its texel by
  floor(v + 1/2). The point set of (x_o -> x_i) is the same set of real points, so the
  rounding, the mean and therefore R are exactly symmetric.
- ``L_vein`` is |d| * pitch times the fraction of those segment points inside the vein
  mask: the length of vein crossed (mm), on the same symmetric point set.
- Orientation (optional ``stretch`` map, :mod:`gensss.synth.anisotropy`): each texel has an
  in-plane diffusion tensor D (A A^T), det(A A^T) = 1, stored as its matrix logarithm
  (c, s). The pair's tensor is the log-Euclidean mean under the same rule as the
  coefficients (the two endpoints, or along the segment), and the profile becomes the
  elliptical R_d(|A^{-1}(x - x_i)|) of the tensor dipole with Dz = D: tensors are mixed,
  never angles.

Both mixings are symmetric under swapping x_i and x_o, so the noise-free data are
reciprocal: R(x_i, x_o) = R(x_o, x_i) up to floating-point summation order. The data are
never built as sqrt(R(x_i) R(x_o)) -- that is SubEdit's exact model and would favour it.

Light enters at the centre of the incident texel. If a row's sum over the kernel exceeds
``max_albedo`` (possible only for odd coefficient mixes or after noise), the row is scaled
down to it; such rows are counted, and they are no longer exactly reciprocal.

Acquisition (optional): shot noise (Gaussian approximation of Poisson counts with
``photons`` expected counts for a value of 1), HDR merging noise modelled as rounding to
``mantissa_bits`` bits of mantissa, and a dynamic-range floor (values under ``floor`` times
the row's peak read as 0).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import numpy as np
import torch

from ..data import ScatteringData, offsets
from ..runtime import limit_threads
from .anisotropy import sinhc
from .dipole import profile_params
from .footprint import (
    centre_integral,
    centre_integral_stretched,
    map_fields,
    texel_rules,
    texel_sum,
)

__all__ = ["MaterialMaps", "Acquisition", "segment_weights", "iter_blocks", "synthesize",
           "MIXINGS"]

MIXINGS = ("endpoints", "segment")


@dataclass
class Acquisition:
    """Seeded acquisition model applied after the physics.

    photons : expected photon count for a value of 1 (0 or None: no shot noise)
    mantissa_bits : HDR rounding to this many mantissa bits (None: none)
    floor : values below ``floor`` x (row peak) read as 0 (0: none)
    """

    photons: float | None = None
    mantissa_bits: int | None = None
    floor: float = 0.0

    def apply(self, v: np.ndarray, g: np.random.Generator) -> np.ndarray:
        """Apply to a block ``v`` of shape (3, B, D) in place and return it."""
        if self.photons:
            # Poisson(n v)/n ~ v + sqrt(v/n) N(0, 1) for the large counts of HDR capture;
            # drawn in float32 blocks to keep the build fast.
            z = g.standard_normal(v.shape, dtype=np.float32)
            v += np.sqrt(v / self.photons) * z
            np.maximum(v, 0, out=v)
        if self.mantissa_bits:
            m, e = np.frexp(v)
            q = float(2 ** int(self.mantissa_bits))
            v[...] = np.ldexp(np.round(m * q) / q, e)
        if self.floor:
            peak = v.max(axis=2, keepdims=True)
            v[v < self.floor * peak] = 0
        return v


@dataclass
class MaterialMaps:
    """Per-texel optical coefficients of a planar sample.

    Parameters
    ----------
    sigma_a, sigma_s : ndarray of shape (3, H, W)
        Absorption and reduced scattering coefficients, mm^-1, R G B.
    eta : ndarray of shape (H, W)
        Relative index of refraction.
    vein : ndarray of shape (H, W) or None
        Vein mask in [0, 1] (1: light-blocking vein).
    tau : ndarray of shape (3,)
        Attenuation per mm of vein crossed, mm^-1.
    stretch : ndarray of shape (2, H, W) or None
        Log-stretch (c, s) of the in-plane diffusion tensor per texel
        (:func:`gensss.synth.anisotropy.log_stretch`); None: isotropic.
    """

    sigma_a: np.ndarray
    sigma_s: np.ndarray
    eta: np.ndarray
    vein: np.ndarray | None = None
    tau: np.ndarray = field(default_factory=lambda: np.zeros(3))
    stretch: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.sigma_a = np.asarray(self.sigma_a, dtype=np.float64)
        self.sigma_s = np.asarray(self.sigma_s, dtype=np.float64)
        if self.sigma_a.ndim != 3 or self.sigma_a.shape[0] != 3:
            raise ValueError(f"sigma_a must have shape (3, H, W), got {self.sigma_a.shape}")
        if self.sigma_s.shape != self.sigma_a.shape:
            raise ValueError(f"sigma_s shape {self.sigma_s.shape} differs from sigma_a "
                             f"{self.sigma_a.shape}")
        H, W = self.sigma_a.shape[1:]
        self.eta = np.broadcast_to(np.asarray(self.eta, dtype=np.float64), (H, W)).copy()
        if self.vein is not None:
            self.vein = np.asarray(self.vein, dtype=np.float64)
            if self.vein.shape != (H, W):
                raise ValueError(f"vein mask shape {self.vein.shape} is not (H, W) = {(H, W)}")
        self.tau = np.broadcast_to(np.asarray(self.tau, dtype=np.float64), (3,)).copy()
        if self.stretch is not None:
            self.stretch = np.asarray(self.stretch, dtype=np.float64)
            if self.stretch.shape != (2, H, W):
                raise ValueError(f"stretch map shape {self.stretch.shape} is not (2, H, W) = "
                                 f"{(2, H, W)}")
            if not np.isfinite(self.stretch).all():
                raise ValueError("stretch holds NaN or Inf")
        for nm in ("sigma_a", "sigma_s", "eta", "tau"):
            a = getattr(self, nm)
            if not np.isfinite(a).all():
                raise ValueError(f"{nm} holds NaN or Inf")
        if (self.sigma_a <= 0).any():
            raise ValueError("sigma_a must be > 0 everywhere (the dipole needs absorption)")
        if (self.sigma_s <= 0).any():
            raise ValueError("sigma_s (reduced scattering) must be > 0 everywhere")
        if (self.eta <= 0).any():
            raise ValueError("eta must be > 0 everywhere")
        if (self.tau < 0).any():
            raise ValueError("tau (vein attenuation) must be >= 0")

    @property
    def height(self) -> int:
        return self.sigma_a.shape[1]

    @property
    def width(self) -> int:
        return self.sigma_a.shape[2]


def segment_weights(kernel: int) -> np.ndarray:
    """Weights that average a map along the segment x_i -> x_i + d.

    Returns
    -------
    ndarray of shape (D, D), float64
        ``W[m, j]`` is the fraction of the S_j points of segment j (offset d_j) that fall in
        the texel at offset d_m; every column sums to 1. ``window @ W`` averages a map
        (window: its values at the D offsets of x_i) along every segment at once.
    """
    d = offsets(kernel)
    k = int(kernel)
    h = k // 2
    W = np.zeros((k * k, k * k))
    for j, (dy, dx) in enumerate(d):
        S = 2 * max(abs(int(dy)), abs(int(dx))) + 1
        t = np.arange(S) / max(S - 1, 1)
        cy = np.floor(t * dy + 0.5).astype(int)
        cx = np.floor(t * dx + 0.5).astype(int)
        np.add.at(W[:, j], (cy + h) * k + (cx + h), 1.0 / S)
    return W


def _windows(a: np.ndarray, h: int, mode: str = "edge", value: float = 0.0) -> np.ndarray:
    """View of shape (..., H, W, k, k): ``out[..., y, x, a, b] = a[..., y+a-h, x+b-h]``.

    Outside the sample the edge value is repeated (its responses are masked to 0 anyway) or
    ``value`` is used."""
    pad = [(0, 0)] * (a.ndim - 2) + [(h, h), (h, h)]
    if mode == "edge":
        p = np.pad(a, pad, mode="edge")
    else:
        p = np.pad(a, pad, mode="constant", constant_values=value)
    k = 2 * h + 1
    return np.lib.stride_tricks.sliding_window_view(p, (k, k), axis=(-2, -1))


def iter_blocks(maps: MaterialMaps, kernel: int, pitch_mm: float, *, model: str = "jensen",
                mixing: str = "endpoints", acquisition: Acquisition | None = None,
                rng=None, dtype=np.float64, max_albedo: float = 0.99,
                block_rows: int | None = None, stats: dict | None = None,
                threads: int | None = None) -> Iterator[tuple[int, int, np.ndarray]]:
    """Yield the data row block by row block, so memory stays bounded.

    Parameters
    ----------
    maps : MaterialMaps
    kernel : int (odd); pitch_mm : float (texel side, mm)
    model : {"jensen", "better"}; mixing : {"endpoints", "segment"}
    acquisition : Acquisition or None
    rng : seed or Generator for the acquisition noise (``np.random.default_rng(rng)``)
    dtype : float32 or float64 -- both the compute and the output dtype
    max_albedo : rows whose sum exceeds this are scaled down to it
    block_rows : image rows per block (default: about 1024 texels). The noise stream is
        drawn block by block, so a seeded build is reproducible for a fixed block_rows.
    stats : dict or None -- filled with ``rows_capped``
    threads : torch threads (None: leave as is)

    Yields
    ------
    (start, stop, block) with block an ndarray of shape (3, stop - start, k*k), ``dtype``:
    rows ``start:stop`` (texel indices) of the data.
    """
    if mixing not in MIXINGS:
        raise ValueError(f"mixing={mixing!r} is not one of {', '.join(MIXINGS)}")
    k = ScatteringData(np.zeros((3, 1, int(kernel) ** 2)), width=1, height=1,
                       kernel=kernel).kernel
    dtype = np.dtype(dtype)
    if dtype not in (np.float32, np.float64):
        raise TypeError(f"dtype must be float32 or float64, got {dtype}")
    tdt = torch.float32 if dtype == np.float32 else torch.float64
    h, D, c0 = k // 2, k * k, (k * k) // 2
    H, W = maps.height, maps.width
    if block_rows is None:
        block_rows = max(1, 1024 // W)
    g = np.random.default_rng(rng)
    rules = texel_rules(k, pitch_mm)
    perm = torch.as_tensor(np.concatenate([gr.cols for gr in rules]))
    bounds = np.cumsum([0] + [len(gr.cols) for gr in rules])
    groups = [(int(bounds[j]), int(bounds[j + 1]), torch.as_tensor(gr.r2, dtype=tdt),
               torch.as_tensor(gr.w, dtype=tdt)) for j, gr in enumerate(rules)]
    Wseg = torch.as_tensor(segment_weights(k), dtype=tdt)
    dlen = torch.as_tensor(np.hypot(*offsets(k).T) * pitch_mm, dtype=tdt)
    win_a = _windows(maps.sigma_a, h)
    win_s = _windows(maps.sigma_s, h)
    win_e = _windows(maps.eta, h)
    win_ok = _windows(np.ones((H, W)), h, mode="constant", value=0.0)
    win_v = None if maps.vein is None or not maps.vein.any() else _windows(maps.vein, h,
                                                                            mode="constant")
    tau = torch.as_tensor(maps.tau, dtype=tdt)[:, None, None]
    aniso = maps.stretch is not None and bool(np.any(maps.stretch != 0))
    if aniso:
        win_c = _windows(maps.stretch[0], h)
        win_sn = _windows(maps.stretch[1], h)
        # Node offsets in the group order, for |A^{-1} d|^2 = cosh(mu)|d|^2 - sinh(mu)/mu
        # (c (dx^2 - dy^2) + 2 s dx dy), all channel independent.
        gnodes = [(torch.as_tensor(gr.dx * gr.dx - gr.dy * gr.dy, dtype=tdt),
                   torch.as_tensor(2 * gr.dx * gr.dy, dtype=tdt)) for gr in rules]
    capped = 0

    def take(win, y0, y1):
        blk = np.ascontiguousarray(win[..., y0:y1, :, :, :])
        return torch.from_numpy(blk.reshape(blk.shape[:-4] + (-1, D))).to(tdt)

    def mix(t):
        if mixing == "endpoints":
            return 0.5 * (t[..., c0:c0 + 1] + t)
        return t @ Wseg

    with limit_threads(threads), torch.no_grad():
        for y0 in range(0, H, block_rows):
            y1 = min(H, y0 + block_rows)
            sa, ss, eta = mix(take(win_a, y0, y1)), mix(take(win_s, y0, y1)), mix(
                take(win_e, y0, y1))
            ok = take(win_ok, y0, y1)
            p = profile_params(sa, ss, eta[None], model)
            B = sa.shape[1]
            # One gather puts the columns in group order, so every group is a view.
            pg = map_fields(p, lambda v: v[..., perm])
            if aniso:
                lc, ls = mix(take(win_c, y0, y1)), mix(take(win_sn, y0, y1))   # (B, D)
                mu = torch.sqrt(lc * lc + ls * ls)
                sm = sinhc(mu)
                kch, kc, ks = (t[:, perm] for t in (torch.cosh(mu), sm * lc, sm * ls))
            outg = torch.empty((3, B, perm.numel()), dtype=tdt)
            for gi, (a0, a1, r2, w) in enumerate(groups):
                # Chunk rows so the (3, b, D_g, Q_g) node tensor stays near 256k elements
                # (cache sized: the loop is memory bound otherwise).
                step = max(1, (1 << 18) // (3 * r2.numel()))
                for b0 in range(0, B, step):
                    sub = map_fields(pg, lambda v, b0=b0, step=step, a0=a0, a1=a1:
                                     v[:, b0:b0 + step, a0:a1, None])
                    q = r2
                    if aniso:
                        e2, f2 = gnodes[gi]
                        sl = (slice(b0, b0 + step), slice(a0, a1), None)
                        q = kch[sl] * r2 - kc[sl] * e2 - ks[sl] * f2
                    outg[:, b0:b0 + step, a0:a1] = texel_sum(sub, q, w)
            out = torch.empty((3, B, D), dtype=tdt)
            out[:, :, perm] = outg
            pc = map_fields(p, lambda v: v[..., c0])
            if aniso:
                out[:, :, c0] = centre_integral_stretched(pc, pitch_mm, lc[:, c0], ls[:, c0])
            else:
                out[:, :, c0] = centre_integral(pc, pitch_mm)
            if win_v is not None:
                L = (take(win_v, y0, y1) @ Wseg) * dlen
                out *= torch.exp(-tau * L[None])
            out *= ok[None]
            s = out.sum(dim=2, keepdim=True)
            over = s > max_albedo
            if bool(over.any()):
                capped += int(over.any(dim=0).sum())
                out = torch.where(over, out * (max_albedo / s), out)
            v = out.numpy().astype(dtype, copy=False)
            if acquisition is not None:
                acquisition.apply(v, g)
                s = v.sum(axis=2, keepdims=True)
                over = s > max_albedo
                if over.any():
                    capped += int(over.any(axis=0).sum())
                    np.multiply(v, np.where(over, max_albedo / np.maximum(s, 1e-300), 1.0),
                                out=v, casting="unsafe")
            if stats is not None:
                stats["rows_capped"] = capped
            yield y0 * W, y1 * W, v


def synthesize(maps: MaterialMaps, kernel: int, pitch_mm: float, *, name: str = "",
               progress: Callable[[int], None] | None = None, **kwargs) -> ScatteringData:
    """The whole data set in memory (small samples; the build streams to disk instead).

    Parameters
    ----------
    maps, kernel, pitch_mm, **kwargs : as :func:`iter_blocks`
    name : label of the returned data
    progress : called with the number of rows finished after each block

    Returns
    -------
    ScatteringData with values of shape (3, H*W, k*k)

    Examples
    --------
    >>> import numpy as np
    >>> from gensss.synth.material import MaterialMaps, synthesize
    >>> m = MaterialMaps(np.full((3, 6, 5), 0.01), np.full((3, 6, 5), 2.0), 1.3)
    >>> synthesize(m, 5, 0.5).shape
    (3, 30, 25)
    """
    dtype = np.dtype(kwargs.get("dtype", np.float64))
    n = maps.width * maps.height
    vals = np.empty((3, n, int(kernel) ** 2), dtype=dtype)
    stats = kwargs.pop("stats", None)
    stats = {} if stats is None else stats
    for a, b, blk in iter_blocks(maps, kernel, pitch_mm, stats=stats, **kwargs):
        vals[:, a:b] = blk
        if progress is not None:
            progress(b - a)
    return ScatteringData(vals, width=maps.width, height=maps.height, kernel=kernel,
                          pitch_mm=pitch_mm, name=name,
                          meta={"rows_capped": stats.get("rows_capped", 0),
                                "model": kwargs.get("model", "jensen"),
                                "mixing": kwargs.get("mixing", "endpoints"),
                                "anisotropic": maps.stretch is not None})
