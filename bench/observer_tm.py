"""Accuracy of the online T_m observer on gen3_sim's closed loop (arm on a moving base, PI velocity servos).

Drives ArmOnMovingBase with band-limited random joint-velocity commands at 100 Hz (within velocity and
acceleration limits, around q_home) on a rolling/heaving base, feeds the 1 kHz joint velocities (with
measurement noise) to TimeConstantObserver, and prints the median |T̂ − T_true|/T_true in % over joints after
the first second, plus per joint.  Usage: .venv/bin/python bench/observer_tm.py [--duration 10] [--json]
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
for pkg in ("gen3_sim", "uncertainty_observer"):
    sys.path.insert(0, str(ROOT / "src" / pkg))

from gen3_sim.builtin_motion import SinusoidalBaseMotion  # noqa: E402
from gen3_sim.dynamics import ArmOnMovingBase  # noqa: E402
from uncertainty_observer.observer import ObserverParams, TimeConstantObserver  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0, help="simulated seconds")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--noise", type=float, default=1e-3, help="joint-velocity measurement noise std [rad/s]")
    ap.add_argument("--amplitude", type=float, default=0.3, help="command amplitude [rad/s]")
    ap.add_argument("--sea", choices=("calm", "rough", "none"), default="rough", help="base motion")
    ap.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override an ObserverParams field, e.g. --set c_rate=3")
    a = ap.parse_args(argv)
    if a.duration <= 1.0:
        print("observer_tm: --duration must be > 1 s (the first second is not scored)", file=sys.stderr)
        return 2
    rng = np.random.default_rng(a.seed)
    sim = ArmOnMovingBase(noise_velocity=a.noise, seed=a.seed)
    amp = {"calm": (0, 0, 0.03, 0.03, 0.03, 0), "rough": (0.1, 0.1, 0.3, 0.1, 0.08, 0.02),
           "none": (0,) * 6}[a.sea]
    base = SinusoidalBaseMotion(amplitudes=amp, periods=(7, 6, 5, 4, 4.5, 9))
    over = {}
    for kv in a.set:
        key, _, val = kv.partition("=")
        if not hasattr(ObserverParams, key) or not val:
            print(f"observer_tm: --set {kv}: expected KEY=VALUE with KEY an ObserverParams field", file=sys.stderr)
            return 2
        over[key] = json.loads(val)
    obs = TimeConstantObserver(ObserverParams(**over))
    dt, tc = sim.dt, obs.p.t_c
    n_sub = int(round(tc / dt))
    steps = int(round(a.duration / tc))
    acc = sim.gm.acceleration_limits
    vlim = np.minimum(sim.gm.velocity_limits, a.amplitude)
    u = np.zeros(7)
    q_home = sim.q.copy()
    errs, t_obs = [], 0.0
    t0 = time.perf_counter()
    q_meas, v_meas = sim.measure()[:2]
    obs.update(0.0, v_meas, u)
    for k in range(steps):
        # Band-limited random command: a random acceleration step per period within the acceleration limits,
        # pulled back towards zero velocity and towards q_home so the arm stays in its workspace.
        target = rng.uniform(-1, 1, 7) * vlim - 0.5 * (sim.q - q_home)
        u = u + np.clip(target - u, -acc * tc, acc * tc)
        u = np.clip(u, -vlim, vlim)
        for j in range(n_sub):
            t = k * tc + j * dt
            sim.step(u, base.state(t))
            meas = sim.measure()
            tt = (k * n_sub + j + 1) * dt
            s = time.perf_counter()
            obs.update(tt, meas[1], u)
            t_obs += time.perf_counter() - s
        if (k + 1) * tc > 1.0:
            T_true = sim.true_time_constants()
            errs.append(np.abs(obs.T_m - T_true) / T_true)
    wall = time.perf_counter() - t0
    errs = np.array(errs) * 100
    per_joint = np.median(errs, axis=0)
    out = {"median_error_pct": float(np.median(errs)), "per_joint_median_error_pct": per_joint.round(2).tolist(),
           "p90_error_pct": float(np.percentile(errs, 90)), "T_true_final": sim.true_time_constants().round(4).tolist(),
           "T_est_final": obs.T_m.round(4).tolist(), "observer_us_per_sample": 1e6 * t_obs / (steps * n_sub),
           "duration_s": a.duration, "sea": a.sea, "noise": a.noise, "wall_s": wall, "counters": obs.counters.as_dict()}
    if a.json:
        print(json.dumps(out))
    else:
        print(f"T_m observer on gen3_sim closed loop ({a.duration:.0f} s, base '{a.sea}', noise {a.noise} rad/s)")
        print(f"median |T_est - T_true|/T_true after 1 s: {out['median_error_pct']:.2f} %  (target <= 10 %)"
              f"   p90 {out['p90_error_pct']:.2f} %")
        print("per joint [%]:", " ".join(f"{x:6.2f}" for x in per_joint))
        print("T_true:", out["T_true_final"], "\nT_est: ", out["T_est_final"])
        print(f"observer cost: {out['observer_us_per_sample']:.1f} us per 7-joint sample")
    return 0


if __name__ == "__main__":
    sys.exit(main())
