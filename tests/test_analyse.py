"""The run split: ``analyse(log, rig, options)`` in memory, ``write_outputs``, one ``RunOptions``."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from pipeline.analyse import Analysis, analyse
from pipeline.errors import EXIT_BAD_INPUT, PipelineError
from pipeline.options import RunOptions
from pipeline.run import SUMMARY_NAME, load_rig_for, read_input, run_log, write_outputs
from pipeline.summary_schema import validate_summary

DATASETS = Path(__file__).resolve().parents[1] / "datasets"
LOG = DATASETS / "pneu_sine_2hz_sensors.mcap"


def _stable(summary: dict) -> dict:
    """The summary without wall-clock figures (timings, and the observers' samples per second)."""
    s = json.loads(json.dumps(summary))
    s.pop("timings")
    s["metrics"].get("observer_inputs", {}).pop("samples_per_second", None)
    return s


def test_analyse_in_memory_then_write_equals_run_log(tmp_path):
    opts = RunOptions(observers=("energy", "force_error"), report=False)
    log = read_input(LOG)
    rig, info = load_rig_for(log, None)
    analysis = analyse(log, rig, opts, rig_info=info, source=LOG)
    assert isinstance(analysis, Analysis)
    assert not (tmp_path / "a").exists()  # nothing written yet
    assert "observer/energy/pressure_a" in analysis.frame().columns
    assert analysis.frame().shape[0] == analysis.log.data.shape[0]
    written = write_outputs(analysis, tmp_path / "a")
    direct = run_log(LOG, tmp_path / "b", opts)
    by_name = run_log(LOG, tmp_path / "c", observers=("energy", "force_error"), report=False)
    validate_summary(written.summary)
    assert json.loads((tmp_path / "a" / SUMMARY_NAME).read_text()) == written.summary
    assert _stable(written.summary) == _stable(direct.summary) == _stable(by_name.summary)
    assert written.status == direct.status == analysis.status


def test_options_are_checked_before_any_work(tmp_path):
    for bad in ({"derivatives": "analog"}, {"valve_source": "x"}, {"observers": ("kalman9",)},
                {"ukf_max_samples": -1}, {"derivative_method": "spline"}, {"settle": float("nan")},
                {"chunk_seconds": 0.0}, {"no_such_option": 1}):
        with pytest.raises(PipelineError) as info:
            run_log(tmp_path / "missing.mcap", tmp_path / "out", **bad)
        assert info.value.exit_code == EXIT_BAD_INPUT
        assert "missing" not in str(info.value)  # rejected as an option, not as a missing file


def test_options_replace_and_summary_record():
    base = RunOptions(report=False, settle=0.5)
    opts = RunOptions.from_kwargs(base, settle=1.0)
    assert opts.report is False and opts.settle == 1.0 and base.settle == 0.5
    record = opts.summary_record()
    assert set(record) == {"derivatives", "initial_pressure", "valve_source", "observers", "ukf_max_samples",
                           "derivative_method", "settle", "differentiator_cutoff", "partner", "params"}
