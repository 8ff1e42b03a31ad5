"""The controller node in-process, fed by a small test node: lockstep answers per tick, never the future, waits
for T_m, the watchdog halts with zero velocity, NaN inputs are rejected and counted, parameters are checked."""
import os
import subprocess
import sys
import time

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
from rclpy.parameter import Parameter  # noqa: E402

from arm_mpc_controller.controller_node import ControllerNode  # noqa: E402
from arm_mpc_controller.params import config_from_params, spec_for  # noqa: E402
from arm_mpc_controller.status import (HALT_BAD_JOINT_STATE, HALT_BASE_STALE,  # noqa: E402
                                       STATUS_DECELERATE_FOR_JOINT_LIMIT, STATUS_HALT_BASE_STALE, STATUS_OK,
                                       STATUS_SATURATED)
from arm_mpc_controller.controllers import Controller  # noqa: E402
from usv_arm_common.node_utils import ParameterError, ns_to_stamp, reliable_qos, stamp_to_ns  # noqa: E402

pytestmark = pytest.mark.integration

from usv_arm_common.model import Q_HOME as MODEL_Q_HOME  # noqa: E402

Q_HOME = list(MODEL_Q_HOME)
NAMES = [f"joint_{i}" for i in range(1, 8)]
TC_NS = 10_000_000


@pytest.fixture
def ros():
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.shutdown(context=ctx)


class Feeder:
    """The test's side: publishes joint states / base / T_m, records commands and diagnostics."""

    def __init__(self, ctx, node_name="dls_node", **params):
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped
        from sensor_msgs.msg import JointState
        from rclpy.executors import SingleThreadedExecutor

        self.msgs = (JointState, PoseStamped, TwistStamped, AccelStamped)
        overrides = [Parameter(k, value=v) for k, v in params.items()]
        self.ctl = ControllerNode(node_name, context=ctx, parameter_overrides=overrides)
        self.node = rclpy.create_node("feeder", context=ctx)
        q = reliable_qos()
        self.pub_js = self.node.create_publisher(JointState, "/joint_states", q)
        self.pub_pose = self.node.create_publisher(PoseStamped, "/usv/pose", q)
        self.pub_twist = self.node.create_publisher(TwistStamped, "/usv/twist", q)
        self.pub_accel = self.node.create_publisher(AccelStamped, "/usv/accel", q)
        self.pub_tm = self.node.create_publisher(JointState, "/uncertainty_observer/time_constants", q)
        self.commands, self.refs, self.diags = [], [], []
        self.node.create_subscription(JointState, "/arm/joint_velocity_command", self.commands.append, q)
        self.node.create_subscription(PoseStamped, "/arm/reference_pose", self.refs.append, q)
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self.diags.append, q)
        self.ex = SingleThreadedExecutor(context=ctx)
        self.ex.add_node(self.ctl)
        self.ex.add_node(self.node)
        self.spin_until(lambda: self.pub_js.get_subscription_count() > 0
                        and self.ctl.count_publishers("/joint_states") > 0
                        and self.pub_tm.get_subscription_count() > 0 and self.pub_pose.get_subscription_count() > 0
                        and len(self.node.get_publishers_info_by_topic("/arm/joint_velocity_command")) > 0, 5.0)

    def spin_until(self, cond, timeout=5.0):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.01)
            if cond():
                return True
        return False

    def spin_for(self, s):
        end = time.monotonic() + s
        while time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.01)

    def joint_state(self, ns, q=Q_HOME, qd=None):
        m = self.msgs[0]()
        m.header.stamp = ns_to_stamp(ns)
        m.name = list(NAMES)
        m.position = [float(x) for x in q]
        m.velocity = [0.0] * 7 if qd is None else [float(x) for x in qd]
        self.pub_js.publish(m)

    def base(self, ns, z=0.0, roll=0.0):
        P, T, A = self.msgs[1](), self.msgs[2](), self.msgs[3]()
        for m in (P, T, A):
            m.header.stamp = ns_to_stamp(ns)
        P.header.frame_id = "world"
        P.pose.position.z = float(z)
        P.pose.orientation.x, P.pose.orientation.w = float(np.sin(roll / 2)), float(np.cos(roll / 2))
        self.pub_pose.publish(P)
        self.pub_twist.publish(T)
        self.pub_accel.publish(A)

    def time_constants(self, ns, tm=0.05):
        m = self.msgs[0]()
        m.header.stamp = ns_to_stamp(ns)
        m.header.frame_id = "T_m"
        m.name = list(NAMES)
        m.position = [float(tm)] * 7
        self.pub_tm.publish(m)

    def stamps(self):
        return [stamp_to_ns(c.header.stamp) for c in self.commands]

    def last_diag(self):
        return {kv.key: kv.value for kv in self.diags[-1].status[0].values}

    def close(self):
        self.ex.shutdown()
        self.ctl.destroy_node()
        self.node.destroy_node()


