"""Benchmark: a lab day, ``python -m pipeline bench labday --scale S``.

Eight rigs' logs of ``8 h x S`` each, mixed pneumatic (five Ch. III servo runs)
and chemofluidic (three Ch. IV servo runs), then :func:`pipeline.batch.run_batch`
over them with reports (2 local worker processes, or ``scheduler``).

The logs are built by tiling, on one continuous 1 kHz time axis, the settled
part of the shipped dataset of each experiment (``datasets/<name>.mcap``, an
emulated 8-10 s run): the first ``SKIP_SECONDS`` are cut (start-up from
rest), the rest is cut to a whole number of reference periods and repeated
with ``numpy.tile`` (so the reference phase is continuous at each join; the
plant states jump by the cycle-to-cycle differences of a settled loop).  The
files are native MCAP (:func:`pipeline.logformat.derived.write_derived_mcap`, no prefix),
cached in ``workdir`` under a name carrying the experiment, the duration and
the software version; building them is timed separately and not counted.

Every log runs on the streaming path (``batch`` with ``chunk_seconds`` =
:data:`CHUNK_SECONDS`, = ``run --chunk-seconds 60``: bounded memory, the
report drawn from ``envelopes.parquet``); a log that falls back to whole-log is
flagged (``streamed: false``, the summary's "streaming: not used" warning).

Reported: the batch wall time, each log's seconds and peak RSS (the batch
worker's VmHWM, reset before each log, from the batch records; the report's
kernel is a child process and is not in it), and the extrapolation to
``S = 1``: time x 1/S (linear in the samples, docs/LONG_LOGS.md); peak RSS
the largest measured when every log streamed (bounded, not proportional to
the log), else x 1/S (an upper bound).
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from pipeline import __version__

DATASETS = Path(__file__).resolve().parents[2] / "datasets"
#: The eight rigs of the day: five pneumatic, three chemofluidic servo runs.
RIGS = ("pneu_sine_2hz_sensors", "pneu_sine_0p5hz_sensors", "pneu_square_1hz_sensors", "pneu_sine_3hz_sensors",
        "pneu_sine_2p5hz_sensors", "chemo_sine_1hz_sensors", "chemo_sine_0p5hz_sensors",
        "chemo_square_0p5hz_sensors")
#: Hours of one rig's log at scale 1.
HOURS = 8.0
#: Start-up cut from each shipped segment [s].
SKIP_SECONDS = 2.0


#: Window length of the streaming run of every lab-day log [s] (``batch --chunk-seconds``).
CHUNK_SECONDS = 60.0
#: zstd level of the built logs: 3, not the derived writer's 9 (at 9 compression was most of a build's
#: time: ~12 CPU-s per 120 s of log here, so ~6 min per 1-hour log under load).  Any level reads the same.
BUILD_ZSTD_LEVEL = 3


def tiled_dataset(workdir: Path, experiment: str, duration: float) -> tuple[Path, float]:
    """(cached tiled log of ``duration`` s built from ``datasets/<experiment>.mcap``, build seconds now).

    Times ``i / rate`` with the rate rounded to whole Hz (:data:`pipeline.bench.longlog.TILER_VERSION` 2:
    the median interval of the segment, 5.5e-13 s short of 1 ms, put long logs off the 1 kHz grid and the
    streaming run fell back to whole-log); written block by block
    (:func:`pipeline.logformat.derived.write_derived_mcap_blocks`), so a long log never exists as arrays.
    """
    from pipeline.bench.longlog import BLOCK_ROWS, TILER_VERSION
    from pipeline.ingest import read_log
    from pipeline.log import CHANNELS
    from pipeline.logformat.derived import write_derived_mcap_blocks

    path = workdir / f"labday_{experiment}_{duration:g}s_v{__version__}_t{TILER_VERSION}_z{BUILD_ZSTD_LEVEL}.mcap"
    if path.is_file():
        return path, 0.0
    start = time.perf_counter()
    log = read_log(DATASETS / f"{experiment}.mcap")
    t = log.time
    dt = float(np.median(np.diff(t)))
    rate = float(round(1.0 / dt))  # the rig's whole-Hz rate (1 kHz)
    a = int(np.searchsorted(t, t[0] + SKIP_SECONDS))
    freq = float(log.metadata.get("frequency") or 0.0)
    length = t[-1] - t[a]
    if freq > 0:
        length = np.floor(length * freq) / freq
    b = a + int(round(length / dt))
    n = int(round(duration * rate)) + 1
    names = [c for c in CHANNELS if c in log.data.columns]
    table = np.column_stack([log.channel(c)[a:b] for c in names])
    meta = {k: v for k, v in log.metadata.items() if isinstance(v, (str, int, float, bool))
            and k not in ("sha256", "source_file", "source_format")}
    meta.update(duration=float(duration), tracking_start=0.0,
                tiled_from=f"datasets/{experiment}.mcap samples {a}..{b} repeated")

    def blocks():
        for lo in range(0, n, BLOCK_ROWS):
            rows = np.arange(lo, min(lo + BLOCK_ROWS, n))
            yield rows / rate, table[rows % (b - a)]

    write_derived_mcap_blocks(names, blocks(), path, meta, prefix="", format_name="pipeline-native-mcap",
                              warnings=[], completeness="complete", level=BUILD_ZSTD_LEVEL)  # atomic: temp + rename
    return path, time.perf_counter() - start


def run_labday_benchmark(workdir: str | os.PathLike, scale: float = 1.0 / 8, workers: int = 2,
                         scheduler: str | None = None, report: bool = True,
                         chunk_seconds: float | None = CHUNK_SECONDS) -> dict[str, Any]:
    """Build (cached) and batch the lab day at ``scale`` (module docstring); a JSON-ready dict."""
    from pipeline.batch import BatchOptions, run_batch

    folder = Path(workdir)
    logs = folder / f"logs_{scale:g}"
    logs.mkdir(parents=True, exist_ok=True)
    duration = round(HOURS * 3600.0 * float(scale), 3)
    built = {}
    for name in RIGS:
        path, seconds = tiled_dataset(logs, name, duration)
        built[path.name] = seconds
    out = folder / f"out_{scale:g}"
    start = time.perf_counter()
    result = run_batch([logs], out, BatchOptions(workers=workers, scheduler=scheduler, report=report, force=True,
                                                 chunk_seconds=chunk_seconds, progress="none"))
    wall = time.perf_counter() - start
    records = [{"file": r.get("name"), "state": r.get("state"), "status": r.get("status"),
                "seconds": r.get("seconds"), "peak_rss_bytes": r.get("peak_rss_bytes"),
                "error": (r.get("error") or {}).get("message"),
                "streamed": not any("streaming: not used" in w for w in r.get("warnings") or [])}
               for r in result.summary["logs"]]
    peaks = [r["peak_rss_bytes"] for r in records if r["peak_rss_bytes"]]
    samples = int(round(duration * 1000)) + 1
    return {"benchmark": "labday", "scale": float(scale), "rigs": len(RIGS), "hours_per_rig": HOURS * float(scale),
            "samples_per_log": samples, "total_samples": samples * len(RIGS), "workers": workers,
            "scheduler": scheduler, "report": report, "chunk_seconds": chunk_seconds, "build_seconds": built, "batch_seconds": wall,
            "batch_status": result.status, "logs": records,
            "max_peak_rss_bytes": max(peaks) if peaks else None,
            "samples_per_second": samples * len(RIGS) / wall if wall > 0 else None,
            "extrapolated_s1_seconds": wall / float(scale),
            # the goal is per log ("every report in <= 15 minutes"): the slowest log's seconds x 1/S
            "extrapolated_s1_log_seconds": max((r["seconds"] or 0.0) for r in records) / float(scale),
            "all_streamed": all(r["streamed"] for r in records),
            "extrapolated_s1_peak_rss_bytes": (max(peaks) if all(r["streamed"] for r in records)
                                               else max(peaks) / float(scale)) if peaks else None}


def format_benchmark(result: dict[str, Any]) -> str:
    lines = [f"lab day at scale {result['scale']:g}: {result['rigs']} rigs x {result['hours_per_rig']:.3g} h "
             f"({result['total_samples'] / 1e6:.1f} M samples), {result['workers']} workers, reports "
             f"{'on' if result['report'] else 'off'}"]
    for r in result["logs"]:
        rss = f"{r['peak_rss_bytes'] / 1e6:.0f} MB" if r["peak_rss_bytes"] else "-"
        lines.append(f"  {r['file']!s:60.60s} {r['state']!s:8s} {r['seconds'] or 0:8.1f} s  peak RSS {rss}"
                     + ("" if r.get("streamed", True) else "  (whole-log: did not stream)")
                 + (f"  {r['error']}" if r["error"] else ""))
    lines.append(f"batch {result['batch_seconds']:.1f} s ({result['samples_per_second'] / 1e3:.0f} k samples/s); "
                 f"extrapolated to S = 1: {result['extrapolated_s1_seconds'] / 60:.0f} min, the slowest log "
                 f"{result.get('extrapolated_s1_log_seconds', 0.0) / 60:.0f} min, peak RSS per worker "
                 f"{(result['extrapolated_s1_peak_rss_bytes'] or 0) / 1e9:.1f} GB "
                 + ("(every log streamed: bounded, the largest measured)" if result.get("all_streamed")
                    else "(absolute peak x 1/S: an upper bound)"))
    return "\n".join(lines)


__all__ = ["run_labday_benchmark", "tiled_dataset", "RIGS"]
