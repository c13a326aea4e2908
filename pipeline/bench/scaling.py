"""Benchmark: how ``run`` scales with the log's length (``python -m pipeline bench scaling``).

Logs of 10, 20, 40 and 80 minutes (times ``scale``) of the 2 Hz pneumatic sine
(``pneu_sine_2hz_sensors``), built by tiling one emulated segment
(:mod:`pipeline.bench.longlog`), each through :func:`pipeline.run.run_log`
(defaults, no report) in a fresh interpreter, one after the other.  For each
stage of the summary's ``timings`` the CPU time per sample (``timings["cpu"]``:
``time.process_time()`` over the stage, user + system of the whole process, so
pyarrow's and the writers' threads count) and the exponent ``b`` of
``time = a * samples**b`` fitted by least squares on the logs, on CPU seconds
and, beside it, on wall seconds; linear cost is ``b = 1`` (the issue asks
``b <= 1.1`` for every stage; judged on CPU seconds, which other jobs on a
shared machine inflate far less than wall seconds).  Stages under 10 ms on
every log are reported but not fitted (their exponent is timer noise).  Each
run's peak RSS (``ru_maxrss`` of the child) and the load average before and
after it are reported beside it.  ``chunk_seconds``: the streaming run
(``run_log(chunk_seconds=...)``) on each log too, right after its whole-log run;
its CPU seconds are split into ``scan`` and ``windows`` (the window pass, every
stage and writer together) only.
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


def stage_table(runs: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per stage (``timings`` keys, and ``total``) the CPU and wall seconds of each run, CPU microseconds per
    sample and the fitted exponents ``cpu_exponent`` (on CPU seconds, ``timings["cpu"]``) and ``exponent``
    (on wall seconds); a stage under :data:`MIN_FIT_SECONDS` on every run is not fitted (None).

    ``total``: the child's CPU (``cpu_seconds``: rusage user + system, imports included) and wall seconds.
    A stage with CPU seconds but no wall key of its own (the streaming run's ``windows``) has wall None.
    """
    ok = [r for r in runs if "timings" in r]
    n = [r["samples"] for r in ok]
    cpu_of = [r["timings"].get("cpu", {}) for r in ok]
    wall_stages = [k for r in ok for k, v in r["timings"].items() if isinstance(v, (int, float))]
    stages = list(dict.fromkeys(wall_stages + [k for c in cpu_of for k in c]))
    table: dict[str, dict[str, Any]] = {}

    def fit(secs: list[float | None]) -> float | None:
        if not secs or any(s is None for s in secs) or max(secs) < MIN_FIT_SECONDS:
            return None
        return fit_exponent(n, secs)

    for stage in stages + ["total"]:
        if stage == "total":
            cpu = [r.get("cpu_seconds") for r in ok]
            wall = [r.get("seconds") for r in ok]
        else:
            cpu = [c.get(stage) for c in cpu_of]
            wall = [r["timings"].get(stage) for r in ok]
            wall = [w if isinstance(w, (int, float)) else None for w in wall]
        table[stage] = {"cpu_seconds": cpu, "seconds": wall,
                        "cpu_us_per_sample": [None if s is None else 1e6 * s / k for s, k in zip(cpu, n)],
                        "us_per_sample": [None if s is None else 1e6 * s / k for s, k in zip(wall, n)],
                        "cpu_exponent": fit(cpu), "exponent": fit(wall)}
    return table


def fastest(repeats: list[dict[str, Any]]) -> dict[str, Any]:
    """One log's repeated runs as one: each stage's (and the child's) smallest CPU and wall seconds, the largest
    peak RSS; the repeats themselves under ``repeats``.  The minimum is the least disturbed by other jobs."""
    ok = [r for r in repeats if "timings" in r]
    if not ok:
        return {**repeats[0], "repeats": repeats}
    wall = {k: min(r["timings"][k] for r in ok) for k, v in ok[0]["timings"].items() if isinstance(v, (int, float))
            and all(isinstance(r["timings"].get(k), (int, float)) for r in ok)}
    cpu = {k: min(r["timings"]["cpu"][k] for r in ok) for k in ok[0]["timings"].get("cpu", {})
           if all(k in r["timings"].get("cpu", {}) for r in ok)}
    return {**ok[0], "timings": {**wall, "cpu": cpu}, "seconds": min(r["seconds"] for r in ok),
            "cpu_seconds": min(r["cpu_seconds"] for r in ok), "peak_rss_bytes": max(r["peak_rss_bytes"] for r in ok),
            "load_average_before": ok[0].get("load_average_before"),
            "load_average_after": ok[-1].get("load_average_after"), "repeats": repeats}


def _judged(table: dict[str, dict[str, Any]], runs: list[dict[str, Any]]) -> dict[str, Any]:
    """The largest CPU exponent (the target's measure) and the largest wall exponent of one path."""
    cpu = [v["cpu_exponent"] for v in table.values() if v["cpu_exponent"] is not None]
    wall = [v["exponent"] for v in table.values() if v["exponent"] is not None]
    return {"max_cpu_exponent": max(cpu) if cpu else None, "max_exponent": max(wall) if wall else None,
            "meets_target": bool(cpu) and max(cpu) <= MAX_EXPONENT and all("timings" in r for r in runs)}


