"""Identification of the rig parameters the observers depend on, from a log with pressure sensors.

``identify(log, rig, what=...) -> IdentificationResult`` fits, by least squares
(:func:`scipy.optimize.least_squares`, :func:`numpy.linalg.lstsq`):

* **Valve discharge coefficient** (``"discharge_coefficient"``) of the 4-way
  valve, pneumatic (Ch. III) or hot-gas (Ch. IV).  *The model fitted is the
  observer's own*: the energy-based observer (Ch. III eq. 4, isothermal
  chambers, or Ch. IV eq. 22 fed by the measured reservoir pressure) run by
  :func:`pipeline.observe.energy_observer_pneumatic` /
  :func:`~pipeline.observe.energy_observer_chemofluidic` on the logged position,
  velocity, commanded valve area and supply pressure, started at the measured
  chamber pressures.  The observer is an open-loop copy of the chamber model
  (its estimate converges because the flow law is dissipative, not because it
  is corrected by a measurement), so its error after convergence *is* the
  trajectory error of that model: the Cd that minimises the output error of
  the observer model on a sensors run is the Cd that makes the observer best
  on that run.  The adiabatic law (Ch. III eq. 2) would give a different,
  "more physical" number that the observer would then use in the wrong model.
  Residual: S(P_model) - P_measured per chamber, where S is the transducer's
  conditioning filter (2nd-order Butterworth, 100 Hz Ch. III choice, 30 Hz
  Ch. IV text) applied to the prediction, so the filter's ~2 ms (100 Hz) or
  7.5 ms (30 Hz) group delay does not bias Cd.  The constant Cd goes into the
  rig file (the observer uses one number).  The valve input is the commanded
  ``valve_area`` by default or the area of the measured spool
  (``valve_source="spool_position"``): fit with the input the observer will use.
  The best constant depends on the motion (a slow run lives at small openings,
  where the valve's Cd falls and the spool dynamics act: 0.35 at 0.25 Hz,
  0.68 at 2 Hz on the emulated Festo rig): identify on a run like the
  sensorless one (docs/IDENTIFICATION.md).
* **Cd as a function of the opening** (``"discharge_coefficient_curve"``):
  Cd(f), f = |A|/A_max, either exponential saturation
  Cd_peak (1 - exp(-f/f_c)) (``cd_curve="saturation"``) or piecewise linear
  over ``knots`` (``cd_curve="piecewise"``), applied as the effective area
  Cd(f) A fed to the same observer with Cd = 1.  A knot is fitted only where
  the data hold at least ``min_support`` samples of opening near it (hat-function
  weight); others are dropped with a warning.  The curve is reported (and
  written as a comment): the observer and the rig format carry a constant Cd only.
  Knots or law parameters that end on their bounds are flagged.
* **Spool lag** (``"spool_lag"``): a first-order lag tau on the commanded area,
  fitted jointly with a constant Cd (the commanded area leads the spool; the
  MPYE's internal loop is not modelled by the observer).  Reported with the Cd
  of that joint fit; the rig file keeps the observer-model Cd (the observer
  runs without the lag).
* **Friction** (``"friction"``, optionally ``"mass"``): viscous B and Coulomb
  F_c from the load equation (Ch. III eq. 1, Ch. IV eq. 8)
  M a + B v + F_c sgn(v) = P_a A_a - P_b A_b - P_atm A_r, linear least squares
  on the samples moving faster than ``min_speed``.  The pressures are filtered
  by the transducers, so the regressors (a, v, sgn v from zero-lag estimates)
  are passed through the same filter: S is linear, S(F) = M S(a) + B S(v) + F_c S(sgn v).
* **Catalyst pack** (``"catalyst_area"`` = A_cat, ``"k_cat"`` =
  ``catalyst_heat_loss``, optionally ``"catalyst_temperature"``, the T of eq. 23
  that sets the pack's lag): the vessel / held-chamber / reservoir pressure of
  Ch. II eqs. (7), (19)-(23), (33), (44), (47) and Ch. IV eqs. (3), (4), (6), (9)
  driven by the inlet valve state (delayed by the rig's transport delay), the
  measured tank pressure, the volume and the outflow (Ch. II exhaust valve to
  the atmosphere; Ch. IV 4-way valve to the chamber it charges, at the
  measured chamber pressure).  Fitted on windows around each inlet opening,
  each started at the measured pressure with an empty pack.  In every
  pressure-only model of the dissertation A_cat and k_cat enter only through
  the product C*(A_cat) ((1 - k_cat) Delta H_r + C_p (T_in - T_ref)), i.e. the
  enthalpy delivered per unit time: they cannot be told apart from pressures
  (the sensible term is 3% of the total).  Asked for both, the fit checks the
  correlation of their Jacobian columns; above ``0.99`` it fits A_cat only
  (the one the text says drifts), holds k_cat at the rig value and warns.

Uncertainty.  Standard errors from the Jacobian at the optimum, two ways:
white-noise s^2 (J^T J)^-1 and a block "sandwich" (J^T J)^-1 (sum_b g_b g_b^T)
(J^T J)^-1, g_b = J_b^T r_b over contiguous blocks a few residual correlation
lengths long (model error is not white: it repeats with the motion).  The
reported ``std`` is the larger; 95% intervals are +/- 1.96 std.  Run-to-run
scatter (another run of the same rig) is larger still; the before/after
evaluation on a held-out log measures what the number is worth.

``write_params`` writes a rig override TOML (``base = "festo_slt20"`` plus the
identified values with units and a source line) that
:func:`pipeline.physics.params.load_rig` reads; ``observer_error_before_after``
and ``catalyst_model_error_before_after`` report the observer's (or the
reservoir model's) error with the nominal and with the identified rig on
held-out logs.

Units SI throughout (Pa absolute, m, s, kg, K, m^2).

The package, one job per module: :mod:`.results` (names, defaults, result
types), :mod:`.inputs` (log, rig, motion, valve input, transducer filter),
:mod:`.uncertainty` (least squares and standard errors), :mod:`.valve`,
:mod:`.friction`, :mod:`.catalyst` (the fits), :mod:`.fit` (``identify``),
:mod:`.parameter_file` (``write_params``), :mod:`.evaluation` (held-out
before/after).  Everything is importable from ``pipeline.replay.identify`` as
it was from the single module.
"""

