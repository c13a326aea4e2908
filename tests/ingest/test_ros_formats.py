"""ROS 2 MCAP / .db3 and ROS 1 .bag files written by rosbags' own writers, read through read_log."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pipeline.ingest import DecodeError, IngestError, MissingChannelError, detect_format, read_log, read_raw
from pipeline.ingest.config import parse_config
from tests.ingest import ros_files as R

N = 400


def _config(text: str = R.ROS_CONFIG, tmp: Path | None = None):
    import tomllib

    return parse_config(tomllib.loads(text), None)


def _check_values(log, n=N):
    s = R.signals(n)
    assert np.allclose(log.channel("position"), s["piston"], rtol=0, atol=1e-15)
    assert np.allclose(log.channel("velocity"), s["piston_v"], rtol=0, atol=1e-15)
    assert np.allclose(log.channel("pressure_a"), s["pa"], rtol=1e-12)  # kPa in the custom message -> Pa
    assert np.array_equal(log.channel("pressure_b"), s["pb"])
    assert np.array_equal(log.channel("pressure_supply"), s["pa"])
    assert np.array_equal(log.channel("force"), s["force"])
    assert np.array_equal(log.channel("valve_area"), s["area"])
    assert np.allclose(log.time, np.arange(n) * 1e-3, atol=1e-12)


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
@pytest.mark.parametrize("compression", [False, True])
def test_ros2_bag_folder_maps_standard_and_custom_types(tmp_path, storage, compression):
    bag = R.write_ros2(tmp_path / "bag", N, storage=storage, compression=compression)
    assert detect_format(bag) == "rosbag2"
    log = read_log(bag, _config())
    _check_values(log)
    assert log.metadata["source_format"] in ("ros2-mcap", "ros2-db3")
    assert len(log.metadata["sha256"]) == 64


def test_ros2_mcap_file_alone_and_bare_db3(tmp_path):
    bag = R.write_ros2(tmp_path / "m", N)
    single = tmp_path / "alone.mcap"
    shutil.copy(R.mcap_of(bag), single)
    _check_values(read_log(single, _config()))
    dbag = R.write_ros2(tmp_path / "d", N, storage="sqlite3")
    db3 = tmp_path / "alone.db3"
    shutil.copy(next(dbag.glob("*.db3")), db3)
    assert detect_format(db3) == "rosbag2"
    _check_values(read_log(db3, _config()))


@pytest.mark.parametrize("compression", [None, "bz2", "lz4"])
def test_ros1_bag(tmp_path, compression):
    bag = R.write_ros1(tmp_path / "run.bag", N, compression=compression)
    assert detect_format(bag) == "rosbag1"
    text = R.ROS_CONFIG.replace('topic = "/rig/state"\nfield = "chamber.pressure_a"\nunit = "kPa"',
                                'topic = "/chamber_a"').replace("[channels.pressure_supply]\ntopic = \"/chamber_a\"\n", "")
    text = text.replace(', "/rig/state", "/chamber_a"', "")
    log = read_log(bag, _config(text))
    s = R.signals(N)
    assert np.array_equal(log.channel("pressure_a"), s["pa"])
    assert np.array_equal(log.channel("position"), s["piston"])
    assert np.array_equal(log.channel("force"), s["force"])
    assert log.metadata["source_format"] == "ros1-bag"


def test_header_stamp_or_log_time_from_the_config(tmp_path):
    bag = R.write_ros2(tmp_path / "bag", 50, stamp_offset_ns=500_000)  # header 0.5 ms after log time
    raw = read_raw(bag)  # default: header.stamp where set; Float64 has none -> log time
    js = raw.channels["/joint_states/position.piston"]
    fb = raw.channels["/pressure_b"]
    assert (js.time[0] - fb.time[0]) * 1e9 == pytest.approx(5e5, abs=1e-3)
    cfg = _config(R.ROS_CONFIG + '\n[mcap.topics."/joint_states"]\ntime_field = "log_time"\n')
    raw2 = read_raw(bag, cfg)
    assert np.array_equal(raw2.channels["/joint_states/position.piston"].time, raw2.channels["/pressure_b"].time)


def test_joint_state_by_name_when_the_order_changes(tmp_path):
    bag = R.write_ros2(tmp_path / "bag", 200, joint_order_flip_at=120)
    raw = read_raw(bag)
    s = R.signals(200)
    assert np.array_equal(raw.channels["/joint_states/position.piston"].values, s["piston"])
    assert np.array_equal(raw.channels["/joint_states/position.valve"].values, s["valve"])


def test_variable_layouts_beyond_the_template_limit_fall_back_to_rosbags(tmp_path):
    frames = ["f" * k for k in range(1, 40)]  # 39 layouts of FluidPressure (frame_id lengths)
    bag = R.write_ros2(tmp_path / "bag", 200, frame_ids=frames)
    raw = read_raw(bag)
    s = R.signals(200)
    assert np.array_equal(raw.channels["/chamber_a"].values, s["pa"])
    assert np.array_equal(raw.channels["/joint_states/velocity.piston"].values, s["piston_v"])


def test_ros2idl_schema(tmp_path):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import get_types_from_idl, get_typestore, Stores

    idl = "module rig_msgs { module msg { struct Valve { double area; int32 state; }; }; };\n"
    msgdef = "=" * 80 + "\nIDL: rig_msgs/msg/Valve\n" + idl
    ts = get_typestore(Stores.ROS2_HUMBLE)
    ts.register(get_types_from_idl(idl))
    Valve = ts.types["rig_msgs/msg/Valve"]
    with Writer(tmp_path / "bag", version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection("/valve", "rig_msgs/msg/Valve", msgdef=msgdef, rihs01="RIHS01_" + "0" * 64)
        for k in range(30):
            w.write(c, R.T0 + k * 10**6, ts.serialize_cdr(Valve(area=1e-6 * k, state=k % 2), "rig_msgs/msg/Valve"))
    raw = read_raw(tmp_path / "bag")
    assert np.array_equal(raw.channels["/valve/area"].values, 1e-6 * np.arange(30))
    assert raw.sources["/valve/area"].type == "rig_msgs/msg/Valve"


# ----------------------------------------------------------------- bad input


def test_truncated_ros2_mcap_is_salvaged(tmp_path):
    bag = R.write_ros2(tmp_path / "bag", 3000)
    data = R.mcap_of(bag).read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    raw = read_raw(cut)
    assert raw.completeness == "truncated"
    n = raw.channels["/pressure_b"].values.size
    assert 0 < n < 3000
    assert np.array_equal(raw.channels["/pressure_b"].values, R.signals(3000)["pb"][:n])


def test_unknown_type_without_definition(tmp_path):
    from rosbags.rosbag2 import StoragePlugin, Writer

    ts = R.ros2_store()
    State = ts.types["rig_msgs/msg/State"]
    with Writer(tmp_path / "bag", version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection("/rig/state", "rig_msgs/msg/State", msgdef="", rihs01="RIHS01_" + "0" * 64)
        hdr = ts.types["std_msgs/msg/Header"](stamp=ts.types["builtin_interfaces/msg/Time"](sec=1, nanosec=0), frame_id="")
        ch = ts.types["rig_msgs/msg/Chamber"](pressure_a=1.0, pressure_b=2.0)
        w.write(c, R.T0, ts.serialize_cdr(State(header=hdr, chamber=ch, x_mm=np.float32(1), mode=1), "rig_msgs/msg/State"))
    with pytest.raises(DecodeError, match="rig_msgs/msg/State.*no message definition"):
        read_raw(tmp_path / "bag")


def test_wrong_field_path_names_the_channel(tmp_path):
    bag = R.write_ros2(tmp_path / "bag", 50)
    text = R.ROS_CONFIG.replace('field = "wrench.force.x"', 'field = "wrench.force.w"')
    with pytest.raises(MissingChannelError, match="force"):
        read_log(bag, _config(text))


def test_cut_ros1_bag_and_garbage_db3_are_one_clear_line(tmp_path):
    bag = R.write_ros1(tmp_path / "run.bag", 300)
    cut = tmp_path / "cut.bag"
    cut.write_bytes(bag.read_bytes()[:5000])
    with pytest.raises(IngestError, match="cut.bag"):
        read_log(cut)
    junk = tmp_path / "junk.db3"
    junk.write_bytes(b"SQLite format 3\x00" + bytes(range(256)) * 8)
    proc = subprocess.run([sys.executable, "-m", "pipeline", "inspect", str(junk)], capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "junk.db3" in proc.stderr


def test_inspect_lists_topics_types_and_fields_without_a_config(tmp_path):
    bag = R.write_ros2(tmp_path / "bag", 20)
    proc = subprocess.run([sys.executable, "-m", "pipeline", "inspect", str(bag)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert "sensor_msgs/msg/JointState" in proc.stdout and "position.piston" in proc.stdout
    assert "rig_msgs/msg/State" in proc.stdout and "chamber.pressure_a" in proc.stdout


def test_the_shipped_ros2_example_config_reads_a_rosbags_bag(tmp_path):
    from pipeline.ingest.config import example_config_path

    bag = R.write_ros2(tmp_path / "bag", 100)
    text = example_config_path("ros2_joint_state").read_text().replace('"/diagnostics"]', '"/pressure_b"]')
    log = read_log(bag, _config(text))
    s = R.signals(100)
    assert np.array_equal(log.channel("position"), s["piston"])
    assert np.array_equal(log.channel("pressure_a"), s["pa"])
    assert np.allclose(log.channel("pressure_b"), s["pb"], rtol=1e-12)  # kPa in rig_msgs/Chamber
    assert np.array_equal(log.channel("force"), s["force"])
    assert np.allclose(log.channel("valve_area"), s["area"] * 1e-6, rtol=1e-12)  # the config says mm**2


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_a_time_field_the_type_lacks_names_file_topic_and_fields(tmp_path, storage):
    bag = R.write_ros2(tmp_path / "bag", 20, storage=storage)
    cfg = _config(R.ROS_CONFIG + '\n[mcap.topics."/chamber_a"]\ntime_field = "stamp_us"\n')
    with pytest.raises(DecodeError, match=r"bag.*'/chamber_a'.*'stamp_us' is not a field"):
        read_log(bag, cfg)
