"""Writer/reader round trip, schema texts (vs the installed .msg files and mcap_ros2's decoder), bad files."""
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from helpers import truth, write_imu_bag, write_odom_bag, write_pose_bag  # noqa: E402

from usv_motion_player import _msg_texts
from usv_motion_player.bag_io import BagError, BagReader, BagWriter, decode_with_mcap_ros2, message_definition
from usv_motion_player.base_motion import decode_floats, _decode_slow


def test_round_trip_same_messages(tmp_path):
    from geometry_msgs.msg import PoseStamped
    from sensor_msgs.msg import JointState

    sent = []
    with BagWriter(tmp_path / "rt") as w:
        for i in range(50):
            m = PoseStamped()
            m.header.frame_id = "world"
            m.header.stamp.sec = i
            m.pose.position.x = 0.1 * i
            m.pose.orientation.w = 1.0
            w.write("/a", i * 10**9, m)
            j = JointState(name=["joint_1", "joint_2"], position=[float(i), -float(i)])
            w.write("/b", i * 10**9 + 1, j)
            sent += [("/a", m, i * 10**9), ("/b", j, i * 10**9 + 1)]
    r = BagReader(tmp_path / "rt")
    assert r.topics["/a"].count == 50 and r.topics["/b"].type == "sensor_msgs/msg/JointState"
    got = list(r.messages())
    assert len(got) == len(sent)
    for (t1, m1, ts1), (t2, m2, ts2) in zip(sent, got):
        assert (t1, ts1) == (t2, ts2) and m1 == m2
    # the bare .mcap inside reads the same
    mc = next((tmp_path / "rt").glob("*.mcap"))
    assert [x[2] for x in BagReader(mc).messages()] == [x[2] for x in got]


@pytest.mark.parametrize("short", sorted(_msg_texts.DEFINITIONS))
def test_embedded_definitions_match_installed_msg_files(short):
    pkg, name = short.split("/")
    installed = Path(sys.prefix) / "share" / pkg / "msg" / f"{name}.msg"
    if not installed.is_file():
        pytest.skip("no installed .msg to compare with")
    assert _msg_texts.DEFINITIONS[short] == installed.read_text()


def test_every_schema_decodes_with_mcap_ros2(tmp_path):
    m = truth(2.0)
    write_pose_bag(tmp_path / "p", m)
    write_imu_bag(tmp_path / "i", m)
    write_odom_bag(tmp_path / "o", m)
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    with BagWriter(tmp_path / "misc") as w:
        w.write("/clock", 1, Clock())
        w.write("/js", 1, JointState(name=["a"], position=[1.0]))
        d = DiagnosticArray(status=[DiagnosticStatus(name="x", values=[KeyValue(key="k", value="v")])])
        w.write("/diagnostics", 1, d)
    decoded = {}
    for b in ("p", "i", "o", "misc"):
        decoded.update(decode_with_mcap_ros2(tmp_path / b))
    assert decoded["/usv/pose"][1].pose.orientation.w == pytest.approx(m.quat[1, 3])
    assert decoded["/usv/accel"][2].accel.linear.z == pytest.approx(m.a_body[2, 2])
    assert decoded["/odom"][0].child_frame_id == "usv"
    assert decoded["/sensors/imu"][0].header.frame_id == "usv"
    assert decoded["/other/data"][0].data == [0.0]
    assert decoded["/diagnostics"][0].status[0].values[0].value == "v"
    assert decoded["/js"][0].name == ["a"]
    assert message_definition("geometry_msgs/msg/PoseStamped").count("=" * 80 + "\nMSG: ") == 5


def test_vectorised_decode_equals_rclpy(tmp_path):
    m = truth(1.0)
    write_odom_bag(tmp_path / "o", m)
    write_imu_bag(tmp_path / "i", m, extra_topic=False)
    for path, topic, ty in ((tmp_path / "o", "/odom", "nav_msgs/Odometry"), (tmp_path / "i", "/sensors/imu", "sensor_msgs/Imu")):
        raw = BagReader(path).raw_by_topic([topic])[topic][1]
        s1, v1 = decode_floats(ty, raw)
        s2, v2 = _decode_slow(ty, raw)
        assert np.array_equal(s1, s2) and np.array_equal(v1, v2)


def test_metadata_yaml_is_rosbag2(tmp_path):
    import yaml

    write_pose_bag(tmp_path / "b", truth(1.0))
    info = yaml.safe_load((tmp_path / "b" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["storage_identifier"] == "mcap" and info["message_count"] == 300
    assert info["duration"]["nanoseconds"] == 99 * 10**7
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]}
    assert counts == {"/usv/pose": 100, "/usv/twist": 100, "/usv/accel": 100}
    assert info["topics_with_message_count"][0]["topic_metadata"]["offered_qos_profiles"][0]["reliability"] == "reliable"
    assert info["relative_file_paths"] == ["b_0.mcap"]
    assert "&id" not in (tmp_path / "b" / "metadata.yaml").read_text()


def test_bad_files_raise_one_line_bag_errors(tmp_path):
    with pytest.raises(BagError, match="no such file"):
        BagReader(tmp_path / "missing")
    (tmp_path / "junk.mcap").write_bytes(b"hello world, not an mcap at all")
    with pytest.raises(BagError, match="not an mcap"):
        BagReader(tmp_path / "junk.mcap")
    (tmp_path / "empty_dir").mkdir()
    with pytest.raises(BagError, match="no .mcap"):
        BagReader(tmp_path / "empty_dir")
    write_pose_bag(tmp_path / "b", truth(2.0))
    data = next((tmp_path / "b").glob("*.mcap")).read_bytes()
    (tmp_path / "trunc.mcap").write_bytes(data[: len(data) // 2])
    with pytest.raises(BagError, match="truncated") as e:
        BagReader(tmp_path / "trunc.mcap")
    assert "\n" not in str(e.value) and "trunc.mcap" in str(e.value)
