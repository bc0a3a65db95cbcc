"""``python -m gensss render``: the files a user wants, progress, clear errors."""

import pytest

pytest.importorskip("mitsuba")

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
