"""The catalyst-bed thermal state of our Ch. II model: closed forms, energy bookkeeping, identification of
planted parameters (h, G_0, C_b, G_b, T_b0) within 5 %."""

import math

import numpy as np
import pandas as pd
import pytest

from pipeline.errors import BadInputError
from pipeline.log import Log
from pipeline.physics.catalyst_bed import bed_temperature_step, bed_time_constant
from pipeline.physics.params import load_rig
from pipeline.physics.thermochem import heat_of_decomposition
from pipeline.replay.identify_bed import fit_wall_heat_bed
from pipeline.replay.identify_heat import read_wall_heat, single_volume_run, write_wall_heat
from pipeline.replay.wall_heat import WallHeatModel, replay_single_volume_wall

VESSEL = load_rig("ch2_vessel")
CYLINDER = load_rig("ch2_cylinder")
T_AMB = 293.15


@pytest.mark.parametrize("conductance", [0.0, 0.1])
def test_bed_step_is_the_closed_form_with_constant_heat_input(conductance):
    """C dT/dt = q - G (T - T_amb): T_inf + (T0 - T_inf) exp(-t G / C); G = 0: T0 + q t / C."""
    c, q, t0, dt = 2.5, 4.0, 335.0, 1e-3
    t = np.arange(1, 20001) * dt
    temps = np.empty(t.size)
    tb = t0
    for i in range(t.size):
        tb = bed_temperature_step(tb, q, conductance, T_AMB, c, dt)
        temps[i] = tb
    if conductance > 0.0:
        t_inf = T_AMB + q / conductance
        expected = t_inf + (t0 - t_inf) * np.exp(-t / bed_time_constant(c, conductance))
    else:
        expected = t0 + q * t / c
        assert math.isinf(bed_time_constant(c, conductance))
    np.testing.assert_allclose(temps, expected, rtol=1e-12)
    assert bed_temperature_step(340.0, q, conductance, T_AMB, 0.0, dt) == 340.0  # C_b = 0: held


def test_idle_bed_cools_to_ambient_in_the_replay():
    """No propellant: the bed relaxes as T_amb + (T0 - T_amb) exp(-t G_b / C_b) inside the full replay."""
    t = np.arange(0.0, 30.0, 1e-3)
    model = WallHeatModel(1.3, bed_heat_capacity=2.0, bed_conductance=0.08, bed_initial_temperature=340.0)
    out = replay_single_volume_wall(t, np.zeros(t.size), np.full(t.size, 7e5), VESSEL, model)
    expected = T_AMB + (340.0 - T_AMB) * np.exp(-t * 0.08 / 2.0)
    np.testing.assert_allclose(out["bed_temperature"], expected, rtol=1e-10)


def test_insulated_bed_takes_k_cat_of_the_decomposition_heat():
    """G_b = 0, closed vessel: C_b (T_b,end - T_b0) = k_cat Delta H_r (m_gas,end - m_gas,0), the mass decomposed."""
    t = np.arange(0.0, 3.0, 1e-3)
    inlet = ((t >= 0.2) & (t < 0.7)).astype(float)
    model = WallHeatModel(0.0, bed_heat_capacity=3.0, bed_initial_temperature=320.0)
    out = replay_single_volume_wall(t, inlet, np.full(t.size, VESSEL.propellant.tank_pressure), VESSEL, model)
    gas = VESSEL.products.gas
    mass = out["pressure"] * VESSEL.volume / (gas.gas_constant * out["gas_temperature"])
    prop = VESSEL.propellant
    heat = prop.catalyst_heat_loss * heat_of_decomposition(prop.mass_fraction_h2o2) * (mass[-1] - mass[0])
    assert 3.0 * (out["bed_temperature"][-1] - 320.0) == pytest.approx(heat, rel=1e-6)
    assert out["bed_temperature"][-1] > 322.0  # it did warm (3.9 K)


def test_a_bed_held_at_the_rig_temperature_is_the_dissertation_reading():
    """C_b huge and T_b0 = the rig's 350 K: the same pressure as the fixed-temperature (default) model."""
    t = np.arange(0.0, 2.0, 1e-3)
    inlet = ((t >= 0.2) & (t < 0.25)).astype(float)
    tank = np.full(t.size, VESSEL.propellant.tank_pressure)
    fixed = replay_single_volume_wall(t, inlet, tank, VESSEL, WallHeatModel(1.3))
    held = replay_single_volume_wall(t, inlet, tank, VESSEL, WallHeatModel(1.3, bed_heat_capacity=1e12,
                                                                         bed_initial_temperature=350.0))
    np.testing.assert_allclose(held["pressure"], fixed["pressure"], rtol=1e-8)
    cold = replay_single_volume_wall(t, inlet, tank, VESSEL, WallHeatModel(1.3, bed_heat_capacity=2.0,
                                                                         bed_initial_temperature=330.0))
    k = np.searchsorted(t, 0.26)
    assert cold["pressure"][k] < fixed["pressure"][k] - 5e3  # a cold bed lags (tau 46 ms vs 9 ms)


