"""Identify the realised valve opening of the Ch. III rig: spool dynamics and the discharge coefficient vs opening.

The dissertation's observers integrate the commanded area with one average C_d (Ch. III sec. 6: "the
mass flow rate calculations are based on the average discharge coefficient ... at small valve openings
... much lower").  What is known on the rig: the spool command (with its 100 Hz dither) and, on the
MPYE, the measured spool position.  Two identified pieces give the observers the realised opening
(:mod:`pipeline.observe.valve_input`, ``run --valve-source identified``):

- **spool dynamics** from ``spool_command`` to ``spool_position``: the MPYE's internal position loop as
  a 2nd-order lag (omega_n, zeta), zero-order-hold discretised (scipy ``cont2discrete``), fitted by
  ``least_squares`` of the simulated spool against the measured one (:func:`fit_spool_dynamics`); the
  first-order lag tau of :func:`fit_spool_lag` (closed form) is kept for comparison: on a chattering
  command it is not the loop's delay (7 ms against the 2.2 ms group delay 2 zeta / omega_n);
- **C_d(opening)**: C_d(A) = C_peak (1 - exp(-|A| / A_c)) (the fall-off the text names), fitted by
  nonlinear least squares (scipy ``least_squares``) of the chamber replay
  (:func:`pipeline.replay.models.replay_pneumatic_chambers`, isothermal by default: the law the energy
  observer integrates, Ch. III eq. 4) driven by the realised area, against the measured chamber
  pressures, jointly over one or more runs (:func:`fit_cd_opening_runs`).

:func:`identify_valve_model` does both on logs; :func:`write_valve_model` writes the ``[valve_model]``
file :func:`pipeline.observe.valve_input.read_valve_model` reads.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.errors import BadInputError
from pipeline.observe.valve_input import (ValveModel, discharge_coefficient_of_opening, lagged_spool,
                                          observer_valve_area, read_valve_model, second_order_spool,
                                          spool_positions_to_area)
from pipeline.physics.params import ChemofluidicRig, PneumaticRig

__all__ = ["ValveModel", "discharge_coefficient_of_opening", "fit_spool_lag", "fit_spool_dynamics",
           "spool_loop_of_logs", "lagged_spool", "second_order_spool", "spool_areas", "fit_cd_opening",
           "fit_cd_opening_runs", "observer_valve_area", "motion_and_geometric_area", "ValveRun", "ValveFit",
           "identify_valve_model", "write_valve_model", "read_valve_model", "identify_valve_model_to_file"]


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


def fit_spool_dynamics(command, measured, sample_time: float, max_spool: float | None = None,
                       start: tuple[float, float] = (80.0, 0.8)) -> tuple[float, float]:
    """(bandwidth [Hz], damping) of the 2nd-order spool loop from command to measured spool (module doc).

    ``max_spool``: the command is clipped to +/- this stroke before the loop (as the valve's driver does).
    """
    from scipy.optimize import least_squares

    u = np.asarray(command, dtype=float)
    s = np.asarray(measured, dtype=float)
    if u.shape != s.shape or u.size < 50 or not (np.all(np.isfinite(u)) and np.all(np.isfinite(s))):
        raise BadInputError("spool dynamics: command and measured spool need one shape, >= 50 finite samples")
    if max_spool is not None:
        u = np.clip(u, -max_spool, max_spool)
    scale = float(np.std(s)) or 1.0

    def residual(q):
        return (second_order_spool(u, q[0], q[1], sample_time, initial=s[0]) - s) / scale

    nyquist = 0.5 / sample_time
    fit = least_squares(residual, np.asarray(start, dtype=float), bounds=([1.0, 0.05], [0.9 * nyquist, 5.0]),
                        x_scale=[10.0, 0.1], xtol=1e-10, ftol=1e-12)
    return float(fit.x[0]), float(fit.x[1])


def spool_loop_of_logs(logs: Sequence[Any], rig: Any, start: tuple[float, float] | None = None
                       ) -> tuple[float, float, float | None, list[str], int | None]:
    """(bandwidth [Hz], damping, first-order lag [s] or None, warnings, index of the log used or None) of the
    spool loop, fitted on the first log with spool command and position (:func:`fit_spool_dynamics`; ``start``:
    its initial (bandwidth, damping)); for every valve and chamber fit of both rigs."""
    for index, log in enumerate(logs):
        if log.has("spool_command") and log.has("spool_position"):
            dt = float(np.median(np.diff(log.time)))
            u, s = log.channel("spool_command"), log.channel("spool_position")
            bandwidth, damping = fit_spool_dynamics(u, s, dt, rig.valve.max_spool, **({"start": start} if start else {}))
            return bandwidth, damping, fit_spool_lag(u, s, dt), [], index
    return 0.0, 0.0, None, ["no log has both spool_command and spool_position: spool dynamics not identified "
                            "(the observers then take the commanded opening without a lag)"], None


def spool_areas(spool, rig: PneumaticRig) -> np.ndarray:
    """Signed geometric area of each spool position (:func:`pipeline.physics.valve.spool_to_area`)."""
    return spool_positions_to_area(spool, rig.valve)


@dataclass(frozen=True)
class ValveRun:
    """One run's inputs of the C_d(opening) fit (SI, on one time axis); ``name`` for the report."""

    name: str
    time: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    realised_area: np.ndarray
    supply_pressure: np.ndarray | float
    pressure_a: np.ndarray
    pressure_b: np.ndarray


def fit_cd_opening_runs(runs: Sequence[ValveRun], rig: PneumaticRig, start: tuple[float, float] = (0.7, 0.1),
                        chamber_gamma: float | None = 1.0) -> tuple[float, float, dict[str, float]]:
    """(C_peak, A_c / A_max, residual RMS per run [Pa]) of the chamber replay over ``runs`` (module doc).

    ``chamber_gamma`` 1.0 = the isothermal law the energy observer integrates (eq. 4, default); None =
    the adiabatic eq. (2).  Each run's replay starts at its first measured pressures.
    """
    from scipy.optimize import least_squares

    from pipeline.replay.models import replay_pneumatic_chambers

    prepared = []
    for r in runs:
        pa_m, pb_m = np.asarray(r.pressure_a, dtype=float), np.asarray(r.pressure_b, dtype=float)
        ok = np.isfinite(pa_m) & np.isfinite(pb_m)
        if np.count_nonzero(ok) < 100:
            raise BadInputError(f"C_d(opening): {r.name} needs >= 100 samples of both measured chamber pressures")
        prepared.append((r, pa_m, pb_m, ok, (float(pa_m[ok][0]), float(pb_m[ok][0]))))
    scale = 1e5

    def replay(q, r, p0):
        area = observer_valve_area(r.realised_area, rig, ValveModel(0.0, q[0], q[1]))
        return replay_pneumatic_chambers(r.time, r.position, r.velocity, area, r.supply_pressure, rig,
                                         initial_pressure=p0, chamber_gamma=chamber_gamma)

    def residual(q):
        parts = []
        for r, pa_m, pb_m, ok, p0 in prepared:
            pa, pb = replay(q, r, p0)
            parts += [(pa - pa_m)[ok] / scale, (pb - pb_m)[ok] / scale]
        return np.concatenate(parts)

    fit = least_squares(residual, np.asarray(start, dtype=float), bounds=([0.05, 1e-4], [1.5, 2.0]),
                        x_scale=[0.1, 0.05], xtol=1e-10, ftol=1e-12)
    rms = {}
    for r, pa_m, pb_m, ok, p0 in prepared:
        pa, pb = replay(fit.x, r, p0)
        rms[r.name] = float(np.sqrt(np.mean(np.concatenate([(pa - pa_m)[ok], (pb - pb_m)[ok]]) ** 2)))
    return float(fit.x[0]), float(fit.x[1]), rms


def fit_cd_opening(time, position, velocity, realised_area, supply_pressure, pressure_a, pressure_b,
                   rig: PneumaticRig, start: tuple[float, float] = (0.7, 0.1),
                   chamber_gamma: float | None = None) -> tuple[float, float]:
    """(C_peak, A_c / A_max) of one run (:func:`fit_cd_opening_runs`; ``chamber_gamma`` None = adiabatic eq. 2)."""
    run = ValveRun("run", np.asarray(time, dtype=float), position, velocity, realised_area, supply_pressure,
                   pressure_a, pressure_b)
    peak, frac, _ = fit_cd_opening_runs([run], rig, start, chamber_gamma)
    return peak, frac


@dataclass
class ValveFit:
    """Result of :func:`identify_valve_model`: the model, how it was found, per-run residuals."""

    model: ValveModel
    rig: str
    runs: dict[str, dict[str, Any]] = field(default_factory=dict)
    first_order_lag: float | None = None
    warnings: list[str] = field(default_factory=list)


def motion_and_geometric_area(log: Any, rig: Any, name: str,
                              model: ValveModel) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A log's time, position, velocity and geometric valve area [s, m, m/s, m^2], the area made exactly as the
    observers make it (``model`` with C_d = 1), for the valve fits of both rigs (Ch. III and Ch. IV)."""
    from pipeline.condition.derivatives import estimate_derivatives
    from pipeline.observe.offline import hold_missing
    from pipeline.observe.valve_input import realised_valve_area

    t = log.time
    x = hold_missing(log.channel("position").copy())
    v, _, _ = estimate_derivatives(t, x, "auto")
    made = realised_valve_area(log, rig, model, lambda ch: hold_missing(log.channel(ch).copy()) if log.has(ch) else None)
    if isinstance(made, str):
        raise BadInputError(f"{name}: {made}")
    return t, x, v, made[0] * rig.valve.discharge_coefficient  # ``model`` has C_d = 1: undo the / C_nom


def _run_inputs(log: Any, rig: PneumaticRig, name: str, model: ValveModel) -> ValveRun:
    """A log's inputs for the C_d fit, the realised area made exactly as the observers make it."""
    for ch in ("position", "pressure_a", "pressure_b"):
        if not log.has(ch):
            raise BadInputError(f"{name}: the valve-model fit needs channel {ch} (a run with chamber pressure sensors)")
    t, x, v, geometric = motion_and_geometric_area(log, rig, name, model)
    supply = log.channel("pressure_supply") if log.has("pressure_supply") else float(rig.supply_pressure)
    return ValveRun(name, t, x, v, geometric, supply, log.channel("pressure_a"), log.channel("pressure_b"))


def identify_valve_model(logs: Sequence[Any], rig: PneumaticRig, names: Sequence[str] | None = None) -> ValveFit:
    """Spool dynamics (first log with spool command and position) and C_d(opening) jointly over ``logs``."""
    names = list(names or [str(log.metadata.get("experiment", f"log{i}")) for i, log in enumerate(logs)])
    fit = ValveFit(ValveModel(0.0, 1.0, 0.0), rig.name)
    bandwidth, damping, fit.first_order_lag, fit.warnings, used = spool_loop_of_logs(logs, rig)
    if used is not None:
        fit.runs.setdefault(names[used], {})["spool_fit"] = True
    base = ValveModel(0.0, 1.0, 0.0, spool_bandwidth_hz=bandwidth, spool_damping=damping)
    runs = [_run_inputs(log, rig, name, base) for log, name in zip(logs, names)]
    peak, frac, rms = fit_cd_opening_runs(runs, rig)
    for name, value in rms.items():
        fit.runs.setdefault(name, {})["replay_rms_pa"] = value
    fit.model = ValveModel(0.0, peak, frac, spool_bandwidth_hz=bandwidth, spool_damping=damping)
    if frac <= 2e-4 or frac >= 1.99:
        fit.warnings.append(f"the fall-off A_c / A_max = {frac:.3g} ended on its bound: C_d(opening) is not "
                            "identified by these runs (use runs that dwell at small and at large openings)")
    return fit


def write_valve_model(fit: ValveFit, path: str | os.PathLike, sources: str = "") -> Path:
    """The ``[valve_model]`` TOML of ``fit`` (atomic), read back before returning."""
    m = fit.model
    src = json.dumps("identified by least squares on the runs below")
    lines = ["# Valve model of the realised opening (pipeline.observe.valve_input), written by",
             "# `python -m pipeline identify --valve-model`; used by `run --valve-source identified`.",
             f"rig = {json.dumps(fit.rig)}", f"runs = {json.dumps(sources or ', '.join(fit.runs))}", "",
             "[valve_model]",
             f"spool_bandwidth_hz = {{ value = {m.spool_bandwidth_hz!r}, unit = \"Hz\", source = {src} }}",
             f"spool_damping = {{ value = {m.spool_damping!r}, unit = \"\", source = {src} }}",
             f"spool_lag = {{ value = {m.spool_lag!r}, unit = \"s\", source = \"first-order lag, used only without "
             f"a 2nd-order loop (0: none)\" }}",
             f"cd_peak = {{ value = {m.cd_peak!r}, unit = \"\", source = {src} }}",
             f"falloff_fraction = {{ value = {m.falloff_fraction!r}, unit = \"\", source = {src} }}"]
    if m.cd_drop != 1.0 or m.tube_fraction > 0.0:  # the Ch. IV law (identify_valve_chemo)
        lines += [f"cd_drop = {{ value = {m.cd_drop!r}, unit = \"\", source = {src} }}",
                  f"tube_fraction = {{ value = {m.tube_fraction!r}, unit = \"\", source = {src} }}"]
    if fit.first_order_lag is not None:
        lines.append(f"# first-order lag fitted for comparison: {fit.first_order_lag:.6g} s (not used)")
    lines += [f"# warning: {w}" for w in fit.warnings]
    lines += ["", "[valve_model.replay_rms_pa]"]
    lines += [f"{json.dumps(k)} = {v['replay_rms_pa']!r}" for k, v in fit.runs.items() if "replay_rms_pa" in v]
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp")
    tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")
    os.replace(tmp, out)
    read_valve_model(out)
    return out


def logs_of_one_rig(paths: Sequence[str | os.PathLike], rig_name: str | None = None) -> tuple[list, str, Any]:
    """The logs at ``paths``, their one rig's id and the rig (``rig_name`` overrides the logs' ``rig``).

    A fit over runs of several rigs is refused (:class:`BadInputError`): each rig has its own valve.
    """
    from pipeline.ingest import read_log
    from pipeline.physics.params import load_rig

    logs = [read_log(p) for p in paths]
    rigs = {str(log.metadata.get("rig", "")) for log in logs}
    rig_id = rig_name or (rigs.pop() if len(rigs) == 1 else None)
    if not rig_id:
        raise BadInputError(f"logs of several rigs {sorted(rigs)}: fit one rig at a time or pass --rig")
    return logs, rig_id, load_rig(rig_id)


def identify_valve_model_to_file(paths: Sequence[str | os.PathLike], output: str | os.PathLike,
                                 rig_name: str | None = None) -> int:
    """``identify --valve-model``: read the logs, fit, print the model and residuals, write ``output``."""
    logs, rig_id, rig = logs_of_one_rig(paths, rig_name)
    names = [Path(p).stem for p in paths]
    if isinstance(rig, PneumaticRig):
        fit = identify_valve_model(logs, rig, names)
    elif isinstance(rig, ChemofluidicRig):  # Ch. IV: C_d depth and tube loss too (identify_valve_chemo)
        from pipeline.replay.identify_valve_chemo import identify_valve_model_chemofluidic

        fit = identify_valve_model_chemofluidic(logs, rig, names)
    else:
        raise BadInputError(f"--valve-model needs a servo rig (Ch. III pneumatic or Ch. IV chemofluidic), got {rig_id!r}")
    m = fit.model
    print(f"spool loop {m.spool_bandwidth_hz:.4g} Hz, damping {m.spool_damping:.3g}"
          + (f" (first-order lag {1e3 * fit.first_order_lag:.3g} ms)" if fit.first_order_lag else ""))
    drop = "" if m.cd_drop == 1.0 else f"{m.cd_drop:.4g} "
    tube = f", tube {m.tube_fraction:.4g} A_max in series" if m.tube_fraction > 0 else ""
    print(f"C_d(A) = {m.cd_peak:.4g} (1 - {drop}exp(-|A| / ({m.falloff_fraction:.4g} A_max))){tube}  rig {rig.name}")
    for name, row in fit.runs.items():
        if "replay_rms_pa" in row:
            law = "isothermal" if isinstance(rig, PneumaticRig) else "eq. (22) windowed"
            print(f"  {name:36s} {law} replay residual {row['replay_rms_pa'] / 1e3:.2f} kPa RMS")
    for w in fit.warnings:
        print(f"warning: {w}")
    path = write_valve_model(fit, output, ", ".join(names))
    print(f"wrote {path}; use it with `python -m pipeline run LOG --valve-source identified --valve-model {path}`")
    return 0
