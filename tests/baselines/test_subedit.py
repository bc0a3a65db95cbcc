import numpy as np
import pytest

import gensss as gs
from gensss.baselines.subedit import (
    SubEditModel,
    _hat_basis,
    fit_subedit,
    subedit_bytes,
    subedit_knots,
)
from gensss.data import exit_index, exit_inside
from gensss.model import load_model
from gensss.storage import format_size

from .conftest import H, W, diffuse, rel_max

N = W * H


def planted(k: int, S: int = 12, seed: int = 0) -> gs.ScatteringData:
    """Exactly a SubEdit model: exp(L_{x_i}(|d|) + L_{x_i+d}(|d|)), 0 outside the sample."""
    g = np.random.default_rng(seed)
    kn = subedit_knots(k, S)
    Phi = _hat_basis(k, kn)
    logp = -kn / 2 + np.log(g.uniform(0.3, 1, (3, N, len(kn))))
    o, ok = exit_index(W, H, k, np.arange(N))
    v = np.where(ok, np.exp(logp @ Phi.T + np.einsum("cnds,ds->cnd", logp[:, o], Phi)), 0)
    return gs.ScatteringData(v, width=W, height=H, kernel=k)


@pytest.mark.parametrize("k, S", [(1, 12), (5, 12), (9, 12), (9, 6)])
def test_recovers_planted(k, S):
    # CG stops at a 1e-9 relative residual of the normal equations; in the log domain that
    # is ~1e-8 relative in R. 1e-6 leaves margin for the conditioning of the gather.
    d = planted(k, S)
    m = fit_subedit(d, S)
    assert rel_max(m.reconstruct(), d.values) < 1e-6


def test_knots():
    assert subedit_knots(1).tolist() == [0.0]
    np.testing.assert_allclose(subedit_knots(5), [0, 1, 2 ** .5, 2, 5 ** .5, 8 ** .5])
    kn = subedit_knots(39, 12)
    assert len(kn) == 12 and kn[0] == 0 and kn[1] == 1
    assert np.isclose(kn[-1], 19 * 2 ** .5) and np.all(np.diff(kn) > 0)


def test_storage_hand_count_and_table3():
    assert subedit_bytes(W, H, 9, 12) == 3 * N * 12 * 8
    assert subedit_bytes(W, H, 5, 12) == 3 * N * 6 * 8          # k = 5: 6 distinct radii
    # Table 3: 12 doubles per texel and channel reproduce SubEdit's sizes (13 for yellow wax)
    assert format_size(subedit_bytes(88, 232, 35, 12)) == "5.61 MB"
    assert format_size(subedit_bytes(110, 110, 39, 13)) == "3.60 MB"


def test_outside_is_zero_inside_positive_round_trip(tmp_path, data):
    m = fit_subedit(data)
    rec = m.reconstruct()
    ok = exit_inside(data.width, data.height, data.kernel)
    assert np.all(rec[:, ~ok] == 0) and np.all(rec[:, ok] > 0) and np.isfinite(rec).all()
    assert m.storage_bytes() == subedit_bytes(W, H, 7, 12)
    m2 = load_model(m.save(tmp_path / "se"))
    assert isinstance(m2, SubEditModel) and m2.n_samples == m.n_samples
    np.testing.assert_array_equal(m2.reconstruct(), rec)
    np.testing.assert_array_equal(m.reconstruct(rows=[0, 119]), rec[:, [0, 119]])


def test_zero_entries_floored_not_fatal():
    d = diffuse(vein=True)
    m = fit_subedit(d, floor=1e-9)
    rec = m.reconstruct()
    assert np.isfinite(rec).all() and rec.min() >= 0
    # A product of two radial profiles cannot block light at a vein: it leaks across it
    # (here ~0.8 % of the peak at worst). A limitation of the model, bounded, not a blow-up.
    blocked = (d.values == 0) & exit_inside(d.width, d.height, d.kernel)[None]
    assert rec[blocked].max() < 2e-2 * d.values.max()


@pytest.mark.parametrize("kw, err, match", [
    ({"n_samples": 0}, ValueError, "n_samples must be >= 1"),
    ({"floor": 0.0}, ValueError, "floor must be > 0"),
    ({"n_samples": 1.5}, TypeError, "n_samples must be an integer"),
])
def test_bad_parameters(kw, err, match, data):
    with pytest.raises(err, match=match):
        fit_subedit(data, **kw)


def test_per_channel_samples_planted_and_counted(tmp_path):
    # Channel c planted with S_c samples, fitted with the same counts: recovered as in
    # test_recovers_planted; storage N·ΣS_c doubles; the counts survive a round trip.
    k, Sc = 9, (7, 6, 6)
    parts = [planted(k, S, seed=c).values[c] for c, S in enumerate(Sc)]
    d = gs.ScatteringData(np.stack(parts), width=W, height=H, kernel=k)
    m = fit_subedit(d, Sc)
    assert m.n_samples == Sc and m.storage_bytes() == N * sum(Sc) * 8
    assert subedit_bytes(W, H, k, Sc) == N * 19 * 8
    assert rel_max(m.reconstruct(), d.values) < 1e-6
    m2 = load_model(m.save(tmp_path / "se3"))
    assert m2.n_samples == Sc
    np.testing.assert_array_equal(m2.reconstruct(), m.reconstruct())


def test_fft_operator_matches_explicit_gather(data):
    # The image-form normal operator against AᵀA built from the explicit gather over the
    # flattened (x, d) grid (the definition): agree to round-off of the FFT (~1e-15).
    from gensss.baselines.subedit import _NormalOperator
    k, S = data.kernel, 4
    kn = subedit_knots(k, S)
    Phi = _hat_basis(k, kn)
    o, ok = exit_index(W, H, k, np.arange(N))
    l = np.random.default_rng(0).normal(size=(2, N, S))
    A = l @ Phi.T                                                       # (2, N, D)
    fwd = (A + A[:, o, np.arange(k * k)]) * ok
    ref = np.zeros_like(l)
    ref += fwd @ Phi
    np.add.at(ref, (slice(None), o[ok]), (fwd[:, ok][..., None] * Phi[np.nonzero(ok)[1]]))
    got = _NormalOperator(W, H, k, Phi)(l)
    assert rel_max(got, ref) < 1e-12


def test_bad_per_channel_samples(data):
    with pytest.raises(ValueError, match="three ints"):
        fit_subedit(data, (4, 5))
