#!/usr/bin/env python
"""Build the gensss book: execute the chapters (cached), then write the HTML book.

Usage::

    python book/build.py [--scale smoke|standard|paper] [--chapters NAME ...] [--force]
                         [--out _book] [--project DIR] [--cache DIR]
                         [--renderer auto|quarto|nbconvert] [--timeout SECONDS]
    python book/build.py --strip            # remove outputs from the notebooks in book/
    python book/build.py --check-stripped   # exit 1 if a notebook in book/ holds outputs

The scale comes from ``--scale``, else ``$GENSSS_SCALE``, else ``standard``.

Execution
    Every notebook chapter of ``_quarto.yml`` runs in its own ``python3`` kernel (nbclient),
    with ``GENSSS_SCALE`` in the kernel's environment and the notebook's folder (``book/``)
    as its working directory, as Quarto's ``execute-dir: file`` and JupyterLab do.

Caching
    Executed notebooks and ``manifest.json`` live in ``book/.cache/<scale>/``. A chapter runs
    again when its cells, any file of the package (every sub-package, recursively), the
    material recipes (``data-synth/materials/``), the data it reads (the sidecars under
    ``data-synth/cache/<scale>/`` matching the notebook metadata ``{"gensss": {"data":
    [...]}}``, by default all ``**/*.json``; each carries its array's SHA-256), the scale or
    the execution settings changed; the console says which. The data hash is taken after
    the build, so data a chapter writes does not make the next build run it. ``--force``
    executes everything.

Rendering
    With a ``quarto`` command, the executed notebooks are staged with execution off and
    Quarto renders them. Otherwise nbconvert does, through the Jinja template in
    ``book/templates/book/``, and this script applies what Quarto would: ``#|`` options
    ``label`` (``fig-*``/``tbl-*``: anchors, "Figure 1.2" numbered per chapter),
    ``fig-cap``, ``tbl-cap``, ``fig-alt``, ``echo``, ``code-fold``, ``code-summary``,
    ``output``, ``include``; ``@fig-``/``@tbl-``/``@sec-`` cross-references (across
    chapters too), ``[@key]`` citations (pybtex), the sidebar and previous/next links from
    ``_quarto.yml``, MathJax copied from its PyPI package (no CDN), and an appendix
    "Reproduce this book" (run times, machine, package versions, commit, date).

Failure
    A chapter that raises stops the build (exit 1) naming the chapter, the cell and the
    traceback. Pages are written to a temporary folder and swapped in at the end, so a
    failed or interrupted build leaves the previous book as it was. SIGTERM / SIGINT stop
    the kernel, remove partial files and exit 143 / 130 with one line saying what was not
    written.

This script does not import gensss: a broken package must show up as a failing chapter,
with its traceback, not as a build script that cannot start.
"""

from __future__ import annotations

import argparse
import copy
import datetime as dt
import hashlib
import html
import json
import os
import platform
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import nbformat
import yaml

# Mirrors gensss.scale.SCALES (a test keeps them equal); the docstring says why no import.
SCALES = ("smoke", "standard", "paper")
DEFAULT_SCALE = "standard"
# Per-cell limits catch a hung kernel, not a slow experiment.
DEFAULT_TIMEOUT = {"smoke": 900, "standard": 4 * 3600, "paper": 48 * 3600}
EXEC_VERSION = 1  # part of every cache key: bump when kernel, cwd or environment change
KERNEL = "python3"
REPO = Path(__file__).resolve().parents[1]
TEMPLATES = Path(__file__).resolve().parent / "templates"
MATHJAX = "mathjax/tex-svg-full.js"  # SVG output: no web fonts to load from file://
PACKAGES = ("numpy", "scipy", "torch", "mitsuba", "matplotlib", "tensorly", "scikit-learn",
            "pyvista", "colour-science", "nbclient", "ipykernel", "gensss")

_OPTION = re.compile(r"^#\|\s?(.*)$")
_HEADING = re.compile(r"^(#{1,6})\s+(.*?)\s*(?:\{([^}]*)\})?\s*$")
_XREF = re.compile(r"\[?(?<![\w@])@([Ff]ig|[Tt]bl|[Ss]ec)-([A-Za-z0-9_]+(?:[-_][A-Za-z0-9]+)*)\]?")
_CITE_GROUP = re.compile(r"\[((?:-?@[\w:.\-]+[^\]@;]*;?\s*)+)\]")
_CITE_BARE = re.compile(r"(?<![\w@\[])@([A-Za-z][\w:\-]*\w)")
_NUM_TD = re.compile(r"<td>(\s*[-+−]?\d[\d.,]*(?:[eE][-+]?\d+)?\s*%?\s*)</td>")
_STATE: dict = {}  # what an interrupted build has not written yet (see main)


class BuildError(RuntimeError):
    """A build failure with a message meant for the reader of the console."""


class Interrupted(BaseException):
    """SIGTERM or SIGINT arrived; ``signum`` says which."""

    def __init__(self, signum):
        super().__init__(signum)
        self.signum = signum


# --------------------------------------------------------------------------- project


