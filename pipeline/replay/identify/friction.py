"""Friction (and mass) from the load equation, Ch. III eq. 1 / Ch. IV eq. 8, by linear least squares."""

from __future__ import annotations

import math

import numpy as np

from pipeline.log import Log
from pipeline.physics.load import pneumatic_force

from .results import FILTER_SETTLE, FitGroup, IdentificationError
from .inputs import _channel, _motion, _sensor_cutoff, _uniform_time, _window_mask, sensor_filter
from .uncertainty import _Fit, _blocks, _correlation, _covariances, _parameters, _residual_stats


# --------------------------------------------------------------------------------------------
# Friction (load equation, linear least squares)
# --------------------------------------------------------------------------------------------

def _fit_friction(log: Log, rig, rig_name: str, velocity: str, cutoff: float | None, window, fit_mass: bool,
                  min_speed: float, warnings: list[str]):
    what = "friction identification"
    sel = _window_mask(log.time, window)
    sub = Log(log.data.loc[sel], log.metadata)
    t = sub.time
    dt = _uniform_time(t, what)
    x = _channel(sub, "position", what)
    pa, pb = _channel(sub, "pressure_a", what), _channel(sub, "pressure_b", what)
    v, a, v_source = _motion(sub, velocity)
    fc = _sensor_cutoff(log, rig_name, cutoff, warnings)
    cyl = rig.cylinder
    force = pneumatic_force(pa, pb, rig.atmospheric_pressure, cyl)  # already filtered by the transducers
    s_a, s_v, s_sgn = (sensor_filter(q, dt, fc) for q in (a, v, np.sign(v)))
    # samples whose filtered regressors only saw motion faster than min_speed (filter memory ~ 4/(2 pi fc))
    fast = np.abs(v) > min_speed
    memory = int(math.ceil(4.0 / (2.0 * math.pi * fc) / dt)) if fc > 0 else 0
    if memory > 0:
        slow = np.convolve((~fast).astype(float), np.ones(memory + 1), mode="full")[:fast.size] > 0
        fast = ~slow
    margin = 0.005  # end stops: the load equation does not hold against a stop
    fast &= (x > margin) & (x < cyl.stroke - margin)
    fast &= t >= t[0] + FILTER_SETTLE
    idx = np.flatnonzero(fast)
    if idx.size < 50:
        raise IdentificationError(f"{what}: only {idx.size} samples move faster than {min_speed} m/s "
                                  "away from the end stops (need 50)")
    n_pos, n_neg = int(np.count_nonzero(v[idx] > 0)), int(np.count_nonzero(v[idx] < 0))
    if min(n_pos, n_neg) < 20:
        warnings.append(f"friction: motion mostly in one direction ({n_pos} samples +, {n_neg} -): "
                        "Coulomb friction and a force offset cannot be told apart")
    if "disturbance_windows" in log.metadata or "disturbance_amplitude" in log.metadata:
        warnings.append("friction: the log's metadata announce an external force (disturbance): it enters the "
                        "load equation as an unmodelled force and biases B and F_c")
    mass = rig.load.mass
    if fit_mass:
        columns = [s_a[idx], s_v[idx], s_sgn[idx]]
        y = force[idx]
        names = ["load.mass", "load.viscous_friction", "load.coulomb_friction"]
        nominal = [mass, rig.load.viscous_friction, rig.load.coulomb_friction]
    else:
        columns = [s_v[idx], s_sgn[idx]]
        y = force[idx] - mass * s_a[idx]
        names = ["load.viscous_friction", "load.coulomb_friction"]
        nominal = [rig.load.viscous_friction, rig.load.coulomb_friction]
    jac = np.column_stack(columns)
    theta, *_ = np.linalg.lstsq(jac, y, rcond=None)
    r = jac @ theta - y
    r0 = jac @ np.asarray(nominal) - y
    # contiguous runs of kept samples are the segments of the block covariance
    breaks = np.flatnonzero(np.diff(idx) > 1)
    seg_lengths = np.diff(np.concatenate([[0], breaks + 1, [idx.size]])).tolist()
    blocks, block = _blocks(seg_lengths, r, min_blocks=10 * len(names))
    white, sandwich = _covariances(jac, r, blocks)
    fit = _Fit(theta, r, jac, white, sandwich, block, len(blocks), r0, True, "linear least squares", 1)
    params = _parameters(names, theta, np.ones(len(names)), fit, nominal, names, "friction", warnings)
    for nm in names:
        if params[nm].value < 0.0:
            warnings.append(f"friction: {nm} came out negative ({params[nm].value:.3g}); not physical, "
                            "it is clipped to 0 in a parameter file")
    info = {"channels": ["position", "pressure_a", "pressure_b"], "velocity": v_source,
            "time_window": [float(t[0]), float(t[-1])], "samples": int(idx.size), "min_speed": min_speed,
            "samples_positive": n_pos, "samples_negative": n_neg, "sensor_filter_hz": fc,
            "mass": "fitted" if fit_mass else f"rig value {mass:g} kg"}
    group = FitGroup("friction", "load equation M a + B v + F_c sgn(v) = P_a A_a - P_b A_b - P_atm A_r "
                     "(Ch. III eq. 1), regressors through the transducer filter", names,
                     _residual_stats(fit, "N"), info, _correlation(fit.sandwich).tolist())
    return params, group
