"""Render figures (chapters 12-14): rendered images in sRGB, the paper's ×10 false-colour
differences on ``jet``, the pipeline's maps, image PSNR and stage seconds against K, and
image PSNR against render time with the Pareto front.

Images are linear HDR radiance; every panel of one figure is shown with the same exposure
(the reference's 99.5th percentile mapped to 1, unless given), encoded by
:func:`gensss.plots.srgb` (colour-science's sRGB transfer function).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from ..display import auto_exposure
from ._style import (
    METHOD_MARKERS,
    _hwc,
    _input_scale,
    _rc,
    draw_front,
    figure,
    label_points,
    material_label,
    method_colour,
    scale_badge,
    srgb,
)
from .images import _image_axes

__all__ = ["auto_exposure", "render_images", "render_rows", "pipeline_maps",
           "k_sweep_figure", "psnr_vs_time"]


def render_images(images: Mapping[str, Any], *, ncols: int = 4, exposure: float | None = None,
                  scale: str | bool | None = None) -> Figure:
    """A grid of rendered images ``{title: (h, w, 3) linear}`` (or (3, h, w); a (3, w, 3)
    image is read as (h, w, 3), the renderer's layout), one exposure for all (the first
    image's :func:`auto_exposure` unless given)."""
    items = list(images.items())
    if not items:
        raise ValueError("render_images: no images")
    ex = exposure if exposure is not None else auto_exposure(items[0][1])
    ncols = max(1, min(ncols, len(items)))
    nrows = -(-len(items) // ncols)
    fig, axes = figure(ncols, nrows, height=1.9 * nrows + 0.4)
    with _rc():
        for ax in axes.ravel():
            _image_axes(ax, None)
        for ax, (title, img) in zip(axes.ravel()[:len(items)], items, strict=True):
            ax.imshow(srgb(_hwc(img, "last", f"render_images: {title!r}"), ex),
                      interpolation="nearest")
            _image_axes(ax, title)
    return scale_badge(fig, scale)


def render_rows(rows: Sequence[Mapping], *, gain: float = 10.0, exposure: float | None = None,
                scale: str | bool | None = None) -> Figure:
    """The paper's render figures: per row a reference and its test images, with the
    ×``gain`` false-colour differences on ``jet`` below each test image
    (:func:`gensss.render.difference_x10`), relative to the displayed white (the linear
    value the exposure maps to 1: the reference's 99.5th percentile by default), each
    panel with its largest difference as a percentage of that white. (Relative to the
    reference's maximum, a highlight or a firefly, most panels were a uniform dark blue.)

    Parameters
    ----------
    rows : sequence of mappings
        ``{"title": str, "reference": image, "tests": [(label, image), ...]}``; labels may
        hold a second line (RMSE, PSNR). Images are linear, (h, w, 3) as the renderer gives
        them, or (3, h, w); a (3, w, 3) image is read as (h, w, 3).

    Where every row has one test image, each row is reference, test and difference side by
    side (below the test, they had left half of a two-column figure empty).
    """
    from ..render import difference_x10

    if not rows:
        raise ValueError("render_rows: no rows")
    side = all(len(r["tests"]) == 1 for r in rows)
    ncols = 3 if side else 1 + max(len(r["tests"]) for r in rows)
    if side:
        fig, axes = figure(3, len(rows), height=2.05 * len(rows) + 0.4)
    else:
        fig, axes = figure(ncols, 2 * len(rows), height=1.75 * 2 * len(rows) + 0.4)
    what = f"|difference| ×{gain:g}"
    with _rc():
        for ax in axes.ravel():
            _image_axes(ax, None)
        for i, r in enumerate(rows):
            ref = _hwc(np.asarray(r["reference"], dtype=np.float64), "last",
                       f"render_rows: {r['title']!r} reference")
            ex = exposure if exposure is not None else auto_exposure(ref)
            top = axes[i] if side else axes[2 * i]
            top[0].imshow(srgb(ref, ex), interpolation="nearest")
            _image_axes(top[0], f"{r['title']}\nreference")
            if not side:
                axes[2 * i + 1][0].text(
                    0.5, 0.5, f"{what}\n(jet, 0 to white/{gain:g};\nbelow: the largest,\n"
                    "in % of white)", ha="center", va="center", fontsize=7,
                    transform=axes[2 * i + 1][0].transAxes)
            for j, (lab, img) in enumerate(r["tests"], start=1):
                img = _hwc(np.asarray(img, dtype=np.float64), "last", f"render_rows: {lab!r}")
                top[j].imshow(srgb(img, ex), interpolation="nearest")
                _image_axes(top[j], lab)
                d = top[2] if side else axes[2 * i + 1][j]
                d.imshow(difference_x10(ref, img, gain=gain, peak=1.0 / ex),
                         interpolation="nearest")
                worst = float(np.abs(ref - img).mean(axis=-1).max()) * ex
                d.set_xlabel(f"largest {100 * worst:.2g} % of white", fontsize=7, labelpad=1)
                if side:
                    _image_axes(d, f"{what}\n(jet, 0 to white/{gain:g})", fontsize=8)
    return scale_badge(fig, scale)


def pipeline_maps(E: Any, B: Any, image: Any, *, scale: str | bool | None = None) -> Figure:
    """The three stages side by side: irradiance E and exitance B on the object's chart
    (each at its own exposure, texel row 0 at the top) and the final image; under each
    panel the linear value shown as white.

    E and B are texel maps, (3, Hc, Wc) as the renderer gives them, or (Hc, Wc, 3); a
    (3, Hc, 3) map is read as (3, Hc, Wc). ``image`` is a rendered image, (h, w, 3) as
    :func:`gensss.render.render` gives it, or (3, h, w); a (3, w, 3) image is read as
    (h, w, 3). (The axis of length 3 holds the channels; where both ends are 3, each
    input is read in the layout the package gives it.)"""
    fig, axes = figure(3, height=2.6)
    with _rc():
        for ax, (title, name, img, layout) in zip(axes[0], (
                ("irradiance $E(x_i)$ on the chart", "E", E, "first"),
                ("exitance $B(x_o)$ on the chart", "B", B, "first"),
                ("final Mitsuba image", "image", image, "last")), strict=True):
            a = _hwc(np.asarray(img, dtype=np.float64), layout, f"pipeline_maps: {name}")
            ex = auto_exposure(a)
            ax.imshow(srgb(a, ex), interpolation="nearest")
            _image_axes(ax, title)
            ax.set_xlabel(f"white = {1.0 / ex:.3g} (its 99.5th percentile)", fontsize=7,
                          labelpad=1)
    return scale_badge(fig, scale)


def k_sweep_figure(ks: Mapping, *, scale: str | bool | None = None) -> Figure:
    """Figs 9b and 9d from :func:`gensss.experiments.renders.k_sweep_renders`: image PSNR
    against K (left), the render seconds per stage against K, stacked, with the straight
    line fitted to the total (middle), and the transport alone with its line and R²
    (right: the only stage whose work grows with K), exact and, where ``ks`` has
    ``transport_linear``, without the clip outside the range."""
    K = np.asarray(ks["K"])
    st = ks["seconds"]
    fig, axes = figure(3, height=3.0)
    with _rc():
        a = axes[0, 0]
        a.plot(K, ks["psnr"], "-", color=method_colour("GenSSS"), ms=4,
               marker=METHOD_MARKERS["GenSSS"])
        a.set_xlabel("number of terms K")
        a.set_ylabel("image PSNR (dB)")
        a.set_title(f"PSNR ({ks['scene']}, {material_label(ks['material'])})")
        b = axes[0, 1]
        bottom = np.zeros(len(K))
        for i, (k, lab) in enumerate((("irradiance", "irradiance"),
                                      ("transport_median", "transport"),
                                      ("final", "final image"))):
            b.bar(K, st[k], bottom=bottom, label=lab, color=f"C{i}", width=0.8)
            bottom = bottom + st[k]
        f = ks["fit_total"]
        b.plot(K, f["intercept"] + f["slope"] * K, "k--", lw=1,
               label=f"total: R² = {f['r2']:.2f}")
        b.set_xlabel("number of terms K")
        b.set_ylabel("render seconds")
        b.set_title("frame, by stage")
        b.set_ylim(0, 1.7 * float(np.max(bottom)) if len(K) else 1.0)
        b.legend(fontsize=7, loc="upper left")
        c = axes[0, 2]
        t = 1e3 * np.asarray(st.get("transport_min", st["transport_median"]))
        ft = ks["fit_transport"]
        c.plot(K, t, "o", color="C1", ms=4)
        c.plot(K, 1e3 * (ft["intercept"] + ft["slope"] * K), "--", color="C1", lw=1,
               label=f"exact: {1e3 * ft['slope']:.2g} ms/term, R² = {ft['r2']:.3f}")
        top = float(t.max()) if len(t) else 1.0
        if "transport_linear" in ks:
            tl = 1e3 * np.asarray(ks["transport_linear"])
            fl = ks["fit_transport_linear"]
            c.plot(K, tl, "s", color="C4", ms=4)
            c.plot(K, 1e3 * (fl["intercept"] + fl["slope"] * K), "--", color="C4", lw=1,
                   label=f"no clip: {1e3 * fl['slope']:.2g} ms/term, R² = {fl['r2']:.3f}")
            top = max(top, float(tl.max()) if len(tl) else top)
        c.set_xlabel("number of terms K")
        c.set_ylabel("transport ms (fastest of " + (f"{ks['rounds']} rounds)" if "rounds" in ks
                                                    else "its rounds)"))
        c.set_title("transport")
        c.set_ylim(0, 1.45 * top)
        c.legend(fontsize=7, loc="upper left")
    return scale_badge(fig, _input_scale(scale, ks))


def transport_cost_figure(ks: Mapping, *, scale: str | bool | None = None) -> Figure:
    """What the exact transport's time follows, from
    :func:`gensss.experiments.renders.k_sweep_renders`: the entries of its sparse clip
    correction per K (left) and its fastest-round milliseconds per K beside the fit
    c + a·K + b·(clipped entries) (+ any per-call correction) and the line in K alone
    (right)."""
    K = np.asarray(ks["K"], float)
    n = np.asarray(ks["n_clip"], float)
    t = 1e3 * np.asarray(ks["seconds"]["transport_min"], float)
    fc, ft = ks["fit_transport_cost"], ks["fit_transport"]
    c = fc["coef"]
    model = 1e3 * (fc["intercept"] + c["K"] * K + c["n_clip"] * n
                   + c.get("K_recomputed", 0.0) * K * np.asarray(ks["n_recomputed"], float))
    fig, axes = figure(2, height=3.0)
    with _rc():
        a = axes[0, 0]
        a.bar(K, n / 1e3, color="C1", width=0.8)
        a.set_xlabel("number of terms K")
        a.set_ylabel("clipped entries (thousands)")
        a.set_title("the exact transport's clip correction")
        b = axes[0, 1]
        b.plot(K, t, "o", color="C1", ms=4, label="exact transport, fastest round")
        b.plot(K, model, "-", color="k", lw=1,
               label=f"fit to K and clipped entries: R² = {fc['r2']:.3f}")
        b.plot(K, 1e3 * (ft["intercept"] + ft["slope"] * K), "--", color="0.5", lw=1,
               label=f"line in K alone: R² = {ft['r2']:.3f}")
        b.set_xlabel("number of terms K")
        b.set_ylabel("transport ms")
        b.set_title("time against its work")
        b.set_ylim(0, 1.45 * float(max(t.max(), model.max())) if len(t) else 1.0)
        b.legend(fontsize=7, loc="upper left")
    return scale_badge(fig, _input_scale(scale, ks))


def psnr_vs_time(points: Sequence[Mapping], *, x: str = "transport",
                 xlabel: str = "transport seconds per frame", front: Sequence[str] = (),
                 title: str | None = None, scale: str | bool | None = None) -> Figure:
    """Image PSNR against render seconds, one series per method, the Pareto front (the
    labels in ``front``) joined by a line. Points with an infinite PSNR (the reference
    itself) stand on a dotted line at the top, marked "PSNR ∞", and the front's line does not
    run to them (a line to a point drawn at an arbitrary height read as a finite PSNR)."""
    fig, axes = figure(height=3.6)
    ax = axes[0, 0]
    finite = [p["psnr"] for p in points if np.isfinite(p["psnr"])]
    top = (max(finite) + 3) if finite else 1.0
    with _rc():
        methods = list(dict.fromkeys(p["method"] for p in points))
        for i, m in enumerate(methods):
            ps = [p for p in points if p["method"] == m]
            ax.plot([p[x] for p in ps], [p["psnr"] if np.isfinite(p["psnr"]) else top
                                         for p in ps],
                    METHOD_MARKERS.get(m, "P"),
                    color="k" if m == "measured" else method_colour(m, i), label=m, ms=5,
                    linestyle="none")
        fr = [p for p in points if p["label"] in set(front)]
        fr.sort(key=lambda p: p[x])
        line = [p for p in fr if np.isfinite(p["psnr"])]
        draw_front(ax, [p[x] for p in line], [p["psnr"] for p in line], color="0.5", lw=0.8,
                   zorder=0)
        if len(finite) < len(points):
            ax.axhline(top, ls=":", lw=0.8, color="0.5", zorder=0)
            ax.annotate("PSNR ∞ (identical to the reference)", (0.01, top),
                        xycoords=ax.get_yaxis_transform(), xytext=(0, 3),
                        textcoords="offset points", fontsize=7, color="0.35", va="bottom")
            ax.set_ylim(top=top + 0.06 * (top - min(finite, default=top - 1)))
            lo = ax.get_ylim()[0]  # the dotted line's tick reads ∞, no number near it
            ticks = [t for t in ax.get_yticks() if lo <= t < top - 0.04 * (top - lo)]
            ax.set_yticks(ticks + [top], [f"{t:g}" for t in ticks] + ["∞"])
        if all(p[x] > 0 for p in points):
            ax.set_xscale("log")
        ax.set_xlabel(xlabel)
        ax.set_ylabel("image PSNR (dB)")
        ax.set_title(title or "image accuracy against render time")
        ax.legend(fontsize=7)
        label_points(ax, [p["label"] for p in fr],
                     [(p[x], p["psnr"] if np.isfinite(p["psnr"]) else top) for p in fr],
                     fontsize=7)
    return scale_badge(fig, scale)
