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
    Every chapter listed in ``_quarto.yml`` (``book: chapters:``) that is a notebook runs in
    its own ``python3`` kernel through nbclient, with ``GENSSS_SCALE`` set in the kernel's
    environment and the kernel's working directory set to the notebook's own folder
    (``book/``), which is also what Quarto does (its default ``execute-dir: file``), so a
    chapter behaves the same under both.

Caching
    Executed notebooks and a ``manifest.json`` live in ``book/.cache/<scale>/`` (ignored by
    git). A chapter is executed again only when one of these changed since it last ran:
    its cells (type and source), the package code (every ``gensss/**/*.py``), the material
    recipes (``data-synth/materials/``), the data it reads (the files under
    ``data-synth/cache/<scale>/`` that match the patterns in the notebook's metadata
    ``{"gensss": {"data": ["*.json"]}}``; by default every JSON sidecar there, which
    carries its array's SHA-256), the scale, or this script's execution settings. The
    console says which of these made a chapter run. The data hash is recorded after the
    whole build has run, so data that a chapter writes into the cache does not make the
    next build execute it again.
    ``--force`` executes everything.

Rendering
    Where the ``quarto`` command exists, the executed notebooks are staged into a copy of
    the project with ``execute: enabled: false`` and Quarto renders that. Where it does not,
    nbconvert renders each chapter and this script does what Quarto would for the options
    used here: ``#| label: fig-*`` / ``tbl-*`` (anchors and "Figure 1.2" / "Table 1.1"
    captions numbered per chapter), ``fig-cap``, ``tbl-cap``, ``fig-alt``, ``echo: false``,
    ``output: false``, ``include: false``; ``@fig-x`` / ``@tbl-x`` / ``@sec-x``
    cross-references (also across chapters); ``[@key]`` citations from the bibliography;
    an index page, a sidebar and previous/next links. Figures are embedded as base64 PNG.

Failure
    A chapter that raises stops the build with a non-zero exit and a message naming the
    chapter, the cell and the traceback. Pages are written to a temporary folder and moved
    into place only when the whole book has rendered, so a failed build leaves the previous
    book as it was.

This script does not import gensss: a broken package must show up as a failing chapter,
with its traceback, not as a build script that cannot start.
"""

from __future__ import annotations

import argparse
import copy
import datetime as _dt
import hashlib
import html
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import nbformat
import yaml

# Mirrors gensss.scale.SCALES (tests keep the two equal); see the module docstring for why
# this script does not import the package.
SCALES = ("smoke", "standard", "paper")
DEFAULT_SCALE = "standard"
# Per-cell limits are generous on purpose: they catch a hung kernel, not a slow experiment.
DEFAULT_TIMEOUT = {"smoke": 900, "standard": 4 * 3600, "paper": 48 * 3600}
# Bump when the way chapters are executed changes (kernel, cwd, environment): it is part of
# every cache key.
EXEC_VERSION = 1
KERNEL = "python3"
REPO = Path(__file__).resolve().parents[1]

_ANSI = re.compile(r"\x1b\[[0-9;]*[A-Za-z]")
_OPTION_LINE = re.compile(r"^#\|\s?(.*)$")
_HEADING_ATTR = re.compile(r"^(#{1,6})\s+(.*?)\s*\{([^}]*)\}\s*$")
_XREF = re.compile(r"\[?(?<![\w@])@([Ff]ig|[Tt]bl|[Ss]ec)-([A-Za-z0-9_]+(?:[-_][A-Za-z0-9]+)*)\]?")
_CITE_GROUP = re.compile(r"\[((?:-?@[\w:.\-]+[^\]@;]*;?\s*)+)\]")
_CITE_BARE = re.compile(r"(?<![\w@\[])@([A-Za-z][\w:\-]*\w)")


class BuildError(RuntimeError):
    """A build failure with a message meant for the reader of the console."""


# --------------------------------------------------------------------------- project


@dataclass
class Chapter:
    rel: str  # as listed in _quarto.yml, relative to the project
    path: Path
    number: int | None = None
    title: str = ""
    part: str | None = None

    @property
    def is_notebook(self) -> bool:
        return self.path.suffix == ".ipynb"

    @property
    def stem(self) -> str:
        return self.path.stem

    @property
    def page(self) -> str:
        return "index.html" if self.stem == "index" else f"{self.stem}.html"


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
    entries: list[tuple[str, str | None]] = []

    def walk(items, part):
        for item in items or []:
            if isinstance(item, str):
                entries.append((item, part))
            elif isinstance(item, dict) and "part" in item:
                walk(item.get("chapters"), str(item["part"]))
            elif isinstance(item, dict) and "href" in item:
                entries.append((item["href"], part))
            else:
                raise BuildError(f"_quarto.yml: cannot read chapter entry {item!r}")

    walk(book.get("chapters"), None)
    walk(book.get("appendices"), "Appendices")
    if not entries:
        raise BuildError(f"{cfg_path}: book: chapters: lists no chapter")
    chapters = []
    number = 0
    for rel, part in entries:
        path = root / rel
        if not path.is_file():
            raise BuildError(f"_quarto.yml lists chapter {rel!r}, but {path} does not exist")
        ch = Chapter(rel=rel, path=path, part=part)
        ch.title, unnumbered = _chapter_title(path)
        if not unnumbered:
            number += 1
            ch.number = number
        chapters.append(ch)
    stems = [c.stem for c in chapters]
    dup = {s for s in stems if stems.count(s) > 1}
    if dup:
        raise BuildError(f"_quarto.yml: chapters share a file name {sorted(dup)}; rename one")
    bib = book.get("bibliography", cfg.get("bibliography")) or []
    bib = [bib] if isinstance(bib, str) else list(bib)
    title = str(book.get("title") or cfg.get("title") or root.name)
    return Project(root, cfg, chapters, title, [root / b for b in bib])


def _chapter_title(path: Path) -> tuple[str, bool]:
    """The first level-1 heading and whether it carries ``.unnumbered``."""
    if path.suffix == ".ipynb":
        nb = nbformat.read(path, as_version=4)
        texts = [c.source for c in nb.cells if c.cell_type == "markdown"]
    else:
        texts = [read_markdown(path)]
    for text in texts:
        for line in text.splitlines():
            if line.startswith("# "):
                m = _HEADING_ATTR.match(line)
                if m:
                    return m.group(2).strip(), ".unnumbered" in m.group(3)
                return line[2:].strip(), False
    return path.stem, False


_INCLUDE = re.compile(r"^\{\{<\s*include\s+(\S+)\s*>\}\}\s*$", re.M)
_COMMENT = re.compile(r"<!--.*?-->\s*", re.S)


def read_markdown(path: Path) -> str:
    """A .md/.qmd chapter's text with front matter, comments and ``{{< include >}}`` resolved."""
    text = _COMMENT.sub("", _strip_front_matter(path.read_text())[1])

    def include(m):
        inc = (path.parent / m.group(1)).resolve()
        if not inc.is_file():
            raise BuildError(f"{path}: {{{{< include {m.group(1)} >}}}}: no file {inc}")
        return read_markdown(inc)

    return _INCLUDE.sub(include, text)


