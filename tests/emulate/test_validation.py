"""Ch. II validation emulator and the single-volume truth plant (pipeline.emulate.validation).

Checks against closed forms (a single pulse into a rigid volume, the heating
slope of the vessel, FIGURES.md's numbers), conservation of the peroxide and
of the tracked gas mass, an independent scipy solve_ivp integration of the
plant equations, the water calibration fit, determinism, channel names and
that every truth effect changes the truth.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from pipeline.emulate import chemofluidic_plant as plant
from pipeline.emulate import validation as val
from pipeline.log import CHANNELS
from pipeline.physics.orifice import orifice_mass_flow
from pipeline.physics.params import load_rig, with_overrides
from pipeline.physics.thermochem import heat_of_decomposition

EXP = {e.name: e for e in val.EXPERIMENTS}
NONE = val.ValidationTruthEffects.none()
DT = 1e-3


def _short(name: str, duration: float):
    return dataclasses.replace(EXP[name], duration=duration)


def _lossless_hot(rig, **extra):
    """Rig without the eq. (44) loss and with a bed so hot that eq. (23) is instantaneous (tau ~ 2 ns)."""
    return with_overrides(rig, {"products.chamber_heat_loss": 0.0, "propellant.catalyst_temperature": 600.0,
                                **extra})


def _c_star(prop) -> float:
    root = math.sqrt(2.0 * prop.density)
    c1 = prop.inlet_discharge_coefficient * root * prop.inlet_area
    c2 = prop.catalyst_discharge_coefficient * root * prop.catalyst_area
    return c1 * c2 / math.sqrt(c1 * c1 + c2 * c2)


def _run(rig, c, volume, inlet, exhaust=None, p0=None, t_bed=None, n_sub=val.N_SUBSTEPS):
    n = inlet.size
    exhaust = np.zeros(n) if exhaust is None else exhaust
    vol = np.full(n, volume) if np.ndim(volume) == 0 else volume
    rate = np.append(np.diff(vol) / DT, 0.0)
    return plant.run_single_volume(inlet, exhaust, vol, rate, np.full(n, rig.propellant.tank_pressure), DT, n_sub,
                                   rig.atmospheric_pressure if p0 is None else p0, c.ambient_temperature,
                                   rig.propellant.catalyst_temperature if t_bed is None else t_bed,
                                   rig.propellant, c)


# ------------------------------------------------------------------------------------ closed forms


@pytest.mark.parametrize("volume", [14.5e-6, 58e-6])
def test_single_pulse_matches_closed_form(volume):
    """Lossless rigid volume, instantaneous decomposition, ideal valve:
    dP/dt = a sqrt(P_t - P), a = (gamma-1) h_in C*/V  =>  P(T) = P_t - (sqrt(P_t - P_0) - a T/2)^2."""
    rig = _lossless_hot(load_rig("ch2_cylinder"))
    c = plant.plant_constants(rig)
    inlet = np.zeros(301)
    inlet[100:150] = 1.0  # 50 ms
    out = _run(rig, c, volume, inlet)
    prop, gas = rig.propellant, rig.products.gas
    h_in = plant.inflow_specific_enthalpy(rig)
    a = (gas.gamma - 1.0) * h_in * _c_star(prop) / volume
    pt, p0 = prop.tank_pressure, rig.atmospheric_pressure
    expected = pt - (math.sqrt(pt - p0) - a * 0.05 / 2.0) ** 2
    assert out[-1, 0] == pytest.approx(expected, rel=2e-6)
    # the energy closes on the injected mass: dP = (gamma-1) h_in m_in / V
    assert out[-1, 0] - p0 == pytest.approx((gas.gamma - 1.0) * h_in * out[-1, 8] / volume, rel=1e-9)


@pytest.mark.parametrize("volume, figure", [(14.5e-6, 0.5e6), (58e-6, 0.13e6)])
def test_single_pulse_against_figures_md(volume, figure):
    """FIGURES.md: one 50 ms pulse at 2.07 MPa raises 14.5 cm3 by ~0.5 MPa and 58 cm3 by ~0.13 MPa (no losses),
    counting the decomposition heat (1 - k_cat) dH_r only (liquid term removed: T_in at the 0 degC reference)."""
    rig = _lossless_hot(load_rig("ch2_cylinder"), **{"propellant.inlet_temperature": 273.15})
    c = plant.plant_constants(rig)
    inlet = np.zeros(301)
    inlet[100:150] = 1.0
    rise = _run(rig, c, volume, inlet)[-1, 0] - rig.atmospheric_pressure
    assert rise == pytest.approx(figure, rel=0.10)


def test_vessel_heating_slope_against_figures_md():
    """FIGURES.md: the 300 cm3 vessel heats at about 280 kPa/s before losses at a 589 kPa drop."""
    rig = _lossless_hot(load_rig("ch2_vessel"), **{"propellant.inlet_temperature": 273.15})
    c = plant.plant_constants(rig)
    p0 = rig.propellant.tank_pressure - 589e3
    out = _run(rig, c, rig.volume, np.ones(21), p0=p0)
    slope = (out[20, 0] - out[0, 0]) / 0.020
    assert slope == pytest.approx(280e3, rel=0.02)
    prop = rig.propellant
    exact = ((rig.products.gas.gamma - 1.0) * (1.0 - prop.catalyst_heat_loss)
             * heat_of_decomposition(prop.mass_fraction_h2o2) * _c_star(prop) * math.sqrt(589e3) / rig.volume)
    assert slope == pytest.approx(exact, rel=5e-3)  # the 20 ms average of a slowly falling slope


# ------------------------------------------------------------------------------------ conservation


def test_peroxide_and_gas_mass_are_conserved():
    """Peroxide in = decomposed + held in the pack; without outflow the gas gains exactly the decomposed mass."""
    log = val.simulate(EXP["ch2_cyl_1in_pulses"])
    md = log.metadata
    assert md["mass_in_total"] == pytest.approx(md["mass_decomposed_total"] + md["catalyst_mass_end"], rel=1e-12)
    assert md["mass_in_total"] > 4 * 1e-5  # four pulses of ~12 mg went in
    setup = val.truth_setup(EXP["ch2_cyl_1in_pulses"], val.ValidationTruthEffects(leak_area=0.0))
    inlet = np.zeros(1500)
    inlet[100:150] = 1.0
    out = _run(setup.rig, setup.constants, 15e-6, inlet, t_bed=setup.bed_temperature)
    assert out[-1, 7] - out[0, 7] == pytest.approx(out[-1, 9], rel=1e-9)
    assert out[-1, 8] == pytest.approx(out[-1, 9] + out[-1, 4], rel=1e-12)


# ------------------------------------------------------------------------------------ solve_ivp reference


def _reference_rhs(rig, c, volume_fn, inlet_fn, exhaust_fn):
    """The truth plant's equations written out independently (module docstring of chemofluidic_plant)."""
    prop, gas = rig.propellant, rig.products.gas
    root = math.sqrt(2.0 * prop.density)
    dh = float(heat_of_decomposition(prop.mass_fraction_h2o2))
    ru = 8.314462618
    cp, r, g = c.specific_heat, gas.gas_constant, gas.gamma

    def rhs(t, s):
        p, m, tw, tb, mc, ui, ue, m_in = s
        v, vdot = volume_fn(t)
        dui = (inlet_fn(t) - ui) / c.inlet_time_constant
        due = (exhaust_fn(t) - ue) / c.exhaust_time_constant
        p_tank = prop.tank_pressure * c.tank_ullage_volume / (c.tank_ullage_volume + m_in / prop.density)
        dp = p_tank - p
        c1 = prop.inlet_discharge_coefficient * root * prop.inlet_area
        c2 = prop.catalyst_discharge_coefficient * root * prop.catalyst_area * (
            c.catalyst_area_factor + c.catalyst_area_drift * t)
        c0 = c1 * c2 / math.sqrt(c1 * c1 + c2 * c2)
        mdot_in = 0.0
        if dp > 0.0:
            c1 *= (dp * (c0 / c1) ** 2 / c.inlet_cd_reference_pressure) ** c.inlet_cd_exponent
            mdot_in = ui * c1 * c2 / math.sqrt(c1 * c1 + c2 * c2) * math.sqrt(dp)
        rate = prop.pre_exponential_factor * math.exp(-prop.activation_energy / (ru * tb))
        mdot_d = rate * mc
        q_d = dh * mdot_d
        h_cat = mdot_in * prop.specific_heat * (prop.inlet_temperature - 273.15) + (1.0 - prop.catalyst_heat_loss) * q_d
        t_gas = p * v / (m * r)
        eff = ue * c.exhaust_discharge_coefficient * c.exhaust_max_area + c.leak_area
        h_out = float(orifice_mass_flow(eff, p, c.atmospheric_pressure, c.valve_gas_temperature, r, g)) \
            * c.specific_enthalpy
        m_out = h_out / (cp * (t_gas if h_out > 0.0 else c.ambient_temperature))
        t_phys = c.ambient_temperature + c.temperature_scale * (t_gas - c.ambient_temperature)
        q = c.wall_gas_conductance * (t_phys - tw)
        dtw = (q - c.wall_outer_conductance * (tw - c.ambient_temperature)) / c.wall_heat_capacity
        dtb = (prop.catalyst_heat_loss * q_d - c.bed_conductance * (tb - c.ambient_temperature)) / c.bed_heat_capacity
        dpdt = ((g - 1.0) * (h_cat - h_out - q) - g * p * vdot) / v
        return [dpdt, mdot_d - m_out, dtw, dtb, mdot_in - mdot_d, dui, due, mdot_in]

    return rhs


