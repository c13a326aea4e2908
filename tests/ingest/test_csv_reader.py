"""CSV reader: every layout variant, and every bad input with the line/column/time it names."""

from __future__ import annotations

import hashlib

import numpy as np
import pandas as pd
import pytest

from pipeline.ingest import read_log
from pipeline.ingest import csv_reader
from pipeline.ingest.config import parse_config
from pipeline.ingest.csv_reader import parse_csv, read_csv
from pipeline.ingest.errors import (
    ChannelUnitError,
    CsvFormatError,
    FileEmptyError,
    IngestError,
    NoMessagesError,
    NonFiniteValueError,
    NotALogError,
    TimestampError,
)
from pipeline.log import Log
from pipeline.logformat import read_csv_native, write_csv


def _write(tmp_path, name: str, text: str | bytes):
    path = tmp_path / name
    if isinstance(text, str):
        path.write_text(text, encoding="utf-8", newline="")
    else:
        path.write_bytes(text)
    return path


def _sample_log(n: int = 400, seed: int = 3) -> Log:
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 1000.0
    frame = pd.DataFrame(
        {
            "position": 0.05 * np.sin(2 * np.pi * 0.5 * t) + 1e-5 * rng.standard_normal(n),
            "velocity": 0.15 * np.cos(2 * np.pi * 0.5 * t) + 1e-4 * rng.standard_normal(n),
            "pressure_a": 101325.0 + 3e5 * rng.random(n),
            "truth/pressure_a": 101325.0 + 3e5 * rng.random(n),
            "inlet_valve": (rng.random(n) > 0.5).astype(float),
        },
        index=pd.Index(t, name="time"),
    )
    frame.iloc[10:14, frame.columns.get_loc("pressure_a")] = np.nan  # absent samples (gap)
    frame.iloc[::5, frame.columns.get_loc("truth/pressure_a")] = np.nan  # slower channel
    metadata = {"rig": "festo_slt20", "experiment": "csv_test", "seed": 3, "gains": {"k": [1.0, 2.5]}}
    return Log(frame, metadata, ["emulated"], "complete")


# ------------------------------------------------------------------ native layout


def test_native_csv_round_trip_is_exact(tmp_path):
    log = _sample_log()
    path = write_csv(log, tmp_path / "run.csv")
    got = read_log(path)
    reference = read_csv_native(path)
    assert list(got.data.columns) == list(reference.data.columns)
    # Python's float() (the native reader) is correctly rounded; so must the bulk parse be.
    assert np.array_equal(got.time, reference.time)
    for name in reference.data.columns:
        assert np.array_equal(got.channel(name), reference.channel(name), equal_nan=True), name
        assert np.array_equal(got.channel(name), log.channel(name), equal_nan=True), name
    for key in ("rig", "experiment", "seed", "gains"):
        assert got.metadata[key] == log.metadata[key]
    assert got.warnings[0] == "emulated"
    assert got.completeness == "complete"


def test_native_file_takes_the_bulk_path(tmp_path, monkeypatch):
    path = write_csv(_sample_log(), tmp_path / "run.csv")

    def refuse(*args, **kwargs):
        raise AssertionError("strict fallback used for a well-formed file")

    monkeypatch.setattr(csv_reader, "_strict_parse", refuse)
    raw = read_csv(path)
    assert set(raw.channels) == {"position", "velocity", "pressure_a", "truth/pressure_a", "inlet_valve"}


def test_absent_samples_are_dropped_from_the_source_channel(tmp_path):
    path = _write(tmp_path, "gap.csv", "time [s],position [m],pressure_a [kPa]\n0,1,100\n0.5,2,\n1.0,,300\n")
    raw = read_csv(path)
    t, v, unit = raw.channels["position"]
    assert t.tolist() == [0.0, 0.5] and v.tolist() == [1.0, 2.0] and unit == "m"
    t, v, unit = raw.channels["pressure_a"]
    assert t.tolist() == [0.0, 1.0] and v.tolist() == [100.0, 300.0] and unit == "kPa"
    log = read_log(path)
    # union axis, NaN where a channel has no sample, nothing invented
    assert log.time.tolist() == [0.0, 0.5, 1.0]
    assert np.array_equal(log.channel("position"), [1.0, 2.0, np.nan], equal_nan=True)
    assert np.array_equal(log.channel("pressure_a"), [1.0e5, np.nan, 3.0e5], equal_nan=True)


