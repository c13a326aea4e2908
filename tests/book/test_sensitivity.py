"""The sensitivity table: configurations of the effect switches, attribution, and the runner on a tiny set."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from pipeline.book.claims import load_claims
from pipeline.book.evaluate import evaluate_all
from pipeline.book.sensitivity import attribute, configurations, run_sensitivity
from pipeline.book.sensitivity_page import markdown, page_html, write_outputs
from pipeline.emulate.chemofluidic import ChemofluidicTruthEffects
from pipeline.emulate.effect_sources import effects_for
from pipeline.emulate.pneumatic_plant import PneumaticTruthEffects
from pipeline.emulate.validation import ValidationTruthEffects
from pipeline.errors import BadInputError

CLASSES = (PneumaticTruthEffects, ValidationTruthEffects, ChemofluidicTruthEffects)
ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.__name__)
def test_each_configuration_switches_exactly_its_effect(cls):
    confs = {c.name: c for c in configurations(cls, kinds=("all", "none", "only", "without", "low", "high"))}
    assert confs["all"].effects(cls) == cls()
    assert confs["none"].effects(cls) == cls.none()
    default = cls()
    for effect in effects_for(cls):
        on = {s: getattr(default, s) for s in effect.switches}
        off = {s: 0.0 for s in effect.switches}
        alone = confs[f"only:{effect.name}"].effects(cls)
        removed = confs[f"without:{effect.name}"].effects(cls)
        # alone minus the effect is the nominal plant; removed plus the effect is the all-on plant
        assert dataclasses.replace(alone, **off) == cls.none()
        assert dataclasses.replace(removed, **on) == cls()
        assert all(getattr(alone, s) == getattr(default, s) != 0.0 for s in effect.switches)
        assert all(getattr(removed, s) == 0.0 for s in effect.switches)
        # every parameter that is not a switch keeps its size in both
        for f in dataclasses.fields(cls):
            if f.name not in cls.SWITCHES:
                assert getattr(alone, f.name) == getattr(removed, f.name) == f.default
        for end, kind in ((0, "low"), (1, "high")):
            ranged = [effect.size(s) for s in effect.switches if effect.size(s).range is not None]
            if ranged:
                at = confs[f"{kind}:{effect.name}"].effects(cls)
                assert all(getattr(at, s.name) == s.range[end] for s in ranged)


def test_unknown_kinds_and_effects_are_refused():
    with pytest.raises(BadInputError, match="unknown configuration kinds"):
        configurations(PneumaticTruthEffects, kinds=("all", "sideways"))
    with pytest.raises(BadInputError, match=r"unknown effects \['warp'\]"):
        configurations(PneumaticTruthEffects, effects=["warp"])


def _summary(family, experiment: str, values: dict[str, float]) -> dict:
    """A minimal summary.json holding ``values`` at each claim's metric path."""
    doc: dict = {"experiment": {"name": experiment}, "criteria": []}
    for claim in family.claims:
        node = doc
        parts = claim.metric[0].replace("@ref", "measured").split(".")
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        node[parts[-1]] = values[claim.id]
    return doc


def test_attribution_names_the_effect_whose_removal_makes_a_failing_claim_hold():
    family = next(f for f in load_claims() if f.id == "3-4")
    exp = family.datasets[0]
    ok = {"energy_a": 0.1, "energy_b": 0.1, "force_error_a": 0.1, "force_error_b": 0.1}
    bad = dict(ok, energy_a=0.5)
    worse_b = dict(bad, energy_b=0.6)
    table = {"all": worse_b, "none": ok, "only:spool": bad, "only:dither": ok,
             "without:spool": dict(ok, energy_b=0.6), "without:dither": dict(worse_b, energy_a=0.45)}
    results = {name: evaluate_all([family], {exp: _summary(family, exp, v)})[0] for name, v in table.items()}
    by_claim = {a.claim: a for a in attribute(family, results)}
    assert set(by_claim) == {"3-4/energy_a", "3-4/energy_b"}  # the claims that hold are not attributed
    a = by_claim["3-4/energy_a"]
    assert (a.status_all, a.status_none) == ("not reproduced", "reproduced")
    assert a.removal_fixes == ("spool",) and a.alone_breaks == ("spool",)
    assert a.largest_shift == "spool" and a.shift == pytest.approx(0.4)
    b = by_claim["3-4/energy_b"]
    assert b.removal_fixes == () and b.alone_breaks == () and b.largest_shift is None


