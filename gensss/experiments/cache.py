"""A result cache for the book's experiments: fitted models and computed tables on disk.

Everything a chapter computes that takes more than a moment goes through :func:`cached`:
its key is a SHA-256 of JSON-encoded *key parts* (what the result depends on), and the
file lives in ``data-synth/cache/<scale>/models/<name>-<hash>.<ext>``. The key always
includes :func:`code_version`, a hash of the code of every module that computes (all of
``gensss`` and its sub-packages except plotting and the command line), so a change to the
code of any of them invalidates every stored result (an edit of a comment or docstring
does not); no key carries a hand-bumped version. Each module's code hash is remembered by
the SHA-256 of its bytes in ``<cache>/code-hashes.json`` (:data:`CODE_MEMO`), so a new
process parses only the modules that changed.

- :func:`cached_fit` stores :class:`gensss.model.GenSSSModel` fits (``model.save``, atomic),
  keyed by the data's SHA-256 (from its sidecar for memory-mapped data written by
  :meth:`ScatteringData.save`, else a hash of the array and its geometry) and the fit
  arguments.
- :func:`cached_json` stores dicts of numbers, strings and arrays as JSON (atomic).
- :func:`cached` is the general form for any representation: pass ``save(obj, path)`` and
  ``load(path)``.

A file that cannot be read (corrupt, truncated, an older format) is recomputed, with a
:class:`CacheWarning` naming it. Set ``GENSSS_CACHE=off`` to recompute everything (results
are still written), or ``GENSSS_CACHE=readonly`` to use but never write the cache.
"""

from __future__ import annotations

import hashlib
import json
import os
import warnings
from collections.abc import Callable, Mapping
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from .. import scale as _scale
from .._code import CODE_MEMO, files_hash
from .._io import NotCached, atomic_write, computing_once, looking_up, lookup_only

__all__ = ["CacheWarning", "NotCached", "lookup_only", "looking_up", "cached", "cached_fit",
           "cached_json", "cache_dir", "code_version", "computing_sources", "data_key",
           "key_hash", "MODELS_SUBDIR", "PRESENTATION"]

_PKG = Path(__file__).resolve().parents[1]
_ROOT = _PKG.parent
MODELS_SUBDIR = "models"
#: Parts of the package (relative to ``gensss/``) whose source changes no computed result:
#: plotting, the command line and the entry point. Everything else is in the key.
PRESENTATION = ("plots", "cli.py", "__main__.py")


class CacheWarning(UserWarning):
    """A cache file was unreadable and its result is being recomputed."""


def computing_sources(package: str | os.PathLike | None = None) -> list[Path]:
    """Every ``.py`` file of the package (sub-packages included, recursively) whose source
    can change a computed result: all but :data:`PRESENTATION`, sorted by relative path."""
    root = Path(package) if package is not None else _PKG
    out = []
    for p in sorted(root.rglob("*.py"), key=lambda q: q.relative_to(root).as_posix()):
        rel = p.relative_to(root)
        if "__pycache__" in rel.parts or rel.parts[0] in PRESENTATION:
            continue
        out.append(p)
    return out


def _source_hash(package: str | os.PathLike | None = None) -> str:
    root = Path(package) if package is not None else _PKG
    return files_hash(computing_sources(root), root, _base() / CODE_MEMO,
                      write=_mode() != "readonly")


@lru_cache(maxsize=1)
def code_version() -> str:
    """SHA-256 (16 hex digits) of the code of every computing module of ``gensss``, its
    sub-packages included (:func:`computing_sources`), so editing the code of any of them
    invalidates every stored result; comments, docstrings and layout do not (the hash is
    of each module's syntax tree without docstrings, which the Python version prints: a
    result cached under another Python minor version is recomputed). Computed once per
    process: the source does not change under a running kernel, and a reloaded module is
    a new process in the book build."""
    return _source_hash()


