"""Plant replay: the dissertation's models driven by a log's inputs, compared with its measured outputs.

One function per experiment family (the Ch. II validation figures and the servo runs):

- :func:`replay_single_volume` -- Ch. II fixed vessel (Fig. 2-6), cylinder held at a
  position (Figs. 2-7, 2-8) and variable stroke (Fig. 2-9): inlet valve state,
  tank pressure, exhaust command and position in, gas pressure out.  The
  nominal Ch. II model: liquid inflow of eq. (7) (valve and catalyst bed in
  series, C*), catalyst pack eqs. (19)-(23), (27), (33) at the rig's fixed
  catalyst temperature, first law eq. (47) with the exhaust orifice of
  eq. (52) carrying the product enthalpy of eq. (43), and the wall loss of
  eq. (44) with T_high held constant.  Two completions of the text, the same
  as the emulator's nominal plant and the energy observer: the liquid inflow
  is clipped at zero (a volume above the tank pressure stops the feed rather
  than pushing liquid back through the bed), and the constant eq. (44) loss is
  applied only above atmospheric pressure (linear ramp over the first
  1 kPa), so a closed, resting volume is not pulled below the atmosphere.
- :func:`water_calibration` -- Fig. 2-5: the inlet valve alone, eq. (4)
  mdot = C_d A_0 sqrt(2 rho dP) into a beaker at the atmosphere; the C_d that
  fits the log by least squares (one parameter, closed form) beside the rig's
  (Table 2-1: 0.78).
- :func:`replay_pneumatic_chambers` -- Ch. III: chamber law eq. (2)
  (adiabatic) with the orifice law eq. (3), driven by the logged valve area,
  supply pressure, position and velocity.
- :func:`replay_chemofluidic_chambers` -- Ch. IV: chamber energy balance eq. (6)
  with the valve flows of eq. (7) at the measured reservoir pressure; that is
  the open-loop model the energy observer integrates (eq. 22 is eq. 6 with
  the estimated pressure), so it is run here from the measured initial
  pressures.

:func:`replay_log` picks the replay for a log's ``kind`` and computes
:func:`prediction_metrics` against the measured channel and, when the log has
them, the truth channels.  NRMSE is the RMS of (predicted - measured)
divided by the range (max - min) of the measured signal; max error is the
largest |predicted - measured|.  The servo replays start from the measured
initial chamber pressures when the log has them, else from
``initial_pressure`` (never from a truth channel: a rig has none).

Integration of the single-volume model: per log sample (inputs held)
``substeps`` sub-steps; in each, the catalyst pack is advanced exactly
(:func:`pipeline.physics.catalyst.catalyst_pack_step`) with the inflow at the
sub-step's start pressure, then the pressure by classical RK4 with the pack's
mean enthalpy output held.  The servo chambers use the adaptive exponential
integrator of the observers (:func:`pipeline.observe._ode.advance_chamber`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numba import njit

from pipeline.errors import BadInputError
from pipeline.kinds import SERVO_KINDS, SINGLE_VOLUME_KINDS
from pipeline.log import Log
from pipeline.observe._ode import advance_chamber, orifice_constants
from pipeline.observe.energy import chemofluidic_observer_constants, energy_observer_chemofluidic, held_volumes
from pipeline.observe.offline import hold_missing as _held
from pipeline.observe.offline import DEFAULT_VALVE_SOURCE, observer_inputs
from pipeline.physics.catalyst import catalyst_pack_step
from pipeline.physics.chamber import energy_pressure_rate, heat_loss_ramp
from pipeline.physics.liquid import inlet_mass_flow
from pipeline.physics.orifice import orifice_mass_flow
from pipeline.physics.params import ChemofluidicRig, PneumaticRig

#: Sub-steps per log sample of the single-volume model.
SUBSTEPS = 10
#: Density of the calibration water when the log does not say [kg/m^3].
WATER_DENSITY = 1000.0


# ------------------------------------------------------------------------------------------- metrics

def prediction_metrics(predicted, measured) -> dict[str, float]:
    """NRMSE (RMS error / range of measured), max |error|, RMS error [unit of the data], range.

    Samples where either is non-finite are left out.  NRMSE is NaN for a
    constant measured signal.
    """
    p = np.asarray(predicted, dtype=float)
    m = np.asarray(measured, dtype=float)
    if p.shape != m.shape:
        raise BadInputError(f"predicted {p.shape} and measured {m.shape} differ in shape")
    ok = np.isfinite(p) & np.isfinite(m)
    if not ok.any():
        return {"nrmse": math.nan, "max_error": math.nan, "rms_error": math.nan, "range": math.nan,
                "mean_error": math.nan, "samples": 0}
    e = p[ok] - m[ok]
    span = float(np.max(m[ok]) - np.min(m[ok]))
    rms = float(np.sqrt(np.mean(e * e)))
    return {"nrmse": rms / span if span > 0.0 else math.nan, "max_error": float(np.max(np.abs(e))),
            "rms_error": rms, "range": span, "mean_error": float(np.mean(e)), "samples": int(e.size)}


# ------------------------------------------------------------------------------------------- Ch. II

@njit(cache=True)
def _single_volume_rate(p, volume, volume_rate, h_in, exhaust_area, h_products, q_loss, p_atm, t_e, r, gamma):
    h_out = orifice_mass_flow(exhaust_area, p, p_atm, t_e, r, gamma) * h_products
    return energy_pressure_rate(p, volume, volume_rate, h_in, h_out, q_loss * heat_loss_ramp(p, p_atm), gamma)


@njit(cache=True)
def _run_single_volume(time, inlet, exhaust, volume, volume_rate, tank, p0, n_sub, prop, h_products, q_loss,
                       p_atm, t_e, r, gamma, exhaust_full_area, delay_samples):
    n = time.size
    out = np.empty((n, 2))  # pressure, liquid inflow at the valve
    p = p0
    m_cat = 0.0
    t_cat = prop.catalyst_temperature
    for k in range(n):
        out[k, 0] = p
        out[k, 1] = 0.0
        if k == n - 1:
            break
        dt = time[k + 1] - time[k]
        h = dt / n_sub
        j = k - delay_samples
        u_in = inlet[j] if j >= 0 else 0.0
        ex_area = exhaust[k] * exhaust_full_area
        v0 = volume[k]
        vr = volume_rate[k]
        mean_flow = 0.0
        for i in range(n_sub):
            vi = v0 + vr * i * h
            mdot = u_in * max(inlet_mass_flow(prop, tank[k], p), 0.0)
            m_cat, _, h_in = catalyst_pack_step(m_cat, mdot, prop, t_cat, h)
            k1 = _single_volume_rate(p, vi, vr, h_in, ex_area, h_products, q_loss, p_atm, t_e, r, gamma)
            k2 = _single_volume_rate(p + 0.5 * h * k1, vi + 0.5 * h * vr, vr, h_in, ex_area, h_products, q_loss,
                                     p_atm, t_e, r, gamma)
            k3 = _single_volume_rate(p + 0.5 * h * k2, vi + 0.5 * h * vr, vr, h_in, ex_area, h_products, q_loss,
                                     p_atm, t_e, r, gamma)
            k4 = _single_volume_rate(p + h * k3, vi + h * vr, vr, h_in, ex_area, h_products, q_loss,
                                     p_atm, t_e, r, gamma)
            p = max(p + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4), 1.0)
            mean_flow += mdot / n_sub
        if j >= 0:
            out[j, 1] = mean_flow  # the flow that passed the valve delay_samples earlier
    return out


def replay_single_volume(time, inlet_valve, tank_pressure, rig: ChemofluidicRig, *, volume=None,
                         volume_rate=None, exhaust_valve=None, initial_pressure: float | None = None,
                         substeps: int = SUBSTEPS) -> tuple[np.ndarray, np.ndarray]:
    """Predicted gas pressure [Pa] and liquid inflow [kg/s] of a Ch. II run (module docstring).

    ``inlet_valve`` 0/1 per sample (held over the sample, delayed by the rig's
    transport delay), ``tank_pressure`` [Pa abs] per sample, ``volume`` [m^3]
    per sample (None: the rig's fixed ``volume``) and its ``volume_rate``
    [m^3/s] (None: 0), ``exhaust_valve`` 0..1 (None: closed; full opening is
    ``products.exhaust_discharge_coefficient * exhaust_max_area``),
    ``initial_pressure`` [Pa] (None: atmospheric).
    """
    if not isinstance(rig, ChemofluidicRig):
        raise BadInputError(f"the Ch. II single-volume replay needs a chemofluidic rig, got {type(rig).__name__}")
    t = np.ascontiguousarray(time, dtype=float)
    n = t.size
    if n < 2 or not np.all(np.diff(t) > 0.0):
        raise BadInputError("time must have at least 2 strictly increasing samples")

    def arr(values, name, default):
        if values is None:
            return np.full(n, float(default))
        a = np.ascontiguousarray(values, dtype=float)
        if a.shape != (n,) or not np.all(np.isfinite(a)):
            raise BadInputError(f"{name} must be finite with the shape of time ({n},)")
        return a

    inlet = arr(inlet_valve, "inlet_valve", 0.0)
    tank = arr(tank_pressure, "tank_pressure", rig.propellant.tank_pressure)
    vol = arr(volume, "volume", rig.volume)
    vol_rate = arr(volume_rate, "volume_rate", 0.0)
    exhaust = arr(exhaust_valve, "exhaust_valve", 0.0)
    if np.any(vol <= 0.0):
        raise BadInputError("volume must be > 0")
    p0 = rig.atmospheric_pressure if initial_pressure is None else float(initial_pressure)
    h_products, q_loss = chemofluidic_observer_constants(rig)
    gas = rig.products.gas
    dt = float(np.median(np.diff(t)))
    delay = int(round(rig.propellant.transport_delay / dt))
    out = _run_single_volume(t, inlet, exhaust, vol, vol_rate, tank, p0, int(substeps), rig.propellant,
                             h_products, q_loss, rig.atmospheric_pressure, gas.temperature, gas.gas_constant,
                             gas.gamma, rig.products.exhaust_discharge_coefficient * rig.exhaust_max_area, delay)
    return out[:, 0].copy(), out[:, 1].copy()


def water_calibration(time, inlet_valve, tank_pressure, mass_flow, rig: ChemofluidicRig,
                      density: float = WATER_DENSITY, outlet_pressure: float | None = None) -> dict[str, Any]:
    """Fig. 2-5: measured vs eq. (4) flow per valve opening, and the least-squares C_d.

    Each run of ``inlet_valve`` = 1 is one opening; its measured flow is the
    mean of ``mass_flow`` over the opening (the logged collected-mass / time)
    and its predictor per unit C_d is g = A_0 mean(sqrt(2 rho (P_tank -
    P_out))) over the opening.  C_d,fit = sum(m g) / sum(g^2) minimises
    sum (m - C_d g)^2.  Returns the fit, per-opening table and the
    :func:`prediction_metrics` with the fitted and with the rig's C_d.
    """
    t = np.asarray(time, dtype=float)
    u = np.asarray(inlet_valve, dtype=float) > 0.5
    p_tank = np.asarray(tank_pressure, dtype=float)
    m = np.asarray(mass_flow, dtype=float)
    p_out = rig.atmospheric_pressure if outlet_pressure is None else float(outlet_pressure)
    area = rig.propellant.inlet_area
    edges = np.diff(np.concatenate(([0], u.view(np.int8), [0])))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    rows = []
    for s, e in zip(starts, ends):
        dp = np.clip(p_tank[s:e] - p_out, 0.0, None)
        g = area * float(np.mean(np.sqrt(2.0 * density * dp)))
        meas = float(np.nanmean(m[s:e]))
        rows.append({"start": float(t[s]), "end": float(t[e - 1]), "pressure_drop": float(np.mean(dp)),
                     "measured": meas, "per_unit_cd": g})
    if not rows:
        raise BadInputError("water calibration: the inlet valve never opens in this log")
    g = np.array([r["per_unit_cd"] for r in rows])
    meas = np.array([r["measured"] for r in rows])
    ok = np.isfinite(meas) & (g > 0.0)
    if not ok.any():
        raise BadInputError("water calibration: no opening with a measured flow and a positive pressure drop")
    cd_fit = float(np.sum(meas[ok] * g[ok]) / np.sum(g[ok] ** 2))
    cd_rig = float(rig.propellant.inlet_discharge_coefficient)
    for r in rows:
        r["predicted_fit"] = cd_fit * r["per_unit_cd"]
        r["predicted_rig"] = cd_rig * r["per_unit_cd"]
    return {"cd_fit": cd_fit, "cd_rig": cd_rig, "density": float(density), "inlet_area": float(area),
            "openings": rows,
            "fitted": prediction_metrics(cd_fit * g[ok], meas[ok]),
            "rig": prediction_metrics(cd_rig * g[ok], meas[ok])}


# ------------------------------------------------------------------------------------------- servo

@njit(cache=True)
def _run_pneumatic_chambers(time, x, v, area, ps, pa0, pb0, cylinder, cd, p_atm, oc, flow_gain, gamma):
    n = time.size
    pa = np.empty(n)
    pb = np.empty(n)
    pa[0] = pa0
    pb[0] = pb0
    scalar = ps.size == 1
    for k in range(n - 1):
        dt = time[k + 1] - time[k]
        va, vb, dva, dvb = held_volumes(x[k], v[k], dt, cylinder)
        p_s = ps[0] if scalar else ps[k]
        if area[k] > 0.0:
            port_a, port_b, eff = p_s, p_atm, cd * area[k]
        else:
            port_a, port_b, eff = p_atm, p_s, -cd * area[k]
        pa[k + 1] = advance_chamber(pa[k], va, dva, eff, port_a, oc, flow_gain, gamma, 0.0, 0.0, 1.0, dt)
        pb[k + 1] = advance_chamber(pb[k], vb, dvb, eff, port_b, oc, flow_gain, gamma, 0.0, 0.0, 1.0, dt)
    return pa, pb


def replay_pneumatic_chambers(time, position, velocity, valve_area, supply_pressure, rig: PneumaticRig,
                              initial_pressure=None, chamber_gamma: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Chamber pressures (P_a, P_b) [Pa] by Ch. III eq. (2) driven by the logged inputs.

    Inputs as :func:`pipeline.observe.energy.energy_observer_pneumatic`
    (sample-and-hold, volume at the interval midpoint); ``chamber_gamma``
    None = the gas's gamma (adiabatic, eq. 2), 1.0 = isothermal.
    """
    from pipeline.observe import _inputs

    t, x, v, a, ps, pa0, pb0 = _inputs.servo_inputs(rig, "replay_pneumatic_chambers", time, position, velocity, valve_area,
                                                    supply_pressure, initial_pressure)
    n = t.size
    gas = rig.gas
    gamma = gas.gamma if chamber_gamma is None else float(chamber_gamma)
    oc = orifice_constants(gas.gas_constant, gas.temperature, gas.gamma)
    return _run_pneumatic_chambers(t, x, v, a, ps, pa0, pb0, rig.cylinder, rig.valve.discharge_coefficient,
                                   rig.atmospheric_pressure, oc, gamma * gas.gas_constant * gas.temperature, gamma)


def replay_chemofluidic_chambers(time, position, velocity, valve_area, reservoir_pressure, rig: ChemofluidicRig,
                                 initial_pressure=None) -> tuple[np.ndarray, np.ndarray]:
    """Chamber pressures (P_a, P_b) [Pa] by Ch. IV eq. (6) driven by the logged inputs (module docstring)."""
    return energy_observer_chemofluidic(time, position, velocity, valve_area, reservoir_pressure, rig,
                                        initial_pressure=initial_pressure)


# ------------------------------------------------------------------------------------------- per log

@dataclass
class ReplayResult:
    """Output of :func:`replay_log`: ``replay/*`` channels, metrics, and what was skipped and why."""

    channels: dict[str, np.ndarray] = field(default_factory=dict)
    metrics: dict[str, Any] = field(default_factory=dict)
    skipped: dict[str, str] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)


