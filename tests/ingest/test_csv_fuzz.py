"""Fuzz the CSV ingest path: 12,000 mutated files, only documented errors.

10,000 inputs from a seeded random mutation loop (cheap: ~1.5 ms each) and
2,000 more from hypothesis (which shrinks a failure to a minimal case).
Each input takes one of several valid seed files (native layout with
comments and gaps, semicolon DAQ export with a rig config, tab-separated,
decimal comma, quoted header with CRLF), applies 1 to 4 byte-level mutations
(overwrite, insert, delete, truncate, duplicate or swap lines) and reads it
with :func:`pipeline.ingest.read_log`.  The read must either return a log that
keeps the canonical invariants (finite strictly increasing time, no infinite
value, canonical columns) or raise an :class:`IngestError`; any other
exception is a bug.
"""

from __future__ import annotations

import os
import tempfile

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pipeline.ingest import read_log
from pipeline.ingest.config import parse_config
from pipeline.ingest.errors import IngestError
from pipeline.log import CHANNELS, Log

_NATIVE = (
    b'# format: "pipeline-native-csv"\n# format_version: 1\n# completeness: "complete"\n# warnings: []\n'
    b'# meta.rig: "festo_slt20"\ntime [s],position [m],pressure_a [Pa],truth/pressure_a [Pa]\n'
    b"0.0,0.001,101325.0,101400.5\n0.001,0.0015,,101401.5\n0.002,0.002,120000.0,\n"
    b"0.003,-0.0025,130000.0,101403.25\n0.004,3e-3,140000.0,101404.0\n"
)
_DAQ = b"0;0.5;14.7;0\n1;0.75;15.2;1\n2;1.0;16.9;1\n3;1.25;18.0;0\n"
_DAQ_CONFIG = parse_config(
    {
        "csv": {"delimiter": ";", "header": False, "columns": ["t", "pot", "pa", "inlet"]},
        "time": {"source": "t", "unit": "ms"},
        "channels": {
            "position": {"source": "pot", "unit": "V", "calibration": {"gain": "10 mm/V", "offset": "-5 mm"}},
            "pressure_a": {"source": "pa", "unit": "psig"},
            "inlet_valve": {"source": "inlet", "unit": "dimensionless"},
        },
        "required": ["position"],
    }
)
_TAB = b"time [ms]\tposition [mm]\tvelocity [mm/s]\n0\t1.5\t10\n0.5\t1.6\t11\n1.25\t1.7\t12\n2\t1.8\t\n"
_COMMA_DECIMAL = b"time [s];position [mm];pressure_b [kPa gauge]\n0,0;1,5;300,5\n0,001;2,25;301\n0,002;3;302,75\n"
_QUOTED = b'\xef\xbb\xbf# export\r\n"time [s]","position [in]",\r\n0,0.5,\r\n\r\n1,0.25,\r\n2,0.125,\r\n'

_SEEDS = [(_NATIVE, None), (_DAQ, _DAQ_CONFIG), (_TAB, None), (_COMMA_DECIMAL, None), (_QUOTED, None)]

# Bytes that matter to a CSV parser, plus some that should never appear.
_ALPHABET = list(b"0123456789.,;\t\n\r-+eE #\"[]:") + [0, 0xFF, 0xC3]
_TOKENS = [b"nan", b"inf", b"-inf", b"NaN", b"1e309", b"", b"\n\n", b"# c\n", b"[ms]", b"[psig]", b"\"", b"x"]

_mutation = st.one_of(
    st.tuples(st.just("set"), st.floats(0, 1), st.sampled_from(_ALPHABET)),
    st.tuples(st.just("insert"), st.floats(0, 1), st.binary(min_size=1, max_size=6) | st.sampled_from(_TOKENS)),
    st.tuples(st.just("delete"), st.floats(0, 1), st.integers(1, 12)),
    st.tuples(st.just("truncate"), st.floats(0, 1), st.just(0)),
    st.tuples(st.just("dup_line"), st.floats(0, 1), st.just(0)),
    st.tuples(st.just("swap_lines"), st.floats(0, 1), st.floats(0, 1)),
)


