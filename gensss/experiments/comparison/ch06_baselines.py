"""Chapter 6, "SVD, Tucker and NMF": GenSSS against Tucker (Fig. 7) and NMF (Peers et al.,
Fig. 8) at equal storage, and K rounds of rank-1 SVD against the truncated SVD.

- :func:`fig7` -- Tucker (T = 20, PD = 7 and T = 30, PD = 4) against SVD K = 15 + ID 14,
  with profile blending (Yatagawa et al. 2020; not in the paper) at GenSSS K = 15's storage.
- :func:`fig8` -- NMF (Peers et al.) against GenSSS at equal storage (budget.py), with
  profile blending at the same budget.
- :func:`rank1_vs_svd` -- K rounds of rank-1 SVD against numpy's truncated SVD.
- :func:`findings` -- all three with what they show and their verdicts (the chapter and
  the claims ledger both read it).
"""

from __future__ import annotations

import time

import numpy as np

from ... import scale as _scale
from ...storage import gensss_bytes
from .. import ledger as _ledger
from ..cache import cached_json
from ..paper import FIG7, FIG8, FIG14, GEOMETRY
from .common import (
    METHOD_LABELS,
    best_at_budget,
    blend_at_budget,
    comparison_data,
    comparison_settings,
    dkey,
    evaluated,
    limited,
    nmf_rank_at_paper_geometry,
    tolerance,
    verdict,
)

__all__ = ["fig7", "fig8", "rank1_vs_svd", "findings", "RANK1_TOL"]

#: K rounds of rank-1 SVD equal the truncated SVD up to round-off: the largest difference
#: of the two rank-K approximations relative to max |A| must stay below this (double
#: precision round-off over K rounds is ~1e-15 per entry; 1e-8 leaves room for the
#: iterative solver's own tolerance).
RANK1_TOL = 1e-8


def fig7(scale: str | None = None, materials=FIG7) -> dict:
    """Fig. 7: RMSE of Tucker (T = 20, PD = 7), Tucker (T = 30, PD = 4) and SVD K = 15 +
    ID 14 (GenSSS K = 15) per material, with their storage and fit seconds, and profile
    blending (not in the paper) at GenSSS K = 15's storage here
    (:func:`gensss.experiments.comparison.common.blend_at_budget`).

    Returns ``{"scale", "materials", "labels", "rmse", "rmse_interior", "bytes", "seconds",
    "rel_gap", "paper_bytes", "blend_params"}`` with arrays of shape (n_materials, 4),
    columns the two Tuckers, profile blending, GenSSS (``rmse_interior``: see
    :func:`evaluate`); ``rel_gap`` is each method's
    storage relative to GenSSS K = 15's, minus 1 (the paper's "nearly equal storage");
    ``paper_bytes`` the storages at the paper's geometry (storage formulas, the same
    parameters); ``blend_params`` per material the blend's ``n_bases`` and ``subset``.
    """
    from ...baselines.budget import storage_of
    from ...baselines.tucker import tucker_bytes

    sc = _scale.current(scale)
    s = comparison_settings(sc)
    labels = [f"Tucker (T = {T}, PD = {P})" for T, P in s["tucker"]] + \
        [METHOD_LABELS["blend"], "GenSSS K = 15"]  # the paper: "SVD (K=15) + transformation ID 14"
    out = {k: np.zeros((len(materials), len(labels)))
           for k in ("rmse", "bytes", "seconds", "rmse_interior")}
    bp = [blend_at_budget(n, sc, 15)["params"] for n in materials]
    for i, n in enumerate(materials):
        evs = [evaluated(n, "tucker", sc, rank=T, degree=P) for T, P in s["tucker"]]
        evs.append(evaluated(n, "blend", sc, **bp[i]))
        evs.append(evaluated(n, "gensss", sc, K=15))
        for j, e in enumerate(evs):
            for k in out:
                out[k][i, j] = e[k]
    out["rel_gap"] = out["bytes"] / out["bytes"][:, -1:] - 1.0
    out["paper_bytes"] = np.array([
        [tucker_bytes(*GEOMETRY[n], T, P) for T, P in s["tucker"]]
        + [storage_of("blend", GEOMETRY[n], **bp[i]), gensss_bytes(*GEOMETRY[n], 15)]
        for i, n in enumerate(materials)], dtype=np.int64)
    return {"scale": sc, "materials": list(materials), "labels": labels, **out,
            "blend_params": bp}


