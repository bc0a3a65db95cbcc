"""Oriented scattering: the tensor dipole, its footprint, reciprocal tensor mixing, recipes."""

import numpy as np
import pytest

from gensss.data import offsets
from gensss.synth import anisotropy as an
from gensss.synth import recipes as R
from gensss.synth.dipole import (
    JENSEN_COEFFICIENTS,
    MODELS,
    diffuse_reflectance,
    eval_profile,
    profile_params,
    tensor_reflectance,
)
from gensss.synth.footprint import (
    centre_integral,
    centre_integral_stretched,
    map_fields,
    texel_integrals,
)
from gensss.synth.material import MIXINGS, MaterialMaps, synthesize

SA, SS, ETA = 0.02, 1.5, 1.4
D = 1.0 / (3 * (SA + SS))


def test_tensor_dipole_isotropic_limit_is_jensen():
    m = JENSEN_COEFFICIENTS["marble"]
    r = np.linspace(0.0, 8.0, 33)
    for th in (0.0, 0.7):
        x, y = r * np.cos(th), r * np.sin(th)
        got = tensor_reflectance(x[None], y[None], np.array(m["sigma_a"])[:, None],
                                 np.array(m["sigma_s"])[:, None], 1.5)
        want = diffuse_reflectance(r[None], np.array(m["sigma_a"])[:, None],
                                   np.array(m["sigma_s"])[:, None], 1.5)
        np.testing.assert_allclose(got, want, rtol=1e-12)


def test_tensor_dipole_with_dz_d_is_the_stretched_jensen_profile():
    # R(d) = (D / sqrt(D1 D2)) R_J(|diag(sqrt(D/D1), sqrt(D/D2)) R_theta^T d|), D1 D2 != D^2.
    g = np.random.default_rng(0)
    x, y = g.uniform(-4, 4, (2, 200))
    D1, D2, th = 3.0 * D, 0.7 * D, 0.4
    got = tensor_reflectance(x, y, SA, SS, ETA, D1=D1, D2=D2, theta=th)
    u = x * np.cos(th) + y * np.sin(th)
    v = -x * np.sin(th) + y * np.cos(th)
    r = np.hypot(u * np.sqrt(D / D1), v * np.sqrt(D / D2))
    want = D / np.sqrt(D1 * D2) * diffuse_reflectance(r, SA, SS, ETA)
    np.testing.assert_allclose(got, want, rtol=1e-12)
    # With sqrt(D1 D2) = D this is the log-stretch form the lab synthesizes.
    c, s = an.log_stretch(D1 / D2, th)
    got = tensor_reflectance(x, y, SA, SS, ETA, D1=np.sqrt(D1 / D2) * D,
                             D2=np.sqrt(D2 / D1) * D, theta=th)
    want = diffuse_reflectance(np.sqrt(an.stretched_r2(c, s, x, y)), SA, SS, ETA)
    np.testing.assert_allclose(got, want, rtol=1e-12)


def test_tensor_dipole_isolines_are_ellipses_and_total_depends_on_dz_only():
    D1, D2, Dz, th = 4.0 * D, 0.5 * D, 1.3 * D, -0.9
    t = np.linspace(0.1, 5.0, 20)
    along = tensor_reflectance(t * np.sqrt(D1) * np.cos(th), t * np.sqrt(D1) * np.sin(th),
                               SA, SS, ETA, D1=D1, D2=D2, theta=th, Dz=Dz)
    across = tensor_reflectance(-t * np.sqrt(D2) * np.sin(th), t * np.sqrt(D2) * np.cos(th),
                                SA, SS, ETA, D1=D1, D2=D2, theta=th, Dz=Dz)
    np.testing.assert_allclose(along, across, rtol=1e-12)
    # Integral over the plane, in polar coordinates of u = D^{-1/2} d (Gauss-Legendre in
    # rho^(1/2) to 60 diffusion lengths): alpha'/2 sum_j exp(-kappa z_j / sqrt(Dz)), for any
    # D1, D2 (closed form of the u-integral; 1e-6 is the quadrature's accuracy).
    xg, wg = np.polynomial.legendre.leggauss(400)
    smax = np.sqrt(60 / np.sqrt(SA))
    sq = 0.5 * smax * (xg + 1)
    rho, wr = sq * sq, 0.5 * smax * wg * 2 * sq
    phi = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    for d1, d2 in ((D1, D2), (D, D), (0.3 * D, 2 * D)):
        ux, uy = rho[:, None] * np.cos(phi), rho[:, None] * np.sin(phi)
        x = np.sqrt(d1) * (ux * np.cos(th)) - np.sqrt(d2) * (uy * np.sin(th))
        y = np.sqrt(d1) * (ux * np.sin(th)) + np.sqrt(d2) * (uy * np.cos(th))
        f = tensor_reflectance(x, y, SA, SS, ETA, D1=d1, D2=d2, theta=th, Dz=Dz)
        tot = np.sqrt(d1 * d2) * ((f * rho[:, None]).mean(1) * 2 * np.pi * wr).sum()
        from gensss.synth.dipole import boundary_A
        A = boundary_A(ETA)
        zr, zv = 3 * Dz, 3 * Dz + 4 * A * Dz
        want = 0.5 * SS / (SA + SS) * (np.exp(-np.sqrt(SA) * zr / np.sqrt(Dz))
                                       + np.exp(-np.sqrt(SA) * zv / np.sqrt(Dz)))
        assert tot == pytest.approx(want, rel=1e-6)


