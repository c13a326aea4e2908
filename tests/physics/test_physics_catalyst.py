"""Catalyst pack (Ch. II eqs. 19-23, 27, 33) and the chemofluidic pressure rises of FIGURES.md."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from pipeline.physics.catalyst import catalyst_pack_rates, catalyst_pack_step
from pipeline.physics.chamber import energy_pressure_rate
from pipeline.physics.liquid import inlet_mass_flow
from pipeline.physics.params import load_rig
from pipeline.physics.thermochem import (
    adiabatic_decomposition_temperature,
    arrhenius_time_constant,
    heat_of_decomposition,
)

T_REF = 273.15


@pytest.fixture(scope="module")
def rig():
    return load_rig("ch2_vessel")


def test_steady_state_of_the_pack(rig):
    p = rig.propellant
    tau = arrhenius_time_constant(p.pre_exponential_factor, p.activation_energy, p.catalyst_temperature)
    mdot = 1.4e-4
    dm, q_d, h_out = catalyst_pack_rates(mdot * tau, mdot, p, p.catalyst_temperature)
    dh = heat_of_decomposition(p.mass_fraction_h2o2)
    assert dm == pytest.approx(0.0, abs=1e-12 * mdot)
    assert q_d == pytest.approx(dh * mdot, rel=1e-12)
    assert h_out == pytest.approx(mdot * (p.specific_heat * (p.inlet_temperature - T_REF)
                                          + (1 - p.catalyst_heat_loss) * dh), rel=1e-12)


def test_step_response_is_first_order_lag(rig):
    """Eq. (23): Q_D / mdot_in = Delta H_r / (tau s + 1): from an empty pack Q_D = dH mdot (1 - e^{-t/tau})."""
    p = rig.propellant
    temperature = 343.0
    tau = arrhenius_time_constant(p.pre_exponential_factor, p.activation_energy, temperature)
    mdot = 2.5e-4
    t = np.linspace(0.0, 5 * tau, 30)
    sol = solve_ivp(lambda _t, y: [catalyst_pack_rates(y[0], mdot, p, temperature)[0]],
                    (0.0, t[-1]), [0.0], t_eval=t, rtol=1e-10, atol=1e-15)
    q_d = np.array([catalyst_pack_rates(m, mdot, p, temperature)[1] for m in sol.y[0]])
    expected = heat_of_decomposition(p.mass_fraction_h2o2) * mdot * (1 - np.exp(-t / tau))
    np.testing.assert_allclose(q_d, expected, rtol=1e-7, atol=1e-9)


def test_exact_step_matches_closed_form_and_conserves_energy(rig):
    p = rig.propellant
    temperature, dt, mdot = 350.0, 1e-3, 2e-4
    tau = arrhenius_time_constant(p.pre_exponential_factor, p.activation_energy, temperature)
    m, released = 0.0, 0.0
    for _ in range(40):
        m, q_d, _h = catalyst_pack_step(m, mdot, p, temperature, dt)
        released += q_d * dt
    t = 40 * dt
    assert m == pytest.approx(mdot * tau * (1 - math.exp(-t / tau)), rel=1e-10)
    assert released == pytest.approx(heat_of_decomposition(p.mass_fraction_h2o2) * (mdot * t - m), rel=1e-10)
    # a hot bed (tau = 2.6 us) with a 1 ms step stays stable and sits at the steady state
    m_hot, q_hot, _ = catalyst_pack_step(0.0, mdot, p, 450.0, dt)
    tau_hot = arrhenius_time_constant(p.pre_exponential_factor, p.activation_energy, 450.0)
    assert m_hot == pytest.approx(mdot * tau_hot, rel=1e-9)
    assert q_hot == pytest.approx(heat_of_decomposition(p.mass_fraction_h2o2) * mdot, rel=1e-2)


def test_vessel_heating_rate_before_losses(rig):
    """FIGURES.md: the 300 cm3 vessel heats at about 280 kPa/s at a 589 kPa drop, before losses.

    With the liquid term C_p (T_in - 0 degC) it is 288 kPa/s (+3%); with C_p T_in in kelvin
    it would be 412 kPa/s, so the 0 degC reference is the one the dissertation's numbers imply.
    """
    p = rig.propellant
    mdot = inlet_mass_flow(p, 589e3, 0.0)
    tau = arrhenius_time_constant(p.pre_exponential_factor, p.activation_energy, p.catalyst_temperature)
    _dm, _q, h_out = catalyst_pack_rates(mdot * tau, mdot, p, p.catalyst_temperature)
    slope = energy_pressure_rate(2e5, rig.volume, 0.0, h_out, 0.0, 0.0, rig.products.gas.gamma)
    assert slope == pytest.approx(280e3, rel=0.05)


@pytest.mark.parametrize("volume, rise", [(14.5e-6, 0.5e6), (58e-6, 0.13e6)])
def test_one_50ms_pulse_into_held_cylinder(volume, rise):
    """FIGURES.md: one 50 ms pulse at 2.07 MPa gauge raises 14.5 cm3 by ~0.5 MPa, 58 cm3 by ~0.13 MPa.

    No chamber heat loss (k_cat stays: it is part of the pack).  The end pressure
    must also close the energy balance exactly: Delta(P V)/(gamma-1) = integral of H_out.
    """
    rig = load_rig("ch2_cylinder")
    p, gamma = rig.propellant, rig.products.gas.gamma

    def rhs(t, y):
        m_cat, pressure, _m_in, _energy = y
        mdot = inlet_mass_flow(p, p.tank_pressure, pressure) if t < 0.05 else 0.0
        dm, _q, h_out = catalyst_pack_rates(m_cat, mdot, p, p.catalyst_temperature)
        return [dm, energy_pressure_rate(pressure, volume, 0.0, h_out, 0.0, 0.0, gamma), mdot, h_out]

    p0 = rig.atmospheric_pressure
    first = solve_ivp(rhs, (0.0, 0.05), [0.0, p0, 0.0, 0.0], rtol=1e-9, atol=[1e-14, 1e-2, 1e-14, 1e-9])
    sol = solve_ivp(rhs, (0.05, 0.3), first.y[:, -1], rtol=1e-9, atol=[1e-14, 1e-2, 1e-14, 1e-9])
    m_cat, pressure, m_in, energy = sol.y[:, -1]
    assert m_cat < 1e-6 * m_in  # 0.25 s is ~28 time constants at 350 K: all decomposed
    assert pressure - p0 == pytest.approx(rise, rel=0.10)
    assert (pressure - p0) * volume / (gamma - 1) == pytest.approx(energy, rel=1e-6)
    dh = heat_of_decomposition(p.mass_fraction_h2o2)
    per_kg = p.specific_heat * (p.inlet_temperature - T_REF) + (1 - p.catalyst_heat_loss) * dh
    assert energy == pytest.approx(m_in * per_kg, rel=1e-6)


def test_implied_gas_temperature_versus_adiabatic_decomposition(rig):
    """Documented in catalyst.py: T = (gamma-1) h_in / R_m = 1590 K vs ~506-540 K physically."""
    p, gas = rig.propellant, rig.products.gas
    h_in = p.specific_heat * (p.inlet_temperature - T_REF) + (1 - p.catalyst_heat_loss) * heat_of_decomposition(
        p.mass_fraction_h2o2)
    implied = (gas.gamma - 1) * h_in / gas.gas_constant
    assert implied == pytest.approx(1590.0, abs=5.0)
    assert implied / adiabatic_decomposition_temperature(p.mass_fraction_h2o2) > 2.5
