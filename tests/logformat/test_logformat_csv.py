"""Native CSV layout: header, round trip, gaps, metadata, determinism."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from pipeline.errors import BadInputError
from pipeline.log import CHANNELS, Log
from pipeline.logformat import COMPACT_DECIMALS, read_csv_native, write_csv

from logformat_samples import expected_metadata, make_log


@pytest.fixture
def log() -> Log:
    return make_log()


def test_header_line(tmp_path, log):
    lines = write_csv(log, tmp_path / "run.csv").read_text(encoding="utf-8").split("\n")
    header = next(line for line in lines if not line.startswith("#"))
    assert header == (
        "time [s],position [m],acceleration [m/s^2],pressure_a [Pa],valve_area [m^2],"
        "inlet_valve [1],truth/pressure_a [Pa],truth/temperature_a [K],"
        "truth/mass_flow_inlet [kg/s],estimate/pressure_a [Pa]"
    )
    assert lines[0] == '# format: "pipeline-native-csv"'
    assert lines[1] == "# format_version: 1"
    assert '# meta.numeric_string: "42"' in lines and "# meta.seed: 7" in lines


def test_round_trip_exact(tmp_path, log):
    back = read_csv_native(write_csv(log, tmp_path / "run.csv"))
    expected = log.data[[c for c in CHANNELS if c in log.data.columns]]
    assert list(back.data.columns) == list(expected.columns)
    np.testing.assert_array_equal(back.time, log.time)  # repr: exact, time included
    np.testing.assert_array_equal(back.data.to_numpy(), expected.to_numpy())  # NaN == NaN here
    assert back.metadata == expected_metadata(log)
    assert back.warnings == log.warnings and back.completeness == "complete"


def test_gaps_are_empty_fields(tmp_path):
    frame = pd.DataFrame({"position": [0.5, np.nan, 0.25], "truth/pressure_a": [np.nan, 2e5, 3e5]},
                         index=[0.0, 0.001, 0.002])
    text = write_csv(Log(frame, {}), tmp_path / "gap.csv").read_text()
    assert text.endswith("time [s],position [m],truth/pressure_a [Pa]\n0.0,0.5,\n0.001,,200000.0\n0.002,0.25,300000.0\n")
    back = read_csv_native(tmp_path / "gap.csv")
    np.testing.assert_array_equal(back.data.to_numpy(), frame.to_numpy())


def test_round_trip_compact_within_resolution(tmp_path, log):
    back = read_csv_native(write_csv(log, tmp_path / "run.csv", decimals=COMPACT_DECIMALS))
    np.testing.assert_allclose(back.time, log.time, rtol=0, atol=0.5e-9)
    for name in log.data.columns:
        half = 0.5 * 10.0 ** -COMPACT_DECIMALS[CHANNELS[name].unit]
        want = log.channel(name)
        np.testing.assert_array_equal(np.isnan(back.channel(name)), np.isnan(want))
        np.testing.assert_allclose(back.channel(name), want, rtol=0, atol=half * (1 + 1e-6) + 1e-9, err_msg=name)
    # position to 1e-9 m and pressure to 1e-3 Pa as required of the datasets
    assert 0.5 * 10.0 ** -COMPACT_DECIMALS["m"] < 1e-9 and 0.5 * 10.0 ** -COMPACT_DECIMALS["Pa"] < 1e-3


def test_deterministic_bytes(tmp_path, log):
    a = write_csv(log, tmp_path / "a.csv").read_bytes()
    shuffled = Log(log.data[log.data.columns[::-1]], dict(reversed(list(log.metadata.items()))), list(log.warnings))
    assert write_csv(make_log(), tmp_path / "b.csv").read_bytes() == a
    assert write_csv(shuffled, tmp_path / "c.csv").read_bytes() == a


def test_pandas_reads_it_with_comment_skipping(tmp_path, log):
    frame = pd.read_csv(write_csv(log, tmp_path / "run.csv"), comment="#")
    assert frame.columns[0] == "time [s]" and "position [m]" in frame.columns
    assert len(frame) == len(log.data)


def test_reader_converts_header_units(tmp_path):
    path = tmp_path / "mm.csv"
    path.write_text('# format: "pipeline-native-csv"\n# format_version: 1\n'
                    "time [ms],position [mm],pressure_a [kPa]\n0,1.5,101.325\n10,2.5,200\n")
    back = read_csv_native(path)
    np.testing.assert_allclose(back.time, [0.0, 0.01])
    np.testing.assert_allclose(back.channel("position"), [1.5e-3, 2.5e-3])
    np.testing.assert_allclose(back.channel("pressure_a"), [101325.0, 200000.0])


@pytest.mark.parametrize(
    "text",
    [
        "time [s],position [m]\n0,1\n",  # no format line
        '# format: "pipeline-native-csv"\n# format_version: 1\ntime [s],pos [m]\n0,1\n',
        '# format: "pipeline-native-csv"\n# format_version: 1\ntime [s],position [Pa]\n0,1\n',
        '# format: "pipeline-native-csv"\n# format_version: 1\ntime,position\n0,1\n',
        '# format: "pipeline-native-csv"\n# format_version: 1\ntime [s],position [m]\n0,1,2\n',
        '# format: "pipeline-native-csv"\n# format_version: 1\ntime [s],position [m]\n,1\n',
        '# format: "pipeline-native-csv"\n# format_version: 1\ntime [s],position [m]\n0,x\n',
    ],
)
def test_reader_refuses_other_layouts(tmp_path, text):
    path = tmp_path / "x.csv"
    path.write_text(text)
    with pytest.raises(BadInputError):
        read_csv_native(path)


def test_metadata_key_with_colon_is_refused(tmp_path):
    log = make_log(n=3)
    with pytest.raises(BadInputError, match="a:b"):
        write_csv(Log(log.data, {"a:b": 1}), tmp_path / "x.csv")
    assert not (tmp_path / "x.csv").exists()


def test_empty_log(tmp_path):
    log = Log(pd.DataFrame({"position": []}, index=pd.Index([], dtype=float)), {"rig": "x"})
    back = read_csv_native(write_csv(log, tmp_path / "e.csv"))
    assert list(back.data.columns) == ["position"] and len(back.data) == 0
