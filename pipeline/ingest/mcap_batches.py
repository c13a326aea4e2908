"""Bulk decoder of our native v2 MCAP topics (``{"t":[...],"value":[...]}``, ``datasets/README.md``).

A topic whose JSON schema is named ``pipeline.Samples[<unit>]`` is decoded
here instead of by the general JSON path (which detects layouts, parses with
``pyarrow.json`` and scores time bases: ~10x slower on these payloads): one
numba scan per chunk checks each payload against the exact pattern the
writer produces and cuts out the number texts, and pyarrow casts them to
float64 in one call (correctly rounded, like ``float()``).  Sample times on
the file clock: ``log_time + round(t_i * 1e9) - round(t_0 * 1e9)`` (the
writer stamps a message with its first sample), i.e. the v1 stamps.

A payload that does not match (hand-edited, another writer) is decoded with
``json.loads``; one that does not decode at all is skipped and counted, as in
the general path.
"""

from __future__ import annotations

import json
from collections.abc import Mapping

import numpy as np
from numba import njit

from pipeline.ingest.mcap_decode import Batch, Blocks, SourceOut, TopicDecoder, _cast_numbers
from pipeline.ingest.raw import SourceInfo

__all__ = ["BATCH_SCHEMA_PREFIX", "NativeBatchDecoder", "is_native_batch_schema"]

#: Schema names of native v2 topics start with this (``pipeline.Samples[Pa]``).
BATCH_SCHEMA_PREFIX = "pipeline.Samples["

_HEAD = np.frombuffer(b'{"t":[', np.uint8)
_MID = np.frombuffer(b'],"value":[', np.uint8)


def is_native_batch_schema(name: str, encoding: str) -> bool:
    """True for the schema of a native v2 topic."""
    return encoding.lower() == "jsonschema" and name.startswith(BATCH_SCHEMA_PREFIX) and name.endswith("]")


@njit(cache=True, nogil=True)
def _is_number_char(c):
    return (48 <= c <= 57) or c == 45 or c == 43 or c == 46 or c == 101 or c == 69


@njit(cache=True, nogil=True)
def _numbers(buf, a, end, stop, data, offsets, p, n):
    """Comma-separated number texts from ``a`` up to byte ``stop``; returns (pos after stop, p, n, count) or -1."""
    count = 0
    q = a
    if q < end and buf[q] == stop:  # empty array
        return q + 1, p, n, 0
    while q < end:
        start = q
        while q < end and _is_number_char(buf[q]):
            data[p] = buf[q]
            p += 1
            q += 1
        if q == start or q >= end:
            return -1, p, n, count
        n += 1
        offsets[n] = p
        count += 1
        if buf[q] == 44:
            q += 1
            continue
        if buf[q] == stop:
            return q + 1, p, n, count
        return -1, p, n, count
    return -1, p, n, count


