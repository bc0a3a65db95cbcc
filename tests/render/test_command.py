"""``python -m gensss render``: the files a user wants, progress, clear errors."""

import re

import pytest

pytest.importorskip("mitsuba")

from conftest import homogeneous  # noqa: E402

from gensss.cli import main  # noqa: E402

pytestmark = pytest.mark.mitsuba


def test_render_writes_images_and_maps(tmp_path, capsys):
    out = tmp_path / "x.exr"
    rc = main(["render", "jade", "--scene", "plane", "-o", str(out), "--scale", "smoke",
               "--reference", "jade", "--spp", "4", "--effects", "shadowing"])
    assert rc == 0
    for name in ("x.exr", "x.png", "x_E.png", "x_B.png", "x_reference.exr",
                 "x_reference.png", "x_diff_x10.png"):
        assert (tmp_path / name).stat().st_size > 0, name
    text = capsys.readouterr().out
    assert "[1/3] irradiance" in text and "transport" in text and "PSNR inf" in text
    # what the texel count is: the plane's chart, the sample mapped onto it
    from gensss.synth.recipes import load_material

    d = load_material("jade", "smoke")
    assert re.search(rf"chart \d+x\d+ texels, mapping \w+ of the {d.width}x{d.height} sample",
                     text), text
    assert not list(tmp_path.glob("*.part*"))
    # the data against itself: a zero difference, jet's (0, 0, 0.5) written as it is, as in
    # the book's figures (the sRGB curve on top made it (0, 0, 188))
    import matplotlib.image as mpimg
    import numpy as np

    diff = np.round(mpimg.imread(tmp_path / "x_diff_x10.png")[..., :3] * 255)
    assert (diff == [0, 0, 128]).all(), np.unique(diff.reshape(-1, 3), axis=0)


def test_render_errors(tmp_path, capsys):
    assert main(["render", "jade", "--scene", "nosuch", "-o", str(tmp_path / "x.exr")]) == 2
    assert "no scene 'nosuch'" in capsys.readouterr().err
    assert main(["render", "jade", "--scene", "plane", "-o", str(tmp_path / "x.png")]) == 2
    assert ".exr" in capsys.readouterr().err
    assert main(["render", "nothing", "--scene", "plane", "-o", str(tmp_path / "x.exr")]) == 2
    assert "neither a model" in capsys.readouterr().err


@pytest.mark.parametrize("opt, val, msg", [
    ("--spp", "0", "--spp: must be >= 1, got 0"), ("--seed", "-1", "--seed: must be >= 0"),
    ("--exposure", "nan", "--exposure: must be a positive finite number, got nan"),
    ("--pitch-mm", "0", "--pitch-mm: must be a positive finite number")])
def test_render_options_checked(tmp_path, capsys, opt, val, msg):
    assert main(["render", "jade", "--scene", "plane", "-o", str(tmp_path / "x.exr"), opt,
                 val]) == 2
    assert msg in capsys.readouterr().err
    assert not list(tmp_path.iterdir())


def test_a_model_of_ones_own_data_renders_alone(tmp_path, capsys):
    """No recipe to look the pitch up in: the model file's own pitch places it; a file
    without one (written before models kept it) renders with --pitch-mm."""
    import json

    import numpy as np

    import gensss as gs
    from gensss_testing import make_data

    d = make_data(16, 12, 5)
    d.pitch_mm = 0.3
    m = gs.fit(d, K=1, genes=np.ones((3, 2))).save(tmp_path / "m.npz")
    args = ["--scene", "plane", "--scale", "smoke", "--spp", "1", "--effects", ""]
    assert main(["render", str(m), "-o", str(tmp_path / "a.exr"), *args]) == 0
    with np.load(m) as z:
        arrays = {k: z[k] for k in z.files}
    head = json.loads(arrays["__header__"].tobytes())
    del head["pitch_mm"]
    arrays["__header__"] = np.frombuffer(json.dumps(head).encode(), dtype=np.uint8)
    np.savez(tmp_path / "old.npz", **arrays)
    assert main(["render", str(tmp_path / "old.npz"), "-o", str(tmp_path / "b.exr"),
                 *args]) == 2
    assert "--pitch-mm" in capsys.readouterr().err
    assert main(["render", str(tmp_path / "old.npz"), "-o", str(tmp_path / "b.exr"), *args,
                 "--pitch-mm", "0.3"]) == 0
    a, b = gs.render.read_exr(tmp_path / "a.exr"), gs.render.read_exr(tmp_path / "b.exr")
    assert np.array_equal(a, b)  # the same sample at the same scale: the same image


