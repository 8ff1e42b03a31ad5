"""The evaluation's sensing floor and tilt: a perfect arm on the estimated vessel pose misses by exactly the
estimate's error carried to the plate, and the tilt leaves yaw out."""
import numpy as np

from arm_mpc_controller.evaluation.metrics import PoseSeries, sensing_floor, tilt_angle
from arm_mpc_controller.reference import matrix_to_quat, rotvec_to_quat, so3_exp


def _series(t, p, rotvecs):
    return PoseSeries(t, np.asarray(p, float), np.asarray(rotvec_to_quat(np.asarray(rotvecs, float))))


def test_the_floor_is_zero_on_the_truth_and_the_lever_arm_of_a_heading_error():
    t = np.arange(0.0, 2.0, 0.01)
    n = t.size
    truth = _series(t, np.c_[0.1 * np.sin(t), np.zeros(n), 0.2 * np.cos(t)], np.c_[0.05 * np.sin(t), np.zeros((n, 2))])
    ref = PoseSeries(t[::10], np.tile([0.5, 0.0, 0.8], (t[::10].size, 1)),
                     np.tile(matrix_to_quat(np.eye(3)), (t[::10].size, 1)))
    f0 = sensing_floor(ref, truth, truth)
    assert f0["t"].size == ref.t.size and np.max(f0["position"]) < 1e-9 and np.max(f0["attitude"]) < 1e-7
    # the estimate 0.5° off in yaw about the vessel origin, placed at the world origin (no motion): the plate
    # 0.5 m out and 0.8 m up is off by the chord 2 r sin(δ/2) with r its horizontal distance; no tilt
    d = np.radians(0.5)
    still = _series(t, np.zeros((n, 3)), np.zeros((n, 3)))
    est = _series(t, np.zeros((n, 3)), np.tile([0.0, 0.0, d], (n, 1)))
    f = sensing_floor(ref, est, still)
    assert np.allclose(f["position"], 2 * 0.5 * np.sin(d / 2), rtol=1e-6)
    assert np.allclose(f["attitude"], d, rtol=1e-6) and np.max(f["tilt"]) < 1e-9


def test_tilt_is_the_angle_between_plate_normals():
    yaw, roll = so3_exp(np.array([0.0, 0.0, 0.3])), so3_exp(np.array([0.02, 0.0, 0.0]))
    R_a = np.stack([so3_exp(np.array([0.0, 0.0, 1.0])), yaw @ roll])  # yaw alone: no tilt
    R_b = np.stack([np.eye(3), np.eye(3)])
    assert np.allclose(tilt_angle(R_a, R_b), [0.0, 0.02], atol=1e-6)
