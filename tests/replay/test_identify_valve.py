"""Identification of the realised opening: planted spool lag and C_d(opening) recovered within 5 %."""

import math

import numpy as np
import pytest

from pipeline.physics.params import load_rig
from pipeline.replay.identify_valve import (ValveModel, discharge_coefficient_of_opening, fit_cd_opening,
                                            fit_spool_lag, lagged_spool, observer_valve_area)
from pipeline.replay.models import replay_pneumatic_chambers

RIG = load_rig("festo_slt20")
DT = 1e-3


def test_lagged_spool_is_the_exact_first_order_step_response():
    u = np.ones(200)
    s = lagged_spool(u, 0.01, DT, initial=0.0)
    t = np.arange(200) * DT
    np.testing.assert_allclose(s, 1.0 - np.exp(-t / 0.01), rtol=1e-12, atol=1e-15)


def test_planted_spool_lag_recovered_within_5_percent():
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 5.0, DT)
    command = 4e-4 * np.sin(2 * np.pi * 1.3 * t) + 5e-5 * np.sin(2 * np.pi * 100 * t) + 1e-4 * rng.standard_normal(t.size)
    measured = lagged_spool(command, 3.0e-3, DT) + 2e-6 * rng.standard_normal(t.size)
    assert fit_spool_lag(command, measured, DT) == pytest.approx(3.0e-3, rel=0.05)


def test_cd_law_limits():
    cd = discharge_coefficient_of_opening([0.0, 1e-9, 1.0], 0.8, 1e-7)
    assert cd[0] == 0.0 and cd[1] == pytest.approx(0.8 * (1 - math.exp(-0.01)), rel=1e-12)
    assert cd[2] == pytest.approx(0.8)
    assert np.all(discharge_coefficient_of_opening([0.0, 2.0], 0.7, 0.0) == 0.7)


def test_planted_cd_opening_recovered_within_5_percent():
    """Pressures made by the eq. (2) replay with a planted C_d(A); the fit finds C_peak and A_c again."""
    t = np.arange(0.0, 4.0, DT)
    x = 0.075 + 0.03 * np.sin(2 * np.pi * 0.5 * t)
    v = 0.03 * 2 * np.pi * 0.5 * np.cos(2 * np.pi * 0.5 * t)
    area = RIG.valve.max_area * (0.35 * np.sin(2 * np.pi * 0.5 * t + 0.3) + 0.08 * np.sin(2 * np.pi * 7 * t))
    planted = ValveModel(0.0, 0.82, 0.12)
    pa, pb = replay_pneumatic_chambers(t, x, v, observer_valve_area(area, RIG, planted), RIG.supply_pressure, RIG,
                                       initial_pressure=(5e5, 5.6e5))
    noise = np.random.default_rng(5).normal(0.0, 500.0, (2, t.size))
    cd_peak, frac = fit_cd_opening(t, x, v, area, RIG.supply_pressure, pa + noise[0], pb + noise[1], RIG)
    assert cd_peak == pytest.approx(0.82, rel=0.05)
    assert frac == pytest.approx(0.12, rel=0.05)
