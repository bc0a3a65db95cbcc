"""The experiments' settings per scale, in one place, and the notes that print them.

Every experiment reads its work size from :func:`settings` (``section``, ``scale``):

- ``method`` -- chapter 1: the albedo material's width, height, kernel and K_max;
- ``search`` -- chapters 4-5: GA rows, generation cap, the optimizer comparison's grid;
- ``validation`` -- chapter 2: photons, bins and Mitsuba's work in the physics check;
- ``comparison`` -- chapters 6-11: crop, solver settings, size grids of every baseline;
- ``when`` -- chapter 14: the sweeps' sample size, GenSSS's fit, solver settings and the
  values of every knob.

``smoke`` is sized for seconds (the test suite and CI: the numbers check the pipeline,
not the paper), ``standard`` for the default book on two shared CPU cores, ``paper`` for
the paper's full data and the solvers' defaults.

Comparison settings at ``standard`` scale are sized so that the six comparison chapters
build from a cold result cache in under 15 minutes on the book machine's two shared CPU
cores (measured: 12 min 14 s wall, peak RSS 1.9 GB, for ``book/build.py --chapters
06-baselines ... 11-cost --force`` with ``GENSSS_RESULT_CACHE`` empty; the standard data
built beforehand in 40 s), and pay for it as follows:

- a centre crop of each material, ``crop`` = 48 texels a side, the kernel unchanged
  (k = 35 or 39). Responses whose exit texel leaves the crop are zero, as at any sample
  edge, but there are many more of them: 33-36 % of the entries against 7-17 % on the
  paper's samples (:func:`gensss.experiments.comparison.common.cut_fraction`). SubEdit
  knows where a sample ends, the factorizations must fit those zeros, and per-kernel
  storage (NMF's cluster profiles, the homogeneous g(d), GenSSS's h_j) weighs more on a
  small sample. So every evaluation also reports the RMSE over the interior texels,
  Fig. 8 and Fig. 15 match NMF's storage at the paper's geometry, and Table 3 gives its
  ratios at the paper's geometry too. The full standard data (up to 139 x 139 texels)
  would multiply every fit's cost by up to 8.
- the GA on 128 rows for at most 40 generations (MATLAB's rules allow 200, stopping after
  a 50-generation stall);
- Tucker's HOOI for 20 iterations; NMF's HALS for 40 sweeps with one k-means start (not
  converged: on the blue-wax crop at rank 4 the RMSE was 1.12e-4, 9.9e-5 and 8.8e-5 after
  15, 30 and 60 sweeps); SubEdit's CG to a relative residual of 1e-6 instead of 1e-9
  (the RMSE agrees to four digits, at half the iterations);
- BLAS and torch on one thread: with another process on the two cores, two threads made
  Tucker and GenSSS fits 5-7x slower.

NMF dominates the cost (about 60 % of the fit time: ranks 1-4 on five materials).
"""

from __future__ import annotations

import copy

from .. import scale as _scale
from . import paper

__all__ = ["SECTIONS", "settings", "settings_note", "comparison_note", "search_note",
           "table2_note", "when_note"]

_COMMON = dict(kmax=20, svd_K=(1, 2, 5, 10, 15), tucker=((20, 7), (30, 4)),
               nmf_ranks=(1, 2, 4), subedit_samples=(4, 8, 12), n_clusters=8, rng=0,
               gensss_K_fig13=10)

#: section -> scale -> settings. Read them through :func:`settings` (a copy).
SECTIONS: dict[str, dict[str, dict]] = {
    # Chapter 1: the albedo material (width, height, kernel) and the K sweep's K_max.
    "method": {
        "smoke": dict(width=24, height=20, kernel=9, kmax=20),
        "standard": dict(width=96, height=96, kernel=25, kmax=20),
        "paper": dict(width=128, height=128, kernel=39, kmax=20),
    },
    # Chapters 4-5: materials (None = all eight), GA rows, GA generation cap (None =
    # MATLAB's 100 x n_genes with its stall test), the grid (alpha values x range values)
    # and the material of the optimizer comparison.
    "search": {
        "smoke": dict(materials=None, search_rows=64, max_generations=10, grid=(21, 12),
                      compare="artificial_stone"),
        "standard": dict(materials=None, search_rows=128, max_generations=None,
                         grid=(41, 24), compare="artificial_stone"),
        "paper": dict(materials=None, search_rows=1024, max_generations=None, grid=(61, 40),
                      compare="artificial_stone"),
    },
    # Chapter 2's physics check. ``mitsuba`` lists the materials rendered with Mitsuba:
    # marble's ~10^3 scattering events per path are too slow for the scalar variant below
    # paper scale.
    "validation": {
        # Mitsuba: many seeds of few samples (its standard error is their spread), each
        # channel rendered grey (validation.py explains both).
        "smoke": dict(materials=("skin1",), photons=3000, n_bins=8, resolution=32, spp=4,
                      irr_spp=1 << 11, seeds=8, mitsuba=("skin1",)),
        "standard": dict(materials=("skin1", "marble"), photons=20_000, n_bins=20,
                         resolution=96, spp=8, irr_spp=1 << 13, seeds=16,
                         mitsuba=("skin1",)),
        "paper": dict(materials=("skin1", "marble"), photons=200_000, n_bins=30,
                      resolution=192, spp=32, irr_spp=1 << 15, seeds=32,
                      mitsuba=("skin1", "marble")),
    },
    # Chapters 6-11 (see the module docstring for what the standard settings cost).
    "comparison": {
        "smoke": dict(_COMMON, crop=None, search_rows=256, ga_options={"max_generations": 30},
                      tucker_kw={"n_iter_max": 20}, nmf_kw={"n_iter_max": 60, "n_init": 1},
                      subedit_kw={}, pareto=paper.TABLE3_MATERIALS, threads=1),
        "standard": dict(_COMMON, crop=48, search_rows=128,
                         ga_options={"max_generations": 40}, tucker_kw={"n_iter_max": 20},
                         nmf_kw={"n_iter_max": 40, "n_init": 1}, subedit_kw={"tol": 1e-6},
                         pareto=paper.TABLE3_MATERIALS, threads=1),
        "paper": dict(_COMMON, crop=None, search_rows=1024, ga_options=None, tucker_kw={},
                      nmf_kw={}, subedit_kw={}, pareto=paper.ALL, threads=None),
    },
}