def _strip_front_matter(text: str) -> tuple[dict, str]:
    if text.startswith("---\n"):
        end = text.find("\n---", 4)
        if end > 0:
            meta = yaml.safe_load(text[4:end]) or {}
            return meta, text[end + 4 :].lstrip("\n")
    return {}, text


# --------------------------------------------------------------------------- cell options


def split_options(source: str) -> tuple[dict, str]:
    """Quarto ``#|`` options at the top of a code cell, and the source without them."""
    lines = source.splitlines()
    opts_lines = []
    i = 0
    while i < len(lines) and _OPTION_LINE.match(lines[i]):
        opts_lines.append(_OPTION_LINE.match(lines[i]).group(1))
        i += 1
    if not opts_lines:
        return {}, source
    try:
        opts = yaml.safe_load("\n".join(opts_lines)) or {}
    except yaml.YAMLError as exc:
        joined = "\n".join(opts_lines)
        raise BuildError(f"cannot read the #| cell options:\n{joined}\n{exc}") from None
    if not isinstance(opts, dict):
        raise BuildError(f"#| cell options must be 'key: value' lines, got {opts_lines!r}")
    return opts, "\n".join(lines[i:]).lstrip("\n")


def _truthy(v) -> bool:
    return v not in (False, "false", "False", 0)


# --------------------------------------------------------------------------- hashing


def _sha(parts) -> str:
    h = hashlib.sha256()
    for p in parts:
        h.update(p if isinstance(p, bytes) else str(p).encode())
        h.update(b"\0")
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


def package_hash(pkg: Path) -> str:
    files = sorted(p for p in pkg.rglob("*.py") if "__pycache__" not in p.parts)
    return _sha(x for p in files for x in (p.relative_to(pkg).as_posix(), p.read_bytes()))


def data_hash(data_dir: Path, patterns: list[str]) -> str:
    if not data_dir.is_dir():
        return "no-data"
    files = sorted({p for pat in patterns for p in data_dir.glob(pat) if p.is_file()})
    return _sha(x for p in files for x in (p.relative_to(data_dir).as_posix(), p.read_bytes()))


def data_patterns(nb) -> list[str]:
    pats = nb.metadata.get("gensss", {}).get("data", ["**/*.json"])
    return [pats] if isinstance(pats, str) else list(pats)


# --------------------------------------------------------------------------- execution


def _cell_label(nb, index: int) -> str:
    cell = nb.cells[index]
    code_no = sum(1 for c in nb.cells[: index + 1] if c.cell_type == "code")
    opts, src = split_options(cell.source) if cell.cell_type == "code" else ({}, cell.source)
    label = f" ({opts['label']})" if "label" in opts else ""
    head = "\n".join("    " + s for s in src.splitlines()[:6])
    return f"cell {index} (code cell {code_no}){label}:\n{head}"


