"""Tuning sweep of the MPC: Q, R, N_p, N_c, the predictor and its window, on the pure closed loop in a world.

Every point runs experiment.closed_loop.run_closed_loop (gen3_sim's ArmOnMovingBase at 1 kHz
on the bag's base motion, the Controller at 100 Hz, the observer core for 'mpc'; the nodes' lockstep timing)
in the world of --world, built by experiment.world_loop from the nodes' own tables, config/*.yaml and the world
file (realistic: the hull sensors and the estimator's output as the controller's base motion, the plant's
payload, inertia errors, friction, command delay and the encoders). Each point changes the defaults in one knob
(and a few points of the Q_pos/Q_rot plane, whose knobs trade against each other) and runs on --seeds
realisations (the bundled bag and make_bags seeds 2..N, noise and plant seeds + N, as run_experiment.py). DLS
(and its gain), the oracle and the plant without friction are references. Writes a Markdown table with each
point's score (see score(): the mean over seeds), the lowest-scoring MPC point, and a PNG of mean position /
attitude error against the MPC's CPU time per step.

Usage: .venv/bin/python bench/sweep.py [--world realistic] [--seeds 3] [--jobs 2] [--scenario open_sea]
       [--bag BAG] [--duration 40] [--warmup 10] [--out out/sweep] [--quick] [--json]
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
for pkg in ("usv_arm_common", "gen3_sim", "usv_motion_player", "arm_mpc_controller", "uncertainty_observer"):
    sys.path.insert(0, str(ROOT / "src" / pkg))

NO_FRICTION = {"friction_coulomb": [0.0] * 7, "friction_static": [0.0] * 7, "friction_viscous": [0.0] * 7}


def controller_values(kind: str, world: str = "ideal", **overrides) -> dict:
    """The controller node's parameter values in a world: its table, config/arm_mpc_controller.yaml, the world."""
    from experiment import world_loop
    from experiment.world import load_world

    return world_loop.controller_values(load_world(world), kind, **overrides)


_INPUTS: dict = {}


def inputs_for(track, bag, world: str, seed: int, duration: float, plant: dict | None = None):
    """experiment.world_loop.WorldInputs of (bag, world, seed), cached per process (the estimate is the costly
    part); ``plant``: sim_node parameters changed (a reference point's plant)."""
    from experiment import world_loop
    from experiment.world import load_world

    key = (str(bag), world, seed, duration)
    if key not in _INPUTS:
        _INPUTS[key] = world_loop.world_inputs(track, load_world(world), seed, duration + 1.0)
    inp = _INPUTS[key]
    if not plant:
        return inp
    sim = {**inp.sim, **plant}
    return world_loop.WorldInputs(inp.world, seed, sim, inp.base, world_loop.plant_kwargs(sim))


def run_point(track, bag: Path, kind: str, duration: float, warmup: float, world: str = "ideal", seed: int = 1,
              plant: dict | None = None, **overrides) -> dict:
    from experiment import world_loop

    inp = inputs_for(track, bag, world, seed, duration, plant)
    c0 = time.process_time()
    r = world_loop.run_world(track, inp, kind, duration, warmup, bag_path=bag, **overrides)
    return {"kind": kind, "overrides": overrides, "plant": plant or {}, "seed": seed, "pos_cm": r.mean_position_error_cm,
            "att_deg": r.mean_attitude_error_deg, "tilt_deg": r.mean_tilt_error_deg,
            "max_pos_cm": r.max_position_error_cm, "sensing_floor": r.sensing_floor,
            "step_ms": r.step_cpu_ms_mean, "step_ms_p99": r.step_cpu_ms_p99, "T_m_err_pct": r.time_constant_error_pct,
            "prediction_nrmse": r.prediction_nrmse, "statuses": r.statuses, "cpu_s": time.process_time() - c0}


