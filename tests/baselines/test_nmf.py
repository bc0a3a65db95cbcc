import numpy as np
import pytest

import gensss as gs
from gensss.baselines.nmf import NMFModel, clustered_hals, fit_nmf, nmf_bytes
from gensss.model import load_model

from .conftest import H, W, rel_max

N = W * H


def clustered_rank1(k: int = 7, seed: int = 0) -> gs.ScatteringData:
    """R = P_{l(x)}(d) w(x) h(d): every normalized profile of a cluster is the same, so
    k-means finds the clusters exactly and R / (a P) is exactly rank 1."""
    g = np.random.default_rng(seed)
    r = gs.data.radius(k)
    P = np.stack([np.exp(-r / s) for s in (0.7, 1.5, 3.0)])
    lab = g.integers(0, 3, N)
    v = P[lab][None] * g.uniform(0.2, 1, (3, N))[:, :, None] * g.uniform(0.5, 1.5, (3, 1, k * k))
    return gs.ScatteringData(v, width=W, height=H, kernel=k)


def separable_rank2(k: int = 7, seed: int = 1) -> gs.ScatteringData:
    """One cluster times an exactly rank-2 non-negative remainder whose NMF is unique
    (each factor has entries the other lacks), so HALS converges linearly."""
    g = np.random.default_rng(seed)
    Wt = g.uniform(0, 1, (3, N, 2))
    Wt[:, :10, 1] = 0
    Wt[:, 10:20, 0] = 0
    Ht = g.uniform(0, 1, (3, 2, k * k))
    Ht[:, 0, :10] = 0
    Ht[:, 1, 10:20] = 0
    v = np.exp(-gs.data.radius(k) / 1.5)[None, None] * (Wt @ Ht)
    return gs.ScatteringData(v, width=W, height=H, kernel=k)


def test_recovers_clustered_rank1():
    # Exact k-means + exact rank-1 quotient: HALS lands on it. The objective is evaluated
    # from Gram products (no pass over the residual), which resolve a relative loss down
    # to ~1e-16 of ||X||², i.e. relative errors ~1e-8, where the stop triggers (measured
    # 1.9e-9 at tol = 1e-14; 3e-8 at the default 1e-5). 1e-7 is above that floor and far
    # below the ~1e-2 a wrong cluster or update leaves.
    d = clustered_rank1()
    m = fit_nmf(d, rank=1, n_clusters=3, rng=0, tol=1e-14)
    assert rel_max(m.reconstruct(), d.values) < 1e-7
    assert m.info["warnings"] == []


def test_recovers_separable_rank2():
    # 1000 HALS sweeps reach ~1e-11 here (linear convergence); 1e-8 leaves margin.
    d = separable_rank2()
    m = fit_nmf(d, rank=2, n_clusters=1, rng=0, n_iter_max=1000, tol=0.0)
    assert rel_max(m.reconstruct(), d.values) < 1e-8


def test_storage_hand_count():
    # C*3*D + N + 3*r*(N + D): 4*3*49 + 120 + 3*2*(120 + 49)
    assert nmf_bytes(W, H, 7, 2, 4) == (588 + 120 + 1014) * 8


def test_reproducible_non_negative_round_trip(tmp_path, data):
    a = fit_nmf(data, rank=3, n_clusters=4, rng=7)
    b = fit_nmf(data, rank=3, n_clusters=4, rng=7)
    rec = a.reconstruct()
    np.testing.assert_array_equal(rec, b.reconstruct())
    assert rec.min() >= 0
    assert a.storage_bytes() == nmf_bytes(W, H, 7, 3, 4)
    m2 = load_model(a.save(tmp_path / "peers"))
    assert isinstance(m2, NMFModel) and (m2.rank, m2.n_clusters) == (3, 4)
    np.testing.assert_array_equal(m2.reconstruct(), rec)


