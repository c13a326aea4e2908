"""derived.mcap's writer (pipeline.logformat.derived.write_derived_mcap, moved from pipeline.run): native v2 layout."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pipeline.errors import BadInputError
from pipeline.log import CHANNELS
from pipeline.logformat import read_mcap_native
from pipeline.logformat.derived import DERIVED_DECIMALS, write_derived_mcap


def _columns(n=5000, seed=1):
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 1e-3
    cols = {
        "position": 0.075 + 0.03 * np.sin(2 * np.pi * t) + 1e-6 * rng.standard_normal(n),
        "pressure_a": 4e5 + 1e5 * rng.standard_normal(n),
        "valve_area": 1e-6 * np.sin(7 * t),
        "observer/energy/pressure_b": -np.abs(1e5 * rng.standard_normal(n)) + 1e6,  # large values
        "condition/acceleration": 3.0 * rng.standard_normal(n),  # negative and small values
    }
    cols["pressure_a"][[3, 17, n - 7]] = np.nan  # absent samples
    return t, cols


def _read(path):
    from mcap.reader import make_reader

    with open(path, "rb") as stream:
        reader = make_reader(stream, validate_crcs=True)
        summary = reader.get_summary()
        msgs = {}
        for _, channel, message in reader.iter_messages():
            msgs.setdefault(channel.topic, []).append((message.log_time, message.sequence,
                                                       json.loads(message.data), message.data))
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    return summary, msgs, meta


def test_native_layout_round_trip_through_read_mcap_native(tmp_path):
    t, cols = _columns()
    md = {"rig": "festo_slt20", "experiment": "x", "seed": 3, "gains": {"k": [1, 2.5]}}
    path = write_derived_mcap(cols, t, tmp_path / "native.mcap", md, prefix="", format_name="pipeline-native-mcap",
                              warnings=["w1"], completeness="complete")
    log = read_mcap_native(path)
    assert log.metadata["seed"] == 3 and log.metadata["gains"] == {"k": [1, 2.5]}
    assert log.warnings == ["w1"] and log.completeness == "complete"
    np.testing.assert_allclose(log.time, t, rtol=0, atol=0.5e-9)  # 9 decimals of seconds
    for name, values in cols.items():
        step = 10.0 ** -DERIVED_DECIMALS[CHANNELS[name].unit]
        got = log.channel(name)
        assert np.array_equal(np.isnan(got), np.isnan(values))
        ok = ~np.isnan(values)
        # fixed decimals: within half a unit of the last decimal (plus float rounding of the product)
        assert np.max(np.abs(got[ok] - values[ok])) <= 0.5 * step + 4e-16 * np.max(np.abs(values[ok]))


def test_prefixed_topics_batches_indexes_and_text(tmp_path):
    t, cols = _columns(n=40000)  # several chunks
    path = write_derived_mcap(cols, t, tmp_path / "d.mcap", {"rig": "festo_slt20"}, chunk_size=256 * 1024)
    summary, msgs, meta = _read(path)
    assert {c.topic for c in summary.channels.values()} == {f"/derived/{c}" for c in cols}
    assert all(c.message_encoding == "json" for c in summary.channels.values())
    assert {s.name for s in summary.schemas.values()} == {f"pipeline.Samples[{CHANNELS[c].unit}]" for c in cols}
    assert len(summary.chunk_indexes) > 2
    # message indexes: every chunk index points at one per channel it holds (what McapIndexedReader needs)
    assert all(ci.message_index_offsets and ci.message_index_length > 0 for ci in summary.chunk_indexes)
    assert meta["pipeline.logformat"]["format"] == "pipeline-derived-mcap"
    assert meta["pipeline.logformat"]["format_version"] == "2"
    for name, values in cols.items():
        got = msgs[f"/derived/{name}"]
        assert [g[1] for g in got] == list(range(len(got)))  # per-channel sequence
        assert len(got) == 40  # 1000 samples per message
        ok = np.isfinite(values)
        times = np.concatenate([g[2]["t"] for g in got])
        np.testing.assert_allclose(times, t[ok], rtol=0, atol=0.5e-9)
        # log_time: the first sample of each message, in ns
        assert [g[0] for g in got] == [int(round(g[2]["t"][0] * 1e9)) for g in got]
    assert summary.statistics.message_count == sum(len(v) for v in msgs.values())
    # the text is "%.nf" of the value for these (no ties)
    first = msgs["/derived/condition/acceleration"][0][3]
    vals = cols["condition/acceleration"][:1000]
    assert first.split(b'"value":[')[1][:-2] == b",".join(b"%.5f" % v for v in vals)


def test_time_order_across_channels(tmp_path):
    t, cols = _columns(n=3300)
    path = write_derived_mcap(cols, t, tmp_path / "o.mcap", {})
    from mcap.reader import make_reader

    with open(path, "rb") as stream:
        stamps = [m.log_time for _, _, m in make_reader(stream).iter_messages(log_time_order=False)]
    assert stamps == sorted(stamps) and len(stamps) == 4 * len(cols)


def test_deterministic_bytes(tmp_path):
    t, cols = _columns(n=3000)
    a = write_derived_mcap(cols, t, tmp_path / "a.mcap", {"rig": "x", "seed": 1})
    b = write_derived_mcap(dict(reversed(list(cols.items()))), t, tmp_path / "b.mcap", {"seed": 1, "rig": "x"})
    assert a.read_bytes() == b.read_bytes()


def test_no_columns_still_a_valid_file(tmp_path):
    path = write_derived_mcap({}, np.arange(10) * 1e-3, tmp_path / "e.mcap", {"rig": "x"})
    summary, msgs, _ = _read(path)
    assert msgs == {} and summary.statistics.message_count == 0


def test_refuses_bad_input(tmp_path):
    t = np.arange(5) * 1e-3
    with pytest.raises(BadInputError):
        write_derived_mcap({"not/a/channel": np.zeros(5)}, t, tmp_path / "x.mcap", {})
    with pytest.raises(BadInputError):
        write_derived_mcap({"position": np.zeros(5)}, np.zeros(5), tmp_path / "x.mcap", {})
    assert not (tmp_path / "x.mcap").exists()


def test_values_too_large_for_fixed_decimals_still_exact_to_the_decimal(tmp_path):
    # 1e14 Pa * 10 = 1e15 < 2**53: integer path; 1e16 Pa * 10 > 2**53: "%.1f" fallback
    t = np.arange(4) * 1e-3
    vals = np.array([1e14 + 0.1, 1e16, -3.25, 0.0])
    path = write_derived_mcap({"pressure_a": vals}, t, tmp_path / "big.mcap", {}, prefix="",
                              format_name="pipeline-native-mcap", warnings=[])
    got = read_mcap_native(path).channel("pressure_a")
    np.testing.assert_array_equal(got, [float("%.1f" % v) for v in vals])


def test_rounded_as_written_is_what_a_reader_parses_back_from_derived_mcap(tmp_path):
    """derived.parquet's computed columns (rounded_as_written) are bit for bit derived.mcap's values."""
    from pipeline.logformat.derived import rounded_as_written

    t, cols = _columns(4000, seed=7)
    cols["observer/energy/pressure_b"][:8] = [0.05, -0.05, 0.15, -0.0, 1e-9, 2.5e5 + 0.05, -1e-3, 0.25]  # ties, zeros
    path = write_derived_mcap(cols, t, tmp_path / "d.mcap", {"rig": "x"}, prefix="",  # the same texts, readable
                              format_name="pipeline-native-mcap", warnings=[])
    got = read_mcap_native(path)
    for name, values in cols.items():
        mine = rounded_as_written(values, CHANNELS[name].unit)
        ok = np.isfinite(values)
        np.testing.assert_array_equal(mine[ok], got.channel(name)[ok], err_msg=name)
        assert not np.any(np.signbit(mine[ok]) & (mine[ok] == 0.0)), name  # "0.0" parses to +0
        assert np.all(np.isnan(mine[~ok]))
    big = np.array([1e16, np.inf, -np.inf, 3.14159])
    np.testing.assert_array_equal(rounded_as_written(big, "Pa"), [1e16, np.inf, -np.inf, 3.1])  # unchanged past 2**53
    np.testing.assert_array_equal(rounded_as_written(big, "no-such-unit"), big)


def test_derived_parquet_options_and_row_groups(tmp_path):
    """BYTE_STREAM_SPLIT, no dictionary, zstd, fixed row groups, the decimals in the schema metadata."""
    import pandas as pd
    import pyarrow.parquet as pq

    from pipeline.logformat.derived import PARQUET_ROW_GROUP_ROWS
    from pipeline.run import write_derived_parquet

    n = PARQUET_ROW_GROUP_ROWS + 1234
    rng = np.random.default_rng(2)
    frame = pd.DataFrame({"position": rng.standard_normal(n), "observer/energy/pressure_a": 1e5 + rng.standard_normal(n)},
                         index=pd.Index(np.arange(n) * 1e-3, name="time"))
    path = write_derived_parquet(frame, tmp_path / "d.parquet", {"experiment": "x"})
    meta = pq.ParquetFile(path).metadata
    assert [meta.row_group(i).num_rows for i in range(meta.num_row_groups)] == [PARQUET_ROW_GROUP_ROWS, 1234]
    col = meta.row_group(0).column(1)
    assert col.compression == "ZSTD" and "BYTE_STREAM_SPLIT" in col.encodings and "RLE_DICTIONARY" not in col.encodings
    schema = pq.read_schema(path).metadata
    assert json.loads(schema[b"pipeline.decimals"]) == {"observer/energy/pressure_a": DERIVED_DECIMALS["Pa"]}
    back = pd.read_parquet(path)
    np.testing.assert_array_equal(back["position"], frame["position"])  # input channels bit for bit
    np.testing.assert_array_equal(back["observer/energy/pressure_a"],
                                  np.rint(frame["observer/energy/pressure_a"].to_numpy() * 10) / 10)
