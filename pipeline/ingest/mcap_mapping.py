"""Declarative spec of where the values are in an MCAP topic's messages.

Most files need none: :func:`pipeline.ingest.mcap_reader.read_mcap` detects
the layout of each topic from its first messages (see that module).  A
:class:`McapMapping` overrides the detection per topic, e.g. for a logger
that sends all channels in one message with a time array under an unusual
name::

    McapMapping(topics={
        "/daq": TopicSpec(
            fields={"ch.0": "position_raw", "ch.1": "pressure_a_raw"},
            time_field="stamp_us", time_unit="us", time_base="absolute",
            units={"ch.0": "V", "ch.1": "V"},
        ),
    })

or, from a TOML table (what a rig config holds)::

    [mcap.topics."/daq"]
    fields = {"ch.0" = "position_raw", "ch.1" = "pressure_a_raw"}
    time_field = "stamp_us"
    time_unit = "us"

``McapMapping.from_dict(toml_table)`` builds it and rejects unknown keys.

Field paths are dot-separated names of nested JSON objects / protobuf
sub-messages (``"pressures.a"``); an element of an array of objects is
addressed through the array (``"samples.value"`` for
``{"samples": [{"t": 0.0, "value": 1.0}, ...]}``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from typing import Any

from pipeline.ingest.errors import ConfigError

#: Sentinel: detect from the data.
AUTO = "auto"

TIME_UNITS = {"s": 1_000_000_000, "ms": 1_000_000, "us": 1_000, "ns": 1}
TIME_BASES = ("absolute", "message", "start")
STAMPS = ("first", "last")


@dataclass(frozen=True)
class TopicSpec:
    """How to read one topic.

    Attributes:
        fields: field path -> source-channel name; a list of paths names the
            sources ``topic + "/" + path``; ``None`` (default): every numeric
            field (a single one gives the source name ``topic``).
        time_field: payload field holding the sample time(s); ``None`` uses
            the message ``log_time`` (plus the sample index / rate for
            batches); ``"auto"``: a field named ``t``, ``time``, ``times``,
            ``timestamp(s)``, ``stamp(s)``, ``time_s``, ``time_ms``, ``time_us``,
            ``time_ns``, ... if there is one.
        time_unit: ``"s"``, ``"ms"``, ``"us"``, ``"ns"`` or ``"auto"`` (the
            name's suffix, else the one that best matches log_time).
        time_base: ``"absolute"`` (on the log_time clock), ``"message"``
            (offsets from each message's log_time), ``"start"`` (seconds from
            the start: aligned so that the first sample is at the first
            message's log_time) or ``"auto"`` (the one whose sample times
            best bracket each message's log_time).
        rate_hz: batches without a time field: the sample rate [Hz].
        rate_field: batches without a time field: the payload field with the
            rate [Hz] (``"auto"``: ``rate``, ``rate_hz``, ``sample_rate``,
            ``fs``, ...; a ``dt`` / ``period`` field [s] also works);
            neither: inferred from log_time spacing / samples per batch (warned).
        stamp: batches without a time field: whether ``log_time`` is the time
            of the ``"first"`` (default) or the ``"last"`` sample of a batch.
        units: field path (or source name) -> unit string, overriding the file.
    """

    fields: Mapping[str, str] | Sequence[str] | None = None
    time_field: str | None = AUTO
    time_unit: str = AUTO
    time_base: str = AUTO
    rate_hz: float | None = None
    rate_field: str | None = AUTO
    stamp: str = "first"
    units: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.time_unit != AUTO and self.time_unit not in TIME_UNITS:
            raise ConfigError(None, f"time_unit {self.time_unit!r}: choose {', '.join(TIME_UNITS)} or auto")
        if self.time_base != AUTO and self.time_base not in TIME_BASES:
            raise ConfigError(None, f"time_base {self.time_base!r}: choose {', '.join(TIME_BASES)} or auto")
        if self.stamp not in STAMPS:
            raise ConfigError(None, f"stamp {self.stamp!r}: choose first or last")
        if self.rate_hz is not None and not (isinstance(self.rate_hz, (int, float)) and self.rate_hz > 0):
            raise ConfigError(None, f"rate_hz {self.rate_hz!r} must be a positive number")
        if self.fields is not None and (isinstance(self.fields, str) or not isinstance(self.fields, (Mapping, Sequence))):
            raise ConfigError(None, f"fields must be a table path -> name or a list of paths, got {self.fields!r}")

    def source_names(self, topic: str) -> dict[str, str] | None:
        """``{field path: source name}`` or None (detect)."""
        if self.fields is None:
            return None
        if isinstance(self.fields, Mapping):
            return {str(k): str(v) for k, v in self.fields.items()}
        return {str(path): f"{topic}/{path}" for path in self.fields}


@dataclass(frozen=True)
class McapMapping:
    """Per-topic :class:`TopicSpec` overrides.

    Attributes:
        topics: topic -> spec.
        only_listed: read only the topics in ``topics`` (others are ignored
            without a warning); by default every topic is read, detected
            where it has no spec.
    """

    topics: Mapping[str, TopicSpec] = field(default_factory=dict)
    only_listed: bool = False

    def spec(self, topic: str) -> TopicSpec | None:
        return self.topics.get(topic)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> McapMapping:
        """From a plain mapping (a TOML table): ``{"only_listed": bool, "topics": {topic: {...}}}``.

        Raises:
            ConfigError: unknown keys or bad values (names the topic).
        """
        if not isinstance(data, Mapping):
            raise ConfigError(None, f"MCAP mapping must be a table, got {type(data).__name__}")
        unknown = set(data) - {"topics", "only_listed"}
        if unknown:
            raise ConfigError(None, f"MCAP mapping: unknown keys {sorted(unknown)} (allowed: topics, only_listed)")
        allowed = {f.name for f in fields(TopicSpec)}
        topics: dict[str, TopicSpec] = {}
        raw_topics = data.get("topics", {})
        if not isinstance(raw_topics, Mapping):
            raise ConfigError(None, "MCAP mapping: topics must be a table")
        for topic, table in raw_topics.items():
            if not isinstance(table, Mapping):
                raise ConfigError(None, f"MCAP mapping topic {topic!r}: expected a table")
            bad = set(table) - allowed
            if bad:
                raise ConfigError(None, f"MCAP mapping topic {topic!r}: unknown keys {sorted(bad)} (allowed: {sorted(allowed)})")
            try:
                topics[str(topic)] = TopicSpec(**dict(table))
            except ConfigError as exc:
                raise ConfigError(None, f"MCAP mapping topic {topic!r}: {exc}") from exc
        only = data.get("only_listed", False)
        if not isinstance(only, bool):
            raise ConfigError(None, "MCAP mapping: only_listed must be true or false")
        return cls(topics=topics, only_listed=only)


def as_mapping(mapping: McapMapping | Mapping[str, Any] | None) -> McapMapping:
    """Accept a McapMapping, a plain table (``from_dict``) or None."""
    if mapping is None:
        return McapMapping()
    if isinstance(mapping, McapMapping):
        return mapping
    return McapMapping.from_dict(mapping)
