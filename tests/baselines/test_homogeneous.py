import numpy as np
import pytest

import gensss as gs
from gensss.baselines.homogeneous import (
    HomogeneousModel,
    fit_homogeneous,
    homogeneous_profile,
    homogeneous_report,
)
from gensss.model import load_model
from gensss.storage import homogeneous_bytes

from .conftest import H, W, rel_max


def homogeneous_sample(k: int = 7) -> gs.ScatteringData:
    """A truly homogeneous finite sample: every texel g(d), 0 where x_o leaves the sample."""
    g = np.stack([np.exp(-gs.data.radius(k) / s) for s in (1.0, 1.5, 2.0)]) * 0.1
    ok = gs.data.exit_inside(W, H, k)
    return gs.ScatteringData(g[:, None, :] * ok[None], width=W, height=H, kernel=k), g


@pytest.mark.parametrize("k, kb", [(35, 29), (39, 36)])
def test_storage_29_and_36_KB(k, kb):
    m = HomogeneousModel(np.ones((3, k * k)), width=4, height=4, kernel=k)
    assert m.storage_bytes() == homogeneous_bytes(k) == 3 * k * k * 8
    assert round(m.storage_bytes() / 1024) == kb


def test_recovers_homogeneous_sample_and_rank1_is_exact():
    d, g = homogeneous_sample()
    m = fit_homogeneous(d)
    # the mean over the N_d valid rows of identical values: round-off only
    assert rel_max(m.g, g) < 1e-14
    rep = homogeneous_report(d, m)
    # G' = 1 g^T has rank 1: its rank-1 SVD reproduces it to round-off (the paper's RMSE = 0)
    assert rep["rmse_rank1"] < 1e-13 * g.max()
    assert rep["h1_vs_g"] < 1e-12
    assert rep["rmse_vs_data_inside"] < 1e-14 * g.max()
    assert rep["rmse_vs_data"] > 0        # the edge zeros are not homogeneous


def test_include_outside_is_biased_low():
    d, g = homogeneous_sample()
    lit = homogeneous_profile(d, include_outside=True)
    assert np.all(lit <= g * (1 + 1e-12))
    assert np.isclose(lit[:, 24], g[:, 24]).all()        # d = 0 is valid for every texel
    assert (lit[:, 0] < 0.7 * g[:, 0]).all()              # corner offset: (1-3/12)(1-3/10)


def test_heterogeneous_error_reported_and_round_trip(tmp_path, data):
    m = fit_homogeneous(data)
    rep = homogeneous_report(data, m)
    assert rep["rmse_rank1"] < 1e-13 * data.values.max()
    assert 0 < rep["relative_rmse_vs_data"] < 10 and np.isfinite(list(rep.values())).all()
    m2 = load_model(m.save(tmp_path / "hom"))
    assert isinstance(m2, HomogeneousModel)
    np.testing.assert_array_equal(m2.reconstruct(rows=[1, 2]), m.reconstruct(rows=[1, 2]))
    assert m.reconstruct().shape == data.shape


def test_rejects_array():
    with pytest.raises(TypeError, match="homogeneous_profile: data must be"):
        homogeneous_profile(np.zeros((3, 4, 9)))


def test_profile_is_mean_over_valid_rows(data):
    # g(d) = Σ_{x_i: x_i + d inside} R'(x_i, d) / N_d, against the mask computed directly
    # (the fit uses the closed-form N_d = (W − |dx|)(H − |dy|) and sums in row blocks).
    import numpy as np

    from gensss.baselines.homogeneous import homogeneous_profile
    from gensss.data import exit_inside
    ok = exit_inside(data.width, data.height, data.kernel)
    ref = (data.values * ok).sum(axis=1) / ok.sum(axis=0)
    np.testing.assert_allclose(homogeneous_profile(data), ref, rtol=1e-13, atol=0)
    np.testing.assert_allclose(homogeneous_profile(data, include_outside=True),
                               data.values.mean(axis=1), rtol=1e-13, atol=0)
