"""Energy-based observers (Ch. III eq. 4, Ch. IV eq. 22): accuracy, convergence, Lyapunov function."""

import math

import numpy as np
import pytest
from CoolProp.CoolProp import PropsSI

from _observe_sim import (P_ATM, brief_festo_rig, chemofluidic_rig, festo_rig, hand_built_chemofluidic_rig,
                          reference_energy_chemofluidic, reference_energy_pneumatic, sine_inputs)
from pipeline.observe import (chemofluidic_observer_constants, energy_observer_chemofluidic,
                              energy_observer_pneumatic, energy_step_chemofluidic, energy_step_pneumatic,
                              lyapunov_energy)
from pipeline.observe.energy import HEAT_LOSS_RAMP

FS = 1000.0


def _time(seconds):
    return np.arange(int(round(seconds * FS)) + 1) / FS


SCENARIOS = {
    # name: (rig, motion Hz, amplitude m, valve Hz, square valve)
    "mid-stroke 1 Hz, sine valve 2 Hz": (festo_rig, 1.0, 0.05, 2.0, False),
    "near both end stops 2 Hz, sine valve 1.3 Hz": (festo_rig, 2.0, 0.0745, 1.3, False),
    "0.5 Hz, square valve 1 Hz (choked filling of the dead volume)": (festo_rig, 0.5, 0.0745, 1.0, True),
    "hand-built rig, 2 cm3 dead volumes, 3 Hz": (brief_festo_rig, 3.0, 0.06, 2.0, False),
}


@pytest.mark.parametrize("scenario", list(SCENARIOS))
def test_pneumatic_observer_matches_tight_reference(scenario):
    """Step kernels vs solve_ivp(LSODA, rtol 1e-10) of the same held-input ODE: < 0.5 kPa at every sample."""
    make_rig, motion_hz, amp, valve_hz, square = SCENARIOS[scenario]
    rig = make_rig()
    t = _time(1.0)
    x, v, area = sine_inputs(t, rig.cylinder, rig.valve.max_area, motion_hz, amp, valve_hz, square=square)
    p0 = (475e3, P_ATM)
    ref = reference_energy_pneumatic(t, x, v, area, rig.supply_pressure, rig, p0)
    pa, pb = energy_observer_pneumatic(t, x, v, area, rig.supply_pressure, rig, initial_pressure=p0)
    err = max(np.abs(pa - ref[:, 0]).max(), np.abs(pb - ref[:, 1]).max())
    assert err < 500.0, err
    # The run exercises what makes the ODE hard: near-supply, near-atmospheric and choked states.
    assert ref[:, :].max() > 0.97 * rig.supply_pressure
    assert ref[:, :].min() < 1.05 * P_ATM


def test_chemofluidic_observer_matches_tight_reference():
    """Ch. IV eq. (22) with a varying measured reservoir pressure and the heat loss: < 0.5 kPa."""
    rig = chemofluidic_rig()
    t = _time(1.0)
    x, v, area = sine_inputs(t, rig.cylinder, rig.valve.max_area, 1.0, 0.03, 2.0)
    pr = 8e5 + 5e4 * np.sin(2 * np.pi * 3.0 * t)
    h, q = chemofluidic_observer_constants(rig)
    p0 = (4e5, 1.5e5)
    ref = reference_energy_chemofluidic(t, x, v, area, pr, rig, p0, h, q, HEAT_LOSS_RAMP)
    pa, pb = energy_observer_chemofluidic(t, x, v, area, pr, rig, initial_pressure=p0)
    err = max(np.abs(pa - ref[:, 0]).max(), np.abs(pb - ref[:, 1]).max())
    assert err < 500.0, err
    assert ref.max() > 0.95 * pr.min() and ref.min() < 1.1 * P_ATM


