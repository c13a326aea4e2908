"""Proportional 4-way spool valve: orifice area as a function of spool position.

The dissertation takes the valve area as the control input (Ch. III eq. 23,
Ch. IV eq. 16) and computes it from the spool position (Ch. IV sec. 6).  The
mapping here is linear beyond an overlap, saturating at full opening; the
numbers live in each rig's ``[valve]`` table.
"""

from __future__ import annotations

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
