"""Chapter 7, "The K sweep": Fig. 9a/c (RMSE and CR against K = 1..20) and the fit time,
from one K_max fit per material (a K-term model is its exact truncation).

- :func:`k_sweep` -- per material, RMSE, CR and fit seconds at every K.
- :func:`findings` -- the sweep with what it shows and its verdicts (the chapter and the
  claims ledger both read it).
"""

from __future__ import annotations

import numpy as np

from ... import scale as _scale
from ...storage import format_size, gensss_bytes, measured_bytes
from .. import ledger as _ledger
from ..paper import ALL, FIG10, FIG11, GEOMETRY, TABLE2, cr_inverse
from .common import comparison_settings, fit_representation, gensss_sweep, tolerance, verdict

__all__ = ["k_sweep", "findings", "RISE_TOL", "CR_TOL"]

#: The RMSE "rises with K" only where RMSE(K+1) − RMSE(K) exceeds this fraction of
#: RMSE(K = 1): smaller steps are the round-off of the sums over 3·N·D entries.
RISE_TOL = 1e-9
#: Our CR at K = 5 at the paper's geometry matches Table 2's when within this many units
#: of its x in 1/x: the paper seems to divide its rounded sizes.
CR_TOL = 1.0


def k_sweep(scale: str | None = None, materials=ALL) -> dict:
    """Fig. 9a/c plus fit time: per material, RMSE, CR and fit seconds for K = 1..K_max,
    all from one K_max fit (exact truncations).

    Returns ``{"scale", "K", "materials": {name: {"rmse", "cr_inv", "cr_inv_paper",
    "fit_seconds", "search_seconds", "bytes"}}}``; ``cr_inv_paper`` is measured / factored
    at the paper's geometry (the storage formulas), which does not depend on the scale.
    """
    sc = _scale.current(scale)
    kmax = comparison_settings(sc)["kmax"]
    out = {}
    for n in materials:
        ev = gensss_sweep(n, sc)
        Ks = np.arange(1, len(ev) + 1)
        full = fit_representation(n, "gensss", sc)
        W, H, k = GEOMETRY[n]
        out[n] = {"K": Ks, "rmse": np.array([e["rmse"] for e in ev]),
                  "bytes": np.array([e["bytes"] for e in ev]),
                  "cr_inv": np.array([e["cr_inv"] for e in ev]),
                  "fit_seconds": np.array([e["seconds"] for e in ev]),
                  "search_seconds": float(full.search_seconds),
                  "cr_inv_paper": np.array([measured_bytes(W, H, k) / gensss_bytes(W, H, k, int(j))
                                            for j in Ks])}
    return {"scale": sc, "K": np.arange(1, kmax + 1), "materials": out}


def findings(scale: str | None = None) -> dict:
    """What chapter 7 shows, with its verdicts.

    Returns :func:`k_sweep`'s result plus ``rises`` (materials where the RMSE rises with
    K by more than :data:`RISE_TOL` of RMSE(K = 1)), ``gain`` {material: RMSE(1) /
    RMSE(K_max)}, ``search_share`` (mean over materials of the search's share of the
    K_max fit time), ``cr_k5`` {material: x of CR = 1/x at K = 5 at the paper's geometry},
    ``cr_k5_matches`` {material: within :data:`CR_TOL` of Table 2}, ``cr_falls`` (the CR
    falls with K on every material), ``checkpoints`` [(material, K, ours, paper)] (sizes
    at the paper's geometry the paper prints in Figs 10 and 11) and ``verdicts``.
    """
    sc = _scale.current(scale)
    src = "gensss.experiments.comparison."
    ks = k_sweep(sc)
    mats = ks["materials"]
    rises = [n for n, m in mats.items()
             if np.any(np.diff(m["rmse"]) > RISE_TOL * m["rmse"][0])]
    gain = {n: float(m["rmse"][0] / m["rmse"][-1]) for n, m in mats.items()}
    share = float(np.mean([m["search_seconds"] / m["fit_seconds"][-1] for m in mats.values()]))
    cr = {n: m["cr_inv_paper"] for n, m in mats.items()}
    cr5 = {n: float(c[4]) for n, c in cr.items() if len(c) >= 5}
    cr5_ok = {n: abs(v - cr_inverse(TABLE2[n]["cr"])) <= CR_TOL for n, v in cr5.items()
              if n in TABLE2}
    falls = all(bool(np.all(np.diff(c) < 0)) for c in cr.values())
    checks = [("chessboard_8x8", 1, FIG10["chessboard_8x8"][1][0]),
              ("chessboard_8x8", 2, FIG10["chessboard_8x8"][2][0]),
              ("chessboard_4x4", 10, FIG11["chessboard_4x4"]["gensss"][0])]
    checkpoints = [(n, K, format_size(gensss_bytes(*GEOMETRY[n], K)), p) for n, K, p in checks]
    nK = len(ks["K"])
    paper_cr = [cr_inverse(t["cr"]) for t in TABLE2.values()]
    rows = [
        _ledger.row(
            f"Fig. 9a: RMSE falls as K grows (K = 1..{nK})", "decreasing in K",
            f"RMSE(K=1) / RMSE(K={nK}) = {min(gain.values()):.3g}–{max(gain.values()):.3g}; "
            + ("non-increasing on every material" if not rises
               else "rises somewhere on " + ", ".join(rises)),
            verdict(not rises), src + "k_sweep", "after the inverse transformation the rounds "
            "are not guaranteed to lower the data-space RMSE; tolerance "
            f"{tolerance(RISE_TOL)} of RMSE(K=1)"),
        _ledger.row(
            "Fig. 9c: CR falls as K grows; CR at K = 5 as in Table 2",
            f"1/{min(paper_cr)} … 1/{max(paper_cr)} at K = 5",
            f"1/{min(cr5.values()):.0f} … 1/{max(cr5.values()):.0f} at K = 5 "
            f"({sum(cr5_ok.values())}/{len(cr5_ok)} within ±{CR_TOL:g} of Table 2)",
            verdict(all(cr5_ok.values()) and falls), src + "k_sweep",
            "storage formulas at the paper's geometry", kind="arithmetic"),
    ]
    return dict(ks, rises=rises, gain=gain, search_share=share, cr_k5=cr5,
                cr_k5_matches=cr5_ok, cr_falls=falls, checkpoints=checkpoints, verdicts=rows)
