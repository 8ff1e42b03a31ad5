"""The MPC core (arm_mpc_controller.mpc) on a kinematic test plant: Gen3 FK/J, joints as 50 ms lags at 1 kHz."""
import numpy as np
import pinocchio as pin
import pytest

from arm_mpc_controller.baselines import JacobianTransposeIK, pose_error
from arm_mpc_controller.mpc import MPC, MPCParams, NaiveMPC
from usv_arm_common.rotations import so3_log
from usv_arm_common.lag import NOMINAL_T_M, LagJointPlant
from usv_arm_common.model import Q_HOME, load_gen3_model

T_NOM = np.full(7, NOMINAL_T_M)
T_C = 0.01


@pytest.fixture(scope="module")
def model():
    return load_gen3_model()


def params(model, **kw):
    # No wall-clock time limit in tests: outcomes must not depend on how loaded the machine is (max_iter bounds).
    kw.setdefault("max_solve_time_s", 0.0)
    return MPCParams(u_max=tuple(model.velocity_limits), du_max=tuple(model.acceleration_limits * T_C), **kw)


def rot(axis, ang):
    return pin.exp3(np.eye(3)[axis] * ang)


def moving_reference(t):
    """The task circle (r = 0.5 m, 20 s, yaw = angle, 0.5 m above base_link) seen from a heaving, rolling base."""
    th = 2 * np.pi * t / 20.0
    p_w = np.array([0.5 * np.cos(th), 0.5 * np.sin(th), 0.8])
    R_u = rot(0, np.radians(4.0) * np.sin(2 * np.pi * t / 6.0)) @ rot(1, np.radians(3.0) * np.sin(2 * np.pi * t / 4.5))
    o_b = np.array([0.0, 0.0, 0.15 * np.sin(2 * np.pi * t / 5.0)]) + R_u @ np.array([0.0, 0.0, 0.3])
    return R_u.T @ (p_w - o_b), R_u.T @ rot(2, th)


def horizon(ref, t, R0, N_p, h=1e-4):
    """X_d rows k = 1..N_p from a reference function: [p, log(R_ref R0ᵀ), ṗ, ω] (central differences)."""
    rows = []
    for k in range(1, N_p + 1):
        tk = t + k * T_C
        p, R = ref(tk)
        pp, Rp = ref(tk + h)
        pm, Rm = ref(tk - h)
        rows.append(np.concatenate([p, so3_log(R @ R0.T), (pp - pm) / (2 * h), so3_log(Rp @ Rm.T) / (2 * h)]))
    return np.array(rows)


def run_mpc(model, ref, steps, prm=None):
    prm = prm or params(model)
    mpc = MPC(7, prm)
    plant = LagJointPlant(model.fk_jacobian, Q_HOME, T_NOM)
    u_prev = np.zeros(7)
    ep, er, ps, us = [], [], [], []
    for k in range(steps):
        t = k * T_C
        p, R, J = model.fk_jacobian(plant.q)
        pr, Rr = ref(t)
        ep.append(np.linalg.norm(pr - p))
        er.append(np.linalg.norm(so3_log(Rr @ R.T)))
        ps.append(p)
        res = mpc.solve(J, np.r_[p, 0, 0, 0], plant.qd, T_NOM, horizon(ref, t, R, prm.N_p), u_prev)
        assert res.status in ("solved", "solved_inaccurate"), res.reason
        us.append(res.u)
        plant.step(res.u, T_C)
        u_prev = res.u
    return np.array(ep), np.array(er), np.array(ps), np.array(us)


def random_problem(model, rng, u_max):
    q = Q_HOME + rng.uniform(-0.6, 0.6, 7)
    p, R, J = model.fk_jacobian(q)
    X_d = np.zeros((20, 12))
    X_d[:, :3] = p + rng.uniform(-0.3, 0.3, 3)
    X_d[:, 3:6] = rng.uniform(-0.6, 0.6, 3)
    X_d[:, 6:] = rng.uniform(-1.0, 1.0, 6)
    qd0 = rng.uniform(-1, 1, 7) * u_max
    T_m = rng.uniform(0.01, 0.3, 7)
    return J, np.r_[p, 0, 0, 0], qd0, T_m, X_d


