"""Every baseline on awkward data: finite output, no negatives (plain SVD excepted, as
documented), results that scale with the data, and clear errors for bad input."""

import numpy as np
import pytest

import gensss as gs
from gensss import baselines

from .conftest import H, W, diffuse

PARAMS = {"svd": {"K": 2}, "tucker": {"rank": 3, "degree": 3},
          "nmf": {"rank": 2, "n_clusters": 3, "rng": 0}, "subedit": {"n_samples": 12},
          "homogeneous": {}, "blend": {"n_bases": 4, "subset": 2, "rng": 0}}
METHODS = list(PARAMS)


# k = 1 (D = 1): ranks are at most min(N, D) = 1 and a per-texel polynomial over one offset
# can only be a constant (PD = 0).
K1 = {"svd": {"K": 1}, "tucker": {"rank": 1, "degree": 0},
      "nmf": {"rank": 1, "n_clusters": 3, "rng": 0}}


def _fit(method, d):
    p = K1.get(method, PARAMS[method]) if d.kernel == 1 else PARAMS[method]
    return baselines.fit(method, d, **p)


def _check(method, d):
    rec = _fit(method, d).reconstruct()
    assert rec.shape == d.shape and np.isfinite(rec).all()
    if method != "svd":              # plain SVD is unconstrained (documented in SVDModel)
        assert rec.min() >= 0
    return rec


def _zero_rows_cols():
    d = diffuse()
    v = d.values.copy()
    v[:, 10:30] = 0          # texels with no response at all
    v[:, :, 3] = 0           # an offset column that is 0 everywhere
    return gs.ScatteringData(v, width=W, height=H, kernel=7)


def _rank1():
    g = np.random.default_rng(3)
    v = g.uniform(0.1, 1, (3, W * H, 1)) * np.exp(-gs.data.radius(7))[None, None]
    return gs.ScatteringData(v, width=W, height=H, kernel=7)


CASES = {
    "peak_1e6": lambda: diffuse(peak=1e6),
    "zero_rows_cols": _zero_rows_cols,
    "exact_rank1": _rank1,
    "vein": lambda: diffuse(vein=True),
    "k1": lambda: diffuse(kernel=1),
}


@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("method", METHODS)
def test_hard_case(method, case):
    d = CASES[case]()
    rec = _check(method, d)
    err = np.abs(rec - d.values).max() / d.values.max()
    if (case == "exact_rank1" and method == "svd") or (
            case == "k1" and method in ("svd", "nmf", "subedit", "blend")):
        # in the model class with no redundant terms: round-off (R = P(0)^2 for SubEdit,
        # R = e^a for profile blending)
        assert err < 1e-9
    if case == "exact_rank1" and method == "nmf":
        # rank 2 on rank-1 data: the redundant term makes HALS converge sublinearly and the
        # default stop (1e-7 relative decrease per sweep) ends it at ~4e-4
        assert err < 2e-3


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("s", [1e-30, 1e30])
def test_results_scale_with_data(method, s):
    d = diffuse()
    ref = _fit(method, d).reconstruct()
    big = _fit(method, gs.ScatteringData(d.values * s, width=W, height=H, kernel=7))
    rec = big.reconstruct() / s
    assert np.isfinite(rec).all()
    # every method normalizes by the data maximum (or is linear), so the scaled fit is the
    # same computation up to round-off in the scale; 1e-6 allows iterative solvers' stops
    assert np.abs(rec - ref).max() <= 1e-6 * ref.max()


@pytest.mark.parametrize("method", METHODS)
def test_rejects_ndarray(method):
    with pytest.raises(TypeError, match="data must be a gensss.ScatteringData"):
        baselines.fit(method, np.ones((3, W * H, 49)), **PARAMS[method])


def test_unknown_method():
    with pytest.raises(ValueError, match="unknown method 'pca'"):
        baselines.fit("pca", diffuse())


def test_all_kinds_registered():
    from gensss.model import REGISTRY
    assert {"svd", "tucker", "nmf", "subedit", "homogeneous", "blend"} <= set(REGISTRY)


@pytest.mark.parametrize("method", ["nmf", "blend", "tucker"])
def test_a_default_fit_is_reproducible(method):
    """Unseeded by default before (rng=None): two NMF fits of the same data differed, 1.37e-3
    to 1.48e-3 RMSE on this sample (k-means and the NMF's start); now rng=0 as in gs.fit, the
    same model every time on the CPU, and rng=None still draws afresh."""
    from gensss_testing import make_data

    d = make_data(12, 10, 7, rng=5)
    a, b = (baselines.fit(method, d).reconstruct() for _ in range(2))
    np.testing.assert_array_equal(a, b)
    if method == "nmf":
        runs = {gs.metrics.model_rmse(baselines.fit(method, d, rng=None), d) for _ in range(3)}
        assert len(runs) > 1, runs


def test_blend_of_float32_data_near_float32s_top():
    """Profile blending's per-texel sums ran in float32 for float32 data and overflowed at
    2.5e38 (k-means then failed: "Input X contains NaN"); the same relative error as at 1
    now, to float32's precision (1e-4)."""
    from gensss_testing import make_data

    d = make_data(6, 5, 5, rng=2)
    one = gs.ScatteringData((d.values / d.values.max()).astype(np.float32), width=6,
                            height=5, kernel=5)
    top = gs.ScatteringData((d.values / d.values.max() * 2.5e38).astype(np.float32),
                            width=6, height=5, kernel=5)
    e1 = gs.metrics.model_rmse(baselines.fit("blend", one, n_bases=3, subset=2), one)
    et = gs.metrics.model_rmse(baselines.fit("blend", top, n_bases=3, subset=2), top)
    assert et / 2.5e38 == pytest.approx(e1, rel=1e-4)
