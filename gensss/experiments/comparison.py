"""Chapters 6-11: GenSSS against SVD, Tucker, NMF (Peers et al.), SubEdit and the homogeneous
conversion, at equal storage, with what each accuracy step costs.

One function per paper figure or table, each returning plain arrays and numbers:

- :func:`fig7` -- Tucker (T = 20, PD = 7 and T = 30, PD = 4) against SVD K = 15 + ID 14.
- :func:`fig8` -- NMF (Peers et al.) against GenSSS at equal storage (budget.py).
- :func:`rank1_vs_svd` -- K rounds of rank-1 SVD against numpy's truncated SVD.
- :func:`k_sweep` -- Fig. 9a/c: RMSE, CR and fit time against K = 1..20 per material.
- :func:`responses` -- Figs 13 and 15: measured and modelled responses at marked texels.
- :func:`table3` -- Table 3: storage at comparable accuracy, beside the paper's.
- :func:`homogeneous` -- Fig. 16: the homogeneous conversion's error, size and CR.
- :func:`accuracy_cost` -- every representation and size as (storage, seconds, RMSE).

Every fit goes through the result cache (:mod:`gensss.experiments.cache`): each
(material, method, size) is fitted once per scale and reused by every chapter. GenSSS is
fitted once per material with ``K = K_max`` terms; smaller K are exact truncations.

Scale settings are in :data:`SETTINGS`; ``paper`` scale uses the full data and the
solvers' defaults. ``standard`` scale is sized so that the six chapters build from a cold
result cache in under 15 minutes on the book machine's two shared CPU cores (measured:
12 min 14 s wall, peak RSS 1.9 GB, for ``book/build.py --chapters 06-baselines ...
11-cost --force`` with ``GENSSS_RESULT_CACHE`` empty; the standard data built beforehand
in 40 s), and pays for it as follows:

- a centre crop of each material, ``crop`` = 48 texels a side, the kernel unchanged
  (k = 35 or 39). Responses whose exit texel leaves the crop are zero, as at any sample
  edge, but there are many more of them: 33-36 % of the entries against 7-17 % on the
  paper's samples (:func:`cut_fraction`). SubEdit knows where a sample ends, the
  factorizations must fit those zeros, and per-kernel storage (NMF's cluster profiles,
  the homogeneous g(d), GenSSS's h_j) weighs more on a small sample. So every evaluation
  also reports the RMSE over the interior texels (:func:`interior_rows`), Fig. 8 and
  Fig. 15 match NMF's storage at the paper's geometry, and Table 3 gives its ratios at the
  paper's geometry too. The full standard data (up to 139 x 139 texels) would multiply
  every fit's cost by up to 8.
- the GA on 128 rows for at most 40 generations (MATLAB's rules allow 200, stopping after
  a 50-generation stall);
- Tucker's HOOI for 20 iterations; NMF's HALS for 40 sweeps with one k-means start (not
  converged: on the blue-wax crop at rank 4 the RMSE was 1.12e-4, 9.9e-5 and 8.8e-5 after
  15, 30 and 60 sweeps); SubEdit's CG to a relative residual of 1e-6 instead of 1e-9
  (the RMSE agrees to four digits, at half the iterations);
- BLAS and torch on one thread (:func:`_threads`): with another process on the two
  cores, two threads made Tucker and GenSSS fits 5-7x slower.

NMF dominates the cost (about 60 % of the fit time: ranks 1-4 on five materials).
"""

from __future__ import annotations

import contextlib
import hashlib
import time
from functools import lru_cache
from pathlib import Path

import numpy as np

from .. import scale as _scale
from ..data import ScatteringData
from ..metrics import model_rmse, pareto_front, psnr
from ..storage import gensss_bytes, homogeneous_bytes, measured_bytes
from . import ledger as _ledger
from .cache import cached, cached_fit, cached_json, data_key

__all__ = ["SETTINGS", "FIG7", "FIG8", "TABLE3", "FIG13", "FIG15", "ALL", "PAPER_GEOMETRY",
           "PAPER_TABLE3", "PAPER_FIG14_RMSE", "PAPER_FIG16_CR", "settings", "settings_note",
           "crop", "comparison_data", "nmf_rank_at_paper_geometry", "pareto_front", "cheapest",
           "cut_fraction", "interior_rows",
           "fit_representation", "evaluate", "fig7", "fig8", "rank1_vs_svd", "k_sweep",
           "responses", "table3", "homogeneous", "accuracy_cost"]

ALL = ("chessboard_4x4", "chessboard_8x8", "marble_closeup", "veined_marble",
       "artificial_stone", "blue_wax", "jade", "yellow_wax")
#: Fig. 7's materials (the text names them on the bar chart).
FIG7 = ("chessboard_4x4", "chessboard_8x8", "marble_closeup", "veined_marble")
#: Fig. 8's materials are lost with the figure; these are Fig. 14's (NMF at equal storage).
FIG8 = ("blue_wax", "chessboard_4x4", "chessboard_8x8", "yellow_wax")
#: Table 3's materials.
TABLE3 = ("blue_wax", "chessboard_4x4", "jade", "yellow_wax")
#: Fig. 13 (SubEdit responses; the text names blue and yellow wax) and Fig. 15 (Peers et al.).
FIG13 = ("blue_wax", "yellow_wax")
FIG15 = ("chessboard_4x4", "chessboard_8x8")

#: The paper's geometry (W, H, k) per material (Table 2).
PAPER_GEOMETRY = {"chessboard_4x4": (277, 277, 39), "chessboard_8x8": (222, 222, 39),
                  "marble_closeup": (128, 128, 39), "veined_marble": (213, 211, 39),
                  "artificial_stone": (108, 108, 35), "blue_wax": (88, 232, 35),
                  "jade": (260, 260, 35), "yellow_wax": (110, 110, 39)}
