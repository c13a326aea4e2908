"""Fuzz the MCAP reader (hypothesis): mutated files never crash and never pass a wrong value as complete.

Each test mutates one small valid file (written with the mcap library) by
byte flips, truncation, insertion, deletion, overwritten runs, or swapping /
duplicating / dropping whole chunk records, and reads it.  Properties:

1. the only exceptions are :class:`~pipeline.ingest.errors.IngestError`
   subclasses (documented failures);
2. a result marked ``complete`` holds exactly the original samples (same
   sources, same times to the ns, same values bit for bit) and metadata:
   damage is never silent;
3. for chunked files with CRCs, every sample returned under a source name of
   the original is one of its original samples, whatever the completeness
   (chunk contents are CRC-checked; only a damaged channel record outside a
   chunk can rename a source, and that is flagged ``corrupt``).

The protobuf file is read twice per input, with the numba kernel and with
the protobuf library (``protobuf_decoder="library"``).  The suite runs
``MCAP_FUZZ_EXAMPLES`` examples per test (default 400, 1,600 in all); ``scripts/fuzz_readers.py`` runs the same tests with 10,000+.
With ``MCAP_FUZZ_REPORT=<file>`` the outcome counts are written there.
"""

from __future__ import annotations

import atexit
import collections
import json
import os
import struct
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pipeline.ingest.errors import IngestError
from pipeline.ingest.mcap_reader import read_mcap
from pipeline.ingest.mcap_samples import write_sample_mcap

EXAMPLES = int(os.environ.get("MCAP_FUZZ_EXAMPLES", "400"))
REPORT = os.environ.get("MCAP_FUZZ_REPORT")
OUTCOMES: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)

FIXTURES = {
    # name: (layout, encoding, compression, chunked)
    "per_channel_json_zstd": ("per_channel", "json", "zstd", True),
    "all_in_one_protobuf_lz4": ("all_in_one", "protobuf", "lz4", True),
    "batched_json_none": ("batched", "json", "none", True),
    "unchunked_per_channel_json": ("per_channel", "json", "none", False),
}


def _write_report() -> None:
    if REPORT:
        Path(REPORT).write_text(json.dumps({k: dict(v) for k, v in OUTCOMES.items()}, indent=1, sort_keys=True))


atexit.register(_write_report)


def samples(raw) -> dict[str, set[tuple[int, float]]]:
    out = {}
    for name, ch in raw.channels.items():
        ns = np.rint(ch.time * 1e9).astype(np.int64) + raw.time_origin_ns
        out[name] = set(zip(ns.tolist(), ch.values.view(np.int64).tolist()))  # bit patterns: NaN-safe, exact
    return out


def chunk_spans(data: bytes) -> list[tuple[int, int]]:
    """(start, end) of each top-level Chunk record of a valid file."""
    spans, pos = [], 8
    while pos + 9 <= len(data) - 8:
        op, length = data[pos], struct.unpack_from("<Q", data, pos + 1)[0]
        if op == 0x06:
            spans.append((pos, pos + 9 + length))
        pos += 9 + length
    return spans


class Fixture:
    def __init__(self, folder: Path, name: str) -> None:
        layout, encoding, compression, chunked = FIXTURES[name]
        self.name = name
        self.chunked = chunked
        self.path = folder / f"{name}.mcap"
        write_sample_mcap(self.path, layout, encoding, compression, n=30, chunk_size=500, chunked=chunked,
                          metadata={"rig": {"rig": "fuzz", "seed": "1"}})
        self.data = self.path.read_bytes()
        self.reference = read_mcap(self.path)
        assert self.reference.completeness == "complete"
        self.samples = samples(self.reference)
        self.chunks = chunk_spans(self.data)
        self.mutant = folder / f"{name}.mutant.mcap"


@pytest.fixture(scope="module")
def fixtures():
    folder = Path(tempfile.mkdtemp(prefix="mcap_fuzz_"))
    return {name: Fixture(folder, name) for name in FIXTURES}


