"""``inspect``'s fast path for native v2 logs (:mod:`pipeline.ingest.inspect_native`) against the reader.

The fast path must give exactly ``inspection_of(read_log(path))`` (same JSON
text, key order included, and the same terminal text) where it answers, and
answer None (the caller then reads the file) for every file it cannot vouch
for: damaged, rewritten by another tool, stored ranges that do not match.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipeline.ingest import read_log
from pipeline.ingest.inspect import format_inspection, inspect_log, inspection_of
from pipeline.ingest.inspect_native import quick_inspection
from pipeline.log import Log
from pipeline.logformat import COMPACT_DECIMALS, write_mcap
from pipeline.logformat import inspect_stats
from pipeline.logformat.inspect_stats import STATS_NAME, value_stats

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = sorted((ROOT / "datasets").glob("*.mcap"))


def _full(path: Path) -> dict:
    return inspection_of(read_log(path), path)


def _same(quick: dict, full: dict) -> None:
    assert json.dumps(quick, default=str) == json.dumps(full, default=str)
    assert format_inspection(quick) == format_inspection(full)


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_every_shipped_mcap_is_inspected_without_decoding_and_as_the_reader_sees_it(path):
    quick = quick_inspection(path)
    assert quick is not None, f"{path.name}: no stored value ranges (datasets not rebuilt?)"
    _same(quick, _full(path))


def _log(n: int = 4000, start_time_ns: int | None = None) -> Log:
    rng = np.random.default_rng(7)
    t = np.arange(n) * 1e-3
    data = {
        "position": 0.05 + 0.02 * np.sin(2 * np.pi * t) + 1e-6 * rng.standard_normal(n),
        "pressure_a": 4e5 + 1e5 * np.cos(3 * t),
        "valve_area": np.where(t < 1.0, 0.0, -1e-7 * np.sin(5 * t)),  # zeros of both signs, tiny values
    }
    data["pressure_a"][1500:1900] = np.nan  # a gap
    slow = np.full(n, np.nan)
    slow[::4] = 7e5 + 10.0 * t[::4]  # a channel at a quarter of the rate
    data["pressure_supply"] = slow  # Pa; 300 + t
    meta = {"rig": "test", "experiment": "quick-inspect"}
    if start_time_ns is not None:
        meta["start_time_ns"] = start_time_ns
    return Log(pd.DataFrame(data, index=pd.Index(t, name="time")), meta)


@pytest.mark.parametrize("decimals", [None, COMPACT_DECIMALS], ids=["exact", "compact"])
@pytest.mark.parametrize("start", [None, 1_700_000_000_123_456_789], ids=["no-start", "epoch-start"])
def test_gaps_rates_signed_zeros_and_epoch_origins_match_the_reader(tmp_path, decimals, start):
    path = write_mcap(_log(start_time_ns=start), tmp_path / "log.mcap", decimals=decimals, samples_per_message=300)
    quick = quick_inspection(path)
    assert quick is not None
    full = _full(path)
    assert full["gaps"] and any("different rates" in w for w in full["warnings"])  # the cases are exercised
    _same(quick, full)
    assert inspect_log(path) == quick  # the command's function takes the fast path


def test_lz4_and_uncompressed_chunks(tmp_path):
    for compression in ("lz4", "none"):
        path = write_mcap(_log(1200), tmp_path / f"{compression}.mcap", compression=compression)
        quick = quick_inspection(path)
        assert quick is not None
        _same(quick, _full(path))


def _chunk_byte(path: Path) -> int:
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        indexes = make_reader(f).get_summary().chunk_indexes
    assert len(indexes) > 2
    index = indexes[1]
    return index.chunk_start_offset + index.chunk_length - 20  # inside the compressed records


def test_a_damaged_chunk_is_left_to_the_reader(tmp_path):
    path = write_mcap(_log(1200), tmp_path / "log.mcap", chunk_size=20_000)
    data = bytearray(path.read_bytes())
    data[_chunk_byte(path)] ^= 0x55
    damaged = tmp_path / "damaged.mcap"
    damaged.write_bytes(bytes(data))
    assert quick_inspection(damaged) is None
    assert inspect_log(damaged)["completeness"] == "corrupt"  # the reader's answer, not the stored ranges


def test_a_truncated_file_is_left_to_the_reader(tmp_path):
    path = write_mcap(_log(1200), tmp_path / "log.mcap")
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[:-100])
    assert quick_inspection(cut) is None
    assert inspect_log(cut)["completeness"] == "truncated"


def test_stats_bound_to_other_chunks_are_ignored(tmp_path, monkeypatch):
    monkeypatch.setattr(inspect_stats, "chunk_digest", lambda crcs: 12345)  # the writer binds them wrongly
    path = write_mcap(_log(1200), tmp_path / "log.mcap")
    assert quick_inspection(path) is None


def test_stats_of_another_version_are_ignored(tmp_path, monkeypatch):
    monkeypatch.setattr(inspect_stats, "STATS_VERSION", 999)
    path = write_mcap(_log(1200), tmp_path / "log.mcap")
    assert quick_inspection(path) is None


def test_stats_whose_sample_counts_disagree_with_the_data_are_ignored(tmp_path, monkeypatch):
    from pipeline.logformat import mcap_v2

    def off_by_one(values, decimals, texts):
        stats = value_stats(texts)
        return {**stats, "samples": stats["samples"] + 1}

    monkeypatch.setattr(mcap_v2, "number_stats", off_by_one)
    path = write_mcap(_log(1200), tmp_path / "log.mcap")
    assert quick_inspection(path) is None


def test_a_file_rewritten_by_another_tool_with_the_attachment_copied_is_left_to_the_reader(tmp_path):
    """The mcap library's own writer re-chunks the same messages: the stored ranges no longer bind."""
    from mcap.reader import make_reader
    from mcap.writer import CompressionType, Writer

    source = write_mcap(_log(1200), tmp_path / "log.mcap")
    copy = tmp_path / "rewritten.mcap"
    with open(source, "rb") as f, open(copy, "wb") as out:
        reader = make_reader(f)
        writer = Writer(out, compression=CompressionType.ZSTD)
        writer.start(profile="", library="another tool")
        for record in reader.iter_metadata():
            writer.add_metadata(record.name, record.metadata)
        attachments = list(reader.iter_attachments())
        assert [a.name for a in attachments] == [STATS_NAME]
        for a in attachments:
            writer.add_attachment(a.create_time, a.log_time, a.name, a.media_type, a.data)
        ids: dict[int, int] = {}
        schemas: dict[int, int] = {}
        for schema, channel, message in reader.iter_messages():
            if schema.id not in schemas:
                schemas[schema.id] = writer.register_schema(schema.name, schema.encoding, schema.data)
            if channel.id not in ids:
                ids[channel.id] = writer.register_channel(channel.topic, channel.message_encoding,
                                                          schemas[schema.id], channel.metadata)
            writer.add_message(ids[channel.id], message.log_time, message.data, message.publish_time,
                               message.sequence)
        writer.finish()
    assert quick_inspection(copy) is None
    full = inspect_log(copy)
    assert full["channels"].keys() == _full(source)["channels"].keys()


