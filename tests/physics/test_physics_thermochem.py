"""Thermochemistry against the dissertation's numbers, steam tables and handbook values."""

from __future__ import annotations

import numpy as np
import pytest
from CoolProp.CoolProp import PropsSI

from pipeline.physics.thermochem import (
    adiabatic_decomposition_temperature,
    arrhenius_time_constant,
    decomposition_rate_constant,
    heat_of_decomposition,
    heat_of_decomposition_water_vapour,
    ideal_gas_specific_heat,
    mean_ideal_gas_specific_heat,
    mixture_gamma,
    mixture_gas_constant,
    product_enthalpy,
    product_mass_fractions,
    saturated_water_enthalpies,
)


def test_heat_of_decomposition_liquid_water_product():
    assert heat_of_decomposition(1.0) == pytest.approx(2887.465e3, abs=1.0)  # eq. (18)
    assert heat_of_decomposition(0.7) == pytest.approx(0.7 * 2887.465e3, abs=1.0)
    assert heat_of_decomposition(0.7) == pytest.approx(2020.615e3, rel=5e-4)  # text, 0.03% lower


def test_heat_of_decomposition_water_vapour_product():
    assert heat_of_decomposition_water_vapour(1.0) == pytest.approx(1594e3, abs=1e3)  # FIGURES.md
    # 70%: the diluent water is vaporised too, 0.6707 kg of water per kg at 2441.7 kJ/kg (25 degC)
    assert heat_of_decomposition_water_vapour(0.7) == pytest.approx(2021.2e3 - 0.6707 * 2441.7e3, rel=1e-3)


def test_product_mass_fractions_text_values_with_labels_swapped():
    x_h2o, x_o2 = product_mass_fractions(1.0)
    assert (round(x_h2o, 2), round(x_o2, 2)) == (0.53, 0.47)
    x_h2o, x_o2 = product_mass_fractions(0.7)
    assert (round(x_h2o, 2), round(x_o2, 2)) == (0.67, 0.33)
    assert x_h2o + x_o2 == pytest.approx(1.0, abs=1e-15)
    # mass balance of H2O2 -> H2O + 1/2 O2: water formed / oxygen formed = 18.016 / 16
    assert (x_h2o - 0.3) / x_o2 == pytest.approx(18.016 / 16.0, rel=1e-12)


def test_mixture_gas_constant():
    assert mixture_gas_constant(0.7) == pytest.approx(394.96, rel=1e-3)  # Table 2-1
    assert mixture_gas_constant(0.0) == pytest.approx(461.5, rel=1e-3)  # steam
    assert mixture_gas_constant(np.array([0.7, 0.9])).shape == (2,)


def test_mixture_gamma_near_440_k():
    gamma = mixture_gamma(0.7, 440.0)
    assert gamma == pytest.approx(1.327, abs=1e-3)  # Table 2-1
    steam = ideal_gas_specific_heat("Water", 440.0)
    oxygen = ideal_gas_specific_heat("Oxygen", 440.0)
    g_steam, g_o2 = steam / (steam - 461.52), oxygen / (oxygen - 259.84)
    assert g_steam < gamma < g_o2
    assert np.all(np.diff(mixture_gamma(0.7, np.array([300.0, 400.0, 500.0]))) < 0)


def test_saturated_water_enthalpies_against_steam_tables():
    # IAPWS-IF97 tables: 100 degC h_f = 419.17, h_fg = 2256.4 kJ/kg; 165 degC h_f = 697.07, h_fg = 2064.9
    h_f, h_fg = saturated_water_enthalpies(373.15)
    assert (h_f, h_fg) == (pytest.approx(419.17e3, rel=1e-3), pytest.approx(2256.4e3, rel=1e-3))
    h_f, h_fg = saturated_water_enthalpies(np.array([373.15, 438.15]))
    assert h_f[1] == pytest.approx(697.07e3, rel=1e-3) and h_fg[1] == pytest.approx(2064.9e3, rel=1e-3)
    with pytest.raises(ValueError):
        saturated_water_enthalpies(700.0)


def test_product_enthalpy_matches_wet_steam_enthalpy():
    t_ex, x = 440.0, 0.35
    x_h2o, x_o2 = product_mass_fractions(0.7)
    h_f, h_fg = saturated_water_enthalpies(t_ex)
    cp_o2 = mean_ideal_gas_specific_heat("Oxygen", 273.15, t_ex)
    wet_steam = PropsSI("H", "T", t_ex, "Q", x, "Water")  # h_f + x h_fg, independently
    expected = x_o2 * cp_o2 * (t_ex - 273.15) + x_h2o * wet_steam
    assert product_enthalpy(x_o2, cp_o2, t_ex, x_h2o, h_f, h_fg, x) == pytest.approx(expected, rel=1e-9)
    # at 0 degC with saturated liquid the reference gives (almost) zero
    h_f0, h_fg0 = saturated_water_enthalpies(273.16)
    assert abs(product_enthalpy(x_o2, cp_o2, 273.15, x_h2o, h_f0, h_fg0, 0.0)) < 10.0


@pytest.mark.parametrize("temperature, tau", [(300.0, 4.1), (320.0, 0.28), (343.0, 19e-3),
                                              (360.0, 3.2e-3), (450.0, 2.6e-6)])
def test_arrhenius_time_constants(temperature, tau):
    """FIGURES.md table with K_o = 1e18 1/s, E_a = 106.9 kJ/mol (two significant digits)."""
    assert arrhenius_time_constant(1e18, 106.9e3, temperature) == pytest.approx(tau, rel=0.02)
    assert decomposition_rate_constant(1e18, 106.9e3, temperature) * arrhenius_time_constant(
        1e18, 106.9e3, temperature) == pytest.approx(1.0, rel=1e-12)


def test_adiabatic_decomposition_temperatures():
    # handbook: 90% -> 740 degC (1013 K), 100% -> 996 degC (1269 K), 70% -> 233 degC (506 K);
    # heats of dilution are neglected, which matters most for the dilute solution
    assert adiabatic_decomposition_temperature(1.0) == pytest.approx(1269.0, rel=0.02)
    assert adiabatic_decomposition_temperature(0.9) == pytest.approx(1013.0, rel=0.03)
    assert adiabatic_decomposition_temperature(0.7) == pytest.approx(506.0, rel=0.08)