def test_bad_bed_parameters_raise():
    t = np.arange(0.0, 0.1, 1e-3)
    with pytest.raises(BadInputError):
        replay_single_volume_wall(t, np.zeros(t.size), np.full(t.size, 7e5), VESSEL,
                                  WallHeatModel(1.0, bed_heat_capacity=-1.0))
    with pytest.raises(BadInputError):
        replay_single_volume_wall(t, np.zeros(t.size), np.full(t.size, 7e5), VESSEL,
                                  WallHeatModel(1.0, wall_conductance=-1.0))


PLANTED = WallHeatModel(3.0, wall_conductance=0.02, bed_heat_capacity=2.0, bed_conductance=0.1,
                        bed_initial_temperature=330.0)


def _held_cylinder_log(stroke_position: float, seed: int) -> Log:
    """12 s held-chamber run of our model with the planted parameters: 50 ms pulses every 2.5 s, 2 kPa noise."""
    t = np.arange(0.0, 12.0, 1e-3)
    inlet = np.zeros(t.size)
    for start in (0.5, 3.0, 5.5, 8.0, 10.5):
        inlet[(t >= start) & (t < start + 0.05)] = 1.0
    tank = np.full(t.size, CYLINDER.propellant.tank_pressure)
    cyl = CYLINDER.cylinder
    volume = np.full(t.size, cyl.dead_volume_a + cyl.area_a * stroke_position)
    p = replay_single_volume_wall(t, inlet, tank, CYLINDER, PLANTED, volume=volume, fixed_vessel=False,
                                  initial_pressure=CYLINDER.atmospheric_pressure)["pressure"]
    noisy = p + np.random.default_rng(seed).normal(0.0, 2000.0, t.size)
    data = pd.DataFrame({"inlet_valve": inlet, "pressure_tank": tank, "pressure_a": noisy,
                         "position": np.full(t.size, stroke_position)}, index=pd.Index(t, name="time"))
    return Log(data=data, metadata={"kind": "held_cylinder", "rig": "ch2_cylinder", "sha256": "0" * 64})


def test_identification_recovers_planted_bed_and_wall_parameters_within_5_percent(tmp_path):
    runs = [single_volume_run(_held_cylinder_log(x, seed), CYLINDER, f"synthetic_{x}")
            for x, seed in ((0.0254, 1), (0.1016, 2))]
    fit = fit_wall_heat_bed(runs, CYLINDER)
    assert set(fit.fitted) == {"heat_transfer_coefficient", "wall_conductance", "bed_heat_capacity",
                               "bed_conductance", "bed_initial_temperature"}
    got = fit.wall_model()
    for name in fit.fitted:
        assert getattr(got, name) == pytest.approx(getattr(PLANTED, name), rel=0.05), name
    for row in fit.runs.values():
        assert row["nrmse_wall_heat"] < row["nrmse_h_only"] < row["nrmse_eq44"]
        assert row["nrmse_wall_heat"] < 0.01
    back = read_wall_heat(write_wall_heat(fit, tmp_path / "bed.toml", "ch2_cylinder"))
    assert back == pytest.approx(got)
    # the bed held from that file, the rest fitted again on one geometry: G_0 held at 0
    held = fit_wall_heat_bed(runs[:1], CYLINDER, held_bed=back, held_from="bed.toml")
    assert held.fitted == ("heat_transfer_coefficient", "bed_initial_temperature")
    assert held.wall_model().bed_heat_capacity == back.bed_heat_capacity
    assert held.wall_model().bed_initial_temperature == pytest.approx(330.0, rel=0.01)
    text = write_wall_heat(held, tmp_path / "held.toml", "ch2_cylinder").read_text()
    assert "held: from bed.toml" in text and "held at 0 (one wall geometry" in text
    with pytest.raises(BadInputError):
        fit_wall_heat_bed(runs, CYLINDER, held_bed=WallHeatModel(1.0))


def test_packaged_files_meet_the_ch2_replay_goal_on_the_pulse_runs():
    """The packaged re-identified cylinder file (bed state) replays both pulse runs below 10 % NRMSE."""
    from pathlib import Path

    from pipeline.ingest import read_log
    from pipeline.replay.models import replay_log

    for name in ("ch2_cyl_1in_pulses", "ch2_cyl_4in_pulses"):
        log = read_log(Path(__file__).parents[2] / "datasets" / f"{name}.mcap")
        m = replay_log(log, CYLINDER).metrics["replay/wall_heat/pressure_a"]
        assert m["bed_heat_capacity"] > 0.0
        assert m["measured"]["nrmse"] < 0.10, name
