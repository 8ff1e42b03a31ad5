"""The baselines' gains from a two-sided search: a grid up and down from the configured gains, both sea states, several
seeds, in each world, with the stability edge.

For --law ik (the paper's Jacobian-transpose IK: saturated at the velocity limits, no Δu limit) the grid is
K_pos × K_rot (--pos-scales × --rot-scales times the configured gains); --rate-limited gives it the MPC's Δu
bound as well (parameter ik_rate_limited), to show what that bound does to it. For --law dls the grid is --scales
times dls_gain (DLS keeps its rate limit: MoveIt Servo limits accelerations too). Every point runs the pure closed
loop (experiment.world_loop.run_world: the nodes' lockstep timing and parameters, config/*.yaml and the world) on
the bundled bag and make_bags seeds 2..N of each sea state, with that seed's sensor noise and plant.

Per world it prints a table: each gain point's mean position / attitude error over the seeds of each sea state,
the worst seed's largest position error, and the score (the mean over sea states of the point's mean position and
attitude errors, each divided by the lowest over the grid: 1.0 is best on both everywhere). It names the point with
the lowest score and the stability edge: the gains above it (on either axis) at which the score has grown by half
or more (the loop rings, or the joints saturate back and forth). With --json one object with every point.

Usage: .venv/bin/python bench/ik_gain.py [--law ik|dls] [--worlds ideal,realistic]
       [--scenarios inner_bay,open_sea] [--seeds 3] [--pos-scales 0.5,1,2,4] [--rot-scales 0.5,1,2,4,8]
       [--scales 0.5,1,2,3] [--pos-gains 25,50 --rot-gains 7.5,15 | --gains 5,15] [--rate-limited] [--duration 20] [--warmup 5] [--jobs 2] [--out out/ik_gain] [--json]
"""
from __future__ import annotations

import argparse
import itertools
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

import sweep  # noqa: E402  (puts the packages on sys.path; its helpers read config/*.yaml)

EDGE_FACTOR = 1.5  # a point whose score is this much above the best one's is past the edge


def _numbers(flag: str):
    def parse(text: str) -> list[float]:
        try:
            vals = [float(x) for x in text.split(",") if x.strip()]
        except ValueError:
            raise argparse.ArgumentTypeError(f"{flag}: expected numbers separated by commas, got '{text}'") from None
        if not vals or any(v <= 0 for v in vals):
            raise argparse.ArgumentTypeError(f"{flag}: expected positive numbers, got '{text}'")
        return vals
    return parse


def _names(flag: str, allowed):
    def parse(text: str) -> list[str]:
        vals = [x.strip() for x in text.split(",") if x.strip()]
        bad = [v for v in vals if allowed is not None and v not in allowed]
        if not vals or bad:
            raise argparse.ArgumentTypeError(f"{flag}: expected names from {', '.join(sorted(allowed))}, "
                                             f"got '{text}'")
        return vals
    return parse


_TRACKS: dict = {}


def _job(args):
    bag, law, gains, extra, duration, warmup, world, seed, key = args
    if str(bag) not in _TRACKS:
        from usv_motion_player.base_motion import load_base_motion

        _TRACKS[str(bag)] = load_base_motion(bag)
    r = sweep.run_point(_TRACKS[str(bag)], Path(bag), law, duration, warmup, world=world, seed=seed,
                        **gains, **extra)
    return key, {"pos_cm": r["pos_cm"], "att_deg": r["att_deg"], "tilt_deg": r["tilt_deg"],
                 "max_pos_cm": r["max_pos_cm"], "statuses": r["statuses"]}


def grid_points(law: str, base: dict, a) -> list[dict]:
    """The grid: --pos-gains/--rot-gains (--gains) as given, else the scales times the configured gains."""
    if law == "ik":
        pos = a.pos_gains or [base["ik_gain_pos"] * x for x in a.pos_scales]
        rot = a.rot_gains or [base["ik_gain_rot"] * x for x in a.rot_scales]
        return [{"ik_gain_pos": gp, "ik_gain_rot": gr} for gp, gr in itertools.product(pos, rot)]
    return [{"dls_gain": g} for g in (a.gains or [base["dls_gain"] * x for x in a.scales])]


