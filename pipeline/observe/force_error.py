"""Force-error based pressure observer, Ch. III sec. 3.2, eqs. (10) to (18).

Observer (eq. 10, adiabatic chamber law of eq. 2 plus a force-error correction):

    dPhat_a/dt = gamma R T mdot_hat_a / V_a - gamma (dV_a/dt / V_a) Phat_a + k1 dF
    dPhat_b/dt = gamma R T mdot_hat_b / V_b - gamma (dV_b/dt / V_b) Phat_b + k2 dF
    dF = F_p - (Phat_a A_a - Phat_b A_b),   F_p = M a + B v + F_c sgn(v) + P_atm A_r

F_p is the pressure force that the load equation (eq. 1, M a + B v + F_c =
P_a A_a - P_b A_b - P_atm A_r) requires for the measured acceleration and
velocity.  The text's rearrangement under eq. (11) writes "- P_atm A_r" on the
motion side; solving eq. (1) gives "+ P_atm A_r" (used here, and consistent
with :func:`pipeline.physics.load.pneumatic_force`).

Gains (derived here from eqs. 15 to 18).  With the errors P~ = P - Phat,

    dV/dt = flow terms - [alpha P~_a^2 + beta P~_b^2 - c P~_a P~_b],
    alpha = gamma dV_a/dt / V_a + k1 A_a,   beta = gamma dV_b/dt / V_b - k2 A_b,
    c = k1 A_b - k2 A_a,

which is eq. (16) as printed (its second bracket's sign is right: the "- k2"
of eq. 15 times "- P~_b A_b" gives "+ k2 A_b P~_b^2").  Write a0 = gamma
dV_a/dt / V_a, b0 = gamma dV_b/dt / V_b, rho = A_b/A_a, u = rho alpha,
w = beta / rho and s0 = rho a0 + b0 / rho = gamma v (A_b/V_a - A_a/V_b).  Then
c = u + w - s0 and eq. (18), c^2 = 4 alpha beta = 4 u w, is
(sqrt(u) -+ sqrt(w))^2 = s0: real non-negative alpha, beta exist iff s0 >= 0,
i.e. V_a <= V_b A_b/A_a for v > 0 and V_a >= V_b A_b/A_a for v < 0 -- exactly
the text's first branches.  The family with the text's sign c = -2 sqrt(alpha
beta) is sqrt(u) = theta sqrt(s0), sqrt(w) = (1 - theta) sqrt(s0), theta in
[0, 1], and the gains follow as k1 = (alpha - a0)/A_a, k2 = (b0 - beta)/A_b.
The text's gains are the end points: theta = 1 (beta = 0: k1 = gamma dV_b/dt
A_a/(V_b A_b^2), k2 = gamma dV_b/dt/(V_b A_b)) for Case I, theta = 0 (alpha =
0: k1 = -gamma dV_a/dt/(V_a A_a), k2 = -gamma dV_a/dt A_b/(V_a A_a^2)) for
Case II.  Its second branches (s0 < 0) use the other end point; the printed
k2 of Case I's second branch lacks the dot on V_a and Case II's second branch
lacks the dots on V_b (typos; the dotted forms are the ones that satisfy
eq. 18).  Along the unobservable direction dF = 0 (P~_a A_a = P~_b A_b) the
bracket equals A_a A_b s0 whatever the gains, so for s0 < 0 *no* gains make
it non-negative: the text's "negative definite for sufficiently high
velocities" does not follow; there only the flow terms help.  Also, c = -2
sqrt(alpha beta) makes the bracket a perfect square, i.e. negative
semi-definite, not definite.  Case III (v = 0) gives k1 = k2 = 0 by the same
formulas.

Gain magnitudes and bound.  As numbers the gains are large (1e4 to 1e5
Pa/(N s) on the Festo axis), but what sets the stiffness is the correction
rate max(|k1|, |k2|) max(A_a, A_b) [1/s].  With the text's case analysis it
stays of the order of gamma |v| A / V of the *larger* chamber (the chamber
whose term is cancelled is the one whose volume the branch condition bounds
from below): over the whole stroke at most 20 1/s per m/s of piston speed
on festo_slt20 and 28 1/s per m/s on ch4_centralized.  Other members of the family can be stiffer,
e.g. theta = 0 with v > 0 near x = 0 gives k1 = -gamma v / V_a, a rate of
gamma v A_a / V_a (130 1/s at 1 m/s 1 mm from the end).  The integrator is
exact on this linear term, so no bound is needed for stability; the bound
limits how much sensor noise (acceleration, velocity) the correction injects
near the end stops.  Above ``gain_rate_limit`` [1/s] both gains are scaled by
the same factor; there eq. (18) no longer holds and the observer moves towards
the uncorrected model observer (k = 0).  The default
(:data:`DEFAULT_GAIN_RATE_LIMIT`, 2000 1/s) therefore never binds for the
text's gains on these rigs; it guards the other members of the family and
rigs with tiny dead volumes.

Input convention and integration as in :mod:`pipeline.observe.energy`
(sample-and-hold, volume at the interval midpoint; acceleration held too),
with the 2x2 exponential Rosenbrock-Euler of :mod:`pipeline.observe._ode`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..errors import BadInputError
from ..physics.params import ChemofluidicRig, PneumaticRig
from . import _inputs
from ._ode import (LOCAL_TOL, MAX_SUBSTEPS, PRESSURE_FLOOR, _heat, chamber_rhs, orifice_constants,
                   phi1_times_2x2, port_flow)
from .energy import HEAT_LOSS_RAMP, chemofluidic_observer_constants, held_volumes

#: Default bound on the correction rate max(|k1|, |k2|) max(A_a, A_b) [1/s].
DEFAULT_GAIN_RATE_LIMIT = 2000.0


@njit(cache=True)
def _phi1_2x2(a11, a12, a21, a22, b1, b2):
    """phi1(A) b for the 2x2 matrix A (same result as :func:`pipeline.observe._ode.phi1_times_2x2`
    to ~1e-15 relative, cheaper).

    Where ||A||_inf <= 0.5 (almost every sub-step at 1 kHz) only the vector
    series w = sum A^k b/(k+1)! is needed, summed until the term is below
    1e-17 of the sum (at most 16 terms); elsewhere the scaling-and-squaring
    routine of :mod:`._ode`.  Deterministic (no fastmath).
    """
    norm = max(abs(a11) + abs(a12), abs(a21) + abs(a22))
    if norm > 0.5:
        return phi1_times_2x2(a11, a12, a21, a22, b1, b2)
    w1, w2 = b1, b2
    u1, u2 = b1, b2
    for k in range(1, 17):
        c = 1.0 / (k + 1)
        v1 = (a11 * u1 + a12 * u2) * c
        v2 = (a21 * u1 + a22 * u2) * c
        u1, u2 = v1, v2
        w1 += u1
        w2 += u2
        if abs(u1) + abs(u2) <= 1e-17 * (abs(w1) + abs(w2)):
            break
    return w1, w2


@njit(cache=True)
def force_error_gains(va, vb, va_dot, vb_dot, area_a, area_b, gamma, split=-1.0):
    """Observer gains (k1, k2) [Pa/(N s)] of Ch. III eq. (10), from eq. (18) (module docstring).

    ``va``, ``vb`` [m^3], their rates [m^3/s], piston areas [m^2], gamma.
    ``split`` < 0 selects the text's case analysis (Case I v > 0: beta = 0 if
    s0 >= 0 else alpha = 0; Case II v < 0: alpha = 0 if s0 >= 0 else beta = 0;
    Case III v = 0: zero gains); ``split`` = theta in [0, 1] picks that member
    of the eq. (18) family where s0 >= 0 (theta = 0.5: both alpha and beta > 0)
    and the text's choice elsewhere.
    """
    a0 = gamma * va_dot / va
    b0 = gamma * vb_dot / vb
    rho = area_b / area_a
    s0 = rho * a0 + b0 / rho
    if s0 >= 0.0 and 0.0 <= split <= 1.0:
        theta = split
    elif va_dot >= 0.0:
        theta = 1.0 if s0 >= 0.0 else 0.0
    else:
        theta = 0.0 if s0 >= 0.0 else 1.0
    u = theta * theta * s0
    w = (1.0 - theta) * (1.0 - theta) * s0
    alpha = u / rho
    beta = w * rho
    return (alpha - a0) / area_a, (b0 - beta) / area_b


@njit(cache=True)
def pressure_force_from_motion(velocity, acceleration, atmospheric_pressure, cylinder, load):
    """P_a A_a - P_b A_b [N] that Ch. III eq. (1) requires: M a + B v + F_c sgn(v) + P_atm A_r."""
    sgn = 1.0 if velocity > 0.0 else (-1.0 if velocity < 0.0 else 0.0)
    return (load.mass * acceleration + load.viscous_friction * velocity + load.coulomb_friction * sgn
            + atmospheric_pressure * cylinder.rod_area)


@njit(cache=True)
def bounded_gains(va, vb, va_dot, vb_dot, area_a, area_b, gamma, rate_limit, split):
    """:func:`force_error_gains` scaled down so the correction rate stays below ``rate_limit`` [1/s]."""
    k1, k2 = force_error_gains(va, vb, va_dot, vb_dot, area_a, area_b, gamma, split)
    rate = max(abs(k1), abs(k2)) * max(area_a, area_b)
    if rate > rate_limit:
        s = rate_limit / rate
        k1 *= s
        k2 *= s
    return k1, k2


@njit(cache=True)
def _pair_rhs(pa, pb, va, vb, dva, dvb, eff, port_a, port_b, oc, grt, gamma, qh, qf, qr, k1, k2, force, aa, ab):
    """f, Jacobian and d2f_i/dP_i^2 of the two coupled observer chambers."""
    na, ja, f2a = chamber_rhs(pa, va, dva, eff, port_a, oc, grt, gamma, qh, qf, qr)
    nb, jb, f2b = chamber_rhs(pb, vb, dvb, eff, port_b, oc, grt, gamma, qh, qf, qr)
    df = force - (aa * pa - ab * pb)
    return (na + k1 * df, nb + k2 * df, ja - k1 * aa, k1 * ab, -k2 * aa, jb + k2 * ab, f2a, f2b)


@njit(cache=True)
def _flow_slope(p, f_i, j_own, h, va, dv, eff, port, oc, grt, gamma, qh, qf, qr):
    """Chamber-own slope for the predictor: the tangent ``j_own``, or taken |f| h from the port
    when the step travels further than that (see :func:`pipeline.observe._ode._secant_step`)."""
    gap = p - port
    travel = abs(f_i) * h
    if travel <= abs(gap):
        return j_own
    side = 1.0 if gap > 0.0 else -1.0
    if gap == 0.0 and f_i < 0.0:
        side = -1.0
    _, dm, _ = port_flow(port + side * travel, port, eff, oc)
    _, dq = _heat(p, qh, qf, qr)
    return (grt * dm - gamma * dv - dq) / va


@njit(cache=True)
def _advance_pair(pa, pb, va, vb, dva, dvb, eff, port_a, port_b, oc, grt, gamma, qh, qf, qr, k1, k2, force, aa, ab, dt):
    """Advance both estimates over dt (2x2 version of :func:`pipeline.observe._ode.advance_chamber`)."""
    t_left = dt
    h_min = dt / MAX_SUBSTEPS
    h = dt
    for _ in range(4 * MAX_SUBSTEPS):
        if h > t_left:
            h = t_left
        fa, fb, j11, j12, j21, j22, f2a, f2b = _pair_rhs(pa, pb, va, vb, dva, dvb, eff, port_a, port_b,
                                                          oc, grt, gamma, qh, qf, qr, k1, k2, force, aa, ab)
        fmax = max(abs(fa), abs(fb))
        hard = False
        if fmax * t_left <= LOCAL_TOL:
            h = t_left
            da, db = _phi1_2x2(h * j11, h * j12, h * j21, h * j22, h * fa, h * fb)
        else:
            hard = eff > 0.0 and (abs(fa) * h > 0.25 * abs(pa - port_a) or abs(fb) * h > 0.25 * abs(pb - port_b))
            if not hard:
                err = max(abs(f2a) * fa * fa, abs(f2b) * fb * fb) * h * h * h / 6.0
                if err > LOCAL_TOL and h > h_min:
                    h = max(0.9 * h * (LOCAL_TOL / err) ** (1.0 / 3.0), h_min)
                da, db = _phi1_2x2(h * j11, h * j12, h * j21, h * j22, h * fa, h * fb)
                if eff > 0.0:
                    pca = oc.critical_ratio * port_a if pa <= port_a else port_a / oc.critical_ratio
                    pcb = oc.critical_ratio * port_b if pb <= port_b else port_b / oc.critical_ratio
                    hard = (pa - pca) * (pa + da - pca) < 0.0 or (pb - pcb) * (pb + db - pcb) < 0.0
        if hard:
            while True:
                sa = _flow_slope(pa, fa, j11 + k1 * aa, h, va, dva, eff, port_a, oc, grt, gamma, qh, qf, qr)
                sb = _flow_slope(pb, fb, j22 - k2 * ab, h, vb, dvb, eff, port_b, oc, grt, gamma, qh, qf, qr)
                pa1, pb1 = _phi1_2x2(h * (sa - k1 * aa), h * j12, h * j21, h * (sb + k2 * ab), h * fa, h * fb)
                pa1 = max(pa + pa1, PRESSURE_FLOOR)
                pb1 = max(pb + pb1, PRESSURE_FLOOR)
                na0, _, _ = chamber_rhs(pa, va, dva, eff, port_a, oc, grt, gamma, qh, qf, qr)
                nb0, _, _ = chamber_rhs(pb, vb, dvb, eff, port_b, oc, grt, gamma, qh, qf, qr)
                na1, _, _ = chamber_rhs(pa1, va, dva, eff, port_a, oc, grt, gamma, qh, qf, qr)
                nb1, _, _ = chamber_rhs(pb1, vb, dvb, eff, port_b, oc, grt, gamma, qh, qf, qr)
                if pa1 != pa:
                    sa = (na1 - na0) / (pa1 - pa)
                if pb1 != pb:
                    sb = (nb1 - nb0) / (pb1 - pb)
                da, db = _phi1_2x2(h * (sa - k1 * aa), h * j12, h * j21, h * (sb + k2 * ab), h * fa, h * fb)
                err = max(abs(pa + da - pa1), abs(pb + db - pb1))
                if err <= LOCAL_TOL or h <= h_min:
                    break
                h = max(h * max(0.2, 0.9 * math.sqrt(LOCAL_TOL / err)), h_min)
        pa = max(pa + da, PRESSURE_FLOOR)
        pb = max(pb + db, PRESSURE_FLOOR)
        t_left -= h
        if t_left <= 1e-12 * dt:
            return pa, pb
        h = 2.0 * h
    fa, fb, j11, j12, j21, j22, _, _ = _pair_rhs(pa, pb, va, vb, dva, dvb, eff, port_a, port_b, oc, grt,
                                                  gamma, qh, qf, qr, k1, k2, force, aa, ab)
    da, db = _phi1_2x2(t_left * j11, t_left * j12, t_left * j21, t_left * j22, t_left * fa, t_left * fb)
    return max(pa + da, PRESSURE_FLOOR), max(pb + db, PRESSURE_FLOOR)


@njit(cache=True)
def _force_error_step(pa, pb, x, v, accel, area, ps, dt, cylinder, load, cd, p_atm, oc, grt, gamma,
                      qh, qf, qr, rate_limit, split):
    va, vb, dva, dvb = held_volumes(x, v, dt, cylinder)
    k1, k2 = bounded_gains(va, vb, dva, dvb, cylinder.area_a, cylinder.area_b, gamma, rate_limit, split)
    force = pressure_force_from_motion(v, accel, p_atm, cylinder, load)
    if area > 0.0:
        port_a, port_b, eff = ps, p_atm, cd * area
    else:
        port_a, port_b, eff = p_atm, ps, -cd * area
    return _advance_pair(pa, pb, va, vb, dva, dvb, eff, port_a, port_b, oc, grt, gamma, qh, qf, qr, k1, k2, force,
                         cylinder.area_a, cylinder.area_b, dt)


@njit(cache=True)
def force_error_step_pneumatic(pa, pb, x, v, accel, area, ps, dt, rig,
                               gain_rate_limit=DEFAULT_GAIN_RATE_LIMIT, gain_split=-1.0):
    """Advance the force-error observer (Ch. III eq. 10) by one sample.

    Inputs as :func:`pipeline.observe.energy.energy_step_pneumatic` plus the
    measured acceleration ``accel`` [m/s^2]; gamma is the rig gas's (adiabatic
    chamber law).  Returns (pa, pb) at t_k+1.
    """
    gas = rig.gas
    oc = orifice_constants(gas.gas_constant, gas.temperature, gas.gamma)
    return _force_error_step(pa, pb, x, v, accel, area, ps, dt, rig.cylinder, rig.load,
                             rig.valve.discharge_coefficient, rig.atmospheric_pressure, oc,
                             gas.gamma * gas.gas_constant * gas.temperature, gas.gamma, 0.0, 0.0, 1.0,
                             gain_rate_limit, gain_split)


@njit(cache=True)
def _run(time, x, v, acc, area, ps, pa0, pb0, cylinder, load, cd, p_atm, oc, grt, gamma, qh, qf, qr, rate_limit, split):
    n = time.size
    pa = np.empty(n)
    pb = np.empty(n)
    pa[0] = pa0
    pb[0] = pb0
    scalar_ps = ps.size == 1
    for k in range(n - 1):
        p_s = ps[0] if scalar_ps else ps[k]
        pa[k + 1], pb[k + 1] = _force_error_step(pa[k], pb[k], x[k], v[k], acc[k], area[k], p_s,
                                                 time[k + 1] - time[k], cylinder, load, cd, p_atm, oc,
                                                 grt, gamma, qh, qf, qr, rate_limit, split)
    return pa, pb


def force_error_observer_pneumatic(time, position, velocity, acceleration, valve_area, supply_pressure,
                                   rig: PneumaticRig, initial_pressure=None,
                                   gain_rate_limit: float = DEFAULT_GAIN_RATE_LIMIT,
                                   gain_split: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Estimated chamber pressures (pa_hat, pb_hat) [Pa] over a log, Ch. III eqs. (10) to (18).

    Arguments as :func:`pipeline.observe.energy.energy_observer_pneumatic`
    plus ``acceleration`` [m/s^2] per sample.  ``gain_rate_limit`` [1/s] bounds
    the correction (module docstring; ``numpy.inf`` for the unbounded gains),
    ``gain_split`` (None = the text's case analysis, or theta in [0, 1]) picks
    the member of the eq. (18) family, see :func:`force_error_gains`.
    """
    t, x, v, a, ps, pa0, pb0 = _inputs.servo_inputs(rig, "force_error_observer_pneumatic", time, position, velocity, valve_area,
                                                    supply_pressure, initial_pressure)
    n = t.size
    acc = _inputs.channel(acceleration, "acceleration", n)
    limit = float(gain_rate_limit)
    if not limit > 0.0:
        raise BadInputError(f"gain_rate_limit must be > 0 1/s, got {gain_rate_limit!r}")
    if gain_split is None:
        split = -1.0
    else:
        split = float(gain_split)
        if not 0.0 <= split <= 1.0:
            raise BadInputError(f"gain_split must be None or in [0, 1], got {gain_split!r}")
    gas = rig.gas
    oc = orifice_constants(gas.gas_constant, gas.temperature, gas.gamma)
    return _run(t, x, v, acc, a, ps, pa0, pb0, rig.cylinder, rig.load, rig.valve.discharge_coefficient,
                rig.atmospheric_pressure, oc, gas.gamma * gas.gas_constant * gas.temperature, gas.gamma, 0.0, 0.0, 1.0,
                limit, split)


