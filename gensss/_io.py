"""File helpers shared by data, models and the synthetic lab: atomic writes, checks, hashes."""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path

__all__ = ["atomic_write", "check_output_dir", "sha256_file"]


def check_output_dir(path: str | os.PathLike) -> Path:
    """Raise a clear error if the directory that should hold ``path`` does not exist."""
    p = Path(path)
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise FileNotFoundError(f"output directory {parent} does not exist (for {p}); create "
                                "it first")
    return p


def atomic_write(path: str | os.PathLike, payload: bytes) -> Path:
    """Write bytes to ``path`` through a temporary file in the same directory and a rename,
    so a reader never sees a half-written file."""
    p = check_output_dir(path)
    fd, tmp = tempfile.mkstemp(prefix=p.name + ".", suffix=".part", dir=p.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(payload)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, p)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return p


def sha256_file(path: str | os.PathLike, chunk: int = 1 << 24) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while True:
            b = f.read(chunk)
            if not b:
                break
            h.update(b)
    return h.hexdigest()