# Chapter 14's sweeps on jade: the sample side (texels; the kernel and pitch of the scale),
# GenSSS's K and GA, solver settings of the baselines and the values of each knob.
_WHEN_FIT = {"nmf": {"rng": 0, "tol": 1e-4, "max_iter": 100}, "subedit": {"tol": 1e-6},
             "tucker": {"n_iter_max": 20}, "blend": {"rng": 0}}
SECTIONS["when"] = {
    "smoke": dict(size=12, K=5, rng=0, search_rows=64, ga_options={"max_generations": 8},
                  threads=1, fit_kw=_WHEN_FIT,
                  values={"contrast": (0.0, 1.2), "vein_density": (1, 6),
                          "vein_opacity": (0.0, 8.0), "anisotropy": (1.0, 6.0),
                          "orientation": (0.0, 90.0), "noise": (1e4, None)}),
    "standard": dict(size=40, K=5, rng=0, search_rows=128, ga_options={"max_generations": 30},
                     threads=1, fit_kw=_WHEN_FIT,
                     values={"contrast": (0.0, 0.6, 1.2), "vein_density": (1, 2, 6),
                             "vein_opacity": (0.0, 1.0, 4.0, 12.0),
                             "anisotropy": (1.0, 3.0, 6.0), "orientation": (0.0, 35.0, 70.0),
                             "noise": (1e4, 1e6, 1e8, None)}),
    "paper": dict(size=96, K=5, rng=0, search_rows=512, ga_options=None, threads=None,
                  fit_kw={"nmf": {"rng": 0, "tol": 1e-5}},
                  values={"contrast": (0.0, 0.15, 0.3, 0.6, 1.2),
                          "vein_density": (1, 2, 4, 8, 12),
                          "vein_opacity": (0.0, 1.0, 4.0, 12.0),
                          "anisotropy": (1.0, 1.5, 2.0, 3.0, 6.0),
                          "orientation": (0.0, 20.0, 45.0, 70.0, 90.0),
                          "noise": (1e4, 1e5, 1e6, 1e7, 1e8, None)}),
}


def settings(section: str, scale: str | None = None) -> dict:
    """The settings of ``section`` at ``scale`` (default :func:`gensss.scale.current`), a
    deep copy with ``scale`` added.

    Raises
    ------
    ValueError
        If ``section`` is not one of :data:`SECTIONS` or ``scale`` is not a scale.
    """
    if section not in SECTIONS:
        raise ValueError(f"settings section {section!r} is not one of {', '.join(SECTIONS)}")
    sc = _scale.current(scale)
    return dict(copy.deepcopy(SECTIONS[section][sc]), scale=sc)


def search_note(scale: str | None = None, n_materials: int | None = None,
                n_variants: int | None = None) -> str:
    """One Markdown paragraph: the GA settings of the search chapters at ``scale``."""
    s = settings("search", scale)
    what = (f"{n_materials} materials × {n_variants} transformation variants; "
            if n_materials is not None and n_variants is not None else "")
    return (f"Scale **{s['scale']}**: {what}the GA searches {s['search_rows']} random rows "
            + (f"and is capped at {s['max_generations']} generations (smoke: the numbers "
               "check the pipeline, not the paper)" if s["max_generations"] else
               "with MATLAB's stopping rules")
            + "; every rank-1 RMSE is over all rows.")


