"""Flow of an ideal gas through an orifice (isentropic converging nozzle).

Ch. III eq. (3), Ch. II eq. (52) and Ch. IV eq. (7) are the same law:

    mdot = Cd A p_u / sqrt(T) * sqrt(2 gamma / ((gamma - 1) R) * (r^(2/gamma) - r^((gamma+1)/gamma)))
           if r = p_d / p_u > r_cr  (unchoked)
    mdot = Cd A p_u / sqrt(T) * sqrt(gamma / R * (2/(gamma+1))^((gamma+1)/(gamma-1)))
           otherwise                (choked)

with the critical ratio r_cr = (2/(gamma+1))^(gamma/(gamma-1)).  The text's
choked branch (sqrt(2 gamma/(gamma+1) (2/(gamma+1))^(2/gamma-1)), no R) is a
typo: the form above is derived from the unchoked one at r = r_cr, so the two
branches meet continuously (tested).

All functions are numba ufuncs: they broadcast over numpy arrays like any
numpy function and can also be called with scalars from ``numba.njit`` code,
which is how the observers and the emulator use them.  Units are SI: Pa
absolute, K, J/(kg K), m^2, kg/s.
"""

from __future__ import annotations

import math

from numba import float64, vectorize

_SIG2 = [float64(float64)]


@vectorize(_SIG2, cache=True)
def critical_pressure_ratio(gamma: float) -> float:
    """Critical pressure ratio p_d/p_u at which the flow chokes.

    (2/(gamma+1))^(gamma/(gamma-1)); 0.5283 for gamma = 1.4 and 0.5409 for
    gamma = 1.327 (Table 2-1's P_cr = 0.541).  Ch. III eq. (3), condition.
    """
    return (2.0 / (gamma + 1.0)) ** (gamma / (gamma - 1.0))


@vectorize([float64(float64, float64)], cache=True)
def flow_function(pressure_ratio: float, gamma: float) -> float:
    """Dimensionless-per-R flow function Psi(r) so that mdot = Cd A p_u Psi / sqrt(R T).

    Psi = sqrt(2 gamma/(gamma-1) (r^(2/gamma) - r^((gamma+1)/gamma))) for r above
    the critical ratio, sqrt(gamma (2/(gamma+1))^((gamma+1)/(gamma-1))) below it,
    and 0 for r >= 1.  Ch. III eq. (3) with R moved out of the root.
    """
    r = pressure_ratio
    if r >= 1.0:
        return 0.0
    if r < 0.0:
        r = 0.0
    r_cr = (2.0 / (gamma + 1.0)) ** (gamma / (gamma - 1.0))
    if r <= r_cr:
        return math.sqrt(gamma * (2.0 / (gamma + 1.0)) ** ((gamma + 1.0) / (gamma - 1.0)))
    return math.sqrt(2.0 * gamma / (gamma - 1.0) * (r ** (2.0 / gamma) - r ** ((gamma + 1.0) / gamma)))


@vectorize([float64(float64, float64, float64, float64, float64, float64)], cache=True)
def orifice_mass_flow(
    effective_area: float,
    pressure_1: float,
    pressure_2: float,
    temperature_upstream: float,
    gas_constant: float,
    gamma: float,
) -> float:
    """Mass flow from side 1 to side 2 through an orifice [kg/s], signed.

    Parameters:
        effective_area: Cd * A [m^2] (>= 0).
        pressure_1, pressure_2: absolute pressures on the two sides [Pa].
        temperature_upstream: stagnation temperature of the gas that flows [K].
        gas_constant: specific gas constant R [J/(kg K)].
        gamma: ratio of specific heats.

    Returns a positive flow when pressure_1 > pressure_2 and a negative one
    (flow from 2 to 1, with side 2 upstream) otherwise.  Ch. III eq. (3).
    """
    if effective_area <= 0.0:
        return 0.0
    if pressure_1 >= pressure_2:
        p_u = pressure_1
        p_d = pressure_2
        sign = 1.0
    else:
        p_u = pressure_2
        p_d = pressure_1
        sign = -1.0
    if p_u <= 0.0:
        return 0.0
    psi = flow_function(p_d / p_u, gamma)
    return sign * effective_area * p_u * psi / math.sqrt(gas_constant * temperature_upstream)


@vectorize([float64(float64, float64, float64, float64, float64, float64, float64, float64)], cache=True)
def valve_chamber_mass_flow(
    signed_area: float,
    discharge_coefficient: float,
    chamber_pressure: float,
    supply_pressure: float,
    exhaust_pressure: float,
    temperature: float,
    gas_constant: float,
    gamma: float,
) -> float:
    """Mass flow into a chamber through one side of a 4-way valve [kg/s].

    The signed-area convention of Ch. III eqs. (2), (23): a positive area
    connects the chamber to the supply (charging, mdot > 0 while the supply
    pressure is higher), a negative area connects it to the exhaust
    (discharging, mdot < 0).  Flow reverses if the pressures do.  The same
    ``temperature`` is used for the upstream gas either way, as the
    dissertation does (isothermal assumption of eq. 4).
    """
    if signed_area > 0.0:
        return orifice_mass_flow(discharge_coefficient * signed_area, supply_pressure, chamber_pressure,
                                 temperature, gas_constant, gamma)
    if signed_area < 0.0:
        return -orifice_mass_flow(-discharge_coefficient * signed_area, chamber_pressure, exhaust_pressure,
                                  temperature, gas_constant, gamma)
    return 0.0
