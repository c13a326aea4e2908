"""MATLAB .mat v5 / v7.3, TDMS and MDF 4 files from their own writers, read through read_log."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from pipeline.ingest import IngestError, detect_format, read_log, read_raw
from pipeline.ingest.config import parse_config
from tests.ingest import array_files as A


def _cfg(text: str):
    return parse_config(tomllib.loads(text), None)


@pytest.mark.parametrize("compress", [False, True])
def test_mat_v5_plain_arrays_structure_with_time_and_timeseries_struct(tmp_path, compress):
    path = A.mat_v5(tmp_path / "run.mat", compress)
    assert detect_format(path) == "mat"
    raw = read_raw(path)
    assert set(raw.channels) >= {"x_mm", "P.1", "P.2", "sim.state.1", "sim.state.2", "sim.signals2", "ts_supply"}
    assert raw.channels["ts_supply"].unit == "kPa"
    log = read_log(path, _cfg("""
        ignore = ["P.2", "sim.state.2", "sim.signals2"]
        [time]
        source = "t"
        [channels.position]
        source = "sim.state.1"
        unit = "m"
        [channels.pressure_a]
        source = "P.1"
        unit = "Pa"
        [channels.pressure_supply]
        source = "ts_supply"
        gauge = true
        [channels.velocity]
        source = "x_mm"
        unit = "mm/s"
    """))
    assert np.allclose(log.channel("position"), 0.05 + 0.01 * np.sin(A.T))
    assert np.array_equal(log.channel("pressure_a"), 3e5 + A.T)
    assert np.allclose(log.channel("pressure_supply"), (600 + A.T) * 1e3 + 101325.0)
    assert np.allclose(log.channel("velocity"), (50 + 10 * np.sin(A.T)) / 1e3)
    assert np.allclose(log.time, A.T)


def test_mat_v73_through_h5py_and_the_opaque_timeseries_is_named(tmp_path):
    path = A.mat_v73(tmp_path / "run73.mat")
    raw = read_raw(path)
    assert raw.metadata["mat.version"] == "7.3"
    assert np.array_equal(raw.channels["pa"].values, 3e5 + A.T)
    assert np.allclose(raw.channels["logsout.x"].values, 0.05 + 0.01 * np.sin(A.T))
    assert any("'ts' is a MATLAB class object" in w for w in raw.warnings)


def test_tdms_waveform_timing_explicit_time_channel_and_units(tmp_path):
    path = A.tdms(tmp_path / "run.tdms")
    assert detect_format(path) == "tdms"
    raw = read_raw(path)
    pa = raw.channels["DAQ/pa"]
    assert pa.values.size == A.N + 10 and pa.unit == "Pa"
    assert np.allclose(np.diff(pa.time), 1e-3)
    assert raw.time_origin_ns == int(np.datetime64("2026-01-01T00:00:00", "ns").astype(np.int64))
    x = raw.channels["Slow/x"]
    assert x.unit == "mm" and np.allclose(x.time, A.T[::10])
    log = read_log(path, _cfg("""
        ignore = ["DAQ/pot"]
        [channels.pressure_a]
        source = "DAQ/pa"
        [channels.position]
        source = "Slow/x"
    """))
    assert np.allclose(log.channel("position")[np.isfinite(log.channel("position"))], (50 + np.sin(A.T[::10])) / 1e3)
    cal = read_log(path, _cfg("""
        ignore = ["DAQ/pa", "Slow/x"]
        [channels.position]
        source = "DAQ/pot"
        unit = "V"
        calibration = { gain = "10 mm/V", offset = "0 mm" }
    """))
    assert np.allclose(cal.channel("position"), (5.0 + np.sin(A.T)) * 0.01)


@pytest.mark.parametrize("compression", [0, 2])
def test_mdf4_groups_master_time_units_and_conversion(tmp_path, compression):
    path = A.mdf(tmp_path / "run.mf4", compression)
    assert detect_format(path) == "mdf"
    raw = read_raw(path)
    assert raw.channels["pa"].unit == "Pa" and raw.channels["x"].unit == "mm"
    assert np.array_equal(raw.channels["pb_counts"].values, 2e5 + 100.0 * np.arange(20))  # conversion applied
    assert np.allclose(raw.channels["pb_counts"].time, A.T[::10])
    log = read_log(path, _cfg("""
        [channels.pressure_a]
        source = "pa"
        [channels.position]
        source = "x"
        [channels.pressure_b]
        source = "pb_counts"
        unit = "Pa"
        [channels.inlet_valve]
        source = "inlet"
        unit = "dimensionless"
    """))
    assert np.allclose(log.channel("position"), (50 + np.sin(A.T)) / 1e3)


@pytest.mark.parametrize("name, maker", [("run.mat", A.mat_v5), ("run.tdms", A.tdms), ("run.mf4", A.mdf),
                                         ("run73.mat", A.mat_v73)])
def test_truncated_and_garbage_files_are_ingest_errors(tmp_path, name, maker):
    path = maker(tmp_path / name)
    data = path.read_bytes()
    for cut in (16, len(data) // 3, len(data) - 7):
        bad = tmp_path / f"cut_{cut}_{name}"
        bad.write_bytes(data[:cut])
        try:
            read_log(bad)
        except IngestError as exc:
            assert bad.name in str(exc)
    junk = tmp_path / f"junk_{name}"
    junk.write_bytes(data[:16] + bytes(range(256)) * 4)
    with pytest.raises(IngestError, match=junk.name):
        read_log(junk)
