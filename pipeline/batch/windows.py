"""One long log split by time windows across Dask workers (issue 11 item 5).

The derivative estimate of :mod:`pipeline.chunked` is tuned once (bounded
cost) and then applied to independent, overlapping time windows; here those
windows run on the workers of a Dask cluster (``client.map``), the rest of the
audit in the calling process.  The result equals the one-process run
(tests/batch/test_dask.py).  The observers stay sequential: they are causal
with state, so window k needs the estimate at the end of window k-1.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from typing import Any


def client_mapper(client: Any) -> Callable[[Callable[[Any], Any], Iterable[Any]], list[Any]]:
    """``mapper(fn, jobs)`` running every job on ``client``'s workers, results in order."""

    def mapper(fn: Callable[[Any], Any], jobs: Iterable[Any]) -> list[Any]:
        futures = client.map(fn, list(jobs), pure=False)
        return client.gather(futures)

    return mapper


def run_log_on_cluster(path: str | os.PathLike, outdir: str | os.PathLike, address_or_client: Any,
                       chunk_seconds: float = 60.0, **options: Any):
    """:func:`pipeline.run.run_log` with the derivative windows on a Dask cluster (scheduler address or Client)."""
    from pipeline.chunked import analyse_chunked
    from pipeline.options import RunOptions
    from pipeline.run import write_outputs

    client, own = address_or_client, False
    if isinstance(address_or_client, str):
        from distributed import Client

        client, own = Client(address_or_client, set_as_default=False), True
    try:
        opts = RunOptions.from_kwargs(None, chunk_seconds=chunk_seconds, **options)
        opts.check()
        timings: dict[str, float] = {}
        analysis = analyse_chunked(path, opts, timings, mapper=client_mapper(client))
        return write_outputs(analysis, outdir)
    finally:
        if own:
            client.close()


__all__ = ["client_mapper", "run_log_on_cluster"]
