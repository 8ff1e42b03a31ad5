"""ROS wrapper of the control laws: mpc_node, ik_node, dls_node (one class, the default `controller` differs).

Only ROS here: parameters, subscriptions, publishers, timers. Each callback parses its message (messages.py) and
hands it to the core (core.ControllerCore), which decides when a tick is computed (lockstep.TickInputs,
docs/interfaces.md §Lockstep 4), runs the law (controllers.Controller), halts and reports the status, and calls
back publish_tick / resend / publish_status / publish_diagnostics. The parameter table is params.py.

Lockstep: tick k is computed once the node holds its joint state, its T_m (laws that use it) and the base samples
up to t_k, or an input's wall-clock timeout passed; ticks go in stamp order, so the result does not depend on the
order in which messages of different topics arrive. Nothing blocks: every callback stores its message and the
core tries to compute; a wall-clock timer re-tries (for the timeouts) and runs the watchdog.
Real time: a timer at t_c on ROS time computes from the newest joint state, base samples and T_m, and stamps
the command with that time (docs/interfaces.md §Real time). Every halt decelerates the arm to rest within the
acceleration limits; ~/status carries the status code of each tick (§Status).
"""
from __future__ import annotations

import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, Int8
from trajectory_msgs.msg import JointTrajectory

from usv_arm_common.node_utils import ParameterError, declare, ns_to_stamp, reliable_qos, run_node, stamp_to_ns
from usv_arm_common.timing import CONTROLLER_FIELDS, now_s, timing_array

from . import messages
from .controllers import Controller
from .core import ControllerCore
from .params import config_from_params, load_oracle_track, spec_for


