"""The controller node's messages: what is read from each input and how each output is built.

Message types only (no rclpy): the layouts a driver, the sim, the observer and a recording rely on
(docs/interfaces.md). Inputs are matched to the law's joints by name.
"""
from __future__ import annotations

import array
import math

import numpy as np
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import PoseStamped, TwistStamped
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from usv_arm_common.node_utils import ERROR, OK, WARN, diagnostic_array
from usv_arm_common.rotations import matrix_to_quat

from .command_interfaces import tool_twist, trajectory_points
from .status import HALT_NAMES, HALT_NONE, STATUS_DECELERATE_FOR_JOINT_LIMIT, STATUS_DECELERATE_FOR_SINGULARITY, STATUS_TEXT

# ----------------------------------------------------------------------------------------------
# Inputs
# ----------------------------------------------------------------------------------------------


def parse_joint_state(msg, joint_names: list):
    """(q, qd) in joint_names order, matched by name; (None, None) if a joint is missing or a value non-finite."""
    n = len(joint_names)
    pos, vel = msg.position, msg.velocity
    if msg.name == joint_names and len(pos) == n and len(vel) == n:  # the sim's own layout: no lookup
        q, qd = np.array(pos, dtype=float), np.array(vel, dtype=float)
    else:
        idx = {name: i for i, name in enumerate(msg.name)}
        try:
            sel = [idx[name] for name in joint_names]
            q = np.array([pos[i] for i in sel], dtype=float)
            qd = np.array([vel[i] for i in sel], dtype=float)
        except (KeyError, IndexError):
            return None, None
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
        return None, None
    return q, qd


def joint_state_good(msg, joint_names: list) -> bool:
    """Every joint named, with a finite position and velocity (the test of parse_joint_state, cheaper)."""
    n = len(joint_names)
    pos, vel = msg.position, msg.velocity
    if msg.name == joint_names and len(pos) == n and len(vel) == n:  # the sim's own layout
        return all(map(math.isfinite, pos)) and all(map(math.isfinite, vel))
    return parse_joint_state(msg, joint_names)[0] is not None


def pose_values(msg) -> tuple:
    """(x, y, z, qx, qy, qz, qw) of a PoseStamped."""
    p, o = msg.pose.position, msg.pose.orientation
    return (p.x, p.y, p.z, o.x, o.y, o.z, o.w)


def twist_values(msg) -> tuple:
    """(vx, vy, vz, wx, wy, wz) of a TwistStamped."""
    lin, ang = msg.twist.linear, msg.twist.angular
    return (lin.x, lin.y, lin.z, ang.x, ang.y, ang.z)


def accel_values(msg) -> tuple:
    """(ax, ay, az, dwx, dwy, dwz) of an AccelStamped."""
    a, b = msg.accel.linear, msg.accel.angular
    return (a.x, a.y, a.z, b.x, b.y, b.z)


def parse_time_constants(msg, joint_names: list):
    """(T_m, its std or None) in joint_names order from the observer's JointState (position = T_m, velocity = its
    standard deviation, absent in the simulator's exact T_m); None if a joint is missing or a value is bad."""
    idx = {n: i for i, n in enumerate(msg.name)}
    try:
        tm = np.array([msg.position[idx[n]] for n in joint_names], dtype=float)
        good = bool(np.all(np.isfinite(tm)) and np.all(tm > 0))
        if len(msg.velocity) == len(msg.name):
            sd = np.array([msg.velocity[idx[n]] for n in joint_names], dtype=float)
            good = good and bool(np.all(np.isfinite(sd)) and np.all(sd >= 0))
            tm = (tm, sd)
        else:
            tm = (tm, None)
    except (KeyError, IndexError):
        good = False
    return tm if good else None


# ----------------------------------------------------------------------------------------------
# Outputs
# ----------------------------------------------------------------------------------------------


def fill_command(cmd, stamp, u) -> None:
    """The stamped joint-velocity command (one JointState object, refilled: publish serializes at once)."""
    cmd.header.stamp = stamp
    cmd.velocity = array.array("d", np.asarray(u, dtype=float).tobytes())


