"""The eight recipes, their scales, the cache and the build's failure modes."""

import json
import shutil

import numpy as np
import pytest

import gensss
from gensss import load_data, storage
from gensss.experiments import paper
from gensss.synth import recipes as R
from gensss.synth.__main__ import main as cli
from gensss.synth.dipole import total_reflectance

# The paper's Table 2 (gensss.experiments.paper): resolution, kernel, measured size as printed
# (binary units; every stored scalar a double: W·H·k²·3·8 bytes).
TABLE2 = {n: (*v["resolution"], v["kernel"], v["measured"]) for n, v in paper.TABLE2.items()}


def test_eight_recipes():
    assert R.list_materials() == sorted(TABLE2)


@pytest.mark.parametrize("name", sorted(TABLE2))
def test_paper_geometry_matches_table2(name):
    r = R.recipe(name)
    W, H, k, size = TABLE2[name]
    g = R.scaled_geometry(r, "paper")
    assert (g["width"], g["height"], g["kernel"]) == (W, H, k)
    b = storage.measured_bytes(g["width"], g["height"], g["kernel"])
    assert b == 3 * W * H * k * k * 8
    # Table 2 prints 3 significant digits (2.61 GB, 570 MB, ...): half a unit in the third
    # digit is at most 5e-3 relative
    assert b == pytest.approx(paper.parse_size(size), rel=5e-3)
    s = R.scaled_geometry(r, "standard")
    assert (s["width"], s["height"]) == (int(W / 2 + 0.5), int(H / 2 + 0.5))
    assert s["kernel"] == {35: 17, 39: 19}[k]
    # The kernel spans the same millimetres at every scale.
    assert (s["kernel"] - 1) * s["pitch_mm"] == pytest.approx((k - 1) * g["pitch_mm"])
    m = R.scaled_geometry(r, "smoke")
    assert max(m["width"], m["height"]) <= 32 and m["kernel"] <= 11 and m["kernel"] % 2


def test_colour_albedo_reaches_its_target():
    # sigma_a is solved (brentq, xtol 1e-12) so R_tot equals the decoded sRGB albedo.
    r = R.recipe("yellow_wax")
    m = r.materials["wax"]
    got = total_reflectance(np.array(m["sigma_a"]), np.array(m["sigma_s"]), m["eta"])
    np.testing.assert_allclose(got, m["albedo_target"], rtol=1e-8)


def test_maps_have_boundaries_and_veins():
    r = R.recipe("chessboard_4x4")
    m = R.material_maps(r, "smoke")
    assert len(np.unique(m.sigma_s[0])) == 2         # two materials, sharp squares
    v = R.material_maps(R.recipe("veined_marble"), "smoke")
    assert 0.02 < v.vein.mean() < 0.6 and (v.tau > 0).all()


def test_build_load_skip_and_rebuild(tmp_path):
    p = R.build("marble_closeup", "smoke", tmp_path, progress=False)
    assert p == tmp_path / "smoke" / "marble_closeup.npy"
    d = load_data(p)
    assert d.dtype == np.float64 and d.kernel == 11 and (d.albedo() <= 1).all()
    assert d.meta["recipe_sha256"] == R.recipe("marble_closeup").sha256
    assert d.meta["gensss_version"] == gensss.__version__ and d.meta["seed"] == 1281
    mtime = p.stat().st_mtime_ns
    assert R.build("marble_closeup", "smoke", tmp_path, progress=False) == p
    assert p.stat().st_mtime_ns == mtime                      # up to date: skipped
    # Deterministic: a forced rebuild reproduces the file bit for bit.
    h = json.loads(p.with_suffix(".json").read_text())["sha256"]
    R.build("marble_closeup", "smoke", tmp_path, force=True, progress=False)
    assert json.loads(p.with_suffix(".json").read_text())["sha256"] == h
    # A changed recipe rebuilds (a recipe of one's own, edited in place between builds).
    mdir = tmp_path / "mats"
    mdir.mkdir()
    src = (R.MATERIALS_DIR / "marble_closeup.toml").read_text()
    (mdir / "marble_closeup.toml").write_text(src)
    own = R.build("marble_closeup", "smoke", tmp_path / "own", progress=False,
                  materials_dir=mdir)
    assert load_data(own).meta["seed"] == 1281
    (mdir / "marble_closeup.toml").write_text(src.replace("seed = 1281", "seed = 7"))
    R.build("marble_closeup", "smoke", tmp_path / "own", progress=False, materials_dir=mdir)
    assert load_data(own).meta["seed"] == 7
    assert R.load_material("marble_closeup", "smoke", tmp_path, progress=False).meta[
        "seed"] == 1281


