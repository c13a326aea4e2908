"""read_log: dispatch by magic bytes / extension, native MCAP and CSV without a config,
a foreign MCAP through the example rig config, checksums, inputs never modified."""

from __future__ import annotations

import hashlib
import json
import os

import numpy as np
import pandas as pd
import pytest

from pipeline.ingest import MCAP_MAGIC, detect_format, read_log
from pipeline.ingest.errors import FileEmptyError, IngestError, MagicError, NotALogError, UnknownTopicError
from pipeline.log import Log
from pipeline.logformat import write_csv, write_mcap


ATM = 101325.0
START_NS = 1_750_000_000_987_654_321


def _sha(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _log(n: int = 300) -> Log:
    rng = np.random.default_rng(5)
    t = np.arange(n) / 1000.0
    frame = pd.DataFrame(
        {
            "position": 0.02 * np.sin(2 * np.pi * t) + 1e-6 * rng.standard_normal(n),
            "pressure_a": 101325.0 + 2e5 * rng.random(n),
            "truth/pressure_a": 101325.0 + 2e5 * rng.random(n),
            "estimate/pressure_a": 101325.0 + 2e5 * rng.random(n),
        },
        index=pd.Index(t, name="time"),
    )
    frame.iloc[50:60, frame.columns.get_loc("pressure_a")] = np.nan
    frame.iloc[::3, frame.columns.get_loc("estimate/pressure_a")] = np.nan  # slower channel
    metadata = {"rig": "festo_slt20", "experiment": "read_log_test", "seed": 5, "start_time_ns": START_NS}
    return Log(frame, metadata, ["emulated run"], "complete")


def _assert_same_data(got: Log, want: Log) -> None:
    assert list(got.data.columns) == list(want.data.columns)
    assert np.array_equal(got.time, want.time)
    for name in want.data.columns:
        assert np.array_equal(got.channel(name), want.channel(name), equal_nan=True), name


# ------------------------------------------------------------------ native files


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_native_mcap_needs_no_config(tmp_path, compression):
    log = _log()
    path = write_mcap(log, tmp_path / f"run_{compression}.mcap", compression=compression)
    before = _sha(path)
    got = read_log(path)
    _assert_same_data(got, log)
    assert got.metadata["rig"] == "festo_slt20" and got.metadata["seed"] == 5
    assert got.metadata["start_time_ns"] == START_NS
    assert got.metadata["source_format"] == "mcap" and got.completeness == "complete"
    assert "emulated run" in got.warnings
    assert got.metadata["sha256"] == before == _sha(path)
    # the union axis: estimate/pressure_a (every third sample missing) has its own rate
    assert got.metadata["channels"]["estimate/pressure_a"]["samples"] == int(np.isfinite(log.channel("estimate/pressure_a")).sum())


def test_native_csv_needs_no_config_and_is_not_modified(tmp_path):
    log = _log()
    path = write_csv(log, tmp_path / "run.csv")
    before, mtime = _sha(path), os.stat(path).st_mtime_ns
    got = read_log(path)
    _assert_same_data(got, log)
    assert got.metadata["sha256"] == before == _sha(path)
    assert os.stat(path).st_mtime_ns == mtime
    assert got.metadata["source_file"] == str(path) and got.metadata["source_format"] == "csv"


def test_truncated_native_mcap_is_flagged_not_raised(tmp_path):
    log = _log(3000)
    path = write_mcap(log, tmp_path / "full.mcap", compression="none", chunk_size=16 * 1024)
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) * 2 // 3])
    got = read_log(cut)
    assert got.completeness == "truncated"
    kept = got.metadata["kept_ranges"]
    assert kept and kept[0][0] == 0.0 and kept[-1][1] < log.time[-1]
    assert got.warnings
    # what was kept is exactly what was written
    n = got.time.size
    assert np.array_equal(got.time, log.time[:n])
    assert np.array_equal(got.channel("position"), log.channel("position")[:n], equal_nan=True)


# ------------------------------------------------------------------ a foreign MCAP via the example config (b)


