"""Tuning sweep of the MPC: Q (position / rotation weights), R, N_p, N_c and the AR order, on the pure closed loop.

Every point runs arm_mpc_controller.evaluation.closed_loop.run_closed_loop (gen3_sim's ArmOnMovingBase at 1 kHz
on the bag's base motion, the Controller at 100 Hz, the observer core for 'mpc'; the nodes' lockstep timing)
with the parameters of config/*.yaml and changes from its defaults (one knob at a time, and a few points of the
Q_pos/Q_rot plane, whose knobs trade against each other), plus DLS and the oracle as references. Writes a Markdown
table with each point's score (see score()), the lowest-scoring MPC point, and a PNG of mean position / attitude
error against the MPC's CPU time per step.

Usage: .venv/bin/python bench/sweep.py [--bag bags/open_sea_ss3] [--duration 40] [--warmup 10]
       [--out out/sweep] [--quick]   (--quick: fewer points, for a smoke run)
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parent.parent
for pkg in ("gen3_sim", "usv_motion_player", "arm_mpc_controller", "uncertainty_observer"):
    sys.path.insert(0, str(ROOT / "src" / pkg))

SIM_KEYS = {"initial_joint_positions": "q0", "physics_dt": "dt", "T_m": "T_m", "servo_T_i": "T_i",
            "armature": "armature", "soft_limit_time": "soft_limit_time",
            "gravity_compensation": "gravity_compensation", "base_offset_xyz": "base_offset_xyz",
            "base_offset_rpy": "base_offset_rpy"}


def _yaml(name: str, node: str) -> dict:
    return yaml.safe_load((ROOT / "config" / name).read_text())[node]["ros__parameters"]


def controller_values(kind: str, **overrides) -> dict:
    """The controller node's parameter values: its table's defaults, config/arm_mpc_controller.yaml, overrides."""
    from arm_mpc_controller.controller_node import spec_for

    v = {k: (list(p.default) if isinstance(p.default, tuple) else p.default) for k, p in spec_for("mpc_node").items()}
    v.update(_yaml("arm_mpc_controller.yaml", "mpc_node"))
    v.update(controller=kind, **overrides)
    return v


def sim_kwargs() -> dict:
    y = _yaml("gen3_sim.yaml", "sim_node")
    return {dst: (tuple(y[src]) if isinstance(y[src], list) else y[src]) for src, dst in SIM_KEYS.items()}


def observer_params():
    from uncertainty_observer.observer import ObserverParams

    from dataclasses import fields

    # The node maps its parameters one to one onto ObserverParams: take every YAML key that is a field.
    y = _yaml("uncertainty_observer.yaml", "observer_node")
    kw = {f.name: (tuple(y[f.name]) if isinstance(y[f.name], list) else y[f.name])
          for f in fields(ObserverParams) if f.name in y}
    return ObserverParams(**kw)


def run_point(track, bag: Path, kind: str, duration: float, warmup: float, **overrides) -> dict:
    from arm_mpc_controller.controller_node import config_from_params
    from arm_mpc_controller.evaluation.closed_loop import run_closed_loop

    extra = {"oracle_bag_path": str(bag)} if kind == "oracle" else {}  # checked by the node's config; the loop
    cfg = config_from_params(controller_values(kind, **overrides, **extra))  # gives the oracle this same track
    c0 = time.process_time()
    r = run_closed_loop(track, cfg, duration, warmup, sim_kwargs=sim_kwargs(), observer_params=observer_params())
    return {"kind": kind, "overrides": overrides, "pos_cm": r.mean_position_error_cm,
            "att_deg": r.mean_attitude_error_deg, "max_pos_cm": r.max_position_error_cm,
            "step_ms": r.step_cpu_ms_mean, "step_ms_p99": r.step_cpu_ms_p99, "T_m_err_pct": r.time_constant_error_pct,
            "prediction_nrmse": r.prediction_nrmse, "statuses": r.statuses, "cpu_s": time.process_time() - c0}


def grid(quick: bool) -> list[tuple[str, dict]]:
    """The points, as overrides of config/arm_mpc_controller.yaml (whose Q_pos, Q_rot, N_c came from this sweep)."""
    pts: list[tuple[str, dict]] = [("dls", {}), ("oracle", {}), ("mpc_fixed_tm", {}), ("mpc", {})]
    if quick:
        return pts + [("mpc", {"N_p": 10, "N_c": 5}), ("mpc", {"ar_order": 4})]
    # the first tuning on the lag plant, the defaults until this sweep chose the present ones
    pts.append(("mpc", {"Q_pos": [2000.0] * 3, "Q_rot": [500.0] * 3, "N_c": 10}))
    # Q_pos and Q_rot trade position against attitude (against the fixed R: their scale is the aggressiveness)
    for qp, qr in ((2000.0, 1000.0), (4000.0, 2000.0), (4000.0, 4000.0), (8000.0, 2000.0), (8000.0, 8000.0),
                   (16000.0, 4000.0), (16000.0, 8000.0)):
        pts.append(("mpc", {"Q_pos": [qp] * 3, "Q_rot": [qr] * 3}))
    for r in (0.01, 0.25):
        pts.append(("mpc", {"R": [r] * 7}))
    for n_p, n_c in ((10, 5), (30, 5), (20, 3), (20, 10)):
        pts.append(("mpc", {"N_p": n_p, "N_c": n_c}))
    for order in (4, 12):
        pts.append(("mpc", {"ar_order": order}))
    pts.append(("mpc", {"predictor": "cv"}))
    pts.append(("mpc", {"predictor": "ca"}))
    pts.append(("mpc", {"ar_velocity_model": "twist"}))
    return pts


def label(kind: str, ov: dict) -> str:
    if not ov:
        return f"{kind} (defaults)"
    return kind + " " + ", ".join(f"{k}={v[0] if isinstance(v, list) else v}" for k, v in ov.items())


def score(r: dict, dls: dict) -> float:
    """Position and attitude error each relative to the DLS baseline's, summed: both matter to a landing plate,
    and neither unit (cm, deg) is worth more than the other; lower is better (DLS itself scores 2)."""
    return r["pos_cm"] / dls["pos_cm"] + r["att_deg"] / dls["att_deg"]


def best_realisable(rows: list[dict]) -> dict | None:
    dls = next((r for r in rows if r["kind"] == "dls"), None)
    mpcs = [r for r in rows if r["kind"] == "mpc"]
    return min(mpcs, key=lambda r: score(r, dls)) if dls and mpcs else None


def markdown(rows: list[dict], bag: str, duration: float, warmup: float) -> str:
    dls = next((r for r in rows if r["kind"] == "dls"), None)
    lines = [f"# MPC tuning sweep on {bag} ({duration:g} s, warm-up {warmup:g} s, pure closed loop)", "",
             "| point | mean pos (cm) | mean att (deg) | score (pos/DLS + att/DLS) | max pos (cm) "
             "| step CPU mean / p99 (ms) | T_m err (%) | prediction NRMSE |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        tm = "–" if r["T_m_err_pct"] is None else f"{r['T_m_err_pct']:.0f}"
        nr = "–" if r["prediction_nrmse"] is None else f"{r['prediction_nrmse']:.3f}"
        sc = f"{score(r, dls):.2f}" if dls else "–"
        lines.append(f"| {label(r['kind'], r['overrides'])} | {r['pos_cm']:.3f} | {r['att_deg']:.3f} | {sc} | "
                     f"{r['max_pos_cm']:.2f} | {r['step_ms']:.2f} / {r['step_ms_p99']:.2f} | {tm} | {nr} |")
    best = best_realisable(rows)
    if best is not None:
        lines += ["", f"Lowest score of the realisable MPC points: **{label(best['kind'], best['overrides'])}** "
                      f"({score(best, dls):.2f})."]
    return "\n".join(lines) + "\n"


def plot(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.8))
    for ax, key, unit in ((axes[0], "pos_cm", "mean position error [cm]"), (axes[1], "att_deg",
                                                                            "mean attitude error [deg]")):
        for r in rows:
            col = {"dls": "tab:orange", "oracle": "tab:green", "mpc_fixed_tm": "tab:purple"}.get(r["kind"], "tab:blue")
            ax.scatter(r["step_ms"], r[key], color=col, s=25)
            ax.annotate(label(r["kind"], r["overrides"]).replace("mpc ", ""), (r["step_ms"], r[key]), fontsize=6,
                        xytext=(3, 2), textcoords="offset points")
        ax.set_xlabel("controller CPU time per step [ms]")
        ax.set_ylabel(unit)
        ax.set_yscale("log")
        ax.grid(True, which="both", alpha=0.3)
    fig.suptitle("MPC sweep around the defaults; orange DLS, green oracle, purple fixed T_m")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bag", type=Path, default=ROOT / "bags" / "open_sea_ss3")
    ap.add_argument("--duration", type=float, default=40.0,
                    help="sim seconds per point (the AR model's 20 s window needs to fill: 15 s misled)")
    ap.add_argument("--warmup", type=float, default=10.0, help="sim seconds left out of the errors")
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "sweep")
    ap.add_argument("--quick", action="store_true", help="six points only")
    a = ap.parse_args(argv)
    if not a.duration > a.warmup >= 0:
        print(f"sweep: need --duration > --warmup >= 0, got {a.duration}, {a.warmup}", file=sys.stderr)
        return 2
    from usv_motion_player.bag_io import BagError
    from usv_motion_player.base_motion import load_base_motion

    try:
        track = load_base_motion(a.bag)
    except BagError as e:
        print(f"sweep: {e}", file=sys.stderr)
        return 2
    rows = []
    for kind, ov in grid(a.quick):
        r = run_point(track, a.bag, kind, a.duration, a.warmup, **ov)
        rows.append(r)
        print(f"{label(kind, ov):40s} pos {r['pos_cm']:.3f} cm  att {r['att_deg']:.3f} deg  "
              f"step {r['step_ms']:.2f} ms  ({r['cpu_s']:.0f} s CPU)", flush=True)
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "sweep.md").write_text(markdown(rows, a.bag.name, a.duration, a.warmup))
    (a.out / "sweep.json").write_text(json.dumps(rows, indent=1))
    plot(rows, a.out / "sweep.png")
    best = best_realisable(rows)
    if best is not None:
        print(f"lowest score of the MPC points: {label(best['kind'], best['overrides'])}")
    print(f"outputs: {a.out}/sweep.md, sweep.json, sweep.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
