"""Chapter 15's sweeps at smoke scale: every sweep runs, the variants really change their
knob, and the findings logic on constructed inputs."""

import math

import numpy as np
import pytest

from gensss.experiments import ledger
from gensss.experiments.comparison import ch15_when as W
from gensss.experiments.settings import settings

SC = "smoke"


@pytest.fixture(scope="module", autouse=True)
def tmpcache(smoke_results):
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("GENSSS_RESULT_CACHE", str(smoke_results))
        yield


@pytest.mark.parametrize("name", list(W.SWEEPS))
def test_every_sweep_runs_at_smoke_with_finite_ratios(name):
    sw = W.SWEEP_FUNCTIONS[name](SC)
    vals = list(settings("when", SC)["values"][name])
    assert sw["values"] == vals and len(sw["points"]) == len(vals)
    assert set(sw["ratio"]) == set(W.methods_here())
    for m, r in sw["ratio"].items():
        assert len(r) == len(vals) and all(math.isfinite(x) and x > 0 for x in r), (m, r)
    for p in sw["points"]:
        g = p["gensss"]
        assert math.isfinite(g["rmse"]) and g["rmse"] > 0 and g["seconds"] > 0
        for m, e in p["methods"].items():
            # ratio is the baseline's RMSE over GenSSS's on the same variant
            assert e["ratio"] == pytest.approx(e["rmse"] / g["rmse"], rel=1e-12)
            if m != "homogeneous" and e["rule"] == "within 5%":
                assert abs(e["bytes"] / p["budget"] - 1) <= 0.05, (m, e["bytes"], p["budget"])


def test_variant_changes_only_its_key():
    base, _ = W.variant_recipe("contrast", W.base_value("contrast"))
    r, ch = W.variant_recipe("vein_opacity", 6.0)
    assert list(ch) == ["veins.tau_per_mm"]
    assert r.spec["veins"]["tau_per_mm"] == pytest.approx([4.8, 3.6, 4.8], rel=1e-12)
    for k in ("variation", "anisotropy", "acquisition", "seed", "width", "kernel"):
        assert r.spec[k] == base.spec[k], k
    iso, ch = W.variant_recipe("anisotropy", 1.0)
    assert "anisotropy" not in iso.spec and iso.materials["jade"]["anisotropy"] == 1.0
    quiet, ch = W.variant_recipe("noise", None)
    assert "photons" not in quiet.spec["acquisition"] and ch == {"acquisition.photons": None}
    # the recipe's own value is one variant whatever sweep names it: fitted once
    keys = {str(W.variant_key(n, W.base_value(n), SC)) for n in W.SWEEPS}
    assert len(keys) == 1
    assert W.variant_key("noise", 1e4, SC) != W.variant_key("noise", None, SC)
    with pytest.raises(ValueError, match="unknown sweep"):
        W.variant_recipe("colour", 1.0)


def test_higher_anisotropy_gives_more_elliptical_profiles():
    # Σ_d R d dᵀ of a stretched profile is ∝ A Aᵀ, so sqrt(λ1/λ2) is 1 for isotropic data
    # and grows with D1/D2; noise and the meandering axis (mixed along the segment) pull
    # it towards 1, so only the order and a clear gap are asserted.
    e = [W.ellipticity(W.variant_data("anisotropy", a, SC)) for a in (1.0, 3.0, 6.0)]
    assert abs(e[0] - 1) < 0.1, e             # isotropic up to noise and the edge cut
    assert e[0] + 0.1 < e[1] < e[2], e


def test_ellipticity_of_a_planted_ellipse():
    # one texel, k = 41, profile exp(-0.7 |A^-1 d|) with a1/a2 = 2 along x: the moment
    # ratio is 2 for the continuous, untruncated profile; the kernel's edge (the profile
    # is 1e-6 of its peak there along the long axis) and the texel grid move it by < 1 %
    from gensss.data import ScatteringData, offsets

    k = 41
    d = offsets(k).astype(float)
    q = np.sqrt((d[:, 1] / 2 ** 0.5) ** 2 + (d[:, 0] * 2 ** 0.5) ** 2)
    v = np.broadcast_to(np.exp(-0.7 * q), (3, 1, k * k)).copy()
    e = W.ellipticity(ScatteringData(v, width=1, height=1, kernel=k))
    assert e == pytest.approx(2.0, rel=0.01)
    iso = np.broadcast_to(np.exp(-0.7 * np.hypot(*d.T)), (3, 1, k * k)).copy()
    assert W.ellipticity(ScatteringData(iso, width=1, height=1, kernel=k)) == pytest.approx(
        1.0, abs=1e-9)


