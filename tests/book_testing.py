"""The book builder and checker as the book tests load them, and the builder run as a reader
runs it (importable as ``from book_testing import build_mod, run_build``)."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BUILD = ROOT / "book" / "build.py"
CHECK = ROOT / "book" / "check.py"


def _load(path, name):
    if name in sys.modules:  # one module object for every test file
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod


build_mod = _load(BUILD, "gensss_book_build")
check_mod = _load(CHECK, "gensss_book_check")


def run_build(*args, env=None, check=True):
    """Run book/build.py as a reader would; returns (CompletedProcess, report or None)."""
    report = None
    if "--report" not in args:
        report_path = Path(args[args.index("--out") + 1]).parent / "report.json" \
            if "--out" in args else None
        if report_path is not None:
            args = (*args, "--report", str(report_path))
    else:
        report_path = Path(args[args.index("--report") + 1])
    if report_path is not None and report_path.exists():
        report_path.unlink()
    e = dict(os.environ, GENSSS_SCALE="smoke")
    e.update(env or {})
    proc = subprocess.run([sys.executable, str(BUILD), "--no-progress", *args], env=e,
                          capture_output=True, text=True, timeout=900)
    if check and proc.returncode != 0:
        raise AssertionError(f"build failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}")
    if report_path is not None and report_path.exists():
        report = json.loads(report_path.read_text())
    return proc, report


def chromium_or_skip() -> str:
    """Chromium's path for the browser check, or skip the test saying how to get it."""
    if importlib.util.find_spec("playwright") is None:
        pytest.skip("the playwright package is not installed (pip install -e '.[book]')")
    chromium = check_mod.find_chromium()
    if chromium is None:
        pytest.skip("no chromium on PATH (Debian: apt-get install -y chromium; .ci/run does)")
    return chromium
