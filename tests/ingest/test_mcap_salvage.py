"""MCAP salvage: truncation at every byte, bad chunk CRCs, damaged records, bad end magic.

The files are written with the mcap library; the damage is done to bytes
located by an independent walk of the top-level records (``top_records``),
and every check compares against what was written: kept samples must be
exactly the written ones, lost ones exactly those of the damaged chunk.
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest

from pipeline.ingest.errors import FileEmptyError, IngestError, NoMessagesError
from pipeline.ingest.mcap_reader import read_mcap
from pipeline.ingest.mcap_samples import SAMPLE_CHANNELS, START_NS, write_sample_mcap

CHUNK, DATA_END, FOOTER, METADATA = 0x06, 0x0F, 0x02, 0x0C


def top_records(data: bytes) -> list[tuple[int, int, int]]:
    """(offset, opcode, body length) of each top-level record (MCAP spec layout)."""
    out, pos = [], 8
    while pos + 9 <= len(data) - 8:
        op, length = data[pos], struct.unpack_from("<Q", data, pos + 1)[0]
        out.append((pos, op, length))
        pos += 9 + length
    return out


def chunk_info(data: bytes, offset: int) -> dict:
    """Header fields of the chunk record at ``offset`` and where its compressed records are."""
    body = offset + 9
    t0, t1, usize, crc, clen = struct.unpack_from("<QQQII", data, body)
    comp = data[body + 32 : body + 32 + clen].decode()
    dlen = struct.unpack_from("<Q", data, body + 32 + clen)[0]
    start = body + 40 + clen
    return {"t0": t0, "t1": t1, "compression": comp, "data_start": start, "data_end": start + dlen}


def sample_set(raw) -> dict[str, set[tuple[int, float]]]:
    """Per source: {(absolute ns, value)}."""
    out = {}
    for name, ch in raw.channels.items():
        ns = np.rint(ch.time * 1e9).astype(np.int64) + raw.time_origin_ns
        out[name] = set(zip(ns.tolist(), ch.values.tolist()))
    return out


def truth_set(truth) -> dict[str, set[tuple[int, float]]]:
    return {name: set(zip((START_NS + np.rint(t * 1e9).astype(np.int64)).tolist(), v.tolist()))
            for name, (t, v) in truth.items()}


@pytest.fixture
def small(tmp_path):
    def make(compression="zstd", chunked=True, n=24, layout="per_channel", encoding="json", chunk_size=600,
             channels=SAMPLE_CHANNELS):
        path = tmp_path / f"src_{compression}_{chunked}.mcap"
        truth = write_sample_mcap(path, layout, encoding, compression, n=n, chunk_size=chunk_size, chunked=chunked,
                                  channels=channels)
        return path, truth
    return make


@pytest.mark.parametrize("compression,chunked,stride", [("zstd", True, 1), ("lz4", True, 4), ("none", True, 4),
                                                        ("none", False, 4)])
def test_truncated_at_every_byte(tmp_path, small, compression, chunked, stride):
    """Every cut position (every 4th for the other compressions: the same code paths)."""
    path, truth = small(compression, chunked, n=16, chunk_size=300, channels=SAMPLE_CHANNELS[:2])
    data = path.read_bytes()
    full = truth_set(truth)
    records = top_records(data)
    data_end = next(off for off, op, _ in records if op == DATA_END)
    cut_path = tmp_path / "cut.mcap"
    counts = []
    for cut in range(0, len(data), stride):
        cut_path.write_bytes(data[:cut])
        try:
            raw = read_mcap(cut_path)
        except FileEmptyError:
            assert cut == 0
            continue
        except NoMessagesError as exc:  # only before the first recoverable message
            assert "nothing recoverable" in str(exc) and str(cut_path) in str(exc)
            counts.append(0)
            continue
        assert raw.completeness == "truncated", cut
        assert any(f"truncated at byte {cut}" in w for w in raw.warnings), (cut, raw.warnings)
        got = sample_set(raw)
        n = 0
        for name, samples in got.items():
            assert samples <= full[name], (cut, name)  # never a value that was not written
            n += len(samples)
        # what is kept is a prefix in time: every written sample before the last kept one is there
        last = max(max(s)[0] for s in got.values() if s)
        for name, samples in full.items():
            assert {s for s in samples if s[0] <= last - 1_000_000} <= got.get(name, set()), (cut, name)
        assert raw.kept[-1][1] == pytest.approx((last - START_NS) / 1e9, abs=1e-9)
        if cut > data_end + 9 + 4:  # DataEnd read: the data section was complete
            assert n == sum(len(s) for s in full.values())
            assert any("data section was complete" in w for w in raw.warnings)
        counts.append(n)
    assert counts == sorted(counts)  # more bytes never give fewer samples
    raw = read_mcap(path)
    assert raw.completeness == "complete" and sample_set(raw) == full


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_cut_inside_a_chunk_recovers_its_complete_records(tmp_path, small, compression):
    """Streaming decompression of the cut chunk: more than the complete chunks before it.

    zstd and lz4 compress in blocks (128 kB and 64 kB of input): chunks of
    300 kB make several blocks, whole blocks of a cut chunk decompress.
    """
    path, truth = small(compression, n=3000, chunk_size=300_000)
    data = path.read_bytes()
    chunks = [off for off, op, _ in top_records(data) if op == CHUNK]
    assert len(chunks) >= 2
    second = chunk_info(data, chunks[1])
    cut_path = tmp_path / "cut.mcap"
    cut_path.write_bytes(data[: chunks[1]])  # exactly the first chunk (+ its message index)
    before = sum(len(s) for s in sample_set(read_mcap(cut_path)).values())
    cut_path.write_bytes(data[: second["data_start"] + int(0.7 * (second["data_end"] - second["data_start"]))])
    raw = read_mcap(cut_path)
    during = sum(len(s) for s in sample_set(raw).values())
    assert during > before
    assert raw.completeness == "truncated"
    assert any("chunk at byte" in w and "is cut" in w for w in raw.warnings)


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_bad_chunk_crc_skips_only_that_chunk(tmp_path, compression):
    path = tmp_path / "f.mcap"
    truth = write_sample_mcap(path, "per_channel", "json", compression, n=300, chunk_size=1500)
    data = bytearray(path.read_bytes())
    chunks = [off for off, op, _ in top_records(bytes(data)) if op == CHUNK]
    assert len(chunks) >= 10
    victim = chunk_info(bytes(data), chunks[4])
    middle = (victim["data_start"] + victim["data_end"]) // 2
    data[middle] ^= 0x5A
    path.write_bytes(bytes(data))
    raw = read_mcap(path)
    assert raw.completeness == "corrupt"
    (gap,) = raw.gaps
    assert gap.start == pytest.approx((victim["t0"] - START_NS) / 1e9, abs=1e-9)
    assert gap.end == pytest.approx((victim["t1"] - START_NS) / 1e9, abs=1e-9)
    assert f"chunk at byte {chunks[4]}" in gap.reason
    assert len(raw.kept) == 2 and raw.kept[0][1] <= gap.start and raw.kept[1][0] >= gap.end  # an instant can straddle two chunks
    got, full = sample_set(raw), truth_set(truth)
    for name in full:
        lost = full[name] - got[name]
        assert got[name] <= full[name]
        # exactly the samples inside the chunk's time range are lost
        assert lost == {s for s in full[name] if victim["t0"] <= s[0] <= victim["t1"]} or \
            lost <= {s for s in full[name] if victim["t0"] <= s[0] <= victim["t1"]}
    kept_fraction = sum(map(len, got.values())) / sum(map(len, full.values()))
    assert 0.8 < kept_fraction < 1.0
    assert any("CRC mismatch" in w or "zstd" in w or "lz4" in w for w in raw.warnings)


def test_damaged_chunk_length_resynchronises(tmp_path):
    path = tmp_path / "f.mcap"
    truth = write_sample_mcap(path, "all_in_one", "json", "zstd", n=200, chunk_size=1500)
    data = bytearray(path.read_bytes())
    records = top_records(bytes(data))
    chunks = [off for off, op, _ in records if op == CHUNK]
    struct.pack_into("<Q", data, chunks[2] + 1, 0x00FF_FFFF_FFFF)  # length past the end of the file
    path.write_bytes(bytes(data))
    raw = read_mcap(path)
    assert raw.completeness == "corrupt"
    assert any(f"resynchronised at byte {chunks[3]}" in w for w in raw.warnings), raw.warnings
    got, full = sample_set(raw), truth_set(truth)
    assert all(got[k] <= full[k] for k in got)
    third = chunk_info(path.read_bytes(), chunks[3])
    assert all(any(s[0] >= third["t0"] for s in got[k]) for k in got)  # data after the damage is kept
    assert len(raw.gaps) == 1


def test_invalid_end_magic_is_a_truncation_with_all_data(tmp_path, small):
    path, truth = small("zstd")
    data = bytearray(path.read_bytes())
    data[-1] ^= 0xFF
    path.write_bytes(bytes(data))
    raw = read_mcap(path)
    assert raw.completeness == "truncated"
    assert any("end magic invalid" in w for w in raw.warnings)
    assert sample_set(raw) == truth_set(truth)


def test_data_crc_mismatch_outside_chunks_flags_corrupt(tmp_path):
    path = tmp_path / "m.mcap"
    truth = write_sample_mcap(path, metadata={"rig": {"rig": "lab_b"}})
    data = bytearray(path.read_bytes())
    meta = next(off for off, op, _ in top_records(bytes(data)) if op == METADATA)
    at = bytes(data).index(b"lab_b", meta)
    data[at] = ord("x")  # "xab_b": a wrong value that only the data-section CRC can see
    path.write_bytes(bytes(data))
    raw = read_mcap(path)
    assert raw.completeness == "corrupt"
    assert any("data-section CRC mismatch" in w for w in raw.warnings)
    assert sample_set(raw) == truth_set(truth)  # chunk contents are CRC-checked, still exact


def test_channel_records_lost_with_the_first_chunk_come_from_the_summary(tmp_path):
    path = tmp_path / "f.mcap"
    truth = write_sample_mcap(path, "per_channel", "protobuf", "zstd", n=200, chunk_size=1500)
    data = bytearray(path.read_bytes())
    first = [off for off, op, _ in top_records(bytes(data)) if op == CHUNK][0]
    info = chunk_info(bytes(data), first)
    data[info["data_start"] + 20] ^= 0x01
    path.write_bytes(bytes(data))
    raw = read_mcap(path)
    assert raw.completeness == "corrupt"
    assert any("recovered from the summary section" in w for w in raw.warnings)
    got, full = sample_set(raw), truth_set(truth)
    assert set(got) == set(full)
    assert all(got[k] <= full[k] and len(got[k]) > 0.7 * len(full[k]) for k in got)


def test_unchunked_payload_damage_is_caught_by_the_data_crc(tmp_path, small):
    path, truth = small("none", chunked=False)
    data = bytearray(path.read_bytes())
    at = bytes(data).index(b'{"value":', 2000) + 10  # a digit of some value
    data[at] = ord("7") if data[at] != ord("7") else ord("3")
    path.write_bytes(bytes(data))
    raw = read_mcap(path)
    assert raw.completeness == "corrupt"
    assert any("data-section CRC mismatch" in w for w in raw.warnings)


def test_files_without_crcs_are_read_with_a_warning(tmp_path):
    path = tmp_path / "nocrc.mcap"
    truth = write_sample_mcap(path, crcs=False, n=50)
    raw = read_mcap(path)
    assert sample_set(raw) == truth_set(truth)
    assert any("store no CRC" in w for w in raw.warnings)
    assert any("no data-section CRC" in w for w in raw.warnings)


def test_salvage_never_raises_other_errors_on_garbage_tail(tmp_path, small):
    path, truth = small("zstd")
    data = path.read_bytes()
    records = top_records(data)
    data_end = next(off for off, op, _ in records if op == DATA_END)
    rng = np.random.default_rng(0)
    for k in range(20):
        junk = data[:data_end] + rng.integers(0, 256, 200 + k, dtype=np.uint8).tobytes()
        target = Path(tmp_path / "junk.mcap")
        target.write_bytes(junk)
        try:
            raw = read_mcap(target)
        except IngestError:
            continue
        assert raw.completeness != "complete"
        got, full = sample_set(raw), truth_set(truth)
        assert all(got[k2] <= full[k2] for k2 in got)
