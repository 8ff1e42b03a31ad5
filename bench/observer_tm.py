"""Accuracy of the online T_m observer in the realistic world, over joint-velocity noise and command delay.

Each cell of the grid runs the pure closed loop (experiment.closed_loop: gen3_sim's arm at
1 kHz on a bundled bag, the controller at 100 Hz) with the realistic world's plant (config/worlds/realistic.yaml:
payload, inertia errors drawn from plant_seed, friction), a command path with the cell's delay (jitter 0.5 ms,
commands taken at the drive's 1 ms cycle) and the cell's joint-velocity measurement: ``encoders`` are the world's
quantised encoders with differenced velocity (about 1.6e-3 rad/s RMS), a number is white noise of that std on
the exact velocity. The commands come from ``mpc_fixed_tm`` (the MPC with the nominal T_m), so every estimator
sees the same data whatever it estimates. Each estimator (observer.py: ``tick_fit``, the project's, and
``paper``, eq. 4 with T_m from κ1) is then fed those joint states and commands as observer_node feeds them (a
command stamped t_k before the joint states after it; the observer told the cell's delay, as the world tells
it) and scored at every tick after the warm-up against the simulator's true T_m: the median over joints of each
joint's median |T̂ − T| / T, the worst joint's, and the median reported std relative to T̂.

Usage: .venv/bin/python bench/observer_tm.py [--quick] [--duration 40] [--warmup 10] [--jobs 2] [--json]
       [--out out/observer_tm]   (--quick: open sea, encoders and 5e-3, delays 0 and 2 ms, 20 s)
       .venv/bin/python bench/observer_tm.py --recording RUN/recording   (score a run's own observer input)
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
for pkg in ("usv_arm_common", "gen3_sim", "uncertainty_observer", "usv_motion_player", "arm_mpc_controller"):
    sys.path.insert(0, str(ROOT / "src" / pkg))

JOINTS = [f"joint_{i}" for i in range(1, 8)]
SEAS = {"inner_bay": "inner_bay_ss1", "open_sea": "open_sea_ss3"}
NOISES = ("encoders", 0.001, 0.005)
DELAYS_MS = (0.0, 2.0, 5.0, 10.0)
ESTIMATORS = ("tick_fit", "paper")


def observer_params(**kw):
    """ObserverParams of observer_node in the realistic world (as the node reads them), with changes."""
    from experiment import world_loop
    from experiment.world import load_world

    return world_loop.observer_params(load_world("realistic"), **kw)


def collect(sea: str, noise, delay_ms: float, duration: float, seed: int) -> list:
    """Joint states, commands and true T_m of one cell (closed_loop's samples list)."""
    from arm_mpc_controller.params import config_from_params
    from experiment.closed_loop import run_closed_loop
    from experiment import world_loop
    from experiment.world import load_world
    from gen3_sim.command_path import CommandPath
    from gen3_sim.sensors import encoders_from_params
    from usv_motion_player.base_motion import load_base_motion

    sim = world_loop.sim_values(load_world("realistic"), seed)  # noise and plant seeds + seed, as a run's
    # The commands of config/arm_mpc_controller.yaml's MPC (the ideal world sets no controller parameter), so
    # every cell, and the docs' grid, sees the same command sequence whatever the worlds tune.
    cfg = config_from_params(world_loop.controller_values(load_world("ideal"), "mpc_fixed_tm"))
    jitter = min(sim["command_jitter_s"], delay_ms * 1e-3)
    path = CommandPath(delay_ms * 1e-3, jitter, seed=sim["plant_seed"])
    if noise != "encoders":  # white noise of that std on the exact velocity, exact positions
        sim.update(encoder_resolution_rad=0.0, encoder_velocity_source="exact", noise_velocity_std=float(noise))
    samples: list = []
    track = load_base_motion(ROOT / "bags" / SEAS[sea])
    run_closed_loop(track, cfg, duration, 0.0, sim_kwargs=world_loop.plant_kwargs(sim), command_path=path,
                    encoders=encoders_from_params(sim), samples=samples)
    return samples


def replay(samples: list, params, warmup: float, inertia) -> dict:
    """Feed one cell's samples to an observer as observer_node does and score it against the true T_m."""
    from uncertainty_observer.observer import TimeConstantObserver

    obs = TimeConstantObserver(params, inertia=inertia)
    tc = params.t_c
    cmds, true, js = {}, {}, []
    for s in samples:
        if s[0] == "T":
            true[round(s[1] / tc)] = s[2]
        else:
            js.append(s)
            cmds[max(int(np.ceil(s[0] / tc - 1e-6)) - 1, 0)] = s[3]  # the command over (t_k, t_k + t_c]
    ks = sorted(cmds)
    i, est, sd = 0, [], []
    cpu = 0.0
    for t, q, v, _ in js:
        c0 = time.process_time()
        while i < len(ks) and ks[i] * tc < t - 1e-9:  # every command stamped before this joint state
            obs.command(ks[i] * tc, cmds[ks[i]])
            i += 1
        obs.update(t, v, q)
        cpu += time.process_time() - c0
        k = round(t / tc)
        if abs(t / tc - k) < 1e-6 and k * tc >= warmup and k in true:
            est.append((obs.T_m.copy(), np.asarray(true[k])))
            sd.append(obs.T_m_std / obs.T_m)
    E = np.array([e for e, _ in est])
    T = np.array([t for _, t in est])
    per_joint = np.median(np.abs(E - T) / T, axis=0) * 100
    return {"median_pct": float(np.median(per_joint)), "worst_pct": float(per_joint.max()),
            "per_joint_pct": per_joint.round(1).tolist(), "rel_std_pct": float(np.median(np.array(sd)) * 100),
            "true_T_m_median_ms": (np.median(T, axis=0) * 1e3).round(1).tolist(),
            "delay_estimate_ms": obs.command_delay * 1e3, "us_per_sample": 1e6 * cpu / max(len(js), 1)}


def cell(args) -> dict:
    sea, noise, delay_ms, duration, warmup, seed = args
    from uncertainty_observer.params import model_inertia

    samples = collect(sea, noise, delay_ms, duration, seed)
    inertia = model_inertia()
    out = {"sea": sea, "noise": noise, "delay_ms": delay_ms}
    for est in ESTIMATORS:
        out[est] = replay(samples, observer_params(estimator=est, command_delay_s=delay_ms * 1e-3), warmup, inertia)
    return out


def markdown(rows: list, a) -> str:
    lines = [f"# T_m observer over noise and command delay (realistic plant, {a.duration:g} s, scored after "
             f"{a.warmup:g} s, plant seed +{a.seed})", "",
             "Each cell: median over joints of the per-joint median |T̂ − T|/T in % / the worst joint's (the "
             "median reported std relative to T̂ in brackets).", ""]
    delays = sorted({r["delay_ms"] for r in rows})
    for est in ESTIMATORS:
        lines += [f"## estimator: {est}", "", "| sea | joint-velocity noise | "
                  + " | ".join(f"delay {d:g} ms" for d in delays) + " |", "|---|---|" + "---|" * len(delays)]
        for sea in dict.fromkeys(r["sea"] for r in rows):
            for noise in dict.fromkeys(r["noise"] for r in rows):
                cells = []
                for d in delays:
                    r = next((x for x in rows if x["sea"] == sea and x["noise"] == noise and x["delay_ms"] == d),
                             None)
                    cells.append("–" if r is None else f"{r[est]['median_pct']:.1f} / {r[est]['worst_pct']:.0f} "
                                 f"({r[est]['rel_std_pct']:.0f})")
                label = "encoders (quantised, differenced)" if noise == "encoders" else f"white {noise} rad/s"
                lines.append(f"| {sea} | {label} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def recording_main(a) -> int:
    """Score the observer on a recorded run's own joint states and commands (run_experiment.py's recording)."""
    from usv_motion_player.bag_io import BagReader
    from uncertainty_observer.params import model_inertia

    from usv_arm_common.joint_state_batch import TOPIC as BATCH_TOPIC, batch_samples

    # The 1 kHz joint states: /joint_states, or (lockstep runs) the sim's batches of them
    topics = ["/joint_states", "/arm/joint_velocity_command", "/gen3_sim/true_time_constants", BATCH_TOPIC]
    samples, cmd = [], {}
    try:
        msgs = list(BagReader(a.recording).messages(topics))
    except Exception as e:  # a missing or unreadable recording: one line
        print(f"observer_tm: cannot read recording {a.recording}: {e}", file=sys.stderr)
        return 2
    for topic, msg, _ in msgs:
        if topic == BATCH_TOPIC:
            idx = {n: i for i, n in enumerate(msg.joint_names)}
            for ns, q, v, _tau in batch_samples(msg):
                sec, nsec = divmod(ns, 1_000_000_000)  # as a JointState's stamp below, to the last bit
                samples.append((sec + nsec * 1e-9, np.array([q[idx[j]] for j in JOINTS]),
                                np.array([v[idx[j]] for j in JOINTS]), None))
            continue
        idx = {n: i for i, n in enumerate(msg.name)}
        t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        if topic == topics[1]:
            cmd[round(t / 0.01)] = np.array([msg.velocity[idx[j]] for j in JOINTS])
        elif topic == topics[2]:
            samples.append(("T", t, [msg.position[idx[j]] for j in JOINTS]))
        else:
            samples.append((t, np.array([msg.position[idx[j]] for j in JOINTS]),
                            np.array([msg.velocity[idx[j]] for j in JOINTS]), None))
    js = sorted((s for s in samples if s[0] != "T"), key=lambda s: s[0])
    if not js or not cmd or len(js) == len(samples):
        print(f"observer_tm: {a.recording} lacks joint states ({topics[0]} or {BATCH_TOPIC}), commands or "
              "/gen3_sim/true_time_constants",
              file=sys.stderr)
        return 2
    merged = [s for s in samples if s[0] == "T"]
    zero = np.zeros(7)
    for t, q, v, _ in js:
        k = max(int(np.ceil(t / 0.01 - 1e-6)) - 1, 0)
        merged.append((t, q, v, cmd.get(k, zero)))
    out = {"recording": str(a.recording)}
    for est in ESTIMATORS:
        out[est] = replay(merged, observer_params(estimator=est, command_delay_s=a.delay_ms * 1e-3), a.warmup,
                          model_inertia())
    print(json.dumps(out) if a.json else "\n".join(f"{k}: {v}" for k, v in out.items()))
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=40.0, help="simulated seconds per cell")
    ap.add_argument("--warmup", type=float, default=10.0, help="seconds not scored (the fit pools over 20 s)")
    ap.add_argument("--seed", type=int, default=0, help="added to the world's plant and noise seeds")
    ap.add_argument("--jobs", type=int, default=2, help="cells at once (processes)")
    ap.add_argument("--quick", action="store_true", help="a small grid (smoke run)")
    ap.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    ap.add_argument("--out", default=str(ROOT / "out" / "observer_tm"), help="directory for table.md, results.json")
    ap.add_argument("--recording", metavar="PATH", help="score a recorded run instead of the grid")
    ap.add_argument("--delay-ms", type=float, default=0.0, help="--recording: the command delay the observer is told")
    a = ap.parse_args(argv)
    if a.recording:
        return recording_main(a)
    if not a.duration > a.warmup >= 0:
        print("observer_tm: need --duration > --warmup >= 0", file=sys.stderr)
        return 2
    if a.jobs < 1:
        print("observer_tm: --jobs must be >= 1", file=sys.stderr)
        return 2
    if a.quick:
        grid = [("open_sea", n, d) for n in ("encoders", 0.005) for d in (0.0, 2.0)]
    else:
        grid = [(s, n, d) for s in SEAS for n in NOISES for d in DELAYS_MS]
    jobs = [(s, n, d, a.duration, a.warmup, a.seed) for s, n, d in grid]
    t0 = time.time()
    if a.jobs == 1:
        rows = [cell(j) for j in jobs]
    else:
        import multiprocessing as mp

        with mp.get_context("spawn").Pool(a.jobs) as pool:
            rows = pool.map(cell, jobs)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(rows, indent=1))
    md = markdown(rows, a)
    (out / "table.md").write_text(md)
    if a.json:
        print(json.dumps({"rows": rows, "wall_s": time.time() - t0}))
    else:
        print(md)
        print(f"({len(rows)} cells in {time.time() - t0:.0f} s; written to {out})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
