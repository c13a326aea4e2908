"""``python -m pipeline run LOG -o OUT``: ingest -> condition -> observe -> replay -> metrics -> outputs.

:func:`run_log` is the library entry point the CLI wraps:

1. **ingest** (:func:`pipeline.ingest.read_log`; the input file is only read);
2. **condition** (:func:`pipeline.condition.condition`): uniform time grid,
   zero-lag and analog-emulated velocity and acceleration from the position;
3. **observe** (:func:`pipeline.observe.offline.run_observers`): every observer
   offline from ``initial_pressure``, audited (:mod:`pipeline.observe.audit`)
   against the measured and, when present, the true chamber pressures; the
   on-board estimate (``estimate/*``) is audited too, as ``onboard``;
4. **replay** (:func:`pipeline.replay.models.replay_log`): the plant model
   driven by the logged inputs;
5. **tracking** (:mod:`pipeline.replay.tracking`): tracking error, amplitude
   ratio and phase at the excitation frequency, the sensors/observer partner
   log's tracking and the pair verdict, the sweep's frequency response;
   reservoir regulation (Ch. IV);
6. **criteria** (:mod:`pipeline.criteria`) and the outputs, written into a
   temporary folder next to ``OUT`` and moved in file by file (each rename
   atomic, ``summary.json`` last, so a complete summary means complete outputs):

   - ``summary.json``: versioned schema, ``docs/SUMMARY_SCHEMA.md``;
   - ``derived.parquet``: the conditioned log (every channel on the uniform
     grid) plus ``observer/*`` and ``replay/*``, column ``time`` [s];
   - ``derived.mcap``: the derived channels only (``condition/``,
     ``observer/``, ``replay/``) as JSON-schema topics ``/derived/<channel>``,
     to open in Foxglove beside the original log (whose topics are
     ``/<channel>``).

Exit status (``RunResult.status``): 0 every evaluated criterion passed, 1 one
failed; bad input raises a :class:`pipeline.errors.PipelineError` (exit 2).

The derived MCAP is written by :func:`write_derived_mcap`, a vectorised writer
of the native layout (one ``{"value":x}`` message per sample, a JSON schema per
SI unit, chunk indexes, statistics, CRCs) with the topics under a prefix and
values in the layout's fixed-decimal form (``COMPACT_DECIMALS``: 1 mPa, 1 nm,
...).  ``pipeline.logformat.write_mcap`` builds each message in Python (about
4 us per message, 25 s for the ~6 M messages of a 10-minute log); this writer
packs the records in a numba kernel (~0.1 us per message).
"""

from __future__ import annotations

import math
import os
import secrets
import shutil
import struct
import time as _time
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from numba import njit

from pipeline import __version__
from pipeline.criteria import evaluate, exit_status, load_criteria
from pipeline.errors import BadInputError
from pipeline.log import CHANNELS, Log
from pipeline.observe.audit import audit_chamber
from pipeline.observe.offline import (DEFAULT_INITIAL_PRESSURE, OBSERVERS, UKF_MAX_SAMPLES, ObserverRun,
                                      run_observers)
from pipeline.physics.params import ChemofluidicRig, PneumaticRig, load_rig
from pipeline.replay.models import replay_log
from pipeline.replay.tracking import (DEFAULT_SETTLE, compare_pair, find_partner, frequency_response,
                                      tracking_metrics)

#: Version of the summary.json layout (docs/SUMMARY_SCHEMA.md).  Bump the major on a breaking change.
SCHEMA_VERSION = "1.1"
SUMMARY_NAME = "summary.json"
PARQUET_NAME = "derived.parquet"
MCAP_NAME = "derived.mcap"
REPORT_NAME = "report.html"
#: Topic prefix of the derived MCAP.
DERIVED_PREFIX = "/derived"
#: Channel groups written to the derived MCAP.
DERIVED_GROUPS = ("condition", "observer", "replay")
#: zstd level of the derived MCAP chunks.
ZSTD_LEVEL = 1


@dataclass
class RunResult:
    """``status`` (0 pass, 1 a criterion failed), the ``summary`` dict as written, and the output ``paths``."""

    status: int
    summary: dict[str, Any]
    paths: dict[str, Path] = field(default_factory=dict)
    #: wall seconds of the HTML report (kernel start included); None without a report.  Not in summary.json,
    #: which the report itself displays and which must not change when the report is re-rendered.
    report_seconds: float | None = None


# ------------------------------------------------------------------------------------------- stages

def read_input(path: str | os.PathLike, config: Any = None) -> Log:
    """The canonical log of ``path`` (the ingest stage, :func:`pipeline.ingest.read_log`)."""
    from pipeline.ingest import read_log

    return read_log(path, config)


