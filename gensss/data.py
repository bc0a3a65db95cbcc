"""Measured (or synthetic) heterogeneous scattering data in the reparameterized layout.

The layout is the one of Peers et al. (2006) and the GenSSS paper (Sect. 4.2): the 4D
spatial component R_d(x_i, x_o) of a planar sample is re-indexed by the offset
d = x_o - x_i inside a k x k kernel, giving per colour channel a matrix R'_d(x_i, d)
with one row per incident texel and one column per offset.
"""

from __future__ import annotations

import hashlib
import json
import math
import numbers
import os
import re
import warnings
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import _io
from ._io import atomic_write, check_output_dir, publish_mode, sha256_file

__all__ = ["ScatteringData", "load_data", "offsets", "radius", "exit_index", "exit_inside",
           "FORMAT_VERSION", "write_data_file", "check_header"]

FORMAT_VERSION = 1
_FLOATS = (np.float32, np.float64)
#: Outside this range of texel sizes (millimetres) :class:`ScatteringData` warns: a pitch
#: given in metres (1e-4) or in micrometres (200) is a unit slip no render would show.
PITCH_RANGE_MM = (1e-3, 10.0)


class DataWarning(UserWarning):
    """Values or metadata of a data set that are allowed but look like a unit slip."""


def _check_kernel(kernel: Any) -> int:
    if not is_int(kernel):
        raise TypeError(f"kernel must be an odd positive integer, got {kernel!r}")
    k = int(kernel)
    if k <= 0 or k % 2 == 0:
        raise ValueError(f"kernel must be an odd positive integer (the offset d = 0 is the "
                         f"centre texel), got {k}")
    return k


def offsets(kernel: int) -> np.ndarray:
    """Offsets d = x_o - x_i of a k x k kernel, row-major in (dy, dx).

    Returns
    -------
    ndarray of shape (k*k, 2), int
        ``[:, 0]`` is dy, ``[:, 1]`` is dx; row ``k*k // 2`` is d = 0.
    """
    k = _check_kernel(kernel)
    h = k // 2
    dy, dx = np.meshgrid(np.arange(-h, h + 1), np.arange(-h, h + 1), indexing="ij")
    return np.stack([dy.ravel(), dx.ravel()], axis=1)


def radius(kernel: int) -> np.ndarray:
    """Euclidean length |d| in texels of every offset, shape (k*k,), float64."""
    d = offsets(kernel)
    return np.hypot(d[:, 0], d[:, 1]).astype(np.float64)


def exit_index(width: int, height: int, kernel: int,
               rows: Any = None) -> tuple[np.ndarray, np.ndarray]:
    """Exit texel x_o = x_i + d of each (row, offset) and whether it lies in the sample.

    Parameters
    ----------
    width, height, kernel : int
        Sample size in texels and the (odd) kernel size k.
    rows : array of int, shape (n,), optional
        Incident texels x_i as row indices y * width + x; default all W·H texels.

    Returns
    -------
    index : ndarray of shape (n, k*k), int64
        Row index of x_o (0 where x_o lies outside the sample).
    inside : ndarray of shape (n, k*k), bool
        True where x_o lies inside the sample. Outside it there is no material, so the
        response there is zero in every data set of this package.
    """
    d = offsets(kernel)
    w, h = int(width), int(height)
    rows = np.arange(w * h) if rows is None else np.asarray(rows, dtype=np.int64)
    ys, xs = np.divmod(rows, w)
    oy = ys[:, None] + d[None, :, 0]
    ox = xs[:, None] + d[None, :, 1]
    ok = (oy >= 0) & (oy < h) & (ox >= 0) & (ox < w)
    return np.where(ok, oy * w + ox, 0), ok


def exit_inside(width: int, height: int, kernel: int, rows: Any = None) -> np.ndarray:
    """(n, k*k) bool: True where the exit texel x_o = x_i + d lies inside the W × H sample
    (all W·H rows by default); :func:`exit_index` without the indices."""
    return exit_index(width, height, kernel, rows)[1]


