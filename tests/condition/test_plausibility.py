"""condition/plausibility.py: impossible samples flagged with time ranges, masked, empty channels dropped."""

from __future__ import annotations

import numpy as np
import pandas as pd

from pipeline.condition.plausibility import pressure_ceiling, reasons, screen
from pipeline.log import Log
from pipeline.physics.params import load_rig

RIG = load_rig("festo_slt20")  # supply 620 kPa gauge, stroke 150 mm


def _log(**columns):
    t = np.arange(10) / 10.0
    return Log(pd.DataFrame(columns, index=pd.Index(t, name="time")), {"source_file": "x.csv"})


def test_ceiling_is_one_and_a_half_supply():
    assert pressure_ceiling(RIG) == 1.5 * (620e3 + 101325.0)


def test_spike_negative_pressure_stroke_and_empty_channel():
    pa = np.full(10, 3e5)
    pa[2] = 1e308
    pb = np.full(10, 2e5)
    pb[5:7] = -254e3
    x = np.full(10, 0.05)
    x[9] = 0.30  # 150 mm beyond the stroke (margin 37.5 mm)
    log, flags = screen(_log(pressure_a=pa, pressure_b=pb, position=x, pressure_supply=np.full(10, np.nan)), RIG)
    assert flags["pressure_a"]["ranges"] == [[0.2, 0.2]] and "|value| > 1e+12" in flags["pressure_a"]["reason"]
    assert flags["pressure_b"]["ranges"] == [[0.5, 0.6]] and "absolute pressure <= 0" in flags["pressure_b"]["reason"]
    assert flags["position"]["samples"] == 1 and "outside the stroke" in flags["position"]["reason"]
    assert flags["pressure_supply"]["reason"].startswith("no samples")
    assert np.isnan(log.channel("pressure_a")[2]) and np.isfinite(log.channel("pressure_a")[3])
    assert not log.has("pressure_supply")
    assert "t = 0.500-0.600 s" in reasons(flags)["pressure_b"]
    assert sum(w.startswith("plausibility:") for w in log.warnings) == 4


def test_above_the_ceiling_and_a_plausible_log_untouched():
    pa = np.full(10, 3e5)
    pa[4] = 2e6
    _, flags = screen(_log(pressure_a=pa), RIG)
    assert "above the rig's ceiling 1082 kPa" in flags["pressure_a"]["reason"]
    good = _log(pressure_a=np.full(10, 3e5), position=np.full(10, 0.1))
    same, none = screen(good, RIG)
    assert none == {} and same is good
