"""Unscented Kalman filter baseline over (x, v, P_a, P_b) with position (and velocity) measured.

Not in the dissertation: a standard model-based estimator to compare the
Lyapunov observers against.  The process model is the nominal plant of
Ch. III: chamber law eq. (2) (``chamber_gamma``, default the rig gas's gamma,
i.e. adiabatic), orifice law eq. (3), load eq. (1) with viscous and Coulomb
friction and end stops (:mod:`pipeline.physics`), integrated over one sample
with the valve area and supply pressure held (classical RK4, ``substeps`` per
sample).  filterpy's :class:`~filterpy.kalman.UnscentedKalmanFilter` with
:class:`~filterpy.kalman.MerweScaledSigmaPoints` does the rest.

The filter works on a scaled state (x in mm, v in m/s, pressures in bar) so
that the covariance is well conditioned; inputs and outputs are SI.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numba import njit

from ..errors import BadInputError, SimulationError
from ..physics.chamber import chamber_volume_rates, chamber_volumes, energy_pressure_rate, pneumatic_pressure_rate
from ..physics.load import piston_acceleration, pneumatic_force
from ..physics.orifice import valve_chamber_mass_flow
from ..physics.params import ChemofluidicRig, PneumaticRig
from . import _inputs
from .energy import HEAT_LOSS_RAMP

#: Scaled state = physical / _SCALE (mm, m/s, bar, bar).
_SCALE = np.array([1e-3, 1.0, 1e5, 1e5])


class UKFResult(NamedTuple):
    """Output of :func:`ukf_pneumatic`: estimated pressures [Pa] and the full state history."""

    pa_hat: np.ndarray
    pb_hat: np.ndarray
    states: np.ndarray  # (n, 4): x [m], v [m/s], P_a [Pa], P_b [Pa] after each update


@njit(cache=True)
def _derivatives(y, area, ps, cylinder, load, consts):
    # consts: [Cd, P_atm, R, T, gamma of the orifice law, gamma of the chamber law]
    x, v, pa, pb = y[0], y[1], y[2], y[3]
    cd, patm, r, t, gf, gc = consts[0], consts[1], consts[2], consts[3], consts[4], consts[5]
    va, vb = chamber_volumes(min(max(x, 0.0), cylinder.stroke), cylinder)
    dva, dvb = chamber_volume_rates(v, cylinder)
    ma = valve_chamber_mass_flow(area, cd, pa, ps, patm, t, r, gf)
    mb = valve_chamber_mass_flow(-area, cd, pb, ps, patm, t, r, gf)
    out = np.empty(4)
    out[0] = v
    out[1] = piston_acceleration(x, v, pneumatic_force(pa, pb, patm, cylinder), cylinder, load)
    out[2] = pneumatic_pressure_rate(pa, va, dva, ma, r, t, gc)
    out[3] = pneumatic_pressure_rate(pb, vb, dvb, mb, r, t, gc)
    return out


@njit(cache=True)
def _clamp_state(y, stroke):
    """Inelastic end stops and the 1 kPa pressure floor on a state (x, v, Pa, Pb), in place."""
    if y[0] < 0.0:
        y[0] = 0.0
        y[1] = max(y[1], 0.0)
    elif y[0] > stroke:
        y[0] = stroke
        y[1] = min(y[1], 0.0)
    y[2] = max(y[2], 1e3)
    y[3] = max(y[3], 1e3)
    return y


@njit(cache=True)
def plant_step(y, area, ps, dt, cylinder, load, consts, substeps):
    """Nominal plant advanced over ``dt`` by RK4 with the inputs held; end stops are inelastic.

    ``consts`` is :func:`plant_constants`.  Pressures are floored at 1 kPa so
    that sigma points far out in the covariance stay physical.
    """
    h = dt / substeps
    y = y.copy()
    for _ in range(substeps):
        k1 = _derivatives(y, area, ps, cylinder, load, consts)
        k2 = _derivatives(y + 0.5 * h * k1, area, ps, cylinder, load, consts)
        k3 = _derivatives(y + 0.5 * h * k2, area, ps, cylinder, load, consts)
        k4 = _derivatives(y + h * k3, area, ps, cylinder, load, consts)
        y = _clamp_state(y + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4), cylinder.stroke)
    return y


def plant_constants(rig: PneumaticRig, chamber_gamma: float | None = None) -> np.ndarray:
    """[Cd, P_atm, R, T, gamma (orifice), gamma (chamber)] for :func:`plant_step`."""
    g = rig.gas
    gc = g.gamma if chamber_gamma is None else float(chamber_gamma)
    return np.array([rig.valve.discharge_coefficient, rig.atmospheric_pressure, g.gas_constant,
                     g.temperature, g.gamma, gc])


def _check_filter_settings(process_noise: Any, position_noise: float, velocity_noise: float,
                           initial_velocity_std: float, initial_pressure_std: float,
                           substeps: int) -> tuple[np.ndarray, np.ndarray]:
    """The UKF's noise settings as arrays (process noise q, then measurement/initial standard deviations)."""
    q = np.asarray(process_noise, dtype=np.float64)
    noise = np.array([position_noise, velocity_noise, initial_velocity_std, initial_pressure_std])
    if q.shape != (4,) or not np.all(np.isfinite(q)) or not np.all(q > 0):
        raise BadInputError(f"process_noise must be 4 positive standard deviations, got {process_noise!r}")
    if not np.all(np.isfinite(noise)) or not np.all(noise > 0):
        raise BadInputError("position_noise, velocity_noise and the initial standard deviations must be > 0")
    if int(substeps) < 1:
        raise BadInputError(f"substeps must be >= 1, got {substeps!r}")
    return q, noise


