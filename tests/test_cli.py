"""The command lines: results, and every error as one line (no traceback, non-zero exit)."""

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import gensss
from gensss import _io
from gensss.cli import main
from gensss.synth.__main__ import main as synth
from gensss_testing import make_data

ENV = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path), OMP_NUM_THREADS="1")


def _one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, f"not one line: {err!r}"
    assert "Traceback" not in err
    return lines[0]


@pytest.fixture
def saved(tmp_path):
    make_data().save(tmp_path / "d")
    return tmp_path / "d.npy"


@pytest.fixture
def no_fit(monkeypatch):
    """The checks must fail before the fit starts: a fit that runs fails the test."""
    def boom(*a, **k):
        raise AssertionError("the fit ran although the command should have been refused")
    monkeypatch.setattr(gensss, "fit", boom)


def test_fit_and_info(tmp_path, saved, capsys):
    rc = main(["fit", str(saved), "--K", "2", "-o", str(tmp_path / "m"), "-q",
               "--max-generations", "5"])
    out = capsys.readouterr().out
    assert rc == 0 and (tmp_path / "m.npz").exists()
    for word in ("RMSE", "storage", "CR 1/", "time"):
        assert word in out
    assert "5 generations" in out  # where the seconds went (GenSSSModel.search_summary)
    assert main(["info", str(tmp_path / "m.npz")]) == 0
    info = capsys.readouterr().out
    assert "K = 2" in info and "fit time" in info and "5 generations" in info
    assert main(["info", str(saved)]) == 0
    assert "albedo" in capsys.readouterr().out
    assert [p.name for p in tmp_path.iterdir() if p.name.endswith(".part")] == []


def test_fit_says_when_the_model_is_larger_than_its_data(tmp_path, capsys):
    # 6 x 5 texels, k = 3, K = 9: 9 * 3 * (30 + 9) + 9 = 1062 doubles against 30 * 9 * 3 =
    # 810: the model is 1.3x the data, which "CR 1/1" hid.
    make_data(6, 5, 3).save(tmp_path / "d")
    assert main(["fit", str(tmp_path / "d.npy"), "--K", "9", "-o", str(tmp_path / "m"), "-q",
                 "--max-generations", "3"]) == 0
    assert "CR 1/0.76: the model is 1.3x the data's size" in capsys.readouterr().out
    assert main(["info", str(tmp_path / "m.npz")]) == 0
    assert "CR 1/0.76: the model is 1.3x" in capsys.readouterr().out


def test_a_stem_that_names_a_model_and_a_data_set_is_refused(tmp_path, capsys):
    """``info my-jade`` described the data set until ``fit my-jade -o my-jade`` wrote
    my-jade.npz beside it, then the model: a stem of both is now refused, by name."""
    make_data(6, 5, 3).save(tmp_path / "d")
    assert main(["info", str(tmp_path / "d")]) == 0
    assert ": data " in capsys.readouterr().out
    assert main(["fit", str(tmp_path / "d"), "-o", str(tmp_path / "d"), "-q", "--K", "1",
                 "--max-generations", "2"]) == 0
    capsys.readouterr()
    for cmd in (["info", str(tmp_path / "d")], ["render", str(tmp_path / "d"), "--scene", "plane",
                                                 "-o", str(tmp_path / "r.exr")]):
        _err(capsys, main(cmd), 2, "both a model (d.npz) and a data set (d.npy) have this name")
    assert not (tmp_path / "r.exr").exists()
    assert main(["info", str(tmp_path / "d.npz")]) == 0 and main(
        ["info", str(tmp_path / "d.npy")]) == 0