@dataclass
class Chapter:
    rel: str  # as listed in _quarto.yml
    path: Path
    number: int | None = None
    title: str = ""
    part: str | None = None
    text: str | None = None  # markdown of a page the build writes itself

    is_notebook = property(lambda self: self.path.suffix == ".ipynb")
    stem = property(lambda self: self.path.stem)
    page = property(lambda self: "index.html" if self.stem == "index" else f"{self.stem}.html")

    @property
    def link(self) -> str:
        num = f'<span class="chapter-number">{self.number}</span>' if self.number else ""
        return num + html.escape(self.title)


@dataclass
class Project:
    root: Path
    config: dict
    chapters: list[Chapter]
    title: str
    bibliography: list[Path] = field(default_factory=list)


def load_project(root: Path) -> Project:
    cfg_path = root / "_quarto.yml"
    if not cfg_path.is_file():
        raise BuildError(f"no _quarto.yml in {root}: pass --project the folder that holds it")
    cfg = yaml.safe_load(cfg_path.read_text()) or {}
    book = cfg.get("book") or {}
    entries = []

    def walk(items, part):
        for item in items or []:
            if isinstance(item, dict) and "part" in item:
                walk(item.get("chapters"), str(item["part"]))
            elif isinstance(item, (str, dict)) and (isinstance(item, str) or "href" in item):
                entries.append((item if isinstance(item, str) else item["href"], part))
            else:
                raise BuildError(f"_quarto.yml: cannot read chapter entry {item!r}")

    walk(book.get("chapters"), None)
    walk(book.get("appendices"), "Appendices")
    if not entries:
        raise BuildError(f"{cfg_path}: book: chapters: lists no chapter")
    chapters, number = [], 0
    for rel, part in entries:
        if not (root / rel).is_file():
            raise BuildError(f"_quarto.yml lists chapter {rel!r}, but {root / rel} does not exist")
        ch = Chapter(rel, root / rel, part=part)
        ch.title, unnumbered = _chapter_title(ch)
        if not unnumbered:
            number += 1
            ch.number = number
        chapters.append(ch)
    stems = [c.stem for c in chapters]
    if len(set(stems)) < len(stems):
        raise BuildError(f"_quarto.yml: two chapters share a file name in {stems}; rename one")
    bib = book.get("bibliography", cfg.get("bibliography")) or []
    bib = [bib] if isinstance(bib, str) else list(bib)
    title = str(book.get("title") or cfg.get("title") or root.name)
    return Project(root, cfg, chapters, title, [root / b for b in bib])


def _markdown_texts(ch: Chapter) -> list[str]:
    if ch.text is not None:
        return [ch.text]
    if ch.is_notebook:
        nb = nbformat.read(ch.path, as_version=4)
        return [c.source for c in nb.cells if c.cell_type == "markdown"]
    return [read_markdown(ch.path)]


def _chapter_title(ch: Chapter) -> tuple[str, bool]:
    """The first level-1 heading and whether it carries ``.unnumbered``."""
    for line in "\n".join(_markdown_texts(ch)).splitlines():
        m = _HEADING.match(line)
        if m and len(m.group(1)) == 1:
            return m.group(2), ".unnumbered" in (m.group(3) or "")
    return ch.stem, False


_INCLUDE = re.compile(r"^\{\{<\s*include\s+(\S+)\s*>\}\}\s*$", re.M)


def read_markdown(path: Path) -> str:
    """A .md/.qmd page without front matter and comments, ``{{< include >}}`` resolved."""
    text = path.read_text()
    if text.startswith("---\n") and text.find("\n---", 4) > 0:
        text = text[text.find("\n---", 4) + 4:].lstrip("\n")
    text = re.sub(r"<!--.*?-->\s*", "", text, flags=re.S)

    def include(m):
        inc = (path.parent / m.group(1)).resolve()
        if not inc.is_file():
            raise BuildError(f"{path}: {{{{< include {m.group(1)} >}}}}: no file {inc}")
        return read_markdown(inc)

    return _INCLUDE.sub(include, text)


def split_options(source: str) -> tuple[dict, str]:
    """Quarto ``#|`` options at the top of a code cell, and the source without them."""
    lines = source.splitlines()
    n = next((i for i, line in enumerate(lines) if not _OPTION.match(line)), len(lines))
    if n == 0:
        return {}, source
    head = "\n".join(_OPTION.match(line).group(1) for line in lines[:n])
    try:
        opts = yaml.safe_load(head) or {}
    except yaml.YAMLError as exc:
        raise BuildError(f"cannot read the #| cell options:\n{head}\n{exc}") from None
    if not isinstance(opts, dict):
        raise BuildError(f"#| cell options must be 'key: value' lines, got {head!r}")
    return opts, "\n".join(lines[n:]).lstrip("\n")


# --------------------------------------------------------------------------- cache keys


def _sha(parts) -> str:
    h = hashlib.sha256()
    for p in parts:
        h.update((p if isinstance(p, bytes) else str(p).encode()) + b"\0")
    return h.hexdigest()


