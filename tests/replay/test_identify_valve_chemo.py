"""Ch. IV (chemofluidic) valve model: planted spool loop and C_d(opening) recovered within 5 % from logs only."""

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from pipeline.log import Log
from pipeline.observe.valve_input import (ValveModel, discharge_coefficient_of_opening, observer_valve_area,
                                          packaged_valve_model_path, read_valve_model, second_order_spool)
from pipeline.physics.params import load_rig
from pipeline.replay.identify_valve import ValveFit, fit_spool_dynamics, write_valve_model
from pipeline.replay.identify_valve_chemo import identify_valve_model_chemofluidic

RIG = load_rig("ch4_centralized")
DT = 1e-3
DATASETS = Path(__file__).resolve().parents[2] / "datasets"
#: The planted fall-off of the emulated logs: C_e(f) = C_avg (1 - d e^{-f/s}) / norm (the truth's law).
DROP, SCALE = 0.8, 0.1


def _planted_peak() -> float:
    norm = 1.0 - DROP * SCALE * (1.0 - math.exp(-1.0 / SCALE))
    return RIG.valve.discharge_coefficient / norm


def test_ch4_law_and_series_tube_closed_form():
    """C_peak (1 - d e^{-f/s}) f A_max, then two orifices in series e A_t / sqrt(e^2 + A_t^2), over C_nom."""
    a_max, c_nom = RIG.valve.max_area, RIG.valve.discharge_coefficient
    model = ValveModel(0.0, 0.42, 0.05, cd_drop=0.4, tube_fraction=0.6)
    area = np.array([-0.3, 0.0, 0.01, 0.05, 0.7]) * a_max
    e = 0.42 * (1 - 0.4 * np.exp(-np.abs(area) / (0.05 * a_max))) * np.abs(area)
    tube = 0.6 * a_max
    expected = np.sign(area) * e * tube / np.sqrt(e * e + tube * tube) / c_nom
    np.testing.assert_allclose(observer_valve_area(area, RIG, model), expected, rtol=1e-13, atol=0.0)
    # depth 1 is the Ch. III law exactly (bit for bit: the shipped Ch. III results do not move)
    f = np.linspace(0, 1, 11) * a_max
    assert np.array_equal(discharge_coefficient_of_opening(f, 0.7, 0.1 * a_max, 1.0),
                          0.7 * -np.expm1(-f / (0.1 * a_max)))


def test_planted_spool_loop_recovered_within_5_percent_on_a_ch4_command():
    """The Ch. IV spool's command range (1.5 mm stroke, 0.65 mm / 100 Hz dither) through a planted 25 Hz / 0.7 loop."""
    rng = np.random.default_rng(4)
    t = np.arange(0.0, 6.0, DT)
    command = (6e-4 * np.sin(2 * np.pi * 0.5 * t) + 6.5e-4 * np.sin(2 * np.pi * 100 * t)
               + 3e-4 * rng.standard_normal(t.size))
    measured = second_order_spool(np.clip(command, -RIG.valve.max_spool, RIG.valve.max_spool), 25.0, 0.7, DT)
    measured = np.round((measured + 2e-6 * rng.standard_normal(t.size)) / (4e-3 / 2**16)) * (4e-3 / 2**16)
    bandwidth, damping = fit_spool_dynamics(command, measured, DT, RIG.valve.max_spool, start=(25.0, 0.7))
    assert bandwidth == pytest.approx(25.0, rel=0.05) and damping == pytest.approx(0.7, rel=0.05)


def _logs_only(log: Log) -> Log:
    """The log without the emulator's truth channels and hidden effect sizes (what a rig would record)."""
    data = log.data.drop(columns=[c for c in log.data.columns if c.startswith(("truth/", "estimate/"))])
    metadata = {k: v for k, v in log.metadata.items() if k not in ("truth_effects", "truth_rig")}
    return dataclasses.replace(log, data=data, metadata=metadata)


