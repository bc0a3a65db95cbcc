import numpy as np
import pytest

import gensss as gs
from gensss.baselines.tucker import TuckerModel, fit_tucker, tucker_bytes
from gensss.model import load_model

from .conftest import H, W, rel_max

# The planted intensity has exact multilinear rank, so HOOI from the SVD initialization is
# exact up to round-off, and the colour polynomial is exact (degree 2 <= PD); the per-texel
# Legendre least squares on D = 49 points costs a few digits: 1e-9.
EXACT = 1e-9


def planted(k: int = 7, seed: int = 0) -> gs.ScatteringData:
    g = np.random.default_rng(seed)
    n = W * H
    A, B, C = g.random((n, 3)), g.random((k, 2)), g.random((k, 2))
    I = np.einsum("pqr,np,jq,lr->njl", g.random((3, 2, 2)), A, B, C).reshape(n, -1)
    m = I.max(axis=1, keepdims=True)
    alpha = np.array([0.5, -0.3, -0.2])[:, None, None]     # sums to 0: the mean stays I
    v = I[None] + alpha * (I[None] ** 2 / m[None] - I[None])
    return gs.ScatteringData(v, width=W, height=H, kernel=k)


def test_recovers_planted():
    d = planted()
    m = fit_tucker(d, rank=3, degree=2)
    assert rel_max(m.reconstruct(), d.values) < EXACT
    assert m.info["intensity_rmse"] < EXACT * d.values.max()


def test_storage_hand_count():
    # T=3, PD=2, N=120, k=5: core 27 + 3*120 + (3+3)*5 + 3*3*120 = 1497 doubles
    assert tucker_bytes(W, H, 5, 3, 2) == 1497 * 8
    # T=7 > k=5: ranks (7, 5, 5): 175 + 7*120 + 10*5 + 3*8*120
    assert tucker_bytes(W, H, 5, 7, 7) == (175 + 840 + 50 + 2880) * 8


def test_storage_of_fitted_model(data):
    m = fit_tucker(data, rank=4, degree=3)
    assert m.storage_bytes() == tucker_bytes(W, H, 7, 4, 3)


def test_paper_parameters_near_equal_storage():
    # Fig. 7: T=20/PD=7 and T=30/PD=4 sit near SVD K=15 (chessboard 4x4, 277x277, k=39).
    svd15 = 15 * 3 * (277 * 277 + 39 ** 2) * 8
    for T, PD in ((20, 7), (30, 4)):
        assert abs(tucker_bytes(277, 277, 39, T, PD) / svd15 - 1) < 0.05


def test_non_negative_and_round_trip(tmp_path, data):
    m = fit_tucker(data, rank=5, degree=4)
    rec = m.reconstruct()
    assert rec.min() >= 0 and np.isfinite(rec).all()
    m2 = load_model(m.save(tmp_path / "t.npz"))
    assert isinstance(m2, TuckerModel) and (m2.rank, m2.degree) == (5, 4)
    np.testing.assert_allclose(m2.reconstruct(), rec, rtol=0, atol=1e-15)
    np.testing.assert_allclose(m.reconstruct(rows=np.array([5, 1])), rec[:, [5, 1]],
                               rtol=0, atol=1e-15)


def test_sum_intensity_same_model_class():
    d = planted()
    m = fit_tucker(d, rank=3, degree=2, intensity="sum")
    assert rel_max(m.reconstruct(), d.values) < EXACT


@pytest.mark.parametrize("kw, err, match", [
    ({"rank": 0}, ValueError, "rank must be >= 1"),
    ({"rank": 50}, ValueError, "rank = 50 is too large"),
    ({"rank": 2, "degree": -1}, ValueError, "degree must be >= 0"),
    ({"rank": 2, "intensity": "max"}, ValueError, "intensity must be"),
    ({"rank": "2"}, TypeError, "rank must be an integer"),
])
def test_bad_parameters(kw, err, match, data):
    with pytest.raises(err, match=match):
        fit_tucker(data, **kw)


def test_pytorch_backend_same_model():
    d = planted()
    a = fit_tucker(d, rank=3, degree=2).reconstruct()
    b = fit_tucker(d, rank=3, degree=2, backend="pytorch").reconstruct()
    assert rel_max(b, a) < EXACT


@pytest.mark.parametrize("rank", [3, 6])
def test_native_hooi_same_model_as_tensorly(rank, data):
    # Both run HOOI from the HOSVD start to the same stop rule (tol 1e-10 on the relative
    # error): the intensity errors agree to ~1e-9 relative; 1e-6 separates a converged
    # HOOI from one stuck a rank away (differences of several % here).
    a = fit_tucker(data, rank=rank, degree=2, tol=1e-10, n_iter_max=500)
    b = fit_tucker(data, rank=rank, degree=2, tol=1e-10, n_iter_max=500, backend="numpy")
    ea, eb = a.info["intensity_rmse"], b.info["intensity_rmse"]
    assert abs(ea - eb) <= 1e-6 * eb
    assert a.info["hooi_iterations"] >= 1
    assert rel_max(a.intensity(), b.intensity()) < 1e-4


def test_intensity_rmse_at_every_scale_of_float64(data):
    # Squared in the data's units, the intensity error overflowed at 1e300 (inf, with a
    # RuntimeWarning); it is summed in units of the data's maximum now. The fit is the same
    # up to round-off at each scale (HOOI on data / max): 1e-9 relative.
    ref = fit_tucker(data, rank=3, degree=2).info["intensity_rmse"]
    for c in (1e-300, 1e300):
        big = gs.ScatteringData(np.asarray(data.values) * c, width=data.width,
                                height=data.height, kernel=data.kernel)
        assert fit_tucker(big, rank=3, degree=2).info["intensity_rmse"] == pytest.approx(
            ref * c, rel=1e-9)
