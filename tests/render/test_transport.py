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

import gensss as gs
from gensss import baselines
from gensss.model import GenSSSModel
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


# ---- every representation against the oracle ----------------------------------------------
def random_gensss(d, K, *, rng=0, transform=14, genes=None, scale=0.3):
    """A GenSSS model with signed random factors: T leaves [0, 1] at many offsets, so the
    clip of reconstruct outside the range is exercised from both sides."""
    g = np.random.default_rng(rng)
    t = gs.transforms.get(transform)
    if genes is None:
        lo, hi = t.bounds(kernel=d.kernel)
        genes = lo + (hi - lo) * g.uniform(0.2, 0.8, (3, t.n_genes))
        if t.ranged:          # a few offsets within the range: the "fft" mode
            genes[:, -1] = 0.45 * hi[-1]
    return GenSSSModel(F=g.normal(size=(3, K, d.n_texels)),
                       H=g.normal(size=(3, K, d.n_offsets)) * 0.5, genes=genes,
                       scale=np.full(3, scale), transform_id=transform, reading=None,
                       width=d.width, height=d.height, kernel=d.kernel)


def representations(d, K=3):
    """One of every kind on ``d`` (fits with small sizes; GenSSS with given genes)."""
    t14 = gs.transforms.get(14)
    rmax = t14.bounds(kernel=d.kernel)[1][-1]
    K = min(K, d.n_texels, d.n_offsets)
    return {
        "data": d,
        "gensss14": gs.fit(d, K=K, transform=14, genes=np.array([0.5, min(1.5, rmax)])),
        "gensss14-log": gs.fit(d, K=K, transform=14, reading="log",
                               genes=np.array([2.0, min(2.3, rmax)])),
        "gensss15": gs.fit(d, K=K, transform=15, genes=np.array([1.0, min(1.1, rmax)])),
        # range over most of the kernel: channels evaluated per texel ("eval" mode)
        "gensss14-wide": gs.fit(d, K=K, transform=14, genes=np.array([0.9, 0.95 * rmax])),
        # alpha = 1 over the whole kernel: the identity, transported as the linear part
        "gensss14-identity": gs.fit(d, K=K, transform=14, genes=np.array([1.0, rmax])),
        "gensss-random-clip": random_gensss(d, K),
        "gensss4-noid": gs.fit(d, K=K, transform=4, genes=np.array([1.0])),
        "svd": baselines.fit("svd", d, K=K),
        "tucker": baselines.fit("tucker", d, rank=min(3, d.n_offsets), degree=2),
        "nmf": baselines.fit("nmf", d, rank=min(2, d.n_offsets),
                             n_clusters=min(3, d.n_texels), rng=0, n_iter_max=20),
        "subedit": baselines.fit("subedit", d, n_samples=4),
        "homogeneous": baselines.fit("homogeneous", d),
    }


def test_transport_method_is_the_whole_first_paragraph_on_one_line():
    # The built-in descriptions are docstrings wrapped over several lines; the render
    # command and chapter 12 print them, so a first line alone would stop mid-sentence.
    for rep in representations(make_data(9, 8, 5)).values():
        line = T.transport_method(rep)
        doc = T._lookup(rep)[1].split("\n\n")[0]
        assert "\n" not in line and "  " not in line, line
        assert len(doc.strip().splitlines()) == 1 or line.split()[-1] == doc.split()[-1], line
    assert T.transport_method(make_data(9, 8, 5)).endswith("re-laid out offset-major once")


@pytest.mark.parametrize("shape", [(9, 8, 5), (4, 3, 7), (6, 1, 3)],
                         ids=["9x8-k5", "smaller-than-kernel", "one-row"])
def test_every_fast_transport_equals_the_oracle(shape):
    W, H, k = shape
    d = make_data(W, H, k)
    g = np.random.default_rng(4)
    E, A = g.random((3, H, W)), g.uniform(0.2, 3.0, (H, W))
    for name, rep in representations(d).items():
        assert "generic gather" not in T.transport_method(rep), name
        ref = T.gather(rep, E, area=A)
        assert np.abs(ref).max() > 0, name
        assert rel(T.transport(rep, E, area=A), ref) < F64_TOL, name
        assert rel(T.transport(rep, E, area=A, dtype=np.float32), ref) < F32_TOL, name


