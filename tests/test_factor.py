import numpy as np
import pytest
import torch

from gensss.factor import STALL_AFTER, STALL_WINDOW, rank1_batched, rank1_terms


def _decaying(n=120, d=49, rng=0):
    g = np.random.default_rng(rng)
    U, _ = np.linalg.qr(g.standard_normal((n, d)))
    V, _ = np.linalg.qr(g.standard_normal((d, d)))
    s = 0.5 ** np.arange(d)
    return (U * s) @ V.T


def test_equals_truncated_svd():
    A = _decaying()
    U, s, Vt = np.linalg.svd(A, full_matrices=False)
    for K in (1, 3, 8):
        F, H = rank1_terms(A, K)
        Ak = (U[:, :K] * s[:K]) @ Vt[:K]
        # float64: the K rounds equal the truncated SVD to round-off (1e-12 of s_1 = 1)
        np.testing.assert_allclose(F.T @ H, Ak, atol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(H, axis=1), s[:K], rtol=1e-10)
        np.testing.assert_allclose(np.linalg.norm(F, axis=1), 1.0, rtol=1e-12)


def test_sign_convention_fixed():
    A = np.abs(_decaying())
    F, H = rank1_terms(A, 4)
    F2, H2 = rank1_terms(-A, 4)
    for h in H:
        assert h[np.argmax(np.abs(h))] > 0
    # the same H for A and -A (the sign goes into F)
    np.testing.assert_allclose(H2, H, atol=1e-12)
    np.testing.assert_allclose(F2, -F, atol=1e-12)


def test_exact_rank1_recovered():
    g = np.random.default_rng(1)
    A = np.outer(g.random(300), g.random(81))
    F, H = rank1_terms(A, 1)
    assert np.abs(F.T @ H - A).max() / A.max() < 1e-12


def test_K_above_rank_gives_zero_terms():
    g = np.random.default_rng(2)
    A = g.random((50, 2)) @ g.random((2, 25))
    F, H = rank1_terms(A, 6)
    assert np.isfinite(F).all() and np.isfinite(H).all()
    assert np.all(F[2:] == 0) and np.all(H[2:] == 0)
    np.testing.assert_allclose(F.T @ H, A, atol=1e-13)


def test_float32_accumulates_well():
    A = _decaying(2000, 81).astype(np.float32)
    F, H = rank1_terms(A, 5)
    assert F.dtype == np.float32
    A64 = A.astype(np.float64)
    U, s, Vt = np.linalg.svd(A64, full_matrices=False)
    ref = (U[:, :5] * s[:5]) @ Vt[:5]
    # float32 storage: agreement to ~1e-6 of s_1
    np.testing.assert_allclose(F.T.astype(np.float64) @ H, ref, atol=2e-6)


def test_zero_and_scaled_data():
    F, H = rank1_terms(np.zeros((10, 9)), 3)
    assert np.all(F == 0) and np.all(H == 0)
    A = np.abs(_decaying())
    F1, H1 = rank1_terms(A, 3)
    for c in (1e-30, 1e30):
        Fc, Hc = rank1_terms(A * c, 3)
        np.testing.assert_allclose(Hc / c, H1, rtol=1e-9, atol=1e-12 * np.abs(H1).max())


@pytest.mark.parametrize("e", [-130, -60, 60, 120])
def test_float32_far_from_one_is_factorized_as_at_one(e):
    # float32's squares leave its normal range for |A| beyond ~2^+-63: at 2^120 the Gram
    # matrix overflowed (eigh raised), at 2^-130 (subnormal values) the rounds returned a
    # relative RMSE of 0.88. Scaled by an exact power of two inside, the terms are those of
    # the unit-scale data times 2^e: the same tolerance as at scale 1 (2e-6 of s_1 = 1).
    A = (_decaying(400, 49) * 2.0 ** e).astype(np.float32)
    F, H = rank1_terms(A, 5)
    assert F.dtype == np.float32 and np.isfinite(F).all() and np.isfinite(H).all()
    A64 = A.astype(np.float64) * 2.0 ** -e
    U, s, Vt = np.linalg.svd(A64, full_matrices=False)
    ref = (U[:, :5] * s[:5]) @ Vt[:5]
    np.testing.assert_allclose(F.T.astype(np.float64) @ (H.astype(np.float64) * 2.0 ** -e),
                               ref, atol=2e-6)


