"""Accuracy of the online T_m observer on gen3_sim's closed loop (arm on a moving base, PI velocity servos).

Drives ArmOnMovingBase with band-limited random joint-velocity commands at 100 Hz (within velocity and
acceleration limits, around q_home) on a rolling/heaving base, feeds the 1 kHz joint velocities (with
measurement noise) to TimeConstantObserver, and prints the median |T̂ − T_true|/T_true in % over joints after
the first second, plus per joint.  Usage: .venv/bin/python bench/observer_tm.py [--duration 10] [--json]

--recording PATH replays a recorded run (run_experiment.py's <run>/recording/, an .mcap or its directory)
through the core exactly as observer_node does (each joint state stamped in (t_k, t_k + t_c] with the command
stamped t_k, the last command held and the period flagged stale if it is missing; q from the joint states for
the decoupling) and scores the T_m of every tick against /gen3_sim/true_time_constants at the same stamp, after
--warmup seconds, as summary.json's time_constant_error_pct does. --no-decouple: the independent estimate.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
for pkg in ("gen3_sim", "uncertainty_observer", "usv_motion_player"):
    sys.path.insert(0, str(ROOT / "src" / pkg))

from gen3_sim.builtin_motion import SinusoidalBaseMotion  # noqa: E402
from gen3_sim.dynamics import ArmOnMovingBase  # noqa: E402
from uncertainty_observer.observer import ObserverParams, TimeConstantObserver  # noqa: E402

JOINTS = [f"joint_{i}" for i in range(1, 8)]


def load_recording(path):
    """Joint states (stamp ns, velocity, position), commands and true T_m of a recording, in our joint order."""
    from usv_motion_player.bag_io import BagReader

    def ns(st):
        return st.sec * 1_000_000_000 + st.nanosec

    js, cmd, true = {}, {}, {}
    topics = ["/joint_states", "/arm/joint_velocity_command", "/gen3_sim/true_time_constants"]
    for topic, msg, _ in BagReader(path).messages(topics):
        idx = {n: i for i, n in enumerate(msg.name)}
        t = ns(msg.header.stamp)
        if topic == topics[0]:
            js[t] = ([msg.velocity[idx[j]] for j in JOINTS], [msg.position[idx[j]] for j in JOINTS])
        elif topic == topics[1]:
            cmd[t] = np.array([msg.velocity[idx[j]] for j in JOINTS])
        else:
            true[t] = [msg.position[idx[j]] for j in JOINTS]
    return js, cmd, true


def replay(js, cmd, obs, t_c_ns):
    """Feed the joint states to ``obs`` as observer_node's _drain does; T_m at every tick and CPU s/sample."""
    last = np.zeros(7)
    out, cpu = {}, 0.0
    first = True
    for t in sorted(js):
        v, q = js[t]
        fresh = True
        if first:
            u, first = last, False
        else:
            k = ((t - 1) // t_c_ns) * t_c_ns  # t_k < stamp <= t_k + t_c
            if k in cmd:
                u = last = cmd[k]
            else:
                u, fresh = last, False
        c0 = time.process_time()
        obs.update(t * 1e-9, v, u, command_fresh=fresh, q=q)
        cpu += time.process_time() - c0
        if t % t_c_ns == 0:
            out[t] = obs.T_m.copy()
    return out, cpu / max(len(js), 1)


def recording_main(a, over) -> int:
    from uncertainty_observer.observer_node import model_inertia

    try:
        js, cmd, true = load_recording(a.recording)
    except Exception as e:  # a missing or unreadable recording: one line
        print(f"observer_tm: cannot read recording {a.recording}: {e}", file=sys.stderr)
        return 2
    if not js or not cmd or not true:
        print(f"observer_tm: {a.recording} lacks /joint_states, commands or /gen3_sim/true_time_constants",
              file=sys.stderr)
        return 2
    p = ObserverParams(**over)
    obs = TimeConstantObserver(p, inertia=None if a.no_decouple else model_inertia())
    est, cost = replay(js, cmd, obs, int(round(p.t_c * 1e9)))
    stamps = [t for t in sorted(est) if t in true and t / 1e9 >= a.warmup]
    if not stamps:
        print(f"observer_tm: no tick after the {a.warmup} s warm-up with a true T_m", file=sys.stderr)
        return 2
    E = np.array([est[t] for t in stamps])
    T = np.array([true[t] for t in stamps])
    per_joint = np.median(np.abs(E - T) / T, axis=0) * 100
    out = {"recording": str(a.recording), "decoupled": not a.no_decouple, "ticks_scored": len(stamps),
           "median_error_pct": float(np.median(per_joint)), "per_joint_median_error_pct": per_joint.round(2).tolist(),
           "worst_joint_error_pct": float(per_joint.max()), "observer_cpu_us_per_sample": 1e6 * cost,
           "fit_b_weight": obs.fit_weight.round(3).tolist(), "counters": obs.counters.as_dict()}
    if a.json:
        print(json.dumps(out))
    else:
        print(f"T_m observer replayed on {a.recording} ({'decoupled' if out['decoupled'] else 'independent'}), "
              f"{len(stamps)} ticks after {a.warmup} s")
        print(f"median |T_est - T_true|/T_true: {out['median_error_pct']:.2f} %  (target <= 10 %)   worst joint "
              f"{out['worst_joint_error_pct']:.2f} %")
        print("per joint [%]:", " ".join(f"{x:6.2f}" for x in per_joint))
        print(f"observer cost: {out['observer_cpu_us_per_sample']:.1f} us CPU per 7-joint sample")
    return 0


def sim_inertia(sim):
    """M(q) of the simulator's model with the armature (the model the controllers use; the truth is not used)."""
    from uncertainty_observer.observer_node import model_inertia

    return model_inertia(sim.gm)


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
    ap.add_argument("--recording", metavar="PATH", help="replay a recorded run instead of simulating (see above)")
    ap.add_argument("--warmup", type=float, default=5.0, help="--recording: sim seconds not scored (default 5)")
    ap.add_argument("--no-decouple", action="store_true", help="no inertia decoupling (the independent estimate)")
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
        try:
            over[key] = json.loads(val)
        except ValueError:
            print(f"observer_tm: --set {kv}: VALUE must be a JSON number/list", file=sys.stderr)
            return 2
    try:
        ObserverParams(**over).check()
    except ValueError as e:
        print(f"observer_tm: {e}", file=sys.stderr)
        return 2
    if a.recording:
        return recording_main(a, over)
    obs = TimeConstantObserver(ObserverParams(**over), inertia=None if a.no_decouple else sim_inertia(sim))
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
            s = time.process_time()  # CPU time: the machine is shared, wall time is noisy
            obs.update(tt, meas[1], u, q=meas[0])
            t_obs += time.process_time() - s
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
        print(f"observer cost: {out['observer_us_per_sample']:.1f} us CPU per 7-joint sample")
    return 0


if __name__ == "__main__":
    sys.exit(main())