#: Table 3 (MB): Peers et al., SubEdit, GenSSS K = 5.
PAPER_TABLE3 = {"blue_wax": (8.29, 5.61, 2.48), "chessboard_4x4": (38.07, 21.08, 8.96),
                "jade": (25.6, 18.57, 7.88), "yellow_wax": (6.1, 3.60, 1.56)}
PAPER_TABLE3_RATIOS = {"subedit": 2.32, "nmf": 3.71}
#: Fig. 14's rendered-image RMSE (NMF-based model, GenSSS K = 5) at equal data sizes.
PAPER_FIG14_RMSE = {"blue_wax": (0.037, 0.019), "chessboard_4x4": (0.030, 0.023),
                    "chessboard_8x8": (0.047, 0.042), "yellow_wax": (0.034, 0.023)}
#: Fig. 16's compression ratios (1/x) of the homogeneous model.
PAPER_FIG16_CR = {"artificial_stone": 11650, "blue_wax": 20391, "chessboard_4x4": 76653,
                  "chessboard_8x8": 49235, "jade": 67517, "yellow_wax": 12088}

_COMMON = dict(kmax=20, svd_K=(1, 2, 5, 10, 15), tucker=((20, 7), (30, 4)),
               nmf_ranks=(1, 2, 4), subedit_samples=(4, 8, 12), n_clusters=8, rng=0,
               gensss_K_fig13=10)
SETTINGS = {
    "smoke": dict(_COMMON, crop=None, search_rows=256, ga_options={"max_generations": 30},
                  tucker_kw={"n_iter_max": 20}, nmf_kw={"n_iter_max": 60, "n_init": 1},
                  subedit_kw={}, pareto=TABLE3, threads=1),
    "standard": dict(_COMMON, crop=48, search_rows=128, ga_options={"max_generations": 40},
                     tucker_kw={"n_iter_max": 20}, nmf_kw={"n_iter_max": 40, "n_init": 1},
                     subedit_kw={"tol": 1e-6}, pareto=TABLE3, threads=1),
    "paper": dict(_COMMON, crop=None, search_rows=1024, ga_options=None, tucker_kw={},
                  nmf_kw={}, subedit_kw={}, pareto=ALL, threads=None),
}

METHOD_LABELS = {"gensss": "GenSSS", "svd": "SVD", "tucker": "Tucker", "nmf": "Peers et al.",
                 "subedit": "SubEdit", "homogeneous": "homogeneous"}


def settings(scale: str | None = None) -> dict:
    """The settings of :data:`SETTINGS` at ``scale`` (a copy), with ``scale`` added."""
    sc = _scale.current(scale)
    return dict(SETTINGS[sc], scale=sc)


def settings_note(scale: str | None = None) -> str:
    """One Markdown paragraph: what data and solver settings the comparison uses at
    ``scale`` (the chapters print it, so a reader knows what a number was computed on)."""
    s = settings(scale)
    ga = (s["ga_options"] or {}).get("max_generations")
    crop = (f"the centre {s['crop']} × {s['crop']} texels of each material (fewer where it "
            "is narrower; kernel unchanged; responses that leave the crop are zero, as at "
            "any sample edge)"
            if s["crop"] else "each material's full data at this scale")
    tk = s["tucker_kw"].get("n_iter_max")
    nk = s["nmf_kw"]
    cuts = [cut_fraction(*_geometry_here(n, s["scale"])) for n in ALL]
    paper = [cut_fraction(*PAPER_GEOMETRY[n]) for n in ALL]
    return (f"Scale **{s['scale']}**: every comparison runs on {crop}. GenSSS: transformation "
            f"14, one fit of K = {s['kmax']} terms per material (smaller K are its exact "
            f"truncations), GA on {s['search_rows']} random rows, "
            + (f"capped at {ga} generations" if ga else "MATLAB's stopping rules")
            + ". Tucker: HOOI, " + (f"{tk} iterations" if tk else "the solver's defaults")
            + f". Peers et al.: {s['n_clusters']} k-means clusters, HALS NMF"
            + (f" with {nk['n_iter_max']} sweeps, {nk['n_init']} k-means start"
               if nk else " with the solver's defaults")
            + ". SubEdit: CG to a relative residual of "
            + f"{s['subedit_kw'].get('tol', 1e-9):g}"
            + (f". Every fit runs on {s['threads']} thread(s), so that fit times compare "
               "across methods and suffer less from other processes on the machine"
               if s["threads"] else "")
            + ". RMSE is over all 3·N·D entries of R'(x_i, d); storage counts every scalar "
            f"as a double, as the paper does. {100 * min(cuts):.0f}–{100 * max(cuts):.0f} % of "
            "the entries here have their exit texel outside the sample, and so are zero, "
            f"against {100 * min(paper):.0f}–{100 * max(paper):.0f} % on the paper's samples: "
            "SubEdit knows where the sample ends, the factorizations must fit those zeros, "
            "so tables also give the RMSE over the interior texels (whole kernel inside)."
            + (" These settings keep the six comparison chapters within 15 minutes on two "
               "shared CPU cores; paper scale uses the full data and the solvers' defaults "
               "(the trade-offs are listed in `gensss.experiments.comparison`)."
               if s["scale"] == "standard" else ""))


# --------------------------------------------------------------------------- data and fits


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
    d = data.offsets
    ly, lx = np.divmod(np.arange(cw * ch), cw)
    oy, ox = ly[:, None] + d[None, :, 0], lx[:, None] + d[None, :, 1]
    v *= ((oy >= 0) & (oy < ch) & (ox >= 0) & (ox < cw))[None]
    meta = dict(getattr(data, "meta", {}) or {})
    meta["crop"] = {"x0": int(x0), "y0": int(y0), "width": cw, "height": ch,
                    "of": [W, H]}
    return ScatteringData(v, width=cw, height=ch, kernel=data.kernel, pitch_mm=data.pitch_mm,
                          name=data.name, meta=meta)