def condition_log(log: Log, derivative_method: str | None = "auto") -> Log:
    """The condition stage (uniform grid; derivatives only when the log has a position)."""
    from pipeline.condition import condition

    return condition(log, derivative_method=derivative_method if log.has("position") else None)


def _rig_for(log: Log, params: str | os.PathLike | None) -> tuple[PneumaticRig | ChemofluidicRig, dict[str, Any]]:
    if params is not None:
        rig = load_rig(params)
        from pipeline.logformat import file_sha256

        p = Path(params)
        info = {"name": rig.name, "from": "params", "parameters_file": str(p.resolve()),
                "parameters_sha256": file_sha256(p) if p.is_file() else None,
                "log_rig": log.metadata.get("rig")}
    else:
        name = log.metadata.get("rig")
        if not name:
            raise BadInputError("the log's metadata names no rig; pass params=<rig file> (run --params FILE)")
        rig = load_rig(str(name))
        info = {"name": rig.name, "from": "log metadata", "parameters_file": None}
    info["kind"] = "pneumatic" if isinstance(rig, PneumaticRig) else "chemofluidic"
    return rig, info


def _settings(metadata: dict[str, Any]) -> dict[str, Any]:
    """Experiment settings from the log metadata (JSON strings decoded)."""
    import json

    keys = ("reference", "frequency", "amplitude", "edge_time", "frequency_start", "frequency_end",
            "disturbance_windows", "tracking_start", "reservoir_set_point", "duration")
    out = {}
    for k in keys:
        if k in metadata:
            v = metadata[k]
            if isinstance(v, str) and v[:1] in "[{":
                try:
                    v = json.loads(v)
                except ValueError:
                    pass
            out[k] = v
    return out


def _audit(cond: Log, run: ObserverRun, velocity_name: str | None) -> tuple[dict[str, Any], dict[str, str]]:
    t = cond.time
    velocity = cond.channel(velocity_name) if velocity_name and cond.has(velocity_name) else None
    estimates = dict(run.estimates)
    if cond.has("estimate/pressure_a") and cond.has("estimate/pressure_b"):
        estimates["onboard"] = (cond.channel("estimate/pressure_a"), cond.channel("estimate/pressure_b"))
    out: dict[str, Any] = {}
    skipped: dict[str, str] = {}
    has_meas = cond.has("pressure_a") and cond.has("pressure_b")
    has_truth = cond.has("truth/pressure_a") and cond.has("truth/pressure_b")
    if not has_meas:
        skipped["measured"] = ("no measured chamber pressures (pressure_a / pressure_b): observer-mode run, "
                               "the transducers were unplugged")
    if not has_truth:
        skipped["truth"] = "no truth/pressure_* channels (a rig log)"
    for name, (pa, pb) in estimates.items():
        out[name] = {}
        for ch, est in (("a", pa), ("b", pb)):
            entry: dict[str, Any] = {}
            if has_meas:
                entry["measured"] = audit_chamber(t, est, cond.channel(f"pressure_{ch}"), velocity)
            if has_truth:
                entry["truth"] = audit_chamber(t, est, cond.channel(f"truth/pressure_{ch}"), velocity)
            out[name][ch] = entry
    return out, skipped


def _tracking(log: Log, settings: dict[str, Any], settle: float) -> dict[str, Any] | None:
    if not (log.has("position") and log.has("position_desired")):
        return None
    start = float(log.time[0]) + settle + float(settings.get("tracking_start", 0.0) or 0.0)
    freq = settings.get("frequency") if settings.get("reference") in ("sine", "square") else None
    return tracking_metrics(log.time, log.channel("position_desired"), log.channel("position"),
                            frequency=freq, start=start)


def _reservoir(log: Log, settings: dict[str, Any]) -> dict[str, Any] | None:
    """Reservoir regulation (Fig. 4-3e): time to 95% of the set point, then max / RMS deviation [s, Pa]."""
    if not (log.has("pressure_reservoir") and log.has("pressure_reservoir_desired")):
        return None
    t = log.time
    p, pd_ = log.channel("pressure_reservoir"), log.channel("pressure_reservoir_desired")
    ok = np.isfinite(p) & np.isfinite(pd_)
    reached = np.flatnonzero(ok & (p >= 0.95 * pd_))
    if reached.size == 0:
        return {"rise_time": None, "note": "never reached 95% of the set point"}
    k = int(reached[0])
    e = (p - pd_)[k:][ok[k:]]
    return {"rise_time": float(t[k] - t[0]), "max_deviation": float(np.max(np.abs(e))),
            "rms_deviation": float(np.sqrt(np.mean(e * e))), "mean_deviation": float(np.mean(e))}


#: Measured pressure channels whose maximum is the run's ``peak_pressure``.
PEAK_PRESSURE_CHANNELS = ("pressure_vessel", "pressure_a", "pressure_b")


