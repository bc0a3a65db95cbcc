"""Chapter "Claims ledger": each claim of the paper, its number, ours and a verdict.

A claim is a function ``fn(scale) -> list[dict]`` registered with :func:`claim`; each row
has ``claim``, ``paper``, ``ours`` (strings as printed), ``verdict`` (one of
:data:`VERDICTS`: a claim of ours *holds* or *does not hold*, it reproduces nothing),
``source`` (the experiment function that measured it) and optional
``note``. Claim functions read the other experiments' results, which come from the result
cache when those chapters ran first. Another module appends its rows by decorating a
function with ``@ledger.claim("section")`` and importing it before :func:`ledger` runs.

Example
-------
>>> from gensss.experiments import ledger
>>> @ledger.claim("example", order=999)
... def _example(scale):
...     return [ledger.row("1 + 1 = 2", "2", str(1 + 1), ledger.REPRODUCED, "python")]
>>> ledger.unregister("example")
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .. import scale as _scale

__all__ = ["REPRODUCED", "NOT_REPRODUCED", "NOT_MEASURABLE", "HOLDS", "DOES_NOT_HOLD",
           "VERDICTS", "ORIGIN_VERDICTS", "ORIGINS", "CLAIMS", "claim", "unregister", "row",
           "ledger", "beside_text"]

REPRODUCED = "reproduced"
NOT_REPRODUCED = "not reproduced"
NOT_MEASURABLE = "not measurable here"
HOLDS = "holds"
DOES_NOT_HOLD = "does not hold"
VERDICTS = (REPRODUCED, NOT_REPRODUCED, NOT_MEASURABLE, HOLDS, DOES_NOT_HOLD)
#: Whose claim a row tests: the paper's, or ours (a comparison the paper does not make, or
#: the synthetic lab's physics against values published elsewhere). The tally counts them
#: apart: a check of our own lab reproduces nothing of the paper.
ORIGINS = ("paper", "ours")
#: The verdicts a row of each origin reads (:func:`row` words an "ours" row's
#: reproduced / not reproduced as holds / does not hold: there is no original to reproduce).
ORIGIN_VERDICTS = {"paper": (REPRODUCED, NOT_REPRODUCED, NOT_MEASURABLE),
                   "ours": (HOLDS, DOES_NOT_HOLD, NOT_MEASURABLE)}
_OURS = {REPRODUCED: HOLDS, NOT_REPRODUCED: DOES_NOT_HOLD}
#: What decides a row: ``"measured"``, the lab's data and fits; ``"arithmetic"``, a storage
#: formula, an identity of linear algebra or a published check value, which any correct
#: code reproduces whatever the data. The ledger chapter counts the two apart: the
#: arithmetic rows had made up 8 of the 15 paper claims counted reproduced.
KINDS = ("measured", "arithmetic")

#: section -> (order, function)
CLAIMS: dict[str, tuple[int, Callable[[str], list[dict]]]] = {}


def claim(section: str, order: int = 100):
    """Register ``fn(scale) -> rows`` under ``section`` (re-registering replaces it)."""
    def deco(fn):
        CLAIMS[section] = (order, fn)
        return fn
    return deco


def unregister(section: str) -> None:
    CLAIMS.pop(section, None)


def row(claim_text: str, paper: str, ours: str, verdict: str, source: str,
        note: str = "", origin: str = "paper", kind: str = "measured") -> dict:
    if origin not in ORIGINS:
        raise ValueError(f"origin must be one of {ORIGINS}, got {origin!r}")
    verdict = _OURS.get(verdict, verdict) if origin == "ours" else verdict
    if verdict not in ORIGIN_VERDICTS[origin]:
        raise ValueError(f"verdict of a row of origin {origin!r} must be one of "
                         f"{ORIGIN_VERDICTS[origin]}, got {verdict!r}")
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    return {"claim": claim_text, "paper": paper, "ours": ours, "verdict": verdict,
            "source": source, "note": note, "origin": origin, "kind": kind}


def ledger(scale: str | None = None, sections=None, beside: str | None = "paper"
           ) -> list[dict]:
    """Every registered claim's rows, in registration order; a claim function that fails
    gives one ``not measurable here`` row naming the error instead of failing the chapter.

    ``beside``: a second scale (default ``"paper"``) whose rows are looked up, never
    computed (:func:`gensss._io.lookup_only`: only results already in that scale's result
    cache, for the current code). Each row then has ``beside`` (that scale's ``ours`` and
    verdict, or None where its results are not in the cache) and ``agrees`` (True/False,
    or None): a verdict that changes with the scale is flagged, not hidden. No second
    scale when ``beside`` is None or the scale itself.
    """
    from .._io import NotCached, lookup_only

    sc = _scale.current(scale)
    other = None if beside in (None, sc) else _scale.current(beside)
    out = []
    for sec, (_, fn) in sorted(CLAIMS.items(), key=lambda kv: kv[1][0]):
        if sections is not None and sec not in sections:
            continue
        try:
            rows = fn(sc)
        except Exception as e:  # noqa: BLE001 - the ledger reports, it does not crash
            rows = [row(sec, "", f"error: {type(e).__name__}: {e}", NOT_MEASURABLE,
                        getattr(fn, "__qualname__", sec))]
        there = {}
        if other is not None:
            try:
                with lookup_only():
                    there = {r["claim"]: r for r in fn(other)}
            except NotCached:
                there = {}
            except Exception:  # noqa: BLE001 - a failing other scale shows as not there
                there = {}
        for r in rows:
            r.setdefault("section", sec)
            if other is not None:
                t = there.get(r["claim"])
                r["beside"] = None if t is None else {"scale": other, "ours": t["ours"],
                                                      "verdict": t["verdict"]}
                r["agrees"] = None if t is None else t["verdict"] == r["verdict"]
        out += rows
    return out


def beside_text(r: dict) -> str:
    """A row's verdict at the second scale as the ledger table prints it."""
    b = r.get("beside")
    if b is None:
        return "not in the cache"
    flag = "" if r.get("agrees") else " **(differs)**"
    return f"{b['verdict']}{flag}: {b['ours']}"


