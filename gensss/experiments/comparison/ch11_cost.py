"""Chapter 11, "What accuracy costs": every representation and size of chapters 6-10 as a
point (storage, fit seconds, RMSE) per material, with the Pareto fronts.

- :func:`accuracy_cost` -- the points, the fit times of those that can decide measured again
  (:func:`retimed`).
- :func:`findings` -- the points with what they show: who is on each front, what each
  accuracy costs at the least (the paper makes no claim here, so there are no verdicts).
"""

from __future__ import annotations

import json

import numpy as np

from ... import scale as _scale
from ...data import json_default
from ..cache import cached_json
from .common import (
    METHOD_LABELS,
    cheapest,
    cheapest_in_time,
    comparison_data,
    comparison_settings,
    dkey,
    evaluated,
    gensss_kwargs,
    limited,
    method_kwargs,
    nmf_rank_at_paper_geometry,
    pareto_front,
)

__all__ = ["accuracy_cost", "retimed", "deciding", "findings", "PRICE_K"]

#: The GenSSS sizes whose RMSE the "what an accuracy costs" table prices.
PRICE_K = (1, 2, 5, 10, 20)


def accuracy_cost(scale: str | None = None, materials=None) -> dict:
    """Every representation and size as a point (storage, fit seconds, RMSE) per material.

    GenSSS K = 1..K_max (one fit, truncated), plain SVD at ``svd_K``, Tucker at the two
    Fig. 7 settings, Peers et al. at ``nmf_ranks`` and at the rank of Fig. 8 (equal storage
    at the paper's geometry), SubEdit at ``subedit_samples``, profile blending (Yatagawa et
    al. 2020; not in the paper) at ``blend_sizes`` and the homogeneous model.
    Returns ``{"scale", "materials": {name: [{"method", "label", "bytes", "seconds",
    "rmse", "cr_inv", "kind", "params"}]}}``; the points of :func:`deciding` have their
    ``seconds`` from :func:`retimed` (the fastest of its rounds), with ``seconds_max`` (the
    slowest), ``seconds_rounds`` and ``seconds_single`` (the fit's own record, one run).
    """
    sc = _scale.current(scale)
    s = comparison_settings(sc)
    names = list(materials) if materials is not None else list(s["pareto"])
    out = {}
    for n in names:
        d = comparison_data(n, sc)
        kmax = min(s["kmax"], d.n_texels, d.n_offsets)
        plan = [("gensss", f"K={K}", {"K": K}) for K in range(1, kmax + 1)]
        plan += [("svd", f"K={K}", {"K": K}) for K in s["svd_K"] if K <= kmax]
        plan += [("tucker", f"T={T},PD={P}", {"rank": T, "degree": P}) for T, P in s["tucker"]]
        ranks = set(s["nmf_ranks"]) | {min(nmf_rank_at_paper_geometry(
            n, 5, s["n_clusters"]).params["rank"], d.n_texels, d.n_offsets)}
        plan += [("nmf", f"r={r}", {"rank": r}) for r in sorted(ranks)]
        plan += [("subedit", f"S={S}", {"n_samples": S}) for S in s["subedit_samples"]]
        plan += [("blend", f"n={nb},m={m}", {"n_bases": nb, "subset": m})
                 for nb, m in s["blend_sizes"] if nb <= d.n_texels]
        plan += [("homogeneous", "g(d)", {})]
        pts = []
        for method, label, params in plan:
            e = evaluated(n, method, sc, **params)
            pts.append({"method": METHOD_LABELS[method], "label": label, **e, "kind": method,
                        "params": params})
        rt = retimed(n, sc, pts)
        for i, rounds in zip(rt["points"], rt["seconds"], strict=True):
            p = pts[i]
            p.update(seconds_single=p["seconds"], seconds=min(rounds), seconds_max=max(rounds),
                     seconds_rounds=list(rounds))
        out[n] = pts
    return {"scale": sc, "materials": out}


def deciding(points, within: float) -> list[int]:
    """The indices of the points that no other point beats in RMSE (at most theirs) at less
    than ``1/within`` of their fit time: those that may lie on the fit-time front, or be the
    fastest to reach some accuracy, if their single-run times are off by up to ``within``x."""
    return [i for i, p in enumerate(points)
            if not any(q["rmse"] <= p["rmse"] and within * q["seconds"] < p["seconds"]
                       for q in points)]


