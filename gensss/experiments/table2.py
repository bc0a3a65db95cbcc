"""Chapter "Table 2": sizes, compression ratios and RMSE of GenSSS (K = 5, ID 14).

Sizes and CR come twice: from the storage formulas at the paper's resolutions and kernels
(so those columns match the paper whatever the book's scale), and from the models fitted
at the book's scale. The RMSE is ours in data space; the paper's RMSE column sits beside
PSNR on rendered images of the dragon scene, so its units differ (see the chapter).
"""

from __future__ import annotations

import numpy as np

from .. import scale as _scale
from ..storage import format_size, gensss_bytes, measured_bytes
from . import paper
from .cache import cached_fit, cached_json, data_key
from .paper import parse_size
from .search import fit_kwargs

__all__ = ["ORDER", "table2", "paper_sizes", "parse_size"]

#: Table 2's materials in the paper's order.
ORDER = paper.ALL


def _same_printed(ours_bytes: float, printed: str) -> bool:
    """Whether our size, printed with the paper's digits, is within one unit of its last
    digit (the paper's rounding is not always ours)."""
    v, u = printed.split()
    digits = len(v.split(".")[1]) if "." in v else 0
    ours = ours_bytes / 2 ** {"KB": 10, "MB": 20, "GB": 30}[u]
    return abs(round(ours, digits) - float(v)) <= 10 ** -digits + 1e-9


def paper_sizes(name: str, K: int = 5) -> dict:
    """Sizes and CR from the formulas at the paper's geometry, with the paper's values
    (:data:`gensss.experiments.paper.TABLE2`)."""
    t = paper.TABLE2[name]
    W, H, k = paper.GEOMETRY[name]
    meas, fact = measured_bytes(W, H, k), gensss_bytes(W, H, k, K)
    cr_p = paper.cr_inverse(t["cr"])
    return {"width": W, "height": H, "kernel": k, "measured_bytes": meas,
            "factored_bytes": fact, "measured": format_size(meas), "factored": format_size(fact),
            "cr_inv": meas / fact, "paper_measured": t["measured"],
            "paper_factored": t["factored"], "paper_cr_inv": cr_p, "paper_rmse": t["rmse"],
            "measured_matches": _same_printed(meas, t["measured"]),
            "factored_matches": _same_printed(fact, t["factored"]),
            # the paper's CR looks computed from its rounded sizes: allow one unit
            "cr_matches": abs(meas / fact - cr_p) <= 1.0}


def _row(name: str, sc: str, rng: int) -> dict:
    from ..metrics import model_rmse
    from ..synth import load_material

    data = load_material(name, sc, progress=False)
    kw = fit_kwargs(sc, 14, None, rng)

    def compute():
        m = cached_fit(data, scale=sc, **kw)
        return {"width": data.width, "height": data.height, "kernel": data.kernel,
                "K": m.K, "measured_bytes": measured_bytes(data.width, data.height, data.kernel),
                "factored_bytes": m.storage_bytes(), "rmse": model_rmse(m, data),
                "rmse_per_channel": np.asarray(model_rmse(m, data, per_channel=True)),
                "fit_seconds": m.fit_seconds, "search_seconds": m.search_seconds,
                "genes": m.genes, "reading": m.transform.reading}

    r = cached_json({"kind": "table2-row", "data": data_key(data), "fit": kw}, compute,
                    name=f"{name}-table2", scale=sc)
    r["cr_inv"] = r["measured_bytes"] / r["factored_bytes"]
    return r


def table2(scale: str | None = None, materials=None, rng: int = 0) -> dict:
    """Table 2 at the book's scale, with the paper-scale sizes and the paper's values.

    Returns ``{"scale", "rows": [{"material", "paper": paper_sizes(...), "ours": {...}}],
    "rmse_note"}``; ``ours`` has our geometry, K, sizes, ``cr_inv``, data-space ``rmse``
    and fit seconds. Table 2's image columns (image RMSE, PSNR, render time) come from
    renders: :func:`gensss.experiments.renders.table2_images`.
    """
    sc = _scale.current(scale)
    names = list(materials) if materials is not None else list(ORDER)
    rows = []
    for n in names:
        ours = _row(n, sc, rng)
        rows.append({"material": n, "paper": paper_sizes(n, K=ours["K"]), "ours": ours})
    return {"scale": sc, "rows": rows,
            "rmse_note": "ours: data space, all 3*N*D entries of R'; paper: the RMSE column "
                         "of Table 2, reported with PSNR of rendered dragon images"}