# ------------------------------------------------------------------ delimiters, headers, time units

_ROWS = [(0.0, 0.001, 200.5), (0.25, 0.002, 201.5), (0.75, 0.004, 202.0), (1.0, 0.008, 210.25)]


@pytest.mark.parametrize("delimiter", [",", ";", "\t"])
def test_delimiters_are_sniffed(tmp_path, delimiter):
    header = delimiter.join(["time [s]", "position [m]", "pressure_a [kPa]"])
    body = "\n".join(delimiter.join(repr(x) for x in row) for row in _ROWS)
    path = _write(tmp_path, "run.csv", header + "\n" + body + "\n")
    log = read_log(path)
    assert log.metadata["csv"]["delimiter"] == delimiter
    assert log.time.tolist() == [r[0] for r in _ROWS]  # irregular spacing kept as is
    assert log.channel("position").tolist() == [r[1] for r in _ROWS]
    assert np.allclose(log.channel("pressure_a"), [r[2] * 1000.0 for r in _ROWS], rtol=1e-15)


@pytest.mark.parametrize("suffix", [".txt", ".tsv"])
def test_txt_and_tsv_extensions(tmp_path, suffix):
    path = _write(tmp_path, "run" + suffix, "time [s]\tposition [mm]\n0\t1.5\n0.001\t2.5\n")
    log = read_log(path)
    assert log.channel("position").tolist() == [0.0015, 0.0025]


def test_time_in_ms_from_the_header(tmp_path):
    path = _write(tmp_path, "ms.csv", "time [ms],position [m]\n0,0.1\n1,0.2\n2.5,0.3\n")
    log = read_log(path)
    assert log.time.tolist() == [0.0, 0.001, 0.0025]
    assert log.metadata["csv"]["time_unit"] == "ms"


def test_time_column_named_t_and_first_column_with_a_time_unit(tmp_path):
    a = read_log(_write(tmp_path, "a.csv", "position [m],t [s]\n0.1,0\n0.2,1\n"))
    assert a.time.tolist() == [0.0, 1.0] and a.channel("position").tolist() == [0.1, 0.2]
    b = read_log(_write(tmp_path, "b.csv", "stamp [us],position [m]\n0,0.1\n500,0.2\n"))
    assert b.time.tolist() == [0.0, 0.0005]


def test_irregular_sampling_is_kept_exactly(tmp_path):
    rng = np.random.default_rng(11)
    t = np.cumsum(rng.uniform(0.5e-3, 1.5e-3, 300))
    x = np.sin(t)
    body = "".join(f"{ti!r},{xi!r}\n" for ti, xi in zip(t.tolist(), x.tolist()))
    log = read_log(_write(tmp_path, "irr.csv", "time [s],position [m]\n" + body))
    assert np.array_equal(log.time, t) and np.array_equal(log.channel("position"), x)
    info = log.metadata["channels"]["position"]
    assert info["regular"] is False
    assert info["n_gaps"] == 0  # uniform jitter of +-50 % is not a gap
    assert info["rate_hz"] == pytest.approx(1.0 / np.median(np.diff(t)))


