#!/usr/bin/env python3
"""Cost of one MPC control period, vectorised + warm-started OSQP (MPC) against the textbook build (NaiveMPC).

One "step" is the MPC's whole share of a controller tick (controllers.Controller.prepare/finish): FK and Jacobian
from the Gen3 model, then MPC.solve with the facade's null-space posture velocity and joint-limit command bounds
(the condensed prediction matrices, the OSQP update and solve). The sequence is realistic: a kinematic plant
(joints as 50 ms first-order lags at 1 kHz, usv_arm_common.lag.LagJointPlant) tracks the task's 0.5 m circle while
the base heaves, rolls and pitches sinusoidally (sea-state-3-like amplitudes), with N_p = 20, N_c = 10 and the
node's default of no OSQP time limit. The MPC closes the loop; the naive build solves the very same problem right
after each MPC step (interleaved, so both see the same machine load) with a fresh OSQP setup each time. The
reference X_d, the posture velocity and the joint-limit bounds are prepared before the timed section (the
predictor's, the reference's and the facade's work, not the MPC's). The MPC's T_m is the nominal one, as the
fixed-T_m laws pass it; ``--varying-tm`` feeds a T_m that changes every period, as an observer's estimate does.

    .venv/bin/python bench/mpc_step.py            # table
    .venv/bin/python bench/mpc_step.py --json     # one JSON object
    .venv/bin/python bench/mpc_step.py --breakdown   # also where the MPC step's time goes
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

# One BLAS thread, as in a control loop: on this shared 2-core machine multi-threaded OpenBLAS makes the naive
# build's larger products 5-15x slower when the other core is busy (measured), which would flatter the speed-up.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
ROOT = Path(__file__).resolve().parent.parent
for pkg in ("usv_arm_common", "gen3_sim", "arm_mpc_controller"):
    sys.path.insert(0, str(ROOT / "src" / pkg))

import numpy as np  # noqa: E402

from arm_mpc_controller.mpc import MPC, MPCParams, NaiveMPC  # noqa: E402
from usv_arm_common.lag import NOMINAL_T_M, LagJointPlant  # noqa: E402
from usv_arm_common.model import Q_HOME, load_gen3_model  # noqa: E402
from usv_arm_common.rotations import rot_x, rot_y, rot_z, so3_log  # noqa: E402

BASE_OFFSET = np.array([0.0, 0.0, 0.3])


def reference_in_base(t: np.ndarray, heave=0.15, roll=np.radians(4.0), pitch=np.radians(3.0)):
    """Task reference (world circle r = 0.5 m at z = 0.8, period 20 s, yaw = angle) seen from a moving base_link.

    usv: heave, roll and pitch sinusoids (periods 5.0, 6.0, 4.5 s); base_link 0.3 m above the usv origin.
    Returns p (T, 3) and R (T, 3, 3) in base_link.
    """
    t = np.asarray(t, dtype=float)
    th = 2 * np.pi * t / 20.0
    p_w = np.stack([0.5 * np.cos(th), 0.5 * np.sin(th), np.full_like(th, 0.8)], axis=-1)
    R_w = rot_z(th)
    R_u = rot_x(roll * np.sin(2 * np.pi * t / 6.0)) @ rot_y(pitch * np.sin(2 * np.pi * t / 4.5))
    o_u = np.stack([np.zeros_like(t), np.zeros_like(t), heave * np.sin(2 * np.pi * t / 5.0)], axis=-1)
    o_b = o_u + R_u @ BASE_OFFSET
    R_bT = np.swapaxes(R_u, -1, -2)
    p_b = (R_bT @ (p_w - o_b)[..., None])[..., 0]
    return p_b, R_bT @ R_w


def horizon_reference(t0: float, R0: np.ndarray, N_p: int, t_c: float, h: float = 1e-4) -> np.ndarray:
    """X_d rows k = 1..N_p: [p, log(R_ref R0ᵀ), ṗ, ω] in base_link (velocities by central differences)."""
    t = t0 + t_c * np.arange(1, N_p + 1)
    p, R = reference_in_base(t)
    pp, Rp = reference_in_base(t + h)
    pm, Rm = reference_in_base(t - h)
    v = (pp - pm) / (2 * h)
    w = so3_log(Rp @ np.swapaxes(Rm, -1, -2)) / (2 * h)
    return np.hstack([p, so3_log(R @ R0.T), v, w])


def closed_loop(control, steps: int, t_c: float = 0.01, step_ref=None):
    """Run a control law on the kinematic plant; control(t, q, qd, p, R, J, u_prev) -> u.

    step_ref=(dp (3,), drot (3,)): a constant reference offset from the home pose instead of the circle.
    Returns position errors [m], attitude errors [rad] and the EE positions, one per period.
    """
    model = load_gen3_model()
    plant = LagJointPlant(model.fk_jacobian, Q_HOME, np.full(model.n, NOMINAL_T_M), dt=0.001)
    u_prev = np.zeros(model.n)
    ep, er, ps = [], [], []
    for k in range(steps):
        t = k * t_c
        p, R, J = model.fk_jacobian(plant.q)
        if step_ref is None:
            pr, Rr = reference_in_base(np.array([t]))
            pr, Rr = pr[0], Rr[0]
        else:
            pr, Rr = step_ref
        ep.append(np.linalg.norm(pr - p))
        er.append(np.linalg.norm(so3_log(Rr @ R.T)))
        ps.append(p)
        u = control(t, plant.q.copy(), plant.qd.copy(), p, R, J, u_prev)
        plant.step(u, t_c)
        u_prev = u
    return np.array(ep), np.array(er), np.array(ps)


def tune_baselines(seconds: float = 8.0) -> None:
    """Sweep the IK gains on the moving circle (mean errors) and a 5 cm / 3 deg step (overshoot)."""
    from arm_mpc_controller.baselines import DampedLeastSquaresIK, JacobianTransposeIK, pose_error

    model = load_gen3_model()
    steps = int(seconds / 0.01)
    p0, R0 = model.fk(Q_HOME)
    step = (p0 + np.array([0.05, 0.0, 0.0]), R0 @ rot_x(np.radians(3.0)))

    def law(ctrl, ff):
        def control(t, q, qd, p, R, J, u_prev):
            if isinstance(ff, tuple):
                pr, Rr = ff
                xd = np.zeros(6)
            else:
                X = horizon_reference(t - 0.01, R, 1, 0.01)[0]
                pr, Rr = reference_in_base(np.array([t]))
                pr, Rr, xd = pr[0], Rr[0], X[6:]
            return ctrl.command(J, pose_error(p, R, pr, Rr), xd, u_prev)
        return control

    um, dm = model.velocity_limits, model.acceleration_limits * 0.01
    rows = []
    for kp, kr in [(40, 10), (50, 7.5), (80, 10), (80, 20), (160, 40), (320, 80)]:
        rows.append((f"JT K_pos={kp} K_rot={kr}", JacobianTransposeIK(kp, kr, um)))
        rows.append((f"JT K_pos={kp} K_rot={kr} +du", JacobianTransposeIK(kp, kr, um, du_max=dm)))
    for k in (2.5, 5, 10, 20):
        rows.append((f"DLS K={k}", DampedLeastSquaresIK(k, 0.02, um, dm)))
    print("+du: rate-limited at acceleration limit x t_c, as the MPC and DLS are")
    print(f"{'law':28}{'circle pos cm':>14}{'circle rot deg':>15}{'step overshoot %':>17}{'step 3 s mm':>14}")
    for name, ctrl in rows:
        ep, er, _ = closed_loop(law(ctrl, None), steps)
        sp_, sr, ps = closed_loop(law(ctrl, step), 300, step_ref=step)
        over = 100 * (np.max((ps - p0) @ np.array([1.0, 0, 0])) - 0.05) / 0.05
        print(f"{name:28}{100 * ep[100:].mean():14.2f}{np.degrees(er[100:]).mean():15.3f}{over:17.1f}"
              f"{1000 * sp_[-1]:14.2f}")


def facade_terms(model, period: float = 20.0, gain: float = 1.0, margin: float = 0.05, limit_time: float = 0.25):
    """The facade's per-tick inputs to MPC.solve besides the state, with ControllerConfig's defaults
    (Controller.posture_velocity, joint_limit_bounds): returns f(t, q) -> (u_posture, u_bounds or None)."""
    sign = float(np.sign(model.jacobian(Q_HOME)[5, 0]) or 1.0)  # joint 1 turned with the circle ("follow")
    omega = 2.0 * np.pi / period
    u_max = model.velocity_limits

    def terms(t, q):
        q_p, qd_p = Q_HOME.copy(), np.zeros(model.n)
        q_p[0] += sign * omega * t
        qd_p[0] = sign * omega
        with np.errstate(invalid="ignore"):  # continuous joints: ±inf limits
            hi = np.clip((model.upper - margin - q) / limit_time, -u_max, u_max)
            lo = np.clip((model.lower + margin - q) / limit_time, -u_max, u_max)
        bounds = None if np.all(hi >= u_max) and np.all(lo <= -u_max) else (np.minimum(lo, hi), hi)
        return qd_p + gain * (q_p - q), bounds
    return terms


def run(steps: int, warmup: int = 50, varying_tm: bool = False, breakdown: bool = False) -> dict:
    model = load_gen3_model()
    # max_solve_time_s 0: the node's default (no wall-clock limit, so the sequence does not depend on the load).
    prm = MPCParams(u_max=tuple(model.velocity_limits), du_max=tuple(model.acceleration_limits * 0.01),
                    max_solve_time_s=0.0)
    mpc = MPC(model.n, prm)
    naive = NaiveMPC(model.n, prm)
    T_plant = np.full(model.n, NOMINAL_T_M)
    plant = LagJointPlant(model.fk_jacobian, Q_HOME, T_plant, dt=0.001)
    terms = facade_terms(model)
    u_prev = np.zeros(model.n)
    parts = {"fk_jacobian": [], "build": [], "osqp_update": [], "osqp_solve": [], "checks_and_result": []}
    if breakdown:  # time the condensing by wrapping the instance's hot path (the timed step then includes it)
        build = mpc._build

        def timed_build(*a):
            t_b = time.perf_counter()
            out = build(*a)
            parts["build"].append(time.perf_counter() - t_b)
            return out
        mpc._build = timed_build
    # The home pose is on the reference at t = 0: the sequence is tracking, not a large initial transient.
    times_mpc, times_naive, statuses, iters, errs = [], [], {}, [], []
    bounded = 0
    for k in range(steps + warmup):
        t = k * prm.t_c
        q, qd = plant.q.copy(), plant.qd.copy()
        p_now, R_now = model.fk(q)  # reference prep (outside the timed step) needs R0
        X_d = horizon_reference(t, R_now, prm.N_p, prm.t_c)
        u_posture, u_bounds = terms(t, q)
        # An estimate that drifts by a few per cent and is new every period (as the observer's is), or the nominal.
        T_m = T_plant * (1.0 + 0.03 * np.sin(2 * np.pi * t / 4.0 + np.arange(model.n))) if varying_tm else T_plant
        t0 = time.perf_counter()
        p, R, J = model.fk_jacobian(q)
        t_fk = time.perf_counter() - t0
        x0 = np.concatenate([p, np.zeros(3)])
        res = mpc.solve(J, x0, qd, T_m, X_d, u_prev, u_posture, u_bounds)
        dt = time.perf_counter() - t0
        if breakdown and k >= warmup:
            info = mpc._ext.info  # OSQP's own timers: update (with the refactorisation) and solve
            parts["fk_jacobian"].append(t_fk)
            parts["osqp_update"].append(info.update_time)
            parts["osqp_solve"].append(info.solve_time)
            parts["checks_and_result"].append(res.total_time_s - parts["build"][-1] - info.run_time)
        if k >= warmup:
            # The naive build on the very same problem, right after: both see the same machine load.
            t1 = time.perf_counter()
            p, R, J = model.fk_jacobian(q)
            naive.solve(J, np.concatenate([p, np.zeros(3)]), qd, T_m, X_d, u_prev, u_posture, u_bounds)
            times_naive.append(time.perf_counter() - t1)
            bounded += u_bounds is not None
            times_mpc.append(dt)
            statuses[res.status] = statuses.get(res.status, 0) + 1
            iters.append(res.iterations)
            errs.append(np.linalg.norm(p - reference_in_base(np.array([t]))[0][0]))
        u_prev = res.u
        plant.step(res.u, prm.t_c)
    parts["build"] = parts["build"][-steps:]  # the timed periods only, as for the other parts
    ms = np.array(times_mpc) * 1e3
    ns = np.array(times_naive) * 1e3
    return {
        "steps": steps,
        "N_p": prm.N_p,
        "N_c": prm.N_c,
        "mpc_step_p50_ms": float(np.percentile(ms, 50)),
        "mpc_step_p99_ms": float(np.percentile(ms, 99)),
        "naive_step_p50_ms": float(np.percentile(ns, 50)),
        "naive_step_p99_ms": float(np.percentile(ns, 99)),
        "speedup": float(np.percentile(ns, 50) / np.percentile(ms, 50)),
        "mpc_iterations_p50": float(np.percentile(iters, 50)),
        "mpc_statuses": statuses,
        "joint_limit_bounded_fraction": bounded / steps,
        "varying_tm": varying_tm,
        "tracking_error_mean_cm": float(np.mean(errs) * 100),
        "cpu_count": os.cpu_count(),
        **({f"{k}_us_p50": float(np.percentile(v, 50) * 1e6) for k, v in parts.items()} if breakdown else {}),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object only")
    ap.add_argument("--steps", type=int, default=2000, help="timed control periods (default 2000)")
    ap.add_argument("--varying-tm", action="store_true",
                    help="feed the MPC a T_m that changes every period (as an observer's estimate does)")
    ap.add_argument("--breakdown", action="store_true",
                    help="also time the step's parts: FK, the condensing, OSQP's update and solve, the rest")
    ap.add_argument("--tune-baselines", action="store_true",
                    help="instead: sweep the IK baselines' gains in closed loop and print a table")
    a = ap.parse_args(argv)
    if a.tune_baselines:
        tune_baselines()
        return 0
    if a.steps < 1:
        print("mpc_step.py: --steps must be >= 1", file=sys.stderr)
        return 2
    out = run(a.steps, varying_tm=a.varying_tm, breakdown=a.breakdown)
    if a.json:
        print(json.dumps(out))
        return 0
    print(f"MPC step, N_p={out['N_p']} N_c={out['N_c']}, {out['steps']} control periods, "
          f"{'varying' if out['varying_tm'] else 'nominal'} T_m, joint-limit bounds on "
          f"{100 * out['joint_limit_bounded_fraction']:.0f} % of them")
    print(f"{'':24}{'p50 [ms]':>10}{'p99 [ms]':>10}")
    print(f"{'MPC (vectorised, warm)':24}{out['mpc_step_p50_ms']:10.3f}{out['mpc_step_p99_ms']:10.3f}")
    print(f"{'naive (loops, setup)':24}{out['naive_step_p50_ms']:10.3f}{out['naive_step_p99_ms']:10.3f}")
    print(f"speedup (naive p50 / MPC p50): {out['speedup']:.1f}x")
    print(f"MPC iterations p50: {out['mpc_iterations_p50']:.0f}; statuses: {out['mpc_statuses']}")
    print(f"closed-loop position error (kinematic plant): {out['tracking_error_mean_cm']:.2f} cm mean")
    if a.breakdown:
        print("MPC step's parts, p50 [us]: " + ", ".join(
            f"{k} {out[f'{k}_us_p50']:.1f}" for k in ("fk_jacobian", "build", "osqp_update", "osqp_solve",
                                                     "checks_and_result")))
    return 0


if __name__ == "__main__":
    sys.exit(main())
