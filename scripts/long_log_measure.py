"""Measurements of docs/LONG_LOGS.md "Item 6": one long log with its report, and the report's own memory.

    python scripts/long_log_measure.py run LOG OUT
    python scripts/long_log_measure.py report RUN_DIR envelopes|derived

``run``: ``run_log(LOG, OUT, chunk_seconds=60, report=True)`` (= ``run LOG -o OUT --chunk-seconds 60``)
in this interpreter; prints JSON: wall seconds, the report's seconds, CPU of this process and of its
children (the report kernel), this process's peak RSS (VmHWM), warnings, stage timings, load average.
(The children's ``ru_maxrss`` is not the kernel's memory here: it is this process's size when the
kernel was forked, before its exec; use ``report`` for that.)

``report``: renders the report of a copy of ``RUN_DIR`` holding only ``summary.json`` and either
``envelopes.parquet`` (a streamed run's report) or ``derived.parquet`` (every sample, the report of a
short log); the kernel is this interpreter's only child, so ``RUSAGE_CHILDREN``'s ``ru_maxrss`` is the
kernel's peak RSS.  Without the other file the report cannot read it.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import tempfile
import time
from pathlib import Path


def _run(log: Path, out: Path) -> dict:
    from pipeline.run import run_log

    start = time.perf_counter()
    result = run_log(log, out, chunk_seconds=60.0, report=True)
    wall = time.perf_counter() - start
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    hwm = next(line for line in open("/proc/self/status") if line.startswith("VmHWM")).split()[1]
    return {"log": log.name, "run_log_wall_s": wall, "report_s": result.report_seconds,
            "cpu_self_s": me.ru_utime + me.ru_stime, "cpu_children_s": kids.ru_utime + kids.ru_stime,
            "peak_rss_self_mb": int(hwm) / 1024, "status": result.status, "warnings": result.summary["warnings"],
            "timings": result.summary["timings"], "loadavg": os.getloadavg()}


def _report(run_dir: Path, mode: str) -> dict:
    from pipeline.report import render_report

    keep = ["summary.json", "envelopes.parquet" if mode == "envelopes" else "derived.parquet"]
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "run"
        folder.mkdir()
        for name in keep:
            (folder / name).symlink_to((run_dir / name).resolve())
        start = time.perf_counter()
        html = render_report(folder, Path(tmp) / "report.html", timeout=1200)
        wall = time.perf_counter() - start
        kids = resource.getrusage(resource.RUSAGE_CHILDREN)
        return {"run_dir": str(run_dir), "reads": keep[1], "render_wall_s": wall,
                "kernel_cpu_s": kids.ru_utime + kids.ru_stime, "kernel_peak_rss_mb": kids.ru_maxrss / 1024,
                "html_mb": html.stat().st_size / 1e6, "loadavg": os.getloadavg()}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="cmd", required=True)
    one = sub.add_parser("run")
    one.add_argument("log", type=Path)
    one.add_argument("out", type=Path)
    rep = sub.add_parser("report")
    rep.add_argument("run_dir", type=Path)
    rep.add_argument("mode", choices=("envelopes", "derived"))
    args = parser.parse_args(argv)
    result = _run(args.log, args.out) if args.cmd == "run" else _report(args.run_dir, args.mode)
    print(json.dumps(result, indent=1), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
