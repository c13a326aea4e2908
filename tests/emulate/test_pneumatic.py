"""Ch. III closed-loop emulator: tracking, the log's contract, determinism, effect switches."""

import dataclasses
import json

import numpy as np
import pandas as pd
import pytest

from pipeline import __version__
from pipeline.emulate import pneumatic as pn
from pipeline.emulate.pneumatic_plant import IMA, IMB, PneumaticTruthEffects, initial_state, plant_parameters, plant_rhs
from pipeline.log import CHANNELS
from pipeline.observe.energy import energy_observer_pneumatic
from pipeline.physics.load import pneumatic_force

EXPERIMENTS = {e.name: e for e in pn.EXPERIMENTS}
REQUIRED_METADATA = ("rig", "experiment", "kind", "mode", "figures", "seed", "duration", "sample_rate",
                     "description", "software_version", "truth_effects")


def short(name: str, duration: float = 0.6, preroll: float = 0.3, **settings) -> "pn.Experiment":
    exp = EXPERIMENTS[name]
    return dataclasses.replace(exp, duration=duration, settings={**exp.settings, "preroll": preroll, **settings})


def tracking_rms(log, settle: float = 1.0) -> float:
    t = log.time
    e = (log.channel("truth/position") - log.channel("position_desired"))[t >= settle]
    return float(np.sqrt(np.mean(e * e)))


@pytest.fixture(scope="module")
def sine_logs():
    return {mode: pn.simulate(EXPERIMENTS[f"pneu_sine_0p5hz_{mode}"]) for mode in ("sensors", "observer")}


def test_smc_tracks_a_half_hertz_sine_with_sensors_and_with_the_observer(sine_logs):
    """30 mm, 0.5 Hz sine (Ch. III sec. 6, Figs. 3-3, 3-8): RMS error after the first second below 2 mm
    (1/15 of the amplitude; Fig. 3-8 shows desired and actual indistinguishable at plot scale), and the
    observer-fed loop within a factor 2 of the sensor-fed one ("essentially the same tracking")."""
    rms = {mode: tracking_rms(log) for mode, log in sine_logs.items()}
    assert rms["sensors"] < 2e-3
    assert rms["observer"] < 2e-3
    assert max(rms.values()) / min(rms.values()) < 2.0
    # and it really moved: the truth spans the +/-30 mm reference
    x = sine_logs["sensors"].channel("truth/position")
    assert np.ptp(x) > 0.055


def test_log_contract_columns_and_metadata(sine_logs):
    for mode, log in sine_logs.items():
        d = log.data
        assert set(d.columns) <= set(CHANNELS)
        assert ("pressure_a" in d.columns) == (mode == "sensors")
        assert ("pressure_b" in d.columns) == (mode == "sensors")
        for name in ("estimate/pressure_a", "estimate/pressure_b", "truth/pressure_a", "truth/temperature_b",
                     "truth/valve_area", "truth/force_disturbance", "valve_area", "spool_position",
                     "spool_command", "pressure_supply", "position", "velocity", "acceleration"):
            assert name in d.columns
        exp = EXPERIMENTS[log.metadata["experiment"]]
        assert len(d) == round(exp.duration * exp.sample_rate) + 1
        assert np.allclose(np.diff(log.time), 1.0 / exp.sample_rate)
        assert log.time[0] == 0.0
        for key in REQUIRED_METADATA:
            assert key in log.metadata
        assert log.metadata["mode"] == mode and log.metadata["software_version"] == __version__
        assert json.loads(log.metadata["truth_effects"]) == dataclasses.asdict(PneumaticTruthEffects())
        # the truth starts pressurised while the observer starts at atmospheric (Ch. III sec. 6)
        assert d["estimate/pressure_a"].iloc[0] == pn.OBSERVER_INITIAL_PRESSURE
        assert d["truth/pressure_a"].iloc[0] > 3e5 and d["truth/pressure_b"].iloc[0] > 3e5


def test_online_observer_equals_the_offline_observer_on_the_logged_channels(sine_logs):
    """The estimate/ channels are the energy observer fed with what the log records (so replaying
    the log reproduces them): position, velocity, commanded valve area, supply pressure."""
    log = sine_logs["observer"]
    pa, pb = energy_observer_pneumatic(log.time, log.channel("position"), log.channel("velocity"),
                                       log.channel("valve_area"), log.channel("pressure_supply"), pn.rig(),
                                       initial_pressure=pn.OBSERVER_INITIAL_PRESSURE)
    assert np.allclose(pa, log.channel("estimate/pressure_a"), rtol=1e-9, atol=1e-3)
    assert np.allclose(pb, log.channel("estimate/pressure_b"), rtol=1e-9, atol=1e-3)


def test_same_seed_gives_identical_logs_and_another_seed_does_not():
    exp = short("pneu_sine_2hz_sensors")
    a, b = pn.simulate(exp), pn.simulate(exp)
    pd.testing.assert_frame_equal(a.data, b.data, check_exact=True)
    assert a.metadata == b.metadata
    c = pn.simulate(dataclasses.replace(exp, seed=exp.seed + 1))
    assert not np.array_equal(a.channel("position"), c.channel("position"))


