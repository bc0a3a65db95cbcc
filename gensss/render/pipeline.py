"""The texture-space renderer: irradiance per texel, transport, the final Mitsuba image.

Three stages, each timed and recorded in a :class:`RenderLog`:

1. **Irradiance** E(x_i) at every texel of the object's chart, at the texel centre's surface
   point (``Mesh.eval_parameterization``), with the texel's world area
   A = |∂p/∂u × ∂p/∂v| / (W_c H_c) (averaged over 4 × 4 points in the texel). Direct light
   is sampled from the spot itself (one deterministic sample: a spot is a delta light),
   never through the scene's random emitter choice, so E is deterministic. Declared effects
   add shadow rays (``shadowing``), the interface transmittance 1 − F(cos θ_i, η)
   (``fresnel_in``) and path-traced light from the other surfaces (``indirect``:
   cosine-distributed rays from each texel point, ``indirect_spp`` rays per texel, path
   max_depth = bounces, so up to bounces − 1 scattering events before the object's own
   subsurface bounce; the object's own glow onto itself is not included).
2. **Transport** B = T(E) by the representation's fast transport
   (:func:`gensss.render.transport.transport`) on the data's texel grid, with the texel
   areas, through the scene's mapping (scale, tile or crop; :mod:`gensss.render.objects`).
3. **Final image**: the object's surface emits radiance B/π (a ``bitmap`` texture, raw,
   bilinear, clamped at the chart's border) through ``texture_area`` (Mitsuba's ``area``
   emitter called through a Python wrapper, which renders the same image faster:
   :mod:`gensss.render.emitter`), or the normalised ``fresnel_area`` emitter, the same wrapper
   weighted, with ``fresnel_out``; its BSDF is a GGX ``roughplastic`` with a black
   diffuse lobe with ``specular`` (the interface's own reflection), else black ``diffuse``.
   The object's emitter has ``sampling_weight`` 0 so that next-event estimation always picks
   the spot (the object's glow is still found, unbiased, by BSDF sampling). The path
   integrator runs with ``scene.max_depth`` (bounces + 1 with ``indirect``, else 2).

The reference image (the measured data) and a model's image share E and the sampler seed,
so their difference is the representation's, not Monte Carlo noise: use
:func:`irradiance` once and :func:`render_with` per representation.

Only declared effects are computed: without ``shadowing`` no shadow ray is traced at the
texels, without ``indirect`` no ray leaves a texel and the final max_depth is 2, without
``fresnel_out`` or ``specular`` their plugins are not instantiated. The log counts what ran.
"""

from __future__ import annotations

import json
import math
import os
import time
import warnings
import xml.etree.ElementTree as ET
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..data import is_int, is_positive_real
from .emitter import emitter_dict as fresnel_emitter
from .emitter import texture_dict as texture_emitter
from .objects import Layout, ObjectMesh, chart_area, layout, make_object
from .scene import Scene, load_scene
from .variants import use

__all__ = ["RenderLog", "Irradiance", "RenderResult", "irradiance", "render_with", "render",
           "render_in_scene", "distortion", "material_eta", "material_geometry",
           "describe_scenes", "object_mask"]


@dataclass
class RenderLog:
    """What the renderer actually ran (tests check this, not timings).

    Attributes
    ----------
    variant : str
        Mitsuba variant.
    effects : tuple of str
        The effects the scene declared.
    shadow_rays : int
        Shadow rays traced from texel points to the light.
    indirect_rays : int
        Rays launched from texel points for indirect light (each path-traced further).
    plugins : Counter
        Mitsuba plugin type -> how many the renderer instantiated.
    max_depth : int or None
        ``max_depth`` of the final image's path integrator (None: no final image yet).
    indirect_max_depth : int or None
        ``max_depth`` of the texel-point paths (None: no indirect light computed).
    spp : int or None
        Samples per pixel of the final image.
    texels : int
        Texels of the object's chart.
    transports : int
        Transport calls (one per tile).
    transport_method : str
    area_cached : bool
        Whether the texel areas came from the per-object cache.
    seconds : dict
        Stage -> wall seconds (``irradiance``, ``transport``, ``final``).
    """

    variant: str = ""
    effects: tuple[str, ...] = ()
    shadow_rays: int = 0
    indirect_rays: int = 0
    plugins: Counter = field(default_factory=Counter)
    max_depth: int | None = None
    indirect_max_depth: int | None = None
    spp: int | None = None
    texels: int = 0
    transports: int = 0
    transport_method: str = ""
    area_cached: bool = False
    seconds: dict[str, float] = field(default_factory=dict)

    def copy(self) -> RenderLog:
        c = RenderLog(**{k: getattr(self, k) for k in self.__dataclass_fields__})
        c.plugins = Counter(self.plugins)
        c.seconds = dict(self.seconds)
        return c

    def count(self, d: Any) -> Any:
        """Record every plugin (``{'type': ...}``) in a Mitsuba dict; returns ``d``."""
        if isinstance(d, dict):
            if "type" in d and isinstance(d["type"], str):
                self.plugins[d["type"]] += 1
            for v in d.values():
                self.count(v)
        return d


@dataclass
class Irradiance:
    """Stage 1's output, shared by every representation rendered in one scene.

    Attributes
    ----------
    scene : Scene
    layout : Layout
    mesh : ObjectMesh
    E : ndarray of shape (3, Hc, Wc)
        Irradiance per chart texel (power per object-unit² of surface, the spot's units).
    E_direct, E_indirect : ndarray of shape (3, Hc, Wc)
        Its direct and indirect parts (E_indirect zero without ``indirect``).
    area : ndarray of shape (Hc, Wc)
        World area per texel (mm²); 0 where the uv falls on no triangle.
    valid : ndarray of shape (Hc, Wc), bool
        Texel centres that lie on the surface.
    cos_i : ndarray of shape (Hc, Wc)
        Cosine between the shading normal and the direction to the light.
    texel_mm : ndarray of shape (2, Hc, Wc)
        World size of a texel along u and v (mm).
    points : ndarray of shape (3, Hc, Wc)
        The texel centres' surface points (object units).
    eta : float
        Relative index of refraction used by the Fresnel effects.
    seed : int
    log : RenderLog
    """

    scene: Scene
    layout: Layout
    mesh: ObjectMesh
    E: np.ndarray
    E_direct: np.ndarray
    E_indirect: np.ndarray
    area: np.ndarray
    valid: np.ndarray
    cos_i: np.ndarray
    texel_mm: np.ndarray
    eta: float
    seed: int
    log: RenderLog
    variant: str = ""
    points: np.ndarray | None = None


@dataclass
class RenderResult:
    """One rendered image and everything that made it.

    Attributes
    ----------
    image : ndarray of shape (h, w, 3)
        Linear HDR radiance.
    E, B : ndarray of shape (3, Hc, Wc)
        Irradiance and exitance on the object's chart.
    area : ndarray of shape (Hc, Wc)
    log : RenderLog
    irradiance : Irradiance
    mask : ndarray of bool, shape (h, w)
        The pixels whose centre sees the translucent object first (:func:`object_mask`):
        where image metrics of the object are taken (:func:`gensss.render.compare`).
    """

    image: np.ndarray
    E: np.ndarray
    B: np.ndarray
    area: np.ndarray
    log: RenderLog
    irradiance: Irradiance
    mask: np.ndarray | None = None


