"""Plotting helpers the book's chapters share: one look, colours through colour-science.

Every helper returns a :class:`matplotlib.figure.Figure` built without pyplot, so it works
headless under any backend (Agg renders it) and a notebook shows it exactly once when the
cell returns it. Every figure carries a footer ``scale: <name>`` naming the
``GENSSS_SCALE`` that made it.

Colour rules (DESIGN.md, "The book"): linear RGB is encoded for display with
``colour.cctf_encoding(x, "sRGB")``, never an ad-hoc gamma; colour differences are
CIEDE2000 (:func:`gensss.metrics.delta_e2000`).

Examples
--------
>>> import numpy as np
>>> from gensss import plots
>>> fig = plots.albedo_image(np.full((3, 4, 5), 0.5), scale="smoke")
>>> fig.axes[0].images[0].get_array().shape
(4, 5, 3)
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from contextlib import contextmanager
from typing import Any

import matplotlib as mpl
import numpy as np
from matplotlib import patheffects
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import LogNorm, Normalize
from matplotlib.figure import Figure

from .metrics import pareto_front

__all__ = [
    "BookFigure",
    "CHANNEL_COLOURS",
    "STYLE",
    "accuracy_vs_k",
    "accuracy_vs_time",
    "albedo_grid",
    "albedo_image",
    "albedo_points",
    "cost_scatter",
    "delta_e_image",
    "difference_image",
    "error_cdf",
    "figure",
    "ga_convergence",
    "gene_landscape",
    "grouped_bars",
    "markdown_table",
    "matrix_image",
    "matrix_pair",
    "method_colour",
    "profile_lines",
    "response_grid",
    "rmse_by_material",
    "scale_badge",
    "series_plot",
    "srgb",
    "validation_profiles",
    "value_map",
]

#: Line colours for the R, G, B channels (muted, distinguishable in print).
CHANNEL_COLOURS = ("#c0392b", "#27884a", "#2c5fa8")
#: Colours for method series (GenSSS first), from matplotlib's tab10.
SERIES_COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b",
                  "#e377c2", "#7f7f7f", "#bcbd22", "#17becf")
STYLE = {
    "figure.dpi": 110,
    "savefig.dpi": 110,
    "font.size": 9,
    "axes.titlesize": 10,
    "axes.labelsize": 9,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "grid.linewidth": 0.6,
    "legend.fontsize": 8,
    "legend.frameon": False,
    "lines.linewidth": 1.4,
    "image.interpolation": "nearest",
}
WIDTH = 6.5  # inches: one book column


class BookFigure(Figure):
    """A Figure that IPython displays as PNG by itself (``_repr_png_``), so a chapter shows
    it without pyplot or an inline backend, and exactly once."""

    def _repr_png_(self) -> bytes:
        import io

        buf = io.BytesIO()
        self.savefig(buf, format="png", bbox_inches="tight", facecolor="white")
        return buf.getvalue()


@contextmanager
def _style():
    with mpl.rc_context(STYLE):
        yield


def figure(ncols: int = 1, nrows: int = 1, *, width: float = WIDTH, height: float | None = None,
           **subplot_kw: Any) -> tuple[Figure, np.ndarray]:
    """A Figure in the book's style and its axes, always a 2-D array ``(nrows, ncols)``."""
    height = height if height is not None else 0.62 * width * nrows / max(ncols, 1) + 0.3
    with _style():
        fig = BookFigure(figsize=(width, height), layout="constrained")
        FigureCanvasAgg(fig)  # an explicit Agg canvas: renders with no display or pyplot
        axes = fig.subplots(nrows, ncols, squeeze=False, subplot_kw=subplot_kw or None)
    return fig, axes


def _scale_name(scale: str | None) -> str:
    from .scale import current

    return current(scale)


def scale_badge(fig: Figure, scale: str | None = None) -> Figure:
    """Write ``scale: <name>`` in the figure's bottom-right corner (once)."""
    text = f"scale: {_scale_name(scale)}"
    for t in fig.texts:
        if t.get_gid() == "gensss-scale":
            t.set_text(text)
            return fig
    fig.text(0.995, 0.003, text, ha="right", va="bottom", fontsize=7, color="0.45",
             gid="gensss-scale")
    return fig


# --------------------------------------------------------------------------- colour


def _finite(a: Any) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    return np.nan_to_num(a, nan=0.0, posinf=0.0, neginf=0.0)


def _hwc(image: Any) -> np.ndarray:
    """(3, H, W) or (H, W, 3) -> (H, W, 3). A (3, H, 3) array is read as channels first."""
    a = np.asarray(image)
    if a.ndim != 3 or 3 not in (a.shape[0], a.shape[-1]):
        raise ValueError(f"expected an RGB image of shape (3, H, W) or (H, W, 3), got {a.shape}")
    return np.moveaxis(a, 0, -1) if a.shape[0] == 3 else a


def srgb(linear: Any, exposure: float = 1.0) -> np.ndarray:
    """Display values in [0, 1] for linear RGB: clip ``exposure * linear`` to [0, 1], then
    encode with the sRGB transfer function of colour-science. NaN and inf become 0."""
    import colour

    x = np.clip(_finite(linear) * exposure, 0.0, 1.0)
    return np.clip(np.asarray(colour.cctf_encoding(x, function="sRGB")), 0.0, 1.0)


def _image_axes(ax, title):
    ax.set_xticks([])
    ax.set_yticks([])
    ax.grid(False)
    for s in ax.spines.values():
        s.set_visible(False)
    if title:
        ax.set_title(title)


