"""book/build.py: executes chapters (cached), renders the HTML book, fails loudly.

The pipeline tests build a tiny project made in a tmp dir (its own _quarto.yml), so they
check the builder without depending on any chapter's science; ``test_real_book_smoke``
builds the real chapters listed in _quarto.yml at smoke scale.
"""

from __future__ import annotations

import importlib.util
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import nbformat
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
BUILD = ROOT / "book" / "build.py"

pytestmark = pytest.mark.book


def _load_build():
    spec = importlib.util.spec_from_file_location("gensss_book_build", BUILD)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod


build_mod = _load_build()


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


# --------------------------------------------------------------------------- a tiny project


FIG_CELL = """#| label: fig-line
#| fig-cap: "A line (paper Fig. 0 analogue; computed by tiny.line)"
#| echo: false
from gensss import plots
plots.accuracy_vs_k({"K": [1, 2, 3], "rmse": [0.3, 0.2, 0.1], "fit_seconds": [0.1, 0.2, 0.3]})"""

TBL_CELL = """#| label: tbl-costs
#| tbl-cap: Costs
from IPython.display import Markdown
Markdown("| K | RMSE |\\n|---|---|\\n| 1 | 0.3 |")"""


def _notebook(path: Path, cells: list[tuple[str, str]]):
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_markdown_cell(s) if kind == "md" else nbformat.v4.new_code_cell(s)
                for kind, s in cells]
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3",
                                 "language": "python"}
    nbformat.write(nb, path)


def _make_tiny(root: Path) -> Path:
    proj = root / "proj"
    (proj / "book").mkdir(parents=True)
    cfg = {"project": {"type": "book", "output-dir": "_book"},
           "book": {"title": "Tiny book", "chapters": ["index.qmd", "book/01-a.ipynb",
                                                      "book/02-b.ipynb"]},
           "bibliography": "book/references.bib", "execute": {"enabled": True}}
    (proj / "_quarto.yml").write_text(yaml.safe_dump(cfg))
    (proj / "book" / "index.md").write_text(
        "# Preface {.unnumbered}\n\nThe tiny book [@kurt2021]; see @fig-line.\n")
    (proj / "index.qmd").write_text("<!-- shim -->\n{{< include book/index.md >}}\n")
    (proj / "book" / "references.bib").write_text(
        "@article{kurt2021, author = {Kurt, Murat}, title = {{GenSSS}}, "
        "journal = {The Visual Computer}, year = {2021}}\n")
    _notebook(proj / "book" / "01-a.ipynb", [
        ("md", "# Alpha\n\nAs @fig-line shows and @tbl-costs lists, after @kurt2021."),
        ("code", "import os\nprint('scale', os.environ['GENSSS_SCALE'], 'cwd', os.getcwd())"),
        ("code", FIG_CELL),
        ("code", TBL_CELL),
        ("code", "#| include: false\nprint('INCLUDE-FALSE-MARK')"),
        ("code", "#| output: false\nprint('OUTPUT-FALSE-MARK')"),
    ])
    _notebook(proj / "book" / "02-b.ipynb", [
        ("md", "# Beta\n\nBack to @fig-line."),
        # plain pyplot, shown by the inline backend (not a gensss.plots figure)
        ("code", "#| label: fig-two\n#| fig-cap: Two\nimport matplotlib.pyplot as plt\n"
                 "plt.plot([1, 2]);"),
    ])
    return proj


@pytest.fixture
def tiny(tmp_path):
    return _make_tiny(tmp_path)


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """The tiny project built once: (root, report)."""
    root = tmp_path_factory.mktemp("built")
    proj = _make_tiny(root)
    _, rep = run_build(*_args(proj, root))
    return root, rep


@pytest.fixture
def rebuilt(built, tmp_path):
    """A copy of the built tiny project with its cache and book: builds here start warm."""
    for name in ("proj", "cache", "out", "pkg"):
        shutil.copytree(built[0] / name, tmp_path / name)
    return tmp_path / "proj"


