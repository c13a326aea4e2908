"""Native MCAP layout version 1 (one message per sample): round trip, the documented structure, determinism, CRCs.

Version 2 (the default) is tested in test_logformat_mcap_v2.py."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from mcap.reader import make_reader
from mcap.records import Chunk, DataEnd
from mcap.stream_reader import StreamReader

from pipeline.errors import BadInputError
from pipeline.log import CHANNELS, Log
from pipeline.logformat import COMPACT_DECIMALS, file_sha256, read_mcap_native
from pipeline.logformat import write_mcap as _write_mcap

from logformat_samples import START_NS, expected_metadata, make_log


def write_mcap(*args, **kwargs):
    """The v1 writer (these tests are about layout version 1)."""
    return _write_mcap(*args, version=1, **kwargs)


@pytest.fixture
def log() -> Log:
    return make_log()


def canonical(log: Log) -> pd.DataFrame:
    return log.data[[c for c in CHANNELS if c in log.data.columns]]


def assert_same_gaps_and_values(back: Log, log: Log, atol: dict[str, float] | None = None) -> None:
    expected = canonical(log)
    assert list(back.data.columns) == list(expected.columns)
    for name in expected.columns:
        got, want = back.channel(name), expected[name].to_numpy(dtype=float)
        np.testing.assert_array_equal(np.isnan(got), np.isnan(want), err_msg=name)
        tol = 0.0 if atol is None else atol[CHANNELS[name].unit]
        np.testing.assert_allclose(got, want, rtol=0, atol=tol, err_msg=name)


def test_round_trip_exact(tmp_path, log):
    path = write_mcap(log, tmp_path / "run.mcap")
    back = read_mcap_native(path)
    assert_same_gaps_and_values(back, log)  # repr payloads: bit-exact
    # 1 ns time base
    np.testing.assert_allclose(back.time, log.time, rtol=0, atol=0.5e-9)
    assert back.metadata == expected_metadata(log)
    assert type(back.metadata["numeric_string"]) is str and type(back.metadata["seed"]) is int
    assert back.warnings == log.warnings and back.completeness == log.completeness
    assert np.signbit(back.channel("position")[0])  # -0.0 survives


def test_round_trip_compact_within_stated_resolution(tmp_path, log):
    back = read_mcap_native(write_mcap(log, tmp_path / "run.mcap", decimals=COMPACT_DECIMALS))
    half_quantum = {unit: 0.5 * 10.0**-n * (1 + 1e-6) for unit, n in COMPACT_DECIMALS.items()}
    # the needs stated for the datasets: position to 1e-9 m, pressures to 1e-3 Pa
    assert half_quantum["m"] < 1e-9 and half_quantum["Pa"] < 1e-3
    # pressures ~5e5 Pa carry float64 rounding of ~6e-11 Pa on top of the quantum
    assert_same_gaps_and_values(back, log, atol={u: q + 1e-9 for u, q in half_quantum.items()})


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_round_trip_each_compression(tmp_path, compression):
    log = make_log(n=50)
    back = read_mcap_native(write_mcap(log, tmp_path / "run.mcap", compression=compression))
    assert_same_gaps_and_values(back, log)
    with open(tmp_path / "run.mcap", "rb") as stream:
        chunks = [r for r in StreamReader(stream, emit_chunks=True).records if isinstance(r, Chunk)]
    assert chunks and all(c.compression == ("" if compression == "none" else compression) for c in chunks)


def test_documented_structure(tmp_path, log):
    path = write_mcap(log, tmp_path / "run.mcap")
    with open(path, "rb") as stream:
        reader = make_reader(stream, validate_crcs=True)
        header = reader.get_header()
        summary = reader.get_summary()
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        messages = list(reader.iter_messages())
    assert header.profile == "" and header.library == "pipeline-logformat/1"

    topics = {ch.topic: ch for ch in summary.channels.values()}
    assert set(topics) == {"/" + name for name in log.data.columns}
    for name in log.data.columns:
        ch = topics["/" + name]
        unit = CHANNELS[name].unit
        assert ch.message_encoding == "json"
        assert ch.metadata["unit"] == unit and ch.metadata["description"] == CHANNELS[name].description
        schema = summary.schemas[ch.schema_id]
        assert schema.name == f"pipeline.Sample[{unit}]" and schema.encoding == "jsonschema"
        assert json.loads(schema.data)["properties"]["value"]["unit"] == unit
    # one schema per unit present
    assert len(summary.schemas) == len({CHANNELS[c].unit for c in log.data.columns})

    # one message per non-NaN sample, time = start + t in ns, log_time == publish_time
    counts = log.data.notna().sum()
    assert summary.statistics.message_count == int(counts.sum())
    per_topic: dict[str, list] = {}
    for _, channel, message in messages:
        per_topic.setdefault(channel.topic, []).append(message)
    for name in log.data.columns:
        got = per_topic.get("/" + name, [])
        present = log.data[name].notna().to_numpy()
        assert len(got) == counts[name]
        want_ns = START_NS + np.rint(log.time[present] * 1e9).astype(np.int64)
        assert [m.log_time for m in got] == want_ns.tolist()
        assert all(m.publish_time == m.log_time for m in got)
        assert [m.sequence for m in got] == list(range(len(got)))
        payloads = [json.loads(m.data) for m in got]
        assert all(set(p) == {"value"} for p in payloads)
        assert [p["value"] for p in payloads] == log.data[name][present].tolist()

    rig = metadata["rig"]
    assert rig["rig"] == "festo_slt20" and rig["seed"] == "7" and rig["numeric_string"] == "42"
    assert json.loads(rig["gains"]) == {"lambda": 30.0, "eta": [1.5, 2.5]}
    fmt = metadata["pipeline.logformat"]
    assert fmt["format"] == "pipeline-native-mcap" and fmt["format_version"] == "1"
    # message indexes (one per channel per chunk): what @mcap/core's McapIndexedReader requires
    assert all(ci.message_index_offsets for ci in summary.chunk_indexes)
    assert "numeric_string" not in json.loads(fmt["json_keys"])


def test_payloads_validate_against_their_schema(tmp_path):
    jsonschema = pytest.importorskip("jsonschema")
    path = write_mcap(make_log(n=20), tmp_path / "run.mcap")
    with open(path, "rb") as stream:
        for schema, _, message in make_reader(stream).iter_messages():
            jsonschema.validate(json.loads(message.data), json.loads(schema.data))
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate({"value": "1.0"}, json.loads(schema.data))


def test_messages_in_time_order(tmp_path, log):
    path = write_mcap(log, tmp_path / "run.mcap")
    with open(path, "rb") as stream:
        stamps = [m.log_time for _, _, m in make_reader(stream).iter_messages(log_time_order=False)]
    assert stamps == sorted(stamps)


def test_deterministic_bytes(tmp_path, log):
    a = write_mcap(log, tmp_path / "a.mcap")
    b = write_mcap(make_log(), tmp_path / "b.mcap")  # an equal log built afresh
    shuffled = Log(log.data[log.data.columns[::-1]], dict(reversed(list(log.metadata.items()))),
                   list(log.warnings), log.completeness)
    c = write_mcap(shuffled, tmp_path / "c.mcap")  # column and key order do not matter
    assert a.read_bytes() == b.read_bytes() == c.read_bytes()
    assert file_sha256(a) == file_sha256(c)
    changed = make_log()
    changed.data.iloc[3, 1] += 1e-9
    assert write_mcap(changed, tmp_path / "d.mcap").read_bytes() != a.read_bytes()


def test_crcs_present_and_checked(tmp_path):
    log = make_log(n=30)
    path = write_mcap(log, tmp_path / "run.mcap", compression="none")
    with open(path, "rb") as stream:
        records = list(StreamReader(stream, emit_chunks=True, validate_crcs=True).records)
    chunks = [r for r in records if isinstance(r, Chunk)]
    data_end = next(r for r in records if isinstance(r, DataEnd))
    assert chunks and all(c.uncompressed_crc != 0 for c in chunks)
    assert data_end.data_section_crc != 0
    # change one digit of one payload: still valid JSON, only a CRC can tell
    raw = path.read_bytes()
    value = float(log.channel("pressure_a")[0])
    old = b'{"value":%r}' % value
    assert raw.count(old) == 1
    new = old.replace(b"1", b"2", 1) if b"1" in old[9:] else old.replace(b"0", b"9", 1)
    assert len(new) == len(old) and new != old
    path.write_bytes(raw.replace(old, new))
    with pytest.raises(BadInputError, match="crc|CRC"):
        read_mcap_native(path)


def test_channel_without_samples_and_empty_rows(tmp_path):
    t = np.arange(4) / 100.0
    frame = pd.DataFrame(
        {"position": [0.1, np.nan, 0.3, 0.4], "truth/velocity": [np.nan] * 4}, index=t
    )
    back = read_mcap_native(write_mcap(Log(frame, {}), tmp_path / "run.mcap"))
    # the all-NaN channel is kept (topic without messages); the all-NaN instant is gone
    assert list(back.data.columns) == ["position", "truth/velocity"]
    np.testing.assert_allclose(back.time, [0.0, 0.02, 0.03], atol=1e-12)
    assert np.isnan(back.channel("truth/velocity")).all()
    np.testing.assert_array_equal(back.channel("position"), [0.1, 0.3, 0.4])


def test_empty_log(tmp_path):
    back = read_mcap_native(write_mcap(Log(pd.DataFrame(index=pd.Index([], dtype=float)), {"rig": "x"}), tmp_path / "e.mcap"))
    assert back.data.shape == (0, 0) and back.metadata == {"rig": "x"}


def test_observer_mode_log_has_no_chamber_sensors(tmp_path):
    log = make_log(n=30)
    observer = Log(log.data.drop(columns=["pressure_a"]), dict(log.metadata, mode="observer"))
    back = read_mcap_native(write_mcap(observer, tmp_path / "obs.mcap"))
    assert not back.has("pressure_a") and back.has("estimate/pressure_a") and back.has("truth/pressure_a")


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda d, m: d.rename(columns={"position": "pos"}), "pos"),
        (lambda d, m: d.assign(position=np.where(np.arange(len(d)) == 3, np.inf, d["position"])), "infinite"),
        (lambda d, m: d.iloc[::-1], "increasing"),
        (lambda d, m: d.set_axis(np.r_[np.nan, d.index[1:]], axis=0), "non-finite"),
    ],
)
def test_bad_logs_are_refused(tmp_path, log, mutate, message):
    bad = Log(mutate(log.data, log.metadata), log.metadata)
    with pytest.raises(BadInputError, match=message):
        write_mcap(bad, tmp_path / "bad.mcap")
    assert not (tmp_path / "bad.mcap").exists()


@pytest.mark.parametrize(
    "metadata",
    [{"x": float("nan")}, {"x": object()}, {3: "a"}, {"start_time_ns": -1}, {"start_time_ns": 1.5}],
)
def test_bad_metadata_is_refused(tmp_path, metadata):
    log = make_log(n=5, start_ns=None)
    with pytest.raises(BadInputError):
        write_mcap(Log(log.data, metadata), tmp_path / "bad.mcap")


def test_sub_nanosecond_spacing_is_refused(tmp_path):
    frame = pd.DataFrame({"position": [0.0, 1.0]}, index=[0.0, 1e-10])
    with pytest.raises(BadInputError, match="nanosecond"):
        write_mcap(Log(frame, {}), tmp_path / "x.mcap")


def test_reader_refuses_foreign_mcap(tmp_path):
    from mcap.writer import Writer

    path = tmp_path / "foreign.mcap"
    with open(path, "wb") as stream:
        writer = Writer(stream)
        writer.start()
        sid = writer.register_schema("x", "jsonschema", b"{}")
        cid = writer.register_channel("/position", "json", sid)
        writer.add_message(cid, 0, b'{"value":1.0}', 0)
        writer.finish()
    with pytest.raises(BadInputError, match="native"):
        read_mcap_native(path)
