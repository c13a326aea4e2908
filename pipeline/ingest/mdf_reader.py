"""ASAM MDF 4 (``.mf4``, also MDF 3 ``.mdf``/``.dat``) files, read with asammdf.

asammdf is the maintained open-source MDF implementation (MDF 2 to 4.2, all
conversion types, compressed data blocks, sorted and unsorted files) that
dSPACE, Vector and ETAS exports are checked against.  Each channel group has
a master (time) channel; every other numeric channel of the group becomes a
source named by the channel's name (``name@<group>`` when two groups hold the
same name), its samples *with the file's conversion applied* (linear,
rational, table, formula: ``MDF.select(raw=False)``) and its unit from the
file (the conversion's unit when it has one).  Times are the master
channel's values in seconds from the file's start (``MDF.header.start_time``,
the absolute origin).  Text, byte-array, structure and multi-dimensional
channels are not sources.  A file asammdf cannot open is an
:class:`MdfError`.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.ingest.errors import IngestError
from pipeline.ingest.table_raw import ArraySource, raw_from_sources

__all__ = ["MDF_MAGIC", "MdfError", "read_mdf"]

MDF_MAGIC = b"MDF     "


class MdfError(IngestError):
    """An MDF file asammdf cannot read."""


def _open(MDF, target: Path):
    """``(mdf, None)`` or ``(None, why)``.  The half-built object of a failed open is freed
    here, not chained to our error: its ``__del__`` raises AttributeError (asammdf 8.x), and
    run later by the garbage collector inside an unrelated ``compile`` that breaks CPython
    3.11's AST recursion counter (SystemError far from here)."""
    import gc
    import sys

    hook = sys.unraisablehook
    sys.unraisablehook = lambda _info: None
    failure = None
    try:
        try:
            return MDF(target), None
        except Exception as exc:  # asammdf raises MdfException, struct.error, ValueError, KeyError
            failure = f"{type(exc).__name__}: {str(exc)[:200]}"
        gc.collect()
    finally:
        sys.unraisablehook = hook
    return None, failure


def read_mdf(path: str | os.PathLike[str], config: Any = None):
    """Read an MDF file into a RawLog (see the module docstring)."""
    from asammdf import MDF

    target = Path(path)
    notes: list[str] = []
    logger = logging.getLogger("asammdf")
    level = logger.level
    logger.setLevel(logging.CRITICAL)  # its warnings go to our notes, not to stderr
    try:
        mdf, failure = _open(MDF, target)
        if mdf is None:
            raise MdfError(target, f"not a readable MDF file ({failure})")
        try:
            wanted: list[tuple[str, int, int]] = []
            for gi, group in enumerate(mdf.groups):
                master = mdf.masters_db.get(gi)
                for ci, channel in enumerate(group.channels):
                    if ci == master:
                        continue
                    wanted.append((channel.name, gi, ci))
            signals = mdf.select(wanted, raw=False, copy_master=False) if wanted else []
            start = mdf.header.start_time
            start_ns = None
            try:
                start_ns = int(start.timestamp() * 1e9) if start is not None else None
            except (OSError, OverflowError, ValueError):
                start_ns = None
            metadata = {"mdf.version": str(mdf.version)}
        except Exception as exc:  # damaged data blocks
            raise MdfError(target, f"MDF data cannot be read ({type(exc).__name__}: {str(exc)[:200]})") from exc
        finally:
            mdf.close()
    finally:
        logger.setLevel(level)
    counts: dict[str, int] = {}
    for name, _gi, _ci in wanted:
        counts[name] = counts.get(name, 0) + 1
    sources: list[ArraySource] = []
    skipped: list[str] = []
    for (name, gi, _ci), sig in zip(wanted, signals):
        values = np.asarray(sig.samples)
        if values.ndim != 1 or values.dtype.kind not in "fiub" or values.size == 0:
            if values.size:
                skipped.append(name)
            continue
        unit = (sig.unit or "").strip() or None
        source = name if counts[name] == 1 else f"{name}@{gi}"
        sources.append(ArraySource(source, np.asarray(sig.timestamps, float), values, unit, f"group {gi}", name,
                                   start_ns))
    if skipped:
        notes.append(f"non-numeric or multi-dimensional channels not read: {', '.join(sorted(set(skipped))[:20])}")
    return raw_from_sources(target, sources, "mdf", metadata, notes)
