"""K rounds of rank-1 SVD on the residual (the paper's Sect. 4.3, Eq. 3).

Round j takes the rank-1 SVD of the residual e_j = A - sum_{l<j} f_l h_l, stores f_j (a unit
vector over rows) and h_j = s_j v_j (over offsets). In exact arithmetic the K rounds equal
the rank-K truncated SVD (Eckart-Young on each residual); ``tests/test_factor.py`` checks
that numerically.

The rank-1 SVD of each residual is found by subspace iteration with Rayleigh-Ritz on
E^T E (a block of a few vectors, so the rate is (s_{b+1}/s_1)^2 rather than (s_2/s_1)^2),
warm-started from the previous round's remaining Ritz vectors. Large products run in the
data's dtype (float32 data stays float32, the memory-bound part); the small Ritz problems,
norms and convergence tests run in float64.

Sign convention: each h_j has its entry of largest magnitude positive (the first such entry
on ties), so the factorization is unique whenever the singular values are distinct.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
import torch

from .runtime import as_tensor, mul_pow2

__all__ = ["rank1_terms", "rank1_batched", "reconstruct"]

def _fix_sign(f: torch.Tensor, h: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    j = int(torch.argmax(h.abs()))
    if h[j] < 0:
        return -f, -h
    return f, h


def _orth(V: torch.Tensor) -> torch.Tensor:
    Q, _ = torch.linalg.qr(V.to(torch.float64))
    return Q.to(V.dtype)


def _gram_subspace(E: torch.Tensor, m: int, tol: float = 1e-10, max_iter: int = 300
                   ) -> torch.Tensor:
    """Top-m eigenvectors of E^T E (D, m), float64, by subspace iteration on the small Gram
    matrix: one pass over E, then iterations that cost D^2 m each. (A dense eigh of the Gram
    matrix is what one would write, but it is seconds to minutes for D ~ 1500 with the
    LAPACK builds here, measured; this is milliseconds per iteration.)"""
    G = (E.T @ E).to(torch.float64)
    D = G.shape[0]
    gen = torch.Generator(device="cpu").manual_seed(1)
    V = torch.randn((D, m), generator=gen, dtype=torch.float64).to(G.device)
    V[:, 0] = G.sum(1)
    V, _ = torch.linalg.qr(V)
    for _ in range(max_iter):
        Z = G @ V
        theta, W = torch.linalg.eigh(V.T @ Z)
        theta, W = theta.flip(0), W.flip(1)
        V = V @ W
        Z = Z @ W
        res = torch.linalg.vector_norm(Z - V * theta, dim=0)
        top = float(theta[0]) if float(theta[0]) > 0 else 1.0
        if float(res[: max(1, m - 4)].max()) <= tol * top:
            break
        V, _ = torch.linalg.qr(Z)
    return V


#: A round still unconverged after STALL_AFTER iterations stops once, over the last
#: STALL_WINDOW of them, its Ritz residual has not halved and its squared singular value
#: has moved by at most sqrt(``tol``) of itself: the top singular values then form a
#: cluster wider than the block, where any vector of the cluster is as good a rank-1 term
#: and none converges. A 2000 x 121 matrix of 121 near-equal singular values ran the 1000
#: iterations of four of its five rounds (1.5 s here, 23.6 s in a review's run) for an
#: error 1.6e-6 above the optimal; with the rule, 50 each (0.12 s), 1.8e-6 above it. The
#: book's fits converge in at most 19 iterations (measured on every Table 2 fit at
#: K = 20), so they never reach the rule.
STALL_AFTER, STALL_WINDOW = 50, 25


def _top_triplet(E: torch.Tensor, V: torch.Tensor, tol: float, max_iter: int
                 ) -> tuple[torch.Tensor, float, torch.Tensor, torch.Tensor, int]:
    """Largest singular triplet of E by block subspace iteration.

    Returns (u, s, v, remaining Ritz vectors, iterations)."""
    V = _orth(V)
    it = 0
    fresh = False
    seen: list[tuple[float, float]] = []  # (theta_1, residual) per iteration
    for it in range(1, max_iter + 1):  # noqa: B007 (the count is returned)
        U = E @ V                                   # (N, b) in the data dtype
        U64 = U.to(torch.float64)
        S = U64.T @ U64                             # V^T E^T E V, (b, b)
        theta, W = torch.linalg.eigh(S)
        theta, W = theta.flip(0), W.flip(1)         # descending
        fresh = True
        t1 = float(theta[0])
        if t1 <= 0.0:
            break
        Z = ((U64 @ W).to(E.dtype).T @ E).T         # E^T E (V W), (D, b); U^T E is the fast layout
        v1 = (V.to(torch.float64) @ W[:, 0])
        resid = float(torch.linalg.vector_norm(Z[:, 0].to(torch.float64) - t1 * v1)) / t1
        if resid <= tol:
            break
        seen.append((t1, resid))
        if it >= STALL_AFTER:
            t_old, r_old = seen[-1 - STALL_WINDOW]
            if resid > 0.5 * r_old and abs(t1 - t_old) <= math.sqrt(tol) * t1:
                break  # a cluster: stalled (see STALL_AFTER)
        V = _orth(Z)
        fresh = False
    ritz = V.to(torch.float64) @ W
    v = ritz[:, 0]
    nv = torch.linalg.vector_norm(v)
    v = v / nv
    if fresh:  # E v = U W[:, 0] / |.|: no extra pass over E
        u = (U64 @ W[:, 0]) / nv
    else:
        u = (E @ v.to(E.dtype)).to(torch.float64)
    s = float(torch.linalg.vector_norm(u))
    return u, s, v, ritz[:, 1:], it


def rank1_terms(A: Any, K: int, *, device: Any = None, tol: float | None = None,
                max_iter: int = 1000, block: int = 6, gram_start: bool = True,
                overwrite_a: bool = False, return_info: bool = False) -> Any:
    """K rounds of rank-1 SVD on the residual.

    Parameters
    ----------
    A : ndarray or Tensor of shape (N, D)
        One channel of the (transformed) data.
    K : int
        Number of rounds, ``1 <= K <= min(N, D)``.
    device : torch device
        Where to compute (CPU here; CUDA where one exists).
    tol : float
        Relative Ritz residual at which a round stops; default 1e-12 for float64 data and 1e-6
        for float32.
    block : int
        Block size of the subspace iteration.
    gram_start : bool
        Start each round from the eigenvectors of A^T A (D <= 4096).
    overwrite_a : bool
        Use a torch ``A`` as the residual's storage (it is destroyed); saves one copy of A.

    Returns
    -------
    F : ndarray of shape (K, N)
        Unit vectors f_j (zero rows for rounds beyond the numerical rank).
    H : ndarray of shape (K, D)
        h_j = s_j v_j. ``A ~= F.T @ H``.

    Notes
    -----
    A round whose singular value is below ``c * eps * s_1`` is at round-off level: its f and
    h are set to exactly zero instead of fitting noise (so K larger than the rank gives zero
    terms, never NaN). ``c`` is ``max(N, D)`` in float64 and 8 in float32: with float32's eps
    ``max(N, D)`` put the cut at 6e-4 s_1 on the standard blue wax, where real terms lie
    (K = 20 kept 9 terms in R and fitted it 12.8x worse than float64); the round-off of
    float32 data itself is far below 8 eps s_1 (an exactly rank-2 float32 matrix of 5104 x 289
    has its third singular value at 2.7e-9 s_1, measured).

    Examples
    --------
    >>> import numpy as np
    >>> from gensss.factor import rank1_terms
    >>> A = np.outer([1., 2, 3], [1., 0, 1]) + np.outer([0., 1, 0], [0., 1, 0])
    >>> F, H = rank1_terms(A, 2)
    >>> bool(np.allclose(F.T @ H, A))
    True
    """
    is_np = not isinstance(A, torch.Tensor)
    At = as_tensor(A, device)
    if At.ndim != 2:
        raise ValueError(f"A must be a matrix (N, D); got shape {tuple(At.shape)}")
    N, D = At.shape
    if isinstance(K, bool) or not isinstance(K, (int, np.integer)):
        raise TypeError(f"K must be an integer, got {K!r}")
    if K <= 0 or K > min(N, D):
        raise ValueError(f"K must be in 1..min(N, D) = {min(N, D)}, got {K}")
    blk = max(1, (1 << 22) // max(1, D))  # isfinite's temporaries are several N x D
    if not all(bool(torch.isfinite(At[i:i + blk]).all()) for i in range(0, N, blk)):
        raise ValueError("A holds NaN or Inf")
    eps = torch.finfo(At.dtype).eps
    cut = (max(N, D) if At.dtype == torch.float64 else 8) * eps  # (see Notes)
    tol = (1e-12 if At.dtype == torch.float64 else 1e-6) if tol is None else float(tol)
    E = At if (overwrite_a and At is A) else At.clone()
    # Far from 1 in magnitude, the Gram matrices of the subspace iteration (entries ~ |A|^2)
    # leave the normal range (|A| ~ 1e-80 lost 1e-2 of accuracy, measured): scale E by a
    # power of two, which is exact, and unscale h at the end. The window is the dtype's:
    # float32's normal range is 2^+-126, so |A| beyond 2^+-40 (1e+-12) squares, summed over
    # N x D entries, overflow or go subnormal (float32 data at 1e36 failed in eigh; at
    # 1e-40 they fitted to a relative RMSE of 0.88, measured).
    amax = max((float(E[i:i + blk].abs().max()) for i in range(0, N, blk)), default=0.0)
    lim = 200 if E.dtype == torch.float64 else 40
    shift = 0
    if amax > 0.0 and not 2.0 ** -lim <= amax <= 2.0 ** lim:
        shift = -math.frexp(amax)[1]
        mul_pow2(E, shift, inplace=True)
    F = torch.zeros((K, N), dtype=torch.float64, device=At.device)
    H = torch.zeros((K, D), dtype=torch.float64, device=At.device)
    b = max(1, min(block, N, D))
    gen = torch.Generator(device="cpu").manual_seed(0)
    # Start blocks from the eigenvectors of the Gram matrix A^T A: in exact arithmetic the
    # residual of round j has the singular vectors j, j+1, ... of A, so each round's subspace
    # iteration starts next to its answer and needs a few passes. The rounds themselves still
    # run on the actual residual, so round-off in the Gram matrix (it squares the condition
    # number) costs iterations, never accuracy.
    gram = gram_start and D <= 4096
    if gram:
        Vg = _gram_subspace(E, min(D, K + b))
        V = Vg[:, :b].clone()
    else:
        V = torch.randn((D, b), generator=gen, dtype=torch.float64).to(At.device)
        # the mean row is an excellent start for non-negative scattering data
        V[:, 0] = E.sum(0, dtype=torch.float64)
        if float(torch.linalg.vector_norm(V[:, 0])) == 0.0:
            V[:, 0] = torch.randn(D, generator=gen, dtype=torch.float64).to(At.device)
    V = V.to(At.dtype)
    s1 = None
    iters, seconds = [], []
    for j in range(K):
        t0 = time.perf_counter()
        u, s, v, rest, it = _top_triplet(E, V, tol, max_iter)
        iters.append(it)
        if s1 is None:
            s1 = s
        if s == 0.0 or s <= cut * s1:
            break  # the rest is round-off: zero terms
        f = u / s
        h = s * v
        f, h = _fix_sign(f, h)
        F[j], H[j] = f, h
        E.addr_(f.to(E.dtype), h.to(E.dtype), alpha=-1.0)  # in place, no N x D temporary
        if gram and j + 1 < D:
            V = Vg[:, j + 1:j + 1 + b].to(At.dtype)
        else:  # warm start: the remaining Ritz vectors and a fresh direction
            fresh = torch.randn((D, 1), generator=gen, dtype=torch.float64).to(At.device)
            V = torch.cat([rest, fresh], dim=1)[:, :b].to(At.dtype)
        if V.shape[1] < b:
            V = torch.cat([V, torch.randn((D, b - V.shape[1]), generator=gen,
                                          dtype=torch.float64).to(At.device).to(At.dtype)], 1)
        seconds.append(time.perf_counter() - t0)
    if shift:
        H.mul_(2.0 ** -shift)
    out_dtype = At.dtype
    Fo, Ho = F.to(out_dtype), H.to(out_dtype)
    if is_np:
        Fo, Ho = Fo.cpu().numpy(), Ho.cpu().numpy()
    if return_info:
        return Fo, Ho, {"iterations": iters, "seconds": seconds}
    return Fo, Ho


def reconstruct(F: Any, H: Any, rows: Any = None) -> Any:
    """sum_j f_j(x_i) h_j(d) for the selected rows: (n_rows, D)."""
    if rows is not None:
        F = F[:, rows]
    return F.T @ H


def _exponent(x: torch.Tensor, even: bool = False) -> torch.Tensor:
    """Per row of ``x`` (B, m), the e with 2^e at or above its largest magnitude (0 for a
    zero row; ``even``: the next even e), an int tensor."""
    e = torch.frexp(x.abs().amax(1).to(torch.float64)).exponent
    return e + (e % 2) if even else e


def _scale_rows(x: torch.Tensor, e: torch.Tensor) -> torch.Tensor:
    """Each row of float64 ``x`` (B, m) times 2^e[row], exact: in two halves, as
    :func:`gensss.runtime.mul_pow2`, since 2^e itself may not be a float64 (a subnormal row
    has e = -1029: 2^1029 is inf)."""
    h = e // 2
    one = torch.ones_like(e, dtype=torch.float64)
    return x * torch.ldexp(one, h)[:, None] * torch.ldexp(one, e - h)[:, None]


def _norm(x: torch.Tensor) -> torch.Tensor:
    """Euclidean norm of each row of float64 ``x`` (B, m), its squares taken in units of a
    power of two near the row's maximum (exact), so that neither they nor the sum leave
    float64's range."""
    e = _exponent(x)
    return _scale_rows(torch.linalg.vector_norm(_scale_rows(x, -e), dim=1)[:, None], e)[:, 0]


