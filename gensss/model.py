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
from typing import Any, ClassVar, Protocol, Self, runtime_checkable

import numpy as np

from . import _io
from ._io import atomic_write, check_output_dir
from .data import is_int, is_positive_real, json_default

__all__ = ["Representation", "BaseRepresentation", "GenSSSModel", "load_model", "REGISTRY",
           "check_rows"]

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
    if r.size == 0 and not isinstance(rows, np.ndarray):  # [] or (): no rows (numpy calls
        r = r.astype(np.int64)                            # an empty list float64)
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
    #: The texel pitch (mm) of the sample it was fitted to, kept in the file so that a renderer
    #: places the model at its data's scale; None for a model of unknown sample (files written
    #: before it was kept, hand-built models).
    pitch_mm: float | None = None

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
    def _of(self, source: Any) -> Self:
        """The model, keeping what ``source`` (the data fitted, or the model this one derives
        from) knows of the sample: its texel pitch. Every fit returns ``Model(...)._of(data)``."""
        self.pitch_mm = None if source.pitch_mm is None else float(source.pitch_mm)
        return self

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
            "pitch_mm": self.pitch_mm,
            "storage_bytes": int(self.storage_bytes()),
            "params": self._params(),
        }

    def save(self, path: str | os.PathLike) -> Path:
        """Write a ``.npz`` (arrays + JSON header) atomically; returns the path."""
        p = Path(path)
        if p.suffix in (".npy", ".json"):
            raise ValueError(f"{path}: {p.suffix} names a data set's file; a model is written "
                             f"as a .npz (e.g. {p.with_suffix('.npz')})")
        if p.suffix != ".npz":
            p = p.with_name(p.name + ".npz")
        check_output_dir(p)
        buf = io.BytesIO()
        arrays = {k: np.ascontiguousarray(v) for k, v in self._arrays().items()}
        head = json.dumps(self.header(), default=json_default).encode()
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


def load_model(path: str | os.PathLike) -> BaseRepresentation:
    """Load any representation saved with ``save``; errors say what is wrong with the file."""
    _io.refuse_part(path)
    p = Path(path)
    if not p.exists() and p.suffix != ".npz" and p.with_name(p.name + ".npz").exists():
        p = p.with_name(p.name + ".npz")
    if not p.exists():
        raise FileNotFoundError(f"{p}: no such model file; check the path (models are "
                                "written by model.save or python -m gensss fit)")
    with open(p, "rb") as f:  # np.load of other bytes told the user to unpickle them
        magic = f.read(6)
    if not magic.startswith((b"PK\x03\x04", b"PK\x05\x06", b"\x93NUMPY")):
        raise ValueError(f"{p}: not a model file (a .npz written by model.save or python -m "
                         "gensss fit): its bytes are neither a zip nor a numpy array; it is "
                         "another kind of file, or corrupt or truncated")
    try:
        z = np.load(p, allow_pickle=False)
        arrays = None
        if isinstance(z, np.lib.npyio.NpzFile):  # else a .npy: one array, not a zip of them
            with z:
                arrays = {k: z[k] for k in z.files}
    except (zipfile.BadZipFile, ValueError, OSError, EOFError, KeyError, NotImplementedError,
            RuntimeError, UnicodeDecodeError) as e:
        # (a corrupt zip can also claim an unknown compression method or encryption)
        raise ValueError(f"{p}: not a readable model file ({type(e).__name__}: {e}); it is "
                         "corrupt or truncated") from None
    if arrays is None:
        raise ValueError(f"{p}: a single array (.npy), not a model file (.npz); a data set is "
                         "a .npy plus its .json sidecar: load it with gensss.load_data")
    if "__header__" not in arrays:
        raise ValueError(f"{p}: no gensss header; not a gensss model file")
    try:
        header = json.loads(arrays.pop("__header__").tobytes().decode())
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ValueError(f"{p}: the header is corrupt ({e})") from None
    if not isinstance(header, dict):
        raise ValueError(f"{p}: the header must be a JSON object, got "
                         f"{type(header).__name__}; not a gensss model file")
    kind = header.get("kind")
    if header.get("format") != "gensss.model" or not isinstance(kind, str) or (
            kind not in REGISTRY):
        known = ", ".join(sorted(REGISTRY))
        raise ValueError(f"{p}: unknown model kind {kind!r} (known: {known}); import the "
                         "module that defines it")
    cls = REGISTRY[kind]
    ver = header.get("format_version")
    if not is_int(ver) or ver > cls.format_version:
        raise ValueError(f"{p}: format_version {ver!r} of {kind!r} is newer than this gensss "
                         f"reads ({cls.format_version}); upgrade gensss")
    _check_model_header(p, header)
    for k, a in arrays.items():
        if a.dtype.kind not in "fiub":
            raise ValueError(f"{p}: array {k!r} is {a.dtype}, not real numbers; the file is "
                             "corrupt or was not written by gensss")
        if a.dtype.kind == "f" and np.isnan(a).any():
            raise ValueError(f"{p}: array {k!r} holds NaN; the file is corrupt or the fit "
                             "that wrote it failed: refit")
    try:
        m = cls._from_file(header, arrays)
    except KeyError as e:
        raise ValueError(f"{p}: the {kind!r} model lacks the array or field {e}") from None
    except (TypeError, ValueError) as e:
        raise ValueError(f"{p}: not a valid {kind!r} model: {e}") from None
    m.fit_seconds = float(header.get("fit_seconds", 0.0))
    m.name = header.get("name", "")
    m.pitch_mm = None if header.get("pitch_mm") is None else float(header["pitch_mm"])
    return m