def label(gains: dict) -> str:
    return ", ".join(f"{k.replace('ik_gain_', 'K_').replace('dls_gain', 'K')} {v:g}" for k, v in gains.items())


def analyse(points: list[dict], results: dict, worlds, scenarios, seeds) -> dict:
    """Per world: each point's means over seeds per sea state, its score, the best point and the edge."""
    out = {}
    for w in worlds:
        rows = []
        for i, g in enumerate(points):
            row = {"gains": g, "scenarios": {}}
            for s in scenarios:
                runs = [results[(w, s, seed, i)] for seed in seeds]
                row["scenarios"][s] = {
                    "pos_cm": sum(r["pos_cm"] for r in runs) / len(runs),
                    "att_deg": sum(r["att_deg"] for r in runs) / len(runs),
                    "tilt_deg": sum(r["tilt_deg"] for r in runs) / len(runs),
                    "worst_max_pos_cm": max(r["max_pos_cm"] for r in runs),
                    "seeds": {f"seed{seed}": results[(w, s, seed, i)] for seed in seeds}}
            rows.append(row)
        for s in scenarios:
            best_p = min(r["scenarios"][s]["pos_cm"] for r in rows)
            best_a = min(r["scenarios"][s]["att_deg"] for r in rows)
            for r in rows:
                r.setdefault("_parts", []).append(0.5 * (r["scenarios"][s]["pos_cm"] / best_p
                                                         + r["scenarios"][s]["att_deg"] / best_a))
        for r in rows:
            r["score"] = sum(r.pop("_parts")) / len(scenarios)
        best = min(range(len(rows)), key=lambda i: rows[i]["score"])
        bg = rows[best]["gains"]
        edge = [i for i, r in enumerate(rows)
                if r["score"] >= EDGE_FACTOR * rows[best]["score"]
                and all(r["gains"][k] >= bg[k] for k in bg) and any(r["gains"][k] > bg[k] for k in bg)]
        # the edge: the lowest such points (none of the others is below them on every gain)
        low = [i for i in edge if not any(j != i and all(rows[j]["gains"][k] <= rows[i]["gains"][k] for k in bg)
                                          for j in edge)]
        out[w] = {"rows": rows, "best": best, "edge": low}
    return out


def table(w: str, res: dict, scenarios, law: str, rate_limited: bool) -> str:
    rows = res["rows"]
    name = {"ik": "Jacobian-transpose IK" + (" with the Δu rate limit" if rate_limited else " (the paper's: "
                                             "no Δu limit)"), "dls": "DLS"}[law]
    head = " | ".join(f"{s}: pos cm / att deg (worst max cm)" for s in scenarios)
    lines = [f"### {name}, world {w}", "", f"| gains | {head} | score |", "|---" * (len(scenarios) + 2) + "|"]
    for i, r in enumerate(rows):
        cells = " | ".join(f"{r['scenarios'][s]['pos_cm']:.2f} / {r['scenarios'][s]['att_deg']:.2f} "
                           f"({r['scenarios'][s]['worst_max_pos_cm']:.1f})" for s in scenarios)
        mark = " **best**" if i == res["best"] else (" edge" if i in res["edge"] else "")
        lines.append(f"| {label(r['gains'])} | {cells} | {r['score']:.2f}{mark} |")
    edge = "; ".join(label(rows[i]["gains"]) for i in res["edge"]) or "not reached in this grid"
    lines += ["", f"Lowest score: {label(rows[res['best']]['gains'])}. Stability edge (score ≥ {EDGE_FACTOR}× the "
              f"best, gains above it): {edge}.", ""]
    return "\n".join(lines)


