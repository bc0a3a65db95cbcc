"""The method diagrams (Figs 1, 5, 6) and Fig. 12's albedo comparison, on small inputs."""

import numpy as np
import pytest
from matplotlib.figure import Figure

from gensss import plots


def _stages(K=3, W=6, H=5, k=3, rng=0):
    g = np.random.default_rng(rng)
    N, D = W * H, k * k
    f = g.standard_normal((K, H, W))
    f /= np.linalg.norm(f.reshape(K, -1), axis=1)[:, None, None]
    v = g.standard_normal((K, k, k))
    v /= np.linalg.norm(v.reshape(K, -1), axis=1)[:, None, None]
    s = np.array([5.0, 1.0, 0.5])[:K]
    R = g.random((N, D))
    return {"scale": "smoke", "K": K, "channel": 1, "measured": R, "transformed": R ** 0.5,
            "history": [{"best": np.linspace(2, 1, 7)}] * 3, "f": f, "h": s[:, None, None] * v,
            "s": s, "v": v, "residuals": g.standard_normal((K, N, D)).astype(np.float32),
            "rmse_transformed": np.array([1.0, 0.5, 0.3, 0.2])[:K + 1],
            "rmse": np.array([0.1, 0.05, 0.02])[:K], "reconstruction": R * 0.9,
            "albedo": g.random((3, H, W)), "albedo_after": g.random((K, 3, H, W))}


def test_diagrams_draw_every_stage():
    st = _stages()
    fw = plots.framework(st)
    assert isinstance(fw, Figure)
    # R', GA, R'', K f's, K h's, reconstruction, error (+ its colour bar), two albedos
    assert len(fw.axes) == 3 + 2 * st["K"] + 4 + 1
    titles = [a.get_title() for a in fw.axes]
    assert "$f_{3}(x_i)$" in titles and "$h_{1}(d)$" in titles
    r1 = plots.rank1_step(st)
    assert len(r1.axes) == 6
    assert any("$s_1$ = 5" in a.get_xlabel() for a in r1.axes)
    ch = plots.error_chain(st)
    assert len(ch.axes) == 3 * st["K"] + 1
    line = ch.axes[-1].lines[0]
    np.testing.assert_array_equal(line.get_ydata(), st["rmse_transformed"])
    assert len(plots.error_chain(st, n_terms=2).axes) == 7
    for f in (fw, r1, ch):
        assert f._repr_png_()[0][:4] == b"\x89PNG"


def test_signed_panels_say_their_scale():
    """Each f_j and h_j panel has its own colour scale and no colour bar: the ±maximum its
    colours span is written under it (in Figs 1, 5, 6 nothing gave a panel's magnitude)."""
    st = _stages()
    fw = plots.framework(st)
    by_title = {a.get_title(): a for a in fw.axes}
    for j in range(st["K"]):
        for name, arr in (("f", st["f"][j]), ("h", st["h"][j])):
            ax = by_title[f"${name}_{{{j + 1}}}(" + ("x_i" if name == "f" else "d") + ")$"]
            m = ax.images[0].norm.vmax
            assert ax.get_xlabel() == f"±{m:.2g}" and m == pytest.approx(np.abs(arr).max())
    r1 = plots.rank1_step(st)
    assert any(a.get_xlabel().startswith("$s_1$ = 5; ±") for a in r1.axes)
    ch = plots.error_chain(st)
    assert sum(a.get_xlabel().startswith("±") for a in ch.axes) == st["K"]          # f_j
    assert sum(a.get_xlabel().startswith("$s_") and "; ±" in a.get_xlabel()
               for a in ch.axes) == st["K"]                                            # h_j


def test_diagrams_reject_other_dicts():
    with pytest.raises(ValueError, match="missing"):
        plots.framework({"K": 1})
    with pytest.raises(ValueError, match="n_terms"):
        plots.error_chain(_stages(), n_terms=0)


