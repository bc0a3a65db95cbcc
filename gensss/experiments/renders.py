"""Chapters 12 ("Rendering"), 13 ("Render time and accuracy against K") and 14 ("Renders"):
the texture-space renderer on the book's scenes, and the paper's rendered figures (Figs 9b,
9d, 10, 11, 14, 16), Table 4 and Table 2's image columns.

Every render is of the comparison chapters' data and fits (:mod:`.comparison.common`: the
same crop, the same cached models, so no model is fitted twice), in the scene that shows the
material (``settings("render")["scenes"]``) with the whole sample mapped onto the object,
and goes through the result cache (an ``.npz`` per image), so a chapter re-executes in
seconds. A model's image and its reference (the measured data) share the irradiance E and
the final image's sampler seed, so their difference is the representation's, not Monte
Carlo noise. Images are compared as they are shown (:func:`gensss.render.compare`): at the
exposure that shows the reference's 99.5th-percentile value as white, PSNR and CIEDE2000
of the displayed images.

Times. Each render records its three stages (:class:`gensss.render.RenderLog`):
irradiance (shared by every representation in a scene), transport and the final Mitsuba
image. The transport, the only stage whose work depends on the representation, is also
timed ``transport_repeat`` times after the render (the representation's precomputation
done once, as a renderer drawing many frames would) and its median reported as
``transport_median``. Mitsuba compiles its kernels on first use: the first image of every
configuration in a process follows an untimed one-sample image (:data:`_WARM`). Times are
those of the run that filled the cache, on a machine shared with other jobs. Where times are
compared (Table 4's transport ratios, chapter 12's effects, Fig. 9d) they are taken in
rounds that time every candidate once, in turn, and the fastest round is kept.

Experiment functions (plain numbers and arrays):

- chapter 12: :func:`pipeline`, :func:`scene_objects`, :func:`effects`;
- chapter 13: :func:`k_sweep_renders` (Figs 9b, 9d), :func:`table4`, :func:`render_cost`
  (accuracy against render time);
- chapter 14: :func:`fig10`, :func:`fig11`, :func:`fig14`, :func:`fig16_renders`,
  :func:`table2_images`;
- :func:`time_findings` (chapter 13's statements and verdicts), :func:`findings` (chapter
  14's) and :func:`effects_findings` (chapter 12's): each chapter and the claims ledger
  read the same function.

Two chapters, not one, so that a build with two kernels computes Table 3's size search
(chapter 13's Table 4) beside the fits of Figs 11 and 14 (chapter 14).
"""

from __future__ import annotations

import io
import json
import time
from functools import lru_cache

import numpy as np

from .. import scale as _scale
from .._io import atomic_write
from ..data import ScatteringData
from . import ledger as _ledger
from .cache import cached, cached_json
from .comparison.common import (
    METHOD_LABELS,
    comparison_data,
    comparison_settings,
    dkey,
    evaluated,
    fit_representation,
    gensss_kwargs,
    limited,
    method_kwargs,
    pareto_front,
    verdict,
)
from .paper import (
    ALL,
    FIG10,
    FIG11,
    FIG14,
    FIG16,
    TABLE2,
    TABLE2_PSNR_RANGE,
    TABLE3_MATERIALS,
    TABLE4,
)
from .settings import settings

__all__ = ["render_settings", "scene_for", "representation", "rendered", "metrics",
           "pipeline", "scene_objects", "effects", "effects_findings", "k_sweep_renders",
           "sweep_transport", "linear_fit", "cost_fit", "exact_transport_fit", "fig10",
           "fig11", "fig14", "fig16_renders", "table4", "table2_images", "render_cost",
           "findings", "time_findings", "table4_ordering", "transport_rounds",
           "JND", "PLAUSIBLE_PSNR", "PLAUSIBLE_DE", "VISIBLE_DE", "LINEAR_R2", "CLIP_P",
           "SIMILAR_TIME", "nested_f_test",
           "HOMOGENEOUS_PSNR"]

#: The just-noticeable difference in CIEDE2000 that both image criteria below use (2.3, the
#: usual value; the two had used 2 and 2.3).
JND = 2.3
#: Our criterion for "K = 1 is already plausible" (the paper says so without a number): on
#: every Fig. 10 material, image PSNR against the reference of at least 30 dB and a mean
#: CIEDE2000 of at most :data:`JND`, both over the object's pixels (over the frame they
#: depend on how much of it the object fills), at the exposure the figures show. (On the
#: median of the materials, either one, it had passed artificial stone, whose K = 1 render
#: is visibly off colour.)
PLAUSIBLE_PSNR = 30.0
PLAUSIBLE_DE = JND
#: An effect "changes the image" when switching it off moves the 95th percentile of the
#: per-pixel CIEDE2000 over the object's pixels to :data:`JND` or more.
VISIBLE_DE = JND
#: "Render time linear in K" holds when a straight line explains at least this share of the
#: variance of the transport seconds over K (R²), as the issue's speed target asks.
LINEAR_R2 = 0.98
#: "The exact transport's time is K convolutions plus its clipped entries" holds when, on
#: top of R² ≥ LINEAR_R2, the clip's terms explain time that K alone leaves: an F-test of
#: the fit to both against the line in K (nested least squares) below this p-value, with a
#: positive cost per clipped entry. (R² ≥ LINEAR_R2 alone could not tell the two apart: K
#: alone reached it too.)
CLIP_P = 0.01
#: "GenSSS ≈ SubEdit" in Table 4's ordering: their transport seconds within this factor of
#: each other (the paper's differ by 1-4 %; ours are milliseconds on a shared machine).
SIMILAR_TIME = 1.5
#: The image of the rank-1 SVD of the homogeneous data G' equals that of G' (the paper's
#: "RMSE = 0", in the image) when the PSNR between them is at least this: both go through a
#: float32 texture (about 7 digits, ~140 dB), and 60 dB is far below any visible change.
HOMOGENEOUS_PSNR = 60.0


def render_settings(scale: str | None = None) -> dict:
    """``settings("render", scale)`` (see :mod:`gensss.experiments.settings`)."""
    return settings("render", scale)


def scene_for(material: str, scale: str | None = None, scene: str | None = None,
              effects=None):
    """The :class:`gensss.render.Scene` that shows ``material`` (or ``scene``), with the
    render settings' mapping, the image size of the settings (if any) and ``effects``
    instead of the scene's own (None: the scene's)."""
    from ..render import load_scene

    s = render_settings(scale)
    name = scene or s["scenes"][material]
    sc = load_scene(name)
    if s["mapping"]:
        sc = sc.replace(mapping={"mode": s["mapping"]})
    if effects is not None:
        sc = sc.with_effects(effects)
    return sc


def _size(sc_obj, scale: str) -> tuple[int, int]:
    s = render_settings(scale)
    return tuple(s["size"]) if s["size"] else tuple(sc_obj.image_size(scale))


#: Configurations (scene, effects, size, spp) whose Mitsuba kernels this process compiled;
#: the first image of each is preceded by a one-sample image of the same size, and the
#: first irradiance of each scene and effects by an untimed one, so that no time reported
#: includes the JIT's compilation (about 1.5 s per configuration, 6 s for the process's
#: first irradiance, measured on the book machine).
_WARM: set = set()


@lru_cache(maxsize=8)
def _irradiance(scene: str, material: str, scale: str, effects: tuple):
    from ..render import irradiance

    s = render_settings(scale)
    scn, data = scene_for(material, scale, scene, effects), comparison_data(material, scale)
    if ("irradiance", scene, effects) not in _WARM:
        irradiance(scn, data, seed=s["seed"])
        _WARM.add(("irradiance", scene, effects))
    return irradiance(scn, data, seed=s["seed"])


def _homogeneous_data(material: str, scale: str) -> ScatteringData:
    """The homogeneous data G' (every row g(d)) of the material: Sect. 6's matrix."""
    m = fit_representation(material, "homogeneous", scale)
    d = comparison_data(material, scale)
    return ScatteringData(m.reconstruct(), width=d.width, height=d.height, kernel=d.kernel,
                          pitch_mm=d.pitch_mm, name=f"{d.name}-G'", meta=d.meta)