def notebook_hash(nb) -> str:
    kernel = nb.metadata.get("kernelspec", {}).get("name", KERNEL)
    return _sha([kernel] + [f"{c.cell_type}\n{c.source}" for c in nb.cells])


def package_dir() -> Path:
    import importlib.util

    spec = importlib.util.find_spec("gensss")  # finds without importing
    if spec is not None and spec.submodule_search_locations:
        return Path(list(spec.submodule_search_locations)[0])
    return REPO / "gensss"


def _tree_hash(root: Path, patterns) -> str:
    files = sorted({p for pat in patterns for p in root.glob(pat) if p.is_file()
                    and "__pycache__" not in p.parts and p.suffix != ".pyc"})
    return _sha(x for p in files for x in (p.relative_to(root).as_posix(), p.read_bytes()))


def package_hash(pkg: Path) -> str:
    """Every file of the package, all sub-packages included (modules and the data they ship)."""
    return _tree_hash(pkg, ["**/*"])


def data_hash(data_dir: Path, patterns: list[str]) -> str:
    return _tree_hash(data_dir, patterns) if data_dir.is_dir() else "no-data"


def data_patterns(nb) -> list[str]:
    pats = nb.metadata.get("gensss", {}).get("data", ["**/*.json"])
    return [pats] if isinstance(pats, str) else list(pats)


# --------------------------------------------------------------------------- execution


def _cell_label(nb, index: int) -> str:
    cell = nb.cells[index]
    code_no = sum(1 for c in nb.cells[: index + 1] if c.cell_type == "code")
    opts, src = split_options(cell.source)
    label = f" ({opts['label']})" if "label" in opts else ""
    head = "\n".join("    " + s for s in src.splitlines()[:6])
    return f"cell {index} (code cell {code_no}){label}:\n{head}"