def rank1_batched(T: torch.Tensor, v0: torch.Tensor | None = None, *, tol: float = 1e-7,
                  max_iter: int = 200, info: dict | None = None
                  ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Rank-1 SVD of a batch of matrices by power iteration, for the GA's fitness.

    Parameters
    ----------
    T : Tensor of shape (B, n, D)
    v0 : Tensor of shape (D,) or (B, D)
        Warm start (the previous generation's best right vector); the mean row otherwise.
    tol : float
        Stop when every member's singular value changed by less than ``tol`` (relative).
    info : dict, optional
        ``info["iterations"]`` is increased by the power iterations run.

    Returns
    -------
    u : (B, n) unit left vectors; s : (B,) float64 singular values; v : (B, D) unit right
    vectors, sign-fixed like :func:`rank1_terms`.
    """
    B, n, D = T.shape
    if v0 is None:
        v = T.sum(1, dtype=torch.float64)
    else:
        v = v0.to(torch.float64).expand(B, D).clone()
    nv = _norm(v)[:, None]
    v = torch.where(nv > 0, v / torch.where(nv > 0, nv, 1.0), torch.full_like(v, D ** -0.5))
    s_old = torch.zeros(B, dtype=torch.float64, device=T.device)
    Tt = T.transpose(1, 2)
    it = 0
    for it in range(1, max_iter + 1):  # noqa: B007 - it is reported after the loop
        # T v as v^T T^T: the same numbers, 2x faster than bmm(T, v) in this layout
        u = torch.bmm(v.to(T.dtype).unsqueeze(1), Tt).squeeze(1)       # (B, n)
        # u in units of 2^e near its maximum, e even (exact): s^2 left float64 for T beyond
        # 1e+-154 (every member on data of 1e-200 scored s = 0)
        e = _exponent(u, even=True)
        u = _scale_rows(u.to(torch.float64), -e).to(T.dtype)
        # u^T T rather than T^T u: the same numbers, 10x faster in this memory layout
        w = torch.bmm(u.unsqueeze(1), T).squeeze(1).to(torch.float64)
        s2 = _norm(w)                                                  # s^2 |v| / 2^e
        ok = s2 > 0
        v = torch.where(ok[:, None], w / torch.where(ok, s2, 1.0)[:, None], v)
        s = _scale_rows(torch.sqrt(s2)[:, None], e // 2)[:, 0]
        if bool(torch.all(torch.abs(s - s_old) <= tol * torch.clamp(s, min=1e-300))):
            break
        s_old = s
    if info is not None:
        info["iterations"] = info.get("iterations", 0) + it
    u = torch.bmm(v.to(T.dtype).unsqueeze(1), Tt).squeeze(1).to(torch.float64)
    s = _norm(u)
    u = u / torch.where(s > 0, s, 1.0)[:, None]
    j = torch.argmax(v.abs(), dim=1)
    sign = torch.sign(v.gather(1, j[:, None]).squeeze(1))
    sign = torch.where(sign == 0, 1.0, sign)
    return u * sign[:, None], s, v * sign[:, None]
