"""Our area-scaled wall heat model: closed form, a tight ODE reference, and identification of a planted h."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from pipeline.log import Log
from pipeline.physics.orifice import orifice_mass_flow
from pipeline.physics.params import load_rig
from pipeline.physics.wall_heat import chamber_wall_area, closed_cylinder_wall_area
from pipeline.replay.identify_heat import fit_wall_heat, read_wall_heat, single_volume_run, write_wall_heat
from pipeline.replay.wall_heat import WallHeatModel, replay_single_volume_wall

RIG = load_rig("ch2_vessel")


def test_wall_areas_closed_forms():
    # a cube-like cylinder (L = D) of 300 cm3: r = (V / 2 pi)^(1/3), A = 6 pi r^2
    r = (300e-6 / (2 * math.pi)) ** (1 / 3)
    assert closed_cylinder_wall_area(300e-6, 1.0) == pytest.approx(6 * math.pi * r * r, rel=1e-12)
    # a chamber of bore area A_p and length L: 2 A_p + pi D L
    ap, length = 5.7e-4, 0.0254
    d = math.sqrt(4 * ap / math.pi)
    assert chamber_wall_area(ap * length, ap) == pytest.approx(2 * ap + math.pi * d * length, rel=1e-12)


def test_closed_vessel_cools_as_newton_law():
    """Rigid closed vessel, hot gas, wall held: T - T_w = (T0 - T_w) exp(-h A t / (m c_v)), P = m R T / V."""
    t = np.arange(0.0, 20.0, 1e-3)
    h, t0, p0 = 3.0, 900.0, 500e3
    out = replay_single_volume_wall(t, np.zeros(t.size), np.full(t.size, 7e5), RIG, WallHeatModel(h),
                                    initial_pressure=p0, initial_gas_temperature=t0)
    gas = RIG.products.gas
    m = p0 * RIG.volume / (gas.gas_constant * t0)
    cv = gas.gas_constant / (gas.gamma - 1.0)
    area = closed_cylinder_wall_area(RIG.volume, 1.0)
    tw = 293.15
    expected_t = tw + (t0 - tw) * np.exp(-h * area * t / (m * cv))
    np.testing.assert_allclose(out["gas_temperature"], expected_t, rtol=1e-9)
    np.testing.assert_allclose(out["pressure"], m * gas.gas_constant * expected_t / RIG.volume, rtol=1e-9)


def test_exhausting_vessel_with_wall_state_matches_solve_ivp():
    """Exhaust open, wall temperature a state (eq. 2): the integrator against scipy's DOP853 at rtol 1e-11."""
    from pipeline.observe.energy import chemofluidic_observer_constants

    model = WallHeatModel(5.0, wall_heat_capacity=20.0, outer_conductance=0.05)
    t = np.arange(0.0, 1.5, 1e-3)
    p0, t0 = 600e3, 1100.0
    rig = RIG._replace(exhaust_max_area=0.3e-6)
    out = replay_single_volume_wall(t, np.zeros(t.size), np.full(t.size, 7e5), rig, model, exhaust_valve=np.ones(t.size),
                                    initial_pressure=p0, initial_gas_temperature=t0)
    gas = rig.products.gas
    r, g = gas.gas_constant, gas.gamma
    cp = g * r / (g - 1)
    hp, _ = chemofluidic_observer_constants(rig)
    area = closed_cylinder_wall_area(rig.volume, 1.0)
    ex = rig.products.exhaust_discharge_coefficient * rig.exhaust_max_area

    def rhs(_, y):
        p, m, tw = y
        tg = p * rig.volume / (m * r)
        h_out = orifice_mass_flow(ex, p, rig.atmospheric_pressure, gas.temperature, r, g) * hp
        q = model.heat_transfer_coefficient * area * (tg - tw)
        return [(g - 1) * (-h_out - q) / rig.volume, -h_out / (cp * tg),
                (q - model.outer_conductance * (tw - 293.15)) / model.wall_heat_capacity]

    ref = solve_ivp(rhs, (0, t[-1]), [p0, p0 * rig.volume / (r * t0), 293.15], t_eval=t, method="DOP853",
                    rtol=1e-11, atol=1e-9)
    np.testing.assert_allclose(out["pressure"], ref.y[0], rtol=2e-6)
    np.testing.assert_allclose(out["wall_temperature"], ref.y[2], rtol=1e-7)
    assert out["wall_temperature"][-1] > 293.2  # the wall did warm


def _synthetic_log(h: float, seed: int) -> Log:
    import pandas as pd

    t = np.arange(0.0, 8.0, 1e-3)
    inlet = ((t >= 0.5) & (t < 2.0)).astype(float)
    tank = np.full(t.size, RIG.propellant.tank_pressure)
    p = replay_single_volume_wall(t, inlet, tank, RIG, WallHeatModel(h))["pressure"]
    noisy = p + np.random.default_rng(seed).normal(0.0, 500.0, t.size)
    data = pd.DataFrame({"inlet_valve": inlet, "pressure_tank": tank, "pressure_vessel": noisy},
                        index=pd.Index(t, name="time"))
    return Log(data=data, metadata={"kind": "fixed_vessel", "rig": "ch2_vessel", "sha256": "0" * 64})


def test_identification_recovers_a_planted_h_within_5_percent(tmp_path):
    planted = 2.3
    runs = [single_volume_run(_synthetic_log(planted, s), RIG, f"synthetic_{s}") for s in (1, 2)]
    fit = fit_wall_heat(runs, RIG)
    assert fit.heat_transfer_coefficient == pytest.approx(planted, rel=0.05)
    for row in fit.runs.values():
        assert row["nrmse_wall_heat"] < row["nrmse_eq44"]
    path = write_wall_heat(fit, tmp_path / "h.toml", "ch2_vessel")
    assert read_wall_heat(path).heat_transfer_coefficient == pytest.approx(fit.heat_transfer_coefficient)


def test_replay_log_runs_ours_beside_eq44_on_a_shipped_vessel_run():
    """The packaged identified h (identify --wall-heat on the shipped vessel runs) replays the cyclic run,
    which was not in the fit, better than eq. (44)."""
    from pathlib import Path

    from pipeline.ingest import read_log
    from pipeline.replay.models import replay_log

    log = read_log(Path(__file__).parents[2] / "datasets" / "ch2_vessel_cyclic_1s.mcap")
    result = replay_log(log, RIG)
    ours = result.metrics["replay/wall_heat/pressure_vessel"]
    assert "replay/wall_heat/pressure_vessel" in result.channels
    assert ours["heat_transfer_coefficient"] > 0.0
    assert ours["measured"]["nrmse"] < result.metrics["replay/pressure_vessel"]["measured"]["nrmse"]
    assert ours["measured"]["nrmse"] < 0.10