def test_log_stretch_parametrization():
    c, s = an.log_stretch(4.0, 0.3)
    c2, s2 = an.log_stretch(4.0, 0.3 + np.pi)      # theta and theta + pi: the same fibre
    np.testing.assert_allclose([c, s], [c2, s2], atol=1e-15)
    ratio, th = an.ratio_theta(c, s)
    assert ratio == pytest.approx(4.0) and th == pytest.approx(0.3)
    m = an.stretch_matrix(c, s, 1.0)
    M = np.array([[m[0], m[1]], [m[1], m[2]]])
    assert np.linalg.det(M) == pytest.approx(1.0)
    w, v = np.linalg.eigh(M)
    np.testing.assert_allclose(w, [0.5, 2.0])        # D1/D = sqrt(ratio), D2/D = 1/sqrt
    assert abs(abs(v[:, 1] @ [np.cos(0.3), np.sin(0.3)]) - 1) < 1e-12
    h = an.stretch_matrix(c, s, -0.5)
    Hm = np.array([[h[0], h[1]], [h[1], h[2]]])
    np.testing.assert_allclose(Hm @ Hm @ M, np.eye(2), atol=1e-12)
    d = np.array([0.7, -1.1])
    assert an.stretched_r2(c, s, *d) == pytest.approx(d @ np.linalg.solve(M, d))
    with pytest.raises(ValueError, match="ratio"):
        an.log_stretch(0.0, 0.0)


def _reference(sa, ss, eta, k, pitch, ratio, th, n=40):
    """40 x 40 Gauss-Legendre per texel of the closed-form tensor dipole (Dz = D)."""
    x, w = np.polynomial.legendre.leggauss(n)
    x, w = x / 2 * pitch, w / 2 * pitch
    X, Y = np.meshgrid(x, x)
    Wt = np.outer(w, w)
    Dm = 1 / (3 * (sa + ss))
    D1, D2 = Dm * np.sqrt(ratio), Dm / np.sqrt(ratio)
    return np.stack([(tensor_reflectance((X + dx)[None], (Y + dy)[None], sa[:, None, None],
                                         ss[:, None, None], eta, D1=D1[:, None, None],
                                         D2=D2[:, None, None], theta=th) * Wt).sum((1, 2))
                     for dy, dx in offsets(k) * pitch], 1)


@pytest.mark.parametrize("pitch", [0.1, 0.5])
@pytest.mark.parametrize("ratio, th", [(3.0, 0.5), (5.0, -1.2)])
def test_elliptical_footprint_matches_tensor_dipole_reference(pitch, ratio, th):
    m = JENSEN_COEFFICIENTS["marble"]
    sa, ss = np.array(m["sigma_a"]), np.array(m["sigma_s"])
    p = profile_params(sa, ss, np.array(1.5))
    k = 13
    got = texel_integrals(p, k, pitch, stretch=an.log_stretch(ratio, th))
    ref = _reference(sa, ss, 1.5, k, pitch, ratio, th)
    rho = np.abs(offsets(k)).max(1)
    # Centre: closed-form disc integral along the parallelogram's edges (16 nodes each):
    # 1e-8; near rings (orders >= 3): 2e-3 (the ellipse's short axis is sqrt(ratio) times
    # steeper than the radial profile the orders were chosen for); far out 2e-2; sums 1e-3.
    np.testing.assert_allclose(got[:, rho == 0], ref[:, rho == 0], rtol=1e-8)
    np.testing.assert_allclose(got[:, rho <= 4], ref[:, rho <= 4], rtol=2e-3)
    np.testing.assert_allclose(got, ref, rtol=2e-2)
    np.testing.assert_allclose(got.sum(1), ref.sum(1), rtol=1e-3)


