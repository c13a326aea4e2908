"""Identify the realised valve opening of the Ch. III rig: spool lag and the discharge coefficient vs opening.

The dissertation's observers integrate the commanded area with one average C_d (Ch. III sec. 6: "the
mass flow rate calculations are based on the average discharge coefficient ... at small valve openings
... much lower").  What is known on the rig: the spool command (with its 100 Hz dither) and, on the
MPYE, the measured spool position.  Two identified pieces give the observers the realised opening:

- **spool lag**: a first-order lag tau from ``spool_command`` to ``spool_position``,
  s[k+1] = a s[k] + (1 - a) u[k], a = exp(-dt / tau), fitted in closed form (linear least squares on
  the increments); :func:`lagged_spool` replays it on a command where no spool is logged;
- **C_d(opening)**: C_d(A) = C_peak (1 - exp(-|A| / A_c)) (the fall-off the text names), fitted by
  nonlinear least squares (scipy ``least_squares``) of the Ch. III eq. (2) chamber replay
  (:func:`pipeline.replay.models.replay_pneumatic_chambers`, adiabatic) driven by the realised area,
  against the measured chamber pressures.

:func:`observer_valve_area` turns a log's realised geometric area into the area any observer takes
(``valve_area`` argument, C_d applied by the observer as C_nom): A_obs = C_d(A) A / C_nom.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pipeline.errors import BadInputError
from pipeline.physics.params import PneumaticRig

__all__ = ["ValveModel", "discharge_coefficient_of_opening", "fit_spool_lag", "lagged_spool", "spool_areas",
           "fit_cd_opening", "observer_valve_area"]


@dataclass(frozen=True)
class ValveModel:
    """Identified valve: spool lag tau [s] (0: none), C_peak and A_c as a fraction of the full area (0: constant)."""

    spool_lag: float
    cd_peak: float
    falloff_fraction: float


def discharge_coefficient_of_opening(area, cd_peak: float, falloff_area: float) -> np.ndarray:
    """C_d(A) = C_peak (1 - exp(-|A| / A_c)); C_peak where ``falloff_area`` is 0."""
    a = np.abs(np.asarray(area, dtype=float))
    if falloff_area <= 0.0:
        return np.full(a.shape, float(cd_peak))
    return cd_peak * -np.expm1(-a / falloff_area)


def fit_spool_lag(command, measured, sample_time: float) -> float:
    """First-order lag tau [s] from the spool command to the measured spool (closed-form least squares)."""
    u = np.asarray(command, dtype=float)
    s = np.asarray(measured, dtype=float)
    if u.shape != s.shape or u.size < 10:
        raise BadInputError("spool lag: command and measured spool need one shape and >= 10 samples")
    # s[k+1] - u[k] = a (s[k] - u[k])
    x, y = s[:-1] - u[:-1], s[1:] - u[:-1]
    ok = np.isfinite(x) & np.isfinite(y)
    a = float(np.dot(x[ok], y[ok]) / np.dot(x[ok], x[ok]))
    if not 0.0 < a < 1.0:
        raise BadInputError(f"spool lag: the fitted pole {a:.4g} is not a stable first-order lag")
    return -sample_time / math.log(a)


def lagged_spool(command, tau: float, sample_time: float, initial: float | None = None) -> np.ndarray:
    """The spool position of a first-order lag ``tau`` driven by ``command`` (zero-order hold, exact)."""
    from scipy.signal import lfilter

    u = np.asarray(command, dtype=float)
    if tau <= 0.0:
        return u.copy()
    a = math.exp(-sample_time / tau)
    s0 = float(u[0] if initial is None else initial)
    # s[k+1] = a s[k] + (1 - a) u[k]
    out, _ = lfilter([0.0, 1.0 - a], [1.0, -a], u, zi=[a * s0])
    out[0] = s0
    return out


def spool_areas(spool, rig: PneumaticRig) -> np.ndarray:
    """Signed geometric area of each spool position (:func:`pipeline.physics.valve.spool_to_area`)."""
    from pipeline.observe.offline import _spool_areas

    return _spool_areas(np.ascontiguousarray(spool, dtype=float), rig.valve)


def observer_valve_area(realised_area, rig: PneumaticRig, model: ValveModel) -> np.ndarray:
    """The area to feed an observer that applies the rig's C_nom: C_d(A) A / C_nom (module docstring)."""
    a = np.asarray(realised_area, dtype=float)
    cd = discharge_coefficient_of_opening(a, model.cd_peak, model.falloff_fraction * rig.valve.max_area)
    return cd * a / rig.valve.discharge_coefficient


def fit_cd_opening(time, position, velocity, realised_area, supply_pressure, pressure_a, pressure_b,
                   rig: PneumaticRig, start: tuple[float, float] = (0.7, 0.1),
                   chamber_gamma: float | None = None) -> tuple[float, float]:
    """(C_peak, A_c / A_max) minimising the chamber-pressure residual of the eq. (2) replay (module doc).

    ``chamber_gamma`` None = adiabatic eq. (2); 1.0 = the isothermal law the energy observer integrates
    (eq. 4), so that the identified C_d is the one that observer needs.
    """
    from scipy.optimize import least_squares

    from pipeline.replay.models import replay_pneumatic_chambers

    pa_m, pb_m = np.asarray(pressure_a, dtype=float), np.asarray(pressure_b, dtype=float)
    ok = np.isfinite(pa_m) & np.isfinite(pb_m)
    if np.count_nonzero(ok) < 100:
        raise BadInputError("C_d(opening): needs >= 100 samples of both measured chamber pressures")
    p0 = (float(pa_m[ok][0]), float(pb_m[ok][0]))
    scale = float(np.ptp(np.concatenate([pa_m[ok], pb_m[ok]]))) or 1.0

    def residual(q):
        model = ValveModel(0.0, q[0], q[1])
        pa, pb = replay_pneumatic_chambers(time, position, velocity, observer_valve_area(realised_area, rig, model),
                                           supply_pressure, rig, initial_pressure=p0, chamber_gamma=chamber_gamma)
        return np.concatenate([(pa - pa_m)[ok], (pb - pb_m)[ok]]) / scale

    fit = least_squares(residual, np.asarray(start, dtype=float), bounds=([0.05, 1e-4], [1.0, 2.0]),
                        x_scale=[0.1, 0.05], xtol=1e-10, ftol=1e-12)
    return float(fit.x[0]), float(fit.x[1])