def test_so3_log_matches_pinocchio_including_near_pi():
    rng = np.random.default_rng(1)
    Rs, ws = [], []
    for k in range(200):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        ang = [1e-9, 1e-4, 0.3, 2.0, np.pi - 1e-5, np.pi - 1e-2][k % 6]
        ws.append(axis * ang)
        Rs.append(pin.exp3(axis * ang))
    out = so3_log(np.array(Rs))
    for w, R, o in zip(ws, Rs, out):
        assert np.allclose(pin.exp3(o), R, atol=1e-9)
        assert np.linalg.norm(o) <= np.pi + 1e-9
        assert np.allclose(o, w, atol=1e-6)


def test_vectorised_qp_equals_naive_loops(model):
    rng = np.random.default_rng(2)
    prm = params(model, eps_abs=1e-9, eps_rel=1e-9, max_iter=20000)
    fast, naive = MPC(7, prm), NaiveMPC(7, prm)
    for _ in range(8):
        J, x0, qd0, T_m, X_d = random_problem(model, rng, model.velocity_limits)
        u_prev = rng.uniform(-1, 1, 7) * model.velocity_limits
        P1, q1, l1, h1 = fast.build_qp(J, x0, qd0, T_m, X_d, u_prev)
        P2, q2, A2, l2, h2 = naive.build_qp(J, x0, qd0, T_m, X_d, u_prev)
        assert np.allclose(P1, P2, rtol=1e-10, atol=1e-10 * np.abs(P2).max())
        assert np.allclose(q1, q2, rtol=1e-10, atol=1e-10 * np.abs(q2).max())
        assert np.allclose(l1, l2) and np.allclose(h1, h2)
        assert np.allclose(fast._prob.A.toarray(), A2)
        r1 = fast.solve(J, x0, qd0, T_m, X_d, u_prev)
        r2 = naive.solve(J, x0, qd0, T_m, X_d, u_prev)
        assert r1.status == r2.status == "solved"
        assert np.allclose(r1.u_sequence, r2.u_sequence, atol=1e-5)


def test_commands_inside_both_bounds_for_random_problems(model):
    """Property: whatever the state, reference, T_m, previous command or solver outcome, u stays in both bounds."""
    rng = np.random.default_rng(3)
    u_max, du_max = model.velocity_limits, model.acceleration_limits * T_C
    # One instance across all draws (warm starts from unrelated problems), and a starved solver that fails often.
    for prm in (params(model), params(model, max_iter=3)):
        mpc = MPC(7, prm)
        statuses = set()
        u_prev = np.zeros(7)
        for i in range(150):
            J, x0, qd0, T_m, X_d = random_problem(model, rng, u_max)
            if i % 10 == 0:
                X_d[rng.integers(20), rng.integers(12)] = np.nan
            if i % 7 == 0:  # a previous command the caller got wrong (out of range)
                u_prev = rng.uniform(-2, 2, 7) * u_max
            res = mpc.solve(J, x0, qd0, T_m, X_d, u_prev)
            statuses.add(res.status)
            ref = np.clip(u_prev, -u_max, u_max)
            assert np.all(np.isfinite(res.u))
            assert np.all(np.abs(res.u) <= u_max + 1e-12)
            assert np.all(np.abs(res.u - ref) <= du_max + 1e-12)
            assert np.all(np.abs(res.u_sequence) <= u_max + 1e-9)
            u_prev = res.u
        assert "fallback_shifted" in statuses or "fallback_zero" in statuses
        if prm.max_iter > 3:
            assert "solved" in statuses  # the bounds hold on real solutions, not only on fallbacks


def test_step_reference_converges_without_overshoot(model):
    p0, R0 = model.fk(Q_HOME)
    dp = np.array([0.05, 0.0, -0.03])
    target = (p0 + dp, R0 @ rot(0, np.radians(3.0)))
    ep, er, ps, us = run_mpc(model, lambda t: target, 150)
    assert ep[-1] < 1e-3 and er[-1] < np.radians(0.05)
    # Stated bound: the motion along the step overshoots by less than 2 % of the step.
    along = (ps - p0) @ dp / np.linalg.norm(dp)
    assert along.max() < 1.02 * np.linalg.norm(dp)
    # And the error never grows back once it has shrunk below 1 mm.
    first = np.argmax(ep < 1e-3)
    assert ep[first] < 1e-3 and np.all(ep[first:] < 1.5e-3)


