"""Command line: ``python -m gensss fit DATA -o MODEL`` and ``python -m gensss info FILE``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["main"]


def _fit(a: argparse.Namespace) -> int:
    import gensss as gs
    from gensss.metrics import model_rmse
    from gensss.storage import format_size, measured_bytes

    out = Path(a.output)
    if out.suffix != ".npz":
        out = out.with_name(out.name + ".npz")
    if not out.parent.is_dir():
        raise FileNotFoundError(f"output directory {out.parent} does not exist")
    data = gs.load_data(a.data)
    print(f"{a.data}: {data.width}x{data.height} texels, kernel {data.kernel}, {data.dtype}, "
          f"{format_size(data.nbytes)} in memory")
    rows = None if a.search_rows == 0 else a.search_rows
    ga_opts = {"max_generations": a.max_generations} if a.max_generations else None
    model = gs.fit(data, K=a.K, transform=a.transform, reading=a.reading, rng=a.seed,
                   device=a.device, search_rows=rows, ga_options=ga_opts,
                   progress=not a.quiet)
    path = model.save(out)
    err = model_rmse(model, data, per_channel=True)
    tot = float((err ** 2).mean() ** 0.5)
    meas = measured_bytes(data.width, data.height, data.kernel)
    print(f"wrote {path}")
    print(f"  transformation {model.transform.id}"
          f"{' (' + model.transform.reading + ')' if model.transform.reading else ''}, K = "
          f"{model.K}; genes {model.transform.gene_names}:")
    for c, g in zip("RGB", model.genes, strict=True):
        print(f"    {c}: " + ", ".join(f"{x:.4g}" for x in g))
    print(f"  RMSE {tot:.4g} (R {err[0]:.4g}, G {err[1]:.4g}, B {err[2]:.4g})")
    print(f"  storage {format_size(model.storage_bytes())} vs measured {format_size(meas)}: "
          f"CR 1/{meas / model.storage_bytes():.0f}")
    print(f"  time {model.fit_seconds:.1f} s (search {model.search_seconds:.1f} s)")
    return 0


def _info(a: argparse.Namespace) -> int:
    import json

    import gensss as gs
    from gensss.storage import format_size, measured_bytes

    p = Path(a.file)
    if p.suffix == ".npz" or (not p.exists() and p.with_name(p.name + ".npz").exists()):
        m = gs.load_model(p)
        print(f"{p}: {m.kind} model of {m.name or 'unnamed data'}, {m.width}x{m.height} "
              f"texels, kernel {m.kernel}")
        print(f"  storage {format_size(m.storage_bytes())}; CR 1/"
              f"{measured_bytes(m.width, m.height, m.kernel) / m.storage_bytes():.0f}")
        print(f"  fit time {m.fit_seconds:.2f} s")
        if hasattr(m, "K"):
            print(f"  K = {m.K}, transformation {m.transform.id}, genes "
                  f"{m.genes.round(4).tolist()}")
        return 0
    d = gs.load_data(p)
    alb = d.albedo().reshape(3, -1)
    print(f"{p}: data {d.name!r}, {d.width}x{d.height} texels, kernel {d.kernel}, pitch "
          f"{d.pitch_mm} mm, {d.dtype}")
    print(f"  measured size as the paper counts it: "
          f"{format_size(measured_bytes(d.width, d.height, d.kernel))}")
    print("  albedo mean R/G/B: " + " / ".join(f"{x:.3f}" for x in alb.mean(1)))
    if d.meta:
        print("  meta: " + json.dumps(d.meta)[:400])
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m gensss", description=__doc__)
    sub = ap.add_subparsers(dest="cmd", required=True)
    f = sub.add_parser("fit", help="fit GenSSS to a data set (.npy + .json sidecar)")
    f.add_argument("data")
    f.add_argument("-o", "--output", required=True, help="model file (.npz)")
    f.add_argument("--K", type=int, default=5, help="rank-1 rounds per channel (default 5)")
    f.add_argument("--transform", type=int, default=14, help="transformation ID 1..15")
    f.add_argument("--reading", choices=["power", "log"], default=None,
                   help="reading of transformation 14")
    f.add_argument("--seed", type=int, default=0)
    f.add_argument("--search-rows", type=int, default=1024,
                   help="rows sampled for the GA search (0: all)")
    f.add_argument("--max-generations", type=int, default=0)
    f.add_argument("--device", default=None, help="torch device, e.g. cuda")
    f.add_argument("-q", "--quiet", action="store_true", help="no progress bars")
    f.set_defaults(func=_fit)
    i = sub.add_parser("info", help="describe a data set or a model file")
    i.add_argument("file")
    i.set_defaults(func=_info)
    from .render.command import add_parser as _add_render  # the render sub-command

    _add_render(sub)
    a = ap.parse_args(argv)
    try:
        return a.func(a)
    except (FileNotFoundError, ValueError, TypeError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
