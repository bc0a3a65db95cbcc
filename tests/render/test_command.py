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


def test_render_errors(tmp_path, capsys):
    assert main(["render", "jade", "--scene", "nosuch", "-o", str(tmp_path / "x.exr")]) == 2
    assert "no scene 'nosuch'" in capsys.readouterr().err
    assert main(["render", "jade", "--scene", "plane", "-o", str(tmp_path / "x.png")]) == 2
    assert ".exr" in capsys.readouterr().err
    assert main(["render", "nothing", "--scene", "plane", "-o", str(tmp_path / "x.exr")]) == 2
    assert "neither a model" in capsys.readouterr().err