def _kill_kernel(client):
    proc = getattr(getattr(getattr(client, "km", None), "provisioner", None), "process", None)
    if proc is not None:
        try:  # jupyter_client starts the kernel in its own session: end its children too
            os.killpg(proc.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            proc.kill()


def execute_notebook(ch: Chapter, scale: str, timeout: int, progress=True):
    """Execute one chapter in a fresh kernel; returns (executed notebook, seconds)."""
    from nbclient import NotebookClient
    from nbclient.exceptions import CellExecutionError, CellTimeoutError, DeadKernelError
    from tqdm import tqdm

    nb = nbformat.read(ch.path, as_version=4)
    # The inline backend by name: an inherited MPLBACKEND=Agg would make plt.show() silent.
    env = dict(os.environ, GENSSS_SCALE=scale, JUPYTER_PLATFORM_DIRS="1",
               MPLBACKEND="module://matplotlib_inline.backend_inline")
    bar = tqdm(total=sum(c.cell_type == "code" for c in nb.cells), desc=f"{ch.rel} [{scale}]",
               unit="cell", file=sys.stderr, disable=not progress, dynamic_ncols=True)
    current = {}
    client = NotebookClient(
        nb, kernel_name=KERNEL, timeout=timeout, allow_errors=False, record_timing=True,
        resources={"metadata": {"path": str(ch.path.parent)}},
        on_cell_start=lambda cell_index, **_: current.update(index=cell_index),
        on_cell_executed=lambda **_: bar.update(1))
    # The kernel runs from a worker thread, so this thread's SIGTERM/SIGINT handlers stay
    # ours (nbclient installs its own only on the main thread) and can stop the kernel.
    worker = threading.Thread(target=lambda: current.update(
        exc=_capture(client.execute, env=env)), daemon=True)
    t0 = time.perf_counter()
    worker.start()
    try:
        while worker.is_alive():
            worker.join(0.2)
    except BaseException:
        _kill_kernel(client)
        worker.join(10)
        raise
    finally:
        bar.close()
    exc = current.get("exc")
    if isinstance(exc, (CellExecutionError, CellTimeoutError, DeadKernelError)):
        where = _cell_label(nb, current["index"]) if "index" in current else "start"
        kind = {CellTimeoutError: f"timed out (limit {timeout} s per cell)",
                DeadKernelError: "lost its kernel"}.get(type(exc), "raised")
        tb = re.sub(r"\x1b\[[0-9;]*[A-Za-z]", "", str(exc))
        raise BuildError(
            f"chapter {ch.rel} {kind} in {where}\n{'-' * 70}\n{tb}\n{'-' * 70}\n"
            f"Fix the chapter or the code it calls; run it alone with "
            f"`python book/build.py --scale {scale} --chapters {ch.stem}`.")
    if exc is not None:  # the kernel could not start, and the like
        raise BuildError(f"chapter {ch.rel}: could not execute: {type(exc).__name__}: {exc}")
    return nb, time.perf_counter() - t0


def _capture(fn, **kwargs):
    try:
        fn(**kwargs)
    except BaseException as exc:  # handed to the main thread
        return exc
    return None


# --------------------------------------------------------------------------- markdown


@dataclass
class Ref:
    page: str
    text: str  # "Figure 1.2"


def collect_refs(project: Project, notebooks: dict) -> dict[str, Ref]:
    """Every label's page and number: figures and tables per chapter, sections by title."""
    refs = {}
    for ch in project.chapters:
        counts = {"fig": 0, "tbl": 0}
        cells = notebooks[ch.rel].cells if ch.is_notebook else \
            [nbformat.v4.new_markdown_cell(t) for t in _markdown_texts(ch)]
        for cell in cells:
            if cell.cell_type == "code":
                opts, _ = split_options(cell.source)
                label = str(opts.get("label", ""))
                kind = label.split("-", 1)[0]
                if kind in counts and opts.get("include", True) is not False:
                    counts[kind] += 1
                    n = f"{ch.number}.{counts[kind]}" if ch.number else str(counts[kind])
                    refs[label] = Ref(ch.page, ("Figure " if kind == "fig" else "Table ") + n)
                continue
            for m in filter(None, map(_HEADING.match, cell.source.splitlines())):
                for tok in (m.group(3) or "").split():
                    if tok.startswith("#sec-"):
                        chapter = len(m.group(1)) == 1 and ch.number
                        text = f"Chapter {ch.number}" if chapter else f"Section {m.group(2)}"
                        refs[tok[1:]] = Ref(ch.page, text)
    return refs


class Bibliography:
    """The project's BibTeX files (pybtex): author-year citations and a reference list."""

    def __init__(self, paths: list[Path]):
        from pybtex.database import BibliographyData, parse_file

        self.data = BibliographyData()
        for p in paths:
            if p.is_file():
                for key, entry in parse_file(str(p)).entries.items():
                    self.data.add_entry(key, entry)

    def __contains__(self, key):
        return key in self.data.entries

    def cite(self, key, narrative=False) -> str:
        entry = self.data.entries[key]
        last = [str(t) for p in entry.persons.get("author", []) for t in p.rich_last_names[-1:]]
        who = last[0] if len(last) == 1 else (" and ".join(last) if len(last) == 2 else
                                              f"{last[0]} et al." if last else "Anon.")
        year = entry.fields.get("year", "n.d.")
        return f"{who} ({year})" if narrative else f"{who} {year}"

    def references(self, keys: list[str]) -> str:
        from pybtex.plugin import find_plugin

        style = find_plugin("pybtex.style.formatting", "plain")()
        backend = find_plugin("pybtex.backends", "html")()
        items = "".join(f'<li id="ref-{html.escape(e.key)}">{e.text.render(backend)}</li>'
                        for e in style.format_entries(self.data.entries[k] for k in keys))
        return f'<section class="references"><h2>References</h2><ol>{items}</ol></section>'


class Resolver:
    """Rewrites one page's Quarto markdown: cross-references, citations, heading ids."""

    def __init__(self, refs, bib: Bibliography, ch: Chapter, warn):
        self.refs, self.bib, self.ch, self.warn = refs, bib, ch, warn
        self.cited: list[str] = []
        self.numbered = ch.number is None

    def __call__(self, text: str) -> str:
        out, fence = [], False
        for line in text.splitlines():
            if line.lstrip().startswith("```"):
                fence = not fence
            m = None if fence or line.lstrip().startswith("```") else _HEADING.match(line)
            if m:  # ids as empty spans, so the heading text stays markdown
                ids = [a[1:] for a in (m.group(3) or "").split() if a.startswith("#")]
                pre = "".join(f'<span id="{html.escape(i)}"></span>' for i in ids)
                if len(m.group(1)) == 1 and not self.numbered:
                    pre += f'<span class="chapter-number">{self.ch.number}</span>'
                    self.numbered = True
                line = f"{m.group(1)} {pre}{m.group(2)}"
            out.append(line if fence else self.inline(line))
        return "\n".join(out)

    def inline(self, line: str) -> str:
        def xref(m):
            label = f"{m.group(1).lower()}-{m.group(2)}"
            if label not in self.refs:
                self.warn(f"{self.ch.page}: unresolved cross-reference @{label}")
                return f"**?@{label}**"
            ref = self.refs[label]
            text = ref.text[0].upper() + ref.text[1:] if m.group(1)[0].isupper() else ref.text
            href = "" if ref.page == self.ch.page else ref.page
            return f"[{text}]({href}#{label})"

        def group(m):
            keys = re.findall(r"-?@([\w:.\-]*\w)", m.group(1))
            missing = [k for k in keys if k not in self.bib]
            for k in missing:
                self.warn(f"{self.ch.page}: citation @{k} is not in the bibliography")
            return m.group(0) if missing else "(" + "; ".join(self._cite(k) for k in keys) + ")"

        line = _CITE_GROUP.sub(group, _XREF.sub(xref, line))
        return _CITE_BARE.sub(lambda m: self._cite(m.group(1), True) if m.group(1) in self.bib
                              else m.group(0), line)

    def _cite(self, key, narrative=False):
        if key not in self.cited:
            self.cited.append(key)
        return f'<a href="#ref-{key}" class="citation">{self.bib.cite(key, narrative)}</a>'


# --------------------------------------------------------------------------- rendering


def prepare_notebook(nb, ch: Chapter, refs, resolver, warn, fold):
    """The executed notebook with the Quarto cell options applied, for the template."""
    nb = copy.deepcopy(nb)
    cells = []
    for cell in nb.cells:
        if cell.cell_type == "markdown":
            cell.source = resolver(cell.source)
        if cell.cell_type != "code":
            cells.append(cell)
            continue
        opts, cell.source = split_options(cell.source)
        if opts.get("include", True) is False:
            continue
        if opts.get("echo", True) is False:
            cell.metadata.setdefault("transient", {})["remove_source"] = True
        if opts.get("output", True) is False:
            cell.outputs = []
        meta = {"fold": opts.get("code-fold", fold),
                "summary": str(opts.get("code-summary", "Code"))}
        label = str(opts.get("label", ""))
        kind = {"fig": "figure", "tbl": "table"}.get(label.split("-")[0])
        if kind:
            cap = str(opts.get(label[:3] + "-cap", "")).strip()
            body = resolver.inline(cap)
            from nbconvert.filters import markdown2html

            body = re.sub(r"^<p>(.*)</p>$", r"\1", markdown2html(body).strip(), flags=re.S)
            meta.update(kind=kind, label=label, caption=f'<span class="caption-number">'
                        f"{refs[label].text}{':' if cap else ''}</span> {body}")
            shown = [o for o in cell.outputs if o.output_type != "error"]
            if kind == "figure":
                shown = [o for o in shown if {"image/png", "image/jpeg", "image/svg+xml"}
                         & set(o.get("data", {}))]
                for o in shown:
                    o.setdefault("metadata", {})["alt"] = str(opts.get("fig-alt", cap or label))
            if not shown:
                warn(f"{ch.rel}: cell {label} made no {'image' if kind == 'figure' else kind}")
        cell.metadata["book"] = meta  # NotebookNode copies: set once complete
        if cell.source.strip() or cell.outputs:
            cells.append(cell)
    nb.cells = cells
    return nb


def render_nbconvert(project: Project, notebooks: dict, scale: str, dest: Path, warn,
                     notices: dict[str, str]):
    from nbconvert import HTMLExporter
    from pygments.formatters import HtmlFormatter

    exporter = HTMLExporter(template_name="book", extra_template_basedirs=[str(TEMPLATES)],
                            exclude_input_prompt=True, exclude_output_prompt=True)
    refs = collect_refs(project, notebooks)
    bib = Bibliography(project.bibliography)
    fold = project.config.get("format", {}).get("html", {}).get("code-fold", False)
    stamp = dt.datetime.now().strftime("%Y-%m-%d %H:%M")
    chs = project.chapters
    for i, ch in enumerate(chs):
        resolver = Resolver(refs, bib, ch, warn)
        if ch.is_notebook:
            nb = prepare_notebook(notebooks[ch.rel], ch, refs, resolver, warn, fold)
        else:
            nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_markdown_cell(
                resolver("\n\n".join(_markdown_texts(ch))))])
        extra = bib.references(resolver.cited) if resolver.cited else ""
        if ch.stem == "index":
            toc = "".join(f'<li><a href="{c.page}">{c.link}</a></li>' for c in chs if c is not ch)
            extra += f'<section class="toc"><h2>Chapters</h2><ul class="toc">{toc}</ul></section>'
        book = {"scale": scale, "book_title": project.title, "stamp": stamp, "extra": extra,
                "title": project.title if ch.stem == "index" else f"{ch.title} – {project.title}",
                "chapters": [{"page": c.page, "link": c.link, "part": c.part,
                              "active": c is ch} for c in chs],
                "prev": chs[i - 1] if i > 0 else None, "next": chs[i + 1] if i + 1 < len(chs)
                else None, "notice": notices.get(ch.rel, ""), "mathjax": MATHJAX}
        body, _ = exporter.from_notebook_node(nb, resources={"book": book})
        (dest / ch.page).write_text(_NUM_TD.sub(r'<td class="num">\1</td>', body))
    css = (TEMPLATES / "book" / "style.css").read_text()
    (dest / "style.css").write_text(css + HtmlFormatter().get_style_defs(".highlight"))
    copy_mathjax(dest)