def main(argv=None) -> int:
    import run_experiment as rexp

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--law", choices=("ik", "dls"), default="ik")
    ap.add_argument("--worlds", type=_names("--worlds", None), default=["ideal", "realistic"])
    ap.add_argument("--scenarios", type=_names("--scenarios", set(rexp.BAG_SCENARIO)),
                    default=["inner_bay", "open_sea"])
    ap.add_argument("--seeds", type=int, default=3, help="the bundled bag and make_bags seeds 2..N")
    ap.add_argument("--pos-scales", type=_numbers("--pos-scales"), default=[0.5, 1.0, 2.0, 3.2, 5.0],
                    help="IK: factors on the configured K_pos")
    ap.add_argument("--rot-scales", type=_numbers("--rot-scales"), default=[0.5, 1.0, 2.0, 4.0, 8.0],
                    help="IK: factors on the configured K_rot")
    ap.add_argument("--scales", type=_numbers("--scales"), default=[0.33, 0.5, 1.0, 1.5, 2.0, 3.0],
                    help="DLS: factors on the configured dls_gain")
    ap.add_argument("--pos-gains", type=_numbers("--pos-gains"), default=None, help="IK: K_pos values (not scales)")
    ap.add_argument("--rot-gains", type=_numbers("--rot-gains"), default=None, help="IK: K_rot values (not scales)")
    ap.add_argument("--gains", type=_numbers("--gains"), default=None, help="DLS: gain values (not scales)")
    ap.add_argument("--rate-limited", action="store_true", help="IK: with the MPC's Δu limit (ik_rate_limited)")
    ap.add_argument("--duration", type=float, default=20.0, help="sim seconds per point")
    ap.add_argument("--warmup", type=float, default=5.0, help="sim seconds left out of the errors")
    ap.add_argument("--jobs", type=int, default=1, help="points run at once (processes)")
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "ik_gain", help="where generated seed bags go")
    ap.add_argument("--json", action="store_true", help="one JSON object on stdout")
    a = ap.parse_args(argv)
    if not a.duration > a.warmup >= 0 or a.seeds < 1 or a.jobs < 1:
        print(f"ik_gain: need --duration > --warmup >= 0, --seeds >= 1 and --jobs >= 1, got {a.duration}, "
              f"{a.warmup}, {a.seeds}, {a.jobs}", file=sys.stderr)
        return 2
    from experiment.world import WorldError, load_world
    from usv_motion_player.bag_io import BagError

    try:
        for w in a.worlds:
            load_world(w)
    except WorldError as e:
        print(f"ik_gain: {e}", file=sys.stderr)
        return 2
    try:
        bags = {s: dict(rexp.seed_bags(s, a.seeds, a.duration, a.out)) for s in a.scenarios}
    except OSError as e:
        print(f"ik_gain: cannot write the seed bags under --out {a.out} ({e.strerror}); give a writable "
              "directory", file=sys.stderr)
        return 2
    except BagError as e:
        print(f"ik_gain: {e}", file=sys.stderr)
        return 2
    extra = {"ik_rate_limited": True} if a.law == "ik" and a.rate_limited else {}
    seeds = list(range(1, a.seeds + 1))
    by_world = {}
    for w in a.worlds:
        base = sweep.controller_values(a.law, w)
        keys = ("ik_gain_pos", "ik_gain_rot") if a.law == "ik" else ("dls_gain",)
        by_world[w] = grid_points(a.law, {k: float(base[k]) for k in keys}, a)
    jobs = [(bags[s][seed], a.law, g, extra, a.duration, a.warmup, w, seed, (w, s, seed, i))
            for w in a.worlds for s in a.scenarios for seed in seeds for i, g in enumerate(by_world[w])]
    if a.jobs == 1:
        results = dict(map(_job, jobs))
    else:
        import multiprocessing

        with multiprocessing.get_context("fork").Pool(a.jobs) as pool:
            results = dict(pool.imap_unordered(_job, jobs))
    out = {"law": a.law, "rate_limited": bool(extra), "duration_s": a.duration, "warmup_s": a.warmup,
           "seeds": a.seeds, "worlds": {}}
    text = []
    for w in a.worlds:
        res = analyse(by_world[w], results, [w], a.scenarios, seeds)[w]
        out["worlds"][w] = {"points": res["rows"], "best": res["rows"][res["best"]]["gains"],
                            "edge": [res["rows"][i]["gains"] for i in res["edge"]]}
        text.append(table(w, res, a.scenarios, a.law, bool(extra)))
    print("\n".join(text), file=sys.stderr if a.json else sys.stdout, flush=True)
    if a.json:
        print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
