"""Chapter 9, "Storage": Table 3, the storage of Peers et al., SubEdit and GenSSS K = 5 at
comparable accuracy, on our data and at the paper's geometry, and of profile blending
(Yatagawa et al. 2020), which the paper does not compare.

- :func:`table3` -- the comparable-accuracy rule, its sizes and ratios, beside the paper's.
- :func:`findings` -- the table with what it shows and its verdicts (the chapter and the
  claims ledger both read it).
"""

from __future__ import annotations

import numpy as np

from ... import scale as _scale
from ...baselines.subedit import subedit_knots
from ...storage import gensss_bytes
from .. import ledger as _ledger
from ..paper import GEOMETRY, TABLE3, TABLE3_MATERIALS, TABLE3_RATIOS, parse_size
from .common import comparison_data, comparison_settings, evaluated, screen_settings, verdict

__all__ = ["table3", "findings", "mean_bounds", "RATIO_TOL"]

#: Table 3's mean ratio is reproduced when ours at the paper's geometry is within this
#: relative distance of the paper's (2.32x, 3.71x). The sizes are found to one rank or one
#: sample per profile (a step of 1/12 of the paper's SubEdit, less for NMF), so the
#: tolerance is the paper's own imprecision: its "comparable quality" is not a stated rule.
RATIO_TOL = 0.25


def _smallest_reaching(sizes: list, rmse_of, target: float) -> tuple[int, bool]:
    """Index of the smallest of ``sizes`` (ascending) whose ``rmse_of`` is at most
    ``target``, and whether any reaches it (else the largest's index).

    A galloping search: sizes 1, 2, 4, 8, ... positions up until one reaches the target,
    then bisection between it and the last that missed, so the largest size fitted is at
    most twice the answer (a fit's cost grows with its size) and the number of fits is
    about 2 log2 of the answer. It assumes the RMSE falls as the size grows, which holds for
    nested models and held on every grid we fitted in full (a non-monotone step can only
    make the size found larger than the smallest, never one that does not reach the
    target)."""
    hi, miss, i = len(sizes) - 1, -1, 0
    while True:
        if rmse_of(sizes[i]) <= target:
            break
        if i == hi:
            return hi, False
        miss, i = i, min(hi, 2 * i + 1)
    while i - miss > 1:          # invariant: sizes[miss] misses (or miss = -1), sizes[i] reaches
        mid = (miss + i) // 2
        miss, i = (miss, mid) if rmse_of(sizes[mid]) <= target else (mid, i)
    return i, True