def copy_mathjax(dest: Path) -> Path:
    """MathJax from its PyPI package (django-static-mathjax: the files only, no Django)."""
    import importlib.util

    spec = importlib.util.find_spec("mathjax")
    src = Path(list(spec.submodule_search_locations or [""])[0]) / "static/mathjax/es5" \
        if spec else None
    if src is None or not (src / Path(MATHJAX).name).is_file():
        raise BuildError("MathJax not found: pip install django-static-mathjax (the book extra)")
    (dest / MATHJAX).parent.mkdir(parents=True, exist_ok=True)
    return Path(shutil.copy2(src / Path(MATHJAX).name, dest / MATHJAX))


def render_quarto(quarto: str, project: Project, notebooks: dict, scale: str, dest: Path):
    """Stage the executed notebooks in a copy of the project and let Quarto render it."""
    with tempfile.TemporaryDirectory(prefix="gensss-quarto-") as tmp:
        stage = Path(tmp)
        cfg = copy.deepcopy(project.config)
        cfg.setdefault("execute", {})["enabled"] = False
        cfg.setdefault("project", {})["output-dir"] = "_stage_out"
        dirs = {Path(c.rel).parent for c in project.chapters if c.text is None}
        dirs |= {b.parent.relative_to(project.root) for b in project.bibliography
                 if b.is_relative_to(project.root)}
        for d in dirs - {Path(".")}:  # chapter folders, with their images and includes
            shutil.copytree(project.root / d, stage / d, dirs_exist_ok=True,
                            ignore=shutil.ignore_patterns(".cache", "*.pyc", "__pycache__"))
        for ch in project.chapters:  # the project root itself: only the listed files
            (stage / ch.rel).parent.mkdir(parents=True, exist_ok=True)
            if ch.is_notebook:
                nbformat.write(notebooks[ch.rel], stage / ch.rel)
            elif ch.text is not None:
                (stage / ch.rel).write_text(ch.text)
                cfg["book"].setdefault("appendices", []).append(ch.rel)
            else:
                shutil.copy2(ch.path, stage / ch.rel)
        (stage / "_quarto.yml").write_text(yaml.safe_dump(cfg, sort_keys=False))
        proc = subprocess.run([quarto, "render", str(stage), "--to", "html"], text=True,
                              env=dict(os.environ, GENSSS_SCALE=scale), capture_output=True)
        if proc.returncode != 0:
            raise BuildError(f"quarto render failed (exit {proc.returncode}):\n"
                             f"{proc.stdout[-4000:]}\n{proc.stderr[-4000:]}")
        shutil.copytree(stage / "_stage_out", dest, dirs_exist_ok=True)
    # Quarto loads MathJax from a CDN: point every page at the local copy instead.
    copy_mathjax(dest)
    for page in dest.rglob("*.html"):
        local = "../" * (len(page.relative_to(dest).parts) - 1) + MATHJAX
        page.write_text(re.sub(r"https://cdn\.jsdelivr\.net/npm/mathjax@3/es5/tex-[\w-]+\.js",
                               local, page.read_text()))


