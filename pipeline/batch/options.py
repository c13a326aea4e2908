"""Options, result and task of a batch (``python -m pipeline batch``; the runner is :mod:`pipeline.batch.runner`)."""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from pipeline.batch.errors import BatchOptionsError
from pipeline.errors import BadInputError

BATCH_SCHEMA_VERSION = "1.0"
SUMMARY_NAME = "summary.json"
RUNS_DIR = "runs"
TMP_DIR = ".tmp"
LOCK_NAME = ".lock"
PROGRESS_MODES = ("auto", "bar", "lines", "none")
#: Keys that differ between two batches over the same inputs (timings, reuse); excluded when comparing.
VOLATILE_KEYS = ("started", "finished", "seconds", "peak_rss_bytes", "reused", "skipped", "timings")
#: :class:`pipeline.options.RunOptions` fields a batch passes to every log's run as ``run`` does (the rate-related
#: and observer-input options of ``python -m pipeline run``).  Not here: ``partner`` (per log: found by name beside
#: each log), ``progress`` (the workers' stage bars), ``observers`` / ``ukf_max_samples`` / ``settle`` (no ``run``
#: flag either).
RUN_FIELDS = ("derivatives", "initial_pressure", "valve_source", "chunk_seconds", "differentiator_cutoff",
              "observer_chamber")
#: RUN_FIELDS entries left out of a log's fingerprint at their default (added later: older fingerprints hold).
FINGERPRINT_DEFAULTS = {"observer_chamber": "dissertation"}
#: Files every log's run reads (``run``'s flags of the same names); their contents are part of each log's
#: fingerprint (``valve_model`` only when given, so that batches without it keep their fingerprints).
FILE_FIELDS = ("params", "config", "criteria", "valve_model")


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
        params, config, criteria, valve_model: passed to every ``run_log`` (rig parameter file, ingest
            config, criteria TOML, the valve-model file of ``identify --valve-model`` for
            ``valve_source="identified"``); their file contents are part of each log's fingerprint.
        report: render each log's ``report.html``.
        derivatives, initial_pressure, valve_source, chunk_seconds, differentiator_cutoff, observer_chamber: the
            :class:`pipeline.options.RunOptions` of every log (:data:`RUN_FIELDS`; ``run``'s flags of
            the same names); part of each log's fingerprint.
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
    valve_model: Path | None = None
    report: bool = True
    derivatives: str = "estimated"
    initial_pressure: float | None = 101325.0  # pipeline.observe.offline.DEFAULT_INITIAL_PRESSURE (kept light)
    valve_source: str = "auto"
    chunk_seconds: float | None = None
    differentiator_cutoff: float = 50.0
    observer_chamber: str = "dissertation"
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
        for name in FILE_FIELDS:
            value = getattr(self, name)
            if value is not None and not Path(value).is_file():
                raise BatchOptionsError(f"--{name} {value}: no such file")
        from pipeline.options import RunOptions

        try:  # the same checks as `run`, before any log starts
            RunOptions(**{k: getattr(self, k) for k in RUN_FIELDS}, valve_model=self.valve_model).check()
        except BadInputError as exc:
            raise BatchOptionsError(str(exc)) from None

    def run_options(self) -> dict[str, Any]:
        """The options every log's ``run_log`` gets (JSON-ready; files as absolute paths): ``LogTask.run_options``."""
        out: dict[str, Any] = {k: (str(Path(getattr(self, k)).resolve()) if getattr(self, k) else None)
                               for k in FILE_FIELDS}
        out["report"] = bool(self.report)
        out.update({k: getattr(self, k) for k in RUN_FIELDS})
        return out

    def to_json(self) -> dict[str, Any]:
        """The options as recorded in the batch summary (paths as strings; ``progress`` left out)."""
        out = asdict(self)
        out.pop("progress")
        for name in ("history", *FILE_FIELDS):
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


__all__ = ["BATCH_SCHEMA_VERSION", "BatchOptions", "BatchResult", "FILE_FIELDS", "LogTask", "LOCK_NAME", "PROGRESS_MODES", "RUN_FIELDS",
           "RUNS_DIR",
           "SUMMARY_NAME", "TMP_DIR", "VOLATILE_KEYS"]
