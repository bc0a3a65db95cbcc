"""Chapter "The method on one material": the data, its transformation, the GA, the K sweep,
and the stages of the paper's Figs 1, 5 and 6 from that one fit.

- :func:`run_method` -- the chapter's fit and what its first figures plot;
- :func:`stages` -- the framework (Fig. 1), the rank-1 step (Fig. 5) and the error-modeling
  chain (Fig. 6) as arrays taken from the same fit, or from a fit of one's own data
  (``stages(data=...)``);
- :func:`k_sweep` -- RMSE, fit time and size of the K-term models nested in a fit.

The fit goes through the result cache (:func:`gensss.experiments.cache.cached_fit`), so the
chapter's functions share one fit per scale (book/01-method.ipynb); one's own data given to
:func:`stages` are fitted without it.
"""

from __future__ import annotations

import time

import numpy as np

from ..metrics import model_rmse
from .cache import cached_fit
from .settings import settings

__all__ = ["run_method", "k_sweep", "stages", "method_fit"]


def k_sweep(model, data, Ks) -> dict:
    """RMSE and fit time of the K-term models nested in ``model`` (fitted with max(Ks) terms).

    The fit time of K terms is the search time plus the transformation plus the first K
    rounds, each measured (round j only depends on the rounds before it, so the first K rounds
    of a longer fit are exactly a K-term fit).
    """
    Ks = [int(k) for k in Ks if k <= model.K]
    base = model.fit_seconds - float(model.round_seconds.sum())
    rmse, secs, size = [], [], []
    for k in Ks:
        m = model.truncate(k)
        rmse.append(model_rmse(m, data))
        secs.append(base + float(model.round_seconds[:k].sum()))
        size.append(m.storage_bytes())
    return {"K": np.array(Ks), "rmse": np.array(rmse), "fit_seconds": np.array(secs),
            "storage_bytes": np.array(size)}


def method_fit(scale: str | None = None, rng: int = 0, transform: int = 14,
               reading: str | None = None):
    """The chapter's material and its GenSSS fit with K_max terms, cached.

    Returns
    -------
    (settings, data, model) : (dict, ScatteringData, GenSSSModel)
        ``settings("method", scale)``; the albedo material
        (:func:`gensss.synth.albedo_material`) of that size; the fit of ``transform`` with
        ``K = min(kmax, N, D)`` terms, from the result cache when it was made before.
    """
    from ..synth import albedo_material

    s = settings("method", scale)
    data = albedo_material(s["width"], s["height"], s["kernel"], rng=rng)
    model = cached_fit(data, scale=s["scale"],
                       K=min(s["kmax"], data.n_texels, data.n_offsets), transform=transform,
                       reading=reading, rng=rng)
    return s, data, model


def run_method(scale: str | None = None, rng: int = 0, transform: int = 14,
               reading: str | None = None) -> dict:
    """Fit GenSSS to the chapter's material (a spatially varying albedo under a homogeneous
    dipole profile) and collect what the chapter shows.

    Returns
    -------
    dict with ``data`` (ScatteringData), ``model`` (GenSSSModel with K_max terms),
    ``channel`` (the channel shown: the one the transformation changes most), ``change``
    (per channel the largest |R'' − R'/max R'|, what the transformation does beyond the
    normalization), ``transformed`` ((N, D) R'' of that channel),
    ``k_sweep`` (see :func:`k_sweep`), ``scale``, ``seconds`` (of this call: with the fit
    in the result cache, loading it; the fit's own time is ``model.fit_seconds``).
    """
    t0 = time.perf_counter()
    s, data, model = method_fit(scale, rng, transform, reading)
    Ts = [model.transform.forward(np.asarray(data.values[c]), model.genes[c],
                                  radius=data.radius, scale=model.scale[c]) for c in range(3)]
    # the channel the transformation changes most beyond the normalization (G, shown before,
    # came out as the identity: its two panels looked the same)
    change = np.array([float(np.abs(Ts[c] - np.asarray(data.values[c]) / model.scale[c]).max())
                       if model.scale[c] > 0 else 0.0 for c in range(3)])
    c = int(np.argmax(change))
    sweep = k_sweep(model, data, range(1, s["kmax"] + 1))
    return {"data": data, "model": model, "channel": c, "transformed": Ts[c], "change": change,
            "k_sweep": sweep, "scale": s["scale"], "seconds": time.perf_counter() - t0}


