"""Identification (pipeline.replay.identify): known parameters recovered from emulated logs.

What "known" means in each test (the emulator's truth plant has effects the
observer's model does not, so the true Cd of a full-effects run is not one
number):

- valve Cd: the truth plant's constant discharge coefficient (0.6, the
  nominal rig says 0.7) with the chamber thermodynamics of the model being
  fitted, i.e. isothermal chambers (wall heat transfer 3e4 W/(m^2 K): thermal
  time constant ~0.7 ms against a 500 ms period), the effects that change the
  effective area (Cd fall-off, tube loss, valve leaks) and the run-to-run
  scatter switched off.  The spool dynamics (2nd order, 100 Hz, zeta 0.7) and
  the dither stay ON: the commanded area leads the true one and the fit has
  to cope with it.
- Cd(opening): the truth's exponential law Cd_peak (1 - exp(-f/0.1)) with
  Cd_peak = 0.7 / (1 - 0.1 (1 - e^-10)) = 0.7778 (mean 0.7 over the opening).
- friction: the nominal plant (every effect off): B = 40 N s/m, F_c = 10 N of
  the rig; on a shipped (full-effects) run, the seeded truth values in the
  log's metadata.
- catalyst: the nominal Ch. II vessel model (every effect off) with a truth
  rig whose A_cat (6e-9 m^2, nominal 7e-9) or k_cat (0.15, nominal 0.08) differs.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from pipeline.emulate import pneumatic as pneu
from pipeline.emulate import validation
from pipeline.emulate.pneumatic_plant import PneumaticTruthEffects
from pipeline.emulate.sensors import second_order_lowpass
from pipeline.logformat import read_mcap_native
from pipeline.physics.params import load_rig, rig_sources
from pipeline.replay import identify as ident
from pipeline.replay.identify import (IdentificationError, discharge_coefficient_curve, identify,
                                      observer_error_before_after, sensor_filter, write_params)

DATASETS = Path(__file__).resolve().parents[2] / "datasets"
TRUE_CD = 0.6
ISOTHERMAL = dataclasses.replace(PneumaticTruthEffects.none(), heat_transfer_coefficient=3e4)


def _pneumatic(name: str, effects: PneumaticTruthEffects, rig_file: Path | None = None, duration: float = 6.0):
    exp = next(e for e in pneu.EXPERIMENTS if e.name == name)
    changes = {"duration": duration}
    if rig_file is not None:
        changes["rig"] = str(rig_file)
    return pneu.simulate(dataclasses.replace(exp, **changes), effects)


@pytest.fixture(scope="module")
def truth_cd_rig(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("rigs") / "festo_cd06.toml"
    path.write_text(f'base = "festo_slt20"\n[valve]\ndischarge_coefficient = "{TRUE_CD}"\n')
    return path


@pytest.fixture(scope="module")
def lagged_log(truth_cd_rig):
    """2 Hz sensors run, truth Cd 0.6, isothermal chambers, spool lag and dither on."""
    effects = dataclasses.replace(ISOTHERMAL, spool_bandwidth_hz=100.0, spool_damping=0.7, dither_amplitude=5e-5)
    return _pneumatic("pneu_sine_2hz_sensors", effects, truth_cd_rig)


@pytest.fixture(scope="module")
def falloff_log():
    """2 Hz sensors run, nominal rig, isothermal chambers, Cd falling at small openings, ideal spool."""
    return _pneumatic("pneu_sine_2hz_sensors", dataclasses.replace(ISOTHERMAL, cd_falloff_fraction=0.1))


@pytest.fixture(scope="module")
def nominal_log():
    return _pneumatic("pneu_sine_2hz_sensors", PneumaticTruthEffects.none())


def _vessel(tmp_path: Path, propellant_lines: str):
    rig_file = tmp_path / "vessel_truth.toml"
    rig_file.write_text('base = "ch2_vessel"\n[propellant]\n' + propellant_lines)
    exp = next(e for e in validation.EXPERIMENTS if e.name == "ch2_vessel_open_2s")
    return validation.simulate(dataclasses.replace(exp, rig=str(rig_file), duration=6.0),
                               validation.ValidationTruthEffects.none())


# ------------------------------------------------------------------------------ valve Cd


def test_known_discharge_coefficient_recovered_within_5_percent(lagged_log):
    """The issue's criterion: the fitted Cd is within 5% of the truth's 0.6 (the nominal 0.7 is 17% off).

    Both the observer-model Cd (no lag: what goes into the rig file) and the Cd
    of the joint (Cd, spool lag) fit; the lag's time constant is the group
    delay 2 zeta / omega_n = 2.23 ms of the truth's 2nd-order spool loop.
    """
    result = identify(lagged_log, "festo_slt20", what=("discharge_coefficient", "spool_lag"))
    cd = result.parameters["valve.discharge_coefficient"]
    assert cd.nominal == pytest.approx(0.7)
    assert abs(cd.value - TRUE_CD) / TRUE_CD < 0.05
    assert abs(result.value("discharge_coefficient_with_lag") - TRUE_CD) / TRUE_CD < 0.05
    tau = result.value("spool_time_constant")
    assert tau == pytest.approx(2 * 0.7 / (2 * math.pi * 100.0), rel=0.25)
    valve = next(g for g in result.groups if g.name == "valve")
    assert valve.residual["rms"] < valve.residual["rms_nominal"]
    assert cd.ci95[0] < cd.value < cd.ci95[1]


def test_saturation_curve_recovers_the_truth_falloff(falloff_log):
    peak = 0.7 / (1 - 0.1 * (1 - math.exp(-10.0)))
    result = identify(falloff_log, "festo_slt20", what=("discharge_coefficient", "discharge_coefficient_curve"),
                      cd_curve="saturation")
    curve = result.curves["discharge_coefficient"]
    assert curve["peak"] == pytest.approx(peak, rel=0.02)
    assert curve["falloff_fraction"] == pytest.approx(0.1, rel=0.05)
    assert curve["mean_over_opening"] == pytest.approx(0.7, rel=0.02)
    f = np.array([0.05, 0.2, 0.6])
    truth = peak * (1 - np.exp(-f / 0.1))
    np.testing.assert_allclose(discharge_coefficient_curve(f, curve), truth, rtol=0.03)


def test_piecewise_curve_only_where_the_data_support_it(falloff_log):
    """The 2 Hz sine never opens the valve fully: the knot at 1.0 is dropped with a warning."""
    result = identify(falloff_log, "festo_slt20", what=("discharge_coefficient_curve",), cd_curve="piecewise")
    curve = result.curves["discharge_coefficient"]
    assert 1.0 not in curve["knots"]
    assert any("knots at opening 1 " in w and "not supported" in w for w in result.warnings)
    peak = 0.7 / (1 - 0.1 * (1 - math.exp(-10.0)))
    for knot, value in zip(curve["knots"], curve["values"]):
        if knot >= 0.2:  # well inside the data, where linear interpolation of the curve is close
            assert value == pytest.approx(peak * (1 - math.exp(-knot / 0.1)), rel=0.03)
    # constant Cd was not asked for: not reported, not written
    assert "valve.discharge_coefficient" not in result.parameters


def test_cd_needs_pressure_sensors():
    log = read_mcap_native(DATASETS / "pneu_sine_0p5hz_observer.mcap")
    with pytest.raises(IdentificationError, match="pressure_a"):
        identify(log, what="discharge_coefficient")


# ------------------------------------------------------------------------------ friction


def test_friction_recovered_on_the_nominal_plant(nominal_log):
    result = identify(nominal_log, "festo_slt20", what=("friction",))
    assert result.value("load.viscous_friction") == pytest.approx(40.0, rel=0.03)
    assert result.value("load.coulomb_friction") == pytest.approx(10.0, rel=0.03)
    with_mass = identify(nominal_log, "festo_slt20", what=("friction", "mass"))
    assert with_mass.value("load.mass") == pytest.approx(4.1, rel=0.03)


def test_friction_on_a_shipped_run_matches_its_seeded_truth():
    """Full effects (Stribeck, scatter): B and F_c within 5% of the values in the log's metadata."""
    log = read_mcap_native(DATASETS / "pneu_sine_2hz_sensors.mcap")
    truth = json.loads(log.metadata["truth_scatter"])
    result = identify(log, what=("friction",))
    assert result.value("load.viscous_friction") == pytest.approx(truth["viscous_friction"], rel=0.05)
    assert result.value("load.coulomb_friction") == pytest.approx(truth["coulomb_friction"], rel=0.05)