@pytest.mark.parametrize("scale", [1e-40, 1e-45])
def test_float32_transport_of_data_near_float32s_bottom_equals_the_oracle(scale):
    """Data of 1e-45 gave a float32 exitance of zeros for every representation, of 1e-40
    errors of 3e-4, without a word (an overflow was refused by name): below FLOAT32_FLOOR
    the transport is computed again in float64, so it equals the oracle to F64_TOL."""
    d = make_data(9, 8, 5)
    tiny = gs.ScatteringData(d.values * scale, width=9, height=8, kernel=5)
    E = np.random.default_rng(4).random((3, 8, 9))
    for name, rep in representations(tiny).items():
        if name == "gensss-random-clip":
            continue  # its factors are random, of 1, not of the data's scale
        ref = T.gather(rep, E)
        assert 0 < np.abs(ref).max() < T.FLOAT32_FLOOR, name
        assert rel(T.transport(rep, E, dtype=np.float32), ref) < F64_TOL, name
    z = np.zeros((3, 8, 9))  # no light: zeros, in float32 as in float64
    assert not T.transport(tiny, z, dtype=np.float32).any()


def test_random_gensss_clips_both_ways(monkeypatch):
    """The stress model really needs the clip correction (else the tests above are weaker),
    in both of its forms: sparse triples and recomputed per call."""
    d = make_data(9, 8, 5)
    m = random_gensss(d, 3)
    T_ = np.einsum("ckn,ckd->cnd", m.F, m.H)
    out = np.array([d.radius > m.genes[c, -1] for c in range(3)])[:, None, :]
    assert ((T_ < 0) & out).mean() > 0.1 and ((T_ > 1) & out).mean() > 0.03
    E = np.random.default_rng(0).random((3, 8, 9))
    monkeypatch.setattr(T, "SPARSE_FRACTION", 0.0)
    plan = T.gensss_plan(m)
    assert all(c["mode"] == "fft+clip" and c["n_clip"] is None for c in plan), plan
    assert rel(T.transport(m, E), T.gather(m, E)) < F64_TOL
    monkeypatch.setattr(T, "SPARSE_FRACTION", 1.0)
    T.clear_cache()
    plan = T.gensss_plan(m)
    assert all(c["mode"] == "fft" and c["n_clip"] > 0 for c in plan), plan
    assert rel(T.transport(m, E), T.gather(m, E)) < F64_TOL
    T.clear_cache()


def test_identity_genes_need_no_evaluation():
    """alpha = 1 (the GA's lower bound, found on the paper-scale chessboard's red channel)
    makes ID 14's power the identity: no offset is evaluated per texel, whatever the range,
    and the result still equals the oracle (the tests above)."""
    d = make_data(9, 8, 5)
    rmax = gs.transforms.get(14).bounds(kernel=5)[1][-1]
    m = gs.fit(d, K=2, transform=14, genes=np.array([1.0, rmax]))
    assert m.transform.is_identity(m.genes[0])
    assert all(c["n_inside"] == 0 and c["mode"] != "eval" for c in T.gensss_plan(m))
    w = gs.fit(d, K=2, transform=14, genes=np.array([1.0 + 1e-9, rmax]))
    assert not w.transform.is_identity(w.genes[0])
    assert all(c["mode"] == "eval" for c in T.gensss_plan(w))
    assert not gs.transforms.get(14, reading="log").is_identity([1.0, rmax])


def test_range_modes_is_the_plan_without_its_clip_work(monkeypatch):
    """range_modes (what Table 4's text reads) gives the plan's modes and offsets within
    the range, without building the clip correction; a channel is evaluated in full
    exactly when its range holds more than EVAL_FRACTION of the offsets."""
    d = make_data(9, 8, 5)
    rmax = gs.transforms.get(14).bounds(kernel=5)[1][-1]
    for r in (0.0, 1.0, 1.5, 2.0, rmax):  # 1, 5, 9, 13, 25 of the 25 offsets
        m = gs.fit(d, K=2, transform=14, genes=np.array([0.7, r]))
        modes, plan = T.range_modes(m), T.gensss_plan(m)
        assert [c["n_inside"] for c in modes] == [c["n_inside"] for c in plan]
        n = modes[0]["n_inside"]
        assert n == int(np.sum(d.radius <= r))
        assert modes[0]["mode"] == ("eval" if n > T.EVAL_FRACTION * 25 else "fft"), (r, n)
        assert [c["mode"] for c in modes] == [c["mode"] if c["mode"] == "eval" else "fft"
                                              for c in plan]
    T.clear_cache()


@pytest.fixture(scope="module")
def smoke_material():
    from gensss.synth import load_material

    return load_material("chessboard_4x4", "smoke")


