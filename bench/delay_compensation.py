"""What delay compensation is worth: each law with and without it, over the command path's latency.

Every point runs the pure closed loop of experiment.world_loop (gen3_sim's arm at 1 kHz on a bundled bag, the
controller at 100 Hz, the nodes' lockstep timing) in a world (default ideal: the truth relayed and the arm equal to
the model, so the command delay is the only imperfection) with sim_node's command_delay_s set to each --delays
value (its jitter: the world's, at most the delay), and the controller either told that delay
(command_delay_s = the delay: it plans for the instant its command acts) or not (0). Prints mean position /
attitude error per law, delay and setting, and the change compensation brings.

Usage: .venv/bin/python bench/delay_compensation.py [--world ideal] [--bag bags/open_sea_ss3]
       [--delays 0.002 0.01 0.025] [--laws mpc_fixed_tm dls] [--duration 30] [--warmup 5] [--jobs 2] [--json]
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))
for pkg in ("usv_arm_common", "gen3_sim", "usv_motion_player", "arm_mpc_controller", "uncertainty_observer"):
    sys.path.insert(0, str(ROOT / "src" / pkg))


def point(args) -> dict:
    bag, world_name, law, delay, told, duration, warmup = args
    import sweep  # the sweep's point: world inputs cached per process, sim_node's parameters changed
    from experiment.world_loop import sim_values
    from experiment.world import load_world

    jitter = min(sim_values(load_world(world_name))["command_jitter_s"], delay)
    r = sweep.run_point(sweep.track_of(bag), bag, law, duration, warmup, world_name, 1,
                        {"command_delay_s": delay, "command_jitter_s": jitter}, command_delay_s=told)
    return {"law": law, "delay_s": delay, "compensated": told > 0, "pos_cm": r["pos_cm"], "att_deg": r["att_deg"],
            "max_pos_cm": r["max_pos_cm"]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--world", default="ideal")
    ap.add_argument("--bag", type=Path, default=ROOT / "bags" / "open_sea_ss3")
    ap.add_argument("--delays", nargs="+", type=float, default=[0.002, 0.01, 0.025])
    ap.add_argument("--laws", nargs="+", default=["mpc_fixed_tm", "dls"])
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--warmup", type=float, default=5.0)
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    from arm_mpc_controller.controllers import KINDS
    from experiment.world import WorldError, load_world

    bad = [x for x in a.laws if x not in KINDS]
    if bad or min(a.delays) <= 0 or not a.duration > a.warmup >= 0 or a.jobs < 1:
        print(f"delay_compensation: need laws of {', '.join(KINDS)}, delays > 0, --duration > --warmup >= 0 and "
              f"--jobs >= 1 (got laws {bad or a.laws}, delays {a.delays})", file=sys.stderr)
        return 2
    try:
        load_world(a.world)
    except WorldError as e:
        print(f"delay_compensation: {e}", file=sys.stderr)
        return 2
    if not a.bag.exists():
        print(f"delay_compensation: no bag at {a.bag}", file=sys.stderr)
        return 2
    jobs = [(a.bag, a.world, law, d, told, a.duration, a.warmup)
            for law in a.laws for d in a.delays for told in (0.0, d)]
    if a.jobs > 1:
        import multiprocessing

        with multiprocessing.get_context("fork").Pool(a.jobs) as pool:
            rows = pool.map(point, jobs)
    else:
        rows = [point(j) for j in jobs]
    if a.json:
        print(json.dumps(rows, indent=1))
        return 0
    print(f"world '{a.world}', {a.bag.name}, {a.duration:g} s (warm-up {a.warmup:g} s); mean position / attitude "
          "error with the controller not told the delay, and told it\n")
    print("| law | command delay (ms) | not told: pos (cm) / att (deg) | told: pos (cm) / att (deg) | change |")
    print("|---|---|---|---|---|")
    for law in a.laws:
        for d in a.delays:
            off = next(r for r in rows if r["law"] == law and r["delay_s"] == d and not r["compensated"])
            on = next(r for r in rows if r["law"] == law and r["delay_s"] == d and r["compensated"])
            ch = f"{100 * (on['pos_cm'] / off['pos_cm'] - 1):+.0f} % / {100 * (on['att_deg'] / off['att_deg'] - 1):+.0f} %"
            print(f"| {law} | {1e3 * d:g} | {off['pos_cm']:.3f} / {off['att_deg']:.3f} | "
                  f"{on['pos_cm']:.3f} / {on['att_deg']:.3f} | {ch} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
