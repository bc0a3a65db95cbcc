"""Chapter 8, "Responses": Figs 13 and 15 in data space, measured against modelled
responses R'(x_i, ·) at marked texels, and the relative error over the whole sample.

- :func:`responses` -- SubEdit against GenSSS K = 10 (Fig. 13) and Peers et al. against
  GenSSS K = 5 (Fig. 15), per material, cached per panel; each panel also shows profile
  blending (Yatagawa et al. 2020; not in the paper) at the panel's GenSSS storage.
- :func:`albedos` -- Fig. 12: the diffuse albedo of the data, of SubEdit and of GenSSS
  K = 10, per material, cached per material;
- :func:`findings` -- the panels with what they show and their verdicts (the chapter and
  the claims ledger both read it).
"""

from __future__ import annotations

import numpy as np

from ... import scale as _scale
from ...data import ScatteringData
from ...metrics import psnr, rmse
from .. import ledger as _ledger
from ..cache import cached_json
from ..paper import FIG12, FIG13, FIG15, GEOMETRY
from .common import (
    METHOD_LABELS,
    blend_at_budget,
    comparison_data,
    comparison_settings,
    dkey,
    evaluated,
    fit_representation,
    gensss_kwargs,
    limited,
    method_kwargs,
    nmf_rank_at_paper_geometry,
    verdict,
)

__all__ = ["responses", "albedos", "model_albedo", "findings"]


