"""Closed-form checks of the compressible-flow and chamber laws (orifice.py, chamber.py).

Charging and blowdown of a rigid vessel through a choked orifice have exact
solutions; solve_ivp with tight tolerances integrates the library's rate
functions and must reproduce them.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from pipeline.physics.chamber import energy_pressure_rate, pneumatic_pressure_rate
from pipeline.physics.orifice import (
    critical_pressure_ratio,
    flow_function,
    orifice_mass_flow,
    valve_chamber_mass_flow,
)

R_AIR, GAMMA_AIR, T_AIR = 287.05, 1.4, 293.15
CD, AREA = 0.7, 2.4e-6
VOLUME = 50e-6


def choked_flux_from_throat(p0: float, t0: float, r: float, gamma: float) -> float:
    """Mass flux rho* v* [kg/(s m^2)] at a sonic throat, from isentropic stagnation relations."""
    t_star = t0 * 2.0 / (gamma + 1.0)
    p_star = p0 * (2.0 / (gamma + 1.0)) ** (gamma / (gamma - 1.0))
    return p_star / (r * t_star) * math.sqrt(gamma * r * t_star)


def test_critical_pressure_ratios():
    assert critical_pressure_ratio(1.4) == pytest.approx(0.5283, abs=5e-5)
    assert critical_pressure_ratio(1.327) == pytest.approx(0.5409, abs=5e-5)
    assert round(float(critical_pressure_ratio(1.327)), 3) == 0.541  # Table 2-1 P_cr


@pytest.mark.parametrize("gamma", [1.4, 1.327])
def test_choked_flow_equals_sonic_throat_flux(gamma):
    p0, t0, r = 7e5, 440.0, 394.96
    expected = CD * AREA * choked_flux_from_throat(p0, t0, r, gamma)
    assert orifice_mass_flow(CD * AREA, p0, 1e5, t0, r, gamma) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("gamma", [1.4, 1.327])
def test_flow_continuous_at_choke_boundary_and_monotone(gamma):
    r_cr = critical_pressure_ratio(gamma)
    below, above = flow_function(r_cr * (1 - 1e-9), gamma), flow_function(r_cr * (1 + 1e-9), gamma)
    assert above == pytest.approx(below, rel=1e-8)
    # the unchoked law has its maximum at r_cr: flow never rises with downstream pressure
    r = np.linspace(0.0, 1.0, 20001)
    psi = flow_function(r, gamma)
    assert np.all(np.diff(psi) <= 1e-15)
    assert psi[-1] == 0.0


def test_flow_continuous_and_odd_at_zero_pressure_difference():
    p = 4e5
    for dp in (1e2, 1.0, 1e-2):
        forward = orifice_mass_flow(CD * AREA, p + dp, p, T_AIR, R_AIR, GAMMA_AIR)
        backward = orifice_mass_flow(CD * AREA, p, p + dp, T_AIR, R_AIR, GAMMA_AIR)
        assert forward > 0 and backward == pytest.approx(-forward, rel=1e-6)
    # near dp = 0 the flow goes like sqrt(dp): a hundredfold smaller dp, tenfold smaller flow
    f1 = orifice_mass_flow(CD * AREA, p + 1.0, p, T_AIR, R_AIR, GAMMA_AIR)
    f2 = orifice_mass_flow(CD * AREA, p + 0.01, p, T_AIR, R_AIR, GAMMA_AIR)
    assert f1 / f2 == pytest.approx(10.0, rel=1e-3)
    assert orifice_mass_flow(CD * AREA, p, p, T_AIR, R_AIR, GAMMA_AIR) == 0.0


def test_valve_flow_continuous_through_zero_area_and_signs():
    ps, pe, pc = 7.2e5, 1.013e5, 3e5
    tiny = 1e-15
    charge = valve_chamber_mass_flow(tiny, CD, pc, ps, pe, T_AIR, R_AIR, GAMMA_AIR)
    discharge = valve_chamber_mass_flow(-tiny, CD, pc, ps, pe, T_AIR, R_AIR, GAMMA_AIR)
    assert 0.0 < charge < 1e-9 and -1e-9 < discharge < 0.0
    assert valve_chamber_mass_flow(0.0, CD, pc, ps, pe, T_AIR, R_AIR, GAMMA_AIR) == 0.0


def test_choked_charging_slope_of_rigid_vessel():
    """dP/dt = gamma sqrt(R T_s) Cd A C1 P_s / V exactly while P/P_s < r_cr (Ch. III eqs. 2, 3).

    C1 = sqrt(gamma (2/(gamma+1))^((gamma+1)/(gamma-1))) (R moved out of the root).
    """
    ps = 7.21325e5
    c1 = math.sqrt(GAMMA_AIR * (2 / (GAMMA_AIR + 1)) ** ((GAMMA_AIR + 1) / (GAMMA_AIR - 1)))
    expected = GAMMA_AIR * math.sqrt(R_AIR * T_AIR) * CD * AREA * c1 * ps / VOLUME
    for pc in (1.0e5, 2.0e5, 0.5 * ps):
        mdot = valve_chamber_mass_flow(AREA, CD, pc, ps, 1.01325e5, T_AIR, R_AIR, GAMMA_AIR)
        slope = pneumatic_pressure_rate(pc, VOLUME, 0.0, mdot, R_AIR, T_AIR, GAMMA_AIR)
        assert slope == pytest.approx(expected, rel=1e-12)


def test_energy_form_reduces_to_pneumatic_form():
    """With H = c_p T mdot, c_p = gamma R/(gamma-1), eq. (47) is Ch. III eq. (2)."""
    cp = GAMMA_AIR * R_AIR / (GAMMA_AIR - 1)
    for p, v, vdot, mdot in [(3e5, 40e-6, 1e-4, 2e-3), (2e5, 10e-6, -3e-5, -1e-3)]:
        h_in, h_out = (cp * T_AIR * mdot, 0.0) if mdot > 0 else (0.0, -cp * T_AIR * mdot)
        assert energy_pressure_rate(p, v, vdot, h_in, h_out, 0.0, GAMMA_AIR) == pytest.approx(
            pneumatic_pressure_rate(p, v, vdot, mdot, R_AIR, T_AIR, GAMMA_AIR), rel=1e-12)


@pytest.mark.parametrize("gamma, r_gas, t0", [(1.4, R_AIR, T_AIR), (1.327, 394.96, 440.0)])
def test_adiabatic_choked_blowdown(gamma, r_gas, t0):
    """Rigid vessel emptying through a choked orifice, adiabatic (first law with the gas's own T).

    States P and m; T = P V/(m R); mdot = -Cd A P Psi*/sqrt(R T); dP/dt from
    energy_pressure_rate with H_out = c_p T |mdot|.  The gas left behind
    expands isentropically, T = T0 (P/P0)^((gamma-1)/gamma), so
    dP/dt = -(gamma sqrt(R T0) Cd A Psi*/V) P (P/P0)^((gamma-1)/(2 gamma)), whose solution is
    P = P0 [1 + (gamma-1)/2 t/tau]^(-2 gamma/(gamma-1)),  tau = V / (Cd A Psi* sqrt(R T0)),
    Psi* = sqrt(gamma (2/(gamma+1))^((gamma+1)/(gamma-1))).  Valid while P > P_e / r_cr.
    """
    p0, pe = 10e5, 1e5
    cp = gamma * r_gas / (gamma - 1)
    m0 = p0 * VOLUME / (r_gas * t0)
    psi = math.sqrt(gamma * (2 / (gamma + 1)) ** ((gamma + 1) / (gamma - 1)))
    tau = VOLUME / (CD * AREA * psi * math.sqrt(r_gas * t0))
    n = (gamma - 1) / (2 * gamma)
    y_end = 1.05 * (pe / critical_pressure_ratio(gamma)) / p0
    t_end = (y_end ** (-n) - 1) * 2 * tau / (gamma - 1)

    def rhs(_t, y):
        p, m = y
        temperature = p * VOLUME / (m * r_gas)
        mdot = valve_chamber_mass_flow(-AREA, CD, p, 7e5, pe, temperature, r_gas, gamma)
        return [energy_pressure_rate(p, VOLUME, 0.0, 0.0, -cp * temperature * mdot, 0.0, gamma), mdot]

    t = np.linspace(0.0, t_end, 60)
    sol = solve_ivp(rhs, (0.0, t_end), [p0, m0], t_eval=t, rtol=1e-11, atol=[1e-6, 1e-16], method="DOP853")
    exact = p0 * (1 + (gamma - 1) / 2 * t / tau) ** (-2 * gamma / (gamma - 1))
    np.testing.assert_allclose(sol.y[0], exact, rtol=1e-8)
    temperature = sol.y[0] * VOLUME / (sol.y[1] * r_gas)
    np.testing.assert_allclose(temperature, t0 * (sol.y[0] / p0) ** ((gamma - 1) / gamma), rtol=1e-8)


def test_isothermal_choked_blowdown_is_exponential():
    """gamma = 1 in the chamber law (Ch. III eq. 4, isothermal): P = P0 exp(-t/tau), same tau."""
    p0, pe = 8e5, 1e5
    psi = math.sqrt(GAMMA_AIR * (2 / (GAMMA_AIR + 1)) ** ((GAMMA_AIR + 1) / (GAMMA_AIR - 1)))
    tau = VOLUME / (CD * AREA * psi * math.sqrt(R_AIR * T_AIR))
    t_end = tau * math.log(p0 / (1.05 * pe / critical_pressure_ratio(GAMMA_AIR)))

    def rhs(_t, y):
        mdot = valve_chamber_mass_flow(-AREA, CD, y[0], 7e5, pe, T_AIR, R_AIR, GAMMA_AIR)
        return [pneumatic_pressure_rate(y[0], VOLUME, 0.0, mdot, R_AIR, T_AIR, 1.0)]

    t = np.linspace(0.0, t_end, 40)
    sol = solve_ivp(rhs, (0.0, t_end), [p0], t_eval=t, rtol=1e-11, atol=1e-6, method="DOP853")
    np.testing.assert_allclose(sol.y[0], p0 * np.exp(-t / tau), rtol=1e-8)