def execute_notebook(ch: Chapter, scale: str, timeout: int, env_extra: dict, progress=True):
    """Execute one chapter in a fresh kernel; returns (executed notebook, seconds)."""
    from nbclient import NotebookClient
    from nbclient.exceptions import CellExecutionError, CellTimeoutError, DeadKernelError
    from tqdm import tqdm

    nb = nbformat.read(ch.path, as_version=4)
    n_code = sum(1 for c in nb.cells if c.cell_type == "code")
    env = dict(os.environ)
    # The inline backend, named explicitly: an MPLBACKEND=Agg inherited from the shell would
    # make every plt.show() in a chapter display nothing.
    env.update({"GENSSS_SCALE": scale, "JUPYTER_PLATFORM_DIRS": "1",
                "MPLBACKEND": "module://matplotlib_inline.backend_inline"})
    env.update(env_extra)
    bar = tqdm(
        total=n_code,
        desc=f"{ch.rel} [{scale}]",
        unit="cell",
        file=sys.stderr,
        disable=not progress,
        dynamic_ncols=True,
    )
    current = {"index": None}

    def on_start(cell, cell_index, **_):
        current["index"] = cell_index

    def on_done(cell, cell_index, **_):
        bar.update(1)

    client = NotebookClient(
        nb,
        kernel_name=KERNEL,
        timeout=timeout,
        allow_errors=False,
        record_timing=True,
        resources={"metadata": {"path": str(ch.path.parent)}},
        on_cell_start=on_start,
        on_cell_executed=on_done,
    )
    t0 = time.perf_counter()
    try:
        client.execute(env=env)
    except (CellExecutionError, CellTimeoutError, DeadKernelError) as exc:
        where = _cell_label(nb, current["index"]) if current["index"] is not None else "start"
        tb = _ANSI.sub("", str(exc))
        kind = {CellTimeoutError: f"timed out (limit {timeout} s per cell)",
                DeadKernelError: "lost its kernel"}.get(type(exc), "raised")
        raise BuildError(
            f"chapter {ch.rel} {kind} in {where}\n{'-' * 70}\n{tb}\n{'-' * 70}\n"
            f"Fix the chapter or the code it calls; run it alone with "
            f"`python book/build.py --scale {scale} --chapters {ch.stem}`."
        ) from None
    except Exception as exc:  # kernel could not start, and the like
        raise BuildError(
            f"chapter {ch.rel}: could not execute: {type(exc).__name__}: {exc}") from exc
    finally:
        bar.close()
    return nb, time.perf_counter() - t0


# --------------------------------------------------------------------------- bibliography


def parse_bib(paths: list[Path]) -> dict[str, dict]:
    """A small BibTeX reader: enough for author-year citations in the fallback renderer."""
    entries = {}
    for path in paths:
        if not path.is_file():
            continue
        text = path.read_text()
        for m in re.finditer(r"@(\w+)\s*\{\s*([^,\s]+)\s*,", text):
            i, depth = m.end(), 1
            while i < len(text) and depth:
                depth += {"{": 1, "}": -1}.get(text[i], 0)
                i += 1
            body = text[m.end() : i - 1]
            fields = {}
            for fm in re.finditer(r"(\w+)\s*=\s*", body):
                j = fm.end()
                if j < len(body) and body[j] == "{":
                    k, d = j + 1, 1
                    while k < len(body) and d:
                        d += {"{": 1, "}": -1}.get(body[k], 0)
                        k += 1
                    val = body[j + 1 : k - 1]
                elif j < len(body) and body[j] == '"':
                    k = body.find('"', j + 1)
                    val = body[j + 1 : k]
                else:
                    val = re.match(r"[^,\n]*", body[j:]).group(0)
                val = re.sub(r"[{}]", "", " ".join(val.split())).replace("--", "–")
                fields.setdefault(fm.group(1).lower(), _latex_accents(val))
            fields["type"] = m.group(1).lower()
            entries[m.group(2)] = fields
    return entries


_ACCENTS = {('"', "o"): "ö", ('"', "u"): "ü", ('"', "a"): "ä", ('"', "O"): "Ö", ('"', "U"): "Ü",
            ("'", "e"): "é", ("'", "a"): "á", ("`", "e"): "è", ("'", "E"): "É", ("c", "c"): "ç",
            ("'", "o"): "ó", ("'", "i"): "í", ("~", "n"): "ñ"}


def _latex_accents(s: str) -> str:
    """The few TeX accents BibTeX files use (\\"o, \\'e, \\i); the rest is left as it is."""
    s = re.sub(r"\\(['\"`~c])\s*([A-Za-z])", lambda m: _ACCENTS.get((m.group(1), m.group(2)),
                                                                    m.group(2)), s)
    return s.replace("\\i", "ı")


def _last_names(entry) -> list[str]:
    names = [a.strip() for a in entry.get("author", "").split(" and ") if a.strip()]
    return [n.split(",")[0].strip() if "," in n else n.split()[-1] for n in names] or ["Anon."]


def _cite_text(entry, narrative=False) -> str:
    last = _last_names(entry)
    who = last[0] if len(last) == 1 else (
        f"{last[0]} and {last[1]}" if len(last) == 2 else f"{last[0]} et al.")
    year = entry.get("year", "n.d.")
    return f"{who} ({year})" if narrative else f"{who} {year}"


