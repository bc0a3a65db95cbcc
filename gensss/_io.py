"""File helpers shared by data, models and the synthetic lab: atomic writes, checks, hashes,
temporary files, signals.

Temporary files
---------------
Every writer in the package writes into a temporary file in the destination's directory,
named ``<destination name>.<pid>.<random>.part`` (:func:`temp_file`), and renames it into
place only when it is complete. A writer that is interrupted by an exception (including
:class:`Interrupted`, raised by SIGTERM/SIGINT under :func:`handle_signals`) removes its
temporary file. One that is killed outright (SIGKILL, a power cut) cannot, so every writer
first sweeps its directory (:func:`sweep_stale_parts`): a ``.part`` file that is older than
the running process and whose writer process is gone is removed. A ``.part`` file never
loads as a data set or a model (:func:`refuse_part`).
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import os
import re
import shutil
import signal
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

__all__ = ["NotCached", "lookup_only", "looking_up", "atomic_write", "check_output_dir",
           "check_output_file", "sha256_file", "publish_mode", "temp_file", "sweep_stale_parts",
           "refuse_part", "Interrupted", "computing_once",
           "handle_signals", "fsync_dir", "fault_point"]

#: When this process started (seconds since the epoch), as far as the package can tell: the
#: start time from /proc where there is one, else when this module was imported.
PROCESS_START = time.time()
try:  # Linux: field 22 of /proc/self/stat is the start in clock ticks after boot
    with open("/proc/stat") as _f:
        _btime = next(int(x.split()[1]) for x in _f if x.startswith("btime"))
    with open("/proc/self/stat") as _f:
        _ticks = int(_f.read().rsplit(")", 1)[1].split()[19])
    PROCESS_START = min(PROCESS_START, _btime + _ticks / os.sysconf("SC_CLK_TCK"))
except (OSError, ValueError, IndexError, StopIteration):
    pass

_PART = re.compile(r"^(?P<target>.+)\.(?P<pid>\d+)\.[A-Za-z0-9_]+\.part$")


class NotCached(LookupError):
    """Raised inside :func:`lookup_only` where a stored result or a material's data is
    missing (or stale) and would otherwise be computed."""


_LOOKUP_ONLY = [0]


@contextlib.contextmanager
def lookup_only() -> Iterator[None]:
    """Within this block the result cache (:func:`gensss.experiments.cache.cached`) returns
    stored results and raises :class:`NotCached` instead of computing a missing one, and a
    material build (:func:`gensss.synth.build`) does the same: what the claims ledger uses
    to show another scale's verdicts only where they were computed, without computing."""
    _LOOKUP_ONLY[0] += 1
    try:
        yield
    finally:
        _LOOKUP_ONLY[0] -= 1


def looking_up() -> bool:
    """True inside :func:`lookup_only`."""
    return _LOOKUP_ONLY[0] > 0


def fault_point(step: str) -> None:
    """Called by the writers after each step of a write (``step`` names it). It does
    nothing; the fault-injection tests replace it with a function that kills the process,
    to check that a kill at any step leaves the old file or the new one, never a mix."""


def publish_mode(path: str | os.PathLike) -> None:
    """Give a temporary file (mkstemp makes it 0600) the mode a plain open() would: 0666 less
    the umask, so the renamed result is as readable as any other file the user writes."""
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(path, 0o666 & ~umask)


def check_output_dir(path: str | os.PathLike) -> Path:
    """Raise a clear error if the directory that should hold ``path`` does not exist, or if
    ``path`` itself is an existing directory."""
    p = Path(path)
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        what = "is not a directory" if parent.exists() else "does not exist"
        raise FileNotFoundError(f"output directory {parent} {what} (for {p}); create "
                                "it first or choose another output")
    if p.is_dir():
        raise IsADirectoryError(f"output {p} is an existing directory; name a file inside it "
                                "instead")
    return p


def check_output_file(path: str | os.PathLike, nbytes: int = 0) -> Path:
    """Check, before any work is done, that ``path`` can be written with ``nbytes`` bytes.

    Writes and removes a probe file of ``nbytes`` bytes in the destination directory, so a
    read-only, full or missing location is reported before a long computation rather than
    after it. Raises ``OSError`` subclasses whose message names the location and what to do.
    """
    p = check_output_dir(path)
    parent = p.parent if str(p.parent) else Path(".")
    free = shutil.disk_usage(parent).free
    if nbytes > free:
        raise OSError(errno.ENOSPC, f"output location {parent} has {free} bytes free but {p} "
                      f"needs about {nbytes}; free some space or choose another output")
    try:
        with temp_file(p) as tmp, open(tmp, "wb") as f:
            left = int(nbytes)
            while left > 0:
                n = min(left, 1 << 20)
                f.write(b"\0" * n)
                left -= n
            f.flush()
            os.fsync(f.fileno())
    except PermissionError:
        raise PermissionError(errno.EACCES, f"output location {parent} is not writable (for "
                              f"{p}); choose another output or fix its permissions") from None
    except OSError as e:
        if e.errno in (errno.ENOSPC, errno.EDQUOT):
            raise OSError(e.errno, f"output location {parent} is full (for {p}); free some "
                          "space or choose another output") from None
        if e.errno == errno.EROFS:
            raise OSError(e.errno, f"output location {parent} is on a read-only file system "
                          f"(for {p}); choose another output") from None
        raise
    return p


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # a process of another user holds that id
    return True


