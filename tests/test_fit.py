import re

import numpy as np
import pytest
import torch

import gensss as gs
from gensss.fit import TransformMisfit, fit
from gensss.metrics import model_rmse
from gensss.model import GenSSSModel
from gensss_testing import make_data

GA_FAST = {"max_generations": 30}


def test_fit_basic(small):
    m = fit(small, K=3, transform=14, rng=0)
    assert isinstance(m, GenSSSModel) and m.K == 3
    rec = m.reconstruct()
    assert rec.shape == small.shape and np.isfinite(rec).all() and rec.min() >= 0
    assert m.fit_seconds > 0 and m.search_seconds > 0 and len(m.history) == 3
    assert set(m.history[0]) == {"generation", "best", "mean", "seconds"}
    # more terms never hurt: K rounds are nested
    e = [model_rmse(m.truncate(k), small) for k in (1, 2, 3)]
    assert e[0] >= e[1] >= e[2]
    assert m.storage_bytes() == gs.storage.gensss_bytes(9, 8, 5, 3)


def test_beats_plain_svd_at_K1(small):
    """The GA may choose the identity (alpha = 1 or range = 0 are inside the bounds), so the
    transformed rank-1 model is never worse than plain SVD beyond the search's sampling."""
    from gensss.factor import rank1_terms

    m = fit(small, K=1, transform=14, rng=0, search_rows=None)
    plain = np.sqrt(np.mean([(small.values[c] - np.dot(*[x.T if i == 0 else x for i, x in
                             enumerate(rank1_terms(small.values[c], 1))])) ** 2
                             for c in range(3)]))
    assert model_rmse(m, small) <= plain * 1.001


def test_same_rng_same_model(small):
    a = fit(small, K=2, rng=7, ga_options=GA_FAST)
    b = fit(small, K=2, rng=7, ga_options=GA_FAST)
    assert a.genes.tobytes() == b.genes.tobytes()
    assert a.F.tobytes() == b.F.tobytes() and a.H.tobytes() == b.H.tobytes()


def test_truncate_equals_direct_fit(small):
    m5 = fit(small, K=5, rng=1, ga_options=GA_FAST)
    m2 = fit(small, K=2, genes=m5.genes)
    np.testing.assert_allclose(m5.truncate(2).reconstruct(), m2.reconstruct(), rtol=1e-10,
                               atol=1e-15)


def test_search_rows_subsample_and_final_on_all_rows(small):
    m = fit(small, K=2, rng=0, search_rows=20, ga_options=GA_FAST)
    assert m.search_rows == 20 and m.F.shape[2] == small.n_texels


@pytest.mark.parametrize("tid", [1, 2, 4, 5, 9, 11, 13, 15])
def test_other_transformations(small, tid):
    m = fit(small, K=2, transform=tid, rng=0, ga_options=GA_FAST)
    rec = m.reconstruct()
    assert np.isfinite(rec).all() and rec.min() >= 0
    if not m.transform.per_channel:
        assert len(m.history) == 1 and np.all(m.genes == m.genes[0])


def test_save_load_roundtrip(tmp_path, small):
    m = fit(small, K=2, rng=0, ga_options=GA_FAST, reading="log")
    p = m.save(tmp_path / "m")
    n = gs.load_model(p)
    assert isinstance(n, GenSSSModel) and n.transform.reading == "log"
    np.testing.assert_array_equal(n.reconstruct(), m.reconstruct())
    assert n.fit_seconds == m.fit_seconds
    np.testing.assert_array_equal(n.history[0]["best"], m.history[0]["best"])
    np.testing.assert_array_equal(m.reconstruct(rows=[3, 5]), m.reconstruct()[:, [3, 5]])


def test_search_summary_says_where_the_seconds_went(tmp_path, small):
    """The line `gensss fit`, `gensss info` and chapter 1 print beside a fit's time: its
    numbers are the model's own record, and search + rounds + rest is the fit's time."""
    m = fit(small, K=3, rng=0, search_rows=20, ga_options={"max_generations": 4})
    line = m.search_summary()
    gens = [g["generations"] for g in m.ga]
    assert gens == [4, 4, 4] and "one GA per channel: 4, 4 and 4 generations" in line
    assert "stopped by the generation limit" in line
    evals = " and ".join(f"{g['n_evaluations']:,}" for g in m.ga).replace(" and ", ", ", 1)
    rows = f"each a rank-1 fit of 20 of the {small.n_texels} rows"
    assert f"{evals} fitness evaluations, {rows}" in line
    times = [float(t) for t in re.findall(r"([\d.]+) s\b(?! each)", line)]
    whole, search, rounds, rest = times[0], times[1], times[2], times[-1]
    # each printed to 2-3 significant digits: the parts add up to the whole within rounding
    assert whole == pytest.approx(m.fit_seconds, rel=5e-3)
    assert search + rounds + rest == pytest.approx(m.fit_seconds, rel=0.05, abs=0.01)
    # a shared transformation has one GA; a loaded model keeps the record; K = 1 one round
    shared = fit(small, K=1, transform=2, rng=0, ga_options={"max_generations": 50})
    line = gs.load_model(shared.save(tmp_path / "s")).search_summary()
    assert "one GA for all three channels" in line and "the rank-1 round on every row" in line
    assert ("stall rule" in line) == (shared.ga[0]["stop_reason"] == "stall")