def representation(material: str, method: str, scale: str | None = None, **params):
    """What transports the light: ``"measured"`` (the comparison data), ``"homogeneous_data"``
    (the homogeneous data G' itself, transported by the direct gather), ``"homogeneous_rank1"``
    (the rank-1 SVD f_1 h_1 of G', Sect. 6's representation) or a cached fit of
    :func:`gensss.experiments.comparison.common.fit_representation`."""
    sc = _scale.current(scale)
    if method == "measured":
        return comparison_data(material, sc)
    if method == "homogeneous_data":
        return _homogeneous_data(material, sc)
    if method == "homogeneous_rank1":  # Sect. 6: "we represent it with a rank-1 ... SVD"
        from ..baselines import fit_svd

        return fit_svd(_homogeneous_data(material, sc), K=1)
    return fit_representation(material, method, sc, **params)


def _save_npz(obj: dict, path) -> None:
    arrays = {k: v for k, v in obj.items() if isinstance(v, np.ndarray)}
    rest = {k: v for k, v in obj.items() if not isinstance(v, np.ndarray)}
    buf = io.BytesIO()
    np.savez(buf, **arrays, _meta=np.array(json.dumps(rest)))
    atomic_write(path, buf.getvalue())


def _load_npz(path) -> dict:
    with np.load(path, allow_pickle=False) as z:
        out = {k: z[k] for k in z.files if k != "_meta"}
        out.update(json.loads(str(z["_meta"])))
    return out


def _steady_allocator() -> bool:
    """Make this process's allocator keep the memory it frees (glibc: no ``mmap`` for large
    blocks, no trimming), so that a timed transport reuses its temporaries as a renderer
    drawing frames reuses its buffers. Otherwise each call's large temporaries are mapped
    fresh and page-faulted: measured on blue wax's Table 4 transports, the measured data
    took 38.9 ms against 10.8 ms and GenSSS K = 5 9.6 ms against 3.3 ms, and which of the
    two a process saw depended on its history (Table 4's mean ratios moved 2x between
    builds). Process-wide and lasting (one chapter's kernel); elsewhere than glibc a no-op.
    Returns whether it applied."""
    import ctypes
    import ctypes.util
    import platform

    if platform.libc_ver()[0] != "glibc":
        return False
    libc = ctypes.CDLL(ctypes.util.find_library("c"))
    M_TRIM_THRESHOLD, M_MMAP_MAX = -1, -4
    return bool(libc.mallopt(M_MMAP_MAX, 0)) & bool(libc.mallopt(M_TRIM_THRESHOLD, 2**31 - 1))


def _transport_once(rep, pieces, fn) -> float:
    """Seconds of one transport ``fn(rep, E, area=A)`` of the irradiance's pieces."""
    t0 = time.perf_counter()
    for Es, As, _put in pieces:
        fn(rep, Es, area=As)
    return time.perf_counter() - t0


def _transport_seconds(rep, irr, repeat: int) -> float:
    """Median seconds of ``repeat`` transports (:func:`gensss.render.transport.transport`)
    of the irradiance ``irr``, after the render's own call, so what a renderer precomputes
    once is built."""
    from ..render.transport import transport

    _steady_allocator()
    pieces = irr.layout.to_sample(irr.E, irr.area)
    return float(np.median([_transport_once(rep, pieces, transport)
                            for _ in range(max(1, int(repeat)))]))


def _linear_gensss(rep, E, area=None):
    """GenSSS transported without the clip outside its range (what a renderer built on the
    paper's description does: K FFT convolutions plus the direct sum within the range)."""
    from ..render.transport import gensss_transport

    return gensss_transport(rep, E, area=area, clip=False)


def _method_key(material: str, method: str, sc: str, params: dict) -> dict:
    if method == "gensss":
        return {"gensss": gensss_kwargs(sc), "K": int(params.get("K", comparison_settings(
            sc)["kmax"]))}
    if method in ("measured", "homogeneous_data", "homogeneous_rank1"):
        return {}
    return {"params": method_kwargs(method, sc, params)}


def rendered(material: str, method: str = "measured", scale: str | None = None, *,
             scene: str | None = None, effects=None, **params) -> dict:
    """One image of ``material`` represented by ``method`` (cached).

    Parameters
    ----------
    material : str
    method : {'measured', 'homogeneous_data', 'homogeneous_rank1', 'gensss', 'svd', 'tucker',
        'nmf', 'subedit', 'homogeneous'}
    scene : str, optional
        Default: the material's scene of the render settings.
    effects : sequence of str, optional
        Declared effects instead of the scene's own.
    **params
        The representation's size (``K``, ``rank``, ``degree``, ``n_samples``).

    Returns
    -------
    dict
        ``image`` (h, w, 3) float32 linear radiance, ``E`` and ``B`` (3, Hc, Wc) float32,
        ``seconds`` {irradiance, transport, transport_median, final, total} (total =
        irradiance + transport_median + final; GenSSS without the clip:
        :func:`sweep_transport`), ``log`` (shadow_rays, indirect_rays,
        plugins, max_depth, indirect_max_depth, spp, texels, transport_method), ``bytes``
        (the representation's storage), ``scene``, ``effects``, ``size``.
    """
    sc = _scale.current(scale)
    s = render_settings(sc)
    scn = scene_for(material, sc, scene, effects)
    eff = tuple(scn.effects)
    size = _size(scn, sc)
    key = {"kind": "render.image", "data": dkey(material, sc), "method": method,
           "rep": _method_key(material, method, sc, params), "scene": list(scn.key()),
           "effects": list(eff), "size": list(size), "spp": s["spp"], "seed": s["seed"],
           "repeat": s["transport_repeat"]}

    def compute():
        from ..render import render_with

        irr = _irradiance(scn.name, material, sc, eff)
        rep = representation(material, method, sc, **params)
        wk = (scn.name, eff, size, s["spp"])
        if wk not in _WARM:
            # one sample per pixel compiles the same kernels (measured: the next 16-spp
            # image then takes its warm time) at a fraction of the cost
            render_with(rep, irr, seed=s["seed"], spp=1, size=size)
            _WARM.add(wk)
        res = render_with(rep, irr, seed=s["seed"], spp=s["spp"], size=size)
        tm = _transport_seconds(rep, irr, s["transport_repeat"])
        sec = {k: float(v) for k, v in res.log.seconds.items()}
        sec["transport_median"] = tm
        sec["total"] = sec["irradiance"] + tm + sec["final"]
        lg = res.log
        b = int(rep.storage_bytes()) if hasattr(rep, "storage_bytes") else int(
            rep.values.size * 8)
        return {"image": res.image.astype(np.float32), "mask": res.mask,
                "E": res.E.astype(np.float32),
                "B": res.B.astype(np.float32), "area": res.area.astype(np.float32),
                "seconds": sec, "bytes": b, "scene": scn.name, "effects": list(eff),
                "size": list(size),
                "log": {"shadow_rays": int(lg.shadow_rays), "indirect_rays": int(lg.indirect_rays),
                        "plugins": dict(lg.plugins), "max_depth": lg.max_depth,
                        "indirect_max_depth": lg.indirect_max_depth, "spp": lg.spp,
                        "texels": int(lg.texels), "transport_method": lg.transport_method}}

    tag = "-".join(f"{k}{v}" for k, v in sorted(params.items()))
    name = f"render-{scn.name}-{material}-{method}{'-' + tag if tag else ''}"
    if effects is not None:
        name += "-effects-" + ("-".join(eff) or "none")
    return cached(key, limited(sc, compute), _save_npz, _load_npz, name=name, scale=sc)


def metrics(reference: dict, test: dict) -> dict:
    """:func:`gensss.render.compare` of two :func:`rendered` images at the exposure the
    figures show them with (the reference's 99.5th-percentile value as white): RMSE of the
    linear radiance, PSNR and CIEDE2000 (mean / 95th percentile / max) of the displayed
    images, over the frame
    and, ``object_`` before the names, over the reference's object pixels (its ``mask``:
    both images share the camera)."""
    from ..render import compare

    return compare(reference["image"], test["image"], mask=reference["mask"])


