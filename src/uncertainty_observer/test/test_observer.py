"""The pure T_m observer on a synthetic first-order joint (exact discretisation of eq. 1)."""
import math

import numpy as np
import pytest

from uncertainty_observer.observer import ObserverParams, TimeConstantObserver, implicit_correction

DT, TC = 1e-3, 0.01


def first_order_run(T_of_t, duration, seed=0, noise=1e-3, step_std=0.05, obs=None):
    """Random-walk commands changing every 10 ms; returns [(t, T_est, T_true)] at the ticks."""
    rng = np.random.default_rng(seed)
    obs = obs or TimeConstantObserver(ObserverParams())
    v = np.zeros(7)
    u = np.zeros(7)
    out = []
    for j in range(int(round(duration / DT)) + 1):
        t = j * DT
        T = T_of_t(t)
        if j > 0:
            v = u + (v - u) * math.exp(-DT / T)
        obs.update(t, v + noise * rng.standard_normal(7), u)
        if j % 10 == 0:
            out.append((t, obs.T_m.copy(), T))
            u = np.clip(u + step_std * rng.standard_normal(7), -0.5, 0.5)
    return out, obs


@pytest.mark.parametrize("seed", [0, 1])
def test_tracks_steps_in_T_within_10_percent_after_half_a_second(seed):
    changes = [0.0, 1.0, 2.0, 3.0]
    values = [0.03, 0.08, 0.05]

    def T_of_t(t):
        return values[min(int(t // 1.0), 2)]

    out, obs = first_order_run(T_of_t, 3.0, seed=seed)
    for i, T in enumerate(values):
        window = [est for t, est, _ in out if changes[i] + 0.5 <= t < changes[i + 1]]
        err = np.abs(np.array(window) / T - 1.0)
        assert np.all(np.median(err, axis=0) < 0.10), (T, np.median(err, axis=0))
        assert np.percentile(err, 90) < 0.2, (T, np.percentile(err, 90))
    # it did move: the first window is far from the nominal 0.05
    assert abs(out[-1][1].mean() - 0.05) < 0.005
    assert obs.counters.periods_updated > 250


def test_no_excitation_holds_nominal():
    out, obs = first_order_run(lambda t: 0.03, 0.5, step_std=0.0)
    assert np.all(out[-1][1] == 0.05)
    assert obs.counters.periods_updated == 0


def test_stale_periods_do_not_update():
    obs = TimeConstantObserver(ObserverParams())
    rng = np.random.default_rng(0)
    v, u = np.zeros(7), np.zeros(7)
    for j in range(500):
        t = j * DT
        if j > 0:
            v = u + (v - u) * math.exp(-DT / 0.02)
        obs.update(t, v, u, command_fresh=False)
        if j % 10 == 0:
            u = u + 0.1 * rng.standard_normal(7)
    assert np.all(obs.T_m == 0.05)
    assert obs.counters.periods_stale >= 48


def test_bad_samples_are_counted_and_ignored():
    obs = TimeConstantObserver(ObserverParams())
    z = np.zeros(7)
    assert obs.update(0.0, z, z)
    assert obs.update(0.001, z, z)
    assert not obs.update(0.001, z, z)  # duplicate
    assert not obs.update(0.0005, z, z)  # out of order
    bad = z.copy()
    bad[3] = np.nan
    assert not obs.update(0.002, bad, z)
    assert not obs.update(0.002, z, bad)
    assert obs.update(0.5, z, z)  # gap: reset
    c = obs.counters
    assert (c.duplicates, c.out_of_order, c.rejected_nan, c.resets) == (1, 1, 2, 1)
    assert obs.last_time == 0.5


def test_wild_input_never_gives_nan_and_stays_in_bounds():
    p = ObserverParams()
    obs = TimeConstantObserver(p)
    rng = np.random.default_rng(3)
    for j in range(3000):
        obs.update(j * DT, rng.normal(0, 50, 7), rng.normal(0, 50, 7) if j % 10 == 0 else np.ones(7))
        assert np.all(np.isfinite(obs.kappa1)) and np.all(np.isfinite(obs.kappa2))
    assert np.all(np.isfinite(obs.T_m))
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
    """Noise-free smooth uncertainty (no command): κ1 → z, κ2 → ż, and κ2 does not chatter."""
    obs = TimeConstantObserver(ObserverParams())
    w = 2 * math.pi * 2
    e1, e2, jumps = [], [], []
    prev = None
    for j in range(1001):
        t = j * DT
        v = np.full(7, 0.1 * math.sin(w * t))
        obs.update(t, v, np.zeros(7))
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


# -- the decoupled estimate (inertia callable) ------------------------------------------------------------------
# Two joints on one strongly coupled inertia, each driven by a P velocity servo τ_i = k_i (u_i − q̇_i):
# M q̈ = K (u − q̇). Each joint's time constant (as gen3_sim defines it) is T_i = M_ii / k_i. The response of
# joint i to its own command step starts at [M⁻¹K]_ii = k_i (M⁻¹)_ii, i.e. 1/(M_ii (M⁻¹)_ii) = 55 % of T_i here,
# so an independent per-joint estimate is biased fast; with M(q) the observer decouples the joints.
M2 = np.array([[1.0, 0.6], [0.6, 0.8]])
T2 = np.array([0.04, 0.06])


def coupled_run(inertia, seed, duration=6.0, noise=1e-3):
    from scipy.linalg import expm

    K = np.diag(np.diag(M2) / T2)
    Phi = expm(-np.linalg.solve(M2, K) * DT)  # exact discretisation of q̈ = M⁻¹K (u − q̇), u held
    rng = np.random.default_rng(seed)
    obs = TimeConstantObserver(ObserverParams(n=2, L=(520.0, 520.0)), inertia=inertia)
    v, u, est = np.zeros(2), np.zeros(2), []
    q = np.zeros(2)
    for j in range(int(round(duration / DT)) + 1):
        t = j * DT
        if j > 0:
            q = q + DT * v  # (positions only feed M(q), constant here)
            v = u + Phi @ (v - u)
        obs.update(t, v + noise * rng.standard_normal(2), u, q=q)
        if j % 10 == 0:
            if t >= 1.0:
                est.append(obs.T_m.copy())
            u = np.clip(u + 0.05 * rng.standard_normal(2), -0.5, 0.5)
    return np.median(np.abs(np.array(est) / T2 - 1.0), axis=0), obs


@pytest.mark.parametrize("seed", [0, 1])
def test_decoupling_with_the_inertia_removes_the_coupling_bias(seed):
    calls = []

    def inertia(q):
        calls.append(np.array(q))
        return M2

    err_indep, _ = coupled_run(None, seed)
    err_dec, obs = coupled_run(inertia, seed)
    assert np.all(err_indep > 0.15), err_indep  # the independent estimate is biased (fast)
    assert np.all(err_dec < 0.10), err_dec
    assert np.all(err_dec < 0.3 * err_indep), (err_dec, err_indep)
    assert len(calls) >= 590  # M(q) is evaluated once per control tick, at the measured q
    assert obs.counters.ticks_fitted > 500


def test_tick_fit_alone_is_exact_on_a_noise_free_coupled_arm_and_ignores_a_smooth_disturbance():
    """Fit b (the kink at the ticks) sees only the command steps: a large drifting acceleration does not bias it."""
    from scipy.linalg import expm

    K = np.diag(np.diag(M2) / T2)
    A = np.linalg.solve(M2, K)
    Phi = expm(-A * DT)
    obs = TimeConstantObserver(ObserverParams(n=2, L=(520.0, 520.0)), inertia=lambda q: M2)
    rng = np.random.default_rng(0)
    v, u = np.zeros(2), np.zeros(2)
    for j in range(2001):
        t = j * DT
        if j > 0:
            d = 3.0 * np.array([math.sin(2 * math.pi * 0.7 * t), math.cos(2 * math.pi * 0.4 * t)])  # rad/s²
            ueq = u + np.linalg.solve(A, d)  # the disturbance enters as a (slowly moving) equilibrium shift
            v = ueq + Phi @ (v - ueq)
        obs.update(t, v, u, q=np.zeros(2))
        if j % 10 == 0:
            u = np.clip(u + 0.05 * rng.standard_normal(2), -0.5, 0.5)
    theta_b, var_b = obs.fits()["b"]
    assert np.all(np.abs(1.0 / theta_b / T2 - 1.0) < 0.01), 1.0 / theta_b
    assert np.all(np.isfinite(var_b))


def test_bad_inertia_falls_back_to_the_independent_fit():
    """An inertia callable returning a wrong shape or NaN is not used (the tick is fitted undecoupled)."""
    for bad in (lambda q: np.eye(3), lambda q: np.full((2, 2), np.nan)):
        err, obs = coupled_run(bad, 0, duration=2.0)
        ref, _ = coupled_run(None, 0, duration=2.0)
        assert np.allclose(err, ref)
        assert np.all(np.isfinite(obs.T_m))
