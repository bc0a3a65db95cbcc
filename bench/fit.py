"""Benchmarks of the GenSSS fit (issue: foundation). Prints its figures; asserts nothing.

    python bench/fit.py big         # whole fit, chessboard 4x4 at paper scale (3 x 76,729 x 1,521)
    python bench/fit.py bandwidth   # the fitness evaluation against the memory-bandwidth bound
    python bench/fit.py reference   # fast path vs gensss.reference on 16,384 x 1,521
    python bench/fit.py grid        # the GA's genes vs a dense grid over the genes
    python bench/fit.py all

Targets (from the issue): big fit <= 5 min and peak RSS <= 2.5x the data; fitness >= half the
bandwidth bound; >= 100x faster than the reference for a final RMSE within 0.5 %; the GA's
genes within 0.5 % of the grid's best full-data RMSE. Timings on these machines are noisy:
each says how many runs it took the median of.
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import subprocess
import sys
import time

import numpy as np
import torch

import gensss as gs
from gensss import reference, transforms
from gensss.fit import DEFAULT_SEARCH_ROWS, channel_max, make_fitness
from gensss.metrics import model_rmse
from gensss.runtime import as_tensor
from gensss.synth import load_material


def peak_rss_gib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2 ** 20


def _load(name: str):
    print(f"loading {name} (paper scale; built on first use)...", flush=True)
    return load_material(name, "paper")


def bench_big(args) -> dict:
    # run in a fresh process so the peak RSS is the fit's alone
    code = (
        "import json, resource, time, sys\n"
        "import gensss as gs\nfrom gensss.synth import load_material\n"
        "from gensss.metrics import model_rmse\n"
        "d = load_material('chessboard_4x4', 'paper')\n"
        "t0 = time.perf_counter(); m = gs.fit(d, K=5, transform=14, rng=0)\n"
        "t = time.perf_counter() - t0\n"
        "rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024\n"
        "e = model_rmse(m, d)\n"
        "print(json.dumps({'seconds': t, 'search_seconds': m.search_seconds,"
        " 'rounds_seconds': float(m.round_seconds.sum()), 'peak_rss': rss,"
        " 'data_bytes': d.nbytes, 'rmse': e, 'ga': m.ga, 'shape': list(d.shape)}))\n")
    _load("chessboard_4x4")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    out = json.loads(r.stdout.strip().splitlines()[-1])
    print(f"big fit {out['shape']} float32: {out['seconds']:.1f} s (search "
          f"{out['search_seconds']:.1f} s, 15 rounds {out['rounds_seconds']:.1f} s), target "
          f"<= 300 s")
    ratio = out["peak_rss"] / out["data_bytes"]
    print(f"  peak RSS {out['peak_rss'] / 2**30:.2f} GiB = {ratio:.2f}"
          f" x the data ({out['data_bytes'] / 2**30:.2f} GiB), target <= 2.5x")
    print(f"  RMSE {out['rmse']:.4g}; GA generations "
          f"{[g['generations'] for g in out['ga']]}")
    return out


def _copy_rate(nbytes: int, repeats: int = 5) -> float:
    """Bytes moved (read + written) per second by a plain tensor copy of nbytes."""
    a = torch.empty(nbytes // 4, dtype=torch.float32).uniform_()
    b = torch.empty_like(a)
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        b.copy_(a)
        ts.append(time.perf_counter() - t0)
    return 2 * nbytes / statistics.median(ts)


def bench_bandwidth(args) -> dict:
    d = _load("chessboard_4x4")
    t = transforms.get(14)
    rng = np.random.default_rng(0)
    rows = np.sort(rng.choice(d.n_texels, DEFAULT_SEARCH_ROWS, replace=False))
    A = torch.from_numpy(np.asarray(d.values[:, rows], dtype=np.float32))
    sc = channel_max(d.values)
    lo, hi = t.bounds(d)
    pop = lo + rng.random((20, 2)) * (hi - lo)
    out = {}
    for fast in (True, False):
        fun = make_fitness(A[[1]], t, d.radius, sc[[1]], fast=fast)
        fun(pop)  # warm start as in generation > 0
        reps, iters = [], []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            fun(pop)
            reps.append(time.perf_counter() - t0)
            iters.append(fun.state["iterations"])
        out[fun.state["kernel"]] = (statistics.median(reps), statistics.median(iters))
    sec, it = out["power"]
    P = len(pop)
    n, D = A.shape[1:]
    m = n * D * 4  # one member's matrix in float32
    # What one evaluation must touch with the power kernel (gensss.fit._power_kernel), per
    # member: form T (read ln Â, write T: 2m), each power iteration reads T twice and the
    # final u once ((2 it + 1) m), and once per population the float64 Â for the error
    # (2m in all). The kernel's own extra passes (the clamp, the in-place exp) and the
    # vector work are not counted: they are what the fraction measures.
    total = P * (2 + 2 * it + 1) * m + 2 * m
    rate = _copy_rate(256 * 2 ** 20)
    bound = total / rate
    print(f"fitness of a population of {P} on {n} rows x {D}: median {sec * 1e3:.0f} ms of "
          f"{args.repeats} runs ({it:.0f} power iterations; the generic elementwise path "
          f"{out['generic'][0] * 1e3:.0f} ms)")
    print(f"  bytes it must touch {total / 2**30:.2f} GiB; copy rate {rate / 2**30:.2f} GiB/s "
          f"(read + write); bound {bound * 1e3:.0f} ms")
    print(f"  fraction of the bandwidth bound reached: {bound / sec:.2f} (target >= 0.5)")
    return {"seconds": sec, "generic_seconds": out["generic"][0], "iterations": it,
            "bound_seconds": bound, "fraction": bound / sec, "copy_rate": rate}


def bench_reference(args) -> dict:
    d = _load("marble_closeup")  # 128 x 128 x 39^2 = 16,384 x 1,521
    assert d.values.shape[1:] == (16384, 1521)
    t = transforms.get(14)
    sc = channel_max(d.values)
    lo, hi = t.bounds(d)
    rng = np.random.default_rng(0)
    # the reference's fitness: one LAPACK SVD of the whole channel per chromosome
    A = np.asarray(d.values[1], dtype=np.float64)
    ts = []
    for g in lo + rng.random((args.ref_evals, 2)) * (hi - lo):
        t0 = time.perf_counter()
        reference.fitness(A, t, g, d.radius, sc[1])
        ts.append(time.perf_counter() - t0)
    per_eval = statistics.median(ts)
    print(f"reference fitness (full LAPACK SVD of 16,384 x 1,521): median {per_eval:.1f} s of "
          f"{len(ts)}")
    # the fast path on all rows follows the reference's GA (its fitness equals the
    # reference's to 1e-6, tests/test_reference.py); its evaluation count is the reference's
    t0 = time.perf_counter()
    full = gs.fit(d, K=5, rng=0, search_rows=None)
    t_full = time.perf_counter() - t0
    n_eval = sum(g["n_evaluations"] for g in full.ga)
    ref_seconds = n_eval * per_eval
    t0 = time.perf_counter()
    fast = gs.fit(d, K=5, rng=0)
    t_fast = time.perf_counter() - t0
    e_full, e_fast = model_rmse(full, d), model_rmse(fast, d)
    print(f"fast path, all rows: {t_full:.1f} s, {n_eval} evaluations, RMSE {e_full:.5g}")
    print(f"fast path, default ({DEFAULT_SEARCH_ROWS} search rows): {t_fast:.1f} s, RMSE "
          f"{e_fast:.5g} ({100 * (e_fast / e_full - 1):+.2f} % vs all rows; target within 0.5 %)")
    print(f"reference (extrapolated: {n_eval} evaluations x {per_eval:.1f} s): "
          f"{ref_seconds / 3600:.1f} h; speed-up {ref_seconds / t_fast:.0f}x (target >= 100x)")
    return {"ref_eval_seconds": per_eval, "n_evaluations": n_eval, "ref_seconds": ref_seconds,
            "fast_seconds": t_fast, "full_rows_seconds": t_full, "rmse_full": e_full,
            "rmse_fast": e_fast}


def bench_grid(args) -> dict:
    d = _load("marble_closeup")
    t = transforms.get(14)
    sc = channel_max(d.values)
    lo, hi = t.bounds(d)
    a = np.linspace(lo[0], hi[0], args.grid)
    r = np.linspace(lo[1], hi[1], args.grid)
    grid = np.array([(x, y) for x in a for y in r])
    A = as_tensor(np.asarray(d.values, dtype=np.float32))
    m = gs.fit(d, K=1, rng=0)
    out = {}
    t0 = time.perf_counter()
    for c in range(3):
        fun = make_fitness(A[[c]], t, d.radius, sc[[c]])
        g = np.concatenate([fun(grid[s:s + 40]) for s in range(0, len(grid), 40)])
        ga_val = float(fun(m.genes[c][None])[0])
        best = float(g.min())
        out["RGB"[c]] = {"grid_best": best, "grid_genes": grid[int(np.argmin(g))].tolist(),
                         "ga": ga_val, "ga_genes": m.genes[c].tolist()}
        print(f"channel {'RGB'[c]}: grid ({args.grid}x{args.grid}) best full-data relative "
              f"RMSE {best:.5g} at {np.round(grid[int(np.argmin(g))], 3).tolist()}; GA "
              f"{ga_val:.5g} at {np.round(m.genes[c], 3).tolist()} "
              f"({100 * (ga_val / best - 1):+.2f} %, target <= +0.5 %)")
    print(f"  grid took {time.perf_counter() - t0:.0f} s; the GA search {m.search_seconds:.0f} s")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("what", nargs="?", default="all",
                    choices=["big", "bandwidth", "reference", "grid", "all"])
    ap.add_argument("--ref-evals", type=int, default=2)
    ap.add_argument("--grid", type=int, default=30)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    todo = ["bandwidth", "grid", "reference", "big"] if args.what == "all" else [args.what]
    for w in todo:
        print(f"== {w}", flush=True)
        globals()[f"bench_{w}"](args)
    print(f"peak RSS of this process {peak_rss_gib():.2f} GiB")


if __name__ == "__main__":
    main()
