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
])
def test_bad_bounds(lo, hi, msg):
    with pytest.raises(ValueError, match=msg):
        ga.minimize(sphere, lo, hi)


def test_fitness_shape_checked():
    with pytest.raises(ValueError, match="one value per row"):
        ga.minimize(lambda p: np.zeros(3), [0], [1], rng=0)