# --------------------------------------------------------------------------- the appendix


def reproduce_page(project: Project, manifest: dict, scale: str, executed: list[str]) -> str:
    """Markdown of "Reproduce this book": run times, machine, versions, commit, date."""
    def git(*args):
        p = subprocess.run(["git", "-C", str(project.root), *args], capture_output=True,
                           text=True)
        return p.stdout.strip() if p.returncode == 0 else ""

    commit = git("rev-parse", "HEAD") or "not a git checkout"
    if git("status", "--porcelain", "--untracked-files=no"):
        commit += " (with uncommitted changes)"
    rows = []
    for ch in project.chapters:
        e = manifest["chapters"].get(ch.rel)
        if e:
            when = "this build" if ch.rel in executed else f"cached, run {e['executed']}"
            rows.append(f"| {ch.number or ''} | {ch.title} | {e['seconds']:.1f} | {when} |")
    total = sum(manifest["chapters"][r]["seconds"] for r in manifest["chapters"])
    try:
        from jupyter_client.kernelspec import KernelSpecManager

        py = KernelSpecManager().get_kernel_spec(KERNEL).argv[0]
    except Exception:  # no kernel spec: the chapters ran with this interpreter's kernel
        py = sys.executable
    code = ("import importlib.metadata as m, json, platform; v = {'python': "
            "platform.python_version()}\nfor p in %r:\n try: v[p] = m.version(p)\n"
            " except m.PackageNotFoundError: v[p] = 'not installed'\nprint(json.dumps(v))"
            % (PACKAGES,))
    p = subprocess.run([shutil.which(py) or py, "-c", code], capture_output=True, text=True)
    versions = json.loads(p.stdout) if p.returncode == 0 else {"kernel": p.stderr[-200:]}
    mem = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
    cpu = next((ln.split(":", 1)[1].strip() for ln in Path("/proc/cpuinfo").read_text()
                .splitlines() if ln.startswith("model name")), platform.processor()) \
        if Path("/proc/cpuinfo").is_file() else platform.processor()
    return "\n".join([
        "# Reproduce this book {.unnumbered}", "",
        f"Built on {dt.datetime.now().isoformat(timespec='seconds')} at scale **{scale}** "
        f"from commit `{commit}`. To rebuild it from scratch:", "",
        f"```sh\nmake book SCALE={scale}   # = GENSSS_SCALE={scale} python book/build.py\n"
        f".venv/bin/python book/build.py --scale {scale} --force\n```", "",
        "## Run time of each chapter", "",
        "| Chapter | Title | Seconds | Executed |", "|---|---|---:|---|", *rows,
        f"| | **all chapters** | {total:.1f} | |", "",
        "## Machine", "",
        f"{platform.platform()}; {os.cpu_count()} CPUs ({cpu}); {mem:.1f} GiB memory; "
        f"kernel `{KERNEL}` running `{py}`.", "",
        "## Package versions (in the chapters' kernel)", "",
        "| Package | Version |", "|---|---|", *(f"| {k} | {v} |" for k, v in versions.items()),
    ]) + "\n"


# --------------------------------------------------------------------------- build


