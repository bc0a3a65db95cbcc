"""The plotting helpers appended for the materials, reparameterization and search chapters."""

import numpy as np
import pytest
from matplotlib.figure import Figure

from gensss import plots


def test_albedo_grid_and_profiles():
    maps = {f"m{i}": np.full((3, 4, 5), 0.1 * i) for i in range(5)}
    fig = plots.albedo_grid(maps, scale="smoke")
    assert isinstance(fig, Figure) and sum(a.get_visible() for a in fig.axes) >= 5
    v = np.abs(np.random.default_rng(0).random((3, 25))) + 1e-6
    assert isinstance(plots.profile_lines(v, scale="smoke"), Figure)
    assert isinstance(plots.profile_lines({"a": v, "b": v * 0}, ncols=2, scale="smoke"), Figure)


def test_validation_profiles():
    r = np.linspace(0.5, 5, 4)
    prof = {"r_mm": r, "dipole": np.ones((3, 4)), "mc": np.ones((3, 4)),
            "mc_se": np.ones((3, 4)) * .1}
    res = {"materials": {"a": {"profile": prof, "beam": {"z": None}},
                         "b": {"profile": prof, "beam": {"z": np.zeros((3, 4)), "r_mm": r}}}}
    assert isinstance(plots.validation_profiles(res, scale="smoke"), Figure)


def test_rmse_by_material_and_landscape():
    fig = plots.rmse_by_material([3.0, 1.0, 2.0], np.ones((3, 2)), ["a", "b", "c"], ["1", "2"],
                                 highlight=["2"], scale="smoke")
    labels = [t.get_text() for t in fig.axes[0].get_xticklabels()]
    assert labels == ["b", "c", "a"]
    # the highlighted IDs and plain SVD in the legend, the others under one grey entry
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert legend == ["other IDs (each in the table below)", "ID 2", "plain SVD"]
    # Below it, each transformation's change against plain SVD, in %, in the same order
    # (1/1 - 1 = 0 %, 1/2 - 1 = -50 %, 1/3 - 1 = -67 %), so the 16 can be told apart; a change
    # that rounds to 0.0 % is written 0, with no sign.
    heat = fig.axes[1]
    assert [t.get_text() for t in heat.get_xticklabels()] == labels
    assert [t.get_text() for t in heat.get_yticklabels()] == ["ID 1", "ID 2"]
    assert [t.get_text() for t in heat.texts[:3]] == ["0", "−50", "−67"]
    fig = plots.gene_landscape([0, 1], [0, 1, 2], np.arange(1, 7).reshape(2, 3),
                               points={"grid": (0, 0)}, scale="smoke")
    assert isinstance(fig, Figure)


def test_markdown_table():
    t = plots.markdown_table([{"a": 1, "b": "x|y"}, {"a": None}], ["a", "b"])
    assert t.splitlines()[0] == "| a | b |" and "x\\|y" in t and t.splitlines()[-1] == "|  |  |"


def test_markdown_table_cells_do_not_break_inside_a_quantity():
    """"K = 10", "+0.01 ± 0.02" and "5 %" wrapped onto two lines in narrow columns: their
    spaces are non-breaking, except inside $maths$ (MathJax's own)."""
    t = plots.markdown_table([{"a": "K = 10, rank = 3", "b": "+0.01 ± 0.02 (5 %)",
                               "c": "$x = 1$ y = 2", "d": "3.1 ×"}])
    row = t.splitlines()[2]
    assert "K\u00a0=\u00a010, rank\u00a0=\u00a03" in row
    assert "+0.01\u00a0±\u00a00.02 (5\u00a0%)" in row
    assert "$x = 1$ y\u00a0=\u00a02" in row and "3.1\u00a0×" in row


def test_markdown_table_by_record_transposes():
    """One column per record, one row per field, in the order the fields first appear."""
    t = plots.markdown_table([{"m": "wax", "r": 1, "s": 2}, {"m": "a|b", "t": 3, "r": 4}], by="m")
    assert t.splitlines() == ["| m | wax | a\\|b |", "|---|---:|---:|", "| r | 1 | 4 |",
                              "| s | 2 |  |", "| t |  | 3 |"]
    assert plots.markdown_table([{"m": "wax", "r": 1, "s": 2}], ["s"], by="m").splitlines()[2:] \
        == ["| s | 2 |"]
    with pytest.raises(ValueError, match=r"record\(s\) \[1\] have no 'm'"):
        plots.markdown_table([{"m": "wax"}, {"r": 1}], by="m")


# --------------------------------------------------------------------------- comparison helpers


def _png(fig):
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()[:8] == b"\x89PNG\r\n\x1a\n"


def _badge(fig):
    return [t.get_text() for t in fig.texts if t.get_gid() == "gensss-scale"]


def test_comparison_helpers_are_public():
    for name in ("grouped_bars", "series_plot", "albedo_points", "response_grid", "error_cdf",
                 "cost_scatter", "value_map", "markdown_table"):
        assert name in plots.__all__, name


