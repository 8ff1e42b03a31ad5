"""player_node spun in-process with a fake clock master: lockstep delivery, loops, Imu/Odometry sources,
pass-through, and every bad input ending with one line and exit code 1."""
import sys
import time
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from helpers import truth, write_imu_bag, write_odom_bag, write_pose_bag  # noqa: E402

from usv_motion_player.bag_io import BagWriter
from usv_motion_player.player_node import main as player_main

pytestmark = pytest.mark.integration
TICK = 10_000_000  # t_c


@pytest.fixture
def ros():
    import rclpy
    from rclpy.context import Context

    ctx = Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)


class Harness:
    """A fake clock master (publishes /clock ticks) and a listener of the player's outputs."""

    def __init__(self, ctx, player_params, extra_topics=()):
        from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rosgraph_msgs.msg import Clock

        from usv_arm_common.node_utils import reliable_qos, stamp_to_ns
        from usv_motion_player.player_node import PlayerNode

        self.stamp_to_ns = stamp_to_ns
        self.player = PlayerNode(context=ctx, **player_params)
        self.node = Node("fake_clock_master", context=ctx)
        qos = reliable_qos()
        self.clock_pub = self.node.create_publisher(Clock, "/clock", qos)
        self.clock_ns = None
        self.got = {"pose": [], "twist": [], "accel": []}
        self.violations = []
        for key, cls, topic in (("pose", PoseStamped, "/usv/pose"), ("twist", TwistStamped, "/usv/twist"),
                                ("accel", AccelStamped, "/usv/accel")):
            self.node.create_subscription(cls, topic, lambda m, k=key: self._on(k, m), qos)
        self.extra = {}
        for topic, cls in extra_topics:
            self.extra[topic] = []
            self.node.create_subscription(cls, topic, lambda m, t=topic: self.extra[t].append(m), qos)
        self.ex = SingleThreadedExecutor(context=ctx)
        self.ex.add_node(self.player)
        self.ex.add_node(self.node)
        self.Clock = Clock
        self.lookahead = int(player_params.get("lookahead_s", 0.05) * 1e9)

    def _on(self, key, m):
        # Up to clock + lookahead, and beyond it only the first sample at or after that limit (the bracket the
        # sim interpolates in, whatever the bag's gaps): anything else came early.
        ns = self.stamp_to_ns(m.header.stamp)
        limit = None if self.clock_ns is None else self.clock_ns + self.lookahead
        if limit is None or (ns > limit and any(t >= limit for t, _ in self.got[key])):
            self.violations.append((key, ns, self.clock_ns))
        self.got[key].append((ns, m))

    def wait_discovery(self):
        end = time.monotonic() + 10
        while time.monotonic() < end and (self.clock_pub.get_subscription_count() < 1
                                          or self.player.relay[0].get_subscription_count() < 1):
            self.ex.spin_once(timeout_sec=0.01)

    def tick(self, ns, expect_count, timeout=5.0):
        from usv_arm_common.node_utils import ns_to_stamp

        self.clock_ns = ns
        self.clock_pub.publish(self.Clock(clock=ns_to_stamp(ns)))
        end = time.monotonic() + timeout
        while len(self.got["accel"]) < expect_count and time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.01)
        for _ in range(3):
            self.ex.spin_once(timeout_sec=0.002)

    def close(self):
        self.ex.shutdown()
        self.player.destroy_node()
        self.node.destroy_node()


