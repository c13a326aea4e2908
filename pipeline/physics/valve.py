"""Proportional 4-way spool valve: orifice area as a function of spool position.

The dissertation takes the valve area as the control input (Ch. III eq. 23,
Ch. IV eq. 16) and computes it from the spool position (Ch. IV sec. 6).  The
mapping here is linear beyond an overlap, saturating at full opening; the
numbers live in each rig's ``[valve]`` table.

The second half of the module holds the spool actuator (voice coil, springs,
seal friction) that the spool-position loop of :mod:`pipeline.control.spool`
drives: :class:`SpoolParameters`, :func:`spool_acceleration` (ODE right-hand
side) and :func:`spool_step` (stick-slip integrator).
"""

from __future__ import annotations

from typing import NamedTuple

from numba import njit


@njit(cache=True)
def spool_to_area(spool_position, valve):
    """Signed geometric orifice area [m^2] for a spool position [m] (+: A to supply)."""
    s = abs(spool_position)
    span = valve.max_spool - valve.overlap
    frac = (s - valve.overlap) / span
    if frac <= 0.0:
        return 0.0
    if frac > 1.0:
        frac = 1.0
    return valve.max_area * frac * (1.0 if spool_position > 0 else -1.0)


@njit(cache=True)
def area_to_spool(signed_area, valve):
    """Spool position [m] that opens ``signed_area`` [m^2] (inverse of :func:`spool_to_area`)."""
    frac = abs(signed_area) / valve.max_area
    if frac > 1.0:
        frac = 1.0
    if frac == 0.0:
        return 0.0
    s = valve.overlap + frac * (valve.max_spool - valve.overlap)
    return s if signed_area > 0 else -s


# --------------------------------------------------------------------------
# Spool actuator dynamics (Ch. IV sec. 5 and 6)
# --------------------------------------------------------------------------
#
# The Ch. IV valve is a Numatics Micro-Air 4-way spool valve whose solenoid was
# replaced by a voice coil (BEI LA10-12-027A), with a potentiometer on the
# spool and a PID spool-position loop of 25 Hz bandwidth plus a 100 Hz dither
# "to overcome static friction".  The text gives no spool parameters; the
# nominal values below are plausible for that hardware and are chosen so that
# the friction matters (it is why the text needs dither):
#
#   moving mass 15 g (spool ~6 g + voice-coil bobbin ~9 g), centring springs
#   200 N/m (0.2 N at the 1 mm full opening: a voice coil valve has soft
#   springs), viscous damping 1.5 N s/m (damping ratio 0.43 with the springs),
#   seal Coulomb friction 0.1 N (equal to the spring force at 0.5 mm, so a
#   proportional-only loop of ~400 N/m stiffness would have a 0.25 mm dead
#   band), peak coil force 9 N, mechanical stops at +/-1.6 mm (beyond the full
#   opening of both packaged valves: 1 mm Festo, 1.5 mm Ch. IV; keep
#   travel_limit above the rig's valve.max_spool).


class SpoolParameters(NamedTuple):
    """Voice-coil driven valve spool: m s'' + c s' + k s + F_c sgn(s') = F_coil."""

    mass: float  # moving mass m (spool + coil) [kg]
    viscous_damping: float  # c [N s/m]
    spring_stiffness: float  # centring springs k [N/m]
    coulomb_friction: float  # seal friction F_c, static = kinetic [N]
    max_force: float  # coil force saturation [N]
    travel_limit: float  # mechanical stops at +/- travel_limit [m]


#: Nominal spool of the Ch. IV high-temperature valve (values argued above).
NOMINAL_SPOOL = SpoolParameters(
    mass=0.015,
    viscous_damping=1.5,
    spring_stiffness=200.0,
    coulomb_friction=0.1,
    max_force=9.0,
    travel_limit=1.6e-3,
)


@njit(cache=True)
def spool_acceleration(spool_position, spool_velocity, coil_force, spool, rest_velocity=1e-6):
    """Spool acceleration [m/s^2] for a coil force [N] (right-hand side for an ODE solver).

    m s'' = F - c s' - k s - F_c sgn(s'), with Karnopp stiction: while
    |s'| < ``rest_velocity`` and the net applied force |F - k s| is below F_c
    the friction cancels it (acceleration 0).  At the stops (+/- travel_limit)
    the spool cannot accelerate further outwards (the integrator must clip the
    position and zero the outward velocity there, as :func:`spool_step` does).
    The coil force is clipped to +/- ``spool.max_force``.  With F_c > 0 a fixed-step explicit solver rarely
    lands inside the stiction window; use :func:`spool_step` to simulate
    sticking faithfully.
    """
    force = coil_force
    if force > spool.max_force:
        force = spool.max_force
    elif force < -spool.max_force:
        force = -spool.max_force
    applied = force - spool.spring_stiffness * spool_position
    if abs(spool_velocity) < rest_velocity:
        if abs(applied) <= spool.coulomb_friction:
            net = 0.0
        else:
            net = applied - spool.coulomb_friction * (1.0 if applied > 0.0 else -1.0)
        net -= spool.viscous_damping * spool_velocity
    else:
        net = (applied - spool.viscous_damping * spool_velocity
               - spool.coulomb_friction * (1.0 if spool_velocity > 0.0 else -1.0))
    accel = net / spool.mass
    if spool_position >= spool.travel_limit and accel > 0.0 and spool_velocity >= 0.0:
        return 0.0
    if spool_position <= -spool.travel_limit and accel < 0.0 and spool_velocity <= 0.0:
        return 0.0
    return accel


@njit(cache=True)
def spool_step(spool_position, spool_velocity, coil_force, dt, spool):
    """Advance the spool by ``dt`` [s] with exact stick-slip; returns (position, velocity).

    Semi-implicit (symplectic) Euler on m s'' = F - c s' - k s - F_c sgn(s')
    with an explicit stuck state: a spool at rest stays at rest while
    |F - k s| <= F_c; a moving spool whose velocity would change sign within
    the step is stopped (v = 0) and the stick test is made on the next step.
    Inelastic stops at +/- travel_limit.  First-order accurate: use dt well
    below the spool's time constants (m/c = 10 ms, 1/omega_n = 8.7 ms for
    :data:`NOMINAL_SPOOL`; 1e-5 s is ample).
    """
    force = coil_force
    if force > spool.max_force:
        force = spool.max_force
    elif force < -spool.max_force:
        force = -spool.max_force
    applied = force - spool.spring_stiffness * spool_position
    v = spool_velocity
    if v == 0.0:
        if abs(applied) <= spool.coulomb_friction:
            return spool_position, 0.0
        friction = spool.coulomb_friction * (1.0 if applied > 0.0 else -1.0)
    else:
        friction = spool.coulomb_friction * (1.0 if v > 0.0 else -1.0)
    accel = (applied - spool.viscous_damping * v - friction) / spool.mass
    v_new = v + accel * dt
    if v != 0.0 and v_new * v < 0.0 and spool.coulomb_friction > 0.0:
        v_new = 0.0  # velocity reversal: friction flips; stop and re-test sticking next step
    s_new = spool_position + v_new * dt
    if s_new > spool.travel_limit:
        s_new = spool.travel_limit
        v_new = 0.0
    elif s_new < -spool.travel_limit:
        s_new = -spool.travel_limit
        v_new = 0.0
    return s_new, v_new
