"""A representation inside the user's own Mitsuba 3 scene (a dict or an XML file)."""

import numpy as np
import pytest

pytest.importorskip("mitsuba")

from conftest import homogeneous  # noqa: E402

from gensss.render import render_in_scene, use  # noqa: E402

pytestmark = pytest.mark.mitsuba

XML = """<scene version="3.0.0">
  <integrator type="path"><integer name="max_depth" value="3"/></integrator>
  <sensor type="perspective">
    <float name="fov" value="35"/>
    <transform name="to_world">
      <lookat origin="0, -6, 3" target="0, 0, 1" up="0, 0, 1"/>
    </transform>
    <sampler type="independent"><integer name="sample_count" value="8"/></sampler>
    <film type="hdrfilm"><integer name="width" value="24"/><integer name="height" value="24"/>
    </film>
  </sensor>
  <emitter type="spot">
    <rgb name="intensity" value="40"/>
    <float name="cutoff_angle" value="30"/>
    <transform name="to_world"><lookat origin="-2, -3, 5" target="0, 0, 1" up="0, 0, 1"/>
    </transform>
  </emitter>
  <shape type="rectangle">
    <transform name="to_world"><scale value="6"/></transform>
  </shape>
  <shape type="ply" id="blob">
    <string name="filename" value="{ply}"/>
    <bsdf type="roughplastic"><rgb name="diffuse_reflectance" value="0"/></bsdf>
  </shape>
  <shape type="sphere" id="ball">
    <point name="center" x="2" y="1" z="0.5"/><float name="radius" value="0.5"/>
  </shape>
</scene>
"""


@pytest.fixture
def user_scene(tmp_path):
    from gensss.render.objects import make_object
    from gensss.render.pipeline import _mesh

    mi = use("llvm_ad_rgb")
    m = make_object({"shape": "sphere", "tessellation": [64, 32], "rotate_z": 0.0,
                     "position": [0.0, 0.0, 0.0]})
    ply = tmp_path / "blob.ply"
    _mesh(mi, "blob", m.P, m.F, m.N, m.UV).write_ply(str(ply))
    xml = tmp_path / "scene.xml"
    xml.write_text(XML.format(ply=ply))
    return xml


def test_xml_scene(user_scene):
    data = homogeneous(width=24, height=16, kernel=5)
    r = render_in_scene(data, user_scene, "blob", seed=1)
    assert r.image.shape == (24, 24, 3) and np.isfinite(r.image).all()
    assert (r.image >= 0).all() and r.image.max() > 0
    assert r.log.shadow_rays > 0 and r.log.plugins["area"] == 1
    assert np.isfinite(r.B).all() and (r.B >= 0).all()
    out, into = (r.B * r.area).sum(axis=(1, 2)), (r.E * r.area).sum(axis=(1, 2))
    assert (out <= into).all() and (into > 0).all()
    # The exitance reaches the image: a material of half the albedo, same seed, is darker
    # exactly where the object glows (and the floor it lights), nowhere brighter.
    dim = render_in_scene(homogeneous(width=24, height=16, kernel=5, albedo=(0.4, 0.25, 0.15)),
                          user_scene, "blob", seed=1)
    np.testing.assert_allclose(dim.B, 0.5 * r.B, rtol=1e-12)
    assert (dim.image <= r.image + 1e-6).all() and dim.image.sum() < 0.9 * r.image.sum()


def test_errors(user_scene):
    data = homogeneous(width=24, height=16, kernel=5)
    with pytest.raises(ValueError, match="no element with id 'nope'"):
        render_in_scene(data, user_scene, "nope")
    with pytest.raises(ValueError, match="no texture coordinates"):
        render_in_scene(data, user_scene, "ball")
    with pytest.raises(FileNotFoundError, match="no Mitsuba scene file"):
        render_in_scene(data, user_scene.with_name("missing.xml"), "blob")