#: Files of the package by whether the material builder runs their code.
BUILDER_CODE = ["synth/dipole.py", "synth/footprint.py", "synth/material.py", "data.py",
                "_io.py", "__init__.py"]
NOT_BUILDER_CODE = ["render/slab.py", "baselines/svd.py", "experiments/settings.py",
                    "experiments/cache.py", "plots/images.py", "synth/montecarlo.py"]


@pytest.fixture
def pkg_copy(tmp_path):
    dst = tmp_path / "gensss"
    shutil.copytree(R._ROOT / "gensss", dst, ignore=shutil.ignore_patterns("__pycache__"))
    return dst


@pytest.mark.parametrize("rel", BUILDER_CODE + NOT_BUILDER_CODE)
def test_synth_code_follows_the_builders_code_only(pkg_copy, tmp_path, rel):
    memo = tmp_path / "memo"
    before = R.synth_code(pkg_copy, memo)
    assert R.synth_code(R._ROOT / "gensss", memo) == before      # the copy is the package
    (pkg_copy / rel).write_text((pkg_copy / rel).read_text() + "\n# a comment\n")
    assert R.synth_code(pkg_copy, memo) == before                 # comments are not code
    (pkg_copy / rel).write_text((pkg_copy / rel).read_text() + "\n_AN_EDIT = 1\n")
    assert (R.synth_code(pkg_copy, memo) != before) == (rel in BUILDER_CODE), rel


def test_a_changed_builder_rebuilds_the_material(tmp_path, monkeypatch):
    # The sidecar records the builder's code (synth_code); a build under other code is not
    # up to date. (This replaced a hand-bumped SYNTH_VERSION that edits of the physics did
    # not bump.)
    p = R.build("jade", "smoke", tmp_path, progress=False)
    meta = load_data(p).meta
    assert meta["synth_code"] == R.synth_code(cache_dir=tmp_path) and "synth_version" not in meta
    mtime = p.stat().st_mtime_ns
    assert R.build("jade", "smoke", tmp_path, progress=False) == p
    assert p.stat().st_mtime_ns == mtime
    monkeypatch.setattr(R, "synth_code", lambda package=None, cache_dir=None: "0" * 16)
    R.build("jade", "smoke", tmp_path, progress=False)
    assert p.stat().st_mtime_ns != mtime and load_data(p).meta["synth_code"] == "0" * 16


def test_killed_build_leaves_nothing_that_loads(tmp_path, monkeypatch):
    real = R.iter_blocks

    def dying(*a, **k):
        for blk in real(*a, **k):
            yield blk                   # the first block is written, then the build dies
            raise KeyboardInterrupt
    monkeypatch.setattr(R, "iter_blocks", dying)
    with pytest.raises(KeyboardInterrupt):
        R.build("jade", "smoke", tmp_path, progress=False)
    assert list((tmp_path / "smoke").iterdir()) == []
    with pytest.raises(FileNotFoundError):
        load_data(tmp_path / "smoke" / "jade")


def test_cli_build(tmp_path, capsys):
    assert cli(["build", "yellow_wax", "--scale", "smoke", "--cache", str(tmp_path),
                "--no-progress"]) == 0
    assert "yellow_wax [smoke]" in capsys.readouterr().out
    assert (tmp_path / "smoke" / "yellow_wax.json").exists()
    assert cli(["build", "no_such", "--scale", "smoke", "--cache", str(tmp_path)]) == 2


def _bad(tmp_path, edit, name="yellow_wax"):
    src = (R.MATERIALS_DIR / f"{name}.toml").read_text()
    p = tmp_path / f"{name}.toml"
    p.write_text(edit(src))
    return p