def _sidecar_sha(values: Any) -> str | None:
    fn = getattr(values, "filename", None)
    if fn is None:
        base = getattr(values, "base", None)
        fn = getattr(base, "filename", None)
    if not fn:
        return None
    js = Path(fn).with_suffix(".json")
    try:
        head = json.loads(js.read_text())
    except (OSError, ValueError):
        return None
    sha = head.get("sha256")
    return str(sha) if sha else None


def data_key(data: Any) -> str:
    """SHA-256 identifying a ScatteringData: the sidecar's for memory-mapped data on disk,
    else a hash of the array bytes (in blocks), shape, dtype and geometry."""
    sha = _sidecar_sha(data.values)
    geom = f"{data.width}x{data.height}k{data.kernel}p{float(data.pitch_mm)!r}"
    if sha is not None:
        return hashlib.sha256(f"{sha}|{geom}".encode()).hexdigest()
    h = hashlib.sha256(f"{data.values.shape}|{data.values.dtype}|{geom}".encode())
    v = data.values
    step = max(1, (1 << 24) // max(1, v.shape[2]))
    for c in range(v.shape[0]):
        for s in range(0, v.shape[1], step):
            h.update(np.ascontiguousarray(v[c, s:s + step]).tobytes())
    return h.hexdigest()


def _jsonable(o: Any) -> Any:
    if isinstance(o, Mapping):
        return {str(k): _jsonable(v) for k, v in sorted(o.items(), key=lambda kv: str(kv[0]))}
    if isinstance(o, (list, tuple)):
        return [_jsonable(v) for v in o]
    if isinstance(o, np.ndarray):
        return {"__ndarray__": o.tolist(), "dtype": str(o.dtype)}
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, float) and not np.isfinite(o):
        return {"__float__": repr(o)}
    return o


def _unjson(o: Any) -> Any:
    if isinstance(o, dict):
        if "__ndarray__" in o:
            return np.asarray(o["__ndarray__"], dtype=o.get("dtype"))
        if "__float__" in o:
            return float(o["__float__"])
        return {k: _unjson(v) for k, v in o.items()}
    if isinstance(o, list):
        return [_unjson(v) for v in o]
    return o


def key_hash(key_parts: Any) -> str:
    """SHA-256 of the canonical JSON of ``key_parts`` plus :func:`code_version`."""
    payload = json.dumps({"parts": _jsonable(key_parts), "code": code_version()},
                         sort_keys=True, default=str)
    return hashlib.sha256(payload.encode()).hexdigest()


def cache_dir(scale: str | None = None, root: str | os.PathLike | None = None) -> Path:
    """``data-synth/cache/<scale>/models`` (created), or ``<root>/<scale>/models``."""
    base = Path(root) if root is not None else _base()
    d = base / _scale.current(scale) / MODELS_SUBDIR
    d.mkdir(parents=True, exist_ok=True)
    return d


def _base() -> Path:
    """The result cache's base folder: ``$GENSSS_RESULT_CACHE``, else data-synth/cache."""
    return Path(os.environ.get("GENSSS_RESULT_CACHE", _ROOT / "data-synth" / "cache"))


def _mode() -> str:
    m = os.environ.get("GENSSS_CACHE", "on").strip().lower() or "on"
    if m not in ("on", "off", "readonly"):
        raise ValueError(f"GENSSS_CACHE={m!r} is not one of on, off, readonly")
    return m


