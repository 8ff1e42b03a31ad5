"""The IK baselines (arm_mpc_controller.baselines): algebra, limits, and closed loop on the kinematic lag plant."""
import numpy as np
import pinocchio as pin
import pytest

from arm_mpc_controller.baselines import DampedLeastSquaresIK, JacobianTransposeIK, pose_error, scale_to_limits
from usv_arm_common.rotations import so3_log
from usv_arm_common.lag import NOMINAL_T_M, LagJointPlant
from usv_arm_common.model import Q_HOME, load_gen3_model

T_NOM = np.full(7, NOMINAL_T_M)
T_C = 0.01


@pytest.fixture(scope="module")
def model():
    return load_gen3_model()


def moving_reference(t):
    """Task circle seen from a heaving (0.15 m) and rolling (4°) base: position, rotation, twist in base_link."""
    def pose(t):
        th = 2 * np.pi * t / 20.0
        R_u = pin.exp3(np.array([np.radians(4.0) * np.sin(2 * np.pi * t / 6.0), 0.0, 0.0]))
        o_b = np.array([0.0, 0.0, 0.15 * np.sin(2 * np.pi * t / 5.0)]) + R_u @ np.array([0.0, 0.0, 0.3])
        p_w = np.array([0.5 * np.cos(th), 0.5 * np.sin(th), 0.8])
        return R_u.T @ (p_w - o_b), R_u.T @ pin.exp3(np.array([0, 0, th]))
    h = 1e-4
    p, R = pose(t)
    pp, Rp = pose(t + h)
    pm, Rm = pose(t - h)
    return p, R, np.concatenate([(pp - pm) / (2 * h), so3_log(Rp @ Rm.T) / (2 * h)])


def track(model, ctrl, steps, feed_forward):
    plant = LagJointPlant(model.fk_jacobian, Q_HOME, T_NOM)
    u_prev = np.zeros(7)
    ep, er = [], []
    for k in range(steps):
        p, R, J = model.fk_jacobian(plant.q)
        pr, Rr, xd = moving_reference(k * T_C)
        e = pose_error(p, R, pr, Rr)
        ep.append(np.linalg.norm(e[:3]))
        er.append(np.linalg.norm(e[3:]))
        u = ctrl.command(J, e, xd if feed_forward else None, u_prev)
        plant.step(u, T_C)
        u_prev = u
    return np.array(ep), np.array(er)


def test_pose_error_is_position_difference_and_rotation_vector():
    R = pin.exp3(np.array([0.1, -0.2, 0.3]))
    dw = np.array([0.02, 0.01, -0.03])
    e = pose_error([1, 2, 3], R, [1.5, 2, 2], pin.exp3(dw) @ R)
    assert np.allclose(e, np.r_[0.5, 0, -1, dw], atol=1e-12)


def test_jacobian_transpose_law_and_saturation_keeps_direction(model):
    jt = JacobianTransposeIK(10.0, 2.0, model.velocity_limits)
    J = model.jacobian(Q_HOME)
    e = np.array([0.01, -0.02, 0.005, 0.01, 0.0, -0.02])
    assert np.allclose(jt.command(J, e), J.T @ (np.r_[[10.0] * 3, [2.0] * 3] * e))
    # Feed-forward is ignored (the paper's baseline has none).
    assert np.allclose(jt.command(J, e, xdot_ref=np.ones(6)), jt.command(J, e))
    big = 100 * e
    raw = J.T @ (np.r_[[10.0] * 3, [2.0] * 3] * big)
    u = jt.command(J, big)
    assert np.max(np.abs(u) / model.velocity_limits) == pytest.approx(1.0)
    assert np.allclose(u / np.linalg.norm(u), raw / np.linalg.norm(raw))
    assert jt.saturations == 1


def test_dls_feed_forward_gives_the_reference_velocity(model):
    dls = DampedLeastSquaresIK(gain=5.0, damping=0.0, u_max=model.velocity_limits, du_max=np.full(7, 10.0))
    J = model.jacobian(Q_HOME)
    xd = np.array([0.05, -0.02, 0.03, 0.1, -0.05, 0.2])
    u = dls.command(J, np.zeros(6), xd, np.zeros(7))
    assert np.allclose(J @ u, xd, atol=1e-10)
    e = np.array([0.01, 0, 0, 0, 0, 0.02])
    u = dls.command(J, e, xd, np.zeros(7))
    assert np.allclose(J @ u, xd + 5.0 * e, atol=1e-10)


def test_dls_damping_bounds_the_command_at_a_singularity(model):
    q = Q_HOME.copy()
    q[[1, 3, 5]] = 0.0  # arm stretched straight up: singular
    J = model.jacobian(q)
    U, sv, _ = np.linalg.svd(J)
    assert sv[-1] < 1e-3
    e = 0.01 * U[:, -1]  # the direction the arm can (almost) not move in
    raw = DampedLeastSquaresIK(5.0, 0.0, np.full(7, 1e9), np.full(7, 1e9))
    damped = DampedLeastSquaresIK(5.0, 0.05, np.full(7, 1e9), np.full(7, 1e9))
    adaptive = DampedLeastSquaresIK(5.0, 0.05, np.full(7, 1e9), np.full(7, 1e9), manipulability_threshold=0.05)
    u_d = damped.command(J, e, None, np.zeros(7))
    assert np.all(np.isfinite(u_d)) and np.linalg.norm(u_d) < 1.0
    assert np.linalg.norm(adaptive.command(J, e, None, np.zeros(7))) < 1.0
    assert adaptive.last_lambda == pytest.approx(0.05, rel=1e-3)  # w ~ 0: full damping
    u_r = raw.command(J, e, None, np.zeros(7))
    assert not np.all(np.isfinite(u_r)) or np.linalg.norm(u_r) > 100 * np.linalg.norm(u_d)
    # Far from singularities the adaptive λ vanishes.
    adaptive.command(model.jacobian(Q_HOME), e, None, np.zeros(7))
    assert adaptive.last_lambda < 0.05


