"""Safe output folders for ``run`` and ``batch``: checked before any work, locked, cleaned, interruptible.

What a command that writes into ``OUT`` promises (issue 10, docs/REPORTS.md):

- **checked first**: :func:`check_output_dir` runs before the log is read.  ``OUT``
  that is an existing file, a folder (or the nearest existing parent of a folder
  still to be made) in which a probe file cannot be created, or a file system with
  less than :data:`MIN_FREE_BYTES` free is an :class:`OutputError` (exit 2, one line
  naming the folder) instead of a traceback after the whole computation.  The
  check creates and removes a real probe file, so it also holds for root (for
  whom ``os.access`` says yes to a read-only folder) and for read-only mounts.
- **locked**: :class:`OutputLock` holds ``OUT/.lock`` (``fcntl.flock``; the kernel
  releases it when the process dies, even on ``kill -9``) and writes the holder
  (pid, host, command, start time) into it; a second ``run`` or ``batch`` into the
  same ``OUT`` stops with :class:`OutputLockedError` (exit 2) naming that holder.
  ``run`` removes the file when it is done (``batch`` keeps its ``OUT/.lock``).
- **no stale outputs**: :func:`install_outputs` moves the files of this run from its
  temporary folder into ``OUT`` (each rename atomic, the summary last) and removes
  every known output name this run did not write (``report.html`` after a rerun
  with ``--no-report``), removing the old summary *first*, so at no instant does a
  complete-looking summary stand beside files of another run.
- **interruptible**: :func:`interruptible` turns SIGINT / SIGTERM into
  :class:`Interrupted` (exit 130 / 143); the commands' ``finally`` blocks remove
  their temporary folders, so an interrupted command leaves no partial file.
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import sys
import time
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO

from pipeline.errors import BadInputError

#: Name of the lock file inside OUT (shared by run and batch, so the two exclude each other).
LOCK_NAME = ".lock"
#: Less free space than this on OUT's file system is refused before any work [bytes].
MIN_FREE_BYTES = 16 << 20
#: Exit codes of an interrupted command (128 + signal number, the shell's convention).
EXIT_SIGINT = 130
EXIT_SIGTERM = 143


class OutputError(BadInputError):
    """OUT cannot be written (a file, not writable, no space); exit 2."""


class OutputLockedError(OutputError):
    """Another process holds OUT's lock; exit 2, naming the holder."""


class Interrupted(BaseException):
    """SIGINT or SIGTERM arrived; ``exit_code`` 130 or 143.  A BaseException, as KeyboardInterrupt,
    so that ``except Exception`` isolation (the batch's per-log guard) does not swallow it."""

    def __init__(self, signum: int) -> None:
        self.signum = signum
        self.exit_code = 128 + int(signum)
        super().__init__(signal.Signals(signum).name)


def _existing_ancestor(path: Path) -> Path:
    p = path
    while not p.exists():
        if p.parent == p:
            break
        p = p.parent
    return p


def check_output_dir(outdir: str | os.PathLike, *, what: str = "output folder",
                     min_free: int = MIN_FREE_BYTES) -> Path:
    """Refuse an unusable ``outdir`` before any work (module docstring); returns it as a Path.

    Raises:
        OutputError: naming ``outdir`` and why (is a file, parent is a file, not writable, no space).
    """
    out = Path(outdir)
    if out.exists() and not out.is_dir():
        raise OutputError(f"{what} {out}: is an existing file, not a folder; choose another -o")
    base = _existing_ancestor(out.absolute())
    if not base.is_dir():
        raise OutputError(f"{what} {out}: {base} is a file, so the folder cannot be created")
    probe = base / f".pipeline-probe-{os.getpid()}-{time.monotonic_ns()}"
    try:
        fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        os.close(fd)
        probe.unlink()
    except OSError as exc:
        reason = "read-only file system" if getattr(exc, "errno", None) == 30 else (exc.strerror or str(exc))
        raise OutputError(f"{what} {out}: cannot write in {base} ({reason})") from None
    try:
        free = shutil.disk_usage(base).free
    except OSError:
        free = None
    if free is not None and free < min_free:
        raise OutputError(f"{what} {out}: only {free / 2**20:.1f} MiB free on its file system "
                          f"(need at least {min_free / 2**20:.0f} MiB)")
    return out


