"""scalar_rgb (the fallback) and llvm_ad_rgb render the same image within Monte Carlo noise.

As Mitsuba's own test suite does, the comparison is statistical: each variant renders R
independent seeds; per 4 × 4 pixel block, the two means over the seeds are compared by a
two-sided z-test with the standard errors estimated from the seed-to-seed spread, at a
family-wise level α = 1 % over all blocks and channels (Šidák correction). The same test
rejects an image 10 % brighter, so it has the power to fail.
"""

import numpy as np
import pytest

pytest.importorskip("mitsuba")

from gensss.render import irradiance, load_scene, render_with  # noqa: E402
from gensss.render import variants as V  # noqa: E402

pytestmark = pytest.mark.mitsuba
SEEDS = 8
SIZE = (16, 16)
ALPHA = 0.01


def _blocks(imgs):
    """(R, h, w, 3) -> (R, blocks·3): means over 4 × 4 pixel blocks."""
    R, h, w, c = imgs.shape
    return imgs.reshape(R, h // 4, 4, w // 4, 4, c).mean(axis=(2, 4)).reshape(R, -1)


def same_within_noise(a, b, alpha=ALPHA):
    """True when no block mean differs significantly (see the module docstring)."""
    from scipy.stats import norm

    A, B = _blocks(a), _blocks(b)
    se = np.sqrt(A.var(0, ddof=1) / len(A) + B.var(0, ddof=1) / len(B))
    d = A.mean(0) - B.mean(0)
    z = np.abs(d) / np.where(se > 0, se, np.inf)
    z = np.where((se == 0) & (d != 0), np.inf, z)
    p = 2 * norm.sf(z)
    level = 1 - (1 - alpha) ** (1 / p.size)
    return bool(p.min() > level)


@pytest.fixture(scope="module")
def both():
    for v in ("scalar_rgb", "llvm_ad_rgb"):
        if not V.available(v):
            pytest.skip(f"Mitsuba variant {v} is not usable on this machine")
    from gensss.synth import load_material

    data = load_material("jade", "smoke")
    sc = load_scene("sphere").with_effects(["shadowing", "fresnel_in", "specular"])
    out = {}
    for v in ("scalar_rgb", "llvm_ad_rgb"):
        irr = irradiance(sc, data, variant=v)
        res = [render_with(data, irr, size=SIZE, seed=s) for s in range(SEEDS)]
        out[v] = (irr, np.stack([r.image for r in res]), res[0].mask)
    V.use("llvm_ad_rgb")
    return out


def test_irradiance_is_the_same(both):
    """E and the texel areas are deterministic: the variants agree to float32 rounding."""
    (a, _, _), (b, _, _) = both["scalar_rgb"], both["llvm_ad_rgb"]
    np.testing.assert_allclose(a.E, b.E, rtol=1e-4, atol=1e-6 * b.E.max())
    np.testing.assert_allclose(a.area, b.area, rtol=1e-4)


def test_object_masks_agree(both):
    """The object's pixels come from one camera ray per pixel centre: no noise, the same."""
    a, b = both["scalar_rgb"][2], both["llvm_ad_rgb"][2]
    assert a.any() and not a.all()
    np.testing.assert_array_equal(a, b)


def test_images_agree_within_noise(both):
    a, b = both["scalar_rgb"][1], both["llvm_ad_rgb"][1]
    assert np.isfinite(a).all() and np.isfinite(b).all()
    assert same_within_noise(a, b)


def test_the_test_can_fail(both):
    a, b = both["scalar_rgb"][1], both["llvm_ad_rgb"][1]
    assert not same_within_noise(1.1 * a, b)
