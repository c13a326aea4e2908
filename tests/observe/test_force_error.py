"""Force-error observer (Ch. III eqs. 10 to 18): the gains, integration accuracy, convergence."""

import numpy as np
import pytest

from _observe_sim import P_ATM, closed_loop_truth, festo_rig, reference_force_error
from pipeline.observe import (force_error_gains, force_error_observer_pneumatic, force_error_step_pneumatic,
                              pressure_force_from_motion)
from pipeline.observe.force_error import bounded_gains

GAMMA = 1.4


def _operating_points(rig, n=400, seed=7):
    """Random (V_a, V_b, dV_a/dt, dV_b/dt) over the stroke and +-1 m/s, plus their areas."""
    cyl = rig.cylinder
    rng = np.random.default_rng(seed)
    x = rng.uniform(0.0, cyl.stroke, n)
    v = rng.uniform(-1.0, 1.0, n)
    va = cyl.dead_volume_a + cyl.area_a * x
    vb = cyl.dead_volume_b + cyl.area_b * (cyl.stroke - x)
    return va, vb, cyl.area_a * v, -cyl.area_b * v, cyl.area_a, cyl.area_b


def _brackets(k1, k2, va, vb, dva, dvb, aa, ab):
    """alpha, beta, c of eq. (16): dV/dt = flow - [alpha e_a^2 + beta e_b^2 - c e_a e_b]."""
    alpha = GAMMA * dva / va + k1 * aa
    beta = GAMMA * dvb / vb - k2 * ab
    return alpha, beta, k1 * ab - k2 * aa


@pytest.mark.parametrize("split", [-1.0, 0.0, 0.25, 0.5, 1.0])
def test_gains_satisfy_eq18(split):
    """(k1 A_b - k2 A_a)^2 = 4 alpha beta at every operating point, for the text's gains and the family."""
    rig = festo_rig()
    va, vb, dva, dvb, aa, ab = _operating_points(rig)
    for i in range(va.size):
        k1, k2 = force_error_gains(va[i], vb[i], dva[i], dvb[i], aa, ab, GAMMA, split)
        alpha, beta, c = _brackets(k1, k2, va[i], vb[i], dva[i], dvb[i], aa, ab)
        scale = (GAMMA * abs(dva[i]) / va[i] + GAMMA * abs(dvb[i]) / vb[i]) ** 2
        assert abs(c * c - 4 * alpha * beta) <= 1e-12 * scale


def test_text_case_analysis_and_signs():
    """Case I/II gains are the text's formulas (typos fixed) and alpha, beta >= 0 exactly where s0 >= 0."""
    rig = festo_rig()
    va, vb, dva, dvb, aa, ab = _operating_points(rig, n=600)
    seen = set()
    for i in range(va.size):
        k1, k2 = force_error_gains(va[i], vb[i], dva[i], dvb[i], aa, ab, GAMMA)
        alpha, beta, c = _brackets(k1, k2, va[i], vb[i], dva[i], dvb[i], aa, ab)
        first_branch = va[i] <= vb[i] * ab / aa if dva[i] > 0 else va[i] >= vb[i] * ab / aa
        b_cancel = (GAMMA * dvb[i] * aa / (vb[i] * ab ** 2), GAMMA * dvb[i] / (vb[i] * ab))
        a_cancel = (-GAMMA * dva[i] / (va[i] * aa), -GAMMA * dva[i] * ab / (va[i] * aa ** 2))
        case_one = dva[i] > 0
        want = b_cancel if case_one == first_branch else a_cancel
        assert k1 == pytest.approx(want[0], rel=1e-12) and k2 == pytest.approx(want[1], rel=1e-12)
        assert abs(c) <= 1e-9 * (abs(k1) * ab + abs(k2) * aa)  # end points of the family: c = 0
        tiny = 1e-9 * GAMMA * (abs(dva[i]) / va[i] + abs(dvb[i]) / vb[i])
        if first_branch:
            assert alpha >= -tiny and beta >= -tiny and max(alpha, beta) > 0
        else:
            assert min(alpha, beta) < 0  # the text's "sufficiently high velocities" branch
        seen.add((case_one, first_branch))
    assert seen == {(True, True), (True, False), (False, True), (False, False)}