def _gain_options(gain_rate_limit, gain_split) -> tuple[float, float]:
    limit = float(gain_rate_limit)
    if not limit > 0.0:
        raise BadInputError(f"gain_rate_limit must be > 0 1/s, got {gain_rate_limit!r}")
    if gain_split is None:
        return limit, -1.0
    split = float(gain_split)
    if not 0.0 <= split <= 1.0:
        raise BadInputError(f"gain_split must be None or in [0, 1], got {gain_split!r}")
    return limit, split


@njit(cache=True)
def force_error_step_chemofluidic(pa, pb, x, v, accel, area, pr, dt, rig, specific_enthalpy, heat_loss_rate,
                                  gain_rate_limit=DEFAULT_GAIN_RATE_LIMIT, gain_split=-1.0):
    """Advance the chemofluidic force-error observer by one sample (see
    :func:`force_error_observer_chemofluidic`); arguments as
    :func:`pipeline.observe.energy.energy_step_chemofluidic` plus ``accel`` [m/s^2]."""
    gas = rig.products.gas
    oc = orifice_constants(gas.gas_constant, gas.temperature, gas.gamma)
    return _force_error_step(pa, pb, x, v, accel, area, pr, dt, rig.cylinder, rig.load,
                             rig.valve.discharge_coefficient, rig.atmospheric_pressure, oc,
                             (gas.gamma - 1.0) * specific_enthalpy, gas.gamma,
                             (gas.gamma - 1.0) * heat_loss_rate, rig.atmospheric_pressure, HEAT_LOSS_RAMP,
                             gain_rate_limit, gain_split)


