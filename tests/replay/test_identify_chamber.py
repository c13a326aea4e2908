"""Identification of our observer chamber model: planted h and leak areas recovered within 5 % (jointly with
C_d(opening)), on data of the model itself and on emulated logs; the file and the run option."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pipeline.errors import BadInputError
from pipeline.observe.chamber_model import ChamberModel, read_chamber_model, simulate_chamber_model
from pipeline.observe.valve_input import ValveModel, observer_valve_area, read_valve_model
from pipeline.physics.params import load_rig
from pipeline.replay.identify_chamber import (ChamberFit, fit_chamber_model_runs, identify_chamber_model,
                                              write_valve_chamber_model)
from pipeline.replay.identify_valve import ValveRun

RIG = load_rig("festo_slt20")
DT = 1e-3


def _synthetic_run(name, freq, seconds, valve, chamber, seed):
    """A motion with the valve swinging through null and dwelling shut (leaks alone act there)."""
    t = np.arange(0.0, seconds, DT)
    x = 0.075 + 0.035 * np.sin(2 * np.pi * freq * t)
    v = 0.035 * 2 * np.pi * freq * np.cos(2 * np.pi * freq * t)
    area = RIG.valve.max_area * 0.4 * np.sin(2 * np.pi * freq * t + 0.5)
    area[(t % (1.0 / freq)) > 0.8 / freq] = 0.0  # shut for a fifth of each period
    p0 = (4.0e5, 4.8e5)
    pa, pb, _, _ = simulate_chamber_model(t, x, v, observer_valve_area(area, RIG, valve), RIG.supply_pressure, RIG,
                                          chamber, initial_pressure=p0)
    noise = np.random.default_rng(seed).normal(0.0, 200.0, (2, t.size))
    return ValveRun(name, t, x, v, area, RIG.supply_pressure, pa + noise[0], pb + noise[1])


def test_planted_chamber_model_recovered_within_5_percent_from_its_own_data():
    valve = ValveModel(0.0, 0.76, 0.09)
    chamber = ChamberModel(45.0, 1.5e-8, 5e-9)
    runs = [_synthetic_run("slow", 0.5, 4.0, valve, chamber, 1), _synthetic_run("fast", 3.0, 2.0, valve, chamber, 2)]
    q, std, rms = fit_chamber_model_runs(runs, RIG, max_step=None)  # the data are on the log grid too
    planted = (0.76, 0.09, 45.0, 1.5e-8, 5e-9)
    for got, want in zip(q, planted):
        assert got == pytest.approx(want, rel=0.05)
    assert max(rms.values()) < 300.0  # the noise, 200 Pa
    assert np.all(std[:5] > 0.0)


@pytest.fixture(scope="module")
def planted_logs():
    """Three emulated sensors runs (0.25 Hz sine, 2 Hz sine, 1 Hz square): wall heat h = 30 W/(m^2 K), valve-land leak 1e-8 m^2,
    piston-seal leak 5e-9 m^2, C_d fall-off 0.1, spool loop and dither on; no tube, scatter or Stribeck
    excess (effects our model does not have: the tube loss and delay would be absorbed into C_d(opening))."""
    from pipeline.emulate import pneumatic as pneu
    from pipeline.emulate.pneumatic_plant import PneumaticTruthEffects

    effects = dataclasses.replace(PneumaticTruthEffects.none(), heat_transfer_coefficient=30.0,
                                  cd_falloff_fraction=0.1, spool_bandwidth_hz=100.0, spool_damping=0.7,
                                  dither_amplitude=5e-5, piston_leak_area=5e-9, valve_null_leak_area=1e-8)
    logs = []
    # the square's large steps carry h: with the two sines alone h comes out 6 % high (31.9)
    for name, seconds in (("pneu_sine_0p25hz_sensors", 8.0), ("pneu_sine_2hz_sensors", 4.0),
                          ("pneu_square_1hz_sensors", 4.0)):
        exp = next(e for e in pneu.EXPERIMENTS if e.name == name)
        logs.append(pneu.simulate(dataclasses.replace(exp, duration=seconds), effects))
    return logs


def test_identify_recovers_the_planted_chamber_of_emulated_logs_within_5_percent(planted_logs):
    from pipeline.emulate.pneumatic_plant import cd_peak_for_average

    fit = identify_chamber_model(planted_logs, RIG)
    c = fit.chamber
    assert c.heat_transfer_coefficient == pytest.approx(30.0, rel=0.05)
    assert c.land_leak_area == pytest.approx(1e-8, rel=0.05)
    assert c.piston_leak_area == pytest.approx(5e-9, rel=0.05)
    peak = cd_peak_for_average(RIG.valve.discharge_coefficient, 0.1 * RIG.valve.max_area, RIG.valve.max_area)
    assert fit.valve.cd_peak == pytest.approx(peak, rel=0.05)
    assert fit.valve.falloff_fraction == pytest.approx(0.1, rel=0.05)


def test_file_round_trip_holds_both_tables(tmp_path):
    fit = ChamberFit(ValveModel(0.0, 0.72, 0.08, spool_bandwidth_hz=99.0, spool_damping=0.69),
                     ChamberModel(31.0, 1.1e-8, 2e-9), "festo_slt20", runs={"r": {"replay_rms_pa": 3.0}},
                     std={"heat_transfer_coefficient": 0.5})
    path = write_valve_chamber_model(fit, tmp_path / "vc.toml", "r")
    v, c = read_valve_model(path), read_chamber_model(path)
    assert (v.cd_peak, v.falloff_fraction, v.spool_bandwidth_hz) == (0.72, 0.08, 99.0)
    assert (c.heat_transfer_coefficient, c.land_leak_area, c.piston_leak_area) == (31.0, 1.1e-8, 2e-9)
    assert not list(tmp_path.glob("*.tmp"))


def test_cli_identify_chamber_model_needs_the_valve_model_flag(tmp_path, capsys):
    from pipeline.cli import main

    assert main(["identify", "datasets/pneu_sine_2hz_sensors.mcap", "--chamber-model", "-o",
                 str(tmp_path / "x.toml")]) == 2
    assert "pass --valve-model --chamber-model" in capsys.readouterr().err
    assert not (tmp_path / "x.toml").exists()


def test_packaged_file_is_a_fit_with_both_tables():
    from pipeline.observe.chamber_model import packaged_chamber_model_path

    path = packaged_chamber_model_path("festo_slt20")
    c, v = read_chamber_model(path), read_valve_model(path)
    assert 1.0 < c.heat_transfer_coefficient < 500.0 and 1e-10 < c.land_leak_area < 1e-7
    assert v.spool_bandwidth_hz == pytest.approx(100.0, rel=0.01)
    with pytest.raises(BadInputError, match="no \\[chamber_model\\] table"):
        from pipeline.observe.valve_input import packaged_valve_model_path

        read_chamber_model(packaged_valve_model_path("festo_slt20"))