def test_interior_member_makes_both_brackets_positive():
    """split = 0.5: alpha > 0 and beta > 0 with eq. (18) holding, wherever s0 > 0."""
    rig = festo_rig()
    va, vb, dva, dvb, aa, ab = _operating_points(rig)
    s0 = GAMMA * (dva / aa) * (ab / va - aa / vb)  # gamma v (A_b/V_a - A_a/V_b)
    n_pos = 0
    for i in np.flatnonzero(s0 > 1e-6 * np.abs(s0).max()):
        k1, k2 = force_error_gains(va[i], vb[i], dva[i], dvb[i], aa, ab, GAMMA, 0.5)
        alpha, beta, c = _brackets(k1, k2, va[i], vb[i], dva[i], dvb[i], aa, ab)
        assert alpha > 0 and beta > 0 and c < 0
        n_pos += 1
    assert n_pos > 50


def test_no_gains_help_along_the_unobservable_direction():
    """Where dF = 0 (e_a A_a = e_b A_b) the bracket is A_a A_b s0 whatever k1, k2 (derivation in the module)."""
    rig = festo_rig()
    va, vb, dva, dvb, aa, ab = _operating_points(rig, n=50)
    rng = np.random.default_rng(2)
    for i in range(va.size):
        k1, k2 = rng.normal(scale=1e5, size=2)
        alpha, beta, c = _brackets(k1, k2, va[i], vb[i], dva[i], dvb[i], aa, ab)
        ea, eb = ab, aa
        s0 = GAMMA * (dva[i] / aa) * (ab / va[i] - aa / vb[i])
        assert alpha * ea ** 2 + beta * eb ** 2 - c * ea * eb == pytest.approx(aa * ab * s0, rel=1e-9, abs=1e-30)


def test_zero_velocity_gives_zero_gains_and_bound_scales_both():
    rig = festo_rig()
    cyl = rig.cylinder
    assert force_error_gains(2e-5, 3e-5, 0.0, 0.0, cyl.area_a, cyl.area_b, GAMMA) == (0.0, 0.0)
    # Near x = 0 at +1 m/s with alpha = 0 (split 0): k1 = -gamma v / V_a, rate gamma v A_a / V_a.
    va, vb = cyl.dead_volume_a + cyl.area_a * 0.001, cyl.dead_volume_b + cyl.area_b * 0.149
    dva, dvb = cyl.area_a * 1.0, -cyl.area_b * 1.0
    k1, k2 = force_error_gains(va, vb, dva, dvb, cyl.area_a, cyl.area_b, GAMMA, 0.0)
    assert k1 == pytest.approx(-GAMMA * 1.0 / va)
    rate = max(abs(k1), abs(k2)) * max(cyl.area_a, cyl.area_b)
    assert rate > 100.0
    b1, b2 = bounded_gains(va, vb, dva, dvb, cyl.area_a, cyl.area_b, GAMMA, 50.0, 0.0)
    assert max(abs(b1), abs(b2)) * max(cyl.area_a, cyl.area_b) == pytest.approx(50.0)
    assert b1 / k1 == pytest.approx(b2 / k2)
    assert bounded_gains(va, vb, dva, dvb, cyl.area_a, cyl.area_b, GAMMA, 1e4, 0.0) == (k1, k2)


def test_pressure_force_from_motion_inverts_the_load_equation():
    """F_p = M a + B v + F_c sgn(v) + P_atm A_r is the P_a A_a - P_b A_b of Ch. III eq. (1)."""
    from pipeline.physics.load import piston_acceleration, pneumatic_force

    rig = festo_rig()
    cyl, load = rig.cylinder, rig.load
    for pa, pb, v in ((5e5, 2e5, 0.3), (2e5, 6e5, -0.2), (4e5, 4e5, 0.05)):
        a = piston_acceleration(0.07, v, pneumatic_force(pa, pb, P_ATM, cyl), cyl, load)
        assert pressure_force_from_motion(v, a, P_ATM, cyl, load) == pytest.approx(pa * cyl.area_a - pb * cyl.area_b)


def _frictionless(rig):
    """The Coulomb step makes a fixed-step truth converge only to first order; the closed-loop
    tests drop it (it enters F_p and the truth identically, see the test above)."""
    return rig._replace(load=rig.load._replace(coulomb_friction=0.0))


def _closed_loop(rig, seconds, amplitude, y0):
    t = np.arange(int(seconds * 1000) + 1) / 1000.0
    target = 0.5 * rig.cylinder.stroke + amplitude * np.sin(2 * np.pi * 2.0 * t)
    states, area, acc = closed_loop_truth(rig, t, target, y0, chamber_gamma=GAMMA)
    return t, states, area, acc


