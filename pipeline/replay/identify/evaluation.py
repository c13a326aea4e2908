"""Held-out evaluation: the observers' and the catalyst model's error with the nominal and the identified rig."""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.log import Log
from pipeline.physics.params import PneumaticRig, load_rig
from pipeline.observe.offline import DEFAULT_VALVE_SOURCE

from .results import IdentificationError
from .inputs import _as_log, _as_rig, _channel, _motion, _valve_area, sensor_filter
from .catalyst import _activity_windows, _volume_data, simulate_catalyst_volume
from .fit import identify
from .parameter_file import write_params


# --------------------------------------------------------------------------------------------
# Before / after
# --------------------------------------------------------------------------------------------

def _observer_errors(log: Log, rig, velocity: str, initial_pressure, settle: float,
                     observers: Sequence[str] = ("energy",), valve_source: str = DEFAULT_VALVE_SOURCE) -> dict[str, Any]:
    """Observers on ``log`` with ``rig``: error after convergence per chamber against truth and measured.

    ``observers``: "energy" (Ch. III eq. 4 / Ch. IV eq. 22; depends on Cd) and,
    pneumatic only, "force_error" (Ch. III eqs. 10-18; depends on Cd and on M,
    B, F_c through the force balance).  Result keys: "energy" (and
    "force_error") -> {"truth": ..., "measured": ...}; the energy observer's
    numbers are also at the top level (``"truth"``, ``"measured"``).
    """
    from pipeline.observe.audit import observer_error_after_convergence
    from pipeline.observe import (energy_observer_chemofluidic, energy_observer_pneumatic,
                                  force_error_observer_pneumatic)

    t = log.time
    x = _channel(log, "position", "observer evaluation")
    v, a, v_source = _motion(log, velocity)
    area, _src = _valve_area(log, rig, valve_source, "observer evaluation")
    estimates: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    if isinstance(rig, PneumaticRig):
        supply = log.channel("pressure_supply") if log.has("pressure_supply") else rig.supply_pressure
        if "energy" in observers:
            estimates["energy"] = energy_observer_pneumatic(t, x, v, area, supply, rig,
                                                            initial_pressure=initial_pressure)
        if "force_error" in observers:
            estimates["force_error"] = force_error_observer_pneumatic(t, x, v, a, area, supply, rig,
                                                                      initial_pressure=initial_pressure)
    elif "energy" in observers:
        supply = _channel(log, "pressure_reservoir", "observer evaluation")
        estimates["energy"] = energy_observer_chemofluidic(t, x, v, area, supply, rig,
                                                           initial_pressure=initial_pressure)
    out: dict[str, Any] = {"velocity": v_source}
    for name, (pa, pb) in estimates.items():
        block: dict[str, Any] = {}
        for ref, prefix in (("truth", "truth/"), ("measured", "")):
            if not (log.has(f"{prefix}pressure_a") and log.has(f"{prefix}pressure_b")):
                continue
            per: dict[str, Any] = {}
            for ch, est in (("a", pa), ("b", pb)):
                per[ch] = observer_error_after_convergence(t, est, log.channel(f"{prefix}pressure_{ch}"),
                                                           settle=settle)
            per["max_error"] = float(max(per["a"]["max_error"], per["b"]["max_error"]))
            per["rms_error"] = float(math.sqrt(0.5 * (per["a"]["rms_error"] ** 2 + per["b"]["rms_error"] ** 2)))
            per["convergence_time"] = float(max(per["a"]["convergence_time"], per["b"]["convergence_time"]))
            block[ref] = per
        out[name] = block
    if "energy" in out:
        out.update({k: v for k, v in out["energy"].items()})
    return out


