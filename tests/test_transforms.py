import numpy as np
import pytest
import torch

import gensss as gs
from gensss import transforms as tr

K = 7
R = gs.data.radius(K)


def _x(rng=0, n=6):
    g = np.random.default_rng(rng)
    prof = np.exp(-R)
    return (0.2 + g.random((n, 1))) * prof * 0.05


def _mid_genes(t):
    lo, hi = t.bounds(kernel=K)
    return lo + 0.37 * (hi - lo)


ALL = [tr.get(i) for i in tr.ids() if i != 14] + [tr.get(14, reading=r) for r in tr.READINGS]


@pytest.mark.parametrize("t", ALL, ids=lambda t: f"{t.id}-{t.reading or t.op}")
def test_inverse_undoes_forward(t):
    x = _x()
    g = _mid_genes(t)
    s = x.max()
    y = t.forward(x, g, radius=R, scale=s)
    back = t.inverse(y, g, radius=R, scale=s)
    # float64 round trip through exp/log/pow: a few hundred ulps of the largest value
    np.testing.assert_allclose(back, x, rtol=1e-9, atol=1e-12 * s)


@pytest.mark.parametrize("t", ALL, ids=lambda t: f"{t.id}-{t.reading or t.op}")
def test_inverse_never_nan_or_negative(t):
    g = _mid_genes(t)
    y = np.array([[-1e3, -1.0, -1e-9, 0.0, 0.5, 1.0, 2.0, 1e3, 1e30]] * 1)
    y = np.repeat(y, 1, 0)
    r = np.linspace(0, R.max(), y.shape[1])
    out = t.inverse(y, g, radius=r, scale=2.0)
    assert np.isfinite(out).all() and (out >= 0).all()
    if t.normalized:
        assert out.max() <= 2.0 * (1 + 1e-12)  # never above the channel maximum


@pytest.mark.parametrize("t", ALL, ids=lambda t: f"{t.id}-{t.reading or t.op}")
def test_batched_matches_loop(t):
    x = _x()
    lo, hi = t.bounds(kernel=K)
    # the lower 40 % of the box: higher rates saturate 1 - exp(-a x) to 1 in float64, where
    # no inverse can recover x to 1e-9
    pop = lo + 0.4 * np.random.default_rng(3).random((4, t.n_genes)) * (hi - lo)
    yb = t.forward(x, pop, radius=R, scale=x.max())
    assert yb.shape == (4,) + x.shape
    for p in range(4):
        np.testing.assert_allclose(yb[p], t.forward(x, pop[p], radius=R, scale=x.max()),
                                   rtol=1e-14)
    back = t.inverse(torch.from_numpy(yb), pop, radius=R, scale=x.max(), aligned=True)
    np.testing.assert_allclose(back.numpy(), np.broadcast_to(x, yb.shape), rtol=1e-9,
                               atol=1e-15)


def test_id14_acts_only_inside_range():
    x = _x()
    for reading in tr.READINGS:
        t = tr.get(14, reading=reading)
        g = _mid_genes(t)
        y = t.forward(x, g, radius=R, scale=x.max())
        outside = R > g[-1]
        np.testing.assert_allclose(y[:, outside], x[:, outside] / x.max(), rtol=1e-15)
        assert not np.allclose(y[:, ~outside], x[:, ~outside] / x.max())
        # and Table 1's formula says so: the normalized value itself outside the range
        assert t.formula.endswith(r"\mathrm{range};\ \hat R\ \text{elsewhere})")


def test_id14_readings_are_the_stated_formulas():
    x = _x()
    m = x.max()
    y = tr.get(14, reading="power").forward(x, [0.5, 100.0], radius=R, scale=m)
    np.testing.assert_allclose(y, np.sqrt(x / m), rtol=1e-14)
    y = tr.get(14, reading="log").forward(x, [1.0, 100.0], radius=R, scale=m)
    np.testing.assert_allclose(y, np.log1p(10.0 * x / m), rtol=1e-14)


def test_genes_at_bounds_stay_finite():
    x = _x()
    for t in ALL:
        lo, hi = t.bounds(kernel=K)
        for g in (lo, hi):
            y = t.forward(x, g, radius=R, scale=x.max())
            b = t.inverse(y, g, radius=R, scale=x.max())
            assert np.isfinite(y).all() and np.isfinite(b).all() and (b >= 0).all()


def test_table_and_family():
    rows = tr.table(kernel=35)
    assert len(rows) == 16  # IDs 1..15, ID 14 twice
    assert {r["id"] for r in rows} == set(range(1, 16))
    assert [r["id"] for r in rows if r["seed"]] == [1, 4, 11]
    assert all(r["normalized"] for r in rows if r["id"] >= 10)
    assert {r["id"] for r in rows if r["ranged"]} == {14, 15}
    assert tr.get(1).per_channel and not tr.get(2).per_channel
    assert tr.get(14).gene_names[-1] == "range" and tr.get(14).n_stored == 3
    t9, t13 = tr.get(9), tr.get(13)
    assert t9.op == t13.op and not t9.normalized and t13.normalized


@pytest.mark.parametrize("bad", [0, 16, 2.5, "14", True])
def test_unknown_id(bad):
    with pytest.raises(ValueError, match="unknown transformation"):
        tr.get(bad)


