"""Identify our observer chamber model (wall heat h, valve-land and piston-seal leaks) with C_d(opening).

:mod:`pipeline.observe.chamber_model` gives the observers a gas temperature state, the wall heat exchange
Q = h A_w (T - T_w) and two leaks (the valve's lands, in parallel on all four valve paths; the piston
seal, between the chambers).  Their sizes are not rig values; they are fitted here from sensors runs
(measured chamber pressures), **jointly with the valve's C_d(opening)**: the valve-model fit of
:mod:`pipeline.replay.identify_valve` replays the isothermal law, and its C_d absorbs what that law lacks
(leaks, heat), so a chamber model used with that C_d would count the leaks twice.

- spool loop: as :func:`pipeline.replay.identify_valve.fit_spool_dynamics` (first log with spool command
  and position);
- parameters q = (C_peak, A_c / A_max, h, A_land, A_piston): scipy ``least_squares`` (trf, bounds) of
  the replay :func:`pipeline.observe.chamber_model.simulate_chamber_model` (the energy observer's model,
  started at each run's first measured pressures at the wall temperature) driven by the realised valve
  area and passed through the transducers' filter (as in :mod:`pipeline.replay.identify`), against the
  measured chamber pressures of every run together.  Scaled so each parameter is O(1)
  (h / 30 W/(m^2 K), A_land / 1e-8 m^2, A_piston / 1e-9 m^2).

Identifiability: the land leak acts where the valve is near null (slow runs), the piston leak through
the pressure difference of the chambers at rest, h through the temperature swing of fast motions; runs
of each kind are needed together, as for C_d(opening).

:func:`write_valve_chamber_model` writes one file: the ``[valve_model]`` table
(:func:`pipeline.observe.valve_input.read_valve_model`) with the C_d of this fit, and the
``[chamber_model]`` table (:func:`pipeline.observe.chamber_model.read_chamber_model`).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.errors import BadInputError
from pipeline.observe.chamber_model import OURS_MAX_STEP, ChamberModel, read_chamber_model, simulate_chamber_model
from pipeline.observe.substep import on_sub_grid, sub_grid
from pipeline.observe.valve_input import ValveModel, observer_valve_area, read_valve_model
from pipeline.physics.params import ChemofluidicRig, PneumaticRig
from pipeline.replay.identify_valve import ValveFit, ValveRun, logs_of_one_rig, spool_loop_of_logs, write_valve_model

__all__ = ["ChamberFit", "fit_chamber_model_runs", "identify_chamber_model", "write_valve_chamber_model",
           "identify_chamber_model_to_file", "PARAMETER_SCALE"]

#: Scale of each fitted parameter (C_peak, A_c / A_max, h [W/(m^2 K)], A_land [m^2], A_piston [m^2],
#: A_vent [m^2], T_in [K]); the last two are the Ch. IV chamber's (fixed at 0 on the pneumatic rig).
PARAMETER_SCALE = (1.0, 0.1, 30.0, 1e-8, 1e-9, 1e-9, 1000.0)
_LOWER = (0.05, 1e-4, 0.0, 0.0, 0.0, 0.0, 250.0)
_UPPER = (1.5, 2.0, 1000.0, 1e-6, 1e-7, 1e-7, 3000.0)
_START = (0.7, 0.1, 30.0, 5e-9, 5e-10, 5e-10, 600.0)
#: The pneumatic rig's fixed parameters: no vent leak, no inflow temperature (the supply's air).
PNEUMATIC_FIXED = {5: 0.0, 6: 0.0}


@dataclass
class ChamberFit:
    """Result of :func:`identify_chamber_model`: valve and chamber model, per-run residuals, the fit's std."""

    valve: ValveModel
    chamber: ChamberModel
    rig: str
    runs: dict[str, dict[str, Any]] = field(default_factory=dict)
    std: dict[str, float] = field(default_factory=dict)
    first_order_lag: float | None = None
    warnings: list[str] = field(default_factory=list)


def _models(q: np.ndarray) -> tuple[ValveModel, ChamberModel]:
    return ValveModel(0.0, float(q[0]), float(q[1])), ChamberModel(float(q[2]), float(q[3]), float(q[4]),
                                                                    vent_leak_area=float(q[5]),
                                                                    inflow_temperature=float(q[6]))


