"""Per-topic payload decoders of the MCAP reader: JSON and protobuf, three layouts.

A decoder is fed the messages of one topic chunk by chunk (``feed``) and
returns the source channels at the end (``finish``).  The layout of a topic is
detected from its first decodable messages unless a
:class:`~pipeline.ingest.mcap_mapping.TopicSpec` says otherwise:

- **scalar**: one value per message, ``{"value": x}``, ``{"pressure": x}``,
  a bare number, or a protobuf message with one numeric field: source name =
  topic.  ``{"value": x}``-like payloads (one key, a number) take a bulk path:
  a numba scan checks the pattern and cuts out the number text, pyarrow casts
  the texts to float64 in one call (correctly rounded, like ``float()``);
- **fields**: several numeric fields per message (nested objects flattened
  with ``.``): source names ``topic/field``;
- **batched**: numeric arrays (of equal length per message): one sample per
  element, with a time array field if there is one (``t``, ``timestamps``,
  ...), else ``log_time`` + index / rate.

JSON payloads that are not the single-number pattern are decoded in bulk with
``pyarrow.json`` (NDJSON of the chunk's payloads, explicit schema from the
first messages); a batch that pyarrow rejects is decoded message by message
with ``json.loads`` so that only the bad messages are lost.  Protobuf
payloads are decoded with the class built from the schema's
``FileDescriptorSet`` (``message_factory.GetMessageClass``); messages made
only of numeric scalar / repeated numeric fields are decoded by a numba kernel
instead (~50x faster), and the first message of every chunk is also decoded by
the library and must agree bit for bit, else the topic falls back to the
library (with a warning).

JSON ``null`` (or a missing field) is an absent sample and is dropped; JSON
``NaN`` / ``Infinity`` (Python's extension, read by the per-message path) are
kept so that validation can name them.  A message that cannot be decoded is
skipped and counted; a topic whose messages are all undecodable raises
:class:`~pipeline.ingest.errors.DecodeError` naming the topic and the time.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pipeline.ingest import mcap_kernels as K
from pipeline.ingest.errors import DecodeError
from pipeline.ingest.mcap_mapping import AUTO, TIME_UNITS, TopicSpec
from pipeline.ingest.raw import SourceInfo

#: Field names taken as a time field when ``time_field="auto"`` (case-insensitive;
#: the last component of a path).  Suffix gives the unit where it has one.
TIME_FIELD_NAMES = {
    "t": None, "time": None, "times": None, "timestamp": None, "timestamps": None,
    "stamp": None, "stamps": None, "time_s": "s", "t_s": "s", "times_s": "s",
    "time_ms": "ms", "t_ms": "ms", "timestamp_ms": "ms", "timestamps_ms": "ms",
    "time_us": "us", "t_us": "us", "timestamp_us": "us", "timestamps_us": "us",
    "time_ns": "ns", "t_ns": "ns", "timestamp_ns": "ns", "timestamps_ns": "ns",
}
#: Rate fields [Hz] and period fields [s] for batches without a time field.
RATE_FIELD_NAMES = ("rate", "rate_hz", "sample_rate", "sample_rate_hz", "sampling_rate", "fs", "frequency", "frequency_hz", "hz")
PERIOD_FIELD_NAMES = ("dt", "dt_s", "period", "sample_period", "period_s")
#: String fields that give the unit of the sibling value (first message).
UNIT_FIELD_NAMES = ("unit", "units")

#: A time field that does not match log_time by more than this is warned about [ns].
TIME_MISMATCH_WARN_NS = 1_000_000_000


class Undecodable(Exception):
    """One message cannot be decoded (internal; counted, not raised to the user)."""


@dataclass
class Batch:
    """The messages of one topic from one chunk (or top-level run)."""

    buf: np.ndarray  # uint8
    log_time: np.ndarray  # int64 ns; -1 = invalid stamp
    pay_off: np.ndarray
    pay_len: np.ndarray

    @property
    def size(self) -> int:
        return int(self.log_time.size)

    def payload(self, j: int) -> bytes:
        o = int(self.pay_off[j])
        return self.buf[o : o + int(self.pay_len[j])].tobytes()


@dataclass
class SourceOut:
    """A decoded source channel: absolute times [ns on the file clock] and values."""

    name: str
    time_ns: np.ndarray
    values: np.ndarray
    unit: str | None
    info: SourceInfo


@dataclass
class _Counts:
    total: int = 0
    bad: int = 0
    first_bad_ns: int | None = None
    reason: str = ""

    def add_bad(self, n: int, first_ns: int | None, reason: str) -> None:
        if n <= 0:
            return
        if self.bad == 0:
            self.reason = reason
        self.bad += n
        if first_ns is not None and first_ns >= 0 and (self.first_bad_ns is None or first_ns < self.first_bad_ns):
            self.first_bad_ns = first_ns


def time_text(ns: int | None, origin_ns: int) -> str:
    """``t = 1.234 s`` (since the origin) and the raw log_time, for messages."""
    if ns is None:
        return "an unknown time"
    return f"t = {(ns - origin_ns) / 1e9:.6f} s (log_time {ns} ns)"


# ------------------------------------------------------------------ storage


class Blocks:
    """Append-only array storage in a few large anonymous-mmap blocks (256 Ki elements, doubling).

    Why not a list of per-chunk pieces: thousands of ~20 kB arrays live on the
    C heap, and when they are concatenated at the end the heap keeps their
    pages (glibc does not give the middle of the heap back), so the resident
    memory doubles.  Blocks mapped with ``mmap`` directly: pages not yet
    written are not resident, a freed block goes back to the OS at once, and
    a channel that fits one block needs no final copy (the result is a view).
    """

    def __init__(self, dtype: Any, first: int = 1 << 18) -> None:
        self.dtype = np.dtype(dtype)
        self.next_size = first
        self.blocks: list[np.ndarray] = []
        self.fill = 0  # used entries of the last block
        self.size = 0

    def append(self, values: np.ndarray) -> None:
        k = 0
        n = values.size
        while k < n:
            if not self.blocks or self.fill == self.blocks[-1].size:
                self.blocks.append(_mapped_array(max(self.next_size, 1), self.dtype))
                self.next_size *= 2
                self.fill = 0
            block = self.blocks[-1]
            take = min(n - k, block.size - self.fill)
            block[self.fill : self.fill + take] = values[k : k + take]
            self.fill += take
            k += take
        self.size += n

    def array(self) -> np.ndarray:
        """All values (a view of the single block, or one concatenation); empties the storage."""
        if not self.blocks:
            return np.empty(0, self.dtype)
        parts = self.blocks[:-1] + [self.blocks[-1][: self.fill]]
        self.blocks = []
        if len(parts) == 1:
            return parts[0]
        out = np.concatenate(parts)
        del parts
        return out


def _mapped_array(n: int, dtype: np.dtype) -> np.ndarray:
    """An uninitialised array on its own anonymous memory map (freed with the array)."""
    import mmap

    return np.frombuffer(mmap.mmap(-1, n * dtype.itemsize), dtype=dtype)


# ------------------------------------------------------------------ columns


@dataclass
class Column:
    """Values of one field for the messages of a batch.

    Scalar field: ``counts is None``, one value per message.  Array field:
    message ``j`` owns ``counts[j]`` consecutive entries of ``values``.
    ``valid`` is False for absent entries (JSON null, missing field).
    """

    values: np.ndarray
    valid: np.ndarray
    counts: np.ndarray | None = None


def _concat_columns(parts: list[Column]) -> Column:
    if not parts:
        return Column(np.empty(0), np.empty(0, bool), None)
    counts = None if parts[0].counts is None else np.concatenate([p.counts for p in parts])
    dtype = np.result_type(*[p.values.dtype for p in parts])
    return Column(np.concatenate([p.values.astype(dtype, copy=False) for p in parts]), np.concatenate([p.valid for p in parts]), counts)


def _take_messages(col: Column, perm: np.ndarray) -> Column:
    """Reorder a column's messages by ``perm``."""
    if col.counts is None:
        return Column(col.values[perm], col.valid[perm], None)
    starts = np.concatenate([[0], np.cumsum(col.counts)[:-1]]).astype(np.int64)
    counts = col.counts[perm]
    idx = np.repeat(starts[perm], counts) + _ramp(counts)
    return Column(col.values[idx], col.valid[idx], counts)


