"""Smoke scale of the transformation-search experiments (Fig. 4, optimizers)."""

import numpy as np
import pytest

from gensss.experiments import search
from gensss.experiments.settings import settings


@pytest.fixture
def tmpcache(smoke_results, monkeypatch):
    # the smoke book's chapter 4 reuses these results (conftest.smoke_results)
    monkeypatch.setenv("GENSSS_RESULT_CACHE", str(smoke_results))
    return smoke_results


def test_variants_and_kwargs():
    v = search.variants()
    assert len(v) == 16 and (14, "power") in v and (14, "log") in v
    assert search.fit_kwargs("smoke", 14)["K"] == 5
    assert search.fit_kwargs("smoke", 14, "log")["K"] == 1
    cap = settings("search", "smoke")["max_generations"]
    assert search.fit_kwargs("smoke", 3)["ga_options"] == {"max_generations": cap}


def test_fig4_smoke(tmpcache):
    which = [(14, "power"), (14, "log"), (15, None)]
    r = search.fig4("smoke", materials=["blue_wax"], which=which)
    assert r["rmse"].shape == (1, 3) and r["rmse_svd"].shape == (1,)
    assert np.all(np.isfinite(r["rmse"])) and np.all(r["rmse"] > 0)
    np.testing.assert_allclose(r["change_pct"], 100 * (r["rmse"] / r["rmse_svd"][:, None] - 1))
    assert r["capped"].all()  # smoke caps the GA (settings: max_generations)
    v = search.reading_verdict(r)
    assert v["closest"] in ("power", "log") and v["paper"] == -3.835
    rows = search.table1(r)
    assert len(rows) == 16 and "mean_change_pct" in [x for x in rows if x["id"] == 15][0]
    # second call: every cell from the cache
    r2 = search.fig4("smoke", materials=["blue_wax"], which=which)
    np.testing.assert_array_equal(r["rmse"], r2["rmse"])


def test_optimizer_comparison_smoke(tmpcache):
    o = search.optimizer_comparison("smoke")
    g = o["grid"]
    assert g["values"].shape == (len(g["alpha"]), len(g["range"]))
    assert np.isclose(g["value"], g["values"].min())
    ga, es = o["methods"]["GA"], o["methods"]["CMA-ES"]
    assert es["evaluations"] <= ga["evaluations"] + 20
    for m in (ga, es):
        assert np.isfinite(m["value"]) and m["seconds"] > 0 and len(m["x"]) == 2
    # the GA sweep: every population size from the same seeds, scored on all rows
    cfg = settings("search", "smoke")
    sw = o["ga_sweep"]
    assert len(sw) == len(cfg["ga_populations"]) * cfg["ga_runs"]
    assert all(np.isfinite(r["value"]) and r["value"] > 0 and r["seconds"] > 0 for r in sw)
    summ = search.ga_sweep_summary(o)
    assert [s["population"] for s in summ] == sorted(cfg["ga_populations"])
    for s in summ:
        rs = [r for r in sw if r["population"] == s["population"]]
        assert s["runs"] == cfg["ga_runs"] and 0 <= s["found"] <= s["runs"]
        assert s["best"] == min(r["value"] for r in rs)
        # a bigger population scores more chromosomes per generation
        assert s["evaluations"] >= s["population"]


def test_channel_sharing_counts_each_pair():
    assert search.sharing_pairs() == [(1, 2, "pow"), (4, 5, "log"), (6, 7, "satexp")]
    labels = [str(i) for i in range(1, 14)] + ["14 (power)", "14 (log)", "15"]
    rmse = np.ones((3, len(labels)))
    svd = np.ones(3)
    col = {lab: i for i, lab in enumerate(labels)}
    rmse[:, col["4"]] = [0.9, 1.0, 1.2]     # log: per channel better, equal, worse
    rmse[:, col["6"]] = [0.9, 0.8, 1.0]     # satexp: better twice
    change = 100 * (rmse / svd[:, None] - 1)
    res = {"labels": labels, "rmse": rmse, "mean_change_pct": change.mean(0)}
    by_op = {p["op"]: p for p in search.channel_sharing(res)}
    assert (by_op["pow"]["better"], by_op["pow"]["worse"], by_op["pow"]["decides"]) == (0, 0,
                                                                                       False)
    assert (by_op["log"]["better"], by_op["log"]["worse"]) == (1, 1)
    assert (by_op["satexp"]["better"], by_op["satexp"]["worse"]) == (2, 0)
    assert np.isclose(by_op["satexp"]["change_per_channel"], -10.0)
    # the ledger's tolerance: a difference Fig. 4.1 prints as the same number is a tie
    from gensss.experiments.ledger import SHARING_RTOL
    rmse[:, col["6"]] = [1 - SHARING_RTOL / 2, 1 - 2 * SHARING_RTOL, 1 + SHARING_RTOL / 2]
    by_op = {p["op"]: p for p in search.channel_sharing(res, rtol=SHARING_RTOL)}
    assert (by_op["satexp"]["better"], by_op["satexp"]["worse"]) == (1, 0)


