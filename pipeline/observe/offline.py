"""Every observer, offline, on a conditioned log (the ``observe`` step of ``python -m pipeline run``).

:func:`run_observers` picks the inputs from the log, runs

- ``energy``: the energy-based Lyapunov observer, pneumatic (Ch. III eq. 4) or
  chemofluidic (Ch. IV eq. 22) by the rig's kind;
- ``force_error``: the force-error observer (Ch. III eqs. 10 to 18), pneumatic, or
  on chemofluidic logs with the Ch. IV eq. (22) chamber model
  (:func:`~pipeline.observe.force_error.force_error_observer_chemofluidic`);
- ``ukf``: the filterpy UKF baseline over (x, v, P_a, P_b), pneumatic or
  chemofluidic plant (:mod:`pipeline.observe.kalman`),

and returns the estimates on the log's time axis with the reason for each one
it skipped.

Inputs (all SI):

- position: ``position``;
- velocity, acceleration: ``derivatives="estimated"`` (default) takes the
  condition stage's zero-lag ``condition/velocity`` / ``condition/acceleration``,
  ``"logged"`` the rig's analog-differentiator channels ``velocity`` /
  ``acceleration`` (what the on-board observer used).  When the chosen pair
  is missing the other is used and a warning says so;
- valve area: ``valve_source="valve_area"`` (the logged signed area),
  ``"spool_position"`` (:func:`pipeline.physics.valve.spool_to_area` of the
  measured spool position), ``"auto"`` (default: ``valve_area`` if logged,
  else the spool), or ``"identified"`` (ours, issue 13: the realised opening -- measured spool, else the
  spool command through the identified lag -- with the identified C_d(opening),
  :mod:`pipeline.observe.valve_input`; ``valve_model`` = a ValveModel, a model file or None for the
  rig's packaged one);
- supply: ``pressure_supply`` (pneumatic; the rig's ``supply_pressure`` when
  not logged) or the measured ``pressure_reservoir`` (chemofluidic, required);
- initial pressure: ``initial_pressure`` (default 101325 Pa in both
  chambers, the dissertation's Fig. 3-4 start), a scalar, a pair, or None
  for the rig's atmospheric pressure.

Missing samples (NaN left by resampling across a gap) in an input are filled
by holding the neighbouring sample; the count is reported as a warning.

The UKF runs 2 000 to 5 000 samples/s: logs longer than ``ukf_max_samples``
(default :data:`UKF_MAX_SAMPLES`) skip it with that reason unless
``ukf_max_samples=None``.
"""

from __future__ import annotations

import time as _time
from functools import partial
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pipeline.errors import BadInputError
from pipeline.log import Log
from pipeline.observe.chamber_model import (CHAMBER_MODELS, OURS_MAX_STEP, chamber_force_error_observer_pneumatic,
                                            chamber_observer, chamber_record, resolve_chamber_model)
from pipeline.observe.energy import energy_observer_chemofluidic, energy_observer_pneumatic
from pipeline.observe.force_error import force_error_observer_chemofluidic, force_error_observer_pneumatic
from pipeline.observe.kalman import ukf_chemofluidic, ukf_pneumatic
from pipeline.observe.substep import OBSERVER_MAX_STEP, on_sub_grid, sub_grid
from pipeline.physics.params import ChemofluidicRig, PneumaticRig
from pipeline.observe.valve_input import realised_valve_area, resolve_valve_model, spool_positions_to_area

#: Observers in run order.
OBSERVERS = ("energy", "force_error", "ukf")
#: Longest log (samples) on which the UKF runs by default (~4 to 10 s of CPU at 2 to 5 k samples/s).
UKF_MAX_SAMPLES = 20_000
#: Default initial pressure of every observer in both chambers [Pa] (Ch. III sec. 6).
DEFAULT_INITIAL_PRESSURE = 101325.0
#: Where velocity and acceleration come from: the condition stage's zero-lag estimates or the rig's analog
#: channels.  One spelling for run, replay, observe and identify; "estimate" (identify's old word) is accepted.
DERIVATIVE_SOURCES = ("estimated", "logged")
DERIVATIVE_ALIASES = {"estimate": "estimated"}
#: The observers' valve input, and its default everywhere (run, replay, identify): "auto" is the
#: commanded valve_area when logged, else the area of the measured spool.
VALVE_SOURCES = ("auto", "valve_area", "spool_position", "identified")
DEFAULT_VALVE_SOURCE = "auto"

_DERIVATIVE_CHANNELS = {
    "estimated": ("condition/velocity", "condition/acceleration"),
    "logged": ("velocity", "acceleration"),
}


