"""Smoke scale of the render experiments (chapters 12-13): every experiment function runs and
returns finite, sane numbers; the findings' decisions are tested on constructed inputs.

One temporary result cache is shared by the module, so a fit or a render made by one test
is reused by the next (the renders of Fig. 10 reuse the references of the pipeline test).
"""

import numpy as np
import pytest

from gensss.experiments import ledger
from gensss.experiments import renders as R
from gensss.experiments.paper import FIG10, FIG11, FIG14, TABLE3_MATERIALS, TABLE4
from gensss.render import EFFECTS, list_scenes
from gensss.render import transport as T

SC = "smoke"


@pytest.fixture(scope="module", autouse=True)
def tmpcache(smoke_results):
    with pytest.MonkeyPatch.context() as mp:
        d = smoke_results
        mp.setenv("GENSSS_RESULT_CACHE", str(d))
        mp.setenv("OMP_NUM_THREADS", "1")
        yield d


def _finite_image(img):
    a = np.asarray(img)
    assert a.ndim == 3 and a.shape[-1] == 3
    assert np.isfinite(a).all() and a.min() >= 0 and a.max() > 0


# --------------------------------------------------------------------------- chapter 12


def test_rendered_is_cached_and_deterministic(tmpcache):
    a = R.rendered("jade", "measured", SC)
    files = sorted(p.name for p in tmpcache.rglob("render-*.npz"))
    b = R.rendered("jade", "measured", SC)              # from the cache
    assert sorted(p.name for p in tmpcache.rglob("render-*.npz")) == files
    np.testing.assert_array_equal(a["image"], b["image"])
    _finite_image(a["image"])
    assert a["size"] == list(R.scene_for("jade", SC).image_size(SC))
    s = a["seconds"]
    assert all(s[k] > 0 for k in ("irradiance", "transport_median", "final"))
    assert s["total"] == pytest.approx(s["irradiance"] + s["transport_median"] + s["final"])


def test_model_image_shares_seed_with_reference():
    # The same representation twice through different cache keys (measured data against its
    # own gather-equivalent: the homogeneous model against its homogeneous data G') gives
    # the same image to float32 round-off: irradiance and seed are shared.
    hom = R.rendered("yellow_wax", "homogeneous", SC)
    gd = R.rendered("yellow_wax", "homogeneous_data", SC)
    m = R.metrics(gd, hom)
    assert m["psnr"] >= R.HOMOGENEOUS_PSNR and m["object_psnr"] >= R.HOMOGENEOUS_PSNR


def test_pipeline_energy_and_log():
    p = R.pipeline(SC)
    assert p["scene"] == "sphere"
    for k in ("E", "B"):
        assert np.isfinite(p[k]).all() and p[k].min() >= 0
    _finite_image(p["image"])
    # energy: the power leaving the chart is at most what entered (rest absorbed or lost)
    assert 0 < p["power_out"] <= p["power_in"]
    lg = p["log"]  # the work of the effects the scene declares, and of no other
    assert (lg["shadow_rays"] > 0) == ("shadowing" in p["effects"])
    assert (lg["indirect_rays"] > 0) == ("indirect" in p["effects"])
    assert lg["max_depth"] == (5 if "indirect" in p["effects"] else 2) and lg["spp"] == 16


def test_scene_objects():
    ob = R.scene_objects(SC)["scenes"]
    assert set(ob) == set(list_scenes())
    for n, v in ob.items():
        d = v["distortion"]
        for ax in ("u", "v", "area"):
            assert 0 <= d[ax]["min"] <= d[ax]["median"] <= d[ax]["max"] < 3, (n, ax, d[ax])
        # the object is scaled so that texels have the data's pitch on average
        assert 0.8 < d["area"]["median"] < 1.25, (n, d["area"])
        assert v["seams"]
    assert ob["plane"]["distortion"]["area"]["max"] == pytest.approx(1.0, abs=1e-6)


