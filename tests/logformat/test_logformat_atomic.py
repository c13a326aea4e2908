"""Atomic writes (no partial file, existing file intact), JSON and sha256 helpers, the doc table."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np
import pytest

from pipeline.errors import BadInputError
from pipeline.log import CHANNELS
from pipeline.logformat import (
    atomic_output,
    channel_table_markdown,
    file_sha256,
    write_csv,
    write_json_atomic,
    write_mcap,
)

from logformat_samples import make_log

README = Path(__file__).resolve().parents[2] / "datasets" / "README.md"


class Boom(RuntimeError):
    pass


def leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp"))


def test_failing_mcap_write_leaves_nothing(tmp_path, monkeypatch):
    from mcap.writer import Writer

    calls = {"n": 0}
    original = Writer.add_message

    def add_message(self, *args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 100:  # mid-file: header, metadata and a part of the data written
            raise Boom("disk full")
        return original(self, *args, **kwargs)

    monkeypatch.setattr(Writer, "add_message", add_message)
    with pytest.raises(Boom):
        write_mcap(make_log(), tmp_path / "run.mcap", chunk_size=512, version=1)  # small chunks: bytes hit the temp file
    assert calls["n"] == 100
    assert list(tmp_path.iterdir()) == []


def test_failing_v2_write_leaves_nothing(tmp_path, monkeypatch):
    from pipeline.logformat.mcap_records import _Chunks

    calls = {"n": 0}
    original = _Chunks.add  # one call per message record (packed there, not by mcap.records.Message.write)

    def add(self, *args):
        calls["n"] += 1
        if calls["n"] == 30:  # mid-file: several chunks already in the temporary file
            raise Boom("disk full")
        return original(self, *args)

    monkeypatch.setattr(_Chunks, "add", add)
    with pytest.raises(Boom):
        write_mcap(make_log(), tmp_path / "run.mcap", chunk_size=512, samples_per_message=10)
    assert calls["n"] == 30
    assert list(tmp_path.iterdir()) == []


def test_failing_mcap_write_keeps_existing_file(tmp_path, monkeypatch):
    from mcap.writer import Writer

    target = write_mcap(make_log(n=20), tmp_path / "run.mcap")
    before = target.read_bytes()

    def finish(self):
        raise Boom("killed before the footer")

    monkeypatch.setattr(Writer, "finish", finish)
    with pytest.raises(Boom):
        write_mcap(make_log(n=50, seed=3), target, version=1)
    assert target.read_bytes() == before and leftovers(tmp_path) == []


def test_failing_csv_write_keeps_existing_file(tmp_path, monkeypatch):
    target = write_csv(make_log(n=20), tmp_path / "run.csv")
    before = target.read_bytes()

    def fsync(fd):  # every byte is in the temporary file, the rename has not happened
        raise OSError("I/O error")

    monkeypatch.setattr(os, "fsync", fsync)
    with pytest.raises(OSError, match="I/O error"):
        write_csv(make_log(n=50, seed=3), target)
    assert target.read_bytes() == before and leftovers(tmp_path) == []


def test_atomic_output_on_interrupt(tmp_path):
    target = tmp_path / "x.bin"
    target.write_bytes(b"old")
    with pytest.raises(KeyboardInterrupt):
        with atomic_output(target) as stream:
            stream.write(b"new partial")
            raise KeyboardInterrupt
    assert target.read_bytes() == b"old" and leftovers(tmp_path) == []
    with atomic_output(tmp_path / "sub" / "y.bin") as stream:  # creates the folder
        stream.write(b"ok")
    assert (tmp_path / "sub" / "y.bin").read_bytes() == b"ok"


def test_created_file_mode_follows_umask(tmp_path):
    old = os.umask(0o022)
    try:
        path = write_json_atomic({"a": 1}, tmp_path / "m.json")
    finally:
        os.umask(old)
    assert path.stat().st_mode & 0o777 == 0o644


def test_write_json_atomic_is_deterministic_and_plain(tmp_path):
    obj = {"b": [1, 2.5], "a": {"z": np.float64(0.1), "y": np.int64(3)}, "c": (1, 2), "d": np.arange(3)}
    path = write_json_atomic(obj, tmp_path / "m.json")
    text = path.read_text(encoding="utf-8")
    assert text.endswith("}\n") and text.index('"a"') < text.index('"b"') < text.index('"c"')
    assert json.loads(text) == {"a": {"y": 3, "z": 0.1}, "b": [1, 2.5], "c": [1, 2], "d": [0, 1, 2]}
    assert write_json_atomic(dict(reversed(list(obj.items()))), tmp_path / "n.json").read_text() == text
    with pytest.raises(BadInputError):
        write_json_atomic({"x": float("nan")}, tmp_path / "bad.json")
    assert not (tmp_path / "bad.json").exists()


def test_file_sha256_fips_vector_and_large_file(tmp_path):
    small = tmp_path / "abc"
    small.write_bytes(b"abc")
    # FIPS 180-2, appendix B.1
    assert file_sha256(small) == "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
    big = tmp_path / "big"
    data = os.urandom(3 * (1 << 20) + 17)  # spans several read blocks
    big.write_bytes(data)
    assert file_sha256(big) == hashlib.sha256(data).hexdigest()


def test_channel_table_lists_every_channel_and_readme_is_current():
    table = channel_table_markdown()
    rows = table.strip().split("\n")[2:]
    assert len(rows) == len(CHANNELS)
    for row, channel in zip(rows, CHANNELS.values()):
        assert row.startswith(f"| `{channel.name}` | {channel.group} | `{channel.unit}` |")
    assert table in README.read_text(encoding="utf-8"), "regenerate the table in datasets/README.md"
    assert "\n## Shipped datasets\n" in README.read_text(encoding="utf-8")
