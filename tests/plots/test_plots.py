"""gensss.plots: every helper returns a Figure that renders headless, with its scale badge."""

import io

import colour
import numpy as np
import pytest
from matplotlib.figure import Figure

from gensss import plots


def _render(fig: Figure) -> np.ndarray:
    """Draw through Agg (no display) and return the RGBA pixels."""
    assert isinstance(fig, Figure)
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    assert buf.getvalue()[:8] == b"\x89PNG\r\n\x1a\n"
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())


def _badge(fig: Figure) -> str:
    texts = [t.get_text() for t in fig.texts if t.get_gid() == "gensss-scale"]
    assert len(texts) == 1, texts
    return texts[0]


def _history(n=12, rng=0):
    g = np.random.default_rng(rng)
    best = np.minimum.accumulate(0.1 * np.exp(-np.arange(n) / 4) + 0.01 * g.random(n))
    return {"generation": np.arange(n), "best": best, "mean": best * 1.5,
            "seconds": np.cumsum(0.05 + 0.01 * g.random(n))}


def test_srgb_uses_colour_science_encoding():
    x = np.linspace(0, 1, 11)[:, None].repeat(3, 1)
    np.testing.assert_allclose(plots.srgb(x), colour.cctf_encoding(x, function="sRGB"))
    assert plots.srgb(np.array([[np.nan, np.inf, -1.0]])).tolist() == [[0.0, 0.0, 0.0]]
    assert plots.srgb(np.full((2, 3), 4.0)).max() == pytest.approx(1.0)


def test_albedo_image_channels_first_and_last():
    rng = np.random.default_rng(0)
    a = rng.random((3, 6, 9)) * 0.8
    fig = plots.albedo_image(a, scale="smoke")
    shown = fig.axes[0].images[0].get_array()
    assert shown.shape == (6, 9, 3)
    np.testing.assert_allclose(shown, colour.cctf_encoding(np.moveaxis(a, 0, -1)))
    fig2 = plots.albedo_image(np.moveaxis(a, 0, -1), scale="smoke")
    np.testing.assert_allclose(fig2.axes[0].images[0].get_array(), shown)
    assert _badge(fig) == "scale: smoke"
    _render(fig)


@pytest.mark.parametrize("value", [0.0, np.nan])
def test_albedo_image_degenerate(value):
    fig = plots.albedo_image(np.full((3, 4, 4), value), scale="smoke")
    shown = np.asarray(fig.axes[0].images[0].get_array())
    assert np.isfinite(shown).all() and shown.max() == 0
    _render(fig)


def test_albedo_image_rejects_wrong_shape():
    with pytest.raises(ValueError, match=r"\(3, H, W\)"):
        plots.albedo_image(np.zeros((4, 4)))


def test_scale_badge_follows_environment(monkeypatch):
    monkeypatch.setenv("GENSSS_SCALE", "paper")
    fig = plots.matrix_image(np.ones((5, 9)))
    assert _badge(fig) == "scale: paper"
    plots.scale_badge(fig, "smoke")
    assert _badge(fig) == "scale: smoke"  # replaced, not duplicated


def test_matrix_image_log_and_zero_entries():
    rng = np.random.default_rng(1)
    m = rng.random((40, 25)) ** 4
    m[:, :3] = 0  # x_o outside the sample
    fig = plots.matrix_image(m, scale="smoke")
    im = fig.axes[0].images[0]
    assert im.norm.__class__.__name__ == "LogNorm"
    assert np.isfinite(np.asarray(im.get_array())).all()
    _render(fig)


def test_matrix_image_all_zero_and_nan():
    fig = plots.matrix_image(np.zeros((10, 9)), scale="smoke")
    assert any(t.get_text() == "all zero" for t in fig.axes[0].texts)
    _render(fig)
    fig = plots.matrix_image(np.full((10, 9), np.nan), scale="smoke")
    _render(fig)


def test_matrix_image_samples_many_rows():
    fig = plots.matrix_image(np.ones((5000, 9)), max_rows=1000, scale="smoke")
    assert fig.axes[0].images[0].get_array().shape == (1000, 9)
    assert "1 row in 5 shown" in fig.axes[0].get_ylabel()
    # the ticks count the matrix's rows (they had counted the 1000 rows drawn)
    ax = fig.axes[0]
    fig.canvas.draw()
    ticks = {t.get_text(): t.get_position()[1] for t in ax.get_yticklabels() if t.get_text()}
    assert ticks and all(float(k) == pytest.approx(5 * y) for k, y in ticks.items()), ticks
    assert max(map(float, ticks)) > 1000


