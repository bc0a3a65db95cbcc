"""The paper's numbers (gensss.experiments.paper) against each other and the storage
formulas: a transcription error shows up as a disagreement."""

import pytest

from gensss.experiments import paper
from gensss.storage import gensss_bytes, homogeneous_bytes, measured_bytes


def _same_printed(ours_bytes: float, printed: str) -> bool:
    """Within one unit of the printed value's last digit (the paper rounds its own way)."""
    v, u = printed.split()
    digits = len(v.split(".")[1]) if "." in v else 0
    return abs(ours_bytes / paper.parse_size(f"1 {u}") - float(v)) <= 10 ** -digits + 1e-9


def test_groups_and_geometry():
    assert set(paper.ALL) == set(paper.TABLE2) == set(paper.GEOMETRY)
    for g in (paper.FIG7, paper.FIG8, paper.TABLE3_MATERIALS, paper.FIG13, paper.FIG15):
        assert set(g) <= set(paper.ALL)
    assert set(paper.TABLE3) == set(paper.TABLE4) == set(paper.TABLE3_MATERIALS)
    assert paper.GEOMETRY["blue_wax"] == (88, 232, 35)


@pytest.mark.parametrize("name", paper.ALL)
def test_table2_sizes_and_cr_follow_the_formulas(name):
    t = paper.TABLE2[name]
    W, H, k = paper.GEOMETRY[name]
    meas, fact = measured_bytes(W, H, k), gensss_bytes(W, H, k, t["K"])
    assert _same_printed(meas, t["measured"]) and _same_printed(fact, t["factored"])
    # the paper's CR divides its rounded sizes: within one unit of x in 1/x
    assert abs(meas / fact - paper.cr_inverse(t["cr"])) <= 1.0


def test_figure_sizes_follow_the_formulas():
    for name, byK in paper.FIG10.items():
        W, H, k = paper.GEOMETRY[name]
        for K, (size, cr, rmse, psnr) in byK.items():
            assert _same_printed(gensss_bytes(W, H, k, K), size), (name, K)
            # Fig. 10's CR also divides rounded sizes (1/295 where Table 2 prints 1/296)
            assert measured_bytes(W, H, k) / gensss_bytes(W, H, k, K) == pytest.approx(
                paper.cr_inverse(cr), rel=0.01)
            assert 0 < rmse < 1 and 20 < psnr < 60
    for name, v in paper.FIG11.items():
        assert _same_printed(gensss_bytes(*paper.GEOMETRY[name], 10), v["gensss"][0]), name
        assert v["subedit"][0] == paper.TABLE3[name]["subedit"]
    for name, v in paper.FIG14.items():
        assert v["nmf"][0] == v["gensss"][0] == paper.TABLE2[name]["factored"]
    for name, (size, cr) in paper.FIG16.items():
        W, H, k = paper.GEOMETRY[name]
        # printed in whole KB: 29 KB is 3·35²·8 = 29400 B, 36 KB is 3·39²·8 = 36504 B
        assert round(homogeneous_bytes(k) / 1024) == float(size.split()[0])
        assert paper.cr_inverse(cr) == pytest.approx(W * H, rel=0.005)


def test_table3_ratios_are_the_means_of_its_rows():
    for m, claim in paper.TABLE3_RATIOS.items():
        ratios = [paper.parse_size(r[m]) / paper.parse_size(r["gensss"])
                  for r in paper.TABLE3.values()]
        # "~ 2.32x" and "~ 3.71x": the means of the rows within 0.03
        assert sum(ratios) / len(ratios) == pytest.approx(claim, abs=0.03)


def test_table4_mean_differences():
    rows = paper.TABLE4.values()
    for m, faster in paper.TABLE4_MEAN_FASTER.items():
        diff = sum(r[m] - r["gensss"] for r in rows) / len(rows)
        # "~ 0.1 minutes", "~ 2.2 min": the means of the rows within 0.1 minute
        assert diff == pytest.approx(faster, abs=0.1)


def test_parse_size_and_cr_inverse_reject_bad_input():
    assert paper.parse_size("2.61 GB") == pytest.approx(2.61 * 2 ** 30)
    assert paper.parse_size("29 KB") == 29 * 1024
    assert paper.cr_inverse("1/298") == 298
    with pytest.raises(ValueError, match="'2.61GB'"):
        paper.parse_size("2.61GB")
    with pytest.raises(ValueError, match="1/<integer>"):
        paper.cr_inverse("298")