def _row(material: str, method: str, sc: str, ref: dict | None = None, **params) -> dict:
    """A rendered image with its metrics against the measured reference of its scene."""
    ref = ref if ref is not None else rendered(material, "measured", sc)
    img = rendered(material, method, sc, **params)
    return {"material": material, "method": method, "label": METHOD_LABELS.get(method, method),
            "params": dict(params), "image": img["image"], "seconds": img["seconds"],
            "bytes": img["bytes"], "scene": img["scene"], **metrics(ref, img)}


# =========================================================================== chapter 12


def pipeline(scale: str | None = None) -> dict:
    """The pipeline on one scene (``settings("render")["pipeline"]``) with its material's
    measured data: E and B on the chart, the final image, the stage seconds, what the
    renderer ran (its log) and the energy balance Σ B·A ≤ Σ E·A."""
    sc = _scale.current(scale)
    s = render_settings(sc)
    from ..render import load_scene

    material = load_scene(s["pipeline"]).material
    r = rendered(material, "measured", sc, scene=s["pipeline"])
    A = r["area"].astype(np.float64)
    phi_in = float((r["E"] * A).sum())
    phi_out = float((r["B"] * A).sum())
    return {"scale": sc, "scene": s["pipeline"], "material": material, "E": r["E"],
            "B": r["B"], "image": r["image"], "seconds": r["seconds"], "log": r["log"],
            "effects": r["effects"], "power_in": phi_in, "power_out": phi_out,
            "size": r["size"], "spp": s["spp"]}


def scene_objects(scale: str | None = None) -> dict:
    """Per scene file: its object, material, effects, chart, the measured texel distortion
    against the data's pitch (:func:`gensss.render.distortion`: min / median / max of the
    texel's size along u, along v and √area over the pitch) and where its seams are, for
    the data and mapping the render chapters use (:func:`gensss.render.describe_scenes`
    gives the same for each scene's own mapping and the full sample)."""
    from ..render import distortion, list_scenes, load_scene

    sc = _scale.current(scale)
    out = {}
    for name in list_scenes():
        scn = load_scene(name)
        mat = scn.material

        def compute(name=name, scn=scn, mat=mat):
            irr = _irradiance(name, mat, sc, tuple(scene_for(mat, sc, name).effects))
            return {"distortion": distortion(irr), "chart": list(irr.layout.chart),
                    "texels_valid": int(irr.valid.sum()),
                    "mm_per_unit": float(irr.layout.mm_per_unit)}

        d = cached_json({"kind": "render.objects", "data": dkey(mat, sc), "scene": name,
                         "mapping": render_settings(sc)["mapping"]},
                        limited(sc, compute), name=f"render-objects-{name}", scale=sc)
        out[name] = {"shape": scn.object["shape"], "material": mat,
                     "effects": list(scn.effects), "description": scn.description,
                     "seams": " ".join(scn.seams.split()), **d}
    return {"scale": sc, "scenes": out}


def effects(scale: str | None = None) -> dict:
    """Per scene of ``effects_scenes``: the measured data rendered with every effect the
    renderer has (:data:`gensss.render.EFFECTS`), with each switched off in turn, and with
    the effects the scene file declares (same irradiance seed, same sampler seed), so that
    :func:`effects_findings` can check the declaration against what each effect changes.

    Seconds are the irradiance and final stages (those an effect changes) timed in
    ``effects_rounds`` rounds (:func:`effects_timing`): a single run's difference was the
    machine's jitter as often as the effect's cost (savings of -0.14 s on 0.5 s renders).

    Returns ``{"scale", "scenes": {scene: {"material", "declared" (the scene file's
    effects), "all": {seconds, log, image, rounds}, "as_declared" (as each "off" entry,
    against "all"), "off": {effect: {seconds, log, image, rounds, rmse, psnr, delta_e_mean,
    delta_e_p95, delta_e_max and the same over the object's pixels (``object_rmse`` …,
    :func:`metrics`), "saves": the fastest round of the full render minus this
    one's, "jitter": the larger of the two configurations' gap between their two fastest
    rounds (other jobs only add time, so the fastest round is the estimate and the next one
    says how far it can be trusted), "uncertainty": the larger of the jitter and the noise
    floor}}, "control": the full render's fastest round minus that of the same render timed
    again at the end of each round}}, "noise": the largest |control| over the scenes}``;
    ``rounds`` are the irradiance + final seconds of each round.

    The control is a placebo: the same configuration against itself, so any difference it
    shows is the timing's own error. Within a run the rounds agreed to a few milliseconds
    (the jitter) while two runs of this timing differed by up to 0.04 s for the same
    configuration: the torus's saving without fresnel_out read -0.029 ± 0.008 s in the
    book's run and +0.013 s in a run by itself. The noise floor is that error as the run
    itself measures it.
    """
    sc = _scale.current(scale)
    s = render_settings(sc)
    timing = effects_timing(sc)
    out = {}
    for name in s["effects_scenes"]:
        from ..render import EFFECTS, load_scene

        scn = load_scene(name)
        mat = scn.material
        full = rendered(mat, "measured", sc, scene=name, effects=list(EFFECTS))
        t_all = timing[name]["all"]
        control = min(t_all) - min(timing[name]["again"])

        def against_full(r, t, full=full, t_all=t_all):
            return {"seconds": r["seconds"], "log": r["log"], "effects": r["effects"],
                    **metrics(full, r),
                    "rounds": t, "saves": min(t_all) - min(t),
                    "jitter": max(_gap(t_all), _gap(t)), "image": r["image"]}

        off = {e: against_full(rendered(mat, "measured", sc, scene=name,
                                        effects=[x for x in EFFECTS if x != e]),
                               timing[name]["off"][e]) for e in EFFECTS}
        declared = against_full(rendered(mat, "measured", sc, scene=name),
                                timing[name]["declared"])
        out[name] = {"material": mat, "declared": list(scn.effects),
                     "all": {"seconds": full["seconds"], "log": full["log"],
                             "effects": full["effects"],
                             "image": full["image"], "rounds": t_all},
                     "off": off, "as_declared": declared, "control": control}
    noise = max((abs(v["control"]) for v in out.values()), default=0.0)
    for v in out.values():
        for o in [*v["off"].values(), v["as_declared"]]:
            o["uncertainty"] = max(o["jitter"], noise)
    return {"scale": sc, "scenes": out, "rounds": int(s["effects_rounds"]), "noise": noise}


def _gap(t) -> float:
    """The second-fastest minus the fastest of the timing rounds ``t``."""
    a, b = sorted(t)[:2]
    return b - a


def effects_timing(scale: str | None = None) -> dict:
    """The irradiance + final seconds of each scene of ``effects_scenes`` with every effect,
    with each switched off and as the scene declares them, in ``effects_rounds`` rounds
    (cached).

    Each round renders every configuration once, in turn, so that the machine's drift
    touches them alike, and the full render once more at its end (``"again"``, the control
    of :func:`effects`); one untimed round first compiles Mitsuba's kernels. The fastest
    round is the closest to the work (other jobs only ever add time, as in
    :func:`sweep_transport`). Returns ``{scene: {"all": [s, ...], "off": {effect: [s, ...]},
    "declared": [s, ...], "again": [s, ...]}}``.
    """
    sc = _scale.current(scale)
    s = render_settings(sc)
    out = {}
    for name in s["effects_scenes"]:
        from ..render import EFFECTS, load_scene

        scn = load_scene(name)
        mat = scn.material
        configs = {None: EFFECTS, **{e: tuple(x for x in EFFECTS if x != e) for e in EFFECTS},
                   "declared": tuple(scn.effects), "again": EFFECTS}
        key = {"kind": "render.effects_timing", "data": dkey(mat, sc),
               "scene": list(scene_for(mat, sc, name).key()),
               "effects": [list(eff) for eff in configs.values()],
               "size": list(_size(scn, sc)), "spp": s["spp"], "seed": s["seed"],
               "rounds": s["effects_rounds"]}

        def compute(name=name, mat=mat, configs=configs):
            from ..render import irradiance, render_with

            data = representation(mat, "measured", sc)
            _steady_allocator()
            times = {k: [] for k in configs}
            for r in range(1 + s["effects_rounds"]):  # round 0 compiles, untimed
                for k, eff in configs.items():
                    scn_k = scene_for(mat, sc, name, eff)
                    irr = irradiance(scn_k, data, seed=s["seed"])
                    res = render_with(data, irr, seed=s["seed"], spp=s["spp"],
                                      size=_size(scn_k, sc))
                    if r:
                        times[k].append(float(irr.log.seconds["irradiance"]
                                              + res.log.seconds["final"]))
            return {"all": times[None], "again": times["again"], "declared": times["declared"],
                    "off": {e: times[e] for e in configs if e not in (None, "again",
                                                                         "declared")}}

        out[name] = cached_json(key, limited(sc, compute), name=f"render-effects-timing-{name}",
                                scale=sc)
    return out