@st.composite
def mutations(draw, fx: Fixture) -> tuple[str, bytes]:
    data = bytearray(fx.data)
    n = len(data)
    rnd = draw(st.randoms(use_true_random=False))

    def position(limit: int) -> int:
        # hypothesis favours small integers (the magic, the header); spread most positions uniformly
        if draw(st.booleans()):
            return draw(st.integers(0, limit))
        return rnd.randint(0, limit)

    kinds = ["flip", "truncate", "insert", "delete", "overwrite"]
    if len(fx.chunks) >= 2:
        kinds += ["swap_chunks", "duplicate_chunk", "drop_chunk"]
    kind = draw(st.sampled_from(kinds))
    if kind == "flip":
        for _ in range(draw(st.integers(1, 4))):
            data[position(n - 1)] ^= draw(st.integers(1, 255))
    elif kind == "truncate":
        data = data[: position(n - 1)]
    elif kind == "insert":
        at = position(n)
        data[at:at] = draw(st.binary(min_size=1, max_size=32))
    elif kind == "delete":
        at = position(n - 1)
        del data[at : at + draw(st.integers(1, 64))]
    elif kind == "overwrite":
        at = position(n - 1)
        junk = draw(st.binary(min_size=1, max_size=24))
        data[at : at + len(junk)] = junk
    else:
        k = draw(st.integers(0, len(fx.chunks) - 1))
        a0, a1 = fx.chunks[k]
        if kind == "drop_chunk":
            del data[a0:a1]
        elif kind == "duplicate_chunk":
            j = draw(st.integers(0, len(fx.chunks) - 1))
            b0 = fx.chunks[j][0]
            data[b0:b0] = fx.data[a0:a1]
        else:
            j = draw(st.integers(0, len(fx.chunks) - 2))
            j = j + 1 if j >= k else j
            (x0, x1), (y0, y1) = sorted([fx.chunks[k], fx.chunks[j]])
            data = data[:x0] + fx.data[y0:y1] + data[x1:y0] + fx.data[x0:x1] + data[y1:]
    return kind, bytes(data)


def check(fx: Fixture, kind: str, data: bytes) -> None:
    fx.mutant.write_bytes(data)
    if os.environ.get("MCAP_FUZZ_KEEP"):  # keep the last input of each fixture for a post-mortem
        Path(os.environ["MCAP_FUZZ_KEEP"]).joinpath(fx.name + ".mcap").write_bytes(data)
        Path(os.environ["MCAP_FUZZ_KEEP"]).joinpath(fx.name + ".orig.mcap").write_bytes(fx.data)
    check_read(fx, kind, data, {})
    if "protobuf" in fx.name:  # the library decoder path too
        check_read(fx, kind, data, {"protobuf_decoder": "library"})


def check_read(fx: Fixture, kind: str, data: bytes, options: dict) -> None:
    label = " (library decoder, same inputs)" if options else ""
    try:
        raw = read_mcap(fx.mutant, **options)
    except IngestError as exc:
        OUTCOMES[fx.name + label][f"{kind}:{type(exc).__name__}"] += 1
        return
    OUTCOMES[fx.name + label][f"{kind}:{raw.completeness}"] += 1
    assert raw.completeness in ("complete", "truncated", "corrupt")
    got = samples(raw)
    if raw.completeness == "complete":
        assert got == fx.samples, "damage passed as complete with other samples"
        assert raw.metadata == fx.reference.metadata
        return
    if fx.chunked:
        for name, values in got.items():
            if name in fx.samples:
                assert values <= fx.samples[name], f"a value that was never written, source {name}"
            else:
                assert raw.completeness == "corrupt", f"unknown source {name} not flagged"


def _fuzz(fixtures, name, data_strategy):
    fx = fixtures[name]
    kind, data = data_strategy.draw(mutations(fx))
    check(fx, kind, data)


_SETTINGS = settings(max_examples=EXAMPLES, deadline=None, database=None,
                     suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                            HealthCheck.function_scoped_fixture])


@_SETTINGS
@given(st.data())
def test_fuzz_per_channel_json_zstd(fixtures, data):
    _fuzz(fixtures, "per_channel_json_zstd", data)


@_SETTINGS
@given(st.data())
def test_fuzz_all_in_one_protobuf_lz4(fixtures, data):
    _fuzz(fixtures, "all_in_one_protobuf_lz4", data)


@_SETTINGS
@given(st.data())
def test_fuzz_batched_json_uncompressed(fixtures, data):
    _fuzz(fixtures, "batched_json_none", data)


@_SETTINGS
@given(st.data())
def test_fuzz_unchunked_json(fixtures, data):
    _fuzz(fixtures, "unchunked_per_channel_json", data)