def albedo_image(albedo: Any, *, exposure: float | None = None, title: str | None = None,
                 ax=None, scale: str | None = None) -> Figure:
    """Show a linear-RGB albedo map as an sRGB image.

    Parameters
    ----------
    albedo : ndarray of shape (3, H, W) or (H, W, 3)
        Linear diffuse albedo, e.g. ``data.albedo()`` (sum over d of R'(x_i, d)).
    exposure : float, optional
        Multiplier before encoding. Default: 1 (albedo is at most 1 by construction); where
        the map is dark (max < 0.05), it is scaled so its maximum shows at 1 and the title
        says so, since an all-black panel tells nothing.
    """
    rgb = _hwc(albedo)
    peak = float(_finite(rgb).max(initial=0.0))
    note = ""
    if exposure is None:
        exposure = 1.0
        if 0 < peak < 0.05:
            exposure = 1.0 / peak
            note = f" (×{exposure:.3g})"
    fig, ax = _fig_ax(ax, width=3.6, height=3.6 * rgb.shape[0] / max(rgb.shape[1], 1) + 0.5)
    with _style():
        ax.imshow(srgb(rgb, exposure), interpolation="nearest")
        _image_axes(ax, (title or "albedo (sRGB)") + note)
    return scale_badge(fig, scale)


def _fig_ax(ax, *, width=WIDTH, height=None):
    if ax is not None:
        return ax.figure, ax
    fig, axes = figure(width=width, height=height)
    return fig, axes[0, 0]


# --------------------------------------------------------------------------- matrices


def _row_sample(a: np.ndarray, max_rows: int) -> tuple[np.ndarray, int]:
    if a.shape[0] <= max_rows:
        return a, 1
    step = int(np.ceil(a.shape[0] / max_rows))
    return a[::step], step


def matrix_image(matrix: Any, *, log: bool = True, floor: float | None = None,
                 title: str | None = None, xlabel: str = "offset d (row-major index)",
                 ylabel: str = "incident texel $x_i$", cmap: str = "magma",
                 max_rows: int = 2048, colorbar: bool = True, ax=None,
                 scale: str | None = None) -> Figure:
    """One (N, D) matrix, e.g. R'(x_i, d) of one channel, as an image.

    With ``log=True`` the colour scale is logarithmic from ``floor`` (default: max · 1e-6)
    to the maximum; entries at or below the floor (zeros: x_o outside the sample) show in
    the lowest colour. More than ``max_rows`` rows are shown as every k-th row (the label
    says so). An all-zero or non-finite matrix gives a blank panel saying so.
    """
    a = _finite(matrix)
    if a.ndim != 2:
        raise ValueError(f"matrix_image expects an (N, D) matrix, got shape {a.shape}")
    a, step = _row_sample(a, max_rows)
    fig, ax = _fig_ax(ax, height=3.2)
    with _style():
        peak = float(np.abs(a).max(initial=0.0))
        if peak == 0.0:
            ax.imshow(np.zeros_like(a), cmap=cmap, aspect="auto", vmin=0, vmax=1)
            ax.text(0.5, 0.5, "all zero", transform=ax.transAxes, ha="center", va="center")
            norm = None
        elif log and (a > 0).any():
            lo = floor if floor is not None else peak * 1e-6
            lo = max(lo, np.finfo(float).tiny)
            norm = LogNorm(vmin=lo, vmax=max(peak, lo * 10))
            im = ax.imshow(np.clip(a, lo, None), cmap=cmap, norm=norm, aspect="auto")
        else:
            norm = Normalize(vmin=float(a.min()), vmax=float(a.max()) or 1.0)
            im = ax.imshow(a, cmap=cmap, norm=norm, aspect="auto")
        ax.grid(False)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel + (f" (every {step}th row)" if step > 1 else ""))
        if title:
            ax.set_title(title)
        if norm is not None and colorbar:
            fig.colorbar(im, ax=ax, shrink=0.9, pad=0.01)
    return scale_badge(fig, scale)


def matrix_pair(before: Any, after: Any, *, titles: Sequence[str] = (
        "measured $R'(x_i, d)$", "transformed $R''(x_i, d)$"), log: Sequence[bool] = (True, True),
        max_rows: int = 2048, scale: str | None = None) -> Figure:
    """Two (N, D) matrices side by side: the data before and after the transformation."""
    fig, axes = figure(2, 1, height=3.4)
    for ax, m, t, lg in zip(axes[0], (before, after), titles, log, strict=True):
        matrix_image(m, log=lg, title=t, ax=ax, max_rows=max_rows, scale=scale)
    axes[0, 1].set_ylabel("")
    return scale_badge(fig, scale)


# --------------------------------------------------------------------------- GA


def _as_histories(histories) -> list[Mapping]:
    if isinstance(histories, Mapping) and "best" in histories:
        return [histories]
    if isinstance(histories, Mapping):
        return list(histories.values())
    return list(histories)


