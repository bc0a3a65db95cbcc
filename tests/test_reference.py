"""The fast path against the naive reference (the correctness oracle)."""

import numpy as np
import torch

import gensss as gs
from gensss import reference, transforms
from gensss.fit import channel_max, make_fitness
from gensss.metrics import model_rmse
from gensss_testing import make_data


def test_batched_fitness_equals_reference_fitness():
    d = make_data(10, 9, 7, rng=4)
    t = transforms.get(14)
    sc = channel_max(d.values)
    lo, hi = t.bounds(d)
    pop = lo + np.random.default_rng(0).random((12, 2)) * (hi - lo)
    A = torch.from_numpy(np.asarray(d.values))
    fast = make_fitness(A[[1]], t, d.radius, sc[[1]], dtype=torch.float64, tol=1e-13)(pop)
    slow = np.array([reference.fitness(d.values[1], t, g, d.radius, sc[1]) for g in pop])
    # float64 power iteration converged to 1e-13 against LAPACK: 1e-6 relative covers the
    # first-order effect of the singular vector's residual error on the RMSE
    np.testing.assert_allclose(fast, slow, rtol=1e-6)


def test_same_genes_same_model():
    d = make_data(10, 9, 7, rng=5)
    ref = reference.fit(d, K=3, rng=0, ga_options={"max_generations": 8})
    fast = gs.fit(d, K=3, genes=ref.genes)
    np.testing.assert_allclose(fast.reconstruct(), ref.reconstruct(), rtol=1e-8, atol=1e-14)


def test_fast_fit_as_accurate_as_reference():
    d = make_data(12, 10, 7, rng=6)
    ref = reference.fit(d, K=3, rng=0)
    fast = gs.fit(d, K=3, rng=0, search_rows=None)
    e_ref, e_fast = model_rmse(ref, d), model_rmse(fast, d)
    # both GAs stall at 1e-6 relative change of a relative RMSE; they take different random
    # paths, so the final RMSEs agree to the GA's resolution on this tiny problem: 0.5 %
    assert e_fast <= e_ref * 1.005
