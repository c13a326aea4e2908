"""Benchmark: samples/s of each offline observer beside baselines measured in the same run.

Input: a synthetic Festo-axis (``festo_slt20``) log at 1 kHz: 2 Hz, 30 mm
sine about mid-stroke (position, velocity, acceleration analytic), the signed
valve area of a proportional controller (1.2 mm^2 sine, 0.3 rad ahead) and
the 620 kPa gauge supply; the chemofluidic variant on ``ch4_centralized``
with a 1.3 MPa reservoir and 15 mm stroke.  Timed (best of ``repeats`` after
one warm-up call that loads or compiles the numba code), each on one core:

observers (the library calls, input checks included)
    ``energy_pneumatic`` (Ch. III eq. 4), ``energy_chemofluidic`` (Ch. IV eq. 22),
    ``force_error`` (Ch. III eqs. 10-18), ``ukf`` (our filterpy UKF over x, v, P_a, P_b).
baselines
    ``python_loop``: the energy observer's equations (eq. 4 with the orifice
    law of eq. 3 and held inputs) in a plain Python loop, one explicit Euler
    step per sample (less work per sample than the observer's adaptive
    exponential integrator, so the ratio against it is conservative);
    ``solve_ivp``: the same ODE (both chambers, inputs held per sample)
    integrated over the log by ``scipy.integrate.solve_ivp`` (RK45, rtol
    1e-6, atol 1 Pa: the accuracy of the observer's 1 Pa local tolerance;
    right-hand side in plain Python as the loop's; the largest difference
    from the observer is reported as ``max_difference_pa``); ``filterpy_ukf``: the UKF row itself is the
    filterpy baseline (the issue quotes 3 900 samples/s for one).

``ratios``: each observer's samples/s divided by each baseline's.  The
issue's target: every Lyapunov observer at least 5 M samples/s.  ``scale``
multiplies every sample count (tests use a small one).
"""

from __future__ import annotations

import math
import time
from typing import Any, Callable

import numpy as np

__all__ = ["run_observer_benchmark", "synthetic_inputs"]

#: Samples per timed call at scale 1.
SAMPLES = {"energy_pneumatic": 1_000_000, "energy_chemofluidic": 1_000_000, "force_error": 1_000_000,
           "ukf": 2_000, "python_loop": 100_000, "solve_ivp": 20_000}
#: The issue's target for the Lyapunov observers [samples/s].
TARGET = 5.0e6
#: Relative tolerance of the solve_ivp baseline: with scipy's default 1e-3 (500 Pa at 5 bar) RK45 steps
#: over many samples at once; 1e-6 brings it to the observer's accuracy (its local tolerance is 1 Pa).
RTOL = 1e-6


def synthetic_inputs(n: int, chemofluidic: bool = False) -> dict[str, Any]:
    """SI input arrays of ``n`` samples at 1 kHz (module docstring)."""
    t = np.arange(n) * 1e-3
    w = 2 * math.pi * 2.0
    amp = 0.015 if chemofluidic else 0.030
    centre = 0.05 if chemofluidic else 0.075
    x = centre + amp * np.sin(w * t)
    v = amp * w * np.cos(w * t)
    a = -amp * w * w * np.sin(w * t)
    area = (1.0e-6 if chemofluidic else 1.2e-6) * np.sin(w * t + 0.3)
    return {"time": t, "position": x, "velocity": v, "acceleration": a, "valve_area": area}


