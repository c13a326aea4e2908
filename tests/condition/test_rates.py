"""Issue 10: every rate from 10 Hz to 10 kHz conditions; the analog emulation is skipped with a reason where it
cannot run, and --differentiator-cutoff moves it."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from pipeline.condition import condition
from pipeline.condition.condition import analog_emulation_skip_reason
from pipeline.log import Log


def _log(rate, seconds=20.0):
    t = np.arange(int(rate * seconds)) / rate
    x = 0.05 + 0.02 * np.sin(2 * np.pi * 0.3 * t) + np.random.default_rng(1).normal(0, 2e-6, t.size)
    return Log(pd.DataFrame({"position": x}, index=pd.Index(t, name="time")), {})


@pytest.mark.parametrize("rate, analog", [(10.0, False), (100.0, False), (1000.0, True), (10_000.0, True)])
def test_condition_runs_at_any_rate(rate, analog):
    out = condition(_log(rate, 20.0 if rate < 5000 else 4.0))
    record = out.metadata["condition"]["derivatives"]
    assert out.has("condition/velocity_analog") is analog
    assert ("analog_skipped" in record) is (not analog)
    v = out.channel("condition/velocity")
    t = out.time
    truth = 0.02 * 2 * np.pi * 0.3 * np.cos(2 * np.pi * 0.3 * t)
    inner = slice(len(t) // 10, -len(t) // 10)
    assert np.sqrt(np.mean((v[inner] - truth[inner]) ** 2)) < 0.05 * np.sqrt(np.mean(truth ** 2))


def test_a_lower_cutoff_runs_the_emulation_at_100_hz():
    assert "not below 0.8 x the 50 Hz Nyquist" in analog_emulation_skip_reason(50.0, 0.01)
    assert analog_emulation_skip_reason(20.0, 0.01) is None
    out = condition(_log(100.0), differentiator_cutoff_hz=20.0)
    assert out.has("condition/velocity_analog")
