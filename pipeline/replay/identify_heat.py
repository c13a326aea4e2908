"""Identify the wall heat-transfer coefficient h of our Ch. II model from vessel / held-cylinder runs.

h of :mod:`pipeline.replay.wall_heat` (Q = h A_w (T - T_w)) minimises the summed squared NRMSE of the
replayed against the measured pressure over one or more runs of one rig (bounded scalar search on
log h, scipy ``minimize_scalar``; the replay is ~20 ms per 10 s run).  The dissertation's eq. (44)
replay is reported beside it on the same runs.  ``write_wall_heat`` writes the result as TOML
(value, unit, source: the logs and their sha256), read back by :func:`read_wall_heat`.

Used by ``python -m pipeline identify LOG --wall-heat [--also LOG ...] -o FILE`` (docs/IDENTIFICATION.md);
``--bed-state`` fits h jointly with the lumped wall conductance and the catalyst-bed state
(:mod:`pipeline.replay.identify_bed`), whose keys the file then carries (:data:`BED_KEYS`).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from pipeline.errors import BadInputError
from pipeline.log import Log
from pipeline.logformat.atomic import atomic_output
from pipeline.observe.offline import hold_missing
from pipeline.physics.params import ChemofluidicRig
from pipeline.replay.models import SINGLE_VOLUME_KINDS, prediction_metrics, replay_single_volume
from pipeline.replay.wall_heat import WallHeatModel, replay_single_volume_wall

__all__ = ["SingleVolumeRun", "WallHeatFit", "single_volume_run", "fit_wall_heat", "write_wall_heat",
           "read_wall_heat", "identify_wall_heat_to_file", "H_BOUNDS"]

#: Search interval of h [W/(m^2 K)] (natural to forced convection of a gas in a closed volume).
H_BOUNDS = (1e-3, 1e3)


@dataclass(frozen=True)
class SingleVolumeRun:
    """The inputs and measured pressure of one Ch. II run, as the replays take them."""

    name: str
    time: np.ndarray
    inlet: np.ndarray
    tank: np.ndarray
    measured: np.ndarray
    volume: np.ndarray | None
    volume_rate: np.ndarray | None
    exhaust: np.ndarray | None
    initial_pressure: float
    fixed_vessel: bool
    sha256: str = ""


def single_volume_run(log: Log, rig: ChemofluidicRig, name: str = "") -> SingleVolumeRun:
    """The replay inputs of a Ch. II log (the same reading as :func:`pipeline.replay.models.replay_log`)."""
    kind = str(log.metadata.get("kind", ""))
    if kind not in SINGLE_VOLUME_KINDS:
        raise BadInputError(f"{name or 'log'}: kind {kind!r} is not a Ch. II single-volume run {SINGLE_VOLUME_KINDS}")
    target = "pressure_vessel" if kind == "fixed_vessel" else "pressure_a"
    missing = [c for c in ("inlet_valve", "pressure_tank", target) if not log.has(c)]
    if kind != "fixed_vessel" and not log.has("position"):
        missing.append("position")
    if missing:
        raise BadInputError(f"{name or 'log'}: missing channel(s) {missing} for the wall-heat identification")
    t = log.time
    volume = volume_rate = None
    if kind != "fixed_vessel":
        cyl = rig.cylinder
        x = np.clip(hold_missing(log.channel("position")), 0.0, cyl.stroke)
        volume = cyl.dead_volume_a + cyl.area_a * x
        if kind == "variable_stroke":
            v = hold_missing(log.channel("condition/velocity")) if log.has("condition/velocity") else np.gradient(x, t)
            volume_rate = cyl.area_a * v
        else:
            volume = np.full(t.size, float(np.median(volume)))
    measured = log.channel(target)
    ok = np.flatnonzero(np.isfinite(measured))
    if ok.size == 0:
        raise BadInputError(f"{name or 'log'}: {target} has no finite sample")
    exhaust = hold_missing(log.channel("exhaust_valve")) if log.has("exhaust_valve") else None
    return SingleVolumeRun(name, t, hold_missing(log.channel("inlet_valve")), hold_missing(log.channel("pressure_tank")),
                           measured, volume, volume_rate, exhaust, float(measured[ok[0]]), kind == "fixed_vessel",
                           str(log.metadata.get("sha256", "")))


def _replay(run: SingleVolumeRun, rig: ChemofluidicRig, h: float | WallHeatModel) -> np.ndarray:
    model = h if isinstance(h, WallHeatModel) else WallHeatModel(h)
    return replay_single_volume_wall(run.time, run.inlet, run.tank, rig, model, volume=run.volume,
                                     volume_rate=run.volume_rate, exhaust_valve=run.exhaust,
                                     initial_pressure=run.initial_pressure, fixed_vessel=run.fixed_vessel)["pressure"]


@dataclass
class WallHeatFit:
    """The identified h and, per run, NRMSE of our model at h and of the dissertation's eq. (44) replay.

    ``model``: the whole identified model when more than h was fitted (``identify --wall-heat --bed-state``,
    :mod:`pipeline.replay.identify_bed`); ``fitted``: the names fitted (the others held), ``std``: their
    standard errors (white residual, from the Jacobian).
    """

    heat_transfer_coefficient: float
    runs: dict[str, dict[str, float]] = field(default_factory=dict)
    sources: dict[str, str] = field(default_factory=dict)
    model: WallHeatModel | None = None
    fitted: tuple[str, ...] = ("heat_transfer_coefficient",)
    std: dict[str, float] = field(default_factory=dict)
    held_from: str = ""

    def wall_model(self) -> WallHeatModel:
        """The identified :class:`WallHeatModel` (h alone: the wall held, the bed at the rig's temperature)."""
        return self.model if self.model is not None else WallHeatModel(self.heat_transfer_coefficient)

    def to_dict(self) -> dict[str, Any]:
        return {"heat_transfer_coefficient": self.heat_transfer_coefficient, "runs": self.runs,
                "model": self.wall_model()._asdict(), "fitted": list(self.fitted), "std": self.std}


def fit_wall_heat(runs: Sequence[SingleVolumeRun], rig: ChemofluidicRig, bounds=H_BOUNDS) -> WallHeatFit:
    """h minimising sum_runs NRMSE^2 of our model (module docstring), with both models' NRMSE per run."""
    from scipy.optimize import minimize_scalar

    if not runs:
        raise BadInputError("wall-heat identification needs at least one run")

    def cost(log_h: float) -> float:
        total = 0.0
        for r in runs:
            nrmse = prediction_metrics(_replay(r, rig, 10.0 ** log_h), r.measured)["nrmse"]
            total += nrmse * nrmse if math.isfinite(nrmse) else 1e6
        return total

    lo, hi = (math.log10(b) for b in bounds)
    # coarse grid first (the cost is not convex over six decades), then a bounded Brent search around its best
    grid = np.linspace(lo, hi, 25)
    costs = [cost(g) for g in grid]
    i = int(np.argmin(costs))
    a, b = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
    best = minimize_scalar(cost, bounds=(a, b), method="bounded", options={"xatol": 1e-5})
    h = float(10.0 ** best.x)
    fit = WallHeatFit(h)
    for r in runs:
        ours = prediction_metrics(_replay(r, rig, h), r.measured)
        p44, _ = replay_single_volume(r.time, r.inlet, r.tank, rig, volume=r.volume, volume_rate=r.volume_rate,
                                      exhaust_valve=r.exhaust, initial_pressure=r.initial_pressure)
        theirs = prediction_metrics(p44, r.measured)
        fit.runs[r.name] = {"nrmse_wall_heat": ours["nrmse"], "nrmse_eq44": theirs["nrmse"]}
        fit.sources[r.name] = r.sha256
    return fit


def write_wall_heat(fit: WallHeatFit, path: str | Path, rig_name: str) -> Path:
    """Write the fit as TOML (atomic): ``[wall_heat] heat_transfer_coefficient = {value, unit, source}``."""
    path = Path(path)
    runs = ", ".join(f"{k} (sha256 {v[:12]})" for k, v in fit.sources.items())
    lines = ["# Wall heat-transfer coefficient of the area-scaled model (pipeline.replay.wall_heat),",
             "# written by `python -m pipeline identify --wall-heat`.",
             f'rig = "{rig_name}"', "", "[wall_heat]",
             f'heat_transfer_coefficient = {{ value = {fit.heat_transfer_coefficient!r}, unit = "W/(m^2*K)", '
             f'source = "{_source("heat_transfer_coefficient", fit, runs)}" }}']
    model = fit.wall_model()
    if model.has_bed_state or model.wall_conductance > 0.0:
        for key, unit in BED_KEYS:
            lines.append(f'{key} = {{ value = {float(getattr(model, key))!r}, unit = "{unit}", '
                         f'source = "{_source(key, fit, runs)}" }}')
    lines += ["", "[wall_heat.nrmse]"]
    for name, row in fit.runs.items():
        extra = f', wall_heat_h_only = {row["nrmse_h_only"]!r}' if "nrmse_h_only" in row else ""
        lines.append(f'"{name}" = {{ wall_heat = {row["nrmse_wall_heat"]!r}, eq44 = {row["nrmse_eq44"]!r}{extra} }}')
    with atomic_output(path) as stream:
        stream.write(("\n".join(lines) + "\n").encode("utf-8"))
    return path


def _source(key: str, fit: WallHeatFit, runs: str) -> str:
    if key not in fit.fitted:
        if key == "wall_conductance":
            return "held at 0 (one wall geometry: not separable from h)"
        return f"held: from {fit.held_from}" if fit.held_from else "held (not fitted)"
    std = fit.std.get(key)
    return f"identified: least squares on {runs}" + (f"; std {std:.3g}" if std is not None else "")


#: Keys of the bed state and lumped wall conductance in a wall-heat file, with their units.
BED_KEYS = (("wall_conductance", "W/K"), ("bed_heat_capacity", "J/K"), ("bed_conductance", "W/K"),
            ("bed_initial_temperature", "K"))


def read_wall_heat(path: str | Path) -> WallHeatModel:
    """The :class:`WallHeatModel` of a file written by :func:`write_wall_heat` (bed keys optional)."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
        section = data["wall_heat"]
        value = float(section["heat_transfer_coefficient"]["value"])
        extra = {key: float(section[key]["value"]) for key, _ in BED_KEYS if key in section}
        return WallHeatModel(value, **extra)
    except (OSError, tomllib.TOMLDecodeError, KeyError, TypeError, ValueError) as exc:
        raise BadInputError(f"{path}: not a wall-heat file ({exc})") from exc


def identify_wall_heat_to_file(logs: Sequence[str | Path], output: str | Path, rig_name: str | None = None, *,
                               bed_state: bool = False, bed_from: str | Path | None = None) -> int:
    """``identify --wall-heat [--bed-state [--bed-from FILE]]``: read the logs, fit jointly, print both models'
    NRMSE per run, write ``output``.  ``bed_state``: h with the catalyst-bed state
    (:mod:`pipeline.replay.identify_bed`); ``bed_from``: hold the bed's C_b and G_b from that wall-heat file."""
    from pipeline.ingest import read_log
    from pipeline.physics.params import load_rig

    read = [(Path(p), read_log(p)) for p in logs]
    names = {str(log.metadata.get("rig", "")) for _, log in read}
    rig_id = rig_name or (names.pop() if len(names) == 1 else None)
    if not rig_id:
        raise BadInputError(f"logs of several rigs {sorted(names)}: fit one rig at a time or pass --rig")
    rig = load_rig(rig_id)
    if not isinstance(rig, ChemofluidicRig):
        raise BadInputError(f"--wall-heat needs a chemofluidic Ch. II rig, got {rig_id!r}")
    runs = [single_volume_run(log, rig, path.stem) for path, log in read]
    if bed_from is not None and not bed_state:
        raise BadInputError("--bed-from needs --bed-state")
    if bed_state:
        from pipeline.replay.identify_bed import fit_wall_heat_bed, print_fit

        held = read_wall_heat(bed_from) if bed_from is not None else None
        fit = fit_wall_heat_bed(runs, rig, held_bed=held, held_from=Path(bed_from).name if bed_from else "")
        print_fit(fit, rig.name)
    else:
        fit = fit_wall_heat(runs, rig)
        print(f"h = {fit.heat_transfer_coefficient:.4g} W/(m^2 K)  (area-scaled wall heat, rig {rig.name})")
        for name, row in fit.runs.items():
            print(f"  {name:32s} NRMSE ours {row['nrmse_wall_heat']:.3f}   eq. (44) {row['nrmse_eq44']:.3f}")
    path = write_wall_heat(fit, output, rig.name)
    print(f"wrote {path}")
    return 0