def test_truth_plant_matches_solve_ivp():
    """Moving piston, two pulses and an exhaust opening with every plant effect on, against DOP853 at rtol 1e-10."""
    exp = EXP["ch2_cyl_variable_stroke"]
    setup = val.truth_setup(exp, val.ValidationTruthEffects(transport_delay=0.0))
    rig, c = setup.rig, setup.constants
    n = 1201
    t = np.arange(n) * DT
    st = exp.settings
    inlet = val._schedule(t, [[0.10, 0.15], [0.40, 0.45]])
    exhaust = val._schedule(t, [[0.80, 0.92]])
    cyl = rig.cylinder
    w = 2.0 * math.pi * st["stroke_frequency"]

    def volume_fn(tt):
        x = st["stroke_mean"] - st["stroke_amplitude"] * math.cos(w * tt)
        return cyl.dead_volume_a + cyl.area_a * x, cyl.area_a * st["stroke_amplitude"] * w * math.sin(w * tt)

    x, _ = val.stroke_trajectory(t, st)
    volume = cyl.dead_volume_a + cyl.area_a * x
    out = _run(rig, c, volume, inlet, exhaust, t_bed=setup.bed_temperature)

    def step_fn(windows):
        return lambda tt: 1.0 if any(a <= tt < b for a, b in windows) else 0.0

    rhs = _reference_rhs(rig, c, volume_fn, step_fn([[0.10, 0.15], [0.40, 0.45]]), step_fn([[0.80, 0.92]]))
    p0 = rig.atmospheric_pressure
    s0 = [p0, p0 * volume[0] / (rig.products.gas.gas_constant * c.ambient_temperature), c.ambient_temperature,
          setup.bed_temperature, 0.0, 0.0, 0.0, 0.0]
    edges = [0.0, 0.10, 0.15, 0.40, 0.45, 0.80, 0.92, 1.2]
    ts, ps = [], []
    for a, b in zip(edges[:-1], edges[1:]):
        sel = (t >= a - 1e-12) & (t <= b + 1e-12)
        sol = solve_ivp(rhs, (a, b), s0, method="DOP853", t_eval=t[sel], rtol=1e-10, atol=1e-12)
        assert sol.success
        ts.append(sol.t)
        ps.append(sol.y[0])
        s0 = sol.y[:, -1]
    t_ref = np.concatenate(ts)
    p_ref = np.concatenate(ps)
    idx = np.rint(t_ref / DT).astype(int)
    assert np.max(np.abs(out[idx, 0] - p_ref)) < 2e-5 * np.max(p_ref)
    assert np.max(out[:, 0]) > 3 * p0  # the run did something: two pulses
    assert out[-1, 4] == pytest.approx(float(s0[4]), rel=1e-3, abs=1e-12)  # undecomposed peroxide