def effects_findings(scale: str | None = None) -> dict:
    """Chapter 12's statements: per scene, the effects that change the image visibly
    (95th percentile CIEDE2000 over the object's pixels ≥ :data:`VISIBLE_DE` when switched
    off from the render with every effect: those it *calls for*) and those that do not, and
    per effect the work it adds (shadow rays, indirect rays, plugins, max_depth);
    ``costly``: per scene, the effects whose time saved exceeds its uncertainty (the jitter,
    or the noise floor of :func:`effects` where larger); ``slower_without`` those whose render
    without them took longer by more than that; ``missing`` the effects a scene calls for and
    does not declare, ``needless`` those it declares and does not call for, ``suffices``
    whether its render as declared is within the criterion of the one with every effect
    (all of them left out at once, not one at a time); ``verdicts`` the ledger's row."""
    from ..render import EFFECTS

    ef = effects(scale)
    visible, invisible, costly, slower, missing, needless, suffices = ({} for _ in range(7))
    for name, v in ef["scenes"].items():
        de = {e: o["object_delta_e_p95"] for e, o in v["off"].items()}
        visible[name] = [e for e, d in de.items() if d >= VISIBLE_DE]
        invisible[name] = [e for e, d in de.items() if d < VISIBLE_DE]
        # beyond the uncertainty as the table prints both, to the millisecond (-0.016 s
        # against ±0.016 s read as "beyond" on the unrounded numbers)
        ms = {e: (round(o["saves"], 3), round(o["uncertainty"], 3)) for e, o in v["off"].items()}
        costly[name] = [e for e, (sv, u) in ms.items() if sv > u]
        slower[name] = [e for e, (sv, u) in ms.items() if sv < -u]
        missing[name] = [e for e in visible[name] if e not in v["declared"]]
        needless[name] = [e for e in v["declared"] if e in invisible[name]]
        suffices[name] = v["as_declared"]["object_delta_e_p95"] < VISIBLE_DE
    ok = not any(missing.values()) and not any(needless.values()) and all(suffices.values())
    said = "; ".join(
        f"{n}: {', '.join(v['declared']) or 'none'} (as declared p95 ΔE "
        f"{v['as_declared']['object_delta_e_p95']:.2f}, saves "
        f"{v['as_declared']['saves']:+.3f} s)" for n, v in ef["scenes"].items())
    faults = {n: ([f"calls for {', '.join(missing[n])} undeclared"] if missing[n] else [])
              + ([f"declares {', '.join(needless[n])} needlessly"] if needless[n] else [])
              + ([] if suffices[n] else ["its declared render is visibly off"])
              for n in ef["scenes"]}
    wrong = "; ".join(f"{n}: {', '.join(f)}" for n, f in faults.items() if f)
    rows = [_ledger.row(
        "Ours: each scene computes only the effects it calls for, and they suffice",
        "— (the paper renders every scene with the same setup)",
        said, _ledger.HOLDS if ok else _ledger.DOES_NOT_HOLD,
        "gensss.experiments.renders.effects_findings",
        (wrong + ". " if wrong else "") + "an effect is called for when switching it off "
        f"from the render with all {len(EFFECTS)} effects moves the object's 95th-percentile "
        f"CIEDE2000 to {VISIBLE_DE:g} or more; the declared render must stay below that "
        "against the render with all of them",
        origin="ours")]
    return dict(ef, visible=visible, invisible=invisible, costly=costly, slower_without=slower,
                missing=missing, needless=needless, suffices=suffices, criterion=VISIBLE_DE,
                verdicts=rows)


# =========================================================================== chapter 13


def cost_fit(columns: dict, y) -> dict:
    """Least-squares y ≈ c + Σ_j a_j x_j over the named ``columns`` (a column that is zero
    everywhere is left out, its coefficient 0), and its R² (1 − SS_res / SS_tot; 1 for a
    constant y fitted exactly)."""
    y = np.asarray(y, float)
    names = [n for n, x in columns.items() if np.any(np.asarray(x, float) != 0)]
    X = np.column_stack([np.ones_like(y)] + [np.asarray(columns[n], float) for n in names])
    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
    res = y - X @ coef
    tot = float(((y - y.mean()) ** 2).sum())
    return {"intercept": float(coef[0]),
            "coef": {n: float(coef[1 + names.index(n)]) if n in names else 0.0
                     for n in columns},
            "r2": 1.0 - float((res ** 2).sum()) / tot if tot > 0 else 1.0,
            "n": int(y.size), "n_params": int(X.shape[1])}


def nested_f_test(small: dict, big: dict) -> dict:
    """F-test of a least-squares fit (:func:`cost_fit`) against one with fewer columns on the
    same points: do the extra columns explain what the smaller fit leaves? Returns ``F``
    and its ``p`` (scipy's F distribution; p = 0 for a perfect larger fit, 1 where it has
    no extra column or explains nothing more)."""
    from scipy import stats

    q, dof = big["n_params"] - small["n_params"], big["n"] - big["n_params"]
    gain, left = big["r2"] - small["r2"], 1.0 - big["r2"]
    if q <= 0 or dof <= 0 or gain <= 0:
        return {"F": 0.0, "p": 1.0, "q": max(q, 0), "dof": max(dof, 0)}
    F = np.inf if left <= 0 else (gain / q) / (left / dof)
    return {"F": float(F), "p": 0.0 if not np.isfinite(F) else float(stats.f.sf(F, q, dof)),
            "q": int(q), "dof": int(dof)}


def exact_transport_fit(K, n_clip, n_recomputed, seconds) -> dict:
    """The exact transport's seconds fitted to its work (:func:`cost_fit`): K convolutions,
    the entries of its sparse clip correction, and K per channel whose correction is
    recomputed per call (:func:`gensss.render.transport.clip_work`)."""
    K = np.asarray(K)
    return cost_fit({"K": K, "n_clip": n_clip, "K_recomputed": K * np.asarray(n_recomputed)},
                    seconds)


def linear_fit(x, y) -> dict:
    """Least-squares line y ≈ a + b x and its R² (:func:`cost_fit` with one column)."""
    f = cost_fit({"x": x}, y)
    return {"intercept": f["intercept"], "slope": f["coef"]["x"], "r2": f["r2"], "n": f["n"],
            "n_params": f["n_params"]}


