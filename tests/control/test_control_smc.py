"""Sliding-mode controllers (Ch. III eqs. 19-26, Ch. IV eqs. 13-21) on nominal plants."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from ctl_plants import (ATM, ch4_rig, chemofluidic_rhs, equilibrium_pressure_b, festo_rig,
                        pneumatic_rhs, simulate_continuous_chemofluidic_smc, simulate_continuous_pneumatic_smc,
                        sine_fit, track_sampled)
from CoolProp.CoolProp import PropsSI

from pipeline.control import (ChemofluidicSlidingModeController, PneumaticSlidingModeController, SlidingModeGains,
                              chemofluidic_smc_area, pneumatic_smc_area, product_specific_enthalpy,
                              sine_reference, sliding_surface)
from pipeline.errors import ParameterError
from pipeline.physics.orifice import flow_function

GAINS = SlidingModeGains(lambda_=50.0, k=5e-7, phi=1.0)
RESERVOIR = 1.0e6  # constant hot-gas reservoir pressure for the chemofluidic tests [Pa abs]


def _ideal(rig):
    """The controller's own model: no Coulomb friction, a valve too large to saturate."""
    return rig._replace(load=rig.load._replace(coulomb_friction=0.0),
                        valve=rig.valve._replace(max_area=1.0))


def _surface_rate(rig, y, area, ps, xd, vd, ad, jd, lam, chemofluidic=False, h=0.0):
    """s' from the plant (pressure rates of the RHS), with a = the plant's acceleration."""
    c, m, b = rig.cylinder, rig.load.mass, rig.load.viscous_friction
    f = chemofluidic_rhs(y, area, ps, rig, h, h) if chemofluidic else pneumatic_rhs(y, area, ps, rig)
    a = f[1]
    return (f[2] * c.area_a - f[3] * c.area_b - b * a) / m - jd + 2 * lam * (a - ad) + lam ** 2 * (y[1] - vd)


# ------------------------------------------------------------- equivalent control


def test_pneumatic_equivalent_area_matches_hand_computed_orifice_flows():
    """v = 0, a = 0, on the reference: N = M jd, and A_eq = N / D(sign) with D from eq. (3) by hand."""
    rig = _ideal(festo_rig())
    g, c = rig.gas, rig.cylinder
    x, pa, pb, ps = 0.06, 3.0e5, 6.0e5, rig.supply_pressure
    va, vb = c.dead_volume_a + c.area_a * x, c.dead_volume_b + c.area_b * (c.stroke - x)
    cd, rt = rig.valve.discharge_coefficient, g.gas_constant * g.temperature

    def f_charge(p):
        return cd * ps * flow_function(p / ps, g.gamma) / math.sqrt(rt)

    def f_vent(p):
        return cd * p * flow_function(ATM / p, g.gamma) / math.sqrt(rt)

    for jd in (3.0, -3.0):
        area = pneumatic_smc_area(x, 0.0, 0.0, pa, pb, ps, x, 0.0, 0.0, jd, rig, SlidingModeGains(50.0, 0.0, 1.0))
        if jd > 0:  # A charges (choked at 3 bar from 7.2 bar), B vents (choked)
            d = g.gamma * rt * (c.area_a * f_charge(pa) / va + c.area_b * f_vent(pb) / vb)
        else:  # B charges (unchoked at 6 bar), A vents
            d = g.gamma * rt * (c.area_a * f_vent(pa) / va + c.area_b * f_charge(pb) / vb)
        assert area == pytest.approx(rig.load.mass * jd / d, rel=1e-12)
        assert np.sign(area) == np.sign(jd)