def _compare(result: ReplayResult, log: Log, replay_name: str, measured: str, truth: str | None,
             start_index: int = 0) -> None:
    pred = result.channels[replay_name][start_index:]
    entry: dict[str, Any] = {}
    if log.has(measured):
        entry["measured"] = prediction_metrics(pred, log.channel(measured)[start_index:])
        entry["measured_channel"] = measured
    if truth and log.has(truth):
        entry["truth"] = prediction_metrics(pred, log.channel(truth)[start_index:])
        entry["truth_channel"] = truth
    if entry:
        result.metrics[replay_name] = entry


def _first_finite(log: Log, name: str) -> float | None:
    if not log.has(name):
        return None
    values = log.channel(name)
    ok = np.flatnonzero(np.isfinite(values))
    return float(values[ok[0]]) if ok.size else None


def _replay_water_calibration(result: ReplayResult, log: Log, rig: PneumaticRig | ChemofluidicRig) -> ReplayResult:
    """Ch. II water calibration (Fig. 2-5): the inlet valve's flow law fitted to the measured flow."""
    t = log.time
    needed = [c for c in ("inlet_valve", "pressure_tank", "mass_flow_inlet") if not log.has(c)]
    if needed or not isinstance(rig, ChemofluidicRig):
        result.skipped["water_calibration"] = (f"missing channels {needed}" if needed
                                               else "needs a chemofluidic rig")
        return result
    density = float(log.metadata.get("density", WATER_DENSITY))
    fit = water_calibration(t, _held(log.channel("inlet_valve")), _held(log.channel("pressure_tank")),
                            log.channel("mass_flow_inlet"), rig, density=density)
    if "density" not in log.metadata:
        result.warnings.append(f"replay: water density not in the log metadata; {WATER_DENSITY} kg/m^3 assumed")
    result.metrics["water_calibration"] = fit
    return result


