"""Audit metrics on cases with known answers (pipeline.observe.audit)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.emulate.quicklook import observer_error_after_convergence
from pipeline.errors import BadInputError
from pipeline.observe.audit import (ABSOLUTE_BAND, ATMOSPHERE, audit_chamber, convergence_time, error_statistics,
                                    phase_lag)

DT = 1e-3
T = np.arange(0.0, 4.0 + DT / 2, DT)


def _pressure(t):
    """A measured-like chamber pressure: 400 kPa mean, two harmonics."""
    return 4.0e5 + 1.2e5 * np.sin(2 * np.pi * 1.3 * t) + 3.0e4 * np.sin(2 * np.pi * 3.7 * t + 0.4)


def test_constant_offset_gives_that_error_everywhere():
    ref = _pressure(T)
    offset = 0.05 * ATMOSPHERE  # inside the 0.1 atm band from the start
    m = audit_chamber(T, ref + offset, ref, velocity=np.ones_like(T))
    assert m["convergence_time_absolute"] == 0.0
    st = m["after_convergence"]
    assert st["max_abs"] == pytest.approx(offset, rel=1e-12)
    assert st["rms"] == pytest.approx(offset, rel=1e-12)
    assert st["max_positive"] == pytest.approx(offset, rel=1e-12)
    assert st["max_negative"] == pytest.approx(offset, rel=1e-12)
    assert st["samples"] == T.size
    # an offset does not shift the signal in time
    assert m["phase_lag"] == pytest.approx(0.0, abs=1e-9)


def test_negative_offset_signs():
    ref = _pressure(T)
    st = audit_chamber(T, ref - 3000.0, ref)["after_convergence"]
    assert st["max_negative"] == pytest.approx(-3000.0, rel=1e-12)
    assert st["max_positive"] == pytest.approx(-3000.0, rel=1e-12)


def test_exponential_convergence_matches_the_analytic_time():
    # e(t) = E0 exp(-t/tau): |e| = band at t = tau ln(|E0| / band)
    tau, e0, p = 0.1, -374e3, 475e3
    ref = np.full_like(T, p)
    est = ref + e0 * np.exp(-T / tau)
    t_abs = tau * math.log(abs(e0) / ABSOLUTE_BAND)
    t_rel = tau * math.log(abs(e0) / (0.1 * p))
    # linear interpolation of an exponential over one 1 ms step: error < dt^2 / (8 tau)
    assert convergence_time(T, est, ref) == pytest.approx(t_abs, abs=DT**2 / (8 * tau) + 1e-12)
    assert convergence_time(T, est, ref, 0.1, relative=True) == pytest.approx(t_rel, abs=DT**2 / (8 * tau) + 1e-12)
    m = audit_chamber(T, est, ref)
    assert m["convergence_time_absolute"] == pytest.approx(t_abs, abs=1e-6)
    # after convergence the largest error is the band itself (at the crossing), decaying after
    assert m["after_convergence"]["max_abs"] <= ABSOLUTE_BAND
    assert m["after_convergence"]["max_abs"] > ABSOLUTE_BAND * math.exp(-DT / tau)


def test_relative_band_follows_the_reference():
    # reference grows linearly; the error is constant: |e| <= 0.1 ref from ref = 10 |e| on
    ref = 1e5 + 1e5 * T
    est = ref + 2.0e4
    # 0.1 (1e5 + 1e5 t) = 2e4 -> t = 1
    assert convergence_time(T, est, ref, 0.1, relative=True, hold=0.0) == pytest.approx(1.0, abs=1e-9)


def test_hold_rejects_a_short_visit_to_the_band():
    ref = np.full_like(T, 3e5)
    est = ref + 5e4
    est[(T >= 0.2) & (T < 0.205)] = ref[0]  # 5 ms inside, then out again
    est[T >= 1.0] = ref[0] + 1e3
    assert convergence_time(T, est, ref, hold=0.0) == pytest.approx(0.2, abs=DT)
    assert convergence_time(T, est, ref, hold=0.02) == pytest.approx(1.0, abs=DT)


def test_never_converging_gives_nan_statistics():
    ref = _pressure(T)
    m = audit_chamber(T, ref + 0.7 * ATMOSPHERE, ref)
    assert math.isnan(m["convergence_time_absolute"])
    assert math.isnan(m["after_convergence"]["max_abs"])
    assert math.isnan(m["phase_lag"])
    # 0.7 atm = 71 kPa is above 10% of the reference everywhere (at most 55 kPa)
    assert math.isnan(m["convergence_time_relative"])


def test_first_entry_agrees_with_the_quicklook_rule():
    rng = np.random.default_rng(3)
    ref = _pressure(T)
    est = ref - 3.0e5 * np.exp(-T / 0.15) + 2e3 * rng.standard_normal(T.size)
    t_q = observer_error_after_convergence(T, est, ref)["convergence_time"]
    t_a = convergence_time(T, est, ref, hold=0.0)
    k = int(round(t_q / DT))
    assert T[k - 1] < t_a <= T[k]


def test_rest_and_moving_split():
    ref = _pressure(T)
    v = 0.1 * np.cos(2 * np.pi * 0.5 * T)
    rest = np.abs(v) < 0.01
    err = np.where(rest, -0.3 * ATMOSPHERE, 0.02 * ATMOSPHERE)
    est = ref + err
    # the start is at rest with -0.3 atm: converged from the first moving sample on
    m = audit_chamber(T, est, ref, velocity=v, hold=0.0)
    assert m["at_rest"]["max_negative"] == pytest.approx(-0.3 * ATMOSPHERE)
    assert m["moving"]["max_abs"] == pytest.approx(0.02 * ATMOSPHERE)
    assert m["at_rest"]["samples"] + m["moving"]["samples"] == m["after_convergence"]["samples"]


def _multisine(t):
    return (np.sin(2 * np.pi * 1.3 * t) + 0.6 * np.sin(2 * np.pi * 3.7 * t + 1.0)
            + 0.3 * np.sin(2 * np.pi * 7.1 * t + 2.0))


@pytest.mark.parametrize("delay", [3.4e-3, -2.7e-3, 0.0, 12.25e-3])
def test_pure_delay_returns_that_delay(delay):
    ref = 4e5 + 1e5 * _multisine(T)
    est = 4e5 + 1e5 * _multisine(T - delay)  # est(t) = ref(t - delay): lags by delay
    assert phase_lag(T, est, ref) == pytest.approx(delay, abs=0.02 * DT)


def test_delay_with_noise_and_a_lead_sign():
    rng = np.random.default_rng(11)
    ref = 4e5 + 1e5 * _multisine(T) + 500.0 * rng.standard_normal(T.size)
    lead = 4e5 + 1e5 * _multisine(T + 4.0e-3)  # the estimate leads the (noisy) reference by 4 ms
    assert phase_lag(T, lead, ref) == pytest.approx(-4.0e-3, abs=0.1 * DT)


def test_delay_outside_the_search_range_is_undetermined():
    ref = 4e5 + 1e5 * np.sin(2 * np.pi * 1.3 * T)
    est = 4e5 + 1e5 * np.sin(2 * np.pi * 1.3 * (T - 0.15))
    assert math.isnan(phase_lag(T, est, ref, max_lag=0.1))
    assert phase_lag(T, est, ref, max_lag=0.2) == pytest.approx(0.15, abs=0.02 * DT)


def test_phase_lag_ignores_missing_samples():
    ref = 4e5 + 1e5 * _multisine(T)
    est = 4e5 + 1e5 * _multisine(T - 5e-3)
    est[1000:1200] = np.nan
    assert phase_lag(T, est, ref) == pytest.approx(5e-3, abs=0.05 * DT)


def test_bad_inputs():
    with pytest.raises(BadInputError):
        audit_chamber(T, T[:-1], T)
    with pytest.raises(BadInputError):
        convergence_time(T, T, T, band=0.0)
    with pytest.raises(BadInputError):
        phase_lag(np.cumsum(np.r_[0.0, np.full(999, DT), np.full(1000, 2 * DT)]), np.zeros(2000), np.zeros(2000))


def test_error_statistics_of_nothing():
    st = error_statistics(np.array([np.nan]))
    assert st["samples"] == 0 and math.isnan(st["rms"])


def test_convergence_on_the_last_sample_gives_no_lag_not_an_error():
    """Found by the sensitivity run of IV-ours (a configuration whose observer enters the band only on the
    log's last sample): the audit must report that one sample and no lag, not fail the run."""
    ref = _pressure(T)
    est = ref + 2.0 * ATMOSPHERE
    est[-1] = ref[-1]
    m = audit_chamber(T, est, ref, velocity=np.ones_like(T))
    assert m["convergence_time_absolute"] == pytest.approx(T[-1], abs=DT)
    assert m["after_convergence"]["samples"] == 1
    assert math.isnan(m["phase_lag"])
