"""sim_node: the Gen3 on the moving USV deck as a ROS 2 node; the clock master in lockstep.

Only ROS here (parameters, topics, timers, bookkeeping of inputs); the physics is gen3_sim.dynamics.
Protocol: docs/interfaces.md §Lockstep. Nothing blocks in a callback: every input callback and a wall
"pump" timer call :meth:`SimNode._pump`, which advances as many control ticks as the inputs allow (within a
wall budget, so the executor keeps serving callbacks).

Command interfaces (``command_interface``; the robot's side is gen3_sim.command_interfaces): the motion comes from
command_topic's JointState (joint_velocity), or from a forward_command_controller array, a tool-frame twist or a
joint trajectory. In lockstep the JointState stamped t_k stays the tick's token, and tick k also waits for the
interface's message of tick k: a twist or trajectory stamped t_k, or the (unstamped) array equal to the token's
velocities. In real time every message is taken when it arrives, and the joint states are sampled on their own
clock (gen3_sim.sensors.JointStateClock), off the physics grid, with the state interpolated to each stamp.
"""
from __future__ import annotations

import array
import math
import time

import numpy as np
import rclpy
from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from usv_arm_common import node_utils as nu
from usv_arm_common.base_samples import BaseSampleBuffer, BaseState, base_state_from_fields
from usv_arm_common.command_interfaces import INTERFACES, TOOL_FRAME
from usv_arm_common.geodesy import DATUM, enu_to_geodetic, sigma_to_variances
from usv_arm_common.model import (ARMATURE, KORTEX_DRIVER_ACCELERATION_LIMITS, KORTEX_DRIVER_VELOCITY_LIMITS, Q_HOME,
                                  load_gen3_model)
from usv_arm_common.rotations import matrix_quat_xyzw

from .builtin_motion import SinusoidalBaseMotion
from .command_interfaces import TrajectoryFollower, TwistDrive, trajectory_from_points
from .command_path import CommandPath
from .dynamics import ArmOnMovingBase, plant_errors_from_params
from .sensors import encoders_from_params, hull_sensors_from_params, joint_state_clock_from_params

NODE_NAME = "sim_node"
P = nu.Param


def _number(v):
    return None if nu._is_number(v) else "a number"


