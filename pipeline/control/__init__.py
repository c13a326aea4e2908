"""Controllers: sliding-mode position control, spool-position PID with dither, predictive reservoir control.

- :mod:`.smc`: Ch. III eqs. (19)-(26) and Ch. IV eqs. (13)-(21); valve area as the input.
- :mod:`.spool`: Ch. IV sec. 6, 25 Hz spool-position loop with 100 Hz dither.
- :mod:`.reservoir`: Ch. IV eqs. (9)-(12), binary predictive control of the hot-gas reservoir.
"""

from pipeline.control.reservoir import (PredictiveReservoirController, catalyst_time_constant, inlet_open_flow,
                                        reservoir_gain)
from pipeline.control.smc import (ChemofluidicSlidingModeController, PneumaticSlidingModeController,
                                  SlidingModeGains, chamber_heat_loss, chemofluidic_smc_area, pneumatic_smc_area,
                                  product_specific_enthalpy, sine_reference, sliding_surface, square_reference,
                                  sweep_reference)
from pipeline.control.spool import (SpoolPIDGains, SpoolPositionController, spool_closed_loop_response,
                                    spool_pid_update, tune_spool_pid)

__all__ = [
    "SlidingModeGains", "pneumatic_smc_area", "chemofluidic_smc_area", "sliding_surface",
    "PneumaticSlidingModeController", "ChemofluidicSlidingModeController", "product_specific_enthalpy",
    "chamber_heat_loss", "sine_reference", "square_reference", "sweep_reference",
    "SpoolPIDGains", "SpoolPositionController", "tune_spool_pid", "spool_pid_update", "spool_closed_loop_response",
    "PredictiveReservoirController", "reservoir_gain", "catalyst_time_constant", "inlet_open_flow",
]