def cached(key_parts: Any, compute_fn: Callable[[], Any], save: Callable[[Any, Path], Any],
           load: Callable[[Path], Any], *, name: str = "result", suffix: str = ".npz",
           scale: str | None = None, directory: str | os.PathLike | None = None) -> Any:
    """Load the result stored under ``key_parts``, or compute, store and return it.

    Parameters
    ----------
    key_parts : JSON-able
        Everything the result depends on (data keys, arguments); :func:`code_version` is
        added.
    compute_fn : callable ``() -> obj``
    save : callable ``(obj, path)``
        Writes ``obj`` to ``path`` (should be atomic; :func:`gensss._io.atomic_write`).
    load : callable ``(path) -> obj``
        Raises on a corrupt file; the result is then recomputed with a :class:`CacheWarning`.
    name : str
        File-name prefix (the data's name, say).
    suffix : str
        File extension including the dot.
    scale, directory :
        Where the file goes: ``directory`` if given, else :func:`cache_dir` of ``scale``.

    Returns
    -------
    The loaded or computed object.
    """
    d = Path(directory) if directory is not None else cache_dir(scale)
    d.mkdir(parents=True, exist_ok=True)
    safe = "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in str(name)) or "result"
    path = d / f"{safe}-{key_hash(key_parts)[:16]}{suffix}"
    mode = _mode()
    if mode != "off" and path.exists():
        try:
            return load(path)
        except Exception as e:  # noqa: BLE001 - any unreadable file is recomputed
            warnings.warn(f"cache file {path} could not be read ({type(e).__name__}: {e}); "
                          "recomputing it", CacheWarning, stacklevel=2)
    if looking_up():
        raise NotCached(f"{path.name} is not in the result cache {d}")
    if mode == "readonly":
        return compute_fn()
    with computing_once(path):  # another process may be computing it right now
        if mode == "on" and path.exists():
            try:
                return load(path)
            except Exception:  # noqa: BLE001 - unreadable: computed below, warned above
                pass
        obj = compute_fn()
        save(obj, path)
    return obj


def _save_json(obj: Any, path: Path) -> None:
    atomic_write(path, json.dumps(_jsonable(obj)).encode())


def _load_json(path: Path) -> Any:
    return _unjson(json.loads(Path(path).read_text()))


def cached_json(key_parts: Any, compute_fn: Callable[[], Any], *, name: str = "result",
                scale: str | None = None, directory: str | os.PathLike | None = None) -> Any:
    """:func:`cached` for dicts/lists of numbers, strings and ndarrays, stored as JSON.
    Arrays come back as ndarrays (dtype kept), dict keys as strings."""
    def compute():
        # Return what a later load gives, so a first run and a cached run look the same.
        return _unjson(_jsonable(compute_fn()))

    return cached(key_parts, compute, _save_json, _load_json, name=name, suffix=".json",
                  scale=scale, directory=directory)


def _data_scale(data: Any, scale: str | None) -> str:
    if scale is not None:
        return _scale.current(scale)
    s = (getattr(data, "meta", None) or {}).get("scale")
    return s if s in _scale.SCALES else _scale.current(None)


def cached_fit(data: Any, *, scale: str | None = None,
               directory: str | os.PathLike | None = None, **fit_kwargs: Any):
    """:func:`gensss.fit.fit` with its model stored on disk, loaded when already computed.

    The key is the data's :func:`data_key`, every fit argument (defaults filled in, so
    ``fit(data)`` and ``fit(data, K=5)`` share a file) and :func:`code_version`. ``rng``
    must be an int or None for the key to mean something; ``device`` and ``progress`` are
    left out of it (they do not change the result on the CPU).

    The file is ``<cache>/<scale>/models/<data name>-<hash>.npz``; the scale is the data's
    own (its sidecar's ``meta.scale``) unless given.
    """
    import inspect

    from ..fit import fit
    from ..model import load_model

    sig = inspect.signature(fit)
    bound = sig.bind(data, **fit_kwargs)
    bound.apply_defaults()
    args = {k: v for k, v in bound.arguments.items()
            if k not in ("data", "device", "progress")}
    if not (args["rng"] is None or isinstance(args["rng"], (int, np.integer))):
        raise TypeError(f"cached_fit needs an int seed for rng (got {type(args['rng']).__name__}"
                        "); a Generator's state cannot be part of a cache key")
    if args.get("reading") is None and int(args["transform"]) == 14:
        from ..transforms import DEFAULT_READING
        args["reading"] = DEFAULT_READING
    key = {"kind": "gensss.fit", "data": data_key(data), "args": args}
    return cached(key, lambda: fit(data, **fit_kwargs), lambda m, p: m.save(p), load_model,
                  name=getattr(data, "name", "") or "data", suffix=".npz",
                  scale=_data_scale(data, scale), directory=directory)