def test_matrix_pair_two_panels():
    rng = np.random.default_rng(2)
    fig = plots.matrix_pair(rng.random((30, 25)), rng.random((30, 25)), scale="smoke")
    assert sum(1 for ax in fig.axes if ax.images) == 2
    assert _badge(fig) == "scale: smoke"
    _render(fig)


def test_ga_convergence_three_channels():
    fig = plots.ga_convergence([_history(rng=i) for i in range(3)], scale="smoke")
    ax = fig.axes[0]
    assert len(ax.lines) == 6  # best and mean per channel
    assert ax.get_xlabel() == "seconds" and ax.get_yscale() == "log"
    assert any("R best" in t.get_text() for t in ax.get_legend().get_texts())
    _render(fig)


def test_ga_convergence_edge_cases():
    h = _history()
    h["mean"] = np.full_like(h["best"], np.inf)  # infeasible populations
    fig = plots.ga_convergence({"power": h, "log": _history(rng=3)}, scale="smoke")
    assert len(fig.axes[0].lines) == 3
    _render(fig)
    empty = {"generation": [], "best": [], "mean": [], "seconds": []}
    _render(plots.ga_convergence(empty, scale="smoke"))
    # a channel of zeros has no search (gensss.fit): the legend says so, the axis stays log
    fig = plots.ga_convergence([_history(rng=1), _history(rng=2), empty], scale="smoke")
    texts = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert "B: no search" in texts and fig.axes[0].get_yscale() == "log"


def test_accuracy_vs_k_twin_axis():
    K = np.arange(1, 21)
    sweep = {"K": K, "rmse": 0.1 / K, "fit_seconds": 0.01 * K}
    fig = plots.accuracy_vs_k(sweep, scale="smoke")
    ax, tax = fig.axes[0], fig.axes[1]
    assert ax.get_yscale() == "log" and tax.get_ylabel() == "fit time (s)"
    np.testing.assert_allclose(ax.lines[0].get_ydata(), 0.1 / K)
    np.testing.assert_allclose(tax.lines[0].get_ydata(), 0.01 * K)
    _render(fig)
    fig = plots.accuracy_vs_k({"GenSSS": sweep, "SVD": {**sweep, "rmse": 0.2 / K}},
                              scale="smoke")
    assert len(fig.axes[0].lines) == 2
    _render(fig)


def test_accuracy_vs_k_zero_rmse_stays_linear():
    fig = plots.accuracy_vs_k({"K": [1, 2], "rmse": [0.0, 0.0], "fit_seconds": [0, 0]},
                              scale="smoke")
    assert fig.axes[0].get_yscale() == "linear"
    _render(fig)


def test_accuracy_vs_time_labels_and_front():
    pts = {"GenSSS K=5": (2.0, 0.01), "SVD K=5": (0.5, 0.02), "NMF": (10.0, 0.03)}
    fig = plots.accuracy_vs_time(pts, scale="smoke")
    ax = fig.axes[0]
    # every point named in the legend, each with its own marker (points at one place stay
    # apart); the log axis labelled in plain numbers, no minor labels running together
    assert [t.get_text() for t in ax.get_legend().get_texts()] == [*pts, "Pareto front"]
    assert len({ln.get_marker() for ln in ax.lines if ln.get_label() in pts}) == len(pts)
    front = [ln for ln in ax.lines if ln.get_label() == "Pareto front"][0]
    assert list(front.get_xdata()) == [0.5, 2.0]  # NMF is dominated
    # a staircase: no straight segment promising trade-offs no method reaches
    assert front.get_drawstyle() == "steps-post"
    _render(fig)
    assert "0.5" in {t.get_text() for t in ax.get_xticklabels()}
    assert not any(t.get_text() for t in ax.get_xminorticklabels())
    rows = [{"label": "a", "seconds": 0.0, "rmse": 0.1}, {"label": "b", "seconds": np.nan,
                                                        "rmse": 1}]
    fig = plots.accuracy_vs_time(rows, scale="smoke")
    assert fig.axes[0].get_xscale() == "linear"  # a zero time cannot go on a log axis
    _render(fig)
    _render(plots.accuracy_vs_time({}, scale="smoke"))


def test_difference_image_gain_and_clip():
    ref = np.zeros((3, 4, 5))
    tst = ref.copy()
    tst[1, 0, 0] = 0.05
    tst[0, 1, 1] = 1.0
    fig = plots.difference_image(ref, tst, scale="smoke")
    shown = np.asarray(fig.axes[0].images[0].get_array())
    assert shown[0, 0] == pytest.approx(0.5) and shown[1, 1] == 1.0 and shown[2, 2] == 0
    _render(fig)
    _render(plots.difference_image(ref, ref, scale="smoke"))  # all-zero difference
    with pytest.raises(ValueError, match="differ in shape"):
        plots.difference_image(ref, np.zeros((3, 4, 4)))


