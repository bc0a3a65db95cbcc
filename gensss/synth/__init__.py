"""The synthetic lab: diffusion physics, heterogeneous materials, recipes and the cache.

- :mod:`gensss.synth.dipole` -- Jensen (2001) and better (d'Eon 2012) dipoles.
- :mod:`gensss.synth.anisotropy` -- oriented scattering: in-plane diffusion tensors, mixing.
- :mod:`gensss.synth.footprint` -- integration of a (radial or elliptical) profile over exit
  texels.
- :func:`albedo_material` -- a spatially varying albedo under one homogeneous profile.
- :mod:`gensss.synth.material` -- heterogeneous coefficient maps, veins, reciprocal mixing.
- :mod:`gensss.synth.recipes` -- the eight TOML recipes, ``build`` and ``load_material``.

``python -m gensss.synth build [NAME|all] --scale smoke|standard|paper [--cache DIR]``.
"""

from . import anisotropy, dipole
from .albedo import albedo_material
from .material import Acquisition, MaterialMaps, synthesize
from .recipes import (
                      RecipeError,
                      build,
                      cache_path,
                      list_materials,
                      load_material,
                      material_maps,
                      recipe,
)

__all__ = ["anisotropy", "dipole", "albedo_material", "Acquisition", "MaterialMaps", "synthesize",
           "RecipeError", "build", "cache_path", "list_materials", "load_material",
           "material_maps", "recipe"]
