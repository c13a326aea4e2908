"""Logs for the logformat tests: every channel group, NaN gaps, varied metadata.

(A plain module with a unique name rather than a conftest, so that it does not
collide with other test folders' helpers on sys.path.)"""

from __future__ import annotations

import numpy as np
import pandas as pd

from pipeline.log import Log

START_NS = 1_750_000_000_123_456_789  # an arbitrary epoch instant, not a round number


def make_log(n: int = 200, rate: float = 1000.0, seed: int = 7, start_ns: int | None = START_NS) -> Log:
    """Sensor, truth and estimate channels with gaps; realistic magnitudes (SI)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / rate
    position = 0.05 * np.sin(2 * np.pi * 0.5 * t) + 1e-5 * rng.standard_normal(n)
    pressure = 101325.0 + 4e5 * (0.5 + 0.5 * np.sin(2 * np.pi * 2.0 * t)) + rng.normal(0, 300.0, n)
    data = {
        # deliberately not in CHANNELS order: the files use the canonical order
        "truth/pressure_a": pressure + rng.normal(0, 1.0, n),
        "position": position,
        "acceleration": rng.normal(0, 3.0, n),
        "pressure_a": pressure,
        "valve_area": 1e-6 * np.sin(2 * np.pi * t) + 1e-9 * rng.standard_normal(n),
        "inlet_valve": (rng.random(n) > 0.5).astype(float),
        "truth/temperature_a": 293.15 + rng.normal(0, 2.0, n),
        "truth/mass_flow_inlet": 1e-3 * rng.random(n),
        "estimate/pressure_a": pressure + rng.normal(0, 500.0, n),
    }
    frame = pd.DataFrame(data, index=pd.Index(t, name="time"))
    frame.iloc[5:9, frame.columns.get_loc("pressure_a")] = np.nan  # a gap in one channel
    frame.iloc[::7, frame.columns.get_loc("estimate/pressure_a")] = np.nan  # a slower channel
    frame.iloc[0, frame.columns.get_loc("position")] = -0.0
    metadata = {
        "rig": "festo_slt20",
        "experiment": "unit_test",
        "mode": "sensors",
        "seed": np.int64(seed),  # numpy scalars are accepted and come back as Python numbers
        "duration": n / rate,
        "description": "sine 0.5 Hz, \u00b1 50 mm: with a colon and unicode",
        "software_version": "0.1.0",
        "numeric_string": "42",  # must stay a string
        "flag": True,
        "nothing": None,
        "gains": {"lambda": 30.0, "eta": [1.5, 2.5]},
    }
    if start_ns is not None:
        metadata["start_time_ns"] = start_ns
    return Log(frame, metadata, warnings=["emulated: truth channels present"], completeness="complete")


def expected_metadata(log: Log) -> dict:
    """The metadata as it must come back (numpy scalars as Python numbers)."""
    return {k: (v.item() if isinstance(v, np.generic) else v) for k, v in log.metadata.items()}