# ------------------------------------------------------------------------------ catalyst pack


def test_catalyst_area_recovered_from_a_vessel_run(tmp_path):
    log = _vessel(tmp_path, 'catalyst_area = "6e-9 m^2"\n')
    result = identify(log, "ch2_vessel", what=("A_cat",), sensor_cutoff_hz=100.0)
    a_cat = result.parameters["propellant.catalyst_area"]
    assert a_cat.nominal == pytest.approx(7e-9)
    assert a_cat.value == pytest.approx(6e-9, rel=0.01)
    assert a_cat.ci95[0] < a_cat.value < a_cat.ci95[1]


def test_k_cat_recovered_and_not_separable_from_a_cat(tmp_path):
    log = _vessel(tmp_path, 'catalyst_heat_loss = "0.15"\n')
    result = identify(log, "ch2_vessel", what=("k_cat",), sensor_cutoff_hz=100.0)
    assert result.value("propellant.catalyst_heat_loss") == pytest.approx(0.15, rel=0.02)
    both = identify(log, "ch2_vessel", what=("A_cat", "k_cat"), sensor_cutoff_hz=100.0)
    assert "propellant.catalyst_heat_loss" not in both.parameters
    assert any("not separately identifiable" in w for w in both.warnings)
    # the pressure data see the enthalpy delivered: the A_cat that reproduces it with k_cat = 0.08
    gain = next(g for g in both.groups if g.name == "catalyst").extra
    truth = load_rig("ch2_vessel")._replace(
        propellant=load_rig("ch2_vessel").propellant._replace(catalyst_heat_loss=0.15))
    from pipeline.physics.liquid import inlet_flow_coefficient
    from pipeline.physics.thermochem import heat_of_decomposition
    p = truth.propellant
    expected = float(inlet_flow_coefficient(p)) * (p.specific_heat * (p.inlet_temperature - 273.15)
                                                   + 0.85 * float(heat_of_decomposition(p.mass_fraction_h2o2)))
    assert gain["enthalpy_gain"] == pytest.approx(expected, rel=0.01)