@njit(cache=True, nogil=True)
def split_batches(buf, pay_off, pay_len, head, mid):
    """Cut the t and value texts out of each payload of the exact native v2 pattern.

    Returns ``(good[m], t_data, t_offsets, v_data, v_offsets, counts[m])``;
    offsets are int32 (pyarrow string arrays) over the good messages' samples.
    """
    m = pay_off.size
    total = 0
    for j in range(m):
        total += pay_len[j]
    t_data = np.empty(total, np.uint8)
    v_data = np.empty(total, np.uint8)
    t_off = np.zeros(total // 2 + 2, np.int32)
    v_off = np.zeros(total // 2 + 2, np.int32)
    good = np.zeros(m, np.bool_)
    counts = np.zeros(m, np.int64)
    tp = vp = 0
    tn = vn = 0
    for j in range(m):
        a = pay_off[j]
        end = a + pay_len[j]
        ok = end - a >= head.size + mid.size + 2
        if ok:
            for i in range(head.size):
                if buf[a + i] != head[i]:
                    ok = False
                    break
        if not ok:
            continue
        tp0, tn0, vp0, vn0 = tp, tn, vp, vn
        q, tp, tn, ct = _numbers(buf, a + head.size, end, 93, t_data, t_off, tp, tn)  # up to ']'
        ok = q >= 0 and end - q >= mid.size - 1 + 2
        if ok:
            for i in range(1, mid.size):  # the ']' is consumed
                if buf[q + i - 1] != mid[i]:
                    ok = False
                    break
        if ok:
            q, vp, vn, cv = _numbers(buf, q + mid.size - 1, end, 93, v_data, v_off, vp, vn)
            ok = q >= 0 and q + 1 == end and buf[q] == 125 and cv == ct
        if not ok:
            tp, tn, vp, vn = tp0, tn0, vp0, vn0
            continue
        good[j] = True
        counts[j] = ct
    return good, t_data[:tp], t_off[: tn + 1], v_data[:vp], v_off[: vn + 1], counts


#: Parsed time arrays of recent chunks, keyed by their text: every channel of a
#: block carries the same ``t`` array, so it is parsed once per chunk, not once per topic.
_TIME_CACHE: dict[tuple[int, int], tuple[bytes, np.ndarray]] = {}
_TIME_CACHE_SIZE = 8


def _cached_times(data: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    text = data.tobytes()
    key = (len(text), hash(text))
    hit = _TIME_CACHE.get(key)
    if hit is not None and hit[0] == text and hit[1].size == offsets.size - 1:
        return hit[1]
    times = _cast_numbers(data, offsets)
    times.flags.writeable = False  # shared between topics
    if len(_TIME_CACHE) >= _TIME_CACHE_SIZE:
        _TIME_CACHE.pop(next(iter(_TIME_CACHE)))
    _TIME_CACHE[key] = (text, times)
    return times


class NativeBatchDecoder(TopicDecoder):
    """Decoder of one native v2 topic (see the module docstring)."""

    encoding = "json"

    def __init__(self, topic: str, channel_metadata: Mapping[str, str]) -> None:
        super().__init__(topic, channel_metadata, None)
        self._ns = Blocks(np.int64)
        self._values = Blocks(np.float64)

    def feed(self, batch: Batch) -> None:
        m = batch.size
        if m == 0:
            return
        self.counts.total += m
        good, t_data, t_off, v_data, v_off, counts = split_batches(batch.buf, batch.pay_off, batch.pay_len,
                                                                   _HEAD, _MID)
        stamp_ok = batch.log_time >= 0
        good_rows = np.flatnonzero(good)
        try:
            t = _cached_times(t_data, t_off)
            v = _cast_numbers(v_data, v_off)
        except ValueError:  # pyarrow.ArrowInvalid: a text the character scan let through ("1e", "--1")
            good[:] = False
        else:
            self._append(t, v, counts[good_rows], batch.log_time[good_rows])
        slow = np.flatnonzero(~good & stamp_ok)
        bad = ~stamp_ok & ~good
        for j in slow.tolist():
            try:
                obj = json.loads(batch.payload(j), parse_int=float)
                ts, vs = obj["t"], obj["value"]
                if not (isinstance(ts, list) and isinstance(vs, list) and len(ts) == len(vs)):
                    raise ValueError
                pairs = [(a, b) for a, b in zip(ts, vs) if a is not None and b is not None]
                tj = np.array([a for a, _ in pairs], dtype=float)
                vj = np.array([b for _, b in pairs], dtype=float)
            except (ValueError, TypeError, KeyError, UnicodeDecodeError, RecursionError):
                bad[j] = True
                continue
            self._append(tj, vj, np.array([tj.size]), batch.log_time[j : j + 1])
        self._bad_stamps(batch, bad, "payload is not a native v2 batch {\"t\":[...],\"value\":[...]}")

    def _append(self, t: np.ndarray, v: np.ndarray, counts: np.ndarray, stamps: np.ndarray) -> None:
        if t.size == 0:
            return
        with np.errstate(invalid="ignore"):
            offsets_ns = np.rint(t * 1e9)
        keep = np.isfinite(offsets_ns) & (np.abs(offsets_ns) < 9.2e18)
        whole = bool(keep.all())
        offsets_ns = (offsets_ns if whole else np.where(keep, offsets_ns, 0.0)).astype(np.int64)
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
        nonempty = counts > 0
        base = np.zeros(counts.size, np.int64)
        base[nonempty] = stamps[nonempty] - offsets_ns[starts[nonempty]]
        if np.all(base == base[0]):  # one offset (start_time_ns) for the whole chunk: the usual case
            offsets_ns += base[0]
            ns = offsets_ns
        else:
            ns = offsets_ns + np.repeat(base, counts)
        if not (whole and np.all(stamps >= 0)):
            keep &= np.repeat(stamps >= 0, counts)
            ns, v = ns[keep], v[keep]
        self._ns.append(ns)
        self._values.append(v)

    def finish(self, origin_hint_ns: int) -> list[SourceOut]:
        self._check_counts(origin_hint_ns)
        ns, values = self._ns.array(), self._values.array()
        if ns.size > 1 and np.any(np.diff(ns) < 0):
            perm = np.argsort(ns, kind="stable")
            ns, values = ns[perm], values[perm]
        return [SourceOut(self.topic, ns, values, self.channel_metadata.get("unit"),
                          SourceInfo(self.topic, "value", "json", "batched"))]