#: Measured on a 0.6 s pneu_sine_2hz_sensors run (seed of the catalogue), this effect only vs. all off:
#: (largest chamber-pressure change [Pa], largest position change [m]). Re-measured 2026-12-17 after the
#: run's start state became the text's (at rest, chamber A at 475 kPa; issue 13).
EFFECT_SIZE = {"heat_transfer_coefficient": (1321.0, 5.87e-5), "cd_falloff_fraction": (8240.0, 4.56e-4),
               "spool_bandwidth_hz": (22840.0, 5.69e-4), "dither_amplitude": (2423.0, 4.93e-5),
               "tube_length": (8389.0, 1.71e-4), "tube_loss_area": (5528.0, 3.24e-4),
               "static_friction_excess": (5894.0, 5.97e-5), "piston_leak_area": (164.3, 1.85e-5),
               "valve_null_leak_area": (1538.0, 6.89e-5), "mass_scatter": (2981.0, 7.01e-5),
               "friction_scatter": (6417.0, 1.59e-4), "cd_scatter": (4309.0, 2.52e-4)}


@pytest.mark.parametrize("effect", PneumaticTruthEffects.SWITCHES)
def test_each_effect_switch_changes_the_truth(effect):
    """Only this effect on vs. all off, same seed (same sensor noise): the true trajectory differs by the
    measured amount (within a factor 1.5: a switch wired to the wrong parameter or a changed model shows)."""
    exp = short("pneu_sine_2hz_sensors")
    off = pn.simulate(exp, PneumaticTruthEffects.none())
    on = pn.simulate(exp, PneumaticTruthEffects.only(effect))
    dp = max(np.max(np.abs(on.channel(f"truth/pressure_{c}") - off.channel(f"truth/pressure_{c}"))) for c in "ab")
    dx = np.max(np.abs(on.channel("truth/position") - off.channel("truth/position")))
    dp_measured, dx_measured = EFFECT_SIZE[effect]
    assert dp_measured / 1.5 < dp < 1.5 * dp_measured, dp
    assert dx_measured / 1.5 < dx < 1.5 * dx_measured, dx


def test_preroll_starts_from_a_static_equilibrium():
    """No net flow into either chamber and no net pressure force at the returned state."""
    for effects in (PneumaticTruthEffects(), PneumaticTruthEffects.none()):
        p = plant_parameters(pn.rig(), effects, seed=5)
        pa, pb, s = pn.static_equilibrium(p, 0.075)
        assert p.atmospheric_pressure < pa < p.supply_pressure and p.atmospheric_pressure < pb < p.supply_pressure
        y = initial_state(0.075, pa, pb, p, spool=s)
        from pipeline.emulate.pneumatic_plant import valve_effective_area

        q = p if p.valve_leak_area > 0 else p._replace(valve_leak_area=1e-12, piston_leak_area=0.0)
        dy = plant_rhs(y, s, 0.0, valve_effective_area(s, q), q)
        leak_flow = q.valve_leak_area * q.supply_pressure * 0.68 / 290.0  # choked leak flow scale [kg/s]
        assert abs(dy[IMA]) < 1e-6 * leak_flow and abs(dy[IMB]) < 1e-6 * leak_flow
        # far below the 10 N Coulomb friction (with a vanishing leak the force is steep in the spool)
        assert abs(pneumatic_force(pa, pb, p.atmospheric_pressure, p.cylinder)) < 1e-2


def test_disturbance_is_a_smooth_push_inside_its_windows():
    t = np.arange(0, 8, 1e-3)
    f = pn.disturbance_force(t, pn.DISTURBANCE_WINDOWS, 30.0, 0.15)
    outside = (t < 1.2) | ((t > 2.8) & (t < 5.2)) | (t > 6.5)
    assert np.all(f[outside] == 0.0)
    assert np.allclose(f[(t > 1.35) & (t < 2.65)], 30.0)
    assert np.allclose(f[(t > 5.35) & (t < 6.35)], 30.0)
    assert np.max(np.abs(np.diff(f))) < 30.0 * np.pi / 2 / 0.15 * 1e-3 * 1.001  # raised-cosine slope bound


def test_catalogue_entries_are_well_formed():
    names = [e.name for e in pn.EXPERIMENTS]
    assert len(names) == len(set(names))
    figures = {f for e in pn.EXPERIMENTS for f in e.figures}
    assert {"3-3", "3-4", "3-5", "3-6", "3-7", "3-8", "3-9", "3-10", "3-11"} <= figures
    for e in pn.EXPERIMENTS:
        assert e.kind in pn.KINDS and e.rig == "festo_slt20" and e.mode in ("sensors", "observer")
        assert e.name.startswith("pneu_") and e.name.endswith(e.mode)
    disturbed = EXPERIMENTS["pneu_sine_2hz_disturbance_sensors"]
    assert disturbed.duration >= 7.0
    assert sum(e.duration for e in pn.EXPERIMENTS) < 165.0  # 150 before the 30 s, 30 mm sweep (issue 13)