def observer_error_before_after(log_with_sensors: Log | str | os.PathLike | None,
                                held_out_log_or_same: Log | str | os.PathLike | Sequence[Log | str | os.PathLike],
                                rig=None, params_file: str | os.PathLike | None = None, *,
                                what: Iterable[str] | str | None = ("discharge_coefficient",),
                                velocity: str = "auto", initial_pressure=None, settle: float = 0.5,
                                observers: Sequence[str] = ("energy",), valve_source: str = DEFAULT_VALVE_SOURCE,
                                **identify_options: Any) -> dict[str, Any]:
    """The energy observer's error after convergence with the nominal rig and with identified parameters.

    Identifies ``what`` on ``log_with_sensors`` and writes ``params_file`` (if
    ``log_with_sensors`` is None, ``params_file`` must exist and is used as is),
    then runs the energy observer on each held-out log (or the same one) from
    ``initial_pressure`` (default atmospheric) with the nominal rig ("before")
    and with ``load_rig(params_file)`` ("after").  Errors are from
    :func:`pipeline.emulate.quicklook.observer_error_after_convergence` (0.1 atm
    band, ``settle`` s) against the truth channels (emulated logs) and against
    the measured pressures (sensors logs), per chamber, in Pa.  ``observers``
    may add "force_error" (pneumatic), which also depends on the friction and
    mass in the file.

    Returns ``{"identified": result dict or None, "params_file", "held_out": [{"log",
    "before", "after", "improvement_truth_max", "improvement_measured_max"}]}``.
    """
    result = None
    if log_with_sensors is not None:
        fit_log, _ = _as_log(log_with_sensors)
        rig_obj, rig_name = _as_rig(rig, fit_log)
        result = identify(fit_log, rig_obj, what=what, velocity=velocity, valve_source=valve_source,
                          **identify_options)
        if params_file is None:
            raise IdentificationError("params_file: where to write the identified rig file")
        base = rig if isinstance(rig, (str, os.PathLike)) else (fit_log.metadata.get("rig") or rig_obj.name)
        write_params(result, base, params_file)
    elif params_file is None or not Path(params_file).is_file():
        raise IdentificationError("without a sensors log, params_file must be an existing rig file")
    after_rig = load_rig(params_file)
    held = held_out_log_or_same
    if isinstance(held, (Log, str, os.PathLike)):
        held = [held]
    rows = []
    for item in held:
        h_log, h_name = _as_log(item)
        before_rig = _as_rig(rig, h_log)[0]
        before = _observer_errors(h_log, before_rig, velocity, initial_pressure, settle, observers, valve_source)
        after = _observer_errors(h_log, after_rig, velocity, initial_pressure, settle, observers, valve_source)
        row: dict[str, Any] = {"log": h_name, "before": before, "after": after}
        for ref in ("truth", "measured"):
            if ref in before:
                row[f"improvement_{ref}_max"] = before[ref]["max_error"] - after[ref]["max_error"]
                row[f"improvement_{ref}_rms"] = before[ref]["rms_error"] - after[ref]["rms_error"]
        rows.append(row)
    return {"identified": result.to_dict() if result else None, "params_file": os.fspath(params_file),
            "values": {k: v for k, v in (result.rig_overrides() if result else {}).items()},
            "held_out": rows}


