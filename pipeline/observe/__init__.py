"""Pressure observers (offline on arrays; the same njit step kernels run online in the emulator).

- :mod:`.energy`: energy-based Lyapunov observers, pneumatic (Ch. III eq. 4) and
  chemofluidic (Ch. IV eq. 22), and the Lyapunov function of Ch. III eq. (5).
- :mod:`.force_error`: force-error observer with the gains of Ch. III eqs. (10) to (18).
- :mod:`.kalman`: unscented Kalman filter baseline over (x, v, P_a, P_b).
"""

from .energy import (
    chemofluidic_observer_constants,
    energy_observer_chemofluidic,
    energy_observer_pneumatic,
    energy_step_chemofluidic,
    energy_step_pneumatic,
    held_volumes,
    lyapunov_energy,
)

__all__ = [
    "chemofluidic_observer_constants",
    "energy_observer_chemofluidic",
    "energy_observer_pneumatic",
    "energy_step_chemofluidic",
    "energy_step_pneumatic",
    "held_volumes",
    "lyapunov_energy",
]
