"""Smoke scale of the comparison experiments (chapters 6-11): Figs 7-9, 13, 15, 16, Table 3.

One temporary result cache is shared by the whole module, so a fit made by one test (the
GenSSS K_max fit of blue wax, say) is reused by the next; each test still checks its own
function's results from scratch. Materials are restricted to one or two where a function
takes ``materials=``.
"""

from functools import partial

import numpy as np
import pytest

import gensss as gs
from gensss.baselines.blend import blend_bytes
from gensss.baselines.budget import TOLERANCE, match_storage
from gensss.baselines.nmf import nmf_bytes
from gensss.baselines.subedit import subedit_bytes, subedit_knots
from gensss.baselines.tucker import tucker_bytes
from gensss.data import exit_inside
from gensss.experiments import comparison as C
from gensss.experiments import ledger, paper
from gensss.experiments.settings import settings
from gensss.storage import gensss_bytes, homogeneous_bytes, measured_bytes

SC = "smoke"
S = settings("comparison", SC)
M1 = "blue_wax"          # the smallest smoke material (12 x 32, k = 11)


@pytest.fixture(scope="module", autouse=True)
def tmpcache(smoke_results):
    with pytest.MonkeyPatch.context() as mp:
        d = smoke_results
        mp.setenv("GENSSS_RESULT_CACHE", str(d))
        yield d


# --------------------------------------------------------------------------- crop


def test_crop_zeroes_responses_that_leave_the_crop():
    rng = np.random.default_rng(1)
    W, H, k = 11, 9, 5
    v = rng.random((3, W * H, k * k)) + 0.1          # no zeros, so a zero means "cut"
    data = gs.ScatteringData(v, width=W, height=H, kernel=k, name="c")
    c = C.crop(data, 6)
    assert (c.width, c.height, c.kernel) == (6, 6, k) and c.values.shape == (3, 36, k * k)
    x0, y0 = (W - 6) // 2, (H - 6) // 2
    assert c.meta["crop"] == {"x0": x0, "y0": y0, "width": 6, "height": 6, "of": [W, H]}
    d = gs.data.offsets(k)
    n_cut = 0
    for j in range(36):
        ly, lx = divmod(j, 6)
        i = (ly + y0) * W + (lx + x0)
        for q, (dy, dx) in enumerate(d):
            inside = 0 <= ly + dy < 6 and 0 <= lx + dx < 6
            n_cut += not inside
            expect = v[:, i, q] if inside else 0.0
            np.testing.assert_array_equal(c.values[:, j, q], expect)
    assert n_cut > 0
    assert C.crop(data, None) is data and C.crop(data, 20) is data


def test_cut_fraction_and_interior_rows():
    W, H, k = 7, 5, 3
    data = gs.ScatteringData(np.ones((3, W * H, k * k)), width=W, height=H, kernel=k)
    assert C.cut_fraction(W, H, k) == pytest.approx(1 - exit_inside(W, H, k).mean())
    rows = C.interior_rows(data)
    ys, xs = np.divmod(rows, W)
    assert len(rows) == (W - 2) * (H - 2) and xs.min() == 1 and ys.max() == H - 2
    assert C.interior_rows(gs.ScatteringData(np.ones((3, 4, 25)), width=2, height=2,
                                             kernel=5)).size == 0


# --------------------------------------------------------------------------- Figs 7, 8


def test_fig7_shapes_and_storage():
    r = C.fig7(SC, materials=[M1])
    assert r["rmse"].shape == r["bytes"].shape == r["seconds"].shape == (1, 4)
    assert len(r["labels"]) == 4 and r["labels"][-1] == "GenSSS K = 15"  # named as in every chapter
    assert r["labels"][2] == C.METHOD_LABELS["blend"]
    assert np.all(np.isfinite(r["rmse"])) and np.all(r["rmse"] > 0)
    assert np.all(r["seconds"] > 0)
    d = C.comparison_data(M1, SC)
    want = [tucker_bytes(d.width, d.height, d.kernel, T, P) for T, P in S["tucker"]]
    # profile blending at GenSSS K = 15's budget here, by match_storage's rule
    bm = match_storage("blend", d, gensss_bytes(d.width, d.height, d.kernel, 15))
    assert r["blend_params"][0] == {"n_bases": bm.params["n_bases"],
                                    "subset": bm.params["subset"]}
    want += [bm.bytes, gensss_bytes(d.width, d.height, d.kernel, 15)]
    np.testing.assert_array_equal(r["bytes"][0], want)
    np.testing.assert_allclose(r["rel_gap"], r["bytes"] / r["bytes"][:, -1:] - 1)
    W, H, k = paper.GEOMETRY[M1]
    assert r["paper_bytes"][0, -1] == gensss_bytes(W, H, k, 15)
    # the interior RMSE is that of the texels whose kernel is inside the sample
    m = C.fit_representation(M1, "gensss", SC, K=15)
    rows = C.interior_rows(d)
    want = np.sqrt(np.mean((m.reconstruct(rows) - d.values[:, rows]) ** 2))
    assert r["rmse_interior"][0, -1] == pytest.approx(want, rel=1e-9)
    # a second call comes from the cache and gives the same numbers
    np.testing.assert_array_equal(C.fig7(SC, materials=[M1])["rmse"], r["rmse"])


