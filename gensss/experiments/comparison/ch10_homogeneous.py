"""Chapter 10, "Homogeneous conversion": Fig. 16's data side, the average response g(d)
(Eq. 4) as a rank-1 representation, its size and CR, and its distance from the data.

- :func:`homogeneous` -- per material, the conversion's errors, size and CR.
- :func:`findings` -- the conversion with what it shows and its verdicts (the chapter and
  the claims ledger both read it).
"""

from __future__ import annotations

from ... import scale as _scale
from ...storage import format_size, homogeneous_bytes, measured_bytes
from .. import ledger as _ledger
from ..cache import cached_json
from ..paper import ALL, FIG16, GEOMETRY, cr_inverse
from .common import comparison_data, dkey, evaluated, gensss_kwargs, limited, verdict

__all__ = ["homogeneous", "findings", "ROUNDOFF", "CR_REL_TOL"]

#: "RMSE = 0" is reproduced when the rank-1 SVD of the homogeneous data G' (rank 1 by
#: construction: every row is g) leaves an RMSE below this: double-precision round-off on
#: values of order 1e-2 is ~1e-18, so 1e-12 is far above round-off and far below any
#: modelling error.
ROUNDOFF = 1e-12
#: Fig. 16's CR is reproduced when ours at the paper's geometry (W·H) is within this
#: relative distance: the paper divides sizes it has rounded (e.g. 29 KB).
CR_REL_TOL = 0.005


def homogeneous(scale: str | None = None, materials=ALL) -> dict:
    """Fig. 16's data side: the homogeneous conversion (Eq. 4) per material.

    Per material: ``rmse_rank1`` (rank-1 SVD of the homogeneous matrix against itself; the
    paper's "RMSE = 0"), ``h1_vs_g``, ``rmse_vs_data`` and ``relative_rmse_vs_data`` (how
    far the homogeneous model is from the heterogeneous data), its size at our and at the
    paper's kernel, and the CR at our and the paper's geometry beside Fig. 16's.
    """
    from ...baselines.homogeneous import fit_homogeneous, homogeneous_report

    sc = _scale.current(scale)
    out = {}
    for n in materials:
        d = comparison_data(n, sc)

        def compute(d=d, n=n):
            rep = homogeneous_report(d, fit_homogeneous(d))
            g5 = evaluated(n, "gensss", sc, K=5)
            return {**rep, "gensss_k5_rmse": g5["rmse"]}

        rep = cached_json({"kind": "comparison.homogeneous", "data": dkey(n, sc),
                           "gensss": gensss_kwargs(sc)},
                          limited(sc, compute), name=f"{n}-homogeneous", scale=sc)
        W, H, k = GEOMETRY[n]
        b = homogeneous_bytes(d.kernel)
        out[n] = {**rep, "bytes": b, "paper_bytes": homogeneous_bytes(k),
                  "cr_inv": measured_bytes(d.width, d.height, d.kernel) / b,
                  "cr_inv_paper_geometry": measured_bytes(W, H, k) / homogeneous_bytes(k),
                  "paper_cr_inv": cr_inverse(FIG16[n][1]) if n in FIG16 else None}
    return {"scale": sc, "materials": out}


def findings(scale: str | None = None) -> dict:
    """What chapter 10 shows, with its verdicts.

    Returns :func:`homogeneous`'s result plus ``worst_rank1`` (the largest rank-1 RMSE),
    ``exact`` (below :data:`ROUNDOFF`), ``cr_deviation`` {material: ours at the paper's
    geometry / Fig. 16's − 1}, ``relative`` (min, max) of the homogeneous model's relative
    RMSE against the heterogeneous data, ``sizes`` {k: bytes} for k = 35, 39 beside
    Fig. 16's printed sizes, ``sizes_ok`` and ``verdicts``.
    """
    sc = _scale.current(scale)
    src = "gensss.experiments.comparison."
    h = homogeneous(sc)
    hm = h["materials"]
    worst = max(v["rmse_rank1"] for v in hm.values())
    rel = [v["relative_rmse_vs_data"] for v in hm.values()]
    dev = {n: v["cr_inv_paper_geometry"] / v["paper_cr_inv"] - 1 for n, v in hm.items()
           if v["paper_cr_inv"]}
    printed = {GEOMETRY[n][2]: s for n, (s, _) in FIG16.items()}       # k -> "29 KB"
    sizes = {k: homogeneous_bytes(k) for k in sorted(printed)}
    sizes_ok = all(round(b / 1024) == float(printed[k].split()[0]) for k, b in sizes.items())
    crs = {n: (v["cr_inv_paper_geometry"], v["paper_cr_inv"]) for n, v in hm.items()
           if v["paper_cr_inv"]}
    max_dev = max(abs(x) for x in dev.values()) if dev else float("nan")
    rows = [
        _ledger.row(
            "Fig. 16: the rank-1 SVD represents the homogeneous data almost exactly",
            "RMSE = 0 for all materials", f"max RMSE {worst:.1e}", verdict(worst < ROUNDOFF),
            src + "homogeneous",
            f"the homogeneous model itself is {min(rel):.0%}–{max(rel):.0%} (relative RMSE) "
            "from the heterogeneous data", kind="arithmetic"),
        _ledger.row(
            "Fig. 16: homogeneous model size",
            ", ".join(f"{printed[k]} (k = {k})" for k in sorted(printed)),
            ", ".join(f"{b} B" for b in sizes.values()) + " (3·k² doubles)",
            verdict(sizes_ok), src + "homogeneous", kind="arithmetic"),
        _ledger.row(
            "Fig. 16: homogeneous compression ratios",
            ", ".join(f"1/{b}" for a, b in crs.values()),
            ", ".join(f"1/{a:.0f}" for a, b in crs.values()),
            verdict(max_dev < CR_REL_TOL), src + "homogeneous",
            f"W·H at the paper's geometry; within {100 * max_dev:.2f} % of the paper's (it "
            "divides rounded sizes)", kind="arithmetic"),
    ]
    return dict(h, worst_rank1=worst, exact=bool(worst < ROUNDOFF), cr_deviation=dev,
                max_cr_deviation=max_dev, relative=(min(rel), max(rel)),
                sizes={k: format_size(b) for k, b in sizes.items()}, sizes_ok=sizes_ok,
                verdicts=rows)
