"""The book's figure style: the Figure class, rc settings, sizes, colours, the scale badge
and the sRGB encoding every image helper shares.

Colour rules: linear RGB is encoded for display with ``colour.cctf_encoding(x, "sRGB")``,
never an ad-hoc gamma; colour differences are CIEDE2000 (:func:`gensss.metrics.delta_e2000`).
"""

from __future__ import annotations

from contextlib import contextmanager
from typing import Any

import matplotlib as mpl
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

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


def _scale_name(scale: str | None) -> str:
    from ..scale import current

    return current(scale)


def scale_badge(fig: Figure, scale: str | None = None) -> Figure:
    """Write ``scale: <name>`` in the figure's bottom-right corner (once)."""
    text = f"scale: {_scale_name(scale)}"
    for t in fig.texts:
        if t.get_gid() == "gensss-scale":
            t.set_text(text)
            return fig
    # a figure-level x label, so that constrained layout keeps it clear of the axes' labels
    fig.supxlabel(text, x=0.995, ha="right", fontsize=7, color="0.45",
                  gid="gensss-scale")
    return fig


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

    from ..data import is_positive_real

    if not is_positive_real(exposure):
        raise ValueError(f"exposure must be a positive finite number, got {exposure!r}")
    x = np.clip(_finite(linear) * exposure, 0.0, 1.0)
    return np.clip(np.asarray(colour.cctf_encoding(x, function="sRGB")), 0.0, 1.0)


def _fig_ax(ax, *, width=WIDTH, height=None):
    if ax is not None:
        return ax.figure, ax
    fig, axes = figure(width=width, height=height)
    return fig, axes[0, 0]


#: Marker per method in the comparison figures, so a method reads the same in every chapter.
METHOD_MARKERS = {"GenSSS": "o", "SVD": "s", "Tucker": "^", "Peers et al.": "D",
                  "SubEdit": "v", "homogeneous": "*", "profile blending (Yatagawa et al.)": "P"}


def method_colour(name: str, i: int = 0) -> str:
    """The colour of a method in every comparison figure (``METHOD_MARKERS`` order); a name
    not listed there gets the ``i``-th series colour after them."""
    order = list(METHOD_MARKERS)
    j = order.index(name) if name in order else len(order) + i
    return SERIES_COLOURS[j % len(SERIES_COLOURS)]


def _wrap(label: str, width: int = 34) -> str:
    import textwrap

    return "\n".join(textwrap.wrap(str(label), width)) or str(label)
