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
import scipy.fft as sfft

from ..data import ScatteringData, exit_index, offsets, radius
from ..model import BaseRepresentation, check_rows
from ._common import check_data, check_float, check_int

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


def _samples(n_samples: Any, kernel: int, who: str) -> tuple[int, int, int]:
    """Per-channel sample counts: an int (all channels) or three ints, each reduced to the
    number of distinct radii of the kernel."""
    if isinstance(n_samples, (list, tuple, np.ndarray)):
        if len(n_samples) != 3:
            raise ValueError(f"{who}: n_samples must be an int or three ints (one per "
                             f"channel), got {len(n_samples)} values")
        req = [check_int("n_samples", s, who) for s in n_samples]
    else:
        req = [check_int("n_samples", n_samples, who)] * 3
    return tuple(len(subedit_knots(kernel, s)) for s in req)


def subedit_bytes(width: int, height: int, kernel: int, n_samples: Any = 12) -> int:
    """Storage: one log-profile of S_c samples per texel and channel, N·(S_0 + S_1 + S_2)
    doubles (3·N·S for one S); S_c as reduced by :func:`subedit_knots`."""
    S = _samples(n_samples, kernel, "subedit_bytes")
    return int(width) * int(height) * sum(S) * 8


def _hat_basis(kernel: int, knots: np.ndarray) -> np.ndarray:
    """Φ (D, S): linear interpolation in r = |d| between the knots (a partition of unity)."""
    r = radius(kernel)
    S = len(knots)
    if S == 1:
        return np.ones((len(r), 1))
    eye = np.eye(S)
    return np.stack([np.interp(r, knots, eye[s]) for s in range(S)], axis=1)


