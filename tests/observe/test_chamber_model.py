"""Our observer chamber model (pipeline.observe.chamber_model) against closed forms, conservation laws,
an independent ODE reference, and the dissertation's isothermal observer as its h -> infinity limit."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from pipeline.errors import BadInputError
from pipeline.observe.chamber_model import (ChamberModel, chamber_wall_area, read_chamber_model,
                                            resolve_chamber_model, simulate_chamber_model)
from pipeline.observe.energy import energy_observer_pneumatic
from pipeline.physics.chamber import chamber_volumes
from pipeline.physics.orifice import orifice_mass_flow
from pipeline.physics.params import load_rig

RIG = load_rig("festo_slt20")
R, G, TW = RIG.gas.gas_constant, RIG.gas.gamma, RIG.gas.temperature
CYL = RIG.cylinder


def _held(n, x0=0.06):
    t = np.arange(n) * 1e-3
    return t, np.full(n, x0), np.zeros(n), np.zeros(n)


@pytest.mark.parametrize("rig_name", ["festo_slt20", "ch4_centralized"])
def test_wall_heat_relaxes_a_sealed_chamber_with_time_constant_m_cv_over_h_aw(rig_name):
    """Constant volume, no flow: dT/dt = -h A_w (T - T_w) / (m c_v), T - T_w decays as exp(-t / tau); on the
    Ch. III rig (T_w its gas temperature) and the Ch. IV one (the products' gas, T_w the ambient)."""
    rig = load_rig(rig_name)
    gas = getattr(rig, "gas", None) or rig.products.gas
    t_wall = TW if rig_name == "festo_slt20" else rig.propellant.inlet_temperature
    t, x, v, area = _held(3001)
    h = 40.0 if rig_name == "festo_slt20" else 6.0
    t0s = (340.0, 260.0) if rig_name == "festo_slt20" else (900.0, 700.0)
    pa, pb, ta, tb = simulate_chamber_model(t, x, v, area, 1e5, rig, ChamberModel(h, 0.0, 0.0),
                                            initial_pressure=(5e5, 3e5), initial_temperature=t0s)
    cyl = rig.cylinder
    va, vb = chamber_volumes(0.06, cyl)
    cv = gas.gas_constant / (gas.gamma - 1.0)
    for p0, t0, temp, vol, area_c in ((5e5, t0s[0], ta, va, cyl.area_a), (3e5, t0s[1], tb, vb, cyl.area_b)):
        m = p0 * vol / (gas.gas_constant * t0)
        tau = m * cv / (h * chamber_wall_area(vol, area_c, cyl.area_a))
        np.testing.assert_allclose(temp, t_wall + (t0 - t_wall) * np.exp(-t / tau), rtol=1e-9)
    assert abs(ta[-1] - t_wall) < 0.5 * abs(t0s[0] - t_wall)  # more than a time constant: the test sees the decay
    # the mass stays: P / T constant
    np.testing.assert_allclose(pa / ta, pa[0] / ta[0], rtol=1e-12)


def test_adiabatic_choked_blowdown_through_the_land_leak_is_the_closed_form():
    """h = 0, both land-leak paths to ~vacuum: P/P0 = (1 + (g-1)/2 * A psi* sqrt(R T0)/V * t)^(-2g/(g-1))."""
    rig = RIG._replace(atmospheric_pressure=50.0)
    n = 3001
    t, x, v, area = _held(n)
    land = 2e-8
    pa, pb, ta, tb = simulate_chamber_model(t, x, v, area, 50.0, rig, ChamberModel(0.0, land, 0.0),
                                            initial_pressure=(5e5, 5e5))
    va, _ = chamber_volumes(0.06, CYL)
    psi = math.sqrt(G * (2 / (G + 1)) ** ((G + 1) / (G - 1)))
    k = 2 * land * psi * math.sqrt(R * TW) / va
    closed = 5e5 * (1 + 0.5 * (G - 1) * k * t) ** (-2 * G / (G - 1))
    assert closed[-1] > 200.0  # still choked at the end
    np.testing.assert_allclose(pa, closed, rtol=1e-7)
    np.testing.assert_allclose(ta, TW * (pa / 5e5) ** ((G - 1) / G), rtol=1e-7)


def test_piston_leak_conserves_mass_and_internal_energy_and_equalises():
    t, x, v, area = _held(20001)
    pa, pb, ta, tb = simulate_chamber_model(t, x, v, area, 1e5, RIG, ChamberModel(0.0, 0.0, 3e-8),
                                            initial_pressure=(2e5, 6e5))
    va, vb = chamber_volumes(0.06, CYL)
    mass = pa * va / (R * ta) + pb * vb / (R * tb)
    energy = (pa * va + pb * vb) / (G - 1.0)
    np.testing.assert_allclose(mass, mass[0], rtol=1e-9)
    np.testing.assert_allclose(energy, energy[0], rtol=1e-12)
    assert abs(pa[-1] - pb[-1]) < 1.0 and pa[-1] > 2e5


def _reference_rhs(y, va, vb, dva, dvb, eff, ps, model):
    """An independent numpy statement of eqs. (C1)-(C3) for the reference solution."""
    pa, ma, pb, mb = y
    ta, tb = pa * va / (ma * R), pb * vb / (mb * R)
    patm, land, piston, h = RIG.atmospheric_pressure, model.land_leak_area, model.piston_leak_area, \
        model.heat_transfer_coefficient

    def flow(a, p_ext, t_ext, p, t_ch):
        t_up = t_ext if p_ext >= p else t_ch
        m = orifice_mass_flow(a, p_ext, p, t_up, R, G)
        return m, t_up * m

    to_a, to_b = max(eff, 0.0), max(-eff, 0.0)
    flows_a = [flow(to_a + land, ps, TW, pa, ta), flow(to_b + land, patm, TW, pa, ta), flow(piston, pb, tb, pa, ta)]
    flows_b = [flow(to_b + land, ps, TW, pb, tb), flow(to_a + land, patm, TW, pb, tb)]
    m5, e5 = flows_a[2]
    flows_b.append((-m5, -e5))
    out = []
    for p, vol, dv, t_ch, flows, a_ch in ((pa, va, dva, ta, flows_a, CYL.area_a), (pb, vb, dvb, tb, flows_b, CYL.area_b)):
        q = h * (2 * CYL.area_a + 2 * math.sqrt(math.pi * CYL.area_a) * vol / a_ch) * (t_ch - TW)
        out += [(G * R * sum(e for _, e in flows) - (G - 1) * q - G * p * dv) / vol, sum(m for m, _ in flows)]
    return [out[0], out[1], out[2], out[3]]


def _moving_log(seconds=1.5):
    t = np.arange(0.0, seconds, 1e-3)
    x = 0.075 + 0.04 * np.sin(2 * np.pi * 1.5 * t)
    v = 0.04 * 2 * np.pi * 1.5 * np.cos(2 * np.pi * 1.5 * t)
    area = RIG.valve.max_area * (0.3 * np.sin(2 * np.pi * 1.5 * t + 0.4) + 0.02 * np.sin(2 * np.pi * 40 * t))
    return t, x, v, area


def test_against_an_independent_dop853_reference_with_held_inputs():
    """Inputs held per sample, the position x_k + v_k tau inside it: the RK4 kernel within 5 Pa of DOP853."""
    t, x, v, area = _moving_log(0.6)
    model = ChamberModel(45.0, 1.5e-8, 2e-9)
    ps = RIG.supply_pressure
    pa, pb, ta, tb = simulate_chamber_model(t, x, v, area, ps, RIG, model, initial_pressure=(3e5, 4e5))
    va, vb = chamber_volumes(x[0], CYL)
    y = np.array([3e5, 3e5 * va / (R * TW), 4e5, 4e5 * vb / (R * TW)])
    ref = [y[0]]
    cd = RIG.valve.discharge_coefficient
    for k in range(t.size - 1):
        dva, dvb = CYL.area_a * v[k], -CYL.area_b * v[k]

        def rhs(tau, z, k=k, dva=dva, dvb=dvb):
            va, vb = chamber_volumes(x[k] + v[k] * tau, CYL)
            return _reference_rhs(z, va, vb, dva, dvb, cd * area[k], ps, model)

        sol = solve_ivp(rhs,
                        (0.0, 1e-3), y, method="DOP853", rtol=1e-11, atol=[1e-6, 1e-15, 1e-6, 1e-15])
        y = sol.y[:, -1]
        ref.append(y[0])
    assert np.max(np.abs(pa - np.array(ref))) < 5.0  # Pa, over pressures of 1e5 to 6e5


def test_large_h_is_the_dissertations_isothermal_observer():
    """h -> infinity holds T at the wall (= supply) temperature: eq. (4) of the energy observer.  Both integrate
    the held velocity (first order in the sample time), so they agree to O(dt): 5 times closer at dt / 5."""
    gaps = []
    for dt in (1e-3, 2e-4):
        t = np.arange(0.0, 0.5, dt)
        x = 0.075 + 0.04 * np.sin(2 * np.pi * 1.5 * t)
        v = 0.04 * 2 * np.pi * 1.5 * np.cos(2 * np.pi * 1.5 * t)
        area = RIG.valve.max_area * (0.3 * np.sin(2 * np.pi * 1.5 * t + 0.4) + 0.02 * np.sin(2 * np.pi * 40 * t))
        iso_a, iso_b = energy_observer_pneumatic(t, x, v, area, RIG.supply_pressure, RIG, initial_pressure=(3e5, 4e5))
        pa, pb, ta, tb = simulate_chamber_model(t, x, v, area, RIG.supply_pressure, RIG, ChamberModel(3e6, 0.0, 0.0),
                                                initial_pressure=(3e5, 4e5))
        assert np.max(np.abs(ta - TW)) < 0.05
        gaps.append(max(np.max(np.abs(pa - iso_a)), np.max(np.abs(pb - iso_b))))
    assert gaps[1] < 500.0 and 4.0 < gaps[0] / gaps[1] < 6.0
    _, _, ta0, _ = simulate_chamber_model(t, x, v, area, RIG.supply_pressure, RIG, ChamberModel(0.0, 0.0, 0.0),
                                          initial_pressure=(3e5, 4e5))
    assert np.max(np.abs(ta0 - TW)) > 20.0  # adiabatic: the gas temperature swings


def test_force_error_correction_pulls_towards_the_pressure_force():
    """With acceleration the observer is the force-error one: started wrong, it converges faster."""
    t, x, v, area = _moving_log(1.5)
    model = ChamberModel(30.0, 1e-8, 1e-9)
    truth_a, truth_b, _, _ = simulate_chamber_model(t, x, v, area, RIG.supply_pressure, RIG, model,
                                                    initial_pressure=(4e5, 4.5e5))
    a = np.gradient(v, t)
    load = RIG.load
    # motion consistent with the truth's pressures: choose the load force so eq. (1) holds (F_c sgn v etc.)
    force = truth_a * CYL.area_a - truth_b * CYL.area_b - RIG.atmospheric_pressure * CYL.rod_area
    accel = (force - load.viscous_friction * v - load.coulomb_friction * np.sign(v)) / load.mass
    est = simulate_chamber_model(t, x, v, area, RIG.supply_pressure, RIG, model, initial_pressure=1.2e5)
    cor = simulate_chamber_model(t, x, v, area, RIG.supply_pressure, RIG, model, initial_pressure=1.2e5,
                                 acceleration=accel)
    window = slice(200, 400)
    assert np.mean(np.abs(cor[0] - truth_a)[window]) < 0.8 * np.mean(np.abs(est[0] - truth_a)[window])
    assert a.shape == accel.shape


def test_chamber_model_file_and_bad_files(tmp_path):
    good = tmp_path / "m.toml"
    good.write_text("[valve_model]\ncd_peak = 0.7\nfalloff_fraction = 0.1\nspool_lag = 0.0\n"
                    "[chamber_model]\nheat_transfer_coefficient = { value = 25.0 }\nland_leak_area = 1e-8\n"
                    "piston_leak_area = 2e-9\n")
    m = read_chamber_model(good)
    assert (m.heat_transfer_coefficient, m.land_leak_area, m.piston_leak_area) == (25.0, 1e-8, 2e-9)
    (tmp_path / "none.toml").write_text("[valve_model]\ncd_peak = 0.7\n")
    with pytest.raises(BadInputError, match="none.toml: no \\[chamber_model\\] table"):
        read_chamber_model(tmp_path / "none.toml")
    (tmp_path / "neg.toml").write_text("[chamber_model]\nheat_transfer_coefficient = -1.0\n")
    with pytest.raises(BadInputError, match="neg.toml: chamber_model.heat_transfer_coefficient"):
        read_chamber_model(tmp_path / "neg.toml")
    (tmp_path / "broken.toml").write_text("[chamber_model\n")
    with pytest.raises(BadInputError, match="broken.toml"):
        read_chamber_model(tmp_path / "broken.toml")
    assert "identify LOG --also LOG... --valve-model --chamber-model" in resolve_chamber_model(
        None, RIG._replace(name="my_rig"))
    with pytest.raises(BadInputError, match="non-negative|finite and >= 0"):
        simulate_chamber_model(*_held(10), 1e5, RIG, ChamberModel(-1.0, 0.0, 0.0))