def _comparable(name: str, method: str, sc: str, target: float, key: str = "rmse") -> dict:
    """The smallest size of ``method`` whose ``key`` (RMSE, or the interior RMSE) is at most
    ``target``; if none reaches it, the largest size (``reached`` False).

    NMF and SubEdit search the comparison settings' ``table3_nmf_ranks`` and
    ``table3_subedit_samples`` (every rank / sample count in a range) by a galloping
    search (:func:`_smallest_reaching`), so only a few sizes are fitted. Where the settings'
    ``best_screen`` has solver settings for the method (NMF: tolerance 1e-4), the search
    runs on those quick fits and its answer is then checked with the chapter's own fits:
    moved up while it misses the target, down while the next smaller size reaches it, so
    the size is the smallest under the chapter's settings wherever the quick fits rank the
    sizes as the converged ones do. ``grid`` holds the sizes fitted, {size: ``key``} (the
    chapter's fit where there is one, else the quick one). Profile blending, with two size
    parameters, fits each of its ``blend_sizes``."""
    s = comparison_settings(sc)
    if method == "blend":
        # two size parameters: the grid entry is (n_bases, subset), "value" its label
        pname = "n_bases/subset"
        grid = [{"n_bases": nb, "subset": m} for nb, m in s["blend_sizes"]]
        evs = [(prm, evaluated(name, method, sc, **prm)) for prm in grid]
        ok = [(prm, e) for prm, e in evs if e[key] <= target]
        prm, e = min(ok, key=lambda pe: pe[1]["bytes"]) if ok else evs[-1]
        seen = evs
    else:
        pname, vals = {"nmf": ("rank", s["table3_nmf_ranks"]),
                       "subedit": ("n_samples", s["table3_subedit_samples"])}[method]
        # sizes that differ on these data: NMF's rank <= min(N, D); SubEdit's samples up
        # to the kernel's number of distinct radii (more would give the same model)
        d = comparison_data(name, sc)
        top = (min(d.n_texels, d.n_offsets) if method == "nmf"
               else len(subedit_knots(d.kernel, max(vals))))
        vals = sorted(v for v in vals if v <= top) or [min(top, min(vals))]
        screen = screen_settings(method, sc)
        done: dict[int, dict] = {}
        quick: dict[int, dict] = {}

        def rmse_of(v: int) -> float:          # the chapter's own fit
            if v not in done:
                done[v] = evaluated(name, method, sc, **{pname: v})
            return done[v][key]

        def quick_of(v: int) -> float:         # a screening fit (looser solver settings)
            if v not in quick:
                quick[v] = evaluated(name, method, sc, **{pname: v}, **screen)
            return quick[v][key]

        if not screen:
            i, reached = _smallest_reaching(vals, rmse_of, target)
        else:
            # the search on quick fits, then the answer checked with the chapter's own: up
            # while it misses, down while the next smaller size also reaches
            i, reached = _smallest_reaching(vals, quick_of, target)
            while rmse_of(vals[i]) > target and i < len(vals) - 1:
                i += 1
            reached = rmse_of(vals[i]) <= target
            while reached and i > 0 and rmse_of(vals[i - 1]) <= target:
                i -= 1
        prm, e = {pname: vals[i]}, done[vals[i]]       # both paths fitted the answer
        ok = reached
        seen = [({pname: v}, done.get(v, quick.get(v))) for v in sorted(set(done) | set(quick))]

    def lab(q: dict):
        return "/".join(str(int(x)) for x in q.values()) if method == "blend" else int(
            next(iter(q.values())))

    return {"param": pname, "value": lab(prm), "params": dict(prm), "reached": bool(ok), **e,
            "grid": {lab(q): ee[key] for q, ee in seen}}


