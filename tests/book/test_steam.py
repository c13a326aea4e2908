"""Family II-steam: both vessel models on a shipped vessel run's inputs, into the summaries and onto the page."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import pytest

from pipeline.book.claims import load_claims
from pipeline.book.evaluate import evaluate_all
from pipeline.book.steam import FAMILY_ID, add_steam_metrics, steam_section
from pipeline.book.steam_reservoir import RESERVOIR_DATASET, reservoir_log_near, reservoir_metrics, reservoir_section

DATASETS = Path(__file__).resolve().parents[2] / "datasets"
SOURCE = DATASETS / "ch2_vessel_open_1s.mcap"


@pytest.fixture(scope="module")
def computed():
    family = next(f for f in load_claims() if f.id == FAMILY_ID)
    records = {"ch2_vessel_open_1s_mcap": SimpleNamespace(experiment="ch2_vessel_open_1s", source=SOURCE),
               "other": SimpleNamespace(experiment="ch2_water_calibration", source=SOURCE)}
    original = {"experiment": {"name": "ch2_vessel_open_1s"}, "metrics": {"replay": {}}}
    summaries = {"ch2_vessel_open_1s_mcap": original, "other": {"metrics": {}}}
    by_experiment = add_steam_metrics(summaries, records, family.all_datasets)
    return family, summaries, by_experiment, original


def test_metrics_from_the_runs_inputs(computed):
    _, summaries, by_experiment, original = computed
    m = by_experiment["ch2_vessel_open_1s"]
    assert m["valve_windows"] == [[pytest.approx(1.0), pytest.approx(2.0)]]  # the logged inlet window of the 1 s run
    for wall in ("adiabatic", "wall"):
        d, s = m[f"dissertation_{wall}"], m[f"real_steam_{wall}"]
        assert m[f"pressure_per_kg_ratio_{wall}"] == pytest.approx(d["pressure_per_kg"] / s["pressure_per_kg"])
        assert d["peak_temperature"] > s["peak_temperature"] > 293.15
    assert "real_steam" in summaries["ch2_vessel_open_1s_mcap"]["metrics"]
    assert "real_steam" not in summaries["other"]["metrics"]          # not a run of the family
    assert "real_steam" not in original["metrics"]                      # summaries are copied, not edited


def test_family_is_scored_and_the_page_states_the_ratio(computed):
    family, summaries, by_experiment, _ = computed
    result = evaluate_all([family], {"ch2_vessel_open_1s_mcap": summaries["ch2_vessel_open_1s_mcap"]}, {})[0]
    values = [m.value for c in result.claims for m in c.measurements if m.value is not None]
    assert len(values) == 2
    html = steam_section(by_experiment)
    ratios = [by_experiment["ch2_vessel_open_1s"][f"pressure_per_kg_ratio_{w}"] for w in ("adiabatic", "wall")]
    for r, label in zip(ratios, ("adiabatic wall", "identified wall h")):
        expected = "rounds to 3 on every run (reproduced)" if 2.5 <= r < 3.5 else "rounds to 3 on 0 of 1 runs"
        assert f"{label}: {r:.2f} to {r:.2f}, {expected}" in html
    assert html.count("<img src=\"data:image/png;base64,") == 1


@pytest.fixture(scope="module")
def reservoir():
    source = reservoir_log_near([SOURCE])
    assert source == DATASETS / f"{RESERVOIR_DATASET}.mcap"
    return reservoir_metrics(source)


def test_reservoir_operating_point_is_read_from_the_ch4_log(reservoir):
    """The reservoir pressure is the log's measured one (near its metadata set point), not a constant."""
    from pipeline.control.reservoir import reservoir_gain
    from pipeline.ingest import read_log
    from pipeline.physics.params import load_rig
    from pipeline.physics.steam_charging import saturation_temperature

    log = read_log(DATASETS / f"{RESERVOIR_DATASET}.mcap")
    p_set = float(log.metadata["reservoir_set_point"])
    assert reservoir["reservoir_pressure"] != p_set
    assert reservoir["reservoir_pressure"] == pytest.approx(p_set, rel=0.05)
    assert reservoir["gain_eq10"] == pytest.approx(reservoir_gain(load_rig("ch4_centralized")), rel=1e-12)
    assert reservoir["saturation_temperature"] == pytest.approx(
        saturation_temperature(reservoir["steam_mole_fraction"] * reservoir["reservoir_pressure"]))
    # the dissertation's 440 K valve gas is below saturation; real products leave the pack just above it
    assert reservoir["valve_gas_temperature"] < reservoir["saturation_temperature"] < reservoir["real_gas_temperature"]
    assert reservoir["real_dew_temperature"] < reservoir["real_gas_temperature"]


def test_reservoir_numbers_agree_with_the_ii_steam_fill(reservoir):
    """The start-up charge (II-steam's vessel-fill code on the 75 cm3 reservoir) and the marginal gains give
    the same ratio within 10 %; per-pulse and per-100 kPa numbers follow from the gains."""
    sc = reservoir["startup_charge"]
    ratio = sc["real_steam"] / sc["dissertation"]
    assert 0.9 * reservoir["gain_ratio_eq10"] < ratio < 1.1 * reservoir["gain_ratio"]
    assert reservoir["pulse_rise_real"] == pytest.approx(reservoir["gain_real"] * reservoir["pulse_mass"])
    assert reservoir["mass_per_100kpa_real"] * reservoir["gain_real"] == pytest.approx(1e5)
    chamber = reservoir["chamber"]["chamber_pressure_max"]
    assert chamber["saturation_temperature"] < chamber["real_temperature"] < reservoir["real_gas_temperature"]
    html = reservoir_section(reservoir)
    assert f"{reservoir['gain_ratio_eq10']:.2f} times the real pressure per kg" in html
    assert f"{reservoir['reservoir_pressure'] / 1e6:.3f} MPa" in html
    assert "not computed" in reservoir_section(None)
