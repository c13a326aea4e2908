"""The bench suite runs every area it lists (tiny scale: structure, not speed)."""

import json

from pipeline.bench import suite


def test_every_area_is_available():
    assert set(suite.available_areas()) == set(suite.AREAS)


def test_suite_runs_fast_areas_at_tiny_scale(tmp_path):
    # chunk_seconds goes only to the areas that take it (scaling): these two run as without it
    out = suite.run_suite(tmp_path, ["observers", "differentiate"], scale=0.01, chunk_seconds=60.0)
    assert set(out["results"]) == {"observers", "differentiate"}
    json.dumps(out, default=str)  # JSON-able
    for area, result in out["results"].items():
        assert suite.format_area(area, result)
