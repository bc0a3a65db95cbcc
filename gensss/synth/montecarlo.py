"""Monte Carlo random walk in a voxelized heterogeneous slab (torch, vectorized over photons).

The ground truth the diffusion dipole approximates: photons enter the top surface (z = 0,
z grows into the material) at normal incidence, fly exponential free paths sampled against a
majorant (delta / Woodcock tracking, so heterogeneity needs only a voxel lookup), scatter
with the Henyey–Greenstein phase function, are absorbed analogously (each photon ends in
exactly one of: reflected, absorbed, transmitted, lost), and are Fresnel-reflected or
refracted where they meet a boundary with an index mismatch. Exits through the top are
tallied by exit position.

Two entry points:

- :func:`simulate_profile`: a homogeneous slab lit at one point; the radial exit profile
  R_d(r) (per mm²), the total diffuse reflectance and, for comparison with a camera, the
  exit radiance near the normal, all with standard errors.
- :func:`simulate_data`: a heterogeneous slab lit texel by texel, tallied into a
  :class:`gensss.ScatteringData` (fraction of the entering power leaving through each
  texel of the k x k kernel).

Oriented media (``stretch``): the *stretched walk*. The isotropic walk is run and each
step's in-plane displacement is mapped by A = R_θ diag(a1, a2) R_θᵀ (z untouched, so the
albedo, the depth transport and the boundary are those of the isotropic medium). In a
homogeneous medium the exits are then exactly A times the isotropic walk's (same random
stream: the z trajectory, hence every event, is unchanged), so the exit density is
R_iso(A⁻¹d)/(a1 a2): the exact counterpart of the tensor dipole with D1 = a1² D,
D2 = a2² D, Dz = D (:mod:`gensss.synth.anisotropy`, which uses a1 a2 = 1, a1/a2 = √ratio).
In a heterogeneous medium A is looked up at the voxel where each step starts.

Units: lengths in mm, coefficients in mm⁻¹. Normalization: by the power that *enters*
the material (the specular reflection at entry, ((η-1)/(η+1))² at normal incidence, is
reported separately), which is the convention of the dipole's R_d (Jensen et al. 2001:
R_d is the diffuse reflectance per unit incident flux that enters the medium).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from ..data import ScatteringData, offsets

__all__ = ["Profile", "simulate_profile", "simulate_data", "simulate_exits",
           "fresnel_dielectric", "halfspace_albedo_isotropic", "walk", "stretch_components"]

_TWO_PI = 2.0 * math.pi


def _generator(rng: Any, device: torch.device) -> torch.Generator:
    """A torch.Generator from ``rng`` (int seed, None, numpy Generator or torch.Generator)."""
    if isinstance(rng, torch.Generator):
        return rng
    if isinstance(rng, np.random.Generator):
        seed = int(rng.integers(0, 2**62))
    elif rng is None:
        seed = int(np.random.default_rng().integers(0, 2**62))
    elif isinstance(rng, (int, np.integer)) and not isinstance(rng, bool):
        seed = int(rng)
    else:
        raise TypeError(f"rng must be an int seed, None, a numpy or a torch Generator; got "
                        f"{type(rng).__name__}")
    g = torch.Generator(device=device)
    g.manual_seed(seed)
    return g


def fresnel_dielectric(cos_i: torch.Tensor, eta: float) -> torch.Tensor:
    """Unpolarized Fresnel reflectance leaving a medium of relative index ``eta``.

    Parameters
    ----------
    cos_i : Tensor of shape (P,)
        |cos| of the angle of incidence, measured inside the medium.
    eta : float
        n_inside / n_outside.

    Returns
    -------
    Tensor of shape (P,)
        Reflectance in [0, 1]; 1 beyond the critical angle (total internal reflection).
    """
    if eta == 1.0:
        return torch.zeros_like(cos_i)
    sin_t2 = eta * eta * (1.0 - cos_i * cos_i)
    tir = sin_t2 >= 1.0
    cos_t = torch.sqrt(torch.clamp(1.0 - sin_t2, min=0.0))
    rs = (eta * cos_i - cos_t) / (eta * cos_i + cos_t)
    rp = (cos_i - eta * cos_t) / (cos_i + eta * cos_t)
    r = 0.5 * (rs * rs + rp * rp)
    return torch.where(tir, torch.ones_like(r), r)


def _sample_hg(g: torch.Tensor, xi: torch.Tensor) -> torch.Tensor:
    """cos θ of Henyey–Greenstein with asymmetry ``g`` (per photon) by inversion."""
    small = g.abs() < 1e-4
    gs = torch.where(small, torch.ones_like(g), g)
    t = (1.0 - gs * gs) / (1.0 - gs + 2.0 * gs * xi)
    cos_hg = (1.0 + gs * gs - t * t) / (2.0 * gs)
    return torch.clamp(torch.where(small, 2.0 * xi - 1.0, cos_hg), -1.0, 1.0)


def _rotate(u: torch.Tensor, cos_t: torch.Tensor, phi: torch.Tensor) -> torch.Tensor:
    """New unit directions at polar angle acos(cos_t), azimuth phi about ``u`` (P, 3)."""
    sin_t = torch.sqrt(torch.clamp(1.0 - cos_t * cos_t, min=0.0))
    cp, sp = torch.cos(phi), torch.sin(phi)
    ux, uy, uz = u[:, 0], u[:, 1], u[:, 2]
    # The usual MCML formula divides by sqrt(1 - uz²); near the poles use the fixed frame.
    den = torch.sqrt(torch.clamp(1.0 - uz * uz, min=1e-300))
    polar = den < 1e-6
    nx = sin_t * (ux * uz * cp - uy * sp) / den + ux * cos_t
    ny = sin_t * (uy * uz * cp + ux * sp) / den + uy * cos_t
    nz = -sin_t * cp * den + uz * cos_t
    sgn = torch.sign(uz)
    nx = torch.where(polar, sin_t * cp, nx)
    ny = torch.where(polar, sin_t * sp, ny)
    nz = torch.where(polar, sgn * cos_t, nz)
    v = torch.stack([nx, ny, nz], dim=1)
    return v / v.norm(dim=1, keepdim=True)


@dataclass
class _Medium:
    """Voxel grid of coefficients, flattened for lookup; shapes (3, Z, H, W)."""

    sigma_t: torch.Tensor
    absorb_p: torch.Tensor      # sigma_a / sigma_t (0 where sigma_t = 0)
    g: torch.Tensor
    majorant: torch.Tensor      # (3,)
    pitch: float
    dz: float
    thickness: float            # math.inf for semi-infinite
    eta: float


def _as_grid(x: Any, name: str) -> np.ndarray:
    """Broadcast a coefficient to (3, Z, H, W): scalar, (3,), (H, W), (3, H, W), (3, Z, H, W)."""
    a = np.asarray(x, dtype=np.float64)
    if a.ndim == 0:
        a = np.full((3, 1, 1, 1), float(a))
    elif a.ndim == 1:
        if a.shape[0] != 3:
            raise ValueError(f"{name}: a 1-D coefficient must have 3 channels (R, G, B); got "
                             f"shape {a.shape}")
        a = a[:, None, None, None]
    elif a.ndim == 2:
        a = np.broadcast_to(a[None, None], (3, 1) + a.shape)
    elif a.ndim == 3:
        if a.shape[0] != 3:
            raise ValueError(f"{name}: a 3-D coefficient map must have shape (3, H, W); got "
                             f"{a.shape}")
        a = a[:, None]
    elif a.ndim == 4:
        if a.shape[0] != 3:
            raise ValueError(f"{name}: a voxel grid must have shape (3, Z, H, W); got {a.shape}")
    else:
        raise ValueError(f"{name}: expected a scalar, (3,), (H, W), (3, H, W) or (3, Z, H, W); "
                         f"got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: coefficients must be finite")
    return a


def _medium(sigma_a, sigma_s, g, *, pitch, dz, thickness, eta, device) -> _Medium:
    sa, ss, gg = (_as_grid(v, n) for v, n in ((sigma_a, "sigma_a"), (sigma_s, "sigma_s"),
                                              (g, "g")))
    shape = np.broadcast_shapes(sa.shape, ss.shape, gg.shape)
    if np.any(sa < 0) or np.any(ss < 0):
        raise ValueError("sigma_a and sigma_s must be non-negative (mm⁻¹)")
    if np.any(np.abs(gg) >= 1):
        raise ValueError("g must lie strictly inside (-1, 1)")
    if not (eta > 0 and math.isfinite(eta)):
        raise ValueError(f"eta must be a positive finite relative index, got {eta!r}")
    if thickness is None:
        thickness = math.inf
    if not thickness > 0:
        raise ValueError(f"thickness must be positive (mm) or None, got {thickness!r}")
    if not (pitch > 0 and dz > 0):
        raise ValueError(f"pitch_mm and dz_mm must be positive, got {pitch!r}, {dz!r}")
    sa, ss, gg = (np.array(np.broadcast_to(v, shape)) for v in (sa, ss, gg))
    st = sa + ss
    major = st.reshape(3, -1).max(axis=1)
    if np.any(major <= 0):
        raise ValueError("sigma_a + sigma_s is zero everywhere in some channel; nothing to "
                         "track")
    ap = np.divide(sa, st, out=np.zeros_like(st), where=st > 0)
    t = lambda v: torch.as_tensor(v, dtype=torch.float64, device=device)  # noqa: E731
    return _Medium(t(st), t(ap), t(gg), t(major), float(pitch), float(dz), float(thickness),
                   float(eta))


def stretch_components(stretch: Any, H: int = 1, W: int = 1) -> np.ndarray | None:
    """The in-plane step map A = (A Aᵀ)^{1/2} as components (a_xx, a_xy, a_yy), shape
    (3, H, W), from a log-stretch: a pair (c, s) of floats or a (2, H, W) map
    (:func:`gensss.synth.anisotropy.log_stretch`); None stays None."""
    if stretch is None:
        return None
    from .anisotropy import stretch_matrix
    a = np.asarray(stretch, dtype=np.float64)
    if a.shape == (2,):
        a = np.broadcast_to(a[:, None, None], (2, H, W))
    if a.ndim != 3 or a.shape[0] != 2 or a.shape[1:] not in ((1, 1), (H, W)):
        raise ValueError(f"stretch must be a log-stretch (c, s) or a (2, H, W) = (2, {H}, {W}) "
                         f"map; got shape {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError("stretch must be finite")
    return np.stack(stretch_matrix(a[0], a[1], 0.5))


@dataclass
class _Exits:
    """Photons that left through the top surface."""

    x: torch.Tensor       # (E,) exit position, mm
    y: torch.Tensor
    mu: torch.Tensor      # (E,) cos of the exit direction outside the material (> 0)
    source: torch.Tensor  # (E,) int64 index of the photon that left
    channel: torch.Tensor  # (E,) int64


@dataclass
class WalkResult:
    exits: _Exits
    n_absorbed: torch.Tensor     # (3,) per channel
    n_transmitted: torch.Tensor  # (3,)
    n_lost: torch.Tensor         # (3,) still alive after max_events
    n_photons: torch.Tensor      # (3,)
    n_events: int                # total tentative collisions (null ones included)
    detect: _Exits | None = None  # forced detection along the normal: x, y, mu = weight


def walk(x0: torch.Tensor, y0: torch.Tensor, channel: torch.Tensor, med: _Medium,
         gen: torch.Generator, *, max_events: int = 1_000_000,
         stretch: torch.Tensor | None = None, detect_normal: bool = False) -> WalkResult:
    """Track photons entering at (x0, y0, 0) along +z until they end; vectorized.

    Parameters
    ----------
    x0, y0 : Tensor of shape (P,), float64
        Entry points in mm (the sample's texel (0, 0) covers [0, pitch)²).
    channel : Tensor of shape (P,), int64
        Colour channel of each photon (0, 1, 2).
    med : _Medium
        The voxel grid.
    gen : torch.Generator
    max_events : int
        Tentative collisions per photon after which a photon still alive is counted lost.
    stretch : Tensor of shape (3, H, W) or (3, 1, 1), optional
        In-plane step map A as (a_xx, a_xy, a_yy) per texel (:func:`stretch_components`),
        looked up where each step starts; None: isotropic.
    detect_normal : bool
        Also score, at every scattering event at (x, y, z), the expected radiance it sends
        straight up out of the surface: p_HG(-d_z) exp(-sigma_t z) (homogeneous media only),
        returned in ``detect`` (``mu`` holds the weight). This *forced detection* estimates
        the exit radiance along the normal from every scattering, where counting the exits
        inside a cone sees a few per cent of them.
    """
    dev = x0.device
    P = x0.shape[0]
    Z, H, W = med.sigma_t.shape[1:]
    st_f, ap_f, g_f = med.sigma_t.reshape(-1), med.absorb_p.reshape(-1), med.g.reshape(-1)
    pos = torch.stack([x0, y0, torch.zeros_like(x0)], dim=1)
    d = torch.zeros((P, 3), dtype=torch.float64, device=dev)
    d[:, 2] = 1.0
    idx = torch.arange(P, device=dev)
    ch = channel.clone()
    out_x, out_y, out_mu, out_src, out_ch = [], [], [], [], []
    det_x, det_y, det_w, det_src, det_ch = [], [], [], [], []
    if detect_normal and med.sigma_t[0].numel() != 1:
        raise ValueError("detect_normal needs a homogeneous medium")
    n_abs = torch.zeros(3, dtype=torch.int64, device=dev)
    n_tr = torch.zeros(3, dtype=torch.int64, device=dev)
    events = 0
    step = 0
    finite = math.isfinite(med.thickness)

    def u01(n):
        # (0, 1]: -log never sees 0.
        return 1.0 - torch.rand(n, generator=gen, dtype=torch.float64, device=dev)

    if stretch is not None:
        sH, sW = stretch.shape[1:]
        a_f = stretch.reshape(3, -1)

    def advance(t):
        disp = t[:, None] * d
        if stretch is None:
            return pos + disp
        if sH * sW == 1:
            axx, axy, ayy = a_f[0, 0], a_f[1, 0], a_f[2, 0]
        else:
            jx = torch.clamp(torch.floor(pos[:, 0] / med.pitch), 0, sW - 1).long()
            jy = torch.clamp(torch.floor(pos[:, 1] / med.pitch), 0, sH - 1).long()
            j = jy * sW + jx
            axx, axy, ayy = a_f[0, j], a_f[1, j], a_f[2, j]
        mx = axx * disp[:, 0] + axy * disp[:, 1]
        my = axy * disp[:, 0] + ayy * disp[:, 1]
        return pos + torch.stack([mx, my, disp[:, 2]], dim=1)

    while idx.numel() > 0 and step < max_events:
        n = idx.numel()
        events += n
        step += 1
        s = -torch.log(u01(n)) / med.majorant[ch]
        new = advance(s)
        up = new[:, 2] < 0.0
        down = (new[:, 2] > med.thickness) if finite else torch.zeros_like(up)
        hit = up | down
        # Boundary hits: move to the surface, then Fresnel decides reflect or leave. The
        # free path is memoryless, so after a reflection the walk simply samples a new one.
        if bool(hit.any()):
            zb = torch.where(up, torch.zeros_like(s), torch.full_like(s, med.thickness))
            tb = (zb - pos[:, 2]) / torch.where(hit, d[:, 2], torch.ones_like(s))
            new = torch.where(hit[:, None], advance(tb), new)
            cos_i = d[:, 2].abs()
            fr = fresnel_dielectric(cos_i, med.eta)
            reflect = hit & (u01(n) <= fr)
            leave = hit & ~reflect
            d = torch.where(reflect[:, None], d * torch.tensor([1.0, 1.0, -1.0], device=dev,
                                                               dtype=torch.float64), d)
            lt = leave & up
            if bool(lt.any()):
                ci = cos_i[lt]
                mu_out = torch.sqrt(torch.clamp(1.0 - med.eta ** 2 * (1.0 - ci * ci), min=0.0))
                out_x.append(new[lt, 0])
                out_y.append(new[lt, 1])
                out_mu.append(mu_out)
                out_src.append(idx[lt])
                out_ch.append(ch[lt])
            lb = leave & down
            if bool(lb.any()):
                n_tr += torch.bincount(ch[lb], minlength=3)
        else:
            leave = torch.zeros_like(up)
        # Interior: real collision with probability sigma_t(x) / majorant (delta tracking).
        inside = ~hit
        ix = torch.clamp(torch.floor(new[:, 0] / med.pitch), 0, W - 1).long()
        iy = torch.clamp(torch.floor(new[:, 1] / med.pitch), 0, H - 1).long()
        iz = torch.clamp(torch.floor(new[:, 2] / med.dz), 0, Z - 1).long()
        flat = ((ch * Z + iz) * H + iy) * W + ix
        st = st_f[flat]
        xi = u01(n)
        real = inside & (xi * med.majorant[ch] <= st)
        absorbed = real & (u01(n) <= ap_f[flat])
        if bool(absorbed.any()):
            n_abs += torch.bincount(ch[absorbed], minlength=3)
        scat = real & ~absorbed
        if detect_normal and bool(scat.any()):
            gs = g_f[flat[scat]]
            cu = -d[scat, 2]                 # cosine between the flight and straight up
            ph = (1 - gs * gs) / (4 * math.pi * (1 + gs * gs - 2 * gs * cu) ** 1.5)
            det_x.append(new[scat, 0])
            det_y.append(new[scat, 1])
            det_w.append(ph * torch.exp(-st[scat] * new[scat, 2]))
            det_src.append(idx[scat])
            det_ch.append(ch[scat])
        if bool(scat.any()):
            ns = int(scat.sum())
            cos_t = _sample_hg(g_f[flat[scat]], u01(ns))
            phi = _TWO_PI * u01(ns)
            d[scat] = _rotate(d[scat], cos_t, phi)
        keep = ~(leave | absorbed)
        pos, d, idx, ch = new[keep], d[keep], idx[keep], ch[keep]
    n_lost = torch.bincount(ch, minlength=3)
    cat = lambda xs, dt: (torch.cat(xs) if xs else torch.zeros(0, dtype=dt, device=dev))  # noqa
    f64, i64 = torch.float64, torch.int64
    exits = _Exits(cat(out_x, f64), cat(out_y, f64), cat(out_mu, f64), cat(out_src, i64),
                   cat(out_ch, i64))
    det = None
    if detect_normal:
        det = _Exits(cat(det_x, f64), cat(det_y, f64), cat(det_w, f64), cat(det_src, i64),
                     cat(det_ch, i64))
    return WalkResult(exits, n_abs, n_tr, n_lost, torch.bincount(channel, minlength=3), events,
                      det)


@dataclass
class Profile:
    """Radial exit profile of a homogeneous slab lit at one point (per channel).

    Attributes
    ----------
    r_edges : ndarray of shape (B + 1,)
        Radial bin edges in mm.
    r : ndarray of shape (B,)
        Bin centres (mm).
    R_d, R_d_se : ndarray of shape (3, B)
        Exit power per unit area (mm⁻²) per unit entering power, and its standard error.
    L_normal, L_normal_se : ndarray of shape (3, B)
        Exit radiance within ``normal_cone_deg`` of the normal (per mm² per sr per unit
        entering power), what an orthographic camera looking straight down sees.
    L_fd, L_fd_se : ndarray of shape (3, B) or None
        The exit radiance exactly along the normal by forced detection (``forced_detection``
        = True): the annulus mean of L(r, mu = 1), with the standard error over photons.
    R_tot, R_tot_se : ndarray of shape (3,)
        Total diffuse reflectance (all radii) and its standard error.
    A, T, lost : ndarray of shape (3,)
        Absorbed, transmitted and lost fractions; R_tot + A + T + lost = 1 exactly.
    specular : float
        Reflection at entry, ((η-1)/(η+1))², not part of R_tot.
    n_photons : int
        Photons per channel.
    n_events : int
        Tentative collisions simulated (all channels), for throughput figures.
    """

    r_edges: np.ndarray
    r: np.ndarray
    R_d: np.ndarray
    R_d_se: np.ndarray
    L_normal: np.ndarray
    L_normal_se: np.ndarray
    R_tot: np.ndarray
    R_tot_se: np.ndarray
    A: np.ndarray
    T: np.ndarray
    lost: np.ndarray
    specular: float
    n_photons: int
    n_events: int
    normal_cone_deg: float
    L_fd: np.ndarray | None = None
    L_fd_se: np.ndarray | None = None


def _homogeneous_run(who: str, photons, sigma_a, sigma_s, g, thickness, eta, stretch, rng,
                     device):
    """The checked set-up of a homogeneous-slab run: (photons, device, generator, medium,
    stretch components or None, and as a float64 tensor or None)."""
    if int(photons) <= 0:
        raise ValueError(f"photons must be positive, got {photons!r}")
    dev = torch.device(device)
    gen = _generator(rng, dev)
    med = _medium(sigma_a, sigma_s, g, pitch=1.0, dz=1.0, thickness=thickness, eta=eta,
                  device=dev)
    if med.sigma_t.shape[1:] != (1, 1, 1):
        raise ValueError(f"{who} is for homogeneous slabs: give sigma_a, sigma_s, g "
                         "as scalars or (3,) per channel")
    A = stretch_components(stretch)
    A_t = None if A is None else torch.as_tensor(A, dtype=torch.float64, device=dev)
    return int(photons), dev, gen, med, A, A_t


def simulate_profile(sigma_a, sigma_s, g=0.0, *, eta: float = 1.0,
                     thickness: float | None = None, photons: int = 100_000,
                     r_edges=None, r_max: float | None = None, n_bins: int = 40,
                     normal_cone_deg: float = 15.0, beam_radius: float = 0.0,
                     batch: int = 1 << 18, stretch=None, forced_detection: bool = False,
                     pixel_grid: tuple[int, float] | None = None,
                     max_events: int = 1_000_000, device: str | torch.device = "cpu",
                     rng=None) -> Profile:
    """Monte Carlo radial profile and total diffuse reflectance of a homogeneous slab.

    Parameters
    ----------
    sigma_a, sigma_s : float or array_like of shape (3,)
        Absorption and scattering coefficients (mm⁻¹), per channel R, G, B.
    g : float or array_like of shape (3,)
        Henyey–Greenstein asymmetry. With ``g = 0`` and ``sigma_s = σ_s'`` the walk uses the
        reduced coefficients the dipole is written in.
    eta : float
        Relative index of the material to the outside (1 = matched).
    thickness : float or None
        Slab thickness in mm; None for a semi-infinite medium.
    photons : int
        Photons per channel.
    r_edges : array_like of shape (B + 1,), optional
        Radial bins (mm); default ``n_bins`` equal bins on [0, r_max], r_max = 10 mean free
        paths of the reduced transport, ``10 / (σ_a + σ_s(1-g))`` of the least dense channel.
    normal_cone_deg : float
        Half-angle of the cone about the normal counted by ``L_normal``.
    beam_radius : float
        0 for a pencil beam; else photons enter uniformly over a disk of this radius (mm),
        the beam a renderer's spot light makes (see :mod:`gensss.render.slab`).
    batch : int
        Photons tracked together (memory: about 200 bytes each).
    stretch : (c, s), optional
        Log-stretch of an oriented medium (:func:`gensss.synth.anisotropy.log_stretch`): the
        stretched walk (module notes), tallied by the elliptical radius |A⁻¹ x|, so that
        ``R_d`` is the density at points of that radius (det A = 1: the annuli keep their
        area). The same seed gives the isotropic walk's profile.
    forced_detection : bool
        Also estimate the normal exit radiance by forced detection (``L_fd``): unbiased for
        the exact normal direction, with far less noise than the cone count. Homogeneous
        slab; at an index mismatch the inside radiance is carried out by the Fresnel
        transmittance at normal incidence and divided by eta² (radiance over n² is
        conserved across the boundary).
    pixel_grid : (n, half_extent), optional
        Bin ``L_fd`` as a camera's image is binned: the surface is cut into n x n square
        pixels over [-half_extent, half_extent]² mm, a pixel belongs to the annulus of its
        *centre*, and a bin's value is the mean of its pixels
        (:func:`gensss.render.slab.radial_average`). Comparing this with a rendered image's
        radial average removes the pixel footprint from the comparison: both are the same
        functional of L(x, y, mu = 1).
    device : str or torch.device
    rng : int, None, numpy or torch Generator
        Seed; the only source of randomness.

    Returns
    -------
    Profile

    Notes
    -----
    Each photon ends exactly once, so the per-bin estimates are binomial fractions and their
    standard errors are sqrt(p (1 - p) / n) over the bin area. R_d(r) = counts / (n · π
    (r₁² − r₀²)); L_normal divides the photons leaving within the cone μ > μ₀ by n · area ·
    π (1 − μ₀²), the projected solid angle of the cone.
    """
    if not beam_radius >= 0:
        raise ValueError(f"beam_radius must be >= 0 (mm), got {beam_radius!r}")
    photons, dev, gen, med, A, A_t = _homogeneous_run(
        "simulate_profile", photons, sigma_a, sigma_s, g, thickness, eta, stretch, rng, device)
    if A is not None:
        from .anisotropy import stretch_matrix
        Ai = [float(v) for v in stretch_matrix(*np.asarray(stretch, float), -0.5)]
    if r_edges is None:
        sa = np.broadcast_to(np.asarray(sigma_a, float), (3,))
        ss = np.broadcast_to(np.asarray(sigma_s, float), (3,))
        gg = np.broadcast_to(np.asarray(g, float), (3,))
        if r_max is None:
            r_max = 10.0 / float(np.min(sa + ss * (1 - gg)))
        r_edges = np.linspace(0.0, float(r_max), int(n_bins) + 1)
    r_edges = np.asarray(r_edges, dtype=np.float64)
    if r_edges.ndim != 1 or r_edges.size < 2 or np.any(np.diff(r_edges) <= 0):
        raise ValueError("r_edges must be a strictly increasing 1-D array of at least 2 edges")
    mu0 = math.cos(math.radians(normal_cone_deg))
    B = r_edges.size - 1
    counts = np.zeros((3, B))
    counts_n = np.zeros((3, B))
    n_ref = np.zeros(3)
    n_abs = np.zeros(3)
    n_tr = np.zeros(3)
    n_lost = np.zeros(3)
    events = 0
    fd_sum = np.zeros((3, B))
    fd_sq = np.zeros((3, B))
    edges_t = torch.as_tensor(r_edges, device=dev)
    fd_area = math.pi * (r_edges[1:] ** 2 - r_edges[:-1] ** 2)
    if pixel_grid is not None:
        n_px, half = int(pixel_grid[0]), float(pixel_grid[1])
        if n_px < 1 or not half > 0:
            raise ValueError(f"pixel_grid must be (n >= 1, half_extent > 0), got {pixel_grid!r}")
        cpx = (np.arange(n_px) + 0.5) / n_px * 2 * half - half
        pb = np.searchsorted(r_edges, np.hypot(cpx[:, None], cpx[None, :]), side="right") - 1
        pb = np.where((pb >= 0) & (pb < B), pb, -1)
        fd_area = np.bincount(pb[pb >= 0], minlength=B) * (2 * half / n_px) ** 2
        pix_bin = torch.as_tensor(pb.ravel(), device=dev)
    total = 3 * photons
    done = 0
    # Photons are independent, so splitting into batches changes nothing but memory.
    while done < total:
        m = min(batch, total - done)
        ch = (torch.arange(done, done + m, device=dev) // photons).long()
        if beam_radius > 0:
            rho = beam_radius * torch.sqrt(torch.rand(m, generator=gen, dtype=torch.float64,
                                                      device=dev))
            phi = _TWO_PI * torch.rand(m, generator=gen, dtype=torch.float64, device=dev)
            x0, y0 = rho * torch.cos(phi), rho * torch.sin(phi)
        else:
            x0 = torch.zeros(m, dtype=torch.float64, device=dev)
            y0 = torch.zeros_like(x0)
        res = walk(x0, y0, ch, med, gen, max_events=max_events, stretch=A_t,
                   detect_normal=forced_detection)
        if forced_detection:
            # Per photon and bin sums, so the standard error is that of i.i.d. photons.
            f = res.detect
            fx, fy = f.x, f.y
            if A is not None:
                fx, fy = Ai[0] * f.x + Ai[1] * f.y, Ai[1] * f.x + Ai[2] * f.y
            if pixel_grid is None:
                fb = torch.bucketize(torch.sqrt(fx * fx + fy * fy), edges_t, right=True) - 1
            else:
                # pixel (row from y, column from x), then the annulus of its centre
                px_ = torch.floor((fx + half) / (2 * half) * n_px).long()
                py_ = torch.floor((fy + half) / (2 * half) * n_px).long()
                inside = (px_ >= 0) & (px_ < n_px) & (py_ >= 0) & (py_ < n_px)
                fb = torch.where(inside, pix_bin[(py_.clamp(0, n_px - 1) * n_px
                                                  + px_.clamp(0, n_px - 1))], -1)
            okf = (fb >= 0) & (fb < B)
            key = f.source[okf] * B + fb[okf]
            per = torch.bincount(key, weights=f.mu[okf], minlength=m * B).reshape(m, B)
            for c in range(3):
                sel = ch == c
                fd_sum[c] += per[sel].sum(0).cpu().numpy()
                fd_sq[c] += (per[sel] ** 2).sum(0).cpu().numpy()
        e = res.exits
        if A is None:
            rr = torch.sqrt(e.x * e.x + e.y * e.y)
        else:
            ux, uy = Ai[0] * e.x + Ai[1] * e.y, Ai[1] * e.x + Ai[2] * e.y
            rr = torch.sqrt(ux * ux + uy * uy)
        b = torch.bucketize(rr, edges_t, right=True) - 1
        ok = (b >= 0) & (b < B)
        flat = e.channel[ok] * B + b[ok]
        counts += torch.bincount(flat, minlength=3 * B).reshape(3, B).cpu().numpy()
        okn = ok & (e.mu > mu0)
        flat = e.channel[okn] * B + b[okn]
        counts_n += torch.bincount(flat, minlength=3 * B).reshape(3, B).cpu().numpy()
        n_ref += torch.bincount(e.channel, minlength=3).cpu().numpy()
        n_abs += res.n_absorbed.cpu().numpy()
        n_tr += res.n_transmitted.cpu().numpy()
        n_lost += res.n_lost.cpu().numpy()
        events += res.n_events
        done += m
    area = math.pi * (r_edges[1:] ** 2 - r_edges[:-1] ** 2)
    p = counts / photons
    pn = counts_n / photons
    omega = math.pi * (1.0 - mu0 * mu0)
    pr = n_ref / photons
    L_fd = L_fd_se = None
    if forced_detection:
        t_out = (1.0 - ((eta - 1.0) / (eta + 1.0)) ** 2) / (eta * eta)
        mean = fd_sum / photons
        var = np.maximum(fd_sq / photons - mean * mean, 0.0)
        with np.errstate(invalid="ignore", divide="ignore"):
            L_fd = t_out * mean / fd_area
            L_fd_se = t_out * np.sqrt(var / photons) / fd_area
    return Profile(
        r_edges=r_edges, r=0.5 * (r_edges[1:] + r_edges[:-1]),
        R_d=p / area, R_d_se=np.sqrt(p * (1 - p) / photons) / area,
        L_normal=pn / (area * omega), L_normal_se=np.sqrt(pn * (1 - pn) / photons) / (area * omega),
        R_tot=pr, R_tot_se=np.sqrt(pr * (1 - pr) / photons),
        A=n_abs / photons, T=n_tr / photons, lost=n_lost / photons,
        specular=((eta - 1.0) / (eta + 1.0)) ** 2, n_photons=photons, n_events=int(events),
        normal_cone_deg=float(normal_cone_deg), L_fd=L_fd, L_fd_se=L_fd_se)


def simulate_exits(sigma_a, sigma_s, g=0.0, *, eta: float = 1.0,
                   thickness: float | None = None, photons: int = 100_000, stretch=None,
                   batch: int = 1 << 18, max_events: int = 1_000_000,
                   device: str | torch.device = "cpu", rng=None) -> dict:
    """Exit points of a homogeneous slab lit by a pencil beam at the origin, for any tally.

    Parameters
    ----------
    sigma_a, sigma_s, g, eta, thickness, photons, batch, max_events, device, rng
        As in :func:`simulate_profile`.
    stretch : (c, s), optional
        Log-stretch of an oriented medium (the stretched walk).

    Returns
    -------
    dict
        ``x, y`` (E,) exit positions (mm), ``mu`` (E,) exit cosines outside, ``channel``
        (E,) int, ``n_photons`` per channel (int) and ``n_events``. A region's exit
        fraction is its count over ``n_photons`` (binomial: SE sqrt(p (1 - p) / n)).
    """
    photons, dev, gen, med, A, A_t = _homogeneous_run(
        "simulate_exits", photons, sigma_a, sigma_s, g, thickness, eta, stretch, rng, device)
    xs, ys, mus, chs = [], [], [], []
    events, done, total = 0, 0, 3 * photons
    while done < total:
        m = min(batch, total - done)
        ch = (torch.arange(done, done + m, device=dev) // photons).long()
        z = torch.zeros(m, dtype=torch.float64, device=dev)
        res = walk(z, z.clone(), ch, med, gen, max_events=max_events, stretch=A_t)
        xs.append(res.exits.x.cpu().numpy())
        ys.append(res.exits.y.cpu().numpy())
        mus.append(res.exits.mu.cpu().numpy())
        chs.append(res.exits.channel.cpu().numpy())
        events += res.n_events
        done += m
    return {"x": np.concatenate(xs), "y": np.concatenate(ys), "mu": np.concatenate(mus),
            "channel": np.concatenate(chs), "n_photons": photons, "n_events": int(events)}


def simulate_data(sigma_a, sigma_s, g=0.0, *, width: int, height: int, kernel: int,
                  pitch_mm: float = 0.5, dz_mm: float | None = None, eta: float = 1.0,
                  thickness: float | None = None, photons_per_texel: int = 1000,
                  batch: int = 1 << 18, max_events: int = 1_000_000,
                  device: str | torch.device = "cpu", rng=None, name: str = "mc",
                  stretch=None) -> ScatteringData:
    """Monte Carlo scattering data of a heterogeneous slab, lit texel by texel.

    Parameters
    ----------
    sigma_a, sigma_s, g : float, array_like of shape (3,), (H, W), (3, H, W) or (3, Z, H, W)
        Coefficients (mm⁻¹; g unitless) per channel and voxel. 2-D and 3-D maps are constant
        in depth; a (3, Z, H, W) grid has voxels ``dz_mm`` deep, its last layer extending down.
        Laterally the edge texels extend outwards (the lookup clamps), so light leaving the
        sample's footprint still travels in material; it is not tallied there (0 outside).
    width, height : int
        Sample size in texels; coefficient maps must match (H, W) = (height, width).
    kernel : int
        Odd kernel size k of the tally.
    pitch_mm : float
        Texel size (mm).
    dz_mm : float, optional
        Voxel depth; default ``pitch_mm``.
    eta : float
        Relative index at the top (and, for a finite slab, the bottom) surface.
    thickness : float or None
        Slab thickness (mm); None = semi-infinite.
    photons_per_texel : int
        Photons per incident texel and channel, entering uniformly over the texel.
    device, rng
        As in :func:`simulate_profile`.
    name : str
        Label of the returned data.
    stretch : (c, s) or ndarray of shape (2, H, W), optional
        Log-stretch of an oriented medium per texel (as ``MaterialMaps.stretch``): the
        stretched walk, with A looked up where each step starts.

    Returns
    -------
    ScatteringData
        ``values`` of shape (3, N, k*k), float64: the fraction of the power entering texel i
        that leaves through texel i + d. ``meta`` records the standard error per entry
        formula and the settings.
    """
    from ..data import _check_kernel
    k = _check_kernel(kernel)
    for nm, v in (("width", width), ("height", height), ("photons_per_texel",
                                                          photons_per_texel)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or int(v) <= 0:
            raise ValueError(f"{nm} must be a positive integer, got {v!r}")
    W, H, n_pt = int(width), int(height), int(photons_per_texel)
    dev = torch.device(device)
    gen = _generator(rng, dev)
    med = _medium(sigma_a, sigma_s, g, pitch=pitch_mm, dz=dz_mm or pitch_mm,
                  thickness=thickness, eta=eta, device=dev)
    gh, gw = med.sigma_t.shape[2:]
    if (gh, gw) not in ((1, 1), (H, W)):
        raise ValueError(f"coefficient maps have (H, W) = ({gh}, {gw}) but the sample is "
                         f"height={H}, width={W}")
    N, D, h = H * W, k * k, k // 2
    A = stretch_components(stretch, H, W)
    A_t = None if A is None else torch.as_tensor(A, dtype=torch.float64, device=dev)
    tally = torch.zeros(3 * N * D, dtype=torch.float64, device=dev)
    total = 3 * N * n_pt
    done = 0
    while done < total:
        m = min(batch, total - done)
        pid = torch.arange(done, done + m, device=dev)
        ch = pid // (N * n_pt)
        tex = (pid // n_pt) % N
        ty, tx = tex // W, tex % W
        ux = torch.rand(m, generator=gen, dtype=torch.float64, device=dev)
        uy = torch.rand(m, generator=gen, dtype=torch.float64, device=dev)
        x0 = (tx.double() + ux) * pitch_mm
        y0 = (ty.double() + uy) * pitch_mm
        res = walk(x0, y0, ch, med, gen, max_events=max_events, stretch=A_t)
        e = res.exits
        src = e.source  # position in this batch (walk numbers photons from 0)
        ox = torch.floor(e.x / pitch_mm).long()
        oy = torch.floor(e.y / pitch_mm).long()
        sx, sy = tx[src], ty[src]
        dx, dy = ox - sx, oy - sy
        ok = (ox >= 0) & (ox < W) & (oy >= 0) & (oy < H) & (dx.abs() <= h) & (dy.abs() <= h)
        j = (dy + h) * k + (dx + h)
        flat = (e.channel * N + tex[src]) * D + j
        tally += torch.bincount(flat[ok], minlength=3 * N * D).double()
        done += m
    values = (tally / n_pt).reshape(3, N, D).cpu().numpy()
    meta = {"source": "gensss.synth.montecarlo.simulate_data", "photons_per_texel": n_pt,
            "eta": float(eta), "thickness_mm": None if thickness is None else float(thickness),
            "standard_error": "sqrt(v (1 - v) / photons_per_texel) per entry",
            "normalization": "power entering the material (entry specular reflection excluded)"}
    assert offsets(k).shape[0] == D
    return ScatteringData(values, width=W, height=H, kernel=k, pitch_mm=float(pitch_mm),
                          name=name, meta=meta)


def halfspace_albedo_isotropic(albedo: float, mu0: float = 1.0, n_nodes: int = 64) -> float:
    """Exact diffuse reflectance of an index-matched half-space with isotropic scattering.

    The reference the walk is tested against (no diffusion approximation): for single-
    scattering albedo a and a collimated beam at cos θ = mu0, the reflected fraction is
    1 − H(mu0) √(1 − a), with Chandrasekhar's H-function (Chandrasekhar 1960, Radiative
    Transfer, §§ 44–47).

    Parameters
    ----------
    albedo : float
        σ_s / (σ_a + σ_s), in (0, 1].
    mu0 : float
        Cosine of the angle of incidence.
    n_nodes : int
        Gauss–Legendre nodes on [0, 1] for the H-function's integral equation.

    Returns
    -------
    float

    Notes
    -----
    H solves 1/H(μ) = √(1−a) + (a/2) ∫₀¹ μ' H(μ') / (μ + μ') dμ', iterated to convergence.
    """
    a = float(albedo)
    if not 0 < a <= 1:
        raise ValueError(f"albedo must lie in (0, 1], got {albedo!r}")
    x, w = np.polynomial.legendre.leggauss(int(n_nodes))
    mu, wt = 0.5 * (x + 1), 0.5 * w
    s = math.sqrt(1 - a)
    H = np.ones_like(mu)
    for _ in range(10_000):
        Hn = 1.0 / (s + 0.5 * a * (wt * mu * H / (mu[:, None] + mu[None, :])).sum(axis=1))
        if np.max(np.abs(Hn - H)) < 1e-13:
            H = Hn
            break
        H = Hn
    H0 = 1.0 / (s + 0.5 * a * np.sum(wt * mu * H / (mu0 + mu)))
    return float(1.0 - H0 * s)
