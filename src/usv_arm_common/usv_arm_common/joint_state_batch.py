"""A control period's joint-state samples as one message: the simulator's lockstep batch (both sides' layout).

In lockstep the sim computes a control period's ten 1 kHz samples in one go. Sent one message each, they cost
more CPU than the physics: every sample is converted, serialised, written to DDS and woken up in each reader
(docs/profiling.md). As one ``trajectory_msgs/JointTrajectory`` per period they cost one delivery; the readers
(the observer, the recorder) take exactly the same samples in the same order, so a lockstep run gives the same
numbers bit for bit. A real Gen3 has no such topic: its joint_state_broadcaster sends one JointState per sample,
and the observer reads those (its joint_states_topic); the batch is the simulator's and only in lockstep.

Layout: ``joint_names`` as the JointState's names; ``header.stamp`` = the first sample's stamp; point i holds the
sample stamped header.stamp + ``time_from_start`` (integer nanoseconds: lockstep matches stamps by equality) with
``positions``, ``velocities`` and ``effort`` as the JointState's position, velocity and effort.
Message types only, no rclpy.
"""
from __future__ import annotations

import array

from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from .node_utils import stamp_to_ns

MESSAGE_TYPE = "trajectory_msgs/msg/JointTrajectory"
TOPIC = "/gen3_sim/joint_states_batch"  # the name run_experiment.py gives it (the nodes' parameters default to '')


class BatchWriter:
    """Collects samples (numpy arrays; copied) and fills one JointTrajectory per period, reusing its objects."""

    def __init__(self, names):
        self.msg = JointTrajectory()
        self.msg.joint_names = list(names)
        self._pool: list = []
        self._n = 0
        self._t0_ns = None

    def add(self, stamp_ns: int, q, v, tau) -> None:
        if self._n == 0:
            self._t0_ns = stamp_ns
        if self._n == len(self._pool):
            self._pool.append(JointTrajectoryPoint())
        pt = self._pool[self._n]
        dt = stamp_ns - self._t0_ns
        d = pt.time_from_start
        d.sec, d.nanosec = divmod(dt, 1_000_000_000)
        # array('d') is taken as is by the setters (a list is checked element by element).
        pt.positions = array.array("d", q.tobytes())
        pt.velocities = array.array("d", v.tobytes())
        pt.effort = array.array("d", tau.tobytes())
        self._n += 1

    def take(self):
        """The filled message (valid until the next add), and start a new batch; None if no sample was added."""
        if self._n == 0:
            return None
        m = self.msg
        st = m.header.stamp
        st.sec, st.nanosec = divmod(self._t0_ns, 1_000_000_000)
        m.points = self._pool[:self._n]
        self._n = 0
        return m


def batch_samples(msg) -> list:
    """[(stamp_ns, positions, velocities, effort)] of a batch, in its order (each field a sequence of floats, in
    ``msg.joint_names`` order)."""
    t0 = stamp_to_ns(msg.header.stamp)
    return [(t0 + stamp_to_ns(pt.time_from_start), pt.positions, pt.velocities, pt.effort) for pt in msg.points]