def test_delta_e_image():
    rng = np.random.default_rng(4)
    ref = rng.random((3, 5, 6))
    fig = plots.delta_e_image(ref, ref, scale="smoke")
    assert np.asarray(fig.axes[0].images[0].get_array()).max() == pytest.approx(0, abs=1e-9)
    fig = plots.delta_e_image(ref, ref * 0.5, scale="smoke")
    de = np.asarray(fig.axes[0].images[0].get_array())
    assert np.isfinite(de).all() and de.mean() > 1
    _render(fig)
    _render(plots.delta_e_image(np.zeros((3, 2, 2)), np.zeros((3, 2, 2)), scale="smoke"))


def test_figures_display_as_png_in_notebooks():
    fig = plots.accuracy_vs_k({"K": [1, 2], "rmse": [0.2, 0.1], "fit_seconds": [0.1, 0.2]},
                              scale="smoke")
    assert isinstance(fig, plots.BookFigure)
    png, shown = fig._repr_png_()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    # Drawn at twice the pixels it is shown at (sharp on a high-density screen), and shown at
    # the size of its inches at figure.dpi: bbox_inches="tight" fits the drawn artists and pads
    # them by savefig.pad_inches each side, so the shown width is the figure's within that.
    width, height = int.from_bytes(png[16:20], "big"), int.from_bytes(png[20:24], "big")
    assert abs(width - 2 * shown["width"]) <= 1 and abs(height - 2 * shown["height"]) <= 1
    design, pad = fig.get_figwidth() * fig.dpi, 0.1 * fig.dpi
    assert design - 2 * pad < shown["width"] <= design + 2 * pad + 1


def test_ga_convergence_one_shared_history():
    fig = plots.ga_convergence([_history()], scale="smoke")
    assert fig.axes[0].get_legend().get_texts()[0].get_text().startswith("RGB best")


def test_lighter_mixes_a_colour_with_white():
    """Fig 9.1's second series of a method: its colour mixed with white, so that it reads
    as that method's and not as another's (a lavender beside Peers et al.'s red had read
    as SubEdit's purple)."""
    assert plots.lighter("#000000", 0.5) == (0.5, 0.5, 0.5)
    assert plots.lighter("white") == (1.0, 1.0, 1.0)
    r, g, b = plots.lighter("#d62728")
    assert r > g and r > b and min(r, g, b) > 0.5  # still red, and paler


def test_ga_convergence_labels_values_between_decades():
    """Fig 1.3's three curves lay at 0.08-0.095, between its only two labels (0.1, 0.2)."""
    n = 10
    h = {"generation": np.arange(n), "best": np.linspace(0.095, 0.08, n),
         "mean": np.linspace(0.2, 0.12, n), "seconds": np.arange(1, n + 1) * 0.1}
    fig = plots.ga_convergence([h], scale=False)
    ax = fig.axes[0]
    fig.canvas.draw()
    shown = {t.get_text() for t in ax.yaxis.get_ticklabels(minor=True)
             if t.get_text() and ax.get_ylim()[0] <= t.get_position()[1] <= ax.get_ylim()[1]}
    assert shown & {"0.08", "0.09"}, shown


def test_one_sweep_draws_rmse_and_time_in_two_colours():
    """Fig 1.4: RMSE and fit time on twin axes were one blue, told apart by dashes only;
    each axis's label now has its line's colour."""
    fig = plots.accuracy_vs_k({"K": [1, 2, 3], "rmse": [0.3, 0.2, 0.1],
                               "fit_seconds": [0.1, 0.2, 0.3]}, scale=False)
    ax, tax = fig.axes[0], fig.axes[1]
    c_r, c_t = ax.lines[0].get_color(), tax.lines[0].get_color()
    assert c_r != c_t
    assert ax.yaxis.label.get_color() == c_r and tax.yaxis.label.get_color() == c_t


def test_log_minor_labels_sit_on_the_major_labels_line():
    """A minor tick is shorter than a major one: its label sat nearer the axis ("0.1" below
    0.05 and 0.2). The minor labels' pad makes up the difference."""
    from gensss.plots._style import _label_log_minors

    fig, axes = plots.figure()
    ax = axes[0, 0]
    ax.set_xscale("log")
    ax.set_xlim(0.03, 0.3)
    _label_log_minors(ax.xaxis, 0.03, 0.3)
    major, minor = ax.xaxis.get_major_ticks()[0], ax.xaxis.get_minor_ticks()[0]
    assert minor.get_tick_padding() < major.get_tick_padding()
    assert minor.get_pad() + minor.get_tick_padding() == pytest.approx(
        major.get_pad() + major.get_tick_padding())