@pytest.mark.parametrize("tid", [1, 2])
def test_a_power_never_beats_rank1_svd(tid):
    # Why the power pair cannot decide per-channel against shared (channel_sharing): the
    # rank-1 reconstruction of R^alpha, taken back by the power 1/alpha, is itself rank 1,
    # and the truncated SVD is the best rank-1 matrix. Through the package's own fit, on
    # profiles whose width varies per texel (far from rank 1), for powers on both sides of
    # 1: never below plain SVD beyond float64 round-off (1e-9 relative). The check can
    # fail: ID 10, a power that clips its reconstruction at the channel maximum (not rank
    # 1), is 1.6 % below plain SVD on these data at alpha = 0.9.
    import gensss as gs

    g = np.random.default_rng(3)
    W, H, k = 10, 9, 7
    alb, width = 0.3 + 0.6 * g.random((3, W * H)), 0.5 + 2.5 * g.random((3, W * H))
    v = alb[:, :, None] * np.exp(-gs.data.radius(k)[None, None] / width[:, :, None])
    data = gs.ScatteringData(v, width=W, height=H, kernel=k)
    # plain rank-1 SVD: ID 1 at alpha = 1 is the identity
    svd = gs.metrics.model_rmse(gs.fit(data, K=1, transform=1, genes=np.ones((3, 1))), data)
    lo, hi = gs.transforms.get(tid).bounds(data)
    for a in np.linspace(max(lo[0], 0.2), min(hi[0], 3.0), 9):
        m = gs.fit(data, K=1, transform=tid, genes=np.full((3, 1), a))
        assert gs.metrics.model_rmse(m, data) >= svd * (1 - 1e-9), a


def test_price_gives_each_variant_its_seconds_and_the_front():
    """Per variant: the median search seconds over the materials (one slow material does
    not move it), the mean RMSE relative to plain SVD, and the Pareto front of the two."""
    res = {"labels": ["a", "b", "c"], "rmse_svd": np.array([1.0, 2.0]),
           "rmse": np.array([[0.9, 0.8, 1.0], [1.8, 1.5, 2.0]]),
           "search_seconds": np.array([[1.0, 3.0, 2.0], [1.2, 3.0, 90.0]]),
           "mean_change_pct": np.array([-10.0, -22.5, 0.0])}
    p = search.price(res)
    got = {r["label"]: r for r in p["rows"]}
    assert got["c"]["seconds"] == pytest.approx(46.0)  # the median of two is their mean
    assert got["a"]["seconds"] == pytest.approx(1.1)
    assert got["b"]["relative"] == pytest.approx((0.8 + 0.75) / 2)
    assert got["b"]["change_pct"] == -22.5
    assert p["front"] == ["a", "b"]  # c is slower than both and no more accurate


def test_grid_range_axis_reaches_the_kernels_corner():
    """The grid's range axis stopped at 10.6 texels of k = 17's 11.3: the corner radius,
    rounded to merge equal radii, came out above the bound and was dropped."""
    import gensss as gs
    from gensss_testing import make_data

    for k in (5, 17, 19):
        d = make_data(4, 3, k)
        t = gs.transforms.get(14)
        _, radii = search._grid_axes(t, d, 3, 200)
        assert radii[-1] == pytest.approx(float(d.radius.max()), rel=1e-9)
        assert radii[-1] <= t.bounds(d)[1][1] * (1 + 1e-9)