def grid(quick: bool, world: str = "ideal") -> list[tuple[str, dict, dict]]:
    """The points (kind, controller overrides, plant overrides) around config/arm_mpc_controller.yaml's defaults
    (with the world's), whose Q_pos, Q_rot, N_c, predictor and velocity model came from this sweep."""
    pts: list[tuple[str, dict, dict]] = [("dls", {}, {}), ("oracle", {}, {}), ("mpc_fixed_tm", {}, {}),
                                         ("mpc", {}, {})]
    if quick:
        return pts + [("mpc", {"N_p": 10, "N_c": 5}, {}), ("mpc", {"ar_order": 4}, {})]
    dls_gain = float(controller_values("dls", world)["dls_gain"])
    pts += [("dls", {"dls_gain": g * dls_gain}, {}) for g in (0.5, 1.5, 2.0, 3.0, 4.0)]  # DLS tuned as well
    # Q_pos and Q_rot trade position against attitude (against the fixed R: their scale is the aggressiveness)
    for qp, qr in ((4000.0, 2000.0), (16000.0, 8000.0), (8000.0, 8000.0)):
        pts.append(("mpc", {"Q_pos": [qp] * 3, "Q_rot": [qr] * 3}, {}))
    pts.append(("mpc", {"R": [0.25] * 7}, {}))
    for n_p, n_c in ((10, 5), (30, 5)):
        pts.append(("mpc", {"N_p": n_p, "N_c": n_c}, {}))
    pts.append(("mpc", {"ar_window_s": 10.0}, {}))
    for vm in ("pose", "twist"):
        pts.append(("mpc", {"ar_velocity_model": vm}, {}))
    pts.append(("mpc", {"predictor": "cv"}, {}))
    pts.append(("mpc", {"command_delay_s": 0.0}, {}))       # delay compensation off
    pts.append(("mpc", {"joint_limit_time_s": 0.0}, {}))    # joint-limit damper off
    pts.append(("mpc", {}, NO_FRICTION))                    # what a perfect friction compensation could give
    return pts


def label(kind: str, ov: dict, plant: dict | None = None) -> str:
    if not ov and not plant:
        return f"{kind} (defaults)"
    parts = [f"{k}={v[0] if isinstance(v, list) else v}" for k, v in ov.items()]
    if plant:
        parts.append("plant without friction" if plant == NO_FRICTION else f"plant {plant}")
    return kind + " " + ", ".join(parts)


def _key(r: dict) -> str:
    return label(r["kind"], r["overrides"], r.get("plant"))


def aggregate(rows: list[dict]) -> list[dict]:
    """One row per point: the mean over seeds of each figure, and the score (each seed against its own DLS)."""
    dls = {r["seed"]: r for r in rows if r["kind"] == "dls" and not r["overrides"] and not r.get("plant")}
    out: dict[str, dict] = {}
    for r in rows:
        out.setdefault(_key(r), {"kind": r["kind"], "overrides": r["overrides"], "plant": r.get("plant") or {},
                                 "runs": []})["runs"].append(r)
    agg = []
    for key, g in out.items():
        runs = g["runs"]
        mean = lambda k: sum(x[k] for x in runs) / len(runs)  # noqa: E731
        tm = [x["T_m_err_pct"] for x in runs if x["T_m_err_pct"] is not None]
        nr = [x["prediction_nrmse"] for x in runs if x["prediction_nrmse"] is not None]
        sc = [score(x, dls[x["seed"]]) for x in runs if x["seed"] in dls]
        agg.append({**g, "label": key, "seeds": [x["seed"] for x in runs], "pos_cm": mean("pos_cm"),
                    "att_deg": mean("att_deg"), "tilt_deg": mean("tilt_deg"),
                    "max_pos_cm": max(x["max_pos_cm"] for x in runs), "step_ms": mean("step_ms"),
                    "step_ms_p99": max(x["step_ms_p99"] for x in runs),
                    "T_m_err_pct": sum(tm) / len(tm) if tm else None,
                    "prediction_nrmse": sum(nr) / len(nr) if nr else None,
                    "score": sum(sc) / len(sc) if len(sc) == len(runs) else None})
    return agg


