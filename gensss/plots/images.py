"""Image figures: albedo maps (sRGB), (N, D) matrices, false-colour differences and
CIEDE2000 maps, fitness landscapes, response grids and per-texel value maps."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from matplotlib import patheffects
from matplotlib.colors import LogNorm, Normalize
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter

from ._style import (
    WIDTH,
    _fig_ax,
    _finite,
    _hwc,
    _panel_note,
    _rc,
    _wrap,
    figure,
    material_label,
    scale_badge,
    srgb,
)

#: Colours for NaN and inf in a false-colour map, by name: :func:`_bad_cmap` takes the one
#: farthest from every colour of the map, so a non-finite value never reads as a value.
_BAD_COLOURS = {"magenta": "#ff00ff", "cyan": "#00ffff", "grey": "#808080",
                "green": "#00ff00"}


def _bad_cmap(cmap: Any):
    """``cmap`` (a name or a Colormap) with its "bad" colour, the one NaN and inf show in,
    set to the colour of :data:`_BAD_COLOURS` farthest (RGB distance) from all the map's
    colours; returns (colour map, that colour's name)."""
    import matplotlib as mpl
    from matplotlib.colors import to_rgb

    cm = mpl.colormaps[cmap] if isinstance(cmap, str) else cmap
    lut = cm(np.linspace(0.0, 1.0, 256))[:, :3]
    name = max(_BAD_COLOURS, key=lambda n: float(
        np.min(np.linalg.norm(lut - np.array(to_rgb(_BAD_COLOURS[n])), axis=1))))
    return cm.with_extremes(bad=_BAD_COLOURS[name]), name


def _false_colour(ax, values: np.ndarray, cmap: Any, *, noun: str = "values",
                  whole: np.ndarray | None = None, **imshow_kw):
    """``ax.imshow`` of a scalar map whose NaN and inf show in the colour map's bad colour
    (:func:`_bad_cmap`), not as a value, with a note counting them (in ``whole``, the
    array ``values`` shows a sample of, where given) added under the panel's x label (set
    that first), where it hides no value; the colour scale is the finite values' (pass
    ``norm`` or ``vmin``/``vmax`` to set it). Returns the image."""
    a = np.asarray(values, dtype=np.float64)
    cm, colour = _bad_cmap(cmap)
    im = ax.imshow(np.where(np.isfinite(a), a, np.nan), cmap=cm, **imshow_kw)
    _bad_note(ax, a if whole is None else whole, colour, noun)
    return im


def _bad_note(ax, values: Any, colour: str, noun: str = "values") -> None:
    """Count the NaN and inf of ``values`` (shown in the bad colour ``colour``) in a note
    under the panel's x label (set that first); none: no note."""
    w = np.asarray(values, dtype=np.float64)
    n = int((~np.isfinite(w)).sum())
    if n:
        what = f"all {w.size} {noun}" if n == w.size else f"{n} of {w.size} {noun}"
        note = f"{what}\nNaN or inf ({colour})"     # two short lines: fits a small panel
        ax.set_xlabel(f"{ax.get_xlabel()}\n{note}" if ax.get_xlabel() else note)


def _finite_range(a: np.ndarray, vmin: float | None, vmax: float | None):
    """``vmin``, ``vmax`` where given, else the finite values' minimum and maximum ((0, 1)
    where there are none)."""
    fin = a[np.isfinite(a)]
    lo = float(fin.min()) if fin.size else 0.0
    hi = float(fin.max()) if fin.size else 1.0
    return (lo if vmin is None else vmin), (hi if vmax is None else vmax)


def _image_axes(ax, title, fontsize=None):
    ax.set_xticks([])
    ax.set_yticks([])
    ax.grid(False)
    for s in ax.spines.values():
        s.set_visible(False)
    if title:
        ax.set_title(title, fontsize=fontsize)


def albedo_image(albedo: Any, *, exposure: float | None = None, title: str | None = None,
                 ax=None, scale: str | bool | None = None) -> Figure:
    """Show a linear-RGB albedo map as an sRGB image.

    Parameters
    ----------
    albedo : ndarray of shape (3, H, W) or (H, W, 3)
        Linear diffuse albedo, e.g. ``data.albedo()`` (sum over d of R'(x_i, d)). The axis
        of length 3 holds the channels; a (3, H, 3) array, where both ends could, is read
        as (3, H, W), the package's layout of texel maps (give a 3-row (H, W, 3) image as
        ``np.moveaxis(a, -1, 0)``). NaN and inf show black (:func:`srgb`).
    exposure : float, optional
        Multiplier before encoding. Default: 1 (albedo is at most 1 by construction); where
        the map is dark (max < 0.05), it is scaled so its maximum shows at 1 and the title
        says so, since an all-black panel tells nothing.
    """
    rgb = _hwc(albedo, name="albedo")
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
                 scale: str | bool | None = None) -> Figure:
    """One (N, D) matrix, e.g. R'(x_i, d) of one channel, as an image.

    With ``log=True`` the colour scale is logarithmic from ``floor`` (default: max · 1e-6)
    to the maximum; entries at or below the floor (zeros: x_o outside the sample) show in
    the lowest colour. More than ``max_rows`` rows are shown as every k-th row (the label
    says so; the ticks still count the matrix's rows). NaN and inf entries show in a colour
    not in ``cmap`` and a note counts them (over the whole matrix); the colour scale is the
    finite entries'. A matrix with no non-zero finite entry gives a panel saying so.
    """
    raw = np.asarray(matrix, dtype=np.float64)
    if raw.ndim != 2:
        raise ValueError(f"matrix_image expects an (N, D) matrix, got shape {raw.shape}")
    n_bad = int((~np.isfinite(raw)).sum())
    a, step = _row_sample(raw, max_rows)
    ok = np.isfinite(a)
    fin = a[ok]
    fig, ax = _fig_ax(ax, height=3.2)
    with _rc():
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel + (f" (1 row in {step} shown)" if step > 1 else ""))
        peak = float(np.abs(fin).max(initial=0.0))
        kw = {"noun": "entries", "whole": raw, "aspect": "auto"}
        if peak == 0.0:
            im = _false_colour(ax, np.where(ok, 0.0, np.nan), cmap, vmin=0, vmax=1, **kw)
            if n_bad < raw.size:       # else the bad-value note says it all
                _panel_note(ax, "all zero" if not n_bad else "finite entries all zero")
            norm = None
        elif log and (fin > 0).any():
            lo = floor if floor is not None else peak * 1e-6
            lo = max(lo, np.finfo(float).tiny)
            norm = LogNorm(vmin=lo, vmax=max(peak, lo * 10))
            im = _false_colour(ax, np.where(ok, np.clip(a, lo, None), np.nan), cmap,
                               norm=norm, **kw)
        else:
            norm = Normalize(vmin=float(fin.min()), vmax=float(fin.max()) or 1.0)
            im = _false_colour(ax, a, cmap, norm=norm, **kw)
        ax.grid(False)
        if step > 1:  # the ticks count the matrix's rows, not the rows drawn
            ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v * step:.0f}"))
        if title:
            ax.set_title(title)
        if norm is not None and colorbar:
            fig.colorbar(im, ax=ax, shrink=0.9, pad=0.01)
    return scale_badge(fig, scale)