def _secs(x: float) -> str:
    return f"{x:.2g}" if x < 1 else f"{x:.1f}"  # 0.052, 1.0 (not "1")


def _series(items) -> str:
    """'a', 'a and b', 'a, b and c'."""
    items = [str(x) for x in items]
    return " and ".join(items) if len(items) < 3 else ", ".join(items[:-1]) + " and " + items[-1]


def _check_model_header(p: Path, header: dict) -> None:
    """Types of the header fields every model has; errors name the file and the field."""
    def bad(key, want):
        got = header[key]
        return ValueError(f"{p}: header field {key!r} must be {want}, got {got!r} "
                          f"({type(got).__name__}); the file was edited or not written by "
                          "gensss")
    for k in ("width", "height", "kernel"):
        if k not in header:
            raise ValueError(f"{p}: the header lacks the field {k!r}; not a gensss model file")
        if not is_int(header[k]) or header[k] <= 0:
            raise bad(k, "a positive integer")
    if header["kernel"] % 2 == 0:
        raise bad("kernel", "an odd positive integer")
    if "name" in header and not isinstance(header["name"], str):
        raise bad("name", "a string")
    fs = header.get("fit_seconds", 0.0)
    if isinstance(fs, bool) or not isinstance(fs, (int, float)) or not np.isfinite(fs):
        raise bad("fit_seconds", "a finite number")
    pitch = header.get("pitch_mm")
    if pitch is not None and not is_positive_real(pitch):
        raise bad("pitch_mm", "a positive finite number or null")
    if "params" in header and not isinstance(header["params"], dict):
        raise bad("params", "a JSON object")