def ga_convergence(histories: Any, *, labels: Sequence[str] | None = None,
                   x: str = "seconds", logy: bool | None = None, title: str | None = None,
                   ax=None, scale: str | None = None) -> Figure:
    """Best (solid) and mean (dashed) fitness per generation, against seconds.

    Parameters
    ----------
    histories : mapping or sequence of mappings
        One GA history (keys ``generation``, ``best``, ``mean``, ``seconds``: arrays of one
        entry per generation, as :attr:`gensss.ga.Result.history`) or several, e.g.
        ``model.history`` (one per colour channel, or one for a transformation shared by the
        channels); a mapping of name -> history uses the names as labels.
    x : {"seconds", "generation"}
        The horizontal axis. Seconds are what the search costs; the legend gives each
        run's generations and total time.
    """
    names = list(histories.keys()) if isinstance(histories, Mapping) and "best" not in \
        histories else None
    hs = _as_histories(histories)
    if labels is None:
        labels = names or {1: ["RGB"], 3: ["R", "G", "B"]}.get(
            len(hs), [f"run {i}" for i in range(len(hs))])
    colours = CHANNEL_COLOURS if len(hs) == 3 else SERIES_COLOURS
    fig, ax = _fig_ax(ax, height=3.2)
    positive = True
    with _style():
        for i, (h, lab) in enumerate(zip(hs, labels, strict=True)):
            best = np.asarray(h["best"], float)
            mean = np.asarray(h.get("mean", np.full_like(best, np.nan)), float)
            xs = np.asarray(h[x] if x in h else np.arange(best.size), float)
            c = colours[i % len(colours)]
            ok = np.isfinite(best) & np.isfinite(xs)
            okm = np.isfinite(mean) & np.isfinite(xs)
            positive &= bool((best[ok] > 0).all() and (mean[okm] > 0).all())
            secs = float(np.nanmax(h["seconds"])) if "seconds" in h and len(h["seconds"]) else 0
            ax.plot(xs[ok], best[ok], "-", color=c,
                    label=f"{lab} best ({best.size} gen., {secs:.3g} s)")
            if okm.any():
                ax.plot(xs[okm], mean[okm], "--", color=c, alpha=0.7, lw=1.0,
                        label=f"{lab} mean")
        if (logy if logy is not None else positive) and ax.lines:
            ax.set_yscale("log")
        ax.set_xlabel("seconds" if x == "seconds" else x)
        ax.set_ylabel("fitness (RMSE)")
        ax.set_title(title or "GA convergence")
        if ax.lines:
            ax.legend(ncols=2 if len(hs) > 1 else 1)
        else:
            ax.text(0.5, 0.5, "no generations", transform=ax.transAxes, ha="center")
    return scale_badge(fig, scale)


# --------------------------------------------------------------------------- accuracy vs time


def _as_sweeps(sweeps) -> dict[str, Mapping]:
    if isinstance(sweeps, Mapping) and "K" in sweeps:
        return {"GenSSS": sweeps}
    return dict(sweeps)


def accuracy_vs_k(sweeps: Any, *, logy: bool = True, time_key: str = "fit_seconds",
                  title: str | None = None, scale: str | None = None) -> Figure:
    """RMSE against the number of terms K (left axis) and the fit time (right axis).

    Parameters
    ----------
    sweeps : mapping
        One sweep ``{"K": ..., "rmse": ..., "fit_seconds": ...}`` or a mapping of
        method name -> sweep. RMSE is drawn solid with circles, time dotted with squares,
        one colour per method, so the reader sees what each gain in accuracy costs.
    """
    sw = _as_sweeps(sweeps)
    fig, axes = figure(height=3.3)
    ax = axes[0, 0]
    with _style():
        tax = ax.twinx()
        tax.grid(False)
        tax.spines["right"].set_visible(True)
        any_pos = False
        for i, (name, s) in enumerate(sw.items()):
            c = SERIES_COLOURS[i % len(SERIES_COLOURS)]
            K = np.asarray(s["K"], float)
            r = np.asarray(s["rmse"], float)
            ok = np.isfinite(K) & np.isfinite(r)
            any_pos |= bool((r[ok] > 0).any())
            ax.plot(K[ok], r[ok], "-o", ms=3, color=c, label=f"{name} RMSE")
            if time_key in s:
                t = np.asarray(s[time_key], float)
                okt = np.isfinite(K) & np.isfinite(t)
                tax.plot(K[okt], t[okt], ":s", ms=3, color=c, alpha=0.8,
                         label=f"{name} fit time")
        if logy and any_pos:
            ax.set_yscale("log")
        ax.set_xlabel("number of terms K")
        ax.set_ylabel("RMSE")
        tax.set_ylabel("fit time (s)")
        tax.set_ylim(bottom=0)
        ks = np.concatenate([np.asarray(s["K"], float) for s in sw.values()]) if sw else []
        if len(ks) and np.all(np.mod(ks, 1) == 0) and np.ptp(ks) <= 25:
            ax.set_xticks(np.unique(ks).astype(int))
        h1, l1 = ax.get_legend_handles_labels()
        h2, l2 = tax.get_legend_handles_labels()
        if h1 or h2:
            ax.legend(h1 + h2, l1 + l2, loc="upper center", ncols=2)
        ax.set_title(title or "accuracy and its cost against K")
    return scale_badge(fig, scale)


def accuracy_vs_time(points: Any, *, xlabel: str = "fit time (s)", ylabel: str = "RMSE",
                     logx: bool = True, logy: bool = True, front: bool = True,
                     title: str | None = None, ax=None, scale: str | None = None) -> Figure:
    """RMSE against seconds, one labelled point per method or setting.

    Parameters
    ----------
    points : mapping or sequence
        ``{label: (seconds, rmse)}`` or a sequence of mappings with keys ``label``,
        ``seconds``, ``rmse``. With ``front=True`` the Pareto front (no point both faster
        and more accurate) is joined by a line.
    """
    if isinstance(points, Mapping):
        rows = [(str(k), float(v[0]), float(v[1])) for k, v in points.items()]
    else:
        rows = [(str(p["label"]), float(p["seconds"]), float(p["rmse"])) for p in points]
    rows = [r for r in rows if np.isfinite(r[1]) and np.isfinite(r[2])]
    fig, ax = _fig_ax(ax, height=3.4)
    with _style():
        for i, (lab, t, e) in enumerate(rows):
            ax.plot([t], [e], "o", color=SERIES_COLOURS[i % len(SERIES_COLOURS)])
            ax.annotate(lab, (t, e), xytext=(4, 3), textcoords="offset points", fontsize=8)
        if front and len(rows) > 1:
            fr = pareto_front([{"t": t, "e": e} for _, t, e in rows], "t", "e")
            ax.plot([p["t"] for p in fr], [p["e"] for p in fr], "-", color="0.6", lw=0.8,
                    zorder=0, label="Pareto front")
            ax.legend()
        if logx and rows and all(t > 0 for _, t, _ in rows):
            ax.set_xscale("log")
        if logy and rows and all(e > 0 for _, _, e in rows):
            ax.set_yscale("log")
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.set_title(title or "accuracy against time")
        if not rows:
            ax.text(0.5, 0.5, "no points", transform=ax.transAxes, ha="center")
    return scale_badge(fig, scale)


