"""Scene files (``data-synth/scenes/*.toml``): parsed and validated strictly.

A scene names its object and how the material sample maps onto it, the camera, one spot
light (as in the paper), a floor, the sample count, the bounce budget, the image resolution
per scale and the list of effects it calls for. Every length in a scene file is in *object
units*: the object is generated at unit size (a sphere of radius 1, a torus of major radius
1, ...), resting on the floor z = 0, and the millimetres only enter through the mapping of
the material sample (:func:`gensss.render.objects.layout`), so one scene file serves every
scale. World z is up; the camera looks from -y towards +y, so "the back" is +y.

An unknown key or effect, a missing mesh file or an unknown material is a
:class:`SceneError` that names the scene file and the key.

Effects (each computed only when declared; see :mod:`gensss.render.pipeline`):

``shadowing``
    shadow rays from every lit texel's surface point to the light;
``fresnel_in``
    the incident light is weighted by the interface's transmittance 1 − F(cos θ_i, η);
``fresnel_out``
    the object's exitance leaves through the interface: a ``fresnel_area`` emitter,
    radiance ∝ 1 − F(cos θ_o, η), normalised so the emitted power stays B;
``specular``
    the interface reflects the light specularly (``roughplastic`` with a black diffuse
    lobe, GGX roughness ``interface.alpha``);
``indirect``
    light from other surfaces onto the object (path-traced irradiance at the texel
    points) and interreflections in the final image (``max_depth`` = bounces + 1).

Bounces: the paper renders "with 4 bounces of interreflections" on Mitsuba. Mitsuba counts
a path's depth in scattering events plus one (``max_depth`` 1: only emitters seen directly,
2: direct illumination, i.e. one bounce), so the paper's 4 bounces are ``max_depth = 5``
when ``indirect`` is declared. Without it the final image uses ``max_depth = 2``: the
emitting object seen directly, the spot's direct light (on the floor and in the object's
specular reflection) and — because Mitsuba treats the object's exitance as an emitter — its
glow on the floor reached in one bounce.
"""

from __future__ import annotations

import copy
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._toml import check_sections, number
from ..scale import SCALES, current

__all__ = ["Scene", "SceneError", "EFFECTS", "SHAPES", "MAPPINGS", "SCENES_DIR",
           "load_scene", "list_scenes", "parse_scene"]

_ROOT = Path(__file__).resolve().parents[2]
SCENES_DIR = _ROOT / "data-synth" / "scenes"

EFFECTS = ("shadowing", "fresnel_in", "fresnel_out", "specular", "indirect")
SHAPES = ("plane", "sphere", "ellipsoid", "torus", "cylinder", "globe", "ply")
MAPPINGS = ("scale", "tile", "crop")

_TOP = {"name", "description", "material", "spp", "bounces", "indirect_spp", "effects",
        "seams", "resolution", "object", "mapping", "camera", "light", "floor", "interface"}
_SECTIONS = {
    "resolution": set(SCALES),
    "object": {"shape", "tessellation", "radii", "minor", "length", "file", "position",
               "rotate_z", "caps_reflectance"},
    "mapping": {"mode", "chart", "wrap"},
    "camera": {"origin", "target", "up", "fov"},
    "light": {"type", "origin", "target", "intensity", "cutoff_angle", "beam_width"},
    "floor": {"size", "reflectance"},
    "interface": {"alpha", "eta"},
}
_REQUIRED = ("name", "spp", "bounces", "effects", "resolution", "object", "camera", "light")


class SceneError(ValueError):
    """A scene file is malformed; the message names the file and the key."""


