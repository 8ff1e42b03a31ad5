"""ROS wrapper of the control laws: mpc_node, ik_node, dls_node (one class, the default `controller` differs).

Only ROS here: parameters, subscriptions, the lockstep bookkeeping (docs/interfaces.md §Lockstep 4), the
watchdog, publishing. The law itself is arm_mpc_controller.controllers.Controller.

Lockstep: tick k (stamp t_k, a multiple of t_c) is computed once the node holds
  * the joint state stamped t_k,
  * T_m stamped t_k, if the law uses T_m and the observer is alive (never heard for lockstep_input_timeout_s of
    wall time after the first tick started waiting, or silent for that long → last/nominal T_m, flagged),
  * pose AND twist samples stamped >= t_k (each topic is in order, so every sample <= t_k has then arrived);
    after lockstep_input_timeout_s of wall time it computes anyway and the watchdog judges the base's age.
Only base samples stamped <= t_k are given to the law. Ticks are computed in stamp order, so the result does not
depend on the order in which messages of different topics arrive. Nothing blocks: every callback stores its
message and calls _try_compute(); a wall-clock timer re-tries (for the timeouts) and runs the watchdog.
Real time: a timer at t_c on ROS time computes from the newest joint state, base samples and T_m, and stamps
the command with that time (docs/interfaces.md §Real time). Every halt decelerates the arm to rest within the
acceleration limits; ~/status carries the status code of each tick (§Status).
"""
from __future__ import annotations

import array
import math
import time

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from usv_arm_common.command_interfaces import INTERFACES, TOOL_FRAME
from usv_arm_common.model import ACCELERATION_LIMITS, Q_HOME
from usv_arm_common.node_utils import (ERROR, OK, WARN, Param, ParameterError, check_update, declare, diagnostic_array,
                                       each, non_negative, ns_to_stamp, one_of, positive, reliable_qos, run_node,
                                       stamp_to_ns)

from .baselines import DLS_DAMPING, DLS_GAIN, JT_GAIN_POS, JT_GAIN_ROT
from .controllers import KINDS, Controller, ControllerConfig
from .mpc import _GEN3_U_MAX, MPCParams
from .predictor import PredictorParams
from .reference import BaseOffset, ReferenceParams, matrix_to_quat

# Halt reasons ('halt_code' in /diagnostics): why the node brings the arm to rest (decelerating within the
# acceleration limits, then zero velocity).
HALT_NONE, HALT_NO_BASE, HALT_BASE_STALE, HALT_JOINT_STATE_STALE, HALT_BAD_JOINT_STATE = 0, 1, 2, 3, 4
HALT_NAMES = {HALT_NONE: "none", HALT_NO_BASE: "no_base_motion", HALT_BASE_STALE: "base_motion_stale",
              HALT_JOINT_STATE_STALE: "joint_states_stale", HALT_BAD_JOINT_STATE: "bad_joint_state"}

# The status on ~/status (std_msgs/Int8), as MoveIt Servo's StatusCode: what the command is doing this tick.
# Its text goes to /diagnostics ('status_code', 'status_text'). Table: docs/interfaces.md §Status.
STATUS_WAITING = -1                 # no joint state yet: nothing commanded
STATUS_OK = 0
STATUS_DECELERATE_FOR_SINGULARITY = 1   # J's condition number above singularity_lower_threshold, moving towards it
STATUS_DECELERATE_FOR_JOINT_LIMIT = 2   # the joint-limit damper bounds a joint
STATUS_SATURATED = 3                    # a joint commanded at its velocity limit
STATUS_HALT_NO_BASE = 10                # no base-motion estimate yet
STATUS_HALT_BASE_STALE = 11             # the base-motion estimate older than base_timeout_s
STATUS_HALT_JOINT_STATES_STALE = 12     # the joint states older than joint_state_timeout_s
STATUS_HALT_BAD_INPUT = 13              # a joint state with missing joints or non-finite values, or a failed law
STATUS_TEXT = {
    STATUS_WAITING: "waiting for joint states", STATUS_OK: "ok",
    STATUS_DECELERATE_FOR_SINGULARITY: "decelerating near a singularity",
    STATUS_DECELERATE_FOR_JOINT_LIMIT: "decelerating near a joint limit",
    STATUS_SATURATED: "saturated: a joint at its velocity limit",
    STATUS_HALT_NO_BASE: "halted: no base motion yet", STATUS_HALT_BASE_STALE: "halted: base motion stale",
    STATUS_HALT_JOINT_STATES_STALE: "halted: joint states stale", STATUS_HALT_BAD_INPUT: "halted: bad input",
}
HALT_STATUS = {HALT_NO_BASE: STATUS_HALT_NO_BASE, HALT_BASE_STALE: STATUS_HALT_BASE_STALE,
               HALT_JOINT_STATE_STALE: STATUS_HALT_JOINT_STATES_STALE, HALT_BAD_JOINT_STATE: STATUS_HALT_BAD_INPUT}


def _int_at_least(lo):
    return lambda v: None if isinstance(v, int) and v >= lo else f"an integer >= {lo}"


def _list_pos(n):
    return each(positive, n)


def _list_nonneg(n):
    return each(non_negative, n)


def _list_finite(n):
    return lambda v: None if len(v) == n and all(math.isfinite(x) for x in v) else f"a list of {n} numbers"


def _within(limits):
    lim = [float(x) for x in limits]

    def check(v):
        if len(v) != len(lim) or not all(math.isfinite(x) and 0 < x <= m + 1e-12 for x, m in zip(v, lim)):
            return f"a list of {len(lim)} numbers > 0, each at most the Gen3's {lim}"
        return None
    return check


def _vec3(v):
    return None if len(v) == 3 and all(math.isfinite(x) for x in v) else "a list of 3 numbers"


