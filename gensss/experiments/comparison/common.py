"""What every comparison chapter (6-11) shares: the data as the comparisons use it, the
fits of every representation through the result cache, and their evaluation.

Every fit goes through the result cache (:mod:`gensss.experiments.cache`): each
(material, method, size) is fitted once per scale and reused by every chapter. GenSSS is
fitted once per material with ``K = K_max`` terms; smaller K are exact truncations. The
settings per scale are ``gensss.experiments.settings.settings("comparison", scale)``.
"""

from __future__ import annotations

import contextlib
from functools import lru_cache

import numpy as np

from ... import scale as _scale
from ...data import ScatteringData, exit_inside
from ...metrics import model_rmse, pareto_front
from ...storage import gensss_bytes, measured_bytes
from .. import ledger as _ledger
from ..cache import cached, cached_fit, cached_json, data_key
from ..paper import GEOMETRY
from ..settings import settings

__all__ = ["METHOD_LABELS", "comparison_settings", "crop", "cut_fraction", "interior_rows",
           "comparison_data", "geometry_here", "fit_representation", "evaluate", "evaluated",
           "gensss_sweep", "blend_at_budget", "best_at_budget", "screen_settings",
           "nmf_rank_at_paper_geometry",
           "cheapest", "cheapest_in_time", "pareto_front", "verdict", "tolerance",
           "thread_limit"]


def comparison_settings(sc: str) -> dict:
    """``settings("comparison", sc)``: the comparison chapters' settings at scale ``sc``."""
    return settings("comparison", sc)


def tolerance(x: float) -> str:
    """A tolerance as the ledger prints it: ``1e-08`` -> ``'1e-8'``."""
    return f"{x:.0e}".replace("e-0", "e-").replace("e+0", "e")


def verdict(ok: bool, decided: bool = True) -> str:
    """The ledger's verdict for a claim whose test is ``ok``; not measurable here where the
    data allow either answer (``decided`` False: a mean of bounded ratios, say)."""
    if not decided:
        return _ledger.NOT_MEASURABLE
    return _ledger.REPRODUCED if ok else _ledger.NOT_REPRODUCED


METHOD_LABELS = {"gensss": "GenSSS", "svd": "SVD", "tucker": "Tucker", "nmf": "Peers et al.",
                 "subedit": "SubEdit", "homogeneous": "homogeneous",
                 "blend": "profile blending (Yatagawa et al.)"}


def crop(data: ScatteringData, size: int | None) -> ScatteringData:
    """The centre ``size`` × ``size`` texels of ``data`` (the kernel unchanged), float64.

    Entries whose exit texel x_o = x_i + d leaves the crop are set to 0: the crop is a
    smaller sample, and outside a sample there is no material. ``size=None`` (or a size not
    smaller than the sample) returns ``data`` itself.
    """
    W, H = data.width, data.height
    if size is None or (size >= W and size >= H):
        return data
    cw, ch = min(int(size), W), min(int(size), H)
    x0, y0 = (W - cw) // 2, (H - ch) // 2
    ys, xs = np.mgrid[y0:y0 + ch, x0:x0 + cw]
    rows = (ys * W + xs).ravel()
    v = np.array(data.values[:, rows, :], dtype=np.float64)
    v *= exit_inside(cw, ch, data.kernel)[None]
    meta = dict(getattr(data, "meta", {}) or {})
    meta["crop"] = {"x0": int(x0), "y0": int(y0), "width": cw, "height": ch,
                    "of": [W, H]}
    return ScatteringData(v, width=cw, height=ch, kernel=data.kernel, pitch_mm=data.pitch_mm,
                          name=data.name, meta=meta)


def cut_fraction(width: int, height: int, kernel: int) -> float:
    """The fraction of the W·H·k² entries R'(x_i, d) whose exit texel x_i + d lies outside
    the sample (zeros: no material there). The mask (:func:`gensss.data.exit_inside`) is
    a product of a row and a column mask, so the count is exact from two one-texel-wide
    strips: 1 − (v_x / (W k)) (v_y / (H k)), with v_x the number of (x, dx) pairs inside
    (the mask of a W × 1 sample, where only dy = 0 can stay inside)."""
    vx = int(exit_inside(width, 1, kernel).sum())
    vy = int(exit_inside(1, height, kernel).sum())
    return 1.0 - vx / (width * kernel) * vy / (height * kernel)


def interior_rows(data: ScatteringData) -> np.ndarray:
    """Rows of the texels whose whole k × k kernel lies inside the sample (no response of
    theirs is cut by the edge); empty where the sample is narrower than the kernel."""
    r = data.kernel // 2
    ys, xs = np.divmod(np.arange(data.n_texels), data.width)
    ok = (xs >= r) & (xs < data.width - r) & (ys >= r) & (ys < data.height - r)
    return np.flatnonzero(ok)