# ---- material facts ------------------------------------------------------------------------
def _recipe_for(rep: Any, scene: Scene):
    from ..synth.recipes import RecipeError, list_materials, recipe

    meta = getattr(rep, "meta", None) or {}
    for name in (meta.get("recipe"), getattr(rep, "name", None), scene.material):
        if name and name in list_materials():
            try:
                return recipe(name)
            except RecipeError:  # pragma: no cover - shipped recipes parse
                continue
    return None


def material_eta(rep: Any, scene: Scene) -> float:
    """η for the Fresnel effects: the scene's ``interface.eta``, else the material's.

    The material's η is the mean over its recipe's materials as recorded in the data's
    metadata (or in the recipe named by the representation or the scene); one value, as
    Mitsuba's interface BSDF takes one (the shipped recipes have one η each).
    """
    if scene.interface.get("eta") is not None:
        return float(scene.interface["eta"])
    meta = getattr(rep, "meta", None) or {}
    mats = meta.get("materials")
    if not mats:
        r = _recipe_for(rep, scene)
        mats = r.materials if r is not None else None
    if not mats:
        raise ValueError(f"scene {scene.name!r}: the representation carries no material "
                         f"index of refraction; set interface.eta in the scene")
    return float(np.mean([float(m["eta"]) for m in mats.values()]))


class PitchMismatch(UserWarning):
    """A representation rendered under the irradiance of a sample of another texel pitch, or
    on a shape of one's own scene whose texels are of another size than the data's pitch."""


def _check_count(name: str, v: Any, lo: int, optional: bool = False) -> int | None:
    """A seed or sample count as Mitsuba takes it (an unsigned 32-bit integer, at least
    ``lo``); the error names the argument (Mitsuba's own names a plugin property)."""
    if v is None and optional:
        return None
    if not is_int(v) or not lo <= int(v) < 2 ** 32:
        raise ValueError(f"{name} must be an integer in {lo}..{2 ** 32 - 1}"
                         f"{' or None' if optional else ''}, got {v!r}")
    return int(v)


def material_geometry(rep: Any, scene: Scene, pitch_mm: float | None = None
                      ) -> tuple[int, int, int, float]:
    """(W, H, k, pitch_mm) of the representation's sample."""
    W, H, k = int(rep.width), int(rep.height), int(rep.kernel)
    if pitch_mm is not None and not is_positive_real(pitch_mm):
        raise ValueError(f"pitch_mm must be a positive finite number, got {pitch_mm!r}")
    if pitch_mm is None:
        pitch_mm = getattr(rep, "pitch_mm", None)
    if pitch_mm is None:
        r = _recipe_for(rep, scene)
        if r is not None:
            from ..synth.recipes import scaled_geometry
            for s in ("smoke", "standard", "paper"):
                g = scaled_geometry(r, s)
                if (g["width"], g["height"], g["kernel"]) == (W, H, k):
                    pitch_mm = g["pitch_mm"]
                    break
    if pitch_mm is None:
        raise ValueError(f"{type(rep).__name__} {getattr(rep, 'name', '')!r}: no texel pitch "
                         "known (a model file written before models kept their data's pitch, "
                         "or a model built by hand); pass pitch_mm= (python -m gensss render: "
                         "--pitch-mm MM), or render its data as the reference")
    return W, H, k, float(pitch_mm)


# ---- Mitsuba building blocks ---------------------------------------------------------------
def _mesh(mi, name, P, F, N, UV=None, bsdf=None, emitter=None):
    props = mi.Properties()
    if bsdf is not None:
        props["bsdf"] = bsdf
    if emitter is not None:
        props["emitter"] = emitter
    m = mi.Mesh(name, len(P), len(F), props=props, has_vertex_normals=True,
                has_vertex_texcoords=UV is not None)
    p = mi.traverse(m)
    p["vertex_positions"] = np.asarray(P, np.float32).ravel()
    p["faces"] = np.asarray(F, np.uint32).ravel()
    p["vertex_normals"] = np.asarray(N, np.float32).ravel()
    if UV is not None:
        p["vertex_texcoords"] = np.asarray(UV, np.float32).ravel()
    p.update()
    return m


def _T(mi):
    return mi.ScalarTransform4f


def _spot(mi, li):
    return {"type": "spot", "intensity": {"type": "rgb", "value": li["intensity"]},
            "cutoff_angle": li["cutoff_angle"], "beam_width": li["beam_width"],
            "to_world": _T(mi)().look_at(origin=li["origin"], target=li["target"],
                                         up=_up(li["origin"], li["target"]))}


def _up(o, t):
    d = np.asarray(t, float) - np.asarray(o, float)
    d /= np.linalg.norm(d)
    return [0.0, 1.0, 0.0] if abs(d[2]) > 0.99 else [0.0, 0.0, 1.0]


#: The interface BSDFs loaded so far, by variant and dict: a roughplastic takes 12 ms to
#: build (48 ms with Mitsuba's default Beckmann lobe), built twice a frame (irradiance and
#: final world) it was most of what ``specular`` seemed to cost in time (chapter 12).
_BSDFS: dict[tuple[str, str], Any] = {}


def _interface_bsdf(mi, scene: Scene, eta: float, log: RenderLog) -> Any:
    """The object's BSDF, loaded once per variant and setting (a BSDF holds no state of
    the scene it is in): a GGX ``roughplastic`` with a black diffuse lobe for ``specular``,
    else a black ``diffuse``."""
    if scene.has("specular"):
        d = {"type": "roughplastic", "distribution": "ggx", "alpha": scene.interface["alpha"],
             "int_ior": eta, "diffuse_reflectance": {"type": "rgb", "value": 0.0}}
    else:
        d = {"type": "diffuse", "reflectance": {"type": "rgb", "value": 0.0}}
    log.count(d)  # (the record counts each use; the loaded plugin is shared)
    key = (mi.variant(), json.dumps(d, sort_keys=True))
    if key not in _BSDFS:
        _BSDFS[key] = mi.load_dict(d)
    return _BSDFS[key]


def _surroundings(mi, scene: Scene, mesh: ObjectMesh, log: RenderLog) -> dict:
    d: dict[str, Any] = {"spot": log.count(_spot(mi, scene.light))}
    if scene.floor is not None:
        s = scene.floor["size"]
        d["floor"] = log.count({
            "type": "rectangle", "to_world": _T(mi)().scale([s, s, 1.0]),
            "bsdf": {"type": "diffuse",
                     "reflectance": {"type": "rgb", "value": scene.floor["reflectance"]}}})
    for j, e in enumerate(mesh.extras):
        b = log.count({"type": "diffuse", "reflectance": {
            "type": "rgb", "value": scene.object["caps_reflectance"]}})
        log.plugins["mesh"] += 1
        d[f"extra{j}"] = _mesh(mi, f"extra{j}", e["P"], e["F"], e["N"], bsdf=mi.load_dict(b))
    return d


def _is_jit(mi) -> bool:
    return not mi.variant().startswith("scalar")


def _np(x, n=None) -> np.ndarray:
    a = np.array(x, dtype=np.float64)
    return a if n is None else a.reshape(n)


#: uv offset of the second look-up for texel centres that fall on a uv-layout edge: far below
#: a texel at any resolution used here (1e-5 of the chart), far above float32 rounding.
_NUDGE = (1.3e-5, 0.7e-5)


# ---- stage 1: irradiance -------------------------------------------------------------------
class UnseenObject(UserWarning):
    """A scene whose camera does not see the object, or whose light reaches none of it: the
    image would show no material (it renders, black or without the object)."""


