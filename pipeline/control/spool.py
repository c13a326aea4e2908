"""Spool-position loop of the proportional valve: PID with dither (Ch. IV sec. 6).

Ch. IV sec. 6: "a PID controller is implemented for the closed-loop control
of the four-way proportional spool valve ... A frequency bandwidth of 25 Hertz
was achieved ... In order to overcome static friction, a dither signal of
0.65 mm amplitude and 100 Hertz frequency is used."  The sliding-mode
controller's area command becomes a spool-position reference through
:func:`pipeline.physics.valve.area_to_spool`; this loop turns the reference
into a voice-coil force for the spool of :mod:`pipeline.physics.valve`.

Two-degree-of-freedom PID (parallel form with set-point weights, Astrom and
Hagglund), sampled at ``sample_time``, backward-Euler integrator and
derivative filter::

    r_k = reference + dither(t_k)
    I_k = I_{k-1} + K_i T_s (r_k - y_k) + (T_s/T_t) w_{k-1}        (back-calculation)
    D_k = T_f/(T_f+T_s) D_{k-1} + K_d/(T_f+T_s) (e_d,k - e_d,k-1),  e_d = c r - y
    u_k = K_p (b r_k - y_k) + I_k + D_k
    F_k = clip(u_k, -F_max, F_max),  w_k = F_k - u_k

Tuning (:func:`tune_spool_pid`): continuous pole placement on the spool
m s^2 + c_v s + k (friction ignored)::

    m s^3 + (c_v + K_d) s^2 + (k + K_p) s + K_i = m (s + alpha w)(s^2 + 2 zeta w s + w^2)

The feedback (disturbance and friction rejection) is the full PID; with the
derivative on the measurement (c = 0) and b = K_i / (alpha w K_p) the
reference-to-position zero cancels the real pole, so y/r is the clean second
order w^2/(s^2 + 2 zeta w s + w^2) (a PID on the error would put its complex
zeros K_d s^2 + K_p s + K_i, near 20 Hz here, into y/r and bend the response).  The
scale w is then solved by root finding so that the *sampled* loop (ZOH spool
model, the discrete PID above, its derivative filter) has its -3 dB
closed-loop frequency at the requested bandwidth.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit
from scipy.optimize import brentq
from scipy.signal import cont2discrete

from pipeline.errors import ParameterError
from pipeline.physics.valve import NOMINAL_SPOOL, SpoolParameters

__all__ = ["SpoolPIDGains", "SpoolPositionController", "tune_spool_pid", "spool_pid_update",
           "spool_closed_loop_response"]


class SpoolPIDGains(NamedTuple):
    """Gains of the spool-position PID (SI: force per metre of spool error)."""

    kp: float  # [N/m]
    ki: float  # [N/(m s)]
    kd: float  # [N s/m]
    derivative_filter: float  # T_f [s]
    tracking_time: float  # back-calculation anti-windup time constant T_t [s]
    max_force: float  # output saturation [N]
    sample_time: float  # T_s [s]
    proportional_weight: float = 1.0  # set-point weight b on the proportional path
    derivative_weight: float = 0.0  # set-point weight c on the derivative path (0: on measurement)


@njit(cache=True)
def spool_pid_update(reference, measured, integral, derivative, previous_derivative_error, windup, gains):
    """One PID sample; returns (force, integral, derivative, derivative_error, windup).

    ``reference`` already includes the dither.  ``previous_derivative_error``
    is the previous sample's c r - y and ``windup`` its F - u (back-calculation
    term).  Callable from njit code (the emulator) and from Python.
    """
    ts = gains.sample_time
    error = reference - measured
    derivative_error = gains.derivative_weight * reference - measured
    integral = integral + gains.ki * ts * error + (ts / gains.tracking_time) * windup
    a = gains.derivative_filter / (gains.derivative_filter + ts)
    derivative = a * derivative + gains.kd / (gains.derivative_filter + ts) * (derivative_error
                                                                               - previous_derivative_error)
    u = gains.kp * (gains.proportional_weight * reference - measured) + integral + derivative
    force = u
    if force > gains.max_force:
        force = gains.max_force
    elif force < -gains.max_force:
        force = -gains.max_force
    return force, integral, derivative, derivative_error, force - u


def _pid_transfers(gains: SpoolPIDGains, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(C_r(z), C_y(z)) of :func:`spool_pid_update`: u = C_r r - C_y y (linear part)."""
    ts, tf = gains.sample_time, gains.derivative_filter
    zi = 1.0 / z
    integ = gains.ki * ts / (1.0 - zi)
    deriv = gains.kd * (1.0 - zi) / (tf + ts - tf * zi)
    c_r = gains.proportional_weight * gains.kp + integ + gains.derivative_weight * deriv
    c_y = gains.kp + integ + deriv
    return c_r, c_y


