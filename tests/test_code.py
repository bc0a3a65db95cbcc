"""The code hashes and import closures that the result cache and the material builder key on."""

from pathlib import Path

from gensss import _code


def _package(root: Path, files: dict[str, str]) -> Path:
    for rel, src in files.items():
        p = root / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(src)
    return root


def _rel(paths, root):
    return [p.relative_to(root).as_posix() for p in paths]


def test_import_closure_follows_every_form_of_import(tmp_path):
    pkg = _package(tmp_path / "toy", {
        "__init__.py": "from .core import f\n__version__ = '1'\n",
        "core.py": "import math\nfrom . import util\n",
        "util.py": "",
        "lone.py": "",                                   # imported by nobody
        "sub/__init__.py": "",
        "sub/a.py": ("from .b import g\nfrom .. import __version__\n"
                     "def late():\n    from ..deep.x import y\n    import toy.absolute\n"),
        "sub/b.py": "from . import c\n",
        "sub/c.py": "import numpy as np\n",              # another package: not followed
        "deep/__init__.py": "from .x import y\n",
        "deep/x.py": "y = 1\n",
        "absolute.py": "from toy.sub import c\n",
        "other/__init__.py": "", "other/z.py": "",       # a sibling nobody imports
    })
    got = _rel(_code.import_closure([pkg / "sub" / "a.py"], pkg), pkg)
    assert got == ["__init__.py", "absolute.py", "core.py", "deep/__init__.py", "deep/x.py",
                   "sub/__init__.py", "sub/a.py", "sub/b.py", "sub/c.py", "util.py"]
    # from a leaf: itself and the packages importing it runs
    assert _rel(_code.import_closure([pkg / "util.py"], pkg), pkg) == [
        "__init__.py", "core.py", "util.py"]


def test_import_closure_of_the_material_builder_leaves_out_render_and_baselines():
    root = Path(_code.__file__).parent
    got = _rel(_code.import_closure([root / "synth" / "recipes.py"], root), root)
    for rel in ("synth/dipole.py", "synth/material.py", "data.py", "_io.py", "__init__.py"):
        assert rel in got, rel
    for part in ("render/", "baselines/", "experiments/", "plots/", "cli.py",
                 "synth/montecarlo.py"):
        assert not any(g.startswith(part) for g in got), part


def test_code_of_ignores_docstrings_comments_and_layout(tmp_path):
    a, b, c = tmp_path / "a.py", tmp_path / "b.py", tmp_path / "c.py"
    a.write_text('"""Module."""\ndef f(x):\n    """Doc."""\n    return x + 1\n')
    b.write_text('"""Other."""\n\n# a comment\ndef f(x):\n    """Else."""\n\n    return x + 1\n')
    c.write_text('def f(x):\n    return x + 2\n')
    assert _code.code_of(a) == _code.code_of(b) != _code.code_of(c)
    bad = tmp_path / "bad.py"
    bad.write_text("def (:\n")                   # does not parse: its bytes
    assert _code.code_of(bad) == bad.read_bytes()


def test_files_hash_depends_on_paths_and_code(tmp_path):
    memo = tmp_path / "memo.json"
    pkg = _package(tmp_path / "p", {"a.py": "x = 1\n", "b.py": "y = 2\n"})
    files = [pkg / "a.py", pkg / "b.py"]
    h = _code.files_hash(files, pkg, memo)
    assert len(h) == 16 and memo.is_file()
    assert _code.files_hash(files, pkg, memo) == h
    assert _code.files_hash(files[:1], pkg, memo) != h
    (pkg / "b.py").write_text("y = 3\n")
    assert _code.files_hash(files, pkg, memo) != h
    unwritten = tmp_path / "never.json"
    _code.files_hash(files, pkg, unwritten, write=False)
    assert not unwritten.exists()
