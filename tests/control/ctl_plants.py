"""Nominal plants and rigs for the controller tests (built from the physics functions).

The rigs are the packaged ones (``load_rig``): festo_slt20 (Ch. III) and
ch4_centralized (Ch. IV).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from pipeline.control.smc import chemofluidic_smc_area, pneumatic_smc_area, sine_reference, sliding_surface
from pipeline.physics.chamber import (chamber_volume_rates, chamber_volumes, energy_pressure_rate,
                                      pneumatic_pressure_rate)
from pipeline.physics.load import piston_acceleration, pneumatic_force
from pipeline.physics.orifice import valve_chamber_mass_flow
from pipeline.physics.params import load_rig



ATM = 101325.0  # standard atmosphere of the packaged rigs [Pa]


def festo_rig():
    """Ch. III Festo axis (packaged rig file)."""
    return load_rig("festo_slt20")


def ch4_rig():
    """Ch. IV centralized chemofluidic axis (packaged rig file)."""
    return load_rig("ch4_centralized")


def equilibrium_pressure_b(pa, rig):
    """P_b that balances P_a on the piston at rest (no friction): P_a A_a - P_b A_b - P_atm A_r = 0."""
    c = rig.cylinder
    return (pa * c.area_a - rig.atmospheric_pressure * c.rod_area) / c.area_b


@njit(cache=True)
def pneumatic_rhs(y, area, ps, rig):
    """[x, v, Pa, Pb]' of the adiabatic pneumatic axis (Ch. III eqs. 1-3) for a signed valve area."""
    x, v, pa, pb = y[0], y[1], y[2], y[3]
    g, c, vl = rig.gas, rig.cylinder, rig.valve
    va, vb = chamber_volumes(x, c)
    dva, dvb = chamber_volume_rates(v, c)
    ma = valve_chamber_mass_flow(area, vl.discharge_coefficient, pa, ps, rig.atmospheric_pressure,
                                 g.temperature, g.gas_constant, g.gamma)
    mb = valve_chamber_mass_flow(-area, vl.discharge_coefficient, pb, ps, rig.atmospheric_pressure,
                                 g.temperature, g.gas_constant, g.gamma)
    out = np.empty(4)
    out[0] = v
    out[1] = piston_acceleration(x, v, pneumatic_force(pa, pb, rig.atmospheric_pressure, c), c, rig.load)
    out[2] = pneumatic_pressure_rate(pa, va, dva, ma, g.gas_constant, g.temperature, g.gamma)
    out[3] = pneumatic_pressure_rate(pb, vb, dvb, mb, g.gas_constant, g.temperature, g.gamma)
    return out


@njit(cache=True)
def chemofluidic_rhs(y, area, pr, rig, h_in, h_out):
    """[x, v, Pa, Pb]' of the chemofluidic axis (Ch. IV eqs. 6-8, enthalpy eq. 17, heat loss eq. 44)."""
    x, v, pa, pb = y[0], y[1], y[2], y[3]
    g, c, vl = rig.products.gas, rig.cylinder, rig.valve
    va, vb = chamber_volumes(x, c)
    dva, dvb = chamber_volume_rates(v, c)
    ma = valve_chamber_mass_flow(area, vl.discharge_coefficient, pa, pr, rig.atmospheric_pressure,
                                 g.temperature, g.gas_constant, g.gamma)
    mb = valve_chamber_mass_flow(-area, vl.discharge_coefficient, pb, pr, rig.atmospheric_pressure,
                                 g.temperature, g.gas_constant, g.gamma)
    q = rig.products.chamber_heat_loss * rig.products.wall_temperature_difference
    ha_in = ma * h_in if area > 0.0 else 0.0
    ha_out = -ma * h_out if area < 0.0 else 0.0
    hb_in = mb * h_in if area < 0.0 else 0.0
    hb_out = -mb * h_out if area > 0.0 else 0.0
    out = np.empty(4)
    out[0] = v
    out[1] = piston_acceleration(x, v, pneumatic_force(pa, pb, rig.atmospheric_pressure, c), c, rig.load)
    out[2] = energy_pressure_rate(pa, va, dva, ha_in, ha_out, q, g.gamma)
    out[3] = energy_pressure_rate(pb, vb, dvb, hb_in, hb_out, q, g.gamma)
    return out


@njit(cache=True)
def advance_pneumatic(y, area, ps, rig, dt, n):
    """n RK4 steps of dt with the valve area held (zero-order hold of the controller output)."""
    for _ in range(n):
        k1 = pneumatic_rhs(y, area, ps, rig)
        k2 = pneumatic_rhs(y + 0.5 * dt * k1, area, ps, rig)
        k3 = pneumatic_rhs(y + 0.5 * dt * k2, area, ps, rig)
        k4 = pneumatic_rhs(y + dt * k3, area, ps, rig)
        y = y + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return y


@njit(cache=True)
def advance_chemofluidic(y, area, pr, rig, h_in, h_out, dt, n):
    """n RK4 steps of dt with the valve area held."""
    for _ in range(n):
        k1 = chemofluidic_rhs(y, area, pr, rig, h_in, h_out)
        k2 = chemofluidic_rhs(y + 0.5 * dt * k1, area, pr, rig, h_in, h_out)
        k3 = chemofluidic_rhs(y + 0.5 * dt * k2, area, pr, rig, h_in, h_out)
        k4 = chemofluidic_rhs(y + dt * k3, area, pr, rig, h_in, h_out)
        y = y + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return y


