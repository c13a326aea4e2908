"""``run_log`` end to end on shipped datasets (pipeline.run)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipeline.criteria import exit_status
from pipeline.errors import EXIT_BAD_INPUT, PipelineError
from pipeline.logformat import file_sha256
from pipeline.logformat.derived import DERIVED_DECIMALS
from pipeline.log import CHANNELS
from pipeline.run import MCAP_NAME, PARQUET_NAME, SUMMARY_NAME, run_log, validate_summary

DATASETS = Path(__file__).resolve().parents[1] / "datasets"
MANIFEST = {d["experiment"]: d for d in json.loads((DATASETS / "manifest.json").read_text())["datasets"]}
FAST = {"observers": ("energy", "force_error")}


def _sha(name: str) -> str:
    return MANIFEST[Path(name).stem]["files"][Path(name).suffix[1:]]["sha256"]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    out = {}
    for name, opts in (("ch2_vessel_open_1s.mcap", {}), ("pneu_sine_2hz_sensors.mcap", {}),
                       ("pneu_sine_0p5hz_observer.mcap", FAST), ("chemo_sine_1hz_sensors.mcap", {})):
        folder = tmp_path_factory.mktemp(Path(name).stem)
        out[name] = (run_log(DATASETS / name, folder / "out", **opts, report=False), folder / "out")
    return out


@pytest.mark.parametrize("name", ["ch2_vessel_open_1s.mcap", "pneu_sine_2hz_sensors.mcap",
                                  "pneu_sine_0p5hz_observer.mcap", "chemo_sine_1hz_sensors.mcap"])
def test_outputs_exist_and_follow_the_schema(runs, name):
    result, out = runs[name]
    assert sorted(p.name for p in out.iterdir()) == sorted([SUMMARY_NAME, PARQUET_NAME, MCAP_NAME])
    summary = json.loads((out / SUMMARY_NAME).read_text())
    validate_summary(summary)
    assert summary == result.summary
    assert summary["source"]["sha256"] == _sha(name)
    assert summary["experiment"]["name"] == Path(name).stem
    assert result.status == exit_status(summary["criteria"]) == summary["status"]
    assert not list(out.parent.glob(".out.run-*"))  # the temporary folder is gone
    # the input is untouched
    assert file_sha256(DATASETS / name) == _sha(name)


def test_timings_have_wall_and_cpu_seconds_per_stage(runs):
    """timings: wall seconds per stage (keys unchanged) and, under "cpu", each stage's CPU seconds."""
    timings = runs["pneu_sine_2hz_sensors.mcap"][0].summary["timings"]
    stages = {"ingest", "condition", "observe", "audit", "replay", "tracking", "write_outputs"}
    assert set(timings) == stages | {"write_parquet", "write_mcap", "cpu"}
    assert set(timings["cpu"]) == stages
    assert all(isinstance(timings[k], float) and timings[k] >= 0.0 for k in set(timings) - {"cpu"})
    assert all(isinstance(v, float) and v >= 0.0 for v in timings["cpu"].values())
    assert timings["cpu"]["condition"] > 0.0  # the derivative tuning costs CPU on this 2 Hz log


def test_energy_observer_converges_on_the_2hz_run(runs):
    # Fig. 3-4: the observer starts at 101 kPa while the chambers are pressurised (~0.5 MPa); it
    # must reach the measured pressure, and within the 8 s log well before its end (< 1.5 s).
    summary = runs["pneu_sine_2hz_sensors.mcap"][0].summary
    assert summary["metrics"]["observer_inputs"]["initial_pressure"] == [101325.0]
    for ch in "ab":
        audit = summary["metrics"]["observers"]["energy"][ch]["measured"]
        t_rel, t_abs = audit["convergence_time_relative"], audit["convergence_time_absolute"]
        assert t_rel is not None and 0.0 < t_rel < 1.5
        assert t_abs is not None and t_rel <= t_abs < 1.5
        # converged means the after-convergence errors are bounded by a fraction of the initial gap
        assert audit["after_convergence"]["max_abs"] < 0.5 * (summary["metrics"]["replay"]["initial_pressure"][0]
                                                              - 101325.0)
    names = {c["name"] for c in summary["criteria"]}
    assert {f"convergence_time/{o}/{c}" for o in ("energy", "force_error") for c in "ab"} <= names
    assert "ukf" in summary["metrics"]["observers"]


