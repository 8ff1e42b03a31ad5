"""summary.md: the paper's table (mean position and attitude error per controller and sea state), ours beside theirs."""
from __future__ import annotations

import statistics

from experiment.placement import COMPUTER_SIDE

# Section III of the paper. The open-sea IK figures are not printed there: they follow from "MPC 2.1 cm, 42 %
# lower" and "MPC 0.52 deg, 50 % lower" (2.1 / 0.58 and 0.52 / 0.5) and are marked as derived.
PAPER = {
    ("inner_bay", "ik"): (1.6, 0.19, ""),
    ("inner_bay", "mpc"): (1.8, 0.11, ""),
    ("open_sea", "ik"): (2.1 / 0.58, 0.52 / 0.5, " (derived)"),
    ("open_sea", "mpc"): (2.1, 0.52, ""),
}
CONTROLLER_ORDER = ["ik", "dls", "mpc_fixed_tm", "mpc", "mpc_true_tm", "oracle"]
LABELS = {
    "ik": "IK (Jacobian transpose, the paper's baseline)",
    "dls": "DLS + velocity feed-forward (MoveIt-Servo-like)",
    "mpc": "MPC (observer T_m, predicted base motion)",
    "mpc_fixed_tm": "MPC, nominal T_m (observer off)",
    "mpc_true_tm": "MPC told the true T_m (not realisable)",
    "oracle": "MPC told the true future (not realisable)",
}


def _fmt(x, nd=2):
    return "–" if x is None else f"{x:.{nd}f}"


def _spread(values):
    """mean ± the half-width of its 95 % confidence interval (Student's t over the seeds), or the value alone."""
    vals = [v for v in values if v is not None]
    if not vals:
        return None, None
    if len(vals) == 1:
        return vals[0], None
    from scipy.stats import t as student_t  # here: scipy.stats takes 0.6 s to import, and one seed needs none

    n = len(vals)
    return statistics.fmean(vals), float(student_t.ppf(0.975, n - 1) * statistics.stdev(vals) / n ** 0.5)


