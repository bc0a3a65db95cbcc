"""The texture-space pipeline end to end: scene file -> irradiance -> transport -> image."""

import numpy as np
import pytest

pytest.importorskip("mitsuba")

from gensss.render import (  # noqa: E402
    compare,
    irradiance,
    load_scene,
    read_exr,
    render,
    render_with,
    write_exr,
    write_png,
)

pytestmark = pytest.mark.mitsuba


@pytest.fixture(scope="module")
def jade():
    from gensss.synth import load_material

    return load_material("jade", "smoke")


@pytest.fixture(scope="module")
def sphere_ref(jade):
    return render(jade, "sphere", scale="smoke", size=(32, 32))


def test_vertical_slice(sphere_ref, tmp_path):
    r = sphere_ref
    assert r.image.shape == (32, 32, 3)
    assert np.isfinite(r.image).all() and (r.image >= 0).all()
    # The object is lit and glows: some pixel is well above the floor's black background.
    assert r.image.max() > 0.05
    assert np.isfinite(r.B).all() and (r.B >= 0).all()
    # Energy: what leaves (Σ B A) never exceeds what entered (Σ E A); the albedo < 1.
    out, into = (r.B * r.area).sum(axis=(1, 2)), (r.E * r.area).sum(axis=(1, 2))
    assert (into > 0).all() and (out <= into).all()
    p = write_exr(tmp_path / "x.exr", r.image)
    # float32 on disk: agreement to float32 rounding of values < 10.
    np.testing.assert_allclose(read_exr(p), r.image, rtol=1e-6, atol=1e-6)
    q = write_png(tmp_path / "x.png", r.image)
    assert q.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(tmp_path.glob("*.part*"))


def test_same_irradiance_same_seed_is_noise_free(sphere_ref, jade):
    """Re-rendering the data under the shared E and seed reproduces the image exactly, so a
    model's difference to it is the representation's, not Monte Carlo noise."""
    again = render_with(jade, sphere_ref.irradiance, size=(32, 32))
    np.testing.assert_array_equal(again.image, sphere_ref.image)
    m = compare(sphere_ref.image, again.image)
    assert m["rmse"] == 0 and m["psnr"] == np.inf


def _sphere_pixels(camera, radius, w, h):
    """Pixels whose centre ray (a pinhole camera as the scene gives it, fov along x, row 0 at
    the top) meets the sphere of ``radius`` about (0, 0, 1), the scene's unit sphere on the
    floor."""
    o, t, up = (np.asarray(camera[k], float) for k in ("origin", "target", "up"))
    f = (t - o) / np.linalg.norm(t - o)
    right = np.cross(f, up) / np.linalg.norm(np.cross(f, up))
    tx = np.tan(np.radians(camera["fov"]) / 2)
    x = (2 * (np.arange(w) + 0.5) / w - 1) * tx
    y = (1 - 2 * (np.arange(h) + 0.5) / h) * tx * h / w
    d = f + x[None, :, None] * right + y[:, None, None] * np.cross(right, f)
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    oc = np.array([0.0, 0.0, 1.0]) - o
    along = d @ oc
    return (oc @ oc - along**2 < radius**2) & (along > 0)


def test_object_mask_is_where_the_object_is_seen(sphere_ref):
    """The mask holds the pixels whose centre sees the object: it lies between the analytic
    silhouettes of spheres 2 % smaller and larger than the scene's (the mesh's facets sag by
    5e-4 of the radius; 2 % is a quarter of a pixel here), so a mask shifted by one pixel or
    flipped upside down fails (measured: 10-30 pixels out)."""
    m = sphere_ref.mask
    assert m.shape == (32, 32) and m.dtype == bool
    cam = load_scene("sphere").camera
    inner, outer = _sphere_pixels(cam, 0.98, 32, 32), _sphere_pixels(cam, 1.02, 32, 32)
    assert inner.sum() > 100                         # the sphere fills a good part of the frame
    assert not (inner & ~m).any() and not (m & ~outer).any()


