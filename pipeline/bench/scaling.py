"""Benchmark: how ``run`` scales with the log's length (``python -m pipeline bench scaling``).

Logs of 10, 20, 40 and 80 minutes (times ``scale``) of the 2 Hz pneumatic sine
(``pneu_sine_2hz_sensors``), built by tiling one emulated segment
(:mod:`pipeline.bench.longlog`), each through :func:`pipeline.run.run_log`
(defaults, no report) in a fresh interpreter, one after the other.  For each
stage of the summary's ``timings`` the time per sample, and the exponent ``b``
of ``time = a * samples**b`` fitted by least squares on the logs; linear cost
is ``b = 1`` (the issue asks ``b <= 1.1`` for every stage).  Stages under
10 ms on the longest log are reported but not fitted (their exponent is
timer noise).  Each run's peak RSS (``ru_maxrss`` of the child) is reported
beside it: whole-log processing grows with the log, chunked processing
(``run_log(chunk_seconds=...)``) does not.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.bench.longlog import tiled_log

EXPERIMENT = "pneu_sine_2hz_sensors"
#: Log lengths [min] at scale 1.
MINUTES = (10, 20, 40, 80)
#: The issue's bound on every stage's exponent.
MAX_EXPONENT = 1.1
#: Stages shorter than this on the longest log are not fitted [s].
MIN_FIT_SECONDS = 0.01


def run_child(path: Path, out: Path, options: dict[str, Any] | None = None, timeout: float = 7200) -> dict[str, Any]:
    """``run_log(path, out, **options)`` in a fresh interpreter: wall and CPU seconds, stage timings, peak RSS,
    the derived files' sizes (``output_bytes``)."""
    code = ("import json, resource, time; t = time.perf_counter(); from pipeline.run import run_log; "
            f"r = run_log({str(path)!r}, {str(out)!r}, **{options or {}!r}); "
            "print(json.dumps({'seconds': time.perf_counter() - t, 'timings': r.summary['timings'], "
            "'output_bytes': {k: p.stat().st_size for k, p in r.paths.items() if k.startswith('derived')}, "
            "'status': r.status, 'peak_rss_bytes': resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024, "
            "'cpu_seconds': sum(resource.getrusage(resource.RUSAGE_SELF)[:2]), "
            "'streaming_fallback': [w for w in r.summary.get('warnings', []) if w.startswith('streaming: not used')]}))")
    env = dict(os.environ)
    root = str(Path(__file__).resolve().parents[2])
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=False,
                          timeout=timeout)
    if proc.returncode != 0:
        return {"error": (proc.stderr.strip().splitlines() or ["failed"])[-1]}
    return json.loads(proc.stdout.strip().splitlines()[-1])


def fit_exponent(samples: list[float], seconds: list[float]) -> float | None:
    """Least-squares slope of log(seconds) on log(samples); None with fewer than 2 positive points."""
    pts = [(math.log(n), math.log(s)) for n, s in zip(samples, seconds) if n > 0 and s and s > 0]
    if len(pts) < 2:
        return None
    x, y = np.array(pts).T
    return float(np.polyfit(x, y, 1)[0])


def run_scaling_benchmark(workdir: str | os.PathLike, scale: float = 1.0,
                          options: dict[str, Any] | None = None) -> dict[str, Any]:
    """Run the scaling benchmark (module docstring); a JSON-ready dict."""
    folder = Path(workdir)
    options = {"report": False, **(options or {})}
    runs = []
    for minutes in MINUTES:
        duration = round(60.0 * minutes * float(scale), 3)
        path, setup = tiled_log(folder, EXPERIMENT, duration)
        r = run_child(path, folder / "out", options)
        runs.append({"minutes": minutes * float(scale), "samples": int(round(duration * 1000)) + 1,
                     "input_bytes": path.stat().st_size, "setup_seconds": setup, **r})
    ok = [r for r in runs if "timings" in r]
    stages = list(dict.fromkeys(k for r in ok for k in r["timings"]))
    table = {}
    for stage in stages + ["total"]:
        secs = [r["seconds"] if stage == "total" else r["timings"].get(stage, 0.0) for r in ok]
        n = [r["samples"] for r in ok]
        fitted = bool(secs) and max(secs) >= MIN_FIT_SECONDS
        table[stage] = {"seconds": secs, "us_per_sample": [1e6 * s / k for s, k in zip(secs, n)],
                        "exponent": fit_exponent(n, secs) if fitted else None}
    exps = [v["exponent"] for v in table.values() if v["exponent"] is not None]
    return {"benchmark": "run_scaling", "experiment": EXPERIMENT, "options": options, "runs": runs,
            "stages": table, "max_exponent": max(exps) if exps else None,
            "meets_target": bool(exps) and max(exps) <= MAX_EXPONENT and len(ok) == len(runs),
            "target_exponent": MAX_EXPONENT, "scale": float(scale)}


def format_benchmark(result: dict[str, Any]) -> str:
    """The table: one row per stage, time per sample per log and the fitted exponent."""
    runs = [r for r in result["runs"] if "timings" in r]
    head = f"{'stage':16s}" + "".join(f"{r['minutes']:>9.3g} min" for r in runs) + "   exponent"
    lines = [f"run on tiled {result['experiment']} logs: microseconds per sample", head]
    for stage, row in result["stages"].items():
        exp = row["exponent"]
        lines.append(f"{stage:16s}" + "".join(f"{u:>13.3f}" for u in row["us_per_sample"])
                     + (f"   {exp:8.3f}" if exp is not None else "   (too short)"))
    lines.append(f"{'peak RSS [MB]':16s}" + "".join(f"{r['peak_rss_bytes'] / 1e6:>13.0f}" for r in runs))
    lines.append(f"{'wall [s]':16s}" + "".join(f"{r['seconds']:>13.1f}" for r in runs))
    for r in result["runs"]:
        if "error" in r:
            lines.append(f"{r['minutes']:g} min: ERROR {r['error']}")
    lines.append(f"largest exponent {result['max_exponent']} (target <= {result['target_exponent']}): "
                 f"{'met' if result['meets_target'] else 'NOT met'}")
    return "\n".join(lines)


__all__ = ["run_scaling_benchmark", "fit_exponent", "format_benchmark"]