def test_headerless_file_with_a_column_map(tmp_path):
    path = _write(tmp_path, "daq.csv", "0;1.0;14.7\n10;1.5;29.4\n20;2.0;44.1\n")
    config = parse_config(
        {
            "csv": {"columns": ["t", "pot", "pa"]},
            "time": {"source": "t", "unit": "ms"},
            "channels": {
                "position": {"source": "pot", "unit": "V", "calibration": {"gain": "10 mm/V", "offset": "-5 mm"}},
                "pressure_a": {"source": "pa", "unit": "psi"},
            },
        }
    )
    log = read_log(path, config)
    assert log.time.tolist() == pytest.approx([0.0, 0.01, 0.02], abs=1e-15)
    assert log.channel("position") == pytest.approx([0.005, 0.010, 0.015], rel=1e-12)
    psi = 4.4482216152605 / 0.0254**2  # lbf/in^2 in Pa, from the exact definitions
    assert log.channel("pressure_a") == pytest.approx([14.7 * psi, 29.4 * psi, 44.1 * psi], rel=1e-12)


def test_headerless_file_with_column_indices(tmp_path):
    path = _write(tmp_path, "daq.csv", "0.0\t3.0\t7\n0.5\t4.0\t8\n")
    config = parse_config(
        {
            "csv": {"header": False},
            "time": {"column": 0, "unit": "s"},
            "channels": {"position": {"column": 2, "unit": "in"}},
            "ignore": ["column_1"],
        }
    )
    log = read_log(path, config)
    assert log.channel("position") == pytest.approx([7 * 0.0254, 8 * 0.0254], rel=1e-15)
    assert log.metadata["ignored_sources"] == ["column_1"]


def test_header_names_replaced_by_config_columns(tmp_path):
    path = _write(tmp_path, "h.csv", "AI0,AI1\n0,5\n1,6\n")
    config = parse_config({"csv": {"columns": ["t", "pa"]}, "time": {"source": "t", "unit": "s"},
                           "channels": {"pressure_a": {"source": "pa", "unit": "bar"}}})
    log = read_log(path, config)
    assert log.channel("pressure_a").tolist() == [5e5, 6e5]


def test_decimal_comma_with_semicolons(tmp_path):
    path = _write(tmp_path, "eu.csv", "time [s];position [mm]\n0,0;1,5\n0,001;2,25\n")
    log = read_log(path)
    assert log.metadata["csv"]["decimal"] == ","
    assert log.channel("position") == pytest.approx([0.0015, 0.00225], rel=1e-15)
    assert log.time.tolist() == [0.0, 0.001]
    assert any("decimal comma" in w for w in log.warnings)


def test_crlf_bom_quotes_trailing_delimiter_and_blank_lines(tmp_path):
    text = '\ufeff# exported by LabDAQ\r\n"time [s]","position [m]",\r\n0,0.5,\r\n\r\n1,0.25,\r\n'
    log = read_log(_write(tmp_path, "win.csv", text))
    assert log.time.tolist() == [0.0, 1.0]
    assert log.channel("position").tolist() == [0.5, 0.25]
    assert log.metadata["file_comments"] == ["exported by LabDAQ"]


def test_whitespace_cells_read_through_the_strict_parser(tmp_path):
    # pyarrow refuses a blank-but-not-empty field; the strict parser reads it as absent
    path = _write(tmp_path, "ws.csv", "time [s],position [m],velocity [m/s]\n0, 1.0 ,2\n1,  ,3\n")
    log = read_log(path)
    assert np.array_equal(log.channel("position"), [1.0, np.nan], equal_nan=True)
    assert log.channel("velocity").tolist() == [2.0, 3.0]


def test_latin1_header(tmp_path):
    path = _write(tmp_path, "l1.csv", "# Temperatur \xb0C\ntime [s],position [m]\n0,1\n".encode("latin-1"))
    log = read_log(path)
    assert log.channel("position").tolist() == [1.0]


# ------------------------------------------------------------------ bad input


def _raises(exc_type, path, *fragments, config=None):
    with pytest.raises(exc_type) as info:
        read_log(path, config)
    message = str(info.value)
    assert str(path) in message, message
    for fragment in fragments:
        assert fragment in message, message
    return message


def test_empty_file(tmp_path):
    _raises(FileEmptyError, _write(tmp_path, "empty.csv", ""), "empty")


