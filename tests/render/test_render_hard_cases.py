"""Hard cases of the renderer: texels in the dark, grazing light, the spot cone's edge, uv
seams, every shipped scene finite, non-negative and energy-conserving."""

import dataclasses
import math
import warnings

import numpy as np
import pytest

pytest.importorskip("mitsuba")

from conftest import homogeneous  # noqa: E402

from gensss.render import (  # noqa: E402
    UnseenObject,
    irradiance,
    list_scenes,
    load_scene,
    render_with,
)

pytestmark = pytest.mark.mitsuba


@pytest.fixture(scope="module")
def jade():
    from gensss.synth import load_material

    return load_material("jade", "smoke")


def _spot_frame(sc):
    o = np.array(sc.light["origin"])
    axis = np.array(sc.light["target"]) - o
    return o, axis / np.linalg.norm(axis)


def test_dark_texels(jade):
    """Texels facing away from the light have E = 0 exactly; their exitance is finite,
    non-negative, and near the terminator positive (light scattered from the lit side)."""
    sc = load_scene("sphere").with_effects(["shadowing"])
    irr = irradiance(sc, jade)
    r = render_with(jade, irr, size=(16, 16))
    dark = irr.valid & (irr.cos_i <= 0)
    assert dark.sum() > 0.3 * irr.valid.sum()
    assert (irr.E[:, dark] == 0).all()
    assert np.isfinite(r.B).all() and (r.B >= 0).all()
    lit = irr.E[0] > 0
    from scipy.ndimage import binary_dilation

    rim = dark & binary_dilation(lit, iterations=2)
    assert (r.B[:, rim] > 0).all()


def test_spot_cone_and_grazing_light():
    """On the flat tile: inside the beam E = I cos θ_i / d² (float32 rounding); beyond the
    cut-off E = 0; in between 0 ≤ E ≤ that and non-increasing with the angle off the axis.
    The light is then moved down to 3° above the tile (grazing): E stays finite, ≥ 0 and
    tiny, and the Fresnel weight 1 − F at grazing incidence goes towards 0."""
    sc = load_scene("plane").with_effects(["shadowing"])
    geo = (64, 64, 7, 1.0)
    irr = irradiance(sc, geometry=geo)
    o, axis = _spot_frame(sc)
    p = irr.points.reshape(3, -1).T
    to = p - o
    d = np.linalg.norm(to, axis=1)
    ang = np.degrees(np.arccos(np.clip(to @ axis / d, -1, 1)))
    cos_i = np.abs(to[:, 2]) / d
    full = sc.light["intensity"][0] * cos_i / d ** 2
    E = irr.E[0].ravel()
    inner = ang < sc.light["beam_width"] - 0.5
    outer = ang > sc.light["cutoff_angle"] + 0.5
    ring = ~inner & ~outer
    assert inner.sum() > 0 and outer.sum() > 0 and ring.sum() > 0
    np.testing.assert_allclose(E[inner], full[inner], rtol=1e-4)
    assert (E[outer] == 0).all()
    f = E[ring] / full[ring]
    assert (f >= 0).all() and (f <= 1 + 1e-4).all()
    order = np.argsort(ang[ring])
    assert (np.diff(f[order]) <= 1e-4).all()

    low = sc.replace(light=dict(sc.light, origin=[-6.0, 0.0, 6.0 * math.tan(math.radians(3))],
                                target=[0.0, 0.0, 0.0], cutoff_angle=40.0, beam_width=39.0))
    g0 = irradiance(low, geometry=geo)
    g1 = irradiance(low.with_effects(["shadowing", "fresnel_in"]), geometry=geo, eta=1.5)
    assert np.isfinite(g0.E).all() and (g0.E >= 0).all() and g0.E.max() > 0
    assert g0.cos_i[g0.E[0] > 0].max() < math.sin(math.radians(6))
    lit = g0.E > 0
    assert (g1.E[lit] / g0.E[lit]).max() < 0.6      # 1 − F(cos < 0.1, 1.5) < 0.6