@dataclass(eq=False)
class ScatteringData:
    """One data set R'(x_i, d) for the three colour channels.

    Parameters
    ----------
    values : ndarray of shape (3, N, D), float32 or float64
        ``values[c, i, j]`` is the fraction of the power entering texel ``i`` (row-major,
        ``i = y * width + x``) that leaves through texel ``i + d_j`` in channel ``c``; 0 where
        ``x_o`` falls outside the sample. ``values[c, i].sum()`` is the diffuse albedo.
    width, height : int
        Sample size in texels; ``N = width * height``.
    kernel : int
        Odd kernel size k; ``D = k * k``, the centre column ``D // 2`` is d = 0.
    pitch_mm : float
        Texel size in millimetres.
    name : str
        A label (material name).
    allow_negative : bool
        Measured data can hold small negative values (noise after background subtraction);
        they are rejected unless this is set.
    meta : dict
        Provenance (recipe, seed, version, ...) kept in the sidecar.

    Examples
    --------
    >>> import numpy as np, gensss as gs
    >>> v = np.full((3, 4 * 4, 3 * 3), 0.01)
    >>> data = gs.ScatteringData(v, width=4, height=4, kernel=3)
    >>> data.n_texels, data.n_offsets
    (16, 9)
    """

    values: np.ndarray
    width: int
    height: int
    kernel: int
    pitch_mm: float = 1.0
    name: str = ""
    allow_negative: bool = False
    meta: dict = field(default_factory=dict)

    def __repr__(self) -> str:
        return (f"<ScatteringData {self.name or '(unnamed)'} {self.width}x{self.height} "
                f"k={self.kernel} {self.dtype} {self.nbytes / 2**20:.3g} MB>")

    def __post_init__(self) -> None:
        v = self.values
        if not isinstance(v, np.ndarray):
            v = np.asarray(v)
        if v.dtype.byteorder not in "=|" and v.dtype.newbyteorder("=") in _FLOATS:
            v = v.astype(v.dtype.newbyteorder("="))  # big-endian >f8 (a MATLAB/IDL export)
        if v.dtype not in _FLOATS:
            if np.issubdtype(v.dtype, np.integer) or v.dtype == np.bool_ or v.dtype == np.float16:
                v = v.astype(np.float64)
            else:
                raise TypeError(f"values: dtype {v.dtype} is not supported; use float32 or float64")
        if v.ndim != 3:
            raise ValueError(f"values must have shape (3, N, D); got ndim {v.ndim} "
                             f"(shape {v.shape})")
        if v.shape[0] != 3:
            raise ValueError(f"values must have 3 colour channels (R, G, B) on axis 0; got "
                             f"shape {v.shape}")
        self.kernel = _check_kernel(self.kernel)
        for nm in ("width", "height"):
            x = getattr(self, nm)
            if not is_int(x) or int(x) <= 0:
                raise ValueError(f"{nm} must be a positive integer, got {x!r}")
            setattr(self, nm, int(x))
        n, d = v.shape[1], v.shape[2]
        if n != self.width * self.height:
            raise ValueError(f"values has N = {n} rows but width*height = {self.width}*"
                             f"{self.height} = {self.width * self.height}")
        if d != self.kernel ** 2:
            raise ValueError(f"values has D = {d} columns but kernel {self.kernel} needs "
                             f"k*k = {self.kernel ** 2}")
        if not is_positive_real(self.pitch_mm):
            raise ValueError(f"pitch_mm must be a positive finite number, got {self.pitch_mm!r}")
        self.pitch_mm = float(self.pitch_mm)
        if not isinstance(self.allow_negative, (bool, np.bool_)):
            raise TypeError(f"allow_negative must be True or False, got "
                            f"{self.allow_negative!r}")
        self.allow_negative = bool(self.allow_negative)
        if not isinstance(self.name, str):
            raise TypeError(f"name must be a string, got {self.name!r}")
        if not isinstance(self.meta, dict):
            raise TypeError(f"meta must be a dict (kept in the JSON sidecar), got "
                            f"{type(self.meta).__name__}")
        try:  # refused here, not halfway through save
            json.dumps(self.meta, default=json_default)
        except (TypeError, ValueError) as e:
            raise TypeError(f"meta must hold JSON values (numbers, strings, lists, dicts, "
                            f"numpy arrays), for the sidecar: {e}") from None
        _check_values(v, self.allow_negative, "values")
        self.values = v
        self._check_units()
        if self.width != self.height:
            here, swapped = _outside_energy(self)
            if here > 0 and swapped == 0:
                raise ValueError(
                    f"values are zero wherever an exit texel falls outside a {self.height}x"
                    f"{self.width} sample but not outside the {self.width}x{self.height} one "
                    f"given: width {self.width} and height {self.height} look swapped (rows "
                    "are i = y * width + x)")

    def _check_units(self) -> None:
        """Warn (:class:`DataWarning`) of a pitch outside :data:`PITCH_RANGE_MM`: one in
        metres or micrometres is accepted but almost surely wrong. (The values' scale is
        free: the fit is the same at any scale. An albedo above 1 only means that the values
        are not fractions of the incident power; ``gensss info`` says so.)"""
        lo, hi = PITCH_RANGE_MM
        if not lo <= self.pitch_mm <= hi:
            warnings.warn(f"{self.name or 'values'}: pitch_mm = {self.pitch_mm:g} is outside "
                          f"{lo:g}-{hi:g} mm: the texel size is in millimetres (a pitch in "
                          "metres or micrometres?)", DataWarning, stacklevel=4)

    # ---- geometry -------------------------------------------------------------------
    @property
    def n_texels(self) -> int:
        """N, the number of incident texels (rows)."""
        return self.width * self.height

    @property
    def n_offsets(self) -> int:
        """D = k*k, the number of offsets (columns)."""
        return self.kernel ** 2

    @property
    def shape(self) -> tuple[int, int, int]:
        return tuple(self.values.shape)

    @property
    def dtype(self) -> np.dtype:
        return self.values.dtype

    @property
    def centre(self) -> int:
        """Column index of d = 0."""
        return self.n_offsets // 2

    @property
    def offsets(self) -> np.ndarray:
        """(D, 2) offsets (dy, dx) in texels."""
        return offsets(self.kernel)

    @property
    def radius(self) -> np.ndarray:
        """(D,) |d| in texels."""
        return radius(self.kernel)

    @property
    def nbytes(self) -> int:
        return int(self.values.nbytes)

    def albedo(self) -> np.ndarray:
        """Diffuse albedo map sum_d R'(x_i, d), shape (3, height, width)."""
        return np.asarray(self.values.sum(axis=2, dtype=np.float64)).reshape(
            3, self.height, self.width)

    def profile(self, x: int, y: int) -> np.ndarray:
        """Response of the texel (x, y) as (3, k, k) images over the offsets (dy, dx)."""
        if not (0 <= x < self.width and 0 <= y < self.height):
            raise IndexError(f"texel ({x}, {y}) lies outside the {self.width}x{self.height} "
                             "sample")
        i = y * self.width + x
        return np.asarray(self.values[:, i]).reshape(3, self.kernel, self.kernel)

    # ---- conversion from/to the full matrix --------------------------------------------
    @classmethod
    def from_full(cls, full: np.ndarray, *, width: int, height: int, kernel: int,
                  **kwargs: Any) -> ScatteringData:
        """Reparameterize a full matrix R(x_i, x_o) of shape (3, N, N) to R'(x_i, d).

        Responses with |x_o - x_i| outside the kernel are dropped (the paper's assumption that
        R' is ~0 there); offsets whose x_o leaves the sample are 0.
        """
        full = np.asarray(full)
        k = _check_kernel(kernel)
        n = int(width) * int(height)
        if full.ndim != 3 or full.shape[0] != 3 or full.shape[1] != n or full.shape[2] != n:
            raise ValueError(f"full must have shape (3, N, N) with N = width*height = {n}; "
                             f"got {full.shape}")
        o, ok = exit_index(width, height, k)
        dtype = full.dtype if full.dtype in _FLOATS else np.float64
        out = np.zeros((3, n, k * k), dtype=dtype)
        rows = np.broadcast_to(np.arange(n)[:, None], o.shape)
        for c in range(3):
            out[c] = np.where(ok, full[c][rows, o], 0)
        return cls(out, width=width, height=height, kernel=k, **kwargs)

    def to_full(self) -> np.ndarray:
        """The full matrix R(x_i, x_o), shape (3, N, N); 0 beyond the kernel. Small data only."""
        n = self.n_texels
        if n > 20000:
            raise MemoryError(f"to_full would need a {n}x{n} matrix per channel; use it on small "
                              "data only")
        o, ok = exit_index(self.width, self.height, self.kernel)
        full = np.zeros((3, n, n), dtype=self.dtype)
        rows = np.broadcast_to(np.arange(n)[:, None], o.shape)
        for c in range(3):
            full[c][rows[ok], o[ok]] = np.asarray(self.values[c])[ok]
        return full

    # ---- files --------------------------------------------------------------------------
    def header(self) -> dict:
        return {
            "format": "gensss.ScatteringData",
            "format_version": FORMAT_VERSION,
            "name": self.name,
            "width": self.width,
            "height": self.height,
            "kernel": self.kernel,
            "pitch_mm": self.pitch_mm,
            "channels": ["R", "G", "B"],
            "units": "fraction of incident power per exit texel",
            "layout": "values[c, y*width + x, (dy+k//2)*k + (dx+k//2)]",
            "dtype": str(self.dtype),
            "shape": list(self.shape),
            "allow_negative": bool(self.allow_negative),
            "meta": self.meta,
        }

    def save(self, path: str | os.PathLike) -> Path:
        """Write ``<path>.npy`` and its JSON sidecar ``<path>.json`` atomically as a pair.

        Through :func:`write_data_file`: a kill at any instant leaves the previous pair (if
        there was one) or the new one, and :func:`load_data` loads whichever it is. Returns
        the path of the ``.npy`` file.
        """
        v = self.values
        step = max(1, (1 << 24) // max(1, v.shape[2]))
        blocks = ((s, np.asarray(v[:, s:s + step])) for s in range(0, v.shape[1], step))
        return write_data_file(path, self.header(), blocks, shape=self.shape, dtype=self.dtype)


def json_default(o: Any) -> Any:
    """numpy scalars and arrays and paths as JSON values (the sidecars and model headers)."""
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"{type(o).__name__} {o!r:.60} is not JSON serializable")


