"""One log-kind decision (pipeline.kinds): metadata first, else inferred from the channels, used by run."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from pipeline.kinds import KNOWN_KINDS, infer_kind, is_servo, log_kind
from pipeline.log import Log
from pipeline.logformat import read_mcap_native, write_mcap
from pipeline.physics.params import load_rig

DATASETS = Path(__file__).resolve().parents[1] / "datasets"
#: One shipped log of every kind (the held and the moving cylinder both).
SHIPPED = ["ch2_water_calibration", "ch2_vessel_open_1s", "ch2_cyl_4in_pulses", "ch2_cyl_variable_stroke",
           "pneu_sine_2hz_sensors", "pneu_sine_0p5hz_observer", "chemo_sine_1hz_sensors", "chemo_sine_1hz_observer"]


@pytest.mark.parametrize("name", SHIPPED)
def test_inferred_kind_of_shipped_logs_is_their_metadata_kind(name):
    log = read_mcap_native(DATASETS / f"{name}.mcap")
    kind = log.metadata["kind"]
    assert kind in KNOWN_KINDS
    bare = Log(log.data, {k: v for k, v in log.metadata.items() if k != "kind"})
    assert infer_kind(bare, load_rig(log.metadata["rig"])) == kind
    assert infer_kind(bare) == kind  # without a rig too (the reservoir channel tells Ch. IV)


def test_metadata_wins_and_inference_is_noted():
    log = read_mcap_native(DATASETS / "ch2_vessel_open_1s.mcap")
    notes: list[str] = []
    assert log_kind(log, None, notes) == "fixed_vessel" and notes == []
    bare = Log(log.data, {"rig": "ch2_vessel"})
    assert log_kind(bare, None, notes) == "fixed_vessel" and "no 'kind'" in notes[0]
    assert log_kind(Log(log.data[["pressure_tank"]], {}), None, notes) == ""
    assert "fit no known kind" in notes[-1]
    assert is_servo("pneumatic_servo") and is_servo("chemofluidic_servo")
    assert not is_servo("fixed_vessel") and not is_servo("") and not is_servo(None)


def test_a_log_without_kind_is_replayed_and_judged(tmp_path):
    """Before pipeline.kinds a servo log without `kind` was observed but silently not replayed."""
    from pipeline.run import run_log

    log = read_mcap_native(DATASETS / "pneu_sine_2hz_sensors.mcap")
    short = log.data.loc[log.data.index <= log.time[0] + 2.0]
    path = write_mcap(Log(short, {k: v for k, v in log.metadata.items() if k != "kind"}), tmp_path / "bare.mcap")
    run_log(path, tmp_path / "out", report=False, write_mcap=False)
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["experiment"]["kind"] == "pneumatic_servo"
    assert any("no 'kind'" in w for w in summary["warnings"])
    assert "replay/pressure_a" in summary["metrics"]["replay"]
    assert any(c["name"].startswith("observer_error_band/") for c in summary["criteria"])


def test_one_spelling_of_the_derivative_source_and_one_valve_source_default():
    """run's derivatives="estimated" and identify's velocity="estimate" name the same thing; both accepted."""
    import inspect

    from pipeline.observe.offline import DEFAULT_VALVE_SOURCE, observer_inputs, run_observers
    from pipeline.replay.identify import identify
    from pipeline.replay.identify.inputs import _motion
    from pipeline.replay.models import replay_log
    from pipeline.run import run_log

    log = read_mcap_native(DATASETS / "ch2_cyl_variable_stroke.mcap")
    v1, a1, _ = _motion(log, "estimate")
    v2, a2, _ = _motion(log, "estimated")
    assert (v1 == v2).all() and (a1 == a2).all()
    servo = read_mcap_native(DATASETS / "pneu_sine_2hz_sensors.mcap")
    rig = load_rig("festo_slt20")
    from pipeline.condition import condition

    cond = condition(Log(servo.data.iloc[:500], servo.metadata))
    a, b = observer_inputs(cond, rig, "estimate"), observer_inputs(cond, rig, "estimated")
    assert (a.velocity == b.velocity).all() and a.sources == b.sources
    from pipeline.options import RunOptions

    assert RunOptions().valve_source == DEFAULT_VALVE_SOURCE  # run_log takes its options from RunOptions
    for fn in (run_observers, observer_inputs, replay_log, identify):
        assert inspect.signature(fn).parameters["valve_source"].default == DEFAULT_VALVE_SOURCE, fn.__name__