def _args(proj, tmp_path, *extra):
    # The cache key hashes a frozen stand-in for the package: the real one is edited while
    # the tests run, and what is tested here is the cache logic, not that the package moved.
    pkg = tmp_path / "pkg"
    if not pkg.is_dir():
        pkg.mkdir()
        (pkg / "__init__.py").write_text("")
    return ("--project", str(proj), "--out", str(tmp_path / "out" / "_book"),
            "--cache", str(tmp_path / "cache"), "--renderer", "nbconvert",
            "--package-dir", str(pkg), "--data-dir", str(tmp_path / "data"), *extra)


def test_tiny_book_renders_figures_captions_navigation(built):
    tmp_path, rep = built
    tiny = tmp_path / "proj"
    assert sorted(rep["executed"]) == ["book/01-a.ipynb", "book/02-b.ipynb"]
    assert rep["warnings"] == []
    out = tmp_path / "out" / "_book"
    a = (out / "01-a.html").read_text()
    b = (out / "02-b.html").read_text()
    index = (out / "index.html").read_text()
    # figures embedded as PNG, with Quarto-style per-chapter numbers and anchors
    assert re.search(r'<figure[^>]*id="fig-line"', a)
    assert re.search(r'<img[^>]+src="data:image/png;base64,[A-Za-z0-9+/]{200,}', a)
    assert "Figure 1.1:</span> A line (paper Fig. 0 analogue" in a
    assert "Table 1.1:</span> Costs" in a and "<table>" in a
    assert "Figure 2.1:</span> Two" in b
    # cross-references, within a chapter and across chapters and from the index
    assert '<a href="#fig-line">Figure 1.1</a>' in a
    assert '<a href="#tbl-costs">Table 1.1</a>' in a
    assert '<a href="01-a.html#fig-line">Figure 1.1</a>' in b
    assert '<a href="01-a.html#fig-line">Figure 1.1</a>' in index
    # citations resolved against the bibliography
    assert "Kurt (2021)" in a and 'id="ref-kurt2021"' in a
    # echo: false hides the source, include: false drops the cell, output: false its output
    assert "plots.accuracy_vs_k" not in a and "#|" not in a
    assert "INCLUDE-FALSE-MARK" not in a
    assert "OUTPUT-FALSE-MARK" in a and a.count("OUTPUT-FALSE-MARK") == 1  # source only
    # the kernel saw the scale and ran in the notebook's folder
    assert f"scale smoke cwd {tiny / 'book'}" in a
    # index, sidebar and prev/next navigation
    assert "Preface" in index and "01-a.html" in index and "02-b.html" in index
    for page in (a, b, index):
        assert '<nav class="sidebar">' in page and "scale: <b>smoke</b>" in page
    assert 'class="prev" href="index.html"' in a and 'class="next" href="02-b.html"' in a
    assert 'class="prev" href="01-a.html"' in b
    assert (out / "style.css").is_file()


def test_cache_reexecutes_only_what_changed(rebuilt, tmp_path):
    tiny = rebuilt
    args = _args(tiny, tmp_path)
    manifest = json.loads((tmp_path / "cache" / "manifest.json").read_text())
    assert manifest["chapters"]["book/01-a.ipynb"]["key"]["scale"] == "smoke"
    _, rep = run_build(*args)
    assert rep["executed"] == [] and len(rep["cached"]) == 2
    # a mere touch changes nothing the chapter computes from
    os.utime(tiny / "book" / "02-b.ipynb")
    _, rep = run_build(*args)
    assert rep["executed"] == []
    nb = nbformat.read(tiny / "book" / "02-b.ipynb", as_version=4)
    nb.cells[0].source += "\n\nOne more sentence."
    nbformat.write(nb, tiny / "book" / "02-b.ipynb")
    _, rep = run_build(*args)
    assert rep["executed"] == ["book/02-b.ipynb"] and rep["cached"] == ["book/01-a.ipynb"]
    assert rep["why"] == {"book/02-b.ipynb": "changed: notebook"}
    # package code and data sidecars are in the key too
    (tmp_path / "pkg" / "new.py").write_text("z = 1\n")
    _, rep = run_build(*args)
    assert len(rep["executed"]) == 2 and set(rep["why"].values()) == {"changed: package"}
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "jade.json").write_text('{"sha256": "aa"}')
    _, rep = run_build(*args)
    assert set(rep["why"].values()) == {"changed: data"}
    # --force rebuilds from scratch
    _, rep = run_build(*args, "--force")
    assert len(rep["executed"]) == 2