# ------------------------------------------------------------------------------------ effects


def test_cold_pack_lags_and_warms():
    """A bed below the model's 350 K decomposes with a longer lag; the total rise is (nearly) the same, the bed warms."""
    rig = with_overrides(load_rig("ch2_cylinder"), {"products.chamber_heat_loss": 0.0})
    inlet = np.zeros(2001)
    inlet[100:150] = 1.0
    nominal = _run(rig, plant.plant_constants(rig), 15e-6, inlet)
    bed = plant.plant_constants(rig, bed_heat_capacity=2.5, bed_conductance=0.1)
    cold = _run(rig, bed, 15e-6, inlet, t_bed=320.0)

    def t50(p):
        rise = p - p[0]
        return np.argmax(rise >= 0.5 * rise[-1]) * DT

    assert t50(cold[:, 0]) > t50(nominal[:, 0]) + 0.1  # tau 0.28 s at 320 K against 9 ms at 350 K
    assert cold[-1, 0] == pytest.approx(nominal[-1, 0], rel=0.05)
    # warmed by k_cat Q_D: against the same bed without the pulse, C_b dD/dt = k_cat Q_D - G_b D, so
    # D(end) lies between e^{-G_b t/C_b} and 1 times k_cat dH_r m_decomposed / C_b
    idle = _run(rig, bed, 15e-6, np.zeros(2001), t_bed=320.0)
    warmed = cold[-1, 3] - idle[-1, 3]
    prop = rig.propellant
    full = prop.catalyst_heat_loss * heat_of_decomposition(prop.mass_fraction_h2o2) * cold[-1, 9] / 2.5
    assert full * math.exp(-0.1 * 2.0 / 2.5) < warmed < full