def base_z(ns):
    return 0.05 * np.sin(2 * np.pi * ns * 1e-9 / 4.0)


def test_lockstep_answers_each_tick_with_its_stamp_and_ignores_the_future(ros):
    f = Feeder(ros, "dls_node", lockstep_input_timeout_s=5.0)
    try:
        for ns in range(0, 3 * TC_NS + 1, 5_000_000):  # base at 200 Hz up to the last tick
            f.base(ns, z=base_z(ns))
        for k in range(3):
            # future base samples (a 1 m jump) are already there when each tick is computed
            f.base(3 * TC_NS + (k + 1) * 5_000_000, z=1.0)
        for k in range(3):
            for sub in range(1, 10):  # the joint states between ticks are not ticks
                if k:
                    f.joint_state((k - 1) * TC_NS + sub * 1_000_000)
            f.joint_state(k * TC_NS)
        assert f.spin_until(lambda: len(f.commands) >= 3)
        f.spin_for(0.1)
        assert f.stamps() == [0, TC_NS, 2 * TC_NS]
        assert [stamp_to_ns(r.header.stamp) for r in f.refs] == [0, TC_NS, 2 * TC_NS]
        assert all(r.header.frame_id == "world" for r in f.refs)
        assert list(f.commands[0].name) == NAMES
        # the same law fed only samples <= t_k gives the same commands: nothing from the future was used
        values = {k: p.default for k, p in spec_for("dls_node").items()}
        values["lockstep_input_timeout_s"] = 5.0
        core = Controller(config_from_params(values))
        fed = -1
        for k in range(3):
            for ns in range(fed + 1, k * TC_NS + 1):
                if ns % 5_000_000 == 0:
                    core.add_base_sample(ns * 1e-9, [0, 0, base_z(ns)], [0, 0, 0, 1], [0, 0, 0], [0, 0, 0])
            fed = k * TC_NS
            out = core.step(k * TC_NS * 1e-9, Q_HOME, np.zeros(7))
            assert np.allclose(f.commands[k].velocity, out.u, atol=1e-12)
    finally:
        f.close()


def test_with_previous_tick_T_m_a_tick_waits_for_the_T_m_before_it_only(ros):
    f = Feeder(ros, "mpc_node", lockstep_input_timeout_s=5.0, predictor="cv", T_m_previous_tick=True)
    try:
        f.base(0)
        f.joint_state(0)               # tick 0 uses its own T_m: waits for it
        f.spin_for(0.3)
        assert f.stamps() == []
        f.time_constants(0)
        assert f.spin_until(lambda: len(f.commands) == 1)
        f.base(TC_NS)
        f.joint_state(TC_NS)           # tick 1 uses T_m(0), already in: answers without T_m(1)
        assert f.spin_until(lambda: len(f.commands) == 2)
        f.base(2 * TC_NS)
        f.joint_state(2 * TC_NS)       # tick 2 needs T_m(1)
        f.spin_for(0.3)
        assert f.stamps() == [0, TC_NS]
        f.time_constants(TC_NS)
        assert f.spin_until(lambda: len(f.commands) == 3)
        assert f.ctl.controller.T_m_fallbacks == 0 and f.ctl.counts["T_m_stale_ticks"] == 0
    finally:
        f.close()


def test_lockstep_waits_for_T_m_and_for_base(ros):
    f = Feeder(ros, "mpc_node", lockstep_input_timeout_s=5.0, predictor="cv", T_m_previous_tick=False)
    try:
        f.base(0)
        f.time_constants(0)
        f.joint_state(0)
        assert f.spin_until(lambda: len(f.commands) == 1)
        f.base(TC_NS)
        f.joint_state(TC_NS)           # T_m for this tick not there yet: no answer
        f.spin_for(0.3)
        assert f.stamps() == [0]
        f.time_constants(TC_NS)
        assert f.spin_until(lambda: len(f.commands) == 2)
        assert f.stamps() == [0, TC_NS]
        f.time_constants(2 * TC_NS)
        f.joint_state(2 * TC_NS)       # base only up to t_1: waits for a base sample >= t_2
        f.spin_for(0.3)
        assert len(f.commands) == 2
        f.base(2 * TC_NS)
        assert f.spin_until(lambda: len(f.commands) == 3)
        assert f.ctl.controller.T_m_fallbacks == 0
    finally:
        f.close()


