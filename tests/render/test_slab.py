"""Mitsuba volpath slab vs our Monte Carlo on the same slab: statistical agreement."""

import numpy as np
import pytest

from gensss.synth.montecarlo import simulate_profile

pytestmark = pytest.mark.mitsuba

SIGMA_A = [0.1, 0.05, 0.3]
SIGMA_S = [0.9, 0.95, 0.7]
# Statistics. Mitsuba's standard error is the spread of 12 independent renders (t with 11
# degrees of freedom); the Monte Carlo's, by forced detection, that of 100k i.i.d. photons
# (normal, and 2-4 times smaller). Under agreement each z is close to t(11): P(|z| > 4.5) is
# about 1e-3, so over the 24 bins a false alarm has probability ~2 %, and at most 2 bins
# beyond 3 (expected 0.3) -- with fixed seeds a failure is reproducible, not bad luck.
Z = 4.5
RES, R_MAX = 48, 6.0


@pytest.fixture(scope="module")
def slab_pair(request):
    from gensss.render import variants
    from gensss.render.slab import render_slab

    out, mc = {}, {}

    def get(variant):
        if variant not in out:
            if not variants.available(variant):
                pytest.skip(f"Mitsuba variant {variant} is not usable on this machine")
            m = render_slab(SIGMA_A, SIGMA_S, 0.0, n_bins=8, r_max=R_MAX, resolution=RES,
                            spp=8, irr_spp=1 << 11, seeds=12, beam_radius=1.0,
                            variant=variant, rng=0)
            # The Monte Carlo depends on the slab's bins and depth, not on the variant: both
            # variants are compared with the same photons (simulated once, ~10 s).
            where = (m.r_edges.tobytes(), m.settings["depth_mm"])
            if where not in mc:
                kw = dict(photons=100_000, r_edges=m.r_edges,
                          thickness=m.settings["depth_mm"], beam_radius=1.0,
                          normal_cone_deg=10.0, forced_detection=True, rng=1)
                mc[where] = (simulate_profile(SIGMA_A, SIGMA_S, 0.0, pixel_grid=(RES, R_MAX),
                                              **kw),
                             simulate_profile(SIGMA_A, SIGMA_S, 0.0, **kw))  # exact annuli
            out[variant] = (m, *mc[where])
        return out[variant]
    return get


def test_slab_matches_monte_carlo(mi_variant, slab_pair):
    m, p, _ = slab_pair(mi_variant)
    assert m.variant == mi_variant and m.settings["half_extent_mm"] == R_MAX
    z = (m.R_tot - p.R_tot) / np.hypot(m.R_tot_se, p.R_tot_se)
    assert np.all(np.abs(z) < Z), (m.R_tot, p.R_tot, z)
    # Profile: the Monte Carlo tallied on the image's own pixel grid (pixel -> annulus of its
    # centre), by forced detection along the normal: every bin, no selection.
    se = np.hypot(m.L_normal_se, p.L_fd_se)
    zp = (m.L_normal - p.L_fd) / se
    assert np.all(np.abs(zp) < Z), zp
    assert np.sum(np.abs(zp) > 3) <= 2, zp
    # Not vacuous: the signal is many standard errors above zero near the beam, and the
    # comparison resolves a few per cent.
    assert np.all(m.L_normal[:, :2] > 30 * se[:, :2])
    assert np.all(se[:, :2] / m.L_normal[:, :2] < 0.03)


def test_exact_annuli_show_the_pixel_footprint(mi_variant, slab_pair):
    # The same Monte Carlo binned by exact radius is 6-9 % above the image's pixel-centre
    # binning in the bin holding the beam's edge (r = 1 mm in [0.75, 1.5]): the footprint,
    # not the physics, was the systematic part of the old disagreement. (Same photons in
    # both: the combined SE below is conservative.)
    m, p, q = slab_pair(mi_variant)
    d = q.L_fd[:, 1] / p.L_fd[:, 1] - 1
    se = np.hypot(q.L_fd_se[:, 1] / q.L_fd[:, 1], p.L_fd_se[:, 1] / p.L_fd[:, 1])
    assert np.all(d > 0.03) and np.all(d > 3 * se), (d, se)


def test_cone_count_standard_error_fails_where_photons_are_few():
    # The estimator that produced "15 standard errors": exits inside a 10 degree cone see a
    # few per cent of the photons; in far bins the count is 0 and the binomial standard
    # error sqrt(p(1 - p)/n) estimated from it is 0, while forced detection has signal there.
    p = simulate_profile(SIGMA_A, SIGMA_S, 0.0, photons=5000, r_edges=np.linspace(0, 6, 9),
                         beam_radius=1.0, normal_cone_deg=10.0, forced_detection=True, rng=3)
    empty = p.L_normal == 0
    assert empty.any() and np.all(p.L_normal_se[empty] == 0)
    assert np.all(p.L_fd[empty] > 2 * p.L_fd_se[empty])


def test_render_slab_input_errors(mi_variant):
    from gensss.render.slab import render_slab

    with pytest.raises(ValueError, match="seeds"):
        render_slab(0.1, 1.0, seeds=1, variant=mi_variant)
    with pytest.raises(ValueError, match="beam_radius"):
        render_slab(0.1, 1.0, beam_radius=0.0, variant=mi_variant)
