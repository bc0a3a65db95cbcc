"""Command line: ``python -m gensss fit DATA -o MODEL`` and ``python -m gensss info FILE``.

Every error is one line on stderr that names the input, the problem and what to do, with a
non-zero exit status and no traceback (``--debug`` shows it): 2 for a bad input or
location, 1 for an unexpected failure, 128 + the signal for SIGINT (130) and SIGTERM (143),
which end the command cleanly (partial files removed, a line saying what was not written).
The output location is checked before the work starts, the device before anything runs.
A closed pipe (``info ... | head``) ends the command quietly with status 141, as ``git``
and the coreutils do.
"""

from __future__ import annotations

import argparse
import errno
import math
import os
import sys
from collections.abc import Callable
from pathlib import Path

__all__ = ["main", "run"]


def _describe(e: BaseException) -> str:
    """One line for an exception: its own sentence, or for a bare OSError the file, the
    system's reason and a hint."""
    if isinstance(e, OSError) and e.filename is not None:
        hint = {errno.EACCES: "check its permissions or choose another location",
                errno.EROFS: "the file system is read-only; choose another location",
                errno.ENOSPC: "the disk is full; free some space or choose another location",
                errno.ENOENT: "check the path",
                errno.EISDIR: "name a file, not a directory",
                errno.ENOTDIR: "a part of the path is a file, not a directory"}.get(
                    e.errno, "check the path")
        msg = f"{e.filename}: {e.strerror or e}; {hint}"
    elif isinstance(e, OSError) and e.strerror:
        msg = e.strerror
    else:
        msg = str(e) or type(e).__name__
    return " ".join(msg.split())


def run(func: Callable[[], int], *, debug: bool = False,
        pending: Callable[[], str | None] = lambda: None) -> int:
    """Run a command's body under the package's CLI conventions; returns the exit status.

    ``pending()`` says what the command was writing when it was interrupted (or None); it
    goes into the one line printed for SIGINT/SIGTERM.
    """
    from ._io import Interrupted, handle_signals

    try:
        with handle_signals():
            return func()
    except BrokenPipeError:
        # the reader went away (``| head``): nothing more to say to it; silence the final
        # flush of stdout too
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
        except (OSError, ValueError):
            pass
        return 128 + 13
    except KeyboardInterrupt as e:
        code = e.exit_code if isinstance(e, Interrupted) else 130
        name = "SIGTERM" if code == 143 else "SIGINT"
        what = pending()
        tail = f": {what} was not written" if what else ""
        print(f"interrupted by {name}{tail}", file=sys.stderr)
        if debug:
            raise
        return code
    except (OSError, ValueError, TypeError, LookupError) as e:
        if debug:
            raise
        print(f"error: {_describe(e)}", file=sys.stderr)
        return 2
    except Exception as e:
        if debug:
            raise
        print(f"error: unexpected {type(e).__name__}: {_describe(e)}; rerun with --debug for "
              "the traceback and report it", file=sys.stderr)
        return 1


def _model_path(out: str) -> Path:
    """The model file ``-o`` names: ``.npz`` added to a bare stem. A directory, or a data
    set's ``.npy``/``.json``, is refused (``-o data.npy`` wrote ``data.npy.npz``)."""
    p = Path(out)
    if not p.name or out.endswith(os.sep):
        raise IsADirectoryError(f"-o {out}: a directory; name the model file, e.g. "
                                f"-o {Path(out) / 'model.npz'}")
    if p.suffix in (".npy", ".json"):
        raise ValueError(f"-o {out}: {p.suffix} names a data set's file; a model is written "
                         f"as a .npz (e.g. -o {p.with_suffix('.npz')})")
    return p if p.suffix == ".npz" else p.with_name(p.name + ".npz")


def input_kind(spec: str | os.PathLike) -> tuple[str, Path] | None:
    """What a command's input names: ``("model", path)`` for a ``.npz`` (or a stem with one),
    ``("data", path)`` for a ``.npy``/``.json`` (or a stem with them), None for nothing on
    disk. A stem that has both a model and a data set is refused: ``info my-jade`` changed
    meaning once ``fit my-jade -o my-jade`` had written my-jade.npz beside the data."""
    p = Path(spec)
    if p.is_dir():
        raise IsADirectoryError(f"input {p} is a directory; name a data set (.npy/.json) or "
                                "a model (.npz)")
    if p.suffix == ".npz":
        return "model", p
    if p.suffix in (".npy", ".json"):
        return "data", p
    model, data = p.with_name(p.name + ".npz"), p.with_name(p.name + ".npy")
    if model.exists() and data.exists():
        raise ValueError(f"{p}: both a model ({model.name}) and a data set ({data.name}) have "
                         "this name; give the one you mean with its extension")
    if model.exists():
        return "model", model
    if data.exists() or p.with_name(p.name + ".json").exists():
        return "data", p
    return ("data", p) if p.exists() else None