def matrix_pair(before: Any, after: Any, *, titles: Sequence[str] = (
        "measured $R'(x_i, d)$", "transformed $R''(x_i, d)$"), log: Sequence[bool] = (True, True),
        change: bool = False, top: float | None = None, max_rows: int = 2048,
        scale: str | bool | None = None) -> Figure:
    """Two (N, D) matrices side by side: the data before and after the transformation.

    ``change``: a third panel, where over the offsets the transformation acts beyond the
    normalization: ``max_i |after - before / top|`` per offset d, as the k x k kernel
    (d = 0 at the centre; D must be a square). ``top`` is the maximum the transformation
    divides by (default ``before``'s; pass the whole channel's where ``before`` is a crop).
    (On log scales that differ by the normalization alone, two panels of a transformation
    acting at d = 0 only looked the same, and one changed column of 625 drawn as a
    column of the matrix was a line too faint to see.)"""
    fig, axes = figure(3 if change else 2, 1, height=3.4)
    for ax, m, t, lg in zip(axes[0], (before, after), titles, log, strict=False):
        matrix_image(m, log=lg, title=t, ax=ax, max_rows=max_rows, scale=scale)
    axes[0, 1].set_ylabel("")
    if change:
        b = np.asarray(before, dtype=np.float64)
        top = top if top is not None else float(np.nanmax(np.abs(b), initial=0.0)) or 1.0
        k = int(round(np.sqrt(b.shape[1])))
        if k * k != b.shape[1]:
            raise ValueError(f"matrix_pair(change=True): D = {b.shape[1]} offsets is not a "
                             "k x k kernel")
        d = np.nanmax(np.abs(np.asarray(after, dtype=np.float64) - b / top), axis=0)
        ax = axes[0, 2]
        with _rc():
            im = ax.imshow(d.reshape(k, k), cmap="viridis", vmin=0,
                           vmax=float(d.max()) or 1.0, interpolation="nearest",
                           extent=(-k / 2, k / 2, k / 2, -k / 2))
            ax.set_title("$|R'' - R'/\\max R'|$,\nlargest over $x_i$")
            ax.set_xlabel("offset $d_x$ (texels)")
            ax.set_ylabel("offset $d_y$ (texels)")
            ax.grid(False)
            fig.colorbar(im, ax=ax, shrink=0.6, pad=0.02)
    return scale_badge(fig, scale)