@pytest.mark.parametrize("model", MODELS)
def test_stretched_centre_reduces_to_the_radial_one(model):
    m = JENSEN_COEFFICIENTS["skin1"]
    p = profile_params(np.array(m["sigma_a"]), np.array(m["sigma_s"]), np.array(1.3), model)
    for pitch in (0.05, 0.4, 2.0):
        got = centre_integral_stretched(p, pitch, np.zeros(3), np.zeros(3))
        np.testing.assert_allclose(got, centre_integral(p, pitch), rtol=1e-10)
    # Rotating the fibre by 90 degrees maps the square to itself: same centre integral.
    a = centre_integral_stretched(p, 0.4, *(np.full(3, v) for v in an.log_stretch(4, 0.2)))
    b = centre_integral_stretched(p, 0.4, *(np.full(3, v) for v in an.log_stretch(
        4, 0.2 + np.pi / 2)))
    np.testing.assert_allclose(a, b, rtol=1e-12)
    # The better dipole's fluence term goes through the same closed form: check one texel
    # against brute force.
    x, w = np.polynomial.legendre.leggauss(60)
    X, Y = np.meshgrid(0.2 * x, 0.2 * x)
    c, s = an.log_stretch(4, 0.2)
    r2 = an.stretched_r2(c, s, X, Y)
    ref = (eval_profile(map_fields(p, lambda v: v[:, None, None]), r2[None])
           * np.outer(w, w) * 0.04).sum((1, 2))
    np.testing.assert_allclose(a, ref, rtol=1e-7)


def _oriented_maps(H=10, W=11, rng=0):
    g = np.random.default_rng(rng)
    sa = np.exp(g.uniform(np.log(0.005), np.log(0.5), (3, H, W)))
    ss = g.uniform(0.5, 3.0, (3, H, W))
    eta = g.uniform(1.2, 1.6, (H, W))
    vein = (g.random((H, W)) > 0.8).astype(float)
    stretch = np.stack(an.log_stretch(g.uniform(1.0, 6.0, (H, W)),
                                      g.uniform(0, np.pi, (H, W))))
    return MaterialMaps(sa, ss, eta, vein, tau=[0.5, 1.0, 2.0], stretch=stretch)


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("mixing", MIXINGS)
def test_heterogeneous_oriented_data_are_reciprocal(mixing, model):
    # Random orientation and ratio per texel: the pair's tensor is the log-Euclidean mean of
    # the endpoints' (or along the segment), symmetric in (x_i, x_o), so R(x_i, x_o) =
    # R(x_o, x_i) to float64 round-off. Tolerance 1e-10 of the peak: run alone the two agree
    # to 1e-16 of it, but in one make test worker (after other test files) 22 of 36,300
    # entries differed by up to 1.7e-12 of the peak (not reproduced alone, with other thread
    # counts or heap states; most likely a summation order in the quadrature's BLAS
    # products, amplified by the dipole's real-minus-virtual difference). A pair rule that
    # is not reciprocal differs by percent, like the > 10 % the orientation makes below.
    maps = _oriented_maps()
    d = synthesize(maps, 7, 0.4, mixing=mixing, model=model)
    assert d.meta["rows_capped"] == 0 and d.meta["anisotropic"]
    f = d.to_full()
    np.testing.assert_allclose(f, f.transpose(0, 2, 1), rtol=0, atol=1e-10 * f.max())
    # ... and the orientation matters (not vacuous): the isotropic data differ by > 10 %.
    iso = MaterialMaps(maps.sigma_a, maps.sigma_s, maps.eta, maps.vein, maps.tau)
    e = synthesize(iso, 7, 0.4, mixing=mixing, model=model).values
    big = e > 1e-3 * e.max()
    assert np.median(np.abs(d.values[big] / e[big] - 1)) > 0.1