def _rmse_text(model, data) -> tuple[str, float]:
    """"RMSE t (R r, G g, B b)" of a model against its data, as fit and info print it, and
    t (the RMSE over every entry: the channels have as many each)."""
    from gensss.metrics import model_rmse

    err = model_rmse(model, data, per_channel=True)
    tot = float((err ** 2).mean() ** 0.5)
    return f"RMSE {tot:.4g} (R {err[0]:.4g}, G {err[1]:.4g}, B {err[2]:.4g})", tot


def _fit(a: argparse.Namespace) -> int:
    # checks first, cheapest first: nothing is loaded or computed before they pass
    from ._io import check_output_file
    from .fit import check_device
    from .transforms import get

    check_device(a.device)
    get(a.transform, reading=a.reading)
    out = _model_path(a.output)
    check_output_file(out)
    src = Path(a.data)
    if src.is_dir():
        raise IsADirectoryError(f"input {src} is a directory; name a data set's .npy (or its "
                                ".json sidecar)")

    import gensss as gs
    from gensss.storage import format_cr, format_size, measured_bytes

    data = gs.load_data(a.data)
    if not 1 <= a.K <= min(data.n_texels, data.n_offsets):
        raise ValueError(f"--K {a.K}: K must be in 1..{min(data.n_texels, data.n_offsets)} "
                         f"for {a.data} (N = {data.n_texels}, D = {data.n_offsets})")
    # the model's arrays plus room for the header: a full or read-only disk fails here
    check_output_file(out, 3 * a.K * (data.n_texels + data.n_offsets) * data.dtype.itemsize
                      + (1 << 16))
    print(f"{a.data}: {data.width}x{data.height} texels, kernel {data.kernel}, {data.dtype}, "
          f"{format_size(data.nbytes)} in memory")
    rows = None if a.search_rows == 0 else a.search_rows
    ga_opts = {"max_generations": a.max_generations} if a.max_generations else None
    a.pending = str(out)
    model = gs.fit(data, K=a.K, transform=a.transform, reading=a.reading, rng=a.seed,
                   device=a.device, search_rows=rows, ga_options=ga_opts,
                   progress=not a.quiet)
    path = model.save(out)
    a.pending = None
    meas = measured_bytes(data.width, data.height, data.kernel)
    print(f"wrote {path}")
    print(f"  transformation {model.transform.id}"
          f"{' (' + model.transform.reading + ')' if model.transform.reading else ''}, K = "
          f"{model.K}; genes {model.transform.gene_names}:")
    for c, g in zip("RGB", model.genes, strict=True):
        print(f"    {c}: " + ", ".join(f"{x:.4g}" for x in g))
    print(f"  {_rmse_text(model, data)[0]}")
    print(f"  storage {format_size(model.storage_bytes())} vs measured {format_size(meas)}: "
          f"CR {format_cr(model.storage_bytes(), meas)}")
    print(f"  time {model.search_summary()}")
    return 0


def _info(a: argparse.Namespace) -> int:
    import json

    import numpy as np

    import gensss as gs
    from gensss.storage import format_cr, format_size, measured_bytes

    kind, p = input_kind(a.file) or ("data", Path(a.file))  # (load_data names what is missing)
    if a.data is not None and kind != "model":
        raise ValueError(f"--data {a.data}: compares a model with data, but {a.file} is a data "
                         "set; give a model file (.npz)")
    if kind == "model":
        m = gs.load_model(p)
        pitch = "" if m.pitch_mm is None else f", pitch {m.pitch_mm:g} mm"
        print(f"{p}: {m.kind} model of {m.name or 'unnamed data'}, {m.width}x{m.height} "
              f"texels, kernel {m.kernel}{pitch}")
        print(f"  storage {format_size(m.storage_bytes())}; CR "
              f"{format_cr(m.storage_bytes(), measured_bytes(m.width, m.height, m.kernel))}")
        timing = m.search_summary() if hasattr(m, "search_summary") else f"{m.fit_seconds:.2f} s"
        print(f"  fit time {timing}")
        if hasattr(m, "K"):
            print(f"  K = {m.K}, transformation {m.transform.id}, genes "
                  f"{m.genes.round(4).tolist()}")
        if a.data is not None:
            d = gs.load_data(a.data)
            text, tot = _rmse_text(m, d)
            top = float(np.abs(np.asarray(d.values)).max())
            print(f"  against {a.data}: {text}, {tot / top if top else 0:.3%} of the data's "
                  "largest value")
        return 0
    d = gs.load_data(p)
    alb = d.albedo().reshape(3, -1)
    print(f"{p}: data {d.name!r}, {d.width}x{d.height} texels, kernel {d.kernel}, pitch "
          f"{d.pitch_mm} mm, {d.dtype}")
    print(f"  measured size as the paper counts it: "
          f"{format_size(measured_bytes(d.width, d.height, d.kernel))}")
    print("  albedo mean R/G/B: " + " / ".join(f"{x:.3f}" for x in alb.mean(1)))
    if alb.max() > 1:  # the fit does not mind; the renders and the homogeneous model do
        print(f"  note: the albedo reaches {alb.max():.4g}; values are the fraction of the "
              "incident power leaving through each exit texel, so a row sums to at most 1: "
              "data in percent, counts or per mm² render too bright (convert them first)")
    if d.meta:
        print("  meta: " + json.dumps(d.meta)[:400])
    return 0