def score(r: dict, dls: dict) -> float:
    """Position and attitude error each relative to the DLS baseline's, summed: both matter to a landing plate,
    and neither unit (cm, deg) is worth more than the other; lower is better (DLS itself scores 2)."""
    return r["pos_cm"] / dls["pos_cm"] + r["att_deg"] / dls["att_deg"]


def best_realisable(agg: list[dict]) -> dict | None:
    mpcs = [r for r in agg if r["kind"] == "mpc" and not r["plant"] and r["score"] is not None]
    return min(mpcs, key=lambda r: r["score"]) if mpcs else None


def markdown(agg: list[dict], bag: str, world: str, seeds: int, duration: float, warmup: float) -> str:
    lines = [f"# MPC tuning sweep on {bag}, world '{world}', {seeds} seed(s) ({duration:g} s, warm-up {warmup:g} s, "
             "pure closed loop; figures are means over the seeds)", "",
             "| point | mean pos (cm) | mean att (deg) | mean tilt (deg) | score (pos/DLS + att/DLS) | max pos (cm) "
             "| step CPU mean / p99 (ms) | T_m err (%) | prediction NRMSE |", "|---|---|---|---|---|---|---|---|---|"]
    for r in agg:
        tm = "–" if r["T_m_err_pct"] is None else f"{r['T_m_err_pct']:.0f}"
        nr = "–" if r["prediction_nrmse"] is None else f"{r['prediction_nrmse']:.3f}"
        sc = "–" if r["score"] is None else f"{r['score']:.2f}"
        lines.append(f"| {r['label']} | {r['pos_cm']:.3f} | {r['att_deg']:.3f} | {r['tilt_deg']:.3f} | {sc} | "
                     f"{r['max_pos_cm']:.2f} | {r['step_ms']:.2f} / {r['step_ms_p99']:.2f} | {tm} | {nr} |")
    best = best_realisable(agg)
    if best is not None:
        lines += ["", f"Lowest score of the realisable MPC points: **{best['label']}** ({best['score']:.2f})."]
    floors = [r["sensing_floor"] for g in agg for r in g["runs"] if r.get("sensing_floor")]
    if floors:
        f = {k: sum(x[k] for x in floors) / len(floors) for k in ("position_cm", "attitude_deg", "tilt_deg")}
        lines += ["", f"Sensing floor (a perfect arm on the estimated vessel pose, mean over the seeds): "
                      f"{f['position_cm']:.3f} cm, {f['attitude_deg']:.3f} deg, tilt {f['tilt_deg']:.3f} deg."]
    return "\n".join(lines) + "\n"


