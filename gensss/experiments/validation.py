"""Data of the book's validation plots: the dipole vs our Monte Carlo vs Mitsuba's volpath.

The dipole (:mod:`gensss.synth.dipole`) is the model every synthetic data set is built
from; it is an approximation, and this is where its error is measured against two exact
(unbiased, noisy) transport estimators that share no code: the torch random walk of
:mod:`gensss.synth.montecarlo` and Mitsuba 3 (:mod:`gensss.render.slab`).

Three comparisons per material, all on a homogeneous slab with reduced coefficients (g = 0,
σ_s = σ_s'):

1. *Profile*, pencil beam, matched index: R_d(r) from the dipole (averaged over each
   annulus) and from the Monte Carlo.
2. *Renderer*, matched index, the finite beam a spot light makes: exit radiance along the
   normal from Mitsuba and from the Monte Carlo (same beam), and R_tot from all three.
3. *Boundary*, the material's own index η (Fresnel at the top): R_tot and R_d(r) from the
   dipole and the Monte Carlo (Mitsuba's null boundary cannot do this).

How Mitsuba and the Monte Carlo are compared (comparison 2). Both estimate the exit radiance
exactly along the normal, L(x, μ = 1), and both must be reduced to radial bins by the same
functional of it. Mitsuba's image is averaged over the pixels whose *centres* fall in each
annulus (:func:`gensss.render.slab.radial_average`); the Monte Carlo is tallied on the same
pixel grid (``pixel_grid``), by *forced detection*: every scattering event at depth z scores
p(→ up) e^{−σ_t z}, the radiance it sends straight up (:func:`simulate_profile`,
``forced_detection``). Two earlier shortcuts made the two disagree by up to 15 standard
errors although the physics agrees: (i) the Monte Carlo counted exits inside a 10° cone,
which sees ~3 % of the photons, so far bins held 0-3 photons and their binomial standard
error sqrt(p̂(1 − p̂)/n) was 0 or far too small (every |z| > 5 was such a bin); (ii) the
Monte Carlo binned exact radii while the image bins pixel centres, which moves the bin that
holds the beam's edge by about 5 % (pixels straddling a kink in the profile). With the same
footprint and forced detection they agree within noise (``tests/render/test_slab.py``).
Mitsuba's standard error is the spread over ``seeds`` independent renders, so the scales
use many seeds of few samples (a t distribution with >= 11 degrees of freedom is close to
normal). Mitsuba renders each channel with grey coefficients (``per_channel``): in an RGB
variant volpath draws each free flight with one channel's sigma_t and weights the others by
transmittance over that pdf, which for skin (sigma_t 0.77-1.49 per mm) makes the red
channel's estimates heavy-tailed (measured at standard scale on skin1: max |z| 7.1 and 10 %
of bins beyond 3 with RGB media, 4.0 and 6 % with per-channel renders). What remains is
Mitsuba's own rare-event noise in the far bins (a camera path must wander into the 1 mm
beam to be lit), whose spread over seeds understates its error a little (mean z -0.4);
R_tot agrees within 2 standard errors.
"""

from __future__ import annotations

import time
import warnings

import numpy as np

from ..synth import dipole
from ..synth.montecarlo import simulate_profile
from .settings import settings

__all__ = ["dipole_vs_mc_vs_mitsuba"]

def _annulus_mean(f, edges: np.ndarray, n: int = 16) -> np.ndarray:
    """Area-weighted mean of f(r) (returns (3, len(r))) over each annulus, Gauss–Legendre."""
    x, w = np.polynomial.legendre.leggauss(n)
    a, b = edges[:-1], edges[1:]
    r = 0.5 * (b - a)[:, None] * (x[None] + 1) + a[:, None]          # (B, n)
    wr = 0.5 * (b - a)[:, None] * w[None] * r                          # ∫ f r dr weights
    vals = f(r.ravel()).reshape(3, *r.shape)
    return (vals * wr).sum(-1) / (0.5 * (b * b - a * a))


def _material(name: str) -> tuple[np.ndarray, np.ndarray, float]:
    try:
        m = dipole.JENSEN_COEFFICIENTS[name]
    except KeyError:
        raise ValueError(f"material {name!r} is not one of "
                         f"{', '.join(dipole.JENSEN_COEFFICIENTS)}") from None
    return np.asarray(m["sigma_a"], float), np.asarray(m["sigma_s"], float), float(m["eta"])


