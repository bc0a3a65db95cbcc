"""gensss.display: the layout rule, the sRGB encoding and the exposure that figures and
image metrics share."""

import numpy as np
import pytest

from gensss.display import auto_exposure, hwc


def test_auto_exposure_shows_the_percentile_as_white():
    img = np.linspace(0.0, 2.0, 3 * 40 * 50).reshape(40, 50, 3)
    assert auto_exposure(img) == pytest.approx(1.0 / np.percentile(img, 99.5), rel=1e-12)


def test_auto_exposure_of_a_mostly_dark_image_uses_its_maximum():
    """Under 0.5 % of the pixels lit: the 99.5th percentile is 0, and 1 (the old answer)
    showed a dim spot as black; the maximum shows it."""
    img = np.zeros((100, 100, 3))
    img[3, 4] = 1e-3
    assert auto_exposure(img) == pytest.approx(1e3, rel=1e-12)


@pytest.mark.parametrize("img", [np.zeros((4, 4, 3)), np.full((4, 4, 3), np.nan),
                                 np.full((4, 4, 3), np.inf), np.full((4, 4, 3), 1e-320)],
                         ids=["zero", "nan", "inf", "subnormal"])
def test_auto_exposure_is_one_where_there_is_no_finite_white(img):
    assert auto_exposure(img) == 1.0


def test_hwc_reads_the_ambiguous_layout_as_told():
    a = np.arange(27.0).reshape(3, 3, 3)
    assert np.array_equal(hwc(a, "first"), np.moveaxis(a, 0, -1))
    assert np.array_equal(hwc(a, "last"), a)
    with pytest.raises(ValueError, match=r"image: expected an RGB image .* got \(2, 2\)"):
        hwc(np.zeros((2, 2)))
