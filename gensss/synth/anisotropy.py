"""Oriented (anisotropic) multiple scattering: an in-plane diffusion tensor per texel.

Fibrous or layered stone (nephrite jade is a felt of fibrous amphibole crystals; foliated
marble has its calcite grains and veins aligned) diffuses light faster along the fibres or
layers than across them, so a point of light spreads into an *ellipse* whose axis follows
the local fibre direction theta(x).

Model
-----
Diffusion with a tensor D = blockdiag(R_theta diag(D1, D2) R_theta^T, Dz) (lengths in mm,
the fibre axis in the surface plane at angle theta from the x axis, i.e. the columns, towards
y, the rows). With u = D^{-1/2} x the diffusion equation is isotropic and, because x and z
do not couple, the half-space and its image sources carry over. For an offset d = (x, y):

    q = (x cos theta + y sin theta)^2 / D1 + (-x sin theta + y cos theta)^2 / D2,
    rho_j = sqrt(q + z_j^2 / Dz),  kappa = sqrt(sigma_a),
    R_d(x, y) = alpha' / (4 pi sqrt(D1 D2 Dz)) sum_{j in r, v} z_j (1 + kappa rho_j)
                e^{-kappa rho_j} / rho_j^3,
    z_r = 3 Dz,  z_b = 2 A Dz,  z_v = z_r + 2 z_b

(:func:`gensss.synth.dipole.tensor_reflectance`). D1 = D2 = Dz = D = 1/(3 sigma_t') is
Jensen's dipole. Iso-lines are exact ellipses with semi-axes in the ratio sqrt(D1/D2); the
tail along axis i decays as exp(-sqrt(sigma_a / D_i) r); the total diffuse reflectance
depends on Dz, z_r, z_b only.

The lab keeps Dz = D (the depth transport, hence the albedo, z_r and z_b, are those of the
isotropic material) and stretches the plane: D1 = D sqrt(ratio), D2 = D / sqrt(ratio), so
sqrt(D1 D2) = D. Then the profile is exactly a stretched isotropic profile,

    R(d) = R_iso(|A^{-1} d|) / (a1 a2),   A = R_theta diag(a1, a2) R_theta^T,
    a1 = ratio^{1/4}, a2 = ratio^{-1/4}, a1 a2 = 1,

for either dipole model (Jensen or the better dipole) and for the exact transport too: the
Monte Carlo walk with its in-plane steps mapped by A has exit density R_iso(A^{-1} d)/(a1 a2)
(:mod:`gensss.synth.montecarlo`, ``stretch``). The total diffuse reflectance, hence every
recipe's albedo colour, is unchanged by the anisotropy.

Parametrization and mixing
--------------------------
A texel's stretch is stored as its matrix logarithm, the traceless symmetric
L = log(A A^T) = [[c, s], [s, -c]] with (c, s) = (1/2) ln(ratio) (cos 2 theta, sin 2 theta).
The angle enters as 2 theta, so theta and theta + pi are the same fibre, as they must be;
angles are never averaged. The tensor of a pair (x_i, x_o) is the *log-Euclidean mean* of
the texels' tensors: L averaged (at the two endpoints, or along the segment x_i -> x_o, the
recipe's ``mixing``) and exponentiated. Any rule symmetric in (x_i, x_o) keeps the data
reciprocal, R(x_i, x_o) = R(x_o, x_i); the log-Euclidean mean also keeps det(A A^T) = 1, so
mixing changes the shape of a profile, never its total (the arithmetic mean of two unit-
determinant tensors has determinant >= 1 and would brighten boundaries between
orientations). Two orthogonal fibres with the same ratio mix to an isotropic pair.

With mu = sqrt(c^2 + s^2) = (1/2) ln(ratio), exp(L) = cosh(mu) I + sinh(mu)/mu L, so
(A A^T)^{-1} = cosh(mu) I - sinh(mu)/mu L and

    |A^{-1} d|^2 = cosh(mu) |d|^2 - sinh(mu)/mu (c (x^2 - y^2) + 2 s x y).
"""

from __future__ import annotations

import numpy as np

from .dipole import _xp

__all__ = ["log_stretch", "ratio_theta", "sinhc", "stretched_r2", "stretch_matrix"]


def log_stretch(ratio, theta):
    """(c, s) of L = log(A A^T) for a diffusion ratio D1/D2 along the angle theta (radians).

    Parameters
    ----------
    ratio : array_like, > 0
        D1 / D2, diffusion along the fibre over across it (1: isotropic).
    theta : array_like
        Fibre angle from the x axis (columns) towards y (rows), radians; defined mod pi.

    Returns
    -------
    (c, s) : ndarrays of the broadcast shape
        ``(1/2) ln(ratio) (cos 2 theta, sin 2 theta)``.
    """
    ratio = np.asarray(ratio, dtype=np.float64)
    if (ratio <= 0).any() or not np.isfinite(ratio).all():
        raise ValueError("anisotropy ratio must be finite and > 0")
    m = 0.5 * np.log(ratio)
    theta = np.asarray(theta, dtype=np.float64)
    return m * np.cos(2 * theta), m * np.sin(2 * theta)


def ratio_theta(c, s):
    """Inverse of :func:`log_stretch`: (ratio >= 1, theta in (-pi/2, pi/2])."""
    c, s = np.asarray(c, dtype=np.float64), np.asarray(s, dtype=np.float64)
    return np.exp(2 * np.hypot(c, s)), 0.5 * np.arctan2(s, c)


def sinhc(mu):
    """sinh(mu)/mu, 1 at mu = 0 (numpy or torch; no 0/0 is ever evaluated)."""
    xp = _xp(mu)
    mu = xp.abs(mu)                 # even function
    small = mu < 1e-4
    safe = xp.where(small, xp.ones_like(mu), mu)
    return xp.where(small, 1.0 + mu * mu / 6.0, xp.sinh(safe) / safe)


def stretched_r2(c, s, dx, dy):
    """|A^{-1} d|^2 for d = (dx, dy) (mm) and the log-stretch (c, s); broadcasts."""
    xp = _xp(c)
    mu = xp.sqrt(c * c + s * s)
    return xp.cosh(mu) * (dx * dx + dy * dy) - sinhc(mu) * (c * (dx * dx - dy * dy)
                                                            + 2.0 * s * dx * dy)


def stretch_matrix(c, s, power: float = 1.0):
    """Components (m_xx, m_xy, m_yy) of (A A^T)^power = exp(power L) (numpy or torch).

    ``power = -0.5`` gives A^{-1} (the symmetric choice), which maps a texel to its image in
    the isotropic coordinates u = A^{-1} x.
    """
    xp = _xp(c)
    mu = xp.sqrt(c * c + s * s)
    ch = xp.cosh(power * mu)
    sh = power * sinhc(power * mu)
    return ch + sh * c, sh * s, ch - sh * c