def test_the_runner_on_a_tiny_set_reproduces_the_shipped_file_and_reuses_its_cache(tmp_path):
    cache = tmp_path / "cache"
    kw = dict(families=["2-5"], kinds=("all", "only"), effects=["leak"], workers=1)
    first = run_sensitivity(cache, **kw)
    assert (first.runs, first.cached) == (2, 0)
    records = {json.loads(p.read_text())["configuration"]: json.loads(p.read_text())
               for p in (cache / "ch2_water_calibration").glob("*.json")}
    assert set(records) == {"all", "only:leak"}
    manifest = json.loads((ROOT / "datasets" / "manifest.json").read_text())
    shipped = next(d for d in manifest["datasets"] if d["experiment"] == "ch2_water_calibration")
    assert records["all"]["sha256"] == shipped["files"]["mcap"]["sha256"]   # all on = the shipped bytes
    assert records["only:leak"]["sha256"] != records["all"]["sha256"]
    assert records["only:leak"]["effects"]["leak_area"] == 1e-9
    assert records["only:leak"]["effects"]["catalyst_bed_heat_capacity"] == 0.0
    assert set(first.results["2-5"]) == {"all", "only:leak"}
    text = markdown(first)
    assert "only:leak (leak to atmosphere alone)" in text and "| all effects on |" in text
    second = run_sensitivity(cache, **kw)
    assert (second.runs, second.cached) == (2, 2)
    assert markdown(second) == text and page_html(second) == page_html(first)
    written = write_outputs(second, tmp_path / "book", docs_file=tmp_path / "SENS.md")
    assert (tmp_path / "SENS.md").read_text(encoding="utf-8") == text
    assert sorted(p.name for p in written.values()) == ["SENS.md", "sensitivity.html", "sensitivity.json",
                                                        "sensitivity.md"]
    assert "index.html" in (tmp_path / "book" / "sensitivity.html").read_text(encoding="utf-8")


def test_each_pneumatic_removal_gives_the_nominal_law_of_that_effect():
    """without:<effect> leaves the plant with that effect's nominal (closed-form) law, the rest on."""
    from pipeline.emulate.pneumatic_plant import plant_parameters, valve_effective_area
    from pipeline.physics.params import load_rig
    from pipeline.physics.valve import spool_to_area

    rig = load_rig("festo_slt20")
    confs = {c.effect: c.effects(PneumaticTruthEffects) for c in configurations(PneumaticTruthEffects, ("without",))}
    on = plant_parameters(rig, PneumaticTruthEffects(), seed=3)
    p = {name: plant_parameters(rig, eff, seed=3) for name, eff in confs.items()}
    assert on.heat_transfer_coefficient > 0 and p["wall_heat"].heat_transfer_coefficient == 0.0
    nominal_cd = p["cd_falloff"].valve.discharge_coefficient
    for spool in (0.06e-3, 0.3e-3, 1e-3):   # constant C_d: A_eff = C_d A (Ch. III eq. 3's valve)
        assert valve_effective_area(spool, p["cd_falloff"]) == pytest.approx(nominal_cd * spool_to_area(spool, rig.valve),
                                                                              rel=1e-12)
    assert valve_effective_area(0.06e-3, on) < 0.7 * on.valve.discharge_coefficient * spool_to_area(0.06e-3, rig.valve)
    assert on.spool_omega > 0 and p["spool"].spool_omega == 0.0
    assert (p["tubes"].delay_substeps, p["tubes"].tube_loss_area) == (0, 0.0) and on.delay_substeps > 0
    assert p["stribeck"].static_friction == p["stribeck"].load.coulomb_friction < on.static_friction
    assert (p["leakage"].piston_leak_area, p["leakage"].valve_leak_area) == (0.0, 0.0)
    assert p["scatter"].load.mass == rig.load.mass != on.load.mass
    assert p["scatter"].valve.discharge_coefficient == rig.valve.discharge_coefficient
    assert confs["dither"].dither_amplitude == 0.0 and PneumaticTruthEffects().dither_amplitude > 0
    # every other effect stays on in each removal
    assert all(q.spool_omega == on.spool_omega for name, q in p.items() if name != "spool")


