"""A representation inside the user's own Mitsuba 3 scene (a dict or an XML file)."""

import numpy as np
import pytest

pytest.importorskip("mitsuba")

from conftest import homogeneous  # noqa: E402

from gensss.render import render_in_scene, use  # noqa: E402

pytestmark = pytest.mark.mitsuba

def test_xml_scene(user_scene):
    data = homogeneous(width=24, height=16, kernel=5)
    r = render_in_scene(data, user_scene, "blob", seed=1)
    assert r.image.shape == (24, 24, 3) and np.isfinite(r.image).all()
    assert (r.image >= 0).all() and r.image.max() > 0
    assert r.log.shadow_rays > 0 and r.log.plugins["texture_area"] == 1
    assert np.isfinite(r.B).all() and (r.B >= 0).all()
    out, into = (r.B * r.area).sum(axis=(1, 2)), (r.E * r.area).sum(axis=(1, 2))
    assert (out <= into).all() and (into > 0).all()
    # The exitance reaches the image: a material of half the albedo, same seed, is darker
    # exactly where the object glows (and the floor it lights), nowhere brighter.
    dim = render_in_scene(homogeneous(width=24, height=16, kernel=5, albedo=(0.4, 0.25, 0.15)),
                          user_scene, "blob", seed=1)
    np.testing.assert_allclose(dim.B, 0.5 * r.B, rtol=1e-12)
    assert (dim.image <= r.image + 1e-6).all() and dim.image.sum() < 0.9 * r.image.sum()


def test_errors(user_scene):
    data = homogeneous(width=24, height=16, kernel=5)
    with pytest.raises(ValueError, match=r"has no shape with id 'nope' \(shape ids: ball, blob"):
        render_in_scene(data, user_scene, "nope")
    with pytest.raises(ValueError, match="'ball' is not a triangle mesh"):
        render_in_scene(data, user_scene, "ball")
    with pytest.raises(FileNotFoundError, match="no Mitsuba scene file"):
        render_in_scene(data, user_scene.with_name("missing.xml"), "blob")


def _dict_scene(ply, *, sensor=True, light=("spot",), translucent="blob"):
    """A small dict scene: a camera, the chosen lights, a floor and the blob (a ply)."""
    d = {"type": "scene", "integrator": {"type": "path", "max_depth": 3},
         "floor": {"type": "rectangle", "to_world": use().ScalarTransform4f().scale(6)},
         "blob": {"type": "ply", "filename": str(ply),
                  "bsdf": {"type": "roughplastic", "diffuse_reflectance": {"type": "rgb",
                                                                           "value": 0.0}}}}
    if sensor:
        d["cam"] = {"type": "perspective", "fov": 35,
                    "to_world": use().ScalarTransform4f().look_at([0, -6, 3], [0, 0, 1],
                                                                  [0, 0, 1]),
                    "film": {"type": "hdrfilm", "width": 16, "height": 16},
                    "sampler": {"type": "independent", "sample_count": 4}}
    if "spot" in light:
        d["spot"] = {"type": "spot", "intensity": {"type": "rgb", "value": 40.0},
                     "to_world": use().ScalarTransform4f().look_at([-2, -3, 5], [0, 0, 1],
                                                                   [0, 0, 1])}
    if "area" in light:  # a glowing panel above the blob, off the spot's path, facing down
        d["panel"] = {"type": "rectangle", "emitter": {"type": "area", "radiance": {
            "type": "rgb", "value": 20.0}},
            "to_world": use().ScalarTransform4f().translate([2.5, 1.5, 3]).scale(0.6)
            @ use().ScalarTransform4f().rotate([1, 0, 0], 180)}
    if translucent == "floor":  # the floor as the translucent shape (a rectangle mesh)
        d["floor"]["bsdf"] = {"type": "roughplastic", "diffuse_reflectance": {
            "type": "rgb", "value": 0.0}}
    return d


