"""Peers et al. (2006): k-means homogeneous part times an NMF of the heterogeneous remainder.

Examples
--------
>>> import numpy as np, gensss as gs
>>> from gensss.baselines.nmf import fit_nmf
>>> v = np.random.default_rng(0).random((3, 5 * 4, 3 * 3))
>>> m = fit_nmf(gs.ScatteringData(v, width=5, height=4, kernel=3), rank=2, n_clusters=2, rng=0)
>>> bool(m.reconstruct().min() >= 0)
True
"""

from __future__ import annotations

import time
import warnings
from typing import Any

import numpy as np

from ..data import ScatteringData
from ..model import BaseRepresentation, check_rows
from ._common import check_data, check_float, check_int, seed_from, values64

__all__ = ["nmf_fit", "fit_nmf", "nmf_bytes", "weighted_nmf", "NMFModel"]


def nmf_bytes(width: int, height: int, kernel: int, rank: int, n_clusters: int) -> int:
    """Storage: cluster profiles C·3·k² + one label per texel N + NMF factors 3·r·(N + k²).

    The per-texel, per-channel albedo that scales the cluster profile is folded into the
    spatial NMF factor, so it costs nothing extra; the label is counted as a double like
    every stored scalar.
    """
    n, d = int(width) * int(height), int(kernel) ** 2
    return (int(n_clusters) * 3 * d + n + 3 * int(rank) * (n + d)) * 8


def weighted_nmf(X: np.ndarray, M: np.ndarray, W0: np.ndarray, H0: np.ndarray, *,
                 n_iter_max: int = 200, tol: float = 1e-7) -> tuple[np.ndarray, np.ndarray,
                                                                    int, float]:
    r"""Weighted HALS NMF ``X ≈ M ⊙ (W @ H)``, batched over a leading channel axis.

    Parameters
    ----------
    X, M : ndarray of shape (B, N, D), non-negative
        Data and the fixed non-negative factor multiplying the product.
    W0, H0 : ndarray of shapes (B, N, r), (B, r, D), non-negative
        Starting point.
    n_iter_max, tol : int, float
        Sweeps, and the stop when a sweep lowers the relative loss by less than ``tol``
        (relative to the loss).

    Returns
    -------
    W, H, n_iter, loss
        ``loss`` is ||X − M ⊙ WH||² / ||X||².

    Notes
    -----
    Hierarchical ALS: for each term j in turn, with T = X − M ⊙ Σ_{l≠j} w_l h_lᵀ the exact
    minimizers of :math:`\|T - M \odot w_j h_j^T\|^2` under w_j, h_j >= 0 are

    .. math:: w_j = \Big[\frac{(M \odot T) h_j}{(M^2) (h_j^2)}\Big]_+ ,\qquad
              h_j = \Big[\frac{(M \odot T)^T w_j}{(M^2)^T (w_j^2)}\Big]_+

    (0 where the denominator is 0: a row or column with no weight carries nothing), so the
    loss never increases. HALS converges in far fewer sweeps than multiplicative updates.
    """
    W, H = W0.copy(), H0.copy()
    M2 = M * M
    ref = float((X * X).sum()) or 1.0
    E = X - M * (W @ H)
    loss = float((E * E).sum()) / ref
    it = 0
    for it in range(1, int(n_iter_max) + 1):  # noqa: B007 (it is returned)
        for j in range(W.shape[2]):
            T = E + M * (W[:, :, j, None] * H[:, None, j, :])
            MT = M * T
            hj = H[:, j, :]
            den = np.einsum("cnd,cd->cn", M2, hj * hj)
            wj = np.maximum(np.divide(np.einsum("cnd,cd->cn", MT, hj), den,
                                      out=np.zeros_like(den), where=den > 0), 0.0)
            den = np.einsum("cnd,cn->cd", M2, wj * wj)
            hj = np.maximum(np.divide(np.einsum("cnd,cn->cd", MT, wj), den,
                                      out=np.zeros_like(den), where=den > 0), 0.0)
            W[:, :, j], H[:, j, :] = wj, hj
            E = T - M * (wj[:, :, None] * hj[:, None, :])
        new = float((E * E).sum()) / ref
        done = loss - new <= tol * max(loss, 1e-300)
        loss = new
        if done:
            break
    return W, H, it, loss