# --------------------------------------------------------------------------- differences


def difference_image(reference: Any, test: Any, *, gain: float = 10.0, cmap: str = "inferno",
                     title: str | None = None, ax=None, scale: str | None = None) -> Figure:
    """False-colour absolute difference ×``gain`` (the paper's ×10 images).

    Both images are linear RGB, (3, H, W) or (H, W, 3). The panel shows
    ``gain · max_c |reference − test|`` clipped to [0, 1] on ``cmap``.
    """
    ref, tst = _hwc(reference), _hwc(test)
    if ref.shape != tst.shape:
        raise ValueError(f"reference {ref.shape} and test {tst.shape} differ in shape")
    diff = np.clip(gain * np.abs(_finite(ref) - _finite(tst)).max(axis=-1), 0, 1)
    fig, ax = _fig_ax(ax, width=4.0, height=4.0 * diff.shape[0] / max(diff.shape[1], 1) + 0.5)
    with _style():
        im = ax.imshow(diff, cmap=cmap, vmin=0, vmax=1)
        _image_axes(ax, title or f"|difference| ×{gain:g}")
        fig.colorbar(im, ax=ax, shrink=0.85, pad=0.01, label=f"|difference| × {gain:g}")
    return scale_badge(fig, scale)


def delta_e_image(reference: Any, test: Any, *, vmax: float | None = None, cmap: str = "viridis",
                  title: str | None = None, ax=None, scale: str | None = None) -> Figure:
    """CIEDE2000 colour difference per pixel between two linear-RGB images.

    The title gives the mean and the 95th percentile; ΔE00 ≈ 1 is a just noticeable
    difference, which makes ``vmax`` default to max(5, 95th percentile).
    """
    from .metrics import delta_e2000

    ref, tst = _hwc(reference), _hwc(test)
    if ref.shape != tst.shape:
        raise ValueError(f"reference {ref.shape} and test {tst.shape} differ in shape")
    de = _finite(delta_e2000(np.clip(_finite(ref), 0, None), np.clip(_finite(tst), 0, None)))
    p95 = float(np.percentile(de, 95)) if de.size else 0.0
    vmax = vmax if vmax is not None else max(5.0, p95)
    fig, ax = _fig_ax(ax, width=4.0, height=4.0 * de.shape[0] / max(de.shape[1], 1) + 0.5)
    with _style():
        im = ax.imshow(de, cmap=cmap, vmin=0, vmax=vmax)
        _image_axes(ax, title or f"ΔE00: mean {de.mean():.2f}, 95th pct. {p95:.2f}")
        fig.colorbar(im, ax=ax, shrink=0.85, pad=0.01, label="ΔE00 (CIEDE2000)")
    return scale_badge(fig, scale)


# --------------------------------------------------------------------------- book extras
# Helpers of the chapters "Synthetic measured materials", "Reparameterization" and "The
# transformation search" (appended; the helpers above are unchanged).


def albedo_grid(maps: Mapping[str, Any], *, ncols: int = 4, scale: str | None = None) -> Figure:
    """Several albedo maps (name -> (3, H, W) linear RGB) as sRGB images in a grid."""
    names = list(maps)
    nrows = max(1, int(np.ceil(len(names) / ncols)))
    fig, axes = figure(ncols, nrows, height=1.9 * nrows + 0.3)
    for ax, n in zip(axes.ravel(), names, strict=False):
        albedo_image(maps[n], title=n.replace("_", " "), ax=ax, scale=scale)
    for ax in axes.ravel()[len(names):]:
        ax.set_visible(False)
    return scale_badge(fig, scale)


def profile_lines(profiles: Any, *, titles: Sequence[str] | None = None, ncols: int = 1,
                  xlabel: str = "offset d (row-major index)", scale: str | None = None) -> Figure:
    """R'(x_i, d) of one incident texel over every offset d, R, G, B lines, log scale (the
    paper's Fig. 3). ``profiles``: one (3, D) array, or a mapping name -> (3, D)."""
    prof = {"": profiles} if not isinstance(profiles, Mapping) else dict(profiles)
    names = list(prof)
    nrows = max(1, int(np.ceil(len(names) / ncols)))
    fig, axes = figure(ncols, nrows, height=(2.9 if ncols == 1 else 1.7) * nrows + 0.3)
    with _style():
        for k, (ax, n) in enumerate(zip(axes.ravel(), names, strict=False)):
            v = _finite(prof[n])
            for c in range(3):
                y = np.where(v[c] > 0, v[c], np.nan)
                ax.plot(np.arange(v.shape[1]), y, "-", lw=0.8, color=CHANNEL_COLOURS[c],
                        label="RGB"[c])
            if np.isfinite(np.where(v > 0, v, np.nan)).any():
                ax.set_yscale("log")
            ax.set_title(titles[k] if titles else n.replace("_", " "))
            if k % ncols == 0:
                ax.set_ylabel("$R'(x_i, d)$")
            if k >= len(names) - ncols:
                ax.set_xlabel(xlabel)
        axes.ravel()[0].legend(ncols=3)
        for ax in axes.ravel()[len(names):]:
            ax.set_visible(False)
    return scale_badge(fig, scale)