def fit_chamber_model_runs(runs: Sequence[ValveRun], rig: PneumaticRig | ChemofluidicRig,
                           start: Sequence[float] = _START,
                           fixed: dict[int, float] | None = None,
                           sensor_cutoff_hz: Sequence[float] | None = None,
                           max_step: float | None = OURS_MAX_STEP) -> tuple[np.ndarray, np.ndarray, dict[str, float]]:
    """(q, std of q, residual RMS per run [Pa]), q = (C_peak, A_c / A_max, h, A_land, A_piston, A_vent, T_in).

    ``fixed``: parameter index -> value held (None: :data:`PNEUMATIC_FIXED`; {0: C_d, 1: 0.0, 5: 0.0, 6: 0.0}: a
    known constant C_d); the Ch. IV fit (:mod:`pipeline.replay.identify_valve_chemo`) holds 1, 3, 4.
    ``sensor_cutoff_hz``: per run, the transducers' filter corner (2nd-order Butterworth,
    :func:`pipeline.replay.identify.inputs.sensor_filter`), applied to the replay before it is compared
    with the measured pressures (its 2.25 ms group delay at 100 Hz would otherwise bias h); None or 0: none.
    ``max_step``: the replay integrates on a sub-grid of the log with the inputs interpolated linearly
    (:mod:`pipeline.observe.substep`, as the observers with our chamber): a velocity held over a 1 ms sample
    integrates the position by a left Riemann sum, an O(dt) bias the fit would put into h.  The std is the white-residual one,
    s^2 (J^T J)^-1 (a lower bound: the residual is model error that repeats with the motion).
    """
    from scipy.optimize import least_squares

    fixed = dict(PNEUMATIC_FIXED if fixed is None else fixed)
    n_q = len(PARAMETER_SCALE)
    free = [i for i in range(n_q) if i not in fixed]
    scale = np.asarray(PARAMETER_SCALE)
    from pipeline.replay.identify.inputs import sensor_filter

    cutoffs = list(sensor_cutoff_hz) if sensor_cutoff_hz is not None else [0.0] * len(runs)
    prepared = []
    for r, fc in zip(runs, cutoffs):
        pa_m, pb_m = np.asarray(r.pressure_a, dtype=float), np.asarray(r.pressure_b, dtype=float)
        ok = np.isfinite(pa_m) & np.isfinite(pb_m)
        if np.count_nonzero(ok) < 100:
            raise BadInputError(f"chamber model: {r.name} needs >= 100 samples of both measured chamber pressures")
        prepared.append((r, pa_m, pb_m, ok, (float(pa_m[ok][0]), float(pb_m[ok][0])), float(fc or 0.0),
                         float(np.median(np.diff(r.time)))))

    def full(z):
        q = np.empty(n_q)
        for i, value in fixed.items():
            q[i] = value
        q[free] = np.asarray(z) * scale[free]
        return q

    def replay(q, r, p0, fc, dt):
        valve, chamber = _models(q)
        area = observer_valve_area(r.realised_area, rig, valve)
        grid = sub_grid(r.time, max_step)
        if grid is None:
            pa, pb, _, _ = simulate_chamber_model(r.time, r.position, r.velocity, area, r.supply_pressure, rig,
                                                  chamber, initial_pressure=p0)
        else:
            fine = [on_sub_grid(grid, r.time, c) for c in (r.position, r.velocity, area, r.supply_pressure)]
            pa, pb, _, _ = simulate_chamber_model(grid.time, *fine, rig, chamber, initial_pressure=p0)
            pa, pb = pa[grid.at_samples], pb[grid.at_samples]
        return sensor_filter(pa, dt, fc), sensor_filter(pb, dt, fc)

    def residual(z):
        q = full(z)
        parts = []
        for r, pa_m, pb_m, ok, p0, fc, dt in prepared:
            pa, pb = replay(q, r, p0, fc, dt)
            parts += [(pa - pa_m)[ok] / 1e5, (pb - pb_m)[ok] / 1e5]
        return np.concatenate(parts)

    lo = np.asarray(_LOWER)[free] / scale[free]
    hi = np.asarray(_UPPER)[free] / scale[free]
    z0 = np.clip(np.asarray(start, dtype=float)[free] / scale[free], lo, hi)
    fit = least_squares(residual, z0, bounds=(lo, hi), x_scale=1.0, diff_step=1e-3, xtol=1e-8, ftol=1e-10)
    q = full(fit.x)
    std = np.zeros(n_q)
    jac = fit.jac
    dof = max(fit.fun.size - len(free), 1)
    try:
        cov = np.linalg.inv(jac.T @ jac) * float(fit.fun @ fit.fun) / dof
        std[free] = np.sqrt(np.clip(np.diag(cov), 0.0, None)) * scale[free]
    except np.linalg.LinAlgError:
        std[free] = np.nan
    rms = {}
    for r, pa_m, pb_m, ok, p0, fc, dt in prepared:
        pa, pb = replay(q, r, p0, fc, dt)
        rms[r.name] = float(np.sqrt(np.mean(np.concatenate([(pa - pa_m)[ok], (pb - pb_m)[ok]]) ** 2)))
    return q, std, rms


