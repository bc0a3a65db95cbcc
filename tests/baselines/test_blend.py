import numpy as np
import pytest

import gensss as gs
from gensss import baselines
from gensss.baselines.blend import BlendModel, blend_bytes, blend_knots, fit_blend
from gensss.baselines.subedit import _hat_basis
from gensss.data import exit_index, exit_inside
from gensss.model import load_model

from .conftest import H, W, diffuse, rel_max

N = W * H


def planted(k: int, n: int = 4, m: int = 2, combine: str = "incident", seed: int = 0,
            n_knots: int = 16) -> tuple[gs.ScatteringData, BlendModel]:
    """Data that are exactly a blend model: n base log-profiles (0 at r = 0, decreasing),
    each texel a non-negative blend of m of them plus an offset."""
    g = np.random.default_rng(seed)
    kn = blend_knots(k, n_knots)
    S = len(kn)
    # decreasing with random slopes between knots: generic, so no two subsets span alike
    bases = -np.cumsum(g.uniform(0.1, 1.5, (n, 3, S)) * np.diff(kn, prepend=0.0), axis=2)
    index = np.stack([g.choice(n, m, replace=False) for _ in range(N)])
    # m = 1: weight 1, so every texel's shape is a base exactly (k-means then finds them)
    weights = g.uniform(0.3, 1.0, (3, N, m)) if m > 1 else np.ones((3, N, 1))
    offset = np.log(g.uniform(0.05, 0.3, (3, N)))
    model = BlendModel(bases, index, weights, offset, width=W, height=H, kernel=k,
                       combine=combine)
    assert model.n_knots == S
    return gs.ScatteringData(model.reconstruct(), width=W, height=H, kernel=k), model


@pytest.mark.parametrize("k, n, m", [(5, 3, 1), (7, 4, 2), (9, 3, 3)])
def test_recovers_planted_incident(k, n, m):
    # Incident form, planted on the model's own knots: the radial profile of every texel is
    # exactly its planted one, each texel's planted subset spans its log-profile, and the
    # unconstrained weights are feasible. k-means must find the n bases from the texels'
    # shapes: with m = 1 every shape is a base; with m > 1 the cluster means are blends, so
    # exactness is asked only of the reconstruction through the planted bases (below).
    d, truth = planted(k, n, m)
    fit = fit_blend(d, n_bases=n, subset=m, combine="incident", smooth=0.0, rng=0)
    if m == 1:
        # k-means of n distinct exact shapes recovers them; the solves are at round-off
        # (1e-12 ridges), so 1e-8 relative is ample
        assert rel_max(fit.reconstruct(), d.values) < 1e-8
    else:
        # the fit's steps (3)-(4) given the planted bases must be exact: refit with them
        m2 = _refit_with_bases(d, truth)
        assert rel_max(m2.reconstruct(), d.values) < 1e-8
        # and the full fit is close (cluster means of blends span them only approximately)
        assert rel_max(fit.reconstruct(), d.values) < 0.2


def _refit_with_bases(d, truth):
    """Steps (3)-(4) of blend_fit with the planted bases: per texel NNLS in log space over
    every m-subset, checked against the data through the public model."""
    from gensss.baselines import blend as B

    S = truth.n_knots
    Phi = _hat_basis(d.kernel, truth.knots)
    _, ok = exit_index(W, H, d.kernel, np.arange(N))
    Mx = np.einsum("nd,ds,dt->nst", ok.astype(float), Phi, Phi)
    rhs = np.einsum("cnd,ds->cns", np.asarray(d.values) * ok, Phi)
    lam = np.log(np.einsum("nst,cnt->cns", np.linalg.inv(Mx + 1e-12 * np.eye(S)), rhs))
    atoms = np.concatenate([np.ones((1, 3, S)), truth.bases], axis=0)
    At = np.moveaxis(atoms, 1, 0)
    Gam = np.einsum("cas,cbs->cab", At, At)
    beta = np.einsum("cns,cas->cna", lam, At)
    tt = np.einsum("cns,cns->n", lam, lam)
    index = B._select_exhaustive(beta, tt, Gam, truth.subset, np.full(3, 1e-14))
    idx = np.concatenate([np.zeros((N, 1), np.int64), index + 1], axis=1)
    Ax = np.moveaxis(atoms[idx], 2, 0)
    G = np.einsum("cnqs,cnrs->cnqr", Ax, Ax)
    h = np.einsum("cnqs,cns->cnq", Ax, lam)
    c, _ = B._nnls_offset(G, h, tol=1e-12, n_iter_max=1000)
    return BlendModel(truth.bases, index, c[..., 1:], c[..., 0], width=W, height=H,
                      kernel=d.kernel, combine="incident")