def sweep_transport(scale: str | None = None) -> dict:
    """Fig. 9d's transport seconds: GenSSS at every K of the sweep transporting the sweep
    scene's irradiance, exact (:func:`gensss.render.transport.transport`) and without the
    clip (the paper's renderer), each timed in rounds (``sweep_rounds`` of them; in each
    round every K once, in turn), each model's precomputation done first. Per K: the
    minimum over the rounds (``transport``, ``transport_linear``; the estimator of
    :mod:`timeit`: on a shared machine other jobs only ever add time, so the fastest round
    is the closest to the work itself) and the median (``*_median``, what a frame costs
    typically); ``*_rounds`` hold every round. Also per K, the exact transport's extra
    work (:func:`gensss.render.transport.gensss_plan`): ``n_clip``, the entries of its
    sparse clip correction over the three channels, and ``n_recomputed``, the channels whose
    correction is recomputed per call instead (an N·D·K pass each).

    Rounds, not one K after another: a drift of the machine's speed during the sweep (other
    jobs, the clock) then falls on every K alike instead of bending the line; and each form
    its own rounds, since a second-long exact call disturbs a millisecond one timed after
    it. In the standard book built cold at 683b171 (another chapter on the second core),
    the line without the clip had R² = 0.964 on the medians of 15 rounds and 0.986 on
    their minima; at 7213b32, 0.996 on the minima."""
    from ..render.transport import clip_work, transport

    sc = _scale.current(scale)
    s = render_settings(sc)
    scene, mat = s["sweep"]
    Ks = [int(k) for k in s["sweep_K"]]
    key = {"kind": "render.sweep_transport", "data": dkey(mat, sc), "gensss": gensss_kwargs(sc),
           "K": Ks, "scene": list(scene_for(mat, sc, scene).key()), "seed": s["seed"],
           "rounds": s["sweep_rounds"]}

    def compute():
        scn = scene_for(mat, sc, scene)
        irr = _irradiance(scene, mat, sc, tuple(scn.effects))
        pieces = irr.layout.to_sample(irr.E, irr.area)
        reps = [representation(mat, "gensss", sc, K=K) for K in Ks]
        _steady_allocator()
        fns = {"transport": transport, "transport_linear": _linear_gensss}
        for rep in reps:                      # what a renderer precomputes once per model
            for fn in fns.values():
                _transport_once(rep, pieces, fn)
        ts = {k: np.zeros((s["sweep_rounds"], len(Ks))) for k in fns}
        for k, fn in fns.items():    # each form its own rounds: a slow exact call would
            for r in range(s["sweep_rounds"]):      # disturb a fast one timed after it
                for i, rep in enumerate(reps):
                    ts[k][r, i] = _transport_once(rep, pieces, fn)
        work = np.array([clip_work(rep) for rep in reps])  # transport's own plan, built
        return {"K": np.array(Ks), **{k: v.min(axis=0) for k, v in ts.items()},
                "n_clip": work[:, 0], "n_recomputed": work[:, 1],
                **{f"{k}_median": np.median(v, axis=0) for k, v in ts.items()},
                **{f"{k}_rounds": v for k, v in ts.items()}}

    return cached(key, limited(sc, compute), _save_npz, _load_npz,
                  name=f"sweep-transport-{scene}-{mat}", scale=sc)


def k_sweep_renders(scale: str | None = None) -> dict:
    """Figs 9b and 9d: GenSSS K = ``sweep_K`` rendered in the sweep scene (settings'
    ``sweep``: the sphere stands in for the paper's dragon, not available offline): image
    PSNR, RMSE and CIEDE2000 against the measured reference, the stage seconds per K (the
    transport's median from :func:`sweep_transport`, timed in rounds; the total adds it to
    the irradiance and the final image), and straight-line fits against K of the total and
    of the transport's minimum over the rounds (``transport_min``, ``transport_linear``:
    exact and without the clip). ``fit_transport_cost``: the exact transport's minimum
    fitted to its work, K convolutions plus the clip correction's entries (``n_clip``) and
    any correction recomputed per call (K × ``n_recomputed``) (:func:`cost_fit`)."""
    sc = _scale.current(scale)
    s = render_settings(sc)
    scene, mat = s["sweep"]
    ref = rendered(mat, "measured", sc, scene=scene)
    rows = [_row(mat, "gensss", sc, ref, K=K) for K in s["sweep_K"]]
    K = np.array(s["sweep_K"])
    tt = sweep_transport(sc)
    st = {k: np.array([r["seconds"][k] for r in rows]) for k in ("irradiance", "final")}
    st["transport_median"] = tt["transport_median"]
    st["transport_min"] = tt["transport"]
    st["total"] = st["irradiance"] + st["transport_median"] + st["final"]
    return {"scale": sc, "scene": scene, "material": mat, "K": K,
            "psnr": np.array([r["psnr"] for r in rows]),
            "rmse": np.array([r["rmse"] for r in rows]),
            "delta_e_mean": np.array([r["delta_e_mean"] for r in rows]),
            "object_psnr": np.array([r["object_psnr"] for r in rows]),
            "object_delta_e_mean": np.array([r["object_delta_e_mean"] for r in rows]),
            "seconds": st, "reference_seconds": ref["seconds"],
            "fit_transport": linear_fit(K, st["transport_min"]),
            "transport_linear": tt["transport_linear"],
            "fit_transport_linear": linear_fit(K, tt["transport_linear"]),
            "fit_transport_linear_median": linear_fit(K, tt["transport_linear_median"]),
            "n_clip": tt["n_clip"], "n_recomputed": tt["n_recomputed"],
            "fit_transport_cost": exact_transport_fit(K, tt["n_clip"], tt["n_recomputed"],
                                                      st["transport_min"]),
            "fit_total": linear_fit(K, st["total"]), "rounds": int(s["sweep_rounds"]),
            "reference": ref["image"],
            "images": {int(k): r["image"] for k, r in zip(K, rows, strict=True)}}


def fig10(scale: str | None = None, K=(1, 2, 5)) -> dict:
    """Fig. 10: GenSSS at K = 1, 2, 5 on the four materials of Fig. 10, each in its scene:
    images, RMSE, PSNR, CIEDE2000 and the paper's printed values."""
    sc = _scale.current(scale)
    out = {}
    for n in FIG10:
        ref = rendered(n, "measured", sc)
        out[n] = {"scene": ref["scene"], "reference": ref["image"],
                  "rows": [{**_row(n, "gensss", sc, ref, K=k), "K": k,
                            "paper": FIG10[n][k]} for k in K]}
    return {"scale": sc, "K": list(K), "materials": out}


def _subedit_comparable(n: str, sc: str, K: int) -> dict:
    """SubEdit's samples per profile (of the comparison grid) whose storage is closest to
    GenSSS with ``K`` terms here (the paper's "comparable data sizes")."""
    g = evaluated(n, "gensss", sc, K=K)["bytes"]
    grid = comparison_settings(sc)["subedit_samples"]
    return {"n_samples": int(min(grid, key=lambda S: abs(
        evaluated(n, "subedit", sc, n_samples=S)["bytes"] - g)))}


def _nmf_equal(n: str, sc: str, K: int) -> dict:
    """NMF at its best at equal storage with GenSSS K terms on this data: the rank and
    cluster count of Fig. 8 (:func:`gensss.experiments.comparison.common.best_at_budget`)."""
    from ..storage import gensss_bytes
    from .comparison.common import best_at_budget

    d = comparison_data(n, sc)
    return dict(best_at_budget(n, "nmf", sc,
                               gensss_bytes(d.width, d.height, d.kernel, K))["params"])


def _pair(figure: dict, method: str, size_fn, K: int, sc: str) -> dict:
    out = {}
    for n in figure:
        ref = rendered(n, "measured", sc)
        base = _row(n, method, sc, ref, **size_fn(n, sc, K))
        g = _row(n, "gensss", sc, ref, K=K)
        out[n] = {"scene": ref["scene"], "reference": ref["image"], method: base,
                  "gensss": g, "paper": figure[n]}
    return out


def fig11(scale: str | None = None, K: int = 10) -> dict:
    """Fig. 11: SubEdit against GenSSS K = 10 at comparable data sizes (SubEdit's samples
    per profile with the storage closest to GenSSS's), rendered, beside the paper's."""
    sc = _scale.current(scale)
    return {"scale": sc, "K": K,
            "materials": _pair(FIG11, "subedit", _subedit_comparable, K, sc)}