def _check_values(v: np.ndarray, allow_negative: bool, what: str) -> None:
    # Chunked so a memory-mapped multi-GB array is checked without loading it whole.
    step = max(1, (1 << 24) // max(1, v.shape[2]))
    for c in range(v.shape[0]):
        for s in range(0, v.shape[1], step):
            blk = np.asarray(v[c, s:s + step])
            if not np.isfinite(blk).all():
                bad = np.argwhere(~np.isfinite(blk))[0]
                raise ValueError(f"{what} holds NaN or Inf (first at channel {c}, row "
                                 f"{s + bad[0]}, offset {bad[1]}); clean the data first")
            if not allow_negative and blk.size and blk.min() < 0:
                bad = np.argwhere(blk < 0)[0]
                raise ValueError(
                    f"{what} holds negative values (first {blk[tuple(bad)]:.3g} at channel {c}, "
                    f"row {s + bad[0]}, offset {bad[1]}); pass allow_negative=True if they are "
                    "measurement noise")


def _paths(path: str | os.PathLike) -> tuple[Path, Path]:
    p = Path(path)
    if p.suffix in (".npy", ".json"):
        p = p.with_suffix("")
    return p.with_name(p.name + ".npy"), p.with_name(p.name + ".json")


def write_data_file(path: str | os.PathLike, header: dict, blocks: Iterable, *,
                    shape: tuple[int, int, int], dtype: Any) -> Path:
    """The one writer of data files (:meth:`ScatteringData.save` and ``gensss.synth build``).

    Parameters
    ----------
    path : the ``.npy``, the ``.json`` or their common stem.
    header : dict
        The sidecar (:meth:`ScatteringData.header`) without ``sha256``, which is added here.
    blocks : iterable of (int, ndarray of shape (3, n, D))
        Row blocks ``(first row, values)``, in any order, covering all N rows once; they are
        written as they come (a block is never held longer than its write).
    shape : (3, N, D); dtype : float32 or float64.

    Returns
    -------
    Path of the ``.npy``.

    Notes
    -----
    The pair is replaced atomically although it is two files. In order, with a kill allowed
    between any two steps:

    1. the array is streamed into ``<name>.npy.<pid>.<random>.part`` beside it, fsynced and
       hashed (SHA-256);
    2. the sidecar is replaced (atomically, through its own ``.part``) by a *staged* one:
       the new header and hash, plus the previous sidecar under ``"replaces"``;
    3. the array ``.part`` is renamed onto ``<name>.npy``;
    4. the sidecar is replaced by the final one (the new header and hash only).

    A staged sidecar describes both the old array and the new one; :func:`load_data` then
    always hashes the array and takes the header whose SHA-256 it matches. So before step 3
    the old pair loads and from step 3 on the new one does. A ``.part`` left by a kill is
    removed by the next writer in that directory (:func:`gensss._io.sweep_stale_parts`).

    Each sidecar also carries ``sidecar_sha256``, the SHA-256 of its own content in
    canonical JSON (sorted keys, no spaces), so a changed byte in the sidecar is detected as
    surely as one in the array, and ``zero_outside``: whether the array is 0 wherever x_o
    falls outside the sample (the package's convention), which lets :func:`load_data` refuse
    a sidecar whose geometry was changed (width and height swapped) without refusing data
    that never followed the convention.
    """
    if Path(path).suffix == ".npz":
        raise ValueError(f"{path}: a .npz names a model file; save a data set under its stem "
                         "or its .npy name (it is written as STEM.npy with STEM.json)")
    npy, js = _paths(path)
    check_output_dir(npy)
    check_output_dir(js)
    dtype = np.dtype(dtype)
    if dtype not in _FLOATS:
        raise TypeError(f"{npy}: dtype {dtype} is not supported; use float32 or float64")
    shape = tuple(int(x) for x in shape)
    n_rows, D = shape[1], shape[2]
    with _io.temp_file(npy) as tmp:
        # open_memmap writes a valid .npy header; the rows then go in with pwrite so the
        # written pages never count toward this process's resident memory
        mm = np.lib.format.open_memmap(tmp, mode="w+", dtype=dtype, shape=shape)
        off = mm.offset
        del mm
        _io.fault_point("array: header written")
        with open(tmp, "r+b") as f:
            fno = f.fileno()
            zero_outside = True
            geo = (header.get("width"), header.get("height"), header.get("kernel"))
            for a, blk in blocks:
                blk = np.asarray(blk, dtype=dtype)
                if blk.ndim != 3 or blk.shape[0] != 3 or blk.shape[2] != D or a < 0 or (
                        a + blk.shape[1] > n_rows):
                    raise ValueError(f"{npy}: block of shape {blk.shape} at row {a} does not "
                                     f"fit the array {shape}")
                if zero_outside and all(isinstance(x, int) for x in geo):
                    out = ~exit_inside(*geo, np.arange(a, a + blk.shape[1]))
                    zero_outside = not bool(np.any(blk[:, out]))
                for c in range(3):
                    os.pwrite(fno, np.ascontiguousarray(blk[c]).tobytes(),
                              off + (c * n_rows + a) * D * dtype.itemsize)
                _io.fault_point("array: block written")
            os.fsync(fno)
        publish_mode(tmp)
        head = dict(header)
        # recorded so that a load can tell a sidecar whose geometry no longer fits the array
        # (e.g. width and height swapped) from data that never followed the convention
        head["zero_outside"] = zero_outside
        head["sha256"] = sha256_file(tmp)
        _io.fault_point("array: hashed")
        old = _read_json(js) if js.exists() else None
        staged = dict(head)
        if isinstance(old, dict) and isinstance(old.get("sha256"), str):
            old.pop("replaces", None)  # an interrupted swap before: the array is one of the two
            staged["replaces"] = old
        atomic_write(js, _dumps(_sealed(staged)))
        try:
            os.replace(tmp, npy)
        except BaseException:
            if isinstance(old, dict):  # put the old sidecar back (it loaded before)
                atomic_write(js, _dumps(old))
            raise
    _io.fsync_dir(npy.parent)
    _io.fault_point("array: renamed")
    atomic_write(js, _dumps(_sealed(head)))
    return npy


def _canonical_sha256(head: dict) -> str:
    """SHA-256 of the sidecar's content (without ``sidecar_sha256``) in a canonical JSON
    form, so a change of any value is detected and a change of layout is not."""
    body = {k: v for k, v in head.items() if k != "sidecar_sha256"}
    return hashlib.sha256(json.dumps(body, sort_keys=True, separators=(",", ":"),
                                     default=json_default).encode()).hexdigest()


def _sealed(head: dict) -> dict:
    out = {k: v for k, v in head.items() if k != "sidecar_sha256"}
    out["sidecar_sha256"] = _canonical_sha256(out)
    return out


def _dumps(head: dict) -> bytes:
    return json.dumps(head, indent=2, default=json_default).encode()


def _read_json(js: Path) -> Any:
    try:
        return json.loads(js.read_text())
    except (OSError, json.JSONDecodeError, UnicodeDecodeError):
        return None


def _type_error(js: Path, key: str, want: str, got: Any) -> ValueError:
    return ValueError(f"{js}: field {key!r} must be {want}, got {got!r} "
                      f"({type(got).__name__}); the sidecar was edited or written by another "
                      "program: rewrite it with ScatteringData.save")


def is_int(x: Any) -> bool:
    """An integer (Python or numpy), not a bool: what a count or size field must be."""
    return isinstance(x, (int, np.integer)) and not isinstance(x, (bool, np.bool_))


def is_positive_real(x: Any) -> bool:
    """A finite real number > 0 (Python or numpy), not a bool: a pitch, an exposure."""
    return (isinstance(x, numbers.Real) and not isinstance(x, (bool, np.bool_))
            and math.isfinite(x) and x > 0)


def check_header(head: Any, js: Path) -> dict:
    """Validate the types of a data sidecar's fields; errors name the file and the field."""
    if not isinstance(head, dict):
        raise ValueError(f"{js}: the sidecar must be a JSON object, got "
                         f"{type(head).__name__}; it is not a gensss data sidecar")
    if head.get("format") != "gensss.ScatteringData":
        raise ValueError(f"{js}: not a gensss data sidecar (format={head.get('format')!r})")
    ver = head.get("format_version")
    if not is_int(ver):
        raise _type_error(js, "format_version", "an integer", ver)
    if ver > FORMAT_VERSION:
        raise ValueError(f"{js}: format_version {ver!r} is newer than this gensss reads "
                         f"({FORMAT_VERSION}); upgrade gensss")
    for k in ("width", "height", "kernel"):
        if k not in head:
            raise ValueError(f"{js}: the sidecar lacks the field {k!r}; it is truncated or "
                             "was edited")
        if not is_int(head[k]) or head[k] <= 0:
            raise _type_error(js, k, "a positive integer", head[k])
    checks = {
        "pitch_mm": (is_positive_real, "a positive number"),
        "name": (lambda x: isinstance(x, str), "a string"),
        "allow_negative": (lambda x: isinstance(x, bool), "true or false"),
        "meta": (lambda x: isinstance(x, dict), "a JSON object"),
        "zero_outside": (lambda x: isinstance(x, bool), "true or false"),
        "dtype": (lambda x: x in ("float32", "float64"), "'float32' or 'float64'"),
        "shape": (lambda x: isinstance(x, list) and len(x) == 3 and all(map(is_int, x)),
                  "a list of 3 integers"),
        "sha256": (lambda x: isinstance(x, str) and re.fullmatch("[0-9a-f]{64}", x),
                   "a hex SHA-256"),
        "sidecar_sha256": (lambda x: isinstance(x, str) and re.fullmatch("[0-9a-f]{64}", x),
                           "a hex SHA-256"),
    }
    for k, (ok, want) in checks.items():
        if k in head and not ok(head[k]):
            raise _type_error(js, k, want, head[k])
    for k in ("dtype", "shape"):
        if k not in head:
            raise ValueError(f"{js}: the sidecar lacks the field {k!r}; it is truncated or "
                             "was edited")
    if "replaces" in head and not isinstance(head["replaces"], dict):
        raise _type_error(js, "replaces", "a JSON object", head["replaces"])
    return head


def _check_seal(head: dict, js: Path) -> None:
    seal = head.get("sidecar_sha256")
    if seal is None:  # sidecars written before the seal existed
        return
    if seal != _canonical_sha256(head):
        raise ValueError(f"{js}: the sidecar's content does not match its sidecar_sha256; it "
                         "is corrupt or was edited: rewrite it with ScatteringData.save (or "
                         "remove the sidecar_sha256 field after a deliberate edit)")


def _read_sidecar(npy: Path, js: Path, verify: bool) -> dict:
    """The sidecar that describes ``npy``: the file's, or for a staged sidecar (a swap that
    was interrupted, :func:`write_data_file`) the one of the two whose hash the array has."""
    try:
        head = json.loads(js.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"{js}: the sidecar is not valid JSON ({e}); the file is corrupt or "
                         "truncated: rewrite it with ScatteringData.save or rebuild it") from None
    head = check_header(head, js)
    _check_seal(head, js)
    prev = head.pop("replaces", None)
    if prev is None and not verify:
        return head
    digest = sha256_file(npy)
    if digest == head.get("sha256"):
        return head
    if prev is not None and digest == prev.get("sha256"):
        prev = check_header(prev, js)
        _check_seal(prev, js)
        return prev
    raise ValueError(f"{npy}: SHA-256 {digest[:12]}... does not match the sidecar's "
                     f"{str(head.get('sha256'))[:12]}...; the array is corrupt, truncated "
                     "or was changed after saving: rebuild or re-save it")


def load_data(path: str | os.PathLike, *, mmap: bool = True, verify: bool = True) -> ScatteringData:
    """Load a data set written by :meth:`ScatteringData.save`.

    Parameters
    ----------
    path : path to the ``.npy``, the ``.json`` or their common stem.
    mmap : memory-map the array (read-only) instead of reading it.
    verify : check the SHA-256 in the sidecar against the array file (always done when the
        sidecar is a staged one of an interrupted write; see :func:`write_data_file`).

    Raises
    ------
    FileNotFoundError, IsADirectoryError
        A file of the pair is missing, or the path is a directory.
    ValueError
        Anything wrong with the files (message names the file): corrupt or truncated, a hash
        mismatch, a sidecar field of the wrong type, an array that is not real float32 or
        float64, holds NaN/Inf (or negative values without ``allow_negative``), or disagrees
        with the sidecar's geometry (including width and height swapped).
    """
    _io.refuse_part(path)
    if Path(path).is_dir():
        raise IsADirectoryError(f"{path} is a directory; name a data set's .npy, its .json "
                                "sidecar or their common stem")
    if Path(path).suffix == ".npz":
        raise ValueError(f"{path}: a .npz is a model file, not a data set (a .npy plus its .json "
                         "sidecar); load it with gensss.load_model")
    if Path(path).is_file() and Path(path).suffix not in (".npy", ".json"):
        raise ValueError(f"{path}: not a data set's file (a data set is STEM.npy with its "
                         "sidecar STEM.json); name the .npy, the .json or their stem")
    npy, js = _paths(path)
    for p in (npy, js):
        if p.is_dir():
            raise IsADirectoryError(f"{p} is a directory, not a file of a data set")
        if not p.exists():
            bare = p == js and npy.is_file()  # an array of one's own, saved with np.save
            raise FileNotFoundError(
                f"{p}: no such file (a data set is a .npy plus its .json sidecar); " + (
                    f"for an array of your own: gensss.ScatteringData(np.load({str(npy)!r}), "
                    "width=W, height=H, kernel=k, pitch_mm=...).save(...) writes the pair"
                    if bare else "check the path"))
    head = _read_sidecar(npy, js, verify)
    try:
        arr = np.load(npy, mmap_mode="r" if mmap else None, allow_pickle=False)
    except (ValueError, OSError, EOFError) as e:
        raise ValueError(f"{npy}: cannot read the array ({e}); the file is corrupt or "
                         "truncated") from None
    if arr.dtype not in _FLOATS:
        raise ValueError(f"{npy}: the array is {arr.dtype}, not float32 or float64 (real "
                         "values); convert it and save it with ScatteringData.save")
    if list(arr.shape) != head["shape"] or str(arr.dtype) != head["dtype"]:
        raise ValueError(f"{npy}: array shape {arr.shape}/{arr.dtype} disagrees with the sidecar "
                         f"({head.get('shape')}/{head.get('dtype')})")
    try:
        d = ScatteringData(arr, width=head["width"], height=head["height"],
                           kernel=head["kernel"], pitch_mm=head.get("pitch_mm", 1.0),
                           name=head.get("name", ""),
                           allow_negative=head.get("allow_negative", False),
                           meta=head.get("meta", {}))
    except (ValueError, TypeError, KeyError) as e:
        raise ValueError(f"{js}: metadata disagrees with the array {npy.name}: {e}") from None
    if head.get("zero_outside") is True:
        here, swapped = _outside_energy(d)
        if here > 0:
            hint = (f"width {d.width} and height {d.height} look swapped (it is zero outside a "
                    f"{d.height}x{d.width} sample)" if swapped == 0 and d.width != d.height
                    else "the sidecar's geometry does not fit the array")
            raise ValueError(f"{js}: the array was zero wherever an exit texel falls outside "
                             f"the sample when it was saved, but is not for the "
                             f"{d.width}x{d.height} sample the sidecar names: {hint}; fix "
                             "the sidecar")
    return d


def _outside_energy(d: ScatteringData) -> tuple[float, float]:
    """Sums of |values| where x_o = x_i + d falls outside the width x height sample, and
    outside a height x width one (both 0 outside the sample for data that follow the
    convention). Reads only the rows near a border of either geometry."""
    h = d.kernel // 2
    geos = ((d.width, d.height), (d.height, d.width))
    near = np.zeros(d.n_texels, dtype=bool)
    for w, hh in geos:
        ys, xs = np.divmod(np.arange(d.n_texels), w)
        near |= (ys < h) | (ys >= hh - h) | (xs < h) | (xs >= w - h)
    rows = np.flatnonzero(near)
    step = max(1, (1 << 22) // d.n_offsets)
    tot = [0.0, 0.0]
    for s in range(0, len(rows), step):
        r = rows[s:s + step]
        blk = np.abs(np.asarray(d.values[:, r]))
        for j, (w, hh) in enumerate(geos):
            tot[j] += float(blk[:, ~exit_inside(w, hh, d.kernel, r)].sum(dtype=np.float64))
    return tot[0], tot[1]