def test_lockstep_delivers_each_sample_at_its_sim_time(ros, tmp_path):
    m = truth(3.0)
    write_pose_bag(tmp_path / "b", m)
    h = Harness(ros, {"bag_path": str(tmp_path / "b"), "start_offset_s": 0.5, "lookahead_s": 0.05})
    try:
        h.wait_discovery()
        for _ in range(20):
            h.ex.spin_once(timeout_sec=0.01)
        assert h.got["pose"] == []  # nothing before the first /clock
        for k in range(60):
            t = k * TICK
            h.tick(t, expect_count=k + 6)  # samples 0 .. k+5 (10 ms apart) are <= t + 50 ms
        assert not h.violations
        stamps = [ns for ns, _ in h.got["pose"]]
        assert stamps == [i * TICK for i in range(65)]  # once each, in order, exactly at their sim time
        assert [ns for ns, _ in h.got["accel"]] == stamps
        # content: sample at sim 0 is the bag sample at t = start_offset = 0.5 s (index 50)
        pose = h.got["pose"][3][1].pose
        assert pose.position.z == pytest.approx(m.p[53, 2]) and pose.orientation.w == pytest.approx(m.quat[53, 3])
        assert h.got["twist"][3][1].twist.angular.x == pytest.approx(m.w_body[53, 0])
        assert h.got["pose"][0][1].header.frame_id == "world" and h.got["twist"][0][1].header.frame_id == "usv"
        h.tick(59 * TICK, expect_count=65, timeout=0.2)  # a repeated tick publishes nothing new
        assert len(h.got["pose"]) == 65
    finally:
        h.close()


