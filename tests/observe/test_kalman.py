"""UKF baseline (filterpy) over (x, v, P_a, P_b) on a nominal closed-loop run."""

import numpy as np

from _observe_sim import P_ATM, closed_loop_truth, festo_rig
from pipeline.observe import UKFResult, ukf_pneumatic


def test_ukf_converges_on_a_short_nominal_run():
    """2 s at 1 kHz, 2 Hz 30 mm PD tracking of the nominal adiabatic plant, position measured
    with 10 um noise; the filter starts at 101 kPa in both chambers (truth 475 / 300 kPa)."""
    rig = festo_rig()
    rig = rig._replace(load=rig.load._replace(coulomb_friction=0.0))  # see test_force_error._frictionless
    t = np.arange(2001) / 1000.0
    target = 0.075 + 0.03 * np.sin(2 * np.pi * 2.0 * t)
    states, area, _ = closed_loop_truth(rig, t, target, [0.075, 0.0, 475e3, 300e3], chamber_gamma=1.4)
    measured = states[:, 0] + np.random.default_rng(0).normal(0.0, 1e-5, t.size)
    result = ukf_pneumatic(t, measured, area, rig.supply_pressure, rig, position_noise=1e-5)
    assert isinstance(result, UKFResult)
    pa, pb, history = result
    assert history.shape == (t.size, 4) and pa[0] == P_ATM
    late = t >= 0.5
    # From 374 kPa off to a few kPa (max 4.4-6.1 kPa, rms 0.8-1.3 kPa over seeds 0-3).
    for est, true in ((pa, states[:, 2]), (pb, states[:, 3])):
        err = (est - true)[late]
        assert np.abs(err).max() < 10e3 and np.sqrt(np.mean(err ** 2)) < 2.5e3
    assert np.abs(history[late, 1] - states[late, 1]).max() < 0.02  # velocity, never measured
    # With velocity measured too it converges at least as well.
    pa_v, pb_v, _ = ukf_pneumatic(t, measured, area, rig.supply_pressure, rig, position_noise=1e-5,
                                  velocity=states[:, 1])
    assert np.abs(pa_v - states[:, 2])[late].max() < 5e3 and np.abs(pb_v - states[:, 3])[late].max() < 5e3


def test_ukf_chemofluidic_converges_on_a_short_nominal_run():
    """1.5 s of the nominal chemofluidic plant (Ch. IV eq. 22 chambers) under PD tracking, position
    measured with 10 um noise; the filter starts at 101 kPa (truth 600 / 500 kPa)."""
    from test_force_error_chemofluidic import RESERVOIR, _rig, nominal_chemofluidic_run

    from pipeline.observe.kalman import ukf_chemofluidic

    rig = _rig()
    stroke = rig.cylinder.stroke
    t, states, area, _ = nominal_chemofluidic_run(rig, 1.5, 0.25 * stroke, [0.5 * stroke, 0.0, 6e5, 5e5])
    measured = states[:, 0] + np.random.default_rng(0).normal(0.0, 1e-5, t.size)
    pa, pb, history = ukf_chemofluidic(t, measured, area, RESERVOIR, rig, position_noise=1e-5,
                                       velocity=states[:, 1])
    assert pa[0] == P_ATM and abs(pa[0] - states[0, 2]) > 4e5
    late = t >= 0.5
    for est, true in ((pa, states[:, 2]), (pb, states[:, 3])):
        err = (est - true)[late]
        # measured: late max 2.57 / 1.65 kPa, RMS 0.47 / 0.40 kPa (chambers a / b)
        assert np.abs(err).max() < 4e3
        assert np.sqrt(np.mean(err ** 2)) < 0.8e3
