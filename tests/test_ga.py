import numpy as np
import pytest

from gensss import ga


def sphere(p):
    return ((p - 0.3) ** 2).sum(1)


def test_matlab_counts():
    # P = 20 (two genes): ceil(0.05 P) = 1 elite, round(0.8 (P - 1)) = 15 crossover and
    # 4 mutation children, MATLAB's defaults
    assert ga.counts(20) == (1, 15, 4)
    assert ga.counts(50) == (3, 38, 9)


def test_rank_scaling():
    e = ga.rank_scaling(np.array([3.0, 1.0, 2.0, 4.0]), 8)
    np.testing.assert_allclose(e.sum(), 8)
    # best (score 1) has rank 1; expectation ratio rank1/rank4 = sqrt(4) = 2
    np.testing.assert_allclose(e[1] / e[3], 2.0)
    # ties are broken by population order, deterministically
    t = ga.rank_scaling(np.array([1.0, 1.0, 1.0]), 3)
    assert t[0] > t[1] > t[2]


def test_stochastic_uniform_counts_match_expectation():
    # stochastic universal sampling gives each individual floor or ceil of its expectation
    rng = np.random.default_rng(0)
    e = ga.rank_scaling(np.arange(20.0), 34)
    for _ in range(20):
        sel = ga.stochastic_uniform(e, 34, rng)
        c = np.bincount(sel, minlength=20)
        assert np.all(c >= np.floor(e) - 1e-9) and np.all(c <= np.ceil(e) + 1e-9)


def test_finds_minimum_and_history():
    res = ga.minimize(sphere, [0, 0], [1, 1], rng=0)
    # a 2-gene quadratic: the GA gets within 1e-2 of the optimum (its mutation steps shrink
    # by 4 per failed generation, so it resolves far finer than this)
    np.testing.assert_allclose(res.x, 0.3, atol=1e-2)
    h = res.history
    assert len(h["best"]) == res.generations + 1 == len(h["seconds"])
    assert np.all(np.diff(h["best"]) <= 0)  # elitism: the best never gets worse
    assert np.all(np.diff(h["seconds"]) >= 0)
    assert np.all(h["mean"] >= h["best"])
    assert res.stop_reason in ("stall", "max_generations")
    assert res.n_evaluations == 20 + res.generations * 19


def test_same_rng_same_result_bit_for_bit():
    a = ga.minimize(sphere, [0, 0, 0], [1, 2, 3], rng=42)
    b = ga.minimize(sphere, [0, 0, 0], [1, 2, 3], rng=42)
    assert a.x.tobytes() == b.x.tobytes() and a.fun == b.fun
    np.testing.assert_array_equal(a.history["best"], b.history["best"])
    c = ga.minimize(sphere, [0, 0, 0], [1, 2, 3], rng=43)
    assert not np.array_equal(a.population, c.population)


def test_respects_bounds():
    seen = []

    def f(p):
        seen.append(p.copy())
        return -p.sum(1)  # pushes every gene to its upper bound

    res = ga.minimize(f, [-1, 2], [0, 5], rng=1, max_generations=60)
    allp = np.vstack(seen)
    assert allp[:, 0].min() >= -1 and allp[:, 0].max() <= 0
    assert allp[:, 1].min() >= 2 and allp[:, 1].max() <= 5
    np.testing.assert_allclose(res.x, [0, 5], atol=1e-3)


def test_stall_and_generation_limit():
    flat = ga.minimize(lambda p: np.zeros(len(p)), [0], [1], rng=0)
    # a constant fitness stalls after exactly 50 generations
    assert flat.stop_reason == "stall" and flat.generations == 50
    lim = ga.minimize(sphere, [0, 0], [1, 1], rng=0, max_generations=5)
    assert lim.generations == 5 and lim.stop_reason == "max_generations"
    # MATLAB's default: 100 * n_genes
    slow = ga.minimize(lambda p: np.zeros(len(p)), [0], [1], rng=0,
                       max_stall_generations=1000)
    assert slow.generations == 100 and slow.stop_reason == "max_generations"


def test_ties_in_fitness_are_deterministic():
    f = lambda p: np.round(p[:, 0], 1)  # noqa: E731  many exact ties
    a = ga.minimize(f, [0, 0], [1, 1], rng=5)
    b = ga.minimize(f, [0, 0], [1, 1], rng=5)
    assert a.x.tobytes() == b.x.tobytes()
    assert a.fun == 0.0


def test_nonfinite_fitness_is_worst():
    f = lambda p: np.where(p[:, 0] > 0.5, np.nan, p[:, 0])  # noqa: E731
    res = ga.minimize(f, [0], [1], rng=0)
    assert np.isfinite(res.fun) and res.x[0] <= 0.5


