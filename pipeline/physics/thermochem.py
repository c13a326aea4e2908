"""Thermochemistry of 70% hydrogen peroxide and of its products (steam + O2).

Ch. II sec. 3.2.2 and 3.3: heat of decomposition from heats of formation
(eqs. 16 to 18), product mass fractions, the mixture gas constant (eq. 52),
the mixture gamma, steam-table enthalpies for eq. (43) / Ch. IV eqs. (17), (20),
and the Arrhenius time constant of eq. (23).

Split by what numba can run:

- numba ufuncs / njit (callable from kernels): :func:`heat_of_decomposition`,
  :func:`product_mass_fractions`, :func:`mixture_gas_constant`,
  :func:`product_enthalpy`, :func:`arrhenius_time_constant`,
  :func:`decomposition_rate_constant`;
- plain Python with CoolProp (evaluated once, when a rig is built):
  :func:`saturated_water_enthalpies`, :func:`mixture_gamma`,
  :func:`ideal_gas_specific_heat`, :func:`mean_ideal_gas_specific_heat`,
  :func:`heat_of_decomposition_water_vapour`,
  :func:`adiabatic_decomposition_temperature`.

Enthalpy reference.  Steam tables (and CoolProp's IAPWS-95 water) put h = 0
at the saturated liquid at the triple point, 0.01 degC.  Every sensible
enthalpy in the chemofluidic model is referenced to the same point, 0 degC
(:data:`ENTHALPY_REFERENCE_TEMPERATURE`; the 0.01 K difference is
negligible): the liquid inflow term C_p T_in of eq. (33) and the oxygen term
(c_p)_O2 T_ex of eq. (43) are evaluated as c_p (T - 273.15 K).  The
dissertation writes T without saying which scale; with kelvin the liquid term
alone would be 889 kJ/kg, 44% of the heat of decomposition, and the
300 cm3 vessel would heat at ~410 kPa/s instead of the ~280 kPa/s that the
dissertation's own numbers give (see FIGURES.md and tests/physics).

Molar masses are the dissertation's (34.016, 18.016 and 32 g/mol, so the
mass balance of eq. 1 closes exactly); R is :data:`scipy.constants.R`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import float64, njit, vectorize
from scipy import constants

#: Universal gas constant [J/(mol K)] (Table 2-1 rounds it to 8.3145).
UNIVERSAL_GAS_CONSTANT = constants.R
#: Molar masses [kg/mol], Ch. II text after eq. (16).
MOLAR_MASS_H2O2 = 34.016e-3
MOLAR_MASS_H2O = 18.016e-3
MOLAR_MASS_O2 = 32.0e-3
#: Standard heats of formation [J/mol], eq. (16) (liquid H2O2, liquid water, O2).
HEAT_OF_FORMATION_H2O2_LIQUID = -187.61e3
HEAT_OF_FORMATION_H2O_LIQUID = -285.83e3
HEAT_OF_FORMATION_O2 = 0.0
#: Temperature of the standard heats of formation [K].
STANDARD_TEMPERATURE = 298.15
#: Zero of every sensible enthalpy in the model [K] (steam-table reference).
ENTHALPY_REFERENCE_TEMPERATURE = 273.15

# Heat released per kg of pure H2O2 with liquid water as product [J/kg], eqs. (16)-(18).
_HEAT_PER_KG_H2O2 = (HEAT_OF_FORMATION_H2O2_LIQUID - HEAT_OF_FORMATION_H2O_LIQUID
                     - 0.5 * HEAT_OF_FORMATION_O2) / MOLAR_MASS_H2O2
# kg of O2 per kg of H2O2 decomposed: H2O2 -> H2O + 1/2 O2.
_O2_PER_KG_H2O2 = 0.5 * MOLAR_MASS_O2 / MOLAR_MASS_H2O2


@vectorize([float64(float64)], cache=True)
def heat_of_decomposition(mass_fraction_h2o2: float) -> float:
    """Heat released per kg of solution [J/kg], liquid water as product (Ch. II eqs. 16-18).

    Delta H_r = w (h_f,H2O2 - h_f,H2O) / M_H2O2 with the heats of formation of
    eq. (16): 2887.465 kJ/kg for w = 1 (the text's number) and 0.70 of it,
    2021.2 kJ/kg, for 70% (the text's 2020.615 is 0.03% lower; the diluent
    water does not react).  Positive = released; eq. (19) writes the same
    quantity with the sign of a reaction enthalpy.
    """
    return mass_fraction_h2o2 * _HEAT_PER_KG_H2O2


@njit(cache=True)
def product_mass_fractions(mass_fraction_h2o2):
    """(x_H2O, x_O2): kg of water and of oxygen per kg of products (Ch. II eqs. 17, 18).

    For pure H2O2 0.5296 / 0.4704; for 70% 0.6707 / 0.3293 (the diluent
    water joins the water formed).  Eqs. (17), (18) print these as
    "x_O2 = 0.53, x_H2O2 = 0.47" (and 0.67 / 0.33 for 70%): the labels are
    swapped there, and H2O2 should read H2O.  Scalars or arrays.
    """
    x_o2 = mass_fraction_h2o2 * _O2_PER_KG_H2O2
    return 1.0 - x_o2, x_o2


@vectorize([float64(float64)], cache=True)
def mixture_gas_constant(mass_fraction_h2o2: float) -> float:
    """Gas constant of the products R_m [J/(kg K)], Dalton's law, Ch. II eq. (52).

    R_m = x_H2O R/M_H2O + x_O2 R/M_O2: 395.10 J/(kg K) for 70% (Table 2-1's
    394.96 is the same sum with the rounded fractions 0.67 / 0.33 and
    R = 8.3145).
    """
    x_o2 = mass_fraction_h2o2 * _O2_PER_KG_H2O2
    x_h2o = 1.0 - x_o2
    return UNIVERSAL_GAS_CONSTANT * (x_h2o / MOLAR_MASS_H2O + x_o2 / MOLAR_MASS_O2)


@vectorize([float64(float64, float64, float64, float64, float64, float64, float64)], cache=True)
def product_enthalpy(
    x_o2: float,
    cp_o2: float,
    exhaust_temperature: float,
    x_h2o: float,
    h_f: float,
    h_fg: float,
    dryness: float,
) -> float:
    """Specific enthalpy of the products leaving a chamber [J/kg], Ch. II eq. (43), Ch. IV eqs. (17), (20).

    h = x_O2 (c_p)_O2 (T_ex - 273.15 K) + x_H2O (h_f + x h_fg).

    Multiply by the mass flow for the enthalpy rate.  h_f, h_fg are the
    saturated-water enthalpies at T_ex (:func:`saturated_water_enthalpies`,
    steam-table reference), so the oxygen term is referenced to 0 degC too
    (module docstring).  Eq. (43) prints x_H2O2 for the water fraction: a typo.
    """
    return (x_o2 * cp_o2 * (exhaust_temperature - ENTHALPY_REFERENCE_TEMPERATURE)
            + x_h2o * (h_f + dryness * h_fg))


@vectorize([float64(float64, float64, float64)], cache=True)
def decomposition_rate_constant(pre_exponential_factor: float, activation_energy: float,
                                temperature: float) -> float:
    """First-order rate constant K_o exp(-E_a / (R T)) [1/s], Ch. II eqs. (20), (21)."""
    return pre_exponential_factor * math.exp(-activation_energy / (UNIVERSAL_GAS_CONSTANT * temperature))


@vectorize([float64(float64, float64, float64)], cache=True)
def arrhenius_time_constant(pre_exponential_factor: float, activation_energy: float,
                            temperature: float) -> float:
    """Decomposition time constant tau = 1 / (K_o exp(-E_a/(R T))) [s], Ch. II eq. (23), Ch. IV eq. (5).

    With K_o = 1e18 1/s and E_a = 106.9 kJ/mol: 4.1 s at 300 K, 0.28 s at
    320 K, 19 ms at 343 K, 3.2 ms at 360 K, 2.6 us at 450 K.  (Eq. 23 prints
    K_c for K_o.)
    """
    return math.exp(activation_energy / (UNIVERSAL_GAS_CONSTANT * temperature)) / pre_exponential_factor


# --------------------------------------------------------------------------- CoolProp (Python only)


def _props(output: str, name1: str, value1, name2: str, value2, fluid: str):
    from CoolProp.CoolProp import PropsSI

    return PropsSI(output, name1, value1, name2, value2, fluid)


def _scalar_or_array(function, *arrays):
    broadcast = np.broadcast_arrays(*[np.asarray(a, dtype=float) for a in arrays])
    out = np.vectorize(function, otypes=[float])(*broadcast)
    return float(out) if out.ndim == 0 else out


def saturated_water_enthalpies(temperature):
    """(h_f, h_fg) of saturated water at ``temperature`` [K] -> [J/kg], CoolProp (IAPWS-95).

    h_f is the saturated-liquid enthalpy (0 at the triple point, as in steam
    tables), h_fg the enthalpy of vaporisation.  Valid from 273.16 K to the
    critical point (647.096 K); raises ValueError outside.  Not numba-able:
    call it when building parameters (the rig loader does, at T_ex).
    """
    def one(t: float) -> tuple[float, float]:
        if not 273.16 <= t < 647.096:
            raise ValueError(f"saturated water needs 273.16 K <= T < 647.096 K, got {t}")
        h_f = _props("H", "T", t, "Q", 0.0, "Water")
        return h_f, _props("H", "T", t, "Q", 1.0, "Water") - h_f

    t = np.asarray(temperature, dtype=float)
    if t.ndim == 0:
        return one(float(t))
    pairs = np.array([one(float(v)) for v in t.ravel()]).reshape(*t.shape, 2)
    return pairs[..., 0], pairs[..., 1]


def ideal_gas_specific_heat(fluid: str, temperature):
    """Ideal-gas c_p [J/(kg K)] of a CoolProp fluid ("Water", "Oxygen") at ``temperature`` [K]."""
    # a tiny density keeps the state gaseous at any temperature; Cp0 does not depend on it
    return _scalar_or_array(lambda t: _props("Cp0mass", "T", t, "Dmass", 1e-6, fluid), temperature)


def mean_ideal_gas_specific_heat(fluid: str, t_low: float, t_high: float) -> float:
    """Mean ideal-gas c_p over [t_low, t_high] [J/(kg K)]: (h0(t_high) - h0(t_low)) / (t_high - t_low).

    The "average specific heat" that eqs. (36) and (43) call for; e.g. O2
    from 273.15 K to the exhaust temperature.
    """
    from scipy.integrate import quad

    if t_high == t_low:
        return float(ideal_gas_specific_heat(fluid, t_low))
    integral, _ = quad(lambda t: ideal_gas_specific_heat(fluid, t), t_low, t_high)
    return integral / (t_high - t_low)


def mixture_gamma(mass_fraction_h2o2, temperature):
    """Ratio of specific heats of the products at ``temperature`` [K] (Ch. II text after eq. 52).

    Dalton mixture of ideal gases: mass-weighted specific heats,
    c_p = x_H2O c_p0,H2O(T) + x_O2 c_p0,O2(T), c_v = c_p - R_m, gamma = c_p / c_v,
    with the ideal-gas c_p0 of CoolProp.  For 70%: 1.3272 at 440 K (Table
    2-1's 1.327), 1.3319 at 400 K, 1.3412 at 300 K.  (Averaging the two
    gammas by mass instead, as the text's wording suggests, gives 1.3354 at
    440 K; by mole 1.3288.)  Not numba-able.
    """
    def one(w: float, t: float) -> float:
        x_h2o, x_o2 = product_mass_fractions(w)
        cp = x_h2o * ideal_gas_specific_heat("Water", t) + x_o2 * ideal_gas_specific_heat("Oxygen", t)
        return cp / (cp - mixture_gas_constant(w))

    return _scalar_or_array(one, mass_fraction_h2o2, temperature)


def heat_of_decomposition_water_vapour(mass_fraction_h2o2, temperature: float = STANDARD_TEMPERATURE):
    """Heat released per kg of solution [J/kg] when all product water leaves as vapour at ``temperature``.

    Delta H_r(liquid water) - x_H2O h_fg(T), with h_fg from CoolProp: 1594 kJ/kg
    for pure H2O2 at 25 degC (the water formed is vaporised) and 384 kJ/kg for
    70% (the diluent water too).  The model of Ch. II uses the liquid-water
    value (:func:`heat_of_decomposition`); this one shows how much the choice
    of product phase matters.
    """
    _, h_fg = saturated_water_enthalpies(temperature)
    x_h2o, _ = product_mass_fractions(np.asarray(mass_fraction_h2o2, dtype=float))
    out = heat_of_decomposition(np.asarray(mass_fraction_h2o2, dtype=float)) - x_h2o * h_fg
    return float(out) if np.ndim(out) == 0 else out


def adiabatic_decomposition_temperature(mass_fraction_h2o2: float,
                                        initial_temperature: float = STANDARD_TEMPERATURE) -> float:
    """Temperature [K] of the products of an adiabatic decomposition at constant pressure.

    Solves  integral_{T0}^{T} c_p,products dT = Delta H_r(water vapour at T0)
    with the ideal-gas c_p of CoolProp, liquid at T0 = 25 degC.  Heats of
    dilution are neglected, so this is some 30 K above handbook values (about
    506 K for 70%): for 70% it gives about 540 K.  Used to judge the gas
    temperature implied by the model's energy balance (see catalyst.py).
    """
    from scipy.optimize import brentq

    x_h2o, x_o2 = product_mass_fractions(float(mass_fraction_h2o2))
    released = heat_of_decomposition_water_vapour(mass_fraction_h2o2, initial_temperature)
    if released <= 0.0:
        return initial_temperature  # not enough heat to vaporise the water

    def cp_products(t: float) -> float:
        return x_h2o * ideal_gas_specific_heat("Water", t) + x_o2 * ideal_gas_specific_heat("Oxygen", t)

    from scipy.integrate import quad

    return brentq(lambda t: quad(cp_products, initial_temperature, t)[0] - released,
                  initial_temperature, 3000.0, xtol=1e-6)
