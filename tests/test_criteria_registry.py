"""The criteria registry (issue 14 item 2) and the honest verdicts of issue 10."""

from __future__ import annotations

import json
from pathlib import Path

from pipeline.criteria import (INPUTS, OBSERVER_CRITERIA, REGISTRY, CriteriaConfig, evaluate, load_criteria,
                               run_verdict, unchecked_reasons)
from pipeline.log import CHANNELS, Log
from test_run_criteria import CTX_2HZ, _by_name, _pneumatic_metrics


def test_every_criterion_is_one_registered_function_with_its_inputs():
    names = set(REGISTRY) | set(OBSERVER_CRITERIA)
    from pipeline.criteria import CRITERIA

    assert names == set(CRITERIA) == set(INPUTS)
    for channels in INPUTS.values():
        assert all(c.format(ch="a") in CHANNELS for c in channels)


def test_implausible_input_skips_the_dependent_criteria_only():
    ctx = dict(CTX_2HZ, implausible={"pressure_a": "1 sample(s) |value| > 1e+12 at t = 3.000 s"})
    entries = _by_name(evaluate(_pneumatic_metrics(), ctx, CriteriaConfig()))
    a = entries["observer_phase_delay/energy/a"]
    assert a["passed"] is None and a["implausible"] and "pressure_a: 1 sample(s)" in a["reason"]
    assert entries["observer_error_band/energy/b"]["passed"] is True  # chamber B does not read pressure_a
    assert entries["tracking_indistinguishable"]["passed"] is True
    # a failure elsewhere still fails the run; without it the implausible skip makes it unchecked, not passed
    assert run_verdict([e for e in entries.values() if e["passed"] is not False]) == "unchecked"


def test_verdicts():
    assert run_verdict([]) == "unchecked" and unchecked_reasons([])[0].startswith("no criterion applies")
    ok = {"name": "x", "passed": True}
    skipped = {"name": "y", "passed": None, "reason": "no data"}
    assert run_verdict([ok, skipped]) == "passed"
    assert run_verdict([skipped]) == "unchecked" and unchecked_reasons([ok, skipped]) == ["y: no data"]
    assert run_verdict([ok, {"name": "z", "passed": False}]) == "failed"


def test_phase_delay_needs_a_fine_enough_grid():
    entries = _by_name(evaluate(_pneumatic_metrics(), dict(CTX_2HZ, sample_time=0.01), CriteriaConfig()))
    lag = entries["observer_phase_delay/energy/a"]
    assert lag["passed"] is None and "sample time 10 ms is coarser than the 2 ms" in lag["reason"]


def test_non_servo_criteria_apply_only_when_given():
    metrics = {"leak_down": {"time_constant": 30.0, "channel": "pressure_a"},
               "friction": {"parameters": {"coulomb_friction": 13.6}}}
    assert evaluate(metrics, {"rig_kind": "pneumatic", "kind": ""}, CriteriaConfig()) == []
    crit = load_criteria({"criteria": {"leak_time_constant_min": "40 s", "friction_coulomb_max": "15 N"}})
    entries = _by_name(evaluate(metrics, {"rig_kind": "pneumatic", "kind": ""}, crit))
    assert entries["leak_time_constant"]["passed"] is False and entries["friction_coulomb"]["passed"] is True


def test_rig_template_usable_with_params():
    import pandas as pd

    from pipeline.physics.rig_template import template_path
    from pipeline.run import load_rig_for

    log = Log(pd.DataFrame({"position": [0.0]}, index=pd.Index([0.0], name="time")), {"rig": "lab_cylinder"})
    rig, info = load_rig_for(log, template_path("chemofluidic"))
    assert rig.name == "my_chemofluidic_rig" and info["from"] == "params" and info["kind"] == "chemofluidic"
    assert info["log_rig"] == "lab_cylinder"
