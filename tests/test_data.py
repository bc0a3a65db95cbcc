import json
import time

import numpy as np
import pytest

import gensss as gs
from gensss_testing import make_data


def test_layout_and_geometry(small):
    assert small.shape == (3, 72, 25)
    assert small.centre == 12 and tuple(small.offsets[12]) == (0, 0)
    assert tuple(small.offsets[0]) == (-2, -2) and tuple(small.offsets[1]) == (-2, -1)
    np.testing.assert_allclose(small.radius[0], np.hypot(2, 2))
    # row sums are the albedo
    np.testing.assert_allclose(small.albedo().reshape(3, -1), small.values.sum(2))


def test_from_full_to_full_roundtrip():
    rng = np.random.default_rng(1)
    W, H, k = 5, 4, 3
    N = W * H
    full = rng.random((3, N, N))
    d = gs.ScatteringData.from_full(full, width=W, height=H, kernel=k)
    # d = x_o - x_i: the texel right of x_i is offset (0, +1), column 5 of a 3x3 kernel
    i = 1 * W + 2
    assert d.values[0, i, 5] == full[0, i, i + 1]
    assert d.values[0, i, 7] == full[0, i, i + W]   # (dy, dx) = (1, 0)
    # x_o outside the sample is 0: texel (0, 0) has no left neighbour
    assert d.values[0, 0, 3] == 0 and d.values[0, 0, 0] == 0
    back = d.to_full()
    # inside the kernel the full matrix is reproduced exactly, beyond it it is 0
    ys, xs = np.divmod(np.arange(N), W)
    near = (np.abs(ys[:, None] - ys[None]) <= 1) & (np.abs(xs[:, None] - xs[None]) <= 1)
    np.testing.assert_array_equal(back[:, near], full[:, near])
    assert np.all(back[:, ~near] == 0)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_save_load_roundtrip(tmp_path, dtype):
    d = make_data(dtype=dtype)
    d.meta["recipe"] = "test"
    p = d.save(tmp_path / "x")
    assert p.name == "x.npy" and (tmp_path / "x.json").exists()
    e = gs.load_data(tmp_path / "x.npy")
    assert e.dtype == dtype and e.name == d.name and e.meta["recipe"] == "test"
    np.testing.assert_array_equal(np.asarray(e.values), d.values)
    assert isinstance(e.values, np.memmap)
    head = json.loads((tmp_path / "x.json").read_text())
    assert len(head["sha256"]) == 64


@pytest.mark.parametrize("bad, msg", [
    (lambda v: v * np.nan, "NaN or Inf"),
    (lambda v: v - 1.0, "negative"),
    (lambda v: v[0], "ndim"),
    (lambda v: v[:2], "3 colour channels"),
    (lambda v: v[:, :5], "width\\*height"),
    (lambda v: v[:, :, :7], "k\\*k"),
])
def test_bad_values(small, bad, msg):
    with pytest.raises(ValueError, match=msg):
        gs.ScatteringData(bad(small.values), width=9, height=8, kernel=5)


def test_negative_allowed_when_asked(small):
    d = gs.ScatteringData(small.values - 1e-6, width=9, height=8, kernel=5,
                          allow_negative=True)
    assert d.values.min() < 0


@pytest.mark.parametrize("k", [4, 0, -3])
def test_bad_kernel(k):
    with pytest.raises(ValueError, match="odd positive"):
        gs.ScatteringData(np.zeros((3, 4, 16)), width=2, height=2, kernel=k)


def test_bad_dtype():
    with pytest.raises(TypeError, match="dtype"):
        gs.ScatteringData(np.zeros((3, 4, 9), dtype=complex), width=2, height=2, kernel=3)


def test_big_endian_values_are_taken_as_their_native_floats(small):
    # np.load of a big-endian export gives >f8: it is float64, and was refused as "dtype >f8
    # is not supported; use float32 or float64". The conversion is exact.
    for dt in (">f8", ">f4"):
        v = small.values.astype(dt)
        d = gs.ScatteringData(v, width=9, height=8, kernel=5)
        assert d.dtype == np.dtype(dt).newbyteorder("=") and d.dtype.isnative
        np.testing.assert_array_equal(d.values, v)


