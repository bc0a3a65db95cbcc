"""The claims ledger: registry, rows, verdicts."""

import pytest

from gensss.experiments import ledger


def test_row_checks_verdict():
    with pytest.raises(ValueError, match="verdict"):
        ledger.row("c", "1", "1", "maybe", "src")
    with pytest.raises(ValueError, match="origin"):
        ledger.row("c", "1", "1", ledger.REPRODUCED, "src", origin="theirs")
    assert ledger.row("c", "1", "1", ledger.REPRODUCED, "src")["origin"] == "paper"
    with pytest.raises(ValueError, match="kind"):
        ledger.row("c", "1", "1", ledger.REPRODUCED, "src", kind="guess")
    assert ledger.row("c", "1", "1", ledger.REPRODUCED, "src")["kind"] == "measured"


def test_a_claim_of_ours_holds_or_not_and_a_paper_claim_is_reproduced_or_not():
    """Our own claims have no original to reproduce: a row of origin "ours" words the
    verdict it is given as holds / does not hold; a paper row refuses those words."""
    ours = [ledger.row("c", "—", "1", v, "src", origin="ours")["verdict"]
            for v in (ledger.REPRODUCED, ledger.NOT_REPRODUCED, ledger.NOT_MEASURABLE,
                      ledger.HOLDS)]
    assert ours == [ledger.HOLDS, ledger.DOES_NOT_HOLD, ledger.NOT_MEASURABLE, ledger.HOLDS]
    with pytest.raises(ValueError, match="origin 'paper' must be one of"):
        ledger.row("c", "1", "1", ledger.HOLDS, "src")


def test_register_and_failing_claim():
    @ledger.claim("test-ok", order=1000)
    def ok(scale):
        return [ledger.row("two", "2", "2", ledger.REPRODUCED, "test")]

    @ledger.claim("test-bad", order=1001)
    def bad(scale):
        raise RuntimeError("boom")

    try:
        rows = ledger.ledger("smoke", sections=["test-ok", "test-bad"])
        assert [r["section"] for r in rows] == ["test-ok", "test-bad"]
        assert rows[1]["verdict"] == ledger.NOT_MEASURABLE and "boom" in rows[1]["ours"]
    finally:
        ledger.unregister("test-ok")
        ledger.unregister("test-bad")
    assert "test-ok" not in ledger.CLAIMS


def test_formula_and_dipole_claims_reproduced():
    rows = ledger.ledger("smoke", sections=["table2-sizes", "dipole"])
    assert len(rows) == 6
    # the paper's rows reproduced, our own (the dipole's check values) hold
    assert [r["verdict"] for r in rows] == [ledger.REPRODUCED] * 3 + [ledger.HOLDS] * 3, rows
    # Table 2's sizes are the paper's numbers; the dipole's check values are Jensen et al.'s,
    # a check of our own lab, which the tally counts apart from the paper's claims
    assert [r["origin"] for r in rows] == ["paper"] * 3 + ["ours"] * 3
    # both are arithmetic: formulas and check values, which any correct code reproduces
    assert {r["kind"] for r in rows} == {"arithmetic"}


def test_verdicts_at_another_scale_are_looked_up_never_computed(tmp_path, monkeypatch):
    """``beside``: the other scale's rows come from its result cache only; a claim whose
    result is not stored there shows as missing (and is not computed), one whose verdict
    differs is flagged."""
    from gensss.experiments.cache import cached_json

    monkeypatch.setenv("GENSSS_RESULT_CACHE", str(tmp_path))
    calls = []

    def measured(scale):
        calls.append(scale)
        return {"x": {"smoke": 1.0, "standard": 3.0}[scale]}

    @ledger.claim("test-beside", order=1002)
    def claim(scale):
        r = cached_json({"kind": "test-beside"}, lambda: measured(scale), scale=scale)
        v = ledger.REPRODUCED if r["x"] < 2 else ledger.NOT_REPRODUCED
        return [ledger.row("x below 2", "< 2", f"{r['x']:g}", v, "test")]

    try:
        (r,) = ledger.ledger("smoke", sections=["test-beside"], beside="standard")
        assert calls == ["smoke"]                      # standard looked up, not computed
        assert r["beside"] is None and r["agrees"] is None
        assert ledger.beside_text(r) == "not in the cache"
        cached_json({"kind": "test-beside"}, lambda: measured("standard"), scale="standard")
        (r,) = ledger.ledger("smoke", sections=["test-beside"], beside="standard")
        assert r["beside"] == {"scale": "standard", "ours": "3",
                               "verdict": ledger.NOT_REPRODUCED}
        assert r["agrees"] is False and "(differs)" in ledger.beside_text(r)
        (r,) = ledger.ledger("standard", sections=["test-beside"], beside="standard")
        assert "beside" not in r                       # no second scale at the scale itself
    finally:
        ledger.unregister("test-beside")


