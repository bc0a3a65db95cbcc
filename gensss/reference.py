"""The naive GenSSS: what a MATLAB user would write. The correctness oracle of the fast path.

- the fitness of each chromosome transforms the *whole* channel, takes a full LAPACK SVD
  (``numpy.linalg.svd``) of it, keeps the first triplet, inverts and computes the RMSE;
- the population is scored one chromosome after another (no batching, no subsample);
- the final K terms come from the same full SVD (its first K triplets, equal to K rounds of
  rank-1 SVD on the residual in exact arithmetic).

It uses the same transformations and the same GA (:mod:`gensss.ga`), so the fast path in
:mod:`gensss.fit` can be compared with it on the result (RMSE, genes) and on the time.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from . import ga as _ga
from . import transforms
from .data import ScatteringData
from .fit import channel_max
from .model import GenSSSModel
from .runtime import threads_for

__all__ = ["fitness", "fit"]


def fitness(A: np.ndarray, t: transforms.Transform, genes: np.ndarray, radius: np.ndarray,
            scale: float) -> float:
    """Relative rank-1 RMSE in the original domain of one chromosome on one channel (N, D)."""
    T = t.forward(A, genes, radius=radius, scale=scale)
    U, s, Vt = np.linalg.svd(T, full_matrices=False)
    R1 = s[0] * np.outer(U[:, 0], Vt[0])
    back = t.inverse(R1, genes, radius=radius, scale=scale)
    rms = float(np.sqrt(np.mean(A.astype(np.float64) ** 2)))
    e = float(np.sqrt(np.mean((back.astype(np.float64) - A) ** 2)))
    return e / rms if rms > 0 else e


def fit(data: ScatteringData, K: int = 5, transform: int = 14, *, reading: str | None = None,
        rng: Any = 0, ga_options: dict | None = None) -> GenSSSModel:
    """GenSSS the straightforward way (same arguments as :func:`gensss.fit` where they exist)."""
    t0 = time.perf_counter()
    t = transforms.get(transform, reading=reading)
    N, D = data.n_texels, data.n_offsets
    if not 1 <= K <= min(N, D):
        raise ValueError(f"K must be in 1..min(N, D) = {min(N, D)}, got {K}")
    rng = np.random.default_rng(rng)
    r = data.radius
    scales = channel_max(data.values)
    lo, hi = t.bounds(data)
    seeds = rng.spawn(3)
    genes = np.zeros((3, t.n_genes))
    history, info = [], []
    if not t.per_channel:
        raise NotImplementedError("the reference implements per-channel transformations only")
    for c in range(3):
        A = np.asarray(data.values[c], dtype=np.float64)

        def fun(pop, A=A, c=c):
            # Small matrices on one thread: on a busy 2-core machine a multithreaded LAPACK
            # call on 120 x 49 is ~80x slower than a serial one (measured); large ones get
            # every thread, the reference's best case.
            with threads_for(A.size, blas=True):
                return np.array([fitness(A, t, g, r, scales[c]) for g in pop])

        res = _ga.minimize(fun, lo, hi, rng=seeds[c], **(ga_options or {}))
        genes[c] = res.x
        history.append(res.history)
        info.append({"channels": [c], "x": res.x.tolist(), "fun": res.fun,
                     "generations": res.generations, "stop_reason": res.stop_reason,
                     "n_evaluations": res.n_evaluations})
    search = time.perf_counter() - t0
    F = np.zeros((3, K, N))
    H = np.zeros((3, K, D))
    for c in range(3):
        A = np.asarray(data.values[c], dtype=np.float64)
        T = t.forward(A, genes[c], radius=r, scale=scales[c])
        U, s, Vt = np.linalg.svd(T, full_matrices=False)
        for j in range(K):
            f, h = U[:, j], s[j] * Vt[j]
            if h[np.argmax(np.abs(h))] < 0:  # the sign convention of gensss.factor
                f, h = -f, -h
            F[c, j], H[c, j] = f, h
    m = GenSSSModel(F=F.astype(data.dtype), H=H.astype(data.dtype), genes=genes, scale=scales,
                    transform_id=t.id, reading=t.reading, width=data.width,
                    height=data.height, kernel=data.kernel, history=history,
                    search_seconds=search, name=data.name, search_rows=N, ga=info)._of(data)
    m.fit_seconds = time.perf_counter() - t0
    return m