class GenSSSModel(BaseRepresentation):
    """The GenSSS representation: per channel a transformation and K rank-1 terms.

    R'(x_i, d) ~= T^-1( sum_j f_j(x_i) h_j(d) ) per channel (the paper's Eq. 3 in the
    transformed domain, then the inverse transformation).

    Attributes
    ----------
    F : ndarray of shape (3, K, N)
    H : ndarray of shape (3, K, D)
    genes : ndarray of shape (3, n_genes)
        The GA's chromosome per channel (the same row three times for shared transformations).
    scale : ndarray of shape (3,)
        Channel maxima (used by max-normalized transformations).
    history : list of dict
        Per GA run, the generation-wise ``best``, ``mean`` fitness and ``seconds``.
    search_seconds, fit_seconds : float
        Seconds of the GA search and of the whole fit.
    round_seconds : ndarray of shape (K,)
        Seconds spent on each factorization round, summed over channels.
    """

    kind = "gensss"
    format_version = 1

    def __init__(self, *, F, H, genes, scale, transform_id, reading, width, height, kernel,
                 history=None, search_seconds=0.0, fit_seconds=0.0, round_seconds=None,
                 name="", search_rows=None, ga=None):
        from . import transforms

        self.F = np.asarray(F)
        self.H = np.asarray(H)
        self.genes = np.asarray(genes, dtype=np.float64)
        self.scale = np.asarray(scale, dtype=np.float64)
        self.transform = transforms.get(int(transform_id), reading=reading)
        self.width, self.height, self.kernel = int(width), int(height), int(kernel)
        self.history = history or []
        self.search_seconds = float(search_seconds)
        self.fit_seconds = float(fit_seconds)
        self.round_seconds = (np.zeros(self.K) if round_seconds is None
                              else np.asarray(round_seconds, dtype=np.float64))
        self.name = name
        self.search_rows = search_rows
        self.ga = ga or []
        N, D = self.n_texels, self.n_offsets
        if self.F.shape != (3, self.K, N) or self.H.shape != (3, self.K, D):
            raise ValueError(f"F {self.F.shape} / H {self.H.shape} do not fit K={self.K}, "
                             f"N={N}, D={D}")
        if self.genes.shape != (3, self.transform.n_genes):
            raise ValueError(f"genes must have shape (3, {self.transform.n_genes}), got "
                             f"{self.genes.shape}")
        if self.F.dtype != self.H.dtype or self.F.dtype not in (np.float32, np.float64):
            # (a model of mixed dtypes was built and saved, and then its file would not load)
            raise ValueError(f"F ({self.F.dtype}) and H ({self.H.dtype}) must be float32 or "
                             "float64, both the same")

    @property
    def K(self) -> int:
        return int(self.F.shape[1])

    def truncate(self, K: int) -> GenSSSModel:
        """The model with the first K rounds: what a K-round fit with the same genes gives,
        since each round only depends on the rounds before it, to the eigensolver's
        tolerance (its starting subspace depends on the number of rounds asked for: 4e-13 of
        the largest value apart in float64, 2e-7 in float32, measured at K = 3 of 10)."""
        if not 1 <= K <= self.K:
            raise ValueError(f"K must be in 1..{self.K}, got {K}")
        return GenSSSModel(F=self.F[:, :K], H=self.H[:, :K], genes=self.genes, scale=self.scale,
                           transform_id=self.transform.id, reading=self.transform.reading,
                           width=self.width, height=self.height, kernel=self.kernel,
                           history=self.history, search_seconds=self.search_seconds,
                           fit_seconds=self.fit_seconds - float(self.round_seconds[K:].sum()),
                           round_seconds=self.round_seconds[:K], name=self.name,
                           search_rows=self.search_rows, ga=self.ga)._of(self)

    def search_summary(self) -> str:
        """Where the fit's seconds went, in one line: the GA search (per GA the generations,
        why it stopped, the fitness evaluations and the rows each one fits), the K rank-1
        rounds on every row, and the rest (the transformation of every row, the scaling).
        ``gensss fit`` and ``gensss info`` print it; chapter 1 shows it beside the fit time."""
        rounds = float(self.round_seconds.sum())
        parts = [f"{self.fit_seconds:.3g} s in all: the GA search {self.search_seconds:.3g} s"]
        searched = [g for g in self.ga if g["stop_reason"] != "zero"]
        notes = []
        if searched:
            stop = {"stall": "the stall rule", "max_generations": "the generation limit"}
            whom = ("one GA for all three channels" if len(self.ga) == 1 else
                    "one GA per channel" if len(self.ga) == 3 else f"{len(self.ga)} GAs")
            rows = ("all" if self.search_rows in (None, self.n_texels) else
                    f"{self.search_rows:,} of the") + f" {self.n_texels:,} rows"
            reasons = sorted({stop.get(g["stop_reason"], g["stop_reason"]) for g in searched})
            notes.append(f"{whom}: {_series(g['generations'] for g in searched)} generations, "
                         f"stopped by {' or '.join(reasons)}; "
                         f"{_series(format(g['n_evaluations'], ',') for g in searched)} "
                         f"fitness evaluations, each a rank-1 fit of {rows}")
        if zero := [("RGB"[c]) for g in self.ga if g["stop_reason"] == "zero"
                    for c in g["channels"]]:
            notes.append(f"no search on channel{'s' * (len(zero) > 1)} {_series(zero)}: no "
                         "positive value, so the model is zeros there")
        parts[0] += f" ({'; '.join(notes)})" if notes else ""
        if self.K > 1:
            parts.append(f"the {self.K} rank-1 rounds on every row {rounds:.3g} s "
                         f"({_secs(self.round_seconds.min())}–"
                         f"{_secs(self.round_seconds.max())} s each)")
        else:
            parts.append(f"the rank-1 round on every row {rounds:.3g} s")
        parts.append(f"the rest {max(0.0, self.fit_seconds - self.search_seconds - rounds):.2g} s")
        return ", ".join(parts)

    def reconstruct(self, rows=None) -> np.ndarray:
        from .data import radius

        idx = check_rows(rows, self.n_texels)
        r = radius(self.kernel)
        out = np.empty((3, len(idx), self.n_offsets), dtype=self.F.dtype)
        for c in range(3):
            T = self.F[c][:, idx].T @ self.H[c]
            out[c] = self.transform.inverse(T, self.genes[c], radius=r, scale=self.scale[c])
        return out

    def n_params(self) -> int:
        t = self.transform
        if t.per_channel:
            return 3 * t.n_stored
        return t.n_genes + 3 * int(t.normalized)

    def storage_bytes(self) -> int:
        return (self.K * 3 * (self.n_texels + self.n_offsets) + self.n_params()) * 8

    def _arrays(self) -> dict:
        return {"F": self.F, "H": self.H, "genes": self.genes, "scale": self.scale,
                "round_seconds": self.round_seconds}

    def _params(self) -> dict:
        return {"K": self.K, "transform_id": self.transform.id,
                "reading": self.transform.reading, "gene_names": self.transform.gene_names,
                "search_seconds": self.search_seconds, "search_rows": self.search_rows,
                "ga": self.ga,
                "history": [{k: np.asarray(v).tolist() for k, v in h.items()}
                            for h in self.history]}

    @classmethod
    def _from_file(cls, header, arrays):
        p = header["params"]
        for k in ("F", "H", "genes", "scale", "round_seconds"):
            a = arrays.get(k)
            if a is None:
                continue
            if a.dtype not in (np.float32, np.float64):
                raise ValueError(f"array {k!r} is {a.dtype}, not float32 or float64")
            if not np.isfinite(a).all():
                raise ValueError(f"array {k!r} holds NaN or Inf")
        if arrays["F"].dtype != arrays["H"].dtype:
            raise ValueError(f"F ({arrays['F'].dtype}) and H ({arrays['H'].dtype}) differ in "
                             "dtype")
        for k, want, ok in (
                ("K", "a positive integer", lambda x: is_int(x) and x > 0),
                ("transform_id", "an integer", is_int),
                ("reading", "null, 'power' or 'log'", lambda x: x in (None, "power", "log")),
                ("search_rows", "null or an integer", lambda x: x is None or is_int(x)),
                ("search_seconds", "a number",
                 lambda x: isinstance(x, (int, float)) and not isinstance(x, bool)),
                ("ga", "a list", lambda x: x is None or isinstance(x, list)),
                ("history", "a list of objects",
                 lambda x: isinstance(x, list) and all(isinstance(h, dict) for h in x))):
            if k in p and not ok(p[k]):
                raise ValueError(f"header field 'params.{k}' must be {want}, got {p[k]!r}")
        F = arrays["F"]
        if "K" in p and F.ndim == 3 and p["K"] != F.shape[1]:
            raise ValueError(f"header says K = {p['K']} but F has shape {arrays['F'].shape}")
        hist = [{k: np.asarray(v) for k, v in h.items()} for h in p.get("history", [])]
        return cls(F=arrays["F"], H=arrays["H"], genes=arrays["genes"], scale=arrays["scale"],
                   transform_id=p["transform_id"], reading=p.get("reading"),
                   width=header["width"], height=header["height"], kernel=header["kernel"],
                   history=hist, search_seconds=p.get("search_seconds", 0.0),
                   fit_seconds=header.get("fit_seconds", 0.0),
                   round_seconds=arrays.get("round_seconds"), search_rows=p.get("search_rows"),
                   ga=p.get("ga"))
