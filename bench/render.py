"""Rendering benchmarks. Sub-commands:

    .venv/bin/python bench/render.py frame                       # one 512 x 512 frame, by stage

    .venv/bin/python bench/render.py transport                   # paper scale, chessboard_4x4
    .venv/bin/python bench/render.py transport --repeat 7 --check

``transport``: seconds of the texture-space transport B = T(E) (``gensss.render.transport``)
on one material (default the largest, chessboard_4x4 at paper scale: 277 x 277 texels,
k = 39):

- the measured data's direct gather (the reference; target <= 2 s);
- GenSSS for K = 1..20, truncations of one K = 20 fit
  (``gensss.fit(data, K=20, transform=14, rng=0, search_rows=1024)``, cached in
  ``bench/out/``), with the least-squares line t = a + b K and its R² (target >= 0.98), and
  K = 5 (target <= 0.2 s);
- each baseline at the GenSSS K = 5 storage budget (``gensss.baselines.match_storage``),
  as a ratio to GenSSS K = 5 measured in the same run, beside the paper's Table 4 ratios.
  The baselines' transport cost depends on their sizes (K, rank, clusters, samples), not on
  their values, so they are built with random factors of the matched sizes rather than
  fitted (fitting NMF and SubEdit at paper scale takes many minutes); the GenSSS timing uses
  the real fit, because its cost depends on the fitted range and on how many entries clip.

The K sweep is timed in rounds (each round times every K once, in turn), so that a drift of
the machine's speed falls on every K alike; its lines are fitted to the fastest round per K
(timeit's estimator: other jobs only add time) and, for comparison, to the medians, as
``gensss.experiments.renders.sweep_transport`` does. Other times are medians of ``--repeat``
calls after one warm-up call (the warm-up also builds what a renderer precomputes once per model:
kernel spectra, the GenSSS clip correction; its seconds are printed separately). The
machine is shared with other jobs: the medians are what to quote, and the spread is
printed. ``--check`` also runs the oracle
(``transport.gather`` through ``reconstruct``) once for the data and GenSSS K = 5 and prints
the agreement. ``--svd-sweep`` times only the FFT machinery (plain SVD, random factors,
K = 1..20) on the material's geometry.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import render_frame  # noqa: E402  (the ``frame`` sub-command)

import gensss as gs  # noqa: E402
from gensss import baselines  # noqa: E402
from gensss.experiments.renders import exact_transport_fit, linear_fit  # noqa: E402
from gensss.render import transport as T  # noqa: E402
from gensss.storage import gensss_bytes  # noqa: E402

OUT = Path(__file__).resolve().parent / "out"

#: The paper's Table 4: render minutes of the dragon scene per material (blue wax,
#: chessboard 4x4, jade, yellow wax).
TABLE4 = {
    "measured data": (6.76, 6.94, 6.74, 7.05),
    "Peers et al. (NMF)": (10.52, 8.77, 8.43, 13.05),
    "SubEdit": (8.19, 7.72, 7.59, 8.97),
    "GenSSS K=5": (8.33, 7.26, 7.31, 9.18),
}
TABLE4_MATERIALS = ("blue wax", "chessboard 4x4", "jade", "yellow wax")


def once(fn) -> float:
    """Seconds of one call."""
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def timed(fn, repeat: int) -> tuple[float, float, list[float]]:
    """(first call seconds, median of ``repeat`` further calls, those calls)."""
    first = once(fn)
    ts = [once(fn) for _ in range(repeat)]
    return first, statistics.median(ts), ts


def spread(ts: list[float]) -> str:
    return f"[{min(ts):.3f}..{max(ts):.3f}]"


def gensss_model(data: gs.ScatteringData, material: str, scale: str) -> gs.GenSSSModel:
    path = OUT / f"gensss_{material}_{scale}_K20.npz"
    if path.exists():
        m = gs.load_model(path)
        if (m.width, m.height, m.kernel) == (data.width, data.height, data.kernel):
            print(f"  GenSSS K=20 model from {path.relative_to(OUT.parent.parent)}")
            snapped = np.array([m.transform.snap(g) for g in m.genes])
            if (snapped == m.genes).all():
                return m
            # a fit stored before gensss.fit snapped near-identity optima: the same search
            # gives the same GA genes, so refitting the K terms with them snapped is the fit
            print(f"  its genes snapped to the identity (Transform.snap): {snapped.tolist()};"
                  " refitting the K terms with them", flush=True)
            t0 = time.perf_counter()
            m = gs.fit(data, K=20, transform=14, genes=snapped)
            m.save(path)
            print(f"  refitted in {time.perf_counter() - t0:.0f} s")
            return m
    print("  fitting GenSSS K=20 (transform 14, rng 0, search_rows 1024) ...", flush=True)
    t0 = time.perf_counter()
    m = gs.fit(data, K=20, transform=14, rng=0, search_rows=1024)
    OUT.mkdir(parents=True, exist_ok=True)
    m.save(path)
    print(f"  fitted in {time.perf_counter() - t0:.0f} s, saved to {path}")
    return m


def random_baselines(data: gs.ScatteringData, rng: int = 0) -> dict:
    """Each baseline with random factors at the GenSSS K = 5 storage budget."""
    W, H, k = data.width, data.height, data.kernel
    N, D = W * H, k * k
    g = np.random.default_rng(rng)
    budget = gensss_bytes(W, H, k, 5)
    out = {}
    p = baselines.match_storage("svd", data, budget).params
    out["SVD"] = (baselines.SVDModel(g.random((3, p["K"], N)), g.random((3, p["K"], D)),
                                     width=W, height=H, kernel=k), p)
    try:
        p = baselines.match_storage("tucker", data, budget).params
    except ValueError:   # PD = 7 alone costs 24 doubles a texel against GenSSS K=5's 15
        p = {"rank": 20, "degree": 7, "note": "paper's T=20, PD=7: no Tucker fits the budget"}
    r = baselines.tucker.tucker_ranks(N, k, p["rank"])
    out["Tucker"] = (baselines.TuckerModel(
        g.random(r), [g.random((N, r[0])), g.random((k, r[1])), g.random((k, r[2]))],
        g.random((3, N, p["degree"] + 1)), width=W, height=H, kernel=k, rank=p["rank"]), p)
    p = baselines.match_storage("nmf", data, budget).params
    C, rk = p["n_clusters"], p["rank"]
    out["Peers et al. (NMF)"] = (baselines.NMFModel(
        g.random((C, 3, D)), g.integers(0, C, N), g.random((3, N, rk)), g.random((3, rk, D)),
        width=W, height=H, kernel=k), p)
    p = baselines.match_storage("subedit", data, budget).params
    per_channel = np.broadcast_to(p["n_samples"], 3)     # one count, or one per channel
    S = max(len(baselines.subedit_knots(k, int(n))) for n in per_channel)
    out["SubEdit"] = (baselines.SubEditModel(np.log(g.uniform(1e-3, 1.0, (3, N, S))),
                                             width=W, height=H, kernel=k,
                                             n_samples=tuple(int(n) for n in per_channel)), p)
    out["homogeneous"] = (baselines.HomogeneousModel(g.random((3, D)), width=W, height=H,
                                                     kernel=k), {})
    return out


def copy_time(data: gs.ScatteringData, repeat: int) -> tuple[float, list[float]]:
    """Seconds of one plain in-memory copy of the data (a bandwidth yardstick)."""
    import torch

    src = torch.from_numpy(np.array(data.values))
    _, med, ts = timed(lambda: src.clone(), repeat)
    return med, ts


def fit_line(K, t) -> tuple[float, float, float]:
    """(intercept, slope, R²) of the least-squares line t = a + b K: the book's fit
    (:func:`gensss.experiments.renders.linear_fit`)."""
    f = linear_fit(K, t)
    return f["intercept"], f["slope"], f["r2"]


def svd_sweep(W: int, H: int, k: int, repeat: int, dt: type) -> None:
    """The FFT machinery alone: plain SVD (K convolutions a channel) with random factors,
    K = 1..20, and its line t = a + b K."""
    g = np.random.default_rng(0)
    E = g.uniform(0.0, 1.0, (3, H, W))
    Ks, meds = np.arange(1, 21), []
    for K in Ks:
        m = baselines.SVDModel(g.random((3, K, W * H)), g.random((3, K, k * k)), width=W,
                               height=H, kernel=k)
        _, md, ts = timed(lambda m=m: T.transport(m, E, dtype=dt), repeat)
        meds.append(md)
        print(f"  SVD K={K:2d} (K FFT convolutions a channel): {md:.3f} s {spread(ts)}",
              flush=True)
        T.clear_cache()
    a, b, r2 = fit_line(Ks, meds)
    print(f"SVD FFT sweep {W}x{H}, k={k}: t = {a:.4f} + {b:.4f} K s, R^2 = {r2:.4f}")


def cmd_transport(args: argparse.Namespace) -> None:
    import torch

    from gensss.synth import load_material

    if args.svd_sweep:
        d = load_material(args.material, args.scale)
        print(f"FFT sweep on the {args.material} {args.scale} geometry, median of "
              f"{args.repeat}, {torch.get_num_threads()} threads (machine shared)")
        svd_sweep(d.width, d.height, d.kernel, args.repeat,
                  np.float32 if args.dtype == "float32" else np.float64)
        return

    print(f"transport bench: {args.material} at {args.scale} scale, torch "
          f"{torch.__version__}, {torch.get_num_threads()} threads, dtype {args.dtype}, "
          f"median of {args.repeat} (machine shared with other jobs)")
    t0 = time.perf_counter()
    data = load_material(args.material, args.scale)
    print(f"  data {data.width}x{data.height}, k={data.kernel}, {data.dtype}, "
          f"{data.nbytes / 2**30:.2f} GiB (loaded/mapped in {time.perf_counter() - t0:.1f} s)")
    g = np.random.default_rng(0)
    E = g.uniform(0.0, 1.0, (3, data.height, data.width))
    E[:, :, : data.width // 4] = 0.0                       # a shadowed band
    area = np.ones((data.height, data.width))
    dt = np.float32 if args.dtype == "float32" else np.float64

    def run(rep):
        return lambda: T.transport(rep, E, area=area, dtype=dt)

    mc, ts = copy_time(data, args.repeat)
    print(f"\nreference: one plain copy of the {data.nbytes / 2**30:.2f} GiB data: {mc:.3f} s "
          f"{spread(ts)} (memory bandwidth under the current load)")
    rows = []
    first, med, ts = timed(run(data), args.repeat)
    print(f"measured data, direct gather: {med:.3f} s {spread(ts)} = {med / mc:.1f} copies "
          f"(target <= 2 s; first call incl. the offset-major re-layout {first:.1f} s)")
    rows.append(("measured data", med, ""))

    model = gensss_model(data, args.material, args.scale)
    m5 = model.truncate(5)
    print(f"GenSSS genes per channel (alpha, range): {np.round(model.genes, 3).tolist()}")
    plan = T.gensss_plan(m5)
    for c, pc in enumerate(plan):
        clip = ("model evaluated at every (x_i, d), clip included" if pc["mode"] == "eval"
                else "clip correction recomputed per call (more than "
                f"{T.SPARSE_FRACTION:.0%} of N*D clip)" if pc["n_clip"] is None else
                f"{pc['n_clip']} clip corrections in a sparse matrix")
        print(f"  channel {'RGB'[c]}: {pc['mode']}, {pc['n_inside']} of {data.n_offsets} "
              f"offsets within the range, {clip}")
    Ks = np.array([int(x) for x in args.ks.split(",")]) if args.ks else \
        np.arange(1, model.K + 1)
    # Timed in rounds (every K once a round), as gensss.experiments.renders.sweep_transport
    # does: a drift of the machine's speed then falls on every K alike.
    models = [model.truncate(int(K)) for K in Ks]
    fns = {"exact": [run(mk) for mk in models]}
    if args.linear:
        fns["no clip"] = [lambda mk=mk: T.gensss_transport(mk, E, area=area, dtype=dt,
                                                           clip=False) for mk in models]
    firsts = {k: [once(f) for f in v] for k, v in fns.items()}
    ts = {k: [[] for _ in Ks] for k in fns}
    for k, v in fns.items():     # each form its own rounds: a second-long exact call would
        for _ in range(args.repeat):         # disturb the millisecond one timed after it
            for i in range(len(Ks)):
                ts[k][i].append(once(v[i]))
    med = {k: [statistics.median(x) for x in v] for k, v in ts.items()}
    low = {k: np.array([min(x) for x in v]) for k, v in ts.items()}
    for i, K in enumerate(Ks):
        line = (f"  GenSSS K={K:2d}: {med['exact'][i]:.3f} s {spread(ts['exact'][i])}  (first "
                f"call incl. precompute {firsts['exact'][i]:.2f} s)")
        if args.linear:
            line += f"; without the clip {med['no clip'][i]:.4f} s {spread(ts['no clip'][i])}"
        print(line, flush=True)
    meds = np.array(med["exact"])
    n_clip, n_rec = np.array([T.clip_work(mk, dtype=dt) for mk in models]).T  # plans built
    del models, fns
    T.clear_cache()
    t5 = float(meds[list(Ks).index(5)])
    print(f"GenSSS K=5: {t5:.3f} s (target <= 0.2 s)")
    for k in ts:
        what = ("exact" if k == "exact" else "without the clip (the paper's renderer: K FFT "
                "convolutions, the direct sum within the range)")
        a, b, r2 = fit_line(Ks, low[k])
        r2m = fit_line(Ks, med[k])[2]
        print(f"linear fit over K = {','.join(map(str, Ks))}, {what}: fastest of "
              f"{args.repeat} rounds t = {a:.4f} + {b:.4f} K s, R^2 = {r2:.4f} (target >= "
              f"0.98); on the medians R^2 = {r2m:.4f}")
    fc = exact_transport_fit(Ks, n_clip, n_rec, low["exact"])
    print(f"exact, fitted to its work (fastest rounds): t = {fc['intercept']:.4f} s + "
          f"{fc['coef']['K']:.4f} s per term + {1e9 * fc['coef']['n_clip']:.3g} ns per clipped "
          f"entry + {fc['coef']['K_recomputed']:.4f} s per term and recomputed channel, "
          f"R^2 = {fc['r2']:.4f}; clipped entries per K: {n_clip.tolist()}, channels "
          f"recomputed per call: {n_rec.tolist()}")
    rows.append(("GenSSS K=5", t5, ""))
    exact = T.transport(m5, E, area=area, dtype=dt)
    f, tl, ts_l = timed(lambda: T.gensss_transport(m5, E, area=area, dtype=dt, clip=False),
                        args.repeat)
    lin = T.gensss_transport(m5, E, area=area, dtype=dt, clip=False)
    dev = float(np.abs(lin - exact).max() / np.abs(exact).max())
    den = float(abs((lin - exact).sum()) / exact.sum())
    print(f"GenSSS K=5 without the clip (clip=False, the linear model outside the range): "
          f"{tl:.3f} s {spread(ts_l)}; differs from the exact transport by {dev:.2e} of max B "
          f"(energy {den:.2e}); min B {lin.min():.3g}")
    T.clear_cache()

    for name, (rep, p) in random_baselines(data).items():
        f, md, ts_b = timed(run(rep), args.repeat)
        desc = ", ".join(f"{k}={v}" for k, v in p.items())
        print(f"{name} ({desc}): {md:.3f} s {spread(ts_b)}  (first {f:.2f} s)", flush=True)
        rows.append((name, md, desc))
        T.clear_cache()

    print("\nratio to GenSSS K=5 (transport only) beside the paper's Table 4 (whole render,"
          " dragon scene; ratio = method / GenSSS K=5 per material)")
    g5 = TABLE4["GenSSS K=5"]
    print(f"  {'method':<22} {'ours':>7}   " + "  ".join(f"{m:>14}" for m in TABLE4_MATERIALS))
    for name, md, _ in rows:
        paper = TABLE4.get(name)
        ptxt = "  ".join(f"{x / y:14.2f}" for x, y in zip(paper, g5, strict=True)) if paper else ""
        print(f"  {name:<22} {md / t5:7.2f}   {ptxt}")

    if args.check:
        print("\noracle check (gather through reconstruct, float64):", flush=True)
        for name, rep in (("measured data", data), ("GenSSS K=5", m5)):
            t0 = time.perf_counter()
            ref = T.gather(rep, E, area=area)
            tg = time.perf_counter() - t0
            B = T.transport(rep, E, area=area, dtype=dt)
            err = float(np.abs(B - ref).max() / np.abs(ref).max())
            print(f"  {name}: max |fast - oracle| / max |oracle| = {err:.2e} (oracle "
                  f"{tg:.1f} s)")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    t = sub.add_parser("transport", help="texture-space transport of every representation")
    t.add_argument("--material", default="chessboard_4x4")
    t.add_argument("--scale", default="paper")
    t.add_argument("--repeat", type=int, default=5)
    t.add_argument("--dtype", choices=("float64", "float32"), default="float32",
                   help="the data's own dtype and Mitsuba's (default float32)")
    t.add_argument("--ks", default="", help="comma-separated K of the sweep (default 1..20)")
    t.add_argument("--check", action="store_true", help="also run the oracle once")
    t.add_argument("--linear", action="store_true",
                   help="also time every K without the clip (gensss_transport(clip=False))")
    t.add_argument("--svd-sweep", action="store_true",
                   help="only the FFT machinery: SVD with random factors, K = 1..20")
    t.set_defaults(fn=cmd_transport)
    render_frame.add_parser(sub)
    args = ap.parse_args(argv)
    args.fn(args)


if __name__ == "__main__":
    main()
