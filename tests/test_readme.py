"""The README's "Fitting your own measured data" runs as written: its Python blocks on a small
data set (the fit, then the baselines at its storage and the accuracy-time plot), then its
shell commands (fit, info, render) on the files the first block wrote."""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np

from gensss_testing import make_data, write_user_scene

README = Path(__file__).resolve().parents[1] / "README.md"


def _blocks() -> list[tuple[str, str]]:
    text = README.read_text()
    section = text.split("## Fitting your own measured data", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"^```(\w+)\n(.*?)^```", section, flags=re.M | re.S)


def test_readme_own_data_flow_runs_as_written(tmp_path, monkeypatch):
    blocks = _blocks()
    python = [b for lang, b in blocks if lang == "python"]
    # commands, a line ending in a backslash joined with the next, comment lines left out
    shell = [line for lang, b in blocks if lang == "bash"
             for line in b.replace("\\\n", " ").splitlines()
             if line.strip() and not line.lstrip().startswith("#")]
    assert len(python) >= 2 and len(shell) >= 3, blocks  # the section still has its examples
    d = make_data()
    monkeypatch.chdir(tmp_path)
    ns = {"values": np.asarray(d.values), "full": d.to_full(), "W": d.width, "H": d.height,
          "k": d.kernel}
    exec(compile(python[0], "README.md (own data)", "exec"), ns)
    assert ns["rows"].shape == (3, 3, d.kernel ** 2)
    assert {"my-jade.npy", "my-jade.json", "my-jade-K5.npz"} <= {p.name for p in tmp_path.iterdir()}
    exec(compile(python[1], "README.md (baselines)", "exec"), ns)  # in the same session
    assert set(ns["points"]) == {"GenSSS K=5", "svd", "tucker", "nmf", "subedit", "blend"}
    assert all(t > 0 and e > 0 for t, e in ns["points"].values()), ns["points"]
    assert (tmp_path / "my-jade-cost.png").read_bytes()[:4] == b"\x89PNG"
    # the README's own Mitsuba scene: a translucent shape 'bunny' and a $spp parameter
    write_user_scene(tmp_path, name="my_scene.xml", shape_id="bunny", spp="$spp")
    for line in shell:
        argv = shlex.split(line.split(" #")[0])
        assert argv[0] == ".venv/bin/python", line  # the README's interpreter, replaced here
        proc = subprocess.run([sys.executable, *argv[1:]], cwd=tmp_path, capture_output=True,
                              text=True, timeout=600)
        assert proc.returncode == 0, f"{line}\n{proc.stdout}\n{proc.stderr}"
    assert (tmp_path / "jade.exr").is_file() and (tmp_path / "jade.png").is_file()
    assert (tmp_path / "bunny.exr").is_file() and (tmp_path / "bunny_B.png").is_file()