def _best(fn: Callable[[], Any], repeats: int) -> float:
    fn()  # warm-up: numba cache load / compile, filterpy import
    best = math.inf
    for _ in range(max(1, repeats)):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def _python_flow_law(rig):
    """Eq. (3) (orifice mass flow, signed) as a plain Python closure over the rig's gas."""
    gas = rig.gas
    g, r, temp = gas.gamma, gas.gas_constant, gas.temperature
    crit = (2.0 / (g + 1.0)) ** (g / (g - 1.0))
    k_unchoked = math.sqrt(2.0 * g / (g - 1.0))
    psi_choked = math.sqrt(g * (2.0 / (g + 1.0)) ** ((g + 1.0) / (g - 1.0)))
    inv_sqrt_rt = 1.0 / math.sqrt(r * temp)

    def flow(eff, p_up, p_dn):
        if eff <= 0.0:
            return 0.0
        sign = 1.0
        if p_up < p_dn:
            p_up, p_dn, sign = p_dn, p_up, -1.0
        ratio = p_dn / p_up
        if ratio <= crit:
            psi = psi_choked
        else:
            psi = k_unchoked * math.sqrt(max(ratio ** (2.0 / g) - ratio ** ((g + 1.0) / g), 0.0))
        return sign * eff * p_up * psi * inv_sqrt_rt

    return flow


def _chamber_rates(rig, flow):
    """(dP_a/dt, dP_b/dt) of eq. (4) for held inputs, plain Python."""
    cyl = rig.cylinder
    rt = rig.gas.gas_constant * rig.gas.temperature
    cd, patm = rig.valve.discharge_coefficient, rig.atmospheric_pressure

    def rates(pa, pb, x, v, ak, ps, dt):
        xm = min(max(x + 0.5 * v * dt, 0.0), cyl.stroke)
        va = cyl.dead_volume_a + cyl.area_a * xm
        vb = cyl.dead_volume_b + cyl.area_b * (cyl.stroke - xm)
        if ak > 0.0:
            ma, mb = flow(cd * ak, ps, pa), -flow(cd * ak, pb, patm)
        else:
            ma, mb = -flow(-cd * ak, pa, patm), flow(-cd * ak, ps, pb)
        return (rt * ma - cyl.area_a * v * pa) / va, (rt * mb + cyl.area_b * v * pb) / vb

    return rates


def _python_energy_loop(time_s, x, v, area, ps, rig, p0) -> tuple[list[float], list[float]]:
    """Eq. (4) + eq. (3) in plain Python, explicit Euler per sample (the baseline)."""
    rates = _chamber_rates(rig, _python_flow_law(rig))
    pa = pb = p0
    out_a, out_b = [pa], [pb]
    for k in range(len(time_s) - 1):
        dt = time_s[k + 1] - time_s[k]
        da, db = rates(pa, pb, x[k], v[k], area[k], ps, dt)
        pa += dt * da
        pb += dt * db
        out_a.append(pa)
        out_b.append(pb)
    return out_a, out_b


def _solve_ivp_energy(time_s, x, v, area, ps, rig, p0) -> np.ndarray:
    """The same ODE (eq. 4, held inputs) by scipy's RK45 over the whole log (rtol :data:`RTOL`, atol 1 Pa)."""
    from scipy.integrate import solve_ivp

    rates = _chamber_rates(rig, _python_flow_law(rig))
    t0, dt = float(time_s[0]), float(time_s[1] - time_s[0])
    n = len(time_s)

    def rhs(t, y):
        k = min(int((t - t0) / dt), n - 2)
        return rates(y[0], y[1], x[k], v[k], area[k], ps, dt)

    sol = solve_ivp(rhs, (t0, float(time_s[-1])), [p0, p0], t_eval=time_s, rtol=RTOL, atol=1.0)
    return sol.y