def test_effects_switch_off_the_work():
    ef = R.effects_findings(SC)
    assert list(ef["scenes"]) == list(R.render_settings(SC)["effects_scenes"])
    for n, v in ef["scenes"].items():
        full = v["all"]["log"]
        assert set(v["off"]) == set(EFFECTS)          # every effect tried, whatever is declared
        from gensss.render import load_scene

        assert v["declared"] == list(load_scene(n).effects)
        assert v["as_declared"]["effects"] == v["declared"]
        assert tuple(v["all"]["effects"]) == EFFECTS
        for e, o in v["off"].items():
            assert np.isfinite(o["delta_e_mean"]) and o["delta_e_mean"] >= 0
            assert o["object_pixels"] > 0 and o["object_delta_e_p95"] >= 0
            # the fastest of the rounds, each timed; the jitter: the gap between the two
            # fastest rounds of the full render or of this one, whichever is larger; the
            # uncertainty: the jitter or the noise floor, the full render against itself
            t, t_all = o["rounds"], v["all"]["rounds"]
            assert len(t) == len(t_all) == R.render_settings(SC)["effects_rounds"] >= 2
            assert min(t) > 0 and o["saves"] == min(t_all) - min(t)
            gap = [sorted(x)[1] - min(x) for x in (t, t_all)]
            assert o["jitter"] == max(gap) >= 0
            assert o["uncertainty"] == max(o["jitter"], ef["noise"])
            lg = o["log"]
            if e == "shadowing":
                assert lg["shadow_rays"] == 0 < full["shadow_rays"]
            if e == "indirect":
                assert lg["indirect_rays"] == 0 < full["indirect_rays"]
                assert lg["max_depth"] == 2 and full["max_depth"] == 5
            if e == "fresnel_out":
                assert "fresnel_area" not in lg["plugins"] and "fresnel_area" in full["plugins"]
            if e == "specular":
                assert "roughplastic" not in lg["plugins"]
        assert set(ef["visible"][n]) | set(ef["invisible"][n]) == set(v["off"])
    # the placebo: the same full render timed again at the end of every round
    timing = R.effects_timing(SC)
    for n, v in ef["scenes"].items():
        again = timing[n]["again"]
        assert len(again) == len(v["all"]["rounds"]) and min(again) > 0
        assert v["control"] == min(v["all"]["rounds"]) - min(again)
    assert ef["noise"] == max(abs(v["control"]) for v in ef["scenes"].values())


def test_effects_findings_criterion(monkeypatch):
    # judged on the object's pixels: the frame's percentile (diluted, or raised by the
    # floor) says nothing
    de = lambda obj, frame: {"object_delta_e_p95": obj, "delta_e_p95": frame}  # noqa: E731
    off = {"shadowing": {**de(R.VISIBLE_DE - 1e-9, 9.0), "saves": 0.02, "uncertainty": 0.03},
           "fresnel_in": {**de(0.0, 0.0), "saves": -0.02, "uncertainty": 0.03},
           "fresnel_out": {**de(0.0, 0.0), "saves": -0.1, "uncertainty": 0.03},
           "indirect": {**de(R.VISIBLE_DE, 0.0), "saves": 0.2, "uncertainty": 0.03}}

    def scene(declared, p95):
        return {"material": "jade", "all": {}, "off": off, "declared": declared,
                "as_declared": {**de(p95, 0.0), "saves": 0.05, "uncertainty": 0.03}}

    fake = {"scale": SC, "scenes": {"s": scene(["indirect"], 1.0)}}
    monkeypatch.setattr(R, "effects", lambda scale=None: fake)
    f = R.effects_findings(SC)
    assert f["visible"] == {"s": ["indirect"]}
    assert f["invisible"] == {"s": ["shadowing", "fresnel_in", "fresnel_out"]}
    assert f["costly"] == {"s": ["indirect"]}  # a saving within the uncertainty is not a cost
    assert f["slower_without"] == {"s": ["fresnel_out"]}  # nor a loss within it
    # the declaration: exactly what is called for, and its render within the criterion
    (row,) = f["verdicts"]
    assert row["verdict"] == ledger.HOLDS and row["origin"] == "ours"
    for declared, p95, says in ((["shadowing", "indirect"], 1.0, "declares shadowing needlessly"),
                                ([], 1.0, "calls for indirect undeclared"),
                                (["indirect"], R.VISIBLE_DE, "its declared render is visibly off")):
        fake["scenes"]["s"] = scene(declared, p95)
        (row,) = R.effects_findings(SC)["verdicts"]
        assert row["verdict"] == ledger.DOES_NOT_HOLD and says in row["note"], row["note"]