def _peak_pressure(log: Log) -> float | None:
    """Largest measured chamber/vessel pressure [Pa abs] (Ch. II figures quote peaks); None without transducers."""
    peaks = [float(np.nanmax(log.channel(c))) for c in PEAK_PRESSURE_CHANNELS
             if log.has(c) and np.isfinite(log.channel(c)).any()]
    return max(peaks) if peaks else None


def _pair(path: Path, log: Log, tracking: dict[str, Any] | None, settings: dict[str, Any], settle: float,
          partner: str | os.PathLike | None, config: Any) -> dict[str, Any] | None:
    if tracking is None:
        return None
    mode = str(log.metadata.get("mode", ""))
    if mode not in ("sensors", "observer"):
        return {"reason": f"mode {mode or 'unknown'!r} is neither sensors nor observer"}
    other = Path(partner) if partner is not None else find_partner(path, log.metadata.get("experiment"))
    if other is None:
        return {"reason": "no sensors/observer partner log found next to the input (pass partner=...)"}
    if other.resolve() == path.resolve():
        return {"reason": "the partner is the input itself"}
    plog = read_input(other, config)
    pmode = str(plog.metadata.get("mode", ""))
    ptrack = _tracking(plog, _settings(plog.metadata) or settings, settle)
    if ptrack is None:
        return {"reason": f"partner {other.name} has no position / position_desired", "partner_file": str(other)}
    if {mode, pmode} != {"sensors", "observer"}:
        return {"reason": f"partner {other.name} has mode {pmode!r}; need one sensors and one observer run",
                "partner_file": str(other)}
    sens, obs = (tracking, ptrack) if mode == "sensors" else (ptrack, tracking)
    out = compare_pair(sens, obs)
    out.update(partner_file=str(other.resolve()), partner_sha256=plog.metadata.get("sha256"), partner_mode=pmode)
    return out


# ------------------------------------------------------------------------------------------- JSON helpers

def _clean(value: Any) -> Any:
    """JSON-ready: NaN/inf -> None, numpy -> Python, tuples -> lists, NamedTuples -> dicts."""
    if isinstance(value, np.ndarray):
        return [_clean(v) for v in value.tolist()]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, (str, bool, int)) or value is None:
        return value
    if hasattr(value, "_asdict"):
        return {k: _clean(v) for k, v in value._asdict().items()}
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if isinstance(value, Path):
        return str(value)
    return str(value)


# ------------------------------------------------------------------------------------------- schema check

#: Top-level keys of summary.json and their JSON types (docs/SUMMARY_SCHEMA.md).
SUMMARY_KEYS: dict[str, tuple[type, ...]] = {
    "schema_version": (str,), "software_version": (str,), "status": (int,), "status_text": (str,),
    "source": (dict,), "rig": (dict,), "experiment": (dict,), "completeness": (str,), "warnings": (list,),
    "options": (dict,), "parameters": (dict,), "conditioning": (dict, type(None)), "metrics": (dict,),
    "criteria_config": (dict,), "criteria": (list,), "outputs": (dict,), "timings": (dict,),
}
_CRITERION_KEYS = ("name", "claim", "source", "value", "threshold", "unit", "passed", "status")


def validate_summary(summary: dict[str, Any]) -> None:
    """Check ``summary`` against the documented layout (docs/SUMMARY_SCHEMA.md); raise BadInputError naming the key."""
    import json

    def fail(key: str, why: str) -> None:
        raise BadInputError(f"summary.json: {key}: {why}")

    if not isinstance(summary, dict):
        fail("<root>", "not an object")
    for key, types in SUMMARY_KEYS.items():
        if key not in summary:
            fail(key, "missing")
        if not isinstance(summary[key], types) or (types == (int,) and isinstance(summary[key], bool)):
            fail(key, f"has type {type(summary[key]).__name__}, expected {'/'.join(t.__name__ for t in types)}")
    if summary["schema_version"].split(".")[0] != SCHEMA_VERSION.split(".")[0]:
        fail("schema_version", f"{summary['schema_version']!r} is not version {SCHEMA_VERSION.split('.')[0]}.x")
    if summary["status"] not in (0, 1):
        fail("status", f"{summary['status']!r} is not 0 or 1")
    if summary["completeness"] not in ("complete", "truncated", "corrupt"):
        fail("completeness", f"{summary['completeness']!r}")
    for key in ("file", "name", "sha256", "bytes"):
        if key not in summary["source"]:
            fail(f"source.{key}", "missing")
    if summary["rig"].get("kind") not in ("pneumatic", "chemofluidic") or not summary["rig"].get("name"):
        fail("rig", "needs name and kind (pneumatic / chemofluidic)")
    for key in ("name", "kind", "mode", "figures", "settings"):
        if key not in summary["experiment"]:
            fail(f"experiment.{key}", "missing")
    if not all(isinstance(w, str) for w in summary["warnings"]):
        fail("warnings", "entries must be strings")
    for i, entry in enumerate(summary["criteria"]):
        for key in _CRITERION_KEYS:
            if key not in entry:
                fail(f"criteria[{i}].{key}", "missing")
        expected = {True: "passed", False: "failed", None: "skipped"}[entry["passed"]]
        if entry["status"] != expected:
            fail(f"criteria[{i}].status", f"{entry['status']!r} does not match passed={entry['passed']!r}")
        if entry["passed"] is None and not entry.get("reason"):
            fail(f"criteria[{i}].reason", "a skipped criterion must say why")
    failed = any(e["passed"] is False for e in summary["criteria"])
    if summary["status"] != (1 if failed else 0):
        fail("status", f"{summary['status']} does not match the criteria (a failed one: {failed})")
    try:
        json.dumps(summary, allow_nan=False)
    except ValueError as exc:
        fail("<root>", f"not strict JSON ({exc})")


