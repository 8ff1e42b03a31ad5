"""The joints' first-order lag (usv_arm_common.lag): its ZOH discretisation, the lifted horizon, the plant, the fit."""
import numpy as np
import pytest
from scipy.signal import cont2discrete

from usv_arm_common.lag import (LAG_FIT_GRID, NOMINAL_T_M, LagJointPlant, LiftedLag, lag_fit, lag_response,
                                zoh_coefficients)

T7 = np.array([0.01, 0.03, NOMINAL_T_M, 0.08, 0.15, 0.4, 1.0])


@pytest.mark.parametrize("d", [1e-3, 0.005, 0.01])
def test_zoh_coefficients_are_the_exact_discretisation(d):
    # State [q, q̇], input u: q̇' = (u − q̇)/T. d/T <= 1 here: beyond it scipy's matrix exponential, not the closed
    # form, loses the last digits (e^{-3.7}: 7e-15 off).
    a, b, c = zoh_coefficients(T7, d)
    for T, ai, bi, ci in zip(T7, a, b, c):
        A = np.array([[0.0, 1.0], [0.0, -1.0 / T]])
        B = np.array([[0.0], [1.0 / T]])
        Ad, Bd, *_ = cont2discrete((A, B, np.eye(2), np.zeros((2, 1))), d, method="zoh")
        assert np.abs(Ad - [[1.0, bi], [0.0, ai]]).max() <= 1e-15
        assert np.abs(Bd[:, 0] - [ci, 1.0 - ai]).max() <= 1e-15


def test_lag_response_composes_over_two_half_periods():
    rng = np.random.default_rng(0)
    qd0, u = rng.uniform(-1, 1, 7), rng.uniform(-1, 1, 7)
    dq, qd = lag_response(T7, qd0, u, 0.01)
    dq1, qd1 = lag_response(T7, qd0, u, 0.005)
    dq2, qd2 = lag_response(T7, qd1, u, 0.005)
    assert np.allclose(dq1 + dq2, dq, rtol=0, atol=1e-15) and np.allclose(qd2, qd, rtol=0, atol=1e-15)
    assert not np.allclose(dq1, 0.5 * dq, rtol=0, atol=1e-9)  # it is not linear in time: the check means something


def test_lifted_horizon_is_the_period_by_period_iteration():
    rng = np.random.default_rng(1)
    t_c, N = 0.01, 20
    qd0, u = rng.uniform(-1, 1, 7), rng.uniform(-1, 1, 7)
    V, H, dq, qd = LiftedLag(t_c, N).predict(T7, qd0, u)
    assert V.shape == H.shape == dq.shape == qd.shape == (7, N)
    free_q, free_v = np.zeros(7), qd0.copy()
    step_q, step_v = np.zeros(7), np.zeros(7)
    for k in range(N):
        d, free_v = lag_response(T7, free_v, u, t_c)
        free_q = free_q + d
        d, step_v = lag_response(T7, step_v, 1.0, t_c)
        step_q = step_q + d
        assert np.allclose(dq[:, k], free_q, rtol=1e-12, atol=1e-15)
        assert np.allclose(qd[:, k], free_v, rtol=1e-12, atol=1e-15)
        assert np.allclose(H[:, k], step_q, rtol=1e-12, atol=1e-15)
        assert np.allclose(V[:, k], step_v, rtol=1e-12, atol=1e-15)


def test_lag_plant_is_the_first_order_lag():
    plant = LagJointPlant(lambda q: (None, None, None), np.zeros(2), [0.05, 0.1])
    plant.step(np.array([1.0, 1.0]), 0.1)
    assert np.allclose(plant.qd, 1 - np.exp(-0.1 / np.array([0.05, 0.1])), atol=1e-12)
    # q = t - T (1 - exp(-t/T)) for a unit step from rest.
    assert np.allclose(plant.q, 0.1 - np.array([0.05, 0.1]) * (1 - np.exp(-0.1 / np.array([0.05, 0.1]))))


def test_lag_fit_recovers_the_time_constant_of_a_pure_lag():
    T = np.array([0.007, 0.02, NOMINAL_T_M, 0.12, 0.5, 0.9])
    y = 1.0 - np.exp(-LAG_FIT_GRID[:, None] / T[None, :])
    assert lag_fit(y) == pytest.approx(T, rel=1e-4, abs=2e-6)
    # and the least-squares lag of a response that is not one: between the two lags it mixes
    mix = 0.5 * (2.0 - np.exp(-LAG_FIT_GRID / 0.03) - np.exp(-LAG_FIT_GRID / 0.09))
    assert 0.03 < lag_fit(mix[:, None])[0] < 0.09
