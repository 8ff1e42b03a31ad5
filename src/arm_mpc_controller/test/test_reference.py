"""Reference geometry: the circle in world, X_d of a still base, velocities by finite differences."""
import numpy as np
import pytest

from arm_mpc_controller.reference import (BaseOffset, ReferenceParams, WorldReference, base_frames, build_X_d,
                                          pose_errors, reference_in_base)
from usv_arm_common.rotations import quat_to_matrix, rot_z, rotvec_to_quat, so3_exp, so3_log

Q_HOME_EE_BASE = np.array([0.5, 0.0, 0.5])  # the home configuration's end effector in base_link


def test_circle_starts_at_the_home_pose_and_is_level():
    ref = WorldReference(ReferenceParams()).at([0.0, 5.0, 10.0])
    base_world = np.array([0.0, 0.0, 0.3])  # vessel at rest at the world origin
    assert np.allclose(ref.p[0], base_world + Q_HOME_EE_BASE)
    assert np.allclose(ref.R[0], np.eye(3))
    assert np.allclose(ref.p[1], [0.0, 0.5, 0.8]) and np.allclose(ref.R[1], rot_z(np.pi / 2))  # quarter turn
    assert np.allclose(ref.p[2], [-0.5, 0.0, 0.8])
    assert np.allclose(ref.R[:, :, 2], [0, 0, 1])  # plate normal always up
    fixed = WorldReference(ReferenceParams(yaw_mode="fixed")).at(5.0)
    assert np.allclose(fixed.R[0], np.eye(3)) and np.allclose(fixed.w, 0.0)


def test_world_velocities_match_finite_differences():
    wr = WorldReference(ReferenceParams(start_angle=0.3))
    t, h = 3.7, 1e-5
    a, b, c = wr.at(t - h), wr.at(t), wr.at(t + h)
    assert np.allclose(b.v[0], (c.p[0] - a.p[0]) / (2 * h), atol=1e-6)
    w_fd = so3_log(c.R[0] @ a.R[0].T) / (2 * h)  # world-axes angular velocity
    assert np.allclose(b.w[0], w_fd, atol=1e-6)


def test_attitude_only_rides_with_the_vessel_translation():
    wr = WorldReference(ReferenceParams(compensate="attitude_only"))
    full = WorldReference(ReferenceParams()).at(2.0)
    ref = wr.at(2.0, usv_p=[[1.0, 2.0, 0.1]], usv_v=[[0.0, 0.0, 0.5]])
    assert np.allclose(ref.p[0], full.p[0] + [1.0, 2.0, 0.1])
    assert np.allclose(ref.v[0], full.v[0] + [0.0, 0.0, 0.5])
    with pytest.raises(ValueError, match="position"):
        wr.at(2.0)


def test_X_d_of_a_still_base_is_the_world_reference_in_base_link():
    offset = BaseOffset.from_xyz_rpy([0.1, -0.05, 0.3], [0.0, 0.0, 0.2])
    usv_p = np.array([0.4, -0.2, 0.05])
    usv_R = quat_to_matrix(rotvec_to_quat([0.03, -0.02, 0.5]))
    times = 1.0 + 0.01 * np.arange(1, 21)
    n = times.size
    wr = WorldReference(ReferenceParams())
    ref = wr.at(times)
    p_b, R_b, v_b, w_b = base_frames(np.tile(usv_p, (n, 1)), np.tile(usv_R, (n, 1, 1)), np.zeros((n, 3)),
                                     np.zeros((n, 3)), offset)
    p_rb, R_rb, v_rb, w_rb = reference_in_base(ref, p_b, R_b, v_b, w_b)
    R0 = so3_exp([0.1, 0.2, -0.3])
    X_d = build_X_d(p_rb, R_rb, v_rb, w_rb, R0)
    assert X_d.shape == (20, 12)
    T_wb_R = usv_R @ offset.R
    T_wb_p = usv_p + usv_R @ offset.xyz
    for k in range(n):
        assert np.allclose(X_d[k, :3], T_wb_R.T @ (ref.p[k] - T_wb_p))
        assert np.allclose(so3_exp(X_d[k, 3:6]) @ R0, T_wb_R.T @ ref.R[k])
        assert np.allclose(X_d[k, 6:9], T_wb_R.T @ ref.v[k])   # still base: the world velocity, rotated
        assert np.allclose(X_d[k, 9:], T_wb_R.T @ ref.w[k])


