"""The recorder node: raw messages into a rosbag2 directory, the sim's transient-local outputs from the first on."""
import time

import pytest
import rclpy
import yaml
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import JointState

from usv_arm_common import node_utils as nu
from usv_motion_player.bag_io import open_bag
from usv_motion_player.recorder import Recorder

pytestmark = pytest.mark.integration


@pytest.fixture(scope="module", autouse=True)
def ros():
    rclpy.init()
    yield
    rclpy.try_shutdown()


def test_a_late_recorder_gets_a_transient_local_topic_from_its_first_message(tmp_path):
    pub_node = rclpy.create_node("late_recorder_source")
    latched = pub_node.create_publisher(PoseStamped, "/arm/end_effector_pose", nu.reliable_qos(transient_local=True))
    volatile = pub_node.create_publisher(JointState, "/arm/joint_velocity_command", nu.reliable_qos())
    for k in range(5):  # all sent before the recorder exists
        m = PoseStamped()
        m.header.stamp = nu.ns_to_stamp(k * 10_000_000)
        latched.publish(m)
    rec = Recorder(tmp_path / "rec", transient_local_topics={"/arm/end_effector_pose"})
    ex = nu.make_executor()
    ex.add_node(rec)
    ex.add_node(pub_node)
    try:
        t_end = time.monotonic() + 10.0
        while time.monotonic() < t_end and rec.topic_counts.get("/arm/end_effector_pose", 0) < 5:
            ex.spin_once(timeout_sec=0.05)
        # the volatile topic still matches a volatile publisher (and records what comes after the match)
        while time.monotonic() < t_end and rec.matched_publishers("/arm/joint_velocity_command") < 1:
            ex.spin_once(timeout_sec=0.05)
        volatile.publish(JointState())
        while time.monotonic() < t_end and rec.topic_counts.get("/arm/joint_velocity_command", 0) < 1:
            ex.spin_once(timeout_sec=0.05)
    finally:
        ex.remove_node(rec)
        ex.remove_node(pub_node)
        rec.close()
        rec.destroy_node()
        pub_node.destroy_node()
    assert rec.topic_counts.get("/arm/end_effector_pose") == 5
    assert rec.topic_counts.get("/arm/joint_velocity_command") == 1
    meta = yaml.safe_load((tmp_path / "rec" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    qos = {t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"][0]["durability"]
           for t in meta["topics_with_message_count"]}
    assert qos["/arm/end_effector_pose"] == "transient_local" and qos["/arm/joint_velocity_command"] == "volatile"
    stamps = [m.header.stamp.nanosec for _t, m, _log in open_bag(tmp_path / "rec").messages(["/arm/end_effector_pose"])]
    assert stamps == [0, 10_000_000, 20_000_000, 30_000_000, 40_000_000]
