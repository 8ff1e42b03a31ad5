#!/usr/bin/env python3
"""The fault suite's figures: runs the scenarios of test/fault_tools.py (the same ones test/test_faults.py checks)
and prints ONE JSON object (--json) or a table.

  faults_injected / faults_survived   scenarios whose fault was injected / after which the graph stayed safe and
                                      told the truth (the scenario's own checks, from the recording)
  bad_inputs_tried / _rejected_cleanly bad parameter files; refused with exit 2 and one line naming file and key
  commands_out_of_bounds              recorded commands beyond the joint velocity limits, all scenarios (must be 0)
  nan_published                       recorded messages holding NaN/inf, all scenarios (must be 0)
  controller_loss_to_rest_s           sim seconds from the controller's last command to the arm at rest (every
                                      joint below 0.06 rad/s, and below 0.1 from then on: fault_tools.py)

Usage: .venv/bin/python bench/fault_suite.py --json [--domain-base 61] [--out /tmp/fault_suite]
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "test"))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--domain-base", type=int, default=61, help="first ROS domain id (one per scenario, +0..7)")
    ap.add_argument("--out", type=Path, default=None, help="where the runs go (default: a temporary directory)")
    ap.add_argument("--details", action="store_true", help="include every scenario's result in the JSON")
    args = ap.parse_args(argv)
    if not 0 <= args.domain_base <= 224:
        ap.error(f"--domain-base must be in 0..224, got {args.domain_base}")
    import fault_tools as ft

    out = args.out or Path(tempfile.mkdtemp(prefix="fault_suite_"))
    d = args.domain_base
    t0 = time.monotonic()
    runs = [
        lambda: ft.scenario_controller_killed(out / "controller_killed", d, kill_at_sim_s=1.0, duration_s=10.0),
        lambda: ft.scenario_observer_restarted(out / "observer_restarted", d + 1),
        lambda: ft.scenario_player_stopped(out / "player_stopped", d + 2),
        lambda: ft.scenario_lossy_joint_states(out / "lossy_joint_states", d + 3),
        lambda: ft.scenario_faulty_looping_bag(out / "faulty_looping_bag", d + 4),
        lambda: ft.scenario_clock_backwards(d + 5),
        lambda: ft.scenario_rough_sea(out / "rough_sea", d + 7, duration_s=5.0),
    ]
    results = []
    for run in runs:
        try:
            results.append(run())
        except Exception as e:  # a scenario that cannot even run is a fault not survived, reported as such
            results.append({"scenario": getattr(run, "__name__", "?"), "fault_injected": True, "survived": False,
                            "error": f"{type(e).__name__}: {e}"})
    bad = ft.scenario_bad_parameters(out / "bad_parameters", d + 6)
    killed = next((r for r in results if r.get("scenario") == "controller_killed"), {})
    figures = {
        "faults_injected": sum(bool(r.get("fault_injected")) for r in results),
        "faults_survived": sum(bool(r.get("survived")) for r in results),
        "bad_inputs_tried": bad["bad_inputs_tried"],
        "bad_inputs_rejected_cleanly": bad["bad_inputs_rejected_cleanly"],
        "commands_out_of_bounds": sum(int(r.get("commands_out_of_bounds") or 0) for r in results),
        "nan_published": sum(int(r.get("nan_published") or 0) for r in results),
        "controller_loss_to_rest_s": killed.get("controller_loss_to_rest_s"),
        "not_survived": [r.get("scenario") for r in results if not r.get("survived")],
        "wall_s": round(time.monotonic() - t0, 1),
        "out": str(out),
    }
    if args.details:
        figures["scenarios"] = results + [bad]
    if args.json:
        print(json.dumps(figures, default=str))
    else:
        for k, v in figures.items():
            print(f"{k:30s} {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
