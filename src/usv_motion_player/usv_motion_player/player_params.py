"""player_node's parameters: the table (defaults, documentation, checks), and the pure helpers of its messages.

No rclpy here: the experiment's worlds and docs/generate_parameters.py read the table without ROS.
"""
from __future__ import annotations

from usv_arm_common.node_utils import Param, non_negative, one_of, positive

NODE_NAME = "player_node"


def _count(v):
    """A subscriber count (the type itself is checked against the default first)."""
    return None if isinstance(v, int) and v >= 0 else "an integer >= 0"


PARAMS = {
    "bag_path": Param("", "rosbag2 directory or .mcap file to replay (required)"),
    "base_topic": Param("", "bag topic holding the base motion; '' = found by type (PoseStamped > Odometry > Imu)"),
    "imu_translation": Param("zero", "Imu-only bags: 'zero' translation, or 'highpass' (MRU-style heave estimate)",
                             one_of("zero", "highpass")),
    "odom_remove_drift": Param(True, "Odometry bags: remove the mean drift and heading (world = C_h)"),
    "mode": Param("lockstep", "'lockstep' (follow the sim's /clock) or 'realtime' (wall clock)",
                  one_of("lockstep", "realtime")),
    "publish_clock": Param(True, "realtime mode: publish /clock as the clock master"),
    "follow_clock": Param(False, "realtime mode: pace the replay by /clock from the sim (then the only clock "
                                 "master, as in lockstep) instead of the wall clock; publish_clock is then ignored"),
    "lookahead_s": Param(0.05, "lockstep / follow_clock: publish samples stamped up to clock + lookahead_s, and on to "
                               "the first base sample at or after it whatever the bag's rate or gaps (>= t_c: the "
                               "sim interpolates the next tick between two samples)", non_negative),
    "gap_warn_s": Param(0.2, "base-motion gaps longer than this [s] (the sim's base_stale_s) are reported once at "
                             "start-up with their stamps: the sim holds the base still there and the controllers "
                             "halt", positive),
    "publish_rate": Param(0.0, "resample base motion at this rate [Hz] (interpolated); 0 = the bag's own samples",
                          non_negative),
    "rate": Param(1.0, "playback speed factor (real time only; sim time = bag time / rate)", positive),
    "start_offset_s": Param(0.0, "skip this much of the bag [s]; sim time 0 is the first sample after it",
                            non_negative),
    "loop": Param(False, "replay the bag again when it ends (sim time continuous)"),
    "duration_s": Param(0.0, "stop after this much sim time [s]; 0 = the bag's length (or forever with loop)",
                        non_negative),
    "min_subscribers": Param(0, "lockstep / follow_clock: publish nothing until the pose topic has this many "
                                "subscribers (a sample published before a node subscribed is lost to it; the sim's "
                                "re-sent /clock retries)", _count),
    "min_measured_subscribers": Param(0, "relay_truth: also wait until the measured pose topic has this many "
                                         "subscribers (the controllers')",
                                      _count),
    "passthrough": Param(True, "also replay the bag's other topics (serialized, re-stamped)"),
    "passthrough_exclude": Param([""], "bag topics never passed through (e.g. the bag's /usv/imu when the "
                                       "simulated IMU publishes there: one publisher per topic)"),
    "pose_topic": Param("/usv/truth/pose", "the vessel's motion, the simulation's ground truth: PoseStamped "
                                           "(frame world)"),
    "twist_topic": Param("/usv/truth/twist", "ground truth TwistStamped (body velocity, frame usv)"),
    "accel_topic": Param("/usv/truth/accel", "ground truth AccelStamped (body acceleration, frame usv)"),
    "relay_truth": Param(True, "also publish the same samples on the measured topics below, for controllers "
                               "that read them (the 'ideal' world, and a player used on its own); false where "
                               "an estimator publishes them ('realistic' world)"),
    "measured_pose_topic": Param("/usv/pose", "relay_truth: the controllers' PoseStamped topic"),
    "measured_twist_topic": Param("/usv/twist", "relay_truth: the controllers' TwistStamped topic"),
    "measured_accel_topic": Param("/usv/accel", "relay_truth: the controllers' AccelStamped topic"),
    "clock_topic": Param("/clock", "clock topic (heard in lockstep, published in realtime)"),
    "world_frame": Param("world", "frame_id of the pose"),
    "body_frame": Param("usv", "frame_id of twist and accel"),
    "timer_period_s": Param(0.002, "realtime: publishing timer period [s] (wall)", positive),
    "diagnostics_period_s": Param(1.0, "period of the /diagnostics status [s] (wall)", positive),
}


def vec6(m, lin, ang):
    """Fill a Twist or Accel (anything with linear/angular x, y, z) from two 3-vectors."""
    m.linear.x, m.linear.y, m.linear.z = (float(x) for x in lin)
    m.angular.x, m.angular.y, m.angular.z = (float(x) for x in ang)


__all__ = ["NODE_NAME", "PARAMS", "vec6"]
