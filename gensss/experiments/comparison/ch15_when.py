"""Chapter 15, "When does GenSSS win?": controlled sweeps of one material's structure.

The paper's claim is that GenSSS represents measured heterogeneous scattering more
accurately than the baselines at equal storage. Whether that holds depends on what the
material is made of, so this chapter varies the lab's structure one knob at a time on one
base material and fits every representation to each variant:

- :func:`contrast` -- the amplitude of the smooth coefficient variation (``[variation]``
  sigma_s, with sigma_a scaled in proportion): from a homogeneous stone to strong clouds;
- :func:`vein_density` -- how many veins cross the sample (``[veins] levels``);
- :func:`vein_opacity` -- how strongly a vein attenuates light crossing it
  (``[veins] tau_per_mm``);
- :func:`anisotropy` -- the fibres' diffusion ratio D1/D2 (``materials.jade.anisotropy``);
- :func:`orientation` -- how much the fibre axis meanders (``[anisotropy]
  theta_variation_deg``);
- :func:`noise` -- acquisition shot noise (``[acquisition] photons``, None = no noise);
- :func:`findings` -- every sweep with where GenSSS wins and its ledger rows.

The base material is **jade** (:data:`BASE`): it is the one recipe that has all four kinds
of structure -- smooth inclusions, veins, fibres whose axis meanders over the sample
(``field = "noise"``, so the orientation variation is a free knob; in veined marble the
axis follows the veins) and acquisition noise -- and the paper names it among its "highly
anisotropic" materials (Sect. 5). Each variant is the recipe with one key changed, all
else (seed, maps, kernel, pitch) the same; its data are the centre
``settings("when", scale)["size"]`` texels a side of the material maps at the scale
(:func:`variant_data`), synthesized in memory, so a variant is a smaller sample of the
same stone.

At each value, GenSSS with K = 5 terms and transformation 14 sets the budget
(:func:`gensss.storage.gensss_bytes`); every baseline is sized to it by
:func:`gensss.baselines.budget.match_storage` (within 5 % where its grid allows; the
homogeneous model has one fixed size, 3k² doubles, and is shown as the floor). The ratio
reported is RMSE(baseline) / RMSE(GenSSS) over all 3·N·D entries: above 1, GenSSS is more
accurate at that storage. Fit times are single runs on one thread. Every fit and every
evaluation goes through the result cache, keyed by the variant's data (its recipe, the
change, the scale and the geometry) and the fit's arguments.
"""

from __future__ import annotations

import copy
import hashlib
import json
from functools import lru_cache

import numpy as np

from ... import scale as _scale
from ...data import ScatteringData
from .. import ledger as _ledger
from ..cache import cached, cached_fit, cached_json
from ..settings import settings
from .common import METHOD_LABELS, evaluate

__all__ = ["BASE", "SWEEPS", "WIN", "variant_recipe", "variant_data", "run_sweep",
           "contrast", "vein_density", "vein_opacity", "anisotropy", "orientation", "noise",
           "summarize", "findings", "ellipticity"]

#: The base material of every sweep (see the module docstring for why jade).
BASE = "jade"

#: GenSSS wins against a baseline at a sweep value when the baseline's RMSE ratio exceeds
#: 1 + WIN and loses when it is below 1 - WIN; in between is a tie. The 2 % margin is a
#: choice, not a measured spread: every fit here is one run with one seed.
WIN = 0.02

#: sweep -> its label, "name: what its value is", as the figures' axes and the sentences
#: read it (the name alone); the recipe keys a value sets are :func:`_changes`'.
SWEEPS = {
    "contrast": "heterogeneity contrast a: sigma_s varies by e^±a, sigma_a by e^±a/2",
    "vein_density": "vein density: contour levels of the vein noise",
    "vein_opacity": "vein opacity: tau_per_mm as a factor on jade's (0.8, 0.6, 0.8)/mm",
    "anisotropy": "anisotropy strength: the fibres' diffusion ratio D1/D2",
    "orientation": "orientation variation: the fibre axis's theta_variation_deg",
    "noise": "acquisition noise: photons per unit value (none: no noise)",
}