def test_cache_key_covers_package_and_data(tiny, tmp_path, monkeypatch):
    b = build_mod
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "a.py").write_text("x = 1\n")
    h0 = b.package_hash(pkg)
    (pkg / "sub" / "b.py").write_text("y = 2\n")
    h1 = b.package_hash(pkg)
    (pkg / "sub" / "b.py").write_text("y = 3\n")
    assert len({h0, h1, b.package_hash(pkg)}) == 3
    data = tmp_path / "data"
    assert b.data_hash(data, ["**/*.json"]) == "no-data"
    data.mkdir()
    (data / "jade.json").write_text('{"sha256": "aa"}')
    (data / "jade.npy").write_bytes(b"big array")
    d0 = b.data_hash(data, ["**/*.json"])
    (data / "jade.npy").write_bytes(b"other array")
    assert b.data_hash(data, ["**/*.json"]) == d0  # the sidecar carries the array's hash
    (data / "jade.json").write_text('{"sha256": "bb"}')
    assert b.data_hash(data, ["**/*.json"]) != d0
    assert b.data_hash(data, ["marble*.json"]) == b.data_hash(data, ["none*.json"])


def test_failing_chapter_reports_chapter_cell_traceback(rebuilt, tmp_path):
    tiny = rebuilt
    args = _args(tiny, tmp_path)
    out = tmp_path / "out" / "_book"
    before = (out / "02-b.html").read_text()
    _notebook(tiny / "book" / "02-b.ipynb", [
        ("md", "# Beta"),
        ("code", "x = 1"),
        ("code", "def broken():\n    raise ValueError('chapter exploded on purpose')\nbroken()"),
    ])
    proc, _ = run_build(*args, check=False)
    assert proc.returncode == 1
    err = proc.stderr
    assert "book build failed: chapter book/02-b.ipynb raised in cell 2 (code cell 2)" in err
    assert "broken()" in err and "ValueError" in err and "chapter exploded on purpose" in err
    # the previous book is untouched, and no temporary pages are left beside it
    assert (out / "02-b.html").read_text() == before
    assert sorted(p.name for p in out.parent.iterdir()) == ["_book", "report.json"] or \
        sorted(p.name for p in out.parent.iterdir()) == ["_book"]
    # the failed chapter is not cached: the next build tries it again
    proc, _ = run_build(*args, check=False)
    assert proc.returncode == 1 and "chapter exploded on purpose" in proc.stderr


def test_chapters_option_and_errors(tiny, tmp_path):
    args = _args(tiny, tmp_path)
    _, rep = run_build(*args, "--chapters", "02-b")
    assert rep["executed"] == ["book/02-b.ipynb"]
    a = (tmp_path / "out" / "_book" / "01-a.html").read_text()
    assert "not executed in this build" in a
    proc, _ = run_build(*args, "--chapters", "nope", check=False)
    assert proc.returncode == 1 and "matches no chapter" in proc.stderr
    (tiny / "_quarto.yml").write_text(yaml.safe_dump(
        {"project": {"type": "book"}, "book": {"chapters": ["book/missing.ipynb"]}}))
    proc, _ = run_build(*args, check=False)
    assert proc.returncode == 1 and "missing.ipynb" in proc.stderr


def test_strip_and_check_stripped(rebuilt, tmp_path):
    tiny = rebuilt
    executed = nbformat.read(tmp_path / "cache" / "01-a.ipynb", as_version=4)
    nbformat.write(executed, tiny / "book" / "01-a.ipynb")
    proc, _ = run_build("--project", str(tiny), "--check-stripped", check=False)
    assert proc.returncode == 1 and "01-a.ipynb holds outputs" in proc.stderr
    run_build("--project", str(tiny), "--strip")
    proc, _ = run_build("--project", str(tiny), "--check-stripped", check=False)
    assert proc.returncode == 0


def test_cell_options_parser():
    opts, src = build_mod.split_options('#| label: fig-x\n#| fig-cap: "a: b"\n#|echo: false\nx=1')
    assert opts == {"label": "fig-x", "fig-cap": "a: b", "echo": False} and src == "x=1"
    assert build_mod.split_options("x = 1  #| not an option") == ({}, "x = 1  #| not an option")


def test_scales_match_package():
    from gensss.scale import SCALES

    assert build_mod.SCALES == SCALES


