"""Our chamber model on the Ch. IV rig (pipeline.observe.chamber_model with a ChemofluidicRig): closed forms,
mass conservation against a tight scipy solve_ivp reference, eq. (22) as its h -> 0 limit, and the observer
option on a shipped Ch. IV log."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from pipeline.observe.chamber_model import (ChamberModel, chamber_wall_area, chemofluidic_chamber_constants,
                                            resolve_chamber_model, simulate_chamber_model)
from pipeline.observe.energy import chemofluidic_observer_constants, energy_observer_chemofluidic
from pipeline.physics.chamber import chamber_volumes
from pipeline.physics.orifice import orifice_mass_flow
from pipeline.physics.params import load_rig

RIG = load_rig("ch4_centralized")
GAS = RIG.products.gas
R, G, TE = GAS.gas_constant, GAS.gamma, GAS.temperature
CP = G * R / (G - 1.0)
PHI, _ = chemofluidic_observer_constants(RIG)
TW = RIG.propellant.inlet_temperature
CYL = RIG.cylinder
DATASETS = Path(__file__).resolve().parents[2] / "datasets"


def _held(n, x0=0.05, dt=1e-3):
    t = np.arange(n) * dt
    return t, np.full(n, x0), np.zeros(n), np.zeros(n)


def test_ch4_constants_are_the_eq22_observers():
    t_w, t_in, t_e, t_phi = chemofluidic_chamber_constants(RIG, ChamberModel(5.0, 0.0, 0.0))
    assert (t_w, t_in, t_e) == (TW, TE, TE) and t_phi * CP == pytest.approx(PHI, rel=1e-14)
    assert chemofluidic_chamber_constants(RIG, ChamberModel(5.0, 0.0, 0.0, inflow_temperature=950.0))[1] == 950.0


# the sealed chamber's exponential cooling at constant volume: test_chamber_model.py, parametrised over both rigs


def test_h_zero_sealed_moving_piston_is_adiabatic():
    """h = 0, no flow: P V^gamma and T V^(gamma - 1) constant while the piston moves."""
    n = 2001
    t = np.arange(n) * 1e-3
    x = 0.02 + 0.03 * t  # 60 mm in 2 s
    v = np.full(n, 0.03)
    pa, pb, ta, tb = simulate_chamber_model(t, x, v, np.zeros(n), 1.3e6, RIG, ChamberModel(0.0, 0.0, 0.0),
                                            initial_pressure=(4e5, 4e5), initial_temperature=(800.0, 800.0))
    va, vb = chamber_volumes(x, CYL)
    np.testing.assert_allclose(pa * va ** G, pa[0] * va[0] ** G, rtol=1e-9)
    np.testing.assert_allclose(pb * vb ** G, pb[0] * vb[0] ** G, rtol=1e-9)
    np.testing.assert_allclose(ta * va ** (G - 1), 800.0 * va[0] ** (G - 1), rtol=1e-9)


def test_vent_blowdown_is_exponential_in_pressure_with_adiabatic_mass():
    """h = 0, valve shut, vent to ~vacuum (choked): H = A psi P / sqrt(R T_e) phi (Ch. IV eqs. 7, 17) so
    P = P0 exp(-k t), k = (gamma - 1) phi A psi / (V sqrt(R T_e)); the mass leaves at the chamber's own
    temperature, m = m0 exp(-k t / gamma), so T / T0 = (P / P0)^((gamma - 1) / gamma)."""
    rig = RIG._replace(atmospheric_pressure=50.0)
    t, x, v, area = _held(3001)
    vent = 5e-8
    pa, pb, ta, tb = simulate_chamber_model(t, x, v, area, 1.3e6, rig, ChamberModel(0.0, 0.0, 0.0, vent_leak_area=vent),
                                            initial_pressure=(5e5, 5e5), initial_temperature=(900.0, 900.0))
    va, _ = chamber_volumes(0.05, CYL)
    psi = math.sqrt(G * (2 / (G + 1)) ** ((G + 1) / (G - 1)))
    k = (G - 1) * PHI * vent * psi / (va * math.sqrt(R * TE))
    assert 5e5 * math.exp(-k * t[-1]) < 0.5 * 5e5  # the test sees the decay
    np.testing.assert_allclose(pa, 5e5 * np.exp(-k * t), rtol=1e-8)
    np.testing.assert_allclose(ta, 900.0 * (pa / 5e5) ** ((G - 1) / G), rtol=1e-8)


def _reference(t_end, x0, v, eff, ps, h, vent, t_in, pa0, pb0, ta0, tb0):
    """An independent (P, m) right-hand side of the Ch. IV chambers (inputs constant), solved tightly."""
    p_atm = RIG.atmospheric_pressure

    def flow(a, p_up, p_dn, t_up_in, t_ch, inflow):
        # orifice law at T_e, enthalpy phi per kg, mass H / (c_p T_up) (into the chamber: + )
        if a <= 0.0:
            return 0.0, 0.0
        m = orifice_mass_flow(a, p_up, p_dn, TE, R, G)
        hflow = m * PHI
        t_up = t_up_in if m > 0 else t_ch
        return hflow / (CP * t_up), hflow

    def rhs(time, y):
        pa, ma, pb, mb = y
        xc = x0 + v * time
        va, vb = chamber_volumes(xc, CYL)
        dva, dvb = CYL.area_a * v, -CYL.area_b * v
        ta, tb = pa * va / (ma * R), pb * vb / (mb * R)
        # eff > 0: reservoir -> A, B -> atmosphere; plus each chamber's vent to the atmosphere
        m1, h1 = flow(eff, ps, pa, t_in, ta, True)
        m2, h2 = flow(vent, p_atm, pa, TW, ta, False)
        m3, h3 = flow(eff + vent, p_atm, pb, TW, tb, False)
        qa = h * chamber_wall_area(va, CYL.area_a, CYL.area_a) * (ta - TW)
        qb = h * chamber_wall_area(vb, CYL.area_b, CYL.area_a) * (tb - TW)
        dpa = ((G - 1) * (h1 + h2 - qa) - G * pa * dva) / va
        dpb = ((G - 1) * (h3 - qb) - G * pb * dvb) / vb
        return [dpa, m1 + m2, dpb, m3]

    va0, vb0 = chamber_volumes(x0, CYL)
    y0 = [pa0, pa0 * va0 / (R * ta0), pb0, pb0 * vb0 / (R * tb0)]
    return solve_ivp(rhs, (0.0, t_end), y0, method="LSODA", rtol=1e-11, atol=[1e-4, 1e-16, 1e-4, 1e-16],
                     dense_output=True)


def test_charging_moving_chamber_with_wall_heat_and_vent_matches_a_tight_ode_reference():
    """Valve open reservoir -> A, B -> atmosphere, piston moving, h and vent on: (P, T) against solve_ivp;
    the mass added to A is what the hot inflow carries, H / (c_p T_in)."""
    n, dt = 601, 1e-3
    t = np.arange(n) * dt
    x0, vel = 0.03, 0.04
    x = x0 + vel * t
    eff = 2e-7  # effective area C_d A [m^2]
    area = np.full(n, eff / RIG.valve.discharge_coefficient)  # the model applies the rig's C_nom
    model = ChamberModel(8.0, 0.0, 0.0, vent_leak_area=4e-10, inflow_temperature=950.0)
    pa, pb, ta, tb = simulate_chamber_model(t, x, np.full(n, vel), area, 1.3e6, RIG, model,
                                            initial_pressure=(3e5, 4e5), initial_temperature=(600.0, 700.0))
    ref = _reference(t[-1], x0, vel, eff, 1.3e6, 8.0, 4e-10, 950.0, 3e5, 4e5, 600.0, 700.0).sol(t)
    assert pa[-1] > 6e5 and pb[-1] < 2e5  # it charged and discharged
    np.testing.assert_allclose(pa, ref[0], rtol=2e-6)
    np.testing.assert_allclose(pb, ref[2], rtol=2e-6)
    va, vb = chamber_volumes(x, CYL)
    np.testing.assert_allclose(pa * va / (R * ta), ref[1], rtol=2e-6)
    np.testing.assert_allclose(pb * vb / (R * tb), ref[3], rtol=2e-6)


def test_h_zero_without_vent_is_eq22_without_its_heat_loss():
    """h -> 0 (and no vent) gives the dissertation's eq. (22) energy form with Q = 0, whatever T_in: the
    pressure depends on the enthalpy flow only; here against the eq. (22) observer with k_ch = 0 on a run
    that charges and discharges both chambers while the piston moves."""
    rig = RIG._replace(products=RIG.products._replace(chamber_heat_loss=0.0))
    n, dt = 4001, 2.5e-4
    t = np.arange(n) * dt
    x = 0.05 + 0.02 * np.sin(2 * np.pi * t)
    v = 0.02 * 2 * np.pi * np.cos(2 * np.pi * t)
    area = RIG.valve.max_area * 0.3 * np.sin(2 * np.pi * 2 * t)
    theirs = energy_observer_chemofluidic(t, x, v, area, 1.3e6, rig, initial_pressure=(3e5, 3e5))
    for t_in in (0.0, 1000.0):
        pa, pb, _, _ = simulate_chamber_model(t, x, v, area, 1.3e6, rig, ChamberModel(0.0, 0.0, 0.0,
                                                                                     inflow_temperature=t_in),
                                              initial_pressure=(3e5, 3e5))
        assert np.ptp(pa) > 3e5
        # both second order in the 0.25 ms sample (eq. 22 holds the mid-sample volume, ours moves it)
        np.testing.assert_allclose(pa, theirs[0], rtol=2e-4)
        np.testing.assert_allclose(pb, theirs[1], rtol=2e-4)


def test_packaged_ch4_model_is_resolved_and_holds_the_truth_where_eq22_drifts():
    """``observer_chamber="ours"`` on a shipped Ch. IV log takes the packaged Ch. IV file; both energy observers
    started at the emulator's true pressures (the chamber model's error alone, no start-up error): ours stays
    within 0.3 atm of the truth over the whole run, eq. (22) with eq. (44)'s loss drifts by more than 1 atm."""
    from pipeline.condition import condition
    from pipeline.ingest import read_log
    from pipeline.observe.offline import run_observers

    path, model = resolve_chamber_model(None, RIG)
    assert path.name == "valve_chamber_model_ch4_centralized.toml" and model.heat_transfer_coefficient > 0.0
    log = condition(read_log(DATASETS / "chemo_sine_1hz_sensors.mcap"))
    truth = (log.channel("truth/pressure_a"), log.channel("truth/pressure_b"))
    start = (float(truth[0][0]), float(truth[1][0]))
    ours = run_observers(log, RIG, observers=("energy",), valve_source="identified", observer_chamber="ours",
                         initial_pressure=start)
    theirs = run_observers(log, RIG, observers=("energy",), valve_source="identified", initial_pressure=start)
    assert ours.inputs["chamber_model"]["inflow_temperature"] == model.inflow_temperature
    worst = {label: max(float(np.max(np.abs(est - ref))) for est, ref in zip(run.estimates["energy"], truth))
             for label, run in (("ours", ours), ("theirs", theirs))}
    assert worst["ours"] < 0.3 * 101325.0 < 101325.0 < worst["theirs"], worst
