"""Numerical core shared by the observers: fused orifice law and exponential integrators.

Everything here is ``numba.njit`` and works on scalars, so the step kernels in
:mod:`pipeline.observe.energy` and :mod:`pipeline.observe.force_error` can run
per sample inside the emulator as well as over whole logs.

Orifice law
    :func:`port_flow` is the law of :func:`pipeline.physics.orifice.valve_chamber_mass_flow`
    (Ch. III eq. 3, Ch. IV eq. 7, choked branch as derived there) seen from one
    chamber connected to one port pressure ``p_port`` (supply/reservoir or exhaust).
    It returns the mass flow INTO the chamber and its first two derivatives with
    respect to the chamber pressure, from a single ``pow``: with
    ``q = r**(1/gamma)``, ``r^(2/gamma) - r^((gamma+1)/gamma) = q (q - r)``.
    The value is the same law as ``physics.orifice`` (tests check agreement to
    rounding: 1e-12 relative away from r = 1, where both forms lose digits to
    cancellation); the derivatives feed the integrators.

    Near ``p_chamber == p_port`` the flow behaves like ``sqrt(|p_port - p|)``
    (Bernoulli limit), so the derivative is unbounded.  The derivative is
    evaluated with ``q (q - r)`` floored at :data:`S_FLOOR` (a pressure gap of
    about 1e-13 of ``p_port``, i.e. sub-micropascal); the value is not altered.

Integrator (pure sample-and-hold inputs make each chamber ODE autonomous)
    Exponential Rosenbrock-Euler (ERE): ``P+ = P + h phi1(h J) f(P)`` with
    ``phi1(z) = (e^z - 1)/z`` and ``J = df/dP``.  It is exact for the linear
    part (the ``-gamma (dV/dt/V) P`` term and, in the force-error observer, the
    gain coupling), second order overall, and stable for any ``h J <= 0``.  Its
    local error for a scalar autonomous ODE is ``h^3 f'' f^2 / 6``, which sets
    the sub-step: one step per sample wherever that is below :data:`LOCAL_TOL`,
    otherwise shorter adaptive sub-steps (at least dt / :data:`MAX_SUBSTEPS`).
    Two places where a tangent at the start point misleads get a
    predictor-corrector instead (:func:`_secant_step`, error from the
    predictor/corrector difference): a step that travels more than a quarter
    of the way to the port pressure (the sqrt-like flow law: the tangent is
    unbounded at the port and would freeze the estimate there), and a step
    that crosses the choking pressure (the law is linear in P on the choked
    side).  If the whole increment left in a sample is below the tolerance, one
    step finishes it.  On typical 1 kHz logs this costs about 1.1 right-hand
    side evaluations plus 0.1 to 0.2 corrector steps per chamber and sample.

    numba caches compiled functions per file and does not notice when a
    function in another module that it calls changes: after editing this file,
    delete ``pipeline/observe/__pycache__`` (or set ``NUMBA_CACHE_DIR``) before
    timing or testing.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from numba import njit

#: Target local error per sub-step [Pa].
LOCAL_TOL = 1.0
#: Upper bound on sub-steps per log sample.
MAX_SUBSTEPS = 64
#: Floor of q (q - r) used only for the flow derivatives (see module docstring).
S_FLOOR = 1e-13
#: Smallest chamber volume the kernels accept [m^3]; below it the volume is floored.
VOLUME_FLOOR = 1e-9
#: Smallest pressure the kernels return [Pa] (keeps pow() well defined).
PRESSURE_FLOOR = 1.0


class OrificeConstants(NamedTuple):
    """Per-gas constants of the orifice law, precomputed once (see :func:`orifice_constants`)."""

    inv_gamma: float  # 1/gamma
    unchoked_factor: float  # sqrt(2 gamma / (gamma - 1))
    critical_ratio: float  # (2/(gamma+1))^(gamma/(gamma-1))
    psi_choked: float  # sqrt(gamma (2/(gamma+1))^((gamma+1)/(gamma-1)))
    inv_sqrt_rt: float  # 1/sqrt(R T)


@njit(cache=True)
def orifice_constants(gas_constant, temperature, gamma):
    """Constants of Ch. III eq. (3) for one gas (R [J/(kg K)], T [K], gamma)."""
    return OrificeConstants(
        1.0 / gamma,
        math.sqrt(2.0 * gamma / (gamma - 1.0)),
        (2.0 / (gamma + 1.0)) ** (gamma / (gamma - 1.0)),
        math.sqrt(gamma * (2.0 / (gamma + 1.0)) ** ((gamma + 1.0) / (gamma - 1.0))),
        1.0 / math.sqrt(gas_constant * temperature),
    )


@njit(cache=True)
def _psi_derivatives(r, oc):
    """Flow function Psi(r) and dPsi/dr, d2Psi/dr2 (r = p_down/p_up in [0, 1])."""
    if r <= oc.critical_ratio:
        return oc.psi_choked, 0.0, 0.0
    g = oc.inv_gamma
    q = r ** g
    s = q * (q - r)
    s_d = s if s > S_FLOOR else S_FLOOR
    root = math.sqrt(s_d)
    inv_root = 1.0 / root
    qg_r = q * g / r
    a = 2.0 * qg_r - (1.0 + g)
    s1 = q * a
    s2 = qg_r * a + 2.0 * (g - 1.0) * qg_r * qg_r / g
    k = oc.unchoked_factor
    psi = k * root if s > S_FLOOR else (k * math.sqrt(s) if s > 0.0 else 0.0)
    d1 = 0.5 * k * s1 * inv_root
    d2 = k * inv_root * (0.5 * s2 - 0.25 * s1 * s1 / s_d)
    return psi, d1, d2


@njit(cache=True)
def port_flow(p_chamber, p_port, effective_area, oc):
    """Mass flow into a chamber from a port [kg/s] and its derivatives d/dP, d2/dP2.

    ``effective_area`` is Cd * A [m^2] (>= 0).  Flow enters while the chamber is
    below the port pressure and leaves (negative) above it, as in
    :func:`pipeline.physics.orifice.orifice_mass_flow` with the same gas
    temperature for either direction.
    """
    if effective_area <= 0.0:
        return 0.0, 0.0, 0.0
    m = effective_area * oc.inv_sqrt_rt
    if p_chamber <= p_port:
        r = p_chamber / p_port
        psi, d1, d2 = _psi_derivatives(r, oc)
        return m * p_port * psi, m * d1, m * d2 / p_port
    r = p_port / p_chamber
    psi, d1, d2 = _psi_derivatives(r, oc)
    return -m * p_chamber * psi, -m * (psi - r * d1), -m * r * r * d2 / p_chamber


@njit(cache=True)
def phi1_step(jacobian, h):
    """h * phi1(h J) = (exp(h J) - 1)/J, with the series near h J = 0."""
    z = h * jacobian
    if abs(z) < 1e-8:
        return h * (1.0 + 0.5 * z)
    return math.expm1(z) / jacobian


@njit(cache=True)
def _heat(p, heat_term, heat_floor, heat_ramp):
    """Heat-loss part of the numerator and its derivative (ramped in above ``heat_floor``)."""
    if heat_term <= 0.0:
        return 0.0, 0.0
    z = (p - heat_floor) / heat_ramp
    if z >= 1.0:
        return heat_term, 0.0
    if z > 0.0:
        return heat_term * z, heat_term / heat_ramp
    return 0.0, 0.0


@njit(cache=True)
def chamber_rhs(p, volume, volume_rate, effective_area, p_port, oc, flow_gain, volume_gain,
                heat_term, heat_floor, heat_ramp):
    """Right-hand side of one chamber and its first two pressure derivatives.

    dP/dt = [flow_gain * mdot(P) - volume_gain * dV/dt * P - heat(P)] / V

    - pneumatic energy observer (Ch. III eq. 4): flow_gain = R T, volume_gain = 1;
    - adiabatic chamber (Ch. III eq. 2): flow_gain = gamma R T, volume_gain = gamma;
    - chemofluidic (Ch. IV eq. 22): flow_gain = (gamma - 1) h_products, volume_gain = gamma,
      heat = (gamma - 1) Q ramped in over ``heat_ramp`` Pa above ``heat_floor``.
    """
    mdot, dmdot, d2mdot = port_flow(p, p_port, effective_area, oc)
    q, dq = _heat(p, heat_term, heat_floor, heat_ramp)
    inv_v = 1.0 / volume
    f = (flow_gain * mdot - volume_gain * volume_rate * p - q) * inv_v
    jac = (flow_gain * dmdot - volume_gain * volume_rate - dq) * inv_v
    return f, jac, flow_gain * d2mdot * inv_v


@njit(cache=True)
def _secant_step(p, f0, j_tangent, h, volume, volume_rate, effective_area, p_port, oc, flow_gain, volume_gain,
                 heat_term, heat_floor, heat_ramp):
    """One predictor-corrector ERE step where the step travels as far as the chamber is from the port.

    Predictor: ERE with the tangent ``j_tangent``, or, where the step travels
    further than the chamber is from the port, with the flow slope taken at
    the travel |f| h from the port (a secant-sized slope: at the port itself
    the tangent is unbounded and would freeze the estimate).  Corrector: ERE with
    the secant slope between the start and the predicted end, which cannot
    step past the root of that secant (no overshoot of the equilibrium).
    Returns (corrected pressure, |corrected - predicted|).
    """
    gap = p - p_port
    travel = abs(f0) * h
    j0 = j_tangent
    if travel > abs(gap):
        side = 1.0 if gap > 0.0 else -1.0
        if gap == 0.0 and f0 < 0.0:
            side = -1.0
        _, dmdot, _ = port_flow(p_port + side * travel, p_port, effective_area, oc)
        _, dq = _heat(p, heat_term, heat_floor, heat_ramp)
        j0 = (flow_gain * dmdot - volume_gain * volume_rate - dq) / volume
    p1 = p + f0 * phi1_step(j0, h)
    if p1 < PRESSURE_FLOOR:
        p1 = PRESSURE_FLOOR
    f1, _, _ = chamber_rhs(p1, volume, volume_rate, effective_area, p_port, oc, flow_gain, volume_gain,
                           heat_term, heat_floor, heat_ramp)
    js = (f1 - f0) / (p1 - p) if p1 != p else j0
    pc = p + f0 * phi1_step(js, h)
    if pc < PRESSURE_FLOOR:
        pc = PRESSURE_FLOOR
    return pc, abs(pc - p1)


@njit(cache=True)
def advance_chamber(p, volume, volume_rate, effective_area, p_port, oc, flow_gain, volume_gain,
                    heat_term, heat_floor, heat_ramp, dt):
    """Advance one chamber pressure over ``dt`` with held inputs (adaptive ERE, see module doc).

    Per sub-step: if the whole remaining increment is below :data:`LOCAL_TOL`,
    or the step travels less than a quarter of the distance to the port
    pressure (the linearisation holds), one ERE step with the tangent slope
    and the a-priori error h^3 |f''| f^2 / 6; otherwise the predictor-corrector
    of :func:`_secant_step` with its a-posteriori error.  Sub-steps shrink
    until the error is below :data:`LOCAL_TOL` or reach dt / :data:`MAX_SUBSTEPS`.
    """
    t_left = dt
    h_min = dt / MAX_SUBSTEPS
    h = dt
    for _ in range(4 * MAX_SUBSTEPS):
        if h > t_left:
            h = t_left
        f, jac, f2 = chamber_rhs(p, volume, volume_rate, effective_area, p_port, oc, flow_gain,
                                 volume_gain, heat_term, heat_floor, heat_ramp)
        hard = False
        if abs(f) * t_left <= LOCAL_TOL:
            h = t_left
            p = p + f * phi1_step(jac, h)
        else:
            hard = effective_area > 0.0 and abs(f) * h > 0.25 * abs(p - p_port)
            if not hard:
                err = abs(f2) * f * f * h * h * h / 6.0
                if err > LOCAL_TOL and h > h_min:
                    h = max(0.9 * h * (LOCAL_TOL / err) ** (1.0 / 3.0), h_min)
                dp = f * phi1_step(jac, h)
                if effective_area > 0.0:
                    # The law is linear in P while choked: a step across the choking
                    # pressure would carry that slope past the kink.
                    p_cr = oc.critical_ratio * p_port if p <= p_port else p_port / oc.critical_ratio
                    hard = (p - p_cr) * (p + dp - p_cr) < 0.0
            if not hard:
                p = p + dp
        if hard:
            while True:
                pc, err = _secant_step(p, f, jac, h, volume, volume_rate, effective_area, p_port, oc,
                                       flow_gain, volume_gain, heat_term, heat_floor, heat_ramp)
                if err <= LOCAL_TOL or h <= h_min:
                    break
                h = max(h * max(0.2, 0.9 * math.sqrt(LOCAL_TOL / err)), h_min)
            p = pc
        if p < PRESSURE_FLOOR:
            p = PRESSURE_FLOOR
        t_left -= h
        if t_left <= 1e-12 * dt:
            return p
        h = 2.0 * h  # let the step grow back after a hard stretch
    f, jac, _ = chamber_rhs(p, volume, volume_rate, effective_area, p_port, oc, flow_gain, volume_gain,
                            heat_term, heat_floor, heat_ramp)
    p = p + f * phi1_step(jac, t_left)
    return p if p > PRESSURE_FLOOR else PRESSURE_FLOOR


@njit(cache=True)
def phi1_times_2x2(a11, a12, a21, a22, b1, b2):
    """phi1(A) b for a 2x2 matrix A, by scaling and squaring of exp([[A, b], [0, 0]]).

    exp([[A, b], [0, 0]]) = [[exp(A), phi1(A) b], [0, 1]]; squaring
    [[E, w], [0, 1]] gives [[E E, E w + w], [0, 1]].  Taylor degree 12 after
    scaling to a norm below 0.5 (truncation below 1e-14 relative).
    """
    norm = max(abs(a11) + abs(a12), abs(a21) + abs(a22))
    s = 0
    while norm > 0.5 and s < 200:
        norm *= 0.5
        s += 1
    scale = 0.5 ** s
    a11 *= scale
    a12 *= scale
    a21 *= scale
    a22 *= scale
    b1 *= scale
    b2 *= scale
    # E = sum A^k/k!, w = sum A^k b/(k+1)!
    e11, e12, e21, e22 = 1.0, 0.0, 0.0, 1.0
    t11, t12, t21, t22 = 1.0, 0.0, 0.0, 1.0
    w1, w2 = b1, b2
    u1, u2 = b1, b2
    for k in range(1, 13):
        n11 = (t11 * a11 + t12 * a21) / k
        n12 = (t11 * a12 + t12 * a22) / k
        n21 = (t21 * a11 + t22 * a21) / k
        n22 = (t21 * a12 + t22 * a22) / k
        t11, t12, t21, t22 = n11, n12, n21, n22
        e11 += t11
        e12 += t12
        e21 += t21
        e22 += t22
        v1 = (a11 * u1 + a12 * u2) / (k + 1)
        v2 = (a21 * u1 + a22 * u2) / (k + 1)
        u1, u2 = v1, v2
        w1 += u1
        w2 += u2
    for _ in range(s):
        n1 = e11 * w1 + e12 * w2 + w1
        n2 = e21 * w1 + e22 * w2 + w2
        w1, w2 = n1, n2
        n11 = e11 * e11 + e12 * e21
        n12 = e11 * e12 + e12 * e22
        n21 = e21 * e11 + e22 * e21
        n22 = e21 * e12 + e22 * e22
        e11, e12, e21, e22 = n11, n12, n21, n22
    return w1, w2
