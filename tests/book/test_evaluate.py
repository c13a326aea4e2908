"""Evaluation of claims against summaries: real runs (verdicts agree with pipeline.criteria) and the rules."""

from __future__ import annotations

import inspect
from pathlib import Path

import pytest

from pipeline.book.claims import Claim, Family, load_claims
from pipeline.book.evaluate import (NOT_MEASURED, NOT_REPRODUCED, PARTLY, REPRODUCED, evaluate_claim, evaluate_family,
                                    format_value, resolve, threshold_text)
from pipeline.criteria import ATMOSPHERE

ROOT = Path(__file__).resolve().parents[2]
DATASETS = ROOT / "datasets"
#: Small real runs: Fig. 2-5 (reproduced), 2-6a (NRMSE 0.18 > 0.10: not reproduced), 3-11 (no -3 dB point).
LOGS = {"ch2_water_calibration": "ch2_water_calibration.mcap", "ch2_vessel_open_1s": "ch2_vessel_open_1s.mcap",
        "pneu_sweep_observer": "pneu_sweep_observer.mcap"}


@pytest.fixture(scope="module")
def summaries(tmp_path_factory):
    from pipeline.run import run_log

    out = tmp_path_factory.mktemp("book_eval")
    kw = {"write_mcap": False}
    if "report" in inspect.signature(run_log).parameters:
        kw["report"] = False
    return {key: run_log(DATASETS / name, out / key, **kw).summary for key, name in LOGS.items()}


@pytest.fixture(scope="module")
def families():
    return {f.id: f for f in load_claims()}


def _check_against_summary(result, summaries):
    """Measured numbers are the summary's; each verdict equals the run's own criterion entry."""
    for cr in result.claims:
        for m in cr.measurements:
            if not m.run:
                continue
            summary = summaries[m.run]
            expected = [resolve(summary, p) for p in cr.claim.metric]
            assert m.value == (expected[0] if len(expected) == 1 else tuple(expected))
            if cr.claim.criterion:
                entry = next(e for e in summary["criteria"] if e["name"] == cr.claim.criterion)
                assert m.criterion_passed is entry["passed"]
                assert m.agrees is True, (cr.claim.key, m)


def test_water_calibration_reproduced(summaries, families):
    result = evaluate_family(families["2-5"], summaries)
    assert result.verdict == REPRODUCED
    (m,) = result.claims[0].measurements
    assert m.value == summaries["ch2_water_calibration"]["metrics"]["replay"]["water_calibration"]["cd_fit"]
    assert m.criterion_status == "passed"
    _check_against_summary(result, summaries)


def test_vessel_1s_not_reproduced_and_other_openings_not_measured(summaries, families):
    result = evaluate_family(families["2-6"], summaries)
    by_id = {c.claim.id: c for c in result.claims}
    assert by_id["replay_a"].status == "not reproduced"
    assert by_id["replay_a"].measurements[0].criterion_status == "failed"
    # the 2..5 s and cyclic runs are not in this fixture: not measured, with the reason, and not counted
    assert by_id["replay_b"].status == "not measured"
    assert "no run of ch2_vessel_open_2s" in by_id["replay_b"].measurements[0].reason
    assert result.verdict == NOT_REPRODUCED
    assert "replay_a" in result.sentence and "eq. (44)" in result.sentence
    _check_against_summary(result, summaries)


def test_sweep_without_crossing_is_a_failed_claim(summaries, families):
    result = evaluate_family(families["3-11"], summaries)
    (m,) = [x for x in result.claims[0].measurements if x.run == "pneu_sweep_observer"]
    assert m.value is None and m.status == "not reproduced"
    assert m.detail == summaries["pneu_sweep_observer"]["metrics"]["frequency_response"]["bandwidth_above"]
    assert result.verdict == NOT_REPRODUCED
    _check_against_summary(result, summaries)


