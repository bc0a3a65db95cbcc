"""The eight material recipes of ``data-synth/materials/*.toml``, their maps and the cache.

A recipe is one readable TOML file (schema in ``data-synth/README.md``). :func:`recipe`
parses and validates it (errors name the file and the key), :func:`material_maps` turns it
into per-texel coefficient maps at a scale, :func:`build` streams the data to
``<cache>/<scale>/<name>.npy`` + ``.json`` and :func:`load_material` builds if needed and
memory-maps the result.

Scales: ``paper`` uses the recipe's size and kernel (the paper's Table 2); ``standard``
halves each side (rounded half up) and the kernel's half-width (rounded down: k = 35 -> 17,
39 -> 19) with the pitch scaled by (k_paper - 1)/(k_standard - 1), so the kernel spans the
same millimetres and the sample about 6 % more (half the texels at 2.11-2.13 times the
pitch): the whole sample at about half the resolution, and the fraction of entries whose
exit texel leaves the sample within 3 percentage points of the paper's
(tests/synth/test_recipes.py); ``smoke`` is at most 32 x 32 with k <= 11 and the pitch
scaled the same way.
Pattern features (squares, noise scales, vein widths) scale with the sample side.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import brentq

from .. import scale as _scale
from .._code import CODE_MEMO, files_hash, import_closure
from .._io import NotCached, check_output_file, computing_once, looking_up
from .._toml import check_sections, number
from ..data import ScatteringData, _read_sidecar, load_data, write_data_file
from .albedo import smooth_noise
from .anisotropy import log_stretch
from .dipole import JENSEN_COEFFICIENTS, MODELS, total_reflectance
from .material import MIXINGS, Acquisition, MaterialMaps, iter_blocks

__all__ = ["MATERIALS_DIR", "CACHE_DIR", "synth_code", "RecipeError", "Recipe",
           "list_materials", "recipe", "parse_recipe", "scaled_geometry", "material_maps",
           "build", "load_material", "cache_path", "albedo_from_colour"]

_ROOT = Path(__file__).resolve().parents[2]
MATERIALS_DIR = _ROOT / "data-synth" / "materials"
CACHE_DIR = _ROOT / "data-synth" / "cache"
#: Largest data set a build will write (bytes); the biggest paper set is 1.3 GiB in float32.
MAX_BYTES = 64 * 2 ** 30


class RecipeError(ValueError):
    """A recipe file is invalid; the message names the file and the key."""


_TOP = {"name", "description", "width", "height", "kernel", "pitch_mm", "seed", "model",
        "mixing", "max_albedo", "pattern", "materials", "variation", "veins", "acquisition",
        "anisotropy", "structure"}
_SECTIONS = {
    "pattern": {"type", "squares", "cells", "weights", "note"},
    "variation": {"scale_px", "sigma_a", "sigma_s", "note"},
    "veins": {"levels", "width_px", "scale_px", "tau_per_mm", "sigma_a_factor",
              "sigma_s_factor", "note"},
    "acquisition": {"photons", "mantissa_bits", "floor", "note"},
    "anisotropy": {"field", "theta_deg", "theta_variation_deg", "ratio_variation", "scale_px",
                   "note"},
}
_MATERIAL_KEYS = {"source", "sigma_s", "sigma_a", "albedo_srgb", "albedo_xyY", "eta", "note",
                  "anisotropy"}
_PATTERNS = ("uniform", "chessboard", "voronoi")
#: ``[pattern]`` keys that only one kind of pattern reads.
_PATTERN_KEYS = {"squares": ("chessboard",), "cells": ("voronoi",), "weights": ("voronoi",)}
#: Orientation fields of ``[anisotropy] field`` (see :func:`_orientation`).
_FIELDS = ("fixed", "noise", "veins", "cells")


@dataclass
class Recipe:
    """A parsed recipe: ``spec`` is the TOML dict, ``materials`` the resolved coefficients
    (name -> dict(sigma_a=(3,), sigma_s=(3,), eta=float)), ``sha256`` the file's hash."""

    name: str
    path: Path
    spec: dict
    materials: dict[str, dict[str, Any]]
    sha256: str

    @property
    def width(self) -> int:
        return self.spec["width"]

    @property
    def height(self) -> int:
        return self.spec["height"]

    @property
    def kernel(self) -> int:
        return self.spec["kernel"]

    @property
    def seed(self) -> int:
        return self.spec["seed"]


def list_materials(materials_dir: str | os.PathLike | None = None) -> list[str]:
    """Names of the recipes (``*.toml`` stems), sorted."""
    d = Path(materials_dir).expanduser() if materials_dir is not None else MATERIALS_DIR
    if not d.is_dir():
        raise RecipeError(f"recipe folder {d} does not exist")
    return sorted(p.stem for p in d.glob("*.toml"))