def force_error_observer_chemofluidic(time, position, velocity, acceleration, valve_area, reservoir_pressure,
                                      rig: ChemofluidicRig, initial_pressure=None,
                                      gain_rate_limit: float = DEFAULT_GAIN_RATE_LIMIT,
                                      gain_split: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Estimated chamber pressures (pa_hat, pb_hat) [Pa] of a chemofluidic log: Ch. IV eq. (22) plus
    the force-error correction of Ch. III eq. (10).

        dPhat_i/dt = [(gamma - 1) (h_p mdot_hat_i - Q) - gamma dV_i/dt Phat_i] / V_i + k_i dF

    The chamber part is exactly the chemofluidic energy observer's
    (:mod:`pipeline.observe.energy`: product enthalpy h_p and heat loss Q from
    :func:`~pipeline.observe.energy.chemofluidic_observer_constants`, Q ramped
    in above atmospheric, valve flow between the measured reservoir pressure
    and atmosphere at the products' gas properties).  The correction k_i dF,
    dF = M a + B v + F_c sgn(v) + P_atm A_r - (Phat_a A_a - Phat_b A_b), is the
    pneumatic one.  Gains: the derivation of eqs. (15) to (18) only involves the
    -gamma (dV/dt / V) P~ part of the error dynamics, which eq. (22) shares
    with eq. (2) (the enthalpy and heat terms are flow/forcing terms like the
    pneumatic mdot), so the same family applies with gamma = rig.products.gas.gamma
    (an extension; the dissertation uses only the energy observer on the
    chemofluidic axis).  Arguments as :func:`force_error_observer_pneumatic`
    with the measured ``reservoir_pressure`` [Pa abs] as the supply.
    """
    _inputs.check_rig(rig, ChemofluidicRig, "force_error_observer_chemofluidic")
    t = _inputs.time_axis(time)
    n = t.size
    x = _inputs.channel(position, "position", n)
    v = _inputs.channel(velocity, "velocity", n)
    acc = _inputs.channel(acceleration, "acceleration", n)
    a = _inputs.channel(valve_area, "valve_area", n)
    pr = _inputs.pressure_channel(reservoir_pressure, "reservoir_pressure", n)
    pa0, pb0 = _inputs.initial_pressures(initial_pressure, rig.atmospheric_pressure)
    limit, split = _gain_options(gain_rate_limit, gain_split)
    h, q = chemofluidic_observer_constants(rig)
    gas = rig.products.gas
    oc = orifice_constants(gas.gas_constant, gas.temperature, gas.gamma)
    return _run(t, x, v, acc, a, pr, pa0, pb0, rig.cylinder, rig.load, rig.valve.discharge_coefficient,
                rig.atmospheric_pressure, oc, (gas.gamma - 1.0) * h, gas.gamma, (gas.gamma - 1.0) * q,
                rig.atmospheric_pressure, HEAT_LOSS_RAMP, limit, split)


def measured_force_acceleration(acceleration, load_force, mass: float):
    """The acceleration that makes eq. (10)'s F_p include a measured external load (the ``force`` channel).

    With a load cell on the rod measuring F_load (+ toward +x), eq. (1) reads
    M a + B v + F_c sgn(v) = P_a A_a - P_b A_b - P_atm A_r + F_load, so the pressure
    force the motion requires is F_p - F_load.  F_p is linear in a, so the
    measured-force variant of the observer is the same observer fed
    a - F_load / M.  Samples without a force reading (NaN) keep ``a``.
    """
    a = np.asarray(acceleration, dtype=float)
    f = np.asarray(load_force, dtype=float)
    return np.where(np.isfinite(f), a - f / float(mass), a)

