"""Diffusion dipoles for a homogeneous semi-infinite medium: Jensen et al. (2001) and the
better dipole of d'Eon (2012).

All lengths are in millimetres and coefficients in mm^-1, as in Jensen et al. (2001).
Every function is vectorized over NumPy broadcasting and works in float64 unless the inputs
are float32; ``torch`` tensors are accepted by :func:`profile_params` and
:func:`eval_profile`, which the heterogeneous synthesis calls on blocks of pairs.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["JENSEN_COEFFICIENTS", "MODELS", "fresnel_dr", "fresnel_moment1",
           "fresnel_moment2", "boundary_A", "diffuse_reflectance", "total_reflectance",
           "profile_params", "eval_profile", "DipoleParams", "tensor_reflectance"]

MODELS = ("jensen", "better")

#: Jensen et al. 2001, Fig. 5 / Table: reduced scattering sigma_s' and absorption sigma_a
#: (mm^-1, R G B). Keys are lower case; ``eta`` is the relative index of the check values of
#: ``tests/synth/test_dipole.py`` (1.3 for the organic materials, 1.5 for marble).
JENSEN_COEFFICIENTS: dict[str, dict[str, Any]] = {
    "marble": {"sigma_s": (2.19, 2.62, 3.00), "sigma_a": (0.0021, 0.0041, 0.0071), "eta": 1.5},
    "skin1": {"sigma_s": (0.74, 0.88, 1.01), "sigma_a": (0.032, 0.17, 0.48), "eta": 1.3},
    "skin2": {"sigma_s": (1.09, 1.59, 1.79), "sigma_a": (0.013, 0.070, 0.145), "eta": 1.3},
    "apple": {"sigma_s": (2.29, 2.39, 1.97), "sigma_a": (0.0030, 0.0034, 0.046), "eta": 1.3},
    "potato": {"sigma_s": (0.68, 0.70, 0.55), "sigma_a": (0.0024, 0.0090, 0.12), "eta": 1.3},
    "cream": {"sigma_s": (7.38, 5.47, 3.15), "sigma_a": (0.0002, 0.0028, 0.0163), "eta": 1.3},
    "ketchup": {"sigma_s": (0.18, 0.07, 0.03), "sigma_a": (0.061, 0.97, 1.45), "eta": 1.3},
    "wholemilk": {"sigma_s": (2.55, 3.21, 3.77), "sigma_a": (0.0011, 0.0024, 0.014),
                  "eta": 1.3},
    "skimmilk": {"sigma_s": (0.70, 1.22, 1.90), "sigma_a": (0.0014, 0.0025, 0.0142),
                 "eta": 1.3},
}


def _xp(a: Any):
    """The array module of ``a`` (torch or numpy), so one formula serves both."""
    if type(a).__module__.startswith("torch"):
        import torch
        return torch
    return np


def fresnel_dr(eta):
    """Jensen's diffuse Fresnel reflectance fit F_dr(eta) = -1.440/eta^2 + 0.710/eta + 0.668
    + 0.0636 eta (Egan and Hilgeman)."""
    return -1.440 / eta ** 2 + 0.710 / eta + 0.668 + 0.0636 * eta


def fresnel_moment1(eta):
    """First Fresnel moment 2C1 (d'Eon's polynomial fit, as in pbrt-v3), eta > 0."""
    xp = _xp(eta)
    e2 = eta * eta
    e3, e4, e5 = e2 * eta, e2 * e2, e2 * e2 * eta
    lo = 0.45966 - 1.73965 * eta + 3.37668 * e2 - 3.904945 * e3 + 2.49277 * e4 - 0.68441 * e5
    hi = -4.61686 + 11.1136 * eta - 10.4646 * e2 + 5.11455 * e3 - 1.27198 * e4 + 0.12746 * e5
    return xp.where(eta < 1, lo, hi)


def fresnel_moment2(eta):
    """Second Fresnel moment 3C2 (d'Eon's polynomial fit, as in pbrt-v3), eta > 0."""
    xp = _xp(eta)
    e2 = eta * eta
    e3, e4, e5 = e2 * eta, e2 * e2, e2 * e2 * eta
    r = 1.0 / eta
    lo = 0.27614 - 0.87350 * eta + 1.12077 * e2 - 0.65095 * e3 + 0.07883 * e4 + 0.04860 * e5
    hi = (-547.033 + 45.3087 * r ** 3 - 218.725 * r ** 2 + 458.843 * r + 404.557 * eta
          - 189.519 * e2 + 54.9327 * e3 - 9.00603 * e4 + 0.63942 * e5)
    return xp.where(eta < 1, lo, hi)


def boundary_A(eta, model: str = "jensen"):
    """Internal-reflection parameter A: (1 + F_dr)/(1 - F_dr) for Jensen,
    (1 + 3C2)/(1 - 2C1) for the better dipole."""
    _check_model(model)
    if model == "jensen":
        f = fresnel_dr(eta)
        return (1 + f) / (1 - f)
    return (1 + 3 * fresnel_moment2(eta)) / (1 - 2 * fresnel_moment1(eta))


def _check_model(model: str) -> None:
    if model not in MODELS:
        raise ValueError(f"model={model!r} is not one of {', '.join(MODELS)}")


@dataclass
class DipoleParams:
    """Derived per-pair quantities of one dipole (arrays broadcast together).

    ``scale_E`` multiplies the flux term, ``scale_phi`` the fluence term (0 for Jensen).
    """

    sigma_tr: Any
    z_r: Any
    z_v: Any
    scale_E: Any
    scale_phi: Any


def profile_params(sigma_a, sigma_s, eta, model: str = "jensen") -> DipoleParams:
    """Derived dipole quantities from sigma_a, sigma_s' (mm^-1) and eta (arrays or tensors).

    Jensen (2001): ``R = alpha'/(4 pi) [z_r(1+s d_r)e^{-s d_r}/d_r^3 + z_v(...)]`` with
    ``z_v = z_r (1 + 4A/3)``, ``s = sqrt(3 sigma_a sigma_t')``.

    Better dipole (d'Eon 2012): ``D = (2 sigma_a + sigma_s')/(3 sigma_t'^2)``,
    ``s = sqrt(sigma_a / D)``, ``z_v = z_r + 4 A D``, and
    ``R = C_phi phi(r) + C_E E(r)`` with ``C_phi = (1 - 2C1)/4``, ``C_E = (1 - 3C2)/2``,
    ``phi = alpha'/(4 pi D) [e^{-s d_r}/d_r - e^{-s d_v}/d_v]`` and ``E`` the Jensen flux term.
    """
    _check_model(model)
    xp = _xp(sigma_a)
    st = sigma_a + sigma_s
    alpha = sigma_s / st
    z_r = 1.0 / st
    A = boundary_A(eta, model)
    if model == "jensen":
        s_tr = xp.sqrt(3.0 * sigma_a * st)
        z_v = z_r * (1.0 + 4.0 * A / 3.0)
        # scale_phi is the float 0.0 (not an array) so evaluators skip the fluence term.
        return DipoleParams(s_tr, z_r, z_v, alpha / (4 * np.pi), 0.0)
    D = (2.0 * sigma_a + sigma_s) / (3.0 * st * st)
    s_tr = xp.sqrt(sigma_a / D)
    z_v = z_r + 4.0 * A * D
    c_phi = 0.25 * (1 - 2 * fresnel_moment1(eta))
    c_E = 0.5 * (1 - 3 * fresnel_moment2(eta))
    return DipoleParams(s_tr, z_r, z_v, c_E * alpha / (4 * np.pi),
                        c_phi * alpha / (4 * np.pi * D))


def eval_profile(p: DipoleParams, r2):
    """R_d at squared distances ``r2`` (mm^2), broadcast against the fields of ``p``."""
    xp = _xp(r2)
    d_r = xp.sqrt(r2 + p.z_r * p.z_r)
    d_v = xp.sqrt(r2 + p.z_v * p.z_v)
    e_r = xp.exp(-p.sigma_tr * d_r) / d_r
    e_v = xp.exp(-p.sigma_tr * d_v) / d_v
    out = p.scale_E * (p.z_r * (p.sigma_tr * d_r + 1) * e_r / (d_r * d_r)
                       + p.z_v * (p.sigma_tr * d_v + 1) * e_v / (d_v * d_v))
    if model_has_phi(p):
        out = out + p.scale_phi * (e_r - e_v)
    return out


def model_has_phi(p: DipoleParams) -> bool:
    """False for the Jensen dipole, whose ``scale_phi`` is the float 0.0."""
    return not (isinstance(p.scale_phi, float) and p.scale_phi == 0.0)


def _asf(x):
    return np.asarray(x, dtype=np.float64)


def diffuse_reflectance(r, sigma_a, sigma_s, eta=1.3, model: str = "jensen") -> np.ndarray:
    """Diffuse reflectance profile R_d(r) of a homogeneous medium (mm^-2).

    Parameters
    ----------
    r : array_like
        Distance from the point of incidence in mm.
    sigma_a, sigma_s : array_like
        Absorption and reduced scattering coefficients sigma_s' = sigma_s (1 - g), mm^-1.
    eta : array_like
        Relative index of refraction.
    model : {"jensen", "better"}

    Returns
    -------
    ndarray, broadcast shape of the inputs, float64
        Power leaving per unit area at r for unit incident power.

    Examples
    --------
    >>> from gensss.synth.dipole import diffuse_reflectance
    >>> round(float(diffuse_reflectance(1.0, 0.0021, 2.19, 1.5)), 5)
    0.03485
    """
    r = _asf(r)
    p = profile_params(_asf(sigma_a), _asf(sigma_s), _asf(eta), model)
    return eval_profile(p, r * r)


def total_reflectance(sigma_a, sigma_s, eta=1.3, model: str = "jensen") -> np.ndarray:
    """Total diffuse reflectance 2 pi int_0^inf r R_d(r) dr in closed form.

    Jensen: ``R_tot = (alpha'/2)(1 + e^{-(4/3) A sqrt(3(1-alpha'))}) e^{-sqrt(3(1-alpha'))}``.
    Better dipole: ``C_E (alpha'/2)(e^{-s z_r} + e^{-s z_v})
    + C_phi alpha'/(2 D s) (e^{-s z_r} - e^{-s z_v})``, from
    ``int 2 pi r z(1+s d)e^{-s d}/d^3 dr = 2 pi e^{-s z}`` and
    ``int 2 pi r e^{-s d}/d dr = 2 pi e^{-s z}/s``.
    """
    sa, ss, eta = _asf(sigma_a), _asf(sigma_s), _asf(eta)
    p = profile_params(sa, ss, eta, model)
    er = np.exp(-p.sigma_tr * p.z_r)
    ev = np.exp(-p.sigma_tr * p.z_v)
    out = 2 * np.pi * p.scale_E * (er + ev)
    if model == "better":
        out = out + 2 * np.pi * p.scale_phi * (er - ev) / p.sigma_tr
    return out


def tensor_reflectance(x, y, sigma_a, sigma_s, eta=1.3, *, D1=None, D2=None, theta=0.0,
                       Dz=None) -> np.ndarray:
    """Jensen's dipole with a diffusion tensor, in closed form (mm^-2).

    Parameters
    ----------
    x, y : array_like
        Offset from the point of incidence (mm): x along the columns, y along the rows.
    sigma_a, sigma_s : array_like
        Absorption and reduced scattering (mm^-1).
    eta : array_like
        Relative index (sets A and so z_b).
    D1, D2 : array_like, optional
        In-plane diffusion coefficients (mm) along and across the fibre angle ``theta``;
        default the isotropic D = 1/(3 sigma_t').
    theta : array_like
        Fibre angle (radians) from the x axis towards y.
    Dz : array_like, optional
        Diffusion coefficient along the normal (mm); default D.

    Returns
    -------
    ndarray, the broadcast shape of the inputs

    Notes
    -----
    With D = blockdiag(R_theta diag(D1, D2) R_theta^T, Dz) and the substitution
    u = D^{-1/2} x the diffusion equation becomes isotropic, the boundary (no x-z coupling)
    stays a plane, and the image sources move to z_r = 3 Dz, z_v = z_r + 2 z_b with
    z_b = 2 A Dz. For d = (x, y):

        q = (x cos theta + y sin theta)^2 / D1 + (-x sin theta + y cos theta)^2 / D2,
        rho_j = sqrt(q + z_j^2 / Dz), kappa = sqrt(sigma_a),
        R_d = alpha' / (4 pi sqrt(D1 D2 Dz)) sum_j z_j (1 + kappa rho_j) e^{-kappa rho_j}
              / rho_j^3.

    D1 = D2 = Dz = D gives :func:`diffuse_reflectance` (Jensen); with Dz = D it is the
    stretched Jensen profile (D / sqrt(D1 D2)) R_J(|diag(sqrt(D/D1), sqrt(D/D2))
    R_theta^T d|).

    Examples
    --------
    >>> import numpy as np
    >>> from gensss.synth.dipole import diffuse_reflectance, tensor_reflectance
    >>> bool(np.isclose(tensor_reflectance(0.6, 0.8, 0.0021, 2.19, 1.5),
    ...                 diffuse_reflectance(1.0, 0.0021, 2.19, 1.5)))
    True
    """
    x, y = _asf(x), _asf(y)
    sa, ss, eta = _asf(sigma_a), _asf(sigma_s), _asf(eta)
    st = sa + ss
    alpha = ss / st
    D = 1.0 / (3.0 * st)
    D1 = D if D1 is None else _asf(D1)
    D2 = D if D2 is None else _asf(D2)
    Dz = D if Dz is None else _asf(Dz)
    if np.any(np.asarray(D1) <= 0) or np.any(np.asarray(D2) <= 0) or np.any(
            np.asarray(Dz) <= 0):
        raise ValueError("D1, D2 and Dz must be > 0 (mm)")
    th = _asf(theta)
    u = x * np.cos(th) + y * np.sin(th)
    v = -x * np.sin(th) + y * np.cos(th)
    q = u * u / D1 + v * v / D2
    A = boundary_A(eta, "jensen")
    z_r = 3.0 * Dz
    z_v = z_r + 4.0 * A * Dz
    kappa = np.sqrt(sa)
    out = 0.0
    for z in (z_r, z_v):
        rho = np.sqrt(q + z * z / Dz)
        out = out + z * (1.0 + kappa * rho) * np.exp(-kappa * rho) / rho ** 3
    return alpha / (4.0 * np.pi * np.sqrt(D1 * D2 * Dz)) * out
