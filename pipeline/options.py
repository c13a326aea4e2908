"""The options of one log's audit, in one place (``run``, ``batch``, and ``identify`` for the observers' inputs).

:class:`RunOptions` replaces the fifteen keyword arguments :func:`pipeline.run.run_log`
used to take; ``run_log(path, out, **kwargs)`` still accepts them by name and builds
one.  :meth:`RunOptions.check` rejects a bad value before any work, for every log kind
(not only the kinds that use the option).  :meth:`RunOptions.summary_record` is the
``options`` block of summary.json (docs/SUMMARY_SCHEMA.md); options that only change
how the work is scheduled (``chunk_seconds``, ``progress``) are not in it, since they
do not change a result.
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass
from typing import Any

from pipeline.errors import BadInputError
from pipeline.observe.offline import (DEFAULT_INITIAL_PRESSURE, DERIVATIVE_SOURCES, OBSERVERS, UKF_MAX_SAMPLES,
                                      VALVE_SOURCES)
from pipeline.observe.chamber_model import CHAMBER_MODELS
from pipeline.replay.tracking import DEFAULT_SETTLE

#: Zero-lag derivative methods of the condition stage.
DERIVATIVE_METHODS = ("auto", "savgol", "kalman")


@dataclass(frozen=True)
class RunOptions:
    """How one log is audited.

    Attributes:
        params: rig parameter file (``load_rig``; an override file with ``base = ...``, e.g. one
            written by the identification stage) used by the observers and the replay instead of
            the rig named in the log.
        config: ingest rig config for foreign log layouts (``read_log(path, config)``).
        criteria: thresholds: None (the dissertation's claims), a TOML file with ``[criteria]``,
            a mapping or a :class:`~pipeline.criteria.CriteriaConfig`.
        derivatives: ``"estimated"`` (condition stage's zero-lag) or ``"logged"`` (analog channels).
        initial_pressure: observers' start [Pa] (scalar, pair, or None = the rig's atmosphere).
        partner: the sensors/observer partner log (default: found by name next to the input).
        valve_source: ``"auto"``, ``"valve_area"``, ``"spool_position"`` or ``"identified"`` (ours: the realised
            opening through the identified valve model, :mod:`pipeline.observe.valve_input`).
        valve_model: with ``valve_source="identified"``: a valve-model file (``identify --valve-model``);
            None = the model packaged for the log's rig.
        observer_chamber: ``"dissertation"`` (the text's chamber laws) or ``"ours"`` (with ``valve_source=
            "identified"``: the energy and force-error observers on our chamber model with wall heat and leaks,
            Ch. III and Ch. IV rigs, :mod:`pipeline.observe.chamber_model`; ``valve_model`` then names a file with a ``[chamber_model]``
            table, None = the rig's packaged valve + chamber model).
        observers: which offline observers to run.
        ukf_max_samples: longest log the UKF runs on (None: always).
        derivative_method: the condition stage's zero-lag method (``auto``, ``savgol``, ``kalman``).
        settle: seconds at the start excluded from the tracking metrics.
        write_mcap: False skips ``derived.mcap``.
        report: False skips ``report.html``.
        chunk_seconds: None processes the log whole; a number processes it in time chunks of
            that length (bounded memory, :mod:`pipeline.chunked`).
        progress: a tqdm bar per stage on stderr (``None``: only when stderr is a terminal).
        differentiator_cutoff: cut-off [Hz] of the emulated analog differentiator (the rig's 50 Hz); skipped
            with a recorded reason when the log's rate cannot carry it (``condition.analog_emulation_skip_reason``).
    """

    params: str | os.PathLike | None = None
    config: Any = None
    criteria: Any = None
    derivatives: str = "estimated"
    initial_pressure: Any = DEFAULT_INITIAL_PRESSURE
    partner: str | os.PathLike | None = None
    valve_source: str = "auto"
    valve_model: str | os.PathLike | None = None
    observer_chamber: str = "dissertation"
    observers: tuple[str, ...] = OBSERVERS
    ukf_max_samples: int | None = UKF_MAX_SAMPLES
    derivative_method: str = "auto"
    settle: float = DEFAULT_SETTLE
    write_mcap: bool = True
    report: bool = True
    chunk_seconds: float | None = None
    progress: bool | None = False
    differentiator_cutoff: float = 50.0

    @classmethod
    def from_kwargs(cls, base: RunOptions | None = None, **kwargs: Any) -> RunOptions:
        """``base`` (or the defaults) with ``kwargs`` replaced; an unknown name is a BadInputError."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(kwargs) - names)
        if unknown:
            raise BadInputError(f"unknown run option(s) {unknown}; known: {sorted(names)}")
        return dataclasses.replace(base or cls(), **kwargs)

    def check(self) -> None:
        """Reject bad options before any work (every log kind, not only those that use them)."""
        if self.derivatives not in DERIVATIVE_SOURCES:
            raise BadInputError(f"derivatives must be one of {DERIVATIVE_SOURCES}, got {self.derivatives!r}")
        if self.valve_source not in VALVE_SOURCES:
            raise BadInputError(f"valve_source must be one of {VALVE_SOURCES}, got {self.valve_source!r}")
        if self.valve_model is not None:
            if self.valve_source != "identified":
                raise BadInputError(f"valve_model is used only with valve_source='identified', got {self.valve_source!r}")
            from pipeline.observe.valve_input import read_valve_model

            read_valve_model(self.valve_model)  # exit 2 naming the file, before any work
        if self.observer_chamber not in CHAMBER_MODELS:
            raise BadInputError(f"observer_chamber must be one of {CHAMBER_MODELS}, got {self.observer_chamber!r}")
        if self.observer_chamber == "ours":
            if self.valve_source != "identified":
                raise BadInputError("observer_chamber='ours' needs valve_source='identified' (its C_d(opening) is "
                                    f"fitted with the chamber model), got {self.valve_source!r}")
            if self.valve_model is not None:
                from pipeline.observe.chamber_model import read_chamber_model

                read_chamber_model(self.valve_model)
        bad = sorted(set(self.observers) - set(OBSERVERS))
        if bad:
            raise BadInputError(f"unknown observers {bad}; choose from {OBSERVERS}")
        u = self.ukf_max_samples
        if u is not None and (not isinstance(u, int) or u < 0):
            raise BadInputError(f"ukf_max_samples must be None or an int >= 0, got {u!r}")
        if self.derivative_method not in DERIVATIVE_METHODS:
            raise BadInputError(f"derivative_method must be auto, savgol or kalman, got {self.derivative_method!r}")
        s = self.settle
        if not (isinstance(s, (int, float)) and math.isfinite(s) and s >= 0.0):
            raise BadInputError(f"settle must be a finite number of seconds >= 0, got {s!r}")
        c = self.chunk_seconds
        if c is not None and not (isinstance(c, (int, float)) and math.isfinite(c) and c > 0.0):
            raise BadInputError(f"chunk_seconds must be None or a finite number of seconds > 0, got {c!r}")
        f = self.differentiator_cutoff
        if not (isinstance(f, (int, float)) and math.isfinite(f) and f > 0.0):
            raise BadInputError(f"differentiator_cutoff must be a finite frequency > 0 Hz, got {f!r}")

    def summary_record(self) -> dict[str, Any]:
        """The ``options`` block of summary.json (``valve_model`` only with ``valve_source="identified"``,
        ``observer_chamber`` only when it is ours: default summaries keep their keys)."""
        extra = ({"valve_model": str(self.valve_model) if self.valve_model is not None else "packaged"}
                 if self.valve_source == "identified" else {})
        if self.observer_chamber != "dissertation":
            extra["observer_chamber"] = self.observer_chamber
        return {**extra, "derivatives": self.derivatives, "initial_pressure": self.initial_pressure,
                "valve_source": self.valve_source, "observers": list(self.observers),
                "ukf_max_samples": self.ukf_max_samples, "derivative_method": self.derivative_method,
                "settle": self.settle, "differentiator_cutoff": self.differentiator_cutoff, "partner": str(self.partner) if self.partner is not None else None,
                "params": str(self.params) if self.params is not None else None}


__all__ = ["RunOptions", "DERIVATIVE_METHODS"]
