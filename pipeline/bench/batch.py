"""Benchmark: ``python -m pipeline batch`` on 100 ten-second logs with reports, 1 worker vs 2.

The logs: the shipped 10-second datasets (``datasets/manifest.json`` entries with
``duration == 10``: chemofluidic sine/square sensors and observer runs, the 0.25 Hz
pneumatic pair, the Ch. II variable stroke) copied round-robin to
``workdir/logs/night_<i>_<experiment>.mcap`` until there are ``round(100 * scale)`` (at least
4).  The prefix keeps the sensors/observer partner search from pairing copies, so each log is
one independent job; the bytes are the shipped ones (no emulation needed).

Timed: :func:`pipeline.batch.run_batch` with reports on and ``force=True`` (nothing reused)
with 1 and with 2 workers, each into its own output folder; wall time of the calls, worker
start-up included.  The logs are split in two halves, run in the order 1 worker, 2, 2, 1
(ABBA, so that a drift of other load on a shared machine cancels); each worker count
processes every log once.  The figure is the ratio (target >= 1.7 on 2 cores).

Memory per worker, two figures:

- ``worker_peak_rss_bytes``: the largest per-log peak RSS of a worker process (kernel
  ``VmHWM`` reset before each log, read after it: exact, the worker process alone);
- ``worker_tree_peak_rss_bytes``: the largest RSS of a worker plus its children (the report's
  Jupyter kernel) sampled every 0.1 s with psutil (None without psutil); this is the bound a
  user sizing a machine needs.

Both are compared with ``RSS_BOUND`` and the first-tenth vs last-tenth median of the per-log
peaks shows whether a long-lived worker grows.  The 1-minute load average before and after
each phase is recorded: on a shared machine other work competes for the two cores and the
ratio is only meaningful when the load stayed near the worker count.
"""

from __future__ import annotations

import json
import os
import shutil
import statistics
import threading
import time
from pathlib import Path
from typing import Any

__all__ = ["run_batch_benchmark", "benchmark_logs", "format_benchmark"]

FULL_COUNT = 100
TARGET_RATIO = 1.7
#: Stated bound of the resident memory of one worker with its report kernel [bytes].
RSS_BOUND = 1.5 * 2**30
DATASETS = Path(__file__).resolve().parents[2] / "datasets"


def benchmark_logs(workdir: str | os.PathLike, scale: float = 1.0) -> list[Path]:
    """Two folders holding ``round(FULL_COUNT * scale)`` (>= 4) ten-second logs between them (module docstring)."""
    manifest = json.loads((DATASETS / "manifest.json").read_text())
    sources = [DATASETS / d["files"]["mcap"]["file"] for d in manifest["datasets"]
               if abs(float(d["duration"]) - 10.0) < 1e-9 and "mcap" in d["files"]]
    if not sources:
        raise RuntimeError("no ten-second MCAP dataset in datasets/manifest.json")
    count = max(4, round(FULL_COUNT * float(scale)))
    folder = Path(workdir) / "logs"
    if folder.exists():
        shutil.rmtree(folder)
    halves = [folder / "half_0", folder / "half_1"]
    for half in halves:
        half.mkdir(parents=True)
    for i in range(count):
        src = sources[i % len(sources)]
        shutil.copyfile(src, halves[i % 2] / f"night_{i:03d}_{src.stem}.mcap")
    return halves


class _TreeSampler:
    """Peak RSS of every direct child of this process plus its descendants (psutil), sampled."""

    def __init__(self, interval: float = 0.1) -> None:
        self.interval = interval
        self.peaks: dict[int, int] = {}
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        try:
            import psutil
        except ImportError:
            self.psutil = None
        else:
            self.psutil = psutil

    def __enter__(self) -> "_TreeSampler":
        if self.psutil is not None:
            self._thread = threading.Thread(target=self._run, daemon=True)
            self._thread.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()

    def _workers(self) -> list[Any]:
        """Pool workers: children of the fork server (Linux), else direct children; no resource tracker."""
        ps = self.psutil
        out = []
        for child in ps.Process().children(recursive=False):
            try:
                cmd = " ".join(child.cmdline())
            except ps.Error:
                continue
            if "resource_tracker" in cmd:
                continue
            if "forkserver" in cmd:
                try:
                    out.extend(child.children(recursive=False))
                except ps.Error:
                    pass
            else:
                out.append(child)
        return out

    def _run(self) -> None:
        ps = self.psutil
        while not self._stop.wait(self.interval):
            for worker in self._workers():
                try:
                    total = worker.memory_info().rss
                    for sub in worker.children(recursive=True):  # the report's Jupyter kernel
                        try:
                            total += sub.memory_info().rss
                        except ps.Error:
                            pass
                except ps.Error:
                    continue
                self.peaks[worker.pid] = max(self.peaks.get(worker.pid, 0), total)

    @property
    def peak(self) -> int | None:
        return max(self.peaks.values()) if self.psutil is not None and self.peaks else None


