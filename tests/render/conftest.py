"""Fixtures per Mitsuba variant; a variant missing (or broken) here skips its tests."""

import pytest

VARIANTS = ("scalar_rgb", "llvm_ad_rgb")


@pytest.fixture(params=VARIANTS)
def mi_variant(request):
    pytest.importorskip("mitsuba")
    from gensss.render import variants

    name = request.param
    if not variants.available(name):
        pytest.skip(f"Mitsuba variant {name} is not usable on this machine")
    return name


def homogeneous(width=24, height=20, kernel=7, albedo=(0.8, 0.5, 0.3), pitch_mm=1.0,
                eta=1.4):
    """A homogeneous sample: every texel has the same radial profile (rows sum to
    ``albedo`` away from the edges; responses leaving the sample are 0)."""
    import numpy as np

    import gensss as gs

    r = gs.data.radius(kernel)
    prof = np.exp(-r / 1.5)
    prof /= prof.sum()
    v = np.asarray(albedo)[:, None, None] * np.broadcast_to(prof, (3, width * height,
                                                                   kernel * kernel))
    d = gs.ScatteringData(np.ascontiguousarray(v), width=width, height=height, kernel=kernel)
    mask = gs.data.exit_inside(width, height, kernel)
    return gs.ScatteringData(d.values * mask[None], width=width, height=height, kernel=kernel,
                             pitch_mm=pitch_mm, name="homogeneous",
                             meta={"materials": {"m": {"eta": eta}}})


@pytest.fixture
def homog():
    return homogeneous()


@pytest.fixture
def user_scene(tmp_path):
    """A Mitsuba XML scene of one's own (scene.xml, with its mesh blob.ply beside): a camera,
    a spot, a floor, the translucent sphere mesh "blob" with uvs, a sphere primitive "ball"
    (:func:`gensss_testing.write_user_scene`)."""
    pytest.importorskip("mitsuba")
    from gensss_testing import write_user_scene

    return write_user_scene(tmp_path)