# --------------------------------------------------------------------------- the real book


def test_no_notebook_in_book_holds_outputs():
    bad = build_mod.notebooks_with_outputs(ROOT / "book")
    assert not bad, f"strip them with `python book/build.py --strip`: {bad}"


def test_quarto_yml_lists_existing_notebooks_in_order():
    project = build_mod.load_project(ROOT)
    assert project.config["project"]["type"] == "book"
    assert project.config["project"]["output-dir"] == "_book"
    assert project.config["execute"]["enabled"] is True
    # Quarto: a book's index lies beside _quarto.yml (book/index.md is included from there)
    assert project.chapters[0].path.parent == ROOT and project.chapters[0].stem == "index"
    assert project.chapters[0].title == "Preface" and project.chapters[0].number is None
    listed = [c.rel for c in project.chapters if c.is_notebook]
    on_disk = sorted(f"book/{p.name}" for p in (ROOT / "book").glob("*.ipynb"))
    assert listed == on_disk, "every notebook in book/ is a chapter, listed in file order"
    assert all(b.is_file() for b in project.bibliography)


@pytest.mark.skipif(not (ROOT / "gensss" / "experiments" / "method.py").is_file(),
                    reason="gensss.experiments.method (chapter 1's computation) not written yet")
def test_real_book_smoke(tmp_path):
    """Every chapter of _quarto.yml at smoke scale: figures, captions, no warnings."""
    project = build_mod.load_project(ROOT)
    _, rep = run_build("--project", str(ROOT), "--out", str(tmp_path / "_book"),
                       "--cache", str(tmp_path / "cache"), "--renderer", "nbconvert")
    assert rep["warnings"] == []
    assert (tmp_path / "_book" / "index.html").is_file()
    for ch in project.chapters:
        if not ch.is_notebook:
            continue
        page = (tmp_path / "_book" / ch.page).read_text()
        n_fig = sum(1 for c in nbformat.read(ch.path, as_version=4).cells
                    if c.cell_type == "code" and "#| label: fig-" in c.source)
        assert len(re.findall(r'<img[^>]+src="data:image/png;base64,', page)) >= n_fig
        for k in range(1, n_fig + 1):
            assert f"Figure {ch.number}.{k}:" in page
        assert "scale: <b>smoke</b>" in page


def test_quarto_renderer_gets_executed_notebooks(rebuilt, tmp_path):
    """Where `quarto` exists it renders a staged copy: executed notebooks, execution off."""
    bindir = tmp_path / "bin"
    bindir.mkdir()
    fake = bindir / "quarto"
    fake.write_text(
        f"#!{sys.executable}\n"
        "import json, pathlib, sys, yaml, nbformat\n"
        "stage = pathlib.Path(sys.argv[2])\n"
        "cfg = yaml.safe_load((stage / '_quarto.yml').read_text())\n"
        "nb = nbformat.read(stage / 'book' / '01-a.ipynb', as_version=4)\n"
        "out = stage / cfg['project']['output-dir']\n"
        "out.mkdir()\n"
        "(out / 'index.html').write_text(json.dumps({'argv': sys.argv[1:],\n"
        "    'execute': cfg['execute'], 'files': sorted(str(p.relative_to(stage))\n"
        "    for p in stage.rglob('*') if p.is_file()),\n"
        "    'outputs': sum(len(c.get('outputs', [])) for c in nb.cells)}))\n")
    fake.chmod(0o755)
    env = {"PATH": f"{bindir}{os.pathsep}{os.environ['PATH']}"}
    args = [a if a != "nbconvert" else "auto" for a in _args(rebuilt, tmp_path)]
    _, rep = run_build(*args, env=env)
    assert rep["renderer"] == "quarto" and rep["executed"] == []
    seen = json.loads((tmp_path / "out" / "_book" / "index.html").read_text())
    assert seen["argv"][0] == "render" and seen["argv"][-2:] == ["--to", "html"]
    assert seen["execute"]["enabled"] is False
    assert seen["outputs"] > 0
    assert {"_quarto.yml", "index.qmd", "book/index.md", "book/01-a.ipynb",
            "book/references.bib"} <= set(seen["files"])
    assert not any(f.startswith("book/.cache") for f in seen["files"])