def test_pair_metrics_from_two_lone_runs_equal_what_run_finds_with_the_partner_next_to_it(tmp_path):
    import shutil

    from pipeline.book.sensitivity import add_pair_metrics
    from pipeline.run import run_log

    names = ("pneu_square_0p5hz_sensors", "pneu_square_0p5hz_observer")
    together = run_log(ROOT / "datasets" / f"{names[0]}.mcap", tmp_path / "together", report=False,
                       ukf_max_samples=0).summary
    alone = {}
    for name in names:
        folder = tmp_path / name
        folder.mkdir()
        shutil.copy(ROOT / "datasets" / f"{name}.mcap", folder)
        alone[name] = run_log(folder / f"{name}.mcap", folder / "out", report=False, ukf_max_samples=0).summary
        assert "rms_error_sensors" not in alone[name]["metrics"]["pair"]   # no partner found
    add_pair_metrics(alone)
    for key in ("signed_relative_rms_difference", "rms_error_sensors", "rms_error_observer", "indistinguishable",
                "phase_difference_deg"):
        assert alone[names[0]]["metrics"]["pair"].get(key) == together["metrics"]["pair"].get(key), key
    assert alone[names[1]]["metrics"]["pair"]["signed_relative_rms_difference"] == \
        together["metrics"]["pair"]["signed_relative_rms_difference"]


def test_cli_unknown_family_is_one_line_exit_2_and_from_cache_runs_nothing(tmp_path, capsys):
    from pipeline.cli import main

    assert main(["sensitivity", "--family", "9-99", "-o", str(tmp_path / "o"), "--cache", str(tmp_path / "c")]) == 2
    err = capsys.readouterr().err
    assert "9-99" in err and err.count("\n") == 1
    assert main(["sensitivity", "--family", "2-5", "--from-cache", "-o", str(tmp_path / "o"),
                 "--cache", str(tmp_path / "c")]) == 0
    text = (tmp_path / "o" / "sensitivity.md").read_text(encoding="utf-8")
    assert "Not run (this session): all, none, only:" in text
    assert "The all-on configuration was not run: no attribution." in text
    assert not list((tmp_path / "c").rglob("*.json"))


