"""Base-motion predictors: the AR model predicts wave-like motion 0.2 s ahead (NRMSE < 0.05), beats the naive
predictors, measures its own horizon-end error, and refuses bad samples."""
import numpy as np
import pytest

from arm_mpc_controller.predictor import (ARPredictor, ConstantVelocityPredictor, HoldPredictor, OraclePredictor,
                                          PredictorParams, make_predictor)
from usv_arm_common.rotations import (matrix_to_quat, quat_conj, quat_mul, quat_to_matrix, quat_to_rotvec,
                                      rotvec_to_quat)

T_C, N_P = 0.01, 20  # horizon end 0.2 s


def waves(t):
    """Sum of sines with wave-like periods (3-9 s): positions (m) and a small attitude rotation vector (rad)."""
    p = np.stack([0.3 * np.sin(2 * np.pi * t / 5.0) + 0.1 * np.sin(2 * np.pi * t / 3.1 + 1),
                  0.2 * np.sin(2 * np.pi * t / 6.3 + 0.5),
                  0.4 * np.sin(2 * np.pi * t / 4.4 + 2) + 0.05 * np.sin(2 * np.pi * t / 1.7)], -1)
    r = np.stack([0.05 * np.sin(2 * np.pi * t / 5.5),
                  0.03 * np.sin(2 * np.pi * t / 4.0 + 1) + 0.01 * np.sin(2 * np.pi * t / 2.2),
                  0.02 * np.sin(2 * np.pi * t / 9.0)], -1)
    return p, r


def run(pred, duration=40.0, noise=0.002, seed=3):
    rng = np.random.default_rng(seed)
    ts = np.arange(0.0, duration, T_C)
    P, Rv = waves(ts)
    Pn = P + noise * rng.standard_normal(P.shape)
    Qn = rotvec_to_quat(Rv + 0.1 * noise * rng.standard_normal(Rv.shape))
    errs, true = [], []
    for i, t in enumerate(ts):
        pred.add_sample(t, Pn[i], Qn[i])
        if t >= 5.0 and t + N_P * T_C < duration:
            out = pred.predict(t, t + T_C * np.arange(1, N_P + 1))
            pt, rt = waves(np.array([t + N_P * T_C]))
            q_pred = matrix_to_quat(out.R[-1])
            r_err = quat_to_rotvec(quat_mul(quat_conj(rotvec_to_quat(rt[0])), q_pred))
            errs.append(np.concatenate([out.p[-1] - pt[0], r_err]))
            true.append(np.concatenate([pt[0], rt[0]]))
    errs, true = np.array(errs), np.array(true)
    return np.sqrt(np.mean(errs**2, axis=0)) / np.std(true, axis=0)


def test_ar_predicts_sum_of_sines_02s_ahead_with_small_nrmse():
    pred = ARPredictor(PredictorParams())
    nrmse_true = run(pred)  # against the noise-free signal, computed here
    overall = np.sqrt(np.mean(nrmse_true**2))
    assert overall < 0.05, nrmse_true
    # the predictor's own online measure (against the noisy samples) agrees
    st = pred.error_stats()
    assert st["n"] > 3000
    assert st["nrmse_overall"] < 0.05, st["nrmse"]
    assert pred.fits >= 30  # refitted on the sliding window, about once a second


def test_ar_beats_naive_predictors():
    ar = np.sqrt(np.mean(run(ARPredictor(PredictorParams()), duration=25.0) ** 2))
    cv = np.sqrt(np.mean(run(ConstantVelocityPredictor(), duration=25.0) ** 2))
    hold = np.sqrt(np.mean(run(HoldPredictor(), duration=25.0) ** 2))
    assert cv > 3 * ar and hold > 3 * ar
    assert hold > 0.1  # holding the last pose 0.2 s ahead is clearly wrong for this motion


def test_velocities_are_consistent_with_predicted_poses():
    pred = ARPredictor(PredictorParams())
    ts = np.arange(0.0, 10.0, T_C)
    P, Rv = waves(ts)
    for i, t in enumerate(ts):
        pred.add_sample(t, P[i], rotvec_to_quat(Rv[i]))
    t = ts[-1]
    times = t + T_C * np.arange(1, N_P + 1)
    out = pred.predict(t, times)
    # velocities are the derivative of the predicted poses (finite differences of the prediction itself) ...
    h = 1e-3
    fine = pred.predict(t, np.concatenate([times - h, times + h]))
    dp_pred = (fine.p[N_P:] - fine.p[:N_P]) / (2 * h)
    assert np.allclose(out.v_world, dp_pred, atol=0.01 * np.max(np.abs(dp_pred)))
    q_fine = np.array([matrix_to_quat(R) for R in fine.R])
    w_pred = quat_to_rotvec(quat_mul(quat_conj(q_fine[:N_P]), q_fine[N_P:])) / (2 * h)
    assert np.allclose(out.w_body, w_pred, atol=0.02 * np.max(np.abs(w_pred)))
    # ... and close to the true motion's (the prediction error grows along the horizon)
    dP = (waves(times + h)[0] - waves(times - h)[0]) / (2 * h)
    assert np.max(np.abs(out.v_world - dP)) < 0.1 * np.max(np.abs(dP))