@pytest.mark.parametrize("kw, err, msg", [
    ({"pitch_mm": "0.2"}, ValueError, "pitch_mm must be a positive finite number, got '0.2'"),
    ({"pitch_mm": None}, ValueError, "pitch_mm must be a positive finite number, got None"),
    ({"pitch_mm": True}, ValueError, "pitch_mm"),
    ({"name": 3}, TypeError, "name must be a string, got 3"),
    ({"meta": [1]}, TypeError, "meta must be a dict"),
    ({"meta": {"a": object()}}, TypeError, "meta must hold JSON values.*object"),
])
def test_bad_fields_named(small, tmp_path, kw, err, msg):
    # pitch_mm as text or None raised numpy's "ufunc 'isfinite' not supported"; a meta that
    # JSON cannot hold was refused only by save, as "not JSON serializable: <class ...>"
    with pytest.raises(err, match=msg):
        gs.ScatteringData(small.values, width=9, height=8, kernel=5, **kw).save(tmp_path / "x")
    assert list(tmp_path.iterdir()) == []


def test_a_model_file_is_not_a_data_set(tmp_path, small):
    gs.fit(small, K=1, genes=np.ones((3, 2))).save(tmp_path / "m.npz")
    with pytest.raises(ValueError, match="m.npz: a .npz is a model file.*gensss.load_model"):
        gs.load_data(tmp_path / "m.npz")  # looked for m.npz.npy: "no such file"
    small.save(tmp_path / "d")
    with pytest.raises(ValueError, match="d.npy: a single array.*gensss.load_data"):
        gs.load_model(tmp_path / "d.npy")  # numpy's "ndarray does not support the context ..."


