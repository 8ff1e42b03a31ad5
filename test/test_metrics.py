"""The evaluation's sensing floor and tilt: a perfect arm on the estimated vessel pose misses by exactly the
estimate's error carried to the plate, and the tilt leaves yaw out."""
import numpy as np

from experiment.metrics import PoseSeries, sensing_floor
from usv_arm_common.rotations import matrix_to_quat, rotvec_to_quat, so3_exp, tilt_angle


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


def _recording(t, ee_p, ee_R, ref_p, ref_R, truth=None, task=None):
    from experiment.metrics import RunRecording

    q = lambda Rs: np.array([matrix_to_quat(R) for R in Rs])  # noqa: E731
    return RunRecording(ee=PoseSeries(t, ee_p, q(ee_R)), ref=PoseSeries(t, ref_p, q(ref_R)), base=None,
                        base_truth=truth, tm_est=None, tm_true=None, cmd=None, task=task)


def test_the_task_reference_is_the_circle_of_the_task_parameters_and_rides_with_the_true_vessel():
    from experiment.metrics import task_reference
    from arm_mpc_controller.reference import ReferenceParams

    task = ReferenceParams(center_world=(0.1, -0.2, 0.9), radius=0.4, period=16.0, start_angle=0.3,
                           yaw_mode="follow", yaw_offset=0.1)
    t = np.array([0.0, 1.3, 7.77, 15.0])
    p, R = task_reference(t, task)
    for k, tk in enumerate(t):  # written out from the task's definition, independently of WorldReference
        th = 0.3 + 2 * np.pi * tk / 16.0
        assert np.allclose(p[k], [0.1 + 0.4 * np.cos(th), -0.2 + 0.4 * np.sin(th), 0.9], atol=1e-12)
        c, s = np.cos(th + 0.1), np.sin(th + 0.1)
        assert np.allclose(R[k], [[c, -s, 0], [s, c, 0], [0, 0, 1]], atol=1e-12)
    # attitude_only: the circle rides with the vessel's TRUE position, interpolated between its samples
    ts = np.arange(0.0, 20.0, 0.1)
    truth = _series(ts, np.c_[0.3 * np.sin(ts), 0.1 * ts, 0.05 * np.cos(ts)], np.zeros((ts.size, 3)))
    import dataclasses

    p2, _ = task_reference(t, dataclasses.replace(task, compensate="attitude_only"), truth)
    shift = np.c_[np.interp(t, ts, 0.3 * np.sin(ts)), 0.1 * t, np.interp(t, ts, 0.05 * np.cos(ts))]
    assert np.allclose(p2 - p, shift, atol=1e-12)
    with np.testing.assert_raises(ValueError):
        task_reference(t, dataclasses.replace(task, compensate="attitude_only"), None)


def test_every_run_is_scored_against_the_task_not_against_the_reference_it_published():
    from experiment.metrics import summarise, task_reference, tracking_errors
    from arm_mpc_controller.reference import ReferenceParams

    task = ReferenceParams()
    t = np.arange(0.0, 4.0, 0.01)
    p_task, R_task = task_reference(t, task)
    ee_p = p_task + [0.0, 0.0, 0.02]  # 2 cm above the task, level
    # a controller that publishes its own (wrong) reference right where the arm is would score 0 against itself
    rec = _recording(t, ee_p, R_task, ee_p, R_task, task=task)
    _, p_err, a_err = tracking_errors(rec)
    assert np.allclose(p_err, 0.02) and np.max(a_err) < 1e-7
    m = summarise(rec, 1.0)
    assert abs(m["mean_position_error_cm"] - 2.0) < 1e-9 and m["mean_tilt_error_deg"] < 1e-5
    assert abs(m["published_reference_offset_position_cm"] - 2.0) < 1e-9
    # without the task (an old recording of unknown task): the published reference
    rec.task = None
    assert np.max(tracking_errors(rec)[1]) < 1e-12
    # a controller that went silent half way is still scored, against the task, to the end
    rec = _recording(t, ee_p, R_task, ee_p[:200], R_task[:200], task=task)
    rec.ref = PoseSeries(t[:200], ee_p[:200], rec.ref.quat[:200])
    assert tracking_errors(rec)[0].size == t.size
