"""ROS bags written by rosbags' own writers (ROS 2 mcap / sqlite3, ROS 1), for the ingest tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np

T0 = 1_700_000_000_000_000_000  # ns
CUSTOM_MSG = {
    "rig_msgs/msg/Chamber": "float64 pressure_a\nfloat64 pressure_b\n",
    "rig_msgs/msg/State": "std_msgs/Header header\nrig_msgs/Chamber chamber\nfloat32 x_mm\nuint8 mode\n",
}


def ros2_store(custom: bool = True):
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    if custom:
        types = {}
        for name, text in CUSTOM_MSG.items():
            types.update(get_types_from_msg(text, name))
        ts.register(types)
    return ts


def ros1_store():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS1_NOETIC)


def signals(n: int):
    k = np.arange(n)
    return {
        "piston": 0.05 + 0.03 * np.sin(2 * np.pi * 0.5 * k / 1000.0),
        "piston_v": 0.03 * 2 * np.pi * 0.5 * np.cos(2 * np.pi * 0.5 * k / 1000.0),
        "valve": 1e-4 * k,
        "pa": 3.0e5 + 100.0 * k,
        "pb": 2.0e5 - 10.0 * k,
        "force": 10.0 + 0.01 * k,
        "area": 1e-6 * np.cos(k / 50.0),
    }


def _stamp(ts, ns: int):
    return ts.types["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)


def messages(ts, n: int, *, stamp_offset_ns: int = 0, joint_order_flip_at: int | None = None,
             frame_ids: list[str] | None = None, ros1: bool = False):
    """(topic, msgtype, log_ns, message) in time order: JointState (2 joints), FluidPressure,
    WrenchStamped, Float64MultiArray, Float64 and (ROS 2) the custom nested State."""
    s = signals(n)
    mk = ts.types
    suffix = "msg/" if not ros1 else "msg/"
    js_t, fp_t = f"sensor_msgs/{suffix}JointState", f"sensor_msgs/{suffix}FluidPressure"
    wr_t, ma_t, f_t = "geometry_msgs/msg/WrenchStamped", "std_msgs/msg/Float64MultiArray", "std_msgs/msg/Float64"
    for k in range(n):
        ns = T0 + k * 1_000_000
        frame = frame_ids[k % len(frame_ids)] if frame_ids else "rig"
        hdr_kw = dict(stamp=_stamp(ts, ns + stamp_offset_ns), frame_id=frame)
        if ros1:
            hdr_kw["seq"] = k
        header = mk["std_msgs/msg/Header"](**hdr_kw)
        names, pos, vel = ["piston", "valve"], [s["piston"][k], s["valve"][k]], [s["piston_v"][k], 0.0]
        if joint_order_flip_at is not None and k >= joint_order_flip_at:
            names, pos, vel = names[::-1], pos[::-1], vel[::-1]
        yield "/joint_states", js_t, ns, mk[js_t](header=header, name=names, position=np.array(pos),
                                                  velocity=np.array(vel), effort=np.array([], float))
        yield "/chamber_a", fp_t, ns, mk[fp_t](header=header, fluid_pressure=s["pa"][k], variance=0.0)
        vec = mk["geometry_msgs/msg/Vector3"]
        wrench = mk["geometry_msgs/msg/Wrench"](force=vec(x=s["force"][k], y=0.0, z=0.0), torque=vec(x=0.0, y=0.0, z=0.0))
        yield "/load_cell", wr_t, ns, mk[wr_t](header=header, wrench=wrench)
        layout = mk["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0)
        yield "/valve_cmd", ma_t, ns, mk[ma_t](layout=layout, data=np.array([0.0, s["area"][k]]))
        yield "/pressure_b", f_t, ns, mk[f_t](data=s["pb"][k])
        if not ros1:
            chamber = mk["rig_msgs/msg/Chamber"](pressure_a=s["pa"][k] / 1000.0, pressure_b=s["pb"][k] / 1000.0)
            yield "/rig/state", "rig_msgs/msg/State", ns, mk["rig_msgs/msg/State"](
                header=header, chamber=chamber, x_mm=np.float32(s["piston"][k] * 1000.0), mode=1)


def write_ros2(path: Path, n: int = 500, *, storage: str = "mcap", compression: bool = False, **kw) -> Path:
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2.enums import CompressionFormat, CompressionMode

    ts = ros2_store()
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    writer = Writer(path, version=9, storage_plugin=plugin)
    if compression:
        mode = CompressionMode.STORAGE if storage == "mcap" else CompressionMode.MESSAGE
        writer.set_compression(mode, CompressionFormat.ZSTD)
    conns = {}
    with writer:
        for topic, msgtype, ns, msg in messages(ts, n, **kw):
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=ts)
            writer.write(conns[topic], ns, ts.serialize_cdr(msg, msgtype))
    return path


def write_ros1(path: Path, n: int = 500, *, compression: str | None = None, **kw) -> Path:
    from rosbags.rosbag1 import Writer

    ts = ros1_store()
    writer = Writer(path)
    if compression:
        writer.set_compression(getattr(Writer.CompressionFormat, compression.upper()))
    conns = {}
    with writer:
        for topic, msgtype, ns, msg in messages(ts, n, ros1=True, **kw):
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=ts)
            writer.write(conns[topic], ns, ts.serialize_ros1(msg, msgtype))
    return path


def mcap_of(bag: Path) -> Path:
    return next(bag.glob("*.mcap"))


ROS_CONFIG = """
format_version = 1
required = ["position", "pressure_a", "pressure_b", "force"]
ignore = ["/joint_states", "/valve_cmd", "/load_cell", "/rig/state", "/chamber_a"]

[rig]
name = "festo_slt20"

[channels.position]
topic = "/joint_states"
field = "position.piston"

[channels.velocity]
topic = "/joint_states"
field = "velocity.piston"

[channels.pressure_a]
topic = "/rig/state"
field = "chamber.pressure_a"
unit = "kPa"

[channels.pressure_b]
topic = "/pressure_b"
unit = "Pa"

[channels.pressure_supply]
topic = "/chamber_a"

[channels.force]
topic = "/load_cell"
field = "wrench.force.x"

[channels.valve_area]
topic = "/valve_cmd"
field = "data.1"
unit = "m**2"
"""
