"""Error and size measures: definitions, block reductions, and every scale of float64."""

import re

import numpy as np
import pytest

import gensss as gs
from gensss import metrics as M
from gensss_testing import make_data


def _naive(a, b):
    return float(np.sqrt(np.mean((np.asarray(a, float) - np.asarray(b, float)) ** 2)))


def test_definitions():
    a = np.array([[1.0, 2.0], [3.0, 4.0]])
    b = np.array([[1.0, 2.0], [3.0, 6.0]])
    assert M.sse(a, b) == 4.0
    assert M.rmse(a, b) == 1.0                                    # sqrt(4 / 4)
    np.testing.assert_array_equal(M.rmse(a, b, per_channel=True), [0.0, np.sqrt(2.0)])
    assert M.relative_rmse(a, b) == pytest.approx(1.0 / np.sqrt((1 + 4 + 9 + 36) / 4), 1e-15)
    assert M.psnr(a, b) == pytest.approx(20 * np.log10(6.0), 1e-15)   # peak: b's maximum
    assert M.psnr(b, b) == np.inf and M.rmse(np.zeros((0,)), np.zeros((0,))) == 0.0
    with pytest.raises(ValueError, match="shapes differ"):
        M.rmse(a, b[:1])
    with pytest.raises(ValueError, match="positive peak"):
        M.psnr(a, np.zeros_like(a))


@pytest.mark.parametrize("c", [2.0 ** -900, 1e-200, 1e-160, 1e160, 1e200, 2.0 ** 900])
def test_rmse_holds_at_every_scale_of_float64(c):
    # Squares of values beyond ~1e154 overflowed (rmse inf) and below ~1e-154 vanished
    # (rmse 0 or digits lost); now the sums are formed on values divided by a power of two.
    # Tolerance 1e-15: c times the data rounds each entry once (exact for the powers of two).
    g = np.random.default_rng(0)
    a = g.random((3, 40, 9))
    b = a + g.normal(0, 0.01, a.shape)
    r = M.rmse(a, b)
    with np.errstate(all="raise"):                                 # no overflow, no underflow
        assert M.rmse(a * c, b * c) == pytest.approx(r * c, rel=1e-15)
        np.testing.assert_allclose(M.rmse(a * c, b * c, per_channel=True),
                                   M.rmse(a, b, per_channel=True) * c, rtol=1e-15)
        assert M.relative_rmse(a * c, b * c) == pytest.approx(M.relative_rmse(a, b), rel=1e-15)
        assert M.psnr(a * c, b * c) == pytest.approx(M.psnr(a, b), abs=1e-12)


def test_rmse_is_the_plain_sum_inside_the_safe_range():
    # Inside [2^-400, 2^400] nothing is rescaled: the result is bit for bit the textbook
    # formula's (so no number in the book changed with the rescaling).
    g = np.random.default_rng(1)
    for _ in range(50):
        a = g.random((3, 17, 5)) * 10.0 ** g.uniform(-100, 100)
        b = a + g.normal(size=a.shape) * a.max() * 1e-3
        assert M.rmse(a, b) == _naive(a, b)


@pytest.mark.parametrize("block", [7, 64, 4096])
def test_model_rmse_in_blocks_is_the_whole_arrays(block):
    d = make_data(20, 15, 7, rng=3)
    m = gs.fit(d, K=3, rng=0, ga_options={"max_generations": 5})
    rec = m.reconstruct()
    assert M.model_rmse(m, d, block=block) == pytest.approx(M.rmse(rec, d.values), rel=1e-14)
    np.testing.assert_allclose(M.model_rmse(m, d, per_channel=True, block=block),
                               M.rmse(rec, d.values, per_channel=True), rtol=1e-14)


class _Scaled:
    """A representation whose reconstruction is another's times c (here far from 1)."""

    def __init__(self, model, c):
        self.model, self.c = model, c

    def reconstruct(self, rows=None):
        return self.model.reconstruct(rows) * self.c


@pytest.mark.parametrize("c", [2.0 ** -700, 2.0 ** 700])
def test_model_rmse_far_from_one(c):
    # Blocks of very different magnitude: the accumulated sums rescale exactly (powers of
    # two), so the result is the unit-scale one times c to round-off (1e-14).
    d = make_data(20, 15, 7, rng=3)
    m = gs.fit(d, K=3, rng=0, ga_options={"max_generations": 5})
    dc = gs.ScatteringData(d.values * c, width=20, height=15, kernel=7)
    with np.errstate(all="raise"):
        got = M.model_rmse(_Scaled(m, c), dc, block=16)
    assert got == pytest.approx(M.model_rmse(m, d) * c, rel=1e-14)


def test_model_rmse_of_an_exact_model_is_zero():
    class Exact:
        def __init__(self, values):
            self.values = values

        def reconstruct(self, rows=None):
            return self.values[:, rows]

    d = make_data(9, 8, 5, rng=2)
    assert M.model_rmse(Exact(d.values), d, block=5) == 0.0


def test_pareto_front():
    pts = [{"bytes": 1, "rmse": 5.0}, {"bytes": 2, "rmse": 3.0}, {"bytes": 2, "rmse": 4.0},
           {"bytes": 3, "rmse": 3.0}, {"bytes": 4, "rmse": 1.0}, {"bytes": np.nan, "rmse": 0.1}]
    assert [(p["bytes"], p["rmse"]) for p in M.pareto_front(pts)] == [(1, 5.0), (2, 3.0),
                                                                       (4, 1.0)]


