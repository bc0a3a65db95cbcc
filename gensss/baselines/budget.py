"""Equal storage: choose each method's size parameter to meet a byte budget.

The paper compares representations "at equal" or "nearly equal storage levels" (Figs 7, 8,
14, 15). :func:`match_storage` makes that a rule, the same for every method: the size
parameter whose storage is closest to the budget if it lies within 2 % of it (above or
below), otherwise the largest one whose storage is below the budget.

Examples
--------
>>> from gensss.baselines.budget import match_storage
>>> from gensss.storage import gensss_bytes
>>> m = match_storage("svd", (88, 232, 35), gensss_bytes(88, 232, 35, 5))
>>> m.params, m.rule
({'K': 5}, 'within 2%')
"""

from __future__ import annotations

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

__all__ = ["Match", "match_storage", "storage_of", "SIZE_PARAMETER", "TOLERANCE"]

#: Relative gap accepted on either side of the budget.
TOLERANCE = 0.02

#: The parameter :func:`match_storage` varies for each method.
SIZE_PARAMETER = {"svd": "K", "gensss": "K", "tucker": "rank", "nmf": "rank",
                  "subedit": "n_samples", "homogeneous": None, "blend": "n_bases"}

_DEFAULTS = {"tucker": {"degree": 7}, "nmf": {"n_clusters": 8}, "blend": {"n_knots": 16}}

#: Profile blending: the most bases match_storage gives it (k-means grows with n; 320 bases
#: bring the GenSSS K = 5 budget within 5 % on all eight of the paper's geometries, where the
#: per-texel cost 4m + 3 alone misses it by up to 10 %) and the largest subset it tries.
BLEND_MAX_BASES, BLEND_MAX_SUBSET = 320, 12


@dataclass
class Match:
    """Result of :func:`match_storage`.

    Attributes
    ----------
    method : str
    params : dict
        Keyword arguments for ``gensss.baselines.fit(method, data, **params)`` (or
        ``gensss.fit`` for 'gensss'): the size parameter and the fixed ones.
    bytes : int
        Storage achieved, as the paper counts it.
    budget : int
    rel_gap : float
        (bytes − budget) / budget.
    rule : str
        'within 2%' or 'nearest below' (no setting came within 2 %), or 'fixed' (the
        homogeneous model has no size parameter).
    """

    method: str
    params: dict
    bytes: int
    budget: int
    rel_gap: float
    rule: str
    candidates: dict = field(default_factory=dict, repr=False)


def _shape(obj: Any) -> tuple[int, int, int]:
    if isinstance(obj, ScatteringData):
        return obj.width, obj.height, obj.kernel
    try:
        w, h, k = obj
    except (TypeError, ValueError):
        raise TypeError("match_storage: data_shape_or_data must be a ScatteringData or a "
                        f"(width, height, kernel) tuple, got {obj!r}") from None
    return (check_int("width", w, "match_storage"), check_int("height", h, "match_storage"),
            check_int("kernel", k, "match_storage"))


def _sizer(method: str, W: int, H: int, k: int, fixed: dict
           ) -> tuple[Callable[[int], int], int]:
    """bytes(p) for the size parameter p, and the largest meaningful p."""
    n, d = W * H, k * k
    if method in ("svd", "gensss"):
        f = (lambda K: svd_bytes(W, H, k, K)) if method == "svd" else (
            lambda K: gensss_bytes(W, H, k, K))
        return f, min(n, d)
    if method == "tucker":
        deg = check_int("degree", fixed["degree"], "match_storage", lo=0)
        return (lambda T: tucker_bytes(W, H, k, T, deg)), min(n, d)
    if method == "nmf":
        C = check_int("n_clusters", fixed["n_clusters"], "match_storage")
        return (lambda r: nmf_bytes(W, H, k, r, C)), min(n, d)
    if method == "subedit":
        return (lambda S: subedit_bytes(W, H, k, S)), len(subedit_knots(k, 10 ** 9))
    if method == "blend":
        # n_bases below the subset is not a model: it costs (and becomes) n = m
        m = check_int("subset", fixed.get("subset", 2), "match_storage")
        S = check_int("n_knots", fixed["n_knots"], "match_storage")
        return (lambda nb: blend_bytes(W, H, k, max(nb, m), m, S)), min(n, BLEND_MAX_BASES)
    raise ValueError(f"match_storage: unknown method {method!r}; known: "
                     f"{', '.join(sorted(SIZE_PARAMETER))}")