def _changes(sweep: str, value) -> dict[tuple[str, ...], object]:
    """The recipe keys one sweep value sets ({path: value}; None removes the key)."""
    if sweep == "contrast":
        return {("variation", "sigma_s"): float(value),
                ("variation", "sigma_a"): float(value) / 2}
    if sweep == "vein_density":
        return {("veins", "levels"): int(value)}
    if sweep == "vein_opacity":
        # a factor on the recipe's own attenuation per channel, so 1 is jade itself
        tau = _raw_spec(_base_path())["veins"]["tau_per_mm"]
        tau = tau if isinstance(tau, list) else [tau] * 3
        return {("veins", "tau_per_mm"): [float(value) * float(t) for t in tau]}
    if sweep == "anisotropy":
        # D1/D2 = 1 is isotropic: the recipe then has no fibre field (the orientation is
        # drawn after every other map, so the rest of the sample stays the same)
        ch = {("materials", BASE, "anisotropy"): float(value)}
        return {**ch, ("anisotropy",): None} if float(value) == 1.0 else ch
    if sweep == "orientation":
        return {("anisotropy", "theta_variation_deg"): float(value)}
    if sweep == "noise":
        return {("acquisition", "photons"): None if value is None else float(value)}
    raise ValueError(f"unknown sweep {sweep!r}; one of {', '.join(SWEEPS)}")


def variant_recipe(sweep: str, value, base: str = BASE):
    """The base recipe with one sweep's knob set to ``value``, validated.

    The changed TOML table is written to a temporary file and parsed by
    :func:`gensss.synth.recipes.parse_recipe`, so a variant passes every check a recipe
    file does (and its materials are resolved the same way: a changed ratio changes the
    material's tensor). Returns the :class:`gensss.synth.recipes.Recipe` (its ``sha256``
    is that of the changed table) and the changes ``{"section.key": value}``.
    """
    import tempfile
    from pathlib import Path

    from ...synth.recipes import parse_recipe, recipe

    r = recipe(base)
    spec = copy.deepcopy(_raw_spec(r.path))
    ch = _changes(sweep, value)
    for path, v in ch.items():
        t = spec
        for p in path[:-1]:
            if p not in t:
                raise ValueError(f"sweep {sweep!r}: recipe {base!r} has no table "
                                 f"{'.'.join(path[:-1])!r} to change")
            t = t[p]
        if v is None:
            t.pop(path[-1], None)
        else:
            t[path[-1]] = v
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / f"{base}.toml"
        p.write_text(_dump_toml(spec))
        rv = parse_recipe(p)
    rv.path = r.path
    return rv, {".".join(k): v for k, v in ch.items()}


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)          # a JSON string is a valid TOML basic string
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} {v!r} as a recipe value")


def _dump_toml(spec: dict) -> str:
    """A recipe table as TOML: scalars first, then each table (``materials.<name>`` as its
    own table). Recipes hold only strings, numbers, lists and tables two deep."""
    lines = [f"{k} = {_toml_value(v)}" for k, v in spec.items() if not isinstance(v, dict)]
    for k, v in spec.items():
        if not isinstance(v, dict):
            continue
        if k == "materials":
            for mn, m in v.items():
                lines += ["", f"[materials.{mn}]"] + [f"{a} = {_toml_value(b)}"
                                                      for a, b in m.items()]
        else:
            lines += ["", f"[{k}]"] + [f"{a} = {_toml_value(b)}" for a, b in v.items()]
    return "\n".join(lines) + "\n"


def _base_path():
    from ...synth.recipes import MATERIALS_DIR

    return MATERIALS_DIR / f"{BASE}.toml"


def _raw_spec(path) -> dict:
    import tomllib

    return tomllib.loads(path.read_text())


def _geometry(r, sc: str) -> dict:
    from ...synth.recipes import scaled_geometry

    g = scaled_geometry(r, sc)
    size = settings("when", sc)["size"]
    return {**g, "size": min(size, g["width"], g["height"])}


def variant_key(sweep: str, value, sc: str) -> dict:
    """What a variant's data depend on: the changed recipe's hash (of its TOML text), the
    scale and the geometry (the code version is added by the cache)."""
    r, _ = variant_recipe(sweep, value)
    # the changed recipe itself, not the sweep that made it: the base recipe's own value
    # in two sweeps is one variant, fitted once
    return {"kind": "when.data", "recipe": r.name, "recipe_sha256": r.sha256,
            "scale": sc, "geometry": _geometry(r, sc)}


