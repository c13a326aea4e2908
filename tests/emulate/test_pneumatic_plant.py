"""Truth plant of the Ch. III pneumatic axis against closed forms, conservation laws and solve_ivp."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from pipeline.emulate.pneumatic import rig
from pipeline.emulate.pneumatic_plant import (
    IMA,
    IMB,
    IPA,
    IPB,
    IV,
    IX,
    PneumaticTruthEffects,
    TruthPlant,
    cd_peak_for_average,
    discharge_coefficient,
    initial_state,
    plant_parameters,
    plant_rhs,
    thermal_time_constant,
    valve_effective_area,
)
from pipeline.physics.chamber import chamber_volume_rates, chamber_volumes, pneumatic_pressure_rate
from pipeline.physics.load import piston_acceleration, pneumatic_force
from pipeline.physics.orifice import flow_function, orifice_mass_flow
from pipeline.physics.valve import area_to_spool

RIG = rig()
NONE = PneumaticTruthEffects.none()


def run(plant: TruthPlant, spool_command, n: int, force: float = 0.0) -> np.ndarray:
    """States after each sample, shape (n + 1, 8)."""
    out = [plant.y.copy()]
    for k in range(n):
        u = spool_command(k) if callable(spool_command) else spool_command
        plant.step(u, force, force)
        out.append(plant.y.copy())
    return np.array(out)


def test_nominal_plant_matches_independent_adiabatic_reference():
    """Effects off: the first-law (P, m) plant equals Ch. III eq. (2) for the charging chamber at the
    supply temperature and the isentropic law T = T0 (P/P0)^((g-1)/g) for the discharging one."""
    p = plant_parameters(RIG, NONE, seed=0)
    g, R, ts, patm, ps = p.gamma, p.gas_constant, p.supply_temperature, p.atmospheric_pressure, p.supply_pressure
    spool = area_to_spool(0.3 * p.valve.max_area, p.valve)
    cd_area = p.valve.discharge_coefficient * 0.3 * p.valve.max_area
    x0, pa0, pb0 = 0.03, 3.0e5, 3.0e5
    y0 = initial_state(x0, pa0, pb0, p, spool=spool)
    n = 120  # 0.12 s: the piston stays clear of the far end and never reverses
    states = run(TruthPlant(p, y0), spool, n)

    def ref_rhs(t, z):
        x, v, pa, pb = z
        va, vb = chamber_volumes(x, p.cylinder)
        dva, dvb = chamber_volume_rates(v, p.cylinder)
        tb = ts * (pb / pb0) ** ((g - 1) / g)
        ma = orifice_mass_flow(cd_area, ps, pa, ts, R, g)
        mb = -orifice_mass_flow(cd_area, pb, patm, tb, R, g)
        acc = piston_acceleration(x, v, pneumatic_force(pa, pb, patm, p.cylinder), p.cylinder, p.load, 1e-6)
        return [v, acc, pneumatic_pressure_rate(pa, va, dva, ma, R, ts, g),
                pneumatic_pressure_rate(pb, vb, dvb, mb, R, tb, g)]

    t = np.arange(n + 1) * 1e-3
    ref = solve_ivp(ref_rhs, (0, t[-1]), [x0, 0.0, pa0, pb0], t_eval=t, method="DOP853", rtol=1e-11, atol=1e-12)
    assert ref.success
    assert np.all(states[1:, IV] > 0) and states[-1, IX] < 0.14
    assert np.max(np.abs(states[:, IX] - ref.y[0])) < 1e-8
    assert np.max(np.abs(states[:, IPA] - ref.y[2])) < 0.5  # Pa, out of ~5e5
    assert np.max(np.abs(states[:, IPB] - ref.y[3])) < 0.5


def test_rk4_matches_solve_ivp_of_same_rhs_with_effects_on():
    """All effects on except the tube delay (a delay is not an ODE): fixed-step RK4 vs DOP853."""
    eff = PneumaticTruthEffects(tube_length=0.0)
    p = plant_parameters(RIG, eff, seed=3)
    spool = 0.4 * p.valve.max_spool
    y0 = initial_state(0.03, 3.2e5, 3.0e5, p)
    n = 100
    states = run(TruthPlant(p, y0), spool, n)

    def rhs(t, y):
        return plant_rhs(np.asarray(y), spool, 0.0, valve_effective_area(y[6], p), p)

    t = np.arange(n + 1) * 1e-3
    ref = solve_ivp(rhs, (0, t[-1]), y0, t_eval=t, method="DOP853", rtol=1e-11, atol=1e-14)
    assert ref.success
    assert np.all(states[5:, IV] > 0)  # moving one way: no stick event to handle
    assert np.max(np.abs(states[:, IX] - ref.y[IX])) < 1e-8
    assert np.max(np.abs(states[:, IPA] - ref.y[IPA])) < 0.5
    assert np.max(np.abs(states[:, IPB] - ref.y[IPB])) < 0.5
    assert np.max(np.abs(states[:, IMA] - ref.y[IMA]) / ref.y[IMA]) < 1e-7


def test_closed_valve_conserves_mass_and_is_isentropic_without_heat_transfer():
    p = plant_parameters(RIG, NONE, seed=0)
    y0 = initial_state(0.075, 4.0e5, 4.5e5, p, velocity=0.6)
    states = run(TruthPlant(p, y0), 0.0, 800)
    # the piston really moved (a pneumatic spring oscillation), over 10 mm
    assert np.ptp(states[:, IX]) > 0.01
    assert np.all(states[:, IMA] == y0[IMA]) and np.all(states[:, IMB] == y0[IMB])
    va, vb = chamber_volumes(states[:, IX], p.cylinder)
    g = p.gamma
    inv_a = states[:, IPA] * va ** g
    inv_b = states[:, IPB] * vb ** g
    assert np.max(np.abs(inv_a / inv_a[0] - 1)) < 1e-9
    assert np.max(np.abs(inv_b / inv_b[0] - 1)) < 1e-9


def test_compressed_chamber_heats_then_relaxes_to_wall_temperature():
    """Closed valve, a 60 N push compresses chamber B: it heats (less than adiabatic), then the
    walls take the heat back and the gas ends at the wall temperature."""
    eff = PneumaticTruthEffects.only("heat_transfer_coefficient")
    p = plant_parameters(RIG, eff, seed=0)
    y0 = initial_state(0.075, 4.0e5, 4.0e5 * 3.1 / 2.6, p)
    plant = TruthPlant(p, y0, sample_time=2e-3)
    temps, vols = [], []
    for _ in range(4000):  # 8 s
        plant.step(0.0, 60.0, 60.0)
        temps.append(plant.temperatures()[1])
        vols.append(chamber_volumes(plant.y[IX], p.cylinder)[1])
    temps, vols = np.array(temps), np.array(vols)
    v0 = chamber_volumes(0.075, p.cylinder)[1]
    i = int(np.argmax(temps))
    adiabatic = p.wall_temperature * (v0 / vols[i]) ** (p.gamma - 1)
    assert temps[i] > p.wall_temperature + 1.0
    assert temps[i] < adiabatic
    assert abs(temps[-1] - p.wall_temperature) < 0.05


def test_closed_fixed_chamber_relaxes_with_the_thermal_time_constant():
    """Piston held, chamber A charged from the supply for 30 ms (inflow heats it), valve closed:
    T - T_w decays as exp(-t/tau), tau = m c_v / (h A_wall), and P/T stays constant."""
    eff = PneumaticTruthEffects.only("heat_transfer_coefficient")
    p = plant_parameters(RIG, eff, seed=0, piston_locked=True)
    plant = TruthPlant(p, initial_state(0.075, 2.0e5, 3.0e5, p))
    run(plant, 0.5 * p.valve.max_spool, 30)
    ta0 = plant.temperatures()[0]
    assert ta0 > p.wall_temperature + 5.0
    va = chamber_volumes(0.075, p.cylinder)[0]
    tau = thermal_time_constant(plant.y[IMA], va, p.cylinder.area_a, p)
    states = run(plant, 0.0, 1500)
    t = np.arange(len(states)) * 1e-3
    ta = states[:, IPA] * va / (states[:, IMA] * p.gas_constant)
    expected = p.wall_temperature + (ta0 - p.wall_temperature) * np.exp(-t / tau)
    assert np.max(np.abs(ta - expected)) < 1e-3 * (ta0 - p.wall_temperature)
    ratio = states[:, IPA] / ta
    assert np.ptp(ratio) / ratio[0] < 1e-9
    assert 0.2 < tau < 2.0  # the chosen h gives a sub-second to second time constant


def test_piston_leak_equalises_pressures_slowly_to_the_mass_balance_value():
    eff = PneumaticTruthEffects.only("piston_leak_area", "heat_transfer_coefficient")
    p = plant_parameters(RIG, eff, seed=0, piston_locked=True)
    y0 = initial_state(0.075, 5.0e5, 2.0e5, p)
    plant = TruthPlant(p, y0, sample_time=2e-2, n_substeps=20)
    diff = []
    for _ in range(30000 // 2):  # 300 s
        plant.step(0.0)
        diff.append(plant.y[IPA] - plant.y[IPB])
    diff = np.array(diff)
    assert np.all(np.diff(diff) < 0) or np.all(np.diff(diff[diff > 1.0]) < 0)
    assert diff[49] > 0.5 * 3.0e5  # after 1 s: still more than half the difference (slow)
    m_total = y0[IMA] + y0[IMB]
    assert plant.y[IMA] + plant.y[IMB] == pytest.approx(m_total, rel=1e-12)
    va, vb = chamber_volumes(0.075, p.cylinder)
    p_final = m_total * p.gas_constant * p.wall_temperature / (va + vb)
    assert plant.y[IPA] == pytest.approx(p_final, rel=5e-3)
    assert plant.y[IPB] == pytest.approx(p_final, rel=5e-3)


def test_valve_null_leak_drives_both_chambers_to_the_null_pressure():
    """Equal clearance leaks to supply and exhaust: P_null solves P_s Psi(P/P_s) = P Psi(P_atm/P)."""
    eff = PneumaticTruthEffects.only("valve_null_leak_area", "heat_transfer_coefficient")
    p = plant_parameters(RIG, eff, seed=0, piston_locked=True)
    ps, patm, g = p.supply_pressure, p.atmospheric_pressure, p.gamma
    p_null = brentq(lambda q: ps * flow_function(q / ps, g) - q * flow_function(patm / q, g), 1.01 * patm, ps * 0.999)
    plant = TruthPlant(p, initial_state(0.075, 1.2e5, 7.0e5, p), sample_time=1e-2, n_substeps=20)
    run(plant, 0.0, 6000)  # 60 s
    assert plant.y[IPA] == pytest.approx(p_null, rel=2e-3)
    assert plant.y[IPB] == pytest.approx(p_null, rel=2e-3)


def test_cd_falloff_keeps_the_average_and_lowers_small_openings():
    p = plant_parameters(RIG, PneumaticTruthEffects.only("cd_falloff_fraction"), seed=0)
    areas = np.linspace(0, p.valve.max_area, 20001)
    cd = np.array([discharge_coefficient(a, p) for a in areas])
    mean = np.trapezoid(cd, areas) / p.valve.max_area
    assert mean == pytest.approx(RIG.valve.discharge_coefficient, rel=1e-6)
    assert discharge_coefficient(0.05 * p.valve.max_area, p) < 0.5 * RIG.valve.discharge_coefficient
    assert cd_peak_for_average(0.7, 0.0, 2e-6) == 0.7
    # and so the flow at a small opening is less than with the constant average Cd
    q = plant_parameters(RIG, NONE, seed=0)
    s = area_to_spool(0.05 * p.valve.max_area, p.valve)
    assert abs(valve_effective_area(s, p)) < 0.6 * abs(valve_effective_area(s, q))


def test_spool_dynamics_follow_a_second_order_step():
    """2nd-order spool loop: step response matches 1 - e^{-z w t}(cos wd t + z/sqrt(1-z^2) sin wd t)."""
    eff = PneumaticTruthEffects.only("spool_bandwidth_hz")
    p = plant_parameters(RIG, eff, seed=0, piston_locked=True)
    plant = TruthPlant(p, initial_state(0.075, 4e5, 4e5, p))
    u = 0.5e-3
    states = run(plant, u, 30)
    t = np.arange(31) * 1e-3
    w, z = p.spool_omega, p.spool_damping
    wd = w * math.sqrt(1 - z * z)
    expected = u * (1 - np.exp(-z * w * t) * (np.cos(wd * t) + z / math.sqrt(1 - z * z) * np.sin(wd * t)))
    assert np.max(np.abs(states[:, 6] - expected)) < 1e-9


def test_tube_delay_shifts_the_chamber_response_by_L_over_c():
    """Piston held, spool stepped from rest: with the tubes' delay the chamber pressure is the
    undelayed response shifted by tau = L/c (the chamber dynamics are time-invariant)."""
    eff = PneumaticTruthEffects.only("tube_length", "spool_bandwidth_hz")
    dt = 5e-5  # one 50 us substep per sample, so the shift is a whole number of samples
    p = plant_parameters(RIG, eff, seed=0, substep=dt, piston_locked=True)
    q = plant_parameters(RIG, PneumaticTruthEffects.only("spool_bandwidth_hz"), seed=0, substep=dt,
                         piston_locked=True)
    sound = math.sqrt(p.gamma * p.gas_constant * p.supply_temperature)
    assert p.delay_substeps * dt == pytest.approx(eff.tube_length / sound, abs=0.5 * dt)
    shift = p.delay_substeps
    y0 = initial_state(0.075, 2e5, 6e5, p)
    delayed = run(TruthPlant(p, y0, dt, 1), 0.5e-3, 200)
    direct = run(TruthPlant(q, y0, dt, 1), 0.5e-3, 200)
    assert np.all(delayed[: shift + 1, IPA] == y0[IPA])
    assert delayed[-1, IPA] - y0[IPA] > 2e4  # the chamber did charge
    # equal up to the linear interpolation of the buffered opening at RK4 midpoints (O(h^2))
    assert np.max(np.abs(delayed[shift:, IPA] - direct[: len(direct) - shift, IPA])) < 1.0
    assert np.max(np.abs(delayed[shift:, IPB] - direct[: len(direct) - shift, IPB])) < 1.0


def test_stribeck_static_friction_holds_a_force_between_coulomb_and_static():
    """A net force of 1.25 F_c (F_c < 1.25 F_c < F_s = 1.5 F_c) cannot break the piston loose with
    Stribeck on, but moves it with Coulomb friction only."""
    eff = PneumaticTruthEffects.only("static_friction_excess")
    x0 = 0.075
    for effects, moves in ((eff, False), (NONE, True)):
        p = plant_parameters(RIG, effects, seed=0)
        pb = 4.0e5
        pa = (pb * p.cylinder.area_b + p.atmospheric_pressure * p.cylinder.rod_area) / p.cylinder.area_a
        plant = TruthPlant(p, initial_state(x0, pa, pb, p))
        states = run(plant, 0.0, 200, force=1.25 * RIG.load.coulomb_friction)
        assert (abs(states[-1, IX] - x0) > 1e-4) == moves


def test_scatter_is_seeded_and_within_its_bounds():
    eff = PneumaticTruthEffects()
    a, b = plant_parameters(RIG, eff, seed=11), plant_parameters(RIG, eff, seed=11)
    c = plant_parameters(RIG, eff, seed=12)
    assert a == b and a != c
    for seed in range(20):
        q = plant_parameters(RIG, eff, seed=seed)
        assert abs(q.load.mass / RIG.load.mass - 1) <= eff.mass_scatter
        assert abs(q.load.coulomb_friction / RIG.load.coulomb_friction - 1) <= eff.friction_scatter
        assert abs(q.valve.discharge_coefficient / RIG.valve.discharge_coefficient - 1) <= eff.cd_scatter
    n = plant_parameters(RIG, NONE, seed=11)
    assert n.load == RIG.load and n.valve.discharge_coefficient == RIG.valve.discharge_coefficient
