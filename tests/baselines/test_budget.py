import itertools

import numpy as np
import pytest

import gensss as gs
from gensss import baselines
from gensss.baselines.budget import (
    TOLERANCE,
    best_at_budget,
    candidates,
    match_storage,
    split_samples,
    storage_of,
)
from gensss.storage import gensss_bytes

from .conftest import diffuse

BLUE_WAX = (88, 232, 35)
CHESS4 = (277, 277, 39)
#: Table 2's eight geometries (W, H, k).
PAPER = {"chessboard_4x4": (277, 277, 39), "chessboard_8x8": (222, 222, 39),
         "marble_closeup": (128, 128, 39), "veined_marble": (213, 211, 39),
         "artificial_stone": (108, 108, 35), "blue_wax": (88, 232, 35),
         "jade": (260, 260, 35), "yellow_wax": (110, 110, 39)}
SIZED = ["svd", "tucker", "nmf", "subedit", "gensss"]


def test_tolerance_is_five_percent():
    assert TOLERANCE == 0.05


def test_svd_and_gensss_at_gensss_budget():
    b = gensss_bytes(*BLUE_WAX, 5)
    assert match_storage("gensss", BLUE_WAX, b).params == {"K": 5}
    m = match_storage("svd", BLUE_WAX, b)
    assert m.params == {"K": 5} and m.rule == "within 5%" and abs(m.rel_gap) < 1e-4


def test_tucker_matches_paper_pairs_at_svd15():
    # Fig. 7 compares Tucker T=20/PD=7 and T=30/PD=4 with SVD K=15 "at nearly equal storage"
    b = baselines.svd_bytes(*CHESS4, 15)
    assert match_storage("tucker", CHESS4, b, degree=4).params == {"rank": 30, "degree": 4}
    assert match_storage("tucker", CHESS4, b, degree=7).params["rank"] in (20, 21, 22)
    # left free, PD = 7 is preferred there (T = 22 against 3·8 = 24 doubles per texel)
    assert match_storage("tucker", CHESS4, b).params == {"rank": 22, "degree": 7}


def test_subedit_table3():
    b = 5.61 * 2 ** 20                                      # Table 3, blue wax
    m = match_storage("subedit", BLUE_WAX, b)
    assert m.params == {"n_samples": 12} and abs(m.rel_gap) < 0.01


def test_subedit_per_channel_reaches_gensss_k5():
    # One count for all channels steps by 3N: 5 samples is 5.7 % below the GenSSS K=5
    # budget, 6 is 13 % above. One more sample on the red channel is 0.6 % above.
    b = gensss_bytes(*BLUE_WAX, 5)
    assert match_storage("subedit", BLUE_WAX, b).params == {"n_samples": (6, 5, 5)}
    assert [split_samples(t) for t in (15, 16, 17)] == [5, (6, 5, 5), (6, 6, 5)]


@pytest.mark.parametrize("geom", list(PAPER), ids=list(PAPER))
def test_within_5pc_on_paper_geometries(geom):
    # The budgets the comparisons use: GenSSS with K = 5 (Figs 8, 14, 15, Table 3), 10,
    # 15, 20 and SVD with K = 15 (Fig. 7). Every sized baseline lands within 5 %, and so
    # does every candidate best_at_budget compares. Storage formulas only, no fit.
    W, H, k = PAPER[geom]
    budgets = [gensss_bytes(W, H, k, K) for K in (5, 10, 15, 20)]
    budgets.append(baselines.svd_bytes(W, H, k, 15))
    for b, method in itertools.product(budgets, SIZED):
        m = match_storage(method, (W, H, k), b)
        assert m.rule == "within 5%" and abs(m.rel_gap) <= 0.05, (method, b, m)
        assert m.bytes == storage_of(method, (W, H, k), **m.params)
        cands = candidates(method, (W, H, k), b)
        assert cands and cands[0] == m.params
        for p in cands:
            assert abs(storage_of(method, (W, H, k), **p) / b - 1) <= 0.05, (method, p)


