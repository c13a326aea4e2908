"""Ours beside the dissertation's: a family with its own run options is scored on its own runs only,
the others never see those runs; the index and pages show both verdicts (synthetic summaries, no runs)."""

from __future__ import annotations

from pathlib import Path

import pytest

from pipeline.book.claims import load_claims
from pipeline.book.evaluate import NOT_REPRODUCED, evaluate_all
from pipeline.book.ours import side_by_side_section
from pipeline.book.pages import render_book
from pipeline.errors import BadInputError

ATM = 101325.0


def _summary(experiment: str, band_atm: tuple[float, float], valve_source: str = "auto") -> dict:
    after = {"max_negative": band_atm[0] * ATM, "max_positive": band_atm[1] * ATM,
             "max_abs": max(abs(band_atm[0]), abs(band_atm[1])) * ATM}
    chamber = {"measured": {"after_convergence": after}, "truth": {"after_convergence": after}}
    return {"experiment": {"name": experiment}, "options": {"valve_source": valve_source},
            "metrics": {"observers": {o: {"a": chamber, "b": chamber} for o in ("energy", "force_error")}},
            "criteria": []}


@pytest.fixture(scope="module")
def families():
    return {f.id: f for f in load_claims()}


def test_claims_link_the_dissertations_families_to_ours(families):
    assert families["III-ours"].run_options == (("observer_chamber", "ours"), ("valve_source", "identified"))
    assert "III-ours" in families["III-energy-band"].ours and "III-ours" in families["3-3"].ours
    assert "II-ours" in families["2-6"].ours and "II-steam" in families["2-6"].ours
    assert not families["III-energy-band"].run_options  # the dissertation's verdicts: the book's own runs


def test_variant_runs_score_only_their_family(families):
    exp = "pneu_sine_0p5hz_sensors"
    summaries = {exp: _summary(exp, (-1.7, 0.5))}
    variants = {"III-ours": {f"{exp}@III-ours": _summary(exp, (-0.15, 0.12), "identified")}}
    chosen = [families["III-energy-band"], families["III-ours"]]
    theirs, ours = evaluate_all(chosen, summaries, {}, variants)
    a = next(c for c in theirs.claims if c.claim.id == "energy_a")
    assert {m.run: m.status for m in a.measurements if m.run} == {exp: "not reproduced"}
    mine = {c.claim.id: c for c in ours.claims}
    assert {m.run: m.status for m in mine["energy_a"].measurements if m.run} == {f"{exp}@III-ours": "reproduced"}
    assert {m.run: m.status for m in mine["moonshot_a"].measurements if m.run} == {f"{exp}@III-ours": "reproduced"}
    # without its own runs the variant family measures nothing, even though the book's run exists
    (empty,) = evaluate_all([families["III-ours"]], summaries, {}, {})
    assert all(not m.run for c in empty.claims for m in c.measurements)
    assert theirs.verdict == NOT_REPRODUCED or theirs.verdict != ours.verdict
    html = side_by_side_section(families["III-ours"], summaries, variants["III-ours"])
    assert exp in html and "-1.7 / +0.5 atm" in html and "-0.15 / +0.12 atm" in html and "identified" in html
    assert "on 0 of 92 claim-runs with the dissertation's inputs and on 6 of 92 with ours" in html


def test_index_shows_ours_beside_each_family(families, tmp_path: Path):
    exp = "pneu_sine_0p5hz_sensors"
    summaries = {exp: _summary(exp, (-1.7, 0.5))}
    variants = {"III-ours": {f"{exp}@III-ours": _summary(exp, (-0.15, 0.12), "identified")}}
    results = evaluate_all([families["III-energy-band"], families["III-ours"]], summaries, {}, variants)
    files = render_book(results, {}, tmp_path)
    index = files["index.html"]
    row = index[index.index('href="III-energy-band.html"'):]
    row = row[:row.index("</tr>")]
    assert 'href="III-ours.html"' in row
    page = next(v for k, v in files.items() if k.startswith("III-energy-band"))
    assert "Ours beside it" in page and "III-ours.html" in page


def test_unknown_ours_or_run_option_is_bad_input(tmp_path: Path):
    from pipeline.book.claims import claims_path

    text = claims_path().read_text(encoding="utf-8")
    bad = tmp_path / "claims.toml"
    bad.write_text(text.replace('ours = ["III-ours"]', 'ours = ["no-such-family"]', 1), encoding="utf-8")
    with pytest.raises(BadInputError, match="no-such-family"):
        load_claims(bad)
    bad.write_text(text.replace('run_options = { valve_source = "identified", observer_chamber = "ours" }',
                                'run_options = { valve = 1 }'),
                   encoding="utf-8")
    with pytest.raises(BadInputError, match="unknown run options"):
        load_claims(bad)


def test_ch4_and_ch3_servo_families_name_their_ours(families):
    """IV-ours scores every Ch. IV run with our valve input on our chamber model; 3-4 .. 3-7 (observer claims) name III-ours, which
    carries their convergence claims; 3-8 .. 3-11 (closed-loop tracking of the emulator's on-board observer) and
    4-2 (reservoir) have none."""
    assert dict(families["IV-ours"].run_options) == {"valve_source": "identified", "observer_chamber": "ours"}
    assert set(families["IV-ours"].all_datasets) == set(families["IV-band"].all_datasets)
    for fid in ("4-3", "4-4", "4-5", "4-6", "IV-band"):
        assert families[fid].ours == ("IV-ours",) and not families[fid].run_options
    for fid in ("3-4", "3-5", "3-6", "3-7"):
        assert "III-ours" in families[fid].ours
    for fid in ("3-8", "3-9", "3-10", "3-11", "4-2"):
        assert not families[fid].ours
    ours = {c.id: c for c in families["III-ours"].claims}
    for fam in ("3-4", "3-5"):  # same metric paths as the dissertation's family, on the same runs
        mine = [c for c in ours.values() if c.id.endswith(fam.replace("-", "_"))]
        theirs = {(c.metric, c.datasets) for c in families[fam].claims}
        assert len(mine) == 4 and all((c.metric, c.datasets) in theirs for c in mine)