def test_dynamic_wall_decay_fades_while_eq44_decay_is_linear():
    exp = _short("ch2_vessel_open_1s", 16.0)
    nominal = val.simulate(exp, NONE).channel("truth/pressure_vessel")
    wall = val.simulate(exp, val.ValidationTruthEffects.only("vessel_wall_heat_capacity")).channel(
        "truth/pressure_vessel")
    i = lambda s: int(round(s * 1000))  # noqa: E731
    # eq. (44): constant loss, constant slope after the valve closed (t = 2 s)
    s1 = (nominal[i(6)] - nominal[i(3)]) / 3.0
    s2 = (nominal[i(12)] - nominal[i(9)]) / 3.0
    assert s1 == pytest.approx(s2, rel=1e-3)
    assert s1 < 0.0
    # dynamic wall: the loss fades as the gas cools
    w1 = (wall[i(6)] - wall[i(3)]) / 3.0
    w2 = (wall[i(15)] - wall[i(12)]) / 3.0
    assert w1 < w2 < 0.0
    assert wall[-1] > load_rig("ch2_vessel").atmospheric_pressure


EFFECT_EXPERIMENT = {
    "tank_ullage_volume": "ch2_vessel_open_5s",  # needs a lot of liquid out of the tank
    "exhaust_valve_time_constant": "ch2_cyl_1in_exhaust",
    "exhaust_cd_scatter": "ch2_cyl_1in_exhaust",
    "vessel_wall_heat_capacity": "ch2_vessel_open_1s",
}


@pytest.mark.parametrize("effect", val.ValidationTruthEffects.SWITCHES)
def test_each_effect_changes_the_truth(effect):
    exp = _short(EFFECT_EXPERIMENT.get(effect, "ch2_cyl_1in_pulses"), 6.0 if effect == "tank_ullage_volume" else 1.5)
    col = "truth/pressure_vessel" if exp.kind == "fixed_vessel" else "truth/pressure_a"
    base = val.simulate(exp, NONE).channel(col)
    changed = val.simulate(exp, val.ValidationTruthEffects.only(effect)).channel(col)
    assert np.max(np.abs(changed - base)) > 10.0  # Pa


# ------------------------------------------------------------------------------------ water calibration


def _openings(log):
    op = log.channel("inlet_valve")
    starts = np.flatnonzero(np.diff(op) > 0) + 1
    ends = np.flatnonzero(np.diff(op) < 0) + 1
    return list(zip(starts, ends))


def _fit_cd(log, area, density, p_atm):
    dps, flows = [], []
    for a, b in _openings(log):
        dps.append(np.mean(log.channel("pressure_tank")[a:b]) - p_atm)
        flows.append(log.channel("mass_flow_inlet")[a])
    dps, flows = np.array(dps), np.array(flows)
    basis = area * np.sqrt(2.0 * density * dps)
    cd = float(np.sum(basis * flows) / np.sum(basis * basis))  # least squares of eq. (4), constant C_d
    return cd, dps, flows / basis