# --------------------------------------------------------------------------- chapter 13


def test_k_sweep_renders():
    ks = R.k_sweep_renders(SC)
    K = list(ks["K"])
    assert K == list(R.render_settings(SC)["sweep_K"])
    assert np.isfinite(ks["psnr"]).all() and (ks["psnr"] > 10).all()
    assert (ks["rmse"] > 0).all()
    # more terms: the image gets closer to the reference (K = 20 against K = 1)
    assert ks["rmse"][-1] < ks["rmse"][0]
    for k in ("irradiance", "transport_median", "final", "total"):
        assert (ks["seconds"][k] > 0).all()
    assert (ks["transport_linear"] > 0).all() and len(ks["transport_linear"]) == len(K)
    for f in (ks["fit_transport"], ks["fit_total"], ks["fit_transport_linear"]):
        assert f["r2"] <= 1.0 and np.isfinite(f["slope"])
    # Fig. 9d's transport seconds are the ones timed in rounds: the stages add the median,
    # the lines are fitted to the fastest round
    st = R.sweep_transport(SC)
    np.testing.assert_array_equal(ks["seconds"]["transport_median"], st["transport_median"])
    np.testing.assert_array_equal(ks["seconds"]["transport_min"], st["transport"])
    np.testing.assert_array_equal(ks["transport_linear"], st["transport_linear"])
    assert ks["fit_transport"] == R.linear_fit(ks["K"], st["transport"])
    assert ks["fit_transport_linear"] == R.linear_fit(ks["K"], st["transport_linear"])
    assert ks["fit_transport_linear_median"] == R.linear_fit(ks["K"],
                                                             st["transport_linear_median"])
    # the exact transport's work: its clip entries per K, from the plan transport built
    from gensss.render.transport import gensss_plan
    for i, K in enumerate(ks["K"]):
        plan = gensss_plan(R.representation(ks["material"], "gensss", SC, K=int(K)))
        assert st["n_clip"][i] == sum(c["n_clip"] or 0 for c in plan)
        assert st["n_recomputed"][i] == sum(c["n_clip"] is None for c in plan)
    fc = ks["fit_transport_cost"]
    assert fc == R.cost_fit({"K": ks["K"], "n_clip": st["n_clip"],
                             "K_recomputed": ks["K"] * st["n_recomputed"]}, st["transport"])
    # two predictors explain at least what K alone does (least squares, nested models)
    assert fc["r2"] >= ks["fit_transport"]["r2"] - 1e-12


def test_sweep_transport_times_every_K_in_rounds():
    st, s = R.sweep_transport(SC), R.render_settings(SC)
    assert list(st["K"]) == list(s["sweep_K"])
    for k in ("transport", "transport_linear"):
        rounds = st[f"{k}_rounds"]
        assert rounds.shape == (s["sweep_rounds"], len(s["sweep_K"])) and (rounds > 0).all()
        np.testing.assert_array_equal(st[k], rounds.min(axis=0))
        np.testing.assert_array_equal(st[f"{k}_median"], np.median(rounds, axis=0))


def test_fig10_11_14():
    f10 = R.fig10(SC)
    assert list(f10["materials"]) == list(FIG10)
    for v in f10["materials"].values():
        assert [r["K"] for r in v["rows"]] == [1, 2, 5]
        for r in v["rows"]:
            _finite_image(r["image"])
            assert np.isfinite(r["psnr"]) and r["rmse"] > 0 and r["bytes"] > 0
    for fig, key, ref in ((R.fig11(SC), "subedit", FIG11), (R.fig14(SC), "nmf", FIG14)):
        assert list(fig["materials"]) == list(ref)
        for v in fig["materials"].values():
            for m in (key, "gensss"):
                assert np.isfinite(v[m]["psnr"]) and v[m]["rmse"] > 0
                _finite_image(v[m]["image"])


