"""The Representation protocol every model follows, and its file format.

Every representation (GenSSS and each baseline) is fitted from a :class:`ScatteringData`,
reconstructs rows of R'(x_i, d), counts its storage as the paper does (every stored scalar a
double), saves to and loads from a ``.npz`` with a JSON header carrying a format version, and
records its fit time. The renderer and the experiments only talk to this protocol.
"""

from __future__ import annotations

import io
import json
import os
import zipfile
from pathlib import Path
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np

from ._io import atomic_write, check_output_dir

__all__ = ["Representation", "BaseRepresentation", "load_model", "REGISTRY", "check_rows"]

#: kind -> class, filled by subclassing :class:`BaseRepresentation`.
REGISTRY: dict[str, type[BaseRepresentation]] = {}


@runtime_checkable
class Representation(Protocol):
    """What the renderer and experiments rely on."""

    kind: str
    width: int
    height: int
    kernel: int
    fit_seconds: float

    def reconstruct(self, rows: Any = None) -> np.ndarray:
        """(3, n_rows, D) in the units of the fitted data; all N rows when ``rows`` is None."""

    def storage_bytes(self) -> int:
        """Bytes as the paper counts them (every stored scalar a double)."""

    def save(self, path: str | os.PathLike) -> Path: ...


def check_rows(rows: Any, n: int) -> np.ndarray:
    """Normalize a row selection (None, slice, int array, bool mask) to int indices."""
    if rows is None:
        return np.arange(n)
    if isinstance(rows, slice):
        return np.arange(n)[rows]
    r = np.asarray(rows)
    if r.dtype == np.bool_:
        if r.shape != (n,):
            raise ValueError(f"rows: a boolean mask must have shape ({n},), got {r.shape}")
        return np.flatnonzero(r)
    if not np.issubdtype(r.dtype, np.integer):
        raise TypeError(f"rows must be None, a slice, integer indices or a mask; got {r.dtype}")
    r = r.ravel()
    if r.size and (r.min() < -n or r.max() >= n):
        raise IndexError(f"rows: index out of range for N = {n}")
    return np.where(r < 0, r + n, r)


class BaseRepresentation:
    """Shared plumbing: file format, registry, metadata.

    Subclasses set ``kind`` and ``format_version`` and implement ``_arrays()`` (name -> ndarray
    to store), ``_params()`` (JSON-able dict) and ``_from_file(header, arrays)``.
    """

    kind: ClassVar[str] = ""
    format_version: ClassVar[int] = 1

    width: int
    height: int
    kernel: int
    fit_seconds: float = 0.0
    name: str = ""

    def __init_subclass__(cls, **kw: Any) -> None:
        super().__init_subclass__(**kw)
        if cls.kind:
            REGISTRY[cls.kind] = cls

    # -- to implement ------------------------------------------------------------------
    def _arrays(self) -> dict[str, np.ndarray]:
        raise NotImplementedError

    def _params(self) -> dict:
        raise NotImplementedError

    @classmethod
    def _from_file(cls, header: dict, arrays: dict[str, np.ndarray]) -> BaseRepresentation:
        raise NotImplementedError

    def reconstruct(self, rows: Any = None) -> np.ndarray:
        raise NotImplementedError

    def storage_bytes(self) -> int:
        raise NotImplementedError

    # -- shared ------------------------------------------------------------------------
    @property
    def n_texels(self) -> int:
        return self.width * self.height

    @property
    def n_offsets(self) -> int:
        return self.kernel ** 2

    def header(self) -> dict:
        return {
            "format": "gensss.model",
            "kind": self.kind,
            "format_version": self.format_version,
            "width": self.width, "height": self.height, "kernel": self.kernel,
            "name": self.name, "fit_seconds": float(self.fit_seconds),
            "storage_bytes": int(self.storage_bytes()),
            "params": self._params(),
        }

    def save(self, path: str | os.PathLike) -> Path:
        """Write a ``.npz`` (arrays + JSON header) atomically; returns the path."""
        p = Path(path)
        if p.suffix != ".npz":
            p = p.with_name(p.name + ".npz")
        check_output_dir(p)
        buf = io.BytesIO()
        arrays = {k: np.ascontiguousarray(v) for k, v in self._arrays().items()}
        head = json.dumps(self.header(), default=_json_default).encode()
        np.savez(buf, __header__=np.frombuffer(head, dtype=np.uint8), **arrays)
        atomic_write(p, buf.getvalue())
        return p

    @classmethod
    def load(cls, path: str | os.PathLike) -> BaseRepresentation:
        m = load_model(path)
        if not isinstance(m, cls):
            raise TypeError(f"{path}: holds a {m.kind!r} model, not {cls.kind!r}")
        return m

    def __repr__(self) -> str:
        return (f"<{type(self).__name__} {self.name or ''} {self.width}x{self.height} "
                f"k={self.kernel} {self.storage_bytes() / 2**20:.2f} MB>")


def _json_default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serializable: {type(o)}")


def load_model(path: str | os.PathLike) -> BaseRepresentation:
    """Load any representation saved with ``save``; errors say what is wrong with the file."""
    p = Path(path)
    if not p.exists() and p.suffix != ".npz" and p.with_name(p.name + ".npz").exists():
        p = p.with_name(p.name + ".npz")
    if not p.exists():
        raise FileNotFoundError(f"{p}: no such model file")
    try:
        with np.load(p, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (zipfile.BadZipFile, ValueError, OSError, EOFError, KeyError) as e:
        raise ValueError(f"{p}: not a readable model file ({type(e).__name__}: {e}); it is "
                         "corrupt or truncated") from None
    if "__header__" not in arrays:
        raise ValueError(f"{p}: no gensss header; not a gensss model file")
    try:
        header = json.loads(arrays.pop("__header__").tobytes().decode())
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ValueError(f"{p}: the header is corrupt ({e})") from None
    kind = header.get("kind")
    if header.get("format") != "gensss.model" or kind not in REGISTRY:
        known = ", ".join(sorted(REGISTRY))
        raise ValueError(f"{p}: unknown model kind {kind!r} (known: {known}); import the "
                         "module that defines it")
    cls = REGISTRY[kind]
    ver = header.get("format_version")
    if not isinstance(ver, int) or ver > cls.format_version:
        raise ValueError(f"{p}: format_version {ver!r} of {kind!r} is newer than this gensss "
                         f"reads ({cls.format_version}); upgrade gensss")
    try:
        m = cls._from_file(header, arrays)
    except KeyError as e:
        raise ValueError(f"{p}: the {kind!r} model lacks the array or field {e}") from None
    m.fit_seconds = float(header.get("fit_seconds", 0.0))
    m.name = header.get("name", "")
    return m
