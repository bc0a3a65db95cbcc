"""The book's chapters as a reader meets them: each opens with what it shows, displays its
settings note, and (the comparison chapters) closes with what it found.

Checked statically on the stored notebooks: Jupyter displays a cell's value only when its
last statement is an expression (not followed by ``;``), so a note built anywhere else in
the first code cell never appears (chapters 7-11 had exactly that bug).
"""

import ast
import json
from pathlib import Path

import pytest

BOOK = Path(__file__).resolve().parents[1] / "book"
CHAPTERS = sorted(BOOK.glob("[0-9][0-9]-*.ipynb"))
#: Chapters whose first cell must show ``settings_note(section, scale)``.
NOTE_SECTION = {"04-transformation-search": "search", "05-table2": "table2",
                "06-baselines": "comparison", "07-k-sweep": "comparison",
                "08-responses": "comparison", "09-storage": "comparison",
                "10-homogeneous": "comparison", "11-cost": "comparison",
                "12-rendering": "render", "13-render-times": "render",
                "14-renders": "render",
                "15-when-gensss-wins": "when"}
#: The comparison chapters: their numbers and verdicts come from ``findings``.
COMPARISON = ("06-baselines", "07-k-sweep", "08-responses", "09-storage", "10-homogeneous",
              "11-cost", "15-when-gensss-wins")


def _cells(path):
    return json.loads(path.read_text())["cells"]


def _code(cells):
    return ["".join(c["source"]) for c in cells if c["cell_type"] == "code"]


def _displayed(src: str) -> ast.expr | None:
    """The expression a code cell displays (its last statement), or None."""
    body = ast.parse(src).body
    last_line = [ln for ln in src.rstrip().splitlines() if ln.strip()][-1]
    if not body or not isinstance(body[-1], ast.Expr) or last_line.rstrip().endswith(";"):
        return None
    return body[-1].value


def test_chapters_found():
    assert len(CHAPTERS) >= 11
    assert set(NOTE_SECTION) | set(COMPARISON) <= {p.stem for p in CHAPTERS}


@pytest.mark.parametrize("path", CHAPTERS, ids=lambda p: p.stem)
def test_opens_with_a_title_and_what_it_shows(path):
    first = _cells(path)[0]
    assert first["cell_type"] == "markdown"
    text = "".join(first["source"])
    assert text.startswith("# ") and len(text.split("\n", 1)[1].strip()) > 80, path.name


@pytest.mark.parametrize("path", CHAPTERS, ids=lambda p: p.stem)
def test_first_code_cell_displays_its_note(path):
    src = _code(_cells(path))[0]
    shown = _displayed(src)
    assert isinstance(shown, ast.Call) and getattr(shown.func, "id", None) == "Markdown", (
        f"{path.name}: the first code cell's last statement must be Markdown(...), or its "
        "note is never shown")
    if path.stem in NOTE_SECTION:
        call = shown.args[0] if shown.args else None
        assert (isinstance(call, ast.Call) and getattr(call.func, "id", None) == "settings_note"
                and isinstance(call.args[0], ast.Constant)
                and call.args[0].value == NOTE_SECTION[path.stem]), (
            f"{path.name}: the note must be settings_note({NOTE_SECTION[path.stem]!r}, scale)")


@pytest.mark.parametrize("stem", COMPARISON)
def test_comparison_chapter_reads_findings_and_closes_with_them(stem):
    cells = _cells(BOOK / f"{stem}.ipynb")
    code = _code(cells)
    assert ".findings(scale)" in code[0], f"{stem}: the first cell must call findings(scale)"
    # no verdict is recomputed in a cell: the thresholds live in the findings functions
    for src in code:
        assert "1e-8" not in src and "1e-9" not in src and "1e-12" not in src and (
            "0.25" not in src), f"{stem}: a threshold in a cell:\n{src}"
    last = cells[-1]
    assert last["cell_type"] == "code", f"{stem} must close with what it found"
    shown = _displayed("".join(last["source"]))
    assert isinstance(shown, ast.Call) and getattr(shown.func, "id", None) == "Markdown"


def test_settings_notes_render():
    """Every note the chapters show is built from the settings at each scale."""
    from gensss.experiments.settings import settings_note
    from gensss.scale import SCALES

    for sc in SCALES:
        for section in set(NOTE_SECTION.values()):
            note = settings_note(section, sc)
            assert note.startswith(f"Scale **{sc}**") and len(note) > 100
    with pytest.raises(ValueError, match="no settings note"):
        settings_note("nope", "smoke")


def test_maths_in_the_chapters_text_is_delimited():
    """TeX markup outside ``$...$`` reaches the reader as typed (chapter 12 showed
    "A_{x_o − d}", chapter 15 "e^{±a}"): the chapters' Markdown and captions, and the
    preface, hold none. The browser check looks for the same in every built page (the
    Markdown cells display included)."""
    import re

    from book_testing import build_mod, check_mod

    texts = [("index.md", (BOOK / "index.md").read_text())]
    for path in CHAPTERS:
        for c in _cells(path):
            src = "".join(c["source"])
            if c["cell_type"] == "markdown":
                texts.append((path.name, src))
            else:
                opts = build_mod.split_options(src)[0]
                texts += [(path.name, str(opts[k])) for k in ("fig-cap", "tbl-cap") if k in opts]
    found = []
    for name, text in texts:
        text = re.sub(r"\$\$.*?\$\$|\$[^$\n]+\$|`[^`\n]*`", "", text, flags=re.S)
        found += [(name, m.group(0)) for m in re.finditer(check_mod.PLAIN_TEX, text)]
    assert not found, found


def test_a_shared_settings_note_is_printed_open_once():
    """The comparison chapters (and the render chapters) share their settings: the first of
    each prints the note, the rest fold it (the same paragraph read six times over), and a
    folded note still holds the whole note."""
    from gensss.experiments.settings import settings_note

    for section in ("comparison", "render"):
        users = [p for p in CHAPTERS if NOTE_SECTION.get(p.stem) == section]
        folded = [p.stem for p in users if "folded=True" in _code(_cells(p))[0]]
        assert folded == [p.stem for p in users[1:]], (section, folded)
        note, box = settings_note(section, "smoke"), settings_note(section, "smoke", folded=True)
        assert box.startswith("<details><summary>Settings at scale smoke") and note in box
        assert box.endswith("\n\n</details>")
    with pytest.raises(ValueError, match="belongs to one chapter"):
        settings_note("table2", "smoke", folded=True)
