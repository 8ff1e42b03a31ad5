"""sim_node: the Gen3 on the moving USV deck as a ROS 2 node; the clock master in lockstep.

Only ROS here (parameters, publishers, subscriptions, timers); each callback hands its message's numbers to the
core (core.SimCore: the plant, sim time, the lockstep gate of lockstep.py), which calls back the publishing methods
below. The physics is gen3_sim.dynamics, the parameter table params.py, the messages' layouts messages.py.
Protocol: docs/interfaces.md §Lockstep. Nothing blocks in a callback: every input callback and a wall "pump" timer
call :meth:`SimCore.pump`, which advances as many control ticks as the inputs allow (within a wall budget, so the
executor keeps serving callbacks).

Command interfaces (``command_interface``; the robot's side is gen3_sim.command_interfaces): the motion comes from
command_topic's JointState (joint_velocity), or from a forward_command_controller array, a tool-frame twist or a
joint trajectory. In lockstep the JointState stamped t_k stays the tick's token, and tick k also waits for the
interface's message of tick k: a twist or trajectory stamped t_k, or the (unstamped) array equal to the token's
velocities. In real time every message is taken when it arrives, and the joint states are sampled on their own
clock (gen3_sim.sensors.JointStateClock), off the physics grid, with the state interpolated to each stamp.
"""
from __future__ import annotations

import array

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState, MagneticField, NavSatFix
from std_msgs.msg import Empty, Float64MultiArray
from trajectory_msgs.msg import JointTrajectory

from usv_arm_common import node_utils as nu
from usv_arm_common.cdr import JointStateEncoder
from usv_arm_common.joint_state_batch import BatchWriter
from usv_arm_common.model import load_gen3_model
from usv_arm_common.timing import SIM_FIELDS, timing_array

from . import messages
from .core import SimCore, plant_from_params
from .params import NODE_NAME, PARAMS, check_grid


