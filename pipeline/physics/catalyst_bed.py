"""Thermal state of the catalyst bed (our Ch. II model; the dissertation holds T of eq. 23 constant).

Ch. II eq. (23) makes the decomposition lag tau = 1 / (K_o exp(-E_a / (R T))) depend on the bed
temperature T; the text holds it at a constant T_high (after eq. 24) and the rigs read 350 K
(tau = 9 ms).  A bed that starts colder lags longer (tau = 46 ms at 335 K) and warms while the
propellant decomposes.  Ours makes T a state with a lumped heat capacity C_b:

    C_b dT_b/dt = k_cat Q_D - G_b (T_b - T_amb)                                 (1)

heated by the share of the decomposition heat that eq. (27) counts as lost through the pack
(Q_E = k_cat Q_D: the heat leaves the gas, so it goes into the pack's granules and tube; the
energy delivered to the gas, eq. 33, is unchanged) and cooled to the ambient through G_b.
C_b, G_b and the bed temperature at the start of a run are identified from the logs
(:mod:`pipeline.replay.identify_heat`), not taken from a datasheet: the text gives none.

For a heat input q held over a step dt, (1) is linear with the closed-form solution

    T_b(t + dt) = T_inf + (T_b(t) - T_inf) exp(-dt / tau_b),   T_inf = T_amb + q / G_b,   tau_b = C_b / G_b

(:func:`bed_temperature_step`; G_b = 0: T_b + q dt / C_b), stable for any step.  Pure, SI, njit.
"""

from __future__ import annotations

import math

from numba import njit

__all__ = ["bed_temperature_step", "bed_time_constant"]


@njit(cache=True)
def bed_temperature_step(bed_temperature: float, heat_input: float, conductance: float,
                         ambient_temperature: float, heat_capacity: float, dt: float) -> float:
    """T_b after ``dt`` [s] of eq. (1) with ``heat_input`` [W] held; unchanged for C_b <= 0 (bed held)."""
    if heat_capacity <= 0.0:
        return bed_temperature
    if conductance <= 0.0:
        return bed_temperature + heat_input * dt / heat_capacity
    t_inf = ambient_temperature + heat_input / conductance
    return t_inf + (bed_temperature - t_inf) * math.exp(-dt * conductance / heat_capacity)


def bed_time_constant(heat_capacity: float, conductance: float) -> float:
    """tau_b = C_b / G_b [s] of eq. (1) (inf for an insulated bed)."""
    return math.inf if conductance <= 0.0 else heat_capacity / conductance