def test_tracks_moving_reference_better_than_jacobian_transpose(model):
    steps = 400
    ep, er, _, _ = run_mpc(model, moving_reference, steps)
    jt = JacobianTransposeIK(u_max=model.velocity_limits)
    plant = LagJointPlant(model.fk_jacobian, Q_HOME, T_NOM)
    ep_jt, er_jt = [], []
    for k in range(steps):
        p, R, J = model.fk_jacobian(plant.q)
        pr, Rr = moving_reference(k * T_C)
        e = pose_error(p, R, pr, Rr)
        ep_jt.append(np.linalg.norm(e[:3]))
        er_jt.append(np.linalg.norm(e[3:]))
        plant.step(jt.command(J, e), T_C)
    skip = 50  # both start on the reference; compare after the start-up transient
    assert np.mean(ep[skip:]) < 0.5 * np.mean(ep_jt[skip:])
    assert np.mean(er[skip:]) < 0.5 * np.mean(er_jt[skip:])
    assert np.mean(ep[skip:]) < 0.005  # within 5 mm on the kinematic plant with a perfect prediction


def _running_mpc(model, prm, periods=5):
    """An MPC that has solved a few periods of a moving reference; returns it, the plant and the last result."""
    mpc = MPC(7, prm)
    plant = LagJointPlant(model.fk_jacobian, Q_HOME, T_NOM)
    p0, R0 = model.fk(Q_HOME)
    u_prev = np.zeros(7)
    for k in range(periods):
        p, R, J = model.fk_jacobian(plant.q)
        res = mpc.solve(J, np.r_[p, 0, 0, 0], plant.qd, T_NOM, horizon(moving_reference, k * T_C, R, prm.N_p), u_prev)
        plant.step(res.u, T_C)
        u_prev = res.u
    return mpc, plant, res


def test_failure_path_shifted_then_zero_then_recovers(model):
    prm = params(model)
    mpc, plant, last = _running_mpc(model, prm)
    assert last.status == "solved" and mpc.failures == 0
    p, R, J = model.fk_jacobian(plant.q)
    X_bad = horizon(moving_reference, 0.05, R, prm.N_p)
    X_bad[3, 2] = np.nan
    u_prev = last.u
    plan = last.u_sequence
    du_max = model.acceleration_limits * T_C
    for f in range(1, prm.N_c + 4):
        res = mpc.solve(J, np.r_[p, 0, 0, 0], plant.qd, T_NOM, X_bad, u_prev)
        assert mpc.failures == f and mpc.consecutive_failures == f
        assert "non-finite X_d" in res.reason
        assert np.all(np.abs(res.u - u_prev) <= du_max + 1e-12)
        assert np.all(np.abs(res.u) <= model.velocity_limits + 1e-12)
        if f < prm.N_c:
            assert res.status == "fallback_shifted"
            expect = np.clip(plan[f], u_prev - du_max, u_prev + du_max)
            assert np.allclose(res.u, expect)
        else:
            assert res.status == "fallback_zero"
            # Ramp to zero at the rate limit: |u| shrinks by du_max per period (or reaches 0).
            assert np.allclose(np.abs(res.u), np.maximum(np.abs(u_prev) - du_max, 0.0))
        u_prev = res.u
    good = horizon(moving_reference, 0.05, R, prm.N_p)
    res = mpc.solve(J, np.r_[p, 0, 0, 0], plant.qd, T_NOM, good, u_prev)
    assert res.status == "solved" and mpc.consecutive_failures == 0 and mpc.failures == prm.N_c + 3


