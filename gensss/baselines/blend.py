"""Profile blending (Yatagawa et al. 2020): per texel, a log-linear blend of a few base profiles.

Yatagawa, Todo, Yamaguchi and Morishima, "Data compression for measured heterogeneous
subsurface scattering via scattering profile blending", The Visual Computer 36:541-558
(2020). No code of it is public and only its abstract and introduction could be read here,
so the method below is a reconstruction; see :func:`blend_fit`'s Notes for what is read and
what is our choice.

Examples
--------
>>> import numpy as np, gensss as gs
>>> from gensss.baselines.blend import fit_blend, blend_bytes
>>> v = np.random.default_rng(0).uniform(0.1, 1, (3, 5 * 4, 5 * 5))
>>> m = fit_blend(gs.ScatteringData(v, width=5, height=4, kernel=5), n_bases=3, subset=2,
...               rng=0)
>>> m.storage_bytes() == (20 * (2 + 3 * 2 + 3) + 3 * 3 * 6) * 8   # k = 5: 6 distinct radii
True
>>> bool(m.reconstruct().min() >= 0)    # 0 where x_o leaves the sample
True
"""

from __future__ import annotations

import itertools
import math
import time
import warnings
from typing import Any

import numpy as np

from ..data import ScatteringData, exit_index, offsets, radius
from ..model import BaseRepresentation, check_rows
from ._common import check_data, check_float, check_int, seed_from
from .subedit import _hat_basis, subedit_knots

__all__ = ["blend_fit", "fit_blend", "blend_bytes", "blend_knots", "BlendModel", "COMBINE"]

#: How the profiles of the incident and the exit texel make R(x_i, x_o).
COMBINE = ("incident", "geometric")

_CHUNK = 4096        # texels per block in the fit (bounds the (3, n, S, S) metrics)
_RCHUNK = 256        # rows per block when reconstructing (bounds the (3, n, D, S) gather)
_MAX_COMBOS = 512    # above this many m-subsets of the bases, the subset search is greedy
_KMEANS_ROWS = 10_000  # texels k-means fits on at least (all of them if fewer)


def blend_knots(kernel: int, n_knots: int = 16) -> np.ndarray:
    """Radii (texels) at which the base log-profiles are tabulated, shape (S,).

    All distinct radii |d| of the kernel when there are at most ``n_knots``; otherwise
    ``n_knots`` of them, r = 0 and the largest included, the rest the distinct radii
    nearest to SubEdit's √r-uniform knots (:func:`gensss.baselines.subedit.subedit_knots`).
    Knots on radii that occur make every knot's value seen directly by the offsets at that
    radius (hat value 1), so no two knots are told apart only through their neighbours.
    """
    r = np.unique(np.round(radius(kernel), 9))
    S = int(n_knots)
    if S >= len(r):
        return r
    target = subedit_knots(kernel, S)
    idx = np.abs(r[None, :] - target[:, None]).argmin(axis=1)
    for j in range(1, S):                       # strictly increasing ...
        idx[j] = max(idx[j], idx[j - 1] + 1)
    for j in range(S - 1, -1, -1):              # ... and room left for the rest
        idx[j] = min(idx[j], len(r) - S + j)
        if j < S - 1:
            idx[j] = min(idx[j], idx[j + 1] - 1)
    return r[idx]


def blend_bytes(width: int, height: int, kernel: int, n_bases: int = 8, subset: int = 2,
                n_knots: int = 16) -> int:
    """Storage: per texel m indices, 3·m weights, 3 offsets; shared, n·3·S base samples.

    ``(W·H·(4m + 3) + 3·n·S) · 8`` bytes, every stored scalar a double (the base indices
    too, as the paper would count them; the knot radii follow from k and are not stored).
    """
    S = len(blend_knots(kernel, n_knots))
    m = int(subset)
    return (int(width) * int(height) * (4 * m + 3) + 3 * int(n_bases) * S) * 8


def _smoothing(S: int) -> np.ndarray:
    """DᵀD for the second differences of S knot values (first differences for S = 2)."""
    if S < 2:
        return np.zeros((S, S))
    dd = np.diff(np.eye(S), min(2, S - 1), axis=0)
    return dd.T @ dd


