"""A servo log recorded at 100 Hz (another lab's DAQ) runs end to end (issue 10, item 1).

The shipped 1 kHz ``pneu_sine_2hz_sensors`` log is decimated to 100 Hz (rig channels only,
no truth, no on-board estimate) and both go through ``run_log``.  At 100 Hz the analog
differentiator emulation and the phase-delay verdict are skipped with their reasons, and the
observers, integrated on the coarser grid, lose accuracy (a known limit: no sub-stepping yet).
"""

from __future__ import annotations

from pathlib import Path

from pipeline.criteria import ATMOSPHERE
from pipeline.ingest import read_log
from pipeline.log import Log
from pipeline.logformat import write_mcap
from pipeline.run import run_log

SHIPPED = Path(__file__).resolve().parents[2] / "datasets" / "pneu_sine_2hz_sensors.mcap"


def _rig_only(log: Log, step: int) -> Log:
    keep = [c for c in log.data.columns if not c.startswith(("truth/", "estimate/"))]
    md = {k: v for k, v in log.metadata.items() if k not in ("sha256", "source_file", "source_format")}
    md["sample_rate"] = float(md.get("sample_rate", 1000.0)) / step
    return Log(data=log.data.iloc[::step][keep], metadata=md)


def _band(summary: dict, chamber: str) -> tuple[float, float]:
    entry = next(c for c in summary["criteria"] if c["name"] == f"observer_error_band/energy/{chamber}")
    return tuple(entry["value"])


def test_a_100_hz_servo_log_runs_with_rate_dependent_steps_skipped(tmp_path):
    log = read_log(SHIPPED)
    for name, step in (("1khz", 1), ("100hz", 10)):
        write_mcap(_rig_only(log, step), tmp_path / f"{name}.mcap")
    fast = run_log(tmp_path / "1khz.mcap", tmp_path / "out_1khz", report=False, observers=("energy",)).summary
    slow = run_log(tmp_path / "100hz.mcap", tmp_path / "out_100hz", report=False, observers=("energy",)).summary

    assert slow["conditioning"]["resample"]["rate_hz"] == 100.0
    assert any("analog-differentiator emulation skipped" in w for w in slow["warnings"])
    phase = [c for c in slow["criteria"] if c["name"].startswith("observer_phase_delay/energy/")]
    assert phase and all(c["passed"] is None and "coarser than" in c.get("reason", "") for c in phase), phase
    # measured (2026-12-17): 1 kHz A [-0.47, +0.37] atm, B [-0.36, +0.35] atm; 100 Hz A [-1.27, +0.90] atm,
    # B [-1.13, +1.25] atm. The observers integrate on the log's own grid (no sub-stepping yet), so the
    # band widens at a tenth of the rate: this pins that known limit (docs/YOUR_OWN_RIG.md) both ways.
    for chamber in ("a", "b"):
        lo_f, hi_f = _band(fast, chamber)
        lo_s, hi_s = _band(slow, chamber)
        assert max(-lo_f, hi_f) < 0.6 * ATMOSPHERE, (chamber, lo_f, hi_f)
        assert 0.6 * ATMOSPHERE < max(-lo_s, hi_s) < 1.5 * ATMOSPHERE, (chamber, lo_s, hi_s)