PARAMS: dict[str, nu.Param] = {
    "mode": P("lockstep", "lockstep: sim waits for each tick's command and base samples (deterministic); "
              "realtime: a wall timer steps the physics, late commands are counted as deadline misses",
              nu.one_of("lockstep", "realtime")),
    "base_motion_source": P("topics", "topics: base motion (the truth) from pose_topic, twist_topic, accel_topic; "
                            "builtin: sinusoids below",
                            nu.one_of("topics", "builtin")),
    "lockstep_wait_for_command": P(True, "in lockstep, wait for the command stamped t_k before integrating "
                                   "(false: free-run without a controller)"),
    "lockstep_resend_s": P(0.2, "wall seconds without progress before the tick's last joint state and /clock "
                           "are re-published (a late joiner then answers)", nu.positive),
    "lockstep_input_timeout_s": P(5.0, "wall seconds to wait for a required input before proceeding without it "
                                  "(counted)", nu.positive),
    "lockstep_min_subscribers": P(0, "tick 0 (both modes) waits until /joint_states and the control-rate topic "
                                  "have this many subscribers together, and the end-effector pose one (0: start "
                                  "at once)", lambda v: None if isinstance(v, int) and v >= 0
                                  else "an integer >= 0"),
    "start_gate_topic": P("", "if set, tick 0 also waits for a message (std_msgs/Empty, transient local) on this "
                          "topic; run_experiment.py sends it once its recorder's subscriptions are matched to the "
                          "sim's publishers ('' = no gate)"),
    "lockstep_startup_timeout_s": P(60.0, "the same wait for tick 0, before any command was heard (the other "
                                    "nodes may still be starting)", nu.positive),
    "initial_joint_positions": P(list(Q_HOME), "q at t = 0 [rad], joint_1..joint_7", nu.each(_number, 7)),
    "physics_dt": P(0.001, "physics step [s] (the Gen3's 1 kHz joint loop)", nu.positive),
    "control_period": P(0.01, "t_c [s]: lockstep tick; a multiple of physics_dt", nu.positive),
    "joint_state_period": P(0.001, "period of /joint_states [s]; a multiple of physics_dt, in lockstep dividing t_c "
                            "(realtime: any multiple, e.g. 0.004 for 250 Hz)", nu.positive),
    # -- the joint states of a real Gen3 under ros2_control (realtime only; lockstep stamps them on its ticks, the
    # sync token); figures and sources: config/worlds/realistic.yaml
    "joint_state_phase_s": P(0.0, "realtime: stamp of the first joint-state sample [s]; a sample between two physics "
                             "steps carries the state interpolated to its stamp", nu.non_negative),
    "joint_state_jitter_s": P(0.0, "realtime: each joint-state stamp jitters uniformly by +- this [s] (drawn with "
                              "noise_seed, its own stream; never out of order)", nu.non_negative),
    "joint_state_drop_probability": P(0.0, "realtime: each joint-state sample is dropped (not published) with this "
                                      "probability (drawn with noise_seed)",
                                      lambda v: None if nu._is_number(v) and 0.0 <= v < 1.0
                                      else "a probability in [0, 1)"),
    "T_m": P([0.05] * 7, "nominal servo time constant per joint at q_home [s] (gain law: dynamics.py)",
             nu.each(nu.positive, 7)),
    "servo_T_i": P(1.0, "slow pole of the servo's integrator [s] (> T_m); it trims steady disturbances",
                   nu.positive),
    "armature": P(list(ARMATURE), "reflected rotor inertia per joint [kg m^2] (model.ARMATURE explains it)",
                  nu.each(nu.non_negative, 7)),
    # -- the plant against the model (PlantErrors, CommandPath); figures and sources: config/worlds/realistic.yaml
    "command_delay_s": P(0.0, "transport delay from a command to the drive [s] (Kortex low-level path)",
                         nu.non_negative),
    "command_jitter_s": P(0.0, "uniform jitter of that delay, +- [s] (<= the delay)", nu.non_negative),
    "command_hold_period_s": P(0.0, "> 0: Kinova's high-level path, the robot takes the newest command every "
                               "period [s] (0.025 for its 40 Hz) and holds it", nu.non_negative),
    "command_hold_phase_s": P(0.0, "first sample instant of that path, and of the twist interface's hold [s]",
                              nu.non_negative),
    "payload_mass": P(0.0, "payload on the flange the model lacks [kg] (the landing plate and mount; the Gen3 "
                      "carries up to 4 kg)", lambda v: None if nu._is_number(v) and 0.0 <= v <= 4.0
                      else "a mass in [0, 4] kg"),
    "payload_com": P([0.0, 0.0, 0.0], "its centre of mass in end_effector_link [m]", nu.each(_number, 3)),
    "payload_radius": P(0.0, "its inertia: a disc of this radius about the tool z axis [m]", nu.non_negative),
    "armature_error": P(0.0, "each joint's armature is the model's times 1 + U(-e, e), drawn with plant_seed",
                        lambda v: None if nu._is_number(v) and 0.0 <= v <= 0.9 else "a fraction in [0, 0.9]"),
    "link_mass_error": P(0.0, "each link's mass and inertia: the model's times 1 + U(-e, e), drawn with plant_seed",
                         lambda v: None if nu._is_number(v) and 0.0 <= v <= 0.5 else "a fraction in [0, 0.5]"),
    "plant_seed": P(0, "seed of the plant's drawn errors (armature, link masses) and of the command jitter"),
    "friction_coulomb": P([0.0] * 7, "Coulomb friction per joint [N m] (the servo does not know it)",
                          nu.each(nu.non_negative, 7)),
    "friction_static": P([0.0] * 7, "static (breakaway) friction per joint [N m]; above Coulomb: a Stribeck "
                         "dip (0 or = Coulomb: none)", nu.each(nu.non_negative, 7)),
    "friction_viscous": P([0.0] * 7, "viscous friction per joint [N m s/rad]", nu.each(nu.non_negative, 7)),
    "friction_stribeck_velocity": P(0.01, "Stribeck velocity [rad/s]", nu.positive),
    "friction_smoothing_velocity": P(0.001, "velocity over which the Coulomb sign is smoothed [rad/s]",
                                     nu.positive),
    "limits_profile": P("urdf", "what the drive enforces on the command: urdf (its velocity limits) or "
                        "kortex_driver (ros2_kortex's joint_limits.yaml: 0.8727 rad/s, 1 / 10 rad/s^2)",
                        nu.one_of("urdf", "kortex_driver")),
    "true_time_constants_period_s": P(0.05, "sim seconds between two computations of the true T_m (it follows "
                                      "the pose; about 1 ms of CPU each)", nu.positive),
    "soft_limit_time": P(0.1, "near a position limit the command is cut to (limit - q)/soft_limit_time [s]",
                         nu.positive),
    "gravity_compensation": P(True, "servo adds the upright, still-base gravity torque (as the real arm)"),
    "command_timeout_s": P(0.1, "sim seconds without a command (of the command_interface) after which the servo "
                           "brings joints to rest", nu.positive),
    # -- the command interface the motion is taken from (gen3_sim.command_interfaces; docs/interfaces.md)
    "command_interface": P("joint_velocity", "joint_velocity: from command_topic; forward_velocity, twist, "
                           "joint_trajectory: from that interface's topic below (command_topic's JointState stays "
                           "lockstep's token)", nu.one_of(*INTERFACES)),
    "forward_command_topic": P("/forward_velocity_controller/commands", "forward_velocity input "
                               "(std_msgs/Float64MultiArray: 7 joint velocities [rad/s], joint_1..joint_7)"),
    "twist_command_topic": P("/twist_controller/commands", "twist input (geometry_msgs/TwistStamped: velocity of "
                             "the end_effector_link origin [m/s] and angular velocity [rad/s], in end_effector_link "
                             "axes, relative to base_link; frame_id end_effector_link or '')"),
    "trajectory_command_topic": P("/joint_trajectory_controller/joint_trajectory", "joint_trajectory input "
                                  "(trajectory_msgs/JointTrajectory: all 7 joints, positions and velocities; "
                                  "header.stamp = start, 0 = on arrival)"),
    "twist_rate_hz": P(40.0, "twist: the robot takes the newest twist at this rate and holds it [Hz] (Kinova's "
                       "high-level API: about 40 Hz)", nu.positive),
    "twist_damping": P(0.01, "twist: lambda of the robot's conversion u = J^T (J J^T + lambda^2 I)^-1 xdot (a "
                       "model: Kinova does not publish its own)", nu.positive),
    "trajectory_position_gain": P(5.0, "joint_trajectory: K_p [1/s] of the drive's command qdot_d + K_p (q_d - q) "
                                  "(a modelling choice, 1/(4 T_m): critically damped with the 50 ms lag; Kinova "
                                  "does not publish its position loop)", nu.positive),
    "base_offset_xyz": P([0.0, 0.0, 0.3], "base_link position in usv [m]", nu.each(_number, 3)),
    "base_offset_rpy": P([0.0, 0.0, 0.0], "base_link roll, pitch, yaw in usv [rad]", nu.each(_number, 3)),
    "base_stale_s": P(0.2, "sim seconds past the newest base sample after which the base is held still (flagged)",
                      nu.positive),
    "builtin_amplitudes": P([0.0, 0.0, 0.05, 0.03, 0.02, 0.0], "builtin motion amplitude of x, y, z [m], "
                            "roll, pitch, yaw [rad]", nu.each(nu.non_negative, 6)),
    "builtin_periods": P([8.0, 8.0, 5.0, 6.0, 7.0, 10.0], "builtin motion periods [s]", nu.each(nu.positive, 6)),
    "builtin_phases": P([0.0] * 6, "builtin motion phases [rad]", nu.each(_number, 6)),
    "noise_position_std": P(0.0, "joint position measurement noise std [rad]", nu.non_negative),
    "noise_velocity_std": P(0.0, "joint velocity measurement noise std [rad/s]", nu.non_negative),
    "noise_seed": P(0, "seed of the measurement noise (encoders and hull sensors)"),
    "encoder_resolution_rad": P(0.0, "joint encoders: the reported position is quantised to this [rad] (0 = exact)",
                                nu.non_negative),
    "encoder_velocity_source": P("exact", "joint encoders: the reported velocity is the exact one (+ noise) or "
                                 "the 'difference' of consecutive quantised positions over joint_state_period "
                                 "(+ noise)", nu.one_of("exact", "difference")),
    # -- hull sensors (gen3_sim.sensors); figures and sources: config/worlds/realistic.yaml ------------------
    "imu_enabled": P(False, "simulate the hull IMU and publish sensor_msgs/Imu on imu_topic"),
    "imu_topic": P("/usv/imu", "hull IMU output (sensor_msgs/Imu: rates and specific force, no orientation)"),
    "imu_frame": P("imu_link", "frame_id of the IMU messages (axes of usv, at imu_lever_arm)"),
    "imu_rate_hz": P(100.0, "IMU output rate [Hz]", nu.positive),
    "imu_latency_s": P(0.0, "IMU latency: a sample measured at m is stamped and published at m + latency [s]",
                       nu.non_negative),
    "imu_phase_s": P(0.0, "measurement time of the first IMU sample [s] (off the control grid if not a multiple "
                     "of t_c)", nu.non_negative),
    "imu_lever_arm": P([0.0, 0.0, 0.0], "IMU position in usv [m]", nu.each(_number, 3)),
    "imu_gyro_noise_density": P(0.0, "gyro white noise [rad/s/sqrt(Hz)]", nu.non_negative),
    "imu_gyro_bias_random_walk": P(0.0, "gyro bias random walk [rad/s/sqrt(s)]", nu.non_negative),
    "imu_gyro_turn_on_bias": P(0.0, "gyro turn-on bias sigma [rad/s], drawn once per axis", nu.non_negative),
    "imu_gyro_scale_factor": P(0.0, "gyro scale-factor error sigma [-], drawn once per axis", nu.non_negative),
    "imu_accel_noise_density": P(0.0, "accelerometer white noise [m/s^2/sqrt(Hz)]", nu.non_negative),
    "imu_accel_bias_random_walk": P(0.0, "accelerometer bias random walk [m/s^2/sqrt(s)]", nu.non_negative),
    "imu_accel_turn_on_bias": P(0.0, "accelerometer turn-on bias sigma [m/s^2]", nu.non_negative),
    "imu_accel_scale_factor": P(0.0, "accelerometer scale-factor error sigma [-]", nu.non_negative),
    "gnss_enabled": P(False, "simulate the RTK GNSS receiver and publish sensor_msgs/NavSatFix on gnss_topic"),
    "gnss_topic": P("/usv/gnss", "GNSS output (sensor_msgs/NavSatFix of the antenna; status -1 = no fix)"),
    "gnss_frame": P("gnss_antenna", "frame_id of the GNSS messages"),
    "gnss_rate_hz": P(10.0, "GNSS output rate [Hz] (no-fix epochs included)", nu.positive),
    "gnss_latency_s": P(0.0, "GNSS latency: a fix measured at m is stamped and published at m + latency [s]",
                        nu.non_negative),
    "gnss_phase_s": P(0.0, "measurement time of the first GNSS epoch [s]", nu.non_negative),
    "gnss_lever_arm": P([0.0, 0.0, 0.0], "antenna position in usv [m]", nu.each(_number, 3)),
    "gnss_sigma_horizontal": P(0.0, "GNSS position noise sigma, east and north [m]", nu.non_negative),
    "gnss_sigma_vertical": P(0.0, "GNSS position noise sigma, up [m]", nu.non_negative),
    "gnss_dropouts_s": P([0.0, 0.0], "GNSS outages as [start, end, start, end, ...] of sim time [s] (no fix "
                         "inside; [0, 0] = none)", lambda v: None if len(v) % 2 == 0 and all(
                             nu._is_number(x) and x >= 0 for x in v) and all(
                             v[i] <= v[i + 1] for i in range(0, len(v), 2)) else "pairs of times start <= end >= 0"),
    "gnss_datum": P(list(DATUM), "geodetic origin of world (latitude, longitude [deg], ellipsoidal height [m]); "
                    "world x = east, y = north, z = up there", nu.each(_number, 3)),
    "duration_s": P(0.0, "stop and exit 0 at this sim time [s]; 0 = run forever", nu.non_negative),
    "final_ack_timeout_s": P(10.0, "at duration_s, wall seconds to wait until every reader acknowledged every "
                                   "message before exiting (a reader that lagged gets its lost samples re-sent "
                                   "only with a reliability heartbeat, seconds later)", nu.non_negative),
    "visualization": P(False, "publish the live view for Foxglove / RViz: /robot_description, /viz/markers and, "
                              "where tf2_msgs is installed, /tf and /tf_static (viz_publisher.py)"),
    "visualization_rate_hz": P(20.0, "rate of the live view's /tf and markers [Hz]", nu.positive),
    "diagnostics_period_s": P(1.0, "sim seconds between /diagnostics", nu.positive),
    "log_throttle_s": P(2.0, "minimum wall seconds between two warnings of the same kind", nu.positive),
    "pose_topic": P("/usv/truth/pose", "the vessel's true pose (PoseStamped, world): the simulation's ground "
                    "truth, from the player"),
    "twist_topic": P("/usv/truth/twist", "the vessel's true body velocity (TwistStamped, usv)"),
    "accel_topic": P("/usv/truth/accel", "the vessel's true body acceleration (AccelStamped, usv)"),
    "command_topic": P("/arm/joint_velocity_command", "joint velocity command input (JointState name+velocity)"),
    "joint_states_topic": P("/joint_states", "joint states output"),
    "control_joint_states_topic": P("", "if set, the joint state of each control tick is also published here (a "
                                        "100 Hz stream for the controllers; realtime: every round(t_c / "
                                        "joint_state_period)-th published sample; '' = none)"),
    "ee_pose_topic": P("/arm/end_effector_pose", "true end-effector pose in world output"),
    "true_time_constants_topic": P("/gen3_sim/true_time_constants", "true T_m output (JointState, frame 'T_m')"),
    "diagnostics_topic": P("/diagnostics", "diagnostics output"),
    "clock_topic": P("/clock", "sim clock output"),
}


