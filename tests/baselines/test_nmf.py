import numpy as np
import pytest

import gensss as gs
from gensss.baselines.nmf import NMFModel, fit_nmf, nmf_bytes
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
    # Exact k-means + exact rank-1 quotient: HALS lands on it in a few sweeps; round-off.
    d = clustered_rank1()
    m = fit_nmf(d, rank=1, n_clusters=3, rng=0)
    assert rel_max(m.reconstruct(), d.values) < 1e-12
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
    m = fit_nmf(gs.ScatteringData(v, width=W, height=H, kernel=5), rank=1, n_clusters=3, rng=0)
    assert any("ConvergenceWarning" in w for w in m.info["warnings"])
    assert rel_max(m.reconstruct(), v) < 1e-12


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
