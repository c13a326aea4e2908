"""Resampling to a uniform grid: exactness on linear signals, gaps kept as NaN, hold for states."""

import json
import math

import numpy as np
import pandas as pd
import pytest

from pipeline.condition import MethodError, SamplingError, dominant_rate, resample
from pipeline.log import Log


def _log(columns: dict[str, tuple[np.ndarray, np.ndarray]], metadata=None) -> Log:
    """A canonical log from per-channel (time, values): the union axis, NaN where a channel has no sample."""
    grid = np.unique(np.concatenate([t for t, _ in columns.values()]))
    data = {}
    for name, (t, v) in columns.items():
        col = np.full(grid.size, np.nan)
        col[np.searchsorted(grid, t)] = v
        data[name] = col
    return Log(pd.DataFrame(data, index=pd.Index(grid, name="time")), dict(metadata or {"rig": "test"}))


@pytest.mark.parametrize("method", ["linear", "pchip"])
def test_linear_signal_is_reproduced_exactly_from_irregular_samples(method):
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.uniform(0.8e-3, 1.2e-3, 3000))
    x = 0.02 + 0.3 * t  # linear in time
    out = resample(_log({"position": (t, x)}), rate=1000.0, method=method)
    grid = out.time
    assert np.allclose(np.diff(grid), 1e-3, rtol=0, atol=1e-12)
    ok = np.isfinite(out.channel("position"))
    assert ok.sum() >= grid.size - 1
    np.testing.assert_allclose(out.channel("position")[ok], 0.02 + 0.3 * grid[ok], rtol=0, atol=1e-12)