@lru_cache(maxsize=8)
def _variant_data(key_json: str, sweep: str, value, sc: str) -> ScatteringData:
    from ...synth.material import Acquisition, MaterialMaps, synthesize
    from ...synth.recipes import material_maps

    r, _ = variant_recipe(sweep, value)
    g = _geometry(r, sc)
    m = material_maps(r, sc)
    s = g["size"]
    y0, x0 = (m.height - s) // 2, (m.width - s) // 2
    win = (slice(y0, y0 + s), slice(x0, x0 + s))
    maps = MaterialMaps(m.sigma_a[:, win[0], win[1]], m.sigma_s[:, win[0], win[1]],
                        m.eta[win], None if m.vein is None else m.vein[win], m.tau,
                        None if m.stretch is None else m.stretch[:, win[0], win[1]])
    a = r.spec.get("acquisition")
    acq = (Acquisition(a.get("photons"), a.get("mantissa_bits"), a.get("floor", 0.0))
           if a else None)
    d = synthesize(maps, g["kernel"], g["pitch_mm"], model=r.spec["model"],
                   mixing=r.spec["mixing"], acquisition=acq, rng=r.seed,
                   max_albedo=r.spec["max_albedo"], threads=1)
    d.name = f"{r.name}-variant"
    d.meta["when"] = json.loads(key_json)
    return d


def variant_data(sweep: str, value, scale: str | None = None) -> ScatteringData:
    """The data of one sweep value: the centre ``size`` × ``size`` texels of the variant's
    maps at ``scale`` (kernel and pitch of that scale), float64, in memory."""
    sc = _scale.current(scale)
    key = variant_key(sweep, value, sc)
    return _variant_data(json.dumps(key, sort_keys=True, default=str), sweep, value, sc)


def _dkey(sweep: str, value, sc: str) -> str:
    k = json.dumps(variant_key(sweep, value, sc), sort_keys=True, default=str)
    return hashlib.sha256(k.encode()).hexdigest()


def methods_here() -> list[str]:
    """The baselines compared: every method of :data:`gensss.baselines.METHODS` that
    :func:`gensss.baselines.budget.match_storage` can size (profile blending joins where
    it is registered)."""
    from ... import baselines

    order = ["svd", "tucker", "nmf", "subedit", "blend", "homogeneous"]
    return [m for m in order if m in baselines.METHODS]


def _fit_kw(method: str, sc: str) -> dict:
    s = settings("when", sc)
    return dict(s["fit_kw"].get(method, {}))


def _point(sweep: str, value, sc: str) -> dict:
    """GenSSS and every baseline on one variant: RMSE, bytes, seconds, ratio."""
    from ... import baselines
    from ...baselines.budget import match_storage
    from ...model import load_model
    from ...runtime import limit_threads
    from ...storage import gensss_bytes

    s = settings("when", sc)
    dk = _dkey(sweep, value, sc)
    # the fit settings, not the value lists: adding a value re-uses every point computed
    key = {"kind": "when.point", "data": dk,
           "settings": {k: v for k, v in s.items() if k != "values"}}

    def compute():
        data = variant_data(sweep, value, sc)
        W, H, k = data.width, data.height, data.kernel
        budget = gensss_bytes(W, H, k, s["K"])
        with limit_threads(s["threads"], blas=True):
            g = cached_fit(data, scale=sc, K=s["K"], transform=14, rng=s["rng"],
                           search_rows=s["search_rows"], ga_options=s["ga_options"])
            ge = evaluate(g, data)
            out = {"gensss": ge, "budget": budget, "geometry": [W, H, k], "methods": {}}
            for meth in methods_here():
                try:
                    mt = match_storage(meth, data, budget)
                except ValueError as e:
                    out["methods"][meth] = {"skipped": str(e)}
                    continue
                kw = {**mt.params, **_fit_kw(meth, sc)}
                fkey = {"kind": f"when.{meth}", "data": dk, "params": kw}
                m = cached(fkey, lambda meth=meth, kw=kw: baselines.fit(meth, data, **kw),
                           lambda m, p: m.save(p), load_model,
                           name=f"when-{meth}", scale=sc)
                e = evaluate(m, data)
                e.update(params=mt.params, rule=mt.rule, rel_gap=mt.rel_gap,
                         ratio=e["rmse"] / ge["rmse"],
                         time_ratio=e["seconds"] / ge["seconds"])
                for a in ("n_iter_", "converged_"):
                    if hasattr(m, a):
                        e[a.rstrip("_")] = getattr(m, a)
                out["methods"][meth] = e
        return out

    return cached_json(key, compute, name="when-point", scale=sc)


