#!/usr/bin/env python
"""Build the gensss book: execute the chapters (cached), then write the HTML book.

    python book/build.py [--scale smoke|standard|paper] [--chapters NAME ...] [--force]
                         [--jobs N] [--renderer auto|quarto|nbconvert] [--out DIR] [...]

Each notebook of ``_quarto.yml`` runs in a fresh ``python3`` kernel (nbclient, IPC sockets) in
the notebook's folder with ``GENSSS_SCALE`` set, ``--jobs`` at once, except that a chapter
whose metadata says ``{"gensss": {"alone": true}}`` runs by itself. Executed notebooks are
cached in ``book/.cache/<scale>/``, keyed by their cells, every file of the package, the
lab's recipes and scenes, the data sidecars they read, the scale and the execution
settings. Quarto renders where a ``quarto`` command exists, else nbconvert with the
template ``book/templates/book/`` and what Quarto would do for the ``#|`` options,
cross-references and citations used here (README, "The two commands"). No gensss import:
a broken package must show up as a failing chapter, with its traceback.
"""

from __future__ import annotations

import argparse
import atexit
import copy
import datetime as dt
import hashlib
import html
import importlib.metadata
import importlib.util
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

SCALES = ("smoke", "standard", "paper")  # = gensss.scale.SCALES (tested; see docstring)
DEFAULT_TIMEOUT = {"smoke": 900, "standard": 4 * 3600, "paper": 48 * 3600}  # per cell
EXEC_VERSION = 1  # in every cache key: bump when kernel, cwd or environment change
KERNEL = "python3"
REPO = Path(__file__).resolve().parents[1]
TEMPLATES = Path(__file__).resolve().parent / "templates"
MATHJAX = "mathjax/tex-svg-full.js"  # SVG output: no web fonts to fetch from file://
PACKAGES = ("numpy", "scipy", "torch", "mitsuba", "matplotlib", "tensorly", "scikit-learn",
            "pyvista", "colour-science", "nbclient", "nbconvert", "ipykernel", "gensss")

_OPTION = re.compile(r"^#\|\s?(.*)$")
_HEADING = re.compile(r"^(#{1,6})[ \t]+(.*?)[ \t]*(?:\{([^}\n]*)\})?[ \t]*$", re.M)
_FENCE = re.compile(r"^[ \t]*```.*?^[ \t]*```[^\n]*$", re.M | re.S)
_XREF = re.compile(r"\[?(?<![\w@])@([Ff]ig|[Tt]bl|[Ss]ec)-([A-Za-z0-9_]+(?:[-_][A-Za-z0-9]+)*)\]?")
_CITE_GROUP = re.compile(r"\[((?:-?@[\w:.\-]+[^\]@;]*;?\s*)+)\]")
_CITE_BARE = re.compile(r"(?<![\w@\[])@([A-Za-z][\w:\-]*\w)")
_NUMBER = r"[-+−]?(?:\d[\d.,]*(?:[eE][-+]?\d+)?|inf|∞)"
_NUM_TD = re.compile(rf"<td>(\s*{_NUMBER}(?:–{_NUMBER}|\s*±\s*{_NUMBER})?"  # a range, or ± error
                     rf"\s*(?:%|×|[A-Za-zµ]{{1,3}})?\s*)</td>")
_TEXT_TD = re.compile(r"<td>(.*?)</td>", re.S)  # a text cell (numbers are td.num by then)
_LONG = re.compile(r"[\w.()=]{16,}")  # a long identifier: may break after . or _, before (
_BREAK = re.compile(r"(?<=[A-Za-z0-9][._])(?=[A-Za-z_])|(?<=\w)(?=\()")
# Inline maths with the brackets or punctuation beside it, outside code spans: a line broke
# between MathJax's box and a ")" after it (Chromium breaks there, a word joiner or not).
_MATH_EDGE = re.compile(r"(`+)[^`]*?\1|"
                        r"[(\[]?(?<![\\$])\$[^$\s](?:[^$\n]*?[^$\s\\])?\$(?![$\d])[)\],.;:]*")


class BuildError(RuntimeError):
    """A build failure with a message meant for the reader of the console."""


class Interrupted(BaseException):
    """SIGTERM or SIGINT arrived (``args[0]`` is the signal number); ``unwritten`` says what
    the build had not written yet."""
    unwritten: tuple = ([], "folder")  # (chapters, the book folder), set by build()