def test_render_in_ones_own_mitsuba_scene(user_scene, tmp_path, capsys):
    """``--scene FILE.xml --shape ID``: one's own Mitsuba scene from the command line (it
    was reachable from Python only), with its $name parameters, the world unit and the
    reference; the gensss-scene options it cannot take, and those it needs, are named."""
    import numpy as np

    import gensss as gs
    from gensss.render import read_exr, render_in_scene

    xml = tmp_path / "own.xml"
    xml.write_text(user_scene.read_text().replace('<integer name="sample_count" value="8"/>',
                                                  '<integer name="sample_count" value="$n"/>'))
    data = homogeneous(width=24, height=16, kernel=5)
    data.save(tmp_path / "d.npy")
    out = tmp_path / "x.exr"
    args = ["render", str(tmp_path / "d.npy"), "--scene", str(xml), "--shape", "blob", "-o",
            str(out), "--param", "n=4", "--reference", str(tmp_path / "d.npy")]
    assert main(args + ["--unit-mm", "4.6"]) == 0
    text = capsys.readouterr().out
    assert f"Mitsuba scene {xml}, shape 'blob'" in text and "texel size / pitch: u" in text
    # the data against itself, the scene loaded twice: the final images agree to float32
    # round-off of Mitsuba's sums (1.5e-7 of a peak of 0.6 measured: PSNR 155 dB)
    import re

    assert float(re.search(r"PSNR (\S+) dB", text).group(1)) > 120, text
    for name in ("x.exr", "x.png", "x_E.png", "x_B.png", "x_reference.exr", "x_diff_x10.png"):
        assert (tmp_path / name).stat().st_size > 0, name
    want = render_in_scene(gs.load_data(tmp_path / "d.npy"), xml, "blob", params={"n": 4},
                           unit_mm=4.6)
    np.testing.assert_allclose(read_exr(out), want.image, rtol=1e-6, atol=1e-7)
    with pytest.warns(gs.render.PitchMismatch, match=r"the material is drawn 0\.1\d*x"):
        assert main(args + ["--unit-mm", "1"]) == 0
    capsys.readouterr()
    for extra, says in ((["--shape", "blob"], "--shape is for a Mitsuba XML scene"),
                        (["--unit-mm", "1"], "--unit-mm is for a Mitsuba XML scene")):
        assert main(["render", "jade", "--scene", "plane", "-o", str(out), *extra]) == 2
        assert says in capsys.readouterr().err
    for cut, says in ((["--shape", "blob"], "needs --shape ID"),
                      (["--param", "n=4"], r"undefined parameter: $n; give its value")):
        bad = [x for x in args if x not in cut]
        assert main(bad) == 2
        assert says in capsys.readouterr().err
    # A Mitsuba scene's shadowing, specular and indirect light are its own; the Fresnel
    # effects are gensss's and may be asked for
    assert main(args + ["--effects", "shadowing"]) == 2
    assert "--effects 'shadowing': in a Mitsuba scene it is always on" in capsys.readouterr().err
    assert main(args + ["--effects", "indirect"]) == 2
    assert "it is its integrator's max_depth" in capsys.readouterr().err
    assert main(args + ["--effects", "glow"]) == 2
    assert "--effects 'glow': not an effect" in capsys.readouterr().err
    assert main(args + ["--unit-mm", "4.6", "--effects", "fresnel_in"]) == 0
    assert "effects: shadowing, fresnel_in" in capsys.readouterr().out
    fin = render_in_scene(gs.load_data(tmp_path / "d.npy"), xml, "blob", params={"n": 4},
                          unit_mm=4.6, fresnel_in=True)
    np.testing.assert_allclose(read_exr(out), fin.image, rtol=1e-6, atol=1e-7)
    assert fin.image.sum() < want.image.sum()  # less light entered
    assert main(args[:-2] + ["--param", "n"]) == 2
    assert "--param 'n': give NAME=VALUE" in capsys.readouterr().err
