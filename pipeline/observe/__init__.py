"""Pressure observers (offline on arrays; the same njit step kernels run online in the emulator).

- :mod:`.energy`: energy-based Lyapunov observers, pneumatic (Ch. III eq. 4) and
  chemofluidic (Ch. IV eq. 22), and the Lyapunov function of Ch. III eq. (5).
- :mod:`.force_error`: force-error observer with the gains of Ch. III eqs. (10) to (18),
  pneumatic and (our extension) chemofluidic on the Ch. IV eq. (22) chamber model.
- :mod:`.kalman`: unscented Kalman filter baseline over (x, v, P_a, P_b), both rig kinds.
- :mod:`.offline`: every observer on a conditioned log; :mod:`.audit`: the audit metrics.

Inputs are SI (Pa absolute, m, m/s, m^2 signed geometric valve area: + connects
A to the supply and B to the exhaust), held over each sample; see
:mod:`.energy` for the convention and :mod:`._ode` for the integrator.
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
from .force_error import (
    force_error_gains,
    force_error_observer_chemofluidic,
    force_error_observer_pneumatic,
    force_error_step_chemofluidic,
    force_error_step_pneumatic,
    pressure_force_from_motion,
)
from .kalman import UKFResult, ukf_chemofluidic, ukf_pneumatic

__all__ = [
    "UKFResult",
    "chemofluidic_observer_constants",
    "energy_observer_chemofluidic",
    "energy_observer_pneumatic",
    "energy_step_chemofluidic",
    "energy_step_pneumatic",
    "force_error_gains",
    "force_error_observer_chemofluidic",
    "force_error_observer_pneumatic",
    "force_error_step_chemofluidic",
    "force_error_step_pneumatic",
    "held_volumes",
    "lyapunov_energy",
    "pressure_force_from_motion",
    "ukf_chemofluidic",
    "ukf_pneumatic",
]