def _reference_html(key, e) -> str:
    parts = [html.escape(e.get("author", "")), f"({html.escape(e.get('year', 'n.d.'))})."]
    parts.append(f"“{html.escape(e.get('title', key))}.”")
    venue = e.get("journal") or e.get("booktitle") or e.get("publisher") or ""
    if venue:
        vol = e.get("volume", "")
        pages = e.get("pages", "")
        parts.append(f"<em>{html.escape(venue)}</em>" + (f" {html.escape(vol)}" if vol else "")
                     + (f": {html.escape(pages)}" if pages else "") + ".")
    if e.get("doi"):
        doi = html.escape(e["doi"])
        parts.append(f'<a href="https://doi.org/{doi}">doi:{doi}</a>')
    elif e.get("url"):
        parts.append(f'<a href="{html.escape(e["url"])}">{html.escape(e["url"])}</a>')
    return f'<li id="ref-{html.escape(key)}">{" ".join(parts)}</li>'


# --------------------------------------------------------------------------- HTML rendering


@dataclass
class Ref:
    page: str
    text: str  # "Figure 1.2"


def _md(text: str) -> str:
    from nbconvert.filters.markdown_mistune import markdown2html_mistune

    return markdown2html_mistune(text)


def _md_inline(text: str) -> str:
    out = _md(text).strip()
    if out.startswith("<p>") and out.endswith("</p>") and out.count("<p>") == 1:
        out = out[3:-4]
    return out


def _figure_number(ch: Chapter, n: int) -> str:
    return f"{ch.number}.{n}" if ch.number is not None else str(n)


def collect_refs(project: Project, notebooks: dict[str, object]) -> dict[str, Ref]:
    refs: dict[str, Ref] = {}
    for ch in project.chapters:
        counts = {"fig": 0, "tbl": 0}
        if ch.is_notebook:
            nb = notebooks[ch.rel]
            for cell in nb.cells:
                if cell.cell_type == "code":
                    opts, _ = split_options(cell.source)
                    label = str(opts.get("label", ""))
                    kind = label.split("-", 1)[0]
                    if kind in counts and _truthy(opts.get("include", True)):
                        counts[kind] += 1
                        word = "Figure" if kind == "fig" else "Table"
                        refs[label] = Ref(ch.page, f"{word} {_figure_number(ch, counts[kind])}")
                elif cell.cell_type == "markdown":
                    _collect_sections(cell.source, ch, refs)
        else:
            _collect_sections(read_markdown(ch.path), ch, refs)
    return refs


def _collect_sections(text, ch, refs):
    for line in text.splitlines():
        m = _HEADING_ATTR.match(line)
        if m:
            for tok in m.group(3).split():
                if tok.startswith("#sec-"):
                    refs[tok[1:]] = Ref(ch.page, f"Section {m.group(2).strip()}")


class MarkdownResolver:
    """Rewrites Quarto markdown (cross-references, citations, heading ids) to plain markdown."""

    def __init__(self, refs: dict[str, Ref], bib: dict[str, dict], page: str, warn):
        self.refs, self.bib, self.page, self.warn = refs, bib, page, warn
        self.cited: list[str] = []

    def _href(self, label):
        r = self.refs[label]
        return f"#{label}" if r.page == self.page else f"{r.page}#{label}"

    def __call__(self, text: str) -> str:
        out_lines = []
        in_fence = False
        for line in text.splitlines():
            if line.lstrip().startswith("```"):
                in_fence = not in_fence
            if in_fence or line.lstrip().startswith("```"):
                out_lines.append(line)
                continue
            m = _HEADING_ATTR.match(line)
            if m:
                level, body, attrs = len(m.group(1)), m.group(2), m.group(3).split()
                ids = [a[1:] for a in attrs if a.startswith("#")]
                idattr = f' id="{html.escape(ids[0])}"' if ids else ""
                inner = _md_inline(self._inline(body))
                out_lines.append(f"<h{level}{idattr}>{inner}</h{level}>")
                continue
            out_lines.append(self._inline(line))
        return "\n".join(out_lines)

    def _inline(self, line: str) -> str:
        def xref(m):
            label = f"{m.group(1).lower()}-{m.group(2)}"
            if label not in self.refs:
                self.warn(f"{self.page}: unresolved cross-reference @{label}")
                return f"**?@{label}**"
            text = self.refs[label].text
            if m.group(1)[0].isupper():
                text = text[0].upper() + text[1:]
            return f"[{text}]({self._href(label)})"

        line = _XREF.sub(xref, line)
        if not self.bib:
            return line

        def group(m):
            keys = re.findall(r"-?@([\w:.\-]*\w)", m.group(1))
            if not all(k in self.bib for k in keys):
                for k in keys:
                    if k not in self.bib:
                        self.warn(f"{self.page}: citation @{k} is not in the bibliography")
                return m.group(0)
            items = []
            for k in keys:
                self._cite(k)
                items.append(f'<a href="#ref-{k}" class="citation">{_cite_text(self.bib[k])}</a>')
            return "(" + "; ".join(items) + ")"

        def bare(m):
            k = m.group(1)
            if k not in self.bib:
                return m.group(0)
            self._cite(k)
            return f'<a href="#ref-{k}" class="citation">{_cite_text(self.bib[k], True)}</a>'

        line = _CITE_GROUP.sub(group, line)
        return _CITE_BARE.sub(bare, line)

    def _cite(self, key):
        if key not in self.cited:
            self.cited.append(key)


def _image_html(output, alt: str) -> str:
    data = output.get("data", {})
    for mime in ("image/png", "image/jpeg"):
        if mime in data:
            b64 = "".join(data[mime]).replace("\n", "") if isinstance(data[mime], list) \
                else str(data[mime]).replace("\n", "")
            return f'<img src="data:{mime};base64,{b64}" alt="{html.escape(alt)}">'
    if "image/svg+xml" in data:
        svg = data["image/svg+xml"]
        return "".join(svg) if isinstance(svg, list) else svg
    return ""