def test_chemofluidic_constants_are_eq17_and_eq44():
    """h_p = x_O2 c_p,O2 (T_ex - 273.15) + x_H2O (h_f + x h_fg) with 70% H2O2 products; Q = k A/l dT."""
    rig = chemofluidic_rig()
    p = rig.products
    x_o2 = 0.70 * 0.5 * 32.0 / 34.016
    h_f = PropsSI("H", "T", p.exhaust_temperature, "Q", 0.0, "Water")
    h_fg = PropsSI("H", "T", p.exhaust_temperature, "Q", 1.0, "Water") - h_f
    want = x_o2 * p.oxygen_specific_heat * (p.exhaust_temperature - 273.15) + (1 - x_o2) * (h_f + 0.35 * h_fg)
    h, q = chemofluidic_observer_constants(rig)
    assert h == pytest.approx(want, rel=1e-6)
    assert q == pytest.approx(p.chamber_heat_loss * p.wall_temperature_difference)
    # A hand-built rig without the stored steam-table values gets them from CoolProp: same result.
    h2, q2 = chemofluidic_observer_constants(hand_built_chemofluidic_rig())
    assert h2 == pytest.approx(h, rel=1e-9) and q2 == q


def test_step_kernels_are_what_the_array_functions_run():
    """The njit step kernels, called per sample as the emulator does, reproduce the array result exactly."""
    rig = festo_rig()
    t = _time(0.3)
    x, v, area = sine_inputs(t, rig.cylinder, rig.valve.max_area, 2.0, 0.06, 3.0)
    ps = rig.supply_pressure + 2e4 * np.sin(2 * np.pi * 5 * t)
    pa, pb = energy_observer_pneumatic(t, x, v, area, ps, rig)
    a, b = P_ATM, P_ATM
    for k in range(t.size - 1):
        a, b = energy_step_pneumatic(a, b, x[k], v[k], area[k], ps[k], t[k + 1] - t[k], rig)
        assert (a, b) == (pa[k + 1], pb[k + 1])

    crig = chemofluidic_rig()
    h, q = chemofluidic_observer_constants(crig)
    x, v, area = sine_inputs(t, crig.cylinder, crig.valve.max_area, 2.0, 0.03, 3.0)
    pa, pb = energy_observer_chemofluidic(t, x, v, area, 7e5, crig)
    a, b = P_ATM, P_ATM
    for k in range(t.size - 1):
        a, b = energy_step_chemofluidic(a, b, x[k], v[k], area[k], 7e5, t[k + 1] - t[k], crig, h, q)
        assert (a, b) == (pa[k + 1], pb[k + 1])


def test_scalar_supply_equals_constant_array_and_irregular_time_steps_work():
    rig = festo_rig()
    t = np.cumsum(np.r_[0.0, np.random.default_rng(3).uniform(0.5e-3, 1.5e-3, 400)])
    x, v, area = sine_inputs(t, rig.cylinder, rig.valve.max_area, 1.0, 0.05, 2.0)
    a1 = energy_observer_pneumatic(t, x, v, area, rig.supply_pressure, rig)
    a2 = energy_observer_pneumatic(t, x, v, area, np.full(t.size, rig.supply_pressure), rig)
    np.testing.assert_array_equal(a1, a2)
    ref = reference_energy_pneumatic(t, x, v, area, rig.supply_pressure, rig, (P_ATM, P_ATM))
    assert np.abs(a1[0] - ref[:, 0]).max() < 500.0 and np.abs(a1[1] - ref[:, 1]).max() < 500.0


def _consistent_motion(t, x0, v):
    """Positions x_k+1 = x_k + v_k dt: the motion the held-velocity convention describes exactly."""
    x = np.empty_like(v)
    x[0] = x0
    x[1:] = x0 + np.cumsum(v[:-1] * np.diff(t))
    return x


def _no_flow_factor(u):
    """|P~ V| ratio per sample without flow: exp(-u) (1 + u/2)/(1 - u/2), u = dV/dt dt / V_held."""
    return np.exp(-u) * (1 + 0.5 * u) / (1 - 0.5 * u)


