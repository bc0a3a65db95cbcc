"""Plotting helpers the book's chapters share: one look, colours through colour-science.

Every helper returns a :class:`matplotlib.figure.Figure` built without pyplot, so it works
headless under any backend (Agg renders it) and a notebook shows it exactly once when the
cell returns it.

A figure carries a footer ``scale: <name>`` where a scale is known: ``scale=<name>``, else
the scale its input carries (a result dict's ``"scale"``; ``None`` there, as for one's own
data, means none), else ``$GENSSS_SCALE`` where it is set (the book sets it, so every
chapter's figure names its scale). A figure of one's own data with none of these has no
footer; ``scale=False`` leaves it off in any case (:func:`scale_badge`).

RGB maps and images may be channels first, (3, H, W), or last, (H, W, 3): the axis of
length 3 holds the channels. Where both the first and the last axis are 3, an input is
read in the layout the package gives it: texel maps (albedo, irradiance E, exitance B) as
(3, H, W), like :class:`gensss.ScatteringData`; rendered images as (h, w, 3), like
:func:`gensss.render.render`.

False-colour maps of values (:func:`value_map`, :func:`matrix_image`,
:func:`difference_image`, :func:`delta_e_image`) show NaN and inf in a colour the colour
map lacks, with a note counting them, and scale their colours to the finite values;
display images (:func:`srgb`) show them black.

One module per kind of figure, every public name re-exported here (``plots.albedo_image``):

- :mod:`._style` -- :class:`BookFigure`, :func:`figure`, the rc ``STYLE``, colours
  (``CHANNEL_COLOURS``, ``SERIES_COLOURS``, :func:`method_colour`, :func:`lighter`,
  ``MATERIAL_COLOURS`` and :func:`series_colour` for series that are materials,
  ``METHOD_MARKERS``),
  :func:`scale_badge`, the RGB layout rule and :func:`srgb`;
- :mod:`.images` -- albedo maps, matrices, difference and CIEDE2000 images, landscapes,
  response grids, value maps;
- :mod:`.lines` -- GA convergence, RMSE against K, profiles, validation, series, CDFs;
- :mod:`.diagrams` -- the method's stages from a real fit (Figs 1, 5 and 6);
- :mod:`.bars` -- Fig. 4's RMSE per material and grouped bars;
- :mod:`.scatter` -- accuracy against time and storage;
- :mod:`.renders` -- rendered images, ×10 differences, PSNR and stage times against K;
- :mod:`.tables` -- Markdown tables and prose (:func:`readable`: the data sets' names as words).

Colour rules: linear RGB is encoded for display with ``colour.cctf_encoding(x, "sRGB")``,
never an ad-hoc gamma; colour differences are CIEDE2000 (:func:`gensss.metrics.delta_e2000`).

Examples
--------
>>> import numpy as np
>>> from gensss import plots
>>> fig = plots.albedo_image(np.full((3, 4, 5), 0.5), scale="smoke")
>>> fig.axes[0].images[0].get_array().shape
(4, 5, 3)
>>> [t.get_text() for t in fig.texts]
['scale: smoke']
"""

from __future__ import annotations

from ._style import (
    CHANNEL_COLOURS,
    MATERIAL_COLOURS,
    METHOD_MARKERS,
    SERIES_COLOURS,
    STYLE,
    WIDTH,
    BookFigure,
    figure,
    lighter,
    material_label,
    method_colour,
    scale_badge,
    series_colour,
    srgb,
)
from .bars import grouped_bars, rmse_by_material
from .diagrams import error_chain, framework, rank1_step
from .images import (
    albedo_comparison,
    albedo_grid,
    albedo_image,
    albedo_points,
    delta_e_image,
    difference_image,
    gene_landscape,
    matrix_image,
    matrix_pair,
    response_grid,
    value_map,
)
from .lines import (
    accuracy_vs_k,
    error_cdf,
    ga_convergence,
    profile_lines,
    series_plot,
    sweep_panels,
    validation_profiles,
)
from .renders import (
    auto_exposure,
    k_sweep_figure,
    pipeline_maps,
    psnr_vs_time,
    render_images,
    render_rows,
    transport_cost_figure,
)
from .scatter import accuracy_vs_time, cost_scatter
from .tables import Markdown, genes, markdown_table, numbers, readable, span

__all__ = [
    "Markdown",
    "accuracy_vs_k",
    "accuracy_vs_time",
    "albedo_comparison",
    "albedo_grid",
    "albedo_image",
    "albedo_points",
    "auto_exposure",
    "BookFigure",
    "CHANNEL_COLOURS",
    "cost_scatter",
    "span",
    "sweep_panels",
    "delta_e_image",
    "difference_image",
    "error_cdf",
    "error_chain",
    "figure",
    "framework",
    "ga_convergence",
    "k_sweep_figure",
    "gene_landscape",
    "genes",
    "grouped_bars",
    "markdown_table",
    "numbers",
    "material_label",
    "matrix_image",
    "matrix_pair",
    "lighter",
    "method_colour",
    "series_colour",
    "MATERIAL_COLOURS",
    "METHOD_MARKERS",
    "pipeline_maps",
    "transport_cost_figure",
    "profile_lines",
    "readable",
    "psnr_vs_time",
    "render_images",
    "render_rows",
    "rank1_step",
    "response_grid",
    "rmse_by_material",
    "scale_badge",
    "SERIES_COLOURS",
    "series_plot",
    "srgb",
    "STYLE",
    "validation_profiles",
    "value_map",
    "WIDTH",
]
