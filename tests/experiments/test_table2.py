"""Table 2: the paper-scale sizes from the formulas, and the smoke-scale fits."""

import numpy as np
import pytest

from gensss.experiments import table2


def test_paper_sizes_match_the_paper():
    for n in table2.ORDER:
        p = table2.paper_sizes(n)
        assert p["measured_matches"] and p["factored_matches"] and p["cr_matches"], n
    assert table2.parse_size("2.61 GB") == pytest.approx(2.61 * 2 ** 30)


def test_table2_smoke(smoke_results, monkeypatch):
    monkeypatch.setenv("GENSSS_RESULT_CACHE", str(smoke_results))   # shared with the book
    t = table2.table2("smoke", materials=["blue_wax"])
    (r,) = t["rows"]
    o = r["ours"]
    assert o["K"] == 5 and "psnr" not in o and np.isfinite(o["rmse"]) and o["rmse"] > 0
    assert o["cr_inv"] == pytest.approx(o["measured_bytes"] / o["factored_bytes"])
    assert r["paper"]["paper_rmse"] == 0.0192