# --------------------------------------------------------------------------- the claims


def _pct(x: float) -> str:
    return f"{x:+.3f} %"


@claim("table2-sizes", order=10)
def _table2_sizes(scale: str) -> list[dict]:
    from .table2 import ORDER, paper_sizes

    bad_m = [n for n in ORDER if not paper_sizes(n)["measured_matches"]]
    bad_f = [n for n in ORDER if not paper_sizes(n)["factored_matches"]]
    bad_c = [n for n in ORDER if not paper_sizes(n)["cr_matches"]]
    src = "gensss.experiments.table2.paper_sizes"
    ex = paper_sizes("chessboard_4x4")
    return [
        row("Table 2 measured sizes (W·H·k²·3 doubles), eight materials",
            f"{ex['paper_measured']} … (8 values)", f"{ex['measured']} … "
            f"({8 - len(bad_m)}/8 match as printed, ±1 in the last digit)",
            REPRODUCED if not bad_m else NOT_REPRODUCED, src, ", ".join(bad_m),
            kind="arithmetic"),
        row("Table 2 GenSSS sizes at K = 5 (5·3·(W·H + k²) + 9 doubles)",
            f"{ex['paper_factored']} … (8 values)", f"{ex['factored']} … "
            f"({8 - len(bad_f)}/8 match as printed, ±1 in the last digit)",
            REPRODUCED if not bad_f else NOT_REPRODUCED, src, ", ".join(bad_f),
            kind="arithmetic"),
        row("Table 2 compression ratios at K = 5", f"1/{ex['paper_cr_inv']} …",
            f"1/{ex['cr_inv']:.0f} … ({8 - len(bad_c)}/8 match within ±1)",
            REPRODUCED if not bad_c else NOT_REPRODUCED, src, ", ".join(bad_c),
            kind="arithmetic"),
    ]


def _verdict_pct(ours: float, paper: float, tol_pp: float = 1.0) -> str:
    return REPRODUCED if abs(ours - paper) <= tol_pp else NOT_REPRODUCED


