"""Tables: records as Markdown pipe tables (the book shows tables as Markdown)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any


def markdown_table(rows: Sequence[Mapping], columns: Sequence[str] | None = None) -> str:
    """A list of records as a Markdown pipe table (the book shows tables as Markdown, so it
    needs no pandas). Values are printed with ``str``; ``|`` in a value is escaped."""
    rows = list(rows)
    cols = list(columns) if columns is not None else (list(rows[0]) if rows else [])

    def cell(v: Any) -> str:
        return ("" if v is None else str(v)).replace("|", "\\|").replace("\n", " ")

    out = ["| " + " | ".join(cell(c) for c in cols) + " |",
           "|" + "|".join("---" for _ in cols) + "|"]
    out += ["| " + " | ".join(cell(r.get(c)) for c in cols) + " |" for r in rows]
    return "\n".join(out)