def test_seam_facing_the_camera_is_invisible():
    """A homogeneous material under uniform irradiance, the sphere's u seam turned to face
    the camera, against the same render with the seam at the back (same seed): the object's
    pixels agree to 2 % of their mean. The bound: the two images differ by the tessellation
    turned by 180° and by the texel areas' residual variation along u near the poles (≤ 0.6 %
    of B there); measured 0.95 %. With the whole sample stretched over the chart (scale
    mapping, no light across the seam) the seam shows as a dark band: 51 %, so the bound
    can fail."""
    data = homogeneous(width=48, height=32, kernel=7, pitch_mm=1.0)
    base = load_scene("sphere").with_effects([])
    imgs = {}
    for mode in ("crop", "scale"):
        for rot in (0.0, 180.0):
            sc = base.replace(object=dict(base.object, rotate_z=rot),
                              mapping={"mode": mode})
            irr = irradiance(sc, data)
            irr = dataclasses.replace(irr, E=np.where(irr.valid, 1.0, 0.0)[None].repeat(3, 0))
            imgs[mode, rot] = render_with(data, irr, size=(64, 64), seed=3).image
    obj = imgs["crop", 0.0].sum(-1) > 0.5 * imgs["crop", 0.0].sum(-1).max()
    for mode, ok in (("crop", True), ("scale", False)):
        a, b = imgs[mode, 0.0][obj], imgs[mode, 180.0][obj]
        worst = np.abs(a - b).max() / a.mean()
        assert bool(worst <= 0.02) is ok, (mode, worst)


@pytest.mark.parametrize("name", list_scenes())
def test_every_scene_finite_nonnegative_energy(name):
    """All effects, at smoke scale on the scene's own material: E, B and the image finite and
    ≥ 0; Σ B A ≤ Σ E A per channel (the transport loses light at the sample's edges and
    through the albedo < 1, it never creates any)."""
    from gensss.synth import load_material

    sc = load_scene(name).replace(indirect_spp=2)
    data = load_material(sc.material, "smoke")
    with warnings.catch_warnings():
        warnings.simplefilter("error", UnseenObject)  # every shipped scene sees a lit object
        r = render_with(data, irradiance(sc, data), size=(16, 16))
    for a in (r.E, r.B, r.image):
        assert np.isfinite(a).all() and (a >= 0).all()
    out, into = (r.B * r.area).sum(axis=(1, 2)), (r.E * r.area).sum(axis=(1, 2))
    assert (into > 0).all() and (out <= into * (1 + 1e-12)).all()


@pytest.mark.parametrize("change, says", [
    ({"camera": {"target": [0.0, -12.0, 3.0]}}, "the camera of scene 'sphere'"),   # turned away
    ({"camera": {"target": [3.0, 0.0, 0.9]}}, "does not see the object"),  # just past the rim
    ({"light": {"target": [0.0, -9.0, 5.0]}}, "the light of scene 'sphere' .*reaches no texel"),
    ({"light": {"origin": [0.0, 0.0, -0.5], "target": [0.0, 0.0, -3.0]}},        # under floor
     "reaches no texel"),
])
def test_a_scene_that_cannot_show_the_object_warns(jade, change, says):
    """A gensss scene whose camera looks away from the object, or whose spot misses it,
    rendered without a word (a black object, or none); stage 1 now says which and why. The
    near misses stay silent: a camera that sees only the object's edge, a spot that lights
    only its rim."""
    base = load_scene("sphere").with_effects(["shadowing"])
    sc = base.replace(**{k: {**getattr(base, k), **v} for k, v in change.items()})
    with pytest.warns(UnseenObject, match=says):
        irr = irradiance(sc, jade)
    # the sphere's rim at the image's edge (28 of 128² pixels show it, measured without the
    # floor; at target x = 3.0 none do, and the check says so); a 6° spot lighting 7 of
    # smoke's 704 texels
    edge = base.replace(camera={**base.camera, "target": [2.95, 0.0, 0.9]})
    rim = base.replace(light={**base.light, "target": [2.0, 0.0, 1.0], "cutoff_angle": 6.0,
                              "beam_width": 5.0})
    with warnings.catch_warnings():
        warnings.simplefilter("error", UnseenObject)
        for ok in (edge, rim):
            assert irradiance(ok, jade).E.any()
    if "light" in change:
        assert not irr.E[:, irr.valid].any()