def test_fig16_renders():
    f = R.fig16_renders(SC)
    assert list(f["materials"]) == list(R.render_settings(SC)["fig16"])
    for v in f["materials"].values():
        # g(d) and G' are the same numbers: a check of the two transports
        assert v["vs_homogeneous_data"]["object_psnr"] >= R.HOMOGENEOUS_PSNR
        # the rank-1 SVD of G' (what Sect. 6 stores): finite, against G'
        assert v["rank1_vs_homogeneous_data"]["object_psnr"] > 0
        assert np.isfinite(v["vs_measured"]["psnr"]) and v["vs_measured"]["rmse"] > 0


def test_table4_and_table2():
    t4 = R.table4(SC)
    assert [r["material"] for r in t4["rows"]] == list(TABLE3_MATERIALS)
    for r in t4["rows"]:
        assert r["ratio_transport"]["gensss"] == 1.0 and r["ratio_total"]["gensss"] == 1.0
        assert all(np.isfinite(v) and v > 0 for v in r["ratio_transport"].values())
        # the ratios are of the fastest of the side-by-side rounds, every one timed
        rounds = r["transport_rounds"]
        assert set(rounds) == set(r["seconds"])
        for k, ts in rounds.items():
            assert len(ts) == R.render_settings(SC)["sweep_rounds"] and min(ts) > 0
            assert r["ratio_transport"][k] == min(ts) / min(rounds["gensss"])
        # a frame: the material's irradiance and final image once each (the same work for
        # every representation: the fastest of its renders) plus the representation's
        # transport, so frames differ by the transport alone
        sh = r["shared"]
        for st in ("irradiance", "final"):
            assert sh[st] == min(v[st] for v in r["seconds"].values())
        for k, v in r["seconds"].items():
            assert v["frame"] == pytest.approx(sh["irradiance"] + min(rounds[k]) + sh["final"])
            g = r["seconds"]["gensss"]["frame"]
            assert r["ratio_total"][k] == pytest.approx(v["frame"] / g)
        assert r["paper_ratio"]["gensss"] == 1.0
        # profile blending is rendered too, at Table 3's comparable size; no paper value
        assert "blend" in r["seconds"] and "blend" not in r["paper_ratio"]
        # GenSSS's channels as its transport treats them (the text names the evaluated ones)
        gm = R.representation(r["material"], "gensss", SC, K=5)
        assert r["n_offsets"] == gm.n_offsets and len(r["gensss_range"]) == 3
        assert r["gensss_range"] == T.range_modes(gm)
    # the findings name exactly the materials with an evaluated channel, each channel with
    # a range over more than EVAL_FRACTION of the offsets
    f = R.time_findings(SC)
    assert set(f["evaluated"]) == {r["material"] for r in t4["rows"]
                                   if any(p["mode"] == "eval" for p in r["gensss_range"])}
    for chans in f["evaluated"].values():
        for ch in chans:
            n_in, D = map(int, ch.split()[1].split("/"))
            assert n_in > f["eval_fraction"] * D
    t2 = R.table2_images(SC)
    assert len(t2["rows"]) == 8
    for r in t2["rows"]:
        assert np.isfinite(r["psnr"]) and r["rmse"] > 0 and r["seconds"]["total"] > 0