def _finite(*xs) -> bool:
    return all(math.isfinite(x) for x in xs)


class SimNode(Node):
    """The sim as a node. ``overrides``: {param: value} (for tests and scripts; YAML/CLI work as usual)."""

    def __init__(self, overrides: dict | None = None, node_name: str = NODE_NAME, shutdown_when_done: bool = False,
                 context=None):
        params = [Parameter(k, value=v) for k, v in (overrides or {}).items()]
        super().__init__(node_name, parameter_overrides=params, context=context)
        self.p = p = nu.declare(self, PARAMS)
        self.exit_code = 0
        self.done = False
        self._shutdown_when_done = shutdown_when_done
        self.model = load_gen3_model()
        self.names = list(self.model.joint_names)
        self.dt_ns = round(p["physics_dt"] * 1e9)
        self.tc_ns = round(p["control_period"] * 1e9)
        self.js_ns = round(p["joint_state_period"] * 1e9)
        self.cmd_timeout_ns = round(p["command_timeout_s"] * 1e9)
        self.lockstep = p["mode"] == "lockstep"
        if self.tc_ns % self.dt_ns or self.js_ns % self.dt_ns or (self.lockstep and self.tc_ns % self.js_ns):
            raise nu.ParameterError(
                f"node '{node_name}': control_period ({p['control_period']}) and joint_state_period "
                f"({p['joint_state_period']}) must be multiples of physics_dt ({p['physics_dt']}), and in lockstep "
                f"control_period a multiple of joint_state_period")
        try:
            plant = plant_errors_from_params(p)
            kortex = p["limits_profile"] == "kortex_driver"
            self.arm = ArmOnMovingBase(
                self.model, q0=p["initial_joint_positions"], dt=self.dt_ns * 1e-9,
                base_offset_xyz=p["base_offset_xyz"], base_offset_rpy=p["base_offset_rpy"], T_m=p["T_m"],
                T_i=p["servo_T_i"], armature=p["armature"], soft_limit_time=p["soft_limit_time"],
                gravity_compensation=p["gravity_compensation"], plant=plant,
                velocity_limits=KORTEX_DRIVER_VELOCITY_LIMITS if kortex else None,
                acceleration_limits=KORTEX_DRIVER_ACCELERATION_LIMITS if kortex else None)
            self.path = CommandPath(p["command_delay_s"], p["command_jitter_s"], p["command_hold_period_s"],
                                    p["command_hold_phase_s"], step_ns=self.dt_ns, seed=p["plant_seed"])
            self.encoders = encoders_from_params(p, len(self.names))
            # Real time: the joint states on their own clock, off the physics grid (lockstep: on the grid, below).
            self.js_clock = None if self.lockstep else joint_state_clock_from_params(p)
            self.iface = p["command_interface"]
            self.twist_drive = self.follower = None
            if self.iface == "twist":
                self.twist_drive = TwistDrive(self.model, CommandPath(
                    p["command_delay_s"], p["command_jitter_s"], 1.0 / p["twist_rate_hz"], p["command_hold_phase_s"],
                    step_ns=self.dt_ns, seed=p["plant_seed"]), p["twist_damping"])
            elif self.iface == "joint_trajectory":
                # JTC on the host sends positions over the low-level path: its delay, no high-level hold.
                self.follower = TrajectoryFollower(CommandPath(p["command_delay_s"], p["command_jitter_s"],
                                                               step_ns=self.dt_ns, seed=p["plant_seed"]),
                                                   p["trajectory_position_gain"])
            self.hull_sensors = hull_sensors_from_params(p)
        except ValueError as e:
            raise nu.ParameterError(f"node '{node_name}': {e}") from None
        self.builtin = None
        if p["base_motion_source"] == "builtin":
            self.builtin = SinusoidalBaseMotion(p["builtin_amplitudes"], p["builtin_periods"], p["builtin_phases"])
        self.t_ns = 0  # sim time of the physics state
        self.steps = 0
        # Commands
        self.cmd_buf: dict[int, np.ndarray] = {}
        self.cmd = np.zeros(7)
        self.cmd_time_ns = None  # sim time the current command took effect
        self.last_cmd_stamp = -1
        # The interface's messages (lockstep: by stamp, taken at their tick; forward arrays carry no stamp: queued
        # and matched to the tick's JointState command, whose velocities as sent (URDF order) cmd_sent keeps).
        self.iface_buf: dict[int, object] = {}
        self.fwd_queue: list[np.ndarray] = []
        self.cmd_sent: dict[int, np.ndarray] = {}
        self.last_iface_stamp = -1
        # Real-time joint states: every n-th published sample also goes to the control-rate topic.
        self._ctl_every = max(1, round(self.tc_ns / self.js_ns))
        self._js_published = 0
        # Base samples (complete pose+twist+accel triples)
        self.base = BaseSampleBuffer(round(p["base_stale_s"] * 1e9))  # the truth, interpolated (base_samples)
        self.base_partial: dict[int, dict] = {}
        self.c = {k: 0 for k in (
            "commands_received", "commands_rejected", "commands_clamped", "commands_late_ignored",
            "deadline_misses", "lockstep_waits", "lockstep_timeouts", "resends", "base_samples",
            "base_samples_skipped", "stale_base_steps", "command_timeout_steps", "torque_saturation_steps",
            "velocity_limit_steps", "position_limit_steps", "hard_stop_steps", "imu_samples", "gnss_samples",
            "base_waits", "base_wait_timeouts", "realtime_slips", "forward_commands_received", "forward_commands_rejected",
            "forward_commands_unmatched", "twist_commands_received", "twist_commands_rejected",
            "trajectories_received", "trajectories_rejected", "interface_late_ignored", "interface_waits",
            "interface_wait_timeouts", "joint_state_samples_dropped")}
        self.stale_base = False
        self.command_timeout_active = False
        from collections import deque

        self._latency_ms = deque(maxlen=10000)
        self._warn_t: dict[str, float] = {}
        self._next_diag_ns = 0
        self._next_tm_ns = 0
        self._true_tm = None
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
        self.pub_ee = self.create_publisher(PoseStamped, p["ee_pose_topic"], eval_qos)
        self.pub_tm = self.create_publisher(JointState, p["true_time_constants_topic"], eval_qos)
        self.pub_diag = self.create_publisher(nu_diag_type(), p["diagnostics_topic"], qos)
        self.pub_clock = self.create_publisher(Clock, p["clock_topic"], qos)
        self.viz = None
        if p["visualization"]:
            from .viz_publisher import LiveVisualization

            self.viz = LiveVisualization(self, self.model, p["base_offset_xyz"], p["base_offset_rpy"],
                                         p["payload_radius"] or 0.15, p["visualization_rate_hz"])
        self.create_subscription(JointState, p["command_topic"], self._on_command, qos)
        if self.iface == "forward_velocity":
            from std_msgs.msg import Float64MultiArray

            self.create_subscription(Float64MultiArray, p["forward_command_topic"], self._on_forward, qos)
        elif self.iface == "twist":
            self.create_subscription(TwistStamped, p["twist_command_topic"], self._on_twist, qos)
        elif self.iface == "joint_trajectory":
            from trajectory_msgs.msg import JointTrajectory

            self.create_subscription(JointTrajectory, p["trajectory_command_topic"], self._on_trajectory, qos)
        # Hull sensors: measured from the truth as soon as the truth covers their sample time. In lockstep they are
        # published at once, ahead of the sim clock (each stamped with its release time, so a consumer that uses
        # only what is stamped <= its tick is still causal, and can tell when it has everything up to it); in real
        # time each is published when the clock reaches its stamp.
        self._sensor_queue: list[tuple[int, int, str, object]] = []
        self._sensor_order = 0
        self.pub_sensor = {}
        if self.hull_sensors:
            from sensor_msgs.msg import Imu, NavSatFix

            # Transient local, like the evaluation's topics: sent ahead of the clock, a sample that went out before
            # the estimator's side of the match completed would otherwise be lost to it.
            if "imu" in self.hull_sensors:
                self.pub_sensor["imu"] = self.create_publisher(Imu, p["imu_topic"], eval_qos)
            if "gnss" in self.hull_sensors:
                self.pub_sensor["gnss"] = self.create_publisher(NavSatFix, p["gnss_topic"], eval_qos)
            self._Imu, self._NavSatFix = Imu, NavSatFix
        if self.builtin is None:
            self.create_subscription(PoseStamped, p["pose_topic"], lambda m: self._on_base(m, "pose"), qos)
            self.create_subscription(TwistStamped, p["twist_topic"], lambda m: self._on_base(m, "twist"), qos)
            self.create_subscription(AccelStamped, p["accel_topic"], lambda m: self._on_base(m, "accel"), qos)
        self._last_js = None
        self._ee_pending = False  # tick 0's end-effector pose waits for the base (_publish_tick)
        # Output messages, built once and refilled each step/tick (see _publish_js).
        self._js_msg = JointState()
        self._js_msg.name = self.names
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
            from std_msgs.msg import Empty

            self.create_subscription(Empty, p["start_gate_topic"], self._on_gate, nu.latched_qos())
        self._started = not p["lockstep_min_subscribers"] > 0 and self._gate_open  # holds in both modes
        if self._started:
            self._publish_tick(initial=True)
        self._wall_progress = time.monotonic()
        self._wall_resend = self._wall_progress
        self._waited = self._waited_base = self._waited_iface = False
        self._absent = {"cmd": False, "base": False, "iface": False}  # inputs given up on after a lockstep timeout
        if self.lockstep:
            # Callbacks drive the pump; the timer only serves re-sends and time-outs, and free-running
            # (no inputs to wait for), where it is the only driver.
            free_run = self.builtin is not None and not p["lockstep_wait_for_command"]
            self.timer = self.create_timer(0.001 if free_run else 0.01, self._pump)
        else:
            self._rt_wall0 = None
            self.timer = self.create_timer(self.dt_ns * 1e-9, self._realtime_step)


    # -- hull sensors --------------------------------------------------------------------------------
    def _sense_ahead(self):
        """Measure every hull-sensor sample whose measurement time the truth now covers (in time order)."""
        newest = self.base.newest_ns
        for kind, sensor in self.hull_sensors.items():
            while sensor.next_measured_ns() <= newest:
                sample = sensor.sample(self._truth_at(sensor.next_measured_ns())[0])
                self._sensor_order += 1
                self._sensor_queue.append((sample.stamp_ns, self._sensor_order, kind, sample))
        self._sensor_queue.sort()
        if self.lockstep:
            self._publish_sensors(None)

    def _publish_sensors(self, until_ns: int | None):
        """Publish the queued sensor samples stamped <= until_ns (all of them if None), in stamp order."""
        q = self._sensor_queue
        n = 0
        while n < len(q) and (until_ns is None or q[n][0] <= until_ns):
            _, _, kind, s = q[n]
            self.pub_sensor[kind].publish(self._imu_msg(s) if kind == "imu" else self._gnss_msg(s))
            self.c[f"{kind}_samples"] += 1
            n += 1
        del q[:n]

    def _imu_msg(self, s):
        m = self._Imu()
        m.header.stamp = nu.ns_to_stamp(s.stamp_ns)
        m.header.frame_id = self.p["imu_frame"]
        m.orientation_covariance[0] = -1.0  # a raw IMU: no orientation (sensor_msgs/Imu's convention)
        m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z = (float(x) for x in s.gyro)
        m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z = (float(x) for x in s.accel)
        imu = self.hull_sensors["imu"]
        for i in range(3):
            m.angular_velocity_covariance[4 * i] = imu.sig_g ** 2
            m.linear_acceleration_covariance[4 * i] = imu.sig_a ** 2
        return m

    def _gnss_msg(self, s):
        m = self._NavSatFix()
        m.header.stamp = nu.ns_to_stamp(s.stamp_ns)
        m.header.frame_id = self.p["gnss_frame"]
        m.status.service = 1  # GPS
        if s.fix:
            m.status.status = 2  # STATUS_GBAS_FIX: ground-based augmentation, i.e. RTK
            m.latitude, m.longitude, m.altitude = enu_to_geodetic(s.position, self.p["gnss_datum"])
        else:
            m.status.status = -1  # STATUS_NO_FIX: the receiver still reports the epoch
            m.latitude = m.longitude = m.altitude = float("nan")
        for i, var in enumerate(sigma_to_variances(s.sigma)):
            m.position_covariance[4 * i] = var
        m.position_covariance_type = 2  # COVARIANCE_TYPE_DIAGONAL_KNOWN
        return m

    # -- warnings ------------------------------------------------------------------------------------
    def _warn(self, kind: str, text: str):
        now = time.monotonic()
        if now - self._warn_t.get(kind, -1e9) >= self.p["log_throttle_s"]:
            self._warn_t[kind] = now
            self.get_logger().warning(text)

    # -- inputs --------------------------------------------------------------------------------------
    def _on_command(self, msg: JointState):
        try:
            self._command(msg)
        except Exception as e:  # never crash on a message
            self.c["commands_rejected"] += 1
            self._warn("cmd", f"command rejected: {e}")
        self._pump()

    def _command(self, msg: JointState):
        self.c["commands_received"] += 1
        stamp = nu.stamp_to_ns(msg.header.stamp)
        names, vel = list(msg.name), list(msg.velocity)

        def reject(why):
            self.c["commands_rejected"] += 1
            self._warn("cmd", f"command stamped {stamp * 1e-9:.3f}s rejected: {why}")

        if len(vel) != len(names):
            return reject(f"{len(names)} names but {len(vel)} velocities")
        if len(set(names)) != len(names):
            return reject("duplicate joint names")
        unknown = [n for n in names if n not in self.names]
        if unknown:
            return reject(f"unknown joints {unknown}; expected {self.names}")
        missing = [n for n in self.names if n not in names]
        if missing:
            return reject(f"missing joints {missing}")
        v = np.array([vel[names.index(n)] for n in self.names], dtype=float)
        if not np.all(np.isfinite(v)):
            return reject("NaN or infinite velocity")
        if stamp < self.last_cmd_stamp:
            return reject(f"stamp goes backwards (last {self.last_cmd_stamp * 1e-9:.3f}s)")
        if stamp == self.last_cmd_stamp:
            return  # duplicate (a resend answered twice): ignore quietly
        self.last_cmd_stamp = stamp
        self._absent["cmd"] = False
        sent = v
        if self.iface == "joint_velocity":  # the drive's clamp acts on the motion's source (counted once)
            v = self._clamped(v)
        if self.lockstep:
            if stamp < self.t_ns:
                self.c["commands_late_ignored"] += 1
                self._warn("late", f"command stamped {stamp * 1e-9:.3f}s arrived after the sim passed it")
                return
            self.cmd_buf[stamp] = v
            if self.iface == "forward_velocity":
                self.cmd_sent[stamp] = sent  # the token a forward array of this tick must equal
        else:
            if self.t_ns > stamp + self.tc_ns:
                self.c["deadline_misses"] += 1
            self._latency_ms.append((self.t_ns - stamp) * 1e-6)  # the command's age on arrival, in sim time
            self.cmd = v
            self.cmd_time_ns = self.t_ns
            if self.iface == "joint_velocity":  # otherwise the motion comes from the interface's message
                self.path.submit(self.t_ns, v)

    def _clamped(self, v: np.ndarray) -> np.ndarray:
        lim = self.arm.vel_lim
        if np.any(np.abs(v) > lim):
            self.c["commands_clamped"] += 1
            self._warn("clamp", "command beyond the joint velocity limits: clamped")
            v = np.clip(v, -lim, lim)
        return v

    # The interfaces' messages: each rejection is one throttled warning and a count, never an exception.
    def _on_forward(self, msg):
        self.c["forward_commands_received"] += 1
        try:
            data = list(msg.data)
            v = np.array(data, dtype=float)
            if v.shape != (len(self.names),):
                self._reject_iface("forward", f"{len(data)} values; expected {len(self.names)} joint velocities "
                                   f"[rad/s] in the order {self.names}")
            elif not np.all(np.isfinite(v)):
                self._reject_iface("forward", "NaN or infinite velocity")
            else:
                self._absent["iface"] = False  # heard again: later ticks wait for theirs
                if self.lockstep:
                    self.fwd_queue.append(v)
                    if len(self.fwd_queue) > 1000:  # bounded: only unmatched ones pile up
                        del self.fwd_queue[0]
                        self.c["forward_commands_unmatched"] += 1
                else:
                    self.path.submit(self.t_ns, self._clamped(v))
        except Exception as e:  # never crash on a message
            self._reject_iface("forward", str(e))
        self._pump()

    def _on_twist(self, msg):
        self.c["twist_commands_received"] += 1
        try:
            stamp = nu.stamp_to_ns(msg.header.stamp)
            frame = msg.header.frame_id
            lin, ang = msg.twist.linear, msg.twist.angular
            tw = np.array([lin.x, lin.y, lin.z, ang.x, ang.y, ang.z], dtype=float)
            if frame not in ("", TOOL_FRAME):
                self._reject_iface("twist", f"frame_id '{frame}': the twist is taken in the tool frame "
                                   f"'{TOOL_FRAME}' (or '')")
            elif not np.all(np.isfinite(tw)):
                self._reject_iface("twist", "NaN or infinite velocity")
            else:
                self._interface_message(stamp, tw, "twist", self.twist_drive)
        except Exception as e:  # never crash on a message
            self._reject_iface("twist", str(e))
        self._pump()

    def _on_trajectory(self, msg):
        self.c["trajectories_received"] += 1
        try:
            stamp = nu.stamp_to_ns(msg.header.stamp)
            points = [(pt.positions, pt.velocities, nu.stamp_to_ns(pt.time_from_start)) for pt in msg.points]
            if not points and len(msg.joint_names):
                # An empty trajectory stops the arm where it is (joint_trajectory_controller's topic interface):
                # a one-point trajectory at the present positions, at rest.
                q_now = self.arm.q.copy()
                order = {n: i for i, n in enumerate(self.names)}
                names = [n for n in msg.joint_names if n in order]
                points = [([float(q_now[order[n]]) for n in names], [0.0] * len(names), 0)]
            try:
                tr = trajectory_from_points(msg.joint_names, points, self.names, start_ns=stamp)
            except ValueError as e:
                self._reject_iface("trajectory", str(e))
            else:
                self._interface_message(stamp, tr, "trajectory", self.follower)
        except Exception as e:  # never crash on a message
            self._reject_iface("trajectory", str(e))
        self._pump()

    def _interface_message(self, stamp: int, content, kind: str, robot):
        """A valid twist or trajectory: lockstep buffers it by stamp for its tick, real time hands it over now."""
        self._absent["iface"] = False  # heard again (even late): later ticks wait for theirs
        if not self.lockstep:
            robot.submit(self.t_ns, content)
            return
        if stamp < self.last_iface_stamp:
            return self._reject_iface(kind, f"stamp {stamp * 1e-9:.3f}s goes backwards (last "
                                      f"{self.last_iface_stamp * 1e-9:.3f}s)")
        if stamp == self.last_iface_stamp:
            return  # duplicate (a resend answered twice): ignore quietly
        self.last_iface_stamp = stamp
        if stamp < self.t_ns:
            self.c["interface_late_ignored"] += 1
            self._warn("late", f"{kind} stamped {stamp * 1e-9:.3f}s arrived after the sim passed it")
            return
        self.iface_buf[stamp] = content

    def _reject_iface(self, kind: str, why: str):
        self.c[("trajectories" if kind == "trajectory" else f"{kind}_commands") + "_rejected"] += 1
        self._warn(kind, f"{kind} command rejected: {why}")

    def _on_base(self, msg, kind: str):
        try:
            stamp = nu.stamp_to_ns(msg.header.stamp)
            if kind == "pose":
                o, q = msg.pose.position, msg.pose.orientation
                vals = (o.x, o.y, o.z, q.x, q.y, q.z, q.w)
            else:
                a = msg.twist if kind == "twist" else msg.accel
                vals = (a.linear.x, a.linear.y, a.linear.z, a.angular.x, a.angular.y, a.angular.z)
            if not _finite(*vals) or (kind == "pose" and sum(x * x for x in vals[3:]) < 1e-12):
                self.c["base_samples_skipped"] += 1
                self._warn("base", f"base {kind} sample at {stamp * 1e-9:.3f}s skipped: NaN/inf or zero quaternion")
                return
            if self.base.t and stamp <= self.base.t[-1]:
                self.c["base_samples_skipped"] += 1
                self._warn("base", f"base {kind} sample at {stamp * 1e-9:.3f}s skipped: stamp not after the newest "
                           f"({self.base.t[-1] * 1e-9:.3f}s)")
                return
            part = self.base_partial.setdefault(stamp, {})
            part[kind] = vals
            if len(part) == 3:
                del self.base_partial[stamp]
                for s in [s for s in self.base_partial if s < stamp]:  # incomplete older triples: drop
                    del self.base_partial[s]
                    self.c["base_samples_skipped"] += 1
                self._add_base(stamp, part)
        except Exception as e:  # never crash on a message
            self.c["base_samples_skipped"] += 1
            self._warn("base", f"base sample skipped: {e}")
        self._pump()

    def _add_base(self, stamp, part):
        self.base.add(stamp, base_state_from_fields(part["pose"], part["twist"], part["accel"]))
        self.c["base_samples"] += 1
        self._absent["base"] = False
        if self.hull_sensors:
            self._sense_ahead()
        # Keep ~2 s behind the sim: enough to interpolate, bounded memory.
        self.base.forget_before(self.t_ns - 2_000_000_000)

    def base_at(self, t_ns: int) -> BaseState:
        """Base motion at sim time t: builtin, or interpolated between samples (held still when stale)."""
        if self.builtin is not None:
            self.stale_base = False
            return self.builtin.state(t_ns * 1e-9)
        state, self.stale_base = self._truth_at(t_ns)
        return state

    def _truth_at(self, t_ns: int) -> tuple[BaseState, bool]:
        """(the base motion at t from the truth samples, whether it is stale), without side effects."""
        return self.base.at(t_ns)

    # -- lockstep ------------------------------------------------------------------------------------
    def _ready(self) -> tuple[bool, bool, bool]:
        """(command ready, the interface's message ready, base ready) for integrating from t_k to t_{k+1}."""
        wait = self.p["lockstep_wait_for_command"]
        cmd_ok = (not wait) or self._absent["cmd"] or (self.t_ns in self.cmd_buf)
        base_ok = (self.builtin is not None or self._absent["base"]
                   or (bool(self.base.t) and self.base.t[-1] >= self.t_ns + self.tc_ns))
        return cmd_ok, self._interface_ready(wait), base_ok

    def _interface_ready(self, wait: bool) -> bool:
        """The tick's message of the command interface is in: stamped t_k, or (a forward array, unstamped) equal to
        the velocities of the JointState command stamped t_k, the token that identifies it."""
        if self.iface == "joint_velocity" or not wait or self._absent["iface"]:
            return True
        if self.iface != "forward_velocity":
            return self.t_ns in self.iface_buf
        sent = self.cmd_sent.get(self.t_ns)
        if sent is None:  # no token to match yet: the command's own wait covers it (or it was given up on)
            return self._absent["cmd"]
        return any(np.array_equal(a, sent) for a in self.fwd_queue)

    def _take_interface(self):
        """Hand tick k's message of the command interface (if any) to the robot's side, at t_k."""
        t = self.t_ns
        if self.iface == "forward_velocity":
            sent = self.cmd_sent.pop(t, None)
            for s in [s for s in self.cmd_sent if s < t]:
                del self.cmd_sent[s]
            q = self.fwd_queue
            i = next((i for i, a in enumerate(q) if np.array_equal(a, sent)), None) if sent is not None else None
            if i is not None:  # those ahead of the tick's own array match no token: a resend's duplicates
                self.c["forward_commands_unmatched"] += i
            elif q:
                i = len(q) - 1  # not gated: the newest one, as it would be taken on arrival
            else:
                return
            v = q[i]
            del q[:i + 1]
            self.path.submit(t, self._clamped(v))
            return
        msg = self.iface_buf.pop(t, None)
        for s in [s for s in self.iface_buf if s < t]:
            del self.iface_buf[s]
        if msg is None:
            return
        if self.iface == "twist":
            self.twist_drive.submit(t, msg)
        else:
            self.follower.submit(t, msg)

    def _pump(self):
        if not self.lockstep or self.done:
            return
        if not self._start_when_matched():
            return
        budget_end = time.monotonic() + 0.02
        while not self.done:
            cmd_ok, iface_ok, base_ok = self._ready()
            now = time.monotonic()
            if not (cmd_ok and iface_ok and base_ok):
                if not self._waited:
                    self._waited = True
                    self.c["lockstep_waits"] += 1
                if cmd_ok and not base_ok and not self._waited_base:
                    self._waited_base = True  # the command is in but the base motion is not (once per tick)
                    self.c["base_waits"] += 1
                if cmd_ok and not iface_ok and not self._waited_iface:
                    self._waited_iface = True  # the JointState token is in but the interface's message is not
                    self.c["interface_waits"] += 1
                # Before the first command the other processes may still be importing (seconds on a busy
                # machine): tick 0 waits the longer start-up timeout, so start-up never changes a result.
                limit = (self.p["lockstep_startup_timeout_s"] if self.cmd_time_ns is None
                         else self.p["lockstep_input_timeout_s"])
                if now - self._wall_progress >= limit:
                    self.c["lockstep_timeouts"] += 1
                    self.c["base_wait_timeouts"] += not base_ok
                    self.c["interface_wait_timeouts"] += not iface_ok
                    what = (("command" if not cmd_ok else "") + (f" {self.iface} message" if not iface_ok else "")
                            + (" base motion" if not base_ok else ""))
                    # Declared absent until it is heard again: later ticks do not wait the timeout each.
                    self._absent["cmd"] |= not cmd_ok
                    self._absent["iface"] |= not iface_ok
                    self._absent["base"] |= not base_ok
                    self._warn("timeout", f"lockstep: no {what.strip()} for tick {self.t_ns * 1e-9:.3f}s after "
                               f"{limit}s wall; proceeding without it")
                elif now - self._wall_resend >= self.p["lockstep_resend_s"]:
                    self._wall_resend = now
                    self.c["resends"] += 1
                    if self._last_js is not None:
                        self.pub_js.publish(self._last_js)
                        if self.pub_js_ctl is not None:
                            self.pub_js_ctl.publish(self._last_js)
                    self.pub_clock.publish(Clock(clock=nu.ns_to_stamp(self.t_ns)))
                    return
                else:
                    return
            cmd = self.cmd_buf.pop(self.t_ns, None)
            for s in [s for s in self.cmd_buf if s < self.t_ns]:
                del self.cmd_buf[s]
            if cmd is not None:
                self.cmd = cmd
                self.cmd_time_ns = self.t_ns
                if self.iface == "joint_velocity":
                    self.path.submit(self.t_ns, cmd)
            if self.iface != "joint_velocity":
                self._take_interface()
            self._flush_initial_ee()
            self.advance_tick()
            self._waited = self._waited_base = self._waited_iface = False
            self._wall_progress = self._wall_resend = time.monotonic()
            if time.monotonic() > budget_end:
                return

    def _on_gate(self, _msg):
        self._gate_open = True
        if self.lockstep:
            self._pump()

    def _start_when_matched(self) -> bool:
        """The start-up barrier (both modes): True once tick 0 went out, which it does when the readers are there
        (and the start gate, if any, opened)."""
        if self._started:
            return True
        # The end-effector pose is the evaluation's (a recorder's) topic: with a start barrier at all, it
        # must be matched too, or a recording would miss the first ticks.
        js_readers = self.pub_js.get_subscription_count() + (
            self.pub_js_ctl.get_subscription_count() if self.pub_js_ctl is not None else 0)
        if (not self._gate_open or js_readers < self.p["lockstep_min_subscribers"]
                or self.pub_ee.get_subscription_count() < 1):
            self._wall_progress = self._wall_resend = time.monotonic()
            return False
        self._started = True
        self._publish_tick(initial=True)
        return False  # tick 0 is out; the next call integrates

    # -- physics and outputs -------------------------------------------------------------------------
    def advance_tick(self):
        """Integrate one control period with the current command, publishing the joint states on the way."""
        for _ in range(self.tc_ns // self.dt_ns):
            self._physics_step()
        self._end_of_tick()

    def _realtime_step(self):
        """Real time: the physics steps that the wall clock has reached since tick 0 (1 kHz, as the arm's own
        loop), so a command takes effect at the arm's next 1 ms cycle after it arrives, not at the next control
        period; the tick's outputs (and /clock) at each multiple of t_c. A sim that fell more than 0.1 s behind
        the wall clock (a starved CPU) slips instead of racing to catch up (counted)."""
        if self.done or not self._start_when_matched():
            return
        now = time.monotonic()
        if self._rt_wall0 is None:
            self._rt_wall0 = now - self.t_ns * 1e-9
            self._flush_initial_ee()
        behind = int((now - self._rt_wall0) * 1e9) - self.t_ns
        if behind > 100_000_000:
            self.c["realtime_slips"] += 1
            self._rt_wall0 += (behind - 100_000_000) * 1e-9
            behind = 100_000_000
        for _ in range(min(behind // self.dt_ns, 20)):
            self._physics_step()
            if self.t_ns % self.tc_ns == 0:
                self._end_of_tick()
                if self.done:
                    return

    def _physics_step(self):
        """One physics step with the command the drive acts on, and the joint states due in it."""
        # The command the drive acts on (after the command path); none yet, or none for command_timeout_s:
        # the servo brings the joints to rest.
        if self.iface in ("joint_velocity", "forward_velocity"):
            v_path, t_eff = self.path.at(self.t_ns)
        elif self.iface == "twist":  # the robot's own conversion, with the joint positions of this cycle
            v_path, t_eff = self.twist_drive.velocity(self.t_ns, self.arm.q)
        else:
            v_path, t_eff = self.follower.velocity(self.t_ns, self.arm.q)
        timed_out = t_eff is None or self.t_ns - t_eff > self.cmd_timeout_ns
        # (v_path None with an effect time: a trajectory has arrived but has not started; the arm waits.)
        v_cmd = np.zeros(7) if timed_out or v_path is None else v_path
        self.command_timeout_active = timed_out
        base = self.base_at(self.t_ns)
        q0, v0 = self.arm.q, self.arm.v  # step() replaces the arrays: these stay the state before it
        info = self.arm.step(v_cmd, base)
        self.t_ns += self.dt_ns
        self.steps += 1
        if self._sensor_queue and not self.lockstep:
            self._publish_sensors(self.t_ns)
        if self.js_clock is not None:
            self._sample_joint_states(q0, v0)
        c = self.c
        c["command_timeout_steps"] += timed_out
        c["stale_base_steps"] += self.stale_base
        c["torque_saturation_steps"] += bool(info.torque_saturated.any())
        c["velocity_limit_steps"] += bool(info.velocity_clamped.any())
        c["position_limit_steps"] += bool(info.position_clamped.any())
        c["hard_stop_steps"] += bool(info.hard_stop.any())
        if self.js_clock is None and self.t_ns % self.js_ns == 0 and self.t_ns % self.tc_ns != 0:
            # One message per step, not a burst per period: a burst saved CPU, but a reader that lags then
            # overflows Fast DDS's shared-memory queue, and the lost samples come back only with the next
            # heartbeat, seconds later (a recording lost the sim's topics that way).
            self._publish_js()

    def _end_of_tick(self):
        if self.stale_base:
            self._warn("stale", f"base motion stale at {self.t_ns * 1e-9:.3f}s: holding the base still")
        self._publish_tick()
        d = self.p["duration_s"]
        if d > 0 and self.t_ns >= round(d * 1e9):
            self._publish_diag()
            self.done = True
            if self._shutdown_when_done:
                self._wait_for_readers()
                rclpy.try_shutdown(context=self.context)

    def _wait_for_readers(self):
        """Before the process exits: every reader acknowledged every sample (reliable QoS). A lagging recorder can
        lose samples to Fast DDS's shared-memory transport; they are repaired from the writer's history, which
        exists only while this process does. Blocks: only at the end of a run of the process (never in-process)."""
        from rclpy.duration import Duration

        timeout = Duration(seconds=self.p["final_ack_timeout_s"])
        pubs = [self.pub_js, self.pub_js_ctl, self.pub_ee, self.pub_tm, self.pub_clock, self.pub_diag]
        unacked = [p.topic_name for p in pubs if p is not None and not p.wait_for_all_acked(timeout)]
        if unacked:
            self.get_logger().warning(f"exiting with unacknowledged samples on {', '.join(unacked)} after "
                                      f"{self.p['final_ack_timeout_s']} s: a reader may have lost them")

    def _publish_js(self):
        # One message object, refilled: publish() serializes at once, and building a JointState and checking its
        # lists element by element cost more than the physics step; array('d') is taken as is (no checks).
        q, v = self.encoders.measure(self.arm.q, self.arm.v)
        m = self._js_msg
        st = m.header.stamp
        st.sec, st.nanosec = divmod(self.t_ns, 1_000_000_000)
        m.position, m.velocity = array.array("d", q.tobytes()), array.array("d", v.tobytes())
        m.effort = array.array("d", self.arm.last_tau.tobytes())
        self.pub_js.publish(m)
        self._last_js = m  # the resend publishes the newest state: this object, as last filled

    def _sample_joint_states(self, q0=None, v0=None):
        """Real time: publish the joint-state samples stamped in (t - dt, t] (q0, v0: the state at t - dt; None:
        at t = 0, the samples stamped 0). A sample between two steps carries the state interpolated linearly to its
        stamp, its measurement time; every n-th published one also goes to the control-rate topic."""
        clk, t1 = self.js_clock, self.t_ns
        while clk.next_ns <= t1:
            s = clk.next_ns
            q1, v1 = self.arm.q, self.arm.v
            if s == t1 or q0 is None:
                q, v = q1, v1
            else:
                f = (s - (t1 - self.dt_ns)) / self.dt_ns
                q, v = q0 + f * (q1 - q0), v0 + f * (v1 - v0)
            # The drive's difference velocity is over the interval since the sample before (off-grid: not the
            # nominal period); the encoders measure a dropped sample too (the broadcaster drops it, not them).
            gap = None if clk.last_ns is None or s - clk.last_ns == self.js_ns else (s - clk.last_ns) * 1e-9
            q, v = self.encoders.measure(q, v, gap)
            dropped = clk.next_dropped
            clk.advance()
            if dropped:
                self.c["joint_state_samples_dropped"] += 1
                continue
            m = self._js_msg
            st = m.header.stamp
            st.sec, st.nanosec = divmod(s, 1_000_000_000)
            m.position, m.velocity = array.array("d", q.tobytes()), array.array("d", v.tobytes())
            m.effort = array.array("d", self.arm.last_tau.tobytes())
            self.pub_js.publish(m)
            self._last_js = m
            if self.pub_js_ctl is not None and self._js_published % self._ctl_every == 0:
                self.pub_js_ctl.publish(m)
            self._js_published += 1

    def _publish_tick(self, initial=False):
        if self.js_clock is None:
            self._publish_js()
            if self.pub_js_ctl is not None:
                self.pub_js_ctl.publish(self._js_msg)
        elif initial:
            self._sample_joint_states()
        stamp = nu.ns_to_stamp(self.t_ns)
        if initial and self.builtin is None and (not self.base.t or self.base.t[-1] < self.t_ns):
            # Tick 0 goes out before any base sample (the player answers this very /clock): its end-effector
            # pose waits for the base at t_0, and goes out before the first physics step (_flush_initial_ee).
            self._ee_pending = True
        else:
            self._publish_ee()
        tm = self._tm_msg
        tm.header.stamp = stamp
        if self.t_ns >= self._next_tm_ns:
            self._true_tm = array.array("d", self.arm.true_time_constants().tobytes())
            self._next_tm_ns = self.t_ns + round(self.p["true_time_constants_period_s"] * 1e9)
        tm.position = self._true_tm
        self.pub_tm.publish(tm)
        self._clock_msg.clock = stamp
        self.pub_clock.publish(self._clock_msg)
        if self.t_ns >= self._next_diag_ns:
            self._publish_diag()
            self._next_diag_ns = self.t_ns + round(self.p["diagnostics_period_s"] * 1e9)

    def _publish_ee(self):
        """The arm's true end-effector pose in world at the sim time now (the evaluation's topic)."""
        self._ee_pending = False
        base = self.base_at(self.t_ns)
        p, R = self.arm.ee_pose_world(base)
        pose = self._ee_msg
        pose.header.stamp = nu.ns_to_stamp(self.t_ns)
        pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = p.tolist()
        qx, qy, qz, qw = matrix_quat_xyzw(R)
        o = pose.pose.orientation
        o.x, o.y, o.z, o.w = qx, qy, qz, qw
        self.pub_ee.publish(pose)
        if self.viz is not None:
            self.viz.publish(self.t_ns, self.arm.q, base)

    def _flush_initial_ee(self):
        """Tick 0's end-effector pose, if it waited for the base motion: now, before the first physics step (with
        the base at t_0 if it came, else as the physics steps get it: held or at rest, flagged stale)."""
        if self._ee_pending:
            self._publish_ee()

    def diagnostics_values(self) -> dict:
        vals = {"sim_time_s": self.t_ns * 1e-9, "steps": self.steps, "mode": self.p["mode"]}
        vals.update(self.c)
        vals["stale_base"] = self.stale_base
        vals["joint_velocity_noise_rad_s"] = self.encoders.velocity_error_rms
        p = self.p
        vals["payload_kg"] = p["payload_mass"]
        vals["command_delay_ms"] = p["command_delay_s"] * 1e3
        vals["command_hold_period_ms"] = p["command_hold_period_s"] * 1e3
        vals["friction"] = self.arm.plant.friction
        vals["limits_profile"] = p["limits_profile"]
        vals["command_timeout_active"] = self.command_timeout_active
        if self._latency_ms:  # real time: how late the commands came (p50, p99 of the last 10000)
            lat = np.asarray(self._latency_ms)
            vals["command_latency_ms_p50"] = float(np.percentile(lat, 50))
            vals["command_latency_ms_p99"] = float(np.percentile(lat, 99))
        vals["command_interface"] = self.iface
        return vals

    def _publish_diag(self):
        bad = self.stale_base or self.command_timeout_active or self.c["lockstep_timeouts"] > 0
        level = nu.WARN if bad else nu.OK
        msg = "stale base motion" if self.stale_base else ("command timeout: joints brought to rest"
                                                          if self.command_timeout_active else "running")
        self.pub_diag.publish(nu.diagnostic_array(self.t_ns, self.get_name(), "gen3_sim", level, msg,
                                                  self.diagnostics_values()))


def nu_diag_type():
    from diagnostic_msgs.msg import DiagnosticArray

    return DiagnosticArray


def main(args=None):
    return nu.run_node(lambda: SimNode(shutdown_when_done=True), NODE_NAME, PARAMS, args)


if __name__ == "__main__":
    raise SystemExit(main())