def fig8(scale: str | None = None, materials=FIG8, K: int = 5) -> dict:
    """Fig. 8: NMF (Peers et al.) against GenSSS at equal storage.

    The budget is GenSSS's storage at ``K`` terms. On the data fitted here NMF is at its
    best at that budget (:func:`gensss.experiments.comparison.common.best_at_budget`: the
    ranks and cluster counts within 5 % of it fitted, the lowest RMSE kept; ``tried``
    lists them). Second, the rank that matches the budget at the paper's geometry
    (:data:`GEOMETRY`; :func:`gensss.baselines.budget.match_storage` with the settings'
    ``n_clusters``), fitted on the same data: NMF pays C·3·k² doubles for its cluster
    profiles whatever the sample size, which weighs less on the paper's larger samples.

    Profile blending (Yatagawa et al. 2020; not in the paper) is fitted at the same budget
    on the data here (:func:`gensss.experiments.comparison.common.blend_at_budget`): its
    per-kernel storage is a few bases, so one match serves both geometries.

    Returns ``{"scale", "materials", "labels", "rmse", "rmse_interior", "bytes", "seconds",
    "rank", "n_clusters", "tried", "rule", "rel_gap", "rank_paper", "rule_paper",
    "rel_gap_paper", "blend_params", "blend_rule", "blend_rel_gap"}``: ``rmse``,
    ``rmse_interior``, ``bytes`` and ``seconds`` have shape (n_materials, 4) (NMF
    at its best here, NMF at the rank matched at the paper's geometry, GenSSS, profile
    blending); ``rank``/``n_clusters`` are those of the best NMF here;
    ``rel_gap`` is its storage relative to the budget, minus 1;
    ``rel_gap_paper`` the same at the paper's geometry.
    """
    sc = _scale.current(scale)
    s = comparison_settings(sc)
    labels = ["Peers et al. (NMF), at its best at equal storage here",
              "Peers et al. (NMF), equal storage at the paper's size", f"GenSSS (K = {K})",
              f"{METHOD_LABELS['blend']}, equal storage here"]
    out = {k: np.zeros((len(materials), 4))
           for k in ("rmse", "bytes", "seconds", "rmse_interior")}
    ranks, rules, gaps, pranks, prules, pgaps = [], [], [], [], [], []
    clusters, tried = [], []
    blends = [blend_at_budget(n, sc, K) for n in materials]
    for i, n in enumerate(materials):
        d = comparison_data(n, sc)
        best = best_at_budget(n, "nmf", sc, gensss_bytes(d.width, d.height, d.kernel, K))
        mp = nmf_rank_at_paper_geometry(n, K, s["n_clusters"])
        rp = min(mp.params["rank"], d.n_texels, d.n_offsets)
        ranks.append(best["params"]["rank"])
        clusters.append(best["params"].get("n_clusters", s["n_clusters"]))
        tried.append(best["table"])
        rules.append(best["rule"])
        gaps.append(best["rel_gap"])
        pranks.append(rp)
        prules.append(mp.rule)
        pgaps.append(mp.rel_gap)
        evs = (best["eval"],
               evaluated(n, "nmf", sc, rank=rp), evaluated(n, "gensss", sc, K=K),
               evaluated(n, "blend", sc, **blends[i]["params"]))
        for j, e in enumerate(evs):
            for k in out:
                out[k][i, j] = e[k]
    return {"scale": sc, "materials": list(materials), "labels": labels, "K": K, **out,
            "rank": np.array(ranks), "n_clusters": np.array(clusters), "tried": tried,
            "rule": rules, "rel_gap": np.array(gaps),
            "rank_paper": np.array(pranks), "rule_paper": prules,
            "rel_gap_paper": np.array(pgaps), "blend_params": [b["params"] for b in blends],
            "blend_rule": [b["rule"] for b in blends],
            "blend_rel_gap": np.array([b["rel_gap"] for b in blends])}