def test_water_calibration_recovers_cd():
    exp = EXP["ch2_water_calibration"]
    rig = load_rig("ch2_vessel")
    p_atm = rig.atmospheric_pressure
    # nominal truth: the fit returns the rig's (Table 2-1) C_d to the scale's precision
    cd, _, _ = _fit_cd(val.simulate(exp, NONE), rig.propellant.inlet_area, val.WATER_DENSITY, p_atm)
    assert cd == pytest.approx(rig.propellant.inlet_discharge_coefficient, rel=2e-3)
    # truth: C_d rises with the pressure drop, so the constant-C_d residual trends upwards
    log = val.simulate(exp)
    setup = val.truth_setup(exp, val.ValidationTruthEffects())
    cd, dps, per_point = _fit_cd(log, rig.propellant.inlet_area, val.WATER_DENSITY, p_atm)
    truth_cd = setup.rig.propellant.inlet_discharge_coefficient * setup.rig.propellant.inlet_area \
        / rig.propellant.inlet_area * (dps / 3e5) ** 0.02
    assert cd == pytest.approx(float(np.mean(truth_cd)), rel=0.01)
    assert np.polyfit(np.log(dps), per_point, 1)[0] > 0.0
    # the measured flow is the collected mass over the commanded 5 s (scale noise ~2 mg of ~0.5-1 g)
    truth_flow = log.channel("truth/mass_flow_inlet")
    for a, b in _openings(log):
        collected = np.sum(truth_flow[a:b + 3000]) * DT
        assert log.channel("mass_flow_inlet")[a] * 5.0 == pytest.approx(collected, abs=1e-5)
    assert len(json.loads(log.metadata["collected_mass"])) == 10


# ------------------------------------------------------------------------------------ log contract


EXPECTED = {
    "fixed_vessel": {"pressure_vessel", "pressure_tank", "inlet_valve", "truth/pressure_vessel",
                     "truth/mass_flow_inlet"},
    "held_cylinder": {"pressure_a", "pressure_tank", "inlet_valve", "exhaust_valve", "position", "truth/pressure_a",
                      "truth/temperature_a", "truth/position", "truth/velocity", "truth/mass_flow_inlet"},
    "water_calibration": {"pressure_tank", "inlet_valve", "mass_flow_inlet", "truth/mass_flow_inlet"},
}
EXPECTED["variable_stroke"] = EXPECTED["held_cylinder"]


@pytest.mark.parametrize("name", ["ch2_vessel_open_1s", "ch2_cyl_1in_exhaust", "ch2_cyl_variable_stroke"])
def test_channels_and_metadata(name):
    exp = _short(name, 1.0)
    log = val.simulate(exp)
    assert set(log.data.columns) == EXPECTED[exp.kind]
    assert set(log.data.columns) <= set(CHANNELS)
    assert np.allclose(np.diff(log.time), 1e-3)
    assert len(log.time) == 1001
    for key in ("rig", "experiment", "kind", "mode", "figures", "seed", "duration", "sample_rate", "description",
                "software_version", "truth_effects", "truth_parameters"):
        assert key in log.metadata
    assert json.loads(log.metadata["truth_effects"]) == dataclasses.asdict(val.ValidationTruthEffects())
    assert log.metadata["mode"] == "open_loop"
    if exp.kind == "variable_stroke":
        x, v = val.stroke_trajectory(log.time, exp.settings)
        assert np.allclose(log.channel("truth/position"), x)
        assert np.std(log.channel("position") - x) < 5e-5  # potentiometer noise 20 um


def test_catalogue_covers_figures():
    figures = {f for e in val.EXPERIMENTS for f in e.figures}
    assert {"2-5", "2-6a", "2-6b", "2-6c", "2-6d", "2-6e", "2-6f", "2-7a", "2-7b", "2-8a", "2-8b", "2-9"} <= figures
    assert {e.kind for e in val.EXPERIMENTS} == set(val.KINDS)
    assert "csv" in EXP["ch2_vessel_open_1s"].formats and "csv" in EXP["ch2_cyl_1in_pulses"].formats


def test_deterministic():
    exp = _short("ch2_cyl_1in_pulses", 1.0)
    a, b = val.simulate(exp), val.simulate(exp)
    assert a.data.equals(b.data)
    c = val.simulate(dataclasses.replace(exp, seed=exp.seed + 1))
    assert not np.array_equal(a.channel("pressure_a"), c.channel("pressure_a"))  # sensor noise moves