def _state_mcap(path, n: int = 200) -> dict[str, np.ndarray]:
    from mcap.writer import Writer

    rng = np.random.default_rng(9)
    fields = {
        "x_mm": 50.0 + 20.0 * np.sin(np.arange(n) / 20.0),
        "v_mm_s": 100.0 * np.cos(np.arange(n) / 20.0),
        "pa_kpa": 300.0 + 50.0 * rng.random(n),
        "pb_kpa": 100.0 + 50.0 * rng.random(n),
        "ps_kpa": np.full(n, 620.0),
        "spool_mm": 0.1 * rng.standard_normal(n),
        "cpu_load": rng.random(n),
    }
    schema = {"type": "object", "properties": {k: {"type": "number"} for k in fields}}
    with open(path, "wb") as stream:
        writer = Writer(stream)
        writer.start(profile="", library="test")
        sid = writer.register_schema("rig.State", "jsonschema", json.dumps(schema).encode())
        state = writer.register_channel("/rig/state", "json", sid)
        diag_schema = writer.register_schema("Diag", "jsonschema", b'{"type":"object"}')
        diag = writer.register_channel("/diagnostics", "json", diag_schema)
        for k in range(n):
            stamp = START_NS + k * 1_000_000  # 1 kHz on an epoch clock
            payload = {name: float(values[k]) for name, values in fields.items()}
            writer.add_message(state, log_time=stamp, publish_time=stamp, data=json.dumps(payload).encode(), sequence=k)
            if k % 50 == 0:
                writer.add_message(diag, log_time=stamp, publish_time=stamp, data=b'{"temp_c": 41.0}', sequence=k)
        writer.finish()
    return fields


def test_single_message_mcap_through_the_example_config(tmp_path):
    path = tmp_path / "state.mcap"
    fields = _state_mcap(path)
    before = _sha(path)
    log = read_log(path, "mcap_state_message")
    assert log.time == pytest.approx(np.arange(200) * 1e-3, abs=1e-12)
    assert log.channel("position") == pytest.approx(fields["x_mm"] * 1e-3, rel=1e-12)
    assert log.channel("velocity") == pytest.approx(fields["v_mm_s"] * 1e-3, rel=1e-12)
    assert log.channel("pressure_a") == pytest.approx(fields["pa_kpa"] * 1e3 + ATM, rel=1e-12)
    assert log.channel("pressure_b") == pytest.approx(fields["pb_kpa"] * 1e3 + ATM, rel=1e-12)
    assert log.channel("pressure_supply") == pytest.approx(fields["ps_kpa"] * 1e3 + ATM, rel=1e-12)
    assert log.channel("spool_position") == pytest.approx(fields["spool_mm"] * 1e-3, rel=1e-12, abs=1e-18)
    assert log.metadata["rig"] == "festo_slt20" and log.metadata["experiment"] == "state_topic_export"
    assert "/rig/state/cpu_load" in log.metadata["ignored_sources"]
    assert log.metadata["sha256"] == before == _sha(path)


def test_single_message_mcap_without_config_is_unknown(tmp_path):
    path = tmp_path / "state.mcap"
    _state_mcap(path, 20)
    with pytest.raises(UnknownTopicError, match=r"/rig/state/x_mm.*rig config"):
        read_log(path)


# ------------------------------------------------------------------ dispatch


def test_detect_format(tmp_path):
    mcap_named_oddly = tmp_path / "log.bin"
    mcap_named_oddly.write_bytes(MCAP_MAGIC + b"\x00" * 16)
    assert detect_format(mcap_named_oddly) == "mcap"
    for name in ("a.csv", "b.TXT", "c.tsv"):
        (tmp_path / name).write_text("time [s],position [m]\n0,1\n")
        assert detect_format(tmp_path / name) == "csv"
    (tmp_path / "d.mcap").write_text("not really")
    assert detect_format(tmp_path / "d.mcap") == "mcap"  # the MCAP reader reports the bad magic