def catalyst_model_error_before_after(log_for_fit: Log | str | os.PathLike | None,
                                      held_out: Log | str | os.PathLike | Sequence[Log | str | os.PathLike],
                                      rig=None, params_file: str | os.PathLike | None = None, *,
                                      what: Iterable[str] | str | None = ("catalyst_area",),
                                      **identify_options: Any) -> dict[str, Any]:
    """The catalyst-fed volume model's pressure error with the nominal rig and with identified A_cat / k_cat.

    The model (:func:`simulate_catalyst_volume`, started at the first measured
    sample, the transducer filter applied) is run over each held-out log
    end to end; NRMSE = RMS(model - measured) / (max - min of measured), and the
    max error [Pa], over the whole log and over the windows around the inlet
    openings (the rise, where A_cat acts).
    """
    result = None
    if log_for_fit is not None:
        fit_log, _ = _as_log(log_for_fit)
        rig_obj, _ = _as_rig(rig, fit_log)
        result = identify(fit_log, rig_obj, what=what, **identify_options)
        base = rig if isinstance(rig, (str, os.PathLike)) else (fit_log.metadata.get("rig") or rig_obj.name)
        if params_file is None:
            raise IdentificationError("params_file: where to write the identified rig file")
        write_params(result, base, params_file)
    elif params_file is None or not Path(params_file).is_file():
        raise IdentificationError("without a log to fit, params_file must be an existing rig file")
    after_rig = load_rig(params_file)
    if isinstance(held_out, (Log, str, os.PathLike)):
        held_out = [held_out]
    rows = []
    for item in held_out:
        h_log, h_name = _as_log(item)
        before_rig = _as_rig(rig, h_log)[0]
        row: dict[str, Any] = {"log": h_name}
        for label, r in (("before", before_rig), ("after", after_rig)):
            warn: list[str] = []
            d = _volume_data(h_log, r, os.fspath(h_log.metadata.get("rig", "")), None, warn)
            model = sensor_filter(simulate_catalyst_volume(d, r), d.dt, d.cutoff)
            err = model - d.measured
            span = float(np.ptp(d.measured)) or 1.0
            windows = _activity_windows(d, 0.05, 0.3, 0.06)
            w_err = np.concatenate([(sensor_filter(simulate_catalyst_volume(d, r, w), d.dt, d.cutoff)
                                     - d.measured[w]) for w in windows]) if windows else np.zeros(1)
            row[label] = {"nrmse": float(np.sqrt(np.mean(err ** 2)) / span), "max_error": float(np.max(np.abs(err))),
                          "windows_nrmse": float(np.sqrt(np.mean(w_err ** 2)) / span),
                          "windows_max_error": float(np.max(np.abs(w_err))), "model": d.kind}
        rows.append(row)
    return {"identified": result.to_dict() if result else None, "params_file": os.fspath(params_file),
            "values": result.rig_overrides() if result else {}, "held_out": rows}


# --------------------------------------------------------------------------------------------
# The numbers of docs/IDENTIFICATION.md
# --------------------------------------------------------------------------------------------

#: (fit log, items, held-out logs, evaluation) of :func:`shipped_datasets_before_after`.
SHIPPED_PLAN: dict[str, dict[str, Any]] = {
    "pneumatic_observer": {
        "fit": "pneu_sine_2hz_sensors", "what": ("discharge_coefficient", "friction"), "evaluate": "observer",
        "held_out": ["pneu_sine_0p25hz_sensors", "pneu_sine_0p5hz_sensors", "pneu_sine_2hz_sensors",
                     "pneu_sine_2hz_disturbance_sensors", "pneu_sine_2p5hz_sensors", "pneu_sine_3hz_sensors",
                     "pneu_square_0p5hz_sensors", "pneu_square_1hz_sensors", "pneu_sine_0p25hz_observer",
                     "pneu_sine_0p5hz_observer", "pneu_sine_2p5hz_observer", "pneu_square_0p5hz_observer",
                     "pneu_sweep_observer"]},
    "chemofluidic_observer": {
        "fit": "chemo_sine_1hz_sensors", "what": ("discharge_coefficient", "friction"), "evaluate": "observer",
        "held_out": ["chemo_sine_0p5hz_sensors", "chemo_sine_1hz_sensors", "chemo_sine_2hz_sensors",
                     "chemo_square_0p5hz_sensors", "chemo_sine_0p5hz_observer", "chemo_sine_1hz_observer",
                     "chemo_sine_2hz_observer", "chemo_square_0p5hz_observer"]},
    "pneumatic_pairs": {
        "pairs": [("pneu_sine_0p25hz_sensors", ["pneu_sine_0p25hz_observer"]),
                  ("pneu_sine_0p5hz_sensors", ["pneu_sine_0p5hz_observer"]),
                  ("pneu_sine_2p5hz_sensors", ["pneu_sine_2p5hz_observer"]),
                  ("pneu_square_0p5hz_sensors", ["pneu_square_0p5hz_observer"])],
        "what": ("discharge_coefficient",), "evaluate": "observer"},
    "chemofluidic_pairs": {
        "pairs": [("chemo_sine_0p5hz_sensors", ["chemo_sine_0p5hz_observer"]),
                  ("chemo_sine_1hz_sensors", ["chemo_sine_1hz_observer"]),
                  ("chemo_sine_2hz_sensors", ["chemo_sine_2hz_observer"]),
                  ("chemo_square_0p5hz_sensors", ["chemo_square_0p5hz_observer"])],
        "what": ("discharge_coefficient",), "evaluate": "observer"},
    "vessel_catalyst": {
        "fit": "ch2_vessel_open_3s", "what": ("catalyst_area",), "evaluate": "catalyst",
        "held_out": ["ch2_vessel_open_1s", "ch2_vessel_open_2s", "ch2_vessel_open_3s", "ch2_vessel_open_4s",
                     "ch2_vessel_open_5s", "ch2_vessel_cyclic_1s"]},
    "cylinder_catalyst": {
        "fit": "ch2_cyl_4in_pulses", "what": ("catalyst_area", "catalyst_temperature"), "evaluate": "catalyst",
        "held_out": ["ch2_cyl_1in_pulses", "ch2_cyl_1in_exhaust", "ch2_cyl_4in_pulses", "ch2_cyl_4in_exhaust",
                     "ch2_cyl_variable_stroke"]},
    "reservoir_catalyst": {
        "fit": "chemo_sine_1hz_sensors", "what": ("discharge_coefficient", "catalyst_area", "catalyst_temperature"),
        "evaluate": "catalyst",
        "held_out": ["chemo_sine_0p5hz_sensors", "chemo_sine_1hz_sensors", "chemo_sine_2hz_sensors",
                     "chemo_square_0p5hz_sensors"]},
}