def recipe(name: str | os.PathLike, materials_dir: str | os.PathLike | None = None) -> Recipe:
    """Load and validate a recipe by name (or path to a ``.toml``)."""
    p = Path(name).expanduser()
    if p.suffix != ".toml":
        d = Path(materials_dir).expanduser() if materials_dir is not None else MATERIALS_DIR
        p = d / f"{name}.toml"
        if not p.exists():
            raise RecipeError(f"no recipe {name!r} in {d} (known: "
                              f"{', '.join(list_materials(d)) or 'none'}); a recipe of one's "
                              "own: give its path (NAME.toml) or its folder (--materials DIR, "
                              "materials_dir=)")
    return parse_recipe(p)


def _err(path: Path, key: str, msg: str) -> RecipeError:
    return RecipeError(f"{path}: key '{key}': {msg}")


def _num(path, key, v, **bounds):
    return number(_err, path, key, v, **bounds)


def _triple(path, key, v, *, lo=0.0, lo_open=True):
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        v = [v, v, v]
    if not isinstance(v, list) or len(v) != 3:
        raise _err(path, key, f"must be a number or a list of 3 (R, G, B), got {v!r}")
    return tuple(float(_num(path, f"{key}[{c}]", x, lo=lo, lo_open=lo_open))
                 for c, x in enumerate(v))


def albedo_from_colour(spec: dict, path: Path | str = "<recipe>", key: str = "") -> np.ndarray:
    """Linear-RGB diffuse albedo targets (3,) from ``albedo_srgb`` (display-encoded sRGB in
    [0, 1], decoded with colour-science's sRGB CCTF) or ``albedo_xyY`` (CIE xyY, D65 sRGB
    primaries, linear)."""
    import colour
    path = Path(path)
    if "albedo_srgb" in spec:
        rgb = np.asarray(_triple(path, f"{key}.albedo_srgb", spec["albedo_srgb"], lo=0.0,
                                 lo_open=True))
        lin = colour.cctf_decoding(rgb, function="sRGB")
    else:
        xyY = spec["albedo_xyY"]
        if not isinstance(xyY, list) or len(xyY) != 3:
            raise _err(path, f"{key}.albedo_xyY", f"must be [x, y, Y], got {xyY!r}")
        for c, x in enumerate(xyY):
            _num(path, f"{key}.albedo_xyY[{c}]", x, lo=0, lo_open=True)
        lin = colour.XYZ_to_sRGB(colour.xyY_to_XYZ(np.asarray(xyY, dtype=float)),
                                 apply_cctf_encoding=False)
    lin = np.asarray(lin, dtype=float)
    if not ((lin > 0) & (lin < 1)).all():
        raise _err(path, key, f"albedo colour gives linear RGB {lin.round(4).tolist()}, "
                   "outside (0, 1): choose a colour inside the sRGB gamut, not black/white")
    return lin


def _sigma_a_for_albedo(target: float, sigma_s: float, eta: float, model: str) -> float:
    """sigma_a such that the dipole's total diffuse reflectance equals ``target``
    (monotone decreasing in sigma_a; solved in log space)."""
    f = lambda la: float(total_reflectance(np.exp(la), sigma_s, eta, model)) - target  # noqa
    lo, hi = np.log(sigma_s * 1e-9), np.log(sigma_s * 1e4)
    if f(lo) < 0 or f(hi) > 0:
        raise ValueError(f"albedo {target:.4g} is not reachable with sigma_s' = {sigma_s} and "
                         f"eta = {eta}")
    return float(np.exp(brentq(f, lo, hi, xtol=1e-12, rtol=1e-12)))