def test_grouped_bars_heights_and_shape_check():
    import pytest

    v = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
    fig = plots.grouped_bars(v, ["chessboard_4x4", "jade"], ["a", "b", "c"], scale="smoke")
    ax = fig.axes[0]
    heights = np.array([p.get_height() for p in ax.patches]).reshape(3, 2).T
    np.testing.assert_array_equal(heights, v)
    assert [t.get_text() for t in ax.get_xticklabels()] == ["chessboard 4x4", "jade"]
    assert ax.get_ylim()[1] >= 6.0 and _badge(fig) == ["scale: smoke"] and _png(fig)
    assert plots.grouped_bars(v, ["x", "y"], ["a", "b", "c"], logy=True,
                              scale="smoke").axes[0].get_yscale() == "log"
    with pytest.raises(ValueError, match="expected \\(2, 2\\)"):
        plots.grouped_bars(v, ["x", "y"], ["a", "b"])
    # explicit colours per series (a method keeps its colour across figures)
    fig = plots.grouped_bars(v, ["x", "y"], ["Tucker", "SVD", "GenSSS"],
                             colors=["#000000", "#ff0000", "#00ff00"], scale="smoke")
    from matplotlib.colors import to_hex
    assert to_hex(fig.axes[0].patches[0].get_facecolor()) == "#000000"


def test_grouped_bars_show_negative_values():
    """A negative value (seconds "saved" that were lost) is inside the axes, below a line at
    0; all-positive values still start at 0 (the axis started at 0 and hid Fig 12.2's -0.14)."""
    v = np.array([[0.25, -0.14], [0.1, 0.02]])
    ax = plots.grouped_bars(v, ["x", "y"], ["a", "b"], annotate=False, scale=False).axes[0]
    lo, hi = ax.get_ylim()
    assert lo < -0.14 and hi > 0.25
    assert any(np.allclose(ln.get_ydata(), 0.0) for ln in ax.get_lines())
    ax = plots.grouped_bars(np.abs(v), ["x", "y"], ["a", "b"], scale=False).axes[0]
    assert ax.get_ylim()[0] == 0.0 and not ax.get_lines()


def test_grouped_bars_error_bars_inside_the_axes():
    v = np.array([[0.25, -0.14], [0.1, 0.02]])
    e = np.array([[0.05, 0.1], [np.nan, 0.01]])
    ax = plots.grouped_bars(v, ["x", "y"], ["a", "b"], annotate=False, errors=e,
                            scale=False).axes[0]
    segs = [s for c in ax.collections for s in c.get_segments() if len(s)]
    assert len(segs) == 3  # no bar for the NaN error
    assert any(np.allclose(sorted(s[:, 1]), [-0.24, -0.04]) for s in segs)
    lo, hi = ax.get_ylim()
    assert lo < -0.24 and hi > 0.30
    with pytest.raises(ValueError, match="errors has shape"):
        plots.grouped_bars(v, ["x", "y"], ["a", "b"], errors=e[:1])


def test_series_plot_log_and_ticks():
    fig = plots.series_plot({"m_a": ([1, 2, 3], [3.0, 2.0, 1.0]), "b": ([1, 2, 3], [1, 1, 1])},
                            scale="smoke")
    ax = fig.axes[0]
    assert ax.get_yscale() == "log" and list(ax.get_xticks()) == [1, 2, 3]
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["m a", "b"]
    fig = plots.series_plot({"a": ([1, 2], [1.0, 2.0]), "b": ([1, 2], [1.0, 2.0])},
                            styles={"a": {"linestyle": "none", "mfc": "none"}}, scale="smoke")
    la, lb = fig.axes[0].lines
    assert la.get_linestyle() == "None" and la.get_marker() == "o" and lb.get_linestyle() == "-"
    f2, axes = plots.figure(3, height=2.0)              # narrow panels: a few integer ticks
    plots.series_plot({"a": (np.arange(1, 21), np.arange(1.0, 21))}, ax=axes[0, 0], scale="smoke")
    assert len(axes[0, 0].get_xticks()) < 20
    fig = plots.series_plot({"z": ([1, 2], [0.0, 1.0])}, scale="smoke")
    assert fig.axes[0].get_yscale() == "linear" and _png(fig)   # a zero: no log axis
    assert _png(plots.series_plot({}, scale="smoke"))


def test_albedo_points_marks_each_point():
    fig = plots.albedo_points(np.full((3, 6, 8), 0.4), [(1, 2), (5, 4)], scale="smoke")
    ax = fig.axes[0]
    assert len(fig.axes) == 1 and ax.images[0].get_array().shape == (6, 8, 3)
    assert [t.get_text() for t in ax.texts] == ["1", "2"]
    xs = sorted({tuple(np.ravel(ln.get_xydata())) for ln in ax.lines})
    assert xs == [(1.0, 2.0), (5.0, 4.0)]
    assert ax.get_xlim() == (-0.5, 7.5) and _badge(fig) == ["scale: smoke"]


def test_response_grid_layout_and_difference():
    g = np.random.default_rng(0)
    P, k = 2, 5
    meas = g.random((P, 3, k, k)) * 0.1
    mod = {"A": meas * 1.01, "B": meas + 0.001}
    fig = plots.response_grid(meas, mod, psnr={"A": [40.0, 41.0], "B": [30.0, 31.0]},
                              scale="smoke")
    image_axes = [a for a in fig.axes if a.images and a.get_label() != "<colorbar>"]
    assert len(image_axes) == P * (1 + 2 * len(mod))
    # the difference panel: gain * exposure * max_c |model - measured|, clipped to [0, 1]
    diff_ax = image_axes[2]          # row 0: measured, A, |A - measured|
    q = np.quantile(meas[0], 0.97)
    want = np.clip(10 * np.abs(mod["A"][0] - meas[0]).max(axis=0) / q, 0, 1)
    np.testing.assert_allclose(np.asarray(diff_ax.images[0].get_array()), want)
    assert diff_ax.images[0].get_cmap().name == "jet"
    assert image_axes[1].get_xlabel() == "PSNR 40.0" and _png(fig)
    import pytest
    with pytest.raises(ValueError, match="P, 3, k, k"):
        plots.response_grid(meas[0], mod)
    with pytest.raises(ValueError, match="shape"):
        plots.response_grid(meas, {"A": meas[:1]})