PARAMS: dict[str, Param] = {
    "controller": Param("mpc", "Control law: ik (Jacobian transpose, the paper's), dls (damped least squares + "
                        "velocity feed-forward), mpc (AR prediction + observer T_m), mpc_fixed_tm (nominal T_m), "
                        "mpc_true_tm (T_m from time_constants_topic taken as exact: with the simulator's true T_m "
                        "not realisable), oracle (MPC with the TRUE future base motion from oracle_bag_path: not realisable)",
                        one_of(*KINDS)),
    "mode": Param("lockstep", "lockstep: wait for each tick's inputs (deterministic); realtime: a timer at t_c on "
                  "ROS time (wall, or /clock with use_sim_time) computes from the newest inputs and stamps the "
                  "command with the time it was computed", one_of("lockstep", "realtime")),
    # -- MPC (paper eqs. 5-8) ---------------------------------------------------------------------
    "t_c": Param(0.01, "Control period t_c [s]: lockstep, the joint states stamped on its multiples are the ticks; "
                 "realtime, the node's timer period (ROS time)", positive, range=(0.001, 0.1)),
    "N_p": Param(20, "Prediction horizon N_p [periods]", _int_at_least(1), range=(1, 200)),
    "N_c": Param(5, "Control horizon N_c [periods] (1 <= N_c <= N_p); u held after it (5: bench/sweep.py)",
                 _int_at_least(1), range=(1, 200)),
    "Q_pos": Param([8000.0, 8000.0, 8000.0], "MPC weight Q on the position error [1/m^2] (bench/sweep.py)",
                   _list_nonneg(3), dynamic=True),
    "Q_rot": Param([4000.0, 4000.0, 4000.0], "MPC weight Q on the rotation-vector error [1/rad^2] "
                   "(bench/sweep.py)", _list_nonneg(3), dynamic=True),
    "Q_vel": Param([20.0, 20.0, 20.0, 5.0, 5.0, 5.0], "MPC weight Q on the end-effector velocity error [v; w]",
                   _list_nonneg(6), dynamic=True),
    "R": Param([0.05] * 7, "MPC weight R on the command increments Δu [(s/rad)^2]", _list_pos(7), dynamic=True),
    "R_u": Param([1e-3] * 7, "Small MPC weight on u itself: damps null-space self-motion of the redundant arm",
                 _list_nonneg(7), dynamic=True),
    "u_max": Param(list(_GEN3_U_MAX), "Joint velocity limits u_max [rad/s], at most the Gen3 URDF's", _within(_GEN3_U_MAX), dynamic=True),
    "a_max": Param([float(x) for x in ACCELERATION_LIMITS], "Joint acceleration limits [rad/s^2]; the command "
                   "changes by at most a_max·t_c per period (Δu bound), for every law; at most the Gen3's figures",
                   _within(ACCELERATION_LIMITS), dynamic=True),
    "max_solve_time_s": Param(0.0, "OSQP time limit per solve [s]; 0 = none (deterministic lockstep); set e.g. "
                              "0.005 in real time", non_negative, range=(0.0, 1.0), dynamic=True),
    "max_iter": Param(200, "OSQP iteration limit per solve", _int_at_least(1), range=(1, 100000), dynamic=True),
    "eps_abs": Param(1e-3, "OSQP absolute tolerance", positive, range=(1e-9, 1.0), dynamic=True),
    "eps_rel": Param(1e-3, "OSQP relative tolerance", positive, range=(1e-9, 1.0), dynamic=True),
    "T_m_nominal": Param([0.05] * 7, "Nominal joint time constants T_m [s] (mpc_fixed_tm, and when the "
                         "observer is absent)", _list_pos(7)),
    "T_m_min": Param(0.005, "Observer T_m below this is clipped [s]", positive, range=(1e-4, 1.0), dynamic=True),
    "T_m_max": Param(1.0, "Observer T_m above this is clipped [s]", positive, range=(1e-3, 10.0), dynamic=True),
    "T_m_prior_std": Param(0.025, "Confidence gate: how far a joint's T_m may be from the nominal [s]; the "
                           "observer's T_m (std sigma) gets the weight p^2/(p^2 + sigma^2), the nominal the rest",
                           positive, range=(1e-4, 1.0), dynamic=True),
    "command_delay_s": Param(0.0, "Delay compensation: latency from a command's stamp to the drive acting on it "
                             "[s]; the law plans for that instant (arm carried over it with the lag model, base "
                             "and reference predicted to it); 0 = none. The observer's diagnostics estimate it",
                             non_negative, range=(0.0, 0.1)),
    "joint_limit_margin": Param(0.05, "Joint-limit damper: distance kept from each position limit [rad]",
                                non_negative, range=(0.0, 0.5), dynamic=True),
    "joint_limit_time_s": Param(0.25, "Joint-limit damper: a joint's command is bounded by (limit -+ margin - q) "
                                "/ this, for every law [s]; 0 = off (only the drive's own limit)", non_negative,
                                range=(0.0, 10.0), dynamic=True),
    "singularity_lower_threshold": Param(0.0, "Singularity deceleration (MoveIt Servo's; 0 = off): above this "
                                         "condition number of J a command that moves towards the singularity is "
                                         "scaled down, linearly (MoveIt Servo: 17; the Gen3 is at 8.7 in its home "
                                         "posture, and passes 26 at p90 on the open sea, where 17 stalled it)",
                                         non_negative, range=(0.0, 1e6), dynamic=True),
    "singularity_hard_stop_threshold": Param(0.0, "Singularity deceleration: the command reaches zero at this "
                                             "condition number (MoveIt Servo: 30)",
                                             non_negative, range=(0.0, 1e6), dynamic=True),
    "T_m_previous_tick": Param(True, "Lockstep: the command of tick k uses the observer's T_m of tick k-1, so the "
                               "controller never waits for the observer (T_m drifts over seconds); false: waits "
                               "for tick k's own T_m"),
    # -- predictor ------------------------------------------------------------------------------
    "predictor": Param("ar", "Base-motion predictor of mpc / mpc_fixed_tm: ar, hold, cv (constant velocity), ca "
                             "(constant acceleration, from the base's AccelStamped)", one_of("ar", "hold", "cv", "ca")),
    "ar_order": Param(8, "AR model order (lags per DoF)", _int_at_least(1)),
    "ar_window_s": Param(20.0, "AR sliding fit window [s]", positive),
    "ar_sample_period_s": Param(0.02, "Grid the base history is resampled on for the AR model [s]", positive),
    "ar_refit_interval_s": Param(1.0, "AR refit interval [s]", positive),
    "ar_ridge": Param(1e-6, "AR ridge weight (relative to the normal matrix's mean diagonal)", non_negative),
    "ar_min_fit_s": Param(2.0, "History needed before the first AR fit [s] (constant velocity until then)",
                          positive),
    "ar_velocity_model": Param("pose", "Base velocities over the horizon: twist (AR model of the measured twist) "
                               "or pose (derivative of the predicted poses)", one_of("twist", "pose")),
    # -- reference ------------------------------------------------------------------------------
    "reference_center_world": Param([0.0, 0.0, 0.8], "Circle centre in world [m]", _vec3),
    "reference_radius": Param(0.5, "Circle radius [m]", non_negative),
    "reference_period": Param(20.0, "Circle period [s]", positive),
    "reference_start_angle": Param(0.0, "Circle angle at t = 0 [rad]", lambda v: None if math.isfinite(v)
                                   else "a finite number"),
    "reference_yaw_mode": Param("follow", "Plate yaw: follow (circle angle + offset) or fixed (offset)",
                                one_of("follow", "fixed")),
    "reference_yaw_offset": Param(0.0, "Plate yaw offset [rad]", lambda v: None if math.isfinite(v)
                                  else "a finite number"),
    "compensate": Param("full", "full: hold the world pose; attitude_only: the circle rides with the vessel's "
                        "translation", one_of("full", "attitude_only")),
    "base_offset_xyz": Param([0.0, 0.0, 0.3], "base_link position in the usv frame [m] (same as the sim)", _vec3),
    "base_offset_rpy": Param([0.0, 0.0, 0.0], "base_link roll-pitch-yaw in the usv frame [rad]", _vec3),
    # -- baselines ------------------------------------------------------------------------------
    "posture_q": Param(list(Q_HOME),
                       "Secondary task of every law: joint posture at t = 0 the arm's self-motion is steered to "
                       "(joint_1 turns with the circle when the yaw follows it) [rad]", _list_finite(7)),
    "posture_gain": Param(1.0, "Gain of that null-space posture task [1/s]; 0 = none (the redundancy then "
                          "drifts over the cyclic path)", non_negative, range=(0.0, 100.0), dynamic=True),
    "ik_gain_pos": Param(JT_GAIN_POS, "Jacobian-transpose IK gain on the position error (u = Jᵀ K e)", non_negative,
                         range=(0.0, 10000.0), dynamic=True),
    "ik_gain_rot": Param(JT_GAIN_ROT, "Jacobian-transpose IK gain on the rotation error", non_negative,
                         range=(0.0, 10000.0), dynamic=True),
    "ik_rate_limited": Param(False, "Jacobian-transpose IK: also bound each command's change by a_max·t_c, as the "
                             "MPC's Δu; false: the paper's baseline, saturated at the velocity limits only", None,
                             dynamic=True),
    "dls_gain": Param(DLS_GAIN, "DLS gain K on the pose error [1/s] (u = Jᵀ(JJᵀ+λ²I)⁻¹(ẋ_ref + K e))", non_negative,
                      range=(0.0, 1000.0), dynamic=True),
    "dls_damping": Param(DLS_DAMPING, "DLS damping λ [m]", non_negative, range=(0.0, 1.0), dynamic=True),
    "dls_manipulability_threshold": Param(0.0, "DLS: λ grows as the manipulability falls below this (0 = fixed λ)",
                                          non_negative, range=(0.0, 1.0), dynamic=True),
    # -- topics ---------------------------------------------------------------------------------
    "joint_states_topic": Param("/joint_states", "Joint states in"),
    "usv_pose_topic": Param("/usv/pose", "Base pose in (PoseStamped, world)"),
    "usv_twist_topic": Param("/usv/twist", "Base twist in (TwistStamped, usv body frame)"),
    "usv_accel_topic": Param("/usv/accel", "Base acceleration in (AccelStamped; checked and counted; the "
                             "'ca' predictor uses its linear part)"),
    "time_constants_topic": Param("/uncertainty_observer/time_constants", "Observer T_m in (JointState, "
                                  "position = T_m)"),
    "base_transient_local": Param(False, "Subscribe to the base topics transient local (true for usv_state_estimator, "
                                  "which offers its estimate so: its first estimates are not lost to a reader that "
                                  "matched late; a volatile publisher, as the player's relay, then does not match)"),
    "time_constants_transient_local": Param(False, "Subscribe to time_constants_topic transient local (true for a "
                                            "publisher that offers it so, as the sim's true T_m; a volatile "
                                            "publisher, as the observer, then does not match)"),
    "command_topic": Param("/arm/joint_velocity_command", "Joint velocity command out (JointState)"),
    "reference_pose_topic": Param("/arm/reference_pose", "Reference pose out (PoseStamped, world)"),
    "diagnostics_topic": Param("/diagnostics", "Diagnostics out"),
    "command_interface": Param("joint_velocity", "What the arm is commanded through (the stamped JointState on "
                               "command_topic goes out in every case: the observer and the recording read it): "
                               "joint_velocity (only that), forward_velocity (Float64MultiArray on "
                               "/<forward_controller_name>/commands, URDF joint order), twist (TwistStamped in "
                               "tool_frame on twist_command_topic, ros2_kortex's twist controller), "
                               "joint_trajectory (JointTrajectory of the plan on trajectory_command_topic, "
                               "ros2_kortex's joint_trajectory_controller)", one_of(*INTERFACES)),
    "forward_controller_name": Param("", "ros2_control forward velocity controller: Float64MultiArray on "
                                     "/<name>/commands (forward_velocity: empty = forward_velocity_controller; "
                                     "joint_velocity: also published there if set)"),
    "twist_command_topic": Param("/twist_controller/commands", "TwistStamped out (command_interface twist)"),
    "tool_frame": Param(TOOL_FRAME, "The tool frame the twist is expressed in (its frame_id)"),
    "trajectory_command_topic": Param("/joint_trajectory_controller/joint_trajectory",
                                      "JointTrajectory out (command_interface joint_trajectory)"),
    "status_topic": Param("~/status", "Status code out (std_msgs/Int8; the table: docs/interfaces.md §Status)"),
    # -- timing ---------------------------------------------------------------------------------
    "lockstep_input_timeout_s": Param(2.0, "Wall time a tick waits for T_m / base before going on without it [s]",
                                      positive, range=(0.001, 600.0)),
    "lockstep_startup_timeout_s": Param(60.0, "The same wait before the first tick is answered (the other nodes "
                                        "may still be starting) [s]", positive,
                                        range=(0.001, 3600.0)),
    "lockstep_min_command_subscribers": Param(0, "Lockstep: the first tick is answered once command_topic has "
                                              "this many subscribers (e.g. the sim, the observer and a recorder: "
                                              "a command the observer misses changes its T_m), or after "
                                              "lockstep_startup_timeout_s (0: at once)", _int_at_least(0),
                                              range=(0, 64)),
    "lockstep_wait_for_observer": Param(False, "Lockstep: a law that takes no T_m (ik, dls, oracle) also waits "
                                        "for the observer's estimate of each tick, as the MPC does, so the "
                                        "observer keeps step with the sim and estimates the same T_m every run "
                                        "(else it may fall behind and lose messages on a loaded machine)"),
    "joint_state_timeout_s": Param(0.1, "Joint states older than this (lockstep: sim time behind the newest; "
                                   "realtime: ROS time, or wall time while the clock stands) → the arm is "
                                   "decelerated to rest [s]", positive, range=(0.001, 10.0), dynamic=True),
    "base_timeout_s": Param(0.2, "Base motion older than this at the tick (ROS time) → the arm is decelerated to "
                            "rest [s]", positive, range=(0.001, 10.0), dynamic=True),
    "watchdog_period_s": Param(0.05, "Wall period of the watchdog / timeout re-check [s]", positive,
                               range=(0.001, 10.0)),
    "diagnostics_period_s": Param(1.0, "Period of /diagnostics [s]: in sim time while ticks are answered (so a "
                                  "lockstep run's diagnostics are the same every run), in wall time while none is",
                                  positive),
    # -- oracle ---------------------------------------------------------------------------------
    "oracle_bag_path": Param("", "Bag with the base motion the oracle reads the future from (controller oracle)"),
    "oracle_start_offset_s": Param(0.0, "The player's start_offset for that bag [s] (sim time 0 = bag-relative "
                                   "time offset)", non_negative),
    "oracle_base_topic": Param("", "Base-motion topic of that bag; empty = the player's default choice"),
}