@dataclass
class ObserverInputs:
    """What the observers are fed, on the log's time axis (SI), and where each input came from."""

    time: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray | None
    valve_area: np.ndarray
    supply_pressure: np.ndarray | float
    sources: dict[str, str]
    warnings: list[str] = field(default_factory=list)


@dataclass
class ObserverRun:
    """Output of :func:`run_observers`.

    ``estimates``: observer name -> (P_a_hat, P_b_hat) [Pa]; ``skipped``: name ->
    reason; ``inputs``: JSON-ready description of the inputs and settings;
    ``timings``: name -> wall time [s]; ``warnings``: notes for the summary.
    """

    estimates: dict[str, tuple[np.ndarray, np.ndarray]]
    skipped: dict[str, str]
    inputs: dict[str, Any]
    timings: dict[str, float]
    warnings: list[str]

    def channels(self) -> dict[str, np.ndarray]:
        """``observer/<name>/pressure_a`` / ``_b`` columns (canonical channel names)."""
        out = {}
        for name, (pa, pb) in self.estimates.items():
            out[f"observer/{name}/pressure_a"] = pa
            out[f"observer/{name}/pressure_b"] = pb
        return out


def hold_missing(values: np.ndarray) -> np.ndarray:
    """``values`` with each NaN replaced by the previous finite sample (the first finite one at the start).

    All-NaN input is returned unchanged.
    """
    bad = ~np.isfinite(values)
    if not bad.any() or bad.all():
        return values
    idx = np.where(~bad, np.arange(values.size), 0)
    np.maximum.accumulate(idx, out=idx)  # forward hold
    out = values[idx]
    first = int(np.argmax(~bad))
    out[:first] = values[first]  # backward hold at the start
    return out


def _filled(log: Log, name: str, warnings: list[str]) -> np.ndarray | None:
    """The channel with NaN samples held from the neighbours; None if absent or all NaN."""
    if not log.has(name):
        return None
    values = log.channel(name)
    bad = ~np.isfinite(values)
    if bad.all():
        return None
    if bad.any():
        warnings.append(f"observe: {int(bad.sum())} missing samples of {name} held from the previous sample")
    return hold_missing(values)


def observer_inputs(log: Log, rig: PneumaticRig | ChemofluidicRig, derivatives: str = "estimated",
                    valve_source: str = DEFAULT_VALVE_SOURCE, valve_model: Any = None) -> ObserverInputs | str:
    """The observers' inputs from ``log`` (module docstring), or the reason they cannot run."""
    derivatives = DERIVATIVE_ALIASES.get(derivatives, derivatives)
    if derivatives not in DERIVATIVE_SOURCES:
        raise BadInputError(f"derivatives must be one of {DERIVATIVE_SOURCES}, got {derivatives!r}")
    if valve_source not in VALVE_SOURCES:
        raise BadInputError(f"valve_source must be one of {VALVE_SOURCES}, got {valve_source!r}")
    warnings: list[str] = []
    sources: dict[str, str] = {}
    position = _filled(log, "position", warnings)
    if position is None:
        return "no position channel"
    # valve area
    area = None
    if valve_source in ("auto", "valve_area"):
        area = _filled(log, "valve_area", warnings)
        if area is not None:
            sources["valve_area"] = "valve_area"
    if area is None and valve_source in ("auto", "spool_position"):
        spool = _filled(log, "spool_position", warnings)
        if spool is not None:
            area = spool_positions_to_area(spool, rig.valve)
            sources["valve_area"] = "spool_to_area(spool_position)"
    if valve_source == "identified":
        model = resolve_valve_model(valve_model, rig)
        if isinstance(model, str):
            return model
        made = realised_valve_area(log, rig, model, lambda name: _filled(log, name, warnings))
        if isinstance(made, str):
            return made
        area, sources["valve_area"] = made
    if area is None:
        return ("no valve area: the log has neither valve_area nor spool_position (open-loop run?)"
                if valve_source == "auto" else f"valve_source={valve_source!r} but that channel is not in the log")
    # velocity and acceleration
    other = "logged" if derivatives == "estimated" else "estimated"
    chosen = derivatives
    v_name, a_name = _DERIVATIVE_CHANNELS[derivatives]
    velocity = _filled(log, v_name, warnings)
    if velocity is None:
        v_name, a_name = _DERIVATIVE_CHANNELS[other]
        velocity = _filled(log, v_name, warnings)
        chosen = other
        if velocity is None:
            return "no velocity: neither condition/velocity nor velocity in the log"
        warnings.append(f"observe: derivatives={derivatives!r} asked, but {_DERIVATIVE_CHANNELS[derivatives][0]} "
                        f"is missing; used {v_name} / {a_name}")
    acceleration = _filled(log, a_name, warnings)
    sources["velocity"] = v_name
    sources["acceleration"] = a_name if acceleration is not None else "absent"
    sources["derivatives"] = chosen
    # supply
    if isinstance(rig, PneumaticRig):
        supply = _filled(log, "pressure_supply", warnings)
        if supply is None:
            supply = float(rig.supply_pressure)
            sources["supply_pressure"] = f"rig {rig.name} supply_pressure ({supply:.0f} Pa)"
        else:
            sources["supply_pressure"] = "pressure_supply"
    else:
        supply = _filled(log, "pressure_reservoir", warnings)
        if supply is None:
            return "no pressure_reservoir channel (the chemofluidic observer needs the measured reservoir pressure)"
        sources["supply_pressure"] = "pressure_reservoir"
        if np.any(supply <= 0.0):
            supply = np.maximum(supply, 1.0)
            warnings.append("observe: non-positive reservoir pressure samples floored at 1 Pa")
    return ObserverInputs(log.time, position, velocity, acceleration, area, supply, sources, warnings)


