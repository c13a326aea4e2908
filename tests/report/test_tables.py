"""pipeline.report.tables: key metrics and report tables read straight from summary.json."""

from __future__ import annotations

import math

import pytest

from pipeline.report.tables import (KEY_METRIC_LABELS, KEY_METRIC_UNITS, criteria_table, display_value,
                                    header_table, key_metrics, metrics_table, parameters_table)
from pipeline.units import ureg

SERVO_SENSORS = "pneu_sine_2hz_sensors"
SERVO_OBSERVER = "pneu_sine_0p5hz_observer"
CHEMO = "chemo_sine_1hz_sensors"
SWEEP = "pneu_sweep_observer"
VESSEL = "ch2_vessel_open_1s"
WATER = "ch2_water_calibration"
ALL = [SERVO_SENSORS, SERVO_OBSERVER, CHEMO, SWEEP, VESSEL, WATER]

KEYS = {"tracking_rms", "tracking_max", "observer_max_error", "observer_rms_error", "convergence_time_a",
        "convergence_time_b", "replay_nrmse", "reservoir_max_deviation", "bandwidth", "cd_fit", "peak_pressure"}


def test_key_metric_names_and_units():
    assert set(KEY_METRIC_UNITS) == KEYS == set(KEY_METRIC_LABELS)
    for key, (si, display) in KEY_METRIC_UNITS.items():
        # every display unit is the SI unit's dimension (pint raises otherwise)
        ureg.Quantity(1.0, si or "dimensionless").to(display or "dimensionless")
    assert display_value(101325.0, "Pa", "atm") == pytest.approx(1.0)
    assert display_value(0.05, "", "%") == pytest.approx(5.0)
    assert display_value(None, "m", "mm") is None


def test_key_metrics_of_an_empty_summary_are_all_none():
    assert key_metrics({}) == {k: None for k in KEYS}


def test_servo_sensors_key_metrics(load_summary):
    s = load_summary(SERVO_SENSORS)
    m = s["metrics"]
    km = key_metrics(s)
    assert set(km) == KEYS
    assert km["tracking_rms"] == m["tracking"]["rms_error"]
    assert km["tracking_max"] == m["tracking"]["max_error"]
    energy = m["observers"]["energy"]
    assert km["observer_max_error"] == max(energy["a"]["measured"]["after_convergence"]["max_abs"],
                                           energy["b"]["measured"]["after_convergence"]["max_abs"])
    assert km["observer_rms_error"] == max(energy["a"]["measured"]["after_convergence"]["rms"],
                                           energy["b"]["measured"]["after_convergence"]["rms"])
    assert km["convergence_time_a"] == energy["a"]["measured"]["convergence_time_absolute"]
    assert km["convergence_time_b"] == energy["b"]["measured"]["convergence_time_absolute"]
    # measured, not truth: the two differ on this emulated log
    assert km["observer_max_error"] != max(energy[c]["truth"]["after_convergence"]["max_abs"] for c in "ab")
    assert km["replay_nrmse"] == max(m["replay"]["replay/pressure_a"]["measured"]["nrmse"],
                                     m["replay"]["replay/pressure_b"]["measured"]["nrmse"])
    for key in ("reservoir_max_deviation", "bandwidth", "cd_fit"):
        assert km[key] is None


def test_observer_mode_uses_truth_and_has_no_replay_vs_measured(load_summary):
    s = load_summary(SERVO_OBSERVER)
    energy = s["metrics"]["observers"]["energy"]
    assert "measured" not in energy["a"]
    km = key_metrics(s)
    assert km["observer_max_error"] == max(energy[c]["truth"]["after_convergence"]["max_abs"] for c in "ab")
    assert km["convergence_time_b"] == energy["b"]["truth"]["convergence_time_absolute"]
    assert km["replay_nrmse"] is None  # replay only vs truth here: "vs measured" does not apply
    assert km["tracking_rms"] == s["metrics"]["tracking"]["rms_error"]


def test_chemofluidic_reservoir(load_summary):
    s = load_summary(CHEMO)
    km = key_metrics(s)
    assert km["reservoir_max_deviation"] == s["metrics"]["reservoir"]["max_deviation"]
    # since issue 13 the Ch. IV observer starts off the trapped chamber gas and may never enter the band on
    # this run: then both chambers' after_convergence max_abs is None and so is the key metric
    values = [s["metrics"]["observers"]["energy"][c]["measured"]["after_convergence"]["max_abs"] for c in "ab"]
    values = [v for v in values if v is not None]
    assert km["observer_max_error"] == (max(values) if values else None)


def test_sweep_bandwidth_follows_the_summary(load_summary):
    s = load_summary(SWEEP)
    fr = s["metrics"]["frequency_response"]
    assert key_metrics(s)["bandwidth"] == fr["bandwidth"]  # null on this sweep: |H| never drops 3 dB
    s["metrics"]["frequency_response"]["bandwidth"] = 4.75
    assert key_metrics(s)["bandwidth"] == 4.75


