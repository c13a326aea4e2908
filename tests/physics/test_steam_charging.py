"""Charging a volume with decomposition products: IAPWS reference values, the ideal-gas closed form, and
consistency with the real-steam state solver and the Ch. IV predictor's gain."""

import pytest

from pipeline.control.reservoir import reservoir_gain
from pipeline.physics.params import load_rig
from pipeline.physics.real_steam import mixture_internal_energy, mixture_state, product_enthalpy_real
from pipeline.physics.steam_charging import (charging_gain, constant_volume_dew_temperature, ideal_gas_charging_gain,
                                             products_at, saturation_temperature, steam_mole_fraction,
                                             throttled_temperature)
from pipeline.physics.thermochem import UNIVERSAL_GAS_CONSTANT, heat_of_decomposition, product_mass_fractions


def test_saturation_temperatures_are_the_iapws_values():
    # IAPWS-IF97 saturation table: 1 MPa 453.03 K (179.88 degC), 0.1 MPa 372.76 K (99.61 degC)
    assert saturation_temperature(1.0e6) == pytest.approx(453.03, abs=0.02)
    assert saturation_temperature(0.1e6) == pytest.approx(372.76, abs=0.02)


def test_steam_mole_fraction_of_70_percent_from_the_stoichiometry():
    # per kg: H2O2 -> H2O + 1/2 O2; water = 0.7/34.016 + 0.3/18.016 mol, O2 = 0.35/34.016 mol
    n_w, n_o2 = 0.7 / 34.016 + 0.3 / 18.016, 0.35 / 34.016
    assert steam_mole_fraction(0.7) == pytest.approx(n_w / (n_w + n_o2), rel=1e-3)


def test_products_at_round_trip():
    state = products_at(0.7, 1.3e6, 460.0, 75e-6)
    s = mixture_state(state.m_o2, state.m_w, state.internal_energy, state.volume)
    assert s.pressure == pytest.approx(1.3e6, rel=1e-9)
    assert s.temperature == pytest.approx(460.0, abs=1e-6)
    assert s.liquid_fraction == 0.0


def test_charging_gain_is_the_ideal_gas_closed_form_in_the_dilute_limit():
    """dP/dm = (R/V)[T + (h_in - u)/c_v] for a nearly ideal mixture (50 kPa, 700 K)."""
    w, t, v = 0.7, 700.0, 1e-4
    state = products_at(w, 50e3, t, v)
    m = state.m_o2 + state.m_w
    x_w, x_o2 = product_mass_fractions(w)
    r = UNIVERSAL_GAS_CONSTANT * (x_w / 18.016e-3 + x_o2 / 32.0e-3)
    u = state.internal_energy / m
    dt = 0.01
    c_v = (mixture_internal_energy(t + dt, state.m_o2, state.m_w, v)
           - mixture_internal_energy(t - dt, state.m_o2, state.m_w, v)) / (2 * dt * m)
    h_in = u + 1.5 * r * t
    assert charging_gain(w, state, h_in) == pytest.approx(r / v * (t + (h_in - u) / c_v), rel=2e-3)


def test_ideal_gas_gain_is_the_predictors_b():
    rig = load_rig("ch4_centralized")
    prop = rig.propellant
    h = (1 - prop.catalyst_heat_loss) * heat_of_decomposition(prop.mass_fraction_h2o2)
    assert ideal_gas_charging_gain(rig.products.gas.gamma, h, rig.volume) == pytest.approx(reservoir_gain(rig),
                                                                                           rel=1e-12)


def test_dew_temperature_is_where_the_state_solver_starts_condensing():
    state = products_at(0.7, 1.3e6, 470.0, 75e-6)
    t_dew = constant_volume_dew_temperature(state)
    assert 440.0 < t_dew < 470.0
    for dt, wet in ((0.5, False), (-0.5, True)):
        u = mixture_internal_energy(t_dew + dt, state.m_o2, state.m_w, state.volume)
        s = mixture_state(state.m_o2, state.m_w, u, state.volume)
        assert (s.liquid_fraction > 0.0) is wet


def test_throttling_keeps_the_enthalpy_and_cools_a_little():
    t_down = throttled_temperature(0.7, 460.0, 1.3e6, 0.5e6)
    assert product_enthalpy_real(0.7, t_down, 0.5e6) == pytest.approx(product_enthalpy_real(0.7, 460.0, 1.3e6),
                                                                       rel=1e-9)
    assert 440.0 < t_down < 460.0  # Joule-Thomson cooling of the steam