def _on_observer_grid(inputs: ObserverInputs, grid: Any, max_step: float | None,
                      description: dict[str, Any]) -> tuple[np.ndarray, ObserverInputs]:
    """The time axis and inputs the causal observers integrate on: the log's, or a sub-grid of a coarse log.

    On a sub-grid (:mod:`pipeline.observe.substep`) the inputs are interpolated linearly between samples; the
    step is recorded in ``description["substeps"]`` and a warning.
    """
    t = inputs.time
    if grid is None:
        return t, inputs
    fine = ObserverInputs(grid.time, *(on_sub_grid(grid, t, getattr(inputs, f)) for f in
                                       ("position", "velocity", "acceleration", "valve_area", "supply_pressure")),
                          inputs.sources)
    description["substeps"] = {"max_step_s": max_step, "step_s": grid.step, "per_sample_max": grid.substeps,
                               "interpolation": "linear", "observers": ["energy", "force_error"]}
    inputs.warnings.append(
        f"observe: the log's samples ({1e3 * float(np.median(np.diff(t))):.3g} ms) are coarser than the "
        f"observers' {1e3 * max_step:.3g} ms step: energy and force_error integrated in up to {grid.substeps} "
        f"sub-steps per sample ({1e3 * grid.step:.3g} ms), inputs interpolated linearly between samples "
        "(the UKF stays on the log's grid)")
    return grid.time, fine


def _our_chamber(observer_chamber: str, valve_source: str, valve_model: Any, rig: Any) -> tuple[Any, Any] | str:
    """(valve-model file, ChamberModel) of ``observer_chamber="ours"``, or the reason the observers are skipped."""
    if observer_chamber not in CHAMBER_MODELS:
        raise BadInputError(f"observer_chamber must be one of {CHAMBER_MODELS}, got {observer_chamber!r}")
    if valve_source != "identified":
        raise BadInputError(f"observer_chamber='ours' needs valve_source='identified' (its C_d(opening) is fitted "
                            f"with the chamber model), got {valve_source!r}")
    return resolve_chamber_model(valve_model, rig)