def test_ch2_and_water(load_summary):
    vessel = key_metrics(load_summary(VESSEL))
    replay = load_summary(VESSEL)["metrics"]["replay"]
    assert vessel["replay_nrmse"] == replay["replay/pressure_vessel"]["measured"]["nrmse"]
    assert vessel["tracking_rms"] is None and vessel["observer_max_error"] is None and vessel["cd_fit"] is None
    water_summary = load_summary(WATER)
    water = key_metrics(water_summary)
    assert water["cd_fit"] == water_summary["metrics"]["replay"]["water_calibration"]["cd_fit"]
    assert all(v is None for k, v in water.items() if k != "cd_fit")


def test_peak_pressure_only_when_the_summary_has_it(load_summary):
    s = load_summary(VESSEL)
    assert key_metrics(s)["peak_pressure"] is s["metrics"].get("peak_pressure")
    s["metrics"]["peak_pressure"] = 362005.0
    assert key_metrics(s)["peak_pressure"] == 362005.0


@pytest.mark.parametrize("stem", ALL)
def test_criteria_table_one_row_per_criterion(load_summary, stem):
    s = load_summary(stem)
    table = criteria_table(s)
    assert list(table.columns) == ["criterion", "result", "value", "threshold", "unit", "source / reason"]
    assert len(table) == len(s["criteria"]) > 0
    assert list(table["criterion"]) == [c["name"] for c in s["criteria"]]
    expected = [{True: "PASS", False: "FAIL", None: "skipped"}[c["passed"]] for c in s["criteria"]]
    assert list(table["result"]) == expected


def test_criteria_table_values_in_display_units(load_summary):
    s = load_summary(SERVO_SENSORS)
    table = criteria_table(s).set_index("criterion")
    band = next(c for c in s["criteria"] if c["name"] == "observer_error_band/energy/a")
    row = table.loc["observer_error_band/energy/a"]
    assert row["unit"] == "atm"
    low, high = (float(v) for v in row["threshold"].strip("[]").split(","))
    assert (low, high) == pytest.approx([v / 101325.0 for v in band["threshold"]], rel=1e-3)
    shown = [float(v) for v in row["value"].strip("[]").split(",")]
    assert shown == pytest.approx([v / 101325.0 for v in band["value"]], rel=1e-3)
    skipped = next(c for c in s["criteria"] if c["passed"] is None)
    assert skipped["reason"] in table.loc[skipped["name"], "source / reason"]


@pytest.mark.parametrize("stem", ALL)
def test_metrics_table_shows_the_key_metrics(load_summary, stem):
    s = load_summary(stem)
    km = key_metrics(s)
    table = metrics_table(s)
    assert set(table["key"]) == {k for k, v in km.items() if v is not None}
    for row in table.itertuples(index=False):
        si, display = KEY_METRIC_UNITS[row.key]
        assert row.unit == (display or "1")
        back = ureg.Quantity(float(row.value), display or "dimensionless").to(si or "dimensionless").magnitude
        assert back == pytest.approx(km[row.key], rel=1e-3, abs=1e-12)


def test_header_table(load_summary):
    s = load_summary(SERVO_SENSORS)
    header = dict(header_table(s).itertuples(index=False))
    assert header["source sha256"] == s["source"]["sha256"]
    assert header["software version"] == s["software_version"]
    assert header["completeness"] == s["completeness"]
    assert header["experiment"] == s["experiment"]["name"] and header["mode"] == "sensors"
    assert s["rig"]["name"] in header["rig"]
    assert "ukf_max_samples" in header["options"]
    text = " ".join(header.values())
    assert "timings" not in text and str(s["timings"]["ingest"]) not in text  # nothing volatile
    assert header_table(s).equals(header_table(load_summary(SERVO_SENSORS)))


def test_parameters_table_flattens_the_tree(load_summary):
    s = load_summary(CHEMO)
    table = parameters_table(s).set_index("name")

    def leaves(tree, prefix=""):
        for k, v in tree.items():
            yield from leaves(v, f"{prefix}{k}.") if isinstance(v, dict) else [f"{prefix}{k}"]

    assert sorted(table.index) == sorted(leaves(s["parameters"]))
    assert table.loc["cylinder.stroke", "unit"] == "m"
    assert float(table.loc["cylinder.stroke", "value"]) == pytest.approx(s["parameters"]["cylinder"]["stroke"])
    assert table.loc["propellant.tank_pressure", "unit"] == "Pa"
    assert table.loc["products.gas.gamma", "unit"] == "1"
    known = (table["unit"] != "-").mean()
    assert known > 0.9 and not math.isnan(known)