def test_info_of_a_model_against_its_data(tmp_path, capsys):
    """The command line could not say how well a saved model fits (RMSE only at the end of
    fit): ``info MODEL --data DATA`` does, as ``gensss.metrics.model_rmse`` computes it."""
    d = make_data(6, 5, 3)
    d.save(tmp_path / "d")
    assert main(["fit", str(tmp_path / "d.npy"), "-o", str(tmp_path / "m"), "-q", "--K", "2",
                 "--max-generations", "2"]) == 0
    capsys.readouterr()
    assert main(["info", str(tmp_path / "m.npz"), "--data", str(tmp_path / "d")]) == 0
    line = [x for x in capsys.readouterr().out.splitlines() if x.startswith("  against ")][0]
    err = gensss.metrics.model_rmse(gensss.load_model(tmp_path / "m.npz"), d, per_channel=True)
    assert f"RMSE {float((err ** 2).mean() ** 0.5):.4g} (R {err[0]:.4g}" in line
    _err(capsys, main(["info", str(tmp_path / "d.npy"), "--data", str(tmp_path / "d")]), 2,
         "is a data set; give a model file")
    make_data(5, 6, 3).save(tmp_path / "other")  # another sample's data: refused by name
    _err(capsys, main(["info", str(tmp_path / "m.npz"), "--data", str(tmp_path / "other")]), 2,
         "compare a model with the data it was fitted to")


def test_info_notes_an_albedo_above_one(tmp_path, capsys):
    """Data in percent were accepted and described without a word (the fit does not mind
    the scale; a render of them is 100 times too bright)."""
    d = make_data(6, 5, 3)
    gensss.ScatteringData(d.values * 100, width=6, height=5, kernel=3).save(tmp_path / "pct")
    assert main(["info", str(tmp_path / "pct")]) == 0
    out = capsys.readouterr().out
    top = float((d.values * 100).sum(axis=2).max())
    assert f"note: the albedo reaches {top:.4g}" in out and "percent" in out
    d.save(tmp_path / "d")
    assert main(["info", str(tmp_path / "d")]) == 0
    assert "note:" not in capsys.readouterr().out


def _err(capsys, rc, code, msg):
    line = _one_line(capsys.readouterr().err)
    assert rc == code, line
    assert msg in line, line
    return line


@pytest.mark.parametrize("args, msg", [
    (["fit", "MISSING.npy", "-o", "OUT/x"], "no such file"),
    (["info", "MISSING.npz"], "no such"),
    (["fit", "MISSING.npy", "-o", "OUT/x", "--device", "cuda:0"], "device 'cuda:0'"),
    (["fit", "MISSING.npy", "-o", "OUT/x", "--device", "gpu"], "not a torch device"),
    (["fit", "MISSING.npy", "-o", "OUT/x", "--max-generations", "-1"],
     "--max-generations: must be >= 0"),
    (["fit", "MISSING.npy", "-o", "OUT/x", "--K", "0"], "--K: must be >= 1"),
    (["fit", "MISSING.npy", "-o", "OUT/x", "--search-rows", "-5"], "must be >= 0"),
    (["fit", "MISSING.npy", "-o", "OUT/x", "--transform", "99"], "unknown transformation"),
    (["fit", "MISSING.npy", "-o", "OUT/no/x"], "does not exist"),
    (["fit", "MISSING.npy", "-o", "OUT/dir.npz"], "is an existing directory"),
    (["fit", "OUT", "-o", "OUT/x"], "is a directory"),
    (["info", "OUT"], "is a directory"),
    (["fit", "MISSING.npy", "-o", "/sys/m"], "/sys is not writable"),
    # wrote ".npz" as a file name, and "x.npy.npz" beside a data set
    (["fit", "MISSING.npy", "-o", "."], "-o .: a directory; name the model file"),
    (["fit", "MISSING.npy", "-o", "OUT/x.npy"], ".npy names a data set's file"),
    (["info", "OUT/x.npz", "--data", "MISSING"], "x.npz: no such model file"),
])
def test_errors_are_one_line(tmp_path, capsys, no_fit, args, msg):
    if "/sys/m" in args and (not os.path.isdir("/sys") or os.access("/sys", os.W_OK)
                             and _sys_writable()):
        pytest.skip("no read-only directory to try")
    (tmp_path / "dir.npz").mkdir()
    a = [x.replace("MISSING", str(tmp_path / "none")).replace("OUT", str(tmp_path))
         for x in args]
    if "cuda" in " ".join(args) and __import__("torch").cuda.is_available():
        pytest.skip("this torch has CUDA")
    _err(capsys, main(a), 2, msg)
    assert not (tmp_path / "no").exists()


def _sys_writable():
    try:
        with _io.temp_file("/sys/probe"):
            return True
    except OSError:
        return False