def _replay_single_volume(result: ReplayResult, log: Log, rig: PneumaticRig | ChemofluidicRig,
                          kind: str) -> ReplayResult:
    """Ch. II vessel / cylinder runs: the one-volume model fed by the logged inlet valve and tank pressure."""
    t = log.time
    if not isinstance(rig, ChemofluidicRig):
        result.skipped["single_volume"] = f"kind {kind} needs a chemofluidic rig, got {rig.name}"
        return result
    missing = [c for c in ("inlet_valve", "pressure_tank") if not log.has(c)]
    target = "pressure_vessel" if kind == "fixed_vessel" else "pressure_a"
    if missing:
        result.skipped["single_volume"] = f"missing channels {missing}"
        return result
    volume = volume_rate = None
    if kind != "fixed_vessel":
        if not log.has("position"):
            result.skipped["single_volume"] = "missing channel position (cylinder runs)"
            return result
        cyl = rig.cylinder
        x = np.clip(_held(log.channel("position")), 0.0, cyl.stroke)
        volume = cyl.dead_volume_a + cyl.area_a * x
        if kind == "variable_stroke":
            v = (_held(log.channel("condition/velocity")) if log.has("condition/velocity")
                 else np.gradient(x, t))
            volume_rate = cyl.area_a * v
        # held cylinder: the volume is constant (position noise is not motion)
        else:
            volume = np.full(t.size, float(np.median(volume)))
    exhaust = _held(log.channel("exhaust_valve")) if log.has("exhaust_valve") else None
    p0 = _first_finite(log, target)
    if p0 is None:
        p0 = rig.atmospheric_pressure
        result.warnings.append(f"replay: no measured {target}; started from atmospheric pressure")
    p, mdot = replay_single_volume(t, _held(log.channel("inlet_valve")), _held(log.channel("pressure_tank")),
                                   rig, volume=volume, volume_rate=volume_rate, exhaust_valve=exhaust,
                                   initial_pressure=p0)
    name = "replay/pressure_vessel" if kind == "fixed_vessel" else "replay/pressure_a"
    result.channels[name] = p
    result.channels["replay/mass_flow_inlet"] = mdot
    _compare(result, log, name, target, "truth/" + target)
    if log.has("truth/mass_flow_inlet"):
        result.metrics["replay/mass_flow_inlet"] = {
            "truth": prediction_metrics(mdot, log.channel("truth/mass_flow_inlet")),
            "truth_channel": "truth/mass_flow_inlet"}
    result.metrics["initial_pressure"] = p0
    _replay_wall_heat(result, log, rig, kind, target, volume, volume_rate, exhaust, p0)
    return result