def _inside_patterns(width: int, height: int, kernel: int) -> tuple[np.ndarray, np.ndarray]:
    """Which offsets of each texel stay in the sample, stored once per distinct pattern.

    The mask depends only on how close the texel is to each of the four edges (clipped at
    k // 2), so interior texels share one pattern. Returns ``pid`` (N,) and ``inside``
    (P, D) bool with ``inside[pid]`` the (N, D) mask of :func:`exit_index`.
    """
    r = kernel // 2
    ys, xs = np.divmod(np.arange(width * height), width)
    key = np.stack([np.minimum(xs, r), np.minimum(width - 1 - xs, r),
                    np.minimum(ys, r), np.minimum(height - 1 - ys, r)], axis=1)
    _, first, pid = np.unique(key, axis=0, return_index=True, return_inverse=True)
    return pid.ravel(), exit_index(width, height, kernel, first)[1]


def _nnls_offset(G: np.ndarray, h: np.ndarray, *, tol: float, n_iter_max: int
                 ) -> tuple[np.ndarray, int]:
    """min cᵀGc − 2hᵀc with c[..., 0] free and c[..., 1:] >= 0, batched over leading axes.

    Block principal pivoting (Kim and Park 2011, "Fast nonnegative matrix factorization: an
    active-set-like method and comparisons"), every problem at once: each iteration solves
    the unconstrained problem on each problem's passive set (one batched solve) and moves
    the variables that break the optimality conditions (a passive coefficient below zero,
    an active one whose gradient pulls it up) across, all of them while that lowers their
    number, else one (the rule that makes it terminate). A problem stops when none breaks
    them by more than ``tol`` (coefficients relative to its largest, gradients relative to
    its largest |h|), so the result is the exact minimizer up to round-off. Returns the
    coefficients and the iterations of the slowest problem (0: every unconstrained solution
    was feasible). On the standard jade (64 bases, 8 a texel) it replaced a coordinate
    descent that ran its 500 sweeps in 16 s without meeting its tolerance.
    """
    shape, q = h.shape, h.shape[-1]
    G2, h2 = G.reshape(-1, q, q), h.reshape(-1, q)
    c = np.linalg.solve(G2, h2[..., None])[..., 0]
    n = len(h2)
    passive = np.ones((n, q), dtype=bool)
    ninf, alpha = np.full(n, q + 1), np.full(n, 3)
    eye = np.eye(q)
    todo = np.arange(n)
    it = 0
    while todo.size:
        Pa, ca, Ga, ha = passive[todo], c[todo], G2[todo], h2[todo]
        y = np.einsum("bqr,br->bq", Ga, ca) - ha                       # half the gradient
        ctol = tol * np.maximum(np.abs(ca).max(axis=1, keepdims=True), 1e-300)
        ytol = tol * np.maximum(np.abs(ha).max(axis=1, keepdims=True), 1e-300)
        bad = np.where(Pa, ca < -ctol, y < -ytol)
        bad[:, 0] = False                                               # the free offset
        nbad = bad.sum(axis=1)
        left = nbad > 0
        if not left.any() or it == n_iter_max:
            break
        it += 1
        todo, Pa, Ga, ha, bad, nbad = (x[left] for x in (todo, Pa, Ga, ha, bad, nbad))
        fewer, a0 = nbad < ninf[todo], alpha[todo]
        block = fewer | (a0 >= 1)
        ninf[todo] = np.where(fewer, nbad, ninf[todo])
        alpha[todo] = np.where(fewer, 3, np.where(a0 >= 1, a0 - 1, a0))
        last = q - 1 - np.argmax(bad[:, ::-1], axis=1)                # the backup rule
        flip = np.where(block[:, None], bad, np.arange(q)[None] == last[:, None])
        Pa = Pa ^ flip
        M = np.where(Pa[:, :, None] & Pa[:, None, :], Ga, eye)
        cn = np.linalg.solve(M, np.where(Pa, ha, 0.0)[..., None])[..., 0]
        passive[todo], c[todo] = Pa, np.where(Pa, cn, 0.0)
    c[:, 1:] = np.maximum(c[:, 1:], 0.0)   # round-off (or n_iter_max reached): stay feasible
    return c.reshape(shape), it


def _select_exhaustive(beta: np.ndarray, tt: np.ndarray, Gam: np.ndarray, m: int,
                       ridge: np.ndarray) -> np.ndarray:
    """Best m-subset per texel over all C(n, m) subsets (the offset always in).

    ``beta`` (3, N, n+1) inner products of the targets with the atoms (atom 0 the constant),
    ``tt`` (N,) Σ_c |t|², ``Gam`` (3, n+1, n+1) the atoms' Gram matrices. The residual of a
    subset is Σ_c |t_c|² − β_cᵀ G_c⁻¹ β_c.
    """
    n = Gam.shape[-1] - 1
    best = np.full(beta.shape[1], np.inf)
    arg = np.zeros((beta.shape[1], m), dtype=np.int64)
    for comb in itertools.combinations(range(1, n + 1), m):
        idx = np.array((0, *comb))
        Gi = np.linalg.inv(Gam[:, idx][:, :, idx] + ridge[:, None, None] * np.eye(m + 1))
        bs = beta[:, :, idx]
        res = tt - np.einsum("cnq,cqr,cnr->n", bs, Gi, bs)
        better = res < best
        best = np.where(better, res, best)
        arg[better] = np.array(comb) - 1
    return arg