def spool_closed_loop_response(gains: SpoolPIDGains, spool: SpoolParameters,
                               frequency: np.ndarray) -> np.ndarray:
    """Complex closed-loop response y/r of the sampled loop at ``frequency`` [Hz].

    Spool without friction or saturation, discretised with a zero-order hold
    (the force is held between samples), under the discrete PID:
    y/r = C_r G / (1 + C_y G).
    """
    num, den = cont2discrete(([1.0], [spool.mass, spool.viscous_damping, spool.spring_stiffness]),
                             gains.sample_time, method="zoh")[:2]
    z = np.exp(1j * 2.0 * np.pi * np.asarray(frequency, dtype=float) * gains.sample_time)
    plant = np.polyval(np.ravel(num), z) / np.polyval(np.ravel(den), z)
    c_r, c_y = _pid_transfers(gains, z)
    return c_r * plant / (1.0 + c_y * plant)


def _bandwidth(gains: SpoolPIDGains, spool: SpoolParameters) -> float:
    """First frequency [Hz] where |y/r| falls below 1/sqrt(2) (log grid + bisection)."""
    nyq = 0.5 / gains.sample_time
    f = np.geomspace(0.1, 0.999 * nyq, 4000)
    mag = np.abs(spool_closed_loop_response(gains, spool, f))
    below = np.nonzero(mag < 1.0 / math.sqrt(2.0))[0]
    if below.size == 0:
        return nyq
    i = below[0]
    if i == 0:
        return f[0]
    return brentq(lambda q: abs(spool_closed_loop_response(gains, spool, np.array([q]))[0]) - 1.0 / math.sqrt(2.0),
                  f[i - 1], f[i])


def tune_spool_pid(spool: SpoolParameters = NOMINAL_SPOOL, bandwidth: float = 25.0, sample_time: float = 1e-3,
                   damping: float = 1.0 / math.sqrt(2.0), integral_ratio: float = 1.0,
                   derivative_cutoff: float = 200.0) -> SpoolPIDGains:
    """PID gains giving a closed-loop -3 dB bandwidth of ``bandwidth`` [Hz] (Ch. IV sec. 6: 25 Hz).

    Pole placement on the spool model m s^2 + c s + k (friction ignored):
    closed-loop poles at -alpha*w and at w with damping ``damping``, alpha =
    ``integral_ratio``; derivative filter T_f = 1/(2 pi derivative_cutoff);
    anti-windup tracking time T_t = sqrt(T_i T_d) (the usual choice), bounded
    below by the sample time.  The scale w is solved so that the sampled loop
    (:func:`spool_closed_loop_response`) reaches the bandwidth exactly.
    Set-point weights: b = K_i/(alpha w K_p) (cancels the real pole in y/r),
    c = 0 (derivative on the measurement).  With damping 1/sqrt(2) the
    continuous y/r is a Butterworth second order whose -3 dB point is w.
    """
    if bandwidth <= 0.0 or bandwidth >= 0.25 / sample_time:
        raise ParameterError(f"spool bandwidth {bandwidth} Hz not in (0, fs/4) for Ts = {sample_time} s")
    m, c, k = spool.mass, spool.viscous_damping, spool.spring_stiffness
    tf = 1.0 / (2.0 * math.pi * derivative_cutoff)

    def gains_for(w: float) -> SpoolPIDGains:
        a = integral_ratio
        kd = m * (a + 2.0 * damping) * w - c
        kp = m * (1.0 + 2.0 * damping * a) * w * w - k
        ki = m * a * w ** 3
        ti = kp / ki if kp > 0 else sample_time
        td = kd / kp if kp > 0 and kd > 0 else sample_time
        tt = max(math.sqrt(ti * td), sample_time)
        b = ki / (a * w * kp) if kp > 0 else 1.0
        return SpoolPIDGains(kp, ki, kd, tf, tt, spool.max_force, sample_time, b, 0.0)

    w_target = 2.0 * math.pi * bandwidth
    lo, hi = 0.2 * w_target, 3.0 * w_target
    try:
        w = brentq(lambda w: _bandwidth(gains_for(w), spool) - bandwidth, lo, hi, xtol=1e-6)
    except ValueError as exc:
        raise ParameterError(f"cannot reach a {bandwidth} Hz spool bandwidth with these spool parameters") from exc
    gains = gains_for(w)
    if gains.kp <= 0.0 or gains.kd < 0.0:
        raise ParameterError("spool pole placement gave a negative proportional or derivative gain")
    return gains