def _replay_servo_chambers(result: ReplayResult, log: Log, rig: PneumaticRig | ChemofluidicRig, derivatives: str,
                           initial_pressure: Any, valve_source: str) -> ReplayResult:
    """Servo logs: chamber pressures of the Ch. III / Ch. IV models driven by the logged motion and valve."""
    t = log.time
    inputs = observer_inputs(log, rig, derivatives, valve_source)
    if isinstance(inputs, str):
        result.skipped["chambers"] = inputs
        return result
    result.warnings.extend(inputs.warnings)
    pa0, pb0 = _first_finite(log, "pressure_a"), _first_finite(log, "pressure_b")
    if pa0 is not None and pb0 is not None:
        p_init: Any = (pa0, pb0)
        source = "measured pressure_a/b at the first sample"
    else:
        p_init = rig.atmospheric_pressure if initial_pressure is None else initial_pressure
        source = "no measured chamber pressures: initial_pressure"
    if isinstance(rig, PneumaticRig):
        pa, pb = replay_pneumatic_chambers(t, inputs.position, inputs.velocity, inputs.valve_area,
                                           inputs.supply_pressure, rig, initial_pressure=p_init)
        model = "Ch. III eq. (2), adiabatic"
    else:
        pa, pb = replay_chemofluidic_chambers(t, inputs.position, inputs.velocity, inputs.valve_area,
                                              inputs.supply_pressure, rig, initial_pressure=p_init)
        model = "Ch. IV eq. (6)"
    result.channels["replay/pressure_a"] = pa
    result.channels["replay/pressure_b"] = pb
    for ch in ("a", "b"):
        _compare(result, log, f"replay/pressure_{ch}", f"pressure_{ch}", f"truth/pressure_{ch}")
    result.metrics["model"] = model
    result.metrics["initial_pressure"] = np.atleast_1d(np.asarray(p_init, dtype=float)).tolist()
    result.metrics["initial_pressure_source"] = source
    result.metrics["inputs"] = inputs.sources
    return result