# ------------------------------------------------------------------------------------------- derived MCAP

@njit(cache=True, nogil=True)
def _put_u(buf, pos, value, nbytes):
    for i in range(nbytes):
        buf[pos + i] = (value >> (8 * i)) & 0xFF
    return pos + nbytes


@njit(cache=True, nogil=True)
def _fill_records(q, present, decimals, stamps, seq, counts, row, col, buf, limit):
    """Message records from (row, col) on into ``buf`` until ``limit`` bytes; returns the new state.

    Message record: opcode 0x05, u64 length, u16 channel id (col + 1), u32
    sequence, u64 log_time, u64 publish_time, payload ``{"value":<fixed decimals>}``.
    """
    n, m = q.shape
    pos = 0
    first = -1
    last = -1
    digits = np.empty(24, dtype=np.uint8)
    prefix = np.array([123, 34, 118, 97, 108, 117, 101, 34, 58], dtype=np.uint8)  # {"value":
    count = 0
    while row < n and pos < limit:
        if present[row, col]:
            v = q[row, col]
            d = decimals[col]
            neg = v < 0
            a = -v if neg else v
            scale = 1
            for _ in range(d):
                scale *= 10
            ip = a // scale
            fp = a - ip * scale
            nd = 0
            # fraction digits, then the point, then the integer digits (reversed)
            for _ in range(d):
                digits[nd] = 48 + fp % 10
                fp //= 10
                nd += 1
            if d > 0:
                digits[nd] = 46
                nd += 1
            if ip == 0:
                digits[nd] = 48
                nd += 1
            while ip > 0:
                digits[nd] = 48 + ip % 10
                ip //= 10
                nd += 1
            if neg and a != 0:
                digits[nd] = 45
                nd += 1
            payload = 9 + nd + 1
            buf[pos] = 5
            pos = _put_u(buf, pos + 1, 22 + payload, 8)
            pos = _put_u(buf, pos, col + 1, 2)
            pos = _put_u(buf, pos, seq[col] & 0xFFFFFFFF, 4)
            pos = _put_u(buf, pos, stamps[row], 8)
            pos = _put_u(buf, pos, stamps[row], 8)
            for i in range(9):
                buf[pos + i] = prefix[i]
            pos += 9
            for i in range(nd):
                buf[pos + i] = digits[nd - 1 - i]
            pos += nd
            buf[pos] = 125
            pos += 1
            seq[col] += 1
            counts[col] += 1
            count += 1
            if first < 0:
                first = stamps[row]
            last = stamps[row]
        col += 1
        if col == m:
            col = 0
            row += 1
    return row, col, pos, first, last, count


