"""Line figures: GA convergence, RMSE against K, profiles R'(x_i, d), the physics
validation's profiles, generic series, error distributions and knob sweeps."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from ._style import (
    CHANNEL_COLOURS,
    METHOD_MARKERS,
    SERIES_COLOURS,
    _fig_ax,
    _input_scale,
    _label_log_minors,
    _panel_note,
    _rc,
    _wrap,
    figure,
    legend_below,
    material_label,
    method_colour,
    scale_badge,
    series_colour,
)


def _as_histories(histories) -> list[Mapping]:
    if isinstance(histories, Mapping) and "best" in histories:
        return [histories]
    if isinstance(histories, Mapping):
        return list(histories.values())
    return list(histories)


def ga_convergence(histories: Any, *, labels: Sequence[str] | None = None,
                   x: str = "seconds", logy: bool | None = None, title: str | None = None,
                   ax=None, scale: str | bool | None = None) -> Figure:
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
        labels = [material_label(n) for n in names] if names else {
            1: ["RGB"], 3: ["R", "G", "B"]}.get(len(hs), [f"run {i}" for i in range(len(hs))])
    colours = CHANNEL_COLOURS if len(hs) == 3 else SERIES_COLOURS
    # many runs: their legend goes below the axes, a row per two runs
    fig, ax = _fig_ax(ax, height=3.2 + (0.17 * (len(hs) // 2 + 1) if len(hs) > 3 else 0))
    positive = True
    with _rc():
        for i, (h, lab) in enumerate(zip(hs, labels, strict=True)):
            best = np.asarray(h["best"], float)
            mean = np.asarray(h.get("mean", np.full_like(best, np.nan)), float)
            xs = np.asarray(h[x] if x in h else np.arange(best.size), float)
            c = series_colour(names[i], i) if names else colours[i % len(colours)]
            ok = np.isfinite(best) & np.isfinite(xs)
            okm = np.isfinite(mean) & np.isfinite(xs)
            positive &= bool((best[ok] > 0).all() and (mean[okm] > 0).all())
            secs = float(np.nanmax(h["seconds"])) if "seconds" in h and len(h["seconds"]) else 0
            # generations as the GA counts them (its result's ``generations``): after the
            # initial population, generation 0 (the legend said 64 where the text said 63)
            gens = int(np.max(h["generation"])) if len(h.get("generation", ())) else best.size
            ax.plot(xs[ok], best[ok], "-", color=c,  # (fit: none on a channel of zeros)
                    label=f"{lab} best ({gens} gen., {secs:.3g} s)" if best.size else
                    f"{lab}: no search")
            if okm.any():
                ax.plot(xs[okm], mean[okm], "--", color=c, alpha=0.7, lw=1.0,
                        label=f"{lab} mean" if len(hs) <= 3 else None)
        if (logy if logy is not None else positive) and ax.lines:
            ax.set_yscale("log")
            # the values between the decades labelled (curves at 0.08-0.095 lay between
            # the only two labels, 0.1 and 0.2)
            _label_log_minors(ax.yaxis, *ax.get_ylim())
        ax.set_xlabel("seconds" if x == "seconds" else x)
        ax.set_ylabel("fitness (relative RMSE)")
        ax.set_title(title or "GA convergence")
        if ax.lines and len(hs) <= 3:
            ax.legend(ncols=2 if len(hs) > 1 else 1)
        elif ax.lines:  # many runs: one entry each and one for the means, below the axes
            # (16 entries inside the axes covered the curves)
            from matplotlib.lines import Line2D

            handles = [ln for ln in ax.lines if not ln.get_label().startswith("_")]
            handles.append(Line2D([], [], color="0.4", ls="--", lw=1.0,
                                  label="the population's mean (dashed)"))
            legend_below(ax, handles=handles, ncols=2)
        else:
            ax.text(0.5, 0.5, "no generations", transform=ax.transAxes, ha="center")
    return scale_badge(fig, scale)


def _as_sweeps(sweeps) -> dict[str, Mapping]:
    if isinstance(sweeps, Mapping) and "K" in sweeps:
        return {"GenSSS": sweeps}
    return dict(sweeps)


def accuracy_vs_k(sweeps: Any, *, logy: bool = True, time_key: str = "fit_seconds",
                  title: str | None = None, scale: str | bool | None = None) -> Figure:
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
    with _rc():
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
                # one method: its time in a colour of its own, as its axis (the two
                # curves were one blue, told apart by their dashes only)
                tax.plot(K[okt], t[okt], ":s", ms=3, color=c if len(sw) > 1 else "0.35",
                         alpha=0.8, label=f"{name} fit time")
        if logy and any_pos:
            ax.set_yscale("log")
        ax.set_xlabel("number of terms K")
        ax.set_ylabel("RMSE", color=SERIES_COLOURS[0] if len(sw) == 1 else "black")
        tax.set_ylabel("fit time (s)", color="0.35" if len(sw) == 1 else "black")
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


def _isolated(y: np.ndarray) -> np.ndarray:
    """True where ``y`` is finite and neither neighbour is: a point a line cannot show."""
    ok = np.isfinite(y)
    prev = np.concatenate(([False], ok[:-1]))
    nxt = np.concatenate((ok[1:], [False]))
    return ok & ~prev & ~nxt


def profile_lines(profiles: Any, *, titles: Sequence[str] | None = None, ncols: int = 1,
                  xlabel: str = "offset d (row-major index)",
                  scale: str | bool | None = None) -> Figure:
    """R'(x_i, d) of one incident texel over every offset d, R, G, B lines, log scale (the
    paper's Fig. 3). ``profiles``: one (3, D) array, or a mapping name -> (3, D).

    Zeros (x_o outside the sample), NaN and inf leave gaps in the lines; a value with no
    shown neighbour (between gaps, or D = 1) is drawn as a dot; the legend shows plain
    lines. A profile with no positive value says so in its panel."""
    from matplotlib.lines import Line2D

    prof = {"": profiles} if not isinstance(profiles, Mapping) else dict(profiles)
    names = list(prof)
    for n in names:
        if np.ndim(prof[n]) != 2 or np.shape(prof[n])[0] != 3:
            raise ValueError(f"profile_lines: profile {n!r} must have shape (3, D), got "
                             f"{np.shape(prof[n])}")
    nrows = max(1, int(np.ceil(len(names) / ncols)))
    fig, axes = figure(ncols, nrows, height=(2.9 if ncols == 1 else 1.7) * nrows + 0.3)
    with _rc():
        for k, (ax, n) in enumerate(zip(axes.ravel(), names, strict=False)):
            v = np.asarray(prof[n], dtype=np.float64)
            y = np.where(np.isfinite(v) & (v > 0), v, np.nan)
            for c in range(3):
                ax.plot(np.arange(v.shape[1]), y[c], "-", lw=0.8, color=CHANNEL_COLOURS[c],
                        marker="o", ms=2.5, markevery=list(_isolated(y[c])),
                        label="RGB"[c])
            if np.isfinite(y).any():
                ax.set_yscale("log")
            else:
                _panel_note(ax, "no positive value")
            ax.set_title(titles[k] if titles else material_label(n))
            if k % ncols == 0:
                ax.set_ylabel("$R'(x_i, d)$")
            if k >= len(names) - ncols:
                ax.set_xlabel(xlabel)
        # the lines' look without the dots of isolated points, which are not a channel's mark
        axes.ravel()[0].legend(handles=[Line2D([], [], lw=0.8, color=CHANNEL_COLOURS[c],
                                               label="RGB"[c]) for c in range(3)], ncols=3)
        for ax in axes.ravel()[len(names):]:
            ax.set_visible(False)
    return scale_badge(fig, scale)


def validation_profiles(result: Mapping, *, scale: str | bool | None = None) -> Figure:
    """Per material of :func:`gensss.experiments.validation.dipole_vs_mc_vs_mitsuba`: the
    dipole's R_d(r) against the Monte Carlo (±2 SE) on a log scale (left), and where Mitsuba
    ran, the beam profile's z = (Mitsuba − MC)/SE per bin (right)."""
    mats = result["materials"]
    names = list(mats)
    fig, axes = figure(2, len(names), height=2.6 * len(names) + 0.3)
    with _rc():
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
                row[1].text(0.5, 0.5, "Mitsuba not run for this material at this scale\n"
                            "(gensss.experiments.settings, 'validation')", ha="center",
                            va="center", transform=row[1].transAxes, fontsize=8)
                row[1].set_axis_off()
    return scale_badge(fig, _input_scale(scale, result))


