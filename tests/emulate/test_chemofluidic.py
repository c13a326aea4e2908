"""Ch. IV centralized chemofluidic servo emulator (pipeline.emulate.chemofluidic) and its truth plant.

The servo plant's integrator against scipy solve_ivp on the same equations,
the nominal plant against the energy observer (they must agree when every
effect is off), reservoir regulation by the predictive controller, SMC
tracking of the 0.5 Hz, 15 mm sine with sensors and with the observer,
peroxide conservation, determinism, channel names and that every truth effect
changes the truth.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from pipeline.emulate import chemofluidic as chemo
from pipeline.emulate import chemofluidic_plant as plant
from pipeline.log import CHANNELS
from pipeline.physics.params import load_rig, with_overrides
from pipeline.physics.chamber import chamber_volumes
from pipeline.physics.thermochem import arrhenius_time_constant, heat_of_decomposition
from pipeline.physics.valve import NOMINAL_SPOOL

EXP = {e.name: e for e in chemo.EXPERIMENTS}
NONE = chemo.ChemofluidicTruthEffects.none()
DT = 1e-3


@pytest.fixture(scope="module")
def sine_runs():
    """The 0.5 Hz, 15 mm catalogue runs (sensors, observer) and the sensors run on the nominal plant."""
    sensors = EXP["chemo_sine_0p5hz_sensors"]
    # the plant-vs-observer check needs the observer's own start (atmospheric chambers), not the
    # catalogue's trapped-gas start that tests convergence
    vented = dataclasses.replace(sensors, settings={**sensors.settings, "initial_chamber_pressure_a": 101325.0})
    return {"sensors": chemo.simulate(sensors),
            "observer": chemo.simulate(EXP["chemo_sine_0p5hz_observer"]),
            "nominal": chemo.simulate(vented, NONE)}


def _tracking_rms(log, start=2.5):
    sel = log.time >= start
    e = log.channel("truth/position")[sel] - log.channel("position_desired")[sel]
    return float(np.sqrt(np.mean(e * e)))


# ------------------------------------------------------------------------------------ integrator


def test_servo_plant_matches_solve_ivp():
    """Open loop (ideal spool driven by a prescribed spool position, inlet pulses), every smooth effect on,
    against DOP853 at rtol 1e-10 integrating the catalyst and the valve lag continuously."""
    rig = with_overrides(load_rig("ch4_centralized"), {"load.coulomb_friction": 0.0})  # no stick-slip events
    c = plant.plant_constants(
        rig, inlet_time_constant=1.5e-3, bed_heat_capacity=2.5, bed_conductance=0.1, wall_heat_capacity=30.0,
        wall_outer_conductance=0.1, reservoir_wall_heat_capacity=100.0, reservoir_wall_outer_conductance=0.15,
        leak_area=5e-10, reservoir_leak_area=5e-10, inlet_cd_exponent=0.02, tank_ullage_volume=250e-6,
        catalyst_area_factor=0.95, catalyst_area_drift=-1e-3, spool_cd_drop=0.4, spool_cd_scale=0.05,
        tube_area=1.2e-6)
    cyl, prop = rig.cylinder, rig.propellant
    y0 = np.zeros(len(plant.SERVO_STATES))
    x0 = 0.05
    va, vb = chamber_volumes(x0, cyl)
    r = c.gas_constant
    y0[:] = [1.0e6, 1.0e6 * rig.volume / (r * 1000.0), 300.0, 4e5, 4e5 * va / (r * 600.0), 300.0,
             4.5e5, 4.5e5 * vb / (r * 600.0), 300.0, x0, 0.0, 335.0]
    slots = 30  # inputs held for 10 ms each
    spool = 0.9e-3 * np.sin(2 * np.pi * 4.0 * np.arange(slots) * 0.01)
    inlet = np.array([1.0 if (k % 6) in (0, 1) else 0.0 for k in range(slots)])

    y = y0.copy()
    aux = np.zeros(len(plant.SERVO_AUX))
    traj = [y.copy()]
    for k in range(slots):
        for _ in range(10):
            plant.servo_advance(y, aux, inlet[k], spool[k], True, prop.tank_pressure, DT, chemo.N_SUBSTEPS, 1,
                                rig.volume, prop, cyl, rig.load, rig.valve, NOMINAL_SPOOL, c)
        traj.append(y.copy())
    traj = np.array(traj)

    dh = float(heat_of_decomposition(prop.mass_fraction_h2o2))
    rates = np.empty(len(plant.SERVO_STATES))

    def rhs_for(k):
        area = plant.truth_valve_area(spool[k], rig.valve, c)

        def rhs(t, s):
            yy, m_cat, u, vol_out = s[:12], s[12], s[13], s[14]
            p_tank = plant.tank_pressure(prop.tank_pressure, c.tank_ullage_volume, vol_out)
            factor = c.catalyst_area_factor + c.catalyst_area_drift * t
            mdot_in = u * plant.truth_inlet_mass_flow(prop, factor, c.inlet_cd_exponent,
                                                      c.inlet_cd_reference_pressure, p_tank, yy[plant.JPR])
            mdot_d = m_cat / arrhenius_time_constant(prop.pre_exponential_factor, prop.activation_energy,
                                                           yy[plant.JTB])
            q_d = dh * mdot_d
            h_cat = mdot_in * prop.specific_heat * (prop.inlet_temperature - 273.15) \
                + (1.0 - prop.catalyst_heat_loss) * q_d
            plant.servo_rhs(np.ascontiguousarray(yy), rates, area, h_cat, mdot_d, q_d, prop.catalyst_heat_loss,
                            rig.volume, cyl, rig.load, c)
            return np.concatenate([rates, [mdot_in - mdot_d, (inlet[k] - u) / c.inlet_time_constant,
                                           mdot_in / prop.density]])
        return rhs

    s = np.concatenate([y0, [0.0, 0.0, 0.0]])
    ref = [s[:12].copy()]
    for k in range(slots):
        sol = solve_ivp(rhs_for(k), (k * 0.01, (k + 1) * 0.01), s, method="DOP853", rtol=1e-10, atol=1e-14)
        assert sol.success
        s = sol.y[:, -1]
        ref.append(s[:12].copy())
    ref = np.array(ref)
    for j, tolerance in ((plant.JPR, 2.0), (plant.JPA, 2.0), (plant.JPB, 2.0), (plant.JX, 1e-7)):  # Pa, m
        assert np.max(np.abs(traj[:, j] - ref[:, j])) < tolerance, plant.SERVO_STATES[j]
    assert np.ptp(ref[:, plant.JX]) > 2e-3  # the piston moved
    assert np.ptp(ref[:, plant.JPR]) > 5e4  # the reservoir was charged and drawn


# ------------------------------------------------------------------------------------ closed loop


def test_nominal_plant_agrees_with_the_observer(sine_runs):
    """Every effect off: the plant is the observer's model, so the estimate follows the truth closely."""
    log = sine_runs["nominal"]
    sel = log.time >= 2.0
    for ch in "ab":
        err = log.channel(f"estimate/pressure_{ch}")[sel] - log.channel(f"truth/pressure_{ch}")[sel]
        assert np.max(np.abs(err)) < 15e3
    assert _tracking_rms(log) < 0.3e-3  # 2% of the 15 mm amplitude


