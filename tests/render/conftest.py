"""Fixtures per Mitsuba variant; a variant missing (or broken) here skips its tests."""

import pytest

VARIANTS = ("scalar_rgb", "llvm_ad_rgb")


@pytest.fixture(params=VARIANTS)
def mi_variant(request):
    pytest.importorskip("mitsuba")
    from gensss.render import variants

    name = request.param
    if not variants.available(name):
        pytest.skip(f"Mitsuba variant {name} is not usable on this machine")
    return name


def homogeneous(width=24, height=20, kernel=7, albedo=(0.8, 0.5, 0.3), pitch_mm=1.0,
                eta=1.4):
    """A homogeneous sample: every texel has the same radial profile (rows sum to
    ``albedo`` away from the edges; responses leaving the sample are 0)."""
    import numpy as np

    import gensss as gs

    r = gs.data.radius(kernel)
    prof = np.exp(-r / 1.5)
    prof /= prof.sum()
    v = np.asarray(albedo)[:, None, None] * np.broadcast_to(prof, (3, width * height,
                                                                   kernel * kernel))
    d = gs.ScatteringData(np.ascontiguousarray(v), width=width, height=height, kernel=kernel)
    mask = gs.data.exit_inside(width, height, kernel)
    return gs.ScatteringData(d.values * mask[None], width=width, height=height, kernel=kernel,
                             pitch_mm=pitch_mm, name="homogeneous",
                             meta={"materials": {"m": {"eta": eta}}})


@pytest.fixture
def homog():
    return homogeneous()


# A user's own Mitsuba 3 scene (tests/render/test_user_scene.py, test_command.py)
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
    """A Mitsuba XML scene of one's own (scene.xml, with its mesh blob.ply beside): a camera,
    a spot, a floor, the translucent sphere mesh "blob" with uvs, a sphere primitive "ball"."""
    pytest.importorskip("mitsuba")
    from gensss.render import use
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