def _one(folder: Path, out: Path, workers: int) -> dict[str, Any]:
    from pipeline.batch import BatchOptions, run_batch

    if out.exists():
        shutil.rmtree(out)
    load_before = os.getloadavg()
    with _TreeSampler() as sampler:
        start = time.perf_counter()
        result = run_batch([folder], out, BatchOptions(workers=workers, force=True, report=True, progress="none"))
        wall = time.perf_counter() - start
    load_after = os.getloadavg()
    logs = result.summary["logs"]
    peaks = [r["peak_rss_bytes"] for r in logs if r.get("peak_rss_bytes")]
    tenth = max(1, len(peaks) // 10)
    return {
        "workers": workers, "logs": len(logs), "wall_time_s": wall, "seconds_per_log": wall / len(logs),
        "counts": result.summary["counts"], "errors": [r["error"] for r in logs if r["error"]][:3],
        "reports": sum(bool(r["report"]) for r in logs),
        "worker_peak_rss_bytes": max(peaks) if peaks else None,
        "worker_peak_rss_first_tenth_median": statistics.median(peaks[:tenth]) if peaks else None,
        "worker_peak_rss_last_tenth_median": statistics.median(peaks[-tenth:]) if peaks else None,
        "worker_tree_peak_rss_bytes": sampler.peak,
        "log_seconds_median": statistics.median(r["seconds"] for r in logs if r["seconds"] is not None),
        # the machine may be shared: a load average above the CPU count means other work competed
        "load_average_1min_before_after": [load_before[0], load_after[0]],
        "load_average_5min_after": load_after[1],
    }


def _merge(phases: list[dict[str, Any]]) -> dict[str, Any]:
    """One worker count's figures over its two phases (times summed, peaks maxed)."""
    def top(key: str) -> Any:
        vals = [p[key] for p in phases if p[key] is not None]
        return max(vals) if vals else None

    logs = sum(p["logs"] for p in phases)
    wall = sum(p["wall_time_s"] for p in phases)
    counts: dict[str, int] = {}
    for p in phases:
        for k, v in p["counts"].items():
            counts[k] = counts.get(k, 0) + v
    return {
        "workers": phases[0]["workers"], "logs": logs, "wall_time_s": wall, "seconds_per_log": wall / logs,
        "counts": counts, "errors": [e for p in phases for e in p["errors"]][:3],
        "reports": sum(p["reports"] for p in phases),
        "worker_peak_rss_bytes": top("worker_peak_rss_bytes"),
        "worker_peak_rss_first_tenth_median": phases[0]["worker_peak_rss_first_tenth_median"],
        "worker_peak_rss_last_tenth_median": phases[-1]["worker_peak_rss_last_tenth_median"],
        "worker_tree_peak_rss_bytes": top("worker_tree_peak_rss_bytes"),
        "log_seconds_median": statistics.median(p["log_seconds_median"] for p in phases),
        "load_average_1min_before_after": [phases[0]["load_average_1min_before_after"][0],
                                           phases[-1]["load_average_1min_before_after"][1]],
        "phases": phases,
    }


def run_batch_benchmark(workdir: str | os.PathLike, scale: float = 1.0) -> dict[str, Any]:
    """1 worker vs 2 on the same logs; JSON-able result (module docstring).

    The logs are split in two halves and run in the order 1 worker (half 0), 2 workers
    (half 0), 2 workers (half 1), 1 worker (half 1): on a shared machine this ABBA order
    cancels a steady drift of the other load between the phases.
    """
    work = Path(workdir)
    t0 = time.perf_counter()
    halves = benchmark_logs(work, scale)
    setup = time.perf_counter() - t0
    order = [(1, 0), (2, 0), (2, 1), (1, 1)]
    done = {(w, h): _one(halves[h], work / f"out_{w}w_{h}", w) for w, h in order}
    one = _merge([done[(1, 0)], done[(1, 1)]])
    two = _merge([done[(2, 0)], done[(2, 1)]])
    ratio = one["wall_time_s"] / two["wall_time_s"]
    peaks = [x for x in (one["worker_tree_peak_rss_bytes"], two["worker_tree_peak_rss_bytes"],
                         one["worker_peak_rss_bytes"], two["worker_peak_rss_bytes"]) if x is not None]
    return {
        "logs": one["logs"], "log_duration_s": 10.0, "cpu_count": os.cpu_count(), "setup_s": setup,
        "order": [f"{w} worker(s) on half {h}" for w, h in order],
        "one_worker": one, "two_workers": two, "speedup_2_vs_1": ratio, "target_speedup": TARGET_RATIO,
        "meets_target": ratio >= TARGET_RATIO,
        "rss_bound_bytes": RSS_BOUND, "within_rss_bound": bool(peaks) and max(peaks) <= RSS_BOUND,
    }


def format_benchmark(result: dict[str, Any]) -> str:
    """Human-readable lines."""
    def mib(v: Any) -> str:
        return "-" if v is None else f"{v / 2**20:.0f} MiB"

    lines = [f"{result['logs']} ten-second logs with reports on {result['cpu_count']} CPUs"]
    for key in ("one_worker", "two_workers"):
        r = result[key]
        lines.append(f"  {r['workers']} worker(s): {r['wall_time_s']:.1f} s ({r['seconds_per_log']:.2f} s/log, "
                     f"median log {r['log_seconds_median']:.2f} s); {r['counts']}; peak RSS per worker "
                     f"{mib(r['worker_peak_rss_bytes'])} (process), {mib(r['worker_tree_peak_rss_bytes'])} "
                     f"(with report kernel); per-log peak median first/last tenth "
                     f"{mib(r['worker_peak_rss_first_tenth_median'])} / {mib(r['worker_peak_rss_last_tenth_median'])}; "
                     f"load average (1 min) before/after {r['load_average_1min_before_after'][0]:.1f} / "
                     f"{r['load_average_1min_before_after'][1]:.1f}")
    lines.append(f"  speed-up 2 vs 1 workers: {result['speedup_2_vs_1']:.2f}x (target >= {result['target_speedup']}x: "
                 f"{'met' if result['meets_target'] else 'NOT met'}); RSS bound {mib(result['rss_bound_bytes'])}: "
                 f"{'within' if result['within_rss_bound'] else 'EXCEEDED or unknown'}")
    return "\n".join(lines)