def test_constant_velocity_uses_twist_and_hold_stays():
    cv, hold = ConstantVelocityPredictor(), HoldPredictor()
    q = rotvec_to_quat(np.array([0.0, 0.0, np.pi / 2]))  # yawed 90°: body x is world y
    for p in (cv, hold):
        p.add_sample(0.0, [1.0, 2.0, 3.0], q, v_body=[1.0, 0.0, 0.0], w_body=[0.0, 0.0, 0.5])
    out = cv.predict(0.0, [0.2])
    assert np.allclose(out.p[0], [1.0, 2.2, 3.0])
    assert np.allclose(out.v_world[0], [0.0, 1.0, 0.0])
    yaw = quat_to_rotvec(matrix_to_quat(out.R[0]))[2]
    assert yaw == pytest.approx(np.pi / 2 + 0.1)
    out = hold.predict(0.0, [0.2])
    assert np.allclose(out.p[0], [1.0, 2.0, 3.0]) and np.allclose(out.v_world, 0.0)


def test_bad_and_out_of_order_samples_are_refused_and_counted():
    pred = make_predictor(PredictorParams(kind="ar"))
    assert pred.add_sample(0.0, [0, 0, 0], [0, 0, 0, 1])
    assert not pred.add_sample(0.01, [np.nan, 0, 0], [0, 0, 0, 1])
    assert not pred.add_sample(0.02, [0, 0, 0], [0, 0, 0, 0])      # zero quaternion
    assert not pred.add_sample(0.0, [0, 0, 0], [0, 0, 0, 1])       # not newer
    assert not pred.add_sample(0.03, [0, 0, 0], [0, 0, 0, 1], v_body=[np.inf, 0, 0])
    assert pred.rejected == 4 and pred.n_samples == 1
    # before enough history the AR predictor falls back to constant velocity, and says so
    pred.predict(0.0, [0.1])
    assert pred.fallbacks == 1 and not pred.fitted


def test_parameters_are_checked():
    with pytest.raises(ValueError, match="kind"):
        PredictorParams(kind="wavelet")
    with pytest.raises(ValueError, match="window_s"):
        PredictorParams(order=50, window_s=1.0)


class _Track:
    """A recorded track in the BaseMotionTrack sample() format (dict of arrays at bag-relative times)."""

    def sample(self, t):
        t = np.atleast_1d(t)
        p, r = waves(t)
        return {"p": p, "quat": rotvec_to_quat(r), "v_body": np.zeros_like(p), "w_body": np.zeros_like(p)}


def test_oracle_returns_the_true_future_with_offset():
    o = OraclePredictor(_Track(), time_offset=1.5)
    assert not o.realisable
    out = o.predict(2.0, [2.1, 2.2])
    assert np.allclose(out.p, waves(np.array([3.6, 3.7]))[0])


def _wave_twist(t):
    """World velocity and body rates of waves() (small rotations: ω ≈ d(rotvec)/dt, exact enough here)."""
    h = 1e-4
    p1, r1 = waves(t + h)
    p0, r0 = waves(t - h)
    return (p1 - p0) / (2 * h), (r1 - r0) / (2 * h)


def test_twist_velocity_model_predicts_velocities_better_than_differentiated_poses():
    errs = {}
    for vm in ("twist", "pose"):
        pred = ARPredictor(PredictorParams(velocity_model=vm))
        ts = np.arange(0.0, 12.0, T_C)
        P, Rv = waves(ts)
        V, W = _wave_twist(ts)
        e = []
        for i, t in enumerate(ts):
            R = _R(Rv[i])
            pred.add_sample(t, P[i], rotvec_to_quat(Rv[i]), v_body=R.T @ V[i], w_body=W[i])
            if t >= 8.0:
                times = t + T_C * np.arange(1, N_P + 1)
                out = pred.predict(t, times)
                e.append(out.v_world - _wave_twist(times)[0])
        errs[vm] = np.sqrt(np.mean(np.array(e) ** 2))
    assert errs["twist"] < 0.5 * errs["pose"], errs


def _R(r):
    return quat_to_matrix(rotvec_to_quat(r))