def run_sweep(sweep: str, scale: str | None = None) -> dict:
    """Every value of one sweep (``settings("when", scale)["values"][sweep]``).

    Returns
    -------
    dict
        ``sweep``, ``knob`` (label), ``values`` (list), ``base`` (the recipe's own value),
        ``points`` (one :func:`_point` dict per value: ``gensss`` and ``methods`` with
        ``rmse``, ``bytes``, ``seconds``, ``ratio`` = RMSE / GenSSS's, ``params``,
        ``rule``), and per method ``ratio`` and ``seconds`` as lists over the values
        (NaN where skipped), plus ``gensss_seconds`` and ``gensss_rmse``.
    """
    sc = _scale.current(scale)
    vals = list(settings("when", sc)["values"][sweep])
    pts = [{"value": v, **_point(sweep, v, sc)} for v in vals]
    meths = sorted({m for p in pts for m in p["methods"]},
                   key=lambda m: methods_here().index(m) if m in methods_here() else 99)
    nan = float("nan")
    return {"sweep": sweep, "knob": SWEEPS[sweep], "values": vals,
            "base": base_value(sweep), "points": pts, "scale": sc,
            "ratio": {m: [p["methods"].get(m, {}).get("ratio", nan) for p in pts]
                      for m in meths},
            "seconds": {m: [p["methods"].get(m, {}).get("seconds", nan) for p in pts]
                        for m in meths},
            "gensss_seconds": [p["gensss"]["seconds"] for p in pts],
            "gensss_rmse": [p["gensss"]["rmse"] for p in pts]}


def base_value(sweep: str):
    """The base recipe's own value of the sweep's knob."""
    from ...synth.recipes import recipe

    spec = recipe(BASE).spec
    path = next(iter(_changes(sweep, 1.0)))
    t = spec
    for p in path:
        if not isinstance(t, dict) or p not in t:
            return None
        t = t[p]
    if sweep == "vein_opacity":
        return 1.0
    return t


def contrast(scale: str | None = None) -> dict:
    """:func:`run_sweep` of the smooth variation's amplitude (sigma_s' varies by
    e^{±a}, sigma_a by e^{±a/2}); a = 0 is a homogeneous stone with fibres and veins."""
    return run_sweep("contrast", scale)


def vein_density(scale: str | None = None) -> dict:
    """:func:`run_sweep` of the number of vein levels (more contour levels of the same
    noise: more veins, closer together)."""
    return run_sweep("vein_density", scale)


def vein_opacity(scale: str | None = None) -> dict:
    """:func:`run_sweep` of the veins' attenuation per mm crossed, as a factor on jade's own
    (0.8, 0.6, 0.8) mm^-1 (0: only the veins' higher absorption is left; 4-5: the veined
    marble's 3-4 mm^-1)."""
    return run_sweep("vein_opacity", scale)


def anisotropy(scale: str | None = None) -> dict:
    """:func:`run_sweep` of the fibres' D1/D2 (1: isotropic)."""
    return run_sweep("anisotropy", scale)


def orientation(scale: str | None = None) -> dict:
    """:func:`run_sweep` of the fibre axis' meander amplitude (degrees; 0: one axis)."""
    return run_sweep("orientation", scale)


def noise(scale: str | None = None) -> dict:
    """:func:`run_sweep` of the photons per unit value (fewer: noisier; None: none)."""
    return run_sweep("noise", scale)


SWEEP_FUNCTIONS = {"contrast": contrast, "vein_density": vein_density,
                   "vein_opacity": vein_opacity, "anisotropy": anisotropy,
                   "orientation": orientation, "noise": noise}


def ellipticity(data: ScatteringData) -> float:
    """How elliptical the profiles are: the median over interior texels of
    sqrt(λ_max / λ_min) of the second-moment matrix of R'(x_i, d) over the offsets d.

    Notes
    -----
    For a profile R(|A^{-1} d|) with A = R_θ diag(a1, a2) R_θᵀ, the moment matrix
    Σ_d R d dᵀ is proportional to A Aᵀ (up to the kernel's truncation), so the square root
    of its eigenvalue ratio is a1 / a2 = sqrt(D1 / D2): 1 for isotropic profiles.
    """
    from .common import interior_rows

    rows = interior_rows(data)
    if not len(rows):
        rows = np.arange(data.n_texels)
    d = data.offsets.astype(float)                  # (D, 2) as (dy, dx)
    v = np.asarray(data.values[:, rows], dtype=np.float64).sum(axis=0)   # (n, D)
    M = np.einsum("nd,di,dj->nij", v, d, d)
    lam = np.linalg.eigvalsh(M)
    return float(np.median(np.sqrt(lam[:, 1] / np.maximum(lam[:, 0], 1e-300))))