def test_mixing_averages_tensors_not_angles():
    # Left half fibres at 0 deg, right half at 90 deg, same ratio: the log-Euclidean mean of
    # a pair across the boundary is isotropic (c, s average to 0), while averaging the angles
    # (45 deg) would give an ellipse along the diagonal.
    H, W, k = 7, 8, 5
    th = np.where(np.arange(W) < 4, 0.0, np.pi / 2)[None, :] * np.ones((H, 1))
    st = np.stack(an.log_stretch(np.full((H, W), 4.0), th))
    sa, ss = np.full((3, H, W), SA), np.full((3, H, W), SS)
    d = synthesize(MaterialMaps(sa, ss, ETA, stretch=st), k, 0.5)
    iso = synthesize(MaterialMaps(sa, ss, ETA), k, 0.5)
    i = 3 * W + 3                         # x = 3: last texel of the 0-degree half
    j = (k // 2) * k + k // 2 + 1         # d = (0, +1): its partner is in the 90-degree half
    np.testing.assert_allclose(d.values[:, i, j], iso.values[:, i, j], rtol=1e-12)


def test_homogeneous_oriented_synthesis_matches_kernel():
    H = W = 9
    k = 9
    c, s = an.log_stretch(4.0, 0.4)
    st = np.stack([np.full((H, W), c), np.full((H, W), s)])
    m = MaterialMaps(np.full((3, H, W), SA), np.full((3, H, W), SS), ETA, stretch=st)
    d = synthesize(m, k, 0.5)
    want = texel_integrals(profile_params(np.full(3, SA), np.full(3, SS), np.float64(ETA)), k,
                           0.5, stretch=(c, s))
    np.testing.assert_allclose(d.values[:, (H // 2) * W + W // 2], want, rtol=1e-12)
    with pytest.raises(ValueError, match="stretch"):
        MaterialMaps(m.sigma_a, m.sigma_s, ETA, stretch=np.zeros((2, 3, 3)))


ANISOTROPIC = {"jade", "chessboard_4x4", "veined_marble", "marble_closeup"}


@pytest.mark.parametrize("name", R.list_materials())
def test_recipes_state_their_structures(name):
    r = R.recipe(name)
    assert isinstance(r.spec.get("structure"), list) and len(r.spec["structure"]) >= 2
    m = R.material_maps(r, "smoke")
    if name in ANISOTROPIC:
        ratio, th = an.ratio_theta(*m.stretch)
        assert ratio.max() > 1.3 and np.ptp(th) > 0.2       # oriented, and the axis varies
        assert any(s.startswith("anisotropy") for s in r.spec["structure"])
    else:
        assert m.stretch is None


def test_veined_marble_fibres_follow_the_veins():
    m = R.material_maps(R.recipe("veined_marble"), "standard")
    _, th = an.ratio_theta(*m.stretch)
    # Along a vein the mask's gradient is across it: the fibre direction should be nearly
    # perpendicular to grad(vein mask) where the mask changes (median |cos| < 0.35).
    import scipy.ndimage as ndi
    v = ndi.gaussian_filter(m.vein, 1.0)
    gy, gx = np.gradient(v)
    g = np.hypot(gx, gy)
    sel = g > np.quantile(g, 0.9)
    cos = np.abs(np.cos(th[sel]) * gx[sel] + np.sin(th[sel]) * gy[sel]) / g[sel]
    assert np.median(cos) < 0.35


def _bad(tmp_path, name, edit):
    src = (R.MATERIALS_DIR / f"{name}.toml").read_text()
    p = tmp_path / f"{name}.toml"
    p.write_text(edit(src))
    return p


@pytest.mark.parametrize("name, edit, key", [
    ("jade", lambda s: s.replace("[anisotropy]", "[anisotropy]\nswirl = 1"), "anisotropy.swirl"),
    ("jade", lambda s: s.replace('field = "noise"', 'field = "spiral"'), "anisotropy.field"),
    ("jade", lambda s: s.replace("anisotropy = 3.0", "anisotropy = 0.5"),
     "materials.jade.anisotropy"),
    ("jade", lambda s: s.replace("[anisotropy]", "[unused]"), "unused"),
    ("veined_marble", lambda s: s.replace("[anisotropy]\n", "[nope]\n"), "nope"),
    ("chessboard_4x4", lambda s: s.replace('anisotropy = 5.0', 'anisotropy = "5"'),
     "materials.red_onyx.anisotropy"),
    ("yellow_wax", lambda s: s + '\n[anisotropy]\nfield = "fixed"\n', "anisotropy"),
    ("jade", lambda s: s.replace('structure = [', 'structure = [1, ').replace(
        'anisotropy: fibrous', 'x'), "structure"),
])
def test_bad_anisotropy_names_file_and_key(tmp_path, name, edit, key):
    p = _bad(tmp_path, name, edit)
    with pytest.raises(R.RecipeError) as e:
        R.parse_recipe(p)
    assert str(p) in str(e.value) and f"'{key}'" in str(e.value)


def test_missing_fibre_table_is_named(tmp_path):
    p = _bad(tmp_path, "jade", lambda s: s.replace("[anisotropy]", "[anisotropy_x]"))
    with pytest.raises(R.RecipeError, match="anisotropy_x"):
        R.parse_recipe(p)
    src = (R.MATERIALS_DIR / "jade.toml").read_text()
    a, b = src.index("[anisotropy]"), src.index("[veins]")
    p = tmp_path / "jade.toml"
    p.write_text(src[:a] + src[b:])
    with pytest.raises(R.RecipeError, match="'anisotropy': missing"):
        R.parse_recipe(p)
