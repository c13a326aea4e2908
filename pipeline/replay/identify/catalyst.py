"""Catalyst pack (A_cat, k_cat, T_cat): the catalyst-fed vessel / held chamber / reservoir pressure model."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from pipeline.log import Log
from pipeline.physics.catalyst import catalyst_pack_step
from pipeline.physics.chamber import HEAT_LOSS_RAMP, energy_pressure_rate, heat_loss_ramp  # noqa: F401
from pipeline.physics.liquid import inlet_flow_coefficient
from pipeline.physics.orifice import orifice_mass_flow
from pipeline.physics.params import ChemofluidicRig
from pipeline.physics.thermochem import heat_of_decomposition, product_enthalpy, product_mass_fractions

from .results import CORRELATION_LIMIT, FILTER_SETTLE, FitGroup, IdentificationError, SHORT_PULSE
from .inputs import _channel, _motion, _sensor_cutoff, _uniform_time, sensor_filter
from .uncertainty import _column_correlation, _correlation, _least_squares, _parameters, _residual_stats


# --------------------------------------------------------------------------------------------
# Catalyst pack: vessel / held chamber / reservoir pressure model
# --------------------------------------------------------------------------------------------



@njit(cache=True)
def _volume_rate(p, volume, volume_rate, h_cat, port_area, port_pressure, gamma, gas_constant, t_valve, phi,
                 q_loss, p_atm):
    h_out = 0.0
    if port_area > 0.0:
        h_out = orifice_mass_flow(port_area, p, port_pressure, t_valve, gas_constant, gamma) * phi
    return energy_pressure_rate(p, volume, volume_rate, h_cat, h_out, q_loss * heat_loss_ramp(p, p_atm), gamma)


@njit(cache=True)
def _catalyst_volume_kernel(inlet, tank, volume, volume_rate, port_area, port_pressure, dt, n_sub, p0, prop,
                            c_star, gamma, gas_constant, t_valve, phi, q_loss, p_atm):
    """Pressure [Pa] at every sample of a gas volume fed by the catalyst pack (inputs held per sample).

    Per substep: the liquid flow u C* sqrt(P_tank - P) (Ch. II eq. 7, clipped at
    0, P extrapolated to the substep's middle), the pack advanced exactly
    (:func:`pipeline.physics.catalyst.catalyst_pack_step`, eqs. 19-23, 33),
    then RK4 on the first law (eq. 47 / Ch. IV eq. 6) with the pack's mean
    enthalpy output held; outflow through ``port_area`` (Cd A) to
    ``port_pressure`` with enthalpy phi per kg (eq. 43 / Ch. IV eq. 17); wall
    loss eq. (44) above atmospheric.  The pack starts empty.
    """
    n = inlet.size
    out = np.empty(n)
    h = dt / n_sub
    p = p0
    m_cat = 0.0
    rate = 0.0
    temperature = prop.catalyst_temperature
    for k in range(n):
        out[k] = p
        if k == n - 1:
            break
        for j in range(n_sub):
            v0 = volume[k] + volume_rate[k] * j * h
            vr = volume_rate[k]
            mdot = 0.0
            if inlet[k] > 0.0:
                gap = tank[k] - (p + 0.5 * h * rate)
                if gap > 0.0:
                    mdot = inlet[k] * c_star * math.sqrt(gap)
            m_cat, _q_d, h_cat = catalyst_pack_step(m_cat, mdot, prop, temperature, h)
            a1 = _volume_rate(p, v0, vr, h_cat, port_area[k], port_pressure[k], gamma, gas_constant, t_valve, phi,
                              q_loss, p_atm)
            a2 = _volume_rate(p + 0.5 * h * a1, v0 + 0.5 * h * vr, vr, h_cat, port_area[k], port_pressure[k], gamma,
                              gas_constant, t_valve, phi, q_loss, p_atm)
            a3 = _volume_rate(p + 0.5 * h * a2, v0 + 0.5 * h * vr, vr, h_cat, port_area[k], port_pressure[k], gamma,
                              gas_constant, t_valve, phi, q_loss, p_atm)
            a4 = _volume_rate(p + h * a3, v0 + h * vr, vr, h_cat, port_area[k], port_pressure[k], gamma,
                              gas_constant, t_valve, phi, q_loss, p_atm)
            p += h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
            rate = a4
            if p < 1.0:
                p = 1.0
    return out


def _product_enthalpy(rig: ChemofluidicRig) -> float:
    """phi [J/kg] of the valve flows, Ch. II eq. (43) / Ch. IV eq. (17)."""
    pr = rig.products
    x_h2o, x_o2 = product_mass_fractions(rig.propellant.mass_fraction_h2o2)
    h_f, h_fg = pr.saturated_liquid_enthalpy, pr.vaporisation_enthalpy
    if not (math.isfinite(h_f) and math.isfinite(h_fg)):
        from pipeline.physics.thermochem import saturated_water_enthalpies

        h_f, h_fg = saturated_water_enthalpies(pr.exhaust_temperature)
    return float(product_enthalpy(x_o2, pr.oxygen_specific_heat, pr.exhaust_temperature, x_h2o, h_f, h_fg,
                                  pr.dryness_fraction))


@dataclass
class _VolumeData:
    """Inputs of the catalyst-fed volume model over a whole log (SI, per sample)."""

    kind: str  # "vessel", "cylinder" or "reservoir"
    time: np.ndarray
    dt: float
    measured: np.ndarray
    inlet: np.ndarray  # delayed valve state 0/1
    inlet_raw: np.ndarray
    tank: np.ndarray
    volume: np.ndarray
    volume_rate: np.ndarray
    port_area_geometric: np.ndarray  # exhaust opening x max area, or |A_v| of the 4-way valve [m^2]
    port_pressure: np.ndarray
    port_cd_key: str  # rig field whose Cd multiplies the port area
    cutoff: float
    info: dict[str, Any]


def _volume_data(log: Log, rig: ChemofluidicRig, rig_name: str, cutoff: float | None, warnings) -> _VolumeData:
    what = "catalyst identification"
    t = log.time
    dt = _uniform_time(t, what)
    inlet_raw = _channel(log, "inlet_valve", what)
    tank = log.channel("pressure_tank") if log.has("pressure_tank") else np.full(t.size, rig.propellant.tank_pressure)
    tank_name = "pressure_tank" if log.has("pressure_tank") else "rig tank_pressure"
    if not np.all(np.isfinite(tank)):
        raise IdentificationError(f"{what}: pressure_tank has non-finite samples")
    cyl = rig.cylinder
    n = t.size
    port_area = np.zeros(n)
    port_pressure = np.full(n, rig.atmospheric_pressure)
    channels = ["inlet_valve", tank_name]
    if log.has("pressure_reservoir") and log.has("valve_area"):
        kind = "reservoir"
        measured = _channel(log, "pressure_reservoir", what)
        volume = np.full(n, rig.volume)
        volume_rate = np.zeros(n)
        area = _channel(log, "valve_area", what)
        if log.has("pressure_a") and log.has("pressure_b"):
            pa, pb = _channel(log, "pressure_a", what), _channel(log, "pressure_b", what)
            chamber_source = "pressure_a, pressure_b (measured)"
        elif log.has("estimate/pressure_a") and log.has("estimate/pressure_b"):
            pa, pb = log.channel("estimate/pressure_a"), log.channel("estimate/pressure_b")
            chamber_source = "estimate/pressure_a, estimate/pressure_b (on-board observer)"
            warnings.append("catalyst: the reservoir outflow uses the on-board observer's chamber pressures "
                            "(no pressure sensors in this log)")
        else:
            raise IdentificationError(f"{what}: the reservoir outflow needs chamber pressures (measured or estimate/)")
        port_area = np.abs(area)
        port_pressure = np.where(area > 0.0, pa, pb)
        channels += ["pressure_reservoir", "valve_area", chamber_source]
        port_cd_key = "valve.discharge_coefficient"
    elif log.has("pressure_vessel"):
        kind = "vessel"
        measured = _channel(log, "pressure_vessel", what)
        volume = np.full(n, rig.volume)
        volume_rate = np.zeros(n)
        channels.append("pressure_vessel")
        port_cd_key = "products.exhaust_discharge_coefficient"
        if log.has("exhaust_valve"):
            port_area = np.clip(log.channel("exhaust_valve"), 0.0, 1.0) * rig.exhaust_max_area
    elif log.has("pressure_a") and not log.has("valve_area"):
        kind = "cylinder"
        measured = _channel(log, "pressure_a", what)
        x = _channel(log, "position", what)
        volume = cyl.dead_volume_a + cyl.area_a * x
        moving = float(np.ptp(x)) > 1e-3
        if moving:
            v, _a, _src = _motion(log, "auto")
            volume_rate = cyl.area_a * v
        else:
            # held piston: its potentiometer noise is not a volume change
            volume = np.full(n, cyl.dead_volume_a + cyl.area_a * float(np.median(x)))
            volume_rate = np.zeros(n)
        channels += ["pressure_a", "position"]
        port_cd_key = "products.exhaust_discharge_coefficient"
        if log.has("exhaust_valve"):
            port_area = np.clip(log.channel("exhaust_valve"), 0.0, 1.0) * rig.exhaust_max_area
            channels.append("exhaust_valve")
    else:
        raise IdentificationError(f"{what} needs a vessel (pressure_vessel), held-chamber (pressure_a, position) "
                                  "or reservoir (pressure_reservoir, valve_area) log with inlet_valve")
    delay = int(round(rig.propellant.transport_delay / dt))
    inlet = np.concatenate([np.zeros(delay), inlet_raw])[:n] if delay > 0 else inlet_raw.copy()
    fc = _sensor_cutoff(log, rig_name, cutoff, warnings)
    info = {"channels": channels, "model_volume": kind, "transport_delay_samples": delay, "sensor_filter_hz": fc}
    return _VolumeData(kind, t, dt, measured, inlet, inlet_raw, tank, volume, volume_rate, port_area,
                       port_pressure, port_cd_key, fc, info)


def _activity_windows(d: _VolumeData, pre: float, tail: float, quiet: float) -> list[slice]:
    """Sample windows around each (delayed) inlet opening: from ``pre`` before it to ``tail`` after it closes.

    A window ends early where the next opening's window begins; openings
    closer than ``quiet`` to the previous closing join its window (the pack
    would not be empty at the start).
    """
    u = d.inlet > 0.5
    n = u.size
    edges = np.flatnonzero(np.diff(u.astype(int)))
    opens = [int(e) + 1 for e in edges if not u[e]]
    closes = [int(e) + 1 for e in edges if u[e]]
    if u[0]:
        opens = [0] + opens
    pulses: list[list[int]] = []
    for o in opens:
        c = next((c for c in closes if c > o), n)
        if pulses and (o - pulses[-1][1]) * d.dt < quiet:
            pulses[-1][1] = c
        else:
            pulses.append([o, c])
    n_pre, n_tail = int(round(pre / d.dt)), int(round(tail / d.dt))
    windows: list[slice] = []
    for i, (o, c) in enumerate(pulses):
        start = max(0, o - n_pre)
        stop = min(n, c + n_tail)
        if i + 1 < len(pulses):
            stop = min(stop, max(start + 2, pulses[i + 1][0] - n_pre))
        if windows and start < windows[-1].stop:
            start = windows[-1].stop
        if stop - start >= 5:
            windows.append(slice(start, stop))
    return windows


def simulate_catalyst_volume(d: _VolumeData, rig: ChemofluidicRig, window: slice | None = None,
                             p0: float | None = None, n_sub: int = 10) -> np.ndarray:
    """Model pressure [Pa] of the catalyst-fed volume over ``window`` (whole log by default).

    Unfiltered; starts at ``p0`` (default the measured pressure at the window's
    first sample) with an empty pack.  See :func:`_catalyst_volume_kernel`.
    """
    s = window or slice(0, d.time.size)
    gas = rig.products.gas
    cd = rig.valve.discharge_coefficient if d.port_cd_key == "valve.discharge_coefficient" else \
        rig.products.exhaust_discharge_coefficient
    prop = rig.propellant
    q = float(rig.products.chamber_heat_loss * rig.products.wall_temperature_difference)
    start = float(d.measured[s][0]) if p0 is None else float(p0)
    return _catalyst_volume_kernel(np.ascontiguousarray(d.inlet[s]), np.ascontiguousarray(d.tank[s]),
                                   np.ascontiguousarray(d.volume[s]), np.ascontiguousarray(d.volume_rate[s]),
                                   np.ascontiguousarray(cd * d.port_area_geometric[s]),
                                   np.ascontiguousarray(d.port_pressure[s]), d.dt, n_sub, start, prop,
                                   float(inlet_flow_coefficient(prop)), gas.gamma, gas.gas_constant,
                                   gas.temperature, _product_enthalpy(rig), q, rig.atmospheric_pressure)


_CATALYST_FIELDS = {"catalyst_area": "propellant.catalyst_area",
                    "catalyst_heat_loss": "propellant.catalyst_heat_loss",
                    "catalyst_temperature": "propellant.catalyst_temperature"}
#: Bounds of the fitted variables: A_cat as a factor of the rig value, k_cat itself, T_cat [K].
_CATALYST_BOUNDS = {"catalyst_area": (0.05, 20.0), "catalyst_heat_loss": (0.0, 0.95),
                    "catalyst_temperature": (250.0, 1000.0)}


def _catalyst_rig(rig: ChemofluidicRig, items: Sequence[str], values: np.ndarray) -> ChemofluidicRig:
    prop = rig.propellant._replace(**{_CATALYST_FIELDS[k].split(".")[1]: float(v) for k, v in zip(items, values)})
    return rig._replace(propellant=prop)


def _fit_catalyst(log: Log, rig: ChemofluidicRig, rig_name: str, items: list[str], cutoff: float | None,
                  pre: float, tail: float, warnings: list[str]):
    d = _volume_data(log, rig, rig_name, cutoff, warnings)
    windows = _activity_windows(d, pre, tail, quiet=pre + 0.01)
    if not windows:
        raise IdentificationError("catalyst identification: the inlet valve never opens in this log")
    width = _median_pulse_width(d.inlet, d.dt)
    if width < SHORT_PULSE and "catalyst_temperature" not in items:
        warnings.append(f"catalyst: the inlet pulses are short (median {1e3 * width:.0f} ms): their pressure rise "
                        "is shaped by the pack's lag (eq. 23) as much as by A_cat; add 'catalyst_temperature' "
                        "to what= or A_cat absorbs the lag error")
    counted = [np.arange(w.stop - w.start) * d.dt >= (FILTER_SETTLE if d.cutoff > 0 else 0.0) for w in windows]
    profile = d.kind == "reservoir"
    prop = rig.propellant
    nominal = {"catalyst_area": prop.catalyst_area, "catalyst_heat_loss": prop.catalyst_heat_loss,
               "catalyst_temperature": prop.catalyst_temperature}
    scale = {"catalyst_area": prop.catalyst_area, "catalyst_heat_loss": 1.0, "catalyst_temperature": 1.0}

    def make_fun(names: list[str]):
        sc = np.array([scale[k] for k in names])

        def fun(theta: np.ndarray) -> np.ndarray:
            r = _catalyst_rig(rig, names, theta * sc)
            parts = []
            for w, c in zip(windows, counted):
                model = sensor_filter(simulate_catalyst_volume(d, r, w), d.dt, d.cutoff)
                res = (model - d.measured[w])[c]
                if profile and res.size:
                    res = res - res.mean()  # the window's start pressure is profiled out
                parts.append(res)
            return np.concatenate(parts)
        return fun, sc

    # A_cat and k_cat only enter as the product (1 - k_cat) C*(A_cat): check before fitting both
    if "catalyst_area" in items and "catalyst_heat_loss" in items:
        probe_names = ["catalyst_area", "catalyst_heat_loss"]
        fun, sc = make_fun(probe_names)
        x_nom = np.array([nominal[k] / scale[k] for k in probe_names])
        steps = np.array([1e-3 * max(abs(x_nom[0]), 1e-3), 1e-3])
        base = fun(x_nom)
        cols = [(fun(x_nom + np.eye(2)[i] * steps[i]) - base) / steps[i] for i in range(2)]
        corr = float(_column_correlation(np.column_stack(cols))[0, 1])
        if abs(corr) > CORRELATION_LIMIT:
            warnings.append(f"catalyst: catalyst_area and k_cat are not separately identifiable from these data "
                            f"(Jacobian columns correlated {corr:+.4f}; only (1 - k_cat) C*(A_cat) is seen): "
                            f"k_cat held at the rig value {prop.catalyst_heat_loss:g}, catalyst_area fitted")
            items = [k for k in items if k != "catalyst_heat_loss"]
    names = [k for k in ("catalyst_area", "catalyst_heat_loss", "catalyst_temperature") if k in items]
    fun, sc = make_fun(names)
    x0 = np.array([nominal[k] / scale[k] for k in names])
    lower = [_CATALYST_BOUNDS[k][0] for k in names]
    upper = [_CATALYST_BOUNDS[k][1] for k in names]
    seg = [int(np.count_nonzero(c)) for c in counted]
    fit = _least_squares(fun, x0, lower, upper, seg, x_nominal=x0)
    values = fit.x * sc
    rig_keys = [_CATALYST_FIELDS[k] for k in names]
    params = _parameters(rig_keys, values, sc, fit, [nominal[k] for k in names], rig_keys, "catalyst", warnings)
    fitted = _catalyst_rig(rig, names, values)
    info = dict(d.info)
    info.update({"windows": [[float(d.time[w.start]), float(d.time[w.stop - 1])] for w in windows],
                 "window_count": len(windows), "samples": int(sum(seg)),
                 "start_pressure": "profiled out per window" if profile else "measured at each window start",
                 "held": {f: float(getattr(prop, f.split(".")[1])) for k, f in _CATALYST_FIELDS.items()
                          if k not in names}})
    c_star = float(inlet_flow_coefficient(fitted.propellant))
    dh = float(heat_of_decomposition(prop.mass_fraction_h2o2))
    sensible = prop.specific_heat * (prop.inlet_temperature - 273.15)
    gain = c_star * (sensible + (1.0 - fitted.propellant.catalyst_heat_loss) * dh)
    gain0 = float(inlet_flow_coefficient(prop)) * (sensible + (1.0 - prop.catalyst_heat_loss) * dh)
    group = FitGroup("catalyst", f"catalyst-fed {d.kind} (Ch. II eqs. 7, 19-23, 33, 44, 47; Ch. IV eqs. 3, 4, 6, 9)",
                     rig_keys, _residual_stats(fit, "Pa"), info, _correlation(fit.sandwich).tolist(),
                     {"enthalpy_gain": gain, "enthalpy_gain_nominal": gain0,
                      "enthalpy_gain_note": "C*(A_cat) (C_p (T_in - T_ref) + (1 - k_cat) dH_r) [W/sqrt(Pa)]: the "
                                            "combination the pressure data determine"})
    return params, group



def _median_pulse_width(inlet: np.ndarray, dt: float) -> float:
    """Median duration [s] of the inlet valve's openings (inf if it never closes after opening)."""
    u = np.concatenate([[0], (np.asarray(inlet) > 0.5).astype(int), [0]])
    edges = np.diff(u)
    opens, closes = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    if opens.size == 0:
        return math.inf
    return float(np.median(closes - opens) * dt)