def fig14(scale: str | None = None, K: int = 5) -> dict:
    """Fig. 14: Peers et al. (NMF) against GenSSS K = 5 at equal data size (NMF at its best
    at GenSSS's storage on this data, as Fig. 8), rendered, beside the paper's."""
    sc = _scale.current(scale)
    return {"scale": sc, "K": K,
            "materials": _pair(FIG14, "nmf", _nmf_equal, K, sc)}


def fig16_renders(scale: str | None = None) -> dict:
    """Fig. 16's renders: per material of ``fig16``, the homogeneous model g(d), the rank-1
    SVD f_1 h_1 of its homogeneous data G' (what Sect. 6 stores), G' itself (direct gather)
    and the measured heterogeneous reference, same irradiance and seed: the rank-1 SVD
    against G' (the paper's "RMSE = 0 ... as h_1(d) mostly equals g(d)", in the image), the
    model g(d) against G' (the same numbers by construction: a check of the transport) and
    against the heterogeneous material (what the conversion gives up)."""
    sc = _scale.current(scale)
    out = {}
    for n in render_settings(sc)["fig16"]:
        ref = rendered(n, "measured", sc)
        hom = rendered(n, "homogeneous", sc)
        gd = rendered(n, "homogeneous_data", sc)
        r1 = rendered(n, "homogeneous_rank1", sc)
        out[n] = {"scene": ref["scene"], "reference": ref["image"], "model": hom["image"],
                  "vs_homogeneous_data": metrics(gd, hom), "vs_measured": metrics(ref, hom),
                  "rank1_vs_homogeneous_data": metrics(gd, r1), "paper": FIG16[n]}
    return {"scale": sc, "materials": out}


def table4(scale: str | None = None, K: int = 5) -> dict:
    """Table 4: render seconds of the measured data, Peers et al., SubEdit and GenSSS K = 5
    (and profile blending, not in the paper) on Table 3's materials, with the sizes of
    Table 3's comparable-accuracy rule
    (:func:`gensss.experiments.comparison.table3`), per stage, and as ratios to GenSSS
    K = 5's beside the paper's ratios (its minutes over GenSSS's). The transport ratios
    (``ratio_transport``) are of the fastest of :func:`transport_rounds`'s rounds
    (``seconds[key]["transport_fastest"]``); ``ratio_total`` is of whole frames
    (``seconds[key]["frame"]``): the irradiance and the final image of the material, the
    same work for every representation, once each (``shared``: the fastest of its renders),
    plus that transport."""
    from ..render.transport import range_modes
    from .comparison.ch09_storage import table3

    sc = _scale.current(scale)
    t3 = {r["material"]: r for r in table3(sc, K=K)["rows"]}
    rows = []
    for n in TABLE3_MATERIALS:
        ref = rendered(n, "measured", sc)
        plan = {"measured": ("measured", {}), "nmf": ("nmf", {"rank": t3[n]["nmf"]["value"]}),
                "subedit": ("subedit", {"n_samples": t3[n]["subedit"]["value"]}),
                "gensss": ("gensss", {"K": K}),
                # not in the paper: profile blending at Table 3's comparable-accuracy size
                "blend": ("blend", dict(t3[n]["blend"]["params"]))}
        r = {"material": n, "scene": ref["scene"], "params": {}, "seconds": {}, "psnr": {}}
        for key, (meth, p) in plan.items():
            img = ref if meth == "measured" else rendered(n, meth, sc, **p)
            r["params"][key] = p
            r["seconds"][key] = img["seconds"]
            r["psnr"][key] = (float("inf") if meth == "measured"
                              else metrics(ref, img)["psnr"])
        # what GenSSS's transport time follows: channels whose GA-chosen range covers much
        # of the kernel are evaluated at every (x_i, d), not convolved
        gm = representation(n, "gensss", sc, K=K)
        r["gensss_range"], r["n_offsets"] = range_modes(gm), gm.n_offsets
        # the ratios from transports timed side by side in rounds (one render's median of
        # its own transports, each at another moment, moved Table 4's mean ratios by 2x
        # between two builds: 3.79 and 8.86 for the measured data)
        tr = transport_rounds(n, ref["scene"], plan, sc)
        r["transport_rounds"] = tr
        # The irradiance and the final image are the same work for every representation of
        # the material (one light, one camera, one emitter texture's size): each is timed
        # once per render, at another moment, and differed by up to 60 % between rows
        # (jade's irradiance 0.20 s and 0.32 s). One time for each, the fastest of the
        # material's renders (other jobs only add time), so that a frame's total differs
        # by the transport alone, the stage whose work differs.
        same = {st: min(v[st] for v in r["seconds"].values()) for st in ("irradiance", "final")}
        r["shared"] = same
        for key in plan:
            r["seconds"][key] = dict(r["seconds"][key], transport_fastest=min(tr[key]),
                                     frame=same["irradiance"] + min(tr[key]) + same["final"])
        g = r["seconds"]["gensss"]
        r["ratio_transport"] = {k: v["transport_fastest"] / g["transport_fastest"]
                                for k, v in r["seconds"].items()}
        r["ratio_total"] = {k: v["frame"] / g["frame"] for k, v in r["seconds"].items()}
        r["paper_minutes"] = dict(TABLE4[n])
        r["paper_ratio"] = {k: v / TABLE4[n]["gensss"] for k, v in TABLE4[n].items()}
        # profile blending has no paper value (the paper does not compare with it)
        rows.append(r)
    return {"scale": sc, "K": K, "rows": rows}


def transport_rounds(material: str, scene: str, plan: dict, scale: str) -> dict:
    """The transport seconds of one material's representations (``plan``: key -> (method,
    params)), timed in ``sweep_rounds`` rounds in which each is transported twice in turn,
    the first untimed, on the scene's irradiance (cached): Table 4's and those of accuracy
    against render time. Ratios of the fastest rounds compare the representations in the same
    conditions (other jobs only add time). Returns ``{key: [seconds per round]}``."""
    from ..render.transport import transport

    s = render_settings(scale)
    # the scene's geometry and light, not only its name: an edited scene file re-times
    key = {"kind": "render.transport_rounds", "data": dkey(material, scale),
           "scene": list(scene_for(material, scale, scene).key()),
           "reps": {k: _method_key(material, m, scale, p) | {"method": m}
                    for k, (m, p) in plan.items()},
           "rounds": s["sweep_rounds"], "mapping": s["mapping"]}

    def compute():
        scn = scene_for(material, scale, scene)
        irr = _irradiance(scene, material, scale, tuple(scn.effects))
        pieces = irr.layout.to_sample(irr.E, irr.area)
        reps = {k: representation(material, m, scale, **p) for k, (m, p) in plan.items()}
        _steady_allocator()
        for rep in reps.values():  # what each precomputes once, as a renderer would
            _transport_once(rep, pieces, transport)
        out = {k: [] for k in reps}
        for _ in range(int(s["sweep_rounds"])):
            for k, rep in reps.items():
                # once untimed: the caches the previous representation's transport filled
                # (the measured data's, 4x GenSSS's) slowed the one timed after it by ~10 %
                _transport_once(rep, pieces, transport)
                out[k].append(_transport_once(rep, pieces, transport))
        return out

    return cached_json(key, limited(scale, compute), name=f"render-transport-rounds-{material}",
                       scale=scale)


