"""Chapter "The method on one material": the data, its transformation, the GA, the K sweep.

One function computes everything the chapter plots (book/01-method.ipynb).
"""

from __future__ import annotations

import time

import numpy as np

from ..fit import fit
from ..metrics import model_rmse
from .settings import settings

__all__ = ["run_method", "k_sweep"]


def k_sweep(model, data, Ks) -> dict:
    """RMSE and fit time of the K-term models nested in ``model`` (fitted with max(Ks) terms).

    The fit time of K terms is the search time plus the transformation plus the first K
    rounds, each measured (round j only depends on the rounds before it, so the first K rounds
    of a longer fit are exactly a K-term fit).
    """
    Ks = [int(k) for k in Ks if k <= model.K]
    base = model.fit_seconds - float(model.round_seconds.sum())
    rmse, secs, size = [], [], []
    for k in Ks:
        m = model.truncate(k)
        rmse.append(model_rmse(m, data))
        secs.append(base + float(model.round_seconds[:k].sum()))
        size.append(m.storage_bytes())
    return {"K": np.array(Ks), "rmse": np.array(rmse), "fit_seconds": np.array(secs),
            "storage_bytes": np.array(size)}


def run_method(scale: str | None = None, rng: int = 0, transform: int = 14,
               reading: str | None = None) -> dict:
    """Fit GenSSS to the chapter's material (a spatially varying albedo under a homogeneous
    dipole profile) and collect what the chapter shows.

    Returns
    -------
    dict with ``data`` (ScatteringData), ``model`` (GenSSSModel with K_max terms),
    ``channel`` (the channel shown), ``transformed`` ((N, D) R'' of that channel),
    ``k_sweep`` (see :func:`k_sweep`), ``scale``, ``seconds``.
    """
    from ..synth import albedo_material

    s = settings("method", scale)
    sc = s["scale"]
    W, H, k, kmax = s["width"], s["height"], s["kernel"], s["kmax"]
    t0 = time.perf_counter()
    data = albedo_material(W, H, k, rng=rng)
    model = fit(data, K=min(kmax, data.n_texels, data.n_offsets), transform=transform,
                reading=reading, rng=rng)
    c = 1
    T = model.transform.forward(np.asarray(data.values[c]), model.genes[c], radius=data.radius,
                                scale=model.scale[c])
    sweep = k_sweep(model, data, range(1, kmax + 1))
    return {"data": data, "model": model, "channel": c, "transformed": T, "k_sweep": sweep,
            "scale": sc, "seconds": time.perf_counter() - t0}