@pytest.mark.parametrize("geom", ["marble_closeup", "yellow_wax"])
def test_small_budgets_miss_only_where_no_setting_can(geom):
    # At GenSSS K = 1, 2 a step of Tucker's T or SubEdit's sample count is N doubles, more
    # than 10 % of the budget on small samples: nothing lands within 5 %. Check by brute
    # force over the whole grid that this is so, and that the fallback stays below.
    W, H, k = PAPER[geom]
    for K, method in itertools.product((1, 2), ["tucker", "subedit", "nmf"]):
        b = gensss_bytes(W, H, k, K)
        try:
            m = match_storage(method, (W, H, k), b)
        except ValueError as e:
            assert "too small" in str(e)
            continue
        if m.rule == "within 5%":
            continue
        assert m.rule == "nearest below" and m.bytes <= b
        grid = {"tucker": [{"rank": T, "degree": g} for T in range(1, 60) for g in range(8)],
                "subedit": [{"n_samples": split_samples(t)} for t in range(3, 60)],
                "nmf": [{"rank": r, "n_clusters": C} for r in range(1, 30)
                        for C in range(1, 65)]}[method]
        assert all(abs(storage_of(method, (W, H, k), **p) / b - 1) > 0.05 for p in grid)


@pytest.mark.parametrize("method", ["svd", "tucker", "nmf", "subedit", "blend", "gensss"])
def test_rule_holds(method):
    for K in (2, 5, 10):
        b = gensss_bytes(*CHESS4, K)
        try:
            m = match_storage(method, CHESS4, b, **({"degree": 2} if method == "tucker" else {}))
        except ValueError as e:
            assert "too small" in str(e)
            continue
        assert m.bytes <= b * (1 + TOLERANCE)
        if m.rule == "nearest below":
            assert m.bytes <= b and all(abs(x - b) > TOLERANCE * b
                                        for x in m.candidates.values())


@pytest.mark.parametrize("method", ["svd", "tucker", "nmf", "subedit", "homogeneous", "blend"])
def test_matched_params_fit_to_matched_bytes(method):
    d = diffuse(kernel=5)
    b = gensss_bytes(d.width, d.height, d.kernel, 4)
    fixed = {"tucker": {"degree": 2}, "nmf": {"n_clusters": 2}}.get(method, {})
    m = match_storage(method, d, b, **fixed)
    extra = {"rng": 0} if method in ("nmf", "blend") else {}
    model = baselines.fit(method, d, **m.params, **extra)
    assert model.storage_bytes() == m.bytes == storage_of(method, d, **m.params)


def test_best_at_budget_keeps_lowest_rmse():
    d = diffuse(width=16, height=14, kernel=5)
    b = gensss_bytes(d.width, d.height, d.kernel, 4)
    model, table = best_at_budget("tucker", d, b)
    assert len(table) >= 2 and sum(r["best"] for r in table) == 1
    rm = [r["rmse"] for r in table]
    best = table[int(np.argmin(rm))]
    assert best["best"] and model.storage_bytes() == best["bytes"]
    assert gs.metrics.model_rmse(model, d) == min(rm)
    assert all(abs(r["rel_gap"]) <= 0.05 for r in table)
    m2, t2 = best_at_budget("nmf", d, b, fit_kw={"rng": 0, "n_init": 1},
                            grid=[{"rank": 1, "n_clusters": 2}, {"rank": 2, "n_clusters": 1}])
    assert [r["params"] for r in t2] == [{"rank": 1, "n_clusters": 2},
                                         {"rank": 2, "n_clusters": 1}]
    assert all(isinstance(r["n_iter"], int) and r["converged"] is not None for r in t2)
    assert m2.storage_bytes() == min(t2, key=lambda r: r["rmse"])["bytes"]
    # screened at a loose tolerance, the winner refitted at the tight one
    m3, t3 = best_at_budget("nmf", d, b, fit_kw={"rng": 0, "n_init": 1, "tol": 1e-7},
                            screen_kw={"tol": 1e-2},
                            grid=[{"rank": 1, "n_clusters": 2}, {"rank": 2, "n_clusters": 1}])
    win = [r for r in t3 if r["best"]][0]
    assert m3.info["tol"] == 1e-7 and m3.n_iter_ == win["refit_n_iter"]
    assert all(r["n_iter"] <= win["refit_n_iter"] for r in t3 if r is win)
    assert win["refit_rmse"] == gs.metrics.model_rmse(m3, d) <= win["rmse"]


