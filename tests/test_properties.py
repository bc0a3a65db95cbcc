"""Property-based tests (Hypothesis): the transformations, the rank-1 rounds and the file
formats on random inputs. Example counts are kept small (``_FEW``) so the suite stays fast;
every property is also a plain statement a failure prints a counterexample for."""

import json
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import gensss as gs
from gensss import transforms as T
from gensss.factor import rank1_terms

# derandomized: the same examples on every run (no flaky suite, no example database)
_FEW = settings(max_examples=25, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow])

_TRANSFORMS = [(i, None) for i in T.ids() if i != 14] + [(14, "power"), (14, "log")]
_K = 5
_R = gs.data.radius(_K)
_EPS = np.finfo(np.float64).eps


@st.composite
def _genes_and_x(draw):
    tid, reading = draw(st.sampled_from(_TRANSFORMS))
    t = T.get(tid, reading=reading)
    lo, hi = t.bounds(kernel=_K)
    u = draw(hnp.arrays(np.float64, len(lo), elements=st.floats(0, 1)))
    g = lo + u * (hi - lo)
    # magnitudes over 12 decades below the channel maximum, exact zeros included
    e = draw(hnp.arrays(np.float64, (4, _K * _K), elements=st.floats(-12, 0)))
    x = 10.0 ** e
    x[draw(hnp.arrays(np.bool_, x.shape))] = 0.0
    scale = draw(st.sampled_from([1.0, 1e-30, 1e30]))
    return t, g, x * scale, scale


@_FEW
@given(_genes_and_x())
def test_transform_non_negative_and_monotone(case):
    t, g, x, scale = case
    y = t.forward(x, g, radius=_R, scale=scale)
    assert np.isfinite(y).all() and (y >= 0).all()
    # monotone in x per offset (sort the rows of each column), to round-off: no step down
    # larger than 8 ulp of the largest intermediate (beta^alpha for the offset power)
    xs = np.sort(x, axis=0)
    ys = t.forward(xs, g, radius=_R, scale=scale)
    M = np.abs(ys).max() + ((10.0 ** g[1]) ** g[0] if t.op == "offpow" else 0.0)
    assert (np.diff(ys, axis=0) >= -8 * _EPS * M).all()
    # the inverse never goes negative or NaN, whatever the factorization returns, and is
    # monotone too
    z = np.sort(np.concatenate([y, -y, 3 * y + 1, np.full((1, _K * _K), -1e300)]), axis=0)
    back = t.inverse(z, g, radius=_R, scale=scale)
    assert np.isfinite(back).all() and (back >= 0).all()
    assert (np.diff(back, axis=0) >= -8 * _EPS * np.abs(back).max()).all()


@_FEW
@given(_genes_and_x())
def test_inverse_undoes_forward_within_the_range(case):
    """inverse(forward(x)) = x to the precision the forward transformation leaves: the
    round-off of y = T(x), a few ulp of M (M = |y|, or |y| + beta^alpha for the offset
    power, which subtracts beta^alpha) times 1 + |ln M| (powers are exp(alpha ln x), whose
    round-off grows with the argument), becomes a relative error eps * kappa in x, with
    kappa = M / |x T'(x)| the condition number of the inversion (T' by a central
    difference). Where kappa > 1e8 (T saturates: 1 - exp(-a x) at a x >> 1, or an offset
    power far below its offset) float64 keeps fewer than 8 digits of x: that is outside the
    range where T can be undone, and not checked. x = 0 comes back as exactly 0, except
    through the offset power: (beta^alpha)^(1/alpha) - beta, round-off of 64 eps beta/alpha."""
    t, g, x, scale = case
    y = t.forward(x, g, radius=_R, scale=scale)
    back = t.inverse(y, g, radius=_R, scale=scale)
    h = 1e-6
    d = (t.forward(x * (1 + h), g, radius=_R, scale=scale)
         - t.forward(x * (1 - h), g, radius=_R, scale=scale)) / (2 * h * np.where(x > 0, x, 1))
    M = np.abs(y)
    if t.op == "offpow":
        M = M + (10.0 ** g[1]) ** g[0]
    with np.errstate(divide="ignore", invalid="ignore"):
        kappa = M / np.abs(x * d)
    ok = (x > 0) & np.isfinite(kappa) & (kappa < 1e8)
    err = np.abs(back - x)[ok] / x[ok]
    with np.errstate(divide="ignore"):
        grow = 1 + np.abs(np.log(M[ok]))
    assert (err <= 16 * _EPS * (1 + kappa[ok]) * grow).all(), float(err.max())
    zero = 64 * _EPS * 10.0 ** g[1] / g[0] if t.op == "offpow" else 0.0
    assert (np.abs(back[x == 0]) <= zero).all()