def test_foreign_and_csv_files_are_left_to_the_reader():
    assert quick_inspection(ROOT / "datasets" / "ch2_vessel_open_1s.csv") is None
    assert quick_inspection(ROOT / "no_such_file.mcap") is None


def test_value_stats_parse_back_as_float_does():
    texts = np.frombuffer(b"0.1,-0,1e-7,2,-3.25,", np.uint8)
    stats = value_stats(texts)
    assert stats == {"samples": 5, "min": -3.25, "max": 2.0}
    assert value_stats(np.empty(0, np.uint8)) == {"samples": 0, "min": None, "max": None}
    with pytest.raises(ValueError):
        value_stats(np.frombuffer(b"1,x,", np.uint8))


def test_number_stats_give_the_bits_of_parsing_the_texts_back():
    """The writer's shortcut (no parsing) against value_stats of the very texts, exact and fixed decimals."""
    from pipeline.logformat.inspect_stats import number_stats
    from pipeline.logformat.texts import number_list

    rng = np.random.default_rng(11)
    halfway = (np.arange(-50, 50) + 0.5) / 1000.0  # x.xxx5: rint's ties
    pools = [rng.standard_normal(5000) * 1e5, rng.standard_normal(3000) * 1e-4, halfway, np.array([-0.0, 0.0, -0.0]),
             np.array([-0.0004, -0.0001, 0.0]), np.array([3.0e15, -7.1e16, 2.5]), rng.uniform(-1, 1, 7) * 1e300]
    for values in pools:
        for decimals in (None, 0, 1, 3, 7, 9, 12):
            texts = number_list(values, decimals)[0]
            fast, slow = number_stats(values, decimals, texts), value_stats(texts)
            assert fast == slow, (decimals, values[:3])
            assert [np.signbit(fast["min"]), np.signbit(fast["max"])] == [np.signbit(slow["min"]), np.signbit(slow["max"])]
    assert number_stats(np.empty(0), 3, np.empty(0, np.uint8)) == {"samples": 0, "min": None, "max": None}


def test_value_range_resolves_signed_zero_ties_the_same_for_any_split():
    from pipeline.logformat.inspect_stats import merge_stats, value_range

    values = np.array([0.0, -0.0, 1.0, 0.0])
    low, high = value_range(values)
    assert (low, np.signbit(low), high) == (0.0, True, 1.0)
    low, high = value_range(np.array([-0.0, 0.0, -2.0]))
    assert low == -2.0 and high == 0.0 and not np.signbit(high)
    assert np.signbit(value_range(np.array([-0.0, -0.0]))[1])
    rng = np.random.default_rng(3)
    for data, split in [(rng.choice(np.array(pool), size=200), split) for pool in ([0.0, -0.0, 0.5], [0.0, -0.0, -0.5])
                        for split in (1, 17, 100, 199)]:
        parts = [data[:split], data[split:]]
        stats = [{"samples": p.size, "min": value_range(p)[0], "max": value_range(p)[1]} for p in parts]
        merged = merge_stats(*stats)
        whole = value_range(data)
        assert [merged["min"], merged["max"]] == list(whole)
        assert [np.signbit(merged["min"]), np.signbit(merged["max"])] == [np.signbit(whole[0]), np.signbit(whole[1])]