def sweep_stale_parts(directory: str | os.PathLike) -> list[Path]:
    """Remove the ``.part`` files of writers that were killed, in ``directory``.

    A ``.part`` file (named by :func:`temp_file`) is stale when it was last modified before
    this process started and the process whose id its name carries is gone; only those are
    removed, so a concurrent writer's file is left alone. Returns the removed paths.
    """
    out = []
    d = Path(directory)
    try:
        entries = list(os.scandir(d))
    except OSError:
        return out
    for e in entries:
        m = _PART.match(e.name)
        if not m or not e.is_file(follow_symlinks=False):
            continue
        try:
            if e.stat().st_mtime >= PROCESS_START or _pid_alive(int(m["pid"])):
                continue
            os.unlink(e.path)
            out.append(Path(e.path))
        except OSError:
            continue
    return out


@contextlib.contextmanager
def temp_file(path: str | os.PathLike) -> Iterator[str]:
    """A new empty temporary file beside ``path`` (``<name>.<pid>.<random>.part``), removed
    when the block raises (any exception, KeyboardInterrupt and :class:`Interrupted`
    included) or when it exits without having renamed it."""
    p = Path(path)
    parent = p.parent if str(p.parent) else Path(".")
    sweep_stale_parts(parent)
    fd, tmp = tempfile.mkstemp(prefix=f"{p.name}.{os.getpid()}.", suffix=".part", dir=parent)
    os.close(fd)
    try:
        yield tmp
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)


def fsync_dir(directory: str | os.PathLike) -> None:
    """Make the renames in ``directory`` durable (no-op where directories cannot be opened)."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def atomic_write(path: str | os.PathLike, payload: bytes) -> Path:
    """Write bytes to ``path`` through a temporary file in the same directory and a rename,
    so a reader never sees a half-written file."""
    p = check_output_dir(path)
    with temp_file(p) as tmp:
        with open(tmp, "wb") as f:
            f.write(payload)
            f.flush()
            os.fsync(f.fileno())
        publish_mode(tmp)
        fault_point(f"{p.name}: temporary written")
        os.replace(tmp, p)
    fsync_dir(p.parent if str(p.parent) else ".")
    fault_point(f"{p.name}: renamed")
    return p


@contextlib.contextmanager
def computing_once(path: str | os.PathLike) -> Iterator[None]:
    """Hold an exclusive lock for computing ``path``, so processes that need the same result
    at once (the book's chapters run in parallel kernels) compute it once: the others wait
    here, then find the file written. Callers check for ``path`` again inside the block.

    The lock is ``<path>.lock`` (``flock``; released when the process ends, however it
    ends), removed after the block. A waiter may then hold the removed file's lock while a
    newcomer locks a fresh one; both find ``path`` written, or at worst compute it twice,
    each writing atomically. Where ``flock`` is missing (not POSIX) or the lock cannot be
    created (a read-only folder) the block runs unlocked.
    """
    try:
        import fcntl
    except ImportError:  # pragma: no cover - Windows
        yield
        return
    lock = Path(f"{path}.lock")
    try:
        f = open(lock, "a")
    except OSError:  # a read-only cache: unlocked, and the write itself says what is wrong
        yield
        return
    with f:
        fcntl.flock(f.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(lock)
            fcntl.flock(f.fileno(), fcntl.LOCK_UN)


def refuse_part(path: str | os.PathLike) -> None:
    """Raise if ``path`` is a writer's temporary file: it is incomplete or about to be
    renamed, never a finished data set or model."""
    if str(path).endswith(".part"):
        raise ValueError(f"{path}: a temporary '.part' file of an interrupted or running "
                         "write, not a finished file; load the file without '.part' (rerun "
                         "the command that writes it if there is none)")


#: SHA-256 of files this process has hashed, by (path, inode, size, mtime, ctime).
_DIGESTS: dict[tuple, str] = {}


def sha256_file(path: str | os.PathLike, chunk: int = 1 << 24) -> str:
    """The file's SHA-256, hashed once per process while the file is unchanged: a chapter
    that loads the same material forty times reads it once. Any write changes the file's
    ctime (which no program can set back) or, for an atomic rename, its inode, so a changed
    file is hashed again. File times tick coarsely (a few ms), so only a file unchanged for
    over a second is remembered: one written just now is hashed at every call."""
    st = os.stat(path)
    key = (os.path.realpath(path), st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns)
    if key in _DIGESTS:
        return _DIGESTS[key]
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while True:
            b = f.read(chunk)
            if not b:
                break
            h.update(b)
    if time.time_ns() - max(st.st_mtime_ns, st.st_ctime_ns) > 1_000_000_000:
        _DIGESTS[key] = h.hexdigest()
    return h.hexdigest()


class Interrupted(KeyboardInterrupt):
    """Raised in the main thread by SIGTERM or SIGINT under :func:`handle_signals`.

    A subclass of KeyboardInterrupt, so every ``except Exception`` lets it through and every
    writer's clean-up (``except BaseException`` / ``finally``) runs. ``exit_code`` is
    128 + the signal number (130 for SIGINT, 143 for SIGTERM), what a shell reports.
    """

    def __init__(self, signum: int):
        self.signum = signum
        self.exit_code = 128 + signum
        super().__init__(signal.Signals(signum).name)


@contextlib.contextmanager
def handle_signals() -> Iterator[None]:
    """Turn SIGTERM and SIGINT into :class:`Interrupted` inside the block (main thread only;
    elsewhere the block runs unchanged); the previous handlers come back after it."""
    def raise_(signum, frame):
        raise Interrupted(signum)

    old = {}
    try:
        for s in (signal.SIGTERM, signal.SIGINT):
            old[s] = signal.signal(s, raise_)
    except ValueError:  # not the main thread
        pass
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)
