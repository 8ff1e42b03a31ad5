#!/usr/bin/env python3
"""Physics steps per second of gen3_sim: the pure core, then sim_node in lockstep with a dummy controller
(one process under one EventsExecutor, and the controller in a second process).

    .venv/bin/python bench/sim_step.py [--seconds 2] [--json] [--one-process-only]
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
for pkg in ("usv_arm_common", "gen3_sim"):
    sys.path.insert(0, str(ROOT / "src" / pkg))
os.environ.setdefault("ROS_DOMAIN_ID", str(os.getpid() % 200 + 1))
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

CONTROLLER = r"""
import sys
sys.path.insert(0, sys.argv[1])
from usv_arm_common import node_utils as nu


def make():
    import rclpy
    from geometry_msgs.msg import PoseStamped
    from sensor_msgs.msg import JointState

    n = rclpy.create_node("bench_ctl")
    pub = n.create_publisher(JointState, "/arm/joint_velocity_command", nu.reliable_qos())
    names = ["joint_%d" % i for i in range(1, 8)]
    done = set()

    def on_js(m):
        s = nu.stamp_to_ns(m.header.stamp)
        if s % 10_000_000 == 0 and s not in done:
            done.add(s)
            c = JointState()
            c.header.stamp, c.name, c.velocity = m.header.stamp, names, [0.1] + [0.0] * 6
            pub.publish(c)

    n.create_subscription(JointState, "/joint_states", on_js, nu.reliable_qos())
    # sim_node's start-up barrier also waits for a reader of the true end-effector pose (the recorder's role)
    n.create_subscription(PoseStamped, "/arm/end_effector_pose", lambda m: None, nu.reliable_qos())
    return n


# run_node: spins in a loop that stops on SIGINT/SIGTERM (a bare EventsExecutor.spin() ignores both).
raise SystemExit(nu.run_node(make, "bench_ctl", {}, sys.argv[:1]))
"""


class BenchError(RuntimeError):
    """A measurement that could not be made: one line, exit 1."""


def bench_core(seconds: float) -> float:
    import numpy as np

    from gen3_sim.builtin_motion import SinusoidalBaseMotion
    from gen3_sim.dynamics import ArmOnMovingBase

    arm = ArmOnMovingBase()
    motion = SinusoidalBaseMotion([0, 0, 0.1, 0.05, 0.03, 0], [5, 5, 4, 6, 7, 10])
    n = int(round(seconds / arm.dt))
    cmd = np.full(7, 0.05)
    t0 = time.process_time()  # CPU time: the core is single-threaded, and CPU is what the shared machine cannot steal
    for _ in range(n):
        arm.step(cmd, motion.state(arm.t))
    return n / (time.process_time() - t0)


def bench_node(seconds: float, second_process: bool) -> float:
    import rclpy
    from geometry_msgs.msg import PoseStamped
    from sensor_msgs.msg import JointState

    from usv_arm_common import node_utils as nu
    from gen3_sim.sim_node import SimNode

    proc = None
    rclpy.init()
    try:
        # Tick 0 waits for the controller's subscription (a second process needs a moment to be discovered).
        sim = SimNode({"base_motion_source": "builtin", "duration_s": seconds, "lockstep_min_subscribers": 1})
        nodes = [sim]
        if second_process:
            proc = subprocess.Popen([sys.executable, "-c", CONTROLLER, str(ROOT / "src" / "usv_arm_common")])
        else:
            ctl = rclpy.create_node("bench_ctl")
            pub = ctl.create_publisher(JointState, "/arm/joint_velocity_command", nu.reliable_qos())

            def on_js(m):
                if nu.stamp_to_ns(m.header.stamp) % sim.tc_ns == 0:
                    c = JointState()
                    c.header.stamp, c.name, c.velocity = m.header.stamp, sim.names, [0.1] + [0.0] * 6
                    pub.publish(c)

            ctl.create_subscription(JointState, "/joint_states", on_js, nu.reliable_qos())
            # the start-up barrier also waits for a reader of the true end-effector pose (the recorder's role)
            ctl.create_subscription(PoseStamped, "/arm/end_effector_pose", lambda m: None, nu.reliable_qos())
            nodes.append(ctl)
        ex = nu.make_executor()
        for n in nodes:
            ex.add_node(n)
        t_start, steps_start, cpu_start = None, 0, 0.0
        deadline = time.monotonic() + 15 + 20 * seconds
        while not sim.done and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
            if t_start is None and sim.steps > 0:  # time from the first answered tick (after discovery)
                t_start, steps_start, cpu_start = time.perf_counter(), sim.steps, time.process_time()
        if not sim.done:
            raise BenchError(f"sim_node did not reach duration_s in lockstep (controller not answering?): "
                             f"steps {sim.steps}, lockstep timeouts {sim.c['lockstep_timeouts']}")
        steps = sim.steps - steps_start
        # wall steps/s, and CPU microseconds of this process per physics step (robust to a loaded machine)
        return steps / (time.perf_counter() - t_start), 1e6 * (time.process_time() - cpu_start) / steps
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
    ap.add_argument("--one-process-only", action="store_true",
                    help="skip the measurement with the dummy controller in a second process")
    a = ap.parse_args()
    if a.seconds <= 0:
        print("sim_step.py: --seconds must be > 0", file=sys.stderr)
        return 2
    try:
        res = {"sim_seconds": a.seconds, "core_steps_per_cpu_s": bench_core(a.seconds)}
        res["node_one_process_steps_per_s"], res["node_one_process_cpu_us_per_step"] = bench_node(a.seconds, False)
        if not a.one_process_only:
            res["node_two_processes_steps_per_s"], res["node_two_processes_sim_cpu_us_per_step"] = \
                bench_node(a.seconds, True)
    except BenchError as e:
        print(f"sim_step.py: {e}", file=sys.stderr)
        return 1
    if a.json:
        print(json.dumps(res))
    else:
        print(f"core (ArmOnMovingBase.step + builtin motion): {res['core_steps_per_cpu_s']:9.0f} physics steps per CPU s")
        print(f"sim_node lockstep + dummy controller, 1 process:   {res['node_one_process_steps_per_s']:9.0f} steps/s wall, "
              f"{res['node_one_process_cpu_us_per_step']:6.1f} CPU us/step")
        if "node_two_processes_steps_per_s" in res:
            print(f"sim_node lockstep + dummy controller, 2 processes: {res['node_two_processes_steps_per_s']:9.0f} steps/s "
                  f"wall, {res['node_two_processes_sim_cpu_us_per_step']:6.1f} CPU us/step in the sim's process")
        print("(1000 steps/s = real time at physics_dt = 1 ms; wall figures depend on the machine's load)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
