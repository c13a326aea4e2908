"""Validation: timestamps, non-finite values, gaps, rates, required channels."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from pipeline.ingest import read_log
from pipeline.ingest.errors import MissingChannelError, NonFiniteValueError, TimestampError
from pipeline.ingest.validate import (
    GAP_FACTOR,
    channel_timing,
    check_finite,
    check_timestamps,
    find_gaps,
    gap_threshold,
    require,
    validate_log,
)
from pipeline.log import Log


def test_timestamps_repeat_and_go_back_are_named():
    check_timestamps(np.array([0.0, 0.1, 0.3]), "position", "f.mcap")
    with pytest.raises(TimestampError, match=r"f.mcap: channel 'position': timestamp repeats at t = 0.1 s"):
        check_timestamps(np.array([0.0, 0.1, 0.1, 0.2]), "position", "f.mcap")
    with pytest.raises(TimestampError, match=r"channel 'pressure_a' \(source '/p'\): timestamp goes back at t = 0.05 s"
                                             r" \(sample 2, after t = 0.1 s\)"):
        check_timestamps(np.array([0.0, 0.1, 0.05]), "pressure_a", "f.mcap", source="/p")
    with pytest.raises(TimestampError, match="not finite"):
        check_timestamps(np.array([0.0, np.nan]), "position")


def test_non_finite_values_name_channel_first_time_and_count():
    t = np.array([0.0, 0.5, 1.0, 1.5])
    check_finite(t, np.array([1.0, 2.0, 3.0, 4.0]), "position")
    with pytest.raises(NonFiniteValueError) as info:
        check_finite(t, np.array([1.0, np.nan, 3.0, np.nan]), "position", "run.csv")
    text = str(info.value)
    assert "run.csv" in text and "'position'" in text and "NaN" in text and "t = 0.5 s" in text and "2 non-finite" in text
    with pytest.raises(NonFiniteValueError, match=r"value inf at t = 1.5 s"):
        check_finite(t, np.array([1.0, 2.0, 3.0, np.inf]), "pressure_a")


def test_gap_threshold_regular_and_jittered():
    assert gap_threshold(np.full(100, 1e-3)) == pytest.approx(GAP_FACTOR * 1e-3)
    rng = np.random.default_rng(0)
    d = rng.uniform(0.5e-3, 1.5e-3, 10_000)
    # uniform on [0.5, 1.5] ms: median 1 ms, MAD 0.25 ms -> 1 + 6 * 1.4826 * 0.25 = 3.22 ms
    assert gap_threshold(d) == pytest.approx(1e-3 + 6 * 1.4826 * 0.25e-3, rel=0.02)
    assert gap_threshold(d) > d.max()  # jitter alone never makes a gap


def test_find_gaps_on_a_regular_grid():
    t = np.arange(1000) * 1e-3
    t = np.concatenate([t[:100], t[101:500], t[700:]])  # one missing sample, then 200 missing
    gaps, limit = find_gaps(t)
    assert limit == pytest.approx(1.5e-3)
    assert np.allclose(gaps, [[0.099, 0.101], [0.499, 0.700]], rtol=0, atol=1e-12)


def test_channel_timing_reports_rate_regularity_and_gaps():
    t = np.concatenate([np.arange(0, 1, 0.01), np.arange(2, 3, 0.01)])
    timing = channel_timing(t)
    assert timing.samples == 200 and timing.rate_hz == pytest.approx(100.0)
    assert timing.regular and timing.n_gaps == 1 and timing.gap_time == pytest.approx(1.01)
    assert timing.gaps[0] == pytest.approx((0.99, 2.0))
    assert channel_timing(np.array([])).samples == 0
    single = channel_timing(np.array([3.0]))
    assert single.rate_hz is None and single.start == 3.0


def test_gaps_and_rates_in_a_read_log(tmp_path):
    # position at 1 kHz with a 50 ms hole; pressure at 100 Hz
    t = np.arange(0, 1.0, 0.001).round(6)
    keep = (t < 0.3) | (t >= 0.35)
    lines = ["time [s],position [m],pressure_a [Pa]"]
    for k, ti in enumerate(t.tolist()):
        pos = f"{0.001 * k!r}" if keep[k] else ""
        pa = "101325.0" if k % 10 == 0 else ""
        if pos or pa:
            lines.append(f"{ti!r},{pos},{pa}")
    path = tmp_path / "g.csv"
    path.write_text("\n".join(lines) + "\n")
    log = read_log(path)
    pos, pa = log.metadata["channels"]["position"], log.metadata["channels"]["pressure_a"]
    assert pos["rate_hz"] == pytest.approx(1000.0, rel=1e-6) and pa["rate_hz"] == pytest.approx(100.0, rel=1e-6)
    assert pos["n_gaps"] == 1 and pos["gaps"][0] == pytest.approx([0.299, 0.35])
    assert pa["n_gaps"] == 0
    assert any("'position': 1 gap(s)" in w for w in log.warnings)
    assert any("different rates" in w and "position 1000 Hz" in w and "pressure_a 100 Hz" in w for w in log.warnings)
    # no value invented: position is NaN at every instant it had no sample
    assert np.isnan(log.channel("position")[(log.time >= 0.3) & (log.time < 0.35)]).all()
    assert np.isfinite(log.channel("pressure_a")).sum() == 100


def _log(columns: dict[str, list[float]], time: list[float]) -> Log:
    return Log(pd.DataFrame(columns, index=pd.Index(time, name="time")), {"source_file": "x.mcap"})


def test_validate_log_accepts_absent_samples_and_rejects_inf():
    validate_log(_log({"position": [0.0, np.nan, 1.0]}, [0.0, 0.1, 0.2]))
    with pytest.raises(NonFiniteValueError, match=r"x.mcap: channel 'position': value -inf at t = 0.1 s"):
        validate_log(_log({"position": [0.0, -np.inf, 1.0]}, [0.0, 0.1, 0.2]))
    with pytest.raises(TimestampError, match="repeats"):
        validate_log(_log({"position": [0.0, 1.0]}, [0.1, 0.1]))
    with pytest.raises(MissingChannelError, match="not canonical"):
        validate_log(_log({"warp": [0.0]}, [0.0]))


def test_require_names_stage_and_missing_channels():
    log = _log({"position": [0.0, 1.0], "pressure_a": [np.nan, np.nan]}, [0.0, 0.1])
    require(log, ["position"], stage="condition")
    with pytest.raises(MissingChannelError) as info:
        require(log, ["position", "velocity", "pressure_a", "pressure_b"], stage="observe.energy")
    text = str(info.value)
    assert text.startswith("x.mcap:") and "'observe.energy'" in text
    assert "missing velocity, pressure_b" in text and "without samples pressure_a" in text
    with pytest.raises(MissingChannelError, match="unknown channel"):
        require(log, ["flux"], stage="replay")


def test_read_log_required_argument(tmp_path):
    path = tmp_path / "r.csv"
    path.write_text("time [s],position [m]\n0,1\n")
    assert read_log(path, required=["position"]).has("position")
    with pytest.raises(MissingChannelError, match=r"r.csv.*'observer'.*missing pressure_a"):
        read_log(path, required=["position", "pressure_a"], stage="observer")
