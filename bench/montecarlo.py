"""Time the Monte Carlo validation at standard scale and print photons/s and events/s.

    .venv/bin/python bench/montecarlo.py [--scale standard] [--repeats 1] [--no-mitsuba]

Prints the wall time per method (median over repeats), the Monte Carlo throughput and the
headline numbers of the validation (R_tot per method, the dipole's relative error).
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from gensss.experiments.settings import settings
from gensss.experiments.validation import dipole_vs_mc_vs_mitsuba
from gensss.scale import SCALES


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scale", default="standard", choices=SCALES)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--no-mitsuba", action="store_true")
    a = ap.parse_args()
    walls, mc_s, mi_s, events, photons = [], [], [], [], []
    for rep in range(a.repeats):
        t = time.perf_counter()
        out = dipole_vs_mc_vs_mitsuba(a.scale, mitsuba=not a.no_mitsuba, rng=rep)
        walls.append(time.perf_counter() - t)
        mats = out["materials"].values()
        mc_s.append(sum(r["seconds"]["mc"] for r in mats))
        mi_s.append(sum(r["seconds"].get("mitsuba", 0.0) for r in mats))
        events.append(sum(r["mc_events"] for r in mats))
        # photons: 2 profiles (+1 beam run where Mitsuba rendered) x 3 channels per material
        n = settings("validation", a.scale)["photons"]
        photons.append(sum(3 * n * (3 if r["beam"]["mitsuba"] is not None else 2)
                           for r in mats))
    med = statistics.median
    print(f"scale={a.scale} repeats={a.repeats} total wall {med(walls):.1f} s "
          f"(target <= 300 s at standard)")
    print(f"monte carlo: {med(mc_s):.1f} s, {med(photons) / med(mc_s):,.0f} photons/s, "
          f"{med(events) / med(mc_s):,.0f} collisions/s")
    print(f"mitsuba: {med(mi_s):.1f} s")
    for note in out["notes"]:
        print("note:", note)
    np.set_printoptions(precision=4, suppress=True)
    for name, r in out["materials"].items():
        R = r["R_tot"]
        print(f"-- {name} (matched index)")
        print("  R_tot dipole ", R["dipole"])
        print("  R_tot MC     ", R["mc"], "+-", R["mc_se"])
        if R["mitsuba"] is not None:
            print("  R_tot Mitsuba", R["mitsuba"], "+-", R["mitsuba_se"])
            print("  R_tot MC (Mitsuba's finite slab)", R["mc_finite_slab"], "+-",
                  R["mc_finite_slab_se"])
            z = r["beam"]["z"]
            print("  profile z (Mitsuba - MC)/se: max |z| per channel",
                  np.nanmax(np.abs(z), axis=1), f"; {np.mean(np.abs(z[np.isfinite(z)]) > 3):.0%}"
                  f" of bins beyond 3 (MC: {r['beam'].get('estimator', 'cone count')}; "
                  f"Mitsuba: {r['beam'].get('seeds')} seeds)")
        rel = r["profile"]["rel_err_dipole"]
        print("  dipole/MC - 1 per radius bin (R channel):", rel[0])
        f = r["fresnel"]
        print(f"-- {name} (eta = {f['eta']}): R_tot dipole", f["R_tot_dipole"], " MC",
              f["R_tot_mc"], "+-", f["R_tot_mc_se"])


if __name__ == "__main__":
    main()
