"""Build the synthetic materials and print seconds and peak memory per material.

    .venv/bin/python bench/synth_build.py                 # all eight, paper scale
    .venv/bin/python bench/synth_build.py jade blue_wax --scale standard --cache /tmp/c

Each material is built in a fresh subprocess so its peak RSS (ru_maxrss of the child) is its
own. Targets (issue 3): all eight at paper scale <= 15 minutes, peak <= 4 GiB each.
The machine is shared: report the load average printed at the end with the numbers.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile

CHILD = r"""
import json, resource, sys, time
from gensss.synth import build
name, scale, cache = sys.argv[1], sys.argv[2], sys.argv[3]
t = time.perf_counter()
p = build(name, scale, cache, force=True, progress=False)
dt = time.perf_counter() - t
rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
cpu = resource.getrusage(resource.RUSAGE_SELF)
print(json.dumps({"name": name, "seconds": dt, "peak_rss": rss, "path": str(p),
                  "cpu_s": cpu.ru_utime + cpu.ru_stime}))
"""


def main() -> int:
    sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
    from gensss.synth import list_materials
    ap = argparse.ArgumentParser()
    ap.add_argument("names", nargs="*")
    ap.add_argument("--scale", default="paper")
    ap.add_argument("--cache", default=None, help="default: a temporary directory")
    ap.add_argument("--keep", action="store_true", help="keep the temporary cache")
    a = ap.parse_args()
    names = a.names or list_materials()
    cache = a.cache or tempfile.mkdtemp(prefix="gensss-synth-bench-")
    total, peak = 0.0, 0
    print(f"{'material':18s} {'seconds':>8s} {'cpu s':>8s} {'peak RSS':>10s} {'file':>10s}")
    for n in names:
        out = subprocess.run([sys.executable, "-c", CHILD, n, a.scale, cache], check=True,
                             capture_output=True, text=True,
                             cwd=os.path.join(os.path.dirname(__file__), ".."))
        r = json.loads(out.stdout.strip().splitlines()[-1])
        size = os.path.getsize(r["path"])
        total += r["seconds"]
        peak = max(peak, r["peak_rss"])
        print(f"{n:18s} {r['seconds']:8.1f} {r['cpu_s']:8.1f} {r['peak_rss'] / 2**30:8.2f} GiB "
              f"{size / 2**30:6.2f} GiB", flush=True)
        if not a.keep and a.cache is None:
            os.unlink(r["path"])
            os.unlink(r["path"][:-4] + ".json")
    print(f"{'total':18s} {total:8.1f} s; max peak RSS {peak / 2**30:.2f} GiB "
          f"(targets: <= 900 s, <= 4 GiB); load average {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
