"""A joint's response to its command in each world's plant: the delay, the friction dead band, the fitted T_m.

For each world (config/worlds/*.yaml, sim_node's plant keys) and joint, on a still, upright base at the home
pose, after the integrators have taken up the arm's weight:
  * delay: the first physics step at which the joint moves after a step command (through the command path);
  * T_m fit: the first-order lag 1 − e^{−t/T} fitted in least squares to the step response after the delay
    (usv_arm_common.lag.lag_fit, 0.25 s; the response of the same arm without the command subtracted, so gravity
    sag cancels) against the simulator's published true T_m (gen3_sim.dynamics.ArmOnMovingBase.true_time_constants,
    the same fit of the linearised loop's response) at that pose;
  * dead band: the smallest constant command (of a geometric ladder) the joint follows to half within 0.1 s.

Usage: .venv/bin/python bench/servo_response.py [--worlds ideal realistic] [--joints 1 2 4 6] [--plot out.png]
       [--json]
"""
from __future__ import annotations

import argparse
import copy
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
for pkg in ("usv_arm_common", "gen3_sim", "usv_motion_player", "arm_mpc_controller", "uncertainty_observer"):
    sys.path.insert(0, str(ROOT / "src" / pkg))

from experiment.world import WorldError, load_world  # noqa: E402
from gen3_sim.command_path import CommandPath  # noqa: E402
from gen3_sim.dynamics import ArmOnMovingBase, command_step_response as respond, plant_errors_from_params  # noqa: E402,E501
from gen3_sim.params import PARAMS as SIM  # noqa: E402
from usv_arm_common.lag import LAG_FIT_GRID, NOMINAL_T_M, lag_fit  # noqa: E402


def plant_of(world):
    p = {**{k: v.default for k, v in SIM.items()}, **world.params("sim_node")}
    plant = plant_errors_from_params(p)
    path = lambda: CommandPath(p["command_delay_s"], p["command_jitter_s"], p["command_hold_period_s"],  # noqa: E731
                               p["command_hold_phase_s"], seed=p["plant_seed"])
    return ArmOnMovingBase(plant=plant, T_m=p["T_m"], T_i=p["servo_T_i"], armature=p["armature"]), path, p


def measure(world, joints):
    arm0, path, p = plant_of(world)
    for _ in range(2000):
        arm0.step(np.zeros(7))
    true = arm0.true_time_constants()
    rows, curves = [], {}
    for j in joints:
        y = respond(copy.deepcopy(arm0), path(), j, 0.1, LAG_FIT_GRID.size)  # 1 ms physics steps: the fit's grid
        moved = np.flatnonzero(np.abs(y) > 1e-6)
        delay_ms = float(moved[0]) if moved.size else float("nan")  # steps of 1 ms before the first motion
        k0 = int(delay_ms) if moved.size else 0
        yy = np.concatenate([y[k0:], np.full(k0, y[-1])])  # the lag after the delay
        fit = float(lag_fit(yy[:, None])[0])
        dead = None
        for amp in 0.002 * 1.5 ** np.arange(16):
            r = respond(copy.deepcopy(arm0), path(), j, amp, 100)
            if r[-1] >= 0.5:
                dead = float(amp)
                break
        rows.append({"world": world.name, "joint": j + 1, "delay_ms": delay_ms, "T_m_fit_ms": 1e3 * fit,
                     "T_m_true_ms": 1e3 * float(true[j]), "fit_vs_true_pct": 100.0 * (fit / true[j] - 1.0),
                     "dead_band_rad_s": dead})
        curves[j] = y
    return rows, curves


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--worlds", nargs="+", default=["ideal", "realistic"])
    ap.add_argument("--joints", nargs="+", type=int, default=[1, 2, 4, 6])
    ap.add_argument("--plot", type=Path)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    if any(not 1 <= j <= 7 for j in a.joints):
        print("servo_response: --joints are 1..7", file=sys.stderr)
        return 2
    try:
        worlds = [load_world(w) for w in a.worlds]
    except WorldError as e:
        print(f"servo_response: {e}", file=sys.stderr)
        return 2
    rows, curves = [], {}
    for w in worlds:
        r, c = measure(w, [j - 1 for j in a.joints])
        rows += r
        curves[w.name] = c
    if a.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(1, len(a.joints), figsize=(3.2 * len(a.joints), 3), sharey=True)
        t = LAG_FIT_GRID * 1e3
        for ax, j in zip(np.atleast_1d(axes), a.joints):
            for w in worlds:
                ax.plot(t, curves[w.name][j - 1], label=w.name)
            ax.plot(t, 1 - np.exp(-LAG_FIT_GRID / NOMINAL_T_M), "k:",
                    label=f"nominal lag ({1e3 * NOMINAL_T_M:.0f} ms)")
            ax.set_title(f"joint {j}")
            ax.set_xlabel("ms after the step")
        np.atleast_1d(axes)[0].set_ylabel("velocity / command")
        np.atleast_1d(axes)[0].legend(fontsize=7)
        fig.tight_layout()
        a.plot.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(a.plot, dpi=110)
    if a.json:
        print(json.dumps(rows, indent=2))
        return 0
    print("Step response of a joint at the home pose, still upright base (0.1 rad/s step)\n")
    print("| world | joint | delay [ms] | T_m fitted [ms] | T_m published (true) [ms] | fit vs true | dead band [rad/s] |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        db = "–" if r["dead_band_rad_s"] is None else f"{r['dead_band_rad_s']:.4f}"
        print(f"| {r['world']} | {r['joint']} | {r['delay_ms']:.0f} | {r['T_m_fit_ms']:.1f} | {r['T_m_true_ms']:.1f} | "
              f"{r['fit_vs_true_pct']:+.1f} % | {db} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
