"""Hard cases that must stay numerically stable: finite output, reconstruction >= 0, error
bounded. Each runs the whole GenSSS fit (GA search + K rounds)."""

import warnings

import numpy as np
import pytest
import torch

import gensss as gs
from gensss.fit import TransformMisfit
from gensss.metrics import model_rmse, relative_rmse
from gensss_testing import make_data

GA = {"max_generations": 25}


def _check(model, data, bound):
    rec = model.reconstruct()
    assert np.isfinite(rec).all(), "reconstruction holds NaN/Inf"
    assert rec.min() >= 0, "negative reconstruction"
    # the inverse's clamp keeps every reconstruction in [0, channel max]: no error can exceed
    # the channel maximum, whatever the genes
    for c in range(3):
        assert np.abs(rec[c] - data.values[c]).max() <= data.values[c].max() * (1 + 1e-9)
    e = relative_rmse(rec, data.values)
    assert e <= bound, f"relative RMSE {e:.3g} above {bound}"
    return e


def test_peak_dominated():
    d = make_data(10, 9, 7, rng=1)
    v = d.values.copy()
    edge = v[:, :, 0].max()
    v[:, :, d.centre] = 1e6 * edge  # the d = 0 texel a million times the kernel edge
    v /= v.sum(2).max()
    p = gs.ScatteringData(v, width=10, height=9, kernel=7)
    m = gs.fit(p, K=3, rng=0, ga_options=GA)
    # the peak holds almost all energy: K = 3 terms fit it to < 1 % relative RMSE
    _check(m, p, 0.01)


def test_all_zero_rows_and_columns():
    d = make_data(10, 9, 7, rng=2)
    v = d.values.copy()
    v[:, 5:20] = 0      # dark texels (no material)
    v[:, :, 3] = 0      # an offset that never sees light
    z = gs.ScatteringData(v, width=10, height=9, kernel=7)
    m = gs.fit(z, K=3, rng=0, ga_options=GA)
    _check(m, z, 0.5)
    rec = m.reconstruct()
    assert np.all(rec[:, 5:20] == 0)


def test_exactly_rank1_recovered():
    g = np.random.default_rng(3)
    v = np.stack([np.outer(g.random(90) + 0.1, g.random(49) + 0.1) for _ in range(3)]) * 1e-3
    d = gs.ScatteringData(v, width=10, height=9, kernel=7)
    # ID 10 (max-normalized power): x^a of a rank-1 matrix is rank-1 for every a, so the
    # model is exact up to float64 round-off through pow and 1/pow
    m = gs.fit(d, K=1, transform=10, rng=0, ga_options=GA)
    assert relative_rmse(m.reconstruct(), v) < 1e-12


def test_K_larger_than_rank():
    g = np.random.default_rng(4)
    v = np.stack([g.random((90, 2)) @ g.random((2, 49)) for _ in range(3)]) * 1e-3
    d = gs.ScatteringData(v, width=10, height=9, kernel=7)
    m = gs.fit(d, K=6, transform=10, genes=np.ones((3, 1)))  # alpha = 1: identity
    assert np.isfinite(m.F).all() and np.isfinite(m.H).all()
    assert np.all(m.H[:, 2:] == 0) and np.all(m.F[:, 2:] == 0)
    assert relative_rmse(m.reconstruct(), v) < 1e-12


@pytest.mark.parametrize("c", [1e-250, 1e-150, 1e-30, 1e30, 1e150, 1e250])
def test_results_scale_with_the_data(c):
    # 1e+-150 and 1e+-250: the float32 search once saw the raw values (inf above 3.4e38, 0
    # below 1.2e-38), scored every candidate inf and warned "no finite fitness"; at 1e+-250
    # the RMSE's squares also left float64 (gensss.metrics rescales them now)
    d = make_data(10, 9, 7, rng=5)
    s = gs.ScatteringData(d.values * c, width=10, height=9, kernel=7)
    m1 = gs.fit(d, K=3, rng=0, ga_options=GA)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        mc = gs.fit(s, K=3, rng=0, ga_options=GA)
    assert all(np.isfinite(g["fun"]) for g in mc.ga)
    # normalized transformation + relative fitness: the GA sees the same numbers up to
    # rounding; the two models' relative errors agree to 1 %
    e1 = relative_rmse(m1.reconstruct(), d.values)
    ec = relative_rmse(mc.reconstruct(), s.values)
    assert np.isfinite(ec) and abs(ec - e1) <= 0.01 * e1
    assert mc.reconstruct().min() >= 0


