"""Measured (or synthetic) heterogeneous scattering data in the reparameterized layout.

The layout is the one of Peers et al. (2006) and the GenSSS paper (Sect. 4.2): the 4D
spatial component R_d(x_i, x_o) of a planar sample is re-indexed by the offset
d = x_o - x_i inside a k x k kernel, giving per colour channel a matrix R'_d(x_i, d)
with one row per incident texel and one column per offset.
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ._io import atomic_write, check_output_dir, publish_mode, sha256_file

__all__ = ["ScatteringData", "load_data", "offsets", "radius", "exit_index", "exit_inside",
           "FORMAT_VERSION"]

FORMAT_VERSION = 1
_FLOATS = (np.float32, np.float64)


def _check_kernel(kernel: Any) -> int:
    if isinstance(kernel, bool) or not isinstance(kernel, (int, np.integer)):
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

    def __post_init__(self) -> None:
        v = self.values
        if not isinstance(v, np.ndarray):
            v = np.asarray(v)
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
            if isinstance(x, bool) or not isinstance(x, (int, np.integer)) or int(x) <= 0:
                raise ValueError(f"{nm} must be a positive integer, got {x!r}")
            setattr(self, nm, int(x))
        n, d = v.shape[1], v.shape[2]
        if n != self.width * self.height:
            raise ValueError(f"values has N = {n} rows but width*height = {self.width}*"
                             f"{self.height} = {self.width * self.height}")
        if d != self.kernel ** 2:
            raise ValueError(f"values has D = {d} columns but kernel {self.kernel} needs "
                             f"k*k = {self.kernel ** 2}")
        if not (np.isfinite(self.pitch_mm) and self.pitch_mm > 0):
            raise ValueError(f"pitch_mm must be a positive finite number, got {self.pitch_mm!r}")
        self.pitch_mm = float(self.pitch_mm)
        _check_values(v, self.allow_negative, "values")
        self.values = v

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
        """Write ``<path>.npy`` and its JSON sidecar ``<path>.json`` atomically.

        Returns the path of the ``.npy`` file.
        """
        npy, js = _paths(path)
        check_output_dir(npy)
        tmp = _write_npy_tmp(npy, np.asarray(self.values))
        try:
            digest = sha256_file(tmp)
            head = self.header()
            head["sha256"] = digest
            atomic_write(js, json.dumps(head, indent=2, default=_json_default).encode())
            os.replace(tmp, npy)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise
        return npy


def _json_default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serializable: {type(o)}")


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


def _write_npy_tmp(npy: Path, arr: np.ndarray) -> str:
    fd, tmp = tempfile.mkstemp(prefix=npy.name + ".", suffix=".part", dir=npy.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            np.lib.format.write_array(f, np.ascontiguousarray(arr), allow_pickle=False)
    except BaseException:
        os.unlink(tmp)
        raise
    publish_mode(tmp)
    return tmp


def load_data(path: str | os.PathLike, *, mmap: bool = True, verify: bool = True) -> ScatteringData:
    """Load a data set written by :meth:`ScatteringData.save`.

    Parameters
    ----------
    path : path to the ``.npy``, the ``.json`` or their common stem.
    mmap : memory-map the array (read-only) instead of reading it.
    verify : check the SHA-256 in the sidecar against the array file.
    """
    npy, js = _paths(path)
    for p in (npy, js):
        if not p.exists():
            raise FileNotFoundError(f"{p}: no such file (a data set is a .npy plus its .json "
                                    "sidecar)")
    try:
        head = json.loads(js.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"{js}: the sidecar is not valid JSON ({e}); the file is corrupt or "
                         "truncated") from None
    if head.get("format") != "gensss.ScatteringData":
        raise ValueError(f"{js}: not a gensss data sidecar (format={head.get('format')!r})")
    ver = head.get("format_version")
    if not isinstance(ver, int) or ver > FORMAT_VERSION:
        raise ValueError(f"{js}: format_version {ver!r} is newer than this gensss reads "
                         f"({FORMAT_VERSION}); upgrade gensss")
    if verify:
        digest = sha256_file(npy)
        if digest != head.get("sha256"):
            raise ValueError(f"{npy}: SHA-256 {digest[:12]}... does not match the sidecar's "
                             f"{str(head.get('sha256'))[:12]}...; the array is corrupt, truncated "
                             "or was changed after saving")
    try:
        arr = np.load(npy, mmap_mode="r" if mmap else None, allow_pickle=False)
    except (ValueError, OSError, EOFError) as e:
        raise ValueError(f"{npy}: cannot read the array ({e}); the file is corrupt or "
                         "truncated") from None
    if list(arr.shape) != list(head.get("shape", [])) or str(arr.dtype) != head.get("dtype"):
        raise ValueError(f"{npy}: array shape {arr.shape}/{arr.dtype} disagrees with the sidecar "
                         f"({head.get('shape')}/{head.get('dtype')})")
    try:
        return ScatteringData(arr, width=head["width"], height=head["height"],
                              kernel=head["kernel"], pitch_mm=head.get("pitch_mm", 1.0),
                              name=head.get("name", ""),
                              allow_negative=head.get("allow_negative", False),
                              meta=head.get("meta", {}))
    except (ValueError, TypeError, KeyError) as e:
        raise ValueError(f"{js}: metadata disagrees with the array: {e}") from None
