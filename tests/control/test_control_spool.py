"""Spool actuator (physics/valve.py) and the 25 Hz spool-position PID with dither (Ch. IV sec. 6)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from ctl_plants import sine_fit
from numba import njit

from pipeline.control import SpoolPositionController, spool_closed_loop_response, tune_spool_pid
from pipeline.errors import ParameterError
from pipeline.physics.valve import NOMINAL_SPOOL, spool_acceleration, spool_step

FRICTIONLESS = NOMINAL_SPOOL._replace(coulomb_friction=0.0)


@njit(cache=True)
def _rk4(s, v, force, spool, dt, n):
    for _ in range(n):
        a1 = spool_acceleration(s, v, force, spool)
        s2, v2 = s + 0.5 * dt * v, v + 0.5 * dt * a1
        a2 = spool_acceleration(s2, v2, force, spool)
        s3, v3 = s + 0.5 * dt * v2, v + 0.5 * dt * a2
        a3 = spool_acceleration(s3, v3, force, spool)
        s4, v4 = s + dt * v3, v + dt * a3
        a4 = spool_acceleration(s4, v4, force, spool)
        s += dt / 6.0 * (v + 2.0 * v2 + 2.0 * v3 + v4)
        v += dt / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        if abs(s) > spool.travel_limit:  # inelastic stop (the RHS alone cannot remove the velocity)
            s = spool.travel_limit if s > 0 else -spool.travel_limit
            v = 0.0
    return s, v


@njit(cache=True)
def _stick_slip(s, v, force, spool, dt, n):
    stuck = 0
    for _ in range(n):
        s, v = spool_step(s, v, force, dt, spool)
        if v == 0.0:
            stuck += 1
    return s, v, stuck


def _run(ctl, spool, reference, duration, stick_slip=False):
    """Controller at its 1 kHz sample rate; spool by RK4 (20 kHz) or the stick-slip stepper (100 kHz).

    Returns t, spool position at the samples, reference, coil force, fraction of time stuck.
    """
    n = int(round(duration / 1e-3))
    t = np.arange(n) * 1e-3
    y, r, f = np.empty(n), np.empty(n), np.empty(n)
    s = v = 0.0
    stuck = 0
    for i in range(n):
        y[i], r[i] = s, reference(t[i])
        f[i] = ctl.step(t[i], r[i], s)
        if stick_slip:
            s, v, k = _stick_slip(s, v, f[i], spool, 1e-5, 100)
            stuck += k
        else:
            s, v = _rk4(s, v, f[i], spool, 5e-5, 20)
    return t, y, r, f, stuck / (100 * n)


# ------------------------------------------------------------- spool physics


def test_spool_rest_and_spring_equilibrium():
    k = NOMINAL_SPOOL.spring_stiffness
    assert spool_acceleration(0.5e-3, 0.0, k * 0.5e-3, FRICTIONLESS) == 0.0
    # stuck inside the friction band, slips outside it with F - k s - F_c
    fc = NOMINAL_SPOOL.coulomb_friction
    assert spool_acceleration(0.0, 0.0, 0.9 * fc, NOMINAL_SPOOL) == 0.0
    assert spool_step(0.0, 0.0, 0.9 * fc, 1e-5, NOMINAL_SPOOL) == (0.0, 0.0)
    assert spool_acceleration(0.0, 0.0, 3 * fc, NOMINAL_SPOOL) == pytest.approx(2 * fc / NOMINAL_SPOOL.mass)
    # coil force saturates
    big = spool_acceleration(0.0, 0.0, 1e3, FRICTIONLESS)
    assert big == pytest.approx(NOMINAL_SPOOL.max_force / NOMINAL_SPOOL.mass)
    # stops
    assert spool_acceleration(NOMINAL_SPOOL.travel_limit, 0.0, 5.0, FRICTIONLESS) == 0.0


def test_stick_slip_stepper_matches_free_response_without_friction():
    """Step of force F0 on m s'' + c s' + k s = F0: closed-form underdamped response."""
    m, c, k = FRICTIONLESS.mass, FRICTIONLESS.viscous_damping, FRICTIONLESS.spring_stiffness
    f0, dt = 0.1, 1e-6
    wn, zeta = math.sqrt(k / m), c / (2 * math.sqrt(k * m))
    wd = wn * math.sqrt(1 - zeta ** 2)
    s = v = 0.0
    for step in range(1, 4):
        s, v, _ = _stick_slip(s, v, f0, FRICTIONLESS, dt, 10000)
        tt = step * 10000 * dt
        exact = f0 / k * (1 - math.exp(-zeta * wn * tt) * (math.cos(wd * tt) + zeta / math.sqrt(1 - zeta ** 2)
                                                          * math.sin(wd * tt)))
        assert s == pytest.approx(exact, abs=2e-3 * f0 / k)