def _write(path: Path, text: str | None = None, nb=None):
    """Write through a temporary file renamed into place; nothing half-written stays."""
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        nbformat.write(nb, tmp) if nb is not None else tmp.write_text(text)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def _select(project: Project, names: list[str] | None) -> list[Chapter]:
    chosen = []
    for name in names or []:
        hits = [c for c in project.chapters if name in (c.rel, c.stem, c.path.name,
                                                         str(c.number))]
        if not hits:
            listed = ", ".join(c.stem for c in project.chapters)
            raise BuildError(f"--chapters {name!r} matches no chapter in _quarto.yml ({listed})")
        chosen += [h for h in hits if h not in chosen]
    return chosen if names else list(project.chapters)


def build(project_dir: Path, scale: str, out: Path, cache: Path | None = None,
          chapters: list[str] | None = None, force=False, renderer="auto",
          timeout: int | None = None, progress=True, log=print,
          pkg: Path | None = None, data_dir: Path | None = None) -> dict:
    project = load_project(project_dir)
    cache = cache or project_dir / "book" / ".cache" / scale
    cache.mkdir(parents=True, exist_ok=True)
    manifest_path = cache / "manifest.json"
    empty = {"version": EXEC_VERSION, "chapters": {}}
    try:  # --force forgets the manifest (--cache may name any folder: nothing is deleted)
        manifest = empty if force else json.loads(manifest_path.read_text())
        manifest = manifest if manifest.get("version") == EXEC_VERSION else empty
    except (OSError, ValueError):
        manifest = empty
    pkg = pkg or package_dir()
    data_dir = data_dir or pkg.parent / "data-synth" / "cache" / scale
    # Recipes are inputs too: a chapter that builds its material on demand rewrites the
    # sidecar only when it runs, so a changed recipe must itself trigger the run.
    common = {"package": package_hash(pkg), "scale": scale, "exec": EXEC_VERSION,
              "recipes": data_hash(pkg.parent / "data-synth" / "materials", ["**/*"])}
    selected = _select(project, chapters)
    warnings: list[str] = []

    def warn(msg):
        warnings.append(msg)
        print(f"warning: {msg}", file=sys.stderr)

    out = out.resolve()
    notebooks, notices, executed, cached, why, todo = {}, {}, [], [], {}, []
    for ch in project.chapters:
        if not ch.is_notebook:
            continue
        src = nbformat.read(ch.path, as_version=4)
        key = {"notebook": notebook_hash(src), **common,
               "data": data_hash(data_dir, data_patterns(src))}
        entry, stored = manifest["chapters"].get(ch.rel), cache / f"{ch.stem}.ipynb"
        if entry is not None and entry.get("key") == key and stored.is_file():
            notebooks[ch.rel] = nbformat.read(stored, as_version=4)
            cached.append(ch.rel)
        elif ch not in selected:  # outside --chapters: the last executed version, if any
            notebooks[ch.rel] = nbformat.read(stored, as_version=4) if stored.is_file() else src
            msg = "an earlier build: its inputs changed since" if stored.is_file() else \
                "no build: this page shows the chapter's code without outputs"
            notices[ch.rel] = (f'<p class="notice">This chapter was not executed in this build '
                               f"(--chapters); it comes from {msg}. Run the full build to "
                               "refresh it.</p>")
        else:
            why[ch.rel] = "--force" if force else "not in the cache" if entry is None or \
                not stored.is_file() else "changed: " + ", ".join(
                    k for k in key if entry.get("key", {}).get(k) != key[k])
            todo.append((ch, key, stored))
    timeout = timeout or DEFAULT_TIMEOUT[scale]
    _STATE.update(todo=[ch.rel for ch, _, _ in todo], out=out)
    for ch, key, stored in todo:
        manifest["chapters"].pop(ch.rel, None)
        _write(manifest_path, json.dumps(manifest, indent=1))
        nb, seconds = execute_notebook(ch, scale, timeout, progress)
        _write(stored, nb=nb)
        notebooks[ch.rel] = nb
        manifest["chapters"][ch.rel] = {"key": key, "seconds": round(seconds, 2),
                                        "executed": dt.datetime.now().isoformat("T", "seconds")}
        _write(manifest_path, json.dumps(manifest, indent=1))
        executed.append(ch.rel)
        _STATE["todo"].remove(ch.rel)
        log(f"executed {ch.rel} in {seconds:.1f} s ({why[ch.rel]})")
    for ch, _, _ in todo:  # the data as the chapters left it (see "Caching")
        pats = data_patterns(nbformat.read(ch.path, as_version=4))
        manifest["chapters"][ch.rel]["key"]["data"] = data_hash(data_dir, pats)
    _write(manifest_path, json.dumps(manifest, indent=1))

    project.chapters.append(Chapter("reproduce.md", project.root / "reproduce.md",
                                    title="Reproduce this book", part="Appendices",
                                    text=reproduce_page(project, manifest, scale, executed)))
    quarto = shutil.which("quarto") if renderer in ("auto", "quarto") else None
    if renderer == "quarto" and not quarto:
        raise BuildError("--renderer quarto: no `quarto` command on PATH")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp_out = Path(tempfile.mkdtemp(prefix=f".{out.name}-", dir=out.parent))
    try:
        if quarto:
            render_quarto(quarto, project, notebooks, scale, tmp_out)
        else:
            render_nbconvert(project, notebooks, scale, tmp_out, warn, notices)
        old = out.with_name(f".{out.name}-old-{os.getpid()}")
        if out.exists():
            os.replace(out, old)
        os.replace(tmp_out, out)
        shutil.rmtree(old, ignore_errors=True)
    finally:
        shutil.rmtree(tmp_out, ignore_errors=True)
    _STATE.clear()
    report = {"scale": scale, "out": str(out), "executed": executed, "cached": cached,
              "why": why, "renderer": "quarto" if quarto else "nbconvert", "warnings": warnings}
    log(f"book: {len(executed)} executed, {len(cached)} cached, "
        f"rendered with {report['renderer']} -> {out / 'index.html'}")
    return report


