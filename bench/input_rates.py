"""Lockstep runs on vessel logs of every input type and rate: the real-time factor and the plate's error.

For each input type — PoseStamped with TwistStamped and AccelStamped ('pose'), sensor_msgs/Imu only ('imu'),
nav_msgs/Odometry ('odometry') — and rate (1, 5, 10, 20, 50, 100, 200 Hz), with and without 5 % of the samples
NaN (skipped and counted by the player), a bag of the open-sea motion (usv_motion_player's test bag builders,
the package's own writer) runs through run_experiment.py in-process (ideal world, DLS), and the table prints
the real-time factor, the plate's mean position and attitude error, and the sim's base-motion waits. Before the
player covered every tick with a bracket, a 20 Hz Odometry log ran at a real-time factor of 0.01.

Usage: .venv/bin/python bench/input_rates.py [--duration 6] [--rates 1 5 10 20 50 100 200]
       [--kinds pose imu odometry] [--controller dls] [--json]
"""
from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "src" / "usv_motion_player" / "test"))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=6.0)
    ap.add_argument("--rates", nargs="+", type=float, default=[1, 5, 10, 20, 50, 100, 200])
    ap.add_argument("--kinds", nargs="+", choices=["pose", "imu", "odometry"], default=["pose", "imu", "odometry"])
    ap.add_argument("--controller", default="dls")
    ap.add_argument("--nan-pct", nargs="+", type=int, default=[0, 5], help="shares of NaN samples to try [%%]")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    if a.duration <= 1 or any(r <= 0 for r in a.rates) or any(not 0 <= p < 100 for p in a.nan_pct):
        print("input_rates: --duration must be > 1 s, every rate > 0 and --nan-pct in [0, 100)", file=sys.stderr)
        return 2
    import numpy as np

    import run_experiment

    run_experiment.use_workspace_in_this_process()
    from helpers import truth, write_imu_bag, write_odom_bag, write_pose_bag
    from experiment.metrics import last_diag, read_recording

    writers = {"pose": write_pose_bag, "imu": write_imu_bag, "odometry": write_odom_bag}
    rows = []
    domain = int(os.environ.get("ROS_DOMAIN_ID", "0")) or 42
    with tempfile.TemporaryDirectory() as tmp:
        for kind in a.kinds:
            for rate in a.rates:
                for nan_pct in a.nan_pct:
                    m = truth(a.duration + 4.0, rate)
                    rng = np.random.default_rng(7)
                    n = m.t.size
                    nan_at = set(rng.choice(np.arange(1, n - 1), size=int(n * nan_pct / 100), replace=False).tolist()) \
                        if nan_pct and n > 4 else set()
                    bag = Path(tmp) / f"{kind}_{rate:g}_{nan_pct}"
                    writers[kind](bag, m, rate=rate, nan_at=nan_at)
                    out = Path(tmp) / f"out_{kind}_{rate:g}_{nan_pct}"
                    with contextlib.redirect_stdout(io.StringIO()):  # the runs' own progress lines
                        code = run_experiment.main(["--bag", str(bag), "--controller", a.controller, "--world", "ideal", "--duration",
                                                    str(a.duration), "--warmup", "1", "--in-process", "--quiet",
                                                    "--out", str(out), "--domain-base", str(domain)])
                    row = {"kind": kind, "rate_hz": rate, "nan_pct": nan_pct, "exit": code}
                    if code == 0:
                        (r,) = json.loads((out / "summary.json").read_text())
                        rec = read_recording(r["recording"])
                        row.update(realtime_factor=r["realtime_factor"], position_cm=r["mean_position_error_cm"],
                                   attitude_deg=r["mean_attitude_error_deg"],
                                   base_waits=last_diag(rec, "sim_node", "base_waits"),
                                   base_wait_timeouts=last_diag(rec, "sim_node", "base_wait_timeouts"),
                                   samples_skipped=last_diag(rec, "player_node", "samples_skipped"))
                    rows.append(row)
    if a.json:
        print(json.dumps(rows, indent=2))
        return 0
    print(f"{a.controller} on the open-sea motion, {a.duration:g} s lockstep in-process per run (ideal world)\n")
    print("| input | rate [Hz] | NaN samples | real-time factor | position [cm] | attitude [deg] | sim's base waits "
          "(timeouts) | samples skipped |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        if r["exit"] != 0:
            print(f"| {r['kind']} | {r['rate_hz']:g} | {r['nan_pct']} % | failed (exit {r['exit']}) | | | | |")
            continue
        print(f"| {r['kind']} | {r['rate_hz']:g} | {r['nan_pct']} % | {r['realtime_factor']:.2f} | "
              f"{r['position_cm']:.2f} | {r['attitude_deg']:.2f} | {r['base_waits']:.0f} ({r['base_wait_timeouts']:.0f}) "
              f"| {r['samples_skipped']:.0f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
