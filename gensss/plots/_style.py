"""The book's figure style: the Figure class, rc settings, sizes, colours, the scale badge,
and, from :mod:`gensss.display`, the RGB layout rule and the sRGB encoding every image helper
shares (colour rules there).
"""

from __future__ import annotations

from contextlib import contextmanager
from typing import Any

import matplotlib as mpl
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ..display import LAYOUTS, finite, hwc, srgb  # noqa: F401  (re-exported)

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

    #: Pixels drawn per displayed pixel: a sharp figure on a high-density screen, shown at
    #: the size its inches and ``figure.dpi`` give.
    DENSITY = 2

    def _repr_png_(self) -> tuple[bytes, dict]:
        """The PNG, drawn at :attr:`DENSITY` times ``figure.dpi``, and the ``width`` and
        ``height`` to show it at (Jupyter and nbconvert write them on the ``<img>``)."""
        import io
        import struct

        buf = io.BytesIO()
        self.savefig(buf, format="png", bbox_inches="tight", facecolor="white",
                     dpi=self.dpi * self.DENSITY)
        png = buf.getvalue()
        width, height = struct.unpack(">II", png[16:24])  # the IHDR chunk
        return png, {"width": round(width / self.DENSITY), "height": round(height / self.DENSITY)}


@contextmanager
def _rc():
    with mpl.rc_context(STYLE):
        yield


def figure(ncols: int = 1, nrows: int = 1, *, width: float = WIDTH, height: float | None = None,
           **subplot_kw: Any) -> tuple[Figure, np.ndarray]:
    """A Figure in the book's style and its axes, always a 2-D array ``(nrows, ncols)``."""
    height = height if height is not None else 0.62 * width * nrows / max(ncols, 1) + 0.3
    with _rc():
        fig = BookFigure(figsize=(width, height), layout="constrained")
        FigureCanvasAgg(fig)  # an explicit Agg canvas: renders with no display or pyplot
        axes = fig.subplots(nrows, ncols, squeeze=False, subplot_kw=subplot_kw or None)
    return fig, axes


def _known_scale(scale: str | bool | None = None) -> str | None:
    """The scale a figure's badge names, or None for no badge.

    ``scale`` if it is a name (checked against :data:`gensss.scale.SCALES`); ``False``: no
    badge; ``None``: ``$GENSSS_SCALE`` where that is set (the book sets it for every
    chapter), else no badge -- a figure of one's own data made at no scale says none.
    """
    import os

    from ..scale import check, current

    if scale is False:
        return None
    if scale is None:
        # only a set variable names a scale; unset, current() would say its default
        return current(None) if os.environ.get("GENSSS_SCALE", "").strip() else None
    if not isinstance(scale, str):
        raise TypeError(f"scale must be a scale name, False or None; got {scale!r}")
    return check(scale)


def _input_scale(scale: str | bool | None, result: Any) -> str | bool | None:
    """The ``scale=`` a figure of ``result`` passes to :func:`scale_badge`: ``scale`` where
    given, else the scale ``result`` carries under its ``"scale"`` key (one that holds None
    -- data of no scale, e.g. a user's own -- gives no badge), else None (the environment)."""
    if scale is not None:
        return scale
    if hasattr(result, "get") and "scale" in result:
        return result["scale"] if result["scale"] is not None else False
    return None


def scale_badge(fig: Figure, scale: str | bool | None = None) -> Figure:
    """Write ``scale: <name>`` in the figure's bottom-right corner (once), where a scale is
    known (:func:`_known_scale`: ``scale``, else ``$GENSSS_SCALE``); ``scale=False`` hides
    a badge the figure has. A figure with no known scale is left as it is."""
    name = _known_scale(scale)
    badge = [t for t in fig.texts if t.get_gid() == "gensss-scale"]
    if name is None:
        for t in badge if scale is False else ():
            t.set_text("")          # hidden and out of the layout: no room kept for it
            t.set_visible(False)
            t.set_in_layout(False)
        return fig
    text = f"scale: {name}"
    if badge:
        badge[0].set_text(text)
        badge[0].set_visible(True)
        badge[0].set_in_layout(True)
        return fig
    # a figure-level x label, so that constrained layout keeps it clear of the axes' labels
    fig.supxlabel(text, x=0.995, ha="right", fontsize=7, color="0.45",
                  gid="gensss-scale")
    return fig


# The display transform lives in gensss.display (the image metrics use it too); the
# figures' helpers use it under these names.
_finite, _hwc = finite, hwc


def _panel_note(ax, text: str):
    """A note in the middle of a panel (e.g. "all zero"), black on a white box: readable
    on any colour map."""
    return ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center",
                   fontsize=8, color="black", zorder=5,
                   bbox={"boxstyle": "round,pad=0.3", "facecolor": "white", "alpha": 0.85,
                         "edgecolor": "0.5", "linewidth": 0.5})


