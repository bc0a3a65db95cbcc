"""A homogeneous slab rendered with Mitsuba 3's ``volpath``: radial exit profile and total
diffuse reflectance, the independent check of :mod:`gensss.synth.montecarlo`.

Scene (world z up, lengths in mm, the slab's top face at z = 0):

- a ``cube`` with a ``null`` BSDF (index-matched boundary) holding a ``homogeneous`` medium
  with per-channel ``sigma_t = σ_a + σ_s`` and ``albedo = σ_s / σ_t``, HG phase ``g``;
- a ``spot`` light far above the surface pointing straight down, cut off so that it lights
  a disk of radius ``beam_radius`` uniformly at (within a fraction of a degree) normal
  incidence. A pencil beam would be the textbook set-up, but ``volpath`` traces from the
  camera and reaches a point light only by next-event estimation from points inside the lit
  cone, so a pencil beam renders black; the finite beam is simulated identically by the
  Monte Carlo (``beam_radius``) and convolved into the dipole;
- for the profile, an ``orthographic`` camera looking straight down: a pixel sees the exit
  radiance along the normal, L(r, μ = 1);
- for the total diffuse reflectance, the same slab under a ``constant`` unit environment seen
  along the normal (reciprocity: that radiance is R_tot for a normally incident beam). The
  slab is made deep and wide enough (20 diffusion lengths 1/σ_tr) that light entering its
  sides and bottom does not reach the imaged centre;
- the incident power is calibrated in the same units by a third render: the same spot on a
  white Lambertian plane seen by the orthographic camera, whose radiance summed over the
  image times π is the power that arrived.

Independent seeds give independent renders; the standard errors are the spread of the
per-seed estimates divided by √(seeds): use many seeds of few samples (>= 12) so that this
estimate has enough degrees of freedom to be trusted at 3-5 standard errors.

Comparing with the Monte Carlo: a pixel holds the mean of L(x, μ = 1) over its square and
:func:`radial_average` assigns it to the annulus of its centre, so the Monte Carlo must be
tallied the same way (``simulate_profile(..., forced_detection=True, pixel_grid=(resolution,
half_extent_mm))``); an exact-radius tally differs by ~5 % in the bin holding the beam's edge
(``tests/render/test_slab.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .variants import use

__all__ = ["SlabRender", "render_slab", "radial_average"]


@dataclass
class SlabRender:
    """Mitsuba estimates for a homogeneous slab lit at one point (per channel R, G, B).

    Attributes
    ----------
    r_edges : ndarray of shape (B + 1,)
        Radial bin edges (mm).
    r : ndarray of shape (B,)
        Bin centres (mm).
    L_normal, L_normal_se : ndarray of shape (3, B)
        Exit radiance along the normal per unit incident power (mm⁻² sr⁻¹), and its standard
        error over seeds.
    R_tot, R_tot_se : ndarray of shape (3,)
        Power leaving the top face over incident power, and its standard error.
    power_in : ndarray of shape (3,)
        Calibrated incident power (Mitsuba units).
    variant : str
    settings : dict
    """

    r_edges: np.ndarray
    r: np.ndarray
    L_normal: np.ndarray
    L_normal_se: np.ndarray
    R_tot: np.ndarray
    R_tot_se: np.ndarray
    power_in: np.ndarray
    variant: str
    settings: dict = field(default_factory=dict)


def radial_average(image: np.ndarray, half_extent: float, r_edges: np.ndarray) -> np.ndarray:
    """Mean of an image centred on the beam over annuli.

    Parameters
    ----------
    image : ndarray of shape (n, n, 3)
        Pixel values; the image spans [-half_extent, half_extent]² mm about the beam.
    half_extent : float
        Half the side of the imaged square (mm).
    r_edges : ndarray of shape (B + 1,)
        Annulus edges (mm).

    Returns
    -------
    ndarray of shape (3, B)
        Mean over the pixels whose centres fall in each annulus (NaN for an empty annulus).
    """
    n = image.shape[0]
    c = (np.arange(n) + 0.5) / n * 2 * half_extent - half_extent
    rr = np.hypot(c[:, None], c[None, :]).ravel()
    b = np.searchsorted(r_edges, rr, side="right") - 1
    B = r_edges.size - 1
    ok = (b >= 0) & (b < B)
    cnt = np.bincount(b[ok], minlength=B).astype(float)
    out = np.empty((3, B))
    for ch in range(3):
        s = np.bincount(b[ok], weights=image[..., ch].ravel()[ok], minlength=B)
        with np.errstate(invalid="ignore", divide="ignore"):
            out[ch] = s / cnt
    return out


def _rgb(v) -> dict:
    return {"type": "rgb", "value": [float(x) for x in np.broadcast_to(v, (3,))]}


def _spot(mi, height: float, cutoff_deg: float) -> dict:
    T = mi.ScalarTransform4f
    # beam_width just under the cut-off: Mitsuba ramps the intensity down linearly between
    # the two, and a sharp edge is what the Monte Carlo's uniform disk models.
    return {"type": "spot", "intensity": _rgb(1.0), "cutoff_angle": float(cutoff_deg),
            "beam_width": 0.999 * float(cutoff_deg),
            "to_world": T().look_at(origin=[0, 0, height], target=[0, 0, 0], up=[0, 1, 0])}


def _ortho(mi, half: float, n: int, spp: int) -> dict:
    T = mi.ScalarTransform4f
    # Orthographic camera space spans [-1, 1]² before to_world, so the scale is the half
    # extent of the imaged square.
    return {"type": "orthographic",
            "to_world": T().look_at(origin=[0, 0, 50.0], target=[0, 0, 0], up=[0, 1, 0])
            @ T().scale([half, half, 1.0]),
            "near_clip": 1.0, "far_clip": 1000.0,
            "film": {"type": "hdrfilm", "width": int(n), "height": int(n),
                     "rfilter": {"type": "box"}, "pixel_format": "rgb"},
            "sampler": {"type": "independent", "sample_count": int(spp)}}


def _slab(mi, sigma_a, sigma_s, g, half_width: float, depth: float) -> dict:
    T = mi.ScalarTransform4f
    sa = np.broadcast_to(np.asarray(sigma_a, float), (3,))
    ss = np.broadcast_to(np.asarray(sigma_s, float), (3,))
    st = sa + ss
    return {"type": "cube",
            "to_world": T().translate([0, 0, -depth / 2]) @ T().scale(
                [half_width, half_width, depth / 2]),
            "bsdf": {"type": "null"},
            # Mitsuba parses an RGB sigma_t as a bounded (reflectance) spectrum: pass it
            # normalized to [0, 1] and carry the magnitude in ``scale``.
            "interior": {"type": "homogeneous", "sigma_t": _rgb(st / st.max()),
                         "albedo": _rgb(ss / st), "scale": float(st.max()),
                         "phase": {"type": "hg", "g": float(g)}}}


def render_slab(sigma_a, sigma_s, g: float = 0.0, *, r_edges=None, r_max: float | None = None,
                n_bins: int = 20, depth: float | None = None, half_width: float | None = None,
                resolution: int = 128, spp: int = 16, irr_spp: int = 1 << 14, seeds: int = 16,
                beam_radius: float = 1.0, light_distance: float = 200.0, max_depth: int = -1,
                variant: str | None = None, rng=None, per_channel: bool = False) -> SlabRender:
    """Render a homogeneous, index-matched slab with ``volpath``; profile and R_tot.

    Parameters
    ----------
    sigma_a, sigma_s : float or array_like of shape (3,)
        Coefficients (mm⁻¹) per channel.
    g : float
        HG asymmetry (one value for all channels: Mitsuba's ``hg`` phase is not spectral).
    r_edges : array_like of shape (B + 1,), optional
        Radial bins (mm); default ``n_bins`` equal bins on [0, r_max], r_max = 10 transport
        mean free paths of the least dense channel.
    depth, half_width : float, optional
        Slab depth and lateral half width (mm); default max(30 transport mean free paths,
        20 / σ_tr) of the least absorbing channel, so that light lost through (or entering by)
        the sides and the bottom is e⁻²⁰ of the signal, far below the noise.
    resolution, spp : int
        Orthographic image size (pixels over [-r_max, r_max]²) and samples per pixel.
    irr_spp : int
        Camera samples per seed of the R_tot render.
    seeds : int
        Independent renders; ≥ 2 for a standard error.
    beam_radius : float
        Radius (mm) of the uniformly lit disk at the surface.
    light_distance : float
        Height of the spot above the surface (mm); the largest angle of incidence is
        atan(beam_radius / light_distance).
    max_depth : int
        ``volpath`` path length limit (-1: unbounded, Russian roulette ends paths).
    variant : str, optional
        Mitsuba variant; default :func:`gensss.render.choose`.
    rng : int, optional
        Base seed; seed ``rng + s`` renders the s-th estimate.
    per_channel : bool
        Render each colour channel separately with grey coefficients (3 renders). In an RGB
        variant ``volpath`` samples each free flight with the sigma_t of one channel drawn
        at random and weights the others by their transmittance over that pdf; where the
        channels' sigma_t differ (skin: 0.77 to 1.49 per mm) those weights grow
        exponentially along long paths, so the per-pixel estimates of the least dense
        channel are heavy-tailed: still unbiased, but a mean and spread over a few seeds
        then sit below the truth by several of their own standard errors. Grey media have
        weight 1 exactly.

    Returns
    -------
    SlabRender
    """
    if per_channel:
        sa3 = np.broadcast_to(np.asarray(sigma_a, float), (3,))
        ss3 = np.broadcast_to(np.asarray(sigma_s, float), (3,))
        sp3 = ss3 * (1 - g)
        mfp3 = 1.0 / float(np.min(sa3 + sp3))
        tr3 = np.sqrt(3 * sa3 * (sa3 + sp3))
        big3 = max(30.0 * mfp3, 20.0 / float(np.min(tr3)) if np.all(tr3 > 0) else math.inf)
        if r_edges is None:
            r_edges = np.linspace(0.0, 10.0 * mfp3 if r_max is None else float(r_max),
                                  int(n_bins) + 1)
        kw = dict(r_edges=r_edges, depth=big3 if depth is None else depth,
                  half_width=big3 if half_width is None else half_width,
                  resolution=resolution, spp=spp, irr_spp=irr_spp, seeds=seeds,
                  beam_radius=beam_radius, light_distance=light_distance,
                  max_depth=max_depth, variant=variant)
        parts = [render_slab(float(sa3[c]), float(ss3[c]), g, rng=None if rng is None else
                             int(rng) + 7919 * c, **kw) for c in range(3)]
        pick = lambda nm: np.stack([getattr(q, nm)[c] for c, q in enumerate(parts)])  # noqa
        st = dict(parts[0].settings, per_channel=True)
        return SlabRender(r_edges=parts[0].r_edges, r=parts[0].r, L_normal=pick("L_normal"),
                          L_normal_se=pick("L_normal_se"), R_tot=pick("R_tot"),
                          R_tot_se=pick("R_tot_se"), power_in=pick("power_in"),
                          variant=parts[0].variant, settings=st)
    if int(seeds) < 2:
        raise ValueError(f"seeds must be at least 2 to estimate a standard error, got {seeds!r}")
    if not (beam_radius > 0 and light_distance > 10 * beam_radius):
        raise ValueError(f"need beam_radius > 0 and light_distance > 10 beam_radius for "
                         f"near-normal incidence; got {beam_radius!r}, {light_distance!r}")
    cutoff_deg = math.degrees(math.atan(beam_radius / light_distance))
    mi = use(variant)
    base = 0 if rng is None else int(rng)
    sa = np.broadcast_to(np.asarray(sigma_a, float), (3,))
    ss = np.broadcast_to(np.asarray(sigma_s, float), (3,))
    if np.any(sa < 0) or np.any(ss < 0) or np.any(sa + ss <= 0):
        raise ValueError("sigma_a, sigma_s must be non-negative with a positive sum per channel")
    mfp = 1.0 / float(np.min(sa + ss * (1 - g)))
    if r_edges is None:
        r_max = 10.0 * mfp if r_max is None else float(r_max)
        r_edges = np.linspace(0.0, r_max, int(n_bins) + 1)
    r_edges = np.asarray(r_edges, dtype=np.float64)
    r_max = float(r_edges[-1])
    sp = ss * (1 - g)
    sig_tr = float(np.min(np.sqrt(3 * sa * (sa + sp))))
    big = max(30.0 * mfp, 20.0 / sig_tr if sig_tr > 0 else math.inf)
    if not math.isfinite(big) and (depth is None or half_width is None):
        raise ValueError("a non-absorbing channel (sigma_a = 0) needs explicit depth and "
                         "half_width")
    depth = big if depth is None else float(depth)
    half_width = big if half_width is None else float(half_width)
    T = mi.ScalarTransform4f
    integ = {"type": "volpath", "max_depth": int(max_depth)}

    # Profile: orthographic camera over [-r_max, r_max]².
    prof_scene = mi.load_dict({"type": "scene", "integrator": integ,
                               "sensor": _ortho(mi, r_max, resolution, spp),
                               "light": _spot(mi, light_distance, cutoff_deg),
                               "slab": _slab(mi, sa, ss, g, half_width, depth)})
    # R_tot by reciprocity: the normal radiance of the slab under uniform unit radiance from
    # every direction equals the total diffuse reflectance for a normally incident beam
    # (Helmholtz reciprocity of the BSSRDF), and a camera path only has to escape to count,
    # which is far less noisy than waiting for it to find the beam.
    rt_res = 8
    irr_scene = mi.load_dict({
        "type": "scene", "integrator": integ,
        "sensor": _ortho(mi, 0.5 * mfp, rt_res, max(1, int(irr_spp) // rt_res ** 2)),
        "env": {"type": "constant", "radiance": _rgb(1.0)},
        "slab": _slab(mi, sa, ss, g, half_width, depth)})
    # Calibration: the spot on a white Lambertian plane; Σ L · pixel area · π = power.
    cal_half = 1.25 * beam_radius
    cal_scene = mi.load_dict({
        "type": "scene", "integrator": {"type": "direct"},
        "sensor": _ortho(mi, cal_half, 64, max(16, spp)),
        "light": _spot(mi, light_distance, cutoff_deg),
        "plane": {"type": "rectangle", "to_world": T().scale([10 * cal_half] * 2 + [1.0]),
                  "bsdf": {"type": "diffuse", "reflectance": _rgb(1.0)}}})

    L_runs, R_runs, P_runs = [], [], []
    for s in range(int(seeds)):
        cal = np.asarray(mi.render(cal_scene, seed=base + s), dtype=np.float64)
        pix_area = (2 * cal_half / cal.shape[0]) ** 2
        power = cal.reshape(-1, 3).sum(axis=0) * pix_area * math.pi
        img = np.asarray(mi.render(prof_scene, seed=base + s), dtype=np.float64)
        irr = np.asarray(mi.render(irr_scene, seed=base + s), dtype=np.float64)
        irr = irr.reshape(-1, 3).mean(axis=0)
        P_runs.append(power)
        L_runs.append(radial_average(img, r_max, r_edges) / power[:, None])
        R_runs.append(irr)
    L_runs, R_runs, P_runs = np.array(L_runs), np.array(R_runs), np.array(P_runs)
    n = float(seeds)
    # The calibration is shared by the profile and R_tot of one seed; its noise (a direct-
    # lighting render of a flat plane) is far below theirs and is folded into the spread.
    return SlabRender(
        r_edges=r_edges, r=0.5 * (r_edges[1:] + r_edges[:-1]),
        L_normal=L_runs.mean(0), L_normal_se=L_runs.std(0, ddof=1) / math.sqrt(n),
        R_tot=R_runs.mean(0), R_tot_se=R_runs.std(0, ddof=1) / math.sqrt(n),
        power_in=P_runs.mean(0), variant=mi.variant(),
        settings={"depth_mm": depth, "half_width_mm": half_width, "resolution": resolution,
                  "spp": spp, "irr_spp": irr_spp, "seeds": int(seeds), "g": float(g),
                  "beam_radius_mm": float(beam_radius), "light_distance_mm": float(light_distance),
                  "pixel_mm": 2 * r_max / resolution, "half_extent_mm": r_max})