def test_velocity_model_is_checked():
    with pytest.raises(ValueError, match="velocity_model"):
        PredictorParams(velocity_model="spline")


def test_constant_acceleration_uses_the_bags_acceleration():
    # A base accelerating uniformly (world = body axes, no rotation): 'ca' is exact, 'cv' misses ½ a t².
    a = np.array([0.3, -0.2, 0.5])
    ca, cv = make_predictor(PredictorParams(kind="ca")), make_predictor(PredictorParams(kind="cv"))
    for t in np.arange(0.0, 1.0 + 1e-9, T_C):
        for pr in (ca, cv):
            assert pr.add_sample(t, 0.5 * a * t * t, [0, 0, 0, 1], a * t, [0, 0, 0], a)
    times = 1.0 + T_C * np.arange(1, N_P + 1)
    exact = 0.5 * a[None, :] * times[:, None] ** 2
    pa, pv = ca.predict(1.0, times), cv.predict(1.0, times)
    assert np.allclose(pa.p, exact, atol=1e-12) and np.allclose(pa.v_world, a * times[:, None], atol=1e-12)
    assert np.abs(pv.p - exact).max() > 0.5 * np.abs(a).max() * 0.2 ** 2 * 0.9
    # without an acceleration it is the constant-velocity predictor
    bare = make_predictor(PredictorParams(kind="ca"))
    for t in np.arange(0.0, 1.0 + 1e-9, T_C):
        bare.add_sample(t, 0.5 * a * t * t, [0, 0, 0, 1], a * t, [0, 0, 0])
    assert np.allclose(bare.predict(1.0, times).p, pv.p)
    assert not ca.add_sample(1.5, [0, 0, 0], [0, 0, 0, 1], [0, 0, 0], [0, 0, 0], [np.nan, 0, 0])  # refused


@pytest.mark.parametrize("kind", ["ar", "cv", "ca"])
@pytest.mark.parametrize("velocity_model", ["pose", "twist"])
def test_predictions_on_noisy_estimated_motion_stay_bounded(kind, velocity_model):
    """Fed as usv_state_estimator feeds it (100 Hz off the tick grid, a position error that each 10 Hz fix moves
    and the output blends in, noisy twist and acceleration): every prediction over the horizon is finite and
    stays within a few cm / a degree of the truth."""
    rng = np.random.default_rng(11)
    pred = make_predictor(PredictorParams(kind=kind, velocity_model=velocity_model))
    ts = np.arange(0.003, 30.0, T_C)   # the IMU's phase: never on a control tick
    P, Rv = waves(ts)
    V, W = _wave_twist(ts)
    offset, target = np.zeros(3), np.zeros(3)
    worst_p, worst_r, worst_v = 0.0, 0.0, 0.0
    for i, t in enumerate(ts):
        if i % 10 == 0:  # a GNSS fix moves the estimate's position error (about 1.4 cm RMS) ...
            target = 0.7 * target + 0.01 * rng.standard_normal(3)
        offset += (target - offset) * (T_C / 0.3)  # ... which the output takes in over 0.3 s (output_smoothing_s)
        R = _R(Rv[i] + 3e-4 * rng.standard_normal(3))
        pred.add_sample(t, P[i] + offset, rotvec_to_quat(Rv[i]), v_body=R.T @ (V[i] + 0.005 * rng.standard_normal(3)),
                        w_body=W[i] + 1e-3 * rng.standard_normal(3), a_body=R.T @ (0.05 * rng.standard_normal(3)))
        tick = np.ceil(t / T_C) * T_C + T_C
        if t >= 5.0 and i % 7 == 0:
            times = tick + T_C * np.arange(1, N_P + 1)
            out = pred.predict(tick, times)
            assert np.all(np.isfinite(out.p)) and np.all(np.isfinite(out.R)) and np.all(np.isfinite(out.v_world))
            assert np.all(np.isfinite(out.w_body))
            pt, rt = waves(times)
            worst_p = max(worst_p, float(np.max(np.linalg.norm(out.p - pt, axis=1))))
            q_out = np.array([matrix_to_quat(R) for R in out.R])
            r_err = quat_to_rotvec(quat_mul(quat_conj(rotvec_to_quat(rt)), q_out))
            worst_r = max(worst_r, float(np.max(np.linalg.norm(r_err, axis=1))))
            worst_v = max(worst_v, float(np.max(np.linalg.norm(out.v_world - _wave_twist(times)[0], axis=1))))
    # the motion spans ±0.5 m and ±3° and reaches ~0.7 m/s; the estimate's own error reaches ~4 cm
    assert worst_p < 0.08 and np.degrees(worst_r) < 2.0 and worst_v < 1.0, (worst_p, np.degrees(worst_r), worst_v)
