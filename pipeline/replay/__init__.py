"""Replay: the plant models driven by a log's inputs, and the closed-loop tracking metrics.

- :mod:`.models`: Ch. II single-volume replay (fixed vessel, held cylinder,
  variable stroke), the Fig. 2-5 water calibration (eq. 4 and the fitted C_d),
  the Ch. III / Ch. IV chamber replays; :func:`~.models.replay_log` picks the
  one for a log's kind and compares with the measured (and true) pressures.
- :mod:`.tracking`: tracking error, amplitude ratio and phase at the
  excitation frequency, sensors/observer pair comparison, the sweep's
  frequency response and -3 dB bandwidth.
- :mod:`.identify` (the identification stage, written separately): parameter
  fits and the rig parameter files that ``run --params FILE`` reads.
"""

from .models import (ReplayResult, prediction_metrics, replay_chemofluidic_chambers, replay_log,
                     replay_pneumatic_chambers, replay_single_volume, water_calibration)
from .tracking import compare_pair, find_partner, frequency_response, sine_fit, tracking_metrics

__all__ = [
    "ReplayResult",
    "compare_pair",
    "find_partner",
    "frequency_response",
    "prediction_metrics",
    "replay_chemofluidic_chambers",
    "replay_log",
    "replay_pneumatic_chambers",
    "replay_single_volume",
    "sine_fit",
    "tracking_metrics",
    "water_calibration",
]