def summarize(sw: dict, win: float = WIN) -> dict:
    """Where GenSSS wins along one sweep: per baseline, the values where its RMSE ratio is
    above ``1 + win`` (GenSSS more accurate), below ``1 - win`` (the baseline more
    accurate) or in between (a tie). The homogeneous model is left out of the verdict (its
    storage is far below the budget: it is the floor, not a rival at equal storage).

    Returns
    -------
    dict
        ``by_method`` {method: {"gensss_wins": [values], "loses": [values], "ties":
        [values], "min_ratio", "max_ratio", "time_ratio" (median over the values of its fit
        time over GenSSS's), "capped" of "fits" (fits that stopped at their iteration cap,
        not converged: their time is the cap's), "first", "last" (the ratio at the first and
        last value),
        "trend" ('rises': GenSSS gains on it along the sweep; 'falls'; 'flat' within
        ``win``)}}, ``rivals`` (methods judged), ``wins_all``
        (values where GenSSS beats every rival), ``loses_any`` (values where some rival
        beats it), ``holds`` (GenSSS beats every rival at every value), ``best_rival``
        (per value, the rival with the lowest ratio and that ratio).
    """
    vals = list(sw["values"])
    rivals = [m for m in sw["ratio"] if m != "homogeneous"
              and np.isfinite(sw["ratio"][m]).any()]
    by = {}
    for m in rivals:
        r = np.asarray(sw["ratio"][m], dtype=float)
        pairs = list(zip(vals, r, strict=True))
        by[m] = {"gensss_wins": [v for v, x in pairs if x > 1 + win],
                 "loses": [v for v, x in pairs if x < 1 - win],
                 "ties": [v for v, x in pairs if 1 - win <= x <= 1 + win],
                 "min_ratio": float(np.nanmin(r)), "max_ratio": float(np.nanmax(r)),
                 "time_ratio": float(np.nanmedian(np.asarray(sw["seconds"][m], dtype=float)
                                                  / np.asarray(sw["gensss_seconds"],
                                                               dtype=float))),
                 "first": float(r[0]), "last": float(r[-1]),
                 "trend": _trend(r[0], r[-1], win),
                 # fits that stopped at their iteration cap: their time is the cap's
                 "capped": sum(p["methods"].get(m, {}).get("converged") is False
                               for p in sw.get("points", [])),
                 "fits": sum("seconds" in p["methods"].get(m, {})
                             for p in sw.get("points", []))}
    wins_all = [v for v in vals if rivals and all(v in by[m]["gensss_wins"] for m in rivals)]
    loses_any = [v for v in vals if any(v in by[m]["loses"] for m in rivals)]
    best = []
    for i, v in enumerate(vals):
        rr = {m: sw["ratio"][m][i] for m in rivals if np.isfinite(sw["ratio"][m][i])}
        if rr:
            m = min(rr, key=rr.get)
            best.append({"value": v, "label": _fmt(v), "method": m, "ratio": float(rr[m])})
    return {"by_method": by, "rivals": rivals, "wins_all": wins_all, "loses_any": loses_any,
            "holds": bool(rivals) and len(wins_all) == len(vals), "best_rival": best}


def _trend(first: float, last: float, win: float) -> str:
    """'rises', 'falls' or 'flat': how a ratio moves from the sweep's first value to its
    last (flat within ``win`` relative)."""
    if not (np.isfinite(first) and np.isfinite(last)) or abs(last / first - 1) <= win:
        return "flat"
    return "rises" if last > first else "falls"


def _fmt(v) -> str:
    if v is None:
        return "none"
    if isinstance(v, float) and v >= 1e4:
        return f"{v:.0e}".replace("e+0", "e")
    return f"{v:g}" if isinstance(v, (int, float)) else str(v)


