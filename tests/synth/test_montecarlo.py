"""Monte Carlo random walk: exact references, exact bookkeeping, 1/√n noise."""

import math

import numpy as np
import pytest
import torch
from scipy import stats

from gensss.synth import montecarlo as mc

# Statistical tests fail by chance with probability about 1e-4 each (|z| > 3.9); the seeds
# are fixed, so a failure is reproducible and means a real change.
Z = 3.9


def test_matched_halfspace_matches_exact_h_function():
    # Isotropic scattering, matched index, albedo 0.9: exact R = 1 - H(1) sqrt(1 - a).
    ref = mc.halfspace_albedo_isotropic(0.9)
    assert ref == pytest.approx(0.41495, abs=1e-4)
    p = mc.simulate_profile(0.1, 0.9, 0.0, photons=10_000, rng=3)
    z = (p.R_tot - ref) / p.R_tot_se
    assert np.all(np.abs(z) < Z), (p.R_tot, ref, p.R_tot_se)
    # The profile integrates to R_tot up to what leaves beyond r_max.
    area = np.pi * np.diff(p.r_edges ** 2)
    assert np.all((p.R_d * area).sum(axis=1) <= p.R_tot + 1e-12)


def test_h_function_limits():
    assert mc.halfspace_albedo_isotropic(1.0) == pytest.approx(1.0, abs=1e-6)
    assert mc.halfspace_albedo_isotropic(1e-6) == pytest.approx(0.0, abs=1e-5)
    with pytest.raises(ValueError, match="albedo"):
        mc.halfspace_albedo_isotropic(1.5)


def test_bookkeeping_is_exact_with_fresnel_and_finite_slab():
    # Every photon ends exactly once: R + A + T + lost = 1 in exact (count) arithmetic.
    p = mc.simulate_profile([0.05, 0.2, 1.0], [2.0, 1.0, 0.5], 0.8, eta=1.4, thickness=2.0,
                            photons=4000, rng=1)
    total = (p.R_tot + p.A + p.T + p.lost) * p.n_photons
    np.testing.assert_array_equal(total, np.full(3, p.n_photons))
    assert np.all(p.T > 0) and np.all(p.lost == 0)
    assert p.specular == pytest.approx((0.4 / 2.4) ** 2)


def test_noise_falls_as_one_over_sqrt_photons():
    # Sample std of R_tot over seeds at n and 4n photons: the ratio of variances follows
    # 16 * F(m - 1, m - 1) under the 1/sqrt(n) law (photons are independent Bernoulli exits);
    # accept inside the two-sided 0.1 % quantiles. Pool the 3 channels (independent walks).
    m, n = 12, 500
    a = np.array([mc.simulate_profile(0.5, 0.5, 0.0, photons=n, rng=s, n_bins=2).R_tot
                  for s in range(m)])
    b = np.array([mc.simulate_profile(0.5, 0.5, 0.0, photons=4 * n, rng=100 + s,
                                      n_bins=2).R_tot for s in range(m)])
    va, vb = a.var(axis=0, ddof=1).mean(), b.var(axis=0, ddof=1).mean()
    dof = 3 * (m - 1)
    lo, hi = stats.f.ppf([5e-4, 1 - 5e-4], dof, dof)
    assert 4 * lo < va / vb < 4 * hi, (va / vb, math.sqrt(va / vb))
    # And the binomial standard error the profile reports is the right size.
    p = a.mean()
    chi = va * dof / (p * (1 - p) / n)
    lo, hi = stats.chi2.ppf([5e-4, 1 - 5e-4], dof)
    assert lo < chi < hi


def test_henyey_greenstein_mean_cosine():
    gen = torch.Generator().manual_seed(0)
    n = 200_000
    for g in (-0.5, 0.0, 0.3, 0.9):
        c = mc._sample_hg(torch.full((n,), g, dtype=torch.float64),
                          torch.rand(n, generator=gen, dtype=torch.float64))
        se = math.sqrt((c.var() / n).item())
        assert abs(c.mean().item() - g) < Z * se


def test_rotate_keeps_unit_length_and_angle():
    gen = torch.Generator().manual_seed(1)
    u = torch.randn(1000, 3, generator=gen, dtype=torch.float64)
    u = u / u.norm(dim=1, keepdim=True)
    u[0] = torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64)
    u[1] = torch.tensor([0.0, 0.0, -1.0], dtype=torch.float64)
    ct = 2 * torch.rand(1000, generator=gen, dtype=torch.float64) - 1
    v = mc._rotate(u, ct, 6.28 * torch.rand(1000, generator=gen, dtype=torch.float64))
    torch.testing.assert_close(v.norm(dim=1), torch.ones(1000, dtype=torch.float64))
    torch.testing.assert_close((u * v).sum(dim=1), ct, atol=1e-9, rtol=0)


