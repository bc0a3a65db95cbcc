"""environment.yml lists the same requirements as pyproject.toml (all extras)."""

import tomllib
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]


def _pyproject():
    p = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    reqs = set(p["dependencies"])
    for extra in p["optional-dependencies"].values():
        reqs |= set(extra)
    return reqs


def _conda():
    env = yaml.safe_load((ROOT / "environment.yml").read_text())
    pip = [d for d in env["dependencies"] if isinstance(d, dict)][0]["pip"]
    return set(pip)


def test_same_requirements():
    py, co = _pyproject(), _conda()
    # torch: pyproject keeps the range torch>=2.3; the environment pins the release the
    # Makefile installs first
    assert "torch>=2.3" in py and "torch==2.13.0" in co
    assert py - {"torch>=2.3"} == co - {"torch==2.13.0"}, (
        f"only in pyproject: {sorted(py - co)}; only in environment.yml: {sorted(co - py)}")


def test_makefile_installs_torch_first():
    mk = (ROOT / "Makefile").read_text()
    assert mk.index("torch==2.13.0") < mk.index("pip install --quiet -e")
