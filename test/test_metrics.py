"""The evaluation's sensing floor and tilt: a perfect arm on the estimated vessel pose misses by exactly the
estimate's error carried to the plate, and the tilt leaves yaw out."""
import pytest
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
                           yaw_mode="follow", yaw_offset=0.1, frame="world")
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
    with np.testing.assert_raises(ValueError):  # the slow frame is computed from the truth
        task_reference(t, dataclasses.replace(task, frame="slow"), None)


def test_in_the_slow_frame_the_circle_follows_a_turning_vessel_and_the_waves_do_not_move_it():
    """A vessel at 2 m/s turning at 3 deg/s with no waves: S is the vessel's own frame (its origin, its heading a
    few degrees behind while the turn rate builds, and exactly on it once the rate is steady), so the task's
    circle rides with it. The waves alone (0.3 m surge and heave, 0.2 m sway on a still course): S stays within 10
    cm of the vessel's mean while its filter still learns the mean from the first minute (expanding memory)."""
    import dataclasses

    from arm_mpc_controller.reference import ReferenceParams
    from experiment.metrics import task_reference, true_slow_frame
    from usv_arm_common.rotations import rpy_to_quat

    task = dataclasses.replace(ReferenceParams(), frame="slow")
    ts = np.arange(0.0, 80.0, 0.01)
    r = np.radians(3.0) * np.clip((ts - 10.0) / 2.0, 0.0, 1.0)  # the turn rate ramps up over 2 s from t = 10 s
    psi = 0.4 + np.concatenate([[0.0], np.cumsum(0.5 * (r[1:] + r[:-1]) * 0.01)])
    xy = np.concatenate([[[0.0, 0.0]], np.cumsum(0.01 * 2.0 * np.c_[np.cos(psi), np.sin(psi)][1:], axis=0)])
    truth = PoseSeries(ts, np.c_[xy, np.zeros(ts.size)], rpy_to_quat(0 * ts, 0 * ts, psi))
    t = np.arange(1.0, 80.0, 0.5)
    p_s, R_s, _, _ = true_slow_frame(t, task, truth)
    i = np.searchsorted(ts, t - 1e-9)
    assert np.max(np.linalg.norm(p_s - truth.p[i], axis=1)) < 0.005  # the origin: no lag at constant speed
    lag = np.degrees(np.abs(np.arctan2(R_s[:, 1, 0], R_s[:, 0, 0]) - np.angle(np.exp(1j * psi[i]))))
    assert np.max(lag) < 8.0 and np.max(lag[t > 60.0]) < 0.02  # behind in the turn's onset, on it when steady
    p_ref, R_ref = task_reference(t, task, truth)
    p_w, _ = task_reference(t, dataclasses.replace(task, frame="world"))
    assert np.allclose(p_ref, p_s + np.einsum("nij,nj->ni", R_s, p_w), atol=1e-12)
    # waves only: S stays within 10 cm of the mean and turns by a tenth of a degree at most
    pw = np.c_[0.3 * np.sin(2 * np.pi * ts / 6), 0.2 * np.cos(2 * np.pi * ts / 7), 0.3 * np.sin(2 * np.pi * ts / 6.5)]
    eul = np.c_[0.05 * np.sin(ts), 0 * ts, 0.005 * np.sin(2 * np.pi * ts / 8)]
    waves = PoseSeries(ts, pw, rpy_to_quat(eul[:, 0], eul[:, 1], eul[:, 2]))
    p_s, R_s, _, _ = true_slow_frame(t[t > 20], task, waves)
    assert np.max(np.abs(p_s)) < 0.1
    assert np.max(np.abs(np.degrees(np.arctan2(R_s[:, 1, 0], R_s[:, 0, 0])))) < 0.15


def test_every_run_is_scored_against_the_task_not_against_the_reference_it_published():
    from experiment.metrics import summarise, task_reference, tracking_errors
    from arm_mpc_controller.reference import ReferenceParams

    task = ReferenceParams(frame="world")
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


def test_latency_parts_add_up_to_the_age_and_a_miss_is_charged_to_its_cause():
    import numpy as np

    from experiment.metrics import LATENCY_PARTS, latency_parts

    ms = 1_000_000
    sim, ctl = [], []
    for k in range(100):
        stamp = k * 10 * ms
        wall = 5_000 * ms + stamp                     # the stamp on the wall clock
        tick = wall + 1 * ms                          # the sim a millisecond behind
        inp = tick + 0.5 * ms
        pub = inp + (14 * ms if k % 10 == 3 else 2 * ms)  # every tenth tick the law takes 14 ms
        recv = pub + (12 * ms if k % 10 == 7 else 0.3 * ms)  # ... and another's transport takes 12 ms
        sim.append([stamp, wall, tick, recv, recv + 1.5 * ms])
        ctl.append([stamp, inp, pub])
    out = latency_parts(np.array(ctl, dtype=float), np.array(sim, dtype=float), 0.01)
    assert out["ticks"] == 100 and out["parts_sum_error_ms"] < 1e-9
    assert set(LATENCY_PARTS) <= set(out)
    assert out["robot_late"]["p50"] == pytest.approx(1.0) and out["pickup"]["p50"] == pytest.approx(1.5)
    assert out["deadline_misses"] == 20
    assert out["deadline_misses_by_cause"] == {"input": 0, "compute": 10, "transport": 10}
    assert latency_parts(None, np.array(sim, dtype=float), 0.01) is None