@pytest.mark.parametrize("edit, key", [
    (lambda s: "colour_temperature = 5000\n" + s, "colour_temperature"),
    (lambda s: s.replace("sigma_s = [1.5, 1.7, 1.9]", "sigma_s = [1.5, -1.7, 1.9]"),
     "materials.wax.sigma_s[1]"),
    (lambda s: s.replace("kernel = 39", "kernel = 38"), "kernel"),
    (lambda s: s.replace("[variation]", "[variation]\nwobble = 2"), "variation.wobble"),
    (lambda s: s.replace('mixing = "endpoints"', 'mixing = "max"'), "mixing"),
    # Accepted before, and nonsense: a floor of a row's peak at or above 1 zeroed every
    # value (an all-zero material); 100000 mantissa bits overflowed inside the build.
    (lambda s: s.replace("floor = 1e-7", "floor = 2.0"), "acquisition.floor"),
    (lambda s: s.replace("floor = 1e-7", "floor = 1.0"), "acquisition.floor"),
    (lambda s: s.replace("mantissa_bits = 10", "mantissa_bits = 100000"),
     "acquisition.mantissa_bits"),
    (lambda s: s.replace("albedo_srgb = [0.93, 0.78, 0.28]", 'albedo_xyY = ["a", 0.3, 0.4]'),
     "materials.wax.albedo_xyY[0]"),
    (lambda s: s.replace("albedo_srgb = [0.93, 0.78, 0.28]", "albedo_xyY = [0.4, nan, 0.4]"),
     "materials.wax.albedo_xyY[1]"),
    # Keys that would do nothing: another pattern's, a number for a text, a nameless material
    (lambda s: s.replace("[variation]", '[pattern]\ntype = "uniform"\nsquares = 4\n\n'
                         "[variation]"), "pattern.squares"),
    (lambda s: s.replace("[variation]", "[pattern]\ncells = 5\n\n[variation]"),
     "pattern.cells"),
    (lambda s: s.replace('description = "yellow', 'description = 3 # "'), "description"),
    (lambda s: s.replace("scale_px = 25", "scale_px = 25\nnote = 1"), "variation.note"),
    (lambda s: s.replace("[materials.wax]", '[materials.""]'), "materials.''"),
    # offsets of 110 texels or more land outside a 110 x 110 sample from every texel
    (lambda s: s.replace("kernel = 39", "kernel = 221"), "kernel"),
])
def test_bad_recipe_names_file_and_key(tmp_path, edit, key):
    p = _bad(tmp_path, edit)
    with pytest.raises(R.RecipeError) as e:
        R.parse_recipe(p)
    assert str(p) in str(e.value) and f"'{key}'" in str(e.value)


def test_too_large_recipe_is_refused(tmp_path):
    p = _bad(tmp_path, lambda s: s.replace("width = 110", "width = 2000000"))
    with pytest.raises(R.RecipeError) as e:
        R.build(str(p), "paper", tmp_path / "c", progress=False)
    assert str(p) in str(e.value) and "'width'" in str(e.value)
    assert not (tmp_path / "c" / "paper" / "yellow_wax.npy").exists()


def test_disk_full_is_refused(tmp_path, monkeypatch):
    p = _bad(tmp_path, lambda s: s)
    monkeypatch.setattr(R.shutil, "disk_usage",
                        lambda d: shutil._ntuple_diskusage(10 ** 12, 10 ** 12 - 10, 10))
    with pytest.raises(R.RecipeError, match="GiB free"):
        R.build(str(p), "smoke", tmp_path / "c", progress=False)


def _cut_fraction_by_count(W, H, k):
    """Fraction of the W*H*k^2 entries whose exit texel x_i + d lies outside the W x H
    sample, by counting the mask (independent of any closed form). The mask is the product
    of a row mask over (y, dy) and a column mask over (x, dx), so counting the two 1-D masks
    counts the 2-D one exactly, without its W*H*k^2 booleans (117 M at paper scale)."""
    h = k // 2
    d = np.arange(-h, h + 1)
    iny = ((np.arange(H)[:, None] + d) >= 0) & ((np.arange(H)[:, None] + d) < H)
    inx = ((np.arange(W)[:, None] + d) >= 0) & ((np.arange(W)[:, None] + d) < W)
    return 1.0 - iny.mean() * inx.mean()


@pytest.mark.parametrize("name", sorted(TABLE2))
def test_standard_scale_cuts_like_the_paper(name):
    # Issue 8: whole samples at the default scale, with the fraction of entries leaving the
    # sample within 3 percentage points of the paper's geometry (with the paper's kernel on
    # the halved sample it would double: 13-32 % against 7-17 %).
    r = R.recipe(name)
    p, s = R.scaled_geometry(r, "paper"), R.scaled_geometry(r, "standard")
    fp = _cut_fraction_by_count(p["width"], p["height"], p["kernel"])
    fs = _cut_fraction_by_count(s["width"], s["height"], s["kernel"])
    assert abs(fs - fp) < 0.03, (fs, fp)
    assert 0.05 < fp < 0.2        # the paper's 7-17 %: the count is not trivially 0
    # and the shrunk kernel matters: the paper's kernel on the halved sample is far off
    assert _cut_fraction_by_count(s["width"], s["height"], p["kernel"]) - fp > 0.05


def test_the_largest_kernel_that_reaches_the_sample_is_accepted(tmp_path):
    # 219 = 2 * 110 - 1: the outermost offsets (109 texels) still land inside from an edge.
    assert R.parse_recipe(_bad(tmp_path, lambda s: s.replace("kernel = 39", "kernel = 219")))


