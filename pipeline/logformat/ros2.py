"""A canonical log as a ROS 2 bag (``rosbags`` writer): what a ROS-based rig would record.

Layout (readable with no rig config, by REP 103's SI convention):

- one topic per channel, ``"/" + name`` (``/position``, ``/truth/pressure_a``);
- absolute pressures (unit Pa) as ``sensor_msgs/msg/FluidPressure`` (the
  type says Pascals; ``variance`` 0 = unknown), every other channel as
  ``std_msgs/msg/Float64`` in its SI unit;
- the FluidPressure ``header.stamp`` and every message's log time are
  ``metadata["start_time_ns"]`` (0 when absent) + t, to the nanosecond;
- ``Log.metadata`` (JSON), ``warnings`` and ``completeness`` in
  ``metadata.yaml``'s ``custom_data`` (``pipeline.metadata``,
  ``pipeline.warnings``, ``pipeline.completeness``);
- storage ``mcap`` (default; ``compression="zstd"`` compresses the chunks)
  or ``sqlite3`` (``.db3``; ``compression="zstd"`` compresses each message,
  rosbag2's ``message`` mode).

NaN samples are not written (a channel without a sample at an instant).  The
bag folder is written next to the target and renamed into place (atomic).
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from pipeline.errors import BadInputError
from pipeline.log import CHANNELS, Log
from pipeline.logformat.layout import checked_columns, checked_log_fields, checked_metadata, checked_time, \
    checked_values, start_time_ns

__all__ = ["write_ros2_bag"]

FLUID_PRESSURE = "sensor_msgs/msg/FluidPressure"
FLOAT64 = "std_msgs/msg/Float64"
# What the ingest stage adds to a Log it read: describes that file, not the experiment.
_INGEST_KEYS = {"channels", "source_file", "sha256", "source_format", "config_file", "kept_ranges", "lost_ranges",
                "ignored_sources", "dropped_sources", "time_origin_ns"}


def write_ros2_bag(log: Log, path: str | os.PathLike[str], *, storage: str = "mcap",
                   compression: str = "none") -> Path:
    """Write ``log`` as a ROS 2 bag folder at ``path`` (replaced if it exists); returns ``path``."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
    from rosbags.typesys import Stores, get_typestore

    plugins = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3, "db3": StoragePlugin.SQLITE3}
    if storage not in plugins:
        raise BadInputError(f"ROS 2 bag storage {storage!r}: choose mcap or sqlite3")
    if compression not in ("none", "zstd"):
        raise BadInputError(f"ROS 2 bag compression {compression!r}: choose none or zstd")
    columns = checked_columns(log)
    time = checked_time(log)
    values = checked_values(log, columns)
    metadata = checked_metadata({k: v for k, v in log.metadata.items() if k not in _INGEST_KEYS})
    warnings, completeness = checked_log_fields(log)
    start = start_time_ns(metadata)
    stamps = np.rint(time * 1e9).astype(np.int64) + np.int64(start)
    store = get_typestore(Stores.ROS2_HUMBLE)
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=target.parent))
    bag = work / target.name
    try:
        writer = Writer(bag, version=9, storage_plugin=plugins[storage])
        if compression == "zstd":
            mode = CompressionMode.STORAGE if storage == "mcap" else CompressionMode.MESSAGE
            writer.set_compression(mode, CompressionFormat.ZSTD)
        writer.set_custom_data("pipeline.metadata", json.dumps(metadata, sort_keys=True))
        writer.set_custom_data("pipeline.warnings", json.dumps(list(warnings)))
        writer.set_custom_data("pipeline.completeness", completeness)
        with writer:
            _write_messages(writer, store, columns, values, stamps)
        if target.exists():
            shutil.rmtree(target) if target.is_dir() else target.unlink()
        os.replace(bag, target)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return target


def _write_messages(writer, store, columns: list[str], values: np.ndarray, stamps: np.ndarray) -> None:
    fluid = store.types[FLUID_PRESSURE]
    header = store.types["std_msgs/msg/Header"]
    stamp_type = store.types["builtin_interfaces/msg/Time"]
    number = store.types[FLOAT64]
    conns = []
    for name in columns:
        kind = FLUID_PRESSURE if CHANNELS[name].unit == "Pa" else FLOAT64
        conns.append((writer.add_connection("/" + name, kind, typestore=store), kind))
    # rows in time order, channels in column order: what a recorder writes
    for row in range(stamps.size):
        ns = int(stamps[row])
        for col, (conn, kind) in enumerate(conns):
            value = float(values[row, col])
            if value != value:  # NaN: no sample
                continue
            if kind == FLUID_PRESSURE:
                msg = fluid(header=header(stamp=stamp_type(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000),
                                          frame_id="rig"), fluid_pressure=value, variance=0.0)
            else:
                msg = number(data=value)
            writer.write(conn, ns, store.serialize_cdr(msg, kind))