def _abs_difference(reference: Any, test: Any, gain: float) -> np.ndarray:
    """(H, W): ``gain · max_c |reference − test|`` clipped to [0, 1] (linear RGB inputs);
    NaN where a channel of either is NaN or inf (a difference that is not a number)."""
    ref = _hwc(reference, name="reference").astype(np.float64)
    tst = _hwc(test, name="test").astype(np.float64)
    if ref.shape != tst.shape:
        raise ValueError(f"reference {ref.shape} and test {tst.shape} differ in shape")
    bad = ~(np.isfinite(ref) & np.isfinite(tst)).all(axis=-1)
    d = np.clip(gain * np.abs(_finite(ref) - _finite(tst)).max(axis=-1), 0, 1)
    return np.where(bad, np.nan, d)


def difference_image(reference: Any, test: Any, *, gain: float = 10.0, cmap: str = "inferno",
                     title: str | None = None, ax=None, scale: str | bool | None = None) -> Figure:
    """False-colour absolute difference ×``gain`` (the paper's ×10 images).

    Both images are linear RGB, (3, H, W) or (H, W, 3) (a (3, H, 3) array is read as
    (3, H, W), the package's layout of texel maps). The panel shows
    ``gain · max_c |reference − test|`` clipped to [0, 1] on ``cmap``; a pixel with a NaN
    or inf channel shows in a colour not in ``cmap``, counted in a note.
    """
    diff = _abs_difference(reference, test, gain)
    fig, ax = _fig_ax(ax, width=4.0, height=4.0 * diff.shape[0] / max(diff.shape[1], 1) + 0.5)
    with _rc():
        im = _false_colour(ax, diff, cmap, noun="pixels", vmin=0, vmax=1)
        _image_axes(ax, title or f"|difference| ×{gain:g}")
        fig.colorbar(im, ax=ax, shrink=0.85, pad=0.01, label=f"|difference| × {gain:g}")
    return scale_badge(fig, scale)


