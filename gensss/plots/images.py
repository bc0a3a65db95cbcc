"""Image figures: albedo maps (sRGB), (N, D) matrices, false-colour differences and
CIEDE2000 maps, fitness landscapes, response grids and per-texel value maps."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from matplotlib import patheffects
from matplotlib.colors import LogNorm, Normalize
from matplotlib.figure import Figure

from ._style import WIDTH, _fig_ax, _finite, _hwc, _rc, figure, scale_badge, srgb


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
    with _rc():
        ax.imshow(srgb(rgb, exposure), interpolation="nearest")
        _image_axes(ax, (title or "albedo (sRGB)") + note)
    return scale_badge(fig, scale)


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
    with _rc():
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
    with _rc():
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
    from ..metrics import delta_e2000

    ref, tst = _hwc(reference), _hwc(test)
    if ref.shape != tst.shape:
        raise ValueError(f"reference {ref.shape} and test {tst.shape} differ in shape")
    de = _finite(delta_e2000(np.clip(_finite(ref), 0, None), np.clip(_finite(tst), 0, None)))
    p95 = float(np.percentile(de, 95)) if de.size else 0.0
    vmax = vmax if vmax is not None else max(5.0, p95)
    fig, ax = _fig_ax(ax, width=4.0, height=4.0 * de.shape[0] / max(de.shape[1], 1) + 0.5)
    with _rc():
        im = ax.imshow(de, cmap=cmap, vmin=0, vmax=vmax)
        _image_axes(ax, title or f"ΔE00: mean {de.mean():.2f}, 95th pct. {p95:.2f}")
        fig.colorbar(im, ax=ax, shrink=0.85, pad=0.01, label="ΔE00 (CIEDE2000)")
    return scale_badge(fig, scale)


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


def gene_landscape(alpha: Any, range_: Any, values: Any, *, points: Mapping | None = None,
                   xlabel: str = "range (texels)", ylabel: str = "alpha",
                   title: str = "fitness over the genes (all rows)",
                   scale: str | None = None) -> Figure:
    """A grid of fitness values over two genes (log colours) with the optimizers' results
    marked: ``points`` = {label: (alpha, range)}."""
    a, r, v = np.asarray(alpha, float), np.asarray(range_, float), _finite(values)
    fig, axes = figure(height=3.4)
    ax = axes[0, 0]
    with _rc():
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


def albedo_points(albedo: Any, points: Sequence[tuple[int, int]], *, title: str | None = None,
                  ax=None, scale: str | None = None) -> Figure:
    """The albedo map (sRGB) with the texels ``points`` = [(x, y), ...] marked 1, 2, ..."""
    fig, ax = _fig_ax(ax, width=3.0, height=3.0)
    albedo_image(albedo, title=title or "albedo", ax=ax, scale=scale)
    with _rc():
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
    with _rc():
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
    with _rc():
        im = ax.imshow(a, cmap=cmap, vmin=vmin, vmax=vmax)
        _image_axes(ax, title)
        if colorbar:
            fig.colorbar(im, ax=ax, shrink=0.85, pad=0.02, label=label)
    return scale_badge(fig, scale)