def test_scenes_of_other_lights_and_shapes(user_scene):
    """What crashed or was ignored: a scene lit only by an area light ("cannot reshape array
    of size 3 into shape (3,32,32)"), an area light's irradiance (left out: the object stayed
    unlit by it), a translucent shape sharing its BSDF with another (Mitsuba merged the two
    into one shape of no id: "the scene has no shape with id"), a rectangle (a crash inside;
    now refused by name: Mitsuba 3.9 does not expose its vertices)."""
    import warnings

    ply = user_scene.with_name("blob.ply")
    data = homogeneous(width=16, height=16, kernel=5)
    with pytest.raises(ValueError, match="'floor' is not a triangle mesh with its vertices"):
        render_in_scene(data, _dict_scene(ply, translucent="floor"), "floor", seed=1)
    panel = render_in_scene(data, _dict_scene(ply, light=("area",)), "blob", seed=1)
    assert panel.E.max() > 0 and panel.image.max() > 0
    both = render_in_scene(data, _dict_scene(ply, light=("spot", "area")), "blob", seed=1)
    spot = render_in_scene(data, _dict_scene(ply), "blob", seed=1)
    # the panel adds light to the texels the spot lights (same seed: the spot's part is equal)
    assert (both.E >= spot.E - 1e-6).all() and both.E.sum() > spot.E.sum() * 1.01
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        dark = render_in_scene(data, _dict_scene(ply, light=()), "blob", seed=1)
    assert dark.E.max() == 0 and any("no light of the scene dict reaches shape 'blob'"
                                     in str(x.message) for x in w)


def test_scene_errors_name_the_problem(user_scene, tmp_path):
    ply = user_scene.with_name("blob.ply")
    data = homogeneous(width=16, height=16, kernel=5)
    with pytest.raises(ValueError, match="the scene dict has no sensor"):
        render_in_scene(data, _dict_scene(ply, sensor=False), "blob")
    bad = tmp_path / "bad.xml"
    bad.write_text(user_scene.read_text().replace("</integrator>", "</integratr>"))
    with pytest.raises(ValueError, match=f"{bad}: not a valid XML file \\(mismatched tag"):
        render_in_scene(data, bad, "blob")
    for eta in (float("nan"), 0.5, -2.0):
        with pytest.raises(ValueError, match="eta must be a finite index of refraction >= 1"):
            render_in_scene(data, user_scene, "blob", eta=eta)


def test_world_size_against_the_pitch(user_scene):
    """The blob is a sphere of radius 1 scene unit (area 4π), the sample 16 x 16 texels of
    1 mm. Without ``unit_mm`` the sample covers the chart: texel sizes in mm whose mean area
    is the pitch's square (``distortion`` reported zeros before); with ``unit_mm`` = 1 its
    texels are ~0.2 mm, five times too small, and a PitchMismatch warning says so; at the
    unit that makes them 1 mm it is silent. The exitance does not depend on the unit (the
    transport reads area ratios), to round-off."""
    import warnings

    from gensss.render import PitchMismatch, distortion

    ply = user_scene.with_name("blob.ply")
    data = homogeneous(width=16, height=16, kernel=5)
    with warnings.catch_warnings():
        warnings.simplefilter("error", PitchMismatch)
        free = render_in_scene(data, _dict_scene(ply), "blob", seed=1)
    irr = free.irradiance
    np.testing.assert_allclose(irr.area[irr.valid].mean(), 1.0, rtol=1e-9)
    d = distortion(irr)
    assert 0.5 < d["area"]["median"] < 1.5 and d["u"]["min"] < 0.3 * d["u"]["max"]
    assert (irr.texel_mm[:, irr.valid] > 0).all() and (irr.texel_mm[:, ~irr.valid] == 0).all()
    with pytest.warns(PitchMismatch, match=r"shape 'blob': its texels are 0\.2\d* mm .*unit_mm"
                      r"=1\), the data's pitch is 1 mm: the material is drawn 0\.2\d*x"):
        small = render_in_scene(data, _dict_scene(ply), "blob", seed=1, unit_mm=1.0)
    np.testing.assert_allclose(small.B, free.B, rtol=1e-10)
    assert small.irradiance.layout.mm_per_unit == 1.0
    fit = irr.layout.mm_per_unit                         # the unit that makes texels 1 mm
    with warnings.catch_warnings():
        warnings.simplefilter("error", PitchMismatch)
        same = render_in_scene(data, _dict_scene(ply), "blob", seed=1, unit_mm=fit)
    np.testing.assert_allclose(same.irradiance.texel_mm, irr.texel_mm, rtol=1e-12)
    for bad in (0.0, -1.0, float("nan"), float("inf"), "1"):
        with pytest.raises(ValueError, match="unit_mm must be a positive finite number"):
            render_in_scene(data, _dict_scene(ply), "blob", unit_mm=bad)