def nmf_fit(data: ScatteringData, rank: int = 5, n_clusters: int = 8, *,
            loss: str = "data", n_iter_max: int = 200, tol: float = 1e-7, n_init: int = 4,
            rng: Any = None) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                          np.ndarray, dict]:
    """Peers et al.'s factored representation: homogeneous k-means part × NMF remainder.

    Parameters
    ----------
    data : ScatteringData
        Values of shape (3, N, D).
    rank : int
        NMF rank r per channel, 1 <= r <= min(N, D).
    n_clusters : int
        C, the number of homogeneous cluster profiles, 1 <= C <= N.
    loss : {'data', 'quotient'}
        'data' (default): minimize the error of the product in the units of the data,
        ||R − P ⊙ WH||; 'quotient': plain NMF of the quotient Q = R / P (Peers' division
        taken literally; errors in Q weigh the same at the peak and in the tail).
    n_iter_max, tol : int, float
        NMF sweeps and relative-decrease tolerance (see :func:`weighted_nmf`).
    n_init : int
        k-means restarts.
    rng : seed or Generator
        Seeds k-means and the perturbation of the NMF starting point.

    Returns
    -------
    profiles : ndarray of shape (C, 3, D)
        Cluster profiles, each channel of unit sum (an albedo-1 homogeneous response).
    labels : ndarray of shape (N,), int
    W : ndarray of shape (3, N, r)
        Spatial NMF factor, the texel's albedo folded in.
    H : ndarray of shape (3, r, D)
    info : dict
        NMF iterations, final relative loss, k-means inertia and any warnings the solvers
        raised (recorded rather than silenced).

    Notes
    -----
    With a_c(x_i) = Σ_d R'_c(x_i, d) the albedo and p_c(x_i, ·) = R'_c(x_i, ·) / a_c(x_i)
    the normalized profile (0 for a zero row), k-means (scikit-learn, ``n_init`` restarts)
    clusters the texels by their three normalized profiles concatenated; the cluster means
    P_l are the homogeneous profiles. The homogeneous approximation of texel x_i is
    a_c(x_i) P_{l(x_i),c}(d). Dividing the data by it leaves the heterogeneous remainder
    Q = R' / (a P), factored by NMF per channel: R'_c ≈ P_{l(x_i),c}(d) · (W_c H_c)(x_i, d),
    with a_c folded into W_c. With ``loss='data'`` the NMF minimizes the error of this
    product, i.e. it factors Q with weights (aP)²; entries where P = 0 have weight 0, which
    is the guard against dividing by zero (with ``loss='quotient'`` Q is set to 0 there).

    The NMF is a weighted HALS in NumPy (:func:`weighted_nmf`), batched over the channels,
    not scikit-learn's NMF: scikit-learn's has no weights, so it could only do
    ``loss='quotient'``. A batched torch multiplicative update (the obvious alternative)
    was tried and dropped: on a random exactly rank-2 case (12x10 texels, k = 7) it needed
    5000 iterations (18.5 s on the 2 shared CPU cores) to reach 1.9e-3 relative error,
    where HALS reached 2.5e-3 in 1000 sweeps (0.8 s); on a separable rank-2 case HALS
    reaches 1e-11. Small batched torch matmuls were also 4x (1 thread) to 500x (2 threads
    under load) slower than NumPy's here. The starting point is the homogeneous
    approximation itself (W = a/r, H = 1), perturbed by ±10 % from ``rng`` to break the
    symmetry between terms. The original used a SMART-family NMF; any NMF of the same rank
    has the same storage. The data are divided by their maximum before the fit and the
    scale restored in W, so results scale with the data.
    """
    from sklearn.cluster import KMeans

    data = check_data(data, "nmf_fit")
    n, D = data.n_texels, data.n_offsets
    rank = check_int("rank", rank, "nmf_fit", hi=min(n, D),
                     hi_why=f" (an NMF of an N x D = {n} x {D} matrix has rank <= min(N, D))")
    n_clusters = check_int("n_clusters", n_clusters, "nmf_fit", hi=n,
                           hi_why=" (the number of texels N)")
    n_init = check_int("n_init", n_init, "nmf_fit")
    tol = check_float("tol", tol, "nmf_fit", strict=False)
    if loss not in ("data", "quotient"):
        raise ValueError(f"nmf_fit: loss must be 'data' or 'quotient', got {loss!r}")
    gen = np.random.default_rng(rng)
    v = values64(data)
    scale = float(v.max())
    if scale <= 0:
        scale = 1.0
    v = v / scale
    alb = v.sum(axis=2)                                               # (3, N)
    prof = np.divide(v, alb[:, :, None], out=np.zeros_like(v), where=alb[:, :, None] > 0)
    X = np.ascontiguousarray(np.moveaxis(prof, 0, 1).reshape(n, 3 * D))
    caught: list[str] = []
    with warnings.catch_warnings(record=True) as wlist:
        # Fewer distinct profiles than clusters (e.g. a homogeneous sample) makes k-means
        # warn (ConvergenceWarning) and return duplicate centres: a valid, if wasteful,
        # model. Record the warning in info instead of failing or hiding it.
        warnings.simplefilter("always")
        km = KMeans(n_clusters=n_clusters, n_init=n_init, random_state=seed_from(gen))
        labels = km.fit_predict(X).astype(np.int64)
    caught += [f"{w.category.__name__}: {w.message}" for w in wlist]
    profiles = np.zeros((n_clusters, 3, D))
    for l in range(n_clusters):
        sel = labels == l
        if sel.any():
            profiles[l] = prof[:, sel].mean(axis=1)
    profiles = np.maximum(profiles, 0.0)

    P = np.moveaxis(profiles[labels], 1, 0)                           # (3, N, D)
    if loss == "data":
        Xt, Mt, w0 = v, P, alb
    else:
        Xt = np.divide(v, alb[:, :, None] * P, out=np.zeros_like(v),
                       where=alb[:, :, None] * P > 0)
        Mt, w0 = np.ones_like(v), np.ones_like(alb)
    # Start from the homogeneous approximation itself (W = a/r, H = 1), perturbed by ±10 %
    # so the terms differ. A zero row keeps W = 0 there, which is the right answer.
    W0 = w0[:, :, None] / rank * (1 + 0.1 * gen.uniform(-1, 1, (3, n, rank)))
    H0 = 1 + 0.1 * gen.uniform(-1, 1, (3, rank, D))
    W, H, n_it, rel = weighted_nmf(Xt, Mt, W0, H0, n_iter_max=n_iter_max, tol=tol)
    if loss == "quotient":
        W = W * alb[:, :, None]
    W *= scale
    info = {"nmf_iterations": int(n_it), "nmf_relative_loss": float(rel),
            "kmeans_inertia": float(km.inertia_), "warnings": caught, "loss": loss}
    return profiles, labels, W, H, info


