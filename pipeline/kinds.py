"""Experiment kinds: what a log is, decided in one place for run, replay, criteria and the report.

A log names its kind in its metadata (``kind``: the emulator and the native
formats write it).  A foreign log often does not; :func:`log_kind` then infers
it from the channels (and the rig, for a servo run), so that it is observed,
replayed, judged and plotted as what it is, never silently skipped.

Kinds: ``pneumatic_servo`` (Ch. III), ``chemofluidic_servo`` (Ch. IV), the
Ch. II single volumes ``fixed_vessel``, ``held_cylinder``, ``variable_stroke``,
and ``water_calibration`` (Ch. II Fig. 2-5).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # pragma: no cover - types only
    from pipeline.log import Log

SERVO_KINDS: tuple[str, ...] = ("pneumatic_servo", "chemofluidic_servo")
SINGLE_VOLUME_KINDS: tuple[str, ...] = ("fixed_vessel", "held_cylinder", "variable_stroke")
WATER_CALIBRATION = "water_calibration"
KNOWN_KINDS: tuple[str, ...] = (*SERVO_KINDS, *SINGLE_VOLUME_KINDS, WATER_CALIBRATION)

#: Position travel [m] below which a cylinder run counts as held (potentiometer noise is not motion).
HELD_TRAVEL = 1e-3


def is_servo(kind: str | None) -> bool:
    """True for a closed-loop servo run (the observers apply)."""
    return bool(kind) and str(kind).endswith("_servo")


def infer_kind(log: Log, rig: Any = None) -> str:
    """The kind a log without ``kind`` metadata is, from its channels ("" when nothing fits).

    A position with a valve input (``valve_area`` or ``spool_position``) is a
    servo run: chemofluidic with a chemofluidic rig (or a ``pressure_reservoir``
    channel when no rig is given), else pneumatic.  An ``inlet_valve`` with a
    measured ``mass_flow_inlet`` is the water calibration; with
    ``pressure_vessel`` a fixed vessel; with ``pressure_a`` and ``position`` a
    cylinder, held when its position travels less than :data:`HELD_TRAVEL`.

    >>> import pandas as pd
    >>> from pipeline.log import Log
    >>> frame = pd.DataFrame({"position": [0.0, 0.01], "valve_area": [0.0, 1e-6]},
    ...                      index=pd.Index([0.0, 0.001], name="time"))
    >>> infer_kind(Log(frame, {}))
    'pneumatic_servo'
    """
    from pipeline.physics.params import ChemofluidicRig

    if log.has("position") and (log.has("valve_area") or log.has("spool_position")):
        chemo = isinstance(rig, ChemofluidicRig) if rig is not None else log.has("pressure_reservoir")
        return "chemofluidic_servo" if chemo else "pneumatic_servo"
    if log.has("inlet_valve"):
        if log.has("mass_flow_inlet"):
            return WATER_CALIBRATION
        if log.has("pressure_vessel"):
            return "fixed_vessel"
        if log.has("pressure_a") and log.has("position"):
            x = np.asarray(log.channel("position"), dtype=float)
            travel = float(np.nanmax(x) - np.nanmin(x)) if np.any(np.isfinite(x)) else 0.0
            return "variable_stroke" if travel > HELD_TRAVEL else "held_cylinder"
    return ""


def log_kind(log: Log, rig: Any = None, warnings: list[str] | None = None) -> str:
    """The log's kind: its ``kind`` metadata, else :func:`infer_kind` (noted in ``warnings``)."""
    kind = str(log.metadata.get("kind") or "")
    if kind:
        return kind
    kind = infer_kind(log, rig)
    if warnings is not None:
        warnings.append(f"log metadata has no 'kind': treated as {kind!r} from its channels" if kind
                        else "log metadata has no 'kind' and its channels fit no known kind")
    return kind