def _table_html(output) -> str:
    data = output.get("data", {})
    if "text/html" in data:
        v = data["text/html"]
        return "".join(v) if isinstance(v, list) else v
    if "text/markdown" in data:
        v = data["text/markdown"]
        return _md("".join(v) if isinstance(v, list) else v)
    if "text/plain" in data:
        v = data["text/plain"]
        return f"<pre>{html.escape(''.join(v) if isinstance(v, list) else v)}</pre>"
    if output.get("output_type") == "stream":
        return f"<pre>{html.escape(output.get('text', ''))}</pre>"
    return ""


def prepare_notebook(nb, ch: Chapter, refs, resolver, warn):
    """Apply the Quarto cell options to a copy of an executed notebook."""
    nb = copy.deepcopy(nb)
    cells = []
    for cell in nb.cells:
        if cell.cell_type == "markdown":
            cell.source = resolver(cell.source)
            cells.append(cell)
            continue
        if cell.cell_type != "code":
            cells.append(cell)
            continue
        opts, src = split_options(cell.source)
        if not _truthy(opts.get("include", True)):
            continue
        cell.source = src
        if not _truthy(opts.get("echo", True)):
            cell.metadata.setdefault("transient", {})["remove_source"] = True
        if not _truthy(opts.get("output", True)):
            cell.outputs = []
        label = str(opts.get("label", ""))
        if label.startswith("fig-"):
            cell.outputs = _wrap_figure(cell.outputs, label, refs[label].text, opts, resolver, warn,
                                        ch)
        elif label.startswith("tbl-"):
            cell.outputs = _wrap_table(cell.outputs, label, refs[label].text, opts, resolver, warn,
                                       ch)
        if not cell.source.strip() and not cell.outputs:
            continue
        cells.append(cell)
    nb.cells = cells
    return nb


def _caption(number_text, opts, key, resolver):
    cap = str(opts.get(key, "")).strip()
    body = _md_inline(resolver(cap)) if cap else ""
    return f'<span class="caption-number">{number_text}:</span> {body}' if body else \
        f'<span class="caption-number">{number_text}</span>'


def _wrap_figure(outputs, label, number_text, opts, resolver, warn, ch):
    alt = str(opts.get("fig-alt", opts.get("fig-cap", label)))
    images, rest, first = [], [], None
    for out in outputs:
        img = _image_html(out, alt) if out.get("output_type") in ("display_data",
                                                                  "execute_result") else ""
        if img:
            first = len(rest) if first is None else first
            images.append(img)
        else:
            rest.append(out)
    if not images:
        warn(f"{ch.rel}: cell {label} made no image")
    fig = (f'<figure id="{html.escape(label)}" class="book-figure">' + "".join(images)
           + f"<figcaption>{_caption(number_text, opts, 'fig-cap', resolver)}</figcaption>"
           + "</figure>")
    node = nbformat.v4.new_output("display_data", data={"text/html": fig})
    rest.insert(first if first is not None else len(rest), node)
    return rest


def _wrap_table(outputs, label, number_text, opts, resolver, warn, ch):
    bodies = [b for b in (_table_html(o) for o in outputs if o.get("output_type") != "error") if b]
    if not bodies:
        warn(f"{ch.rel}: cell {label} made no table output")
    tbl = (f'<figure id="{html.escape(label)}" class="book-table">'
           + f"<figcaption>{_caption(number_text, opts, 'tbl-cap', resolver)}</figcaption>"
           + "".join(bodies) + "</figure>")
    return [nbformat.v4.new_output("display_data", data={"text/html": tbl})]