@pytest.mark.parametrize("seed", range(6))
def test_pneumatic_equivalent_control_zeroes_surface_rate(seed):
    """With k = 0 the commanded area makes s' = 0 in the plant (eq. 22 = 0), whatever the state."""
    rng = np.random.default_rng(seed)
    rig = _ideal(festo_rig())
    ps = rig.supply_pressure
    y = np.array([rng.uniform(0.02, 0.13), rng.uniform(-0.4, 0.4), rng.uniform(1.5e5, 6.5e5),
                  rng.uniform(1.5e5, 6.5e5)])
    xd, vd, ad, jd = rng.uniform(0.03, 0.12), rng.uniform(-0.3, 0.3), rng.uniform(-5, 5), rng.uniform(-200, 200)
    lam = 40.0
    a = pneumatic_rhs(y, 0.0, ps, rig)[1]
    area = pneumatic_smc_area(y[0], y[1], a, y[2], y[3], ps, xd, vd, ad, jd, rig, SlidingModeGains(lam, 0.0, 1.0))
    sdot = _surface_rate(rig, y, area, ps, xd, vd, ad, jd, lam)
    # scale: the s' each term alone would give (jerk of the reference)
    scale = abs(jd) + abs(2 * lam * (a - ad)) + abs(lam ** 2 * (y[1] - vd))
    assert abs(sdot) < 1e-9 * scale


def test_robust_term_drives_surface_towards_zero_on_both_sides():
    """Eq. (25): with k > 0 the plant's s' has the sign of -s (checked by the plant, not the formula)."""
    rig = _ideal(festo_rig())
    ps = rig.supply_pressure
    gains = SlidingModeGains(40.0, 2e-7, 0.5)
    y = np.array([0.07, 0.05, 4.0e5, 3.5e5])
    a = pneumatic_rhs(y, 0.0, ps, rig)[1]
    for xd in (0.065, 0.075):  # s of either sign
        vd, ad, jd = 0.05, a, 0.0
        s = sliding_surface(y[0], y[1], a, xd, vd, ad, gains.lambda_)
        area = pneumatic_smc_area(y[0], y[1], a, y[2], y[3], ps, xd, vd, ad, jd, rig, gains)
        assert np.sign(_surface_rate(rig, y, area, ps, xd, vd, ad, jd, gains.lambda_)) == -np.sign(s)


def test_pneumatic_equivalent_control_keeps_surface_at_initial_value():
    """Exact model, k = 0, continuous feedback: s stays at s(0), so e -> s(0)/lam^2 (e'' + 2 lam e' + lam^2 e = s0)."""
    rig = _ideal(festo_rig())
    gains = SlidingModeGains(30.0, 0.0, 1.0)
    y0 = np.array([0.070, 0.0, 4.0e5, 4.0e5])
    out = simulate_continuous_pneumatic_smc(y0, rig, gains, np.array([0.03, 1.0, 0.075]), rig.supply_pressure,
                                            1e-4, 30000)
    s = out[:, 5]
    assert abs(s[0]) > 1.0  # the test starts off the surface
    assert np.max(np.abs(s - s[0])) < 1e-6 * abs(s[0])
    xd = sine_reference(out[:, 0], 0.03, 1.0, 0.075)[0]
    assert out[-1, 1] - xd[-1] == pytest.approx(s[0] / gains.lambda_ ** 2, rel=1e-4)
    assert 0.1e5 < out[:, 3].min() and out[:, 4].max() < rig.supply_pressure  # sane pressures throughout


def test_chemofluidic_equivalent_control_keeps_surface_at_initial_value():
    """Same for Ch. IV: first-law chambers with eq. (17) enthalpy and eq. (44) heat loss, reservoir held."""
    rig = _ideal(ch4_rig())
    h = product_specific_enthalpy(rig)
    gains = SlidingModeGains(30.0, 0.0, 1.0)
    mid = rig.cylinder.stroke / 2
    y0 = np.array([mid - 0.004, 0.0, 4.0e5, 4.0e5])
    out = simulate_continuous_chemofluidic_smc(y0, rig, gains, np.array([0.015, 1.0, mid]), RESERVOIR, h,
                                               1e-4, 30000)
    s = out[:, 5]
    assert abs(s[0]) > 1.0
    assert np.max(np.abs(s - s[0])) < 1e-6 * abs(s[0])
    xd = sine_reference(out[:, 0], 0.015, 1.0, mid)[0]
    assert out[-1, 1] - xd[-1] == pytest.approx(s[0] / gains.lambda_ ** 2, rel=1e-4)