def test_quotient_loss_is_worse_in_data_units(data):
    err = {}
    for loss in ("data", "quotient"):
        m = fit_nmf(data, rank=2, n_clusters=3, rng=0, loss=loss)
        err[loss] = np.sqrt(((m.reconstruct() - data.values) ** 2).mean())
    assert err["data"] <= err["quotient"] * (1 + 1e-9)


def test_homogeneous_sample_records_kmeans_warning():
    # Every texel the same profile: k-means finds 1 distinct cluster for 3 asked and warns
    # (ConvergenceWarning); the fit must record it, not raise under -W error, not hide it.
    g = np.exp(-gs.data.radius(5))
    v = np.broadcast_to(g, (3, N, 25)).copy()
    m = fit_nmf(gs.ScatteringData(v, width=W, height=H, kernel=5), rank=1, n_clusters=3, rng=0,
                tol=1e-14)
    assert any("ConvergenceWarning" in w for w in m.info["warnings"])
    assert rel_max(m.reconstruct(), v) < 1e-7     # floor of the loss evaluation, as above


@pytest.mark.parametrize("kw, err, match", [
    ({"rank": 0}, ValueError, "rank must be >= 1"),
    ({"rank": 50}, ValueError, "rank = 50 is too large"),
    ({"rank": 1, "n_clusters": 121}, ValueError, "n_clusters = 121 is too large"),
    ({"rank": 1, "loss": "kl"}, ValueError, "loss must be"),
    ({"rank": None}, TypeError, "rank must be an integer"),
])
def test_bad_parameters(kw, err, match, data):
    with pytest.raises(err, match=match):
        fit_nmf(data, **kw)


# --- the clustered HALS solver --------------------------------------------------------------

def _plain(X, rank, seed=0, **kw):
    """clustered_hals as plain NMF (one cluster, weight 1) from a random positive start."""
    g = np.random.default_rng(seed)
    N, D = X.shape
    return clustered_hals(X[None], np.ones((1, 1, D)), np.zeros(N, dtype=np.int64),
                          g.uniform(0.5, 1, (1, N, rank)), g.uniform(0.5, 1, (1, rank, D)),
                          np.array([(X * X).sum()]), **kw)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_same_objective_as_sklearn(seed):
    # Planted rank 3 plus 5 % non-negative noise: both solvers run to a 1e-12 relative
    # decrease and then agree on the objective to ~5e-10 (measured, seeds 0-2); 1e-6 is
    # far above that slack and far below the 1e-2 a wrong update or loss would show.
    from sklearn.decomposition import NMF
    g = np.random.default_rng(seed)
    X = g.uniform(0, 1, (60, 3)) @ g.uniform(0, 1, (3, 40)) + 0.05 * g.uniform(0, 1, (60, 40))
    sk = NMF(n_components=3, init="nndsvda", solver="cd", tol=1e-12, max_iter=20000,
             random_state=0)
    Ws = sk.fit_transform(X)
    ref = ((X - Ws @ sk.components_) ** 2).sum() / (X * X).sum()
    W, H, _, conv, loss, _ = _plain(X, 3, tol=1e-12, max_iter=20000)
    assert conv
    true = ((X - W[0] @ H[0]) ** 2).sum() / (X * X).sum()
    assert abs(loss - true) <= 1e-9 * true            # the loss it reports is the real one
    assert abs(loss - ref) <= 1e-6 * ref