CSS = """
:root { --fg:#1f2328; --muted:#59636e; --accent:#2f6fb2; --bg:#fff; --side:#f6f8fa; }
* { box-sizing: border-box; }
body { margin:0; font: 16px/1.55 system-ui, -apple-system, "Segoe UI", Roboto, sans-serif;
       color: var(--fg); background: var(--bg); display: flex; }
nav.sidebar { position: sticky; top:0; height:100vh; overflow-y:auto; width: 270px;
              flex: 0 0 270px; background: var(--side); border-right: 1px solid #d8dee4;
              padding: 1.2rem 1rem; font-size: 0.93rem; }
nav.sidebar .book-title { font-weight: 700; font-size: 1.1rem; color: var(--fg);
                          text-decoration: none; display:block; margin-bottom: 1rem; }
nav.sidebar ol { list-style: none; padding: 0; margin: 0; }
nav.sidebar li { margin: 0.15rem 0; }
nav.sidebar li a { color: var(--fg); text-decoration: none; display:block;
                   padding: 0.2rem 0.4rem; border-radius: 4px; }
nav.sidebar li a:hover { background: #eaeef2; }
nav.sidebar li.active a { background: #dde7f3; font-weight: 600; }
nav.sidebar .part { margin-top: 0.8rem; font-weight: 600; color: var(--muted);
                    text-transform: uppercase; font-size: 0.78rem; letter-spacing: .04em; }
nav.sidebar .scale { margin-top: 1.2rem; color: var(--muted); font-size: 0.85rem; }
.chapter-number { color: var(--muted); margin-right: 0.4em; }
main { flex: 1 1 auto; min-width: 0; padding: 1.5rem 2.5rem 3rem; max-width: 1000px; }
a { color: var(--accent); }
h1 { font-size: 2rem; margin-top: 0.5rem; } h2 { margin-top: 2rem; }
.anchor-link { visibility: hidden; text-decoration: none; margin-left: .3em; }
h1:hover .anchor-link, h2:hover .anchor-link, h3:hover .anchor-link { visibility: visible; }
.highlight pre, pre { background: #f6f8fa; padding: 0.7rem 0.9rem; border-radius: 6px;
                      overflow-x: auto; font-size: 0.85rem; line-height: 1.4; }
.output_area pre, .output pre { background: transparent; padding: 0.2rem 0.9rem; }
.output_stderr pre { background: #fff5f5; }
.prompt { display: none; }
img { max-width: 100%; height: auto; }
figure { margin: 1.2rem 0; }
figure.book-figure { text-align: center; }
figcaption { text-align: left; color: var(--fg); font-size: 0.93rem; margin: 0.4rem 0; }
.caption-number { font-weight: 600; }
table { border-collapse: collapse; margin: 0.5rem 0; font-size: 0.9rem; }
th, td { border-bottom: 1px solid #d8dee4; padding: 0.25rem 0.6rem; text-align: right; }
th { border-bottom: 2px solid #8c959f; }
nav.pager { display: flex; justify-content: space-between; margin-top: 3rem;
            border-top: 1px solid #d8dee4; padding-top: 1rem; gap: 1rem; }
nav.pager a { text-decoration: none; }
.notice { background: #fff8c5; border: 1px solid #d4a72c; padding: 0.6rem 0.9rem;
          border-radius: 6px; }
footer { margin-top: 2rem; color: var(--muted); font-size: 0.82rem; }
section.references ol { padding-left: 1.2rem; font-size: 0.92rem; }
"""

MATHJAX = """<script>window.MathJax = {tex: {inlineMath: [['$','$'], ['\\\\(','\\\\)']],
processEscapes: true}};</script>
<script async src="https://cdn.jsdelivr.net/npm/mathjax@3/es5/tex-chtml-full.js"></script>"""


def _chapter_link_text(ch: Chapter) -> str:
    num = f'<span class="chapter-number">{ch.number}</span>' if ch.number is not None else ""
    return num + html.escape(ch.title)


def _sidebar(project: Project, current: Chapter, scale: str) -> str:
    items, part = [], None
    for ch in project.chapters:
        if ch.part != part and ch.part:
            items.append(f'<li class="part">{html.escape(ch.part)}</li>')
        part = ch.part
        cls = ' class="active"' if ch is current else ""
        items.append(f'<li{cls}><a href="{ch.page}">{_chapter_link_text(ch)}</a></li>')
    return (f'<nav class="sidebar"><a class="book-title" href="index.html">'
            f"{html.escape(project.title)}</a><ol>{''.join(items)}</ol>"
            f'<div class="scale">scale: <b>{html.escape(scale)}</b></div></nav>')


def _pager(project: Project, i: int) -> str:
    chs = project.chapters
    prev = (f'<a class="prev" href="{chs[i - 1].page}">← {_chapter_link_text(chs[i - 1])}</a>'
            if i > 0 else "<span></span>")
    nxt = (f'<a class="next" href="{chs[i + 1].page}">{_chapter_link_text(chs[i + 1])} →</a>'
           if i + 1 < len(chs) else "<span></span>")
    return f'<nav class="pager">{prev}{nxt}</nav>'