def test_fig8_equal_storage_rule():
    r = C.fig8(SC, materials=[M1])
    assert r["rmse"].shape == r["bytes"].shape == (1, 4)
    assert np.all(np.isfinite(r["rmse"])) and np.all(r["rmse"] > 0)
    d = C.comparison_data(M1, SC)
    budget = gensss_bytes(d.width, d.height, d.kernel, 5)
    assert r["bytes"][0, 2] == budget
    nc = S["n_clusters"]
    # NMF at its best here: every candidate within 5 % of the budget (several), the lowest
    # RMSE kept, its storage that of its rank and cluster count
    rank, C_best = int(r["rank"][0]), int(r["n_clusters"][0])
    tried = r["tried"][0]
    assert r["rule"][0] == "best within 5 %" and len(tried) >= 2
    for t in tried:
        assert abs(t["rel_gap"]) <= TOLERANCE
        assert t["bytes"] == nmf_bytes(d.width, d.height, d.kernel, t["params"]["rank"],
                                       t["params"]["n_clusters"])
    # the choice is made on screening fits; the column is the winner at the chapter's
    # own solver settings, which reach at least the screened accuracy (tolerance: the
    # tighter NMF converges further, 1 % allows for a different local optimum)
    best_row = min(tried, key=lambda t: t["rmse"])
    assert best_row["params"] == {"rank": rank, "n_clusters": C_best}
    assert r["rmse"][0, 0] <= best_row["rmse"] * 1.01
    assert r["bytes"][0, 0] == nmf_bytes(d.width, d.height, d.kernel, rank, C_best)
    assert r["rel_gap"][0] == pytest.approx(r["bytes"][0, 0] / budget - 1)
    # the rank of equal storage at the paper's geometry (budget.match_storage, C fixed):
    # within 5 %, else the largest rank below (and the next rank up is more than 5 % over)
    W, H, k = paper.GEOMETRY[M1]
    bud = gensss_bytes(W, H, k, 5)
    b = nmf_bytes(W, H, k, int(r["rank_paper"][0]), nc)
    assert r["rel_gap_paper"][0] == pytest.approx((b - bud) / bud)
    if r["rule_paper"][0] == "within 5%":
        assert abs(b - bud) <= TOLERANCE * bud
    else:
        assert r["rule_paper"][0] == "nearest below" and b <= bud
        assert nmf_bytes(W, H, k, int(r["rank_paper"][0]) + 1, nc) > bud * (1 + TOLERANCE)
    assert r["bytes"][0, 1] == nmf_bytes(d.width, d.height, d.kernel, int(r["rank_paper"][0]), nc)
    # profile blending at the same budget here, within 5 % or the nearest below
    bp = r["blend_params"][0]
    b = blend_bytes(d.width, d.height, d.kernel, bp["n_bases"], bp["subset"])
    assert r["bytes"][0, 3] == b and r["blend_rel_gap"][0] == pytest.approx((b - budget) / budget)
    assert (abs(b - budget) <= TOLERANCE * budget if r["blend_rule"][0] == "within 5%"
            else b <= budget)


def test_rank1_rounds_equal_truncated_svd():
    r = C.rank1_vs_svd(SC)
    # Tolerance: each round stops at a relative Ritz residual of 1e-12 (float64), so its
    # singular vectors are accurate to about 1e-12 * s_1 / (gap to the next singular value).
    # The smallest gap among the first K + 1 singular values of this data is ~1e-4 s_1, so
    # the bound is ~1e-8 of max |A| (we see ~1e-14). A round that converged to the wrong
    # vector or skipped one would be off by about s_K / s_1 ~ 1e-2.
    A = np.asarray(C.comparison_data(r["material"], SC).values[r["channel"]])
    s = np.linalg.svd(A, compute_uv=False)[:r["K"] + 1]
    bound = 1e-12 * s[0] / np.min(-np.diff(s))
    assert r["relative"] < max(bound, 1e-12), (r["relative"], bound)
    np.testing.assert_allclose(r["s_rounds"], r["s_svd"], rtol=1e-8)
    assert r["s_svd"].shape == (r["K"],) and np.all(np.diff(r["s_svd"]) <= 0)


# --------------------------------------------------------------------------- Fig. 9


def test_k_sweep():
    r = C.k_sweep(SC, materials=[M1])
    m = r["materials"][M1]
    kmax = S["kmax"]
    np.testing.assert_array_equal(m["K"], np.arange(1, kmax + 1))
    d = C.comparison_data(M1, SC)
    np.testing.assert_array_equal(m["bytes"], [gensss_bytes(d.width, d.height, d.kernel, int(k))
                                               for k in m["K"]])
    np.testing.assert_allclose(m["cr_inv"], measured_bytes(d.width, d.height, d.kernel)
                               / m["bytes"])
    assert np.all(np.isfinite(m["rmse"])) and np.all(m["rmse"] >= 0)
    assert m["rmse"][-1] < m["rmse"][0]
    # fit seconds of a truncation = search + its first K rounds: never decreasing in K
    assert np.all(np.diff(m["fit_seconds"]) >= 0)
    assert 0 <= m["search_seconds"] <= m["fit_seconds"][0]
    W, H, k = paper.GEOMETRY[M1]
    assert m["cr_inv_paper"][4] == pytest.approx(measured_bytes(W, H, k) / gensss_bytes(W, H, k, 5))