def test_best_at_budget_shows_its_progress_when_asked(capsys):
    """One bar over the settings (and the refit), naming the method, the budget and the best
    RMSE so far; silent by default, as gs.fit; closed when a fit fails."""
    d = diffuse(width=16, height=14, kernel=5)
    b = gensss_bytes(d.width, d.height, d.kernel, 4)
    grid = [{"rank": 1, "n_clusters": 2}, {"rank": 2, "n_clusters": 1}]
    best_at_budget("nmf", d, b, fit_kw={"rng": 0, "n_init": 1}, grid=grid)
    assert capsys.readouterr().err == ""
    m, t = best_at_budget("nmf", d, b, fit_kw={"rng": 0, "n_init": 1}, grid=grid,
                          screen_kw={"tol": 1e-2}, progress=True)
    err = capsys.readouterr().err
    best = min(r["rmse"] for r in t)
    assert f"nmf at {b / 1024:.1f} KiB, best RMSE {best:.3g}" in err and "3/3" in err, err
    with pytest.raises(ValueError):
        best_at_budget("nmf", d, b, grid=[{"rank": 0, "n_clusters": 1}], progress=True)
    assert "0/1" in capsys.readouterr().err


def test_errors():
    with pytest.raises(ValueError, match="too small for tucker"):
        match_storage("tucker", BLUE_WAX, gensss_bytes(*BLUE_WAX, 1))
    with pytest.raises(ValueError, match="K is what match_storage sets"):
        match_storage("svd", BLUE_WAX, 10 ** 6, K=3)
    with pytest.raises(ValueError, match="unknown method 'pca'"):
        match_storage("pca", BLUE_WAX, 10 ** 6)
    with pytest.raises(ValueError, match="budget_bytes must be a positive"):
        match_storage("svd", BLUE_WAX, 0)
    with pytest.raises(TypeError, match="width, height, kernel"):
        match_storage("svd", 5, 10 ** 6)
    assert isinstance(gs.ScatteringData, type)
    with pytest.raises(TypeError, match="ScatteringData"):
        best_at_budget("svd", BLUE_WAX, 10 ** 6)


PAPER_GEOMETRIES = [(277, 277, 39), (222, 222, 39), (128, 128, 39), (213, 211, 39),
                    (108, 108, 35), (88, 232, 35), (260, 260, 35), (110, 110, 39)]


@pytest.mark.parametrize("shape", PAPER_GEOMETRIES)
def test_blend_lands_within_5pc_of_gensss_k5(shape):
    # the equal-storage comparisons (Figs 7, 8) run at the GenSSS K = 5 budget; profile
    # blending's per-texel cost moves in steps of 4 doubles (4m + 3), its shared bases in
    # steps of 3·S, and the grid (m <= 12, n <= 320) must reach the budget within 5 %
    b = gensss_bytes(*shape, 5)
    m = match_storage("blend", shape, b)
    assert abs(m.rel_gap) < 0.05 and m.params["subset"] <= m.params["n_bases"]
    assert m.bytes == storage_of("blend", shape, **m.params)


def test_blend_fixed_subset_and_small_budget():
    m = match_storage("blend", BLUE_WAX, gensss_bytes(*BLUE_WAX, 5), subset=2)
    assert m.params["subset"] == 2 and m.rule == "nearest below"     # 11 doubles per texel
    with pytest.raises(ValueError, match="too small for blend"):
        match_storage("blend", BLUE_WAX, gensss_bytes(*BLUE_WAX, 1))  # 3 < 7 per texel
