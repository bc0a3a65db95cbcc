"""Homogeneous conversion (paper Sect. 6, Eq. 4): one average profile g(d) per channel.

Examples
--------
>>> import numpy as np, gensss as gs
>>> from gensss.baselines.homogeneous import fit_homogeneous, homogeneous_report
>>> v = np.random.default_rng(0).random((3, 4 * 4, 3 * 3))
>>> data = gs.ScatteringData(v, width=4, height=4, kernel=3)
>>> m = fit_homogeneous(data)
>>> m.storage_bytes() == gs.storage.homogeneous_bytes(3)
True
>>> homogeneous_report(data, m)["rmse_rank1"] < 1e-15
True
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from ..data import ScatteringData, exit_inside
from ..model import BaseRepresentation, check_rows
from ..storage import homogeneous_bytes
from ._common import check_data, truncated_svd, values64

__all__ = ["homogeneous_profile", "fit_homogeneous", "homogeneous_report", "HomogeneousModel"]


def homogeneous_profile(data: ScatteringData, *, include_outside: bool = False) -> np.ndarray:
    """g_c(d), the average response over the incident texels, shape (3, D).

    Parameters
    ----------
    data : ScatteringData
    include_outside : bool
        False (default): average, for each offset d, over the N_d incident texels whose exit
        texel x_i + d lies in the sample (the zeros of the others are not measurements;
        including them biases g low by about (1 − |dx|/W)(1 − |dy|/H)). True: the literal
        Eq. 4 average over all N rows, zeros included.

    Notes
    -----
    :math:`g_c(d) = \\frac{1}{N_d} \\sum_{x_i} R'_c(x_i, d)`, a radial average in the sense
    of Eq. 4: the same response for every incident point (a homogeneous material).
    """
    data = check_data(data, "homogeneous_profile")
    n, D = data.n_texels, data.n_offsets
    # Summed in float64 over row blocks: no float64 copy of the whole (memory-mapped) data.
    tot = np.zeros((3, D))
    step = max(1, (1 << 22) // D)
    for s in range(0, n, step):
        tot += np.asarray(data.values[:, s:s + step], dtype=np.float64).sum(axis=1)
    if include_outside:
        return tot / n
    # N_d, the incident texels whose exit texel x_i + d lies in the sample, is a product of
    # the column and row counts: (W − |dx|)(H − |dy|), >= 1 inside the kernel when clipped.
    d = data.offsets
    cnt = (np.clip(data.width - np.abs(d[:, 1]), 0, None)
           * np.clip(data.height - np.abs(d[:, 0]), 0, None))
    return np.divide(tot, cnt, out=np.zeros((3, D)), where=cnt > 0)


class HomogeneousModel(BaseRepresentation):
    """Homogeneous material: every incident texel has the response g(d); 3·k² doubles.

    ``reconstruct`` returns g for every row, as for an unbounded slab of the average
    material (it does not cut the response at the sample's edge).
    """

    kind = "homogeneous"
    format_version = 1

    def __init__(self, g: np.ndarray, *, width: int, height: int, kernel: int, name: str = "",
                 fit_seconds: float = 0.0, include_outside: bool = False) -> None:
        self.g = np.asarray(g, dtype=np.float64)
        self.width, self.height, self.kernel = int(width), int(height), int(kernel)
        if self.g.shape != (3, self.n_offsets):
            raise ValueError(f"HomogeneousModel: g must have shape (3, {self.n_offsets}), got "
                             f"{self.g.shape}")
        self.include_outside = bool(include_outside)
        self.name, self.fit_seconds = name, float(fit_seconds)

    def reconstruct(self, rows: Any = None) -> np.ndarray:
        r = check_rows(rows, self.n_texels)
        return np.broadcast_to(self.g[:, None, :], (3, len(r), self.n_offsets)).copy()

    def storage_bytes(self) -> int:
        return homogeneous_bytes(self.kernel)

    def _arrays(self) -> dict[str, np.ndarray]:
        return {"g": self.g}

    def _params(self) -> dict:
        return {"include_outside": self.include_outside}

    @classmethod
    def _from_file(cls, header: dict, arrays: dict[str, np.ndarray]) -> HomogeneousModel:
        return cls(arrays["g"], width=header["width"], height=header["height"],
                   kernel=header["kernel"],
                   include_outside=header["params"].get("include_outside", False))


def fit_homogeneous(data: ScatteringData, *, include_outside: bool = False) -> HomogeneousModel:
    """Fit the homogeneous conversion (Eq. 4); records ``fit_seconds``."""
    t0 = time.perf_counter()
    g = homogeneous_profile(data, include_outside=include_outside)
    return HomogeneousModel(g, width=data.width, height=data.height, kernel=data.kernel,
                            name=data.name, fit_seconds=time.perf_counter() - t0,
                            include_outside=include_outside)._of(data)


def homogeneous_report(data: ScatteringData, model: HomogeneousModel | None = None, *,
                       device: Any = None) -> dict:
    """The two errors Sect. 6 and Fig. 16 are about.

    Returns
    -------
    dict with
        ``rmse_rank1``: RMSE between the homogeneous matrix G'(x_i, d) = g(d) (N x D per
        channel) and its rank-1 SVD f_1 h_1 (the paper's "RMSE = 0": G' has rank 1, so this
        is round-off);
        ``h1_vs_g``: max |h_1 f̄_1 − g| / max g, the paper's "h_1(d) mostly equals g(d)"
        (f_1 is constant; f̄_1 its mean);
        ``rmse_vs_data``: RMSE of G' against the heterogeneous data over all 3·N·D entries
        (including those whose x_o leaves the sample, where the data are 0);
        ``rmse_vs_data_inside``: the same over the entries with x_o inside the sample;
        ``relative_rmse_vs_data``: ``rmse_vs_data`` over the RMS of the data.
    """
    data = check_data(data, "homogeneous_report")
    if model is None:
        model = fit_homogeneous(data)
    v = values64(data)
    n = data.n_texels
    sq1 = 0.0
    h1err = 0.0
    gmax = float(np.abs(model.g).max()) or 1.0
    for c in range(3):
        G = np.broadcast_to(model.g[c], (n, data.n_offsets))
        F, Hm = truncated_svd(np.ascontiguousarray(G), 1, device=device)
        sq1 += float(((F.T @ Hm - G) ** 2).sum())
        h1err = max(h1err, float(np.abs(Hm[0] * F[0].mean() - model.g[c]).max()) / gmax)
    rec = model.reconstruct()
    ok = exit_inside(data.width, data.height, data.kernel)
    err2 = (rec - v) ** 2
    rms = float(np.sqrt((v ** 2).mean())) or 1.0
    rmse = float(np.sqrt(err2.mean()))
    return {"rmse_rank1": float(np.sqrt(sq1 / v.size)), "h1_vs_g": h1err,
            "rmse_vs_data": rmse,
            "rmse_vs_data_inside": float(np.sqrt(err2[:, ok].mean())),
            "relative_rmse_vs_data": rmse / rms}