def validation_profiles(result: Mapping, *, scale: str | None = None) -> Figure:
    """Per material of :func:`gensss.experiments.validation.dipole_vs_mc_vs_mitsuba`: the
    dipole's R_d(r) against the Monte Carlo (±2 SE) on a log scale (left), and where Mitsuba
    ran, the beam profile's z = (Mitsuba − MC)/SE per bin (right)."""
    mats = result["materials"]
    names = list(mats)
    fig, axes = figure(2, len(names), height=2.6 * len(names) + 0.3)
    with _style():
        for row, n in zip(axes, names, strict=True):
            m = mats[n]
            p = m["profile"]
            r = np.asarray(p["r_mm"], float)
            for c in range(3):
                mc, se = np.asarray(p["mc"], float)[c], np.asarray(p["mc_se"], float)[c]
                col = CHANNEL_COLOURS[c]
                ok = mc > 0
                row[0].errorbar(r[ok], mc[ok], yerr=2 * se[ok], fmt="o", ms=2.5, color=col,
                                elinewidth=0.7, label=f"MC {'RGB'[c]}")
                row[0].plot(r, np.asarray(p["dipole"], float)[c], "-", color=col, lw=1.0,
                            label=f"dipole {'RGB'[c]}")
            row[0].set_yscale("log")
            row[0].set_xlabel("r (mm)")
            row[0].set_ylabel("$R_d(r)$ (mm$^{-2}$)")
            row[0].set_title(f"{n}: dipole vs Monte Carlo")
            row[0].legend(ncols=2, fontsize=6)
            b = m.get("beam") or {}
            if b.get("z") is not None:
                z = np.asarray(b["z"], float)
                rb = np.asarray(b["r_mm"], float)
                for c in range(3):
                    row[1].plot(rb, z[c], "o-", ms=2.5, lw=0.8, color=CHANNEL_COLOURS[c],
                                label="RGB"[c])
                for y in (-3, 3):
                    row[1].axhline(y, color="0.5", lw=0.7, ls="--")
                row[1].set_xlabel("r (mm)")
                row[1].set_ylabel("z = (Mitsuba − MC) / SE")
                row[1].set_title(f"{n}: Mitsuba vs Monte Carlo, beam")
                row[1].legend(ncols=3)
            else:
                row[1].text(0.5, 0.5, "Mitsuba not run for this material", ha="center",
                            va="center", transform=row[1].transAxes)
                row[1].set_axis_off()
    return scale_badge(fig, scale)


def rmse_by_material(rmse_svd: Any, rmse: Any, materials: Sequence[str],
                     labels: Sequence[str], *, highlight: Sequence[str] = (),
                     scale: str | None = None) -> Figure:
    """The paper's Fig. 4: per material (sorted by the RMSE of plain SVD), the rank-1 RMSE
    of plain SVD (black) and with each transformation (one marker each; ``highlight``
    labels are drawn as lines), log scale."""
    svd = np.asarray(rmse_svd, float)
    R = np.asarray(rmse, float)
    order = np.argsort(np.log(svd))
    x = np.arange(len(order))
    fig, axes = figure(height=3.8)
    ax = axes[0, 0]
    with _style():
        cmap = mpl.colormaps["tab20"]
        for j, lab in enumerate(labels):
            hl = lab in highlight
            ax.plot(x, R[order, j], "-o" if hl else "o", ms=4 if hl else 2.5,
                    lw=1.2 if hl else 0, color=cmap(j % 20), label=f"ID {lab}",
                    zorder=3 if hl else 2)
        ax.plot(x, svd[order], "-s", color="black", ms=4, lw=1.4, label="plain SVD", zorder=4)
        ax.set_yscale("log")
        ax.set_xticks(x, [materials[i].replace("_", " ") for i in order], rotation=30,
                      ha="right")
        ax.set_ylabel("rank-1 RMSE")
        ax.set_title("rank-1 RMSE per material, sorted by plain SVD")
        ax.legend(ncols=6, fontsize=6, loc="upper left")
    return scale_badge(fig, scale)


def gene_landscape(alpha: Any, range_: Any, values: Any, *, points: Mapping | None = None,
                   xlabel: str = "range (texels)", ylabel: str = "alpha",
                   title: str = "fitness over the genes (all rows)",
                   scale: str | None = None) -> Figure:
    """A grid of fitness values over two genes (log colours) with the optimizers' results
    marked: ``points`` = {label: (alpha, range)}."""
    a, r, v = np.asarray(alpha, float), np.asarray(range_, float), _finite(values)
    fig, axes = figure(height=3.4)
    ax = axes[0, 0]
    with _style():
        pos = v[v > 0]
        norm = LogNorm(vmin=pos.min(), vmax=pos.max()) if pos.size and pos.max() > pos.min() \
            else None
        im = ax.pcolormesh(r, a, v, shading="nearest", cmap="viridis", norm=norm)
        fig.colorbar(im, ax=ax, label="relative rank-1 RMSE")
        marks = ("*", "X", "P", "D")
        for k, (lab, (pa, pr)) in enumerate((points or {}).items()):
            ax.plot([pr], [pa], marks[k % 4], ms=10, color="white", mec="black",
                    label=lab)
        ax.grid(False)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.set_title(title)
        if points:
            ax.legend(loc="upper right")
    return scale_badge(fig, scale)