def legend_below(ax, *, handles: Any = None, ncols: int | None = None, gap: float = 0.16):
    """The legend of many series under the axes (inside, it covered the curves); ``ncols``
    by default 4 where the axes are wider than 4 inches, else 2."""
    if ncols is None:
        ncols = 4 if ax.get_position().width * ax.figure.get_figwidth() > 4.0 else 2
    return ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -gap),
                     ncols=ncols, fontsize=7)


def label_points(ax, labels: Any, xy: Any, *, offset=(3, 3), **text_kw: Any) -> list:
    """Write ``labels`` beside the points ``xy`` (data coordinates), in the order given.

    Each label goes to the first of four places around its point (``offset`` up and right,
    then down right, up left, down left) whose box overlaps no label already written nor the
    legend, and stays inside the axes clear of their lines, nearer its own point than any
    other (a Pareto front ran through its labels). Where none is clear, the label moves
    farther out (three distances, eight directions) to a place that covers no point, with a
    thin leader line to its point, if that point's centre is off the other markers (half a
    marker's width or more from their centres): beside a cluster of points, a label next to
    the wrong one read as that one's (Fig. 13.3's "GenSSS K=18" stood by K = 19). Where no
    such place is either: the first place if it overlaps no label, else none, the label is
    left out (labels drawn over each other were unreadable). Call it once the axes' scales
    and limits are set. Returns the labels written (matplotlib Annotations)."""
    fig = ax.figure
    if not hasattr(fig.canvas, "get_renderer"):  # a bare Figure(): measured on Agg
        FigureCanvasAgg(fig)
    fig.canvas.draw()  # the layout and limits the labels are measured in
    renderer = fig.canvas.get_renderer()
    paths = [ln.get_transform().transform_path(ln.get_path()) for ln in ax.lines
             if ln.get_linestyle() not in ("None", "", " ") and len(ln.get_xydata()) > 1]
    marks = [ln.get_transform().transform(ln.get_xydata()) for ln in ax.lines
             if ln.get_marker() not in ("None", "", " ", None)]
    marks = np.concatenate(marks) if marks else np.zeros((0, 2))
    pad = 3 * fig.dpi / 72  # a marker's half size, in pixels

    frame = ax.get_window_extent(renderer)

    def gap(box, pts):  # distance of each point to the box, in pixels
        return np.hypot(np.maximum.reduce([box.x0 - pts[:, 0], 0 * pts[:, 0], pts[:, 0] - box.x1]),
                        np.maximum.reduce([box.y0 - pts[:, 1], 0 * pts[:, 1], pts[:, 1] - box.y1]))

    def outside(box):
        return box.x0 < frame.x0 or box.x1 > frame.x1 or box.y0 < frame.y0 or box.y1 > frame.y1

    def on_line(box):
        return any(path.intersects_bbox(box, filled=False) for path in paths)

    def crosses(box, own):  # out of the axes, on a line, or as near another point as its own
        near = marks[np.hypot(*(marks - own).T) > 0.5] if len(marks) else marks
        mine = float(gap(box, own[None])[0])
        return outside(box) or bool((gap(box, near) < mine + 2 * pad).any()) or on_line(box)

    def taken(box):
        return any(box.overlaps(p.get_window_extent(renderer)) for p in placed + obstacles)

    def far(w, h):  # places farther out: the box's nearest edge r points from the point
        for r in (12, 20, 30):
            for a in np.deg2rad(np.arange(8) * 45.0 + 45.0):
                c, s = np.cos(a), np.sin(a)
                yield (r * c - (w if c < -0.3 else w / 2 if abs(c) <= 0.3 else 0),
                       r * s - (h if s < -0.3 else h / 2 if abs(s) <= 0.3 else 0))

    dx, dy = offset
    placed = []
    legend = ax.get_legend()  # a label may not sit on the legend either
    obstacles = [legend] if legend is not None else []
    for text, (x, y) in zip(labels, xy, strict=True):
        t = ax.annotate(text, (x, y), xytext=offset, textcoords="offset points", **text_kw)
        own = ax.transData.transform((x, y))
        w, h = (t.get_window_extent(renderer).size * 72 / fig.dpi)
        best, leader = None, False
        for k, pos in enumerate(((dx, dy), (dx, -dy - h), (-dx - w, dy), (-dx - w, -dy - h))):
            t.xyann = pos
            box = t.get_window_extent(renderer)
            if taken(box):
                continue
            if not crosses(box, own):
                best = pos
                break
            best = pos if k == 0 else best
        else:  # a leader line only to a point drawn apart from the others, or it says nothing
            others = marks[np.hypot(*(marks - own).T) > 0.5] if len(marks) else marks
            apart = not len(others) or float(np.hypot(*(others - own).T).min()) >= pad
            for pos in far(w, h) if apart else ():
                t.xyann = pos
                box = t.get_window_extent(renderer)
                if not (taken(box) or outside(box) or on_line(box)
                        or (len(marks) and (gap(box, marks) < 2 * pad).any())):
                    best, leader = pos, True
                    break
        t.remove()
        if best is not None:
            t = ax.annotate(text, (x, y), xytext=best, textcoords="offset points", **text_kw,
                            **({"arrowprops": {"arrowstyle": "-", "lw": 0.5, "color": "0.45",
                                               "shrinkA": 0, "shrinkB": 2}} if leader else {}))
            placed.append(t)
    return placed


