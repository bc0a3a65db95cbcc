"""Rendering with Mitsuba 3; the only part of gensss that imports mitsuba.

Mitsuba is imported lazily (on first use), so ``import gensss.render`` works without it.

Pipeline (see :mod:`gensss.render.pipeline`)::

    from gensss.render import irradiance, render_with, render, compare
    irr = irradiance("sphere", data)            # stage 1, shared by every representation
    ref = render_with(data, irr, seed=0)        # the measured data: the reference image
    img = render_with(model, irr, seed=0)       # same light, same sampler seed
    compare(ref.image, img.image, mask=ref.mask)  # RMSE, PSNR, ΔE2000; also on the object
"""

from .image import compare, difference_x10, read_exr, save_map_png, write_exr, write_png
from .pipeline import (
    Irradiance,
    PitchMismatch,
    RenderLog,
    RenderResult,
    UnseenObject,
    describe_scenes,
    distortion,
    irradiance,
    object_mask,
    render,
    render_in_scene,
    render_with,
)
from .scene import EFFECTS, Scene, SceneError, list_scenes, load_scene
from .variants import SlowVariantWarning, available, choose, use

__all__ = ["SlowVariantWarning", "PitchMismatch", "UnseenObject", "available", "choose", "use",
           "Scene", "SceneError", "EFFECTS", "load_scene", "list_scenes",
           "Irradiance", "RenderLog", "RenderResult", "irradiance", "render_with", "render",
           "render_in_scene", "distortion", "describe_scenes", "object_mask",
           "compare", "difference_x10", "write_exr", "write_png", "read_exr", "save_map_png"]