def test_observer_band_uses_truth_on_observer_runs(summaries, families):
    result = evaluate_family(families["III-energy-band"], summaries)
    measured = [m for cr in result.claims for m in cr.measurements if m.run == "pneu_sweep_observer"]
    assert len(measured) == 2
    audit = summaries["pneu_sweep_observer"]["metrics"]["observers"]["energy"]["a"]["truth"]["after_convergence"]
    assert measured[0].value == (audit["max_negative"], audit["max_positive"])
    _check_against_summary(result, summaries)


# --- the rules on hand-made summaries --------------------------------------------------------------------

def _claim(**kw) -> Claim:
    base = dict(family="t", id="c", figures=("t",), text="t", datasets=("x",), metric=("metrics.v",), unit="s",
                display="ms", rule="at_most", limit=0.3)
    base.update(kw)
    return Claim(**base)


def _summary(name: str, **metrics) -> dict:
    return {"experiment": {"name": name, "settings": {"set_point": 2.0}}, "metrics": metrics, "criteria": []}


def test_rules():
    s = {"x": _summary("x", v=0.25), "y": _summary("y", v=0.2)}
    assert evaluate_claim(_claim(), s).status == "reproduced"
    assert evaluate_claim(_claim(limit=0.2), s).status == "not reproduced"
    assert evaluate_claim(_claim(rule="below", limit=0.25), s).status == "not reproduced"
    assert evaluate_claim(_claim(rule="near", limit=None, target=0.26, relative_tolerance=0.05), s).status == "reproduced"
    faster = evaluate_claim(_claim(rule="below_other", limit=None, other="y"), s)
    assert faster.status == "not reproduced" and faster.measurements[0].other_value == 0.2
    # limit as a fraction of a summary value: 0.25 <= 0.2 * 2.0
    rel = evaluate_claim(_claim(limit=0.2, relative_to="experiment.settings.set_point"), s)
    assert rel.status == "reproduced" and rel.measurements[0].limit == pytest.approx(0.4)
    # a value that tests nothing (0 s convergence with no initial error) is not counted as reproduced
    zero = {"x": _summary("x", v=0.0)}
    untested = evaluate_claim(_claim(untested_value=0.0, untested_reason="no initial error"), zero)
    assert untested.status == "not measured" and untested.measurements[0].reason == "no initial error"


def test_band_pair_and_reference_choice():
    band = _claim(metric=("metrics.o.@ref.lo", "metrics.o.@ref.hi"), unit="Pa", display="atm", rule="band", limit=None,
                  low=-0.9 * ATMOSPHERE, high=0.4 * ATMOSPHERE)
    truth_only = _summary("x", o={"truth": {"lo": -0.5 * ATMOSPHERE, "hi": 0.5 * ATMOSPHERE}})
    result = evaluate_claim(band, {"x": truth_only})
    assert result.status == "not reproduced"
    assert result.measurements[0].value == (-0.5 * ATMOSPHERE, 0.5 * ATMOSPHERE)
    both = _summary("x", o={"measured": {"lo": -0.1 * ATMOSPHERE, "hi": 0.1 * ATMOSPHERE},
                            "truth": {"lo": -5 * ATMOSPHERE, "hi": 5 * ATMOSPHERE}})
    assert evaluate_claim(band, {"x": both}).status == "reproduced"  # measured first, as pipeline.criteria
    assert format_value(band, (-0.5 * ATMOSPHERE, 0.5 * ATMOSPHERE)) == "-0.5 / +0.5 atm"
    assert threshold_text(band) == "[-0.9, +0.4] atm"


def test_family_verdicts_partly_and_not_measured():
    fam = Family(id="t", kind="figure", chapter="II", shows="s", conditions="c", claim="k", datasets=("x",),
                 figures=(), cause_reproduced="ok", cause_not_reproduced="because",
                 claims=(_claim(id="ok"), _claim(id="bad", limit=0.1), _claim(id="none", metric=("metrics.nope",))))
    s = {"x": _summary("x", v=0.25)}
    result = evaluate_family(fam, s)
    assert result.verdict == PARTLY
    assert result.reproduced_claims == ("ok",) and result.not_reproduced_claims == ("bad",)
    assert "bad 250 ms vs <= 100 ms" in result.sentence and "because" in result.sentence
    assert evaluate_family(fam, {}).verdict == NOT_MEASURED
