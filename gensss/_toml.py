"""Strict checks shared by the project's readable TOML files (material recipes in
``data-synth/materials``, scenes in ``data-synth/scenes``): every error names the file and
the key, through the caller's own error class."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

__all__ = ["number", "check_sections"]

ErrorFor = Callable[[Any, str, str], Exception]   # (path, key, message) -> the error to raise


def number(err: ErrorFor, path, key: str, v: Any, *, lo=None, lo_open: bool = False,
           hi=None, hi_open: bool = False, integer: bool = False):
    """``v`` if it is a finite number (an integer with ``integer``) within the bounds (open
    with ``lo_open``/``hi_open``), else ``err(path, key, ...)`` raised; booleans are not
    numbers."""
    ok = isinstance(v, int) if integer else isinstance(v, int | float)
    if isinstance(v, bool) or not ok:
        raise err(path, key, f"must be {'an integer' if integer else 'a number'}, got {v!r}")
    if not math.isfinite(v):
        raise err(path, key, f"must be finite, got {v!r}")
    if lo is not None and (v <= lo if lo_open else v < lo):
        raise err(path, key, f"must be {'>' if lo_open else '>='} {lo}, got {v!r}")
    if hi is not None and (v >= hi if hi_open else v > hi):
        raise err(path, key, f"must be {'<' if hi_open else '<='} {hi}, got {v!r}")
    return v


def check_sections(err: ErrorFor, path, spec: Mapping, sections: Mapping[str, set]) -> None:
    """Each ``[section]`` present in ``spec`` is a table holding only its known keys."""
    for sec, keys in sections.items():
        if sec in spec:
            if not isinstance(spec[sec], dict):
                raise err(path, sec, "must be a table")
            for k in spec[sec]:
                if k not in keys:
                    raise err(path, f"{sec}.{k}", f"unknown key (allowed: "
                              f"{', '.join(sorted(keys))})")