def test_flat_slab_uniform_light_gives_albedo_times_E():
    """Physics through the whole pipeline: the flat tile of a homogeneous material under
    uniform irradiance has B = albedo · E away from its edges (k // 2 texels), to the float32
    rounding of the mesh's texel areas (1e-5)."""
    data = homogeneous(width=24, height=20, kernel=7, albedo=(0.8, 0.5, 0.3))
    sc = load_scene("plane").with_effects([])
    irr = irradiance(sc, data)
    irr = dataclasses.replace(irr, E=np.full_like(irr.E, 2.0))
    r = render_with(data, irr, size=(16, 16))
    h = data.kernel // 2
    inner = r.B[:, h:-h, h:-h]
    alb = np.array([0.8, 0.5, 0.3])
    np.testing.assert_allclose(inner, 2.0 * alb[:, None, None] * np.ones_like(inner),
                               rtol=1e-5)
    assert (r.B[:, 0, 0] < 0.5 * 2.0 * alb).all()      # the corner loses light off the sample


def test_tiled_plane_renders():
    """A chart two samples wide and tall (tile mapping) end to end: four transports, finite,
    non-negative, energy conserved."""
    data = homogeneous(width=16, height=12, kernel=5)
    sc = load_scene("plane").with_effects(["shadowing"]).replace(
        mapping={"mode": "tile", "chart": [2.0, 2.0]})
    r = render_with(data, irradiance(sc, data), size=(16, 16))
    assert r.log.transports == 4 and r.B.shape == (3, 24, 32)
    assert np.isfinite(r.image).all() and (r.B >= 0).all()
    assert ((r.B * r.area).sum(axis=(1, 2)) <= (r.E * r.area).sum(axis=(1, 2))).all()


@pytest.mark.skipif(not hasattr(__import__("os"), "sched_setaffinity"),
                    reason="needs Linux CPU affinity")
def test_exr_written_on_a_single_cpu(tmp_path):
    """On one CPU (a 1-CPU container, taskset) Dr.Jit's pool has one worker and Mitsuba
    3.9.1's EXR writer waited forever; gensss gives the pool two workers. A child process
    bound to one CPU writes and reads an EXR within the timeout (60 s: the write itself
    takes milliseconds, Mitsuba's import a few seconds)."""
    import os
    import subprocess
    import sys

    code = ("import os, numpy as np; os.sched_setaffinity(0, {min(os.sched_getaffinity(0))});"
            "from gensss.render.image import write_exr, read_exr;"
            f"p = write_exr({str(tmp_path / 'one.exr')!r}, np.full((4, 5, 3), 0.25));"
            "a = read_exr(p); assert a.shape == (4, 5, 3) and np.allclose(a, 0.25); print('ok')")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=60, env=dict(os.environ))
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr[-2000:]


def test_bad_render_arguments_are_refused_by_name(jade, tmp_path):
    """A negative seed reached Mitsuba as drjit's "seed(): incompatible function arguments",
    spp = -3 as a sampler plugin's property error, spp = 0 silently meant the scene's count,
    and an exposure of 0, -1 or NaN wrote a PNG; each is now refused naming the argument."""
    from gensss.render import render_in_scene, write_png

    sc = load_scene("sphere").with_effects([])
    for kw, msg in [({"seed": -1}, "seed must be an integer in 0..4294967295"),
                    ({"seed": 2 ** 32}, "seed"), ({"seed": 1.5}, "seed"),
                    ({"pitch_mm": 0.0}, "pitch_mm must be a positive finite number"),
                    ({"pitch_mm": float("nan")}, "pitch_mm"),
                    # eta -2 failed inside Mitsuba's RoughPlastic, 0.5 and NaN were taken
                    ({"eta": -2.0}, "eta must be a finite index of refraction >= 1"),
                    ({"eta": 0.5}, "eta"), ({"eta": float("nan")}, "eta")]:
        with pytest.raises(ValueError, match=msg):
            irradiance(sc, jade, **kw)
    irr = irradiance(sc, jade)
    for kw, msg in [({"spp": 0}, "spp must be an integer in 1..4294967295 or None"),
                    ({"spp": -3}, "spp"), ({"spp": True}, "spp"), ({"seed": -2}, "seed")]:
        with pytest.raises(ValueError, match=msg):
            render_with(jade, irr, size=(8, 8), **kw)
    with pytest.raises(ValueError, match="spp"):
        render_in_scene(jade, {"type": "scene"}, "shape", spp=0)
    with pytest.raises(ValueError, match="light_samples"):
        render_in_scene(jade, {"type": "scene"}, "shape", light_samples=0)
    for e in (0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="exposure must be a positive finite number"):
            write_png(tmp_path / "x.png", np.ones((2, 2, 3)), exposure=e)
    assert not list(tmp_path.iterdir())


