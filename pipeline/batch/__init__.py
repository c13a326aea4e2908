"""``python -m pipeline batch``: many logs through ``run_log`` in parallel, isolated and incremental.

- :mod:`pipeline.batch.discover`: which files are logs, their output keys;
- :mod:`pipeline.batch.runner`: :func:`run_batch`, :func:`process_log`, the local pool and the Dask path;
- :mod:`pipeline.batch.incremental`: fingerprints and reuse of complete run folders;
- :mod:`pipeline.batch.index`, :mod:`~pipeline.batch.junit`, :mod:`~pipeline.batch.history`:
  OUT/index.html, OUT/junit.xml, nightly history and regressions.

See docs/BATCH.md.
"""

from pipeline.batch.discover import discover, log_keys
from pipeline.batch.runner import BatchOptions, BatchResult, LogTask, format_table, process_log, run_batch

__all__ = ["BatchOptions", "BatchResult", "LogTask", "discover", "format_table", "log_keys", "process_log",
           "run_batch"]
