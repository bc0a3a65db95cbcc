"""The experiments' settings per scale, in one place, and the notes that print them.

Every experiment reads its work size from :func:`settings` (``section``, ``scale``):

- ``method`` -- chapter 1: the albedo material's width, height, kernel and K_max;
- ``search`` -- chapters 4-5: GA rows, generation cap, the optimizer comparison's grid;
- ``validation`` -- chapter 2: photons, bins and Mitsuba's work in the physics check;
- ``comparison`` -- chapters 6-11: crop, solver settings, size grids of every baseline;
- ``render`` -- chapters 12-14: which scene shows which material, the image size and
  samples, the K values rendered, the scenes whose effects are switched off in turn.
- ``when`` -- chapter 15: the sweeps' sample size, GenSSS's fit, solver settings and the
  values of every knob.

``smoke`` is sized for seconds (the test suite and CI: the numbers check the pipeline,
not the paper), ``standard`` for the default book on two shared CPU cores, ``paper`` for
the paper's full data and the solvers' defaults.

Comparison settings at ``standard`` scale run on whole samples: the standard data halve each
side of the paper's samples and the kernel with them (35 -> 17, 39 -> 19 texels, pitch x 2.1,
so the kernel spans the same millimetres), which leaves as many responses cut by the sample's
edge as on the paper's samples (within 0.5 percentage points; tested in tests/synth), where
the earlier 48 x 48 crop with the full kernel cut a third of the entries and favoured the
methods that know where a sample ends. Every baseline runs as the paper fitted them ("we
minimize the RMSE values"): NMF (torch HALS) to a stated relative decrease per sweep, its
sweeps recorded, Tucker's native HOOI and SubEdit's CG at the solvers' own tolerances (both
converge in seconds since they were rewritten). What standard still pays:

- NMF stops at a relative decrease of 1e-4 per sweep (paper scale: 1e-5). Measured on the
  standard blue wax (44 x 116, k = 17, C = 8, one thread): rank 2, 181 sweeps in 3.7 s,
  RMSE 2.0735e-4 against 2.0713e-4 at 1e-5 (+0.1 %); rank 8, 469 sweeps in 12.2 s, RMSE
  9.922e-5 against 9.423e-5 after 2384 sweeps in 68.5 s (+5 %). At 1e-5 the converged
  fits of chapters 6 and 9 took most of the comparison chapters' time (chapter 6: 17.5 min
  on a busy machine). The higher NMF ranks, where the gap is largest, are reached only in
  Table 3's search; there the size found may be one rank above what 1e-5 would give;
- the GA on 128 rows for at most 40 generations (MATLAB's rules allow 200, stopping after
  a 50-generation stall);
- one k-means start for NMF's clusters;
- BLAS and torch on one thread: with another process on the two cores, two threads made
  Tucker and GenSSS fits 5-7x slower.

Measured, `make book` from a fresh clone at 359022d (two chapters at once, the environment
made by `make test` before): 11 min 1 s, chapter execution 658 s, 1,256 CPU seconds; of
the chapters' own seconds, 6 took 294 s (Tucker, blending and NMF candidates), 4 272 s
(the GA search), 9 202 s (Table 3's size search), 11 130 s and 8 70 s (at 02a3511, 13 min
1 s). At 0707c7e the same build took 17 min 32 s (1,050 s of execution): since then
profile blending's NNLS is solved by block principal pivoting (16.4 s -> 0.88 s on the
standard jade at 64 bases, subset 8, and exact where coordinate descent stopped 1e-3 short
of the optimum), its reconstruction evaluates each texel's profile once, and SubEdit's
normal operator runs as batched matrix products (the 16-sample chessboard 4x4 fit 86.5 s
-> 68.5 s). Earlier costs gone before
that: every NMF size fitted twice under two file names, SubEdit searched up to 24 samples
per profile (3.4 min a fit on the chessboard and on jade, which never reach GenSSS's
RMSE). What remains is chapter 9's search (each of the four materials fits about five NMF
ranks, five SubEdit sizes and five blending sizes) and chapter 6's fits. Two threads do not
help these fits: NMF's products are memory-bound (measured on the standard chessboard 8x8:
rank 4 in 27.7 s on one thread, 25.3 s on two). On an AMD EPYC machine torch's MKL ran the
sweep's product with the transposed data 3.5x slower than numpy's BLAS; it now goes through
numpy (:func:`gensss.runtime.tbmm`): chapter 6's results from an empty result cache, one
thread, 504.6 s -> 272.6 s at 5841c45, the same numbers.

Render settings (chapters 12-14) render the comparison chapters' data and fits, so no model is
fitted twice. The whole comparison sample is mapped onto the object (mapping ``scale``): the
scenes' own ``crop`` mapping keeps k // 2 texels of wrap margin on each periodic side. At
standard scale images are 192 × 192 (the scene files say 256 × 256) at the paper's 16 spp
(121 images, each cached). Measured with ``book/build.py --chapters 12 13 14`` (two
kernels): from an empty result cache (materials built), 6 min 30 s at 02a3511 (chapter 12
58 s, 13 388 s, 14 313 s; 735 CPU seconds), and 11 min 10 s at c3b9e7d (chapter 12
62 s, 13 667 s, most of it Table 3's size search for Table 4, 14 407 s, the fits of Figs 11
and 14), both cores busy throughout (1,125 CPU seconds); before chapter 13 was split off
chapter 14's figures, 13 min 16 s, one core idle for 12 of them (850 CPU seconds). Running
Table 3's searches in two worker processes as well (tried at 15f6617, since removed) gave
11 min 16 s: the cores were already busy; the work itself takes the time. With the
comparison fits in the result cache and no render in it: 1 min 58 s (chapter 12 69 s, 13
107 s, 14 45 s). Paper scale uses the scene
files' 512 × 512.
"""

