"""Tucker factorization of the intensity plus per-texel colour polynomials (Kurt et al. 2013).

The paper compares against "Tucker (T = 20, PD = 7)" and "Tucker (T = 30, PD = 4)" at
nearly equal storage to SVD with K = 15 (Fig. 7). Read as T Tucker terms and polynomial
degree PD, the storage arithmetic only comes out "nearly equal" when the colour polynomial
is per texel (see Notes of :func:`tucker_fit`): 20 + 3·8 = 44 and 30 + 3·5 = 45 doubles per
texel against 3·15 = 45 for SVD.

Examples
--------
>>> import numpy as np, gensss as gs
>>> from gensss.baselines.tucker import fit_tucker
>>> v = np.random.default_rng(0).random((3, 5 * 4, 5 * 5))
>>> m = fit_tucker(gs.ScatteringData(v, width=5, height=4, kernel=5), rank=3, degree=2)
>>> m.reconstruct().shape
(3, 20, 25)
"""

from __future__ import annotations

import time
import warnings
from typing import Any

import numpy as np
from numpy.polynomial import legendre

from ..data import ScatteringData
from ..model import BaseRepresentation, check_rows
from ._common import check_data, check_float, check_int, seed_from

__all__ = ["tucker_fit", "fit_tucker", "tucker_bytes", "tucker_ranks", "TuckerModel"]

_CHUNK = 2048  # rows per block of the per-texel regressions (bounds memory at paper scale)


def tucker_ranks(n: int, kernel: int, rank: int) -> tuple[int, int, int]:
    """Multilinear ranks used for T terms on the N x k x k tensor: each mode clipped to its size."""
    return (min(rank, n), min(rank, kernel), min(rank, kernel))


def tucker_bytes(width: int, height: int, kernel: int, rank: int, degree: int) -> int:
    """Storage: core r0·r1·r2 + factors r0·N + (r1 + r2)·k + polynomials 3·(PD+1)·N, doubles."""
    n, k = int(width) * int(height), int(kernel)
    r0, r1, r2 = tucker_ranks(n, k, int(rank))
    return (r0 * r1 * r2 + r0 * n + (r1 + r2) * k + 3 * (int(degree) + 1) * n) * 8


def _intensity(v: np.ndarray, how: str) -> np.ndarray:
    if how == "mean":
        return v.mean(axis=0)
    if how == "sum":
        return v.sum(axis=0)
    raise ValueError(f"tucker: intensity must be 'mean' or 'sum', got {how!r}")


def _poly_basis(Ihat: np.ndarray, degree: int) -> np.ndarray:
    """Legendre basis (n, D, PD+1) of the intensity normalized per row to u in [0, 1].

    The row scale max_d |Î(x_i, d)| is recomputed from the stored Tucker model when
    reconstructing, so it costs no storage.
    """
    m = np.abs(Ihat).max(axis=1, keepdims=True)
    u = np.divide(Ihat, m, out=np.zeros_like(Ihat), where=m > 0)
    return legendre.legvander(2.0 * u - 1.0, degree)


def _tucker_full(core: np.ndarray, factors: list[np.ndarray], rows: np.ndarray) -> np.ndarray:
    """Î(rows, D) from the Tucker model."""
    a, b, c = factors
    t = np.einsum("pqr,np->nqr", core, a[rows])
    t = np.einsum("nqr,jq->njr", t, b)
    t = np.einsum("njr,lr->njl", t, c)
    return t.reshape(len(rows), -1)


def _top_eigvecs(G: np.ndarray, r: int) -> np.ndarray:
    """The r leading eigenvectors of the symmetric PSD matrix G, as columns."""
    w, V = np.linalg.eigh(G)
    return V[:, ::-1][:, :r].copy()