def _select_greedy(beta: np.ndarray, tt: np.ndarray, Gam: np.ndarray, m: int,
                   ridge: np.ndarray, n_candidates: int = 24) -> np.ndarray:
    """Forward selection of m bases per texel: each step adds the base that lowers the
    subset's residual (as in :func:`_select_exhaustive`) the most, among the texel's
    ``n_candidates`` bases that fit it best alone (so the cost does not grow with n)."""
    N, n = beta.shape[1], Gam.shape[-1] - 1
    # residual with the constant and one base b, for every b at once (2 x 2 solves)
    g00, g0b, gbb = Gam[:, 0, 0], Gam[:, 0, 1:], Gam[:, np.arange(1, n + 1), np.arange(1, n + 1)]
    det = g00[:, None] * gbb - g0b ** 2 + ridge[:, None] * (g00[:, None] + gbb)
    b0, bb = beta[:, :, :1], beta[:, :, 1:]
    fit1 = ((gbb[:, None] + ridge[:, None, None]) * b0 ** 2 - 2 * g0b[:, None] * b0 * bb
            + (g00[:, None, None] + ridge[:, None, None]) * bb ** 2) / det[:, None]
    T = max(min(n, n_candidates), m)
    cand = np.argsort(-fit1.sum(axis=0), axis=1)[:, :T] + 1                  # (N, T)
    sel = np.zeros((N, 0), dtype=np.int64)          # atom indices (1-based) chosen so far
    for j in range(m):
        best = np.full(N, np.inf)
        pick = cand[:, 0].copy()
        for t in range(T):
            b = cand[:, t]
            idx = np.concatenate([np.zeros((N, 1), np.int64), sel, b[:, None]], axis=1)
            taken = (sel == b[:, None]).any(axis=1)
            G = Gam[:, idx[:, :, None], idx[:, None, :]]                        # (3, N, q, q)
            G = G + ridge[:, None, None, None] * np.eye(j + 2)
            bs = np.take_along_axis(beta, np.broadcast_to(idx, (3, N, j + 2)), axis=2)
            sol = np.linalg.solve(G, bs[..., None])[..., 0]
            res = tt - np.einsum("cnq,cnq->n", bs, sol)
            better = (res < best) & ~taken
            best = np.where(better, res, best)
            pick = np.where(better, b, pick)
        sel = np.concatenate([sel, pick[:, None]], axis=1)
    return sel - 1