def identify_chamber_model(logs: Sequence[Any], rig: PneumaticRig, names: Sequence[str] | None = None) -> ChamberFit:
    """Spool loop (first log with spool command and position), then C_d(opening), h and the leaks jointly."""
    from pipeline.replay.identify_valve import _run_inputs

    names = list(names or [str(log.metadata.get("experiment", f"log{i}")) for i, log in enumerate(logs)])
    bandwidth, damping, lag, warnings, _ = spool_loop_of_logs(logs, rig)
    base = ValveModel(0.0, 1.0, 0.0, spool_bandwidth_hz=bandwidth, spool_damping=damping)
    from pipeline.replay.identify.inputs import _sensor_cutoff

    runs = [_run_inputs(log, rig, name, base) for log, name in zip(logs, names)]
    cutoffs = [_sensor_cutoff(log, rig.name, None, warnings) for log in logs]
    q, std, rms = fit_chamber_model_runs(runs, rig, sensor_cutoff_hz=cutoffs)
    keys = ("cd_peak", "falloff_fraction", "heat_transfer_coefficient", "land_leak_area", "piston_leak_area")
    fit = ChamberFit(ValveModel(0.0, float(q[0]), float(q[1]), spool_bandwidth_hz=bandwidth, spool_damping=damping),
                     ChamberModel(float(q[2]), float(q[3]), float(q[4])), rig.name,
                     {name: {"replay_rms_pa": value} for name, value in rms.items()},
                     dict(zip(keys, map(float, std))), lag, warnings)
    for i, key in enumerate(keys):
        if q[i] <= _LOWER[i] * (1 + 1e-6) + 1e-30 or q[i] >= _UPPER[i] * (1 - 1e-6):
            fit.warnings.append(f"{key} = {q[i]:.4g} ended on its bound: not identified by these runs")
    return fit