from .results import (CORRELATION_LIMIT, DEFAULT_KNOTS, DEFAULT_SENSOR_CUTOFF_HZ, FILTER_SETTLE, PARAMETER_ALIASES,
                      POORLY_DETERMINED, SHORT_PULSE, FitGroup, FittedParameter, IdentificationError,
                      IdentificationResult)
from .inputs import sensor_filter
from .valve import discharge_coefficient_curve
from .catalyst import HEAT_LOSS_RAMP, simulate_catalyst_volume
from .fit import identify
from .parameter_file import identify_to_file, write_params
from .evaluation import (SHIPPED_PLAN, catalyst_model_error_before_after, observer_error_before_after,
                         shipped_datasets_before_after)

# the helpers the single module had at top level, for callers written against it
from .inputs import (_as_log, _as_rig, _channel, _first_order_lag, _motion, _read, _sensor_cutoff,  # noqa: F401
                     _uniform_time, _valve_area, _window_mask)
from .uncertainty import (_Fit, _blocks, _column_correlation, _correlation, _correlation_length,  # noqa: F401
                          _covariances, _least_squares, _parameters, _residual_stats)
from .valve import _ValveData, _fit_cd_curve, _fit_constant_cd, _fit_lag, _observer_model, _valve_data  # noqa: F401
from .friction import _fit_friction  # noqa: F401
from .catalyst import (_VolumeData, _activity_windows, _catalyst_rig, _fit_catalyst,  # noqa: F401
                       _median_pulse_width, _product_enthalpy, _volume_data)

__all__ = [
    "IdentificationError",
    "FittedParameter",
    "FitGroup",
    "IdentificationResult",
    "identify",
    "write_params",
    "identify_to_file",
    "observer_error_before_after",
    "catalyst_model_error_before_after",
    "discharge_coefficient_curve",
    "simulate_catalyst_volume",
    "sensor_filter",
    "shipped_datasets_before_after",
    "PARAMETER_ALIASES",
    "DEFAULT_KNOTS",
]