def test_torch_in_torch_out_and_device():
    A = torch.from_numpy(np.abs(_decaying()))
    F, H = rank1_terms(A, 2, device="cpu")
    assert isinstance(F, torch.Tensor) and F.shape == (2, 120)


@pytest.mark.parametrize("K", [0, -1, 50])
def test_bad_K(K):
    with pytest.raises(ValueError, match="K must be in"):
        rank1_terms(np.ones((10, 49)), K)


def test_bad_input():
    with pytest.raises(ValueError, match="matrix"):
        rank1_terms(np.ones(5), 1)
    with pytest.raises(ValueError, match="NaN"):
        rank1_terms(np.full((3, 3), np.nan), 1)


def test_batched_matches_svd():
    g = np.random.default_rng(3)
    T = torch.from_numpy(np.abs(g.standard_normal((4, 60, 25))))
    u, s, v = rank1_batched(T, tol=1e-13, max_iter=2000)
    for b in range(4):
        sv = np.linalg.svd(T[b].numpy(), compute_uv=False)[0]
        np.testing.assert_allclose(float(s[b]), sv, rtol=1e-10)
    R = (u * s[:, None]).unsqueeze(2) * v.unsqueeze(1)
    assert torch.isfinite(R).all()
    z = rank1_batched(torch.zeros(2, 5, 4))
    assert all(torch.isfinite(x).all() for x in z)


def test_float32_keeps_terms_far_below_the_first():
    """The round-off cut was max(N, D) * eps * s_1, with float32's eps 6e-4 s_1 at N = 5000:
    real terms below it were set to zero (the standard blue wax in float32 kept 9 of 20 terms
    in R, 12.8x the float64 RMSE). The cut is 8 eps s_1 in float32 now; singular values 0.5^j
    down to 3e-5 s_1 are all kept, to float32's tolerance of the other tests (2e-6 of s_1)."""
    A = _decaying(5000, 49).astype(np.float32)
    F, H = rank1_terms(A, 16)
    assert (np.abs(H).sum(1) > 0).all()
    U, s, Vt = np.linalg.svd(A.astype(np.float64), full_matrices=False)
    ref = (U[:, :16] * s[:16]) @ Vt[:16]
    np.testing.assert_allclose(F.T.astype(np.float64) @ H.astype(np.float64), ref, atol=2e-6)


@pytest.mark.parametrize("c", [1e-310, 1e-200, 1e200, 1e300])
def test_batched_rank1_far_from_one(c):
    """The GA's power iteration in units of powers of two: its squares left float64 beyond
    1e+-154 (s = 0 at 1e-200), and a subnormal matrix (1e-310) needs the power 2^1029, which
    is not a float64 (NaN); the singular values are those at scale 1 times c (the iteration's
    tolerance, 1e-12, sets the agreement: 1e-9; at 1e-310 the matrix itself loses digits as
    subnormals, measured 7e-9 apart: 1e-7)."""
    T = torch.from_numpy(np.abs(np.random.default_rng(4).standard_normal((3, 30, 16))))
    s1 = rank1_batched(T, tol=1e-12, max_iter=2000)[1]
    sc = rank1_batched(T * c, tol=1e-12, max_iter=2000)[1]
    np.testing.assert_allclose((sc / c).numpy(), s1.numpy(), rtol=1e-7 if c < 1e-300 else 1e-9)


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_a_cluster_of_equal_singular_values_stops_at_the_stall_rule(dtype):
    """121 near-equal top singular values, more than the block holds: no vector of the
    cluster converges, and every round ran its 1000 iterations (up to 23.6 s) for an error
    already the optimal one. The stall rule ends each round after STALL_AFTER iterations;
    the error stays within 1e-5 (relative) of the truncated SVD's, the optimum: the cluster's
    width, 1e-4 of noise, bounds what any vector of it can lose."""
    g = np.random.default_rng(0)
    A = np.zeros((2000, 121))
    A[np.arange(2000), np.arange(2000) % 121] = 1
    A += 1e-4 * g.random(A.shape)
    F, H, info = rank1_terms(A.astype(dtype), 5, return_info=True)
    assert max(info["iterations"]) <= STALL_AFTER + STALL_WINDOW
    s = np.linalg.svd(A, compute_uv=False)
    err = np.linalg.norm(A - F.T.astype(np.float64) @ H.astype(np.float64))
    assert err <= np.linalg.norm(s[5:]) * (1 + 1e-5)
