"""The command interfaces a real Gen3 takes, on the robot's side (pure: numpy, no rclpy).

sim_node's ``command_interface`` picks one; the controllers import the frame conversions from here, so both
sides use the same ones.

- ``joint_velocity`` / ``forward_velocity``: 7 joint velocities [rad/s] in the URDF's order, to the drive through
  the low-level command path (gen3_sim.command_path.CommandPath).
- ``twist``: ros2_kortex's twist controller. A twist [v; w] of the tool frame (end_effector_link) origin, both
  expressed in the TOOL frame, relative to base_link. Kinova's high-level API takes it at about 40 Hz (the
  CommandPath's hold) and the robot converts it to joint velocities itself at every cycle with its current joint
  positions: rotated to base_link by the tool's rotation R0, then damped least squares
  u = Jᵀ(JJᵀ + λ²I)⁻¹ ẋ (:class:`TwistDrive`). Kinova does not publish its conversion: DLS is our model of it.
- ``joint_trajectory``: ros2_control's joint_trajectory_controller on the position interface
  (:class:`TrajectoryFollower`): cubic Hermite interpolation of the points' positions and velocities, and a position
  servo on the velocity-commanded drive, q̇_d(t) + K_p (q_d(t) − q).

Twists are [v; w] (linear, then angular), as usv_arm_common.model's Jacobian rows: v is the velocity of
end_effector_link's origin, J = Gen3Model.jacobian / fk_jacobian is in base_link axes (LOCAL_WORLD_ALIGNED).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np

from usv_arm_common.command_interfaces import base_twist_from_tool

from .command_path import CommandPath


def resolved_rate(J, twist_base, damping) -> np.ndarray:
    """Joint velocities (7) for a tool twist [v; w] in base_link axes by damped least squares,
    u = Jᵀ(JJᵀ + λ²I)⁻¹ ẋ, with J the 6x7 Jacobian (rows [v; w], base_link axes) and λ = ``damping``."""
    J = np.asarray(J, dtype=float)
    x = np.asarray(twist_base, dtype=float).reshape(6)
    A = J @ J.T
    A[np.diag_indices(6)] += float(damping) ** 2
    return J.T @ np.linalg.solve(A, x)


class TwistDrive:
    """The robot's twist controller: ``submit`` a tool-frame twist at sim time t (through the path: the transport
    delay and the 40 Hz hold), ``velocity(t, q)`` the joint velocities the robot commands its drives at t."""

    def __init__(self, model, path: CommandPath, damping: float):
        self.model, self.path, self.damping = model, path, float(damping)

    def submit(self, t_ns: int, twist_tool) -> int:
        return self.path.submit(t_ns, np.asarray(twist_tool, dtype=float).reshape(6))

    def velocity(self, t_ns: int, q):
        """(joint velocities, the held twist's effect time), or (None, None) before the first twist."""
        tw, t_eff = self.path.at(t_ns)
        if tw is None:
            return None, None
        _, R0, J = self.model.fk_jacobian(q)
        return resolved_rate(J, base_twist_from_tool(R0, tw), self.damping), t_eff


@dataclass(frozen=True)
class Trajectory:
    """A joint trajectory in the URDF's joint order. ``start_ns``: its start time (header.stamp; 0 = on arrival);
    ``times_ns``: each point's time_from_start, strictly increasing, >= 0."""

    start_ns: int
    times_ns: np.ndarray      # (n,) int64
    positions: np.ndarray     # (n, 7) [rad]
    velocities: np.ndarray    # (n, 7) [rad/s]

    def sample(self, t_ns: int) -> tuple[np.ndarray, np.ndarray]:
        """(q_d, q̇_d) at t_ns after the start. Between points: cubic Hermite of positions and velocities (as
        joint_trajectory_controller with both given). Before the first point: its position extrapolated back
        along its velocity; after the last: its position, at rest."""
        ts, P, V = self.times_ns, self.positions, self.velocities
        if t_ns < ts[0]:
            return P[0] + V[0] * ((t_ns - ts[0]) * 1e-9), V[0].copy()
        if t_ns >= ts[-1]:
            return P[-1].copy(), np.zeros(P.shape[1])
        i = int(np.searchsorted(ts, t_ns, side="right")) - 1
        h = (ts[i + 1] - ts[i]) * 1e-9
        s = (t_ns - ts[i]) / (ts[i + 1] - ts[i])
        s2, s3 = s * s, s * s * s
        p0, p1, m0, m1 = P[i], P[i + 1], V[i] * h, V[i + 1] * h
        q = (2 * s3 - 3 * s2 + 1) * p0 + (s3 - 2 * s2 + s) * m0 + (-2 * s3 + 3 * s2) * p1 + (s3 - s2) * m1
        dq = ((6 * s2 - 6 * s) * p0 + (3 * s2 - 4 * s + 1) * m0 + (-6 * s2 + 6 * s) * p1 + (3 * s2 - 2 * s) * m1) / h
        return q, dq


def trajectory_from_points(joint_names: Sequence[str], points: Iterable, urdf_names: Sequence[str],
                           start_ns: int = 0) -> Trajectory:
    """A Trajectory from a JointTrajectory's content: ``joint_names`` in any order (all of ``urdf_names``, once
    each), ``points`` as (positions, velocities, time_from_start_ns). Raises ValueError saying what is wrong."""
    names = list(joint_names)
    if len(set(names)) != len(names):
        raise ValueError("duplicate joint names")
    unknown = [n for n in names if n not in urdf_names]
    if unknown:
        raise ValueError(f"unknown joints {unknown}; expected {list(urdf_names)}")
    missing = [n for n in urdf_names if n not in names]
    if missing:
        raise ValueError(f"missing joints {missing} (all {len(urdf_names)} required)")
    order = [names.index(n) for n in urdf_names]
    P, V, T = [], [], []
    for k, (pos, vel, t) in enumerate(points):
        pos, vel = list(pos), list(vel)
        if len(pos) != len(names) or len(vel) != len(names):
            raise ValueError(f"point {k}: {len(pos)} positions and {len(vel)} velocities for {len(names)} joints "
                             "(both required)")
        P.append([pos[j] for j in order])
        V.append([vel[j] for j in order])
        T.append(int(t))
    if not P:
        raise ValueError("no points")
    P, V, T = np.array(P, dtype=float), np.array(V, dtype=float), np.array(T, dtype=np.int64)
    if not (np.all(np.isfinite(P)) and np.all(np.isfinite(V))):
        raise ValueError("NaN or infinite position or velocity")
    if T[0] < 0 or np.any(np.diff(T) <= 0):
        raise ValueError("time_from_start must be >= 0 and strictly increasing")
    if start_ns < 0:
        raise ValueError("negative start time")
    return Trajectory(int(start_ns), T, P, V)


class TrajectoryFollower:
    """joint_trajectory_controller on a velocity-commanded drive. ``submit(t, trajectory)`` hands it a trajectory
    at sim time t (through the path: the transport delay; its arrival is its start if its start_ns is 0);
    ``velocity(t, q)`` is the drive's command q̇_d(t) + K_p (q_d(t) − q) from the trajectory in force at t.

    In force: of the trajectories that have arrived, the newest whose start time has come; one that arrives
    replaces the one in force from its own start time on (before it, the old one goes on). Past its last point
    a trajectory holds that point's position at rest, so a late or ended trajectory brings the arm to rest
    without a jump."""

    def __init__(self, path: CommandPath, position_gain: float):
        self.path, self.kp = path, float(position_gain)
        self._pending: list[tuple[int, int, Trajectory]] = []  # (arrival, start, trajectory), arrival order
        self._active: tuple[int, Trajectory] | None = None      # (start, trajectory)
        self._seq = 0

    def submit(self, t_ns: int, trajectory: Trajectory) -> int:
        # The path carries each trajectory's sequence number: it orders the arrivals and gives the newest one's
        # effect time (the command timeout's).
        self._seq += 1
        arrival = self.path.submit(t_ns, np.array([float(self._seq)]))
        start = trajectory.start_ns if trajectory.start_ns > 0 else arrival
        self._pending.append((arrival, start, trajectory))
        return arrival

    def desired(self, t_ns: int):
        """((q_d, q̇_d) or None when none is in force yet, the newest arrival's effect time or None)."""
        _, t_eff = self.path.at(t_ns)
        take = None
        for i, (arrival, start, _) in enumerate(self._pending):
            if arrival > t_ns:
                break
            if start <= t_ns:
                take = i
        if take is not None:
            _, start, tr = self._pending[take]
            self._active = (start, tr)
            del self._pending[:take + 1]  # the ones that arrived before it are replaced
        if self._active is None:
            return None, t_eff
        start, tr = self._active
        return tr.sample(t_ns - start), t_eff

    def velocity(self, t_ns: int, q):
        """(joint velocity command or None, the newest arrival's effect time or None)."""
        d, t_eff = self.desired(t_ns)
        if d is None:
            return None, t_eff
        q_d, dq_d = d
        return dq_d + self.kp * (q_d - np.asarray(q, dtype=float)), t_eff


__all__ = ["resolved_rate", "TwistDrive",
           "Trajectory", "trajectory_from_points", "TrajectoryFollower"]