def markdown_table(rows: Sequence[Mapping], columns: Sequence[str] | None = None) -> str:
    """A list of records as a Markdown pipe table (the book shows tables as Markdown, so it
    needs no pandas). Values are printed with ``str``; ``|`` in a value is escaped."""
    rows = list(rows)
    cols = list(columns) if columns is not None else (list(rows[0]) if rows else [])

    def cell(v: Any) -> str:
        return ("" if v is None else str(v)).replace("|", "\\|").replace("\n", " ")

    out = ["| " + " | ".join(cell(c) for c in cols) + " |",
           "|" + "|".join("---" for _ in cols) + "|"]
    out += ["| " + " | ".join(cell(r.get(c)) for c in cols) + " |" for r in rows]
    return "\n".join(out)


# =========================================================================== comparisons
# Helpers of the comparison chapters (06-11: SVD/Tucker/NMF, K sweep, responses, storage,
# homogeneous conversion, accuracy against cost). Each returns a Figure, or draws into
# ``ax`` when given.

#: Marker per method in the comparison figures, so a method reads the same in every chapter.
METHOD_MARKERS = {"GenSSS": "o", "SVD": "s", "Tucker": "^", "Peers et al.": "D",
                  "SubEdit": "v", "homogeneous": "*"}


def method_colour(name: str, i: int = 0) -> str:
    """The colour of a method in every comparison figure (``METHOD_MARKERS`` order); a name
    not listed there gets the ``i``-th series colour after them."""
    order = list(METHOD_MARKERS)
    j = order.index(name) if name in order else len(order) + i
    return SERIES_COLOURS[j % len(SERIES_COLOURS)]


_method_colour = method_colour


def _wrap(label: str, width: int = 34) -> str:
    import textwrap

    return "\n".join(textwrap.wrap(str(label), width)) or str(label)


def grouped_bars(values: Any, groups: Sequence[str], series: Sequence[str], *,
                 ylabel: str = "RMSE", title: str | None = None, logy: bool = False,
                 annotate: bool = True, colors: Sequence[str] | None = None,
                 legend: bool = True, xlabel: str | None = "material", ax=None,
                 scale: str | None = None) -> Figure:
    """A bar chart with one group of bars per material, one bar per method (Figs 7, 8).
    ``xlabel`` (under the group names) also keeps the scale badge clear of them.

    Parameters
    ----------
    values : ndarray of shape (n_groups, n_series)
    groups, series : sequences of str
        Group (x axis) and series (legend) labels; ``_`` in a group reads as a space.
    logy : bool
        Logarithmic axis (when every value is positive).
    annotate : bool
        Write each bar's value above it (3 significant digits).
    colors : sequence of str, optional
        One colour per series (default: the series colours in order).
    legend : bool
        Draw the legend: above the axes when this function makes the figure, inside the
        axes when drawing into ``ax`` (pass False for all but one panel of a figure).
    """
    v = _finite(values)
    if v.shape != (len(groups), len(series)):
        raise ValueError(f"grouped_bars: values has shape {v.shape}, expected "
                         f"({len(groups)}, {len(series)}) (groups, series)")
    if colors is not None and len(colors) != len(series):
        raise ValueError(f"grouped_bars: {len(colors)} colors for {len(series)} series")
    cols = list(colors) if colors is not None else [
        SERIES_COLOURS[j % len(SERIES_COLOURS)] for j in range(len(series))]
    own = ax is None
    fig, ax = _fig_ax(ax, height=3.4)
    with _style():
        x = np.arange(len(groups))
        w = 0.8 / max(len(series), 1)
        for j, s in enumerate(series):
            bars = ax.bar(x + (j - (len(series) - 1) / 2) * w, v[:, j], w * 0.95,
                          label=_wrap(s), color=cols[j])
            if annotate:
                ax.bar_label(bars, labels=[f"{b:.3g}" for b in v[:, j]], fontsize=6,
                             padding=1, rotation=90 if len(series) > 1 else 0)
        labels = [str(g).replace("_", " ") for g in groups]
        # ~0.07 in per character at the tick font size: rotate when they would touch
        width_in = ax.get_position().width * fig.get_figwidth()
        crowded = len(groups) * (max((len(t) for t in labels), default=0) + 2) * 0.07 > width_in
        ax.set_xticks(x, labels, rotation=(45 if len(groups) > 5 else 35) if crowded else 0,
                      ha="right" if crowded else "center", rotation_mode="anchor")
        ax.set_ylabel(ylabel)
        if xlabel:
            ax.set_xlabel(xlabel)
        pos = v[v > 0]
        inner_legend = legend and not own and len(series)
        if logy and pos.size == v.size and v.size:
            ax.set_yscale("log")
            head = (2.5 if annotate else 1.6) * (1 + 0.6 * len(series) * inner_legend)
            ax.set_ylim(pos.min() / 1.6, pos.max() * head)
        else:
            head = (1.3 if annotate else 1.1) + 0.12 * len(series) * inner_legend
            ax.set_ylim(0, float(v.max(initial=0)) * head or 1)
        ax.grid(axis="x", visible=False)
        if legend and len(series):
            if own:
                fig.legend(loc="outside upper center", ncols=min(len(series), 3))
            else:
                ax.legend(loc="upper left", ncols=1, fontsize=7)
        if title:
            ax.set_title(title)
    return scale_badge(fig, scale)


