"""Chemofluidic force-error observer (Ch. IV eq. 22 chamber + Ch. III eq. 10 correction)."""

import numpy as np
import pytest
from numba import njit

from _observe_sim import _held, _integrate, chemofluidic_rig
from pipeline.errors import BadInputError
from pipeline.observe.energy import HEAT_LOSS_RAMP, chemofluidic_observer_constants
from pipeline.observe.force_error import (force_error_gains, force_error_observer_chemofluidic,
                                          force_error_step_chemofluidic)
from pipeline.physics.chamber import energy_pressure_rate
from pipeline.physics.load import piston_acceleration, pneumatic_force
from pipeline.physics.orifice import valve_chamber_mass_flow

RESERVOIR = 1.3e6


@njit(cache=True)
def _chamber(p, vol, dvol, a, pr, cd, pat, temp, r, g, h, q):
    m = valve_chamber_mass_flow(a, cd, p, pr, pat, temp, r, g)
    heat = q * min(max((p - pat) / HEAT_LOSS_RAMP, 0.0), 1.0)
    return energy_pressure_rate(p, vol, dvol, h * max(m, 0.0), h * max(-m, 0.0), heat, g)


@njit(cache=True)
def _plant_rates(y, a, pr, cyl, load, cd, pat, temp, r, g, h, q):
    x = min(max(y[0], 0.0), cyl.stroke)
    va = cyl.dead_volume_a + cyl.area_a * x
    vb = cyl.dead_volume_b + cyl.area_b * (cyl.stroke - x)
    out = np.empty(4)
    out[0] = y[1]
    out[1] = piston_acceleration(y[0], y[1], pneumatic_force(y[2], y[3], pat, cyl), cyl, load)
    out[2] = _chamber(y[2], va, cyl.area_a * y[1], a, pr, cd, pat, temp, r, g, h, q)
    out[3] = _chamber(y[3], vb, -cyl.area_b * y[1], -a, pr, cd, pat, temp, r, g, h, q)
    return out


@njit(cache=True)
def _truth(t, target, y0, cyl, load, cd, pat, pr, temp, r, g, h, q, max_area, kp, kd, substeps):
    n = t.size
    states = np.empty((n, 4))
    area = np.empty(n)
    acc = np.empty(n)
    y = y0.copy()
    for k in range(n):
        states[k] = y
        a = min(max(kp * (target[k] - y[0]) - kd * y[1], -max_area), max_area)
        area[k] = a
        acc[k] = _plant_rates(y, a, pr, cyl, load, cd, pat, temp, r, g, h, q)[1]
        if k == n - 1:
            break
        dt = (t[k + 1] - t[k]) / substeps
        for _ in range(substeps):
            k1 = _plant_rates(y, a, pr, cyl, load, cd, pat, temp, r, g, h, q)
            k2 = _plant_rates(y + 0.5 * dt * k1, a, pr, cyl, load, cd, pat, temp, r, g, h, q)
            k3 = _plant_rates(y + 0.5 * dt * k2, a, pr, cyl, load, cd, pat, temp, r, g, h, q)
            k4 = _plant_rates(y + dt * k3, a, pr, cyl, load, cd, pat, temp, r, g, h, q)
            y = y + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            if y[0] < 0.0:
                y[0], y[1] = 0.0, max(y[1], 0.0)
            elif y[0] > cyl.stroke:
                y[0], y[1] = cyl.stroke, min(y[1], 0.0)
    return states, area, acc


def _rig():
    rig = chemofluidic_rig()
    return rig._replace(load=rig.load._replace(coulomb_friction=0.0))  # see test_force_error._frictionless


def nominal_chemofluidic_run(rig, seconds, amplitude, y0, hz=1.0, substeps=100):
    """Nominal chemofluidic plant (Ch. IV eq. 22 chambers, eq. 1 load) under a PD valve law at 1 kHz."""
    t = np.arange(int(seconds * 1000) + 1) / 1000.0
    cyl = rig.cylinder
    target = 0.5 * cyl.stroke + amplitude * np.sin(2 * np.pi * hz * t)
    h, q = chemofluidic_observer_constants(rig)
    g = rig.products.gas
    states, area, acc = _truth(t, target, np.asarray(y0, float), cyl, rig.load, rig.valve.discharge_coefficient,
                               rig.atmospheric_pressure, RESERVOIR, g.temperature, g.gas_constant, g.gamma, h, q,
                               rig.valve.max_area, 1e-3, 3e-5, substeps)
    return t, states, area, acc


