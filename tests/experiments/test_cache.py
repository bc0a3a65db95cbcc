"""The result cache: hits, misses, keys, corrupt files."""

import warnings

import numpy as np
import pytest

import gensss as gs
from gensss.experiments import cache


@pytest.fixture
def tmpcache(tmp_path, monkeypatch):
    monkeypatch.setenv("GENSSS_RESULT_CACHE", str(tmp_path))
    monkeypatch.delenv("GENSSS_CACHE", raising=False)
    return tmp_path


def _data(seed=0):
    v = np.random.default_rng(seed).random((3, 6 * 5, 9)) * 0.01
    return gs.ScatteringData(v, width=6, height=5, kernel=3, name="tiny")


FAST = {"max_generations": 3}


def test_cached_miss_then_hit(tmpcache):
    calls = []

    def compute():
        calls.append(1)
        return {"a": np.arange(3), "b": "x"}

    r1 = cache.cached_json({"k": 1}, compute, name="t")
    r2 = cache.cached_json({"k": 1}, compute, name="t")
    assert len(calls) == 1
    np.testing.assert_array_equal(r1["a"], r2["a"])
    assert r2["b"] == "x" and r2["a"].dtype == np.arange(3).dtype
    cache.cached_json({"k": 2}, compute, name="t")
    assert len(calls) == 2
    assert len(list((tmpcache / "smoke" / "models").glob("t-*.json"))) == 2


def test_key_hash_depends_on_parts_and_code():
    assert cache.key_hash({"a": 1}) != cache.key_hash({"a": 2})
    assert cache.key_hash({"a": 1, "b": 2}) == cache.key_hash({"b": 2, "a": 1})
    assert len(cache.code_version()) == 16


def test_cache_off_recomputes(tmpcache, monkeypatch):
    calls = []
    cache.cached_json({"k": 3}, lambda: calls.append(1) or 1, name="t")
    monkeypatch.setenv("GENSSS_CACHE", "off")
    cache.cached_json({"k": 3}, lambda: calls.append(1) or 1, name="t")
    assert len(calls) == 2
    monkeypatch.setenv("GENSSS_CACHE", "bogus")
    with pytest.raises(ValueError, match="GENSSS_CACHE"):
        cache.cached_json({"k": 3}, lambda: 1, name="t")


def test_data_key_in_memory_and_on_disk(tmp_path):
    d = _data()
    assert cache.data_key(d) == cache.data_key(_data())
    assert cache.data_key(d) != cache.data_key(_data(1))
    d.save(tmp_path / "x")
    loaded = gs.load_data(tmp_path / "x.npy")
    k = cache.data_key(loaded)
    assert k == cache.data_key(gs.load_data(tmp_path / "x.npy"))
    assert k != cache.data_key(d)  # the sidecar's SHA-256, not the array hash


def test_cached_fit_hit_key_and_corrupt(tmpcache):
    d = _data()
    m1 = cache.cached_fit(d, K=1, transform=1, ga_options=FAST, scale="smoke")
    files = list((tmpcache / "smoke" / "models").glob("tiny-*.npz"))
    assert len(files) == 1
    m2 = cache.cached_fit(d, K=1, transform=1, ga_options=FAST, scale="smoke")
    np.testing.assert_array_equal(m1.F, m2.F)
    np.testing.assert_array_equal(m1.genes, m2.genes)
    # another argument, another file
    cache.cached_fit(d, K=2, transform=1, ga_options=FAST, scale="smoke")
    assert len(list((tmpcache / "smoke" / "models").glob("tiny-*.npz"))) == 2
    # a corrupt file is recomputed with a warning, and rewritten
    files[0].write_bytes(b"not a zip")
    with pytest.warns(cache.CacheWarning, match="could not be read"):
        m3 = cache.cached_fit(d, K=1, transform=1, ga_options=FAST, scale="smoke")
    np.testing.assert_allclose(m3.F, m1.F)
    with warnings.catch_warnings():
        warnings.simplefilter("error", cache.CacheWarning)
        cache.cached_fit(d, K=1, transform=1, ga_options=FAST, scale="smoke")