@dataclass
class Scene:
    """A validated scene (see the module docstring for the keys and their units).

    Attributes
    ----------
    name, description : str
    path : Path or None
        The file it came from (None for a scene built in code).
    material : str or None
        Default material (a ``data-synth/materials`` recipe name).
    spp, indirect_spp, bounces : int
    effects : tuple of str
        Declared effects, a subset of :data:`EFFECTS`, in canonical order.
    resolution : dict
        scale -> (width, height) of the image in pixels.
    object, mapping, camera, light, floor, interface : dict
        The sections, with defaults filled in.
    seams : str
        Where the object's seams are and why the camera does not look there.
    """

    name: str
    spp: int
    bounces: int
    effects: tuple[str, ...]
    resolution: dict[str, tuple[int, int]]
    object: dict[str, Any]
    camera: dict[str, Any]
    light: dict[str, Any]
    mapping: dict[str, Any] = field(default_factory=lambda: {"mode": "scale"})
    floor: dict[str, Any] | None = None
    interface: dict[str, Any] = field(default_factory=lambda: {"alpha": 0.05, "eta": None})
    indirect_spp: int = 16
    material: str | None = None
    description: str = ""
    seams: str = ""
    path: Path | None = None

    def has(self, effect: str) -> bool:
        """Whether ``effect`` is declared (raises on a name that is no effect)."""
        if effect not in EFFECTS:
            raise ValueError(f"unknown effect {effect!r}; known: {', '.join(EFFECTS)}")
        return effect in self.effects

    @property
    def max_depth(self) -> int:
        """Mitsuba ``max_depth`` of the final image: bounces + 1 with ``indirect``, else 2."""
        return self.bounces + 1 if "indirect" in self.effects else 2

    def image_size(self, scale: str | None = None) -> tuple[int, int]:
        """(width, height) of the image at ``scale`` (default: ``$GENSSS_SCALE``)."""
        return self.resolution[current(scale)]

    def with_effects(self, effects) -> Scene:
        """A copy declaring ``effects`` instead (validated like a file's list)."""
        s = copy.deepcopy(self)
        s.effects = _effects(self.path or "<scene>", list(effects))
        return s

    def replace(self, **changes) -> Scene:
        """A copy with top-level attributes replaced (e.g. ``spp=4``)."""
        s = copy.deepcopy(self)
        for k, v in changes.items():
            if not hasattr(s, k):
                raise SceneError(f"{self.path or '<scene>'}: no scene attribute {k!r}")
            setattr(s, k, v)
        return s

    def object_key(self) -> str:
        """What fixes the object's geometry and chart (object and mapping)."""
        return repr((self.object, self.mapping))

    def key(self) -> tuple:
        """A hashable summary of everything that changes the geometry or the light."""
        return (self.name, str(self.path), repr(self.object), repr(self.mapping),
                repr(self.camera), repr(self.light), repr(self.floor), repr(self.interface))


def _err(path, key: str, msg: str) -> SceneError:
    return SceneError(f"{path}: key '{key}': {msg}")


def _vec(path, key, v, n=3, **bounds) -> list[float]:
    """A list of ``n`` finite numbers (each within ``bounds``, as :func:`_num` takes them)."""
    if not (isinstance(v, list) and len(v) == n
            and all(isinstance(x, int | float) and not isinstance(x, bool) for x in v)):
        raise _err(path, key, f"expected a list of {n} numbers, got {v!r}")
    return [float(_num(path, f"{key}[{i}]", x, **bounds)) for i, x in enumerate(v)]


def _distinct(path, key, a, b, what) -> None:
    if a == b:
        raise _err(path, key, f"{key} equals {what}: no direction to look along")


def _num(path, key, v, **bounds):
    return number(_err, path, key, v, **bounds)


def _effects(path, v) -> tuple[str, ...]:
    if not isinstance(v, list) or not all(isinstance(e, str) for e in v):
        raise _err(path, "effects", f"expected a list of effect names, got {v!r}")
    for e in v:
        if e not in EFFECTS:
            raise _err(path, "effects", f"unknown effect {e!r}; known: {', '.join(EFFECTS)}")
    if len(set(v)) != len(v):
        raise _err(path, "effects", f"an effect is listed twice: {v!r}")
    return tuple(e for e in EFFECTS if e in v)