def draw_front(ax, xs: Any, ys: Any, **line_kw: Any) -> None:
    """A Pareto front as a staircase through its points (sorted by cost ``xs``): the best
    accuracy reachable at a cost is the last front point's until the next one (a straight
    segment between two points promised trade-offs in between that no method reaches)."""
    order = np.argsort(np.asarray(xs, float), kind="stable")
    xs, ys = np.asarray(xs, float)[order], np.asarray(ys, float)[order]
    if len(xs) > 1:
        ax.step(xs, ys, where="post", **{"label": "Pareto front", **line_kw})


def _fig_ax(ax, *, width=WIDTH, height=None):
    if ax is not None:
        return ax.figure, ax
    fig, axes = figure(width=width, height=height)
    return fig, axes[0, 0]


def material_label(name: Any) -> str:
    """How the book writes a data set's name in figures, tables and prose: as words
    (``blue_wax`` -> "blue wax"); code and file names keep the name itself."""
    return str(name).replace("_", " ")


#: Marker per method in the comparison figures, so a method reads the same in every chapter.
METHOD_MARKERS = {"GenSSS": "o", "SVD": "s", "Tucker": "^", "Peers et al.": "D",
                  "SubEdit": "v", "homogeneous": "*", "profile blending (Yatagawa et al.)": "P"}


#: Colour per method in every comparison figure: tab10's, in ``METHOD_MARKERS`` order, but
#: profile blending's cyan, not pink (pink beside SubEdit's purple read as one method where
#: their curves lie on each other, Fig. 8.9).
METHOD_COLOURS = dict(zip(METHOD_MARKERS, SERIES_COLOURS[:6] + ("#17becf",), strict=True))


def method_colour(name: str, i: int = 0) -> str:
    """The colour of a method in every comparison figure (:data:`METHOD_COLOURS`); a name
    not listed there gets the ``i``-th series colour after them."""
    if name in METHOD_COLOURS:
        return METHOD_COLOURS[name]
    return SERIES_COLOURS[(len(METHOD_COLOURS) + i) % len(SERIES_COLOURS)]


#: Colour per material of the synthetic lab, wherever materials are the series (Figs 4.2,
#: 7.1-7.4): the same material the same colour in every figure, from matplotlib's Dark2,
#: none of them a method's (tab10's) colour.
MATERIAL_COLOURS = {"blue_wax": "#7570b3", "yellow_wax": "#e6ab02", "jade": "#1b9e77",
                    "artificial_stone": "#a6761d", "chessboard_4x4": "#e7298a",
                    "chessboard_8x8": "#66a61e", "marble_closeup": "#666666",
                    "veined_marble": "#d95f02"}


def series_colour(name: Any, i: int = 0) -> str:
    """The colour of a series: a material's own (:data:`MATERIAL_COLOURS`) where ``name`` is
    one, else the ``i``-th series colour."""
    return MATERIAL_COLOURS.get(str(name), SERIES_COLOURS[i % len(SERIES_COLOURS)])


def lighter(colour: Any, share: float = 0.55) -> tuple[float, float, float]:
    """``colour`` mixed with white (``share`` of white): a second series of the same method
    that reads as its own, not as another method's colour."""
    r, g, b = mpl.colors.to_rgb(colour)
    return (r + (1 - r) * share, g + (1 - g) * share, b + (1 - b) * share)


def _wrap(label: str, width: int = 34) -> str:
    import textwrap

    return "\n".join(textwrap.wrap(str(label), width)) or str(label)


def _label_log_minors(axis, lo: float, hi: float) -> None:
    """Label a log ``axis`` showing ``lo``..``hi`` in plain numbers, the decades and the
    minor ticks between them: all of these (2..9 times a power of ten) where it spans less
    than a decade, else the 2s and 5s, so that they do not run together; all in one small
    font."""
    from matplotlib.ticker import FuncFormatter

    axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    keep = range(2, 10) if hi / lo < 10 else (2, 5)
    axis.set_minor_formatter(FuncFormatter(
        lambda v, _, keep=keep: f"{v:.2g}" if v > 0 and round(
            v / 10 ** np.floor(np.log10(v))) in keep else ""))
    axis.set_tick_params(which="both", labelsize=7)  # one size: a decade stood out among them
    # and one line: a minor tick is shorter, so its label sat nearer the axis ("0.1" below
    # 0.05 and 0.2 on a log x axis)
    major = axis.get_major_ticks()[0] if axis.get_major_ticks() else None
    minor = axis.get_minor_ticks()[0] if axis.get_minor_ticks() else None
    if major is not None and minor is not None:
        axis.set_tick_params(which="minor", pad=major.get_pad() + major.get_tick_padding()
                             - minor.get_tick_padding())
