"""Texture-space transport: the oracle against the full matrix, every fast transport against
the oracle, the physics (energy, reciprocity, a flat slab) and the refused inputs.

Tolerances: float64 paths agree with the oracle to 1e-10 relative to max |B| (the paths only
reorder the same float64 sums; FFTs add round-off of ~1e-15 x log(size) x the largest
term); float32 paths to 1e-5 relative to max |B| (float32 epsilon 6e-8 times the sums'
depth, with a margin).
"""

from __future__ import annotations

import numpy as np
import pytest

from gensss.render import transport as T
from gensss_testing import make_data

F64_TOL = 1e-10
F32_TOL = 1e-5


def rel(a, b):
    return float(np.abs(np.asarray(a) - np.asarray(b)).max() / max(np.abs(b).max(), 1e-300))


def brute(data, E, area=None):
    """B from the full matrix R(x_i, x_o): B_o = Σ_i E_i A_i R(i, o) / A_o."""
    full = data.to_full().astype(np.float64)
    A = np.ones(E.shape[1:]) if area is None else area
    B = np.einsum("cio,ci->co", full, (E * A).reshape(3, -1)).reshape(E.shape)
    return B / A


@pytest.fixture
def field():
    g = np.random.default_rng(1)
    return g.random((3, 8, 9)), g.uniform(0.5, 2.0, (8, 9))


# ---- the oracle ----------------------------------------------------------------------------
def test_gather_equals_full_matrix(field):
    d = make_data(9, 8, 5)
    E, A = field
    for area in (None, A):
        for rpb in (1, 7, None):
            assert rel(T.gather(d, E, area=area, rows_per_block=rpb), brute(d, E, area)) < 1e-14


def test_gather_through_reconstruct_equals_data_path(field):
    d = make_data(9, 8, 5)
    E, A = field

    class Wrapped:                 # a representation that only offers reconstruct
        width, height, kernel = d.width, d.height, d.kernel

        def reconstruct(self, rows=None):
            return np.asarray(d.values[:, rows])

    assert rel(T.gather(Wrapped(), E, area=A), T.gather(d, E, area=A)) < 1e-15
    assert "generic gather" in T.transport_method(Wrapped())
    assert rel(T.transport(Wrapped(), E, area=A), T.gather(d, E, area=A)) < 1e-15


def test_scatter_equals_full_matrix_transpose(field):
    d = make_data(9, 8, 5)
    F, A = field
    full = d.to_full()
    S = np.einsum("cio,co->ci", full, F.reshape(3, -1)).reshape(F.shape)
    assert rel(T.scatter(d, F, area=A, rows_per_block=5), S) < 1e-14


# ---- the measured data ---------------------------------------------------------------------
@pytest.mark.parametrize("shape", [(9, 8, 5), (4, 3, 7), (1, 6, 3), (12, 11, 1)])
def test_measured_fast_equals_oracle(shape, field):
    W, H, k = shape
    d = make_data(W, H, k)
    g = np.random.default_rng(2)
    E, A = g.random((3, H, W)), g.uniform(0.2, 3.0, (H, W))
    ref = T.gather(d, E, area=A)
    assert rel(T.transport(d, E, area=A), ref) < F64_TOL
    assert rel(T.transport(d, E, area=A, dtype=np.float32), ref) < F32_TOL


# ---- physics -------------------------------------------------------------------------------
def test_adjointness_and_energy(field):
    d = make_data(9, 8, 5)
    E1, A = field
    E2 = np.random.default_rng(3).random(E1.shape)
    B = T.transport(d, E1, area=A)
    lhs = float((B * E2 * A).sum())
    rhs = float((E1 * A * T.scatter(d, E2, area=A)).sum())
    assert abs(lhs - rhs) < 1e-12 * abs(lhs)
    alb = d.albedo().max()
    assert (B * A).sum() <= (E1 * A).sum() * alb * (1 + 1e-12)
    assert np.all(B >= 0) and np.isfinite(B).all()


def test_zero_irradiance_gives_zero():
    d = make_data(9, 8, 5)
    assert not T.transport(d, np.zeros((3, 8, 9))).any()
    assert not T.gather(d, np.zeros((3, 8, 9))).any()


def test_zero_area_texels_emit_nothing(field):
    d = make_data(9, 8, 5)
    E, A = field
    A = A.copy()
    A[2, 3] = 0.0
    B = T.transport(d, E, area=A)
    assert B[:, 2, 3].tolist() == [0.0, 0.0, 0.0]
    assert rel(B, T.gather(d, E, area=A)) < F64_TOL


# ---- refused inputs ------------------------------------------------------------------------
@pytest.mark.parametrize("fn", [T.transport, T.gather, T.scatter])
def test_bad_inputs_are_refused(fn):
    d = make_data(9, 8, 5)
    ok = np.ones((3, 8, 9))
    with pytest.raises(ValueError, match=r"E must have shape \(3, H, W\) = \(3, 8, 9\)"):
        fn(d, np.ones((3, 9, 8)))
    with pytest.raises(ValueError, match="E must have shape"):
        fn(d, np.ones((8, 9, 3)))
    bad = ok.copy()
    bad[1, 2, 3] = np.nan
    with pytest.raises(ValueError, match=r"E holds NaN or Inf \(first at channel 1, row 2"):
        fn(d, bad)
    bad[1, 2, 3] = -0.5
    with pytest.raises(ValueError, match=r"E must be non-negative.*E\[1, 2, 3\]"):
        fn(d, bad)
    with pytest.raises(ValueError, match=r"area must have shape \(H, W\) = \(8, 9\)"):
        fn(d, ok, area=np.ones((9, 8)))
    with pytest.raises(ValueError, match="area must be non-negative"):
        fn(d, ok, area=-np.ones((8, 9)))
    with pytest.raises(ValueError, match="area holds NaN"):
        fn(d, ok, area=np.full((8, 9), np.inf))
    with pytest.raises(TypeError, match="E must be a real numeric array"):
        fn(d, np.full((3, 8, 9), "x"))
    with pytest.raises(TypeError, match="rep must be a ScatteringData"):
        fn(object(), ok)


def test_bad_dtype_and_block_refused():
    d = make_data(9, 8, 5)
    with pytest.raises(ValueError, match="dtype must be float32 or float64"):
        T.transport(d, np.ones((3, 8, 9)), dtype=np.int32)
    with pytest.raises(ValueError, match="rows_per_block must be a positive integer"):
        T.gather(d, np.ones((3, 8, 9)), rows_per_block=0)


def test_registration_hook(field):
    d = make_data(9, 8, 5)
    E, A = field
    calls = []

    class Own:
        width, height, kernel = d.width, d.height, d.kernel

        def reconstruct(self, rows=None):
            return np.asarray(d.values[:, rows])

        def transport(self, E, *, area, device, dtype):
            calls.append("method")
            return T.gather(d, E, area=area)

    class Registered(Own):
        transport = None

    assert rel(T.transport(Own(), E, area=A), T.gather(d, E, area=A)) == 0
    T.register_transport(Registered, lambda rep, e, a, dev, dt: np.full((3, 8, 9), 7.0),
                         "a test transport")
    try:
        assert T.transport_method(Registered()) == "a test transport"
        assert (T.transport(Registered(), E) == 7.0).all()
    finally:
        T._REGISTRY.pop(Registered)
    assert calls == ["method"]
    T.register_transport(Registered, lambda rep, e, a, dev, dt: np.ones((2, 2)), "wrong")
    try:
        with pytest.raises(RuntimeError, match="returned shape"):
            T.transport(Registered(), E)
    finally:
        T._REGISTRY.pop(Registered)
