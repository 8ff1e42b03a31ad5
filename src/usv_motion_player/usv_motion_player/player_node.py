"""player_node: replays a bag's vessel motion as the simulation's ground truth, /usv/truth/{pose,twist,accel}.

With relay_truth (the 'ideal' world, and a player used on its own) the same samples also go out on /usv/pose,
/usv/twist, /usv/accel, the topics the controllers read; in the 'realistic' world an estimator publishes those.

Only ROS here: parameters, publishers, /clock, timers; the parameter table is player_params.py. The bag is read
by base_motion.load_base_motion (any of PoseStamped / Odometry / Imu sources) and scheduled by playback.Schedule;
other topics of the bag are passed through as serialized bytes, re-stamped into sim time.

Modes (docs/interfaces.md §Lockstep 2): `lockstep` publishes nothing until it hears /clock and, on /clock = t,
everything stamped <= t + lookahead_s, once and in order; `realtime` paces sim time on the wall clock (scaled by
`rate`) and, with publish_clock, is the clock master. Fatal bag problems end with one line and exit code 1.
"""
from __future__ import annotations

import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock

from usv_arm_common.node_utils import (OK, WARN, declare, diagnostic_array, ns_to_stamp, reliable_qos, run_node,
                                       stamp_to_ns)

from .bag_io import BagError, BagReader, message_class
from .base_motion import load_base_motion
from .playback import BaseSample, Schedule, gaps, restamp_cdr
from .player_params import NODE_NAME, PARAMS, vec6