def test_smc_tracks_half_hertz_sine_with_sensors_and_observer(sine_runs):
    # 20 % of the amplitude with sensors; the observer-fed loop starts with its observer 374 kPa below the
    # trapped chamber gas and, the spool sealing the chambers in its overlap, keeps part of that error
    # (issue 13: measured 4.0 mm RMS on the shipped run): 1/3 of the amplitude
    for mode, bound in (("sensors", 3e-3), ("observer", 5e-3)):
        log = sine_runs[mode]
        rms = _tracking_rms(log)
        assert rms < bound, f"{mode}: tracking RMS {rms * 1e3:.2f} mm"
        # the reference was followed, not just sat on: the piston swept most of the 30 mm
        sel = log.time >= 2.5
        assert np.ptp(log.channel("truth/position")[sel]) > 0.8 * 0.030


def test_predictive_controller_regulates_the_reservoir(sine_runs):
    """Fig. 4-3e: the reservoir rises quickly, then is regulated close to its set point.

    Band: +/-5% of the set point.  One 10 ms pulse adds b mdot T_s = 13 kPa once
    decomposed, and the loop sees the reservoir through 15 ms of transport, the
    30 Hz transducer filter (~7 ms) and a bed lag of ~46 ms (335 K), about seven
    switching slots, so a few pulses of overshoot, ~50 kPa, are expected.
    """
    for mode in ("sensors", "observer"):
        log = sine_runs[mode]
        p = log.channel("truth/pressure_reservoir")
        pd = log.channel("pressure_reservoir_desired")
        reached = np.flatnonzero(p >= 0.95 * pd)
        assert reached.size and log.time[reached[0]] < 1.2
        sel = log.time >= 1.5
        assert np.max(np.abs(p[sel] - pd[sel])) < 0.05 * chemo.RESERVOIR_SET_POINT
        inlet = log.channel("inlet_valve")
        assert 0.05 < np.mean(inlet[sel]) < 0.95  # it is regulating, not stuck open or closed