def test_observer_mode_run_audits_against_truth_only(runs):
    summary = runs["pneu_sine_0p5hz_observer.mcap"][0].summary
    m = summary["metrics"]
    assert "unplugged" in m["audit_skipped"]["measured"]
    assert set(m["observers"]["energy"]["a"]) == {"truth"}
    bands = [c for c in summary["criteria"] if c["name"].startswith("observer_error_band/")]
    assert bands and all(c["reference"] == "truth" for c in bands)
    delays = [c for c in summary["criteria"] if c["name"].startswith("observer_phase_delay/")]
    assert delays and all(c["status"] == "skipped" and c["reason"] for c in delays)
    # its partner is the shipped sensors run
    assert Path(m["pair"]["partner_file"]).name == "pneu_sine_0p5hz_sensors.mcap"
    assert m["pair"]["partner_mode"] == "sensors"


def test_chemofluidic_run(runs):
    summary = runs["chemo_sine_1hz_sensors.mcap"][0].summary
    m = summary["metrics"]
    assert set(m["observers"]) == {"energy", "force_error", "ukf", "onboard"}  # observe: chemofluidic force-error + UKF
    assert not m["observers_skipped"]
    assert m["observer_inputs"]["sources"]["supply_pressure"] == "pressure_reservoir"
    # the 30 Hz second-order sensor filter delays the measured signal by ~7.5 ms at low frequency: an
    # observer that has converged leads it (Ch. IV sec. 6). Since issue 13 the chambers start with trapped gas
    # (475 / 510 kPa) and the observers at 101 kPa: measured (2026-12-17) the UKF converges at 8.0 s and leads
    # by 8.2 ms; the energy observer never enters the band in these 10 s, so its lag is undetermined (None)
    assert m["observers"]["ukf"]["a"]["measured"]["phase_lag"] < -5e-3
    energy_a = m["observers"]["energy"]["a"]["measured"]
    assert energy_a["convergence_time_absolute"] is None and energy_a["phase_lag"] is None
    assert m["tracking"]["excitation"]["frequency"] == 1.0
    assert m["reservoir"]["rise_time"] > 0.0
    assert {c["name"] for c in summary["criteria"]} >= {"observer_error_band/energy/a", "tracking_indistinguishable"}


def test_ch2_run_replays_the_vessel(runs):
    summary = runs["ch2_vessel_open_1s.mcap"][0].summary
    m = summary["metrics"]
    assert "position" in m["observers_skipped"]["energy"] or "servo" in m["observers_skipped"]["energy"]
    rep = m["replay"]["replay/pressure_vessel"]
    assert rep["measured"]["nrmse"] is not None and rep["measured"]["range"] > 2e5
    entry = next(c for c in summary["criteria"] if c["name"] == "replay_agreement")
    assert entry["value"] == rep["measured"]["nrmse"] and entry["threshold"] == 0.10


def test_derived_parquet(runs):
    _, out = runs["pneu_sine_2hz_sensors.mcap"]
    df = pd.read_parquet(out / PARQUET_NAME)
    assert df.columns[0] == "time"
    assert np.allclose(np.diff(df["time"].to_numpy()), 1e-3)
    for col in ("position", "pressure_a", "condition/velocity", "observer/energy/pressure_a",
                "observer/force_error/pressure_b", "observer/ukf/pressure_a", "replay/pressure_b"):
        assert col in df.columns
    assert df["observer/energy/pressure_a"].iloc[0] == 101325.0
    import pyarrow.parquet as pq

    units = json.loads(pq.read_schema(out / PARQUET_NAME).metadata[b"pipeline.units"])
    assert units["observer/energy/pressure_a"] == "Pa" and units["time"] == "s"


def test_derived_mcap_is_valid_and_matches_the_parquet(runs):
    import pyarrow.parquet as pq
    from mcap.reader import make_reader

    _, out = runs["chemo_sine_1hz_sensors.mcap"]
    df = pd.read_parquet(out / PARQUET_NAME)
    with open(out / MCAP_NAME, "rb") as stream:
        reader = make_reader(stream, validate_crcs=True)
        summary = reader.get_summary()
        topics = {c.topic for c in summary.channels.values()}
        values: dict[str, list[float]] = {}
        n_messages = 0
        for schema, channel, message in reader.iter_messages():  # native v2: batches of samples
            values.setdefault(channel.topic, []).extend(json.loads(message.data)["value"])
            n_messages += 1
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    assert topics == {f"/derived/{c}" for c in df.columns if c.split("/")[0] in ("condition", "observer", "replay")}
    assert meta["pipeline.logformat"]["topic_prefix"] == "/derived"
    assert summary.statistics.message_count == n_messages
    decimals = json.loads(pq.read_schema(out / PARQUET_NAME).metadata[b"pipeline.decimals"])
    for topic, v in values.items():
        name = topic[len("/derived/"):]
        assert decimals[name] == DERIVED_DECIMALS[CHANNELS[name].unit]
        got = df[name].to_numpy()
        # derived.parquet's computed channels are derived.mcap's values bit for bit (rounded_as_written)
        np.testing.assert_array_equal(np.array(v), got[np.isfinite(got)], err_msg=name)