def test_device_checked_before_anything_runs(tmp_path, capsys, no_fit, monkeypatch):
    calls = []
    monkeypatch.setattr(gensss, "load_data", lambda *a, **k: calls.append(a))
    rc = main(["fit", str(tmp_path / "d.npy"), "-o", str(tmp_path / "m"), "--device", "mps"])
    line = _err(capsys, rc, 2, "device 'mps'")
    assert calls == [] and "use the CPU" in line


def test_bad_K_for_the_data(saved, tmp_path, capsys, no_fit):
    _err(capsys, main(["fit", str(saved), "--K", "1000", "-o", str(tmp_path / "m")]), 2,
         "K must be in 1..25")


def test_output_full_or_read_only_found_before_the_fit(saved, tmp_path, capsys, no_fit,
                                                        monkeypatch):
    real = _io.shutil.disk_usage
    monkeypatch.setattr(_io.shutil, "disk_usage",
                        lambda d: real(d)._replace(free=100))
    _err(capsys, main(["fit", str(saved), "-o", str(tmp_path / "m")]), 2, "bytes free")
    monkeypatch.setattr(_io.shutil, "disk_usage", real)

    def denied(**k):
        raise PermissionError(13, "Permission denied")
    monkeypatch.setattr(_io.tempfile, "mkstemp", denied)
    _err(capsys, main(["fit", str(saved), "-o", str(tmp_path / "m")]), 2, "is not writable")
    assert not (tmp_path / "m.npz").exists()


@pytest.mark.parametrize("edit, msg", [
    (lambda h: [h], "must be a JSON object"),
    (lambda h: {**h, "allow_negative": "no"}, "'allow_negative' must be true or false"),
    (lambda h: {**h, "width": "9"}, "'width' must be a positive integer"),
])
def test_bad_sidecar_is_one_line(saved, capsys, edit, msg):
    js = saved.with_suffix(".json")
    h = json.loads(js.read_text())
    del h["sidecar_sha256"]
    js.write_text(json.dumps(edit(h)))
    line = _err(capsys, main(["info", str(saved)]), 2, msg)
    assert str(js) in line


def test_bad_model_header_is_one_line(saved, tmp_path, capsys):
    m = gensss.fit(gensss.load_data(saved), K=1, genes=np.ones((3, 2)))
    p = m.save(tmp_path / "m")
    with np.load(p) as z:
        a = {k: z[k] for k in z.files}
    a["__header__"] = np.frombuffer(b'["not", "an", "object"]', dtype=np.uint8)
    np.savez(p, **a)
    line = _err(capsys, main(["info", str(p)]), 2, "must be a JSON object")
    assert str(p) in line


