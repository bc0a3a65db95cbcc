"""``python -m gensss render MODEL_OR_DATA --scene S -o out.exr``.

Renders a model file (``.npz``), a data set (``.npy`` + sidecar) or a shipped material by
name in a scene, printing each stage as it runs, and writes ``out.exr`` (linear), ``out.png``
(sRGB), ``out_E.png`` and ``out_B.png`` (the irradiance and exitance maps on the object's
chart). With ``--reference DATA`` it also renders the data under the same irradiance and
seed, and writes ``out_reference.exr``/``.png``, ``out_diff_x10.png`` and the image metrics.

The scene is a gensss scene (a name of ``data-synth/scenes`` or a ``.toml``) or one's own
Mitsuba 3 XML file (``--scene my.xml --shape ID``, with ``--unit-mm`` and ``--param
NAME=VALUE``), rendered by :func:`gensss.render.render_in_scene`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["add_parser", "run"]


def _load(spec: str, scale: str | None):
    import gensss as gs

    from ..cli import input_kind

    found = input_kind(spec)
    if found is not None:
        kind, p = found
        return gs.load_model(p) if kind == "model" else gs.load_data(p)
    from ..synth.recipes import list_materials, load_material

    if spec in list_materials():
        return load_material(spec, scale)
    raise FileNotFoundError(f"{spec}: neither a model (.npz), a data set (.npy) nor a "
                            f"material name ({', '.join(list_materials())})")


def run(a: argparse.Namespace) -> int:
    from ..scale import current
    from .pipeline import distortion, irradiance, render_with
    from .scene import load_scene

    out = Path(a.output)
    if out.suffix.lower() != ".exr":
        raise ValueError(f"{out}: the output must be an .exr file (a .png is written beside)")
    if not out.parent.is_dir():
        raise FileNotFoundError(f"output directory {out.parent} does not exist")
    scale = current(a.scale)
    if Path(a.scene).suffix.lower() == ".xml":
        return _run_xml(a, out, scale)
    for opt, v in (("--shape", a.shape), ("--unit-mm", a.unit_mm), ("--param", a.param)):
        if v is not None:
            raise ValueError(f"{opt} is for a Mitsuba XML scene (--scene FILE.xml); "
                             f"{a.scene!r} is a gensss scene")
    scene = load_scene(a.scene)
    if a.effects is not None:
        scene = scene.with_effects([e for e in a.effects.split(",") if e])
    rep = _load(a.input, scale)
    ref = _load(a.reference, scale) if a.reference else None
    size = scene.image_size(scale)
    print(f"scene {scene.name} ({scene.path}), scale {scale}, image {size[0]}x{size[1]}, "
          f"{a.spp or scene.spp} spp, effects: {', '.join(scene.effects) or 'none'}",
          flush=True)
    print("[1/3] irradiance per texel ...", end=" ", flush=True)
    irr = irradiance(scene, ref if ref is not None else rep, seed=a.seed, pitch_mm=a.pitch_mm)
    dist = distortion(irr)
    print(f"{irr.log.seconds['irradiance']:.2f} s ({irr.log.variant}; "
          f"{irr.log.texels} texels, {irr.log.shadow_rays} shadow rays, "
          f"{irr.log.indirect_rays} indirect rays)", flush=True)
    lay = irr.layout  # what the texel count is: the chart, and the sample's part on it
    print(f"      chart {lay.chart[0]}x{lay.chart[1]} texels, mapping {lay.mode} of the "
          f"{lay.sample[0]}x{lay.sample[1]} sample", flush=True)
    print(f"      texel size / pitch: u {dist['u']['median']:.2f} (min {dist['u']['min']:.2f},"
          f" max {dist['u']['max']:.2f}), v {dist['v']['median']:.2f}", flush=True)
    print("[2/3] transport + [3/3] final image ...", end=" ", flush=True)
    res = render_with(rep, irr, scale=scale, seed=a.seed, spp=a.spp)
    s = res.log.seconds
    print(f"transport {s['transport']:.2f} s ({res.log.transport_method}), final "
          f"{s['final']:.2f} s (max_depth {res.log.max_depth})", flush=True)
    rr = None
    if ref is not None:
        rr = render_with(ref, irr, scale=scale, seed=a.seed, spp=a.spp)
    return _write(out, res, rr, a.exposure)


def _run_xml(a: argparse.Namespace, out: Path, scale: str) -> int:
    """One's own Mitsuba XML scene: ``render_in_scene`` for the input and the reference."""
    from .pipeline import distortion, render_in_scene

    if a.shape is None:
        raise ValueError(f"--scene {a.scene}: a Mitsuba XML scene needs --shape ID, the id of "
                         "the translucent shape")
    effects = [e for e in (a.effects or "").split(",") if e]
    own = {"shadowing": "always on (its lights' shadow rays)",
           "specular": "the shape's own BSDF", "indirect": "its integrator's max_depth"}
    for e in effects:
        if e not in ("fresnel_in", "fresnel_out"):
            why = f"in a Mitsuba scene it is {own[e]}" if e in own else "not an effect"
            raise ValueError(f"--effects {e!r}: {why}; a Mitsuba XML scene takes fresnel_in "
                             "and fresnel_out, the rest of its effects are its own")
    params = {}
    for item in a.param or []:
        name, eq, value = item.partition("=")
        if not eq or not name:
            raise ValueError(f"--param {item!r}: give NAME=VALUE (the XML's $NAME)")
        params[name] = value
    rep = _load(a.input, scale)
    ref = _load(a.reference, scale) if a.reference else None
    kw = {"seed": a.seed, "spp": a.spp, "unit_mm": a.unit_mm, "params": params,
          "pitch_mm": a.pitch_mm, "fresnel_in": "fresnel_in" in effects,
          "fresnel_out": "fresnel_out" in effects}
    print(f"Mitsuba scene {a.scene}, shape {a.shape!r}, "
          f"{f'{a.spp} spp' if a.spp else 'its own spp'}, effects: "
          f"{', '.join(['shadowing', *effects])}", flush=True)
    print("[1/3] irradiance + [2/3] transport + [3/3] final image ...", end=" ", flush=True)
    res = render_in_scene(rep, a.scene, a.shape, **kw)
    s = res.log.seconds
    print(f"irradiance {s['irradiance']:.2f} s ({res.log.variant}; {res.log.texels} texels, "
          f"{res.log.shadow_rays} shadow rays), transport {s['transport']:.2f} s "
          f"({res.log.transport_method}), final {s['final']:.2f} s", flush=True)
    dist = distortion(res.irradiance)
    print(f"      texel size / pitch: u {dist['u']['median']:.2f} (min {dist['u']['min']:.2f},"
          f" max {dist['u']['max']:.2f}), v {dist['v']['median']:.2f}"
          + ("" if a.unit_mm else " (no --unit-mm: the sample covers the shape's chart)"),
          flush=True)
    rr = render_in_scene(ref, a.scene, a.shape, **kw) if ref is not None else None
    return _write(out, res, rr, a.exposure)