def test_a_stale_base_decelerates_the_arm_to_rest_within_the_acceleration_limits(ros):
    f = Feeder(ros, "dls_node", lockstep_input_timeout_s=0.2, base_timeout_s=0.05, diagnostics_period_s=0.2)
    status = []
    from std_msgs.msg import Int8

    f.node.create_subscription(Int8, "/dls_node/status", lambda m: status.append(m.data), reliable_qos())
    try:
        f.base(0)
        for k in range(3):
            f.joint_state(k * TC_NS, q=np.array(Q_HOME) + 0.1)  # off the reference: the law moves the arm
        assert f.spin_until(lambda: len(f.commands) == 3)
        moving = np.array(f.commands[-1].velocity)
        assert np.max(np.abs(moving)) > 0
        for k in range(10, 40):  # the base is 0.1 s old at tick 10 and nothing newer comes
            f.joint_state(k * TC_NS, q=np.array(Q_HOME) + 0.1)
        assert f.spin_until(lambda: len(f.commands) == 33, timeout=5.0)
        assert stamp_to_ns(f.commands[3].header.stamp) == 10 * TC_NS
        u = np.array([c.velocity for c in f.commands[2:]])
        du_max = np.array(spec_for("dls_node")["a_max"].default) * TC_NS * 1e-9
        assert np.all(np.abs(np.diff(u, axis=0)) <= du_max + 1e-12)  # within the acceleration limits
        assert np.max(np.abs(u[1])) > 0                               # not a jump to zero ...
        assert np.all(u[-1] == 0.0)                                    # ... but at rest in the end
        assert f.spin_until(lambda: f.diags and f.last_diag()["halt_code"] == str(HALT_BASE_STALE))
        d = f.last_diag()
        assert d["halt_reason"] == "base_motion_stale" and int(d["base_wait_timeouts"]) >= 1
        assert d["status_code"] == str(STATUS_HALT_BASE_STALE) and d["status_text"] == "halted: base motion stale"
        assert f.diags[-1].status[0].level == bytes([2])
        assert f.spin_until(lambda: status and status[-1] == STATUS_HALT_BASE_STALE)
        assert status[0] in (STATUS_OK, STATUS_SATURATED, STATUS_DECELERATE_FOR_JOINT_LIMIT)
    finally:
        f.close()


def test_nan_inputs_are_rejected_and_counted(ros):
    f = Feeder(ros, "dls_node", lockstep_input_timeout_s=5.0, diagnostics_period_s=0.2)
    try:
        f.base(0)
        f.base(5_000_000, z=float("nan"))   # a bad base sample: skipped, counted
        f.base(TC_NS)
        f.joint_state(0)
        bad = list(Q_HOME)
        bad[3] = float("nan")
        f.joint_state(TC_NS, q=bad)          # a bad joint state on a tick: answered with zero, counted
        f.joint_state(2 * TC_NS - 1_000_000, q=bad)  # a bad one between ticks: only counted
        f.base(2 * TC_NS)
        f.joint_state(2 * TC_NS, q=np.array(Q_HOME) + 0.1)
        assert f.spin_until(lambda: len(f.commands) == 3)
        assert f.stamps() == [0, TC_NS, 2 * TC_NS]
        assert np.all(np.array(f.commands[1].velocity) == 0.0)
        assert np.all(np.isfinite(f.commands[2].velocity)) and np.max(np.abs(f.commands[2].velocity)) > 0
        assert f.ctl.counts["rejected_joint_states"] == 2
        assert f.ctl.counts["rejected_base"] == 1
        assert f.spin_until(lambda: f.diags and f.last_diag()["rejected_base"] == "1")
        assert f.ctl.halt == 0 and f.ctl.counts["halted_ticks"] == 1
        from arm_mpc_controller.status import STATUS_HALT_BAD_INPUT

        assert f.ctl.core.status_counts.get(STATUS_HALT_BAD_INPUT) == 1  # the bad tick's status, then back to running
        assert f.ctl.status in (STATUS_OK, STATUS_SATURATED, STATUS_DECELERATE_FOR_JOINT_LIMIT)
    finally:
        f.close()


