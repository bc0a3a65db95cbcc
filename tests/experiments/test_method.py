"""Chapter 1's experiments at smoke scale: the fit, the K sweep and the stages of the
paper's Figs 1, 5 and 6 (:func:`gensss.experiments.method.stages`)."""

import numpy as np
import pytest

from gensss.experiments import method
from gensss.metrics import model_rmse

SC = "smoke"


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory):
    with pytest.MonkeyPatch.context() as mp:
        d = tmp_path_factory.mktemp("results")
        mp.setenv("GENSSS_RESULT_CACHE", str(d))
        yield d


@pytest.fixture(scope="module")
def st(cache_dir):
    return method.stages(SC, K=5)


def test_run_method_and_stages_share_one_cached_fit(cache_dir, st):
    r = method.run_method(SC)
    assert r["scale"] == SC and r["model"].K == method.settings("method", SC)["kmax"]
    np.testing.assert_array_equal(r["model"].F[:, :5], st["model"].F)
    assert len(list(cache_dir.rglob("*.npz"))) == 1, "one fit for the whole chapter"
    sw = r["k_sweep"]
    assert list(sw["K"]) == list(range(1, r["model"].K + 1))
    # the channel shown is the one the transformation changes most beyond the normalization
    # (G had come out as the identity, its two panels alike)
    d, m, c = r["data"], r["model"], r["channel"]
    assert c == int(np.argmax(r["change"]))
    assert r["change"][c] == pytest.approx(float(np.abs(r["transformed"] - np.asarray(
        d.values[c]) / m.scale[c]).max()), rel=1e-12)
    assert np.all(np.diff(sw["storage_bytes"]) > 0)


def test_stage_shapes(st):
    d, K = st["data"], st["K"]
    N, D, W, H, k = d.n_texels, d.n_offsets, d.width, d.height, d.kernel
    assert (st["width"], st["height"], st["kernel"]) == (W, H, k) and K == 5
    assert st["measured"].shape == st["transformed"].shape == (N, D)
    # the transformation as the book typesets it (chapter 1 wrote the ASCII "R^^a")
    assert st["formula"] == st["model"].transform.formula and "\\alpha" in st["formula"]
    assert st["f"].shape == (K, H, W) and st["h"].shape == st["v"].shape == (K, k, k)
    assert st["residuals"].shape == (K, N, D) and st["rmse"].shape == (K,)
    assert st["rmse_transformed"].shape == (K + 1,)
    assert st["albedo"].shape == (3, H, W) and st["albedo_after"].shape == (K, 3, H, W)
    np.testing.assert_array_equal(st["measured"], d.values[st["channel"]])
    assert st["history"] and len(st["history"][0]["best"]) > 0


def test_terms_are_the_models_and_reconstruct_it(st):
    """f_j is a unit vector, h_j = s_j v_j, and the reconstruction and albedos from the terms
    equal the model's ``reconstruct`` (float64 sums in another order: 1e-12 relative)."""
    m, c, K = st["model"], st["channel"], st["K"]
    np.testing.assert_allclose(np.linalg.norm(st["f"].reshape(K, -1), axis=1), 1.0, rtol=1e-12)
    np.testing.assert_allclose(st["h"], st["s"][:, None, None] * st["v"], rtol=1e-12,
                               atol=1e-15)
    np.testing.assert_array_equal(st["f"].reshape(K, -1), m.F[c])
    full = m.reconstruct()
    scale = float(np.abs(full).max())
    np.testing.assert_allclose(st["reconstruction"], full[c], rtol=0, atol=1e-12 * scale)
    alb = full.sum(axis=2).reshape(3, st["height"], st["width"])
    np.testing.assert_allclose(st["albedo_after"][-1], alb, rtol=0, atol=1e-12 * alb.max())
    np.testing.assert_allclose(st["albedo"], st["data"].albedo(), rtol=1e-12)


def test_residual_chain(st):
    """e_j = R'' − Σ_{l<=j} f_l h_l (stored as float32: 1e-6 of R''s maximum), and each
    round removes s_j² from the squared norm: ||e_j||² = ||e_{j-1}||² − s_j² (the rounds are
    converged to a relative Ritz residual of 1e-12, so 1e-8 relative holds)."""
    K, N, D = st["K"], st["data"].n_texels, st["data"].n_offsets
    T = st["transformed"].copy()
    for j in range(K):
        T -= np.outer(st["f"][j].ravel(), st["h"][j].ravel())
        np.testing.assert_allclose(st["residuals"][j], T, rtol=0,
                                   atol=1e-6 * np.abs(st["transformed"]).max())
    rt = st["rmse_transformed"]
    assert rt[0] == pytest.approx(np.sqrt(np.mean(st["transformed"] ** 2)), rel=1e-12)
    assert np.all(np.diff(rt) <= 0)
    pred = np.sqrt(np.maximum(rt[0] ** 2 - np.cumsum(st["s"] ** 2) / (N * D), 0))
    np.testing.assert_allclose(rt[1:], pred, rtol=1e-8)


