"""replay/nonservo.py against closed forms: the exponential leak-down and Stribeck friction."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.replay.nonservo import _stribeck, fit_friction, fit_leak_down


def test_leak_down_recovers_tau_of_an_exact_exponential():
    t = np.linspace(0.0, 40.0, 4001)
    p = 101325.0 + 4e5 * np.exp(-t / 25.0)
    fit = fit_leak_down(t, p)
    assert fit["time_constant"] == pytest.approx(25.0, rel=1e-6)
    assert fit["pressure_final"] == pytest.approx(101325.0, rel=1e-6)
    assert fit["leak_rate"] == pytest.approx(-4e5 / 25.0, rel=1e-6)  # dp/dt at t0
    assert not fit["extrapolated"]


def test_friction_fit_recovers_stribeck_and_reduces_to_coulomb_viscous():
    rng = np.random.default_rng(3)
    v = rng.uniform(-0.2, 0.2, 5000)
    truth = np.array([10.0, 16.0, 0.012, 40.0])
    fit = fit_friction(v, _stribeck(truth, v) + rng.normal(0, 0.2, v.size))
    s = fit["stribeck"]
    got = [s["coulomb_friction"], s["static_friction"], s["stribeck_velocity"], s["viscous_friction"]]
    np.testing.assert_allclose(got, truth, rtol=0.02)
    # no Stribeck bump: the linear fit is exact
    lin = fit_friction(v, 10.0 * np.sign(v) + 40.0 * v)["parameters"]
    assert lin["coulomb_friction"] == pytest.approx(10.0, rel=1e-9) and lin["viscous_friction"] == pytest.approx(40.0)
    assert "reason" in fit_friction(v[:10], v[:10])