@pytest.mark.serial  # wall-clock timing (pytest.ini)
def test_realtime_without_base_motion_halts_with_its_status(ros):
    from arm_mpc_controller.status import STATUS_HALT_NO_BASE

    f = Clocked(ros, "dls_node")
    try:
        for ms in range(0, 200):
            f.joint_state(ms * 1_000_000)
            f.clock(ms * 1_000_000)
            for _ in range(3):
                f.ex.spin_once(timeout_sec=0)
        f.spin_for(0.05)
        assert len(f.commands) >= 10 and np.all(np.array([c.velocity for c in f.commands]) == 0.0)
        assert f.ctl.halt == 1 and f.ctl.status == STATUS_HALT_NO_BASE
    finally:
        f.close()


def test_inconsistent_parameters_are_one_line_errors(ros):
    with pytest.raises(ParameterError, match="N_c"):
        ControllerNode("mpc_node", context=ros, parameter_overrides=[Parameter("N_c", value=30)])
    with pytest.raises(ParameterError, match="oracle_bag_path"):
        ControllerNode("mpc_node", context=ros, parameter_overrides=[Parameter("controller", value="oracle")])
    with pytest.raises(ParameterError, match="controller"):
        ControllerNode("mpc_node", context=ros, parameter_overrides=[Parameter("controller", value="pid")])


