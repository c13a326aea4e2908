"""Decimal texts of whole float64 columns, comma-separated, for JSON array payloads.

:func:`number_list` turns a column into one byte buffer ``"v0,v1,...,vn,"``
plus the start offset of each text, so that the JSON array of any run of
samples ``i..j`` is the slice ``buf[starts[i]:starts[j] - 1]`` (no per-value
Python work; the native v2 writer cuts one slice per message).

- exact (``decimals is None``): the shortest text that parses back to the same
  float64 (pyarrow's cast to string: double-conversion's shortest round trip,
  e.g. ``0.1``, ``1e-7``, ``-0``, ``2``), so a reader gets the bits back;
- fixed decimals ``n``: ``round(v * 10**n)`` as an integer with the point put
  back (``%.nf``-like: a value halfway between two decimals may round the
  other way than ``"%.nf"``, and -0.000 is written 0.000), formatted by a
  numba kernel at ~20 ns per value.  Columns whose scaled values do not fit
  exactly in float64 integers (|v| * 10**n >= 2**53) fall back to ``"%.nf"``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["number_list"]

#: |v| * 10**n beyond which the integer path is not exact.
_EXACT_INT = float(2**53)


def _fixed_texts(values: np.ndarray, decimals: int) -> tuple[np.ndarray, np.ndarray]:
    scaled = values * 10.0**decimals
    if values.size and not np.all(np.abs(scaled) < _EXACT_INT):
        texts = [f"%.{decimals}f" % v for v in values.tolist()]
        return _join(texts)
    from pipeline.logformat.text_kernels import fixed_decimal_texts  # numba: loaded by writers only

    return fixed_decimal_texts(np.rint(scaled).astype(np.int64), decimals)


def _exact_texts(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    import pyarrow as pa
    import pyarrow.compute as pc

    arr = pc.cast(pa.array(values, type=pa.float64()), pa.string())
    offsets_buf, data_buf = arr.buffers()[1], arr.buffers()[2]
    offsets = np.frombuffer(offsets_buf, dtype=np.int32, count=len(arr) + 1).astype(np.int64)
    data = np.frombuffer(data_buf, dtype=np.uint8, count=int(offsets[-1])) if data_buf is not None else np.empty(0, np.uint8)
    # insert a comma after each text: text k moves right by k bytes
    n = values.size
    out = np.empty(int(offsets[-1]) + n, dtype=np.uint8)
    lengths = np.diff(offsets)
    starts = offsets[:-1] + np.arange(n)
    mask = np.ones(out.size, dtype=bool)
    mask[starts + lengths] = False
    out[mask] = data
    out[~mask] = ord(",")
    return out, np.append(starts, out.size)


def _join(texts: list[str]) -> tuple[np.ndarray, np.ndarray]:
    encoded = [t.encode() + b"," for t in texts]
    lengths = np.fromiter((len(e) for e in encoded), dtype=np.int64, count=len(encoded))
    return np.frombuffer(b"".join(encoded), dtype=np.uint8), np.concatenate([[0], np.cumsum(lengths)])


def number_list(values: np.ndarray, decimals: int | None) -> tuple[np.ndarray, np.ndarray]:
    """``(buf, starts)``: texts of finite ``values`` each followed by ``,``; see the module docstring."""
    values = np.ascontiguousarray(values, dtype=np.float64)
    if values.size == 0:
        return np.empty(0, np.uint8), np.zeros(1, np.int64)
    if decimals is None:
        return _exact_texts(values)
    return _fixed_texts(values, int(decimals))
