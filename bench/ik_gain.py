"""The Jacobian-transpose IK's gains against its stability edge: IK on several seeds of a sea state, gains scaled.

The IK gains of config/arm_mpc_controller.yaml were tuned on the bundled bags; on inner-bay seed 3 the same gains
fall into a limit cycle (a larger start-up error saturates the joints). This runs the pure closed loop (as
bench/sweep.py: the nodes' lockstep timing, config/*.yaml) for every scale of both IK gains on the bundled bag and
make_bags seeds 2..N of the scenario, and prints a line per scale, or with --json one object whose "scales" map
each scale to {"seed<N>": {pos_cm, att_deg, max_pos_cm}, "worst": the seed of the largest position error}.

Usage: .venv/bin/python bench/ik_gain.py [--scenario inner_bay] [--seeds 3] [--scales 1.0,0.7,0.5]
       [--duration 20] [--warmup 5] [--out out/ik_gain] [--json]
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

import sweep  # noqa: E402  (puts the packages on sys.path; its helpers read config/*.yaml)


def _scales(text: str) -> list[float]:
    try:
        vals = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"--scales: expected numbers separated by commas, got '{text}'") from None
    if not vals or any(v <= 0 for v in vals):
        raise argparse.ArgumentTypeError(f"--scales: expected positive numbers, got '{text}'")
    return vals


def main(argv=None) -> int:
    import run_experiment as rexp

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", choices=sorted(rexp.BAG_SCENARIO), default="inner_bay")
    ap.add_argument("--seeds", type=int, default=3, help="the bundled bag and make_bags seeds 2..N")
    ap.add_argument("--scales", type=_scales, default=[1.0, 0.7, 0.5], help="factors on both IK gains")
    ap.add_argument("--duration", type=float, default=20.0, help="sim seconds per point")
    ap.add_argument("--warmup", type=float, default=5.0, help="sim seconds left out of the errors")
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "ik_gain", help="where generated seed bags go")
    ap.add_argument("--json", action="store_true", help="one JSON object on stdout")
    a = ap.parse_args(argv)
    if not a.duration > a.warmup >= 0 or a.seeds < 1:
        print(f"ik_gain: need --duration > --warmup >= 0 and --seeds >= 1, got {a.duration}, {a.warmup}, "
              f"{a.seeds}", file=sys.stderr)
        return 2
    from usv_motion_player.bag_io import BagError
    from usv_motion_player.base_motion import load_base_motion

    base = sweep.controller_values("ik")
    gains = {k: float(base[k]) for k in ("ik_gain_pos", "ik_gain_rot")}
    try:
        bags = rexp.seed_bags(a.scenario, a.seeds, a.duration, a.out)
        tracks = {seed: (bag, load_base_motion(bag)) for seed, bag in bags}
    except OSError as e:
        print(f"ik_gain: cannot write the seed bags under --out {a.out} ({e.strerror}); give a writable "
              "directory", file=sys.stderr)
        return 2
    except BagError as e:
        print(f"ik_gain: {e}", file=sys.stderr)
        return 2
    out = {"scenario": a.scenario, "gains_at_scale_1": gains, "duration_s": a.duration, "warmup_s": a.warmup,
           "scales": {}}
    for scale in a.scales:
        per_seed = {}
        for seed, (bag, track) in tracks.items():
            r = sweep.run_point(track, bag, "ik", a.duration, a.warmup, **{k: v * scale for k, v in gains.items()})
            per_seed[f"seed{seed}"] = {"pos_cm": round(r["pos_cm"], 3), "att_deg": round(r["att_deg"], 3),
                                       "max_pos_cm": round(r["max_pos_cm"], 3)}
        worst = max(per_seed, key=lambda s: per_seed[s]["pos_cm"])
        out["scales"][str(scale)] = {**per_seed, "worst": worst}
        print(f"scale {scale}: " + ", ".join(f"{s} {v['pos_cm']:.2f} cm / {v['att_deg']:.2f} deg"
                                            for s, v in per_seed.items()),
              file=sys.stderr if a.json else sys.stdout, flush=True)
    if a.json:
        print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
