"""The chunked MCAP writer's records are the bytes the ``mcap`` library serialises.

:func:`pipeline.logformat.mcap_records.write_chunked_mcap` packs Message and MessageIndex records
itself (one ``struct`` call each); every record of a written file, read back by the library's
``StreamReader`` and written again by the library's own ``write``, must give the file's bytes.
"""

from __future__ import annotations

import io

import numpy as np


def _messages(rng: np.random.Generator, n: int):
    """Three channels, payloads of 0..3000 bytes, sequences near 2**32, stamps past 2**32 ns."""
    stamp = 2**40
    for k in range(n):
        cid = 1 + k % 3
        stamp += int(rng.integers(0, 5_000_000))
        yield cid, stamp, (2**32 - 5 + k) % 2**32, rng.bytes(int(rng.integers(0, 3000)))


def _written(compression: str) -> bytes:
    from pipeline.logformat.mcap_records import McapChannel, McapSchema, write_chunked_mcap

    schemas = [McapSchema(1, "s", "jsonschema", b'{"type":"object"}')]
    channels = [McapChannel(i, f"/c{i}", "json", 1, {"unit": "Pa"}) for i in (1, 2, 3, 4)]  # 4: no messages
    stream = io.BytesIO()
    write_chunked_mcap(stream, library="test", profile="", metadata=[("m", {"k": "v"})], schemas=schemas,
                       channels=channels, messages=_messages(np.random.default_rng(5), 400), compression=compression,
                       level=3, chunk_size=20_000, attachment=lambda crcs: ("a", "application/json", b"[]"))
    return stream.getvalue()


def _reserialised(blob: bytes) -> tuple[bytes, list[bytes], list[bytes]]:
    """(the file's records written again by the library, each chunk's data as written again, as in the file)."""
    from mcap.data_stream import RecordBuilder
    from mcap.records import Chunk
    from mcap.stream_reader import MAGIC_SIZE, StreamReader, breakup_chunk

    rb = RecordBuilder()
    again, originals = [], []
    for record in StreamReader(io.BytesIO(blob), emit_chunks=True, validate_crcs=True).records:
        record.write(rb)
        if isinstance(record, Chunk):
            inner = RecordBuilder()
            for r in breakup_chunk(record, validate_crc=True):
                r.write(inner)
            again.append(inner.end())
            originals.append(bytes(record.data))
    return blob[:MAGIC_SIZE] + rb.end() + blob[-MAGIC_SIZE:], again, originals


def test_every_record_is_the_library_serialisation():
    from mcap.records import Chunk, Message, MessageIndex
    from mcap.stream_reader import StreamReader, breakup_chunk

    blob = _written("")  # uncompressed: the chunk contents compare byte for byte
    whole, again, originals = _reserialised(blob)
    assert whole == blob  # message indexes, chunks, summary: the library's bytes
    assert len(originals) > 5  # several chunks (20 kB each), so several message indexes per channel
    assert again == originals  # schema, channel and message records inside each chunk
    # ... of the messages given, and every message index entry points at its message in its chunk
    got, chunk = [], None
    for record in StreamReader(io.BytesIO(blob), emit_chunks=True).records:
        if isinstance(record, Chunk):
            chunk = record
            got += [(r.channel_id, r.log_time, r.publish_time, r.sequence, r.data)
                    for r in breakup_chunk(record) if isinstance(r, Message)]
        elif isinstance(record, MessageIndex):
            for stamp, offset in record.records:
                msg = next(r for r in StreamReader(io.BytesIO(bytes(chunk.data)[offset:]), skip_magic=True).records)
                assert isinstance(msg, Message) and (msg.channel_id, msg.log_time) == (record.channel_id, stamp)
    want = [(cid, stamp, stamp, seq, data) for cid, stamp, seq, data in _messages(np.random.default_rng(5), 400)]
    assert got == want


def test_zstd_file_reads_back_the_messages():
    from mcap.reader import make_reader

    blob = _written("zstd")
    whole, _, _ = _reserialised(blob)
    assert whole == blob
    got = [(c.id, m.log_time, m.publish_time, m.sequence, m.data)
           for _, c, m in make_reader(io.BytesIO(blob)).iter_messages(log_time_order=False)]
    want = [(cid, stamp, stamp, seq, data) for cid, stamp, seq, data in _messages(np.random.default_rng(5), 400)]
    assert got == want