@pytest.mark.parametrize("K", [0, -2, 26])
def test_bad_K(small, K):
    with pytest.raises(ValueError, match="K must be in"):
        fit(small, K=K)


def test_bad_args(small):
    with pytest.raises(ValueError, match="unknown transformation"):
        fit(small, transform=99)
    with pytest.raises(TypeError, match="ScatteringData"):
        fit(np.ones((3, 4, 9)))
    with pytest.raises(ValueError, match="genes must have shape"):
        fit(small, genes=np.ones((3, 5)))
    with pytest.raises(ValueError, match=r"outside the bounds .*: alpha = 100.0 on channel R"):
        fit(small, genes=np.array([100.0, 1.0]))
    with pytest.raises(ValueError, match="genes must be finite"):  # NaN compares False
        fit(small, genes=np.array([np.nan, 1.0]))
    with pytest.raises(TypeError, match="rng must be None, a non-negative integer seed"):
        fit(small, rng="abc")
    with pytest.raises(TypeError, match="rng must be"):
        fit(small, rng=-1)
    with pytest.raises(ValueError, match="search_rows"):
        fit(small, search_rows=0)
    # 2.5 ran on 2 rows, True on 1, "3" raised "'>=' not supported"; one row is rank 1, so
    # every member of the population scored ~0 and the genes came out arbitrary
    for bad in (2.5, True, "3"):
        with pytest.raises(TypeError, match="search_rows must be an integer number of rows"):
            fit(small, search_rows=bad)
    with pytest.raises(ValueError, match="one row is exactly rank 1"):
        fit(small, search_rows=1)