def test_loop_is_continuous_and_resampled_rate(ros, tmp_path):
    m = truth(0.5)  # 50 samples -> loop period 0.5 s
    write_pose_bag(tmp_path / "b", m)
    h = Harness(ros, {"bag_path": str(tmp_path / "b"), "loop": True, "publish_rate": 50.0, "lookahead_s": 0.0})
    try:
        h.wait_discovery()
        for k in range(0, 61, 2):  # sim 0 .. 1.2 s in 20 ms steps; 50 Hz output
            h.tick(k * TICK, expect_count=k // 2 + 1)
        stamps = np.array([ns for ns, _ in h.got["pose"]])
        assert np.array_equal(stamps, np.arange(31) * 20_000_000)
        z = np.array([p.pose.position.z for _, p in h.got["pose"]])
        assert z[25] == pytest.approx(m.p[0, 2]) and z[26] == pytest.approx(m.p[2, 2])  # second loop, same motion
        assert h.player.schedule.loops == 1
        assert not h.violations
    finally:
        h.close()


def test_imu_only_bag_drives_the_player_and_passes_other_topics(ros, tmp_path):
    from sensor_msgs.msg import Imu, JointState
    from std_msgs.msg import Float64MultiArray

    m = truth(1.0)
    write_imu_bag(tmp_path / "i", m)
    h = Harness(ros, {"bag_path": str(tmp_path / "i")}, extra_topics=(("/other/data", Float64MultiArray),
                                                                      ("/sensors/imu", Imu),
                                                                      ("/other/js", JointState)))
    try:
        h.wait_discovery()
        for k in range(30):
            h.tick(k * TICK, expect_count=k + 6)
        assert len(h.got["pose"]) == 35 and not h.violations
        q = h.got["pose"][10][1].pose.orientation
        assert abs(q.x - m.quat[10, 0]) < 0.01 and h.got["pose"][10][1].pose.position.z == 0.0
        for _ in range(20):
            h.ex.spin_once(timeout_sec=0.01)
        assert [int(x.data[0]) for x in h.extra["/other/data"]] == [0, 10, 20, 30]
        # pass-through messages with a header are re-stamped into sim time; the base topic is not repeated
        got = [(x.header.stamp.sec * 10**9 + x.header.stamp.nanosec) for x in h.extra["/other/js"]]
        assert got == [0, 10 * TICK, 20 * TICK, 30 * TICK]
        assert h.extra["/sensors/imu"] == []
    finally:
        h.close()


def test_odometry_bag_drives_the_player(ros, tmp_path):
    m = truth(2.0)
    write_odom_bag(tmp_path / "o", m)
    h = Harness(ros, {"bag_path": str(tmp_path / "o")})
    try:
        h.wait_discovery()
        for k in range(20):
            h.tick(k * TICK, expect_count=k + 6)
        assert len(h.got["pose"]) == 25 and not h.violations
        zs = [p.pose.position.z for _, p in h.got["pose"]]
        assert np.all(np.isfinite(zs))
    finally:
        h.close()


def _run_main(args, capsys):
    code = player_main(["player_node", "--ros-args", *sum((["-p", a] for a in args), [])])
    err = capsys.readouterr().err.strip().splitlines()
    return code, err


def test_bad_inputs_exit_1_with_one_line(tmp_path, capsys):
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"definitely not an mcap file")
    write_pose_bag(tmp_path / "b", truth(1.0))
    data = next((tmp_path / "b").glob("*.mcap")).read_bytes()
    (tmp_path / "trunc.mcap").write_bytes(data[: len(data) // 3])
    from std_msgs.msg import Float64MultiArray

    with BagWriter(tmp_path / "nobase") as w:
        w.write("/x", 1, Float64MultiArray())
    # a topic whose schema names a type nobody has installed
    with BagWriter(tmp_path / "unknown.mcap") as w:
        w._writer.register_schema(name="acme_msgs/msg/Thing", encoding="ros2msg", data=b"float64 x\n")
        sid = 1
        cid = w._writer.register_channel(topic="/thing", message_encoding="cdr", schema_id=sid)
        w._writer.add_message(cid, log_time=1, data=b"\x00\x01\x00\x00" + bytes(8), publish_time=1)
    cases = [
        ([], "bag_path' is empty"),
        ([f"bag_path:={tmp_path / 'missing'}"], "no such file"),
        ([f"bag_path:={junk}"], "not an mcap"),
        ([f"bag_path:={tmp_path / 'trunc.mcap'}"], "truncated"),
        ([f"bag_path:={tmp_path / 'nobase'}"], "no usable base-motion topic"),
        ([f"bag_path:={tmp_path / 'unknown.mcap'}"], "no usable base-motion topic"),
        ([f"bag_path:={tmp_path / 'b'}", "base_topic:=/nope"], "not in the bag"),
        ([f"bag_path:={tmp_path / 'b'}", "start_offset_s:=99.0"], "outside the bag"),
    ]
    for args, text in cases:
        code, err = _run_main(args, capsys)
        assert code == 1, (args, err)
        assert len(err) == 1 and text in err[0] and "Traceback" not in err[0], (args, err)


def test_nan_and_backwards_samples_are_skipped_with_warning(ros, tmp_path):
    m = truth(1.0)
    write_pose_bag(tmp_path / "b", m, nan_at={3}, backwards_at={7})
    h = Harness(ros, {"bag_path": str(tmp_path / "b")})
    try:
        assert h.player.skipped_samples == 2
        h.wait_discovery()
        for k in range(10):
            h.tick(k * TICK, expect_count=int(np.sum(h.player.schedule.seg_ns <= k * TICK + 50_000_000)))
        stamps = [ns for ns, _ in h.got["pose"]]
        assert len(stamps) == 15 - 2 and TICK * 3 not in stamps  # samples 0..14 minus the NaN and the backwards one
        assert len(stamps) == len(set(stamps)) and all(np.isfinite(p.pose.position.x) for _, p in h.got["pose"])
        assert not h.violations
    finally:
        h.close()


@pytest.mark.serial  # wall-clock timing (pytest.ini)
def test_realtime_mode_is_clock_master(ros, tmp_path):
    from rosgraph_msgs.msg import Clock

    from usv_arm_common.node_utils import reliable_qos, stamp_to_ns

    write_pose_bag(tmp_path / "b", truth(2.0))
    h = Harness(ros, {"bag_path": str(tmp_path / "b"), "mode": "realtime", "rate": 2.0})
    clocks = []
    h.node.create_subscription(Clock, "/clock", lambda m: clocks.append(stamp_to_ns(m.clock)), reliable_qos())
    try:
        h.clock_ns = 10**18  # the harness's own clock is not the master here
        end = time.monotonic() + 0.6
        while time.monotonic() < end:
            h.ex.spin_once(timeout_sec=0.01)
        # Stop the player, then let every message it sent arrive: /clock and the poses travel on different
        # topics, so the newest clock may still be in flight when the newest pose has landed.
        for timer in list(h.player.timers):
            h.player.destroy_timer(timer)
        end = time.monotonic() + 0.3
        while time.monotonic() < end:
            h.ex.spin_once(timeout_sec=0.01)
        assert clocks and clocks == sorted(clocks)
        stamps = [ns for ns, _ in h.got["pose"]]
        assert stamps and max(stamps) <= clocks[-1]
        # rate 2: bag samples 10 ms apart arrive 5 ms apart in sim time
        assert stamps[:3] == [0, 5_000_000, 10_000_000]
    finally:
        h.close()