def test_unexpected_error_and_debug(saved, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(gensss, "load_data", lambda *a, **k: 1 / 0)
    _err(capsys, main(["info", str(saved)]), 1, "unexpected ZeroDivisionError")
    with pytest.raises(ZeroDivisionError):
        main(["info", str(saved), "--debug"])
    with pytest.raises(ZeroDivisionError):
        main(["--debug", "info", str(saved)])


def test_synth_errors(tmp_path, capsys, monkeypatch):
    f = tmp_path / "afile"
    f.write_text("x")
    _err(capsys, synth(["build", "jade", "--scale", "smoke", "--cache", str(f)]), 2,
         "is a file, not a directory")
    _err(capsys, synth(["build", "jade", "--scale", "smoke", "--cache", str(f / "sub")]), 2,
         "is a file, not a directory")
    monkeypatch.setenv("GENSSS_SCALE", "huge")
    line = _err(capsys, synth(["build", "jade", "--cache", str(tmp_path)]), 2,
                "GENSSS_SCALE='huge'")
    assert "unset it" in line
    monkeypatch.setenv("GENSSS_SCALE", "smoke")
    _err(capsys, synth(["build", "no_such", "--cache", str(tmp_path)]), 2, "no_such")
    _err(capsys, synth(["build", "--scale", "tiny"]), 2, "invalid choice")
    if os.path.isdir("/sys") and not _sys_writable():
        _err(capsys, synth(["build", "jade", "--scale", "smoke", "--cache", "/sys"]), 2,
             "/sys")


def test_module_entry_point():
    r = subprocess.run([sys.executable, "-m", "gensss", "--help"], capture_output=True,
                       text=True, check=False, env=ENV)
    assert r.returncode == 0 and "fit" in r.stdout


def test_closed_pipe_is_quiet(saved):
    # the reader closes its end before the command writes: `info ... | head -c 0`
    r_fd, w_fd = os.pipe()
    os.close(r_fd)
    p = subprocess.run([sys.executable, "-m", "gensss", "info", str(saved)], stdout=w_fd,
                       stderr=subprocess.PIPE, text=True, check=False, env=ENV)
    os.close(w_fd)
    assert p.returncode == 141 and p.stderr == "", p.stderr


# A signal sent to the command while it works, from inside at a known point so the test
# does not race: the fitness's third call for a fit, the first block written for a build.
# In this process (the handler turns it into an exception in the main thread) and once in a
# real process, for the exit status a shell sees.
def _kill_in_fitness(monkeypatch, sig):
    F = sys.modules["gensss.fit"]
    real = F.make_fitness

    def make(*a, **k):
        fun, n = real(*a, **k), [0]

        def wrapped(pop):
            n[0] += 1
            if n[0] == 3:
                os.kill(os.getpid(), sig)
            return fun(pop)
        wrapped.state = fun.state
        return wrapped
    monkeypatch.setattr(F, "make_fitness", make)


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_ends_a_fit_cleanly(saved, tmp_path, capsys, monkeypatch, sig, code):
    # the handler the process had before (SIG_IGN for SIGINT when a non-interactive shell
    # started it in the background, as `cmd &` does): the fit must put it back
    before = signal.getsignal(sig)
    _kill_in_fitness(monkeypatch, sig)
    out = tmp_path / "m.npz"
    rc = main(["fit", str(saved), "-o", str(out), "-q"])
    line = _one_line(capsys.readouterr().err)
    assert rc == code
    assert line == f"interrupted by {sig.name}: {out} was not written"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.json", "d.npy"]
    assert signal.getsignal(sig) == before


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_ends_a_build_cleanly(tmp_path, capsys, monkeypatch, sig, code):
    def fp(step):
        if step == "array: block written":
            os.kill(os.getpid(), sig)
    monkeypatch.setattr(_io, "fault_point", fp)
    rc = synth(["build", "jade", "--scale", "smoke", "--cache", str(tmp_path),
                "--no-progress"])
    assert rc == code
    assert _one_line(capsys.readouterr().err) == (f"interrupted by {sig.name}: jade [smoke] "
                                                  "was not written")
    assert list(Path(tmp_path, "smoke").iterdir()) == []


_SIGNAL_FIT = """
import os, signal, sys
import gensss
F = sys.modules["gensss.fit"]
real = F.make_fitness
def make(*a, **k):
    fun = real(*a, **k); n = [0]
    def wrapped(pop):
        n[0] += 1
        if n[0] == 3:
            os.kill(os.getpid(), signal.SIGTERM)
        return fun(pop)
    wrapped.state = fun.state
    return wrapped
F.make_fitness = make
sys.argv[0] = "gensss"
from gensss.cli import main
sys.exit(main(sys.argv[1:]))
"""


def test_sigterm_exit_status_of_a_real_process(saved, tmp_path):
    out = tmp_path / "m.npz"
    r = subprocess.run([sys.executable, "-c", _SIGNAL_FIT, "fit", str(saved), "-o", str(out),
                        "-q"], capture_output=True, text=True, check=False, env=ENV,
                       timeout=120)
    assert r.returncode == 143, r.stderr
    assert _one_line(r.stderr) == f"interrupted by SIGTERM: {out} was not written"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.json", "d.npy"]


def test_help_explains_every_argument(capsys):
    """--help is read on a terminal: no reST markup, and every argument says what it is."""
    assert main(["--help"]) == 0
    top = capsys.readouterr().out
    assert "``" not in top and "fit" in top and "render" in top
    assert main(["fit", "--help"]) == 0
    fit = capsys.readouterr().out.split("positional arguments:")[1]
    for arg in ("data ", "--seed SEED ", "--K K "):
        line = next(s for s in fit.splitlines() if s.strip().startswith(arg.strip()))
        assert len(line.split()) > len(arg.split()), f"{arg.strip()} has no help: {line!r}"
    assert main(["info", "--help"]) == 0
    assert "a model file (.npz)" in capsys.readouterr().out
