"""Identify the realised valve opening of the Ch. IV (chemofluidic) rig: spool loop, C_d(opening), tube loss.

The Ch. IV observer (eq. 22) already computes its flows from the measured spool position ("the mass flow
rate is calculated based on the valve spool position", Ch. IV sec. 6); what the text names as the rest of
its error is "the value of the discharge coefficient of the four-way proportional valve ... a function of
the valve area ... in this experiment a constant value" and "frictional losses and time delay due to the
connecting tubes".  Fitted here from logs only (spool command and position, chamber, reservoir pressures):

- **spool loop** from ``spool_command`` (the PID reference with the 100 Hz dither) to ``spool_position``
  as the 2nd-order lag of :func:`pipeline.replay.identify_valve.fit_spool_dynamics` (used only for a log
  without a spool sensor; the observers take the measured spool where it is logged);
- **C_d(opening)** C_d(A) = C_peak (1 - d exp(-|A| / A_c)) with the depth d free (the Ch. III law has
  d = 1, C_d(0) = 0; a slot valve keeps some flow at a crack opening), and optionally a **series tube**
  of area A_t (two orifices in series, the rule of Ch. II eq. 7): A_eff = e A_t / sqrt(e^2 + A_t^2),
  e = C_d(A) |A|.

C_d fit: nonlinear least squares (scipy ``least_squares``) of the observer's own chamber model (Ch. IV
eq. 22: :func:`pipeline.observe.energy.energy_observer_chemofluidic`, the measured reservoir pressure as the
supply) driven by the realised area, against the measured chamber pressures, jointly over the runs.  The
model is the observer's, so the fitted curve is the one that makes the observer best (it absorbs what the
model lacks, as the Ch. III fit does).  Multiple shooting: each run is cut into windows of ``window``
seconds, each replay started at the measured pressures one transducer group delay later (the 30 Hz
2nd-order filter lags 7.5 ms: sqrt(2) / omega_c), its prediction passed through that filter
(:func:`pipeline.replay.identify.inputs.sensor_filter`) and the first ``settle`` seconds left out.  Without
the windows the observer model's constant eq. (44) loss (14.7 W against the emulated wall's fading loss)
pulls a sealed chamber 1 atm/s away and swamps the valve (100-160 kPa RMS on the shipped runs).

With ``--chamber-model`` (:func:`identify_chamber_model_chemofluidic`) the replay is our chamber model instead
(:mod:`pipeline.observe.chamber_model`, "Ch. IV"), over whole runs: a constant C_d, the wall heat h, the chambers'
vent leak and the inflow temperature jointly (4-9 kPa RMS on the shipped runs).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from pipeline.errors import BadInputError
from pipeline.observe.valve_input import ValveModel, observer_valve_area
from pipeline.physics.params import ChemofluidicRig

__all__ = ["ChemoValveRun", "fit_cd_opening_chemofluidic", "identify_valve_model_chemofluidic",
           "identify_chamber_model_chemofluidic",
           "chemofluidic_run_inputs", "WINDOW", "SETTLE"]

#: Multiple-shooting window [s] and the part of each left out while the replay settles [s].
WINDOW = 0.25
SETTLE = 0.03
#: Start and bounds of (C_peak, d, A_c / A_max, A_t / A_max).
_START = (0.4, 0.3, 0.05, 0.8)
_LOWER = (0.05, 0.0, 2e-3, 0.05)
_UPPER = (1.5, 1.0, 1.0, 10.0)


@dataclass(frozen=True)
class ChemoValveRun:
    """One run's inputs of the Ch. IV C_d(opening) fit (SI, one time axis); ``filter_hz`` 0: unfiltered."""

    name: str
    time: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    realised_area: np.ndarray
    reservoir_pressure: np.ndarray
    pressure_a: np.ndarray
    pressure_b: np.ndarray
    filter_hz: float = 0.0


