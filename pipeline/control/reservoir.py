"""Predictive on/off control of the hot-gas reservoir pressure (Ch. IV sec. 3.a, eqs. 9-12).

The propellant valve is binary and the peroxide needs T_u = 15 ms to reach
the catalyst bed.  With the outflow and the heat loss treated as
disturbances, eq. (10) models the reservoir as

    P'(s) / mdot(s) = b e^{-T_u s} / (tau s + 1),   b = Delta H_r (1 - k_cat)(R/c_v) / V

(R/c_v = gamma - 1 of the products, V the reservoir volume, Delta H_r the
heat released per kg of solution, tau the catalyst time constant of eq. 5).
State-space form (eq. 11) with x = [P, P']^T:

    x' = A x + B mdot(t - T_u),   A = [[0, 1], [0, -1/tau]],   B = [0, b/tau]^T

The printed B is garbled; this one follows from eq. (10): tau P'' + P' = b
mdot.  The input is the mass flow, mdot = u mdot_open with u in {0, 1} and
mdot_open the inlet flow of an open valve (Ch. IV eq. 3, C* sqrt(P_tank - P))
at the pressures of the decision instant; the controller stores past inputs
as mass flows so each keeps the flow it had.  The c_p T_in term of eq. (4) is
absent from eq. (10) (the text drops it); it is an unmodelled, undelayed part
of the inflow that the feedback absorbs.

Decisions are taken on a fixed grid t_k = t_0 + k T_s (T_s the valve's
switching period).  At t_k the controller predicts (eq. 12)

    x^(t + T_u + T_d) = e^{A(T_u+T_d)} x(t)                             free response
                        + sum_j Gamma_j mdot_{k-j}                      inputs still in the pipe
                        + e^{A(T_d - T_s)} G(T_s) B mdot_open u_i       the next pulse

with G(h) = int_0^h e^{A s} ds, Gamma_j = e^{A(T_d + (j-1)T_s)} G(min(jT_s, T_u) - (j-1)T_s) B
for the j-th previous slot (the part of it applied less than T_u ago).  All
matrices come from ``scipy.linalg.expm`` (G B from the augmented matrix
[[A, B], [0, 0]]) once, at construction.  The candidate u in {0, 1} that
minimises s^2 at the horizon, s = (P' - P_d') + lambda_p (P - P_d), is
applied for the next T_s (the desired pressure is extrapolated linearly to
the horizon with its rate).  The candidate pulse is assumed to be followed by
a closed valve, so T_d >= T_s.

Choices (documented defaults of :meth:`PredictiveReservoirController.from_rig`):
T_s = 10 ms (the Parker series 9 valve opens/closes in a few ms; 10 ms gives
clean pulses and is below the 15 ms delay), T_d = 2 T_s (the horizon ends one
slot after the candidate pulse, when most of it has been delivered),
lambda_p = 1/tau: the model's free response settles at P + tau P', so with
that weight s/lambda_p = (P + tau P') - P_d at the horizon is the error of
the pressure the system will settle at, i.e. the cost weighs exactly what the
pulse leaves behind (for a tracked P_d the rate error adds).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable

import numpy as np
from scipy.linalg import expm

from pipeline.errors import ParameterError
from pipeline.physics.liquid import inlet_mass_flow
from pipeline.physics.params import ChemofluidicRig
from pipeline.physics.thermochem import arrhenius_time_constant, heat_of_decomposition

__all__ = ["PredictiveReservoirController", "reservoir_gain", "catalyst_time_constant", "inlet_open_flow"]



def reservoir_gain(rig: ChemofluidicRig) -> float:
    """b = Delta H_r (1 - k_cat)(gamma - 1) / V [Pa/kg], Ch. IV eq. (10): P' per unit mass flow at steady state.

    Delta H_r per kg of solution from :func:`pipeline.physics.thermochem.heat_of_decomposition`
    (liquid-water product, 2021 kJ/kg at 70%).
    """
    prop = rig.propellant
    return (float(heat_of_decomposition(prop.mass_fraction_h2o2)) * (1.0 - prop.catalyst_heat_loss)
            * (rig.products.gas.gamma - 1.0) / rig.volume)


def catalyst_time_constant(rig: ChemofluidicRig) -> float:
    """tau = 1 / (K_0 exp(-E_a / (R T_cat))) [s], Ch. IV eq. (5), at the rig's catalyst temperature."""
    prop = rig.propellant
    return float(arrhenius_time_constant(prop.pre_exponential_factor, prop.activation_energy,
                                         prop.catalyst_temperature))


def inlet_open_flow(rig: ChemofluidicRig) -> Callable[[float], float]:
    """mdot_open(P_reservoir) [kg/s] of the open inlet valve and catalyst pack, Ch. IV eqs. (1)-(3).

    mdot = C* sqrt(P_tank - P) (:func:`pipeline.physics.liquid.inlet_mass_flow`),
    zero if the reservoir is above the tank (no back flow through a check-less
    valve is modelled by the controller).
    """
    prop = rig.propellant

    def flow(p: float) -> float:
        return max(float(inlet_mass_flow(prop, prop.tank_pressure, p)), 0.0)

    return flow