def _moving_base(t):
    """An analytic vessel motion: pose, world velocity, body rates (derivatives by hand)."""
    p = np.array([0.2 * np.sin(t), 0.1 * np.cos(0.7 * t), 0.3 * np.sin(1.3 * t)])
    v = np.array([0.2 * np.cos(t), -0.07 * np.sin(0.7 * t), 0.39 * np.cos(1.3 * t)])
    # R = Rz(yaw(t)) Rx(roll(t)): body rate = Rxᵀ [0,0,ẏ] + [ṙ,0,0]
    yaw, dyaw = 0.3 * np.sin(0.5 * t), 0.15 * np.cos(0.5 * t)
    roll, droll = 0.08 * np.sin(2.0 * t), 0.16 * np.cos(2.0 * t)
    Rx = so3_exp([roll, 0.0, 0.0])
    R = rot_z(yaw) @ Rx
    w = Rx.T @ np.array([0.0, 0.0, dyaw]) + np.array([droll, 0.0, 0.0])
    return p, R, v, w


@pytest.mark.parametrize("compensate", ["full", "attitude_only"])
def test_reference_velocities_in_base_match_finite_differences(compensate):
    offset = BaseOffset.from_xyz_rpy([0.05, 0.1, 0.3], [0.0, 0.1, 0.0])
    wr = WorldReference(ReferenceParams(compensate=compensate, start_angle=1.0))

    def in_base(t):
        p, R, v, w = _moving_base(t)
        ref = wr.at(t, usv_p=p[None], usv_v=v[None])
        return reference_in_base(ref, *base_frames(p[None], R[None], v[None], w[None], offset))

    t, h = 2.3, 1e-5
    (pa, Ra, _, _), (pb, Rb, vb, wb), (pc, Rc, _, _) = in_base(t - h), in_base(t), in_base(t + h)
    assert np.allclose(vb[0], (pc[0] - pa[0]) / (2 * h), atol=1e-6)
    # ω_ref_b is the angular velocity of R_ref_b(t) in base_link axes: Ṙ_ref_b = [ω]× R_ref_b
    assert np.allclose(wb[0], so3_log(Rc[0] @ Ra[0].T) / (2 * h), atol=1e-6)


def test_pose_errors_in_world():
    dp, ang = pose_errors([1.0, 0.0, 0.0], so3_exp([0.0, 0.02, 0.0]), [1.0, 0.03, 0.04], np.eye(3))
    assert dp == pytest.approx(0.05) and ang == pytest.approx(0.02)


def test_bad_reference_parameters_are_refused():
    with pytest.raises(ValueError, match="period"):
        ReferenceParams(period=0.0)
    with pytest.raises(ValueError, match="compensate"):
        ReferenceParams(compensate="none")


def test_batched_so3_log_matches_the_single_matrix_form_near_0_and_pi():
    # The MPC takes the log of N_p matrices at once: the batch must pick the same Shepperd branch as the single form.
    rng = np.random.default_rng(3)
    r = rng.normal(size=(400, 3))
    r /= np.linalg.norm(r, axis=1, keepdims=True)
    angles = np.concatenate([rng.uniform(0, np.pi, 300), np.full(50, np.pi - 1e-7), np.full(50, 1e-9)])
    R = np.stack([so3_exp(a * ri) for a, ri in zip(angles, r)])
    batch = so3_log(R)
    single = np.stack([so3_log(Ri) for Ri in R])
    # rotation vectors near pi may flip sign as a whole; compare the rotations they stand for
    for b, s, Ri in zip(batch, single, R):
        assert np.allclose(so3_exp(b), Ri, atol=1e-6)
        assert np.allclose(b, s, atol=1e-9) or np.isclose(np.linalg.norm(b), np.pi, atol=1e-6)
