"""Mitsuba volpath slab vs our Monte Carlo on the same slab: statistical agreement."""

import numpy as np
import pytest

from gensss.synth.montecarlo import simulate_profile

pytestmark = pytest.mark.mitsuba

# Two independent estimators of the same quantity: the difference over its combined standard
# error is ~N(0, 1) for the Monte Carlo (binomial SE) and ~t with (seeds - 1) dof for
# Mitsuba (SE from the spread over seeds). 5 is beyond the 0.1 % two-sided point of t(5)
# scaled into the combination, so a failure means bias, not bad luck.
Z = 5.0
SIGMA_A = [0.1, 0.05, 0.3]
SIGMA_S = [0.9, 0.95, 0.7]




def test_slab_matches_monte_carlo(mi_variant):
    from gensss.render.slab import render_slab

    m = render_slab(SIGMA_A, SIGMA_S, 0.0, n_bins=8, r_max=6.0, resolution=48, spp=16,
                    irr_spp=1 << 13, seeds=6, beam_radius=1.0, variant=mi_variant, rng=0)
    assert m.variant == mi_variant
    p = simulate_profile(SIGMA_A, SIGMA_S, 0.0, photons=20_000, r_edges=m.r_edges,
                         thickness=m.settings["depth_mm"], beam_radius=1.0,
                         normal_cone_deg=10.0, rng=1)
    z = (m.R_tot - p.R_tot) / np.hypot(m.R_tot_se, p.R_tot_se)
    assert np.all(np.abs(z) < Z), (m.R_tot, p.R_tot, z)
    # Profile: bins whose pixels are well resolved (r > 2 pixels) and with signal in both.
    px = m.settings["pixel_mm"]
    ok = (m.r > 2 * px) & (p.L_normal > 0).all(axis=0)
    se = np.hypot(m.L_normal_se, p.L_normal_se)[:, ok]
    zp = (m.L_normal[:, ok] - p.L_normal[:, ok]) / se
    assert np.all(np.abs(zp) < Z), zp
    # Not vacuous: the signal is many standard errors above zero near the beam.
    assert np.all(m.L_normal[:, 1] > 10 * m.L_normal_se[:, 1])


def test_render_slab_input_errors(mi_variant):
    from gensss.render.slab import render_slab

    with pytest.raises(ValueError, match="seeds"):
        render_slab(0.1, 1.0, seeds=1, variant=mi_variant)
    with pytest.raises(ValueError, match="beam_radius"):
        render_slab(0.1, 1.0, beam_radius=0.0, variant=mi_variant)