def series_plot(series: Any, *, xlabel: str = "number of terms K", ylabel: str = "RMSE",
                logy: bool = True, logx: bool = False, title: str | None = None,
                integer_x: bool = True, styles: Mapping[str, Mapping] | None = None,
                ax=None, scale: str | bool | None = None) -> Figure:
    """Lines ``{label: (x, y)}``, one colour each (e.g. RMSE against K per material).

    ``styles`` maps a label to keyword arguments of ``Axes.plot`` that replace the default
    look (``"-o"``, the series colour), e.g. to tell apart two series that coincide. With
    ``integer_x`` the ticks are the integers of the data (every one where the axes are
    wide enough, else a few).
    """
    from matplotlib.ticker import MaxNLocator

    many = len(series) > 4  # their legend goes below the axes (inside, it hid the curves)
    fig, ax = _fig_ax(ax, height=3.3 + (0.45 if many else 0))
    pos = True
    styles = dict(styles or {})
    with _rc():
        for i, (lab, (xs, ys)) in enumerate(dict(series).items()):
            xs, ys = np.asarray(xs, float), np.asarray(ys, float)
            ok = np.isfinite(xs) & np.isfinite(ys)
            pos &= bool((ys[ok] > 0).all())
            kw = {"marker": "o", "linestyle": "-", "ms": 2.5,
                  "color": series_colour(lab, i), **styles.get(lab, {})}
            ax.plot(xs[ok], ys[ok], label=material_label(lab), **kw)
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
        if ax.lines and many:
            legend_below(ax, gap=0.18)
        elif ax.lines:
            ax.legend(ncols=2)
    return scale_badge(fig, scale)