def run_scaling_benchmark(workdir: str | os.PathLike, scale: float = 1.0,
                          options: dict[str, Any] | None = None,
                          chunk_seconds: float | None = None, repeats: int = 1) -> dict[str, Any]:
    """Run the scaling benchmark (module docstring); a JSON-ready dict.

    ``chunk_seconds``: also run the streaming path (``run_log(chunk_seconds=...)``) on each log, right after
    its whole-log run (interleaved, so both see the same machine load); its table is under ``streaming``.
    ``repeats``: each log's runs repeated (interleaved) and the fastest of each stage kept (:func:`fastest`).
    """
    folder = Path(workdir)
    options = {"report": False, **(options or {})}
    paths: dict[str, list[dict[str, Any]]] = {"whole": [], "streaming": []}
    plan = [("whole", options)] + ([("streaming", {**options, "chunk_seconds": float(chunk_seconds)})]
                                   if chunk_seconds else [])
    for minutes in MINUTES:
        duration = round(60.0 * minutes * float(scale), 3)
        path, setup = tiled_log(folder, EXPERIMENT, duration)
        tries: dict[str, list[dict[str, Any]]] = {name: [] for name, _ in plan}
        for _ in range(max(1, int(repeats))):
            for name, opts in plan:
                load = os.getloadavg()
                r = run_child(path, folder / "out", opts)
                tries[name].append({"minutes": minutes * float(scale), "samples": int(round(duration * 1000)) + 1,
                                    "input_bytes": path.stat().st_size, "setup_seconds": setup,
                                    "load_average_before": load, "load_average_after": os.getloadavg(), **r})
        for name, runs_of_log in tries.items():
            paths[name].append(fastest(runs_of_log) if len(runs_of_log) > 1 else runs_of_log[0])
    runs = paths["whole"]
    table = stage_table(runs)
    out = {"benchmark": "run_scaling", "experiment": EXPERIMENT, "options": options, "runs": runs,
           "stages": table, **_judged(table, runs), "target_exponent": MAX_EXPONENT, "scale": float(scale),
           "repeats": max(1, int(repeats))}
    if chunk_seconds:
        st = stage_table(paths["streaming"])
        out["streaming"] = {"chunk_seconds": float(chunk_seconds), "runs": paths["streaming"], "stages": st,
                            **_judged(st, paths["streaming"])}
    return out


def _format_path(title: str, runs: list[dict[str, Any]], table: dict[str, dict[str, Any]],
                 judged: dict[str, Any]) -> list[str]:
    ok = [r for r in runs if "timings" in r]
    head = (f"{'stage':16s}" + "".join(f"{r['minutes']:>9.3g} min" for r in ok)
            + "   b (CPU)   b (wall)")
    lines = [f"{title}: CPU microseconds per sample (process user+sys, threads included)", head]

    def num(x: float | None, fmt: str) -> str:
        return format(x, fmt) if x is not None else " " * (len(format(0.0, fmt)) - 1) + "-"

    for stage, row in table.items():
        cpu_b, wall_b = row["cpu_exponent"], row["exponent"]
        lines.append(f"{stage:16s}" + "".join(num(u, ">13.3f") for u in row["cpu_us_per_sample"])
                     + ("   (too short)" if cpu_b is None and wall_b is None else
                        f"  {num(cpu_b, '8.3f')}  {num(wall_b, '9.3f')}"))
    lines.append(f"{'peak RSS [MB]':16s}" + "".join(f"{r['peak_rss_bytes'] / 1e6:>13.0f}" for r in ok))
    lines.append(f"{'CPU [s]':16s}" + "".join(f"{r['cpu_seconds']:>13.1f}" for r in ok))
    lines.append(f"{'wall [s]':16s}" + "".join(f"{r['seconds']:>13.1f}" for r in ok))
    lines.append(f"{'load avg':16s}" + "".join(f"{r['load_average_before'][0]:>6.1f}->{r['load_average_after'][0]:<6.1f}"
                                              for r in ok if "load_average_before" in r))
    for r in runs:
        if "error" in r:
            lines.append(f"{r['minutes']:g} min: ERROR {r['error']}")
        elif r.get("streaming_fallback"):
            lines.append(f"{r['minutes']:g} min: FELL BACK to whole-log: {r['streaming_fallback'][0]}")
    lines.append(f"largest CPU exponent {judged['max_cpu_exponent']} (target <= {MAX_EXPONENT}): "
                 f"{'met' if judged['meets_target'] else 'NOT met'}; largest wall exponent {judged['max_exponent']}")
    return lines


def format_benchmark(result: dict[str, Any]) -> str:
    """The tables: one row per stage, CPU time per sample per log and the fitted exponents (CPU, wall)."""
    lines = _format_path(f"run on tiled {result['experiment']} logs (whole-log)", result["runs"], result["stages"],
                         result)
    if "streaming" in result:
        s = result["streaming"]
        lines += [""] + _format_path(f"streaming run (--chunk-seconds {s['chunk_seconds']:g})", s["runs"],
                                     s["stages"], s)
    return "\n".join(lines)


__all__ = ["run_scaling_benchmark", "fit_exponent", "stage_table", "fastest", "format_benchmark"]
