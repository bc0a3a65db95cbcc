"""Chapter "The transformation search": Fig. 4, Table 1's measured gains, GA vs grid vs CMA-ES.

- :func:`fit_kwargs` -- the fit settings of every search run at a scale (shared with the
  Table 2 chapter, so the ID 14 fits are computed once).
- :func:`fig4` -- per material, the rank-1 RMSE of plain SVD and of GenSSS with each
  transformation variant (IDs 1-15, ID 14 in both readings), the relative change, the GA's
  generations and seconds; every fit through :func:`gensss.experiments.cache.cached_fit`.
- :func:`reading_verdict` -- which reading of ID 14 comes closest to the paper's -3.835 %.
- :func:`optimizer_comparison` -- the GA against a dense grid over the genes (full-data
  rank-1 fitness) and CMA-ES, in accuracy and seconds, and the GA at several population
  sizes (:func:`ga_sweep_summary`);
- :func:`channel_sharing` -- per-channel genes against genes shared by the channels.

Cost: a GA run scores a population of chromosomes per generation; every score is a rank-1
SVD of a (search_rows, D) matrix. ``settings("search", scale)``
(:mod:`gensss.experiments.settings`) keeps each scale's budget; at smoke scale the GA is
capped at a few generations (the numbers show the pipeline works, not the paper's results).
"""

from __future__ import annotations

import time

import numpy as np

from .. import scale as _scale
from .. import transforms
from .cache import cached_fit, cached_json, data_key
from .paper import MEAN_CHANGE
from .settings import settings

__all__ = ["variants", "variant_label", "fit_kwargs", "fig4", "fig4_cell", "svd_rank1",
           "reading_verdict", "optimizer_comparison", "ga_sweep_summary", "channel_sharing",
           "sharing_pairs", "table1", "price"]

def variants() -> list[tuple[int, str | None]]:
    """(ID, reading) of every transformation variant: IDs 1-15, ID 14 in both readings."""
    out = []
    for i in transforms.ids():
        if i == 14:
            out += [(14, r) for r in transforms.READINGS]
        else:
            out.append((i, None))
    return out


def variant_label(tid: int, reading: str | None) -> str:
    return f"{tid} ({reading})" if reading else str(tid)


def fit_kwargs(scale: str | None, tid: int, reading: str | None = None, rng: int = 0) -> dict:
    """Fit settings of the search at ``scale``. The paper's choice (ID 14, default reading)
    is fitted with K = 5 so the Table 2 chapter reuses it; the others with K = 1 (a K = 5
    model truncated to 1 term is exactly the K = 1 fit with the same genes)."""
    cfg = settings("search", scale)
    if tid == 14 and reading is None:
        reading = transforms.DEFAULT_READING
    K = 5 if (tid == 14 and reading == transforms.DEFAULT_READING) else 1
    ga = {"max_generations": cfg["max_generations"]} if cfg["max_generations"] else None
    return dict(K=K, transform=int(tid), reading=reading, rng=int(rng),
                search_rows=cfg["search_rows"], ga_options=ga)


def _load(name: str, scale: str):
    from ..synth import load_material

    return load_material(name, scale, progress=False)


def svd_rank1(data) -> dict:
    """Rank-1 RMSE of plain SVD (no transformation) on all rows, cached."""
    from ..baselines.svd import fit_svd
    from ..metrics import model_rmse

    def compute():
        t = time.perf_counter()
        m = fit_svd(data, K=1)
        sec = time.perf_counter() - t
        return {"rmse": model_rmse(m, data),
                "rmse_per_channel": np.asarray(model_rmse(m, data, per_channel=True)),
                "seconds": sec}

    return cached_json({"kind": "svd-rank1", "data": data_key(data)}, compute,
                       name=f"{data.name}-svd1", scale=data.meta.get("scale"))


