"""`--observer-chamber ours`: checked before any work, the same in run and batch, absent from default outputs."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pipeline.errors import BadInputError
from pipeline.observe.valve_input import packaged_valve_model_path
from pipeline.options import RunOptions

LOG = "datasets/pneu_sine_2hz_sensors.mcap"


def test_option_checks():
    with pytest.raises(BadInputError, match="observer_chamber must be one of"):
        RunOptions(observer_chamber="polytropic").check()
    with pytest.raises(BadInputError, match="needs valve_source='identified'"):
        RunOptions(observer_chamber="ours").check()
    with pytest.raises(BadInputError, match="no \\[chamber_model\\] table"):
        RunOptions(valve_source="identified", observer_chamber="ours",
                   valve_model=packaged_valve_model_path("festo_slt20")).check()
    RunOptions(valve_source="identified", observer_chamber="ours").check()
    assert "observer_chamber" not in RunOptions().summary_record()
    assert RunOptions(valve_source="identified", observer_chamber="ours").summary_record()["observer_chamber"] == "ours"


def test_cli_run_with_a_valve_file_without_chamber_table_exits_2(tmp_path, capsys):
    from pipeline.cli import main

    out = tmp_path / "out"
    code = main(["run", LOG, "-o", str(out), "--valve-source", "identified", "--observer-chamber", "ours",
                 "--valve-model", str(packaged_valve_model_path("festo_slt20")), "--no-report"])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "valve_model_festo_slt20.toml: no [chamber_model] table" in err[0]
    assert not (out / "summary.json").exists()


def test_batch_takes_the_option_and_fingerprints_it_only_when_ours(tmp_path):
    from pipeline.batch import BatchOptions
    from pipeline.batch.errors import BatchOptionsError
    from pipeline.batch.incremental import fingerprint
    from pipeline.batch.one_log import _run_log_kwargs
    from pipeline.cli import build_parser

    with pytest.raises(BatchOptionsError, match="needs valve_source='identified'"):
        BatchOptions(observer_chamber="ours").check()
    ours = BatchOptions(valve_source="identified", observer_chamber="ours")
    ours.check()
    assert _run_log_kwargs(ours.run_options())["observer_chamber"] == "ours"
    log = tmp_path / "run.mcap"
    log.write_bytes(b"")
    assert "observer_chamber" not in fingerprint(log, "0" * 64, BatchOptions().run_options())["options"]
    assert fingerprint(log, "0" * 64, ours.run_options())["options"]["observer_chamber"] == "ours"
    args = build_parser().parse_args(["batch", "logs", "-o", "out", "--valve-source", "identified",
                                      "--observer-chamber", "ours"])
    assert args.observer_chamber == "ours"


def test_run_observers_with_our_chamber_feeds_energy_and_force_error():
    from pipeline.condition import condition
    from pipeline.ingest import read_log
    from pipeline.observe.audit import observer_error_after_convergence
    from pipeline.observe.offline import run_observers
    from pipeline.physics.params import load_rig

    log = read_log(LOG)
    log = condition(dataclasses.replace(log, data=log.data.iloc[:3000].reset_index(drop=True)))
    rig = load_rig("festo_slt20")
    with pytest.raises(BadInputError, match="needs valve_source='identified'"):
        run_observers(log, rig, observers=("energy",), observer_chamber="ours")
    ours = run_observers(log, rig, observers=("energy", "force_error"), valve_source="identified",
                         observer_chamber="ours")
    theirs = run_observers(log, rig, observers=("energy", "force_error"), valve_source="identified")
    assert ours.inputs["chamber_model"]["source"].startswith("packaged valve_chamber_model_festo_slt20")
    assert "chamber_model" not in theirs.inputs
    for name in ("energy", "force_error"):
        worst = {}
        for label, run in (("ours", ours), ("theirs", theirs)):
            pa, pb = run.estimates[name]
            worst[label] = max(observer_error_after_convergence(log.time, est, log.channel(f"pressure_{c}"))
                               ["max_error"] for est, c in ((pa, "a"), (pb, "b")))
        assert worst["ours"] < worst["theirs"], (name, worst)
    chemo = load_rig("ch4_centralized")
    skipped = run_observers(log, chemo, observers=("energy",), valve_source="identified", observer_chamber="ours")
    assert "pressure_reservoir" in skipped.skipped["energy"]  # ours runs on Ch. IV rigs too: a Ch. IV log is needed
    assert np.isfinite(ours.estimates["energy"][0]).all()