def delta_e_image(reference: Any, test: Any, *, vmax: float | None = None, cmap: str = "viridis",
                  title: str | None = None, ax=None, scale: str | bool | None = None) -> Figure:
    """CIEDE2000 colour difference per pixel between two linear-RGB images.

    Images as :func:`difference_image` takes them. The title gives the mean and the 95th
    percentile (of the pixels whose channels are all finite; the others show in a colour
    not in ``cmap``, counted in a note); ΔE00 ≈ 1 is a just noticeable difference, which
    makes ``vmax`` default to max(5, 95th percentile).
    """
    from ..metrics import delta_e2000

    ref = _hwc(reference, name="reference").astype(np.float64)
    tst = _hwc(test, name="test").astype(np.float64)
    if ref.shape != tst.shape:
        raise ValueError(f"reference {ref.shape} and test {tst.shape} differ in shape")
    bad = ~(np.isfinite(ref) & np.isfinite(tst)).all(axis=-1)
    de = _finite(delta_e2000(np.clip(_finite(ref), 0, None), np.clip(_finite(tst), 0, None)))
    de = np.where(bad, np.nan, de)
    fin = de[~bad]
    p95 = float(np.percentile(fin, 95)) if fin.size else 0.0
    mean = float(fin.mean()) if fin.size else 0.0
    vmax = vmax if vmax is not None else max(5.0, p95)
    fig, ax = _fig_ax(ax, width=4.0, height=4.0 * de.shape[0] / max(de.shape[1], 1) + 0.5)
    with _rc():
        im = _false_colour(ax, de, cmap, noun="pixels", vmin=0, vmax=vmax)
        _image_axes(ax, title or f"ΔE00: mean {mean:.2f}, 95th pct. {p95:.2f}")
        fig.colorbar(im, ax=ax, shrink=0.85, pad=0.01, label="ΔE00 (CIEDE2000)")
    return scale_badge(fig, scale)


def albedo_grid(maps: Mapping[str, Any], *, ncols: int = 4,
                scale: str | bool | None = None) -> Figure:
    """Several albedo maps (name -> (3, H, W) or (H, W, 3) linear RGB, read as
    :func:`albedo_image` reads them) as sRGB images in a grid."""
    names = list(maps)
    nrows = max(1, int(np.ceil(len(names) / ncols)))
    fig, axes = figure(ncols, nrows, height=1.9 * nrows + 0.3)
    for ax, n in zip(axes.ravel(), names, strict=False):
        albedo_image(maps[n], title=material_label(n), ax=ax, scale=scale)
    for ax in axes.ravel()[len(names):]:
        ax.set_visible(False)
    return scale_badge(fig, scale)