def _resolve_material(path: Path, key: str, m: Any, model: str) -> dict[str, Any]:
    if not isinstance(m, dict):
        raise _err(path, key, "must be a table")
    for k in m:
        if k not in _MATERIAL_KEYS:
            raise _err(path, f"{key}.{k}", "unknown key (allowed: "
                       f"{', '.join(sorted(_MATERIAL_KEYS))})")
    out: dict[str, Any] = {}
    if "source" in m:
        src = m["source"]
        if not isinstance(src, str) or not src.startswith("jensen:") or \
                src[7:] not in JENSEN_COEFFICIENTS:
            raise _err(path, f"{key}.source", f"must be 'jensen:<name>' with name in "
                       f"{', '.join(JENSEN_COEFFICIENTS)}, got {src!r}")
        j = JENSEN_COEFFICIENTS[src[7:]]
        out = {"sigma_s": tuple(j["sigma_s"]), "sigma_a": tuple(j["sigma_a"]), "eta": j["eta"]}
    if "eta" in m:
        out["eta"] = float(_num(path, f"{key}.eta", m["eta"], lo=0, lo_open=True))
    out["anisotropy"] = float(_num(path, f"{key}.anisotropy", m.get("anisotropy", 1.0), lo=1))
    if "sigma_s" in m:
        out["sigma_s"] = _triple(path, f"{key}.sigma_s", m["sigma_s"])
    if "sigma_a" in m:
        out["sigma_a"] = _triple(path, f"{key}.sigma_a", m["sigma_a"])
    n_col = ("albedo_srgb" in m) + ("albedo_xyY" in m)
    if n_col > 1 or (n_col and "sigma_a" in m):
        raise _err(path, key, "give at most one of sigma_a, albedo_srgb, albedo_xyY")
    out.setdefault("eta", 1.3)
    if "sigma_s" not in out:
        raise _err(path, f"{key}.sigma_s", "missing (give sigma_s or a jensen: source)")
    if n_col:
        target = albedo_from_colour(m, path, key)
        out["albedo_target"] = tuple(target.tolist())
        out["sigma_a"] = tuple(_sigma_a_for_albedo(t, s, out["eta"], model)
                               for t, s in zip(target, out["sigma_s"], strict=True))
    if "sigma_a" not in out:
        raise _err(path, f"{key}.sigma_a", "missing (give sigma_a, an albedo colour or a "
                   "jensen: source)")
    out["albedo"] = tuple(float(x) for x in total_reflectance(
        np.asarray(out["sigma_a"]), np.asarray(out["sigma_s"]), out["eta"], model))
    return out