def series_plot(series: Any, *, xlabel: str = "number of terms K", ylabel: str = "RMSE",
                logy: bool = True, logx: bool = False, title: str | None = None,
                integer_x: bool = True, styles: Mapping[str, Mapping] | None = None,
                ax=None, scale: str | None = None) -> Figure:
    """Lines ``{label: (x, y)}``, one colour each (e.g. RMSE against K per material).

    ``styles`` maps a label to keyword arguments of ``Axes.plot`` that replace the default
    look (``"-o"``, the series colour), e.g. to tell apart two series that coincide. With
    ``integer_x`` the ticks are the integers of the data (every one where the axes are
    wide enough, else a few).
    """
    from matplotlib.ticker import MaxNLocator

    fig, ax = _fig_ax(ax, height=3.3)
    pos = True
    styles = dict(styles or {})
    with _style():
        for i, (lab, (xs, ys)) in enumerate(dict(series).items()):
            xs, ys = np.asarray(xs, float), np.asarray(ys, float)
            ok = np.isfinite(xs) & np.isfinite(ys)
            pos &= bool((ys[ok] > 0).all())
            kw = {"marker": "o", "linestyle": "-", "ms": 2.5,
                  "color": SERIES_COLOURS[i % len(SERIES_COLOURS)], **styles.get(lab, {})}
            ax.plot(xs[ok], ys[ok], label=str(lab).replace("_", " "), **kw)
        if logy and pos and ax.lines:
            ax.set_yscale("log")
        if logx:
            ax.set_xscale("log")
        elif integer_x and ax.lines:
            xs = np.unique(np.concatenate([ln.get_xdata() for ln in ax.lines]))
            wide = ax.get_position().width * fig.get_figwidth() > 4.0
            if np.all(np.mod(xs, 1) == 0) and len(xs) <= (25 if wide else 10):
                ax.set_xticks(xs.astype(int))
            elif np.all(np.mod(xs, 1) == 0):
                ax.xaxis.set_major_locator(MaxNLocator(nbins=8, integer=True))
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.set_title(title or "")
        if ax.lines:
            ax.legend(ncols=2)
    return scale_badge(fig, scale)


def albedo_points(albedo: Any, points: Sequence[tuple[int, int]], *, title: str | None = None,
                  ax=None, scale: str | None = None) -> Figure:
    """The albedo map (sRGB) with the texels ``points`` = [(x, y), ...] marked 1, 2, ..."""
    fig, ax = _fig_ax(ax, width=3.0, height=3.0)
    albedo_image(albedo, title=title or "albedo", ax=ax, scale=scale)
    with _style():
        for i, (x, y) in enumerate(points):
            ax.plot([x], [y], "o", ms=7, mfc="none", mec="white", mew=1.5)
            ax.plot([x], [y], "o", ms=7, mfc="none", mec="black", mew=0.6)
            t = ax.annotate(str(i + 1), (x, y), xytext=(5, 4), textcoords="offset points",
                            color="white", fontsize=8, fontweight="bold")
            t.set_path_effects([patheffects.withStroke(linewidth=2, foreground="black")])
    return scale_badge(fig, scale)


def response_grid(measured: Any, models: Mapping[str, Any], *, psnr: Mapping | None = None,
                  gain: float = 10.0, cmap: str = "jet", quantile: float = 0.97,
                  title: str | None = None, scale: str | None = None) -> Figure:
    """Measured and modelled k×k responses side by side, with false-colour differences.

    Parameters
    ----------
    measured : ndarray of shape (P, 3, k, k)
        Linear RGB responses R'(x_i, d) of P texels.
    models : mapping label -> ndarray of shape (P, 3, k, k)
    psnr : mapping label -> (P,), optional
        Written under each model panel.
    gain : float
        The differences are ``gain · max_c |measured − model|`` on the display scale,
        clipped to [0, 1] (the paper's ×10).
    quantile : float
        Each row is exposed so the ``quantile`` of its measured response shows at 1: the
        peak at d = 0 saturates and the diffuse tail stays visible.

    Rows are texels; columns are measured, then per model its response and difference.
    """
    meas = _finite(measured)
    if meas.ndim != 4 or meas.shape[1] != 3:
        raise ValueError(f"response_grid: measured must have shape (P, 3, k, k), got {meas.shape}")
    labels = list(models)
    for lab in labels:
        if np.shape(models[lab]) != meas.shape:
            raise ValueError(f"response_grid: model {lab!r} has shape {np.shape(models[lab])}, "
                             f"measured {meas.shape}")
    P = meas.shape[0]
    ncols = 1 + 2 * len(labels)
    fig, axes = figure(ncols, P, width=min(WIDTH, 1.15 * ncols + 0.6),
                       height=1.2 * P + 0.5)
    with _style():
        im = None
        for i in range(P):
            q = float(np.quantile(meas[i], quantile))
            expo = 1.0 / q if q > 0 else 1.0
            axes[i, 0].imshow(srgb(np.moveaxis(meas[i], 0, -1), expo))
            _image_axes(axes[i, 0], "measured" if i == 0 else None)
            axes[i, 0].set_ylabel(f"{i + 1}", rotation=0, labelpad=8)
            for j, lab in enumerate(labels):
                m = _finite(models[lab])[i]
                a, b = axes[i, 1 + 2 * j], axes[i, 2 + 2 * j]
                a.imshow(srgb(np.moveaxis(m, 0, -1), expo))
                _image_axes(a, lab if i == 0 else None)
                diff = np.clip(gain * expo * np.abs(m - meas[i]).max(axis=0), 0, 1)
                im = b.imshow(diff, cmap=cmap, vmin=0, vmax=1)
                _image_axes(b, f"|diff| ×{gain:g}" if i == 0 else None)
                if psnr is not None and lab in psnr:
                    a.set_xlabel(f"PSNR {float(np.asarray(psnr[lab])[i]):.1f}", fontsize=7)
        if im is not None:
            fig.colorbar(im, ax=axes[:, -1].tolist(), shrink=0.8, pad=0.02,
                         label=f"|difference| × {gain:g}")
        if title:
            fig.suptitle(title)
    return scale_badge(fig, scale)


