"""Placement of the real-time graph (experiment.placement): the plan, what a child gets, what is read back."""
import os
import subprocess
import sys

import pytest

from experiment import placement


def test_split_gives_each_side_its_cores_and_fifo_to_the_robot_computers_nodes():
    p = placement.plan("split", cpus=[0, 1, 2, 3])
    assert {r: p[r]["cpus"] for r in placement.ROBOT_SIDE} == {r: [0] for r in placement.ROBOT_SIDE}
    assert {r: p[r]["cpus"] for r in placement.COMPUTER_SIDE} == {r: [1, 2, 3] for r in placement.COMPUTER_SIDE}
    assert p["controller"]["fifo"] > p["estimator"]["fifo"] > p["observer"]["fifo"] > 0
    assert all(p[r]["fifo"] is None for r in placement.ROBOT_SIDE)
    shared = placement.plan("shared", cpus=[0, 1])
    assert all(v == {"cpus": [0, 1], "fifo": None} for v in shared.values())
    with pytest.raises(placement.PlacementError, match="needs 2 cores.*use --placement shared"):
        placement.plan("split", cpus=[0])


def _child(spec):
    """A child started as run_experiment starts a node: the placement applied before exec; it waits on stdin."""
    return subprocess.Popen([sys.executable, "-c", "import sys; sys.stdin.read()"], stdin=subprocess.PIPE,
                            preexec_fn=lambda: placement.apply_here(spec))


def test_a_child_runs_where_it_was_placed_as_read_back_from_the_kernel():
    cpu = sorted(os.sched_getaffinity(0))[-1]
    proc = _child({"cpus": [cpu], "fifo": 40})
    try:
        got = placement.read_back(proc.pid)
        assert got["cpus"] == [cpu]
        if got["policy"] == "SCHED_FIFO":  # root, or CAP_SYS_NICE / an RLIMIT_RTPRIO that allows it
            assert got["priority"] == 40 and not placement.refusals({"c": {"cpus": [cpu], "fifo": 40}},
                                                                    {"c": got})
        else:  # refused: the refusal is one phrase naming what it runs at instead
            (why,) = placement.refusals({"c": {"cpus": [cpu], "fifo": 40}}, {"c": got})
            assert why.startswith("c refused SCHED_FIFO 40: runs SCHED_OTHER")
    finally:
        proc.communicate(b"")


def test_a_refused_priority_falls_back_to_niceness_and_is_said(monkeypatch):
    def refuse(*_a):
        raise PermissionError("not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    niced = []
    monkeypatch.setattr(os, "setpriority", lambda which, who, n: niced.append(n))
    monkeypatch.setattr(os, "sched_setaffinity", lambda pid, cpus: None)
    placement.apply_here({"cpus": [0], "fifo": 40})
    assert niced == [-20]  # the highest priority niceness allows (the first it may take)
    got = {"cpus": [0], "policy": "SCHED_OTHER", "priority": 0, "nice": -20}
    assert placement.refusals({"observer": {"cpus": [0], "fifo": 40}}, {"observer": got}) == [
        "observer refused SCHED_FIFO 40: runs SCHED_OTHER at nice -20"]
    assert placement.refusals({"sim": {"cpus": [1], "fifo": None}}, {"sim": got}) == ["sim on cores [0], not [1]"]


def test_this_process_is_pinned_thread_by_thread_and_restored():
    cpu = sorted(os.sched_getaffinity(0))[0]
    before = placement.pin_this_process([cpu])
    try:
        for tid in os.listdir("/proc/self/task"):
            assert os.sched_getaffinity(int(tid)) == {cpu}
    finally:
        placement.restore_this_process(before)
    assert os.sched_getaffinity(0) == before
