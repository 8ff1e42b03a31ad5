"""sim_node in-process: lockstep protocol, determinism, bad inputs, stale base, command timeout, params."""
import math

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from usv_arm_common import node_utils as nu
from gen3_sim.params import PARAMS
from gen3_sim.sim_node import SimNode, main

pytestmark = pytest.mark.integration
TC = 10_000_000


@pytest.fixture(scope="module", autouse=True)
def ros():
    rclpy.init()
    yield
    rclpy.try_shutdown()


class Dummy:
    """A tiny controller: answers each control-tick joint state with a command stamped with it."""

    def __init__(self, names, velocity=lambda k: [0.1] + [0.0] * 6, answer=True, js_topic="/joint_states"):
        self.node = rclpy.create_node("dummy_ctl")
        self.pub = self.node.create_publisher(JointState, "/arm/joint_velocity_command", nu.reliable_qos())
        self.names, self.velocity, self.answer = names, velocity, answer
        self.js, self.clock, self.ee, self.tm = [], [], [], []
        self._answered = set()
        self.node.create_subscription(JointState, js_topic, self._on_js, nu.reliable_qos())
        self.node.create_subscription(Clock, "/clock", lambda m: self.clock.append(nu.stamp_to_ns(m.clock)), nu.reliable_qos())
        self.node.create_subscription(PoseStamped, "/arm/end_effector_pose", lambda m: self.ee.append(nu.stamp_to_ns(m.header.stamp)), nu.reliable_qos())
        self.node.create_subscription(JointState, "/gen3_sim/true_time_constants", lambda m: self.tm.append(m), nu.reliable_qos())

    def _on_js(self, m):
        s = nu.stamp_to_ns(m.header.stamp)
        self.js.append((s, tuple(m.position), tuple(m.velocity)))
        if self.answer and s % TC == 0 and s not in self._answered:
            self._answered.add(s)
            self.send(s, self.velocity(s // TC))

    def send(self, stamp_ns, velocity, names=None):
        c = JointState()
        c.header.stamp = nu.ns_to_stamp(stamp_ns)
        c.name = list(self.names if names is None else names)
        c.velocity = [float(v) for v in velocity]
        self.pub.publish(c)


def spin(nodes, until, timeout=20.0):
    return nu.spin_until(nodes, until, timeout)


def run_lockstep(overrides, seconds=0.3, velocity=lambda k: [0.1 * math.sin(0.1 * k)] + [0.05] * 6):
    sim = SimNode({"base_motion_source": "builtin", "duration_s": seconds, **overrides})
    dummy = Dummy(sim.names, velocity)
    try:
        end = round(seconds * 1e9)
        # One executor throughout (an EventsExecutor drops queued events of a node removed from it).
        assert spin([sim, dummy.node], lambda: sim.done and dummy.js[-1][0] >= end and dummy.clock[-1] >= end)
        return sim, dummy, np.array([(s,) + p + v for s, p, v in dummy.js]), sim.diagnostics_values()
    finally:
        sim.destroy_node()
        dummy.node.destroy_node()


def test_lockstep_stamps_and_outputs():
    sim, dummy, js, diag = run_lockstep({})
    stamps = sorted(set(int(s) for s in js[:, 0]))
    assert stamps == list(range(stamps[0], 300_000_001, 1_000_000))  # every physics step, no gap
    assert stamps[-1] == 300_000_000
    clocks = sorted(set(dummy.clock))
    assert clocks[-5:] == [260_000_000, 270_000_000, 280_000_000, 290_000_000, 300_000_000]
    assert all(c % TC == 0 for c in dummy.clock) and all(e % TC == 0 for e in dummy.ee)
    assert dummy.tm[-1].header.frame_id == "T_m" and len(dummy.tm[-1].position) == 7
    assert 0.005 < min(dummy.tm[-1].position) and max(dummy.tm[-1].position) < 0.2
    assert diag["steps"] == 300 and diag["lockstep_timeouts"] == 0 and diag["commands_rejected"] == 0
    assert diag["command_timeout_steps"] == 0  # every tick answered in time


def test_control_rate_topic_carries_the_tick_joint_states_only():
    sim = SimNode({"base_motion_source": "builtin", "duration_s": 0.2,
                   "control_joint_states_topic": "/joint_states/control_rate"})
    dummy = Dummy(sim.names)
    ticks = []
    dummy.node.create_subscription(JointState, "/joint_states/control_rate",
                                   lambda m: ticks.append((nu.stamp_to_ns(m.header.stamp), tuple(m.position))),
                                   nu.reliable_qos())
    try:
        assert spin([sim, dummy.node], lambda: sim.done and ticks and ticks[-1][0] >= 200_000_000)
    finally:
        sim.destroy_node()
        dummy.node.destroy_node()
    full = {s: p for s, p, _ in dummy.js}
    stamps = [s for s, _ in ticks]
    assert stamps == sorted(set(stamps)) and all(s % TC == 0 for s in stamps)
    assert stamps[-1] == 200_000_000 and len(stamps) >= 20
    assert all(full[s] == p for s, p in ticks)  # the very message of /joint_states at that stamp
    # the full-rate stream still holds every physics step, in stamp order
    first_seen = list(dict.fromkeys(s for s, _, _ in dummy.js))  # a resend repeats a stamp already seen
    assert first_seen == sorted(first_seen) and len(first_seen) == 201


@pytest.mark.parametrize("full_rate_listened", [True, False])
def test_the_lockstep_batch_holds_each_periods_joint_states(full_rate_listened):
    """joint_state_batch_topic: each period's samples (t_k, t_k+1] in one JointTrajectory (tick 0: the sample at 0),
    the very numbers of /joint_states; /joint_states is published only while someone listens."""
    from trajectory_msgs.msg import JointTrajectory

    from usv_arm_common.joint_state_batch import batch_samples

    sim = SimNode({"base_motion_source": "builtin", "duration_s": 0.2,
                   "control_joint_states_topic": "/joint_states/control_rate",
                   "joint_state_batch_topic": "/test/batch"})
    dummy = Dummy(sim.names, js_topic="/joint_states/control_rate")
    batches, full = [], []
    dummy.node.create_subscription(JointTrajectory, "/test/batch", batches.append, nu.reliable_qos())
    if full_rate_listened:
        dummy.node.create_subscription(JointState, "/joint_states",
                                       lambda m: full.append((nu.stamp_to_ns(m.header.stamp), tuple(m.position),
                                                              tuple(m.velocity), tuple(m.effort))),
                                       nu.reliable_qos())
    try:
        assert spin([sim, dummy.node], lambda: sim.done and batches
                    and batch_samples(batches[-1])[-1][0] >= 200_000_000
                    and (not full_rate_listened or (full and full[-1][0] >= 200_000_000)))
    finally:
        sim.destroy_node()
        dummy.node.destroy_node()
    got = {}
    for b in batches:
        t0 = nu.stamp_to_ns(b.header.stamp)
        samples = batch_samples(b)
        assert list(b.joint_names) == sim.names and (t0 == 0 or t0 % TC == 1_000_000)
        assert [s for s, *_ in samples] == ([0] if t0 == 0 else [t0 + i * 1_000_000 for i in range(10)])
        for s, q, v, tau in samples:
            got[s] = (tuple(q), tuple(v), tuple(tau))
    assert sorted(got) == list(range(0, 200_000_001, 1_000_000))
    ticks = {s: (p, v) for s, p, v in dummy.js}  # the control-rate topic
    assert all(got[s][:2] == pv for s, pv in ticks.items())
    if full_rate_listened:
        assert {s: (p, v, e) for s, p, v, e in full} == {s: got[s] for s in {s for s, *_ in full}}
        seen = sorted({s for s, *_ in full})  # from its match on (checked once a period), every sample
        assert seen == list(range(seen[0], 200_000_001, 1_000_000)) and len(seen) >= 150
    else:
        assert not full


def test_start_gate_holds_tick_0_until_its_message():
    from std_msgs.msg import Empty

    sim = SimNode({"base_motion_source": "builtin", "duration_s": 0.05, "start_gate_topic": "/test/start_gate"})
    dummy = Dummy(sim.names)
    gate = rclpy.create_node("gate")
    pub = gate.create_publisher(Empty, "/test/start_gate", nu.latched_qos())
    try:
        assert not spin([sim, dummy.node, gate], lambda: dummy.js, timeout=1.0)  # matched, but the gate is shut
        assert sim.steps == 0
        pub.publish(Empty())
        assert spin([sim, dummy.node, gate], lambda: sim.done and dummy.ee and dummy.ee[-1] >= 50_000_000)
    finally:
        for n in (sim, dummy.node, gate):
            n.destroy_node()
    assert min(s for s, _, _ in dummy.js) == 0 and sorted(set(dummy.ee))[0] == 0  # from tick 0 on


def _trajectory(js):
    # one row per stamp (resends duplicate a stamp with identical content)
    d = {}
    for row in js:
        d.setdefault(int(row[0]), row)
    return np.array([d[k] for k in sorted(d)])


def test_node_lockstep_is_deterministic():
    ov = {"noise_position_std": 1e-4, "noise_velocity_std": 1e-3, "noise_seed": 7}
    a = _trajectory(run_lockstep(ov)[2])
    b = _trajectory(run_lockstep(ov)[2])
    a, b = a[a[:, 0] > 0], b[b[:, 0] > 0]
    assert a.shape == b.shape and np.array_equal(a, b)


def test_bad_commands_are_rejected_or_clamped_and_node_survives():
    sim = SimNode({"base_motion_source": "builtin", "lockstep_wait_for_command": True})
    d = Dummy(sim.names, answer=False)
    names = sim.names
    try:
        spin([sim, d.node], lambda: len(d.js) > 0)
        d.send(0, [float("nan")] + [0.0] * 6)  # NaN
        d.send(0, [0.0] * 7, names=names[:6] + ["joint_9"])  # unknown name
        d.send(0, [0.0] * 6, names=names[:6])  # missing joint
        d.send(0, [0.0] * 5, names=names)  # wrong length
        d.send(0, [9.0] + [0.0] * 6)  # beyond the velocity limit: clamped, then used for tick 0
        spin([sim, d.node], lambda: sim.steps >= 10)
        d.send(5_000_000, [0.0] * 7)  # accepted (buffered; not a tick the sim will reach)
        d.send(1_000_000, [0.0] * 7)  # stamp going backwards: rejected
        spin([sim, d.node], lambda: sim.c["commands_rejected"] >= 5)
        c = sim.diagnostics_values()
        assert c["commands_rejected"] == 5 and c["commands_clamped"] == 1
        assert sim.steps == 10  # tick 0 ran with the clamped command; tick 1 still waits
        assert abs(sim.arm.v[0]) <= sim.arm.vel_lim[0]
    finally:
        sim.destroy_node()
        d.node.destroy_node()


def _base_msgs(stamp_ns, z=0.0, nan=False):
    st = nu.ns_to_stamp(stamp_ns)
    p, t, a = PoseStamped(), TwistStamped(), AccelStamped()
    for m in (p, t, a):
        m.header.stamp = st
    p.header.frame_id = "world"
    p.pose.position.z = float("nan") if nan else z
    p.pose.orientation.w = 1.0
    return p, t, a


def test_base_topics_bad_samples_stale_hold_and_command_timeout():
    sim = SimNode({"lockstep_wait_for_command": False, "lockstep_input_timeout_s": 0.5, "command_timeout_s": 0.05,
                   "base_stale_s": 0.05})
    player = rclpy.create_node("dummy_player")
    pubs = [player.create_publisher(T, n, nu.reliable_qos()) for T, n in
            ((PoseStamped, "/usv/truth/pose"), (TwistStamped, "/usv/truth/twist"), (AccelStamped, "/usv/truth/accel"))]
    d = Dummy(sim.names, answer=False)
    try:
        spin([sim, player, d.node], lambda: sim.count_subscribers("/joint_states") > 0 and
             pubs[0].get_subscription_count() > 0, timeout=5)
        # One command, then the controller goes silent. Sent before the base samples: the sim free-runs as they
        # arrive, so a command sent after them could reach it after tick 0 (then ignored as late).
        d.send(0, [0.3] + [0.0] * 6)
        spin([sim, player, d.node], lambda: 0 in sim.core.gate.cmd_buf, timeout=5)
        for k in range(0, 21):  # base samples every 10 ms up to 0.2 s, heave 1 cm
            for pub, m in zip(pubs, _base_msgs(k * TC, z=0.01)):
                pub.publish(m)
        for pub, m in zip(pubs, _base_msgs(21 * TC, nan=True)):  # NaN pose: skipped
            pub.publish(m)
        for pub, m in zip(pubs, _base_msgs(5 * TC)):  # backwards: skipped
            pub.publish(m)
        assert spin([sim, player, d.node], lambda: sim.t_ns >= 300_000_000 and sim.c["lockstep_timeouts"] > 0)
        c = sim.diagnostics_values()
        assert c["base_samples"] == 21 and c["base_samples_skipped"] >= 2
        assert c["stale_base"] and c["stale_base_steps"] > 0  # beyond 0.2 s + 0.05 s: held still
        assert c["command_timeout_active"] and abs(sim.arm.v[0]) < 0.05  # brought to rest
        base = sim.base_at(sim.t_ns)
        assert np.allclose(base.p, [0, 0, 0.01]) and not base.v_body.any() and not base.a_body.any()
    finally:
        for n in (sim, player, d.node):
            n.destroy_node()


def test_bad_parameters_file_exits_2(tmp_path, capsys):
    f = tmp_path / "bad.yaml"
    f.write_text("sim_node:\n  ros__parameters:\n    physics_dt: -1.0\n")
    assert main(["sim_node", "--ros-args", "--params-file", str(f)]) == 2
    err = capsys.readouterr().err
    assert "physics_dt" in err and len(err.strip().splitlines()) == 1


def test_config_file_holds_known_parameters_with_valid_values():
    # config/gen3_sim.yaml holds what an installation changes; the defaults live in the table (docs/parameters.md).
    import pathlib

    import yaml

    cfg = pathlib.Path(__file__).resolve().parents[3] / "config" / "gen3_sim.yaml"
    assert set(yaml.safe_load(cfg.read_text())) == {"sim_node"}
    values = nu.check_params_file(str(cfg), "sim_node", PARAMS)
    assert values and set(values) <= set(PARAMS)


@pytest.mark.serial  # wall-clock timing (pytest.ini)
def test_realtime_joint_states_off_the_grid_with_phase_jitter_drops_and_interpolated_states():
    phase, jitter, p_drop = 370_000, 200_000, 0.05
    sim = SimNode({"mode": "realtime", "base_motion_source": "builtin", "duration_s": 0.6, "command_timeout_s": 1.0,
                   "joint_state_phase_s": phase * 1e-9, "joint_state_jitter_s": jitter * 1e-9,
                   "joint_state_drop_probability": p_drop, "lockstep_min_subscribers": 2,
                   "control_joint_states_topic": "/joint_states/control_rate"})
    states = [(0, sim.arm.q.copy(), sim.arm.v.copy())]  # (t, q, v) after each physics step
    step = sim.arm.step

    def recorded(v_cmd, base):
        info = step(v_cmd, base)
        states.append((sim.t_ns + sim.dt_ns, sim.arm.q.copy(), sim.arm.v.copy()))
        return info

    sim.arm.step = recorded
    d = Dummy(sim.names, answer=False)
    ctl = []
    d.node.create_subscription(JointState, "/joint_states/control_rate",
                               lambda m: ctl.append(nu.stamp_to_ns(m.header.stamp)), nu.reliable_qos())
    moving = []

    def start_moving():  # realtime takes a command when it arrives; it keeps the arm moving (timeout 1 s)
        if d.js and not moving:
            moving.append(True)
            d.send(d.js[0][0], [0.2, -0.1, 0.3, 0.0, 0.2, 0.0, -0.3])
        return sim.done

    # The samples the clock (its own stream of noise_seed) publishes up to the end
    from gen3_sim.sensors import JointStateClock

    clock, want = JointStateClock(1_000_000, phase, jitter, p_drop, seed=0), []
    while clock.next_ns <= 600_000_000:
        if not clock.next_dropped:
            want.append(clock.next_ns)
        clock.advance()
    try:
        assert spin([sim, d.node], lambda: start_moving() and d.js[-1][0] >= want[-1]
                    and len(ctl) >= len(want[::10]))
    finally:
        sim.destroy_node()
        d.node.destroy_node()
    stamps = np.array([s for s, _, _ in d.js])
    assert len(stamps) > 400 and np.all(np.diff(stamps) > 0)  # strictly increasing (no resends in real time)
    assert np.all(stamps % 1_000_000 != 0)  # off the 1 ms physics grid
    i = np.round((stamps - phase) / 1_000_000)
    assert np.all(np.abs(stamps - phase - i * 1_000_000) <= jitter)  # within the jitter of phase + i ms
    assert list(stamps) == want  # the gaps are the clock's drops, none lost in transport
    assert 0.3 * p_drop * 600 < sim.c["joint_state_samples_dropped"] == clock.dropped < 2.5 * p_drop * 600
    assert ctl == list(stamps[::10])  # every 10th published sample (t_c / joint_state_period = 10)
    t = np.array([s for s, _, _ in states])
    moved = 0
    for s, q, v in d.js:
        k = int(np.searchsorted(t, s)) - 1  # t[k] < s < t[k + 1]
        f = (s - t[k]) / (t[k + 1] - t[k])
        assert np.allclose(q, states[k][1] + f * (states[k + 1][1] - states[k][1]), rtol=0, atol=1e-12)
        assert np.allclose(v, states[k][2] + f * (states[k + 1][2] - states[k][2]), rtol=0, atol=1e-12)
        moved += not np.allclose(q, states[k][1], atol=1e-7)
    assert moved > 300  # the samples do lie between two different states


def test_joint_state_period_off_the_tick_only_in_realtime():
    sim = SimNode({"mode": "realtime", "base_motion_source": "builtin", "joint_state_period": 0.004})
    try:
        assert sim.core.ctl_every == 2  # round(10 / 4)
    finally:
        sim.destroy_node()
    with pytest.raises(nu.ParameterError, match="joint_state_period"):
        SimNode({"base_motion_source": "builtin", "joint_state_period": 0.004})
    with pytest.raises(nu.ParameterError, match="physics_dt"):
        SimNode({"mode": "realtime", "base_motion_source": "builtin", "joint_state_period": 0.0015})


def test_lockstep_ignores_the_real_time_joint_state_clock():
    ov = {"noise_position_std": 1e-4, "noise_seed": 7}
    a = run_lockstep(ov, seconds=0.1)
    b = run_lockstep({**ov, "joint_state_phase_s": 0.00037, "joint_state_jitter_s": 0.0002,
                      "joint_state_drop_probability": 0.5}, seconds=0.1)
    ta, tb = _trajectory(a[2]), _trajectory(b[2])
    assert np.array_equal(ta, tb) and list(ta[:, 0]) == [k * 1_000_000 for k in range(101)]
    assert b[3]["joint_state_samples_dropped"] == 0


def test_the_live_view_publishes_the_robot_description_and_the_scene():
    """visualization: true: /robot_description (latched, a URDF with visuals) and /viz/markers at its rate (the
    deck in usv, the plate on end_effector_link); /tf needs tf2_msgs, which these wheels lack (then one warning)."""
    import xml.etree.ElementTree as ET

    from std_msgs.msg import String
    from visualization_msgs.msg import MarkerArray

    sim = SimNode({"base_motion_source": "builtin", "duration_s": 0.3, "visualization": True,
                   "visualization_rate_hz": 50.0})
    dummy = Dummy(sim.names)
    got = {"desc": [], "markers": []}
    dummy.node.create_subscription(String, "/robot_description", lambda m: got["desc"].append(m.data),
                                   nu.reliable_qos(transient_local=True))
    dummy.node.create_subscription(MarkerArray, "/viz/markers", lambda m: got["markers"].append(m), nu.reliable_qos())
    try:
        assert spin([sim, dummy.node], lambda: sim.done and len(got["markers"]) >= 10 and got["desc"])
    finally:
        sim.destroy_node()
        dummy.node.destroy_node()
    links = ET.fromstring(got["desc"][0]).findall("link")
    assert sum(1 for ln in links if ln.find("visual") is not None) >= 7
    ns = {(m.ns, m.header.frame_id) for m in got["markers"][-1].markers}
    assert {("deck", "usv"), ("plate", "end_effector_link")} <= ns
    assert 10 <= len(got["markers"]) <= 17  # 50 Hz over 0.3 s of sim time


def test_a_batch_topic_in_real_time_is_refused_naming_the_parameter():
    from gen3_sim.params import check_grid
    from usv_arm_common.node_utils import defaults

    p = {**defaults(PARAMS), "mode": "realtime", "joint_state_batch_topic": "/b"}
    with pytest.raises(ValueError, match="joint_state_batch_topic"):
        check_grid(p)
    check_grid({**p, "mode": "lockstep"})