def parse_recipe(path: str | os.PathLike) -> Recipe:
    """Parse and validate one recipe file; see ``data-synth/README.md`` for the schema."""
    path = Path(path)
    raw = path.read_bytes()
    try:
        spec = tomllib.loads(raw.decode())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise RecipeError(f"{path}: not valid TOML ({e})") from None
    for k in spec:
        if k not in _TOP:
            raise _err(path, k, f"unknown key (allowed: {', '.join(sorted(_TOP))})")
    for k in ("name", "width", "height", "kernel", "pitch_mm", "seed", "materials"):
        if k not in spec:
            raise _err(path, k, "missing")
    if spec["name"] != path.stem:
        raise _err(path, "name", f"{spec['name']!r} differs from the file name {path.stem!r}")
    _texts(path, "", spec)
    for k in ("width", "height", "kernel"):
        _num(path, k, spec[k], lo=1, integer=True)
    if spec["kernel"] % 2 == 0:
        raise _err(path, "kernel", f"must be odd (d = 0 is the centre texel), got "
                   f"{spec['kernel']}")
    _num(path, "pitch_mm", spec["pitch_mm"], lo=0, lo_open=True)
    _num(path, "seed", spec["seed"], lo=0, integer=True)
    spec.setdefault("model", "jensen")
    spec.setdefault("mixing", "endpoints")
    spec.setdefault("max_albedo", 0.99)
    if spec["model"] not in MODELS:
        raise _err(path, "model", f"must be one of {', '.join(MODELS)}, got {spec['model']!r}")
    if spec["mixing"] not in MIXINGS:
        raise _err(path, "mixing", f"must be one of {', '.join(MIXINGS)}, got "
                   f"{spec['mixing']!r}")
    _num(path, "max_albedo", spec["max_albedo"], lo=0, lo_open=True)
    if spec["max_albedo"] > 1:
        raise _err(path, "max_albedo", f"must be <= 1, got {spec['max_albedo']}")
    check_sections(_err, path, spec, _SECTIONS)
    pat = spec.setdefault("pattern", {"type": "uniform"})
    pat.setdefault("type", "uniform")
    if pat["type"] not in _PATTERNS:
        raise _err(path, "pattern.type", f"must be one of {', '.join(_PATTERNS)}, got "
                   f"{pat['type']!r}")
    for k, types in _PATTERN_KEYS.items():  # a key of another pattern would do nothing
        if k in pat and pat["type"] not in types:
            raise _err(path, f"pattern.{k}", f"applies to a {' or '.join(types)} pattern only; "
                       f"this one is {pat['type']!r} (remove the key or change pattern.type)")
    mats = spec["materials"]
    if not isinstance(mats, dict) or not mats:
        raise _err(path, "materials", "must be a table of at least one material")
    for mn in mats:
        if not mn.strip():
            raise _err(path, f"materials.{mn!r}", "a material needs a name")
    resolved = {mn: _resolve_material(path, f"materials.{mn}", m, spec["model"])
                for mn, m in mats.items()}
    need = {"uniform": 1, "chessboard": 2, "voronoi": 2}[pat["type"]]
    if len(resolved) < need:
        raise _err(path, "materials", f"pattern {pat['type']!r} needs at least {need} "
                   "materials")
    if pat["type"] == "chessboard":
        _num(path, "pattern.squares", pat.get("squares", 4), lo=1, integer=True)
    if pat["type"] == "voronoi":
        _num(path, "pattern.cells", pat.get("cells", 30), lo=1, integer=True)
        w = pat.get("weights", [1.0] * len(resolved))
        if not isinstance(w, list) or len(w) != len(resolved):
            raise _err(path, "pattern.weights", f"must list one weight per material "
                       f"({len(resolved)})")
        for j, x in enumerate(w):
            _num(path, f"pattern.weights[{j}]", x, lo=0, lo_open=True)
    var = spec.get("variation", {})
    for k in ("scale_px",):
        if k in var:
            _num(path, f"variation.{k}", var[k], lo=0, lo_open=True)
    for k in ("sigma_a", "sigma_s"):
        if k in var:
            _num(path, f"variation.{k}", var[k], lo=0)
    if "veins" in spec:
        v = spec["veins"]
        _num(path, "veins.levels", v.get("levels", 3), lo=1, integer=True)
        _num(path, "veins.width_px", v.get("width_px", 1.5), lo=0, lo_open=True)
        _num(path, "veins.scale_px", v.get("scale_px", 30), lo=0, lo_open=True)
        _triple(path, "veins.tau_per_mm", v.get("tau_per_mm", 1.0), lo=0.0, lo_open=False)
        _num(path, "veins.sigma_a_factor", v.get("sigma_a_factor", 1.0), lo=0, lo_open=True)
        _num(path, "veins.sigma_s_factor", v.get("sigma_s_factor", 1.0), lo=0, lo_open=True)
    if "structure" in spec and not (isinstance(spec["structure"], list) and all(
            isinstance(x, str) for x in spec["structure"])):
        raise _err(path, "structure", "must be a list of strings (the structures the sample "
                   "has and why)")
    aniso_mats = [mn for mn, m in resolved.items() if m["anisotropy"] > 1]
    if aniso_mats and "anisotropy" not in spec:
        raise _err(path, "anisotropy", f"missing: materials {', '.join(aniso_mats)} are "
                   "anisotropic, so the recipe needs an [anisotropy] table (the fibre field)")
    if "anisotropy" in spec:
        an = spec["anisotropy"]
        if not aniso_mats:
            raise _err(path, "anisotropy", "no material has anisotropy > 1: remove the table "
                       "or give a material an 'anisotropy' ratio")
        fld = an.get("field", "fixed")
        if fld not in _FIELDS:
            raise _err(path, "anisotropy.field", f"must be one of {', '.join(_FIELDS)}, got "
                       f"{fld!r}")
        if fld == "veins" and "veins" not in spec:
            raise _err(path, "anisotropy.field", "'veins' orients the fibres along the veins "
                       "and needs a [veins] table")
        if fld == "cells" and pat["type"] == "uniform":
            raise _err(path, "anisotropy.field", "'cells' gives each chessboard square or "
                       "Voronoi cell its own angle and needs such a pattern")
        _num(path, "anisotropy.theta_deg", an.get("theta_deg", 0.0))
        _num(path, "anisotropy.theta_variation_deg", an.get("theta_variation_deg", 0.0), lo=0)
        _num(path, "anisotropy.ratio_variation", an.get("ratio_variation", 0.0), lo=0)
        _num(path, "anisotropy.scale_px", an.get("scale_px", 30), lo=0, lo_open=True)
    if "acquisition" in spec:
        a = spec["acquisition"]
        if "photons" in a:
            _num(path, "acquisition.photons", a["photons"], lo=0, lo_open=True)
        if "mantissa_bits" in a:  # a float64 has 52; more would round nothing
            _num(path, "acquisition.mantissa_bits", a["mantissa_bits"], lo=1, hi=52,
                 integer=True)
        if "floor" in a:  # a fraction of each row's peak: at 1 or above nothing would be left
            _num(path, "acquisition.floor", a["floor"], lo=0, hi=1, hi_open=True)
    r = Recipe(spec["name"], path, spec, resolved, hashlib.sha256(raw).hexdigest())
    _check_kernel(r, scaled_geometry(r, "paper"), "paper")
    return r


def _check_kernel(r: Recipe, g: dict, s: str) -> None:
    """Refuse a kernel whose outer offsets can land in the sample from no texel (at scale
    ``s``, geometry ``g``): those responses would all be 0."""
    if g["kernel"] // 2 > min(g["width"], g["height"]) - 1:
        raise _err(r.path, "kernel", f"{g['kernel']} reaches past the {g['width']}x"
                   f"{g['height']} sample at scale {s}: an offset of "
                   f"{min(g['width'], g['height'])} texels or more lands outside it from every "
                   "texel, so those responses would all be 0; give a smaller kernel or a "
                   "larger sample")