def rank1_vs_svd(scale: str | None = None, name: str = "marble_closeup", K: int = 15,
                 channel: int = 1) -> dict:
    """K rounds of rank-1 SVD on the residual (:func:`gensss.factor.rank1_terms`) against
    the rank-K truncated SVD of LAPACK (numpy), on one channel of the data.

    Returns ``max_abs`` (max |A_rounds − A_svd|), ``relative`` (over max |A|), the
    singular values both ways (``s_rounds`` = ||h_j||, ``s_svd``), ``s_next`` (the
    (K+1)-th singular value: the rank-K truncation is unique when it is below s_K) and the
    seconds each took (cached with the result: they are those of the first run).
    """
    from ...factor import rank1_terms

    sc = _scale.current(scale)

    def compute():
        A = np.ascontiguousarray(comparison_data(name, sc).values[channel], dtype=np.float64)
        t = time.perf_counter()
        F, Hm = rank1_terms(A, K)
        t_rounds = time.perf_counter() - t
        t = time.perf_counter()
        u, sv, vt = np.linalg.svd(A, full_matrices=False)
        t_svd = time.perf_counter() - t
        Ar, As = F.T @ Hm, (u[:, :K] * sv[:K]) @ vt[:K]
        diff = float(np.abs(Ar - As).max())
        return {"scale": sc, "material": name, "K": K, "channel": channel, "max_abs": diff,
                "relative": diff / float(np.abs(A).max()),
                "s_rounds": np.linalg.norm(Hm, axis=1), "s_svd": sv[:K],
                "s_next": float(sv[K]) if K < len(sv) else 0.0,
                "seconds_rounds": t_rounds, "seconds_svd": t_svd}

    return cached_json({"kind": "comparison.rank1-vs-svd", "data": dkey(name, sc), "K": K,
                        "channel": channel}, limited(sc, compute), name=f"{name}-rank1-vs-svd",
                       scale=sc)


