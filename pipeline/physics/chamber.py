"""Chamber and reservoir pressure dynamics.

- :func:`pneumatic_pressure_rate`: Ch. III eq. (2), adiabatic filling/emptying
  of an air chamber at the supply temperature.
- :func:`energy_pressure_rate`: the first-law form used for the chemofluidic
  reservoir and chambers, Ch. II eq. (47)/(48) and Ch. IV eq. (6):
  dP/dt = [(gamma-1)(H_in - H_out - Q_loss) - gamma P dV/dt] / V.
  With H = cp T mdot and cp = gamma R/(gamma-1) it reduces to eq. (2).
- :func:`chamber_volumes`, :func:`chamber_volume_rates`: Ch. II eqs. (49), (50)
  with dead volumes.
- :data:`HEAT_LOSS_RAMP`, :func:`heat_loss_ramp`: the fraction of the eq. (44)
  wall loss applied at a pressure (observer, replay, identification and the
  nominal plant share it).

SI units throughout; numba ufuncs (broadcast over arrays, callable from njit).
"""

from __future__ import annotations

from numba import float64, njit, vectorize

#: Width of the ramp [Pa] over which the constant eq. (44) wall heat loss is switched in above
#: atmospheric: a constant loss would pull a closed, resting volume below atmospheric without bound.
HEAT_LOSS_RAMP = 1000.0


@njit(cache=True)
def heat_loss_ramp(p, p_atm):
    """Fraction (0..1) of the wall heat loss (Ch. II eq. 44) applied at pressure ``p`` [Pa]: linear over
    :data:`HEAT_LOSS_RAMP` above atmospheric ``p_atm``, none at or below it."""
    r = (p - p_atm) / HEAT_LOSS_RAMP
    if r <= 0.0:
        return 0.0
    return 1.0 if r >= 1.0 else r


@vectorize([float64(float64, float64, float64, float64, float64, float64, float64)], cache=True)
def pneumatic_pressure_rate(
    pressure: float,
    volume: float,
    volume_rate: float,
    mass_flow_in: float,
    gas_constant: float,
    temperature: float,
    gamma: float,
) -> float:
    """dP/dt of a pneumatic chamber [Pa/s], Ch. III eq. (2).

    dP/dt = gamma R T mdot / V - gamma (dV/dt / V) P, with mdot > 0 charging.
    ``gamma = 1`` gives the isothermal law that the energy-based observer uses
    (Ch. III eq. 4).
    """
    return gamma * (gas_constant * temperature * mass_flow_in - pressure * volume_rate) / volume


@vectorize([float64(float64, float64, float64, float64, float64, float64, float64)], cache=True)
def energy_pressure_rate(
    pressure: float,
    volume: float,
    volume_rate: float,
    enthalpy_rate_in: float,
    enthalpy_rate_out: float,
    heat_loss_rate: float,
    gamma: float,
) -> float:
    """dP/dt of a gas volume by the first law [Pa/s], Ch. II eq. (47), Ch. IV eq. (6).

    Parameters are the pressure [Pa], volume [m^3] and its rate [m^3/s], the
    enthalpy flow rates in and out [W] and the heat lost to the walls [W]
    (positive out).  R/c_v = gamma - 1.  Ch. II eq. (46) writes +Q with Q the
    heat gained; Ch. IV eq. (6) writes -Q with Q the heat lost; this is the latter.
    """
    return ((gamma - 1.0) * (enthalpy_rate_in - enthalpy_rate_out - heat_loss_rate)
            - gamma * pressure * volume_rate) / volume


@njit(cache=True)
def chamber_volumes(position, cylinder):
    """(V_a, V_b) [m^3] at piston position x [m], Ch. II eqs. (49), (50) plus dead volumes.

    ``cylinder`` is a :class:`pipeline.physics.params.CylinderGeometry`; works on
    scalars and arrays.
    """
    v_a = cylinder.dead_volume_a + cylinder.area_a * position
    v_b = cylinder.dead_volume_b + cylinder.area_b * (cylinder.stroke - position)
    return v_a, v_b


@njit(cache=True)
def chamber_volume_rates(velocity, cylinder):
    """(dV_a/dt, dV_b/dt) [m^3/s] at piston velocity v [m/s]."""
    return cylinder.area_a * velocity, -cylinder.area_b * velocity


@vectorize([float64(float64, float64)], cache=True)
def wall_heat_loss_rate(conductance: float, temperature_difference: float) -> float:
    """Heat lost to the surroundings [W], Ch. II eq. (24)/(44): (k A / l)(T_high - T_atm)."""
    return conductance * temperature_difference
