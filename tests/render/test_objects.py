"""Objects (one clean uv chart each, outward normals, on the floor) and the mappings of a
sample onto a chart (scale, tile, crop with light across the seams)."""

import numpy as np
import pytest

from gensss.render.objects import chart_area, layout, make_object
from gensss.render.transport import transport

SHAPES = [{"shape": "sphere"}, {"shape": "ellipsoid", "radii": [1.6, 0.8, 0.8]},
          {"shape": "torus", "minor": 0.4}, {"shape": "cylinder"}, {"shape": "plane"},
          {"shape": "globe"}]


@pytest.mark.parametrize("obj", SHAPES, ids=[o["shape"] for o in SHAPES])
def test_chart_is_clean(obj):
    pytest.importorskip("pyvista")
    m = make_object(obj, (32, 24))
    uv = m.UV[m.F]
    e, f = uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]
    a_uv = 0.5 * (e[:, 0] * f[:, 1] - e[:, 1] * f[:, 0])
    # One chart covering [0, 1]² once, with no wrap-around triangle (the whole chart would be
    # covered twice): the uv areas add up to 1 (the pole rows' zero-area triangles are kept
    # for that; tolerance: float rounding of the grid).
    assert abs(np.abs(a_uv).sum() - 1) < 1e-9
    assert np.ptp(uv[..., 0], axis=1).max() < 0.5 and np.ptp(uv[..., 1], axis=1).max() < 0.5
    # The winding agrees with the outward normals, and they have unit length.
    g = np.cross(m.P[m.F[:, 1]] - m.P[m.F[:, 0]], m.P[m.F[:, 2]] - m.P[m.F[:, 0]])
    big = np.linalg.norm(g, axis=1) > 1e-9 * np.linalg.norm(g, axis=1).max()
    assert (np.einsum("ij,ij->i", g, m.N[m.F].sum(1))[big] > 0).all()
    np.testing.assert_allclose(np.linalg.norm(m.N, axis=1), 1, atol=1e-12)
    assert m.P[:, 2].min() >= -1e-12, "objects rest on (or above) the floor z = 0"
    assert chart_area(m) > 0


def test_texel_size_from_pitch():
    """scale: the chart is the sample; crop/tile: the data's pitch; the crop leaves k // 2
    texels on each side of a periodic axis for light crossing the seam."""
    lay = layout({"mode": "scale"}, 32, 20, 7, 0.5, (True, False))
    assert lay.chart == (32, 20) and lay.texel_mm == (0.5, 0.5)
    lay = layout({"mode": "scale", "chart": [2.0, 1.0]}, 32, 20, 7, 0.5, (True, False))
    assert lay.chart == (32, 20) and lay.texel_mm == (1.0, 0.5)
    lay = layout({"mode": "crop"}, 32, 20, 7, 0.5, (True, False))
    assert lay.chart == (26, 20) and lay.offset == (3, 0)
    lay = layout({"mode": "crop"}, 32, 20, 7, 0.5, (True, True))
    assert lay.chart == (26, 14) and lay.periodic == (True, True)
    lay = layout({"mode": "crop", "wrap": ["u"]}, 32, 20, 7, 0.5, (True, True))
    assert lay.chart == (26, 20) and lay.periodic == (True, False)
    lay = layout({"mode": "tile", "chart": [2.5, 1.0]}, 32, 20, 7, 0.5, (True, False))
    assert lay.chart == (80, 20)
    with pytest.raises(ValueError, match="does not fit"):
        layout({"mode": "crop"}, 8, 8, 11, 0.5, (True, True))


def test_tile_sample_smaller_than_chart(homog):
    """A chart 2.5 samples wide: every tile is transported on its own (no light crosses a
    tile edge: the data hold no response across the sample's edge), so under uniform light
    each full tile's exitance equals the single sample's, and the partial tile equals the
    single sample's first columns lit only there."""
    W, H = homog.width, homog.height
    lay = layout({"mode": "tile", "chart": [2.5, 1.0]}, W, H, homog.kernel, 1.0, (True, False))
    Wc, Hc = lay.chart
    E = np.ones((3, Hc, Wc))
    A = np.ones((Hc, Wc))
    B = np.zeros_like(E)
    parts = lay.to_sample(E, A)
    assert len(parts) == 3
    for Es, As, put in parts:
        put(transport(homog, Es, area=As), B)
    one = transport(homog, np.ones((3, H, W)))
    np.testing.assert_allclose(B[:, :, :W], one, rtol=1e-12)
    np.testing.assert_allclose(B[:, :, W:2 * W], one, rtol=1e-12)
    w = Wc - 2 * W
    Ep = np.zeros((3, H, W))
    Ep[:, :, :w] = 1
    np.testing.assert_allclose(B[:, :, 2 * W:], transport(homog, Ep)[:, :, :w], rtol=1e-12)


def test_crop_sample_larger_than_chart(homog):
    """A chart smaller than the sample: its central window. Along the periodic u the texels
    outside the window receive the irradiance from beyond the seam, so uniform light gives
    a u-invariant exitance (no dark band at the seam, to float rounding); along the
    non-periodic v they receive nothing (a cut edge: the edge rows are darker)."""
    W, H, k = homog.width, homog.height, homog.kernel
    lay = layout({"mode": "crop", "chart": [0.7, 0.8]}, W, H, k, 1.0, (True, False))
    Wc, Hc = lay.chart
    assert Wc <= W - 2 * (k // 2)
    E = np.ones((3, Hc, Wc))
    B = np.zeros_like(E)
    for Es, As, put in lay.to_sample(E, np.ones((Hc, Wc))):
        put(transport(homog, Es, area=As), B)
    np.testing.assert_allclose(B, B[:, :, :1].repeat(Wc, axis=2), rtol=1e-12)
    # Along v: the same as placing the window in the sample with zeros above and below.
    Es = np.zeros((3, H, W))
    ox, oy = lay.offset
    Es[:, oy:oy + Hc, :] = 1
    np.testing.assert_allclose(B, transport(homog, Es)[:, oy:oy + Hc, ox:ox + Wc], rtol=1e-12)
    assert B[0, 0, 0] < B[0, Hc // 2, 0]


def test_scale_without_margin_shows_the_dark_band(homog):
    """The reason for the crop's margin: a sample stretched over a closed chart loses the
    light that would cross the seam, so the seam columns are darker (here by > 20 %)."""
    W, H = homog.width, homog.height
    lay = layout({"mode": "scale"}, W, H, homog.kernel, 1.0, (True, False))
    (Es, As, put), = lay.to_sample(np.ones((3, H, W)), np.ones((H, W)))
    B = transport(homog, Es, area=As)
    assert B[0, H // 2, 0] < 0.8 * B[0, H // 2, W // 2]
