"""The pure T_m observer on synthetic first-order joints (exact discretisation of eq. 1), with the world's faults."""
import math

import numpy as np
import pytest

from uncertainty_observer.observer import (ObserverParams, TimeConstantObserver, first_order_fit,
                                           implicit_correction)
from usv_arm_common.lag import NOMINAL_T_M

DT, TC = 1e-3, 0.01
T7 = np.array([0.04, 0.06, 0.05, 0.08, 0.03, 0.07, 0.05])


def lag_run(T_of_t, duration, *, seed=0, noise=1e-3, step_std=0.02, delay=0.0, coulomb=0.0, obs=None,
            params=None, warmup=2.0):
    """Seven independent lags v̇ = (u(t − delay) − v)/T − coulomb·sgn(v), commands a random walk every 10 ms
    (about the MPC's step sizes), joint states at 1 kHz with white noise. Returns the relative errors of T̂_m at
    the ticks after the warm-up (array ticks × joints) and the observer."""
    rng = np.random.default_rng(seed)
    p = params or ObserverParams(command_delay_s=delay)
    obs = obs or TimeConstantObserver(p)
    v, u = np.zeros(7), np.zeros(7)
    drive = np.zeros(7)
    queue = []  # (effect time, command)
    errs = []
    n_delay = int(round(delay / DT))
    for j in range(int(round(duration / DT)) + 1):
        t = j * DT
        T = T_of_t(t)
        if j > 0:
            target = drive - coulomb * T * np.sign(v)  # Coulomb friction as an offset of the lag's input
            v = target + (v - target) * np.exp(-DT / T)
        obs.update(t, v + noise * rng.standard_normal(7))
        if j % 10 == 0:
            if t >= warmup:
                errs.append(np.abs(obs.T_m / T - 1.0))
            # a slowly wandering command with steps of step_std around a sine (the joints keep moving)
            u = 0.3 * np.sin(2 * np.pi * 0.2 * t + np.arange(7)) + np.clip(
                u - 0.3 * np.sin(2 * np.pi * 0.2 * (t - TC) + np.arange(7)) + step_std * rng.standard_normal(7),
                -0.1, 0.1)
            obs.command(t, u)
            queue.append((j + n_delay, u.copy()))
        while queue and queue[0][0] <= j:  # the drive takes the command from its effect sample on
            drive = queue.pop(0)[1]
    return np.array(errs), obs


@pytest.mark.parametrize("noise,delay,coulomb", [(0.0, 0.0, 0.0), (1e-3, 0.0, 0.0), (1e-3, 0.005, 0.0),
                                                 (1e-3, 0.002, 0.5), (2e-3, 0.01, 0.0)])
def test_tick_fit_within_10_percent_under_noise_delay_and_friction(noise, delay, coulomb):
    """The grid of bench/observer_tm.py in a fast form: median error <= 10 %, and every joint within three of its
    own reported standard deviations (the confidence the MPC's gate relies on is honest)."""
    errs, obs = lag_run(lambda t: T7, 12.0, noise=noise, delay=delay, coulomb=coulomb)
    per_joint = np.median(errs[-300:], axis=0)
    rel_std = obs.T_m_std / obs.T_m
    assert np.median(per_joint) <= 0.10, per_joint
    assert np.all(per_joint <= 3.0 * rel_std + 0.02), (per_joint, rel_std)
    assert abs(obs.command_delay - delay) <= 0.001 + 1e-9, obs.command_delay
    assert np.all(np.isfinite(obs.T_m_std)) and np.all(rel_std < 0.5)
    if coulomb:
        assert obs.counters.stuck_windows > 0


def test_tick_fit_finds_a_delay_it_was_not_told():
    errs, obs = lag_run(lambda t: T7, 10.0, noise=5e-4, delay=0.0035,
                        params=ObserverParams(command_delay_s=0.002))
    assert obs.command_delay == pytest.approx(0.0035, abs=0.0006)
    assert np.median(errs[-200:]) < 0.10


def test_tick_fit_tracks_a_change_of_T_m():
    fast, slow = T7 * 0.7, T7 * 1.4

    def T_of_t(t):
        return fast if t < 15.0 else slow

    p = ObserverParams(fit_window_s=3.0)
    errs, _ = lag_run(T_of_t, 30.0, params=p, warmup=0.0, noise=5e-4)
    ticks = np.arange(errs.shape[0]) * TC
    assert np.median(errs[(ticks > 10) & (ticks < 15)]) < 0.10
    assert np.median(errs[ticks > 25]) < 0.10