DEFAULT_CONTROLLER = {"mpc_node": "mpc", "ik_node": "ik", "dls_node": "dls"}


def node_for(kind: str) -> str:
    """The executable (and node name) that runs a controller kind: ik_node, dls_node, else mpc_node."""
    return {c: n for n, c in DEFAULT_CONTROLLER.items()}.get(kind, "mpc_node")


def spec_for(node_name: str) -> dict[str, Param]:
    import dataclasses

    spec = dict(PARAMS)
    spec["controller"] = dataclasses.replace(spec["controller"], default=DEFAULT_CONTROLLER.get(node_name, "mpc"))
    return spec


def reference_from_params(v: dict) -> ReferenceParams:
    """The task (the reference's circle, period, yaw and what is compensated) from parameter values: what the
    controller tracks and what the evaluation scores every run against."""
    return ReferenceParams(center_world=tuple(v["reference_center_world"]), radius=v["reference_radius"],
                           period=v["reference_period"], start_angle=v["reference_start_angle"],
                           yaw_mode=v["reference_yaw_mode"], yaw_offset=v["reference_yaw_offset"],
                           compensate=v["compensate"])


def config_from_params(v: dict) -> ControllerConfig:
    """Controller configuration from validated parameter values (ValueError on inconsistent ones)."""
    if v["N_c"] > v["N_p"]:
        raise ValueError(f"parameter 'N_c' is {v['N_c']}; expected <= N_p ({v['N_p']})")
    if v["T_m_min"] >= v["T_m_max"]:
        raise ValueError(f"parameter 'T_m_min' is {v['T_m_min']}; expected < T_m_max ({v['T_m_max']})")
    if v["controller"] == "oracle" and not v["oracle_bag_path"]:
        raise ValueError("controller 'oracle' needs parameter 'oracle_bag_path' (the bag the player replays)")
    t_c = v["t_c"]
    if abs(round(t_c * 1e9) - t_c * 1e9) > 1e-3:
        raise ValueError(f"parameter 't_c' is {t_c}; expected a whole number of nanoseconds")
    mpc = MPCParams(N_p=v["N_p"], N_c=v["N_c"], t_c=t_c, Q_pos=v["Q_pos"], Q_rot=v["Q_rot"], Q_vel=v["Q_vel"],
                    R=v["R"], R_u=v["R_u"], u_max=v["u_max"],
                    du_max=[a * t_c for a in v["a_max"]], max_solve_time_s=v["max_solve_time_s"],
                    max_iter=v["max_iter"], eps_abs=v["eps_abs"], eps_rel=v["eps_rel"])
    pred = PredictorParams(kind=v["predictor"], order=v["ar_order"], window_s=v["ar_window_s"],
                           sample_period_s=v["ar_sample_period_s"], refit_interval_s=v["ar_refit_interval_s"],
                           ridge=v["ar_ridge"], min_fit_s=min(v["ar_min_fit_s"], v["ar_window_s"]),
                           velocity_model=v["ar_velocity_model"])
    ref = reference_from_params(v)
    return ControllerConfig(
        kind=v["controller"], mpc=mpc, predictor=pred, reference=ref,
        base_offset=BaseOffset.from_xyz_rpy(v["base_offset_xyz"], v["base_offset_rpy"]),
        T_m_nominal=tuple(v["T_m_nominal"]), T_m_min=v["T_m_min"], T_m_max=v["T_m_max"],
        T_m_previous_tick=bool(v["T_m_previous_tick"]), T_m_prior_std=v["T_m_prior_std"],
        command_delay_s=v["command_delay_s"], joint_limit_margin=v["joint_limit_margin"],
        joint_limit_time_s=v["joint_limit_time_s"],
        singularity_lower_threshold=v["singularity_lower_threshold"],
        singularity_hard_stop_threshold=v["singularity_hard_stop_threshold"],
        posture_q=tuple(v["posture_q"]), posture_gain=v["posture_gain"],
        ik=baseline_kwargs("ik", v), dls=baseline_kwargs("dls", v))


