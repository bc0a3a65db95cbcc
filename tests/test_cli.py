import subprocess
import sys

import pytest

from gensss.cli import main
from gensss_testing import make_data


def test_fit_and_info(tmp_path, capsys):
    d = make_data()
    d.save(tmp_path / "d")
    rc = main(["fit", str(tmp_path / "d.npy"), "--K", "2", "-o", str(tmp_path / "m"), "-q",
               "--max-generations", "5"])
    out = capsys.readouterr().out
    assert rc == 0 and (tmp_path / "m.npz").exists()
    for word in ("RMSE", "storage", "CR 1/", "time"):
        assert word in out
    assert main(["info", str(tmp_path / "m.npz")]) == 0
    assert "K = 2" in capsys.readouterr().out
    assert main(["info", str(tmp_path / "d.npy")]) == 0
    assert "albedo" in capsys.readouterr().out


@pytest.mark.parametrize("args, msg", [
    (["fit", "MISSING.npy", "-o", "x"], "no such file"),
    (["info", "MISSING.npz"], "no such"),
])
def test_errors_are_clear(tmp_path, capsys, args, msg):
    assert main([a.replace("MISSING", str(tmp_path / "none")) for a in args]) == 2
    assert msg in capsys.readouterr().err


def test_missing_output_dir(tmp_path, capsys):
    make_data().save(tmp_path / "d")
    rc = main(["fit", str(tmp_path / "d.npy"), "-o", str(tmp_path / "no" / "m"), "-q"])
    assert rc == 2 and "does not exist" in capsys.readouterr().err
    assert not (tmp_path / "no").exists()


def test_bad_K(tmp_path, capsys):
    make_data().save(tmp_path / "d")
    assert main(["fit", str(tmp_path / "d.npy"), "--K", "0", "-o", str(tmp_path / "m")]) == 2
    assert "K must be in" in capsys.readouterr().err


def test_module_entry_point():
    r = subprocess.run([sys.executable, "-m", "gensss", "--help"], capture_output=True,
                       text=True, check=False)
    assert r.returncode == 0 and "fit" in r.stdout