def _texts(path: Path, where: str, table: dict) -> None:
    """Every ``description`` and ``note`` in the recipe, at any depth, is a string."""
    for k, v in table.items():
        key = f"{where}{k}"
        if k in ("description", "note") and not isinstance(v, str):
            raise _err(path, key, f"must be a string, got {v!r}")
        if isinstance(v, dict):
            _texts(path, f"{key}.", v)


def _half_up(x: float) -> int:
    return max(1, int(np.floor(x + 0.5)))


def scaled_geometry(r: Recipe, scale: str | None = None) -> dict[str, Any]:
    """Width, height, kernel, pitch and the feature-size factor at a scale."""
    s = _scale.current(scale)
    W, H, k, p = r.width, r.height, r.kernel, float(r.spec["pitch_mm"])
    if s == "paper":
        return {"width": W, "height": H, "kernel": k, "pitch_mm": p, "feature": 1.0}
    if s == "standard":
        # The kernel shrinks with the sample (its half-width halved, rounded down) and the
        # pitch grows so it spans the same millimetres: the fraction of entries whose exit
        # texel leaves the sample then stays within 3 points of the paper's (it doubles with
        # the kernel kept), and the profile is the same function of millimetres.
        w2, h2 = _half_up(W / 2), _half_up(H / 2)
        ks = 2 * max(1, (k // 2) // 2) + 1 if k > 1 else k
        return {"width": w2, "height": h2, "kernel": ks,
                "pitch_mm": p * (k - 1) / (ks - 1) if ks > 1 else p,
                "feature": max(w2, h2) / max(W, H)}
    f = min(1.0, 32 / max(W, H))
    ks = min(k, 11)
    return {"width": _half_up(W * f), "height": _half_up(H * f), "kernel": ks,
            "pitch_mm": p * (k - 1) / (ks - 1) if ks > 1 else p, "feature": f}


def _veins(H, W, v: dict, feature: float, g) -> tuple[np.ndarray, np.ndarray]:
    """Meandering light-blocking veins as level sets of smooth noise: texels within
    width_px / 2 of a contour of ``levels * noise``, distance estimated by value/|grad|.
    Returns the mask and the noise (its level lines are the veins' direction)."""
    n = smooth_noise(H, W, v.get("scale_px", 30) * feature, g) * v.get("levels", 3)
    gy, gx = np.gradient(n)
    dist = np.abs(n - np.round(n)) / np.maximum(np.hypot(gx, gy), 1e-9)
    return (dist < max(0.5, v.get("width_px", 1.5) * max(feature, 0.5)) / 2).astype(float), n


def _orientation(an: dict, H: int, W: int, feature: float, g, vein_noise, cell) -> np.ndarray:
    """Fibre angle theta(x) (radians, from the x axis towards y) of ``[anisotropy]``.

    - ``fixed``: theta_deg everywhere;
    - ``noise``: theta_deg plus a smooth field of amplitude theta_variation_deg (fibres that
      meander, as in a felted stone);
    - ``veins``: along the level lines of the vein noise, i.e. parallel to the veins (the
      foliation of a metamorphic stone carries both), plus the smooth variation;
    - ``cells``: theta_deg plus an angle drawn uniformly in [0, 180) per chessboard square or
      Voronoi cell (each tile or grain cut with its own grain), plus the smooth variation.
    """
    fld = an.get("field", "fixed")
    th = np.full((H, W), np.radians(an.get("theta_deg", 0.0)))
    if fld == "veins":
        gy, gx = np.gradient(vein_noise)
        # the tangent of a level line is perpendicular to the gradient (gx, gy)
        th = th + np.arctan2(gx, -gy)
    elif fld == "cells":
        th = th + np.pi * g.random(int(cell.max()) + 1)[cell]
    var = np.radians(an.get("theta_variation_deg", 0.0))
    if var > 0:
        th = th + 2 * var * (smooth_noise(H, W, an.get("scale_px", 30) * feature, g) - 0.5)
    return th


def material_maps(r: Recipe, scale: str | None = None, rng=None) -> MaterialMaps:
    """Per-texel coefficient maps of a recipe at a scale (random parts drawn from ``rng``,
    by default the recipe's seed)."""
    geo = scaled_geometry(r, scale)
    H, W, f = geo["height"], geo["width"], geo["feature"]
    g = np.random.default_rng(r.seed if rng is None else rng)
    spec = r.spec
    mats = list(r.materials.values())
    sa0 = np.array([m["sigma_a"] for m in mats])          # (M, 3)
    ss0 = np.array([m["sigma_s"] for m in mats])
    eta0 = np.array([m["eta"] for m in mats])
    pat = spec["pattern"]
    yy, xx = np.mgrid[0:H, 0:W]
    if pat["type"] == "uniform":
        lab = np.zeros((H, W), dtype=int)
        cell = lab
    elif pat["type"] == "chessboard":
        q = pat.get("squares", 4)
        lab = ((yy * q // H) + (xx * q // W)) % 2
        cell = (yy * q // H) * q + (xx * q // W)
    else:
        n = pat.get("cells", 30)
        w = np.asarray(pat.get("weights", [1.0] * len(mats)), dtype=float)
        seeds = g.random((n, 2)) * [H, W]
        cell_mat = g.choice(len(mats), size=n, p=w / w.sum())
        d2 = (yy[..., None] - seeds[:, 0]) ** 2 + (xx[..., None] - seeds[:, 1]) ** 2
        cell = np.argmin(d2, axis=-1)
        lab = cell_mat[cell]
    sa = np.moveaxis(sa0[lab], -1, 0).copy()               # (3, H, W)
    ss = np.moveaxis(ss0[lab], -1, 0).copy()
    eta = eta0[lab]
    var = spec.get("variation", {})
    sc = var.get("scale_px", 20) * f
    if var.get("sigma_a", 0):
        # Log-normal-like factor: pigment concentration varies smoothly, per channel a bit.
        common = smooth_noise(H, W, sc, g) - 0.5
        for c in range(3):
            own = smooth_noise(H, W, sc, g) - 0.5
            sa[c] *= np.exp(2 * var["sigma_a"] * (0.8 * common + 0.2 * own))
    if var.get("sigma_s", 0):
        ss *= np.exp(2 * var["sigma_s"] * (smooth_noise(H, W, sc * 0.7, g) - 0.5))[None]
    vein = vein_noise = None
    tau = np.zeros(3)
    if "veins" in spec:
        v = spec["veins"]
        vein, vein_noise = _veins(H, W, v, f, g)
        tau = np.asarray(_triple(r.path, "veins.tau_per_mm", v.get("tau_per_mm", 1.0),
                                 lo=0.0, lo_open=False))
        sa = np.where(vein[None] > 0, sa * v.get("sigma_a_factor", 1.0), sa)
        ss = np.where(vein[None] > 0, ss * v.get("sigma_s_factor", 1.0), ss)
    stretch = None
    if "anisotropy" in spec:
        # Drawn after everything else, so the isotropic parts of a recipe are the same maps
        # with or without its anisotropy.
        an = spec["anisotropy"]
        log_ratio = np.log(np.array([m["anisotropy"] for m in mats]))[lab]
        th = _orientation(an, H, W, f, g, vein_noise, cell)
        rv = an.get("ratio_variation", 0.0)
        if rv > 0:
            log_ratio = log_ratio * np.exp(2 * rv * (smooth_noise(
                H, W, an.get("scale_px", 30) * f, g) - 0.5))
        stretch = np.stack(log_stretch(np.exp(log_ratio), th))
    return MaterialMaps(sa, ss, eta, vein, tau, stretch)


def synth_code(package: str | os.PathLike | None = None,
               cache_dir: str | os.PathLike | None = None) -> str:
    """SHA-256 (16 hex digits) of the code that builds a material: this module and every
    module of the package it imports, directly or through others
    (:func:`gensss._code.import_closure`: the physics in ``synth/``, the data writer, the
    package's core), without docstrings and comments. A built material whose sidecar holds
    another hash is rebuilt, so an edit of the physics can never leave an old material in
    the book; an edit of the renderer, a baseline or an experiment (none of which the builder
    imports) rebuilds nothing. ``package``: the package folder (default: this one);
    ``cache_dir``: where the code hashes are remembered (default ``data-synth/cache``)."""
    root = Path(package) if package is not None else _ROOT / "gensss"
    files = import_closure([root / "synth" / "recipes.py"], root)
    memo = Path(cache_dir if cache_dir is not None else CACHE_DIR) / CODE_MEMO
    return files_hash(files, root, memo)


def cache_path(name: str, scale: str | None = None,
               cache_dir: str | os.PathLike | None = None) -> Path:
    """``<cache_dir>/<scale>/<name>.npy`` (cache_dir default ``data-synth/cache``)."""
    s = _scale.current(scale)
    return Path(cache_dir if cache_dir is not None else CACHE_DIR) / s / f"{name}.npy"


def _up_to_date(npy: Path, meta: dict) -> bool:
    """True when the cached pair loads and was built from the same recipe, seed, scale and
    versions: the sidecar's provenance matches and the array's SHA-256 is the sidecar's (a
    sidecar alone, or one beside another array, is never "up to date")."""
    js = npy.with_suffix(".json")
    if not (npy.is_file() and js.is_file()):
        return False
    try:
        head = _read_sidecar(npy, js, verify=True)
    except (OSError, ValueError):
        return False
    m = head.get("meta", {})
    return all(m.get(k) == meta[k] for k in ("recipe_sha256", "gensss_version",
                                              "synth_code", "scale", "seed"))


def _make_cache_dir(d: Path) -> None:
    for p in reversed((d, *d.parents)):
        if p.exists() and not p.is_dir():
            raise NotADirectoryError(f"cache location {p} is a file, not a directory; name a "
                                     "directory for the cache (--cache DIR) or remove the file")
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OSError(e.errno, f"cannot create the cache directory {d} ({e.strerror}); name "
                      "a writable directory for the cache (--cache DIR)") from None


def build(name: str, scale: str | None = None, cache_dir: str | os.PathLike | None = None, *,
          force: bool = False, progress: bool = True, materials_dir=None,
          threads: int | None = 1) -> Path:
    """Build one material into the cache (skipped when up to date) and return its ``.npy``.

    Streams row blocks through :func:`gensss.data.write_data_file`, the writer of
    :meth:`ScatteringData.save` (memory stays at a few blocks): the ``.npy`` + ``.json`` pair
    is replaced atomically as a pair, so a build killed at any instant leaves the previous
    build (if any) or the new one, loadable, plus at most a ``*.part`` file that the next
    write in that directory sweeps. "Up to date" means the provenance in the sidecar (recipe,
    seed, scale, the builder's code: :func:`synth_code`) matches *and* the array's SHA-256
    is the sidecar's. float32 on disk at standard/paper scale,
    float64 at smoke.

    Parameters
    ----------
    name : recipe name (see :func:`list_materials`; in ``materials_dir``) or the path of a
        ``.toml`` recipe of one's own (see ``data-synth/README.md``, "Your own recipe")
    scale : 'smoke' | 'standard' | 'paper' (default ``$GENSSS_SCALE`` or standard)
    cache_dir : root of the cache (default ``data-synth/cache``)
    force : rebuild even if up to date, and replace a material of the same name that
        another recipe file built (refused otherwise)
    materials_dir : folder of the recipes named by ``name`` (default ``data-synth/materials``)
    progress : show a tqdm bar
    threads : torch intra-op threads (1 is fastest for the cache-sized blocks used here)
    """
    from .. import __version__
    s = _scale.current(scale)
    r = recipe(name, materials_dir)
    geo = scaled_geometry(r, s)
    _check_kernel(r, geo, s)
    npy = cache_path(r.name, s, cache_dir)
    dtype = np.dtype(np.float64 if s == "smoke" else np.float32)
    meta = {"recipe": r.name, "recipe_file": _recipe_file(r.path), "recipe_sha256": r.sha256,
            "seed": r.seed, "scale": s, "gensss_version": __version__,
            "synth_code": synth_code(cache_dir=cache_dir), "model": r.spec["model"],
            "mixing": r.spec["mixing"], "description": r.spec.get("description", ""),
            "materials": r.materials}
    if not force and _up_to_date(npy, meta):
        return npy
    if looking_up():
        raise NotCached(f"material {name!r} is not built at scale {s!r} ({npy})")
    _make_cache_dir(npy.parent)
    with computing_once(npy):  # a parallel chapter may be building it right now
        if not force and _up_to_date(npy, meta):
            return npy
        if not force:
            _refuse_other_recipe(npy, meta)
        return _build(r, s, geo, npy, dtype, meta, progress, threads)


def _recipe_file(path: Path) -> str:
    """The recipe's file as the sidecar records it: relative to the repository for the
    shipped recipes (a moved checkout keeps its cache), else the absolute path."""
    p = path.resolve()
    return p.relative_to(_ROOT).as_posix() if p.is_relative_to(_ROOT) else str(p)


def _refuse_other_recipe(npy: Path, meta: dict) -> None:
    """Refuse to replace a cached material that another recipe file of the same name built
    (a user's own ``yellow_wax.toml`` beside the shipped one): each would silently rebuild
    over the other."""
    try:
        old = _read_sidecar(npy, npy.with_suffix(".json"), verify=False).get("meta", {})
    except (OSError, ValueError):  # nothing there, or nothing loadable: nothing to keep
        return
    had = old.get("recipe_file")
    # (a sidecar written before this check holds the file's name alone: nothing to compare)
    if isinstance(had, str) and Path(had).name != had and had != meta["recipe_file"]:
        raise RecipeError(f"{npy} holds the material built from the recipe {had}; building "
                          f"{meta['recipe_file']} (the same name, {meta['recipe']!r}) would "
                          "replace it. Rename one of the two recipes (file and 'name'), "
                          "build into another cache (--cache DIR, cache_dir=), or replace it "
                          "on purpose (--force, force=True)")


def _build(r, s, geo, npy, dtype, meta, progress, threads) -> Path:
    N, D = geo["width"] * geo["height"], geo["kernel"] ** 2
    nbytes = 3 * N * D * dtype.itemsize
    if nbytes > MAX_BYTES:
        raise RecipeError(f"{r.path}: keys 'width', 'height', 'kernel': {geo['width']}x"
                          f"{geo['height']}, k={geo['kernel']} at scale {s} needs "
                          f"{nbytes / 2 ** 30:.1f} GiB, more than the {MAX_BYTES / 2 ** 30:.0f}"
                          " GiB a build allows")
    check_output_file(npy)  # a read-only cache fails here, before the synthesis
    free = shutil.disk_usage(npy.parent).free
    if nbytes > free:
        raise RecipeError(f"{r.path}: keys 'width', 'height', 'kernel': the {s} build needs "
                          f"{nbytes / 2 ** 30:.2f} GiB but {npy.parent} has "
                          f"{free / 2 ** 30:.2f} GiB free")
    need, avail = N * _map_bytes_per_texel(r), _available_memory()
    if avail is not None and need > avail:
        raise RecipeError(f"{r.path}: keys 'width', 'height': the {s} build holds the "
                          f"coefficient maps of its {geo['width']}x{geo['height']} texels in "
                          f"memory, about {need / 2 ** 30:.1f} GiB, and this machine has "
                          f"{avail / 2 ** 30:.1f} GiB available; build a smaller sample or at "
                          "a smaller scale")
    maps = material_maps(r, s)
    acq = None
    if "acquisition" in r.spec:
        a = r.spec["acquisition"]
        acq = Acquisition(a.get("photons"), a.get("mantissa_bits"), a.get("floor", 0.0))
    stats: dict = {}
    bar = None
    if progress:
        from tqdm.auto import tqdm
        bar = tqdm(total=N, desc=f"{r.name} [{s}]", unit="row", leave=False)

    def blocks():
        for a, b, blk in iter_blocks(maps, geo["kernel"], geo["pitch_mm"],
                                     model=r.spec["model"], mixing=r.spec["mixing"],
                                     acquisition=acq, rng=r.seed, dtype=dtype,
                                     max_albedo=r.spec["max_albedo"], stats=stats,
                                     threads=threads):
            if not np.isfinite(blk).all() or blk.min(initial=0.0) < 0:
                raise RuntimeError(f"{r.path}: synthesis produced non-finite or negative "
                                   f"values in rows {a}:{b}; report this recipe")
            yield a, blk
            if bar is not None:
                bar.update(b - a)
        # known only once every row is synthesized; the sidecar is written after this
        meta["rows_capped"] = stats.get("rows_capped", 0)

    meta["geometry"] = geo
    # The header comes from ScatteringData itself (same format as .save); a zero-stride
    # stand-in of the right shape and dtype validates the geometry without paging the
    # written file back in (the values are checked block by block above). meta is the same
    # dict object, so rows_capped set at the end of the blocks reaches the sidecar.
    stand_in = np.broadcast_to(np.zeros((), dtype=dtype), (3, N, D))
    head = ScatteringData(stand_in, width=geo["width"], height=geo["height"],
                          kernel=geo["kernel"], pitch_mm=geo["pitch_mm"], name=r.name,
                          meta=meta).header()
    try:
        write_data_file(npy, head, blocks(), shape=(3, N, D), dtype=dtype)
    finally:
        if bar is not None:
            bar.close()
    return npy


def _map_bytes_per_texel(r: Recipe) -> int:
    """Peak bytes per texel of :func:`material_maps` (the build's only memory that grows
    with the sample; the data are streamed): 121-169 B measured with tracemalloc on the
    shipped recipes at standard scale, so 200, plus 16 B per cell of a Voronoi pattern (its
    texel-to-seed distances: 703 B for artificial_stone's 40 cells)."""
    pat = r.spec["pattern"]
    return 200 + (16 * pat.get("cells", 30) if pat["type"] == "voronoi" else 0)


def _available_memory() -> int | None:
    """Bytes of memory available to a new allocation (Linux's MemAvailable), or None where
    unknown: then no check."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def load_material(name: str, scale: str | None = None,
                  cache_dir: str | os.PathLike | None = None, **kwargs) -> ScatteringData:
    """The material's data at a scale, memory-mapped; built first if missing or stale.

    The array is hashed once, not twice: :func:`build` has just checked it against the
    sidecar (or written it), so the load skips its own check (a sidecar left staged by an
    interrupted write is still resolved by hash, see :func:`gensss.data.write_data_file`).
    """
    return load_data(build(name, scale, cache_dir, **kwargs), verify=False)


