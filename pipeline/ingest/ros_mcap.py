"""ROS channels of an MCAP file: the message type from the schema record, one decoder per channel.

ROS 2 MCAP (what ``ros2 bag record -s mcap`` and ``rosbags`` write):
``message_encoding = "cdr"``, schema encoding ``ros2msg`` (the ``.msg`` text
with its dependencies after ``=====`` / ``MSG: pkg/Type`` separators) or
``ros2idl``; ROS 1 MCAP: ``ros1`` / ``ros1msg``.  The schema's name is the
type (``sensor_msgs/msg/JointState``).
"""

from __future__ import annotations

from collections.abc import Mapping
from functools import lru_cache
from typing import Any

from pipeline.ingest.mcap_mapping import TopicSpec
from pipeline.ingest.ros_decoder import RosTopicDecoder
from pipeline.ingest.ros_types import normalize_type, typestore_from_definitions

__all__ = ["ros_decoder"]

_SCHEMA_FORMATS = {"ros2msg": "ros2msg", "ros2idl": "ros2idl", "ros1msg": "ros1msg", "": ""}


@lru_cache(maxsize=64)
def _store(msgtype: str, fmt: str, text: str, ros1: bool):
    return typestore_from_definitions(None, [(msgtype, fmt, text)], ros1=ros1)


def ros_decoder(topic: str, encoding: str, schema: Any, channel_metadata: Mapping[str, str],
                spec: TopicSpec | None) -> RosTopicDecoder | str | None:
    """A decoder for a ``cdr`` / ``ros1`` channel, or the reason there is none (a string);
    None when the channel has no schema at all."""
    if schema is None:
        return None
    fmt = schema.encoding.lower()
    if fmt not in _SCHEMA_FORMATS:
        return f"schema encoding {schema.encoding!r} is not a ROS one (ros2msg, ros2idl, ros1msg)"
    try:
        text = bytes(schema.data).decode("utf-8")
    except UnicodeDecodeError:
        return f"schema {schema.name!r} is not UTF-8 text"
    msgtype = normalize_type(schema.name)
    ros1 = encoding == "ros1"
    store, problems = _store(msgtype, fmt, text, ros1)
    if msgtype in problems:
        return f"message type {schema.name!r}: {problems[msgtype]}"
    if msgtype not in store.fielddefs:
        return f"message type {schema.name!r} is not defined by its schema"
    return RosTopicDecoder(topic, msgtype, store, ros1=ros1, spec=spec, channel_metadata=channel_metadata)
