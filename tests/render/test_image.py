"""gensss.render.image.compare and difference_x10: images are measured as they are shown,
relative to the displayed white (no Mitsuba needed: plain arrays)."""

import numpy as np
import pytest

from gensss.display import auto_exposure, srgb
from gensss.metrics import delta_e2000
from gensss.render import compare, difference_x10


@pytest.fixture
def pair():
    rng = np.random.default_rng(3)
    ref = rng.uniform(0.05, 0.4, (60, 80, 3))
    return ref, ref * rng.uniform(0.9, 1.1, ref.shape)


def test_compare_measures_at_the_displayed_exposure(pair):
    ref, tst = pair
    m = compare(ref, tst)
    ex = auto_exposure(ref)
    assert m["exposure"] == ex and m["white"] == pytest.approx(1.0 / ex)
    de = np.asarray(delta_e2000(np.clip(ref * ex, 0, 1), np.clip(tst * ex, 0, 1)))
    assert m["delta_e_mean"] == pytest.approx(float(de.mean()), rel=1e-12)
    mse = float(np.mean((srgb(ref, ex) - srgb(tst, ex)) ** 2))  # the displayed values, peak 1
    assert m["psnr"] == pytest.approx(10 * np.log10(1.0 / mse), rel=1e-9)
    assert m["rmse"] == pytest.approx(float(np.sqrt(np.mean((ref - tst) ** 2))), rel=1e-9)


@pytest.mark.parametrize("c", [1e-3, 7.0, 1e4])
def test_compare_is_unchanged_when_both_images_are_scaled(pair, c):
    """Radiance in other units, or a brighter light on the same scene, is the same picture:
    PSNR and CIEDE2000 stay (to float round-off, 1e-9 relative). At the old fixed exposure
    1, the ΔE of the ×1e-3 pair was of two black images, and of the ×1e4 pair of two white
    ones."""
    ref, tst = pair
    a, b = compare(ref, tst), compare(c * ref, c * tst)
    for k in ("psnr", "delta_e_mean", "delta_e_p95", "delta_e_max"):
        assert b[k] == pytest.approx(a[k], rel=1e-9), k


def test_a_highlight_or_a_hot_pixel_does_not_set_the_psnr(pair):
    """A highlight in one pixel of both images leaves the PSNR where it was (within
    0.01 dB): with the reference's maximum as peak it had lifted it by
    20·log10(100 / 0.4) ≈ 48 dB. A hot pixel that differs, at 10⁹ times white, shows
    white in both: of the linear values with the displayed white as peak, its error had
    sent the PSNR below zero."""
    ref, tst = (x.copy() for x in pair)
    before = compare(ref, tst)["psnr"]
    ref[5, 5] = tst[5, 5] = 100.0
    assert abs(compare(ref, tst)["psnr"] - before) < 0.01
    ref[7, 7], tst[7, 7] = 1e9, 3e9
    assert abs(compare(ref, tst)["psnr"] - before) < 0.01


def test_difference_x10_is_relative_to_the_displayed_white(pair):
    ref, _ = pair
    white = 1.0 / auto_exposure(ref)
    test = ref + 0.03 * white  # 3 % of white everywhere: ×10 shows 0.3 on jet
    import matplotlib

    want = matplotlib.colormaps["jet"](0.3)[:3]
    np.testing.assert_allclose(difference_x10(ref, test), np.broadcast_to(want, ref.shape),
                               atol=1e-6)


def test_bad_inputs_are_refused_with_the_reason(pair):
    ref, tst = pair
    with pytest.raises(ValueError, match="all zero"):
        compare(np.zeros_like(ref), tst)
    with pytest.raises(ValueError, match="all zero"):
        difference_x10(np.zeros_like(ref), tst)
    with pytest.raises(ValueError, match="exposure must be a positive finite number"):
        compare(ref, tst, exposure=float("nan"))
    with pytest.raises(ValueError, match="differ in shape"):
        compare(ref, tst[:-1])
