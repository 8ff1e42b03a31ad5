"""What each command interface is sent: the tool-frame twist against finite differences of the forward
kinematics, the trajectory against the lag model, and the node's messages as a consumer reads them."""
import numpy as np
import pytest

from arm_mpc_controller.command_interfaces import tool_twist, trajectory_points
from arm_mpc_controller.controllers import Plan
from usv_arm_common.rotations import so3_log
from usv_arm_common.model import Q_HOME, load_gen3_model

MODEL = load_gen3_model()


def _plan(u, q=Q_HOME, qd=None, t_act=0.002, n=20):
    q = np.asarray(q, dtype=float)
    _, R0, J = MODEL.fk_jacobian(q)
    return Plan(t_act, q, np.zeros(7) if qd is None else np.asarray(qd, dtype=float), R0, J,
                np.repeat(np.asarray(u, dtype=float)[None, :], n, axis=0), np.full(7, 0.05))


def test_the_twist_is_the_tool_frames_own_motion_in_tool_axes():
    rng = np.random.default_rng(1)
    for _ in range(5):
        q = np.asarray(Q_HOME) + rng.uniform(-0.3, 0.3, 7)
        u = rng.uniform(-0.2, 0.2, 7)
        tw = tool_twist(_plan(u, q))
        # independent of the Jacobian: the flange's displacement over a small step, seen from the tool itself
        h = 1e-6
        p0, R0 = MODEL.fk(q)
        p1, R1 = MODEL.fk(q + u * h)
        v_tool = R0.T @ (p1 - p0) / h
        w_tool = so3_log(R0.T @ R1) / h
        assert np.allclose(tw[:3], v_tool, atol=1e-5) and np.allclose(tw[3:], w_tool, atol=1e-5)


def test_the_trajectory_is_the_commanded_path_from_the_instant_the_command_acts():
    u = np.array([0.1, -0.05, 0.02, 0.0, 0.2, -0.1, 0.05])
    plan = _plan(u, qd=np.full(7, 0.03), t_act=0.012)
    plan.u[3:] = 2 * u  # a later move of the plan
    times, Q, QD = trajectory_points(plan, 0.01, 0.010)
    assert times.shape == (21,) and np.allclose(times, 0.002 + 0.01 * np.arange(21))
    assert np.allclose(Q[0], Q_HOME)  # where the arm is when the command acts: no jump
    assert np.allclose(QD[:3], u) and np.allclose(QD[4:], 2 * u) and np.allclose(QD[3], 2 * u)
    # positions and velocities agree (what a JTC's spline needs): each segment's mean velocity is the mean of
    # its end velocities
    assert np.allclose(np.diff(Q, axis=0) / 0.01, 0.5 * (QD[1:] + QD[:-1]))
