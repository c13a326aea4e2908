"""Liquid propellant flow: inlet valve and catalyst-bed resistance in series.

Ch. II eqs. (2) to (7), Ch. IV eqs. (1) to (3):

    mdot = C_d A_0 sqrt(2 rho (P_1 - P_2))                      (eq. 4)
    mdot = C_1 A_0 sqrt(P_1 - P_2),  C_1 = C_d sqrt(2 rho)         (eq. 5)
    mdot = C_2 A_cat sqrt(P_2 - P_3), C_2 = C_d,cat sqrt(2 rho)    (eq. 6)
    mdot = C* sqrt(P_1 - P_3),  C* = (C_1 A_0)(C_2 A_cat) / sqrt((C_1 A_0)^2 + (C_2 A_cat)^2)   (eq. 7)

The dissertation writes the laws for P_1 > P_2 only.  Here they are signed,
mdot = C sign(dP) sqrt(|dP|), so a reversed pressure difference drives a
reverse flow (clipping at zero would give a flow law that is not odd and would
hide a chamber above the tank).  The two orifices in series still combine by
eq. (7) for either sign.

With Table 2-1 (C_d = 0.78 for both, A_0 = 7.3e-9 m^2, A_cat = 7e-9 m^2,
rho = 1035 kg/m^3): C* = 1.79e-7 m^2 sqrt(kg/m^3), 0.14 g/s at a 589 kPa drop
and 0.25 g/s at 2 MPa.  SI units; numba ufuncs / njit.
"""

from __future__ import annotations

import math

import numpy as np
from numba import float64, njit, vectorize


@vectorize([float64(float64, float64, float64, float64, float64)], cache=True)
def liquid_orifice_mass_flow(discharge_coefficient: float, area: float, density: float,
                             pressure_1: float, pressure_2: float) -> float:
    """Mass flow of an incompressible liquid through an orifice from side 1 to 2 [kg/s], Ch. II eq. (4).

    mdot = C_d A sign(P_1 - P_2) sqrt(2 rho |P_1 - P_2|): negative when P_2 > P_1.
    """
    dp = pressure_1 - pressure_2
    flow = discharge_coefficient * area * math.sqrt(2.0 * density * abs(dp))
    return flow if dp >= 0.0 else -flow


@vectorize([float64(float64, float64)], cache=True)
def series_flow_coefficient(c1_a0: float, c2_acat: float) -> float:
    """C* of two liquid orifices in series [m^2 sqrt(kg/m^3)], Ch. II eq. (7).

    Given the products C_1 A_0 and C_2 A_cat of eqs. (5), (6); eliminating the
    intermediate pressure gives 1/C*^2 = 1/(C_1 A_0)^2 + 1/(C_2 A_cat)^2.
    Zero when either orifice is closed.
    """
    if c1_a0 <= 0.0 or c2_acat <= 0.0:
        return 0.0
    return c1_a0 * c2_acat / math.sqrt(c1_a0 * c1_a0 + c2_acat * c2_acat)


@njit(cache=True)
def inlet_flow_coefficient(propellant):
    """C* [m^2 sqrt(kg/m^3)] of the inlet valve plus catalyst bed of a :class:`PropellantParameters`.

    C_1 = C_d sqrt(2 rho) (eq. 5), C_2 = C_d,cat sqrt(2 rho) (eq. 6), combined by eq. (7).
    """
    root = math.sqrt(2.0 * propellant.density)
    c1_a0 = propellant.inlet_discharge_coefficient * root * propellant.inlet_area
    c2_acat = propellant.catalyst_discharge_coefficient * root * propellant.catalyst_area
    return series_flow_coefficient(c1_a0, c2_acat)


@njit(cache=True)
def inlet_mass_flow(propellant, pressure_upstream, pressure_downstream):
    """Propellant mass flow through the open inlet valve and the catalyst bed [kg/s], Ch. II eq. (7).

    mdot = C* sign(dP) sqrt(|dP|) with dP = P_up - P_down, e.g. the tank
    pressure minus the vessel / reservoir / chamber pressure.  Multiply by the
    valve state (0 or 1) for the binary inlet valve.  Scalars or arrays.
    """
    c_star = inlet_flow_coefficient(propellant)
    dp = pressure_upstream - pressure_downstream
    return c_star * np.sign(dp) * np.sqrt(np.abs(dp))
