"""gensss.plots with a user's own small inputs: the scale badge only where a scale is known,
one RGB layout rule, NaN and inf shown as such, readable notes, axes and isolated points."""

import io

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.colors import LogNorm, to_rgb
from matplotlib.figure import Figure

from gensss import plots
from gensss.plots._style import CHANNEL_COLOURS


def _badges(fig: Figure) -> list[str]:
    """The visible scale badges of a figure."""
    return [t.get_text() for t in fig.texts
            if t.get_gid() == "gensss-scale" and t.get_visible() and t.get_text()]


def _draw(fig: Figure) -> Figure:
    fig.savefig(io.BytesIO(), format="png")
    return fig


def _stages_dict(scale):
    """The smallest dict the method diagrams draw (shapes as stages gives them)."""
    g = np.random.default_rng(0)
    K, W, H, k = 2, 4, 3, 3
    N, D = W * H, k * k
    R = g.random((N, D))
    return {"scale": scale, "K": K, "channel": 1, "measured": R, "transformed": R ** 0.5,
            "history": [{"best": np.linspace(2, 1, 5)}], "f": g.standard_normal((K, H, W)),
            "h": g.standard_normal((K, k, k)), "s": np.array([2.0, 1.0]),
            "v": g.standard_normal((K, k, k)),
            "residuals": g.standard_normal((K, N, D)).astype(np.float32),
            "rmse_transformed": np.array([1.0, 0.5, 0.2]), "rmse": np.array([0.1, 0.05]),
            "reconstruction": R, "albedo": g.random((3, H, W)),
            "albedo_after": g.random((K, 3, H, W))}


# ------------------------------------------------------------------------------ scale badge


def test_badge_only_where_a_scale_is_known(monkeypatch):
    a = np.arange(6.0).reshape(2, 3)
    monkeypatch.delenv("GENSSS_SCALE", raising=False)
    assert _badges(_draw(plots.value_map(a))) == []          # one's own data: no scale
    assert _badges(plots.value_map(a, scale="paper")) == ["scale: paper"]
    monkeypatch.setenv("GENSSS_SCALE", "smoke")               # as the book's kernels run
    fig = plots.value_map(a)
    assert _badges(fig) == ["scale: smoke"]
    assert _badges(plots.value_map(a, scale=False)) == []
    plots.scale_badge(fig, False)                             # turned off afterwards
    assert _badges(_draw(fig)) == []
    plots.scale_badge(fig, "paper")                           # and on again, once
    assert _badges(fig) == ["scale: paper"]
    with pytest.raises(ValueError, match="scale 'big' is not one of"):
        plots.value_map(a, scale="big")
    with pytest.raises(TypeError, match="scale must be a scale name, False or None"):
        plots.value_map(a, scale=1)


def test_badge_of_a_result_is_the_scale_it_carries(monkeypatch):
    monkeypatch.setenv("GENSSS_SCALE", "smoke")
    # a result of one's own data says "scale": None: no badge, whatever the environment
    assert _badges(plots.framework(_stages_dict(None))) == []
    assert _badges(plots.error_chain(_stages_dict(None), scale="paper")) == ["scale: paper"]
    monkeypatch.delenv("GENSSS_SCALE")
    assert _badges(plots.rank1_step(_stages_dict("standard"))) == ["scale: standard"]
    assert _badges(plots.rank1_step(_stages_dict("standard"), scale=False)) == []
    prof = {"r_mm": [1.0, 2.0], "dipole": np.ones((3, 2)), "mc": np.ones((3, 2)),
            "mc_se": np.ones((3, 2))}
    res = {"scale": "paper", "materials": {"a": {"profile": prof, "beam": {}}}}
    assert _badges(plots.validation_profiles(res)) == ["scale: paper"]


# ------------------------------------------------------------------------- RGB layout rule


def _encoded(hwc):
    import colour

    return colour.cctf_encoding(np.clip(hwc, 0, 1), function="sRGB")


def test_albedo_image_layouts_and_the_ambiguous_shape():
    g = np.random.default_rng(0)
    chw = g.random((3, 4, 5)) * 0.8
    for a in (chw, np.moveaxis(chw, 0, -1)):                  # channels first, last
        np.testing.assert_allclose(plots.albedo_image(a).axes[0].images[0].get_array(),
                                   _encoded(np.moveaxis(chw, 0, -1)))
    amb = g.random((3, 5, 3)) * 0.8                           # (3, H, W) with W = 3
    shown = plots.albedo_image(amb).axes[0].images[0].get_array()
    np.testing.assert_allclose(shown, _encoded(np.moveaxis(amb, 0, -1)))
    assert shown.shape == (5, 3, 3)
    with pytest.raises(ValueError, match=r"albedo: expected an RGB image .* got \(4, 4\)"):
        plots.albedo_image(np.zeros((4, 4)))


