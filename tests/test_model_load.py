"""Model and data files that must be refused on load, with the file's name in the message."""

import io
import json
import zipfile

import numpy as np
import pytest

import gensss as gs
from gensss_testing import make_data


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    d = make_data()
    m = gs.fit(d, K=2, genes=np.ones((3, 2)))
    p = tmp_path_factory.mktemp("m") / "m.npz"
    m.save(p)
    return p


def _rewrite(src, dst, arrays=None, header=None):
    """Copy a model file, replacing some arrays and/or editing the JSON header."""
    with np.load(src) as z:
        a = {k: z[k] for k in z.files}
    h = json.loads(a["__header__"].tobytes().decode())
    if header is not None:
        h = header(h)
    a["__header__"] = np.frombuffer(json.dumps(h).encode(), dtype=np.uint8)
    a.update(arrays or {})
    buf = io.BytesIO()
    np.savez(buf, **a)
    dst.write_bytes(buf.getvalue())
    return dst


def _F(p):
    with np.load(p) as z:
        return z["F"].copy()


@pytest.mark.parametrize("edit, msg", [
    (lambda F: {"F": np.where(np.arange(F.size).reshape(F.shape) == 3, np.nan, F)}, "NaN"),
    (lambda F: {"H": np.full((3, 2, 25), np.inf)}, "NaN or Inf"),
    (lambda F: {"F": F.astype(np.complex128)}, "not real numbers"),
    (lambda F: {"F": F.astype(np.int64)}, "not float32 or float64"),
    (lambda F: {"F": F.astype(np.float32)}, "differ in dtype"),
])
def test_bad_arrays_refused(saved, tmp_path, edit, msg):
    p = _rewrite(saved, tmp_path / "bad.npz", arrays=edit(_F(saved)))
    with pytest.raises(ValueError, match=msg) as e:
        gs.load_model(p)
    assert str(p) in str(e.value)


@pytest.mark.parametrize("edit, msg", [
    (lambda h: [1, 2], "must be a JSON object"),
    (lambda h: {**h, "width": "9"}, "'width' must be a positive integer"),
    (lambda h: {**h, "kernel": 4}, "'kernel' must be an odd"),
    (lambda h: {**h, "width": True}, "'width' must be a positive integer"),
    (lambda h: {**h, "fit_seconds": "fast"}, "'fit_seconds' must be a finite number"),
    (lambda h: {**h, "params": []}, "'params' must be a JSON object"),
    (lambda h: {**h, "pitch_mm": -0.2}, "'pitch_mm' must be a positive finite number or null"),
    (lambda h: {**h, "pitch_mm": "0.2"}, "'pitch_mm' must be a positive finite number or null"),
    (lambda h: {**h, "params": {**h["params"], "K": "2"}}, "'params.K'"),
    (lambda h: {**h, "params": {**h["params"], "reading": 3}}, "'params.reading'"),
    (lambda h: {**h, "params": {**h["params"], "K": 3}}, "K = 3"),
    (lambda h: {**h, "width": 10}, "do not fit"),
    (lambda h: {**h, "kind": ["gensss"]}, "unknown model kind"),
])
def test_bad_header_refused(saved, tmp_path, edit, msg):
    p = _rewrite(saved, tmp_path / "bad.npz", header=edit)
    with pytest.raises(ValueError, match=msg) as e:
        gs.load_model(p)
    assert str(p) in str(e.value)


def test_good_model_still_loads(saved, tmp_path):
    p = _rewrite(saved, tmp_path / "same.npz")
    m = gs.load_model(p)
    assert m.K == 2 and np.array_equal(m.F, _F(saved))


