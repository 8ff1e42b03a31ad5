"""What each command interface of a real Gen3 is sent, from one step's plan (pure: no rclpy).

The controller always publishes its stamped joint-velocity command (sensor_msgs/JointState: the observer pairs
the joint states with it, the recording keeps it); ``command_interface`` adds what the arm is driven through:

* ``joint_velocity``   nothing more (a driver that takes the JointState, as gen3_sim does).
* ``forward_velocity`` std_msgs/Float64MultiArray, the 7 joint velocities in the URDF's joint order, for
                       ros2_control's forward command controller (the velocity path of ros2_kortex).
* ``twist``            geometry_msgs/TwistStamped in the tool frame, for ros2_kortex's twist controller, which
                       hands it to Kinova's high-level twist command (about 40 Hz, the robot's own resolved rate):
                       the plan's first command mapped through the Jacobian, J u, turned into tool axes.
* ``joint_trajectory`` trajectory_msgs/JointTrajectory for ros2_kortex's joint_trajectory_controller (position
                       interface, 1 kHz low-level servoing): the joint path the plan's commands ask for, one point
                       per control period over the horizon from the instant the command acts: velocities = the
                       planned commands, positions = their integral from where the arm is then. Not the lagged
                       response the MPC predicts: the drive adds its own lag to whatever it is asked, and asked
                       for the lagged path the arm lagged twice and the IK fell into a limit cycle. Stamped with
                       the tick, so a message that arrives late is sampled where the arm already is in time (JTC
                       skips what is past), never jumped to its first point.
The frame conversion base_link <-> tool is gen3_sim.command_interfaces' (the robot's side uses the same).
"""
from __future__ import annotations

import numpy as np

# The interfaces and the tool frame are the robot's side's (gen3_sim), which this module must agree with.
from usv_arm_common.command_interfaces import tool_twist_from_base


def tool_twist(plan) -> np.ndarray:
    """[v; w] of the tool frame in tool axes (m/s, rad/s) that the plan's first command asks for."""
    return tool_twist_from_base(plan.R0, plan.J @ plan.u[0])


def trajectory_points(plan, t_c: float, t_stamp: float):
    """(time_from_start (N+1,) [s], positions (N+1, 7) [rad], velocities (N+1, 7) [rad/s]) of the plan: from the
    arm's position at plan.t_act, one point per period, each with the command planned for the period it starts
    (the last one held) and the position its trapezoid integral reaches; times measured from t_stamp (the
    message's header stamp)."""
    u = np.asarray(plan.u, dtype=float)
    QD = np.vstack([u, u[-1:]])
    Q = np.asarray(plan.q, dtype=float) + np.vstack([np.zeros((1, u.shape[1])),
                                                      np.cumsum(0.5 * (QD[1:] + QD[:-1]) * t_c, axis=0)])
    times = (plan.t_act - t_stamp) + t_c * np.arange(len(QD))
    return times, Q, QD