def test_delta_e2000_is_zero_for_equal_images_and_grows_with_the_difference():
    g = np.random.default_rng(3)
    img = g.random((4, 5, 3))
    assert np.abs(M.delta_e2000(img, img)).max() < 1e-12
    small, big = M.delta_e2000(img, img * 1.01), M.delta_e2000(img, img * 1.2)
    assert (big > small).all() and (small > 0).all()


def test_rmse_of_no_entries_is_zero_per_channel_too():
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # was [nan nan nan] with a divide warning
        r = M.rmse(np.zeros((3, 0)), np.zeros((3, 0)), per_channel=True)
    assert r.tolist() == [0.0, 0.0, 0.0]
    assert M.rmse(np.zeros((3, 0)), np.zeros((3, 0))) == 0.0


@pytest.mark.parametrize("ref, peak, msg", [
    (np.zeros(4), None, "the reference is all zero"),
    (-np.ones(4), None, "the reference's maximum is -1"),   # said "all zero"
    (np.ones(4), -2.0, "peak=-2.0"),
])
def test_psnr_says_why_the_peak_is_refused(ref, peak, msg):
    with pytest.raises(ValueError, match=re.escape(f"psnr needs a positive peak; {msg}")):
        M.psnr(ref + 0.5, ref, peak=peak)


def test_a_model_and_data_of_different_samples_are_refused():
    """A model compared with data of another sample: a transposed sample (same N and D) gave
    an RMSE and a CR without a word, one of other N failed with "rows: index out of range",
    one of another kernel with a broadcasting error."""
    import gensss as gs

    m = gs.fit(make_data(8, 6, 5), K=1, transform=1, genes=np.ones((3, 1)))
    for other, says in ((make_data(6, 8, 5), "the data 6 x 8 \\(k = 5\\)"),
                        (make_data(12, 6, 5), "the data 12 x 6 \\(k = 5\\)"),
                        (make_data(8, 6, 3), "the data 8 x 6 \\(k = 3\\)")):
        for f in (gs.metrics.model_rmse, gs.metrics.compression_ratio):
            with pytest.raises(ValueError, match=f"{f.__name__}: the model is of a 8 x 6 sample "
                               f"\\(k = 5\\), {says}: compare a model with the data it was"):
                f(m, other)
    with pytest.raises(TypeError, match="model_rmse: data must be a ScatteringData"):
        gs.metrics.model_rmse(m, np.zeros((3, 48, 25)))
    assert gs.metrics.model_rmse(m, make_data(8, 6, 5)) > 0     # its own data: a number

    class Bare:  # declares no sample: its blocks' shape is checked instead
        def reconstruct(self, rows=None):
            return m.reconstruct(rows)

    assert gs.metrics.model_rmse(Bare(), make_data(8, 6, 5)) == gs.metrics.model_rmse(
        m, make_data(8, 6, 5))
    with pytest.raises(ValueError, match=r"model_rmse: the model's reconstruct\(rows\) gave "
                       r"shape \(3, 48, 25\) for 48 rows; the data need \(3, 48, 9\)"):
        gs.metrics.model_rmse(Bare(), make_data(8, 6, 3), block=64)


def test_model_rmse_block_is_checked():
    """A negative block returned 0.0 (no block ran), block=0 a bare 'range() arg 3'."""
    from gensss import baselines

    d = make_data(6, 5, 5, rng=2)
    m = baselines.fit("svd", d, K=1)
    for b in (-1, 0, 2.5, True):
        with pytest.raises(ValueError, match="model_rmse: block must be a positive integer"):
            gs.metrics.model_rmse(m, d, block=b)
    assert gs.metrics.model_rmse(m, d, block=1) == pytest.approx(gs.metrics.model_rmse(m, d),
                                                                  rel=1e-12)  # (round-off)


def test_per_channel_rmse_of_a_channel_far_below_the_others():
    """One power-of-two scale, taken from the largest channel, made the RMSE of a channel
    1e-170 times smaller exactly 0 (its 18 % error was lost); each channel has its own scale
    now. Tolerance 1e-12 relative: the scaled sums are exact up to float64 rounding."""
    a = np.array([[1.0, 2.0], [3e-170, 4e-170]])
    got = M.rmse(a, np.zeros_like(a), per_channel=True)
    want = [np.sqrt(2.5), np.sqrt((9 + 16) / 2) * 1e-170]
    np.testing.assert_allclose(got, want, rtol=1e-12)
    d = make_data(6, 5, 3, rng=5)
    v = d.values.copy()
    v[2] *= 1e-200
    s = gs.ScatteringData(v, width=6, height=5, kernel=3)
    m = gs.fit(s, K=1, genes=np.ones((3, 2)))
    per = M.model_rmse(m, s, per_channel=True)
    f = np.array([1.0, 1.0, 1e200])[:, None, None]  # channel B lifted before squaring
    ref = np.sqrt(np.mean(((m.reconstruct() - v) * f) ** 2, axis=(1, 2))) / f.ravel()
    assert per[2] > 0
    np.testing.assert_allclose(per, ref, rtol=1e-9)


def test_swapped_arguments_are_named():
    d = make_data(6, 5, 3)
    m = gs.fit(d, K=1, genes=np.ones((3, 2)))
    for f in (M.model_rmse, M.compression_ratio):
        with pytest.raises(TypeError, match="the arguments are swapped"):
            f(d, m)