def error_cdf(errors: Mapping[str, Any], *, xlabel: str = "relative error per texel",
              logx: bool = True, title: str | None = None, ax=None, below: bool = False,
              scale: str | bool | None = None) -> Figure:
    """Empirical CDF of per-texel errors, one line per method (the relative error
    distribution of Figs 13 and 15); the legend gives each median, inside the axes or
    (``below``, for panels of a figure) under them, where it covers no curve."""
    fig, ax = _fig_ax(ax, height=3.0)
    with _rc():
        for i, (lab, e) in enumerate(errors.items()):
            e = np.sort(np.asarray(e, float)[np.isfinite(np.asarray(e, float))])
            if not e.size:
                continue
            c = method_colour(str(lab).split(" K")[0], i)
            # the name and its median wrapped: a long one ran the legend out of a panel of
            # a 2 x 2 figure, over its axis label and ticks
            ax.step(e, np.arange(1, e.size + 1) / e.size, where="post", color=c,
                    ls=("-", "--", "-.", ":")[i % 4],  # curves on each other stay apart
                    label=_wrap(f"{lab}: {np.median(e):.3g}", 28))
        if logx and ax.lines and all((ln.get_xdata() > 0).all() for ln in ax.lines):
            from matplotlib.ticker import NullFormatter

            ax.set_xscale("log")
            lo, hi = ax.get_xlim()
            majors = [t for t in ax.xaxis.get_majorticklocs() if lo <= t <= hi]
            if len(majors) >= 2:
                ax.xaxis.set_minor_formatter(NullFormatter())   # 2×10⁻² … labels collide
            else:   # less than a decade or so: the decades alone leave the axis unread
                _label_log_minors(ax.xaxis, lo, hi)
        ax.set_ylim(0, 1)
        ax.set_xlabel(xlabel)
        ax.set_ylabel("fraction of texels")
        ax.set_title(title or "")
        if ax.lines and below:
            legend_below(ax, ncols=1, gap=0.22).set_title("median", prop={"size": 7})
        elif ax.lines:
            ax.legend(loc="best", fontsize=7, title="median", title_fontsize=7)
    return scale_badge(fig, scale)


