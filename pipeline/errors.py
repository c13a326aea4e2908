"""Error classes shared by every stage, and the CLI's exit codes.

Every error the pipeline raises on purpose derives from :class:`PipelineError`,
so a caller (the CLI, the batch runner) can tell a documented failure from a bug.
"""

from __future__ import annotations

#: Exit codes of ``python -m pipeline``; documented in README.md.
EXIT_OK = 0
EXIT_CRITERION_FAILED = 1
EXIT_BAD_INPUT = 2
EXIT_INTERNAL = 3
#: No criterion could be evaluated on plausible data (``unchecked``): neither a pass nor a failure.
EXIT_UNCHECKED = 4


class PipelineError(Exception):
    """Base of every documented pipeline error."""

    exit_code: int = EXIT_BAD_INPUT


class BadInputError(PipelineError):
    """The input (a log, a parameter file, an option) cannot be used."""


class MissingChannelError(BadInputError):
    """A channel required by the stage asked for is absent (ingest's class of the same name derives from it)."""


class ParameterError(BadInputError):
    """A rig parameter file is missing, malformed or physically impossible."""


class UnknownExperimentError(BadInputError):
    """An experiment name is not in the emulator's catalogue."""


class SimulationError(PipelineError):
    """A simulation diverged or produced non-finite values."""

    exit_code = EXIT_INTERNAL


class UnitError(BadInputError):
    """A unit string is unknown, malformed or of the wrong dimension."""

    def __init__(self, unit: str, reason: str = "unknown unit") -> None:
        super().__init__(f"unit {unit!r}: {reason}")
        self.unit = unit
        self.reason = reason
