"""Charging a hot-gas volume with decomposition products: the dissertation's ideal gas vs real steam (ours).

The Ch. IV reservoir predictor (eqs. 9-12) and chamber energy balance (eq. 6) both rest on the
ideal-gas first law of a rigid volume V charged with an enthalpy h_in per kg:

    dP/dm = (gamma - 1) h_in / V                                                  (ideal gas, eqs. 6, 10)

(eq. 10's gain b takes h_in = (1 - k_cat) Delta H_r, liquid-water product).  For the real mixture of
:mod:`pipeline.physics.real_steam` (ideal-gas O2, IAPWS-95 water, formation-basis energies) the
same balance, dU = h_in dm with the products' composition, is evaluated at the volume's state:
:func:`charging_gain` is the central difference of :func:`pipeline.physics.real_steam.mixture_state`
over a small charge.  For an ideal gas with u(T) the difference has the closed form

    dP/dm = (R / V) [T + (h_in - u(T)) / c_v(T)]                                  (1)

(checked in the tests in the dilute limit).  Saturation: the steam's partial pressure
p_w = y_w p (Dalton, y_w the water's mole fraction of the products) condenses on any surface below
T_sat(p_w); a rigid volume cooled at constant composition starts condensing at the dew temperature
where the water's density m_w / V equals the saturated vapour's (:func:`constant_volume_dew_temperature`).
Plain Python over CoolProp (as :mod:`pipeline.physics.real_steam`); SI units.
"""

from __future__ import annotations

from typing import NamedTuple

from pipeline.physics.real_steam import (mixture_internal_energy, mixture_state, product_enthalpy_real)
from pipeline.physics.thermochem import MOLAR_MASS_H2O, MOLAR_MASS_O2, product_mass_fractions

__all__ = ["steam_mole_fraction", "saturation_temperature", "ProductsCharge", "products_at", "charging_gain",
           "ideal_gas_charging_gain", "constant_volume_dew_temperature", "throttled_temperature"]


def steam_mole_fraction(mass_fraction_h2o2: float) -> float:
    """y_w: mole fraction of water in the products of a solution of ``mass_fraction_h2o2`` (Ch. II eq. 16)."""
    x_w, x_o2 = product_mass_fractions(float(mass_fraction_h2o2))
    n_w, n_o2 = x_w / MOLAR_MASS_H2O, x_o2 / MOLAR_MASS_O2
    return n_w / (n_w + n_o2)


def saturation_temperature(pressure: float) -> float:
    """T_sat(p) of water [K], IAPWS-95 (CoolProp)."""
    from CoolProp.CoolProp import PropsSI

    return float(PropsSI("T", "P", float(pressure), "Q", 1.0, "Water"))


class ProductsCharge(NamedTuple):
    """Products filling a volume at (p, T): masses [kg] and internal energy [J] (formation basis)."""

    m_o2: float
    m_w: float
    internal_energy: float
    volume: float


def products_at(mass_fraction_h2o2: float, pressure: float, temperature: float, volume: float) -> ProductsCharge:
    """The mass of products (their composition) that fills ``volume`` at ``pressure`` and ``temperature``."""
    from scipy.optimize import brentq

    x_w, x_o2 = product_mass_fractions(float(mass_fraction_h2o2))

    def excess(m: float) -> float:
        u = mixture_internal_energy(temperature, x_o2 * m, x_w * m, volume)
        return mixture_state(x_o2 * m, x_w * m, u, volume, temperature_guess=temperature).pressure - pressure

    ideal = pressure * volume / (8.314462618 / (x_w * MOLAR_MASS_H2O + x_o2 * MOLAR_MASS_O2) * temperature)
    m = brentq(excess, 0.2 * ideal, 5.0 * ideal, xtol=1e-15, rtol=1e-12)
    return ProductsCharge(x_o2 * m, x_w * m, mixture_internal_energy(temperature, x_o2 * m, x_w * m, volume), volume)


def charging_gain(mass_fraction_h2o2: float, state: ProductsCharge, inflow_enthalpy: float,
                  relative_step: float = 1e-5) -> float:
    """dP/dm [Pa/kg] of a rigid volume in ``state`` charged with products of ``inflow_enthalpy`` [J/kg]
    (formation basis), adiabatically: central difference of the real-mixture state (module doc)."""
    x_w, x_o2 = product_mass_fractions(float(mass_fraction_h2o2))
    dm = relative_step * (state.m_o2 + state.m_w)
    p = []
    for sign in (-1.0, 1.0):
        s = mixture_state(state.m_o2 + sign * x_o2 * dm, state.m_w + sign * x_w * dm,
                          state.internal_energy + sign * inflow_enthalpy * dm, state.volume)
        p.append(s.pressure)
    return (p[1] - p[0]) / (2.0 * dm)


def ideal_gas_charging_gain(gamma: float, inflow_enthalpy: float, volume: float) -> float:
    """(gamma - 1) h_in / V [Pa/kg]: the dissertation's rigid-volume first law (Ch. II eq. 47, Ch. IV eqs. 6, 10)."""
    return (gamma - 1.0) * inflow_enthalpy / volume


def constant_volume_dew_temperature(state: ProductsCharge) -> float:
    """T [K] at which the water of ``state`` starts to condense when the volume cools at constant composition."""
    from CoolProp.CoolProp import PropsSI

    return float(PropsSI("T", "Dmass", state.m_w / state.volume, "Q", 1.0, "Water"))


def throttled_temperature(mass_fraction_h2o2: float, temperature: float, pressure: float,
                          downstream_pressure: float) -> float:
    """T [K] of the products after an adiabatic valve (isenthalpic) from (T, p) to ``downstream_pressure``."""
    from scipy.optimize import brentq

    h = product_enthalpy_real(mass_fraction_h2o2, temperature, pressure)
    return brentq(lambda t: product_enthalpy_real(mass_fraction_h2o2, t, downstream_pressure) - h,
                  max(280.0, temperature - 200.0), temperature + 200.0, xtol=1e-9)