def findings(scale: str | None = None) -> dict:
    """What chapter 6 shows, with its verdicts: :func:`fig7`, :func:`fig8` and
    :func:`rank1_vs_svd`, each with the comparisons the chapter states.

    Returns
    -------
    dict with ``scale`` and

    - ``fig7``: the result of :func:`fig7` plus ``won`` / ``lost`` (materials where
      GenSSS K = 15's RMSE is below / not below the better Tucker's), ``won_interior``
      (the same over the interior texels), ``ratio`` (n_materials,) GenSSS RMSE over the
      better Tucker's, ``paper_storage_gap`` (n_materials, 2) each Tucker's storage at the
      paper's geometry relative to GenSSS's, minus 1, ``blend_ratio`` profile blending's
      RMSE over GenSSS K = 15's, and ``reproduced`` (won everywhere);
    - ``fig8``: the result of :func:`fig8` plus ``won_best`` / ``lost_best`` (against
      NMF at its best at equal storage here: these decide ``reproduced``), ``won_paper`` /
      ``lost_paper`` (against the NMF rank of equal storage at the paper's size),
      ``n_won_here`` (= len(won_best)), ``n_won_interior``, ``paper_ratio`` {material: Fig. 14's
      rendered-image RMSE ratio NMF / GenSSS}, ``n_won_blend`` (materials where GenSSS's
      RMSE is below profile blending's at the same budget), ``blend_ratio`` (blending's
      RMSE over GenSSS's) and ``reproduced``;
    - ``rank1``: the result of :func:`rank1_vs_svd` plus ``s_agreement`` (max |s_j
      rounds − s_j LAPACK| / s_1), ``tol`` (:data:`RANK1_TOL`) and ``reproduced``;
    - ``verdicts``: the chapter's rows of the claims ledger (:func:`gensss.experiments.
      ledger.row`).
    """
    sc = _scale.current(scale)
    src = "gensss.experiments.comparison."
    r7 = fig7(sc)
    nt = len(comparison_settings(sc)["tucker"])                    # the Tucker columns
    g7, t7 = r7["rmse"][:, -1], r7["rmse"][:, :nt].min(axis=1)
    gi, ti = r7["rmse_interior"][:, -1], r7["rmse_interior"][:, :nt].min(axis=1)
    names7 = r7["materials"]
    f7 = dict(r7, won=[n for n, a, b in zip(names7, g7, t7, strict=True) if a < b],
              lost=[n for n, a, b in zip(names7, g7, t7, strict=True) if not a < b],
              won_interior=[n for n, a, b in zip(names7, gi, ti, strict=True) if a < b],
              ratio=g7 / t7,
              paper_storage_gap=r7["paper_bytes"][:, :nt] / r7["paper_bytes"][:, -1:] - 1.0,
              blend_ratio=r7["rmse"][:, nt] / g7)
    f7["reproduced"] = not f7["lost"]

    r8 = fig8(sc)
    names8 = r8["materials"]
    w_paper = r8["rmse"][:, 2] < r8["rmse"][:, 1]
    w_best = r8["rmse"][:, 2] < r8["rmse"][:, 0]
    f8 = dict(r8, won_paper=[n for n, w in zip(names8, w_paper, strict=True) if w],
              lost_paper=[n for n, w in zip(names8, w_paper, strict=True) if not w],
              won_best=[n for n, w in zip(names8, w_best, strict=True) if w],
              lost_best=[n for n, w in zip(names8, w_best, strict=True) if not w],
              n_won_here=int(np.sum(w_best)),
              n_won_interior=int(np.sum(r8["rmse_interior"][:, 2] < r8["rmse_interior"][:, 1])),
              paper_ratio={n: v["nmf"][1] / v["gensss"][1] for n, v in FIG14.items()},
              n_won_blend=int(np.sum(r8["rmse"][:, 2] < r8["rmse"][:, 3])),
              blend_ratio=r8["rmse"][:, 3] / r8["rmse"][:, 2])
    f8["reproduced"] = not f8["lost_best"]     # against NMF at its best at equal storage

    e = rank1_vs_svd(sc)
    s_agree = float(np.max(np.abs(np.asarray(e["s_rounds"]) - np.asarray(e["s_svd"])))
                    / e["s_svd"][0])
    f1 = dict(e, s_agreement=s_agree, tol=RANK1_TOL, reproduced=bool(e["relative"] < RANK1_TOL))

    rows = [
        _ledger.row(
            "Fig. 7: SVD K = 15 + ID 14 is more accurate than Tucker (T = 20, PD = 7; T = 30, "
            "PD = 4) at nearly equal storage", "\u201cmore visually accurate\u201d (its bars are "
            f"lost; read here as a lower RMSE on all {len(names7)} materials shown)",
            f"lower on {len(f7['won'])}/{len(names7)} (" + ", ".join(
                f"{n}: {g:.3g} vs {t:.3g}" for n, g, t in zip(names7, g7, t7, strict=True))
            + ")", verdict(f7["reproduced"]), src + "fig7",
            (f"Tucker is better on {', '.join(f7['lost'])}; " if f7["lost"] else "")
            + f"interior texels only: GenSSS lower on {len(f7['won_interior'])}/{len(names7)}; "
            + "data-space RMSE; Tucker's storage against GenSSS's here: " + ", ".join(
                f"{lab} {100 * r7['rel_gap'][:, j].min():+.1f} to "
                f"{100 * r7['rel_gap'][:, j].max():+.1f} %"
                for j, lab in enumerate(r7["labels"][:-2]))),
        _ledger.row(
            "Fig. 8: GenSSS K = 5 is more accurate than NMF (Peers et al.) at equal storage",
            "lower RMSE", f"lower on {len(f8['won_best'])}/{len(names8)} against NMF at its "
            "best at equal storage here (rank/clusters " + ", ".join(
                f"{int(r)}/{int(c)}" for r, c in zip(r8["rank"], r8["n_clusters"], strict=True))
            + f"); on {len(f8['won_paper'])}/{len(names8)} against the rank of equal storage "
            "at the paper's size (" + ", ".join(str(int(r)) for r in r8["rank_paper"]) + ")",
            verdict(f8["reproduced"]), src + "fig8",
            "materials of Fig. 14 (Fig. 8's are lost); NMF's rank and cluster count chosen by "
            "its own RMSE among the settings within 5 % of the budget; data-space RMSE; "
            f"interior texels only: GenSSS lower on {f8['n_won_interior']}/{len(names8)}"),
        _ledger.row(
            "K rounds of rank-1 SVD equal the rank-K truncated SVD", "equal (theory)",
            f"max |difference| {e['relative']:.1e} of max |A| (K = {e['K']}, {e['material']})",
            verdict(f1["reproduced"]), src + "rank1_vs_svd",
            f"tolerance {tolerance(RANK1_TOL)} of max |A|", kind="arithmetic"),
    ]
    return {"scale": sc, "fig7": f7, "fig8": f8, "rank1": f1, "verdicts": rows}