def test_xml_parameters_and_includes(user_scene, tmp_path):
    """An XML scene's $name parameters could not be given values (a scene with one failed to
    load), and a translucent shape in an <include>d file was refused as "no element with
    id" (the ids were read from the main file only)."""
    import warnings

    text = user_scene.read_text()
    blob = text[text.index('  <shape type="ply" id="blob">'):text.index('  <shape type="sphere"')]
    (tmp_path / "objects.xml").write_text(f'<scene version="3.0.0">\n{blob}</scene>\n')
    main = tmp_path / "main.xml"
    main.write_text(text.replace(blob, '  <include filename="objects.xml"/>\n')
                    .replace('<scene version="3.0.0">',
                             '<scene version="3.0.0">\n  <default name="power" value="40"/>')
                    .replace('<rgb name="intensity" value="40"/>',
                             '<rgb name="intensity" value="$power"/>')
                    .replace('<float name="fov" value="35"/>', '<float name="fov" value="$fov"/>'))
    data = homogeneous(width=24, height=16, kernel=5)
    with pytest.raises(ValueError, match=r"main.xml: Mitsuba cannot load it: .*undefined "
                       r"parameter: \$fov; give its value in params="):
        render_in_scene(data, main, "blob", seed=1)
    ref = render_in_scene(data, user_scene, "blob", seed=1)
    got = render_in_scene(data, main, "blob", seed=1, params={"fov": 35})
    np.testing.assert_allclose(got.E, ref.E, rtol=1e-6)
    np.testing.assert_allclose(got.image, ref.image, rtol=1e-5, atol=1e-7)
    twice = render_in_scene(data, main, "blob", seed=1, params={"fov": 35.0, "power": 80})
    np.testing.assert_allclose(twice.E, 2 * ref.E, rtol=1e-6)
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        render_in_scene(data, main, "blob", seed=1, params={"fov": "35", "power": 0})
    assert any("no light of" in str(x.message) for x in w)
    for bad, says in (({"fov": [35]}, r"params\['fov'\]: give a number, a string or a boolean"),
                      ({"1x": 3}, "params: '1x' is not a parameter name"),
                      ("fov=35", "params must be a dict"),
                      ({"fov": 35, "nope": 1}, r"unused parameters:\s+- \$nope=1")):
        with pytest.raises(ValueError, match=says):
            render_in_scene(data, main, "blob", params=bad)
    with pytest.raises(ValueError, match=r"params= give the \$name parameters of an XML scene"):
        render_in_scene(data, _dict_scene(user_scene.with_name("blob.ply")), "blob",
                        params={"fov": 35})


def _fresnel_entering(cos: np.ndarray, eta: float) -> np.ndarray:
    """Unpolarized reflectance of light arriving from outside (index 1) onto a dielectric of
    index ``eta`` at incidence cosine ``cos`` (the textbook formulas)."""
    cos_t = np.sqrt(1 - (1 - cos ** 2) / eta ** 2)
    rs = (cos - eta * cos_t) / (cos + eta * cos_t)
    rp = (eta * cos - cos_t) / (eta * cos + cos_t)
    return (rs ** 2 + rp ** 2) / 2


def test_fresnel_in_and_the_angle_of_incidence_in_ones_own_scene(user_scene):
    """render_in_scene had no fresnel_in (every watt of irradiance entered, which the gensss
    scenes let one switch off or on) and left irradiance.cos_i at zero. The scene's one light
    is a spot (a delta light): each lit texel's cosine is its own, and with fresnel_in its
    irradiance is the plain one times 1 - F(cos) of eta = 1.5."""
    data = homogeneous(width=24, height=16, kernel=5)
    plain = render_in_scene(data, user_scene, "blob", seed=1, eta=1.5)
    fin = render_in_scene(data, user_scene, "blob", seed=1, eta=1.5, fresnel_in=True)
    cos, E = plain.irradiance.cos_i, plain.E
    lit = E.sum(axis=0) > 0
    assert lit.sum() > 20 and (cos[lit] > 0).all() and (cos[lit] <= 1 + 1e-6).all()
    assert (cos[~lit] == 0).all()
    np.testing.assert_allclose(fin.irradiance.cos_i, cos, rtol=0, atol=1e-7)
    # Mitsuba computes in float32: 1e-5 relative is a few of its ulps over the product
    np.testing.assert_allclose(fin.E[:, lit], E[:, lit] * (1 - _fresnel_entering(cos[lit], 1.5)),
                               rtol=1e-5)
    assert (fin.E[:, ~lit] == 0).all()
    assert "fresnel_in" in fin.log.effects and "fresnel_in" not in plain.log.effects
    # at normal incidence 4 % is reflected, at grazing all: the loss lies between
    loss = 1 - fin.E[:, lit].sum() / E[:, lit].sum()
    assert 0.04 <= loss < 0.5