@st.composite
def _low_rank(draw):
    N = draw(st.integers(2, 30))
    D = draw(st.integers(2, 25))
    m = min(N, D)
    K = draw(st.integers(1, m))
    rho = draw(st.floats(0.1, 0.9))
    dtype = draw(st.sampled_from([np.float32, np.float64]))
    # float32: the range the search uses it in (gensss.fit.search_dtype); float64: down to
    # 1e-70 (below ~1e-77 the rounds lose accuracy: test_rank1_rounds_far_below_1e-77)
    c = 10.0 ** (draw(st.floats(-15, 15)) if dtype == np.float32 else draw(st.floats(-70, 150)))
    seed = draw(st.integers(0, 2 ** 32 - 1))
    return N, D, K, rho, dtype, c, seed


@_FEW
@given(_low_rank())
def test_rank1_rounds_are_the_truncated_svd(case):
    """K rank-1 rounds (each the top singular triplet of the residual) = the rank-K
    truncated SVD, on matrices of random shape and scale with singular values
    c rho^0, c rho^1, ... Tolerance 1e4 eps / (1 - rho), relative to ||A||: the rounds stop
    their power iteration at a relative change of 1e-6 (float32) or 1e-12 (float64), both
    <= 1e4 eps, and the gap sigma_{K+1}/sigma_K = rho slows the singular vectors' convergence
    by 1/(1 - rho)."""
    N, D, K, rho, dtype, c, seed = case
    g = np.random.default_rng(seed)
    m = min(N, D)
    U, _ = np.linalg.qr(g.standard_normal((N, m)))
    V, _ = np.linalg.qr(g.standard_normal((D, m)))
    A = ((U * (c * rho ** np.arange(m))) @ V.T).astype(dtype)
    F, H = rank1_terms(A, K)
    assert F.dtype == dtype and F.shape == (K, N) and H.shape == (K, D)
    A64 = A.astype(np.float64)
    u, s, vt = np.linalg.svd(A64, full_matrices=False)
    AK = (u[:, :K] * s[:K]) @ vt[:K]
    err = np.linalg.norm(F.astype(np.float64).T @ H.astype(np.float64) - AK)
    assert err <= 1e4 * np.finfo(dtype).eps / (1 - rho) * np.linalg.norm(A64)


def test_rank1_rounds_far_below_1e_77():
    # Gram matrices of |A| ~ 1e-80 would underflow: rank1_terms scales A by a power of two
    # (exact) and unscales h (before that fix: 1.1e-2 relative error)
    g = np.random.default_rng(0)
    U, _ = np.linalg.qr(g.standard_normal((2, 2)))
    V, _ = np.linalg.qr(g.standard_normal((4, 2)))
    A = (U * (1e-80 * 0.125 ** np.arange(2))) @ V.T
    F, H = rank1_terms(A, 1)
    u, s, vt = np.linalg.svd(A, full_matrices=False)
    err = np.linalg.norm(F.T @ H - (u[:, :1] * s[:1]) @ vt[:1])
    assert err <= 1e4 * _EPS / (1 - 0.125) * np.linalg.norm(A)


