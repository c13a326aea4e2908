"""The benchmark suite behind ``python -m pipeline bench``.

Each area is a module of this package with a ``run_<area>_benchmark(workdir, scale=...)``
function that measures our code beside a baseline in the same run and returns
a JSON-able dict (figures, baselines, ratios).  Speed is only ever judged as a
ratio against a baseline run side by side, never by a timed unit test.
"""

from __future__ import annotations

import importlib
import inspect
import json
import platform
import time
from pathlib import Path
from typing import Any, Callable

from pipeline import __version__

#: area -> (module, function); modules are imported only when their area runs.
AREAS: dict[str, tuple[str, str]] = {
    "ingest_mcap": ("pipeline.bench.ingest_mcap", "run_ingest_mcap_benchmark"),
    "ingest_csv": ("pipeline.bench.ingest_csv", "run_ingest_csv_benchmark"),
    "ingest-formats": ("pipeline.bench.ingest_formats", "run_ingest_formats_benchmark"),
    "differentiate": ("pipeline.bench.differentiate", "run_differentiation_benchmark"),
    "observers": ("pipeline.bench.observers", "run_observer_benchmark"),
    "run": ("pipeline.bench.run", "run_run_benchmark"),
    "report": ("pipeline.bench.report", "run_report_benchmark"),
    "book": ("pipeline.bench.report", "run_book_benchmark"),
    "batch": ("pipeline.bench.batch", "run_batch_benchmark"),
    "scaling": ("pipeline.bench.scaling", "run_scaling_benchmark"),
    "labday": ("pipeline.bench.labday", "run_labday_benchmark"),
    "streaming": ("pipeline.bench.streaming", "run_streaming_benchmark"),
    "logformat": ("pipeline.bench.logformat", "run_logformat_benchmark"),
    "startup": ("pipeline.bench.startup", "run_startup_benchmark"),
}
#: Areas that take tens of minutes (long logs): run only when named, not by a bare ``bench``.
LONG_AREAS = ("scaling", "labday", "streaming")


def available_areas() -> list[str]:
    """Areas whose module is installed (later stages add theirs)."""
    found = []
    for area, (module, _) in AREAS.items():
        try:
            importlib.import_module(module)
        except ModuleNotFoundError:
            continue
        found.append(area)
    return found


def run_suite(workdir: str | Path, areas: list[str] | None = None, scale: float = 1.0,
              progress: Callable[[str, dict[str, Any]], None] | None = None,
              chunk_seconds: float | None = None, repeats: int | None = None) -> dict[str, Any]:
    """Run the named (or all available) areas; returns one JSON-able result.

    ``chunk_seconds`` and ``repeats`` go to the areas that take them (``scaling``: also time the streaming run;
    repeat each log's runs and keep the fastest per stage).
    """
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    chosen = areas or [a for a in available_areas() if a not in LONG_AREAS]
    results: dict[str, Any] = {}
    for area in chosen:
        module_name, func_name = AREAS[area]
        module = importlib.import_module(module_name)
        func = getattr(module, func_name)
        t0 = time.perf_counter()
        area_dir = workdir / area
        area_dir.mkdir(exist_ok=True)
        params = inspect.signature(func).parameters
        extra = {k: v for k, v in (("chunk_seconds", chunk_seconds), ("repeats", repeats))
                 if v is not None and k in params}
        result = func(area_dir, scale=scale, **extra) if "workdir" in params else func(scale=scale, **extra)
        result = dict(result)
        result.setdefault("wall_time_s", time.perf_counter() - t0)
        results[area] = result
        if progress:
            progress(area, result)
    return {
        "software_version": __version__,
        "python": platform.python_version(),
        "machine": platform.machine(),
        "scale": scale,
        "results": results,
    }


def format_area(area: str, result: dict[str, Any]) -> str:
    """Human-readable block for one area (the module's own formatter if it has one)."""
    module = importlib.import_module(AREAS[area][0])
    fmt = getattr(module, "format_benchmark", None)
    if fmt is not None:
        return fmt(result)
    return json.dumps(result, indent=2, default=str)