def storage_of(method: str, data_shape_or_data: Any, **params: Any) -> int:
    """Bytes of ``method`` with the given parameters (size parameter included)."""
    W, H, k = _shape(data_shape_or_data)
    if method == "homogeneous":
        return homogeneous_bytes(k)
    fixed = {**_DEFAULTS.get(method, {}), **params}
    f, _ = _sizer(method, W, H, k, fixed)
    name = SIZE_PARAMETER[method]
    if name not in fixed:
        raise ValueError(f"storage_of: {method} needs {name}=...")
    return f(fixed[name])


def match_storage(method: str, data_shape_or_data: Any, budget_bytes: int,
                  **fixed: Any) -> Match:
    """Set ``method``'s size parameter to meet ``budget_bytes``.

    Parameters
    ----------
    method : {'svd', 'tucker', 'nmf', 'subedit', 'homogeneous', 'blend', 'gensss'}
    data_shape_or_data : ScatteringData or (width, height, kernel)
    budget_bytes : int
        E.g. ``gensss.storage.gensss_bytes(W, H, k, K)``.
    **fixed
        The parameters that stay fixed: ``degree`` (PD, default 7) for Tucker,
        ``n_clusters`` (default 8) for NMF, ``n_knots`` (default 16) for profile blending,
        and its ``subset`` if given (else chosen with ``n_bases``, see
        :func:`_blend_subset`).

    Returns
    -------
    Match

    Raises
    ------
    ValueError
        If even the smallest setting is more than 2 % above the budget.

    Notes
    -----
    Storage grows with the size parameter p, so the largest p with bytes(p) <= budget is
    found by bisection and the choice is between it and p + 1: the one closer to the
    budget if within 2 %, else the one below.
    """
    W, H, k = _shape(data_shape_or_data)
    if isinstance(budget_bytes, bool) or not isinstance(budget_bytes, (int, float)) \
            or not budget_bytes > 0:
        raise ValueError(f"match_storage: budget_bytes must be a positive number, got "
                         f"{budget_bytes!r}")
    budget = int(budget_bytes)
    if method == "homogeneous":
        b = homogeneous_bytes(k)
        return Match(method, {}, b, budget, (b - budget) / budget, "fixed")
    fixed = {**_DEFAULTS.get(method, {}), **fixed}
    name = SIZE_PARAMETER.get(method)
    if name is not None and name in fixed:
        raise ValueError(f"match_storage: {name} is what match_storage sets for {method}; "
                         "do not pass it")
    if method == "blend" and "subset" not in fixed:
        fixed["subset"] = _blend_subset(W, H, k, budget, fixed)
    f, pmax = _sizer(method, W, H, k, fixed)
    if f(1) > budget * (1 + TOLERANCE):
        raise ValueError(f"match_storage: budget {budget} bytes is too small for {method} on "
                         f"{W}x{H}, k={k}: its smallest setting ({name}=1) needs {f(1)} bytes")
    lo, hi = 1, pmax
    if f(1) > budget:
        lo = 0                                   # only p = 1 (just above, within 2 %)
    else:
        while lo < hi:                           # largest p with f(p) <= budget
            mid = (lo + hi + 1) // 2
            if f(mid) <= budget:
                lo = mid
            else:
                hi = mid - 1
    cands = {p: f(p) for p in (lo, lo + 1) if 1 <= p <= pmax}
    within = {p: b for p, b in cands.items() if abs(b - budget) <= TOLERANCE * budget}
    if within:
        p = min(within, key=lambda q: (abs(within[q] - budget), q))
        rule = "within 2%"
    else:
        p = lo
        rule = "nearest below"
    b = cands[p]
    if method == "blend":
        p = max(p, fixed["subset"])
    params = {name: int(p), **fixed}
    return Match(method, params, b, budget, (b - budget) / budget, rule, cands)


def _blend_subset(W: int, H: int, k: int, budget: int, fixed: dict) -> int:
    """Profile blending has two size parameters: the subset m (4m + 3 doubles per texel)
    and the number of bases n (3·S doubles each). m is the one whose best n (by the rule of
    :func:`match_storage`) lands closest to the budget within 2 %, else the one whose best
    n lands highest below it; 1 if none does (then the budget is too small)."""
    best, best_key = 1, None
    for m in range(1, BLEND_MAX_SUBSET + 1):
        f, pmax = _sizer("blend", W, H, k, {**fixed, "subset": m})
        bs = [f(nb) for nb in range(m, max(m, pmax) + 1)]
        within = [b for b in bs if abs(b - budget) <= TOLERANCE * budget]
        below = [b for b in bs if b <= budget]
        key = ((0, -min(abs(b - budget) for b in within)) if within else
               (-1, max(below)) if below else None)
        if key is not None and (best_key is None or key > best_key):
            best, best_key = m, key
    return best