def test_starved_solver_falls_back_with_its_status(model):
    prm = params(model)
    mpc, plant, last = _running_mpc(model, prm)
    # Same instance, now allowed one iteration at a tolerance it cannot reach.
    mpc._solver.update_settings(max_iter=1, eps_abs=1e-12, eps_rel=1e-12)
    p, R, J = model.fk_jacobian(plant.q)
    res = mpc.solve(J, np.r_[p, 0, 0, 0], plant.qd, T_NOM, horizon(moving_reference, 0.05, R, prm.N_p), last.u)
    assert res.status == "fallback_shifted" and "maximum iterations" in res.reason
    assert mpc.failures == 1
    fresh = MPC(7, params(model, max_iter=1, eps_abs=1e-12, eps_rel=1e-12))
    res = fresh.solve(J, np.r_[p, 0, 0, 0], plant.qd, T_NOM, horizon(moving_reference, 0.05, R, prm.N_p), last.u)
    assert res.status == "fallback_zero" and fresh.failures == 1  # no previous plan to shift


def test_bad_values_are_rejected_not_raised(model):
    prm = params(model)
    mpc, plant, last = _running_mpc(model, prm)
    p, R, J = model.fk_jacobian(plant.q)
    X_d = horizon(moving_reference, 0.05, R, prm.N_p)
    for T_bad in (np.full(7, -0.05), np.r_[np.inf, T_NOM[1:]]):
        res = mpc.solve(J, np.r_[p, 0, 0, 0], plant.qd, T_bad, X_d, last.u)
        assert res.status.startswith("fallback") and "T_m" in res.reason
    res = mpc.solve(J, np.r_[p, 0, 0, 0], plant.qd, T_NOM, X_d, np.full(7, np.nan))
    assert np.all(np.isfinite(res.u)) and mpc.rejected_inputs == 3


def test_wrong_shapes_and_params_raise_clear_errors(model):
    mpc = MPC(7, params(model))
    J = model.jacobian(Q_HOME)
    with pytest.raises(ValueError, match="X_d has shape"):
        mpc.solve(J, np.zeros(6), np.zeros(7), T_NOM, np.zeros((5, 12)), np.zeros(7))
    with pytest.raises(ValueError, match="N_c <= N_p"):
        MPC(7, MPCParams(N_p=5, N_c=10))
    with pytest.raises(ValueError, match="u_max"):
        MPC(7, MPCParams(u_max=(1.0, 2.0)))
    with pytest.raises(ValueError, match="unknown parameter"):
        MPCParams.from_dict({"N_p": 20, "Np": 3})


def test_compiled_solver_calls_match_the_public_osqp_api(model):
    # MPC.solve talks to OSQP's compiled solver directly (cheaper); the public wrapper is its fallback if a
    # future osqp hides it. Both paths must give the same plans, period after period.
    prm = params(model)
    fast, plain = MPC(7, prm), MPC(7, prm)
    plant = LagJointPlant(model.fk_jacobian, Q_HOME, T_NOM)
    u_prev = np.zeros(7)
    for k in range(30):
        p, R, J = model.fk_jacobian(plant.q)
        args = (J, np.r_[p, 0, 0, 0], plant.qd, T_NOM, horizon(moving_reference, k * T_C, R, prm.N_p), u_prev)
        a = fast.solve(*args)
        plain._ext = None  # set after the first solve: the wrapper's update/solve from then on
        b = plain.solve(*args)
        assert fast._ext is not None and a.status == b.status == "solved" and a.iterations == b.iterations
        assert np.array_equal(a.u_sequence, b.u_sequence)
        plant.step(a.u, T_C)
        u_prev = a.u