def baseline_kwargs(kind: str, v: dict) -> dict:
    """Keyword arguments of the baselines' constructors from the node's parameters (bounds: the MPC's)."""
    du = [a * v["t_c"] for a in v["a_max"]]
    if kind == "ik":
        return dict(gain_pos=v["ik_gain_pos"], gain_rot=v["ik_gain_rot"], u_max=v["u_max"],
                    du_max=du if v["ik_rate_limited"] else None)
    return dict(gain=v["dls_gain"], damping=v["dls_damping"], u_max=v["u_max"], du_max=du,
                manipulability_threshold=v["dls_manipulability_threshold"])


def load_oracle_track(v: dict):
    """(track, time offset) of the oracle: track time = sim time + offset."""
    from usv_motion_player.base_motion import load_base_motion

    track = load_base_motion(v["oracle_bag_path"], base_topic=v["oracle_base_topic"] or None)
    return track, v["oracle_start_offset_s"]  # BaseMotionTrack.bag_time: t_track = t_sim + start_offset


def _finite(seq) -> bool:
    return all(math.isfinite(x) for x in seq)


class DurationHistogram:
    """Percentiles of every solve time of a run in bounded memory: log-spaced bins, 0.2 % wide, 1 us .. 10 s."""

    def __init__(self, lo_ms: float = 1e-3, hi_ms: float = 1e4, bins: int = 8000):
        self._log_lo, self._log_hi = math.log(lo_ms), math.log(hi_ms)
        self._counts = np.zeros(bins + 2, dtype=np.int64)  # under- and overflow at the ends
        self._n = 0

    def add(self, ms: float) -> None:
        if not math.isfinite(ms):
            return
        bins = len(self._counts) - 2
        x = (math.log(max(ms, 1e-12)) - self._log_lo) / (self._log_hi - self._log_lo)
        self._counts[min(max(int(x * bins) + 1, 0), bins + 1)] += 1
        self._n += 1

    def percentile(self, pct: float) -> float:
        if self._n == 0:
            return float("nan")
        i = int(np.searchsorted(np.cumsum(self._counts), math.ceil(self._n * pct / 100.0)))
        bins = len(self._counts) - 2
        frac = (min(max(i, 1), bins) - 0.5) / bins  # bin centre
        return float(math.exp(self._log_lo + frac * (self._log_hi - self._log_lo)))


