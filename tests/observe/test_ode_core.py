"""The numerical core of the observers: fused orifice law, phi1 and the chamber integrator."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from pipeline.observe._ode import (advance_chamber, orifice_constants, phi1_step, phi1_times_2x2,
                                   port_flow)
from pipeline.physics.orifice import valve_chamber_mass_flow

R, T, GAMMA = 287.05, 293.15, 1.4
PS, PATM, CDA = 721325.0, 101325.0, 1.4e-6


def _lib_flow(signed_area, p):
    return valve_chamber_mass_flow(signed_area, 1.0, p, PS, PATM, T, R, GAMMA)


@pytest.mark.parametrize("gamma", [1.4, 1.327, 1.0001 + 0.3])
def test_port_flow_is_the_orifice_law_of_physics(gamma):
    """Value equals physics.orifice.valve_chamber_mass_flow: charging, discharging, reversed, choked.

    To rounding: 1e-12 relative, plus the cancellation both forms suffer in
    r^(2/g) - r^((g+1)/g) as r -> 1 (relative 1e-15 / (1 - r)).
    """
    oc = orifice_constants(R, T, gamma)
    for p in np.concatenate([np.linspace(2e4, 1.2e6, 4001), [PS, PATM, PS * (1 - 1e-9), PATM * (1 + 1e-9)]]):
        for port, signed in ((PS, CDA), (PATM, -CDA)):
            lib = valve_chamber_mass_flow(signed, 1.0, p, PS, PATM, T, R, gamma)
            got = port_flow(p, port, CDA, oc)[0]
            r = min(p, port) / max(p, port)
            rel = 1e-12 + (1e-15 / (1.0 - r) if r < 1.0 else 0.0)
            assert got == pytest.approx(lib, rel=rel, abs=1e-18)


def test_port_flow_derivatives_match_finite_differences():
    oc = orifice_constants(R, T, GAMMA)
    # Points away from the port pressure and from the choking kink.
    for port in (PS, PATM):
        for p in np.concatenate([np.linspace(0.55 * port, 0.99 * port, 23), np.linspace(1.01 * port, 1.8 * port, 23)]):
            if abs(p / port - oc.critical_ratio) < 0.02 or abs(port / p - oc.critical_ratio) < 0.02:
                continue
            h = 1e-4 * abs(p - port)
            m, dm, d2m = port_flow(p, port, CDA, oc)
            mp, dmp, _ = port_flow(p + h, port, CDA, oc)
            mm, dmm, _ = port_flow(p - h, port, CDA, oc)
            assert dm == pytest.approx((mp - mm) / (2 * h), rel=1e-6)
            assert d2m == pytest.approx((dmp - dmm) / (2 * h), rel=1e-5, abs=1e-22)
            assert dm < 0.0  # more chamber pressure, less inflow / more outflow: the observer's feedback


def test_port_flow_bernoulli_limit_and_choked_slope():
    """Near the port pressure mdot -> Cd A sqrt(2 rho dp) (incompressible); choked inflow has zero slope."""
    oc = orifice_constants(R, T, GAMMA)
    dp = 1.0  # Pa
    m = port_flow(PS - dp, PS, CDA, oc)[0]
    rho = PS / (R * T)
    assert m == pytest.approx(CDA * math.sqrt(2 * rho * dp), rel=1e-5)
    m, dm, d2m = port_flow(0.3 * PS, PS, CDA, oc)
    assert dm == 0.0 and d2m == 0.0
    assert m == pytest.approx(_lib_flow(CDA, 0.3 * PS))


def test_phi1_scalar_and_2x2_against_scipy_expm():
    for j in (-1e4, -3.0, -1e-12, 0.0, 1e-9, 2.5):
        h = 1e-3
        want = h if j == 0.0 else math.expm1(h * j) / j
        assert phi1_step(j, h) == pytest.approx(want, rel=1e-12)
    rng = np.random.default_rng(1)
    for scale in (1e-6, 0.3, 5.0, 80.0, 3e4):
        a = rng.normal(size=(2, 2)) * scale
        a[0, 0] -= abs(scale)  # keep exp(A) representable for the large cases
        a[1, 1] -= abs(scale)
        b = rng.normal(size=2)
        m = np.zeros((3, 3))
        m[:2, :2] = a
        m[:2, 2] = b
        want = expm(m)[:2, 2]
        got = phi1_times_2x2(a[0, 0], a[0, 1], a[1, 0], a[1, 1], b[0], b[1])
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-14 * np.abs(b).max())


def test_closed_valve_is_the_exact_polytropic_law():
    """No flow: dP/dt = -g (dV/dt/V) P has P(dt) = P0 exp(-g dV/dt dt / V) with V held."""
    oc = orifice_constants(R, T, GAMMA)
    for g in (1.0, 1.4):
        for vdot in (-3e-4, 0.0, 2e-4):
            p = advance_chamber(4e5, 1e-5, vdot, 0.0, PS, oc, R * T, g, 0.0, 0.0, 1.0, 1e-3)
            assert p == pytest.approx(4e5 * math.exp(-g * vdot * 1e-3 / 1e-5), rel=1e-12)


@pytest.mark.parametrize("p0, area, port, vdot, vol", [
    (101325.0, CDA, PS, 0.0, 2e-6),        # choked filling of the dead volume, across the kink
    (PATM, CDA, PATM, -1e-4, 2e-5),        # starting exactly at the port pressure while compressing
    (PS, CDA, PS, 2e-4, 2.5e-5),           # at the supply pressure while expanding
    (6.9e5, CDA, PATM, 0.0, 3e-6),         # exhausting a small volume to atmosphere
    (7.1e5, CDA, PS, 0.0, 2e-6),           # 11 kPa below supply: sqrt-like finite-time approach
])
def test_single_sample_against_tight_scipy(p0, area, port, vdot, vol):
    """One 1 ms sample of the hardest cases agrees with LSODA(rtol 1e-12) to a few Pa."""
    oc = orifice_constants(R, T, GAMMA)
    sign = 1.0 if port == PS else -1.0

    def rhs(_, p):
        return [(R * T * _lib_flow(sign * area, p[0]) - vdot * p[0]) / vol]

    ref = solve_ivp(rhs, (0, 1e-3), [p0], method="LSODA", rtol=1e-12, atol=1e-8).y[0, -1]
    got = advance_chamber(p0, vol, vdot, area, port, oc, R * T, 1.0, 0.0, 0.0, 1.0, 1e-3)
    assert abs(got - ref) < 5.0, (got, ref)
