"""``bench/render.py frame``: seconds of one rendered frame, split into its three stages.

    .venv/bin/python bench/render.py frame                        # paper scale, 512 x 512
    .venv/bin/python bench/render.py frame --scale standard --repeat 3
    .venv/bin/python bench/render.py frame --model bench/out/model.npz

A frame of the scene (default ``sphere``, every effect declared: shadow rays, Fresnel in and
out, the interface's specular reflection, indirect light at the texels and the paper's 4
bounces, max_depth 5) at the scene's resolution for the scale (512 x 512 at paper scale),
16 spp, with ``llvm_ad_rgb``, the material (default the largest, chessboard_4x4: 277 x 277
texels, k = 39 at paper scale) transported by the measured data's direct gather, or by
``--model``. Stages, each the median of ``--repeat`` frames after one warm-up frame (the
warm-up JIT-compiles the kernels; its seconds are printed separately):

- irradiance: E per texel (direct light, shadow rays, Fresnel, indirect paths) and areas;
- transport: B = T(E) (``gensss.render.transport``);
- final: the Mitsuba image of the object emitting B.

Target: the three together <= 20 s on this 2-core machine. The machine is shared with other
jobs; the spread of the repeats is printed beside the medians.
"""

from __future__ import annotations

import argparse
import statistics
import time

__all__ = ["add_parser", "cmd_frame"]


def cmd_frame(a: argparse.Namespace) -> None:
    import gensss as gs
    from gensss.render import irradiance, load_scene, render_with, use
    from gensss.synth import load_material

    mi = use(a.variant)
    sc = load_scene(a.scene)
    data = load_material(a.material, a.scale)
    rep = gs.load_model(a.model) if a.model else data
    size = sc.image_size(a.scale)
    print(f"frame: scene {sc.name}, {size[0]}x{size[1]}, {sc.spp} spp, max_depth "
          f"{sc.max_depth}, effects {', '.join(sc.effects)}; {a.material} at {a.scale} "
          f"({data.width}x{data.height}, k={data.kernel}); {type(rep).__name__}; "
          f"{mi.variant()}", flush=True)
    stages = {"irradiance": [], "transport": [], "final": [], "total": []}
    for i in range(a.repeat + 1):
        t0 = time.perf_counter()
        irr = irradiance(sc, data, seed=i)
        r = render_with(rep, irr, scale=a.scale, seed=i)
        tot = time.perf_counter() - t0
        s = r.log.seconds
        row = {"irradiance": s["irradiance"], "transport": s["transport"], "final": s["final"],
               "total": tot}
        tag = "warm-up" if i == 0 else f"run {i}"
        print(f"  {tag}: " + ", ".join(f"{k} {v:.2f} s" for k, v in row.items()), flush=True)
        if i == 0:
            log = r.log
            continue
        for k, v in row.items():
            stages[k].append(v)
    print(f"  texels {log.texels}, shadow rays {log.shadow_rays}, indirect rays "
          f"{log.indirect_rays}, transport: {log.transport_method}")
    print(f"medians of {a.repeat} (min..max):")
    for k, v in stages.items():
        print(f"  {k:10s} {statistics.median(v):7.2f} s  [{min(v):.2f}..{max(v):.2f}]")
    med = statistics.median(stages["total"])
    print(f"target <= 20 s for the frame: {'met' if med <= 20 else 'NOT met'} ({med:.2f} s)")


def add_parser(sub) -> None:
    f = sub.add_parser("frame", help="one rendered frame, split into its three stages")
    f.add_argument("--scene", default="sphere")
    f.add_argument("--material", default="chessboard_4x4")
    f.add_argument("--scale", default="paper")
    f.add_argument("--model", default=None, help="a model file to transport instead")
    f.add_argument("--repeat", type=int, default=3)
    f.add_argument("--variant", default="llvm_ad_rgb")
    f.set_defaults(fn=cmd_frame)
