"""A recorder node: every topic of the graph into one rosbag2 (mcap) directory, as `ros2 bag record -a` would.

Subscriptions are raw (CDR bytes are written as they arrive, never deserialized), so recording costs one
callback per message. The topics of docs/interfaces.md are subscribed at once; any other topic is picked up
when discovery sees it. Log times are sim time (the newest /clock), so the recording replays on sim time.
"""
from __future__ import annotations

import time
from pathlib import Path

from rclpy.node import Node

from usv_arm_common import joint_state_batch as batch
from usv_arm_common.node_utils import reliable_qos, stamp_to_ns

from .bag_io import BagWriter, message_class

KNOWN_TOPICS = {
    "/clock": "rosgraph_msgs/msg/Clock",
    "/usv/pose": "geometry_msgs/msg/PoseStamped",
    "/usv/twist": "geometry_msgs/msg/TwistStamped",
    "/usv/accel": "geometry_msgs/msg/AccelStamped",
    "/usv/truth/pose": "geometry_msgs/msg/PoseStamped",
    "/usv/truth/twist": "geometry_msgs/msg/TwistStamped",
    "/usv/truth/accel": "geometry_msgs/msg/AccelStamped",
    "/usv/imu": "sensor_msgs/msg/Imu",
    "/usv/gnss": "sensor_msgs/msg/NavSatFix",
    "/joint_states": "sensor_msgs/msg/JointState",
    "/joint_states/control_rate": "sensor_msgs/msg/JointState",
    batch.TOPIC: batch.MESSAGE_TYPE,
    "/arm/joint_velocity_command": "sensor_msgs/msg/JointState",
    "/uncertainty_observer/time_constants": "sensor_msgs/msg/JointState",
    "/gen3_sim/true_time_constants": "sensor_msgs/msg/JointState",
    "/arm/end_effector_pose": "geometry_msgs/msg/PoseStamped",
    "/arm/reference_pose": "geometry_msgs/msg/PoseStamped",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
}


class Recorder(Node):
    def __init__(self, out_path: str | Path, context=None, discover_period_s: float = 0.25,
                 transient_local_topics=(), exclude_topics=()):
        """transient_local_topics: topics whose publishers offer transient local durability (the sim's evaluation
        outputs): subscribed that way, the recording gets their messages from the first on even if the match came
        late. exclude_topics: not recorded (real time leaves out the 1 kHz joint states, whose delivery to one more
        reader costs CPU the control loop needs on a small machine).
        (A transient-local subscription does not match a volatile publisher: only name topics that offer it.)"""
        super().__init__("recorder", context=context)
        self._transient_local = set(transient_local_topics)
        self._exclude = self.excluded = frozenset(exclude_topics)
        self._writer = BagWriter(out_path)
        self.mcap_path = self._writer.mcap_path
        self.sim_time_ns = 0
        self.messages = 0
        self.newest_tick_wall = None  # wall time the newest /clock arrived (the run's end, for the real-time factor)
        self.topic_counts: dict[str, int] = {}  # messages written per topic (the experiment checks completeness)
        self.topic_first_ns: dict[str, int] = {}  # sim time (newest /clock) when each topic's first message came
        # Wall time and sim time of the first /clock past 0: the run proper starts there (after start-up).
        self.first_tick_wall: float | None = None
        self.first_tick_sim_ns = 0
        self._subs = {}
        from rosgraph_msgs.msg import Clock

        self._clock_type = Clock
        for topic, type_name in KNOWN_TOPICS.items():
            self._subscribe(topic, type_name)
        self.create_timer(discover_period_s, self._discover)

    @property
    def sim_time(self) -> float:
        return self.sim_time_ns / 1e9

    def _subscribe(self, topic: str, type_name: str) -> None:
        if topic in self._subs or topic in self._exclude:
            return
        try:
            cls = message_class(type_name)
        except Exception:  # a type this machine has no Python class for: not recordable, say so once
            self.get_logger().warning(f"not recording {topic}: unknown type {type_name}")
            self._subs[topic] = None
            return
        latched = topic in self._transient_local
        self._writer.add_topic(topic, type_name, "transient_local" if latched else "volatile")

        def on_msg(data: bytes, topic=topic):
            if topic == "/clock":
                from rclpy.serialization import deserialize_message

                ns = stamp_to_ns(deserialize_message(data, self._clock_type).clock)
                if ns > self.sim_time_ns:
                    self.sim_time_ns, self.newest_tick_wall = ns, time.monotonic()
                if self.first_tick_wall is None and self.sim_time_ns > 0:
                    self.first_tick_wall, self.first_tick_sim_ns = time.monotonic(), self.sim_time_ns
            self._writer.write(topic, self.sim_time_ns, data)
            self.messages += 1
            n = self.topic_counts.get(topic, 0)
            if n == 0:
                self.topic_first_ns[topic] = self.sim_time_ns
            self.topic_counts[topic] = n + 1

        qos = reliable_qos(transient_local=latched)
        self._subs[topic] = self.create_subscription(cls, topic, on_msg, qos, raw=True)

    def matched_publishers(self, topic: str) -> int:
        """Publishers matched to this recorder's own subscription (discovery alone is not a match yet)."""
        sub = self._subs.get(topic)
        return sub.get_publisher_count() if sub is not None else 0

    def _discover(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if topic not in self._subs and types and topic not in ("/rosout", "/parameter_events"):
                self._subscribe(topic, types[0])

    def close(self) -> None:
        self._writer.close()
