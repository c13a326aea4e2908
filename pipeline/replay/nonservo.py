"""Logs that are not servo runs: pressure statistics, leak-down fit, force-based friction map.

A log with position and pressure but no valve command (a friction test driven
from outside, a leak-down of a closed chamber) is reported for what it is
(issue 10): :func:`analyse_non_servo` returns the metrics below; none of them is
a criterion by itself (the run is ``unchecked`` unless the lab gives criteria
for them, :mod:`pipeline.criteria`).

- ``pressure_statistics``: per measured pressure channel, samples, min, max,
  mean, standard deviation [Pa abs].
- ``leak_down``: the longest stretch where the piston is at rest (speed below
  :data:`REST_SPEED`) and a chamber holds more than :data:`LEAK_MIN_DIFFERENCE`
  above (or below) the atmosphere, fitted with the closed-chamber decay

      p(t) = p_inf + (p_0 - p_inf) exp(-(t - t_0) / tau)

  (an isothermal chamber leaking through a laminar path: dm/dt proportional to
  p - p_inf, with m = p V / (R T) at constant V, Ch. II eq. 47 with no inflow
  and no volume change).  Reported: ``time_constant`` tau [s], ``pressure_start``,
  ``pressure_final`` [Pa], ``leak_rate`` dp/dt at t_0 [Pa/s], ``mass_leak_rate``
  (V dp/dt / (R T), with V the chamber volume at the held position) [kg/s], the
  residual RMS and the window.
- ``friction``: the friction force the load cell implies, from the piston's
  equation of motion (Ch. III eq. 1) with the canonical ``force`` channel
  (force the load cell applies to the rod, + toward +x):

      F_f = F_p + F_load - M a,   F_p = P_a A_a - P_b A_b - P_atm A_r

  (a chamber whose pressure is not logged is taken at the atmosphere, with a
  warning).  Fitted on the samples moving faster than :data:`REST_SPEED`:
  Coulomb + viscous ``F_f = F_c sgn(v) + B v`` (linear least squares, the
  dissertation's model) and Stribeck ``F_f = (F_c + (F_s - F_c) exp(-(v/v_s)^2))
  sgn(v) + B v`` (``scipy.optimize.least_squares``), each with parameter
  standard deviations from the Jacobian; the friction-velocity map is the mean
  friction force in :data:`MAP_BINS` velocity bins.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from pipeline.log import Log
from pipeline.physics.load import stribeck_friction as _stribeck

#: Piston speed below which it counts as at rest [m/s].
REST_SPEED = 2e-3
#: A leak-down needs the chamber at least this far from the atmosphere [Pa].
LEAK_MIN_DIFFERENCE = 10e3
#: ... for at least this long [s] and this many samples.
LEAK_MIN_DURATION = 2.0
LEAK_MIN_SAMPLES = 20
#: Velocity bins of the friction-velocity map.
MAP_BINS = 24
#: Fewest moving samples a friction fit needs.
FRICTION_MIN_SAMPLES = 50

_PRESSURES = ("pressure_a", "pressure_b", "pressure_vessel", "pressure_reservoir", "pressure_supply", "pressure_tank")


def pressure_statistics(log: Log) -> dict[str, dict[str, float]]:
    """Samples, min, max, mean and standard deviation [Pa] of each measured pressure channel."""
    out: dict[str, dict[str, float]] = {}
    for name in _PRESSURES:
        if log.has(name):
            p = log.channel(name)
            p = p[np.isfinite(p)]
            if p.size:
                out[name] = {"samples": int(p.size), "min": float(p.min()), "max": float(p.max()),
                             "mean": float(p.mean()), "std": float(p.std())}
    return out


def _speed(log: Log) -> np.ndarray | None:
    for name in ("condition/velocity", "velocity"):
        if log.has(name):
            return np.abs(log.channel(name))
    return None


def _longest_run(mask: np.ndarray) -> slice | None:
    edges = np.diff(np.concatenate(([0], mask.view(np.int8), [0])))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    if not starts.size:
        return None
    k = int(np.argmax(stops - starts))
    return slice(int(starts[k]), int(stops[k]))


def fit_leak_down(time: np.ndarray, pressure: np.ndarray) -> dict[str, Any]:
    """Fit ``p_inf + (p_0 - p_inf) exp(-(t - t_0)/tau)`` to one window (module docstring); SI."""
    from scipy.optimize import curve_fit

    ok = np.isfinite(pressure)
    t, p = time[ok] - time[ok][0], pressure[ok]
    span = float(t[-1]) if t.size else 0.0

    def model(x, p_inf, dp, tau):
        return p_inf + dp * np.exp(-x / tau)

    guess = (float(p[-1]) - 0.1 * (float(p[0]) - float(p[-1])), float(p[0] - p[-1]) or 1.0, max(span, 1e-3))
    try:
        popt, pcov = curve_fit(model, t, p, p0=guess, maxfev=20000)
    except (RuntimeError, ValueError) as exc:
        return {"reason": f"decay fit did not converge ({exc})"}
    p_inf, dp, tau = (float(v) for v in popt)
    std = np.sqrt(np.clip(np.diag(pcov), 0.0, None)) if np.all(np.isfinite(pcov)) else np.full(3, np.nan)
    resid = p - model(t, *popt)
    if not (tau > 0.0 and math.isfinite(tau)):
        return {"reason": f"fitted time constant {tau:g} s is not a decay"}
    return {"time_constant": tau, "time_constant_std": float(std[2]), "pressure_start": p_inf + dp,
            "pressure_final": p_inf, "pressure_final_std": float(std[0]), "leak_rate": -dp / tau,
            "residual_rms": float(np.sqrt(np.mean(resid ** 2))), "samples": int(t.size),
            "extrapolated": bool(tau > span)}


def leak_down(log: Log, rig: Any) -> dict[str, Any]:
    """The leak-down of the chamber held longest at rest away from the atmosphere (module docstring)."""
    speed = _speed(log)
    atmosphere = float(rig.atmospheric_pressure)
    best: tuple[float, str, slice] | None = None
    for name in ("pressure_a", "pressure_b", "pressure_vessel", "pressure_reservoir"):
        if not log.has(name):
            continue
        p = log.channel(name)
        # a gap (NaN) does not end a held stretch: only a sample that moves or is near the atmosphere does
        with np.errstate(invalid="ignore"):
            mask = ~(np.abs(p - atmosphere) <= LEAK_MIN_DIFFERENCE)
            if speed is not None:
                mask &= ~(speed >= REST_SPEED)
        mask &= np.isfinite(p).cumsum() > 0  # not before the first reading
        run = _longest_run(mask)
        if run is not None:
            length = float(log.time[run.stop - 1] - log.time[run.start])
            if best is None or length > best[0]:
                best = (length, name, run)
    if best is None or best[0] < LEAK_MIN_DURATION or best[2].stop - best[2].start < LEAK_MIN_SAMPLES:
        return {"reason": (f"no chamber held at rest more than {LEAK_MIN_DIFFERENCE / 1e3:g} kPa from the atmosphere "
                           f"for {LEAK_MIN_DURATION:g} s (not a leak-down log)")}
    length, name, run = best
    fit = fit_leak_down(log.time[run], log.channel(name)[run])
    fit.update(channel=name, start=float(log.time[run.start]), end=float(log.time[run.stop - 1]))
    volume = _chamber_volume(log, rig, name, run)
    gas = getattr(rig, "gas", None)
    if volume is not None and gas is not None and "leak_rate" in fit:
        fit["chamber_volume"] = volume
        fit["mass_leak_rate"] = volume * fit["leak_rate"] / (gas.gas_constant * gas.temperature)
    return fit


def _chamber_volume(log: Log, rig: Any, name: str, run: slice) -> float | None:
    cyl = getattr(rig, "cylinder", None)
    if name == "pressure_vessel":
        return getattr(rig, "volume", None)
    if cyl is None or not log.has("position") or name not in ("pressure_a", "pressure_b"):
        return None
    x = float(np.nanmedian(log.channel("position")[run]))
    return (cyl.dead_volume_a + cyl.area_a * x) if name == "pressure_a" else (
        cyl.dead_volume_b + cyl.area_b * (cyl.stroke - x))


def fit_friction(velocity: np.ndarray, friction: np.ndarray) -> dict[str, Any]:
    """Coulomb + viscous (linear) and Stribeck (nonlinear) fits of friction force vs velocity, and the map; SI."""
    from scipy.optimize import least_squares

    ok = np.isfinite(velocity) & np.isfinite(friction) & (np.abs(velocity) > REST_SPEED)
    v, f = velocity[ok], friction[ok]
    if v.size < FRICTION_MIN_SAMPLES:
        return {"reason": f"{v.size} samples moving faster than {REST_SPEED * 1e3:g} mm/s (need {FRICTION_MIN_SAMPLES})"}
    design = np.column_stack((np.sign(v), v))
    coef, *_ = np.linalg.lstsq(design, f, rcond=None)
    resid = f - design @ coef
    dof = max(v.size - 2, 1)
    cov = np.linalg.inv(design.T @ design) * float(resid @ resid) / dof
    linear = {"coulomb_friction": float(coef[0]), "viscous_friction": float(coef[1]),
              "coulomb_friction_std": float(np.sqrt(cov[0, 0])), "viscous_friction_std": float(np.sqrt(cov[1, 1])),
              "residual_rms": float(np.sqrt(np.mean(resid ** 2)))}
    vmax = float(np.max(np.abs(v)))
    start = np.array([coef[0], 1.2 * abs(coef[0]) + 1e-3, 0.1 * vmax, max(coef[1], 0.0)])
    sol = least_squares(lambda q: _stribeck(q, v) - f, start,
                        bounds=([0.0, 0.0, 1e-5, 0.0], [np.inf, np.inf, vmax, np.inf]))
    s_resid = sol.fun
    try:
        s_cov = np.linalg.inv(sol.jac.T @ sol.jac) * float(s_resid @ s_resid) / max(v.size - 4, 1)
        s_std = np.sqrt(np.clip(np.diag(s_cov), 0.0, None))
    except np.linalg.LinAlgError:
        s_std = np.full(4, np.nan)
    stribeck = {k: float(x) for k, x in zip(("coulomb_friction", "static_friction", "stribeck_velocity",
                                            "viscous_friction"), sol.x)}
    stribeck.update({f"{k}_std": float(x) for k, x in zip(("coulomb_friction", "static_friction",
                                                         "stribeck_velocity", "viscous_friction"), s_std)})
    stribeck["residual_rms"] = float(np.sqrt(np.mean(s_resid ** 2)))
    edges = np.linspace(-vmax, vmax, MAP_BINS + 1)
    which = np.clip(np.digitize(v, edges) - 1, 0, MAP_BINS - 1)
    counts = np.bincount(which, minlength=MAP_BINS)
    sums = np.bincount(which, weights=f, minlength=MAP_BINS)
    centers = 0.5 * (edges[1:] + edges[:-1])
    keep = counts > 0
    return {"parameters": linear, "stribeck": stribeck, "samples": int(v.size),
            "map": {"velocity": centers[keep].tolist(), "friction": (sums[keep] / counts[keep]).tolist(),
                    "count": counts[keep].tolist()}}


def friction_from_force(log: Log, rig: Any) -> tuple[dict[str, Any], list[str]]:
    """The friction map of a log with ``force`` (module docstring); (result, warnings)."""
    warnings: list[str] = []
    need = [c for c in ("force", "condition/velocity", "condition/acceleration") if not log.has(c)]
    if need:
        return {"reason": f"no {', '.join(need)} channel"}, warnings
    cyl, atm = rig.cylinder, float(rig.atmospheric_pressure)
    pressures = {}
    for ch in ("a", "b"):
        name = f"pressure_{ch}"
        if log.has(name):
            pressures[ch] = log.channel(name)
        else:
            pressures[ch] = np.full(log.time.size, atm)
            warnings.append(f"friction: {name} not logged; chamber {ch.upper()} taken at the atmosphere "
                            "(vented) in the force balance")
    f_pneu = pressures["a"] * cyl.area_a - pressures["b"] * cyl.area_b - atm * cyl.rod_area
    friction = f_pneu + log.channel("force") - rig.load.mass * log.channel("condition/acceleration")
    result = fit_friction(log.channel("condition/velocity"), friction)
    result["model"] = "F_f = F_pneumatic + force - M a (Ch. III eq. 1); force = load cell on the rod, + toward +x"
    result["rig_nominal"] = {"coulomb_friction": float(rig.load.coulomb_friction),
                             "viscous_friction": float(rig.load.viscous_friction)}
    return result, warnings


def analyse_non_servo(log: Log, rig: Any, servo: bool = False) -> tuple[dict[str, Any], list[str]]:
    """Metrics of a conditioned log that is not a servo run; (metrics, warnings).  Keys only where they apply.

    A servo run (``servo=True``) gets only the friction map, where it logs ``force``."""
    metrics: dict[str, Any] = {}
    warnings: list[str] = []
    stats = pressure_statistics(log) if not servo else {}
    if stats:
        metrics["pressure_statistics"] = stats
        metrics["leak_down"] = leak_down(log, rig)
    if log.has("force") and getattr(rig, "cylinder", None) is not None:
        metrics["friction"], notes = friction_from_force(log, rig)
        warnings.extend(notes)
    return metrics, warnings


__all__ = ["analyse_non_servo", "fit_friction", "fit_leak_down", "friction_from_force", "leak_down",
           "pressure_statistics"]
