"""SubEdit (Song et al. 2009): R(x_i, x_o) ≈ P_{x_i}(r) · P_{x_o}(r), r = |x_o − x_i|.

Examples
--------
>>> import numpy as np, gensss as gs
>>> from gensss.baselines.subedit import fit_subedit
>>> v = np.random.default_rng(0).uniform(0.1, 1, (3, 5 * 4, 5 * 5))
>>> m = fit_subedit(gs.ScatteringData(v, width=5, height=4, kernel=5))
>>> m.n_samples, m.storage_bytes() == 3 * 20 * 6 * 8     # k = 5 has 6 distinct radii
(6, True)
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from ..data import ScatteringData, exit_index, radius
from ..model import BaseRepresentation, check_rows
from ._common import check_data, check_float, check_int, values64

__all__ = ["subedit_fit", "fit_subedit", "subedit_bytes", "subedit_knots", "SubEditModel"]

_CHUNK = 256  # rows per block when reconstructing (bounds the (n, D, S) gather)


def subedit_knots(kernel: int, n_samples: int = 12) -> np.ndarray:
    """Radii (texels) of the profile samples, shape (S,), S = min(n_samples, #distinct radii).

    Where the kernel has at most ``n_samples`` distinct radii |d|, the knots are those radii
    (the model is then exact in r). Otherwise: r = 0 (the peak), r = 1 (the nearest
    neighbours; no radius lies between) and the rest spaced uniformly in √r up to the
    kernel's largest radius, so the samples are dense where the profiles fall fastest.
    """
    r = np.unique(np.round(radius(kernel), 9))
    S = int(n_samples)
    if S >= len(r):
        return r
    if S == 1:
        return np.array([0.0])
    if S == 2:
        return np.array([0.0, r[-1]])
    return np.concatenate([[0.0], np.linspace(1.0, np.sqrt(r[-1]), S - 1) ** 2])


def subedit_bytes(width: int, height: int, kernel: int, n_samples: int = 12) -> int:
    """Storage: one log-profile of S samples per texel and channel, 3·N·S doubles."""
    S = len(subedit_knots(kernel, n_samples))
    return 3 * int(width) * int(height) * S * 8


def _hat_basis(kernel: int, knots: np.ndarray) -> np.ndarray:
    """Φ (D, S): linear interpolation in r = |d| between the knots (a partition of unity)."""
    r = radius(kernel)
    S = len(knots)
    if S == 1:
        return np.ones((len(r), 1))
    eye = np.eye(S)
    return np.stack([np.interp(r, knots, eye[s]) for s in range(S)], axis=1)


def subedit_fit(data: ScatteringData, n_samples: int = 12, *, floor: float = 1e-9,
                smooth: float = 0.0, tol: float = 1e-9, n_iter_max: int = 1000
                ) -> tuple[np.ndarray, dict]:
    """Fit the per-texel log-profiles of the SubEdit model.

    Parameters
    ----------
    data : ScatteringData
        Values of shape (3, N, D).
    n_samples : int
        S, samples per profile and channel (the paper's storage implies about 12); reduced
        to the number of distinct radii of a small kernel (see :func:`subedit_knots`).
    floor : float
        Entries inside the sample below ``floor × max(data)`` are raised to it before the
        logarithm (a zero has no logarithm). Entries whose x_o leaves the sample are not
        data and are left out of the fit.
    smooth : float
        Weight, relative to the mean diagonal of the normal equations, of a second-difference
        penalty on each texel's log-profile samples (default 0: with the knots of
        :func:`subedit_knots` every knot has data; a 1e-10 relative ridge alone keeps the
        system definite, e.g. along the null directions of the product). A positive value
        biases the fit (1e-6 gave 1e-5 relative error on exact data) and slowed CG 2-5x.
    tol, n_iter_max : float, int
        Conjugate-gradient stop: relative residual of the normal equations.

    Returns
    -------
    logp : ndarray of shape (3, N, S)
        log P_{x,c} at the knots, in the units of the data.
    info : dict
        CG iterations, relative residual, knots and the log-domain RMSE.

    Notes
    -----
    Each profile is piecewise linear in r *in the log domain*,
    :math:`\\log P_x(r) = \\sum_s \\ell_{x,s} \\phi_s(r)` with hat functions φ_s on the
    knots, so P = exp(piecewise linear) (SubEdit's exponential transformation; the product
    of two factors is its "square root"). The fit is the linear least-squares problem

    .. math:: \\min_\\ell \\sum_{(x_i, d)\\ \\text{valid}}
              \\big(\\ell_{x_i} \\cdot \\phi(|d|) + \\ell_{x_i + d} \\cdot \\phi(|d|)
              - \\log \\max(R'(x_i, d), \\epsilon)\\big)^2
              + \\lambda \\sum_x \\|\\Delta^2 \\ell_x\\|^2

    in 3·N·S unknowns, solved per channel by conjugate gradients on the normal equations,
    matrix-free (the operator is a gather and a scatter over the exit texels), with the
    exact per-texel S×S diagonal blocks as preconditioner. At d = 0 both factors are the
    same texel's, so R'(x, 0) = P_x(0)². The data are divided by their maximum first and
    log max added back, so the model scales with the data. The fit minimizes the error of
    the logarithm, not of R' (SubEdit's design): relative errors weigh alike at the peak
    and in the tail.
    """
    data = check_data(data, "subedit_fit")
    S_req = check_int("n_samples", n_samples, "subedit_fit")
    floor = check_float("floor", floor, "subedit_fit")
    smooth = check_float("smooth", smooth, "subedit_fit", strict=False)
    tol = check_float("tol", tol, "subedit_fit", strict=False)
    n, D, k = data.n_texels, data.n_offsets, data.kernel
    knots = subedit_knots(k, S_req)
    S = len(knots)
    Phi = _hat_basis(k, knots)                                       # (D, S)
    v = values64(data)
    scale = float(v.max())
    if scale <= 0:
        scale = 1.0
    o, ok = exit_index(data.width, data.height, k, np.arange(n))
    nd = n * D
    # Gather maps over the flattened (x, d) grid with one zero slot at index nd appended:
    # fwd[x, d] -> (x + d, d) where x + d is in the sample; adj[x, d] -> (x − d, d) where
    # x − d is (the transpose of the same permutation of the valid entries).
    flat = o * D + np.arange(D)[None, :]
    fwd = np.where(ok, flat, nd).ravel()
    adj = np.full(nd + 1, nd, dtype=np.int64)
    adj[flat[ok]] = np.flatnonzero(ok)
    adj = adj[:nd]
    okf = ok.astype(np.float64)
    y = np.log(np.maximum(v / scale, floor)) * okf                    # (3, N, D), 0 if invalid
    n_valid = int(ok.sum())

    def _pad(a: np.ndarray) -> np.ndarray:
        return np.concatenate([a.reshape(3, nd), np.zeros((3, 1))], axis=1)

    def forward(l: np.ndarray) -> np.ndarray:
        Lf = (l.reshape(3 * n, S) @ Phi.T).reshape(3, n, D)
        return (Lf + np.take(_pad(Lf), fwd, axis=1).reshape(3, n, D)) * okf

    def adjoint(E: np.ndarray) -> np.ndarray:
        E2 = E + np.take(_pad(E), adj, axis=1).reshape(3, n, D)
        return (E2.reshape(3 * n, D) @ Phi).reshape(3, n, S)

    # Diagonal blocks of AᵀA: texel x meets offset d as incident (valid(x, d)) and as exit
    # (valid(x − d, d) = valid(x, −d)); at d = 0 both at once, with coefficient 2.
    c = okf + okf[:, ::-1]
    c[:, D // 2] = 4.0 * okf[:, D // 2]
    blocks = (c @ np.einsum("ds,dt->dst", Phi, Phi).reshape(D, S * S)).reshape(n, S, S)
    mdiag = float(np.einsum("nss->", blocks)) / max(1, n * S)
    lam = smooth * mdiag
    reg = np.zeros((S, S))
    if S >= 3:
        d2 = np.diff(np.eye(S), 2, axis=0)
        reg = d2.T @ d2
    reg = lam * reg + 1e-10 * mdiag * np.eye(S)
    pinv = np.linalg.inv(blocks + reg)                                # (N, S, S)

    def normal(l: np.ndarray) -> np.ndarray:
        return adjoint(forward(l)) + l @ reg

    def precond(r: np.ndarray) -> np.ndarray:
        return np.einsum("nst,cnt->cns", pinv, r)

    b = adjoint(y)
    x = 0.5 * precond(b)
    r = b - normal(x)
    z = precond(r)
    p = z.copy()
    rz = np.einsum("cns,cns->c", r, z)
    bnorm = np.sqrt(np.einsum("cns,cns->c", b, b))
    bnorm[bnorm == 0] = 1.0
    it, rel = 0, np.sqrt(np.einsum("cns,cns->c", r, r)) / bnorm
    while it < n_iter_max and rel.max() > tol:
        it += 1
        Ap = normal(p)
        pAp = np.einsum("cns,cns->c", p, Ap)
        alpha = np.divide(rz, pAp, out=np.zeros_like(rz), where=pAp > 0)
        x += alpha[:, None, None] * p
        r -= alpha[:, None, None] * Ap
        z = precond(r)
        rz_new = np.einsum("cns,cns->c", r, z)
        beta = np.divide(rz_new, rz, out=np.zeros_like(rz), where=rz > 0)
        p = z + beta[:, None, None] * p
        rz = rz_new
        rel = np.sqrt(np.einsum("cns,cns->c", r, r)) / bnorm
    res = (forward(x) - y) * okf
    log_rmse = float(np.sqrt((res ** 2).sum() / max(1, 3 * n_valid)))
    x += 0.5 * np.log(scale)
    info = {"cg_iterations": it, "cg_relative_residual": float(rel.max()),
            "knots": knots.tolist(), "log_rmse": log_rmse, "floor": floor}
    return x, info


class SubEditModel(BaseRepresentation):
    """The SubEdit product of two log-piecewise-linear radial profiles; see :func:`subedit_fit`.

    ``reconstruct`` is exp(L_{x_i}(|d|) + L_{x_i+d}(|d|)) where x_i + d lies in the sample
    and 0 where it does not; positive everywhere else (never negative).
    """

    kind = "subedit"
    format_version = 1

    def __init__(self, logp: np.ndarray, *, width: int, height: int, kernel: int,
                 name: str = "", fit_seconds: float = 0.0, info: dict | None = None) -> None:
        self.logp = np.asarray(logp, dtype=np.float64)
        self.width, self.height, self.kernel = int(width), int(height), int(kernel)
        if self.logp.ndim != 3 or self.logp.shape[:2] != (3, self.n_texels):
            raise ValueError(f"SubEditModel: logp must have shape (3, {self.n_texels}, S), got "
                             f"{self.logp.shape}")
        S = self.logp.shape[2]
        self.knots = subedit_knots(self.kernel, S)
        if len(self.knots) != S:
            raise ValueError(f"SubEditModel: S = {S} samples do not fit kernel {self.kernel} "
                             f"(at most {len(subedit_knots(self.kernel, 10 ** 6))})")
        self._phi = _hat_basis(self.kernel, self.knots)
        self.name, self.fit_seconds = name, float(fit_seconds)
        self.info = dict(info or {})

    @property
    def n_samples(self) -> int:
        return self.logp.shape[2]

    def reconstruct(self, rows: Any = None) -> np.ndarray:
        r = check_rows(rows, self.n_texels)
        out = np.zeros((3, len(r), self.n_offsets))
        for s in range(0, len(r), _CHUNK):
            rr = r[s:s + _CHUNK]
            o, ok = exit_index(self.width, self.height, self.kernel, rr)
            Li = self.logp[:, rr] @ self._phi.T
            Lo = np.einsum("cnds,ds->cnd", self.logp[:, o], self._phi)
            out[:, s:s + _CHUNK] = np.where(ok, np.exp(np.where(ok, Li + Lo, 0.0)), 0.0)
        return out

    def storage_bytes(self) -> int:
        return subedit_bytes(self.width, self.height, self.kernel, self.n_samples)

    def _arrays(self) -> dict[str, np.ndarray]:
        return {"logp": self.logp}

    def _params(self) -> dict:
        return {"n_samples": self.n_samples, "info": self.info}

    @classmethod
    def _from_file(cls, header: dict, arrays: dict[str, np.ndarray]) -> SubEditModel:
        return cls(arrays["logp"], width=header["width"], height=header["height"],
                   kernel=header["kernel"], info=header["params"].get("info"))


def fit_subedit(data: ScatteringData, n_samples: int = 12, **kw: Any) -> SubEditModel:
    """Fit a :class:`SubEditModel`; keywords go to :func:`subedit_fit`; records ``fit_seconds``."""
    t0 = time.perf_counter()
    logp, info = subedit_fit(data, n_samples, **kw)
    return SubEditModel(logp, width=data.width, height=data.height, kernel=data.kernel,
                        name=data.name, fit_seconds=time.perf_counter() - t0, info=info)
