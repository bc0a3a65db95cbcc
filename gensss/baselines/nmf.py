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
from ._common import check_data, check_float, check_int, seed_from

__all__ = ["nmf_fit", "fit_nmf", "nmf_bytes", "clustered_hals", "NMFModel"]


def nmf_bytes(width: int, height: int, kernel: int, rank: int, n_clusters: int) -> int:
    """Storage: cluster profiles C·3·k² + one label per texel N + NMF factors 3·r·(N + k²).

    The per-texel, per-channel albedo that scales the cluster profile is folded into the
    spatial NMF factor, so it costs nothing extra; the label is counted as a double like
    every stored scalar.
    """
    n, d = int(width) * int(height), int(kernel) ** 2
    return (int(n_clusters) * 3 * d + n + 3 * int(rank) * (n + d)) * 8


def clustered_hals(Y: Any, P: Any, labels: Any, W0: Any, H0: Any, xx: Any, *,
                   tol: float = 1e-5, max_iter: int = 1000, inner: int = 1,
                   device: Any = None
                   ) -> tuple[np.ndarray, np.ndarray, int, bool, float, list[float]]:
    r"""HALS for ``X ≈ M ⊙ (W @ H)`` where the weight M is constant over each cluster of rows.

    Batched over a leading channel axis; torch on ``device``; float64.

    Parameters
    ----------
    Y : ndarray or tensor of shape (B, N, D)
        M ⊙ X, the data times its weight (the weight enters the fit only through Y and P).
    P : ndarray of shape (B, C, D), non-negative
        The weights: M[b, x, d] = P[b, labels[x], d].
    labels : ndarray of shape (N,), int in [0, C)
    W0, H0 : ndarray of shapes (B, N, r), (B, r, D), non-negative
        Starting point.
    xx : ndarray of shape (B,)
        ||X_b||², so that the objective can be reported without X.
    tol : float
        Stop when a sweep lowers the objective by at most ``tol`` times its value
        (relative decrease); 0 runs all ``max_iter`` sweeps.
    max_iter : int
        Most sweeps (one sweep updates every column of W, then every row of H).
    inner : int
        Most coordinate-descent passes over W (and over H) per product with the data; they
        stop early once a pass moves the factor by at most 1/10 of the first pass.
        Default 1 (plain HALS): on blue wax at standard scale (44 x 116 texels, k = 19,
        r = 4) ``inner=10`` stopped at ``tol=1e-5`` after 109 sweeps (10 s) at an RMSE
        0.9 % above plain HALS's 782 sweeps (31 s); at ``tol=1e-6`` the two agree to 0.1 %
        and plain HALS was faster (64 s against 78 s): the matrix products are cheap at
        that size and the extra passes are not.
    device : torch device, optional
        Where to compute ('cpu' default, 'cuda', ...); results come back as NumPy.

    Returns
    -------
    W, H : ndarray of shapes (B, N, r), (B, r, D)
    n_iter : int
        Sweeps run.
    converged : bool
        True when the relative decrease fell to ``tol`` before ``max_iter`` sweeps; False
        when the sweeps ran out first (never True with ``tol = 0``).
    loss : float
        Σ_b ||X_b − M_b ⊙ W_b H_b||² / Σ_b ||X_b||² after the last sweep.
    history : list of float
        The same relative loss after each sweep (non-increasing up to round-off).

    Notes
    -----
    HALS (hierarchical alternating least squares) is exact block coordinate descent: each
    column w_j of W (then each row h_j of H) is replaced by the non-negative minimizer of
    the objective with everything else fixed, so the objective never increases. With a
    general weight this needs a pass over the whole N x D array per column; with a weight
    that depends on the row only through its cluster, M(x, d) = P_{l(x)}(d), the quadratic
    terms reduce to small Gram tensors,

    .. math:: G_{c,lj} = \sum_d P_c(d)^2 h_l(d) h_j(d), \qquad
              Q_{d,lj} = \sum_c P_c(d)^2 \sum_{x \in c} w_l(x) w_j(x),

    and the updates are

    .. math:: w_j(x) \leftarrow \Big[\frac{(Y H^T)_{xj} - \sum_{l \ne j} w_l(x)
              G_{l(x),lj}}{G_{l(x),jj}}\Big]_+ ,\qquad
              h_j(d) \leftarrow \Big[\frac{(Y^T W)_{dj} - \sum_{l \ne j} h_l(d) Q_{d,lj}}
              {Q_{d,jj}}\Big]_+

    (0 where the denominator is 0). So a sweep reads the data twice, in the two products
    Y Hᵀ and Yᵀ W, like unweighted HALS, and keeps no N x D temporary. The objective is
    evaluated from the same products, ||X||² − 2⟨Yᵀ W, Hᵀ⟩ + Σ_d Σ_lj Q_{d,lj} h_l(d)
    h_j(d), at no extra pass. With C = 1 and P = 1 this is plain NMF (Frobenius loss).
    """
    import torch

    from ..runtime import as_tensor, tbmm

    tol = check_float("tol", tol, "clustered_hals", strict=False)
    max_iter = check_int("max_iter", max_iter, "clustered_hals")
    inner = check_int("inner", inner, "clustered_hals")
    dev = torch.device(device) if device is not None else torch.device("cpu")
    f64 = torch.float64
    Yt = as_tensor(Y, dev, f64)
    B, N, D = Yt.shape
    Pt = as_tensor(P, dev, f64)
    P2 = Pt * Pt                                                        # (B, C, D)
    C = P2.shape[1]
    lab = torch.as_tensor(np.asarray(labels, dtype=np.int64), device=dev)
    W = as_tensor(np.array(W0, dtype=np.float64), dev, f64).clone()
    H = as_tensor(np.array(H0, dtype=np.float64), dev, f64).clone()
    r = W.shape[2]
    members = [torch.nonzero(lab == c).flatten() for c in range(C)]
    xx_t = float(np.sum(xx))
    ref = xx_t if xx_t > 0 else 1.0
    eps = torch.finfo(f64).tiny

    def _cd(A: torch.Tensor, X: torch.Tensor, G: Any) -> None:
        # Coordinate descent on X (B, M, r) with per-row Gram G(j) (B, M, r) (a callable,
        # so memory stays at B·M·r), repeated while a pass still moves X by more than
        # 1/10 of the first: the product A with the data is the expensive part, reusing
        # it is Gillis & Glineur's accelerated HALS (same fixed points, fewer sweeps).
        gs_ = [G(j) for j in range(r)]
        first = None
        for _ in range(inner):
            old = X.clone()
            for j in range(r):
                gj = gs_[j]                                               # (B, M, r)
                num = A[..., j] - (X * gj).sum(-1) + X[..., j] * gj[..., j]
                den = gj[..., j]
                X[..., j] = torch.where(den > eps, num / torch.clamp(den, min=eps),
                                        torch.zeros_like(num)).clamp_(min=0.0)
            step = float(torch.linalg.vector_norm(X - old))
            first = step if first is None else first
            if step <= 0.1 * first:
                break

    history: list[float] = []
    loss = np.inf
    converged = False
    it = 0
    for it in range(1, max_iter + 1):  # noqa: B007 (returned)
        A = torch.bmm(Yt, H.transpose(1, 2))                             # (B, N, r)
        Gc = torch.einsum("bcd,bld,bjd->bclj", P2, H, H)                 # (B, C, r, r)
        _cd(A, W, lambda j, G=Gc: G[:, :, :, j][:, lab])
        Bm = tbmm(W, Yt).transpose(1, 2)                                 # (B, D, r)
        Gw = torch.stack([torch.einsum("bnl,bnj->blj", W[:, m], W[:, m]) for m in members],
                         dim=1)                                          # (B, C, r, r)
        Q = torch.einsum("bcd,bclj->bdlj", P2, Gw)                       # (B, D, r, r)
        Ht = H.transpose(1, 2).contiguous()                              # (B, D, r)
        _cd(Bm, Ht, lambda j, G=Q: G[:, :, :, j])
        H = Ht.transpose(1, 2).contiguous()
        sq = xx_t - 2.0 * float((Bm * Ht).sum()) + float(
            torch.einsum("bdlj,bdl,bdj->", Q, Ht, Ht))
        new = max(sq, 0.0) / ref
        history.append(new)
        done = loss - new <= tol * max(new, 1e-300)
        loss = new
        if done and tol > 0:
            converged = True
            break
    return (W.cpu().numpy(), H.cpu().numpy(), it, converged, float(loss), history)