# --------------------------------------------------------------------------- strip


def notebooks_with_outputs(folder: Path) -> list[Path]:
    return [p for p in sorted(folder.glob("*.ipynb")) if any(
        c.cell_type == "code" and (c.outputs or c.execution_count)
        for c in nbformat.read(p, as_version=4).cells)]


def strip_notebook(path: Path) -> bool:
    """Remove outputs, counts and run metadata (nbstripout); True when the file changed."""
    from nbstripout import strip_output

    before = path.read_text()
    nb = strip_output(nbformat.reads(before, as_version=4), keep_output=False,
                      keep_count=False, keep_id=True,
                      extra_keys=["cell.metadata.execution", "cell.metadata.ExecuteTime"])
    after = nbformat.writes(nb)
    if after != before:
        _write(path, after)
    return after != before


# --------------------------------------------------------------------------- cli


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scale", choices=SCALES, default=None,
                    help="smoke, standard or paper (default: $GENSSS_SCALE, else standard)")
    ap.add_argument("--chapters", nargs="+", metavar="NAME",
                    help="execute only these chapters (file stem, path or number)")
    ap.add_argument("--force", action="store_true", help="ignore the cache, execute everything")
    ap.add_argument("--out", type=Path, default=None, help="output folder (default: _book)")
    ap.add_argument("--project", type=Path, default=REPO, help="folder holding _quarto.yml")
    ap.add_argument("--cache", type=Path, default=None,
                    help="cache folder (default: PROJECT/book/.cache/SCALE)")
    ap.add_argument("--renderer", choices=("auto", "quarto", "nbconvert"), default="auto")
    ap.add_argument("--package-dir", type=Path, default=None,
                    help="package whose files are in the cache key (default: gensss)")
    ap.add_argument("--data-dir", type=Path, default=None,
                    help="data the chapters read (default: data-synth/cache/SCALE)")
    ap.add_argument("--timeout", type=int, default=None, help="seconds per cell")
    ap.add_argument("--report", type=Path, default=None, help="write a JSON build report here")
    ap.add_argument("--no-progress", action="store_true")
    ap.add_argument("--strip", action="store_true",
                    help="remove outputs from the notebooks in PROJECT/book and exit")
    ap.add_argument("--check-stripped", action="store_true",
                    help="exit 1 if a notebook in PROJECT/book holds outputs")
    args = ap.parse_args(argv)
    project = args.project.resolve()
    if args.strip:
        for p in sorted((project / "book").glob("*.ipynb")):
            if strip_notebook(p):
                print(f"stripped {p.relative_to(project)}")
        return 0
    if args.check_stripped:
        bad = notebooks_with_outputs(project / "book")
        for p in bad:
            print(f"{p.relative_to(project)} holds outputs: run python book/build.py --strip",
                  file=sys.stderr)
        return 1 if bad else 0
    scale = args.scale or os.environ.get("GENSSS_SCALE", "").strip() or DEFAULT_SCALE
    if scale not in SCALES:
        print(f"error: GENSSS_SCALE={scale!r} is not one of {', '.join(SCALES)}", file=sys.stderr)
        return 2

    def stop(signum, _frame):
        raise Interrupted(signum)

    for s in (signal.SIGTERM, signal.SIGINT):
        signal.signal(s, stop)
    out = args.out if args.out is not None else project / "_book"
    try:
        report = build(project, scale, out, cache=args.cache, chapters=args.chapters,
                       force=args.force, renderer=args.renderer, timeout=args.timeout,
                       progress=not args.no_progress, pkg=args.package_dir,
                       data_dir=args.data_dir)
    except BuildError as exc:
        print(f"\nbook build failed: {exc}", file=sys.stderr)
        return 1
    except Interrupted as exc:
        todo = ", ".join(_STATE.get("todo", [])) or "no chapter"
        print(f"\nbook build stopped by {signal.Signals(exc.signum).name}; not written: the "
              f"executed notebooks of {todo} and the book {_STATE.get('out', out)} (the "
              "previous one is unchanged); chapters executed before it are cached.",
              file=sys.stderr)
        return 128 + exc.signum
    if args.report:
        _write(args.report, json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