def test_force_error_observer_matches_tight_reference():
    """2x2 exponential kernel vs solve_ivp of eq. (10) with held inputs and unbounded gains: < 0.5 kPa.

    Inputs from a closed-loop run that swings close to both end stops (consistent
    x, v, a, so the correction keeps the pressures physical), observer from 101 kPa.
    """
    rig = _frictionless(festo_rig())
    t, states, area, acc = _closed_loop(rig, 0.8, 0.068, [0.075, 0.0, 475e3, 300e3])
    x, v = states[:, 0], states[:, 1]
    assert x.min() < 0.012 and x.max() > 0.138
    cyl = rig.cylinder

    def gains(va, vb, dva, dvb):
        return force_error_gains(va, vb, dva, dvb, cyl.area_a, cyl.area_b, GAMMA)

    p0 = (P_ATM, P_ATM)
    ref = reference_force_error(t, x, v, acc, area, rig.supply_pressure, rig, p0, gains)
    pa, pb = force_error_observer_pneumatic(t, x, v, acc, area, rig.supply_pressure, rig, initial_pressure=p0,
                                            gain_rate_limit=np.inf)
    err = max(np.abs(pa - ref[:, 0]).max(), np.abs(pb - ref[:, 1]).max())
    assert err < 500.0, err
    # The correction is active in this run: the uncorrected model gives a different answer.
    pa0, _ = force_error_observer_pneumatic(t, x, v, acc, area, rig.supply_pressure, rig, initial_pressure=p0,
                                            gain_rate_limit=1e-12)
    assert np.abs(pa0 - ref[:, 0]).max() > 20e3
    # The per-sample kernel is the array function.
    a, b = p0
    for k in range(300):
        a, b = force_error_step_pneumatic(a, b, x[k], v[k], acc[k], area[k], rig.supply_pressure,
                                          t[k + 1] - t[k], rig, np.inf)
        assert (a, b) == (pa[k + 1], pb[k + 1])


def test_force_error_observer_converges_on_the_nominal_adiabatic_plant():
    """Closed-loop nominal plant (gamma = 1.4, PD valve law, 2 Hz 30 mm): observer starts at 101 kPa.

    The observer sees the true x, v, a at the samples.  Its remaining error is
    the O(dt) bias of sample-and-hold inputs (it falls about 4x at 4 kHz); 3 kPa
    bounds it at 1 kHz.  The truth integrator is checked against itself at
    twice the sub-steps.
    """
    rig = _frictionless(festo_rig())
    y0 = [0.075, 0.0, 475e3, 300e3]
    t, states, area, acc = _closed_loop(rig, 2.5, 0.03, y0)
    target = 0.075 + 0.03 * np.sin(2 * np.pi * 2.0 * t)
    finer, _, _ = closed_loop_truth(rig, t, target, y0, chamber_gamma=GAMMA, substeps=200)
    assert np.abs(finer[:, 2:] - states[:, 2:]).max() < 100.0
    pa, pb = force_error_observer_pneumatic(t, states[:, 0], states[:, 1], acc, area, rig.supply_pressure, rig)
    assert pa[0] == P_ATM
    late = t >= 1.0
    assert np.abs(pa - states[:, 2])[late].max() < 3000.0
    assert np.abs(pb - states[:, 3])[late].max() < 3000.0
    # The isothermal energy observer on the same adiabatic plant is off by tens of kPa: the
    # force-error correction is what removes the model error here.
    from pipeline.observe import energy_observer_pneumatic

    ea, _ = energy_observer_pneumatic(t, states[:, 0], states[:, 1], area, rig.supply_pressure, rig)
    assert np.abs(ea - states[:, 2])[late].max() > 10e3


def test_fast_2x2_phi1_matches_the_scaling_and_squaring_routine():
    """The force-error kernel's phi1(A) b agrees with _ode.phi1_times_2x2 and with scipy's expm."""
    from scipy.linalg import expm

    from pipeline.observe._ode import phi1_times_2x2
    from pipeline.observe.force_error import _phi1_2x2

    rng = np.random.default_rng(3)
    for scale in (1e-6, 1e-3, 0.1, 0.45, 2.0, 40.0):
        for _ in range(50):
            a = rng.normal(scale=scale, size=(2, 2))
            b = rng.normal(size=2)
            got = np.array(_phi1_2x2(a[0, 0], a[0, 1], a[1, 0], a[1, 1], b[0], b[1]))
            slow = np.array(phi1_times_2x2(a[0, 0], a[0, 1], a[1, 0], a[1, 1], b[0], b[1]))
            big = np.zeros((3, 3))
            big[:2, :2], big[:2, 2] = a, b
            ref = expm(big)[:2, 2]
            tol = 1e-13 * max(1.0, np.abs(ref).max())
            assert np.abs(got - slow).max() <= tol and np.abs(got - ref).max() <= 1e3 * tol