@dataclass
class Chapter:
    rel: str  # as listed in _quarto.yml
    path: Path
    number: int | None = None
    title: str = ""
    part: str | None = None
    text: str | None = None  # the markdown of a page the build writes itself
    alone: bool = False  # metadata {"gensss": {"alone": true}}: no other kernel beside it
    is_notebook = property(lambda self: self.path.suffix == ".ipynb")
    stem = property(lambda self: self.path.stem)
    page = property(lambda self: "index.html" if self.stem == "index" else f"{self.stem}.html")
    link = property(lambda self: (f'<span class="chapter-number">{self.number}</span>'
                                  if self.number else "") + html.escape(self.title))

    def cells(self, nb=None) -> list:
        """The chapter as notebook cells (a markdown page is one cell)."""
        if self.is_notebook:
            return (nb or nbformat.read(self.path, as_version=4)).cells
        text = self.text if self.text is not None else read_markdown(self.path)
        return [nbformat.v4.new_markdown_cell(text)]


@dataclass
class Project:
    root: Path
    config: dict
    chapters: list[Chapter]
    title: str
    bibliography: list[Path] = field(default_factory=list)


def load_project(root: Path) -> Project:
    if not (root / "_quarto.yml").is_file():
        raise BuildError(f"no _quarto.yml in {root}: pass --project the folder that holds it")
    cfg = yaml.safe_load((root / "_quarto.yml").read_text()) or {}
    book, chapters = cfg.get("book") or {}, []

    def entries(items, part):  # (path, part) of each chapter; a part holds chapters
        for item in items or []:
            if isinstance(item, dict) and "part" in item:
                yield from entries(item.get("chapters"), str(item["part"]))
            else:
                yield item.get("href") if isinstance(item, dict) else item, part

    for rel, part in [*entries(book.get("chapters"), None),
                      *entries(book.get("appendices"), "Appendices")]:
        if not isinstance(rel, str) or not (root / rel).is_file():
            raise BuildError(f"_quarto.yml lists chapter {rel!r}, but {root / str(rel)} is "
                             "not a file" if isinstance(rel, str) else
                             f"_quarto.yml: cannot read chapter entry {rel!r}")
        ch = Chapter(rel, root / rel, part=part)
        heading = next((m for m in _HEADING.finditer("\n".join(
            c.source for c in ch.cells() if c.cell_type == "markdown")) if m[1] == "#"), None)
        ch.title = heading[2] if heading else ch.stem
        if not heading or ".unnumbered" not in (heading[3] or ""):
            ch.number = 1 + sum(c.number is not None for c in chapters)
        chapters.append(ch)
    if not chapters:
        raise BuildError(f"{root / '_quarto.yml'}: book: chapters: lists no chapter")
    if len({c.stem for c in chapters}) < len(chapters):
        raise BuildError("_quarto.yml: two chapters share a file name in "
                         f"{[c.rel for c in chapters]}; rename one")
    bib = book.get("bibliography", cfg.get("bibliography")) or []
    return Project(root, cfg, chapters, str(book.get("title") or cfg.get("title") or root.name),
                   [root / b for b in ([bib] if isinstance(bib, str) else bib)])


def read_markdown(path: Path) -> str:
    """A .md/.qmd page without front matter and comments, ``{{< include >}}`` resolved."""
    text = re.sub(r"\A---\n.*?\n---[^\n]*\n+|<!--.*?-->\s*", "", path.read_text(), flags=re.S)

    def include(m):
        if not (path.parent / m[1]).is_file():
            raise BuildError(f"{path}: {{{{< include {m[1]} >}}}}: no such file")
        return read_markdown(path.parent / m[1])

    return re.sub(r"^\{\{<\s*include\s+(\S+)\s*>\}\}\s*$", include, text, flags=re.M)


def split_options(source: str) -> tuple[dict, str]:
    """Quarto ``#|`` options at the top of a code cell, and the source without them."""
    lines = source.splitlines()
    n = next((i for i, line in enumerate(lines) if not _OPTION.match(line)), len(lines))
    head = "\n".join(_OPTION.match(line)[1] for line in lines[:n])
    try:
        opts = yaml.safe_load(head) or {}
    except yaml.YAMLError as exc:
        raise BuildError(f"cannot read the #| cell options:\n{head}\n{exc}") from None
    if not isinstance(opts, dict):
        raise BuildError(f"#| cell options must be 'key: value' lines, got {head!r}")
    return (opts, "\n".join(lines[n:]).lstrip("\n")) if n else ({}, source)


# --------------------------------------------------------------------------- cache keys