def fig4_cell(data, tid: int, reading: str | None, scale: str | None = None,
              rng: int = 0) -> dict:
    """One cell of Fig. 4: the GenSSS fit (cached) and its rank-1 RMSE on all rows."""
    from ..metrics import model_rmse

    sc = _scale.current(scale)
    kw = fit_kwargs(sc, tid, reading, rng)

    def compute():
        model = cached_fit(data, scale=sc, **kw)
        m1 = model.truncate(1)
        return {"rmse": model_rmse(m1, data),
                "rmse_per_channel": np.asarray(model_rmse(m1, data, per_channel=True)),
                "generations": [int(g["generations"]) for g in model.ga],
                "stop_reasons": [str(g["stop_reason"]) for g in model.ga],
                "evaluations": [int(g["n_evaluations"]) for g in model.ga],
                "search_seconds": model.search_seconds, "fit_seconds": model.fit_seconds,
                "genes": model.genes,
                "history": [{k: np.asarray(v) for k, v in h.items()} for h in model.history]}

    return cached_json({"kind": "fig4-cell", "data": data_key(data), "fit": kw}, compute,
                       name=f"{data.name}-fig4-{tid}{reading or ''}", scale=sc)


def fig4(scale: str | None = None, materials=None, which=None, rng: int = 0,
         progress: bool = False) -> dict:
    """The paper's Fig. 4 and the measured column of Table 1.

    Parameters
    ----------
    scale : str, optional
    materials : sequence of str, optional
        Default: ``settings("search", scale)["materials"]`` (all eight).
    which : sequence of (ID, reading), optional
        Default: :func:`variants` (16 variants).

    Returns
    -------
    dict with ``materials`` (M,), ``variants`` [(ID, reading)], ``labels`` (V,),
    ``rmse_svd`` (M,), ``rmse`` (M, V) rank-1 RMSE over all entries, ``change_pct`` (M, V)
    = 100 (rmse / rmse_svd - 1), ``mean_change_pct`` (V,), ``generations`` (M, V) mean GA
    generations per run, ``capped`` (M, V) whether a run hit the generation cap,
    ``search_seconds`` (M, V), ``order`` (M,) materials sorted by log RMSE of plain SVD,
    ``cells`` {(material, label): cell dict} and ``seconds`` (wall time of this call).
    """
    from ..synth import list_materials

    t0 = time.perf_counter()
    cfg = settings("search", scale)
    sc = cfg["scale"]
    names = list(materials or cfg["materials"] or list_materials())
    vs = [(int(t), r) for t, r in (which or variants())]
    M, V = len(names), len(vs)
    rmse, gens, secs = np.zeros((M, V)), np.zeros((M, V)), np.zeros((M, V))
    capped = np.zeros((M, V), dtype=bool)
    svd = np.zeros(M)
    cells = {}
    it = [(i, j) for i in range(M) for j in range(V)]
    if progress:
        from tqdm.auto import tqdm
        it = tqdm(it, desc="Fig. 4 fits", unit="fit")
    datas = {}
    for i, j in it:
        n = names[i]
        if n not in datas:
            datas[n] = _load(n, sc)
            svd[i] = svd_rank1(datas[n])["rmse"]
        t, r = vs[j]
        c = fig4_cell(datas[n], t, r, sc, rng)
        cells[(n, variant_label(t, r))] = c
        rmse[i, j] = c["rmse"]
        gens[i, j] = float(np.mean(c["generations"]))
        secs[i, j] = c["search_seconds"]
        capped[i, j] = any("generation" in s.lower() and "max" in s.lower()
                           for s in c["stop_reasons"])
    change = 100.0 * (rmse / svd[:, None] - 1.0)
    return {"scale": sc, "materials": names, "variants": vs,
            "labels": [variant_label(t, r) for t, r in vs], "rmse_svd": svd, "rmse": rmse,
            "change_pct": change, "mean_change_pct": change.mean(axis=0), "generations": gens,
            "capped": capped, "search_seconds": secs, "order": np.argsort(np.log(svd)),
            "cells": cells, "settings": dict(cfg), "seconds": time.perf_counter() - t0}