def write_derived_mcap(columns: dict[str, np.ndarray], time: np.ndarray, path: str | os.PathLike,
                       metadata: dict[str, Any], *, prefix: str = DERIVED_PREFIX,
                       chunk_size: int = 1 << 20, format_name: str = "pipeline-derived-mcap",
                       warnings: list[str] | None = None, completeness: str | None = None) -> Path:
    """Write canonical channels as an MCAP with topics ``prefix + "/" + channel`` (module docstring).

    ``columns`` maps canonical channel names (``CHANNELS``) to arrays on
    ``time`` [s]; NaN samples are not written.  Values with COMPACT_DECIMALS
    fixed decimals per SI unit.  Metadata records: ``rig`` (the flat
    string map of ``metadata``, JSON for non-strings) and ``pipeline.logformat``
    (``format`` = ``format_name``, ``format_version`` 1, ``json_keys``,
    ``topic_prefix``, ``decimals``, and ``warnings`` / ``completeness`` when
    given).  Chunks of ``chunk_size`` uncompressed bytes, zstd level
    :data:`ZSTD_LEVEL`, no message indexes (as the native writer).
    With ``prefix=""`` and ``format_name="pipeline-native-mcap"`` the file
    is the native layout of ``datasets/README.md`` written with
    ``decimals=COMPACT_DECIMALS`` (what ``read_mcap_native`` reads; the
    benchmark writes its 10-minute input log this way), except that a value
    exactly halfway between two decimals may round the other way than
    ``"%.nf"`` and -0.000 is written 0.000.  Written atomically.
    """
    import json

    import zstandard
    from mcap.data_stream import RecordBuilder
    from mcap.opcode import Opcode
    from mcap.records import (Channel, Chunk, ChunkIndex, DataEnd, Footer, Header, Metadata, MetadataIndex, Schema,
                              Statistics, SummaryOffset)

    from pipeline.logformat import COMPACT_DECIMALS, atomic_output
    from pipeline.logformat.layout import MCAP_LIBRARY, channel_metadata, schema_name, schema_text

    names = [c for c in CHANNELS if c in columns]
    unknown = sorted(set(columns) - set(names))
    if unknown:
        raise BadInputError(f"write_derived_mcap: non-canonical channels {unknown}")
    t = np.asarray(time, dtype=float)
    n, m = t.size, len(names)
    stamps = np.rint(t * 1e9).astype(np.int64) + np.int64(int(metadata.get("start_time_ns", 0) or 0))
    if n > 1 and not np.all(np.diff(stamps) > 0):
        raise BadInputError("write_derived_mcap: time must increase by at least 1 ns per sample")
    decimals = np.array([COMPACT_DECIMALS[CHANNELS[c].unit] for c in names], dtype=np.int64)
    values = np.column_stack([np.asarray(columns[c], dtype=float) for c in names]) if m else np.zeros((n, 0))
    present = np.isfinite(values)
    scaled = np.where(present, values, 0.0) * (10.0 ** decimals)[None, :]
    if np.any(np.abs(scaled) >= 9.0e15):
        raise BadInputError("write_derived_mcap: a value is too large for its fixed-decimal format")
    q = np.ascontiguousarray(np.rint(scaled).astype(np.int64))
    present = np.ascontiguousarray(present)

    record, json_keys = {}, []
    for key in sorted(metadata):
        value = metadata[key]
        if isinstance(value, str):
            record[key] = value
        else:
            record[key] = json.dumps(_clean(value), sort_keys=True, ensure_ascii=False)
            json_keys.append(key)
    fmt = {"format": format_name, "format_version": "1", "json_keys": json.dumps(json_keys),
           "topic_prefix": prefix, "decimals": json.dumps(COMPACT_DECIMALS, sort_keys=True)}
    if warnings is not None:
        fmt["warnings"] = json.dumps(list(warnings), ensure_ascii=False)
    if completeness is not None:
        fmt["completeness"] = completeness

    schemas: dict[str, Schema] = {}
    channels: list[Channel] = []
    for j, name in enumerate(names, start=1):
        unit = CHANNELS[name].unit
        if unit not in schemas:
            schemas[unit] = Schema(id=len(schemas) + 1, name=schema_name(unit), encoding="jsonschema",
                                   data=schema_text(unit))
        channels.append(Channel(id=j, topic=f"{prefix}/{name}", message_encoding="json",
                                schema_id=schemas[unit].id, metadata=channel_metadata(CHANNELS[name])))

    magic = b"\x89MCAP0\r\n"
    with atomic_output(path) as stream:
        crc = 0
        offset = 0

        def emit(data: bytes) -> None:
            nonlocal crc, offset
            stream.write(data)
            crc = zlib.crc32(data, crc)
            offset += len(data)

        rb = RecordBuilder()
        Header(profile="", library=MCAP_LIBRARY).write(rb)
        emit(magic + rb.end())
        metadata_indexes = []
        for name, data in (("rig", record), ("pipeline.logformat", fmt)):
            Metadata(name=name, metadata=data).write(rb)
            blob = rb.end()
            metadata_indexes.append(MetadataIndex(offset=offset, length=len(blob), name=name))
            emit(blob)
        head = RecordBuilder()
        for s in schemas.values():
            s.write(head)
        for c in channels:
            c.write(head)
        head_bytes = head.end()
        buf = np.empty(chunk_size + 256, dtype=np.uint8)
        seq = np.zeros(m, dtype=np.int64)
        counts = np.zeros(m, dtype=np.int64)
        row = col = 0
        chunk_indexes = []
        total = 0
        t_first, t_last = None, None
        # level 1: twice as fast as the mcap default (3) and no larger on these payloads (measured)
        compressor = zstandard.ZstdCompressor(level=ZSTD_LEVEL)
        first_chunk = True  # schemas and channels go at the start of the first chunk (as the mcap writer does)
        while row < n and m > 0:
            limit = max(chunk_size - (len(head_bytes) if first_chunk else 0), 1)
            row, col, pos, first, last, count = _fill_records(q, present, decimals, stamps, seq, counts, row, col,
                                                              buf, limit)
            if count == 0:
                break  # only absent samples left
            chunk_data = (head_bytes if first_chunk else b"") + buf[:pos].tobytes()
            first_chunk = False
            total += count
            t_first = first if t_first is None else t_first
            t_last = last
            compressed = compressor.compress(chunk_data)
            Chunk(compression="zstd", data=compressed, message_start_time=int(first), message_end_time=int(last),
                  uncompressed_crc=zlib.crc32(chunk_data), uncompressed_size=len(chunk_data)).write(rb)
            blob = rb.end()
            chunk_indexes.append(ChunkIndex(message_start_time=int(first), message_end_time=int(last),
                                            chunk_start_offset=offset, chunk_length=len(blob),
                                            message_index_offsets={}, message_index_length=0, compression="zstd",
                                            compressed_size=len(compressed), uncompressed_size=len(chunk_data)))
            emit(blob)
        DataEnd(data_section_crc=crc).write(rb)
        emit(rb.end())
        summary_start = offset
        sb = RecordBuilder()
        offsets = []

        def group(opcode, records):
            start = sb.count
            for r in records:
                r.write(sb)
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + start,
                                         group_length=sb.count - start))

        group(Opcode.SCHEMA, schemas.values())
        group(Opcode.CHANNEL, channels)
        group(Opcode.STATISTICS, [Statistics(
            attachment_count=0, channel_count=m,
            channel_message_counts={j + 1: int(counts[j]) for j in range(m)},
            chunk_count=len(chunk_indexes), message_count=int(total),
            message_end_time=int(t_last or 0), message_start_time=int(t_first or 0),
            metadata_count=len(metadata_indexes), schema_count=len(schemas))])
        group(Opcode.CHUNK_INDEX, chunk_indexes)
        group(Opcode.METADATA_INDEX, metadata_indexes)
        summary_offset_start = summary_start + sb.count
        for o in offsets:
            o.write(sb)
        summary = sb.end()
        summary_crc = zlib.crc32(summary)
        summary_crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, summary_offset_start),
                                 summary_crc)
        stream.write(summary)
        Footer(summary_start=summary_start, summary_offset_start=summary_offset_start,
               summary_crc=summary_crc).write(rb)
        stream.write(rb.end() + magic)
    return Path(path)


