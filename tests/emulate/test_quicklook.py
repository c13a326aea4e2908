"""Quick-look metrics on signals with known answers."""

import numpy as np
import pytest

from pipeline.emulate.quicklook import ATMOSPHERE, convergence_time, observer_error_after_convergence


def test_convergence_time_of_exponential():
    t = np.arange(0, 2, 1e-3)
    err = 3.7e5 * np.exp(-t / 0.1)
    # |err| <= band from t = tau ln(e0/band)
    band = 0.1 * ATMOSPHERE
    expected = 0.1 * np.log(3.7e5 / band)
    assert convergence_time(t, err, band) == pytest.approx(expected, abs=2e-3)


def test_convergence_time_never():
    t = np.arange(0, 1, 1e-3)
    assert np.isnan(convergence_time(t, np.ones_like(t), 0.5))


def test_constant_offset_gives_that_max_error():
    t = np.arange(0, 3, 1e-3)
    truth = 4e5 + 1e5 * np.sin(t)
    est = truth + 0.05 * ATMOSPHERE
    m = observer_error_after_convergence(t, est, truth)
    assert m["max_error"] == pytest.approx(0.05 * ATMOSPHERE)
    assert m["rms_error"] == pytest.approx(0.05 * ATMOSPHERE)
    assert m["convergence_time"] == 0.0