from __future__ import annotations

import copy

from .. import scale as _scale
from . import paper

__all__ = ["SECTIONS", "settings", "settings_note", "comparison_note", "search_note",
           "table2_note", "render_note", "when_note"]

_COMMON = dict(kmax=20, svd_K=(1, 2, 5, 10, 15), tucker=((20, 7), (30, 4)),
               nmf_ranks=(1, 2, 4), subedit_samples=(4, 8, 12), n_clusters=8, rng=0,
               # Table 3's "comparable accuracy" searches these sizes (ascending) by
               # bisection: the smallest that reaches GenSSS K = 5's RMSE, to one rank or
               # one sample per profile (the Pareto fronts keep the coarse grids above)
               # a baseline "at its best" at a budget (common.best_at_budget): NMF tries
               # this many ranks within 5 % of it, each with this many cluster counts
               best_sizes=2, best_per_size=2,
               # ... compared with these solver settings, the winner refitted with the
               # chapter's own (NMF's choice at 1e-4 costs about a tenth of its 1e-5 fit)
               best_screen={"nmf": {"tol": 1e-4}},
               table3_nmf_ranks=tuple(range(1, 33)),
               # (SubEdit's CG fit grows steeply with its samples: at standard 8 took 10 s,
               # 16 took 98 s and 24 took 206 s on the chessboard, which never reached)
               table3_subedit_samples=tuple(range(1, 17)),
               gensss_K_fig13=10,
               # profile blending's (n_bases, subset) sizes for Table 3 and the Pareto
               # fronts: 7, 11, 15, 23 and 35 doubles per texel (GenSSS K = 5: ~15)
               blend_sizes=((8, 1), (8, 2), (16, 3), (32, 5), (64, 8)),
               # Chapter 11's fit times: the points that can decide (none beats them in
               # RMSE at a third of their single-run time: the same fit's seconds differed
               # by up to 2x between builds, 54 % of settings by more than 1.6x) fitted again
               # this many rounds, interleaved, on one process (comparison.ch11_cost.retimed)
               time_rounds=5, retime_within=3.0)

