"""Bar charts: the rank-1 RMSE per material (Fig. 4) and grouped bars per material and
method (Figs 7, 8)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from ._style import SERIES_COLOURS, _fig_ax, _rc, _wrap, figure, material_label, scale_badge


def rmse_by_material(rmse_svd: Any, rmse: Any, materials: Sequence[str],
                     labels: Sequence[str], *, highlight: Sequence[str] = (),
                     scale: str | bool | None = None) -> Figure:
    """The paper's Fig. 4: per material (sorted by the RMSE of plain SVD), the rank-1 RMSE
    of plain SVD (black) and with each transformation (one marker each; ``highlight``
    labels are drawn as lines), log scale; below it, each transformation's RMSE against
    plain SVD's as a table of colours (one row per transformation, its change in % written in
    each cell), since on a log axis spanning a decade most of the 16 sit on one another."""
    svd = np.asarray(rmse_svd, float)
    R = np.asarray(rmse, float)
    order = np.argsort(np.log(svd))
    x = np.arange(len(order))
    fig, axes = figure(nrows=2, height=3.6 + 0.24 * len(labels) + 0.9)
    axes[0, 0].get_gridspec().set_height_ratios([3.6, 0.24 * len(labels) + 0.9])
    ax, heat = axes[0, 0], axes[1, 0]
    names = [material_label(materials[i]) for i in order]
    with _rc():
        # the highlighted ones as lines in colours of their own; the others as grey dots
        # under one legend entry (16 pastel colours could not be told apart: the table
        # below names each)
        others = [j for j, lab in enumerate(labels) if lab not in highlight]
        for n, j in enumerate(others):
            ax.plot(x, R[order, j], "o", ms=2.5, color="0.6", zorder=2,
                    label="other IDs (each in the table below)" if n == 0 else "_nolegend_")
        for n, lab in enumerate(h for h in labels if h in highlight):
            ax.plot(x, R[order, list(labels).index(lab)], "-o", ms=4, lw=1.2, zorder=3,
                    color=SERIES_COLOURS[(n + 1) % len(SERIES_COLOURS)], label=f"ID {lab}")
        ax.plot(x, svd[order], "-s", color="black", ms=4, lw=1.4, label="plain SVD", zorder=4)
        ax.set_yscale("log")
        ax.set_xticks(x, names, rotation=30, ha="right")
        ax.set_ylabel("rank-1 RMSE")
        ax.set_title("rank-1 RMSE per material, sorted by plain SVD")
        ax.legend(ncols=3, fontsize=7, loc="upper left")

        change = 100 * (R[order] / svd[order, None] - 1)  # (material, transformation)
        # Colour: the log ratio, clipped at ×1.5 either way so that a few large changes do
        # not wash out the small ones; the text gives the true change.
        ratio = np.clip(np.log(R[order] / svd[order, None]).T, -np.log(1.5), np.log(1.5))
        heat.imshow(np.where(np.isfinite(ratio), ratio, np.nan), cmap="RdBu_r",
                    vmin=-np.log(1.5), vmax=np.log(1.5), aspect="auto",
                    interpolation="nearest")
        for (j, i), v in np.ndenumerate(change.T):
            text = ("—" if not np.isfinite(v) else "0" if abs(v) < 0.05 else
                    f"{v:+.0f}" if abs(v) >= 9.5 else f"{v:+.1f}")
            heat.text(i, j, text.replace("-", "−"), ha="center", va="center", fontsize=7,
                      color="white" if np.isfinite(v) and abs(v) > 25 else "black")
        heat.set_xticks(x, names, rotation=30, ha="right")
        heat.set_yticks(np.arange(len(labels)), [f"ID {lab}" for lab in labels], fontsize=7)
        heat.grid(False)
        heat.set_title("change of the rank-1 RMSE against plain SVD, in % "
                       "(blue: smaller, red: larger)")
    return scale_badge(fig, scale)


def grouped_bars(values: Any, groups: Sequence[str], series: Sequence[str], *,
                 ylabel: str = "RMSE", title: str | None = None, logy: bool = False,
                 annotate: bool = True, colors: Sequence[str] | None = None,
                 legend: bool = True, xlabel: str | None = "material", ax=None,
                 errors: Any = None, bounds: Any = None, base: float | None = None,
                 scale: str | bool | None = None) -> Figure:
    """A bar chart with one group of bars per material, one bar per method (Figs 7, 8).
    ``xlabel`` (under the group names) also keeps the scale badge clear of them. On a log
    axis without ``base`` the values are dots, not bars: a bar's length there is measured
    from wherever the axis starts, so a value 3× another drew a bar 3 or 30 times as tall.

    Parameters
    ----------
    values : ndarray of shape (n_groups, n_series)
        NaN and inf (a value not known) get no bar, never one of height 0 that would read
        as a perfect score: "NaN", "inf" or "-inf" is written where the bar would stand, at
        the axis bottom (also with ``annotate=False``). The y range is the finite values',
        from 0 (on a linear axis, down past the most negative value, with a line at 0).
    groups, series : sequences of str
        Group (x axis) and series (legend) labels; ``_`` in a group reads as a space.
    logy : bool
        Logarithmic axis (when every finite value is positive), the values drawn as dots
        unless ``base`` is given.
    annotate : bool
        Write each bar's value above it (3 significant digits).
    colors : sequence of str, optional
        One colour per series (default: the series colours in order).
    legend : bool
        Draw the legend: above the axes when this function makes the figure, inside the
        axes when drawing into ``ax`` (pass False for all but one panel of a figure).
    errors : ndarray of the shape of ``values``, optional
        Half-widths of error bars (a measurement's jitter); NaN draws none.
    bounds : array of str of the shape of ``values``, optional
        Per bar "≥" (the value is a lower bound: a size search that never reached its
        target), "≤" (an upper bound) or "" (exact), written before the value and drawn
        hatched (as a dot: an open triangle pointing to where the value lies), so that a bound
        does not read as a measurement.
    base : float, optional
        Draw each bar from this value instead of the axis' bottom, with a line there: for
        ratios, 1, so that a bar below 1 hangs down from it (on a log axis bars from its
        arbitrary bottom had made ratios of 0.6 rise like gains).
    """
    v = np.asarray(values, dtype=np.float64)
    if v.shape != (len(groups), len(series)):
        raise ValueError(f"grouped_bars: values has shape {v.shape}, expected "
                         f"({len(groups)}, {len(series)}) (groups, series)")
    err = None if errors is None else np.asarray(errors, dtype=np.float64)
    if err is not None and err.shape != v.shape:
        raise ValueError(f"grouped_bars: errors has shape {err.shape}, values {v.shape}")
    if colors is not None and len(colors) != len(series):
        raise ValueError(f"grouped_bars: {len(colors)} colors for {len(series)} series")
    bd = np.full(v.shape, "", dtype=object) if bounds is None else np.asarray(bounds, object)
    if bd.shape != v.shape or not set(bd.ravel()) <= {"", "≥", "≤"}:
        raise ValueError(f"grouped_bars: bounds must hold '', '≥' or '≤' per value, in the "
                         f"shape {v.shape}; got shape {bd.shape}")
    ok = np.isfinite(v)
    cols = list(colors) if colors is not None else [
        SERIES_COLOURS[j % len(SERIES_COLOURS)] for j in range(len(series))]
    own = ax is None
    fin = v[ok] if base is None else np.append(v[ok], base)
    pos = fin[fin > 0]
    log = bool(logy and pos.size == fin.size and fin.size)
    dots = log and base is None
    fig, ax = _fig_ax(ax, height=3.4)
    with _rc():
        x = np.arange(len(groups))
        w = 0.8 / max(len(series), 1)
        rot = 90 if len(series) > 1 else 0
        for i in range(1, len(groups), 2) if dots else ():  # every other group on grey
            ax.axvspan(i - 0.5, i + 0.5, color="0.95", lw=0, zorder=0)
        for j, s in enumerate(series):
            xj = x + (j - (len(series) - 1) / 2) * w
            # a NaN height draws no bar (an inf one would fill the axes): unknown, not 0
            top = np.where(ok[:, j], v[:, j], np.nan)
            if dots:
                ax.plot([], [], "o", color=cols[j], label=_wrap(s))
                for mark, kind in (("o", ""), ("^", "≥"), ("v", "≤")):
                    sel = bd[:, j] == kind
                    ax.scatter(xj[sel], top[sel], s=30, marker=mark, zorder=3, linewidths=1.2,
                               color="white" if kind else cols[j], edgecolors=cols[j])
            else:
                bars = ax.bar(xj, top if base is None else top - base, w * 0.95,
                              bottom=0.0 if base is None else base, label=_wrap(s),
                              color=cols[j])
                for bar, b in zip(bars, bd[:, j], strict=True):
                    if b:
                        bar.set_hatch("////")
                        bar.set_edgecolor("white")
            if err is not None:
                ax.errorbar(xj, v[:, j], yerr=np.where(ok[:, j], err[:, j], np.nan), fmt="none",
                            ecolor="0.15", elinewidth=0.8, capsize=1.5)
            # ... nor widens the x range: keep its slot (a group of NaN) inside the axes
            edges = np.concatenate([xj - w * 0.95 / 2, xj + w * 0.95 / 2])
            ax.update_datalim(np.column_stack([edges, np.zeros_like(edges)]), updatey=False)
            texts = [f"{q}{b:.3g}" if np.isfinite(b) else ""
                     for b, q in zip(v[:, j], bd[:, j], strict=True)]
            if annotate and dots:  # above the dot, clear of its marker
                for xb, b, t in zip(xj, top, texts, strict=True):
                    if t:
                        ax.annotate(t, (xb, b), xytext=(0, 4), textcoords="offset points",
                                    ha="center", va="bottom", fontsize=6, rotation=rot)
            elif annotate:
                ax.bar_label(bars, labels=texts, fontsize=6, padding=1, rotation=rot)
            for xb, b in zip(xj[~ok[:, j]], v[~ok[:, j], j], strict=True):
                # where the value would be written, from the axis bottom (on any y scale)
                ax.annotate("NaN" if np.isnan(b) else f"{b:g}", (xb, 0.0),
                            xycoords=ax.get_xaxis_transform(), xytext=(0, 1),
                            textcoords="offset points", ha="center", va="bottom",
                            fontsize=6, rotation=rot)
        labels = [material_label(g) for g in groups]
        # ~0.07 in per character at the tick font size: rotate when they would touch
        width_in = ax.get_position().width * fig.get_figwidth()
        crowded = len(groups) * (max((len(t) for t in labels), default=0) + 2) * 0.07 > width_in
        ax.set_xticks(x, labels, rotation=(45 if len(groups) > 5 else 35) if crowded else 0,
                      ha="right" if crowded else "center", rotation_mode="anchor")
        ax.set_ylabel(ylabel)
        if xlabel:
            ax.set_xlabel(xlabel)
        inner_legend = bool(legend and not own and len(series))  # (an int once: 5 series, 5x)
        if log:
            ax.set_yscale("log")
            head = (2.5 if annotate else 1.6) * (1 + 0.6 * len(series) * inner_legend)
            ax.set_ylim(pos.min() / 1.6, pos.max() * head)
        else:  # from 0, or below it when a value is negative (a saving that is a loss)
            head = (1.3 if annotate else 1.1) + 0.12 * len(series) * inner_legend
            e = np.nan_to_num(err[ok]) if err is not None else 0.0
            lo, hi = float((fin - e).min(initial=0)), float((fin + e).max(initial=0))
            ax.set_ylim(lo - 0.12 * (hi - lo) if lo < 0 else 0, hi + (hi - lo) * (head - 1) or 1)
            if lo < 0:
                ax.axhline(0.0, color="0.3", lw=0.8)
        if base is not None:
            ax.axhline(base, color="0.3", lw=0.8)
        ax.grid(axis="x", visible=False)
        if dots:
            ax.set_xlim(-0.5, len(groups) - 0.5)
        if legend and len(series):
            if own:
                fig.legend(loc="outside upper center", ncols=min(len(series), 3))
            else:
                ax.legend(loc="upper left", ncols=1, fontsize=7)
        if title:
            ax.set_title(title)
        if annotate:
            _labels_inside(ax)
    return scale_badge(fig, scale)


def _labels_inside(ax, tries: int = 3) -> None:
    """Raise the y axis' top until every value label lies inside the axes (rotated labels
    of the tallest bars stood above them, into the legend)."""
    fig = ax.figure
    for _ in range(tries):
        fig.canvas.draw()
        r = fig.canvas.get_renderer()
        frame = ax.get_window_extent(r)
        top = max((t.get_window_extent(r).y1 for t in ax.texts if t.get_text()),
                  default=frame.y1)
        over = top - frame.y1
        if over <= 0.5:
            return
        lo, hi = ax.get_ylim()
        share = 1.1 * over / frame.height  # of the axis' height, a little more
        if ax.get_yscale() == "log":
            ax.set_ylim(lo, hi * (hi / lo) ** share)
        else:
            ax.set_ylim(lo, hi + (hi - lo) * share)