def test_uniform_source_at_the_dominant_rate_comes_through_unchanged():
    t = np.arange(2000) / 1000.0
    x = np.sin(2 * np.pi * 3 * t)
    p = 1e5 + 1e3 * np.cos(t)
    slow_t = t[::10]
    log = _log({"position": (t, x), "pressure_a": (slow_t, p[::10])})
    assert dominant_rate(log) == 1000.0
    out = resample(log)
    assert out.time.size == t.size
    np.testing.assert_allclose(out.time, t, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(out.channel("position"), x)
    # the 100 Hz channel, interpolated linearly between its own samples (exact where it was sampled)
    np.testing.assert_allclose(out.channel("pressure_a")[::10], p[::10], rtol=0, atol=1e-9)
    mid = out.channel("pressure_a")[5]
    assert mid == pytest.approx(0.5 * (p[0] + p[10]))


@pytest.mark.parametrize("method", ["linear", "pchip", "nearest", "zoh"])
def test_gaps_stay_gaps(method):
    t = np.arange(3000) / 1000.0
    keep = (t < 1.0) | (t > 1.3)  # 0.3 s lost
    x = np.cos(2 * np.pi * t)
    out = resample(_log({"position": (t[keep], x[keep])}), rate=1000.0, method=method)
    g, v = out.time, out.channel("position")
    before, after = t[keep][t[keep] < 1.0][-1], t[keep][t[keep] > 1.3][0]  # the samples around the hole
    inside = (g > before + 1e-9) & (g < after - 1e-9)
    assert inside.sum() == 301
    assert np.all(np.isnan(v[inside]))
    assert np.all(np.isfinite(v[~inside]))
    assert out.metadata["condition"]["resample"]["gaps"]["position"]["count"] == 1
    a, b = out.metadata["condition"]["resample"]["gaps"]["position"]["listed"][0]
    assert a == pytest.approx(before) and b == pytest.approx(after)
    assert any("gap" in w for w in out.warnings)


def test_upsampling_does_not_bridge_a_gap_between_sparse_samples():
    """100 Hz samples with one 0.2 s hole, resampled at 1 kHz: nothing inside the hole."""
    t = np.arange(0, 1.0, 0.01)
    keep = (t < 0.4) | (t > 0.6)
    out = resample(_log({"pressure_a": (t[keep], 1e5 + t[keep])}), rate=1000.0)
    g, v = out.time, out.channel("pressure_a")
    assert np.all(np.isnan(v[(g > 0.39 + 1e-9) & (g < 0.61 - 1e-9)]))
    # between samples 10 ms apart (no gap) linear interpolation is exact for this linear signal
    ok = np.isfinite(v)
    np.testing.assert_allclose(v[ok], 1e5 + g[ok], rtol=0, atol=1e-9)


def test_metadata_lost_ranges_are_gaps_even_where_samples_look_dense():
    t = np.arange(1000) / 1000.0
    meta = {"lost_ranges": [{"start": 0.2, "end": 0.25, "reason": "chunk CRC"},
                            {"start": 0.9, "end": None, "reason": "truncated"}],
            "gaps": [[0.5, 0.52]]}
    out = resample(_log({"position": (t, t)}, meta), rate=1000.0)
    g, v = out.time, out.channel("position")
    for a, b in ((0.2, 0.25), (0.5, 0.52), (0.9, g[-1])):
        assert np.all(np.isnan(v[(g > a + 1e-9) & (g < b - 1e-9)]))
    assert np.isfinite(v[(g > 0.3) & (g < 0.45)]).all()
    assert out.metadata["lost_ranges"] == meta["lost_ranges"]  # metadata kept


def test_malformed_metadata_gap_is_an_error_not_ignored():
    t = np.arange(100) / 1000.0
    with pytest.raises(SamplingError, match="gap"):
        resample(_log({"position": (t, t)}, {"gaps": [[0.01]]}))


def test_binary_valve_state_is_held_not_interpolated():
    t = np.arange(0, 2.0, 0.01)  # 100 Hz
    state = (np.sin(2 * np.pi * 1.3 * t) > 0).astype(float)
    pos_t = np.arange(0, 2.0, 0.001)
    out = resample(_log({"position": (pos_t, pos_t), "inlet_valve": (t, state)}), method="linear")
    v = out.channel("inlet_valve")
    ok = np.isfinite(v)
    assert set(np.unique(v[ok])) <= {0.0, 1.0}
    # hold: each grid instant has the last sample at or before it
    g = out.time[ok]
    idx = np.searchsorted(t, g + 1e-12, side="right") - 1
    np.testing.assert_array_equal(v[ok], state[idx])
    assert out.metadata["condition"]["resample"]["methods"]["inlet_valve"] == "zoh"
    assert out.metadata["condition"]["resample"]["methods"]["position"] == "linear"


def test_nearest_and_zoh_semantics_on_a_staircase():
    t = np.array([0.0, 0.01, 0.02, 0.03])
    x = np.array([1.0, 2.0, 3.0, 4.0])
    log = _log({"pressure_a": (t, x)})
    near = resample(log, rate=1000.0, method="nearest").channel("pressure_a")
    hold = resample(log, rate=1000.0, method="zoh").channel("pressure_a")
    assert near.size == 31
    assert near[4] == 1.0 and near[6] == 2.0 and near[14] == 2.0 and near[16] == 3.0
    assert hold[9] == 1.0 and hold[10] == 2.0 and hold[19] == 2.0 and hold[30] == 4.0


def test_override_per_channel_and_json_ready_record():
    t = np.arange(500) / 1000.0
    out = resample(_log({"position": (t, t), "pressure_a": (t, 1e5 + t)}), rate=500.0,
                   methods={"pressure_a": "pchip"})
    rec = out.metadata["condition"]["resample"]
    assert rec["methods"] == {"position": "linear", "pressure_a": "pchip"}
    assert rec["rate_hz"] == 500.0 and rec["samples"] == 250
    json.dumps(out.metadata, allow_nan=False)


def test_channel_with_no_samples_stays_all_nan():
    t = np.arange(100) / 1000.0
    log = _log({"position": (t, t)})
    log.data["pressure_b"] = np.nan
    out = resample(log)
    assert np.isnan(out.channel("pressure_b")).all()


def test_bad_inputs_raise_condition_errors():
    t = np.arange(10) / 1000.0
    log = _log({"position": (t, t)})
    with pytest.raises(MethodError):
        resample(log, method="cubic")
    with pytest.raises(MethodError):
        resample(log, methods={"position": "spline"})
    with pytest.raises(SamplingError):
        resample(log, rate=0.0)
    with pytest.raises(SamplingError):
        resample(log, rate=math.inf)
    bad = Log(pd.DataFrame({"position": [1.0, 2.0]}, index=pd.Index([0.0, 0.0], name="time")))
    with pytest.raises(SamplingError, match="increase"):
        resample(bad)
    lonely = Log(pd.DataFrame({"position": [1.0]}, index=pd.Index([0.0], name="time")))
    with pytest.raises(SamplingError, match="rate"):
        resample(lonely)