def test_bad_reading_and_args():
    with pytest.raises(ValueError, match="reading"):
        tr.get(14, reading="cubic")
    with pytest.raises(ValueError, match="applies to transformation 14 only"):
        tr.get(3, reading="log")
    t = tr.get(14)
    with pytest.raises(ValueError, match="radius"):
        t.forward(_x(), [0.5, 1.0], scale=1.0)
    with pytest.raises(ValueError, match="scale"):
        t.forward(_x(), [0.5, 1.0], radius=R)
    with pytest.raises(ValueError, match="genes"):
        t.forward(_x(), [0.5], radius=R, scale=1.0)
    with pytest.raises(ValueError, match="range gene"):
        t.bounds()


def test_identity_deviation_is_the_largest_change_and_snap_uses_it():
    """The closed form equals a dense scan of |y^p - y| over [0, 1]; an exponent within the
    tolerance snaps to exactly 1, one just beyond does not, other operators never do."""
    t = tr.get(14, reading="power")
    y = np.linspace(0.0, 1.0, 200001)
    for a in (0.9999984, 1.3, 0.5, 2.9):
        scan = max(np.abs(y ** a - y).max(), np.abs(y ** (1 / a) - y).max())
        # the scan's grid step (5e-6) moves the maximum by at most step^2 x curvature
        assert t.identity_deviation([a, 3.0]) == pytest.approx(scan, rel=1e-6, abs=1e-12)
    assert t.identity_deviation([1.0, 3.0]) == 0.0
    assert t.snap([0.9999984, 26.4]).tolist() == [1.0, 26.4]  # deviation 6e-7
    assert t.snap([1.000003, 26.4]).tolist() == [1.000003, 26.4]  # 1.1e-6 > tol
    assert t.identity_deviation([1.000003, 3.0]) > tr.IDENTITY_TOL
    g = [0.9999984, 3.0]
    assert tr.get(9).snap(g[:1]).tolist() == g[:1]  # not normalized: never snapped
    assert tr.get(14, reading="log").snap([0.5, 3.0]).tolist() == [0.5, 3.0]


def test_fit_snaps_a_near_identity_optimum(monkeypatch):
    """A GA optimum 1.6e-6 from alpha = 1 becomes exactly 1 in the model (the GA's genes stay
    in model.ga), and the model reconstructs as the unsnapped one does to 1e-6 of the max."""
    import gensss as gs
    from gensss import ga as _ga

    v = np.random.default_rng(1).random((3, 8 * 8, 25)) * 0.05
    d = gs.ScatteringData(v, width=8, height=8, kernel=5)
    real = _ga.minimize

    def near_one(fun, lo, hi, **kw):
        res = real(fun, lo, hi, **kw)
        res.x = np.array([0.9999984, res.x[-1]])
        return res

    monkeypatch.setattr(_ga, "minimize", near_one)
    m = gs.fit(d, K=2, rng=0, ga_options={"max_generations": 2})
    assert (m.genes[:, 0] == 1.0).all() and all(g["snapped"] for g in m.ga)
    assert [g["x"][0] for g in m.ga] == [0.9999984] * 3
    unsnapped = gs.fit(d, K=2, genes=np.array([g["x"] for g in m.ga]))
    diff = np.abs(m.reconstruct() - unsnapped.reconstruct()).max(axis=(1, 2))
    assert (diff <= 1e-6 * v.max(axis=(1, 2)) * 10).all(), diff  # 10x: K-term round-off


@pytest.mark.parametrize("tid, genes", [(4, [-3.0]), (5, [-3.0]), (8, [-3.0]), (9, [-3.0, 1.0])])
@pytest.mark.parametrize("x", [np.array([1e30], np.float32), np.array([1e200])],
                         ids=["f32-1e30", "f64-1e200"])
def test_log_inverses_give_back_every_value_they_can_represent(tid, genes, x):
    # The inverse's exp was capped at half the dtype's log range: 1e30 came back as 1.8e22
    # in float32, 1e200 as 1.3e157, silently. Tolerance: a few ulps of the dtype through
    # log and exp of a value near 62 (f32) or 460 (f64): 1e-5 and 1e-12 relative.
    t = tr.get(tid)
    back = t.inverse(t.forward(x, genes), genes)
    rtol = 1e-5 if x.dtype == np.float32 else 1e-12
    np.testing.assert_allclose(back, x, rtol=rtol)


@pytest.mark.parametrize("dtype, rtol", [(np.float64, 1e-12), (np.float32, 1e-5)])
def test_offset_power_keeps_its_digits_on_small_values(dtype, rtol):
    # (x + b)^a - b^a at x << b lost every digit (x = 1e-20 with b = 1e-8 gave 0 in float32
    # and a round trip of 9.98e-21 in float64); it is a b^(a-1) x (1 + (a-1)/2 x/b) there,
    # to second order (the next term is of order (x/b)^2 <= 1e-16 of it).
    t = tr.get(3)
    x = np.array([1e-16, 1e-20, 1e-24], dtype=dtype)  # outputs stay normal floats in f32
    for a, lb in ((0.5, -8.0), (2.5, -8.0), (0.02, -4.0)):
        y = t.forward(x, [a, lb])
        b = 10.0 ** lb
        x64 = x.astype(np.float64)
        np.testing.assert_allclose(y, a * b ** (a - 1) * x64 * (1 + (a - 1) / 2 * x64 / b),
                                   rtol=rtol)
        np.testing.assert_allclose(t.inverse(y, [a, lb]), x, rtol=rtol)
    assert t.forward(np.zeros(2, dtype), [0.5, -8.0]).tolist() == [0.0, 0.0]