def table3(scale: str | None = None, materials=TABLE3_MATERIALS, K: int = 5) -> dict:
    """Table 3: storage of Peers et al., SubEdit and GenSSS K = 5 at comparable accuracy.

    "Comparable accuracy" is made a rule: for each baseline, the smallest size (NMF rank in
    the comparison settings' ``table3_nmf_ranks``, SubEdit samples per profile in
    ``table3_subedit_samples``, found by a galloping search, to one rank or one sample)
    whose data-space RMSE is at most GenSSS K = 5's. Sizes are given at our geometry
    (measured) and, from the storage formulas with the chosen parameters, at the paper's
    geometry; ratios are baseline / GenSSS. Profile blending (``"blend"``, not in the paper)
    follows the same rule over the comparison settings' ``blend_sizes`` ((n_bases, subset)
    pairs; its ``value`` is "n/m"). Each baseline's entry also holds ``interior``: the same
    rule on the RMSE over the interior texels
    (:func:`gensss.experiments.comparison.common.evaluate`), which leaves out the responses
    cut by the sample's edge (many on a crop), and ``mean_ratio_interior_paper_geometry``
    its mean. Also the paper's fixed SubEdit (12 samples) at paper geometry, which
    reproduces the paper's SubEdit column (13 samples for yellow wax:
    ``paper_subedit_samples``). ``paper_printed`` holds Table 3's row as printed,
    ``paper_mb`` its sizes in MB.
    """
    from ...baselines.blend import blend_bytes
    from ...baselines.nmf import nmf_bytes
    from ...baselines.subedit import subedit_bytes

    sc = _scale.current(scale)
    s = comparison_settings(sc)
    rows = []
    for n in materials:
        g = evaluated(n, "gensss", sc, K=K)
        W, H, k = GEOMETRY[n]
        row = {"material": n, "gensss": g,
               "paper_mb": {m: parse_size(TABLE3[n][m]) / 2 ** 20
                            for m in ("nmf", "subedit", "gensss")},
               "paper_printed": dict(TABLE3[n]),
            "paper_geometry_bytes": {"gensss": gensss_bytes(W, H, k, K),
                                     "subedit_12": subedit_bytes(W, H, k, 12)},
            # SubEdit's samples per profile implied by the paper's size (12; 13 for yellow wax)
            "paper_subedit_samples": int(round(parse_size(TABLE3[n]["subedit"])
                                               / subedit_bytes(W, H, k, 1)))}
        for meth in ("nmf", "subedit", "blend"):
            c = _comparable(n, meth, sc, g["rmse"])
            ci = _comparable(n, meth, sc, g["rmse_interior"], key="rmse_interior")
            for cc in (c, ci):
                cc["ratio"] = cc["bytes"] / g["bytes"]
                pb = (nmf_bytes(W, H, k, cc["value"], s["n_clusters"]) if meth == "nmf"
                      else subedit_bytes(W, H, k, cc["value"]) if meth == "subedit"
                      else blend_bytes(W, H, k, **cc["params"]))
                cc["paper_geometry_bytes"] = pb
                cc["paper_geometry_ratio"] = pb / gensss_bytes(W, H, k, K)
            c["interior"] = ci
            row[meth] = c
        pm = row["paper_mb"]
        row["paper_ratio"] = {"nmf": pm["nmf"] / pm["gensss"],
                              "subedit": pm["subedit"] / pm["gensss"]}
        rows.append(row)
    ours = ("nmf", "subedit", "blend")
    mean = {m: float(np.mean([r[m]["ratio"] for r in rows])) for m in ours}
    mean_pg = {m: float(np.mean([r[m]["paper_geometry_ratio"] for r in rows])) for m in ours}
    mean_paper = {m: float(np.mean([r["paper_ratio"][m] for r in rows]))
                  for m in ("nmf", "subedit")}
    mean_in = {m: float(np.mean([r[m]["interior"]["paper_geometry_ratio"] for r in rows]))
               for m in ours}
    return {"scale": sc, "K": K, "rows": rows, "mean_ratio": mean,
            "mean_ratio_paper_geometry": mean_pg, "mean_ratio_paper_table": mean_paper,
            "mean_ratio_interior_paper_geometry": mean_in,
            "paper_claim": dict(TABLE3_RATIOS)}


_LABELS = {"subedit": "SubEdit", "nmf": "Peers et al.",
           "blend": "profile blending (Yatagawa et al.)"}


def mean_bounds(rows: list[dict], m: str, key: str, smallest=None) -> tuple[float, float]:
    """The least and the greatest mean over ``rows`` of baseline ``m``'s ratio ``key`` that
    the size grid allows. Where no size of the grid reached GenSSS's RMSE the ratio is a
    lower bound (the size comparable accuracy needs is larger, maybe without end); where
    ``smallest``, the grid's smallest size, already reached it and the family has smaller
    ones, an upper bound (down to 0). A mean of such ratios decides a claim only where the
    whole interval does (two lower bounds made SubEdit's 2.12x "reproduced" against the
    paper's 2.32x, though the true mean could be any larger number)."""
    lo = [0.0 if smallest is not None and r[m]["value"] == smallest else r[m][key]
          for r in rows]
    hi = [r[m][key] if r[m]["reached"] else np.inf for r in rows]
    return float(np.mean(lo)), float(np.mean(hi))


