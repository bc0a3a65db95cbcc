"""The representations GenSSS is compared with, each behind the common Representation protocol.

- :mod:`~gensss.baselines.svd`: plain SVD, K terms per channel, no transformation (Fig. 4).
- :mod:`~gensss.baselines.tucker`: Tucker factorization of the intensity + per-texel colour
  polynomials (Kurt et al. 2013; Fig. 7).
- :mod:`~gensss.baselines.nmf`: k-means homogeneous part × NMF remainder (Peers et al. 2006;
  Figs 8, 14, 15).
- :mod:`~gensss.baselines.subedit`: product of two radial log-profiles (Song et al. 2009;
  Figs 11-13, Table 3).
- :mod:`~gensss.baselines.blend`: a log-linear blend of a few base radial profiles per texel
  (Yatagawa et al. 2020; reconstructed from the abstract).
- :mod:`~gensss.baselines.homogeneous`: the homogeneous conversion of Sect. 6 (Eq. 4; Fig. 16).
- :mod:`~gensss.baselines.budget`: parameters at equal storage (within 5 %), and among
  those, the setting with the lowest RMSE (:func:`best_at_budget`).

Every ``fit_*`` records ``fit_seconds``: the fit's own work, its libraries imported before
the clock starts (a first import of scikit-learn's k-means cost 1.9 s here, tensorly 0.6 s;
GenSSS's torch is imported with the package), and plain SVD at the precision GenSSS's own
rounds use (float32 data in float32).

Examples
--------
>>> import numpy as np, gensss as gs
>>> from gensss import baselines
>>> v = np.random.default_rng(0).random((3, 4 * 3, 3 * 3))
>>> data = gs.ScatteringData(v, width=4, height=3, kernel=3)
>>> baselines.fit("svd", data, K=2).kind
'svd'
"""

from __future__ import annotations

from typing import Any, Callable

from ..data import ScatteringData
from ..model import BaseRepresentation
from .blend import BlendModel, blend_bytes, blend_fit, fit_blend
from .budget import Match, best_at_budget, candidates, match_storage, storage_of
from .homogeneous import HomogeneousModel, fit_homogeneous, homogeneous_profile, homogeneous_report
from .nmf import NMFModel, fit_nmf, nmf_bytes, nmf_fit
from .subedit import SubEditModel, fit_subedit, subedit_bytes, subedit_fit, subedit_knots
from .svd import SVDModel, fit_svd, svd_bytes, svd_terms
from .tucker import TuckerModel, fit_tucker, tucker_bytes, tucker_fit

__all__ = ["fit", "METHODS", "match_storage", "storage_of", "Match", "candidates",
           "best_at_budget",
           "SVDModel", "TuckerModel", "NMFModel", "SubEditModel", "HomogeneousModel",
           "BlendModel", "fit_blend", "blend_fit", "blend_bytes",
           "fit_svd", "fit_tucker", "fit_nmf", "fit_subedit", "fit_homogeneous",
           "svd_terms", "tucker_fit", "nmf_fit", "subedit_fit", "homogeneous_profile",
           "homogeneous_report", "svd_bytes", "tucker_bytes", "nmf_bytes", "subedit_bytes",
           "subedit_knots"]

#: method name -> fit function (``fit_<method>(data, **params)``).
METHODS: dict[str, Callable[..., BaseRepresentation]] = {
    "svd": fit_svd, "tucker": fit_tucker, "nmf": fit_nmf, "subedit": fit_subedit,
    "homogeneous": fit_homogeneous, "blend": fit_blend,
}


def fit(method: str, data: ScatteringData, **params: Any) -> BaseRepresentation:
    """Fit baseline ``method`` to ``data``; ``params`` go to its ``fit_<method>``.

    Parameters
    ----------
    method : {'svd', 'tucker', 'nmf', 'subedit', 'homogeneous', 'blend'}
    data : ScatteringData
    **params
        E.g. ``K`` (svd), ``rank``/``degree`` (tucker), ``rank``/``n_clusters``/``rng``/
        ``tol``/``device`` (nmf), ``n_samples`` (subedit, one int or three),
        ``n_bases``/``subset``/``rng`` (blend);
        :func:`match_storage` returns them for a budget.
    """
    if method not in METHODS:
        raise ValueError(f"fit: unknown method {method!r}; known: {', '.join(METHODS)}")
    return METHODS[method](data, **params)
