"""Errors of the ingest stage: one class per kind of bad input, all under :class:`IngestError`.

Every message names the file and, where it applies, the channel and the time
or line, so a lab engineer can find the problem without a debugger.  The CLI
exits 2 on any of them (``PipelineError.exit_code``).
"""

from __future__ import annotations

from pathlib import Path

from pipeline import errors as _base
from pipeline.errors import BadInputError


class IngestError(BadInputError):
    """A log file cannot be turned into a canonical log."""

    def __init__(self, path: str | Path | None, message: str) -> None:
        self.path = None if path is None else Path(path)
        super().__init__(f"{self.path}: {message}" if self.path is not None else message)


class FileEmptyError(IngestError):
    """The file has no bytes (``file seems to be empty``)."""


class NotALogError(IngestError):
    """Neither an MCAP (bad magic) nor a CSV we can read; or an unknown extension."""


class MagicError(NotALogError):
    """MCAP start or end magic is invalid."""


class NoMessagesError(IngestError):
    """The file is a valid container but holds no samples."""


class UnknownTopicError(IngestError):
    """A topic / column that neither our layout nor the rig config maps to a channel."""


class MissingChannelError(IngestError, _base.MissingChannelError):
    """A channel required by the stage asked for is absent."""


class NonFiniteValueError(IngestError):
    """NaN or inf in a channel (names channel and time)."""


class TimestampError(IngestError):
    """Duplicate or decreasing timestamps (names channel and time)."""


class DecodeError(IngestError):
    """A message payload cannot be decoded with its schema (names topic and time)."""


class CsvFormatError(IngestError):
    """A CSV row is ragged or a cell is not a number (names the line)."""


class ConfigError(IngestError):
    """A rig config (TOML) is malformed or refers to an unknown channel or unit."""


class ChannelUnitError(IngestError):
    """A channel's unit cannot be converted to the canonical SI unit."""