def test_a_kernel_past_the_sample_at_the_scale_built_is_refused(tmp_path):
    # 3 x 110 at the paper's scale with k = 5 is fine; at smoke scale the sample is 1 texel
    # high and k stays 5, so rows d_y = +-1, +-2 never land inside: refused, nothing written.
    p = _bad(tmp_path, lambda s: s.replace("height = 110", "height = 3")
             .replace("kernel = 39", "kernel = 5"))
    assert R.parse_recipe(p).kernel == 5
    with pytest.raises(R.RecipeError, match=r"'kernel': 5 reaches past the 32x1 sample at "
                                            r"scale smoke"):
        R.build(str(p), "smoke", tmp_path / "c", progress=False)
    assert not (tmp_path / "c" / "smoke" / "yellow_wax.npy").exists()


def test_own_recipe_with_a_shipped_name_does_not_replace_the_shipped_material(tmp_path):
    """A changed yellow_wax.toml elsewhere and the shipped one share cache/<scale>/
    yellow_wax.npy: each build silently replaced the other. Now the second is refused,
    naming both files and the ways out; --force replaces on purpose."""
    mine = tmp_path / "mine"
    mine.mkdir()
    own = _bad(mine, lambda s: s.replace("seed = 1101", "seed = 7"))
    cache = tmp_path / "c"
    npy = R.build(str(own), "smoke", cache, progress=False)
    before = npy.read_bytes()
    with pytest.raises(R.RecipeError) as e:
        R.build("yellow_wax", "smoke", cache, progress=False)
    msg = str(e.value)
    assert str(own) in msg and "data-synth/materials/yellow_wax.toml" in msg
    assert "--cache" in msg and "--force" in msg
    assert npy.read_bytes() == before  # nothing replaced
    assert R.build(str(own), "smoke", cache, progress=False) == npy  # its own: up to date
    R.build("yellow_wax", "smoke", cache, progress=False, force=True)
    assert npy.read_bytes() != before
    with pytest.raises(R.RecipeError, match="holds the material built from the recipe "
                                            "data-synth/materials/yellow_wax.toml"):
        R.build(str(own), "smoke", cache, progress=False)


def test_own_recipes_build_from_their_folder_on_the_command_line(tmp_path, capsys):
    from gensss.synth.__main__ import main as cli

    mine = tmp_path / "recipes"
    mine.mkdir()
    src = (R.MATERIALS_DIR / "yellow_wax.toml").read_text()
    (mine / "my_wax.toml").write_text(src.replace('name = "yellow_wax"', 'name = "my_wax"'))
    assert cli(["list", "--materials", str(mine)]) == 0
    assert capsys.readouterr().out.split() == ["my_wax"]
    assert cli(["build", "all", "--materials", str(mine), "--scale", "smoke", "--cache",
                str(tmp_path / "c"), "--no-progress"]) == 0
    assert (tmp_path / "c" / "smoke" / "my_wax.npy").is_file()
    assert cli(["build", "my_wax", "--scale", "smoke", "--cache", str(tmp_path / "c")]) == 2
    err = capsys.readouterr().err
    assert "no recipe 'my_wax'" in err and "--materials DIR" in err


def test_a_sample_too_large_for_memory_is_refused_before_the_build(tmp_path, monkeypatch):
    # 5e7 x 5 texels at k = 3 fit the 64 GiB data cap (25 GiB in float32), but its maps
    # (~200 B a texel) would not fit this machine: such a build was killed by the kernel.
    p = _bad(tmp_path, lambda s: s.replace("width = 110", "width = 50000000")
             .replace("height = 110", "height = 5").replace("kernel = 39", "kernel = 3"))
    monkeypatch.setattr(R.shutil, "disk_usage",
                        lambda d: shutil._ntuple_diskusage(10 ** 14, 0, 10 ** 14))
    monkeypatch.setattr(R, "_available_memory", lambda: 24 * 2 ** 30)
    with pytest.raises(R.RecipeError, match=r"'width', 'height': the paper build holds the "
                                            r"coefficient maps .* about 46\.6 GiB, and this "
                                            r"machine has 24\.0 GiB available"):
        R.build(str(p), "paper", tmp_path / "c", progress=False)
    assert not list((tmp_path / "c" / "paper").glob("yellow_wax*"))


def test_the_memory_estimate_bounds_the_maps_peak():
    # The estimate must not be below what material_maps takes (measured, tracemalloc);
    # a factor 2 above it at most, so that no buildable sample is refused for nothing.
    import tracemalloc

    for name in ("artificial_stone", "jade", "yellow_wax"):
        r = R.recipe(name)
        g = R.scaled_geometry(r, "smoke")
        tracemalloc.start()
        R.material_maps(r, "smoke")
        peak = tracemalloc.get_traced_memory()[1] / (g["width"] * g["height"])
        tracemalloc.stop()
        assert peak <= R._map_bytes_per_texel(r) <= 2 * peak + 100, (name, peak)


def test_available_memory_is_read():
    avail = R._available_memory()
    assert avail is None or 2 ** 20 < avail < 2 ** 50
