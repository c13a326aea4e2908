"""The run and observer benchmarks at a tiny scale (structure and internal consistency; no speed asserted)."""

from __future__ import annotations

import json

import numpy as np

from pipeline.bench.observers import _python_energy_loop, _solve_ivp_energy, run_observer_benchmark, synthetic_inputs
from pipeline.bench.run import benchmark_log, run_run_benchmark
from pipeline.observe import energy_observer_pneumatic
from pipeline.physics.params import load_rig


def test_baselines_integrate_the_observers_equations():
    # the Python loop (Euler) and solve_ivp solve eq. (4) like the numba observer: same trajectory
    rig = load_rig("festo_slt20")
    d = synthetic_inputs(3000)
    ours = energy_observer_pneumatic(d["time"], d["position"], d["velocity"], d["valve_area"], rig.supply_pressure,
                                     rig, initial_pressure=101325.0)
    loop = _python_energy_loop(d["time"].tolist(), d["position"].tolist(), d["velocity"].tolist(),
                               d["valve_area"].tolist(), rig.supply_pressure, rig, 101325.0)
    ivp = _solve_ivp_energy(d["time"], d["position"].tolist(), d["velocity"].tolist(), d["valve_area"].tolist(),
                            rig.supply_pressure, rig, 101325.0)
    late = slice(1000, None)  # after the start transient, where Euler's O(dt) error is largest
    scale = np.max(ours[0]) - np.min(ours[0])
    assert np.max(np.abs(np.array(loop[0])[late] - ours[0][late])) < 0.05 * scale
    assert np.max(np.abs(ivp[0][late] - ours[0][late])) < 0.02 * scale


def test_observer_benchmark_structure():
    r = run_observer_benchmark(scale=0.002, repeats=1)
    json.dumps(r, allow_nan=False)
    assert set(r["results"]) == {"energy_pneumatic", "energy_chemofluidic", "force_error", "ukf", "python_loop",
                                 "solve_ivp"}
    for obs, ratios in r["ratios"].items():
        for base, value in ratios.items():
            src = {"filterpy_ukf": "ukf"}.get(base, base)
            assert value == r["results"][obs]["samples_per_second"] / r["results"][src]["samples_per_second"]


def test_run_benchmark_small(tmp_path):
    r = run_run_benchmark(tmp_path, scale=4.0 / 600.0, repeats=1, cold=False)
    json.dumps(r, allow_nan=False)
    assert r["log"]["samples"] == 4001
    assert r["warm_seconds"] > 0 and set(r["warm_stage_seconds"]) >= {"ingest", "condition", "observe", "write_mcap"}
    path, setup = benchmark_log(tmp_path, scale=4.0 / 600.0)
    assert setup == 0.0 and path.name == r["log"]["file"]  # cached