def comparison_note(scale: str | None = None) -> str:
    """One Markdown paragraph: what data and solver settings the comparison chapters use
    at ``scale`` (each prints it, so a reader knows what a number was computed on)."""
    from .comparison.common import cut_fraction, geometry_here

    s = settings("comparison", scale)
    ga = (s["ga_options"] or {}).get("max_generations")
    crop = (f"the centre {s['crop']} × {s['crop']} texels of each material (fewer where it "
            "is narrower; kernel unchanged; responses that leave the crop are zero, as at "
            "any sample edge)"
            if s["crop"] else "each material's full data at this scale")
    tk = s["tucker_kw"].get("n_iter_max")
    nk = s["nmf_kw"]
    cuts = [cut_fraction(*geometry_here(n, s["scale"])) for n in paper.ALL]
    ppr = [cut_fraction(*paper.GEOMETRY[n]) for n in paper.ALL]
    return (f"Scale **{s['scale']}**: every comparison runs on {crop}. GenSSS: transformation "
            f"14, one fit of K = {s['kmax']} terms per material (smaller K are its exact "
            f"truncations), GA on {s['search_rows']} random rows, "
            + (f"capped at {ga} generations" if ga else "MATLAB's stopping rules")
            + ". Tucker: HOOI, " + (f"{tk} iterations" if tk else "the solver's defaults")
            + f". Peers et al.: {s['n_clusters']} k-means clusters, HALS NMF"
            + (f" with {nk['n_iter_max']} sweeps, {nk['n_init']} k-means start"
               if nk else " with the solver's defaults")
            + ". SubEdit: CG to a relative residual of "
            + f"{s['subedit_kw'].get('tol', 1e-9):g}"
            + (f". Every fit runs on {s['threads']} thread(s), so that fit times compare "
               "across methods and suffer less from other processes on the machine"
               if s["threads"] else "")
            + ". RMSE is over all 3·N·D entries of R'(x_i, d); storage counts every scalar "
            f"as a double, as the paper does. {100 * min(cuts):.0f}–{100 * max(cuts):.0f} % of "
            "the entries here have their exit texel outside the sample, and so are zero, "
            f"against {100 * min(ppr):.0f}–{100 * max(ppr):.0f} % on the paper's samples: "
            "SubEdit knows where the sample ends, the factorizations must fit those zeros, "
            "so tables also give the RMSE over the interior texels (whole kernel inside)."
            + (" These settings keep the six comparison chapters within 15 minutes on two "
               "shared CPU cores; paper scale uses the full data and the solvers' defaults "
               "(the trade-offs are listed in `gensss.experiments.settings`)."
               if s["scale"] == "standard" else ""))


def table2_note(scale: str | None = None) -> str:
    """One Markdown paragraph: what the Table 2 chapter's fits are at ``scale``."""
    s = settings("search", scale)
    return (f"Scale **{s['scale']}**: GenSSS with K = 5 terms and transformation 14 on each "
            "material's full data at this scale (the fits of the search chapter, reused); "
            f"the GA searches {s['search_rows']} random rows "
            + (f"and is capped at {s['max_generations']} generations (smoke: the numbers "
               "check the pipeline, not the paper)" if s["max_generations"] else
               "with MATLAB's stopping rules")
            + "; our RMSE is over all 3·N·D entries of R'(x_i, d).")


def when_note(scale: str | None = None) -> str:
    """One Markdown paragraph: what chapter 14's sweeps are fitted on at ``scale``."""
    from ..synth.recipes import recipe, scaled_geometry
    from .comparison.ch14_when import BASE
    from .comparison.common import cut_fraction

    s = settings("when", scale)
    g = scaled_geometry(recipe(BASE), s["scale"])
    n = min(s["size"], g["width"], g["height"])
    ga = (s["ga_options"] or {}).get("max_generations")
    nv = sum(len(v) for v in s["values"].values())
    nmf = s["fit_kw"].get("nmf", {})
    return (f"Scale **{s['scale']}**: each of the {nv} sweep values is the {BASE} recipe with "
            f"one key changed, synthesized in memory as the centre {n} × {n} texels of its "
            f"maps at this scale (kernel k = {g['kernel']}, pitch {g['pitch_mm']:.3g} mm, so "
            f"{100 * cut_fraction(n, n, g['kernel']):.0f} % of the entries leave the sample). "
            f"GenSSS: K = {s['K']}, transformation 14, GA on {s['search_rows']} random rows"
            + (f", capped at {ga} generations" if ga else " with MATLAB's stopping rules")
            + "; its storage is the budget, and every baseline is sized to it by "
            "`gensss.baselines.budget.match_storage` (within 5 %; the homogeneous model has "
            "one size, far below). Peers et al.: HALS NMF to a relative tolerance of "
            f"{nmf.get('tol', 1e-5):g}"
            + (f" (at most {nmf['max_iter']} sweeps)" if "max_iter" in nmf else "")
            + (f"; every fit on {s['threads']} thread" if s["threads"] else "")
            + ". RMSE over all 3·N·D entries; fit times are single runs on a shared machine.")


_NOTES = {"comparison": comparison_note, "search": search_note, "table2": table2_note,
          "when": when_note}


def settings_note(section: str, scale: str | None = None, **kw) -> str:
    """The settings note of ``section`` at ``scale`` (Markdown): ``comparison``,
    ``search`` (keywords go to :func:`search_note`) or ``table2``."""
    if section not in _NOTES:
        raise ValueError(f"no settings note for section {section!r}; one of "
                         f"{', '.join(_NOTES)}")
    return _NOTES[section](scale, **kw)
