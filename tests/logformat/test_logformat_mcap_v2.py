"""Native MCAP layout version 2 (batched per-channel arrays, the default): exact round trip, structure, ingest."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from mcap.reader import make_reader
from mcap.records import Chunk
from mcap.stream_reader import StreamReader

from pipeline.errors import BadInputError
from pipeline.ingest import read_log
from pipeline.log import CHANNELS, Log
from pipeline.logformat import COMPACT_DECIMALS, read_mcap_native, write_mcap

from logformat_samples import START_NS, expected_metadata, make_log


def canonical(log: Log) -> pd.DataFrame:
    return log.data[[c for c in CHANNELS if c in log.data.columns]]


def assert_bits_equal(back: Log, log: Log) -> None:
    expected = canonical(log)
    assert list(back.data.columns) == list(expected.columns)
    got, want = back.data.to_numpy(), expected.to_numpy()
    assert np.array_equal(np.isnan(got), np.isnan(want))
    ok = ~np.isnan(want)
    assert np.array_equal(got[ok].view(np.int64), want[ok].view(np.int64))  # bit for bit, -0.0 included


def test_default_is_v2_and_round_trip_is_exact(tmp_path):
    log = make_log(n=2500)  # three messages per channel, gaps and a slower channel
    path = write_mcap(log, tmp_path / "run.mcap")
    back = read_mcap_native(path)
    assert_bits_equal(back, log)
    assert np.array_equal(back.time.view(np.int64), log.time.view(np.int64))  # times exact too (seconds in the payload)
    assert back.metadata == expected_metadata(log)
    assert back.warnings == log.warnings and back.completeness == log.completeness
    assert np.signbit(back.channel("position")[0])
    with open(path, "rb") as stream:
        assert make_reader(stream).get_header().library == "pipeline-logformat/2"


def test_irregular_times_and_awkward_values_round_trip_exactly(tmp_path):
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.uniform(1e-4, 3e-3, 1500)) + 0.1  # jittered, non-decimal times
    values = rng.normal(0, 1, 1500) * 10.0 ** rng.integers(-30, 30, 1500)
    values[[5, 6]] = [5e-324, -1.7976931348623157e308]
    frame = pd.DataFrame({"acceleration": values, "valve_area": values[::-1].copy()}, index=pd.Index(t, name="time"))
    log = Log(frame, {"rig": "x"})
    back = read_mcap_native(write_mcap(log, tmp_path / "j.mcap", samples_per_message=7))
    assert_bits_equal(back, log)
    assert np.array_equal(back.time, t)


def test_compact_decimals_within_the_stated_resolution(tmp_path):
    log = make_log(n=1200)
    back = read_mcap_native(write_mcap(log, tmp_path / "c.mcap", decimals=COMPACT_DECIMALS))
    expected = canonical(log)
    for name in expected.columns:
        half = 0.5 * 10.0 ** -COMPACT_DECIMALS[CHANNELS[name].unit]
        got, want = back.channel(name), expected[name].to_numpy()
        ok = ~np.isnan(want)
        assert np.array_equal(np.isnan(got), ~ok)
        assert np.max(np.abs(got[ok] - want[ok])) <= half * (1 + 1e-6) + 1e-9, name
    np.testing.assert_allclose(back.time, log.time, rtol=0, atol=0.5e-9)


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_each_compression(tmp_path, compression):
    log = make_log(n=300)
    path = write_mcap(log, tmp_path / "run.mcap", compression=compression)
    assert_bits_equal(read_mcap_native(path), log)
    with open(path, "rb") as stream:
        chunks = [r for r in StreamReader(stream, emit_chunks=True, validate_crcs=True).records if isinstance(r, Chunk)]
    assert chunks and all(c.compression == ("" if compression == "none" else compression) for c in chunks)


def test_documented_structure(tmp_path):
    log = make_log(n=2500)
    path = write_mcap(log, tmp_path / "run.mcap")
    with open(path, "rb") as stream:
        reader = make_reader(stream, validate_crcs=True)
        summary = reader.get_summary()
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        messages = list(reader.iter_messages(log_time_order=False))
    fmt = metadata["pipeline.logformat"]
    assert fmt["format"] == "pipeline-native-mcap" and fmt["format_version"] == "2"
    stamps = [m.log_time for _, _, m in messages]
    assert stamps == sorted(stamps)
    assert all(ci.message_index_offsets and ci.message_index_length for ci in summary.chunk_indexes)
    per_topic: dict[str, list] = {}
    for schema, channel, message in messages:
        unit = CHANNELS[channel.topic[1:]].unit
        assert schema.name == f"pipeline.Samples[{unit}]" and schema.encoding == "jsonschema"
        assert json.loads(schema.data)["properties"]["value"]["unit"] == unit
        assert channel.metadata["unit"] == unit and channel.message_encoding == "json"
        payload = json.loads(message.data)
        assert set(payload) == {"t", "value"} and 0 < len(payload["t"]) == len(payload["value"]) <= 1000
        assert message.log_time == message.publish_time == START_NS + round(payload["t"][0] * 1e9)
        per_topic.setdefault(channel.topic, []).append(message.sequence)
    assert all(seqs == list(range(len(seqs))) for seqs in per_topic.values())
    assert summary.statistics.message_count == len(messages) == sum(len(s) for s in per_topic.values())
    assert len(per_topic["/position"]) == 3  # 2500 samples, 1000 per message


def test_payloads_validate_against_their_schema(tmp_path):
    jsonschema = pytest.importorskip("jsonschema")
    with open(write_mcap(make_log(n=50), tmp_path / "run.mcap"), "rb") as stream:
        for schema, _, message in make_reader(stream).iter_messages():
            jsonschema.validate(json.loads(message.data), json.loads(schema.data))
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate({"t": [0.0], "value": ["1.0"]}, json.loads(schema.data))


def test_deterministic_bytes(tmp_path):
    log = make_log(n=1500)
    a = write_mcap(log, tmp_path / "a.mcap").read_bytes()
    shuffled = Log(log.data[log.data.columns[::-1]], dict(reversed(list(log.metadata.items()))),
                   list(log.warnings), log.completeness)
    assert write_mcap(make_log(n=1500), tmp_path / "b.mcap").read_bytes() == a
    assert write_mcap(shuffled, tmp_path / "c.mcap").read_bytes() == a
    changed = make_log(n=1500)
    changed.data.iloc[3, 1] += 1e-9
    assert write_mcap(changed, tmp_path / "d.mcap").read_bytes() != a


def test_channel_without_samples_empty_rows_and_empty_log(tmp_path):
    frame = pd.DataFrame({"position": [0.1, np.nan, 0.3, 0.4], "truth/velocity": [np.nan] * 4},
                         index=np.arange(4) / 100.0)
    back = read_mcap_native(write_mcap(Log(frame, {}), tmp_path / "run.mcap"))
    assert list(back.data.columns) == ["position", "truth/velocity"]
    np.testing.assert_array_equal(back.time, [0.0, 0.02, 0.03])
    np.testing.assert_array_equal(back.channel("position"), [0.1, 0.3, 0.4])
    empty = read_mcap_native(write_mcap(Log(pd.DataFrame(index=pd.Index([], dtype=float)), {"rig": "x"}),
                                        tmp_path / "e.mcap"))
    assert empty.data.shape == (0, 0) and empty.metadata == {"rig": "x"}


def test_bad_options_are_refused(tmp_path):
    log = make_log(n=10)
    with pytest.raises(BadInputError):
        write_mcap(log, tmp_path / "x.mcap", version=3)
    with pytest.raises(BadInputError):
        write_mcap(log, tmp_path / "x.mcap", version=1, samples_per_message=10)
    with pytest.raises(BadInputError):
        write_mcap(log, tmp_path / "x.mcap", samples_per_message=0)
    with pytest.raises(BadInputError):
        write_mcap(log, tmp_path / "x.mcap", decimals={"Pa": 30})
    assert not (tmp_path / "x.mcap").exists()


def test_ingest_reads_v2_as_it_reads_v1(tmp_path):
    log = make_log(n=2500)
    v1 = read_log(write_mcap(log, tmp_path / "v1.mcap", version=1))
    v2 = read_log(write_mcap(log, tmp_path / "v2.mcap"))
    pd.testing.assert_frame_equal(v2.data, v1.data, check_exact=True)
    assert {k: v for k, v in v2.metadata.items() if k not in ("sha256", "source_file")} == \
        {k: v for k, v in v1.metadata.items() if k not in ("sha256", "source_file")}
    assert v2.completeness == v1.completeness == "complete"


def test_ingest_bulk_path_falls_back_on_edited_payloads(tmp_path):
    """A payload edited by hand (spaces) is decoded message by message; a broken one is skipped and counted."""
    from mcap.writer import Writer

    from pipeline.logformat.mcap_v2 import batch_schema_name, batch_schema_text

    hand = tmp_path / "hand.mcap"
    with open(hand, "wb") as stream:
        writer = Writer(stream)
        writer.start()
        sid = writer.register_schema(batch_schema_name("m"), "jsonschema", batch_schema_text("m"))
        cid = writer.register_channel("/position", "json", sid, {"unit": "m"})
        writer.add_message(cid, 0, b'{"t":[0.0,0.001],"value":[1.5,2.5]}', 0)
        writer.add_message(cid, 2_000_000, b'{ "value": [3.5], "t": [0.002] }', 2_000_000)  # other key order, spaces
        writer.add_message(cid, 3_000_000, b'{"t":[0.003],"value":[1e]}', 3_000_000)  # broken number
        writer.add_message(cid, 4_000_000, b'{"t":[0.004,0.005],"value":[4.5]}', 4_000_000)  # lengths differ
        writer.finish()
    got = read_log(hand)
    np.testing.assert_array_equal(got.channel("position"), [1.5, 2.5, 3.5])
    np.testing.assert_allclose(got.time, [0.0, 0.001, 0.002])
    assert got.completeness == "corrupt"
    assert any("2 of 4 messages could not be decoded" in w for w in got.warnings)
