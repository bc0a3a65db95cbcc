import numpy as np
import pytest

from gensss.synth import albedo_material


def test_albedo_material_layout_and_sums():
    d = albedo_material(20, 14, 9, rng=1)
    assert d.shape == (3, 280, 81) and d.dtype == np.float64
    alb = d.albedo()
    assert (alb <= 1).all() and (alb > 0).all()
    # Interior rows hold the whole (normalized) kernel: sum = albedo map, to round-off.
    a = np.asarray(d.meta["albedo"])
    np.testing.assert_allclose(alb[:, 4:-4, 4:-4], a[:, 4:-4, 4:-4], rtol=1e-12)
    # Rank 1 per channel on the interior (albedo times one profile).
    rows = [y * 20 + x for y in range(4, 10) for x in range(4, 16)]
    s = np.linalg.svd(d.values[0, rows], compute_uv=False)
    assert s[1] < 1e-12 * s[0]


def test_albedo_material_seeded_and_dtype():
    a = albedo_material(8, 8, 5, rng=0, dtype=np.float32)
    b = albedo_material(8, 8, 5, rng=0, dtype=np.float32)
    c = albedo_material(8, 8, 5, rng=1, dtype=np.float32)
    assert a.dtype == np.float32 and np.array_equal(a.values, b.values)
    assert not np.array_equal(a.values, c.values)


def test_albedo_material_errors():
    with pytest.raises(ValueError, match="kernel"):
        albedo_material(8, 8, 4)
    with pytest.raises(ValueError, match="width"):
        albedo_material(0, 8, 5)