def retimed(name: str, sc: str, points) -> dict:
    """The fit times of :func:`deciding` points measured again, cached: ``time_rounds`` rounds
    (comparison settings) of every such fit, in a new random order each round, on one process
    and on the settings' threads, after one untimed fit of each method (first calls of a
    library and first touches of memory cost up to 2x: profile blending 0.47 s, then 0.27 s).
    GenSSS is one K_max fit a round (its K = 1..K_max times are the search plus the first K
    rounds), its seed that of the cached fit, so every round computes the same model.

    Returns ``{"points": indices into points, "seconds": [[one per round], ...]}``.
    """
    from ... import baselines
    from ...fit import fit

    s = comparison_settings(sc)
    idx = deciding(points, s["retime_within"])

    def job(p) -> str:  # one fit a job; GenSSS's K are truncations of its one K_max fit
        return json.dumps(["gensss", {}] if p["kind"] == "gensss" else [p["kind"], p["params"]],
                          sort_keys=True, default=json_default)

    jobs = list(dict.fromkeys(job(points[i]) for i in idx))
    R = int(s["time_rounds"])
    key = {"kind": "comparison.retime", "data": dkey(name, sc), "rounds": R,
           "jobs": jobs, "gensss": gensss_kwargs(sc),
           "solvers": {k: method_kwargs(k, sc, p) for k, p in map(json.loads, jobs)
                       if k != "gensss"}}

    def compute():
        data = comparison_data(name, sc)
        gkw = gensss_kwargs(sc)

        def run(j: str, first=False):
            kind, params = json.loads(j)
            if kind == "gensss":
                m = fit(data, **(dict(gkw, K=1, ga_options={"max_generations": 2}) if first
                                 else gkw))
                return [m.fit_seconds - float(m.round_seconds[K:].sum())
                        for K in range(1, m.K + 1)]
            return baselines.fit(kind, data, **method_kwargs(kind, sc, params)).fit_seconds

        for kind in dict.fromkeys(json.loads(j)[0] for j in jobs):  # warm-up: one of each
            run(next(j for j in jobs if json.loads(j)[0] == kind), first=True)
        order = np.random.default_rng(s["rng"])
        times: list[list] = [[] for _ in jobs]
        for _ in range(R):
            for i in order.permutation(len(jobs)):
                times[i].append(run(jobs[i]))
        return {"jobs": jobs, "times": times}

    res = cached_json(key, limited(sc, compute), name=f"{name}-retime", scale=sc)
    where = dict(zip(res["jobs"], res["times"], strict=True))
    secs = [[float(r[int(points[i]["params"]["K"]) - 1]) for r in where[job(points[i])]]
            if points[i]["kind"] == "gensss" else [float(t) for t in where[job(points[i])]]
            for i in idx]
    return {"points": idx, "seconds": secs}


def findings(scale: str | None = None) -> dict:
    """What chapter 11 shows.

    Returns :func:`accuracy_cost`'s result plus ``front`` {"bytes"|"seconds": {material:
    sorted methods on that Pareto front}}, ``gensss_owns_storage_front`` (materials whose
    storage front holds only GenSSS and the homogeneous model), ``price`` [{"material",
    "K", "target", "least_storage", "least_time", "least_time_tied"}] (for GenSSS's RMSE
    at each K of :data:`PRICE_K`, the cheapest point reaching it in storage and in fit time,
    see :func:`gensss.experiments.comparison.common.cheapest`, and the points whose fit
    times the rounds do not tell apart from the least:
    :func:`~gensss.experiments.comparison.common.cheapest_in_time`), ``steps`` {material:
    {"rmse_gain", "storage", "time"}} (GenSSS K = 1 to K = 5: how much lower the RMSE
    and how many times the storage and fit time), ``timing`` (how the fit times were
    measured: ``rounds``, ``points`` fitted again of ``of``, the median and largest ratio
    of a point's slowest to fastest round, and of its single run to its fastest round) and
    ``verdicts`` (none: the paper has no such claim).
    """
    sc = _scale.current(scale)
    ac = accuracy_cost(sc)
    mats = ac["materials"]
    front = {x: {n: sorted({p["method"] for p in pareto_front(pts, x)}) for n, pts in mats.items()}
             for x in ("bytes", "seconds")}
    owns = [n for n in mats if set(front["bytes"][n]) <= {"GenSSS", "homogeneous"}]
    price = []
    steps = {}
    for n, pts in mats.items():
        g = {p["label"]: p for p in pts if p["method"] == "GenSSS"}
        for K in PRICE_K:
            if f"K={K}" not in g:
                continue
            target = g[f"K={K}"]["rmse"]
            price.append({"material": n, "K": K, "target": target,
                          "least_storage": cheapest(pts, target, "bytes"),
                          "least_time": cheapest(pts, target, "seconds"),
                          "least_time_tied": cheapest_in_time(pts, target)})
        if "K=1" in g and "K=5" in g:
            a, b = g["K=1"], g["K=5"]
            steps[n] = {"rmse_gain": a["rmse"] / b["rmse"], "storage": b["bytes"] / a["bytes"],
                        "time": b["seconds"] / a["seconds"]}
    again = [p for pts in mats.values() for p in pts if "seconds_rounds" in p]
    spread = [p["seconds_max"] / p["seconds"] for p in again if p["seconds"] > 0]
    off = [p["seconds_single"] / p["seconds"] for p in again if p["seconds"] > 0]
    timing = {"rounds": int(comparison_settings(sc)["time_rounds"]), "points": len(again),
              "of": sum(map(len, mats.values())),
              "within": float(comparison_settings(sc)["retime_within"]),
              "spread_median": float(np.median(spread)) if spread else float("nan"),
              "spread_max": max(spread, default=float("nan")),
              "single_median": float(np.median(off)) if off else float("nan"),
              "single_range": (min(off, default=float("nan")), max(off, default=float("nan")))}
    return dict(ac, front=front, gensss_owns_storage_front=owns, price=price, steps=steps,
                timing=timing, verdicts=[])