# ------------------------------------------------------------------------------------------- parquet

def write_derived_parquet(frame: pd.DataFrame, path: str | os.PathLike, metadata: dict[str, str]) -> Path:
    """``frame`` (index = time [s]) as Parquet with a ``time`` column; units and ``metadata`` in the schema metadata."""
    import json

    import pyarrow as pa
    import pyarrow.parquet as pq

    from pipeline.logformat import atomic_output

    table = pa.Table.from_pandas(frame.reset_index(names="time"), preserve_index=False)
    units = {"time": "s", **{c: CHANNELS[c].unit for c in frame.columns if c in CHANNELS}}
    meta = dict(table.schema.metadata or {})
    meta.update({b"pipeline.units": json.dumps(units, sort_keys=True).encode(),
                 **{f"pipeline.{k}".encode(): str(v).encode() for k, v in metadata.items()}})
    table = table.replace_schema_metadata(meta)
    with atomic_output(path) as stream:
        pq.write_table(table, stream, compression="zstd")
    return Path(path)


# ------------------------------------------------------------------------------------------- run_log

def _check_options(derivatives: str, valve_source: str, observers, ukf_max_samples, derivative_method: str,
                   settle: float) -> None:
    """Reject bad options before any work (every log kind, not only those that use them)."""
    from pipeline.observe.offline import DERIVATIVE_SOURCES, VALVE_SOURCES

    if derivatives not in DERIVATIVE_SOURCES:
        raise BadInputError(f"derivatives must be one of {DERIVATIVE_SOURCES}, got {derivatives!r}")
    if valve_source not in VALVE_SOURCES:
        raise BadInputError(f"valve_source must be one of {VALVE_SOURCES}, got {valve_source!r}")
    bad = sorted(set(observers) - set(OBSERVERS))
    if bad:
        raise BadInputError(f"unknown observers {bad}; choose from {OBSERVERS}")
    if ukf_max_samples is not None and (not isinstance(ukf_max_samples, int) or ukf_max_samples < 0):
        raise BadInputError(f"ukf_max_samples must be None or an int >= 0, got {ukf_max_samples!r}")
    if derivative_method not in ("auto", "savgol", "kalman"):
        raise BadInputError(f"derivative_method must be auto, savgol or kalman, got {derivative_method!r}")
    if not (isinstance(settle, (int, float)) and math.isfinite(settle) and settle >= 0.0):
        raise BadInputError(f"settle must be a finite number of seconds >= 0, got {settle!r}")


