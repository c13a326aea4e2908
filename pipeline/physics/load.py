"""Piston-rod-load dynamics, Ch. III eq. (1), Ch. II eq. (51), Ch. IV eq. (8).

M x'' + B x' + F_c sgn(x') = P_a A_a - P_b A_b - P_atm A_r + F_ext

with stiction handled the usual way for simulation (Karnopp): while the
piston is (nearly) at rest and the net driving force is below the Coulomb
level, it stays at rest.  End stops at x = 0 and x = stroke are inelastic.
"""

from __future__ import annotations

import numpy as np

from numba import njit


@njit(cache=True)
def pneumatic_force(pressure_a, pressure_b, atmospheric_pressure, cylinder):
    """Net pressure force on the piston [N]: P_a A_a - P_b A_b - P_atm A_r (Ch. III eq. 1)."""
    return pressure_a * cylinder.area_a - pressure_b * cylinder.area_b - atmospheric_pressure * cylinder.rod_area


@njit(cache=True)
def piston_acceleration(position, velocity, driving_force, cylinder, load, rest_velocity=1e-5):
    """Acceleration [m/s^2] of the load under ``driving_force`` [N] (pressure plus external).

    Viscous friction B v, Coulomb friction F_c sgn(v) with Karnopp stiction
    below ``rest_velocity`` [m/s], and end stops: at a stop the piston cannot
    accelerate further into it.
    """
    if abs(velocity) < rest_velocity:
        if abs(driving_force) <= load.coulomb_friction:
            net = 0.0
        else:
            net = driving_force - load.coulomb_friction * (1.0 if driving_force > 0 else -1.0)
    else:
        net = driving_force - load.viscous_friction * velocity - load.coulomb_friction * (1.0 if velocity > 0 else -1.0)
    accel = net / load.mass
    if position <= 0.0 and accel < 0.0 and velocity <= 0.0:
        return 0.0
    if position >= cylinder.stroke and accel > 0.0 and velocity >= 0.0:
        return 0.0
    return accel


def stribeck_friction(params, velocity):
    """Stribeck friction force [N] at ``velocity`` [m/s]: Coulomb, static and viscous parts.

    ``params`` = (F_c, F_s, v_s, b): Coulomb and static friction [N], Stribeck velocity [m/s],
    viscous coefficient [N s/m]; F = (F_c + (F_s - F_c) exp(-(v/v_s)^2)) sign(v) + b v. The
    dissertation's load model (Ch. II) has viscous friction only; this is the usual extension
    used by the force-based friction identification (pipeline.replay.nonservo).
    """
    fc, fs, vs, b = params
    v = np.asarray(velocity, dtype=float)
    return (fc + (fs - fc) * np.exp(-(v / vs) ** 2)) * np.sign(v) + b * v