@pytest.mark.parametrize("lo, hi, msg", [
    ([1, 0], [0, 1], "lower must be < upper"),
    ([0, 0], [0, 1], "lower must be < upper"),
    ([0], [0, 1], "equal length"),
    ([0], [np.inf], "finite"),
    ([-1e308], [1e308], "upper - lower .* overflows float64"),  # returned x = [inf]
])
def test_bad_bounds(lo, hi, msg):
    with pytest.raises(ValueError, match=msg):
        ga.minimize(sphere, lo, hi)


def test_initial_population_of_the_wrong_width_is_named():
    """Three genes for two bounds raised numpy's "cannot reshape array of size 3"."""
    with pytest.raises(ValueError, match=r"initial_population must have shape \(rows, 2\).*"
                                         r"got shape \(1, 3\)"):
        ga.minimize(sphere, [0, 0], [1, 1], initial_population=[[0.1, 0.2, 0.3]], rng=0)
    res = ga.minimize(sphere, [0, 0], [1, 1], initial_population=[0.1, 0.2], rng=0,
                      max_generations=2)  # one row given flat, as before
    assert res.x.shape == (2,)


def test_fitness_shape_checked():
    with pytest.raises(ValueError, match="one value per row"):
        ga.minimize(lambda p: np.zeros(3), [0], [1], rng=0)


def _sphere(p):
    return ((p - 0.3) ** 2).sum(1)


def _stall_generation(best, scale, window=50, tol=1e-6):
    """The first generation the documented stall test stops at (None: never)."""
    for g in range(window, len(best)):
        if abs(best[g - window] - best[g]) / (window * max(scale, abs(best[g]))) <= tol:
            return g
    return None


def test_stall_test_is_relative_to_the_fitness_scale():
    """With all fitness values far below 1, MATLAB's max(1, |best|) made the stall test
    absolute: the search stopped at generation 50 however fast it still improved (measured
    before the fix: c = 1e-7 stopped at 50 with |x - 0.3| = 8e-5; c = 1 ran on and reached
    2e-6). The test is now relative to the fitness scale: scaling the fitness by c changes
    nothing, bit for bit."""
    ref = ga.minimize(_sphere, [0, 0, 0], [1, 1, 1], rng=0)
    assert ref.generations > 50 and np.abs(ref.x - 0.3).max() < 1e-5
    for c in (1e-3, 1e-7, 1e-30):
        r = ga.minimize(lambda p, c=c: c * _sphere(p), [0, 0, 0], [1, 1, 1], rng=0)
        assert r.generations == ref.generations and r.x.tobytes() == ref.x.tobytes()
    # and the run stops exactly where the documented rule says
    s = float(np.median(_sphere(np.random.default_rng(0).random((30, 3)))))
    assert s < 1 and ref.generations == _stall_generation(ref.history["best"], s)


@pytest.mark.parametrize("c", [10.0, 1e3, 1e-4])
def test_stall_generation_follows_the_documented_rule(c):
    # c > 1 (plus 5): the typical initial member scores >= 1, so s = 1 and the test is
    # MATLAB's; c = 1e-4: s is the median initial fitness
    res = ga.minimize(lambda p: c * _sphere(p) + (5.0 if c > 1 else 0.0), [0, 0], [1, 1],
                      rng=3)
    b = res.history["best"]
    pop0 = 0 + np.random.default_rng(3).random((20, 2))
    f0 = c * _sphere(pop0) + (5.0 if c > 1 else 0.0)
    s = min(1.0, float(np.median(np.abs(f0))))
    assert (s == 1.0) == (c > 1)
    assert res.stop_reason == "stall" and res.generations == _stall_generation(b, s)


def test_no_finite_fitness_warns():
    with pytest.warns(RuntimeWarning, match="no finite fitness"):
        r = ga.minimize(lambda p: np.full(len(p), np.nan), [0, 0], [1, 1], rng=0,
                        max_generations=3)
    assert r.fun == np.inf


@pytest.mark.parametrize("kw, msg", [
    ({"max_generations": -1}, "max_generations must be an integer >= 1"),
    ({"max_generations": 0}, "max_generations must be an integer >= 1"),
    ({"max_generations": 2.5}, "max_generations must be an integer"),
    ({"population_size": 1}, "population_size must be an integer >= 2"),
    ({"max_stall_generations": 0}, "max_stall_generations"),
    ({"function_tolerance": -1e-6}, "function_tolerance"),
    ({"function_tolerance": float("nan")}, "function_tolerance"),
    ({"crossover_fraction": 1.5}, "crossover_fraction"),
    ({"elite_count": -1}, "elite_count must be an integer >= 0"),
    ({"elite_count": 20}, "leaves no children"),
])
def test_invalid_options_refused(kw, msg):
    with pytest.raises(ValueError, match=msg):
        ga.minimize(_sphere, [0, 0], [1, 1], rng=0, **kw)
