"""Fit time, RMSE and peak memory of every baseline, and its time as a ratio to GenSSS's.

    .venv/bin/python bench/baselines.py                                # blue wax, paper scale
    .venv/bin/python bench/baselines.py --material chessboard_4x4 --skip-gensss
    .venv/bin/python bench/baselines.py --scale standard --material blue_wax --kernel 19
    .venv/bin/python bench/baselines.py --select                       # + the RMSE choice

For the material at the scale (``gensss.synth.load_material``; the paper scale is the paper's
geometry, Table 2): GenSSS (``gensss.fit(data, K=K, transform=14, rng=0)``, default K = 5)
and each baseline at the GenSSS budget, its parameters from
:func:`gensss.baselines.match_storage` (within 5 % of the budget). NMF runs twice: capped at
40 sweeps (what the standard book used) and converged to ``--nmf-tol`` (its sweeps and
whether it converged are printed). ``--select`` adds each baseline's best setting among
:func:`gensss.baselines.candidates` by RMSE (:func:`gensss.baselines.best_at_budget`), with
the time of the whole selection.

Each method runs in its own child process, so its peak resident memory (``ru_maxrss``:
the data's mapped pages it touched included) is its own. Times are the median of
``--repeat`` fits inside that process (``fit_seconds``, perf_counter); the ratio is the
baseline's over GenSSS's from the same run. RMSE over all 3·N·D entries
(``gensss.metrics.model_rmse``). ``--kernel k2`` keeps the centre k2 x k2 offsets of the
kernel: the geometry (and cost) of a scaled kernel, not its physics. ``--threads`` sets
torch's and BLAS's threads in every child (default: the library defaults).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import gensss as gs  # noqa: E402

PLAN = ["homogeneous", "svd", "tucker", "subedit", "nmf-40", "nmf"]


def load(name: str, scale: str, kernel: int | None) -> gs.ScatteringData:
    from gensss.synth import load_material
    d = load_material(name, scale)
    if kernel and kernel != d.kernel:
        if kernel > d.kernel or kernel % 2 == 0:
            raise SystemExit(f"--kernel must be odd and at most {d.kernel}, got {kernel}")
        off, off2 = gs.data.offsets(d.kernel), gs.data.offsets(kernel)
        idx = {tuple(x): i for i, x in enumerate(off)}
        sel = np.array([idx[tuple(x)] for x in off2])
        d = gs.ScatteringData(np.ascontiguousarray(d.values[:, :, sel]), width=d.width,
                              height=d.height, kernel=kernel, name=d.name)
    return d


def child(args: argparse.Namespace) -> None:
    """Fit one method, print one JSON line."""
    if args.threads:
        import torch
        torch.set_num_threads(args.threads)
    from threadpoolctl import threadpool_limits

    from gensss import baselines
    from gensss.metrics import model_rmse
    from gensss.storage import gensss_bytes

    with threadpool_limits(args.threads or None):
        d = load(args.material, args.scale, args.kernel)
        budget = gensss_bytes(d.width, d.height, d.kernel, args.K)
        method = args.child
        out: dict = {"method": method}
        if method == "gensss":
            from gensss.fit import fit as gfit

            def f():
                return gfit(d, K=args.K, transform=14, rng=0)
            out.update(params={"K": args.K}, rule="-")
        elif method.startswith("select-"):
            base = method.split("-", 1)[1]
            kw = {"nmf": {"rng": 0, "tol": args.nmf_tol}}.get(base, {})
            t0 = time.perf_counter()
            m, table = baselines.best_at_budget(base, d, budget, fit_kw=kw)
            out.update(params=table[[r["best"] for r in table].index(True)]["params"],
                       rule=f"best of {len(table)}", table=table,
                       select_seconds=time.perf_counter() - t0)

            def f():
                return m
        else:
            base = "nmf" if method.startswith("nmf") else method
            match = baselines.match_storage(base, d, budget)
            kw = {}
            if base == "nmf":
                kw = ({"rng": 0, "max_iter": 40, "tol": 0.0} if method == "nmf-40"
                      else {"rng": 0, "tol": args.nmf_tol})
            out.update(params=match.params, rule=match.rule)

            def f():
                return baselines.fit(base, d, **match.params, **kw)
        times = []
        for _ in range(1 if method.startswith("select-") else args.repeat):
            m = f()
            times.append(float(m.fit_seconds))
        out.update(seconds=statistics.median(times), runs=times, bytes=int(m.storage_bytes()),
                   rel_gap=m.storage_bytes() / budget - 1, rmse=model_rmse(m, d),
                   n_iter=getattr(m, "n_iter_", None), converged=getattr(m, "converged_", None),
                   peak_gib=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2 ** 20,
                   geometry=[d.width, d.height, d.kernel], budget=budget)
    print("RESULT " + json.dumps(out, default=str), flush=True)


def run_child(args: argparse.Namespace, method: str) -> dict | None:
    cmd = [sys.executable, __file__, "--child", method, "--scale", args.scale, "--material",
           args.material, "--K", str(args.K), "--repeat", str(args.repeat),
           "--nmf-tol", str(args.nmf_tol)]
    if args.kernel:
        cmd += ["--kernel", str(args.kernel)]
    if args.threads:
        cmd += ["--threads", str(args.threads)]
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    p = subprocess.run(cmd, capture_output=True, text=True, env=env)
    for line in p.stdout.splitlines():
        if line.startswith("RESULT "):
            return json.loads(line[7:])
    print(f"  {method}: failed (exit {p.returncode}): {p.stderr.strip()[-600:]}", flush=True)
    return None


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scale", default="paper", choices=["smoke", "standard", "paper"])
    ap.add_argument("--material", default="blue_wax")
    ap.add_argument("--kernel", type=int, default=None)
    ap.add_argument("--K", type=int, default=5, help="GenSSS terms; its storage is the budget")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--nmf-tol", type=float, default=1e-5)
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--methods", nargs="+", default=PLAN)
    ap.add_argument("--skip-gensss", action="store_true")
    ap.add_argument("--select", action="store_true",
                    help="also choose tucker/nmf/subedit settings by RMSE (slow)")
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.child:
        child(a)
        return
    import torch
    print(f"{a.material} @ {a.scale}{f', kernel cut to {a.kernel}' if a.kernel else ''}; "
          f"budget GenSSS K={a.K}; threads torch {a.threads or torch.get_num_threads()}, "
          f"os {os.cpu_count()}; median of {a.repeat}; one child process per method; "
          f"load {os.getloadavg()[0]:.1f}", flush=True)
    methods = ([] if a.skip_gensss else ["gensss"]) + list(a.methods)
    if a.select:
        methods += ["select-tucker", "select-subedit", "select-nmf"]
    print(f"  {'method':15s} {'params':34s} {'MB':>7s} {'gap':>7s} {'fit s':>8s} "
          f"{'x GenSSS':>8s} {'RMSE':>10s} {'sweeps':>10s} {'peak GiB':>8s}", flush=True)
    t_g = None
    for method in methods:
        r = run_child(a, method)
        if r is None:
            continue
        if method == "gensss":
            t_g = r["seconds"]
            W, H, k = r["geometry"]
            print(f"  geometry {W}x{H}, k={k}", flush=True)
        ratio = f"{r['seconds'] / t_g:8.3f}" if t_g else f"{'n/a':>8s}"
        sw = "" if r["n_iter"] is None else f"{r['n_iter']}{'' if r['converged'] else ' (cap)'}"
        shown = ", ".join(f"{k_}={v}" for k_, v in r["params"].items())
        print(f"  {method:15s} {shown:34s} {r['bytes'] / 2 ** 20:7.2f} "
              f"{100 * r['rel_gap']:+6.1f}% {r['seconds']:8.2f} {ratio} {r['rmse']:10.4e} "
              f"{sw:>10s} {r['peak_gib']:8.2f}", flush=True)
        if "table" in r:
            for row in r["table"]:
                p = ", ".join(f"{k_}={v}" for k_, v in row["params"].items())
                extra = f" sweeps {row['n_iter']}" if "n_iter" in row else ""
                print(f"      {'*' if row['best'] else ' '} {p:32s} {row['rmse']:.4e} "
                      f"{row['seconds']:7.1f} s{extra}", flush=True)
            print(f"      selection: {r['select_seconds']:.1f} s in all", flush=True)


if __name__ == "__main__":
    main()
