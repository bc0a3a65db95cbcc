"""The GenSSS fit: GA transformation search with rank-1 fitness, then K rounds per channel.

Per colour channel the GA searches the genes of the chosen transformation; the fitness of a
chromosome is the RMSE, in the original domain, between the data and the inverse-transformed
rank-1 reconstruction of the transformed data (the paper's Sect. 4.1-4.3). Then the K terms
are fitted in the transformed domain on all rows.

Fast path (what makes a day-long MATLAB run take minutes):

- the whole population is scored at once: the transformed matrices of a chunk of members
  are a (P, n, D) tensor and their rank-1 SVDs a batched power iteration warm-started from
  the previous generation's best right vector;
- the search runs on a random subsample of rows (``search_rows``); the final fit always
  uses every row;
- the fitness is the RMSE divided by the RMS of the channel (a relative RMSE), so it means
  the same at every data scale; the GA's stall test is relative to the fitness's own scale
  (:mod:`gensss.ga`), so data the rank-1 term fits almost exactly (fitness 1e-7) are
  searched as carefully as any other;
- the search computes in float32 unless the data leave float32's normal range
  (:func:`search_dtype`); for a max-normalized transformation it first divides the data
  by a power of two near the channel maximum (exact), so data at any scale of float64's
  range are searched on the same numbers; a search that never finds a finite fitness warns.

The GA's optimum is snapped to the identity where it moves no normalized value by more
than 1e-6 of the channel maximum (:meth:`gensss.transforms.Transform.snap`; the GA's own
genes stay in ``model.ga``, with ``snapped``): the same model to that tolerance, and one a
renderer transports with K convolutions instead of evaluating it at every offset.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
import torch

from . import ga as _ga
from . import transforms
from .data import ScatteringData, is_int
from .factor import rank1_batched, rank1_terms
from .metrics import rmse
from .model import GenSSSModel
from .runtime import as_tensor, mul_pow2, threads_for

__all__ = ["fit", "TransformMisfit", "channel_max", "make_fitness", "DEFAULT_SEARCH_ROWS",
           "check_device", "search_dtype"]

DEFAULT_SEARCH_ROWS = 1024
_CHUNK_ELEMS = 1 << 25  # elements of one (members, rows, D) tensor in the batched fitness


def _check_data(data: Any) -> ScatteringData:
    if not isinstance(data, ScatteringData):
        raise TypeError(f"data must be a gensss.ScatteringData, got {type(data).__name__}; "
                        "wrap arrays with gs.ScatteringData(values, width=, height=, kernel=)")
    return data


def check_device(device: Any) -> torch.device:
    """The torch device ``device`` names (None: the CPU), checked before any work is done.

    Raises ``ValueError`` with a sentence for a name torch does not know, and for a CUDA or
    MPS device this torch build or machine does not have (a CPU-only torch, a GPU index past
    the number of GPUs).
    """
    if device is None:
        return torch.device("cpu")
    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError, ValueError):
        raise ValueError(f"device {device!r} is not a torch device name; use cpu, cuda, "
                         "cuda:N or mps") from None
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            build = ("a CPU-only build" if torch.version.cuda is None
                     else f"built for CUDA {torch.version.cuda}, but no GPU is visible")
            raise ValueError(f"device {str(device)!r}: this torch {torch.__version__} is "
                             f"{build}; use the CPU (leave the device out) or install a "
                             "CUDA build of torch")
        n = torch.cuda.device_count()
        if dev.index is not None and dev.index >= n:
            raise ValueError(f"device {str(device)!r}: this machine has {n} CUDA device(s), "
                             f"cuda:0..cuda:{n - 1}")
    elif dev.type == "mps":
        if not (hasattr(torch.backends, "mps") and torch.backends.mps.is_available()):
            raise ValueError(f"device {str(device)!r}: MPS is not available here; use the CPU")
    elif dev.type != "cpu":
        raise ValueError(f"device {str(device)!r}: gensss runs on cpu, cuda or mps, not "
                         f"{dev.type}")
    return dev


_GA_OPTIONS = ("population_size", "elite_count", "crossover_fraction", "max_generations",
               "max_stall_generations", "function_tolerance", "initial_population")


def _check_ga_options(opts: Any) -> dict:
    if opts is None:
        return {}
    if not isinstance(opts, dict):
        raise TypeError(f"ga_options must be a dict of gensss.ga.minimize options, got "
                        f"{type(opts).__name__}")
    bad = sorted(set(opts) - set(_GA_OPTIONS))
    if bad:
        raise ValueError(f"ga_options: unknown option(s) {', '.join(map(repr, bad))}; the "
                         f"options are {', '.join(_GA_OPTIONS)}")
    return dict(opts)


def search_dtype(values: np.ndarray, scales: np.ndarray | None = None) -> torch.dtype:
    """float32, the search's default, unless the values it would see leave float32's normal
    range; then float64.

    ``values`` (C, n, D) are the search rows of the C channels searched together; with
    ``scales`` (C,) (max-normalized transformations) the search sees ``values / scale`` per
    channel. float32 is used when every non-zero magnitude lies in
    [finfo(float32).tiny, sqrt(finfo(float32).max)] (about 1.2e-38 .. 1.8e19): below it
    values become subnormal or 0 (and ``R^alpha`` of them, large for small alpha, is lost);
    above it the sums of squares of the rank-1 power iteration overflow to inf and every
    candidate scores inf.
    """
    f32 = np.finfo(np.float32)
    top = math.sqrt(float(f32.max))
    for c in range(values.shape[0]):
        a = np.abs(np.asarray(values[c], dtype=np.float64))
        if scales is not None and float(scales[c]) > 0:
            a = a / float(scales[c])
        nz = a[a > 0]
        if nz.size and (nz.min() < f32.tiny or nz.max() > top):
            return torch.float64
    return torch.float32


def channel_max(values: np.ndarray) -> np.ndarray:
    """Per-channel maximum, (3,), read in row blocks (memory-mapped data stays on disk)."""
    out = np.zeros(3)
    step = max(1, (1 << 24) // values.shape[2])
    for c in range(3):
        m = 0.0
        for s in range(0, values.shape[1], step):
            m = max(m, float(np.max(values[c, s:s + step])))
        out[c] = m
    return out


def _to_unit_scale(A: torch.Tensor, scales: np.ndarray) -> tuple[torch.Tensor, np.ndarray]:
    """``A`` and the channel maxima divided by one power of two near the largest maximum.

    A max-normalized transformation sees only A / max and the fitness is relative, so a
    common factor changes neither; a power of two divides exactly, so the search sees the
    same numbers at every data scale, bit for bit, and the cast to float32 that follows
    neither overflows (raw data above 3.4e38, where every fitness was inf) nor flushes to 0
    (below 1.2e-38), which :func:`search_dtype` (deciding on A / max) assumes.
    """
    top = float(scales.max()) if scales.size else 0.0
    if not 0 < top < math.inf:
        return A, scales
    e = -math.frexp(top)[1]
    if e == 0:
        return A, scales
    return mul_pow2(A, e), np.ldexp(scales, e)  # one copy; the caller's A is kept


def make_fitness(A: torch.Tensor, transform: transforms.Transform, radius: np.ndarray,
                 scales: np.ndarray, *, chunk_elems: int = _CHUNK_ELEMS, tol: float = 1e-6,
                 dtype: torch.dtype = torch.float32, fast: bool = True):
    """The GA's fitness for channels ``A`` of shape (C, n, D) (C = 1 per channel, 3 shared).

    Returns ``fun(pop) -> (P,)``: the relative rank-1 RMSE in the original domain, over all
    C channels together. ``fun.state`` keeps the warm-start vectors, the number of
    individuals scored, the power iterations of the last call (``iterations``), which
    kernel runs (``kernel``: ``"power"`` or ``"generic"``) and, for the power kernel, how
    many columns it evaluated densely because the clip at the channel maximum could act
    (``clip_cols``, cumulative).

    The search computes in float32 (``dtype``) by default whatever the data's dtype: the
    fitness only ranks chromosomes, float32 resolves relative RMSE differences far below the
    GA's 1e-6 stall tolerance, and it halves the bytes every pass moves. Sums of squares
    accumulate in float64. :func:`fit` passes float64 when the data leave float32's normal
    range (:func:`search_dtype`).

    ``fast=True`` picks the specialised kernel of the normalized power transformations
    (IDs 10 and 14 in the power reading) on non-negative data: :func:`_power_kernel`.
    Otherwise (and with ``fast=False``, the oracle the tests compare it with) every member's
    transform, rank-1 product and inverse are formed elementwise.
    """
    if transform.normalized:
        A, scales = _to_unit_scale(A, np.asarray(scales, dtype=np.float64))
    A = A.to(dtype)
    C, n, D = A.shape
    r = torch.as_tensor(radius, dtype=A.dtype, device=A.device)
    # Errors and the channels' RMS in units of their maximum: squares of values near the top
    # of the float64 range overflowed, and those of data below 1e-154 underflowed to 0 (the
    # fitness of every member was then 0, "a perfect fit", and the GA chose at random)
    amax = float(A.abs().max()) if A.numel() else 0.0
    amax = amax if 0 < amax < math.inf else 1.0
    ss = torch.stack([((A[c].to(torch.float64) / amax) ** 2).sum() for c in range(C)])
    denom = float(torch.sqrt(ss.sum() / (C * n * D)))
    denom = denom if 0 < denom < math.inf else 1.0
    state = {"v": [None] * C, "evaluations": 0, "iterations": 0, "kernel": "generic"}
    per = max(1, chunk_elems // max(1, n * D))
    use_power = (fast and transform.op == "pow" and transform.normalized
                 and transform.per_channel and bool((A >= 0).all()))
    if use_power:
        state["kernel"] = "power"
        kern = [_power_kernel(A[c], transform, r, scales[c]) for c in range(C)]

    def fun(pop: np.ndarray) -> np.ndarray:
        state["iterations"] = 0
        with threads_for(min(per, len(pop)) * n * D):
            return _fun(pop)

    def _fun(pop: np.ndarray) -> np.ndarray:
        P = len(pop)
        sse = np.zeros(P)
        for c in range(C):
            for s in range(0, P, per):
                g = pop[s:s + per]
                if use_power:  # (on data of maximum 1: amax is 1 up to round-off)
                    part, v = kern[c](g, state["v"][c], tol, state)
                    part = part / amax ** 2
                else:
                    part, v = _generic_sse(A[c], transform, g, r, scales[c], state["v"][c],
                                           tol, state, amax)
                sse[s:s + per] += part
                best = int(np.argmin(sse[s:s + per])) if C == 1 else 0
                state["v"][c] = v[best].clone()
        state["evaluations"] += P
        with np.errstate(over="ignore", invalid="ignore"):  # inf / nan: the GA's +inf
            rmse = np.sqrt(sse / (C * n * D))
            return rmse / denom

    fun.state = state
    return fun


def _generic_sse(A, transform, g, r, scale, v0, tol, state, unit=1.0):
    """Sums of squared errors of members ``g`` on one channel, formed elementwise, in units
    of ``unit`` (the data's maximum: no overflow or underflow of the squares)."""
    T = transform.forward(A, g, radius=r, scale=scale)
    u, sig, v = rank1_batched(T, v0, tol=tol, info=state)
    R1 = (u * sig[:, None]).to(A.dtype).unsqueeze(2) * v.to(A.dtype).unsqueeze(1)
    del T
    back = transform.inverse(R1, g, radius=r, scale=scale, aligned=True)
    del R1
    diff = back - A
    sse = ((diff.to(torch.float64) / unit) ** 2).sum((1, 2)).cpu().numpy()
    return sse, v


def _power_kernel(A: torch.Tensor, transform: transforms.Transform, r: torch.Tensor,
                  scale: float):
    """The fitness of a normalized power transformation (T = Â^α where |d| <= range, Â
    elsewhere; Â = A / max) on one non-negative channel, in three elementwise passes per
    member plus the power iteration.

    - **Transform**: with L = ln Â computed once, Â^α = exp(α L) and Â = exp(1 · L), so the
      whole population's T is ``exp(E * L)`` with E = α inside the range and 1 outside: one
      broadcast multiply, an in-place clamp and an in-place exp, no ``where``. The clamp is
      at ln(1e4 tiny) (T >= 1.2e-34 in float32 instead of exact zeros: irrelevant to a rank-1
      fit of values up to 1, and it keeps exp and the products off their slow paths for
      underflow and denormals).
    - **Error without forming the reconstruction**: the inverse of the rank-1 term
      x_ij = σ u_i v_j is y_ij = min(max(x_ij, 0), 1)^(1/α) inside and min(max(x_ij, 0), 1)
      outside. Without the clip at 1 this is separable: max(a_i b_j, 0) = Σ_k a_k,i b_k,j
      over four parts k (inside/outside × positive/negative), with a = sign(u)(σ|u|)^(1/α),
      b = sign(v)|v|^(1/α) inside (a = σu, b = v outside) split into positive and negative
      parts; every column j carries one part's b. The columns where the clip can act for
      some row (b_j · max_i a_i > 1; near the peak, few) are evaluated densely, exactly as
      the generic path does; on all other columns every y_ij <= 1 and
      ||Z − Â||² = ||Z||² − 2⟨Z, Â⟩ + ||Â||², with ||Z||² a product of vector norms and
      ⟨Z, Â⟩ = Σ_k a_kᵀ(Â b_k): one float64 product of Â with the b vectors of the whole
      population. a and b are rescaled by max a in these sums so that nothing overflows
      (a reaches 1e200 for α = 0.02).

    Float64 throughout the error (the expansion cancels ||Â||² against ⟨Z, Â⟩, about 1e3
    times the error); a member whose error it leaves below 1e-10 of ||Â||² (a near-perfect
    fit, or an entry far above the rest) is scored densely instead. Equals the generic path
    to round-off (tests/test_fit.py).
    """
    s = float(scale) if float(scale) > 0 else 1.0
    Ah = A / s
    L = torch.log(Ah)                                      # -inf at 0, clamped below
    A64 = Ah.to(torch.float64)
    A64T = A64.T.contiguous()                              # (D, n): clip columns as rows
    col2 = (A64 * A64).sum(0)                              # (D,) squared column norms
    # exp(lo_exp) = 1e4 x tiny, not 0: exp below ln(tiny) and denormals in the products
    # of the power iteration take a 10-40x slower path on the CPU (measured)
    lo_exp = math.log(torch.finfo(A.dtype).tiny) + math.log(1e4)
    tot2 = float(col2.sum())
    ranged = transform.ranged
    buf = {"T": None}

    def kern(g: np.ndarray, v0, tol: float, state: dict):
        P = len(g)
        g = torch.as_tensor(np.asarray(g, dtype=np.float64), device=A.device)
        alpha = g[:, 0]
        if ranged:
            inside = r.to(torch.float64)[None, :] <= g[:, 1:2]          # (P, D)
        else:
            inside = torch.ones((P, r.shape[-1]), dtype=torch.bool, device=A.device)
        E = torch.where(inside, alpha[:, None], 1.0).to(A.dtype)
        if buf["T"] is None or buf["T"].shape[0] < P:  # reused: fresh pages cost a pass
            buf["T"] = torch.empty((P,) + tuple(L.shape), dtype=L.dtype, device=L.device)
        T = torch.mul(L, E.unsqueeze(1), out=buf["T"][:P])             # (P, n, D)
        T.clamp_(min=lo_exp).exp_()
        u, sig, v = rank1_batched(T, v0, tol=tol, info=state)
        with threads_for(0):  # vectors and one small GEMM: one thread beats two here
            sse = _power_error(u, sig, v, alpha, inside, state)
        return (s * s) * sse.cpu().numpy(), v

    def _power_error(u, sig, v, alpha, inside, state):
        P = len(alpha)
        inv = (1.0 / alpha)[:, None]
        su = sig[:, None] * u                                           # (P, n)
        a_in = torch.sign(u) * torch.exp(torch.log(su.abs()) * inv)
        b_in = torch.where(inside, torch.sign(v) * torch.exp(torch.log(v.abs()) * inv), 0.0)
        b_out = torch.where(inside, 0.0, v)
        a4 = torch.stack([torch.relu(a_in), torch.relu(-a_in), torch.relu(su),
                          torch.relu(-su)], 1)                          # (P, 4, n)
        b4 = torch.stack([torch.relu(b_in), torch.relu(-b_in), torch.relu(b_out),
                          torch.relu(-b_out)], 1)                       # (P, 4, D)
        amax = a4.amax(2, keepdim=True)                                 # (P, 4, 1)
        amax = torch.where(amax > 0, amax, 1.0)
        # the clip can act in column j iff its part's b_j * max_i a_i > 1
        clip = ((b4 * amax) > 1.0).any(1)                               # (P, D)
        an = a4 / amax                                                  # <= 1
        bn = torch.where(clip[:, None, :], 0.0, b4 * amax)              # <= 1 off the clip
        M = (A64 @ bn.reshape(P * 4, -1).T).T.reshape(P, 4, -1)         # (P, 4, n)
        z2 = ((an * an).sum(2) * (bn * bn).sum(2)).sum(1)
        za = (an * M).sum((1, 2))
        rest = tot2 - (clip * col2).sum(1)
        part = z2 - 2 * za + rest
        sse = torch.clamp(part, min=0.0)
        # Below 1e-10 of ||Â||² the expansion's cancellation leaves round-off only (a spike
        # 1e12 above the rest made every member score 0, and the GA chose at random): such
        # members are scored densely, as the generic path does (rare: a near-perfect fit).
        dense = torch.nonzero(part <= 1e-10 * torch.clamp(rest, min=0.0)).flatten()
        pj = torch.nonzero(clip)                                        # (Q, 2): (p, j)
        state["clip_cols"] = state.get("clip_cols", 0) + len(pj)
        if len(pj):
            p_, j_ = pj[:, 0], pj[:, 1]
            bq = b4[p_, :, j_]                                          # (Q, 4)
            k_ = bq.argmax(1)                                           # each column's part
            y = a4[p_, k_] * bq.gather(1, k_[:, None])                  # (Q, n)
            e = ((torch.clamp(y, max=1.0) - A64T[j_]) ** 2).sum(1)
            sse.index_add_(0, p_, e)
        for p in dense.tolist():
            y = torch.clamp(su[p][:, None] * v[p][None, :], 0.0, 1.0)            # (n, D)
            y = torch.where(inside[p][None, :], y ** inv[p], y)
            sse[p] = ((y - A64) ** 2).sum()
        state["dense"] = state.get("dense", 0) + len(dense)
        return sse

    return kern


def fit(data: ScatteringData, K: int = 5, transform: int = 14, *, reading: str | None = None,
        rng: Any = 0, device: Any = None, search_rows: int | None = DEFAULT_SEARCH_ROWS,
        genes: np.ndarray | None = None, ga_options: dict | None = None,
        progress: bool = False) -> GenSSSModel:
    """Fit GenSSS to a data set.

    Parameters
    ----------
    data : ScatteringData
    K : int
        Rank-1 rounds per channel, ``1 <= K <= min(N, D)``.
    transform : int
        Transformation ID of Table 1 (reconstructed), 1..15; 14 is the paper's choice.
    reading : {"power", "log"}
        The reading of ID 14 (see :mod:`gensss.transforms`).
    rng : None, int or numpy Generator
        Seeds the row subsample and the GA; the same value gives the same model on the CPU.
    device : torch device
    search_rows : int or None
        Rows drawn (without replacement) for the GA search; None uses all rows. The final
        factorization always uses all rows.
    genes : ndarray of shape (3, n_genes), optional
        Skip the search and use these genes.
    ga_options : dict
        Passed to :func:`gensss.ga.minimize` (e.g. ``max_generations``).
    progress : bool
        Show tqdm progress bars.

    Returns
    -------
    GenSSSModel

    Notes
    -----
    A channel with no positive value has zeros as its best model (models are >= 0): it gets
    no search (``model.ga`` says ``stop_reason="zero"``) and the identity genes where the
    operator has them (else its lower bounds), and a channel of negative values warns.

    Memory: besides the data (which may stay memory-mapped), the fit holds one channel's
    residual in the data's dtype, the search sample and the factors. Measured on float32
    data with the default ``search_rows``, the peak resident memory above what the data take
    was 1.5x the data's size for 200 x 200 texels and a 39 x 39 kernel (696 MiB of data,
    1.0 GiB more at the peak) and 1.8x for 160 x 160 and 35 x 35 (359 MiB); on small data a
    fixed ~100 MiB (torch's workspace) dominates.
    """
    t_start = time.perf_counter()
    dev = check_device(device)
    data = _check_data(data)
    t = transforms.get(transform, reading=reading)
    N, D = data.n_texels, data.n_offsets
    if isinstance(K, bool) or not isinstance(K, (int, np.integer)):
        raise TypeError(f"K must be an integer, got {K!r}")
    if K <= 0 or K > min(N, D):
        raise ValueError(f"K must be in 1..min(N, D) = {min(N, D)} for this data "
                         f"(N={N}, D={D}); got {K}")
    if search_rows is not None and not is_int(search_rows):  # 2.5 ran on 2 rows, True on 1
        raise TypeError(f"search_rows must be an integer number of rows or None (all rows), "
                        f"got {search_rows!r}")
    if search_rows is not None and search_rows < 2:
        raise ValueError(f"search_rows must be 2 or more (or None: all rows), got "
                         f"{search_rows!r}" + ("; one row is exactly rank 1, so every "
                                               "transformation fits it and the search cannot "
                                               "choose" if search_rows == 1 else ""))
    try:
        rng = np.random.default_rng(rng)
    except (TypeError, ValueError) as e:
        raise TypeError(f"rng must be None, a non-negative integer seed or a numpy Generator; "
                        f"got {rng!r} ({e})") from None
    radius = data.radius
    scales = channel_max(data.values)
    ga_kw = _check_ga_options(ga_options)
    lo, hi = t.bounds(data)

    history, ga_info = [], []
    t0 = time.perf_counter()
    if genes is None:
        if search_rows is None or search_rows >= N:
            rows = np.arange(N)
        else:
            rows = np.sort(rng.choice(N, size=int(search_rows), replace=False))
        sample = np.asarray(data.values[:, rows])
        As = as_tensor(sample, dev)
        seeds = rng.spawn(3)
        groups = [[0], [1], [2]] if t.per_channel else [[0, 1, 2]]
        genes_out = np.zeros((3, t.n_genes))
        # ga.minimize's default: 100 generations a gene (an explicit None means the same)
        max_gen = ga_kw.get("max_generations") or 100 * t.n_genes
        bar = _bar(progress, len(groups), max_gen)
        try:
            for gi, chans in enumerate(groups):
                if not scales[chans].any():  # no positive value: any genes model it (zeros)
                    genes_out[chans] = _zero_channel_genes(t, lo)
                    history.append({k: np.zeros(0) for k in ("generation", "best", "mean",
                                                             "seconds")})
                    ga_info.append({"channels": chans, "x": genes_out[chans[0]].tolist(),
                                    "fun": 0.0, "generations": 0, "stop_reason": "zero",
                                    "n_evaluations": 0, "dtype": "none"})
                    if bar is not None:
                        bar.total -= max_gen
                        bar.refresh()
                    continue
                sdt = search_dtype(sample[chans], scales[chans] if t.normalized else None)
                fun = make_fitness(As[chans], t, radius, scales[chans], dtype=sdt)
                cb = _callback(bar, gi, chans)
                res = _ga.minimize(fun, lo, hi, rng=seeds[gi], callback=cb, **ga_kw)
                if bar is not None:  # a search that stalled early: the bar ends at 100 %
                    bar.total -= max_gen - res.generations
                    bar.refresh()
                for c in chans:
                    genes_out[c] = res.x
                history.append({k: np.asarray(v) for k, v in res.history.items()})
                ga_info.append({"channels": chans, "x": res.x.tolist(), "fun": res.fun,
                                "generations": res.generations, "stop_reason": res.stop_reason,
                                "n_evaluations": res.n_evaluations,
                                "dtype": str(sdt).replace("torch.", "")})
        finally:
            if bar is not None:
                bar.close()
        del As, sample
        _warn_if_no_better_than_zeros(t, ga_info, scales, data)
        # an optimum within 1e-6 of the identity is the identity (Transform.snap): the
        # model is the same to that tolerance, and a renderer convolves where it applies
        for info in ga_info:
            snapped = t.snap(info["x"])
            info["snapped"] = bool((snapped != np.asarray(info["x"])).any())
            for c in info["channels"]:
                genes_out[c] = snapped
        search_rows_used = len(rows)
    else:
        genes_out = np.asarray(genes, dtype=np.float64)
        if genes_out.ndim == 1:
            genes_out = np.tile(genes_out, (3, 1))
        if genes_out.shape != (3, t.n_genes):
            raise ValueError(f"genes must have shape (3, {t.n_genes}) for {t.gene_names}; got "
                             f"{genes_out.shape}")
        if not np.isfinite(genes_out).all():  # NaN passed the bounds test and was kept
            raise ValueError(f"genes must be finite numbers for {t.gene_names}; got "
                             f"{genes_out.tolist()}")
        out = (genes_out < lo - 1e-12) | (genes_out > hi + 1e-12)
        if out.any():
            c, j = map(int, np.argwhere(out)[0])
            raise ValueError(f"genes lie outside the bounds {lo.tolist()}..{hi.tolist()}: "
                             f"{t.gene_names[j]} = {float(genes_out[c, j])!r} on channel "
                             f"{'RGB'[c]}")
        search_rows_used = 0
    search_seconds = time.perf_counter() - t0

    dtype = data.values.dtype
    F = np.zeros((3, K, N), dtype=dtype)
    H = np.zeros((3, K, D), dtype=dtype)
    round_seconds = np.zeros(K)
    chan_iter = range(3)
    if progress:
        from tqdm.auto import tqdm
        chan_iter = tqdm(chan_iter, desc=f"factorizing K={K}", unit="channel")
    block = max(1, (1 << 22) // max(1, D))  # rows per block of the transformation
    for c in chan_iter:
        if scales[c] == 0:  # no positive value: zeros, its best model (models are >= 0)
            _warn_if_negative(data, c, block)
            continue
        # transform in row blocks straight into the residual's storage, so the peak is one
        # transformed channel, not the transformation's temporaries over the whole channel
        T = torch.empty((N, D), dtype=torch.from_numpy(np.empty(0, dtype)).dtype, device=dev)
        for s in range(0, N, block):
            A = as_tensor(np.asarray(data.values[c, s:s + block]), dev)
            T[s:s + block] = t.forward(A, genes_out[c], radius=radius, scale=scales[c])
        del A
        if not bool(torch.isfinite(T).all()):
            raise ValueError(f"transformation {t.id} with genes {genes_out[c].tolist()} "
                             f"overflows on channel {'RGB'[c]} of {data.name or 'the data'} "
                             f"(values up to {scales[c]:.3g}); use a max-normalized "
                             "transformation (IDs 10-15) or rescale the data")
        if not bool((T != 0).any()):  # R'^alpha below the dtype's smallest value: all 0
            raise ValueError(f"transformation {t.id} with genes {genes_out[c].tolist()} "
                             f"underflows to zero on channel {'RGB'[c]} of "
                             f"{data.name or 'the data'} (values up to {scales[c]:.3g}, in "
                             f"{np.dtype(dtype).name}): its model would be all zeros; use a "
                             "max-normalized transformation (IDs 10-15), give the data as "
                             "float64 or rescale them")
        with threads_for(N * D):
            Fc, Hc, info = _timed_rounds(T, K)
        round_seconds += info
        del T
        F[c], H[c] = Fc.cpu().numpy(), Hc.cpu().numpy()
        if not (np.isfinite(F[c]).all() and np.isfinite(H[c]).all()):
            # h = s v reaches sqrt(N D) x the largest transformed value: past float32's top
            raise ValueError(f"the factors of channel {'RGB'[c]} of {data.name or 'the data'} "
                             f"overflow {np.dtype(dtype).name} (values up to "
                             f"{scales[c]:.3g}): give the data as float64 "
                             "(ScatteringData(values.astype(np.float64), ...)) or rescale them")
    model = GenSSSModel(F=F, H=H, genes=genes_out, scale=scales, transform_id=t.id,
                        reading=t.reading, width=data.width, height=data.height,
                        kernel=data.kernel, history=history, search_seconds=search_seconds,
                        round_seconds=round_seconds, name=data.name,
                        search_rows=search_rows_used, ga=ga_info)._of(data)
    if genes is not None:  # (the search's own fitness is checked where it ends)
        _warn_if_model_no_better_than_zeros(model, data, t, scales)
    model.fit_seconds = time.perf_counter() - t_start
    return model


class TransformMisfit(UserWarning):
    """The best genes the GA found leave the rank-1 fit no better than a model of zeros."""


def _zero_channel_genes(t: transforms.Transform, lo: np.ndarray) -> np.ndarray:
    """The genes of a channel with no positive value, whose model is zeros whatever its
    genes: the identity where the operator has one (an exponent of 1, a range of 0), else
    the lower bounds (the smallest rate, under which the operator is closest to linear), so
    that no search runs and no renderer evaluates a transformation for it."""
    g = np.array(lo, dtype=np.float64, copy=True)
    for j, name in enumerate(t.gene_names):
        g[j] = 1.0 if name in ("alpha", "beta") else g[j]
    return g


def _misfit_hint(t: transforms.Transform, otherwise: str) -> str:
    """What to do about a fit no better than zeros: for an unnormalized transformation, whose
    genes act on raw values, the data's units or a normalized one; else ``otherwise``."""
    if t.normalized:
        return otherwise
    return ("its genes act on raw values, so give R' in its units (a fraction of the power "
            "entering x_i, at most 1) or use a max-normalized transformation (IDs 10-15)")


def _warn_if_no_better_than_zeros(t: transforms.Transform, ga_info: list, scales: np.ndarray,
                                  data: ScatteringData) -> None:
    """Warn where the search's best fitness (relative rank-1 RMSE) is 1 or more on a channel
    that is not all zero: the transformation's gene ranges do not suit the data's units (an
    unnormalized one sees raw values; data of 1e20 gave relative RMSEs of 3.7 to 6700)."""
    import warnings

    for info in ga_info:
        chans = info["channels"]
        # 1 - 1e-6: a fit of relative RMSE 0.9999999 is a model of zeros to round-off (ID 6
        # saturated at 1 on data of 1e20 gave one)
        if math.isfinite(info["fun"]) and info["fun"] >= 1.0 - 1e-6 and scales[chans].max() > 0:
            hint = _misfit_hint(t, "try another transformation")
            warnings.warn(f"transformation {t.id} on channel(s) "
                          f"{''.join('RGB'[c] for c in chans)} of {data.name or 'the data'} "
                          f"(values up to {scales[chans].max():.3g}): the best rank-1 fit the "
                          f"GA found has relative RMSE {info['fun']:.3g}, no better than a model "
                          f"of zeros (1); {hint}", TransformMisfit, stacklevel=3)


def _warn_if_model_no_better_than_zeros(model: GenSSSModel, data: ScatteringData,
                                        t: transforms.Transform, scales: np.ndarray,
                                        n_rows: int = 1024) -> None:
    """Warn where a model of given genes reconstructs a channel with a relative RMSE of 1
    or more, on up to ``n_rows`` evenly spaced rows: transformation 1 at alpha = 0.02 (its
    lower bound) gave a model 1.8e6 times the data's largest value, silently."""
    import warnings

    rows = np.unique(np.linspace(0, data.n_texels - 1, min(n_rows, data.n_texels)).astype(int))
    ref = np.asarray(data.values[:, rows], dtype=np.float64)
    err = rmse(model.reconstruct(rows), ref, per_channel=True)
    size = rmse(ref, np.zeros_like(ref), per_channel=True)
    bad = [c for c in range(3) if scales[c] > 0 and size[c] > 0 and err[c] >= size[c]]
    if bad:
        hint = _misfit_hint(t, "try other genes")
        worst = max(bad, key=lambda c: err[c] / size[c])
        warnings.warn(f"transformation {t.id} with the genes given, on channel(s) "
                      f"{''.join('RGB'[c] for c in bad)} of {data.name or 'the data'}: the "
                      f"model's relative RMSE is {err[worst] / size[worst]:.3g} (channel "
                      f"{'RGB'[worst]}), no better than a model of zeros (1); {hint}",
                      TransformMisfit, stacklevel=3)


def _warn_if_negative(data: ScatteringData, c: int, block: int) -> None:
    """Warn that channel ``c``, whose largest value is 0, holds negative values: its model is
    zeros (a transformation of it reconstructed values it does not have, up to 0.009 where
    the data were at most 0)."""
    import warnings

    v = data.values
    low = min(float(np.min(v[c, s:s + block])) for s in range(0, data.n_texels, block))
    if low < 0:
        warnings.warn(f"channel {'RGB'[c]} of {data.name or 'the data'} has no positive value "
                      f"(it lies in [{low:.3g}, 0]): GenSSS represents scattering, which is "
                      "never negative, so its model is zeros; check the data's sign or their "
                      "background subtraction", TransformMisfit, stacklevel=3)


def _timed_rounds(T: torch.Tensor, K: int):
    """rank1_terms with the measured seconds of each round (a round depends only on those
    before it, so the first j rounds' time is the factorization time of a j-term model)."""
    F, H, info = rank1_terms(T, K, overwrite_a=True, return_info=True)
    sec = np.zeros(K)
    sec[:len(info["seconds"])] = info["seconds"]
    return F, H, sec


def _bar(progress: bool, n_groups: int, max_gen: int):
    if not progress:
        return None
    from tqdm.auto import tqdm
    return tqdm(total=n_groups * max_gen, desc="GA search", unit="gen")


def _callback(bar, gi, chans):
    if bar is None:
        return None

    def cb(g, pop, scores):
        bar.update(1)
        # refresh=False: the bar redraws at tqdm's own pace, not once per generation (a
        # log file or a notebook got one line or widget update per generation)
        bar.set_postfix(channel="RGB" if len(chans) == 3 else "RGB"[chans[0]],
                        best=f"{np.min(scores):.4g}", refresh=False)

    return cb
