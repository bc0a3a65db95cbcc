"""Heterogeneous synthesis: reciprocity, row sums, footprint, veins, acquisition."""

import numpy as np
import pytest

from gensss.synth.dipole import profile_params
from gensss.synth.footprint import texel_integrals
from gensss.synth.material import MIXINGS, Acquisition, MaterialMaps, segment_weights, synthesize


def _random_maps(H=12, W=11, veins=True, rng=0):
    g = np.random.default_rng(rng)
    sa = np.exp(g.uniform(np.log(0.005), np.log(0.5), (3, H, W)))
    ss = g.uniform(0.5, 3.0, (3, H, W))
    eta = g.uniform(1.2, 1.6, (H, W))
    vein = (g.random((H, W)) > 0.8).astype(float) if veins else None
    return MaterialMaps(sa, ss, eta, vein, tau=[0.5, 1.0, 2.0])


@pytest.mark.parametrize("model", ["jensen", "better"])
@pytest.mark.parametrize("mixing", MIXINGS)
def test_noise_free_data_are_reciprocal(mixing, model):
    d = synthesize(_random_maps(), 7, 0.4, mixing=mixing, model=model)
    assert d.meta["rows_capped"] == 0      # capping would (legitimately) break reciprocity
    f = d.to_full()
    # Same real sample points, same sums in another order: float64 round-off, 1e-12 of peak.
    np.testing.assert_allclose(f, f.transpose(0, 2, 1), rtol=0, atol=1e-12 * f.max())
    assert ((f != 0) == (f.transpose(0, 2, 1) != 0)).all()


def test_not_the_subedit_model():
    # SubEdit's model is R(x_i, x_o) = sqrt(P_{x_i}(d) P_{x_o}(d)), the geometric mean of
    # the two texels' own homogeneous profiles. Across a boundary between two materials the
    # synthetic data (profile of the mixed coefficients) must differ from it clearly (> 5 %).
    H, W, k = 5, 10, 5
    sa = np.where(np.arange(W) < 5, 0.005, 0.3)[None, None, :] * np.ones((3, H, 1))
    ss = np.where(np.arange(W) < 5, 3.0, 0.8)[None, None, :] * np.ones((3, H, 1))
    d = synthesize(MaterialMaps(sa, ss, 1.4), k, 0.4)
    pa = texel_integrals(profile_params(np.full(3, 0.005), np.full(3, 3.0), np.float64(1.4)),
                         k, 0.4)
    pb = texel_integrals(profile_params(np.full(3, 0.3), np.full(3, 0.8), np.float64(1.4)),
                         k, 0.4)
    i = 2 * W + 4                          # last texel of material a; d = (0, +1) is in b
    j = (k // 2) * k + k // 2 + 1
    sub = np.sqrt(pa[:, j] * pb[:, j])
    assert (np.abs(d.values[:, i, j] / sub - 1) > 0.05).all()


def test_row_sums_at_most_one_and_homogeneous_matches_kernel():
    H = W = 9
    k = 7
    m = MaterialMaps(np.full((3, H, W), 0.01), np.full((3, H, W), 2.0), 1.4)
    d = synthesize(m, k, 0.5)
    assert (d.albedo() <= 1).all()
    p = profile_params(np.full(3, 0.01), np.full(3, 2.0), np.float64(1.4))
    want = texel_integrals(p, k, 0.5)
    centre_row = (H // 2) * W + W // 2     # interior: no offset leaves the sample
    # Same quadrature through torch: float64 round-off (1e-12).
    np.testing.assert_allclose(d.values[:, centre_row], want, rtol=1e-12)
    # The d = 0 texel holds the integral of the peak, not a point sample times area.
    assert (d.values[:, centre_row, k * k // 2] < 0.5 ** 2 * 1.0).all()


def test_extreme_albedo_rows_are_capped():
    m = MaterialMaps(np.full((3, 5, 5), 1e-7), np.full((3, 5, 5), 50.0), 1.0)
    d = synthesize(m, 5, 2.0, max_albedo=0.9)
    assert d.albedo().max() <= 0.9 + 1e-12 and d.meta["rows_capped"] > 0


def test_veins_block_light_and_cause_jumps():
    H, W, k = 9, 15, 9
    m0 = MaterialMaps(np.full((3, H, W), 0.01), np.full((3, H, W), 2.0), 1.4)
    vein = np.zeros((H, W))
    vein[:, 7] = 1                          # one vertical vein
    m1 = MaterialMaps(m0.sigma_a, m0.sigma_s, m0.eta, vein, tau=[20.0, 20.0, 20.0])
    a = synthesize(m0, k, 0.3).values
    b = synthesize(m1, k, 0.3).values
    i = 4 * W + 5                           # x = 5, two texels left of the vein
    prof_a = a[0, i].reshape(k, k)[k // 2]  # the dy = 0 line, dx = -4..4
    prof_b = b[0, i].reshape(k, k)[k // 2]
    # Left of the vein (dx <= 1): untouched; crossing it (dx >= 2) at 20/mm over >= 0.12 mm
    # of sampled vein length: attenuated by more than e^-2.4.
    np.testing.assert_allclose(prof_b[:6], prof_a[:6], rtol=1e-12)
    assert (prof_b[6:] < 0.2 * prof_a[6:]).all()


def test_segment_weights_columns_sum_to_one():
    W = segment_weights(9)
    np.testing.assert_allclose(W.sum(0), 1.0, rtol=1e-12)
    assert W[40, 40] == 1.0                 # d = 0: only x_i itself


def test_acquisition_is_seeded_and_unbiased():
    m = _random_maps(veins=False)
    acq = Acquisition(photons=1e6, mantissa_bits=10, floor=1e-7)
    a = synthesize(m, 5, 0.4, acquisition=acq, rng=3).values
    b = synthesize(m, 5, 0.4, acquisition=acq, rng=3).values
    c = synthesize(m, 5, 0.4, acquisition=acq, rng=4).values
    clean = synthesize(m, 5, 0.4).values
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert (a >= 0).all()
    # Shot noise is zero-mean: the mean relative difference over ~4000 entries is within
    # 5 standard errors of 0.
    big = clean > 1e-3
    rel = (a[big] - clean[big]) / clean[big]
    assert abs(rel.mean()) < 5 * rel.std() / np.sqrt(rel.size)


def test_bad_maps():
    with pytest.raises(ValueError, match="sigma_a"):
        MaterialMaps(-np.ones((3, 2, 2)), np.ones((3, 2, 2)), 1.3)
    with pytest.raises(ValueError, match="shape"):
        MaterialMaps(np.ones((3, 2, 2)), np.ones((3, 2, 3)), 1.3)
    with pytest.raises(ValueError, match="mixing"):
        synthesize(_random_maps(), 5, 0.4, mixing="harmonic")