def test_truncated_zip(saved, tmp_path):
    raw = saved.read_bytes()
    (tmp_path / "t.npz").write_bytes(raw[: len(raw) // 2])
    with pytest.raises(ValueError, match="corrupt or truncated"):
        gs.load_model(tmp_path / "t.npz")
    assert zipfile.is_zipfile(saved)


def _edit_sidecar(tmp_path, edit, data=None):
    d = data if data is not None else make_data()
    d.save(tmp_path / "d")
    js = tmp_path / "d.json"
    h = json.loads(js.read_text())
    del h["sidecar_sha256"]  # a deliberate edit, past the seal to the field checks
    js.write_text(json.dumps(edit(h)))
    return tmp_path / "d.npy"


@pytest.mark.parametrize("edit, msg", [
    (lambda h: {**h, "allow_negative": "no"}, "'allow_negative' must be true or false"),
    (lambda h: {**h, "width": 9.0}, "'width' must be a positive integer"),
    (lambda h: {**h, "pitch_mm": "1"}, "'pitch_mm' must be a positive number"),
    (lambda h: {**h, "meta": []}, "'meta' must be a JSON object"),
    (lambda h: {**h, "name": 5}, "'name' must be a string"),
    (lambda h: {**h, "shape": "3,72,25"}, "'shape' must be a list"),
    (lambda h: {**h, "dtype": "complex128"}, "'dtype' must be"),
    (lambda h: {**h, "sha256": 12}, "'sha256' must be a hex"),
    (lambda h: [h], "must be a JSON object"),
    (lambda h: "gensss", "must be a JSON object"),
    (lambda h: {k: v for k, v in h.items() if k != "kernel"}, "lacks the field 'kernel'"),
])
def test_bad_sidecar_field_types(tmp_path, edit, msg):
    p = _edit_sidecar(tmp_path, edit)
    with pytest.raises(ValueError, match=msg) as e:
        gs.load_data(p)
    assert "d.json" in str(e.value)


def test_width_and_height_swapped(tmp_path):
    d = make_data(9, 8, 5)           # zeros where x_o leaves the 9 x 8 sample
    p = _edit_sidecar(tmp_path, lambda h: {**h, "width": 8, "height": 9}, data=d)
    with pytest.raises(ValueError, match="look swapped") as e:
        gs.load_data(p)
    assert "d.json" in str(e.value)
    # data that ignore the zero-outside convention are not second-guessed
    v = np.full((3, 72, 25), 0.01)
    q = tmp_path / "q"
    gs.ScatteringData(v, width=9, height=8, kernel=5).save(q)
    assert gs.load_data(q).width == 9


def _write_npy_with_sidecar(tmp_path, arr):
    """A .npy of any content with a float64 sidecar whose hash matches it."""
    d = make_data()
    d.save(tmp_path / "d")
    np.save(tmp_path / "d.npy", arr)
    js = tmp_path / "d.json"
    h = json.loads(js.read_text())
    h["sha256"] = gs.data.sha256_file(tmp_path / "d.npy")
    del h["sidecar_sha256"]
    js.write_text(json.dumps(h))
    return tmp_path / "d.npy"


@pytest.mark.parametrize("arr, msg", [
    (make_data().values.astype(np.complex128), "not float32 or float64"),
    (make_data().values.astype(np.int32), "not float32 or float64"),
    (np.where(make_data().values > 0.01, np.nan, make_data().values), "NaN or Inf"),
    (np.where(make_data().values > 0.01, np.inf, make_data().values), "NaN or Inf"),
])
def test_bad_data_arrays(tmp_path, arr, msg):
    p = _write_npy_with_sidecar(tmp_path, arr)
    with pytest.raises(ValueError, match=msg) as e:
        gs.load_data(p)
    assert str(tmp_path) in str(e.value)


def test_allow_negative_must_be_bool():
    with pytest.raises(TypeError, match="allow_negative must be True or False"):
        gs.ScatteringData(np.zeros((3, 4, 9)), width=2, height=2, kernel=3, allow_negative="no")


def test_directory_is_not_a_data_set(tmp_path):
    with pytest.raises(IsADirectoryError, match="is a directory"):
        gs.load_data(tmp_path)


FITS = {"gensss": lambda d: gs.fit(d, K=2, genes=np.ones((3, 2))),
        "svd": {"K": 2}, "tucker": {"rank": 3, "degree": 3},
        "nmf": {"rank": 2, "n_clusters": 3, "rng": 0}, "subedit": {"n_samples": 6},
        "homogeneous": {}, "blend": {"n_bases": 4, "subset": 2, "rng": 0}}


@pytest.mark.parametrize("kind", list(FITS))
def test_every_model_keeps_its_datas_pitch(kind, tmp_path):
    # A model file held no texel pitch, so `python -m gensss render model.npz` of one's own
    # data (no recipe to look the pitch up in) failed ("no texel pitch known; pass
    # pitch_mm=", an option the command did not have) and render_in_scene placed a model at
    # 1 mm a texel whatever its data's pitch.
    from gensss import baselines

    d = make_data()
    d.pitch_mm = 0.35
    fit = FITS[kind]
    m = fit(d) if callable(fit) else baselines.fit(kind, d, **fit)
    assert m.kind == kind and m.pitch_mm == 0.35
    back = gs.load_model(m.save(tmp_path / "m"))
    assert back.pitch_mm == 0.35
    if kind == "gensss":
        assert m.truncate(1).pitch_mm == 0.35


def test_a_model_file_without_a_pitch_still_loads_and_says_what_to_pass(saved, tmp_path):
    from gensss.render.pipeline import material_geometry
    from gensss.render.scene import load_scene

    def drop(h):
        h.pop("pitch_mm", None)
        return h

    m = gs.load_model(_rewrite(saved, tmp_path / "old.npz", header=drop))
    assert m.pitch_mm is None
    sphere = load_scene("sphere")
    with pytest.raises(ValueError, match="no texel pitch known.*--pitch-mm"):
        material_geometry(m, sphere)
    assert material_geometry(m, sphere, 0.2) == (9, 8, 5, 0.2)
    assert material_geometry(gs.load_model(saved), sphere)[3] == 1.0  # make_data's pitch


def test_a_model_of_mixed_dtypes_is_refused_when_built():
    """F float32 with H float64 was built, reconstructed and saved, and then its file would
    not load ("F and H differ in dtype"). Also: reconstruct([]) gives no rows (it said "rows
    must be ... integer indices; got float64")."""
    d = make_data(6, 5, 5, rng=2, dtype=np.float32)
    m = gs.fit(d, K=2, rng=0, ga_options={"max_generations": 3})
    kw = dict(genes=m.genes, scale=m.scale, transform_id=14, reading=m.transform.reading,
              width=6, height=5, kernel=5)
    with pytest.raises(ValueError, match=r"F \(float32\) and H \(float64\) must be float32 or "
                       "float64, both the same"):
        gs.model.GenSSSModel(F=m.F, H=m.H.astype(np.float64), **kw)
    assert m.reconstruct([]).shape == (3, 0, 25) == m.reconstruct(()).shape
    from gensss import baselines

    assert baselines.fit("svd", d, K=1).reconstruct([]).shape == (3, 0, 25)