@claim("transform-gains", order=20)
def _transform_gains(scale: str) -> list[dict]:
    from .. import transforms
    from .paper import MEAN_CHANGE as PAPER_MEAN_CHANGE
    from .search import channel_sharing, fig4, mean_change, variant_label

    res = fig4(scale)
    M = len(res["materials"])
    src = "gensss.experiments.search.fig4"
    note = (f"scale {scale}, {M} materials, tolerance ±1 percentage point; "
            f"GA rows {res['settings']['search_rows']}")
    rows = []
    def spread(tid, reading=None):  # the paper's number is a mean: the median beside it
        col = res["change_pct"][:, res["labels"].index(variant_label(tid, reading))]
        lo = np.argsort(col)[:2]
        return (f" (median {_pct(float(np.median(col)))}; the largest gains "
                + ", ".join(f"{res['materials'][i]} {_pct(float(col[i]))}" for i in lo) + ")")

    def direction(ours, paper):  # the verdict is on the amount; the sign said beside it
        if abs(ours - paper) <= 1.0:
            return ""
        return ("; ours lowers it too, by more" if ours < paper else
                "; ours lowers it too, by less" if ours < 0 else "; ours does not lower it")

    for r in transforms.READINGS:
        ours = mean_change(res, 14, r)
        rows.append(row(f"ID 14 ({r} reading) lowers the mean rank-1 RMSE vs plain SVD by the "
                        "paper's amount", _pct(PAPER_MEAN_CHANGE[14]),
                        _pct(ours) + spread(14, r), _verdict_pct(ours, PAPER_MEAN_CHANGE[14]),
                        src, note + direction(ours, PAPER_MEAN_CHANGE[14])))
    ours = mean_change(res, 15)
    rows.append(row("ID 15 lowers the mean rank-1 RMSE vs plain SVD by the paper's amount",
                    _pct(PAPER_MEAN_CHANGE[15]), _pct(ours) + spread(15),
                    _verdict_pct(ours, PAPER_MEAN_CHANGE[15]), src,
                    note + direction(ours, PAPER_MEAN_CHANGE[15])))
    pairs = channel_sharing(res, rtol=SHARING_RTOL)
    v = sharing_verdict(pairs)
    rows.append(row("per-channel transformations fit better than shared ones (the paper's "
                    "IDs 1&2; decided here by the log and saturating-exponential pairs)",
                    "per channel better", "; ".join(
                        f"{p['op']} (ID {p['per_channel']} vs {p['shared']}): better on "
                        f"{p['better']}/{p['n']}, worse on {p['worse']}/{p['n']}"
                        for p in pairs), v, src,
                    f"criterion: per channel better on more than half of the materials in "
                    f"each deciding pair, better or worse meaning by more than "
                    f"{100 * SHARING_RTOL:g} % of the RMSE (one step of Fig. 4.1's printed "
                    "change; smaller differences are ties, which are not better); "
                    "decided by the log and saturating-exponential pairs: our IDs 1&2 are "
                    "powers, and a power's rank-1 reconstruction is itself rank 1, so at "
                    "K = 1 neither can beat plain SVD (Eckart-Young): at best both reach "
                    "the identity (Table 1 is lost; the family is ours)"))
    i9, i13 = res["labels"].index("9"), res["labels"].index("13")
    g9, g13 = res["generations"][:, i9], res["generations"][:, i13]
    d = g13 - g9
    p = generations_test(d)
    capped = bool(res["capped"][:, [i9, i13]].any())
    if capped:
        v, nt = NOT_MEASURABLE, "GA runs hit the generation cap at this scale"
    else:
        v = REPRODUCED if g13.mean() < g9.mean() and p < GENERATIONS_P else NOT_REPRODUCED
        nt = (f"mean generations per material (of its three channels); criterion: fewer in a "
              f"one-sided Wilcoxon signed-rank test over the materials, p < {GENERATIONS_P:g} "
              "(a mean over eight materials moves with two or three of them)")
    rows.append(row("max normalization cuts the GA's generations (ID 13 vs ID 9)",
                    "fewer generations",
                    f"{g13.mean():.1f} vs {g9.mean():.1f} mean generations; fewer on "
                    f"{int((d < 0).sum())} of {d.size} materials, more on {int((d > 0).sum())} "
                    f"(p = {p:.2g})", v, src, nt))
    return rows


#: Significance a paired difference of GA generations needs to count as fewer.
GENERATIONS_P = 0.05
#: A per-channel transformation is better or worse than its shared twin by more than this
#: fraction of the rank-1 RMSE, else a tie: 0.1 %, one step of Fig. 4.1's printed change
#: (closer pairs showed as equal numbers, and the count had called them wins).
SHARING_RTOL = 1e-3


def sharing_verdict(pairs: list[dict]) -> str:
    """Per-channel genes fit better than shared ones when, in every pair of
    :func:`gensss.experiments.search.channel_sharing` that decides, the per-channel variant
    is better on more than half of the materials (2 wins and 6 ties of 8 had counted as
    reproduced, wins against losses with the ties left out)."""
    decide = [p for p in pairs if p["decides"]]
    ok = bool(decide) and all(2 * p["better"] > p["n"] for p in decide)
    return REPRODUCED if ok else NOT_REPRODUCED


def generations_test(d) -> float:
    """One-sided p of the Wilcoxon signed-rank test that the paired differences ``d`` (one
    per material) are below zero; 1 when every difference is 0 (nothing to rank)."""
    from scipy.stats import wilcoxon

    d = np.asarray(d, dtype=np.float64)
    if not np.any(d):
        return 1.0
    return float(wilcoxon(d, alternative="less").pvalue)


