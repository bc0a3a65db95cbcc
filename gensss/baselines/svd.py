"""Plain SVD: K rank-1 terms per colour channel, no transformation (the paper's Fig. 4 baseline).

Examples
--------
>>> import numpy as np, gensss as gs
>>> from gensss.baselines.svd import fit_svd
>>> v = np.random.default_rng(0).random((3, 4 * 3, 3 * 3))
>>> m = fit_svd(gs.ScatteringData(v, width=4, height=3, kernel=3), K=2)
>>> m.reconstruct().shape, m.storage_bytes() == 2 * 3 * (12 + 9) * 8
((3, 12, 9), True)
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from ..data import ScatteringData
from ..model import BaseRepresentation, check_rows
from ._common import check_data, check_int, truncated_svd, values64

__all__ = ["svd_terms", "fit_svd", "svd_bytes", "SVDModel"]


def svd_bytes(width: int, height: int, kernel: int, K: int) -> int:
    """Storage of a plain-SVD model: K * 3 * (W*H + k^2) doubles (no transformation)."""
    return int(K) * 3 * (int(width) * int(height) + int(kernel) ** 2) * 8


def _check_K(K: Any, n: int, d: int, who: str) -> int:
    return check_int("K", K, who, hi=min(n, d),
                     hi_why=f" (the rank of an N x D = {n} x {d} matrix is at most min(N, D))")


def svd_terms(data: ScatteringData, K: int, *, device: Any = None
              ) -> tuple[np.ndarray, np.ndarray]:
    """K rank-1 SVD terms of every colour channel of R'(x_i, d).

    Parameters
    ----------
    data : ScatteringData
        Values of shape (3, N, D).
    K : int
        Number of terms, 1 <= K <= min(N, D).
    device : torch device, optional
        Passed to ``gensss.factor.rank1_terms``.

    Returns
    -------
    F : ndarray of shape (3, K, N)
        Spatial terms f_j(x_i).
    H : ndarray of shape (3, K, D)
        Profile terms h_j(d) = s_j v_j(d) (the singular value folded in).

    Notes
    -----
    R'_c ≈ Σ_{j<K} f_{c,j}(x_i) h_{c,j}(d), the rank-K truncated SVD of each channel: the
    best rank-K approximation in the Frobenius norm (Eckart–Young). K rounds of rank-1 SVD
    on the residual give the same factors in exact arithmetic. Entries may be negative.
    """
    data = check_data(data, "svd_terms")
    K = _check_K(K, data.n_texels, data.n_offsets, "svd_terms")
    # float32 data in float32, as GenSSS's own rounds (same precision and tolerance, so the
    # two fit times compare: in float64 at tol 1e-12, SVD took 2.2x as long for the same
    # RMSE to 7 digits, jade's G channel at K = 15)
    v = values64(data, keep_float32=True)
    F = np.empty((3, K, data.n_texels))
    H = np.empty((3, K, data.n_offsets))
    for c in range(3):
        F[c], H[c] = truncated_svd(v[c], K, device=device)
    return F, H


class SVDModel(BaseRepresentation):
    """Plain rank-K SVD per channel; see :func:`svd_terms`.

    Parameters
    ----------
    F : ndarray of shape (3, K, N)
    H : ndarray of shape (3, K, D)
    width, height, kernel : int
    """

    kind = "svd"
    format_version = 1

    def __init__(self, F: np.ndarray, H: np.ndarray, *, width: int, height: int, kernel: int,
                 name: str = "", fit_seconds: float = 0.0) -> None:
        F = np.asarray(F, dtype=np.float64)
        H = np.asarray(H, dtype=np.float64)
        n, d = int(width) * int(height), int(kernel) ** 2
        if F.ndim != 3 or F.shape[0] != 3 or F.shape[2] != n:
            raise ValueError(f"SVDModel: F must have shape (3, K, {n}), got {F.shape}")
        if H.shape != (3, F.shape[1], d):
            raise ValueError(f"SVDModel: H must have shape (3, {F.shape[1]}, {d}), got {H.shape}")
        self.F, self.H = F, H
        self.width, self.height, self.kernel = int(width), int(height), int(kernel)
        self.name, self.fit_seconds = name, float(fit_seconds)

    @property
    def K(self) -> int:
        return self.F.shape[1]

    def reconstruct(self, rows: Any = None) -> np.ndarray:
        """(3, n_rows, D); may hold small negative values (plain SVD is unconstrained)."""
        r = check_rows(rows, self.n_texels)
        return np.einsum("ckn,ckd->cnd", self.F[:, :, r], self.H)

    def storage_bytes(self) -> int:
        return svd_bytes(self.width, self.height, self.kernel, self.K)

    def _arrays(self) -> dict[str, np.ndarray]:
        return {"F": self.F, "H": self.H}

    def _params(self) -> dict:
        return {"K": self.K}

    @classmethod
    def _from_file(cls, header: dict, arrays: dict[str, np.ndarray]) -> SVDModel:
        return cls(arrays["F"], arrays["H"], width=header["width"], height=header["height"],
                   kernel=header["kernel"])


def fit_svd(data: ScatteringData, K: int = 5, *, device: Any = None) -> SVDModel:
    """Fit a plain-SVD model with K terms per channel; records ``fit_seconds``."""
    t0 = time.perf_counter()
    F, H = svd_terms(data, K, device=device)
    return SVDModel(F, H, width=data.width, height=data.height, kernel=data.kernel,
                    name=data.name, fit_seconds=time.perf_counter() - t0)._of(data)