_RENDER = dict(
    scenes={"artificial_stone": "torus", "chessboard_8x8": "plane", "chessboard_4x4": "plane",
            "marble_closeup": "sphere", "yellow_wax": "ellipsoid", "jade": "sphere",
            "veined_marble": "cylinder", "blue_wax": "cylinder"},
    mapping="scale", spp=16, seed=0, sweep=("sphere", "jade"), pipeline="sphere")

#: section -> scale -> settings. Read them through :func:`settings` (a copy).
SECTIONS: dict[str, dict[str, dict]] = {
    # Chapter 1: the albedo material (width, height, kernel) and the K sweep's K_max.
    "method": {
        "smoke": dict(width=24, height=20, kernel=9, kmax=20),
        "standard": dict(width=96, height=96, kernel=25, kmax=20),
        "paper": dict(width=128, height=128, kernel=39, kmax=20),
    },
    # Chapters 4-5: materials (None = all eight), GA rows, GA generation cap (None =
    # MATLAB's 100 x n_genes with its stall test), the grid (alpha values x range values),
    # the material of the optimizer comparison, and its GA sweep: the population sizes
    # (the paper's 10 x n_genes = 20, MATLAB's default 50 for <= 5 genes, more) and the
    # seeded runs of each (a GA run on the search rows takes about 0.3 s per 20
    # individuals at standard scale).
    "search": {
        "smoke": dict(materials=None, search_rows=64, max_generations=10, grid=(21, 12),
                      compare="artificial_stone", ga_populations=(20, 50), ga_runs=2),
        "standard": dict(materials=None, search_rows=128, max_generations=None,
                         grid=(41, 24), compare="artificial_stone",
                         ga_populations=(20, 50, 100), ga_runs=5),
        "paper": dict(materials=None, search_rows=1024, max_generations=None, grid=(61, 40),
                      compare="artificial_stone", ga_populations=(20, 50, 100, 200),
                      ga_runs=5),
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
        # smoke: Table 3 searches fewer sizes (ranks to 12, samples to 8, three blending
        # sizes): its numbers check the pipeline (chapter 9's findings: 29 s -> 15 s)
        "smoke": dict(_COMMON, crop=None, search_rows=256, ga_options={"max_generations": 30},
                      tucker_kw={}, nmf_kw={"tol": 1e-4, "max_iter": 500, "n_init": 1},
                      subedit_kw={}, pareto=paper.TABLE3_MATERIALS, threads=1,
                      table3_nmf_ranks=tuple(range(1, 13)),
                      table3_subedit_samples=tuple(range(1, 9)),
                      blend_sizes=((8, 1), (16, 3), (32, 5)), time_rounds=2),
        "standard": dict(_COMMON, crop=None, search_rows=128,
                         ga_options={"max_generations": 40}, tucker_kw={},
                         nmf_kw={"tol": 1e-4, "max_iter": 3000, "n_init": 1}, subedit_kw={},
                         pareto=paper.TABLE3_MATERIALS, threads=1,
                         # (5 rounds took 243 s of chapter 11's, alone, on a slow day)
                         time_rounds=3),
        "paper": dict(_COMMON, crop=None, search_rows=1024, ga_options=None, tucker_kw={},
                      nmf_kw={"tol": 1e-5, "n_init": 1}, subedit_kw={}, pareto=paper.ALL,
                      threads=None),
    },
    # Chapters 12-14. ``scenes``: material -> the scene that shows it (each scene file names
    # its own material; blue wax and chessboard 4x4 borrow the cylinder and the plane, and
    # marble close-up the sphere: the globe's shipped mesh has texels of almost no area at
    # its poles, whose exitance B = Φ/A makes hot pixels that dominate an image's RMSE).
    # ``size``: image (width, height), None = the scene file's for the scale. ``sweep``: the
    # scene and material of Figs 9b/9d and of accuracy against time, ``sweep_K`` its K.
    # ``effects_scenes``: scenes rendered with each declared effect switched off in turn.
    # ``transport_repeat``: transports timed per render (the median is reported).
    # ``sweep_rounds``: rounds of Fig. 9d's transport timing (every K once a round).
    # ``effects_rounds``: rounds of chapter 12's timing of each effect (the fastest is used).
    "render": {
        "smoke": dict(_RENDER, size=None, sweep_K=(1, 2, 5, 10, 20),
                      effects_scenes=("sphere", "torus"), fig16=("artificial_stone",
                                                                 "yellow_wax"),
                      transport_repeat=3, sweep_rounds=5, effects_rounds=2),
        "standard": dict(_RENDER, size=(192, 192), sweep_K=tuple(range(1, 21)),
                         effects_scenes=("sphere", "torus", "ellipsoid", "cylinder", "globe",
                                         "plane"),
                         fig16=tuple(paper.FIG16), transport_repeat=5, sweep_rounds=15,
                         effects_rounds=3),
        "paper": dict(_RENDER, size=None, sweep_K=tuple(range(1, 21)),
                      effects_scenes=("sphere", "torus", "ellipsoid", "cylinder", "globe",
                                      "plane"),
                      fig16=tuple(paper.FIG16), transport_repeat=5, sweep_rounds=15,
                      effects_rounds=3),
    },
}