def gene_landscape(alpha: Any, range_: Any, values: Any, *, points: Mapping | None = None,
                   xlabel: str = "range (texels)", ylabel: str = r"$\alpha$",
                   title: str = "fitness over the genes (all rows)",
                   scale: str | bool | None = None) -> Figure:
    """A grid of fitness values over two genes (log colours) with the optimizers' results
    marked: ``points`` = {label: (alpha, range)}.

    The log colour scale runs over the finite positive values (a zero shows in the lowest
    colour); NaN and inf show in a colour not in the colour map, never as a value, and a
    note under the x label counts them."""
    a, r = np.asarray(alpha, float), np.asarray(range_, float)
    v = np.asarray(values, dtype=np.float64)
    ok = np.isfinite(v)
    fig, axes = figure(height=3.4)
    ax = axes[0, 0]
    with _rc():
        pos = v[ok & (v > 0)]
        if pos.size and pos.max() > pos.min():
            norm = LogNorm(vmin=pos.min(), vmax=pos.max())
            shown = np.where(ok, np.clip(v, pos.min(), None), np.nan)   # 0: not "bad"
        else:
            norm = Normalize(*_finite_range(v, None, None))
            shown = v
        cm, colour = _bad_cmap("viridis")
        im = ax.pcolormesh(r, a, np.ma.masked_invalid(shown), shading="nearest", cmap=cm,
                           norm=norm)
        fig.colorbar(im, ax=ax, label="relative rank-1 RMSE")
        marks = ("*", "X", "P", "D")
        fills = ("none", "#ff7f0e", "#e377c2", "#17becf")
        for k, (lab, (pa, pr)) in enumerate((points or {}).items()):
            # each mark smaller than the one before and drawn over it, the first an outline
            # and the others filled in colours of their own, so that two answers at one grid
            # point both show (CMA-ES's white cross hid the grid optimum's white star); not
            # clipped, so that an answer on the domain's edge shows whole
            ax.plot([pr], [pa], marks[k % 4], ms=max(6.0, 19 - 5 * k), mfc=fills[k % 4],
                    mec="white" if k == 0 else "black", mew=2.0 if k == 0 else 0.8,
                    label=lab, zorder=3 + k, clip_on=False)
        if points:  # every answer inside the frame, off its edge (the GA's sat on it)
            xs = [float(pr) for _, pr in points.values()] + [float(r.min()), float(r.max())]
            pad = 0.04 * (max(xs) - min(xs) or 1.0)
            lo, hi = ax.get_xlim()
            ax.set_xlim(min(lo, min(xs) - pad), max(hi, max(xs) + pad))
        ax.grid(False)
        ax.set_xlabel(xlabel)
        _bad_note(ax, v, colour, "grid points")
        ax.set_ylabel(ylabel)
        ax.set_title(title)
        if points:
            ax.legend(loc="upper right")
    return scale_badge(fig, scale)


def albedo_points(albedo: Any, points: Sequence[tuple[int, int]], *, title: str | None = None,
                  ax=None, scale: str | bool | None = None) -> Figure:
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
                  title: str | None = None, scale: str | bool | None = None) -> Figure:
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
            # column titles small and wrapped: seven columns of one inch ran "measured",
            # "GenSSS K = 10" and "|diff| ×10" into each other at the default size
            _image_axes(axes[i, 0], "measured" if i == 0 else None, fontsize=7)
            axes[i, 0].set_ylabel(f"{i + 1}", rotation=0, labelpad=8)
            for j, lab in enumerate(labels):
                m = _finite(models[lab])[i]
                a, b = axes[i, 1 + 2 * j], axes[i, 2 + 2 * j]
                a.imshow(srgb(np.moveaxis(m, 0, -1), expo))
                _image_axes(a, _wrap(lab, 16) if i == 0 else None, fontsize=7)
                diff = np.clip(gain * expo * np.abs(m - meas[i]).max(axis=0), 0, 1)
                im = b.imshow(diff, cmap=cmap, vmin=0, vmax=1)
                _image_axes(b, f"|diff| ×{gain:g}" if i == 0 else None, fontsize=7)
                if psnr is not None and lab in psnr:
                    a.set_xlabel(f"PSNR {float(np.asarray(psnr[lab])[i]):.1f}", fontsize=7)
        if im is not None:
            fig.colorbar(im, ax=axes[:, -1].tolist(), shrink=0.8, pad=0.02,
                         label=f"|difference| × {gain:g}, in the row's white")
        if title:
            fig.suptitle(title)
    return scale_badge(fig, scale)


