"""Chunked == whole-log (pipeline.chunked) on a 60-second log, and the bounded spectrum of long records."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipeline.analyse import Stages, analyse
from pipeline.chunked import condition_chunked, estimate_derivatives_chunked, run_observers_chunked
from pipeline.condition.derivatives import estimate_derivatives
from pipeline.condition.spectrum import MAX_SPECTRUM_SAMPLES, position_spectrum
from pipeline.log import Log
from pipeline.options import RunOptions
from pipeline.run import load_rig_for, read_input
from pipeline.summary_schema import clean_json

DATASETS = Path(__file__).resolve().parents[1] / "datasets"
#: Chunk length of the tests [s]: six chunks of the 60 s log.
CHUNK = 10.0


@pytest.fixture(scope="module")
def long_log():
    """``pneu_sine_2hz_sensors`` (8 s) after its 2 s start-up, 6 s = 12 periods tiled to 60 s (over the 33 s of one periodogram) on one time axis."""
    log = read_input(DATASETS / "pneu_sine_2hz_sensors.mcap")
    t = log.time
    a = int(np.searchsorted(t, t[0] + 2.0))
    b = a + 6000
    n = 60_001
    reps = -(-n // (b - a))
    data = {c: np.tile(log.channel(c)[a:b], reps)[:n] for c in log.data.columns}
    frame = pd.DataFrame(data, index=pd.Index(np.arange(n) * 1e-3, name="time"))
    meta = dict(log.metadata, duration=60.0, tracking_start=0.0)
    return Log(frame, meta, [], "complete")


def test_long_record_spectrum_is_bounded_and_finds_the_noise_floor():
    rng = np.random.default_rng(3)
    n, dt, sigma = 3 * MAX_SPECTRUM_SAMPLES + 1234, 1e-3, 5e-5
    t = np.arange(n) * dt
    y = 0.01 * np.sin(2 * np.pi * 2.0 * t) + sigma * rng.standard_normal(n)
    spec = position_spectrum(y, dt)
    assert spec.n_samples == MAX_SPECTRUM_SAMPLES  # the tuning sees a bounded spectrum
    assert spec.noise_std == pytest.approx(sigma, rel=0.02)  # Welch averaging: a tighter floor than one periodogram
    assert abs(spec.frequency[np.argmax(spec.signal_power)] - 2.0) < 1.0 / (MAX_SPECTRUM_SAMPLES * dt)
    # the signal's power in the averaged bins is the sine's variance, A^2/2, as for a single periodogram
    assert (2.0 / spec.n_samples) * spec.signal_power.sum() == pytest.approx(0.5 * 0.01**2, rel=0.02)


@pytest.mark.parametrize("method", ["auto", "savgol", "kalman"])
def test_chunked_derivatives_equal_the_whole_segment(long_log, method):
    t, x = long_log.time, long_log.channel("position")
    v, a, info = estimate_derivatives(t, x, method)
    vc, ac, infoc = estimate_derivatives_chunked(t, x, method, chunk_samples=int(CHUNK * 1000))
    seg, segc = info["segments"][0], infoc["segments"][0]
    assert segc["velocity"] == seg["velocity"] and segc["acceleration"] == seg["acceleration"]  # same tuning
    # agreement far inside the estimates' own error (their predicted RMS, the noise floor they reach)
    assert np.max(np.abs(vc - v)) < 1e-6 * seg["velocity"]["predicted_rms"] + 1e-12
    assert np.max(np.abs(ac - a)) < 1e-6 * seg["acceleration"]["predicted_rms"] + 1e-12


def _metric_mismatches(a, b, where=""):
    if isinstance(a, dict):
        assert set(a) == set(b), where
        return [m for k in a for m in _metric_mismatches(a[k], b[k], f"{where}.{k}")]
    if isinstance(a, list):
        assert len(a) == len(b), where
        return [m for i, (x, y) in enumerate(zip(a, b)) for m in _metric_mismatches(x, y, f"{where}[{i}]")]
    if isinstance(a, float) and isinstance(b, float):
        return [] if math.isclose(a, b, rel_tol=1e-6, abs_tol=1e-6) else [f"{where}: {a} != {b}"]
    return [] if a == b else [f"{where}: {a!r} != {b!r}"]


def test_chunked_analysis_equals_the_whole_log(long_log, tmp_path):
    rig, info = load_rig_for(long_log, None)
    opts = RunOptions(observers=("energy", "force_error"), report=False)
    source = tmp_path / "tiled.mcap"
    source.write_bytes(b"")
    whole = analyse(long_log, rig, opts, rig_info=info, source=source)
    stages = Stages(condition=lambda log, m, cutoff: condition_chunked(log, m, CHUNK, differentiator_cutoff=cutoff),
                    observers=lambda log, r, **kw: run_observers_chunked(log, r, CHUNK, **kw))
    chunked = analyse(long_log, rig, opts, rig_info=info, source=source, stages=stages)
    for name in ("energy", "force_error"):
        for ch in "ab":
            col = f"observer/{name}/pressure_{ch}"
            assert np.max(np.abs(chunked.derived[col] - whole.derived[col])) < 1.0  # Pa
    assert set(chunked.derived) == set(whole.derived)
    m1 = json.loads(json.dumps(clean_json(whole.metrics)))
    m2 = json.loads(json.dumps(clean_json(chunked.metrics)))
    for m in (m1, m2):
        m["observer_inputs"].pop("samples_per_second", None)
    assert _metric_mismatches(m1, m2) == []
    assert [c["passed"] for c in chunked.criteria] == [c["passed"] for c in whole.criteria]
    assert chunked.status == whole.status