def test_compare_on_the_object(sphere_ref, jade):
    """``mask=`` adds the metrics over the object's pixels: a change confined to the object
    reads larger there than diluted over the frame; a mask of no pixel, or of the wrong
    shape or type, is refused with the reason."""
    half = render_with(jade, sphere_ref.irradiance, size=(32, 32), B=0.5 * sphere_ref.B)
    m = compare(sphere_ref.image, half.image, mask=sphere_ref.mask)
    assert m["object_pixels"] == sphere_ref.mask.sum()
    assert m["object_delta_e_mean"] > m["delta_e_mean"] > 0
    assert m["object_rmse"] > m["rmse"] and m["object_psnr"] < m["psnr"]
    with pytest.raises(ValueError, match="no pixel"):
        compare(sphere_ref.image, half.image, mask=np.zeros((32, 32), bool))
    with pytest.raises(ValueError, match="bool array"):
        compare(sphere_ref.image, half.image, mask=np.ones((32, 31), bool))
    with pytest.raises(ValueError, match="bool array"):
        compare(sphere_ref.image, half.image, mask=np.ones((32, 32)))


def test_model_differs_from_reference(sphere_ref, jade):
    """A deliberately wrong exitance (B halved) gives a measurably different image; the
    metrics see it (PSNR finite, ΔE > 0)."""
    half = render_with(jade, sphere_ref.irradiance, size=(32, 32), B=0.5 * sphere_ref.B)
    m = compare(sphere_ref.image, half.image)
    assert np.isfinite(m["psnr"]) and m["rmse"] > 0 and m["delta_e_mean"] > 0


def test_irradiance_shapes_and_area(jade):
    sc = load_scene("sphere").with_effects([])
    irr = irradiance(sc, jade)
    Wc, Hc = irr.layout.chart
    assert irr.E.shape == (3, Hc, Wc) and irr.area.shape == (Hc, Wc)
    # The chart's texel areas add up to the object's world area (mm²), to the tessellation's
    # midpoint-rule error (the sphere's 192 x 96 grid: well under 1 %).
    from gensss.render.objects import chart_area

    total = chart_area(irr.mesh) * irr.layout.mm_per_unit ** 2
    assert abs(irr.area.sum() / total - 1) < 0.01


def test_a_texel_of_round_off_area_gets_its_rows_area(jade):
    """The globe's pole fan has degenerate triangles whose texels got areas of round-off
    (9.5e-9 of the median here, 9e-19 at the book's geometry), so B = sum(Phi R') / A made
    hot pixels (3e13 x white in the book's globe reference). Every valid texel's area is now
    at least FLAT_AREA of the median: those texels take their row's mean, the others keep
    theirs (the chart's smallest real texels are 0.02 of the median here)."""
    from gensss.render.pipeline import FLAT_AREA, _fill_flat

    irr = irradiance(load_scene("globe").with_effects([]), jade)
    a, v = irr.area, irr.valid
    assert a[v].min() >= FLAT_AREA * np.median(a[v])
    row = np.array([[2.0, 2.0, 1e-12, 0.0, 4.0], [1.0, 1.0, 1.0, 1.0, 1.0]])
    valid = np.array([[True, True, True, True, True], [True, True, True, True, False]])
    np.testing.assert_array_equal(_fill_flat(row, valid), [[2, 2, 8 / 3, 8 / 3, 4],
                                                           [1, 1, 1, 1, 1]])


def test_texel_areas_cached_per_object(jade):
    """The areas depend on the object only: a second irradiance of the same object (other
    light, other effects) reuses them, identical; another object computes its own."""
    sc = load_scene("sphere").with_effects([])
    a = irradiance(sc, jade)
    b = irradiance(sc.replace(light=dict(sc.light, intensity=[1.0, 2.0, 3.0])), jade)
    assert b.log.area_cached
    np.testing.assert_array_equal(a.area, b.area)
    c = irradiance(sc.replace(object=dict(sc.object, shape="ellipsoid",
                                          radii=[1.2, 1.0, 1.0])), jade)
    assert not c.log.area_cached and not np.array_equal(c.area, a.area)


def test_describe_scenes_developable_objects_are_exact():
    """The plane and the cylinder are developable: their texels keep the data's pitch
    (ratio 1 to float32 rounding of the mesh); the sphere's shrink towards the poles (to 0.1
    at smoke scale) and stretch along the equator."""
    from gensss.render import describe_scenes

    rows = {r["scene"]: r for r in describe_scenes("smoke", ["plane", "cylinder", "sphere"])}
    for n in ("plane", "cylinder"):
        for ax in ("u", "v", "area"):
            d = rows[n]["distortion"][ax]
            assert abs(d["min"] - 1) < 2e-3 and abs(d["max"] - 1) < 2e-3, (n, ax, d)
    u = rows["sphere"]["distortion"]["u"]
    assert u["min"] < 0.2 and u["max"] > 1.2
    assert rows["sphere"]["seams"]