def _blend_finding(t3: dict) -> dict:
    """Profile blending in Table 3's rule and its ledger row. The paper does not compare
    it, so the claim is ours: 'reproduced' means GenSSS K = 5 is the smaller one at
    comparable accuracy on average, here and at the paper's geometry, over the whole
    interval the grid allows (:func:`mean_bounds`), and on most materials; 'not reproduced'
    that it is the larger one on average anywhere in that interval's reach, or the smaller
    on at most half of the materials; else not measurable here. (A mean of ratios alone had
    called GenSSS "more compact" where blending was less than half its size on two of four
    materials: the lower bounds of the other two lifted the mean.)"""
    lab = _LABELS["blend"]
    ours = t3["mean_ratio"]["blend"]
    pg = t3["mean_ratio_paper_geometry"]["blend"]
    inter = t3["mean_ratio_interior_paper_geometry"]["blend"]
    unreached = [r["material"] for r in t3["rows"] if not r["blend"]["reached"]]
    smallest = "/".join(map(str, comparison_settings(t3["scale"])["blend_sizes"][0]))
    at_least = [r["material"] for r in t3["rows"]
                if r["blend"]["reached"] and r["blend"]["value"] == smallest]
    bounds = [mean_bounds(t3["rows"], "blend", k, smallest)
              for k in ("ratio", "paper_geometry_ratio")]
    wins = sum(r["blend"]["ratio"] > 1.0 and r["blend"]["paper_geometry_ratio"] > 1.0
               for r in t3["rows"])
    most = 2 * wins > len(t3["rows"])
    smaller = all(lo > 1.0 for lo, _ in bounds) and most
    larger = all(hi <= 1.0 for _, hi in bounds) or not most
    note = ("the paper does not compare profile blending (reconstructed from its abstract, "
            "gensss.baselines.blend); comparable accuracy = smallest (n_bases, subset) of "
            "the grid with RMSE ≤ GenSSS K = 5's; per material: " + ", ".join(
                f"{r['material']} {r['blend']['value']} ({r['blend']['ratio']:.2f}x)"
                for r in t3["rows"])
            + f"; the rule on the interior texels, at the paper's geometry: {inter:.2f}x"
            + (" (the same sizes as on all texels)" if all(
                r["blend"]["interior"]["value"] == r["blend"]["value"] for r in t3["rows"])
               else ""))
    if unreached:
        note += (f"; never reached on {', '.join(unreached)} (largest size used: the ratio "
                 "there is a lower bound)")
    if at_least:
        note += (f"; reached at the grid's smallest size ({smallest}) on {', '.join(at_least)}"
                 ": blending's ratio there is an upper bound")
    lo, hi = bounds[1]
    note += (f"; the means the grid allows at the paper's geometry: {lo:.2f}x to "
             f"{'no upper bound' if not np.isfinite(hi) else f'{hi:.2f}x'}; the claim needs "
             "GenSSS the smaller on most materials as well as on average")
    row = _ledger.row(
        f"GenSSS is more compact than {lab} at comparable accuracy", "— (not compared)",
        f"{ours:.2f}x smaller here, {pg:.2f}x at the paper's geometry on average; smaller on "
        f"{wins} of {len(t3['rows'])} materials" if smaller else
        f"{ours:.2f}x here, {pg:.2f}x at the paper's geometry (ratio blending / GenSSS); "
        f"smaller on {wins} of {len(t3['rows'])} materials",
        verdict(smaller, decided=smaller or larger), "gensss.experiments.comparison.table3",
        note, origin="ours")
    return {"label": lab, "ours": ours, "paper_geometry": pg, "interior_paper_geometry": inter,
            "paper": None, "paper_table_mean": None, "unreached": unreached,
            "at_smallest": at_least, "bounds_paper_geometry": bounds[1], "wins": wins,
            "smaller": smaller, "reproduced": smaller, "decided": smaller or larger,
            "row": row}


