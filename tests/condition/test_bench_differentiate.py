"""The differentiation benchmark runs tiny and reports each figure beside its baseline."""

import json

from pipeline.bench.differentiate import BASELINE_PYNUMDIFF, METHODS, format_benchmark, run_differentiation_benchmark


def test_benchmark_runs_tiny_and_writes_its_figures(tmp_path):
    result = run_differentiation_benchmark(tmp_path, scale=0.1, repeats=1)
    saved = json.loads((tmp_path / "differentiation_benchmark.json").read_text())
    assert saved["duration_s"] == 1.0
    for name, per in result["signals"].items():
        assert per["baseline_pynumdiff"]["velocity_rms"] == BASELINE_PYNUMDIFF[name][0]
        assert set(per["methods"]) == set(METHODS)
        auto, analog = per["methods"]["auto"], per["methods"]["analog"]
        # 1 s records are a smoke test only (tuning suffers when the motion sits at the record's ends,
        # see pipeline.condition.spectrum); accuracy is asserted on 10 s records in test_derivatives.
        assert auto["velocity_rms"] < analog["velocity_rms"]
        assert auto["acceleration_rms"] < analog["acceleration_rms"] / 10
        assert auto["velocity_ratio_to_pynumdiff"] == auto["velocity_rms"] / BASELINE_PYNUMDIFF[name][0]
        assert auto["time_per_10k_s"] > 0
    assert "pynumdiff" in format_benchmark(result)
