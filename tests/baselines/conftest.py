"""Small synthetic data sets for the baseline tests (made here; no gensss.synth needed)."""

from __future__ import annotations

import numpy as np
import pytest

import gensss as gs

W, H = 12, 10


def diffuse(width: int = W, height: int = H, kernel: int = 7, *, rng: int = 0,
            peak: float = 1.0, vein: bool = False) -> gs.ScatteringData:
    """A heterogeneous, non-separable diffuse material: per-texel albedo and mean free path,
    an exit-point modulation (so it is *not* of the sqrt(R(x_i) R(x_o)) form, which SubEdit
    represents exactly and would bias the comparison), an
    optional extra peak at d = 0 and an optional blocking vein (column x = width // 2) that
    zeroes every response crossing it."""
    g = np.random.default_rng(rng)
    n = width * height
    r = gs.data.radius(kernel)
    d = gs.data.offsets(kernel)
    alb = g.uniform(0.2, 0.9, (3, n))
    mfp = g.uniform(0.8, 2.5, (3, n))
    prof = np.exp(-r[None, None, :] / mfp[:, :, None]) / (1.0 + r[None, None, :])
    ys, xs = np.divmod(np.arange(n), width)
    mod = 1.0 + 0.3 * np.sin(0.7 * (xs[:, None] + d[None, :, 1]) + 0.4 * ys[:, None])
    v = prof * mod[None]
    v[:, :, kernel * kernel // 2] *= peak
    ok = gs.data.exit_inside(width, height, kernel)
    if vein:
        ox = xs[:, None] + d[None, :, 1]
        cross = (xs[:, None] < width // 2) != (ox < width // 2)
        ok = ok & ~cross
    v = v * ok[None]
    v = v / v.sum(axis=2, keepdims=True).clip(1e-300) * alb[:, :, None]
    return gs.ScatteringData(v, width=width, height=height, kernel=kernel, name="test")


@pytest.fixture
def data() -> gs.ScatteringData:
    return diffuse()


def rel_max(a: np.ndarray, b: np.ndarray) -> float:
    """max |a − b| / max |b|."""
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-300))