@pytest.mark.parametrize("N_c", [10, 5])
def test_fast_path_matches_the_reference_construction_in_closed_loop(model, N_c):
    """MPC's in-place, cached hot path against NaiveMPC's loops on a closed-loop sequence with everything a
    controller tick passes: a posture velocity, joint-limit bounds on some periods, and a T_m that stays put for
    a while (the T_m-only part is reused) and then changes. The QP data must agree to rounding, a running instance
    must build bit for bit what a fresh one builds (nothing stale survives a period), and both must solve to the
    same plan within the solver's tolerance."""
    prm = params(model, N_c=N_c, eps_abs=1e-9, eps_rel=1e-9, max_iter=20000)
    fast, naive = MPC(7, prm), NaiveMPC(7, prm)
    plant = LagJointPlant(model.fk_jacobian, Q_HOME, T_NOM)
    u_max = model.velocity_limits
    rng = np.random.default_rng(5)
    u_prev = np.zeros(7)
    T_m = T_NOM
    for k in range(40):
        if k % 10 == 0:
            T_m = T_NOM * rng.uniform(0.7, 1.4, 7)  # held for 10 periods, then a new one
        p, R, J = model.fk_jacobian(plant.q)
        x0 = np.r_[p, 0, 0, 0]
        X_d = horizon(moving_reference, k * T_C, R, prm.N_p)
        u_pref = 0.5 * (Q_HOME - plant.q)
        bounds = None
        if k % 3 == 1:
            lo = rng.uniform(-1.0, 0.2, 7) * u_max
            bounds = (lo, np.minimum(lo + rng.uniform(0.0, 1.0, 7) * u_max, u_max))
        args = (J, x0, plant.qd, T_m, X_d, u_prev, u_pref, bounds)
        P1, q1, l1, h1 = fast.build_qp(*args)
        P2, q2, _, l2, h2 = naive.build_qp(*args)
        assert np.allclose(P1, P2, rtol=1e-10, atol=1e-10 * np.abs(P2).max())
        assert np.allclose(q1, q2, rtol=1e-10, atol=1e-10 * np.abs(q2).max())
        assert np.allclose(l1, l2, rtol=0, atol=1e-12) and np.allclose(h1, h2, rtol=0, atol=1e-12)
        for a, b in zip((P1, q1, l1, h1), MPC(7, prm).build_qp(*args)):
            assert np.array_equal(a, b)
        r1, r2 = fast.solve(*args), naive.solve(*args)
        assert fast._ext is not None and r1.status == r2.status == "solved"
        assert np.allclose(r1.u_sequence[1:], r2.u_sequence[1:], rtol=0, atol=1e-5)
        assert np.allclose(r1.u, np.clip(r2.u, u_prev - fast.du_max, u_prev + fast.du_max), rtol=0, atol=1e-5)
        plant.step(r1.u, T_C)
        u_prev = r1.u


def test_invalid_posture_and_bounds_are_ignored_as_before(model):
    """A non-finite or mis-shaped u_pref counts as none, non-finite u_bounds as none: same plan, bit for bit."""
    prm = params(model)
    p, R, J = model.fk_jacobian(Q_HOME)
    args = (J, np.r_[p, 0, 0, 0], np.zeros(7), T_NOM, horizon(moving_reference, 0.0, R, prm.N_p), np.zeros(7))
    ref = MPC(7, prm).solve(*args)
    for u_pref, bounds in ((np.full(7, np.nan), None), (np.zeros(3), None),
                           (None, (np.full(7, -np.inf), np.zeros(7))), (None, (np.zeros(7),))):
        res = MPC(7, prm).solve(*args, u_pref, bounds)
        assert res.status == ref.status and np.array_equal(res.u_sequence, ref.u_sequence)


def test_a_sigint_during_the_solve_reaches_the_process(model):
    """OSQP catches a SIGINT that arrives mid-solve and only reports it; the MPC delivers it again (Ctrl-C works)."""
    import os
    import signal
    import threading

    got = []
    previous = signal.signal(signal.SIGINT, lambda signum, _f: got.append(signum))
    try:
        # A solve that cannot converge (eps 1e-15) and runs until its 2 s time limit, so the signal lands inside it.
        mpc = MPC(7, params(model, eps_abs=1e-15, eps_rel=0.0, max_iter=10**9, max_solve_time_s=2.0))
        rng = np.random.default_rng(0)
        args = (rng.normal(size=(6, 7)), np.zeros(6), np.zeros(7), T_NOM, 0.1 * rng.normal(size=(mpc.N_p, 12)),
                np.zeros(7))
        timer = threading.Timer(0.05, os.kill, (os.getpid(), signal.SIGINT))
        timer.start()
        res = mpc.solve(*args)
        timer.join()
        for _ in range(10):  # Python runs the handler at its next bytecode boundary
            if got:
                break
            threading.Event().wait(0.01)
    finally:
        signal.signal(signal.SIGINT, previous)
    assert res.reason == "solver: interrupted" and res.status.startswith("fallback")
    assert got == [signal.SIGINT]