@pytest.fixture(scope="module")
def planted_logs():
    """Emulated Ch. IV 0.5 Hz and 2 Hz sine, sensors, 6 s: planted C_e fall-off (d 0.8, s 0.1) with the 25 Hz
    PID spool loop and dither on; eq. (44) walls, no leaks, tube loss or scatter (what the observer model has)."""
    from pipeline.emulate import chemofluidic as ch

    effects = dataclasses.replace(ch.ChemofluidicTruthEffects(), reservoir_wall_heat_capacity=0.0,
                                  chamber_wall_heat_capacity=0.0, chamber_leak_area=0.0, reservoir_leak_area=0.0,
                                  tube_loss_area=0.0, valve_cd_scatter=0.0, spool_cd_drop=DROP,
                                  spool_cd_scale=SCALE)
    by_name = {e.name: e for e in ch.EXPERIMENTS}
    return [ch.simulate(dataclasses.replace(by_name[n], duration=6.0), effects)
            for n in ("chemo_sine_0p5hz_sensors", "chemo_sine_2hz_sensors")]


def test_planted_cd_opening_recovered_within_5_percent_from_the_logs_alone(planted_logs):
    logs = [_logs_only(log) for log in planted_logs]
    assert not any(c.startswith("truth/") for c in logs[0].data.columns)
    fit = identify_valve_model_chemofluidic(logs, RIG, ["slow", "fast"])
    m = fit.model
    assert m.cd_peak == pytest.approx(_planted_peak(), rel=0.05)
    assert m.cd_drop == pytest.approx(DROP, rel=0.05)
    assert m.falloff_fraction == pytest.approx(SCALE, rel=0.05)
    assert m.tube_fraction == 0.0 and not fit.warnings
    # the emulator's PID loop is not a 2nd-order loop: what the fit finds is reported, near the text's 25 Hz
    assert 20.0 < m.spool_bandwidth_hz < 40.0
    assert all(row["replay_rms_pa"] < 5e3 for row in fit.runs.values())


def test_identified_opening_makes_the_observer_better_on_the_planted_log(planted_logs):
    """Eq. (22) started at the chambers' pressure: the identified C_d(opening) beats the rig's constant C_e."""
    from pipeline.condition import condition
    from pipeline.observe.offline import run_observers

    fit = identify_valve_model_chemofluidic([_logs_only(planted_logs[0])], RIG)
    log = condition(planted_logs[0])
    start = (float(log.channel("truth/pressure_a")[0]), float(log.channel("truth/pressure_b")[0]))
    rms = {}
    for source in ("auto", "identified"):
        run = run_observers(log, RIG, observers=("energy",), valve_source=source, valve_model=fit.model,
                            initial_pressure=start)
        pa, pb = run.estimates["energy"]
        rms[source] = math.sqrt(np.mean(np.r_[pa - log.channel("truth/pressure_a"),
                                              pb - log.channel("truth/pressure_b")] ** 2))
    assert "spool_to_area(spool_position)" in run.inputs["sources"]["valve_area"]
    assert rms["identified"] < 0.5 * rms["auto"]


def test_ch4_valve_model_file_round_trip(tmp_path):
    fit = ValveFit(ValveModel(0.0, 0.41, 0.07, spool_bandwidth_hz=30.0, spool_damping=0.8, cd_drop=0.4,
                              tube_fraction=0.6), "ch4_centralized", runs={"r": {"replay_rms_pa": 1.0}})
    m = read_valve_model(write_valve_model(fit, tmp_path / "v.toml", "r"))
    assert (m.cd_peak, m.falloff_fraction, m.cd_drop, m.tube_fraction) == (0.41, 0.07, 0.4, 0.6)
    (tmp_path / "bad.toml").write_text("[valve_model]\nspool_lag = 0\ncd_peak = 0.4\nfalloff_fraction = 0.1\n"
                                       "cd_drop = 1.5\n")
    from pipeline.errors import BadInputError

    with pytest.raises(BadInputError, match="cd_drop"):
        read_valve_model(tmp_path / "bad.toml")


def test_packaged_ch4_model_and_a_shipped_ch4_log_through_run(tmp_path):
    """The packaged Ch. IV file is the rig's constant C_e seen by the shipped runs; run uses it on a Ch. IV log."""
    import json

    from pipeline.run import run_log

    m = read_valve_model(packaged_valve_model_path("ch4_centralized"))
    assert m.cd_peak == pytest.approx(RIG.valve.discharge_coefficient, rel=0.02)
    run_log(DATASETS / "chemo_sine_2hz_sensors.mcap", tmp_path / "out", valve_source="identified", report=False,
            ukf_max_samples=0)
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert "valve_model_ch4_centralized.toml" in json.dumps(summary)
    assert summary["metrics"]["observers"]["energy"]["a"]["measured"]["after_convergence"]["max_negative"] is not None
