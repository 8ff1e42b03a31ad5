"""The command interfaces a real Gen3 takes, as both sides see them (pure: numpy, no rclpy): their names, the
frame a twist is expressed in, and the twist's frame change. The robot's side of each (the drives that follow
them) is the simulator's (gen3_sim.command_interfaces); the controllers' side is arm_mpc_controller's.

Twists are [v; w] (linear, then angular), as the model's Jacobian rows: v is the velocity of end_effector_link's
origin, J = Gen3Model.jacobian / fk_jacobian is in base_link axes (LOCAL_WORLD_ALIGNED).
"""
from __future__ import annotations

import numpy as np

from .model import END_EFFECTOR_FRAME

INTERFACES = ("joint_velocity", "forward_velocity", "twist", "joint_trajectory")
TOOL_FRAME = END_EFFECTOR_FRAME  # the frame a twist command is expressed in (header.frame_id; "" means it too)


def tool_twist_from_base(R0, twist_base) -> np.ndarray:
    """[v; w] in base_link axes -> the same twist in tool axes (R0ᵀ v, R0ᵀ w); R0 = the tool's rotation in
    base_link."""
    R0 = np.asarray(R0, dtype=float)
    x = np.asarray(twist_base, dtype=float).reshape(6)
    return np.concatenate([R0.T @ x[:3], R0.T @ x[3:]])


def base_twist_from_tool(R0, twist_tool) -> np.ndarray:
    """[v; w] in tool axes -> base_link axes (R0 v, R0 w): the inverse of :func:`tool_twist_from_base`."""
    R0 = np.asarray(R0, dtype=float)
    x = np.asarray(twist_tool, dtype=float).reshape(6)
    return np.concatenate([R0 @ x[:3], R0 @ x[3:]])
