"""The fresnel_area emitter: radiance ∝ 1 − F(cos θ_o, η), normalised so the emitted power
is the exitance B."""

import numpy as np
import pytest

pytest.importorskip("mitsuba")

pytestmark = pytest.mark.mitsuba


def _fresnel(mu, eta):
    """Unpolarised dielectric reflectance for light arriving from outside (index 1) at an
    interface of index eta; mu = cos θ_i. Written out here, independent of Mitsuba."""
    st = np.sqrt(np.maximum(0.0, 1 - mu ** 2)) / eta
    ct = np.sqrt(1 - st ** 2)
    rs = (mu - eta * ct) / (mu + eta * ct)
    rp = (eta * mu - ct) / (eta * mu + ct)
    return 0.5 * (rs ** 2 + rp ** 2)


@pytest.mark.parametrize("eta", [1.0, 1.33, 1.66])
def test_normalisation_constant(eta):
    from gensss.render.emitter import hemispherical_transmittance
    from gensss.render.variants import use

    mi = use()
    x, w = np.polynomial.legendre.leggauss(200)
    mu = 0.5 * (x + 1)
    ref = np.sum(0.5 * w * 2 * (1 - _fresnel(mu, eta)) * mu)
    # 64 Gauss-Legendre nodes of a smooth integrand against 200: agree to 1e-6.
    assert abs(hemispherical_transmittance(mi, eta) - ref) < 1e-6


def test_emitted_power_is_B():
    """Integrate the emitter's radiance over the hemisphere: ∫ L cos θ dω = B = 1, and the
    radiance falls towards grazing angles as 1 − F does."""
    from gensss.render.emitter import emitter_dict
    from gensss.render.objects import make_object
    from gensss.render.pipeline import _mesh
    from gensss.render.variants import use

    mi = use("llvm_ad_rgb")
    m = make_object({"shape": "plane", "position": [0, 0, 0], "rotate_z": 0.0}, (8, 8))
    L = np.full((8, 8, 3), 1 / np.pi, np.float32)
    tex = {"type": "bitmap", "data": mi.TensorXf(L), "raw": True}
    em = mi.load_dict(emitter_dict(mi, tex, 1.5))
    shape = _mesh(mi, "o", m.P, m.F, m.N, m.UV, bsdf=mi.load_dict({"type": "diffuse"}),
                  emitter=em)
    # A spot too: a scene whose only emitter has sampling weight 0 has nothing to sample.
    scene = mi.load_dict({"type": "scene", "o": shape, "spot": {"type": "spot"}})
    x, w = np.polynomial.legendre.leggauss(96)
    mu = 0.5 * (x + 1)
    n = mu.size
    si = shape.eval_parameterization(mi.Point2f(np.full(n, 0.5, np.float32),
                                                np.full(n, 0.5, np.float32)))
    si.wi = mi.Vector3f(np.sqrt(1 - mu ** 2).astype(np.float32), np.zeros(n, np.float32),
                        mu.astype(np.float32))
    rad = np.array(em.eval(si, True))[0]
    del scene
    power = 2 * np.pi * np.sum(0.5 * w * rad * mu)
    # Quadrature of a smooth integrand; float32 radiance: 1e-5.
    assert abs(power - 1.0) < 1e-5
    assert rad[-1] > rad[0]          # normal exit brighter than grazing


def test_texture_area_renders_what_mitsubas_area_renders():
    """``texture_area`` (the object's emitter without fresnel_out) is Mitsuba's ``area``
    called through the wrapper: the same image, seen by the camera and in the floor's
    reflection, to float32 rounding (the JIT may order the same arithmetic otherwise: after
    other tests' kernels 10 % of the values differed, by 5e-7 relative at most)."""
    from gensss.render.emitter import texture_dict
    from gensss.render.objects import make_object
    from gensss.render.pipeline import _mesh
    from gensss.render.variants import use

    mi = use("llvm_ad_rgb")
    m = make_object({"shape": "sphere", "tessellation": [48, 24]}, (16, 8))
    L = np.random.default_rng(0).random((8, 16, 3)).astype(np.float32)
    images = []
    for em in (texture_dict(mi, {"type": "bitmap", "data": mi.TensorXf(L), "raw": True}),
               {"type": "area", "sampling_weight": 0.0,
                "radiance": {"type": "bitmap", "data": mi.TensorXf(L), "raw": True}}):
        shape = _mesh(mi, "o", m.P, m.F, m.N, m.UV, bsdf=mi.load_dict({"type": "diffuse"}),
                      emitter=mi.load_dict(em))
        scene = mi.load_dict({
            "type": "scene", "o": shape, "spot": {"type": "point", "position": [3, -3, 4]},
            "floor": {"type": "rectangle", "to_world": mi.ScalarTransform4f().scale([4, 4, 1])},
            "integrator": {"type": "path", "max_depth": 3},
            "sensor": {"type": "perspective", "fov": 40, "to_world":
                       mi.ScalarTransform4f().look_at(origin=[0, -5, 2.5], target=[0, 0, 1],
                                                      up=[0, 0, 1]),
                       "film": {"type": "hdrfilm", "width": 24, "height": 24},
                       "sampler": {"type": "independent", "sample_count": 4}}})
        images.append(np.array(mi.render(scene, seed=3)))
    assert images[1].max() > 0
    np.testing.assert_allclose(images[0], images[1], rtol=1e-5, atol=1e-7)


def test_fresnel_out_renders_in_either_variant(mi_variant):
    """Every shipped scene declares fresnel_out, and scalar_rgb (the fallback without LLVM)
    crashed in the Fresnel emitter's pdf (a segmentation fault, Mitsuba 3.9.1): with sampling
    weight 0 the pdf is 0 by definition, and both variants render."""
    from gensss.render import irradiance, load_scene, render_with
    from gensss.render.variants import use
    from gensss.synth import load_material

    data = load_material("jade", "smoke")
    sc = load_scene("sphere").with_effects(["fresnel_out"])
    r = render_with(data, irradiance(sc, data, variant=mi_variant), size=(8, 8))
    assert np.isfinite(r.image).all() and r.image.max() > 0
    assert r.log.plugins["fresnel_area"] == 1
    if mi_variant == "scalar_rgb":
        use("llvm_ad_rgb")  # the variant the other tests expect
