"""Seeded mutation fuzz of each lab-format reader: damaged copies of a valid file per reader (200, or 2,000).

Each case cuts, flips, overwrites or duplicates bytes of a file written by the
format's own library; reading it must give a Log or a documented
PipelineError (exit 2), never another exception.  The case number and the
mutation are in the failure message, so a failure replays.

``PIPELINE_FUZZ_CASES`` sets the cases per reader: 2,000 is the issue's fuzz
(minutes per reader here: the ROS and MDF libraries take 20-300 ms to open even a
tiny damaged file on a loaded 2-core machine); the default suite runs 200 per
reader to keep its runtime modest (the 2,000-case run: 7 passed in 33 min here,
``PIPELINE_FUZZ_CASES=2000 pytest tests/ingest/test_formats_fuzz.py``).
"""

from __future__ import annotations

import os
import shutil

import numpy as np
import pytest

from pipeline.errors import PipelineError
from pipeline.ingest import read_log
from tests.ingest import array_files as A
from tests.ingest import ros_files as R

CASES = int(os.environ.get("PIPELINE_FUZZ_CASES", "200"))


def _mutate(data: bytes, rng: np.random.Generator) -> tuple[bytes, str]:
    n = len(data)
    kind = int(rng.integers(5))
    buf = bytearray(data)
    if kind == 0:
        cut = int(rng.integers(1, n))
        return bytes(buf[:cut]), f"cut at {cut}"
    if kind == 1:
        where = rng.integers(0, n, size=int(rng.integers(1, 9)))
        for w in where:
            buf[int(w)] ^= 1 << int(rng.integers(8))
        return bytes(buf), f"bit flips at {sorted(int(w) for w in where)}"
    if kind == 2:
        a = int(rng.integers(0, n))
        m = int(rng.integers(1, 64))
        buf[a:a + m] = rng.integers(0, 256, size=len(buf[a:a + m]), dtype=np.uint8).tobytes()
        return bytes(buf), f"random bytes at {a}..{a + m}"
    if kind == 3:
        a = int(rng.integers(0, n))
        m = int(rng.integers(1, 256))
        return bytes(buf[:a] + buf[a:a + m] + buf[a:]), f"duplicated {a}..{a + m}"
    a = int(rng.integers(0, n))
    return bytes(buf[:a] + buf[a + int(rng.integers(1, 128)):]), f"deleted from {a}"


def _small_ros2(tmp, storage):
    bag = R.write_ros2(tmp / f"bag_{storage}", 40, storage=storage)
    return next(bag.glob("*.mcap" if storage == "mcap" else "*.db3"))


MAKERS = {
    "ros2.mcap": lambda tmp: _small_ros2(tmp, "mcap"),
    "ros2.db3": lambda tmp: _small_ros2(tmp, "sqlite3"),
    "ros1.bag": lambda tmp: R.write_ros1(tmp / "run.bag", 40),
    "v5.mat": lambda tmp: A.mat_v5(tmp / "v5.mat"),
    "v73.mat": lambda tmp: A.mat_v73(tmp / "v73.mat"),
    "run.tdms": lambda tmp: A.tdms(tmp / "run.tdms"),
    "run.mf4": lambda tmp: A.mdf(tmp / "run.mf4"),
}


@pytest.mark.slow
@pytest.mark.parametrize("name", list(MAKERS))
def test_damaged_files_give_a_log_or_a_documented_error(tmp_path, name):
    valid = MAKERS[name](tmp_path)
    data = valid.read_bytes()
    rng = np.random.default_rng(12_000 + len(name))
    target = tmp_path / f"case{valid.suffix}"
    outcomes = {"log": 0, "error": 0}
    for case in range(CASES):
        mutated, how = _mutate(data, rng)
        target.write_bytes(mutated)
        try:
            read_log(target)
            outcomes["log"] += 1
        except PipelineError as exc:
            assert str(target) in str(exc) or target.name in str(exc), (case, how, str(exc))
            outcomes["error"] += 1
        except Exception as exc:  # noqa: BLE001 - the point of the test
            shutil.copy(target, tmp_path / f"failing_{case}{valid.suffix}")
            pytest.fail(f"{name} case {case} ({how}): undocumented {type(exc).__name__}: {exc}")
    assert outcomes["error"] > 0
