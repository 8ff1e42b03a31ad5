"""Per-tick timing messages of the real-time graph: one layout, one clock (used by the sim, the controllers,
the observer and experiment.metrics.latency_parts).

A timing message is a std_msgs/Float64MultiArray whose data are [stamp, instants...]: the stamp in ns of ROS time
(the command's or estimate's header stamp, which it answers), then wall-clock instants in ns of CLOCK_MONOTONIC
(``time.monotonic``), which every process on one host shares; the layout's labels name them. On a robot whose
computer and arm are two hosts the instants of each side are only comparable with each other.
"""
from __future__ import annotations

import time

from std_msgs.msg import Float64MultiArray, MultiArrayDimension

# what each node's timing message holds after the stamp (the layout's labels)
CONTROLLER_FIELDS = ("input_received", "published")   # the newest input the law used came; its command went out
OBSERVER_FIELDS = ("input_received", "published")     # the newest joint state the estimate holds came; it went out
# a command's stamp on the wall clock (the sim's pacing), its tick published (the robot's outputs of that instant),
# the command taken by the sim, the arm's cycle applying it
SIM_FIELDS = ("stamp_on_wall_clock", "tick_published", "received", "applied")


def now_s() -> float:
    """The instant the timing messages use (CLOCK_MONOTONIC, seconds)."""
    return time.monotonic()


def timing_array(stamp_ns: int, instants_s, labels) -> Float64MultiArray:
    m = Float64MultiArray()
    m.layout.dim = [MultiArrayDimension(label="stamp," + ",".join(labels), size=1 + len(labels),
                                        stride=1 + len(labels))]
    m.data = [float(stamp_ns)] + [round(t * 1e9) * 1.0 for t in instants_s]
    return m