class PlayerNode(Node):
    """The player as a node. ``overrides``: {param: value} (tests and scripts; YAML and the CLI work as usual);
    ``context`` for in-process tests. Raises BagError."""

    def __init__(self, context=None, **overrides):
        super().__init__(NODE_NAME, parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()],
                         context=context)
        self.exit_code = 0
        self.p = declare(self, PARAMS)
        p = self.p
        if not p["bag_path"]:
            raise BagError("parameter 'bag_path' is empty; give a rosbag2 directory or .mcap file")
        reader = BagReader(p["bag_path"])
        self.track = load_base_motion(p["bag_path"], base_topic=p["base_topic"] or None,
                                      imu_translation=p["imu_translation"],
                                      odom_remove_drift=p["odom_remove_drift"], reader=reader)
        if self.track.skipped:
            self.get_logger().warning(f"{p['bag_path']}: topic '{self.track.topic}': skipped bad samples "
                                      f"{self.track.skipped}")
        qos = reliable_qos()
        self.pub_pose = self.create_publisher(PoseStamped, p["pose_topic"], qos)
        self.pub_twist = self.create_publisher(TwistStamped, p["twist_topic"], qos)
        self.pub_accel = self.create_publisher(AccelStamped, p["accel_topic"], qos)
        self.relay = None
        if p["relay_truth"]:
            self.relay = (self.create_publisher(PoseStamped, p["measured_pose_topic"], qos),
                          self.create_publisher(TwistStamped, p["measured_twist_topic"], qos),
                          self.create_publisher(AccelStamped, p["measured_accel_topic"], qos))
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", qos)
        self.msgs = (PoseStamped(), TwistStamped(), AccelStamped())
        self.msgs[0].header.frame_id = p["world_frame"]
        self.msgs[1].header.frame_id = self.msgs[2].header.frame_id = p["body_frame"]
        self.pt_pubs, self.pt_restamp, passthrough = {}, {}, []
        self.skipped_topics = []
        if p["passthrough"]:
            passthrough = self._passthrough(reader)
        try:
            self.schedule = Schedule(self.track, p["start_offset_s"], p["rate"] if p["mode"] == "realtime" else 1.0,
                                     p["loop"], p["duration_s"], p["publish_rate"], passthrough)
        except ValueError as e:
            raise BagError(f"{p['bag_path']}: {e}") from None
        self.clock_ns = None
        self.skipped_samples = sum(self.track.skipped.values())
        if p["mode"] == "lockstep" or p["follow_clock"]:
            # Real time across processes: the sim's clock, not a second wall clock started at another moment.
            self.create_subscription(Clock, p["clock_topic"], self._on_clock, qos)
        else:
            self.pub_clock = self.create_publisher(Clock, p["clock_topic"], qos) if p["publish_clock"] else None
            self.wall0 = time.monotonic()
            self.create_timer(p["timer_period_s"], self._on_timer)
        self.create_timer(p["diagnostics_period_s"], self._publish_diagnostics)
        self.gaps = gaps(self.track, p["gap_warn_s"])
        if self.gaps:
            shown = ", ".join(f"{a:.2f}-{b:.2f} s" for a, b in self.gaps[:5]) + (
                f" and {len(self.gaps) - 5} more" if len(self.gaps) > 5 else "")
            self.get_logger().warning(
                f"{p['bag_path']}: topic '{self.track.topic}' has {len(self.gaps)} gap(s) longer than "
                f"{p['gap_warn_s']} s (bag time from its first sample): {shown}; there the sim holds the base "
                "still (flagged stale) and the controllers halt until samples resume")
        self.get_logger().info(
            f"replaying {p['bag_path']} ({self.track.source} from '{self.track.topic}', "
            f"{self.track.t.size} samples, {self.track.duration:.1f} s) in {p['mode']} mode")

    def _passthrough(self, reader):
        base = {self.track.topic, *self.track.companions}
        exclude = set(self.p["passthrough_exclude"]) - {""}
        items = []
        for name, info in reader.topics.items():
            if name in base or name in exclude or info.count == 0:
                continue
            try:
                cls = message_class(info.type)
            except BagError as e:
                self.skipped_topics.append(name)
                self.get_logger().warning(f"{reader.path}: topic '{name}': not passed through ({e})")
                continue
            own = ("pose_topic", "twist_topic", "accel_topic") + (
                ("measured_pose_topic", "measured_twist_topic", "measured_accel_topic") if self.p["relay_truth"]
                else ())
            if name in (self.p[k] for k in own):
                continue  # the player publishes its own base motion there
            self.pt_pubs[name] = self.create_publisher(cls, name, reliable_qos())
            fields = cls.get_fields_and_field_types()
            self.pt_restamp[name] = next(iter(fields.items()), ("", ""))[1] == "std_msgs/Header"
        if self.pt_pubs:
            for topic, _, t, data in reader.raw_messages(list(self.pt_pubs)):
                items.append((topic, t, data))
        return items

    def _on_clock(self, msg):
        try:
            ns = stamp_to_ns(msg.clock)
        except Exception:
            return  # a malformed clock message is ignored, never fatal
        if self.clock_ns is not None and ns <= self.clock_ns:
            return  # duplicate (re-sent tick) or backwards: nothing new to publish
        if self.clock_ns is None and not self._listeners_ready():
            return  # not everyone is listening yet; the sim re-sends this tick
        self.clock_ns = ns
        self._publish_until(ns + int(round(self.p["lookahead_s"] * 1e9)), bracket=True)

    def _listeners_ready(self) -> bool:
        if self.pub_pose.get_subscription_count() < self.p["min_subscribers"]:
            return False
        return self.relay is None or self.relay[0].get_subscription_count() >= self.p["min_measured_subscribers"]

    def _on_timer(self):
        ns = int((time.monotonic() - self.wall0) * 1e9)
        self.clock_ns = ns
        if self.pub_clock is not None:
            self.pub_clock.publish(Clock(clock=ns_to_stamp(ns)))
        self._publish_until(ns)

    def _publish_until(self, limit_ns: int, bracket: bool = False):
        sch = self.schedule
        for item in (sch.emit_through(limit_ns) if bracket else sch.emit_until(limit_ns)):
            if isinstance(item, BaseSample):
                self._publish_base(item)
            else:
                data = item.data
                if self.pt_restamp.get(item.topic) and len(data) >= 12:
                    data = restamp_cdr(data, item.stamp_ns)
                self.pt_pubs[item.topic].publish(data)

    def _publish_base(self, s: BaseSample):
        pose, tw, ac = self.msgs
        st = ns_to_stamp(s.stamp_ns)
        pose.header.stamp = tw.header.stamp = ac.header.stamp = st
        pp, o = pose.pose.position, pose.pose.orientation
        pp.x, pp.y, pp.z = (float(x) for x in s.p)
        o.x, o.y, o.z, o.w = (float(x) for x in s.quat)
        vec6(tw.twist, s.v_body, s.w_body)
        vec6(ac.accel, s.a_body, s.dw_body)
        self.pub_pose.publish(pose)
        self.pub_twist.publish(tw)
        self.pub_accel.publish(ac)
        if self.relay is not None:  # the ideal world: the controllers see the truth itself
            self.relay[0].publish(pose)
            self.relay[1].publish(tw)
            self.relay[2].publish(ac)

    def _publish_diagnostics(self):
        sch = self.schedule
        level = WARN if (self.skipped_samples or self.skipped_topics) else OK
        msg = "done" if sch.done else ("waiting for /clock" if self.clock_ns is None else "playing")
        self.pub_diag.publish(diagnostic_array(
            self.clock_ns or 0, NODE_NAME, self.p["bag_path"], level, msg,
            {"samples_published": sch.published, "samples_skipped": self.skipped_samples,
             "skipped_reasons": self.track.skipped, "topics_skipped": len(self.skipped_topics),
             "loops": sch.loops, "sim_time": (self.clock_ns or 0) * 1e-9, "source": self.track.source,
             "gaps": len(self.gaps)}))


def main(args=None) -> int:
    try:
        return run_node(PlayerNode, NODE_NAME, PARAMS, args)
    except BagError as e:
        print(f"{NODE_NAME}: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())

__all__ = ["PARAMS", "PlayerNode", "main", "NODE_NAME"]