def error_cdf(errors: Mapping[str, Any], *, xlabel: str = "relative error per texel",
              logx: bool = True, title: str | None = None, ax=None,
              scale: str | None = None) -> Figure:
    """Empirical CDF of per-texel errors, one line per method (the relative error
    distribution of Figs 13 and 15); the legend gives each median."""
    fig, ax = _fig_ax(ax, height=3.0)
    with _style():
        for i, (lab, e) in enumerate(errors.items()):
            e = np.sort(np.asarray(e, float)[np.isfinite(np.asarray(e, float))])
            if not e.size:
                continue
            c = _method_colour(str(lab).split(" K")[0], i)
            ax.step(e, np.arange(1, e.size + 1) / e.size, where="post", color=c,
                    label=f"{lab} (median {np.median(e):.3g})")
        if logx and ax.lines and all((ln.get_xdata() > 0).all() for ln in ax.lines):
            from matplotlib.ticker import NullFormatter

            ax.set_xscale("log")
            ax.xaxis.set_minor_formatter(NullFormatter())   # 2×10⁻² … labels collide
        ax.set_ylim(0, 1)
        ax.set_xlabel(xlabel)
        ax.set_ylabel("fraction of texels")
        ax.set_title(title or "")
        if ax.lines:
            ax.legend(loc="lower right")
    return scale_badge(fig, scale)


def cost_scatter(points: Sequence[Mapping], *, x: str = "bytes", xlabel: str | None = None,
                 front: bool = True, annotate: bool = True, title: str | None = None,
                 legend: bool = True, ax=None, scale: str | None = None) -> Figure:
    """RMSE against a cost (storage or fit seconds), one series per method.

    Parameters
    ----------
    points : sequence of mappings
        Keys ``method``, ``label``, ``rmse`` and ``x`` (e.g. ``bytes`` or ``seconds``).
        Points of one method are joined in the order given (their sizes, say, so that a
        noisy fit time does not zigzag the line); with ``front=True`` the Pareto front over
        all points (no point both cheaper and more accurate) is drawn dashed. Points whose
        ``x`` is not positive cannot sit on the log axis and are left out.
    x : str
        The cost key; ``bytes`` is shown in MiB.
    legend : bool
        Draw the legend in the axes (False: the caller draws one for several panels).
    """
    pts = [p for p in points if np.isfinite(p[x]) and np.isfinite(p["rmse"]) and p[x] > 0]
    div = 2 ** 20 if x == "bytes" else 1.0
    fig, ax = _fig_ax(ax, height=3.4)
    with _style():
        methods = list(dict.fromkeys(p["method"] for p in pts))
        for i, m in enumerate(methods):
            mp = [p for p in pts if p["method"] == m]
            xs = np.array([p[x] for p in mp]) / div
            ys = np.array([p["rmse"] for p in mp])
            ax.plot(xs, ys, "-", marker=METHOD_MARKERS.get(m, "o"), ms=4, lw=0.9,
                    color=_method_colour(m, i), label=m)
            if annotate and len(mp) <= 6:
                for p, xx, yy in zip(mp, xs, ys, strict=True):
                    ax.annotate(p["label"], (xx, yy), xytext=(3, 2),
                                textcoords="offset points", fontsize=6, color="0.3")
        if front and len(pts) > 1:
            fr = pareto_front(pts, x)
            ax.plot([p[x] / div for p in fr], [p["rmse"] for p in fr], "--", color="0.4",
                    lw=1.0, zorder=0, label="Pareto front")
        if pts:
            ax.set_xscale("log")
            if all(p["rmse"] > 0 for p in pts):
                ax.set_yscale("log")
        ax.set_xlabel(xlabel or ("storage (MiB)" if x == "bytes" else x))
        ax.set_ylabel("RMSE")
        ax.set_title(title or "")
        if ax.lines and legend:
            ax.legend(ncols=2, fontsize=7)
        elif not ax.lines:
            ax.text(0.5, 0.5, "no points", transform=ax.transAxes, ha="center")
    return scale_badge(fig, scale)


def value_map(values: Any, *, cmap: str = "jet", label: str = "", title: str | None = None,
              vmin: float | None = None, vmax: float | None = None, colorbar: bool = True,
              ax=None, scale: str | None = None) -> Figure:
    """A scalar (H, W) map (e.g. the relative error per texel) on a false-colour scale.
    With ``colorbar=False`` the caller adds one (e.g. one for several maps on one scale:
    ``fig.colorbar(ax.images[0], ax=axes)``)."""
    a = _finite(values)
    if a.ndim != 2:
        raise ValueError(f"value_map expects an (H, W) array, got shape {a.shape}")
    fig, ax = _fig_ax(ax, width=3.2, height=3.0)
    with _style():
        im = ax.imshow(a, cmap=cmap, vmin=vmin, vmax=vmax)
        _image_axes(ax, title)
        if colorbar:
            fig.colorbar(im, ax=ax, shrink=0.85, pad=0.02, label=label)
    return scale_badge(fig, scale)
