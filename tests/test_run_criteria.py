"""Criteria: loading thresholds and evaluating them (pipeline.criteria)."""

from __future__ import annotations

import pytest

from pipeline.criteria import ATMOSPHERE, CriteriaConfig, evaluate, exit_status, load_criteria
from pipeline.errors import BadInputError, PipelineError

ATM = ATMOSPHERE


def _audit(vmin, vmax, t_rel=0.25, lag=-0.002):
    return {"after_convergence": {"max_negative": vmin, "max_positive": vmax, "max_abs": max(-vmin, vmax)},
            "convergence_time_relative": t_rel, "convergence_time_absolute": t_rel + 0.1, "phase_lag": lag}


def _pneumatic_metrics(ea=(-0.8, 0.3), fa=(-0.5, 0.5)):
    obs = {
        "energy": {ch: {"measured": _audit(ea[0] * ATM, ea[1] * ATM)} for ch in "ab"},
        "force_error": {ch: {"measured": _audit(fa[0] * ATM, fa[1] * ATM)} for ch in "ab"},
    }
    return {"observers": obs, "observers_skipped": {}, "tracking": {"rms_error": 1e-3},
            "pair": {"relative_rms_difference": 0.05, "signed_relative_rms_difference": 0.05}}


CTX_2HZ = {"rig_kind": "pneumatic", "kind": "pneumatic_servo", "settings": {"reference": "sine", "frequency": 2.0}}


def _by_name(entries):
    return {e["name"]: e for e in entries}


def test_defaults_are_the_dissertations_claims():
    c = CriteriaConfig()
    assert c.observer_band == pytest.approx(0.6 * ATM)
    assert (c.energy_pneumatic_band_positive, c.energy_pneumatic_band_negative) == (0.4 * ATM, 0.9 * ATM)
    assert (c.convergence_time_a, c.convergence_time_b) == (0.3, 0.2)
    assert c.pair_tolerance == 0.10 and c.water_cd == 0.78 and c.bandwidth == 5.0


def test_energy_band_is_asymmetric_and_force_error_symmetric():
    entries = _by_name(evaluate(_pneumatic_metrics(ea=(-0.85, 0.35), fa=(-0.55, 0.55)), CTX_2HZ, CriteriaConfig()))
    assert entries["observer_error_band/energy/a"]["passed"] is True  # inside +0.4 / -0.9
    assert entries["observer_error_band/force_error/a"]["passed"] is True
    entries = _by_name(evaluate(_pneumatic_metrics(ea=(-0.5, 0.45), fa=(-0.65, 0.1)), CTX_2HZ, CriteriaConfig()))
    assert entries["observer_error_band/energy/b"]["passed"] is False  # +0.45 > +0.4
    assert entries["observer_error_band/force_error/b"]["passed"] is False  # -0.65 < -0.6
    assert exit_status(list(entries.values())) == 1


def test_convergence_only_on_the_2hz_sine():
    entries = _by_name(evaluate(_pneumatic_metrics(), CTX_2HZ, CriteriaConfig()))
    assert entries["convergence_time/energy/a"]["threshold"] == 0.3
    assert entries["convergence_time/energy/b"]["threshold"] == 0.2
    assert entries["convergence_time/energy/a"]["passed"] is True  # 0.25 <= 0.3
    assert entries["convergence_time/energy/b"]["passed"] is False  # 0.25 > 0.2
    other = dict(CTX_2HZ, settings={"reference": "sine", "frequency": 3.0})
    assert not any(n.startswith("convergence_time") for n in _by_name(evaluate(_pneumatic_metrics(), other,
                                                                              CriteriaConfig())))
    disturbed = dict(CTX_2HZ, settings={"reference": "sine", "frequency": 2.0, "disturbance_windows": [[1, 2]]})
    assert not any(n.startswith("convergence_time") for n in _by_name(evaluate(_pneumatic_metrics(), disturbed,
                                                                              CriteriaConfig())))


def test_never_converged_fails_and_missing_data_skips_with_reason():
    m = _pneumatic_metrics()
    m["observers"]["energy"]["a"]["measured"]["after_convergence"] = {"max_negative": None, "max_positive": None}
    m["observers"]["energy"]["a"]["measured"]["convergence_time_relative"] = None
    m["observers"]["force_error"] = {}
    m["observers_skipped"] = {"force_error": "no acceleration channel"}
    del m["pair"]
    entries = _by_name(evaluate(m, CTX_2HZ, CriteriaConfig()))
    assert entries["observer_error_band/energy/a"]["passed"] is False
    assert entries["convergence_time/energy/a"]["passed"] is False
    fe = entries["observer_error_band/force_error/a"]
    assert fe["passed"] is None and fe["reason"] == "no acceleration channel"
    assert entries["tracking_indistinguishable"]["status"] == "skipped"
    assert exit_status([fe]) == 4  # only a skipped criterion: unchecked, never a pass (issue 10)


def test_indistinguishable_is_scored_signed_observer_better_passes():
    m = _pneumatic_metrics()
    m["pair"] = {"relative_rms_difference": 0.22, "signed_relative_rms_difference": -0.22, "better": "observer"}
    entry = _by_name(evaluate(m, CTX_2HZ, CriteriaConfig()))["tracking_indistinguishable"]
    assert entry["passed"] is True and entry["better"] == "observer"
    m["pair"] = {"relative_rms_difference": 0.22, "signed_relative_rms_difference": 0.22, "better": "sensors"}
    assert _by_name(evaluate(m, CTX_2HZ, CriteriaConfig()))["tracking_indistinguishable"]["passed"] is False


