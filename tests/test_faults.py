"""Fault injection: a writer killed at every step leaves the old pair or the new one, loadable.

The writers call ``gensss._io.fault_point(step)`` after each step of a write. A forked child
replaces it with a function that sends the child a signal at step i, for every i: SIGKILL
(nothing runs after it) and SIGTERM under ``handle_signals`` (what the command lines
install: the writer's clean-up runs, so no ``.part`` file may remain either).
"""

import json
import os
import signal
import time

import numpy as np
import pytest

import gensss as gs
from gensss import _io
from gensss.synth import recipes as R
from gensss_testing import make_data

pytestmark = pytest.mark.skipif(not hasattr(os, "fork"), reason="needs os.fork")


def _steps(write) -> list[str]:
    seen = []
    real = _io.fault_point
    _io.fault_point = seen.append
    try:
        write()
    finally:
        _io.fault_point = real
    return seen


def _killed_at(i: int, sig: int, write) -> int:
    """Run ``write`` in a forked child that signals itself at its i-th fault point; returns
    the child's exit status (negative: killed by that signal)."""
    pid = os.fork()
    if pid == 0:  # child: never returns into pytest
        code = 0
        try:
            n = [0]

            def fp(step):
                if n[0] == i:
                    os.kill(os.getpid(), sig)
                    time.sleep(5)  # the signal arrives before this returns
                n[0] += 1
            _io.fault_point = fp
            with _io.handle_signals():
                write()
            code = 3  # reached the end: step i was never hit
        except _io.Interrupted as e:
            code = e.exit_code
        except BaseException:
            code = 4
        finally:
            os._exit(code)
    _, status = os.waitpid(pid, 0)
    return -os.WTERMSIG(status) if os.WIFSIGNALED(status) else os.WEXITSTATUS(status)


def _parts(d):
    return sorted(p.name for p in d.iterdir() if p.name.endswith(".part"))


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM], ids=["KILL", "TERM"])
@pytest.mark.parametrize("first", [True, False], ids=["new", "replace"])
def test_save_killed_at_every_step(tmp_path, sig, first):
    old = make_data(rng=1)
    new = make_data(rng=2, dtype=np.float32)      # another dtype: another file size
    stem = tmp_path / "x"

    def fresh():
        for p in tmp_path.iterdir():
            p.unlink()
        if not first:
            old.save(stem)

    fresh()
    steps = _steps(lambda: new.save(stem))
    assert len(steps) >= 6, steps                  # header, block, hash, 2 sidecars, rename
    for i in range(len(steps)):
        fresh()
        st = _killed_at(i, sig, lambda: new.save(stem))
        want = -signal.SIGKILL if sig == signal.SIGKILL else 128 + signal.SIGTERM
        assert st == want, f"step {i} ({steps[i]}): exit {st}"
        try:
            got = gs.load_data(stem)
        except FileNotFoundError:
            assert first, f"killed after {steps[i]!r}: the old pair no longer loads"
            continue
        v = np.asarray(got.values)
        is_new = v.dtype == new.dtype and np.array_equal(v, new.values)
        is_old = v.dtype == old.dtype and np.array_equal(v, old.values)
        assert is_new or (is_old and not first), f"killed after {steps[i]!r}: a mixed pair"
        # the staged sidecar makes the loader hash even when asked not to verify
        v2 = np.asarray(gs.load_data(stem, verify=False).values)
        assert v2.dtype == v.dtype and np.array_equal(v2, v)
        if sig == signal.SIGTERM:
            assert _parts(tmp_path) == [], f"SIGTERM after {steps[i]!r} left a .part"


def test_stale_part_is_swept_by_the_next_writer(tmp_path, monkeypatch):
    stem = tmp_path / "x"
    steps = _steps(lambda: make_data().save(stem))
    for p in tmp_path.iterdir():
        p.unlink()
    assert _killed_at(steps.index("array: hashed"), signal.SIGKILL,
                      lambda: make_data().save(stem)) == -signal.SIGKILL
    left = _parts(tmp_path)
    assert len(left) == 1
    # a .part never loads, as data or as a model
    with pytest.raises(ValueError, match="temporary '.part' file"):
        gs.load_data(tmp_path / left[0])
    with pytest.raises(ValueError, match="temporary '.part' file"):
        gs.load_model(tmp_path / left[0])
    # in this process the file is not older than the process: a running writer's, kept
    assert _io.sweep_stale_parts(tmp_path) == []
    # a process started after the kill sees an older file whose writer is gone (its start
    # time is set here, as a new process would have it) and its next write sweeps it
    monkeypatch.setattr(_io, "PROCESS_START", time.time() + 1)
    make_data(rng=3).save(tmp_path / "y")
    assert _parts(tmp_path) == []
    with pytest.raises(FileNotFoundError):
        gs.load_data(stem)                          # x itself was never committed
    # a live writer's .part is never swept, however old
    live = tmp_path / f"z.npy.{os.getpid()}.abc.part"
    live.write_bytes(b"")
    os.utime(live, (0, 0))
    assert _io.sweep_stale_parts(tmp_path) == [] and live.exists()


def test_model_save_killed_at_every_step(tmp_path):
    d = make_data()
    m1 = gs.fit(d, K=1, genes=np.ones((3, 2)))
    m2 = gs.fit(d, K=2, genes=np.ones((3, 2)))
    p = tmp_path / "m.npz"
    steps = _steps(lambda: m2.save(p))
    for i in range(len(steps)):
        m1.save(p)
        assert _killed_at(i, signal.SIGKILL, lambda: m2.save(p)) == -signal.SIGKILL
        assert gs.load_model(p).K in (1, 2)


def test_build_killed_then_rebuilt(tmp_path):
    """A build killed after the array is renamed (staged sidecar) is up to date; one killed
    before it is not and rebuilds; a changed array is never "up to date"."""
    build = lambda: R.build("yellow_wax", "smoke", tmp_path, progress=False)  # noqa: E731
    npy = build()
    good = json.loads(npy.with_suffix(".json").read_text())["sha256"]
    steps = _steps(lambda: R.build("yellow_wax", "smoke", tmp_path, progress=False,
                                   force=True))
    for name in ("array: hashed", "array: renamed"):
        st = _killed_at(steps.index(name), signal.SIGKILL,
                        lambda: R.build("yellow_wax", "smoke", tmp_path, progress=False,
                                        force=True))
        assert st == -signal.SIGKILL
        assert gs.load_data(npy).meta["recipe"] == "yellow_wax"
        head = json.loads(npy.with_suffix(".json").read_text())
        # killed before the staged sidecar: the old one; after the rename: the staged one
        assert head["sha256"] == good and ("replaces" in head) == (name == "array: renamed")
        mtime = npy.stat().st_mtime_ns
        assert build() == npy and npy.stat().st_mtime_ns == mtime  # up to date: skipped
    # same size, other bytes: the sidecar's provenance matches but the hash does not
    raw = bytearray(npy.read_bytes())
    raw[-1] ^= 0x55
    npy.write_bytes(bytes(raw))
    build()
    assert _io.sha256_file(npy) == good            # rebuilt, bit for bit
    assert gs.load_data(npy).meta["recipe"] == "yellow_wax"
