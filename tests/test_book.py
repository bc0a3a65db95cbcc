"""book/build.py: executes chapters (cached), renders the HTML book, fails loudly.

The pipeline tests build a tiny project made in a tmp dir (its own _quarto.yml), so they
check the builder without depending on any chapter's science; ``book/test_smoke_book.py``
builds the real chapters listed in _quarto.yml at smoke scale.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import nbformat
import pytest
import yaml
from book_testing import BUILD, ROOT, build_mod, check_mod, chromium_or_skip, run_build

pytestmark = pytest.mark.book


# --------------------------------------------------------------------------- a tiny project


FIG_CELL = """#| label: fig-line
#| fig-cap: "A line (paper Fig. 0 analogue; computed by tiny.line)"
#| echo: false
import matplotlib.pyplot as plt  # not gensss.plots: its import (torch) cost 2 s per run, and
plt.plot([1, 2, 3], [0.3, 0.2, 0.1]);  # the builder runs this chapter a dozen times here"""

TBL_CELL = """#| label: tbl-costs
#| tbl-cap: Costs
from IPython.display import Markdown
Markdown("| K | RMSE | fit | source |\\n|---|---|---|---|\\n"
         "| 1 | 0.3 | 0.46–0.7 s | gensss.experiments.method_k(clip=False) |\\n"
         "| 2 | inf | +0.23 ± 0.02 s | x |")"""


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
           "bibliography": "book/references.bib", "execute": {"enabled": True},
           "format": {"html": {"code-fold": True}}}
    (proj / "_quarto.yml").write_text(yaml.safe_dump(cfg))
    (proj / "book" / "index.md").write_text(
        "# Preface {.unnumbered}\n\nThe tiny book [@kurt2021]; see @fig-line. "
        "Maths: $R'(x_i, d) = \\sum_j f_j(x_i)\\,h_j(d)$. Terms (of $e_j$), code `$x$,`.\n")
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
        ("code", "#| code-fold: false\nprint('UNFOLDED-MARK')"),
        ("code", "#| code-fold: show\n#| code-summary: Show me\nprint('SHOWN-MARK')"),
        ("code", "from IPython.display import Markdown\n"
                 "Markdown('MD-OUTPUT-MARK: see @fig-line, @Tbl-costs and @kurt2021.')"),
    ])
    _notebook(proj / "book" / "02-b.ipynb", [
        ("md", "# Beta\n\nBack to @fig-line."),
        # plain pyplot, shown by the inline backend (not a gensss.plots figure)
        ("code", "#| label: fig-two\n#| fig-cap: Two, beside @fig-line\n"
                 "import matplotlib.pyplot as plt\n"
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
    # an image's alt text is its caption as text, references resolved ("@fig-line" had stood
    # in the alt text of Figs 9.1 and 13.3, where a screen reader reads it)
    assert 'alt="Two, beside Figure 1.1"' in b
    # cross-references, within a chapter and across chapters and from the index
    assert '<a href="#fig-line">Figure 1.1</a>' in a
    assert '<a href="#tbl-costs">Table 1.1</a>' in a
    assert '<a href="01-a.html#fig-line">Figure 1.1</a>' in b
    assert '<a href="01-a.html#fig-line">Figure 1.1</a>' in index
    # ... also in the Markdown a cell displays (Quarto reads it as the page's text)
    md = re.search(r"MD-OUTPUT-MARK: see (.*?)</p>", a).group(1)
    assert md.startswith('<a href="#fig-line">Figure 1.1</a>, <a href="#tbl-costs">Table 1.1</a>')
    assert re.search(r'<a [^>]*href="#ref-kurt2021"[^>]*>Kurt \(2021\)</a>', md), md
    # citations resolved against the bibliography
    assert "Kurt (2021)" in a and 'id="ref-kurt2021"' in a
    # echo: false hides the source, include: false drops the cell, output: false its output
    assert "plt.plot([1, 2, 3]" not in a and "#|" not in a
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
    # numbers right-aligned in tables, text left (the stylesheet's default)
    assert '<td class="num">0.3</td>' in a and "text-align: left" in (out / "style.css").read_text()
    assert '<td class="num">0.46–0.7 s</td>' in a  # a range of numbers is a number
    assert '<td class="num">inf</td>' in a  # (a PSNR of identical images)
    assert '<td class="num">+0.23 ± 0.02 s</td>' in a  # a value and its uncertainty
    # a long identifier in a text cell may wrap (after a dot or _, before a parenthesis)
    assert "<td>gensss.<wbr>experiments.<wbr>method_<wbr>k<wbr>(clip=False)</td>" in a


def _cell_html(page: str, mark: str) -> str:
    """The HTML of the code cell whose source holds ``mark``."""
    cells = page.split('<div class="cell border-box-sizing code_cell')
    return next(c for c in cells if mark in c)


def test_code_folded_as_quarto_does(built):
    """code-fold: true folds every shown cell; #| code-fold / code-summary / echo per cell."""
    a = (built[0] / "out" / "_book" / "01-a.html").read_text()
    folded = _cell_html(a, "print</span><span class=\"p\">(</span><span class=\"s1\">'scale'")
    assert re.search(r'<details class="code-fold"><summary>Code</summary>', folded)
    assert "<details" not in _cell_html(a, "UNFOLDED-MARK")
    assert re.search(r'<details class="code-fold" open(="")?><summary>Show me</summary>',
                     _cell_html(a, "SHOWN-MARK"))
    fig = _cell_html(a, 'id="fig-line"')
    assert "<details" not in fig and "plt.plot" not in fig  # echo: false: no source


def test_maths_offline_no_cdn(built):
    out = built[0] / "out" / "_book"
    assert (out / "mathjax" / "tex-svg-full.js").stat().st_size > 1_000_000
    for page in out.glob("*.html"):
        text = page.read_text()
        assert '<script defer="" src="mathjax/tex-svg-full.js"></script>' in text, page.name
        assert not re.search(r'(src|href)="(https?:)?//', text), f"{page.name} loads from the web"
    # TeX reaches the page intact for MathJax (markdown must not eat the underscores)
    index = (out / "index.html").read_text()
    assert "$R'(x_i, d) = \\sum_j f_j(x_i)\\,h_j(d)$" in index
    # Inline maths keeps the punctuation beside it on its line (Chromium broke before a ")"
    # after MathJax's box); code spans are left as they are
    assert '<span class="nowrap">$e_j$),</span>' in index and "<code>$x$,</code>" in index
    assert "white-space: nowrap" in (out / "style.css").read_text()


def test_reproduce_appendix(built):
    out = built[0] / "out" / "_book"
    page = (out / "reproduce.html").read_text()
    manifest = json.loads((built[0] / "cache" / "manifest.json").read_text())
    for rel, title in (("book/01-a.ipynb", "Alpha"), ("book/02-b.ipynb", "Beta")):
        secs = manifest["chapters"][rel]["seconds"]
        assert re.search(rf"<td>{title}</td>\s*<td[^>]*>{secs:.1f}</td>", page), title
    assert f"{os.cpu_count()} CPUs" in page and "GiB of memory" in page
    for pkg in ("numpy", "torch", "mitsuba", "nbclient"):
        assert re.search(rf"<td>{pkg}</td>\s*<td[^>]*>[^<]+</td>", page), pkg
    assert "not a git checkout" in page  # the tiny project is no repository
    assert re.search(r"built on\s+\d{4}-\d\d-\d\dT\d\d:\d\d", page)
    for p in out.glob("*.html"):  # in every page's navigation
        assert '<a href="reproduce.html">Reproduce this book</a>' in p.read_text()


def test_cache_reexecutes_only_what_changed(rebuilt, tmp_path):
    tiny = rebuilt
    args = _args(tiny, tmp_path)
    manifest = json.loads((tmp_path / "cache" / "manifest.json").read_text())
    assert manifest["chapters"]["book/01-a.ipynb"]["key"]["scale"] == "smoke"
    # nothing changed but a touch, which changes nothing the chapter computes from
    os.utime(tiny / "book" / "02-b.ipynb")
    _, rep = run_build(*args)
    assert rep["executed"] == [] and len(rep["cached"]) == 2
    nb = nbformat.read(tiny / "book" / "02-b.ipynb", as_version=4)
    nb.cells[0].source += "\n\nOne more sentence."
    nbformat.write(nb, tiny / "book" / "02-b.ipynb")
    _, rep = run_build(*args)
    assert rep["executed"] == ["book/02-b.ipynb"] and rep["cached"] == ["book/01-a.ipynb"]
    assert rep["why"] == {"book/02-b.ipynb": "changed: notebook"}
    # package code (any sub-package, however deep) and data sidecars are in the key too
    (tmp_path / "pkg" / "sub" / "deeper").mkdir(parents=True)
    (tmp_path / "pkg" / "sub" / "deeper" / "new.py").write_text("z = 1\n")
    _, rep = run_build(*args)
    assert len(rep["executed"]) == 2 and set(rep["why"].values()) == {"changed: package"}
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "jade.json").write_text('{"sha256": "aa"}')
    _, rep = run_build(*args)
    assert set(rep["why"].values()) == {"changed: data"}
    # and the lab's scene files and recipes: only the render chapters' kernels read a scene
    for sub in ("scenes", "materials"):
        (tmp_path / "data-synth" / sub).mkdir(parents=True, exist_ok=True)
        (tmp_path / "data-synth" / sub / "x.toml").write_text('name = "x"\n')
        _, rep = run_build(*args)
        assert set(rep["why"].values()) == {"changed: lab"}, (sub, rep["why"])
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
    # by default the sidecars only: a result another chapter writes into the result cache
    # (models/*.json, keyed by code and data itself) re-ran every chapter after it
    import nbformat

    default = b.data_patterns(nbformat.v4.new_notebook())
    d1 = b.data_hash(data, default)
    (data / "models").mkdir()
    (data / "models" / "fit7-0123.json").write_text("{}")
    assert b.data_hash(data, default) == d1


def test_package_hash_sees_every_subpackage_of_gensss(tmp_path):
    """An edit in any sub-package of the real gensss changes the key of every chapter."""
    pkg = shutil.copytree(build_mod.package_dir(), tmp_path / "gensss",
                          ignore=shutil.ignore_patterns("__pycache__"))
    subs = sorted({p.parent for p in pkg.rglob("*.py")})  # namespace packages too
    assert {"synth", "experiments", "baselines", "render"} <= {s.name for s in subs}
    seen = {build_mod.package_hash(pkg)}
    for sub in subs:
        module = sorted(sub.glob("*.py"))[-1]
        module.write_text(module.read_text() + "\n# edited\n")
        seen.add(build_mod.package_hash(pkg))
    assert len(seen) == len(subs) + 1


def _alive(pid: int) -> bool:
    status = Path(f"/proc/{pid}/status")
    return status.is_file() and "\tZ" not in status.read_text().split("State:")[1][:4]


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="reads kernel states from /proc")
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_signal_stops_build_cleanly(rebuilt, tmp_path, sig):
    """SIGTERM/SIGINT mid-chapter: the kernel ends, nothing partial stays, exit 128+signum."""
    tiny, pidfile = rebuilt, tmp_path / "kernel.pid"
    _notebook(tiny / "book" / "02-b.ipynb", [("md", "# Beta"), (
        "code", f"import os, pathlib, time\npathlib.Path({str(pidfile)!r}).write_text("
                "str(os.getpid()))\ntime.sleep(600)")])
    out = tmp_path / "out" / "_book"
    before = (out / "02-b.html").read_text()
    proc = subprocess.Popen([sys.executable, str(BUILD), "--no-progress", *_args(tiny, tmp_path)],
                            env=dict(os.environ, GENSSS_SCALE="smoke"), text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    t0 = time.monotonic()
    while not pidfile.is_file() or not pidfile.read_text():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() - t0 < 300, "the chapter never started"
        time.sleep(0.2)
    kernel = int(pidfile.read_text())
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + sig
    last = err.strip().splitlines()[-1]
    assert last.startswith(f"book build stopped by {sig.name}; not written:"), err
    assert "book/02-b.ipynb" in last and str(out) in last
    t0 = time.monotonic()
    while _alive(kernel) and time.monotonic() - t0 < 10:
        time.sleep(0.2)
    assert not _alive(kernel), "the kernel outlived the build"
    assert (out / "02-b.html").read_text() == before
    assert not [p.name for p in out.parent.iterdir() if p.name.startswith(".")]  # temp books
    assert not list((tmp_path / "cache").glob("*.tmp")) and not list(out.rglob("*.tmp"))
    manifest = json.loads((tmp_path / "cache" / "manifest.json").read_text())
    assert list(manifest["chapters"]) == ["book/01-a.ipynb"]  # 02-b is not cached


def _meet(mine: Path, other: Path) -> str:
    """Cell code: note ``mine`` (with the kernel's transport), then wait up to 120 s for
    ``other``: two chapters that meet were alive at the same time, however slowly each
    kernel started (fixed sleeps overlapped only while the kernels started alike)."""
    return ("import json, pathlib, time\nfrom ipykernel.connect import get_connection_info\n"
            f"pathlib.Path({str(mine)!r}).write_text("
            "json.loads(get_connection_info())['transport'])\nt0 = time.monotonic()\n"
            f"while not pathlib.Path({str(other)!r}).exists():\n"
            "    assert time.monotonic() - t0 < 120, 'no chapter ran beside this one'\n"
            "    time.sleep(0.05)\n")


def test_chapters_run_side_by_side_and_a_failure_ends_the_other(tiny, tmp_path):
    """--jobs 2: both chapters' kernels run at once (each waits for the other), the appendix
    says so; a failing chapter ends the one beside it and is reported as it is alone."""
    stamps = tmp_path / "stamps"
    stamps.mkdir()
    for name, other in (("01-a", "02-b"), ("02-b", "01-a")):  # 1 s together once both run
        _notebook(tiny / "book" / f"{name}.ipynb", [("md", f"# {name}"), (
            "code", _meet(stamps / name, stamps / other) + "time.sleep(1)")])
    _, rep = run_build(*_args(tiny, tmp_path), "--jobs", "2")
    assert rep["executed"] == ["book/01-a.ipynb", "book/02-b.ipynb"]  # chapter order
    # Over TCP a kernel binds ports that were picked and released before it started, so two
    # kernels started at once (here, or in another test worker) could take the same port.
    assert [(stamps / n).read_text() for n in ("01-a", "02-b")] == ["ipc", "ipc"]
    manifest = json.loads((tmp_path / "cache" / "manifest.json").read_text())
    assert {e["jobs"] for e in manifest["chapters"].values()} == {2}
    page = (tmp_path / "out" / "_book" / "reproduce.html").read_text()
    assert re.search(r"<td>01-a</td>\s*<td[^>]*>[\d.]+</td>\s*<td[^>]*>2</td>", page)
    wall = manifest["wall"]
    seconds = [e["seconds"] for e in manifest["chapters"].values()]
    assert wall["jobs"] == 2 and wall["chapters"] == 2
    assert max(seconds) <= wall["seconds"] < sum(seconds)  # side by side, not one after another
    assert f"ran 2 of them in <strong>{wall['seconds']:.1f} s</strong>" in page
    pidfile, started = tmp_path / "a.pid", tmp_path / "b.started"
    _notebook(tiny / "book" / "01-a.ipynb", [("md", "# a"), (
        "code", f"import os, pathlib, time\npathlib.Path({str(pidfile)!r}).write_text("
                "str(os.getpid()))\ntime.sleep(600)")])
    _notebook(tiny / "book" / "02-b.ipynb", [("md", "# b"), (  # raises once a is running
        "code", _meet(started, pidfile) + "raise ValueError('b exploded')")])
    proc, _ = run_build(*_args(tiny, tmp_path), "--jobs", "2", check=False)
    assert proc.returncode == 1 and "chapter book/02-b.ipynb raised" in proc.stderr, proc.stderr
    t0 = time.monotonic()
    while _alive(int(pidfile.read_text())) and time.monotonic() - t0 < 10:
        time.sleep(0.2)
    assert not _alive(int(pidfile.read_text())), "the other chapter's kernel outlived the build"
    proc, _ = run_build(*_args(tiny, tmp_path), "--jobs", "0", check=False)
    assert proc.returncode == 2 and "--jobs 0" in proc.stderr


def test_a_chapter_marked_alone_runs_with_no_other_beside_it(tiny, tmp_path):
    """A chapter that times its work ({"gensss": {"alone": true}}, chapters 12-14, whose
    render timings moved by ±0.15 s with another chapter on the second core) waits for the
    chapters before it, runs by itself with every core (no OMP_NUM_THREADS share), and the
    chapters after it run side by side again."""
    stamps = tmp_path / "stamps"
    stamps.mkdir()
    cfg = yaml.safe_load((tiny / "_quarto.yml").read_text())
    cfg["book"]["chapters"] = ["index.qmd"] + [f"book/0{i}-{n}.ipynb" for i, n in
                                              enumerate("abcd", 1)]
    (tiny / "_quarto.yml").write_text(yaml.safe_dump(cfg))

    def cell(name, extra=""):
        return ("import json, os, pathlib, time\nbegun = time.time()\n" + extra
                + "time.sleep(1)\n"
                f"pathlib.Path({str(stamps / name)!r}).write_text(json.dumps("
                "[begun, time.time(), os.environ.get('OMP_NUM_THREADS')]))")

    for i, name in enumerate("abcd", 1):
        path = tiny / "book" / f"0{i}-{name}.ipynb"
        meet = _meet(stamps / f"{name}.up", stamps / f"{'dc'['cd'.index(name)]}.up") \
            if name in "cd" else ""
        _notebook(path, [("md", f"# {name}"), ("code", cell(name, meet))])
        if name == "b":
            nb = nbformat.read(path, as_version=4)
            nb.metadata["gensss"] = {"alone": True}
            nbformat.write(nb, path)
    run_build(*_args(tiny, tmp_path), "--jobs", "2")
    t = {n: json.loads((stamps / n).read_text()) for n in "abcd"}
    for other in "acd":      # b's interval shares no moment with any other chapter's
        assert t["b"][1] <= t[other][0] or t[other][1] <= t["b"][0], t
    own = os.environ.get("OMP_NUM_THREADS")                       # a user's own setting stays
    assert t["b"][2] == own                                        # every core: no share
    assert t["c"][2] == (own or str(max(1, (os.cpu_count() or 1) // 2)))
    # and the appendix says so: b ran by itself ("At once" read 2, as the others')
    manifest = json.loads((tmp_path / "cache" / "manifest.json").read_text())
    assert manifest["chapters"]["book/02-b.ipynb"]["jobs"] == 1
    assert manifest["chapters"]["book/03-c.ipynb"]["jobs"] == 2


def test_kernel_that_cannot_start_is_reported_without_exit_noise(rebuilt, tmp_path):
    """A kernel that dies at start: the chapter is named with nbclient's reason, and no
    traceback of nbclient's exit hook follows the report (it ran on a cleaned-up client)."""
    spec = tmp_path / "jupyter" / "kernels" / build_mod.KERNEL
    spec.mkdir(parents=True)
    (spec / "kernel.json").write_text(json.dumps({
        "argv": [sys.executable, "-c", "import sys; sys.exit('no kernel here')",
                 "-f", "{connection_file}"], "display_name": "broken", "language": "python"}))
    (rebuilt / "book" / "02-b.ipynb").write_text(
        (rebuilt / "book" / "02-b.ipynb").read_text().replace("Beta", "Beta, edited"))
    proc, _ = run_build(*_args(rebuilt, tmp_path), check=False,
                        env={"JUPYTER_PATH": str(tmp_path / "jupyter")})
    assert proc.returncode == 1, proc.stderr
    assert "chapter book/02-b.ipynb: could not execute: RuntimeError" in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr, proc.stderr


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


def _strip(*args):
    """``make strip`` / ``make lint``'s notebook check: nbstripout with the Makefile's options."""
    make = (ROOT / "Makefile").read_text()
    opts = re.search(r"^STRIP := \$\(BIN\)/nbstripout (.*)$", make, re.M).group(1)
    return subprocess.run([str(Path(sys.executable).parent / "nbstripout"),
                           *shlex.split(opts), *map(str, args)], capture_output=True, text=True)


def test_strip_and_verify_stripped(rebuilt, tmp_path):
    tiny = rebuilt
    executed = nbformat.read(tmp_path / "cache" / "01-a.ipynb", as_version=4)
    nbformat.write(executed, tiny / "book" / "01-a.ipynb")
    assert _strip("--verify", tiny / "book" / "01-a.ipynb").returncode == 1
    assert _strip(tiny / "book" / "01-a.ipynb").returncode == 0
    assert _strip("--verify", tiny / "book" / "01-a.ipynb").returncode == 0
    nb = nbformat.read(tiny / "book" / "01-a.ipynb", as_version=4)
    assert not any(c.get("outputs") or c.get("execution_count") for c in nb.cells)
    assert [c.id for c in nb.cells] == [c.id for c in executed.cells]  # ids kept


def test_cell_options_parser():
    opts, src = build_mod.split_options('#| label: fig-x\n#| fig-cap: "a: b"\n#|echo: false\nx=1')
    assert opts == {"label": "fig-x", "fig-cap": "a: b", "echo": False} and src == "x=1"
    assert build_mod.split_options("x = 1  #| not an option") == ({}, "x = 1  #| not an option")


def test_scales_match_package():
    from gensss.scale import SCALES

    assert build_mod.SCALES == SCALES


# --------------------------------------------------------------------------- the real book


def test_no_notebook_in_book_holds_outputs():
    proc = _strip("--verify", *sorted((ROOT / "book").glob("*.ipynb")))
    assert proc.returncode == 0, f"strip them with `make strip`: {proc.stdout}{proc.stderr}"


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


def test_quarto_yml_chapters_are_the_notebooks_and_refs_have_labels():
    """Read as Quarto reads it (no builder): chapters = index + every notebook in book/."""
    cfg = yaml.safe_load((ROOT / "_quarto.yml").read_text())
    chapters = cfg["book"]["chapters"] + cfg["book"].get("appendices", [])
    assert chapters == ["index.qmd"] + sorted(
        f"book/{p.name}" for p in (ROOT / "book").glob("*.ipynb"))
    assert cfg["format"]["html"]["code-fold"] is True
    assert cfg["project"]["execute-dir"] == "file"  # the kernel's cwd is book/, as in the build
    labels, texts = set(), [(ROOT / "book" / "index.md").read_text()]
    for path in sorted((ROOT / "book").glob("*.ipynb")):
        for cell in nbformat.read(path, as_version=4).cells:
            if cell.cell_type == "code":
                opts, _ = build_mod.split_options(cell.source)
                if "label" in opts:
                    assert opts["label"] not in labels, f"{path.name}: label used twice"
                    labels.add(opts["label"])
                texts += [str(opts.get("fig-cap", "")), str(opts.get("tbl-cap", ""))]
            else:
                texts.append(cell.source)
                labels |= set(re.findall(r"\{#(sec-[\w-]+)", cell.source))
    xref = re.compile(r"(?<![\w@])@((?:fig|tbl|sec)-[\w-]*\w)", re.IGNORECASE)  # @Fig-x too
    refs = {m.group(1)[0].lower() + m.group(1)[1:] for t in texts for m in xref.finditer(t)}
    assert refs, "the notebooks cross-reference no figure or table: the regex is wrong"
    assert refs <= labels, f"references without a label: {sorted(refs - labels)}"


def test_browser_check_finds_each_problem(tmp_path):
    chromium = chromium_or_skip()
    site = tmp_path / "site"
    site.mkdir()
    (site / "other.html").write_text('<html><body><main><p id="ok">fine</p></main></body></html>')
    (site / "index.html").write_text(
        "<html><head><style>main { width: 600px; padding: 10px }</style></head><body><main>"
        "<p>Raw maths $x^2$.</p><p>Area A_{x - d}.</p><p>Root \\sqrt 2.</p>"
        "<code>a_{i}</code><img src='missing.png'><p>See ?@fig-lost and @tbl-raw.</p>"
        "<a href='other.html#nope'>a</a><a href='gone.html'>b</a><a href='other.html#ok'>c</a>"
        "<div style='width: 900px'>wide block</div>"
        "<div style='overflow-x: auto'><div style='width: 900px'>scrolls</div></div>"
        "<div style='overflow-x: auto'><table style='width: 900px'><tr><td>words that could "
        "wrap</td><td class='num'>1</td><td>text</td></tr></table></div>"
        "<div style='overflow-x: auto'><table style='width: 900px'><tr><td>figures</td>"
        "<td class='num'>1</td><td class='num'>2</td></tr></table></div>"
        "<script>console.error('boom')</script><script src='https://cdn.example/x.js'></script>"
        "</main></body></html>")
    problems, n = check_mod.check_site(site, chromium)
    text = "\n".join(problems)
    shots = sorted((site / "_check").glob("*.png"))
    assert [p.name for p in shots] == ["index.html.png", "other.html.png"]
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in shots)
    assert n == 2 and all(p.startswith("index.html: ") for p in problems), text
    for expected in ("requests https://cdn.example/x.js", "console error: boom",
                     "image does not load: missing.png", "unresolved cross-reference ?@fig-lost",
                     "unresolved cross-reference @tbl-raw",
                     "maths left untypeset: '$x^2$'", "wider than its column: <div",
                     "a table of text wider than its column (let its cells wrap): 299 px past the "
                     "column: words that could wrap1text",
                     "maths written as plain text (no $...$): 'A_{x - d}'",
                     "maths written as plain text (no $...$): '\\\\sqrt'",
                     "other.html#nope (no id 'nope' there)", "gone.html (no file"):
        assert expected in text, f"{expected!r} not reported:\n{text}"
    assert "scrolls" not in text and "#ok" not in text and "a_{i}" not in text  # code is code
    assert "figures" not in text  # a table of numbers may scroll


def test_make_lab_runs_chapters_as_the_build_does():
    """make lab: the lab extra, the notebooks' folder as root, the same kernel and scale."""
    dry = subprocess.run(["make", "-n", "-B", "lab", "SCALE=smoke"], cwd=ROOT, capture_output=True,
                         text=True, check=True).stdout
    assert "pip install --quiet -e '.[lab]'" in dry
    launch = next(line for line in dry.splitlines() if "jupyter lab" in line)
    for part in ("GENSSS_SCALE=smoke", f"PYTHONPATH={ROOT}", "--ServerApp.root_dir=book",
                 "MPLBACKEND=module://matplotlib_inline.backend_inline"):
        assert part in launch, launch
    book_line = next(line for line in subprocess.run(
        ["make", "-n", "-B", "book", "SCALE=smoke"], cwd=ROOT, capture_output=True, text=True,
        check=True).stdout.splitlines() if "book/build.py" in line)
    assert "GENSSS_SCALE=smoke" in book_line and f"PYTHONPATH={ROOT}" in book_line
    tomllib = pytest.importorskip("tomllib")
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"][
        "optional-dependencies"]
    assert any(r.startswith("jupyterlab") for r in extras["lab"])
    # progress bars (gs.fit, the material builds) as widgets in Lab, not tqdm's warning
    assert any(r.startswith("ipywidgets") for r in extras["lab"])
    assert not any(r.startswith("jupyterlab") for r in extras["book"] + extras["test"])
    # Lab and the build start the kernel "python3" from the same spec: this environment's
    from jupyter_client.kernelspec import KernelSpecManager

    argv = KernelSpecManager().get_kernel_spec(build_mod.KERNEL).argv
    exe = Path(shutil.which(argv[0]) or argv[0])
    assert exe.parent.parent.resolve() == Path(sys.prefix).resolve(), argv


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
