"""Scatter figures: accuracy against time and against storage, with the Pareto front."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from ..metrics import pareto_front
from ._style import (
    METHOD_MARKERS,
    SERIES_COLOURS,
    _fig_ax,
    _rc,
    draw_front,
    label_points,
    method_colour,
    scale_badge,
)

_POINT_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*", "<", ">")


def _readable_log_ticks(axis, values) -> None:
    """Tick labels on a log axis as plain numbers: 1-2-5 steps where the data span a decade
    or more, every 1..9 step where they span less (matplotlib's default then labels minor
    ticks as 3x10^-1, 4x10^-1, ... that run into each other)."""
    from matplotlib import ticker

    v = np.asarray([x for x in values if x > 0], dtype=float)
    if v.size == 0:
        return
    span = np.log10(v.max() / v.min()) if v.size > 1 else 0.0
    # (1.5 too under a decade: Fig. 4.2's points at 1.45-1.8 s had no tick past 1)
    subs = (1.0, 2.0, 5.0) if span >= 1 else (1.0, 1.5, *np.arange(2.0, 10.0))
    axis.set_major_locator(ticker.LogLocator(subs=subs))
    axis.set_major_formatter(ticker.FuncFormatter(lambda x, _: f"{x:.3g}"))
    axis.set_minor_formatter(ticker.NullFormatter())


def accuracy_vs_time(points: Any, *, xlabel: str = "fit time (s)", ylabel: str = "RMSE",
                     logx: bool = True, logy: bool = True, front: bool = True,
                     label_front: bool = False, title: str | None = None, ax=None,
                     scale: str | bool | None = None) -> Figure:
    """RMSE against seconds, one point per method or setting, named in the legend.

    Parameters
    ----------
    points : mapping or sequence
        ``{label: (seconds, rmse)}`` or a sequence of mappings with keys ``label``,
        ``seconds``, ``rmse``. With ``front=True`` the Pareto front (no point both faster
        and more accurate) is joined by a line. Each point has its own marker and colour,
        drawn hollow, so points at the same place stay visible (labels beside the points
        ran into each other there); no two of up to 100 points share both (the colour and
        marker cycles, ten each, had repeated their pair every ten points: Fig. 4.2's ID 14
        looked like ID 4).
    label_front : bool
        Also write the front's labels beside their points (:func:`label_points`).
    """
    if isinstance(points, Mapping):
        rows = [(str(k), float(v[0]), float(v[1])) for k, v in points.items()]
    else:
        rows = [(str(p["label"]), float(p["seconds"]), float(p["rmse"])) for p in points]
    rows = [r for r in rows if np.isfinite(r[1]) and np.isfinite(r[2])]
    fig, ax = _fig_ax(ax, height=3.4)
    with _rc():
        for i, (lab, t, e) in enumerate(rows):
            n = len(_POINT_MARKERS)
            ax.plot([t], [e], ls="", marker=_POINT_MARKERS[(i + i // n) % n], ms=8,
                    mfc="none", mew=1.6, color=SERIES_COLOURS[i % len(SERIES_COLOURS)],
                    label=lab)
        if front and len(rows) > 1:
            fr = pareto_front([{"t": t, "e": e} for _, t, e in rows], "t", "e")
            draw_front(ax, [p["t"] for p in fr], [p["e"] for p in fr], color="0.6", lw=0.8,
                       zorder=0)
        if rows:
            ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0),
                      borderaxespad=0.0)
        if logx and rows and all(t > 0 for _, t, _ in rows):
            ax.set_xscale("log")
            _readable_log_ticks(ax.xaxis, [t for _, t, _ in rows])
        if logy and rows and all(e > 0 for _, _, e in rows):
            ax.set_yscale("log")
            _readable_log_ticks(ax.yaxis, [e for _, _, e in rows])
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.set_title(title or "accuracy against time")
        if not rows:
            ax.text(0.5, 0.5, "no points", transform=ax.transAxes, ha="center")
        if label_front and front and len(rows) > 1:
            at = {(t, e): lab for lab, t, e in rows}
            label_points(ax, [at[p["t"], p["e"]] for p in fr], [(p["t"], p["e"]) for p in fr],
                         fontsize=7)
    return scale_badge(fig, scale)


def cost_scatter(points: Sequence[Mapping], *, x: str = "bytes", xlabel: str | None = None,
                 front: bool = True, annotate: bool = True, title: str | None = None,
                 legend: bool = True, ax=None, scale: str | bool | None = None) -> Figure:
    """RMSE against a cost (storage or fit seconds), one series per method.

    Parameters
    ----------
    points : sequence of mappings
        Keys ``method``, ``label``, ``rmse`` and ``x`` (e.g. ``bytes`` or ``seconds``);
        ``x + "_max"`` where the cost was measured over rounds (the point is the fastest, a
        bar reaches the slowest).
        Points of one method are joined in the order given (their sizes, say, so that a
        noisy fit time does not zigzag the line); with ``front=True`` the Pareto front over
        all points (no point both cheaper and more accurate) is drawn dashed. Points whose
        ``x`` is not positive cannot sit on the log axis and are left out.
    x : str
        The cost key; ``bytes`` is shown in MB of 2^20 bytes, as the paper and the book's
        tables write sizes (:func:`gensss.storage.format_size`).
    legend : bool
        Draw the legend in the axes (False: the caller draws one for several panels).
    """
    pts = [p for p in points if np.isfinite(p[x]) and np.isfinite(p["rmse"]) and p[x] > 0]
    div = 2 ** 20 if x == "bytes" else 1.0
    fig, ax = _fig_ax(ax, height=3.4)
    with _rc():
        methods = list(dict.fromkeys(p["method"] for p in pts))
        labels = []
        for i, m in enumerate(methods):
            mp = [p for p in pts if p["method"] == m]
            xs = np.array([p[x] for p in mp]) / div
            ys = np.array([p["rmse"] for p in mp])
            ax.plot(xs, ys, "-", marker=METHOD_MARKERS.get(m, "o"), ms=4, lw=0.9,
                    color=method_colour(m, i), label=m)
            # a cost measured over several rounds: its fastest (the point) to its slowest
            hi = np.array([p.get(f"{x}_max", p[x]) for p in mp]) / div
            if (hi > xs).any():
                ax.errorbar(xs, ys, xerr=[np.zeros_like(xs), hi - xs], fmt="none", lw=0.7,
                            capsize=1.5, color=method_colour(m, i))
            if annotate and len(mp) <= 6:
                labels += [(p["label"], (xx, yy)) for p, xx, yy in zip(mp, xs, ys, strict=True)]
        if front and len(pts) > 1:
            fr = pareto_front(pts, x)
            draw_front(ax, [p[x] / div for p in fr], [p["rmse"] for p in fr], ls="--",
                       color="0.4", lw=1.0, zorder=0)
        if pts:
            ax.set_xscale("log")
            if all(p["rmse"] > 0 for p in pts):
                ax.set_yscale("log")
        ax.set_xlabel(xlabel or ("storage (MB = $2^{20}$ bytes)" if x == "bytes" else x))
        ax.set_ylabel("RMSE")
        ax.set_title(title or "")
        if ax.lines and legend:
            ax.legend(ncols=2, fontsize=7)
        elif not ax.lines:
            ax.text(0.5, 0.5, "no points", transform=ax.transAxes, ha="center")
        if labels:
            label_points(ax, [t for t, _ in labels], [p for _, p in labels], offset=(3, 2),
                         fontsize=6, color="0.3")
    return scale_badge(fig, scale)