# ------------------------------------------------------------------------------ parameter file


def test_write_params_round_trip(lagged_log, tmp_path):
    result = identify(lagged_log, "festo_slt20", what=("discharge_coefficient", "friction", "spool_lag"))
    path = write_params(result, "festo_slt20", tmp_path / "identified.toml", date="2024-01-02")
    rig = load_rig(path)
    assert rig.valve.discharge_coefficient == pytest.approx(result.value("valve.discharge_coefficient"), rel=1e-5)
    assert rig.load.viscous_friction == pytest.approx(result.value("load.viscous_friction"), rel=1e-5)
    assert rig.cylinder == load_rig("festo_slt20").cylinder  # everything else from the base
    source = rig_sources(path)["valve.discharge_coefficient"]
    assert source.startswith("identified from ") and "on 2024-01-02" in source and "+/-" in source
    text = path.read_text()
    assert 'base = "festo_slt20"' in text and "spool_time_constant" in text  # reported as a comment only


def test_write_params_clips_unphysical_values(tmp_path):
    p = ident.FittedParameter("load.coulomb_friction", -0.4, 0.2, 0.1, 0.2, 10.0, "N", "load.coulomb_friction",
                              "friction")
    result = ident.IdentificationResult("festo_slt20", "pneumatic", "x.mcap", {p.name: p}, [], {}, [], {}, "2024-01-01")
    path = write_params(result, "festo_slt20", tmp_path / "clip.toml")
    assert load_rig(path).load.coulomb_friction == 0.0
    assert "clipped" in rig_sources(path)["load.coulomb_friction"]
    with pytest.raises(IdentificationError):
        write_params(result, "ch2_vessel", tmp_path / "wrong_kind.toml")


# ------------------------------------------------------------------------------ before / after