@st.composite
def _data(draw):
    w = draw(st.integers(1, 6))
    h = draw(st.integers(1, 6))
    k = draw(st.sampled_from([1, 3, 5]))
    dtype = draw(st.sampled_from([np.float32, np.float64]))
    neg = draw(st.booleans())
    top = float(dtype(1e30))
    v = draw(hnp.arrays(dtype, (3, w * h, k * k),
                        elements=st.floats(-top if neg else 0.0, top,
                                           width=32 if dtype == np.float32 else 64,
                                           allow_subnormal=False)))
    name = draw(st.text(max_size=8))
    meta = draw(st.dictionaries(st.text(max_size=4), st.integers() | st.text(max_size=4),
                                max_size=3))
    pitch = draw(st.floats(*gs.data.PITCH_RANGE_MM))  # (outside it the constructor warns)
    try:
        return gs.ScatteringData(v, width=w, height=h, kernel=k, pitch_mm=pitch, name=name,
                                 allow_negative=neg, meta=meta)
    except ValueError as e:  # zero outside the swapped sample only: refused, as it should be
        assume("look swapped" not in str(e))
        raise


def _same(a, b):
    assert a.dtype == b.dtype and a.shape == b.shape
    assert np.array_equal(np.asarray(a.values), np.asarray(b.values))
    assert (a.width, a.height, a.kernel, a.pitch_mm, a.name, a.allow_negative, a.meta) == (
        b.width, b.height, b.kernel, b.pitch_mm, b.name, b.allow_negative, b.meta)


@_FEW
@given(_data())
def test_data_file_round_trip(d):
    with tempfile.TemporaryDirectory() as tmp:
        d.save(Path(tmp) / "x")
        _same(gs.load_data(Path(tmp) / "x"), d)
        _same(gs.load_data(Path(tmp) / "x.json", mmap=False, verify=False), d)


@pytest.fixture(scope="module")
def saved_pair(tmp_path_factory):
    from gensss_testing import make_data
    d = make_data(4, 3, 3)
    d.meta["recipe"] = "test"
    p = tmp_path_factory.mktemp("pair") / "x"
    d.save(p)
    return d, {s: (p.parent / f"x.{s}").read_bytes() for s in ("npy", "json")}


@settings(max_examples=60, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(which=st.sampled_from(["npy", "json"]), where=st.floats(0, 1, exclude_max=True),
       mask=st.integers(1, 255))
def test_any_single_byte_corruption_of_a_data_file_is_detected(saved_pair, which, where,
                                                               mask):
    """One byte of the array or of the sidecar changed: the load refuses the pair, or (a
    change of JSON layout only, e.g. one space for another white-space character) loads
    exactly what was saved. Never different data or metadata in silence."""
    d, raw = saved_pair
    with tempfile.TemporaryDirectory() as tmp:
        for s, b in raw.items():
            b = bytearray(b)
            if s == which:
                i = int(where * len(b))
                b[i] ^= mask
            (Path(tmp) / f"x.{s}").write_bytes(bytes(b))
        try:
            got = gs.load_data(Path(tmp) / "x")
        except ValueError as e:
            assert "x." in str(e)
            return
        assert which == "json"
        _same(got, d)


@pytest.fixture(scope="module")
def saved_model(tmp_path_factory):
    from gensss_testing import make_data
    m = gs.fit(make_data(4, 3, 3), K=2, genes=np.ones((3, 2)))
    p = tmp_path_factory.mktemp("model") / "m.npz"
    m.save(p)
    return m, p.read_bytes()


@settings(max_examples=40, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(where=st.floats(0, 1, exclude_max=True), mask=st.integers(1, 255))
def test_any_single_byte_corruption_of_a_model_file_is_detected(saved_model, where, mask):
    """The same for a model .npz: every member is covered by the zip's CRC-32, so a changed
    byte is refused or (zip metadata that carries no content, e.g. a timestamp) harmless."""
    m, raw = saved_model
    b = bytearray(raw)
    b[int(where * len(b))] ^= mask
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "m.npz"
        p.write_bytes(bytes(b))
        try:
            got = gs.load_model(p)
        except ValueError as e:
            assert str(p) in str(e)
            return
        assert got.F.tobytes() == m.F.tobytes() and got.H.tobytes() == m.H.tobytes()
        assert got.genes.tobytes() == m.genes.tobytes()
        assert json.dumps(got.header(), sort_keys=True) == json.dumps(m.header(),
                                                                      sort_keys=True)