def _ramp(counts: np.ndarray) -> np.ndarray:
    """0, 1, .., c0-1, 0, 1, .., c1-1, ... (index within each message)."""
    total = int(counts.sum())
    if total == 0:
        return np.empty(0, np.int64)
    ends = np.cumsum(counts)
    return np.arange(total, dtype=np.int64) - np.repeat(ends - counts, counts)


# ------------------------------------------------------------------ plan


@dataclass
class Leaf:
    """A field to decode: path, whether it is an array, how it is used."""

    path: str
    is_list: bool
    role: str  # "data", "time", "rate", "period"
    source: str | None = None  # source-channel name (data leaves)
    integer: bool = False  # a time field with integer values (kept exact as int64)


@dataclass
class Plan:
    layout: str  # "scalar", "fields", "batched"
    leaves: list[Leaf]
    time_unit: str | None = None  # from the name suffix or the spec
    units: dict[str, str | None] = field(default_factory=dict)  # source -> unit

    def data(self) -> list[Leaf]:
        return [leaf for leaf in self.leaves if leaf.role == "data"]

    def role(self, role: str) -> Leaf | None:
        return next((leaf for leaf in self.leaves if leaf.role == role), None)


def _flatten_sample(obj: Any, prefix: str = "") -> dict[str, tuple[str, Any]]:
    """Leaves of a decoded JSON object: path -> (kind, sample value).

    kinds: ``num``, ``int``, ``bool``, ``list`` (numbers/null), ``str``.
    Arrays of objects contribute ``list`` leaves through the array
    (``samples.value``).
    """
    out: dict[str, tuple[str, Any]] = {}
    if not isinstance(obj, dict):
        return out
    for key, value in obj.items():
        path = f"{prefix}{key}"
        if isinstance(value, bool):
            out[path] = ("bool", value)
        elif isinstance(value, int):
            out[path] = ("int", value)
        elif isinstance(value, float):
            out[path] = ("num", value)
        elif isinstance(value, str):
            out[path] = ("str", value)
        elif isinstance(value, dict):
            out.update(_flatten_sample(value, path + "."))
        elif isinstance(value, list):
            if all(v is None or (isinstance(v, (int, float)) and not isinstance(v, bool)) for v in value):
                ints = all(isinstance(v, int) for v in value if v is not None)
                out[path] = ("list", ints)
            elif all(isinstance(v, dict) for v in value) and value:
                sub: dict[str, tuple[str, Any]] = {}
                for element in value:
                    for p, (kind, sample) in _flatten_sample(element, path + ".").items():
                        if kind in ("num", "int", "bool"):
                            sub.setdefault(p, ("list", kind == "int"))
                out.update(sub)
    return out


def _time_leaf_name(path: str) -> str | None:
    """The unit implied by a time-field name ('' when none), or None if not a time name."""
    last = path.rsplit(".", 1)[-1].lower()
    if last in TIME_FIELD_NAMES:
        return TIME_FIELD_NAMES[last] or ""
    return None


def make_plan(topic: str, leaves: dict[str, tuple[str, Any]], spec: TopicSpec | None) -> Plan:
    """Decide the layout of a topic from the leaves of its first messages.

    Raises:
        Undecodable: no numeric field at all (or none of the spec's fields).
    """
    spec = spec or TopicSpec()
    numeric = {p: k for p, (k, _) in leaves.items() if k in ("num", "int", "bool", "list")}
    is_list = {p: k == "list" for p, k in numeric.items()}
    integer = {p: (leaves[p][1] if k == "list" else k == "int") for p, k in numeric.items()}

    # time field
    time_path: str | None = None
    time_unit: str | None = None if spec.time_unit == AUTO else spec.time_unit
    if spec.time_field == AUTO:
        names = [p for p in numeric if _time_leaf_name(p) is not None and p not in (spec.source_names(topic) or {})]
        lists = [p for p in names if is_list[p]]
        time_path = (lists or names or [None])[0]
    elif spec.time_field is not None:
        if spec.time_field not in numeric:
            raise Undecodable(f"time field {spec.time_field!r} (from the mapping) is not a numeric field of the messages")
        time_path = spec.time_field
    if time_path is not None and time_unit is None:
        time_unit = _time_leaf_name(time_path) or None

    # rate / period for batches
    rate_path = period_path = None
    if spec.rate_field == AUTO:
        for p in numeric:
            last = p.rsplit(".", 1)[-1].lower()
            if not is_list[p] and last in RATE_FIELD_NAMES and rate_path is None:
                rate_path = p
            elif not is_list[p] and last in PERIOD_FIELD_NAMES and period_path is None:
                period_path = p
    elif spec.rate_field is not None:
        if spec.rate_field not in numeric:
            raise Undecodable(f"rate field {spec.rate_field!r} (from the mapping) is not a numeric field")
        rate_path = spec.rate_field

    names = spec.source_names(topic)
    if names is not None:
        missing = [p for p in names if p not in numeric]
        if missing:
            raise Undecodable(f"fields {missing} (from the mapping) are not numeric fields of the messages")
        data = list(names)
    else:
        reserved = {time_path, rate_path, period_path}
        data = [p for p in numeric if p not in reserved]
        if any(is_list[p] for p in data):  # batched: scalars beside the arrays are metadata
            data = [p for p in data if is_list[p]]
    if not data:
        raise Undecodable("no numeric field in the messages")
    batched = any(is_list[p] for p in data)
    if batched and not all(is_list[p] for p in data):
        raise Undecodable("the mapping mixes array and scalar fields")
    layout = "batched" if batched else ("scalar" if len(data) == 1 and names is None else "fields")
    out: list[Leaf] = []
    for p in data:
        source = names[p] if names is not None else (topic if len(data) == 1 else f"{topic}/{p}")
        out.append(Leaf(p, is_list[p], "data", source))
    if time_path is not None:
        out.append(Leaf(time_path, is_list[time_path], "time", integer=bool(integer[time_path])))
    if batched and rate_path is not None:
        out.append(Leaf(rate_path, False, "rate"))
    if batched and period_path is not None and rate_path is None:
        out.append(Leaf(period_path, False, "period"))
    return Plan(layout, out, time_unit)


# ------------------------------------------------------------------ units