def blend_fit(data: ScatteringData, n_bases: int = 8, subset: int = 2, *, n_knots: int = 16,
              combine: str = "geometric", n_gauss_newton: int = 0, floor: float = 1e-9,
              smooth: float = 1e-6,
              tol: float = 1e-9, n_iter_max: int = 500, n_init: int = 2, rng: Any = 0
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
    r"""Fit the profile-blending representation.

    Parameters
    ----------
    data : ScatteringData
        Values of shape (3, N, D).
    n_bases : int
        n, the number of base profiles (each an RGB log-profile of r = |d|), 1 <= n <= N.
    subset : int
        m, the number of bases assigned to each texel, 1 <= m <= n.
    n_knots : int
        S, samples of each base log-profile (reduced to the number of distinct radii of a
        small kernel; see :func:`blend_knots`).
    combine : {'incident', 'geometric'}
        How the profiles of x_i and x_o = x_i + d make R'(x_i, d): 'geometric' (default)
        √(P_{x_i}(|d|) P_{x_o}(|d|)); 'incident' P_{x_i}(|d|).
    n_gauss_newton : int
        Gauss-Newton iterations of the per-texel refit in the data's units (0: keep the
        log-domain start).
    floor : float
        Radial profiles are raised to ``floor × max`` before the logarithm (a zero has
        none); a texel and channel without light gets that profile.
    smooth : float
        Weight, relative to the smallest positive diagonal entry of a texel's normal
        equations, of a second-difference penalty on its radial profile: it fills radii
        without data (e.g. behind a vein) by linear interpolation in the log and biases the
        others by about as much as its weight.
    tol, n_iter_max : float, int
        Tolerance of the optimality conditions of the non-negative weights (relative; see
        :func:`_nnls_offset`, block principal pivoting) and its iterations.
    n_init : int
        k-means restarts.
    rng : None, int or numpy Generator
        Seeds k-means (default 0: the same value gives the same model on the CPU, as
        :func:`gensss.fit`; None: unseeded).

    Returns
    -------
    bases : ndarray of shape (n, 3, S)
        log B_{b,c} at the knots, 0 at r = 0 and <= 0 elsewhere.
    index : ndarray of shape (N, m), int
        The bases assigned to each texel (the same for the three channels).
    weights : ndarray of shape (3, N, m)
        w_{x,c,j} >= 0.
    offset : ndarray of shape (3, N)
        a_{x,c}, the log-profile at r = 0 in the units of the data.
    info : dict
        Knots, subset search ('exhaustive' or 'greedy'), the pivoting iterations of the
        non-negative weights (``nnls_sweeps``), the
        RMSE of the radial fit (incident form) and any warnings k-means raised (recorded,
        not silenced).

    Notes
    -----
    The model, per colour channel c and texel x, with knots r_s and hat functions φ_s:

    .. math:: \log P_{x,c}(r) = a_{x,c} + \sum_{j<m} w_{x,c,j} \log B_{b_{x,j},c}(r),
              \qquad \log B_{b,c}(r) = \sum_s \ell_{b,c,s} \phi_s(r)

    and R'(x_i, d) = P_{x_i}(|d|) ('incident') or √(P_{x_i}(|d|) P_{x_i+d}(|d|))
    ('geometric'), 0 where x_i + d leaves the sample (the model knows where the sample
    ends, as SubEdit does; every data set is 0 there).

    Reconstructed from the abstract: a heterogeneous material is made of a few base
    materials, each with a base scattering profile, a function of the distance; a small
    subset of the bases is assigned to each surface position; the local profile is a
    linear combination of the assigned base profiles in log scale.

    Our choices (the abstract is silent on them):

    - base profile: a radial log-profile per channel tabulated at S knots
      (:func:`blend_knots`), linear in between (LinSSS, by the same authors, uses sums of
      radial Gaussians with shared widths; a tabulated log-profile is the more general
      shape at a shared cost of n·3·S doubles);
    - a per-texel, per-channel offset a besides the blend weights, so the bases carry
      shape only (log B = 0 at r = 0); weights non-negative, so that with log B <= 0
      every profile peaks at r = 0 and stays finite, P_x(r) <= e^{a_x}; the subset is
      shared by the channels (a texel's base materials), the weights are per channel;
      n = 8, m = 2 by default;
    - fit, all in the data's units (what the comparison's RMSE measures): (1) per texel
      and channel the radial profile p_x at the knots that fits R' best by least squares
      over the valid entries, zeros included (a vein lowers the ring means; a floored log
      of a zero would not), M_x = Φᵀ diag(valid) Φ its metric, a small second-difference
      penalty (``smooth``) for knots without data; (2) bases: k-means (scikit-learn,
      ``n_init`` restarts, on at most max(10^4, 32 n) texels drawn from ``rng``, every
      texel then assigned to its nearest centre) of the shapes log p_x − log p_x(0), the
      three channels together, each knot weighted by its mean Gauss-Newton weight
      M_ss p_s²; the cluster means over all texels, clipped at 0, are the bases; (3) each
      texel's subset: the m bases whose span with the constant fits log p_x best in that
      weighting, over all C(n, m) subsets when there are at most 512, else by forward
      selection among the 24 bases that fit the texel best alone; (4) per texel and
      channel a, w by non-negative least squares (block principal pivoting, a free) on
      log p_x with the weights p M_x p (the Gauss-Newton step from log p), then
      ``n_gauss_newton`` Gauss-Newton steps on (p − e^L)ᵀ M_x (p − e^L);
    - incident and exit point: the fit is the incident form's. On the smoke-scale
      materials (32 × 32, k = 11, n = 8, m = 2) the geometric mean of the two texels'
      profiles reconstructs better than the incident profile alone (RMSE chessboard 4×4
      7.5e-4 vs 1.37e-3, blue wax 4.1e-5 vs 9.8e-5, veined marble 1.68e-3 vs 2.36e-3,
      jade 2.4e-4 vs 3.8e-4), so 'geometric' is the default; Gauss-Newton steps improve
      the incident form by < 1 % and worsen the geometric one by 1-3 %, so the default is 0;
    - zeros where x_o leaves the sample are not data: the model gives 0 there (it knows
      the sample's extent, as SubEdit does). Blocked light inside the sample (a vein) it
      cannot reproduce: a radial profile leaks across.

    Limits seen on our data: the accuracy is bounded by the best radial profile per texel
    and saturates at a few bases; and since the weights are fitted for the incident form,
    the geometric reconstruction is not monotone in the size (smoke yellow wax: RMSE
    1.0e-5 with n = 8, m = 1, 3.0e-5 with n = 32, m = 5). A fit of the coupled geometric
    problem (as SubEdit's) would remove the second.

    The data are divided by their maximum first and the log of it added to the offsets,
    so the model scales with the data. Storage: :func:`blend_bytes`.
    """
    from sklearn.cluster import KMeans

    who = "blend_fit"
    data = check_data(data, who)
    N, D, k = data.n_texels, data.n_offsets, data.kernel
    n_bases = check_int("n_bases", n_bases, who, hi=N,
                        hi_why=f" (the number of texels N = {N}: a base is a cluster of "
                               "texels)")
    m = check_int("subset", subset, who, hi=n_bases,
                  hi_why=f" (a texel's subset is drawn from the n_bases = {n_bases} bases)")
    S_req = check_int("n_knots", n_knots, who)
    n_init = check_int("n_init", n_init, who)
    n_iter_max = check_int("n_iter_max", n_iter_max, who)
    n_gn = check_int("n_gauss_newton", n_gauss_newton, who, lo=0)
    floor = check_float("floor", floor, who)
    smooth = check_float("smooth", smooth, who, strict=False)
    tol = check_float("tol", tol, who, strict=False)
    if combine not in COMBINE:
        raise ValueError(f"{who}: combine must be one of {', '.join(map(repr, COMBINE))}, "
                         f"got {combine!r}")
    gen = np.random.default_rng(rng)
    stamps = [time.perf_counter()]
    knots = blend_knots(k, S_req)
    S = len(knots)
    Phi = _hat_basis(k, knots)                                          # (D, S)
    PP = np.einsum("ds,dt->dst", Phi, Phi).reshape(D, S * S)
    reg = _smoothing(S)
    v = data.values                      # read in row blocks: no float64 copy of the data
    scale = float(np.max(v))
    if not scale > 0:
        scale = 1.0
    pid, inside = _inside_patterns(data.width, data.height, k)

    # (1) per texel the radial profile p (3, N, S) that fits R' best (least squares in the
    # data's units, zeros included) and its metric M_x = Φᵀ diag(valid) Φ (N, S, S)
    Mx = (inside.astype(np.float64) @ PP).reshape(-1, S, S)[pid]
    dg = np.einsum("nss->ns", Mx)
    dpos = np.where(dg > 0, dg, np.inf).min(axis=1)
    dpos = np.where(np.isfinite(dpos), dpos, 1.0)
    A = Mx + (smooth * dpos)[:, None, None] * reg + (1e-12 * dpos)[:, None, None] * np.eye(S)
    # Φᵀ R' in the data's own precision (float32 data: ~1e-7 relative, far below any
    # model error here) saves a float64 copy of the data and half the memory traffic
    # (float64 for float32 data near float32's top: its sums overflowed at 2.5e38, and
    # k-means then failed on "Input X contains NaN")
    dt = np.float32 if v.dtype == np.float32 and scale < 1e30 else np.float64
    Phi_d = Phi.astype(dt)
    rhs = np.empty((3, N, S))
    for s0 in range(0, N, _CHUNK):
        blk = np.asarray(v[:, s0:s0 + _CHUNK])
        blk = blk * inside[pid[s0:s0 + _CHUNK]].astype(dt)[None]
        rhs[:, s0:s0 + _CHUNK] = blk @ Phi_d
    rhs /= scale
    prof = np.einsum("nst,cnt->cns", np.linalg.inv(A), rhs)
    empty = (prof.max(axis=2) <= floor)                                 # (3, N): no light
    p = np.maximum(prof, floor)
    lam = np.log(p)

    stamps.append(time.perf_counter())
    # (2) bases: k-means of the shapes λ − λ(0), the channels together, each knot weighted
    # by the mean over texels of its Gauss-Newton weight M_ss p_s² (data-space error)
    wbar = np.einsum("ns,cns->cs", dg, np.where(empty[..., None], 0.0, prof) ** 2) / N
    sq = np.sqrt(np.maximum(wbar, 0.0)) + 1e-300                        # (3, S)
    shape = lam - lam[..., :1]
    feats = np.moveaxis(shape * sq[:, None], 0, 1).reshape(N, 3 * S)
    live = ~empty.all(axis=0)
    caught: list[str] = []
    bases = np.zeros((n_bases, 3, S))
    labels = np.zeros(N, dtype=np.int64)
    inertia = 0.0
    if live.sum() >= n_bases:
        rows_live = np.flatnonzero(live)
        # k-means on at most max(_KMEANS_ROWS, 32 n) texels drawn from rng, then every texel
        # assigned to its nearest centre: Lloyd's iterations cost N·n per step, and the
        # centres of 10^4 texels are as good as those of all of them for a few hundred
        n_fit = max(_KMEANS_ROWS, 32 * n_bases)
        sub = (rows_live if len(rows_live) <= n_fit
               else np.sort(gen.choice(rows_live, n_fit, replace=False)))
        with warnings.catch_warnings(record=True) as wlist:
            # Fewer distinct shapes than bases (k = 1, a homogeneous sample) makes k-means
            # warn and return duplicate centres: a valid, wasteful model; record it.
            warnings.simplefilter("always")
            km = KMeans(n_clusters=n_bases, n_init=n_init, random_state=seed_from(gen))
            km.fit(feats[sub])
            labels[live] = km.predict(feats[live])
            inertia = float(km.inertia_)
        caught += [f"{w.category.__name__}: {w.message}" for w in wlist]
        for c in range(n_bases):
            sel = live & (labels == c)
            if sel.any():
                bases[c] = shape[:, sel].mean(axis=1)
    bases = np.minimum(bases, 0.0)
    bases[..., 0] = 0.0

    stamps.append(time.perf_counter())
    # (3) subsets in the same diagonal metric: atoms 0 (the constant) and 1..n (the bases)
    atoms = np.concatenate([np.broadcast_to(np.ones(S), (1, 3, S)), bases], axis=0)
    At = np.moveaxis(atoms, 1, 0) * sq[:, None]                         # (3, n+1, S)
    Gam = np.einsum("cas,cbs->cab", At, At)
    ridge = 1e-10 * np.maximum(np.einsum("caa->c", Gam) / (n_bases + 1), 1e-300)
    t = lam * sq[:, None]                                               # (3, N, S)
    beta = np.einsum("cns,cas->cna", t, At)
    tt = np.einsum("cns,cns->n", t, t)
    n_combos = math.comb(n_bases, m)
    if n_combos <= _MAX_COMBOS:
        index, search = _select_exhaustive(beta, tt, Gam, m, ridge), "exhaustive"
    else:
        index, search = _select_greedy(beta, tt, Gam, m, ridge), "greedy"

    stamps.append(time.perf_counter())
    # (4) offsets and non-negative weights per texel and channel: Gauss-Newton on the
    # data-space error (p − e^L)ᵀ M_x (p − e^L), started from the log-domain fit with
    # weights p (the first Gauss-Newton step from L = log p); a step is kept only where it
    # lowers the error
    idx = np.concatenate([np.zeros((N, 1), np.int64), index + 1], axis=1)
    Ax = np.moveaxis(atoms[idx], 2, 0)                                  # (3, N, m+1, S)

    def objective(L: np.ndarray) -> np.ndarray:
        r = p - np.exp(L)
        return np.einsum("cns,nst,cnt->cn", r, Mx, r)

    def step(L0: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, int]:
        e0 = np.exp(L0)
        T = (Ax * e0[:, :, None, :]) @ Mx[None] * e0[:, :, None, :]    # (3, N, m+1, S)
        G = T @ np.swapaxes(Ax, 2, 3)
        h = (T @ target[..., None])[..., 0]
        gd = np.einsum("cnqq->cn", G) / (m + 1)
        G = G + (1e-12 * gd + (gd <= 0))[..., None, None] * np.eye(m + 1)
        return _nnls_offset(G, h, tol=tol, n_iter_max=n_iter_max)

    coef, sweeps = step(lam, lam)
    L = np.einsum("cnq,cnqs->cns", coef, Ax)
    err = objective(L)
    for _ in range(n_gn):
        e0 = np.exp(L)
        c_new, it = step(L, L + (p - e0) / np.maximum(e0, 1e-300))
        sweeps = max(sweeps, it)
        L_new = np.einsum("cnq,cnqs->cns", c_new, Ax)
        err_new = objective(L_new)
        better = err_new < err
        coef = np.where(better[..., None], c_new, coef)
        L = np.where(better[..., None], L_new, L)
        err = np.where(better, err_new, err)
        if not better.any():
            break
    offset = coef[..., 0].copy()
    weights = coef[..., 1:].copy()
    offset[empty] = np.log(floor)
    weights[empty] = 0.0
    offset += np.log(scale)
    stamps.append(time.perf_counter())
    info = {"seconds": dict(zip(("profiles", "bases", "subsets", "weights"),
                                np.diff(stamps).round(3).tolist(), strict=True)),
            "knots": knots.tolist(), "combine": combine, "subset_search": search,
            "n_subsets": n_combos, "nnls_sweeps": int(sweeps), "kmeans_inertia": inertia,
            "warnings": caught, "floor": floor, "smooth": smooth,
            "radial_rmse": float(np.sqrt(np.maximum(err, 0).sum() / (3 * N * D))) * scale}
    return bases, index, weights, offset, info


class BlendModel(BaseRepresentation):
    """Profile blending; see :func:`blend_fit`.

    ``reconstruct`` is exp(L_{x_i}(|d|)) ('incident') or exp((L_{x_i}(|d|) + L_{x_i+d}(|d|))
    / 2) ('geometric') where x_i + d lies in the sample and 0 where it does not; positive
    and finite everywhere else.
    """

    kind = "blend"
    format_version = 1

    def __init__(self, bases: np.ndarray, index: np.ndarray, weights: np.ndarray,
                 offset: np.ndarray, *, width: int, height: int, kernel: int,
                 combine: str = "geometric", name: str = "", fit_seconds: float = 0.0,
                 info: dict | None = None) -> None:
        self.bases = np.asarray(bases, dtype=np.float64)
        self.index = np.asarray(index, dtype=np.int64)
        self.weights = np.asarray(weights, dtype=np.float64)
        self.offset = np.asarray(offset, dtype=np.float64)
        self.width, self.height, self.kernel = int(width), int(height), int(kernel)
        if combine not in COMBINE:
            raise ValueError(f"BlendModel: combine must be one of {COMBINE}, got {combine!r}")
        self.combine = combine
        n = self.n_texels
        if self.bases.ndim != 3 or self.bases.shape[1] != 3 or self.index.ndim != 2:
            raise ValueError(f"BlendModel: bases must have shape (n, 3, S) and index (N, m), "
                             f"got {self.bases.shape}, {self.index.shape}")
        nb, _, S = self.bases.shape
        m = self.index.shape[1]
        if (self.index.shape[0] != n or self.weights.shape != (3, n, m)
                or self.offset.shape != (3, n)):
            raise ValueError(f"BlendModel: shapes index {self.index.shape}, weights "
                             f"{self.weights.shape}, offset {self.offset.shape} do not fit "
                             f"N = {n}, m = {m}")
        if n and (self.index.min() < 0 or self.index.max() >= nb):
            raise ValueError(f"BlendModel: index must lie in [0, {nb})")
        self.knots = blend_knots(self.kernel, S)
        if len(self.knots) != S:
            raise ValueError(f"BlendModel: S = {S} samples do not fit kernel {self.kernel}")
        self._phi = _hat_basis(self.kernel, self.knots)
        self.name, self.fit_seconds = name, float(fit_seconds)
        self.info = dict(info or {})

    @property
    def n_bases(self) -> int:
        return self.bases.shape[0]

    @property
    def subset(self) -> int:
        return self.index.shape[1]

    @property
    def n_knots(self) -> int:
        return self.bases.shape[2]

    def log_profiles(self, rows: Any = None) -> np.ndarray:
        """L_{x,c} at the knots, (3, n_rows, S), in the units of the data."""
        r = check_rows(rows, self.n_texels)
        B = np.moveaxis(self.bases[self.index[r]], 2, 0)                # (3, n, m, S)
        return self.offset[:, r, None] + np.einsum("cnm,cnms->cns", self.weights[:, r], B)

    def reconstruct(self, rows: Any = None) -> np.ndarray:
        r = check_rows(rows, self.n_texels)
        out = np.zeros((3, len(r), self.n_offsets))
        # Every texel's profile once (N·m·S): an exit texel's is then gathered, not blended
        # again for each of the D offsets that reach it (14 % of the cold book's CPU time).
        L = self.log_profiles() if self.combine == "geometric" else None
        for s in range(0, len(r), _RCHUNK):
            rr = r[s:s + _RCHUNK]
            o, ok = exit_index(self.width, self.height, self.kernel, rr)
            Li = (L[:, rr] if L is not None else self.log_profiles(rr)) @ self._phi.T
            if self.combine == "geometric":
                Lo = np.einsum("cnds,ds->cnd", L[:, o], self._phi)
                Li = 0.5 * (Li + Lo)
            out[:, s:s + _RCHUNK] = np.where(ok, np.exp(np.where(ok, Li, 0.0)), 0.0)
        return out

    def storage_bytes(self) -> int:
        return blend_bytes(self.width, self.height, self.kernel, self.n_bases, self.subset,
                           self.n_knots)

    def transport(self, E: np.ndarray, *, area: np.ndarray | None = None, device: Any = None,
                  dtype: Any = None) -> np.ndarray:
        """Exitance per texel from irradiance per texel, ring by ring; (3, H, W) float64.

        ``B_o = (1/A_o) Σ_d Φ_{o−d} R'(o − d, d)`` with Φ = E·A (``area`` None: all 1; a
        texel of zero area gives 0), the sum over the offsets whose x_i = o − d lies on the
        sample. R' depends on d only through ρ = |d| and the two texels' profiles there, so
        for each distinct radius ρ: u_ρ(x) = e^{L_x(ρ)/2} ('geometric'; e^{L_x(ρ)} and no
        exit factor for 'incident'), and ``B_o = Σ_ρ u_ρ(o) Σ_{|d|=ρ} (Φ u_ρ)(o − d)``: one
        shifted add per offset, D in all, with no (N, D) array (``device`` and ``dtype``
        are accepted for the transport protocol and unused: numpy float64).
        """
        W, H, k = self.width, self.height, self.kernel
        E = np.asarray(E, dtype=np.float64)
        if E.shape != (3, H, W):
            raise ValueError(f"transport: E must have shape (3, {H}, {W}), got {E.shape}")
        A = np.ones((H, W)) if area is None else np.asarray(area, dtype=np.float64)
        if A.shape != (H, W):
            raise ValueError(f"transport: area must have shape ({H}, {W}), got {A.shape}")
        phi = (E * A[None]).reshape(3, H * W)
        L = self.log_profiles()                                         # (3, N, S)
        d = offsets(k)
        rad = np.round(np.hypot(d[:, 0], d[:, 1]), 9)
        rho, ring = np.unique(rad, return_inverse=True)
        hat = _hat_basis(k, self.knots)                                 # (D, S)
        first = np.array([np.flatnonzero(ring == j)[0] for j in range(len(rho))])
        h = k // 2
        out = np.zeros((3, H, W))
        pad = np.zeros((3, H + 2 * h, W + 2 * h))
        for j in range(len(rho)):
            Lr = L @ hat[first[j]]                                      # (3, N) at ρ_j
            u = np.exp(0.5 * Lr if self.combine == "geometric" else Lr)
            pad[:, h:h + H, h:h + W] = (phi * u).reshape(3, H, W)
            acc = np.zeros((3, H, W))
            for dy, dx in d[ring == j]:                                 # x_i = o − d
                acc += pad[:, h - dy:h - dy + H, h - dx:h - dx + W]
            out += acc * (u.reshape(3, H, W) if self.combine == "geometric" else 1.0)
        return np.divide(out, A[None], out=np.zeros_like(out), where=A[None] > 0)

    def _arrays(self) -> dict[str, np.ndarray]:
        return {"bases": self.bases, "index": self.index, "weights": self.weights,
                "offset": self.offset}

    def _params(self) -> dict:
        return {"n_bases": self.n_bases, "subset": self.subset, "n_knots": self.n_knots,
                "combine": self.combine, "info": self.info}

    @classmethod
    def _from_file(cls, header: dict, arrays: dict[str, np.ndarray]) -> BlendModel:
        p = header["params"]
        return cls(arrays["bases"], arrays["index"], arrays["weights"], arrays["offset"],
                   width=header["width"], height=header["height"], kernel=header["kernel"],
                   combine=p["combine"], info=p.get("info"))


def fit_blend(data: ScatteringData, n_bases: int = 8, subset: int = 2, **kw: Any
              ) -> BlendModel:
    """Fit a :class:`BlendModel`; keywords go to :func:`blend_fit`; records ``fit_seconds``."""
    import sklearn.cluster  # noqa: F401  (imported before the clock: see gensss.baselines)
    t0 = time.perf_counter()
    bases, index, weights, offset, info = blend_fit(data, n_bases, subset, **kw)
    return BlendModel(bases, index, weights, offset, width=data.width, height=data.height,
                      kernel=data.kernel, combine=info["combine"], name=data.name,
                      fit_seconds=time.perf_counter() - t0, info=info)._of(data)