def test_render_cost_front():
    rc = R.render_cost(SC)
    labels = [p["label"] for p in rc["points"]]
    assert len(labels) == len(set(labels))
    assert {"GenSSS", "SVD", "Tucker", "Peers et al.", "SubEdit", "homogeneous",
            "profile blending (Yatagawa et al.)", "measured"} == {
                p["method"] for p in rc["points"]}
    assert rc["front"] and set(rc["front"]) <= set(labels)
    # no point is both faster and more accurate, in the PSNR the figure shows, than a point
    # on the front; every point off it has one that is (at least as good in both)
    pts = {p["label"]: p for p in rc["points"]}
    for f in rc["front"]:
        for p in rc["points"]:
            assert not (p["transport"] < pts[f]["transport"] and p["psnr"] > pts[f]["psnr"])
    for p in rc["points"]:
        if p["label"] not in rc["front"]:
            assert any(pts[f]["transport"] <= p["transport"] and pts[f]["psnr"] >= p["psnr"]
                       for f in rc["front"]), p["label"]
    assert "measured data" in rc["front"]  # PSNR ∞: nothing is more accurate
    # the transports timed side by side in rounds, as Table 4's (each render's median of its
    # own, timed at another moment, put GenSSS K = 1 above K = 2..4 in the standard book)
    scene, mat = R.render_settings(SC)["sweep"]
    plan = R._cost_plan(SC, mat)
    tr = R.transport_rounds(mat, scene, {"measured": ("measured", {}), **{
        f"{m} {lab}": (m, p) for m, lab, p in plan}}, SC)
    assert pts["measured data"]["transport"] == min(tr["measured"])
    for m, lab, _ in plan:
        assert pts[f"{R.METHOD_LABELS[m]} {lab}"]["transport"] == min(tr[f"{m} {lab}"])
        assert len(tr[f"{m} {lab}"]) == R.render_settings(SC)["sweep_rounds"]


@pytest.mark.parametrize("fn, section, n", [("time_findings", "render-times", 3),
                                             ("findings", "renders", 4)])
def test_findings_rows_and_ledger(fn, section, n):
    rows = getattr(R, fn)(SC)["verdicts"]
    assert len(rows) == n
    assert all(r["verdict"] in ledger.VERDICTS for r in rows)
    assert all(r["source"].startswith("gensss.experiments.renders.") for r in rows)
    led = ledger.ledger(SC, sections=[section])
    assert [r["claim"] for r in led] == [r["claim"] for r in rows]


# --------------------------------------------------------------------------- decisions


def test_cost_fit():
    K = np.arange(1, 21)
    n = np.array([0, 5, 9, 9, 8, 7, 7, 6, 5, 5, 4, 3, 3, 3, 3, 2, 2, 2, 2, 2]) * 1e5
    t = 5e-3 + 4e-4 * K + 2e-8 * n
    f = R.cost_fit({"K": K, "n_clip": n, "K_recomputed": 0 * K}, t)
    assert f["r2"] == pytest.approx(1.0)
    assert f["coef"]["K"] == pytest.approx(4e-4) and f["coef"]["n_clip"] == pytest.approx(2e-8)
    assert f["coef"]["K_recomputed"] == 0.0 and f["intercept"] == pytest.approx(5e-3)
    # the same times against K alone: the clip term bends the line
    assert R.linear_fit(K, t)["r2"] < 0.9


def test_linear_fit():
    x = np.arange(1, 21)
    f = R.linear_fit(x, 0.5 + 0.01 * x)
    assert f["slope"] == pytest.approx(0.01) and f["intercept"] == pytest.approx(0.5)
    assert f["r2"] == pytest.approx(1.0)
    noisy = R.linear_fit(x, np.random.default_rng(0).normal(size=20))
    assert noisy["r2"] < 0.5
    assert R.linear_fit(x, np.ones(20))["r2"] == 1.0


def _rows4(ratios):
    return [{"ratio_transport": dict(ratios)} for _ in range(4)]


def test_table4_ordering_on_constructed_rows():
    paper = {k: np.mean([TABLE4[n][k] / TABLE4[n]["gensss"] for n in TABLE4])
             for k in ("measured", "nmf", "subedit", "gensss")}
    assert R.table4_ordering(_rows4(paper))["ok"]
    slow_ref = dict(paper, measured=1.2)
    o = R.table4_ordering(_rows4(slow_ref))
    assert not o["ok"] and not o["checks"]["measured_fastest"]
    fast_nmf = dict(paper, nmf=0.5)
    assert not R.table4_ordering(_rows4(fast_nmf))["checks"]["peers_slowest"]
    far_subedit = dict(paper, subedit=R.SIMILAR_TIME * 1.01)
    assert not R.table4_ordering(_rows4(far_subedit))["checks"]["gensss_like_subedit"]


