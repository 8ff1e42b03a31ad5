"""Base-motion prediction error against the horizon: the AR predictor against the naive ones, on real bag data.

For each bag (default: both bundled bags and the real NBP1406 Seapath record, imported to a temporary bag with
usv_motion_player.import_csv at 100 Hz from its 1 Hz samples) the predictors of arm_mpc_controller.predictor are
fed exactly as the controller feeds them: every base sample (pose + body twist) with stamp <= t_k, then at each
control tick t_k (t_c = 0.01 s) one prediction for t_k + h. The truth is the bag's own motion at t_k + h
(BaseMotionTrack.sample). Printed per horizon h (0.05, 0.1, 0.2, 0.5 s by default) and DoF group:

  NRMSE = sqrt(sum_d MSE_d / sum_d var_d) over the group's DoFs (position x, y, z of the usv origin in world;
  attitude: the rotation vector of R_trueᵀ·R_pred against the attitude's own spread), so a DoF that barely moves
  (surge, yaw) does not dominate; the same for the predicted velocities (world ṗ; body rates ω), which enter the
  MPC's X_d as the reference's velocity over the horizon.

With --world realistic the predictors are fed what usv_state_estimator makes of the world's hull IMU and RTK GNSS
(experiment.world_loop.estimated_base: its noise, its corrections and its stamps), and still scored against the
bag's truth: the NRMSE then includes the estimate's own error.

Usage: .venv/bin/python bench/predictor.py [--bags bags/open_sea_ss3 ...] [--no-nbp] [--duration 120]
       [--horizons 0.05 0.1 0.2 0.5] [--world realistic] [--json] [--plot out.png] [--set order=12 --set window_s=30]
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from dataclasses import fields
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
for pkg in ("usv_arm_common", "gen3_sim", "usv_motion_player", "arm_mpc_controller", "uncertainty_observer"):
    sys.path.insert(0, str(ROOT / "src" / pkg))

from arm_mpc_controller.predictor import PredictorParams, make_predictor  # noqa: E402
from usv_arm_common.rotations import matrix_to_quat, quat_conj, quat_mul, quat_to_matrix, quat_to_rotvec  # noqa: E402

NBP_CSV = ROOT.parent / "shared" / "data" / "vessel_motion" / "nbp1406_seapath" / "NBP1406_seap_attitude.csv"
NBP_ARGS = ["--time-col", "unix_time_s", "--roll-col", "roll_deg", "--pitch-col", "pitch_deg",
            "--yaw-col", "heading_deg", "--heave-col", "heave_m", "--angles", "deg", "--roll-positive", "port_up",
            "--pitch-positive", "bow_up", "--heave-positive", "down", "--heading-positive", "clockwise",
            "--rate", "100"]
KINDS = ("hold", "cv", "ca", "ar")
GROUPS = {"position": slice(0, 3), "attitude": slice(3, 6)}


def import_nbp(tmp: Path) -> Path:
    from usv_motion_player import import_csv

    out = tmp / "nbp1406"
    rc = import_csv.main([str(NBP_CSV), "--out", str(out), *NBP_ARGS])
    if rc != 0:
        raise SystemExit(f"predictor: importing {NBP_CSV} failed (exit {rc})")
    return out


def evaluate(track, params: PredictorParams, horizons, t_c: float, duration: float, warmup: float,
             stride: int = 1, fed=None) -> dict:
    """Per predictor kind: errors at each horizon, fed as the controller feeds them. Returns a nested dict.

    fed: the samples the predictors get (experiment.closed_loop.BaseFeed: an estimator's output, stamped in
    bag time); None: the bag's truth. The errors are always against the truth."""
    fed = fed if fed is not None else track
    t_end = min(track.t[-1] - max(horizons), warmup + duration)
    ticks = np.arange(0.0, t_end, t_c)
    H = np.asarray(horizons, dtype=float)
    out = {}
    for kind in KINDS:
        pr = make_predictor(PredictorParams(**{**{f.name: getattr(params, f.name) for f in fields(params)},
                                               "kind": kind}))
        i = 0
        e_pose, e_vel, act_pose, act_vel = [], [], [], []
        cpu0 = time.process_time()
        n_pred = 0
        for k, tk in enumerate(ticks):
            while i < fed.t.size and fed.t[i] <= tk + 1e-9:
                pr.add_sample(fed.t[i], fed.p[i], fed.quat[i], fed.v_body[i], fed.w_body[i], fed.a_body[i])
                i += 1
            if tk < warmup or k % stride:
                continue
            pred = pr.predict(tk, tk + H)
            n_pred += 1
            tr = track.sample(tk + H)
            R_true = quat_to_matrix(tr["quat"])
            qp = np.array([matrix_to_quat(R) for R in pred.R])
            rot_err = quat_to_rotvec(quat_mul(quat_conj(tr["quat"]), qp))
            e_pose.append(np.hstack([pred.p - tr["p"], rot_err]))
            v_true = np.einsum("nij,nj->ni", R_true, tr["v_body"])
            e_vel.append(np.hstack([pred.v_world - v_true, pred.w_body - tr["w_body"]]))
            act_pose.append(np.hstack([tr["p"], quat_to_rotvec(tr["quat"])]))
            act_vel.append(np.hstack([v_true, tr["w_body"]]))
        cpu = time.process_time() - cpu0
        e_pose, e_vel = np.array(e_pose), np.array(e_vel)      # (ticks, horizons, 6)
        act_pose, act_vel = np.array(act_pose), np.array(act_vel)
        res = {"cpu_us_per_tick": 1e6 * cpu / max(len(ticks), 1), "predictions": n_pred,
               "fallbacks": int(getattr(pr, "fallbacks", 0))}
        for what, e, a in (("pose", e_pose, act_pose), ("velocity", e_vel, act_vel)):
            mse = np.mean(e**2, axis=0)                            # (horizons, 6)
            var = np.var(a.reshape(-1, 6), axis=0)                 # spread of the motion itself
            res[what] = {
                g: [float(np.sqrt(mse[j, s].sum() / max(var[s].sum(), 1e-18))) for j in range(H.size)]
                for g, s in GROUPS.items()}
            res[what]["rmse_" + "_".join(("position" if what == "pose" else "linear", "m" if what == "pose"
                                          else "mps"))] = [float(np.sqrt(mse[j, :3].sum())) for j in range(H.size)]
        out[kind] = res
    return out