@claim("ga-optimum", order=30)
def _ga_optimum(scale: str) -> list[dict]:
    """The GA decided over seeds: the chapter's run and the sweep's runs at the paper's
    population (10 per gene) are within 1 % of the grid optimum in more than half."""
    from .search import ga_sweep_summary, optimizer_comparison

    o = optimizer_comparison(scale)
    g = o["grid"]["value"]
    src = "gensss.experiments.search.optimizer_comparison"
    base = f"{o['material']}, channel {'RGB'[o['channel']]}, ID 14; tolerance 1 %"
    es = o["methods"]["CMA-ES"]
    gap = 100 * (es["value"] / g - 1)
    rows = [row("(comparison) CMA-ES with the GA's evaluation budget", "—",
                f"{gap:+.2f} % from the all-rows grid optimum in {es['seconds']:.2g} s "
                f"({es['evaluations']} evaluations)", REPRODUCED if gap <= 1.0 else NOT_REPRODUCED,
                src, base, origin="ours")]
    m = o["methods"]["GA"]
    gap = 100 * (m["value"] / g - 1)
    sweep = ga_sweep_summary(o)
    own = [s for s in sweep if s["population"] == 10 * len(m["x"])]
    found = int(gap <= 1.0) + sum(s["found"] for s in own)
    runs = 1 + sum(s["runs"] for s in own)
    ours = (f"within 1 % of the all-rows grid optimum in {found} of {runs} seeded runs at the "
            f"paper's population of {10 * len(m['x'])}; the chapter's own run "
            f"{'is' if gap <= 1.0 else 'is not'}: {gap:+.2f} % ({m['seconds']:.2g} s, "
            f"{m['evaluations']} evaluations)")
    from scipy.stats import binomtest

    # more than half of the runs within 1 %, at 5 % significance (one-sided binomial test
    # against a coin): 5 of 6 runs (p = 0.11) do not establish it, 6 of 6 (p = 0.016) do
    p_most = binomtest(found, runs, 0.5, alternative="greater").pvalue
    p_few = binomtest(found, runs, 0.5, alternative="less").pvalue
    verdict = REPRODUCED if p_most < 0.05 else NOT_REPRODUCED if p_few < 0.05 else \
        NOT_MEASURABLE
    rows.append(row("the GA finds the optimum of the transformation's genes",
                    "converges (no number)", ours, verdict, src,
                    base + "; decided over the seeded runs: more than half within 1 % at 5 % "
                    f"significance (one-sided binomial test, p = {p_most:.2g}; fewer than "
                    f"half: p = {p_few:.2g}; else too few runs to tell); the "
                    "sweep's runs besides the chapter's: " + ", ".join(
                        f"population {s['population']}: {s['found']}/{s['runs']} runs within "
                        f"1 % ({s['seconds']:.2g} s a run)" for s in sweep)))
    return rows


#: Check values of the Jensen et al. (2001) dipole's total diffuse reflectance
#: R_tot = (α'/2)(1 + exp(−(4/3) A √(3(1 − α')))) exp(−√(3(1 − α'))) per channel (R, G, B),
#: for Jensen's measured coefficients of marble (η = 1.5), skin1 and ketchup (η = 1.3),
#: to four digits, checked against the dipole of a public renderer's source (not computed
#: with this package).
DIPOLE_CHECKS = {"marble": (0.8302, 0.7910, 0.7526), "skin1": (0.4360, 0.2273, 0.1310),
                 "ketchup": (0.1638, 0.0063, 0.0018)}


@claim("dipole", order=40)
def _dipole(scale: str) -> list[dict]:
    from ..synth import dipole

    rows = []
    for name, ref in DIPOLE_CHECKS.items():
        m = dipole.JENSEN_COEFFICIENTS[name]
        rt = dipole.total_reflectance(np.asarray(m["sigma_a"]), np.asarray(m["sigma_s"]),
                                      m["eta"])
        ok = np.allclose(np.round(rt, 4), ref, atol=1.5e-4)
        rows.append(row(f"Jensen dipole $R_\\mathrm{{tot}}$ of {name} (η = {m['eta']})",
                        " ".join(f"{v:.4f}" for v in ref), " ".join(f"{v:.4f}" for v in rt),
                        REPRODUCED if ok else NOT_REPRODUCED,
                        "gensss.synth.dipole.total_reflectance", origin="ours",
                        kind="arithmetic"))
    return rows


@claim("table2-rmse", order=50)
def _table2_rmse(scale: str) -> list[dict]:
    from .table2 import table2

    t = table2(scale)
    ours = " ".join(f"{r['ours']['rmse']:.3g}" for r in t["rows"])
    paper = " ".join(f"{r['paper']['paper_rmse']:.4f}" for r in t["rows"])
    return [row("Table 2 RMSE at K = 5 (eight materials)", paper, ours, NOT_MEASURABLE,
                "gensss.experiments.table2.table2",
                "the paper's RMSE is on rendered images, ours in data space: different units")]