def _mutate(data: bytes, ops) -> bytes:
    buf = bytearray(data)
    for kind, where, arg in ops:
        at = int(where * len(buf)) if buf else 0
        if kind == "set" and buf:
            buf[min(at, len(buf) - 1)] = arg
        elif kind == "insert":
            buf[at:at] = arg
        elif kind == "delete":
            del buf[at : at + arg]
        elif kind == "truncate":
            del buf[at:]
        elif kind in ("dup_line", "swap_lines"):
            lines = bytes(buf).split(b"\n")
            i = min(int(where * len(lines)), len(lines) - 1)
            if kind == "dup_line":
                lines.insert(i, lines[i])
            else:
                j = min(int(arg * len(lines)), len(lines) - 1)
                lines[i], lines[j] = lines[j], lines[i]
            buf = bytearray(b"\n".join(lines))
    return bytes(buf)


def _random_ops(rng: np.random.Generator) -> list[tuple]:
    ops = []
    for _ in range(int(rng.integers(1, 5))):
        kind = ("set", "insert", "delete", "truncate", "dup_line", "swap_lines")[int(rng.integers(6))]
        where = float(rng.random())
        if kind == "set":
            arg = _ALPHABET[int(rng.integers(len(_ALPHABET)))]
        elif kind == "insert":
            if rng.random() < 0.5:
                arg = _TOKENS[int(rng.integers(len(_TOKENS)))] or b","
            else:
                arg = bytes(_ALPHABET[int(k)] for k in rng.integers(len(_ALPHABET), size=int(rng.integers(1, 7))))
        elif kind == "delete":
            arg = int(rng.integers(1, 13))
        elif kind == "swap_lines":
            arg = float(rng.random())
        else:
            arg = 0
        ops.append((kind, where, arg))
    return ops


def _check_invariants(log: Log) -> None:
    t = log.time
    assert np.all(np.isfinite(t))
    assert t.size == 0 or np.all(np.diff(t) > 0)
    for name in log.data.columns:
        assert name in CHANNELS
        assert not np.isinf(log.channel(name)).any()
    assert log.completeness in ("complete", "truncated", "corrupt")


_FOLDER = tempfile.mkdtemp(prefix="csv_fuzz_")


@settings(max_examples=2_000, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(seed=st.integers(0, len(_SEEDS) - 1), ops=st.lists(_mutation, min_size=1, max_size=4),
       suffix=st.sampled_from([".csv", ".txt", ".tsv"]))
def test_mutated_csv_files_raise_only_documented_errors(seed, ops, suffix):
    data, config = _SEEDS[seed]
    path = os.path.join(_FOLDER, "fuzz" + suffix)
    with open(path, "wb") as stream:
        stream.write(_mutate(data, ops))
    try:
        log = read_log(path, config)
    except IngestError:
        return
    _check_invariants(log)


def _read_or_documented_error(data: bytes, config, suffix: str) -> str:
    path = os.path.join(_FOLDER, "loop" + suffix)
    with open(path, "wb") as stream:
        stream.write(data)
    try:
        log = read_log(path, config)
    except IngestError as exc:
        return type(exc).__name__
    _check_invariants(log)
    return "ok"


def test_ten_thousand_random_mutations():
    rng = np.random.default_rng(20240611)
    outcomes: dict[str, int] = {}
    for k in range(10_000):
        data, config = _SEEDS[k % len(_SEEDS)]
        ops = _random_ops(rng)
        try:
            outcome = _read_or_documented_error(_mutate(data, ops), config, (".csv", ".txt", ".tsv")[k % 3])
        except Exception as exc:  # report the reproducer, not just the traceback
            raise AssertionError(f"input {k}: seed {k % len(_SEEDS)}, ops {ops!r}: {type(exc).__name__}: {exc}") from exc
        outcomes[outcome] = outcomes.get(outcome, 0) + 1
    # The mutations exercise both outcomes and several error kinds (the test can fail).
    assert outcomes.get("ok", 0) > 500 and sum(v for k, v in outcomes.items() if k != "ok") > 2000, outcomes
    assert len(outcomes) >= 5, outcomes


def test_seeds_are_valid():
    for data, config in _SEEDS:
        path = os.path.join(_FOLDER, "seed.csv")
        with open(path, "wb") as stream:
            stream.write(data)
        log = read_log(path, config)
        _check_invariants(log)
        assert log.data.shape[0] >= 3
