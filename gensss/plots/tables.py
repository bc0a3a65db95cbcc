"""Text: records as Markdown pipe tables and prose as Markdown (the book shows both as
Markdown), with the data sets' names written as words, as the figures write them
(:func:`readable`), a signed zero without its sign and infinity as ∞."""

from __future__ import annotations

import functools
import re
from collections.abc import Iterable, Mapping, Sequence

from ._style import material_label


def markdown_table(rows: Sequence[Mapping], columns: Sequence[str] | None = None, *,
                   by: str | None = None) -> str:
    """A list of records as a Markdown pipe table (the book shows tables as Markdown, so it
    needs no pandas). Values are printed with ``str``, then written as :func:`cell` does:
    ``|`` escaped, the values of a ``material`` column and the recipes' names as words.

    ``by``: transposed, one column per record headed by its value of ``by`` (right-aligned),
    one row per other field (``columns`` selects and orders them): for a few records of many
    fields, as four materials with 19 fields, a table that ran off the page while its
    transpose fits."""
    rows = list(rows)
    names = {str(r["material"]) for r in rows if r.get("material") is not None}
    if by is not None:
        if missing := [i for i, r in enumerate(rows) if by not in r]:
            raise ValueError(f"markdown_table(by={by!r}): record(s) {missing} have no {by!r}")
        fields = [c for c in (columns or dict.fromkeys(k for r in rows for k in r)) if c != by]
        return _pipe_table([by, *(r[by] for r in rows)],
                           [[f, *(r.get(f) for r in rows)] for f in fields], names, right=True)
    cols = list(columns) if columns is not None else (list(rows[0]) if rows else [])
    return _pipe_table(cols, [[r.get(c) for c in cols] for r in rows], names)


#: Spaces a cell must not break at: around = and ±, before % and ×, after × before a
#: number ("K =" and "10", "+0.01 ±" and "0.02" stood on two lines in narrow columns).
_GLUE = re.compile(r" (?=[=±]|%|×)|(?<=[=±]) |(?<=×) (?=\d)")
_MATH = re.compile(r"(\$[^$]*\$)")


def _glued(text: str) -> str:
    """``text`` with :data:`_GLUE`'s spaces made non-breaking, outside $maths$."""
    parts = _MATH.split(text)
    parts[::2] = [_GLUE.sub("\u00a0", q) for q in parts[::2]]
    return "".join(parts)


def _pipe_table(head: list, body: list[list], names=(), right=False) -> str:
    """``right``: every column after the first right-aligned (a transposed table's columns
    are records whose cells mix numbers and short text)."""
    def line(values):
        return "| " + " | ".join(cell(v, names) for v in values) + " |"

    rule = ["---"] * bool(head) + ["---:" if right else "---"] * (len(head) - 1)
    return "\n".join([line(head), "|" + "|".join(rule) + "|", *map(line, body)])


#: A zero with a sign ("-0.0 %", "+0.00 ± 0.01"): rounding kept the sign of a tiny value.
_SIGNED_ZERO = re.compile(r"(?<![\w.])[-−+](0(?:\.0+)?)(?![\d.eE])")
_INF = re.compile(r"(?<![\w.])([-−]?)inf(?!\w)")
#: Where a name stays itself: `code` and $maths$.
_VERBATIM = re.compile(r"(`[^`]*`|\$[^$]*\$)")


def numbers(values: Iterable, digits: int = 3) -> list[str]:
    """Numbers that share a table column, all in one format with ``digits`` significant
    digits: scientific ("9.64e-05") for all where any nonzero one is below 1e-3 or at least
    10^digits, else fixed ("0.00131", "12.0"); NaN and inf as :func:`cell` writes them.
    (Cell by cell, "9.64e-05" stood beside "0.000131" in one column.)"""
    import math

    v = [float(x) for x in values]
    mags = [abs(x) for x in v if math.isfinite(x) and x != 0]
    sci = bool(mags) and (min(mags) < 1e-3 or max(mags) >= 10 ** digits)
    return [cell(x) if not math.isfinite(x) else f"{x:.{digits - 1}e}" if sci
            else f"{x:#.{digits}g}" for x in v]


def span(values: Iterable, fmt: str = ".3g", unit: str = "") -> str:
    """The range of ``values`` as prose writes it, "0.47–2.11 s", or one value where both
    ends print alike ("4.2–4.2 times" read as a bug)."""
    v = [float(x) for x in values]
    if not v:
        raise ValueError("span: no values")
    lo, hi = format(min(v), fmt), format(max(v), fmt)
    return (lo if lo == hi else f"{lo}–{hi}") + unit


def cell(value, names: Iterable[str] = ()) -> str:
    """One table cell as the book writes it: :func:`readable` (``names`` with the recipes'),
    a signed zero as 0 ("-0.0 %" -> "0.0 %"), ``inf`` as ∞, ``|`` escaped, on one line, and
    not broken inside "K = 10", "+0.01 ± 0.02" or "5 %"."""
    text = _SIGNED_ZERO.sub(r"\1", "" if value is None else str(value))
    text = _INF.sub(lambda m: ("−" if m.group(1) else "") + "∞", text)
    return _glued(readable(text, names).replace("|", "\\|").replace("\n", " "))


@functools.cache
def _recipe_names() -> tuple[str, ...]:
    from ..synth.recipes import RecipeError, list_materials

    try:
        return tuple(list_materials())
    except RecipeError:  # an installed package without the recipe folder: none to know
        return ()


def readable(text: str, names: Iterable[str] = ()) -> str:
    """``text`` with the data sets' names (the recipes' and ``names``) written as
    :func:`material_label` writes them ("blue_wax" -> "blue wax"), as the figures do; not in
    `code` or $maths$, quotes, a link's fragment, nor a path or file name
    ("cache/blue_wax.npy" stays)."""
    known = sorted({n for n in (*_recipe_names(), *names) if "_" in n}, key=len, reverse=True)
    if not known:
        return text
    # not after a path's / or a link's #, nor quoted ('blue_wax' is the name as code)
    word = re.compile(r"(?<![\w/.\-#'\"])(" + "|".join(map(re.escape, known))
                      + r")(?![\w/\"]|'(?!s\b)|\.\w)")
    parts = _VERBATIM.split(text)
    parts[::2] = [word.sub(lambda m: material_label(m.group(1)), q) for q in parts[::2]]
    return "".join(parts)


def Markdown(text: str):  # noqa: N802 -- stands in for IPython's class of the same name
    """IPython's ``Markdown`` of ``text`` as :func:`readable` writes it: what a chapter
    displays as its prose names the materials as its figures and tables do."""
    from IPython.display import Markdown as _Markdown

    return _Markdown(readable(text))


#: The transformations' genes as the book writes them: maths where a gene is a symbol, and
#: the window's range with its unit.
_GENES = {"alpha": r"$\alpha$", "beta": r"$\beta$", "log10_alpha": r"$\log_{10}\alpha$",
          "log10_beta": r"$\log_{10}\beta$"}


def genes(names: Sequence[str], values: Iterable, digits: int = 4) -> str:
    """Genes as prose, "$\\alpha$ = 0.9999, range = 16.32 texels" (``digits`` significant
    digits); a name the table does not know stays as it is."""
    values = list(values)
    if len(values) != len(names):
        raise ValueError(f"genes: {len(values)} values for the {len(names)} genes {names}")
    return ", ".join(f"{_GENES.get(n, n)} = {float(v):.{digits}g}" + (" texels" if n == "range"
                                                                      else "")
                     for n, v in zip(names, values, strict=True))
