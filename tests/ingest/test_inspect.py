"""inspect_log / format_inspection: channels, units, rates, duration, gaps, completeness, metadata."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pandas as pd
import pytest

from pipeline.ingest.errors import CsvFormatError
from pipeline.ingest.inspect import format_inspection, inspect_log
from pipeline.log import Log
from pipeline.logformat import write_mcap



def _csv(tmp_path):
    # position at 1 kHz for 2 s with a 0.1 s hole at 1.0 s; pressure_a in psig at 100 Hz
    lines = ["# meta.rig: \"festo_slt20\"", "# meta.experiment: \"inspect_test\"", "time [ms],position [mm],pressure_a [psig]"]
    for k in range(2001):
        pos = "" if 1000 < k < 1100 else f"{k * 0.01!r}"
        pa = "50" if k % 10 == 0 else ""
        if pos or pa:
            lines.append(f"{k},{pos},{pa}")
    path = tmp_path / "insp.csv"
    path.write_text("\n".join(lines) + "\n")
    return path


def test_inspection_dict(tmp_path):
    path = _csv(tmp_path)
    d = inspect_log(path)
    json.dumps(d, allow_nan=False)  # --json must work: no NaN, only plain types
    assert d["file"] == str(path) and d["format"] == "csv" and d["size_bytes"] == path.stat().st_size
    assert d["sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
    assert d["completeness"] == "complete"
    assert d["duration"] == pytest.approx(2.0) and d["start"] == 0.0 and d["end"] == pytest.approx(2.0)
    pos, pa = d["channels"]["position"], d["channels"]["pressure_a"]
    assert pos["unit"] == "m" and pos["source_unit"] == "mm" and pos["samples"] == 2001 - 99
    assert pos["rate_hz"] == pytest.approx(1000.0) and pos["regular"] is True
    assert pos["n_gaps"] == 1 and pos["gaps"][0] == pytest.approx([1.0, 1.1])
    assert pos["min"] == 0.0 and pos["max"] == pytest.approx(0.02)
    assert pa["unit"] == "Pa" and pa["source_unit"] == "psig" and pa["gauge"] is True
    assert pa["rate_hz"] == pytest.approx(100.0) and pa["samples"] == 201
    assert pa["min"] == pytest.approx(50 * 4.4482216152605 / 0.0254**2 + 101325.0, rel=1e-12)
    assert set(d["gaps"]) == {"position"}
    assert d["metadata"]["rig"] == "festo_slt20" and d["metadata"]["experiment"] == "inspect_test"
    assert "channels" not in d["metadata"] and "sha256" not in d["metadata"]
    assert any("different rates" in w for w in d["warnings"])


def test_format_inspection_text(tmp_path):
    d = inspect_log(_csv(tmp_path))
    text = format_inspection(d)
    for fragment in (
        "insp.csv", "csv", d["sha256"], "completeness  complete", "duration      2 s", "position", "pressure_a",
        "1000 Hz", "100 Hz", "[mm]", "[psig]", "gauge", "gaps", "position: 1 .. 1.1 s", "rig: festo_slt20",
        "different rates",
    ):
        assert fragment in text, fragment


def test_inspect_native_mcap(tmp_path):
    t = np.arange(500) / 500.0
    frame = pd.DataFrame({"position": np.sin(t), "pressure_b": 2e5 + t}, index=pd.Index(t, name="time"))
    path = write_mcap(Log(frame, {"rig": "ch4_centralized"}), tmp_path / "x.mcap")
    d = inspect_log(path)
    assert d["format"] == "mcap" and d["time_points"] == 500
    assert d["channels"]["position"]["source"] == "/position" and d["channels"]["pressure_b"]["unit"] == "Pa"
    assert d["channels"]["position"]["rate_hz"] == pytest.approx(500.0, rel=1e-6)
    assert "ch4_centralized" in format_inspection(d)


def test_inspect_raises_the_documented_error(tmp_path):
    path = tmp_path / "bad.csv"
    path.write_text("time [s],position [m]\n0,1\n1,2,3\n")
    with pytest.raises(CsvFormatError, match="line 3"):
        inspect_log(path)