@pytest.mark.parametrize("seed", range(4))
def test_chemofluidic_equivalent_control_zeroes_surface_rate(seed):
    rng = np.random.default_rng(100 + seed)
    rig = _ideal(ch4_rig())
    h = product_specific_enthalpy(rig)
    y = np.array([rng.uniform(0.02, 0.08), rng.uniform(-0.3, 0.3), rng.uniform(1.5e5, 9e5),
                  rng.uniform(1.5e5, 9e5)])
    xd, vd, ad, jd = rng.uniform(0.02, 0.08), rng.uniform(-0.3, 0.3), rng.uniform(-5, 5), rng.uniform(-200, 200)
    lam = 40.0
    a = chemofluidic_rhs(y, 0.0, RESERVOIR, rig, h, h)[1]
    area = chemofluidic_smc_area(y[0], y[1], a, y[2], y[3], RESERVOIR, xd, vd, ad, jd, rig,
                                 SlidingModeGains(lam, 0.0, 1.0))
    sdot = _surface_rate(rig, y, area, RESERVOIR, xd, vd, ad, jd, lam, chemofluidic=True, h=h)
    scale = abs(jd) + abs(2 * lam * (a - ad)) + abs(lam ** 2 * (y[1] - vd))
    assert abs(sdot) < 1e-9 * scale


def test_product_enthalpy_is_eq20_with_steam_tables():
    """phi = x_O2 c_pO2 (T_ex - 273.15) + x_H2O (h_f + x h_fg), fractions from stoichiometry, CoolProp water."""
    rig = ch4_rig()
    p = rig.products
    x_o2 = rig.propellant.mass_fraction_h2o2 * 32.0 / (2 * 34.016)
    h_f = PropsSI("H", "T", p.exhaust_temperature, "Q", 0.0, "Water")
    h_fg = PropsSI("H", "T", p.exhaust_temperature, "Q", 1.0, "Water") - h_f
    expected = x_o2 * p.oxygen_specific_heat * (p.exhaust_temperature - 273.15) + (1 - x_o2) * (
        h_f + p.dryness_fraction * h_fg)
    assert product_specific_enthalpy(rig) == pytest.approx(expected, rel=1e-6)
    # the njit path (rig's derived steam-table fields) gives the same area as the explicit enthalpy
    args = (0.05, 0.1, 0.5, 4e5, 3e5, RESERVOIR, 0.05, 0.0, 0.0, 10.0, rig, GAINS)
    assert chemofluidic_smc_area(*args) == pytest.approx(chemofluidic_smc_area(*args, expected, expected), rel=1e-6)


def test_controller_classes_match_njit_functions_and_are_cheap():
    rig, crig = festo_rig(), ch4_rig()
    pc, cc = PneumaticSlidingModeController(rig, GAINS), ChemofluidicSlidingModeController(crig, GAINS)
    args = (0.07, 0.1, 0.5, 4.2e5, 3.9e5, rig.supply_pressure, 0.071, 0.12, 0.4, 3.0)
    assert pc.area(*args) == pneumatic_smc_area(*args, rig, GAINS)
    cargs = (0.05, 0.1, 0.5, 4.2e5, 3.9e5, RESERVOIR, 0.051, 0.12, 0.4, 3.0)
    assert cc.area(*cargs) == pytest.approx(chemofluidic_smc_area(*cargs, crig, GAINS), rel=1e-12)
    for ctl, a in ((pc, args), (cc, cargs)):
        ctl.area(*a)
        times = []
        for _ in range(5):
            t0 = time.perf_counter()
            for _ in range(1000):
                ctl.area(*a)
            times.append((time.perf_counter() - t0) / 1000)
        assert min(times) < 30e-6  # per-sample budget at 1 kHz


