"""claims.toml: every figure family and sub-figure of FIGURES.md, every numeric claim, every claim measurable."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from pipeline.book.claims import RULES, load_claims
from pipeline.criteria import ATMOSPHERE, CRITERIA
from pipeline.errors import BadInputError

ROOT = Path(__file__).resolve().parents[2]

#: The figure families of FIGURES.md (dissertation numbers), written out by hand.
FAMILIES = ["2-5", "2-6", "2-7", "2-8", "2-9", "3-3", "3-4", "3-5", "3-6", "3-7", "3-8", "3-9", "3-10", "3-11",
            "4-2", "4-3", "4-4", "4-5", "4-6"]
#: Every sub-figure FIGURES.md names (rows "2-6a..e", "2-6f", "3-3a..d", "4-3a,b", "4-3c,d", "4-3e", ...).
SUBFIGURES = (["2-5"] + [f"2-6{c}" for c in "abcdef"] + ["2-7a", "2-7b", "2-8a", "2-8b", "2-9"]
              + [f"3-3{c}" for c in "abcd"] + [f"3-4{c}" for c in "abcd"] + [f"3-5{c}" for c in "abcd"]
              + ["3-6a", "3-6b", "3-7a", "3-7b", "3-8a", "3-8b", "3-9a", "3-9b", "3-10a", "3-10b", "3-11a", "3-11b"]
              + ["4-2"] + [f"4-3{c}" for c in "abcde"] + [f"4-4{c}" for c in "abcde"] + [f"4-5{c}" for c in "abcde"]
              + [f"4-6{c}" for c in "abcd"])


@pytest.fixture(scope="module")
def families():
    return {f.id: f for f in load_claims()}


def test_every_family_of_figures_md(families):
    figure_families = [fid for fid, f in families.items() if f.kind == "figure"]
    assert figure_families == FAMILIES


def test_every_subfigure_has_a_claim(families):
    covered = {fig for f in families.values() for c in f.claims for fig in c.figures}
    assert sorted(set(SUBFIGURES) - covered) == []
    assert sorted(covered - set(SUBFIGURES)) == []


def test_numeric_claims_with_the_dissertations_numbers(families):
    energy = families["III-energy-band"]
    for c in energy.claims:
        assert c.rule == "band" and c.unit == "Pa"
        assert c.low == pytest.approx(-0.9 * ATMOSPHERE) and c.high == pytest.approx(0.4 * ATMOSPHERE)
    for fid in ("III-force-error-band", "IV-band"):
        for c in families[fid].claims:
            assert (c.low, c.high) == (pytest.approx(-0.6 * ATMOSPHERE), pytest.approx(0.6 * ATMOSPHERE))
    phase = families["III-phase-delay"]
    assert {c.criterion.split("/")[0] for c in phase.claims} == {"observer_phase_delay"}
    # 3-4: the convergence claim 0.3 s (A) / 0.2 s (B), for both observers
    limits = {c.id: c.limit for c in families["3-4"].claims}
    assert limits == {"energy_a": 0.3, "energy_b": 0.2, "force_error_a": 0.3, "force_error_b": 0.2}


def test_every_claim_has_a_metric_a_rule_and_a_stated_tolerance(families):
    for f in families.values():
        assert f.claim and f.shows and f.conditions and f.cause_reproduced and f.cause_not_reproduced
        for c in f.claims:
            assert c.metric and all(p.startswith("metrics.") for p in c.metric), c.key
            assert c.rule in RULES, c.key
            assert c.tolerance_source, f"{c.key}: say where the threshold comes from"
            if c.criterion:
                assert c.criterion.split("/")[0] in CRITERIA, c.key
            else:
                assert "ours" in c.tolerance_source, f"{c.key}: a threshold without a criterion is ours"


def test_datasets_are_shipped_and_manifest_figures_are_covered(families):
    manifest = json.loads((ROOT / "datasets" / "manifest.json").read_text())
    shipped = {d["experiment"]: d for d in manifest["datasets"]}
    for f in families.values():
        for e in f.all_datasets:
            assert e in shipped, f"{f.id}: {e} is not a shipped dataset"
    for name, entry in shipped.items():
        for fig in entry["figures"]:  # "2-6a" belongs to family 2-6, "4-2" to 4-2
            owners = [f for f in families.values() if fig == f.id or fig in f.figures]
            assert owners, f"{name}: figure {fig} of the manifest has no family"
            assert all(name in f.datasets for f in owners), f"{name} (figure {fig}) missing from {owners[0].id}"


def test_bad_claims_file_is_bad_input(tmp_path):
    bad = tmp_path / "claims.toml"
    bad.write_text('[[family]]\nid = "x"\nkind = "figure"\nchapter = "II"\nshows = "s"\nconditions = "c"\n'
                   'claim = "k"\ndatasets = ["d"]\n[[family.claims]]\nid = "a"\ntext = "t"\ndatasets = ["d"]\n'
                   'metric = "metrics.x"\nrule = "at_most"\n')
    with pytest.raises(BadInputError, match="needs"):
        load_claims(bad)
    bad.write_text(bad.read_text() + 'limit = "3 parsecs of nonsense"\n')
    with pytest.raises(BadInputError, match="quantity"):
        load_claims(bad)
    with pytest.raises(BadInputError, match="no such file"):
        load_claims(tmp_path / "missing.toml")