def _source_bytes(src: Path) -> int:
    """Size of the log read; a ROS 2 bag folder counts its files."""
    if src.is_dir():
        return sum(p.stat().st_size for p in src.iterdir() if p.is_file())
    return src.stat().st_size


def run_log(path: str | os.PathLike, outdir: str | os.PathLike, *, params: str | os.PathLike | None = None,
            config: Any = None, criteria: Any = None, derivatives: str = "estimated",
            initial_pressure: Any = DEFAULT_INITIAL_PRESSURE, partner: str | os.PathLike | None = None,
            valve_source: str = "auto", observers: tuple[str, ...] = OBSERVERS,
            ukf_max_samples: int | None = UKF_MAX_SAMPLES, derivative_method: str = "auto",
            settle: float = DEFAULT_SETTLE, write_mcap: bool = True, report: bool = True) -> RunResult:
    """Audit one log end to end and write ``outdir/summary.json``, ``derived.parquet``, ``derived.mcap``, ``report.html``.

    Args:
        path: the log (any format the ingest stage reads).
        outdir: output folder (created; files in it are replaced, nothing else is touched).
        params: rig parameter file (``load_rig``; an override file with ``base = ...``, e.g. one
            written by the identification stage) used by the observers and the replay instead of
            the rig named in the log.
        config: ingest rig config for foreign log layouts (``read_log(path, config)``).
        criteria: thresholds: None (the dissertation's claims), a TOML file with ``[criteria]``,
            a mapping or a :class:`~pipeline.criteria.CriteriaConfig`.
        derivatives: ``"estimated"`` (condition stage's zero-lag) or ``"logged"`` (analog channels).
        initial_pressure: observers' start [Pa] (scalar, pair, or None = the rig's atmosphere).
        partner: the sensors/observer partner log (default: found by name next to ``path``).
        valve_source: ``"auto"``, ``"valve_area"`` or ``"spool_position"``.
        observers: which offline observers to run.
        ukf_max_samples: longest log the UKF runs on (None: always).
        derivative_method: the condition stage's zero-lag method (``auto``, ``savgol``, ``kalman``).
        settle: seconds at the start excluded from the tracking metrics.
        write_mcap: False skips ``derived.mcap``.
        report: False skips ``report.html`` (:func:`pipeline.report.render_report`, rendered from the files
            in the temporary folder before anything is moved into ``outdir``).

    Returns:
        :class:`RunResult`.

    Raises:
        PipelineError subclasses on bad input (missing file, unreadable log, bad parameter or
        criteria file, bad option).
    """
    timings: dict[str, float] = {}
    clock = _time.perf_counter()
    src = Path(path)
    out = Path(outdir)
    crit = load_criteria(criteria)
    _check_options(derivatives, valve_source, observers, ukf_max_samples, derivative_method, settle)

    def lap(name: str) -> None:
        nonlocal clock
        now = _time.perf_counter()
        timings[name] = now - clock
        clock = now

    raw = read_input(src, config)
    lap("ingest")
    rig, rig_info = _rig_for(raw, params)
    cond = condition_log(raw, derivative_method)
    lap("condition")
    md = cond.metadata
    kind = str(md.get("kind", ""))
    settings = _settings(md)
    warnings = list(cond.warnings)

    # observe + audit
    servo = kind.endswith("_servo") or (not kind and cond.has("position") and
                                        (cond.has("valve_area") or cond.has("spool_position")))
    metrics: dict[str, Any] = {}
    derived: dict[str, np.ndarray] = {}
    if servo:
        orun = run_observers(cond, rig, derivatives=derivatives, initial_pressure=initial_pressure,
                             valve_source=valve_source, observers=tuple(observers), ukf_max_samples=ukf_max_samples)
        warnings.extend(orun.warnings)
        derived.update(orun.channels())
        lap("observe")
        audit, audit_skipped = _audit(cond, orun, orun.inputs.get("sources", {}).get("velocity"))
        metrics["observers"] = audit
        metrics["observers_skipped"] = orun.skipped
        metrics["observer_inputs"] = orun.inputs
        metrics["audit_skipped"] = audit_skipped
        lap("audit")
    else:
        metrics["observers_skipped"] = {name: f"not a servo run (kind {kind or 'unknown'!r})" for name in observers}

    # replay
    rep = replay_log(cond, rig, kind=kind or None, derivatives=derivatives, initial_pressure=initial_pressure,
                     valve_source=valve_source)
    derived.update(rep.channels)
    warnings.extend(rep.warnings)
    metrics["replay"] = rep.metrics
    metrics["replay_skipped"] = rep.skipped
    lap("replay")

    # tracking, pair, sweep, reservoir
    tracking = _tracking(cond, settings, settle)
    if tracking is not None:
        metrics["tracking"] = tracking
        pair = _pair(src, cond, tracking, settings, settle, partner, config)
        if pair is not None:
            metrics["pair"] = pair
        if settings.get("reference") == "sweep":
            start = float(cond.time[0]) + settle
            sel = cond.time >= start
            metrics["frequency_response"] = frequency_response(
                cond.time[sel], cond.channel("position_desired")[sel], cond.channel("position")[sel],
                f_min=settings.get("frequency_start"), f_max=settings.get("frequency_end"))
    peak = _peak_pressure(cond)
    if peak is not None:
        metrics["peak_pressure"] = peak
    reservoir = _reservoir(cond, settings)
    if reservoir is not None:
        metrics["reservoir"] = reservoir
    lap("tracking")

    context = {"rig_kind": rig_info["kind"], "kind": kind, "settings": settings}
    entries = evaluate(_clean(metrics), context, crit)
    status = exit_status(entries)

    summary = {
        "schema_version": SCHEMA_VERSION,
        "software_version": __version__,
        "status": status,
        "status_text": "all evaluated criteria passed" if status == 0 else "at least one criterion failed",
        "source": {"file": str(src.resolve()), "name": src.name, "sha256": md.get("sha256"),
                   "bytes": _source_bytes(src), "format": md.get("source_format")},
        "rig": rig_info,
        "experiment": {"name": md.get("experiment"), "kind": kind or None, "mode": md.get("mode"),
                       "figures": [f for f in str(md.get("figures", "")).split(",") if f],
                       "description": md.get("description"), "settings": settings},
        "completeness": cond.completeness,
        "warnings": warnings,
        "options": {"derivatives": derivatives, "initial_pressure": initial_pressure, "valve_source": valve_source,
                    "observers": list(observers), "ukf_max_samples": ukf_max_samples,
                    "derivative_method": derivative_method, "settle": settle,
                    "partner": str(partner) if partner is not None else None,
                    "params": str(params) if params is not None else None},
        "parameters": rig._asdict(),
        "conditioning": md.get("condition"),
        "metrics": metrics,
        "criteria_config": crit.to_json(),
        "criteria": entries,
        "outputs": {"summary": SUMMARY_NAME, "derived_parquet": PARQUET_NAME,
                    "derived_mcap": MCAP_NAME if write_mcap else None, "report": REPORT_NAME if report else None},
        "timings": timings,
    }

    # outputs: temp folder next to outdir, then file by file into outdir, summary last
    frame = cond.data.assign(**derived) if derived else cond.data
    frame = frame[[c for c in CHANNELS if c in frame.columns]]
    tag = {"schema_version": SCHEMA_VERSION, "software_version": __version__,
           "source_sha256": str(md.get("sha256")), "experiment": str(md.get("experiment"))}
    out.mkdir(parents=True, exist_ok=True)
    tmp = out.parent / f".{out.name}.run-{os.getpid()}-{secrets.token_hex(4)}"
    tmp.mkdir()
    paths: dict[str, Path] = {}
    try:
        from concurrent.futures import ThreadPoolExecutor

        def parquet_job() -> float:
            start = _time.perf_counter()
            write_derived_parquet(frame, tmp / PARQUET_NAME, tag)
            return _time.perf_counter() - start

        # the two files are written at the same time (pyarrow, zstd and the record kernel release the GIL)
        with ThreadPoolExecutor(max_workers=1) as pool:
            job = pool.submit(parquet_job)
            if write_mcap:
                start = _time.perf_counter()
                mcap_cols = {c: frame[c].to_numpy(dtype=float) for c in frame.columns
                             if c.split("/", 1)[0] in DERIVED_GROUPS}
                write_derived_mcap(mcap_cols, cond.time, tmp / MCAP_NAME,
                                   {**tag, "rig": rig.name, "source_file": src.name})
                timings["write_mcap"] = _time.perf_counter() - start
            timings["write_parquet"] = job.result()
        lap("write_outputs")
        summary["timings"] = dict(timings)
        from pipeline.logformat import write_json_atomic

        summary = _clean(summary)
        validate_summary(summary)
        write_json_atomic(summary, tmp / SUMMARY_NAME)
        report_seconds = None
        if report:
            from pipeline.report import render_report

            start = _time.perf_counter()
            render_report(tmp, tmp / REPORT_NAME)
            report_seconds = _time.perf_counter() - start
        names = ([PARQUET_NAME] + ([MCAP_NAME] if write_mcap else []) + ([REPORT_NAME] if report else [])
                 + [SUMMARY_NAME])
        for name in names:
            os.replace(tmp / name, out / name)
            paths[name] = out / name
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return RunResult(status, summary, paths, report_seconds)


__all__ = ["RunResult", "SCHEMA_VERSION", "run_log", "read_input", "condition_log", "validate_summary",
           "write_derived_mcap", "write_derived_parquet"]
