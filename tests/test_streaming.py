"""The streaming run (pipeline/streaming/) against the whole-log run, and its bounded memory.

The logs are tiled from ``pneu_sine_2hz_sensors`` (8 s emulated, its first 2 s cut,
6 s = 12 reference periods repeated on one 1 kHz axis) and written as native v2
MCAP with the pipeline's own writer.  The end-to-end comparison uses a 60 s log
(not the 10 minutes of the issue: the whole-log run alone takes ~30 s of this
shared machine at 60 s); 60 s is over the 2**15 samples of one spectrum, so the
Welch tuning of the streaming scan is exercised, and 10 s windows give six windows.
"""

from __future__ import annotations

import json
import math
import tracemalloc
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from pipeline.condition.spectrum import MAX_SPECTRUM_SAMPLES, _welch_power
from pipeline.logformat.derived import write_derived_mcap
from pipeline.observe.audit import audit_chamber, first_entry, phase_lag
from pipeline.run import read_input, run_log
from pipeline.streaming.accumulators import FirstEntry, LagCorrelation
from pipeline.streaming.metrics import ChamberAudit
from pipeline.streaming.run import WelchAccumulator

DATASETS = Path(__file__).resolve().parents[1] / "datasets"


def tiled_log(path: Path, seconds: float, partner: bool = False, nan_runs: bool = False) -> Path:
    """A native v2 log of ``seconds`` tiled from the 2 Hz sensors run (module docstring).

    ``nan_runs``: absent samples in two pressure channels (reader tests).
    ``partner``: the tile rolled by one reference period and the position 0.1 mm higher (another
    tracking error), named as the observer-fed run of the same experiment, so that the pair verdict
    finds it next to the sensors log.
    """
    log = read_input(DATASETS / "pneu_sine_2hz_sensors.mcap")
    t = log.time
    a = int(np.searchsorted(t, t[0] + 2.0))
    n = int(round(seconds * 1000)) + 1
    reps = -(-n // 6000)
    cols = {c: np.tile(np.roll(log.channel(c)[a:a + 6000], 500 if partner else 0), reps)[:n]
            for c in log.data.columns}
    if partner:
        cols["position"] = cols["position"] + 1e-4
    if nan_runs:  # absent samples: a channel without messages for 2.5 s, another with a gap inside a message
        cols["pressure_a"] = cols["pressure_a"].copy()
        cols["pressure_a"][7_000:9_500] = np.nan
        cols["pressure_b"] = cols["pressure_b"].copy()
        cols["pressure_b"][20_300:20_340] = np.nan
    meta = {k: v for k, v in log.metadata.items()
            if k not in ("channels", "kept_ranges", "sha256", "source_file", "source_format")}
    meta.update(duration=float(seconds), tracking_start=0.0)
    if partner:
        meta.update(mode="observer", experiment="pneu_sine_2hz_observer")
    write_derived_mcap(cols, np.arange(n) * 1e-3, path, meta, prefix="", format_name="pipeline-native-mcap",
                       warnings=[], completeness="complete")
    return path


def _splits(n: int, rng: np.random.Generator, parts: int = 5) -> list[slice]:
    cuts = np.sort(rng.choice(np.arange(1, n), parts - 1, replace=False))
    bounds = [0, *cuts.tolist(), n]
    return [slice(a, b) for a, b in zip(bounds[:-1], bounds[1:])]


# ------------------------------------------------------------------ accumulators against their whole-log functions

def test_first_entry_matches_the_whole_series_at_any_split():
    rng = np.random.default_rng(1)
    t = np.arange(4000) * 1e-3
    for trial in range(30):
        excess = np.cumsum(rng.standard_normal(t.size)) * 0.3 + rng.normal(0, 3)
        whole = first_entry(t, excess, 0.02)
        fe = FirstEntry(0.02)
        got = None
        for part in _splits(t.size, rng):
            got = fe.feed(t[part], excess[part]) or got
        got = fe.finish()
        assert (got is None and math.isnan(whole)) or got == pytest.approx(whole, abs=1e-12), trial


def test_lag_correlation_matches_phase_lag():
    rng = np.random.default_rng(2)
    dt = 1e-3
    t = np.arange(20_000) * dt
    ref = 3e5 + 1e5 * np.sin(2 * np.pi * 2 * t) + 500 * rng.standard_normal(t.size)
    est = 3.1e5 + 1e5 * np.sin(2 * np.pi * 2 * (t - 0.0037)) + 800 * rng.standard_normal(t.size)
    est[rng.choice(t.size, 50, replace=False)] = np.nan  # the masked branch of phase_lag
    lag = LagCorrelation(100)
    for part in _splits(t.size, rng):
        lag.feed(est[part], ref[part])
    assert lag.lag(dt) == pytest.approx(phase_lag(t, est, ref, 0.1), abs=1e-9)
    assert lag.lag(dt) == pytest.approx(0.0037, abs=2e-4)


def test_lag_correlation_all_finite_and_mixed_windows_match_phase_lag():
    """The cumulative-sum path (every sample finite) alone and mixed with the FFT path (a window with NaN)."""
    rng = np.random.default_rng(12)
    dt = 1e-3
    t = np.arange(15_000) * dt
    ref = 2.5e5 + 8e4 * np.sin(2 * np.pi * 3 * t) + 300 * rng.standard_normal(t.size)
    est = 2.6e5 + 8e4 * np.sin(2 * np.pi * 3 * (t - 0.0052)) + 600 * rng.standard_normal(t.size)
    for nan_at in (None, 9_000):
        e = est.copy()
        if nan_at is not None:
            e[nan_at:nan_at + 30] = np.nan
        lag = LagCorrelation(100)
        for part in _splits(t.size, rng, 6):
            lag.feed(e[part], ref[part])
        assert lag.lag(dt) == pytest.approx(phase_lag(t, e, ref, 0.1), abs=1e-9), nan_at
        assert lag.lag(dt) == pytest.approx(0.0052, abs=2e-4)


def test_lagged_sums_by_cumulative_sums_equal_the_fft_sums():
    from pipeline.streaming.accumulators import _lagged_many, _lagged_six

    rng = np.random.default_rng(13)
    for n, m in ((5_000, 100), (150, 100), (40, 100), (1, 3)):
        x, y, w = rng.normal(size=n), rng.normal(size=n), np.ones(n)
        fft = _lagged_many(((x, y), (x, w), (w, y), (x * x, w), (w, y * y), (w, w)), m)
        np.testing.assert_allclose(_lagged_six(x, y, w, m), fft, rtol=0, atol=1e-9 * max(1.0, np.abs(fft).max()))


def test_error_stats_skip_non_finite_samples():
    from pipeline.observe.audit import error_statistics
    from pipeline.streaming.accumulators import ErrorStats

    rng = np.random.default_rng(14)
    e = rng.normal(size=3_000)
    e[[5, 700, 2_999]] = [np.nan, np.inf, -np.inf]
    acc = ErrorStats()
    for part in _splits(e.size, rng):
        acc.feed(e[part])
    whole = error_statistics(e)
    for key, value in acc.result().items():
        assert value == pytest.approx(whole[key], rel=1e-12), key


def test_window_reads_by_chunk_equal_the_mcap_library_reads(tmp_path):
    """NativeWindows' own chunk decoding (cached edge chunks) == the mcap library's iter_messages path."""
    from pipeline.streaming.reader import NativeWindows

    path = tiled_log(tmp_path / "log.mcap", 40.0, nan_runs=True)
    fast, library = NativeWindows(path), NativeWindows(path)
    library._chunks = None
    assert fast._chunks is not None
    for lo, hi in ((-1e-6, 10.0), (9.5, 20.25), (0.0005, 3.0), (33.3, None), (12.3456, 30.0)):
        for channels in (None, ["position"], ["pressure_a", "position"]):
            a, b = fast.window(lo, hi, channels), library.window(lo, hi, channels)
            assert list(a.data.columns) == list(b.data.columns), (lo, hi, channels)
            assert np.array_equal(a.time, b.time), (lo, hi, channels)
            assert np.array_equal(a.data.to_numpy(), b.data.to_numpy(), equal_nan=True), (lo, hi, channels)
    fast.close()
    library.close()


def test_chamber_audit_matches_audit_chamber():
    rng = np.random.default_rng(4)
    dt = 1e-3
    t = np.arange(30_000) * dt
    ref = 3e5 + 1e5 * np.sin(2 * np.pi * 1.5 * t)
    est = ref + 2e5 * np.exp(-t / 0.4) + 4e3 * rng.standard_normal(t.size)
    v = 0.05 * np.cos(2 * np.pi * 1.5 * t)
    whole = audit_chamber(t, est, ref, v)
    acc = ChamberAudit(float(t[0]), dt, True)
    for part in _splits(t.size, rng, 7):
        acc.feed(t[part], est[part], ref[part], v[part])
    got = acc.result()
    for key in ("convergence_time_absolute", "convergence_time_relative", "phase_lag"):
        assert got[key] == pytest.approx(whole[key], rel=1e-9, abs=1e-12), key
    for block in ("after_convergence", "at_rest", "moving"):
        for key, value in whole[block].items():
            assert got[block][key] == pytest.approx(value, rel=1e-12), (block, key)


def test_welch_accumulator_equals_the_whole_series_average():
    rng = np.random.default_rng(5)
    n = 3 * MAX_SPECTRUM_SAMPLES + 777
    y = np.cumsum(rng.standard_normal(n))
    power, var, count = _welch_power(y, MAX_SPECTRUM_SAMPLES)
    acc = WelchAccumulator(MAX_SPECTRUM_SAMPLES)
    for part in _splits(n, rng, 9):
        acc.feed(y[part])
    acc.spectrum(n, 1e-3)
    assert acc.count == count
    np.testing.assert_allclose(acc.total / acc.count, power, rtol=1e-12)
    assert acc.var / acc.count == pytest.approx(var, rel=1e-12)


# ------------------------------------------------------------------ end to end

def _mismatches(a, b, where=""):
    """Leaves that differ beyond 1e-9 relative (1e-9 absolute near zero)."""
    if isinstance(a, dict):
        assert set(a) == set(b), where
        return [m for k in a for m in _mismatches(a[k], b[k], f"{where}.{k}")]
    if isinstance(a, list):
        assert len(a) == len(b), where
        return [m for i, (x, y) in enumerate(zip(a, b)) for m in _mismatches(x, y, f"{where}[{i}]")]
    if isinstance(a, float) and isinstance(b, float):
        return [] if math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-9) else [f"{where}: {a} != {b}"]
    return [] if a == b else [f"{where}: {a!r} != {b!r}"]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("streaming")
    log = tiled_log(folder / "pneu_sine_2hz_sensors.mcap", 60.0)
    tiled_log(folder / "pneu_sine_2hz_observer.mcap", 60.0, partner=True)  # the pair verdict's partner
    whole = run_log(log, folder / "whole", report=False)
    streamed = run_log(log, folder / "stream", report=False, chunk_seconds=10.0)
    return folder, whole, streamed