def sweep_sentence(sw: dict, sm: dict) -> str:
    """One sentence per sweep: where GenSSS wins, where each rival beats it."""
    knob = sw["knob"].split(":")[0]
    vals = ", ".join(_fmt(v) for v in sw["values"])
    parts = []
    for m, b in sm["by_method"].items():
        lab = METHOD_LABELS.get(m, m)
        move = {"rises": f", rising from {b['first']:.2f}× to {b['last']:.2f}×",
                "falls": f", falling from {b['first']:.2f}× to {b['last']:.2f}×",
                "flat": ""}[b["trend"]]
        span = (f"{b['min_ratio']:.2f}×" if f"{b['min_ratio']:.2f}" == f"{b['max_ratio']:.2f}"
                else f"{b['min_ratio']:.2f}–{b['max_ratio']:.2f}×")
        parts.append(f"{lab} {span}{move} "
                     f"(in {b['time_ratio']:.2g}× GenSSS's fit time)"
                     + (f" (beats GenSSS at {', '.join(_fmt(v) for v in b['loses'])})"
                        if b["loses"] else ""))
    head = (f"{knob} ({vals}): GenSSS is more accurate than every baseline at equal "
            "storage at every value" if sm["holds"] else
            (f"{knob} ({vals}): GenSSS beats every baseline at "
             + ", ".join(_fmt(v) for v in sm["wins_all"]) if sm["wins_all"] else
             f"{knob} ({vals}): at no value does GenSSS beat every baseline"))
    return head + "; RMSE ratios to GenSSS: " + "; ".join(parts) + "."


def findings(scale: str | None = None) -> dict:
    """Every sweep, its summary and what the chapter states, with the ledger rows.

    Returns
    -------
    dict
        ``scale``, ``sweeps`` {name: :func:`run_sweep` result}, ``summary`` {name:
        :func:`summarize`}, ``sentences`` {name: :func:`sweep_sentence`}, ``holds`` (sweeps
        where the claim holds at every value), ``fails`` (sweeps with a value where a
        baseline beats GenSSS), ``beaten_everywhere`` (rivals GenSSS beats at no value of
        any sweep), ``trends`` {method: {sweep: trend}}, ``capped`` {method: (fits stopped
        at their iteration cap, fits)}, ``verdicts`` (one ledger row per sweep).
    """
    sc = _scale.current(scale)
    sweeps = {n: fn(sc) for n, fn in SWEEP_FUNCTIONS.items()}
    return findings_from(sweeps, sc)


def findings_from(sweeps: dict, sc: str) -> dict:
    """:func:`findings` from already computed sweeps (the logic, testable on its own)."""
    src = "gensss.experiments.comparison.ch15_when."
    summ = {n: summarize(sw) for n, sw in sweeps.items()}
    sent = {n: sweep_sentence(sweeps[n], summ[n]) for n in sweeps}
    rows = []
    for n, sw in sweeps.items():
        sm = summ[n]
        best = min(sm["best_rival"], key=lambda b: b["ratio"]) if sm["best_rival"] else None
        ours = (f"GenSSS best at {len(sm['wins_all'])} of {len(sw['values'])} values"
                + (f"; closest rival {METHOD_LABELS.get(best['method'], best['method'])} "
                   f"{best['ratio']:.2f}x at {_fmt(best['value'])}" if best else ""))
        rows.append(_ledger.row(
            f"GenSSS is more accurate than the baselines at equal storage, across "
            f"{sw['knob'].split(':')[0]} (lab sweep on {BASE})",
            "more accurate at equal storage (Figs 7, 8, 14, 15)", ours,
            _ledger.REPRODUCED if sm["holds"] else _ledger.NOT_REPRODUCED,
            src + n, sent[n], origin="ours"))
    trends = {m: {n: summ[n]["by_method"][m]["trend"] for n in sweeps
                  if m in summ[n]["by_method"]}
              for m in {m for n in sweeps for m in summ[n]["by_method"]}}
    return {"scale": sc, "sweeps": sweeps, "summary": summ, "sentences": sent,
            "holds": [n for n in sweeps if summ[n]["holds"]],
            "fails": [n for n in sweeps if summ[n]["loses_any"]],
            "beaten_everywhere": sorted(m for m in trends if all(
                not summ[n]["by_method"][m]["gensss_wins"] for n in sweeps
                if m in summ[n]["by_method"])),
            "trends": trends, "capped": _capped(summ), "verdicts": rows}


def _capped(summ: dict) -> dict:
    """Per method, (fits that stopped at their iteration cap, fits) over every sweep, for
    the methods with any: their fit time is the cap's, not what converging costs."""
    out: dict = {}
    for sm in summ.values():
        for m, b in sm["by_method"].items():
            c, t = out.get(m, (0, 0))
            out[m] = (c + b["capped"], t + b["fits"])
    return {m: ct for m, ct in out.items() if ct[0]}