def test_a_family_with_run_options_is_scored_on_runs_with_its_options_sharing_one_simulation(tmp_path, monkeypatch):
    """A run_options family (ours) gets its own runs, made with its options from the same simulation as the
    default family's, under its own cache key; the default family's key is the one it always had."""
    import hashlib

    import pipeline.book.sensitivity as sens
    import pipeline.emulate.datasets as datasets
    from pipeline import __version__
    from pipeline.book.build import BOOK_RUN_OPTIONS

    default = next(f for f in load_claims() if f.id == "2-5")
    assert not default.run_options
    ours = dataclasses.replace(default, id="2-5-opt", run_options=(("settle", 0.25),))
    monkeypatch.setattr(sens, "load_claims", lambda: (default, ours))
    simulated = []
    real_write = datasets.write_experiment

    def counting_write(exp, *args, **kwargs):
        simulated.append(exp.name)
        return real_write(exp, *args, **kwargs)

    monkeypatch.setattr(datasets, "write_experiment", counting_write)
    cache = tmp_path / "cache"
    res = run_sensitivity(cache, families=["2-5", "2-5-opt"], kinds=("all",), workers=1)
    assert simulated == ["ch2_water_calibration"]            # one simulation, two runs
    assert (res.runs, res.cached) == (2, 0)
    files = sorted((cache / "ch2_water_calibration").glob("*.json"))
    records = [json.loads(p.read_text()) for p in files]
    assert len(files) == 2 and len({p.name for p in files}) == 2   # the keys differ by the options
    by_options = {json.dumps(r.get("run_options")): r for r in records}
    mine, theirs = by_options['{"settle": 0.25}'], by_options["null"]
    assert mine["summary"]["options"]["settle"] == 0.25 != theirs["summary"]["options"]["settle"]
    assert mine["sha256"] == theirs["sha256"]
    # the simulation's seconds are counted once, on the first run
    assert sorted([mine["seconds"]["simulate"], theirs["seconds"]["simulate"]])[0] == 0.0
    assert max(mine["seconds"]["simulate"], theirs["seconds"]["simulate"]) > 0.0
    # the default family's key: the hash the table has always used (a cache written before stays valid)
    effects_json = ValidationTruthEffects().to_json()
    assert json.loads(effects_json) == theirs["effects"]
    old_text = json.dumps({"experiment": "ch2_water_calibration", "effects": effects_json, "version": __version__,
                           "run_options": sorted(BOOK_RUN_OPTIONS.items())}, sort_keys=True)
    assert any(p.name == f"all-{hashlib.sha256(old_text.encode()).hexdigest()[:16]}.json" for p in files)
    # scored, not NOT MEASURED (evaluate_all without the family's own runs would say NOT MEASURED)
    assert evaluate_all([ours], {"ch2_water_calibration": mine["summary"]})[0].verdict == "NOT MEASURED"
    assert res.results["2-5-opt"]["all"].verdict == res.results["2-5"]["all"].verdict == "REPRODUCED"
    assert not res.missing["2-5-opt"]
    # the option family alone reads its run from the cache: nothing simulated again
    again = run_sensitivity(cache, families=["2-5-opt"], kinds=("all",), workers=1)
    assert (again.runs, again.cached, simulated) == (1, 1, ["ch2_water_calibration"])
    assert again.results["2-5-opt"]["all"].verdict == "REPRODUCED"


def test_jobs_run_whole_configurations_in_priority_order_and_each_family_is_scored_on_its_own_runs(tmp_path,
                                                                                                   monkeypatch):
    """The runner's bookkeeping without simulating (``_run_job`` replaced): one job per (experiment,
    configuration) holding the default family's run and the option family's; configurations whole, all /
    none / removals before single effects; each family scored on the runs made with its options."""
    import pipeline.book.sensitivity as sens

    default = next(f for f in load_claims() if f.id == "2-7")
    ours = dataclasses.replace(default, id="2-7-opt", run_options=(("settle", 0.25),))
    monkeypatch.setattr(sens, "load_claims", lambda: (default, ours))
    calls: list[tuple[str, str, tuple]] = []

    def fake_run_job(job):
        calls.append((job.configuration.name, job.experiment, tuple(r.options for r in job.runs)))
        # the default runs fail the 10 % replay claim, the option runs hold it
        return [{"seconds": {"total": 1.0}, "summary": _summary(default, job.experiment, dict.fromkeys(
            ("replay_pulses", "replay_exhaust"), 0.05 if run.options else 0.5))} for run in job.runs]

    monkeypatch.setattr(sens, "_run_job", fake_run_job)
    res = run_sensitivity(tmp_path / "c", families=["2-7", "2-7-opt"], kinds=("all", "none", "only", "without"),
                          effects=["leak", "wall_heat"], workers=1)
    assert all(opts == ((), (("settle", 0.25),)) for _, _, opts in calls)   # one simulation for both families
    confs = [c for c, _, _ in calls]
    # (effects in the effects file's order: wall_heat before leak)
    assert confs == [c for c in ("all", "none", "without:wall_heat", "without:leak", "only:wall_heat", "only:leak")
                     for _ in range(2)]
    assert [e for _, e, _ in calls[:2]] == list(default.all_datasets)
    assert (res.runs, res.cached) == (24, 0)
    assert res.results["2-7"]["all"].verdict == "NOT REPRODUCED"
    assert res.results["2-7-opt"]["all"].verdict == "REPRODUCED"
    assert len(res.run_seconds) == 24 and any(k.endswith("[settle=0.25]") for k in res.run_seconds)