def _img(v):
    return np.full((4, 4, 3), v)


def test_findings_decisions_on_constructed_inputs(monkeypatch):
    K = np.arange(1, 21)
    n = 1e5 * (K % 3)
    ks = {"K": K, "fit_transport": R.linear_fit(K, 1e-3 * K + 1e-9 * n),
          # no clip: a time that does not follow K (alternating), R² far below 0.98
          "fit_transport_linear": R.linear_fit(K, 1e-3 * (1 + (K % 2))),
          "fit_transport_linear_median": R.linear_fit(K, 1e-3 * (1 + (K % 2))), "rounds": 15,
          "fit_total": R.linear_fit(K, 1 + 1e-3 * K), "n_clip": n,
          # exact: a time that follows K and its clipped entries
          "fit_transport_cost": R.cost_fit({"K": K, "n_clip": n}, 1e-3 * K + 1e-9 * n)}

    def pair(key, base_rmse, g_rmse):
        return {"scene": "s", "reference": _img(1.0),
                key: {"rmse": base_rmse, "psnr": 30.0, "params": {}, "bytes": 1},
                "gensss": {"rmse": g_rmse, "psnr": 40.0, "params": {}, "bytes": 1},
                "paper": {key: ("1 MB", 0.03, 40.0), "gensss": ("1 MB", 0.01, 50.0)}}

    f11 = {"K": 10, "materials": {n: pair("subedit", 0.02, 0.01) for n in FIG11}}
    f14 = {"K": 5, "materials": {n: pair("nmf", 0.02, 0.03 if n == "blue_wax" else 0.01)
                                 for n in FIG14}}
    f10 = {"materials": {n: {"rows": [{"K": 1, "psnr": 35.0, "object_psnr": 35.0,
                                       "object_delta_e_mean": 1.5}]}
                         for n in FIG10}}
    f16 = {"materials": {"jade": {"vs_homogeneous_data": {"psnr": 70.0, "object_psnr": 140.0},
                                  "rank1_vs_homogeneous_data": {"psnr": 70.0,
                                                                "object_psnr": 59.0},
                                  "vs_measured": {"psnr": 30.0, "object_psnr": 30.0}}}}
    paper4 = {k: TABLE4["jade"][k] / TABLE4["jade"]["gensss"] for k in TABLE4["jade"]}
    t4 = {"rows": [{"material": "jade", "ratio_transport": paper4, "paper_ratio": paper4,
                    "gensss_range": [{"mode": "eval", "n_inside": 357}] + 2 * [
                        {"mode": "fft", "n_inside": 9}], "n_offsets": 361}]}
    for name, val in (("k_sweep_renders", ks), ("fig10", f10), ("fig11", f11),
                      ("fig14", f14), ("fig16_renders", f16), ("table4", t4)):
        monkeypatch.setattr(R, name, lambda scale=None, val=val: val)
    v = {r["claim"].split(":")[0].split(" beats")[0]: r["verdict"]
         for r in R.time_findings(SC)["verdicts"] + R.findings(SC)["verdicts"]}
    assert v["Fig. 9d"] == ledger.NOT_REPRODUCED                   # the paper's form bends
    # the fastest rounds and the medians disagree: the rounds cannot decide
    ks["fit_transport_linear_median"] = R.linear_fit(K, 1e-3 * K)
    v2 = {r["claim"].split(":")[0]: r["verdict"] for r in R.time_findings(SC)["verdicts"]}
    assert v2["Fig. 9d"] == ledger.NOT_MEASURABLE
    ks["fit_transport_linear"] = R.linear_fit(K, 1e-3 * K)
    v3 = {r["claim"].split(":")[0]: r["verdict"] for r in R.time_findings(SC)["verdicts"]}
    assert v3["Fig. 9d"] == ledger.REPRODUCED
    assert v["Ours"] == ledger.HOLDS                               # fit to K and clips
    assert v["Table 4"] == ledger.REPRODUCED                       # the paper's own ratios
    (row4,) = [r for r in R.time_findings(SC)["verdicts"] if r["claim"].startswith("Table 4")]
    assert row4["note"].endswith("$(x_i, d)$ because the GA's range holds more than 25 % of "
                                 "the kernel's offsets: jade R 357/361")
    assert v["GenSSS K = 10"] == ledger.REPRODUCED                 # wins on all four
    assert v["GenSSS K = 5"] == ledger.NOT_REPRODUCED              # loses on blue wax
    assert v["Fig. 10"] == ledger.REPRODUCED                       # PSNR 35, ΔE 1.5 ≤ 2
    assert v["Fig. 16"] == ledger.NOT_REPRODUCED   # the rank-1 SVD's 59 dB < 60 dB (g(d): 140)
    # K = 1 is judged on every material, on the object's pixels: one visibly off (artificial
    # stone's mean ΔE 4.3 at 43 dB had passed on the materials' median), or one of low PSNR
    # on the object though the frame's reads high, and it is not
    for bad in ({"psnr": 43.0, "object_psnr": 43.0, "object_delta_e_mean": 4.3},
                {"psnr": 35.0, "object_psnr": 25.0, "object_delta_e_mean": 1.5}):
        worse = {"materials": dict(f10["materials"])}
        worse["materials"][next(iter(FIG10))] = {"rows": [{"K": 1, **bad}]}
        monkeypatch.setattr(R, "fig10", lambda scale=None, val=worse: val)
        (row,) = [r for r in R.findings(SC)["verdicts"] if r["claim"].startswith("Fig. 10")]
        assert row["verdict"] == ledger.NOT_REPRODUCED
        assert f"(plausible on {len(FIG10) - 1} of {len(FIG10)})" in row["ours"]
        assert f"not on {next(iter(FIG10))}" in row["note"]
    # the clip's terms must explain time K alone leaves: times that follow K alone (n_clip
    # unrelated noise-free) reach R² = 1 on the fit to both too, and are not "its clips"
    monkeypatch.setattr(R, "k_sweep_renders", lambda scale=None: dict(
        ks, fit_transport=R.linear_fit(K, 1e-3 * K),
        fit_transport_cost=R.cost_fit({"K": K, "n_clip": n}, 1e-3 * K)))
    (row,) = [r for r in R.time_findings(SC)["verdicts"] if r["claim"].startswith("Ours")]
    assert row["verdict"] == ledger.DOES_NOT_HOLD and "p = 1" in row["ours"]


