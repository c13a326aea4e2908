"""Benchmarks: the per-log HTML report (area ``report``) and the whole figure book (area ``book``).

``report`` — render time of one per-log report, kernel start included: for each of a few shipped
datasets of different kinds and for the 10-minute benchmark log of the ``run`` area
(:func:`pipeline.bench.run.benchmark_log`, cached in the ``run`` area's folder so that both areas share
the ~2 min simulation), ``run_log(..., report=False)`` is run once untimed, then
:func:`pipeline.report.render.render_report` on its output is timed (a fresh kernel each time, as in
``run``).  The baseline, measured in the same run: an empty notebook through the same path
(:func:`~pipeline.report.render.render_notebook`: nbclient, a fresh kernel, nbconvert's HTMLExporter with
our offline template), the fixed cost of any report.  One untimed warm-up render first, so that the
nbconvert/jinja imports of this process are not charged to whichever render comes first.  Figures:
seconds (limit: the issue's 6 s per report) and report.html size (limit 5 MB for the 10-minute log),
each with its ratio to the baseline.

``book`` — wall time of :func:`pipeline.book.reproduce` on all shipped datasets with 2 workers (limit
180 s), with the per-stage split the book result carries, beside the ideal parallel time of the same
runs (the per-run seconds the book recorded, summed and divided by the workers, or the longest run if
that is longer).

``scale`` < 1 shortens the 10-minute log to ``600 * scale`` s and (``book``) restricts the book to one
family; limits are judged only at scale 1.  Timings are wall clock on a shared 2-core machine: the load
average is recorded beside them.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any, Sequence

from pipeline.bench.run import FULL_DURATION, benchmark_log

__all__ = ["run_report_benchmark", "run_book_benchmark", "format_benchmark", "REPORT_DATASETS"]

#: One shipped dataset per experiment kind (the sweep for the Bode figure).
REPORT_DATASETS: tuple[str, ...] = (
    "pneu_sine_2hz_sensors.mcap",     # pneumatic_servo: observers, tracking, replay
    "pneu_sweep_observer.mcap",       # pneumatic_servo sweep: Bode plot, 30 s
    "chemo_sine_1hz_sensors.mcap",    # chemofluidic_servo: reservoir pressure
    "ch2_vessel_open_1s.mcap",        # fixed_vessel
    "ch2_cyl_1in_pulses.mcap",        # held_cylinder
    "ch2_water_calibration.mcap",     # water_calibration, 100 s
)
#: The issue's limits.
REPORT_SECONDS_LIMIT = 6.0
REPORT_BYTES_LIMIT = 5_000_000
BOOK_SECONDS_LIMIT = 180.0
BOOK_WORKERS = 2


def _repo_datasets() -> Path:
    return Path(__file__).resolve().parents[2] / "datasets"


def _load() -> float | None:
    return os.getloadavg()[0] if hasattr(os, "getloadavg") else None


def _empty_notebook(folder: Path) -> Path:
    """An empty notebook (no cells; the parameters cell is injected) written once into ``folder``."""
    import nbformat

    path = folder / "empty.ipynb"
    if not path.is_file():
        nb = nbformat.v4.new_notebook()
        nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
        nbformat.write(nb, path)
    return path


def _time_baseline(folder: Path, repeats: int) -> list[float]:
    from pipeline.report.render import render_notebook

    template = _empty_notebook(folder)
    seconds = []
    for i in range(repeats):
        start = time.perf_counter()
        render_notebook(template, {"run_dir": str(folder)}, folder / "empty.html", title="empty")
        seconds.append(time.perf_counter() - start)
    return seconds


def _figure(name: str, value: float, baseline: float, unit: str, limit: float | None) -> dict[str, Any]:
    return {"name": name, "value": value, "baseline": baseline, "baseline_name": "empty notebook",
            "unit": unit, "ratio": value / baseline if baseline else None, "limit": None,
            "absolute_limit": limit, "ok": None if limit is None else bool(value < limit)}


def _render_one(log: Path, out: Path) -> dict[str, Any]:
    from pipeline.report.render import render_report
    from pipeline.run import run_log

    start = time.perf_counter()
    result = run_log(log, out, report=False)
    run_seconds = time.perf_counter() - start
    start = time.perf_counter()
    html = render_report(out, out / "report.html")
    seconds = time.perf_counter() - start
    experiment = result.summary.get("experiment") or {}
    return {"log": log.name, "kind": experiment.get("kind"), "samples": result.summary.get("samples"),
            "run_seconds_untimed": run_seconds, "render_seconds": seconds, "html_bytes": html.stat().st_size}


def run_report_benchmark(workdir: str | os.PathLike, scale: float = 1.0,
                         datasets: Sequence[str] | None = None, datasets_dir: str | os.PathLike | None = None,
                         log_cache: str | os.PathLike | None = None, baseline_repeats: int = 2,
                         warmup: bool = True) -> dict[str, Any]:
    """Per-log report render time and size beside an empty notebook's (module docstring); JSON-ready.

    Args:
        workdir: scratch folder (run outputs, the empty notebook).
        scale: the long log lasts ``600 * scale`` s; limits are judged at scale 1 only.
        datasets: shipped dataset file names (default :data:`REPORT_DATASETS`).
        datasets_dir: where they are (default: the repository's datasets/).
        log_cache: folder caching the long log (default: the ``run`` area's folder beside ``workdir``).
        baseline_repeats: empty-notebook renders; the best is the baseline.
        warmup: one untimed render first (False only to save time in tests).
    """
    from pipeline.report.render import render_notebook

    folder = Path(workdir)
    folder.mkdir(parents=True, exist_ok=True)
    source = Path(datasets_dir) if datasets_dir is not None else _repo_datasets()
    cache = Path(log_cache) if log_cache is not None else folder.parent / "run"
    long_log, setup = benchmark_log(cache, scale)
    load_before = _load()
    # warm-up (untimed): this process's nbconvert / jinja imports and template compilation
    if warmup:
        render_notebook(_empty_notebook(folder), {}, folder / "warmup.html", title="warm-up")
    baseline_runs = _time_baseline(folder, max(1, int(baseline_repeats)))
    baseline = min(baseline_runs)
    baseline_bytes = (folder / "empty.html").stat().st_size
    judged = float(scale) == 1.0
    reports = []
    figures = []
    for name in (tuple(datasets) if datasets is not None else REPORT_DATASETS):
        one = _render_one(source / name, folder / "runs" / Path(name).stem)
        reports.append(one)
        figures.append(_figure(f"report {one['log']} ({one['kind']})", one["render_seconds"], baseline, "s",
                               REPORT_SECONDS_LIMIT))
    long = _render_one(long_log, folder / "runs" / "long_log")
    long["duration_s"] = FULL_DURATION * float(scale)
    reports.append(long)
    label = f"report {long['duration_s']:g} s log"
    figures.append(_figure(label, long["render_seconds"], baseline, "s", REPORT_SECONDS_LIMIT if judged else None))
    figures.append(_figure(f"{label} report.html size", float(long["html_bytes"]), float(baseline_bytes), "B",
                           REPORT_BYTES_LIMIT if judged else None))
    return {
        "benchmark": "report_render",
        "baseline_seconds": baseline,
        "baseline_runs": baseline_runs,
        "baseline_html_bytes": baseline_bytes,
        "reports": reports,
        "figures": figures,
        "long_log": {"file": long_log.name, "setup_seconds": setup},
        "all_ok": all(f["ok"] is not False for f in figures),
        "load_average_1min": [load_before, _load()],
        "cpu_count": os.cpu_count(),
        "scale": float(scale),
    }


def _book_stages(result: Any) -> tuple[dict[str, float], list[float]]:
    """(per-stage seconds, per-run seconds) from a BookResult, whatever of them it carries."""
    stages: dict[str, float] = {}
    for attr in ("timings", "stage_seconds", "stages"):
        value = getattr(result, attr, None)
        if isinstance(value, dict):
            stages = {str(k): float(v) for k, v in value.items() if isinstance(v, (int, float))}
            break
    per_run: list[float] = []
    for attr in ("runs", "run_results"):
        value = getattr(result, attr, None)
        if isinstance(value, (list, tuple, dict)):
            items = value.values() if isinstance(value, dict) else value
            for item in items:
                s = item.get("seconds") if isinstance(item, dict) else getattr(item, "seconds", None)
                if isinstance(s, (int, float)):
                    per_run.append(float(s))
            break
    return stages, per_run


def run_book_benchmark(workdir: str | os.PathLike, scale: float = 1.0,
                       datasets_dir: str | os.PathLike | None = None,
                       families: Sequence[str] | None = None, workers: int = BOOK_WORKERS) -> dict[str, Any]:
    """Wall time of the whole figure book with ``workers`` processes (module docstring); JSON-ready.

    Args:
        workdir: the book is written to ``workdir/book``.
        scale: below 1, only ``families`` (default: the first family of the claims) are built.
        datasets_dir: the shipped datasets (default: the repository's datasets/).
        families: restrict the book (tests); None with scale 1 builds every family.
        workers: process-pool size.
    """
    from pipeline.book import reproduce

    folder = Path(workdir)
    folder.mkdir(parents=True, exist_ok=True)
    source = Path(datasets_dir) if datasets_dir is not None else _repo_datasets()
    chosen = list(families) if families is not None else None
    if chosen is None and float(scale) < 1.0:
        chosen = [_first_family()]
    load_before = _load()
    start = time.perf_counter()
    result = reproduce(folder / "book", source, workers=workers, families=chosen)
    seconds = time.perf_counter() - start
    stages, per_run = _book_stages(result)
    # lower bound of the parallel time of these runs: perfect sharing, but no run split across workers
    ideal = max(sum(per_run) / max(1, workers), max(per_run)) if per_run else None
    judged = chosen is None
    figure = {"name": f"book, {'all families' if judged else ','.join(chosen)}, {workers} workers",
              "value": seconds, "baseline": ideal, "baseline_name": "ideal parallel runs", "unit": "s",
              "ratio": seconds / ideal if ideal else None, "limit": None,
              "absolute_limit": BOOK_SECONDS_LIMIT if judged else None,
              "ok": bool(seconds < BOOK_SECONDS_LIMIT) if judged else None}
    return {
        "benchmark": "book_reproduce",
        "seconds": seconds,
        "families": chosen or "all",
        "workers": workers,
        "runs": len(per_run),
        "run_seconds_total": sum(per_run) if per_run else None,
        "stage_seconds": stages,
        "figures": [figure],
        "all_ok": figure["ok"] is not False,
        "load_average_1min": [load_before, _load()],
        "cpu_count": os.cpu_count(),
        "scale": float(scale),
    }


def _first_family() -> str:
    from pipeline.book import claims

    return claims.family_ids()[0]


def format_benchmark(result: dict[str, Any]) -> str:
    """One line per figure, beside its baseline from the same run (both areas)."""
    if result.get("benchmark") == "book_reproduce":
        head = [f"figure book: {result['runs']} runs, families {result['families']}, {result['workers']} workers"]
        if result.get("stage_seconds"):
            head.append("  stages: " + ", ".join(f"{k} {v:.1f} s" for k, v in result["stage_seconds"].items()))
    else:
        head = [f"per-log report render (kernel start included); baseline: empty notebook "
                f"{result['baseline_seconds']:.2f} s (best of {len(result['baseline_runs'])}), "
                f"{result['baseline_html_bytes'] / 1e6:.2f} MB"]
    lines = list(head)
    for fig in result["figures"]:
        value, base = fig["value"], fig["baseline"]
        if fig["unit"] == "B":
            text = f"{value / 1e6:8.2f} MB  vs {fig['baseline_name']} {base / 1e6:.2f} MB"
            limit = f"limit {fig['absolute_limit'] / 1e6:.3g} MB" if fig["absolute_limit"] is not None else ""
        else:
            base_text = "n/a" if base is None else f"{base:.2f} s"
            text = f"{value:8.2f} s   vs {fig['baseline_name']} {base_text}"
            limit = f"limit {fig['absolute_limit']:.3g} s" if fig["absolute_limit"] is not None else ""
        ratio = "" if fig["ratio"] is None else f"  ratio {fig['ratio']:.2f}"
        verdict = "" if fig["ok"] is None else f"  ({limit}: {'ok' if fig['ok'] else 'OVER'})"
        lines.append(f"  {fig['name']:58s} {text}{ratio}{verdict}")
    load = [f"{x:.1f}" for x in result.get("load_average_1min") or [] if x is not None]
    lines.append(f"  load average (1 min) {' -> '.join(load) or 'n/a'} on {result.get('cpu_count')} CPUs")
    return "\n".join(lines)