def hooi(T: np.ndarray, ranks: list[int], *, n_iter_max: int = 100, tol: float = 1e-6,
         init: str = "svd", rng: Any = 0) -> tuple[np.ndarray, list[np.ndarray], int]:
    """Tucker decomposition of a 3-way tensor by HOOI, via Gram matrices.

    Parameters
    ----------
    T : ndarray of shape (N, k1, k2)
    ranks : [r0, r1, r2]
    n_iter_max, tol : int, float
        Stop when the relative reconstruction error changes by less than ``tol``
        (tensorly's rule).
    init : {'svd', 'random'}
        HOSVD start, or random orthonormal factors from ``rng``.

    Returns
    -------
    core (r0, r1, r2), factors [(N, r0), (k1, r1), (k2, r2)] with orthonormal columns, and
    the iterations run.

    Notes
    -----
    Each factor is the leading eigenvectors of the Gram matrix of the tensor's unfolding
    along its mode, projected on the other two factors (HOOI, De Lathauwer et al. 2000).
    For mode 0 the unfolding is N x r1·r2, so its left singular vectors come from the
    r1·r2 x r1·r2 Gram matrix (U = Y V Λ^{-1/2}); for modes 1 and 2 the Gram matrix is
    k x k. No SVD of an N-row matrix is formed (tensorly's ``tucker`` takes a full SVD of
    each unfolding, 6 s apiece on blue wax at paper scale, 20,416 x 35 x 35).
    """
    N, k1, k2 = T.shape
    r0, r1, r2 = ranks
    nrm2 = float(np.einsum("nab,nab->", T, T)) or 1.0

    def mode0(Y: np.ndarray, r: int) -> np.ndarray:
        Y0 = Y.reshape(Y.shape[0], -1)
        G = Y0.T @ Y0
        w, V = np.linalg.eigh(G)
        w, V = w[::-1][:r], V[:, ::-1][:, :r]
        U = Y0 @ V
        nr = np.linalg.norm(U, axis=0)
        return U / np.where(nr > 0, nr, 1.0)

    if init == "svd":
        B = _top_eigvecs(np.einsum("nab,ncb->ac", T, T), r1)
        C = _top_eigvecs(np.einsum("nab,nac->bc", T, T), r2)
        A = mode0(T, r0)
    else:
        g = np.random.default_rng(rng)
        A = np.linalg.qr(g.standard_normal((N, r0)))[0]
        B = np.linalg.qr(g.standard_normal((k1, r1)))[0]
        C = np.linalg.qr(g.standard_normal((k2, r2)))[0]
    err_old = np.inf
    it = 0
    for it in range(1, int(n_iter_max) + 1):  # noqa: B007 (returned)
        TC = T @ C                                                     # (N, k1, r2)
        A = mode0(np.swapaxes(TC, 1, 2) @ B, r0)                        # from (N, r2, r1)
        Z = (A.T @ TC.reshape(N, -1)).reshape(r0, k1, r2)
        B = _top_eigvecs(np.einsum("pab,pcb->ac", Z, Z), r1)
        AT = (A.T @ T.reshape(N, -1)).reshape(r0, k1, k2)
        Z2 = np.einsum("pab,aq->pqb", AT, B)                           # (r0, r1, k2)
        C = _top_eigvecs(np.einsum("pqb,pqc->bc", Z2, Z2), r2)
        core = Z2 @ C
        err = np.sqrt(max(nrm2 - float((core * core).sum()), 0.0) / nrm2)
        if abs(err_old - err) < tol:
            break
        err_old = err
    return core, [A, B, C], it


