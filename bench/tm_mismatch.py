#!/usr/bin/env python3
"""What a wrong nominal T_m costs the plate, and how much of it the observer wins back.

The simulated drive is made slower or faster than the model (sim_node's ``drive_T_m_scale`` s: its servo gains set
for s x T_m, so its true T_m scales by s; the controllers' model and nominal T_m unchanged), and the MPC runs with
the nominal T_m (``mpc_fixed_tm``), with the observer's (``mpc``) and told the simulator's true T_m (``mpc_true_tm``,
not realisable), on both sea states and seeds 1..N (the bundled bag and make_bags seeds 2..N, each with its own
sensor noise and plant, as run_experiment.py), in the realistic world. Every point runs the pure closed loop
(experiment.world_loop.run_world: the node graph's lockstep number for number). No gain is chosen here: nothing is
tuned on these seeds.

Per sea state it prints, for each s, each law's mean position and tilt error over the seeds, the observer's T_m
error, and the share of the gap between mpc_fixed_tm and mpc_true_tm that the observer recovers (where that gap is
over 10 %). With --json its last line is a JSON list of rows (scale, scenario, seed, controller,
mean_position_error_cm, mean_tilt_error_deg, time_constant_error_pct); --plot writes the errors against s.

Usage: .venv/bin/python bench/tm_mismatch.py [--scales 0.5 0.75 1 1.5 2 3] [--scenarios inner_bay open_sea]
       [--seeds 3] [--duration 60] [--warmup 20] [--jobs 2] [--out out/tm_mismatch] [--plot FILE.png] [--json]
"""
from __future__ import annotations

import argparse
import json
import multiprocessing
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

import sweep  # noqa: E402  (puts the packages on sys.path)

SCALES = (0.5, 0.75, 1.0, 1.5, 2.0, 3.0)
LAWS = ("mpc_fixed_tm", "mpc", "mpc_true_tm")
GAP = 0.10  # a gap between the nominal and the true T_m under this share is "no gap": nothing to recover
_TRACKS: dict = {}


def _job(args):
    bag, scale, scenario, seed, law, duration, warmup = args
    if str(bag) not in _TRACKS:
        from usv_motion_player.base_motion import load_base_motion

        _TRACKS[str(bag)] = load_base_motion(bag)
    r = sweep.run_point(_TRACKS[str(bag)], Path(bag), law, duration, warmup, world="realistic", seed=seed,
                        plant={"drive_T_m_scale": scale})
    return {"scale": scale, "scenario": scenario, "seed": seed, "controller": law,
            "mean_position_error_cm": r["pos_cm"], "mean_tilt_error_deg": r["tilt_deg"],
            "time_constant_error_pct": r["T_m_err_pct"], "statuses": r["statuses"]}


def _mean(rows, key):
    v = [r[key] for r in rows if r[key] is not None]
    return sum(v) / len(v) if v else None


def recovered(fixed: float, obs: float, true: float) -> float | None:
    """The share of the nominal T_m's excess over the true T_m's that the observer's MPC wins back (None: no gap
    over GAP)."""
    if true <= 0 or (fixed - true) / true <= GAP:
        return None
    return (fixed - obs) / (fixed - true)


def table(rows: list[dict], scenario: str, scales) -> str:
    out = [f"### {scenario}", "",
           "| drive T_m / model | mpc_fixed_tm (cm / deg tilt) | mpc | mpc_true_tm | observer's T_m error (%) "
           "| gap recovered, position / tilt |", "|---|---|---|---|---|---|"]
    for s in scales:
        m = {law: [r for r in rows if r["scenario"] == scenario and r["scale"] == s and r["controller"] == law]
             for law in LAWS}
        pos = {law: _mean(m[law], "mean_position_error_cm") for law in LAWS}
        tilt = {law: _mean(m[law], "mean_tilt_error_deg") for law in LAWS}
        tm = _mean(m["mpc"], "time_constant_error_pct")
        rec = [recovered(d["mpc_fixed_tm"], d["mpc"], d["mpc_true_tm"]) for d in (pos, tilt)]
        rec_txt = " / ".join("–" if x is None else f"{100 * x:.0f} %" for x in rec)
        out.append(f"| {s:g} | " + " | ".join(f"{pos[law]:.3f} / {tilt[law]:.3f}" for law in LAWS)
                   + f" | {'–' if tm is None else f'{tm:.0f}'} | {rec_txt} |")
    return "\n".join(out) + "\n"


