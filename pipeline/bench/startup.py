"""Benchmark: CLI start-up, each command in a fresh interpreter beside a bare ``python -c pass``.

Figures (median of ``5 * scale`` runs, at least 3, of each command, interleaved so that
machine load hits all alike):

- ``python -c pass``: the interpreter alone (baseline);
- ``python -m pipeline --help``: target <= 0.3 s (and its difference to the baseline);
- a bare record walk of a log with the mcap library (``StreamReader`` over every
  record, chunks decompressed and CRC-checked, payloads not decoded): baseline
  of ``inspect``;
- ``python -m pipeline inspect LOG``: target <= 0.5 s over the reader;
- ``read_log(LOG)`` in a fresh interpreter and warm in this process: what the
  reader itself costs, so that start-up (imports, numba and pint caches) and
  the decoding of the samples are told apart.

The log: the shipped ``pneu_sine_2hz_sensors`` dataset (native v2) tiled to 10
minutes (written once into ``workdir``, zstd level 9 to keep the set-up short).
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

__all__ = ["format_benchmark", "run_startup_benchmark"]

#: The issue's targets [s].
HELP_TARGET = 0.3
INSPECT_OVERHEAD_TARGET = 0.5

_WALK = ("import sys; from mcap.stream_reader import StreamReader\n"
         "with open(sys.argv[1], 'rb') as f:\n"
         "    n = sum(1 for _ in StreamReader(f, validate_crcs=True).records)\n")


def _bench_log(folder: Path) -> Path:
    from pipeline.bench.logformat import _tiled_log
    from pipeline.logformat.derived import write_derived_mcap

    path = folder / "startup_10min_v2.mcap"
    if not path.is_file():
        log = _tiled_log(75)  # 75 x 8 s = 10 min
        cols = {c: log.data[c].to_numpy(dtype=float) for c in log.data.columns}
        write_derived_mcap(cols, log.time, path, log.metadata, prefix="", format_name="pipeline-native-mcap",
                           warnings=log.warnings, completeness=log.completeness)
    return path


def _time(argv: list[str], env: dict[str, str]) -> float:
    start = time.perf_counter()
    proc = subprocess.run(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env, check=False)
    elapsed = time.perf_counter() - start
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(argv)} failed: {proc.stderr.decode(errors='replace')[-300:]}")
    return elapsed


def run_startup_benchmark(workdir: str | os.PathLike, scale: float = 1.0) -> dict[str, Any]:
    folder = Path(workdir)
    log = _bench_log(folder)
    env = dict(os.environ)
    root = str(Path(__file__).resolve().parents[2])
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    py = sys.executable
    commands = {
        "python_pass": [py, "-c", "pass"],
        "pipeline_help": [py, "-m", "pipeline", "--help"],
        "bare_record_walk": [py, "-c", _WALK, str(log)],
        "read_log_cold": [py, "-c", "import sys; from pipeline.ingest import read_log; read_log(sys.argv[1])", str(log)],
        "inspect": [py, "-m", "pipeline", "inspect", str(log)],
    }
    _time(commands["inspect"], env)  # warm-up: numba and pint caches on disk, files in the page cache
    runs: dict[str, list[float]] = {k: [] for k in commands}
    for _ in range(max(3, round(5 * scale))):
        for name, argv in commands.items():
            runs[name].append(_time(argv, env))
    med = {k: statistics.median(v) for k, v in runs.items()}
    from pipeline.ingest import read_log

    read_log(log)  # this process: imports done, numba caches loaded
    start = time.perf_counter()
    read_log(log)
    warm = time.perf_counter() - start
    return {
        "log": f"{log.name} ({log.stat().st_size / 1e6:.1f} MB)",
        "median_s": med,
        "runs_s": runs,
        "help_s": med["pipeline_help"],
        "help_over_python_s": med["pipeline_help"] - med["python_pass"],
        "help_target_s": HELP_TARGET,
        "inspect_over_walk_s": med["inspect"] - med["bare_record_walk"],
        "inspect_over_walk_ratio": med["inspect"] / med["bare_record_walk"],
        "inspect_overhead_target_s": INSPECT_OVERHEAD_TARGET,
        "read_log_warm_s": warm,
        "startup_of_reader_s": med["read_log_cold"] - warm,
        "inspect_over_warm_reader_s": med["inspect"] - warm,
    }


def format_benchmark(result: dict[str, Any]) -> str:
    m = result["median_s"]
    return "\n".join([
        f"log {result['log']}; medians of fresh interpreters",
        f"python -c pass          {m['python_pass']:.3f} s",
        f"pipeline --help         {m['pipeline_help']:.3f} s  (+{result['help_over_python_s']:.3f} s over python; "
        f"target <= {HELP_TARGET} s)",
        f"bare record walk (mcap) {m['bare_record_walk']:.3f} s",
        f"pipeline inspect        {m['inspect']:.3f} s  (+{result['inspect_over_walk_s']:.3f} s, "
        f"{result['inspect_over_walk_ratio']:.2f}x the walk; target <= +{INSPECT_OVERHEAD_TARGET} s)",
        f"read_log, fresh process  {m['read_log_cold']:.3f} s; warm in this process {result['read_log_warm_s']:.3f} s: "
        f"start-up of the reader +{result['startup_of_reader_s']:.3f} s, inspect over the warm reader "
        f"+{result['inspect_over_warm_reader_s']:.3f} s",
    ])