class ControllerNode(Node):
    """One node for every law kind (see the module docstring for the protocol)."""

    def __init__(self, node_name: str = "mpc_node", **kwargs):
        super().__init__(node_name, **kwargs)
        self._spec = spec = spec_for(node_name)
        self.p = v = declare(self, spec)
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
        self.lockstep = v["mode"] == "lockstep"
        self.t_c_ns = int(round(v["t_c"] * 1e9))
        self._tm_lag_ns = self.t_c_ns if v["T_m_previous_tick"] else 0  # tick k uses T_m stamped k - lag
        self._wants_T_m = self.lockstep and (self.controller.uses_T_m or v["lockstep_wait_for_observer"])
        self._timeout_wall = v["lockstep_input_timeout_s"]
        self._js_timeout_ns = int(v["joint_state_timeout_s"] * 1e9)
        self._base_timeout_ns = int(v["base_timeout_s"] * 1e9)
        self._wall = time.monotonic
        self.exit_code = 0

        # --- state -----------------------------------------------------------------------------
        self._ticks: dict[int, tuple | None] = {}   # tick stamp -> (q, qd), None = a bad joint state
        self._prepared = None                         # (tick, Controller.prepare's result) made while waiting for T_m
        self._base_ahead = None                       # (tick, Controller.prepare_base's result) made before its joint state
        self._waits_only_for_T_m = False
        self._last_tick_ns = -1                     # newest answered tick
        self._newest_js_ns = -1
        self._js_wall = None
        self._tm: dict[int, np.ndarray | None] = {}  # T_m by stamp (None = a rejected message)
        self._tm_last = None
        self._tm_wall = None
        self._observer_absent = False
        self._base_absent = False                   # base motion given up on after a timeout, until heard again
        self._base: dict[int, dict] = {}            # stamp -> {'pose': (p, q), 'twist': (v, w)}
        self._pose_max_ns = -1
        self._twist_max_ns = -1
        self._accel_max_ns = -1
        # Lockstep waits for the acceleration only when the law's predictor uses it (IK/DLS always get 'cv').
        self._needs_accel = self.controller.predictor.name == "ca"
        self._base_fed_ns = -1
        self._wait_k = None
        self._wait_since = 0.0
        self._last_msgs = None                      # the messages answering the newest tick (for resends)
        self._js_latest = None                      # realtime: (stamp, q, qd) of the newest joint state (None q: bad)
        self._js_good = None                        # the newest good (stamp, q, qd): a halt's trajectory starts there
        self.status = STATUS_WAITING
        self._status_counts: dict[int, int] = {}
        self._tick_wall = 0.0                       # realtime: wall time of the newest timer tick
        self._next_diag_ns = 0                      # realtime: ROS time of the next /diagnostics
        self.halt = HALT_NONE
        self._last_status = "none"
        self._last_info: dict = {}
        self.counts = {k: 0 for k in (
            "ticks", "halted_ticks", "rejected_joint_states", "rejected_base", "rejected_accel", "rejected_T_m",
            "future_base_held", "base_wait_timeouts", "T_m_wait_timeouts", "T_m_stale_ticks", "resent_commands",
            "late_joint_states", "fallbacks", "saturated_ticks", "overruns",
            "parameter_updates", "parameter_rejections")}
        self._solve_ms = []
        self._solve_hist = DurationHistogram()

        # --- ROS I/O ---------------------------------------------------------------------------
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray, Int8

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
            from trajectory_msgs.msg import JointTrajectory

            self.pub_traj = self.create_publisher(JointTrajectory, v["trajectory_command_topic"], qos)
            self._JointTrajectory = JointTrajectory
        self.pub_cmd = self.create_publisher(JointState, v["command_topic"], qos)
        self.pub_ref = self.create_publisher(PoseStamped, v["reference_pose_topic"], qos)
        self.pub_diag = self.create_publisher(DiagnosticArray, v["diagnostics_topic"], qos)
        self.pub_status = self.create_publisher(Int8, v["status_topic"], qos)
        self._Int8, self._TwistStamped = Int8, TwistStamped
        self._JointState, self._PoseStamped, self._F64 = JointState, PoseStamped, Float64MultiArray
        self._cmd_msg = JointState()
        self._cmd_msg.name = list(self.joint_names)
        self.create_subscription(JointState, v["joint_states_topic"], self._on_joint_state, qos)
        base_qos = reliable_qos(transient_local=v["base_transient_local"])
        self.create_subscription(PoseStamped, v["usv_pose_topic"], self._on_pose, base_qos)
        self.create_subscription(TwistStamped, v["usv_twist_topic"], self._on_twist, base_qos)
        self.create_subscription(AccelStamped, v["usv_accel_topic"], self._on_accel, base_qos)
        # The sim offers its true T_m transient local (an evaluation topic): mpc_true_tm must get tick 0's even when
        # its subscription matched after it went out, so it subscribes so; the observer's is volatile.
        tm_qos = reliable_qos(transient_local=v["time_constants_transient_local"])
        self.create_subscription(JointState, v["time_constants_topic"], self._on_time_constants, tm_qos)
        # Wall-clock timers: in lockstep sim time stands still while the node waits.
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(v["watchdog_period_s"], self._on_watchdog, clock=steady)
        if not self.lockstep:
            # Real time: the control period on ROS time (the system clock, or /clock with use_sim_time), whatever
            # the joint states' rate and phase.
            self.create_timer(v["t_c"], self._on_control_timer)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.create_timer(v["diagnostics_period_s"], self._on_diagnostics_timer, clock=steady)
        self._diag_period_ns = int(round(v["diagnostics_period_s"] * 1e9))
        self._ticks_since_diag = 0
        self.get_logger().info(
            f"controller '{cfg.kind}' in {v['mode']} mode, t_c={v['t_c']} s, N_p={v['N_p']}, N_c={v['N_c']}"
            + (" — ORACLE: reads the future base motion from the bag (not realisable)" if cfg.kind == "oracle"
               else ""))

    # ------------------------------------------------------------------------------------------
    # Callbacks: store, then try to compute
    # ------------------------------------------------------------------------------------------
    def _on_joint_state(self, msg):
        ns = stamp_to_ns(msg.header.stamp)
        self._js_wall = self._wall()
        if not self.lockstep:
            # Real time: any rate, any phase; the timer takes the newest (an older one arriving late is dropped).
            if ns <= self._newest_js_ns:
                self.counts["late_joint_states"] += 1
                return
            self._newest_js_ns = ns
            q, qd = self._parse_joint_state(msg)
            if q is None:
                self.counts["rejected_joint_states"] += 1
                self._warn_throttled("rejected a joint state (missing joints or non-finite values)")
            else:
                self._js_good = (ns, q, qd)
            self._js_latest = (ns, q, qd)
            return
        if ns > self._newest_js_ns:
            self._newest_js_ns = ns
        on_tick = ns % self.t_c_ns == 0
        if self.lockstep and not on_tick:
            # Between ticks (9 of 10 messages at 1 kHz) only the check matters: it is counted if bad.
            if not self._joint_state_good(msg):
                self.counts["rejected_joint_states"] += 1
                self._warn_throttled("rejected a joint state (missing joints or non-finite values)")
            return
        q, qd = self._parse_joint_state(msg)
        good = q is not None
        if not good:
            self.counts["rejected_joint_states"] += 1
            self._warn_throttled("rejected a joint state (missing joints or non-finite values)")
        if self.lockstep:
            if ns <= self._last_tick_ns:
                if ns == self._last_tick_ns and self._last_msgs is not None:
                    self._publish(*self._last_msgs)  # the sim re-sent the tick: it may have missed our answer
                    self.counts["resent_commands"] += 1
                return
        if good:
            self._js_good = (ns, q, qd)
        self._ticks[ns] = (q, qd) if good else None
        self._try_compute()

    def _joint_state_good(self, msg) -> bool:
        """Every joint named, with a finite position and velocity (the test of _parse_joint_state, cheaper)."""
        n = len(self.joint_names)
        pos, vel = msg.position, msg.velocity
        if msg.name == self.joint_names and len(pos) == n and len(vel) == n:  # the sim's own layout
            return all(map(math.isfinite, pos)) and all(map(math.isfinite, vel))
        return self._parse_joint_state(msg)[0] is not None

    def _parse_joint_state(self, msg):
        """(q, qd) in joint_names order, matched by name; (None, None) if a joint is missing or a value non-finite."""
        n = len(self.joint_names)
        pos, vel = msg.position, msg.velocity
        if msg.name == self.joint_names and len(pos) == n and len(vel) == n:  # the sim's own layout: no lookup
            q, qd = np.array(pos, dtype=float), np.array(vel, dtype=float)
        else:
            idx = {name: i for i, name in enumerate(msg.name)}
            try:
                sel = [idx[name] for name in self.joint_names]
                q = np.array([pos[i] for i in sel], dtype=float)
                qd = np.array([vel[i] for i in sel], dtype=float)
            except (KeyError, IndexError):
                return None, None
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
            return None, None
        return q, qd

    def _on_pose(self, msg):
        ns = stamp_to_ns(msg.header.stamp)
        self._base_absent &= ns <= self._pose_max_ns
        self._pose_max_ns = max(self._pose_max_ns, ns)
        p, o = msg.pose.position, msg.pose.orientation
        vals = (p.x, p.y, p.z, o.x, o.y, o.z, o.w)
        if not _finite(vals) or (o.x * o.x + o.y * o.y + o.z * o.z + o.w * o.w) < 1e-12:
            self.counts["rejected_base"] += 1
            self._warn_throttled("rejected a base pose (non-finite or zero quaternion)")
        elif ns > self._base_fed_ns:
            self._base.setdefault(ns, {})["pose"] = (np.array(vals[:3]), np.array(vals[3:]))
        self._try_compute()

    def _on_twist(self, msg):
        ns = stamp_to_ns(msg.header.stamp)
        self._base_absent &= ns <= self._twist_max_ns
        self._twist_max_ns = max(self._twist_max_ns, ns)
        lin, ang = msg.twist.linear, msg.twist.angular
        vals = (lin.x, lin.y, lin.z, ang.x, ang.y, ang.z)
        if not _finite(vals):
            self.counts["rejected_base"] += 1
            self._warn_throttled("rejected a base twist (non-finite)")
        elif ns > self._base_fed_ns:
            self._base.setdefault(ns, {})["twist"] = (np.array(vals[:3]), np.array(vals[3:]))
        self._try_compute()

    def _on_accel(self, msg):
        a, b = msg.accel.linear, msg.accel.angular
        if not _finite((a.x, a.y, a.z, b.x, b.y, b.z)):
            self.counts["rejected_accel"] += 1
            self._warn_throttled("rejected a base acceleration (non-finite)")
            return
        ns = stamp_to_ns(msg.header.stamp)
        self._accel_max_ns = max(self._accel_max_ns, ns)
        if ns > self._base_fed_ns:  # the 'ca' predictor's input; kept beside the pose and twist of its stamp
            self._base.setdefault(ns, {})["accel"] = np.array((a.x, a.y, a.z))
        if self._needs_accel:
            self._try_compute()

    def _on_time_constants(self, msg):
        ns = stamp_to_ns(msg.header.stamp)
        self._tm_wall = self._wall()
        self._observer_absent = False
        idx = {n: i for i, n in enumerate(msg.name)}
        try:
            tm = np.array([msg.position[idx[n]] for n in self.joint_names], dtype=float)
            good = bool(np.all(np.isfinite(tm)) and np.all(tm > 0))
            # velocity: the observer's standard deviation of each T_m (for the confidence gate); absent in the
            # simulator's true T_m (exact)
            if len(msg.velocity) == len(msg.name):
                sd = np.array([msg.velocity[idx[n]] for n in self.joint_names], dtype=float)
                good = good and bool(np.all(np.isfinite(sd)) and np.all(sd >= 0))
                tm = (tm, sd)
            else:
                tm = (tm, None)
        except (KeyError, IndexError):
            good = False
        if not good:
            self.counts["rejected_T_m"] += 1
            self._warn_throttled("rejected a T_m message (missing joints, non-finite or non-positive values)")
            tm = None
        if self.lockstep and ns > self._last_tick_ns - self._tm_lag_ns:  # still wanted by a tick to come
            self._tm[ns] = tm
        if tm is not None:
            self._tm_last = (ns, tm)
        self._try_compute()

    def _on_set_parameters(self, params):
        """`ros2 param set` on a dynamic parameter (gains, weights, limits within the URDF's, timeouts): checked
        as at start-up, then applied to the running law; anything else is declared read-only (rclpy refuses it
        before this is called). The reason of a refusal is the result's text."""
        from rcl_interfaces.msg import SetParametersResult

        new = dict(self.p)
        for prm in params:
            if prm.name == "use_sim_time":
                continue
            v, why = check_update(self._spec, prm.name, prm.value, f"node '{self.get_name()}'")
            if why is None and not self._spec[prm.name].dynamic:
                why = f"parameter '{prm.name}' cannot change while the node runs (restart with the new value)"
            if why is not None:
                self.counts["parameter_rejections"] += 1
                return SetParametersResult(successful=False, reason=why)
            new[prm.name] = v
        try:
            self.controller.reconfigure(config_from_params(new))
        except ValueError as e:
            self.counts["parameter_rejections"] += 1
            return SetParametersResult(successful=False, reason=f"node '{self.get_name()}': {e}")
        changed = sorted(k for k in new if new[k] != self.p[k])
        self.p = new
        self._js_timeout_ns = int(new["joint_state_timeout_s"] * 1e9)
        self._base_timeout_ns = int(new["base_timeout_s"] * 1e9)
        self.counts["parameter_updates"] += 1
        if changed:
            self.get_logger().info(f"parameters applied: {', '.join(changed)}")
        return SetParametersResult(successful=True)

    def _on_watchdog(self):
        self._try_compute()
        if self.lockstep or self._js_wall is None:
            if self._last_tick_ns < 0:
                self._set_status(STATUS_WAITING)
            return
        # Real time with a clock that stands still (the /clock source gone with the joint states): the timer no
        # longer fires, so the wall clock decides; the arm is decelerated at the control period's steps.
        wall = self._wall()
        if wall - self._js_wall > self.p["joint_state_timeout_s"] and wall - self._tick_wall >= self.p["t_c"]:
            self._tick_wall = wall
            self._halt_publish(self._last_tick_ns + self.t_c_ns, HALT_JOINT_STATE_STALE)
            self._last_tick_ns += self.t_c_ns

    def _on_control_timer(self):
        """Real time: one control period at ROS time now, from the newest joint state, base and T_m."""
        now = self.get_clock().now().nanoseconds
        if now <= self._last_tick_ns:
            return  # the clock went back or stands (sim time): no new period
        if self._js_latest is None:
            self._set_status(STATUS_WAITING)
            return  # nothing to command yet
        t0 = self._wall()
        self._tick_wall = t0
        js_ns, q, qd = self._js_latest
        self._feed_base(now)
        halt = self._halt_reason(now, q is not None, now - js_ns)
        self.counts["ticks"] += 1
        self._last_tick_ns = now
        if halt != HALT_NONE:
            self._halt_publish(now, halt)
        else:
            tm = self._tm_last[1] if self._tm_last is not None else None
            if tm is None and self.controller.uses_T_m:
                self.counts["T_m_stale_ticks"] += 1
            try:
                prepared = self.controller.prepare(now * 1e-9, q, qd, state_age=max(now - js_ns, 0) * 1e-9)
                out = self.controller.finish(prepared, *(tm if tm is not None else (None, None)))
            except Exception as e:  # a bug in a law must stop the arm, not the node
                self.get_logger().error(f"control law failed at t={now * 1e-9:.3f} s: {e!r}; decelerating")
                self._halt_publish(now, HALT_BAD_JOINT_STATE)
            else:
                self._finish_tick(now, out)
        if self._wall() - t0 > self.p["t_c"]:
            self.counts["overruns"] += 1  # the computation took longer than a control period

    # ------------------------------------------------------------------------------------------
    # Lockstep bookkeeping
    # ------------------------------------------------------------------------------------------
    def _try_compute(self):
        while self._ticks:
            k = min(self._ticks)
            ok = self._ready(k)
            if not ok:
                if self._waits_only_for_T_m and self._prepared is None:
                    self._prepare_early(k)
                return
            self._compute(k)
        self._prepare_base_ahead()

    def _prepare_base_ahead(self):
        """Lockstep, between ticks: the next tick's base prediction and reference, while the sim integrates.

        The player runs ahead of the sim, so every base sample <= t_{k+1} is usually in before the joint state
        of t_{k+1}; feeding them now or at t_{k+1} gives the law the same samples in the same order (a topic's
        samples arrive in stamp order), so the command is the same, only sooner.
        """
        if not (self.lockstep and self.controller.needs_base) or self._last_tick_ns < 0:
            return
        k = self._last_tick_ns + self.t_c_ns
        if (self._base_ahead is not None and self._base_ahead[0] == k) or k in self._ticks:
            return
        if not self._base_complete(k):
            return
        self._feed_base(k)
        if not self._base_fresh(k):
            return  # a halt is coming: _compute decides it
        self._base_ahead = (k, self.controller.prepare_base(k * 1e-9))

    def _base_fresh(self, k: int) -> bool:
        """The law has a base sample no older than base_timeout_s at tick k (else _compute halts)."""
        return self._base_fed_ns >= 0 and k - self._base_fed_ns <= self._base_timeout_ns

    def _base_complete(self, k: int) -> bool:
        """Every base sample <= k is in (each topic arrives in stamp order): pose and twist, and the
        acceleration when the predictor uses it."""
        return (self._pose_max_ns >= k and self._twist_max_ns >= k
                and (not self._needs_accel or self._accel_max_ns >= k))

    def _base_view(self, k: int):
        view, self._base_ahead = self._base_ahead, None
        return view[1] if view is not None and view[0] == k else None

    def _prepare_early(self, k: int):
        """Everything of tick k that needs no T_m, while the observer still works on the tick (lockstep only).

        The same work in the same order as _compute would do it (the base fed up to k, then Controller.prepare):
        the observer's latency then overlaps the predictor and X_d instead of adding to them.
        """
        js = self._ticks[k]
        if js is None or self._newest_js_ns - k > self._js_timeout_ns:
            return  # a halt: _compute decides it
        if self.controller.needs_base:
            self._feed_base(k)
            if not self._base_fresh(k):
                return
        self._prepared = (k, self.controller.prepare(k * 1e-9, *js, base_view=self._base_view(k)))

    def _ready(self, k: int) -> bool:
        self._waits_only_for_T_m = False
        if not self.lockstep:
            return True
        now = self._wall()
        if self._wait_k != k:
            self._wait_k, self._wait_since = k, now
        # Until the first tick is answered the other nodes may still be starting: wait the start-up timeout.
        limit = self.p["lockstep_startup_timeout_s"] if self._last_tick_ns < 0 else self._timeout_wall
        timed_out = now - self._wait_since >= limit
        if (self._last_tick_ns < 0 and not timed_out
                and self.pub_cmd.get_subscription_count() < self.p["lockstep_min_command_subscribers"]):
            return False  # the sim re-sends tick 0 until it is answered: the next one asks again
        base_ok = (not self.controller.needs_base) or self._base_complete(k)
        if not base_ok and not timed_out and not self._base_absent:
            return False
        if not base_ok and not self._base_absent:
            # Given up on until a new sample comes: a stopped player must not cost this wait on every tick
            # (the node would fall ever further behind the sim); the watchdog then halts on the base's age.
            self.counts["base_wait_timeouts"] += 1
            self._base_absent = True
        if self._wants_T_m and self._tm_stamp(k) not in self._tm:
            alive = (self._tm_wall is not None and now - self._tm_wall < limit)
            self._waits_only_for_T_m = base_ok
            if self._tm_wall is None and not self._observer_absent and not timed_out:
                return False  # never heard yet: give it one timeout to appear
            if alive and not timed_out:
                return False
            self._waits_only_for_T_m = False
            if self._tm_wall is None:
                self._observer_absent = True
            self.counts["T_m_wait_timeouts"] += int(timed_out)
        return True

    def _feed_base(self, k: int):
        """Give the law every complete base sample with stamp <= k, in stamp order."""
        for s in sorted(x for x in self._base if x <= k):
            d = self._base.pop(s)
            if "pose" not in d:
                continue
            p, q = d["pose"]
            v, w = d.get("twist", (None, None))
            if self.controller.add_base_sample(s * 1e-9, p, q, v, w, d.get("accel")):
                self._base_fed_ns = s
        self.counts["future_base_held"] = sum(1 for x in self._base if x > k)

    def _tm_stamp(self, k: int) -> int:
        """The stamp of the T_m tick k uses: k itself, or the tick before (T_m_previous_tick; tick 0 its own)."""
        return max(k - self._tm_lag_ns, 0)

    def _pick_T_m(self, k: int):
        k_tm = self._tm_stamp(k)
        tm = self._tm.get(k_tm)
        for s in [s for s in self._tm if s < k_tm]:  # k_tm itself may serve the next tick too (tick 0 and 1)
            del self._tm[s]
        if tm is not None:
            return tm
        if self.controller.uses_T_m:
            self.counts["T_m_stale_ticks"] += 1
        if self._tm_last is not None and self._tm_last[0] <= k_tm:
            return self._tm_last[1]  # last good estimate (flagged by the counter above)
        return None                   # the law uses its nominal T_m (and counts it)

    def _compute(self, k: int):
        js = self._ticks.pop(k)
        prepared, self._prepared = self._prepared, None  # used below unless the tick halts
        self._feed_base(k)
        tm = self._pick_T_m(k)
        self._wait_k = None
        halt = self._halt_reason(k, js is not None, self._newest_js_ns - k)
        self.counts["ticks"] += 1
        self._last_tick_ns = k
        if halt != HALT_NONE:
            self._halt_publish(k, halt)
            return
        q, qd = js
        try:
            if prepared is None or prepared[0] != k:
                prepared = (k, self.controller.prepare(k * 1e-9, q, qd, base_view=self._base_view(k)))
            out = self.controller.finish(prepared[1], *(tm if tm is not None else (None, None)))
        except Exception as e:  # a bug in a law must stop the arm, not the node
            self.get_logger().error(f"control law failed at t={k * 1e-9:.3f} s: {e!r}; commanding zero")
            self._halt_publish(k, HALT_BAD_JOINT_STATE)
            return
        self._finish_tick(k, out)

    def _halt_reason(self, t_ns: int, good_joint_state: bool, joint_state_age_ns: int) -> int:
        """Why tick t must bring the arm to rest (HALT_NONE: it need not); ages in the tick's own time."""
        if not good_joint_state:
            return HALT_BAD_JOINT_STATE
        if joint_state_age_ns > self._js_timeout_ns:
            return HALT_JOINT_STATE_STALE
        if self.controller.needs_base:
            if self._base_fed_ns < 0:
                return HALT_NO_BASE
            if t_ns - self._base_fed_ns > self._base_timeout_ns:
                return HALT_BASE_STALE
        return HALT_NONE

    def _finish_tick(self, k: int, out):
        """Book-keeping and publishing of a computed tick (both modes)."""
        if self.halt != HALT_NONE:
            self.get_logger().info(f"resuming control at t={k * 1e-9:.3f} s (was halted: {HALT_NAMES[self.halt]})")
            self.halt = HALT_NONE
            self._publish_diagnostics()
        self._last_status, self._last_info = out.status, out.info
        if out.status.startswith("fallback") or out.status in ("rejected_input", "law_non_finite"):
            self.counts["fallbacks"] += 1
        # Saturation (a joint at its velocity limit) is the arm's own limit, not a fault: counted, visible.
        self.counts["saturated_ticks"] += bool(np.any(np.abs(out.u) >= self.controller.u_max * (1.0 - 1e-3)))
        self._solve_ms.append(out.info.get("solve_time_ms", 0.0))
        self._solve_hist.add(out.info.get("solve_time_ms", 0.0))
        self._ticks_since_diag += 1
        status = (STATUS_DECELERATE_FOR_SINGULARITY if out.near_singularity else
                  STATUS_DECELERATE_FOR_JOINT_LIMIT if out.near_joint_limit else
                  STATUS_SATURATED if out.saturated else STATUS_OK)
        self._publish_tick(k, out.u, out.p_ref_world, out.R_ref_world, out.plan)
        self._set_status(status)
        if (k % self._diag_period_ns == 0) if self.lockstep else (k >= self._next_diag_ns):
            self._next_diag_ns = k + self._diag_period_ns
            self._publish_diagnostics()

    def _halt_publish(self, k: int, reason: int):
        """A tick that brings the arm to rest: the command decelerates within the acceleration limits (a_max·t_c
        per period) to zero, and stays there until the inputs are good again."""
        u = self.controller.decelerate()
        if not np.any(u):
            self.controller.reset()  # at rest: the law starts afresh (warm start, predictor state kept)
        self.counts["halted_ticks"] += 1
        changed = reason != self.halt
        self.halt = reason
        self._last_status = "halted"
        plan = None
        if self._js_good is not None and self.interface in ("twist", "joint_trajectory"):
            plan = self.controller.halt_plan(self._js_good[1], self._js_good[2], k * 1e-9, u)
        self._publish_tick(k, u, None, None, plan)
        self._set_status(HALT_STATUS[reason])
        if changed:
            self.get_logger().warning(f"halted at t={k * 1e-9:.3f} s: {HALT_NAMES[reason]}; decelerating the arm "
                                      "to rest")
            self._publish_diagnostics()

    def _set_status(self, code: int):
        self._status_counts[code] = self._status_counts.get(code, 0) + 1
        changed = code != self.status
        self.status = code
        self.pub_status.publish(self._Int8(data=code))
        if changed and code in (STATUS_DECELERATE_FOR_SINGULARITY,):
            self._warn_throttled(STATUS_TEXT[code])

    # ------------------------------------------------------------------------------------------
    # Output
    # ------------------------------------------------------------------------------------------
    def _publish_tick(self, k: int, u, p_ref, R_ref, plan=None):
        stamp = ns_to_stamp(k)
        cmd = self._cmd_msg  # one object, refilled (publish serializes at once; a resend re-publishes the newest)
        cmd.header.stamp = stamp
        cmd.velocity = array.array("d", np.asarray(u, dtype=float).tobytes())
        ref = None
        if p_ref is not None and np.all(np.isfinite(p_ref)):
            ref = self._PoseStamped()
            ref.header.stamp = stamp
            ref.header.frame_id = "world"
            ref.pose.position.x, ref.pose.position.y, ref.pose.position.z = (float(x) for x in p_ref)
            qx, qy, qz, qw = matrix_to_quat(R_ref)
            o = ref.pose.orientation
            o.x, o.y, o.z, o.w = float(qx), float(qy), float(qz), float(qw)
        extra = []  # the interface's messages: (publisher, message)
        if self.pub_fwd is not None:
            extra.append((self.pub_fwd, self._F64(data=[float(x) for x in u])))
        if self.pub_twist is not None:
            extra.append((self.pub_twist, self._twist_msg(stamp, u, plan)))
        if self.pub_traj is not None:
            extra.append((self.pub_traj, self._trajectory_msg(stamp, k, plan)))
        self._last_msgs = (cmd, ref, extra)
        self._publish(cmd, ref, extra)

    def _twist_msg(self, stamp, u, plan):
        from .command_interfaces import tool_twist

        m = self._TwistStamped()
        m.header.stamp = stamp
        m.header.frame_id = self.p["tool_frame"]
        if plan is not None:
            tw = tool_twist(plan)
            m.twist.linear.x, m.twist.linear.y, m.twist.linear.z = (float(x) for x in tw[:3])
            m.twist.angular.x, m.twist.angular.y, m.twist.angular.z = (float(x) for x in tw[3:])
        return m  # no plan (no joint state ever): a zero twist

    def _trajectory_msg(self, stamp, k: int, plan):
        from builtin_interfaces.msg import Duration
        from trajectory_msgs.msg import JointTrajectoryPoint

        from .command_interfaces import trajectory_points

        m = self._JointTrajectory()
        m.header.stamp = stamp
        m.joint_names = list(self.joint_names)
        if plan is None:
            return m  # no joint state ever: no points, which JTC takes as "stop where you are"
        times, Q, QD = trajectory_points(plan, self.p["t_c"], k * 1e-9)
        for t, q, qd in zip(times, Q, QD):
            pt = JointTrajectoryPoint()
            pt.positions = [float(x) for x in q]
            pt.velocities = [float(x) for x in qd]
            ns = int(round(t * 1e9))
            pt.time_from_start = Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
            m.points.append(pt)
        return m

    def _publish(self, cmd, ref, extra):
        for pub, msg in extra:  # the interface's message before the JointState token (see __init__)
            pub.publish(msg)
        self.pub_cmd.publish(cmd)
        if ref is not None:
            self.pub_ref.publish(ref)

    def _on_diagnostics_timer(self):
        # Only while no tick is answered (waiting, halted, the sim gone): the sim-time schedule covers the rest.
        if self._ticks_since_diag == 0:
            self._publish_diagnostics()
        self._ticks_since_diag = 0

    def _publish_diagnostics(self):
        info = self._last_info
        solve = self._solve_ms[-1000:]
        self._solve_ms = solve
        ctl = self.controller
        values = {
            "controller": ctl.kind,
            "mode": self.p["mode"],
            "status": self._last_status,
            "halt_code": self.halt,
            "halt_reason": HALT_NAMES[self.halt],
            "status_code": self.status,
            "status_text": STATUS_TEXT[self.status],
            "status_ticks": {STATUS_TEXT[c]: n for c, n in sorted(self._status_counts.items())},
            "command_interface": self.interface,
            "condition_number": info.get("condition_number", float("nan")),
            "last_tick_s": self._last_tick_ns * 1e-9 if self._last_tick_ns >= 0 else -1.0,
            "solve_time_ms_last": float(solve[-1]) if solve else 0.0,
            "solve_time_ms_mean": float(np.mean(solve)) if solve else 0.0,
            "solve_time_ms_max": float(np.max(solve)) if solve else 0.0,
            # Percentiles over every solve of the run (the experiment's mpc_solve_ms_p50/p99).
            "solve_time_p50_ms": self._solve_hist.percentile(50),
            "solve_time_p99_ms": self._solve_hist.percentile(99),
            "iterations": info.get("iterations", 0),
            "active_constraints": info.get("active_constraints", 0),
            "prediction_nrmse": info.get("prediction_nrmse", float("nan")),
            "prediction_nrmse_dof": info.get("prediction_nrmse_dof", []),
            "prediction_n": info.get("prediction_n", 0),
            "predictor": info.get("predictor", ""),
            "predictor_fallbacks": info.get("predictor_fallbacks", 0),
            "mpc_failures": info.get("mpc_failures", 0),
            "T_m_source": info.get("T_m_source", "n/a"),
            "T_m_fallbacks": ctl.T_m_fallbacks,
            "T_m_gated_steps": ctl.T_m_gated,
            "command_clamps": ctl.clamps,
            "observer_absent": self._observer_absent,
            "base_age_s": (self._last_tick_ns - self._base_fed_ns) * 1e-9 if self._base_fed_ns >= 0 else -1.0,
        }
        values.update(self.counts)
        if self.halt != HALT_NONE:
            level, message = ERROR, f"halted: {HALT_NAMES[self.halt]}"
        elif self.counts["fallbacks"] or ctl.T_m_fallbacks or self.counts["T_m_stale_ticks"]:
            level, message = WARN, f"running ({self._last_status}); fallbacks or stale inputs counted"
        elif self.status in (STATUS_DECELERATE_FOR_SINGULARITY, STATUS_DECELERATE_FOR_JOINT_LIMIT):
            level, message = WARN, f"{STATUS_TEXT[self.status]} ({self._last_status})"
        else:
            level, message = OK, f"running ({self._last_status})"
        self.pub_diag.publish(diagnostic_array(max(self._last_tick_ns, 0), self.get_name(), "arm_mpc_controller",
                                               level, message, values))

    _warn_last = 0.0

    def _warn_throttled(self, text: str):
        now = self._wall()
        if now - self._warn_last > 5.0:
            self._warn_last = now
            self.get_logger().warning(text + " (counted in /diagnostics; further ones for 5 s not logged)")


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
