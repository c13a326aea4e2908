"""derived.parquet and derived.mcap written window by window (the streaming run's outputs).

- :class:`ParquetRows`: ``pyarrow.parquet.ParquetWriter`` fed window by window,
  the table of :func:`pipeline.logformat.derived.derived_parquet_table` (the
  whole-log writer's: ``time`` column, units, the run's tags, the computed
  channels at derived.mcap's decimals), rows buffered into row groups of
  ``PARQUET_ROW_GROUP_ROWS`` as the whole-log writer cuts them, so the file
  is the same bytes;
- :func:`write_derived_mcap_windows`: the layout of
  :func:`pipeline.logformat.derived.write_derived_mcap` (native v2 under
  ``/derived``, :data:`~pipeline.logformat.derived.DERIVED_DECIMALS`,
  ``DERIVED_ZSTD_LEVEL``) fed by an iterator of windows: the official record writer
  (:func:`pipeline.logformat.mcap_records.write_chunked_mcap`) pulls the
  messages of one window at a time.  Windows that start on a multiple of the
  1000 samples per message give the same messages, and so the same file, as
  the whole-log writer.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pipeline.log import CHANNELS


class ParquetRows:
    """derived.parquet by row groups (module docstring)."""

    def __init__(self, path: str | os.PathLike, metadata: dict[str, str],
                 groups: tuple[str, ...] = ("condition", "observer", "replay")) -> None:
        self.path = Path(path)
        self.tags = metadata
        self.groups = tuple(groups)
        self.writer = None
        self.schema = None
        self.pending: list[Any] = []  # tables of rows not yet in a row group (< PARQUET_ROW_GROUP_ROWS)
        self.rows = 0

    def _flush(self, rows: int) -> None:
        import pyarrow as pa

        from pipeline.logformat.derived import PARQUET_ROW_GROUP_ROWS

        # one contiguous table per row group, as the whole-log writer slices its table: the same pages
        table = pa.concat_tables(self.pending).combine_chunks()
        self.writer.write_table(table.slice(0, rows), row_group_size=PARQUET_ROW_GROUP_ROWS)
        rest = table.slice(rows)
        self.pending, self.rows = ([rest] if rest.num_rows else []), rest.num_rows

    def write(self, frame: pd.DataFrame, rounded: tuple[pd.DataFrame, dict[str, int]] | None = None) -> None:
        """The next rows; ``rounded``: ``rounded_frame(frame, groups)`` if the caller has it already."""
        import pyarrow.parquet as pq

        from pipeline.logformat.derived import PARQUET_OPTIONS, PARQUET_ROW_GROUP_ROWS, derived_parquet_table

        table = derived_parquet_table(frame, self.tags, self.groups, self.schema, rounded)
        if self.writer is None:
            self.schema = table.schema
            self.writer = pq.ParquetWriter(self.path, self.schema, **PARQUET_OPTIONS)
        self.pending.append(table)
        self.rows += table.num_rows
        if self.rows >= PARQUET_ROW_GROUP_ROWS:
            self._flush(self.rows - self.rows % PARQUET_ROW_GROUP_ROWS)

    def close(self) -> None:
        if self.writer is not None:
            if self.rows:
                self._flush(self.rows)
            self.writer.close()


def _window_messages(frame: pd.DataFrame, names: list[str], start_ns: int, sequence: list[int],
                     per_message: int, stats: list[dict[str, Any]]) -> Iterator[tuple[int, int, int, bytes]]:
    """The v2 messages of one window's rows: the whole-log writer's own block formatter
    (:func:`pipeline.logformat.mcap_v2._block_messages`, texts in bulk), sequences and value ranges carried."""
    from pipeline.logformat.derived import DERIVED_DECIMALS
    from pipeline.logformat.mcap_v2 import _block_messages

    time = frame.index.to_numpy(dtype=float)
    stamps = np.rint(time * 1e9).astype(np.int64) + np.int64(start_ns)
    values = np.column_stack([frame[c].to_numpy(dtype=float) for c in names])
    values = np.where(np.isfinite(values), values, np.nan)
    units = [CHANNELS[name].unit for name in names]
    for cid, stamp, seq, payload in _block_messages(time, values, stamps, units, DERIVED_DECIMALS.get, sequence,
                                                    per_message, stats):
        yield cid, int(stamp), seq, payload


def write_derived_mcap_windows(path: str | os.PathLike, names: list[str], frames: Iterable[pd.DataFrame],
                               metadata: dict[str, Any]) -> None:
    """derived.mcap of the ``names`` columns of ``frames`` (consecutive windows, index = time [s])."""
    from pipeline.logformat.derived import DERIVED_DECIMALS, DERIVED_PREFIX, DERIVED_ZSTD_LEVEL, _flat_record
    from pipeline.logformat.layout import FORMAT_RECORD, MCAP_PROFILE, RIG_RECORD, mcap_library
    from pipeline.logformat.layout import start_time_ns
    from pipeline.logformat.inspect_stats import stats_attachment
    from pipeline.logformat.mcap_records import write_chunked_mcap
    from pipeline.logformat.mcap_v2 import DEFAULT_SAMPLES_PER_MESSAGE, _schemas_and_channels

    record, json_keys = _flat_record(metadata)
    fmt = {"format": "pipeline-derived-mcap", "format_version": "2", "json_keys": json.dumps(json_keys),
           "topic_prefix": DERIVED_PREFIX, "decimals": json.dumps(DERIVED_DECIMALS, sort_keys=True)}
    schemas, channels = _schemas_and_channels(names, DERIVED_PREFIX)  # the whole-log writer's own
    start_ns = start_time_ns(metadata)
    sequence = [0] * len(names)
    stats: list[dict[str, Any]] = [{"samples": 0, "min": None, "max": None} for _ in names]

    def messages() -> Iterator[tuple[int, int, int, bytes]]:
        for frame in frames:
            yield from _window_messages(frame, names, start_ns, sequence, DEFAULT_SAMPLES_PER_MESSAGE, stats)

    def attachment(crcs: list[int]) -> tuple[str, str, bytes]:  # after the last window: the ranges are complete
        return stats_attachment({c.topic: stats[j] for j, c in enumerate(channels)})(crcs)

    with open(path, "wb") as stream:  # inside the run's temporary folder: installed atomically after
        write_chunked_mcap(stream, library=mcap_library(2), profile=MCAP_PROFILE,
                           metadata=[(RIG_RECORD, record), (FORMAT_RECORD, fmt)], schemas=schemas,
                           channels=channels, messages=messages(), compression="zstd", level=DERIVED_ZSTD_LEVEL,
                           chunk_size=1 << 20, attachment=attachment)


__all__ = ["ParquetRows", "write_derived_mcap_windows"]