class SimNode(Node):
    """The sim as a node. ``overrides``: {param: value} (for tests and scripts; YAML/CLI work as usual)."""

    def __init__(self, overrides: dict | None = None, node_name: str = NODE_NAME, shutdown_when_done: bool = False,
                 context=None):
        params = [Parameter(k, value=v) for k, v in (overrides or {}).items()]
        super().__init__(node_name, parameter_overrides=params, context=context)
        self.p = p = nu.declare(self, PARAMS)
        self.exit_code = 0
        self._shutdown_when_done = shutdown_when_done
        self.model = load_gen3_model()
        try:
            check_grid(p)
            plant = plant_from_params(p, self.model)
        except ValueError as e:
            raise nu.ParameterError(f"node '{node_name}': {e}") from None
        self.core = core = SimCore(p, self.model, plant, out=self, log=self.get_logger())
        # The core's state that scripts and tests read.
        self.names, self.arm, self.path, self.c = core.names, core.arm, core.path, core.c
        self.dt_ns, self.tc_ns = core.dt_ns, core.tc_ns

        qos = nu.reliable_qos()
        # The evaluation's topics (nobody controls from them) are offered transient local: a recorder that matches
        # late still gets them from tick 0 on. Not the joint states or /clock: a controller or observer that
        # (re)starts mid-run would be handed up to a second of old samples first.
        eval_qos = nu.reliable_qos(transient_local=True)
        self.pub_js = self.create_publisher(JointState, p["joint_states_topic"], qos)
        # The controllers need one joint state per tick, not ten: on their own topic they are not woken for the
        # nine between ticks (a cross-process delivery costs about as much CPU as a physics step here).
        self.pub_js_ctl = (self.create_publisher(JointState, p["control_joint_states_topic"], qos)
                           if p["control_joint_states_topic"] else None)
        # Lockstep: a period's samples as one message too (usv_arm_common.joint_state_batch: one delivery instead
        # of ten for the observer and the recorder); /joint_states then only while someone listens to it.
        self.pub_batch = (self.create_publisher(JointTrajectory, p["joint_state_batch_topic"], qos)
                          if p["joint_state_batch_topic"] else None)
        self._batch = BatchWriter(self.names) if self.pub_batch is not None else None
        self._js_listened = True  # publish /joint_states (with a batch: only while it has a subscriber, checked
        # once a period; without one always)
        self._last_batch = None
        self.pub_ee = self.create_publisher(PoseStamped, p["ee_pose_topic"], eval_qos)
        self.pub_tm = self.create_publisher(JointState, p["true_time_constants_topic"], eval_qos)
        self.pub_diag = self.create_publisher(DiagnosticArray, p["diagnostics_topic"], qos)
        self.pub_clock = self.create_publisher(Clock, p["clock_topic"], qos)
        self.pub_timing = (self.create_publisher(Float64MultiArray, p["command_timing_topic"], qos)
                           if p["command_timing_topic"] and p["mode"] == "realtime" else None)
        self.viz = None
        if p["visualization"]:
            from .viz_publisher import LiveVisualization

            self.viz = LiveVisualization(self, self.model, p["base_offset_xyz"], p["base_offset_rpy"],
                                         p["payload_radius"] or 0.15, p["visualization_rate_hz"])
        self.create_subscription(JointState, p["command_topic"], self._on_command, qos)
        iface = p["command_interface"]
        if iface == "forward_velocity":
            self.create_subscription(Float64MultiArray, p["forward_command_topic"], self._on_forward, qos)
        elif iface == "twist":
            self.create_subscription(TwistStamped, p["twist_command_topic"], self._on_twist, qos)
        elif iface == "joint_trajectory":
            self.create_subscription(JointTrajectory, p["trajectory_command_topic"], self._on_trajectory, qos)
        self.pub_sensor = {}
        # Hull sensors: transient local, like the evaluation's topics: sent ahead of the clock, a sample that went
        # out before the estimator's side of the match completed would otherwise be lost to it.
        if "imu" in core.hull_sensors:
            self.pub_sensor["imu"] = self.create_publisher(Imu, p["imu_topic"], eval_qos)
        if "gnss" in core.hull_sensors:
            self.pub_sensor["gnss"] = self.create_publisher(NavSatFix, p["gnss_topic"], eval_qos)
        if "heading" in core.hull_sensors:
            self.pub_sensor["heading"] = self.create_publisher(Imu, p["heading_topic"], eval_qos)
        if "mag" in core.hull_sensors:
            self.pub_sensor["mag"] = self.create_publisher(MagneticField, p["mag_topic"], eval_qos)
        if core.builtin is None:
            self.create_subscription(PoseStamped, p["pose_topic"], lambda m: self._on_base(m, "pose"), qos)
            self.create_subscription(TwistStamped, p["twist_topic"], lambda m: self._on_base(m, "twist"), qos)
            self.create_subscription(AccelStamped, p["accel_topic"], lambda m: self._on_base(m, "accel"), qos)
        self._last_js = None
        # Output messages, built once and refilled each step/tick (messages.py).
        self._js_encoder = JointStateEncoder(self.names)
        self._ee_msg = PoseStamped()
        self._ee_msg.header.frame_id = "world"
        self._tm_msg = JointState()
        self._tm_msg.header.frame_id = "T_m"
        self._tm_msg.name = self.names
        self._clock_msg = Clock()
        # Start barrier (both modes): tick 0 goes out once the joint-state topics have their expected listeners
        # (observer, controller, recorder), so nobody misses the start of a run.
        # The subscriber count is the writer's view of a match; a reader (the recorder) may match the writer
        # later and drop what came before, so an orchestrator that records can hold tick 0 with a gate too.
        self._gate_open = not p["start_gate_topic"]
        if not self._gate_open:
            self.create_subscription(Empty, p["start_gate_topic"], self._on_gate, nu.latched_qos())
        core.begin()
        if core.lockstep:
            # Callbacks drive the pump; the timer only serves re-sends and time-outs, and free-running
            # (no inputs to wait for), where it is the only driver.
            free_run = core.builtin is not None and not p["lockstep_wait_for_command"]
            self.timer = self.create_timer(0.001 if free_run else 0.01, core.pump)
        else:
            self.timer = self.create_timer(core.dt_ns * 1e-9, core.realtime_step)

    # The core's state as it runs.
    @property
    def done(self) -> bool:
        return self.core.done

    @property
    def steps(self) -> int:
        return self.core.steps

    @property
    def t_ns(self) -> int:
        return self.core.t_ns

    def base_at(self, t_ns: int):
        return self.core.base_at(t_ns)

    def diagnostics_values(self) -> dict:
        return self.core.diagnostics_values()

    # -- inputs --------------------------------------------------------------------------------------
    def _on_command(self, msg: JointState):
        self.core.on_command(nu.stamp_to_ns(msg.header.stamp), list(msg.name), list(msg.velocity))

    def _on_forward(self, msg):
        self.core.on_forward(msg.data)

    def _on_twist(self, msg):
        self.core.on_twist(nu.stamp_to_ns(msg.header.stamp), msg.header.frame_id, messages.twist_values(msg))

    def _on_trajectory(self, msg):
        self.core.on_trajectory(nu.stamp_to_ns(msg.header.stamp), msg.joint_names, messages.trajectory_points(msg))

    def _on_base(self, msg, kind: str):
        self.core.on_base(nu.stamp_to_ns(msg.header.stamp), kind, messages.base_values(msg, kind))

    def _on_gate(self, _msg):
        self._gate_open = True
        if self.core.lockstep:
            self.core.pump()

    # -- outputs (called by the core) ----------------------------------------------------------------
    def gate_open(self) -> bool:
        return self._gate_open

    def readers_ready(self) -> bool:
        """The start barrier's readers are matched: the joint-state topics' together, and the end-effector pose's
        (the evaluation's, a recorder's topic: with a start barrier at all, it must be matched too, or a recording
        would miss the first ticks); and the start gate, if any, opened."""
        js_readers = sum(pub.get_subscription_count() for pub in (self.pub_js, self.pub_js_ctl, self.pub_batch)
                         if pub is not None)
        return (self._gate_open and js_readers >= self.p["lockstep_min_subscribers"]
                and self.pub_ee.get_subscription_count() >= 1)

    def joint_state(self, stamp_ns: int, q, v, tau, control: bool):
        """A joint-state sample (control: also on the control-rate topic, if set)."""
        m = None
        batch = self._batch
        if batch is not None:
            batch.add(stamp_ns, q, v, tau)
            if control:  # the period's last sample: the batch goes out before the tick's control-rate state
                self._last_batch = batch.take()
                self.pub_batch.publish(self._last_batch)
        if self._js_listened or control:  # (the tick's state also goes to the control-rate topic and re-sends)
            # serialized here (usv_arm_common.cdr): a message object filled and converted cost most of a publish
            m = self._js_encoder.encode(stamp_ns, q, v, tau)
        if self._js_listened:
            self.pub_js.publish(m)
        if m is not None:
            self._last_js = m  # the resend publishes the newest state's bytes
        if control:
            if self.pub_js_ctl is not None:
                self.pub_js_ctl.publish(m)
            if batch is not None:
                self._js_listened = self.pub_js.get_subscription_count() > 0

    def resend(self, t_ns: int):
        """The tick's last joint state and /clock again (a late joiner then answers)."""
        if self._last_batch is not None:
            self.pub_batch.publish(self._last_batch)
        if self._last_js is not None:
            if self._js_listened:
                self.pub_js.publish(self._last_js)
            if self.pub_js_ctl is not None:
                self.pub_js_ctl.publish(self._last_js)
        self.pub_clock.publish(Clock(clock=nu.ns_to_stamp(t_ns)))

    def ee_pose(self, t_ns: int, p, R, q, base):
        messages.fill_pose(self._ee_msg, t_ns, p, R)
        self.pub_ee.publish(self._ee_msg)
        if self.viz is not None:
            self.viz.publish(t_ns, q, base)

    def true_time_constants(self, t_ns: int, tm):
        m = self._tm_msg
        m.header.stamp = nu.ns_to_stamp(t_ns)
        m.position = array.array("d", tm.tobytes())
        self.pub_tm.publish(m)

    def command_timing(self, stamp_ns: int, stamp_wall_s: float, tick_s: float, received_s: float, applied_s: float):
        """Real time: a command's stamp on the wall clock, when its tick went out, when it came, the cycle applying
        it (usv_arm_common.timing.SIM_FIELDS)."""
        if self.pub_timing is not None:
            self.pub_timing.publish(timing_array(stamp_ns, (stamp_wall_s, tick_s, received_s, applied_s), SIM_FIELDS))

    def clock(self, t_ns: int):
        self._clock_msg.clock = nu.ns_to_stamp(t_ns)
        self.pub_clock.publish(self._clock_msg)

    def sensor_sample(self, kind: str, s):
        p = self.p
        if kind == "imu":
            imu = self.core.hull_sensors["imu"]
            msg = messages.imu_msg(s, p["imu_frame"], imu.sig_g, imu.sig_a)
        elif kind == "gnss":
            msg = messages.gnss_msg(s, p["gnss_frame"], p["gnss_datum"])
        elif kind == "heading":
            msg = messages.heading_msg(s, p["heading_frame"])
        else:
            msg = messages.mag_msg(s, p["imu_frame"])
        self.pub_sensor[kind].publish(msg)

    def diagnostics(self, t_ns: int, level: int, message: str, values: dict):
        self.pub_diag.publish(nu.diagnostic_array(t_ns, self.get_name(), "gen3_sim", level, message, values))

    def duration_reached(self):
        """duration_s reached: as a process, exit once the readers have every sample."""
        if self._shutdown_when_done:
            self._wait_for_readers()
            rclpy.try_shutdown(context=self.context)

    def _wait_for_readers(self):
        """Before the process exits: every reader acknowledged every sample (reliable QoS). A lagging recorder can
        lose samples to Fast DDS's shared-memory transport; they are repaired from the writer's history, which
        exists only while this process does. Blocks: only at the end of a run of the process (never in-process)."""
        timeout = Duration(seconds=self.p["final_ack_timeout_s"])
        pubs = [self.pub_js, self.pub_js_ctl, self.pub_batch, self.pub_ee, self.pub_tm, self.pub_clock, self.pub_diag]
        unacked = [p.topic_name for p in pubs if p is not None and not p.wait_for_all_acked(timeout)]
        if unacked:
            self.get_logger().warning(f"exiting with unacknowledged samples on {', '.join(unacked)} after "
                                      f"{self.p['final_ack_timeout_s']} s: a reader may have lost them")


def main(args=None):
    return nu.run_node(lambda: SimNode(shutdown_when_done=True), NODE_NAME, PARAMS, args)


if __name__ == "__main__":
    raise SystemExit(main())
