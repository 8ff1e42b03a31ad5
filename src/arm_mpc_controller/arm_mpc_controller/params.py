"""The parameters of mpc_node, ik_node and dls_node: the table (defaults, documentation, checks) and what is
built from its values (the law's configuration, the task's reference, the oracle's track).

No rclpy here: the benches, the experiment and docs/generate_parameters.py read the table and build the
controllers' configuration without ROS.
"""
from __future__ import annotations

import dataclasses
import math

from usv_arm_common.command_interfaces import INTERFACES, TOOL_FRAME
from usv_arm_common.model import ACCELERATION_LIMITS, Q_HOME, VELOCITY_LIMITS
from usv_arm_common.node_utils import Param, each, non_negative, one_of, positive
from usv_arm_common.slow_frame import SlowFrameParams

from .baselines import DLS_DAMPING, DLS_GAIN, JT_GAIN_POS, JT_GAIN_ROT
from .controllers import KINDS, ControllerConfig
from .mpc import MPCParams
from .predictor import PredictorParams
from .reference import BaseOffset, ReferenceParams

U_MAX = tuple(float(x) for x in VELOCITY_LIMITS)  # the Gen3 URDF's joint velocity limits [rad/s]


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
    "u_max": Param(list(U_MAX), "Joint velocity limits u_max [rad/s], at most the Gen3 URDF's", _within(U_MAX), dynamic=True),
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
    "compensate": Param("full", "full: hold the pose in the reference frame; attitude_only: the circle rides with "
                        "the vessel's translation", one_of("full", "attitude_only")),
    "reference_frame": Param("slow", "the frame the task is set in: slow (the vessel's slow motion, its mean "
                             "position, course and height from the base estimate: the waves are compensated, the "
                             "course followed; usv_arm_common.slow_frame) or world", one_of("slow", "world")),
    "slow_frame_position_time_constant_s": Param(60.0, "slow frame: time constant of the mean position and "
                                                 "velocity [s] (passes about 2/(w tau) of the waves at w)", positive),
    "slow_frame_heading_time_constant_s": Param(5.0, "slow frame: time constant of the course and its rate [s]",
                                                positive),
    "slow_frame_height_time_constant_s": Param(60.0, "slow frame: time constant of the mean height [s]", positive),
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
    "timing_topic": Param("~/timing", "Real time: per tick, std_msgs/Float64MultiArray [stamp, newest input "
                          "received, command published] (usv_arm_common.timing; '' = none)"),
    "test_compute_delay_s": Param(0.0, "Test hook: each real-time tick first sleeps this long, a computer that "
                                  "is slow on purpose (its misses must show as compute); 0 on a robot [s]",
                                  lambda v: None if v >= 0 else "a number >= 0", range=(0.0, 1.0)),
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
    """The parameter table of one executable: PARAMS with its own default law."""
    spec = dict(PARAMS)
    spec["controller"] = dataclasses.replace(spec["controller"], default=DEFAULT_CONTROLLER.get(node_name, "mpc"))
    return spec


def reference_from_params(v: dict) -> ReferenceParams:
    """The task (the reference's circle, period, yaw and what is compensated) from parameter values: what the
    controller tracks and what the evaluation scores every run against."""
    return ReferenceParams(center_world=tuple(v["reference_center_world"]), radius=v["reference_radius"],
                           period=v["reference_period"], start_angle=v["reference_start_angle"],
                           yaw_mode=v["reference_yaw_mode"], yaw_offset=v["reference_yaw_offset"],
                           frame=v["reference_frame"],
                           slow=SlowFrameParams(v["slow_frame_position_time_constant_s"],
                                                v["slow_frame_heading_time_constant_s"],
                                                v["slow_frame_height_time_constant_s"]),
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