# Chapter 15's sweeps on jade: the sample side (texels; the kernel and pitch of the scale),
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


#: What "MATLAB's stopping rules" are (:func:`gensss.ga.minimize`), for the notes' readers.
MATLAB_STOP = ("MATLAB ga's stopping rules (the best RMSE's average relative change over 50 "
               "generations at most 10⁻⁶, or 100 generations per gene)")


def search_note(scale: str | None = None, n_materials: int | None = None,
                n_variants: int | None = None) -> str:
    """One Markdown paragraph: the GA settings of the search chapters at ``scale``."""
    s = settings("search", scale)
    what = (f"{n_materials} materials × {n_variants} transformation variants; "
            if n_materials is not None and n_variants is not None else "")
    return (f"Scale **{s['scale']}**: {what}the GA searches {s['search_rows']} random rows "
            + (f"and is capped at {s['max_generations']} generations (smoke: the numbers "
               "check the pipeline, not the paper)" if s["max_generations"] else
               f"with {MATLAB_STOP}")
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
            + (f"capped at {ga} generations (Table 2's fits run it to {MATLAB_STOP}, so "
               "where the cap stops it their K = 5 differs from the truncation here, by a few "
               "%)" if ga
               else MATLAB_STOP)
            + ". Tucker: HOOI (higher-order orthogonal iteration), "
            + (f"{tk} iterations" if tk else "the solver's defaults")
            + f". Peers et al.: {s['n_clusters']} k-means clusters at the sizes a figure "
            "fixes (a fit at its best at a storage budget chooses its rank and cluster count "
            "itself), HALS NMF (hierarchical "
            "alternating least squares)"
            + (f" to a relative decrease of {nk['tol']:g} per sweep"
               + (f" (at most {nk['max_iter']} sweeps)" if "max_iter" in nk else "")
               + (f", {nk['n_init']} k-means start" if "n_init" in nk else "")
               if nk else " with the solver's defaults")
            + ". SubEdit: CG to a relative residual of "
            + f"{s['subedit_kw'].get('tol', 1e-9):g}"
            + (f". Every fit runs on {s['threads']} thread{'s' if s['threads'] != 1 else ''}, "
               "so that fit times compare "
               "across methods and suffer less from other processes on the machine"
               if s["threads"] else "")
            + ". RMSE is over all 3·N·D entries of $R'(x_i, d)$; storage counts every scalar "
            f"as a double, as the paper does. {100 * min(cuts):.0f}–{100 * max(cuts):.0f} % of "
            "the entries here have their exit texel outside the sample, and so are zero, "
            f"against {100 * min(ppr):.0f}–{100 * max(ppr):.0f} % on the paper's samples: "
            "SubEdit knows where the sample ends, the factorizations must fit those zeros, "
            "so tables also give the RMSE over the interior texels (whole kernel inside)."
            + (" Standard scale differs from paper scale only in the sample's resolution "
               "(each side halved, the kernel with it) and the GA's budget (the trade-offs "
               "are listed in `gensss.experiments.settings`)."
               if s["scale"] == "standard" else ""))


