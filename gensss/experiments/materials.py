"""Chapter "Synthetic measured materials": albedo maps, Fig. 3 profiles, physics validation.

- :func:`albedo_maps` -- the eight diffuse albedo maps sum_d R'(x_i, d).
- :func:`profiles` -- the paper's Fig. 3: R'(x_i, d) of one incident texel, all offsets, per
  channel (a row of the data matrix).
- :func:`validation` -- :func:`gensss.experiments.validation.dipole_vs_mc_vs_mitsuba`
  through the result cache, plus :func:`validation_summary`, the numbers the prose states.
"""

from __future__ import annotations

import numpy as np

from .. import scale as _scale
from .cache import cached_json

__all__ = ["albedo_maps", "profiles", "validation", "validation_summary"]


def albedo_maps(scale: str | None = None, materials=None) -> dict:
    """``{"scale", "maps": {name: (3, H, W) albedo}, "geometry": {name: (W, H, k)}}``."""
    from ..synth import list_materials, load_material

    sc = _scale.current(scale)
    names = list(materials) if materials is not None else list_materials()
    maps, geom = {}, {}
    for n in names:
        d = load_material(n, sc, progress=False)
        maps[n] = d.albedo()
        geom[n] = (d.width, d.height, d.kernel)
    return {"scale": sc, "maps": maps, "geometry": geom}


def profiles(name: str = "artificial_stone", scale: str | None = None, texel=None) -> dict:
    """The paper's Fig. 3: R'(x_i, d) over every offset d for one incident texel x_i.

    The paper plots the first row of the matrix (x_i = 0); a corner texel has half its
    kernel outside the sample, so the default here is the texel at the sample's centre
    (``texel=(x, y)`` picks another; ``texel=0`` the first row as the paper).

    Returns ``{"name", "scale", "texel": (x, y), "index", "d": (D,), "values": (3, D),
    "radius": (D,), "kernel"}``.
    """
    from ..synth import load_material

    sc = _scale.current(scale)
    data = load_material(name, sc, progress=False)
    if texel is None:
        x, y = data.width // 2, data.height // 2
    elif np.isscalar(texel):
        i = int(texel)
        x, y = i % data.width, i // data.width
    else:
        x, y = (int(v) for v in texel)
    i = y * data.width + x
    vals = np.asarray(data.values[:, i], dtype=np.float64)
    return {"name": name, "scale": sc, "texel": (x, y), "index": i,
            "d": np.arange(data.n_offsets), "values": vals, "radius": data.radius,
            "kernel": data.kernel}


def validation(scale: str | None = None, rng: int = 0) -> dict:
    """:func:`gensss.experiments.validation.dipole_vs_mc_vs_mitsuba` at ``scale``, stored in
    the result cache (it runs Monte Carlo and Mitsuba: minutes at standard scale)."""
    from .validation import dipole_vs_mc_vs_mitsuba

    sc = _scale.current(scale)
    try:
        import mitsuba  # noqa: F401
        have = True
    except ImportError:
        have = False
    return cached_json({"kind": "validation", "scale": sc, "rng": rng, "mitsuba": have},
                       lambda: dipole_vs_mc_vs_mitsuba(sc, rng=rng), name="validation",
                       scale=sc)


