"""The materials chapter's experiments at smoke scale."""

import numpy as np
import pytest

from gensss.experiments import materials


def test_albedo_maps_and_profiles():
    r = materials.albedo_maps("smoke", materials=["blue_wax", "jade"])
    w, h, k = r["geometry"]["blue_wax"]
    assert r["maps"]["blue_wax"].shape == (3, h, w)
    assert np.all(r["maps"]["jade"] <= 1 + 1e-9)
    p = materials.profiles("blue_wax", "smoke")
    assert p["values"].shape == (3, k * k) and p["texel"] == (w // 2, h // 2)
    assert np.argmax(p["values"][1]) == k * k // 2  # the peak at d = 0
    assert materials.profiles("blue_wax", "smoke", texel=0)["index"] == 0


def test_validation_summary_on_a_synthetic_result():
    mc = np.ones((3, 4))
    res = {"materials": {"x": {
        "profile": {"mc": mc, "mc_se": mc * 0.01, "rel_err_dipole": np.full((3, 4), 0.1)},
        "R_tot": {"dipole": np.full(3, 0.5), "mc": np.full(3, 0.5), "mc_se": np.full(3, .01),
                  "mitsuba": np.full(3, 0.51), "mitsuba_se": np.full(3, 0.01)},
        "beam": {"z": np.array([[1.0, -4.0, 2.0, np.nan]] * 3)}}}}
    s = materials.validation_summary(res)["x"]
    assert s["rel_err_max"] == pytest.approx(0.1)
    assert s["beam_z_max"] == 4.0 and s["beam_frac_over_3"] == pytest.approx(1 / 3)
    np.testing.assert_allclose(s["R_tot_mitsuba_z"], 0.01 / np.hypot(0.01, 0.01))


def test_reparam_example(tmp_path, monkeypatch):
    monkeypatch.setenv("GENSSS_RESULT_CACHE", str(tmp_path))
    ex = materials.reparam_example("smoke", side=6)
    n = 36
    assert ex["full"].shape == (n, n) and ex["reparam"].shape[0] == n
    assert ex["transformed"].shape == ex["reparam"].shape and ex["genes"].shape == (3, 2)
    # the full matrix holds the reparameterized values (those whose exit is in the crop)
    assert ex["full"].sum() <= ex["reparam"].sum() + 1e-12
    # by default the channel the transformation changes most (beyond the normalization)
    assert ex["change"].shape == (3,) and ex["channel"] == int(np.argmax(ex["change"]))
    g = materials.reparam_example("smoke", side=6, channel=1)
    assert g["channel"] == 1 and np.array_equal(g["change"], ex["change"])
