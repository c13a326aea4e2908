"""Validation of the arrays and parameters handed to the offline observers.

Every failure raises :class:`pipeline.errors.BadInputError` naming the array
and what is wrong with it, so a log with a bad channel is reported, not
silently turned into NaN estimates.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..errors import BadInputError


def time_axis(time) -> np.ndarray:
    """Float64 copy of ``time`` [s]: 1-D, at least two samples, finite, strictly increasing."""
    t = np.asarray(time, dtype=np.float64)
    if t.ndim != 1:
        raise BadInputError(f"time must be a 1-D array, got shape {t.shape}")
    if t.size < 2:
        raise BadInputError(f"time must have at least 2 samples, got {t.size}")
    if not np.all(np.isfinite(t)):
        raise BadInputError(f"time has {int(np.count_nonzero(~np.isfinite(t)))} non-finite values")
    steps = np.diff(t)
    if not np.all(steps > 0.0):
        k = int(np.argmax(steps <= 0.0))
        raise BadInputError(f"time must be strictly increasing; sample {k + 1} ({t[k + 1]!r} s) "
                            f"does not follow {t[k]!r} s")
    return np.ascontiguousarray(t)


def channel(values, name: str, n: int) -> np.ndarray:
    """Float64 contiguous array of length ``n`` with finite values."""
    a = np.asarray(values, dtype=np.float64)
    if a.shape != (n,):
        raise BadInputError(f"{name} must have the shape of time ({n},), got {a.shape}")
    bad = ~np.isfinite(a)
    if bad.any():
        raise BadInputError(f"{name} has {int(np.count_nonzero(bad))} non-finite values "
                            f"(first at sample {int(np.argmax(bad))})")
    return np.ascontiguousarray(a)


def pressure_channel(values, name: str, n: int) -> np.ndarray:
    """A positive absolute pressure [Pa], scalar or per sample; returned as an array of length 1 or n."""
    a = np.asarray(values, dtype=np.float64)
    if a.ndim == 0:
        a = a.reshape(1)
    elif a.shape != (n,):
        raise BadInputError(f"{name} must be a scalar or have the shape of time ({n},), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise BadInputError(f"{name} has non-finite values")
    if not np.all(a > 0.0):
        raise BadInputError(f"{name} must be an absolute pressure > 0 Pa; min is {a.min()!r}")
    return np.ascontiguousarray(a)


def initial_pressures(initial_pressure, atmospheric_pressure: float) -> tuple[float, float]:
    """(P_a0, P_b0) [Pa]: None -> atmospheric in both, a scalar -> both, or a pair."""
    if initial_pressure is None:
        return float(atmospheric_pressure), float(atmospheric_pressure)
    a = np.asarray(initial_pressure, dtype=np.float64)
    if a.ndim == 0:
        a = np.array([a, a])
    if a.shape != (2,):
        raise BadInputError(f"initial_pressure must be None, a scalar or a pair (P_a, P_b), got shape {a.shape}")
    if not np.all(np.isfinite(a)) or not np.all(a > 0.0):
        raise BadInputError(f"initial_pressure must be finite absolute pressures > 0 Pa, got {a.tolist()}")
    return float(a[0]), float(a[1])


def check_rig(rig, expected: type | tuple[type, ...], what: str) -> None:
    """The rig must be the expected NamedTuple (or one of them) with positive dead volumes and areas."""
    if not isinstance(rig, expected):
        names = " or ".join(e.__name__ for e in (expected if isinstance(expected, tuple) else (expected,)))
        raise BadInputError(f"{what} needs a {names}, got {type(rig).__name__}")
    cyl = rig.cylinder
    if not (cyl.dead_volume_a > 0.0 and cyl.dead_volume_b > 0.0):
        raise BadInputError(f"rig {rig.name!r}: dead volumes must be > 0 m^3 for the chamber ODE "
                            f"(got {cyl.dead_volume_a!r}, {cyl.dead_volume_b!r})")
    if not (cyl.area_a > 0.0 and cyl.area_b > 0.0 and cyl.stroke > 0.0):
        raise BadInputError(f"rig {rig.name!r}: piston areas and stroke must be > 0")
    if not rig.valve.discharge_coefficient > 0.0:
        raise BadInputError(f"rig {rig.name!r}: valve discharge coefficient must be > 0")


class ServoInputs(NamedTuple):
    """The checked inputs of a pneumatic chamber model (:func:`servo_inputs`), SI units."""

    time: np.ndarray  # s
    position: np.ndarray  # m
    velocity: np.ndarray  # m/s
    valve_area: np.ndarray  # m^2, signed
    supply_pressure: np.ndarray  # Pa absolute
    pa0: float  # Pa absolute
    pb0: float  # Pa absolute


def servo_inputs(rig, what: str, time, position, velocity, valve_area, supply_pressure,
                 initial_pressure, kinds: type | tuple[type, ...] | None = None) -> ServoInputs:
    """The rig (a ``PneumaticRig``) and the arrays every pneumatic chamber model takes (Ch. III eqs. 2-5), checked.

    One place for what the energy and force-error observers, our chamber model and the chamber replay
    all check first; ``what`` names the caller in the error.  ``kinds``: the rig types accepted (default
    ``PneumaticRig``; our chamber model takes the Ch. IV ``ChemofluidicRig`` too).
    """
    from pipeline.physics.params import PneumaticRig

    check_rig(rig, kinds or PneumaticRig, what)
    t = time_axis(time)
    n = t.size
    pa0, pb0 = initial_pressures(initial_pressure, rig.atmospheric_pressure)
    return ServoInputs(t, channel(position, "position", n), channel(velocity, "velocity", n),
                       channel(valve_area, "valve_area", n), pressure_channel(supply_pressure, "supply_pressure", n),
                       pa0, pb0)
