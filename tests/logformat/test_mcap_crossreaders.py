"""Every MCAP we write opens in four independent readers that agree (issue 15).

Readers: @mcap/core's ``McapIndexedReader`` (summary + chunk and message
indexes: what Foxglove uses on a seekable file) and ``McapStreamReader``
(Node, ``tests/mcap_js/summarize.mjs``, packages pinned in
``tests/mcap_js/package-lock.json``), and Python mcap's ``SeekingReader`` and
``NonSeekingReader``.  Per topic they must give the same message count,
schema name and encoding, message encoding and first / last log_time, and
the same metadata record names; the indexed readers must not refuse the file.

Files: a native v1 and a v2 log, a derived.mcap, a ``simulate`` output, and
every shipped dataset.  Node missing: skipped locally with an install hint;
in CI (``CI_REQUIRE_NODE=1``, set by ``.ci/run``, or ``CI=true``) a failure.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from pipeline.logformat import write_mcap
from pipeline.logformat.derived import write_derived_mcap

from logformat_samples import make_log

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "tests" / "mcap_js" / "summarize.mjs"
SHIPPED = sorted((ROOT / "datasets").glob("*.mcap"))
INSTALL_HINT = "cd tests/mcap_js && npm ci   (Node >= 18 from your package manager)"


def _node_or_skip() -> str:
    required = os.environ.get("CI_REQUIRE_NODE") == "1" or os.environ.get("CI", "").lower() == "true"
    node = shutil.which("node")
    problem = None
    if node is None:
        problem = "node is not installed"
    elif not (SCRIPT.parent / "node_modules" / "@mcap" / "core").is_dir():
        problem = "@mcap/core is not installed"
    if problem:
        if required:
            pytest.fail(f"{problem}; CI requires the cross-reader test ({INSTALL_HINT})")
        pytest.skip(f"{problem}: {INSTALL_HINT}")
    return node


def node_summaries(paths: list[Path]) -> dict[str, dict]:
    node = _node_or_skip()
    proc = subprocess.run([node, str(SCRIPT), *map(str, paths)], capture_output=True, text=True, check=False,
                          cwd=SCRIPT.parent, timeout=600)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def python_summary(path: Path, seeking: bool) -> dict:
    from mcap.reader import NonSeekingReader, SeekingReader

    with open(path, "rb") as stream:
        reader = SeekingReader(stream, validate_crcs=True) if seeking else NonSeekingReader(stream, validate_crcs=True)
        topics: dict[str, dict] = {}

        def entry(schema, channel):
            return topics.setdefault(channel.topic, {
                "messages": 0, "schema": schema.name if schema else "",
                "schema_encoding": schema.encoding if schema else "",
                "message_encoding": channel.message_encoding, "start": None, "end": None})

        if seeking:
            summary = reader.get_summary()
            for channel in summary.channels.values():
                entry(summary.schemas.get(channel.schema_id), channel)
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            e = entry(schema, channel)
            e["messages"] += 1
            stamp = message.log_time
            e["start"] = str(stamp) if e["start"] is None else str(min(int(e["start"]), stamp))
            e["end"] = str(stamp) if e["end"] is None else str(max(int(e["end"]), stamp))
    with open(path, "rb") as stream:  # a non-seeking reader answers one query per pass
        reader = SeekingReader(stream, validate_crcs=True) if seeking else NonSeekingReader(stream, validate_crcs=True)
        metadata = sorted(m.name for m in reader.iter_metadata())
    return {"topics": topics, "metadata": metadata}


def _with_messages(topics: dict) -> dict:
    """Python's NonSeekingReader names only channels that have messages; compare those across all four."""
    return {t: e for t, e in topics.items() if e["messages"]}


def assert_four_readers_agree(paths: list[Path]) -> None:
    js = node_summaries(paths)
    for path in paths:
        got = js[str(path)]
        assert "error" not in got["indexed"], f"{path.name}: McapIndexedReader: {got['indexed']['error']}"
        assert "error" not in got["stream"], f"{path.name}: McapStreamReader: {got['stream']['error']}"
        seeking, streaming = python_summary(path, True), python_summary(path, False)
        reference = seeking["topics"]
        assert reference and sum(e["messages"] for e in reference.values()) > 0, path.name
        # the two summary-based readers list every registered topic, with or without messages
        assert got["indexed"]["topics"] == reference, f"{path.name}: McapIndexedReader disagrees with SeekingReader"
        for name, summary in (("McapIndexedReader", got["indexed"]), ("McapStreamReader", got["stream"]),
                              ("python NonSeekingReader", streaming)):
            assert _with_messages(summary["topics"]) == _with_messages(reference), \
                f"{path.name}: {name} disagrees with python SeekingReader"
            assert summary["metadata"] == seeking["metadata"] == ["pipeline.logformat", "rig"], (path.name, name)


@pytest.fixture(scope="module")
def written(tmp_path_factory) -> list[Path]:
    """One file of each kind the project writes."""
    folder = tmp_path_factory.mktemp("written")
    log = make_log(n=3500)
    files = [write_mcap(log, folder / "native_v1.mcap", version=1),
             write_mcap(log, folder / "native_v2.mcap"),
             write_mcap(log, folder / "native_v2_lz4.mcap", compression="lz4", chunk_size=4096)]
    t = np.arange(4000) * 1e-3
    derived = {"condition/velocity": np.cos(t), "observer/energy/pressure_a": 4e5 + 1e3 * np.sin(t),
               "replay/pressure_b": np.where(t > 1.0, 3e5, np.nan)}
    files.append(write_derived_mcap(derived, t, folder / "derived.mcap", {"rig": "festo_slt20"}))
    from pipeline.cli import main

    assert main(["simulate", "ch2_cyl_1in_exhaust", "-o", str(folder / "sim"), "-j", "1"]) == 0
    files += sorted((folder / "sim").glob("*.mcap"))
    return files


def test_every_kind_of_written_file_opens_in_four_readers(written):
    assert len(written) == 5
    assert_four_readers_agree(written)


@pytest.mark.skipif(not SHIPPED, reason="no shipped datasets")
def test_every_shipped_dataset_opens_in_four_readers():
    assert_four_readers_agree(SHIPPED)


def test_old_files_without_message_indexes_are_what_the_indexed_reader_refuses(tmp_path):
    """The check has teeth: a file like the old v1 (chunk indexes, no message indexes) is refused."""
    from mcap.writer import IndexType, Writer

    path = tmp_path / "old.mcap"
    with open(path, "wb") as stream:
        writer = Writer(stream, index_types=IndexType.CHUNK | IndexType.METADATA)
        writer.start()
        cid = writer.register_channel("/x", "json", 0)
        for k in range(1, 4):
            writer.add_message(cid, k, b"{}", k)
        writer.finish()
    got = node_summaries([path])[str(path)]
    assert "message indexes" in got["indexed"].get("error", "")
    assert "error" not in got["stream"]
