"""Shared checks and small kernels of the baselines (not public API)."""

from __future__ import annotations

import numbers
from typing import Any

import numpy as np

from ..data import ScatteringData

__all__ = ["check_data", "check_int", "check_float", "values64", "truncated_svd",
           "seed_from"]


def check_data(data: Any, who: str) -> ScatteringData:
    """``data`` must be a :class:`ScatteringData` (the geometry travels with it)."""
    if not isinstance(data, ScatteringData):
        hint = ""
        if isinstance(data, np.ndarray):
            hint = (f" (got an ndarray of shape {data.shape}; wrap it: "
                    "ScatteringData(values, width=W, height=H, kernel=k))")
        raise TypeError(f"{who}: data must be a gensss.ScatteringData, got "
                        f"{type(data).__name__}{hint}")
    return data


def check_int(name: str, v: Any, who: str, *, lo: int = 1, hi: int | None = None,
              hi_why: str = "") -> int:
    """A positive integer parameter in [lo, hi]; errors name the parameter and the bound."""
    if isinstance(v, bool) or not isinstance(v, numbers.Integral):
        raise TypeError(f"{who}: {name} must be an integer, got {v!r} ({type(v).__name__})")
    v = int(v)
    if v < lo:
        raise ValueError(f"{who}: {name} must be >= {lo}, got {v}")
    if hi is not None and v > hi:
        raise ValueError(f"{who}: {name} = {v} is too large: at most {hi}{hi_why}")
    return v


def check_float(name: str, v: Any, who: str, *, lo: float = 0.0, strict: bool = True) -> float:
    if isinstance(v, bool) or not isinstance(v, numbers.Real) or not np.isfinite(v):
        raise TypeError(f"{who}: {name} must be a finite real number, got {v!r}")
    v = float(v)
    if (v <= lo) if strict else (v < lo):
        raise ValueError(f"{who}: {name} must be {'>' if strict else '>='} {lo}, got {v}")
    return v


def values64(data: ScatteringData, *, keep_float32: bool = False) -> np.ndarray:
    """The data as an in-memory, writable float64 (3, N, D) array (float32 data stay float32
    with ``keep_float32``: the precision GenSSS's own rank-1 rounds use).

    A memory-mapped data set (``load_data`` maps read-only) is read into memory here: torch
    warns on non-writable arrays, and every baseline reads the whole array anyway.
    """
    dt = np.float32 if keep_float32 and data.values.dtype == np.float32 else np.float64
    v = np.asarray(data.values, dtype=dt)
    if isinstance(v, np.memmap) or not v.flags.writeable:
        v = np.array(v, dtype=dt, copy=True)
    return v


def seed_from(rng: Any) -> int:
    """An int seed for libraries that take ``random_state`` (sklearn), drawn from ``rng``."""
    return int(np.random.default_rng(rng).integers(0, 2 ** 31 - 1))


def truncated_svd(A: np.ndarray, K: int, *, device: Any = None) -> tuple[np.ndarray, np.ndarray]:
    """Rank-K truncated SVD ``A ≈ F.T @ H``, F (K, N), H (K, D) with the singular values in H.

    Uses ``gensss.factor.rank1_terms`` (K rounds of rank-1 SVD on the residual, the kernel
    GenSSS uses), so that the plain-SVD baseline and GenSSS share one factorization, at the
    precision and tolerance of ``A``'s dtype (float32: 1e-6; float64: 1e-12).
    """
    from ..factor import rank1_terms

    F, H = rank1_terms(A, K, device=device)
    return np.asarray(F, dtype=np.float64), np.asarray(H, dtype=np.float64)
