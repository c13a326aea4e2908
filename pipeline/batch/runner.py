"""``python -m pipeline batch``: every log under the inputs through ``run_log``, in parallel, isolated, incremental.

One function does one log: :func:`process_log` (a picklable :class:`LogTask` in, the
``logs[]`` record of the batch summary out; it never raises for a bad log).  Two executors
call it, so a laptop and a cluster run the same code path:

- the local pool (:class:`_LocalPool`, the default): our own small pool of
  ``multiprocessing`` worker processes (``forkserver`` context on Linux with ``pipeline.run``
  preloaded, so a replacement worker starts in well under a second; ``spawn`` elsewhere),
  one duplex pipe per worker and a watchdog in the parent.  ``concurrent.futures`` cannot
  kill a hung task, this pool can: a log that runs longer than ``timeout`` has its worker
  SIGKILLed and replaced, and is recorded as an error.  A worker that dies without a result
  (segfault, kernel OOM killer) is recorded the same way.  ``memory_limit`` is applied with
  ``resource.setrlimit(RLIMIT_AS)`` in each worker after its imports; the resulting
  ``MemoryError`` is recorded and that worker is replaced (its heap may be in a bad state).
- a Dask cluster (``scheduler="tcp://host:8786"``): ``client.submit(_dask_task, task)`` per log;
  with a timeout or memory limit, each dask task runs :func:`process_log` in a one-worker
  local pool of its own (so it can be killed), when the dask worker process may have children
  (non-daemonic worker, or ``processes=False``); otherwise the limits are not enforced and the
  record says so in ``warnings``.

Outputs of one log: ``run_log`` writes into ``OUT/.tmp/<key>-<random>/``; the fingerprint
(:mod:`pipeline.batch.incremental`) is written there last; the finished folder is renamed to
``OUT/runs/<key>`` (an old one is first renamed aside into ``.tmp`` and removed after), so a
killed batch leaves either the old complete folder, no folder, or the new complete folder.
After every log: ``OUT/summary.json`` (atomic), then the index, JUnit and history files of
:mod:`pipeline.batch.index`, :mod:`pipeline.batch.junit`, :mod:`pipeline.batch.history`.
``OUT/.lock`` (``flock``) keeps two batches out of one folder; leftovers in ``OUT/.tmp`` of a
killed batch are removed by the next one.
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
import sys
import time
import traceback
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from pipeline import __version__
from pipeline.batch.discover import discover, log_keys
from pipeline.batch.errors import BatchOptionsError, LogTimeoutError, OutputLockedError, WorkerDiedError
from pipeline.batch.incremental import FINGERPRINT_NAME, fingerprint, reusable_summary, with_used_partner
from pipeline.errors import BadInputError, PipelineError

BATCH_SCHEMA_VERSION = "1.0"
SUMMARY_NAME = "summary.json"
RUNS_DIR = "runs"
TMP_DIR = ".tmp"
LOCK_NAME = ".lock"
PROGRESS_MODES = ("auto", "bar", "lines", "none")
#: Keys that differ between two batches over the same inputs (timings, reuse); excluded when comparing.
VOLATILE_KEYS = ("started", "finished", "seconds", "peak_rss_bytes", "reused", "skipped", "timings")
#: Modules a pool worker imports before its memory limit applies (and the forkserver preloads).
PRELOAD = ("pipeline.batch.runner", "pipeline.run", "pipeline.ingest", "pipeline.condition", "pipeline.observe.offline",
           "pipeline.replay.models", "pipeline.replay.tracking", "pipeline.report", "scipy.signal", "scipy.special",
           "pyarrow.parquet")
#: Consecutive worker deaths before any task starts after which the pool gives up (a broken environment).
_MAX_STARTUP_DEATHS = 3


def _default_workers() -> int:
    return max(1, min(2, os.cpu_count() or 1))


@dataclass
class BatchOptions:
    """Options of :func:`run_batch` (CLI ``python -m pipeline batch``).

    Attributes:
        workers: worker processes of the local pool (default: 2, or the CPU count if smaller).
        scheduler: Dask scheduler address (``tcp://host:8786``); None uses the local pool.
        force: redo every log even when its run folder is complete and unchanged.
        timeout: seconds one log may take (None: no limit).
        memory_limit: address-space limit per worker [bytes] (``RLIMIT_AS``; None: no limit).
            Virtual, not resident: numba and pyarrow reserve address space, so give >= ~3 GB.
        history: folder keeping one batch summary per night (None: no history).
        regression_threshold: relative worsening of a key metric flagged as a regression [1].
        params, config, criteria: passed to every ``run_log`` (rig parameter file, ingest config,
            criteria TOML); their file contents are part of each log's fingerprint.
        report: render each log's ``report.html``.
        progress: ``"auto"`` (bar on a terminal, else lines), ``"bar"``, ``"lines"``, ``"none"``.
    """

    workers: int = field(default_factory=_default_workers)
    scheduler: str | None = None
    force: bool = False
    timeout: float | None = None
    memory_limit: int | None = None
    history: Path | None = None
    regression_threshold: float = 0.10
    params: Path | None = None
    config: Path | None = None
    criteria: Path | None = None
    report: bool = True
    progress: str = "auto"

    def check(self) -> None:
        """Raise :class:`BatchOptionsError` naming the bad option."""
        if not isinstance(self.workers, int) or self.workers < 1:
            raise BatchOptionsError(f"workers must be an integer >= 1, got {self.workers!r}")
        if self.timeout is not None and not self.timeout > 0:
            raise BatchOptionsError(f"timeout must be > 0 s, got {self.timeout!r}")
        if self.memory_limit is not None and not (isinstance(self.memory_limit, int) and self.memory_limit > 0):
            raise BatchOptionsError(f"memory_limit must be a positive number of bytes, got {self.memory_limit!r}")
        if not self.regression_threshold >= 0:
            raise BatchOptionsError(f"regression_threshold must be >= 0, got {self.regression_threshold!r}")
        if self.progress not in PROGRESS_MODES:
            raise BatchOptionsError(f"progress must be one of {PROGRESS_MODES}, got {self.progress!r}")
        for name in ("params", "config", "criteria"):
            value = getattr(self, name)
            if value is not None and not Path(value).is_file():
                raise BatchOptionsError(f"--{name} {value}: no such file")

    def to_json(self) -> dict[str, Any]:
        """The options as recorded in the batch summary (paths as strings; ``progress`` left out)."""
        out = asdict(self)
        out.pop("progress")
        for name in ("history", "params", "config", "criteria"):
            if out[name] is not None:
                out[name] = str(Path(out[name]).resolve())
        return out


@dataclass
class BatchResult:
    """``status`` (0 all passed, 1 a criterion failed, 2 a log could not be processed, 4 unchecked), the batch
    ``summary`` as written, and the output paths (``summary``, ``index``, ``junit``, ``history``)."""

    status: int
    summary: dict[str, Any]
    paths: dict[str, Path]


@dataclass(frozen=True)
class LogTask:
    """One log of a batch (picklable: sent to pool workers and dask workers)."""

    input: str
    root: str
    key: str
    outdir: str
    run_options: dict[str, Any]
    force: bool = False
    memory_limit: int | None = None


# ------------------------------------------------------------------------------------------- one log

def _peak_rss_reset() -> None:
    """Reset the kernel's peak-RSS counter of this process (Linux >= 4.0; else a no-op)."""
    try:
        with open("/proc/self/clear_refs", "w") as stream:
            stream.write("5")
    except OSError:
        pass


def _peak_rss_bytes() -> int | None:
    """Peak resident set size of this process since the last reset [bytes], None off Linux."""
    try:
        with open("/proc/self/status") as stream:
            for line in stream:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        return None
    return None


def _key_metrics(summary: dict[str, Any]) -> dict[str, Any]:
    try:
        from pipeline.report.tables import key_metrics
    except ImportError:  # the report package is optional at this layer
        return {}
    return dict(key_metrics(summary))


def _empty_record(task: LogTask) -> dict[str, Any]:
    return {"input": task.input, "name": Path(task.input).name, "key": task.key, "sha256": None,
            "state": "error", "reused": False, "status": None, "error": None, "rig": None, "experiment": None,
            "mode": None, "kind": None, "completeness": None, "warnings": [], "criteria": [], "unchecked_reasons": [], "metrics": {},
            "report": None, "summary": None, "seconds": None, "peak_rss_bytes": None}


def record_from_summary(record: dict[str, Any], summary: dict[str, Any], run_dir: Path, key: str) -> dict[str, Any]:
    """Fill ``record`` (a ``logs[]`` entry) from a run's ``summary.json`` found in ``run_dir``."""
    status = summary.get("status")
    exp = summary.get("experiment") or {}
    report = (summary.get("outputs") or {}).get("report")
    record.update(
        state={0: "passed", 4: "unchecked"}.get(status, "failed"), status=status, error=None,
        rig=(summary.get("rig") or {}).get("name"), experiment=exp.get("name"), mode=exp.get("mode"),
        kind=exp.get("kind"), completeness=summary.get("completeness"), warnings=list(summary.get("warnings", [])),
        unchecked_reasons=list(summary.get("unchecked_reasons", [])),
        criteria=[{k: c.get(k) for k in ("name", "passed", "value", "threshold", "unit", "reason")}
                  for c in summary.get("criteria", [])],
        metrics=_key_metrics(summary),
        report=f"{RUNS_DIR}/{key}/{report}" if report and (run_dir / report).is_file() else None,
        summary=f"{RUNS_DIR}/{key}/{SUMMARY_NAME}")
    return record


def out_of_memory(exc: BaseException) -> bool:
    """Whether ``exc`` (or its cause) is the address-space limit being hit.

    Under ``RLIMIT_AS`` a failed allocation surfaces as MemoryError (numpy, Python), OSError
    ENOMEM (mmap, thread stacks), ImportError "failed to map segment" (a lazily loaded extension)
    or RuntimeError "can't start new thread", or any exception quoting C++ ``std::bad_alloc``.
    """
    import errno

    seen: set[int] = set()
    e: BaseException | None = exc
    while e is not None and id(e) not in seen:
        seen.add(id(e))
        text = str(e).lower()
        if (isinstance(e, MemoryError) or (isinstance(e, OSError) and e.errno == errno.ENOMEM)
                or (isinstance(e, ImportError) and ("failed to map segment" in text or "cannot allocate" in text))
                or (isinstance(e, RuntimeError) and "can't start new thread" in text)
                or "bad_alloc" in text):  # C++ extensions (CoolProp) re-raise std::bad_alloc as text
            return True
        e = e.__cause__ or e.__context__
    return False


def error_entry(exc: BaseException, memory_limit: int | None = None) -> dict[str, str]:
    """``{"type", "message"}`` of a failed log: a PipelineError's own message, else ``internal error: ...``."""
    if out_of_memory(exc):
        limit = f" (memory limit {memory_limit / 2**20:.0f} MiB per worker)" if memory_limit else ""
        return {"type": "MemoryError", "message": f"out of memory{limit}: {type(exc).__name__}: {exc}"}
    if isinstance(exc, PipelineError):
        return {"type": type(exc).__name__, "message": str(exc)}
    return {"type": type(exc).__name__, "message": f"internal error: {type(exc).__name__}: {exc}"}


def _install(tmp: Path, run_dir: Path, tmp_root: Path) -> None:
    """Rename the finished ``tmp`` folder to ``run_dir``, replacing an old one (set aside first, then removed)."""
    old = None
    if run_dir.exists():
        old = tmp_root / f"{run_dir.name}-old-{secrets.token_hex(4)}"
        os.replace(run_dir, old)
    run_dir.parent.mkdir(parents=True, exist_ok=True)
    os.replace(tmp, run_dir)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def _run_log_kwargs(run_options: dict[str, Any]) -> dict[str, Any]:
    """The ``run_log`` keyword arguments (:class:`pipeline.options.RunOptions` names) of a batch."""
    kwargs = {k: run_options.get(k) for k in ("params", "config", "criteria")}
    kwargs["report"] = bool(run_options.get("report", True))
    if run_options.get("chunk_seconds") is not None:
        kwargs["chunk_seconds"] = float(run_options["chunk_seconds"])
    return kwargs


def process_log(task: LogTask) -> dict[str, Any]:
    """Process one log of a batch; the ``logs[]`` record (docs/BATCH.md).  Never raises for a bad log.

    Reuses ``OUT/runs/<key>`` when it is complete with the same fingerprint (unless ``task.force``);
    otherwise runs :func:`pipeline.run.run_log` into ``OUT/.tmp/<key>-<random>/``, writes the
    fingerprint there and renames the folder to ``OUT/runs/<key>``.
    """
    from pipeline.logformat import file_sha256, write_json_atomic
    from pipeline.run import run_log

    start = time.perf_counter()
    _peak_rss_reset()
    record = _empty_record(task)
    out = Path(task.outdir)
    run_dir = out / RUNS_DIR / task.key
    tmp_root = out / TMP_DIR
    tmp: Path | None = None
    src = Path(task.input)
    try:
        try:
            sha = file_sha256(src)
        except OSError as exc:
            raise BadInputError(f"{src}: cannot read ({exc.strerror or exc})") from exc
        record["sha256"] = sha
        fp = fingerprint(src, sha, task.run_options)
        summary = None if task.force else reusable_summary(run_dir, fp)
        if summary is not None:
            record_from_summary(record, summary, run_dir, task.key)
            record["reused"] = True
        else:
            tmp_root.mkdir(parents=True, exist_ok=True)
            tmp = tmp_root / f"{task.key}-{secrets.token_hex(4)}"
            result = run_log(src, tmp, **_run_log_kwargs(task.run_options))
            # the fingerprint last: a run folder holding one is complete
            write_json_atomic(with_used_partner(fp, result.summary), tmp / FINGERPRINT_NAME)
            _install(tmp, run_dir, tmp_root)
            tmp = None
            record_from_summary(record, result.summary, run_dir, task.key)
    except Exception as exc:  # isolation: one bad log never stops the batch
        record["error"] = error_entry(exc, task.memory_limit)
        record["status"] = exc.exit_code if isinstance(exc, PipelineError) else 3
        record["state"] = "error"
        if not isinstance(exc, PipelineError) and record["error"]["type"] != "MemoryError":
            print(f"batch: {src}: {record['error']['message']}\n{traceback.format_exc()}", file=sys.stderr)
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    record["seconds"] = time.perf_counter() - start
    record["peak_rss_bytes"] = _peak_rss_bytes()
    return record


def _error_record(task: LogTask, exc: PipelineError, seconds: float | None = None) -> dict[str, Any]:
    """The record of a log whose worker was killed or died (made by the parent)."""
    record = _empty_record(task)
    record["error"] = error_entry(exc)
    record["seconds"] = seconds
    try:
        from pipeline.logformat import file_sha256

        record["sha256"] = file_sha256(task.input)
    except OSError:
        pass
    return record


# ------------------------------------------------------------------------------------------- local pool

def _die_with_parent() -> None:
    """Linux: SIGKILL this worker when the batch process dies (kill -9 of the batch stops its workers)."""
    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes
        import signal

        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _worker_main(conn: Any, memory_limit: int | None) -> None:
    """A pool worker: imports, memory limit, then ``(index, task)`` in -> ``("done", index, record)`` out."""
    _die_with_parent()
    import importlib

    for name in PRELOAD:  # imports before the limit: the limit bounds the logs' own work
        try:
            importlib.import_module(name)
        except ImportError:
            pass

    if memory_limit:
        import resource

        _, hard = resource.getrlimit(resource.RLIMIT_AS)
        resource.setrlimit(resource.RLIMIT_AS,
                           (memory_limit if hard == resource.RLIM_INFINITY else min(memory_limit, hard), hard))
    conn.send(("ready", os.getpid()))
    while True:
        try:
            message = conn.recv()
        except (EOFError, OSError):
            return
        if message is None:
            return
        index, task = message
        record = process_log(task)
        retire = (record.get("error") or {}).get("type") == "MemoryError"  # a fresh worker for the next log
        conn.send(("done", index, record, retire))
        if retire:
            return


def _context() -> Any:
    import multiprocessing

    if sys.platform.startswith("linux"):
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload(list(PRELOAD))
        return ctx
    return multiprocessing.get_context("spawn")


class _Worker:
    def __init__(self, ctx: Any, memory_limit: int | None) -> None:
        parent, child = ctx.Pipe(duplex=True)
        self.conn = parent
        self.proc = ctx.Process(target=_worker_main, args=(child, memory_limit), daemon=True,
                                name="pipeline-batch-worker")
        self.proc.start()
        child.close()
        self.ready = False
        self.retired = False
        self.index: int | None = None
        self.started: float | None = None

    def stop(self, kill: bool = False) -> None:
        if kill:
            self.proc.kill()
        else:
            try:
                self.conn.send(None)
            except OSError:
                pass
        self.proc.join(5)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join(5)
        self.conn.close()


class _LocalPool:
    """Worker processes with a watchdog (module docstring): timeout -> SIGKILL and replace."""

    def __init__(self, workers: int, timeout: float | None, memory_limit: int | None) -> None:
        self.n = workers
        self.timeout = timeout
        self.memory_limit = memory_limit
        self.ctx = _context()

    def _death(self, w: _Worker) -> str:
        """Why a worker died, as far as the parent can tell."""
        import signal

        w.proc.join(1)
        code = w.proc.exitcode
        how = f"exit code {code}"
        if code is not None and code < 0:
            try:
                how = f"killed by {signal.Signals(-code).name}"
            except ValueError:
                pass
        hint = (f"; with the memory limit of {self.memory_limit / 2**20:.0f} MiB per worker this is most likely "
                f"out of memory (a C/C++ allocation failing aborts the process)" if self.memory_limit else "")
        return f"worker process died while processing the log ({how}){hint}"

    def run(self, tasks: Sequence[LogTask], on_done: Callable[[int, dict[str, Any]], None]) -> None:
        from multiprocessing.connection import wait

        pending = deque(range(len(tasks)))
        workers = [_Worker(self.ctx, self.memory_limit) for _ in range(min(self.n, len(tasks)))]
        startup_deaths = 0
        try:
            while pending or any(w.index is not None for w in workers):
                for w in workers:
                    if w.ready and w.index is None and pending:
                        w.index = pending.popleft()
                        w.started = time.monotonic()
                        try:
                            w.conn.send((w.index, tasks[w.index]))
                        except OSError:  # died since its "ready": the wait below records the log
                            pass
                busy = [w.started + self.timeout - time.monotonic()
                        for w in workers if w.started is not None and self.timeout is not None]
                wait_s = max(0.0, min(busy)) if busy else None
                ready = set(wait([w.conn for w in workers] + [w.proc.sentinel for w in workers], timeout=wait_s))
                replace: list[_Worker] = []
                for w in workers:
                    dead = False
                    if w.conn in ready or w.proc.sentinel in ready:
                        try:
                            while w.conn.poll():
                                message = w.conn.recv()
                                if message[0] == "ready":
                                    w.ready, startup_deaths = True, 0
                                elif message[0] == "done":
                                    on_done(message[1], message[2])
                                    w.index, w.started = None, None
                                    if message[3]:
                                        w.ready, w.retired = False, True
                        except (EOFError, OSError):
                            dead = True
                        dead = dead or not w.proc.is_alive()
                    if dead:
                        if w.index is not None:
                            on_done(w.index, _error_record(tasks[w.index], WorkerDiedError(self._death(w)),
                                                           time.monotonic() - (w.started or time.monotonic())))
                        elif not w.ready and not w.retired:
                            startup_deaths += 1
                            if startup_deaths > _MAX_STARTUP_DEATHS:
                                raise WorkerDiedError(f"batch workers die while starting (exit code "
                                                      f"{w.proc.exitcode}); is the memory limit too low?")
                        replace.append(w)
                    elif (w.started is not None and self.timeout is not None
                          and time.monotonic() - w.started >= self.timeout):
                        w.stop(kill=True)
                        on_done(w.index, _error_record(tasks[w.index], LogTimeoutError(
                            f"timeout after {self.timeout:g} s (worker killed and replaced)"), self.timeout))
                        w.index = w.started = None
                        replace.append(w)
                for w in replace:
                    workers.remove(w)
                    if w.proc.is_alive():
                        w.stop(kill=True)
                    w.conn.close()
                    if pending and len(workers) < self.n:
                        workers.append(_Worker(self.ctx, self.memory_limit))
                if pending and not workers:
                    workers.append(_Worker(self.ctx, self.memory_limit))
        finally:
            for w in workers:
                w.stop(kill=w.index is not None)


# ------------------------------------------------------------------------------------------- dask

def _dask_task(task: LogTask, timeout: float | None, memory_limit: int | None) -> dict[str, Any]:
    """What a dask worker runs for one log: :func:`process_log`, in a killable child when limits are set."""
    import multiprocessing

    if timeout is None and memory_limit is None:
        return process_log(task)
    if multiprocessing.current_process().daemon:
        record = process_log(task)
        record["warnings"] = list(record["warnings"]) + [
            "timeout / memory limit not enforced: the dask worker is a daemonic process and cannot start a "
            "killable child (set distributed.worker.daemon: false)"]
        return record
    records: dict[int, dict[str, Any]] = {}
    _LocalPool(1, timeout, memory_limit).run([task], lambda i, r: records.__setitem__(i, r))
    return records[0]


def _run_dask(address: str, tasks: Sequence[LogTask], options: BatchOptions,
              on_done: Callable[[int, dict[str, Any]], None]) -> None:
    from distributed import Client, as_completed

    client = Client(address, set_as_default=False)
    try:
        token = secrets.token_hex(4)
        futures = {client.submit(_dask_task, task, options.timeout, options.memory_limit, pure=False,
                                 key=f"pipeline-batch-{task.key}-{token}"): i for i, task in enumerate(tasks)}
        for future in as_completed(list(futures), loop=client.loop):
            i = futures[future]
            try:
                record = future.result()
            except Exception as exc:  # the dask worker itself failed (lost worker, pickling)
                record = _error_record(tasks[i], WorkerDiedError(f"dask task failed: {type(exc).__name__}: {exc}"))
            on_done(i, record)
    finally:
        client.close()


# ------------------------------------------------------------------------------------------- progress

class _Progress:
    """tqdm bar on a terminal, else one line per finished log on stderr: ``[12/36] name: passed 3.1 s``."""

    def __init__(self, mode: str, total: int) -> None:
        if mode == "auto":
            mode = "bar" if sys.stderr.isatty() else "lines"
        self.mode, self.total, self.count = mode, total, 0
        self.bar = None
        if mode == "bar":
            from tqdm import tqdm

            self.bar = tqdm(total=total, file=sys.stderr, unit="log")

    def done(self, record: dict[str, Any]) -> None:
        self.count += 1
        state = "reused (" + record["state"] + ")" if record.get("reused") else record["state"]
        if self.bar is not None:
            self.bar.set_postfix_str(f"{record['name']}: {state}", refresh=False)
            self.bar.update(1)
        elif self.mode == "lines":
            secs = record.get("seconds")
            extra = f" ({record['error']['message']})" if record.get("error") else ""
            print(f"[{self.count}/{self.total}] {record['name']}: {state}"
                  f"{'' if secs is None else f' {secs:.1f} s'}{extra}", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


# ------------------------------------------------------------------------------------------- the batch

def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds").replace("+00:00", "Z")


def _lock(outdir: Path) -> Any:
    """Hold ``OUT/.lock`` for the batch (released by the kernel even on kill -9); the error names the holder."""
    from pipeline.outputs import OutputLock
    from pipeline.outputs import OutputLockedError as Held

    try:
        return OutputLock(outdir, LOCK_NAME, remove=False).acquire()
    except Held as exc:
        raise OutputLockedError(str(exc)) from None


def batch_status(records: Sequence[dict[str, Any]]) -> int:
    """2 when a log could not be processed, else 1 when a criterion failed, else 4 when a log is unchecked, else 0."""
    states = {r["state"] for r in records}
    return 2 if "error" in states else 1 if "failed" in states else 4 if "unchecked" in states else 0


def _call_outputs(outdir: Path, summary: dict[str, Any], options: BatchOptions) -> dict[str, Path]:
    """index.html, junit.xml and the history (modules of helper batch-index; skipped if absent)."""
    import inspect

    paths: dict[str, Path] = {}
    history: list[dict[str, Any]] | None = None
    if options.history is not None:
        try:
            from pipeline.batch import history as hist
        except ImportError:
            hist = None
        if hist is not None:
            paths["history"] = Path(hist.save_night(Path(options.history), summary))
            loaded = hist.load_history(Path(options.history))
            history = loaded[0] if isinstance(loaded, tuple) else loaded
    try:
        from pipeline.batch import index
    except ImportError:
        index = None
    if index is not None:
        kwargs = {}
        if "regression_threshold" in inspect.signature(index.write_index).parameters:
            kwargs["regression_threshold"] = options.regression_threshold
        paths["index"] = Path(index.write_index(outdir, summary, history, **kwargs))
    try:
        from pipeline.batch import junit
    except ImportError:
        junit = None
    if junit is not None:
        paths["junit"] = Path(junit.write_junit(summary, outdir / "junit.xml"))
    return paths


def _prune_errors(outdir: Path, records: Sequence[dict[str, Any]]) -> None:
    """Remove ``runs/<key>`` of logs that failed tonight: an old folder would describe another input."""
    tmp_root = outdir / TMP_DIR
    for r in records:
        run_dir = outdir / RUNS_DIR / r["key"]
        if r["state"] == "error" and run_dir.exists():
            aside = tmp_root / f"{r['key']}-stale-{secrets.token_hex(4)}"
            tmp_root.mkdir(exist_ok=True)
            os.replace(run_dir, aside)
            shutil.rmtree(aside, ignore_errors=True)


def run_batch(inputs: Sequence[str | os.PathLike], outdir: str | os.PathLike,
              options: BatchOptions | None = None) -> BatchResult:
    """Process every log under ``inputs`` into ``outdir`` (module docstring, docs/BATCH.md).

    Returns:
        :class:`BatchResult`; ``status`` 0 all passed, 1 some criterion failed, 2 some log
        could not be processed.

    Raises:
        BadInputError: no input exists or no log was found; BatchOptionsError: a bad option;
        OutputLockedError: another batch is using ``outdir``.
    """
    options = options or BatchOptions()
    options.check()
    out = Path(outdir).absolute()
    from pipeline.outputs import check_output_dir

    check_output_dir(out)  # a file, not writable, no space: exit 2 before any work
    out.mkdir(parents=True, exist_ok=True)
    pairs = discover(inputs, out)
    if not pairs:
        raise BadInputError(f"no logs (*.mcap, *.csv, *.db3, *.bag, *.mat, *.tdms, *.mf4) found in {', '.join(str(i) for i in inputs)}")
    lock = _lock(out)
    try:
        started = _now()
        tmp_root = out / TMP_DIR
        shutil.rmtree(tmp_root, ignore_errors=True)  # leftovers of a killed batch (we hold the lock)
        run_options = {"params": str(Path(options.params).resolve()) if options.params else None,
                       "config": str(Path(options.config).resolve()) if options.config else None,
                       "criteria": str(Path(options.criteria).resolve()) if options.criteria else None,
                       "report": bool(options.report)}
        tasks = [LogTask(input=str(path), root=str(root), key=key, outdir=str(out), run_options=run_options,
                         force=options.force, memory_limit=options.memory_limit)
                 for (root, path), key in zip(pairs, log_keys(pairs))]
        records: list[dict[str, Any] | None] = [None] * len(tasks)
        progress = _Progress(options.progress, len(tasks))

        def on_done(i: int, record: dict[str, Any]) -> None:
            records[i] = record
            progress.done(record)

        try:
            if options.scheduler:
                _run_dask(options.scheduler, tasks, options, on_done)
            else:
                _LocalPool(options.workers, options.timeout, options.memory_limit).run(tasks, on_done)
        finally:
            progress.close()
        done = [r for r in records if r is not None]
        assert len(done) == len(tasks), "every log gets a record"
        _prune_errors(out, done)
        status = batch_status(done)
        counts = {s: sum(r["state"] == s for r in done) for s in ("passed", "failed", "unchecked", "error")}
        counts["skipped"] = sum(bool(r["reused"]) for r in done)  # not redone (reused), as in the issue
        counts["total"] = len(done)
        summary = {"schema_version": BATCH_SCHEMA_VERSION, "kind": "pipeline-batch", "software_version": __version__,
                   "started": started, "finished": _now(), "status": status, "counts": counts,
                   "options": options.to_json(), "logs": done}
        from pipeline.logformat import write_json_atomic

        summary = json.loads(json.dumps(summary, allow_nan=False, default=str))
        paths = {"summary": write_json_atomic(summary, out / SUMMARY_NAME)}
        paths.update(_call_outputs(out, summary, options))
        shutil.rmtree(tmp_root, ignore_errors=True)
        return BatchResult(status, summary, paths)
    except BaseException:  # interrupted (SIGINT/SIGTERM) or failed: no half-written run folders left behind
        shutil.rmtree(out / TMP_DIR, ignore_errors=True)
        raise
    finally:
        lock.release()


# ------------------------------------------------------------------------------------------- table

#: Key metrics shown in the final table (display units from pipeline.report.tables.KEY_METRIC_UNITS).
TABLE_METRICS = ("tracking_rms", "observer_max_error", "replay_nrmse", "peak_pressure")


def format_table(summary: dict[str, Any]) -> str:
    """The final summary table: one row per log (name, state, completeness, key metrics, failures/error)."""
    try:
        from pipeline.report.tables import KEY_METRIC_UNITS
    except ImportError:
        KEY_METRIC_UNITS = {}
    from pipeline.units import ureg

    cols = [m for m in TABLE_METRICS if m in KEY_METRIC_UNITS]
    heads = ["log", "state", "complete"] + [f"{m} [{KEY_METRIC_UNITS[m][1] or '1'}]" for m in cols] + ["notes"]
    rows = []
    for r in summary["logs"]:
        cells = [r["name"], r["state"] + (" *" if r.get("reused") else ""), r.get("completeness") or "-"]
        for m in cols:
            v = (r.get("metrics") or {}).get(m)
            si, shown = KEY_METRIC_UNITS[m]
            if v is None:
                cells.append("-")
            else:
                cells.append(f"{ureg.Quantity(v, si or 'dimensionless').to(shown or 'dimensionless').magnitude:.3g}")
        if r.get("error"):
            note = f"{r['error']['type']}: {r['error']['message']}"
        else:
            note = ", ".join(c["name"] for c in r.get("criteria", []) if c.get("passed") is False)
            if r.get("state") == "unchecked":
                note = "unchecked: " + "; ".join(r.get("unchecked_reasons") or ["no criterion evaluated"])
        cells.append(note[:100])
        rows.append(cells)
    widths = [max(len(h), *(len(row[i]) for row in rows)) if rows else len(h) for i, h in enumerate(heads)]
    lines = ["  ".join(h.ljust(w) for h, w in zip(heads, widths))]
    lines += ["  ".join(c.ljust(w) for c, w in zip(row, widths)) for row in rows]
    c = summary["counts"]
    lines.append(f"{c['total']} logs: {c['passed']} passed, {c['failed']} failed, {c.get('unchecked', 0)} unchecked, "
                 f"{c['error']} error"
                 f" ({c['skipped']} reused, marked *); exit status {summary['status']}")
    return "\n".join(lines)


__all__ = ["BatchOptions", "BatchResult", "LogTask", "VOLATILE_KEYS", "batch_status", "error_entry", "format_table",
           "process_log", "record_from_summary", "run_batch"]