def test_convergence_from_atmospheric_and_lyapunov_never_increases():
    """Isothermal plant = the observer model (gamma = 1, held inputs): start at 101 kPa vs 475 kPa.

    The truth is the same ODE from the true initial state (scipy); the motion is
    2 Hz, 30 mm, the valve a 1.5 Hz sine at full opening.  The estimate
    converges (< 1 kPa from 0.5 s on; measured: from 0.18 s) and eq. (5), with the volumes at
    the samples, never grows by more than the input convention's no-flow factor
    (1 + u^3/12 per sample) plus the kernel's local error (5 Pa).
    """
    rig = festo_rig()
    cyl = rig.cylinder
    t = _time(2.0)
    w = 2 * np.pi * 2.0
    v = 0.03 * w * np.cos(w * t)
    x = _consistent_motion(t, 0.5 * cyl.stroke, v)
    area = rig.valve.max_area * np.sin(2 * np.pi * 1.5 * t + 0.3)
    truth = reference_energy_pneumatic(t, x, v, area, rig.supply_pressure, rig, (475e3, 300e3))
    pa, pb = energy_observer_pneumatic(t, x, v, area, rig.supply_pressure, rig)
    assert pa[0] == P_ATM and pb[0] == P_ATM
    ea, eb = truth[:, 0] - pa, truth[:, 1] - pb
    settled = t >= 0.5
    assert np.abs(ea[settled]).max() < 1000.0 and np.abs(eb[settled]).max() < 1000.0

    va = cyl.dead_volume_a + cyl.area_a * x
    vb = cyl.dead_volume_b + cyl.area_b * (cyl.stroke - x)
    lyap = lyapunov_energy(truth[:, 0], truth[:, 1], pa, pb, va, vb)
    assert lyap[-1] < 1e-6 * lyap[0]
    dt = np.diff(t)
    vha = cyl.dead_volume_a + cyl.area_a * (x[:-1] + 0.5 * v[:-1] * dt)
    vhb = cyl.dead_volume_b + cyl.area_b * (cyl.stroke - x[:-1] - 0.5 * v[:-1] * dt)
    ua = cyl.area_a * v[:-1] * dt / vha
    ub = -cyl.area_b * v[:-1] * dt / vhb
    growth = np.maximum(_no_flow_factor(ua), _no_flow_factor(ub)) ** 2
    e_num = 5.0
    slack = (va[1:] ** 2 * (np.abs(ea[1:]) * e_num + e_num ** 2)
             + vb[1:] ** 2 * (np.abs(eb[1:]) * e_num + e_num ** 2))
    excess = lyap[1:] - (growth * lyap[:-1] + slack)
    assert excess.max() <= 0.0, int(np.argmax(excess))
    # Until the error reaches the kernel's noise floor it never grows at all, and it
    # really decreases when the valve is open (not a test that cannot fail).
    big = lyap[:-1] > 1e-6 * lyap[0]
    assert np.all(lyap[1:][big] <= lyap[:-1][big])
    assert np.count_nonzero(lyap[1:] < 0.99 * lyap[:-1]) > 100


def test_singular_point_keeps_the_lyapunov_function_constant():
    """v = 0 and A_v = 0 (Ch. III Case III): no information, estimate and V stay exactly put."""
    rig = festo_rig()
    t = _time(0.5)
    x = np.full(t.size, 0.04)
    zeros = np.zeros(t.size)
    pa, pb = energy_observer_pneumatic(t, x, zeros, zeros, rig.supply_pressure, rig, initial_pressure=(2e5, 3e5))
    assert np.all(pa == 2e5) and np.all(pb == 3e5)
    va = rig.cylinder.dead_volume_a + rig.cylinder.area_a * x
    vb = rig.cylinder.dead_volume_b + rig.cylinder.area_b * (rig.cylinder.stroke - x)
    lyap = lyapunov_energy(4e5, 1.5e5, pa, pb, va, vb)
    assert np.all(lyap == lyap[0]) and lyap[0] > 0


def test_lyapunov_energy_is_eq5():
    got = lyapunov_energy(5e5, 2e5, 4e5, 2.5e5, 2e-5, 3e-5)
    assert got == pytest.approx(0.5 * (1e5 * 2e-5) ** 2 + 0.5 * (5e4 * 3e-5) ** 2)
    assert math.isclose(lyapunov_energy(1.0, 1.0, 1.0, 1.0, 1.0, 1.0), 0.0)
