"""Identify h jointly with the catalyst-bed thermal state of our Ch. II model (``identify --wall-heat --bed-state``).

The model is :mod:`pipeline.replay.wall_heat` with the bed of :mod:`pipeline.physics.catalyst_bed`:

    Q_wall = (h A_w + G_0)(T - T_w),    C_b dT_b/dt = k_cat Q_D - G_b (T_b - T_amb),    tau(T_b) of eq. (23)

Fitted, by ``scipy.optimize.least_squares`` (trf, bounds, on the logarithms of the parameters) of the
replayed against the measured pressure over all the given runs (residual / range / sqrt(n) per run, so
the cost is the summed squared NRMSE of :func:`pipeline.replay.identify_heat.fit_wall_heat`):

- h [W/(m^2 K)] and, when the runs have wall areas differing by more than 20 % (the 1-in and 4-in held
  chambers), the lumped wall conductance G_0 [W/K]: with one geometry (the vessel) h A_w and G_0 are one
  number, G_0 is held at 0;
- the bed's heat capacity C_b [J/K], its conductance to the ambient G_b [W/K] and its temperature at the
  start of the runs T_b0 [K] (one value for all runs: a rig at its usual rest state).  ``held_bed``: C_b
  and G_b held from another fit (the same catalyst pack feeds both Ch. II rigs; the vessel's 1 to 5 s
  openings heat the bed whatever C_b and G_b, the 50 ms pulses of the cylinder runs determine them).

Start values are neutral, not the emulator's: h from the h-only fit, G_0 half of its h A_w, C_b 1 J/K,
G_b 0.05 W/K, T_b0 the rig's ``catalyst_temperature``.  Standard errors: white residual,
s^2 (J^T J)^-1 in the log parameters, times the value.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from pipeline.errors import BadInputError
from pipeline.physics.params import ChemofluidicRig
from pipeline.replay.identify_heat import SingleVolumeRun, WallHeatFit, _replay, fit_wall_heat
from pipeline.replay.models import prediction_metrics
from pipeline.replay.wall_heat import WallHeatModel, wall_areas

__all__ = ["fit_wall_heat_bed", "print_fit", "BED_BOUNDS", "GEOMETRY_SPREAD"]

#: Bounds of the fitted parameters (physical ranges, wide).
BED_BOUNDS = {"heat_transfer_coefficient": (1e-4, 1e3), "wall_conductance": (1e-6, 10.0),
              "bed_heat_capacity": (1e-2, 1e3), "bed_conductance": (1e-4, 10.0),
              "bed_initial_temperature": (250.0, 700.0)}
#: Ratio of the largest to the smallest wall area above which G_0 is fitted beside h.
GEOMETRY_SPREAD = 1.2


def _wall_area(run: SingleVolumeRun, rig: ChemofluidicRig) -> float:
    volume = np.array([rig.volume]) if run.volume is None else np.asarray(run.volume)
    return float(np.median(wall_areas(volume, rig, run.fixed_vessel)))


def _residual(runs: Sequence[SingleVolumeRun], rig: ChemofluidicRig, model: WallHeatModel) -> np.ndarray:
    parts = []
    for r in runs:
        ok = np.isfinite(r.measured)
        span = float(np.ptp(r.measured[ok]))
        p = _replay(r, rig, model)[ok]
        e = (p - r.measured[ok]) / (span * math.sqrt(ok.sum()))
        parts.append(np.where(np.isfinite(e), e, 1e3))
    return np.concatenate(parts)


def fit_wall_heat_bed(runs: Sequence[SingleVolumeRun], rig: ChemofluidicRig, *, held_bed: WallHeatModel | None = None,
                      held_from: str = "") -> WallHeatFit:
    """h (and G_0), C_b, G_b, T_b0 by least squares over ``runs`` (module docstring); NRMSE per run of
    eq. (44), of the h-only model and of ours with the bed state."""
    from scipy.optimize import least_squares

    if not runs:
        raise BadInputError("wall-heat identification needs at least one run")
    if held_bed is not None and not held_bed.has_bed_state:
        raise BadInputError(f"--bed-from: the file has no bed state to hold ({held_from or 'given model'})")
    h_only = fit_wall_heat(runs, rig)
    areas = [_wall_area(r, rig) for r in runs]
    two_geometries = max(areas) / min(areas) > GEOMETRY_SPREAD
    h0 = h_only.heat_transfer_coefficient
    start = {"heat_transfer_coefficient": h0 / 2 if two_geometries else h0,
             "wall_conductance": 0.5 * h0 * float(np.mean(areas)), "bed_heat_capacity": 1.0,
             "bed_conductance": 0.05, "bed_initial_temperature": rig.propellant.catalyst_temperature}
    names = ["heat_transfer_coefficient"] + (["wall_conductance"] if two_geometries else [])
    names += ["bed_initial_temperature"] if held_bed is not None else \
        ["bed_heat_capacity", "bed_conductance", "bed_initial_temperature"]
    base = WallHeatModel(h0, bed_heat_capacity=held_bed.bed_heat_capacity if held_bed else 1.0,
                         bed_conductance=held_bed.bed_conductance if held_bed else 0.05)

    def model(x: np.ndarray) -> WallHeatModel:
        return base._replace(**{n: float(math.exp(v)) for n, v in zip(names, x)})

    x0 = np.log([min(max(start[n], BED_BOUNDS[n][0] * 1.01), BED_BOUNDS[n][1] / 1.01) for n in names])
    lo, hi = (np.log([BED_BOUNDS[n][i] for n in names]) for i in (0, 1))
    sol = least_squares(lambda x: _residual(runs, rig, model(x)), x0, bounds=(lo, hi), diff_step=1e-4,
                        x_scale=1.0, xtol=1e-10, ftol=1e-10)
    best = model(sol.x)
    dof = max(sol.fun.size - len(names), 1)
    s2 = 2.0 * sol.cost / dof
    try:
        cov = s2 * np.linalg.inv(sol.jac.T @ sol.jac)
        std = {n: float(getattr(best, n) * math.sqrt(max(cov[i, i], 0.0))) for i, n in enumerate(names)}
    except np.linalg.LinAlgError:
        std = {}
    fit = WallHeatFit(best.heat_transfer_coefficient, model=best, fitted=tuple(names), std=std, held_from=held_from,
                      sources=dict(h_only.sources))
    for r in runs:
        row = h_only.runs[r.name]
        fit.runs[r.name] = {"nrmse_wall_heat": prediction_metrics(_replay(r, rig, best), r.measured)["nrmse"],
                            "nrmse_h_only": row["nrmse_wall_heat"], "nrmse_eq44": row["nrmse_eq44"]}
    return fit


def print_fit(fit: WallHeatFit, rig_name: str) -> None:
    """One line per parameter and per run (the command's output)."""
    m = fit.wall_model()
    print(f"rig {rig_name}: area-scaled wall heat with the catalyst-bed state (fitted: {', '.join(fit.fitted)})")
    for name, unit in (("heat_transfer_coefficient", "W/(m^2 K)"), ("wall_conductance", "W/K"),
                       ("bed_heat_capacity", "J/K"), ("bed_conductance", "W/K"), ("bed_initial_temperature", "K")):
        std = f" +/- {fit.std[name]:.3g}" if name in fit.std else (" (held)" if name not in fit.fitted else "")
        print(f"  {name:28s} {getattr(m, name):.5g} {unit}{std}")
    for name, row in fit.runs.items():
        print(f"  {name:32s} NRMSE ours {row['nrmse_wall_heat']:.3f}   h only {row['nrmse_h_only']:.3f}   "
              f"eq. (44) {row['nrmse_eq44']:.3f}")
