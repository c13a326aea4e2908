"""The emulator's ROS 2 bag (pipeline.logformat.ros2) gives the same audit as its native MCAP."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.emulate.catalogue import simulate
from pipeline.ingest import read_log
from pipeline.logformat import write_mcap
from pipeline.logformat.ros2 import write_ros2_bag
from pipeline.run import run_log

#: Summary sections that describe the file read (name, size, format, sha256) or the wall clock: expected to differ.
FILE_SECTIONS = (".source.", ".timings.")


def _diff(a, b, path="", out=None):
    out = [] if out is None else out
    if isinstance(a, dict) and isinstance(b, dict):
        for key in sorted(set(a) | set(b)):
            if key not in a or key not in b:
                out.append(f"{path}.{key} (only in one)")
            else:
                _diff(a[key], b[key], f"{path}.{key}", out)
    elif isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for k, (x, y) in enumerate(zip(a, b)):
            _diff(x, y, f"{path}[{k}]", out)
    elif isinstance(a, float) and isinstance(b, float):
        if not (a == b or (math.isnan(a) and math.isnan(b)) or math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12)):
            out.append(f"{path}: {a!r} != {b!r}")
    elif a != b:
        out.append(f"{path}: {a!r} != {b!r}")
    return out


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_the_ros2_bag_reads_back_as_the_native_log(tmp_path, storage):
    log = simulate("ch2_cyl_1in_exhaust")
    native = write_mcap(log, tmp_path / "native.mcap")
    bag = write_ros2_bag(log, tmp_path / "bag", storage=storage, compression="zstd")
    a, b = read_log(native), read_log(bag)
    assert list(a.data.columns) == list(b.data.columns)
    assert np.array_equal(a.time, b.time)
    assert np.array_equal(a.data.to_numpy(), b.data.to_numpy(), equal_nan=True)
    for key in ("rig", "experiment", "mode", "seed"):
        assert a.metadata.get(key) == b.metadata.get(key)


def test_run_on_the_ros2_bag_equals_run_on_the_native_log(tmp_path):
    log = simulate("ch2_cyl_1in_exhaust")
    native = write_mcap(log, tmp_path / "native.mcap")
    bag = write_ros2_bag(log, tmp_path / "bag")
    ra = run_log(native, tmp_path / "out_native", report=False, write_mcap=False)
    rb = run_log(bag, tmp_path / "out_bag", report=False, write_mcap=False)
    assert ra.status == rb.status
    # rosbags' MCAP writer stores no CRCs, and the reader says so: the one warning of the file itself
    crc = [w for w in rb.summary["warnings"] if "CRC" in w]
    assert crc and ra.summary["warnings"] == [w for w in rb.summary["warnings"] if "CRC" not in w]
    rb.summary["warnings"] = ra.summary["warnings"]
    every = _diff(ra.summary, rb.summary)
    differences = [d for d in every if not d.startswith(FILE_SECTIONS)]
    assert differences == [], differences
    assert any(d.startswith(".source.sha256") for d in every)  # the files differ, and only the file keys say so
