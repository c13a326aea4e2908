"""Benchmark: peak RSS and time of the streaming run against the log's length (``python -m pipeline bench streaming``).

Tiled ``pneu_sine_2hz_sensors`` logs (:mod:`pipeline.bench.longlog`, written block by block) of
10 minutes, 40 minutes and 8 hours (times ``scale``; the 8-hour log is 2.1 GB and its run takes
~30 CPU-minutes here: ``--scale 0.25`` for a quick look), each through ``run_log(report=False, chunk_seconds=60)`` in a fresh
interpreter (:func:`pipeline.bench.scaling.run_child`: wall and CPU seconds, stage timings,
``ru_maxrss``), one after the other, then the whole-log run (no ``chunk_seconds``) of the
shorter log beside them.  Bounded memory means the streaming runs' peak RSS does not grow with
the log (``rss_ratio`` = longest / shortest streaming peak, ~1).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from pipeline.bench.longlog import tiled_log
from pipeline.bench.scaling import EXPERIMENT, run_child

#: Log lengths [min] at scale 1.
MINUTES = (10, 40, 480)
#: Window of the streaming runs [s].
CHUNK_SECONDS = 60.0


def run_streaming_benchmark(workdir: str | os.PathLike, scale: float = 1.0) -> dict[str, Any]:
    """Run the benchmark (module docstring); a JSON-ready dict."""
    folder = Path(workdir)
    runs = []
    plan = [(m, {"report": False, "chunk_seconds": CHUNK_SECONDS}) for m in MINUTES] + \
        [(MINUTES[0], {"report": False})]
    for minutes, options in plan:
        path, setup = tiled_log(folder, EXPERIMENT, round(60.0 * minutes * float(scale), 3))
        load = os.getloadavg()
        r = run_child(path, folder / "out", options, timeout=6 * 3600)
        runs.append({"minutes": minutes * float(scale), "streaming": "chunk_seconds" in options,
                     "input_bytes": path.stat().st_size, "setup_seconds": setup, "load_average_before": load,
                     "load_average_after": os.getloadavg(), **r})
    peaks = [r["peak_rss_bytes"] for r in runs if r["streaming"] and "peak_rss_bytes" in r]
    return {"benchmark": "streaming_memory", "experiment": EXPERIMENT, "scale": float(scale), "runs": runs,
            "rss_ratio": peaks[-1] / peaks[0] if len(peaks) > 1 else None}


def format_benchmark(result: dict[str, Any]) -> str:
    """One row per run: length, mode, wall and CPU seconds, peak RSS."""
    lines = [f"{'log':>10s} {'mode':>10s} {'wall [s]':>10s} {'CPU [s]':>9s} {'peak RSS [MB]':>14s}"]
    for r in result["runs"]:
        mode = "streaming" if r["streaming"] else "whole-log"
        if "error" in r:
            lines.append(f"{r['minutes']:>6.3g} min {mode:>10s} ERROR {r['error']}")
            continue
        lines.append(f"{r['minutes']:>6.3g} min {mode:>10s} {r['seconds']:>10.1f} {r.get('cpu_seconds', 0.0):>9.1f} "
                     f"{r['peak_rss_bytes'] / 1e6:>14.0f}")
        sizes = r.get("output_bytes") or {}
        if sizes:
            lines.append("    " + ", ".join(f"{k} {v / 1e6:.1f} MB ({v / r['input_bytes']:.2f}x the input)"
                                          for k, v in sorted(sizes.items())))
        if r.get("streaming_fallback"):
            lines.append(f"    FELL BACK to whole-log: {r['streaming_fallback'][0]}")
    lines.append(f"streaming peak RSS, longest / shortest log: {result['rss_ratio']}")
    return "\n".join(lines)


__all__ = ["run_streaming_benchmark", "format_benchmark"]