def test_coulomb_friction_stops_a_coasting_spool_at_the_predicted_place():
    """Released at speed v0 with no spring force and no coil force: it stops where F_c and c dissipate v0."""
    spool = NOMINAL_SPOOL._replace(spring_stiffness=0.0)
    m, c, fc, v0 = spool.mass, spool.viscous_damping, spool.coulomb_friction, 0.05
    # m v' = -c v - F_c  ->  distance = (m/c) (v0 - (F_c/c) ln(1 + c v0 / F_c))
    expected = m / c * (v0 - fc / c * math.log(1 + c * v0 / fc))
    s, v, _ = _stick_slip(0.0, v0, 0.0, spool, 1e-6, 100000)
    assert v == 0.0
    assert s == pytest.approx(expected, rel=1e-3)


# ------------------------------------------------------------- PID tuning and bandwidth


def test_closed_loop_bandwidth_measured_by_simulation_is_25_hz():
    """Sine responses of PID + nominal spool (no friction), -3 dB point interpolated on log f."""
    freqs = np.array([10.0, 15.0, 20.0, 23.0, 26.0, 30.0, 35.0])
    mags = []
    for f in freqs:
        ctl = SpoolPositionController(dither_amplitude=0.0)
        amp = 0.2e-3
        t, y, _, _, _ = _run(ctl, FRICTIONLESS, lambda q: amp * math.sin(2 * math.pi * f * q), 0.3 + 6 / f)
        late = t >= 0.3
        mags.append(sine_fit(t[late], y[late], f)[0] / amp)
    mags = np.array(mags)
    assert mags[0] > 0.9
    i = int(np.nonzero(mags < 1 / math.sqrt(2))[0][0])
    bw = math.exp(np.interp(1 / math.sqrt(2), [mags[i], mags[i - 1]], [math.log(freqs[i]), math.log(freqs[i - 1])]))
    assert bw == pytest.approx(25.0, rel=0.15)
    assert np.all(mags < 1.05)  # no resonant peak
    # the tuner's sampled-loop response agrees with the simulation
    linear = np.abs(spool_closed_loop_response(ctl.gains, FRICTIONLESS, freqs))
    assert np.allclose(mags, linear, atol=0.01)


def test_tuner_rejects_impossible_bandwidth():
    with pytest.raises(ParameterError):
        tune_spool_pid(bandwidth=400.0, sample_time=1e-3)


# ------------------------------------------------------------- dither