def _page(project, i, body, scale, stamp, resolver, notice=""):
    ch = project.chapters[i]
    if ch.number is not None:
        body = re.sub(r"(<h1[^>]*>)", rf'\1<span class="chapter-number">{ch.number}</span>',
                      body, count=1)
    refs = ""
    if resolver.cited:
        lis = "".join(_reference_html(k, resolver.bib[k]) for k in resolver.cited)
        refs = f'<section class="references"><h2>References</h2><ol>{lis}</ol></section>'
    if ch.stem == "index":
        toc = "".join(f'<li><a href="{c.page}">{_chapter_link_text(c)}</a></li>'
                      for c in project.chapters if c is not ch)
        body += f'<section class="toc"><h2>Chapters</h2><ul class="toc">{toc}</ul></section>'
    title = html.escape(f"{ch.title} – {project.title}" if ch.stem != "index" else project.title)
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<meta name="gensss-scale" content="{html.escape(scale)}">
<title>{title}</title><link rel="stylesheet" href="style.css">{MATHJAX}</head>
<body>{_sidebar(project, ch, scale)}
<main><article>{notice}{body}{refs}</article>{_pager(project, i)}
<footer>Built {stamp} at scale <b>{html.escape(scale)}</b> by book/build.py
(executed with nbclient, rendered with nbconvert: no <code>quarto</code> command found).
</footer></main></body></html>
"""


def render_nbconvert(project: Project, notebooks: dict, scale: str, dest: Path, warn,
                     notices: dict[str, str]):
    from nbconvert import HTMLExporter
    from pygments.formatters import HtmlFormatter

    exporter = HTMLExporter(template_name="basic", exclude_input_prompt=True,
                            exclude_output_prompt=True)
    refs = collect_refs(project, notebooks)
    bib = parse_bib(project.bibliography)
    stamp = _dt.datetime.now().strftime("%Y-%m-%d %H:%M")
    for i, ch in enumerate(project.chapters):
        resolver = MarkdownResolver(refs, bib, ch.page, warn)
        if ch.is_notebook:
            nb = prepare_notebook(notebooks[ch.rel], ch, refs, resolver, warn)
            body, _ = exporter.from_notebook_node(nb)
        else:
            body = _md(resolver(read_markdown(ch.path)))
        notice = notices.get(ch.rel, "")
        (dest / ch.page).write_text(_page(project, i, body, scale, stamp, resolver, notice))
    css = CSS + HtmlFormatter(style="default").get_style_defs(".highlight")
    (dest / "style.css").write_text(css)


def render_quarto(quarto: str, project: Project, notebooks: dict, scale: str, dest: Path):
    """Stage the executed notebooks in a copy of the project and let Quarto render it."""
    with tempfile.TemporaryDirectory(prefix="gensss-quarto-") as tmp:
        stage = Path(tmp)
        cfg = copy.deepcopy(project.config)
        cfg.setdefault("execute", {})["enabled"] = False
        cfg.setdefault("project", {})["output-dir"] = "_stage_out"
        (stage / "_quarto.yml").write_text(yaml.safe_dump(cfg, sort_keys=False))
        dirs = {Path(c.rel).parent for c in project.chapters}
        dirs |= {b.parent.relative_to(project.root) for b in project.bibliography
                 if b.is_relative_to(project.root)}
        for d in dirs - {Path(".")}:  # chapter folders, with their images and includes
            shutil.copytree(project.root / d, stage / d, dirs_exist_ok=True,
                            ignore=shutil.ignore_patterns(".cache", "*.pyc", "__pycache__"))
        for ch in project.chapters:  # the project root itself: only the listed files
            (stage / ch.rel).parent.mkdir(parents=True, exist_ok=True)
            if ch.is_notebook:
                nbformat.write(notebooks[ch.rel], stage / ch.rel)
            else:
                shutil.copy2(ch.path, stage / ch.rel)
        env = dict(os.environ, GENSSS_SCALE=scale)
        proc = subprocess.run([quarto, "render", str(stage), "--to", "html"], env=env,
                              capture_output=True, text=True)
        if proc.returncode != 0:
            raise BuildError(f"quarto render failed (exit {proc.returncode}):\n"
                             f"{proc.stdout[-4000:]}\n{proc.stderr[-4000:]}")
        shutil.copytree(stage / "_stage_out", dest, dirs_exist_ok=True)


# --------------------------------------------------------------------------- build


def _load_manifest(path: Path) -> dict:
    try:
        m = json.loads(path.read_text())
        return m if m.get("version") == EXEC_VERSION else {"version": EXEC_VERSION, "chapters": {}}
    except (OSError, ValueError):
        return {"version": EXEC_VERSION, "chapters": {}}


def _atomic_write_text(path: Path, text: str):
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def _select(project: Project, names: list[str] | None) -> list[Chapter]:
    if not names:
        return list(project.chapters)
    chosen = []
    for name in names:
        hits = [c for c in project.chapters
                if name in (c.rel, c.stem, c.path.name, str(c.number))]
        if not hits:
            listed = ", ".join(c.stem for c in project.chapters)
            raise BuildError(f"--chapters {name!r} matches no chapter in _quarto.yml ({listed})")
        chosen += [h for h in hits if h not in chosen]
    return chosen


def build(project_dir: Path, scale: str, out: Path, cache: Path | None = None,
          chapters: list[str] | None = None, force=False, renderer="auto",
          timeout: int | None = None, progress=True, log=print,
          pkg: Path | None = None, data_dir: Path | None = None) -> dict:
    project = load_project(project_dir)
    cache = cache or project_dir / "book" / ".cache" / scale
    cache.mkdir(parents=True, exist_ok=True)
    manifest_path = cache / "manifest.json"
    # --force forgets the manifest rather than deleting the folder: --cache may name any
    # folder, and every chapter's entry is rewritten as it runs.
    manifest = {"version": EXEC_VERSION, "chapters": {}} if force else \
        _load_manifest(manifest_path)
    timeout = timeout or DEFAULT_TIMEOUT[scale]
    pkg = pkg or package_dir()
    data_dir = data_dir or pkg.parent / "data-synth" / "cache" / scale
    pkg_h = package_hash(pkg)
    # Recipes are inputs too: a chapter that builds its material on demand only rewrites the
    # sidecar when it runs, so a changed recipe must itself trigger the run.
    recipes_h = data_hash(pkg.parent / "data-synth" / "materials", ["**/*"])
    selected = _select(project, chapters)
    warnings: list[str] = []

    def warn(msg):
        warnings.append(msg)
        print(f"warning: {msg}", file=sys.stderr)

    notebooks, notices, executed, cached, why = {}, {}, [], [], {}
    for ch in project.chapters:
        if not ch.is_notebook:
            continue
        src = nbformat.read(ch.path, as_version=4)
        key = {"notebook": notebook_hash(src), "package": pkg_h, "recipes": recipes_h,
               "scale": scale,
               "data": data_hash(data_dir, data_patterns(src)), "exec": EXEC_VERSION}
        entry = manifest["chapters"].get(ch.rel)
        stored = cache / f"{ch.stem}.ipynb"
        fresh = entry is not None and entry.get("key") == key and stored.is_file()
        if fresh:
            notebooks[ch.rel] = nbformat.read(stored, as_version=4)
            cached.append(ch.rel)
            continue
        if ch not in selected:
            # Outside --chapters: show the last executed version if any, marked as stale.
            if stored.is_file():
                notebooks[ch.rel] = nbformat.read(stored, as_version=4)
                msg = "an earlier build: its inputs changed since"
            else:
                notebooks[ch.rel] = src
                msg = "no build: this page shows the chapter's code without outputs"
            notices[ch.rel] = (f'<p class="notice">This chapter was not executed in this build '
                               f"(--chapters); it comes from {msg}. Run the full build to "
                               "refresh it.</p>")
            continue
        if force:
            why[ch.rel] = "--force"
        elif entry is None or not stored.is_file():
            why[ch.rel] = "not in the cache"
        else:
            why[ch.rel] = "changed: " + ", ".join(
                k for k in key if entry.get("key", {}).get(k) != key[k])
        manifest["chapters"].pop(ch.rel, None)
        _atomic_write_text(manifest_path, json.dumps(manifest, indent=1))
        nb, seconds = execute_notebook(ch, scale, timeout, {}, progress)
        tmp = stored.with_name(stored.name + ".tmp")
        nbformat.write(nb, tmp)
        os.replace(tmp, stored)
        notebooks[ch.rel] = nb
        stamp = _dt.datetime.now().isoformat(timespec="seconds")
        manifest["chapters"][ch.rel] = {"key": key, "seconds": round(seconds, 2),
                                        "executed": stamp}
        _atomic_write_text(manifest_path, json.dumps(manifest, indent=1))
        executed.append(ch.rel)
        log(f"executed {ch.rel} in {seconds:.1f} s ({why[ch.rel]})")
    # Record the data as the executed chapters left it (see "Caching" in the docstring).
    for rel in executed:
        ch = next(c for c in project.chapters if c.rel == rel)
        pats = data_patterns(nbformat.read(ch.path, as_version=4))
        manifest["chapters"][rel]["key"]["data"] = data_hash(data_dir, pats)
    _atomic_write_text(manifest_path, json.dumps(manifest, indent=1))

    quarto = shutil.which("quarto") if renderer in ("auto", "quarto") else None
    if renderer == "quarto" and not quarto:
        raise BuildError("--renderer quarto: no `quarto` command on PATH")
    out = out.resolve()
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
    except BaseException:
        shutil.rmtree(tmp_out, ignore_errors=True)
        raise
    report = {"scale": scale, "out": str(out), "executed": executed, "cached": cached,
              "why": why,
              "renderer": "quarto" if quarto else "nbconvert", "warnings": warnings}
    log(f"book: {len(executed)} executed, {len(cached)} cached, "
        f"rendered with {report['renderer']} -> {out / 'index.html'}")
    return report


# --------------------------------------------------------------------------- strip


def notebooks_with_outputs(folder: Path) -> list[Path]:
    bad = []
    for path in sorted(folder.glob("*.ipynb")):
        nb = nbformat.read(path, as_version=4)
        if any(c.cell_type == "code" and (c.outputs or c.execution_count) for c in nb.cells):
            bad.append(path)
    return bad


def strip_notebook(path: Path) -> bool:
    nb = nbformat.read(path, as_version=4)
    before = nbformat.writes(nb)
    for c in nb.cells:
        if c.cell_type == "code":
            c.outputs, c.execution_count = [], None
        for k in ("execution", "ExecuteTime", "collapsed", "scrolled"):
            c.metadata.pop(k, None)
    after = nbformat.writes(nb)
    if after != before:
        _atomic_write_text(path, after)
        return True
    return False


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
                    help="package whose *.py files are in the cache key (default: gensss)")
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

    if args.strip or args.check_stripped:
        folder = project / "book"
        if args.strip:
            for p in sorted(folder.glob("*.ipynb")):
                if strip_notebook(p):
                    print(f"stripped {p.relative_to(project)}")
            return 0
        bad = notebooks_with_outputs(folder)
        for p in bad:
            print(f"{p.relative_to(project)} holds outputs: run python book/build.py --strip",
                  file=sys.stderr)
        return 1 if bad else 0

    scale = args.scale or os.environ.get("GENSSS_SCALE", "").strip() or DEFAULT_SCALE
    if scale not in SCALES:
        print(f"error: GENSSS_SCALE={scale!r} is not one of {', '.join(SCALES)}", file=sys.stderr)
        return 2
    out = args.out if args.out is not None else project / "_book"
    try:
        report = build(project, scale, out, cache=args.cache, chapters=args.chapters,
                       force=args.force, renderer=args.renderer, timeout=args.timeout,
                       progress=not args.no_progress, pkg=args.package_dir,
                       data_dir=args.data_dir)
    except BuildError as exc:
        print(f"\nbook build failed: {exc}", file=sys.stderr)
        return 1
    if args.report:
        args.report.write_text(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