def test_error_cdf_reaches_one_and_names_medians():
    e = {"GenSSS K = 5": np.array([0.1, 0.2, 0.3]), "SubEdit": np.array([0.0, 0.5]),
         "empty": np.array([np.nan])}
    fig = plots.error_cdf(e, scale="smoke")
    ax = fig.axes[0]
    assert len(ax.lines) == 2 and ax.get_xscale() == "linear"      # a zero error: linear x
    y = ax.lines[0].get_ydata()
    assert y[-1] == 1.0 and np.all(np.diff(y) > 0)
    leg = ax.get_legend()
    assert leg.get_title().get_text() == "median"
    assert leg.get_texts()[0].get_text() == "GenSSS K = 5: 0.2"
    # a long name wraps, so the legend stays inside a small panel (it ran out over the axis
    # label in chapter 8's 2 x 2 figure)
    f, axes = plots.figure(2, 2, height=5.2)
    plots.error_cdf({"profile blending (Yatagawa et al.)": [0.1, 0.2, 0.4]}, ax=axes[0, 0])
    f.canvas.draw()
    r = f.canvas.get_renderer()
    box, panel = axes[0, 0].get_legend().get_window_extent(r), axes[0, 0].get_window_extent(r)
    assert panel.x0 <= box.x0 and box.x1 <= panel.x1, (box, panel)
    fig = plots.error_cdf({"a": [0.1, 1.0]}, scale="smoke")
    assert fig.axes[0].get_xscale() == "log" and _png(fig)
    # below=True: under the panel's axes (and its x label), off every curve, in a 2 x 2 figure
    f, axes = plots.figure(2, 2, height=7.6)
    for ax in axes.ravel():
        plots.error_cdf({"GenSSS K = 5": [0.01, 0.02, 0.04], "SubEdit": [0.02, 0.03]}, ax=ax,
                        below=True)
    f.canvas.draw()
    r = f.canvas.get_renderer()
    for ax in axes.ravel():
        box, label = ax.get_legend().get_window_extent(r), ax.xaxis.label.get_window_extent(r)
        assert box.y1 <= label.y0 and ax.get_legend().get_title().get_text() == "median"
    bottom = axes[1, 0].get_window_extent(r)
    top_legend = axes[0, 0].get_legend().get_window_extent(r)
    assert top_legend.y0 > bottom.y1, "a top panel's legend runs into the panel below"


def test_cost_scatter_front_matches_pareto():
    pts = [{"method": m, "label": lab, "bytes": b * 2 ** 20, "seconds": s, "rmse": e}
           for m, lab, b, s, e in [("GenSSS", "K=1", 1, 2.0, 0.5), ("GenSSS", "K=2", 2, 3.0, 0.2),
                                   ("SVD", "K=1", 1, 0.1, 0.6), ("SVD", "K=2", 2, 0.2, 0.3),
                                   ("Tucker", "T", 3, 9.0, 0.25),
                                   ("homogeneous", "g", 0.01, 0.0, 0.9)]]
    fig = plots.cost_scatter(pts, scale="smoke")
    ax = fig.axes[0]
    front = [ln for ln in ax.lines if ln.get_label() == "Pareto front"]
    assert len(front) == 1
    np.testing.assert_allclose(front[0].get_xdata(), [0.01, 1, 2])     # MB of 2^20 bytes
    np.testing.assert_allclose(front[0].get_ydata(), [0.9, 0.5, 0.2])
    assert front[0].get_drawstyle() == "steps-post"
    assert not ax.collections  # no rounds: no bars
    assert ax.get_xscale() == "log" and ax.get_yscale() == "log"
    fig = plots.cost_scatter(pts, x="seconds", scale="smoke")
    front = [ln for ln in fig.axes[0].lines if ln.get_label() == "Pareto front"][0]
    # the homogeneous model's 0 s cannot sit on a log axis: it is left out, not hidden
    np.testing.assert_allclose(front.get_xdata(), [0.1, 0.2, 3.0])
    # times over rounds: a bar from the fastest (the point) to the slowest
    pts[1]["seconds_max"] = 4.5
    ax = plots.cost_scatter(pts, x="seconds", scale="smoke").axes[0]
    (bars,) = [c for c in ax.collections if len(c.get_segments())]
    seg = [s for s in bars.get_segments() if s[0][0] != s[1][0]]
    np.testing.assert_allclose(seg, [[[3.0, 0.2], [4.5, 0.2]]])
    assert _png(plots.cost_scatter([], scale="smoke"))


def test_value_map():
    a = np.arange(12.0).reshape(3, 4)
    fig = plots.value_map(a, label="rel. error", scale="smoke")
    im = fig.axes[0].images[0]
    np.testing.assert_array_equal(im.get_array(), a)
    assert im.get_cmap().name == "jet" and len(fig.axes) == 2 and _png(fig)
    assert len(plots.value_map(a, colorbar=False, scale="smoke").axes) == 1
    import pytest
    with pytest.raises(ValueError, match="H, W"):
        plots.value_map(np.zeros(3))


