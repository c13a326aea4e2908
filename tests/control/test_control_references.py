"""Reference generators: analytic derivatives against finite differences, levels and bounds."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.control import sine_reference, square_reference, sweep_reference
from pipeline.errors import ParameterError


def _check_derivatives(fun, t, rel):
    """Each returned derivative equals the central difference of the previous one."""
    h = 1e-6
    lo, hi, mid = fun(t - h), fun(t + h), fun(t)
    for k in range(3):
        fd = (hi[k] - lo[k]) / (2 * h)
        scale = np.max(np.abs(mid[k + 1])) + 1e-12
        assert np.max(np.abs(fd - mid[k + 1])) < rel * scale, f"derivative {k + 1}"


def test_sine_reference_derivatives_and_values():
    t = np.linspace(0.0, 3.0, 2001)
    fun = lambda q: sine_reference(q, 0.03, 0.5, 0.075)  # noqa: E731
    _check_derivatives(fun, t, 1e-6)
    xd, vd, ad, jd = fun(0.5)  # quarter period of 0.5 Hz
    assert xd == pytest.approx(0.105) and vd == pytest.approx(0.0, abs=1e-15)
    assert ad == pytest.approx(-0.03 * np.pi ** 2)
    assert jd == pytest.approx(0.0, abs=1e-15)


def test_square_reference_derivatives_levels_and_jerk_bound():
    amp, f, w, off = 0.02, 0.5, 0.2, 0.05
    fun = lambda q: square_reference(q, amp, f, off, w)  # noqa: E731
    t = np.linspace(-0.3, 4.3, 9001)
    _check_derivatives(fun, t, 2e-5)
    xd, vd, ad, jd = fun(t)
    # levels: +A on the first half period, -A on the second, outside the transitions
    first = (t % 2.0 > w / 2) & (t % 2.0 < 1.0 - w / 2)
    second = (t % 2.0 > 1.0 + w / 2) & (t % 2.0 < 2.0 - w / 2)
    assert np.allclose(xd[first], off + amp) and np.allclose(xd[second], off - amp)
    assert np.all(vd[first | second] == 0.0) and np.all(jd[first | second] == 0.0)
    # edges centred on the ideal ones; peak derivatives of the 7th-order smoothstep (closed form)
    assert fun(0.0)[0] == pytest.approx(off) and fun(1.0)[0] == pytest.approx(off)
    assert np.max(np.abs(vd)) == pytest.approx(2 * amp * 35 / 16 / w, rel=1e-4)  # S'(1/2) = 35/16
    assert np.max(np.abs(jd)) == pytest.approx(2 * amp * 52.5 / w ** 3, rel=1e-3)  # |S'''(1/2)| = 52.5
    # jerk continuous at the transition ends (C^3): tends to 0 at the edges of the window
    assert abs(fun(w / 2 - 1e-7)[3]) < 1e-3 * 2 * amp * 52.5 / w ** 3


def test_square_reference_rejects_too_long_smoothing():
    with pytest.raises(ParameterError):
        square_reference(0.1, 0.02, 1.0, 0.0, 0.6)
    with pytest.raises(ParameterError):
        square_reference(0.1, 0.02, 1.0, 0.0, 0.0)


def test_sweep_reference_derivatives_frequency_and_continuation():
    amp, f0, f1, dur = 0.01, 0.5, 8.0, 5.0
    fun = lambda q: sweep_reference(q, amp, f0, f1, dur, 0.07)  # noqa: E731
    t = np.concatenate([np.linspace(0.0, dur - 1e-3, 4001), np.linspace(dur + 1e-3, dur + 1.0, 801)])
    _check_derivatives(fun, t, 2e-5)
    # the phase is the linear chirp's: theta = 2 pi (f0 t + (f1 - f0) t^2 / (2 T))
    tm = dur / 2
    theta = lambda q: 2 * np.pi * (f0 * q + 0.5 * (f1 - f0) / dur * q * q)  # noqa: E731
    assert fun(tm)[0] == pytest.approx(0.07 + amp * np.sin(theta(tm)), abs=1e-14)
    # after the sweep: a sine at f1 with continuous value and velocity at t = dur
    before, after = fun(dur - 1e-9), fun(dur + 1e-9)
    assert after[0] == pytest.approx(before[0], abs=1e-10)
    assert after[1] == pytest.approx(before[1], abs=1e-6 * amp * 2 * np.pi * f1)
    xd, vd, ad, jd = fun(np.linspace(dur + 0.1, dur + 2.0, 500))
    assert np.allclose(ad, -(2 * np.pi * f1) ** 2 * (xd - 0.07), atol=1e-9)


def test_scalar_and_array_calls_agree():
    t = np.array([0.1, 0.7, 1.3])
    for fun in (lambda q: sine_reference(q, 0.03, 2.0, 0.075), lambda q: square_reference(q, 0.03, 1.0, 0.075, 0.1),
                lambda q: sweep_reference(q, 0.03, 1.0, 5.0, 2.0, 0.075)):
        arr = fun(t)
        for i, ti in enumerate(t):
            sc = fun(float(ti))
            assert np.allclose([s for s in sc], [a[i] for a in arr], rtol=1e-14, atol=0.0)