def test_rmse_after_each_term_is_the_models(st):
    """The RMSE after term j is the model's at K = j (1e-10 relative: the same sums in
    another order), and on this material it never grows (not guaranteed in the original
    domain, where T^-1 is non-linear: this checks the chapter's fit)."""
    for j in range(st["K"]):
        assert st["rmse"][j] == pytest.approx(model_rmse(st["model"].truncate(j + 1),
                                                         st["data"]), rel=1e-10)
    assert np.all(np.diff(st["rmse"]) <= 0)


def test_stages_reject_bad_arguments(cache_dir):
    with pytest.raises(ValueError, match="K: the chapter's fit has 1..20 terms"):
        method.stages(SC, K=0)
    with pytest.raises(ValueError, match="channel must be 0, 1 or 2"):
        method.stages(SC, channel=3)


# ------------------------------------------------------------------------- one's own data


@pytest.fixture(scope="module")
def own():
    """A tiny random data set of one's own (not the chapter's material), 6 x 5, k = 3."""
    from gensss_testing import make_data

    return make_data(6, 5, 3, rng=7, name="own")


def test_stages_of_ones_own_data(cache_dir, own, monkeypatch):
    """stages(data=...) fits and shows those data, not the chapter's material, writes
    nothing to the result cache (the chapter's key is never looked up) and carries no
    scale, so the diagrams have no badge even where GENSSS_SCALE is set."""
    from gensss import plots

    before = sorted(cache_dir.rglob("*"))
    st = method.stages(K=3, data=own)
    assert sorted(cache_dir.rglob("*")) == before
    assert st["scale"] is None and st["data"] is own and st["K"] == 3
    assert st["f"].shape == (3, own.height, own.width) and st["h"].shape == (3, 3, 3)
    np.testing.assert_array_equal(st["measured"], own.values[1])
    np.testing.assert_allclose(st["albedo"], own.albedo(), rtol=1e-12)
    # the terms reconstruct the model (float64 sums in another order: 1e-12 relative)
    full = st["model"].reconstruct()
    np.testing.assert_allclose(st["reconstruction"], full[1], rtol=0,
                               atol=1e-12 * np.abs(full).max())
    assert st["rmse"][-1] == pytest.approx(model_rmse(st["model"], own), rel=1e-10)
    # a fit made before is shown as it is: its K-term truncation
    again = method.stages(K=2, data=own, model=st["model"])
    np.testing.assert_array_equal(again["model"].F, st["model"].F[:, :2])
    monkeypatch.setenv("GENSSS_SCALE", "smoke")
    for f in (plots.framework, plots.rank1_step, plots.error_chain):
        fig = f(st)
        assert not [t for t in fig.texts if t.get_gid() == "gensss-scale"], f.__name__
    assert [t.get_text() for t in plots.framework(st, scale="paper").texts
            if t.get_gid() == "gensss-scale"] == ["scale: paper"]


def test_stages_of_ones_own_data_reject_bad_arguments(own):
    from gensss_testing import make_data

    with pytest.raises(TypeError, match="data must be a gensss.ScatteringData, got ndarray"):
        method.stages(data=np.asarray(own.values))
    with pytest.raises(ValueError, match="scale='smoke' with data="):
        method.stages("smoke", data=own)
    with pytest.raises(ValueError, match="model: pass the data it was fitted to as data="):
        method.stages(SC, model=object())
    with pytest.raises(TypeError, match="model must be a gensss GenSSSModel, got str"):
        method.stages(data=own, model="fit.npz")
    small = make_data(4, 4, 3)
    from gensss.fit import fit

    m = fit(small, K=2, rng=0)
    with pytest.raises(ValueError, match="model: fitted to 4 x 4 texels, kernel 3, not to "
                                         "data of 6 x 5"):
        method.stages(data=own, model=m)
    with pytest.raises(ValueError, match=r"K: the model has 1..2 terms; got K=3"):
        method.stages(data=small, model=m, K=3)