def test_fast_transports_on_a_smoke_material(smoke_material):
    d = smoke_material
    g = np.random.default_rng(5)
    E = g.random((3, d.height, d.width))
    E[:, :, : d.width // 3] = 0.0                      # a shadowed band
    A = g.uniform(0.5, 1.5, (d.height, d.width))
    for name, rep in representations(d, K=4).items():
        ref = T.gather(rep, E, area=A)
        assert rel(T.transport(rep, E, area=A), ref) < F64_TOL, name
        assert rel(T.transport(rep, E, area=A, dtype=np.float32), ref) < F32_TOL, name


@pytest.mark.parametrize("K", [1, 20])
def test_K_1_and_20(K):
    d = make_data(9, 8, 5)
    E = np.random.default_rng(6).random((3, 8, 9))
    for rep in (gs.fit(d, K=K, transform=14, genes=np.array([0.5, 1.5])),
                random_gensss(d, K), baselines.fit("svd", d, K=K)):
        assert rep.K == K
        assert rel(T.transport(rep, E), T.gather(rep, E)) < F64_TOL


@pytest.mark.parametrize("terms", [1, 2, 3, 7])
def test_convolution_sums_the_terms_in_chunks_exactly(terms):
    """_Conv sums the terms CHUNK at a time into one spectrum: the same sum as one batch
    of all terms, to float64 rounding (a few ulps of the largest output)."""
    import torch

    g = np.random.default_rng(terms)
    H, W, k = 11, 13, 5
    conv, r = T._Conv(H, W, k), k // 2
    X = torch.as_tensor(g.random((3, terms, H, W)))
    Kf = conv.spectrum(torch.as_tensor(g.random((3, terms, k, k))))
    one = torch.fft.irfft2((torch.fft.rfft2(X, s=conv.s) * Kf).sum(dim=1), s=conv.s)
    assert rel(conv(X, Kf, (1,)).numpy(), one[..., r:r + H, r:r + W].numpy()) < 1e-13


def test_cache_follows_the_model():
    """A model changed in place is not served a stale precomputation."""
    d = make_data(9, 8, 5)
    E = np.random.default_rng(7).random((3, 8, 9))
    for rep in (random_gensss(d, 2), baselines.fit("svd", d, K=2)):
        T.transport(rep, E)
        rep.H[:] *= 2.0
        assert rel(T.transport(rep, E), T.gather(rep, E)) < F64_TOL
    T.clear_cache()


# ---- physics -------------------------------------------------------------------------------
def slab(W=24, H=20, k=7, *, peak=None):
    """A homogeneous, reciprocal slab: every texel the same radial profile g(|d|), cut where
    x_o leaves the sample; ``peak`` = g(0) / g(kernel edge)."""
    r = gs.data.radius(k)
    if peak is None:
        prof = np.exp(-r / 1.5)
    else:  # exponential fall from 1 at d = 0 to 1/peak at the kernel's farthest offset
        prof = np.exp(-np.log(peak) * r / r.max())
    prof = prof / prof.sum() * np.array([0.8, 0.6, 0.4])[:, None]
    v = np.broadcast_to(prof[:, None, :], (3, W * H, k * k)).copy()
    return gs.ScatteringData(v * gs.data.exit_inside(W, H, k)[None], width=W, height=H,
                             kernel=k, name="slab")


def test_flat_homogeneous_slab_gives_E_times_albedo():
    d = slab()
    k, r = d.kernel, d.kernel // 2
    E = np.empty((3, d.height, d.width))
    E[:] = np.array([2.0, 1.0, 0.5])[:, None, None]
    alb = np.array([0.8, 0.6, 0.4])
    for rep in (d, baselines.fit("homogeneous", d)):
        for area in (None, np.full((d.height, d.width), 0.25)):
            B = T.transport(rep, E, area=area)
            inner = B[:, r:-r, r:-r]
            assert np.abs(inner / (E[:, r:-r, r:-r] * alb[:, None, None]) - 1).max() < 1e-12
            assert (B[:, 0, 0] < E[:, 0, 0] * alb).all()          # light leaves at edges
    assert k == 7


def test_transport_is_reciprocal_on_reciprocal_data():
    d = slab(11, 9, 5)
    full = d.to_full()
    assert np.abs(full - full.transpose(0, 2, 1)).max() == 0      # R(i, o) = R(o, i)
    E = np.random.default_rng(8).random((3, 9, 11))
    for rep in (d, baselines.fit("homogeneous", d)):
        assert rel(T.transport(rep, E), T.scatter(rep, E)) < F64_TOL


def test_every_fast_transport_is_the_adjoint_of_scatter():
    d = make_data(9, 8, 5)
    g = np.random.default_rng(9)
    E1, E2, A = g.random((3, 8, 9)), g.random((3, 8, 9)), g.uniform(0.3, 2, (8, 9))
    for name, rep in representations(d).items():
        lhs = float((T.transport(rep, E1, area=A) * E2 * A).sum())
        rhs = float((E1 * A * T.scatter(rep, E2, area=A)).sum())
        assert abs(lhs - rhs) <= 1e-10 * abs(lhs), name


def test_energy_of_every_representation():
    """Σ_o B_o A_o = Σ_i Φ_i Σ_{d: x_o on the sample} R'(i, d), and with R' >= 0 it is at
    most Σ Φ times the largest albedo."""
    d = make_data(9, 8, 5)
    g = np.random.default_rng(10)
    E, A = g.random((3, 8, 9)), g.uniform(0.3, 2, (8, 9))
    ok = gs.data.exit_inside(d.width, d.height, d.kernel)
    for name, rep in representations(d).items():
        R = d.values if rep is d else rep.reconstruct()
        kept = (np.asarray(R, dtype=np.float64) * ok).sum(axis=2).reshape(3, 8, 9)
        B = T.transport(rep, E, area=A)
        out, phi = (B * A).sum(axis=(1, 2)), (E * A).sum(axis=(1, 2))
        assert np.allclose(out, (E * A * kept).sum(axis=(1, 2)), rtol=1e-12, atol=0), name
        if name != "svd":                                   # the others never go below 0
            assert (B >= 0).all(), name
            assert (out <= phi * kept.max(axis=(1, 2)) * (1 + 1e-12)).all(), name


def test_peak_1e6_above_the_kernel_edge():
    """g(0) / g(edge) = 1e6, half the sample in shadow: finite, non-negative, and accurate
    both where it is lit (relative to max B) and in the shadow, where B is only the tail."""
    d = slab(30, 26, 11, peak=1e6)
    pr = d.profile(15, 13)
    assert 0.99e6 < pr[0, 5, 5] / pr[0, 0, 0] < 1.01e6
    E = np.ones((3, 26, 30))
    E[:, :, 15:] = 0.0
    ref = T.gather(d, E)
    shadow = ref[:, :, 16:20]                   # 1-4 texels into the shadow: tails only
    assert shadow.max() < 0.05 * ref.max() and 0 < shadow.min() < 1e-4 * ref.max()
    for rep in (d, baselines.fit("homogeneous", d), baselines.fit("svd", d, K=1),
                gs.fit(d, K=2, transform=14, genes=np.array([0.5, 2.0]))):
        B = T.transport(rep, E)
        # plain SVD is not clamped (its entries may be negative); a rank-1 SVD of
        # non-negative data is non-negative (Perron-Frobenius) up to FFT round-off
        floor = -1e-14 * B.max() if isinstance(rep, baselines.SVDModel) else 0.0
        assert np.isfinite(B).all() and (B >= floor).all()
        refm = T.gather(rep, E)
        assert rel(B, refm) < F64_TOL
        # in the shadow: 1e-6 of the local value (FFT round-off is ~1e-16 of max B)
        assert np.abs(B[:, :, 16:20] / refm[:, :, 16:20] - 1).max() < 1e-6
        assert not B[:, :, 21:].any() or np.abs(B[:, :, 21:]).max() < 1e-15 * B.max()


def test_gensss_without_the_clip_is_the_linear_model():
    """clip=False is the oracle of the unclipped model: inverse within the range, s·T
    outside (negative values kept)."""
    d = make_data(9, 8, 5)
    m = random_gensss(d, 3)
    s = np.asarray(m.scale)
    ins = np.array([d.radius <= m.genes[c, -1] for c in range(3)])

    class Linear:
        width, height, kernel = m.width, m.height, m.kernel

        def reconstruct(self, rows=None):
            Tm = np.einsum("ckn,ckd->cnd", m.F[:, :, rows], m.H)
            exact = m.reconstruct(rows)
            return np.where(ins[:, None, :], exact, s[:, None, None] * Tm)

    E = np.random.default_rng(11).random((3, 8, 9))
    B = T.gensss_transport(m, E, clip=False)
    assert rel(B, T.gather(Linear(), E)) < F64_TOL
    assert rel(B, T.gather(m, E)) > 1e-3                   # the clip matters for this model
    assert rel(T.gensss_transport(m, E), T.gather(m, E)) < F64_TOL