def _schema_units(schema_json: Any, prefix: str = "") -> dict[str, str]:
    """``unit``/``units`` annotations of a JSON Schema, by field path."""
    out: dict[str, str] = {}
    if not isinstance(schema_json, dict):
        return out
    props = schema_json.get("properties")
    if not isinstance(props, dict):
        return out
    for key, sub in props.items():
        if not isinstance(sub, dict):
            continue
        path = f"{prefix}{key}"
        for name in UNIT_FIELD_NAMES:
            if isinstance(sub.get(name), str):
                out[path] = sub[name]
        items = sub.get("items")
        if isinstance(items, dict):
            for name in UNIT_FIELD_NAMES:
                if isinstance(items.get(name), str):
                    out.setdefault(path, items[name])
            out.update(_schema_units(items, path + "."))
        out.update(_schema_units(sub, path + "."))
    return out


def resolve_units(plan: Plan, spec: TopicSpec | None, channel_metadata: Mapping[str, str],
                  schema_units: Mapping[str, str], payload_units: Mapping[str, str]) -> None:
    """Fill ``plan.units``: mapping > channel metadata > schema annotation > payload string."""
    meta_units: dict[str, str] = {}
    if isinstance(channel_metadata.get("units"), str):
        try:
            parsed = json.loads(channel_metadata["units"])
            if isinstance(parsed, dict):
                meta_units = {str(k): str(v) for k, v in parsed.items()}
        except ValueError:
            pass
    for key, value in channel_metadata.items():
        if key.startswith("unit.") or key.startswith("unit:"):
            meta_units[key[5:]] = value
    data = plan.data()
    for leaf in data:
        unit = None
        if spec is not None:
            unit = spec.units.get(leaf.path) or spec.units.get(leaf.source or "")
        if unit is None:
            unit = meta_units.get(leaf.path)
        if unit is None and len(data) == 1 and isinstance(channel_metadata.get("unit"), str):
            unit = channel_metadata["unit"]
        if unit is None:
            unit = schema_units.get(leaf.path)
        if unit is None:
            unit = payload_units.get(leaf.path)
        plan.units[leaf.source or leaf.path] = unit


def _payload_units(obj: Any, plan: Plan) -> dict[str, str]:
    """Units stated in the payload: ``{"value": 1, "unit": "psi"}``, ``{"units": {"p": "bar"}}``."""
    out: dict[str, str] = {}
    if not isinstance(obj, dict):
        return out
    data = plan.data()
    for leaf in data:
        parts = leaf.path.split(".")
        parent: Any = obj
        for part in parts[:-1]:
            parent = parent.get(part) if isinstance(parent, dict) else None
        if not isinstance(parent, dict):
            continue
        units = parent.get("units")
        if isinstance(units, dict) and isinstance(units.get(parts[-1]), str):
            out[leaf.path] = units[parts[-1]]
        elif isinstance(parent.get(parts[-1] + "_unit"), str):
            out[leaf.path] = parent[parts[-1] + "_unit"]
        elif isinstance(parent.get("unit"), str) and sum(1 for other in data if other.path.rsplit(".", 1)[0] == leaf.path.rsplit(".", 1)[0]) == 1:
            out[leaf.path] = parent["unit"]
    return out


# ------------------------------------------------------------------ base decoder


class TopicDecoder:
    """Accumulates the decoded columns of one topic; builds its source channels."""

    encoding = "?"

    def __init__(self, topic: str, channel_metadata: Mapping[str, str], spec: TopicSpec | None) -> None:
        self.topic = topic
        self.channel_metadata = dict(channel_metadata)
        self.spec = spec
        self.plan: Plan | None = None
        self.counts = _Counts()
        self.warnings: list[str] = []
        self._stamps: list[np.ndarray] = []  # per batch: log_time of decoded messages
        self._columns: dict[str, list[Column]] = {}
        self.detect_error: str | None = None

    # -- subclasses implement decode(batch) -> (ok mask, {path: Column}) or fast paths
    def feed(self, batch: Batch) -> None:
        raise NotImplementedError

    def _store(self, stamps: np.ndarray, columns: dict[str, Column]) -> None:
        self._stamps.append(stamps)
        for path, col in columns.items():
            self._columns.setdefault(path, []).append(col)

    def _bad_stamps(self, batch: Batch, bad: np.ndarray, reason: str) -> None:
        n = int(np.count_nonzero(bad))
        if n:
            first = batch.log_time[bad]
            first = first[first >= 0]
            self.counts.add_bad(n, int(first.min()) if first.size else None, reason)

    def finish(self, origin_hint_ns: int) -> list[SourceOut]:
        """The source channels; raises DecodeError if every message was undecodable."""
        self._check_counts(origin_hint_ns)
        if self.plan is None:
            return []
        return assemble(self, origin_hint_ns)

    def _check_counts(self, origin_hint_ns: int) -> None:
        c = self.counts
        if c.total and c.bad == c.total:
            why = c.reason or self.detect_error or "undecodable"
            raise DecodeError(None, f"topic {self.topic!r}: none of its {c.total} messages can be decoded "
                              f"({why}); first at {time_text(c.first_bad_ns, origin_hint_ns)}")
        if c.bad:
            self.warnings.append(
                f"topic {self.topic!r}: {c.bad} of {c.total} messages could not be decoded and were skipped "
                f"({c.reason}); first at {time_text(c.first_bad_ns, origin_hint_ns)}")


def assemble(dec: TopicDecoder, origin_hint_ns: int) -> list[SourceOut]:
    """Turn the accumulated columns into source channels (times in ns)."""
    plan = dec.plan
    assert plan is not None
    stamps = np.concatenate(dec._stamps) if dec._stamps else np.empty(0, np.int64)
    cols = {path: _concat_columns(parts) for path, parts in dec._columns.items()}
    dec._stamps, dec._columns = [], {}
    if stamps.size > 1 and np.any(np.diff(stamps) < 0):  # MCAP order is log_time order
        perm = np.argsort(stamps, kind="stable")
        stamps = stamps[perm]
        cols = {p: _take_messages(c, perm) for p, c in cols.items()}
    time_leaf = plan.role("time")
    spec = dec.spec or TopicSpec()
    out: list[SourceOut] = []
    info = lambda leaf: SourceInfo(dec.topic, None if plan.layout == "scalar" and leaf.path == "" else leaf.path, dec.encoding, plan.layout)  # noqa: E731

    if plan.layout != "batched":
        if time_leaf is not None and time_leaf.is_list:
            raise DecodeError(None, f"topic {dec.topic!r}: time field {time_leaf.path!r} is an array but the values are scalars")
        if time_leaf is not None:
            tcol = cols[time_leaf.path]
            ns, tvalid = _payload_times(dec, tcol, stamps, time_leaf, plan.time_unit, spec.time_base, origin_hint_ns)
        else:
            ns, tvalid = stamps, stamps >= 0
        for leaf in plan.data():
            col = cols[leaf.path]
            keep = col.valid & tvalid
            out.append(SourceOut(leaf.source or dec.topic, ns[keep], col.values[keep].astype(np.float64, copy=False),
                                 plan.units.get(leaf.source or leaf.path), info(leaf)))
        return out

    # batched
    per_message_ns: np.ndarray | None = None
    sample_ns: np.ndarray | None = None
    sample_valid: np.ndarray | None = None
    tcounts: np.ndarray | None = None
    if time_leaf is not None and time_leaf.is_list:
        tcol = cols[time_leaf.path]
        sample_ns, sample_valid = _payload_times(dec, tcol, stamps, time_leaf, plan.time_unit, spec.time_base, origin_hint_ns)
        tcounts = tcol.counts
    elif time_leaf is not None:  # one stamp per batch in the payload
        per_message_ns, pvalid = _payload_times(dec, cols[time_leaf.path], stamps, time_leaf, plan.time_unit, spec.time_base, origin_hint_ns)
        per_message_ns = np.where(pvalid, per_message_ns, -1)
    else:
        per_message_ns = stamps
    for leaf in plan.data():
        col = cols[leaf.path]
        counts = col.counts
        assert counts is not None
        if tcounts is not None:
            mismatch = counts != tcounts
            if mismatch.any():
                dec.warnings.append(
                    f"topic {dec.topic!r}: field {leaf.path!r} has another length than time field "
                    f"{time_leaf.path!r} in {int(mismatch.sum())} messages; those are skipped for this field")
                keep_msgs = np.repeat(~mismatch, counts)
                values, valid = col.values[keep_msgs], col.valid[keep_msgs]
                tkeep = np.repeat(~mismatch, tcounts)
                ns, tvalid = sample_ns[tkeep], sample_valid[tkeep]
            else:
                values, valid, ns, tvalid = col.values, col.valid, sample_ns, sample_valid
            keep = valid & tvalid
        else:
            dt = _batch_periods(dec, cols, stamps, counts, plan)
            base = np.repeat(per_message_ns, counts)
            index = _ramp(counts).astype(np.float64)
            if spec.stamp == "last":
                index -= np.repeat(counts - 1, counts)
            ns = base + np.rint(index * np.repeat(dt, counts)).astype(np.int64)
            keep = col.valid & (base >= 0) & np.repeat(np.isfinite(dt), counts)
            values = col.values
        out.append(SourceOut(leaf.source or dec.topic, ns[keep], values[keep].astype(np.float64, copy=False),
                             plan.units.get(leaf.source or leaf.path), info(leaf)))
    return out