def test_paper_estimator_tracks_a_step_in_T_m_on_a_clean_joint():
    values = [0.03, 0.08]

    def T_of_t(t):
        return np.full(7, values[0] if t < 3.0 else values[1])

    p = ObserverParams(estimator="paper", fit_window_s=0.5)
    errs, obs = lag_run(T_of_t, 6.0, noise=0.0, step_std=0.05, params=p, warmup=0.0)
    ticks = np.arange(errs.shape[0]) * TC
    # the differentiator's lag leaves κ1 a little behind z: about 5 % slow, on both sides of the step
    assert np.median(errs[(ticks > 2.0) & (ticks < 3.0)]) < 0.08
    assert np.median(errs[ticks > 5.0]) < 0.08
    assert obs.counters.periods_updated > 300


def test_no_excitation_holds_nominal_and_says_it_knows_nothing():
    obs2 = TimeConstantObserver(ObserverParams())
    for j in range(500):
        obs2.update(j * DT, np.zeros(7))
        if j % 10 == 0:
            obs2.command(j * DT, np.zeros(7))
    assert np.all(obs2.T_m == NOMINAL_T_M) and np.all(obs2.T_m_std == obs2.p.T_max)
    assert obs2.counters.periods_updated == 0 and obs2.counters.switches == 0


def test_held_commands_are_not_switches():
    obs = TimeConstantObserver(ObserverParams())
    for j in range(300):
        obs.update(j * DT, np.full(7, 0.1))
        if j % 10 == 0:
            obs.command(j * DT, np.full(7, 0.1))  # the same command re-sent
    assert obs.counters.switches == 1  # the first (from rest) only
    assert np.all(obs.T_m == NOMINAL_T_M)


def test_bad_samples_and_commands_are_counted_and_ignored():
    obs = TimeConstantObserver(ObserverParams())
    z = np.zeros(7)
    assert obs.update(0.0, z)
    assert obs.update(0.001, z)
    assert not obs.update(0.001, z)  # duplicate
    assert not obs.update(0.0005, z)  # out of order
    bad = z.copy()
    bad[3] = np.nan
    assert not obs.update(0.002, bad)
    assert not obs.command(0.002, bad)
    assert obs.command(0.002, z)
    assert not obs.command(0.001, z)  # stamped before the previous command
    assert obs.update(0.5, z)  # gap: reset
    c = obs.counters
    assert (c.duplicates, c.out_of_order, c.rejected_nan, c.resets, c.commands_rejected) == (1, 1, 1, 1, 2)
    assert obs.last_time == 0.5


@pytest.mark.parametrize("estimator", ["tick_fit", "paper"])
def test_wild_input_never_gives_nan_and_stays_in_bounds(estimator):
    p = ObserverParams(estimator=estimator)
    obs = TimeConstantObserver(p)
    rng = np.random.default_rng(3)
    for j in range(3000):
        if j % 10 == 0:
            obs.command(j * DT, rng.normal(0, 50, 7))
        obs.update(j * DT, rng.normal(0, 50, 7))
        assert np.all(np.isfinite(obs.kappa1)) and np.all(np.isfinite(obs.kappa2))
    assert np.all(np.isfinite(obs.T_m)) and np.all(np.isfinite(obs.T_m_std))
    assert np.all((obs.T_m >= p.T_min) & (obs.T_m <= p.T_max))


def test_implicit_correction_solves_the_inclusion():
    rng = np.random.default_rng(1)
    p = rng.normal(0, 1e-4, 1000)
    A, B, C = 3e-3, 2e-5, 1e-6
    e, s = implicit_correction(p, A, B, C)
    resid = e + A * np.cbrt(e) ** 2 * np.sign(e) + B * np.cbrt(e) + C * s - p
    assert np.max(np.abs(resid)) < 1e-15
    assert np.all(np.abs(s) <= 1 + 1e-12)
    assert np.all((e == 0) | (s == np.sign(e)))
    inside = np.abs(p) <= C
    assert np.all(e[inside] == 0) and np.all(e[~inside] != 0)


