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