def test_gains_are_validated():
    with pytest.raises(ParameterError):
        PneumaticSlidingModeController(festo_rig(), SlidingModeGains(0.0, 1e-7, 1.0))
    with pytest.raises(ParameterError):
        PneumaticSlidingModeController(festo_rig(), SlidingModeGains(30.0, 1e-7, 0.0))


# ------------------------------------------------------------- tracking on the nominal plant


def _track_festo(frequency, duration=4.0, amplitude=0.03):
    rig = festo_rig()
    ps = rig.supply_pressure
    y0 = [0.075, 0.0, 4.0e5, equilibrium_pressure_b(4.0e5, rig)]
    ctl = PneumaticSlidingModeController(rig, GAINS)
    t, x, xd, area = track_sampled(ctl, rig, lambda q: sine_reference(q, amplitude, frequency, 0.075),
                                   duration, y0, ps)
    return rig, t, x, xd, area


def test_pneumatic_tracks_half_hertz_sine():
    """Fig. 3-8 conditions scaled: 0.5 Hz, 30 mm about mid-stroke, Coulomb friction in the plant, 1 kHz ZOH."""
    rig, t, x, xd, area = _track_festo(0.5)
    late = t >= 2.0  # after the first cycle
    rms = np.sqrt(np.mean((x - xd)[late] ** 2))
    assert rms < 0.5e-3
    assert np.max(np.abs(area)) < rig.valve.max_area  # no saturation needed at 0.5 Hz


def test_pneumatic_at_two_and_a_half_hertz_stays_stable_and_tracks_worse():
    _, t, x, xd, _ = _track_festo(2.5)
    _, t0, x0, xd0, _ = _track_festo(0.5)
    late = t >= 1.0
    e = (x - xd)[late]
    assert np.max(np.abs(e)) < 2e-3  # bounded, no divergence or limit cycle
    amp, ph = sine_fit(t[late], x[late], 2.5)
    amp_d, ph_d = sine_fit(t[late], xd[late], 2.5)
    assert abs(amp / amp_d - 1.0) < 0.05
    assert 0.0 <= ph_d - ph < math.radians(10.0)  # lags, by a little
    rms0 = np.sqrt(np.mean((x0 - xd0)[t0 >= 2.0] ** 2))
    assert np.sqrt(np.mean(e ** 2)) > 3.0 * rms0


def test_pneumatic_valve_saturation_sets_in_near_five_hertz():
    """Ch. III Fig. 3-11: bandwidth about 5 Hz, limited by valve saturation (30 mm amplitude).

    The valve saturates for part of each cycle at 5 Hz and the error grows
    several-fold over 2.5 Hz, while the loop stays bounded.
    """
    rig, t, x, xd, area = _track_festo(5.0, duration=3.0)
    _, t25, x25, xd25, area25 = _track_festo(2.5, duration=3.0)
    late = t >= 1.0
    assert np.all(np.abs(area25[late]) < rig.valve.max_area)
    assert np.mean(np.abs(area[late]) >= 0.999 * rig.valve.max_area) > 0.05
    e, e25 = (x - xd)[late], (x25 - xd25)[late]
    assert np.sqrt(np.mean(e ** 2)) > 3.0 * np.sqrt(np.mean(e25 ** 2))
    assert np.max(np.abs(e)) < 5e-3


def test_chemofluidic_tracks_half_hertz_sine_with_constant_reservoir():
    """Fig. 4-3a conditions: 0.5 Hz, 15 mm about mid-stroke, reservoir held at 1 MPa."""
    rig = ch4_rig()
    h = product_specific_enthalpy(rig)
    mid = rig.cylinder.stroke / 2
    y0 = [mid, 0.0, 4.0e5, equilibrium_pressure_b(4.0e5, rig)]
    ctl = ChemofluidicSlidingModeController(rig, GAINS)
    t, x, xd, area = track_sampled(ctl, rig, lambda q: sine_reference(q, 0.015, 0.5, mid), 4.0, y0, RESERVOIR,
                                   chemofluidic=True, h=h)
    rms = np.sqrt(np.mean((x - xd)[t >= 2.0] ** 2))
    assert rms < 0.5e-3
