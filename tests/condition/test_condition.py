"""The condition stage on a Log: resample, estimated and emulated derivatives, record of what was done."""

import json

import numpy as np
import pandas as pd
import pytest

from pipeline.condition import CONDITION_CHANNELS, MethodError, condition
from pipeline.emulate.sensors import PositionSensor, quantise
from pipeline.errors import MissingChannelError
from pipeline.log import Log

DT = 1e-3


def _rig_log(noise=0.05e-3, gap=(3.0, 3.4)):
    """A canonical log as ingest gives it: 1 kHz position/velocity/acceleration (rows missing in a gap),
    100 Hz pressure and inlet valve; truth channels for checking."""
    t = np.arange(6000) * DT
    w = 2 * np.pi * 2.0
    x = 0.05 + 0.015 * np.sin(w * t)
    sensor = PositionSensor(DT, noise=noise, adc_bits=12, adc_span=0.1, rng=np.random.default_rng(7))
    sensor.reset(float(x[0]))
    logged = np.array([sensor.step(float(xi)) for xi in x])
    keep = (t <= gap[0]) | (t >= gap[1])
    slow = np.zeros(t.size, bool)
    slow[::10] = True
    frame = pd.DataFrame({
        "position": logged[:, 0], "velocity": logged[:, 1], "acceleration": logged[:, 2],
        "truth/velocity": 0.015 * w * np.cos(w * t), "truth/acceleration": -0.015 * w * w * np.sin(w * t),
        "pressure_a": np.where(slow, 3e5 + 1e4 * np.sin(w * t), np.nan),
        "inlet_valve": np.where(slow, (np.sin(w * t) > 0).astype(float), np.nan),
    }, index=pd.Index(t, name="time"))[keep]
    meta = {"rig": "festo_slt20", "experiment": "sine_2Hz", "source_file": "rig.mcap", "sha256": "0" * 64}
    return Log(frame, meta, ["ingest: a note"], "complete"), logged, t, keep


def test_condition_adds_the_four_channels_on_a_uniform_grid():
    log, _, t, keep = _rig_log()
    out = condition(log)
    for name in CONDITION_CHANNELS:
        assert name in out.data.columns
    assert np.allclose(np.diff(out.time), DT, rtol=0, atol=1e-12)
    assert out.time.size == t.size  # the gap is on the grid, as NaN
    inside = (out.time > 3.0 + 1e-9) & (out.time < 3.4 - 1e-9)
    for name in ("position", *CONDITION_CHANNELS):
        assert np.isnan(out.channel(name)[inside]).all()
        assert np.isfinite(out.channel(name)[~inside]).all()
    assert set(np.unique(out.channel("inlet_valve")[np.isfinite(out.channel("inlet_valve"))])) <= {0.0, 1.0}


def test_estimates_are_accurate_and_the_record_is_json_ready():
    log, _, _, _ = _rig_log()
    out = condition(log)
    t = out.time
    ok = np.isfinite(out.channel("condition/velocity"))
    seg_ends = [0.0, 3.0, 3.4, t[-1]]
    far = ok & np.all([np.abs(t - e) > 0.2 for e in seg_ends], axis=0)
    ev = out.channel("condition/velocity")[far] - out.channel("truth/velocity")[far]
    ea = out.channel("condition/acceleration")[far] - out.channel("truth/acceleration")[far]
    assert np.sqrt(np.mean(ev**2)) < 0.76e-3  # the figures for a 2 Hz sine
    assert np.sqrt(np.mean(ea**2)) < 59e-3
    # logged analog velocity is far worse (noise through the 50 Hz differentiator)
    el = out.channel("velocity")[far] - out.channel("truth/velocity")[far]
    assert np.sqrt(np.mean(el**2)) > 10 * np.sqrt(np.mean(ev**2))
    text = json.dumps(out.metadata, allow_nan=False)
    rec = out.metadata["condition"]
    assert rec["resample"]["rate_hz"] == 1000.0
    assert len(rec["derivatives"]["segments"]) == 2
    assert rec["derivatives"]["channels"]["condition/velocity"]["unit"] == "m/s"
    assert out.metadata["sha256"] == "0" * 64 and "condition" in text
    assert out.warnings[0] == "ingest: a note" and any("segments" in w for w in out.warnings)


def test_emulated_analog_velocity_equals_the_logged_one():
    """A log whose velocity came from the emulator's differentiator (noise off, fine ADC): same numbers."""
    t = np.arange(3000) * DT
    x = 0.05 + 0.01 * np.sin(2 * np.pi * 3 * t)
    sensor = PositionSensor(DT, noise=0.0, adc_bits=40, adc_span=0.1)
    sensor.reset(float(x[0]))
    logged = np.array([sensor.step(float(xi)) for xi in x])
    frame = pd.DataFrame({"position": logged[:, 0], "velocity": logged[:, 1], "acceleration": logged[:, 2]},
                         index=pd.Index(t, name="time"))
    out = condition(Log(frame, {"rig": "x"}))
    # the emulation differentiates the logged (quantised) position: equal within the ADC step's derivative
    lsb = 0.1 / 2**40
    np.testing.assert_allclose(out.channel("condition/velocity_analog"), logged[:, 1], rtol=0,
                               atol=4 * lsb / DT + 4.0 / 2**40)
    assert np.max(np.abs(quantise(x, lsb) - logged[:, 0])) <= lsb


def test_keep_logged_false_drops_the_rig_derivatives_and_none_only_resamples():
    log, _, _, _ = _rig_log()
    out = condition(log, keep_logged=False)
    assert "velocity" not in out.data.columns and "acceleration" not in out.data.columns
    assert "condition/velocity" in out.data.columns
    only = condition(log, derivative_method=None)
    assert not any(c.startswith("condition/") for c in only.data.columns)
    assert "derivatives" not in only.metadata["condition"]


def test_missing_position_and_bad_method():
    log, _, _, _ = _rig_log()
    no_pos = Log(log.data.drop(columns=["position"]), dict(log.metadata))
    with pytest.raises(MissingChannelError, match="position"):
        condition(no_pos)
    out = condition(no_pos, derivative_method=None)
    assert "pressure_a" in out.data.columns
    with pytest.raises(MethodError):
        condition(log, derivative_method="magic")


def test_resampling_the_position_to_another_rate_is_flagged():
    log, _, _, _ = _rig_log()
    out = condition(log, rate=500.0)
    assert out.metadata["condition"]["resample"]["rate_hz"] == 500.0
    assert any("resampled to 500 Hz" in w for w in out.warnings)
    assert not any("resampled" in w for w in condition(log).warnings)
