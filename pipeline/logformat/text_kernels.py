"""numba kernel of :mod:`pipeline.logformat.texts` (a module of its own so that only writers load numba)."""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["fixed_decimal_texts"]


@njit(cache=True, nogil=True)
def fixed_decimal_texts(q, d):
    """Texts of the integers ``q`` with the point put ``d`` digits from the right, each followed by ``,``.

    Returns ``(buf uint8, starts int64[n + 1])``: text k is ``buf[starts[k]:starts[k + 1] - 1]``.
    """
    n = q.size
    # a bound: sign + 19 digits + point + comma
    buf = np.empty(n * (d + 22) + 1, dtype=np.uint8)
    starts = np.empty(n + 1, dtype=np.int64)
    digits = np.empty(40, dtype=np.uint8)
    pos = 0
    scale = 1
    for _ in range(d):
        scale *= 10
    for k in range(n):
        starts[k] = pos
        v = q[k]
        neg = v < 0
        a = -v if neg else v
        ip = a // scale
        fp = a - ip * scale
        nd = 0
        for _ in range(d):  # fraction digits, the point, the integer digits (reversed)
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
        for i in range(nd):
            buf[pos + i] = digits[nd - 1 - i]
        pos += nd
        buf[pos] = 44  # ','
        pos += 1
    starts[n] = pos
    return buf[:pos], starts