def test_a_model_of_another_pitch_is_rendered_with_a_warning(jade):
    """irradiance(geometry=...) may set any pitch (deliberately); a model of a sample at
    another pitch is then placed at the irradiance's scale, and says so."""
    import warnings

    import gensss as gs
    from gensss.render import PitchMismatch

    sc = load_scene("plane").with_effects([])
    model = gs.fit(jade, K=1, genes=np.ones((3, 2)))
    assert model.pitch_mm == jade.pitch_mm
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        render_with(model, irradiance(sc, model), size=(8, 8))  # its own pitch: silent
    other = irradiance(sc, geometry=(jade.width, jade.height, jade.kernel, 2 * jade.pitch_mm))
    with pytest.warns(PitchMismatch, match=f"texel pitch {jade.pitch_mm:g} mm, the "
                                           f"irradiance of {2 * jade.pitch_mm:g} mm"):
        render_with(model, other, size=(8, 8))


def test_image_files_read_a_3_by_3_layout_as_what_they_hold(tmp_path):
    """A (3, H, 3) array: a texel map (E, B) is channels first, a render channels last
    (the plots' one rule); the E/B PNG once read a 3-row map as channels last."""
    from PIL import Image

    from gensss.render.image import save_map_png, write_png

    red_map = np.zeros((3, 3, 3))
    red_map[0] = 1.0                      # R = 1 at every texel of a 3 x 3 map
    save_map_png(tmp_path / "E.png", red_map, exposure=1.0)
    assert (np.asarray(Image.open(tmp_path / "E.png"))[..., :3] == [255, 0, 0]).all()
    red_render = np.zeros((3, 3, 3))
    red_render[..., 0] = 1.0              # a 3 x 3 render, red
    write_png(tmp_path / "r.png", red_render, exposure=1.0)
    assert (np.asarray(Image.open(tmp_path / "r.png"))[..., :3] == [255, 0, 0]).all()


def test_a_representation_of_another_sample_is_refused_by_render_with():
    """The irradiance is of one sample; a representation of another (transposed, or of
    another kernel) failed with a message about E's shape, or rendered on the other's layout
    without a word (another kernel)."""
    irr = irradiance(load_scene("plane").with_effects([]), homogeneous(width=24, height=20))
    for rep, says in ((homogeneous(width=20, height=24), "a 20 x 24 sample \\(k = 7\\)"),
                      (homogeneous(kernel=5), "a 24 x 20 sample \\(k = 5\\)")):
        with pytest.raises(ValueError, match=f"'homogeneous' is of {says}, the irradiance of a "
                           "24 x 20 sample \\(k = 7\\): compute the irradiance with this"):
            render_with(rep, irr, size=(8, 8))


def test_an_exitance_beyond_float32_is_refused_by_name():
    """Data of 1e39 rendered an image of inf pixels without a word (Mitsuba's textures and
    image sums are float32); at 1e30 the image is finite, as it should be."""
    import gensss as gs

    d = homogeneous()
    irr = irradiance(load_scene("plane").with_effects([]), d)
    for c, ok in ((1e30, True), (1e39, False)):
        big = gs.ScatteringData(d.values * c, width=d.width, height=d.height, kernel=d.kernel)
        if ok:
            assert np.isfinite(render_with(big, irr, size=(8, 8)).image).all()
        else:
            with pytest.raises(ValueError, match=r"the exitance reaches \d\.\d+e\+\d+ .*beyond "
                               "what Mitsuba's float32 textures and image sums hold"):
                render_with(big, irr, size=(8, 8))
