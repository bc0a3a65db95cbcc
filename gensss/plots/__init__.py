"""Plotting helpers the book's chapters share: one look, colours through colour-science.

Every helper returns a :class:`matplotlib.figure.Figure` built without pyplot, so it works
headless under any backend (Agg renders it) and a notebook shows it exactly once when the
cell returns it. Every figure carries a footer ``scale: <name>`` naming the
``GENSSS_SCALE`` that made it.

One module per kind of figure, every public name re-exported here (``plots.albedo_image``):

- :mod:`._style` -- :class:`BookFigure`, :func:`figure`, the rc ``STYLE``, colours
  (``CHANNEL_COLOURS``, ``SERIES_COLOURS``, :func:`method_colour`, ``METHOD_MARKERS``),
  :func:`scale_badge` and :func:`srgb`;
- :mod:`.images` -- albedo maps, matrices, difference and CIEDE2000 images, landscapes,
  response grids, value maps;
- :mod:`.lines` -- GA convergence, RMSE against K, profiles, validation, series, CDFs;
- :mod:`.diagrams` -- the method's stages from a real fit (Figs 1, 5 and 6);
- :mod:`.bars` -- Fig. 4's RMSE per material and grouped bars;
- :mod:`.scatter` -- accuracy against time and storage;
- :mod:`.renders` -- rendered images, ×10 differences, PSNR and stage times against K;
- :mod:`.tables` -- Markdown tables.

Colour rules: linear RGB is encoded for display with ``colour.cctf_encoding(x, "sRGB")``,
never an ad-hoc gamma; colour differences are CIEDE2000 (:func:`gensss.metrics.delta_e2000`).

Examples
--------
>>> import numpy as np
>>> from gensss import plots
>>> fig = plots.albedo_image(np.full((3, 4, 5), 0.5), scale="smoke")
>>> fig.axes[0].images[0].get_array().shape
(4, 5, 3)
"""

from __future__ import annotations

from ._style import (
    CHANNEL_COLOURS,
    METHOD_MARKERS,
    SERIES_COLOURS,
    STYLE,
    WIDTH,
    BookFigure,
    figure,
    method_colour,
    scale_badge,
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
from .tables import markdown_table

__all__ = [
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
    "grouped_bars",
    "markdown_table",
    "matrix_image",
    "matrix_pair",
    "method_colour",
    "METHOD_MARKERS",
    "pipeline_maps",
    "transport_cost_figure",
    "profile_lines",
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
