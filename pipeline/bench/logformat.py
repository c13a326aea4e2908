"""Benchmark: native MCAP v1 vs v2, same log: bytes, read time (ingest and round-trip reader), write time.

The log: the shipped ``pneu_sine_2hz_sensors`` dataset (8 s, 21 channels at
1 kHz) tiled ``10 * scale`` times on a continuous time axis (80 s at scale 1;
tiling rather than emulating keeps the set-up at a few seconds; the v1
writer needs ~4 us per message, so larger scales are slow to set up), with
the datasets' decimals.  Written once as v1 (one message per sample, message
indexes: what every MCAP we write must carry now) and once as v2 (the
default).  The size of v1 without message indexes (what v1 files were before
issue 15: v1 minus the message index records) is reported too, as the issue's baseline.  Read times are the best
of 3 warm runs in this process, side by side.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

__all__ = ["format_benchmark", "run_logformat_benchmark"]

DATASET = "pneu_sine_2hz_sensors"


def _tiled_log(reps: int):
    import numpy as np
    import pandas as pd

    from pipeline.log import Log
    from pipeline.logformat import read_mcap_native

    root = Path(__file__).resolve().parents[2]
    log = read_mcap_native(root / "datasets" / f"{DATASET}.mcap")
    step = float(np.median(np.diff(log.time)))
    n = len(log.data) - 1  # tiles join without a repeated instant
    frame = pd.concat([log.data.iloc[:n]] * reps, ignore_index=True)
    frame.index = pd.Index(np.arange(len(frame)) * step, name="time")
    return Log(frame, dict(log.metadata, duration=len(frame) * step), list(log.warnings), log.completeness)


def _best(fn, path, repeats=3) -> float:
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        fn(path)
        best = min(best, time.perf_counter() - start)
    return best


def run_logformat_benchmark(workdir: str | os.PathLike, scale: float = 1.0) -> dict[str, Any]:
    from pipeline.emulate.datasets import DATASET_DECIMALS
    from pipeline.ingest import read_log
    from pipeline.logformat import COMPACT_DECIMALS, read_mcap_native, write_mcap

    reps = max(1, round(10 * scale))
    log = _tiled_log(reps)
    decimals = {**COMPACT_DECIMALS, **DATASET_DECIMALS}
    folder = Path(workdir)
    paths, writes = {}, {}
    for version in (1, 2):
        start = time.perf_counter()
        paths[version] = write_mcap(log, folder / f"tiled_v{version}.mcap", version=version, decimals=decimals)
        writes[version] = time.perf_counter() - start
    # v1 as it was before issue 15 had no message indexes: its size is v1's minus their bytes (from the summary)
    with open(paths[1], "rb") as stream:
        from mcap.reader import make_reader

        index_bytes = sum(ci.message_index_length for ci in make_reader(stream).get_summary().chunk_indexes)
    sizes_v1 = paths[1].stat().st_size
    sizes = {"v1": sizes_v1, "v2": paths[2].stat().st_size, "v1_without_message_indexes": sizes_v1 - index_bytes}
    read_log(paths[1]), read_log(paths[2])  # warm-up: numba caches loaded
    ingest = {f"v{v}": _best(read_log, paths[v]) for v in (1, 2)}
    native = {f"v{v}": _best(read_mcap_native, paths[v], repeats=1) for v in (1, 2)}
    return {
        "log": f"{DATASET} tiled {reps}x: {len(log.data)} time points x {log.data.shape[1]} channels",
        "bytes": sizes,
        "size_ratio_v2_over_v1": sizes["v2"] / sizes["v1"],
        "size_ratio_v2_over_v1_without_message_indexes": sizes["v2"] / sizes["v1_without_message_indexes"],
        "message_index_share_of_v1": 1 - sizes["v1_without_message_indexes"] / sizes["v1"],
        "read_log_s": ingest, "read_log_speedup_v2": ingest["v1"] / ingest["v2"],
        "read_mcap_native_s": native, "read_mcap_native_speedup_v2": native["v1"] / native["v2"],
        "write_s": {f"v{v}": writes[v] for v in (1, 2)},
    }


def format_benchmark(result: dict[str, Any]) -> str:
    b = result["bytes"]
    return "\n".join([
        result["log"],
        f"bytes: v1 {b['v1'] / 1e6:.2f} MB (v1 without message indexes {b['v1_without_message_indexes'] / 1e6:.2f} MB)"
        f", v2 {b['v2'] / 1e6:.2f} MB: v2/v1 {result['size_ratio_v2_over_v1']:.3f}, "
        f"v2/v1-without-indexes {result['size_ratio_v2_over_v1_without_message_indexes']:.3f}",
        f"read_log (ingest, warm, best of 3): v1 {result['read_log_s']['v1']:.2f} s, v2 {result['read_log_s']['v2']:.2f} s"
        f" -> {result['read_log_speedup_v2']:.1f}x",
        f"read_mcap_native: v1 {result['read_mcap_native_s']['v1']:.2f} s, v2 {result['read_mcap_native_s']['v2']:.2f} s"
        f" -> {result['read_mcap_native_speedup_v2']:.1f}x",
        f"write: v1 {result['write_s']['v1']:.1f} s, v2 {result['write_s']['v2']:.1f} s (zstd 19)",
    ])
