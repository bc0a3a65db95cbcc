import numpy as np
import pytest

import gensss as gs
from gensss.baselines.svd import SVDModel, fit_svd, svd_bytes
from gensss.model import load_model

from .conftest import H, W, diffuse, rel_max

# LAPACK's SVD is backward stable: an exactly rank-K matrix comes back to a few ulps of its
# largest entry times a modest condition factor; 1e-12 leaves room for both.
EXACT = 1e-12


def planted(K: int, k: int = 5, seed: int = 0) -> gs.ScatteringData:
    g = np.random.default_rng(seed)
    v = np.einsum("ckn,ckd->cnd", g.random((3, K, W * H)), g.random((3, K, k * k)))
    return gs.ScatteringData(v, width=W, height=H, kernel=k)


@pytest.mark.parametrize("K", [1, 2, 3])
def test_recovers_exact_rank_K(K):
    d = planted(K)
    m = fit_svd(d, K=K)
    assert rel_max(m.reconstruct(), d.values) < EXACT
    assert m.fit_seconds > 0


def test_storage_hand_count():
    # K * 3 * (N + D) doubles: 3 * 3 * (120 + 25) * 8
    assert svd_bytes(W, H, 5, 3) == 10440
    assert fit_svd(planted(3), K=3).storage_bytes() == 10440


def test_rows_subset_and_round_trip(tmp_path, data):
    m = fit_svd(data, K=4)
    full = m.reconstruct()
    np.testing.assert_array_equal(m.reconstruct(rows=[3, 7]), full[:, [3, 7]])
    p = m.save(tmp_path / "svd")
    m2 = load_model(p)
    assert isinstance(m2, SVDModel) and m2.K == 4 and m2.name == data.name
    np.testing.assert_array_equal(m2.reconstruct(), full)
    assert m2.storage_bytes() == m.storage_bytes()


def test_kernel_one():
    d = diffuse(kernel=1)
    m = fit_svd(d, K=1)
    assert rel_max(m.reconstruct(), d.values) < EXACT


@pytest.mark.parametrize("K, err, match", [
    (0, ValueError, "K must be >= 1"),
    (26, ValueError, "K = 26 is too large"),
    (2.5, TypeError, "K must be an integer"),
])
def test_bad_K(K, err, match):
    with pytest.raises(err, match=match):
        fit_svd(planted(2), K=K)


def test_rejects_array():
    with pytest.raises(TypeError, match="data must be a gensss.ScatteringData"):
        fit_svd(np.zeros((3, 4, 9)), K=1)


def test_memory_mapped_data(tmp_path, data):
    # load_data maps read-only; the baselines must read it without torch's
    # non-writable-array warning (an error under this suite's warning filter)
    d = gs.load_data(data.save(tmp_path / "d"))
    assert not np.asarray(d.values).flags.writeable
    m = fit_svd(d, K=2)
    np.testing.assert_allclose(m.reconstruct(), fit_svd(data, K=2).reconstruct(),
                               rtol=0, atol=1e-14)


def test_float32_data_are_factorized_as_gensss_rounds_them():
    """Plain SVD runs GenSSS's own rounds at GenSSS's precision: float32 data in float32 at
    tolerance 1e-6 (in float64 at 1e-12 it took 2.2x as long for the same RMSE to 7 digits,
    so the fit times of chapter 11 did not compare), float64 data in float64."""
    from gensss.factor import rank1_terms

    d = planted(3)
    d32 = gs.ScatteringData(d.values.astype(np.float32), width=W, height=H, kernel=5)
    for data in (d, d32):
        m = fit_svd(data, K=2)
        for c in range(3):
            F, H_ = rank1_terms(np.asarray(data.values[c]), 2)
            np.testing.assert_array_equal(m.F[c], np.asarray(F, dtype=np.float64))
            np.testing.assert_array_equal(m.H[c], np.asarray(H_, dtype=np.float64))
    # (float32 rounds: the rank-3 data fitted at K = 3 to float32's precision, not 1e-12)
    assert rel_max(fit_svd(d32, K=3).reconstruct(), d32.values) < 1e-5
