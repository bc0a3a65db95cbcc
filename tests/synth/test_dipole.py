"""Dipole physics against check values of the Jensen et al. (2001) dipole.

R_tot = (α'/2)(1 + exp(−(4/3) A √(3(1 − α')))) exp(−√(3(1 − α'))) with Jensen's measured
coefficients (marble at η = 1.5, skin1 and ketchup at η = 1.3), per channel R, G, B, to four
digits; the values were checked against the dipole of a public renderer's source, not
computed with this package."""

import numpy as np
import pytest
from scipy.integrate import quad

from gensss.synth.dipole import (
    JENSEN_COEFFICIENTS,
    MODELS,
    boundary_A,
    diffuse_reflectance,
    total_reflectance,
)

# The check values have 4 digits: agreement to half a unit in the last digit.
CHECK = {
    "marble": (1.5, (0.8302, 0.7910, 0.7526)),
    "skin1": (1.3, (0.4360, 0.2273, 0.1310)),
    "ketchup": (1.3, (0.1638, 0.0063, 0.0018)),
}


@pytest.mark.parametrize("name", sorted(CHECK))
def test_total_reflectance_check_values(name):
    eta, want = CHECK[name]
    m = JENSEN_COEFFICIENTS[name]
    got = total_reflectance(m["sigma_a"], m["sigma_s"], eta)
    np.testing.assert_allclose(got, want, atol=0.5e-4)


def test_marble_profile_at_1mm():
    m = JENSEN_COEFFICIENTS["marble"]
    got = diffuse_reflectance(1.0, m["sigma_a"], m["sigma_s"], 1.5)
    np.testing.assert_allclose(got, (0.03485, 0.03433, 0.03368), atol=0.5e-5)


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("name", ["marble", "skin1", "ketchup", "cream"])
def test_radial_integral_equals_closed_form(model, name):
    # 2 pi int r R_d dr by adaptive quadrature (rel. error ~1e-10) vs the closed form.
    m = JENSEN_COEFFICIENTS[name]
    for c in range(3):
        sa, ss = m["sigma_a"][c], m["sigma_s"][c]
        val, _ = quad(lambda r, sa=sa, ss=ss: 2 * np.pi * r * float(
            diffuse_reflectance(r, sa, ss, m["eta"], model)), 0, np.inf, limit=400)
        assert val == pytest.approx(float(total_reflectance(sa, ss, m["eta"], model)),
                                    rel=1e-7)


def test_better_dipole_is_close_but_different():
    # Both models describe the same medium: within 25 % of each other, never identical.
    m = JENSEN_COEFFICIENTS["skin1"]
    j = total_reflectance(m["sigma_a"], m["sigma_s"], 1.3, "jensen")
    b = total_reflectance(m["sigma_a"], m["sigma_s"], 1.3, "better")
    assert np.all(np.abs(b / j - 1) < 0.25) and np.all(b != j)


def test_boundary_A_matched_index_is_one():
    # eta = 1: no internal reflection, A = 1 (fits are accurate to ~1e-2 there).
    assert float(boundary_A(np.float64(1.0))) == pytest.approx(1.0, abs=0.02)
    assert float(boundary_A(np.float64(1.0), "better")) == pytest.approx(1.0, abs=0.02)


def test_unknown_model():
    with pytest.raises(ValueError, match="model"):
        total_reflectance(0.01, 1.0, 1.3, "tripole")


def test_table_complete():
    assert set(JENSEN_COEFFICIENTS) == {"marble", "skin1", "skin2", "apple", "potato",
                                        "cream", "ketchup", "wholemilk", "skimmilk"}
