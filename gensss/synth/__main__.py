"""``python -m gensss.synth build [NAME|all] --scale smoke|standard|paper [--cache DIR]``."""

from __future__ import annotations

import argparse
import sys
import time

from .. import scale as _scale
from .recipes import RecipeError, build, list_materials


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m gensss.synth",
                                 description="Build the synthetic materials into the cache.")
    sub = ap.add_subparsers(dest="cmd", required=True)
    b = sub.add_parser("build", help="build one material or all (skips what is up to date)")
    b.add_argument("name", nargs="?", default="all", help="recipe name or 'all'")
    b.add_argument("--scale", choices=_scale.SCALES, default=None,
                   help="default: $GENSSS_SCALE or standard")
    b.add_argument("--cache", default=None, help="cache root (default data-synth/cache)")
    b.add_argument("--force", action="store_true", help="rebuild even if up to date")
    b.add_argument("--no-progress", action="store_true")
    sub.add_parser("list", help="list the recipes")
    a = ap.parse_args(argv)
    if a.cmd == "list":
        print("\n".join(list_materials()))
        return 0
    names = list_materials() if a.name == "all" else [a.name]
    s = _scale.current(a.scale)
    for n in names:
        t = time.perf_counter()
        try:
            p = build(n, s, a.cache, force=a.force, progress=not a.no_progress)
        except RecipeError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        print(f"{n} [{s}] -> {p} ({time.perf_counter() - t:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
