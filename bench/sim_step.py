#!/usr/bin/env python3
"""Physics steps per second of gen3_sim: the pure core, then sim_node in lockstep with a dummy controller
(one process under one EventsExecutor, and the controller in a second process).

    .venv/bin/python bench/sim_step.py [--seconds 2] [--json]
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src" / "gen3_sim"))
os.environ.setdefault("ROS_DOMAIN_ID", str(os.getpid() % 200 + 1))
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

CONTROLLER = r"""
import sys, rclpy
sys.path.insert(0, sys.argv[1])
from sensor_msgs.msg import JointState
from gen3_sim import node_utils as nu
rclpy.init()
n = rclpy.create_node("bench_ctl")
pub = n.create_publisher(JointState, "/arm/joint_velocity_command", nu.reliable_qos())
names = ["joint_%d" % i for i in range(1, 8)]
done = set()
def on_js(m):
    s = nu.stamp_to_ns(m.header.stamp)
    if s % 10_000_000 == 0 and s not in done:
        done.add(s)
        c = JointState(); c.header.stamp = m.header.stamp; c.name = names; c.velocity = [0.1] + [0.0] * 6
        pub.publish(c)
n.create_subscription(JointState, "/joint_states", on_js, nu.reliable_qos())
ex = nu.make_executor(); ex.add_node(n)
try:
    ex.spin()
except Exception:
    pass
"""


def bench_core(seconds: float) -> float:
    import numpy as np

    from gen3_sim.builtin_motion import SinusoidalBaseMotion
    from gen3_sim.dynamics import ArmOnMovingBase

    arm = ArmOnMovingBase()
    motion = SinusoidalBaseMotion([0, 0, 0.1, 0.05, 0.03, 0], [5, 5, 4, 6, 7, 10])
    n = int(round(seconds / arm.dt))
    cmd = np.full(7, 0.05)
    t0 = time.perf_counter()
    for _ in range(n):
        arm.step(cmd, motion.state(arm.t))
    return n / (time.perf_counter() - t0)


def bench_node(seconds: float, second_process: bool) -> float:
    import rclpy
    from sensor_msgs.msg import JointState

    from gen3_sim import node_utils as nu
    from gen3_sim.sim_node import SimNode

    proc = None
    rclpy.init()
    try:
        sim = SimNode({"base_motion_source": "builtin", "duration_s": seconds})
        nodes = [sim]
        if second_process:
            proc = subprocess.Popen([sys.executable, "-c", CONTROLLER, str(ROOT / "src" / "gen3_sim")])
        else:
            ctl = rclpy.create_node("bench_ctl")
            pub = ctl.create_publisher(JointState, "/arm/joint_velocity_command", nu.reliable_qos())

            def on_js(m):
                if nu.stamp_to_ns(m.header.stamp) % sim.tc_ns == 0:
                    c = JointState()
                    c.header.stamp, c.name, c.velocity = m.header.stamp, sim.names, [0.1] + [0.0] * 6
                    pub.publish(c)

            ctl.create_subscription(JointState, "/joint_states", on_js, nu.reliable_qos())
            nodes.append(ctl)
        ex = nu.make_executor()
        for n in nodes:
            ex.add_node(n)
        t_start, steps_start = None, 0
        deadline = time.monotonic() + 15 + 20 * seconds
        while not sim.done and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
            if t_start is None and sim.steps > 0:  # time from the first answered tick (after discovery)
                t_start, steps_start = time.perf_counter(), sim.steps
        if not sim.done:
            raise RuntimeError(f"sim_node did not reach duration_s (controller not answering?): {sim.diagnostics_values()}")
        return (sim.steps - steps_start) / (time.perf_counter() - t_start)
    finally:
        if proc is not None:
            proc.terminate()
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        rclpy.try_shutdown()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=2.0, help="sim seconds per measurement (default 2)")
    ap.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    ap.add_argument("--two-processes", action="store_true",
                    help="also measure with the dummy controller in a second process (experimental)")
    a = ap.parse_args()
    if a.seconds <= 0:
        print("sim_step.py: --seconds must be > 0", file=sys.stderr)
        return 2
    res = {"sim_seconds": a.seconds, "core_steps_per_s": bench_core(a.seconds)}
    res["node_one_process_steps_per_s"] = bench_node(a.seconds, second_process=False)
    if a.two_processes:
        res["node_two_processes_steps_per_s"] = bench_node(a.seconds, second_process=True)
    if a.json:
        print(json.dumps(res))
    else:
        print(f"core (ArmOnMovingBase.step + builtin motion): {res['core_steps_per_s']:9.0f} physics steps/s")
        print(f"sim_node lockstep + dummy controller, 1 process: {res['node_one_process_steps_per_s']:9.0f} steps/s")
        if "node_two_processes_steps_per_s" in res:
            print(f"sim_node lockstep + dummy controller, 2 processes: {res['node_two_processes_steps_per_s']:7.0f} steps/s")
        print("(1000 steps/s = real time at physics_dt = 1 ms)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
