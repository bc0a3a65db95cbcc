"""Rendering benchmarks. Sub-commands:

    .venv/bin/python bench/render.py frame     # one 512 x 512 frame, split into its stages

(``frame`` lives in ``bench/render_frame.py``; see its docstring.)
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import render_frame  # noqa: E402


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="bench/render.py", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    render_frame.add_parser(sub)
    a = ap.parse_args(argv)
    a.func(a)


if __name__ == "__main__":
    main()