@lru_cache(maxsize=4)
def comparison_data(name: str, scale: str | None = None) -> ScatteringData:
    """Material ``name`` as the comparison chapters use it at ``scale`` (cropped at standard
    scale; see :mod:`gensss.experiments.settings`)."""
    from ...synth import load_material

    sc = _scale.current(scale)
    return crop(load_material(name, sc, progress=False), comparison_settings(sc)["crop"])


@lru_cache(maxsize=32)
def dkey(name: str, sc: str) -> str:
    """:func:`gensss.experiments.cache.data_key` of a material's comparison data, once."""
    return data_key(comparison_data(name, sc))


@contextlib.contextmanager
def thread_limit(sc: str):
    """Run BLAS (threadpoolctl) and torch on the ``threads`` of the comparison settings at
    ``sc`` (None: as they are). On the two shared cores of the book machine one thread avoids the
    oversubscription that made fits 3-7x slower whenever another process ran (measured with
    a benchmark running beside: Tucker T = 30 on a 48 x 48 crop 8.4 s on one thread against
    61 s on two; a GenSSS K = 20 fit 4.6 s against 26 s)."""
    from ...runtime import limit_threads

    with limit_threads(comparison_settings(sc)["threads"], blas=True):
        yield


def limited(sc: str, fn):
    """``fn`` run under :func:`thread_limit` (for the compute callables of the cache)."""
    def run():
        with thread_limit(sc):
            return fn()
    return run


def gensss_kwargs(sc: str) -> dict:
    s = comparison_settings(sc)
    return dict(K=s["kmax"], transform=14, rng=s["rng"], search_rows=s["search_rows"],
                ga_options=s["ga_options"])


def method_kwargs(method: str, sc: str, params: dict) -> dict:
    s = comparison_settings(sc)
    if method == "tucker":
        return {**s["tucker_kw"], **params}
    if method == "nmf":
        return {"n_clusters": s["n_clusters"], "rng": s["rng"], **s["nmf_kw"], **params}
    if method == "subedit":
        return {**s["subedit_kw"], **params}
    if method == "blend":
        return {"rng": s["rng"], **params}
    return dict(params)


def fit_representation(name: str, method: str, scale: str | None = None, **params):
    """The cached fit of ``method`` to material ``name`` at ``scale``.

    Parameters
    ----------
    name : str
        Material (see :data:`gensss.experiments.paper.ALL`).
    method : {'gensss', 'svd', 'tucker', 'nmf', 'subedit', 'homogeneous', 'blend'}
    **params
        The size parameter: ``K`` (gensss, svd), ``rank`` and ``degree`` (tucker), ``rank``
        (nmf), ``n_samples`` (subedit), ``n_bases`` and ``subset`` (blend). Solver
        settings come from the comparison settings.

    Returns
    -------
    A representation (``reconstruct``, ``storage_bytes``, ``fit_seconds``). For GenSSS, the
    K-term truncation of the cached K_max fit (its ``fit_seconds`` are the search plus the
    first K rounds).
    """
    from ... import baselines
    from ...model import load_model

    sc = _scale.current(scale)
    data = comparison_data(name, sc)
    if method == "gensss":
        with thread_limit(sc):
            m = cached_fit(data, scale=sc, **gensss_kwargs(sc))
        K = int(params.get("K", m.K))
        return m if K == m.K else m.truncate(K)
    kw = method_kwargs(method, sc, params)
    key = {"kind": f"comparison.{method}", "data": dkey(name, sc), "params": kw}
    tag = "-".join(f"{k}{v}" for k, v in sorted(params.items()))
    return cached(key, limited(sc, lambda: baselines.fit(method, data, **kw)),
                  lambda m, p: m.save(p), load_model,
                  name=f"{name}-{method}{'-' + tag if tag else ''}", scale=sc)


def evaluate(model, data: ScatteringData) -> dict:
    """RMSE over all 3·N·D entries, storage (bytes, as the paper counts), fit seconds, the
    compression ratio's inverse (measured / factored) and ``rmse_interior``: the RMSE over
    the texels of :func:`interior_rows` only (NaN if there are none), the error away from
    the sample's edge, where no response is cut."""
    b = int(model.storage_bytes())
    rows = interior_rows(data)
    if len(rows):
        ref = np.asarray(data.values[:, rows], dtype=np.float64)
        ri = float(np.sqrt(np.mean((model.reconstruct(rows) - ref) ** 2)))
    else:
        ri = float("nan")
    return {"rmse": float(model_rmse(model, data)), "bytes": b,
            "seconds": float(model.fit_seconds),
            "cr_inv": measured_bytes(data.width, data.height, data.kernel) / b,
            "rmse_interior": ri}