def test_identified_file_improves_the_observer_on_a_held_out_run(lagged_log, truth_cd_rig, tmp_path):
    """Fit on the 2 Hz run, evaluate the energy observer (from 101.3 kPa) on a 0.5 Hz run of the same truth."""
    effects = dataclasses.replace(ISOTHERMAL, spool_bandwidth_hz=100.0, spool_damping=0.7, dither_amplitude=5e-5)
    held_out = _pneumatic("pneu_sine_0p5hz_sensors", effects, truth_cd_rig)
    out = observer_error_before_after(lagged_log, held_out, "festo_slt20", tmp_path / "p.toml")
    row = out["held_out"][0]
    before, after = row["before"]["truth"], row["after"]["truth"]
    assert after["max_error"] < before["max_error"]
    assert after["rms_error"] < 0.7 * before["rms_error"]
    assert out["values"]["valve.discharge_coefficient"] == pytest.approx(TRUE_CD, rel=0.05)
    assert "measured" in row["before"]


# ------------------------------------------------------------------------------ numerical pieces


def test_sensor_filter_is_the_transducer_model():
    """Same discretisation as the emulator's transducer (prewarped bilinear Butterworth), unit DC gain."""
    rng = np.random.default_rng(5)
    x = 3e5 + np.cumsum(rng.standard_normal(2000)) * 100.0
    ref = second_order_lowpass(1e-3, 100.0).filter_array(x, initial_input=x[0])
    np.testing.assert_allclose(sensor_filter(x, 1e-3, 100.0), ref, rtol=0, atol=1e-6)
    np.testing.assert_allclose(sensor_filter(np.full(50, 2e5), 1e-3, 30.0), 2e5, rtol=1e-12)


def test_block_standard_error_sees_correlated_residuals():
    """Mean of AR(1) noise (phi 0.9): the true std is sqrt((1+phi)/(1-phi)) = 4.36 times the white estimate."""
    rng = np.random.default_rng(11)
    phi, n, reps = 0.9, 4000, 200
    estimates, white, block = [], [], []
    for _ in range(reps):
        e = np.empty(n)
        e[0] = rng.standard_normal() / math.sqrt(1 - phi * phi)
        for k in range(1, n):
            e[k] = phi * e[k - 1] + rng.standard_normal()
        jac = np.ones((n, 1))
        r = e - e.mean()
        blocks, _ = ident._blocks([n], r, min_blocks=10)
        w, s = ident._covariances(jac, r, blocks)
        estimates.append(e.mean())
        white.append(math.sqrt(w[0, 0]))
        block.append(math.sqrt(s[0, 0]))
    actual = float(np.std(estimates))
    assert np.median(white) < 0.35 * actual  # the white-noise formula is far too optimistic here
    assert np.median(block) == pytest.approx(actual, rel=0.3)


def test_identify_to_file_from_a_shipped_log_is_json_ready(tmp_path):
    """Defaults on a shipped Ch. III run: Cd and friction, a loadable file, a JSON-serialisable result."""
    result, path = ident.identify_to_file(DATASETS / "pneu_sine_2hz_sensors.mcap", tmp_path / "f.toml")
    assert set(result.rig_overrides()) == {"valve.discharge_coefficient", "load.viscous_friction",
                                           "load.coulomb_friction"}
    assert load_rig(path).valve.discharge_coefficient == pytest.approx(result.value("valve.discharge_coefficient"),
                                                                       rel=1e-5)
    text = json.dumps(result.to_dict())
    assert "valve.discharge_coefficient" in text and result.groups[0].data["velocity"]


def test_sensors_partner_brings_the_sensorless_run_within_the_claim(tmp_path):
    """Identify Cd on pneu_sine_0p5hz_sensors, run the energy observer on pneu_sine_0p5hz_observer (a
    different seed: its own scatter and noise) from 101.3 kPa: the dissertation's +/-0.6 atm holds after,
    not before (the rig's 0.7 is the average over the opening; a 0.5 Hz run lives at small openings)."""
    claim = 0.6 * 101325.0
    out = observer_error_before_after(DATASETS / "pneu_sine_0p5hz_sensors.mcap",
                                      DATASETS / "pneu_sine_0p5hz_observer.mcap", None, tmp_path / "p.toml",
                                      initial_pressure=101325.0)
    row = out["held_out"][0]
    assert row["before"]["truth"]["max_error"] > claim
    assert row["after"]["truth"]["max_error"] < claim
    assert "measured" not in row["before"]  # a sensorless run: only the truth channels say how good it is