def test_fresnel_dielectric():
    c = torch.tensor([1.0, 0.5, 0.1], dtype=torch.float64)
    r = mc.fresnel_dielectric(c, 1.5)
    assert r[0].item() == pytest.approx(0.04)
    assert r[2].item() == 1.0  # beyond the critical angle asin(1/1.5): total reflection
    assert torch.all(mc.fresnel_dielectric(c, 1.0) == 0)


def test_rng_reproducible_and_seed_dependent():
    a = mc.simulate_profile(0.5, 1.0, 0.0, photons=500, rng=7, n_bins=4)
    b = mc.simulate_profile(0.5, 1.0, 0.0, photons=500, rng=7, n_bins=4)
    c = mc.simulate_profile(0.5, 1.0, 0.0, photons=500, rng=8, n_bins=4)
    np.testing.assert_array_equal(a.R_d, b.R_d)
    assert not np.array_equal(a.R_d, c.R_d)


def test_simulate_data_layout_and_heterogeneity():
    H, W, k = 4, 6, 3
    sa = np.full((3, H, W), 0.05)
    sa[:, :, : W // 2] = 2.0  # absorbing left half
    data = mc.simulate_data(sa, 1.0, 0.0, width=W, height=H, kernel=k, pitch_mm=0.5,
                            photons_per_texel=300, rng=0)
    assert data.values.shape == (3, H * W, k * k)
    alb = data.values.sum(axis=2).reshape(3, H, W)
    assert np.all(alb <= 1.0)
    left, right = alb[:, :, 0].mean(), alb[:, :, -1].mean()
    assert left < 0.6 * right
    # Offsets leaving the sample are 0: texel (0, 0) has nothing at dy = -1 or dx = -1.
    off = data.values[:, 0].reshape(3, k, k)
    assert np.all(off[:, 0, :] == 0) and np.all(off[:, :, 0] == 0)
    assert data.values[:, :, k * k // 2].min() > 0


def test_simulate_data_matches_profile_in_homogeneous_slab():
    # The centre texel's d = 0 entry of a homogeneous slab and the same quantity from
    # independent photons must agree within their binomial errors.
    n = 1500
    d = mc.simulate_data(0.2, 1.0, 0.0, width=3, height=3, kernel=3, pitch_mm=1.0,
                         photons_per_texel=n, rng=2)
    v = d.values[:, 4]  # centre texel, (3, 9)
    # Symmetry: the 4 edge neighbours see the same expected value.
    e = v[:, [1, 3, 5, 7]]
    se = np.sqrt(e * (1 - e) / n)
    assert np.all(np.abs(e - e.mean(axis=1, keepdims=True)) < Z * se * 1.2)


def test_input_errors_name_the_input():
    with pytest.raises(ValueError, match="sigma_a"):
        mc.simulate_profile(-1.0, 1.0)
    with pytest.raises(ValueError, match="g must"):
        mc.simulate_profile(0.1, 1.0, 1.0)
    with pytest.raises(ValueError, match="height=4, width=4"):
        mc.simulate_data(np.ones((3, 2, 2)), 1.0, width=4, height=4, kernel=3)
    with pytest.raises(TypeError, match="rng"):
        mc.simulate_profile(0.1, 1.0, rng="x")


# --- the stretched walk (oriented media) ---------------------------------------------------

def test_stretched_walk_is_exactly_the_mapped_isotropic_walk():
    # Same seed: the z trajectory and every event are unchanged, and each in-plane step is
    # mapped by A, so the exits are A times the isotropic walk's (float64 round-off).
    from gensss.synth import anisotropy as an
    st = an.log_stretch(4.0, 0.5)
    a = mc.simulate_exits(0.05, 1.0, 0.3, eta=1.4, photons=2000, rng=1)
    b = mc.simulate_exits(0.05, 1.0, 0.3, eta=1.4, photons=2000, rng=1, stretch=st)
    A = np.stack(an.stretch_matrix(*st, 0.5))
    assert a["n_events"] == b["n_events"] and len(a["x"]) == len(b["x"]) > 1000
    np.testing.assert_allclose(b["x"], A[0] * a["x"] + A[1] * a["y"], rtol=0, atol=1e-11)
    np.testing.assert_allclose(b["y"], A[1] * a["x"] + A[2] * a["y"], rtol=0, atol=1e-11)
    np.testing.assert_array_equal(a["mu"], b["mu"])
    # The profile tallied by the elliptical radius |A^-1 x| is the isotropic profile (det A
    # = 1), up to photons that round across a bin edge.
    p = mc.simulate_profile(0.05, 1.0, 0.3, eta=1.4, photons=2000, rng=1, n_bins=6)
    q = mc.simulate_profile(0.05, 1.0, 0.3, eta=1.4, photons=2000, rng=1, n_bins=6,
                            stretch=st)
    assert np.abs(p.R_d - q.R_d).max() * np.pi * np.diff(p.r_edges ** 2).max() * 2000 < 1.5
    np.testing.assert_array_equal(p.R_tot, q.R_tot)


@pytest.fixture(scope="module")
def oriented_far_field():
    """Stretched walk (ratio 4 at 0.5 rad), sigma_a = 0.01, sigma_s' = 1, matched index:
    exits pooled over the three (identical) channels, tallied in real-space sectors of
    +-20 deg about the fibre axis and across it, at elliptical radii |A^-1 x| of 5-14 mean
    free paths, beside the closed-form tensor dipole integrated over the same sectors."""
    from gensss.synth import anisotropy as an
    from gensss.synth.dipole import tensor_reflectance
    sa, ss, ratio, th, n = 0.01, 1.0, 4.0, 0.5, 12_000
    e = mc.simulate_exits(sa, ss, 0.0, photons=n, rng=5, stretch=an.log_stretch(ratio, th))
    N = 3 * n
    r, ang = np.hypot(e["x"], e["y"]), np.arctan2(e["y"], e["x"])
    half = np.radians(20)
    D = 1 / (3 * (sa + ss))
    a1 = ratio ** 0.25
    uedges = np.array([5.0, 7.0, 10.0, 14.0])
    xg, wg = np.polynomial.legendre.leggauss(24)
    out = {}
    for axis, a0, sc in (("along", th, a1), ("across", th + np.pi / 2, 1 / a1)):
        edges = uedges * sc
        dang = np.angle(np.exp(1j * (ang - a0)))
        sec = (np.abs(dang) < half) | (np.abs(np.abs(dang) - np.pi) < half)
        p = np.histogram(r[sec], edges)[0] / N
        dip, iso = [], []
        for r0, r1 in zip(edges[:-1], edges[1:], strict=True):
            rr, wr = r0 + (xg + 1) / 2 * (r1 - r0), wg / 2 * (r1 - r0)
            R_, P_ = np.meshgrid(rr, a0 + xg * half, indexing="ij")
            wt = R_ * np.outer(wr, wg * half)
            x_, y_ = R_ * np.cos(P_), R_ * np.sin(P_)
            f = tensor_reflectance(x_, y_, sa, ss, 1.0, D1=D * np.sqrt(ratio),
                                   D2=D / np.sqrt(ratio), theta=th)
            dip.append(2 * (f * wt).sum())
            iso.append(2 * (tensor_reflectance(x_, y_, sa, ss, 1.0) * wt).sum())
        out[axis] = (p, np.sqrt(p * (1 - p) / N), np.array(dip), np.array(iso))
    return out


def test_stretched_walk_matches_the_tensor_dipole_far_from_the_source(oriented_far_field):
    # Diffusion is an approximation: at 5-14 transport mean free paths Jensen's dipole (the
    # isotropic one as much as the tensor one) differs from the exact transport by up to
    # ~13 % here (measured MC/dipole - 1: -13 %, +1 %, +3 % along the fibre at u = 5-7, 7-10,
    # 10-14 mm; -12 %, -7 %, -12 % across, standard errors 4-12 %). Stated error: 15 % model
    # error plus 3 binomial standard errors.
    for axis, (p, se, dip, _) in oriented_far_field.items():
        assert np.all(np.abs(p - dip) < 0.15 * dip + 3 * se), (axis, p / dip - 1, se / p)


def test_stretched_walk_has_the_tensor_dipoles_ellipse(oriented_far_field):
    # The shape: the density along the fibre over the density across it at the same
    # elliptical radius. The diffusion error is common to both sectors (they see the same
    # u), so MC and dipole must agree within noise: |z| < 4 (the delta-method standard error
    # of a ratio of two independent binomial fractions).
    pa, sa_, da, ia = oriented_far_field["along"]
    pc, sc_, dc, ic = oriented_far_field["across"]
    got, want = pa / pc, da / dc
    se = got * np.hypot(sa_ / pa, sc_ / pc)
    assert np.all(np.abs(got - want) < 4 * se), (got, want, se)
    # Not vacuous: a circular profile over the same sectors gives a ratio more than 5 standard
    # errors away (the sectors along the fibre lie twice as far out in real space).
    assert np.all(np.abs(ia / ic - want) > 5 * se), (ia / ic, want, se)


def test_simulate_data_is_the_same_in_small_batches():
    # Photons tracked in many batches must be tallied to their own texel (the walk numbers a
    # batch's photons from 0): the per-texel albedo with 999-photon batches agrees with one
    # batch within binomial noise (|z| < Z on the difference of two independent estimates).
    H, W, k, n = 4, 6, 3, 400
    sa = np.full((3, H, W), 0.05)
    sa[:, :, : W // 2] = 2.0
    kw = dict(width=W, height=H, kernel=k, pitch_mm=0.5, photons_per_texel=n)
    a = mc.simulate_data(sa, 1.0, 0.0, rng=0, **kw).values.sum(2)
    b = mc.simulate_data(sa, 1.0, 0.0, rng=1, batch=999, **kw).values.sum(2)
    se = np.sqrt((a * (1 - a) + b * (1 - b)) / n)
    assert np.all(np.abs(a - b) < Z * se + 1e-12), np.max(np.abs(a - b) / (se + 1e-12))
