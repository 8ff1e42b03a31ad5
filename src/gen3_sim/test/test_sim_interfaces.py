"""sim_node's command interfaces in-process: a minimal controller answers each tick with the JointState command
(the lockstep token) and the interface's message; forward_velocity, twist, joint_trajectory, bad messages."""

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import PoseStamped, TwistStamped
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from usv_arm_common import node_utils as nu
from gen3_sim.command_interfaces import resolved_rate
from usv_arm_common.command_interfaces import base_twist_from_tool
from usv_arm_common.model import Q_HOME, load_gen3_model
from gen3_sim.sim_node import SimNode

pytestmark = pytest.mark.integration
TC = 10_000_000
STILL = [0.0] * 6  # the deck held still: what moves the arm is the command alone
CTL_TOPIC = "/joint_states/control_rate"
TOPICS = {"forward_velocity": (Float64MultiArray, "/forward_velocity_controller/commands"),
          "twist": (TwistStamped, "/twist_controller/commands"),
          "joint_trajectory": (JointTrajectory, "/joint_trajectory_controller/joint_trajectory")}


@pytest.fixture(scope="module", autouse=True)
def ros():
    rclpy.init()
    yield
    rclpy.try_shutdown()


class Controller:
    """Answers each tick's joint state (stamped t_k) with ``answer(k, q)`` -> (joint velocities for the JointState
    command, the interface's message, a list of them, or None), published after the command, as a controller would."""

    def __init__(self, names, interface, answer):
        self.node = rclpy.create_node("iface_ctl")
        qos = nu.reliable_qos()
        self.names, self.answer = names, answer
        self.pub_cmd = self.node.create_publisher(JointState, "/arm/joint_velocity_command", qos)
        msg_type, topic = TOPICS[interface]
        self.pub = self.node.create_publisher(msg_type, topic, qos)
        self.js = {}
        self.node.create_subscription(JointState, CTL_TOPIC, self._on_js, qos)
        self.node.create_subscription(PoseStamped, "/arm/end_effector_pose", lambda m: None, qos)

    def _on_js(self, m):
        s = nu.stamp_to_ns(m.header.stamp)
        if s in self.js:
            return  # a resend
        self.js[s] = np.array(m.position)
        u, msg = self.answer(s // TC, self.js[s])
        c = JointState()
        c.header.stamp = nu.ns_to_stamp(s)
        c.name = list(self.names)
        c.velocity = [float(x) for x in u]
        self.pub_cmd.publish(c)
        for x in msg if isinstance(msg, list) else [] if msg is None else [msg]:
            self.pub.publish(x)


def spin(nodes, until, timeout=30.0):
    return nu.spin_until(nodes, until, timeout)


def run(interface, answer, seconds, setup=None, **overrides):
    """A lockstep run through ``interface``; returns ({stamp: q}, the sim's diagnostics)."""
    sim = SimNode({"base_motion_source": "builtin", "builtin_amplitudes": STILL, "duration_s": seconds,
                   "command_interface": interface,
                   "control_joint_states_topic": CTL_TOPIC, "lockstep_min_subscribers": 1, **overrides})
    if setup is not None:
        setup(sim)
    ctl = Controller(sim.names, interface, answer)
    end = round(seconds * 1e9)
    try:
        assert spin([sim, ctl.node], lambda: sim.done and end in ctl.js)
        return ctl.js, sim.diagnostics_values()
    finally:
        sim.destroy_node()
        ctl.node.destroy_node()


def _forward(v):
    m = Float64MultiArray()
    m.data = [float(x) for x in v]
    return m


def _velocities(js):
    """Joint velocities from the tick positions (central differences) [rad/s], keyed by the middle stamp."""
    s = sorted(js)
    return {s[i]: (js[s[i + 1]] - js[s[i - 1]]) / (2 * TC * 1e-9) for i in range(1, len(s) - 1)}


def test_forward_velocity_moves_only_the_joint_it_names():
    u = np.array([0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 0.0])
    js, diag = run("forward_velocity", lambda k, q: (u, _forward(u)), 0.5)
    assert diag["command_interface"] == "forward_velocity" and diag["forward_commands_received"] >= 50
    assert diag["forward_commands_rejected"] == 0 and diag["lockstep_timeouts"] == 0
    assert diag["interface_wait_timeouts"] == 0 and diag["steps"] == 500
    v = np.array([w for s, w in _velocities(js).items() if s >= 300_000_000])  # after the 50 ms lag settled
    assert v[:, 2] == pytest.approx(0.1, rel=0.02)
    assert np.abs(np.delete(v, 2, axis=1)).max() < 2e-3  # the others held still (coupling: servo rejected)


def test_forward_arrays_are_matched_to_the_tick_s_token_and_duplicates_skipped():
    u = lambda k: np.array([0.0, 0.0, 0.1 + 0.002 * k, 0.0, 0.0, 0.0, 0.0])  # noqa: E731
    taken = []

    def answer(k, q):  # a resend's duplicate of the previous tick's array first, then the tick's own
        return u(k), ([_forward(u(k - 1))] if k else []) + [_forward(u(k))]

    def spy(sim):  # what the sim hands its command path, per tick
        submit = sim.path.submit
        sim.path.submit = lambda t, v: (taken.append((t, v.copy())), submit(t, v))[1]

    js, diag = run("forward_velocity", answer, 0.2, setup=spy)  # ticks 0..19; the duplicates of 1..19 skipped
    assert diag["forward_commands_unmatched"] == 19 and diag["interface_wait_timeouts"] == 0
    assert [t for t, _ in taken] == [k * TC for k in range(20)]
    assert all(np.array_equal(v, u(k)) for k, (_, v) in enumerate(taken))  # each tick its own array


def test_a_wrong_forward_array_is_rejected_and_the_joint_state_alone_moves_nothing():
    u = np.array([0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 0.0])
    js, diag = run("forward_velocity", lambda k, q: (u, _forward(u[:6])), 0.1, lockstep_input_timeout_s=0.3,
                   lockstep_startup_timeout_s=0.3)
    assert diag["forward_commands_rejected"] == diag["forward_commands_received"] >= 1
    assert diag["interface_waits"] >= 1 and diag["interface_wait_timeouts"] == 1  # once, then not waited for
    assert diag["steps"] == 100
    assert np.abs(js[100_000_000] - js[0]).max() < 1e-3  # no motion: the forward array is the motion's source


def test_twist_moves_the_tool_along_its_own_z_axis_in_base_link():
    m = load_gen3_model()
    twist_tool = np.array([0.0, 0.0, 0.01, 0.0, 0.0, 0.0])

    def answer(k, q):
        _, R0, J = m.fk_jacobian(q)
        u = resolved_rate(J, base_twist_from_tool(R0, twist_tool), 0.01)  # the controller's own velocity command
        msgs = []
        for frame in (("base_link", "end_effector_link") if k == 0 else ("end_effector_link",)):
            t = TwistStamped()
            t.header.stamp = nu.ns_to_stamp(k * TC)
            t.header.frame_id = frame
            t.twist.linear.z = 0.01
            msgs.append(t)
        return u, msgs

    js, diag = run("twist", answer, 0.6)  # tick 0 also sends one in a wrong frame first: rejected
    assert diag["twist_commands_rejected"] == 1 and diag["interface_wait_timeouts"] == 0 and diag["steps"] == 600
    p0, R0 = m.fk(js[0])
    a, b = m.fk(js[400_000_000]), m.fk(js[600_000_000])
    v = (b[0] - a[0]) / 0.2  # in base_link, after the 40 Hz hold and the lag settled
    assert np.linalg.norm(v) == pytest.approx(0.01, rel=0.03)
    assert np.degrees(np.arccos(v @ R0[:, 2] / np.linalg.norm(v))) < 3.0


def _smooth(t, w=2 * np.pi * 0.25):
    """A reference that starts at rest, a different amplitude per joint (so that a mix-up of names shows)."""
    A = 0.1 * np.array([1.0, -0.6, 0.8, -1.0, 0.5, 0.9, -0.7])
    return Q_HOME + A * (1 - np.cos(w * t)), A * w * np.sin(w * t)


def test_joint_trajectory_tracked_with_shuffled_joint_names():
    order = [3, 0, 6, 2, 5, 1, 4]
    names = [f"joint_{i + 1}" for i in order]

    def answer(k, q):
        t0 = k * TC * 1e-9
        tr = JointTrajectory()
        tr.header.stamp = nu.ns_to_stamp(k * TC)  # starts at the tick it answers
        tr.joint_names = names
        for j in range(7):  # the reference's next 0.3 s
            qd, dqd = _smooth(t0 + 0.05 * j)
            pt = JointTrajectoryPoint()
            pt.positions, pt.velocities = [float(x) for x in qd[order]], [float(x) for x in dqd[order]]
            pt.time_from_start.nanosec = 50_000_000 * j
            tr.points.append(pt)
        return _smooth(t0)[1], tr

    js, diag = run("joint_trajectory", answer, 0.6, command_delay_s=0.002)
    assert diag["trajectories_received"] >= 60 and diag["trajectories_rejected"] == 0
    assert diag["interface_wait_timeouts"] == 0 and diag["steps"] == 600
    err = max(np.abs(q - _smooth(s * 1e-9)[0]).max() for s, q in js.items())
    assert err < 5e-3  # 5 % of the amplitude, through the 2 ms delay and the 50 ms lag


def test_a_bad_trajectory_is_rejected_and_the_next_ones_are_followed_again():
    names = [f"joint_{i}" for i in range(1, 8)]
    target = Q_HOME + 0.05

    def answer(k, q):  # hold the target (a step: K_p brings the arm there)
        tr = JointTrajectory()
        tr.header.stamp = nu.ns_to_stamp(k * TC)
        n = 6 if k == 3 else 7  # tick 3's is missing a joint
        tr.joint_names = names[:n]
        pt = JointTrajectoryPoint()
        pt.positions, pt.velocities = [float(x) for x in target[:n]], [0.0] * n
        tr.points.append(pt)
        return np.zeros(7), tr

    js, diag = run("joint_trajectory", answer, 0.8, lockstep_input_timeout_s=0.3)
    assert diag["trajectories_rejected"] == 1 and diag["interface_wait_timeouts"] == 1 and diag["steps"] == 800
    assert diag["interface_late_ignored"] <= 1  # the one after the timeout, then each tick waits for its own again
    assert np.abs(js[800_000_000] - target).max() < 3e-3 and not diag["command_timeout_active"]


@pytest.mark.serial  # wall-clock timing (pytest.ini)
def test_realtime_takes_a_forward_array_when_it_arrives():
    sim = SimNode({"mode": "realtime", "base_motion_source": "builtin", "builtin_amplitudes": STILL, "duration_s": 0.4,
                   "command_interface": "forward_velocity", "command_timeout_s": 1.0,
                   "control_joint_states_topic": CTL_TOPIC, "lockstep_min_subscribers": 1})
    u = np.array([0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 0.0])
    sent = []

    def answer(k, q):  # once: the command stays in force (its timeout is 1 s)
        sent.append(k)
        return np.zeros(7), _forward(u) if len(sent) == 1 else None

    ctl = Controller(sim.names, "forward_velocity", answer)
    try:
        assert spin([sim, ctl.node], lambda: sim.done and max(ctl.js, default=0) >= 400_000_000)
        diag = sim.diagnostics_values()
    finally:
        sim.destroy_node()
        ctl.node.destroy_node()
    assert diag["forward_commands_received"] == 1 and diag["command_timeout_active"] is False
    assert abs(sim.arm.v[2] - 0.1) < 0.005 and np.abs(np.delete(sim.arm.v, 2)).max() < 5e-3