def test_nested_f_test():
    """Do the extra columns of a least-squares fit explain what the smaller one leaves? Times
    that follow K and the clipped entries (plus noise): a tiny p; times that follow K alone,
    with the same noise: the clip column explains only noise (p well above 0.01)."""
    g = np.random.default_rng(0)
    K = np.arange(1, 21)
    n = 1e5 * np.array([0, 5, 9, 9, 8, 7, 7, 6, 5, 5, 4, 3, 3, 3, 3, 2, 2, 2, 2, 2])
    noise = 2e-5 * g.standard_normal(K.size)
    both = 5e-3 + 4e-4 * K + 2e-9 * n + noise
    f = R.nested_f_test(R.linear_fit(K, both), R.cost_fit({"K": K, "n_clip": n}, both))
    assert f["q"] == 1 and f["dof"] == 17 and f["p"] < 1e-6
    alone = 5e-3 + 4e-4 * K + noise
    f = R.nested_f_test(R.linear_fit(K, alone), R.cost_fit({"K": K, "n_clip": n}, alone))
    assert f["p"] > 0.05
    # the F distribution's own value: F = 4.45 with (1, 17) degrees of freedom is p = 0.05
    # (tables of the F distribution); built from R² values that give that F
    small, big = {"r2": 0.9, "n": 20, "n_params": 2}, {"r2": 0.0, "n": 20, "n_params": 3}
    big["r2"] = 1 - (1 - small["r2"]) / (1 + 4.451 / 17)
    assert R.nested_f_test(small, big)["p"] == pytest.approx(0.05, abs=5e-4)


