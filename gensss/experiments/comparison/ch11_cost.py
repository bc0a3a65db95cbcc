"""Chapter 11, "What accuracy costs": every representation and size of chapters 6-10 as a
point (storage, fit seconds, RMSE) per material, with the Pareto fronts.

- :func:`accuracy_cost` -- the points.
- :func:`findings` -- the points with what they show: who is on each front, what each
  accuracy costs at the least (the paper makes no claim here, so there are no verdicts).
"""

from __future__ import annotations

from ... import scale as _scale
from .common import (
    METHOD_LABELS,
    cheapest,
    cheapest_in_time,
    comparison_data,
    comparison_settings,
    evaluated,
    nmf_rank_at_paper_geometry,
    pareto_front,
)

__all__ = ["accuracy_cost", "findings", "PRICE_K"]

#: The GenSSS sizes whose RMSE the "what an accuracy costs" table prices.
PRICE_K = (1, 2, 5, 10, 20)


def accuracy_cost(scale: str | None = None, materials=None) -> dict:
    """Every representation and size as a point (storage, fit seconds, RMSE) per material.

    GenSSS K = 1..K_max (one fit, truncated), plain SVD at ``svd_K``, Tucker at the two
    Fig. 7 settings, Peers et al. at ``nmf_ranks`` and at the rank of Fig. 8 (equal storage
    at the paper's geometry), SubEdit at ``subedit_samples``, profile blending (Yatagawa et
    al. 2020; not in the paper) at ``blend_sizes`` and the homogeneous model.
    Returns ``{"scale", "materials": {name: [{"method", "label", "bytes", "seconds",
    "rmse", "cr_inv"}]}}``.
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
            pts.append({"method": METHOD_LABELS[method], "label": label, **e})
        out[n] = pts
    return {"scale": sc, "materials": out}


def findings(scale: str | None = None) -> dict:
    """What chapter 11 shows.

    Returns :func:`accuracy_cost`'s result plus ``front`` {"bytes"|"seconds": {material:
    sorted methods on that Pareto front}}, ``gensss_owns_storage_front`` (materials whose
    storage front holds only GenSSS and the homogeneous model), ``price`` [{"material",
    "K", "target", "least_storage", "least_time", "least_time_tied"}] (for GenSSS's RMSE
    at each K of :data:`PRICE_K`, the cheapest point reaching it in storage and in fit time,
    see :func:`gensss.experiments.comparison.common.cheapest`, and the points whose fit
    times are within the timing noise of the least, which a single run cannot rank:
    :func:`~gensss.experiments.comparison.common.cheapest_in_time`), ``steps`` {material:
    {"rmse_gain", "storage", "time"}} (GenSSS K = 1 to K = 5: how much lower the RMSE
    and how many times the storage and fit time) and ``verdicts`` (none: the paper has
    no such claim).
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
    return dict(ac, front=front, gensss_owns_storage_front=owns, price=price, steps=steps,
                verdicts=[])
