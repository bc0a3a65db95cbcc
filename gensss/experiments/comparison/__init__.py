"""Chapters 6-11: GenSSS against SVD, Tucker, NMF (Peers et al.), SubEdit and the homogeneous
conversion, at equal storage, with what each accuracy step costs.

One module per chapter, each with its experiment functions (plain arrays and numbers) and
one ``findings(scale)`` that returns them with what the chapter states and its verdicts;
the chapter's notebook and the claims ledger both call it, so a verdict is decided once:

- :mod:`.common` -- the data as the comparisons use it (:func:`comparison_data`, a centre
  crop at standard scale), every fit through the result cache
  (:func:`fit_representation`), its evaluation (:func:`evaluate`) and shared helpers.
- :mod:`.ch06_baselines` -- :func:`fig7` (Tucker against SVD K = 15 + ID 14),
  :func:`fig8` (NMF at equal storage), :func:`rank1_vs_svd`.
- :mod:`.ch07_ksweep` -- :func:`k_sweep` (Fig. 9a/c: RMSE, CR, fit time against K).
- :mod:`.ch08_responses` -- :func:`responses` (Figs 13 and 15), :func:`albedos` (Fig. 12).
- :mod:`.ch09_storage` -- :func:`table3` (Table 3: storage at comparable accuracy).
- :mod:`.ch10_homogeneous` -- :func:`homogeneous` (Fig. 16).
- :mod:`.ch11_cost` -- :func:`accuracy_cost` (every representation as storage, seconds,
  RMSE).
- :mod:`.ch15_when` -- controlled sweeps of one material's structure (contrast, veins,
  anisotropy, orientation, noise): every baseline's RMSE as a ratio to GenSSS's at equal
  storage, and its fit time.

The settings per scale are in :mod:`gensss.experiments.settings` (section
``"comparison"``), the paper's numbers in :mod:`gensss.experiments.paper`. Importing this
package registers the chapters' rows of the claims ledger.
"""

from __future__ import annotations

from .. import ledger as _ledger
from . import (
    ch06_baselines,
    ch07_ksweep,
    ch08_responses,
    ch09_storage,
    ch10_homogeneous,
    ch11_cost,
    ch15_when,
    common,
)
from .ch06_baselines import fig7, fig8, rank1_vs_svd
from .ch07_ksweep import k_sweep
from .ch08_responses import albedos, responses
from .ch09_storage import table3
from .ch10_homogeneous import homogeneous
from .ch11_cost import accuracy_cost
from .common import (
    METHOD_LABELS,
    cheapest,
    cheapest_in_time,
    comparison_data,
    crop,
    cut_fraction,
    evaluate,
    fit_representation,
    interior_rows,
    nmf_rank_at_paper_geometry,
    pareto_front,
)

__all__ = ["METHOD_LABELS", "crop", "comparison_data", "nmf_rank_at_paper_geometry",
           "pareto_front", "cheapest", "cheapest_in_time", "cut_fraction",
           "interior_rows", "fit_representation",
           "evaluate", "fig7", "fig8", "rank1_vs_svd", "k_sweep", "responses", "albedos", "table3",
           "homogeneous", "accuracy_cost", "CHAPTERS", "common", "ch06_baselines",
           "ch07_ksweep", "ch08_responses", "ch09_storage", "ch10_homogeneous", "ch11_cost",
           "ch15_when", "LEDGER_SECTIONS"]

#: Notebook stem -> the chapter's module (each has ``findings(scale)``).
CHAPTERS = {"06-baselines": ch06_baselines, "07-k-sweep": ch07_ksweep,
            "08-responses": ch08_responses, "09-storage": ch09_storage,
            "10-homogeneous": ch10_homogeneous, "11-cost": ch11_cost,
            "15-when-gensss-wins": ch15_when}


def _register(section: str, order: int, mod) -> None:
    """One ledger section per chapter, so that each chapter's rows at another scale show
    as soon as that chapter's results are cached there (see ``ledger(beside=...)``)."""
    @_ledger.claim(section, order=order)
    def rows(scale: str) -> list[dict]:
        return mod.findings(scale)["verdicts"]
    rows.__qualname__ = f"{mod.__name__}.findings"


#: The comparison chapters' sections of the claims ledger, in the ledger's order: each
#: chapter's ``findings`` verdicts (from the result cache when chapters 6-11 ran first).
LEDGER_SECTIONS = ("comparison-06", "comparison-07", "comparison-09", "comparison-10",
                   "comparison-08")
for _i, (_sec, _mod) in enumerate(zip(LEDGER_SECTIONS, (ch06_baselines, ch07_ksweep,
                                                          ch09_storage, ch10_homogeneous,
                                                          ch08_responses), strict=True)):
    _register(_sec, 60 + _i, _mod)
del _i, _sec, _mod


@_ledger.claim("when", order=66)
def _when_claims(scale: str) -> list[dict]:
    """Chapter 15's rows: one per sweep (:func:`.ch15_when.findings`)."""
    return ch15_when.findings(scale)["verdicts"]