def test_peroxide_is_conserved(sine_runs):
    md = sine_runs["sensors"].metadata
    assert md["mass_in_total"] == pytest.approx(md["mass_decomposed_total"] + md["catalyst_mass_end"], rel=1e-12)
    # what went through the valve is what the log says flowed
    log = sine_runs["sensors"]
    logged = np.sum(log.channel("truth/mass_flow_inlet")) * DT
    assert logged == pytest.approx(md["mass_in_total"], rel=0.01)


# ------------------------------------------------------------------------------------ log contract


def test_channels_modes_and_metadata(sine_runs):
    common = {"position", "velocity", "acceleration", "position_desired", "pressure_reservoir",
              "pressure_reservoir_desired", "pressure_tank", "inlet_valve", "spool_command", "spool_position",
              "valve_area", "truth/position", "truth/velocity", "truth/acceleration", "truth/pressure_a",
              "truth/pressure_b", "truth/pressure_reservoir", "truth/temperature_a", "truth/temperature_b",
              "truth/valve_area", "truth/mass_flow_inlet", "estimate/pressure_a", "estimate/pressure_b"}
    assert set(sine_runs["sensors"].data.columns) == common | {"pressure_a", "pressure_b"}
    assert set(sine_runs["observer"].data.columns) == common
    for log in sine_runs.values():
        assert set(log.data.columns) <= set(CHANNELS)
        assert np.allclose(np.diff(log.time), DT)
        for key in ("rig", "experiment", "kind", "mode", "figures", "seed", "duration", "sample_rate",
                    "description", "software_version", "truth_effects", "truth_parameters", "smc_gains"):
            assert key in log.metadata
    assert json.loads(sine_runs["sensors"].metadata["truth_effects"]) == dataclasses.asdict(
        chemo.ChemofluidicTruthEffects())
    log = sine_runs["sensors"]
    # the logged valve area is the measured spool position through spool_to_area (what the observer is fed)
    s = log.channel("spool_position")
    v = load_rig("ch4_centralized").valve
    expected = np.sign(s) * v.max_area * np.clip((np.abs(s) - v.overlap) / (v.max_spool - v.overlap), 0.0, 1.0)
    assert np.allclose(log.channel("valve_area"), expected, rtol=0, atol=1e-15)
    assert np.all(np.isin(log.channel("inlet_valve"), (0.0, 1.0)))


def test_catalogue_covers_figures():
    figures = {f for e in chemo.EXPERIMENTS for f in e.figures}
    assert {"4-2", "4-3", "4-4", "4-5", "4-6"} <= figures
    for f in ("4-3", "4-4", "4-5", "4-6"):
        assert {e.mode for e in chemo.EXPERIMENTS if f in e.figures} == {"sensors", "observer"}


def test_deterministic():
    exp = dataclasses.replace(EXP["chemo_square_0p5hz_observer"], duration=2.0)
    a, b = chemo.simulate(exp), chemo.simulate(exp)
    assert a.data.equals(b.data)
    c = chemo.simulate(dataclasses.replace(exp, seed=exp.seed + 1))
    assert not np.array_equal(a.channel("position"), c.channel("position"))


@pytest.mark.parametrize("effect", chemo.ChemofluidicTruthEffects.SWITCHES)
def test_each_effect_changes_the_truth(effect):
    exp = dataclasses.replace(EXP["chemo_sine_1hz_sensors"], duration=2.0)
    base = chemo.simulate(exp, NONE)
    changed = chemo.simulate(exp, chemo.ChemofluidicTruthEffects.only(effect))
    diff = max(np.max(np.abs(changed.channel(f"truth/pressure_{ch}") - base.channel(f"truth/pressure_{ch}")))
               for ch in ("a", "b", "reservoir"))
    assert diff > 10.0  # Pa


def test_reference_starts_from_rest_at_tracking_start():
    for name in ("chemo_sine_1hz_sensors", "chemo_square_0p5hz_sensors"):
        ref = chemo.reference_trajectory(EXP[name])
        before = ref(chemo.TRACKING_START - 1e-6)
        after = ref(chemo.TRACKING_START + 1e-6)
        assert before[0] == pytest.approx(chemo.MID_STROKE - 0.015)
        assert after[0] == pytest.approx(before[0], abs=1e-8)
        assert abs(after[1]) < 1e-3 and before[1] == 0.0
        # half a period (sine) or one edge time (square) later it is at the top, x_m + A
        later = 0.5 / EXP[name].settings["frequency"] if "sine" in name else chemo.SQUARE_EDGE_TIME
        assert ref(chemo.TRACKING_START + later)[0] == pytest.approx(chemo.MID_STROKE + 0.015, abs=1e-9)
