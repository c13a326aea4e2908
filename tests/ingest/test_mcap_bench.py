"""The MCAP ingest benchmark runs at a tiny scale and reports each figure beside its baseline.

No speed is asserted here (speed is judged only as a ratio in the benchmark
run itself); this checks that the benchmark measures what it says on files
that read back correctly.
"""

from __future__ import annotations

import numpy as np

from pipeline.bench.ingest_mcap import format_benchmark, run_ingest_mcap_benchmark
from pipeline.ingest.mcap_reader import read_mcap


def test_benchmark_structure_at_tiny_scale(tmp_path):
    result = run_ingest_mcap_benchmark(tmp_path, scale=0.0005, repeats=1, library_fraction=0.5)
    assert result["samples"] == 300
    assert result["json_messages"] == 300 * 8
    assert result["protobuf_messages"] == 300
    names = [f["name"] for f in result["figures"]]
    assert any(n.startswith("read_mcap, JSON") for n in names)
    assert any("protobuf 1 msg/sample" in n for n in names)
    assert any("peak memory" in n for n in names)
    for fig in result["figures"]:
        assert fig["value"] > 0 and fig["baseline"] > 0
    # the memory figures are judged against the decoded frame: 300 samples x (8 channels + time) float64
    memory = [f for f in result["figures"] if "peak memory" in f["name"]]
    assert memory and all(f["baseline"] == 300 * 9 * 8 and f["unit"] == "B" for f in memory)
    text = format_benchmark(result)
    assert "record walk" in text and "ratio" in text
    # the generated files hold what they claim
    raw = read_mcap(result["json_file"])
    assert raw.native and len(raw.channels) == 8 and raw.completeness == "complete"
    pb = read_mcap(result["protobuf_file"])
    assert len(pb.channels) == 8 and all(ch.values.size == 300 for ch in pb.channels.values())