@pytest.mark.parametrize("transform", [10, 14, 12])
@pytest.mark.parametrize("e", [-300, 300])
def test_a_power_of_two_scale_leaves_the_search_bit_identical(transform, e):
    # max-normalized transformations: the search divides the data by a power of two near
    # the channel maximum (exact), so data scaled by 2**e (here about 1e+-90, outside
    # float32's range) are searched on the very same numbers: same genes, same fitness
    d = make_data(10, 9, 7, rng=5)
    s = gs.ScatteringData(d.values * 2.0 ** e, width=10, height=9, kernel=7)
    m1 = gs.fit(d, K=3, transform=transform, rng=0, ga_options={"max_generations": 8})
    mc = gs.fit(s, K=3, transform=transform, rng=0, ga_options={"max_generations": 8})
    assert [g["fun"] for g in mc.ga] == [g["fun"] for g in m1.ga]
    assert mc.genes.tobytes() == m1.genes.tobytes()
    # the K rounds run in float64 on the raw data: equal to round-off, in units of 2**e
    np.testing.assert_allclose(mc.reconstruct() * 2.0 ** -e, m1.reconstruct(), rtol=0,
                               atol=1e-12 * d.values.max())


@pytest.mark.parametrize("transform", [1, 14])
@pytest.mark.parametrize("e", [-130, 120])
def test_float32_data_near_float32s_limits(transform, e):
    # float32 data at 2^120 (1.3e36: squares overflow float32) and 2^-130 (7e-40: the values
    # are subnormal). Measured before: transformation 1 (raw power: the K rounds see values
    # at the data's scale) raised LinAlgError from eigh at 2^120 and fitted to a relative
    # RMSE of 0.88 at 2^-130 (0.38 at scale 1); transformation 14 (max-normalized) is the
    # control. Both fit as at scale 1, within 1 % (test_float32_against_float64's tolerance
    # for float32 against float64 searches).
    d = make_data(10, 9, 7, rng=5)
    f1 = gs.ScatteringData(d.values.astype(np.float32), width=10, height=9, kernel=7)
    fe = gs.ScatteringData((d.values * 2.0 ** e).astype(np.float32), width=10, height=9,
                           kernel=7)
    m1 = gs.fit(f1, K=3, transform=transform, rng=0, ga_options=GA)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        me = gs.fit(fe, K=3, transform=transform, rng=0, ga_options=GA)
    e1 = relative_rmse(m1.reconstruct(), f1.values)
    ee = _check(me, fe, 1.0)
    assert abs(ee - e1) <= 0.01 * e1


def test_float32_against_float64():
    d = make_data(12, 10, 7, rng=6)
    f = gs.ScatteringData(d.values.astype(np.float32), width=12, height=10, kernel=7)
    e64 = model_rmse(gs.fit(d, K=3, rng=0, ga_options=GA), d)
    e32 = model_rmse(gs.fit(f, K=3, rng=0, ga_options=GA), d)
    assert abs(e32 - e64) <= 0.01 * e64


@pytest.mark.parametrize("reading", ["power", "log"])
@pytest.mark.parametrize("where", ["lower", "upper"])
def test_genes_at_bounds(reading, where):
    d = make_data(10, 9, 7, rng=7)
    t = gs.transforms.get(14, reading=reading)
    lo, hi = t.bounds(d)
    g = np.tile(lo if where == "lower" else hi, (3, 1))  # alpha and range both at a bound
    # the worst corners (e.g. ln(1 + 1e6 R) over the whole kernel) are poor models, but
    # bounded: every error below the channel maximum (checked in _check), and the relative
    # RMSE below 2 (predicting 0 everywhere scores 1); a channel no better than zeros is
    # said, and only then (fit's TransformMisfit for given genes)
    for genes in (g, *(np.tile([0.5 * (lo[0] + hi[0]), r], (3, 1))  # range -> 0, -> max
                       for r in (0.0, float(hi[1])))):
        with warnings.catch_warnings(record=True) as said:
            warnings.simplefilter("always")
            m = gs.fit(d, K=3, transform=14, reading=reading, genes=genes)
        _check(m, d, 2.0)
        rec = m.reconstruct()
        worse = [relative_rmse(rec[c], d.values[c]) >= 1 for c in range(3)]
        assert [w.category for w in said] == [TransformMisfit] * any(worse), (worse, said)


def test_negative_factorized_values_clamped():
    """Three kinds of texel (sharp, broad and ring profiles; rank 3) fitted with K = 2: the
    second rank-1 term has mixed signs and R'' goes below zero where a response is ~0."""
    W, H, k = 10, 9, 7
    r = gs.data.radius(k)
    sharp = np.where(r == 0, 1.0, 1e-6)
    broad = np.exp(-r / 3)
    ring = np.exp(-((r - 2.5) ** 2) * 4) + 1e-6
    prof = np.stack([sharp, broad, ring])[np.arange(W * H) % 3]
    v = np.stack([prof * 0.01] * 3)
    z = gs.ScatteringData(v, width=W, height=H, kernel=k)
    m = gs.fit(z, K=2, transform=14, reading="power", genes=np.tile([1.0, 4.0], (3, 1)))
    T = np.einsum("ckn,ckd->cnd", m.F, m.H)
    assert T.min() < 0, "the case should produce negative factorized values"
    _check(m, z, 1.0)