def gensss_sweep(name: str, sc: str) -> list[dict]:
    """:func:`evaluate` of GenSSS at every K = 1..K_max, from the one K_max fit, cached.

    The truncation to K terms is T_K = sum_{j<=K} f_j h_j per channel, so the K errors come
    from one pass over the rows, adding a term at a time (the inverse transformation is
    applied once per K); the same numbers as ``evaluate(model.truncate(K), data)`` up to
    the order of the floating-point sums.
    """
    data = comparison_data(name, sc)
    key = {"kind": "comparison.gensss-sweep", "data": dkey(name, sc),
           "gensss": gensss_kwargs(sc)}

    def compute():
        m = fit_representation(name, "gensss", sc)
        N, D, K = data.n_texels, data.n_offsets, m.K
        r = data.radius
        sse, sse_in = np.zeros(K), np.zeros(K)
        inner = np.zeros(N, dtype=bool)
        inner[interior_rows(data)] = True
        block = max(1, (1 << 21) // D)
        for s0 in range(0, N, block):
            rows = np.arange(s0, min(N, s0 + block))
            ib = inner[rows]
            for c in range(3):
                ref = np.asarray(data.values[c, rows], dtype=np.float64)
                T = np.zeros((len(rows), D))
                Fc, Hc = m.F[c][:, rows], m.H[c]
                for j in range(K):
                    T += np.outer(Fc[j], Hc[j])
                    rec = np.asarray(m.transform.inverse(T, m.genes[c], radius=r,
                                                         scale=m.scale[c]))
                    e2 = ((rec - ref) ** 2).sum(axis=1)
                    sse[j] += float(e2.sum())
                    sse_in[j] += float(e2[ib].sum())
        meas = measured_bytes(data.width, data.height, data.kernel)
        out = []
        for j in range(K):
            b = int(m.truncate(j + 1).storage_bytes())
            n_in = int(inner.sum())
            out.append({"rmse": float(np.sqrt(sse[j] / (3 * N * D))), "bytes": b,
                        "seconds": float(m.fit_seconds - m.round_seconds[j + 1:].sum()),
                        "cr_inv": meas / b,
                        "rmse_interior": (float(np.sqrt(sse_in[j] / (3 * n_in * D)))
                                          if n_in else float("nan"))})
        return out

    return cached_json(key, limited(sc, compute), name=f"{name}-gensss-sweep", scale=sc)


def evaluated(name: str, method: str, sc: str, **params) -> dict:
    """:func:`evaluate` of a cached fit, itself cached (the RMSE of a large model costs a
    full reconstruction). GenSSS comes from :func:`gensss_sweep`."""
    if method == "gensss":
        sweep = gensss_sweep(name, sc)
        K = int(params.get("K", len(sweep)))
        if not 1 <= K <= len(sweep):
            raise ValueError(f"GenSSS is fitted with K = 1..{len(sweep)} terms here; got K={K}")
        return dict(sweep[K - 1])
    data = comparison_data(name, sc)
    key = {"kind": "comparison.eval", "method": method, "data": dkey(name, sc),
           "params": method_kwargs(method, sc, params)}

    def compute():
        return evaluate(fit_representation(name, method, sc, **params), data)

    return cached_json(key, limited(sc, compute), name=f"{name}-{method}-eval", scale=sc)


def geometry_here(name: str, sc: str) -> tuple[int, int, int]:
    """(W, H, k) of :func:`comparison_data` from the recipe, without building the data."""
    from ...synth.recipes import recipe, scaled_geometry

    g = scaled_geometry(recipe(name), sc)
    c = comparison_settings(sc)["crop"]
    W, H = g["width"], g["height"]
    if c is not None and not (c >= W and c >= H):
        W, H = min(c, W), min(c, H)
    return W, H, g["kernel"]


def blend_at_budget(name: str, sc: str, K: int) -> dict:
    """Profile blending's ``n_bases`` and ``subset`` whose storage on the data fitted here
    matches GenSSS with ``K`` terms (:func:`gensss.baselines.budget.match_storage`), with
    the match's ``rule`` and ``rel_gap``."""
    from ...baselines.budget import match_storage

    d = comparison_data(name, sc)
    m = match_storage("blend", d, gensss_bytes(d.width, d.height, d.kernel, K))
    return {"params": {"n_bases": m.params["n_bases"], "subset": m.params["subset"]},
            "rule": m.rule, "rel_gap": m.rel_gap}


def screen_settings(method: str, sc: str) -> dict:
    """The settings' ``best_screen`` solver settings of ``method`` (quick fits that rank
    candidate sizes), or {} where there are none or they are the chapter's own settings
    already (then the quick fits would be the chapter's fits under another file name)."""
    scr = dict(comparison_settings(sc)["best_screen"].get(method, {}))
    own = method_kwargs(method, sc, {})
    return {} if all(own.get(k) == v for k, v in scr.items()) else scr


def best_at_budget(name: str, method: str, sc: str, budget: int, **fixed) -> dict:
    """``method`` at its best at ``budget`` bytes on material ``name``, as the paper fitted its
    baselines ("we minimize the RMSE"): the counterpart of
    :func:`gensss.baselines.budget.best_at_budget` whose fits and evaluations go through the
    result cache. Every setting of :func:`gensss.baselines.budget.candidate_grid` (within
    5 % of the budget; NMF: ranks and cluster counts, at most the comparison settings'
    ``best_sizes`` ranks and ``best_per_size`` cluster counts each) fitted and evaluated
    through the result cache, the lowest RMSE kept. Where nothing is within 5 %, the one
    setting of :func:`gensss.baselines.budget.match_storage` (the largest below). The
    candidates are compared with the settings' ``best_screen`` solver settings where the
    method has them (NMF: a looser tolerance, 10x fewer sweeps), and the winner is then
    fitted and evaluated with the chapter's own settings: the choice costs a few quick fits,
    the result is as converged as every other fit.

    Returns ``{"params", "eval" (:func:`evaluate` of the best, with the chapter's
    settings), "rel_gap", "rule", "table" (one row per setting tried: params, rmse (as
    screened), bytes, rel_gap)}``.
    """
    from ...baselines.budget import candidate_grid

    s = comparison_settings(sc)
    d = comparison_data(name, sc)
    grid, rule = candidate_grid(method, d, budget, per_size=s["best_per_size"],
                                n_sizes=s["best_sizes"], **fixed)
    screen = screen_settings(method, sc) if len(grid) > 1 else {}
    table = []
    for p in grid:
        e = evaluated(name, method, sc, **p, **screen)
        table.append({"params": dict(p), "rmse": e["rmse"], "bytes": e["bytes"],
                      "rel_gap": e["bytes"] / budget - 1.0, "seconds": e["seconds"]})
    best = min(table, key=lambda r: r["rmse"])
    return {"params": best["params"], "eval": evaluated(name, method, sc, **best["params"]),
            "rel_gap": best["rel_gap"], "rule": rule, "table": table, "screen": screen}


def nmf_rank_at_paper_geometry(name: str, K: int = 5, n_clusters: int = 8):
    """The NMF rank whose storage matches GenSSS with ``K`` terms at the paper's geometry of
    ``name`` (:func:`gensss.baselines.budget.match_storage`), a Match."""
    from ...baselines.budget import match_storage

    W, H, k = GEOMETRY[name]
    return match_storage("nmf", (W, H, k), gensss_bytes(W, H, k, K), n_clusters=n_clusters)


def cheapest(points, target: float, x: str = "bytes") -> dict | None:
    """The point with the smallest ``x`` among those with RMSE <= ``target`` (ties: the
    lower RMSE), or None: what reaching that accuracy costs at the least."""
    ok = _reaching(points, target, x)
    return min(ok, key=lambda p: (p[x], p["rmse"])) if ok else None


def cheapest_in_time(points, target: float) -> list[dict]:
    """The methods whose fit reaching RMSE <= ``target`` is not told apart from the least
    fit time: those whose fastest round (``seconds``) is at most the slowest round
    (``seconds_max``; a single run: its ``seconds``) of the fastest point, each at its tied
    setting of least storage (bytes are exact, seconds are not: GenSSS K = 5..14 of one
    nested fit are not told apart by their seconds), sorted by method. One point where the
    least time is clear; [] where none reaches the target."""
    ok = _reaching(points, target, "seconds")
    if not ok:
        return []
    best = min(ok, key=lambda p: p["seconds"])
    top = best.get("seconds_max", best["seconds"])
    per: dict = {}
    for p in sorted(ok, key=lambda p: (p["bytes"], p["label"])):
        if p["seconds"] <= top:
            per.setdefault(p["method"], p)
    return [per[m] for m in sorted(per)]


def _reaching(points, target: float, x: str) -> list[dict]:
    return [p for p in points if np.isfinite(p[x]) and np.isfinite(p["rmse"])
            and p["rmse"] <= target]