def _row_blocks(n: int, d: int, target: int = 1 << 22):
    step = max(1, target // max(1, d))
    for s in range(0, n, step):
        yield s, min(n, s + step)


def nmf_fit(data: ScatteringData, rank: int = 5, n_clusters: int = 8, *,
            loss: str = "data", tol: float = 1e-5, max_iter: int = 3000, n_init: int = 4,
            rng: Any = 0, device: Any = None, n_iter_max: int | None = None
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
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
    tol : float
        Relative tolerance of the NMF: it stops when a sweep lowers the objective by at most
        ``tol`` times its value (see :func:`clustered_hals`); ``info['converged']`` says
        whether that happened within ``max_iter`` sweeps. Default 1e-5: on blue wax at
        standard scale (44 x 116 texels, k = 19, r = 4, C = 8, one k-means start) the RMSE
        was 1.2567e-4, 1.2303e-4, 1.2221e-4 and 1.2191e-4 at tol = 1e-3, 1e-4, 1e-5 and
        1e-6 (73, 170, 782 and 2293 sweeps; 5, 10, 31 and 64 s on one loaded core), so
        1e-5 is within 0.25 % of the tighter fit at half its cost; the old 40-sweep cap
        gave 1.3040e-4 (+7 %).
    max_iter : int
        Most NMF sweeps.
    n_init : int
        k-means restarts.
    rng : None, int or numpy Generator
        Seeds k-means and the perturbation of the NMF starting point (default 0: the same
        value gives the same model on the CPU, as :func:`gensss.fit`; None: unseeded, and then
        two fits differ: measured 1.37e-3 to 1.48e-3 RMSE on one small sample, ±4 %, since
        k-means and the NMF's local optimum depend on the start).
    device : torch device, optional
        Where the NMF runs (k-means runs in scikit-learn on the CPU).
    n_iter_max : int, optional
        Old name of ``max_iter`` (give one, not both).

    Returns
    -------
    profiles : ndarray of shape (C, 3, D)
        Cluster profiles, each channel of unit sum (an albedo-1 homogeneous response).
    labels : ndarray of shape (N,), int
    W : ndarray of shape (3, N, r)
        Spatial NMF factor, the texel's albedo folded in.
    H : ndarray of shape (3, r, D)
    info : dict
        ``n_iter`` (NMF sweeps), ``converged``, ``tol``, ``max_iter``, ``nmf_relative_loss``
        (||R − P ⊙ WH||² / ||R||² for 'data'), k-means inertia, and any warnings the solvers
        raised (recorded rather than silenced).

    Notes
    -----
    With a_c(x_i) = Σ_d R'_c(x_i, d) the albedo and p_c(x_i, ·) = R'_c(x_i, ·) / a_c(x_i)
    the normalized profile (0 for a zero row), k-means (scikit-learn, ``n_init`` restarts,
    on the profiles in float32 to halve its memory) clusters the texels by their three
    normalized profiles concatenated; the cluster means P_l are the homogeneous profiles.
    The homogeneous approximation of texel x_i is a_c(x_i) P_{l(x_i),c}(d). Dividing the
    data by it leaves the heterogeneous remainder Q = R' / (a P), factored by NMF per
    channel: R'_c ≈ P_{l(x_i),c}(d) · (W_c H_c)(x_i, d), with a_c folded into W_c. With
    ``loss='data'`` the NMF minimizes the error of this product, i.e. it factors Q with
    weights (aP)²; entries where P = 0 have weight 0, which is the guard against dividing by
    zero (with ``loss='quotient'`` Q is set to 0 there).

    The NMF is HALS in torch, batched over the three channels (:func:`clustered_hals`):
    because the weight P depends on the texel only through its cluster, a sweep costs two
    products with the data and no N x D temporary, so the whole fit holds the data once (in
    float64) plus k-means' float32 copy. scikit-learn's NMF cannot be used for 'data': it
    has no weights; on plain NMF problems the two reach the same objective (tested). The
    starting point is the homogeneous approximation itself (W = a/r, H = 1), perturbed by
    ±10 % from ``rng`` to break the symmetry between terms. The original used a SMART-family
    NMF; any NMF of the same rank has the same storage. The data are divided by their
    maximum before the fit and the scale restored in W, so results scale with the data.
    """
    from sklearn.cluster import KMeans

    data = check_data(data, "nmf_fit")
    n, D = data.n_texels, data.n_offsets
    rank = check_int("rank", rank, "nmf_fit", hi=min(n, D),
                     hi_why=f" (an NMF of an N x D = {n} x {D} matrix has rank <= min(N, D))")
    n_clusters = check_int("n_clusters", n_clusters, "nmf_fit", hi=n,
                           hi_why=" (the number of texels N)")
    n_init = check_int("n_init", n_init, "nmf_fit")
    if n_iter_max is not None:
        if max_iter != 3000:
            raise ValueError("nmf_fit: give max_iter or its old name n_iter_max, not both")
        max_iter = n_iter_max
    tol = check_float("tol", tol, "nmf_fit", strict=False)
    max_iter = check_int("max_iter", max_iter, "nmf_fit")
    if loss not in ("data", "quotient"):
        raise ValueError(f"nmf_fit: loss must be 'data' or 'quotient', got {loss!r}")
    gen = np.random.default_rng(rng)
    # k-means' float32 profiles first, read from the data in row blocks, and freed before
    # the one float64 copy of the data is made: the two never coexist (at paper scale on
    # the largest sample they are 1.4 and 2.8 GB).
    scale = 0.0
    alb = np.empty((3, n))
    for s, e in _row_blocks(n, 3 * D):
        blk = np.asarray(data.values[:, s:e], dtype=np.float64)
        scale = max(scale, float(blk.max()))
        alb[:, s:e] = blk.sum(axis=2)
    if scale <= 0:
        scale = 1.0
    alb /= scale                                                      # (3, N)
    inv = np.divide(1.0, alb, out=np.zeros_like(alb), where=alb > 0)
    X = np.empty((n, 3 * D), dtype=np.float32)                        # k-means' profiles
    for s, e in _row_blocks(n, 3 * D):
        blk = np.asarray(data.values[:, s:e], dtype=np.float64) / scale
        X[s:e] = np.moveaxis(blk * inv[:, s:e, None], 0, 1).reshape(e - s, 3 * D)
    caught: list[str] = []
    with warnings.catch_warnings(record=True) as wlist:
        # Fewer distinct profiles than clusters (e.g. a homogeneous sample) makes k-means
        # warn (ConvergenceWarning) and return duplicate centres: a valid, if wasteful,
        # model. Record the warning in info instead of failing or hiding it.
        warnings.simplefilter("always")
        km = KMeans(n_clusters=n_clusters, n_init=n_init, random_state=seed_from(gen),
                    copy_x=False)
        labels = km.fit_predict(X).astype(np.int64)
    caught += [f"{w.category.__name__}: {w.message}" for w in wlist]
    del X
    v = np.array(data.values, dtype=np.float64, copy=True)            # reused in place
    v /= scale
    # Cluster means of the float64 profiles (not k-means' float32 copy), over row blocks.
    acc = np.zeros((n_clusters, 3 * D))
    for s, e in _row_blocks(n, 3 * D):
        Z = np.zeros((e - s, n_clusters))
        Z[np.arange(e - s), labels[s:e]] = 1.0
        pb = np.moveaxis(v[:, s:e] * inv[:, s:e, None], 0, 1).reshape(e - s, 3 * D)
        acc += Z.T @ pb
    cnt = np.bincount(labels, minlength=n_clusters).astype(np.float64)
    profiles = np.maximum(np.divide(acc, cnt[:, None], out=np.zeros_like(acc),
                                    where=cnt[:, None] > 0), 0.0).reshape(n_clusters, 3, D)
    P = np.ascontiguousarray(np.moveaxis(profiles, 1, 0))              # (3, C, D)
    if loss == "data":
        xx = np.einsum("cnd,cnd->c", v, v)
        for s, e in _row_blocks(n, 3 * D):                            # v <- M ⊙ X
            v[:, s:e] *= P[:, labels[s:e]]
        Pw, lab_w, w0 = P, labels, alb
    else:
        for s, e in _row_blocks(n, 3 * D):                            # v <- X / (a P)
            den = alb[:, s:e, None] * P[:, labels[s:e]]
            np.divide(v[:, s:e], den, out=v[:, s:e], where=den > 0)
            v[:, s:e][den <= 0] = 0.0
        xx = np.einsum("cnd,cnd->c", v, v)
        Pw, lab_w, w0 = np.ones((3, 1, D)), np.zeros(n, dtype=np.int64), np.ones_like(alb)
    # Start from the homogeneous approximation itself (W = a/r, H = 1), perturbed by ±10 %
    # so the terms differ. A zero row keeps W = 0 there, which is the right answer.
    W0 = w0[:, :, None] / rank * (1 + 0.1 * gen.uniform(-1, 1, (3, n, rank)))
    H0 = 1 + 0.1 * gen.uniform(-1, 1, (3, rank, D))
    W, H, n_it, conv, rel, _ = clustered_hals(v, Pw, lab_w, W0, H0, xx, tol=tol,
                                              max_iter=max_iter, device=device)
    del v
    if loss == "quotient":
        W = W * alb[:, :, None]
    W *= scale
    info = {"n_iter": int(n_it), "converged": bool(conv), "tol": tol, "max_iter": max_iter,
            "nmf_relative_loss": float(rel), "kmeans_inertia": float(km.inertia_),
            "warnings": caught, "loss": loss}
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
    def n_iter_(self) -> int | None:
        """NMF sweeps the fit ran (None for a model saved before they were recorded)."""
        v = self.info.get("n_iter", self.info.get("nmf_iterations"))
        return None if v is None else int(v)

    @property
    def converged_(self) -> bool | None:
        """Whether the NMF reached its relative tolerance within its sweeps (None: unknown)."""
        v = self.info.get("converged")
        return None if v is None else bool(v)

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
    import sklearn.cluster  # noqa: F401  (imported before the clock: see gensss.baselines)
    t0 = time.perf_counter()
    profiles, labels, W, H, info = nmf_fit(data, rank, n_clusters, **kw)
    return NMFModel(profiles, labels, W, H, width=data.width, height=data.height,
                    kernel=data.kernel, name=data.name, fit_seconds=time.perf_counter() - t0,
                    info=info)._of(data)