def dipole_vs_mc_vs_mitsuba(scale: str | None = None, materials=None, *, mitsuba: bool = True,
                            beam_radius: float = 1.0, rng: int = 0) -> dict:
    """Radial profiles and total diffuse reflectance from the dipole, Monte Carlo and Mitsuba.

    Parameters
    ----------
    scale : {"smoke", "standard", "paper"}, optional
        Work size (``settings("validation", scale)``); default :func:`gensss.scale.current`.
    materials : sequence of str, optional
        Jensen materials (:data:`gensss.synth.dipole.JENSEN_COEFFICIENTS`); default by scale.
    mitsuba : bool
        Render with Mitsuba where the scale lists the material (and Mitsuba is installed).
    beam_radius : float
        Radius (mm) of the spot-light beam of comparison 2.
    rng : int
        Base seed of every stochastic estimate.

    Returns
    -------
    dict
        ``{"scale", "materials": {name: result}, "notes": [str]}``; each result holds
        ``sigma_a, sigma_s`` (3,), ``eta``, and

        - ``profile``: ``r_mm`` (B,), ``r_edges`` (B+1,), ``dipole``, ``mc``, ``mc_se``
          (3, B) in mm⁻² (pencil beam, η = 1), ``rel_err_dipole`` (3, B) = dipole/mc − 1;
        - ``R_tot``: ``dipole``, ``mc``, ``mc_se``, ``mitsuba``, ``mitsuba_se`` (3,) (η = 1;
          Mitsuba entries None when not rendered);
        - ``beam``: ``radius_mm``, ``r_mm``, ``mc``, ``mc_se``, ``mitsuba``, ``mitsuba_se``
          (3, B) normal exit radiance (mm⁻² sr⁻¹; the Monte Carlo by forced detection on the
          image's pixel grid), ``z`` = (mitsuba − mc)/combined SE, and ``mc_cone``,
          ``mc_cone_se`` the older 10° cone count with its binomial SE;
        - ``fresnel``: ``eta``, ``R_tot_dipole``, ``R_tot_mc``, ``R_tot_mc_se`` (3,),
          ``dipole``, ``mc``, ``mc_se`` (3, B) at the material's index;
        - ``seconds``: wall time per method; ``mc_events`` for throughput.
    """
    cfg = settings("validation", scale)
    sc = cfg["scale"]
    names = tuple(materials) if materials is not None else cfg["materials"]
    notes: list[str] = []
    out = {"scale": sc, "materials": {}, "notes": notes}
    render = None
    if mitsuba:
        try:
            from ..render import slab as render
            from ..render import variants
        except ImportError as exc:
            notes.append(f"Mitsuba not available: {exc}")
            render = None
    for k, name in enumerate(names):
        sa, ss, eta = _material(name)
        seed = rng + 1000 * k
        res: dict = {"sigma_a": sa, "sigma_s": ss, "eta": eta, "seconds": {}}
        mfp = 1.0 / float(np.min(sa + ss))
        edges = np.linspace(0.0, 10.0 * mfp, cfg["n_bins"] + 1)
        n = cfg["photons"]
        t = time.perf_counter()
        p = simulate_profile(sa, ss, 0.0, eta=1.0, photons=n, r_edges=edges, rng=seed)
        pf = simulate_profile(sa, ss, 0.0, eta=eta, photons=n, r_edges=edges, rng=seed + 1)
        res["seconds"]["mc"] = time.perf_counter() - t
        events = p.n_events + pf.n_events

        def rd(r, e=1.0, sa=sa, ss=ss):
            return dipole.diffuse_reflectance(r[None], sa[:, None], ss[:, None], e)

        dip = _annulus_mean(rd, edges)
        with np.errstate(divide="ignore", invalid="ignore"):
            rel = np.where(p.R_d > 0, dip / p.R_d - 1, np.nan)
        res["profile"] = {"r_mm": p.r, "r_edges": edges, "dipole": dip, "mc": p.R_d,
                          "mc_se": p.R_d_se, "rel_err_dipole": rel}
        res["R_tot"] = {"dipole": dipole.total_reflectance(sa, ss, 1.0), "mc": p.R_tot,
                        "mc_se": p.R_tot_se, "mitsuba": None, "mitsuba_se": None}
        res["fresnel"] = {"eta": eta, "R_tot_dipole": dipole.total_reflectance(sa, ss, eta),
                          "R_tot_mc": pf.R_tot, "R_tot_mc_se": pf.R_tot_se,
                          "dipole": _annulus_mean(lambda r, e=eta: rd(r, e), edges), "mc": pf.R_d,
                          "mc_se": pf.R_d_se}
        beam = {"radius_mm": beam_radius, "mitsuba": None, "mitsuba_se": None, "z": None}
        if render is not None and name in cfg["mitsuba"]:
            # The scalar fallback warns; keep the warning as a note of the result rather
            # than letting it escape from a function whose output is data.
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always", variants.SlowVariantWarning)
                variant = variants.choose()
            notes.extend(str(w.message) for w in caught)
            t = time.perf_counter()
            m = render.render_slab(sa, ss, 0.0, r_edges=edges, resolution=cfg["resolution"],
                                   spp=cfg["spp"], irr_spp=cfg["irr_spp"], seeds=cfg["seeds"],
                                   beam_radius=beam_radius, variant=variant, rng=seed,
                                   per_channel=True)
            res["seconds"]["mitsuba"] = time.perf_counter() - t
            t = time.perf_counter()
            pb = simulate_profile(sa, ss, 0.0, eta=1.0, photons=n, r_edges=edges,
                                  thickness=m.settings["depth_mm"], beam_radius=beam_radius,
                                  normal_cone_deg=10.0, forced_detection=True,
                                  pixel_grid=(m.settings["resolution"],
                                              m.settings["half_extent_mm"]), rng=seed + 2)
            res["seconds"]["mc"] += time.perf_counter() - t
            events += pb.n_events
            se = np.hypot(m.L_normal_se, pb.L_fd_se)
            with np.errstate(divide="ignore", invalid="ignore"):
                z = np.where(se > 0, (m.L_normal - pb.L_fd) / se, np.nan)
            beam.update(r_mm=m.r, mc=pb.L_fd, mc_se=pb.L_fd_se, mitsuba=m.L_normal,
                        mitsuba_se=m.L_normal_se, z=z, variant=m.variant,
                        pixel_mm=m.settings["pixel_mm"], seeds=m.settings["seeds"],
                        mc_cone=pb.L_normal, mc_cone_se=pb.L_normal_se,
                        estimator="forced detection on the camera's pixel grid")
            res["R_tot"]["mitsuba"] = m.R_tot
            res["R_tot"]["mitsuba_se"] = m.R_tot_se
            res["R_tot"]["mc_finite_slab"] = pb.R_tot
            res["R_tot"]["mc_finite_slab_se"] = pb.R_tot_se
        res["beam"] = beam
        res["mc_events"] = int(events)
        out["materials"][name] = res
    return out