def mean_change(res: dict, tid: int, reading: str | None = None) -> float:
    """Mean rank-1 RMSE change (%) of one variant over the materials of :func:`fig4`."""
    return float(res["mean_change_pct"][res["labels"].index(variant_label(tid, reading))])


def reading_verdict(res: dict, tol_pp: float = 1.0) -> dict:
    """Which reading of ID 14 comes closest to the paper's -3.835 %, and whether any is
    within ``tol_pp`` percentage points of it."""
    paper = MEAN_CHANGE[14]
    ours = {r: mean_change(res, 14, r) for r in transforms.READINGS}
    best = min(ours, key=lambda r: abs(ours[r] - paper))
    return {"paper": paper, "ours": ours, "closest": best,
            "reproduced": abs(ours[best] - paper) <= tol_pp, "tol_pp": tol_pp}


def table1(res: dict | None = None, kernel: int = 35) -> list[dict]:
    """Rows of the reconstructed Table 1 with, where ``res`` (from :func:`fig4`) is given,
    the measured mean rank-1 RMSE change over its materials."""
    rows = transforms.table(kernel)
    measured = {} if res is None else {p["label"]: p for p in price(res)["rows"]}
    for row in rows:
        p = measured.get(variant_label(row["id"], row["reading"]))
        if p is not None:
            row["mean_change_pct"], row["median_search_s"] = p["change_pct"], p["seconds"]
    return rows


def price(res: dict) -> dict:
    """What each variant's accuracy costs in search time, from :func:`fig4`: per variant
    its ``label``, ``seconds`` (the GA search, median over the materials: one material's
    slow run does not move it), ``relative`` (rank-1 RMSE / plain SVD's, mean over the
    materials) and ``change_pct`` (the mean change, Table 1's column); ``front``, the labels
    no other variant beats in both (:func:`gensss.metrics.pareto_front`), fastest first."""
    from ..metrics import pareto_front

    rel = (res["rmse"] / res["rmse_svd"][:, None]).mean(axis=0)
    rows = [{"label": lab, "seconds": float(np.median(res["search_seconds"][:, j])),
             "relative": float(rel[j]), "change_pct": float(res["mean_change_pct"][j])}
            for j, lab in enumerate(res["labels"])]
    return {"rows": rows, "front": [p["label"] for p in pareto_front(rows, "seconds",
                                                                     "relative")]}


# --------------------------------------------------------------------------- optimizers


def _fitness(data, rows, t, channel):
    import torch

    from ..fit import channel_max, make_fitness

    A = torch.from_numpy(np.ascontiguousarray(data.values[channel:channel + 1, rows]))
    return make_fitness(A, t, data.radius, channel_max(data.values)[channel:channel + 1])


def _grid_axes(t, data, n_alpha: int, n_range: int):
    lo, hi = t.bounds(data)
    a = np.linspace(lo[0], hi[0], n_alpha)
    # Only the thresholds at the kernel's distinct radii change the transformation.
    radii = np.unique(np.round(data.radius, 9))
    # (the radii are rounded to merge equal ones: the corner's, hypot(8, 8), rounded above
    # the bound and was dropped, so the axis stopped at the next radius, 10.6 of 11.3)
    radii = radii[radii <= hi[1] * (1 + 1e-9)]
    idx = np.unique(np.round(np.linspace(0, len(radii) - 1, min(n_range, len(radii)))))
    return a, radii[idx.astype(int)]