def test_pipeline_maps_layouts_and_the_ambiguous_shape():
    """E and B are texel maps, (3, Hc, Wc) as the renderer gives them: a (3, Hc, 3) map is
    read channels first; the rendered image is (h, w, 3): a (3, w, 3) one channels last."""
    g = np.random.default_rng(1)
    E = g.random((3, 6, 3))
    img = g.random((3, 5, 3))
    fig = plots.pipeline_maps(E, np.moveaxis(E, 0, -1), img)
    e_shown, b_shown, i_shown = (ax.images[0].get_array() for ax in fig.axes[:3])
    assert e_shown.shape == b_shown.shape == (6, 3, 3) and i_shown.shape == (3, 5, 3)
    ex = plots.auto_exposure(E)
    np.testing.assert_allclose(e_shown, plots.srgb(np.moveaxis(E, 0, -1), ex))
    np.testing.assert_allclose(b_shown, e_shown)
    np.testing.assert_allclose(i_shown, plots.srgb(img, plots.auto_exposure(img)))
    fig = plots.pipeline_maps(g.random((3, 4, 6)), g.random((4, 6, 3)), g.random((3, 7, 8)))
    assert [ax.images[0].get_array().shape for ax in fig.axes[:3]] == [(4, 6, 3), (4, 6, 3),
                                                                       (7, 8, 3)]
    with pytest.raises(ValueError, match=r"pipeline_maps: E: expected an RGB image"):
        plots.pipeline_maps(np.zeros((4, 4)), E, img)
    # rendered images channels first are read too (imshow refused a (3, h, w) array)
    fig = plots.render_images({"a": g.random((3, 4, 6))})
    assert fig.axes[0].images[0].get_array().shape == (4, 6, 3)


# ------------------------------------------------------------------- NaN, inf and blank maps


def test_value_map_shows_nan_and_inf_apart_from_values():
    a = np.arange(12.0).reshape(3, 4) / 10
    a[0, 1], a[2, 3] = np.nan, np.inf
    a[1, 1] = -np.inf
    fig = plots.value_map(a, label="rel. error")
    im = fig.axes[0].images[0]
    shown = np.ma.masked_invalid(im.get_array())
    assert list(zip(*np.nonzero(np.ma.getmaskarray(shown)), strict=True)) == [(0, 1), (1, 1),
                                                                               (2, 3)]
    # the colour scale is the finite values' own minimum and maximum (no arithmetic: exact)
    fin = a[np.isfinite(a)]
    assert (im.norm.vmin, im.norm.vmax) == (fin.min(), fin.max())
    # the bad colour is far from every colour of the map: at least 0.5 in RGB (the map's
    # nearest colour to a candidate lies 0.5 to 1.0 away; a value's colour is 0 away)
    cm = im.get_cmap()
    lut = cm(np.linspace(0, 1, 256))[:, :3]
    bad = np.array(cm.get_bad()[:3])
    assert np.min(np.linalg.norm(lut - bad, axis=1)) >= 0.5
    assert "3 of 12 texels\nNaN or inf" in fig.axes[0].get_xlabel()
    _draw(fig)
    # the colour bar of an all-NaN map still has a range
    _draw(plots.value_map(np.full((2, 2), np.nan)))


def test_matrix_image_nan_and_inf_shown_and_counted():
    rng = np.random.default_rng(2)
    m = rng.random((20, 9)) + 0.1
    m[3, 4], m[7, 0] = np.nan, np.inf
    fig = plots.matrix_image(m)
    im = fig.axes[0].images[0]
    mask = np.ma.getmaskarray(np.ma.masked_invalid(im.get_array()))
    assert mask[3, 4] and mask[7, 0] and mask.sum() == 2
    assert im.norm.vmax == np.nanmax(np.where(np.isfinite(m), m, np.nan))   # exact: a copy
    assert "2 of 180 entries\nNaN or inf" in fig.axes[0].get_xlabel()
    # counted over the whole matrix, also where the shown rows are a sample
    big = np.ones((5000, 9))
    big[1, 1] = np.nan
    fig = plots.matrix_image(big, max_rows=1000)
    assert "1 of 45000 entries\nNaN or inf" in fig.axes[0].get_xlabel()


def _luminance(c) -> float:
    r, g, b = to_rgb(c)
    return 0.2126 * r + 0.7152 * g + 0.0722 * b


@pytest.mark.parametrize("value", [0.0, np.nan])
def test_matrix_image_blank_panel_note_is_readable(value):
    fig = _draw(plots.matrix_image(np.full((10, 9), value)))
    ax = fig.axes[0]
    if value == 0.0:
        note = [t for t in ax.texts if t.get_text() == "all zero"][0]
        box = note.get_bbox_patch()
        assert box is not None, "the note needs a box of its own, not the map's black"
        # black text on a (near-)white box: a luminance contrast of at least 0.7 of 1
        assert _luminance(box.get_facecolor()) - _luminance(note.get_color()) >= 0.7
    else:
        assert "all 90 entries\nNaN or inf" in ax.get_xlabel()
        assert np.ma.getmaskarray(np.ma.masked_invalid(ax.images[0].get_array())).all()


