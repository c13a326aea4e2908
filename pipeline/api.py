"""The notebook API: ``pipeline.open(path)`` and one object per log.

One import, one call per stage, results as DataFrames (SI units, float seconds as the index)::

    import pipeline
    log = pipeline.open("datasets/pneu_sine_2hz_sensors.mcap")
    log.observe()      # observers' chamber-pressure estimates, one column per observer and chamber
    log.audit()        # their error metrics against the measured / true pressures, one row each
    log.replay()       # the plant model driven by the log's inputs
    log.plot()         # the report's figures (matplotlib)

Every method calls the same stage functions as ``python -m pipeline run`` (ingest, condition,
observe, audit, replay, report figures); nothing here computes a number of its own.
:func:`example_path` names a 1.5 s Ch. III servo log shipped with the package, on which the
examples below run (the test suite runs them as doctests).
"""

from __future__ import annotations

import json
import os
import tempfile
from functools import cached_property
from pathlib import Path
from typing import Any

import pandas as pd

from pipeline.kinds import is_servo, log_kind
from pipeline.log import Log

#: The example log: the first 1.5 s of datasets/pneu_sine_2hz_sensors.mcap (Ch. III, 2 Hz sine, sensors).
EXAMPLE = Path(__file__).resolve().parent / "data" / "example_pneumatic_servo.mcap"


def example_path() -> Path:
    """The small servo log shipped with the package (first 1.5 s of ``pneu_sine_2hz_sensors``).

    Examples
    --------
    >>> import pipeline
    >>> pipeline.example_path().name
    'example_pneumatic_servo.mcap'
    """
    return EXAMPLE


def open(path: str | os.PathLike, config: Any = None, *, rig: Any = None) -> RigLog:  # noqa: A001 - pipeline.open
    """Read a log (any format ``read_log`` reads) and return a :class:`RigLog`.

    Parameters
    ----------
    path : str or path-like
        The log file (MCAP or CSV, native or described by ``config``).
    config : optional
        A rig config (TOML path or mapping) for foreign layouts, as ``read_log(path, config)``.
    rig : optional
        A rig name, rig file (e.g. written by ``identify``) or rig tuple; default the log's ``rig`` metadata.

    Returns
    -------
    RigLog

    Examples
    --------
    >>> import pipeline
    >>> log = pipeline.open(pipeline.example_path())
    >>> log.kind, log.rig.name
    ('pneumatic_servo', 'festo_slt20')
    >>> round(log.duration, 3)
    1.5
    """
    from pipeline.ingest import read_log

    return RigLog(read_log(path, config), Path(path), rig, config)