def optimizer_comparison(scale: str | None = None, material: str | None = None,
                         channel: int = 1, rng: int = 0) -> dict:
    """The GA against a dense grid and CMA-ES on transformation 14 (default reading), one
    channel of one material.

    The grid scores every (alpha, range) pair on **all rows** (the ground truth of the
    search); the GA and CMA-ES search on the same ``search_rows`` subsample as the fits,
    with the same number of fitness evaluations (CMA-ES gets the GA's count), and their
    results are then scored on all rows. Fitness values are the GA's: the rank-1 RMSE in
    the original domain relative to the channel's RMS.

    Returns
    -------
    dict with ``material``, ``channel``, ``grid`` {``alpha`` (A,), ``range`` (R,),
    ``values`` (A, R), ``seconds``, ``x``, ``value``}, ``methods`` {name: {``x``,
    ``value`` (all rows), ``value_search``, ``seconds``, ``evaluations``, ``best`` per
    generation/iteration}}.
    """
    cfg = settings("search", scale)
    sc = cfg["scale"]
    name = material or cfg["compare"]
    data = _load(name, sc)
    kw = fit_kwargs(sc, 14, None, rng)

    def compute():
        return _compare(data, channel, kw, cfg, rng)

    return cached_json({"kind": "optimizers", "data": data_key(data), "channel": channel,
                        "fit": kw, "grid": list(cfg["grid"]),
                        "sweep": [list(cfg["ga_populations"]), int(cfg["ga_runs"])]},
                       compute, name=f"{name}-optimizers", scale=sc)


def _compare(data, channel, kw, cfg, rng) -> dict:
    from .. import ga
    from ..runtime import threads_for

    t = transforms.get(14, reading=kw["reading"])
    lo, hi = t.bounds(data)
    N = data.n_texels
    g = np.random.default_rng(rng)
    sr = kw["search_rows"]
    rows = np.arange(N) if sr is None or sr >= N else np.sort(g.choice(N, sr, replace=False))
    full = _fitness(data, np.arange(N), t, channel)
    sub = _fitness(data, rows, t, channel)

    a, r = _grid_axes(t, data, *cfg["grid"])
    pop = np.stack(np.meshgrid(a, r, indexing="ij"), -1).reshape(-1, 2)
    t0 = time.perf_counter()
    vals = full(pop).reshape(len(a), len(r))
    grid_sec = time.perf_counter() - t0
    k = int(np.argmin(vals))
    out = {"material": data.name, "channel": channel, "search_rows": len(rows),
           "grid": {"alpha": a, "range": r, "values": vals, "seconds": grid_sec,
                    "x": pop[k], "value": float(vals.flat[k]), "evaluations": len(pop)}}
    methods = {}

    t0 = time.perf_counter()
    res = ga.minimize(sub, lo, hi, rng=np.random.default_rng(rng).spawn(1)[0],
                      **(kw["ga_options"] or {}))
    sec = time.perf_counter() - t0
    methods["GA"] = {"x": np.asarray(res.x), "value_search": float(res.fun),
                     "value": float(full(np.asarray(res.x)[None])[0]), "seconds": sec,
                     "evaluations": int(res.n_evaluations),
                     "best": np.asarray(res.history["best"]),
                     "generations": int(res.generations)}

    import cma

    budget = int(res.n_evaluations)
    span = hi - lo
    es = cma.CMAEvolutionStrategy(np.full(len(lo), 0.5), 0.3,
                                  {"bounds": [0.0, 1.0], "maxfevals": budget,
                                   "seed": int(rng) + 12345, "verbose": -9})
    t0 = time.perf_counter()
    best, n_eval, trace = np.inf, 0, []
    xbest = lo + 0.5 * span
    while not es.stop() and n_eval < budget:
        X = np.asarray(es.ask())
        P = lo + np.clip(X, 0, 1) * span
        with threads_for(len(P) * len(rows) * data.n_offsets):
            f = sub(P)
        es.tell(list(X), list(f))
        n_eval += len(P)
        j = int(np.argmin(f))
        if f[j] < best:
            best, xbest = float(f[j]), P[j]
        trace.append(best)
    sec = time.perf_counter() - t0
    methods["CMA-ES"] = {"x": xbest, "value_search": best,
                         "value": float(full(np.asarray(xbest)[None])[0]), "seconds": sec,
                         "evaluations": n_eval, "best": np.asarray(trace),
                         "generations": len(trace)}
    out["methods"] = methods

    # The GA's population against its price: each size run from ``ga_runs`` seeds.
    opts = dict(kw["ga_options"] or {})
    opts.pop("population_size", None)
    sweep, seeds = [], np.random.default_rng(rng + 1).spawn(int(cfg["ga_runs"]))
    for P in cfg["ga_populations"]:
        for i, seed in enumerate(seeds):
            t0 = time.perf_counter()
            res = ga.minimize(sub, lo, hi, rng=seed, population_size=int(P), **opts)
            sec = time.perf_counter() - t0
            sweep.append({"population": int(P), "run": i, "x": np.asarray(res.x),
                          "value": float(full(np.asarray(res.x)[None])[0]),
                          "value_search": float(res.fun), "seconds": sec,
                          "evaluations": int(res.n_evaluations),
                          "generations": int(res.generations)})
    out["ga_sweep"] = sweep
    return out