def test_difference_and_delta_e_show_nan_pixels():
    g = np.random.default_rng(3)
    ref = g.random((3, 4, 5))
    tst = ref.copy()
    tst[1, 2, 3] = np.nan
    for f in (plots.difference_image, plots.delta_e_image):
        fig = f(ref, tst)
        mask = np.ma.getmaskarray(np.ma.masked_invalid(fig.axes[0].images[0].get_array()))
        assert mask[2, 3] and mask.sum() == 1, f.__name__
        assert "1 of 20 pixels\nNaN or inf" in fig.axes[0].get_xlabel()
    assert "mean 0.00" in plots.delta_e_image(ref, tst).axes[0].get_title()


# -------------------------------------------------------------------------- axes and points


def _labels_within(ax, axis="x") -> list[str]:
    lo, hi = ax.get_xlim() if axis == "x" else ax.get_ylim()
    ax_ = ax.xaxis if axis == "x" else ax.yaxis
    out = []
    for which in ("major", "minor"):
        for t in ax_.get_ticklabels(which=which):
            x = t.get_position()[0 if axis == "x" else 1]
            if t.get_text() and lo <= x <= hi:
                out.append(t.get_text())
    return out


@pytest.mark.parametrize("lo,hi", [(0.03, 0.09), (0.05, 0.5), (0.012, 0.018)])
def test_error_cdf_axis_is_labelled_within_a_decade(lo, hi):
    e = np.random.default_rng(4).uniform(lo, hi, 50)
    fig = _draw(plots.error_cdf({"GenSSS": e}))
    ax = fig.axes[0]
    assert ax.get_xscale() == "log"
    assert len(_labels_within(ax)) >= 2, _labels_within(ax)


def test_error_cdf_wide_span_keeps_decade_labels_only():
    e = np.geomspace(1e-4, 1.0, 50)
    ax = _draw(plots.error_cdf({"GenSSS": e})).axes[0]
    assert not any(t.get_text() for t in ax.xaxis.get_ticklabels(which="minor"))
    assert len(_labels_within(ax)) >= 2


def test_profile_lines_mark_isolated_points():
    p = np.zeros((3, 12))
    p[:, 0] = [1e-2, 2e-2, 3e-2]          # an isolated value (zeros after it)
    p[:, 5] = 1e-3                         # an isolated value between zeros
    p[:, 8:11] = 5e-4                      # a run: a line, no dots
    p[0, 9] = np.inf                       # ... broken by an inf: 8 and 10 stand alone
    fig = plots.profile_lines(p)
    lines = fig.axes[0].lines
    assert [ln.get_color() for ln in lines] == list(CHANNEL_COLOURS)
    for c, ln in enumerate(lines):
        assert ln.get_marker() == "o"
        marked = np.nonzero(ln.get_markevery())[0].tolist()
        assert marked == ([0, 5, 8, 10] if c == 0 else [0, 5]), (c, marked)
    # a 1 x 1 sample: one offset, a dot per channel
    fig = _draw(plots.profile_lines(np.array([[0.5], [0.3], [0.2]])))
    assert [list(ln.get_markevery()) for ln in fig.axes[0].lines] == [[True]] * 3
    assert fig.axes[0].get_yscale() == "log"
    with pytest.raises(ValueError, match=r"profile '' must have shape \(3, D\)"):
        plots.profile_lines(np.ones(5))


def test_profile_lines_legend_shows_plain_lines():
    """The dots of isolated points stay out of the legend: it shows R, G, B as lines."""
    p = np.zeros((3, 6))
    p[:, 0] = 1e-2                         # isolated: drawn as a dot
    p[:, 2:5] = 1e-3                       # a run: a line
    fig = _draw(plots.profile_lines({"a": p, "b": p}, ncols=2))
    assert fig.axes[0].lines[0].get_marker() == "o"        # the dots are still drawn
    handles = fig.axes[0].get_legend().legend_handles
    assert [t.get_text() for t in fig.axes[0].get_legend().get_texts()] == ["R", "G", "B"]
    assert [h.get_marker() for h in handles] == ["None"] * 3
    assert [h.get_linestyle() for h in handles] == ["-"] * 3
    assert [h.get_color() for h in handles] == list(CHANNEL_COLOURS)
    assert fig.axes[1].get_legend() is None                # one legend, on the first panel
    plt.close(fig)


# ------------------------------------------------------------------ NaN and inf in bars, landscape