def _write(out: Path, res, rr, exposure: float | None) -> int:
    """The image, its E and B maps and, with a reference ``rr``, the reference and the x10
    difference, all at one exposure (``None``: the reference's, else the image's,
    :func:`gensss.display.auto_exposure`) at which the metrics are taken too; compared
    before anything is written, so a failure leaves no files."""
    from ..display import auto_exposure
    from . import image

    stem = out.with_suffix("")
    if exposure is None:
        exposure = auto_exposure(rr.image if rr is not None else res.image)
    seen = rr is not None and rr.mask is not None and bool(rr.mask.any())
    m = image.compare(rr.image, res.image, exposure=exposure,
                      mask=rr.mask if seen else None) if rr is not None else None
    written = [image.write_exr(out, res.image),
               image.write_png(stem.with_name(stem.name + ".png"), res.image, exposure),
               image.save_map_png(stem.with_name(stem.name + "_E.png"), res.E),
               image.save_map_png(stem.with_name(stem.name + "_B.png"), res.B)]
    if rr is not None:
        written += [image.write_exr(stem.with_name(stem.name + "_reference.exr"), rr.image),
                    image.write_png(stem.with_name(stem.name + "_reference.png"), rr.image,
                                    exposure)]
        # jet's colours are display values already: written as they are, not sRGB-encoded
        # again (a zero difference was (0, 0, 188), jet's (0, 0, 128) in the book's figures)
        written.append(image.write_display_png(stem.with_name(stem.name + "_diff_x10.png"),
                                               image.difference_x10(rr.image, res.image,
                                                                    peak=m["white"])))
        print(f"against the reference, as displayed (white = {m['white']:.4g}): RMSE "
              f"{m['rmse']:.4g} (linear), PSNR {m['psnr']:.2f} dB, ΔE2000 mean "
              f"{m['delta_e_mean']:.2f}, 95th pct {m['delta_e_p95']:.2f}" + (
                  f"; on the object's {m['object_pixels']} pixels PSNR {m['object_psnr']:.2f} "
                  f"dB, ΔE2000 mean {m['object_delta_e_mean']:.2f}, 95th pct "
                  f"{m['object_delta_e_p95']:.2f}" if seen else "; the object covers no pixel"))
    for p in written:
        print(f"wrote {p}")
    return 0


def add_parser(sub, parents=()) -> None:
    """Add the ``render`` sub-command to an argparse sub-parser collection (``parents``: shared
    options such as ``--debug``)."""
    from ..cli import _int_at_least, _positive_float

    r = sub.add_parser("render", parents=list(parents),
                       help="render a model or data set in a scene (Mitsuba 3)")
    r.add_argument("input", help="model (.npz), data (.npy) or a material name")
    r.add_argument("--scene", required=True,
                   help="scene name (data-synth/scenes), a .toml, or a Mitsuba 3 .xml")
    r.add_argument("-o", "--output", required=True, help="linear image (.exr)")
    r.add_argument("--reference", default=None,
                   help="data (.npy or material name) rendered under the same light and seed")
    r.add_argument("--scale", default=None, help="smoke, standard or paper")
    r.add_argument("--seed", type=_int_at_least(0), default=0)
    r.add_argument("--spp", type=_int_at_least(1), default=None,
                   help="samples per pixel (default the scene's)")
    r.add_argument("--effects", default=None,
                   help="comma-separated effects replacing the scene's ('' for none); in "
                        "a Mitsuba XML scene fresnel_in and/or fresnel_out")
    r.add_argument("--exposure", type=_positive_float, default=None,
                   help="exposure of the PNGs and of the comparison (default: the one that "
                        "shows the reference's 99.5th-percentile value as white, or the "
                        "image's without --reference)")
    r.add_argument("--pitch-mm", type=_positive_float, default=None,
                   help="texel pitch of the sample (mm), for a model file that does not hold "
                        "it (written before models kept their data's pitch)")
    x = r.add_argument_group("one's own Mitsuba 3 scene (--scene FILE.xml)")
    x.add_argument("--shape", default=None,
                   help="id of the translucent shape (a triangle mesh with uvs)")
    x.add_argument("--unit-mm", type=_positive_float, default=None,
                   help="millimetres per scene unit (1000 for metres): warns when the "
                        "shape's texels are not the data's pitch")
    x.add_argument("--param", action="append", default=None, metavar="NAME=VALUE",
                   help="a value for the XML's $NAME (repeat for several)")
    r.set_defaults(func=run)