def run_observers(log: Log, rig: PneumaticRig | ChemofluidicRig, *, derivatives: str = "estimated",
                  initial_pressure: Any = DEFAULT_INITIAL_PRESSURE, valve_source: str = DEFAULT_VALVE_SOURCE,
                  observers: tuple[str, ...] = OBSERVERS,
                  ukf_max_samples: int | None = UKF_MAX_SAMPLES,
                  max_step: float | None = OBSERVER_MAX_STEP, valve_model: Any = None,
                  observer_chamber: str = "dissertation") -> ObserverRun:
    """Run the requested observers on ``log`` with ``rig`` (module docstring).

    ``max_step`` [s]: on a log coarser than this the energy and force-error observers integrate on a
    sub-grid with the inputs interpolated linearly between samples (:mod:`pipeline.observe.substep`,
    recorded in ``inputs["substeps"]`` and the warnings); None integrates on the log's grid.
    ``valve_model``: with ``valve_source="identified"``, a :class:`~pipeline.observe.valve_input.ValveModel`,
    a valve-model file, or None (the rig's packaged model).
    ``observer_chamber``: ``"dissertation"`` (eq. 4 / eq. 2 chambers) or ``"ours"`` (with ``valve_source=
    "identified"``: the energy and force-error observers on our chamber model, wall heat and leaks,
    :mod:`pipeline.observe.chamber_model`, Ch. III and Ch. IV rigs; the valve model and the chamber model from one file, ``valve_model``
    or the rig's packaged one).
    """
    # long: one dispatch for the three observers, the dissertation's chambers and ours, and their sub-grid
    unknown = set(observers) - set(OBSERVERS)
    if unknown:
        raise BadInputError(f"unknown observers {sorted(unknown)}; choose from {OBSERVERS}")
    if not isinstance(rig, (PneumaticRig, ChemofluidicRig)):
        raise BadInputError(f"run_observers needs a rig parameter set, got {type(rig).__name__}")
    estimates: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    skipped: dict[str, str] = {}
    timings: dict[str, float] = {}
    chamber = None if observer_chamber == "dissertation" else _our_chamber(observer_chamber, valve_source,
                                                                           valve_model, rig)
    if isinstance(chamber, str):
        return ObserverRun({}, {name: chamber for name in observers}, {"reason": chamber}, {}, [])
    if chamber is not None:
        valve_model = chamber[0]
    inputs = observer_inputs(log, rig, derivatives, valve_source, valve_model)
    p0 = rig.atmospheric_pressure if initial_pressure is None else initial_pressure
    if isinstance(inputs, str):
        return ObserverRun({}, {name: inputs for name in observers}, {"reason": inputs}, {}, [])
    pneumatic = isinstance(rig, PneumaticRig)
    t = inputs.time
    description: dict[str, Any] = {
        "sources": inputs.sources,
        "initial_pressure": np.atleast_1d(np.asarray(p0, dtype=float)).tolist(),
        "rig_kind": "pneumatic" if pneumatic else "chemofluidic",
        "samples": int(t.size),
        "ukf_max_samples": ukf_max_samples,
    }
    if chamber is not None:
        description["chamber_model"] = chamber_record(chamber[1])
        max_step = None if max_step is None else min(max_step, OURS_MAX_STEP)  # ours: a 0.25 ms sub-grid
    grid = sub_grid(t, max_step) if any(o in observers for o in ("energy", "force_error")) else None
    tf, fine = _on_observer_grid(inputs, grid, max_step, description)
    for name in observers:
        start = _time.perf_counter()
        if name == "energy":
            fn = energy_observer_pneumatic if pneumatic else energy_observer_chemofluidic
            fn = fn if chamber is None else partial(chamber_observer, model=chamber[1])
            estimates[name] = fn(tf, fine.position, fine.velocity, fine.valve_area, fine.supply_pressure,
                                 rig, initial_pressure=p0)
        elif name == "force_error":
            if inputs.acceleration is None:
                skipped[name] = "no acceleration channel (logged or estimated)"
                continue
            fn = force_error_observer_pneumatic if pneumatic else force_error_observer_chemofluidic
            acceleration = fine.acceleration
            if log.has("force"):  # measured-force variant (load cell on the rod): force_error.py
                from pipeline.observe.force_error import measured_force_acceleration

                load = np.interp(tf, log.time, log.channel("force"), left=np.nan, right=np.nan)
                acceleration = measured_force_acceleration(acceleration, load, rig.load.mass)
                description["force_error_variant"] = "measured force (the log's force channel)"
            fn = fn if chamber is None else partial(chamber_force_error_observer_pneumatic, model=chamber[1])
            estimates[name] = fn(tf, fine.position, fine.velocity,
                                 acceleration, fine.valve_area, fine.supply_pressure, rig,
                                 initial_pressure=p0)
        elif name == "ukf":
            if ukf_max_samples is not None and t.size > ukf_max_samples:
                skipped[name] = (f"log has {t.size} samples, more than ukf_max_samples = {ukf_max_samples} "
                                 "(the filterpy UKF runs ~5 000 samples/s); pass ukf_max_samples=None to run it")
                continue
            ukf = ukf_pneumatic if pneumatic else ukf_chemofluidic
            result = ukf(t, inputs.position, inputs.valve_area, inputs.supply_pressure, rig,
                         initial_pressure=p0, velocity=inputs.velocity)
            estimates[name] = (result.pa_hat, result.pb_hat)
        if grid is not None and name != "ukf" and name in estimates:
            pa_f, pb_f = estimates[name]
            estimates[name] = (pa_f[grid.at_samples], pb_f[grid.at_samples])
        timings[name] = _time.perf_counter() - start
    for name, (pa, pb) in estimates.items():
        if not (np.all(np.isfinite(pa)) and np.all(np.isfinite(pb))):  # pragma: no cover - kernels floor
            raise BadInputError(f"observer {name} produced non-finite estimates")
    description["samples_per_second"] = {k: (float(t.size / v) if v > 0 else None) for k, v in timings.items()}
    return ObserverRun(estimates, skipped, description, timings, inputs.warnings)