def reference_pose(stamp, p_ref, R_ref):
    """The reference pose in world, or None when there is none (a halt) or it is not finite."""
    if p_ref is None or not np.all(np.isfinite(p_ref)):
        return None
    ref = PoseStamped()
    ref.header.stamp = stamp
    ref.header.frame_id = "world"
    ref.pose.position.x, ref.pose.position.y, ref.pose.position.z = (float(x) for x in p_ref)
    qx, qy, qz, qw = matrix_to_quat(R_ref)
    o = ref.pose.orientation
    o.x, o.y, o.z, o.w = float(qx), float(qy), float(qz), float(qw)
    return ref


def forward_command(u) -> Float64MultiArray:
    """The 7 joint velocities for a forward command controller (URDF joint order, no stamp)."""
    return Float64MultiArray(data=[float(x) for x in u])


def twist_command(stamp, tool_frame: str, plan) -> TwistStamped:
    """The tool-frame twist the plan's first command asks for; no plan (no joint state ever): a zero twist."""
    m = TwistStamped()
    m.header.stamp = stamp
    m.header.frame_id = tool_frame
    if plan is not None:
        tw = tool_twist(plan)
        m.twist.linear.x, m.twist.linear.y, m.twist.linear.z = (float(x) for x in tw[:3])
        m.twist.angular.x, m.twist.angular.y, m.twist.angular.z = (float(x) for x in tw[3:])
    return m


def trajectory_command(stamp, joint_names: list, plan, t_c: float, t_stamp: float) -> JointTrajectory:
    """The plan's joint path from the instant it acts; no plan (no joint state ever): no points, which
    joint_trajectory_controller takes as "stop where you are"."""
    m = JointTrajectory()
    m.header.stamp = stamp
    m.joint_names = list(joint_names)
    if plan is None:
        return m
    times, Q, QD = trajectory_points(plan, t_c, t_stamp)
    for t, q, qd in zip(times, Q, QD):
        pt = JointTrajectoryPoint()
        pt.positions = [float(x) for x in q]
        pt.velocities = [float(x) for x in qd]
        ns = int(round(t * 1e9))
        pt.time_from_start = Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
        m.points.append(pt)
    return m


def diagnostics(core, node_name: str):
    """/diagnostics of a ControllerNode's core: its law, status, halt, solve times, prediction, counters."""
    info = core.last_info
    solve = core.recent_solve_ms()
    ctl = core.controller
    inp = core.inputs
    values = {
        "controller": ctl.kind,
        "mode": core.p["mode"],
        "status": core.last_status,
        "halt_code": core.halt,
        "halt_reason": HALT_NAMES[core.halt],
        "status_code": core.status,
        "status_text": STATUS_TEXT[core.status],
        "status_ticks": {STATUS_TEXT[c]: n for c, n in sorted(core.status_counts.items())},
        "command_interface": core.interface,
        "condition_number": info.get("condition_number", float("nan")),
        "last_tick_s": inp.last_tick_ns * 1e-9 if inp.last_tick_ns >= 0 else -1.0,
        "solve_time_ms_last": float(solve[-1]) if solve else 0.0,
        "solve_time_ms_mean": float(np.mean(solve)) if solve else 0.0,
        "solve_time_ms_max": float(np.max(solve)) if solve else 0.0,
        # Percentiles over every solve of the run (the experiment's mpc_solve_ms_p50/p99).
        "solve_time_p50_ms": core.solve_hist.percentile(50),
        "solve_time_p99_ms": core.solve_hist.percentile(99),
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
        "observer_absent": inp.observer_absent,
        "base_age_s": (inp.last_tick_ns - inp.base_fed_ns) * 1e-9 if inp.base_fed_ns >= 0 else -1.0,
    }
    values.update(core.counts)
    if core.halt != HALT_NONE:
        level, message = ERROR, f"halted: {HALT_NAMES[core.halt]}"
    elif core.counts["fallbacks"] or ctl.T_m_fallbacks or core.counts["T_m_stale_ticks"]:
        level, message = WARN, f"running ({core.last_status}); fallbacks or stale inputs counted"
    elif core.status in (STATUS_DECELERATE_FOR_SINGULARITY, STATUS_DECELERATE_FOR_JOINT_LIMIT):
        level, message = WARN, f"{STATUS_TEXT[core.status]} ({core.last_status})"
    else:
        level, message = OK, f"running ({core.last_status})"
    return diagnostic_array(max(inp.last_tick_ns, 0), node_name, "arm_mpc_controller", level, message, values)