def findings(scale: str | None = None) -> dict:
    """What chapter 9 shows, with its verdicts.

    Returns :func:`table3`'s result plus, per baseline (``"subedit"``, ``"nmf"``,
    ``"blend"``: see :func:`_blend_finding`; its ``paper`` is None) under
    ``methods``: ``{"label", "ours", "paper_geometry", "interior_paper_geometry", "paper",
    "paper_table_mean", "unreached" (materials where no size of the grid reached GenSSS's
    RMSE: the ratio there is a lower bound), "smaller" (GenSSS smaller here and at the
    paper's geometry), "bounds_paper_geometry" (:func:`mean_bounds`), "reproduced" (every
    mean those bounds allow at the paper's geometry within :data:`RATIO_TOL` of the
    paper's ratio), "decided" (reproduced, or no allowed mean within it)}``;
    ``odd_subedit`` (materials whose printed SubEdit size implies other than 12 samples per
    profile, with that number), ``peers_terms`` {material: Peers et al.'s printed size in
    units of 3·(W·H + k²) doubles} and ``verdicts``.
    """
    sc = _scale.current(scale)
    src = "gensss.experiments.comparison."
    t3 = table3(sc)
    methods, rows = {}, []
    for m in ("subedit", "nmf"):
        lab = _LABELS[m]
        ours, pg = t3["mean_ratio"][m], t3["mean_ratio_paper_geometry"][m]
        paper_r = t3["paper_claim"][m]
        unreached = [r["material"] for r in t3["rows"] if not r[m]["reached"]]
        smaller = ours > 1.0 and pg > 1.0
        # the verdict over every mean the grid allows (unreached sizes: lower bounds)
        lo, hi = mean_bounds(t3["rows"], m, "paper_geometry_ratio")
        band = (paper_r * (1 - RATIO_TOL), paper_r * (1 + RATIO_TOL))
        ok = band[0] <= lo and hi <= band[1]
        off = hi < band[0] or lo > band[1]
        inter = t3["mean_ratio_interior_paper_geometry"][m]
        methods[m] = {"label": lab, "ours": ours, "paper_geometry": pg,
                      "interior_paper_geometry": inter, "paper": paper_r,
                      "paper_table_mean": t3["mean_ratio_paper_table"][m],
                      "unreached": unreached, "smaller": smaller, "reproduced": ok,
                      "decided": ok or off, "bounds_paper_geometry": (lo, hi)}
        note = ("comparable accuracy = smallest size (every rank or sample count, by a "
                "galloping search) with RMSE ≤ GenSSS K = 5's; "
                f"the same sizes at the paper's geometry: {pg:.2f}x; the rule on the interior "
                f"texels, at the paper's geometry: {inter:.2f}x")
        if unreached:
            note += (f"; never reached on {', '.join(unreached)} (largest size used: a lower "
                     "bound there" + ("" if ok or off else f", so the mean at the paper's "
                                      f"geometry is {lo:.2f}x or more, which does not decide "
                                      "the claim") + ")")
        n_small = sum(r[m]["ratio"] > 1.0 for r in t3["rows"])
        lead = (f"GenSSS is smaller on {n_small} of {len(t3['rows'])} materials"
                + (f", {lab} on every one: the paper's direction is reversed" if n_small == 0
                   else "") + "; ")
        note = (lead
                + f"the verdict asks for the paper's factor within {100 * RATIO_TOL:.0f} % at the "
                "paper's geometry; " + note)
        rows.append(_ledger.row(
            f"Table 3: GenSSS K = 5 is about {paper_r:.2f}x smaller than {lab} at comparable "
            "quality", f"{paper_r:.2f}x smaller on average",
            f"{ours:.2f}x here, {pg:.2f}x at the paper's geometry"
            + (" (at least)" if unreached else ""), verdict(ok, decided=ok or off),
            src + "table3", note))
    blend = _blend_finding(t3)
    methods["blend"] = blend
    rows.append(blend.pop("row"))
    odd = [(r["material"], r["paper_subedit_samples"]) for r in t3["rows"]
           if r["paper_subedit_samples"] != 12]
    # Peers et al.'s printed sizes in units of one (W·H + k²)·3-double term: not whole
    # numbers, so how the paper set them is unknown
    terms = {n: parse_size(TABLE3[n]["nmf"]) / (8 * 3 * (W * H + k * k))
             for n, (W, H, k) in ((r["material"], GEOMETRY[r["material"]]) for r in t3["rows"])}
    return dict(t3, methods=methods, odd_subedit=odd, peers_terms=terms, ratio_tol=RATIO_TOL,
                verdicts=rows)