def summary_markdown(runs: list[dict], command: str = "") -> str:
    worlds = list(dict.fromkeys(r.get("world", "ideal") for r in runs))
    if len(worlds) > 1:  # one table per world: its runs are not seeds of the others'
        parts = [summary_markdown([r for r in runs if r.get("world", "ideal") == w], "") for w in worlds]
        head = ["# Experiment summary", ""] + ([f"Command: `{command}`", ""] if command else [])
        body = [p.replace("# Experiment summary", f"## World: {w}", 1) for w, p in zip(worlds, parts)]
        return "\n".join(head) + "\n" + "\n".join(body)
    scenarios = [s for s in ("inner_bay", "open_sea") if any(r["scenario"] == s for r in runs)]
    scenarios += sorted({r["scenario"] for r in runs} - set(scenarios))
    lines = ["# Experiment summary", ""]
    if command:
        lines += [f"Command: `{command}`", ""]
    if any("world" in r for r in runs) and not command == "":
        lines += [f"World: `{worlds[0]}`.", ""]
    lines += [
        "Mean errors in `world` over each run after its warm-up, measured from the recordings against the task's",
        "reference (computed by the evaluation from the task's parameters and the vessel's true motion); the paper's",
        "figures (Section III) beside them. Several seeds of a scenario are shown as mean ± the half-width of its 95 %",
        "confidence interval over the seeds (Student's t), and their spread in fig_seeds.png.",
        "",
        "| sea state | controller | position error (cm) | paper: position (cm) | tilt error (deg) "
        "| paper: attitude (deg) | attitude error (deg) | max pos (cm) | max att (deg) | MPC solve p50 / p99 (ms) "
        "| T_m error (%) | RTF |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for s in scenarios:
        ctrls = sorted({r["controller"] for r in runs if r["scenario"] == s},
                       key=lambda c: CONTROLLER_ORDER.index(c) if c in CONTROLLER_ORDER else 99)
        for c in ctrls:
            rs = [r for r in runs if r["scenario"] == s and r["controller"] == c]

            def cell(key, nd=2):
                m, h = _spread([r.get(key) for r in rs])
                return _fmt(m, nd) if h is None else f"{_fmt(m, nd)} ± {_fmt(h, nd)}"

            paper = PAPER.get((s, c))
            pp = f"{paper[0]:.1f}{paper[2]}" if paper else "–"
            pa = f"{paper[1]:.2f}{paper[2]}" if paper else "–"
            solve = "–"
            if rs[0].get("mpc_solve_ms_p50") is not None:
                solve = f"{cell('mpc_solve_ms_p50', 3)} / {cell('mpc_solve_ms_p99', 3)}"
            lines.append(
                f"| {s} | {LABELS.get(c, c)} | {cell('mean_position_error_cm', 3)} | {pp} "
                f"| {cell('mean_tilt_error_deg', 3)} | {pa} | {cell('mean_attitude_error_deg', 3)} "
                f"| {cell('max_position_error_cm')} | {cell('max_attitude_error_deg')} | {solve} "
                f"| {cell('time_constant_error_pct', 1)} | {cell('realtime_factor', 2)} |"
            )
    lines += ["", "Tilt error: the plate normal's angle from vertical in C_h (roll and pitch: what the paper's Fig. 3 "
              "shows and its attitude figures measure); attitude error: the full angle between the plate's and the "
              "reference's orientation (yaw included).", ""]
    lines += [*seed_lines(runs), *gain_lines(runs), *floor_lines(runs, scenarios), *improvement_lines(runs),
              *timing_lines(runs), *determinism_lines(runs)]
    return "\n".join(lines) + "\n"


SEED_LABELS = {  # the README's short names
    "ik": "IK (Jacobian transpose, the paper's)",
    "dls": "DLS + velocity feed-forward",
    "mpc_fixed_tm": "MPC, nominal T_m",
    "mpc": "**MPC** (observer's T_m)",
    "mpc_true_tm": "MPC told the true T_m (not realisable)",
    "oracle": "MPC told the future, no sensing error (not realisable)",
}


def seed_lines(runs: list[dict]) -> list[str]:
    """Per seed (the README's results tables): mean position and tilt error of each run after its warm-up, their
    means over the seeds, the paper's figures and the mean attitude error."""
    seeds = sorted({r.get("seed", 1) for r in runs})
    if len(seeds) < 2:
        return []
    sl = " / ".join(str(x) for x in seeds)
    out = [f"Per seed (mean position in cm and tilt in deg after the warm-up; seeds {sl}):", "",
           f"| sea state | controller | position, seeds {sl} | mean | paper | tilt, seeds {sl} | mean | paper "
           "| attitude, mean |", "|---|---|---|---|---|---|---|---|---|"]
    scenarios = list(dict.fromkeys(r["scenario"] for r in runs))

    def by_seed(rs, key, nd=3):
        d = {r.get("seed", 1): r.get(key) for r in rs}
        vals = [d.get(x) for x in seeds]
        mean = statistics.fmean(v for v in vals if v is not None) if any(v is not None for v in vals) else None
        return " / ".join(_fmt(v, nd) for v in vals), _fmt(mean, nd)

    for s in scenarios:
        ctrls = sorted({r["controller"] for r in runs if r["scenario"] == s},
                       key=lambda c: CONTROLLER_ORDER.index(c) if c in CONTROLLER_ORDER else 99)
        sea = s.replace("_", " ")
        for c in ctrls:
            rs = [r for r in runs if r["scenario"] == s and r["controller"] == c]
            paper = PAPER.get((s, c))
            pos, pos_m = by_seed(rs, "mean_position_error_cm")
            tilt, tilt_m = by_seed(rs, "mean_tilt_error_deg")
            _, att_m = by_seed(rs, "mean_attitude_error_deg")
            pp = "–" if not paper else f"{paper[0]:.1f}" + ("*" if paper[2] else "")
            pa = "–" if not paper else f"{paper[1]:.2f}" + ("*" if paper[2] else "")
            out.append(f"| {sea} | {SEED_LABELS.get(c, c)} | {pos} | {pos_m} | {pp} | {tilt} | {tilt_m} | {pa} "
                       f"| {att_m} |")
    return out + ["", "\\* derived from the paper's percentages.", ""]


def determinism_lines(runs: list[dict]) -> list[str]:
    """Lockstep: whether any run took a wall-clock fallback (its row's deterministic: false, and which)."""
    lock = [r for r in runs if r.get("mode") == "lockstep" and "deterministic" in r]
    if not lock:
        return []
    bent = [r for r in lock if not r["deterministic"]]
    if not bent:
        return [f"Deterministic: all {len(lock)} lockstep runs took no wall-clock fallback (the same command gives "
                "the same numbers).", ""]
    out = [f"**Not deterministic: {len(bent)} of {len(lock)} lockstep runs took a wall-clock fallback** (a wait "
           "given up on a loaded machine: their numbers depend on the load; run them again, or with --strict):"]
    for r in bent:
        out.append(f"- {r['scenario']} {r['controller']} seed {r.get('seed', 1)}: "
                   + ", ".join(f"{k} {v}" for k, v in (r.get("lockstep_fallbacks") or {}).items()))
    return out + [""]


def timing_lines(runs: list[dict]) -> list[str]:
    """Real time: where each run's processes ran, the CPU each side asked (CPU-s per sim-s; computer: estimator +
    observer + controller; robot: sim + player + recorder) and whether the simulated robot kept up, each command's
    age when the sim took it, its deadline misses by cause and the parts' p99 (experiment.metrics.latency_parts),
    the share of periods the observer published in; command interfaces other than joint velocities are named."""
    rt = [r for r in runs if r.get("mode") == "realtime"]
    out = []
    if rt:
        out += ["Real time (per run): placement; CPU-s per sim-s of the robot computer's side and of the robot's side "
                "(kept up: the robot's side within 80 % of its cores, the sim never behind the wall clock); the "
                "command's age when the sim took it, p50 / p99 (ms); deadline misses (more than a period late) with "
                "their causes input / compute / transport; p99 of the controller's compute and of the robot's "
                "lateness (ms); the share of periods the observer published in.",
                "", "| run | placement | CPU computer / robot (kept up) | age p50 / p99 (ms) | deadline misses "
                "(input / compute / transport) | compute p99 (ms) | robot late p99 (ms) | observer periods (%) |",
                "|---|---|---|---|---|---|---|---|"]
        for r in rt:
            name = f"{r['scenario']} {r['controller']}" + (f" seed {r['seed']}" if r.get("seed", 1) != 1 else "")
            cpu = r.get("cpu_s_per_sim_s") or {}
            load = r.get("machine_load") or {}
            lat = r.get("latency_ms") or {}
            obs = r.get("observer_timing") or {}
            comp = sum(cpu.get(k, 0.0) for k in COMPUTER_SIDE) if cpu else None
            kept = {True: "yes", False: "no"}.get(load.get("robot_kept_up"), "–")
            ticks = lat.get("ticks")
            miss = lat.get("deadline_misses")
            causes = lat.get("deadline_misses_by_cause") or {}
            miss_txt = ("–" if miss is None else f"{miss} ({100.0 * miss / ticks:.1f} %; "
                        f"{causes.get('input', 0)} / {causes.get('compute', 0)} / {causes.get('transport', 0)})")
            age = lat.get("age_on_arrival") or {}
            pl = (r.get("placement") or {}).get("placement", "–")
            out.append(f"| {name} | {pl} | {_fmt(comp, 2)} / {_fmt(load.get('robot_side_cpu'), 2)} ({kept}) "
                       f"| {_fmt(age.get('p50'), 1)} / {_fmt(age.get('p99'), 1)} | {miss_txt} "
                       f"| {_fmt((lat.get('compute') or {}).get('p99'), 1)} "
                       f"| {_fmt((lat.get('robot_late') or {}).get('p99'), 1)} "
                       f"| {_fmt(obs.get('periods_published_pct', r.get('observer_periods_published_pct')), 1)} |")
        out.append("")
    ifaces = sorted({r.get("command_interface", "joint_velocity") for r in runs} - {"joint_velocity"})
    if ifaces:
        out += [f"Command interface: {', '.join(ifaces)} (the controller drives the arm through it).", ""]
    return out


def gain_lines(runs: list[dict]) -> list[str]:
    """The baselines' gains (bench/ik_gain.py's choice for the world, unless the run changed them)."""
    out = []
    for c, fmt in (("ik", lambda g: f"K_pos {g['ik_gain_pos']:g}, K_rot {g['ik_gain_rot']:g}"
                   + (", with the Δu rate limit" if g.get("ik_rate_limited") else ", no Δu limit (the paper's)")),
                   ("dls", lambda g: f"K {g['dls_gain']:g} /s")):
        gains = [r["baseline_gains"] for r in runs if r["controller"] == c and r.get("baseline_gains")]
        if gains:
            out.append(f"- {LABELS[c]}: gains {'; '.join(dict.fromkeys(fmt(g) for g in gains))}")
    return out + ([""] if out else [])


def floor_lines(runs: list[dict], scenarios: list[str]) -> list[str]:
    """The sensing floor of each scenario: what a perfect arm on the estimated vessel pose would still miss by."""
    out = []
    for s in scenarios:
        rs = [r for r in runs if r["scenario"] == s and r.get("sensing_floor_position_cm") is not None]
        if not rs or max(r["sensing_floor_position_cm"] for r in rs) < 1e-6:
            continue
        f = {k: statistics.fmean(r[k] for r in rs) for k in ("sensing_floor_position_cm",
                                                              "sensing_floor_attitude_deg", "sensing_floor_tilt_deg")}
        out.append(f"- {s}: sensing floor (the plate exactly on the reference as seen from the estimated vessel "
                   f"pose): {f['sensing_floor_position_cm']:.3f} cm, {f['sensing_floor_attitude_deg']:.3f} deg "
                   f"(tilt {f['sensing_floor_tilt_deg']:.3f} deg)")
    return out


def improvement_lines(runs: list[dict]) -> list[str]:
    """The paper's claim, restated on our runs: how much lower the MPC's mean errors are than IK's (and DLS's)."""
    out = []
    for s in ("inner_bay", "open_sea"):
        by = {}
        for r in runs:
            if r["scenario"] == s:
                by.setdefault(r["controller"], []).append(r)
        if "mpc" not in by:
            continue
        for base in ("ik", "dls"):
            if base not in by:
                continue
            parts = []
            for key, name in (("mean_position_error_cm", "position"), ("mean_tilt_error_deg", "tilt"),
                              ("mean_attitude_error_deg", "attitude")):
                m = statistics.fmean(r[key] for r in by["mpc"])
                b = statistics.fmean(r[key] for r in by[base])
                if b <= 0:
                    parts.append(f"{name} n/a")
                    continue
                change = 100.0 * (1.0 - m / b)
                parts.append(f"{name} {abs(change):.0f} % {'lower' if change >= 0 else 'higher'}")
            out.append(f"- {s}: MPC's mean error against {base.upper()}'s: " + ", ".join(parts))
    return out


def main(argv=None) -> int:
    """``python -m experiment.report DIR/summary.json ...``: the summary.md tables of the runs in those files."""
    import json
    import sys
    from pathlib import Path

    paths = [Path(a) for a in (sys.argv[1:] if argv is None else argv)]
    if not paths:
        print("usage: python -m experiment.report SUMMARY.json [SUMMARY.json ...]", file=sys.stderr)
        return 2
    runs = []
    for p in paths:
        try:
            runs += json.loads(p.read_text())
        except (OSError, ValueError) as e:
            print(f"experiment.report: cannot read {p}: {e}", file=sys.stderr)
            return 1
    sys.stdout.write(summary_markdown(runs, "python -m experiment.report " + " ".join(map(str, paths))))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