def plot(agg: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.8))
    for ax, key, unit in ((axes[0], "pos_cm", "mean position error [cm]"), (axes[1], "att_deg",
                                                                            "mean attitude error [deg]")):
        for r in agg:
            col = {"dls": "tab:orange", "oracle": "tab:green", "mpc_fixed_tm": "tab:purple"}.get(r["kind"], "tab:blue")
            ax.scatter(r["step_ms"], r[key], color=col, s=25)
            ax.annotate(r["label"].replace("mpc ", ""), (r["step_ms"], r[key]), fontsize=6,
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


_TRACKS: dict = {}


def track_of(bag):
    """The bag's base motion, loaded once per process."""
    from usv_motion_player.base_motion import load_base_motion

    if str(bag) not in _TRACKS:
        _TRACKS[str(bag)] = load_base_motion(bag)
    return _TRACKS[str(bag)]


def _job(args):
    bag, kind, ov, plant, duration, warmup, world, seed = args
    return run_point(track_of(bag), bag, kind, duration, warmup, world, seed, plant, **ov)


def main(argv=None) -> int:
    import run_experiment as rexp

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    src = ap.add_mutually_exclusive_group()
    src.add_argument("--scenario", choices=sorted(rexp.BAG_SCENARIO), default=None,
                     help="a bundled sea state (default open_sea); --seeds > 1 needs one")
    src.add_argument("--bag", type=Path, default=None, help="a bag of your own (one seed)")
    ap.add_argument("--world", default="ideal", help="a world of config/worlds/ or a world file (default ideal)")
    ap.add_argument("--seeds", type=int, default=1, help="the bundled bag and make_bags seeds 2..N (default 1)")
    ap.add_argument("--jobs", type=int, default=1, help="points run at once (processes; default 1)")
    ap.add_argument("--duration", type=float, default=40.0,
                    help="sim seconds per point (the AR model's 20 s window needs to fill: 15 s misled)")
    ap.add_argument("--warmup", type=float, default=10.0, help="sim seconds left out of the errors")
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "sweep")
    ap.add_argument("--quick", action="store_true", help="six points only")
    ap.add_argument("--kinds", nargs="+", default=None, metavar="LAW",
                    help="only the points of these laws (e.g. dls: tune the baseline alone)")
    a = ap.parse_args(argv)
    if not a.duration > a.warmup >= 0 or a.seeds < 1 or a.jobs < 1:
        print(f"sweep: need --duration > --warmup >= 0, --seeds >= 1 and --jobs >= 1, got {a.duration}, "
              f"{a.warmup}, {a.seeds}, {a.jobs}", file=sys.stderr)
        return 2
    if a.bag is not None and a.seeds > 1:
        print("sweep: --seeds realises a bundled sea state again; it does not apply to --bag", file=sys.stderr)
        return 2
    from experiment.world import WorldError, load_world
    from usv_motion_player.bag_io import BagError

    try:
        load_world(a.world)
        if a.bag is not None:
            bags = [(1, a.bag)]
        else:
            bags = rexp.seed_bags(a.scenario or "open_sea", a.seeds, a.duration, a.out)
        for _, bag in bags:
            track_of(bag)
    except WorldError as e:
        print(f"sweep: {e}", file=sys.stderr)
        return 2
    except BagError as e:
        print(f"sweep: {e}", file=sys.stderr)
        return 2
    except OSError as e:
        print(f"sweep: cannot write the seed bags under --out {a.out} ({e.strerror}); give a writable directory",
              file=sys.stderr)
        return 2
    points = [p for p in grid(a.quick, a.world) if a.kinds is None or p[0] in a.kinds]
    if not points:
        print(f"sweep: no point of {a.kinds} in the grid", file=sys.stderr)
        return 2
    jobs = [(bag, kind, ov, plant, a.duration, a.warmup, a.world, seed) for kind, ov, plant in points
            for seed, bag in bags]
    rows = []
    if a.jobs == 1:
        results = map(_job, jobs)
    else:
        import multiprocessing

        pool = multiprocessing.get_context("fork").Pool(a.jobs)
        results = pool.imap(_job, jobs)
    for r in results:
        rows.append(r)
        print(f"{label(r['kind'], r['overrides'], r['plant']):52s} seed {r['seed']}  pos {r['pos_cm']:.3f} cm  "
              f"att {r['att_deg']:.3f} deg  step {r['step_ms']:.2f} ms  ({r['cpu_s']:.0f} s CPU)", flush=True)
    if a.jobs > 1:
        pool.close()
        pool.join()
    agg = aggregate(rows)
    name = a.bag.name if a.bag is not None else bags[0][1].name
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "sweep.md").write_text(markdown(agg, name, a.world, len(bags), a.duration, a.warmup))
    keys = sorted({k for kind, ov, _ in points if kind == "mpc" for k in ov})
    chosen = dict(controller_values("mpc", a.world))
    best = best_realisable(agg)
    if best is not None:
        chosen.update(best["overrides"])
    (a.out / "sweep.json").write_text(json.dumps({"world": a.world, "bag": name, "seeds": len(bags),
                                                  # the MPC's values of every swept knob at the best point: what
                                                  # config/ (with the world's) should hold (test_benches checks)
                                                  "chosen": {k: chosen[k] for k in keys},
                                                  "points": [{k: v for k, v in r.items() if k != "runs"}
                                                             for r in agg], "runs": rows}, indent=1))
    plot(agg, a.out / "sweep.png")
    best = best_realisable(agg)
    if best is not None:
        print(f"lowest score of the MPC points: {best['label']}")
    print(f"outputs: {a.out}/sweep.md, sweep.json, sweep.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