def test_grouped_bars_nan_and_inf_are_no_bars_and_say_so():
    v = np.array([[1.0, np.nan, 3.0], [4.0, 5.0, np.inf], [2.0, -np.inf, 0.5]])
    fig = _draw(plots.grouped_bars(v, ["x", "y", "z"], ["a", "b", "c"]))
    ax = fig.axes[0]
    heights = np.array([p.get_height() for p in ax.patches]).reshape(3, 3).T
    bad = ~np.isfinite(v)
    np.testing.assert_array_equal(heights[~bad], v[~bad])
    assert np.isnan(heights[bad]).all(), heights              # no bar, not a bar of 0
    texts = [t for t in ax.texts if t.get_text()]
    # each value written once: the finite ones as numbers, the others as what they are
    assert sorted(t.get_text() for t in texts) == sorted(
        ["1", "4", "2", "5", "3", "0.5", "NaN", "inf", "-inf"])
    # the non-finite ones at the axis bottom, over where their bar would stand
    centres = np.array([p.get_x() + p.get_width() / 2 for p in ax.patches]).reshape(3, 3).T
    for word, (i, j) in (("NaN", (0, 1)), ("inf", (1, 2)), ("-inf", (2, 1))):
        t = [t for t in texts if t.get_text() == word]
        assert len(t) == 1, word
        x, y = t[0].xy
        assert x == pytest.approx(centres[i, j]) and y == 0.0, (word, t[0].xy)
        assert t[0].xycoords is ax.get_xaxis_transform()   # x in data, y in axes: 0 = bottom
    # the y limits are the finite values' (an inf does not stretch the axis to nothing)
    lo, hi = ax.get_ylim()
    assert lo == 0 and 5.0 <= hi < 10.0
    plt.close(fig)
    # a log axis where every finite value is positive, limited by those values
    ax = _draw(plots.grouped_bars(v, ["x", "y", "z"], ["a", "b", "c"], logy=True)).axes[0]
    assert ax.get_yscale() == "log"
    lo, hi = ax.get_ylim()
    assert 0.5 / 2 < lo < 0.5 and 5.0 < hi < 50.0
    plt.close(ax.figure)
    # without value labels the NaN is still named (an empty slot would read as 0)
    ax = plots.grouped_bars(np.array([[np.nan, 1.0]]), ["x"], ["a", "b"], annotate=False).axes[0]
    assert [t.get_text() for t in ax.texts if t.get_text()] == ["NaN"]
    plt.close(ax.figure)
    # all of them non-finite: still a figure, with a range
    fig = _draw(plots.grouped_bars(np.full((1, 2), np.nan), ["x"], ["a", "b"], logy=True))
    assert fig.axes[0].get_ylim() == (0.0, 1.0)
    plt.close(fig)


def test_gene_landscape_shows_nan_and_inf_apart_from_values():
    v = np.arange(1.0, 13.0).reshape(3, 4)
    v[0, 1], v[2, 3], v[1, 2] = np.nan, np.inf, -np.inf
    fig = _draw(plots.gene_landscape([0, 1, 2], [0, 1, 2, 3], v, points={"GA": (1, 1)}))
    ax = fig.axes[0]
    mesh = ax.collections[0]
    shown = mesh.get_array()
    mask = np.ma.getmaskarray(shown).reshape(v.shape)
    np.testing.assert_array_equal(mask, ~np.isfinite(v))          # shown as bad, not as 0
    np.testing.assert_array_equal(np.asarray(shown).reshape(v.shape)[~mask], v[~mask])
    # the bad colour is one the colour map lacks
    cm = mesh.get_cmap()
    lut = cm(np.linspace(0, 1, 256))[:, :3]
    assert np.min(np.linalg.norm(lut - np.array(cm.get_bad()[:3]), axis=1)) >= 0.5
    # a log scale over the finite values: their own minimum and maximum
    fin = v[np.isfinite(v)]
    assert isinstance(mesh.norm, LogNorm)
    assert (mesh.norm.vmin, mesh.norm.vmax) == (fin.min(), fin.max())
    # a note counts them, under the x label
    assert ax.get_xlabel().startswith("range (texels)\n")
    assert "3 of 12 grid points\nNaN or inf" in ax.get_xlabel()
    plt.close(fig)
    # finite values only: no note; all non-finite: a note and a drawable colour bar
    ax = plots.gene_landscape([0, 1], [0, 1, 2], np.arange(1.0, 7.0).reshape(2, 3)).axes[0]
    assert ax.get_xlabel() == "range (texels)"
    plt.close(ax.figure)
    fig = _draw(plots.gene_landscape([0, 1], [0, 1], np.full((2, 2), np.nan)))
    assert "all 4 grid points\nNaN or inf" in fig.axes[0].get_xlabel()
    plt.close(fig)
