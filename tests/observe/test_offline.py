"""Offline observers on conditioned logs (pipeline.observe.offline)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from pipeline.emulate.catalogue import find, simulate
from pipeline.errors import BadInputError
from pipeline.log import Log
from pipeline.logformat import read_mcap_native
from pipeline.observe.energy import energy_observer_pneumatic
from pipeline.observe.offline import OBSERVERS, observer_inputs, run_observers, spool_positions_to_area
from pipeline.physics.params import load_rig
from pipeline.physics.valve import spool_to_area
from pipeline.run import condition_log

DATASETS = Path(__file__).resolve().parents[2] / "datasets"


@pytest.fixture(scope="module")
def pneumatic_log() -> Log:
    """A short emulated 2 Hz sensors run (the on-board observer logged beside it)."""
    exp = dataclasses.replace(find("pneu_sine_2hz_sensors"), duration=2.0)
    return condition_log(simulate(exp))


@pytest.fixture(scope="module")
def chemo_log() -> Log:
    return condition_log(read_mcap_native(DATASETS / "chemo_sine_2hz_observer.mcap"))


def test_logged_inputs_reproduce_the_onboard_observer(pneumatic_log):
    # The emulator runs the same energy observer online from 101325 Pa on the logged position,
    # analog velocity, commanded area and supply: offline with derivatives="logged" is that run.
    rig = load_rig("festo_slt20")
    run = run_observers(pneumatic_log, rig, derivatives="logged", observers=("energy",))
    pa, pb = run.estimates["energy"]
    assert np.max(np.abs(pa - pneumatic_log.channel("estimate/pressure_a"))) < 1e-6
    assert np.max(np.abs(pb - pneumatic_log.channel("estimate/pressure_b"))) < 1e-6
    assert run.inputs["sources"]["velocity"] == "velocity"


def test_estimated_derivatives_and_all_three_observers(pneumatic_log):
    rig = load_rig("festo_slt20")
    run = run_observers(pneumatic_log, rig)
    assert set(run.estimates) == set(OBSERVERS) and not run.skipped
    assert run.inputs["sources"]["velocity"] == "condition/velocity"
    assert run.inputs["sources"]["acceleration"] == "condition/acceleration"
    t = pneumatic_log.time
    for pa, pb in run.estimates.values():
        assert pa[0] == pb[0] == 101325.0
        assert pa.shape == pb.shape == t.shape
    channels = run.channels()
    assert set(channels) == {f"observer/{o}/pressure_{c}" for o in OBSERVERS for c in "ab"}


def test_initial_pressure_options(pneumatic_log):
    rig = load_rig("festo_slt20")
    run = run_observers(pneumatic_log, rig, initial_pressure=(5e5, 6e5), observers=("energy", "force_error"))
    for pa, pb in run.estimates.values():
        assert (pa[0], pb[0]) == (5e5, 6e5)
    run = run_observers(pneumatic_log, rig, initial_pressure=None, observers=("energy",))
    assert run.estimates["energy"][0][0] == rig.atmospheric_pressure


def test_ukf_skipped_on_long_logs_with_reason(pneumatic_log):
    rig = load_rig("festo_slt20")
    run = run_observers(pneumatic_log, rig, observers=("ukf",), ukf_max_samples=100)
    assert "ukf" in run.skipped and "ukf_max_samples" in run.skipped["ukf"]
    assert not run.estimates


def test_spool_position_as_valve_source(pneumatic_log):
    rig = load_rig("festo_slt20")
    spool = pneumatic_log.channel("spool_position")
    area = spool_positions_to_area(spool, rig.valve)
    assert area[123] == spool_to_area(spool[123], rig.valve)
    run = run_observers(pneumatic_log, rig, valve_source="spool_position", observers=("energy",))
    assert run.inputs["sources"]["valve_area"] == "spool_to_area(spool_position)"
    ref = energy_observer_pneumatic(pneumatic_log.time, pneumatic_log.channel("position"),
                                    pneumatic_log.channel("condition/velocity"), area,
                                    pneumatic_log.channel("pressure_supply"), rig, initial_pressure=101325.0)
    np.testing.assert_array_equal(run.estimates["energy"][0], ref[0])
    # 'auto' falls back to the spool when the area is not logged
    no_area = Log(pneumatic_log.data.drop(columns=["valve_area"]), dict(pneumatic_log.metadata))
    inputs = observer_inputs(no_area, rig)
    assert inputs.sources["valve_area"] == "spool_to_area(spool_position)"


def test_missing_estimated_derivatives_fall_back_with_a_warning(pneumatic_log):
    rig = load_rig("festo_slt20")
    cols = [c for c in pneumatic_log.data.columns if not c.startswith("condition/")]
    log = Log(pneumatic_log.data[cols], dict(pneumatic_log.metadata))
    run = run_observers(log, rig, observers=("energy",))
    assert run.inputs["sources"]["velocity"] == "velocity"
    assert any("condition/velocity" in w for w in run.warnings)


def test_nan_samples_are_held(pneumatic_log):
    rig = load_rig("festo_slt20")
    data = pneumatic_log.data.copy()
    data.iloc[100:103, data.columns.get_loc("position")] = np.nan
    run = run_observers(Log(data, dict(pneumatic_log.metadata)), rig, observers=("energy",))
    assert np.all(np.isfinite(run.estimates["energy"][0]))
    assert any("3 missing samples of position" in w for w in run.warnings)


def test_chemofluidic_runs_energy_and_force_error(chemo_log):
    rig = load_rig("ch4_centralized")
    run = run_observers(chemo_log, rig)
    assert {"energy", "force_error"} <= set(run.estimates)
    assert set(run.estimates) | set(run.skipped) == set(OBSERVERS)
    # The force-error correction only adds a term to the energy observer's chamber model: both
    # estimate the same pressures (within the dissertation's 0.6 atm once past the first second).
    late = chemo_log.time >= chemo_log.time[0] + 1.0
    for i in (0, 1):
        assert np.abs(run.estimates["force_error"][i] - run.estimates["energy"][i])[late].max() < 0.6 * 101325.0
    assert run.inputs["sources"]["supply_pressure"] == "pressure_reservoir"
    # the offline observer with the logged inputs is the on-board one (both from atmospheric);
    # the shipped file stores inputs and estimates to 0.1 Pa / 1 nm / 1e-12 m^2, hence 1 Pa
    logged = run_observers(chemo_log, rig, derivatives="logged", initial_pressure=None).estimates["energy"]
    assert np.max(np.abs(logged[0] - chemo_log.channel("estimate/pressure_a"))) < 1.0
    assert np.max(np.abs(logged[1] - chemo_log.channel("estimate/pressure_b"))) < 1.0


def test_open_loop_log_skips_every_observer():
    log = read_mcap_native(DATASETS / "ch2_vessel_open_1s.mcap")
    run = run_observers(log, load_rig("ch2_vessel"))
    assert not run.estimates
    assert set(run.skipped) == set(OBSERVERS)
    assert "position" in next(iter(run.skipped.values()))


def test_bad_options(pneumatic_log):
    rig = load_rig("festo_slt20")
    with pytest.raises(BadInputError):
        run_observers(pneumatic_log, rig, derivatives="analog")
    with pytest.raises(BadInputError):
        run_observers(pneumatic_log, rig, observers=("kalman",))
    with pytest.raises(BadInputError):
        run_observers(pneumatic_log, rig, valve_source="spool")


def test_every_observer_runs_on_a_shipped_chemofluidic_dataset():
    """datasets/chemo_sine_1hz_sensors.mcap through ingest + condition: energy, force-error and UKF
    estimates, finite, whose RMS error against the measured pressures after 7 s is below their
    error in the first 2 s (they start at 400 kPa, the chambers with trapped gas at 475 / 510 kPa)."""
    from pipeline.condition import condition
    from pipeline.ingest import read_log

    log = condition(read_log(DATASETS / "chemo_sine_1hz_sensors.mcap"))
    rig = load_rig("ch4_centralized")
    assert log.time.size <= 20_000
    run = run_observers(log, rig, initial_pressure=4e5)  # the log starts at atmospheric: start off
    assert set(run.estimates) == set(OBSERVERS) and not run.skipped
    channels = run.channels()
    for name in OBSERVERS:
        assert f"observer/{name}/pressure_a" in channels and f"observer/{name}/pressure_b" in channels
    # the Ch. IV chambers start with trapped gas (A 475 kPa, B 510 kPa) since issue 13; the observers
    # (started at 400 kPa) take ~6 s to settle on this run, so "late" is the last 3 s
    late = log.time >= log.time[0] + 7.0
    early = log.time <= log.time[0] + 2.0
    for name, (pa, pb) in run.estimates.items():
        for est, measured in ((pa, log.channel("pressure_a")), (pb, log.channel("pressure_b"))):
            ok = late & np.isfinite(measured)
            assert np.all(np.isfinite(est))
            rms = np.sqrt(np.mean((est - measured)[ok] ** 2))
            rms_early = np.sqrt(np.mean((est - measured)[early & np.isfinite(measured)] ** 2))
            # measured (2026-12-17): RMS after 7 s 19.0 (ukf a) to 51.6 kPa (energy b); first 2 s 44-177 kPa
            assert rms < 60e3 and rms < rms_early, (name, rms, rms_early)
            assert abs(est[0] - measured[0]) > 7e4  # started 75 kPa (A) / 110 kPa (B) off
    # ukf_max_samples still applies on chemofluidic logs
    short = run_observers(log, rig, observers=("ukf",), ukf_max_samples=100)
    assert "ukf_max_samples" in short.skipped["ukf"]
