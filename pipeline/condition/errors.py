"""Errors of the condition stage, all under :class:`ConditionError` (a ``BadInputError``).

A missing channel is :class:`pipeline.errors.MissingChannelError`, the base of
ingest's class for "a required channel missing for the stage asked for".
"""

from __future__ import annotations

from pipeline.errors import BadInputError


class ConditionError(BadInputError):
    """A log or an array cannot be conditioned as asked."""


class SamplingError(ConditionError):
    """The time axis is unusable: not increasing, not uniform where it must be, or too short."""


class MethodError(ConditionError):
    """An unknown resampling, filter or derivative method, or an impossible setting of one."""
