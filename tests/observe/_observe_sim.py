"""Test rigs, scipy reference solutions and a truth plant for the observer tests.

The references integrate the observers' ODEs written out here again from
:mod:`pipeline.physics` (not from :mod:`pipeline.observe`), interval by
interval with the documented sample-and-hold input convention, with
``solve_ivp(LSODA, rtol=1e-10)``.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from scipy.integrate import solve_ivp

from pipeline.physics.chamber import chamber_volumes, energy_pressure_rate, pneumatic_pressure_rate
from pipeline.physics.load import piston_acceleration, pneumatic_force
from pipeline.physics.orifice import valve_chamber_mass_flow
from pipeline.physics.params import (ChemofluidicRig, CylinderGeometry, GasProperties, LoadParameters,
                                     PneumaticRig, ProductGasParameters, ValveParameters, load_rig)

P_ATM = 101325.0


def festo_rig() -> PneumaticRig:
    """The Ch. III Festo SLT-20-150 axis from its rig file."""
    return load_rig("festo_slt20")


def chemofluidic_rig() -> ChemofluidicRig:
    """The Ch. IV centralized axis from its rig file."""
    return load_rig("ch4_centralized")


def brief_festo_rig() -> PneumaticRig:
    """A hand-built Festo-like axis (the values the observers were first written against)."""
    return PneumaticRig(
        name="festo_hand_built",
        atmospheric_pressure=P_ATM,
        supply_pressure=721325.0,
        gas=GasProperties(gas_constant=287.05, gamma=1.4, temperature=293.15),
        cylinder=CylinderGeometry(area_a=3.1e-4, area_b=2.6e-4, rod_area=0.5e-4, stroke=0.15,
                                  dead_volume_a=2e-6, dead_volume_b=2e-6),
        load=LoadParameters(mass=3.6, viscous_friction=40.0, coulomb_friction=8.0),
        valve=ValveParameters(discharge_coefficient=0.7, max_area=2e-6, max_spool=1e-3, overlap=0.0,
                              bandwidth=100.0),
    )


def hand_built_chemofluidic_rig() -> ChemofluidicRig:
    """ch4_centralized rebuilt by hand without the stored steam-table enthalpies (NaN defaults)."""
    r = load_rig("ch4_centralized")
    p = r.products
    products = ProductGasParameters(p.gas, p.oxygen_specific_heat, p.exhaust_temperature, p.dryness_fraction,
                                    p.exhaust_discharge_coefficient, p.chamber_heat_loss,
                                    p.wall_temperature_difference)
    return r._replace(name="ch4_hand_built", products=products)


def sine_inputs(t, cylinder, max_area, motion_hz, amplitude, valve_hz, phase=0.3, square=False):
    """Prescribed sinusoidal motion about mid-stroke and a sinusoidal (or square) valve area."""
    mid = 0.5 * cylinder.stroke
    w = 2 * np.pi * motion_hz
    x = mid + amplitude * np.sin(w * t)
    v = amplitude * w * np.cos(w * t)
    area = max_area * np.sin(2 * np.pi * valve_hz * t + phase)
    if square:
        area = max_area * np.sign(area)
    return x, v, area


def _held(x, v, dt, cyl):
    """The documented convention: volume at x + v dt/2 (clamped), dV/dt from v."""
    xm = min(max(x + 0.5 * v * dt, 0.0), cyl.stroke)
    va, vb = chamber_volumes(xm, cyl)
    return va, vb, cyl.area_a * v, -cyl.area_b * v


def _integrate(rhs, t, y0, args_of):
    out = np.empty((t.size, len(y0)))
    out[0] = y0
    y = np.array(y0, dtype=float)
    for k in range(t.size - 1):
        sol = solve_ivp(rhs, (0.0, t[k + 1] - t[k]), y, args=args_of(k), method="LSODA",
                        rtol=1e-10, atol=1e-6)
        assert sol.success, sol.message
        y = sol.y[:, -1]
        out[k + 1] = y
    return out


def reference_energy_pneumatic(t, x, v, area, ps, rig, p0):
    """Ch. III eq. (4) with held inputs, by scipy."""
    cyl, g, cd, pat = rig.cylinder, rig.gas, rig.valve.discharge_coefficient, rig.atmospheric_pressure
    rt = g.gas_constant * g.temperature
    ps = np.broadcast_to(np.asarray(ps, dtype=float), t.shape)

    def rhs(_, p, va, vb, dva, dvb, a, p_s):
        ma = valve_chamber_mass_flow(a, cd, p[0], p_s, pat, g.temperature, g.gas_constant, g.gamma)
        mb = valve_chamber_mass_flow(-a, cd, p[1], p_s, pat, g.temperature, g.gas_constant, g.gamma)
        return [(rt * ma - dva * p[0]) / va, (rt * mb - dvb * p[1]) / vb]

    def args_of(k):
        return (*_held(x[k], v[k], t[k + 1] - t[k], cyl), area[k], ps[k])

    return _integrate(rhs, t, p0, args_of)


def reference_energy_chemofluidic(t, x, v, area, pr, rig, p0, specific_enthalpy, heat_loss, ramp):
    """Ch. IV eq. (22) with held inputs, by scipy, through physics.chamber.energy_pressure_rate."""
    cyl, g, cd, pat = rig.cylinder, rig.products.gas, rig.valve.discharge_coefficient, rig.atmospheric_pressure
    pr = np.broadcast_to(np.asarray(pr, dtype=float), t.shape)

    def one(p, vol, dvol, a, p_r):
        m = valve_chamber_mass_flow(a, cd, p, p_r, pat, g.temperature, g.gas_constant, g.gamma)
        q = heat_loss * min(max((p - pat) / ramp, 0.0), 1.0)
        return energy_pressure_rate(p, vol, dvol, specific_enthalpy * max(m, 0.0),
                                    specific_enthalpy * max(-m, 0.0), q, g.gamma)

    def rhs(_, p, va, vb, dva, dvb, a, p_r):
        return [one(p[0], va, dva, a, p_r), one(p[1], vb, dvb, -a, p_r)]

    def args_of(k):
        return (*_held(x[k], v[k], t[k + 1] - t[k], cyl), area[k], pr[k])

    return _integrate(rhs, t, p0, args_of)


def reference_force_error(t, x, v, acc, area, ps, rig, p0, gains):
    """Ch. III eq. (10) with held inputs, by scipy; ``gains(va, vb, dva, dvb) -> (k1, k2)``."""
    cyl, g, cd, pat, ld = rig.cylinder, rig.gas, rig.valve.discharge_coefficient, rig.atmospheric_pressure, rig.load
    grt = g.gamma * g.gas_constant * g.temperature
    ps = np.broadcast_to(np.asarray(ps, dtype=float), t.shape)

    def rhs(_, p, va, vb, dva, dvb, a, p_s, k1, k2, force):
        ma = valve_chamber_mass_flow(a, cd, p[0], p_s, pat, g.temperature, g.gas_constant, g.gamma)
        mb = valve_chamber_mass_flow(-a, cd, p[1], p_s, pat, g.temperature, g.gas_constant, g.gamma)
        df = force - (p[0] * cyl.area_a - p[1] * cyl.area_b)
        return [(grt * ma - g.gamma * dva * p[0]) / va + k1 * df,
                (grt * mb - g.gamma * dvb * p[1]) / vb + k2 * df]

    def args_of(k):
        va, vb, dva, dvb = _held(x[k], v[k], t[k + 1] - t[k], cyl)
        k1, k2 = gains(va, vb, dva, dvb)
        # Eq. (1) solved for the pressure force: M a + B v + Fc sgn(v) + Patm A_r.
        force = ld.mass * acc[k] + ld.viscous_friction * v[k] + ld.coulomb_friction * np.sign(v[k]) + pat * cyl.rod_area
        return (va, vb, dva, dvb, area[k], ps[k], k1, k2, force)

    return _integrate(rhs, t, p0, args_of)


@njit(cache=True)
def _plant_rates(y, area, ps, cyl, load, cd, pat, r, temp, gamma_flow, gamma_chamber):
    x, v, pa, pb = y[0], y[1], y[2], y[3]
    va, vb = chamber_volumes(min(max(x, 0.0), cyl.stroke), cyl)
    ma = valve_chamber_mass_flow(area, cd, pa, ps, pat, temp, r, gamma_flow)
    mb = valve_chamber_mass_flow(-area, cd, pb, ps, pat, temp, r, gamma_flow)
    out = np.empty(4)
    out[0] = v
    out[1] = piston_acceleration(x, v, pneumatic_force(pa, pb, pat, cyl), cyl, load)
    out[2] = pneumatic_pressure_rate(pa, va, cyl.area_a * v, ma, r, temp, gamma_chamber)
    out[3] = pneumatic_pressure_rate(pb, vb, -cyl.area_b * v, mb, r, temp, gamma_chamber)
    return out


@njit(cache=True)
def _closed_loop(t, target, y0, cyl, load, cd, pat, ps, r, temp, gamma_flow, gamma_chamber, max_area,
                 kp, kd, substeps):
    n = t.size
    states = np.empty((n, 4))
    area = np.empty(n)
    acc = np.empty(n)
    y = y0.copy()
    for k in range(n):
        states[k] = y
        a = kp * (target[k] - y[0]) - kd * y[1]
        a = min(max(a, -max_area), max_area)
        area[k] = a
        acc[k] = _plant_rates(y, a, ps, cyl, load, cd, pat, r, temp, gamma_flow, gamma_chamber)[1]
        if k == n - 1:
            break
        h = (t[k + 1] - t[k]) / substeps
        for _ in range(substeps):
            k1 = _plant_rates(y, a, ps, cyl, load, cd, pat, r, temp, gamma_flow, gamma_chamber)
            k2 = _plant_rates(y + 0.5 * h * k1, a, ps, cyl, load, cd, pat, r, temp, gamma_flow, gamma_chamber)
            k3 = _plant_rates(y + 0.5 * h * k2, a, ps, cyl, load, cd, pat, r, temp, gamma_flow, gamma_chamber)
            k4 = _plant_rates(y + h * k3, a, ps, cyl, load, cd, pat, r, temp, gamma_flow, gamma_chamber)
            y = y + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            if y[0] < 0.0:
                y[0] = 0.0
                y[1] = max(y[1], 0.0)
            elif y[0] > cyl.stroke:
                y[0] = cyl.stroke
                y[1] = min(y[1], 0.0)
    return states, area, acc


def closed_loop_truth(rig, t, target, y0, chamber_gamma, kp=1e-3, kd=3e-5, substeps=100):
    """Nominal plant (Ch. III eqs. 1-3) under a PD valve law held per sample; RK4 sub-steps.

    Returns (states (n, 4) = x, v, Pa, Pb; valve area (n,); acceleration (n,)),
    everything sampled at t_k, the valve area applied over [t_k, t_k+1).
    """
    g = rig.gas
    return _closed_loop(np.asarray(t, float), np.asarray(target, float), np.asarray(y0, float),
                        rig.cylinder, rig.load, rig.valve.discharge_coefficient, rig.atmospheric_pressure,
                        rig.supply_pressure, g.gas_constant, g.temperature, g.gamma, float(chamber_gamma),
                        rig.valve.max_area, kp, kd, substeps)
