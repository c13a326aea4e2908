"""The shipped datasets: complete, checksummed, and reproducible by a rebuild."""

import json
from pathlib import Path

import pytest

from pipeline.emulate import catalogue, datasets
from pipeline.logformat import file_sha256

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = ROOT / "datasets"
MANIFEST = SHIPPED / datasets.MANIFEST_NAME

#: Every figure family of FIGURES.md (the dissertation's numbering).
FIGURE_FAMILIES = [
    "2-5", "2-6a", "2-6b", "2-6c", "2-6d", "2-6e", "2-6f", "2-7a", "2-7b", "2-8a", "2-8b", "2-9",
    "3-3", "3-4", "3-5", "3-6", "3-7", "3-8", "3-9", "3-10", "3-11",
    "4-2", "4-3", "4-4", "4-5", "4-6",
]


def _manifest():
    return json.loads(MANIFEST.read_text())


def test_catalogue_covers_every_figure_family():
    covered = {f for e in catalogue.catalogue() for f in e.figures}
    # a family id like "2-7a" may be covered as "2-7a" itself; "3-3" by any "3-3*"
    missing = [f for f in FIGURE_FAMILIES if not any(c == f or c.startswith(f) for c in covered)]
    assert not missing, f"no experiment reproduces {missing}"


def test_figures_comparing_modes_have_both_runs():
    by_fig: dict[str, set[str]] = {}
    for e in catalogue.catalogue():
        for f in e.figures:
            by_fig.setdefault(f, set()).add(e.mode)
    for fig in ("3-8", "3-9", "3-10", "4-3", "4-4", "4-5", "4-6"):
        assert {"sensors", "observer"} <= by_fig.get(fig, set()), fig


def test_manifest_lists_every_experiment_with_existing_files():
    m = _manifest()
    names = [d["experiment"] for d in m["datasets"]]
    assert names == [e.name for e in catalogue.catalogue()]
    for d in m["datasets"]:
        assert "mcap" in d["files"]
        for f in d["files"].values():
            path = SHIPPED / f["file"]
            assert path.is_file(), path
            assert file_sha256(path) == f["sha256"], f"{path} does not match the manifest"


def test_datasets_folder_is_small():
    # 50 MB before the second (30 mm) Fig. 3-11 sweep, a 30 s log of ~4 MB (issue 13)
    total = sum(p.stat().st_size for p in SHIPPED.iterdir() if p.is_file())
    assert total < 56e6


def _fastest(kind_prefixes):
    """The shortest experiment of each kind (a few rebuilds keep the test quick)."""
    chosen = {}
    for e in catalogue.catalogue():
        k = e.kind
        if k in kind_prefixes and (k not in chosen or e.duration < chosen[k].duration):
            chosen[k] = e
    return [e.name for e in chosen.values()]


@pytest.mark.slow
def test_rebuild_reproduces_checksums(tmp_path):
    names = _fastest({"pneumatic_servo", "held_cylinder", "chemofluidic_servo"})
    built = datasets.build(tmp_path, names, workers=1)
    problems = datasets.compare_checksums(built, MANIFEST)
    assert not problems, (problems, datasets.describe_environment_difference(_manifest()))


def test_float_metadata_is_rounded_and_samples_untouched():
    from pipeline.log import Log
    import pandas as pd
    log = Log(data=pd.DataFrame({"position": [0.1, 0.2]}, index=pd.Index([0.0, 0.001], name="time")),
              metadata={"bed_temperature_end": 343.97612168955453, "seed": 7, "rig": "x", "nan": float("nan")})
    # the AVX2 and AVX-512 builds of the same run: equal once rounded
    other = Log(data=log.data, metadata={**log.metadata, "bed_temperature_end": 343.9761216895547})
    a, b = datasets.portable_metadata(log), datasets.portable_metadata(other)
    assert a.metadata["bed_temperature_end"] == b.metadata["bed_temperature_end"] == 343.9761217
    assert a.metadata["seed"] == 7 and a.metadata["rig"] == "x" and a.metadata["nan"] != a.metadata["nan"]
    assert a.data is log.data and log.metadata["bed_temperature_end"] == 343.97612168955453


def test_manifest_records_build_environment_and_names_differences():
    recorded = _manifest()["build_environment"]
    assert {"python", "numpy", "numba", "CoolProp"} <= set(recorded)
    line = datasets.describe_environment_difference({"build_environment": {**recorded, "numpy": "0.0.1"}})
    assert "numpy 0.0.1 -> " in line and "numba" not in line.split("differs here:")[1]


def test_readme_table_matches_manifest():
    text = (SHIPPED / "README.md").read_text()
    assert datasets.manifest_table_markdown(_manifest()) in text, "regenerate the table in datasets/README.md"