@njit(cache=True)
def _pneumatic_closed_loop(t, y, rig, gains, reference, pr):
    xd, vd, ad, jd = sine_reference(t, reference[0], reference[1], reference[2])
    a = pneumatic_rhs(y, 0.0, pr, rig)[1]
    area = pneumatic_smc_area(y[0], y[1], a, y[2], y[3], pr, xd, vd, ad, jd, rig, gains)
    return pneumatic_rhs(y, area, pr, rig)


@njit(cache=True)
def _chemofluidic_closed_loop(t, y, rig, gains, reference, pr, h):
    xd, vd, ad, jd = sine_reference(t, reference[0], reference[1], reference[2])
    a = chemofluidic_rhs(y, 0.0, pr, rig, h, h)[1]
    area = chemofluidic_smc_area(y[0], y[1], a, y[2], y[3], pr, xd, vd, ad, jd, rig, gains)
    return chemofluidic_rhs(y, area, pr, rig, h, h)


@njit(cache=True)
def simulate_continuous_pneumatic_smc(y0, rig, gains, reference, pr, dt, n):
    """Closed loop with the SMC evaluated inside every RK4 stage (continuous full-state feedback).

    ``reference`` = (amplitude, frequency, offset) of a sine.  The
    acceleration fed to the controller is the plant's own.  Returns rows
    [t, x, v, Pa, Pb, s].
    """
    out = np.empty((n + 1, 6))
    y = y0.copy()
    t = 0.0
    for i in range(n + 1):
        k1 = _pneumatic_closed_loop(t, y, rig, gains, reference, pr)
        xd, vd, ad, jd = sine_reference(t, reference[0], reference[1], reference[2])
        out[i, 0] = t
        out[i, 1:5] = y
        out[i, 5] = sliding_surface(y[0], y[1], k1[1], xd, vd, ad, gains.lambda_)
        if i == n:
            break
        k2 = _pneumatic_closed_loop(t + 0.5 * dt, y + 0.5 * dt * k1, rig, gains, reference, pr)
        k3 = _pneumatic_closed_loop(t + 0.5 * dt, y + 0.5 * dt * k2, rig, gains, reference, pr)
        k4 = _pneumatic_closed_loop(t + dt, y + dt * k3, rig, gains, reference, pr)
        y = y + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        t += dt
    return out


@njit(cache=True)
def simulate_continuous_chemofluidic_smc(y0, rig, gains, reference, pr, h, dt, n):
    """As :func:`simulate_continuous_pneumatic_smc` for the chemofluidic axis (reservoir at ``pr``)."""
    out = np.empty((n + 1, 6))
    y = y0.copy()
    t = 0.0
    for i in range(n + 1):
        k1 = _chemofluidic_closed_loop(t, y, rig, gains, reference, pr, h)
        xd, vd, ad, jd = sine_reference(t, reference[0], reference[1], reference[2])
        out[i, 0] = t
        out[i, 1:5] = y
        out[i, 5] = sliding_surface(y[0], y[1], k1[1], xd, vd, ad, gains.lambda_)
        if i == n:
            break
        k2 = _chemofluidic_closed_loop(t + 0.5 * dt, y + 0.5 * dt * k1, rig, gains, reference, pr, h)
        k3 = _chemofluidic_closed_loop(t + 0.5 * dt, y + 0.5 * dt * k2, rig, gains, reference, pr, h)
        k4 = _chemofluidic_closed_loop(t + dt, y + dt * k3, rig, gains, reference, pr, h)
        y = y + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        t += dt
    return out


def sine_fit(t, y, frequency):
    """(amplitude, phase [rad]) of the least-squares sine at ``frequency`` (with offset) in y(t)."""
    w = 2.0 * np.pi * frequency
    basis = np.column_stack([np.sin(w * t), np.cos(w * t), np.ones_like(t)])
    c = np.linalg.lstsq(basis, y, rcond=None)[0]
    return float(np.hypot(c[0], c[1])), float(np.arctan2(c[1], c[0]))


def track_sampled(controller, rig, reference, duration, y0, supply_pressure, chemofluidic=False, h=0.0,
                  control_period=1e-3, plant_step=1e-4):
    """Sampled closed loop: controller at 1/control_period (ZOH), plant RK4 at plant_step.

    Full-state feedback: x, v, the plant's acceleration at the sample, Pa, Pb.
    ``reference(t) -> (xd, vd, ad, jd)``.  Returns t, x, xd, area arrays.
    """
    n = int(round(duration / control_period))
    sub = int(round(control_period / plant_step))
    t = np.arange(n) * control_period
    xs, xds, areas = np.empty(n), np.empty(n), np.empty(n)
    y = np.array(y0, dtype=float)
    for i in range(n):
        xd, vd, ad, jd = reference(t[i])
        if chemofluidic:
            a = chemofluidic_rhs(y, 0.0, supply_pressure, rig, h, h)[1]
        else:
            a = pneumatic_rhs(y, 0.0, supply_pressure, rig)[1]
        area = controller.area(y[0], y[1], a, y[2], y[3], supply_pressure, xd, vd, ad, jd)
        xs[i], xds[i], areas[i] = y[0], xd, area
        if chemofluidic:
            y = advance_chemofluidic(y, area, supply_pressure, rig, h, h, plant_step, sub)
        else:
            y = advance_pneumatic(y, area, supply_pressure, rig, plant_step, sub)
        if not np.all(np.isfinite(y)):
            raise AssertionError(f"plant diverged at t = {t[i]}")
    return t, xs, xds, areas
