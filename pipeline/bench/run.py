"""Benchmark: ``run`` end to end on a 10-minute, 1 kHz pneumatic log (the issue's target: under 15 s).

The log: the catalogue's ``pneu_sine_2hz_sensors`` experiment (Ch. III, 2 Hz
sine, pressure sensors) simulated by the emulator with its duration
overridden to ``600 * scale`` s (``dataclasses.replace`` of the frozen
:class:`~pipeline.emulate.experiment.Experiment`), written as a native MCAP
(the datasets' decimals, native v2, by :func:`pipeline.logformat.derived.write_derived_mcap` with no topic
prefix: the emulator's ``write_mcap`` needs ~4 us per message, 100 s for
this file).  The file is cached in ``workdir`` under a name carrying the
duration and the software version, so repeated benchmarks skip the ~2 min of
simulation; the set-up time is reported separately and not counted.

Timed: :func:`pipeline.run.run_log` on that file with the defaults (the UKF
skips itself above 20 000 samples and records why), everything it writes
included (summary.json, derived.parquet, derived.mcap), no report.  Best of
``repeats`` runs in this process after one warm-up run on a short log (so that
numba's on-disk caches are loaded, as in a long-lived process), plus one run
in a fresh interpreter (``cold``: imports and cache loading included), each
with its per-stage timings from the summary.
"""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from pipeline import __version__

__all__ = ["run_run_benchmark", "benchmark_log"]

#: 10 minutes.
FULL_DURATION = 600.0
#: The issue's target [s].
TARGET_SECONDS = 15.0
EXPERIMENT = "pneu_sine_2hz_sensors"


def benchmark_log(workdir: str | os.PathLike, scale: float = 1.0) -> tuple[Path, float]:
    """(path of the cached benchmark log, seconds spent creating it now; 0 if it was cached)."""
    from pipeline.emulate.catalogue import find, simulate
    from pipeline.logformat.derived import write_derived_mcap

    duration = round(FULL_DURATION * float(scale), 3)
    folder = Path(workdir)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"bench_{EXPERIMENT}_{duration:g}s_v{__version__}.mcap"
    if path.is_file():
        return path, 0.0
    start = time.perf_counter()
    exp = dataclasses.replace(find(EXPERIMENT), duration=duration)
    log = simulate(exp)
    cols = {c: log.data[c].to_numpy(dtype=float) for c in log.data.columns}
    write_derived_mcap(cols, log.time, path, log.metadata, prefix="", format_name="pipeline-native-mcap",
                       warnings=log.warnings, completeness=log.completeness)
    return path, time.perf_counter() - start


def _warm_up(workdir: Path) -> None:
    from pipeline.run import run_log

    short, _ = benchmark_log(workdir, scale=5.0 / FULL_DURATION)
    run_log(short, workdir / "warmup_out", ukf_max_samples=0, report=False)


def _cold_run(path: Path, out: Path) -> dict[str, Any]:
    code = ("import json, sys, time; t = time.perf_counter(); from pipeline.run import run_log; "
            f"r = run_log({str(path)!r}, {str(out)!r}, report=False); "
            "print(json.dumps({'seconds': time.perf_counter() - t, 'timings': r.summary['timings']}))")
    env = dict(os.environ)
    root = str(Path(__file__).resolve().parents[2])
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=False)
    if proc.returncode not in (0,):
        return {"error": proc.stderr.strip().splitlines()[-1:] or ["failed"]}
    return json.loads(proc.stdout.strip().splitlines()[-1])


def run_run_benchmark(workdir: str | os.PathLike, scale: float = 1.0, repeats: int = 2,
                      cold: bool = True) -> dict[str, Any]:
    """Time ``run_log`` on the benchmark log (module docstring).  Returns a JSON-ready dict."""
    from pipeline.run import run_log

    folder = Path(workdir)
    path, setup = benchmark_log(folder, scale)
    _warm_up(folder)
    runs = []
    result = None
    for i in range(max(1, int(repeats))):
        start = time.perf_counter()
        result = run_log(path, folder / "run_out", report=False)
        runs.append({"seconds": time.perf_counter() - start, "timings": result.summary["timings"]})
    best = min(runs, key=lambda r: r["seconds"])
    target = TARGET_SECONDS * float(scale)
    out: dict[str, Any] = {
        "benchmark": "run_end_to_end",
        "log": {"file": path.name, "experiment": EXPERIMENT, "duration_s": FULL_DURATION * float(scale),
                "samples": int(round(FULL_DURATION * float(scale) * 1000)) + 1, "bytes": path.stat().st_size,
                "setup_seconds": setup},
        "warm_seconds": best["seconds"],
        "warm_stage_seconds": best["timings"],
        "runs": runs,
        "target_seconds": target,
        "meets_target": best["seconds"] < target,
        "status": result.status if result else None,
        "skipped_observers": result.summary["metrics"].get("observers_skipped", {}) if result else {},
        "scale": float(scale),
    }
    if cold:
        c = _cold_run(path, folder / "run_out_cold")
        out["cold"] = c
        if "seconds" in c:
            out["cold_meets_target"] = c["seconds"] < target
    return out