def validation_summary(res: dict) -> dict:
    """The numbers the chapter states, per material: the dipole's profile error against the
    Monte Carlo (median and max |rel. error| over bins with signal), R_tot of each method
    with the relative differences, and Mitsuba-vs-MC |z| (max and median over bins)."""
    out = {}
    for name, m in res["materials"].items():
        p = m["profile"]
        mc, se = np.asarray(p["mc"], float), np.asarray(p["mc_se"], float)
        rel = np.asarray(p["rel_err_dipole"], float)
        ok = np.isfinite(rel) & (mc > 3 * se)
        rt = m["R_tot"]
        s = {"rel_err_median": float(np.median(np.abs(rel[ok]))) if ok.any() else np.nan,
             "rel_err_max": float(np.max(np.abs(rel[ok]))) if ok.any() else np.nan,
             "R_tot_dipole": np.asarray(rt["dipole"], float),
             "R_tot_mc": np.asarray(rt["mc"], float),
             "R_tot_mc_se": np.asarray(rt["mc_se"], float)}
        s["R_tot_rel_dipole"] = s["R_tot_dipole"] / s["R_tot_mc"] - 1
        if rt.get("mitsuba") is not None:
            mi, mise = np.asarray(rt["mitsuba"], float), np.asarray(rt["mitsuba_se"], float)
            ref = np.asarray(rt.get("mc_finite_slab", rt["mc"]), float)
            rse = np.asarray(rt.get("mc_finite_slab_se", rt["mc_se"]), float)
            s["R_tot_mitsuba"] = mi
            s["R_tot_mitsuba_z"] = (mi - ref) / np.hypot(mise, rse)
            z = np.asarray(m["beam"]["z"], float)
            z = np.abs(z[np.isfinite(z)])
            s["beam_z_max"] = float(z.max()) if z.size else np.nan
            s["beam_z_median"] = float(np.median(z)) if z.size else np.nan
            s["beam_frac_over_3"] = float(np.mean(z > 3)) if z.size else np.nan
        out[name] = s
    return out


def reparam_example(scale: str | None = None, name: str = "veined_marble", side: int = 12,
                    channel: int | None = None, rng: int = 0) -> dict:
    """The paper's Fig. 2: R(x_i, x_o) of a ``side`` x ``side`` texel crop of a veined
    material (``ScatteringData.to_full`` of the crop; exits outside the crop are dropped),
    R'(x_i, d) of the same rows, and R''(x_i, d) transformed with the genes the GA chose
    for transformation 14 (the fit of the Table 2 chapter, from the cache).

    ``channel`` None: the channel the transformation changes most, by ``change``: per
    channel the largest |R'' − R'/max R'| over the crop, as a fraction of that maximum
    (what the transformation does beyond the normalization; 0 for the identity). Paper
    Fig. 2c shows a transformation at work: a channel whose genes came out as the identity
    (α = 1) shows two panels that differ only in their colour bars.

    Returns ``{"name", "scale", "crop": (x0, y0, side), "full" (n, n), "reparam" (n, D),
    "transformed" (n, D), "genes" (3, 2), "gene_names", "channel", "reading", "kernel",
    "change" (3,), "channel_max" (the whole channel's maximum, which R'' is normalized by,
    not the crop's)}`` of ``channel``.
    """
    from .. import transforms
    from ..data import ScatteringData
    from ..fit import channel_max
    from ..synth import load_material
    from .cache import cached_fit
    from .search import fit_kwargs

    sc = _scale.current(scale)
    data = load_material(name, sc, progress=False)
    s = int(min(side, data.width, data.height))
    x0, y0 = (data.width - s) // 2, (data.height - s) // 2
    rows = np.array([(y0 + y) * data.width + (x0 + x) for y in range(s) for x in range(s)])
    vals = np.asarray(data.values[:, rows], dtype=np.float64)
    crop = ScatteringData(vals, width=s, height=s, kernel=data.kernel, pitch_mm=data.pitch_mm)
    kw = fit_kwargs(sc, 14, None, rng)
    model = cached_fit(data, scale=sc, **kw)
    t = transforms.get(14, reading=model.transform.reading)
    mx = channel_max(data.values)
    T = [np.asarray(t.forward(vals[c], model.genes[c], radius=data.radius, scale=mx[c]))
         for c in range(3)]
    change = np.array([float(np.abs(T[c] - vals[c] / mx[c]).max()) for c in range(3)])
    c = int(np.argmax(change)) if channel is None else int(channel)
    return {"name": name, "scale": sc, "crop": (x0, y0, s), "full": crop.to_full()[c],
            "reparam": vals[c], "transformed": T[c], "genes": model.genes,
            "gene_names": list(t.gene_names), "channel": c, "reading": t.reading,
            "kernel": int(data.kernel), "change": change, "channel_max": float(mx[c])}
