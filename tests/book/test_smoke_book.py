"""The real book: every chapter of _quarto.yml built at smoke scale, and the browser check
of it. (Its own file, collected early, so that under pytest-xdist its minutes of chapters
start while the other worker runs the experiment tests whose results it shares.)"""

from __future__ import annotations

import re

import nbformat
import pytest
from book_testing import ROOT, build_mod, check_mod, chromium_or_skip, run_build

pytestmark = pytest.mark.book


@pytest.fixture(scope="module")
def smoke_book(tmp_path_factory, smoke_results):
    """The real book at smoke scale, built once: (project, folder). It shares the smoke
    experiment tests' result cache (:func:`conftest.smoke_results`), as a reader's
    ``make book`` shares data-synth/cache with the experiments run before it."""
    if not (ROOT / "gensss" / "experiments" / "method.py").is_file():
        pytest.skip("gensss.experiments.method (chapter 1's computation) not written yet")
    tmp = tmp_path_factory.mktemp("smoke")
    _, rep = run_build("--project", str(ROOT), "--out", str(tmp / "_book"),
                       "--cache", str(tmp / "cache"), "--renderer", "nbconvert",
                       env={"GENSSS_RESULT_CACHE": str(smoke_results)})
    assert rep["warnings"] == []
    return build_mod.load_project(ROOT), tmp / "_book"


def test_real_book_smoke(smoke_book):
    """Every chapter of _quarto.yml at smoke scale: figures, captions, no warnings."""
    project, out = smoke_book
    assert (out / "index.html").is_file() and (out / "reproduce.html").is_file()
    for ch in project.chapters:
        if not ch.is_notebook:
            continue
        page = (out / ch.page).read_text()
        n_fig = sum(1 for c in nbformat.read(ch.path, as_version=4).cells
                    if c.cell_type == "code" and "#| label: fig-" in c.source)
        assert len(re.findall(r'<img[^>]+src="data:image/png;base64,', page)) >= n_fig
        for k in range(1, n_fig + 1):
            assert f"Figure {ch.number}.{k}:" in page
        assert "scale: <b>smoke</b>" in page


def test_browser_check_passes_on_smoke_book(smoke_book):
    """make check-book on the smoke book: every page loads clean (screenshots: see below)."""
    chromium = chromium_or_skip()
    _, out = smoke_book
    # Full-page screenshots of 14 long pages cost ~12 s here; the next test takes its own.
    problems, n = check_mod.check_site(out, chromium, screenshots=False)
    assert problems == []
    assert n == len(list(out.glob("*.html"))) >= 14
