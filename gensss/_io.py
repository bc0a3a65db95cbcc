"""File helpers shared by data, models and the synthetic lab: atomic writes, checks, hashes."""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path

__all__ = ["atomic_write", "check_output_dir", "sha256_file", "publish_mode"]


def publish_mode(path: str | os.PathLike) -> None:
    """Give a temporary file (mkstemp makes it 0600) the mode a plain open() would: 0666 less
    the umask, so the renamed result is as readable as any other file the user writes."""
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(path, 0o666 & ~umask)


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
        publish_mode(tmp)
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