def _pick_texels(data: ScatteringData, n_points: int = 4,
                 band: float = 0.05) -> list[tuple[int, int]]:
    """Texels at evenly spaced quantiles of the albedo luminance, as far inside the sample
    as the kernel allows (a response cut by the edge says little about the model), and at
    least a kernel radius from the texels picked before: where the quantile's texel is
    nearer one, the texel of nearest luminance rank within ``band`` of the texels' ranks that
    is far enough (two quantiles of blue wax had fallen on neighbouring texels, showing one
    response twice); none there, the quantile's own."""
    alb = data.albedo().mean(axis=0)                                  # (H, W)
    H, W = alb.shape
    r = data.kernel // 2
    my, mx = min(r, (H - 1) // 2), min(r, (W - 1) // 2)
    inner = alb[my:H - my, mx:W - mx]
    order = np.argsort(inner.ravel(), kind="stable")
    ys, xs = np.divmod(order, inner.shape[1])                 # the texels in rank order
    qs = np.linspace(0, len(order) - 1, n_points).round().astype(int)
    reach = max(1, int(band * len(order)))
    pts: list[tuple[int, int]] = []
    for q in qs:
        near = np.arange(max(0, q - reach), min(len(order), q + reach + 1))
        near = near[np.argsort(np.abs(near - q), kind="stable")]  # the quantile's own first
        i = next((i for i in near if all(np.hypot(xs[i] - x, ys[i] - y) >= r for x, y in pts)),
                 q)
        pts.append((int(xs[i]), int(ys[i])))
    return [(x + mx, y + my) for x, y in pts]


def _relative_errors(model, data: ScatteringData) -> np.ndarray:
    """Per texel: ||model(x_i, ·) − R'(x_i, ·)|| / ||R'(x_i, ·)|| over the three channels."""
    out = np.empty(data.n_texels)
    step = 4096
    for s in range(0, data.n_texels, step):
        rows = np.arange(s, min(s + step, data.n_texels))
        ref = np.asarray(data.values[:, rows], dtype=np.float64)
        e = model.reconstruct(rows) - ref
        num = np.sqrt((e ** 2).sum(axis=(0, 2)))
        den = np.sqrt((ref ** 2).sum(axis=(0, 2)))
        out[rows] = num / np.where(den > 0, den, 1.0)
    return out


def _response_panel(fig: str, name: str, sc: str, n_points: int, meths) -> dict:
    """One panel of Fig. 13 or 15 (see :func:`responses`), cached."""
    from ...baselines.budget import storage_of

    d = comparison_data(name, sc)
    W, H, kp = GEOMETRY[name]
    key = {"kind": "comparison.responses", "figure": fig, "data": dkey(name, sc),
           "n_points": n_points, "gensss": gensss_kwargs(sc),
           "methods": [(lab, m, method_kwargs(m, sc, prm)) for lab, m, prm in meths]}

    def compute():
        pts = _pick_texels(d, n_points)
        rows = np.array([y * d.width + x for x, y in pts])
        k = d.kernel
        meas = np.asarray(d.values[:, rows], dtype=np.float64)              # (3, P, D)
        p = {"figure": fig, "material": name, "albedo": d.albedo(), "points": pts,
             "measured": meas.transpose(1, 0, 2).reshape(len(pts), 3, k, k),
             "models": {}, "psnr": {}, "bytes": {}, "paper_bytes": {}, "rmse": {},
             "seconds": {}, "relative_error": {}, "method": {}, "params": {}}
        for label, method, params in meths:
            model = fit_representation(name, method, sc, **params)
            rec = model.reconstruct(rows)
            p["models"][label] = rec.transpose(1, 0, 2).reshape(len(pts), 3, k, k)
            p["psnr"][label] = np.array([psnr(rec[:, i], meas[:, i])
                                         for i in range(len(pts))])
            ev = evaluated(name, method, sc, **params)
            p["bytes"][label], p["rmse"][label] = ev["bytes"], ev["rmse"]
            p["seconds"][label] = ev["seconds"]
            kw = {"n_clusters": comparison_settings(sc)["n_clusters"]} if method == "nmf" else {}
            p["paper_bytes"][label] = storage_of(method, (W, H, kp), **params, **kw)
            p["relative_error"][label] = _relative_errors(model, d)
            p["method"][label], p["params"][label] = method, dict(params)
        return p

    p = cached_json(key, limited(sc, compute), name=f"{name}-responses", scale=sc)
    p["points"] = [tuple(int(c) for c in q) for q in p["points"]]
    return p


def responses(scale: str | None = None, n_points: int = 4, fig13=FIG13,
              fig15=FIG15) -> dict:
    """Figs 13 and 15 in data space: measured against modelled responses at marked texels.

    Fig. 13: SubEdit with ``subedit_samples[-1]`` samples (12, what Table 3's sizes imply)
    against GenSSS with ``gensss_K_fig13`` terms (10: "We set K to 10 ... to compare both
    ... at comparable data storage levels"), on :data:`FIG13`. Fig. 15: Peers et al. at
    the NMF rank whose storage equals GenSSS K = 5's at the paper's geometry (as Fig. 14's
    equal data sizes; :func:`nmf_rank_at_paper_geometry`) against GenSSS K = 5, on
    :data:`FIG15`. ``fig13`` and ``fig15`` choose other materials. The texels are at evenly
    spaced quantiles of the albedo (:func:`_pick_texels`). Every panel adds profile blending
    (not in the paper) at the storage of its GenSSS model here
    (:func:`gensss.experiments.comparison.common.blend_at_budget`), last.

    Returns ``{"scale", "panels": [{"figure", "material", "albedo" (3, H, W), "points"
    [(x, y)], "measured" (P, 3, k, k), "models": {label: (P, 3, k, k)}, "psnr": {label:
    (P,)}, "bytes": {label}, "paper_bytes": {label} (the same sizes at the paper's
    geometry), "rmse": {label}, "seconds": {label} (the fit's, as cached), "relative_error":
    {label: (N,)}, "method": {label}, "params": {label}}]}``. Each panel is cached.
    """
    sc = _scale.current(scale)
    s = comparison_settings(sc)
    S, K13 = s["subedit_samples"][-1], s["gensss_K_fig13"]
    blend = METHOD_LABELS["blend"]
    panels = [_response_panel("Fig. 13", n, sc, n_points,
                              (("SubEdit", "subedit", {"n_samples": S}),
                               (f"GenSSS K = {K13}", "gensss", {"K": K13}),
                               (blend, "blend", blend_at_budget(n, sc, K13)["params"])))
              for n in fig13]
    for n in fig15:
        d = comparison_data(n, sc)
        r = min(nmf_rank_at_paper_geometry(n, 5, s["n_clusters"]).params["rank"],
                d.n_texels, d.n_offsets)
        panels.append(_response_panel("Fig. 15", n, sc, n_points,
                                      (("Peers et al.", "nmf", {"rank": r}),
                                       ("GenSSS K = 5", "gensss", {"K": 5}),
                                       (blend, "blend", blend_at_budget(n, sc, 5)["params"]))))
    return {"scale": sc, "panels": panels}


def model_albedo(model, data: ScatteringData) -> np.ndarray:
    """(3, H, W): the diffuse albedo Σ_d model(x_i, d) of a representation, in row blocks
    (``data.albedo()`` is the same sum of the data)."""
    out = np.empty((3, data.n_texels))
    step = max(1, (1 << 21) // data.n_offsets)
    for s0 in range(0, data.n_texels, step):
        rows = np.arange(s0, min(s0 + step, data.n_texels))
        out[:, rows] = model.reconstruct(rows).sum(axis=2)
    return out.reshape(3, data.height, data.width)


def _fig12_methods(sc: str):
    s = comparison_settings(sc)
    S, K = s["subedit_samples"][-1], s["gensss_K_fig13"]
    return (("SubEdit", "subedit", {"n_samples": S}), (f"GenSSS K = {K}", "gensss", {"K": K}))


def albedos(scale: str | None = None, materials=tuple(FIG12)) -> dict:
    """Fig. 12 in data space: the diffuse albedo Σ_d R'(x_i, d) of the data, of SubEdit and
    of GenSSS at comparable size, with each model's RMSE and PSNR against the data's.

    The models are Fig. 13's (:func:`responses`): SubEdit with ``subedit_samples[-1]``
    samples and GenSSS with ``gensss_K_fig13`` = 10 terms ("We set K to 10 for all
    translucent materials to compare both ... at comparable data storage levels"), the same
    cached fits (:func:`gensss.experiments.comparison.common.fit_representation`) chapters
    8 and 9 use. Materials: :data:`gensss.experiments.paper.FIG12` (chessboard 4x4 and
    jade), or ``materials``.

    Returns
    -------
    ``{"scale", "panels": [{"material", "albedo" (3, H, W) of the data, "models": {label:
    (3, H, W)}, "rmse": {label}, "psnr": {label} (dB, peak = the data albedo's maximum),
    "bytes": {label}, "paper_bytes": {label} (the size at the paper's geometry), "method":
    {label}, "params": {label}}]}``; each panel cached.
    """
    from ...baselines.budget import storage_of

    sc = _scale.current(scale)
    meths = _fig12_methods(sc)
    panels = []
    for name in materials:
        d = comparison_data(name, sc)
        key = {"kind": "comparison.albedo", "data": dkey(name, sc), "gensss": gensss_kwargs(sc),
               "methods": [(lab, m, method_kwargs(m, sc, prm)) for lab, m, prm in meths]}

        def compute(name=name, d=d):
            ref = d.albedo()
            p = {"material": name, "albedo": ref, "models": {}, "rmse": {}, "psnr": {},
                 "bytes": {}, "paper_bytes": {}, "method": {}, "params": {}}
            for label, method, params in meths:
                model = fit_representation(name, method, sc, **params)
                a = model_albedo(model, d)
                p["models"][label] = a
                p["rmse"][label] = float(rmse(a, ref))
                p["psnr"][label] = float(psnr(a, ref))
                p["bytes"][label] = int(model.storage_bytes())
                p["paper_bytes"][label] = storage_of(method, GEOMETRY[name], **params)
                p["method"][label], p["params"][label] = method, dict(params)
            return p

        panels.append(cached_json(key, limited(sc, compute), name=f"{name}-albedo", scale=sc))
    return {"scale": sc, "panels": panels}


def _kept(albedo, ref) -> list[float]:
    """A model's albedo over the data's, the median over the texels (where the data's is
    positive) per channel: a model that loses energy (SubEdit on jade, 6-9 % at every
    sample count) shifts a whole render."""
    a, r = np.asarray(albedo, dtype=np.float64), np.asarray(ref, dtype=np.float64)
    return [float(np.median(a[c][r[c] > 0] / r[c][r[c] > 0])) for c in range(3)]


def _albedo_row(al: dict) -> tuple[dict, dict]:
    """Fig. 12's verdict: GenSSS's albedo PSNR above SubEdit's on every material."""
    per, wins = [], 0
    for p in al["panels"]:
        g = next(k for k in p["psnr"] if k.startswith("GenSSS"))
        ok = p["psnr"][g] > p["psnr"]["SubEdit"]
        wins += int(ok)
        per.append(f"{p['material']} {p['psnr'][g]:.2f} vs {p['psnr']['SubEdit']:.2f}")
    paper = ", ".join(f"{n} {v['gensss'][2]:.2f} vs {v['subedit'][2]:.2f}"
                      for n, v in FIG12.items())
    n = len(al["panels"])
    ok = n > 0 and wins == n
    energy = {p["material"]: {lab: _kept(a, p["albedo"]) for lab, a in p["models"].items()}
              for p in al["panels"]}
    summary = {"wins": wins, "total": n, "per_material": per, "reproduced": ok,
               "energy": energy}
    return summary, _ledger.row(
        "Fig. 12: GenSSS's albedo is closer to the data than SubEdit's at comparable size",
        f"albedo PSNR (dB), GenSSS K = 10 vs SubEdit: {paper}",
        f"GenSSS higher on {wins}/{n}: " + ", ".join(per), verdict(ok),
        "gensss.experiments.comparison.albedos",
        "data space: $\\sum_d R'(x_i, d)$ of the comparison data against each model's, PSNR with "
        "the data albedo's maximum as peak; the paper's values are of albedo images of "
        "measured data")


def _tally(panels, other: str | None = None) -> tuple[int, int, list[str]]:
    """(responses where GenSSS's PSNR beats the other model's, responses, per material
    'name w/n'); the other model is the paper's baseline of the panel (neither GenSSS nor
    profile blending), or ``other``."""
    wins = tot = 0
    per = []
    for p in panels:
        g = next(k for k in p["psnr"] if k.startswith("GenSSS"))
        o = other or next(k for k in p["psnr"]
                          if not k.startswith("GenSSS") and k != METHOD_LABELS["blend"])
        w = int(np.sum(p["psnr"][g] > p["psnr"][o]))
        wins += w
        tot += len(p["psnr"][g])
        per.append(f"{p['material']} {w}/{len(p['psnr'][g])}")
    return wins, tot, per


def findings(scale: str | None = None) -> dict:
    """What chapter 8 shows, with its verdicts.

    Returns :func:`responses`'s result plus, per figure (``"Fig. 13"``, ``"Fig. 15"``),
    ``{"other", "wins", "total", "per_material", "reproduced"}`` under ``figures``
    (responses where GenSSS has the higher PSNR), ``blend`` (the same tally against profile
    blending over all panels, ``{"wins", "total", "per_material"}``; no verdict: the paper
    does not show it), ``subedit_better`` (Fig. 13 materials
    where SubEdit's whole-sample RMSE is below GenSSS's), ``median_relative_error``
    {(figure, material): {label: median}}, ``albedo`` (:func:`albedos` with ``wins``,
    ``total``, ``per_material``, ``reproduced``: Fig. 12, and ``energy`` {material: {label:
    [R, G, B] median over the texels of the model's albedo over the data's]}}) and
    ``verdicts``.
    """
    sc = _scale.current(scale)
    src = "gensss.experiments.comparison."
    rs = responses(sc)
    figs = {}
    rows = []
    for fig, other in (("Fig. 13", "SubEdit"), ("Fig. 15", "Peers et al.")):
        ps = [p for p in rs["panels"] if p["figure"] == fig]
        wins, tot, per = _tally(ps)
        figs[fig] = {"other": other, "wins": wins, "total": tot, "per_material": per,
                     "reproduced": wins == tot}
        rows.append(_ledger.row(
            f"{fig}: GenSSS models responses more accurately than {other} at comparable size",
            "higher PSNR on every response shown", f"higher on {wins}/{tot} responses ("
            + ", ".join(per) + ")", verdict(wins == tot), src + "responses",
            "data space, PSNR per response (peak = the response's maximum); texels at albedo "
            "quantiles"))
    al = albedos(sc)
    al_summary, al_row = _albedo_row(al)
    rows.append(al_row)
    sub_better = [p["material"] for p in rs["panels"] if p["figure"] == "Fig. 13"
                  and p["rmse"]["SubEdit"] < min(v for k, v in p["rmse"].items()
                                                 if k.startswith("GenSSS"))]
    bw, bt, bper = _tally(rs["panels"], METHOD_LABELS["blend"])
    med = {(p["figure"], p["material"]): {lab: float(np.median(e))
                                          for lab, e in p["relative_error"].items()}
           for p in rs["panels"]}
    return dict(rs, figures=figs, subedit_better=sub_better, median_relative_error=med,
                albedo=dict(al, **al_summary),
                blend={"wins": bw, "total": bt, "per_material": bper}, verdicts=rows)