class SpoolPositionController:
    """PID spool-position controller with dither, called once per sample (Ch. IV sec. 6).

    ``step(t, reference, measured) -> coil force`` [N], with the spool
    reference and the measured spool position in metres.

    Dither: ``dither_amplitude * sin(2 pi dither_frequency t)`` is added to the
    *position reference* (defaults 0.65 mm, 100 Hz as in the text).  The
    amplitude is therefore that of the commanded dither, not of the spool
    motion: at 100 Hz, four times the 25 Hz loop bandwidth, the loop passes
    only |T(j 2 pi 100)| of it (about 0.15 with the default tuning and
    :data:`~pipeline.physics.valve.NOMINAL_SPOOL`, i.e. a spool motion of
    roughly 0.1 mm), which is why a 0.65 mm command on a +/-1 mm spool is not
    absurd.  What the dither does is keep an alternating coil force (through
    b K_p, about m w^2 A = 0.3 N here against 0.1 N of seal friction)
    on the spool so that it does not stick: the seal friction then acts like an
    averaged (viscous-like) drag and the spool follows small slow commands
    that would otherwise sit inside the stick band.  The 100 Hz ripple in the
    orifice area is filtered by the chamber volumes.

    The controller keeps its own sample clock: calls closer than
    ``sample_time`` after the previous update return the held force (so the
    emulator may call it at any rate).
    """

    def __init__(self, gains: SpoolPIDGains | None = None, *, spool: SpoolParameters = NOMINAL_SPOOL,
                 bandwidth: float = 25.0, sample_time: float = 1e-3,
                 dither_amplitude: float = 0.65e-3, dither_frequency: float = 100.0) -> None:
        self.gains = gains if gains is not None else tune_spool_pid(spool, bandwidth, sample_time)
        if dither_amplitude < 0.0 or dither_frequency < 0.0:
            raise ParameterError("dither amplitude and frequency must be non-negative")
        self.dither_amplitude = float(dither_amplitude)
        self.dither_frequency = float(dither_frequency)
        self.reset()

    def reset(self) -> None:
        """Clear the integrator, the derivative filter and the sample clock."""
        self._integral = 0.0
        self._derivative = 0.0
        self._derivative_error: float | None = None
        self._windup = 0.0
        self._force = 0.0
        self._next_time: float | None = None

    def dither(self, t: float) -> float:
        """Dither added to the reference at time ``t`` [m]."""
        return self.dither_amplitude * math.sin(2.0 * math.pi * self.dither_frequency * t)

    def step(self, t: float, reference: float, measured: float) -> float:
        """Coil force [N] for the spool reference and measured spool position [m] at time ``t`` [s]."""
        ts = self.gains.sample_time
        if self._next_time is not None and t < self._next_time - 1e-6 * ts:
            return self._force
        r = reference + self.dither(t)
        if self._derivative_error is None:  # no derivative kick on the first sample
            self._derivative_error = self.gains.derivative_weight * r - measured
        (self._force, self._integral, self._derivative, self._derivative_error,
         self._windup) = spool_pid_update(r, measured, self._integral, self._derivative,
                                          self._derivative_error, self._windup, self.gains)
        self._next_time = t + ts if self._next_time is None else self._next_time + ts
        if self._next_time <= t:  # the caller skipped samples: resynchronise the clock
            self._next_time = t + ts
        return self._force