def _batch_periods(dec: TopicDecoder, cols: dict[str, Column], stamps: np.ndarray, counts: np.ndarray, plan: Plan) -> np.ndarray:
    """Sample period [ns] per message for batches without a time field."""
    spec = dec.spec or TopicSpec()
    rate, period = plan.role("rate"), plan.role("period")
    if spec.rate_hz is not None:
        return np.full(stamps.size, 1e9 / spec.rate_hz)
    if rate is not None:
        col = cols[rate.path]
        with np.errstate(divide="ignore", invalid="ignore"):
            dt = np.where(col.valid & (col.values > 0), 1e9 / col.values, np.nan)
        return dt
    if period is not None:
        col = cols[period.path]
        return np.where(col.valid & (col.values > 0), col.values * 1e9, np.nan)
    # inferred: spacing of the batches / samples per batch
    good = (stamps >= 0) & (counts > 0)
    s, c = stamps[good], counts[good]
    if s.size >= 2:
        dt = float(np.median(np.diff(s) / c[:-1]))
    else:
        dt = math.nan
    if not (dt > 0):
        dec.warnings.append(f"topic {dec.topic!r}: batched samples without a time field, a rate field or enough "
                            "batches to infer the sample period; only the first sample of each batch is placed")
        dt = 0.0
    else:
        dec.warnings.append(f"topic {dec.topic!r}: batched samples without a time or rate field; sample period "
                            f"{dt / 1e9:.6g} s inferred from the batch spacing (set rate_hz in the mapping to fix it)")
    return np.full(stamps.size, dt)


def _payload_times(dec: TopicDecoder, tcol: Column, stamps: np.ndarray, leaf: Leaf, unit: str | None,
                   base: str, origin_hint_ns: int) -> tuple[np.ndarray, np.ndarray]:
    """Sample times [ns, file clock] from a time field, choosing unit and base when auto."""
    counts = tcol.counts if tcol.counts is not None else np.ones(stamps.size, np.int64)
    msg_of_sample = np.repeat(np.arange(stamps.size), counts)
    units = [unit] if unit else ["s", "ms", "us", "ns"]
    if base != AUTO:
        bases = [base]
    elif tcol.counts is None:  # one time per message: offsets from log_time make no sense
        bases = ["absolute", "start"]
    else:
        bases = ["absolute", "message", "start"]
    values, valid = tcol.values, tcol.valid.copy()
    finite = np.isfinite(values.astype(np.float64))
    valid &= finite
    if len(units) * len(bases) == 1:
        choice = (units[0], bases[0])
    else:
        choice, score = _choose_time_base(values, valid, counts, msg_of_sample, stamps, units, bases)
        if score is not None and score > TIME_MISMATCH_WARN_NS:
            dec.warnings.append(
                f"topic {dec.topic!r}: time field {leaf.path!r} does not match log_time (best reading: "
                f"{choice[0]}, base {choice[1]}, median mismatch {score / 1e9:.3g} s); set time_unit/time_base in the mapping")
    ns = _times_ns(values, valid, counts, msg_of_sample, stamps, *choice)
    return ns, valid & (ns != np.iinfo(np.int64).min)


_NS_MIN = np.iinfo(np.int64).min


def _times_ns(values: np.ndarray, valid: np.ndarray, counts: np.ndarray, msg_of_sample: np.ndarray,
              stamps: np.ndarray, unit: str, base: str) -> np.ndarray:
    scale = TIME_UNITS[unit]
    if values.dtype.kind in "iu":
        with np.errstate(over="ignore"):
            ns = values.astype(np.int64) * np.int64(scale)
        bad = np.abs(values.astype(np.float64)) * scale > 9.2e18
    else:
        f = values * float(scale)
        bad = ~np.isfinite(f) | (np.abs(f) > 9.2e18)
        ns = np.rint(np.where(bad, 0.0, f)).astype(np.int64)
    if base == "message":
        ns = ns + stamps[msg_of_sample]
    elif base == "start":
        first = np.flatnonzero(valid & ~bad)
        if first.size:
            j = first[0]
            ns = ns + (stamps[msg_of_sample[j]] - ns[j])
    ns = np.where(bad | ~valid, _NS_MIN, ns)
    return ns


