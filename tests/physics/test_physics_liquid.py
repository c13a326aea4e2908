"""Liquid inlet valve and catalyst bed in series (Ch. II eqs. 4 to 7) against FIGURES.md numbers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from pipeline.physics.liquid import (
    inlet_flow_coefficient,
    inlet_mass_flow,
    liquid_orifice_mass_flow,
    series_flow_coefficient,
)
from pipeline.physics.params import load_rig


@pytest.fixture(scope="module")
def propellant():
    return load_rig("ch2_vessel").propellant


def test_table_2_1_flow_coefficient(propellant):
    # FIGURES.md: C* = 1.79e-7 m2 sqrt(kg/m3) with Cd 0.78, A0 7.3e-9, Acat 7e-9, rho 1035
    assert inlet_flow_coefficient(propellant) == pytest.approx(1.79e-7, abs=0.005e-7)


def test_inlet_flows_quoted_in_figures(propellant):
    assert inlet_mass_flow(propellant, 589e3, 0.0) == pytest.approx(0.14e-3, abs=0.005e-3)
    assert inlet_mass_flow(propellant, 2e6, 0.0) == pytest.approx(0.25e-3, abs=0.005e-3)


def test_series_law_equals_solving_for_the_intermediate_pressure(propellant):
    """Eq. (7) must agree with eqs. (5), (6) solved for P_2 numerically."""
    p1, p3 = 2.17e6, 4.3e5
    cd, cdc, rho = (propellant.inlet_discharge_coefficient, propellant.catalyst_discharge_coefficient,
                    propellant.density)

    def imbalance(p2):
        return (liquid_orifice_mass_flow(cd, propellant.inlet_area, rho, p1, p2)
                - liquid_orifice_mass_flow(cdc, propellant.catalyst_area, rho, p2, p3))

    p2 = brentq(imbalance, p3, p1, xtol=1e-9)
    chain = liquid_orifice_mass_flow(cd, propellant.inlet_area, rho, p1, p2)
    assert inlet_mass_flow(propellant, p1, p3) == pytest.approx(chain, rel=1e-9)


def test_eq4_water_calibration_point():
    """Eq. (4) for the Fig. 2-5 calibration: water, 138 kPa drop, Cd 0.78, A0 7.3e-9 m2."""
    rho = 998.0
    expected = 0.78 * 7.3e-9 * math.sqrt(2 * rho * 138e3)  # 9.4e-5 kg/s
    assert liquid_orifice_mass_flow(0.78, 7.3e-9, rho, 238e3, 100e3) == pytest.approx(expected, rel=1e-12)


def test_flows_are_signed_and_odd(propellant):
    assert liquid_orifice_mass_flow(0.78, 7.3e-9, 1035.0, 1e5, 3e5) == pytest.approx(
        -liquid_orifice_mass_flow(0.78, 7.3e-9, 1035.0, 3e5, 1e5), rel=1e-15)
    assert inlet_mass_flow(propellant, 1e5, 6e5) < 0.0
    assert inlet_mass_flow(propellant, 6e5, 1e5) == pytest.approx(-inlet_mass_flow(propellant, 1e5, 6e5))
    assert inlet_mass_flow(propellant, 5e5, 5e5) == 0.0


def test_series_coefficient_limits():
    # equal orifices: C* = C / sqrt(2); one closed: no flow; one huge: the other one alone
    assert series_flow_coefficient(2.0, 2.0) == pytest.approx(2.0 / math.sqrt(2.0))
    assert series_flow_coefficient(0.0, 2.0) == 0.0
    assert series_flow_coefficient(1.0, 1e9) == pytest.approx(1.0, rel=1e-12)


def test_inlet_flow_on_arrays(propellant):
    p_down = np.array([1e5, 3e5, 5e5])
    flows = inlet_mass_flow(propellant, 7.9e5, p_down)
    assert flows.shape == (3,) and np.all(np.diff(flows) < 0)