def test_header_only_and_comments_only(tmp_path):
    _raises(NoMessagesError, _write(tmp_path, "h.csv", "time [s],position [m]\n"), "no data rows")
    _raises(NoMessagesError, _write(tmp_path, "c.csv", "# format: \"x\"\n\n# nothing\n"), "no header")


def test_ragged_row_names_the_line(tmp_path):
    text = "# c1\n# c2\ntime [s],position [m]\n0,1\n\n0.1,2,3\n0.2,3\n"
    _raises(CsvFormatError, _write(tmp_path, "rag.csv", text), "line 6", "3 fields", "header has 2")
    text = "time [s],position [m],velocity [m/s]\n0,1,2\n0.1,2\n"
    _raises(CsvFormatError, _write(tmp_path, "short.csv", text), "line 3", "2 fields")


def test_non_numeric_cell_names_line_and_column(tmp_path):
    text = "time [s],position [m],velocity [m/s]\n0,1,2\n0.1,2,3\n0.2,3,oops\n"
    _raises(CsvFormatError, _write(tmp_path, "nn.csv", text), "line 4", "column 3", "'velocity'", "'oops'")
    _raises(CsvFormatError, _write(tmp_path, "us.csv", "time [s],position [m]\n0,1_000\n"), "line 2", "'1_000'")


def test_empty_time_field(tmp_path):
    _raises(CsvFormatError, _write(tmp_path, "t.csv", "time [s],position [m]\n0,1\n,2\n"), "line 3", "empty time")


def test_decreasing_and_repeated_time_name_the_line_and_times(tmp_path):
    _raises(TimestampError, _write(tmp_path, "d.csv", "time [s],position [m]\n0,1\n0.2,2\n0.1,3\n"),
            "line 4", "goes back", "t = 0.1 s", "after 0.2 s")
    _raises(TimestampError, _write(tmp_path, "r.csv", "# x\ntime [ms],position [m]\n0,1\n5,2\n5,3\n"),
            "line 5", "repeats", "t = 5.0 ms")
    _raises(TimestampError, _write(tmp_path, "n.csv", "time [s],position [m]\n0,1\nnan,2\n"), "line 3", "nan")


def test_nan_and_inf_samples_become_gaps_with_a_warning(tmp_path):
    """Issue 10: a dropout (NaN) or an out-of-range reading (inf) is a gap named in a warning, not a refusal."""
    from pipeline.ingest import read_log

    text = "time [s],position [m],pressure_a [Pa]\n0,1,1e5\n0.5,nan,1e5\n1.0,2,inf\n1.5,3,1e5\n"
    log = read_log(_write(tmp_path, "nan.csv", text))
    assert np.isnan(log.channel("position")[1]) and np.isnan(log.channel("pressure_a")[2])
    assert log.metadata["channels"]["position"]["samples"] == 3
    (note,) = [w for w in log.warnings if "'position'" in w and "non-finite" in w]
    assert "1 non-finite sample(s)" in note and "t = 0.5 s" in note and "gaps" in note
    assert any("'pressure_a'" in w and "t = 1 s" in w for w in log.warnings)


def test_all_nan_channel_is_absent_with_a_warning(tmp_path):
    from pipeline.ingest import read_log

    text = "time [s],position [m],pressure_a [Pa]\n0,1,nan\n0.5,2,nan\n1.0,3,nan\n"
    log = read_log(_write(tmp_path, "allnan.csv", text))
    assert not log.has("pressure_a") and log.has("position")
    assert any("'pressure_a'" in w and "treated as absent" in w for w in log.warnings)
    text = "time [s],position [m]\n0,nan\n0.5,nan\n"
    _raises(NoMessagesError, _write(tmp_path, "none.csv", text), "no finite sample")


def test_headerless_without_config(tmp_path):
    _raises(CsvFormatError, _write(tmp_path, "hl.csv", "0,1\n1,2\n"), "line 1", "no header")


def test_no_time_column(tmp_path):
    _raises(CsvFormatError, _write(tmp_path, "nt.csv", "position [m],velocity [m/s]\n0,1\n"), "no time column")