def sweep_panels(values: Sequence[Any], ratios: Mapping[str, Sequence[float]],
                 seconds: Mapping[str, Sequence[float]], *, knob: str = "",
                 reference: str = "GenSSS", base: Any = None, title: str | None = None,
                 scale: str | bool | None = None) -> Figure:
    """A knob sweep in two panels: left, each method's RMSE as a ratio to ``reference``'s
    (a horizontal line at 1; above it the reference is more accurate); right, every fit
    time, the reference's included (its price in seconds).

    ``values`` are the knob's values, placed at equal steps and labelled as given (None
    reads "none"; the axis label says "values at equal steps" unless they are evenly
    spaced numbers, since 1, 2, 6 drawn evenly would read as a linear scale); ``base`` (one
    of them) is marked as the recipe's own value.
    ``ratios`` and ``seconds`` map a method label to one number per value (NaN: not
    fitted); ``seconds`` should hold the reference too.
    """

    fig, axes = figure(2, 1, height=3.6)
    x = np.arange(len(values))
    num = [float(v) for v in values if isinstance(v, (int, float)) and not isinstance(v, bool)]
    even = len(num) == len(values) and (len(num) < 3 or np.allclose(np.diff(num), num[1] - num[0]))
    steps = "" if even else " (values at equal steps)"
    labels = ["none" if v is None else (f"{v:.0e}".replace("e+0", "e") if isinstance(v, float)
                                        and v >= 1e4 else f"{v:g}") for v in values]
    with _rc():
        for ax, series, ylabel in ((axes[0, 0], ratios, f"RMSE / RMSE of {reference}"),
                                   (axes[0, 1], seconds, "fit time (s)")):
            for i, (lab, ys) in enumerate(series.items()):
                ys = np.asarray(ys, dtype=float)
                ok = np.isfinite(ys) & (ys > 0)
                ax.plot(x[ok], ys[ok], marker=METHOD_MARKERS.get(lab, "o"), ms=3.5,
                        linestyle="-" if lab != reference else "--", lw=1.3 if lab ==
                        reference else 1.0, color=method_colour(lab, i), label=lab)
            ax.set_yscale("log")
            ax.set_xticks(x, labels)
            ax.set_ylabel(ylabel)
            ax.set_xlabel(_wrap_knob(knob + steps))
            if base is not None and base in list(values):
                ax.axvline(list(values).index(base), color="0.75", lw=0.8, ls=":", zorder=0)
            _label_log_minors(ax.yaxis, *ax.get_ylim())
        # the reference is the line at 1 on the left, dashed in its own colour on the right
        axes[0, 0].axhline(1.0, color=method_colour(reference), lw=1.3, ls="--", zorder=1,
                           label=f"{reference} (left: = 1; right: its fit time)")
        # below both panels: inside the axes, eight entries hid the lines and the y label
        h, lab = axes[0, 0].get_legend_handles_labels()
        if base is not None and base in list(values):
            from matplotlib.lines import Line2D

            h.append(Line2D([], [], color="0.6", lw=0.8, ls=":"))
            lab.append("the recipe's own value")
        fig.legend(h, lab, loc="outside lower center", fontsize=7, ncols=3, frameon=False)
        if title:
            fig.suptitle(title, fontsize=9)
    return scale_badge(fig, scale)


#: Recipe keys in a knob's label as a reader reads them (mathtext where they are symbols).
_KNOB_WORDS = (("sigma_s", "$\\sigma_s$"), ("sigma_a", "$\\sigma_a$"),
               ("tau_per_mm", "$\\tau$ per mm"), ("theta_variation_deg", "$\\theta$ variation (°)"),
               ("D1/D2", "$D_1/D_2$"), ("e^±a/2", "$e^{\\pm a/2}$"), ("e^±a", "$e^{\\pm a}$"))


def _wrap_knob(label: str, width: int = 44) -> str:
    import textwrap

    lines = textwrap.wrap(str(label), width) or [str(label)]
    for key, shown in _KNOB_WORDS:  # after wrapping: "$...$" must not be split
        lines = [ln.replace(key, shown) for ln in lines]
    return "\n".join(lines)