def parse_scene(path: str | os.PathLike, spec: dict | None = None) -> Scene:
    """Validate a scene file (or an already-parsed ``spec`` attributed to ``path``)."""
    p = Path(path)
    if spec is None:
        try:
            spec = tomllib.loads(p.read_text())
        except FileNotFoundError:
            raise SceneError(f"{p}: no such scene file") from None
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
            raise SceneError(f"{p}: not valid TOML: {e}") from None
    for k in spec:
        if k not in _TOP:
            raise _err(p, k, f"unknown key; known: {', '.join(sorted(_TOP))}")
    for k in _REQUIRED:
        if k not in spec:
            raise _err(p, k, "missing")
    check_sections(_err, p, spec, _SECTIONS)

    spp = _num(p, "spp", spec["spp"], lo=1, integer=True)
    bounces = _num(p, "bounces", spec["bounces"], lo=1, integer=True)
    ispp = _num(p, "indirect_spp", spec.get("indirect_spp", 16), lo=1, integer=True)
    effects = _effects(p, spec["effects"])

    res = {}
    for s in SCALES:
        if s not in spec["resolution"]:
            raise _err(p, f"resolution.{s}", "missing (one [width, height] per scale)")
        v = spec["resolution"][s]
        if not (isinstance(v, list) and len(v) == 2 and all(
                isinstance(x, int) and not isinstance(x, bool) and x >= 1 for x in v)):
            raise _err(p, f"resolution.{s}", f"expected [width, height] > 0, got {v!r}")
        res[s] = (int(v[0]), int(v[1]))

    obj = dict(spec["object"])
    if "shape" not in obj:
        raise _err(p, "object.shape", "missing")
    if obj["shape"] not in SHAPES:
        raise _err(p, "object.shape", f"unknown shape {obj['shape']!r}; known: "
                   f"{', '.join(SHAPES)}")
    if obj["shape"] == "ply":
        if "file" not in obj:
            raise _err(p, "object.file", "missing (a PLY mesh with texture coordinates)")
        f = Path(obj["file"])
        f = f if f.is_absolute() else p.parent / f
        if not f.is_file():
            raise _err(p, "object.file", f"mesh file {f} does not exist")
        obj["file"] = str(f)
    elif "file" in obj:
        raise _err(p, "object.file", f"only a 'ply' object reads a file, not {obj['shape']!r}")
    if "tessellation" in obj:
        t = obj["tessellation"]
        if not (isinstance(t, list) and len(t) == 2 and all(
                isinstance(x, int) and x >= 3 for x in t)):
            raise _err(p, "object.tessellation", f"expected [nu, nv] >= 3, got {t!r}")
    if "radii" in obj:
        obj["radii"] = _vec(p, "object.radii", obj["radii"])
        if min(obj["radii"]) <= 0:
            raise _err(p, "object.radii", "must be > 0")
    for k, lo, hi in (("minor", 0.0, 0.95), ("length", 0.0, None)):
        if k in obj:
            obj[k] = float(_num(p, f"object.{k}", obj[k], lo=lo, lo_open=True, hi=hi))
    obj["position"] = _vec(p, "object.position", obj.get("position", [0.0, 0.0, 0.0]))
    obj["rotate_z"] = float(_num(p, "object.rotate_z", obj.get("rotate_z", 0.0)))
    obj["caps_reflectance"] = float(_num(p, "object.caps_reflectance",
                                         obj.get("caps_reflectance", 0.5), lo=0, hi=1))

    mp = dict(spec.get("mapping", {}))
    mp.setdefault("mode", "scale")
    if mp["mode"] not in MAPPINGS:
        raise _err(p, "mapping.mode", f"unknown mapping {mp['mode']!r}; known: "
                   f"{', '.join(MAPPINGS)}")
    if "chart" in mp:
        c = mp["chart"]
        if not (isinstance(c, list) and len(c) == 2 and all(
                isinstance(x, int | float) and not isinstance(x, bool) and x > 0 for x in c)):
            raise _err(p, "mapping.chart", f"expected [fraction_u, fraction_v] > 0, got {c!r}")
        mp["chart"] = [float(x) for x in c]
        if mp["mode"] == "crop" and max(mp["chart"]) > 1:
            raise _err(p, "mapping.chart", "a crop cannot be larger than the sample "
                       "(fractions <= 1); use mode 'tile' or 'scale'")
    elif mp["mode"] == "tile":
        raise _err(p, "mapping.chart", "missing: a tiled chart needs its size in samples")
    if "wrap" in mp:
        w = mp["wrap"]
        if not (isinstance(w, list) and all(x in ("u", "v") for x in w)):
            raise _err(p, "mapping.wrap", f"expected a list of axes among 'u', 'v', got {w!r}")
        if mp["mode"] != "crop":
            raise _err(p, "mapping.wrap", "only a crop has margins to wrap light across")

    cam = dict(spec["camera"])
    for k in ("origin", "target"):
        if k not in cam:
            raise _err(p, f"camera.{k}", "missing")
        cam[k] = _vec(p, f"camera.{k}", cam[k])
    cam["up"] = _vec(p, "camera.up", cam.get("up", [0.0, 0.0, 1.0]))
    _distinct(p, "camera.origin", cam["origin"], cam["target"], "camera.target")
    view = np.subtract(cam["target"], cam["origin"])
    if np.linalg.norm(np.cross(view, cam["up"])) <= 1e-9 * np.linalg.norm(view) * max(
            np.linalg.norm(cam["up"]), 1e-300):
        raise _err(p, "camera.up", f"{cam['up']} is parallel to the view direction (or zero): "
                   "the camera's roll is undefined; give an up vector across the view")
    cam["fov"] = float(_num(p, "camera.fov", cam.get("fov", 35.0), lo=0, lo_open=True, hi=170))

    li = dict(spec["light"])
    if li.get("type", "spot") != "spot":
        raise _err(p, "light.type", f"unknown light {li.get('type')!r}; known: spot")
    li["type"] = "spot"
    for k in ("origin", "target", "intensity"):
        if k not in li:
            raise _err(p, f"light.{k}", "missing")
    li["origin"] = _vec(p, "light.origin", li["origin"])
    li["target"] = _vec(p, "light.target", li["target"])
    _distinct(p, "light.origin", li["origin"], li["target"], "light.target")
    it = li["intensity"]
    li["intensity"] = (_vec(p, "light.intensity", it, lo=0) if isinstance(it, list)
                       else [float(_num(p, "light.intensity", it, lo=0, lo_open=True))] * 3)
    if max(li["intensity"]) <= 0:
        raise _err(p, "light.intensity", f"{it!r} gives no light")
    li["cutoff_angle"] = float(_num(p, "light.cutoff_angle", li.get("cutoff_angle", 20.0),
                                    lo=0, lo_open=True, hi=90))
    li["beam_width"] = float(_num(p, "light.beam_width",
                                  li.get("beam_width", 0.75 * li["cutoff_angle"]),
                                  lo=0, lo_open=True, hi=li["cutoff_angle"]))

    fl = None
    if "floor" in spec:
        fl = dict(spec["floor"])
        fl["size"] = float(_num(p, "floor.size", fl.get("size", 10.0), lo=0, lo_open=True))
        fl["reflectance"] = float(_num(p, "floor.reflectance", fl.get("reflectance", 0.5),
                                       lo=0, hi=1))
    itf = dict(spec.get("interface", {}))
    itf["alpha"] = float(_num(p, "interface.alpha", itf.get("alpha", 0.05), lo=0, lo_open=True,
                              hi=1))
    eta = itf.get("eta", None)
    itf["eta"] = None if eta is None else float(_num(p, "interface.eta", eta, lo=1))

    mat = spec.get("material")
    if mat is not None:
        from ..synth.recipes import list_materials

        known = list_materials()
        if mat not in known:
            raise _err(p, "material", f"unknown material {mat!r}; known: {', '.join(known)}")
    for k in ("name", "description", "seams"):
        if k in spec and not isinstance(spec[k], str):
            raise _err(p, k, f"expected a string, got {spec[k]!r}")
    return Scene(name=spec["name"], description=spec.get("description", ""), material=mat,
                 spp=int(spp), bounces=int(bounces), indirect_spp=int(ispp), effects=effects,
                 resolution=res, object=obj, mapping=mp, camera=cam, light=li, floor=fl,
                 interface=itf, seams=spec.get("seams", ""), path=p)


def list_scenes(scenes_dir: str | os.PathLike | None = None) -> list[str]:
    """Names of the scene files (``*.toml`` stems), sorted."""
    d = Path(scenes_dir) if scenes_dir is not None else SCENES_DIR
    return sorted(q.stem for q in d.glob("*.toml"))


def load_scene(scene: str | os.PathLike | Scene) -> Scene:
    """A scene by name (``data-synth/scenes/NAME.toml``), by path, or passed through."""
    if isinstance(scene, Scene):
        return scene
    p = Path(scene)
    if p.suffix != ".toml":
        q = SCENES_DIR / f"{scene}.toml"
        if not q.exists():
            raise SceneError(f"no scene {str(scene)!r} in {SCENES_DIR} (known: "
                             f"{', '.join(list_scenes()) or 'none'})")
        p = q
    return parse_scene(p)