def run_observer_benchmark(scale: float = 1.0, repeats: int = 3) -> dict[str, Any]:
    """Samples/s of every observer and baseline, and the ratios (module docstring).  JSON-ready."""
    from pipeline.observe import (energy_observer_chemofluidic, energy_observer_pneumatic,
                                  force_error_observer_pneumatic, ukf_pneumatic)
    from pipeline.physics.params import load_rig

    pneu = load_rig("festo_slt20")
    chemo = load_rig("ch4_centralized")
    counts = {k: max(int(v * scale), 50) for k, v in SAMPLES.items()}
    results: dict[str, dict[str, Any]] = {}

    def record(name: str, n: int, seconds: float, kind: str, what: str) -> None:
        results[name] = {"samples": n, "seconds": seconds, "samples_per_second": n / seconds, "kind": kind,
                         "what": what}

    d = synthetic_inputs(counts["energy_pneumatic"])
    ps = pneu.supply_pressure
    s = _best(lambda: energy_observer_pneumatic(d["time"], d["position"], d["velocity"], d["valve_area"], ps, pneu,
                                                initial_pressure=101325.0), repeats)
    record("energy_pneumatic", counts["energy_pneumatic"], s, "observer", "Ch. III eq. (4), numba")
    dc = synthetic_inputs(counts["energy_chemofluidic"], chemofluidic=True)
    s = _best(lambda: energy_observer_chemofluidic(dc["time"], dc["position"], dc["velocity"], dc["valve_area"],
                                                   1.3e6, chemo, initial_pressure=101325.0), repeats)
    record("energy_chemofluidic", counts["energy_chemofluidic"], s, "observer", "Ch. IV eq. (22), numba")
    d = synthetic_inputs(counts["force_error"])
    s = _best(lambda: force_error_observer_pneumatic(d["time"], d["position"], d["velocity"], d["acceleration"],
                                                     d["valve_area"], ps, pneu, initial_pressure=101325.0), repeats)
    record("force_error", counts["force_error"], s, "observer", "Ch. III eqs. (10)-(18), numba")
    d = synthetic_inputs(counts["ukf"])
    s = _best(lambda: ukf_pneumatic(d["time"], d["position"], d["valve_area"], ps, pneu, initial_pressure=101325.0,
                                    velocity=d["velocity"]), max(1, repeats - 2))
    record("ukf", counts["ukf"], s, "baseline", "filterpy UnscentedKalmanFilter over (x, v, P_a, P_b), RK4 plant")
    d = synthetic_inputs(counts["python_loop"])
    lists = {k: d[k].tolist() for k in ("time", "position", "velocity", "valve_area")}
    s = _best(lambda: _python_energy_loop(lists["time"], lists["position"], lists["velocity"], lists["valve_area"],
                                          ps, pneu, 101325.0), max(1, repeats - 2))
    record("python_loop", counts["python_loop"], s, "baseline", "eq. (4) in plain Python, Euler per sample")
    d = synthetic_inputs(counts["solve_ivp"])
    lists = {k: d[k].tolist() for k in ("position", "velocity", "valve_area")}
    s = _best(lambda: _solve_ivp_energy(d["time"], lists["position"], lists["velocity"], lists["valve_area"], ps,
                                        pneu, 101325.0), max(1, repeats - 2))
    record("solve_ivp", counts["solve_ivp"], s, "baseline", f"eq. (4) by scipy solve_ivp RK45, rtol {RTOL:g}, atol 1 Pa")
    ref = _solve_ivp_energy(d["time"], lists["position"], lists["velocity"], lists["valve_area"], ps, pneu, 101325.0)
    ours = energy_observer_pneumatic(d["time"], d["position"], d["velocity"], d["valve_area"], ps, pneu,
                                     initial_pressure=101325.0)
    results["solve_ivp"]["max_difference_pa"] = float(max(np.max(np.abs(ref[0] - ours[0])),
                                                           np.max(np.abs(ref[1] - ours[1]))))

    baselines = {"python_loop": "python_loop", "solve_ivp": "solve_ivp", "filterpy_ukf": "ukf"}
    ratios = {obs: {b: results[obs]["samples_per_second"] / results[src]["samples_per_second"]
                    for b, src in baselines.items()}
              for obs in ("energy_pneumatic", "energy_chemofluidic", "force_error")}
    return {
        "benchmark": "observers",
        "results": results,
        "ratios": ratios,
        "target_samples_per_second": TARGET,
        "meets_target": {obs: results[obs]["samples_per_second"] >= TARGET
                         for obs in ("energy_pneumatic", "energy_chemofluidic", "force_error")},
        "issue_reference": {"python_loop": 0.64e6, "numba": 10.7e6, "solve_ivp": 0.15e6, "filterpy_ukf": 3900.0},
        "scale": float(scale),
    }