def table4_ordering(rows) -> dict:
    """Table 4's ordering "measured < GenSSS ≈ SubEdit < Peers et al." on the geometric mean
    over materials of the transport ratios to GenSSS (the stage whose work differs; ratios
    average geometrically: the arithmetic mean let one material's 4x outweigh another's
    0.2x): measured below 1, SubEdit within :data:`SIMILAR_TIME` of GenSSS, Peers et al.
    above both. ``frame_ratio`` and ``paper_ratio``: the same mean of the whole frames'
    ratios and of the paper's (where the rows have them)."""
    def gmean(key):
        if not all(key in r for r in rows):
            return {}
        return {k: float(np.exp(np.mean([np.log(r[key][k]) for r in rows]))) for k in
                ("measured", "nmf", "subedit", "gensss")}

    m, frame, paper = gmean("ratio_transport"), gmean("ratio_total"), gmean("paper_ratio")
    checks = {"measured_fastest": m["measured"] < 1.0 and m["measured"] < m["subedit"],
              "gensss_like_subedit": 1 / SIMILAR_TIME <= m["subedit"] <= SIMILAR_TIME,
              "peers_slowest": m["nmf"] > max(1.0, m["subedit"])}
    said = {"measured_fastest": "measured below GenSSS and SubEdit",
            "gensss_like_subedit": f"SubEdit within {SIMILAR_TIME}× of GenSSS",
            "peers_slowest": "Peers et al. above both"}
    return {"mean_ratio": m, "frame_ratio": frame, "paper_ratio": paper, "checks": checks,
            "ok": all(checks.values()),
            "said": ", ".join(f"{said[k]}: {'yes' if v else 'no'}" for k, v in checks.items())}


def table2_images(scale: str | None = None, K: int = 5) -> dict:
    """Table 2's image columns: per material, GenSSS K = 5 rendered in its scene against
    the measured data's image: RMSE, PSNR, CIEDE2000 and render seconds (both), beside the
    paper's RMSE and its PSNR range."""
    sc = _scale.current(scale)
    rows = []
    for n in ALL:
        ref = rendered(n, "measured", sc)
        g = _row(n, "gensss", sc, ref, K=K)
        rows.append({"material": n, "scene": ref["scene"], "rmse": g["rmse"],
                     "psnr": g["psnr"], "delta_e_mean": g["delta_e_mean"],
                     "object_delta_e_mean": g["object_delta_e_mean"],
                     "seconds": g["seconds"], "reference_seconds": ref["seconds"],
                     "paper_rmse": TABLE2[n]["rmse"]})
    return {"scale": sc, "K": K, "rows": rows, "paper_psnr_range": TABLE2_PSNR_RANGE}


def _cost_plan(sc: str, n: str) -> list[tuple[str, str, dict]]:
    """Every representation and size of chapter 11's accuracy-cost plan that is fitted for
    ``n`` (GenSSS at the sweep's K, SVD, Tucker, Peers et al., SubEdit, profile blending,
    homogeneous)."""
    s = comparison_settings(sc)
    plan = [("gensss", f"K={K}", {"K": K}) for K in render_settings(sc)["sweep_K"]]
    plan += [("svd", f"K={K}", {"K": K}) for K in s["svd_K"]]
    plan += [("tucker", f"T={T},PD={P}", {"rank": T, "degree": P}) for T, P in s["tucker"]]
    plan += [("nmf", f"r={r}", {"rank": r}) for r in s["nmf_ranks"]]
    plan += [("subedit", f"S={S}", {"n_samples": S}) for S in s["subedit_samples"]]
    plan += [("blend", f"n={nb},m={m}", {"n_bases": nb, "subset": m})
             for nb, m in s["blend_sizes"]]
    plan += [("homogeneous", "g(d)", {})]
    return plan


def render_cost(scale: str | None = None) -> dict:
    """Accuracy against render time in the sweep scene: every representation and size of
    :func:`_cost_plan` as a point (transport seconds, total seconds, image RMSE, PSNR,
    storage), with the Pareto front on (transport seconds, image PSNR): the accuracy of the
    displayed image, which the figure shows (the RMSE of the linear radiance can rank points
    otherwise: at standard it left GenSSS K = 17 off the front). The transport seconds are the
    fastest of :func:`transport_rounds` (each render's median of its own transports, timed
    at other moments, put GenSSS K = 1 above K = 2..4); ``total`` is each render's own."""
    sc = _scale.current(scale)
    scene, mat = render_settings(sc)["sweep"]
    ref = rendered(mat, "measured", sc, scene=scene)
    plan = _cost_plan(sc, mat)
    tr = transport_rounds(mat, scene, {"measured": ("measured", {}), **{
        f"{meth} {lab}": (meth, p) for meth, lab, p in plan}}, sc)
    pts = []
    for meth, lab, p in plan:
        r = _row(mat, meth, sc, ref, **p)
        pts.append({"method": METHOD_LABELS[meth], "label": f"{METHOD_LABELS[meth]} {lab}",
                    "transport": min(tr[f"{meth} {lab}"]),
                    "total": r["seconds"]["total"], "rmse": r["rmse"], "psnr": r["psnr"],
                    "bytes": r["bytes"]})
    pts.append({"method": "measured", "label": "measured data",
                "transport": min(tr["measured"]),
                "total": ref["seconds"]["total"], "rmse": 0.0, "psnr": float("inf"),
                "bytes": ref["bytes"]})
    # the displayed images' mean squared error, 10^(-PSNR/10): 0 for the measured data
    front = pareto_front([dict(p, mse=10.0 ** (-p["psnr"] / 10)) for p in pts], "transport",
                         "mse")
    return {"scale": sc, "scene": scene, "material": mat, "points": pts,
            "front": [p["label"] for p in front]}


def time_findings(scale: str | None = None) -> dict:
    """Chapter 13's statements and its rows of the claims ledger (one decision per claim):
    render time linear in K (the paper's Fig. 9d, on the transport as the paper describes
    it), what the exact transport's time follows (ours), and Table 4's ordering."""
    from ..render.transport import EVAL_FRACTION

    sc = _scale.current(scale)
    src = "gensss.experiments.renders."
    ks, t4 = k_sweep_renders(sc), table4(sc)
    order = table4_ordering(t4["rows"])
    fl, ft, fc = ks["fit_transport_linear"], ks["fit_transport"], ks["fit_transport_cost"]
    fm = ks["fit_transport_linear_median"]
    # both estimators over the rounds must agree: the fastest round per K (other jobs only
    # add time) and the median (a fast outlier moves the fastest: at 7a468bc R² was 0.969
    # on the minima, 0.998 on the medians, and 0.991 on the minima a build earlier)
    lin = (fl["r2"] >= LINEAR_R2, fm["r2"] >= LINEAR_R2)
    rows = [_ledger.row(
        "Fig. 9d: render time grows linearly with K (here: the transport)",
        "linear (no fit printed)",
        f"the transport: {1e3 * fl['slope']:.3g} ms per term, R² = {fl['r2']:.3f} on the "
        f"fastest of {ks['rounds']} rounds per K, {fm['r2']:.3f} on their median; the whole "
        f"frame: R² = {ks['fit_total']['r2']:.3f} (the shared stages do not grow with K)",
        verdict(all(lin), decided=lin[0] == lin[1]), src + "k_sweep_renders",
        f"R² ≥ {LINEAR_R2} on both estimators (where they disagree, the rounds cannot "
        "decide: not measurable) on the transport, the only stage whose work grows with K: the "
        "model's linear part, K FFT convolutions plus the direct sum within the range "
        "(gensss.render.transport.gensss_transport(clip=False), the clip left out; the "
        "paper's renderer integrates the K terms at blue-noise points with a hierarchical "
        "technique [17] instead, and the images here come from the exact transport); the "
        f"whole frame, the paper's quantity, shows no such growth here (R² = "
        f"{ks['fit_total']['r2']:.3f}): the Mitsuba stages, the same for every K, dominate "
        "it")]
    c = fc["coef"]
    ftest = nested_f_test(ft, fc)
    rows.append(_ledger.row(
        "Ours: the exact transport's time is K convolutions plus its clipped entries",
        "— (the paper's renderer has no clip)",
        f"{1e3 * c['K']:.3g} ms per term + {1e9 * c['n_clip']:.3g} ns per clipped entry, "
        f"R² = {fc['r2']:.3f} (K alone: R² = {ft['r2']:.3f}; the clip's terms: F = "
        f"{ftest['F']:.3g}, p = {ftest['p']:.2g})",
        verdict(fc["r2"] >= LINEAR_R2 and ftest["p"] < CLIP_P and c["n_clip"] > 0),
        src + "k_sweep_renders",
        "the exact transport (= reconstruct, clipped to [0, max] outside the range) adds a "
        "product with a sparse matrix of the entries where the model clips; their number "
        f"({int(np.min(ks['n_clip'])):,}–{int(np.max(ks['n_clip'])):,} over K here) does not grow "
        f"steadily with K; criterion R² ≥ {LINEAR_R2} of the fit to both, and an F-test of it "
        f"against the line in K alone with p < {CLIP_P:g} and a positive cost per clipped "
        "entry (K alone reaching the R² too cannot tell them apart)", origin="ours"))
    m, fr, pm = order["mean_ratio"], order["frame_ratio"], order["paper_ratio"]
    evaluated = {r["material"]: [f"{'RGB'[c]} {p['n_inside']}/{r['n_offsets']}"
                                 for c, p in enumerate(r["gensss_range"]) if p["mode"] == "eval"]
                 for r in t4["rows"]}
    evaluated = {k: v for k, v in evaluated.items() if v}
    keys = ("measured", "gensss", "subedit", "nmf")
    rows.append(_ledger.row(
        "Table 4: measured < GenSSS ≈ SubEdit < Peers et al. in render time (here: the "
        "transport)",
        ", ".join(f"{METHOD_LABELS.get(k, k)} {pm[k]:.2f}" for k in keys)
        + " (× GenSSS's whole render, geometric mean)",
        ", ".join(f"{METHOD_LABELS.get(k, k)} {m[k]:.2f}" for k in keys)
        + " (× GenSSS's transport, geometric mean)"
        + ("; whole frames: " + ", ".join(f"{METHOD_LABELS.get(k, k)} {fr[k]:.2f}"
                                          for k in keys) if fr else ""),
        verdict(order["ok"]), src + "table4",
        "decided on the transport seconds, the stage whose work differs (the paper's minutes "
        "are whole renders; the whole frames' ratios, beside, add the irradiance and final "
        f"image, the same work for every representation); ≈ means within {SIMILAR_TIME}×; "
        + order["said"]
        + "; GenSSS channels evaluated at every $(x_i, d)$ because the GA's range holds more "
        f"than {100 * EVAL_FRACTION:.0f} % of the kernel's offsets: "
        + ("; ".join(f"{k} {', '.join(v)}" for k, v in evaluated.items()) or "none")))
    return {"scale": sc, "k_sweep": ks, "table4": t4, "ordering": order,
            "paper_ratio_mean": pm, "evaluated": evaluated, "eval_fraction": EVAL_FRACTION,
            "verdicts": rows}