def test_sweep_panels_ratio_line_and_labels():
    vals = [1e4, 1e6, None]
    fig = plots.sweep_panels(vals, {"Tucker": [0.8, 0.7, float("nan")], "SVD": [1.0, 1.1, 1.2]},
                             {"GenSSS": [2.0, 2.0, 2.0], "Tucker": [0.1, 0.1, 0.1],
                              "SVD": [0.2, 0.2, 0.2]}, knob="photons", base=1e6,
                             scale="smoke")
    left, right = fig.axes[:2]
    assert [t.get_text() for t in left.get_xticklabels()] == ["1e4", "1e6", "none"]
    tucker = [ln for ln in left.lines if ln.get_label() == "Tucker"][0]
    assert list(tucker.get_xdata()) == [0, 1]             # NaN left out, not drawn as 0
    ref = [ln for ln in left.lines if ln.get_label().startswith("GenSSS (left: = 1")][0]
    assert list(ref.get_ydata()) == [1.0, 1.0]
    # the legend names the reference's line in both panels and the recipe's dotted line
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "GenSSS (left: = 1; right: its fit time)" in legend
    assert "the recipe's own value" in legend
    assert {ln.get_label() for ln in right.lines} >= {"GenSSS", "Tucker", "SVD"}
    assert left.get_yscale() == right.get_yscale() == "log" and _png(fig)
    # values not evenly spaced are drawn at equal steps, and the axis says so (chapter 15's
    # 1, 2, 6 had read as a linear scale); evenly spaced ones need no note
    assert "values at equal steps" in left.get_xlabel()
    even = plots.sweep_panels([0.0, 0.5, 1.0], {"SVD": [1.0, 1.1, 1.2]}, {"GenSSS": [1, 1, 1]},
                              knob="contrast", scale=False)
    assert even.axes[0].get_xlabel() == "contrast"


def test_point_labels_do_not_overlap():
    """psnr_vs_time wrote every front label, so those of points close together (GenSSS
    K = 17..20 in chapter 13) were drawn over each other; now one that would overlap is left
    out, and labels of points apart are all written."""
    from gensss.plots import renders

    def labels(fig):
        fig.canvas.draw()
        r = fig.canvas.get_renderer()
        return [(t.get_text(), t.get_window_extent(r)) for t in fig.axes[0].texts
                if t.get_text().startswith("K=")]

    near = [{"method": "GenSSS", "label": f"K={k}", "transport": 0.01 * (1 + 0.01 * k),
             "psnr": 80 + 0.1 * k} for k in range(1, 6)] + [
        {"method": "SVD", "label": "far", "transport": t, "psnr": v} for t, v in ((1e-4, 20),
                                                                                 (1.0, 120))]
    far = [{"method": "GenSSS", "label": f"K={k}", "transport": 0.001 * 4 ** k,
            "psnr": 60 + 8 * k} for k in range(1, 6)]
    for pts, n in ((near, 1), (far, 5)):
        front = [p["label"] for p in pts if p["label"] != "far"]
        got = labels(renders.psnr_vs_time(pts, front=front, scale="smoke"))
        assert len(got) == n, [t for t, _ in got]
        assert not any(a.overlaps(b) for i, (_, a) in enumerate(got) for _, b in got[i + 1:])
    assert labels(renders.psnr_vs_time(near, front=["K=1", "K=2"]))[0][0] == "K=1"
    pts = [{"method": "SVD", "label": f"K={k}", "bytes": 2 ** 20 * (1 + 0.01 * k),
            "rmse": 0.1 * (1 - 0.001 * k)} for k in range(1, 5)] + [
        {"method": "Tucker", "label": "far", "bytes": b, "rmse": e} for b, e in ((1e3, 1e-4),
                                                                                (1e9, 1.0))]
    assert len([t for t in plots.cost_scatter(pts, scale="smoke").axes[0].texts
                if t.get_text().startswith("K=")]) == 1
    # on the axes of a bare matplotlib Figure (no canvas to measure on) too
    bare = Figure().add_subplot()
    assert len(plots.cost_scatter(pts, ax=bare).axes[0].texts) >= 1


def test_many_series_keep_their_legend_off_the_curves():
    """Chapter 4's GA convergence of 8 materials had 16 legend entries inside the axes over
    the curves, chapter 7's 8 materials a legend over the steep start at K = 1-2, chapter
    8's response grid column titles ran into each other ("measuredGenSSS K = 10|diff|")."""
    rng = np.random.default_rng(0)
    hist = {f"material_{i}": {"best": np.linspace(0.3, 0.1, 50), "mean": np.linspace(0.4, 0.12, 50),
                              "seconds": np.linspace(0, 0.2, 50)} for i in range(8)}
    K = np.arange(1, 21)
    for fig in (plots.ga_convergence(hist, x="generation", scale="smoke"),
                plots.series_plot({f"m{i}": (K, 1e3 / (K + i)) for i in range(8)},
                                  scale="smoke")):
        fig.canvas.draw()
        r = fig.canvas.get_renderer()
        ax = fig.axes[0]
        box, panel = ax.get_legend().get_window_extent(r), ax.get_window_extent(r)
        whole = fig.bbox
        assert box.y1 <= panel.y0 and whole.x0 <= box.x0 and box.x1 <= whole.x1, (box, panel)
    entries = plots.ga_convergence(hist, x="generation").axes[0].get_legend().get_texts()
    assert len(entries) == 9 and entries[-1].get_text() == "the population's mean (dashed)"
    m = rng.random((2, 3, 7, 7))
    fig = plots.response_grid(m, {"GenSSS K = 10": m, "SubEdit": m, "blending": m})
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    titles = [a.title.get_window_extent(r) for a in fig.axes if a.get_title()]
    assert len(titles) == 7
    assert not any(a.overlaps(b) for i, a in enumerate(titles) for b in titles[i + 1:])


