"""Small data sets for the tests (importable as ``from gensss_testing import make_data``)."""

from __future__ import annotations

import numpy as np

import gensss as gs


def make_data(width=9, height=8, kernel=5, *, rng=0, dtype=np.float64, rank=None, name="t"):
    """A small non-negative data set: an albedo map times a radial profile, plus a little
    heterogeneity, with zeros where x_o leaves the sample."""
    g = np.random.default_rng(rng)
    N, D = width * height, kernel * kernel
    r = gs.data.radius(kernel)
    prof = np.exp(-r) / np.exp(-r).sum()
    alb = 0.3 + 0.6 * g.random((3, N))
    v = alb[:, :, None] * prof[None, None, :] * 0.9
    if rank is None:
        v = v * (1 + 0.3 * g.random((3, N, D)))
    d = gs.ScatteringData(v.astype(dtype), width=width, height=height, kernel=kernel, name=name)
    mask = gs.data.exit_inside(width, height, kernel)
    return gs.ScatteringData((d.values * mask[None]).astype(dtype), width=width, height=height,
                             kernel=kernel, name=name)


#: A user's own Mitsuba 3 scene: camera, spot, floor, the translucent mesh "blob" (a ply with
#: uvs, {ply}), a sphere primitive "ball"; {spp} is the sampler's sample count.
USER_SCENE_XML = """<scene version="3.0.0">
  <integrator type="path"><integer name="max_depth" value="3"/></integrator>
  <sensor type="perspective">
    <float name="fov" value="35"/>
    <transform name="to_world">
      <lookat origin="0, -6, 3" target="0, 0, 1" up="0, 0, 1"/>
    </transform>
    <sampler type="independent"><integer name="sample_count" value="{spp}"/></sampler>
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


def write_user_scene(folder, *, name="scene.xml", shape_id="blob", spp="8"):
    """Write :data:`USER_SCENE_XML` into ``folder`` (the mesh as ``blob.ply`` beside it), the
    translucent shape's id ``shape_id``, its sample count ``spp`` (e.g. ``"$spp"`` for a
    parameter); returns the XML's path."""
    from pathlib import Path

    from gensss.render import use
    from gensss.render.objects import make_object
    from gensss.render.pipeline import _mesh

    folder = Path(folder)
    mi = use("llvm_ad_rgb")
    m = make_object({"shape": "sphere", "tessellation": [64, 32], "rotate_z": 0.0,
                     "position": [0.0, 0.0, 0.0]})
    ply = folder / "blob.ply"
    _mesh(mi, "blob", m.P, m.F, m.N, m.UV).write_ply(str(ply))
    xml = folder / name
    xml.write_text(USER_SCENE_XML.format(ply=ply, spp=spp).replace('id="blob"',
                                                                   f'id="{shape_id}"'))
    return xml