def ga_sweep_summary(cmp: dict, tol_pct: float = 1.0) -> list[dict]:
    """Per population size of :func:`optimizer_comparison`'s GA sweep: the runs, how many
    came within ``tol_pct`` % of the grid optimum (all rows), the median and best all-rows
    value, and the median seconds and evaluations of one run."""
    g = cmp["grid"]["value"]
    out = []
    for P in sorted({r["population"] for r in cmp["ga_sweep"]}):
        rs = [r for r in cmp["ga_sweep"] if r["population"] == P]
        out.append({"population": P, "runs": len(rs),
                    "found": int(sum(100 * (r["value"] / g - 1) <= tol_pct for r in rs)),
                    "value": float(np.median([r["value"] for r in rs])),
                    "best": float(min(r["value"] for r in rs)),
                    "seconds": float(np.median([r["seconds"] for r in rs])),
                    "evaluations": int(np.median([r["evaluations"] for r in rs])),
                    "tol_pct": tol_pct})
    return out


def sharing_pairs() -> list[tuple[int, int, str]]:
    """The family's pairs of transformations that differ only in sharing their genes across
    the channels: (per-channel ID, shared ID, operator), from :mod:`gensss.transforms`
    (IDs 1 & 2 power, 4 & 5 log, 6 & 7 saturating exponential)."""
    fam = [transforms.get(i) for i in transforms.ids()]
    kind = {t.id: (t.op, t.normalized, t.ranged) for t in fam}
    return [(a.id, b.id, a.op) for a in fam for b in fam
            if a.per_channel and not b.per_channel and kind[a.id] == kind[b.id]]


def channel_sharing(res: dict, rtol: float = 1e-6) -> list[dict]:
    """Per-channel genes against genes shared by the three channels, per pair of
    :func:`sharing_pairs`, over the materials of :func:`fig4`: how often the per-channel
    variant is lower in rank-1 RMSE (beyond ``rtol``), how often higher, and the mean change
    against plain SVD of both.

    ``decides`` is False for the power pair: a power's rank-1 reconstruction
    (s u v^T)^(1/alpha) = s^(1/alpha) u^(1/alpha) (v^(1/alpha))^T is itself a rank-1 matrix
    (u, v >= 0 for non-negative data, Perron-Frobenius), and no rank-1 matrix has a lower
    RMSE than the truncated SVD (Eckart-Young), so at K = 1 both IDs can at best equal plain
    SVD, at alpha = 1, whatever the channels share."""
    out = []
    for a, b, op in sharing_pairs():
        ea = res["rmse"][:, res["labels"].index(str(a))]
        eb = res["rmse"][:, res["labels"].index(str(b))]
        out.append({"per_channel": a, "shared": b, "op": op, "decides": op != "pow",
                    "n": len(ea), "better": int(np.sum(ea < eb * (1 - rtol))),
                    "worse": int(np.sum(ea > eb * (1 + rtol))),
                    "change_per_channel": mean_change(res, a),
                    "change_shared": mean_change(res, b)})
    return out