def test_cached_fit_rejects_generator_seed(tmpcache):
    with pytest.raises(TypeError, match="int seed"):
        cache.cached_fit(_data(), K=1, transform=1, rng=np.random.default_rng(0))


def test_cached_general_representation(tmpcache):
    from gensss.baselines.svd import SVDModel, fit_svd

    d = _data()
    calls = []

    def compute():
        calls.append(1)
        return fit_svd(d, K=1)

    for _ in range(2):
        m = cache.cached({"svd": cache.data_key(d)}, compute, lambda m, p: m.save(p),
                         SVDModel.load, name="tiny-svd")
    assert len(calls) == 1 and m.storage_bytes() > 0


# --------------------------------------------------------------------------- code version


@pytest.fixture
def pkg_copy(tmp_path, monkeypatch):
    """A copy of the gensss package the cache's code version is computed from (the real
    package is never edited)."""
    import shutil

    dst = tmp_path / "gensss"
    shutil.copytree(cache._PKG, dst, ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(cache, "_PKG", dst)
    cache.code_version.cache_clear()
    yield dst
    cache.code_version.cache_clear()


def _edit(path, text="\n_AN_EDIT = 1\n"):
    """Append ``text`` (default: a statement, an edit of the code) to ``path``."""
    with open(path, "a") as f:
        f.write(text)
    cache.code_version.cache_clear()


#: One computing file per sub-package and the top level, and presentation files.
COMPUTING = ["fit.py", "synth/recipes.py", "baselines/svd.py", "render/slab.py",
             "experiments/settings.py", "experiments/comparison/ch09_storage.py"]
PRESENTATION = ["plots/images.py", "plots/__init__.py", "cli.py", "__main__.py"]


def test_computing_sources_cover_every_subpackage_but_presentation():
    rel = {p.relative_to(cache._PKG).as_posix() for p in cache.computing_sources()}
    for f in COMPUTING:
        assert f in rel, f
    for f in PRESENTATION:
        assert f not in rel, f
    assert not any(r.startswith("plots/") for r in rel)


@pytest.mark.parametrize("rel", COMPUTING)
def test_editing_a_computing_module_recomputes(tmpcache, pkg_copy, rel):
    calls = []

    def compute():
        calls.append(1)
        return {"x": 1}

    key = {"kind": "test", "n": 1}
    cache.cached_json(key, compute, name="cv")
    cache.cached_json(key, compute, name="cv")
    assert len(calls) == 1
    before = cache.code_version()
    _edit(pkg_copy / rel)
    assert cache.code_version() != before
    cache.cached_json(key, compute, name="cv")
    assert len(calls) == 2, f"an edit of {rel} did not invalidate the cached result"


@pytest.mark.parametrize("rel", PRESENTATION)
def test_editing_presentation_keeps_results(tmpcache, pkg_copy, rel):
    calls = []
    key = {"kind": "test", "n": 2}
    cache.cached_json(key, lambda: calls.append(1) or {"x": 1}, name="cv")
    before = cache.code_version()
    _edit(pkg_copy / rel)
    assert cache.code_version() == before
    cache.cached_json(key, lambda: calls.append(1) or {"x": 1}, name="cv")
    assert len(calls) == 1


@pytest.mark.parametrize("rel", COMPUTING[:3])
def test_comments_docstrings_and_layout_keep_results(tmpcache, pkg_copy, rel):
    """Only code is in the key: a comment, a docstring or blank lines change no result,
    a changed constant does."""
    import re

    calls = []
    key = {"kind": "test", "n": 3}
    cache.cached_json(key, lambda: calls.append(1) or {"x": 1}, name="cv")
    before = cache.code_version()
    path = pkg_copy / rel
    src = path.read_text()
    doc = re.search(r'^def \w+\(.*?\)[^:\n]*:\n    """', src, flags=re.M | re.S)
    assert doc, f"{rel}: no function with a docstring to edit"
    at = doc.end()
    path.write_text(src[:at] + "An edited docstring. " + src[at:] + "\n\n# a comment\n\n")
    cache.code_version.cache_clear()
    assert cache.code_version() == before
    cache.cached_json(key, lambda: calls.append(1) or {"x": 1}, name="cv")
    assert len(calls) == 1
    _edit(path, "\n_A_CONSTANT = 2\n")
    assert cache.code_version() != before


def test_code_memo_parses_only_what_changed(tmpcache, pkg_copy, monkeypatch):
    """The code hashes are remembered by each module's bytes (cache.CODE_MEMO): a second
    process parses nothing, an edit parses that one module, and the version is the same as
    without the memo, or with a memo that cannot be read."""
    from gensss import _code

    parsed = []
    real = _code.code_of
    monkeypatch.setattr(_code, "code_of", lambda p: parsed.append(p.name) or real(p))
    monkeypatch.setattr(_code, "_SEEN", {})  # the process's own memo: as a new process
    n = len(cache.computing_sources())
    v0 = cache.code_version()
    assert len(parsed) == n and (tmpcache / cache.CODE_MEMO).is_file()
    cache.code_version.cache_clear()  # as a new process (a chapter's kernel) sees it
    _code._SEEN.clear()
    parsed.clear()
    assert cache.code_version() == v0 and parsed == []
    _edit(pkg_copy / "baselines" / "svd.py")
    parsed.clear()
    v1 = cache.code_version()
    assert v1 != v0 and parsed == ["svd.py"]
    for junk in ("{not json", "[1, 2]", '{"x": 3}'):  # unreadable, not a dict, unrelated
        (tmpcache / cache.CODE_MEMO).write_text(junk)
        cache.code_version.cache_clear()
        _code._SEEN.clear()
        assert cache.code_version() == v1
    (tmpcache / cache.CODE_MEMO).unlink()
    cache.code_version.cache_clear()
    _code._SEEN.clear()
    monkeypatch.setenv("GENSSS_CACHE", "readonly")  # readonly: computed, never written
    assert cache.code_version() == v1 and not (tmpcache / cache.CODE_MEMO).exists()


def test_no_hand_bumped_versions_in_cache_keys():
    """The code version covers every computing module, so no key carries a "version"; and
    no module keeps a hand-bumped ``*_VERSION`` constant for a cache (the material builder
    had ``SYNTH_VERSION``, which edits of the physics did not bump; it keys on its code now).
    ``FORMAT_VERSION`` is a file format's, checked on load, not a cache key."""
    import ast

    for p in (cache._PKG / "experiments").rglob("*.py"):
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, ast.Dict):
                keys = [k.value for k in node.keys if isinstance(k, ast.Constant)]
                assert "version" not in keys, f"{p}: a cache key part named 'version'"
    for p in cache._PKG.rglob("*.py"):
        for node in ast.parse(p.read_text()).body:
            names = [t.id for t in getattr(node, "targets", [getattr(node, "target", None)])
                     if isinstance(t, ast.Name)]
            bumped = [n for n in names if n.endswith("_VERSION") and n != "FORMAT_VERSION"]
            assert not bumped, f"{p}: a hand-bumped {bumped[0]}"


def _compute_slowly(cache_dir, log, barrier):
    """One of two processes that need the same result at once (the book's parallel
    chapters): each appends its pid to ``log`` when it computes."""
    import os
    import time

    os.environ["GENSSS_RESULT_CACHE"] = cache_dir

    def compute():
        with open(log, "a") as f:
            f.write(f"{os.getpid()}\n")
        time.sleep(1.0)  # the other process asks while this one computes
        return {"v": 42}

    barrier.wait(60)  # both ask at the same instant: without the lock both would compute
    return cache.cached_json({"shared": 1}, compute, name="shared")["v"]


def test_two_processes_compute_a_result_once(tmpcache):
    """Two processes asking for the same missing result at once: one computes it, the other
    waits for its lock and reads it (no duplicate work), and no lock file is left."""
    import multiprocessing as mp

    ctx, log = mp.get_context("spawn"), tmpcache / "computed.log"
    barrier = ctx.Barrier(2)
    procs = [ctx.Process(target=_compute_slowly, args=(str(tmpcache), str(log), barrier))
             for _ in range(2)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(120)
    assert [p.exitcode for p in procs] == [0, 0]
    assert len(log.read_text().split()) == 1, log.read_text()
    assert not list(tmpcache.rglob("*.lock"))