def test_truth_is_the_reference_when_nothing_was_measured():
    m = _pneumatic_metrics()
    for obs in m["observers"].values():
        for ch in obs.values():
            ch["truth"] = ch.pop("measured")
    entries = _by_name(evaluate(m, CTX_2HZ, CriteriaConfig()))
    assert entries["observer_error_band/energy/a"]["reference"] == "truth"
    assert entries["observer_phase_delay/energy/a"]["status"] == "skipped"


def test_chemofluidic_energy_band_and_lead():
    m = {"observers": {"energy": {ch: {"measured": _audit(-0.55 * ATM, 0.2 * ATM, lag=0.001)} for ch in "ab"}},
         "observers_skipped": {"force_error": "pneumatic only", "ukf": "pneumatic only"}}
    ctx = {"rig_kind": "chemofluidic", "kind": "chemofluidic_servo", "settings": {"reference": "sine", "frequency": 2}}
    entries = _by_name(evaluate(m, ctx, CriteriaConfig()))
    assert entries["observer_error_band/energy/a"]["passed"] is True
    assert entries["observer_phase_delay/energy/a"]["passed"] is False  # lags by 1 ms: not leading
    assert not any("force_error" in n for n in entries)
    assert not any(n.startswith("convergence_time") for n in entries)


def test_replay_water_and_sweep_criteria():
    cfg = CriteriaConfig()
    e = evaluate({"replay": {"replay/pressure_a": {"measured": {"nrmse": 0.08}}}},
                 {"rig_kind": "chemofluidic", "kind": "held_cylinder", "settings": {}}, cfg)
    assert e[0]["name"] == "replay_agreement" and e[0]["passed"] is True
    e = evaluate({"replay": {"water_calibration": {"cd_fit": 0.80}}},
                 {"rig_kind": "chemofluidic", "kind": "water_calibration", "settings": {}}, cfg)
    assert e[0]["passed"] is True  # within 5% of 0.78 (0.741 .. 0.819)
    e = evaluate({"replay": {"water_calibration": {"cd_fit": 0.83}}},
                 {"rig_kind": "chemofluidic", "kind": "water_calibration", "settings": {}}, cfg)
    assert e[0]["passed"] is False
    ctx = {"rig_kind": "pneumatic", "kind": "pneumatic_servo", "settings": {"reference": "sweep"}}
    sweep = _by_name(evaluate({"frequency_response": {"bandwidth": 5.6}, "tracking": {}}, ctx, cfg))
    assert sweep["sweep_bandwidth"]["passed"] is True
    sweep = _by_name(evaluate({"frequency_response": {"bandwidth": None, "bandwidth_above": 9.8}}, ctx, cfg))
    assert sweep["sweep_bandwidth"]["passed"] is False and "9.80 Hz" in sweep["sweep_bandwidth"]["reason"]


def test_toml_overrides_with_units(tmp_path):
    path = tmp_path / "rig_criteria.toml"
    path.write_text('[criteria]\nobserver_band = "0.5 atm"\nconvergence_time_a = "350 ms"\n'
                    'bandwidth = "4 Hz"\nreplay_nrmse = 0.2\nobservers = ["energy"]\ndisabled = ["sweep_bandwidth"]\n')
    c = load_criteria(path)
    assert c.observer_band == pytest.approx(0.5 * ATM)
    assert c.convergence_time_a == pytest.approx(0.35)
    assert c.bandwidth == 4.0 and c.replay_nrmse == 0.2
    assert c.observers == ("energy",) and c.disabled == ("sweep_bandwidth",)
    entries = evaluate(_pneumatic_metrics(), CTX_2HZ, c)
    assert not any("force_error" in e["name"] for e in entries)
    assert load_criteria({"criteria": {"pair_tolerance": 0.2}}).pair_tolerance == 0.2
    assert load_criteria({"pair_tolerance": 0.3}).pair_tolerance == 0.3


@pytest.mark.parametrize("text", ['[criteria]\nobserver_band = "0.5 s"\n', '[criteria]\nunknown_key = 1\n',
                                  '[criteria]\nobservers = ["kalman"]\n', '[other]\nx = 1\n',
                                  '[criteria]\nreplay_nrmse = -1\n', "not toml ["])
def test_bad_criteria_files(tmp_path, text):
    path = tmp_path / "c.toml"
    path.write_text(text)
    with pytest.raises(PipelineError):
        load_criteria(path)


def test_missing_criteria_file():
    with pytest.raises(BadInputError, match="no such file"):
        load_criteria("/nonexistent/criteria.toml")


def test_undetermined_lag_skips_the_phase_criterion():
    m = _pneumatic_metrics()
    m["observers"]["energy"]["a"]["measured"]["phase_lag"] = None
    entry = _by_name(evaluate(m, CTX_2HZ, CriteriaConfig()))["observer_phase_delay/energy/a"]
    assert entry["status"] == "skipped" and "undetermined" in entry["reason"]
