"""bench ingest-formats at tiny scale: every reader and baseline runs, the decoded values match (structure, not speed)."""

import json

from pipeline.bench import suite


def test_ingest_formats_bench_runs_at_tiny_scale(tmp_path):
    out = suite.run_suite(tmp_path, ["ingest-formats"], scale=0.002)
    result = out["results"]["ingest-formats"]
    assert result["values_match"] is True
    assert set(result["rows"]) == {"ros2_mcap_joint_pressure", "ros2_mcap_fixed_layout", "cdr_decode_fixed_layout", "ros2_db3", "ros1_bag",
                                   "mat_v5", "tdms", "mdf4"}
    for row in result["rows"].values():
        assert row["ours_s"] > 0 and row["baseline_s"] > 0
    json.dumps(out, default=str)
    assert "criteria" in suite.format_area("ingest-formats", result)
