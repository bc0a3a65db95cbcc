"""The paper's method diagrams drawn from a real fit: the framework (Fig. 1), the rank-1 step
(Fig. 5) and the error-modeling chain (Fig. 6).

Each helper takes the dict of :func:`gensss.experiments.method.stages` (of the chapter's
material, or of one's own data with ``stages(data=...)``) and draws its arrays only; nothing
is computed here but display scalings. The scale badge names ``scale=`` where given, else
the dict's ``"scale"``: the chapter's, or none for one's own data (``"scale": None``).

Signed quantities (f_j, h_j, v_j, the residuals e_j and the error) use a diverging colour
map symmetric about zero, one scale per panel (its colour bar, title or the ±maximum under
it gives the maximum): linear for f_j, symmetric-log for h_j, v_j, e_j and the error, linear within
:data:`LOG_FLOOR` of the maximum, since their peak at d = 0 is orders of magnitude above
the rest; matrices with more than ``max_rows`` rows show every n-th row, as
:func:`gensss.plots.matrix_image` does.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.colors import LogNorm, Normalize, SymLogNorm
from matplotlib.figure import Figure
from matplotlib.patches import ConnectionPatch
from matplotlib.ticker import MaxNLocator

from ._style import (
    WIDTH,
    _finite,
    _hwc,
    _input_scale,
    _label_log_minors,
    _rc,
    figure,
    scale_badge,
    srgb,
)
from .images import _image_axes, _row_sample

__all__ = ["framework", "rank1_step", "error_chain"]

_DIVERGING = "RdBu_r"
#: Where the symmetric-log colour scale of h_j and e_j turns linear, relative to max |a|.
LOG_FLOOR = 1e-3


def _signed(ax, a: Any, title: str | None = None, *, aspect: str = "equal",
            max_rows: int = 2048, log: bool = False, margin: int = 0):
    """``a`` on a diverging map symmetric about 0, linear or (``log``) symmetric-log with a
    linear part within 1e-3 of the maximum |a| (so a profile's tail and a residual's
    small entries show beside its peak); returns the image. ``margin`` > 0 (an image over
    the sample): the scale is the maximum over the texels at least ``margin`` from every
    edge, those whose whole kernel lies in the sample, and the edge texels saturate (the
    later f_j are largest there, and on the full scale their interior looked blank)."""
    a = _finite(a)
    if a.ndim == 2 and aspect == "auto":
        a, _ = _row_sample(a, max_rows)
    m = float(np.abs(a).max(initial=0.0)) or 1.0
    inner = a[margin:-margin, margin:-margin] if margin and a.ndim == 2 else a[:0]
    if inner.size and float(np.abs(inner).max()) > 0:
        m = float(np.abs(inner).max())
    norm = (SymLogNorm(linthresh=LOG_FLOOR * m, vmin=-m, vmax=m, base=10) if log
            else Normalize(vmin=-m, vmax=m))
    im = ax.imshow(a, cmap=_DIVERGING, norm=norm, aspect=aspect, interpolation="nearest")
    _image_axes(ax, title)
    return im


def _scale_label(ax, im, prefix: str = "") -> None:
    """Under a signed panel, the maximum its colours span (±vmax; the edge texels beyond
    it saturate), after ``prefix``: each panel has its own scale and no colour bar."""
    ax.set_xlabel(f"{prefix}{'; ' if prefix else ''}±{float(im.norm.vmax):.2g}", fontsize=6,
                  labelpad=1)


def _log_matrix(ax, a: Any, title: str | None = None, *, max_rows: int = 2048):
    """A non-negative (N, D) matrix on a log scale from max · 1e-6 (zeros at the floor)."""
    a, _ = _row_sample(_finite(a), max_rows)
    peak = float(a.max(initial=0.0)) or 1.0
    lo = max(peak * 1e-6, np.finfo(float).tiny)
    im = ax.imshow(np.clip(a, lo, None), cmap="magma", aspect="auto",
                   norm=LogNorm(vmin=lo, vmax=max(peak, 10 * lo)), interpolation="nearest")
    _image_axes(ax, title)
    return im


def _arrow(fig, ax_a, ax_b, text: str = "", *, xy_a=(1.0, 0.5), xy_b=(0.0, 0.5),
           rad: float = 0.0):
    """An arrow from ``ax_a`` to ``ax_b`` (axes coordinates), labelled ``text``."""
    con = ConnectionPatch(xyA=xy_a, coordsA=ax_a.transAxes, xyB=xy_b, coordsB=ax_b.transAxes,
                          arrowstyle="-|>", mutation_scale=12, lw=1.2, color="0.25",
                          connectionstyle=f"arc3,rad={rad}", shrinkA=3, shrinkB=3)
    fig.add_artist(con)
    if text:
        # the label sits at the arrow's midpoint, computed at draw time from both axes
        ax_a.annotate(text, xy=xy_a, xycoords=ax_a.transAxes, xytext=(6, 6),
                      textcoords="offset points", fontsize=7, color="0.25",
                      ha="left", va="bottom", annotation_clip=False)
    return con


def _channel_history(st: dict) -> dict:
    hs = st["history"]
    if not hs:
        return {"best": np.array([])}
    return hs[st["channel"]] if len(hs) == 3 else hs[0]


def _check(st: dict) -> None:
    need = ("measured", "transformed", "f", "h", "s", "v", "residuals", "rmse", "K",
            "channel", "albedo", "albedo_after", "reconstruction")
    missing = [k for k in need if k not in st]
    if missing:
        raise ValueError(f"stages: not the dict of gensss.experiments.method.stages "
                         f"(missing {missing})")


def _exposure(albedo: np.ndarray) -> float:
    peak = float(_finite(albedo).max(initial=0.0))
    return 1.0 / peak if 0 < peak < 0.05 else 1.0


def framework(st: dict, *, scale: str | bool | None = None) -> Figure:
    """Fig. 1 from data: R' → (GA-chosen transformation) → R'' → K rank-1 terms → the
    reconstruction and its error.

    Top row: R'(x_i, d) of one channel (log colours), the GA's best fitness per generation,
    R''(x_i, d) after the transformation. Middle rows: f_j(x_i) as H × W images and
    h_j(d) as k × k images, j = 1..K. Bottom row: the reconstruction T^-1(Σ f_j h_j) of the
    channel, its error against R' (signed), and the albedo Σ_d of the data and of the
    model (sRGB).
    """
    _check(st)
    K, c = int(st["K"]), int(st["channel"])
    ch = "RGB"[c]
    ncol = max(K, 4)
    fig, _ = figure(1, 1, width=WIDTH, height=7.4)
    fig.clear()
    with _rc():
        gs = fig.add_gridspec(4, ncol, height_ratios=[1.25, 0.8, 0.8, 1.25])
        top = gs[0, :].subgridspec(1, 3, wspace=0.35)
        a_r = fig.add_subplot(top[0, 0])
        a_ga = fig.add_subplot(top[0, 1])
        a_t = fig.add_subplot(top[0, 2])
        _log_matrix(a_r, st["measured"], f"1. measured $R'(x_i, d)$, {ch}")
        a_r.set_ylabel("$x_i$")
        a_r.set_xlabel("$d$")
        h = _channel_history(st)
        best = np.asarray(h.get("best", []), float)
        # as % above the last generation's best: the fitness itself moved in its 4th digit,
        # its ticks (7.9625, 7.9650 under a squeezed "1e-2") made a 0.08 % drop look large
        last = best[-1] if best.size and np.isfinite(best[-1]) and best[-1] > 0 else None
        a_ga.plot(np.arange(1, best.size + 1), 100 * (best / last - 1) if last else best, "-",
                  color="#1f77b4")
        a_ga.yaxis.set_major_locator(MaxNLocator(3))
        a_ga.set_xlabel("generation")
        a_ga.set_ylabel("best fitness, % above\nthe last generation's" if last
                        else "best fitness", fontsize=7)
        a_ga.tick_params(labelsize=7)
        a_ga.set_title("2. GA: rank-1 RMSE", fontsize=9)
        _log_matrix(a_t, st["transformed"], f"3. transformed $R''$, {ch}")
        a_t.set_xlabel("$d$")
        _arrow(fig, a_r, a_ga, xy_b=(-0.62, 0.5))  # ends before the fitness axis' labels
        _arrow(fig, a_ga, a_t, "genes")
        fa = [fig.add_subplot(gs[1, j]) for j in range(K)]
        ha = [fig.add_subplot(gs[2, j]) for j in range(K)]
        edge = int(st.get("kernel", 0)) // 2  # the texels whose kernel leaves the sample
        for j in range(K):
            _scale_label(fa[j], _signed(fa[j], st["f"][j], f"$f_{{{j + 1}}}(x_i)$", margin=edge))
            _scale_label(ha[j], _signed(ha[j], st["h"][j], f"$h_{{{j + 1}}}(d)$", log=True))
        fa[0].set_ylabel(f"4. K = {K} rounds\nof rank-1 SVD", fontsize=7)
        # from under R''s "d" label to above f_j's title (it ran from the one onto the other)
        _arrow(fig, a_t, fa[min(K - 1, ncol // 2)], xy_a=(0.5, -0.2), xy_b=(0.5, 1.2))
        bot = gs[3, :].subgridspec(1, 4, wspace=0.3)
        a_rec = fig.add_subplot(bot[0, 0])
        a_err = fig.add_subplot(bot[0, 1])
        a_ad = fig.add_subplot(bot[0, 2])
        a_am = fig.add_subplot(bot[0, 3])
        _log_matrix(a_rec, st["reconstruction"], f"5. $T^{{-1}}(\\Sigma_j f_j h_j)$, K = {K}")
        err = st["reconstruction"] - st["measured"]
        im = _signed(a_err, err, "6. error", aspect="auto", log=True)
        cb = fig.colorbar(im, ax=a_err, shrink=0.8, pad=0.02)
        m = float(np.abs(_finite(err)).max(initial=0.0)) or 1.0
        cb.set_ticks([-m, -LOG_FLOOR * m, 0.0, LOG_FLOOR * m, m],
                     labels=[f"{t:.1g}" for t in (-m, -LOG_FLOOR * m, 0.0, LOG_FLOOR * m, m)])
        cb.ax.tick_params(labelsize=6)
        ex = _exposure(st["albedo"])
        a_ad.imshow(srgb(_hwc(st["albedo"], name="albedo"), ex))
        _image_axes(a_ad, "albedo, data")
        a_am.imshow(srgb(_hwc(st["albedo_after"][K - 1], name="albedo_after"), ex))
        _image_axes(a_am, f"albedo, K = {K}")
        a_am.set_xlabel(f"RMSE {float(st['rmse'][K - 1]):.3g}", fontsize=7)
        # from under h_j's ±label to the right end of the reconstruction's title (clear of
        # it, and of h_1's ±label above it)
        _arrow(fig, ha[min(K - 1, ncol // 2)], a_rec, xy_a=(0.5, -0.12), xy_b=(1.0, 1.16))
    return scale_badge(fig, _input_scale(scale, st))


def rank1_step(st: dict, *, scale: str | bool | None = None) -> Figure:
    """Fig. 5 from data: R'' ≈ f_1(x_i) s_1 v_1(d) = f_1 h_1.

    Top: R'' of one channel, f_1 as an H × W image, v_1 as a k × k image with s_1 written
    between them, and the rank-1 product f_1 h_1 (log colours, the scale of R''). Bottom:
    the albedo of the data and of the rank-1 model T^-1(f_1 h_1) over all three channels,
    with the model's RMSE.
    """
    _check(st)
    c = int(st["channel"])
    fig, _ = figure(1, 1, width=WIDTH, height=4.6)
    fig.clear()
    with _rc():
        gs = fig.add_gridspec(2, 4, height_ratios=[1.0, 1.0])
        a_t = fig.add_subplot(gs[0, 0])
        a_f = fig.add_subplot(gs[0, 1])
        a_v = fig.add_subplot(gs[0, 2])
        a_p = fig.add_subplot(gs[0, 3])
        _log_matrix(a_t, st["transformed"], f"$R''(x_i, d)$, {'RGB'[c]}")
        a_t.set_xlabel("$d$")
        a_t.set_ylabel("$x_i$")
        _scale_label(a_f, _signed(a_f, st["f"][0], "$f_1(x_i)$",
                                  margin=int(st.get("kernel", 0)) // 2))
        _scale_label(a_v, _signed(a_v, st["v"][0], "$v_1(d)$", log=True),
                     f"$s_1$ = {float(st['s'][0]):.4g}")
        a_v.xaxis.label.set_fontsize(8)
        prod = np.outer(st["f"][0].ravel(), st["h"][0].ravel())
        _log_matrix(a_p, np.clip(prod, 0, None), "$f_1(x_i)\\,h_1(d)$")
        a_p.set_xlabel("$h_1 = s_1 v_1$", fontsize=8)
        _arrow(fig, a_t, a_f, "≈")
        _arrow(fig, a_f, a_v, "× $s_1$ ×")
        _arrow(fig, a_v, a_p, "=")
        a_ad = fig.add_subplot(gs[1, 1])
        a_am = fig.add_subplot(gs[1, 2])
        ex = _exposure(st["albedo"])
        a_ad.imshow(srgb(_hwc(st["albedo"], name="albedo"), ex))
        _image_axes(a_ad, "albedo of the data")
        a_am.imshow(srgb(_hwc(st["albedo_after"][0], name="albedo_after"), ex))
        _image_axes(a_am, "albedo of $T^{-1}(f_1 h_1)$, RGB")
        a_am.set_xlabel(f"RMSE {float(st['rmse'][0]):.3g} (all channels)", fontsize=7)
        _arrow(fig, a_p, a_am, xy_a=(0.08, -0.02), xy_b=(1.0, 0.5), rad=-0.3)
    return scale_badge(fig, _input_scale(scale, st))


def error_chain(st: dict, n_terms: int | None = None, *, scale: str | bool | None = None) -> Figure:
    """Fig. 6 from data: each round fits the residual of the rounds before it.

    Row j: f_j(x_i), h_j(d) and the residual e_j = e_{j-1} − f_j h_j (e_0 = R''; signed,
    each on its own scale), titled with the RMSE after term j in the transformed domain
    and in the original one. The right column plots both RMSEs against j.
    """
    _check(st)
    K = int(st["K"]) if n_terms is None else min(int(n_terms), int(st["K"]))
    if K < 1:
        raise ValueError(f"n_terms must be at least 1, got {n_terms}")
    fig, _ = figure(1, 1, width=WIDTH, height=1.35 * K + 1.1)
    fig.clear()
    rt = np.asarray(st["rmse_transformed"], float)
    ro = np.asarray(st["rmse"], float)
    with _rc():
        gs = fig.add_gridspec(K, 4, width_ratios=[1, 1, 1.6, 1.6])
        edge = int(st.get("kernel", 0)) // 2  # the texels whose kernel leaves the sample
        for j in range(K):
            af = fig.add_subplot(gs[j, 0])
            ah = fig.add_subplot(gs[j, 1])
            ae = fig.add_subplot(gs[j, 2])
            _scale_label(af, _signed(af, st["f"][j], "$f_j(x_i)$" if j == 0 else None,
                                     margin=edge))
            _scale_label(ah, _signed(ah, st["h"][j], "$h_j(d)$" if j == 0 else None, log=True),
                         f"$s_{{{j + 1}}}$ = {float(st['s'][j]):.3g}")
            af.set_ylabel(f"j = {j + 1}", rotation=0, labelpad=14, fontsize=8)
            _signed(ae, st["residuals"][j], None, aspect="auto", log=True)
            m = float(np.abs(st["residuals"][j]).max(initial=0.0))
            head = "$e_j = e_{j-1} - f_j h_j$\n" if j == 0 else ""
            ae.set_title(f"{head}$e_{{{j + 1}}}$: max |e| {m:.2g}", fontsize=7)
        ar = fig.add_subplot(gs[:, 3])
        js = np.arange(0, K + 1)
        ar.plot(js, rt[:K + 1], "o-", ms=3, label="transformed ($R''$)")
        ar.plot(js[1:], ro[:K], "s-", ms=3, label="original ($R'$, all channels)")
        ar.set_yscale("log")
        lo, hi = ar.get_ylim()
        _label_log_minors(ar.yaxis, lo, hi)  # a curve lay wholly below the lowest decade
        ar.set_xlabel("terms j")
        ar.set_ylabel("RMSE after term j")
        ar.set_xticks(js)
        ar.legend(fontsize=7, loc="lower left")
        ar.set_title("RMSE")
    return scale_badge(fig, _input_scale(scale, st))