def _log_blocks(v: Any, width: int, height: int, kernel: int, scale: float, floor: float,
                channels: list[int], Phi: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """b = Aᵀy (len(channels), N, S), Σ y² per channel and the number of valid entries, where
    y = log max(R'/scale, floor) on the entries whose exit texel is in the sample.

    Aᵀy gathers each entry twice: into its incident texel x_i and into its exit texel
    x_o = x_i + d. The second is read by exit texel in blocks of rows, from a window of
    incident rows reaching k//2 rows of the sample above and below, so no N x D index or
    log array is ever held."""
    n, D = width * height, kernel * kernel
    h = kernel // 2
    d = offsets(kernel)
    shift = d[:, 0] * width + d[:, 1]                                  # x_o − x_i, flat
    reach = h * width + h
    B = len(channels)
    S = Phi.shape[1]
    b = np.zeros((B, n, S))
    yy = np.zeros(B)
    n_valid = 0
    step = max(2048, (1 << 22) // D)

    def logy(lo: int, hi: int) -> np.ndarray:
        blk = np.asarray(v[channels, lo:hi], dtype=np.float64) / scale
        return np.log(np.maximum(blk, floor, out=blk), out=blk)

    for a in range(0, n, step):
        e = min(n, a + step)
        rows = np.arange(a, e)
        _, ok = exit_index(width, height, kernel, rows)               # incident view
        y = logy(a, e) * ok
        b[:, a:e] += y @ Phi
        yy += np.einsum("cnd,cnd->c", y, y)
        n_valid += int(ok.sum())
        # exit view: entry (x_o − d, d) for every exit texel x_o of the block
        lo, hi = max(0, a - reach), min(n, e + reach)
        win = logy(lo, hi)
        inc = rows[:, None] - shift[None, :]
        oy, ox = np.divmod(rows, width)
        iy, ix = oy[:, None] - d[None, :, 0], ox[:, None] - d[None, :, 1]
        ok = (iy >= 0) & (iy < height) & (ix >= 0) & (ix < width)
        ye = win[:, np.where(ok, inc - lo, 0), np.arange(D)[None, :]] * ok
        b[:, a:e] += ye @ Phi
    return b, yy, n_valid


def _blockmul(A: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Σ_t A[n, s, t] v[c, n, t] as one batched matmul (twice einsum's speed here)."""
    return np.matmul(A, v.transpose(1, 2, 0)).transpose(2, 0, 1)


class _NormalOperator:
    """AᵀA for the SubEdit least squares on an H x W sample, in image form.

    (AᵀA ℓ)_x = B_x ℓ_x + 2 Σ_{d ≠ 0} Φ_d ℓ_{x+d} (ℓ = 0 outside the sample), with
    Φ_d = φ(|d|) φ(|d|)ᵀ and B_x = Σ_d [valid(x, d) + valid(x, −d)] Φ_d + 2 Φ_0 the exact
    diagonal block: the off-diagonal part is a multi-channel correlation of the S images
    of ℓ with a k x k kernel, done by FFT in O(S² H W + S H W log(HW)), independent of
    k², where the flattened gather/scatter it replaces costs O(N k² S) and two index
    arrays of N k² entries.
    """

    def __init__(self, width: int, height: int, kernel: int, Phi: np.ndarray) -> None:
        self.W, self.H, self.k = width, height, kernel
        h = kernel // 2
        S = Phi.shape[1]
        self.S = S
        Phid = np.einsum("ds,dt->dst", Phi, Phi)                       # (D, S, S)
        # diagonal blocks: valid(x, d) = vy(y, dy) vx(x, dx), separable
        dd = np.arange(-h, h + 1)
        vy = ((np.arange(height)[:, None] + dd[None]) >= 0) & \
             ((np.arange(height)[:, None] + dd[None]) < height)
        vx = ((np.arange(width)[:, None] + dd[None]) >= 0) & \
             ((np.arange(width)[:, None] + dd[None]) < width)
        K = Phid.reshape(kernel, kernel, S * S)
        Kc = K + K[::-1, ::-1]                                          # valid(x, −d) term
        blk = np.einsum("ya,abq,xb->yxq", vy.astype(float), Kc, vx.astype(float))
        blk = blk.reshape(height * width, S, S) + 2.0 * Phid[(kernel * kernel) // 2]
        self.blocks = blk
        # correlation kernel without d = 0, flipped for an FFT convolution
        Kx = Phid.reshape(kernel, kernel, S, S).copy()
        Kx[h, h] = 0.0
        self.shape = (height + kernel - 1, width + kernel - 1)
        kf = np.moveaxis(Kx[::-1, ::-1], (2, 3), (0, 1))                # (S, S, k, k)
        Khat = sfft.rfft2(kf, s=self.shape)                             # (S, S, Hp, Wf)
        self.freq = Khat.shape[2:]
        # one S x S matrix per frequency, for a batched matmul (einsum's complex loop took
        # as long as the FFTs)
        self.Khat = np.ascontiguousarray(Khat.reshape(S, S, -1).transpose(2, 0, 1))

    def offdiag(self, l: np.ndarray) -> np.ndarray:
        B, n, S = l.shape
        img = np.moveaxis(l, 2, 1).reshape(B, S, self.H, self.W)
        L = sfft.rfft2(img, s=self.shape).reshape(B, S, -1)            # (B, S, F)
        O = np.matmul(self.Khat, L.transpose(2, 1, 0))                  # (F, S, B)
        O = O.transpose(2, 1, 0).reshape(B, S, *self.freq)
        h = self.k // 2
        out = sfft.irfft2(O, s=self.shape)[:, :, h:h + self.H, h:h + self.W]
        return np.moveaxis(out.reshape(B, S, n), 1, 2)

    def __call__(self, l: np.ndarray) -> np.ndarray:
        return _blockmul(self.blocks, l) + 2.0 * self.offdiag(l)


def _solve(data: ScatteringData, channels: list[int], knots: np.ndarray, scale: float,
           floor: float, smooth: float, tol: float, n_iter_max: int
           ) -> tuple[np.ndarray, int, float, float, int]:
    """The SubEdit least squares for ``channels`` sharing ``knots``; see :func:`subedit_fit`.

    Returns ℓ (len(channels), N, S) in units of the data / scale, CG iterations, the
    relative residual, Σ of the squared log residuals and the number of valid entries
    (per channel)."""
    Wd, Hd, k = data.width, data.height, data.kernel
    Phi = _hat_basis(k, knots)
    S = len(knots)
    b, yy, n_valid = _log_blocks(data.values, Wd, Hd, k, scale, floor, channels, Phi)
    op = _NormalOperator(Wd, Hd, k, Phi)
    n = Wd * Hd
    mdiag = float(np.einsum("nss->", op.blocks)) / max(1, n * S)
    reg = np.zeros((S, S))
    if S >= 3:
        d2 = np.diff(np.eye(S), 2, axis=0)
        reg = d2.T @ d2
    reg = smooth * mdiag * reg + 1e-10 * mdiag * np.eye(S)
    pinv = np.linalg.inv(op.blocks + reg)                              # (N, S, S)

    def normal(l: np.ndarray) -> np.ndarray:
        return op(l) + l @ reg

    def precond(r: np.ndarray) -> np.ndarray:
        return _blockmul(pinv, r)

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
    # ||Aℓ − y||² = ℓᵀAᵀAℓ − 2ℓᵀb + yᵀy, without forming Aℓ
    sq = float(np.einsum("cns,cns->", x, op(x)) - 2.0 * np.einsum("cns,cns->", x, b)
               + yy.sum())
    return x, it, float(rel.max()), max(sq, 0.0), n_valid


def subedit_fit(data: ScatteringData, n_samples: Any = 12, *, floor: float = 1e-9,
                smooth: float = 0.0, tol: float = 1e-9, n_iter_max: int = 1000
                ) -> tuple[np.ndarray, dict]:
    """Fit the per-texel log-profiles of the SubEdit model.

    Parameters
    ----------
    data : ScatteringData
        Values of shape (3, N, D).
    n_samples : int or sequence of 3 ints
        S, samples per profile (the paper's storage implies about 12), the same for the
        three channels or one count per channel (which lets the storage step by N doubles
        instead of 3N, see :mod:`gensss.baselines.budget`); each reduced to the number of
        distinct radii of a small kernel (see :func:`subedit_knots`).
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
    logp : ndarray of shape (3, N, max S_c)
        log P_{x,c} at the knots of channel c (the first S_c entries; the rest 0), in the
        units of the data.
    info : dict
        CG iterations, relative residual, knots (per channel), ``n_samples`` (per channel)
        and the log-domain RMSE.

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

    in N·S unknowns per channel (the channels are independent), solved by conjugate
    gradients on the normal equations with the exact per-texel S×S diagonal blocks as
    preconditioner. The normal operator is applied in image form (:class:`_NormalOperator`):
    its off-diagonal part couples texel x with x + d through Φ_d = φ(|d|)φ(|d|)ᵀ, a
    correlation of the S coefficient images with one k x k kernel, done by FFT; the
    right-hand side Aᵀy is gathered once in row blocks. At d = 0 both factors are the same
    texel's, so R'(x, 0) = P_x(0)². The data are divided by their maximum first and
    log max added back, so the model scales with the data. The fit minimizes the error of
    the logarithm, not of R' (SubEdit's design): relative errors weigh alike at the peak
    and in the tail.
    """
    data = check_data(data, "subedit_fit")
    Sc = _samples(n_samples, data.kernel, "subedit_fit")
    floor = check_float("floor", floor, "subedit_fit")
    smooth = check_float("smooth", smooth, "subedit_fit", strict=False)
    tol = check_float("tol", tol, "subedit_fit", strict=False)
    n_iter_max = check_int("n_iter_max", n_iter_max, "subedit_fit", lo=0)
    n, k = data.n_texels, data.kernel
    scale = float(np.max(data.values))
    if not scale > 0:
        scale = 1.0
    logp = np.zeros((3, n, max(Sc)))
    its, rels, sq, nv = [], [], 0.0, 0
    for S in sorted(set(Sc)):
        ch = [c for c in range(3) if Sc[c] == S]
        x, it, rel, s2, n_valid = _solve(data, ch, subedit_knots(k, S), scale, floor, smooth,
                                         tol, n_iter_max)
        logp[ch, :, :S] = x + 0.5 * np.log(scale)
        its.append(it)
        rels.append(rel)
        sq += s2
        nv = n_valid
    log_rmse = float(np.sqrt(sq / max(1, 3 * nv)))
    info = {"cg_iterations": max(its), "cg_relative_residual": max(rels),
            "knots": [subedit_knots(k, S).tolist() for S in Sc], "n_samples": list(Sc),
            "log_rmse": log_rmse, "floor": floor}
    return logp, info


class SubEditModel(BaseRepresentation):
    """The SubEdit product of two log-piecewise-linear radial profiles; see :func:`subedit_fit`.

    ``reconstruct`` is exp(L_{x_i}(|d|) + L_{x_i+d}(|d|)) where x_i + d lies in the sample
    and 0 where it does not; positive everywhere else (never negative).

    Parameters
    ----------
    logp : ndarray of shape (3, N, max S_c)
    n_samples : int or sequence of 3 ints, optional
        S_c per channel (channel c uses ``logp[c, :, :S_c]``); default ``logp.shape[2]``.
    """

    kind = "subedit"
    format_version = 1

    def __init__(self, logp: np.ndarray, *, width: int, height: int, kernel: int,
                 n_samples: Any = None, name: str = "", fit_seconds: float = 0.0,
                 info: dict | None = None) -> None:
        self.logp = np.asarray(logp, dtype=np.float64)
        self.width, self.height, self.kernel = int(width), int(height), int(kernel)
        if self.logp.ndim != 3 or self.logp.shape[:2] != (3, self.n_texels):
            raise ValueError(f"SubEditModel: logp must have shape (3, {self.n_texels}, S), got "
                             f"{self.logp.shape}")
        Smax = self.logp.shape[2]
        req = Smax if n_samples is None else n_samples
        Sc = _samples(req, self.kernel, "SubEditModel")
        top = len(subedit_knots(self.kernel, 10 ** 6))
        if max(Sc) != Smax or list(Sc) != [int(q) for q in np.broadcast_to(req, (3,))]:
            raise ValueError(f"SubEditModel: S = {req} samples do not fit logp with {Smax} "
                             f"samples and kernel {self.kernel} (at most {top})")
        self._S = Sc
        self.knots = [subedit_knots(self.kernel, S) for S in Sc]
        self._phi = [_hat_basis(self.kernel, kn) for kn in self.knots]
        self.name, self.fit_seconds = name, float(fit_seconds)
        self.info = dict(info or {})

    @property
    def n_samples(self) -> int | tuple[int, int, int]:
        """S, or (S_0, S_1, S_2) where the channels differ."""
        return self._S[0] if len(set(self._S)) == 1 else self._S

    def reconstruct(self, rows: Any = None) -> np.ndarray:
        r = check_rows(rows, self.n_texels)
        out = np.zeros((3, len(r), self.n_offsets))
        for s in range(0, len(r), _CHUNK):
            rr = r[s:s + _CHUNK]
            o, ok = exit_index(self.width, self.height, self.kernel, rr)
            for c, (S, phi) in enumerate(zip(self._S, self._phi, strict=True)):
                lp = self.logp[c, :, :S]
                Li = lp[rr] @ phi.T
                Lo = np.einsum("nds,ds->nd", lp[o], phi)
                out[c, s:s + _CHUNK] = np.where(ok, np.exp(np.where(ok, Li + Lo, 0.0)), 0.0)
        return out

    def storage_bytes(self) -> int:
        return subedit_bytes(self.width, self.height, self.kernel, self._S)

    def _arrays(self) -> dict[str, np.ndarray]:
        return {"logp": self.logp}

    def _params(self) -> dict:
        ns = self.n_samples
        return {"n_samples": ns if isinstance(ns, int) else list(ns), "info": self.info}

    @classmethod
    def _from_file(cls, header: dict, arrays: dict[str, np.ndarray]) -> SubEditModel:
        return cls(arrays["logp"], width=header["width"], height=header["height"],
                   kernel=header["kernel"], n_samples=header["params"].get("n_samples"),
                   info=header["params"].get("info"))


def fit_subedit(data: ScatteringData, n_samples: Any = 12, **kw: Any) -> SubEditModel:
    """Fit a :class:`SubEditModel`; keywords go to :func:`subedit_fit`; records ``fit_seconds``."""
    t0 = time.perf_counter()
    logp, info = subedit_fit(data, n_samples, **kw)
    return SubEditModel(logp, width=data.width, height=data.height, kernel=data.kernel,
                        n_samples=info["n_samples"], name=data.name,
                        fit_seconds=time.perf_counter() - t0, info=info)._of(data)