def _choose_time_base(values, valid, counts, msg_of_sample, stamps, units, bases):
    """(unit, base) of a time field, judged against log_time.

    Two scores per reading (unit x base):

    - bracket: median distance of each message's log_time from the span
      [first, last] of its sample times (on up to 512 messages spread over
      the file); a reading within 1 s is on the log_time clock;
    - continuity (batches only): median |gap between consecutive batches -
      sample period inside a batch| / sample period over the first 256
      messages: batches of a continuous recording follow each other without
      holes or overlaps.

    Rules: among the readings within 1 s, batches take the best continuity
    (offsets from log_time and seconds-since-start differ exactly there, and
    a wrong unit collapses or stretches the period), then an ``absolute``
    reading, then the tightest bracket (a lost batch makes every reading's
    continuity equally bad: the bracket then tells); one-time-per-message
    fields take ``absolute`` first (a constant publish delay is a real
    latency, not an offset to fit away), else ``start``.  Ties go to the
    earlier reading (``absolute``, ``message``, ``start``; ``s``, ``ms``,
    ``us``, ``ns`` or the unit the name gives).  If no reading is within 1 s,
    the best bracket score wins (and the caller warns).
    """
    m = stamps.size
    if m == 0 or not valid.any():
        return (units[0], bases[0]), None
    spread = np.unique(np.linspace(0, m - 1, min(m, 512)).astype(np.int64))
    first = np.arange(min(m, 256))
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
    batched = bool(np.median(counts) > 1)

    def span(ns, j):
        seg = ns[starts[j] : starts[j] + counts[j]]
        seg = seg[seg != _NS_MIN]
        return (int(seg.min()), int(seg.max()), seg.size) if seg.size else None

    readings: dict[tuple[str, str], tuple[float, float]] = {}
    for unit in units:
        for base in bases:
            ns = _times_ns(values, valid, counts, msg_of_sample, stamps, unit, base)
            d = []
            for j in spread:
                sp = span(ns, j)
                if sp is not None and stamps[j] >= 0:
                    d.append(max(0, sp[0] - int(stamps[j]), int(stamps[j]) - sp[1]))
            if not d:
                continue
            continuity = 0.0
            if batched:
                errors = []
                previous = None
                for j in first:
                    sp = span(ns, j)
                    if sp is None or sp[2] < 2:
                        previous = None
                        continue
                    period = (sp[1] - sp[0]) / (sp[2] - 1)
                    if period <= 0:  # samples collapse: the unit is too coarse
                        errors.append(float("inf"))
                    elif previous is not None:
                        errors.append(abs((sp[0] - previous) - period) / period)  # in sample periods
                    previous = sp[1]
                continuity = float(np.median(errors)) if errors else 0.0
            readings[(unit, base)] = (float(np.median(d)), continuity)
    if not readings:
        return (units[0], bases[0]), None
    close = [key for key, (bracket, _) in readings.items() if bracket <= TIME_MISMATCH_WARN_NS]
    if close:
        if batched:  # continuity first; then an absolute reading, else the tightest bracket
            best = min(close, key=lambda key: (round(readings[key][1], 3),
                                               0.0 if key[1] == "absolute" else readings[key][0]))
        else:
            best = next((key for key in close if key[1] == "absolute"), close[0])
    else:
        best = min(readings, key=lambda key: readings[key][0])
    return best, readings[best][0]


# ------------------------------------------------------------------ JSON


class JsonDecoder(TopicDecoder):
    """JSON payloads (``message_encoding == "json"``), any of the three layouts."""

    encoding = "json"

    def __init__(self, topic: str, channel_metadata: Mapping[str, str], spec: TopicSpec | None,
                 schema_data: bytes | None) -> None:
        super().__init__(topic, channel_metadata, spec)
        self.schema_units: dict[str, str] = {}
        if schema_data:
            try:
                self.schema_units = _schema_units(json.loads(schema_data))
            except (ValueError, UnicodeDecodeError, RecursionError):
                self.warnings.append(f"topic {topic!r}: its JSON schema is not valid JSON; ignored")
        self._fast_key: int | None = None  # FNV hash of the single key, 0 for bare numbers
        self._fast_kind = 0
        self._fast_t: list[np.ndarray] = []  # pieces, often shared between topics
        self._fast_v = Blocks(np.float64)
        self._arrow_schema = None
        self._use_arrow = True

    # -- detection
    def _detect(self, batch: Batch, first_rows: np.ndarray) -> bool:
        samples = []
        for j in first_rows[:16]:
            try:
                samples.append(json.loads(batch.payload(int(j))))
            except (ValueError, UnicodeDecodeError, RecursionError):
                continue
        samples = [s for s in samples if isinstance(s, (dict, int, float)) and not isinstance(s, bool)]
        if not samples:
            return False
        first = samples[0]
        if isinstance(first, (int, float)):  # bare numbers
            self.plan = Plan("scalar", [Leaf("", False, "data", self.topic)])
            self._fast_kind, self._fast_key = K.SCALAR_BARE, 0
        else:
            leaves: dict[str, tuple[str, Any]] = {}
            for s in samples:
                if isinstance(s, dict):
                    for p, v in _flatten_sample(s).items():
                        leaves.setdefault(p, v)
            try:
                self.plan = make_plan(self.topic, leaves, self.spec)
            except Undecodable as exc:
                self.detect_error = str(exc)
                return False
            data = self.plan.data()
            if (self.plan.layout == "scalar" and len(first) == 1 and "." not in data[0].path
                    and not data[0].is_list and self.plan.role("time") is None):
                key = next(iter(first))
                self._fast_kind = K.SCALAR_KEYED
                self._fast_key = int(K.fnv1a(np.frombuffer(json.dumps(key)[1:-1].encode(), np.uint8)))
        resolve_units(self.plan, self.spec, self.channel_metadata, self.schema_units,
                      _payload_units(first, self.plan) if isinstance(first, dict) else {})
        if self._fast_key is None:
            self._arrow_schema = _arrow_schema(self.plan, samples)
        return True

    def feed(self, batch: Batch) -> None:
        m = batch.size
        if m == 0:
            return
        self.counts.total += m
        if self.plan is None and not self._detect(batch, np.arange(m)):
            self._bad_stamps(batch, np.ones(m, bool), self.detect_error or "not a JSON object with numeric fields")
            return
        if self._fast_key is not None:
            self._feed_fast(batch)
        else:
            self._feed_general(batch)

    # -- scalar fast path
    def _feed_fast(self, batch: Batch) -> None:
        matched, data, offsets = K.extract_scalar_json(batch.buf, batch.pay_off, batch.pay_len,
                                                       self._fast_kind, self._fast_key)
        stamp_ok = batch.log_time >= 0
        if matched.all() and stamp_ok.all():
            self._fast_t.append(batch.log_time)  # may be shared with other topics: never modified
            self._fast_v.append(_cast_numbers(data, offsets))
            return
        values = np.full(batch.size, np.nan)
        if matched.any():
            values[matched] = _cast_numbers(data, offsets)
        keep = matched & stamp_ok
        bad = ~stamp_ok
        slow = np.flatnonzero(~matched & stamp_ok)
        if slow.size:
            key = None if self._fast_kind == K.SCALAR_BARE else self.plan.data()[0].path
            for j in slow.tolist():
                try:
                    obj = json.loads(batch.payload(j))
                    value = obj if key is None else (obj[key] if isinstance(obj, dict) else _raise())
                    if value is None:
                        continue  # null: absent sample
                    values[j] = _number(value)
                    keep[j] = True
                except (ValueError, UnicodeDecodeError, RecursionError, KeyError, TypeError, Undecodable):
                    bad[j] = True
        self._bad_stamps(batch, bad, "payload is not the topic's single-number JSON layout")
        self._fast_t.append(batch.log_time[keep])
        self._fast_v.append(values[keep])

    def finish(self, origin_hint_ns: int) -> list[SourceOut]:
        if self._fast_key is None:
            return super().finish(origin_hint_ns)
        self._check_counts(origin_hint_ns)
        ns = np.concatenate(self._fast_t) if self._fast_t else np.empty(0, np.int64)
        self._fast_t = []
        values = self._fast_v.array()
        if ns.size > 1 and np.any(np.diff(ns) < 0):
            perm = np.argsort(ns, kind="stable")
            ns, values = ns[perm], values[perm]
        leaf = self.plan.data()[0]
        return [SourceOut(self.topic, ns, values, self.plan.units.get(leaf.source or leaf.path),
                          SourceInfo(self.topic, leaf.path or None, "json", "scalar"))]

    # -- general path
    def _feed_general(self, batch: Batch) -> None:
        assert self.plan is not None
        m = batch.size
        stamp_ok = batch.log_time >= 0
        nonempty = stamp_ok & (batch.pay_len > 0)
        rows = np.flatnonzero(nonempty)
        columns = None
        if self._use_arrow and rows.size:
            columns = self._arrow_columns(batch, rows)
        if columns is None:
            columns, ok_rows = self._python_columns(batch, rows)
        else:
            ok_rows = rows
        bad = np.ones(m, bool)
        bad[ok_rows] = False
        self._bad_stamps(batch, bad, "payload is not JSON of the topic's layout")
        self._store(batch.log_time[ok_rows], columns)

    def _arrow_columns(self, batch: Batch, rows: np.ndarray) -> dict[str, Column] | None:
        import pyarrow as pa
        import pyarrow.json as pj

        lengths = batch.pay_len[rows]
        text = K.compact_lines(batch.buf, batch.pay_off[rows], lengths)
        # blocks of ~256 kB are parsed in parallel; a block must hold the longest line
        block = int(max(1 << 18, 2 * (int(lengths.max()) + 1)))
        try:
            table = pj.read_json(
                pa.BufferReader(pa.py_buffer(text)),
                read_options=pj.ReadOptions(use_threads=True, block_size=block),
                parse_options=pj.ParseOptions(explicit_schema=self._arrow_schema, unexpected_field_behavior="ignore"),
            )
        except (pa.ArrowException, OverflowError, ValueError):  # the per-message path finds the bad ones
            return None
        if table.num_rows != rows.size:
            return None
        out: dict[str, Column] = {}
        for leaf in self.plan.leaves:
            col = _arrow_leaf(table, leaf)
            if col is None:
                return None
            out[leaf.path] = col
        return out

    def _python_columns(self, batch: Batch, rows: np.ndarray) -> tuple[dict[str, Column], np.ndarray]:
        """Message-by-message decoding (irregular payloads); returns decodable rows."""
        assert self.plan is not None
        ok: list[int] = []
        vals: dict[str, list[Any]] = {leaf.path: [] for leaf in self.plan.leaves}
        for j in rows.tolist():
            try:
                obj = json.loads(batch.payload(j))
                if not isinstance(obj, dict):
                    raise Undecodable
                got = {leaf.path: _extract(obj, leaf) for leaf in self.plan.leaves}
            except (ValueError, UnicodeDecodeError, RecursionError, TypeError, Undecodable):
                continue
            if all(v is None or v == [] for v in got.values()):
                continue  # none of the fields: not a message of this layout
            ok.append(j)
            for path, v in got.items():
                vals[path].append(v)
        out = {leaf.path: _py_column(vals[leaf.path], leaf) for leaf in self.plan.leaves}
        return out, np.asarray(ok, dtype=np.int64)