def plot(rows: list[dict], scenarios, scales, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    fig, axes = plt.subplots(2, len(scenarios), figsize=(5 * len(scenarios), 6), squeeze=False, sharex=True)
    for j, sc in enumerate(scenarios):
        for i, (key, label) in enumerate((("mean_position_error_cm", "mean position error (cm)"),
                                          ("mean_tilt_error_deg", "mean tilt error (deg)"))):
            ax = axes[i][j]
            for law in LAWS:
                ax.plot(scales, [_mean([r for r in rows if r["scenario"] == sc and r["scale"] == s
                                        and r["controller"] == law], key) for s in scales], marker="o", label=law)
            ax.set_xscale("log")
            ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())  # only the scales run are labelled
            ax.set_xticks(scales, [f"{s:g}" for s in scales])
            ax.set_ylabel(label)
            ax.grid(True, alpha=0.3)
            if i == 0:
                ax.set_title(sc)
            else:
                ax.set_xlabel("drive T_m / model T_m")
    axes[0][0].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv=None) -> int:
    import run_experiment as rexp

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scales", type=float, nargs="+", default=list(SCALES), help="drive_T_m_scale values")
    ap.add_argument("--scenarios", nargs="+", default=["inner_bay", "open_sea"], choices=sorted(rexp.BAG_SCENARIO))
    ap.add_argument("--seeds", type=int, default=3, help="seeds 1..N (default 3)")
    ap.add_argument("--duration", type=float, default=60.0, help="sim seconds per run (default 60)")
    ap.add_argument("--warmup", type=float, default=rexp.DEFAULT_WARMUP_S, help="seconds not scored (default 20)")
    ap.add_argument("--jobs", type=int, default=1, help="runs at once (processes)")
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "tm_mismatch", help="where the seed bags go")
    ap.add_argument("--plot", type=Path, default=None, help="write the errors against the scale to this PNG")
    ap.add_argument("--json", action="store_true", help="last line: the rows as a JSON list")
    a = ap.parse_args(argv)
    if not a.duration > a.warmup >= 0 or a.seeds < 1 or a.jobs < 1 or any(not 0.1 <= s <= 10 for s in a.scales):
        print("tm_mismatch: need --duration > --warmup >= 0, --seeds >= 1, --jobs >= 1 and scales in [0.1, 10]",
              file=sys.stderr)
        return 2
    rexp.use_workspace_in_this_process()
    try:
        bags = {s: dict(rexp.seed_bags(s, a.seeds, a.duration, a.out)) for s in a.scenarios}
    except OSError as e:
        print(f"tm_mismatch: cannot write the seed bags under --out {a.out} ({e.strerror})", file=sys.stderr)
        return 2
    jobs = [(bags[sc][seed], s, sc, seed, law, a.duration, a.warmup) for sc in a.scenarios
            for seed in range(1, a.seeds + 1) for s in a.scales for law in LAWS]
    t0 = time.monotonic()
    if a.jobs == 1:
        rows = list(map(_job, jobs))
    else:
        with multiprocessing.get_context("fork").Pool(a.jobs) as pool:
            rows = list(pool.imap(_job, jobs))
    print(f"tm_mismatch: {len(rows)} runs of {a.duration:g} s (realistic world, seeds 1..{a.seeds}, warm-up "
          f"{a.warmup:g} s) in {time.monotonic() - t0:.0f} s wall")
    for sc in a.scenarios:
        print()
        print(table(rows, sc, a.scales))
    if a.plot:
        plot(rows, a.scenarios, a.scales, a.plot)
        print(f"plot: {a.plot}")
    if a.json:
        print(json.dumps([{k: r[k] for k in ("scale", "scenario", "seed", "controller", "mean_position_error_cm",
                                             "mean_tilt_error_deg", "time_constant_error_pct")} for r in rows]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