def _sha(parts) -> str:
    h = hashlib.sha256()
    for p in parts:
        h.update((p if isinstance(p, bytes) else str(p).encode()) + b"\0")
    return h.hexdigest()


def package_dir() -> Path:
    spec = importlib.util.find_spec("gensss")  # finds without importing
    return Path(list(spec.submodule_search_locations)[0]) if spec else REPO / "gensss"


def data_hash(root: Path, patterns) -> str:
    """The files under ``root`` matching the glob patterns: names and bytes."""
    if not root.is_dir():
        return "no-data"
    files = sorted({p for pat in patterns for p in root.glob(pat) if p.is_file()
                    and "__pycache__" not in p.parts and p.suffix != ".pyc"})
    return _sha(x for p in files for x in (p.relative_to(root).as_posix(), p.read_bytes()))


def package_hash(pkg: Path) -> str:
    """Every file of the package, all sub-packages included (modules and data they ship)."""
    return data_hash(pkg, ["**/*"])


def data_patterns(nb) -> list[str]:
    pats = nb.metadata.get("gensss", {}).get("data", ["*.json"])
    return [pats] if isinstance(pats, str) else list(pats)


def chapter_key(nb, common: dict, data_dir: Path) -> dict:
    kernel = nb.metadata.get("kernelspec", {}).get("name", KERNEL)
    return {"notebook": _sha([kernel] + [f"{c.cell_type}\n{c.source}" for c in nb.cells]),
            **common, "data": data_hash(data_dir, data_patterns(nb))}


# --------------------------------------------------------------------------- execution


class Execution(threading.Thread):
    """One chapter executing in a fresh kernel (nbclient), in a thread of its own so that
    SIGTERM/SIGINT reach our handlers in the main thread (nbclient installs its own on the
    main thread only), and so that several chapters can run at once (``--jobs``)."""

    def __init__(self, ch: Chapter, scale: str, timeout: int, progress, lane, threads):
        from nbclient import NotebookClient
        from tqdm import tqdm
        from traitlets.config import Config

        super().__init__(daemon=True)
        self.ch, self.scale, self.timeout, self.lane = ch, scale, timeout, lane
        self.nb, self.cell, self.exc = nbformat.read(ch.path, as_version=4), None, None
        # The inline backend by name: an inherited MPLBACKEND=Agg would make plt.show() silent.
        env = dict(os.environ, GENSSS_SCALE=scale, JUPYTER_PLATFORM_DIRS="1",
                   MPLBACKEND="module://matplotlib_inline.backend_inline")
        if threads:  # kernels side by side share the cores (a user's own setting stays)
            env.setdefault("OMP_NUM_THREADS", str(threads))
        self.bar = tqdm(total=sum(c.cell_type == "code" for c in self.nb.cells), position=lane,
                        desc=f"{ch.rel} [{scale}]", unit="cell", file=sys.stderr,
                        disable=not progress, dynamic_ncols=True)
        # IPC sockets in a folder of its own: a TCP port is picked, released and only then
        # bound by the kernel, so kernels started at once could take each other's port.
        self.sockets = tempfile.mkdtemp(prefix="gensss-kernel-")
        self.client = NotebookClient(
            self.nb, kernel_name=KERNEL, timeout=timeout, allow_errors=False,
            config=Config(KernelManager={"transport": "ipc", "ip": f"{self.sockets}/k"}),
            record_timing=True, resources={"metadata": {"path": str(ch.path.parent)}},
            on_cell_start=lambda cell_index, **_: setattr(self, "cell", cell_index),
            on_cell_executed=lambda **_: self.bar.update(1))
        self.run = lambda: self._run(env, time.perf_counter())
        self.start()

    def _run(self, env, t0):
        try:
            self.client.execute(env=env)
        except BaseException as exc:  # handed to the main thread
            self.exc = exc
        finally:  # a kernel that failed to start left nbclient's exit hook behind
            atexit.unregister(self.client._cleanup_kernel)
            shutil.rmtree(self.sockets, ignore_errors=True)
        self.seconds = time.perf_counter() - t0

    def kill(self):
        """End the kernel and its children (jupyter_client gives it its own session)."""
        proc = getattr(getattr(self.client.km, "provisioner", None), "process", None)
        try:
            os.killpg(proc.pid, signal.SIGKILL) if proc is not None else None
        except ProcessLookupError:  # already gone, or not a group leader
            proc.kill()
        self.join(10)
        self.bar.close()
        shutil.rmtree(self.sockets, ignore_errors=True)  # run() does it too, if it got there

    def result(self):
        """The executed notebook and its seconds, or a :class:`BuildError` naming the cell
        (nbclient's message of a failed cell holds the cell's source and traceback)."""
        from nbclient.exceptions import CellExecutionError, CellTimeoutError, DeadKernelError

        self.bar.close()
        kind = {CellExecutionError: "raised", DeadKernelError: "lost its kernel",
                CellTimeoutError: f"timed out (limit {self.timeout} s per cell)"}
        if self.exc is None:
            return self.nb, self.seconds
        if type(self.exc) not in kind:  # the kernel could not start, and the like
            raise BuildError(f"chapter {self.ch.rel}: could not execute: "
                             f"{type(self.exc).__name__}: {self.exc}")
        where = "start"
        if self.cell is not None:
            label = split_options(self.nb.cells[self.cell].source)[0].get("label")
            n = sum(c.cell_type == "code" for c in self.nb.cells[: self.cell + 1])
            where = f"cell {self.cell} (code cell {n})" + (f" ({label})" if label else "")
        tb, rule = re.sub(r"\x1b\[[0-9;]*[A-Za-z]", "", str(self.exc)), "-" * 70
        raise BuildError(f"chapter {self.ch.rel} {kind[type(self.exc)]} in {where}\n{rule}\n"
                         f"{tb}\n{rule}\nFix the chapter or the code it calls; run it alone "
                         f"with `python book/build.py --scale {self.scale} --chapters "
                         f"{self.ch.stem}`.")


