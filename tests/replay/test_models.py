"""Plant replay (pipeline.replay.models): closed forms, the emulator's nominal plant, scipy references."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from pipeline.emulate import validation
from pipeline.emulate.catalogue import find
from pipeline.errors import BadInputError
from pipeline.logformat import read_mcap_native
from pipeline.observe.energy import energy_observer_pneumatic
from pipeline.physics.liquid import inlet_flow_coefficient
from pipeline.physics.orifice import valve_chamber_mass_flow
from pipeline.physics.params import load_rig, with_overrides
from pipeline.physics.thermochem import ENTHALPY_REFERENCE_TEMPERATURE, heat_of_decomposition
from pipeline.replay.models import (prediction_metrics, replay_log, replay_pneumatic_chambers, replay_single_volume,
                                    water_calibration)

DATASETS = Path(__file__).resolve().parents[2] / "datasets"


def test_prediction_metrics_of_an_offset():
    measured = 3e5 + 1e5 * np.sin(np.linspace(0, 6, 500))
    m = prediction_metrics(measured + 2500.0, measured)
    span = measured.max() - measured.min()
    assert m["max_error"] == pytest.approx(2500.0)
    assert m["rms_error"] == pytest.approx(2500.0)
    assert m["nrmse"] == pytest.approx(2500.0 / span)
    assert m["mean_error"] == pytest.approx(2500.0)
    with pytest.raises(BadInputError):
        prediction_metrics(measured[:-1], measured)


def test_vessel_fill_matches_the_closed_form():
    # Hot bed (tau ~ us), no wall loss, constant tank pressure: the first law (eq. 47) with the
    # inflow of eq. (7) is dP/dt = K sqrt(P_t - P), K = (gamma - 1) h_in C* / V, so
    # sqrt(P_t - P(t)) = sqrt(P_t - P_0) - K t / 2.
    rig = with_overrides(load_rig("ch2_vessel"), {"propellant.catalyst_temperature": 600.0,
                                                   "products.chamber_heat_loss": 0.0})
    prop = rig.propellant
    h_in = (prop.specific_heat * (prop.inlet_temperature - ENTHALPY_REFERENCE_TEMPERATURE)
            + (1.0 - prop.catalyst_heat_loss) * heat_of_decomposition(prop.mass_fraction_h2o2))
    k = (rig.products.gas.gamma - 1.0) * h_in * inlet_flow_coefficient(prop) / rig.volume
    t = np.arange(0.0, 1.0 + 5e-4, 1e-3)
    p_t, p0 = prop.tank_pressure, rig.atmospheric_pressure
    p, mdot = replay_single_volume(t, np.ones_like(t), np.full_like(t, p_t), rig, initial_pressure=p0)
    exact = p_t - (np.sqrt(p_t - p0) - 0.5 * k * t) ** 2
    assert np.max(np.abs(p - exact)) < 1e-4 * (exact[-1] - p0)
    assert mdot[0] == pytest.approx(inlet_flow_coefficient(prop) * math.sqrt(p_t - p0), rel=1e-3)


@pytest.mark.parametrize("name, duration", [("ch2_vessel_open_1s", 4.0), ("ch2_cyl_1in_exhaust", 3.0),
                                            ("ch2_cyl_variable_stroke", 4.0)])
def test_replay_reproduces_the_emulators_nominal_plant(name, duration):
    # With every truth effect off the emulator's plant is the nominal Ch. II model (an independent
    # implementation: RK4 on (P, m, T_wall, T_bed) with 2nd-order inflow coupling); driven by the
    # same inputs (true position, ideal valves, the set tank pressure) both must agree.
    exp = dataclasses.replace(find(name), duration=duration)
    log = validation.simulate(exp, validation.ValidationTruthEffects.none())
    rig = load_rig(exp.rig)
    t = log.time
    target = "truth/pressure_vessel" if log.has("truth/pressure_vessel") else "truth/pressure_a"
    kwargs = {}
    if exp.kind != "fixed_vessel":
        c = rig.cylinder
        kwargs = dict(volume=c.dead_volume_a + c.area_a * log.channel("truth/position"),
                      volume_rate=c.area_a * log.channel("truth/velocity"), exhaust_valve=log.channel("exhaust_valve"))
    p, _ = replay_single_volume(t, log.channel("inlet_valve"), None, rig,
                                initial_pressure=log.channel(target)[0], **kwargs)
    truth = log.channel(target)
    assert np.max(np.abs(p - truth)) < 1e-3 * (truth.max() - truth.min())


def test_water_calibration_recovers_a_known_cd():
    rig = load_rig("ch2_vessel")
    t = np.arange(0.0, 20.0, 1e-3)
    u = ((t % 5.0) >= 1.0) & ((t % 5.0) < 3.0)
    p_tank = rig.atmospheric_pressure + np.where(t < 10.0, 200e3, 600e3)
    flow = 0.70 * rig.propellant.inlet_area * np.sqrt(2 * 1000.0 * (p_tank - rig.atmospheric_pressure))
    fit = water_calibration(t, u.astype(float), p_tank, np.where(u, flow, 0.0), rig, density=1000.0)
    assert fit["cd_fit"] == pytest.approx(0.70, rel=1e-12)
    assert len(fit["openings"]) == 4
    assert fit["fitted"]["max_error"] < 1e-15
    assert fit["rig"]["mean_error"] == pytest.approx((fit["cd_rig"] / 0.70 - 1.0) * np.mean(
        [o["measured"] for o in fit["openings"]]), rel=1e-9)


def test_water_calibration_on_the_shipped_log_is_near_table_2_1():
    # the emulator's truth: Cd 0.78 at 300 kPa with a weak dP^0.02 trend and a 2% area scatter
    log = read_mcap_native(DATASETS / "ch2_water_calibration.mcap")
    res = replay_log(log, load_rig("ch2_vessel"))
    fit = res.metrics["water_calibration"]
    assert len(fit["openings"]) == 10
    assert 0.70 < fit["cd_fit"] < 0.86
    assert fit["fitted"]["rms_error"] <= fit["rig"]["rms_error"]


def _pneumatic_inputs(n=2000, dt=1e-3):
    t = np.arange(n) * dt
    x = 0.075 + 0.03 * np.sin(2 * np.pi * 2.0 * t)
    v = 0.03 * 2 * np.pi * 2.0 * np.cos(2 * np.pi * 2.0 * t)
    area = 1.2e-6 * np.sin(2 * np.pi * 2.0 * t + 0.3)
    return t, x, v, area


def test_pneumatic_chambers_match_solve_ivp():
    # eq. (2) adiabatic with the inputs held per sample and the volume at the interval midpoint
    rig = load_rig("festo_slt20")
    t, x, v, area = _pneumatic_inputs(400)
    ps = rig.supply_pressure
    pa, pb = replay_pneumatic_chambers(t, x, v, area, ps, rig, initial_pressure=(4e5, 5e5))
    g, cyl, gas = rig.gas.gamma, rig.cylinder, rig.gas
    ya = [4e5, 5e5]
    ref = [ya]
    for k in range(t.size - 1):
        dt = t[k + 1] - t[k]
        xm = x[k] + 0.5 * v[k] * dt
        va = cyl.dead_volume_a + cyl.area_a * xm
        vb = cyl.dead_volume_b + cyl.area_b * (cyl.stroke - xm)

        def rhs(_, y, k=k, va=va, vb=vb):
            ma = valve_chamber_mass_flow(area[k], rig.valve.discharge_coefficient, y[0], ps, rig.atmospheric_pressure,
                                         gas.temperature, gas.gas_constant, g)
            mb = valve_chamber_mass_flow(-area[k], rig.valve.discharge_coefficient, y[1], ps, rig.atmospheric_pressure,
                                         gas.temperature, gas.gas_constant, g)
            return [g * (gas.gas_constant * gas.temperature * ma - y[0] * cyl.area_a * v[k]) / va,
                    g * (gas.gas_constant * gas.temperature * mb + y[1] * cyl.area_b * v[k]) / vb]

        sol = solve_ivp(rhs, (0.0, dt), ref[-1], method="LSODA", rtol=1e-10, atol=1e-3)
        ref.append(sol.y[:, -1])
    ref = np.array(ref)
    assert np.max(np.abs(pa - ref[:, 0])) < 50.0
    assert np.max(np.abs(pb - ref[:, 1])) < 50.0


def test_isothermal_replay_is_the_energy_observer():
    rig = load_rig("festo_slt20")
    t, x, v, area = _pneumatic_inputs()
    a = replay_pneumatic_chambers(t, x, v, area, rig.supply_pressure, rig, initial_pressure=3e5, chamber_gamma=1.0)
    b = energy_observer_pneumatic(t, x, v, area, rig.supply_pressure, rig, initial_pressure=3e5)
    np.testing.assert_allclose(a[0], b[0], rtol=0, atol=1e-6)
    np.testing.assert_allclose(a[1], b[1], rtol=0, atol=1e-6)


def test_replay_log_servo_starts_from_the_measured_pressure():
    from pipeline.run import condition_log

    log = condition_log(read_mcap_native(DATASETS / "pneu_sine_2hz_sensors.mcap"))
    res = replay_log(log, load_rig("festo_slt20"))
    assert res.channels["replay/pressure_a"][0] == log.channel("pressure_a")[0]
    assert set(res.metrics["replay/pressure_a"]) == {"measured", "measured_channel", "truth", "truth_channel"}
    # the replay has no correction: it must still stay within the supply / atmosphere bounds
    p = res.channels["replay/pressure_a"]
    assert p.min() > 0.9 * 101325.0 and p.max() < 1.01 * load_rig("festo_slt20").supply_pressure


def test_replay_log_skips_with_reasons():
    log = read_mcap_native(DATASETS / "ch2_vessel_open_1s.mcap")
    res = replay_log(log, load_rig("festo_slt20"))
    assert "chemofluidic rig" in res.skipped["single_volume"]
    res = replay_log(log, load_rig("ch2_vessel"), kind="mystery")
    assert "mystery" in res.skipped["replay"]
    data = log.data.drop(columns=["pressure_tank"])
    res = replay_log(type(log)(data, dict(log.metadata)), load_rig("ch2_vessel"))
    assert "pressure_tank" in res.skipped["single_volume"]
