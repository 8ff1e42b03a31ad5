"""The rotation conventions: xyzw quaternions, R = Rz(yaw) Ry(pitch) Rx(roll), rotation vectors; against scipy."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from usv_arm_common.rotations import (cross, euler_rates_to_body, matrix_quat_xyzw, matrix_to_quat, matrix_to_rpy,
                                      quat_conj, quat_mul, quat_normalize, quat_to_matrix, quat_to_rotvec,
                                      quat_xyzw_matrix, rot_x, rot_y, rot_z, rotation_angle, rotation_quat_xyzw,
                                      rotvec_to_quat, rpy_matrix, rpy_to_quat, skew, slerp, so3_exp, so3_log,
                                      tilt_angle)

rng = np.random.default_rng(7)
Q = rng.normal(size=(200, 4))                   # not unit: the conversions normalise
QU = Q / np.linalg.norm(Q, axis=1, keepdims=True)
RPY = np.column_stack([rng.uniform(-3, 3, 200), rng.uniform(-1.5, 1.5, 200), rng.uniform(-3, 3, 200)])
# every branch of the matrix -> quaternion conversions: small angles and near-pi turns about each axis
AXES = np.eye(3)
HARD = [so3_exp(a * ax) for ax in AXES for a in (1e-9, 0.3, 2.5, np.pi - 1e-6, np.pi)]
MATS = list(quat_to_matrix(QU[:50])) + HARD


def same_rotation(qa, qb, tol=1e-12):
    return min(np.max(np.abs(np.asarray(qa) - qb)), np.max(np.abs(np.asarray(qa) + qb))) < tol


def test_xyzw_order_and_the_matrix_of_a_quaternion():
    a = 0.7
    q = np.array([0.0, 0.0, np.sin(a / 2), np.cos(a / 2)])  # a turn about z: (axis sin(a/2), cos(a/2))
    assert np.allclose(quat_to_matrix(q), rot_z(a), atol=1e-15)
    assert np.allclose(quat_to_matrix(Q), Rotation.from_quat(Q).as_matrix(), atol=1e-12)
    # the scalar form gives the same doubles as the vectorised one
    assert np.array_equal(np.array([quat_xyzw_matrix(*q) for q in Q]), quat_to_matrix(Q))
    assert np.allclose(quat_normalize(Q), QU) and np.allclose(np.linalg.norm(quat_normalize(Q), axis=1), 1.0)


@pytest.mark.parametrize("R", MATS)
def test_matrix_to_quaternion_variants_round_trip(R):
    q = matrix_to_quat(R)
    assert q[3] >= 0 and abs(np.linalg.norm(q) - 1.0) < 1e-15
    assert np.allclose(quat_to_matrix(q), R, atol=1e-12)
    assert same_rotation(q, Rotation.from_matrix(R).as_quat())
    sim = matrix_quat_xyzw(R)
    assert isinstance(sim, tuple) and np.array_equal(matrix_to_quat(R, canonical=False), np.array(sim))
    assert same_rotation(sim, q) and same_rotation(rotation_quat_xyzw(R), q)


def test_elementary_rotations_are_right_handed():
    a = 0.4
    c, s = np.cos(a), np.sin(a)
    assert np.allclose(rot_x(a) @ [0, 1, 0], [0, c, s])
    assert np.allclose(rot_y(a) @ [0, 0, 1], [s, 0, c])
    assert np.allclose(rot_z(a) @ [1, 0, 0], [c, s, 0])
    assert rot_z(np.zeros((4, 2))).shape == (4, 2, 3, 3)


def test_rpy_is_fixed_axes_xyz():
    for r, p, y in RPY[:50]:
        R = rpy_matrix((r, p, y))
        assert np.allclose(R, rot_z(y) @ rot_y(p) @ rot_x(r), atol=1e-15)
        assert np.allclose(R, Rotation.from_euler("xyz", [r, p, y]).as_matrix(), atol=1e-12)
        assert np.allclose(rpy_matrix((r, p, y), product=True), R, atol=1e-15)
    assert np.array_equal(rpy_matrix((0.0, 0.0, 0.0), product=True), np.eye(3))
    assert np.allclose(matrix_to_rpy(np.array([rpy_matrix(x) for x in RPY])), RPY, atol=1e-12)
    q = rpy_to_quat(RPY[:, 0], RPY[:, 1], RPY[:, 2])
    assert np.allclose(q, Rotation.from_euler("xyz", RPY).as_quat(), atol=1e-12)
    assert np.allclose(quat_to_matrix(q), [rpy_matrix(x) for x in RPY], atol=1e-12)


def test_product_and_conjugate():
    a, b = QU[:100], QU[100:]
    ab = quat_mul(a, b)
    assert np.allclose(quat_to_matrix(ab), quat_to_matrix(a) @ quat_to_matrix(b), atol=1e-12)
    assert np.allclose(ab, (Rotation.from_quat(a) * Rotation.from_quat(b)).as_quat(), atol=1e-12)
    assert np.allclose(quat_mul(a, quat_conj(a)), [0, 0, 0, 1], atol=1e-15)
    assert np.array_equal(quat_mul(a[3], b[3]), ab[3])
    c = a.copy()
    quat_conj(c)
    assert np.array_equal(c, a)  # a new array


def test_rotation_vectors_and_so3_exp_log():
    r = rng.normal(size=(100, 3))
    r *= (rng.uniform(0, np.pi - 1e-3, 100) / np.linalg.norm(r, axis=1))[:, None]
    assert np.allclose(rotvec_to_quat(r), Rotation.from_rotvec(r).as_quat(), atol=1e-12)
    assert np.allclose(so3_exp(r), Rotation.from_rotvec(r).as_matrix(), atol=1e-12)
    assert np.allclose(quat_to_rotvec(rotvec_to_quat(r)), r, atol=1e-12)
    assert np.allclose(quat_to_rotvec(-rotvec_to_quat(r)), r, atol=1e-12)  # q and -q: one rotation
    assert np.allclose(so3_log(so3_exp(r)), r, atol=1e-9)
    assert np.allclose(np.stack([so3_log(so3_exp(x)) for x in r]), so3_log(so3_exp(r)))


@pytest.mark.parametrize("angle", [0.0, 1e-12, 1e-8, 1e-5, np.pi - 1e-4, np.pi - 1e-7])
def test_log_exp_near_0_and_pi(angle):
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    r = angle * axis
    assert np.allclose(so3_log(so3_exp(r)), r, rtol=1e-6, atol=1e-14)
    assert np.allclose(quat_to_rotvec(rotvec_to_quat(r)), r, rtol=1e-9, atol=1e-15)
    assert abs(float(rotation_angle(so3_exp(r))) - angle) < 1e-12


def test_log_at_pi_is_a_turn_of_pi_about_the_axis():
    axis = np.array([0.0, 0.6, 0.8])
    v = so3_log(so3_exp(np.pi * axis))
    assert abs(np.linalg.norm(v) - np.pi) < 1e-9 and abs(abs(v @ axis) - np.pi) < 1e-9
    assert np.allclose(so3_exp(v), so3_exp(np.pi * axis), atol=1e-9)


def test_slerp_endpoints_midpoint_and_against_scipy():
    q0, q1 = QU[:50], QU[50:100]
    shorter = np.where((np.sum(q0 * q1, axis=1) < 0)[:, None], -q1, q1)
    assert np.allclose(slerp(q0, q1, np.zeros(50)), q0, atol=1e-15)
    assert np.allclose(slerp(q0, q1, np.ones(50)), shorter, atol=1e-15)
    mid = slerp(q0, q1, np.full(50, 0.5))
    d0 = rotation_angle(np.swapaxes(quat_to_matrix(q0), 1, 2) @ quat_to_matrix(mid))
    d1 = rotation_angle(np.swapaxes(quat_to_matrix(mid), 1, 2) @ quat_to_matrix(q1))
    assert np.allclose(d0, d1, atol=1e-12)
    for k in range(5):
        u = rng.uniform(0, 1, 3)
        ref = Slerp([0.0, 1.0], Rotation.from_quat([q0[k], q1[k]]))(u).as_matrix()
        assert np.allclose(quat_to_matrix(slerp(np.tile(q0[k], (3, 1)), np.tile(q1[k], (3, 1)), u)), ref, atol=1e-12)
    near = slerp(q0, quat_normalize(q0 + 1e-13), np.full(50, 0.3))  # the linear branch: still unit
    assert np.allclose(np.linalg.norm(near, axis=1), 1.0) and np.allclose(near, q0, atol=1e-12)


def test_skew_cross_angles():
    w, v = rng.normal(size=(20, 3)), rng.normal(size=(20, 3))
    assert np.allclose(np.einsum("nij,nj->ni", skew(w), v), np.cross(w, v), atol=1e-15)
    assert np.array_equal(skew(w[0]), skew(w)[0]) and skew(w[0]).shape == (3, 3)
    assert np.array_equal(cross(w[0], v[0]), np.cross(w[0], v[0]))
    R = so3_exp(w)
    assert np.allclose(rotation_angle(R), Rotation.from_matrix(R).magnitude(), atol=1e-12)
    # tilt: the angle between the z axes, blind to yaw
    yaw, roll = rot_z(rng.uniform(-3, 3, 20)), rot_x(np.full(20, 0.05))
    assert np.allclose(tilt_angle(yaw, np.tile(np.eye(3), (20, 1, 1))), 0.0, atol=1e-15)
    assert np.allclose(tilt_angle(yaw @ roll, yaw), 0.05, atol=1e-12)


def test_euler_rates_to_body_rates_match_the_attitude_derivative():
    rpy, drpy, ddrpy = RPY[:20], rng.normal(size=(20, 3)), rng.normal(size=(20, 3))
    w, dw = euler_rates_to_body(rpy, drpy, ddrpy)
    h = 1e-6
    for k in range(20):
        at = lambda s: rpy[k] + drpy[k] * s + 0.5 * ddrpy[k] * s * s  # noqa: E731
        R0, Rp, Rm = rpy_matrix(at(0.0)), rpy_matrix(at(h)), rpy_matrix(at(-h))
        W = R0.T @ (Rp - Rm) / (2 * h)  # = skew(w_body)
        assert np.allclose(W, skew(w[k]), atol=1e-6)
        wp, _ = euler_rates_to_body(at(h), drpy[k] + ddrpy[k] * h, ddrpy[k])
        wm, _ = euler_rates_to_body(at(-h), drpy[k] - ddrpy[k] * h, ddrpy[k])
        assert np.allclose((wp - wm) / (2 * h), dw[k], atol=1e-6)
