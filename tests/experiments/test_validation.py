"""Smoke scale of the validation experiment: shapes, units and statistical agreement."""

import numpy as np
import pytest

from gensss.experiments.validation import dipole_vs_mc_vs_mitsuba

# |difference| / combined standard error of two unbiased estimators; see tests/render.
Z = 5.0


@pytest.fixture(scope="module")
def smoke():
    pytest.importorskip("mitsuba")
    return dipole_vs_mc_vs_mitsuba("smoke", rng=0)


@pytest.mark.mitsuba
def test_smoke_layout(smoke):
    assert smoke["scale"] == "smoke"
    r = smoke["materials"]["skin1"]
    B = r["profile"]["r_mm"].shape[0]
    for key in ("dipole", "mc", "mc_se", "rel_err_dipole"):
        assert r["profile"][key].shape == (3, B)
    assert r["profile"]["r_edges"].shape == (B + 1,)
    for key in ("dipole", "mc", "mc_se", "mitsuba", "mitsuba_se"):
        assert r["R_tot"][key].shape == (3,)
        assert np.all(np.isfinite(r["R_tot"][key]))
    assert r["beam"]["mitsuba"].shape == (3, B)
    # Jensen et al.'s skin1 at its own index (eta = 1.3): R_tot = 0.4360, 0.2273, 0.1310.
    np.testing.assert_allclose(r["fresnel"]["R_tot_dipole"], [0.4360, 0.2273, 0.1310],
                               atol=1e-4)


@pytest.mark.mitsuba
def test_smoke_mc_agrees_with_mitsuba(smoke):
    R = smoke["materials"]["skin1"]["R_tot"]
    z = (R["mitsuba"] - R["mc_finite_slab"]) / np.hypot(R["mitsuba_se"],
                                                          R["mc_finite_slab_se"])
    assert np.all(np.abs(z) < Z), z


def test_without_mitsuba_runs_and_fills_none():
    # Ketchup absorbs strongly: short walks keep this cheap.
    out = dipole_vs_mc_vs_mitsuba("smoke", materials=["ketchup"], mitsuba=False, rng=1)
    r = out["materials"]["ketchup"]
    assert r["R_tot"]["mitsuba"] is None and r["beam"]["mitsuba"] is None
    # The Monte Carlo profile integrates to at most R_tot.
    area = np.pi * np.diff(r["profile"]["r_edges"] ** 2)
    assert np.all((r["profile"]["mc"] * area).sum(1) <= r["R_tot"]["mc"] + 1e-12)


def test_unknown_material():
    with pytest.raises(ValueError, match="jade"):
        dipole_vs_mc_vs_mitsuba("smoke", materials=["jade"], mitsuba=False)