def test_missing_corrupt_newer_files(tmp_path, small):
    with pytest.raises(FileNotFoundError, match="no such file.*check the path"):
        gs.load_data(tmp_path / "nope")
    # an array of one's own saved with np.save: the message says how to give it a sidecar
    np.save(tmp_path / "raw.npy", small.values)
    with pytest.raises(FileNotFoundError, match=r"raw.json: no such file .*for an array of your "
                       r"own: gensss.ScatteringData\(np.load\('.*raw.npy'\), width=W"):
        gs.load_data(tmp_path / "raw.npy")
    small.save(tmp_path / "a")
    # truncated array
    raw = (tmp_path / "a.npy").read_bytes()
    (tmp_path / "a.npy").write_bytes(raw[: len(raw) // 2])
    with pytest.raises(ValueError, match="SHA-256"):
        gs.load_data(tmp_path / "a")
    with pytest.raises(ValueError, match="corrupt or truncated"):
        gs.load_data(tmp_path / "a", verify=False)
    # corrupt and newer sidecars
    small.save(tmp_path / "b")
    (tmp_path / "b.json").write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        gs.load_data(tmp_path / "b")
    small.save(tmp_path / "c")
    h = json.loads((tmp_path / "c.json").read_text())
    h["format_version"] = 99
    (tmp_path / "c.json").write_text(json.dumps(h))
    with pytest.raises(ValueError, match="newer"):
        gs.load_data(tmp_path / "c")
    # metadata disagreeing with the array
    small.save(tmp_path / "m")
    h = json.loads((tmp_path / "m.json").read_text())
    h["width"] = 10
    (tmp_path / "m.json").write_text(json.dumps(h))
    with pytest.raises(ValueError, match="does not match its sidecar_sha256"):
        gs.load_data(tmp_path / "m")
    del h["sidecar_sha256"]  # a deliberate edit: the content checks still apply
    (tmp_path / "m.json").write_text(json.dumps(h))
    with pytest.raises(ValueError, match="disagrees"):
        gs.load_data(tmp_path / "m")


def test_save_to_missing_dir_writes_nothing(tmp_path, small):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        small.save(tmp_path / "missing" / "x")
    assert not (tmp_path / "missing").exists()


def test_save_leaves_no_partial_files(tmp_path, small, monkeypatch):
    import gensss.data as gd

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(gd, "atomic_write", boom)
    with pytest.raises(OSError):
        small.save(tmp_path / "x")
    assert list(tmp_path.iterdir()) == []


def test_k1():
    d = gs.ScatteringData(np.full((3, 6, 1), 0.5), width=3, height=2, kernel=1)
    assert d.centre == 0 and d.radius.tolist() == [0.0]


def test_exit_index_and_inside_against_a_loop():
    from gensss.data import exit_index, exit_inside, offsets

    W, H, k = 5, 4, 3
    o, ok = exit_index(W, H, k)
    d = offsets(k)
    for i in range(W * H):
        y, x = divmod(i, W)
        for j, (dy, dx) in enumerate(d):
            inside = 0 <= y + dy < H and 0 <= x + dx < W
            assert ok[i, j] == inside
            assert o[i, j] == ((y + dy) * W + x + dx if inside else 0)
    np.testing.assert_array_equal(exit_inside(W, H, k), ok)
    np.testing.assert_array_equal(exit_inside(W, H, k, rows=[7, 0]), ok[[7, 0]])


def test_sha256_remembered_only_while_the_file_is_unchanged(tmp_path):
    """A file unchanged for over a second is hashed once per process; writing it (in place
    or by an atomic rename) gives the new digest; a file written just now is not remembered
    (file times tick too coarsely to tell two writes in one tick apart)."""
    import hashlib
    import os

    from gensss import _io

    p = tmp_path / "a.bin"
    p.write_bytes(b"x" * 1000)
    assert _io.sha256_file(p) == hashlib.sha256(b"x" * 1000).hexdigest()
    assert not [k for k in _io._DIGESTS if k[0] == os.path.realpath(p)]  # too recent
    old = time.time_ns() - 5_000_000_000
    os.utime(p, ns=(old, old))  # mtime set back; ctime is now, still too recent
    assert not [k for k in _io._DIGESTS if k[0] == os.path.realpath(p)]
    q = tmp_path / "b.bin"
    q.write_bytes(b"y" * 10)
    time.sleep(1.1)
    first = _io.sha256_file(q)
    assert [k for k in _io._DIGESTS if k[0] == os.path.realpath(q)]  # remembered
    with open(q, "r+b") as f:  # an in-place write: ctime moves, the digest is recomputed
        f.write(b"z")
    assert _io.sha256_file(q) == hashlib.sha256(b"z" + b"y" * 9).hexdigest() != first
    _io.atomic_write(q, b"w" * 10)  # a rename: a new inode
    assert _io.sha256_file(q) == hashlib.sha256(b"w" * 10).hexdigest()


def test_width_and_height_swapped_in_the_constructor():
    """A 16 x 12 array given as width=12, height=16 was saved, loaded and fitted without a
    word (the sidecar check only catches a sidecar edited after saving): data that are zero
    outside the swapped sample only are refused, naming both sizes."""
    d = make_data(9, 8, 5)  # zeros where x_o leaves the 9 x 8 sample
    with pytest.raises(ValueError, match="width 8 and height 9 look swapped"):
        gs.ScatteringData(d.values, width=8, height=9, kernel=5)
    # data that ignore the zero-outside convention are not second-guessed
    assert gs.ScatteringData(np.full((3, 72, 25), 0.01), width=8, height=9, kernel=5).width == 8


def test_a_pitch_outside_millimetres_warns(small):
    """A pitch in metres (0.0002) or micrometres (200) was accepted silently, and no render
    shows it."""
    for pitch in (2e-4, 200.0):
        with pytest.warns(gs.data.DataWarning, match=f"pitch_mm = {pitch:g} is outside"):
            gs.ScatteringData(small.values, width=9, height=8, kernel=5, pitch_mm=pitch)
    lo, hi = gs.data.PITCH_RANGE_MM
    for pitch in (lo, 0.3, hi):  # the range's ends included; filterwarnings=error fails a warning
        gs.ScatteringData(small.values, width=9, height=8, kernel=5, pitch_mm=pitch)


def test_repr_is_one_line(small):
    """The dataclass printed the whole array (many lines for a data set)."""
    d = gs.ScatteringData(small.values.astype(np.float32), width=9, height=8, kernel=5,
                          name="jade")
    assert repr(d) == f"<ScatteringData jade 9x8 k=5 float32 {d.nbytes / 2**20:.3g} MB>"


def test_file_names_of_the_other_kind_are_refused(tmp_path, small):
    """save("x.npz") wrote x.npz.npy, which load_data("x.npz") then refused; load_data of a
    script looked for "script.py.npy"; load_model of a PNG told the user to unpickle it."""
    with pytest.raises(ValueError, match="x.npz: a .npz names a model file"):
        small.save(tmp_path / "x.npz")
    (tmp_path / "make_data.py").write_text("print(1)\n")
    with pytest.raises(ValueError, match="make_data.py: not a data set's file"):
        gs.load_data(tmp_path / "make_data.py")
    (tmp_path / "albedo.png").write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(64))
    with pytest.raises(ValueError, match="albedo.png: not a model file.*neither a zip"):
        gs.load_model(tmp_path / "albedo.png")
    m = gs.fit(small, K=1, genes=np.ones((3, 2)))
    with pytest.raises(ValueError, match="m.npy: .npy names a data set's file"):
        m.save(tmp_path / "m.npy")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["albedo.png", "make_data.py"]