def test_albedo_comparison():
    g = np.random.default_rng(1)
    ref = g.random((3, 4, 5)) * 0.5
    p = {"material": "jade", "albedo": ref,
         "models": {"GenSSS K = 10": ref + 0.01, "SubEdit": ref - 0.2},
         "rmse": {"GenSSS K = 10": 0.01, "SubEdit": 0.2},
         "psnr": {"GenSSS K = 10": 40.0, "SubEdit": 8.0}}
    fig = plots.albedo_comparison([p, p], scale="smoke")
    # baseline first: data, SubEdit, its difference, GenSSS, its difference
    assert fig.axes[1].get_title() == "SubEdit" and fig.axes[3].get_title() == "GenSSS K = 10"
    np.testing.assert_allclose(fig.axes[2].images[0].get_array(), 1.0)       # 10 · 0.2, clipped
    np.testing.assert_allclose(fig.axes[4].images[0].get_array(), 0.1, rtol=1e-9)
    assert "PSNR 8.00" in fig.axes[2].get_xlabel()
    assert fig.axes[4].images[0].get_cmap().name == "jet"
    # One size for the column titles ("data" was larger than the models' titles)
    assert len({a.title.get_fontsize() for a in fig.axes[:5]}) == 1
    with pytest.raises(ValueError, match="no panels"):
        plots.albedo_comparison([])


def test_f_maps_are_scaled_by_the_interior_texels():
    """The later f_j are largest on the sample's edge texels (their kernel leaves the
    sample): on the scale of the whole map their interior looked blank (Figs 1.5 and 1.7).
    With the kernel known, an f_j image is scaled by the texels at least k // 2 from every
    edge, and the edge saturates; without it, by the whole map as before."""
    st = _stages(W=9, H=8, k=3)
    st["f"][1] = 0.01
    st["f"][1][0, :] = 1.0                                  # an edge row 100x the interior
    for with_kernel, want in ((True, 0.01), (False, 1.0)):
        s = dict(st, kernel=3) if with_kernel else st
        for fig in (plots.framework(s), plots.error_chain(s)):
            f2 = [a for a in fig.axes if a.images and a.images[0].get_array().shape == (8, 9)
                  and np.allclose(a.images[0].get_array()[3, 3], 0.01)]
            assert f2 and all(a.images[0].norm.vmax == pytest.approx(want) for a in f2)


def test_error_chain_rmse_axis_labels_between_decades():
    """Fig 1.7's original-domain RMSE lay wholly between two decades, with no label beside
    it; the 2s and 5s are labelled now."""
    st = _stages()
    fig = plots.error_chain(st)
    fig.canvas.draw()
    ax = fig.axes[-1]
    lo, hi = float(np.min(st["rmse"])), float(np.max(st["rmse"]))   # 0.02 .. 0.1
    shown = [float(t.get_text()) for t in ax.yaxis.get_ticklabels(minor=True)
             if t.get_text() and lo <= float(t.get_text()) < hi]
    assert shown, "no labelled tick beside the original-domain curve"


def test_framework_arrows_end_clear_of_text():
    """Fig 1.5's arrow from R'' ran from its "d" label onto f_j's title, and the one into the
    reconstruction ended on its title: every arrow's head now lies outside every text."""
    from matplotlib.patches import ConnectionPatch

    fig = plots.framework(_stages(), scale=False)
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    texts = [t for ax in fig.axes for t in (ax.title, ax.xaxis.label, ax.yaxis.label, *ax.texts)
             if t.get_text()]
    # each arrow's head: the last vertices of its path (the closing one is a code, not a
    # point), in pixels
    heads = [p.get_transform().transform(p.get_path().vertices[-6:-1])
             for p in fig.artists if isinstance(p, ConnectionPatch)]
    assert len(heads) >= 4
    for head in heads:
        for t in texts:
            box = t.get_window_extent(r)
            assert not any(box.contains(x, y) for x, y in head), \
                f"an arrow ends on {t.get_text()!r}"