def test_lookup_only_refuses_to_build_a_material(tmp_path):
    from gensss import synth
    from gensss._io import NotCached, lookup_only

    with lookup_only(), pytest.raises(NotCached, match="jade"):
        synth.build("jade", "smoke", tmp_path)
    assert not list(tmp_path.glob("*.npy"))


@pytest.mark.parametrize("hits, own, verdict", [
    (0, 0.5, ledger.NOT_REPRODUCED),   # 0 of 6: fewer than half, p = 0.016
    (3, 0.5, ledger.NOT_MEASURABLE),
    (5, 0.5, ledger.NOT_MEASURABLE),   # 5 of 6: p = 0.11, not established (was reproduced)
    (5, 0.0, ledger.REPRODUCED)])      # 6 of 6: p = 0.016
def test_ga_optimum_is_decided_over_its_seeded_runs(monkeypatch, hits, own, verdict):
    # The chapter's own GA run misses the grid optimum by ``own``; of 5 further runs at the
    # paper's population (10 per gene = 20) ``hits`` come within 1 %: the verdict needs
    # more than half of the 6 runs at 5 % significance (one-sided binomial test), and the
    # runs at population 50 do not count.
    import numpy as np

    from gensss.experiments import search

    def run(P, i, gap):
        return {"population": P, "run": i, "x": np.zeros(2), "value": 1.0 + gap,
                "value_search": 1.0, "seconds": 0.1, "evaluations": 50 * P, "generations": 50}

    cmp = {"material": "m", "channel": 1, "grid": {"value": 1.0},
           "methods": {"GA": {"x": np.zeros(2), "value": 1.0 + own, "seconds": 0.2,
                              "evaluations": 1000},
                       "CMA-ES": {"x": np.zeros(2), "value": 1.0, "seconds": 0.3,
                                  "evaluations": 1000}},
           "ga_sweep": [run(20, i, 0.0 if i < hits else 0.3) for i in range(5)]
           + [run(50, i, 0.0) for i in range(5)]}
    monkeypatch.setattr(search, "optimizer_comparison", lambda scale=None: cmp)
    rows = {r["claim"]: r for r in ledger.CLAIMS["ga-optimum"][1]("smoke")}
    r = rows["the GA finds the optimum of the transformation's genes"]
    assert r["verdict"] == verdict
    assert f"in {hits + (own == 0)} of 6 seeded runs" in r["ours"]
    if own:
        assert "the chapter's own run is not: +50.00 %" in r["ours"]
    assert "population 50: 5/5" in r["note"] and "binomial" in r["note"]


def test_fewer_generations_need_a_significant_paired_difference():
    """The max-normalization row was 'reproduced' on 63.2 vs 67.3 mean generations, a mean
    two materials moved while the others went either way; it now needs a one-sided
    Wilcoxon signed-rank p below GENERATIONS_P over the materials. Reference values: the
    exact distribution for n = 8, where all eight negative gives p = 1/256."""
    assert ledger.generations_test([-1, -2, -3, -4, -5, -6, -7, -8]) == pytest.approx(1 / 256)
    assert ledger.generations_test([-12.7, 1, -2.7, 0, -21.3, 1, 0.3, 2]) > ledger.GENERATIONS_P
    assert ledger.generations_test([0, 0, 0]) == 1.0
    assert ledger.generations_test([1, 2, 3, 4, 5, 6]) > 0.9  # more, not fewer


def test_per_channel_genes_need_most_materials_in_every_deciding_pair():
    """2 wins and 6 ties of 8 materials had read "reproduced" (wins against losses, the
    ties left out); the claim now needs more than half of the materials better, in every
    pair that decides (the power pair cannot: channel_sharing)."""
    def pair(better, worse=0, decides=True):
        return {"better": better, "worse": worse, "n": 8, "decides": decides}

    assert ledger.sharing_verdict([pair(2), pair(2)]) == ledger.NOT_REPRODUCED
    assert ledger.sharing_verdict([pair(5), pair(4)]) == ledger.NOT_REPRODUCED  # 4 of 8: half
    assert ledger.sharing_verdict([pair(5), pair(6, 1)]) == ledger.REPRODUCED
    assert ledger.sharing_verdict([pair(5), pair(0, 8, decides=False)]) == ledger.REPRODUCED
    assert ledger.sharing_verdict([pair(8, decides=False)]) == ledger.NOT_REPRODUCED
