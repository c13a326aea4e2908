"""Condition stage: canonical log -> uniform grid, filters, velocity and acceleration.

- :func:`resample` (:mod:`.resample`): uniform grid, method per channel kind, gaps stay NaN.
- :func:`lowpass_zero_phase`, :func:`lowpass_causal` (:mod:`.filters`): Butterworth
  from scipy.signal, per contiguous segment.
- :func:`analog_differentiator_emulation`, :func:`estimate_derivatives`
  (:mod:`.derivatives`): the rig's 50 Hz differentiators; zero-lag estimators
  (Kalman/RTS smoother, Savitzky-Golay) tuned from the data alone.
- :func:`condition` (:mod:`.condition`): all of it on a Log.
"""

from pipeline.condition.condition import CONDITION_CHANNELS, condition
from pipeline.condition.derivatives import (
    DERIVATIVE_METHODS,
    analog_differentiator_emulation,
    estimate_derivatives,
    kalman_derivatives,
    savgol_derivatives,
)
from pipeline.condition.errors import ConditionError, MethodError, SamplingError
from pipeline.condition.filters import contiguous_segments, lowpass_causal, lowpass_zero_phase
from pipeline.condition.resample import RESAMPLE_METHODS, dominant_rate, resample

__all__ = [
    "CONDITION_CHANNELS", "ConditionError", "DERIVATIVE_METHODS", "MethodError", "RESAMPLE_METHODS",
    "SamplingError", "analog_differentiator_emulation", "condition", "contiguous_segments", "dominant_rate",
    "estimate_derivatives", "kalman_derivatives", "lowpass_causal", "lowpass_zero_phase", "resample",
    "savgol_derivatives",
]