def value_map(values: Any, *, cmap: str = "jet", label: str = "", title: str | None = None,
              vmin: float | None = None, vmax: float | None = None, colorbar: bool = True,
              ax=None, scale: str | bool | None = None) -> Figure:
    """A scalar (H, W) map (e.g. the relative error per texel) on a false-colour scale.

    The colour scale runs from ``vmin`` to ``vmax`` (default: the finite values' minimum
    and maximum). NaN and inf show in a colour not in ``cmap``, never as a value, and a
    note in the panel counts them. With ``colorbar=False`` the caller adds one (e.g. one
    for several maps on one scale: ``fig.colorbar(ax.images[0], ax=axes)``)."""
    a = np.asarray(values, dtype=np.float64)
    if a.ndim != 2:
        raise ValueError(f"value_map expects an (H, W) array, got shape {a.shape}")
    lo, hi = _finite_range(a, vmin, vmax)
    fig, ax = _fig_ax(ax, width=3.2, height=3.0)
    with _rc():
        im = _false_colour(ax, a, cmap, noun="texels", vmin=lo, vmax=hi)
        _image_axes(ax, title)
        if colorbar:
            fig.colorbar(im, ax=ax, shrink=0.85, pad=0.02, label=label)
    return scale_badge(fig, scale)


def albedo_comparison(panels: Sequence[Mapping], *, gain: float = 10.0, cmap: str = "jet",
                      scale: str | bool | None = None) -> Figure:
    """Diffuse albedos of the data and of models with their ×``gain`` false-colour
    differences (the paper's Fig. 12).

    Parameters
    ----------
    panels : sequence of mappings
        One per material (row), as :func:`gensss.experiments.comparison.albedos` returns:
        ``material``, ``albedo`` (3, H, W) linear RGB of the data, ``models`` {label:
        (3, H, W)}, optional ``psnr`` and ``rmse`` {label} written under each model. Maps
        may be (H, W, 3); a (3, H, 3) map is read as (3, H, W) (:func:`albedo_image`).
    gain : float
        The differences are ``gain · max_c |data − model|`` of the linear albedos, clipped
        to [0, 1], on ``cmap``.

    Columns: the data, then per model (baselines first, GenSSS last) its albedo (sRGB) and
    its difference. One exposure
    per row, the data's (:func:`albedo_image`'s rule), so data and models compare.
    """
    if not panels:
        raise ValueError("albedo_comparison: no panels to show")
    # the baselines first and GenSSS last, as the paper orders its columns
    labels = sorted(panels[0]["models"], key=lambda lab: str(lab).startswith("GenSSS"))
    ncols = 1 + 2 * len(labels)
    rows = len(panels)
    fig, axes = figure(ncols, rows, width=WIDTH, height=1.45 * rows + 0.7)
    im = None
    with _rc():
        for i, p in enumerate(panels):
            ref = _hwc(p["albedo"], name=f"albedo_comparison: {p['material']!r} albedo")
            peak = float(_finite(ref).max(initial=0.0))
            expo = 1.0 / peak if 0 < peak < 0.05 else 1.0
            axes[i, 0].imshow(srgb(ref, expo))
            _image_axes(axes[i, 0], "data" if i == 0 else None, fontsize=7)  # as the models
            axes[i, 0].set_ylabel(material_label(p["material"]), fontsize=8)
            for j, lab in enumerate(labels):
                a, b = axes[i, 1 + 2 * j], axes[i, 2 + 2 * j]
                m = _hwc(p["models"][lab], name=f"albedo_comparison: model {lab!r}")
                a.imshow(srgb(m, expo))
                _image_axes(a, _wrap(lab, 16) if i == 0 else None, fontsize=7)
                bits = []
                if "rmse" in p and lab in p["rmse"]:
                    bits.append(f"RMSE {float(p['rmse'][lab]):.3g}")
                if "psnr" in p and lab in p["psnr"]:
                    bits.append(f"PSNR {float(p['psnr'][lab]):.2f}")
                b.set_xlabel("\n".join(bits), fontsize=7)
                im = _false_colour(b, _abs_difference(ref, m, gain), cmap, noun="texels",
                                   vmin=0, vmax=1)
                _image_axes(b, f"|diff| ×{gain:g}" if i == 0 else None, fontsize=7)
        fig.colorbar(im, ax=axes[:, -1].tolist(), shrink=0.8, pad=0.02,
                     label=f"|difference| × {gain:g}")
    return scale_badge(fig, scale)
