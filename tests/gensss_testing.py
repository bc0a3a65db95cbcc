"""Small data sets for the tests (importable as ``from gensss_testing import make_data``)."""

from __future__ import annotations

import numpy as np

import gensss as gs


def make_data(width=9, height=8, kernel=5, *, rng=0, dtype=np.float64, rank=None, name="t"):
    """A small non-negative data set: an albedo map times a radial profile, plus a little
    heterogeneity, with zeros where x_o leaves the sample."""
    g = np.random.default_rng(rng)
    N, D = width * height, kernel * kernel
    r = gs.data.radius(kernel)
    prof = np.exp(-r) / np.exp(-r).sum()
    alb = 0.3 + 0.6 * g.random((3, N))
    v = alb[:, :, None] * prof[None, None, :] * 0.9
    if rank is None:
        v = v * (1 + 0.3 * g.random((3, N, D)))
    d = gs.ScatteringData(v.astype(dtype), width=width, height=height, kernel=kernel, name=name)
    mask = gs.data.exit_inside(width, height, kernel)
    return gs.ScatteringData((d.values * mask[None]).astype(dtype), width=width, height=height,
                             kernel=kernel, name=name)