def _reference(t, x, v, acc, area, rig, p0):
    """Held-input ODE of the observer by scipy LSODA (rtol 1e-10), unbounded text gains."""
    cyl, g, ld = rig.cylinder, rig.products.gas, rig.load
    cd, pat = rig.valve.discharge_coefficient, rig.atmospheric_pressure
    h, q = chemofluidic_observer_constants(rig)

    def rhs(_, p, va, vb, dva, dvb, a, k1, k2, force):
        df = force - (p[0] * cyl.area_a - p[1] * cyl.area_b)
        return [_chamber(p[0], va, dva, a, RESERVOIR, cd, pat, g.temperature, g.gas_constant, g.gamma, h, q) + k1 * df,
                _chamber(p[1], vb, dvb, -a, RESERVOIR, cd, pat, g.temperature, g.gas_constant, g.gamma, h, q)
                + k2 * df]

    def args_of(k):
        va, vb, dva, dvb = _held(x[k], v[k], t[k + 1] - t[k], cyl)
        k1, k2 = force_error_gains(va, vb, dva, dvb, cyl.area_a, cyl.area_b, g.gamma)
        force = ld.mass * acc[k] + ld.viscous_friction * v[k] + pat * cyl.rod_area
        return (va, vb, dva, dvb, area[k], k1, k2, force)

    return _integrate(rhs, t, p0, args_of)


def test_matches_tight_reference_of_the_same_ode():
    rig = _rig()
    stroke = rig.cylinder.stroke
    t, states, area, acc = nominal_chemofluidic_run(rig, 0.6, 0.4 * stroke, [0.5 * stroke, 0.0, 6e5, 5e5])
    x, v = states[:, 0], states[:, 1]
    p0 = (rig.atmospheric_pressure, rig.atmospheric_pressure)
    ref = _reference(t, x, v, acc, area, rig, p0)
    pa, pb = force_error_observer_chemofluidic(t, x, v, acc, area, RESERVOIR, rig, initial_pressure=p0,
                                               gain_rate_limit=np.inf)
    err = max(np.abs(pa - ref[:, 0]).max(), np.abs(pb - ref[:, 1]).max())
    assert err < 500.0, err
    # The correction is active: without it (k -> 0) the answer differs.
    pa0, _ = force_error_observer_chemofluidic(t, x, v, acc, area, RESERVOIR, rig, initial_pressure=p0,
                                               gain_rate_limit=1e-12)
    assert np.abs(pa0 - ref[:, 0]).max() > 5e3
    # The per-sample kernel is the array function.
    h, q = chemofluidic_observer_constants(rig)
    a, b = p0
    for k in range(200):
        a, b = force_error_step_chemofluidic(a, b, x[k], v[k], acc[k], area[k], RESERVOIR, t[k + 1] - t[k], rig,
                                             h, q, np.inf)
        assert (a, b) == (pa[k + 1], pb[k + 1])


def test_converges_on_a_nominal_chemofluidic_trajectory():
    """From 101 kPa (truth 600 / 500 kPa) to within the dissertation's +-0.6 atm after 1.5 s.

    What remains is the O(dt) bias of sample-and-hold inputs (module doc of
    pipeline.observe.energy), large here because the chambers swing up to
    1.3 MPa; the energy observer on the same inputs carries it too, and the
    force-error observer must not do worse.
    """
    from pipeline.observe.energy import energy_observer_chemofluidic

    rig = _rig()
    stroke = rig.cylinder.stroke
    t, states, area, acc = nominal_chemofluidic_run(rig, 3.0, 0.25 * stroke, [0.5 * stroke, 0.0, 6e5, 5e5])
    pa, pb = force_error_observer_chemofluidic(t, states[:, 0], states[:, 1], acc, area, RESERVOIR, rig)
    assert abs(pa[0] - states[0, 2]) > 4e5  # it started far off
    late = t >= 1.5
    ea, eb = np.abs(pa - states[:, 2])[late].max(), np.abs(pb - states[:, 3])[late].max()
    assert ea < 0.6 * 101325.0 and eb < 0.6 * 101325.0
    qa, qb = energy_observer_chemofluidic(t, states[:, 0], states[:, 1], area, RESERVOIR, rig)
    assert ea <= np.abs(qa - states[:, 2])[late].max() and eb <= np.abs(qb - states[:, 3])[late].max()


def test_rejects_a_pneumatic_rig():
    from _observe_sim import festo_rig

    t = np.arange(10) * 1e-3
    z = np.zeros(10)
    with pytest.raises(BadInputError):
        force_error_observer_chemofluidic(t, z + 0.01, z, z, z, RESERVOIR, festo_rig())
