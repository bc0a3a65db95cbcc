"""The genetic algorithm of the paper (Sect. 4.1), with MATLAB ``ga`` semantics.

The paper ran MATLAB's ``ga`` with its defaults for a bound-constrained problem; this is a
re-implementation of those semantics, as MathWorks documents its defaults (the mutation's
growth x4, cap 1 and shrink /4 are recalled, not documented):

- population P = 10 * n_genes, the first drawn uniformly inside the bounds;
- ``ceil(0.05 P)`` elites survive unchanged;
- of the other children, ``round(0.8 (P - elites))`` come from crossover, the rest from
  mutation; 2 parents per crossover child and one per mutation child;
- rank fitness scaling: rank r (1 = best) has expectation proportional to 1/sqrt(r), scaled
  to sum to the number of parents;
- stochastic uniform selection: one line, a section per individual of length equal to its
  expectation, walked in equal steps from a uniform start in [0, step);
- scattered crossover: a random binary mask takes each gene from parent 1 or parent 2;
- adaptive feasible mutation: a random direction of a positive spanning set plus the
  directions of the bounds' tangent cone, a step that grows (x4, capped at 1) after a
  generation whose best improved and shrinks (/4) otherwise, in units of the bound range,
  halved until the mutant is inside the bounds;
- stop when the average relative change of the best fitness over 50 generations is <= 1e-6,
  or after 100 * n_genes generations (see *Stall test* below).

Stall test
----------
MATLAB measures the change ``|best[g-50] - best[g]| / (50 * max(1, |best[g]|))``: relative
for fitness values above 1, absolute below. With a fitness whose values are all far below 1
that test cannot see progress at all (a fitness of 1e-7 that halves in 50 generations
"changes" by 1e-9 < 1e-6), so the search stops at generation 50 whatever happens. Here the 1
is replaced by the scale ``s`` of the fitness:

    change = |best[g-50] - best[g]| / (50 * max(s, |best[g]|)),
    s = min(1, median of the finite |fitness| values of the initial population)

(s = 1 when that median is 0 or there is none). Where the fitness is O(1) -- a typical
initial member scores 1 or more -- s = 1 and the test is MATLAB's exactly. Below that it is
scale-free: minimizing ``c * f`` for any c > 0 with ``c * median|f_0| <= 1`` takes the same
generations, bit for bit, as minimizing ``f`` (selection only uses ranks). The median, not
the largest value, because a few wild initial members (a transformation that fails on the
data) would otherwise set the scale. For the relative RMSE of :mod:`gensss.fit` (typically
0.1-0.3 for random genes) the test is 3-10 times stricter than MATLAB's.

The fitness function receives the whole population at once, shape (P, n_genes), and
returns (P,) scores: that is what lets :mod:`gensss.fit` batch it in torch.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

__all__ = ["GAResult", "minimize", "rank_scaling", "stochastic_uniform", "counts"]


@dataclass
class GAResult:
    """What :func:`minimize` returns.

    Attributes
    ----------
    x : ndarray of shape (n_genes,)
        The best chromosome found.
    fun : float
        Its fitness.
    generations : int
        Generations run (the initial population is generation 0).
    stop_reason : str
        ``"stall"`` or ``"max_generations"``.
    history : dict of ndarray
        Per generation (0..generations): ``generation``, ``best``, ``mean`` fitness and
        ``seconds`` elapsed since the start.
    n_evaluations : int
        Fitness evaluations (individuals scored).
    population : ndarray of shape (P, n_genes)
        The final population; ``scores`` its fitness.
    """

    x: np.ndarray
    fun: float
    generations: int
    stop_reason: str
    history: dict = field(default_factory=dict)
    n_evaluations: int = 0
    population: np.ndarray | None = None
    scores: np.ndarray | None = None

    def to_dict(self) -> dict:
        return {"x": self.x.tolist(), "fun": float(self.fun), "generations": self.generations,
                "stop_reason": self.stop_reason, "n_evaluations": self.n_evaluations,
                "history": {k: np.asarray(v).tolist() for k, v in self.history.items()}}


def counts(P: int, crossover_fraction: float = 0.8, elite_count: int | None = None
           ) -> tuple[int, int, int]:
    """(elites, crossover children, mutation children) as MATLAB ga computes them."""
    n_elite = math.ceil(0.05 * P) if elite_count is None else int(elite_count)
    n_xover = int(round(crossover_fraction * (P - n_elite)))
    return n_elite, n_xover, P - n_elite - n_xover


def rank_scaling(scores: np.ndarray, n_parents: int) -> np.ndarray:
    """MATLAB ``fitscalingrank``: expectation 1/sqrt(rank), summing to ``n_parents``.

    Ties are ranked in population order (a stable sort), so equal scores never make the
    result depend on anything but the input.
    """
    scores = np.asarray(scores, dtype=np.float64)
    order = np.argsort(scores, kind="stable")
    ranks = np.empty(len(scores))
    ranks[order] = np.arange(1, len(scores) + 1)
    e = 1.0 / np.sqrt(ranks)
    return n_parents * e / e.sum()


def stochastic_uniform(expectation: np.ndarray, n_parents: int,
                       rng: np.random.Generator) -> np.ndarray:
    """MATLAB ``selectionstochunif`` (stochastic universal sampling)."""
    wheel = np.cumsum(expectation) / np.sum(expectation)
    step = 1.0 / n_parents
    position = rng.random() * step + step * np.arange(n_parents)
    idx = np.searchsorted(wheel, position, side="right")
    return np.minimum(idx, len(expectation) - 1)


def _mutate(parents: np.ndarray, lower: np.ndarray, upper: np.ndarray, step: float,
            rng: np.random.Generator) -> np.ndarray:
    n = parents.shape[1]
    span = upper - lower
    kids = np.empty_like(parents)
    for i, x in enumerate(parents):
        # a positive spanning basis (random signs and order, as a mesh-adaptive search uses)
        # plus the tangent cone of the bounds active near x
        signs = np.where(rng.random(n) < 0.5, -1.0, 1.0)
        basis = np.vstack([np.diag(signs), -np.diag(signs)])
        near = (x - lower < 1e-3 * span) | (upper - x < 1e-3 * span)
        cone = np.eye(n)[near]
        dirs = np.vstack([basis, cone, -cone]) if near.any() else basis
        d = dirs[rng.integers(len(dirs))]
        s = step
        for _ in range(30):
            m = x + s * d * span
            if np.all(m >= lower) and np.all(m <= upper):
                break
            s /= 2
        kids[i] = np.clip(m, lower, upper)
    return kids


def _count(name: str, x, lo: int) -> int:
    if isinstance(x, bool) or not isinstance(x, (int, np.integer)) or int(x) < lo:
        raise ValueError(f"{name} must be an integer >= {lo}, got {x!r}")
    return int(x)


def minimize(fun: Callable[[np.ndarray], np.ndarray], lower, upper, *, rng=None,
             population_size: int | None = None, elite_count: int | None = None,
             crossover_fraction: float = 0.8, max_generations: int | None = None,
             max_stall_generations: int = 50, function_tolerance: float = 1e-6,
             initial_population: np.ndarray | None = None,
             callback: Callable[[int, np.ndarray, np.ndarray], None] | None = None,
             ) -> GAResult:
    """Minimize ``fun`` inside the box [lower, upper] with the paper's genetic algorithm.

    Parameters
    ----------
    fun : callable
        ``fun(population)`` with population of shape (P, n_genes) returns (P,) fitness values
        (lower is better). Non-finite values are treated as +inf.
    lower, upper : array_like of shape (n_genes,)
        Bounds; ``lower < upper`` element-wise.
    rng : None, int or numpy Generator
        The only source of randomness; the same ``rng`` gives the same result bit for bit.
    population_size : int
        Default 10 * n_genes (the paper).
    max_generations : int
        Default 100 * n_genes (MATLAB's default); at least 1.
    max_stall_generations : int
        The window of the stall test (default 50, at least 1).
    function_tolerance : float
        The stall test's threshold (default 1e-6, finite and >= 0).

    Returns
    -------
    GAResult

    Raises
    ------
    ValueError
        Bounds or options that cannot run (``max_generations < 1``, ``population_size < 2``,
        ``elite_count`` outside 0..P-1, ...), with the option named.

    Examples
    --------
    >>> import numpy as np
    >>> from gensss import ga
    >>> res = ga.minimize(lambda p: ((p - 0.3) ** 2).sum(1), [0, 0], [1, 1], rng=0)
    >>> bool(np.allclose(res.x, 0.3, atol=0.05))
    True
    """
    lower = np.atleast_1d(np.asarray(lower, dtype=np.float64))
    upper = np.atleast_1d(np.asarray(upper, dtype=np.float64))
    if lower.shape != upper.shape or lower.ndim != 1 or lower.size == 0:
        raise ValueError(f"lower and upper must be 1-D of equal length; got {lower.shape} and "
                         f"{upper.shape}")
    if not (np.isfinite(lower).all() and np.isfinite(upper).all()):
        raise ValueError("bounds must be finite")
    with np.errstate(over="ignore"):
        width = upper - lower
    if not np.isfinite(width).all():  # [-1e308, 1e308] returned x = inf
        j = int(np.flatnonzero(~np.isfinite(width))[0])
        raise ValueError(f"gene {j}: upper - lower ({upper[j]:.3g} - {lower[j]:.3g}) overflows "
                         "float64; give bounds whose width is a finite number")
    if np.any(lower >= upper):
        j = int(np.flatnonzero(lower >= upper)[0])
        raise ValueError(f"lower must be < upper for every gene; gene {j} has lower "
                         f"{lower[j]} >= upper {upper[j]}")
    n = lower.size
    P = 10 * n if population_size is None else _count("population_size", population_size, 2)
    G = 100 * n if max_generations is None else _count("max_generations", max_generations, 1)
    W = _count("max_stall_generations", max_stall_generations, 1)
    if isinstance(function_tolerance, bool) or not isinstance(
            function_tolerance, (int, float, np.floating, np.integer)) or not (
            math.isfinite(function_tolerance) and function_tolerance >= 0):
        raise ValueError(f"function_tolerance must be a finite number >= 0, got "
                         f"{function_tolerance!r}")
    if isinstance(crossover_fraction, bool) or not isinstance(
            crossover_fraction, (int, float, np.floating, np.integer)) or not (
            0.0 <= crossover_fraction <= 1.0):
        raise ValueError(f"crossover_fraction must be in [0, 1], got {crossover_fraction!r}")
    if elite_count is not None:
        _count("elite_count", elite_count, 0)
    n_elite, n_xover, n_mut = counts(P, crossover_fraction, elite_count)
    if n_elite >= P:
        raise ValueError(f"elite_count {n_elite} leaves no children in a population of {P}")
    n_parents = 2 * n_xover + n_mut
    rng = np.random.default_rng(rng)

    def evaluate(pop: np.ndarray) -> np.ndarray:
        s = np.asarray(fun(pop), dtype=np.float64).reshape(-1)
        if s.shape != (len(pop),):
            raise ValueError(f"fitness returned shape {s.shape} for a population of "
                             f"{len(pop)}; it must return one value per row")
        return np.where(np.isfinite(s), s, np.inf)

    t0 = time.perf_counter()
    if initial_population is None:
        pop = lower + rng.random((P, n)) * (upper - lower)
    else:
        pop = np.array(initial_population, dtype=np.float64)
        if pop.ndim > 2 or pop.size % n or (pop.ndim == 2 and pop.shape[1] != n):
            raise ValueError(f"initial_population must have shape (rows, {n}), one column per "
                             f"gene of the bounds; got shape {pop.shape}")
        pop = pop.reshape(-1, n)[:P]
        if len(pop) < P:
            pop = np.vstack([pop, lower + rng.random((P - len(pop), n)) * (upper - lower)])
        pop = np.clip(pop, lower, upper)
    scores = evaluate(pop)
    n_eval = P
    best_hist = [float(scores.min())]
    hist = {"generation": [0], "best": [best_hist[0]],
            "mean": [float(np.mean(scores[np.isfinite(scores)])) if np.isfinite(scores).any()
                     else np.inf],
            "seconds": [time.perf_counter() - t0]}
    fin0 = np.abs(scores[np.isfinite(scores)])
    typ = float(np.median(fin0)) if fin0.size else 0.0
    fscale = min(1.0, typ) if typ > 0 else 1.0   # the stall test's scale (module docstring)
    step = 1.0
    stop = "max_generations"
    g = 0
    for g in range(1, G + 1):
        if g > 2:  # MATLAB adapts from the third generation on
            step = min(1.0, step * 4) if best_hist[-1] < best_hist[-2] else max(
                math.sqrt(np.finfo(float).eps), step / 4)
        expectation = rank_scaling(scores, n_parents)
        parents = stochastic_uniform(expectation, n_parents, rng)
        parents = parents[rng.permutation(n_parents)]
        order = np.argsort(scores, kind="stable")
        elites = pop[order[:n_elite]]
        p1 = pop[parents[0:2 * n_xover:2]]
        p2 = pop[parents[1:2 * n_xover:2]]
        mask = rng.random((n_xover, n)) < 0.5
        xkids = np.where(mask, p1, p2)
        mkids = _mutate(pop[parents[2 * n_xover:]], lower, upper, step, rng)
        kids = np.vstack([xkids, mkids])
        kid_scores = evaluate(kids)
        n_eval += len(kids)
        pop = np.vstack([elites, kids])
        scores = np.concatenate([scores[order[:n_elite]], kid_scores])
        best = float(scores.min())
        best_hist.append(best)
        fin = scores[np.isfinite(scores)]
        hist["generation"].append(g)
        hist["best"].append(best)
        hist["mean"].append(float(fin.mean()) if fin.size else np.inf)
        hist["seconds"].append(time.perf_counter() - t0)
        if callback is not None:
            callback(g, pop, scores)
        if g >= W:
            old = best_hist[g - W]
            change = abs(old - best) / (W * max(fscale, abs(best)))
            if change <= function_tolerance:
                stop = "stall"
                break
    i = int(np.argmin(scores))
    if not np.isfinite(scores[i]):
        warnings.warn(f"the genetic algorithm found no finite fitness in {n_eval} evaluations "
                      f"({g} generations); its result x is arbitrary. Check the fitness "
                      "function (for gensss.fit: the data's range, the transformation)",
                      RuntimeWarning, stacklevel=2)
    return GAResult(x=pop[i].copy(), fun=float(scores[i]), generations=g, stop_reason=stop,
                    history={k: np.asarray(v) for k, v in hist.items()}, n_evaluations=n_eval,
                    population=pop, scores=scores)
