"""Piston-load dynamics (load.py): pressure force, viscous + Coulomb friction with Karnopp stiction, end stops."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from pipeline.physics.chamber import chamber_volume_rates, chamber_volumes
from pipeline.physics.load import piston_acceleration, pneumatic_force
from pipeline.physics.params import load_rig
from pipeline.physics.valve import area_to_spool, spool_to_area


@pytest.fixture(scope="module")
def rig():
    return load_rig("festo_slt20")


def test_pressure_force_vanishes_at_atmosphere_on_both_sides(rig):
    atm = rig.atmospheric_pressure
    assert pneumatic_force(atm, atm, atm, rig.cylinder) == pytest.approx(0.0, abs=1e-9)
    # 6 bar gauge on side A alone: the datasheet's 188 N
    assert pneumatic_force(atm + 6e5, atm, atm, rig.cylinder) == pytest.approx(188.0, rel=5e-3)
    assert pneumatic_force(atm, atm + 6e5, atm, rig.cylinder) == pytest.approx(-158.0, rel=5e-3)


def test_karnopp_stiction_at_rest(rig):
    cyl, load = rig.cylinder, rig.load
    x = 0.5 * cyl.stroke
    fc = load.coulomb_friction
    for force in (0.0, 0.5 * fc, -0.99 * fc, fc):
        assert piston_acceleration(x, 0.0, force, cyl, load) == 0.0
    assert piston_acceleration(x, 0.0, 3 * fc, cyl, load) == pytest.approx(2 * fc / load.mass)
    assert piston_acceleration(x, 0.0, -3 * fc, cyl, load) == pytest.approx(-2 * fc / load.mass)


def test_friction_while_moving(rig):
    cyl, load = rig.cylinder, rig.load
    v, force = 0.2, 50.0
    expected = (force - load.viscous_friction * v - load.coulomb_friction) / load.mass
    assert piston_acceleration(0.07, v, force, cyl, load) == pytest.approx(expected)
    expected = (force + load.viscous_friction * v + load.coulomb_friction) / load.mass
    assert piston_acceleration(0.07, -v, force, cyl, load) == pytest.approx(expected)


def test_end_stops(rig):
    cyl, load = rig.cylinder, rig.load
    big = 10 * load.coulomb_friction
    assert piston_acceleration(0.0, 0.0, -big, cyl, load) == 0.0
    assert piston_acceleration(cyl.stroke, 0.0, big, cyl, load) == 0.0
    assert piston_acceleration(0.0, 0.0, big, cyl, load) > 0.0  # leaves the stop
    assert piston_acceleration(cyl.stroke, 0.0, -big, cyl, load) < 0.0
    assert piston_acceleration(0.0, -0.1, -big, cyl, load) == 0.0  # cannot push through it


def test_constant_force_run_up_matches_closed_form(rig):
    """M v' = F - F_c - B v from rest: v = v_T (1 - exp(-t/T)), x = x0 + v_T (t - T (1 - exp(-t/T))),
    v_T = (F - F_c)/B, T = M/B."""
    cyl, load = rig.cylinder, rig.load
    force = 60.0
    terminal = (force - load.coulomb_friction) / load.viscous_friction
    t = np.linspace(0.0, 0.1, 21)
    sol = solve_ivp(lambda _t, y: [y[1], piston_acceleration(y[0], y[1], force, cyl, load)],
                    (0.0, t[-1]), [0.01, 0.0], t_eval=t, rtol=1e-10, atol=1e-12, max_step=1e-3)
    assert np.all(sol.y[0] < cyl.stroke)
    lag = load.mass / load.viscous_friction
    np.testing.assert_allclose(sol.y[1], terminal * (1 - np.exp(-t / lag)), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(sol.y[0], 0.01 + terminal * (t - lag * (1 - np.exp(-t / lag))), rtol=1e-5,
                               atol=1e-7)


def test_volumes_and_their_rates(rig):
    cyl = rig.cylinder
    v_a, v_b = chamber_volumes(0.0, cyl)
    assert v_a == pytest.approx(cyl.dead_volume_a) and v_b == pytest.approx(cyl.dead_volume_b + cyl.area_b * cyl.stroke)
    x, h, v = 0.06, 1e-6, 0.3
    (a1, b1), (a0, b0) = chamber_volumes(x + h, cyl), chamber_volumes(x - h, cyl)
    rate_a, rate_b = chamber_volume_rates(v, cyl)
    assert rate_a == pytest.approx(v * (a1 - a0) / (2 * h), rel=1e-6)
    assert rate_b == pytest.approx(v * (b1 - b0) / (2 * h), rel=1e-6)


def test_spool_area_round_trip(rig):
    valve = rig.valve
    for area in (0.1 * valve.max_area, -0.5 * valve.max_area, valve.max_area):
        assert spool_to_area(area_to_spool(area, valve), valve) == pytest.approx(area, rel=1e-12)
    assert spool_to_area(0.5 * valve.overlap, valve) == 0.0
    assert math.copysign(1.0, spool_to_area(-valve.max_spool, valve)) == -1.0
