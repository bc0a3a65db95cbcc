import pytest

import gensss as gs
from gensss import baselines
from gensss.baselines.budget import TOLERANCE, match_storage, storage_of
from gensss.storage import gensss_bytes

from .conftest import diffuse

BLUE_WAX = (88, 232, 35)
CHESS4 = (277, 277, 39)


def test_svd_and_gensss_at_gensss_budget():
    b = gensss_bytes(*BLUE_WAX, 5)
    assert match_storage("gensss", BLUE_WAX, b).params == {"K": 5}
    m = match_storage("svd", BLUE_WAX, b)
    assert m.params == {"K": 5} and m.rule == "within 2%" and abs(m.rel_gap) < 1e-4


def test_tucker_matches_paper_pairs_at_svd15():
    # Fig. 7 compares Tucker T=20/PD=7 and T=30/PD=4 with SVD K=15 "at nearly equal storage"
    b = baselines.svd_bytes(*CHESS4, 15)
    assert match_storage("tucker", CHESS4, b, degree=4).params == {"rank": 30, "degree": 4}
    assert match_storage("tucker", CHESS4, b, degree=7).params["rank"] in (20, 21, 22)


def test_subedit_table3():
    b = 5.61 * 2 ** 20                                      # Table 3, blue wax
    m = match_storage("subedit", BLUE_WAX, b)
    assert m.params == {"n_samples": 12} and abs(m.rel_gap) < 0.01


def test_nearest_below_when_nothing_within_2pc():
    # SubEdit at the GenSSS K=5 budget: 5 samples is 5.7 % below, 6 is 13 % above
    m = match_storage("subedit", BLUE_WAX, gensss_bytes(*BLUE_WAX, 5))
    assert m.rule == "nearest below" and m.bytes <= m.budget and m.params == {"n_samples": 5}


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


def test_errors():
    with pytest.raises(ValueError, match="too small for tucker"):
        match_storage("tucker", BLUE_WAX, gensss_bytes(*BLUE_WAX, 5))
    with pytest.raises(ValueError, match="K is what match_storage sets"):
        match_storage("svd", BLUE_WAX, 10 ** 6, K=3)
    with pytest.raises(ValueError, match="unknown method 'pca'"):
        match_storage("pca", BLUE_WAX, 10 ** 6)
    with pytest.raises(ValueError, match="budget_bytes must be a positive"):
        match_storage("svd", BLUE_WAX, 0)
    with pytest.raises(TypeError, match="width, height, kernel"):
        match_storage("svd", 5, 10 ** 6)
    assert isinstance(gs.ScatteringData, type)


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