def stages(scale: str | None = None, rng: int = 0, transform: int = 14,
           reading: str | None = None, K: int = 5, channel: int = 1, *,
           data=None, model=None) -> dict:
    """Every stage of the method on the chapter's material, from its one cached fit
    (:func:`method_fit`), or on one's own data (``data=``): the paper's Fig. 1
    (framework), Fig. 5 (the rank-1 step) and Fig. 6 (the error-modeling chain) as data,
    for :func:`gensss.plots.framework`, :func:`~gensss.plots.rank1_step` and
    :func:`~gensss.plots.error_chain`.

    Parameters
    ----------
    scale, rng, transform, reading :
        The chapter's scale and its fit's arguments (:func:`method_fit`). With ``data``,
        ``scale`` must be left out (one's own data are at no scale; a figure's badge takes
        ``scale=``) and ``rng``, ``transform``, ``reading`` are the fit's, unless ``model``
        is given.
    K : int
        Terms shown (Table 2 uses K = 5 on every material); the model is the K-term
        truncation of the chapter's K_max fit (or of ``model``), which is exactly a K-term
        fit.
    channel : int
        The colour channel whose matrices, terms and residuals are returned (1: green).
    data : ScatteringData, optional
        One's own data instead of the chapter's material. They are fitted here with K terms
        (:func:`gensss.fit.fit`, not through the result cache: nothing is written), unless
        ``model`` is given.
    model : GenSSSModel, optional
        A fit of ``data`` (same width, height and kernel) with at least K terms, to show
        instead of fitting again.

    Returns
    -------
    dict with
        ``scale`` (the chapter's; None for ``data``), ``data``, ``model`` (the K-term
        GenSSSModel), ``channel``, ``K``,
        ``width``, ``height``, ``kernel``;
        ``measured`` : (N, D) R'(x_i, d) of the channel;
        ``transformed`` : (N, D) R''(x_i, d), the channel after the GA's transformation;
        ``genes``, ``gene_names``, ``transform`` (its name), ``history`` (the GA's runs:
        ``best`` and ``mean`` fitness per generation, ``seconds``);
        ``f`` : (K, H, W) f_j(x_i) as images over the sample (unit vectors);
        ``h`` : (K, k, k) h_j(d) = s_j v_j as k × k images (d = 0 at the centre);
        ``s`` : (K,) s_j = ||h_j||, the singular value of round j; ``v`` : (K, k, k) v_j;
        ``residuals`` : (K, N, D) float32, e_j = R'' − Σ_{l≤j} f_l h_l (transformed domain);
        ``rmse_transformed`` : (K + 1,) ||e_j|| / sqrt(N D) for j = 0..K (e_0 = R'');
        ``rmse`` : (K,) RMSE over all 3 N D entries in the original domain of the j-term
        model, j = 1..K (the model's RMSE at K = j);
        ``reconstruction`` : (N, D) the K-term model of the channel (original domain);
        ``albedo`` : (3, H, W) Σ_d R'(x_i, d); ``albedo_after`` : (K, 3, H, W) the same
        of the j-term model.

    Notes
    -----
    Round j fits the best rank-1 approximation f_j s_j v_j^T of the residual e_{j-1}
    (f_j, v_j unit vectors), so ||e_j||² = ||e_{j-1}||² − s_j²: the transformed-domain
    error never grows. In the original domain the model is T^{-1}(Σ_{l≤j} f_l h_l), where
    that holds only approximately (T^{-1} is non-linear and clipped at 0).
    """
    if channel not in (0, 1, 2):
        raise ValueError(f"channel must be 0, 1 or 2 (R, G, B); got {channel!r}")
    if data is None:
        if model is not None:
            raise ValueError("model: pass the data it was fitted to as data= (without data, "
                             "stages shows the chapter's own fit)")
        s, data, full = method_fit(scale, rng, transform, reading)
        return _stages(data, full, K, channel, s["scale"], "the chapter's fit")
    from ..data import ScatteringData

    if not isinstance(data, ScatteringData):
        raise TypeError(f"data must be a gensss.ScatteringData, got {type(data).__name__}")
    if scale is not None:
        raise ValueError(f"scale={scale!r} with data=: a scale names the chapter's material, "
                         "not one's own data; leave it out (a figure's badge takes scale=)")
    if model is None:
        from ..fit import fit

        return _stages(data, fit(data, K=K, transform=transform, reading=reading, rng=rng),
                       K, channel, None, "the fit")
    from ..model import GenSSSModel

    if not isinstance(model, GenSSSModel):
        raise TypeError(f"model must be a gensss GenSSSModel, got {type(model).__name__}")
    if (model.width, model.height, model.kernel) != (data.width, data.height, data.kernel):
        raise ValueError(f"model: fitted to {model.width} x {model.height} texels, kernel "
                         f"{model.kernel}, not to data of {data.width} x {data.height}, "
                         f"kernel {data.kernel}")
    return _stages(data, model, K, channel, None, "the model")