def replay_log(log: Log, rig: PneumaticRig | ChemofluidicRig, *, kind: str | None = None,
               derivatives: str = "estimated", initial_pressure: Any = None,
               valve_source: str = DEFAULT_VALVE_SOURCE) -> ReplayResult:
    """Replay the plant model that fits the log's ``kind`` (metadata, or ``kind=``) and compare (module docstring).

    ``initial_pressure`` is used for the servo chambers only when the log has
    no measured chamber pressure (None: atmospheric).
    """
    kind = kind or str(log.metadata.get("kind", ""))
    result = ReplayResult()
    if kind == "water_calibration":
        return _replay_water_calibration(result, log, rig)
    if kind in SINGLE_VOLUME_KINDS:
        return _replay_single_volume(result, log, rig, kind)
    if kind in SERVO_KINDS:
        return _replay_servo_chambers(result, log, rig, derivatives, initial_pressure, valve_source)
    result.skipped["replay"] = f"no replay model for kind {kind!r}" if kind else "log metadata has no 'kind'"
    return result


def _replay_wall_heat(result: ReplayResult, log: Log, rig: ChemofluidicRig, kind: str, target: str, volume,
                      volume_rate, exhaust, p0: float) -> None:
    """Ours beside the dissertation's: the area-scaled wall heat model (:mod:`pipeline.replay.wall_heat`).

    Runs when an identified h exists for the rig (``pipeline/replay/wall_heat_<rig>.toml``, written by
    ``python -m pipeline identify --wall-heat``); its channel is ``replay/wall_heat/<target>``.
    """
    from pathlib import Path

    from pipeline.replay.identify_heat import read_wall_heat
    from pipeline.replay.wall_heat import replay_single_volume_wall

    path = Path(__file__).with_name(f"wall_heat_{rig.name}.toml")
    if not path.is_file():
        result.skipped["wall_heat"] = f"no identified wall heat-transfer coefficient for rig {rig.name!r} ({path.name})"
        return
    model = read_wall_heat(path)
    out = replay_single_volume_wall(log.time, _held(log.channel("inlet_valve")), _held(log.channel("pressure_tank")),
                                    rig, model, volume=volume, volume_rate=volume_rate, exhaust_valve=exhaust,
                                    initial_pressure=p0, fixed_vessel=kind == "fixed_vessel")
    name = f"replay/wall_heat/{target}"
    result.channels[name] = out["pressure"]
    _compare(result, log, name, target, "truth/" + target)
    if name in result.metrics:
        result.metrics[name].update(model="area-scaled wall heat Q = h A_w (T - T_w) (ours)",
                                    heat_transfer_coefficient=model.heat_transfer_coefficient, source=path.name)
        if model.has_bed_state:  # identify --wall-heat --bed-state (pipeline.replay.identify_bed)
            result.metrics[name].update(
                model="wall heat Q = (h A_w + G_0)(T - T_w) and catalyst-bed state (ours)",
                wall_conductance=model.wall_conductance, bed_heat_capacity=model.bed_heat_capacity,
                bed_conductance=model.bed_conductance, bed_initial_temperature=model.bed_initial_temperature)