def ukf_pneumatic(time, position, valve_area, supply_pressure, rig: PneumaticRig, initial_pressure=None,
                  position_noise: float = 2e-5, process_noise=(1e-6, 2e-3, 2e3, 2e3), velocity=None,
                  velocity_noise: float = 5e-3, initial_velocity_std: float = 0.05,
                  initial_pressure_std: float = 3e5, chamber_gamma: float | None = None,
                  substeps: int = 8, alpha: float = 0.5) -> UKFResult:
    """UKF estimate of the chamber pressures from position (optionally also velocity).

    ``position_noise`` [m] and ``velocity_noise`` [m/s] are measurement
    standard deviations; ``process_noise`` the per-sample standard deviations
    of (x [m], v [m/s], P_a [Pa], P_b [Pa]); ``initial_pressure`` as the
    Lyapunov observers (default atmospheric) with ``initial_pressure_std``
    [Pa].  Returns :class:`UKFResult` (unpacks as ``pa_hat, pb_hat, states``).
    """

    _inputs.check_rig(rig, PneumaticRig, "ukf_pneumatic")
    t = _inputs.time_axis(time)
    n = t.size
    x_meas = _inputs.channel(position, "position", n)
    area = _inputs.channel(valve_area, "valve_area", n)
    ps = _inputs.pressure_channel(supply_pressure, "supply_pressure", n)
    v_meas = None if velocity is None else _inputs.channel(velocity, "velocity", n)
    pa0, pb0 = _inputs.initial_pressures(initial_pressure, rig.atmospheric_pressure)
    q, noise = _check_filter_settings(process_noise, position_noise, velocity_noise, initial_velocity_std,
                                      initial_pressure_std, substeps)
    consts = plant_constants(rig, chamber_gamma)
    nsub = int(substeps)
    cyl, load = rig.cylinder, rig.load

    def fx(z, dt, area_k, ps_k):
        y = plant_step(z * _SCALE, area_k, ps_k, dt, cyl, load, consts, nsub)
        return y / _SCALE

    return _filter(fx, t, x_meas, area, ps, v_meas, pa0, pb0, q, position_noise, velocity_noise,
                   initial_velocity_std, initial_pressure_std, alpha)


def _filter(fx, t, x_meas, area, ps, v_meas, pa0, pb0, q, position_noise, velocity_noise,
            initial_velocity_std, initial_pressure_std, alpha) -> UKFResult:
    """The filterpy UKF loop shared by the pneumatic and chemofluidic process models."""
    from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

    n = t.size
    dim_z = 1 if v_meas is None else 2

    def hx(z):
        return z[:dim_z]

    points = MerweScaledSigmaPoints(4, alpha=alpha, beta=2.0, kappa=0.0)
    ukf = UnscentedKalmanFilter(dim_x=4, dim_z=dim_z, dt=float(t[1] - t[0]), fx=fx, hx=hx, points=points)
    v0 = 0.0 if v_meas is None else v_meas[0]
    ukf.x = np.array([x_meas[0], v0, pa0, pb0]) / _SCALE
    ukf.P = np.diag(np.array([position_noise, initial_velocity_std, initial_pressure_std,
                              initial_pressure_std]) / _SCALE) ** 2
    ukf.Q = np.diag(q / _SCALE) ** 2
    r_diag = [(position_noise / _SCALE[0]) ** 2, (velocity_noise / _SCALE[1]) ** 2][:dim_z]
    ukf.R = np.diag(r_diag)
    states = np.empty((n, 4))
    scalar_ps = ps.size == 1
    try:
        for k in range(n):
            if k > 0:
                ukf.predict(dt=float(t[k] - t[k - 1]), area_k=float(area[k - 1]),
                            ps_k=float(ps[0] if scalar_ps else ps[k - 1]))
            z = np.array([x_meas[k] / _SCALE[0]]) if dim_z == 1 else np.array([x_meas[k] / _SCALE[0],
                                                                              v_meas[k] / _SCALE[1]])
            ukf.update(z)
            ukf.P = 0.5 * (ukf.P + ukf.P.T)
            states[k] = ukf.x * _SCALE
    except np.linalg.LinAlgError as exc:
        raise SimulationError(f"UKF covariance lost positive definiteness at sample {k}: {exc}") from exc
    if not np.all(np.isfinite(states)):
        raise SimulationError("UKF produced non-finite estimates")
    return UKFResult(states[:, 2].copy(), states[:, 3].copy(), states)