def _windows(run: ChemoValveRun, window: float, settle: float) -> list[tuple[slice, int, int]]:
    """(samples, index of the start pressures, first sample scored) per window of ``run``."""
    t = run.time
    dt = float(np.median(np.diff(t)))
    lead = int(round(math.sqrt(2.0) / (2.0 * math.pi * run.filter_hz) / dt)) if run.filter_hz > 0 else 0
    skip = max(int(round(settle / dt)), lead + 1)
    size = max(int(round(window / dt)), 4 * skip)
    out = []
    for start in range(0, t.size - size // 2, size):
        stop = min(start + size, t.size)
        if stop - start > skip + 10:
            out.append((slice(start, stop), lead, skip))
    return out


def _model(q: Sequence[float], fit_tube: bool) -> ValveModel:
    return ValveModel(0.0, float(q[0]), float(q[2]), cd_drop=float(q[1]), tube_fraction=float(q[3]) if fit_tube else 0.0)


def fit_cd_opening_chemofluidic(runs: Sequence[ChemoValveRun], rig: ChemofluidicRig, *, fit_tube: bool = False,
                                window: float = WINDOW, settle: float = SETTLE,
                                start: Sequence[float] = _START) -> tuple[ValveModel, dict[str, float]]:
    """(C_d(opening) model, replay residual RMS per run [Pa]) over ``runs`` (module docstring)."""
    from scipy.optimize import least_squares

    from pipeline.observe.energy import energy_observer_chemofluidic
    from pipeline.replay.identify.inputs import sensor_filter

    pieces = []
    for r in runs:
        pa_m, pb_m = np.asarray(r.pressure_a, dtype=float), np.asarray(r.pressure_b, dtype=float)
        if not (np.all(np.isfinite(pa_m)) and np.all(np.isfinite(pb_m))) or pa_m.size < 200:
            raise BadInputError(f"C_d(opening): {r.name} needs >= 200 finite samples of both chamber pressures")
        dt = float(np.median(np.diff(r.time)))
        for part, lead, skip in _windows(r, window, settle):
            pieces.append((r.name, r, part, lead, skip, dt))
    if not pieces:
        raise BadInputError("C_d(opening): the runs are too short for one fit window")
    n = 4 if fit_tube else 3

    def replay(q, r, part, lead, dt):
        area = observer_valve_area(r.realised_area[part], rig, _model(q, fit_tube))
        pa_m, pb_m = r.pressure_a[part], r.pressure_b[part]
        pa, pb = energy_observer_chemofluidic(r.time[part], r.position[part], r.velocity[part], area,
                                              r.reservoir_pressure[part], rig,
                                              initial_pressure=(float(pa_m[lead]), float(pb_m[lead])))
        return sensor_filter(pa, dt, r.filter_hz), sensor_filter(pb, dt, r.filter_hz)

    def errors(q):
        out = []
        for name, r, part, lead, skip, dt in pieces:
            pa, pb = replay(q, r, part, lead, dt)
            out.append((name, (pa - r.pressure_a[part])[skip:], (pb - r.pressure_b[part])[skip:]))
        return out

    def residual(q):
        return np.concatenate([np.concatenate([ea, eb]) for _, ea, eb in errors(q)]) / 1e5

    fit = least_squares(residual, np.asarray(start[:n], dtype=float), bounds=(_LOWER[:n], _UPPER[:n]),
                        x_scale=[0.05, 0.1, 0.02, 0.2][:n], xtol=1e-10, ftol=1e-12)
    squares: dict[str, list[float]] = {}
    for name, ea, eb in errors(fit.x):
        acc = squares.setdefault(name, [0.0, 0])
        acc[0] += float(np.sum(ea * ea) + np.sum(eb * eb))
        acc[1] += ea.size + eb.size
    return _model(fit.x, fit_tube), {k: math.sqrt(s / c) for k, (s, c) in squares.items()}


def chemofluidic_run_inputs(log: Any, rig: ChemofluidicRig, name: str, model: ValveModel) -> ChemoValveRun:
    """A Ch. IV log's inputs for the C_d fit, the realised area made exactly as the observers make it."""
    from pipeline.observe.offline import hold_missing
    from pipeline.physics.sensors import pressure_filter_from_metadata
    from pipeline.replay.identify.inputs import DEFAULT_SENSOR_CUTOFF_HZ
    from pipeline.replay.identify_valve import motion_and_geometric_area

    for ch in ("position", "pressure_a", "pressure_b", "pressure_reservoir"):
        if not log.has(ch):
            raise BadInputError(f"{name}: the Ch. IV valve-model fit needs channel {ch} (a run with chamber and "
                                "reservoir pressure sensors)")
    t, x, v, geometric = motion_and_geometric_area(log, rig, name, model)
    stated = pressure_filter_from_metadata(log.metadata)
    cutoff = stated if stated is not None else float(DEFAULT_SENSOR_CUTOFF_HZ.get(str(log.metadata.get("rig", "")), 0.0))
    return ChemoValveRun(name, t, x, v, geometric, hold_missing(log.channel("pressure_reservoir").copy()),
                         hold_missing(log.channel("pressure_a").copy()), hold_missing(log.channel("pressure_b").copy()),
                         cutoff)


def identify_valve_model_chemofluidic(logs: Sequence[Any], rig: ChemofluidicRig, names: Sequence[str] | None = None,
                                      *, fit_tube: bool = False, window: float = WINDOW):
    """Spool loop (first log with spool command and position) and C_d(opening) jointly over Ch. IV ``logs``."""
    from pipeline.replay.identify_valve import ValveFit, spool_loop_of_logs

    names = list(names or [str(log.metadata.get("experiment", f"log{i}")) for i, log in enumerate(logs)])
    fit = ValveFit(ValveModel(0.0, 1.0, 0.0), rig.name)
    bandwidth, damping, fit.first_order_lag, fit.warnings, used = spool_loop_of_logs(logs, rig, start=(25.0, 0.7))
    if used is not None:
        fit.runs.setdefault(names[used], {})["spool_fit"] = True
    base = ValveModel(0.0, 1.0, 0.0, spool_bandwidth_hz=bandwidth, spool_damping=damping)
    runs = [chemofluidic_run_inputs(log, rig, name, base) for log, name in zip(logs, names)]
    cd, rms = fit_cd_opening_chemofluidic(runs, rig, fit_tube=fit_tube, window=window)
    for name, value in rms.items():
        fit.runs.setdefault(name, {})["replay_rms_pa"] = value
    fit.model = ValveModel(0.0, cd.cd_peak, cd.falloff_fraction, spool_bandwidth_hz=bandwidth, spool_damping=damping,
                           cd_drop=cd.cd_drop, tube_fraction=cd.tube_fraction)
    for label, value, (lo, hi) in (("depth d", cd.cd_drop, (_LOWER[1], _UPPER[1])),
                                   ("A_c / A_max", cd.falloff_fraction, (_LOWER[2], _UPPER[2])),
                                   *((("A_t / A_max", cd.tube_fraction, (_LOWER[3], _UPPER[3])),) if fit_tube else ())):
        if value <= lo * (1 + 1e-3) + 1e-9 or value >= hi * (1 - 1e-3):
            fit.warnings.append(f"the fall-off's {label} = {value:.3g} ended on its bound: not identified by these "
                                "runs (C_d near null is seen only through the small flows there)")
    fit.runs = {k: fit.runs[k] for k in names if k in fit.runs}
    return fit


def identify_chamber_model_chemofluidic(logs: Sequence[Any], rig: ChemofluidicRig, names: Sequence[str] | None = None,
                                        *, fit_inflow_temperature: bool = True):
    """``identify --valve-model --chamber-model`` on Ch. IV logs: spool loop, then C_d, h and the vent leak jointly.

    Our chamber model on the Ch. IV rig (:mod:`pipeline.observe.chamber_model`, Ch. IV eq. 22's chambers with a
    gas temperature state, the wall heat h A_w (T - T_w) in place of eq. (44)'s constant loss, and a leak from
    each chamber to the atmosphere, which the emulated rig has) replayed over each whole run from its first
    measured pressures through the transducers' filter, as the pneumatic fit
    (:func:`pipeline.replay.identify_chamber.fit_chamber_model_runs`, the one least-squares fit of both rigs).
    Free: a constant C_d (the eq. 22 fit of the shipped runs finds no fall-off: the packaged
    ``valve_model_ch4_centralized.toml``), h, the vent leak area; with ``fit_inflow_temperature`` also T_in
    (else the rig's valve gas temperature).  The valve has no land leak and the piston no seal leak in the
    Ch. IV truth: held at 0.
    """
    from pipeline.observe.chamber_model import ChamberModel
    from pipeline.replay.identify_chamber import ChamberFit, fit_chamber_model_runs
    from pipeline.replay.identify_valve import ValveRun, spool_loop_of_logs

    names = list(names or [str(log.metadata.get("experiment", f"log{i}")) for i, log in enumerate(logs)])
    bandwidth, damping, lag, warnings, _ = spool_loop_of_logs(logs, rig, start=(25.0, 0.7))
    base = ValveModel(0.0, 1.0, 0.0, spool_bandwidth_hz=bandwidth, spool_damping=damping)
    chemo = [chemofluidic_run_inputs(log, rig, name, base) for log, name in zip(logs, names)]
    runs = [ValveRun(r.name, r.time, r.position, r.velocity, r.realised_area, r.reservoir_pressure, r.pressure_a,
                     r.pressure_b) for r in chemo]
    fixed = {1: 0.0, 3: 0.0, 4: 0.0, **({} if fit_inflow_temperature else {6: 0.0})}
    start = (rig.valve.discharge_coefficient, 0.0, 10.0, 0.0, 0.0, 5e-10, float(rig.products.gas.temperature))
    q, std, rms = fit_chamber_model_runs(runs, rig, start=start, fixed=fixed,
                                         sensor_cutoff_hz=[r.filter_hz for r in chemo])
    keys = ("cd_peak", "falloff_fraction", "heat_transfer_coefficient", "land_leak_area", "piston_leak_area",
            "vent_leak_area", "inflow_temperature")
    fit = ChamberFit(ValveModel(0.0, float(q[0]), 0.0, spool_bandwidth_hz=bandwidth, spool_damping=damping,
                                cd_drop=0.0),
                     ChamberModel(float(q[2]), 0.0, 0.0, vent_leak_area=float(q[5]), inflow_temperature=float(q[6])),
                     rig.name, {name: {"replay_rms_pa": value} for name, value in rms.items()},
                     {k: float(v) for k, v, i in zip(keys, std, range(len(keys))) if i not in fixed}, lag, warnings)
    from pipeline.replay.identify_chamber import _LOWER, _UPPER

    for i, key in enumerate(keys):
        if i not in fixed and (q[i] <= _LOWER[i] * (1 + 1e-6) + 1e-30 or q[i] >= _UPPER[i] * (1 - 1e-6)):
            fit.warnings.append(f"{key} = {q[i]:.4g} ended on its bound: not identified by these runs")
    return fit