def test_bad_params_file_exits_2_with_one_line(tmp_path):
    bad = tmp_path / "p.yaml"
    bad.write_text("ik_node:\n  ros__parameters:\n    N_p: -3\n")
    env = dict(os.environ)
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    env["PYTHONPATH"] = os.pathsep.join([os.path.join(root, "arm_mpc_controller"), os.path.join(root, "usv_arm_common"),
                                         env.get("PYTHONPATH", "")])
    r = subprocess.run([sys.executable, "-c", "from arm_mpc_controller.controller_node import main_ik; main_ik()",
                        "--ros-args", "--params-file", str(bad)], env=env, capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "N_p" in lines[0] and str(bad) in lines[0]


def test_config_yaml_has_one_entry_per_node_of_known_parameters():
    """config/arm_mpc_controller.yaml: one entry per executable, every key a parameter of the table with a valid
    value (the defaults live in the table: docs/parameters.md)."""
    import yaml

    from usv_arm_common.node_utils import check_params_file

    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
    path = os.path.join(root, "config", "arm_mpc_controller.yaml")
    doc = yaml.safe_load(open(path))
    assert set(doc) == {"mpc_node", "ik_node", "dls_node"}
    for node in doc:
        spec = spec_for(node)
        values = check_params_file(path, node, spec)  # types and checks
        assert set(values) <= set(spec)
        assert values["controller"] == spec["controller"].default


# -- real time: the node's own timer, joint states as a robot gives them --------------------------------------
class Clocked(Feeder):
    """A Feeder that also drives /clock (the node runs on sim time), one millisecond at a time."""

    def __init__(self, ctx, node_name="dls_node", **params):
        from rosgraph_msgs.msg import Clock

        super().__init__(ctx, node_name, mode="realtime", use_sim_time=True, **params)
        self.Clock = Clock
        self.pub_clock = self.node.create_publisher(Clock, "/clock", reliable_qos())
        self.spin_until(lambda: self.pub_clock.get_subscription_count() > 0, 5.0)

    def clock(self, ns):
        self.pub_clock.publish(self.Clock(clock=ns_to_stamp(ns)))


def _run_clocked(f, seconds, rate_hz, seed, js_until=None, q_offset=0.1):
    """Publish, in time order, /clock every 1 ms, the base at 100 Hz and joint states at rate_hz with a random
    phase, ±0.2 ms jitter and 1 % dropped, spinning the executor as a robot's topics would arrive."""
    rng = np.random.default_rng(seed)
    period = int(1e9 / rate_hz)
    t_js = rng.integers(0, period) + np.arange(int(seconds * rate_hz)) * period
    t_js = np.sort(t_js + rng.integers(-200_000, 200_000, t_js.size))
    t_js = [int(t) for t in t_js if t > 0 and rng.uniform() > 0.01 and (js_until is None or t <= js_until)]
    js_i = 0
    for ms in range(int(seconds * 1000) + 1):
        now = ms * 1_000_000
        while js_i < len(t_js) and t_js[js_i] <= now:
            f.joint_state(t_js[js_i], q=np.array(Q_HOME) + q_offset)
            js_i += 1
        if ms % 10 == 5:
            f.base(now)
        f.clock(now)
        for _ in range(4):
            f.ex.spin_once(timeout_sec=0)
    return t_js


@pytest.mark.serial  # wall-clock timing (pytest.ini)
@pytest.mark.parametrize("rate_hz", [250, 500, 1000])
def test_realtime_ticks_on_its_timer_whatever_the_joint_states_rate_and_phase(ros, rate_hz):
    f = Clocked(ros, "dls_node")
    try:
        t_js = _run_clocked(f, 1.0, rate_hz, seed=rate_hz)
        n_timer = len(f.commands)
        stamps = np.array(f.stamps())
        # one command per control period of ROS time, stamped with the time it was computed: on the timer's
        # 10 ms grid (the clock moves in 1 ms steps), not on the joint states' stamps
        assert 90 <= len(stamps) <= 101, (stamps[:5], np.diff(stamps))
        assert np.all(np.diff(stamps) == TC_NS)
        assert rate_hz == 1000 or not set(stamps.tolist()) & set(t_js[1:])
        u = np.array([c.velocity for c in f.commands])
        assert np.all(np.isfinite(u)) and np.max(np.abs(u[-1])) > 0  # the law drives the offset arm back
        assert f.ctl.halt == 0 and f.ctl.counts["halted_ticks"] <= 1
        # The clock then stands (its source gone with the joint states): the wall-clock watchdog decelerates
        f.spin_for(0.3)
        assert len(f.commands) > n_timer and f.ctl.halt == 3
    finally:
        f.close()


@pytest.mark.serial  # wall-clock timing (pytest.ini)
def test_realtime_joint_states_that_stop_bring_the_arm_to_rest(ros):
    from std_msgs.msg import Int8

    from arm_mpc_controller.status import STATUS_HALT_JOINT_STATES_STALE

    f = Clocked(ros, "dls_node", joint_state_timeout_s=0.05)
    status = []
    f.node.create_subscription(Int8, "/dls_node/status", lambda m: status.append(m.data), reliable_qos())
    try:
        _run_clocked(f, 1.0, 1000, seed=3, js_until=500_000_000)  # the joint states stop at 0.5 s, time goes on
        f.spin_for(0.2)
        stamps = np.array(f.stamps())
        u = np.array([c.velocity for c in f.commands])
        late = stamps > 560_000_000
        assert late.sum() >= 30 and np.all(u[late][-1] == 0.0)
        du_max = np.array(spec_for("dls_node")["a_max"].default) * TC_NS * 1e-9
        assert np.all(np.abs(np.diff(u, axis=0)) <= du_max + 1e-12)
        assert f.ctl.halt == 3 and status[-1] == STATUS_HALT_JOINT_STATES_STALE
    finally:
        f.close()


# -- ros2 param set ---------------------------------------------------------------------------------------
def test_param_set_applies_gains_and_limits_and_refuses_the_rest_with_a_reason(ros):
    from rclpy.parameter_client import AsyncParameterClient

    f = Feeder(ros, "dls_node")
    try:
        client = AsyncParameterClient(f.node, "dls_node")
        assert f.spin_until(lambda: client.services_are_ready(), 5.0)

        def set_(**kv):
            fut = client.set_parameters([Parameter(k, value=v) for k, v in kv.items()])
            assert f.spin_until(fut.done, 5.0)
            return [(r.successful, r.reason) for r in fut.result().results]

        # a dynamic gain: applied to the running law
        assert set_(dls_gain=20.0) == [(True, "")]
        assert np.allclose(f.ctl.controller.law.K, 20.0) and f.ctl.p["dls_gain"] == 20.0
        # a limit within the URDF's: applied; above it: refused, and the law keeps the old one
        (ok, why), = set_(u_max=[1.0] * 7)
        assert ok, why
        assert ok and np.allclose(f.ctl.controller.u_max, 1.0)
        (ok, why), = set_(u_max=[5.0] * 7)
        assert not ok and "u_max" in why and "at most" in why and np.allclose(f.ctl.controller.u_max, 1.0)
        # out of its declared range: refused by the descriptor
        (ok, why), = set_(dls_gain=-1.0)
        assert not ok and f.ctl.controller.law.K[0] == 20.0
        # the wrong length
        (ok, why), = set_(Q_pos=[1.0, 2.0])
        assert not ok and "Q_pos" in why
        # read-only: the horizon and the law shape the running state
        (ok, why), = set_(N_p=10)
        assert not ok and "read-only" in why.lower() and f.ctl.p["N_p"] == 20
        assert f.ctl.counts["parameter_updates"] == 2
        client.destroy() if hasattr(client, "destroy") else None
    finally:
        f.close()


def test_the_declared_ranges_reach_the_descriptors(ros):
    f = Feeder(ros, "mpc_node")
    try:
        d = f.ctl.describe_parameter("t_c")
        assert d.read_only and d.floating_point_range[0].from_value == 0.001
        d = f.ctl.describe_parameter("N_p")
        assert d.read_only and d.integer_range[0].to_value == 200
        d = f.ctl.describe_parameter("dls_gain")
        assert not d.read_only and d.floating_point_range[0].to_value == 1000.0
    finally:
        f.close()
    with pytest.raises(ParameterError, match="joint_limit_time_s"):
        ControllerNode("mpc_node", context=ros, parameter_overrides=[Parameter("joint_limit_time_s", value=50.0)])


# -- the node's messages, as a consumer takes them -----------------------------------------------------
@pytest.mark.parametrize("interface", ["forward_velocity", "twist", "joint_trajectory"])
def test_each_interface_message_has_the_type_frame_units_and_joint_order_a_driver_expects(ros, interface):
    from usv_arm_common.model import load_gen3_model

    MODEL = load_gen3_model()
    f = Feeder(ros, "dls_node", command_interface=interface, command_delay_s=0.002, lockstep_input_timeout_s=5.0)
    try:
        from std_msgs.msg import Float64MultiArray
        from geometry_msgs.msg import TwistStamped
        from trajectory_msgs.msg import JointTrajectory
        from usv_arm_common.node_utils import reliable_qos, stamp_to_ns

        topic, typ = {"forward_velocity": ("/forward_velocity_controller/commands", Float64MultiArray),
                      "twist": ("/twist_controller/commands", TwistStamped),
                      "joint_trajectory": ("/joint_trajectory_controller/joint_trajectory", JointTrajectory)}[interface]
        got = []
        f.node.create_subscription(typ, topic, got.append, reliable_qos())
        assert f.spin_until(lambda: f.node.count_publishers(topic) > 0)
        f.spin_for(0.2)
        q = np.asarray(Q_HOME) + np.array([0.1, -0.05, 0.05, 0.1, -0.1, 0.05, 0.1])  # off the reference
        for k in range(3):
            f.base(k * TC_NS)
            f.joint_state(k * TC_NS, q=q)
        assert f.spin_until(lambda: len(f.commands) == 3 and len(got) == 3)
        cmd = f.commands[-1]
        u = np.array(cmd.velocity)  # the JointState, by name (NAMES is the URDF's order)
        assert list(cmd.name) == NAMES and np.max(np.abs(u)) > 0
        m = got[-1]
        if interface == "forward_velocity":
            assert len(m.data) == 7 and np.allclose(m.data, u)  # URDF order, rad/s
        elif interface == "twist":
            assert m.header.frame_id == "end_effector_link" and stamp_to_ns(m.header.stamp) == 2 * TC_NS
            tw = np.array([m.twist.linear.x, m.twist.linear.y, m.twist.linear.z,
                           m.twist.angular.x, m.twist.angular.y, m.twist.angular.z])
            # back through the robot's side: base axes, and the joint velocities the twist stands for
            from usv_arm_common.command_interfaces import base_twist_from_tool

            # the plan's kinematics are at the instant the command acts; the arm barely moves in 2 ms
            _, R0, J = MODEL.fk_jacobian(q)
            assert np.linalg.norm(tw[:3]) < 1.0 and np.linalg.norm(tw[3:]) < 3.0  # m/s and rad/s, not mm or deg
            assert np.allclose(base_twist_from_tool(R0, tw), J @ u, atol=2e-3 * max(1.0, np.abs(J @ u).max()))
        else:
            assert list(m.joint_names) == NAMES and stamp_to_ns(m.header.stamp) == 2 * TC_NS
            assert len(m.points) == 21
            t0 = m.points[0].time_from_start
            assert t0.sec == 0 and t0.nanosec == 2_000_000  # the first point: when the command acts
            dt = [(p.time_from_start.sec * 1e9 + p.time_from_start.nanosec) for p in m.points]
            assert np.allclose(np.diff(dt), TC_NS)
            assert np.allclose(m.points[0].positions, q, atol=1e-3)  # where the arm is: no jump
            assert np.allclose(m.points[0].velocities, u)  # rad/s: the command, as the JointState
    finally:
        f.close()