@njit(cache=True)
def _derivatives_chemofluidic(y, area, pr, cylinder, load, consts):
    # consts: [Cd, P_atm, R, T, gamma of the products, h_p [J/kg], Q [W]]
    x, v, pa, pb = y[0], y[1], y[2], y[3]
    cd, patm, r, t, g, h, q = consts[0], consts[1], consts[2], consts[3], consts[4], consts[5], consts[6]
    va, vb = chamber_volumes(min(max(x, 0.0), cylinder.stroke), cylinder)
    dva, dvb = chamber_volume_rates(v, cylinder)
    ma = valve_chamber_mass_flow(area, cd, pa, pr, patm, t, r, g)
    mb = valve_chamber_mass_flow(-area, cd, pb, pr, patm, t, r, g)
    qa = q * min(max((pa - patm) / HEAT_LOSS_RAMP, 0.0), 1.0)
    qb = q * min(max((pb - patm) / HEAT_LOSS_RAMP, 0.0), 1.0)
    out = np.empty(4)
    out[0] = v
    out[1] = piston_acceleration(x, v, pneumatic_force(pa, pb, patm, cylinder), cylinder, load)
    out[2] = energy_pressure_rate(pa, va, dva, h * max(ma, 0.0), h * max(-ma, 0.0), qa, g)
    out[3] = energy_pressure_rate(pb, vb, dvb, h * max(mb, 0.0), h * max(-mb, 0.0), qb, g)
    return out


@njit(cache=True)
def plant_step_chemofluidic(y, area, pr, dt, cylinder, load, consts, substeps):
    """Nominal chemofluidic plant (Ch. IV eq. 22 chambers, i.e. the energy balance of Ch. II eq. 6
    with the product enthalpy and heat loss as :mod:`pipeline.observe.energy`; load eq. 1) over
    ``dt`` by RK4 with the inputs held; end stops inelastic, pressures floored at 1 kPa."""
    h = dt / substeps
    y = y.copy()
    for _ in range(substeps):
        k1 = _derivatives_chemofluidic(y, area, pr, cylinder, load, consts)
        k2 = _derivatives_chemofluidic(y + 0.5 * h * k1, area, pr, cylinder, load, consts)
        k3 = _derivatives_chemofluidic(y + 0.5 * h * k2, area, pr, cylinder, load, consts)
        k4 = _derivatives_chemofluidic(y + h * k3, area, pr, cylinder, load, consts)
        y = _clamp_state(y + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4), cylinder.stroke)
    return y


def ukf_chemofluidic(time, position, valve_area, reservoir_pressure, rig: ChemofluidicRig, initial_pressure=None,
                     position_noise: float = 2e-5, process_noise=(1e-6, 2e-3, 2e3, 2e3), velocity=None,
                     velocity_noise: float = 5e-3, initial_velocity_std: float = 0.05,
                     initial_pressure_std: float = 3e5, substeps: int = 8, alpha: float = 0.5) -> UKFResult:
    """UKF over (x, v, P_a, P_b) of a chemofluidic axis, as :func:`ukf_pneumatic` with the process
    model :func:`plant_step_chemofluidic` and the measured ``reservoir_pressure`` [Pa abs] as supply."""
    from .energy import chemofluidic_observer_constants

    _inputs.check_rig(rig, ChemofluidicRig, "ukf_chemofluidic")
    t = _inputs.time_axis(time)
    n = t.size
    x_meas = _inputs.channel(position, "position", n)
    area = _inputs.channel(valve_area, "valve_area", n)
    pr = _inputs.pressure_channel(reservoir_pressure, "reservoir_pressure", n)
    v_meas = None if velocity is None else _inputs.channel(velocity, "velocity", n)
    pa0, pb0 = _inputs.initial_pressures(initial_pressure, rig.atmospheric_pressure)
    q, noise = _check_filter_settings(process_noise, position_noise, velocity_noise, initial_velocity_std,
                                      initial_pressure_std, substeps)
    h, heat = chemofluidic_observer_constants(rig)
    g = rig.products.gas
    consts = np.array([rig.valve.discharge_coefficient, rig.atmospheric_pressure, g.gas_constant, g.temperature,
                       g.gamma, h, heat])
    nsub = int(substeps)
    cyl, load = rig.cylinder, rig.load

    def fx(z, dt, area_k, ps_k):
        return plant_step_chemofluidic(z * _SCALE, area_k, ps_k, dt, cyl, load, consts, nsub) / _SCALE

    return _filter(fx, t, x_meas, area, pr, v_meas, pa0, pb0, q, position_noise, velocity_noise,
                   initial_velocity_std, initial_pressure_std, alpha)