def test_unknown_extension_missing_file_folder_and_empty_file(tmp_path):
    other = tmp_path / "log.json"
    other.write_text('{"position": 1}')
    with pytest.raises(NotALogError, match=r"log.json: not an MCAP file.*'\.json'"):
        read_log(other)
    with pytest.raises(NotALogError, match="no such file"):
        read_log(tmp_path / "missing.mcap")
    with pytest.raises(NotALogError, match="folder"):
        read_log(tmp_path)
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    with pytest.raises(FileEmptyError, match="empty.mcap"):
        read_log(empty)


def test_mcap_extension_with_other_bytes_is_a_magic_error(tmp_path):
    path = tmp_path / "fake.mcap"
    path.write_text("time [s],position [m]\n0,1\n")
    with pytest.raises(MagicError) as info:
        read_log(path)
    assert "fake.mcap" in str(info.value)


def test_mcap_magic_under_another_name_is_read_as_mcap(tmp_path):
    log = _log(50)
    path = write_mcap(log, tmp_path / "run.mcap")
    renamed = tmp_path / "run.dat"
    renamed.write_bytes(path.read_bytes())
    _assert_same_data(read_log(renamed), log)


def test_every_documented_failure_is_an_ingest_error(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("time [s],position [m]\n0,x\n")
    with pytest.raises(IngestError):
        read_log(bad)


# ------------------------------------------------------------------ to_canonical on a hand-made RawLog


def test_to_canonical_union_axis_salvage_metadata_and_field_sources():
    from pipeline.ingest.canonical import to_canonical
    from pipeline.ingest.raw import Gap, RawChannel, RawLog, SourceInfo

    fast = np.arange(0, 1.0, 0.001)
    slow = np.arange(0, 1.0, 0.01) + 0.0005  # at instants the fast channel never has
    raw = RawLog(
        path="salvaged.mcap",
        channels={
            "/position": RawChannel(fast, np.sin(fast), "mm"),
            "/pressure_a": RawChannel(slow, np.full(slow.size, 300.0), "kPa gauge"),
            "/pressure_b": RawChannel(np.empty(0), np.empty(0), "Pa"),  # topic without messages
            "/state/velocity": RawChannel(fast, np.cos(fast), "m/s"),  # a field of a multi-field message
        },
        metadata={"rig": "festo_slt20"},
        completeness="corrupt",
        warnings=["chunk at byte 4096: CRC mismatch"],
        kept=[(0.0, 0.4), (0.5, 0.999)],
        gaps=[Gap(0.4, 0.5, "chunk at byte 4096: CRC mismatch")],
        time_origin_ns=1_700_000_000_000_000_000,
        sources={"/state/velocity": SourceInfo("/state", "velocity", "json", "fields")},
    )
    log = to_canonical(raw)
    assert log.completeness == "corrupt" and "chunk at byte 4096: CRC mismatch" in log.warnings
    assert log.metadata["kept_ranges"] == [[0.0, 0.4], [0.5, 0.999]]
    assert log.metadata["lost_ranges"] == [{"start": 0.4, "end": 0.5, "reason": "chunk at byte 4096: CRC mismatch"}]
    assert log.metadata["time_origin_ns"] == 1_700_000_000_000_000_000
    # the field source is not mistaken for a native topic: dropped with a warning (no config)
    assert "velocity" not in log.data.columns and log.metadata["dropped_sources"] == ["/state/velocity"]
    # union axis: every instant of both channels, each NaN where it has no sample
    assert log.time.size == fast.size + slow.size and np.all(np.diff(log.time) > 0)
    pos, pa = log.channel("position"), log.channel("pressure_a")
    assert np.isfinite(pos).sum() == fast.size and np.isfinite(pa).sum() == slow.size
    assert not (np.isfinite(pos) & np.isfinite(pa)).any()
    assert np.array_equal(log.time[np.isfinite(pos)], fast)
    assert np.allclose(pos[np.isfinite(pos)], np.sin(fast) * 1e-3, rtol=1e-15, atol=0)
    assert np.all(pa[np.isfinite(pa)] == pytest.approx(300e3 + ATM, rel=1e-15))
    assert log.has("pressure_b") and np.isnan(log.channel("pressure_b")).all()
    assert log.metadata["channels"]["pressure_b"]["samples"] == 0
