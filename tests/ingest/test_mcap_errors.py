"""MCAP reader errors: one class per failure, each message naming the file (and topic and time)."""

from __future__ import annotations

import json

import pytest
from mcap.writer import Writer

from pipeline.errors import EXIT_BAD_INPUT, BadInputError
from pipeline.ingest.errors import DecodeError, FileEmptyError, IngestError, MagicError, NoMessagesError
from pipeline.ingest.mcap_reader import MAGIC, read_mcap
from pipeline.ingest.mcap_samples import START_NS, write_sample_mcap


def test_empty_file(tmp_path):
    path = tmp_path / "empty.mcap"
    path.write_bytes(b"")
    with pytest.raises(FileEmptyError, match="file seems to be empty") as info:
        read_mcap(path)
    assert str(path) in str(info.value)
    assert isinstance(info.value, BadInputError) and info.value.exit_code == EXIT_BAD_INPUT


@pytest.mark.parametrize("content", [b"time [s],position [m]\n0,1\n", b"\x89MCAP1\r\n" + b"\0" * 40, b"PK\x03"])
def test_bad_start_magic(tmp_path, content):
    path = tmp_path / "not.mcap"
    path.write_bytes(content)
    with pytest.raises(MagicError, match="not an MCAP file: start magic is invalid") as info:
        read_mcap(path)
    assert str(path) in str(info.value)


def test_cut_inside_the_start_magic_is_nothing_recoverable(tmp_path):
    path = tmp_path / "cut.mcap"
    path.write_bytes(MAGIC[:5])
    with pytest.raises(NoMessagesError, match="truncated at byte 5, inside the start magic"):
        read_mcap(path)


def test_no_messages(tmp_path):
    path = tmp_path / "nomsg.mcap"
    with open(path, "wb") as stream:
        w = Writer(stream)
        w.start()
        w.register_channel("/position", "json", 0, {"unit": "m"})
        w.register_channel("/pressure_a", "json", 0, {"unit": "Pa"})
        w.finish()
    with pytest.raises(NoMessagesError) as info:
        read_mcap(path)
    text = str(info.value)
    assert str(path) in text and "no messages" in text and "/position" in text and "/pressure_a" in text


def test_truncated_before_the_first_message(tmp_path):
    path = tmp_path / "early.mcap"
    write_sample_mcap(path, n=50)
    data = path.read_bytes()
    path.write_bytes(data[:60])  # magic + header + the start of the first chunk
    with pytest.raises(NoMessagesError, match="nothing recoverable") as info:
        read_mcap(path)
    assert str(path) in str(info.value)


def _one_topic(path, payloads, encoding="json", schema=None):
    with open(path, "wb") as stream:
        w = Writer(stream)
        w.start()
        sid = 0
        if schema is not None:
            sid = w.register_schema(*schema)
        a = w.register_channel("/good", "json", 0)
        b = w.register_channel("/broken", encoding, sid)
        for k, payload in enumerate(payloads):
            stamp = START_NS + 1_500_000 + k * 1_000_000
            w.add_message(a, stamp - 1_500_000, b'{"value":1}', stamp - 1_500_000)
            w.add_message(b, stamp, payload, stamp)
        w.finish()


def test_topic_with_only_undecodable_payloads(tmp_path):
    path = tmp_path / "bad.mcap"
    _one_topic(path, [b"\xff\xfe", b"{not json", b"[1, 2"])
    with pytest.raises(DecodeError) as info:
        read_mcap(path)
    text = str(info.value)
    assert str(path) in text
    assert "'/broken'" in text and "none of its 3 messages" in text
    # the time of the first bad message: 1.5 ms after the first message of the file
    assert "t = 0.001500 s" in text and f"log_time {START_NS + 1_500_000} ns" in text


def test_protobuf_topic_with_an_unusable_schema(tmp_path):
    path = tmp_path / "pb.mcap"
    _one_topic(path, [b"\x08\x01"] * 2, encoding="protobuf", schema=("rig.Missing", "protobuf", b"\x0a\x05junk!"))
    with pytest.raises(DecodeError, match="'/broken'.*protobuf schema 'rig.Missing' unusable") as info:
        read_mcap(path)
    assert str(path) in str(info.value)


def test_protobuf_payloads_that_do_not_parse(tmp_path):
    from pipeline.ingest.mcap_samples import sample_protobuf_classes

    _, _, _, fds = sample_protobuf_classes(["a"])
    path = tmp_path / "pb2.mcap"
    _one_topic(path, [b"\xff\xff\xff", b"\x0a\xff"], encoding="protobuf", schema=("rig.Scalar", "protobuf", fds))
    with pytest.raises(DecodeError, match=r"'/broken'.*none of its 2 messages.*t = 0\.001500 s"):
        read_mcap(path)


def test_missing_file_and_folder(tmp_path):
    with pytest.raises(IngestError, match="cannot read the file") as info:
        read_mcap(tmp_path / "nope.mcap")
    assert "nope.mcap" in str(info.value)
    with pytest.raises(IngestError):
        read_mcap(tmp_path)


def test_every_error_is_an_ingest_error():
    for cls in (FileEmptyError, MagicError, NoMessagesError, DecodeError):
        assert issubclass(cls, IngestError) and issubclass(cls, BadInputError)


def test_json_schema_that_is_not_json_is_only_a_warning(tmp_path):
    path = tmp_path / "s.mcap"
    with open(path, "wb") as stream:
        w = Writer(stream)
        w.start()
        sid = w.register_schema("s", "jsonschema", b"{not json")
        cid = w.register_channel("/x", "json", sid)
        w.add_message(cid, START_NS, json.dumps({"value": 2.0}).encode(), START_NS)
        w.finish()
    raw = read_mcap(path)
    assert raw.channels["/x"].values.tolist() == [2.0]
    assert any("JSON schema is not valid JSON" in w for w in raw.warnings)