def test_weighted_planted_recovered():
    # X = M ⊙ (W H) exactly, M constant per cluster of rows (2 clusters, 3 channels), W and
    # H with disjoint supports (a unique NMF): HALS converges linearly to it; 2000 sweeps
    # reach ~1e-12, 1e-8 leaves margin.
    g = np.random.default_rng(3)
    B, N, D, r = 3, 80, 30, 2
    Wt = g.uniform(0, 1, (B, N, r))
    Wt[:, :15, 1] = 0
    Wt[:, 15:30, 0] = 0
    Ht = g.uniform(0, 1, (B, r, D))
    Ht[:, 0, :8] = 0
    Ht[:, 1, 8:16] = 0
    P = g.uniform(0.2, 1, (B, 2, D))
    lab = g.integers(0, 2, N)
    X = P[:, lab] * (Wt @ Ht)
    W, H, it, conv, loss, hist = clustered_hals(
        P[:, lab] * X, P, lab, g.uniform(0.5, 1, (B, N, r)), g.uniform(0.5, 1, (B, r, D)),
        (X * X).sum(axis=(1, 2)), tol=0.0, max_iter=2000)
    assert rel_max(P[:, lab] * (W @ H), X) < 1e-8
    assert not conv and it == 2000                   # tol = 0 never claims convergence
    assert np.all(np.diff(hist) <= 1e-12 * hist[0])  # HALS never raises the objective


def test_convergence_flag_honest():
    g = np.random.default_rng(4)
    X = g.uniform(0, 1, (40, 30))
    *_, it, conv, _, hist = _plain(X, 4, tol=1e-6, max_iter=3)
    assert (it, conv, len(hist)) == (3, False, 3)     # ran out of sweeps: not converged
    *_, it, conv, _, hist = _plain(X, 4, tol=1e-6, max_iter=100000)
    assert conv and it == len(hist) < 100000
    dec = -np.diff(hist) / np.asarray(hist[1:])
    assert dec[-1] <= 1e-6 and np.all(dec[:-1] > 1e-6)  # stopped at the first sweep below


def test_fit_reports_iterations_and_converged(tmp_path, data):
    m = fit_nmf(data, rank=2, n_clusters=3, rng=0, tol=1e-4, n_init=1)
    assert m.converged_ is True and 1 <= m.n_iter_ < 3000
    short = fit_nmf(data, rank=2, n_clusters=3, rng=0, tol=1e-12, max_iter=5, n_init=1)
    assert short.converged_ is False and short.n_iter_ == 5
    m2 = load_model(m.save(tmp_path / "nmf"))
    assert (m2.n_iter_, m2.converged_) == (m.n_iter_, True)
    # more sweeps never fit worse (HALS is monotone from the same start)
    e = [np.sqrt(((x.reconstruct() - data.values) ** 2).mean()) for x in (short, m)]
    assert e[1] <= e[0]


def test_device_argument(data):
    import torch
    a = fit_nmf(data, rank=2, n_clusters=2, rng=0, n_init=1)
    b = fit_nmf(data, rank=2, n_clusters=2, rng=0, n_init=1, device="cpu")
    np.testing.assert_array_equal(a.reconstruct(), b.reconstruct())
    if torch.cuda.is_available():
        c = fit_nmf(data, rank=2, n_clusters=2, rng=0, n_init=1, device="cuda")
        assert rel_max(c.reconstruct(), a.reconstruct()) < 1e-6
    with pytest.raises(RuntimeError):
        fit_nmf(data, rank=2, n_clusters=2, rng=0, n_init=1, device="no-such-device")


@pytest.mark.parametrize("kw, err, match", [
    ({"tol": -1e-3}, ValueError, "tol must be >= 0"),
    ({"tol": float("nan")}, TypeError, "tol must be a finite real"),
    ({"max_iter": 0}, ValueError, "max_iter must be >= 1"),
    ({"max_iter": 2.5}, TypeError, "max_iter must be an integer"),
    ({"max_iter": 10, "n_iter_max": 10}, ValueError, "not both"),
])
def test_bad_solver_settings(kw, err, match, data):
    with pytest.raises(err, match=match):
        fit_nmf(data, rank=1, n_clusters=1, **kw)
    if "n_iter_max" not in kw:
        g = np.ones((1, 4, 3))
        with pytest.raises(err, match=match):
            clustered_hals(g, np.ones((1, 1, 3)), np.zeros(4, dtype=np.int64),
                           np.ones((1, 4, 1)), np.ones((1, 1, 3)), np.ones(1), **kw)
