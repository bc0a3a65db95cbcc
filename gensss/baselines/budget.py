"""Equal storage: choose each method's size parameters to meet a byte budget, and pick the
setting with the lowest RMSE among those that do.

The paper compares representations "at equal" or "nearly equal storage levels" (Figs 7, 8,
14, 15) and fits each one to "minimize the RMSE values". :func:`match_storage` makes the
first a rule, the same for every method: among the settings whose storage lies within
:data:`TOLERANCE` (5 %) of the budget, above or below, the preferred one (the fixed
parameters the caller passes, else the paper's defaults where they fit, see
:data:`PREFERRED`), closest to the budget; where no setting comes that close, the largest
one below the budget. :func:`candidates` lists every setting within 5 % (thinned to a
handful per method) and :func:`best_at_budget` fits them and keeps the lowest RMSE: the
second rule.

The grids are fine enough that 5 % is always reachable on the paper's samples (tested on
the eight geometries of Table 2 from the storage formulas):

- SVD, GenSSS: K, steps of 3(N + k²) doubles; the budgets compared are GenSSS's own.
- Tucker: T, steps of about N doubles, with the polynomial degree PD in 0..7 free.
- NMF (Peers et al.): rank r, steps of 3(N + k²), with the cluster count C in
  1..:data:`MAX_CLUSTERS` free (steps of 3k²), so the pair (r, C) fills any gap.
- SubEdit: the total number of samples over the three channels, steps of N doubles (one
  channel gets one sample more or fewer; :func:`gensss.baselines.subedit.subedit_fit`
  takes one count per channel), where one count for all three would step by 3N (at the
  GenSSS K = 5 budget that is 20 % of it).
- homogeneous: fixed (3k² doubles).
- profile blending: the number of bases n, steps of 3S doubles (S = 16 knots per profile),
  with the subset m in 1..:data:`BLEND_MAX_SUBSET` free (4m + 3 doubles per texel).

Examples
--------
>>> from gensss.baselines.budget import match_storage
>>> from gensss.storage import gensss_bytes
>>> m = match_storage("svd", (88, 232, 35), gensss_bytes(88, 232, 35, 5))
>>> m.params, m.rule
({'K': 5}, 'within 5%')
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Callable

from ..data import ScatteringData
from ..storage import gensss_bytes, homogeneous_bytes
from ._common import check_int
from .blend import blend_bytes
from .nmf import nmf_bytes
from .subedit import subedit_bytes, subedit_knots
from .svd import svd_bytes
from .tucker import tucker_bytes

__all__ = ["Match", "match_storage", "storage_of", "candidates", "candidate_grid",
           "best_at_budget",
           "SIZE_PARAMETER", "TOLERANCE", "PREFERRED", "MAX_CLUSTERS", "MAX_DEGREE",
           "BLEND_MAX_BASES", "BLEND_MAX_SUBSET"]

#: Relative gap accepted on either side of the budget.
TOLERANCE = 0.05

#: The parameter :func:`match_storage` steps for each method (SubEdit: the total number of
#: samples over the channels, returned as ``n_samples``, one int or three).
SIZE_PARAMETER = {"svd": "K", "gensss": "K", "tucker": "rank", "nmf": "rank",
                  "subedit": "n_samples", "homogeneous": None, "blend": "n_bases"}

#: The second parameter of two-parameter methods and its default (the paper's Tucker
#: PD = 7; C = 8 clusters); where it is free, see :func:`_preference` for which setting
#: within the tolerance :func:`match_storage` prefers.
PREFERRED = {"tucker": {"degree": 7}, "nmf": {"n_clusters": 8}}
#: Grids of the second parameters.
MAX_CLUSTERS = 64
MAX_DEGREE = 7
#: Profile blending: the most bases match_storage gives it (k-means grows with n; 320 bases
#: bring the GenSSS K = 5 budget within 5 % on all eight of the paper's geometries, where the
#: per-texel cost 4m + 3 alone misses it by up to 10 %) and the largest subset it tries.
BLEND_MAX_BASES, BLEND_MAX_SUBSET = 320, 12
BLEND_KNOTS = 16

_RULE_IN = f"within {TOLERANCE:.0%}"


@dataclass
class Match:
    """Result of :func:`match_storage`.

    Attributes
    ----------
    method : str
    params : dict
        Keyword arguments for ``gensss.baselines.fit(method, data, **params)`` (or
        ``gensss.fit`` for 'gensss'): the size parameter and the second one.
    bytes : int
        Storage achieved, as the paper counts it.
    budget : int
    rel_gap : float
        (bytes − budget) / budget.
    rule : str
        'within 5%' or 'nearest below' (no setting came within 5 %), or 'fixed' (the
        homogeneous model has no size parameter).
    candidates : dict
        Size parameter -> bytes of the settings next to the budget at the chosen second
        parameter.
    """

    method: str
    params: dict
    bytes: int
    budget: int
    rel_gap: float
    rule: str
    candidates: dict = field(default_factory=dict, repr=False)


def _shape(obj: Any, who: str = "match_storage") -> tuple[int, int, int]:
    if isinstance(obj, ScatteringData):
        return obj.width, obj.height, obj.kernel
    try:
        w, h, k = obj
    except (TypeError, ValueError):
        raise TypeError(f"{who}: data_shape_or_data must be a ScatteringData or a "
                        f"(width, height, kernel) tuple, got {obj!r}") from None
    return (check_int("width", w, who), check_int("height", h, who),
            check_int("kernel", k, who))


def split_samples(total: int) -> int | tuple[int, int, int]:
    """``total`` samples over three channels as evenly as possible, the extra ones to the
    first channels (red, then green: the red profile is usually the longest); an int where
    the three are equal."""
    q, r = divmod(int(total), 3)
    if r == 0:
        return q
    return tuple(q + (c < r) for c in range(3))


def _families(method: str, W: int, H: int, k: int, fixed: dict
              ) -> list[tuple[dict, Callable[[int], int], int]]:
    """[(second parameters, bytes(p) of the size parameter p, largest meaningful p)]."""
    n, d = W * H, k * k
    if method in ("svd", "gensss"):
        f = (lambda K: svd_bytes(W, H, k, K)) if method == "svd" else (
            lambda K: gensss_bytes(W, H, k, K))
        return [({}, f, min(n, d))]
    if method == "tucker":
        degs = ([check_int("degree", fixed["degree"], "match_storage", lo=0)]
                if "degree" in fixed else range(0, MAX_DEGREE + 1))
        return [({"degree": g}, (lambda T, g=g: tucker_bytes(W, H, k, T, g)), min(n, d))
                for g in degs]
    if method == "nmf":
        Cs = ([check_int("n_clusters", fixed["n_clusters"], "match_storage")]
              if "n_clusters" in fixed else range(1, min(MAX_CLUSTERS, n) + 1))
        return [({"n_clusters": C}, (lambda r, C=C: nmf_bytes(W, H, k, r, C)), min(n, d))
                for C in Cs]
    if method == "subedit":
        top = len(subedit_knots(k, 10 ** 9))
        return [({}, (lambda T: subedit_bytes(W, H, k, split_samples(T)) if T >= 3
                      else 10 ** 18), 3 * top)]
    if method == "blend":
        S = check_int("n_knots", fixed.get("n_knots", BLEND_KNOTS), "match_storage")
        ms = ([check_int("subset", fixed["subset"], "match_storage")]
              if "subset" in fixed else range(1, BLEND_MAX_SUBSET + 1))
        # n_bases below the subset is not a model: it costs (and becomes) n = m
        return [({"subset": m, "n_knots": S},
                 (lambda nb, m=m: blend_bytes(W, H, k, max(nb, m), m, S)),
                 min(n, BLEND_MAX_BASES)) for m in ms]
    raise ValueError(f"match_storage: unknown method {method!r}; known: "
                     f"{', '.join(sorted(SIZE_PARAMETER))}")


def _around(f: Callable[[int], int], pmax: int, budget: int, lo0: int = 1) -> dict:
    """{p: bytes} for the largest p with bytes(p) <= budget and the next one (bisection;
    storage grows with p)."""
    lo, hi = lo0, pmax
    if f(lo) > budget:
        return {lo: f(lo)}
    while lo < hi:
        mid = (lo + hi + 1) // 2
        if f(mid) <= budget:
            lo = mid
        else:
            hi = mid - 1
    return {p: f(p) for p in (lo, lo + 1) if lo0 <= p <= pmax}


def _settings(method: str, W: int, H: int, k: int, budget: int, fixed: dict
              ) -> list[tuple[dict, int, dict]]:
    """Every (params, bytes, neighbours) next to the budget, over the second parameters."""
    if method not in SIZE_PARAMETER:
        raise ValueError(f"match_storage: unknown method {method!r}; known: "
                         f"{', '.join(sorted(SIZE_PARAMETER))}")
    name = SIZE_PARAMETER[method]
    out = []
    for second, f, pmax in _families(method, W, H, k, fixed):
        lo0 = 3 if method == "subedit" else 1
        cand = _around(f, pmax, budget, lo0)
        for p, b in cand.items():
            val = (split_samples(p) if method == "subedit" else
                   max(int(p), second["subset"]) if method == "blend" else int(p))
            out.append(({name: val, **second}, int(b), cand))
    return out


def _check_budget(budget_bytes: Any) -> int:
    if isinstance(budget_bytes, bool) or not isinstance(budget_bytes, (int, float)) \
            or not budget_bytes > 0:
        raise ValueError(f"match_storage: budget_bytes must be a positive number, got "
                         f"{budget_bytes!r}")
    return int(budget_bytes)


def storage_of(method: str, data_shape_or_data: Any, **params: Any) -> int:
    """Bytes of ``method`` with the given parameters (size parameter included)."""
    W, H, k = _shape(data_shape_or_data, "storage_of")
    if method == "homogeneous":
        return homogeneous_bytes(k)
    if method not in SIZE_PARAMETER:
        raise ValueError(f"storage_of: unknown method {method!r}; known: "
                         f"{', '.join(sorted(SIZE_PARAMETER))}")
    p = {**PREFERRED.get(method, {}), **params}
    name = SIZE_PARAMETER[method]
    if name not in p:
        raise ValueError(f"storage_of: {method} needs {name}=...")
    if method == "svd":
        return svd_bytes(W, H, k, p["K"])
    if method == "gensss":
        return gensss_bytes(W, H, k, p["K"])
    if method == "tucker":
        return tucker_bytes(W, H, k, p["rank"], p["degree"])
    if method == "nmf":
        return nmf_bytes(W, H, k, p["rank"], p["n_clusters"])
    if method == "blend":
        return blend_bytes(W, H, k, p["n_bases"], p.get("subset", 2),
                           p.get("n_knots", BLEND_KNOTS))
    return subedit_bytes(W, H, k, p["n_samples"])


def _preference(method: str, params: dict) -> float:
    """Rank of a setting among those within the tolerance (lower first).

    NMF: the distance of C from 8. Tucker: the distance between the doubles per texel of
    the Tucker factor (T) and of the colour polynomials (3(PD + 1)), the higher PD first:
    the paper's T = 20, PD = 7 (20 against 24) and T = 30, PD = 4 (30 against 15) split
    their budget about evenly or towards T, and a rank-1 Tucker model with a degree-7
    polynomial is not what "Tucker at equal storage" means."""
    if method == "tucker":
        return abs(params["rank"] - 3 * (params["degree"] + 1)) - 1e-3 * params["degree"]
    pref = PREFERRED.get(method)
    if not pref:
        return 0.0
    (key, want), = pref.items()
    return abs(params[key] - want)


def match_storage(method: str, data_shape_or_data: Any, budget_bytes: int,
                  **fixed: Any) -> Match:
    """Set ``method``'s size parameters to meet ``budget_bytes``.

    Parameters
    ----------
    method : {'svd', 'tucker', 'nmf', 'subedit', 'homogeneous', 'gensss'}
    data_shape_or_data : ScatteringData or (width, height, kernel)
    budget_bytes : int
        E.g. ``gensss.storage.gensss_bytes(W, H, k, K)``.
    **fixed
        Second parameters to hold fixed: ``degree`` (PD) for Tucker, ``n_clusters`` for
        NMF, ``subset`` (and ``n_knots``, default 16) for profile blending. Left out, they
        are chosen with the size parameter (preferring :data:`PREFERRED` among the
        settings within 5 %).

    Returns
    -------
    Match

    Raises
    ------
    ValueError
        If even the smallest setting is more than 5 % above the budget.

    Notes
    -----
    Storage grows with the size parameter p, so for each value of the second parameter the
    largest p with bytes(p) <= budget is found by bisection and p + 1 is its neighbour.
    Among all these settings, those within 5 % of the budget are ranked by the distance of
    the second parameter from its preferred value, then by the distance from the budget;
    if none is within 5 %, the setting with the most bytes not above the budget is taken.
    """
    W, H, k = _shape(data_shape_or_data)
    budget = _check_budget(budget_bytes)
    if method == "homogeneous":
        b = homogeneous_bytes(k)
        return Match(method, {}, b, budget, (b - budget) / budget, "fixed")
    name = SIZE_PARAMETER.get(method)
    if name is not None and name in fixed:
        raise ValueError(f"match_storage: {name} is what match_storage sets for {method}; "
                         "do not pass it")
    sets = _settings(method, W, H, k, budget, fixed)
    if min(b for _, b, _ in sets) > budget * (1 + TOLERANCE):
        small = min(sets, key=lambda s: s[1])
        raise ValueError(f"match_storage: budget {budget} bytes is too small for {method} on "
                         f"{W}x{H}, k={k}: its smallest setting ({small[0]}) needs "
                         f"{small[1]} bytes")
    within = [s for s in sets if abs(s[1] - budget) <= TOLERANCE * budget]
    if within:
        params, b, cand = min(within, key=lambda s: (_preference(method, s[0]),
                                                     abs(s[1] - budget)))
        rule = _RULE_IN
    else:
        params, b, cand = max((s for s in sets if s[1] <= budget), key=lambda s: s[1])
        rule = "nearest below"
    return Match(method, dict(params), b, budget, (b - budget) / budget, rule, dict(cand))


def candidates(method: str, data_shape_or_data: Any, budget_bytes: int, *,
               per_size: int = 3, n_sizes: int = 4, **fixed: Any) -> list[dict]:
    """The settings within 5 % of ``budget_bytes`` that :func:`best_at_budget` compares.

    Parameters
    ----------
    method, data_shape_or_data, budget_bytes, **fixed
        As for :func:`match_storage`.
    per_size, n_sizes : int
        NMF: ``n_sizes`` ranks spread over those that come within 5 % (with some C in
        1..64; the largest and the smallest kept), each with at most ``per_size`` cluster
        counts over its window (its ends, its middle and the preferred C = 8 where inside):
        the split of the budget between clusters and rank matters (blue wax at standard
        scale, 44 x 116, k = 19, GenSSS K = 5 budget: RMSE 1.22e-4 at r = 4, C = 8 and
        8.1e-5 at r = 2, C = 44). Tucker: every PD in 0..7 with its T. SubEdit: the total that
        comes closest, split over the channels in each order (which channel gets the extra
        samples). SVD, GenSSS: the one K.

    Returns
    -------
    list of dict
        Keyword arguments for ``gensss.baselines.fit``; :func:`match_storage`'s choice
        first. Empty where nothing is within 5 % (then use :func:`match_storage`).
    """
    W, H, k = _shape(data_shape_or_data, "candidates")
    budget = _check_budget(budget_bytes)
    per_size = check_int("per_size", per_size, "candidates")
    n_sizes = check_int("n_sizes", n_sizes, "candidates")
    if method == "homogeneous":
        return [{}]
    first = match_storage(method, (W, H, k), budget, **fixed)
    if first.rule != _RULE_IN:
        return []
    within = [(p, b) for p, b, _ in _settings(method, W, H, k, budget, fixed)
              if abs(b - budget) <= TOLERANCE * budget]
    out: list[dict] = [first.params]
    if method == "nmf":
        by_rank: dict[int, list[tuple[int, int]]] = {}
        for p, b in within:
            by_rank.setdefault(p["rank"], []).append((p["n_clusters"], b))
        ranks = sorted(by_rank, reverse=True)
        if len(ranks) > n_sizes:             # spread over the range, both ends kept
            ranks = [ranks[i] for i in
                     sorted({round(j * (len(ranks) - 1) / (n_sizes - 1))
                             for j in range(n_sizes)})] if n_sizes > 1 else ranks[:1]
        for r in ranks:
            Cs = sorted({C for C, _ in by_rank[r]})
            pick = {Cs[0], Cs[-1]}
            if Cs[0] <= PREFERRED["nmf"]["n_clusters"] <= Cs[-1]:
                pick.add(PREFERRED["nmf"]["n_clusters"])
            pick |= {Cs[len(Cs) // 2]}
            for C in sorted(pick)[:per_size]:
                out.append({"rank": r, "n_clusters": C})
    elif method == "tucker":
        best: dict[int, tuple[dict, int]] = {}
        for p, b in within:
            g = p["degree"]
            if g not in best or abs(b - budget) < abs(best[g][1] - budget):
                best[g] = (p, b)
        out += [best[g][0] for g in sorted(best)]
    elif method == "subedit":
        S = first.params["n_samples"]
        if not isinstance(S, int):
            import itertools
            out += [{"n_samples": tuple(q)} for q in sorted(set(itertools.permutations(S)))]
    uniq: list[dict] = []
    for p in out:
        if p not in uniq:
            uniq.append(p)
    return uniq


def candidate_grid(method: str, data_shape_or_data: Any, budget_bytes: int, *,
                   per_size: int = 3, n_sizes: int = 4, **fixed: Any) -> tuple[list[dict], str]:
    """The settings a baseline "at its best" compares, and the rule that gave them:
    :func:`candidates` (rule ``"best within 5 %"``), or where none is within 5 % the one
    setting of :func:`match_storage` (its rule, "nearest below")."""
    grid = candidates(method, data_shape_or_data, budget_bytes, per_size=per_size,
                      n_sizes=n_sizes, **fixed)
    if grid:
        return grid, "best within 5 %"
    m = match_storage(method, data_shape_or_data, budget_bytes, **fixed)
    return [m.params], m.rule


def best_at_budget(method: str, data: ScatteringData, budget_bytes: int, *,
                   fit_kw: dict | None = None, screen_kw: dict | None = None,
                   grid: list[dict] | None = None, device: Any = None,
                   progress: bool = False, **fixed: Any) -> tuple[Any, list[dict]]:
    """Fit every setting of :func:`candidates` (or ``grid``) and keep the lowest RMSE.

    Parameters
    ----------
    method : str
    data : ScatteringData
    budget_bytes : int
    fit_kw : dict, optional
        Solver settings passed to every fit (e.g. ``{"tol": 1e-5, "rng": 0}`` for NMF).
    screen_kw : dict, optional
        Looser settings for the comparison (e.g. ``{"tol": 1e-4}`` for NMF), updating
        ``fit_kw``; the winner is then refitted with ``fit_kw`` alone (its row gets
        ``refit_rmse`` and ``refit_seconds``). Default: none, every fit with ``fit_kw``.
    grid : list of dict, optional
        The settings to compare; default :func:`candidates`.
    device : optional
        Passed to the fit where it takes one (NMF, SVD).
    progress : bool
        A tqdm progress bar over the settings (a widget in Jupyter with ipywidgets), with the
        best RMSE so far: on measured data of the paper's size one NMF setting takes minutes.
    **fixed
        As for :func:`match_storage`.

    Returns
    -------
    model
        The fitted model with the lowest RMSE over all 3·N·D entries.
    table : list of dict
        One row per setting: ``params``, ``bytes``, ``rel_gap``, ``rmse``, ``seconds``,
        ``best`` (bool), and for NMF ``n_iter``/``converged``.
    """
    from ..metrics import model_rmse
    from . import fit as _fit

    if not isinstance(data, ScatteringData):
        raise TypeError(f"best_at_budget: data must be a gensss.ScatteringData, got "
                        f"{type(data).__name__}")
    budget = _check_budget(budget_bytes)
    grid = candidate_grid(method, data, budget, **fixed)[0] if grid is None else list(grid)
    if not grid:
        grid = [match_storage(method, data, budget, **fixed).params]
    kw = dict(fit_kw or {})
    if device is not None and method in ("nmf", "svd"):
        kw["device"] = device
    skw = {**kw, **(screen_kw or {})}
    best, table = None, []
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(grid) + bool(screen_kw), unit="fit",
                   desc=f"{method} at {budget / 1024:.1f} KiB")
    try:
        for p in grid:
            if bar is not None:
                bar.set_postfix_str(", ".join(f"{k}={v}" for k, v in p.items()), refresh=True)
            t0 = time.perf_counter()
            m = _fit(method, data, **p, **skw)
            row = {"params": dict(p), "bytes": int(m.storage_bytes()),
                   "rel_gap": m.storage_bytes() / budget - 1.0, "rmse": model_rmse(m, data),
                   "seconds": time.perf_counter() - t0, "best": False}
            if method == "nmf":
                row["n_iter"], row["converged"] = m.n_iter_, m.converged_
            table.append(row)
            if best is None or row["rmse"] < best[1]["rmse"]:
                best = (m, row)
            if bar is not None:
                bar.update(1)
                bar.set_description_str(f"{method} at {budget / 1024:.1f} KiB, best RMSE "
                                        f"{best[1]['rmse']:.3g}", refresh=False)
        best[1]["best"] = True
        if screen_kw:
            if bar is not None:
                bar.set_postfix_str("refit of the best", refresh=True)
            t0 = time.perf_counter()
            m = _fit(method, data, **best[1]["params"], **kw)
            best[1]["refit_seconds"] = time.perf_counter() - t0
            best[1]["refit_rmse"] = model_rmse(m, data)
            if method == "nmf":
                best[1]["refit_n_iter"], best[1]["refit_converged"] = m.n_iter_, m.converged_
            best = (m, best[1])
            if bar is not None:
                bar.update(1)
    finally:  # also when a fit raises: no bar left open
        if bar is not None:
            bar.close()
    return best[0], table
