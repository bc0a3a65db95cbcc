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
from .cache import cached_fit, cached_json, data_key
from .search import fit_kwargs

__all__ = ["PAPER", "ORDER", "table2", "paper_sizes", "parse_size"]

#: Table 2's materials in the paper's order.
ORDER = ("chessboard_4x4", "chessboard_8x8", "marble_closeup", "veined_marble",
         "artificial_stone", "blue_wax", "jade", "yellow_wax")

#: The paper's Table 2 (NOTES.md section 2): W, H, k, measured, K = 5 size, CR, RMSE.
PAPER = {
    "chessboard_4x4": (277, 277, 39, "2.61 GB", "8.96 MB", 298, 0.0229),
    "chessboard_8x8": (222, 222, 39, "1.68 GB", "5.82 MB", 296, 0.0421),
    "marble_closeup": (128, 128, 39, "570 MB", "2.05 MB", 278, 0.0268),
    "veined_marble": (213, 211, 39, "1.53 GB", "5.32 MB", 295, 0.0568),
    "artificial_stone": (108, 108, 35, "327 MB", "1.48 MB", 222, 0.0340),
    "blue_wax": (88, 232, 35, "572 MB", "2.48 MB", 231, 0.0192),
    "jade": (260, 260, 35, "1.85 GB", "7.88 MB", 240, 0.0398),
    "yellow_wax": (110, 110, 39, "421 MB", "1.56 MB", 270, 0.0225),
}


def parse_size(s: str) -> float:
    """'2.61 GB' -> bytes (binary units, as the paper)."""
    v, u = s.split()
    return float(v) * 2 ** {"KB": 10, "MB": 20, "GB": 30}[u]


def _same_printed(ours_bytes: float, paper: str) -> bool:
    """Whether our size, printed with the paper's digits, is within one unit of its last digit."""
    v, u = paper.split()
    digits = len(v.split(".")[1]) if "." in v else 0
    ours = ours_bytes / 2 ** {"KB": 10, "MB": 20, "GB": 30}[u]
    # within one unit of the last printed digit (the paper's rounding is not always ours)
    return abs(round(ours, digits) - float(v)) <= 10 ** -digits + 1e-9


def paper_sizes(name: str, K: int = 5) -> dict:
    """Sizes and CR from the formulas at the paper's geometry, with the paper's values."""
    W, H, k, meas_p, fact_p, cr_p, rmse_p = PAPER[name]
    meas, fact = measured_bytes(W, H, k), gensss_bytes(W, H, k, K)
    return {"width": W, "height": H, "kernel": k, "measured_bytes": meas,
            "factored_bytes": fact, "measured": format_size(meas), "factored": format_size(fact),
            "cr_inv": meas / fact, "paper_measured": meas_p, "paper_factored": fact_p,
            "paper_cr_inv": cr_p, "paper_rmse": rmse_p,
            "measured_matches": _same_printed(meas, meas_p),
            "factored_matches": _same_printed(fact, fact_p),
            # the paper's CR looks computed from its rounded sizes: allow one unit
            "cr_matches": abs(meas / fact - cr_p) <= 1.0}


def _row(name: str, sc: str, rng: int) -> dict:
    from ..metrics import model_rmse, psnr  # noqa: F401 - psnr waits for the renderer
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
    and fit seconds. PSNR and render time are None until the renderer exists.
    """
    sc = _scale.current(scale)
    names = list(materials) if materials is not None else list(ORDER)
    rows = []
    for n in names:
        ours = _row(n, sc, rng)
        ours.update(psnr=None, render_minutes=None)
        rows.append({"material": n, "paper": paper_sizes(n, K=ours["K"]), "ours": ours})
    return {"scale": sc, "rows": rows,
            "rmse_note": "ours: data space, all 3*N*D entries of R'; paper: the RMSE column "
                         "of Table 2, reported with PSNR of rendered dragon images"}