def test_sharp_discontinuity_blocking_vein():
    """Half the sample lies behind a vein that blocks light: no response crosses x = W/2."""
    W, H, k = 12, 10, 7
    d = make_data(W, H, k, rng=9)
    off = d.offsets
    xs = np.arange(W * H) % W
    xo = xs[:, None] + off[None, :, 1]
    crosses = (xs[:, None] < W // 2) != (xo < W // 2)
    v = d.values * ~crosses[None]
    vd = gs.ScatteringData(v, width=W, height=H, kernel=k)
    m = gs.fit(vd, K=5, rng=0, ga_options=GA)
    _check(m, vd, 0.5)


def test_k1():
    v = np.random.default_rng(10).random((3, 20, 1)) * 0.5
    d = gs.ScatteringData(v, width=5, height=4, kernel=1)
    m = gs.fit(d, K=1, rng=0, ga_options=GA)
    # one column: rank 1, exact whatever the genes
    assert relative_rmse(m.reconstruct(), v) < 1e-10


def test_ties_constant_data():
    v = np.full((3, 30, 9), 0.01)  # every chromosome is exact: all fitness values tie at ~0
    d = gs.ScatteringData(v, width=6, height=5, kernel=3)
    a = gs.fit(d, K=1, rng=0, ga_options=GA)
    b = gs.fit(d, K=1, rng=0, ga_options=GA)
    assert a.genes.tobytes() == b.genes.tobytes()
    assert relative_rmse(a.reconstruct(), v) < 1e-6


@pytest.mark.parametrize("c", [1e-42, 1e30])
def test_search_in_float64_when_data_leave_float32(c):
    """Raw (not max-normalized) transformation 1 on data scaled by 1e-42 (subnormal in
    float32) or 1e30 (squares overflow float32): the search switches to float64 and finds
    the same genes as on the unscaled data (R'^alpha of c R' is c^alpha R'^alpha: the same
    rank-1 structure), where the float32 search was misled (measured before: relative RMSE
    0.190 at 1e-42 and 0.257 at 1e30 against 0.181 unscaled)."""
    d = make_data(10, 9, 7, rng=5)
    s = gs.ScatteringData(d.values * c, width=10, height=9, kernel=7)
    ref = gs.fit(d, K=3, transform=1, rng=0, ga_options=GA)
    m = gs.fit(s, K=3, transform=1, rng=0, ga_options=GA)
    assert [g["dtype"] for g in ref.ga] == ["float32"] * 3
    assert [g["dtype"] for g in m.ga] == ["float64"] * 3
    e1 = relative_rmse(ref.reconstruct(), d.values)
    ec = relative_rmse(m.reconstruct(), s.values)
    # float32 vs float64 search on equivalent problems: within 1 % (test_float32_against..)
    assert abs(ec - e1) <= 0.01 * e1


def test_search_dtype_rule():
    from gensss.fit import search_dtype
    v = np.ones((1, 4, 9))
    assert search_dtype(v) == torch.float32
    assert search_dtype(v * 1e-39) == torch.float64                 # subnormal in float32
    assert search_dtype(v * 1e20) == torch.float64                  # squares overflow
    assert search_dtype(v * 1e20, np.array([1e20])) == torch.float32   # normalized: 1
    w = v.copy()
    w[0, 0, 0] = 1e-40                                              # range 1e40 > float32's
    assert search_dtype(w, np.array([1.0])) == torch.float64
    assert search_dtype(np.zeros((1, 4, 9))) == torch.float32


@pytest.mark.parametrize("c", [1e-300, 1e-200, 1e300])
def test_raw_power_search_far_from_one_finds_what_it_finds_at_one(c):
    """Transformation 1 (a raw power: (c R')^alpha = c^alpha R'^alpha, the same rank-1
    structure at any scale) on data of 1e300 and 1e-200. Measured before: at 1e300 the
    squares of every member's errors overflowed, the GA warned "no finite fitness" and the fit
    raised; at 1e-200 they underflowed, every member scored 0 ("a perfect fit"), the GA chose
    at random and the model had a relative RMSE of 0.43 (3e-3 at scale 1), without a word.
    Errors are now taken in units of the data's maximum and the power iteration in units of
    a power of two: the same fitness as at scale 1 to 1e-3 (there the search runs in float32,
    here in float64, and the two stop 5e-5 apart on channel G) and the same model error within
    1 % (test_float32_against_float64's tolerance). Genes whose power overflows are refused,
    naming the channel."""
    d = make_data(10, 9, 7, rng=5)
    s = gs.ScatteringData(d.values * c, width=10, height=9, kernel=7)
    ga = {"max_generations": 30}
    m1 = gs.fit(d, K=3, transform=1, rng=0, ga_options=ga)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        mc = gs.fit(s, K=3, transform=1, rng=0, ga_options=ga)
    np.testing.assert_allclose([g["fun"] for g in mc.ga], [g["fun"] for g in m1.ga], rtol=1e-3)
    e1, ec = model_rmse(m1, d), model_rmse(mc, s) / c
    assert abs(ec - e1) <= 0.01 * e1, (ec, e1)
    if c > 1:
        with pytest.raises(ValueError, match="overflows on channel R"):
            gs.fit(s, K=3, transform=1, genes=np.full((3, 1), 2.0))


def test_fitness_of_a_raw_power_does_not_depend_on_the_data_scale():
    from gensss import transforms
    from gensss.data import radius
    from gensss.fit import make_fitness

    d = make_data(10, 9, 7, rng=5)
    A = torch.as_tensor(d.values[:1])
    pop = np.array([[0.5], [1.0], [1.4]])
    t = transforms.get(1)
    ref = make_fitness(A, t, radius(7), np.ones(1), dtype=torch.float64)(pop)
    for c in (1e-200, 1e200):
        got = make_fitness(A * c, t, radius(7), np.full(1, c), dtype=torch.float64)(pop)
        # the same problem in other units: equal to the power iteration's tolerance (it
        # stops once s changes by less than 1e-6; measured 7e-8 apart); before, 1e-200 gave
        # 0 for every member and 1e200 inf
        np.testing.assert_allclose(got, ref, rtol=1e-6)


def test_peak_dominated_search_does_not_stop_at_50():
    """The d = 0 texel 10^6 above the rest: every fitness is ~4e-7, and MATLAB's absolute
    stall test stopped all three searches at generation 50 exactly (measured before the
    fix: [50, 50, 50]) although the best was still improving."""
    d = make_data(9, 8, 5, rng=0)
    v = d.values.copy()
    v[:, :, d.centre] *= 1e6
    p = gs.ScatteringData(v, width=9, height=8, kernel=5)
    m = gs.fit(p, K=3, rng=0)
    assert all(g["fun"] < 1e-6 for g in m.ga)
    gens = [g["generations"] for g in m.ga]
    assert max(gens) > 50
    for h in m.history:
        # each stop obeys the relative rule (gensss.ga docstring) with a scale s <= 1e-6,
        # which the absolute test (s = 1) could never have reached
        b = h["best"]
        assert abs(b[-51] - b[-1]) / (50 * 1e-6) <= 1e-6 or len(b) == 201


def test_a_channel_without_positive_values_is_zeros_and_said():
    """A channel whose values are all <= 0 (a sign flipped, a background over-subtracted):
    every model is >= 0, so zeros are its best model. Measured before: transformation 14
    reconstructed values up to 0.009 there (the data at most 0), without a word. An all-zero
    channel stays silent."""
    d = make_data(10, 9, 7, rng=5)
    v = np.concatenate([-d.values[:1], 0 * d.values[1:2], d.values[2:]])
    s = gs.ScatteringData(v, width=10, height=9, kernel=7, allow_negative=True)
    from gensss.fit import TransformMisfit

    for t in (14, 1):
        with pytest.warns(TransformMisfit, match=r"channel R of the data has no positive value "
                          r"\(it lies in \[-0.\d+, 0\]\).*its model is zeros") as rec:
            m = gs.fit(s, K=3, transform=t, rng=0, ga_options={"max_generations": 10})
        assert [str(w.message)[:10] for w in rec].count("channel R ") == 1, rec
        out = m.reconstruct()
        assert (out[:2] == 0).all()
        # no search on R and G (any genes model them): the identity genes (an exponent of 1,
        # a range of 0), so that no renderer transforms them; the summary says so
        assert [(g["stop_reason"], g["n_evaluations"]) for g in m.ga[:2]] == [("zero", 0)] * 2
        np.testing.assert_array_equal(m.genes[:2], [[1.0, 0.0]] * 2 if t == 14 else [[1.0]] * 2)
        assert m.transform.is_identity(m.genes[0]) and len(m.history[0]["best"]) == 0
        assert "no search on channels R and G: no positive value" in m.search_summary()
        # channel B is fitted as in the data without the change (per-channel searches and
        # rounds, the same seeds): the same numbers
        ref = gs.fit(d, K=3, transform=t, rng=0, ga_options={"max_generations": 10})
        np.testing.assert_array_equal(out[2], ref.reconstruct()[2])