def table2_note(scale: str | None = None) -> str:
    """One Markdown paragraph: what the Table 2 chapter's fits are at ``scale``."""
    s = settings("search", scale)
    return (f"Scale **{s['scale']}**: GenSSS with K = 5 terms and transformation 14 on each "
            "material's full data at this scale (the fits of the search chapter, reused); "
            f"the GA searches {s['search_rows']} random rows "
            + (f"and is capped at {s['max_generations']} generations (smoke: the numbers "
               "check the pipeline, not the paper)" if s["max_generations"] else
               f"with {MATLAB_STOP}")
            + "; our RMSE is over all 3·N·D entries of $R'(x_i, d)$.")


def render_note(scale: str | None = None) -> str:
    """One Markdown paragraph: what the render chapters render at ``scale``."""
    s = settings("render", scale)
    ks = s["sweep_K"]
    size = (f"{s['size'][0]} × {s['size'][1]} pixels" if s["size"]
            else "the scene files' resolution")
    return (f"Scale **{s['scale']}**: every image is {size} at {s['spp']} samples per pixel "
            f"(the paper's 16), sampler seed {s['seed']}, of the comparison chapters' data "
            "and fits (" + ("a centre crop of each material, " if
                            settings("comparison", scale)["crop"] else "")
            + "the whole sample mapped onto the object); GenSSS at K = "
            + (", ".join(str(k) for k in ks) if len(ks) <= 6 else f"{ks[0]}, {ks[1]}, …, {ks[-1]}")
            + " in the sweep scene "
            f"({s['sweep'][0]}, {s['sweep'][1]}); effects switched off in turn on "
            f"{', '.join(s['effects_scenes'])}. Times are those of the run that filled the "
            "result cache, on two CPU cores shared with other jobs.")


def when_note(scale: str | None = None) -> str:
    """One Markdown paragraph: what chapter 15's sweeps are fitted on at ``scale``."""
    from ..synth.recipes import recipe, scaled_geometry
    from .comparison.ch15_when import BASE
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
            + (f", capped at {ga} generations" if ga else f" with {MATLAB_STOP}")
            + "; its storage is the budget, and every baseline is sized to it by "
            "`gensss.baselines.budget.match_storage` (within 5 %; the homogeneous model has "
            "one size, far below). Peers et al.: HALS NMF (hierarchical alternating least "
            "squares) to a relative tolerance of "
            f"{nmf.get('tol', 1e-5):g}"
            + (f" (at most {nmf['max_iter']} sweeps)" if "max_iter" in nmf else "")
            + (f"; every fit on {s['threads']} thread" if s["threads"] else "")
            + ". RMSE over all 3·N·D entries; fit times are single runs on a shared machine.")


_NOTES = {"comparison": comparison_note, "search": search_note, "table2": table2_note,
          "render": render_note, "when": when_note}


#: What a folded note says it holds (:func:`settings_note` with ``folded``).
_SHARED_BY = {"comparison": "every comparison chapter", "render": "every render chapter"}


def settings_note(section: str, scale: str | None = None, *, folded: bool = False,
                  **kw) -> str:
    """The settings note of ``section`` at ``scale`` (Markdown): ``comparison``,
    ``search`` (keywords go to :func:`search_note`), ``table2``, ``render`` or ``when``.

    ``folded``: the note inside a closed ``<details>`` whose summary says the settings are
    those of every chapter of the section: the chapters after the first that prints it open,
    where the same paragraph read six times over."""
    if section not in _NOTES:
        raise ValueError(f"no settings note for section {section!r}; one of "
                         f"{', '.join(_NOTES)}")
    note = _NOTES[section](scale, **kw)
    if not folded:
        return note
    if section not in _SHARED_BY:
        raise ValueError(f"the {section!r} note belongs to one chapter: nothing to fold")
    return (f"<details><summary>Settings at scale {_scale.current(scale)}: those of "
            f"{_SHARED_BY[section]} (unfold to read them)</summary>\n\n{note}\n\n</details>")