def test_observer_estimates_z_and_its_derivative_without_chattering():
    """Eq. (4), noise-free smooth uncertainty (no command): κ1 → z, κ2 → ż, and κ2 does not chatter."""
    obs = TimeConstantObserver(ObserverParams())
    w = 2 * math.pi * 2
    e1, e2, jumps = [], [], []
    prev = None
    for j in range(1001):
        t = j * DT
        v = np.full(7, 0.1 * math.sin(w * t))
        obs.update(t, v)
        if t > 0.5:
            e1.append(obs.kappa1[0] - v[0])
            e2.append(obs.kappa2[0] - 0.1 * w * math.cos(w * t))
            jumps.append(abs(obs.kappa2[0] - prev))
        prev = obs.kappa2[0]
    assert np.max(np.abs(e1)) < 1e-3  # of an amplitude 0.1
    assert np.max(np.abs(e2)) < 0.05  # of an amplitude 1.26
    # explicit Euler would jump by lambda2 * L * dt = 0.57 rad/s^2 each sample
    assert max(jumps) < 0.05


def test_bad_params_are_refused():
    with pytest.raises(ValueError, match="T_min < T_max"):
        TimeConstantObserver(ObserverParams(T_min=0.2, T_max=0.1))
    with pytest.raises(ValueError, match="L must be"):
        TimeConstantObserver(ObserverParams(L=(1.0, 2.0)))
    with pytest.raises(ValueError, match="estimator"):
        TimeConstantObserver(ObserverParams(estimator="magic"))
    with pytest.raises(ValueError, match="window_s"):
        TimeConstantObserver(ObserverParams(window_s=0.02))


# -- coupled joints --------------------------------------------------------------------------------------------
# Two joints on one strongly coupled inertia, each driven by a P velocity servo τ_i = k_i (u_i − q̇_i):
# M q̈ = K (u − q̇). The response of joint i to its own command step starts at [M⁻¹K]_ii, 1/(M_ii (M⁻¹)_ii) = 55 %
# of the locked-joint M_ii/k_i here, so a per-joint fit of the kink alone is biased fast; the tick fit fits
# the coupling and reports the lag that fits joint i's own step response best (first_order_fit).
M2 = np.array([[1.0, 0.6], [0.6, 0.8]])
K2 = np.diag(np.diag(M2) / np.array([0.04, 0.06]))


def coupled_run(inertia, seed, duration=6.0, noise=3e-4, disturbance=0.0):
    from scipy.linalg import expm

    A = np.linalg.solve(M2, K2)
    Phi = expm(-A * DT)  # exact discretisation of q̈ = M⁻¹K (u − q̇), u held
    rng = np.random.default_rng(seed)
    obs = TimeConstantObserver(ObserverParams(n=2, L=(520.0, 520.0)), inertia=inertia)
    v, u, est = np.zeros(2), np.full(2, 0.2), []
    for j in range(int(round(duration / DT)) + 1):
        t = j * DT
        if j > 0:
            d = disturbance * np.array([math.sin(2 * math.pi * 0.7 * t), math.cos(2 * math.pi * 0.4 * t)])
            ueq = u + np.linalg.solve(A, d)  # a smooth disturbance: a slowly moving equilibrium shift
            v = ueq + Phi @ (v - ueq)
        obs.update(t, v + noise * rng.standard_normal(2), np.zeros(2))
        if j % 10 == 0:
            if t >= 3.0:
                est.append(obs.T_m.copy())
            u = np.clip(u + 0.05 * rng.standard_normal(2), 0.1, 0.5)
            obs.command(t, u)
    return np.median(np.array(est), axis=0), obs


@pytest.mark.parametrize("with_inertia", [False, True])
def test_tick_fit_on_coupled_joints_gives_the_own_step_lag_despite_a_disturbance(with_inertia):
    truth = first_order_fit(np.linalg.solve(M2, K2))
    est, obs = coupled_run((lambda q: M2) if with_inertia else None, 0, disturbance=3.0)
    assert np.all(np.abs(est / truth - 1.0) < 0.05), (est, truth)
    assert obs.counters.ticks_fitted > 500


def test_first_order_fit_of_one_lag_is_the_lag():
    assert first_order_fit(np.diag(1.0 / T7)) == pytest.approx(T7, rel=1e-3)
    assert np.all(np.isnan(first_order_fit(-np.eye(3))))  # not a stable coupling


def test_bad_inertia_is_counted_and_not_used():
    for bad in (lambda q: np.eye(3), lambda q: np.full((2, 2), np.nan)):
        est, obs = coupled_run(bad, 0, duration=4.0)
        assert obs.counters.ticks_fitted == 0 and obs.counters.ticks_short > 100
        assert np.all(np.isfinite(obs.T_m))