def _in_view(camera: dict, P: np.ndarray, sizes) -> bool:
    """Whether any point of ``P`` (n, 3) lies in the field of view of the scene's camera
    (Mitsuba's perspective sensor: ``fov`` across the image width, near clip 1e-2) at one of
    the image ``sizes`` (width, height); occlusion is not considered."""
    o, t = np.asarray(camera["origin"], float), np.asarray(camera["target"], float)
    f = (t - o) / np.linalg.norm(t - o)
    r = np.cross(f, np.asarray(camera["up"], float))
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    rel = np.asarray(P, float).reshape(-1, 3) - o
    z = rel @ f
    front = z > 1e-2
    if not front.any():
        return False
    x, y, z = np.abs(rel[front] @ r), np.abs(rel[front] @ u), z[front]
    tx = math.tan(math.radians(camera["fov"]) / 2) * (1 + 1e-6)
    return any(bool(np.any((x <= tx * z) & (y <= tx * z * h / w))) for w, h in sizes)


#: A valid texel whose area is below this fraction of the valid texels' median is flat: the
#: exitance B = sum(Phi R') / A of a texel on a degenerate triangle (the pole fan of a UV
#: sphere: areas of round-off, down to 9e-19 of the median on the globe) reached 1.5e17 x
#: the median B and made hot pixels of 3e13 x white. A real chart's smallest texels, a UV
#: sphere's pole row of 64, are sin(pi/128) = 0.025 of its largest: far above 1e-3.
FLAT_AREA = 1e-3