def test_dither_appears_in_spool_motion_at_100_hz():
    """0.65 mm, 100 Hz on the reference -> |T(j 2 pi 100)| x 0.65 mm of spool motion (linear spool)."""
    ctl = SpoolPositionController()
    t, y, _, f, _ = _run(ctl, FRICTIONLESS, lambda q: 0.3e-3, 1.0)
    late = t >= 0.3
    amp, _ = sine_fit(t[late], y[late], 100.0)
    expected = abs(spool_closed_loop_response(ctl.gains, FRICTIONLESS, np.array([100.0]))[0]) * 0.65e-3
    assert amp == pytest.approx(expected, rel=0.02)
    assert 30e-6 < amp < 0.3e-3  # a fraction of the commanded 0.65 mm
    assert np.mean(y[late]) == pytest.approx(0.3e-3, rel=0.01)  # the mean position is not disturbed
    # with the seal friction the spool still vibrates at 100 Hz, and never saturates the coil
    ctl = SpoolPositionController()
    t, y, _, f, stuck = _run(ctl, NOMINAL_SPOOL, lambda q: 0.3e-3, 1.0, stick_slip=True)
    amp_f, _ = sine_fit(t[late], y[late], 100.0)
    assert amp_f > 0.5 * expected
    assert np.max(np.abs(f)) <= NOMINAL_SPOOL.max_force


def test_dither_breaks_stiction_for_small_slow_commands():
    """20 um, 1 Hz command about 0.1 mm with 0.1 N seal friction: stick-slip without dither, tracking with it."""
    results = {}
    for dither in (0.0, 0.65e-3):
        ctl = SpoolPositionController(dither_amplitude=dither)
        t, y, r, _, stuck = _run(ctl, NOMINAL_SPOOL, lambda q: 0.1e-3 + 20e-6 * math.sin(2 * math.pi * q), 3.0,
                                 stick_slip=True)
        # average over each 10 ms dither period to compare the slow motion only
        yw, rw = y.reshape(-1, 10).mean(axis=1)[50:], r.reshape(-1, 10).mean(axis=1)[50:]
        results[dither] = (np.sqrt(np.mean((yw - rw) ** 2)), stuck)
    (rms_plain, stuck_plain), (rms_dither, stuck_dither) = results[0.0], results[0.65e-3]
    assert stuck_plain > 0.2 and stuck_dither < 0.05
    assert rms_dither < 0.3 * rms_plain
    assert rms_dither < 5e-6


def test_anti_windup_recovers_quickly_from_a_command_beyond_the_stop():
    """Reference 2 mm (stop at 1.6 mm) for 1 s, then 0: back-calculation vs a PID without it.

    At the stop the 0.4 mm error integrates past the 9 N coil limit within ~0.3 s;
    without anti-windup the integrator keeps growing (to ~30 N) and takes much longer to unwind.
    """
    ref = lambda q: 2e-3 if q < 1.0 else 0.0  # noqa: E731
    times = {}
    for label, windup_time in (("aw", None), ("none", 1e9)):
        ctl = SpoolPositionController(dither_amplitude=0.0)
        if windup_time is not None:
            ctl = SpoolPositionController(ctl.gains._replace(tracking_time=windup_time), dither_amplitude=0.0)
        t, y, _, f, _ = _run(ctl, FRICTIONLESS, ref, 1.6, stick_slip=True)  # spool_step handles the stops
        assert np.max(np.abs(f)) <= NOMINAL_SPOOL.max_force
        assert np.max(np.abs(f[t < 1.0])) == NOMINAL_SPOOL.max_force  # the output did saturate
        after = t >= 1.0
        back = np.nonzero(after & (np.abs(y) < 0.1e-3))[0]
        times[label] = t[back[0]] - 1.0 if back.size else np.inf
    # with back-calculation the integrator is held near the coil limit, so it unwinds from about
    # F_max at K_i * 1.6 mm: 9 N / (81000 N/(m s) * 1.6e-3 m) = 70 ms, plus the travel
    assert times["aw"] < 0.15
    assert times["none"] > 2 * times["aw"]


def test_controller_holds_force_between_samples():
    ctl = SpoolPositionController(dither_amplitude=0.0)
    f0 = ctl.step(0.0, 0.5e-3, 0.0)
    assert ctl.step(0.0004, 0.9e-3, 0.0) == f0  # inside the sample period: held
    assert ctl.step(0.001, 0.9e-3, 0.0) != f0