def tucker_fit(data: ScatteringData, rank: int = 20, degree: int = 7, *,
               intensity: str = "mean", init: str = "svd", n_iter_max: int = 100,
               tol: float = 1e-6, rng: Any = 0, backend: str = "native"
               ) -> tuple[np.ndarray, list[np.ndarray], np.ndarray, dict]:
    """Tucker-factor the intensity of R'(x_i, d) and fit per-texel colour polynomials.

    Parameters
    ----------
    data : ScatteringData
        Values of shape (3, N, D), D = k*k.
    rank : int
        T, the number of Tucker terms: multilinear ranks (min(T, N), min(T, k), min(T, k))
        of the N x k x k intensity tensor. 1 <= T <= min(N, D).
    degree : int
        PD, the degree of each colour polynomial (PD + 1 coefficients), 0 <= PD.
    intensity : {'mean', 'sum'}
        The intensity channel: the mean (default) or the sum of R, G, B. The choice only
        rescales the polynomials; the mean keeps the intensity in the units of the data.
    init : {'svd', 'random'}
        HOOI initialization passed to ``tensorly.decomposition.tucker``; 'random' draws
        from ``rng``.
    n_iter_max, tol : int, float
        HOOI iterations and tolerance on the relative change of the error.
    rng : None, int or numpy Generator
        Only used by ``init='random'`` (default 0: reproducible, as :func:`gensss.fit`).
    backend : {'native', 'numpy', 'pytorch'}
        'native' (default): :func:`hooi` here, HOOI through Gram matrices; 'numpy' or
        'pytorch': tensorly's ``tucker`` on that backend (the same algorithm, the same
        model to the solver's tolerance; tested). tensorly takes a full SVD of every
        unfolding: on blue wax at paper scale (20,416 x 35 x 35, T = 7, PD = 2) its 22 SVDs
        took 135 s of a 209 s fit on one loaded core.

    Returns
    -------
    core : ndarray of shape (r0, r1, r2)
        In the units of the data (the data scale is folded in).
    factors : list of ndarrays of shapes (N, r0), (k, r1), (k, r2)
        Mode-0 is the incident texel x_i, modes 1 and 2 the offset rows dy and columns dx.
    coeffs : ndarray of shape (3, N, PD + 1)
        Legendre coefficients of the colour polynomial of every channel and texel.
    info : dict
        ``intensity_rmse`` of the Tucker model against the intensity.

    Notes
    -----
    With I(x_i, d) the intensity arranged as the tensor I[x_i, dy, dx] (N x k x k; the
    kernel's two spatial directions stay separate modes, the sample's do not, because the
    incident texels of a heterogeneous sample do not share a separable structure),

    .. math:: I \\approx \\mathcal{G} \\times_0 A \\times_1 B \\times_2 C

    by HOOI (:func:`hooi`), the data divided by its maximum first so that the tolerances mean
    the same at every scale. Each colour channel is then a polynomial of the reconstructed
    intensity Î, per texel (the paper's "per-channel polynomial fitted by linear
    regression"; per texel because the storage arithmetic of Fig. 7 needs it and because a
    global polynomial cannot express texels of different colour at equal intensity):

    .. math:: R'_c(x_i, d) \\approx \\sum_{p \\le PD} a_{c,i,p} \\, P_p(2 u_i(d) - 1),
              \\quad u_i(d) = Î(x_i, d) / \\max_d |Î(x_i, d)|

    with P_p the Legendre polynomials (the monomial basis of degree 7 is ill-conditioned),
    a_{c,i} found by linear least squares over the D offsets of the texel (minimum-norm
    solution, relative singular-value cut-off 1e-12). The regression uses Î rather than I so
    that it absorbs part of the Tucker error. Negative model values are clamped to 0 at
    reconstruction (the data are non-negative; the clamp only lowers the error).
    """
    import tensorly as tl
    from tensorly.decomposition import tucker

    data = check_data(data, "tucker_fit")
    n, k, D = data.n_texels, data.kernel, data.n_offsets
    rank = check_int("rank", rank, "tucker_fit", hi=min(n, D),
                     hi_why=f" (T terms of an N x k x k = {n} x {k} x {k} tensor; at most "
                            "min(N, k*k))")
    degree = check_int("degree", degree, "tucker_fit", lo=0, hi=D - 1,
                       hi_why=f" (a polynomial fitted per texel over D = {D} offsets)")
    tol = check_float("tol", tol, "tucker_fit", strict=False)
    if init not in ("svd", "random"):
        raise ValueError(f"tucker_fit: init must be 'svd' or 'random', got {init!r}")
    if backend not in ("native", "numpy", "pytorch"):
        raise ValueError(f"tucker_fit: backend must be 'native', 'numpy' or 'pytorch', got "
                         f"{backend!r}")
    if intensity not in ("mean", "sum"):
        _intensity(np.zeros((3, 1, 1)), intensity)            # raises the error
    # The intensity in float64 over row blocks; the data themselves stay as they are
    # (memory-mapped float32 at paper scale), read again block by block below.
    I = np.empty((n, D))
    for s in range(0, n, _CHUNK):
        I[s:s + _CHUNK] = _intensity(np.asarray(data.values[:, s:s + _CHUNK],
                                                dtype=np.float64), intensity)
    scale = float(I.max())
    if scale <= 0:
        scale = 1.0
    ranks = list(tucker_ranks(n, k, rank))
    if backend == "native":
        core, factors, n_it = hooi((I / scale).reshape(n, k, k), ranks,
                                   n_iter_max=int(n_iter_max), tol=tol, init=init, rng=rng)
        core = core * scale
        return _colour(data, I, core, factors, degree, scale, {"hooi_iterations": n_it})
    old = tl.get_backend()
    try:
        tl.set_backend(backend)
        T = tl.tensor(np.ascontiguousarray((I / scale).reshape(n, k, k)))  # float64 kept
        with warnings.catch_warnings():
            # tensorly warns when a requested rank equals a mode size (nothing to truncate);
            # that is expected here for T >= k and harmless.
            warnings.filterwarnings("ignore", message=".*rank.*", category=UserWarning,
                                    module="tensorly")
            core, factors = tucker(T, rank=ranks, n_iter_max=int(n_iter_max), init=init,
                                   tol=tol, random_state=seed_from(rng))
        core = tl.to_numpy(core).astype(np.float64) * scale
        factors = [tl.to_numpy(f).astype(np.float64) for f in factors]
    finally:
        tl.set_backend(old)

    return _colour(data, I, core, factors, degree, scale, {})