class RigLog:
    """One log and its stages, each computed once on first use.

    Attributes
    ----------
    log : pipeline.log.Log
        The canonical log as read (``log.data`` a DataFrame on float seconds, ``log.metadata``).
    path : pathlib.Path
        Where it was read from.
    rig : PneumaticRig or ChemofluidicRig
        The rig the observers and the replay use.
    kind : str
        The experiment kind (metadata, else inferred from the channels: :mod:`pipeline.kinds`).
    """

    def __init__(self, log: Log, path: Path, rig: Any = None, config: Any = None) -> None:
        from pipeline.physics.params import ChemofluidicRig, PneumaticRig, load_rig

        self.log = log
        self.path = Path(path)
        self.config = config
        if rig is None:
            name = log.metadata.get("rig")
            if not name:
                from pipeline.errors import BadInputError

                raise BadInputError(f"{path}: the log's metadata names no rig; pass rig= to pipeline.open")
            rig = name
        self.rig = rig if isinstance(rig, (PneumaticRig, ChemofluidicRig)) else load_rig(rig)
        self.warnings: list[str] = []
        self.kind = log_kind(log, self.rig, self.warnings)

    def __repr__(self) -> str:
        return f"<RigLog {self.path.name}: {self.kind or 'unknown kind'}, {self.rig.name}, {self.duration:g} s>"

    @property
    def duration(self) -> float:
        """Seconds from the first to the last sample."""
        t = self.log.time
        return float(t[-1] - t[0]) if t.size else 0.0

    def condition(self) -> Log:
        """The conditioned log (``pipeline.condition.condition``: uniform time axis, ``condition/*`` channels).

        Examples
        --------
        >>> import pipeline
        >>> cond = pipeline.open(pipeline.example_path()).condition()
        >>> [c for c in cond.data.columns if c.startswith("condition/")][:2]
        ['condition/velocity', 'condition/acceleration']
        """
        return self._conditioned

    @cached_property
    def _conditioned(self) -> Log:
        from pipeline.condition import condition

        return condition(self.log)

    def observe(self) -> pd.DataFrame:
        """Chamber-pressure estimates [Pa] of every offline observer (``observe.offline.run_observers``).

        One column ``<observer>/pressure_a`` / ``<observer>/pressure_b`` per observer that ran
        (``energy``, ``force_error``, ``ukf``), on the conditioned log's time [s].  Observers start at
        the rig's atmospheric pressure, as in ``run``.  Empty for a log that is not a servo run.

        Examples
        --------
        >>> import pipeline
        >>> est = pipeline.open(pipeline.example_path()).observe()
        >>> list(est.columns)[:2]
        ['energy/pressure_a', 'energy/pressure_b']
        >>> bool(est.iloc[0].eq(101325.0).all())  # started at atmospheric
        True
        """
        run = self._observers
        if run is None:
            return pd.DataFrame(index=self._conditioned.data.index)
        columns = {f"{name}/pressure_{ch}": p for name, pair in run.estimates.items() for ch, p in zip("ab", pair)}
        return pd.DataFrame(columns, index=self._conditioned.data.index)

    @cached_property
    def _observers(self):
        from pipeline.observe.offline import run_observers

        if not is_servo(self.kind):
            return None
        return run_observers(self._conditioned, self.rig)

    def audit(self) -> pd.DataFrame:
        """Each estimate's error metrics against the measured and the true pressures (``observe.audit``).

        One row per (observer, chamber, reference) with the convergence times [s] and the error
        statistics after convergence [Pa]; the on-board observer (``estimate/*`` channels) too.

        Examples
        --------
        >>> import pipeline
        >>> table = pipeline.open(pipeline.example_path()).audit()
        >>> table.index.names
        FrozenList(['observer', 'chamber', 'reference'])
        >>> bool(table.loc[("energy", "a", "measured"), "rms"] < 16e3)  # Pa after convergence (measured 14.0 kPa)
        True
        """
        from pipeline.observe.audit import audit_chamber

        cond = self._conditioned
        estimates = dict(self._observers.estimates) if self._observers is not None else {}
        if cond.has("estimate/pressure_a") and cond.has("estimate/pressure_b"):
            estimates["onboard"] = (cond.channel("estimate/pressure_a"), cond.channel("estimate/pressure_b"))
        velocity = cond.channel("condition/velocity") if cond.has("condition/velocity") else None
        rows = []
        for name, pair in estimates.items():
            for ch, est in zip("ab", pair):
                for ref, channel in (("measured", f"pressure_{ch}"), ("truth", f"truth/pressure_{ch}")):
                    if not cond.has(channel):
                        continue
                    m = audit_chamber(cond.time, est, cond.channel(channel), velocity)
                    after = m["after_convergence"]
                    rows.append({"observer": name, "chamber": ch, "reference": ref,
                                 "convergence_time_absolute": m["convergence_time_absolute"],
                                 "convergence_time_relative": m["convergence_time_relative"],
                                 "max_abs": after["max_abs"], "rms": after["rms"],
                                 "max_positive": after["max_positive"], "max_negative": after["max_negative"],
                                 "phase_lag": m.get("phase_lag")})
        frame = pd.DataFrame(rows)
        return frame.set_index(["observer", "chamber", "reference"]) if rows else frame

    def replay(self) -> pd.DataFrame:
        """The plant model for the log's kind driven by its inputs (``replay.models.replay_log``) [SI].

        Columns ``replay/*`` on the conditioned log's time; ``.attrs["metrics"]`` holds the comparison
        with the measured (and true) pressures.

        Examples
        --------
        >>> import pipeline
        >>> rep = pipeline.open(pipeline.example_path()).replay()
        >>> list(rep.columns)
        ['replay/pressure_a', 'replay/pressure_b']
        >>> sorted(rep.attrs["metrics"])[:2]
        ['initial_pressure', 'initial_pressure_source']
        """
        from pipeline.replay.models import replay_log

        result = replay_log(self._conditioned, self.rig, kind=self.kind or None)
        frame = pd.DataFrame(dict(result.channels), index=self._conditioned.data.index)
        frame.attrs["metrics"] = result.metrics
        frame.attrs["warnings"] = list(result.warnings)
        return frame

    def plot(self) -> list:
        """The report's figures (``report.figures.report_figures``), from a ``run`` of this log.

        ``run`` writes its outputs to a temporary folder (removed afterwards); the figures are
        matplotlib figures, shown by a notebook when returned or displayed.

        Examples
        --------
        >>> import pipeline
        >>> figures = pipeline.open(pipeline.example_path()).plot()
        >>> [f.key for f in figures][:3]
        ['pressure_energy', 'pressure_force_error', 'pressure_ukf']
        """
        return self._figures

    @cached_property
    def _figures(self) -> list:
        from pipeline.report.figures import load_derived, report_figures
        from pipeline.run import run_log

        with tempfile.TemporaryDirectory(prefix="pipeline-plot-") as tmp:
            out = Path(tmp) / "run"
            run_log(self.path, out, config=self.config, report=False, write_mcap=False)
            summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
            derived = load_derived(out)
        return report_figures(summary, derived)


__all__ = ["EXAMPLE", "RigLog", "example_path", "open"]