class PredictiveReservoirController:
    """Binary predictive controller of the reservoir pressure (Ch. IV eqs. 9-12).

    Parameters: ``gain`` b [Pa/kg], ``time_constant`` tau [s],
    ``transport_delay`` T_u [s], ``sample_time`` T_s [s] (switching period),
    ``horizon`` T_d [s] (>= T_s), ``lambda_p`` [1/s], ``open_flow`` mdot_open
    [kg/s] as a constant or a function of the reservoir pressure (used when
    :meth:`step` gets no ``open_flow``).  ``account_for_delay=False`` drops the
    pending-input term of eq. (12) (the prediction then ignores the pulses
    still travelling to the catalyst: for comparison only).
    """

    def __init__(self, gain: float, time_constant: float, transport_delay: float, sample_time: float,
                 horizon: float, lambda_p: float, open_flow: float | Callable[[float], float] | None = None,
                 *, account_for_delay: bool = True) -> None:
        if not (gain > 0.0 and time_constant > 0.0 and transport_delay >= 0.0 and sample_time > 0.0
                and lambda_p >= 0.0):
            raise ParameterError("reservoir controller needs gain, tau, T_s > 0 and T_u, lambda_p >= 0")
        if horizon < sample_time:
            raise ParameterError(f"prediction horizon {horizon} s shorter than the switching period {sample_time} s")
        self.gain, self.time_constant = float(gain), float(time_constant)
        self.transport_delay, self.sample_time = float(transport_delay), float(sample_time)
        self.horizon, self.lambda_p = float(horizon), float(lambda_p)
        self.account_for_delay = bool(account_for_delay)
        self._open_flow = open_flow

        a = np.array([[0.0, 1.0], [0.0, -1.0 / self.time_constant]])
        b = np.array([0.0, self.gain / self.time_constant])

        def phi(h: float) -> np.ndarray:
            return expm(a * h)

        def gamma(h: float) -> np.ndarray:  # G(h) B = int_0^h e^{As} ds B via the augmented matrix
            m = np.zeros((3, 3))
            m[:2, :2] = a
            m[:2, 2] = b
            return expm(m * h)[:2, 2]

        ts, tu, td = self.sample_time, self.transport_delay, self.horizon
        self._free = phi(tu + td)
        self._next = phi(td - ts) @ gamma(ts)
        n_pending = int(math.ceil(tu / ts - 1e-9)) if tu > 0.0 else 0
        self._pending = [phi(td + (j - 1) * ts) @ gamma(min(j * ts, tu) - (j - 1) * ts)
                         for j in range(1, n_pending + 1)]
        self.reset()

    @classmethod
    def from_rig(cls, rig: ChemofluidicRig, *, sample_time: float = 0.010, horizon: float | None = None,
                 lambda_p: float | None = None, account_for_delay: bool = True,
                 time_constant: float | None = None) -> PredictiveReservoirController:
        """Controller for a Ch. IV rig: b from :func:`reservoir_gain`, tau from eq. (5) at the
        catalyst temperature (or ``time_constant``), T_u the propellant transport delay,
        open flow from :func:`inlet_open_flow`; T_d defaults to 2 T_s and lambda_p to 1/tau."""
        tau = catalyst_time_constant(rig) if time_constant is None else time_constant
        return cls(reservoir_gain(rig), tau, rig.propellant.transport_delay, sample_time,
                   2.0 * sample_time if horizon is None else horizon,
                   1.0 / tau if lambda_p is None else lambda_p, inlet_open_flow(rig),
                   account_for_delay=account_for_delay)

    def reset(self) -> None:
        """Forget past inputs and the decision clock; the valve is closed."""
        self._past = deque([0.0] * len(self._pending), maxlen=max(len(self._pending), 1))
        self._u = 0
        self._next_time: float | None = None
        self.last_prediction = np.zeros(2)

    def pulse_increment(self, open_flow: float) -> float:
        """Pressure rise [Pa] one pulse of ``open_flow`` [kg/s] brings once felt: b mdot_open T_s."""
        return self.gain * open_flow * self.sample_time

    def predict(self, pressure: float, pressure_rate: float, pulse_flow: float) -> np.ndarray:
        """Predicted [P, P'] at t + T_u + T_d for a next-slot mass flow ``pulse_flow`` [kg/s] (eq. 12)."""
        x = self._free @ np.array([pressure, pressure_rate])
        if self.account_for_delay:
            for gam, flow in zip(self._pending, self._past):
                x = x + gam * flow
        return x + self._next * pulse_flow

    def step(self, t: float, pressure: float, pressure_rate: float, pressure_desired: float,
             pressure_desired_rate: float = 0.0, open_flow: float | None = None) -> int:
        """Valve command (0 closed, 1 open) at time ``t`` [s] for the measured reservoir
        pressure [Pa] and its rate [Pa/s]; held between decisions (every T_s)."""
        ts = self.sample_time
        if self._next_time is not None and t < self._next_time - 1e-6 * ts:
            return self._u
        if open_flow is None:
            if self._open_flow is None:
                raise ParameterError("no open-valve mass flow: pass open_flow to step() or the constructor")
            open_flow = self._open_flow(pressure) if callable(self._open_flow) else self._open_flow
        open_flow = max(float(open_flow), 0.0)
        lead = self.transport_delay + self.horizon
        p_target = pressure_desired + pressure_desired_rate * lead
        closed = self.predict(pressure, pressure_rate, 0.0)
        opened = closed + self._next * open_flow
        s_closed = (closed[1] - pressure_desired_rate) + self.lambda_p * (closed[0] - p_target)
        s_open = (opened[1] - pressure_desired_rate) + self.lambda_p * (opened[0] - p_target)
        self._u = 1 if s_open * s_open < s_closed * s_closed else 0
        self.last_prediction = opened if self._u else closed
        if self._pending:
            self._past.appendleft(open_flow * self._u)  # most recent slot first (j = 1)
        if self._next_time is None:
            self._next_time = t + ts
        else:
            self._next_time += ts
            if self._next_time <= t:  # calls skipped slots: resynchronise
                self._next_time = t + ts
        return self._u