def table(results: dict, horizons) -> str:
    hs = " | ".join(f"{h:g} s" for h in horizons)
    lines = [f"| bag | quantity | group | predictor | {hs} |", "|---|---|---|---|" + "---|" * len(horizons)]
    for bag, r in results.items():
        for what in ("pose", "velocity"):
            for g in GROUPS:
                for kind in KINDS:
                    vals = " | ".join(f"{v:.3f}" for v in r[kind][what][g])
                    lines.append(f"| {bag} | {what} | {g} | {kind} | {vals} |")
    return "\n".join(lines)


def plot(results: dict, horizons, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    bags = list(results)
    fig, axes = plt.subplots(2, len(bags), figsize=(4.2 * len(bags), 6.5), squeeze=False, sharex=True)
    style = {"hold": ("hold last pose", "tab:gray", "s"), "cv": ("constant velocity", "tab:orange", "^"),
             "ca": ("constant acceleration", "tab:green", "v"),
             "ar": ("AR", "tab:blue", "o")}
    for c, bag in enumerate(bags):
        for r, g in enumerate(GROUPS):
            ax = axes[r][c]
            for kind in KINDS:
                lab, col, mk = style[kind]
                ax.plot(horizons, results[bag][kind]["pose"][g], marker=mk, color=col, label=lab)
                ax.plot(horizons, results[bag][kind]["velocity"][g], marker=mk, color=col, ls="--", alpha=0.6,
                        label=f"{lab} (velocity)")
            ax.set_yscale("log")
            ax.grid(True, which="both", alpha=0.3)
            ax.set_title(f"{bag}: {g}")
            if c == 0:
                ax.set_ylabel("NRMSE (RMSE / std of the motion)")
            if r == 1:
                ax.set_xlabel("prediction horizon [s]")
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def parse_set(items) -> PredictorParams:
    known = {f.name: f.type for f in fields(PredictorParams)}
    kw = {}
    for it in items:
        key, _, val = it.partition("=")
        if key not in known or key == "kind" or not val:
            raise ValueError(f"--set {it!r}: expected KEY=VALUE with KEY one of "
                             f"{', '.join(k for k in known if k != 'kind')}")
        default = getattr(PredictorParams(), key)
        if isinstance(default, bool):
            kw[key] = val.lower() in ("1", "true", "yes")
        elif isinstance(default, (int, float)):
            kw[key] = type(default)(float(val)) if isinstance(default, float) else int(val)
        else:
            kw[key] = val
    return PredictorParams(**kw)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bags", nargs="*", type=Path,
                    default=[ROOT / "bags" / "inner_bay_ss1", ROOT / "bags" / "open_sea_ss3"])
    ap.add_argument("--no-nbp", action="store_true", help="leave out the real NBP1406 record")
    ap.add_argument("--horizons", nargs="+", type=float, default=[0.05, 0.1, 0.2, 0.5])
    ap.add_argument("--duration", type=float, default=120.0, help="scored seconds per bag after the warm-up")
    ap.add_argument("--warmup", type=float, default=25.0, help="seconds fed before scoring (fills the AR window)")
    ap.add_argument("--t-c", type=float, default=0.01, help="control period: one prediction per tick [s]")
    ap.add_argument("--stride", type=int, default=1, help="score every N-th tick (the predictor sees every tick)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="PredictorParams override")
    ap.add_argument("--world", default="ideal",
                    help="ideal: the predictors see the bag's truth; a world with the estimator (realistic): they "
                         "see its output on the world's hull sensors (errors against the truth either way)")
    ap.add_argument("--json", action="store_true", help="print JSON instead of the table")
    ap.add_argument("--plot", type=Path, help="write a PNG of NRMSE against the horizon here")
    a = ap.parse_args(argv)
    try:
        params = parse_set(a.set)
    except (ValueError, TypeError) as e:
        print(f"predictor: {e}", file=sys.stderr)
        return 2
    if a.duration <= 0 or a.warmup < 0 or a.t_c <= 0 or a.stride < 1 or min(a.horizons) <= 0:
        print("predictor: need --duration > 0, --warmup >= 0, --t-c > 0, --stride >= 1, horizons > 0", file=sys.stderr)
        return 2
    from experiment.world import WorldError, load_world
    from usv_motion_player.bag_io import BagError
    from usv_motion_player.base_motion import load_base_motion

    try:
        world = load_world(a.world)
    except WorldError as e:
        print(f"predictor: {e}", file=sys.stderr)
        return 2
    results = {}
    with tempfile.TemporaryDirectory(prefix="bench_predictor_") as tmp:
        bags = list(a.bags)
        if not a.no_nbp:
            if not NBP_CSV.is_file():
                print(f"predictor: {NBP_CSV} not found (use --no-nbp)", file=sys.stderr)
                return 2
            bags.append(import_nbp(Path(tmp)))
        for bag in bags:
            try:
                track = load_base_motion(bag)
            except BagError as e:
                print(f"predictor: {e}", file=sys.stderr)
                return 2
            if track.duration < a.warmup + 2 * max(a.horizons):
                print(f"predictor: {bag} is {track.duration:.1f} s long; need more than the warm-up "
                      f"({a.warmup} s) plus the horizon", file=sys.stderr)
                return 2
            fed = None
            if world.estimator:
                from experiment.world_loop import estimated_base

                fed, _ = estimated_base(track, world, 1, min(track.duration - 0.5, a.warmup + a.duration + 1.0))
            results[Path(bag).name] = evaluate(track, params, a.horizons, a.t_c, a.duration, a.warmup, a.stride,
                                               fed)
    if a.plot:
        plot(results, a.horizons, a.plot)
    if a.json:
        print(json.dumps({"horizons_s": a.horizons, "params": {f.name: getattr(params, f.name)
                                                               for f in fields(params)}, "results": results}, indent=1))
    else:
        print(f"world: {world.name} ({'the estimator on the hull sensors' if world.estimator else 'the truth'}); "
              f"AR parameters: {params}")
        print(table(results, a.horizons))
        for bag, r in results.items():
            print(f"{bag}: CPU per tick (feed + predict) " + ", ".join(
                f"{k} {r[k]['cpu_us_per_tick']:.0f} µs" for k in KINDS) + f"; AR fallbacks {r['ar']['fallbacks']}")
        if a.plot:
            print(f"plot: {a.plot}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