def test_render_rows_differences_relative_to_the_displayed_white():
    """A firefly made the reference's maximum 1000x its white, so the x10 differences
    relative to that maximum were a uniform dark blue; relative to the displayed white a
    1 % difference reads 0.1 on jet, and the panel says its largest difference."""
    from matplotlib import colormaps

    ref = np.full((20, 20, 3), 0.5)
    ref[0, 0] = 500.0                                    # one firefly
    test = ref.copy()
    test[5:15, 5:15] += 0.005                            # 1 % of the white (0.5)
    fig = plots.render_rows([{"title": "t", "reference": ref, "tests": [("model", test)]}],
                            scale=False)
    # one test image per row: reference, test and difference side by side (Fig 14.4 had
    # left half of a two-column figure empty)
    assert len(fig.axes) == 3
    diff_ax = fig.axes[2]
    shown = diff_ax.images[0].get_array()[10, 10, :3]
    np.testing.assert_allclose(shown, colormaps["jet"](0.1)[:3], atol=0.02)
    assert diff_ax.get_xlabel() == "largest 1 % of white"
    # two test images: each difference below its image, as before
    fig = plots.render_rows([{"title": "t", "reference": ref,
                              "tests": [("a", test), ("b", ref)]}], scale=False)
    assert len(fig.axes) == 6 and fig.axes[4].get_xlabel() == "largest 1 % of white"


def test_sweep_knob_label_reads_recipe_symbols_as_maths():
    fig = plots.sweep_panels([0.0, 1.0], {"SVD": [1.0, 1.1]}, {"GenSSS": [1.0, 1.0]},
                             knob="heterogeneity contrast: [variation] sigma_s "
                                  "(sigma_a = sigma_s / 2)", scale=False)
    label = fig.axes[0].get_xlabel()
    assert "$\\sigma_s$" in label and "$\\sigma_a$" in label and "sigma_s " not in label
    assert label.count("$") % 2 == 0 and all(ln.count("$") % 2 == 0 for ln in label.split("\n"))
    # exponents as maths too (chapter 15 wrote "e^±a" as typed)
    fig = plots.sweep_panels([0.0, 1.0], {"SVD": [1.0, 1.1]}, {"GenSSS": [1.0, 1.0]},
                             knob="contrast a: sigma_s varies by e^±a, sigma_a by e^±a/2",
                             scale=False)
    label = fig.axes[0].get_xlabel()
    assert "$e^{\\pm a}$" in label and "$e^{\\pm a/2}$" in label and "^±" not in label


def test_point_labels_keep_off_the_line_they_label():
    """Chapter 13's Pareto front ran through the labels of its points (each written up and
    right of its point, where a rising front goes): a label now takes the first of four
    places around its point that no line crosses, inside the axes."""
    fig, axes = plots.figure()
    ax = axes[0, 0]
    xs, ys = np.arange(1.0, 9.0), np.arange(1.0, 9.0) * 1.5   # a front rising at 56 degrees
    ax.plot(xs, ys, "-o")
    ax.set_xlim(0, 10), ax.set_ylim(0, 15)
    placed = plots._style.label_points(ax, [f"K={x:g}" for x in xs], list(zip(xs, ys, strict=True)))
    line = ax.lines[0].get_transform().transform_path(ax.lines[0].get_path())
    frame = ax.get_window_extent()
    assert len(placed) == len(xs)
    for t in placed:
        box = t.get_window_extent()
        assert not line.intersects_bbox(box, filled=False), t.get_text()
        assert frame.x0 <= box.x0 <= box.x1 <= frame.x1 and frame.y0 <= box.y0 <= box.y1 <= frame.y1


def test_labels_in_a_cluster_get_leader_lines_and_cover_no_point():
    """Fig. 13.3: four points of a front close together; "GenSSS K=18" stood beside K = 19,
    read as its label. Where no place beside its point is clear, a label now stands farther
    out with a leader line to its own point, its box over no point."""
    fig, axes = plots.figure()
    ax = axes[0, 0]
    xs, ys = np.array([5.0, 5.1, 5.2, 5.3]), np.array([5.0, 5.3, 5.6, 5.9])
    ax.plot(xs, ys, "o")
    ax.set_xlim(0, 10), ax.set_ylim(0, 10)
    labels = [f"GenSSS K={k}" for k in (17, 18, 19, 20)]
    placed = plots._style.label_points(ax, labels, list(zip(xs, ys, strict=True)))
    assert [t.get_text() for t in placed] == labels  # none left out
    marks = ax.lines[0].get_transform().transform(ax.lines[0].get_xydata())
    led = [t for t in placed if t.arrow_patch is not None]
    assert led, "a cluster this tight leaves no clear place beside every point"
    for t, (x, y) in zip(placed, zip(xs, ys, strict=True), strict=True):
        assert t.xy == (x, y)  # the label (and its leader) points at its own point
        box = t.get_window_extent()
        if t.arrow_patch is not None:
            assert not any(box.contains(*m) for m in marks), t.get_text()
    boxes = [t.get_window_extent() for t in placed]
    assert not any(a.overlaps(b) for i, a in enumerate(boxes) for b in boxes[i + 1:])