def _raise() -> Any:
    raise Undecodable


def _number(value: Any) -> float:
    if isinstance(value, bool):
        return 1.0 if value else 0.0
    if isinstance(value, (int, float)):
        return float(value)
    raise Undecodable


def _extract(obj: Any, leaf: Leaf) -> Any:
    """Value of ``leaf`` in a decoded JSON object: number, list of numbers, or None."""
    cur: Any = obj
    parts = leaf.path.split(".") if leaf.path else []
    for k, part in enumerate(parts):
        if isinstance(cur, list):  # array of objects: collect through it
            rest = Leaf(".".join(parts[k:]), False, leaf.role)
            return [_extract(element, rest) for element in cur]
        if not isinstance(cur, dict) or part not in cur:
            return None
        cur = cur[part]
    if leaf.is_list:
        if cur is None:
            return None
        if not isinstance(cur, list):
            raise Undecodable
        return [None if v is None else _number(v) for v in cur]
    if cur is None:
        return None
    if leaf.integer and isinstance(cur, int) and not isinstance(cur, bool):
        return cur
    return _number(cur)


def _py_column(values: list[Any], leaf: Leaf) -> Column:
    dtype = np.int64 if leaf.integer else np.float64
    if not leaf.is_list:
        valid = np.array([v is not None for v in values], dtype=bool)
        arr = np.array([0 if v is None else v for v in values], dtype=np.float64 if not leaf.integer else object)
        if leaf.integer:
            try:
                arr = arr.astype(np.int64)
            except (OverflowError, TypeError):
                arr = arr.astype(np.float64)
        return Column(arr.astype(dtype if arr.dtype != np.float64 else np.float64, copy=False), valid, None)
    counts = np.array([0 if v is None else len(v) for v in values], dtype=np.int64)
    flat = [x for v in values if v is not None for x in v]
    valid = np.array([x is not None for x in flat], dtype=bool)
    try:
        arr = np.array([0 if x is None else x for x in flat], dtype=dtype)
    except (OverflowError, TypeError):
        arr = np.array([0.0 if x is None else float(x) for x in flat], dtype=np.float64)
    return Column(arr, valid, counts)