def findings(scale: str | None = None) -> dict:
    """Chapter 14's statements and its rows of the claims ledger (one decision per claim):
    GenSSS beats SubEdit (Fig. 11) and NMF (Fig. 14) in image RMSE at comparable size,
    K = 1 already plausible (Fig. 10), and the homogeneous renders (Fig. 16)."""
    sc = _scale.current(scale)
    src = "gensss.experiments.renders."
    f10, f11, f14 = fig10(sc), fig11(sc), fig14(sc)
    f16 = fig16_renders(sc)
    rows = []
    for fig, key, lab in ((f11, "subedit", "SubEdit (Fig. 11)"),
                          (f14, "nmf", "Peers et al. (Fig. 14)")):
        ms = fig["materials"]
        wins = [n for n, v in ms.items() if v["gensss"]["rmse"] < v[key]["rmse"]]
        paper_s = ", ".join(f"{v['paper']['gensss'][1]} vs {v['paper'][key][1]}"
                            for v in ms.values())
        ours_s = ", ".join(f"{v['gensss']['rmse']:.3g} vs {v[key]['rmse']:.3g}"
                           for v in ms.values())
        rows.append(_ledger.row(
            f"GenSSS K = {fig['K']} beats {lab} in image RMSE at comparable size",
            f"GenSSS vs baseline: {paper_s}", f"{ours_s} ({len(wins)}/{len(ms)} wins)",
            verdict(len(wins) == len(ms)), src + ("fig11" if key == "subedit" else "fig14"),
            "image RMSE in linear radiance (ours) against the paper's image RMSE; "
            + ", ".join(ms)))
    def plausible(r):  # our criterion, on one material's render: the object's pixels
        return r["object_psnr"] >= PLAUSIBLE_PSNR and r["object_delta_e_mean"] <= PLAUSIBLE_DE

    k1 = {n: r for n, v in f10["materials"].items() for r in v["rows"] if r["K"] == 1}
    off = [n for n, r in k1.items() if not plausible(r)]
    rows.append(_ledger.row(
        "Fig. 10: K = 1 already gives a plausible image",
        "PSNR " + ", ".join(f"{FIG10[n][1][3]:.2f}" for n in FIG10) + " dB",
        "PSNR " + ", ".join(f"{r['psnr']:.2f}" for r in k1.values()) + " dB; on the object "
        "PSNR " + ", ".join(f"{r['object_psnr']:.2f}" for r in k1.values()) + " dB, mean "
        "ΔE2000 " + ", ".join(f"{r['object_delta_e_mean']:.2f}" for r in k1.values())
        + f" (plausible on {len(k1) - len(off)} of {len(k1)})", verdict(not off),
        src + "fig10",
        f"our criterion (the paper gives none), over the object's pixels (the frame's PSNR "
        f"depends on how much of it the object fills): on every material PSNR ≥ "
        f"{PLAUSIBLE_PSNR:g} dB and mean ΔE2000 ≤ {PLAUSIBLE_DE:g}, the just-noticeable "
        "difference that chapter 12's criterion uses too; "
        + (", ".join(k1) if not off else "not on " + ", ".join(off) + " (of " + ", ".join(k1)
                                                   + ")")))
    hm = f16["materials"]
    worst = min(v["rank1_vs_homogeneous_data"]["object_psnr"] for v in hm.values())
    check = min(v["vs_homogeneous_data"]["object_psnr"] for v in hm.values())
    far = [v["vs_measured"]["object_psnr"] for v in hm.values()]
    frame = [v["vs_measured"]["psnr"] for v in hm.values()]
    rows.append(_ledger.row(
        "Fig. 16: the rank-1 SVD of the homogeneous data renders them exactly",
        "RMSE = 0 for all materials", f"PSNR of f₁h₁ against G' on the object ≥ {worst:.1f} dB",
        verdict(worst >= HOMOGENEOUS_PSNR), src + "fig16_renders",
        f"criterion PSNR ≥ {HOMOGENEOUS_PSNR:g} dB over the object's pixels; g(d) itself "
        f"against G': ≥ {check:.1f} dB (equal by construction: a check of the transport); "
        f"g(d) against the "
        f"heterogeneous reference {min(far):.1f}–{max(far):.1f} dB on the object "
        f"({min(frame):.1f}–{max(frame):.1f} dB over the frame, as the chapter's table gives "
        f"it; {', '.join(hm)}); G' is g(d) on every row, rank 1 by construction, so the SVD "
        "recovers it to round-off: the image-side counterpart of chapter 10's arithmetic row",
        kind="arithmetic"))
    return {"scale": sc, "fig10": f10, "fig11": f11, "fig14": f14, "fig16": f16,
            "k1": {n: {k: r[k] for k in ("psnr", "object_psnr", "object_delta_e_mean")}
                   for n, r in k1.items()}, "k1_not_plausible": off,
            "plausible_from": {n: min((r["K"] for r in v["rows"] if plausible(r)), default=None)
                               for n, v in f10["materials"].items()},
            "verdicts": rows}


@_ledger.claim("effects", order=69)
def _effects_claims(scale: str) -> list[dict]:
    """Chapter 12's row of the claims ledger (:func:`effects_findings`)."""
    return effects_findings(scale)["verdicts"]


@_ledger.claim("render-times", order=70)
def _time_claims(scale: str) -> list[dict]:
    """Chapter 13's rows of the claims ledger (:func:`time_findings`)."""
    return time_findings(scale)["verdicts"]


@_ledger.claim("renders", order=71)
def _claims(scale: str) -> list[dict]:
    """Chapter 14's rows of the claims ledger (:func:`findings`)."""
    return findings(scale)["verdicts"]
