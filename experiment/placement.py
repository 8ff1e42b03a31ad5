"""Where the real-time graph's processes run: which cores, at which scheduling policy (Linux).

``split`` (the default in real time) models the deployment: a robot's own computer (the NUC or Jetson beside
the Gen3) runs the estimator, the observer and the controller and nothing else, while the arm's control loop runs
on the arm's own hardware. Here the robot's side (the sim: the arm and its drive; the player: the sea; this
process: the recorder, the logging) is pinned to one core and the robot computer's side to the rest, with the
controller, the estimator and the observer at real-time priority (SCHED_FIFO, as ros2_control's controller manager asks for its
loop), or, where the system refuses that, at the highest priority niceness allows. ``shared`` runs every
process on every core at normal priority, one computer doing everything.

The placement is applied in each child before it executes its node (so every thread the node starts inherits
it), and read back from the kernel afterwards: what summary.json reports is what took effect.
"""
from __future__ import annotations

import os
from pathlib import Path

PLACEMENTS = ("split", "shared")
ROBOT_SIDE = ("sim", "player", "recorder")
COMPUTER_SIDE = ("estimator", "observer", "controller")
# SCHED_FIFO priorities in the order the data flow needs them: the controller (its command is the deadline),
# the estimator that feeds it (at normal priority beside two FIFO processes it was starved: its estimate came
# tens of ms late and the plate error grew tenfold), then the observer (its T_m may be a period old); all below
# the kernel's threaded interrupts (50 on PREEMPT_RT).
FIFO_PRIORITY = {"controller": 45, "estimator": 44, "observer": 40}
POLICY_NAMES = {getattr(os, n): n for n in ("SCHED_OTHER", "SCHED_FIFO", "SCHED_RR", "SCHED_BATCH", "SCHED_IDLE")
                if hasattr(os, n)}


class PlacementError(RuntimeError):
    """A placement this machine cannot give: one line."""


def plan(placement: str, cpus=None) -> dict[str, dict]:
    """{role: {'cpus': [...], 'fifo': priority or None}} for every role; ``cpus`` those this process may use."""
    cpus = sorted(os.sched_getaffinity(0) if cpus is None else cpus)
    if placement == "shared":
        return {r: {"cpus": cpus, "fifo": None} for r in ROBOT_SIDE + COMPUTER_SIDE}
    if placement != "split":
        raise PlacementError(f"--placement {placement}: use one of {', '.join(PLACEMENTS)}")
    if len(cpus) < 2:
        raise PlacementError(f"--placement split needs 2 cores and this process may use {len(cpus)} "
                             f"({cpus}): use --placement shared")
    robot, computer = cpus[:1], cpus[1:]
    out = {r: {"cpus": robot, "fifo": None} for r in ROBOT_SIDE}
    out.update({r: {"cpus": computer, "fifo": FIFO_PRIORITY.get(r)} for r in COMPUTER_SIDE})
    return out


def apply_here(spec: dict) -> None:
    """In a child before exec (one thread): its cores, then SCHED_FIFO, else the lowest niceness it may take.
    Never raises (a preexec function that raises kills the start); read_back says what took effect."""
    try:
        os.sched_setaffinity(0, spec["cpus"])
    except OSError:
        pass
    prio = spec.get("fifo")
    if prio:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio))
            return
        except OSError:
            pass
        for nice in range(-20, 0):  # the highest priority RLIMIT_NICE allows
            try:
                os.setpriority(os.PRIO_PROCESS, 0, nice)
                return
            except OSError:
                continue


def pin_this_process(cpus) -> set | None:
    """Pin every thread of this process (the recorder's DDS threads already run) to ``cpus``; the affinity before,
    to restore, or None if refused."""
    before = os.sched_getaffinity(0)
    try:
        for tid in os.listdir("/proc/self/task"):
            os.sched_setaffinity(int(tid), cpus)
    except OSError:
        return None
    return before


def restore_this_process(before) -> None:
    if before is None:
        return
    for tid in os.listdir("/proc/self/task"):
        try:
            os.sched_setaffinity(int(tid), before)
        except OSError:
            pass


def read_back(pid: int) -> dict | None:
    """What the kernel holds for a process's main thread: cores, policy, priority, niceness; None if gone."""
    try:
        cpus = sorted(os.sched_getaffinity(pid))
        policy = os.sched_getscheduler(pid)
        prio = os.sched_getparam(pid).sched_priority
        nice = int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[16])
    except (OSError, ValueError, IndexError):
        return None
    return {"cpus": cpus, "policy": POLICY_NAMES.get(policy, str(policy)), "priority": prio, "nice": nice}


def refusals(wanted: dict[str, dict], got: dict[str, dict | None]) -> list[str]:
    """One phrase per role whose placement did not take effect as asked."""
    out = []
    for role, w in wanted.items():
        g = got.get(role)
        if g is None:
            continue
        if sorted(w["cpus"]) != g["cpus"]:
            out.append(f"{role} on cores {g['cpus']}, not {sorted(w['cpus'])}")
        if w.get("fifo") and g["policy"] != "SCHED_FIFO":
            out.append(f"{role} refused SCHED_FIFO {w['fifo']}: runs {g['policy']} at nice {g['nice']}")
    return out