class ControllerNode(Node):
    """One node for every law kind (see the module docstring for the protocol)."""

    def __init__(self, node_name: str = "mpc_node", **kwargs):
        super().__init__(node_name, **kwargs)
        self._spec = spec = spec_for(node_name)
        v = declare(self, spec)
        try:
            cfg = config_from_params(v)
        except ValueError as e:
            raise ParameterError(f"node '{node_name}': {e}") from None
        track, offset = None, 0.0
        if cfg.kind == "oracle":
            try:
                track, offset = load_oracle_track(v)
            except Exception as e:  # whatever the bag reader says, the user gets one line
                raise ParameterError(f"node '{node_name}': cannot read oracle_bag_path "
                                     f"'{v['oracle_bag_path']}': {e}") from None
        self.controller = Controller(cfg, oracle_track=track, oracle_time_offset=offset)
        self.joint_names = list(self.controller.model.joint_names)
        self.core = ControllerCore(self.controller, v, spec, out=self, log=self.get_logger(),
                                   command_subscribers=lambda: self.pub_cmd.get_subscription_count())
        self.counts = self.core.counts
        self.exit_code = 0

        qos = reliable_qos()
        self.interface = v["command_interface"]
        # The interface's message first, then the JointState: in lockstep the sim takes the JointState as the
        # tick's token and then looks for the interface's message of the same tick.
        self.pub_fwd = self.pub_twist = self.pub_traj = None
        fwd_name = v["forward_controller_name"].strip("/") or (
            "forward_velocity_controller" if self.interface == "forward_velocity" else "")
        if fwd_name:
            self.pub_fwd = self.create_publisher(Float64MultiArray, f"/{fwd_name}/commands", qos)
        if self.interface == "twist":
            self.pub_twist = self.create_publisher(TwistStamped, v["twist_command_topic"], qos)
        if self.interface == "joint_trajectory":
            self.pub_traj = self.create_publisher(JointTrajectory, v["trajectory_command_topic"], qos)
        self.pub_cmd = self.create_publisher(JointState, v["command_topic"], qos)
        self.pub_ref = self.create_publisher(PoseStamped, v["reference_pose_topic"], qos)
        self.pub_diag = self.create_publisher(DiagnosticArray, v["diagnostics_topic"], qos)
        self.pub_status = self.create_publisher(Int8, v["status_topic"], qos)
        self._cmd_msg = JointState()
        self._cmd_msg.name = list(self.joint_names)
        self._last_msgs = None  # the messages answering the newest tick (for resends)
        lockstep = self.core.lockstep
        self.pub_timing = (self.create_publisher(Float64MultiArray, v["timing_topic"], qos)
                           if v["timing_topic"] and not lockstep else None)
        self.input_received = None  # when the newest joint state or base sample came (timing.now_s)
        self._sleep_s = v["test_compute_delay_s"]
        self.create_subscription(JointState, v["joint_states_topic"], self._on_joint_state, qos)
        base_qos = reliable_qos(transient_local=v["base_transient_local"])
        self.create_subscription(PoseStamped, v["usv_pose_topic"], self._on_pose, base_qos)
        self.create_subscription(TwistStamped, v["usv_twist_topic"], self._on_twist, base_qos)
        # In real time only what the law reads (each subscription is a wake-up per message); lockstep keeps every
        # input, as its tick protocol counts them (docs/interfaces.md §Lockstep 4).
        if lockstep or self.core.inputs.needs_accel:
            self.create_subscription(AccelStamped, v["usv_accel_topic"], self._on_accel, base_qos)
        # The sim offers its true T_m transient local (an evaluation topic): mpc_true_tm must get tick 0's even when
        # its subscription matched after it went out, so it subscribes so; the observer's is volatile.
        if lockstep or self.controller.uses_T_m:
            tm_qos = reliable_qos(transient_local=v["time_constants_transient_local"])
            self.create_subscription(JointState, v["time_constants_topic"], self._on_time_constants, tm_qos)
        # Wall-clock timers: in lockstep sim time stands still while the node waits.
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(v["watchdog_period_s"], self.core.watchdog, clock=steady)
        if not self.core.lockstep:
            # Real time: the control period on ROS time (the system clock, or /clock with use_sim_time), whatever
            # the joint states' rate and phase.
            self.create_timer(v["t_c"], self._on_control_timer)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.create_timer(v["diagnostics_period_s"], self.core.diagnostics_timer, clock=steady)
        self.get_logger().info(
            f"controller '{cfg.kind}' in {v['mode']} mode, t_c={v['t_c']} s, N_p={v['N_p']}, N_c={v['N_c']}"
            + (" — ORACLE: reads the future base motion from the bag (not realisable)" if cfg.kind == "oracle"
               else ""))

    @property
    def p(self) -> dict:
        """The parameter values in force (dynamic ones as last set)."""
        return self.core.p

    @property
    def status(self) -> int:
        return self.core.status

    @property
    def halt(self) -> int:
        return self.core.halt

    # ------------------------------------------------------------------------------------------
    # Callbacks: parse, hand to the core
    # ------------------------------------------------------------------------------------------
    def _on_joint_state(self, msg):
        self.input_received = now_s()
        ns = stamp_to_ns(msg.header.stamp)
        core = self.core
        if core.lockstep and ns % core.t_c_ns:
            core.joint_state_between_ticks(ns, messages.joint_state_good(msg, self.joint_names))
        else:
            core.joint_state(ns, *messages.parse_joint_state(msg, self.joint_names))

    def _on_pose(self, msg):
        self.input_received = now_s()
        self.core.pose(stamp_to_ns(msg.header.stamp), messages.pose_values(msg))

    def _on_twist(self, msg):
        self.input_received = now_s()
        self.core.twist(stamp_to_ns(msg.header.stamp), messages.twist_values(msg))

    def _on_accel(self, msg):
        self.core.accel(stamp_to_ns(msg.header.stamp), messages.accel_values(msg))

    def _on_time_constants(self, msg):
        self.core.time_constants(stamp_to_ns(msg.header.stamp), messages.parse_time_constants(msg, self.joint_names))

    def _on_control_timer(self):
        if self._sleep_s:
            time.sleep(self._sleep_s)
        self.core.realtime_tick(self.get_clock().now().nanoseconds)

    def _on_set_parameters(self, params):
        """`ros2 param set` on a dynamic parameter (gains, weights, limits within the URDF's, timeouts), applied
        by the core; anything else is declared read-only (rclpy refuses it before this is called). The reason of
        a refusal is the result's text."""
        why = self.core.set_parameters([(prm.name, prm.value) for prm in params if prm.name != "use_sim_time"],
                                       f"node '{self.get_name()}'")
        if why is not None:
            return SetParametersResult(successful=False, reason=why)
        return SetParametersResult(successful=True)

    # ------------------------------------------------------------------------------------------
    # Output (called by the core)
    # ------------------------------------------------------------------------------------------
    def publish_tick(self, k: int, u, p_ref, R_ref, plan=None):
        stamp = ns_to_stamp(k)
        cmd = self._cmd_msg  # one object, refilled (a resend re-publishes the newest)
        messages.fill_command(cmd, stamp, u)
        ref = messages.reference_pose(stamp, p_ref, R_ref)
        extra = []  # the interface's messages: (publisher, message)
        if self.pub_fwd is not None:
            extra.append((self.pub_fwd, messages.forward_command(u)))
        if self.pub_twist is not None:
            extra.append((self.pub_twist, messages.twist_command(stamp, self.p["tool_frame"], plan)))
        if self.pub_traj is not None:
            extra.append((self.pub_traj, messages.trajectory_command(stamp, self.joint_names, plan, self.p["t_c"],
                                                                     k * 1e-9)))
        self._last_msgs = (cmd, ref, extra)
        self._publish(cmd, ref, extra)
        if self.pub_timing is not None and self.input_received is not None:
            self.pub_timing.publish(timing_array(k, (self.input_received, now_s()), CONTROLLER_FIELDS))

    def resend(self) -> bool:
        """The newest tick's messages again (the sim re-sent its tick); False if no tick was answered yet."""
        if self._last_msgs is None:
            return False
        self._publish(*self._last_msgs)
        return True

    def _publish(self, cmd, ref, extra):
        for pub, msg in extra:  # the interface's message before the JointState token (see __init__)
            pub.publish(msg)
        self.pub_cmd.publish(cmd)
        if ref is not None:
            self.pub_ref.publish(ref)

    def publish_status(self, code: int):
        self.pub_status.publish(Int8(data=code))

    def publish_diagnostics(self):
        self.pub_diag.publish(messages.diagnostics(self.core, self.get_name()))


def _main(node_name: str, args=None) -> int:
    # config_from_params also checks the rules between keys (N_c <= N_p, ...) against the files, before start-up.
    return run_node(lambda: ControllerNode(node_name), node_name, spec_for(node_name), args,
                    check_values=config_from_params)


def main_mpc(args=None):
    raise SystemExit(_main("mpc_node", args))


def main_ik(args=None):
    raise SystemExit(_main("ik_node", args))


def main_dls(args=None):
    raise SystemExit(_main("dls_node", args))


if __name__ == "__main__":
    main_mpc()