def _colour(data: ScatteringData, I: np.ndarray, core: np.ndarray, factors: list[np.ndarray],
            degree: int, scale: float, info: dict
            ) -> tuple[np.ndarray, list[np.ndarray], np.ndarray, dict]:
    """The per-texel colour polynomials of the fitted intensity (see :func:`tucker_fit`)."""
    n = data.n_texels
    coeffs = np.empty((3, n, degree + 1))
    sq = 0.0
    for s in range(0, n, _CHUNK):
        rows = np.arange(s, min(n, s + _CHUNK))
        Ihat = _tucker_full(core, factors, rows)
        sq += float((((Ihat - I[rows]) / scale) ** 2).sum())  # in units of scale: no overflow
        V = _poly_basis(Ihat / scale, degree)               # (n, D, P)
        Y = np.moveaxis(np.asarray(data.values[:, rows], dtype=np.float64), 0, -1) / scale
        coeffs[:, rows] = np.moveaxis(np.linalg.pinv(V, rcond=1e-12) @ Y, -1, 0) * scale
    info = {**info, "intensity_rmse": float(scale * np.sqrt(sq / I.size))}
    return core, factors, coeffs, info


class TuckerModel(BaseRepresentation):
    """Tucker intensity model with per-texel colour polynomials; see :func:`tucker_fit`."""

    kind = "tucker"
    format_version = 1

    def __init__(self, core: np.ndarray, factors: list[np.ndarray], coeffs: np.ndarray, *,
                 width: int, height: int, kernel: int, rank: int, name: str = "",
                 fit_seconds: float = 0.0, info: dict | None = None) -> None:
        self.core = np.asarray(core, dtype=np.float64)
        self.factors = [np.asarray(f, dtype=np.float64) for f in factors]
        self.coeffs = np.asarray(coeffs, dtype=np.float64)
        self.width, self.height, self.kernel = int(width), int(height), int(kernel)
        n, k = self.n_texels, self.kernel
        r = tucker_ranks(n, k, int(rank))
        if (self.core.shape != r or [f.shape for f in self.factors] != [(n, r[0]), (k, r[1]),
                                                                          (k, r[2])]
                or self.coeffs.ndim != 3 or self.coeffs.shape[:2] != (3, n)):
            raise ValueError(f"TuckerModel: shapes core {self.core.shape}, factors "
                             f"{[f.shape for f in self.factors]}, coeffs {self.coeffs.shape} "
                             f"do not fit T = {rank}, N = {n}, k = {k}")
        self.rank = int(rank)
        self.name, self.fit_seconds = name, float(fit_seconds)
        self.info = dict(info or {})

    @property
    def degree(self) -> int:
        return self.coeffs.shape[2] - 1

    def intensity(self, rows: Any = None) -> np.ndarray:
        """Î, the Tucker model of the intensity, shape (n_rows, D)."""
        return _tucker_full(self.core, self.factors, check_rows(rows, self.n_texels))

    def reconstruct(self, rows: Any = None) -> np.ndarray:
        """(3, n_rows, D), clamped to >= 0."""
        r = check_rows(rows, self.n_texels)
        out = np.empty((3, len(r), self.n_offsets))
        for s in range(0, len(r), _CHUNK):
            rr = r[s:s + _CHUNK]
            V = _poly_basis(_tucker_full(self.core, self.factors, rr), self.degree)
            out[:, s:s + _CHUNK] = np.einsum("ndp,cnp->cnd", V, self.coeffs[:, rr])
        return np.maximum(out, 0.0, out=out)

    def storage_bytes(self) -> int:
        return tucker_bytes(self.width, self.height, self.kernel, self.rank, self.degree)

    def _arrays(self) -> dict[str, np.ndarray]:
        return {"core": self.core, "factor0": self.factors[0], "factor1": self.factors[1],
                "factor2": self.factors[2], "coeffs": self.coeffs}

    def _params(self) -> dict:
        return {"rank": self.rank, "degree": self.degree, "info": self.info}

    @classmethod
    def _from_file(cls, header: dict, arrays: dict[str, np.ndarray]) -> TuckerModel:
        p = header["params"]
        return cls(arrays["core"], [arrays["factor0"], arrays["factor1"], arrays["factor2"]],
                   arrays["coeffs"], width=header["width"], height=header["height"],
                   kernel=header["kernel"], rank=p["rank"], info=p.get("info"))


def fit_tucker(data: ScatteringData, rank: int = 20, degree: int = 7, **kw: Any) -> TuckerModel:
    """Fit a :class:`TuckerModel` (T = ``rank``, PD = ``degree``); records ``fit_seconds``.

    Keywords go to :func:`tucker_fit`.
    """
    import tensorly.decomposition  # noqa: F401  (imported before the clock: see gensss.baselines)
    t0 = time.perf_counter()
    core, factors, coeffs, info = tucker_fit(data, rank, degree, **kw)
    return TuckerModel(core, factors, coeffs, width=data.width, height=data.height,
                       kernel=data.kernel, rank=rank, name=data.name,
                       fit_seconds=time.perf_counter() - t0, info=info)._of(data)