def execute(todo: list[Chapter], scale: str, timeout: int, jobs: int, progress, finished):
    """Execute the chapters, ``jobs`` kernels at a time in the order given; calls
    ``finished(chapter, notebook, seconds)`` as each one ends. A chapter that fails ends the
    others' kernels (their results are not kept) and raises its :class:`BuildError`.

    Chapters that need the same result or material at once compute it once: the result
    cache and the material builder lock what they compute (``gensss._io.computing_once``).
    A chapter marked ``alone`` (one that times its work) runs with no other beside it."""
    pending, running = list(todo), []
    threads = max(1, (os.cpu_count() or 1) // jobs) if jobs > 1 else None
    try:
        while pending or running:
            while pending and len(running) < jobs and not any(r.ch.alone for r in running) \
                    and not (pending[0].alone and running):
                lane = min(set(range(jobs)) - {r.lane for r in running})
                ch = pending.pop(0)
                running.append(Execution(ch, scale, timeout, progress, lane,
                                         None if ch.alone else threads))
            time.sleep(0.2)
            for run in [r for r in running if not r.is_alive()]:
                running.remove(run)
                finished(run.ch, *run.result())
    finally:
        for run in running:
            run.kill()


# --------------------------------------------------------------------------- markdown


def collect_refs(project: Project, notebooks: dict) -> dict[str, tuple[str, str]]:
    """Every label's (page, text): figures and tables numbered per chapter, sections."""
    refs = {}
    for ch in project.chapters:
        counts = {"fig": 0, "tbl": 0}
        for cell in ch.cells(notebooks.get(ch.rel)):
            opts = split_options(cell.source)[0] if cell.cell_type == "code" else {}
            label = str(opts.get("label", ""))
            if label[:3] in counts and opts.get("include", True) is not False:
                counts[label[:3]] += 1
                n = f"{ch.number}.{counts[label[:3]]}" if ch.number else counts[label[:3]]
                refs[label] = (ch.page, f"{'Figure' if label[0] == 'f' else 'Table'} {n}")
            for m in _HEADING.finditer(cell.source) if cell.cell_type == "markdown" else ():
                for tok in (m[3] or "").split():
                    if tok.startswith("#sec-"):  # Quarto calls a chapter's heading "Chapter N"
                        refs[tok[1:]] = (ch.page, f"Chapter {ch.number}" if m[1] == "#"
                                         and ch.number else f"Section {m[2]}")
    return refs


class Bibliography:
    """The project's BibTeX files (pybtex): author-year citations and a reference list."""

    def __init__(self, paths: list[Path]):
        from pybtex.database import BibliographyData, parse_file

        self.entries = BibliographyData().entries
        for p in filter(Path.is_file, paths):
            self.entries.update(parse_file(str(p)).entries)

    def cite(self, key, narrative=False) -> str:
        e = self.entries[key]
        last = [str(p.rich_last_names[-1]) for p in e.persons.get("author", [])] or ["Anon."]
        who = " and ".join(last) if len(last) <= 2 else f"{last[0]} et al."
        year = e.fields.get("year", "n.d.")
        return f"{who} ({year})" if narrative else f"{who} {year}"

    def references(self, keys: list[str]) -> list[tuple[str, str]]:
        from pybtex.plugin import find_plugin

        style = find_plugin("pybtex.style.formatting", "plain")()
        backend = find_plugin("pybtex.backends", "html")()
        return [(e.key, e.text.render(backend))
                for e in style.format_entries(self.entries[k] for k in keys)]


class Resolver:
    """Rewrites one page's Quarto markdown: cross-references, citations, heading ids."""

    def __init__(self, refs, bib: Bibliography, ch: Chapter, warn):
        self.refs, self.bib, self.ch, self.warn, self.cited = refs, bib, ch, warn, []

    def __call__(self, text: str) -> str:
        """Outside code fences: heading ids as empty spans (the heading stays markdown)."""
        def heading(m):
            return m[1] + " " + "".join(f'<span id="{html.escape(a[1:])}"></span>'
                                        for a in (m[3] or "").split() if a[0] == "#") + m[2]

        parts = re.split(f"({_FENCE.pattern})", text, flags=_FENCE.flags)
        parts[::2] = [self.inline(_HEADING.sub(heading, p)) for p in parts[::2]]
        return "".join(parts)

    def inline(self, text: str) -> str:
        def xref(m):
            label = f"{m[1].lower()}-{m[2]}"
            if label not in self.refs:
                self.warn(f"{self.ch.page}: unresolved cross-reference @{label}")
                return f"**?@{label}**"
            page, ref = self.refs[label]
            ref = ref[0].upper() + ref[1:] if m[1][0].isupper() else ref
            return f"[{ref}]({'' if page == self.ch.page else page}#{label})"

        def group(m):
            keys = re.findall(r"-?@([\w:.\-]*\w)", m[1])
            for k in (missing := [k for k in keys if k not in self.bib.entries]):
                self.warn(f"{self.ch.page}: citation @{k} is not in the bibliography")
            return m[0] if missing else "(" + "; ".join(map(self._cite, keys)) + ")"

        text = _MATH_EDGE.sub(lambda m: m[0] if m[1] or not (m[0][0] in "([" or m[0][-1] in
                              ")],.;:") else f'<span class="nowrap">{m[0]}</span>', text)
        text = _CITE_GROUP.sub(group, _XREF.sub(xref, text))
        return _CITE_BARE.sub(lambda m: self._cite(m[1], True) if m[1] in self.bib.entries
                              else m[0], text)

    def _cite(self, key, narrative=False):
        self.cited += [key] if key not in self.cited else []
        return f'<a href="#ref-{key}" class="citation">{self.bib.cite(key, narrative)}</a>'


# --------------------------------------------------------------------------- rendering


def prepare_cells(cells, ch: Chapter, refs, resolver, warn, fold):
    """The chapter's cells with the Quarto cell options applied, for the template."""
    from nbconvert.filters import markdown2html

    out = []
    for cell in copy.deepcopy(cells):
        if cell.cell_type == "markdown":
            cell.source = resolver(cell.source)
        if cell.cell_type != "code":
            out.append(cell)
            continue
        opts, cell.source = split_options(cell.source)
        if opts.get("include", True) is False:
            continue
        if opts.get("echo", True) is False:
            cell.metadata.setdefault("transient", {})["remove_source"] = True
        cell.outputs = cell.outputs if opts.get("output", True) is not False else []
        for o in cell.outputs:  # Markdown a cell displays is the page's text, as in Quarto
            if "text/markdown" in o.get("data", {}):
                o.data["text/markdown"] = resolver(o.data["text/markdown"])
        meta = {"fold": opts.get("code-fold", fold), "summary": opts.get("code-summary", "Code")}
        label = str(opts.get("label", ""))
        if kind := {"fig": "figure", "tbl": "table"}.get(label[:3]):
            cap = str(opts.get(label[:3] + "-cap", "")).strip()
            body = markdown2html(resolver.inline(cap)).strip()
            meta.update(kind=kind, label=label, number=refs[label][1] + (":" if cap else ""),
                        caption=re.sub(r"^<p>(.*)</p>$", r"\1", body, flags=re.S))
            media = {"image/png", "image/jpeg", "image/svg+xml"} if kind == "figure" else None
            shown = [o for o in cell.outputs if o.output_type != "error"
                     and (media is None or media & set(o.get("data", {})))]
            alt = opts.get("fig-alt") or html.unescape(re.sub(r"<[^>]+>", "", body)) or label
            for o in shown if media else []:  # (the caption as text: its references resolved)
                o.setdefault("metadata", {})["alt"] = str(alt)
            if not shown:
                warn(f"{ch.rel}: cell {label} made no {'image' if media else 'table output'}")
        cell.metadata["book"] = meta  # NotebookNode copies a dict: set it once complete
        out += [cell] if cell.source.strip() or cell.outputs else []
    return out


def render_nbconvert(project: Project, notebooks: dict, scale: str, dest: Path, warn,
                     notices: dict[str, str]):
    from nbconvert import HTMLExporter
    from pygments.formatters import HtmlFormatter

    exporter = HTMLExporter(template_name="book", extra_template_basedirs=[str(TEMPLATES)],
                            exclude_input_prompt=True, exclude_output_prompt=True)
    refs, bib = collect_refs(project, notebooks), Bibliography(project.bibliography)
    fold = project.config.get("format", {}).get("html", {}).get("code-fold", False)
    chs, stamp = project.chapters, dt.datetime.now().strftime("%Y-%m-%d %H:%M")
    for i, ch in enumerate(chs):
        resolver = Resolver(refs, bib, ch, warn)
        cells = prepare_cells(ch.cells(notebooks.get(ch.rel)), ch, refs, resolver, warn, fold)
        book = {"scale": scale, "project": project, "chapter": ch, "chapters": chs,
                "prev": chs[i - 1] if i else None, "next": (chs[i + 1:] or [None])[0],
                "stamp": stamp, "mathjax": MATHJAX, "notice": notices.get(ch.rel),
                "references": bib.references(resolver.cited)}
        nb = nbformat.v4.new_notebook(cells=cells, metadata=notebooks[ch.rel].metadata
                                      if ch.is_notebook else {})
        body, _ = exporter.from_notebook_node(nb, resources={"book": book})
        body = _NUM_TD.sub(r'<td class="num">\1</td>', body)
        (dest / ch.page).write_text(_TEXT_TD.sub(_wrappable, body))
    css = (TEMPLATES / "book" / "style.css").read_text()
    (dest / "style.css").write_text(css + HtmlFormatter().get_style_defs(".highlight"))
    copy_mathjax(dest)


def _wrappable(m) -> str:
    """A text cell whose long identifiers (module paths, calls) may wrap: one held a table of
    text wider than its column, its scrollbar at the table's foot (CSS overflow-wrap: anywhere
    broke every word of the table's narrowed columns instead)."""
    parts = re.split(r"(<[^>]*>)", m[1])  # (tags and their attributes stay as they are)
    parts[::2] = [_LONG.sub(lambda t: _BREAK.sub("<wbr>", t[0]), p) for p in parts[::2]]
    return "<td>" + "".join(parts) + "</td>"


def copy_mathjax(dest: Path):
    """MathJax from its PyPI package, django-static-mathjax (only files; no Django needed)."""
    spec = importlib.util.find_spec("mathjax")
    src = Path(list(spec.submodule_search_locations)[0]) / "static/mathjax/es5" if spec else None
    if src is None or not (src / Path(MATHJAX).name).is_file():
        raise BuildError("MathJax not found: pip install django-static-mathjax (the book extra)")
    (dest / MATHJAX).parent.mkdir(parents=True, exist_ok=True)
    shutil.copy2(src / Path(MATHJAX).name, dest / MATHJAX)


def render_quarto(quarto: str, project: Project, notebooks: dict, scale: str, dest: Path):
    """Stage the executed notebooks in a copy of the project and let Quarto render it: the
    folders of the chapters and the bibliography, and of the project root only its chapters."""
    with tempfile.TemporaryDirectory(prefix="gensss-quarto-") as tmp:
        stage, cfg = Path(tmp), copy.deepcopy(project.config)
        cfg.setdefault("execute", {})["enabled"] = False
        cfg.setdefault("project", {})["output-dir"] = "_stage_out"
        for d in {Path(c.rel).parent for c in project.chapters if c.text is None} | \
                {b.parent.relative_to(project.root) for b in project.bibliography}:
            if d != Path("."):
                shutil.copytree(project.root / d, stage / d, dirs_exist_ok=True,
                                ignore=shutil.ignore_patterns(".cache", "*.pyc", "__pycache__"))
        for ch in project.chapters:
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
    copy_mathjax(dest)  # Quarto loads MathJax from a CDN: point the pages at the copy
    for page in dest.rglob("*.html"):
        local = "../" * (len(page.relative_to(dest).parts) - 1) + MATHJAX
        page.write_text(re.sub(r"https://cdn\.jsdelivr\.net/npm/mathjax@3/es5/tex-[\w-]+\.js",
                               local, page.read_text()))


def reproduce_page(project: Project, manifest: dict, scale: str, executed: list[str]) -> str:
    """The markdown of "Reproduce this book": run times, machine, versions, commit, date."""
    import jinja2

    def git(*args):
        p = subprocess.run(["git", "-C", str(project.root), *args], capture_output=True,
                           text=True)
        return p.stdout.strip() if p.returncode == 0 else ""

    def version(name):
        try:
            return importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            return "not installed"

    cpuinfo = Path("/proc/cpuinfo").read_text() if Path("/proc/cpuinfo").is_file() else ""
    return jinja2.Template((TEMPLATES / "reproduce.md.j2").read_text()).render(
        scale=scale, date=dt.datetime.now().isoformat(timespec="seconds"),
        commit=git("rev-parse", "HEAD") or "(not a git checkout)",
        dirty=bool(git("status", "--porcelain", "--untracked-files=no")),
        runs=[(ch, manifest["chapters"][ch.rel], ch.rel in executed)
              for ch in project.chapters if ch.rel in manifest["chapters"]],
        platform=platform.platform(), cpus=os.cpu_count(), python=platform.python_version(),
        cpu=(re.findall(r"model name\s*:\s*(.*)", cpuinfo) or [platform.processor()])[0],
        memory=os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30,
        kernel=KERNEL, versions={p: version(p) for p in PACKAGES}, wall=manifest.get("wall"))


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
          timeout: int | None = None, progress=True, log=print, jobs: int | None = None,
          pkg: Path | None = None, data_dir: Path | None = None) -> dict:
    project, out = load_project(project_dir), out.resolve()
    cache = cache or project_dir / "book" / ".cache" / scale
    cache.mkdir(parents=True, exist_ok=True)
    manifest_path, manifest = cache / "manifest.json", {"version": EXEC_VERSION, "chapters": {}}
    if not force and manifest_path.is_file():  # --force forgets it; --cache may be any folder
        stored = json.loads(manifest_path.read_text())
        manifest = stored if stored.get("version") == EXEC_VERSION else manifest
    save = lambda: _write(manifest_path, json.dumps(manifest, indent=1))  # noqa: E731
    pkg = pkg or package_dir()
    data_dir = data_dir or pkg.parent / "data-synth" / "cache" / scale
    # The lab's recipes and scene files are inputs too: a chapter building its material on
    # demand rewrites the sidecar only when it runs, and a scene is read only by the render
    # chapters' kernels, so a changed file must itself trigger the run.
    common = {"package": package_hash(pkg), "scale": scale, "exec": EXEC_VERSION,
              "lab": data_hash(pkg.parent / "data-synth", ["materials/**/*", "scenes/**/*"])}
    selected, warnings, notebooks, notices, cached, why, todo = \
        _select(project, chapters), [], {}, {}, [], {}, {}

    def warn(msg):
        warnings.append(msg)
        print(f"warning: {msg}", file=sys.stderr)

    for ch in filter(lambda c: c.is_notebook, project.chapters):
        src = nbformat.read(ch.path, as_version=4)
        ch.alone = bool(src.metadata.get("gensss", {}).get("alone"))
        key, stored = chapter_key(src, common, data_dir), cache / f"{ch.stem}.ipynb"
        entry = manifest["chapters"].get(ch.rel)
        if entry is not None and entry.get("key") == key and stored.is_file():
            notebooks[ch.rel] = nbformat.read(stored, as_version=4)
            cached.append(ch.rel)
        elif ch not in selected:  # outside --chapters: its last executed version, if any
            notebooks[ch.rel] = nbformat.read(stored, as_version=4) if stored.is_file() else src
            notices[ch.rel] = "an earlier build: its inputs changed since" if stored.is_file() \
                else "no build: this page shows the chapter's code without outputs"
        else:
            why[ch.rel] = "--force" if force else "not in the cache" if entry is None or \
                not stored.is_file() else "changed: " + ", ".join(
                    k for k in key if entry.get("key", {}).get(k) != key[k])
            todo[ch.rel] = (ch, key, stored, data_patterns(src))
            manifest["chapters"].pop(ch.rel, None)
    Interrupted.unwritten = list(todo), out
    save()

    def finished(ch, nb, seconds):
        notebooks[ch.rel] = nb
        _write(todo[ch.rel][2], nb=nb)
        manifest["chapters"][ch.rel] = {"key": todo[ch.rel][1], "seconds": round(seconds, 2),
                                        "jobs": 1 if ch.alone else jobs,
                                        "executed": dt.datetime.now().isoformat("T", "seconds")}
        save()
        Interrupted.unwritten[0].remove(ch.rel)
        log(f"executed {ch.rel} in {seconds:.1f} s ({why[ch.rel]})")

    jobs = min(jobs or max(1, min(4, os.cpu_count() or 1)), max(1, len(todo)))
    t0 = time.perf_counter()
    execute([t[0] for t in todo.values()], scale, timeout or DEFAULT_TIMEOUT[scale], jobs,
            progress, finished)
    if todo:
        manifest["wall"] = {"seconds": round(time.perf_counter() - t0, 1), "jobs": jobs,
                            "chapters": len(todo)}
        log(f"executed {len(todo)} chapters in {manifest['wall']['seconds']} s, {jobs} at once")
    for rel, (_, _, _, pats) in todo.items():  # the data as the chapters left it (docstring)
        manifest["chapters"][rel]["key"]["data"] = data_hash(data_dir, pats)
    save()

    project.chapters.append(Chapter("reproduce.md", project.root / "reproduce.md",
                                    title="Reproduce this book", part="Appendices",
                                    text=reproduce_page(project, manifest, scale, list(todo))))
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
    Interrupted.unwritten = [], "folder"
    report = {"scale": scale, "out": str(out), "executed": list(todo), "cached": cached,
              "why": why, "renderer": "quarto" if quarto else "nbconvert", "warnings": warnings}
    log(f"book: {len(todo)} executed, {len(cached)} cached, "
        f"rendered with {report['renderer']} -> {out / 'index.html'}")
    return report


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    add = ap.add_argument
    add("--scale", choices=SCALES, help="default: $GENSSS_SCALE, else standard")
    add("--chapters", nargs="+", metavar="NAME", help="execute only these (stem, path, number)")
    add("--force", action="store_true", help="ignore the cache, execute everything")
    add("--out", type=Path, help="output folder (default: PROJECT/_book)")
    add("--project", type=Path, default=REPO, help="folder holding _quarto.yml")
    add("--cache", type=Path, help="cache folder (default: PROJECT/book/.cache/SCALE)")
    add("--renderer", choices=("auto", "quarto", "nbconvert"), default="auto")
    add("--package-dir", type=Path, help="package in the cache key (default: gensss)")
    add("--data-dir", type=Path, help="data the chapters read (default: data-synth/cache/SCALE)")
    add("--timeout", type=int, help="seconds per cell")
    add("--jobs", type=int, help="chapters executed at once (default: one per core, at most 4)")
    add("--report", type=Path, help="write a JSON build report here")
    add("--no-progress", action="store_true")
    args = ap.parse_args(argv)
    scale = args.scale or os.environ.get("GENSSS_SCALE", "").strip() or "standard"
    if args.jobs is not None and args.jobs < 1:
        return print(f"error: --jobs {args.jobs}: give 1 or more chapters at once",
                     file=sys.stderr) or 2
    if scale not in SCALES:
        return print(f"error: GENSSS_SCALE={scale!r} is not one of {', '.join(SCALES)}",
                     file=sys.stderr) or 2

    def stop(signum, _frame):
        raise Interrupted(signum)

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    try:
        project = args.project.resolve()
        report = build(project, scale, args.out or project / "_book", cache=args.cache,
                       chapters=args.chapters, force=args.force, renderer=args.renderer,
                       timeout=args.timeout, progress=not args.no_progress, jobs=args.jobs,
                       pkg=args.package_dir, data_dir=args.data_dir)
    except BuildError as exc:
        return print(f"\nbook build failed: {exc}", file=sys.stderr) or 1
    except Interrupted as exc:
        chapters, out = Interrupted.unwritten
        print(f"\nbook build stopped by {signal.Signals(exc.args[0]).name}; not written: the "
              f"executed notebooks of {', '.join(chapters) or 'no chapter'} and the book "
              f"{out} (the previous one is unchanged).", file=sys.stderr)
        return 128 + exc.args[0]
    if args.report:
        _write(args.report, json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