def cut_fraction(width: int, height: int, kernel: int) -> float:
    """The fraction of the W·H·k² entries R'(x_i, d) whose exit texel x_i + d lies outside
    the sample (zeros: no material there). The mask is a product of a row and a column
    mask, so the count is exact: 1 − (v_x / (W k)) (v_y / (H k)) with v_x the number of
    (x, dx) pairs inside."""
    r = kernel // 2

    def inside(n):
        x = np.arange(n)[:, None] + np.arange(-r, r + 1)[None, :]
        return int(((x >= 0) & (x < n)).sum())

    return 1.0 - inside(width) / (width * kernel) * inside(height) / (height * kernel)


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
    scale; see :data:`SETTINGS`)."""
    from ..synth import load_material

    sc = _scale.current(scale)
    return crop(load_material(name, sc, progress=False), SETTINGS[sc]["crop"])


@lru_cache(maxsize=1)
def _baseline_source() -> str:
    """Hash of the baselines' source: the cache's code version covers gensss/*.py only."""
    h = hashlib.sha256()
    for p in sorted((Path(__file__).resolve().parents[1] / "baselines").glob("*.py")):
        h.update(p.name.encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:16]


@lru_cache(maxsize=32)
def _dkey(name: str, sc: str) -> str:
    """:func:`gensss.experiments.cache.data_key` of a material's comparison data, once."""
    return data_key(comparison_data(name, sc))


@contextlib.contextmanager
def _threads(sc: str):
    """Run BLAS (threadpoolctl) and torch on ``SETTINGS[sc]["threads"]`` threads (None: as
    they are). On the two shared cores of the book machine one thread avoids the
    oversubscription that made fits 3-7x slower whenever another process ran (measured with
    a benchmark running beside: Tucker T = 30 on a 48 x 48 crop 8.4 s on one thread against
    61 s on two; a GenSSS K = 20 fit 4.6 s against 26 s)."""
    from ..factor import limit_threads

    with limit_threads(SETTINGS[sc].get("threads"), blas=True):
        yield


def _limited(sc: str, fn):
    """``fn`` run under :func:`_threads` (for the compute callables of the cache)."""
    def run():
        with _threads(sc):
            return fn()
    return run


def _gensss_kwargs(sc: str) -> dict:
    s = SETTINGS[sc]
    return dict(K=s["kmax"], transform=14, rng=s["rng"], search_rows=s["search_rows"],
                ga_options=s["ga_options"])


def _method_kwargs(method: str, sc: str, params: dict) -> dict:
    s = SETTINGS[sc]
    if method == "tucker":
        return {**s["tucker_kw"], **params}
    if method == "nmf":
        return {"n_clusters": s["n_clusters"], "rng": s["rng"], **s["nmf_kw"], **params}
    if method == "subedit":
        return {**s["subedit_kw"], **params}
    return dict(params)


def fit_representation(name: str, method: str, scale: str | None = None, **params):
    """The cached fit of ``method`` to material ``name`` at ``scale``.

    Parameters
    ----------
    name : str
        Material (see :data:`ALL`).
    method : {'gensss', 'svd', 'tucker', 'nmf', 'subedit', 'homogeneous'}
    **params
        The size parameter: ``K`` (gensss, svd), ``rank`` and ``degree`` (tucker), ``rank``
        (nmf), ``n_samples`` (subedit). Solver settings come from :data:`SETTINGS`.

    Returns
    -------
    A representation (``reconstruct``, ``storage_bytes``, ``fit_seconds``). For GenSSS, the
    K-term truncation of the cached K_max fit (its ``fit_seconds`` are the search plus the
    first K rounds).
    """
    from .. import baselines
    from ..model import load_model

    sc = _scale.current(scale)
    data = comparison_data(name, sc)
    if method == "gensss":
        with _threads(sc):
            m = cached_fit(data, scale=sc, **_gensss_kwargs(sc))
        K = int(params.get("K", m.K))
        return m if K == m.K else m.truncate(K)
    kw = _method_kwargs(method, sc, params)
    key = {"kind": f"comparison.{method}", "data": _dkey(name, sc), "params": kw,
           "baselines": _baseline_source()}
    tag = "-".join(f"{k}{v}" for k, v in sorted(params.items()))
    return cached(key, _limited(sc, lambda: baselines.fit(method, data, **kw)),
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


def _gensss_sweep(name: str, sc: str) -> list[dict]:
    """:func:`evaluate` of GenSSS at every K = 1..K_max, from the one K_max fit, cached.

    The truncation to K terms is T_K = sum_{j<=K} f_j h_j per channel, so the K errors come
    from one pass over the rows, adding a term at a time (the inverse transformation is
    applied once per K); the same numbers as ``evaluate(model.truncate(K), data)`` up to
    the order of the floating-point sums.
    """
    data = comparison_data(name, sc)
    key = {"kind": "comparison.gensss-sweep", "version": 2, "data": _dkey(name, sc),
           "gensss": _gensss_kwargs(sc)}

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

    return cached_json(key, _limited(sc, compute), name=f"{name}-gensss-sweep", scale=sc)


def _evaluated(name: str, method: str, sc: str, **params) -> dict:
    """:func:`evaluate` of a cached fit, itself cached (the RMSE of a large model costs a
    full reconstruction). GenSSS comes from :func:`_gensss_sweep`."""
    if method == "gensss":
        sweep = _gensss_sweep(name, sc)
        K = int(params.get("K", len(sweep)))
        if not 1 <= K <= len(sweep):
            raise ValueError(f"GenSSS is fitted with K = 1..{len(sweep)} terms here; got K={K}")
        return dict(sweep[K - 1])
    data = comparison_data(name, sc)
    key = {"kind": "comparison.eval", "version": 2, "method": method, "data": _dkey(name, sc),
           "params": _method_kwargs(method, sc, params),
           "gensss": _gensss_kwargs(sc) if method == "gensss" else None,
           "baselines": _baseline_source()}

    def compute():
        return evaluate(fit_representation(name, method, sc, **params), data)

    return cached_json(key, _limited(sc, compute), name=f"{name}-{method}-eval", scale=sc)


def _geometry_here(name: str, sc: str) -> tuple[int, int, int]:
    """(W, H, k) of :func:`comparison_data` from the recipe, without building the data."""
    from ..synth.recipes import recipe, scaled_geometry

    g = scaled_geometry(recipe(name), sc)
    c = SETTINGS[sc]["crop"]
    W, H = g["width"], g["height"]
    if c is not None and not (c >= W and c >= H):
        W, H = min(c, W), min(c, H)
    return W, H, g["kernel"]


# --------------------------------------------------------------------------- Figs 7, 8


def fig7(scale: str | None = None, materials=FIG7) -> dict:
    """Fig. 7: RMSE of Tucker (T = 20, PD = 7), Tucker (T = 30, PD = 4) and SVD K = 15 +
    ID 14 (GenSSS K = 15) per material, with their storage and fit seconds.

    Returns ``{"scale", "materials", "labels", "rmse", "rmse_interior", "bytes", "seconds",
    "rel_gap", "paper_bytes"}`` with arrays of shape (n_materials, 3) (``rmse_interior``:
    see :func:`evaluate`); ``rel_gap`` is each method's
    storage relative to GenSSS K = 15's, minus 1 (the paper's "nearly equal storage");
    ``paper_bytes`` the three storages at the paper's geometry (storage formulas).
    """
    from ..baselines.tucker import tucker_bytes

    sc = _scale.current(scale)
    s = SETTINGS[sc]
    labels = [f"Tucker (T = {T}, PD = {P})" for T, P in s["tucker"]] + \
        ["SVD (K = 15) + transformation ID 14"]
    out = {k: np.zeros((len(materials), len(labels)))
           for k in ("rmse", "bytes", "seconds", "rmse_interior")}
    for i, n in enumerate(materials):
        evs = [_evaluated(n, "tucker", sc, rank=T, degree=P) for T, P in s["tucker"]]
        evs.append(_evaluated(n, "gensss", sc, K=15))
        for j, e in enumerate(evs):
            for k in out:
                out[k][i, j] = e[k]
    out["rel_gap"] = out["bytes"] / out["bytes"][:, -1:] - 1.0
    out["paper_bytes"] = np.array([
        [tucker_bytes(*PAPER_GEOMETRY[n], T, P) for T, P in s["tucker"]]
        + [gensss_bytes(*PAPER_GEOMETRY[n], 15)] for n in materials], dtype=np.int64)
    return {"scale": sc, "materials": list(materials), "labels": labels, **out}


def nmf_rank_at_paper_geometry(name: str, K: int = 5, n_clusters: int = 8):
    """The NMF rank whose storage matches GenSSS with ``K`` terms at the paper's geometry of
    ``name`` (:func:`gensss.baselines.budget.match_storage`), a Match."""
    from ..baselines.budget import match_storage

    W, H, k = PAPER_GEOMETRY[name]
    return match_storage("nmf", (W, H, k), gensss_bytes(W, H, k, K), n_clusters=n_clusters)


def fig8(scale: str | None = None, materials=FIG8, K: int = 5) -> dict:
    """Fig. 8: NMF (Peers et al.) against GenSSS at equal storage.

    The budget is GenSSS's storage at ``K`` terms and the NMF rank is set by
    :func:`gensss.baselines.budget.match_storage` (the closest within 2 %, else the largest
    below), twice: at the geometry of the data fitted here, and at the paper's geometry
    (:data:`PAPER_GEOMETRY`). They differ where the data are cropped: NMF pays
    C·3·k² doubles for its cluster profiles whatever the sample size, which weighs little
    on the paper's samples (W·H ≫ k²) and a lot on a 48 × 48 crop with k = 39, so the rank
    matched here is smaller than the paper's. Both ranks are fitted on the same data.

    Returns ``{"scale", "materials", "labels", "rmse", "rmse_interior", "bytes", "seconds",
    "rank", "rule", "rel_gap", "rank_paper", "rule_paper", "rel_gap_paper"}``: ``rmse``,
    ``rmse_interior``, ``bytes`` and ``seconds`` have shape (n_materials, 3) (NMF at the
    rank matched here, NMF at the rank matched at the paper's geometry, GenSSS);
    ``rel_gap`` is the matched NMF's storage relative to the budget, minus 1, here;
    ``rel_gap_paper`` the same at the paper's geometry.
    """
    from ..baselines.budget import match_storage

    sc = _scale.current(scale)
    s = SETTINGS[sc]
    labels = ["Peers et al. (NMF), equal storage here",
              "Peers et al. (NMF), equal storage at the paper's size", f"GenSSS (K = {K})"]
    out = {k: np.zeros((len(materials), 3))
           for k in ("rmse", "bytes", "seconds", "rmse_interior")}
    ranks, rules, gaps, pranks, prules, pgaps = [], [], [], [], [], []
    for i, n in enumerate(materials):
        d = comparison_data(n, sc)
        m = match_storage("nmf", d, gensss_bytes(d.width, d.height, d.kernel, K),
                          n_clusters=s["n_clusters"])
        mp = nmf_rank_at_paper_geometry(n, K, s["n_clusters"])
        rp = min(mp.params["rank"], d.n_texels, d.n_offsets)
        ranks.append(m.params["rank"])
        rules.append(m.rule)
        gaps.append(m.rel_gap)
        pranks.append(rp)
        prules.append(mp.rule)
        pgaps.append(mp.rel_gap)
        evs = (_evaluated(n, "nmf", sc, rank=m.params["rank"]),
               _evaluated(n, "nmf", sc, rank=rp), _evaluated(n, "gensss", sc, K=K))
        for j, e in enumerate(evs):
            for k in out:
                out[k][i, j] = e[k]
    return {"scale": sc, "materials": list(materials), "labels": labels, "K": K, **out,
            "rank": np.array(ranks), "rule": rules, "rel_gap": np.array(gaps),
            "rank_paper": np.array(pranks), "rule_paper": prules,
            "rel_gap_paper": np.array(pgaps)}


def rank1_vs_svd(scale: str | None = None, name: str = "marble_closeup", K: int = 15,
                 channel: int = 1) -> dict:
    """K rounds of rank-1 SVD on the residual (:func:`gensss.factor.rank1_terms`) against
    the rank-K truncated SVD of LAPACK (numpy), on one channel of the data.

    Returns ``max_abs`` (max |A_rounds − A_svd|), ``relative`` (over max |A|), the
    singular values both ways (``s_rounds`` = ||h_j||, ``s_svd``), ``s_next`` (the
    (K+1)-th singular value: the rank-K truncation is unique when it is below s_K) and the
    seconds each took (cached with the result: they are those of the first run).
    """
    from ..factor import rank1_terms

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

    return cached_json({"kind": "comparison.rank1-vs-svd", "data": _dkey(name, sc), "K": K,
                        "channel": channel}, _limited(sc, compute), name=f"{name}-rank1-vs-svd",
                       scale=sc)


# --------------------------------------------------------------------------- Fig. 9


def k_sweep(scale: str | None = None, materials=ALL) -> dict:
    """Fig. 9a/c plus fit time: per material, RMSE, CR and fit seconds for K = 1..K_max,
    all from one K_max fit (exact truncations).

    Returns ``{"scale", "K", "materials": {name: {"rmse", "cr_inv", "cr_inv_paper",
    "fit_seconds", "search_seconds", "bytes"}}}``; ``cr_inv_paper`` is measured / factored
    at the paper's geometry (the storage formulas), which does not depend on the scale.
    """
    sc = _scale.current(scale)
    kmax = SETTINGS[sc]["kmax"]
    out = {}
    for n in materials:
        ev = _gensss_sweep(n, sc)
        Ks = np.arange(1, len(ev) + 1)
        full = fit_representation(n, "gensss", sc)
        W, H, k = PAPER_GEOMETRY[n]
        out[n] = {"K": Ks, "rmse": np.array([e["rmse"] for e in ev]),
                  "bytes": np.array([e["bytes"] for e in ev]),
                  "cr_inv": np.array([e["cr_inv"] for e in ev]),
                  "fit_seconds": np.array([e["seconds"] for e in ev]),
                  "search_seconds": float(full.search_seconds),
                  "cr_inv_paper": np.array([measured_bytes(W, H, k) / gensss_bytes(W, H, k, int(j))
                                            for j in Ks])}
    return {"scale": sc, "K": np.arange(1, kmax + 1), "materials": out}


# --------------------------------------------------------------------------- Figs 13, 15


def _pick_texels(data: ScatteringData, n_points: int = 4) -> list[tuple[int, int]]:
    """Texels at evenly spaced quantiles of the albedo luminance, as far inside the sample
    as the kernel allows (a response cut by the edge says little about the model)."""
    alb = data.albedo().mean(axis=0)                                  # (H, W)
    H, W = alb.shape
    r = data.kernel // 2
    my, mx = min(r, (H - 1) // 2), min(r, (W - 1) // 2)
    inner = alb[my:H - my, mx:W - mx]
    order = np.argsort(inner.ravel(), kind="stable")
    qs = np.linspace(0, len(order) - 1, n_points).round().astype(int)
    pts = []
    for q in qs:
        y, x = divmod(int(order[q]), inner.shape[1])
        pts.append((x + mx, y + my))
    return pts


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
    from ..baselines.budget import storage_of

    d = comparison_data(name, sc)
    W, H, kp = PAPER_GEOMETRY[name]
    key = {"kind": "comparison.responses", "figure": fig, "data": _dkey(name, sc),
           "n_points": n_points, "baselines": _baseline_source(), "gensss": _gensss_kwargs(sc),
           "methods": [(lab, m, _method_kwargs(m, sc, prm)) for lab, m, prm in meths],
           "version": 2}

    def compute():
        pts = _pick_texels(d, n_points)
        rows = np.array([y * d.width + x for x, y in pts])
        k = d.kernel
        meas = np.asarray(d.values[:, rows], dtype=np.float64)              # (3, P, D)
        p = {"figure": fig, "material": name, "albedo": d.albedo(), "points": pts,
             "measured": meas.transpose(1, 0, 2).reshape(len(pts), 3, k, k),
             "models": {}, "psnr": {}, "bytes": {}, "paper_bytes": {}, "rmse": {},
             "relative_error": {}, "method": {}, "params": {}}
        for label, method, params in meths:
            model = fit_representation(name, method, sc, **params)
            rec = model.reconstruct(rows)
            p["models"][label] = rec.transpose(1, 0, 2).reshape(len(pts), 3, k, k)
            p["psnr"][label] = np.array([psnr(rec[:, i], meas[:, i])
                                         for i in range(len(pts))])
            ev = _evaluated(name, method, sc, **params)
            p["bytes"][label], p["rmse"][label] = ev["bytes"], ev["rmse"]
            kw = {"n_clusters": SETTINGS[sc]["n_clusters"]} if method == "nmf" else {}
            p["paper_bytes"][label] = storage_of(method, (W, H, kp), **params, **kw)
            p["relative_error"][label] = _relative_errors(model, d)
            p["method"][label], p["params"][label] = method, dict(params)
        return p

    p = cached_json(key, _limited(sc, compute), name=f"{name}-responses", scale=sc)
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
    spaced quantiles of the albedo (:func:`_pick_texels`).

    Returns ``{"scale", "panels": [{"figure", "material", "albedo" (3, H, W), "points"
    [(x, y)], "measured" (P, 3, k, k), "models": {label: (P, 3, k, k)}, "psnr": {label:
    (P,)}, "bytes": {label}, "paper_bytes": {label} (the same sizes at the paper's
    geometry), "rmse": {label}, "relative_error": {label: (N,)}, "method": {label},
    "params": {label}}]}``. Each panel is cached.
    """
    sc = _scale.current(scale)
    s = SETTINGS[sc]
    S, K13 = s["subedit_samples"][-1], s["gensss_K_fig13"]
    panels = [_response_panel("Fig. 13", n, sc, n_points,
                              (("SubEdit", "subedit", {"n_samples": S}),
                               (f"GenSSS K = {K13}", "gensss", {"K": K13})))
              for n in fig13]
    for n in fig15:
        d = comparison_data(n, sc)
        r = min(nmf_rank_at_paper_geometry(n, 5, s["n_clusters"]).params["rank"],
                d.n_texels, d.n_offsets)
        panels.append(_response_panel("Fig. 15", n, sc, n_points,
                                      (("Peers et al.", "nmf", {"rank": r}),
                                       ("GenSSS K = 5", "gensss", {"K": 5}))))
    return {"scale": sc, "panels": panels}


# --------------------------------------------------------------------------- Table 3


def _comparable(name: str, method: str, sc: str, target: float, key: str = "rmse") -> dict:
    """The smallest fitted size of ``method`` whose ``key`` (RMSE, or the interior RMSE) is
    at most ``target``; if none reaches it, the largest fitted size (``reached`` False)."""
    s = SETTINGS[sc]
    pname, grid = {"nmf": ("rank", s["nmf_ranks"]),
                   "subedit": ("n_samples", s["subedit_samples"])}[method]
    evs = [(p, _evaluated(name, method, sc, **{pname: p})) for p in grid]
    ok = [(p, e) for p, e in evs if e[key] <= target]
    p, e = min(ok, key=lambda pe: pe[1]["bytes"]) if ok else evs[-1]
    return {"param": pname, "value": int(p), "reached": bool(ok), **e,
            "grid": {int(q): ee[key] for q, ee in evs}}


def table3(scale: str | None = None, materials=TABLE3, K: int = 5) -> dict:
    """Table 3: storage of Peers et al., SubEdit and GenSSS K = 5 at comparable accuracy.

    "Comparable accuracy" is made a rule: for each baseline, the smallest size of its grid
    (:data:`SETTINGS` ``nmf_ranks``, ``subedit_samples``) whose data-space RMSE is at most
    GenSSS K = 5's. Sizes are given at our geometry (measured) and, from the storage
    formulas with the chosen parameters, at the paper's geometry; ratios are baseline /
    GenSSS. Each baseline's entry also holds ``interior``: the same rule on the RMSE over
    the interior texels (:func:`evaluate`), which leaves out the responses cut by the
    sample's edge (many on a crop), and ``mean_ratio_interior_paper_geometry`` its mean.
    Also the paper's fixed SubEdit (12 samples) at paper geometry, which reproduces the
    paper's SubEdit column (13 samples for yellow wax: ``paper_subedit_samples``).
    """
    from ..baselines.nmf import nmf_bytes
    from ..baselines.subedit import subedit_bytes

    sc = _scale.current(scale)
    s = SETTINGS[sc]
    rows = []
    for n in materials:
        g = _evaluated(n, "gensss", sc, K=K)
        W, H, k = PAPER_GEOMETRY[n]
        row = {"material": n, "gensss": g, "paper_mb": dict(zip(
            ("nmf", "subedit", "gensss"), PAPER_TABLE3[n], strict=True)),
            "paper_geometry_bytes": {"gensss": gensss_bytes(W, H, k, K),
                                     "subedit_12": subedit_bytes(W, H, k, 12)},
            # SubEdit's samples per profile implied by the paper's size (12; 13 for yellow wax)
            "paper_subedit_samples": int(round(PAPER_TABLE3[n][1] * 2 ** 20
                                               / subedit_bytes(W, H, k, 1)))}
        for meth in ("nmf", "subedit"):
            c = _comparable(n, meth, sc, g["rmse"])
            ci = _comparable(n, meth, sc, g["rmse_interior"], key="rmse_interior")
            for cc in (c, ci):
                cc["ratio"] = cc["bytes"] / g["bytes"]
                pb = (nmf_bytes(W, H, k, cc["value"], s["n_clusters"]) if meth == "nmf"
                      else subedit_bytes(W, H, k, cc["value"]))
                cc["paper_geometry_bytes"] = pb
                cc["paper_geometry_ratio"] = pb / gensss_bytes(W, H, k, K)
            c["interior"] = ci
            row[meth] = c
        pm = row["paper_mb"]
        row["paper_ratio"] = {"nmf": pm["nmf"] / pm["gensss"],
                              "subedit": pm["subedit"] / pm["gensss"]}
        rows.append(row)
    mean = {m: float(np.mean([r[m]["ratio"] for r in rows])) for m in ("nmf", "subedit")}
    mean_pg = {m: float(np.mean([r[m]["paper_geometry_ratio"] for r in rows]))
               for m in ("nmf", "subedit")}
    mean_paper = {m: float(np.mean([r["paper_ratio"][m] for r in rows]))
                  for m in ("nmf", "subedit")}
    mean_in = {m: float(np.mean([r[m]["interior"]["paper_geometry_ratio"] for r in rows]))
               for m in ("nmf", "subedit")}
    return {"scale": sc, "K": K, "rows": rows, "mean_ratio": mean,
            "mean_ratio_paper_geometry": mean_pg, "mean_ratio_paper_table": mean_paper,
            "mean_ratio_interior_paper_geometry": mean_in,
            "paper_claim": dict(PAPER_TABLE3_RATIOS)}


# --------------------------------------------------------------------------- Fig. 16


def homogeneous(scale: str | None = None, materials=ALL) -> dict:
    """Fig. 16's data side: the homogeneous conversion (Eq. 4) per material.

    Per material: ``rmse_rank1`` (rank-1 SVD of the homogeneous matrix against itself; the
    paper's "RMSE = 0"), ``h1_vs_g``, ``rmse_vs_data`` and ``relative_rmse_vs_data`` (how
    far the homogeneous model is from the heterogeneous data), its size at our and at the
    paper's kernel, and the CR at our and the paper's geometry beside Fig. 16's.
    """
    from ..baselines.homogeneous import fit_homogeneous, homogeneous_report

    sc = _scale.current(scale)
    out = {}
    for n in materials:
        d = comparison_data(n, sc)

        def compute(d=d, n=n):
            rep = homogeneous_report(d, fit_homogeneous(d))
            g5 = _evaluated(n, "gensss", sc, K=5)
            return {**rep, "gensss_k5_rmse": g5["rmse"]}

        rep = cached_json({"kind": "comparison.homogeneous", "data": _dkey(n, sc),
                           "baselines": _baseline_source(), "gensss": _gensss_kwargs(sc)},
                          _limited(sc, compute), name=f"{n}-homogeneous", scale=sc)
        W, H, k = PAPER_GEOMETRY[n]
        b = homogeneous_bytes(d.kernel)
        out[n] = {**rep, "bytes": b, "paper_bytes": homogeneous_bytes(k),
                  "cr_inv": measured_bytes(d.width, d.height, d.kernel) / b,
                  "cr_inv_paper_geometry": measured_bytes(W, H, k) / homogeneous_bytes(k),
                  "paper_cr_inv": PAPER_FIG16_CR.get(n)}
    return {"scale": sc, "materials": out}


# --------------------------------------------------------------------------- accuracy / cost


def accuracy_cost(scale: str | None = None, materials=None) -> dict:
    """Every representation and size as a point (storage, fit seconds, RMSE) per material.

    GenSSS K = 1..K_max (one fit, truncated), plain SVD at ``svd_K``, Tucker at the two
    Fig. 7 settings, Peers et al. at ``nmf_ranks`` and at the rank of Fig. 8 (equal storage
    at the paper's geometry), SubEdit at ``subedit_samples`` and the homogeneous model.
    Returns ``{"scale", "materials": {name: [{"method", "label", "bytes", "seconds",
    "rmse", "cr_inv"}]}}``.
    """
    sc = _scale.current(scale)
    s = SETTINGS[sc]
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
        plan += [("homogeneous", "g(d)", {})]
        pts = []
        for method, label, params in plan:
            e = _evaluated(n, method, sc, **params)
            pts.append({"method": METHOD_LABELS[method], "label": label, **e})
        out[n] = pts
    return {"scale": sc, "materials": out}


def cheapest(points, target: float, x: str = "bytes") -> dict | None:
    """The point with the smallest ``x`` among those with RMSE <= ``target`` (ties: the
    lower RMSE), or None: what reaching that accuracy costs at the least."""
    ok = [p for p in points if np.isfinite(p[x]) and np.isfinite(p["rmse"])
          and p["rmse"] <= target]
    return min(ok, key=lambda p: (p[x], p["rmse"])) if ok else None


# --------------------------------------------------------------------------- claims ledger


def _v(ok: bool) -> str:
    return _ledger.REPRODUCED if ok else _ledger.NOT_REPRODUCED


@_ledger.claim("comparison", order=60)
def _claims(scale: str) -> list[dict]:
    """The comparison chapters' rows of the claims ledger (every number from the functions
    above, so from the result cache when chapters 6-11 ran first)."""
    src = "gensss.experiments.comparison."
    rows = []
    r7 = fig7(scale)
    g7, t7 = r7["rmse"][:, -1], r7["rmse"][:, :-1].min(axis=1)
    wins = g7 < t7
    wins_in = r7["rmse_interior"][:, -1] < r7["rmse_interior"][:, :-1].min(axis=1)
    lost = [n for n, w in zip(r7["materials"], wins, strict=True) if not w]
    rows.append(_ledger.row(
        "Fig. 7: SVD K = 15 + ID 14 is more accurate than Tucker (T = 20, PD = 7; T = 30, "
        "PD = 4) at nearly equal storage", f"lower RMSE on all {len(wins)} materials shown",
        f"lower on {int(wins.sum())}/{len(wins)} (" + ", ".join(
            f"{n}: {g:.3g} vs {t:.3g}" for n, g, t in zip(r7["materials"], g7, t7, strict=True))
        + ")", _v(bool(wins.all())), src + "fig7",
        (f"Tucker is better on {', '.join(lost)}; " if lost else "")
        + f"interior texels only: GenSSS lower on {int(wins_in.sum())}/{len(wins_in)}; "
        + f"data-space RMSE; Tucker storage {100 * r7['rel_gap'][0, 0]:+.0f} % / "
        f"{100 * r7['rel_gap'][0, 1]:+.0f} % of GenSSS's here"))
    r8 = fig8(scale)
    w_here = r8["rmse"][:, 2] < r8["rmse"][:, 0]
    w_paper = r8["rmse"][:, 2] < r8["rmse"][:, 1]
    w_in = r8["rmse_interior"][:, 2] < r8["rmse_interior"][:, 1]
    rows.append(_ledger.row(
        "Fig. 8: GenSSS K = 5 is more accurate than NMF (Peers et al.) at equal storage",
        "lower RMSE", f"lower on {int(w_paper.sum())}/{len(w_paper)} against the NMF rank of "
        "equal storage at the paper's size (" + ", ".join(
            str(int(r)) for r in r8["rank_paper"]) + f"); on {int(w_here.sum())}/"
        f"{len(w_here)} against the rank of equal storage here ("
        + ", ".join(str(int(r)) for r in r8["rank"]) + ")", _v(bool(w_paper.all())),
        src + "fig8", "materials of Fig. 14 (Fig. 8's are lost); data-space RMSE; interior "
        f"texels only: GenSSS lower on {int(w_in.sum())}/{len(w_in)}"))
    e = rank1_vs_svd(scale)
    rows.append(_ledger.row(
        "K rounds of rank-1 SVD equal the rank-K truncated SVD", "equal (theory)",
        f"max |difference| {e['relative']:.1e} of max |A| (K = {e['K']}, {e['material']})",
        _v(e["relative"] < 1e-8), src + "rank1_vs_svd", "tolerance 1e-8 of max |A|"))
    ks = k_sweep(scale)
    up = [n for n, m in ks["materials"].items()
          if np.any(np.diff(m["rmse"]) > 1e-9 * m["rmse"][0])]
    fall = {n: m["rmse"][0] / m["rmse"][-1] for n, m in ks["materials"].items()}
    rows.append(_ledger.row(
        "Fig. 9a: RMSE falls as K grows (K = 1..20)", "decreasing in K",
        f"RMSE(K=1) / RMSE(K={len(ks['K'])}) = {min(fall.values()):.3g}–"
        f"{max(fall.values()):.3g}; " + ("non-increasing on every material" if not up
                                        else "rises somewhere on " + ", ".join(up)),
        _v(not up), src + "k_sweep", "after the inverse transformation the rounds are not "
        "guaranteed to lower the data-space RMSE; tolerance 1e-9 of RMSE(K=1)"))
    cr = {n: m["cr_inv_paper"] for n, m in ks["materials"].items()}
    from .table2 import PAPER as _T2
    cr5 = [abs(cr[n][4] - _T2[n][5]) <= 1.0 for n in cr if n in _T2]
    rows.append(_ledger.row(
        "Fig. 9c: CR falls as K grows; CR at K = 5 as in Table 2", "1/222 … 1/298 at K = 5",
        f"1/{min(c[4] for c in cr.values()):.0f} … 1/{max(c[4] for c in cr.values()):.0f}"
        f" at K = 5 ({sum(cr5)}/{len(cr5)} within ±1 of Table 2)",
        _v(all(cr5) and all(np.all(np.diff(c) < 0) for c in cr.values())), src + "k_sweep",
        "storage formulas at the paper's geometry"))
    t3 = table3(scale)
    for m, lab in (("subedit", "SubEdit"), ("nmf", "Peers et al.")):
        ours, pg = t3["mean_ratio"][m], t3["mean_ratio_paper_geometry"][m]
        paper = t3["paper_claim"][m]
        unreached = [r["material"] for r in t3["rows"] if not r[m]["reached"]]
        note = ("comparable accuracy = smallest size of the grid with RMSE <= GenSSS K = 5's; "
                f"the same sizes at the paper's geometry: {pg:.2f}x; the rule on the interior "
                f"texels, at the paper's geometry: "
                f"{t3['mean_ratio_interior_paper_geometry'][m]:.2f}x")
        if unreached:
            note += f"; never reached on {', '.join(unreached)} (largest size used)"
        smaller = ours > 1.0 and pg > 1.0
        note = (("GenSSS is smaller; " if smaller else "GenSSS is not smaller everywhere; ")
                + "the verdict asks for the paper's factor within 25 % at the paper's "
                "geometry; " + note)
        rows.append(_ledger.row(
            f"Table 3: GenSSS K = 5 is about {paper:.2f}x smaller than {lab} at comparable "
            "quality", f"{paper:.2f}x smaller on average",
            f"{ours:.2f}x here, {pg:.2f}x at the paper's geometry",
            _v(abs(pg / paper - 1) <= 0.25), src + "table3", note))
    h = homogeneous(scale)
    worst = max(v["rmse_rank1"] for v in h["materials"].values())
    rel = [v["relative_rmse_vs_data"] for v in h["materials"].values()]
    rows.append(_ledger.row(
        "Fig. 16: the rank-1 SVD represents the homogeneous data almost exactly",
        "RMSE = 0 for all materials", f"max RMSE {worst:.1e}", _v(worst < 1e-12),
        src + "homogeneous",
        f"the homogeneous model itself is {min(rel):.0%}–{max(rel):.0%} (relative RMSE) from "
        "the heterogeneous data"))
    sizes_ok = all(v["paper_bytes"] == homogeneous_bytes(PAPER_GEOMETRY[n][2])
                   and round(v["paper_bytes"] / 1024) == (29 if PAPER_GEOMETRY[n][2] == 35 else 36)
                   for n, v in h["materials"].items())
    rows.append(_ledger.row("Fig. 16: homogeneous model size", "29 KB (k = 35), 36 KB (k = 39)",
                            f"{homogeneous_bytes(35)} B, {homogeneous_bytes(39)} B (3·k² doubles)",
                            _v(sizes_ok), src + "homogeneous"))
    crs = {n: (v["cr_inv_paper_geometry"], v["paper_cr_inv"]) for n, v in h["materials"].items()
           if v["paper_cr_inv"]}
    dev = {n: a / b - 1 for n, (a, b) in crs.items()}
    rows.append(_ledger.row(
        "Fig. 16: homogeneous compression ratios", ", ".join(
            f"1/{b}" for a, b in crs.values()), ", ".join(f"1/{a:.0f}" for a, b in crs.values()),
        _v(max(abs(x) for x in dev.values()) < 0.005), src + "homogeneous",
        f"W·H at the paper's geometry; within {100 * max(abs(x) for x in dev.values()):.2f} % "
        "of the paper's (it divides rounded sizes)"))
    rs = responses(scale)
    for fig, other in (("Fig. 13", "SubEdit"), ("Fig. 15", "Peers et al.")):
        ps = [p for p in rs["panels"] if p["figure"] == fig]
        wins = tot = 0
        per = []
        for p in ps:
            g = next(k for k in p["psnr"] if k.startswith("GenSSS"))
            w = int(np.sum(p["psnr"][g] > p["psnr"][other]))
            wins += w
            tot += len(p["psnr"][g])
            per.append(f"{p['material']} {w}/{len(p['psnr'][g])}")
        rows.append(_ledger.row(
            f"{fig}: GenSSS models responses more accurately than {other} at comparable size",
            "higher PSNR on every response shown", f"higher on {wins}/{tot} responses ("
            + ", ".join(per) + ")", _v(wins == tot), src + "responses",
            "data space, PSNR per response (peak = the response's maximum); texels at albedo "
            "quantiles"))
    return rows
