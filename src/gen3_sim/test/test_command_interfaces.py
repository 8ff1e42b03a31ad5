"""The robot's side of the command interfaces (gen3_sim.command_interfaces), on the arm without ROS: frames, the
resolved-rate conversion, the twist drive, the trajectory follower."""
import numpy as np
import pytest

from gen3_sim.command_interfaces import TrajectoryFollower, TwistDrive, resolved_rate, trajectory_from_points
from usv_arm_common.command_interfaces import base_twist_from_tool, tool_twist_from_base
from gen3_sim.command_path import CommandPath
from gen3_sim.dynamics import ArmOnMovingBase
from usv_arm_common.rotations import rpy_matrix
from usv_arm_common.model import Q_HOME, load_gen3_model

MS = 1_000_000
NAMES = [f"joint_{i}" for i in range(1, 8)]


def _run(arm, velocity, t0_ns, steps):
    """Step the arm with velocity(t, q) (None: rest); returns the times and positions after each step."""
    ts, qs = [], []
    t = t0_ns
    for _ in range(steps):
        v = velocity(t, arm.q)
        arm.step(np.zeros(7) if v is None else v)
        t += MS
        ts.append(t)
        qs.append(arm.q.copy())
    return np.array(ts), np.array(qs)


def test_tool_and_base_twists_round_trip():
    R0 = rpy_matrix([0.3, -1.1, 2.0])
    x = np.array([0.1, -0.2, 0.3, 0.4, -0.5, 0.6])
    tool = tool_twist_from_base(R0, x)
    assert np.allclose(tool[:3], R0.T @ x[:3]) and np.allclose(tool[3:], R0.T @ x[3:])
    assert np.allclose(base_twist_from_tool(R0, tool), x, atol=1e-15)
    assert np.allclose(tool_twist_from_base(R0, base_twist_from_tool(R0, x)), x, atol=1e-15)
    # the tool's own z axis, written in the tool frame, is R0's third column in base_link
    assert np.allclose(base_twist_from_tool(R0, [0, 0, 1, 0, 0, 0])[:3], R0[:, 2])


def test_resolved_rate_reproduces_the_task_space_twist():
    m = load_gen3_model()
    q = Q_HOME + np.array([0.1, -0.2, 0.15, 0.1, -0.3, 0.2, 0.1])
    J = m.jacobian(q)
    x = np.array([0.02, -0.01, 0.03, 0.1, -0.05, 0.08])
    assert np.allclose(J @ resolved_rate(J, x, 1e-6), x, atol=1e-9)
    # the damping trades a little accuracy for bounded velocities near singularities
    u = resolved_rate(J, x, 0.01)
    assert np.linalg.norm(J @ u - x) < 0.01 * np.linalg.norm(x)
    # the minimum-norm solution: nothing in J's null space
    assert np.allclose(u, J.T @ np.linalg.solve(J @ J.T + 1e-4 * np.eye(6), x))


def test_twist_drive_moves_the_tool_along_its_own_z_axis_at_the_commanded_speed():
    m = load_gen3_model()
    arm = ArmOnMovingBase(m)
    drive = TwistDrive(m, CommandPath(hold_period_s=0.025), damping=0.01)
    for k in range(60):  # the controller's 100 Hz, the robot's 40 Hz hold
        drive.submit(k * 10 * MS, [0.0, 0.0, 0.01, 0.0, 0.0, 0.0])
    _, R_start = m.fk(arm.q)
    ts, qs = _run(arm, lambda t, q: drive.velocity(t, q)[0], 0, 600)
    p = np.array([m.fk(q)[0] for q in qs[-201:]])
    v = (p[-1] - p[0]) / 0.2  # over the last 0.2 s, after the hold and the lag settled
    assert np.linalg.norm(v) == pytest.approx(0.01, rel=0.03)
    assert np.degrees(np.arccos(v @ R_start[:, 2] / np.linalg.norm(v))) < 2.0
    assert np.degrees(np.arccos((np.trace(R_start.T @ m.fk(qs[-1])[1]) - 1) / 2)) < 0.5  # no rotation asked


def test_trajectory_hermite_interpolates_positions_and_velocities():
    # A cubic in time is reproduced exactly from its values and slopes at the points.
    c = np.array([0.2, -0.1, 0.05, 0.3, 0.0, -0.2, 0.1])
    f = lambda t: Q_HOME + c * (t - t ** 3 / 3)  # noqa: E731
    df = lambda t: c * (1 - t ** 2)  # noqa: E731
    times = [0.0, 0.4, 1.0]
    tr = trajectory_from_points(NAMES, [(f(t), df(t), round(t * 1e9)) for t in times], NAMES, start_ns=0)
    for t in (0.0, 0.1, 0.4, 0.77, 0.999):
        q, dq = tr.sample(round(t * 1e9))
        assert np.allclose(q, f(t), atol=1e-12) and np.allclose(dq, df(t), atol=1e-9)
    q, dq = tr.sample(round(1.5e9))  # past the end: the last position, at rest
    assert np.array_equal(q, f(1.0)) and not dq.any()
    tr2 = trajectory_from_points(NAMES, [(f(0.4), df(0.4), 400 * MS)], NAMES)
    q, dq = tr2.sample(100 * MS)  # before the first point: extrapolated back along its velocity
    assert np.allclose(q, f(0.4) - 0.3 * df(0.4)) and np.allclose(dq, df(0.4))


