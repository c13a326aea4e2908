"""Errors of the batch runner (``python -m pipeline batch``).

A log that cannot be processed never raises out of the batch: it becomes a record
with state ``"error"``.  These classes are for the batch itself going wrong (bad
options, an output folder another batch is using) and for per-log failures the
runner detects from outside the log's own code (timeout, a worker that died).
"""

from __future__ import annotations

from pipeline.errors import BadInputError, PipelineError


class BatchError(PipelineError):
    """The batch as a whole cannot run (exit code 2)."""


class BatchOptionsError(BatchError, BadInputError):
    """A batch option is invalid (workers < 1, negative timeout, unknown progress mode ...)."""


class OutputLockedError(BatchError):
    """Another batch holds the output folder's lock (``OUT/.lock``)."""


class LogTimeoutError(PipelineError):
    """One log took longer than ``--timeout``; its worker process was killed and replaced."""


class WorkerDiedError(PipelineError):
    """The worker process processing one log exited without a result (crash, kernel OOM killer)."""


__all__ = ["BatchError", "BatchOptionsError", "OutputLockedError", "LogTimeoutError", "WorkerDiedError"]