def shipped_datasets_before_after(datasets_dir: str | os.PathLike = "datasets",
                                  out_dir: str | os.PathLike = "identified", *,
                                  plan: Mapping[str, Mapping[str, Any]] | None = None,
                                  velocity: str = "auto") -> dict[str, Any]:
    """Run :data:`SHIPPED_PLAN`: identify on shipped logs, write ``out_dir/<case>[_<fit>].toml``, evaluate held-out logs.

    A case has one ``fit`` log and its ``held_out`` logs, or ``pairs`` of
    (sensors log to fit, logs to evaluate): the sensors/observer pairs of the
    same experiment.  Observer cases report the energy observer (and, for the
    pneumatic single-fit case, the force-error observer) from atmospheric
    pressure, before (nominal rig) and after (the file); catalyst cases the
    catalyst-fed volume model's NRMSE and max error.
    Returns {case: {"fits": [{"fit", "values", "params_file", "warnings", "held_out": rows}]}}.
    """
    directory = Path(datasets_dir)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    report: dict[str, Any] = {}
    for case, spec in (plan or SHIPPED_PLAN).items():
        pairs = spec.get("pairs") or [(spec["fit"], spec["held_out"])]
        fits = []
        for fit_name, held_names in pairs:
            fit_path = directory / f"{fit_name}.mcap"
            held = [directory / f"{name}.mcap" for name in held_names]
            params_file = out / (f"{case}.toml" if "pairs" not in spec else f"{case}_{fit_name}.toml")
            if spec["evaluate"] == "observer":
                observers = ("energy", "force_error") if case == "pneumatic_observer" else ("energy",)
                res = observer_error_before_after(fit_path, held, None, params_file, what=spec["what"],
                                                  velocity=velocity, observers=observers)
            else:
                res = catalyst_model_error_before_after(fit_path, held, None, params_file, what=spec["what"])
            identified = res["identified"] or {}
            fits.append({"fit": fit_name, "what": list(spec["what"]), "params_file": str(params_file),
                         "values": {k: {"value": v["value"], "std": v["std"], "nominal": v["nominal"]}
                                    for k, v in identified.get("parameters", {}).items()},
                         "warnings": identified.get("warnings", []), "held_out": res["held_out"]})
        report[case] = {"fits": fits}
    return report