def _fill_flat(area: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Texel areas (H, W) where a valid texel of (nearly) zero area, below :data:`FLAT_AREA`
    of the median (on a degenerate triangle, e.g. the pole fan of a sphere mesh), gets the
    mean area of its row's other texels, so that its light counts and stays finite (a zero
    area gives B = 0, a black dot; an area of round-off a hot pixel)."""
    pos = valid & (area > 0)
    if not pos.any():
        return area
    flat = valid & (area <= FLAT_AREA * float(np.median(area[pos])))
    if not flat.any():
        return area
    ok = valid & ~flat
    rows = np.where(ok.any(1), (area * ok).sum(1) / np.maximum(ok.sum(1), 1),
                    area[ok].mean() if ok.any() else 0.0)
    return np.where(flat, rows[:, None], area)


def distortion(irr: Irradiance) -> dict[str, dict[str, float]]:
    """Texel world size against the data's pitch over the chart's valid texels.

    Returns
    -------
    dict
        ``{"u": {...}, "v": {...}, "area": {...}}`` each with ``min``, ``median``, ``max`` of
        the ratio (texel size along u or v, or √area) / pitch.
    """
    p = irr.layout.pitch_mm
    v = irr.valid
    out = {}
    for name, x in (("u", irr.texel_mm[0]), ("v", irr.texel_mm[1]),
                    ("area", np.sqrt(irr.area))):
        r = x[v] / p
        out[name] = {"min": float(r.min()), "median": float(np.median(r)),
                     "max": float(r.max())}
    return out


def irradiance(scene: Scene | str | os.PathLike, rep: Any = None, *, seed: int = 0,
               variant: str | None = None, pitch_mm: float | None = None,
               geometry: tuple[int, int, int, float] | None = None,
               eta: float | None = None) -> Irradiance:
    """Stage 1: irradiance and texel areas on the object's chart.

    Parameters
    ----------
    scene : Scene, scene name or path
    rep : ScatteringData or representation, optional
        Gives the sample's geometry (W, H, k, pitch) and the material's η; or pass
        ``geometry`` (and ``eta`` if a Fresnel effect is declared).
    seed : int
        Seed of the indirect-light samples.
    variant : str, optional
        Mitsuba variant (default :func:`gensss.render.choose`).
    pitch_mm : float, optional
        Texel pitch when ``rep`` does not carry one.
    geometry : (W, H, k, pitch_mm), optional
    eta : float, optional
        Overrides the material's η.

    Returns
    -------
    Irradiance
    """
    sc = load_scene(scene)
    seed = _check_count("seed", seed, 0)
    t0 = time.perf_counter()
    mi = use(variant)
    log = RenderLog(variant=mi.variant(), effects=sc.effects)
    if geometry is None:
        if rep is None:
            raise ValueError("irradiance: pass the representation (or geometry=(W, H, k, "
                             "pitch_mm))")
        geometry = material_geometry(rep, sc, pitch_mm)
    W, H, k, pitch = geometry
    needs_eta = sc.has("fresnel_in") or sc.has("fresnel_out") or sc.has("specular")
    _check_eta(eta)
    if eta is None:
        try:
            eta = material_eta(rep, sc)
        except ValueError:
            if needs_eta:
                raise
            eta = 1.0   # unused: no effect of this scene reads it
    # The chart's periodicity is the object's; the object's aspect needs the chart size.
    probe = make_object(sc.object, (W, H))
    lay = layout(sc.mapping, W, H, k, pitch, probe.periodic)
    mesh = make_object(sc.object, lay.chart) if lay.chart != (W, H) else probe
    Wc, Hc = lay.chart
    tu, tv = lay.texel_mm
    lay.mm_per_unit = math.sqrt(Wc * Hc * tu * tv / chart_area(mesh))

    log.plugins["mesh"] += 1
    obj = _mesh(mi, "object", mesh.P, mesh.F, mesh.N, mesh.UV,
                bsdf=_interface_bsdf(mi, sc, eta, log))
    d = {"type": "scene", "object": obj}
    d.update(_surroundings(mi, sc, mesh, log))
    world = mi.load_dict(d)
    shape = [s for s in world.shapes() if s.id() == "object"][0]
    light = [e for e in world.emitters() if not mi.has_flag(e.flags(), mi.EmitterFlags.Surface)][0]

    xs = (np.arange(Wc) + 0.5) / Wc
    ys = (np.arange(Hc) + 0.5) / Hc
    uu, vv = np.meshgrid(xs, ys, indexing="xy")
    uvn = np.stack([uu.ravel(), vv.ravel()], 0).astype(np.float32)
    n = uvn.shape[1]
    do_shadow, do_fin, do_ind = sc.has("shadowing"), sc.has("fresnel_in"), sc.has("indirect")
    if do_ind:
        integ = mi.load_dict(log.count({"type": "path", "max_depth": sc.bounces}))
        log.indirect_max_depth = sc.bounces
    if _is_jit(mi):
        res = _irr_jit(mi, world, shape, light, uvn, eta, do_shadow, do_fin,
                       integ if do_ind else None, sc.indirect_spp, seed, log)
    else:
        res = _irr_scalar(mi, world, shape, light, uvn, eta, do_shadow, do_fin,
                          integ if do_ind else None, sc.indirect_spp, seed, log)
    Ed, Ei, valid, cos_i, dpdu, dpdv, pts = res
    s = lay.mm_per_unit
    # The texel areas depend on the geometry only, not on the light: computed once per
    # object and chart (what a renderer precomputes per scene), then reused.
    key = (mi.variant(), sc.object_key(), Wc, Hc)
    cross = _AREA_CACHE.get(key)
    if cross is None:
        cross = _jacobian(mi, shape, uvn, Wc, Hc)
        if len(_AREA_CACHE) >= 16:
            _AREA_CACHE.pop(next(iter(_AREA_CACHE)))
        _AREA_CACHE[key] = cross
    else:
        log.area_cached = True
    area = _fill_flat(np.where(valid, cross * s * s / (Wc * Hc), 0.0).reshape(Hc, Wc),
                      valid.reshape(Hc, Wc))
    tmm = np.stack([np.linalg.norm(dpdu, axis=0) * s / Wc,
                    np.linalg.norm(dpdv, axis=0) * s / Hc]).reshape(2, Hc, Wc)
    Ed = Ed.reshape(3, Hc, Wc)
    Ei = Ei.reshape(3, Hc, Wc)
    # What can be told before the final image: an object the camera does not see, or that
    # no light reaches, shows no material (the image renders, but black there or without it).
    where = f"scene {sc.name!r}" + (f" ({sc.path})" if sc.path else "")
    if not _in_view(sc.camera, mesh.P, set(sc.resolution.values())):
        warnings.warn(f"the camera of {where} does not see the object (no part of it lies in "
                      "its field of view): the image shows no material; aim camera.target "
                      "at the object or widen camera.fov", UnseenObject, stacklevel=2)
    if not (Ed + Ei)[:, valid.reshape(Hc, Wc)].any():
        warnings.warn(f"the light of {where} reaches no texel of the object (the spot misses "
                      "it, points away or is blocked): the object renders black; aim "
                      "light.target at the object or widen light.cutoff_angle",
                      UnseenObject, stacklevel=2)
    log.texels = n
    log.seconds["irradiance"] = time.perf_counter() - t0
    return Irradiance(scene=sc, layout=lay, mesh=mesh, E=Ed + Ei, E_direct=Ed, E_indirect=Ei,
                      area=area, valid=valid.reshape(Hc, Wc), cos_i=cos_i.reshape(Hc, Wc),
                      texel_mm=tmm, eta=float(eta), seed=int(seed), log=log,
                      variant=mi.variant(), points=pts.reshape(3, Hc, Wc))


#: Sub-samples per texel side for the texel area: the Jacobian |∂p/∂u × ∂p/∂v| of a triangle
#: mesh is constant per triangle, and one look-up at the centre picks one triangle of the
#: (up to several) a texel overlaps; 4 × 4 averages them (near a sphere's poles the two
#: triangles of a grid quad differ by a factor of 2).
_AREA_SUB = 4
_AREA_CACHE: dict[tuple, np.ndarray] = {}


def _jacobian(mi, shape, uvn, Wc, Hc):
    """Mean |∂p/∂u × ∂p/∂v| over a 4 × 4 grid of points inside every texel (n,)."""
    m = _AREA_SUB
    off = (np.arange(m) + 0.5) / m - 0.5
    # Shifted off the regular grid (by a fraction of a sub-step), so that no sub-sample lands
    # exactly on a triangle edge of a regular tessellation, where which triangle it sees is
    # a tie that the scalar and the vectorised variant may break differently.
    ou, ov = np.meshgrid((off + 0.0137) / Wc, (off + 0.0071) / Hc, indexing="xy")
    U = (uvn[0][None, :] + ou.ravel()[:, None]).ravel().astype(np.float32)
    V = (uvn[1][None, :] + ov.ravel()[:, None]).ravel().astype(np.float32)
    n = uvn.shape[1]
    if _is_jit(mi):
        si = shape.eval_parameterization(mi.Point2f(U, V))
        ok = np.array(si.is_valid(), dtype=bool)
        c = np.linalg.norm(np.cross(_np(si.dp_du).reshape(3, -1), _np(si.dp_dv).reshape(3, -1),
                                    axis=0), axis=0)
    else:
        ok = np.zeros(U.size, bool)
        c = np.zeros(U.size)
        for j in range(U.size):
            si = shape.eval_parameterization(mi.Point2f(float(U[j]), float(V[j])))
            if bool(si.is_valid()):
                ok[j] = True
                c[j] = np.linalg.norm(np.cross(np.array(si.dp_du), np.array(si.dp_dv)))
    ok, c = ok.reshape(m * m, n), np.where(ok, c, 0.0).reshape(m * m, n)
    return c.sum(0) / np.maximum(ok.sum(0), 1)


def _transmitted(mi, cos_i, eta: float):
    """1 − F(cos θ_i): the share of light arriving at cos θ_i that the dielectric interface
    of relative index ``eta`` lets in (``fresnel_in``; a cosine below 0 is taken as 0)."""
    import drjit as dr

    return 1.0 - mi.fresnel(dr.maximum(cos_i, 0.0), eta)[0]


def _irr_jit(mi, world, shape, light, uvn, eta, do_shadow, do_fin, integ, ispp, seed, log):
    import drjit as dr

    n = uvn.shape[1]
    uv = mi.Point2f(uvn[0], uvn[1])
    si = shape.eval_parameterization(uv)
    valid = si.is_valid()
    # A texel centre exactly on a triangle edge of the uv layout can slip between the two
    # triangles (about 0.3 % of the texels of a fine sphere grid): look again a hair away.
    si2 = shape.eval_parameterization(uv + mi.Vector2f(_NUDGE[0], _NUDGE[1]))
    si = dr.select(valid, si, si2)
    valid = si.is_valid()
    ds, spec = light.sample_direction(si, mi.Point2f(0.5, 0.5), valid)
    cos_i = dr.dot(si.sh_frame.n, ds.d)
    lit = valid & (cos_i > 0) & (dr.max(spec) > 0)
    if do_shadow:
        occ = world.ray_test(si.spawn_ray_to(ds.p), lit)
        log.shadow_rays += int(np.count_nonzero(np.array(lit)))
        lit = lit & ~occ
    w = spec * cos_i
    if do_fin:
        w = w * _transmitted(mi, cos_i, eta)
    Ed = dr.select(lit, w, 0.0)
    Ei = np.zeros((3, n))
    if integ is not None:
        nv = int(np.count_nonzero(np.array(valid)))
        idx_valid = np.flatnonzero(np.array(valid))
        m = nv * ispp
        sampler = mi.load_dict(log.count({"type": "independent"}))
        sampler.seed(seed, m)
        rep = mi.UInt32(np.repeat(idx_valid, ispp).astype(np.uint32))
        si_r = dr.gather(mi.SurfaceInteraction3f, si, rep)
        wl = mi.warp.square_to_cosine_hemisphere(sampler.next_2d())
        ray = si_r.spawn_ray(si_r.sh_frame.to_world(wl))
        L, _, _ = integ.sample(world, sampler, ray)
        L = mi.Color3f(L)
        if do_fin:
            L = L * _transmitted(mi, mi.Frame3f.cos_theta(wl), eta)
        Lb = _np(L).reshape(3, nv, ispp).mean(axis=2) * math.pi
        Ei[:, idx_valid] = Lb
        log.indirect_rays += m
    return (_np(Ed).reshape(3, n), Ei, np.array(valid, dtype=bool), _np(cos_i),
            _np(si.dp_du).reshape(3, n), _np(si.dp_dv).reshape(3, n),
            _np(si.p).reshape(3, n))


def _irr_scalar(mi, world, shape, light, uvn, eta, do_shadow, do_fin, integ, ispp, seed, log):
    import drjit as dr

    n = uvn.shape[1]
    Ed, Ei = np.zeros((3, n)), np.zeros((3, n))
    valid, cos_i = np.zeros(n, bool), np.zeros(n)
    dpdu, dpdv, pts = np.zeros((3, n)), np.zeros((3, n)), np.zeros((3, n))
    if integ is not None:
        sampler = mi.load_dict(log.count({"type": "independent"}))
        sampler.seed(seed)
    for j in range(n):
        si = shape.eval_parameterization(mi.Point2f(float(uvn[0, j]), float(uvn[1, j])))
        if not bool(si.is_valid()):
            si = shape.eval_parameterization(mi.Point2f(float(uvn[0, j]) + _NUDGE[0],
                                                        float(uvn[1, j]) + _NUDGE[1]))
        if not bool(si.is_valid()):
            continue
        valid[j] = True
        dpdu[:, j], dpdv[:, j] = np.array(si.dp_du), np.array(si.dp_dv)
        pts[:, j] = np.array(si.p)
        ds, spec = light.sample_direction(si, mi.Point2f(0.5, 0.5), True)
        c = float(dr.dot(si.sh_frame.n, ds.d))
        cos_i[j] = c
        sp = np.array(spec, dtype=np.float64)
        if c > 0 and sp.max() > 0:
            occ = False
            if do_shadow:
                occ = bool(world.ray_test(si.spawn_ray_to(ds.p), True))
                log.shadow_rays += 1
            if not occ:
                f = 1.0 - float(mi.fresnel(c, eta)[0]) if do_fin else 1.0
                Ed[:, j] = sp * c * f
        if integ is not None:
            acc = np.zeros(3)
            for _ in range(ispp):
                wl = mi.warp.square_to_cosine_hemisphere(sampler.next_2d())
                ray = si.spawn_ray(si.sh_frame.to_world(wl))
                L, _, _ = integ.sample(world, sampler, ray)
                f = 1.0 - float(mi.fresnel(float(wl[2]), eta)[0]) if do_fin else 1.0
                acc += np.array(L, dtype=np.float64) * f
                sampler.advance()
            Ei[:, j] = acc * math.pi / ispp
            log.indirect_rays += ispp
    return Ed, Ei, valid, cos_i, dpdu, dpdv, pts


# ---- stage 2 + 3 ---------------------------------------------------------------------------
def _transport(rep, irr: Irradiance, log: RenderLog, device=None) -> np.ndarray:
    from .transport import _geometry, transport, transport_method

    t0 = time.perf_counter()
    (W, H), k = irr.layout.sample, irr.layout.kernel
    if _geometry(rep, "render") != (W, H, k):
        w, h, kk = _geometry(rep, "render")
        raise ValueError(f"{type(rep).__name__} {getattr(rep, 'name', '')!r} is of a {w} x {h} "
                         f"sample (k = {kk}), the irradiance of a {W} x {H} sample (k = {k}): "
                         "compute the irradiance with this representation or its data "
                         "(irradiance(scene, rep))")
    pitch = getattr(rep, "pitch_mm", None)
    if pitch is not None and not math.isclose(pitch, irr.layout.pitch_mm, rel_tol=1e-9):
        # the geometry= override of irradiance may mean it; a model of another sample may not
        warnings.warn(f"{type(rep).__name__} {getattr(rep, 'name', '')!r} is of a sample of "
                      f"texel pitch {pitch:g} mm, the irradiance of {irr.layout.pitch_mm:g} "
                      "mm: it is rendered at the irradiance's scale", PitchMismatch,
                      stacklevel=3)
    Wc, Hc = irr.layout.chart
    B = np.zeros((3, Hc, Wc))
    for Es, As, put in irr.layout.to_sample(irr.E, irr.area):
        put(transport(rep, Es, area=As, device=device), B)
        log.transports += 1
    B[:, ~irr.valid] = 0.0
    log.transport_method = transport_method(rep)
    log.seconds["transport"] = time.perf_counter() - t0
    return B


def _radiance(B: np.ndarray) -> np.ndarray:
    """The emitted radiance B / π per texel as the float32 (H, W, 3) texture Mitsuba takes;
    refused past 3.4e34, where Mitsuba's float32 texture and image sums overflow (data of
    1e39 rendered an image of inf pixels without a word)."""
    top = float(np.max(B, initial=0.0)) / math.pi
    if not top <= float(np.finfo(np.float32).max) * 1e-4:
        raise ValueError(f"the exitance reaches {top * math.pi:.3g} (radiance {top:.3g}), "
                         "beyond what Mitsuba's float32 textures and image sums hold (about "
                         "3e34): give the data in units nearer 1 (R' is the fraction of the "
                         "power entering x_i that leaves through x_o, at most 1)")
    return np.ascontiguousarray(np.moveaxis(B, 0, -1) / math.pi, dtype=np.float32)


def _emitter_dict(scene: Scene, B: np.ndarray, eta: float, mi) -> dict:
    L = _radiance(B)
    tex = {"type": "bitmap", "data": mi.TensorXf(L), "raw": True, "filter_type": "bilinear",
           "wrap_mode": "clamp"}
    if scene.has("fresnel_out"):
        return fresnel_emitter(mi, tex, eta)
    return texture_emitter(mi, tex)  # Mitsuba's area, as fresnel_area calls it (emitter docs)


def _camera(mi, scene: Scene, size, spp) -> dict:
    c = scene.camera
    return {"type": "perspective", "fov": c["fov"],
            "to_world": _T(mi)().look_at(origin=c["origin"], target=c["target"], up=c["up"]),
            "film": {"type": "hdrfilm", "width": int(size[0]), "height": int(size[1]),
                     "rfilter": {"type": "box"}, "pixel_format": "rgb"},
            "sampler": {"type": "independent", "sample_count": int(spp)}}


def object_mask(world: Any, shape_id: str) -> np.ndarray:
    """The pixels of ``world``'s first sensor whose centre sees the shape ``shape_id`` first.

    Returns a bool array (h, w) of the film's crop window, as ``mi.render`` lays out the
    image. Image metrics over the whole frame depend on how much of it the object
    fills; over this mask they are the object's own.
    """
    import mitsuba as mi  # in the variant that made ``world``

    sensor, hits = world.sensors()[0], [s for s in world.shapes() if s.id() == shape_id]
    if not hits:
        raise ValueError(f"object_mask: the scene has no shape with id {shape_id!r}")
    film = sensor.film()
    (w, h), (ox, oy), (fw, fh) = film.crop_size(), film.crop_offset(), film.size()
    if _is_jit(mi):
        import drjit as dr

        i = dr.arange(mi.UInt32, int(w) * int(h))
        pos = mi.Point2f((mi.Float(i % w) + 0.5 + ox) / fw, (mi.Float(i // w) + 0.5 + oy) / fh)
        ray, _ = sensor.sample_ray(0.0, 0.5, pos, mi.Point2f(0.5, 0.5))
        si = world.ray_intersect(ray)
        return np.array(si.is_valid() & (si.shape == mi.ShapePtr(hits[0]))).reshape(h, w)
    out = np.zeros((h, w), dtype=bool)
    for y in range(h):
        for x in range(w):
            pos = mi.Point2f((x + 0.5 + ox) / fw, (y + 0.5 + oy) / fh)
            si = world.ray_intersect(sensor.sample_ray(0.0, 0.5, pos, mi.Point2f(0.5, 0.5))[0])
            out[y, x] = bool(si.is_valid()) and si.shape.id() == shape_id
    return out


def _final(irr: Irradiance, B: np.ndarray, log: RenderLog, *, size, spp, seed
           ) -> tuple[np.ndarray, np.ndarray]:
    sc = irr.scene
    t0 = time.perf_counter()
    mi = use(irr.variant)
    em = log.count(_emitter_dict(sc, B, irr.eta, mi))
    log.plugins["mesh"] += 1
    obj = _mesh(mi, "object", irr.mesh.P, irr.mesh.F, irr.mesh.N, irr.mesh.UV,
                bsdf=_interface_bsdf(mi, sc, irr.eta, log), emitter=mi.load_dict(em))
    d = {"type": "scene", "object": obj,
         "integrator": log.count({"type": "path", "max_depth": sc.max_depth}),
         "sensor": log.count(_camera(mi, sc, size, spp))}
    d.update(_surroundings(mi, sc, irr.mesh, log))
    world = mi.load_dict(d)
    img = np.array(mi.render(world, seed=int(seed), spp=int(spp)), dtype=np.float64)[..., :3]
    log.max_depth = sc.max_depth
    log.spp = int(spp)
    log.seconds["final"] = time.perf_counter() - t0
    return img, object_mask(world, "object")  # (after the clock: not the render's work)


def render_with(rep: Any, irr: Irradiance, *, scale: str | None = None, seed: int = 0,
                spp: int | None = None, size: tuple[int, int] | None = None,
                device=None, B: np.ndarray | None = None) -> RenderResult:
    """Stages 2 and 3 for one representation under a shared irradiance.

    Parameters
    ----------
    rep : ScatteringData or representation
        What transports the light (ignored when ``B`` is given).
    irr : Irradiance
        From :func:`irradiance`; shared by the reference and every model.
    scale : str, optional
        Picks the image resolution from the scene (default ``$GENSSS_SCALE``).
    seed : int
        Sampler seed of the final image; use the same one for images to compare.
    spp : int, optional
        Samples per pixel (default the scene's).
    size : (int, int), optional
        Image (width, height), overriding the scene's resolution for ``scale``.
    device : torch device, optional
        For the transport.
    B : ndarray of shape (3, Hc, Wc), optional
        A precomputed exitance (skips the transport).

    Returns
    -------
    RenderResult
    """
    seed, spp = _check_count("seed", seed, 0), _check_count("spp", spp, 1, optional=True)
    log = irr.log.copy()
    if B is None:
        B = _transport(rep, irr, log, device)
    else:
        B = np.asarray(B, dtype=np.float64)
        if B.shape != irr.E.shape:
            raise ValueError(f"B must have shape {irr.E.shape}, got {B.shape}")
        log.seconds["transport"] = 0.0
    size = tuple(size) if size is not None else irr.scene.image_size(scale)
    img, mask = _final(irr, B, log, size=size, spp=spp or irr.scene.spp, seed=seed)
    return RenderResult(image=img, E=irr.E, B=B, area=irr.area, log=log, irradiance=irr,
                        mask=mask)


def render(rep: Any, scene: Scene | str | os.PathLike, *, scale: str | None = None,
           seed: int = 0, variant: str | None = None, spp: int | None = None,
           size: tuple[int, int] | None = None, device=None) -> RenderResult:
    """Render a representation (or the measured data) in a scene: all three stages.

    Parameters
    ----------
    rep : ScatteringData or representation
    scene : Scene, scene name (``data-synth/scenes/NAME.toml``) or path
    scale : str, optional
        Image resolution from the scene's ``[resolution]`` (default ``$GENSSS_SCALE``).
    seed : int
        Seeds the indirect light and the final image's sampler.
    variant : str, optional
    spp : int, optional
    size : (int, int), optional
    device : torch device, optional

    Returns
    -------
    RenderResult

    Examples
    --------
    >>> from gensss.synth import load_material                       # doctest: +SKIP
    >>> from gensss.render import render, irradiance, render_with
    >>> data = load_material("jade", "smoke")
    >>> ref = render(data, "sphere", scale="smoke")
    >>> irr = ref.irradiance                          # share E with a model:
    >>> img = render_with(model, irr, scale="smoke").image
    """
    irr = irradiance(scene, rep, seed=seed, variant=variant)
    return render_with(rep, irr, scale=scale, seed=seed, spp=spp, size=size, device=device)


def _xml_params(params) -> dict[str, str]:
    """``params`` of :func:`render_in_scene` as Mitsuba's XML parser takes them (strings; a
    boolean as ``true``/``false``)."""
    if params is None:
        return {}
    if not isinstance(params, dict):
        raise ValueError(f"params must be a dict of the XML scene's parameters, got "
                         f"{type(params).__name__}")
    out = {}
    for k, v in params.items():
        if not (isinstance(k, str) and k.isidentifier()):
            raise ValueError(f"params: {k!r} is not a parameter name (the name of $name)")
        if isinstance(v, bool):
            out[k] = "true" if v else "false"
        elif isinstance(v, (str, int, float, np.integer, np.floating)):
            out[k] = str(v)
        else:
            raise ValueError(f"params[{k!r}]: give a number, a string or a boolean, got "
                             f"{type(v).__name__}")
    return out


def _check_eta(eta) -> None:
    """``eta`` None (the material's) or a finite index of refraction >= 1 (as a scene file's)."""
    if eta is not None and not (is_positive_real(eta) and eta >= 1.0):
        raise ValueError(f"eta must be a finite index of refraction >= 1, got {eta!r}")


# ---- a representation inside the user's own Mitsuba scene ----------------------------------
def render_in_scene(rep: Any, mitsuba_scene: dict | str | os.PathLike, shape_id: str, *,
                    seed: int = 0, spp: int | None = None, light_samples: int = 16,
                    eta: float | None = None, fresnel_in: bool = False,
                    fresnel_out: bool = False,
                    unit_mm: float | None = None, params: dict | None = None,
                    pitch_mm: float | None = None, variant: str | None = None,
                    device=None) -> RenderResult:
    """Render ``rep`` as the translucent material of one shape of your own Mitsuba 3 scene.

    The shape ``shape_id`` must be a triangle mesh (``ply``, ``obj``, ``serialized`` or a
    ``mitsuba.Mesh``; Mitsuba 3.9's ``rectangle`` does not expose its vertices) with texture
    coordinates whose chart [0, 1]² is the sample (u ↔ texel column, v ↔ row, as ``scale``
    mapping). Its BSDF is kept (use a ``roughplastic`` with a black diffuse lobe for the
    interface's reflection, or none for a pure emitter) and an emitter of the exitance B/π is
    added. Irradiance at the texel points comes from every emitter of the scene (delta lights
    with one sample; the environment and the area lights of other shapes averaged over
    ``light_samples`` random samples), with shadow rays; a shape no light reaches warns. The
    final image uses the scene's own sensor (the first, with a warning where there are more)
    and integrator. The scene is loaded with ``optimize=False``: Mitsuba otherwise merges
    meshes that share a BSDF into one shape without an id.

    Parameters
    ----------
    rep : ScatteringData or representation
    mitsuba_scene : dict or path to a Mitsuba XML file
    shape_id : str
        The id of the translucent shape.
    seed, spp : int
    light_samples : int
    eta : float, optional
        Index of refraction for ``fresnel_in`` and ``fresnel_out`` (default the material's).
    fresnel_in : bool
        Only the light the interface transmits enters: each light's irradiance times
        1 − F(cos θ_i), the dielectric Fresnel reflectance at its angle (the gensss scenes'
        ``fresnel_in`` effect). Off, all of it enters, as when the shape's BSDF is not
        there to reflect any.
    fresnel_out : bool
        Emit through the normalised Fresnel emitter instead of a Lambertian one.
    unit_mm : float, optional
        Millimetres per unit of the scene's coordinates (1000 for a scene in metres). The
        transport works in texels: the light spreads over the data's kernel wherever the
        chart puts it, so a sample stretched over an object larger than its W x H texels of
        ``pitch_mm`` scatters light proportionally farther in the world. Given, the texels'
        world size is compared with the data's pitch and a :class:`PitchMismatch` warning
        says when their median size (sqrt of area) is more than 1.5x off (a pitch not known,
        from ``pitch_mm`` or the representation, is taken as 1 mm, without the warning);
        without ``unit_mm`` the scene's size is not known, and the sample is taken to cover
        the shape's chart.
        Either way ``irradiance.texel_mm`` holds the texels' size along u and v in mm and
        :func:`distortion` of ``irradiance`` reports it against the pitch (with ``unit_mm``
        None the mean texel area is the pitch's square by construction: what it shows is the
        stretch between u and v and across the chart).
    pitch_mm : float, optional
        The data's texel pitch, for a representation that carries none (a model file written
        before models kept it); else ``rep.pitch_mm``.
    params : dict, optional
        Values of an XML scene's ``$name`` parameters (``{"name": value}``; numbers, strings
        and booleans), as ``mitsuba.load_file`` takes them; they replace its ``<default>``
        values.
    variant : str, optional
    device : torch device, optional

    Returns
    -------
    RenderResult
        ``irradiance.scene`` is None-like (no gensss scene); ``irradiance.cos_i`` is the
        cosine of incidence averaged over the lights, weighted by the irradiance each brings
        (the one light's cosine where one light reaches a texel; 0 where none does);
        ``log`` counts what ran.

    Examples
    --------
    >>> import mitsuba as mi                                           # doctest: +SKIP
    >>> scene = {"type": "scene", "integrator": {"type": "path", "max_depth": 5},
    ...          "sensor": {...}, "light": {"type": "spot", ...},
    ...          "bunny": {"type": "ply", "filename": "bunny_with_uvs.ply"}}
    >>> res = render_in_scene(model, scene, "bunny")
    >>> gensss.render.write_exr("bunny.exr", res.image)
    """
    import drjit as dr

    seed, spp = _check_count("seed", seed, 0), _check_count("spp", spp, 1, optional=True)
    light_samples = _check_count("light_samples", light_samples, 1)
    if unit_mm is not None and not is_positive_real(unit_mm):
        raise ValueError(f"unit_mm must be a positive finite number (millimetres per scene "
                         f"unit), got {unit_mm!r}")
    t0 = time.perf_counter()
    mi = use(variant)
    log = RenderLog(variant=mi.variant(), effects=("shadowing",) + (
        ("fresnel_in",) if fresnel_in else ()) + (("fresnel_out",) if fresnel_out else ()))
    _check_eta(eta)
    if isinstance(mitsuba_scene, dict):
        if params:
            raise ValueError("params= give the $name parameters of an XML scene; a scene dict "
                             "holds its values itself")
        ids = [k for k in mitsuba_scene if k != "type"] + [
            v["id"] for v in mitsuba_scene.values() if isinstance(v, dict) and "id" in v]
        if shape_id not in ids:
            raise ValueError(f"the scene dict has no entry {shape_id!r}; entries: "
                             f"{', '.join(k for k in mitsuba_scene if k != 'type')}")
        log.count(mitsuba_scene)
        # optimize=False: Mitsuba merges meshes that share a BSDF into one shape of no id,
        # which made the translucent shape vanish ("the scene has no shape with id ...")
        world = mi.load_dict(mitsuba_scene, optimize=False)
        where = "the scene dict"
    else:
        p = Path(mitsuba_scene).expanduser()
        if not p.is_file():
            raise FileNotFoundError(f"no Mitsuba scene file {p}")
        try:
            ET.parse(p)
        except ET.ParseError as e:
            raise ValueError(f"{p}: not a valid XML file ({e})") from None
        try:  # (optimize=False: see the dict's)
            world = mi.load_file(str(p), optimize=False, **_xml_params(params))
        except RuntimeError as e:  # Mitsuba's message names the file, line and problem
            hint = ("; give its value in params={'name': value}" if "undefined parameter"
                    in str(e) else "")
            raise ValueError(f"{p}: Mitsuba cannot load it: {e}{hint}") from None
        where = str(p)
    if not world.sensors():
        raise ValueError(f"{where} has no sensor: the final image needs a camera")
    if len(world.sensors()) > 1:
        warnings.warn(f"{where} has {len(world.sensors())} sensors; the first renders the "
                      "image", stacklevel=2)
    shapes = [s for s in world.shapes() if s.id() == shape_id]
    if not shapes:  # (an XML's shapes may come from its <include> files: asked of Mitsuba)
        ids = ", ".join(sorted({s.id() for s in world.shapes() if s.id()})) or "none"
        raise ValueError(f"{where} has no shape with id {shape_id!r} (shape ids: {ids})")
    shape = shapes[0]
    if not shape.is_mesh() or "vertex_positions" not in mi.traverse(shape).keys():
        # (Mitsuba 3.9's rectangle is a Mesh whose vertices are not exposed: not usable)
        raise ValueError(f"shape {shape_id!r} is not a triangle mesh with its vertices (a "
                         "'ply', 'obj' or 'serialized' shape, or a mitsuba.Mesh); the "
                         "translucent shape needs one, with a uv chart")
    if not (hasattr(shape, "has_vertex_texcoords") and shape.has_vertex_texcoords()):
        raise ValueError(f"shape {shape_id!r} has no texture coordinates; the translucent "
                         f"shape needs a uv chart")
    if shape.emitter() is not None:
        raise ValueError(f"shape {shape_id!r} is already an emitter")
    W, H = int(rep.width), int(rep.height)
    if pitch_mm is None:
        pitch_mm = getattr(rep, "pitch_mm", None)
    elif not is_positive_real(pitch_mm):
        raise ValueError(f"pitch_mm must be a positive finite number, got {pitch_mm!r}")
    known = pitch_mm is not None
    pitch = float(pitch_mm) if known else 1.0
    if eta is None:
        meta = getattr(rep, "meta", None) or {}
        mats = meta.get("materials") or {}
        eta = float(np.mean([m["eta"] for m in mats.values()])) if mats else 1.5
    eta = float(eta)
    xs = (np.arange(W) + 0.5) / W
    ys = (np.arange(H) + 0.5) / H
    uu, vv = np.meshgrid(xs, ys, indexing="xy")
    n = W * H
    if not _is_jit(mi):
        raise NotImplementedError("render_in_scene needs a JIT variant (llvm_ad_rgb)")
    uv = mi.Point2f(uu.ravel().astype(np.float32), vv.ravel().astype(np.float32))
    si = shape.eval_parameterization(uv)
    valid = si.is_valid()
    E = dr.zeros(mi.Color3f, n)  # one value per texel, even where no light reaches it
    # Σ w·cos θ_i and Σ w over the light samples, w the mean of the channels' irradiance
    cos_sum, w_sum = dr.zeros(mi.Float, n), dr.zeros(mi.Float, n)
    # Every emitter lights the texels: point-like ones and the environment, and the area
    # lights of other shapes (sampled on their surface); only those point-like ones are
    # added to the final scene by hand, an area light comes with its shape.
    lights = [e for e in world.emitters() if not mi.has_flag(e.flags(), mi.EmitterFlags.Surface)]
    sampler = mi.load_dict(log.count({"type": "independent"}))
    for light in world.emitters():
        delta = mi.has_flag(light.flags(), mi.EmitterFlags.Delta)
        m = 1 if delta else int(light_samples)
        for j in range(m):
            if delta:
                s2 = mi.Point2f(0.5, 0.5)
            else:
                sampler.seed((seed * 7919 + j) % 2 ** 32, n)
                s2 = sampler.next_2d()
            ds, spec = light.sample_direction(si, s2, valid)
            cos_i = dr.dot(si.sh_frame.n, ds.d)
            lit = valid & (cos_i > 0) & (dr.max(spec) > 0)
            occ = world.ray_test(si.spawn_ray_to(ds.p), lit)
            log.shadow_rays += int(np.count_nonzero(np.array(lit)))
            w = spec * cos_i
            if fresnel_in:
                w = w * _transmitted(mi, cos_i, eta)
            w = dr.select(lit & ~occ, w, 0.0) / m
            E += w
            grey = (w[0] + w[1] + w[2]) / 3
            cos_sum, w_sum = cos_sum + grey * cos_i, w_sum + grey
    E = _np(E).reshape(3, H, W)
    cos_w = _np(cos_sum).reshape(H, W)
    w_tot = _np(w_sum).reshape(H, W)
    cos_mean = np.where(w_tot > 0, cos_w / np.where(w_tot > 0, w_tot, 1.0), 0.0)
    # a shape with one tangent frame (a rectangle) gives width-1 derivatives: one per texel
    dpdu = np.broadcast_to(_np(si.dp_du).reshape(3, -1), (3, n))
    dpdv = np.broadcast_to(_np(si.dp_dv).reshape(3, -1), (3, n))
    if not E.any():
        warnings.warn(f"no light of {where} reaches shape {shape_id!r} (no emitter, all behind "
                      "it or occluded): the translucent object renders black", UnseenObject,
                      stacklevel=2)
    vmask = np.broadcast_to(np.array(valid, dtype=bool).reshape(-1), (n,)).reshape(H, W)
    area = np.linalg.norm(np.cross(dpdu, dpdv, axis=0), axis=0).reshape(H, W) / n
    area = _fill_flat(np.where(vmask, area, 0.0), vmask)       # world units², as in irradiance
    if not vmask.any():
        raise ValueError(f"shape {shape_id!r}: no texel centre of the {W} x {H} sample lies on "
                         "its uv chart (texture coordinates outside [0, 1]²?)")
    # mm per scene unit: the user's, else the one that spreads the sample over the chart
    s = float(unit_mm) if unit_mm is not None else \
        float(pitch * math.sqrt(vmask.sum() / area[vmask].sum()))
    area = area * s * s
    tmm = np.stack([np.linalg.norm(dpdu, axis=0) / W, np.linalg.norm(dpdv, axis=0) / H]
                   ).reshape(2, H, W) * s * vmask
    ratio = float(np.median(np.sqrt(area[vmask]))) / pitch
    if unit_mm is not None and known and not 1 / 1.5 <= ratio <= 1.5:
        warnings.warn(f"shape {shape_id!r}: its texels are {ratio * pitch:.3g} mm (median, "
                      f"unit_mm={unit_mm:g}), the data's pitch is {pitch:g} mm: the material "
                      f"is drawn {ratio:.3g}x its measured size (its light spreads {ratio:.3g}x "
                      "as far); scale the shape or its uv chart to match", PitchMismatch,
                      stacklevel=2)
    log.texels = n
    log.seconds["irradiance"] = time.perf_counter() - t0
    lay = Layout("scale", (W, H), (W, H), int(rep.kernel), float(pitch), (pitch, pitch),
                 mm_per_unit=s)
    irr = Irradiance(scene=None, layout=lay, mesh=None, E=E, E_direct=E,  # type: ignore
                     E_indirect=np.zeros_like(E), area=area, valid=vmask,
                     cos_i=cos_mean, texel_mm=tmm, eta=eta,
                     seed=int(seed), log=log, variant=mi.variant())
    B = _transport(rep, irr, log, device)
    t1 = time.perf_counter()
    L = _radiance(B)
    tex = {"type": "bitmap", "data": mi.TensorXf(L), "raw": True, "filter_type": "bilinear",
           "wrap_mode": "clamp"}
    em = fresnel_emitter(mi, tex, eta) if fresnel_out else texture_emitter(mi, tex)
    if not world.emitters() and "sampling_weight" in em:  # Mitsuba refuses all-zero weights
        em["sampling_weight"] = 1.0
    log.count(em)
    P = _np(mi.traverse(shape)["vertex_positions"]).reshape(-1, 3)
    prm = mi.traverse(shape)
    F = np.array(prm["faces"]).reshape(-1, 3)
    UV = _np(prm["vertex_texcoords"]).reshape(-1, 2)
    N = _np(prm["vertex_normals"]).reshape(-1, 3) if shape.has_vertex_normals() else None
    if N is None:
        N = np.zeros_like(P)
        fn = np.cross(P[F[:, 1]] - P[F[:, 0]], P[F[:, 2]] - P[F[:, 0]])
        for j in range(3):
            np.add.at(N, F[:, j], fn)
        N /= np.maximum(np.linalg.norm(N, axis=1, keepdims=True), 1e-30)
    log.plugins["mesh"] += 1
    obj = _mesh(mi, shape_id, P, F, N, UV, bsdf=shape.bsdf(), emitter=mi.load_dict(em))
    d: dict[str, Any] = {"type": "scene", "integrator": world.integrator(),
                         "sensor": world.sensors()[0], shape_id: obj}
    for j, s in enumerate(world.shapes()):
        if s.id() != shape_id:
            d[f"_shape{j}"] = s
    for j, e in enumerate(lights):
        d[f"_light{j}"] = e
    new = mi.load_dict(d)
    img = np.array(mi.render(new, seed=int(seed), spp=spp or 0), dtype=np.float64)[..., :3]
    log.spp = spp
    log.seconds["final"] = time.perf_counter() - t1
    return RenderResult(image=img, E=E, B=B, area=area, log=log, irradiance=irr,
                        mask=object_mask(new, shape_id))


def describe_scenes(scale: str | None = None, names=None) -> list[dict]:
    """Per shipped scene: object, material, chart, world size and measured texel distortion.

    Parameters
    ----------
    scale : str, optional
        Which scale's sample geometry (default ``$GENSSS_SCALE``).
    names : list of str, optional
        Scene names (default all in ``data-synth/scenes``).

    Returns
    -------
    list of dict
        ``scene``, ``shape``, ``material``, ``chart`` (Wc, Hc), ``sample`` (W, H),
        ``mm_per_unit``, ``distortion`` (as :func:`distortion`), ``seams``, ``effects``,
        ``max_depth``. Only the geometry is evaluated (no image is rendered).
    """
    from ..scale import current
    from ..synth.recipes import recipe, scaled_geometry
    from .scene import list_scenes

    sc_name = current(scale)
    rows = []
    for n in names or list_scenes():
        sc = load_scene(n)
        g = scaled_geometry(recipe(sc.material), sc_name)
        irr = irradiance(sc.with_effects([]), geometry=(g["width"], g["height"], g["kernel"],
                                                         g["pitch_mm"]), eta=1.0)
        rows.append({"scene": n, "shape": sc.object["shape"], "material": sc.material,
                     "chart": irr.layout.chart, "sample": irr.layout.sample,
                     "mm_per_unit": irr.layout.mm_per_unit, "distortion": distortion(irr),
                     "seams": sc.seams, "effects": sc.effects, "max_depth": sc.max_depth})
    return rows
