"""Scene files: every shipped scene parses; bad keys, effects, meshes and materials are
errors that name the file and the key."""

import re

import pytest

from gensss.render.scene import EFFECTS, SceneError, list_scenes, load_scene, parse_scene

MINIMAL = """
name = "t"
spp = 16
bounces = 4
effects = ["shadowing"]
[resolution]
smoke = [8, 8]
standard = [16, 16]
paper = [32, 32]
[object]
shape = "sphere"
[camera]
origin = [0, -5, 2]
target = [0, 0, 1]
[light]
origin = [1, -2, 4]
target = [0, 0, 1]
intensity = 10
"""


def _write(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_shipped_scenes_parse():
    names = list_scenes()
    assert {"sphere", "torus", "cylinder", "ellipsoid", "globe", "plane"} <= set(names)
    for n in names:
        s = load_scene(n)
        assert s.spp == 16 and s.bounces == 4
        assert s.resolution["paper"] == (512, 512)
        assert s.seams, f"{n}: the scene must say where its seams are"
        assert s.material is not None


def test_max_depth_follows_indirect(tmp_path):
    s = parse_scene(_write(tmp_path, MINIMAL))
    assert s.max_depth == 2
    assert s.with_effects(["indirect"]).max_depth == 5   # the paper's 4 bounces


def test_minimal_defaults(tmp_path):
    s = parse_scene(_write(tmp_path, MINIMAL))
    assert s.effects == ("shadowing",) and s.mapping["mode"] == "scale" and s.floor is None
    assert s.light["beam_width"] < s.light["cutoff_angle"]


@pytest.mark.parametrize("edit, key", [
    (("spp = 16", "spp = 16\nspeed = 3"), "speed"),
    (('shape = "sphere"', 'shape = "sphere"\nradius = 2'), "object.radius"),
    (('effects = ["shadowing"]', 'effects = ["shadowing", "caustics"]'), "effects"),
    (('shape = "sphere"', 'shape = "teapot"'), "object.shape"),
    (('shape = "sphere"', 'shape = "ply"\nfile = "nope.ply"'), "object.file"),
    (("spp = 16", 'spp = 16\nmaterial = "unobtainium"'), "material"),
    (("intensity = 10", "intensity = 10\ntype = \"area\""), "light.type"),
    (("paper = [32, 32]\n", ""), "resolution.paper"),
    (("spp = 16", "spp = 0"), "spp"),
    (("[camera]", "[mapping]\nmode = \"stretch\"\n[camera]"), "mapping.mode"),
    (("[camera]", "[mapping]\nmode = \"tile\"\n[camera]"), "mapping.chart"),
    (("[camera]", "[mapping]\nmode = \"crop\"\nchart = [1.5, 1]\n[camera]"), "mapping.chart"),
    # Accepted before: negative, infinite or zero light, a NaN camera (a black image), a
    # camera or light looking nowhere, a camera looking along its up vector
    (("intensity = 10", "intensity = [-60, 60, 60]"), "light.intensity[0]"),
    (("intensity = 10", "intensity = [inf, 1, 1]"), "light.intensity[0]"),
    (("intensity = 10", "intensity = [0, 0, 0]"), "light.intensity"),
    (("origin = [0, -5, 2]", "origin = [nan, -5, 2]"), "camera.origin[0]"),
    (("origin = [0, -5, 2]", "origin = [0, 0, 1]"), "camera.origin"),
    (("origin = [1, -2, 4]", "origin = [0, 0, 1]"), "light.origin"),
    (("origin = [0, -5, 2]", "origin = [0, 0, 5]"), "camera.up"),
])
def test_errors_name_file_and_key(tmp_path, edit, key):
    p = _write(tmp_path, MINIMAL.replace(*edit))
    with pytest.raises(SceneError, match=re.escape(f"{p}: key '{key}'")):
        parse_scene(p)


def test_missing_file_and_bad_toml(tmp_path):
    with pytest.raises(SceneError, match="no such scene file"):
        parse_scene(tmp_path / "none.toml")
    with pytest.raises(SceneError, match="not valid TOML"):
        parse_scene(_write(tmp_path, "name = "))
    with pytest.raises(SceneError, match="no scene 'nosuch'"):
        load_scene("nosuch")


def test_with_effects_validates():
    s = load_scene("sphere")
    assert s.with_effects([]).effects == ()
    assert s.with_effects(list(reversed(EFFECTS))).effects == EFFECTS
    with pytest.raises(SceneError, match="unknown effect 'glow'"):
        s.with_effects(["glow"])
    with pytest.raises(ValueError, match="unknown effect"):
        s.has("glow")