def test_landscape_marks_at_one_point_both_show():
    """Fig 4.3: CMA-ES's cross, drawn at the grid optimum, hid its star; each mark is now
    smaller than the one before it and drawn over it, and none is clipped at the domain's
    edge (the GA's answer sat on it, half drawn)."""
    fig = plots.gene_landscape([0, 1], [0, 1, 2], np.arange(1, 7).reshape(2, 3),
                               points={"grid": (0, 0), "CMA-ES": (0, 0), "GA": (1, 2)},
                               scale=False)
    marks = [ln for ln in fig.axes[0].lines]
    assert [ln.get_label() for ln in marks] == ["grid", "CMA-ES", "GA"]
    sizes, orders = [ln.get_markersize() for ln in marks], [ln.get_zorder() for ln in marks]
    assert sizes == sorted(sizes, reverse=True) and sizes[0] >= sizes[1] + 3
    assert orders == sorted(orders) and len(set(orders)) == 3
    assert not any(ln.get_clip_on() for ln in marks)
    # the first an outline, the others filled, each in a colour of its own
    assert marks[0].get_markerfacecolor() == "none"
    faces = [ln.get_markerfacecolor() for ln in marks[1:]]
    assert "none" not in faces and len(set(faces)) == 2
    # every answer inside the frame, not on its edge: one at the last cell's outer edge
    fig = plots.gene_landscape([0, 1], [0, 1, 2], np.arange(1, 7).reshape(2, 3),
                               points={"grid": (0, 0), "GA": (1, 2.5)}, scale=False)
    lo, hi = fig.axes[0].get_xlim()
    assert lo <= -0.5 and hi > 2.5 + 0.05


def test_table_cells_as_the_book_writes_them():
    """"-0.0 %" and "-0.00 ± 0.00" (a tiny negative rounded) lose their sign, inf reads ∞,
    and the data sets' names read as the figures write them ("blue wax"), except in `code`,
    $maths$ and file names, and a material column's own names (a user's data set) too."""
    from gensss.plots.tables import cell

    assert cell("-0.0 %") == "0.0\u00a0%" and cell("−0.00") == "0.00" and cell(-0.0) == "0.0"
    assert cell("+0.00 ± 0.01") == "0.00\u00a0±\u00a00.01"
    assert cell("-0.05") == "-0.05" and cell("1e-0") == "1e-0" and cell("x-0.0") == "x-0.0"
    assert cell("inf") == "∞" and cell(float("-inf")) == "−∞" and cell("info") == "info"
    assert cell("on blue_wax, chessboard_4x4: 0.1.") == "on blue wax, chessboard 4x4: 0.1."
    for kept in ("`blue_wax`", "$blue_wax$", "cache/blue_wax.npy", "blue_wax.npy", "#blue_wax",
                 "'blue_wax'",
                 "n_samples = 3"):
        assert cell(kept).replace("\u00a0", " ") == kept
    t = plots.markdown_table([{"material": "my_scan", "note": "my_scan is lower"}])
    assert t.splitlines()[2] == "| my scan | my scan is lower |"
    assert plots.readable("GenSSS on yellow_wax") == "GenSSS on yellow wax"
    assert plots.readable("blue_wax's RMSE") == "blue wax's RMSE"
    assert plots.Markdown("on blue_wax").data == "on blue wax"


@pytest.mark.parametrize("logy", [True, False])
def test_grouped_bars_value_labels_inside_the_axes(logy):
    """Fig 6.2: the rotated value labels of the tallest bars ("0.000675") stood above the
    axes, into the legend; the y axis now rises until every label is inside."""
    v = np.array([[1.03e-4, 1.44e-4, 1.99e-4, 1.26e-5], [2.28e-4, 3.72e-4, 3.82e-4, 6.75e-4]])
    fig = plots.grouped_bars(v, ["blue_wax", "chessboard_4x4"], ["a", "b", "c", "d"],
                             logy=logy, scale=False)
    ax = fig.axes[0]
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    frame = ax.get_window_extent(r)
    tops = [t.get_window_extent(r).y1 for t in ax.texts if t.get_text()]
    assert len(tops) == v.size and max(tops) <= frame.y1 + 0.5


def test_grouped_bars_in_given_axes_leave_room_for_the_legend_not_more():
    """Fig 12.2: the headroom for a legend inside given axes was multiplied by the number of
    series (a truthy int, not True), so 5 series put the tallest bar (11.2) under a y axis
    up to 46; now it is the room a legend of that many rows takes."""
    v = np.array([[0.0, 2.5, 1.2, 3.9, 7.9], [2.2, 4.5, 1.0, 2.0, 11.2]])
    fig, axes = plots.figure(2, height=3.4)
    plots.grouped_bars(v, ["a", "b"], ["s1", "s2", "s3", "s4", "s5"], logy=False,
                       annotate=False, ax=axes[0, 0], scale=False)
    assert 11.2 * 1.3 < axes[0, 0].get_ylim()[1] < 11.2 * 2


def test_grouped_bars_mark_bounds_apart_from_measurements():
    """Fig 9.1: a size search that never reached GenSSS's RMSE gives a lower bound, which
    the bar drew like a measurement; such a bar is now hatched and its label reads "≥"."""
    v = np.array([[1.14, 2.26], [3.14, 2.35]])
    fig = plots.grouped_bars(v, ["blue_wax", "jade"], ["ours", "paper"], logy=False,
                             bounds=[["", ""], ["≥", ""]], scale=False)
    ax = fig.axes[0]
    texts = sorted(t.get_text() for t in ax.texts if t.get_text())
    assert texts == ["1.14", "2.26", "2.35", "≥3.14"]
    hatched = [p.get_height() for p in ax.patches if p.get_hatch()]
    assert hatched == [pytest.approx(3.14)]
    # as dots (a log axis): the bound an open triangle pointing up, to where the value lies
    ax = plots.grouped_bars(v, ["blue_wax", "jade"], ["ours", "paper"], logy=True,
                            bounds=[["", ""], ["≤", "≥"]], scale=False).axes[0]
    assert sorted(t.get_text() for t in ax.texts if t.get_text()) == [
        "1.14", "2.26", "≤3.14", "≥2.35"]
    marks = {}  # value: (its marker, open)
    for c in ax.collections:
        verts = c.get_paths()[0].vertices
        shape = "o" if len(verts) > 4 else "^" if verts[0, 1] > 0 else "v"  # apex first
        faces = np.broadcast_to(c.get_facecolors(), (len(c.get_offsets()), 4))
        for (_, y), face in zip(c.get_offsets(), faces, strict=True):
            marks[round(float(y), 2)] = shape, tuple(face[:3]) == (1.0, 1.0, 1.0)
    assert marks == {1.14: ("o", False), 2.26: ("o", False), 3.14: ("v", True),
                     2.35: ("^", True)}
    with pytest.raises(ValueError, match="bounds must hold"):
        plots.grouped_bars(v, ["a", "b"], ["s", "t"], bounds=[["", ">"], ["", ""]])


