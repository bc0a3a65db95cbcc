"""Each effect is a switch: declared, it runs and changes the result; undeclared, it costs
nothing. The renderer's own record (RenderLog) proves what ran; no test reads a timing."""

import numpy as np
import pytest

pytest.importorskip("mitsuba")

from gensss.render import EFFECTS, irradiance, load_scene, render_with  # noqa: E402

pytestmark = pytest.mark.mitsuba
SIZE = (16, 16)


@pytest.fixture(scope="module")
def jade():
    from gensss.synth import load_material

    return load_material("jade", "smoke")


@pytest.fixture(scope="module")
def runs(jade):
    """The sphere with no effect, with each single effect, and with all of them."""
    sc = load_scene("sphere").replace(indirect_spp=4)
    out = {}
    for name, eff in [("none", [])] + [(e, [e]) for e in EFFECTS] + [("all", list(EFFECTS))]:
        s = sc.with_effects(eff)
        irr = irradiance(s, jade)
        out[name] = render_with(jade, irr, size=SIZE)
    return out


def test_nothing_declared_costs_nothing(runs):
    log = runs["none"].log
    assert log.shadow_rays == 0 and log.indirect_rays == 0
    assert log.indirect_max_depth is None and log.max_depth == 2
    for p in ("fresnel_area", "roughplastic"):
        assert log.plugins[p] == 0
    # One path integrator (the final image's) and none for texel-point paths.
    assert log.plugins["path"] == 1 and log.plugins["independent"] == 1


@pytest.mark.parametrize("effect", EFFECTS)
def test_each_effect_runs_only_its_own_work(runs, effect):
    log, base = runs[effect].log, runs["none"].log
    assert log.effects == (effect,)
    lit = int((runs["none"].irradiance.E_direct[0] > 0).sum())
    assert log.shadow_rays == (lit if effect == "shadowing" else 0)
    n_valid = int(runs[effect].irradiance.valid.sum())
    assert log.indirect_rays == (4 * n_valid if effect == "indirect" else 0)
    assert log.max_depth == (5 if effect == "indirect" else 2)
    assert log.plugins["fresnel_area"] == (effect == "fresnel_out")
    assert log.plugins["texture_area"] == (effect != "fresnel_out")  # the same, unweighted
    # roughplastic: once in the irradiance scene (the object occludes and reflects) and once
    # in the final image.
    assert log.plugins["roughplastic"] == (2 if effect == "specular" else 0)
    assert log.plugins["path"] == base.plugins["path"] + (effect == "indirect")


def test_all_effects_logged(runs):
    log = runs["all"].log
    assert log.effects == EFFECTS
    assert log.shadow_rays > 0 and log.indirect_rays > 0 and log.max_depth == 5
    assert log.plugins["fresnel_area"] == 1 and log.plugins["roughplastic"] == 2
    assert set(log.seconds) == {"irradiance", "transport", "final"}


def test_fresnel_in_weights_the_incident_light(runs):
    """E with fresnel_in is E·(1 − F(cos θ_i, η)): smaller wherever lit, by at least the
    normal-incidence reflectance ((η−1)/(η+1))² of η = 1.66 (6 %), minus float32 rounding."""
    e0 = runs["none"].irradiance.E_direct
    e1 = runs["fresnel_in"].irradiance.E_direct
    lit = e0 > 0
    ratio = e1[lit] / e0[lit]
    f0 = ((1.66 - 1) / (1.66 + 1)) ** 2
    assert ratio.max() <= 1 - f0 + 1e-5 and ratio.min() >= 0


def test_indirect_adds_light_from_the_floor(runs):
    irr = runs["indirect"].irradiance
    assert (irr.E_indirect >= 0).all() and irr.E_indirect.max() > 0
    assert (runs["none"].irradiance.E_indirect == 0).all()
    # The floor lights the lower half of the sphere (surface points below the centre z = 1)
    # more than the upper half.
    z = irr.points[2]
    assert irr.E_indirect[0][z < 0.5].mean() > irr.E_indirect[0][z > 1.5].mean()


def test_specular_reflects_the_spot(jade):
    """With B = 0 the object is black unless its interface reflects the spot."""
    sc = load_scene("sphere")
    spec = render_with(jade, irradiance(sc.with_effects(["specular"]), jade), size=(32, 32),
                       B=np.zeros((3,) + irradiance(sc.with_effects([]), jade).area.shape))
    plain = render_with(jade, irradiance(sc.with_effects([]), jade), size=(32, 32),
                        B=np.zeros_like(spec.B))
    obj = plain.image.sum(-1) == 0
    assert spec.image.max() > plain.image[obj].max() + 0.1


def test_glow_lights_the_floor_even_at_max_depth_2(runs, jade):
    """Mitsuba treats the object's exitance as an emitter, so its glow on the floor is found
    by BSDF sampling at max_depth 2: the floor next to the object brightens with B."""
    r = runs["none"]
    dark = render_with(jade, r.irradiance, size=SIZE, B=np.zeros_like(r.B))
    assert r.log.max_depth == 2
    assert r.image.sum() > dark.image.sum()


def test_shadowing_matters_on_the_torus():
    """Self-occlusion: with shadow rays, some texels the light faces lie in the torus's own
    shadow (E = 0); without them they are lit."""
    sc = load_scene("torus")
    geo = (48, 48, 11, 0.85)
    with_s = irradiance(sc.with_effects(["shadowing"]), geometry=geo)
    without = irradiance(sc.with_effects([]), geometry=geo)
    faced = without.E_direct[0] > 0
    shadowed = faced & (with_s.E_direct[0] == 0)
    assert shadowed.sum() > 0.05 * faced.sum()
    both = faced & ~shadowed
    np.testing.assert_array_equal(with_s.E_direct[:, both], without.E_direct[:, both])
    assert with_s.log.shadow_rays == int(faced.sum()) and without.log.shadow_rays == 0


def test_specular_is_a_ggx_lobe_built_once():
    """``interface.alpha`` is a GGX roughness (scene files and docs say so): Mitsuba's
    roughplastic defaults to Beckmann, whose exp(-tan^2 / alpha^2) tail left the plane's
    highlight at 4e-16 (GGX: 8e-4). The BSDF is loaded once per setting: built twice a frame
    it cost 2 x 48 ms, most of what `specular` seemed to cost."""
    from gensss.render import use
    from gensss.render.pipeline import RenderLog, _interface_bsdf

    mi = use(None)
    sc = load_scene("plane").with_effects(["specular"])
    log = RenderLog(variant=mi.variant(), effects=sc.effects)
    a = _interface_bsdf(mi, sc, 1.5, log)
    assert "ggx" in str(a).lower() and f"{sc.interface['alpha']}" in str(a)
    assert _interface_bsdf(mi, sc, 1.5, log) is a and _interface_bsdf(mi, sc, 1.3, log) is not a
    assert log.plugins["roughplastic"] == 3  # (the record still counts each use)
    assert "diffuse" in str(_interface_bsdf(mi, sc.with_effects([]), 1.5, log)).lower()
