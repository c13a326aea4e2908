"""Bulk byte-level kernels of the MCAP reader (numba).

The mcap library decodes one record at a time in Python (~2.7 us per message,
13 s for 4.8 M messages here).  These kernels do the per-record work over a whole
decompressed chunk at once:

- :func:`walk_records`: record boundaries (opcode u8, length u64, body) of a
  buffer, stopping cleanly at a partial record (salvage of a cut chunk);
- :func:`gather_messages`: the fixed 22-byte Message header (channel_id u16,
  sequence u32, log_time u64, publish_time u64) and the payload span;
- :func:`extract_scalar_json`: the ``{"key": <number>}`` / ``<number>`` payload
  pattern, with a strict JSON-number grammar, matched and its number texts copied
  into one buffer, so that the numbers can be parsed in bulk (pyarrow's
  string->float64 cast, correctly rounded);
- :func:`compact_lines`: the payloads as one NDJSON buffer for ``pyarrow.json``;
- :func:`find_chunk_record`: resynchronisation after a damaged record length
  (MCAP has no sync marker; a Chunk record header is self-checking enough);
- :func:`decode_flat_protobuf`: a decoder for protobuf messages made only of
  numeric scalar / repeated-numeric fields (checked against the library).

All integers in the MCAP format are little-endian.  Every kernel bounds-checks
against the buffer it was given: corrupt lengths never read out of range.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: Records that may appear inside a chunk or in runs at top level and are
#: handled in bulk (message) or cheaply (schema, channel, message index).
OP_HEADER = 0x01
OP_FOOTER = 0x02
OP_SCHEMA = 0x03
OP_CHANNEL = 0x04
OP_MESSAGE = 0x05
OP_CHUNK = 0x06
OP_MESSAGE_INDEX = 0x07
OP_CHUNK_INDEX = 0x08
OP_ATTACHMENT = 0x09
OP_ATTACHMENT_INDEX = 0x0A
OP_STATISTICS = 0x0B
OP_METADATA = 0x0C
OP_METADATA_INDEX = 0x0D
OP_SUMMARY_OFFSET = 0x0E
OP_DATA_END = 0x0F

#: walk_records status codes
WALK_END = 0  # consumed the buffer exactly
WALK_PARTIAL = 1  # a record header or body runs past the end of the buffer
WALK_BAD_OPCODE = 2  # opcode 0x00 or 0x10..0x7F (reserved, never written): damage
WALK_STOPPED = 3  # stopped at a record outside the requested set (top-level runs)

_MAX_RECORD = np.int64(1) << np.int64(40)  # 1 TiB: larger lengths are damage


@njit(cache=True, inline="always")
def _u16(buf, i):
    return np.int64(buf[i]) | (np.int64(buf[i + 1]) << 8)


@njit(cache=True, inline="always")
def _u32(buf, i):
    return (
        np.int64(buf[i])
        | (np.int64(buf[i + 1]) << 8)
        | (np.int64(buf[i + 2]) << 16)
        | (np.int64(buf[i + 3]) << 24)
    )


@njit(cache=True, inline="always")
def _u64_parts(buf, i):
    """(low 63 bits as int64, True if the top bit is set)."""
    lo = _u32(buf, i)
    hi = _u32(buf, i + 4)
    return lo | ((hi & 0x7FFFFFFF) << 32), hi >= 0x80000000


@njit(cache=True)
def walk_records(buf, start, end, top_level_run):
    """Record boundaries in ``buf[start:end]``.

    Args:
        buf: uint8 array.
        start, end: byte range to walk.
        top_level_run: if True stop (status WALK_STOPPED) at the first record
            that is not a Schema, Channel, Message or MessageIndex (the caller
            handles those one by one); if False walk everything (chunk content).

    Returns:
        (opcodes uint8[n], offsets int64[n], lengths int64[n], stop, status):
        ``offsets`` are the record starts (the opcode byte), ``lengths`` the
        body lengths; ``stop`` the first byte not consumed.
    """
    # pass 1: count
    n = 0
    pos = start
    status = WALK_END
    while pos < end:
        if end - pos < 9:
            status = WALK_PARTIAL
            break
        op = buf[pos]
        if op == 0 or (0x10 <= op < 0x80):
            status = WALK_BAD_OPCODE
            break
        if top_level_run and not (op == OP_SCHEMA or op == OP_CHANNEL or op == OP_MESSAGE or op == OP_MESSAGE_INDEX):
            status = WALK_STOPPED
            break
        length, high = _u64_parts(buf, pos + 1)
        if high or length > _MAX_RECORD or length > end - pos - 9:
            status = WALK_PARTIAL
            break
        n += 1
        pos += 9 + length
    stop = pos
    opcodes = np.empty(n, np.uint8)
    offsets = np.empty(n, np.int64)
    lengths = np.empty(n, np.int64)
    pos = start
    for k in range(n):
        opcodes[k] = buf[pos]
        length, _ = _u64_parts(buf, pos + 1)
        offsets[k] = pos
        lengths[k] = length
        pos += 9 + length
    return opcodes, offsets, lengths, stop, status


@njit(cache=True)
def gather_messages(buf, opcodes, offsets, lengths):
    """Headers of the Message records among the walked records.

    Returns:
        (channel_id int64[m], log_time int64[m], pay_off int64[m],
        pay_len int64[m], n_malformed): ``log_time`` is -1 where the u64 is
        >= 2**63 (year 2262: damage); Message records shorter than their fixed
        22-byte header are counted in ``n_malformed`` and left out.
    """
    m = 0
    for k in range(opcodes.size):
        if opcodes[k] == OP_MESSAGE and lengths[k] >= 22:
            m += 1
    chan = np.empty(m, np.int64)
    stamp = np.empty(m, np.int64)
    pay_off = np.empty(m, np.int64)
    pay_len = np.empty(m, np.int64)
    bad = 0
    j = 0
    for k in range(opcodes.size):
        if opcodes[k] != OP_MESSAGE:
            continue
        if lengths[k] < 22:
            bad += 1
            continue
        body = offsets[k] + 9
        chan[j] = _u16(buf, body)
        t, high = _u64_parts(buf, body + 6)
        stamp[j] = -1 if high else t
        pay_off[j] = body + 22
        pay_len[j] = lengths[k] - 22
        j += 1
    return chan, stamp, pay_off, pay_len, bad


@njit(cache=True)
def _is_ws(c):
    return c == 0x20 or c == 0x0A or c == 0x0D or c == 0x09


@njit(cache=True)
def _json_number_end(buf, i, end):
    """End of a strict JSON number starting at ``i`` (RFC 8259), or -1."""
    if i < end and buf[i] == 0x2D:  # '-'
        i += 1
    if i >= end:
        return -1
    c = buf[i]
    if c == 0x30:  # '0'
        i += 1
    elif 0x31 <= c <= 0x39:
        while i < end and 0x30 <= buf[i] <= 0x39:
            i += 1
    else:
        return -1
    if i < end and buf[i] == 0x2E:  # '.'
        i += 1
        if i >= end or not (0x30 <= buf[i] <= 0x39):
            return -1
        while i < end and 0x30 <= buf[i] <= 0x39:
            i += 1
    if i < end and (buf[i] == 0x65 or buf[i] == 0x45):  # e E
        i += 1
        if i < end and (buf[i] == 0x2B or buf[i] == 0x2D):
            i += 1
        if i >= end or not (0x30 <= buf[i] <= 0x39):
            return -1
        while i < end and 0x30 <= buf[i] <= 0x39:
            i += 1
    return i


#: payload kinds of :func:`_scan_one`
SCALAR_FAIL = 0
SCALAR_KEYED = 1  # {"key": number}
SCALAR_BARE = 2  # number


@njit(cache=True)
def _scan_one(buf, i, end):
    """(kind, key_hash, number start, number end) of one payload ``buf[i:end]``."""
    while i < end and _is_ws(buf[i]):
        i += 1
    keyed = False
    h = np.uint64(0)
    if i < end and buf[i] == 0x7B:  # '{'
        keyed = True
        i += 1
        while i < end and _is_ws(buf[i]):
            i += 1
        if i >= end or buf[i] != 0x22:
            return SCALAR_FAIL, 0, 0, 0
        i += 1
        h = np.uint64(14695981039346656037)
        ok = False
        while i < end:
            c = buf[i]
            if c == 0x22:
                ok = True
                break
            if c == 0x5C or c < 0x20:  # escape or control: not our pattern
                break
            h = (h ^ np.uint64(c)) * np.uint64(1099511628211)
            i += 1
        if not ok:
            return SCALAR_FAIL, 0, 0, 0
        i += 1
        while i < end and _is_ws(buf[i]):
            i += 1
        if i >= end or buf[i] != 0x3A:  # ':'
            return SCALAR_FAIL, 0, 0, 0
        i += 1
        while i < end and _is_ws(buf[i]):
            i += 1
    n_end = _json_number_end(buf, i, end)
    if n_end < 0:
        return SCALAR_FAIL, 0, 0, 0
    start = i
    i = n_end
    while i < end and _is_ws(buf[i]):
        i += 1
    if keyed:
        if i >= end or buf[i] != 0x7D:  # '}'
            return SCALAR_FAIL, 0, 0, 0
        i += 1
        while i < end and _is_ws(buf[i]):
            i += 1
    if i != end:
        return SCALAR_FAIL, 0, 0, 0
    return (SCALAR_KEYED if keyed else SCALAR_BARE), np.int64(h), start, n_end


@njit(cache=True)
def extract_scalar_json(buf, pay_off, pay_len, want_kind, want_hash):
    """Fused scan + compaction for one topic's expected pattern.

    Returns:
        (good bool[m], data uint8[], offsets int32[n_good + 1]): the number
        texts of the payloads that match ``want_kind`` / ``want_hash``,
        concatenated, ready for a pyarrow string array.
    """
    m = pay_off.size
    total = 0
    for j in range(m):
        total += pay_len[j]
    data = np.empty(total, np.uint8)
    good = np.zeros(m, np.bool_)
    offsets = np.empty(m + 1, np.int32)
    n = 0
    p = 0
    for j in range(m):
        k, h, a, b = _scan_one(buf, pay_off[j], pay_off[j] + pay_len[j])
        if k != want_kind or h != want_hash:
            continue
        good[j] = True
        offsets[n] = p
        for q in range(a, b):
            data[p] = buf[q]
            p += 1
        n += 1
    offsets[n] = p
    return good, data[:p], offsets[: n + 1]


@njit(cache=True)
def group_by_channel(chan):
    """Counting sort of message indices by channel id (u16), stable.

    Returns:
        (order int64[m], ids int64[g], bounds int64[g + 1]): messages of
        ``ids[k]`` are ``order[bounds[k]:bounds[k + 1]]``, in file order.
    """
    top = 0
    for c in chan:
        if c > top:
            top = c
    counts = np.zeros(top + 1, np.int64)
    for c in chan:
        counts[c] += 1
    g = 0
    for c in range(top + 1):
        if counts[c] > 0:
            g += 1
    ids = np.empty(g, np.int64)
    bounds = np.empty(g + 1, np.int64)
    start = np.zeros(top + 1, np.int64)
    k = 0
    total = 0
    for c in range(top + 1):
        if counts[c] > 0:
            ids[k] = c
            bounds[k] = total
            start[c] = total
            total += counts[c]
            k += 1
    bounds[g] = total
    order = np.empty(chan.size, np.int64)
    for j in range(chan.size):
        c = chan[j]
        order[start[c]] = j
        start[c] += 1
    return order, ids, bounds


@njit(cache=True)
def fnv1a(data):
    """FNV-1a-64 of a uint8 array, as :func:`_scan_one` computes key hashes."""
    h = np.uint64(14695981039346656037)
    for c in data:
        h = (h ^ np.uint64(c)) * np.uint64(1099511628211)
    return np.int64(h)


@njit(cache=True)
def compact_lines(buf, off, length):
    """NDJSON of the payloads: one per line, raw CR/LF inside a payload made spaces.

    In valid JSON a raw CR or LF can only be whitespace (inside strings they must
    be escaped), so the replacement does not change any value.
    """
    total = 0
    for j in range(off.size):
        total += length[j] + 1
    data = np.empty(total, np.uint8)
    p = 0
    for j in range(off.size):
        o = off[j]
        for k in range(length[j]):
            c = buf[o + k]
            data[p] = 0x20 if (c == 0x0A or c == 0x0D) else c
            p += 1
        data[p] = 0x0A
        p += 1
    return data


@njit(cache=True)
def find_chunk_record(buf, start, remaining_after_buf):
    """First offset >= ``start`` in ``buf`` that holds a self-consistent Chunk record.

    A Chunk body is start_time u64, end_time u64, uncompressed_size u64,
    uncompressed_crc u32, compression (u32 length + "", "lz4" or "zstd"),
    records length u64, records.  The candidate must satisfy: record length ==
    40 + len(compression) + records length (the mcap writers never pad),
    start_time <= end_time, a plausible uncompressed size, and the record must
    end within the file (``remaining_after_buf`` bytes follow ``buf``).

    Returns:
        The offset, or -1 if none starts in ``buf[start : len(buf) - 49]``
        (a candidate needs its 49 + len(compression) header bytes in ``buf``;
        the caller overlaps windows).
    """
    n = buf.size
    for i in range(start, n - 49):
        if buf[i] != OP_CHUNK:
            continue
        length, high = _u64_parts(buf, i + 1)
        if high or length < 40:
            continue
        clen = _u32(buf, i + 37)
        if clen == 0:
            pass
        elif clen == 3:
            if not (buf[i + 41] == 0x6C and buf[i + 42] == 0x7A and buf[i + 43] == 0x34):
                continue
        elif clen == 4:
            if not (buf[i + 41] == 0x7A and buf[i + 42] == 0x73 and buf[i + 43] == 0x74 and buf[i + 44] == 0x64):
                continue
        else:
            continue
        if i + 49 + clen > n:
            continue
        data_len, high2 = _u64_parts(buf, i + 41 + clen)
        if high2 or length != 40 + clen + data_len:
            continue
        t0, h0 = _u64_parts(buf, i + 9)
        t1, h1 = _u64_parts(buf, i + 17)
        if h0 or h1 or t0 > t1:
            continue
        usize, h3 = _u64_parts(buf, i + 25)
        if h3 or usize > _MAX_RECORD:
            continue
        if clen == 0 and usize != data_len:
            continue
        if i + 9 + length > n + remaining_after_buf:
            continue
        return i
    return -1


@njit(cache=True)
def find_record_chain(buf, start, min_chain, at_eof):
    """First offset >= ``start`` from which ``min_chain`` consecutive records parse.

    For resynchronising where no Chunk record follows (unchunked files, damage
    among the records before the first chunk): a record here is a known
    opcode (0x01..0x0F) with a length that fits in ``buf``; Message records
    need their 22-byte header.  A chain that ends at the end of the file, or
    at the end magic just before it, also counts when ``at_eof``.  Random or
    compressed bytes pass this with odds of ~2**-40 per record (the length's
    high bytes must be zero).  Returns -1 if there is none.
    """
    n = buf.size
    for i in range(start, n - 9):
        op = buf[i]
        if op == 0 or op > 0x0F:
            continue
        pos = i
        k = 0
        good = True
        while k < min_chain:
            if at_eof and (pos == n or (pos == n - 8 and buf[pos] == 0x89 and buf[pos + 1] == 0x4D
                                        and buf[pos + 2] == 0x43 and buf[pos + 3] == 0x41 and buf[pos + 4] == 0x50)):
                break
            if n - pos < 9:
                good = False
                break
            o = buf[pos]
            if o == 0 or o > 0x0F:
                good = False
                break
            length, high = _u64_parts(buf, pos + 1)
            if high or length > n - pos - 9 or (o == OP_MESSAGE and length < 22):
                good = False
                break
            pos += 9 + length
            k += 1
        if good and k > 0:
            return i
    return -1


# ----------------------------------------------------------------- protobuf

#: Field kinds understood by decode_flat_protobuf (see mcap_decode.FLAT_KINDS).
PB_DOUBLE = 1
PB_FLOAT = 2
PB_INT64 = 3  # int64, uint64 (< 2**63): varint two's complement
PB_UINT32 = 4  # uint32: varint, no sign
PB_SINT = 5  # sint32 / sint64: zigzag varint
PB_BOOL = 6
PB_FIXED32 = 7
PB_SFIXED32 = 8
PB_FIXED64 = 9  # fixed64 / sfixed64
PB_INT32 = 10  # int32 / enum: varint, truncated to 32 bits and sign-extended


@njit(cache=True, inline="always")
def _varint(buf, i, end):
    """(value as uint64, next index) or (0, -1) when malformed/truncated."""
    result = np.uint64(0)
    shift = 0
    while i < end:
        c = buf[i]
        i += 1
        if shift < 64:
            result |= np.uint64(c & 0x7F) << np.uint64(shift)
        if c < 0x80:
            return result, i
        shift += 7
        if shift >= 70:
            return np.uint64(0), -1
    return np.uint64(0), -1


@njit(cache=True, inline="always")
def _bits_to_double(u):
    """IEEE-754 binary64 bits (uint64) -> float64, by arithmetic (exact; NaN payloads not kept)."""
    sign = (u >> np.uint64(63)) != 0
    e = np.int64((u >> np.uint64(52)) & np.uint64(0x7FF))
    m = np.int64(u & np.uint64(0xFFFFFFFFFFFFF))
    if e == 0x7FF:
        v = np.inf if m == 0 else np.nan
    elif e == 0:
        v = math.ldexp(np.float64(m), -1074)  # subnormal (or zero)
    else:
        v = math.ldexp(np.float64(m | (np.int64(1) << 52)), e - 1075)
    return -v if sign else v


@njit(cache=True, inline="always")
def _bits_to_single(u):
    """IEEE-754 binary32 bits -> float64 (exact)."""
    sign = (u >> 31) & 1
    e = (u >> 23) & 0xFF
    m = u & 0x7FFFFF
    if e == 0xFF:
        v = np.inf if m == 0 else np.nan
    elif e == 0:
        v = math.ldexp(np.float64(m), -149)
    else:
        v = math.ldexp(np.float64(m | (1 << 23)), e - 150)
    return -v if sign else v


@njit(cache=True, inline="always")
def _scalar_value(kind, buf, i, end, wire):
    """(value float64, exact int64 for integer kinds, next index) or (0, 0, -1)."""
    if wire == 1:  # 64-bit little-endian
        if i + 8 > end:
            return 0.0, 0, -1
        u = np.uint64(_u32(buf, i)) | (np.uint64(_u32(buf, i + 4)) << np.uint64(32))
        if kind == PB_DOUBLE:
            return _bits_to_double(u), 0, i + 8
        if kind == PB_FIXED64:
            v = np.int64(u)
            return np.float64(v), v, i + 8
        return 0.0, 0, -1
    if wire == 5:  # 32-bit
        if i + 4 > end:
            return 0.0, 0, -1
        u = _u32(buf, i)
        if kind == PB_FLOAT:
            return _bits_to_single(u), 0, i + 4
        if kind == PB_FIXED32:
            return np.float64(u), u, i + 4
        if kind == PB_SFIXED32:
            v = u - 4294967296 if u >= 2147483648 else u
            return np.float64(v), v, i + 4
        return 0.0, 0, -1
    if wire == 0:
        u, j = _varint(buf, i, end)
        if j < 0:
            return 0.0, 0, -1
        if kind == PB_INT64:
            v = np.int64(u)
        elif kind == PB_INT32:  # low 32 bits, signed (what the library keeps)
            v = np.int64(u & np.uint64(0xFFFFFFFF))
            if v >= 2147483648:
                v -= 4294967296
        elif kind == PB_UINT32:
            v = np.int64(u & np.uint64(0xFFFFFFFF))
        elif kind == PB_SINT:
            v = np.int64(u >> np.uint64(1)) ^ -np.int64(u & np.uint64(1))
        elif kind == PB_BOOL:
            v = np.int64(1) if u != 0 else np.int64(0)
        else:
            return 0.0, 0, -1
        return np.float64(v), v, j
    return 0.0, 0, -1


@njit(cache=True, inline="always")
def _wire_of(kind):
    if kind == PB_DOUBLE or kind == PB_FIXED64:
        return 1
    if kind == PB_FLOAT or kind == PB_FIXED32 or kind == PB_SFIXED32:
        return 5
    return 0


@njit(cache=True, inline="always")
def _skip_field(buf, i, end, wire):
    if wire == 0:
        _, i = _varint(buf, i, end)
        return i
    if wire == 1:
        return i + 8 if i + 8 <= end else -1
    if wire == 5:
        return i + 4 if i + 4 <= end else -1
    if wire == 2:
        ln, i = _varint(buf, i, end)
        if i < 0 or np.int64(ln) > end - i:
            return -1
        return i + np.int64(ln)
    return -1


@njit(cache=True, inline="always")
def _pb_message(buf, i, end, slot, max_field, kinds, repeated, scalars, iscalars, counts, flat, iflat, starts, j, fill):
    """Walk one message; count (fill=False) or store (fill=True).  False if malformed."""
    while i < end:
        key, i = _varint(buf, i, end)
        if i < 0:
            return False
        wire = np.int64(key & np.uint64(7))
        number = np.int64(key >> np.uint64(3))
        f = slot[number] if 0 < number <= max_field else -1
        if f < 0:
            i = _skip_field(buf, i, end, wire)
            if i < 0:
                return False
            continue
        w = _wire_of(kinds[f])
        if wire == 2 and repeated[f]:  # packed repeated
            ln, i = _varint(buf, i, end)
            if i < 0 or np.int64(ln) > end - i:
                return False
            stop = i + np.int64(ln)
            while i < stop:
                v, iv, i = _scalar_value(kinds[f], buf, i, stop, w)
                if i < 0:
                    return False
                if fill:
                    flat[starts[j, f] + counts[j, f]] = v
                    iflat[starts[j, f] + counts[j, f]] = iv
                counts[j, f] += 1
            continue
        if wire != w:  # a known field with another wire type: not this schema
            return False
        v, iv, i = _scalar_value(kinds[f], buf, i, end, wire)
        if i < 0:
            return False
        if repeated[f]:
            if fill:
                flat[starts[j, f] + counts[j, f]] = v
                iflat[starts[j, f] + counts[j, f]] = iv
            counts[j, f] += 1
        else:
            scalars[j, f] = v  # the last occurrence wins (protobuf merge rule)
            iscalars[j, f] = iv
    return True


@njit(cache=True)
def decode_flat_protobuf(buf, pay_off, pay_len, field_numbers, kinds, repeated):
    """Decode messages whose fields are numeric scalars or repeated numerics.

    Args:
        buf, pay_off, pay_len: the payloads.
        field_numbers, kinds, repeated: per column: protobuf field number,
            PB_* kind, 1 if ``repeated`` (packed or not).  Other fields are
            skipped by wire type.

    Returns:
        (scalars float64[m, nf], iscalars int64[m, nf], counts int64[m, nf],
        flat float64[total], iflat int64[total], starts int64[m, nf], ok bool[m]):
        ``iscalars`` / ``iflat`` hold the exact integers of integer kinds
        (timestamps in ns exceed float64's 53 bits); a scalar absent from a message is 0
        (the proto3 default the library reports); repeated column ``f`` of
        message ``j`` is ``flat[starts[j, f] : starts[j, f] + counts[j, f]]``;
        ``ok`` is False for a malformed message (its row is all zeros).
    """
    m = pay_off.size
    nf = field_numbers.size
    max_field = 0
    for f in range(nf):
        if field_numbers[f] > max_field:
            max_field = field_numbers[f]
    slot = -np.ones(max_field + 1, np.int64)
    for f in range(nf):
        slot[field_numbers[f]] = f
    scalars = np.zeros((m, nf), np.float64)
    iscalars = np.zeros((m, nf), np.int64)
    counts = np.zeros((m, nf), np.int64)
    starts = np.zeros((m, nf), np.int64)
    ok = np.ones(m, np.bool_)
    dummy = np.zeros(0, np.float64)
    idummy = np.zeros(0, np.int64)
    for j in range(m):
        i = pay_off[j]
        ok[j] = _pb_message(buf, i, i + pay_len[j], slot, max_field, kinds, repeated, scalars, iscalars, counts, dummy, idummy, starts, j, False)
        if not ok[j]:
            for f in range(nf):
                counts[j, f] = 0
                scalars[j, f] = 0.0
                iscalars[j, f] = 0
    total = 0
    for f in range(nf):
        if repeated[f]:
            for j in range(m):
                starts[j, f] = total
                total += counts[j, f]
    flat = np.zeros(total, np.float64)
    iflat = np.zeros(total, np.int64)
    if total > 0:
        fill_counts = np.zeros((m, nf), np.int64)
        for j in range(m):
            if ok[j]:
                i = pay_off[j]
                _pb_message(buf, i, i + pay_len[j], slot, max_field, kinds, repeated, scalars, iscalars, fill_counts, flat, iflat, starts, j, True)
    return scalars, iscalars, counts, flat, iflat, starts, ok
