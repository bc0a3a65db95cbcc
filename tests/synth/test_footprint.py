"""Texel-footprint integration against brute-force Gauss-Legendre references."""

import numpy as np
import pytest
import torch

from gensss.data import offsets
from gensss.synth.dipole import (
    JENSEN_COEFFICIENTS,
    MODELS,
    eval_profile,
    profile_params,
    total_reflectance,
)
from gensss.synth.footprint import map_fields, texel_integrals, texel_rules, texel_sum


def _reference(p, k, pitch, n=40):
    x, w = np.polynomial.legendre.leggauss(n)
    x, w = x / 2 * pitch, w / 2 * pitch
    X, Y = np.meshgrid(x, x)
    Wt = np.outer(w, w)
    pp = map_fields(p, lambda v: np.asarray(v)[:, None, None])
    return np.stack([(eval_profile(pp, ((X + dx) ** 2 + (Y + dy) ** 2)[None]) * Wt).sum((1, 2))
                     for dy, dx in offsets(k) * pitch], 1)


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("pitch", [0.1, 0.5])
def test_texel_integrals_match_reference(model, pitch):
    m = JENSEN_COEFFICIENTS["marble"]
    p = profile_params(np.array(m["sigma_a"]), np.array(m["sigma_s"]), np.array(1.5), model)
    k = 13
    got = texel_integrals(p, k, pitch)
    ref = _reference(p, k, pitch)
    rho = np.abs(offsets(k)).max(1)
    # Centre: exact disc + 12x12 polar corners, 1e-9 relative; rings up to 4 (orders >= 3):
    # 1e-3; the midpoint rule far out: 1e-2; the row sum: 1e-3 (tail texels are small).
    np.testing.assert_allclose(got[:, rho == 0], ref[:, rho == 0], rtol=1e-9)
    np.testing.assert_allclose(got[:, rho <= 4], ref[:, rho <= 4], rtol=1e-3)
    np.testing.assert_allclose(got, ref, rtol=1e-2)
    np.testing.assert_allclose(got.sum(1), ref.sum(1), rtol=1e-3)


def test_large_kernel_sums_to_total_reflectance():
    # A kernel of +-30 mm holds all but <0.2 % of marble's (long) profile.
    m = JENSEN_COEFFICIENTS["marble"]
    p = profile_params(np.array(m["sigma_a"]), np.array(m["sigma_s"]), np.array(1.5))
    got = texel_integrals(p, 121, 0.5).sum(1)
    want = total_reflectance(m["sigma_a"], m["sigma_s"], 1.5)
    assert np.all(got <= want) and np.all(got > 0.998 * want)


def test_torch_texel_sum_equals_numpy():
    # Same formula, in place and reordered: agreement to float64 round-off (1e-12).
    m = JENSEN_COEFFICIENTS["skin1"]
    for model in MODELS:
        p = profile_params(np.array(m["sigma_a"]), np.array(m["sigma_s"]), np.array(1.3), model)
        for g in texel_rules(9, 0.4):
            want = eval_profile(map_fields(p, lambda v: v[:, None, None]), g.r2[None]) @ g.w
            pt = map_fields(p, lambda v: torch.as_tensor(v)[:, None, None])
            got = texel_sum(pt, torch.as_tensor(g.r2), torch.as_tensor(g.w))
            np.testing.assert_allclose(got.numpy(), want, rtol=1e-12)