class NMFModel(BaseRepresentation):
    """Peers et al.'s factored model; see :func:`nmf_fit`.

    ``reconstruct`` returns P_{l(x_i),c}(d) · (W_c H_c)(x_i, d), non-negative by
    construction.
    """

    kind = "nmf"
    format_version = 1

    def __init__(self, profiles: np.ndarray, labels: np.ndarray, W: np.ndarray, H: np.ndarray,
                 *, width: int, height: int, kernel: int, name: str = "",
                 fit_seconds: float = 0.0, info: dict | None = None) -> None:
        self.profiles = np.asarray(profiles, dtype=np.float64)
        self.labels = np.asarray(labels, dtype=np.int64)
        self.W = np.asarray(W, dtype=np.float64)
        self.H = np.asarray(H, dtype=np.float64)
        self.width, self.height, self.kernel = int(width), int(height), int(kernel)
        n, d = self.n_texels, self.n_offsets
        C, r = self.profiles.shape[0], self.W.shape[-1]
        if (self.profiles.shape != (C, 3, d) or self.labels.shape != (n,)
                or self.W.shape != (3, n, r) or self.H.shape != (3, r, d)):
            raise ValueError(f"NMFModel: shapes profiles {self.profiles.shape}, labels "
                             f"{self.labels.shape}, W {self.W.shape}, H {self.H.shape} do not "
                             f"fit N = {n}, D = {d}")
        if n and (self.labels.min() < 0 or self.labels.max() >= C):
            raise ValueError(f"NMFModel: labels must lie in [0, {C})")
        self.name, self.fit_seconds = name, float(fit_seconds)
        self.info = dict(info or {})

    @property
    def rank(self) -> int:
        return self.W.shape[-1]

    @property
    def n_clusters(self) -> int:
        return self.profiles.shape[0]

    def homogeneous(self, rows: Any = None) -> np.ndarray:
        """P_{l(x_i)}(d), the unit-albedo cluster profile of each row, (3, n_rows, D)."""
        r = check_rows(rows, self.n_texels)
        return np.moveaxis(self.profiles[self.labels[r]], 1, 0)

    def reconstruct(self, rows: Any = None) -> np.ndarray:
        r = check_rows(rows, self.n_texels)
        return self.homogeneous(r) * (self.W[:, r] @ self.H)

    def storage_bytes(self) -> int:
        return nmf_bytes(self.width, self.height, self.kernel, self.rank, self.n_clusters)

    def _arrays(self) -> dict[str, np.ndarray]:
        return {"profiles": self.profiles, "labels": self.labels, "W": self.W, "H": self.H}

    def _params(self) -> dict:
        return {"rank": self.rank, "n_clusters": self.n_clusters, "info": self.info}

    @classmethod
    def _from_file(cls, header: dict, arrays: dict[str, np.ndarray]) -> NMFModel:
        return cls(arrays["profiles"], arrays["labels"], arrays["W"], arrays["H"],
                   width=header["width"], height=header["height"], kernel=header["kernel"],
                   info=header["params"].get("info"))


def fit_nmf(data: ScatteringData, rank: int = 5, n_clusters: int = 8, **kw: Any) -> NMFModel:
    """Fit an :class:`NMFModel`; keywords go to :func:`nmf_fit`; records ``fit_seconds``."""
    t0 = time.perf_counter()
    profiles, labels, W, H, info = nmf_fit(data, rank, n_clusters, **kw)
    return NMFModel(profiles, labels, W, H, width=data.width, height=data.height,
                    kernel=data.kernel, name=data.name, fit_seconds=time.perf_counter() - t0,
                    info=info)