def write_valve_chamber_model(fit: ChamberFit, path: str | os.PathLike, sources: str = "") -> Path:
    """One TOML with ``[valve_model]`` (this fit's C_d and spool loop) and ``[chamber_model]`` (atomic, read back)."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    valve_part = out.with_name(out.name + ".valve.tmp")
    write_valve_model(ValveFit(fit.valve, fit.rig, fit.runs, fit.first_order_lag, []), valve_part, sources)
    text = valve_part.read_text(encoding="utf-8")
    valve_part.unlink()
    if fit.valve.falloff_fraction == 0.0 and fit.chamber.inflow_temperature > 0.0:  # Ch. IV: a constant C_d
        for key in ("falloff_fraction", "cd_drop", "tube_fraction"):
            text = text.replace(f'{key} = {{ value = {getattr(fit.valve, key)!r}, unit = "", source = "identified by '
                                'least squares on the runs below" }',
                                f'{key} = {{ value = {getattr(fit.valve, key)!r}, unit = "", source = "held: a constant '
                                'C_d (the eq. 22 fit of these runs finds no fall-off)" }')
    text = text.replace("`python -m pipeline identify --valve-model`; used by `run --valve-source identified`.",
                        "`python -m pipeline identify --valve-model --chamber-model`, fitted jointly with the\n"
                        "# [chamber_model] below; used by `run --valve-source identified --observer-chamber ours`.")
    src = '"identified by least squares jointly with the valve model on the runs above"'
    c = fit.chamber
    lines = ["", "# Our observer chamber model (pipeline.observe.chamber_model): wall heat Q = h A_w (T - T_w),",
             "# valve-land leak (all four valve paths), piston-seal leak (between the chambers).",
             "[chamber_model]",
             f"heat_transfer_coefficient = {{ value = {c.heat_transfer_coefficient!r}, unit = \"W/(m^2 K)\", "
             f"source = {src} }}",
             f"land_leak_area = {{ value = {c.land_leak_area!r}, unit = \"m^2\", source = {src} }}",
             f"piston_leak_area = {{ value = {c.piston_leak_area!r}, unit = \"m^2\", source = {src} }}"]
    if c.vent_leak_area > 0.0 or c.inflow_temperature > 0.0:  # the Ch. IV chamber (identify_valve_chemo)
        lines[2] = "# valve-land and piston-seal leaks (none on Ch. IV), each chamber's leak to the atmosphere (vent)."
        held = '"held at 0: the Ch. IV rig has no valve-land or piston-seal leak (pipeline.emulate.chemofluidic)"'
        lines[-2:] = [f"land_leak_area = {{ value = {c.land_leak_area!r}, unit = \"m^2\", source = {held} }}",
                      f"piston_leak_area = {{ value = {c.piston_leak_area!r}, unit = \"m^2\", source = {held} }}"]
        t_in = (f"inflow_temperature = {{ value = {c.inflow_temperature!r}, unit = \"K\", source = {src} }}"
                if c.inflow_temperature > 0.0 else
                "inflow_temperature = { value = 0.0, unit = \"K\", source = \"0: the rig's valve gas temperature\" }")
        lines += [f"vent_leak_area = {{ value = {c.vent_leak_area!r}, unit = \"m^2\", source = {src} }}", t_in]
    lines += [f"# std (white residual, a lower bound) {k}: {v:.4g}" for k, v in fit.std.items()]
    lines += [f"# warning: {w}" for w in fit.warnings]
    tmp = out.with_name(out.name + ".tmp")
    tmp.write_text(text + "\n".join(lines) + "\n", encoding="utf-8")
    os.replace(tmp, out)
    read_valve_model(out)
    read_chamber_model(out)
    return out


def identify_chamber_model_to_file(paths: Sequence[str | os.PathLike], output: str | os.PathLike,
                                   rig_name: str | None = None) -> int:
    """``identify --valve-model --chamber-model``: read the logs, fit, print, write ``output``."""
    logs, rig_id, rig = logs_of_one_rig(paths, rig_name)
    names = [Path(p).stem for p in paths]
    if isinstance(rig, PneumaticRig):
        fit = identify_chamber_model(logs, rig, names)
    elif isinstance(rig, ChemofluidicRig):  # Ch. IV: h and the vent leak with a constant C_d
        from pipeline.replay.identify_valve_chemo import identify_chamber_model_chemofluidic

        fit = identify_chamber_model_chemofluidic(logs, rig, names)
    else:
        raise BadInputError(f"--chamber-model needs a servo rig (Ch. III pneumatic or Ch. IV chemofluidic), got {rig_id!r}")
    v, c = fit.valve, fit.chamber
    print(f"spool loop {v.spool_bandwidth_hz:.4g} Hz, damping {v.spool_damping:.3g}")
    law = (f"{v.cd_peak:.4g} (1 - exp(-|A| / ({v.falloff_fraction:.4g} A_max)))" if v.falloff_fraction > 0.0
           else f"{v.cd_peak:.4g} (constant)")
    print(f"C_d(A) = {law}  rig {rig.name}")
    print(f"h = {c.heat_transfer_coefficient:.4g} W/(m^2 K), land leak {c.land_leak_area:.4g} m^2, "
          f"piston-seal leak {c.piston_leak_area:.4g} m^2"
          + (f", vent leak {c.vent_leak_area:.4g} m^2" if isinstance(rig, ChemofluidicRig) else ""))
    for name, row in fit.runs.items():
        print(f"  {name:36s} chamber-model replay residual {row['replay_rms_pa'] / 1e3:.2f} kPa RMS")
    for w in fit.warnings:
        print(f"warning: {w}")
    path = write_valve_chamber_model(fit, output, ", ".join(names))
    print(f"wrote {path}; use it with `python -m pipeline run LOG --valve-source identified --observer-chamber ours "
          f"--valve-model {path}`")
    return 0
