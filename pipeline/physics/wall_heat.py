"""Area-scaled wall heat transfer of a gas volume (our model beside the dissertation's eq. 44).

The dissertation's heat loss, Ch. II eq. (44) Q = (k_ch A / l)(T_high - T_atm) with T_high held
constant, is one number per volume (the rigs read k_ch A / l = 0.1 W/K, i.e. 14.7 W in every
volume, :mod:`pipeline.physics.params`).  It does not scale with the wall area and does not fade
as the gas cools, so it cannot follow the slowly decaying pressure of a closed vessel.  Ours is
Newton's law of cooling on the wall area,

    Q = h A_w (T - T_w)                                                         (1)

with T the gas temperature (P V / (m R) of a mass state), A_w the wetted wall area of the volume
and T_w the wall temperature: held at the ambient, or a state

    C_w dT_w/dt = Q - G_o (T_w - T_amb)                                         (2)

where the wall warms noticeably (small, thin-walled volumes).  h [W/(m^2 K)] is identified from
the Ch. II vessel runs (:mod:`pipeline.replay.identify_heat`).  Wall areas:

- a closed cylinder of volume V and length L = aspect * D: A_w = 2 pi r^2 + 2 pi r L
  (:func:`closed_cylinder_wall_area`; the Ch. II vessel, "300 cubic centimeter fixed volume
  cylinder", aspect 1 chosen: the text gives no dimensions);
- a cylinder chamber of bore area A_p holding V (dead volume as extra length): both end faces and
  the barrel over L = V / A_p: A_w = 2 A_p + 2 sqrt(pi A_p) L (:func:`chamber_wall_area`).

Pure functions, SI units, numba ufuncs (callable from njit code and on arrays).
"""

from __future__ import annotations

import math

from numba import float64, vectorize

__all__ = ["wall_heat_rate", "wall_temperature_rate", "closed_cylinder_wall_area", "chamber_wall_area"]


@vectorize([float64(float64, float64, float64, float64)], cache=True)
def wall_heat_rate(heat_transfer_coefficient: float, wall_area: float, gas_temperature: float,
                   wall_temperature: float) -> float:
    """Heat lost by the gas to the wall [W], eq. (1): h A_w (T - T_w) (negative: the wall heats the gas)."""
    return heat_transfer_coefficient * wall_area * (gas_temperature - wall_temperature)


@vectorize([float64(float64, float64, float64, float64, float64)], cache=True)
def wall_temperature_rate(heat_to_wall: float, outer_conductance: float, wall_temperature: float,
                          ambient_temperature: float, wall_heat_capacity: float) -> float:
    """dT_w/dt [K/s], eq. (2); 0 for a wall of zero heat capacity (held at its temperature)."""
    if wall_heat_capacity <= 0.0:
        return 0.0
    return (heat_to_wall - outer_conductance * (wall_temperature - ambient_temperature)) / wall_heat_capacity


@vectorize([float64(float64, float64)], cache=True)
def closed_cylinder_wall_area(volume: float, aspect: float) -> float:
    """Inner wall area [m^2] of a closed cylinder of ``volume`` [m^3] with length = ``aspect`` x diameter."""
    # V = pi r^2 L, L = 2 r aspect -> r = (V / (2 pi aspect))^(1/3)
    r = (volume / (2.0 * math.pi * aspect)) ** (1.0 / 3.0)
    return 2.0 * math.pi * r * r + 2.0 * math.pi * r * (2.0 * r * aspect)


@vectorize([float64(float64, float64)], cache=True)
def chamber_wall_area(volume: float, bore_area: float) -> float:
    """Wall area [m^2] of a cylinder chamber of ``bore_area`` holding ``volume``: two faces and the barrel."""
    length = volume / bore_area
    return 2.0 * bore_area + 2.0 * math.sqrt(math.pi * bore_area) * length