def _stages(data, full, K, channel: int, scale: str | None, who: str) -> dict:
    """:func:`stages` of ``data`` and its fit ``full`` (``who`` names it in errors)."""
    K = int(K)
    if not 1 <= K <= full.K:
        raise ValueError(f"K: {who} has 1..{full.K} terms; got K={K}")
    model = full.truncate(K)
    W, H, k = data.width, data.height, data.kernel
    N, D, r = data.n_texels, data.n_offsets, data.radius
    c = channel
    rmse_sse = np.zeros(K)
    alb_after = np.zeros((K, 3, H, W))
    res = np.zeros((K, N, D), dtype=np.float32)
    rmse_t = np.zeros(K + 1)
    for ch in range(3):
        ref = np.asarray(data.values[ch], dtype=np.float64)
        Rt = np.asarray(model.transform.forward(ref, model.genes[ch], radius=r,
                                                scale=model.scale[ch]))
        if ch == c:
            measured, transformed = ref, Rt
            rmse_t[0] = np.sqrt(np.mean(Rt ** 2))
        T = np.zeros((N, D))
        for j in range(K):
            T += np.outer(model.F[ch, j], model.H[ch, j])
            rec = np.asarray(model.transform.inverse(T, model.genes[ch], radius=r,
                                                     scale=model.scale[ch]))
            rmse_sse[j] += float(((rec - ref) ** 2).sum())
            alb_after[j, ch] = rec.sum(axis=1).reshape(H, W)
            if ch == c:
                e = Rt - T
                res[j] = e
                rmse_t[j + 1] = np.sqrt(np.mean(e ** 2))
                if j == K - 1:
                    reconstruction = rec
    hc = model.H[c]
    sv = np.linalg.norm(hc, axis=1)
    v = np.divide(hc, sv[:, None], out=np.zeros_like(hc), where=sv[:, None] > 0)
    return {"scale": scale, "data": data, "model": model, "channel": c, "K": K,
            "width": W, "height": H, "kernel": k,
            "measured": measured, "transformed": transformed,
            "genes": model.genes[c].copy(), "gene_names": tuple(model.transform.gene_names),
            "transform": model.transform.name, "formula": model.transform.formula,
            "history": model.history,
            "f": model.F[c].reshape(K, H, W), "h": hc.reshape(K, k, k), "s": sv,
            "v": v.reshape(K, k, k), "residuals": res, "rmse_transformed": rmse_t,
            "rmse": np.sqrt(rmse_sse / (3 * N * D)), "reconstruction": reconstruction,
            "albedo": data.albedo(), "albedo_after": alb_after}