def _int_at_least(lo: int, note: str = "") -> Callable[[str], int]:
    def parse(s: str) -> int:
        try:
            v = int(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{s!r} is not an integer") from None
        if v < lo:
            raise argparse.ArgumentTypeError(f"must be >= {lo}{note}, got {v}")
        return v
    return parse


def _positive_float(s: str) -> float:
    try:
        v = float(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{s!r} is not a number") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"must be a positive finite number, got {s}")
    return v


class Parser(argparse.ArgumentParser):
    """argparse with the package's one-line errors (usage stays behind ``--help``)."""

    def error(self, message: str):
        self.exit(2, f"error: {self.prog}: {message}; see '{self.prog} --help'\n")


def parse(ap: argparse.ArgumentParser, argv: list[str] | None) -> argparse.Namespace | int:
    """Parsed arguments, or the exit status of ``--help`` / a usage error."""
    try:
        return ap.parse_args(argv)
    except SystemExit as e:
        return e.code if isinstance(e.code, int) else 2


def debug_parent(top: bool = False) -> argparse.ArgumentParser:
    """The ``--debug`` option, before or after the subcommand (shared with ``gensss.synth``;
    ``top`` for the main parser, which holds the default)."""
    p = argparse.ArgumentParser(add_help=False)
    p.add_argument("--debug", action="store_true",
                   default=False if top else argparse.SUPPRESS,
                   help="show the traceback of an error instead of one line")
    return p


def main(argv: list[str] | None = None) -> int:
    dbg = debug_parent()
    ap = Parser(prog="python -m gensss", parents=[debug_parent(top=True)],
                description="Fit GenSSS to a data set (fit), describe a data set or model "
                            "file (info), render a model in a scene (render).")
    sub = ap.add_subparsers(dest="cmd", required=True)
    f = sub.add_parser("fit", parents=[dbg],
                       help="fit GenSSS to a data set (.npy + .json sidecar)")
    f.add_argument("data", help="the data set: its .npy, its .json sidecar or their common "
                                "stem (written by ScatteringData.save)")
    f.add_argument("-o", "--output", required=True, help="model file (.npz)")
    f.add_argument("--K", type=_int_at_least(1), default=5,
                   help="rank-1 rounds per channel (default 5)")
    f.add_argument("--transform", type=int, default=14, help="transformation ID 1..15")
    f.add_argument("--reading", choices=["power", "log"], default=None,
                   help="reading of transformation 14")
    f.add_argument("--seed", type=int, default=0,
                   help="seed of the GA and the sampled rows (default 0; same seed, same model)")
    f.add_argument("--search-rows", type=_int_at_least(0, " (0: all rows)"), default=1024,
                   help="rows sampled for the GA search (0: all)")
    f.add_argument("--max-generations", type=_int_at_least(0, " (0: the default, 100 per gene)"),
                   default=0, help="GA generations at most (default 0: 100 per gene)")
    f.add_argument("--device", default=None, help="torch device, e.g. cuda")
    f.add_argument("-q", "--quiet", action="store_true", help="no progress bars")
    f.set_defaults(func=_fit)
    i = sub.add_parser("info", parents=[dbg], help="describe a data set or a model file")
    i.add_argument("file", help="a data set (.npy/.json) or a model file (.npz)")
    i.add_argument("--data", default=None, metavar="DATA",
                   help="with a model: its RMSE against this data set")
    i.set_defaults(func=_info)
    from .render.command import add_parser as _add_render  # the render sub-command

    _add_render(sub, parents=[dbg])
    a = parse(ap, argv)
    if isinstance(a, int):
        return a
    a.pending = None
    return run(lambda: a.func(a), debug=a.debug, pending=lambda: a.pending)


if __name__ == "__main__":
    sys.exit(main())
