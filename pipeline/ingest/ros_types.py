"""ROS message types: a typestore from the file's own definitions, and what the standard types mean.

Type definitions come from the file (MCAP schemas ``ros2msg`` / ``ros2idl``,
a rosbag2 ``metadata.yaml`` / ``.db3`` ``message_definition``, a ROS 1
connection's ``message_definition``) and are registered in a fresh
``rosbags`` typestore (:func:`typestore_from_definitions`).  A connection
without a definition (rosbag2 files older than Iron) falls back to the
standard types ``rosbags`` ships (ROS 2 Humble / ROS 1 Noetic); a custom type
without a definition is a :class:`MissingDefinitionError`.

How the standard types become source channels (``ros_layout`` reads the
leaves, this module names them):

- one-value types (``std_msgs/Float64``, ``Float32``, ``Int*``, ``UInt*``,
  ``Bool``; ``sensor_msgs/FluidPressure``'s ``fluid_pressure``,
  ``sensor_msgs/Temperature``'s ``temperature``) give one source named by
  the topic (``variance`` is the sensor's uncertainty, not a signal: left out);
- ``sensor_msgs/JointState``: ``position.<joint>``, ``velocity.<joint>``,
  ``effort.<joint>`` by joint name (arrays as long as ``name``);
- everything else (``geometry_msgs/WrenchStamped``, ``Float64MultiArray``,
  custom messages): one source per numeric leaf, ``topic/<field path>``
  (``wrench.force.x``, ``data.0``, ``chamber.pressure_a``); array elements
  by index.  ``header`` is the time, never a source.

Units the type's definition states (``FluidPressure``: Pa; ``Temperature``:
degC; ``Wrench``: N and N m) and REP 103's SI units for a prismatic joint
(``JointState``: m, m/s, N) are the source's file unit; a source named like a
canonical channel (``/pressure_a``, what ``pipeline.logformat.ros2`` writes)
is in that channel's SI unit (REP 103: ROS data are SI).
"""

from __future__ import annotations

from collections.abc import Iterable
from functools import lru_cache

from pipeline.ingest.errors import IngestError

__all__ = [
    "MissingDefinitionError",
    "primary_field",
    "leaf_unit",
    "normalize_type",
    "typestore_from_definitions",
]


class MissingDefinitionError(IngestError):
    """A message type has no definition in the file and is not a standard type."""


#: Types carrying one value, and its field.
PRIMARY_FIELDS = {
    **{f"std_msgs/msg/{t}": "data" for t in (
        "Float64", "Float32", "Int8", "Int16", "Int32", "Int64", "UInt8", "UInt16", "UInt32", "UInt64", "Bool",
        "Byte", "Char")},
    "sensor_msgs/msg/FluidPressure": "fluid_pressure",
    "sensor_msgs/msg/Temperature": "temperature",
}
#: Fields of a type that are not signals.
SKIPPED_FIELDS = {
    "sensor_msgs/msg/FluidPressure": ("variance",),
    "sensor_msgs/msg/Temperature": ("variance",),
}
#: Unit of a leaf (by type and leaf path prefix) as the type's definition states it.
TYPE_UNITS = {
    "sensor_msgs/msg/FluidPressure": {"fluid_pressure": "Pa"},
    "sensor_msgs/msg/Temperature": {"temperature": "degC"},
    "sensor_msgs/msg/JointState": {"position": "m", "velocity": "m/s", "effort": "N"},
    "geometry_msgs/msg/WrenchStamped": {"wrench.force": "N", "wrench.torque": "N*m"},
    "geometry_msgs/msg/Wrench": {"force": "N", "torque": "N*m"},
}
JOINT_STATE = "sensor_msgs/msg/JointState"


def normalize_type(name: str) -> str:
    """``sensor_msgs/JointState`` (ROS 1) -> ``sensor_msgs/msg/JointState``."""
    parts = name.strip().split("/")
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    return name.strip()


def primary_field(msgtype: str) -> str | None:
    return PRIMARY_FIELDS.get(msgtype)


def skipped_fields(msgtype: str) -> tuple[str, ...]:
    return SKIPPED_FIELDS.get(msgtype, ())


def leaf_unit(msgtype: str, path: str) -> str | None:
    """The unit the type's definition gives a leaf path, or None."""
    for prefix, unit in TYPE_UNITS.get(msgtype, {}).items():
        if path == prefix or path.startswith(prefix + "."):
            return unit
    return None


@lru_cache(maxsize=2)
def _standard_store(ros1: bool):
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)


def _parse(msgtype: str, fmt: str, text: str) -> dict:
    from rosbags.typesys import get_types_from_idl, get_types_from_msg

    if fmt in ("ros2idl", "idl"):
        sep = "=" * 80 + "\n"
        types: dict = {}
        if text.startswith(f"{sep}IDL: "):
            for part in text.split(sep)[1:]:
                _hdr, idl = part.split("\n", 1)
                types.update(get_types_from_idl(idl))
        else:
            types.update(get_types_from_idl(text))
        return types
    return get_types_from_msg(text, msgtype)


def typestore_from_definitions(path, definitions: Iterable[tuple[str, str, str]], *, ros1: bool = False):
    """A typestore with every type of ``definitions`` (``(msgtype, format, text)``; format
    ``ros2msg``, ``ros2idl``, ``ros1msg`` or ``""`` for none).

    Returns ``(typestore, problems)``: ``problems`` maps a msgtype to why it is
    unusable (unparsable definition, no definition and not standard); the
    reader turns those into errors or skipped topics.
    """
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.EMPTY)
    problems: dict[str, str] = {}
    wanted: list[str] = []
    for msgtype, fmt, text in definitions:
        msgtype = normalize_type(msgtype)
        wanted.append(msgtype)
        if not text or not text.strip():
            continue
        try:
            types = _parse(msgtype, fmt, text)
            store.register(types)
        except Exception as exc:  # rosbags raises TypesysError, parser errors, KeyError ...
            problems[msgtype] = f"its message definition ({fmt or 'msg'}) cannot be parsed: {type(exc).__name__}: {exc}"
    standard = _standard_store(ros1)
    for msgtype in wanted:
        if msgtype in store.fielddefs or msgtype in problems:
            continue
        if msgtype in standard.fielddefs:
            _register_closure(store, standard, msgtype)
        else:
            problems[msgtype] = "no message definition in the file and not a standard ROS type"
    # nested types a definition refers to but does not define
    for msgtype in list(store.fielddefs):
        missing = _missing_nested(store, msgtype)
        for name in missing:
            if name in standard.fielddefs:
                _register_closure(store, standard, name)
            else:
                problems.setdefault(msgtype, f"its definition uses type {name!r}, which is defined nowhere")
    return store, problems


def _register_closure(store, standard, msgtype: str) -> None:
    todo, seen = [msgtype], set()
    types = {}
    while todo:
        name = todo.pop()
        if name in seen or name in store.fielddefs:
            continue
        seen.add(name)
        types[name] = standard.fielddefs[name]
        for _fname, desc in standard.fielddefs[name][1]:
            todo.extend(_names_of(desc))
    if types:
        store.register(types)


def _names_of(desc) -> list[str]:
    from rosbags.interfaces import Nodetype

    kind, args = desc
    if kind == Nodetype.NAME:
        return [args]
    if kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
        return _names_of(args[0])
    return []


def _missing_nested(store, msgtype: str) -> list[str]:
    out = []
    for _fname, desc in store.fielddefs[msgtype][1]:
        out.extend(n for n in _names_of(desc) if n not in store.fielddefs)
    return out
