"""Shared fixtures of the report tests: real run outputs of a few shipped datasets, made once per session.

``run_output(stem)`` runs :func:`pipeline.run.run_log` on ``datasets/<stem>.mcap`` the first time a test asks
for it (no derived MCAP, no HTML report, energy and force-error observers only: the UKF costs seconds per log
and draws through the same figure code) and returns the run folder; later calls reuse it.
"""

from __future__ import annotations

import inspect
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

DATASETS = Path(__file__).resolve().parents[2] / "datasets"

#: the logs the figure and table tests read: one per case the report must handle.
SERVO_SENSORS = "pneu_sine_2hz_sensors"        # pneumatic servo with transducers (measured + truth)
SERVO_OBSERVER = "pneu_sine_0p5hz_observer"    # observer mode: no measured chamber pressures
CHEMO = "chemo_sine_1hz_sensors"               # Ch. IV: reservoir pressure
SWEEP = "pneu_sweep_observer"                  # frequency response (Bode)
VESSEL = "ch2_vessel_open_1s"                  # Ch. II fixed vessel, valve command
WATER = "ch2_water_calibration"                # Fig. 2-5


@pytest.fixture(scope="session")
def run_output(tmp_path_factory: pytest.TempPathFactory) -> Callable[[str], Path]:
    """``stem -> run folder`` (summary.json + derived.parquet), each log run at most once per session."""
    from pipeline.run import run_log

    kwargs: dict[str, Any] = {"write_mcap": False, "observers": ("energy", "force_error")}
    if "report" in inspect.signature(run_log).parameters:
        kwargs["report"] = False  # these tests check the figure and table functions, not the HTML
    done: dict[str, Path] = {}

    def get(stem: str) -> Path:
        if stem not in done:
            out = tmp_path_factory.mktemp(f"run_{stem}")
            run_log(DATASETS / f"{stem}.mcap", out, **kwargs)
            done[stem] = out
        return done[stem]

    return get


@pytest.fixture(scope="session")
def load_summary(run_output: Callable[[str], Path]) -> Callable[[str], dict]:
    """``stem -> summary.json`` of :func:`run_output` (a fresh dict per call: tests may modify it)."""

    def get(stem: str) -> dict:
        return json.loads((run_output(stem) / "summary.json").read_text(encoding="utf-8"))

    return get