def test_values_on_a_log_axis_are_dots_not_bars():
    """Figs 6.1, 6.2, 10.1: bars on a log axis rose from its arbitrary bottom, so an RMSE
    3× another drew a bar many times as tall; there each value is a dot at its height."""
    v = np.array([[2.17e-4, 6.75e-4], [1.87e-4, np.nan]])
    ax = plots.grouped_bars(v, ["a", "b"], ["x", "y"], logy=True, scale=False).axes[0]
    assert not [p for p in ax.patches if p.get_height() < 1]  # no bar (grey bands are spans)
    ys = sorted(float(y) for c in ax.collections for _, y in c.get_offsets()
                if np.isfinite(y))
    np.testing.assert_allclose(ys, sorted(v[np.isfinite(v)]))
    assert "NaN" in [t.get_text() for t in ax.texts]
    assert [t.get_text() for t in ax.figure.legends[0].get_texts()] == ["x", "y"]
    # with a base (ratios on 1) they stay bars, hanging from it
    ax = plots.grouped_bars(v[:1], ["a"], ["x", "y"], logy=True, base=1e-4, scale=False).axes[0]
    assert len(ax.patches) == 2


def test_ratio_bars_stand_on_one():
    """Fig 9.1: size ratios on a log axis grew from its arbitrary bottom, so 0.6 rose like a
    gain. With base=1 a bar runs from 1 to its value: down for a ratio below 1, up above."""
    fig = plots.grouped_bars(np.array([[0.6, 3.0], [1.5, 0.9]]), ["a", "b"], ["x", "y"],
                             logy=True, base=1.0, scale=False)
    ax = fig.axes[0]
    bars = sorted((p for p in ax.patches), key=lambda p: p.get_x())
    ends = {round(p.get_y() + p.get_height(), 6) for p in bars}
    assert all(p.get_y() == pytest.approx(1.0) for p in bars)
    assert ends == {0.6, 3.0, 1.5, 0.9}
    assert [p.get_height() < 0 for p in bars] == [True, False, False, True]
    assert any(np.allclose(ln.get_ydata(), 1.0) for ln in ax.lines)  # the line at 1
    lo, hi = ax.get_ylim()
    assert lo < 0.6 and hi > 3.0
    labels = sorted(t.get_text() for t in ax.texts if t.get_text())
    assert labels == ["0.6", "0.9", "1.5", "3"]


def test_numbers_of_one_column_share_a_format():
    """Table 7.1 wrote "9.64e-05" beside "0.000131" in one column, Table 10.1 "0.0002" beside
    six digits: one format per column, chosen by its smallest and largest magnitude."""
    assert plots.numbers([9.64e-05, 0.000131]) == ["9.64e-05", "1.31e-04"]
    assert plots.numbers([0.0002, 0.00131, 0.5]) == ["2.00e-04", "1.31e-03", "5.00e-01"]
    assert plots.numbers([0.0012, 0.5, 12]) == ["0.00120", "0.500", "12.0"]
    assert plots.numbers([1.0, 1234.0]) == ["1.00e+00", "1.23e+03"]
    assert plots.numbers([0.0, 0.25, float("inf")]) == ["0.00", "0.250", "∞"]


def test_genes_in_prose_are_maths():
    """Chapters 1 and 3 wrote the GA's genes as "alpha = 0.9999, range = 16.32"."""
    assert plots.genes(("alpha", "range"), [0.99991, 16.3212]) == \
        r"$\alpha$ = 0.9999, range = 16.32 texels"
    assert plots.genes(("log10_alpha", "beta"), [0.5, 2], digits=3) == \
        r"$\log_{10}\alpha$ = 0.5, $\beta$ = 2"
    with pytest.raises(ValueError, match="1 values for the 2 genes"):
        plots.genes(("alpha", "range"), [1.0])


def test_infinite_psnr_is_marked_not_joined():
    """Fig 13.3 drew the measured data (PSNR ∞) at 93 dB and ran the Pareto front's line
    to it, as if it were a finite PSNR."""
    from gensss.plots import renders

    pts = [{"method": "GenSSS", "label": f"K={k}", "transport": 0.01 * k, "psnr": 40 + 5 * k}
           for k in (1, 2, 3)] + [{"method": "measured", "label": "measured data",
                                   "transport": 0.1, "psnr": np.inf}]
    fig = renders.psnr_vs_time(pts, front=["K=1", "K=2", "K=3", "measured data"], scale=False)
    ax = fig.axes[0]
    front = [ln for ln in ax.lines if ln.get_label() == "Pareto front"]
    assert len(front) == 1 and list(front[0].get_ydata()) == [45, 50, 55]
    assert any("PSNR ∞" in t.get_text() for t in ax.texts)
    (meas,) = [ln for ln in ax.lines if ln.get_label() == "measured"]
    assert meas.get_ydata()[0] > 55 and ax.get_ylim()[1] > meas.get_ydata()[0]
    labels = {t.get_text(): t.get_position()[1] for t in ax.get_yticklabels()}
    assert labels["∞"] == pytest.approx(meas.get_ydata()[0])  # its tick reads ∞, not 58