def test_commands_inside_both_bounds_for_random_inputs(model):
    rng = np.random.default_rng(4)
    u_max, du_max = model.velocity_limits, model.acceleration_limits * T_C
    dls = DampedLeastSquaresIK(u_max=u_max, du_max=du_max)
    jt = JacobianTransposeIK(u_max=u_max, du_max=du_max)
    for i in range(300):
        J = model.jacobian(Q_HOME + rng.uniform(-1.5, 1.5, 7))
        e = rng.normal(0, [0.2] * 3 + [0.5] * 3)
        xd = rng.normal(0, 1.0, 6)
        u_prev = rng.uniform(-1.5, 1.5, 7) * u_max  # sometimes out of range: clipped first
        if i % 25 == 0:
            e[rng.integers(6)] = np.nan
        ref = np.clip(u_prev, -u_max, u_max)
        for ctrl in (dls, jt):
            u = ctrl.command(J, e, xd, u_prev)
            assert np.all(np.isfinite(u))
            assert np.all(np.abs(u) <= u_max + 1e-12)
            assert np.all(np.abs(u - ref) <= du_max + 1e-12)
    assert dls.rejected_inputs == jt.rejected_inputs == 12
    assert dls.rate_limits > 0 and dls.saturations > 0


def test_rate_limit_keeps_the_direction_of_the_change(model):
    du_max = np.full(7, 0.05)
    dls = DampedLeastSquaresIK(u_max=model.velocity_limits, du_max=du_max)
    J = model.jacobian(Q_HOME)
    u_prev = np.full(7, 0.1)
    free = DampedLeastSquaresIK(u_max=model.velocity_limits, du_max=np.full(7, 1e9))
    e = np.array([0.05, 0.02, 0.0, 0.0, 0.1, 0.0])
    target = free.command(J, e, None, u_prev)
    u = dls.command(J, e, None, u_prev)
    d, dt = u - u_prev, target - u_prev
    assert np.max(np.abs(d)) == pytest.approx(0.05)
    assert np.allclose(d / np.linalg.norm(d), dt / np.linalg.norm(dt))


def step_response(model, ctrl, step=0.05, steps=300):
    """x of the end effector over a step of the target along x, on the lag plant."""
    p0, R0 = model.fk(Q_HOME)
    plant = LagJointPlant(model.fk_jacobian, Q_HOME, T_NOM)
    u_prev, xs = np.zeros(7), []
    for _ in range(steps):
        p, R, J = model.fk_jacobian(plant.q)
        xs.append(p[0] - p0[0])
        u_prev = ctrl.command(J, pose_error(p, R, p0 + [step, 0.0, 0.0], R0), None, u_prev)
        plant.step(u_prev, T_C)
    return np.array(xs)


def test_step_responses_at_the_tuned_gains(model):
    """The gains come from tracking the moving reference (bench/ik_gain.py), not from a step; what a step does
    with them: the paper's IK settles; the same gains with the MPC's Δu limit ring (why the paper's IK has no
    such limit here); DLS overshoots at its tracking gain (K·T_m = 0.75 against the joints' lag) and not at 5/s."""
    du_max = model.acceleration_limits * T_C
    for step in (0.05, 0.01):
        xs = step_response(model, JacobianTransposeIK(u_max=model.velocity_limits), step)
        assert abs(xs[-1] - step) < 0.05 * step and xs.max() < 1.10 * step
        xs = step_response(model, JacobianTransposeIK(u_max=model.velocity_limits, du_max=du_max), step)
        assert np.ptp(xs[-100:]) > step  # a limit cycle, not a settled arm
        xs = step_response(model, DampedLeastSquaresIK(u_max=model.velocity_limits, du_max=du_max), step)
        assert abs(xs[-1] - step) < 1e-4 and xs.max() > 1.10 * step
        xs = step_response(model, DampedLeastSquaresIK(gain=5.0, u_max=model.velocity_limits, du_max=du_max), step)
        assert abs(xs[-1] - step) < 1e-4 and xs.max() < 1.01 * step


def test_dls_with_feed_forward_tracks_better_than_jacobian_transpose(model):
    steps = 400
    ep_jt, er_jt = track(model, JacobianTransposeIK(u_max=model.velocity_limits), steps, False)
    ep_dls, er_dls = track(model, DampedLeastSquaresIK(u_max=model.velocity_limits,
                                                       du_max=model.acceleration_limits * T_C), steps, True)
    assert np.mean(ep_dls[50:]) < 0.5 * np.mean(ep_jt[50:])
    assert np.mean(er_dls[50:]) < 0.5 * np.mean(er_jt[50:])
    # JT still tracks (it is a fair baseline, not a broken one): within a few cm.
    assert np.mean(ep_jt[50:]) < 0.05


def test_bad_construction_raises_clear_errors():
    with pytest.raises(ValueError, match="u_max"):
        JacobianTransposeIK(1.0, 1.0, u_max=[1.0, -1.0])
    with pytest.raises(ValueError, match="gain"):
        DampedLeastSquaresIK(gain=[1.0, 2.0], u_max=np.ones(7), du_max=np.ones(7))
    with pytest.raises(ValueError, match="J must be"):
        JacobianTransposeIK(1.0, 1.0, np.ones(7)).command(np.zeros((6, 6)), np.zeros(6))
    assert np.allclose(scale_to_limits(np.array([2.0, 1.0]), np.array([1.0, 1.0])), [1.0, 0.5])