def test_nnls_offset_matches_brute_force():
    # A small NNLS with a free first coefficient against enumerating every active set.
    g = np.random.default_rng(1)
    from gensss.baselines.blend import _nnls_offset

    A = g.normal(size=(50, 8, 4))
    G = np.einsum("bsq,bsr->bqr", A, A)
    h = np.einsum("bsq,bs->bq", A, g.normal(size=(50, 8)))
    c, _ = _nnls_offset(G, h, tol=1e-13, n_iter_max=5000)
    assert (c[:, 1:] >= 0).all()
    f = np.einsum("bq,bqr,br->b", c, G, c) - 2 * np.einsum("bq,bq->b", h, c)
    best = np.full(50, np.inf)
    for mask in range(8):
        act = [0] + [j + 1 for j in range(3) if mask >> j & 1]
        sol = np.linalg.solve(G[:, act][:, :, act], h[:, act][..., None])[..., 0]
        full = np.zeros((50, 4))
        full[:, act] = sol
        feas = (full[:, 1:] >= -1e-12).all(axis=1)
        val = np.einsum("bq,bqr,br->b", full, G, full) - 2 * np.einsum("bq,bq->b", h, full)
        best = np.where(feas & (val < best), val, best)
    # coordinate descent to 1e-13 relative moves: objective within 1e-8 of the optimum
    assert np.all(f <= best + 1e-8 * np.abs(best).max())


def test_nnls_offset_exact_on_ill_conditioned_problems():
    """Block principal pivoting on what blending meets: 8 nearly collinear atoms (log
    profiles that differ by a few per cent) and a free offset, 200 problems against all
    2^8 active sets: optimal to round-off, feasible, and in few iterations; with no
    iteration allowed the result is still feasible."""
    from gensss.baselines.blend import _nnls_offset

    g = np.random.default_rng(7)
    S, q, n = 16, 9, 200
    r = np.linspace(0, 1, S)
    base = -3 * r
    atoms = np.stack([np.ones(S)] + [base * (1 + 0.03 * g.normal()) + 0.01 * g.normal(size=S)
                                     for _ in range(q - 1)])                  # (q, S)
    A = np.broadcast_to(atoms.T, (n, S, q)) * (1 + 1e-3 * g.normal(size=(n, S, q)))
    t = base[None] * g.uniform(0.5, 2, (n, 1)) + 0.05 * g.normal(size=(n, S))
    G = np.einsum("bsq,bsr->bqr", A, A)
    h = np.einsum("bsq,bs->bq", A, t)
    assert np.linalg.cond(G).max() > 1e6                     # hard: nearly collinear
    c, it = _nnls_offset(G, h, tol=1e-10, n_iter_max=500)
    assert (c[:, 1:] >= 0).all() and 0 < it < 100
    f = np.einsum("bq,bqr,br->b", c, G, c) - 2 * np.einsum("bq,bq->b", h, c)
    best = np.full(n, np.inf)
    for mask in range(1 << (q - 1)):
        act = [0] + [j + 1 for j in range(q - 1) if mask >> j & 1]
        sol = np.linalg.solve(G[:, act][:, :, act], h[:, act][..., None])[..., 0]
        full = np.zeros((n, q))
        full[:, act] = sol
        feas = (full[:, 1:] >= 0).all(axis=1)
        val = np.einsum("bq,bqr,br->b", full, G, full) - 2 * np.einsum("bq,bq->b", h, full)
        best = np.where(feas & (val < best), val, best)
    # exact: within 1e-9 of the optimum's magnitude (round-off of nearly singular solves)
    assert np.all(f <= best + 1e-9 * np.abs(best))
    c0, it0 = _nnls_offset(G, h, tol=1e-10, n_iter_max=0)
    assert it0 == 0 and (c0[:, 1:] >= 0).all() and np.isfinite(c0).all()


def test_knots():
    assert blend_knots(1).tolist() == [0.0]
    np.testing.assert_allclose(blend_knots(5), [0, 1, 2 ** .5, 2, 5 ** .5, 8 ** .5])
    kn = blend_knots(39, 16)
    r = np.unique(np.round(gs.data.radius(39), 9))
    assert len(kn) == 16 and kn[0] == 0 and kn[1] == 1 and np.all(np.diff(kn) > 0)
    assert np.isclose(kn[-1], r[-1]) and np.isin(kn, r).all()     # knots on radii that occur
    assert len(blend_knots(39, 2)) == 2 and len(blend_knots(39, len(r) + 5)) == len(r)


def test_storage_hand_count():
    # per texel: m indices + 3 m weights + 3 offsets; shared: n bases x 3 channels x S knots
    assert blend_bytes(W, H, 9, n_bases=8, subset=2, n_knots=8) == (N * 11 + 8 * 3 * 8) * 8
    assert blend_bytes(W, H, 5, n_bases=3, subset=1) == (N * 7 + 3 * 3 * 6) * 8   # 6 radii
    # chessboard 4x4 at the paper's geometry, n = 8, m = 2, S = 16
    assert blend_bytes(277, 277, 39, 8, 2, 16) == (277 * 277 * 11 + 384) * 8


