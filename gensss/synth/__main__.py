"""``python -m gensss.synth build [NAME|PATH.toml|all] --scale smoke|standard|paper
[--cache DIR] [--materials DIR]``, ``python -m gensss.synth list [--materials DIR]``.

Errors are one line naming the input, the problem and what to do (``--debug`` shows the
traceback); SIGINT and SIGTERM end a build cleanly with status 130 or 143: the material
being built is not written (its previous build, if any, stays loadable) and the line says
so; materials built before it are kept.
"""

from __future__ import annotations

import sys
import time

from .. import scale as _scale
from ..cli import Parser, debug_parent, parse, run
from .recipes import build, list_materials


def main(argv: list[str] | None = None) -> int:
    ap = Parser(prog="python -m gensss.synth", parents=[debug_parent(True)],
                description="Build the synthetic materials into the cache.")
    sub = ap.add_subparsers(dest="cmd", required=True)
    dbg = debug_parent()
    b = sub.add_parser("build", parents=[dbg],
                       help="build one material or all (skips what is up to date)")
    b.add_argument("name", nargs="?", default="all",
                   help="a recipe's name (in --materials), a path to a .toml recipe of one's "
                        "own, or 'all' (every recipe in --materials)")
    b.add_argument("--materials", metavar="DIR", default=None,
                   help="folder of the recipes (default data-synth/materials)")
    b.add_argument("--scale", choices=_scale.SCALES, default=None,
                   help="default: $GENSSS_SCALE or standard")
    b.add_argument("--cache", default=None, help="cache root (default data-synth/cache)")
    b.add_argument("--force", action="store_true", help="rebuild even if up to date")
    b.add_argument("--no-progress", action="store_true")
    ls = sub.add_parser("list", parents=[dbg], help="list the recipes")
    ls.add_argument("--materials", metavar="DIR", default=None,
                    help="folder of the recipes (default data-synth/materials)")
    a = parse(ap, argv)
    if isinstance(a, int):
        return a
    state = {"pending": None}

    def body() -> int:
        if a.cmd == "list":
            print("\n".join(list_materials(a.materials)))
            return 0
        s = _scale.current(a.scale)
        names = list_materials(a.materials) if a.name == "all" else [a.name]
        for n in names:
            t = time.perf_counter()
            state["pending"] = f"{n} [{s}]"
            p = build(n, s, a.cache, force=a.force, progress=not a.no_progress,
                      materials_dir=a.materials)
            state["pending"] = None
            print(f"{n} [{s}] -> {p} ({time.perf_counter() - t:.1f} s)")
        return 0

    return run(body, debug=a.debug, pending=lambda: state["pending"])


if __name__ == "__main__":
    sys.exit(main())