def test_streaming_run_equals_the_whole_log_run(runs):
    folder, whole, streamed = runs
    s0, s1 = whole.summary, streamed.summary
    assert not any("streaming" in w for w in s1["warnings"])  # it streamed (no fallback)
    assert s1["timings"]["scan"] > 0.0  # the streaming scan ran
    assert set(s1["timings"]["cpu"]) == {"scan", "windows"} and s1["timings"]["cpu"]["windows"] > 0.0
    m0, m1 = (json.loads(json.dumps(s["metrics"])) for s in (s0, s1))
    for m in (m0, m1):
        m["observer_inputs"].pop("samples_per_second")  # wall-clock rates
    assert _mismatches(m0, m1) == []  # every summary metric to 1e-9 relative
    assert _mismatches(s0["conditioning"], s1["conditioning"]) == []
    assert [c["passed"] for c in s1["criteria"]] == [c["passed"] for c in s0["criteria"]]
    assert s1["status"] == s0["status"] and s1["warnings"] == s0["warnings"]
    assert s1["metrics"]["pair"]["partner_mode"] == "observer"  # the partner was read (window by window)
    d0 = pq.read_table(folder / "whole" / "derived.parquet").to_pandas()
    d1 = pq.read_table(folder / "stream" / "derived.parquet").to_pandas()
    assert list(d0.columns) == list(d1.columns) and d0.shape == d1.shape
    np.testing.assert_array_equal(d0["time"], d1["time"])
    for col in d0.columns:
        if col.startswith("observer/") or col.startswith("replay/"):
            assert np.max(np.abs(d1[col] - d0[col])) < 1.0, col  # Pa
    seg = s0["conditioning"]["derivatives"]["segments"][0]
    for col, key in (("condition/velocity", "velocity"), ("condition/acceleration", "acceleration")):
        assert np.max(np.abs(d1[col] - d0[col])) < 1e-6 * seg[key]["predicted_rms"], col  # far below the floor
    # the derived MCAP: the same messages in the same chunks, so the same bytes
    assert (folder / "whole" / "derived.mcap").read_bytes() == (folder / "stream" / "derived.mcap").read_bytes()
    # derived.parquet: the computed channels at derived.mcap's decimals, the same row groups, so the same bytes
    assert (folder / "whole" / "derived.parquet").read_bytes() == (folder / "stream" / "derived.parquet").read_bytes()


