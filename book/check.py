#!/usr/bin/env python
"""Open every page of a built book in headless Chromium and fail on what a reader would see.

Usage::

    python book/check.py [_book] [--chromium /usr/bin/chromium] [--no-screenshots]

For each ``*.html`` (outside ``_check/``) it fails on: an image that does not load, a console
error or uncaught exception, a request that fails or leaves the machine (the book must work
offline: no CDN), a link to a missing page or to a missing ``#id`` (cross-references and
citations are links), an unresolved Quarto reference (``?@label``, or ``@fig-…``,
``@tbl-…``, ``@sec-…`` left as text), maths MathJax did not
typeset (TeX delimiters left in the text, or a MathJax error) or TeX markup written without
delimiters (``A_{x - d}``, ``e^{a}``, ``\\sqrt``: shown as typed), and content wider than its
column that neither wraps nor scrolls inside an ``overflow`` box, or a table mostly of text
that scrolls sideways (only numbers may: text can wrap). It saves a full-page
screenshot per page to ``_check/<page>.png`` and exits 1 listing the problems.

Chromium is Debian's ``chromium`` driven through Playwright (the ``playwright`` package
from PyPI, which downloads no browser: it is given the executable).
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path
from urllib.parse import unquote, urlsplit

FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-quic"]

#: TeX markup written without delimiters (``A_{x - d}``, ``e^{a}``, ``\\sqrt``); the same regex in
#: JavaScript (the page's text) and Python (tests of the notebooks' own Markdown).
PLAIN_TEX = r"[\w)'][_^]\{[^}]*\}|\\(?:frac|sqrt|sum|int|cdot|pm|sigma|alpha|mathrm|lVert|rVert)\b"

# Runs in the page once MathJax (if any) has finished. Returns what Python checks.
PROBE = r"""async () => {
  if (window.MathJax && MathJax.startup) await MathJax.startup.promise;
  await Promise.all([...document.images].map(i => i.decode().catch(() => null)));
  const main = document.querySelector('main') || document.body;
  const col = main.getBoundingClientRect();
  const pad = parseFloat(getComputedStyle(main).paddingRight) || 0;
  const right = col.right - pad + 1;
  const clipped = el => {  // inside a box that scrolls or clips horizontally
    for (let p = el.parentElement; p && p !== main; p = p.parentElement)
      if (['auto', 'scroll', 'hidden'].includes(getComputedStyle(p).overflowX)) return true;
    return false;
  };
  const wide = [];
  for (const el of main.querySelectorAll('*')) {
    const r = el.getBoundingClientRect();
    if (r.width && r.right > right && !clipped(el) && !wide.some(w => w.el.contains(el)))
      wide.push({el, text: `<${el.tagName.toLowerCase()} class="${el.className}"> ` +
                 `${Math.round(r.right - right)} px past the column: ` +
                 el.textContent.replace(/\s+/g, ' ').trim().slice(0, 60)});
  }
  // a table of text that scrolls sideways: its scrollbar is at its foot, often a screen below
  const textwide = [...main.querySelectorAll('table')].filter(t => {
    const cells = [...t.querySelectorAll('td')];
    return t.getBoundingClientRect().right > right && 2 * cells.filter(
      c => !c.classList.contains('num') && c.textContent.trim()).length > cells.length;
  }).map(t => `${Math.round(t.getBoundingClientRect().right - right)} px past the column: ` +
         t.textContent.replace(/\s+/g, ' ').trim().slice(0, 60));
  const tex = [], raw = [], plain = [];
  const PLAIN_TEX = /__PLAIN_TEX__/;
  const walker = document.createTreeWalker(document.body, NodeFilter.SHOW_TEXT);
  for (let n; (n = walker.nextNode());) {
    if (n.parentElement.closest('pre, code, script, style, mjx-container, .highlight')) continue;
    const m = n.textContent.match(/\$[^$\s][^$]*\$|\\\(|\\\[|\\begin\{|\$\$/);
    if (m) tex.push(m[0].slice(0, 60));
    // TeX markup with no delimiters at all (A_{x - d}, e^{a}, \sqrt{..}): shown as typed
    const p = n.textContent.match(PLAIN_TEX);
    if (p) plain.push(p[0].slice(0, 60));
    // a reference the builder never saw (e.g. in a cell's Markdown output) stays raw text
    raw.push(...[...n.textContent.matchAll(/(?<![\w?@])@(?:fig|tbl|sec)-[\w-]+/g)].map(r => r[0]));
  }
  return {
    images: [...document.images].filter(i => !(i.complete && i.naturalWidth > 0))
      .map(i => (i.getAttribute('src') || '').slice(0, 80)),
    links: [...document.querySelectorAll('a[href]')].map(a => a.href),
    ids: [...document.querySelectorAll('[id]')].map(e => e.id),
    unresolved: [...document.body.innerText.matchAll(/\?@[\w-]+/g)].map(m => m[0]).concat(raw),
    math: document.querySelectorAll('mjx-container').length,
    matherrors: [...document.querySelectorAll('mjx-merror')].map(e => e.textContent),
    tex, plain, wide: wide.map(w => w.text), textwide,
  };
}""".replace("__PLAIN_TEX__", PLAIN_TEX)


def check_site(site: Path, chromium: str, screenshots=True) -> tuple[list[str], int]:
    """Problems found in the book at ``site``, and the number of pages checked."""
    from playwright.sync_api import sync_playwright

    site = site.resolve()
    pages = sorted(p for p in site.rglob("*.html") if "_check" not in p.relative_to(site).parts)
    if not pages:
        return [f"{site}: no HTML pages"], 0
    shots = site / "_check"
    if screenshots:
        shutil.rmtree(shots, ignore_errors=True)
        shots.mkdir()
    problems, ids, links = [], {}, []
    # Playwright gives each launch a fresh temporary profile (the --user-data-dir).
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=chromium, args=FLAGS)
        page = browser.new_page(viewport={"width": 1280, "height": 900})
        current = {}

        def report(msg):
            problems.append(f"{current['name']}: {msg}")

        def route(r):  # offline: anything but a local file is a problem and is refused
            if not r.request.url.startswith(("file:", "data:", "about:")):
                report(f"requests {r.request.url} (the book must not need the network)")
                return r.abort()
            return r.continue_()

        page.route("**/*", route)
        page.on("console", lambda m: m.type == "error" and report(f"console error: {m.text}"))
        page.on("pageerror", lambda e: report(f"uncaught exception: {e}"))
        page.on("requestfailed", lambda r: r.url.startswith("file:") and report(
            f"failed to load {r.url[len(site.as_uri()):]} ({r.failure})"))
        for path in pages:
            current["name"] = name = path.relative_to(site).as_posix()
            page.goto(path.as_uri(), wait_until="load")
            got = page.evaluate(PROBE)
            ids[path] = set(got["ids"])
            links += [(name, href) for href in got["links"]]
            for src in got["images"]:
                report(f"image does not load: {src}")
            for ref in got["unresolved"]:
                report(f"unresolved cross-reference {ref}")
            for err in got["matherrors"]:
                report(f"MathJax error: {err}")
            for tex in got["tex"]:
                report(f"maths left untypeset: {tex!r}")
            for tex in got["plain"]:
                report(f"maths written as plain text (no $...$): {tex!r}")
            for wide in got["wide"]:
                report(f"wider than its column: {wide}")
            for wide in got["textwide"]:
                report(f"a table of text wider than its column (let its cells wrap): {wide}")
            if screenshots:
                page.screenshot(path=str(shots / (name.replace("/", "__") + ".png")),
                                full_page=True)
        browser.close()
    for name, href in links:  # after all pages, so that every page's ids are known
        url = urlsplit(href)
        if url.scheme != "file":
            continue  # http(s) links are for the reader; the book itself loads none
        target = Path(unquote(url.path))
        if not target.exists():
            problems.append(f"{name}: broken link {href} (no file {target})")
        elif url.fragment and target in ids and unquote(url.fragment) not in ids[target]:
            problems.append(f"{name}: broken link {href} (no id {url.fragment!r} there)")
    return problems, len(pages)


def find_chromium(given: str | None = None) -> str | None:
    return given or next(filter(None, map(shutil.which, ("chromium", "chromium-browser"))), None)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("site", nargs="?", type=Path, default=Path(__file__).parents[1] / "_book")
    ap.add_argument("--chromium", help="the browser (default: chromium on PATH)")
    ap.add_argument("--no-screenshots", action="store_true")
    args = ap.parse_args(argv)
    chromium = find_chromium(args.chromium)
    if not chromium:
        print("error: no chromium on PATH (Debian: apt-get install -y chromium)", file=sys.stderr)
        return 2
    if not (args.site / "index.html").is_file():
        print(f"error: {args.site} holds no built book (run make book)", file=sys.stderr)
        return 2
    problems, n = check_site(args.site, chromium, not args.no_screenshots)
    for p in problems:
        print(p, file=sys.stderr)
    shots = "" if args.no_screenshots else f"; screenshots in {args.site / '_check'}"
    print(f"check-book: {n} pages, {len(problems)} problems{shots}")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
