"""Valve discharge coefficient, its opening curve and the spool lag, fitted on the energy observer's own model."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from pipeline.log import Log
from pipeline.physics.params import ChemofluidicRig, PneumaticRig, with_overrides
from pipeline.observe.offline import DEFAULT_VALVE_SOURCE

from .results import FILTER_SETTLE, FitGroup, IdentificationError
from .inputs import (_channel, _first_order_lag, _motion, _sensor_cutoff, _uniform_time, _valve_area, _window_mask,
                     sensor_filter)
from .uncertainty import _correlation, _least_squares, _parameters, _residual_stats


# --------------------------------------------------------------------------------------------
# Valve discharge coefficient (observer model)
# --------------------------------------------------------------------------------------------

def discharge_coefficient_curve(opening_fraction, curve: Mapping[str, Any]) -> np.ndarray:
    """Cd at opening fractions f = |A|/A_max for a curve from :attr:`IdentificationResult.curves`.

    ``{"model": "constant", "value"}``, ``{"model": "saturation", "peak", "falloff_fraction"}``
    (Cd_peak (1 - exp(-f/f_c))) or ``{"model": "piecewise", "knots", "values"}``
    (linear between knots, constant outside).
    """
    f = np.abs(np.asarray(opening_fraction, dtype=float))
    model = curve["model"]
    if model == "constant":
        return np.full_like(f, float(curve["value"]))
    if model == "saturation":
        return float(curve["peak"]) * (1.0 - np.exp(-f / float(curve["falloff_fraction"])))
    if model == "piecewise":
        return np.interp(f, np.asarray(curve["knots"], float), np.asarray(curve["values"], float))
    raise IdentificationError(f"unknown Cd curve model {model!r}")


@dataclass
class _ValveData:
    """What the observer model needs from a sensors log, on the fit window."""

    time: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    area: np.ndarray  # commanded signed geometric area
    supply: np.ndarray  # supply (pneumatic) or measured reservoir (chemofluidic) pressure
    pa: np.ndarray
    pb: np.ndarray
    dt: float
    cutoff: float
    counted: np.ndarray  # boolean mask of the samples whose residual counts
    rig: PneumaticRig | ChemofluidicRig
    max_area: float
    info: dict[str, Any]


def _valve_data(log: Log, rig, rig_name: str, velocity: str, cutoff: float | None, window, warnings,
                valve_source: str = DEFAULT_VALVE_SOURCE) -> _ValveData:
    what = "discharge-coefficient identification"
    t_all = log.time
    sel = _window_mask(t_all, window)
    sub = Log(log.data.loc[sel], log.metadata)
    t = sub.time
    dt = _uniform_time(t, what)
    x = _channel(sub, "position", what)
    area, area_source = _valve_area(sub, rig, valve_source, what)
    pa, pb = _channel(sub, "pressure_a", what), _channel(sub, "pressure_b", what)
    if isinstance(rig, PneumaticRig):
        supply = _channel(sub, "pressure_supply", what) if sub.has("pressure_supply") else \
            np.full(t.size, rig.supply_pressure)
        supply_name = "pressure_supply" if sub.has("pressure_supply") else "rig supply_pressure"
    else:
        supply = _channel(sub, "pressure_reservoir", what)
        supply_name = "pressure_reservoir"
    v, _a, v_source = _motion(sub, velocity)
    fc = _sensor_cutoff(log, rig_name, cutoff, warnings)
    counted = t >= t[0] + (FILTER_SETTLE if fc > 0 else 0.0)
    info = {"channels": ["position", area_source, "pressure_a", "pressure_b", supply_name],
            "velocity": v_source, "time_window": [float(t[0]), float(t[-1])],
            "samples_per_chamber": int(np.count_nonzero(counted)), "sensor_filter_hz": fc,
            "initial_pressures": [float(pa[0]), float(pb[0])]}
    return _ValveData(t, x, v, area, supply, pa, pb, dt, fc, counted, rig, rig.valve.max_area, info)


def _observer_model(d: _ValveData) -> Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """effective signed area [m^2] -> filtered (pa, pb) of the observer model, started at the measured pressures."""
    from pipeline.observe import energy_observer_chemofluidic, energy_observer_pneumatic

    unit_rig = with_overrides(d.rig, {"valve.discharge_coefficient": 1.0})
    start = (float(d.pa[0]), float(d.pb[0]))
    observer = energy_observer_pneumatic if isinstance(d.rig, PneumaticRig) else energy_observer_chemofluidic

    def run(effective_area: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        pa, pb = observer(d.time, d.position, d.velocity, effective_area, d.supply, unit_rig, initial_pressure=start)
        return sensor_filter(pa, d.dt, d.cutoff), sensor_filter(pb, d.dt, d.cutoff)

    return run


def _valve_residual(d: _ValveData, run, area_of: Callable[[np.ndarray], np.ndarray]):
    def fun(theta: np.ndarray) -> np.ndarray:
        pa, pb = run(area_of(theta))
        return np.concatenate([(pa - d.pa)[d.counted], (pb - d.pb)[d.counted]])
    return fun


def _fit_constant_cd(d: _ValveData, run, nominal_cd: float, warnings: list[str]):
    fun = _valve_residual(d, run, lambda th: th[0] * d.area)
    n = int(np.count_nonzero(d.counted))
    fit = _least_squares(fun, [nominal_cd], [0.02], [1.0], [n, n], x_nominal=[nominal_cd])
    params = _parameters(["valve.discharge_coefficient"], fit.x, [1.0], fit, [nominal_cd],
                         ["valve.discharge_coefficient"], "valve", warnings)
    cd = params["valve.discharge_coefficient"]
    if cd.value >= 0.999:
        warnings.append("valve: the fitted Cd is at its upper bound 1.0: the observer model cannot explain "
                        "the measured pressures with a physical Cd (check the valve area scaling)")
    group = FitGroup("valve", "energy observer model (Ch. III eq. 4 / Ch. IV eq. 22), constant Cd",
                     list(params), _residual_stats(fit, "Pa"), d.info, _correlation(fit.sandwich).tolist())
    return params, group, fit


def _fit_lag(d: _ValveData, run, cd0: float, warnings: list[str]):
    def area_of(th):
        return th[0] * _first_order_lag(d.area, d.dt, th[1] * 1e-3)

    fun = _valve_residual(d, run, area_of)
    n = int(np.count_nonzero(d.counted))
    # tau in ms for conditioning; bounds 0.01 ms .. 50 ms
    fit = _least_squares(fun, [cd0, 1.0], [0.02, 0.01], [1.0, 50.0], [n, n], x_nominal=[cd0, 0.01])
    params = _parameters(["discharge_coefficient_with_lag", "spool_time_constant"], fit.x * [1.0, 1e-3],
                         [1.0, 1e-3], fit, [None, None], [None, None], "valve_lag", warnings)
    tau = params["spool_time_constant"]
    if tau.value <= 2e-5:
        warnings.append("valve_lag: the fitted spool lag is at its lower bound: the data show no lag of the "
                        "valve behind its command")
    group = FitGroup("valve_lag", "energy observer model with a first-order lag tau on the commanded area",
                     list(params), _residual_stats(fit, "Pa"), d.info, _correlation(fit.sandwich).tolist(),
                     {"bandwidth_equivalent_hz": 1.0 / (2.0 * math.pi * tau.value)})
    return params, group


def _knot_support(fraction: np.ndarray, knots: np.ndarray) -> np.ndarray:
    """Hat-function weight of the open samples at each knot (samples 'at' the knot)."""
    open_ = fraction > 0.0
    f = np.minimum(fraction[open_], knots[-1])
    support = np.zeros(knots.size)
    for i in range(knots.size):
        left = knots[i - 1] if i > 0 else 0.0
        right = knots[i + 1] if i + 1 < knots.size else None
        w = np.zeros(f.size)
        up = (f >= left) & (f <= knots[i])
        w[up] = 1.0 if knots[i] == left else (f[up] - left) / (knots[i] - left)
        if right is not None:
            down = (f > knots[i]) & (f <= right)
            w[down] = (right - f[down]) / (right - knots[i])
        support[i] = w.sum()
    return support


def _fit_cd_curve(d: _ValveData, run, cd0: float, model: str, knots: Sequence[float], min_support: int,
                  warnings: list[str]):
    fraction = np.abs(d.area) / d.max_area
    counted_fraction = fraction[d.counted]
    n = int(np.count_nonzero(d.counted))
    info = dict(d.info)
    if model == "saturation":
        support_small = int(np.count_nonzero((counted_fraction > 0) & (counted_fraction <= 0.2)))
        info["samples_at_opening_below_0.2"] = support_small
        if support_small < min_support:
            warnings.append(f"valve_curve: only {support_small} samples open below 20% (need {min_support}): "
                            "the data do not support a fall-off of Cd at small openings; curve not fitted")
            return {}, None, None

        def area_of(th):
            return th[0] * (1.0 - np.exp(-fraction / th[1])) * d.area

        fun = _valve_residual(d, run, area_of)
        fit = _least_squares(fun, [min(cd0 * 1.1, 1.0), 0.1], [0.02, 0.002], [1.0, 2.0], [n, n],
                             x_nominal=[cd0, 0.002])
        params = _parameters(["cd_curve.peak", "cd_curve.falloff_fraction"], fit.x, [1.0, 1.0], fit,
                             [None, None], [None, None], "valve_curve", warnings)
        peak, fc = fit.x
        if peak >= 0.9999 or fc >= 1.999 or fc <= 0.0021:
            warnings.append(f"valve_curve: the saturation law ended on a bound (peak {peak:.3g}, falloff "
                            f"{fc:.3g}): the data do not determine the fall-off")
        curve = {"model": "saturation", "peak": float(peak), "falloff_fraction": float(fc),
                 "peak_std": params["cd_curve.peak"].std,
                 "falloff_fraction_std": params["cd_curve.falloff_fraction"].std,
                 "mean_over_opening": float(peak * (1.0 - fc * (1.0 - math.exp(-1.0 / fc)))),
                 "formula": "Cd(f) = peak (1 - exp(-f / falloff_fraction)), f = |A|/A_max"}
        group = FitGroup("valve_curve", "energy observer model, Cd(f) exponential saturation", list(params),
                         _residual_stats(fit, "Pa"), info, _correlation(fit.sandwich).tolist())
        return params, group, curve
    if model != "piecewise":
        raise IdentificationError(f"cd_curve must be 'saturation' or 'piecewise', got {model!r}")
    k = np.asarray(sorted(float(q) for q in knots), float)
    if k.size < 2 or k[0] <= 0.0 or k[-1] > 1.0 + 1e-12:
        raise IdentificationError(f"knots must be at least two opening fractions in (0, 1], got {list(knots)}")
    support = _knot_support(counted_fraction, k)
    keep = support >= min_support
    info["knot_support_samples"] = {f"{q:g}": float(s) for q, s in zip(k, support)}
    dropped = [f"{q:g}" for q, ok in zip(k, keep) if not ok]
    if dropped:
        warnings.append(f"valve_curve: knots at opening {', '.join(dropped)} have fewer than {min_support} "
                        "samples near them: not supported by the data, dropped (Cd held constant beyond the "
                        "supported range)")
    kk = k[keep]
    if kk.size < 2:
        warnings.append("valve_curve: fewer than two supported knots: the data do not support Cd(opening)")
        return {}, None, None

    def area_of(th):
        return np.interp(fraction, kk, th) * d.area

    fun = _valve_residual(d, run, area_of)
    fit = _least_squares(fun, np.full(kk.size, cd0), np.full(kk.size, 0.02), np.full(kk.size, 1.0), [n, n],
                         x_nominal=np.full(kk.size, cd0))
    names = [f"cd_curve.at_{q:g}" for q in kk]
    params = _parameters(names, fit.x, np.ones(kk.size), fit, [None] * kk.size, [None] * kk.size,
                         "valve_curve", warnings)
    at_bound = [f"{q:g}" for q, v in zip(kk, fit.x) if v <= 0.0201 or v >= 0.9999]
    if at_bound:
        warnings.append(f"valve_curve: Cd at opening {', '.join(at_bound)} ended on its bound (0.02 or 1): "
                        "the observer model cannot explain the data there with a physical Cd (unmodelled "
                        "valve behaviour near null, e.g. spool lag or dither, dominates)")
    curve = {"model": "piecewise", "knots": kk.tolist(), "values": fit.x.tolist(),
             "std": [params[nm].std for nm in names], "support_samples": support[keep].tolist(),
             "formula": "Cd(f) linear between knots, constant outside, f = |A|/A_max"}
    group = FitGroup("valve_curve", "energy observer model, Cd(f) piecewise linear", names,
                     _residual_stats(fit, "Pa"), info, _correlation(fit.sandwich).tolist())
    return params, group, curve