def test_trajectory_joint_names_in_any_order_and_bad_ones_rejected():
    rng = np.random.default_rng(1)
    order = list(rng.permutation(7))
    shuffled = [NAMES[i] for i in order]
    pos = Q_HOME + 0.1 * np.arange(7)
    vel = 0.01 * np.arange(7)
    tr = trajectory_from_points(shuffled, [(pos[order], vel[order], 0)], NAMES)
    assert np.array_equal(tr.positions[0], pos) and np.array_equal(tr.velocities[0], vel)
    bad = {
        "missing": (NAMES[:6], [(pos[:6], vel[:6], 0)]),
        "unknown": (NAMES[:6] + ["joint_9"], [(pos, vel, 0)]),
        "duplicate": (NAMES[:6] + ["joint_1"], [(pos, vel, 0)]),
        "no velocities": (NAMES, [(pos, [], 0)]),
        "times": (NAMES, [(pos, vel, 100 * MS), (pos, vel, 100 * MS)]),
        "nan": (NAMES, [(pos * np.nan, vel, 0)]),
        "empty": (NAMES, []),
    }
    for what, (names, points) in bad.items():
        with pytest.raises(ValueError):
            trajectory_from_points(names, points, NAMES)
            pytest.fail(what)


def _follower():
    return TrajectoryFollower(CommandPath(), position_gain=5.0)


def _cmd(follower):
    return lambda t, q: follower.velocity(t, q)[0]


def _smooth(t, A=0.1, w=2 * np.pi * 0.25):
    """q_home + A (1 - cos w t) on every joint (starts at rest) and its rate."""
    return Q_HOME + A * (1 - np.cos(w * t)) * np.ones(7), A * w * np.sin(w * t) * np.ones(7)


def test_a_trajectory_is_tracked():
    arm, fol = ArmOnMovingBase(), _follower()
    times = np.arange(0.0, 2.001, 0.05)
    fol.submit(0, trajectory_from_points(NAMES, [(*_smooth(t), round(t * 1e9)) for t in times], NAMES))
    ts, qs = _run(arm, _cmd(fol), 0, 2000)
    want = np.array([_smooth(t * 1e-9)[0] for t in ts])
    err = np.abs(qs - want).max(axis=1)
    # within 5 % of the 0.1 rad amplitude: the 50 ms lag, corrected by K_p = 5 /s, and the joints' coupling
    assert err.max() < 5e-3


def test_a_late_trajectory_brings_the_arm_to_rest_without_a_jump():
    arm, fol = ArmOnMovingBase(), _follower()
    ramp = [(Q_HOME + 0.2 * t * np.ones(7), 0.2 * np.ones(7), round(t * 1e9)) for t in (0.0, 5.0)]
    fol.submit(0, trajectory_from_points(NAMES, ramp, NAMES))
    _run(arm, _cmd(fol), 0, 500)  # moving at 0.2 rad/s on every joint
    assert np.allclose(arm.v, 0.2, atol=0.03)
    # stamped 0.4 s in the past, its points 0 and 0.3 s after that: all past. It ends where the arm is now.
    here, speed = arm.q.copy(), np.abs(arm.v)
    late = [(here - 0.06, 0.2 * np.ones(7), 0), (here, 0.2 * np.ones(7), 300 * MS)]
    fol.submit(500 * MS, trajectory_from_points(NAMES, late, NAMES, start_ns=100 * MS))
    ts, qs = _run(arm, _cmd(fol), 500 * MS, 1000)
    steps = np.abs(np.diff(np.vstack([here, qs]), axis=0))
    assert np.all(steps <= speed * 1e-3 * 1.01)  # no joint ever faster than it was going: no jump
    # at rest (what is left: the servo integrators' slow pole) and at its last point
    assert np.abs(arm.v).max() < 0.025 * 0.2 and np.abs(arm.q - here).max() < 3e-3


def test_a_future_trajectory_waits_for_its_start_and_then_replaces_the_old_one():
    m = load_gen3_model()
    arm, fol = ArmOnMovingBase(m), _follower()
    t_start = 300 * MS
    move = [(Q_HOME, np.zeros(7), 0), (Q_HOME + 0.05, np.zeros(7), 500 * MS)]
    fol.submit(0, trajectory_from_points(NAMES, move, NAMES, start_ns=t_start))  # arrives now, starts at 0.3 s
    ts, qs = _run(arm, _cmd(fol), 0, 300)
    assert np.abs(qs - Q_HOME).max() < 1e-3  # waited (the servo holds the arm; gravity sags it a little)
    ts, qs = _run(arm, _cmd(fol), 300 * MS, 1200)
    assert np.abs(arm.q - (Q_HOME + 0.05)).max() < 2e-3  # then went there
    # a new one stamped in the future: the one in force goes on until its start
    fol2 = _follower()
    arm2 = ArmOnMovingBase(m)
    fol2.submit(0, trajectory_from_points(NAMES, [(Q_HOME, 0.1 * np.ones(7), 0),
                                                  (Q_HOME + 0.1, 0.1 * np.ones(7), 1_000_000_000)], NAMES))
    hold = arm2.q.copy()
    fol2.submit(100 * MS, trajectory_from_points(NAMES, [(hold, np.zeros(7), 0)], NAMES, start_ns=400 * MS))
    _run(arm2, _cmd(fol2), 0, 400)
    assert np.allclose(arm2.v, 0.1, atol=0.03)  # still on the first one at 0.4 s
    _run(arm2, _cmd(fol2), 400 * MS, 1500)
    assert np.abs(arm2.v).max() < 1e-3 and np.abs(arm2.q - hold).max() < 2e-3  # the second one took over