def _holder_text() -> str:
    command = " ".join(os.path.basename(a) if i == 0 else a for i, a in enumerate(sys.argv)) or "python"
    return (f"pid {os.getpid()} on {socket.gethostname()} since "
            f"{time.strftime('%Y-%m-%dT%H:%M:%S%z')} ({command[:200]})")


class OutputLock:
    """``OUT/.lock`` held with ``flock`` for the life of the object (use as a context manager)."""

    def __init__(self, outdir: str | os.PathLike, name: str = LOCK_NAME, *, remove: bool = True) -> None:
        self.path = Path(outdir) / name
        self.remove = remove
        self._stream: IO[str] | None = None

    def acquire(self) -> OutputLock:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        stream = open(self.path, "a+")
        try:
            import fcntl
        except ImportError:  # not POSIX: no lock, but still the holder note
            fcntl = None
        if fcntl is not None:
            try:
                fcntl.flock(stream.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                stream.seek(0)
                holder = stream.read().strip() or "another process"
                stream.close()
                raise OutputLockedError(f"{self.path.parent}: another run or batch is writing into this folder: "
                                        f"{holder} (lock {self.path}); wait for it or choose another -o") from None
        stream.seek(0)
        stream.truncate()
        stream.write(_holder_text() + "\n")
        stream.flush()
        self._stream = stream
        return self

    def release(self) -> None:
        if self._stream is not None:
            try:
                if self.remove:  # unlinked while still held: the next holder makes a fresh file
                    self.path.unlink(missing_ok=True)
                else:
                    self._stream.seek(0)
                    self._stream.truncate()
            except OSError:
                pass
            self._stream.close()  # closing drops the flock
            self._stream = None

    def __enter__(self) -> OutputLock:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()


def install_outputs(tmp: str | os.PathLike, outdir: str | os.PathLike, names: Iterable[str],
                    known: Iterable[str], summary_name: str = "summary.json") -> dict[str, Path]:
    """Move ``names`` from ``tmp`` into ``outdir`` (summary last) and remove stale ``known`` outputs.

    The old summary goes first, then every known output this run does not write,
    then the new files (each ``os.replace`` atomic), the new summary last.
    Returns ``{name: path}`` of the installed files.
    """
    tmp, out = Path(tmp), Path(outdir)
    names = list(names)
    (out / summary_name).unlink(missing_ok=True)
    for name in known:
        if name not in names:
            (out / name).unlink(missing_ok=True)
    ordered = [n for n in names if n != summary_name] + [n for n in names if n == summary_name]
    paths: dict[str, Path] = {}
    for name in ordered:
        os.replace(tmp / name, out / name)
        paths[name] = out / name
    return paths


def guarded_output(parameter: str = "outdir"):
    """Decorator: check the function's ``parameter`` folder (:func:`check_output_dir`) and hold its
    :class:`OutputLock` for the call.  ``inspect.signature`` of the result is the function's own."""
    import functools
    import inspect

    def decorate(func):
        signature = inspect.signature(func)

        @functools.wraps(func)
        def wrapper(*args, **kwargs):
            target = signature.bind(*args, **kwargs).arguments[parameter]
            check_output_dir(target)
            with OutputLock(target):
                return func(*args, **kwargs)

        return wrapper

    return decorate


@contextmanager
def interruptible() -> Iterator[None]:
    """SIGINT and SIGTERM raise :class:`Interrupted` in the main thread while inside the block."""
    def handler(signum: int, frame: object) -> None:
        raise Interrupted(signum)

    old = {}
    try:
        for sig in (signal.SIGINT, signal.SIGTERM):
            old[sig] = signal.signal(sig, handler)
    except ValueError:  # not the main thread: leave the handlers alone
        old = {}
    try:
        yield
    except KeyboardInterrupt:  # a SIGINT before the handler was in place
        raise Interrupted(signal.SIGINT) from None
    finally:
        for sig, previous in old.items():
            signal.signal(sig, previous)


__all__ = ["EXIT_SIGINT", "EXIT_SIGTERM", "Interrupted", "LOCK_NAME", "MIN_FREE_BYTES", "OutputError", "OutputLock",
           "OutputLockedError", "check_output_dir", "guarded_output", "install_outputs", "interruptible"]