def test_parquet_rows_window_by_window_give_the_whole_log_file(tmp_path):
    """ParquetRows fed windows of any size (across row-group edges) writes write_derived_parquet's bytes."""
    import pandas as pd

    from pipeline.logformat.derived import PARQUET_ROW_GROUP_ROWS
    from pipeline.run import write_derived_parquet
    from pipeline.streaming.writers import ParquetRows

    rng = np.random.default_rng(4)
    n = 2 * PARQUET_ROW_GROUP_ROWS + 5001
    frame = pd.DataFrame({"position": rng.standard_normal(n), "pressure_a": 2e5 + rng.standard_normal(n),
                          "condition/velocity": 1e-2 * rng.standard_normal(n),
                          "observer/energy/pressure_a": 2e5 + 10 * rng.standard_normal(n)},
                         index=pd.Index(np.arange(n) * 1e-3, name="time"))
    frame.iloc[100:130, 1] = np.nan
    tags = {"experiment": "x", "schema_version": "1"}
    whole = write_derived_parquet(frame, tmp_path / "whole.parquet", tags)
    for sizes in ((60_000,), (4_000, 70_001, 1), (n,)):
        rows = ParquetRows(tmp_path / "rows.parquet", tags)
        edges = [0]
        while edges[-1] < n:
            edges.append(min(edges[-1] + sizes[(len(edges) - 1) % len(sizes)], n))
        for a, b in zip(edges, edges[1:]):
            rows.write(frame.iloc[a:b])
        rows.close()
        assert (tmp_path / "rows.parquet").read_bytes() == whole.read_bytes(), sizes


def test_a_log_that_cannot_stream_falls_back_with_the_reason(tmp_path):
    result = run_log(DATASETS / "pneu_sine_2hz_sensors.mcap", tmp_path / "out", report=False, chunk_seconds=2.0,
                     observers=("energy",))
    notes = [w for w in result.summary["warnings"] if w.startswith("streaming: not used")]
    assert notes and "32768-sample spectrum" in notes[0]


def _traced_peak(log: Path, out: Path) -> int:
    tracemalloc.start()
    try:
        run_log(log, out, report=False, chunk_seconds=4.0, observers=("energy",), derivative_method="savgol")
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_peak_memory_does_not_grow_with_the_log(tmp_path):
    short = tiled_log(tmp_path / "short.mcap", 36.0)  # just over one 2**15-sample spectrum
    long = tiled_log(tmp_path / "long.mcap", 144.0)  # 4x
    _traced_peak(short, tmp_path / "warm")  # imports and numba caches outside the measurement
    p_short = _traced_peak(short, tmp_path / "a")
    p_long = _traced_peak(long, tmp_path / "b")
    assert p_long < 1.3 * p_short, (p_short, p_long)