def test_missing_and_wrong_units(tmp_path):
    _raises(ChannelUnitError, _write(tmp_path, "u1.csv", "time,position [m]\n0,1\n"), "'time'", "no unit")
    _raises(ChannelUnitError, _write(tmp_path, "u2.csv", "time [s],position\n0,1\n"), "'position'", "no unit")
    _raises(ChannelUnitError, _write(tmp_path, "u3.csv", "time [s],position [Pa]\n0,1\n"), "'position'", "'Pa'")
    _raises(ChannelUnitError, _write(tmp_path, "u4.csv", "time [s],pressure_a [blargh]\n0,1\n"),
            "'pressure_a'", "'blargh'")
    _raises(ChannelUnitError, _write(tmp_path, "u5.csv", "time [kg],position [m]\n0,1\n"), "'time'", "not a unit of time")


def test_bad_header_fields(tmp_path):
    _raises(CsvFormatError, _write(tmp_path, "dup.csv", "time [s],position [m],position [mm]\n0,1,2\n"),
            "line 1", "repeated")
    _raises(CsvFormatError, _write(tmp_path, "blank.csv", "time [s],,position [m]\n0,1,2\n"), "empty column name")


def test_binary_file_with_csv_extension(tmp_path):
    _raises(NotALogError, _write(tmp_path, "bin.csv", b"\x00\x01\x02PK\x03\x04" * 10), "not a text file")


def test_errors_are_ingest_errors_with_exit_code_2(tmp_path):
    with pytest.raises(IngestError) as info:
        read_log(_write(tmp_path, "rag.csv", "time [s],position [m]\n0,1,2\n"))
    assert info.value.exit_code == 2


def test_parse_csv_reports_layout(tmp_path):
    table = parse_csv(_write(tmp_path, "p.csv", "time [ms];x [V];y\n0;1;2\n1;2;3\n"))
    assert table.delimiter == ";" and table.header and table.time_unit == "ms"
    assert [(c.name, c.unit) for c in table.columns] == [("x", "V"), ("y", None)]


@pytest.mark.parametrize("piece", [7, 64, 1000])
def test_piecewise_parse_matches_a_single_piece(tmp_path, monkeypatch, piece):
    # Pieces shorter than a line (buffer growth), row estimates too small (block growth),
    # absent samples in later pieces only (mask created late), a last line without newline.
    rng = np.random.default_rng(piece)
    lines = ["# c", "time [s],position [m],pressure_a [Pa]"]
    for k in range(300):
        pos = "" if k in (250, 251) else repr(float(rng.standard_normal()))
        width = "0" * int(rng.integers(0, 40))  # variable line lengths
        lines.append(f"{k / 1000!r},{pos},1{width}.5")
    path = _write(tmp_path, "pieces.csv", "\n".join(lines))
    whole = read_csv(path)
    monkeypatch.setattr(csv_reader, "_PIECE_BYTES", piece)
    for workers in (1, 3):
        monkeypatch.setattr(csv_reader, "_PARSE_WORKERS", workers)
        pieces, digest = csv_reader.read_csv_with_sha256(path)
        for name in ("position", "pressure_a"):
            a, b = whole.channels[name], pieces.channels[name]
            assert np.array_equal(a.time, b.time) and np.array_equal(a.values, b.values), name
        assert digest == hashlib.sha256(path.read_bytes()).hexdigest()  # hashed on the parsing pass
    assert whole.channels["position"].time.size == 298 and whole.channels["pressure_a"].time.size == 300


def test_read_log_frame_does_not_alias_a_reused_raw(tmp_path):
    from pipeline.ingest.canonical import to_canonical

    raw = read_csv(_write(tmp_path, "a.csv", "time [s],position [m]\n0,1\n1,2\n"))
    log = to_canonical(raw)
    log.data.iloc[0, 0] = 99.0
    assert raw.channels["position"].values[0] == 1.0