def test_a_material_keeps_its_colour_across_figures():
    """Chapter 4's GA histories and chapter 7's curves drew materials in the order each
    figure listed them, so a material changed colour between figures, and blue wax took
    GenSSS's blue: a material now has one colour in every figure, none a method's."""
    from gensss.plots._style import MATERIAL_COLOURS, METHOD_MARKERS

    methods = {plots.method_colour(m) for m in METHOD_MARKERS}
    assert not methods & set(MATERIAL_COLOURS.values())
    assert len(set(MATERIAL_COLOURS.values())) == len(MATERIAL_COLOURS)
    xy = (np.arange(1, 4), np.array([3.0, 2.0, 1.0]))
    a = plots.series_plot({"jade": xy, "blue_wax": xy}, scale=False)
    b = plots.series_plot({"blue_wax": xy, "chessboard_4x4": xy, "jade": xy}, scale=False)
    colour = lambda fig: {ln.get_label(): ln.get_color() for ln in fig.axes[0].lines}  # noqa: E731
    assert colour(a)["jade"] == colour(b)["jade"] == MATERIAL_COLOURS["jade"]
    assert colour(a)["blue wax"] == colour(b)["blue wax"] == MATERIAL_COLOURS["blue_wax"]
    h = {"generation": np.arange(3), "best": np.array([3.0, 2, 1]), "seconds": np.arange(3.0)}
    g = plots.ga_convergence({"chessboard_4x4": h, "jade": h, "yellow_wax": h}, scale=False)
    best = {ln.get_label().split(" best")[0]: ln.get_color() for ln in g.axes[0].lines
            if " best" in ln.get_label()}
    assert best == {"chessboard 4x4": MATERIAL_COLOURS["chessboard_4x4"],
                    "jade": MATERIAL_COLOURS["jade"], "yellow wax": MATERIAL_COLOURS["yellow_wax"]}
    # a series that is not a material keeps the series colours
    c = plots.series_plot({"K rounds": xy, "LAPACK": xy}, scale=False)
    assert list(colour(c).values()) == [plots.SERIES_COLOURS[0], plots.SERIES_COLOURS[1]]


def test_accuracy_vs_time_gives_every_point_its_own_marker_and_colour():
    """Fig. 4.2 has 16 variants: the ten-long marker and colour cycles repeated their pair
    every ten points, so ID 14 (power) looked like ID 4 and ID 11 like ID 1."""
    pts = {f"ID {i}": (0.1 * (i + 1), 1.0 / (i + 1)) for i in range(16)}
    fig = plots.accuracy_vs_time(pts, label_front=True, scale=False)
    lines = [ln for ln in fig.axes[0].lines if ln.get_label().startswith("ID ")]
    pairs = {(ln.get_marker(), ln.get_color()) for ln in lines}
    assert len(lines) == 16 and len(pairs) == 16
    written = {t.get_text() for t in fig.axes[0].texts}
    assert written and written <= set(pts)  # front labels (all 16 are on this front)


def test_ga_convergence_counts_generations_as_the_ga_does():
    """Fig. 1.3's legend said 64, 67 and 53 generations where the text (the GA's result)
    said 63, 66 and 52: the history holds generation 0, the initial population, too."""
    from gensss import ga

    res = ga.minimize(lambda p: ((p - 0.3) ** 2).sum(1), [0, 0], [1, 1], rng=0,
                      max_generations=7)
    fig = plots.ga_convergence(res.history, scale=False)
    label = fig.axes[0].lines[0].get_label()
    assert f"({res.generations} gen.," in label, (label, res.generations)


def test_span_writes_one_value_where_both_ends_print_alike():
    """Chapter 5 wrote "4.2–4.2 times weaker"."""
    assert plots.span([4.21, 4.24], ".1f", " times") == "4.2 times"
    assert plots.span([0.47, 2.113, 1.0], ".2f", " s") == "0.47–2.11 s"
    with pytest.raises(ValueError, match="no values"):
        plots.span([])


def test_matrix_pair_change_panel_shows_where_in_the_kernel_the_transformation_acts():
    """Figs 1.2 and 3.2: a transformation acting at d = 0 alone changed one column of 625,
    drawn as a line too faint to see, and Fig. 3.2 normalized its crop by the crop's own
    maximum instead of the channel's (a spurious -17 % copy of R'). The panel is now the
    k x k kernel of max_i |after - before / top|, ``top`` the channel's maximum."""
    rng = np.random.default_rng(0)
    before = rng.uniform(0.1, 1.0, (30, 25))
    top = 2.0  # the whole channel's maximum, above this crop's
    after = before / top
    after[:, 12] += 0.3  # d = 0 alone (the centre of the 5 x 5 kernel)
    fig = plots.matrix_pair(before, after, change=True, top=top, scale=False)
    img = fig.axes[2].images[0].get_array()
    assert img.shape == (5, 5)
    expect = np.zeros((5, 5))
    expect[2, 2] = 0.3
    np.testing.assert_allclose(img, expect, atol=1e-12)
    with pytest.raises(ValueError, match="D = 24 offsets is not a k x k kernel"):
        plots.matrix_pair(before[:, :24], after[:, :24], change=True, scale=False)
