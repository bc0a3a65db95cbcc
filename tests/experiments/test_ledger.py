"""The claims ledger: registry, rows, verdicts."""

import pytest

from gensss.experiments import ledger


def test_row_checks_verdict():
    with pytest.raises(ValueError, match="verdict"):
        ledger.row("c", "1", "1", "maybe", "src")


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
    assert all(r["verdict"] == ledger.REPRODUCED for r in rows), rows