def test_outside_zero_inside_positive_round_trip(tmp_path, data):
    m = fit_blend(data, rng=0)
    rec = m.reconstruct()
    ok = exit_inside(W, H, 7)
    assert np.all(rec[:, ~ok] == 0) and np.all(rec[:, ok] > 0) and np.isfinite(rec).all()
    assert m.storage_bytes() == blend_bytes(W, H, 7, 8, 2, 16) == (N * 11 + 8 * 3 * 10) * 8
    assert (m.weights >= 0).all() and (m.bases <= 0).all() and (m.bases[..., 0] == 0).all()
    m2 = load_model(m.save(tmp_path / "bl"))
    assert isinstance(m2, BlendModel) and (m2.n_bases, m2.subset, m2.combine) == (8, 2,
                                                                                 "geometric")
    np.testing.assert_array_equal(m2.reconstruct(), rec)
    np.testing.assert_array_equal(m.reconstruct(rows=[0, 119]), rec[:, [0, 119]])
    assert BlendModel.load(tmp_path / "bl.npz").storage_bytes() == m.storage_bytes()


def test_incident_vs_geometric_reconstruct():
    d, truth = planted(5, 3, 1)
    g = BlendModel(truth.bases, truth.index, truth.weights, truth.offset, width=W, height=H,
                   kernel=5, combine="geometric")
    o, ok = exit_index(W, H, 5, np.arange(N))
    # √(P_i P_o): the mean of the incident texel's and the exit texel's log-profiles
    L = g.log_profiles()
    Phi = _hat_basis(5, g.knots)
    Lo = np.einsum("cnds,ds->cnd", L[:, o], Phi)
    ref = np.where(ok, np.exp(0.5 * (L @ Phi.T + Lo)), 0)
    np.testing.assert_allclose(g.reconstruct(), ref, rtol=1e-12)


def test_more_bases_fit_better():
    d = diffuse(rng=2)
    v = d.values
    e = [np.sqrt(((fit_blend(d, n_bases=n, subset=m, rng=0).reconstruct() - v) ** 2).mean())
         for n, m in ((2, 1), (8, 2), (16, 3))]
    # not a strict law (k-means is a heuristic), but on this material each step helps
    assert e[0] > e[1] > e[2]


def test_greedy_subset_search():
    d = diffuse()
    m = fit_blend(d, n_bases=40, subset=3, rng=0)          # C(40, 3) = 9880 > 512: greedy
    assert m.info["subset_search"] == "greedy"
    assert np.isfinite(m.reconstruct()).all() and len(np.unique(m.index, axis=1)) == N


@pytest.mark.parametrize("kw, err, match", [
    ({"n_bases": 0}, ValueError, "n_bases must be >= 1"),
    ({"n_bases": N + 1}, ValueError, "n_bases = 121 is too large"),
    ({"subset": 9}, ValueError, "subset = 9 is too large: at most 8"),
    ({"subset": 1.5}, TypeError, "subset must be an integer"),
    ({"n_knots": 0}, ValueError, "n_knots must be >= 1"),
    ({"combine": "mean"}, ValueError, "combine must be one of 'incident', 'geometric'"),
    ({"floor": 0.0}, ValueError, "floor must be > 0"),
    ({"tol": -1.0}, ValueError, "tol must be >= 0"),
    ({"n_gauss_newton": -1}, ValueError, "n_gauss_newton must be >= 0"),
])
def test_bad_parameters(kw, err, match, data):
    with pytest.raises(err, match=match):
        fit_blend(data, **kw)


def test_registered():
    assert baselines.METHODS["blend"] is fit_blend
    m = baselines.fit("blend", diffuse(), n_bases=4, subset=2, rng=0)
    assert m.kind == "blend"


@pytest.mark.parametrize("combine", ["geometric", "incident"])
def test_transport_equals_sum_over_rows(combine):
    # oracle: B_o = (1/A_o) Σ_i Φ_i R'(i, o − i) from the reconstructed rows, in float64;
    # the ring-by-ring transport adds the same terms in another order: round-off (1e-12)
    m = fit_blend(diffuse(kernel=7), n_bases=4, subset=2, combine=combine, rng=0)
    g = np.random.default_rng(5)
    E = g.uniform(0, 1, (3, H, W))
    area = g.uniform(0.5, 2, (H, W))
    area[0, 0] = 0.0
    R = m.reconstruct()                                                 # (3, N, D)
    o, ok = exit_index(W, H, 7, np.arange(N))
    phi = (E * area[None]).reshape(3, N)
    want = np.zeros((3, N))
    for c in range(3):
        np.add.at(want[c], o[ok], (phi[c][:, None] * R[c])[ok])
    a = area.ravel()
    want = np.divide(want, a, out=np.zeros_like(want), where=a > 0).reshape(3, H, W)
    got = m.transport(E, area=area)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-14 * np.abs(want).max())
    assert got[:, 0, 0].tolist() == [0.0, 0.0, 0.0]
    with pytest.raises(ValueError, match="E must have shape"):
        m.transport(E[:, :-1])