def test_params_file_overrides_the_rig(tmp_path):
    params = tmp_path / "festo_cd.toml"
    params.write_text('kind = "pneumatic"\nbase = "festo_slt20"\n[valve]\ndischarge_coefficient = 0.6\n')
    a = run_log(DATASETS / "pneu_sine_2hz_sensors.mcap", tmp_path / "a", params=params, observers=("energy",), report=False)
    assert a.summary["rig"]["from"] == "params"
    assert a.summary["parameters"]["valve"]["discharge_coefficient"] == 0.6
    b = run_log(DATASETS / "pneu_sine_2hz_sensors.mcap", tmp_path / "b", observers=("energy",), report=False)
    ea = pd.read_parquet(tmp_path / "a" / PARQUET_NAME)["observer/energy/pressure_a"].to_numpy()
    eb = pd.read_parquet(tmp_path / "b" / PARQUET_NAME)["observer/energy/pressure_a"].to_numpy()
    assert ea[0] == eb[0] and np.max(np.abs(ea - eb)) > 1e3  # a smaller Cd fills the chamber more slowly


def test_criteria_decide_the_status(tmp_path):
    log = DATASETS / "ch2_water_calibration.mcap"
    crit = tmp_path / "crit.toml"
    crit.write_text("[criteria]\nwater_cd = 0.5\n")
    strict = run_log(log, tmp_path / "strict", criteria=crit, report=False)
    default = run_log(log, tmp_path / "default", report=False)
    cd = default.summary["metrics"]["replay"]["water_calibration"]["cd_fit"]
    expected = 0 if abs(cd - 0.78) <= 0.05 * 0.78 else 1
    assert default.status == expected
    assert strict.status == 1  # a fitted C_d near 0.78 is not within 5% of 0.5
    entry = next(c for c in strict.summary["criteria"] if c["name"] == "water_calibration_cd")
    assert entry["threshold"] == [pytest.approx(0.475), pytest.approx(0.525)]


def test_rerun_replaces_only_its_files(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("keep me")
    run_log(DATASETS / "ch2_cyl_1in_pulses.mcap", out, report=False)
    first = (out / SUMMARY_NAME).read_text()
    run_log(DATASETS / "ch2_cyl_1in_pulses.mcap", out, report=False)
    assert (out / "notes.txt").read_text() == "keep me"
    assert json.loads((out / SUMMARY_NAME).read_text())["source"] == json.loads(first)["source"]


@pytest.mark.parametrize("make, exc_name", [
    (lambda p: p / "missing.mcap", "missing file"),
    (lambda p: (p / "junk.mcap").write_bytes(b"not an mcap file at all") and p / "junk.mcap", "garbage"),
])
def test_bad_input_is_a_pipeline_error_with_exit_code_2(tmp_path, make, exc_name):
    path = make(tmp_path)
    with pytest.raises(PipelineError) as info:
        run_log(path, tmp_path / "out", report=False)
    assert info.value.exit_code == EXIT_BAD_INPUT
    assert not (tmp_path / "out" / SUMMARY_NAME).exists()


def test_bad_params_and_criteria_files(tmp_path):
    log = DATASETS / "ch2_vessel_open_1s.mcap"
    bad = tmp_path / "bad.toml"
    bad.write_text('base = "festo_slt20"\n[valve]\ndischarge_coefficient = 1.7\n')
    with pytest.raises(PipelineError) as info:
        run_log(log, tmp_path / "o1", params=bad, report=False)
    assert info.value.exit_code == EXIT_BAD_INPUT
    crit = tmp_path / "crit.toml"
    crit.write_text("[criteria]\nobserver_band = \"0.5 furlong\"\n")
    with pytest.raises(PipelineError):
        run_log(log, tmp_path / "o2", criteria=crit, report=False)
    with pytest.raises(PipelineError):
        run_log(log, tmp_path / "o3", derivatives="analog", report=False)


def test_unknown_rig_in_the_metadata_needs_params(tmp_path):
    from pipeline.logformat import read_mcap_native, write_mcap

    log = read_mcap_native(DATASETS / "ch2_vessel_open_1s.mcap")
    del log.metadata["rig"]
    path = tmp_path / "norig.mcap"
    write_mcap(log, path)
    with pytest.raises(PipelineError, match="params"):
        run_log(path, tmp_path / "out", report=False)
    res = run_log(path, tmp_path / "out", params=Path(__file__).resolve().parents[1] / "pipeline" / "physics"
                  / "rigs" / "ch2_vessel.toml", report=False)
    assert res.summary["rig"]["name"] == "ch2_vessel" and math.isfinite(
        res.summary["metrics"]["replay"]["replay/pressure_vessel"]["measured"]["nrmse"])
