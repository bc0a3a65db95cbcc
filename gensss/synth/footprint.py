"""Integration of a radial diffusion profile over the footprint of each exit texel.

A texel value is the power leaving through the whole exit texel, ``int_texel R_d(|x - x_i|)
dA``, for light entering at the centre of the incident texel. A point sample would be wrong
at d = 0, where the profile peaks on a scale z_r = 1/sigma_t' that can be smaller than a
texel. So:

- the centre texel (d = 0) is integrated exactly over the inscribed disc (closed form) plus
  a polar Gauss-Legendre rule over the four corners;
- the other texels use an n x n Gauss-Legendre rule whose order falls with the Chebyshev
  ring rho = max(|dx|, |dy|) (8 at rho = 1 down to the midpoint rule for rho >= 9), where
  the profile is smooth on the texel's scale. The midpoint rule's relative error per texel
  is about (sigma_tr pitch)^2 / 24 plus a (1/rho)^2 term: below 1e-2 for the recipes, and
  the far texels carry little of a row's sum (row sums agree with a 40 x 40 reference to
  1e-3, tests/synth/test_footprint.py).

Everything is in millimetres; ``pitch_mm`` is the texel side.

Elliptical (anisotropic) profiles R(d) = R_iso(|A^{-1} d|) (:mod:`gensss.synth.anisotropy`,
det A = 1): the same nodes, with the squared distance r^2 replaced by |A^{-1} d|^2 at each
node; the centre texel maps under u = A^{-1} x to a parallelogram P centred at 0, and
int_P R_iso(|u|) du = (1/2 pi) int_0^{2 pi} F(r_P(phi)) dphi with F(a) = int_0^a 2 pi r R(r) dr
in closed form (the disc integral): only a smooth 1-D rule along P's four edges is needed
(:func:`centre_integral_stretched`; equal to :func:`centre_integral` to 1e-10 for A = I).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..data import offsets
from .dipole import DipoleParams, eval_profile, model_has_phi

__all__ = ["QuadGroup", "texel_rules", "quad_order", "centre_integral", "texel_integrals",
           "map_fields", "centre_integral_stretched"]


def quad_order(rho: int) -> int:
    """Gauss-Legendre points per axis for a texel in Chebyshev ring ``rho`` >= 1.

    Chosen for speed (this rule sets the build time): for the marble profile at pitch
    0.1-0.5 mm each texel with rho <= 4 is within 1e-3 of a 40 x 40 reference and every texel
    within 1e-2 (tests/synth/test_footprint.py).
    """
    if rho <= 1:
        return 8
    if rho <= 2:
        return 4
    if rho <= 4:
        return 3
    if rho <= 8:
        return 2
    return 1


@dataclass
class QuadGroup:
    """Offsets sharing one quadrature rule.

    cols : ndarray of shape (D_g,), int -- columns (offset indices) of the group
    r2 : ndarray of shape (D_g, Q_g) -- squared distance (mm^2) of each node from x_i
    w : ndarray of shape (Q_g,) -- weights (mm^2), summing to pitch^2
    dx, dy : ndarray of shape (D_g, Q_g) -- the node's offset (mm) along columns and rows
    """

    cols: np.ndarray
    r2: np.ndarray
    w: np.ndarray
    dx: np.ndarray | None = None
    dy: np.ndarray | None = None


def _gl01(n: int) -> tuple[np.ndarray, np.ndarray]:
    x, w = np.polynomial.legendre.leggauss(n)
    return 0.5 * x, 0.5 * w          # nodes on [-1/2, 1/2], weights summing to 1


def texel_rules(kernel: int, pitch_mm: float) -> list[QuadGroup]:
    """Quadrature groups for every offset except the centre (see module notes)."""
    d = offsets(kernel)
    rho = np.max(np.abs(d), axis=1)
    groups = []
    orders = {}
    for j in range(len(d)):
        if rho[j] == 0:
            continue
        orders.setdefault(quad_order(int(rho[j])), []).append(j)
    for n, cols in sorted(orders.items(), reverse=True):
        cols = np.asarray(cols)
        x, w = _gl01(n)
        px, py = np.meshgrid(x, x, indexing="ij")
        ww = np.outer(w, w).ravel() * pitch_mm ** 2
        dy = (d[cols, 0][:, None] + py.ravel()[None, :]) * pitch_mm
        dx = (d[cols, 1][:, None] + px.ravel()[None, :]) * pitch_mm
        groups.append(QuadGroup(cols, dy * dy + dx * dx, ww, dx, dy))
    return groups


def _disc_integral(p: DipoleParams, a: float, xp):
    """int_0^a 2 pi r R(r) dr in closed form (both dipoles)."""
    out = 0.0
    for z in (p.z_r, p.z_v):
        da = xp.sqrt(a * a + z * z)
        # d/dr [e^{-s d}/d] = -r (1 + s d) e^{-s d}/d^3
        out = out + 2 * np.pi * p.scale_E * z * (xp.exp(-p.sigma_tr * z) / z
                                                 - xp.exp(-p.sigma_tr * da) / da)
    if model_has_phi(p):
        fr = xp.exp(-p.sigma_tr * p.z_r) - xp.exp(-p.sigma_tr * xp.sqrt(a * a + p.z_r ** 2))
        fv = xp.exp(-p.sigma_tr * p.z_v) - xp.exp(-p.sigma_tr * xp.sqrt(a * a + p.z_v ** 2))
        out = out + 2 * np.pi * p.scale_phi * (fr - fv) / p.sigma_tr
    return out


_CORNER_CACHE: dict[tuple[float, int], tuple[np.ndarray, np.ndarray]] = {}


def _corner_rule(pitch_mm: float, n: int = 12) -> tuple[np.ndarray, np.ndarray]:
    """Polar nodes (r^2) and weights covering square minus inscribed disc, for the texel
    centred at the origin: 8 symmetric wedges theta in [0, pi/4], r in [a, a / cos theta]."""
    key = (pitch_mm, n)
    if key not in _CORNER_CACHE:
        a = pitch_mm / 2
        x, w = np.polynomial.legendre.leggauss(n)
        th = (x + 1) * np.pi / 8
        wt = w * np.pi / 8
        r2s, ws = [], []
        for t, wth in zip(th, wt, strict=True):
            rmax = a / np.cos(t)
            r = a + (x + 1) * (rmax - a) / 2
            wr = w * (rmax - a) / 2
            r2s.append(r * r)
            ws.append(8 * wth * wr * r)    # Jacobian r, eightfold symmetry
        _CORNER_CACHE[key] = (np.concatenate(r2s), np.concatenate(ws))
    return _CORNER_CACHE[key]


def map_fields(p: DipoleParams, fn) -> DipoleParams:
    """Apply ``fn`` to every array field of ``p`` (the float 0.0 of Jensen stays as is)."""
    return DipoleParams(*(v if isinstance(v, float) else fn(v) for v in _fields(p)))


def centre_integral(p: DipoleParams, pitch_mm: float):
    """Integral of the profile over the centre texel (d = 0); fields of ``p`` broadcast
    (NumPy arrays or torch tensors)."""
    from .dipole import _xp
    xp = _xp(p.z_r)
    r2, w = _corner_rule(float(pitch_mm))
    if xp is not np:
        r2 = xp.as_tensor(r2, dtype=p.z_r.dtype)
        w = xp.as_tensor(w, dtype=p.z_r.dtype)
    corner = eval_profile(map_fields(p, lambda v: v[..., None]), r2) @ w
    return _disc_integral(p, pitch_mm / 2, xp) + corner


def centre_integral_stretched(p: DipoleParams, pitch_mm: float, c, s, n: int = 16):
    """Integral over the centre texel of the stretched profile R_iso(|A^{-1} x|) (det A = 1).

    Parameters
    ----------
    p : DipoleParams with fields broadcasting against ``c`` (NumPy arrays or torch tensors)
    pitch_mm : texel side (mm)
    c, s : arrays of the log-stretch (:func:`gensss.synth.anisotropy.log_stretch`)
    n : Gauss-Legendre nodes per edge of the parallelogram

    Notes
    -----
    Under u = A^{-1} x the texel [-a, a]^2 (a = pitch/2) becomes the parallelogram with
    vertices v = A^{-1}(+-a, +-a), star-shaped about 0, and dA is preserved. In polar
    coordinates about 0, int_P R du = (1/2 pi) int F(r_P(phi)) dphi with the closed-form disc
    integral F. Along an edge p(t) = v_a + t (v_b - v_a), dphi = (v_a x v_b) / |p(t)|^2 dt,
    smooth on each edge (the origin is at least the inradius away); the parallelogram's
    central symmetry halves the work (two edges, counted twice).
    """
    from .anisotropy import stretch_matrix
    from .dipole import _xp
    xp = _xp(c)
    mxx, mxy, myy = stretch_matrix(c, s, -0.5)
    a = 0.5 * float(pitch_mm)
    # vertices A^{-1}(a, a), A^{-1}(-a, a) and -A^{-1}(a, a)
    v1 = (a * (mxx + mxy), a * (mxy + myy))
    v2 = (a * (mxy - mxx), a * (myy - mxy))
    v3 = (-v1[0], -v1[1])
    x, w = np.polynomial.legendre.leggauss(int(n))
    t, wt = 0.5 * (x + 1), 0.5 * w
    if xp is not np:
        t = xp.as_tensor(t, dtype=c.dtype)
        wt = xp.as_tensor(wt, dtype=c.dtype)
    pe = map_fields(p, lambda v: v[..., None])
    out = 0.0
    for va, vb in ((v1, v2), (v2, v3)):
        cross = va[0] * vb[1] - va[1] * vb[0]
        px = va[0][..., None] + t * (vb[0] - va[0])[..., None]
        py = va[1][..., None] + t * (vb[1] - va[1])[..., None]
        rr = px * px + py * py
        F = _disc_integral(pe, xp.sqrt(rr), xp)
        out = out + ((F / rr) * wt).sum(-1) * xp.abs(cross)
    return 2.0 * out / (2.0 * np.pi)


def texel_sum(p: DipoleParams, r2, w):
    """``sum_q w_q R(r2[..., q])`` for torch fields of shape (..., D_g, 1) and nodes ``r2`` of
    shape (D_g, Q_g); returns (..., D_g).

    Same value as ``eval_profile(p, r2) @ w`` but with in-place operations, and with the
    factors that are constant over the nodes (z, alpha'/4pi) taken out of the sum: this loop
    is where a build spends its time.
    """
    out = None
    phi = model_has_phi(p)
    if r2.shape[-1] == 1:
        # Midpoint rule: no reduction needed, one node of weight w[0].
        def red(t):
            return t[..., 0].mul_(w[0])
    else:
        def red(t):
            return t @ w
    for z in (p.z_r, p.z_v):
        d = (r2 + z * z).sqrt_()
        sd = d * p.sigma_tr
        e = sd.neg().exp_()
        d.reciprocal_()
        e.mul_(d)                                    # e^{-s d}/d
        if phi:
            fphi = red(e.clone() if r2.shape[-1] == 1 else e)
            fphi = fphi if z is p.z_r else -fphi
        sd.add_(1).mul_(e).mul_(d).mul_(d)          # (1 + s d) e^{-s d}/d^3
        term = red(sd).mul_(z[..., 0])
        if phi:
            term.mul_(p.scale_E[..., 0]).add_(fphi.mul_(p.scale_phi[..., 0]))
        else:
            term.mul_(p.scale_E[..., 0])
        out = term if out is None else out.add_(term)
    return out


def _fields(p: DipoleParams):
    return (p.sigma_tr, p.z_r, p.z_v, p.scale_E, p.scale_phi)


def texel_integrals(p: DipoleParams, kernel: int, pitch_mm: float,
                    stretch: tuple[float, float] | None = None) -> np.ndarray:
    """Homogeneous kernel of texel integrals for scalar-per-channel parameters.

    Parameters
    ----------
    p : DipoleParams with fields of shape (C,) (NumPy)
    kernel, pitch_mm : kernel size and texel side (mm)
    stretch : (c, s) or None -- the log-stretch of an elliptical profile
        (:mod:`gensss.synth.anisotropy`); None for the radial profile

    Returns
    -------
    ndarray of shape (C, k*k), float64
        Fraction of incident power leaving through each offset's texel.
    """
    p = map_fields(p, lambda v: np.atleast_1d(np.asarray(v, dtype=np.float64)))
    C = np.broadcast(p.z_r, p.sigma_tr, p.z_v).shape[0]
    p = map_fields(p, lambda v: np.broadcast_to(v, (C,)))
    out = np.zeros((C, kernel * kernel))
    for g in texel_rules(kernel, pitch_mm):
        r2 = g.r2
        if stretch is not None:
            from .anisotropy import stretched_r2
            r2 = stretched_r2(float(stretch[0]), float(stretch[1]), g.dx, g.dy)
        out[:, g.cols] = eval_profile(map_fields(p, lambda v: v[:, None, None]), r2[None]) @ g.w
    if stretch is None:
        out[:, kernel * kernel // 2] = centre_integral(p, pitch_mm)
    else:
        cs = np.full(C, float(stretch[0])), np.full(C, float(stretch[1]))
        out[:, kernel * kernel // 2] = centre_integral_stretched(p, pitch_mm, *cs)
    return out
