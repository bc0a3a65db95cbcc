"""Fit time of every baseline as a ratio to GenSSS's, measured in the same run.

    .venv/bin/python bench/baselines.py                        # standard + paper scale
    .venv/bin/python bench/baselines.py --scale standard --material blue_wax --repeat 3
    .venv/bin/python bench/baselines.py --scale paper --material chessboard_4x4 --methods blend

For each scale and material: GenSSS (``gensss.fit(data, K=5, transform=14, rng=0)``) and
each baseline at the GenSSS K=5 storage budget where its size parameter can meet it
(:func:`gensss.baselines.match_storage`; Tucker cannot: PD=7 alone costs 24 doubles per
texel against GenSSS's 15, so it runs at the paper's T=20, PD=7 and its size is printed).
Times are the median of ``--repeat`` fits (perf_counter, the ``fit_seconds`` each model
records); the ratio is baseline / GenSSS in the same process. RMSE over all 3·N·D entries.
Data come from ``gensss.synth.load_material``; where that is unavailable the bench makes an
albedo-modulated heterogeneous material locally and says so.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import gensss as gs  # noqa: E402
from gensss import baselines  # noqa: E402
from gensss.storage import format_size, gensss_bytes  # noqa: E402

LOCAL_SHAPES = {"standard": (48, 48, 15), "paper": (108, 108, 35)}


def local_material(scale: str) -> gs.ScatteringData:
    W, H, k = LOCAL_SHAPES[scale]
    g = np.random.default_rng(0)
    n = W * H
    r = gs.data.radius(k)
    ys, xs = np.divmod(np.arange(n), W)
    mfp = 1.0 + 0.8 * np.sin(xs / 5.0)[None] * np.cos(ys / 7.0)[None] + 0.1 * g.random((3, n))
    v = np.exp(-r[None, None] / mfp[:, :, None]) / (1 + r)
    ok = gs.data.exit_inside(W, H, k)
    v = v * ok / v.sum(axis=2, keepdims=True) * g.uniform(0.3, 0.9, (3, n, 1))
    return gs.ScatteringData(v, width=W, height=H, kernel=k, name=f"local-{scale}")


def get_data(name: str, scale: str) -> gs.ScatteringData:
    try:
        from gensss.synth import load_material
    except ImportError as e:
        print(f"  gensss.synth.load_material unavailable ({e}); using a local material")
        return local_material(scale)
    t0 = time.perf_counter()
    d = load_material(name, scale)
    print(f"  loaded {name} at {scale} scale in {time.perf_counter() - t0:.1f} s")
    return d


def gensss_fit():
    try:
        from gensss.fit import fit
    except ImportError as e:
        return None, f"gensss.fit is not available yet ({e}); ratios are not printed"
    return fit, ""


def median_fit(fn, repeat: int):
    times, model = [], None
    for _ in range(repeat):
        model = fn()
        times.append(model.fit_seconds)
    return model, statistics.median(times), times


def rmse(model, data) -> float:
    v = np.asarray(data.values, dtype=np.float64)
    return float(np.sqrt(((model.reconstruct() - v) ** 2).mean()))


def run(name: str, scale: str, repeat: int, skip_gensss: bool = False,
        methods: list[str] | None = None) -> None:
    print(f"\n== {name} @ {scale} ==")
    data = get_data(name, scale)
    W, H, k = data.width, data.height, data.kernel
    budget = gensss_bytes(W, H, k, 5)
    print(f"  {W}x{H}, k={k}, N*D = {data.n_texels * data.n_offsets:,} per channel; "
          f"GenSSS K=5 budget {format_size(budget)}")
    print(f"  {'method':12s} {'params':26s} {'size':>10s} {'rule':16s} {'fit s':>8s} "
          f"{'x GenSSS':>9s} {'RMSE':>10s}  runs", flush=True)
    t_g = None

    def show(method, shown, b, rule, t, ts, e):
        ratio = f"{t / t_g:9.3f}" if t_g else f"{'n/a':>9s}"
        print(f"  {method:12s} {shown:26s} {format_size(b):>10s} {rule:16s} {t:8.3f} "
              f"{ratio} {e:10.3e}  {' '.join(f'{x:.2f}' for x in ts)}", flush=True)

    gfit, why = gensss_fit()
    if skip_gensss:
        gfit, why = None, "GenSSS skipped (--skip-gensss); ratios are not printed"
    if gfit is not None:
        m, t_g, ts = median_fit(lambda: gfit(data, K=5, transform=14, rng=0), repeat)
        show("gensss", "K=5", m.storage_bytes(), "-", t_g, ts, rmse(m, data))
    else:
        print("  " + why)
    # cheapest first, so a run cut short still reports most methods
    plan = [("homogeneous", {}), ("svd", {}), ("tucker", None), ("subedit", {}),
            ("nmf", {"rng": 0}), ("blend", {"rng": 0})]
    for method, extra in plan:
        if methods and method not in methods:
            continue
        if extra is None:
            params, rule = {"rank": 20, "degree": 7}, "paper T=20 PD=7"
        else:
            match = baselines.match_storage(method, data, budget)
            params, rule = {**match.params, **extra}, match.rule
        m, t, ts = median_fit(lambda: baselines.fit(method, data, **params), repeat)  # noqa: B023
        shown = ", ".join(f"{k_}={v}" for k_, v in params.items() if k_ != "rng")
        show(method, shown, m.storage_bytes(), rule, t, ts, rmse(m, data))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scale", nargs="+", default=["standard", "paper"],
                    choices=["smoke", "standard", "paper"])
    ap.add_argument("--material", nargs="+", default=["artificial_stone"],
                    help="material names (gensss.synth.list_materials())")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--skip-gensss", action="store_true", help="time the baselines only")
    ap.add_argument("--methods", nargs="+", default=None,
                    help="baselines to time (default all: homogeneous svd tucker subedit nmf "
                         "blend)")
    a = ap.parse_args(argv)
    import os
    print(f"CPU threads: torch {__import__('torch').get_num_threads()}, os {os.cpu_count()}; "
          f"median of {a.repeat}")
    for scale in a.scale:
        for name in a.material:
            run(name, scale, a.repeat, a.skip_gensss, a.methods)


if __name__ == "__main__":
    main()
