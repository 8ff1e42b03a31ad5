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

from arm_mpc_controller.controller_node import (HALT_BAD_JOINT_STATE, HALT_BASE_STALE, ControllerNode,  # noqa: E402
                                                config_from_params, spec_for)
from arm_mpc_controller.controllers import Controller  # noqa: E402
from gen3_sim.node_utils import ParameterError, ns_to_stamp, reliable_qos, stamp_to_ns  # noqa: E402

pytestmark = pytest.mark.integration

from gen3_sim.model import Q_HOME as MODEL_Q_HOME  # noqa: E402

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


def test_watchdog_halts_with_zero_velocity_when_base_motion_stops(ros):
    f = Feeder(ros, "dls_node", lockstep_input_timeout_s=0.2, base_timeout_s=0.05, diagnostics_period_s=0.2)
    try:
        f.base(0)
        for k in range(3):
            f.joint_state(k * TC_NS, q=np.array(Q_HOME) + 0.1)  # off the reference: the law would move
        assert f.spin_until(lambda: len(f.commands) == 3)
        assert np.max(np.abs(f.commands[-1].velocity)) > 0
        f.joint_state(10 * TC_NS, q=np.array(Q_HOME) + 0.1)  # base now 0.1 s old, and nothing newer comes
        assert f.spin_until(lambda: len(f.commands) == 4, timeout=3.0)
        assert stamp_to_ns(f.commands[-1].header.stamp) == 10 * TC_NS
        assert np.all(np.array(f.commands[-1].velocity) == 0.0)
        assert f.spin_until(lambda: f.diags and f.last_diag()["halt_code"] == str(HALT_BASE_STALE))
        d = f.last_diag()
        assert d["halt_reason"] == "base_motion_stale" and int(d["base_wait_timeouts"]) >= 1
        assert f.diags[-1].status[0].level == bytes([2])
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
    env["PYTHONPATH"] = os.pathsep.join([os.path.join(root, "arm_mpc_controller"), os.path.join(root, "gen3_sim"),
                                         env.get("PYTHONPATH", "")])
    r = subprocess.run([sys.executable, "-c", "from arm_mpc_controller.controller_node import main_ik; main_ik()",
                        "--ros-args", "--params-file", str(bad)], env=env, capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "N_p" in lines[0] and str(bad) in lines[0]


def test_config_yaml_matches_the_parameter_tables():
    import yaml

    from gen3_sim.node_utils import check_params_file

    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
    path = os.path.join(root, "config", "arm_mpc_controller.yaml")
    doc = yaml.safe_load(open(path))
    for node in ("mpc_node", "ik_node", "dls_node"):
        spec = spec_for(node)
        check_params_file(path, node, spec)  # types and checks
        values = doc[node]["ros__parameters"]
        assert set(values) == set(spec)
        for k, p in spec.items():
            assert values[k] == (list(p.default) if isinstance(p.default, tuple) else p.default), (node, k)