# --------------------------------------------------------------------------- Figs 13, 15


def test_responses():
    r = C.responses(SC, n_points=3, fig13=[M1], fig15=[M1])
    assert [p["figure"] for p in r["panels"]] == ["Fig. 13", "Fig. 15"]
    for p in r["panels"]:
        d = C.comparison_data(p["material"], SC)
        k, rad = d.kernel, d.kernel // 2
        assert p["measured"].shape == (3, 3, k, k) and len(p["points"]) == 3
        for j, (x, y) in enumerate(p["points"]):
            assert min(rad, (d.width - 1) // 2) <= x < d.width - min(rad, (d.width - 1) // 2)
            assert min(rad, (d.height - 1) // 2) <= y < d.height - min(rad, (d.height - 1) // 2)
            np.testing.assert_array_equal(p["measured"][j].reshape(3, -1),
                                          d.values[:, y * d.width + x])
        assert len(p["models"]) == 3 and list(p["models"])[-1] == C.METHOD_LABELS["blend"]
        for lab, m in p["models"].items():
            assert m.shape == p["measured"].shape and np.all(np.isfinite(m))
            assert p["psnr"][lab].shape == (3,) and np.all(np.isfinite(p["psnr"][lab]))
            e = p["relative_error"][lab]
            assert e.shape == (d.n_texels,) and np.all(e >= 0) and np.all(np.isfinite(e))
            assert p["bytes"][lab] > 0 and p["rmse"][lab] > 0
        g = next(lab for lab in p["models"] if lab.startswith("GenSSS"))
        other = next(lab for lab in p["models"] if not lab.startswith("GenSSS"))
        W, H, kp = paper.GEOMETRY[p["material"]]
        Kg = p["params"][g]["K"]
        # blending at the panel's GenSSS storage here
        bl = C.METHOD_LABELS["blend"]
        bm = match_storage("blend", d, gensss_bytes(d.width, d.height, k, Kg))
        assert p["method"][bl] == "blend" and p["bytes"][bl] == bm.bytes
        assert p["paper_bytes"][bl] == blend_bytes(W, H, kp, **p["params"][bl])
        assert p["bytes"][g] == gensss_bytes(d.width, d.height, k, Kg)
        assert p["paper_bytes"][g] == gensss_bytes(W, H, kp, Kg)
        if p["figure"] == "Fig. 13":   # the paper's K = 10 against SubEdit's 12 samples
            assert Kg == S["gensss_K_fig13"] and p["method"][other] == "subedit"
            assert p["paper_bytes"][other] == subedit_bytes(W, H, kp, 12)
        else:                          # NMF at GenSSS K = 5's storage at the paper's size
            rk = C.nmf_rank_at_paper_geometry(p["material"]).params["rank"]
            assert Kg == 5 and p["params"][other] == {"rank": rk}
            assert p["paper_bytes"][other] == nmf_bytes(W, H, kp, rk, 8)
    # a second call reads the cached panels: the same numbers, points as tuples
    r2 = C.responses(SC, n_points=3, fig13=[M1], fig15=[M1])
    assert r2["panels"][0]["points"] == r["panels"][0]["points"]
    assert isinstance(r2["panels"][0]["points"][0], tuple)
    np.testing.assert_array_equal(r2["panels"][1]["psnr"]["GenSSS K = 5"],
                                  r["panels"][1]["psnr"]["GenSSS K = 5"])


def test_albedos_fig12():
    """Fig. 12: each albedo is the sum over d of the data's or the model's responses, from
    the same cached fits as Fig. 13 (SubEdit's largest size, GenSSS K = 10)."""
    r = C.albedos(SC, materials=[M1])
    (p,) = r["panels"]
    d = C.comparison_data(M1, SC)
    np.testing.assert_allclose(p["albedo"], d.albedo(), rtol=1e-12)
    assert sorted(p["models"]) == ["GenSSS K = 10", "SubEdit"]
    for lab, a in p["models"].items():
        m = C.fit_representation(M1, p["method"][lab], SC, **p["params"][lab])
        ref = m.reconstruct().sum(axis=2).reshape(3, d.height, d.width)
        np.testing.assert_allclose(a, ref, rtol=1e-10, atol=1e-14)
        assert p["rmse"][lab] == pytest.approx(np.sqrt(np.mean((a - d.albedo()) ** 2)))
        assert p["psnr"][lab] == pytest.approx(gs.metrics.psnr(a, d.albedo()))
        assert p["bytes"][lab] == m.storage_bytes()
    W, H, kp = paper.GEOMETRY[M1]
    assert p["params"]["SubEdit"] == {"n_samples": S["subedit_samples"][-1]}
    assert p["paper_bytes"]["GenSSS K = 10"] == gensss_bytes(W, H, kp, 10)
    assert tuple(paper.FIG12) == ("chessboard_4x4", "jade")


# --------------------------------------------------------------------------- Table 3


def test_table3_comparable_accuracy_rule():
    t = C.table3(SC, materials=[M1])
    (row,) = t["rows"]
    g = row["gensss"]
    d = C.comparison_data(M1, SC)
    assert g["bytes"] == gensss_bytes(d.width, d.height, d.kernel, 5)
    for m, sizes in (("nmf", S["table3_nmf_ranks"]),
                     ("subedit", S["table3_subedit_samples"])):
        c = row[m]
        top = (min(d.n_texels, d.n_offsets) if m == "nmf"
               else len(subedit_knots(d.kernel, max(sizes))))
        sizes = [x for x in sizes if x <= top]
        rm = {int(p): e for p, e in c["grid"].items()}   # the sizes bisection fitted
        assert set(rm) <= set(sizes)
        assert len(rm) <= 2 * int(np.ceil(np.log2(len(sizes)))) + 2
        if c["reached"]:
            v = c["value"]
            assert rm[v] <= g["rmse"] and c["rmse"] == rm[v]
            # the next smaller size was fitted and misses (or v is the smallest there is)
            prev = [x for x in sizes if x < v]
            assert not prev or rm[max(prev)] > g["rmse"]
        else:
            assert c["value"] == max(sizes) and rm[max(sizes)] > g["rmse"]
        # the search never fits a size above twice the answer (sizes 1, 2, ...: the large
        # ones cost the most)
        assert not c["reached"] or max(rm) <= 2 * c["value"]
        assert c["ratio"] == pytest.approx(c["bytes"] / g["bytes"])
        W, H, k = paper.GEOMETRY[M1]
        pb = (nmf_bytes(W, H, k, c["value"], S["n_clusters"]) if m == "nmf"
              else subedit_bytes(W, H, k, c["value"]))
        assert c["paper_geometry_bytes"] == pb
        # the same rule on the interior texels' RMSE
        ci = c["interior"]
        gi = {int(p): e for p, e in ci["grid"].items()}
        if ci["reached"]:
            prev = [x for x in sizes if x < ci["value"]]
            assert gi[ci["value"]] <= g["rmse_interior"]
            assert not prev or gi[max(prev)] > g["rmse_interior"]
        else:
            assert ci["value"] == max(sizes) and gi[max(sizes)] > g["rmse_interior"]
    # profile blending: the same rule over its (n_bases, subset) grid
    c = row["blend"]
    grid = [f"{nb}/{m}" for nb, m in S["blend_sizes"]]
    assert list(c["grid"]) == grid
    ok = [q for q in grid if c["grid"][q] <= g["rmse"]]
    sizes = {f"{nb}/{m}": blend_bytes(d.width, d.height, d.kernel, nb, m)
             for nb, m in S["blend_sizes"]}
    if ok:
        assert c["reached"] and c["value"] == min(ok, key=sizes.get)
    else:
        assert not c["reached"] and c["value"] == grid[-1]
    assert c["bytes"] == sizes[c["value"]]
    W, H, k = paper.GEOMETRY[M1]
    assert c["paper_geometry_bytes"] == blend_bytes(W, H, k, **c["params"])
    assert t["mean_ratio"]["nmf"] == pytest.approx(row["nmf"]["ratio"])
    assert t["mean_ratio_interior_paper_geometry"]["subedit"] == pytest.approx(
        row["subedit"]["interior"]["paper_geometry_ratio"])
    pm = paper.TABLE3[M1]
    assert row["paper_ratio"]["subedit"] == pytest.approx(
        paper.parse_size(pm["subedit"]) / paper.parse_size(pm["gensss"]))
    assert row["paper_printed"] == pm


@pytest.mark.parametrize("target", [0.5, 3.5, 9.5, 30.5, 40.0, 0.0])
def test_smallest_reaching_bisects_a_falling_curve(target):
    from gensss.experiments.comparison.ch09_storage import _smallest_reaching

    sizes = list(range(1, 33))
    calls = []

    def rmse_of(v):                       # falls with the size: reaches target at 32 - t
        calls.append(v)
        return 32.0 - v

    i, ok = _smallest_reaching(sizes, rmse_of, target)
    reach = [v for v in sizes if 32.0 - v <= target]
    assert ok == bool(reach)
    assert sizes[i] == (min(reach) if reach else max(sizes))
    assert len(set(calls)) == len(calls) <= 2 * 5 + 1   # gallop up, then halve
    if reach:                             # nothing fitted beyond twice the answer's index
        assert max(calls) <= 2 * sizes[i] + 1


# --------------------------------------------------------------------------- Fig. 16


def test_homogeneous():
    h = C.homogeneous(SC, materials=[M1])
    v = h["materials"][M1]
    d = C.comparison_data(M1, SC)
    # G'(x_i, d) = g(d) has rank 1: its rank-1 SVD is exact up to round-off (eps * max g)
    assert 0 <= v["rmse_rank1"] < 1e-12
    assert v["bytes"] == homogeneous_bytes(d.kernel) == 3 * d.kernel ** 2 * 8
    assert v["cr_inv"] == pytest.approx(measured_bytes(d.width, d.height, d.kernel) / v["bytes"])
    W, H, k = paper.GEOMETRY[M1]
    assert v["cr_inv_paper_geometry"] == pytest.approx(W * H)
    assert v["paper_cr_inv"] == paper.cr_inverse(paper.FIG16[M1][1])
    assert 0 < v["relative_rmse_vs_data"] and v["rmse_vs_data"] > v["gensss_k5_rmse"]


# --------------------------------------------------------------------------- cost


def test_accuracy_cost_points():
    r = C.accuracy_cost(SC, materials=[M1])
    pts = r["materials"][M1]
    s = S
    methods = [p["method"] for p in pts]
    assert methods.count("GenSSS") == s["kmax"]
    assert methods.count("SVD") == len(s["svd_K"])
    assert methods.count("Tucker") == len(s["tucker"])
    assert methods.count("Peers et al.") == len(s["nmf_ranks"])
    assert methods.count("SubEdit") == len(s["subedit_samples"])
    assert methods.count("homogeneous") == 1
    for p in pts:
        assert np.isfinite(p["rmse"]) and p["rmse"] >= 0 and p["bytes"] > 0
        assert p["seconds"] >= 0
    # plain SVD is the optimal rank-K approximation: its RMSE never rises with K
    svd = [p["rmse"] for p in pts if p["method"] == "SVD"]
    assert np.all(np.diff(svd) <= 1e-12 * svd[0])
    # the points that can decide were fitted again, time_rounds rounds each: their seconds
    # are the fastest round (the single run kept beside), the others keep their single run
    from gensss.experiments.comparison.ch11_cost import deciding

    again = [p for p in pts if "seconds_rounds" in p]
    single = [dict(p, seconds=p.get("seconds_single", p["seconds"])) for p in pts]
    assert len(again) == len(deciding(single, s["retime_within"])) > 0
    for p in again:
        assert len(p["seconds_rounds"]) == s["time_rounds"]
        assert p["seconds"] == min(p["seconds_rounds"]) and p["seconds_max"] == max(
            p["seconds_rounds"]) and p["seconds_single"] > 0
    front = C.pareto_front(pts)
    assert front and all(q in pts for q in front)


def test_cheapest():
    pts = [{"bytes": 3, "seconds": 1.0, "rmse": 1.0}, {"bytes": 1, "seconds": 5.0, "rmse": 2.0},
           {"bytes": 2, "seconds": 2.0, "rmse": 0.5}, {"bytes": 2, "seconds": 9.0, "rmse": 0.4}]
    assert C.cheapest(pts, 1.0) is pts[3]                 # least storage, then lower RMSE
    assert C.cheapest(pts, 1.0, "seconds") is pts[0]
    assert C.cheapest(pts, 2.0) is pts[1] and C.cheapest(pts, 0.1) is None


def test_cheapest_in_time_names_every_point_the_rounds_do_not_tell_apart():
    # Chapter 11's "least fit time" flipped between profile blending n=8,m=1 and n=8,m=2
    # from build to build: now each point has its fastest and slowest of several rounds,
    # and a point ties the fastest where its fastest round is not slower than the fastest
    # point's slowest; one point per method, its tied setting of least storage (exact,
    # unlike the seconds), in an order that does not depend on their seconds.
    pts = [{"method": "blend", "label": "m=2", "seconds": 0.152, "seconds_max": 0.17,
            "rmse": 0.9, "bytes": 20},
           {"method": "blend", "label": "m=1", "seconds": 0.146, "seconds_max": 0.16,
            "rmse": 1.0, "bytes": 10},
           {"method": "GenSSS", "label": "K=6", "seconds": 0.2, "seconds_max": 0.21,
            "rmse": 0.45, "bytes": 60},
           {"method": "GenSSS", "label": "K=5", "seconds": 0.155, "seconds_max": 0.2,
            "rmse": 0.5, "bytes": 50},
           {"method": "Tucker", "label": "T=9", "seconds": 0.161, "seconds_max": 0.3,
            "rmse": 0.5, "bytes": 5},   # its fastest round 0.161 > 0.16: told apart
           {"method": "SVD", "label": "K=9", "seconds": 0.01, "rmse": 3.0, "bytes": 1}]
    tied = C.cheapest_in_time(pts, 1.0)
    assert [(p["method"], p["label"]) for p in tied] == [("GenSSS", "K=5"), ("blend", "m=1")]
    swap = {0.152: 0.146, 0.146: 0.152, 0.17: 0.16, 0.16: 0.17}   # the two blends' rounds
    swapped = [dict(p, **{k: swap.get(p[k], p[k]) for k in ("seconds", "seconds_max")
                          if k in p}) for p in pts]
    assert [(p["method"], p["label"]) for p in C.cheapest_in_time(swapped, 1.0)] == [
        ("GenSSS", "K=5"), ("blend", "m=1")]
    assert [p["label"] for p in C.cheapest_in_time(pts, 0.46)] == ["K=6"]  # alone: clear
    assert C.cheapest_in_time(pts, 0.1) == []
    # single runs (no seconds_max): only equal times tie
    single = [{k: v for k, v in p.items() if k != "seconds_max"} for p in pts]
    assert [p["label"] for p in C.cheapest_in_time(single, 1.0)] == ["m=1"]


def test_deciding_points_are_those_no_point_beats_at_a_third_of_their_time():
    from gensss.experiments.comparison.ch11_cost import deciding

    pts = [{"rmse": 1.0, "seconds": 1.0}, {"rmse": 1.0, "seconds": 2.9},   # within 3x: kept
           {"rmse": 1.2, "seconds": 3.1},                                  # beaten at < 1/3
           {"rmse": 0.5, "seconds": 10.0}, {"rmse": 0.6, "seconds": 40.0}]
    assert deciding(pts, 3.0) == [0, 1, 3]
    assert deciding(pts, 1.0) == [0, 3]


def test_pareto_front_hand_made():
    pts = [{"name": n, "bytes": b, "seconds": s, "rmse": e} for n, b, s, e in [
        ("a", 1, 5, 10.0), ("b", 2, 4, 5.0), ("c", 2, 1, 7.0), ("d", 3, 3, 5.0),
        ("e", 4, 2, 1.0), ("f", 5, 6, 2.0), ("g", 1, 9, 12.0), ("h", 6, 0.5, np.nan)]]
    assert [p["name"] for p in C.pareto_front(pts)] == ["a", "b", "e"]
    assert [p["name"] for p in C.pareto_front(pts, x="seconds")] == ["c", "e"]
    assert C.pareto_front([]) == []


# --------------------------------------------------------------------------- ledger


def test_claims_rows(monkeypatch):
    """The comparison's ledger rows on restricted materials (the functions the claims call
    are replaced by the same functions with fewer materials)."""
    monkeypatch.setattr(C.ch06_baselines, "fig7", partial(C.fig7, materials=[M1]))
    monkeypatch.setattr(C.ch06_baselines, "fig8", partial(C.fig8, materials=[M1]))
    monkeypatch.setattr(C.ch07_ksweep, "k_sweep", partial(C.k_sweep, materials=[M1]))
    monkeypatch.setattr(C.ch09_storage, "table3", partial(C.table3, materials=[M1]))
    monkeypatch.setattr(C.ch10_homogeneous, "homogeneous",
                        partial(C.homogeneous, materials=[M1]))
    monkeypatch.setattr(C.ch08_responses, "responses",
                        partial(C.responses, n_points=3, fig13=[M1], fig15=[M1]))
    monkeypatch.setattr(C.ch08_responses, "albedos", partial(C.albedos, materials=[M1]))
    assert set(C.LEDGER_SECTIONS) <= set(ledger.CLAIMS)
    rows = ledger.ledger(SC, sections=C.LEDGER_SECTIONS, beside=None)
    assert len(rows) >= 10
    for r in rows:
        assert r["verdict"] in ledger.VERDICTS and r["section"] in C.LEDGER_SECTIONS
        assert not r["ours"].startswith("error:"), r
        assert r["source"].startswith("gensss.experiments.comparison.")
    homog = [r for r in rows if "almost exactly" in r["claim"]]
    assert homog and homog[0]["verdict"] == ledger.REPRODUCED
    # the rows that formulas and identities decide, counted apart in the ledger's tally
    assert sorted(r["claim"] for r in rows if r["kind"] == "arithmetic") == sorted([
        "Fig. 9c: CR falls as K grows; CR at K = 5 as in Table 2",
        "Fig. 16: homogeneous compression ratios", "Fig. 16: homogeneous model size",
        "Fig. 16: the rank-1 SVD represents the homogeneous data almost exactly",
        "K rounds of rank-1 SVD equal the rank-K truncated SVD"])
    alb = [r for r in rows if r["claim"].startswith("Fig. 12")]
    assert len(alb) == 1 and "42.32 vs 38.00" in alb[0]["paper"] and M1 in alb[0]["ours"]


def test_findings_agree_with_their_verdicts(monkeypatch):
    """Each chapter's findings: its statements partition the materials and each verdict
    row says what the matching ``reproduced`` flag says."""
    monkeypatch.setattr(C.ch06_baselines, "fig7", partial(C.fig7, materials=[M1]))
    monkeypatch.setattr(C.ch06_baselines, "fig8", partial(C.fig8, materials=[M1]))
    f = C.ch06_baselines.findings(SC)
    assert sorted(f["fig7"]["won"] + f["fig7"]["lost"]) == [M1]
    assert sorted(f["fig8"]["won_paper"] + f["fig8"]["lost_paper"]) == [M1]
    assert sorted(f["fig8"]["won_best"] + f["fig8"]["lost_best"]) == [M1]
    assert f["fig8"]["reproduced"] == (not f["fig8"]["lost_best"])
    for row, key in zip(f["verdicts"], ("fig7", "fig8", "rank1"), strict=True):
        assert (row["verdict"] == ledger.REPRODUCED) == f[key]["reproduced"]
    assert f["rank1"]["reproduced"] and f["rank1"]["s_agreement"] < 1e-8
    monkeypatch.setattr(C.ch07_ksweep, "k_sweep", partial(C.k_sweep, materials=[M1]))
    k = C.ch07_ksweep.findings(SC)
    assert set(k["gain"]) == {M1} and k["gain"][M1] > 1
    assert [c[2] for c in k["checkpoints"]] == [c[3] for c in k["checkpoints"]]
    monkeypatch.setattr(C.ch10_homogeneous, "homogeneous",
                        partial(C.homogeneous, materials=[M1]))
    h = C.ch10_homogeneous.findings(SC)
    assert h["exact"] and h["sizes_ok"] and abs(h["cr_deviation"][M1]) < 0.005
    assert all(r["verdict"] == ledger.REPRODUCED for r in h["verdicts"])



def test_blend_ledger_row_from_table3():
    # the ledger row on profile blending is decided once, in ch09_storage.findings: GenSSS
    # is "more compact" when blending's mean size ratio at comparable accuracy is > 1 both
    # here and at the paper's geometry
    f = C.ch09_storage.findings(SC)
    b = f["methods"]["blend"]
    (row,) = [r for r in f["verdicts"] if "profile blending" in r["claim"]]
    assert row["paper"] == "— (not compared)" and row["source"].endswith("table3")
    assert b["ours"] == pytest.approx(np.mean([r["blend"]["ratio"] for r in f["rows"]]))
    smallest = "/".join(map(str, C.common.comparison_settings(SC)["blend_sizes"][0]))
    bounds = [C.ch09_storage.mean_bounds(f["rows"], "blend", k, smallest)
              for k in ("ratio", "paper_geometry_ratio")]
    assert b["bounds_paper_geometry"] == bounds[1]
    most = 2 * b["wins"] > len(f["rows"])
    assert row["verdict"] == (ledger.HOLDS if all(lo > 1 for lo, _ in bounds) and most  # ours
                              else ledger.DOES_NOT_HOLD if all(hi <= 1 for _, hi in bounds)
                              or not most else ledger.NOT_MEASURABLE)
    # the ledger shows the same row (it adds the section)
    assert [{k: r[k] for k in row} for r in ledger.ledger(SC, sections=C.LEDGER_SECTIONS,
                                                          beside=None)
            if r["claim"] == row["claim"]] == [row]


def test_mean_of_bounded_ratios_decides_only_over_its_whole_interval(monkeypatch):
    """Table 3's rule searches a grid of sizes: where none reaches GenSSS's RMSE, the ratio
    is a lower bound (SubEdit on two of four materials at standard scale, whose mean 2.12x
    was "reproduced" against the paper's 2.32x though the true mean could be any larger
    number); where the grid's smallest already reaches it and the family has smaller sizes
    (profile blending), an upper bound. A claim is decided only where every mean the grid
    allows decides it the same way."""
    from gensss.experiments.comparison.ch09_storage import mean_bounds

    def rows(*cells):
        return [{"m": {"value": v, "reached": ok, "r": r}} for v, ok, r in cells]

    assert mean_bounds(rows((3, True, 2.0), (16, True, 4.0)), "m", "r") == (3.0, 3.0)
    lo, hi = mean_bounds(rows((3, True, 2.0), (16, False, 4.0)), "m", "r")
    assert lo == 3.0 and hi == np.inf
    assert mean_bounds(rows((1, True, 0.5), (16, False, 4.0)), "m", "r", smallest=1) \
        == (2.0, np.inf)
    # SubEdit's claim: paper 2.32x within 25 %; the grid leaves the mean >= 2.1 -> undecided,
    # >= 3.0 -> not reproduced, exact 2.3 -> reproduced
    paper = C.ch09_storage.TABLE3_RATIOS["subedit"]

    def verdict(cells):
        t3 = C.table3(SC, materials=[M1])
        t3["rows"] = [dict(t3["rows"][0], subedit={**t3["rows"][0]["subedit"], "value": v,
                                                    "reached": ok, "ratio": r,
                                                    "paper_geometry_ratio": r})
                      for v, ok, r in cells]
        monkeypatch.setattr(C.ch09_storage, "table3", lambda sc: dict(t3, mean_ratio=dict(
            t3["mean_ratio"], subedit=np.mean([c[2] for c in cells])),
            mean_ratio_paper_geometry=dict(t3["mean_ratio_paper_geometry"],
                                           subedit=np.mean([c[2] for c in cells]))))
        f = C.ch09_storage.findings(SC)
        return [r for r in f["verdicts"] if "SubEdit" in r["claim"]][0]["verdict"]

    assert verdict([(6, True, paper), (6, True, paper)]) == ledger.REPRODUCED
    assert verdict([(6, True, 1.1), (16, False, 3.1)]) == ledger.NOT_MEASURABLE
    assert verdict([(6, True, 4.0), (16, False, 3.1)]) == ledger.NOT_REPRODUCED
    assert verdict([(6, True, 1.0), (6, True, 1.2)]) == ledger.NOT_REPRODUCED


def test_screen_settings_only_where_they_differ_from_the_chapters():
    """Quick fits rank candidates only where they are quicker than the chapter's own: at
    smoke and standard NMF already stops at 1e-4 (no second fit of the same model under
    another name), at paper scale (1e-5) the screen is 1e-4; other methods have none."""
    assert C.common.screen_settings("nmf", "smoke") == {}
    assert C.common.screen_settings("nmf", "standard") == {}
    assert C.common.screen_settings("nmf", "paper") == {"tol": 1e-4}
    assert C.common.screen_settings("subedit", "paper") == {}


def test_albedo_energy_is_each_models_albedo_over_the_datas(monkeypatch):
    """Chapter 8 says how much light each Fig. 12 model keeps: its albedo over the data's,
    the median over the texels per channel (SubEdit keeps 91-94 % on jade at every sample
    count, which is why its jade renders stay at the homogeneous model's PSNR)."""
    monkeypatch.setattr(C.ch08_responses, "responses",
                        partial(C.responses, n_points=3, fig13=[M1], fig15=[M1]))
    monkeypatch.setattr(C.ch08_responses, "albedos", partial(C.albedos, materials=[M1]))
    f = C.ch08_responses.findings(SC)
    (p,) = f["albedo"]["panels"]
    ref = np.asarray(p["albedo"], dtype=np.float64)
    assert set(f["albedo"]["energy"][M1]) == set(p["models"])
    for lab, a in p["models"].items():
        want = [np.median(np.asarray(a)[c][ref[c] > 0] / ref[c][ref[c] > 0]) for c in range(3)]
        np.testing.assert_allclose(f["albedo"]["energy"][M1][lab], want, rtol=1e-12)
        assert all(0.5 < x < 1.5 for x in f["albedo"]["energy"][M1][lab])  # a sane model


def test_response_texels_at_quantiles_stay_a_kernel_radius_apart():
    """Two quantiles of blue wax's albedo had fallen on neighbouring texels (Fig 8.2 showed one
    response twice, its markers on each other). A map whose 1/3 and 2/3 quantile texels are
    neighbours: the picks stay a kernel radius apart, each within 5 % of the texels' ranks of
    its quantile, the extremes where they were."""
    from gensss.experiments.comparison.ch08_responses import _pick_texels

    W = H = 26
    k = 7  # radius 3: the inner 20 x 20 texels
    g = np.random.default_rng(3)
    lum = g.permutation(400).astype(float)  # ranks 0..399 over the inner texels
    q1, q2 = 133, 266  # = linspace(0, 399, 4) rounded
    a, b = np.flatnonzero(lum == q1)[0], 10 * 20 + 10
    lum[[a, b]] = lum[[b, a]]  # rank 133 at inner (10, 10)
    c, d = np.flatnonzero(lum == q2)[0], 10 * 20 + 11
    lum[[c, d]] = lum[[d, c]]  # rank 266 beside it, at (11, 10)
    alb = np.zeros((H, W))
    alb[3:23, 3:23] = lum.reshape(20, 20) + 1
    vals = np.zeros((3, W * H, k * k))
    vals[:, :, k * k // 2] = alb.ravel()  # the albedo is the sum over d
    data = gs.ScatteringData(vals, width=W, height=H, kernel=k)
    pts = _pick_texels(data, 4)
    assert pts[1] == (13, 13)  # the 1/3 quantile's own texel (inner (10, 10))
    assert pts[2] != (14, 13)  # not its neighbour
    for i, (x, y) in enumerate(pts):
        for x2, y2 in pts[:i]:
            assert np.hypot(x - x2, y - y2) >= 3
    rank = {(x, y): int(alb[y, x] - 1) for y in range(3, 23) for x in range(3, 23)}
    ok = [abs(rank[p] - q) <= 20 for p, q in zip(pts, (0, 133, 266, 399), strict=True)]
    assert ok == [True] * 4


def test_blend_claim_needs_most_materials_not_only_the_mean():
    """Blending less than half GenSSS's size on two of four materials, never reaching its
    accuracy on the other two (lower bounds of 3x): the mean of ratios, at least 1.7x, had
    called GenSSS "more compact"; on two of four it is not, so the claim is not reproduced.
    On three of four, with the same bounds, it is."""
    from gensss.experiments.comparison.ch09_storage import _blend_finding

    smallest = "/".join(map(str, C.common.comparison_settings(SC)["blend_sizes"][0]))

    def t3(ratios):
        rows = [{"material": f"m{i}", "blend": {
            "value": "8/64", "reached": r < 1.0 or i == 2, "ratio": r,
            "paper_geometry_ratio": r, "interior": {"value": "8/64"}}}
            for i, r in enumerate(ratios)]
        mean = float(np.mean(ratios))
        return {"scale": SC, "rows": rows, "mean_ratio": {"blend": mean},
                "mean_ratio_paper_geometry": {"blend": mean},
                "mean_ratio_interior_paper_geometry": {"blend": mean}}

    assert smallest != "8/64"  # the ratios below 1 are exact, not upper bounds
    two = _blend_finding(t3([0.45, 0.42, 3.0, 3.0]))
    assert two["wins"] == 2 and not two["smaller"]
    assert two["row"]["verdict"] == ledger.DOES_NOT_HOLD  # a claim of ours
    assert "smaller on 2 of 4 materials" in two["row"]["ours"]
    assert "(the same sizes as on all texels)" in two["row"]["note"]
    three = _blend_finding(t3([0.45, 3.0, 3.0, 3.0]))
    assert three["wins"] == 3 and three["row"]["verdict"] == ledger.HOLDS