def _cast_numbers(data: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """float64 of JSON number texts (already grammar-checked) in one pyarrow call."""
    n = offsets.size - 1
    if n <= 16:  # a pyarrow call costs ~15 us: float() is quicker for a handful
        text = data.tobytes()
        bounds = offsets.tolist()
        return np.array([float(text[bounds[k] : bounds[k + 1]]) for k in range(n)], dtype=np.float64)
    import pyarrow as pa
    import pyarrow.compute as pc

    arr = pa.StringArray.from_buffers(offsets.size - 1, pa.py_buffer(offsets), pa.py_buffer(data))
    return pc.cast(arr, pa.float64()).to_numpy(zero_copy_only=False)


def _arrow_schema(plan: Plan, samples: list[Any]):
    """Explicit pyarrow schema for the plan's leaves (float64; int64 for integer time fields)."""
    import pyarrow as pa

    tree: dict[str, Any] = {}
    for leaf in plan.leaves:
        node = tree
        parts = leaf.path.split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = leaf

    def is_array_of_objects(path: list[str]) -> bool:
        for s in samples:
            cur: Any = s
            for part in path:
                cur = cur.get(part) if isinstance(cur, dict) else None
            if isinstance(cur, list):
                return True
            if isinstance(cur, dict):
                return False
        return False

    def build(node: dict[str, Any], path: list[str], inside_list: bool):
        fields_ = []
        for name, sub in node.items():
            if isinstance(sub, Leaf):
                scalar = pa.int64() if sub.integer else pa.float64()
                typ = pa.list_(scalar) if (sub.is_list and not inside_list) else scalar
            else:
                listed = is_array_of_objects(path + [name])
                inner = pa.struct(build(sub, path + [name], inside_list or listed))
                typ = pa.list_(inner) if listed else inner
            fields_.append(pa.field(name, typ))
        return fields_

    return pa.schema(build(tree, [], False))


def _arrow_leaf(table, leaf: Leaf) -> Column | None:
    """Column of ``leaf`` from a pyarrow table (struct / list<struct> navigation)."""
    import pyarrow as pa
    import pyarrow.compute as pc

    parts = leaf.path.split(".")
    arr = table.column(parts[0]).combine_chunks()
    counts = None
    for part in parts[1:]:
        if pa.types.is_list(arr.type):
            counts = pc.fill_null(pc.list_value_length(arr), 0).to_numpy().astype(np.int64)
            arr = pc.list_flatten(arr)
        arr = pc.struct_field(arr, part) if hasattr(pc, "struct_field") else arr.field(part)
    if pa.types.is_list(arr.type):
        counts = pc.fill_null(pc.list_value_length(arr), 0).to_numpy().astype(np.int64)
        arr = pc.list_flatten(arr)
    if leaf.is_list != (counts is not None):
        return None
    valid = pc.is_valid(arr).to_numpy(zero_copy_only=False)
    dtype = np.int64 if leaf.integer else np.float64
    values = pc.fill_null(arr, 0).to_numpy(zero_copy_only=False).astype(dtype, copy=False)
    return Column(values, valid, counts)


# ------------------------------------------------------------------ protobuf

def _pb_kind(fd) -> int | None:
    """numba kernel kind of a numeric protobuf field, None otherwise."""
    T = fd.__class__
    table = {
        T.TYPE_DOUBLE: K.PB_DOUBLE, T.TYPE_FLOAT: K.PB_FLOAT,
        T.TYPE_INT64: K.PB_INT64, T.TYPE_UINT64: K.PB_INT64, T.TYPE_INT32: K.PB_INT32, T.TYPE_ENUM: K.PB_INT32,
        T.TYPE_UINT32: K.PB_UINT32, T.TYPE_SINT32: K.PB_SINT, T.TYPE_SINT64: K.PB_SINT, T.TYPE_BOOL: K.PB_BOOL,
        T.TYPE_FIXED32: K.PB_FIXED32, T.TYPE_SFIXED32: K.PB_SFIXED32,
        T.TYPE_FIXED64: K.PB_FIXED64, T.TYPE_SFIXED64: K.PB_FIXED64,
    }
    return table.get(fd.type)


def _pb_is_repeated(fd) -> bool:
    rep = getattr(fd, "is_repeated", None)
    if rep is not None:
        return bool(rep)
    return fd.label == fd.LABEL_REPEATED


def _pb_leaves(desc, prefix: str = "", depth: int = 0, through_list: bool = False) -> dict[str, tuple[str, Any]]:
    """Numeric leaves of a protobuf message type, like _flatten_sample for JSON."""
    out: dict[str, tuple[str, Any]] = {}
    if depth > 8:
        return out
    for fd in desc.fields:
        path = prefix + fd.name
        kind = _pb_kind(fd)
        rep = _pb_is_repeated(fd)
        if kind is not None:
            integer = kind not in (K.PB_DOUBLE, K.PB_FLOAT, K.PB_BOOL)
            if rep or through_list:
                out[path] = ("list", integer)
            else:
                out[path] = ("int" if integer else ("bool" if kind == K.PB_BOOL else "num"), 0)
        elif fd.message_type is not None and not (fd.message_type.GetOptions().map_entry if fd.message_type.has_options else False):
            if fd.message_type.full_name in ("google.protobuf.Timestamp", "google.protobuf.Duration"):
                out[path] = ("list" if (rep or through_list) else "int", True)
            else:
                out.update(_pb_leaves(fd.message_type, path + ".", depth + 1, through_list or rep))
    return out


class ProtobufDecoder(TopicDecoder):
    """Protobuf payloads: class from the schema's FileDescriptorSet."""

    encoding = "protobuf"

    def __init__(self, topic: str, channel_metadata: Mapping[str, str], spec: TopicSpec | None,
                 message_class: Any, library_only: bool = False) -> None:
        super().__init__(topic, channel_metadata, spec)
        self.cls = message_class
        self.desc = message_class.DESCRIPTOR
        self.library_only = library_only
        self._flat = None

    def _detect(self, batch: Batch) -> bool:
        """Plan from the descriptor, restricted to what the first messages use.

        A protobuf descriptor declares every field; a writer fills some (an
        empty repeated field or a zero time/rate scalar is the proto3 way of
        leaving it out), so only fields seen in use become leaves.
        """
        samples = []
        for j in range(min(batch.size, 16)):
            try:
                samples.append(self.cls.FromString(batch.payload(j)))
            except Exception:  # noqa: BLE001 - the protobuf DecodeError has no common base we can name
                continue
        if not samples:
            return False
        declared = _pb_leaves(self.desc)
        leaves: dict[str, tuple[str, Any]] = {}
        for path, (kind, extra) in declared.items():
            got = [_pb_extract(m, path.split("."), kind == "list") for m in samples]
            if kind == "list" and not any(len(v) for v in got):
                continue
            last = path.rsplit(".", 1)[-1].lower()
            named = _time_leaf_name(path) is not None or last in RATE_FIELD_NAMES or last in PERIOD_FIELD_NAMES
            if kind != "list" and named and not any(v for v in got):
                continue
            leaves[path] = (kind, extra)
        try:
            self.plan = make_plan(self.topic, leaves, self.spec)
        except Undecodable as exc:
            self.detect_error = str(exc)
            return False
        resolve_units(self.plan, self.spec, self.channel_metadata, {}, {})
        if not self.library_only:
            self._flat = self._flat_fields()
        return True

    def _flat_fields(self):
        """Arrays for decode_flat_protobuf if every leaf is a top-level numeric field without a custom default."""
        numbers, kinds, repeated = [], [], []
        for leaf in self.plan.leaves:
            if "." in leaf.path:
                return None
            fd = self.desc.fields_by_name.get(leaf.path)
            kind = None if fd is None else _pb_kind(fd)
            if kind is None or (getattr(fd, "has_default_value", False) and fd.default_value not in (0, 0.0, False)):
                return None
            numbers.append(fd.number)
            kinds.append(kind)
            repeated.append(1 if _pb_is_repeated(fd) else 0)
        if self.desc.oneofs and any(len(o.fields) > 1 for o in self.desc.oneofs):
            return None
        return np.array(numbers, np.int64), np.array(kinds, np.int64), np.array(repeated, np.int64)

    def feed(self, batch: Batch) -> None:
        m = batch.size
        if m == 0:
            return
        self.counts.total += m
        if self.plan is None and not self._detect(batch):
            self._bad_stamps(batch, np.ones(m, bool), self.detect_error or "not a message of the schema")
            return
        stamp_ok = batch.log_time >= 0
        if self._flat is not None:
            cols, ok = self._feed_flat(batch)
            if cols is None:
                self.warnings.append(f"topic {self.topic!r}: the fast protobuf decoder disagrees with the "
                                     "protobuf library on a message; using the library for this topic")
                self._flat = None
        if self._flat is None:
            cols, ok = self._feed_library(batch)
        ok &= stamp_ok
        self._bad_stamps(batch, ~ok, "not a valid protobuf message of the topic's schema")
        rows = np.flatnonzero(ok)
        if rows.size < m:
            cols = {p: _take_messages(c, rows) for p, c in cols.items()}
        self._store(batch.log_time[rows], cols)

    def _feed_flat(self, batch: Batch):
        numbers, kinds, repeated = self._flat
        scalars, iscalars, counts, flat, iflat, starts, ok = K.decode_flat_protobuf(
            batch.buf, batch.pay_off, batch.pay_len, numbers, kinds, repeated)
        cols: dict[str, Column] = {}
        for f, leaf in enumerate(self.plan.leaves):
            exact = leaf.integer and leaf.role == "time"  # ns timestamps need all 64 bits
            if repeated[f]:
                c = counts[:, f].copy()
                idx = np.repeat(starts[:, f], c) + _ramp(c)
                values = (iflat if exact else flat)[idx]
                cols[leaf.path] = Column(values, np.ones(values.size, bool), c)
            else:
                values = (iscalars if exact else scalars)[:, f].copy()
                cols[leaf.path] = Column(values, np.ones(batch.size, bool), None)
        # verify against the library on the first decodable message of the chunk
        first = np.flatnonzero(ok)
        if first.size:
            j = int(first[0])
            try:
                ref = self._library_row(self.cls.FromString(batch.payload(j)))
            except Exception:  # the library rejects what the kernel accepted: trust the library
                return None, ok
            for leaf in self.plan.leaves:
                col = cols[leaf.path]
                if col.counts is None:
                    mine = [col.values[j]]
                else:
                    s = int(np.sum(col.counts[:j]))
                    mine = col.values[s : s + int(col.counts[j])].tolist()
                theirs = ref[leaf.path] if isinstance(ref[leaf.path], list) else [ref[leaf.path]]
                if not _same_numbers(mine, theirs):
                    return None, ok
        return cols, ok

    def _library_row(self, msg) -> dict[str, Any]:
        out = {}
        for leaf in self.plan.leaves:
            out[leaf.path] = _pb_extract(msg, leaf.path.split("."), leaf.is_list)
        return out

    def _feed_library(self, batch: Batch):
        import operator

        from google.protobuf.message import DecodeError as PbDecodeError

        m = batch.size
        ok = np.zeros(m, bool)
        leaves = self.plan.leaves
        top = [leaf for leaf in leaves if "." not in leaf.path and not leaf.is_list
               and self.desc.fields_by_name[leaf.path].message_type is None]
        rest = [leaf for leaf in leaves if leaf not in top]
        get_top = operator.attrgetter(*[leaf.path for leaf in top]) if top else None
        top_rows: list[Any] = []
        rest_vals: dict[str, list[Any]] = {leaf.path: [] for leaf in rest}
        parse = self.cls.FromString
        buf, offs, lens = batch.buf, batch.pay_off.tolist(), batch.pay_len.tolist()
        for j in range(m):
            try:
                msg = parse(buf[offs[j] : offs[j] + lens[j]].tobytes())
                row = get_top(msg) if get_top is not None else ()
                extra = [_pb_extract(msg, leaf.path.split("."), leaf.is_list) for leaf in rest]
            except (PbDecodeError, ValueError, TypeError, RuntimeError, RecursionError):
                continue
            ok[j] = True
            top_rows.append(row)
            for leaf, v in zip(rest, extra):
                rest_vals[leaf.path].append(v)
        cols: dict[str, Column] = {}
        n_ok = int(ok.sum())
        if top:
            arr = np.array(top_rows, dtype=object if any(leaf.integer for leaf in top) else np.float64).reshape(n_ok, len(top))
            for k, leaf in enumerate(top):
                dtype = np.int64 if (leaf.integer and leaf.role == "time") else np.float64
                cols[leaf.path] = Column(arr[:, k].astype(dtype), np.ones(n_ok, bool), None)
        for leaf in rest:
            cols[leaf.path] = _py_column(rest_vals[leaf.path], leaf)
        # columns hold the decodable messages only; spread back to the batch's rows
        rows = np.flatnonzero(ok)
        full = {}
        for path, col in cols.items():
            full[path] = _spread(col, rows, m)
        return full, ok


def _spread(col: Column, rows: np.ndarray, m: int) -> Column:
    """A column of ``rows.size`` messages as one of ``m`` messages (others empty / invalid)."""
    if rows.size == m:
        return col
    if col.counts is None:
        values = np.zeros(m, col.values.dtype)
        valid = np.zeros(m, bool)
        values[rows] = col.values
        valid[rows] = col.valid
        return Column(values, valid, None)
    counts = np.zeros(m, np.int64)
    counts[rows] = col.counts
    return Column(col.values, col.valid, counts)


def _same_numbers(a: list[Any], b: list[Any]) -> bool:
    if len(a) != len(b):
        return False
    for x, y in zip(a, b):
        x, y = float(x), float(y)
        if not (x == y or (math.isnan(x) and math.isnan(y))):
            return False
    return True


def _pb_extract(msg, parts: list[str], is_list: bool) -> Any:
    """Value of a field path of a decoded protobuf message (library path)."""
    cur: Any = msg
    for k, part in enumerate(parts):
        if isinstance(cur, (list, tuple)) or (hasattr(cur, "__len__") and hasattr(cur, "add")):
            flat: list[Any] = []
            for element in cur:
                v = _pb_extract(element, parts[k:], False)
                flat.extend(v if isinstance(v, list) else [v])
            return flat
        cur = getattr(cur, part)
    desc = getattr(cur, "DESCRIPTOR", None)
    if desc is not None and desc.full_name in ("google.protobuf.Timestamp", "google.protobuf.Duration"):
        return int(cur.seconds) * 1_000_000_000 + int(cur.nanos)
    if is_list:
        out = []
        for v in cur:
            d = getattr(v, "DESCRIPTOR", None)
            out.append(int(v.seconds) * 1_000_000_000 + int(v.nanos) if d is not None else v)
        return out
    return cur


def message_class_from_schema(name: str, data: bytes):
    """Message class of ``name`` from a serialized FileDescriptorSet (the MCAP protobuf schema).

    Raises:
        ValueError: the descriptor set cannot be parsed or lacks the type.
    """
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    fds = descriptor_pb2.FileDescriptorSet()
    try:
        fds.ParseFromString(data)
    except Exception as exc:  # protobuf raises its own DecodeError (not an Exception subclass we know)
        raise ValueError(f"schema is not a FileDescriptorSet ({exc})") from exc
    pool = descriptor_pool.DescriptorPool()
    pending = list(fds.file)
    added: set[str] = set()
    # add files after their dependencies (the set is usually ordered already)
    for _ in range(len(pending) + 1):
        rest = []
        for fdp in pending:
            if all(dep in added for dep in fdp.dependency):
                try:
                    pool.Add(fdp)
                except Exception as exc:
                    raise ValueError(f"schema file {fdp.name!r} cannot be loaded ({exc})") from exc
                added.add(fdp.name)
            else:
                rest.append(fdp)
        pending = rest
        if not pending:
            break
    if pending:
        # dependencies not in the set: try the well-known types from the default pool
        from google.protobuf import descriptor_pool as dp

        for fdp in pending:
            for dep in fdp.dependency:
                if dep not in added:
                    try:
                        pool.Add(descriptor_pb2.FileDescriptorProto.FromString(
                            dp.Default().FindFileByName(dep).serialized_pb))
                        added.add(dep)
                    except Exception as exc:
                        raise ValueError(f"schema dependency {dep!r} missing ({exc})") from exc
            try:
                pool.Add(fdp)
            except Exception as exc:
                raise ValueError(f"schema file {fdp.name!r} cannot be loaded ({exc})") from exc
    try:
        desc = pool.FindMessageTypeByName(name)
    except KeyError as exc:
        raise ValueError(f"message type {name!r} not in the schema") from exc
    return message_factory.GetMessageClass(desc)

