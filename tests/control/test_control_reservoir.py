"""Predictive reservoir pressure control (Ch. IV eqs. 9-12) on the delayed linear model of eq. (11)."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
from ctl_plants import ch4_rig
from scipy.linalg import expm

from pipeline.control import PredictiveReservoirController, catalyst_time_constant, inlet_open_flow, reservoir_gain
from pipeline.errors import ParameterError

ATM = 101325.0
TARGET = 1.0e6  # reservoir set point [Pa abs]


class DelayedReservoir:
    """Eq. (11) simulated exactly: x' = A x + B mdot(t - T_u) (+ a constant leak on P'), step dt.

    The input is piecewise constant on the dt grid and the delay a whole
    number of steps, so the zero-order-hold discretisation with expm is exact.
    """

    def __init__(self, gain, tau, delay, dt=1e-3, leak=0.0, p0=ATM):
        a = np.array([[0.0, 1.0], [0.0, -1.0 / tau]])
        m = np.zeros((4, 4))
        m[:2, :2] = a
        m[1, 2] = gain / tau  # input mdot
        m[0, 3] = -1.0  # leak enters P' directly (an outflow the predictor does not model)
        e = expm(m * dt)
        self.phi, self.gam_u, self.gam_leak = e[:2, :2], e[:2, 2], e[:2, 3]
        self.leak, self.dt = leak, dt
        self.pipe = [0.0] * int(round(delay / dt))
        self.x = np.array([p0, 0.0])

    @property
    def pressure_rate(self):
        return self.x[1] - self.leak

    def advance(self, mdot):
        self.pipe.append(mdot)
        self.x = self.phi @ self.x + self.gam_u * self.pipe.pop(0) + self.gam_leak * self.leak


def _run(ctl, plant, duration, flow, p_desired=TARGET):
    n = int(round(duration / plant.dt))
    p, u = np.empty(n), np.empty(n)
    for i in range(n):
        t = i * plant.dt
        open_flow = flow(plant.x[0])
        u[i] = ctl.step(t, plant.x[0], plant.pressure_rate, p_desired, 0.0, open_flow)
        p[i] = plant.x[0]
        plant.advance(u[i] * open_flow)
    return p, u


GAIN = 2021.2e3 * (1 - 0.08) * 0.327 / 75e-6  # Delta H_r(70%) (1 - k_cat)(gamma - 1) / V [Pa/kg]
FLOW = 1.5e-4  # open-valve propellant flow [kg/s]
TAU, DELAY, TS, TD = 5e-3, 0.015, 0.010, 0.020
PULSE = GAIN * FLOW * TS  # pressure one pulse adds once felt: 12.2 kPa


def _controller(**kw):
    return PredictiveReservoirController(GAIN, TAU, DELAY, TS, TD, 1.0 / TAU, FLOW, **kw)


def test_prediction_is_the_exact_state_at_the_horizon():
    """Eq. (12): the predicted state equals the plant's state T_u + T_d later if the chosen pulse is
    followed by a closed valve (inputs still in the pipe included)."""
    ctl = _controller()
    plant = DelayedReservoir(GAIN, TAU, DELAY)
    checked = 0
    for i in range(700):
        t = i * 1e-3
        decision = ctl._next_time is None or t >= ctl._next_time - 1e-9
        u = ctl.step(t, plant.x[0], plant.pressure_rate, TARGET, 0.0, FLOW)
        if decision and i % 70 == 0 and i > 0:  # every 7th decision: replay the future open-loop
            future = copy.deepcopy(plant)
            for j in range(int(round((DELAY + TD) / 1e-3))):
                future.advance(FLOW * u if j < round(TS / 1e-3) else 0.0)
            assert np.allclose(ctl.last_prediction, future.x, rtol=1e-9, atol=1e-6 * PULSE)
            checked += 1
        plant.advance(u * FLOW)
    assert checked >= 5


def test_reaches_set_point_without_more_than_half_a_pulse_of_overshoot():
    ctl = _controller()
    plant = DelayedReservoir(GAIN, TAU, DELAY)
    p, u = _run(ctl, plant, 1.5, lambda _: FLOW)
    # rises at the full-open rate b mdot (about 0.74 s from the atmosphere to 1 MPa)
    t_reach = np.argmax(p >= TARGET - PULSE) * 1e-3
    assert t_reach == pytest.approx((TARGET - PULSE - ATM) / (GAIN * FLOW) + DELAY, abs=0.03)
    # the predictor stops one pulse early enough: the closest reachable pressure is within half a pulse
    assert p.max() - TARGET < 0.5 * PULSE
    assert abs(p[-1] - TARGET) <= 0.5 * PULSE + 1e-6
    assert np.all(u[-300:] == 0)  # no disturbance: it stays closed once there


def test_regulates_against_an_outflow_with_a_small_limit_cycle():
    """A constant 200 kPa/s outflow (16% duty): pressure kept within about one pulse of the set point."""
    leak = 2e5
    ctl = _controller()
    plant = DelayedReservoir(GAIN, TAU, DELAY, leak=leak)
    p, u = _run(ctl, plant, 2.5, lambda _: FLOW)
    late = p[1200:]
    assert np.mean(u[1200:]) == pytest.approx(leak / (GAIN * FLOW), abs=0.03)  # duty balances the outflow
    assert late.max() - late.min() < 2 * PULSE  # no limit cycle larger than ~2 pulses
    # unmodelled outflow biases the regulated pressure down by about leak * (T_u + T_d), < one pulse
    assert np.all(np.abs(late - TARGET) < PULSE + leak * (DELAY + TD))


def test_ignoring_the_delay_overshoots():
    """Without the pending-input term the pulses still in the pipe are not counted: overshoot ~ T_u/T_s pulses."""
    results = {}
    for account in (True, False):
        plant = DelayedReservoir(GAIN, TAU, DELAY)
        p, _ = _run(_controller(account_for_delay=account), plant, 1.5, lambda _: FLOW)
        results[account] = p.max() - TARGET
    assert results[False] > 0.75 * PULSE
    assert results[False] > 3 * max(results[True], 0.0) + 0.25 * PULSE


def test_rig_parameters_match_the_dissertation_numbers():
    rig = ch4_rig()
    # FIGURES.md: Delta H_r = 0.70 * 2887.5 kJ/kg = 2021 kJ/kg (liquid water product)
    assert reservoir_gain(rig) == pytest.approx(2021.2e3 * (1 - 0.08) * (1.327 - 1) / 75e-6, rel=1e-3)
    # eq. (5) at the rig's catalyst temperature
    t_cat = rig.propellant.catalyst_temperature
    assert catalyst_time_constant(rig) == pytest.approx(1.0 / (1e18 * math.exp(-106.9e3 / (8.3145 * t_cat))),
                                                        rel=1e-3)
    # FIGURES.md: about 0.25 g/s at a 2 MPa drop with Table 2-1
    assert inlet_open_flow(rig)(rig.propellant.tank_pressure - 2e6) == pytest.approx(0.253e-3, rel=0.02)


def test_from_rig_controller_pressurises_the_ch4_reservoir():
    """The Ch. IV rig (tau from eq. 5, pressure-dependent open flow) on its own linear delayed model."""
    rig = ch4_rig()
    ctl = PredictiveReservoirController.from_rig(rig)
    assert ctl.sample_time == 0.010 and ctl.horizon == 0.020 and ctl.transport_delay == 0.015
    flow = inlet_open_flow(rig)
    plant = DelayedReservoir(ctl.gain, ctl.time_constant, ctl.transport_delay)
    p, u = _run(ctl, plant, 2.0, flow)
    pulse = ctl.pulse_increment(flow(TARGET))
    assert p.max() - TARGET < 0.6 * pulse
    assert abs(p[-1] - TARGET) < 0.6 * pulse


def test_decisions_are_held_for_one_switching_period():
    ctl = _controller()
    u0 = ctl.step(0.0, ATM, 0.0, TARGET, 0.0, FLOW)
    assert u0 == 1
    for t in (0.001, 0.005, 0.0099):
        assert ctl.step(t, 2 * TARGET, 0.0, TARGET, 0.0, FLOW) == 1  # held although now far above
    assert ctl.step(0.010, 2 * TARGET, 0.0, TARGET, 0.0, FLOW) == 0


def test_invalid_parameters_raise():
    with pytest.raises(ParameterError):
        PredictiveReservoirController(GAIN, TAU, DELAY, TS, 0.5 * TS, 100.0, FLOW)
    with pytest.raises(ParameterError):
        PredictiveReservoirController(-GAIN, TAU, DELAY, TS, TD, 100.0, FLOW)
    with pytest.raises(ParameterError):
        PredictiveReservoirController(GAIN, TAU, DELAY, TS, TD, 100.0).step(0.0, ATM, 0.0, TARGET)
