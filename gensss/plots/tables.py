"""Tables: records as Markdown pipe tables (the book shows tables as Markdown)."""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence


def markdown_table(rows: Sequence[Mapping], columns: Sequence[str] | None = None, *,
                   by: str | None = None) -> str:
    """A list of records as a Markdown pipe table (the book shows tables as Markdown, so it
    needs no pandas). Values are printed with ``str``; ``|`` in a value is escaped.

    ``by``: transposed, one column per record headed by its value of ``by`` (right-aligned),
    one row per other field (``columns`` selects and orders them): for a few records of many
    fields, as four materials with 19 fields, a table that ran off the page while its
    transpose fits."""
    rows = list(rows)
    if by is not None:
        if missing := [i for i, r in enumerate(rows) if by not in r]:
            raise ValueError(f"markdown_table(by={by!r}): record(s) {missing} have no {by!r}")
        fields = [c for c in (columns or dict.fromkeys(k for r in rows for k in r)) if c != by]
        return _pipe_table([by, *(r[by] for r in rows)],
                           [[f, *(r.get(f) for r in rows)] for f in fields], right=True)
    cols = list(columns) if columns is not None else (list(rows[0]) if rows else [])
    return _pipe_table(cols, [[r.get(c) for c in cols] for r in rows])


#: Spaces a cell must not break at: around = and ±, before % and ×, after × before a
#: number ("K =" and "10", "+0.01 ±" and "0.02" stood on two lines in narrow columns).
_GLUE = re.compile(r" (?=[=±]|%|×)|(?<=[=±]) |(?<=×) (?=\d)")
_MATH = re.compile(r"(\$[^$]*\$)")


def _glued(text: str) -> str:
    """``text`` with :data:`_GLUE`'s spaces made non-breaking, outside $maths$."""
    parts = _MATH.split(text)
    parts[::2] = [_GLUE.sub("\u00a0", q) for q in parts[::2]]
    return "".join(parts)


def _pipe_table(head: list, body: list[list], right=False) -> str:
    """``right``: every column after the first right-aligned (a transposed table's columns
    are records whose cells mix numbers and short text)."""
    def line(values):
        return "| " + " | ".join(_glued(("" if v is None else str(v)).replace("|", "\\|")
                                        .replace("\n", " ")) for v in values) + " |"

    rule = ["---"] * bool(head) + ["---:" if right else "---"] * (len(head) - 1)
    return "\n".join([line(head), "|" + "|".join(rule) + "|", *map(line, body)])