def test_other_knobs_change_the_data():
    a, b = (W.variant_data("vein_opacity", t, SC) for t in (0.0, 6.0))
    assert np.asarray(b.values).sum() < np.asarray(a.values).sum()      # veins block light
    a, b = (W.variant_data("noise", p, SC) for p in (1e4, None))
    # shot noise: relative spread sqrt(v / photons) per entry
    assert not np.allclose(a.values, b.values)
    a, b = (W.variant_data("contrast", c, SC) for c in (0.0, 1.2))
    tot = [np.asarray(x.values).sum(axis=2).std() for x in (a, b)]
    assert tot[1] > tot[0]                                # the albedo varies more


def _sweep(ratios, values=(1, 2, 3)):
    # the points: tucker's first fit stopped at its cap (converged False), svd has no flag
    return {"values": list(values), "knob": "knob: test", "ratio": ratios,
            "seconds": {m: [1.0] * len(values) for m in ratios},
            "gensss_seconds": [4.0] * len(values),
            "points": [{"methods": {m: {"seconds": 1.0, **({"converged": i > 0}
                                                           if m == "tucker" else {})}
                                    for m in ratios}} for i in range(len(values))]}


def test_findings_logic_on_constructed_inputs():
    # svd loses at every value, tucker beats GenSSS at the last one; homogeneous is no
    # rival (its ratio below 1 must not count)
    sw = _sweep({"svd": [1.5, 1.2, 1.1], "tucker": [1.3, 1.01, 0.8],
                 "homogeneous": [0.5, 0.5, 0.5]})
    sm = W.summarize(sw)
    assert sm["rivals"] == ["svd", "tucker"]
    assert sm["by_method"]["tucker"] == {"gensss_wins": [1], "loses": [3], "ties": [2],
                                         "min_ratio": 0.8, "max_ratio": 1.3,
                                         "time_ratio": 0.25, "capped": 1, "fits": 3,
                                         "first": 1.3, "last": 0.8,
                                         "trend": "falls"}
    assert sm["wins_all"] == [1] and sm["loses_any"] == [3] and not sm["holds"]
    assert [b["method"] for b in sm["best_rival"]] == ["tucker", "tucker", "tucker"]
    f = W.findings_from({"a": sw, "b": _sweep({"svd": [2.0, 3.0, 1.5],
                                                "tucker": [0.9, 0.9, 0.91]})}, SC)
    assert f["holds"] == [] and f["fails"] == ["a", "b"]
    assert f["beaten_everywhere"] == [] and f["trends"]["svd"] == {"a": "falls",
                                                                   "b": "falls"}
    assert f["trends"]["tucker"]["b"] == "flat"          # 0.9 -> 0.91 is within 2 %
    f = W.findings_from({"a": sw, "b": _sweep({"svd": [2.0, 3.0, 1.5]})}, SC)
    assert f["holds"] == ["b"] and f["fails"] == ["a"]
    v = {r["source"].rsplit(".", 1)[1]: r["verdict"] for r in f["verdicts"]}
    # one paper claim ("more accurate at equal storage") tested six ways by our own sweeps:
    # rows of ours, which hold or do not (counted as six paper claims, they had made it six)
    assert v == {"a": ledger.DOES_NOT_HOLD, "b": ledger.HOLDS}
    assert {r["origin"] for r in f["verdicts"]} == {"ours"}
    assert "beats GenSSS at 3" in f["sentences"]["a"]


def test_findings_registers_a_ledger_row_per_sweep(monkeypatch):
    import gensss.experiments.comparison as C

    fake = {n: _sweep({"svd": [1.5, 1.5, 1.5]}) for n in W.SWEEPS}
    monkeypatch.setattr(W, "findings", lambda scale=None: W.findings_from(fake, SC))
    rows = ledger.CLAIMS["when"][1](SC)
    assert len(rows) == len(W.SWEEPS) and all(r["verdict"] == ledger.HOLDS for r in rows)
    assert C.CHAPTERS["15-when-gensss-wins"] is W