def test_model_file_errors(tmp_path, small):
    m = fit(small, K=1, rng=0, ga_options={"max_generations": 2})
    p = m.save(tmp_path / "m.npz")
    raw = p.read_bytes()
    (tmp_path / "trunc.npz").write_bytes(raw[: len(raw) // 2])
    with pytest.raises(ValueError, match="corrupt or truncated"):
        gs.load_model(tmp_path / "trunc.npz")
    (tmp_path / "junk.npz").write_bytes(b"hello")
    with pytest.raises(ValueError, match="corrupt or truncated"):
        gs.load_model(tmp_path / "junk.npz")
    with pytest.raises(FileNotFoundError):
        gs.load_model(tmp_path / "none.npz")
    with pytest.raises(FileNotFoundError, match="does not exist"):
        m.save(tmp_path / "nodir" / "m.npz")
    # a newer format version
    import io
    import json
    import zipfile

    with np.load(p) as z:
        arrays = {k: z[k] for k in z.files}
    head = json.loads(arrays.pop("__header__").tobytes())
    head["format_version"] = 99
    buf = io.BytesIO()
    np.savez(buf, __header__=np.frombuffer(json.dumps(head).encode(), np.uint8), **arrays)
    (tmp_path / "new.npz").write_bytes(buf.getvalue())
    with pytest.raises(ValueError, match="newer"):
        gs.load_model(tmp_path / "new.npz")
    assert zipfile.is_zipfile(p)


def test_float32_vs_float64_within_1_percent():
    d64 = make_data(12, 10, 7, rng=3)
    d32 = gs.ScatteringData(d64.values.astype(np.float32), width=12, height=10, kernel=7)
    e64 = model_rmse(fit(d64, K=3, rng=0), d64)
    e32 = model_rmse(fit(d32, K=3, rng=0), d64)
    assert abs(e32 - e64) / e64 < 0.01


@pytest.mark.parametrize("tid", [14, 10])
@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_power_kernel_equals_generic_fitness(tid, dtype):
    """The specialised power kernel (separable error, clip columns dense) against the generic
    elementwise path on the same members, including members whose reconstruction exceeds
    the channel maximum (the clip columns) and genes at their bounds."""
    import torch

    from gensss import transforms
    from gensss.fit import channel_max, make_fitness

    d = make_data(11, 9, 7, rng=8, dtype=dtype)
    t = transforms.get(tid)
    lo, hi = t.bounds(d)
    g = np.random.default_rng(1)
    pop = np.vstack([lo + g.random((14, len(lo))) * (hi - lo), lo, hi,
                     np.where(np.arange(len(lo)) == 0, lo, hi)])
    A = torch.from_numpy(np.asarray(d.values))
    sc = channel_max(d.values)
    tdt = torch.float64 if dtype == np.float64 else torch.float32
    clip_cols = 0
    for c in range(3):
        fast = make_fitness(A[[c]], t, d.radius, sc[[c]], dtype=tdt, tol=1e-12)
        slow = make_fitness(A[[c]], t, d.radius, sc[[c]], dtype=tdt, tol=1e-12, fast=False)
        assert fast.state["kernel"] == "power" and slow.state["kernel"] == "generic"
        f, s = fast(pop), slow(pop)
        # float64: the two differ by round-off in the expansion (cancels ||A||^2, ~1e3
        # times the error here): 1e-9. float32: T and the generic inverse are float32, the
        # kernel's error float64: 1e-4, far below the differences the GA ranks on.
        np.testing.assert_allclose(f, s, rtol=1e-9 if dtype == np.float64 else 1e-4)
        clip_cols += fast.state["clip_cols"]
    assert clip_cols > 0  # the dense clip columns were exercised, not only the expansion


def test_power_kernel_scores_near_perfect_members_as_the_generic_path():
    """One entry 1e12 above the rest: the kernel's expansion ||Z||² - 2<Z, A> + ||A||²
    cancelled to round-off and clamped at 0 for every member ("a perfect fit"; measured
    [7.0e-7, 0, 0] against the generic [7.0e-7, 4.5e-12, 4.5e-12]), so the GA chose at
    random. Such members are scored densely now: equal to the generic path to 1e-9."""
    import torch

    from gensss import transforms
    from gensss.fit import make_fitness

    d = make_data(6, 5, 5, rng=2)
    v = d.values.copy()
    v[0, 14, 2] = v[0].max() * 1e12
    A = torch.from_numpy(v[:1])
    pop = np.array([[0.3, 1.0], [1.0, 2.0], [2.8, 0.9]])
    t = transforms.get(14)
    f, g = (make_fitness(A, t, d.radius, np.array([v[0].max()]), dtype=torch.float64,
                         fast=fast) for fast in (True, False))
    got, want = f(pop), g(pop)
    assert f.state["dense"] > 0 and (got > 0).all()
    np.testing.assert_allclose(got, want, rtol=1e-9)



@pytest.mark.parametrize("opts, msg", [
    ({"max_generations": -1}, "max_generations must be an integer >= 1"),
    ({"generations": 5}, "unknown option"),
    ([("max_generations", 5)], "must be a dict"),
])
def test_bad_ga_options(small, opts, msg):
    with pytest.raises((ValueError, TypeError), match=msg):
        gs.fit(small, K=1, ga_options=opts)


@pytest.mark.parametrize("dev, msg", [("cuda", "device 'cuda'"), ("nonsense", "not a torch"),
                                      ("meta", "not meta")])
def test_bad_device_refused_first(dev, msg):
    if dev == "cuda" and torch.cuda.is_available():
        pytest.skip("this torch has CUDA")
    with pytest.raises(ValueError, match=msg):
        gs.fit("not even data", device=dev)


@pytest.mark.parametrize("tid", [14, 2])  # per channel (three searches) and one RGB search
def test_progress_bars_end_full_and_do_not_redraw_per_generation(small, tid, capsys):
    # max_generations None is ga.minimize's own default (100 a gene); the bar's total used
    # to multiply it (TypeError). A search that stalls early ended its bar at e.g. 26 %.
    m = gs.fit(small, K=1, transform=tid, rng=0, progress=True,
               ga_options={"max_generations": None})
    gens = sum(g["generations"] for g in m.ga)
    assert gens < 100 * len(m.ga) * m.genes.shape[1]  # stalled before the limit
    err = capsys.readouterr().err
    search = [s for s in err.replace("\n", "\r").split("\r") if s.startswith("GA search")]
    assert "100%" in search[-1] and f"{gens}/{gens}" in search[-1], search[-1]
    # set_postfix refreshed the bar once per generation: a log file got a line each. tqdm's
    # own pace (every 0.1 s) gives a few redraws for these ~1 ms generations; half the
    # generations is a bound only a machine 50x slower than this one would reach.
    assert len(search) < gens / 2, (len(search), gens)


def test_a_transformation_no_better_than_zeros_warns():
    """Data in units a thousand times too large for an unnormalized transformation's genes
    (R' of 1e20): the GA's best rank-1 fit had relative RMSE 6111 and the model came out
    17,000 x the data, silently. It now warns, naming the transformation, the channel, the
    relative RMSE and what to do; at R' <= 1 it does not."""
    d = make_data(8, 8, 5, rng=5)
    big = gs.ScatteringData(d.values * 1e20, width=8, height=8, kernel=5, name="counts")
    with pytest.warns(TransformMisfit, match=r"transformation 4 on channel\(s\) [RGB] of counts "
                                             r".* no better than a model of zeros .* "
                                             r"max-normalized transformation \(IDs 10-15\)"):
        fit(big, K=2, transform=4, rng=0, ga_options={"max_generations": 8}, progress=False)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fit(d, K=2, transform=4, rng=0, ga_options={"max_generations": 8}, progress=False)


def test_given_genes_no_better_than_zeros_warn():
    """Transformation 1 at alpha = 0.02, its lower bound, given as genes: the model came out
    1.8e6 times the data's largest value (relative RMSE 5.6e5), silently (only the GA's own
    fitness was checked). At genes that suit the data it stays quiet."""
    import warnings

    d = make_data(10, 9, 7, rng=7)
    with pytest.warns(TransformMisfit, match=r"transformation 1 with the genes given, on "
                                             r"channel\(s\) RGB .* no better than a model of "
                                             r"zeros"):
        fit(d, K=3, transform=1, genes=np.full((3, 1), 0.02))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fit(d, K=3, transform=1, genes=np.full((3, 1), 0.5))


def test_a_transformation_that_underflows_to_zero_is_refused():
    """R'^2 of float32 values of 1e-26 is below float32's smallest number: the model was all
    zeros (relative RMSE 1.0) without a word, where an overflow was refused by name."""
    v = (make_data(10, 9, 7, rng=5).values * 1e-25).astype(np.float32)
    s = gs.ScatteringData(v, width=10, height=9, kernel=7)
    with pytest.raises(ValueError, match="transformation 1 with genes \\[2.0\\] underflows to "
                                         "zero on channel R .* float32.*give the data as float64"):
        fit(s, K=3, transform=1, genes=np.full((3, 1), 2.0))
    m = fit(gs.ScatteringData(v.astype(np.float64), width=10, height=9, kernel=7), K=3,
            transform=1, genes=np.full((3, 1), 2.0))  # float64 holds 1e-52
    assert (m.reconstruct() > 0).any()


def test_offset_power_fits_small_data_as_well_as_unit_data():
    # ID 3 on data of 1e-20 and 1e-30: every candidate scored 1.0 (the offset power lost
    # its digits) and the model was all zero (relative RMSE 1.0); now the relative RMSE is
    # that of the same data at 1 (0.179 here). Tolerance 5 %: the GA sees other numbers at
    # another scale (the offset's range is fixed), so its genes may differ a little.
    from gensss.metrics import relative_rmse

    d = make_data(8, 8, 5, rng=5)
    ref = relative_rmse(fit(d, K=3, transform=3, rng=0, ga_options={"max_generations": 8},
                            progress=False).reconstruct(), d.values)
    for c in (1e-20, 1e-30):
        s = gs.ScatteringData(d.values * c, width=8, height=8, kernel=5)
        m = fit(s, K=3, transform=3, rng=0, ga_options={"max_generations": 8}, progress=False)
        assert relative_rmse(m.reconstruct(), s.values) == pytest.approx(ref, rel=0.05), c


def test_factors_past_float32_are_refused_not_saved_as_inf():
    # float32 data near 1e38: h = s v overflowed to inf in the model's float32 factors; the
    # model reconstructed 3.4 x the data's maximum, saved, and then failed to load.
    d = make_data(8, 8, 5, rng=5)
    v = (d.values * (1e38 / d.values.max())).astype(np.float32)
    with pytest.raises(ValueError, match=r"factors of channel R of the data overflow float32 "
                                         r".* give the data as float64"):
        fit(gs.ScatteringData(v, width=8, height=8, kernel=5), K=3, transform=1,
            genes=np.ones((3, 1)), progress=False)
    m = fit(gs.ScatteringData(v.astype(np.float64), width=8, height=8, kernel=5), K=3,
            transform=1, genes=np.ones((3, 1)), progress=False)
    assert np.isfinite(m.H).all() and np.isfinite(m.reconstruct()).all()