def test_steady_allocator_reuses_freed_memory_without_page_faults():
    """After it, writing a large block freed and allocated again costs no page faults (the
    timed transports' temporaries are reused); without it, every 4 KiB page faults again.
    Both measured in a fresh process: the setting is process-wide."""
    import platform
    import subprocess
    import sys

    if platform.libc_ver()[0] != "glibc":
        pytest.skip("mallopt is glibc's")
    code = ("import resource, sys, numpy as np; from gensss.experiments import renders as R\n"
            "if sys.argv[1] == 'on': assert R._steady_allocator()\n"
            "a = np.empty(1 << 24); a[:] = 1; del a\n"
            "f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt\n"
            "for _ in range(20):\n"                                 # 32 MiB temporaries
            "    b = np.empty(1 << 22); b[:] = 2; del b\n"
            "print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0)")

    def faults(mode):
        return int(subprocess.run([sys.executable, "-c", code, mode], capture_output=True,
                                  text=True, check=True).stdout.strip())

    # measured here: 10560 page faults without, 0 with (huge pages, where numpy asks for
    # them, make fewer, larger faults: the bounds leave room for either)
    assert faults("off") > 1000      # each temporary mapped and faulted in afresh
    assert faults("on") < 50         # the same memory again


def test_table4_rounds_key_holds_the_scene_not_only_its_name(monkeypatch):
    """An edited scene file (another camera) must re-time Table 4's transports: the key
    held the scene's name only."""
    keys = []
    monkeypatch.setattr(R, "cached_json", lambda key, fn, **kw: keys.append(key) or {})

    class Scene:
        def __init__(self, cam):
            self.cam = cam

        def key(self):
            return ("sphere", repr(self.cam))

    for cam in ((0, 0, 1), (0, 0, 2)):
        monkeypatch.setattr(R, "scene_for", lambda *a, cam=cam, **k: Scene(cam))
        R.transport_rounds("jade", "sphere", {"measured": ("measured", {})}, SC)
    assert keys[0]["scene"] != keys[1]["scene"]


def test_transport_rounds_time_each_after_an_untimed_call(monkeypatch):
    """Table 4's rounds transported each representation once in turn, so each was timed
    right after another's transport, in caches that one had filled (GenSSS K = 5 after the
    measured data's: ~10 % slower on jade); each timed call now follows an untimed one of
    the same representation, after one call each that builds what a renderer precomputes."""
    from types import SimpleNamespace

    calls = []

    def once(rep, pieces, fn):
        calls.append(rep)
        return float(len(calls))

    monkeypatch.setattr(R, "cached_json", lambda key, fn, **kw: fn())
    monkeypatch.setattr(R, "limited", lambda sc, fn: fn)
    monkeypatch.setattr(R, "dkey", lambda *a: "data")
    monkeypatch.setattr(R, "_method_key", lambda *a: {})
    monkeypatch.setattr(R, "scene_for", lambda *a, **k: SimpleNamespace(effects=(),
                                                                        key=lambda: ("s",)))
    monkeypatch.setattr(R, "_irradiance", lambda *a: SimpleNamespace(
        E=None, area=None, layout=SimpleNamespace(to_sample=lambda E, A: [])))
    monkeypatch.setattr(R, "representation", lambda material, method, scale, **p: method)
    monkeypatch.setattr(R, "_steady_allocator", lambda: True)
    monkeypatch.setattr(R, "_transport_once", once)
    out = R.transport_rounds("jade", "sphere", {"a": ("m1", {}), "b": ("m2", {})}, SC)
    n = R.render_settings(SC)["sweep_rounds"]
    assert calls == ["m1", "m2"] + ["m1", "m1", "m2", "m2"] * n
    assert out == {"a": [4.0 + 4 * i for i in range(n)], "b": [6.0 + 4 * i for i in range(n)]}
