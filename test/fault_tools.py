"""Fault injection for the whole graph: the scenarios of the fault suite (test/test_faults.py, bench/fault_suite.py).

Each ``scenario_*`` function starts the real node executables (or, where the fault is a message, the real nodes
in this process), injects one fault, and returns a dict of what the recording shows. The tests assert on those
dicts; bench/fault_suite.py sums them into its figures. Nothing here judges a node by what it says about itself
alone: safety figures (rest time, command bounds, NaN) come from the recorded messages.

Tools:
  * `Graph`: player, sim, observer and controller as processes in a ROS domain of their own, recorded into an
    mcap by this process; roles can be killed (SIGKILL) and restarted mid-run.
  * `JointStateRelay`: a node that republishes a JointState topic with random drops and wall-clock delays.
  * `write_base_bag`: a base-motion bag written with usv_motion_player.bag_io.BagWriter, optionally with NaN
    samples and stamps that go backwards.
  * `bad_parameter_cases` / `scenario_bad_parameters`: parameter files each node executable must refuse.
"""
from __future__ import annotations

import math
import os
import random
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
import run_experiment as rexp  # noqa: E402  (the one place that knows the install layout and its environment)

rexp.use_workspace_in_this_process()

from usv_arm_common.joint_state_batch import TOPIC as BATCH_TOPIC, batch_samples  # noqa: E402
from usv_arm_common.model import VELOCITY_LIMITS as U_MAX  # noqa: E402  (the controller's default u_max)
# rad/s: every joint slower than this = at rest. Not 0: on a rolling deck the velocity servo (PI, T_i = 1 s) trims
# the deck-induced torque slowly, leaving a few 0.01 rad/s of residual joint motion (5 % of the lowest limit).
REST_VELOCITY = 0.06
# rad/s: once at rest, the deck's residual motion stays below this. The residual swings with the waves (0.01 to
# 0.045 rad/s seen in the open sea): judging rest by the last moment above REST_VELOCITY made the stop time depend
# on the wave phase at the fault (0.2 to 0.74 s for the same stop).
RESIDUAL_VELOCITY = 0.1
CONTROLLER_EXE = {"mpc": "mpc_node", "ik": "ik_node", "dls": "dls_node"}
BAGS = {"open_sea": ROOT / "bags" / "open_sea_ss3", "inner_bay": ROOT / "bags" / "inner_bay_ss1"}
NAMES = [f"joint_{i}" for i in range(1, 8)]


# --------------------------------------------------------------------------------------------------
# The graph as processes
# --------------------------------------------------------------------------------------------------


class Graph:
    """The four nodes as processes (config/*.yaml + per-role overrides), recorded by this process.

    ``overrides``: {role: {param: value}} with roles player, sim, observer, controller. ``extra_nodes``: nodes of
    this process (e.g. a relay) spun with the recorder.
    """

    ROLES = {"player": ("usv_motion_player", "player_node", "usv_motion_player.yaml"),
             "sim": ("gen3_sim", "sim_node", "gen3_sim.yaml"),
             "observer": ("uncertainty_observer", "observer_node", "uncertainty_observer.yaml")}

    def __init__(self, out_dir: Path, domain: int, controller: str = "mpc", bag: Path = BAGS["open_sea"],
                 duration_s: float = 6.0, overrides: dict | None = None, mode: str = "lockstep"):
        self.out = Path(out_dir)
        self.out.mkdir(parents=True, exist_ok=True)
        self.domain = domain
        self.controller = controller
        self.duration_s = duration_s
        self.node_names = {"player": "player_node", "sim": "sim_node", "observer": "observer_node",
                           "controller": CONTROLLER_EXE[controller]}
        # The per-run parameters run_experiment.py gives its nodes (bag, mode, barriers, wiring), then the scenario's.
        run = rexp.Run("fault", Path(bag), controller, duration_s, mode, self.out, domain, "")
        per_node = rexp.run_overrides(run)
        ov = {r: dict(per_node[n]["ros__parameters"]) for r, n in self.node_names.items()}
        for role, vals in (overrides or {}).items():
            ov[role].update(vals)
        self.sim_overrides = ov["sim"]
        self.sim_topics = rexp.recorded_sim_topics(ov["sim"])
        self.params = self.out / "run_params.yaml"
        self.params.write_text(yaml.safe_dump({self.node_names[r]: {"ros__parameters": v} for r, v in ov.items()}))
        self.env = rexp.workspace_env(domain)
        self.group = rexp.ProcessGroup()
        self.context = None
        self.recorder = None
        self.executor = None
        self.extra = []
        self.gate = None
        self.restarts = 0

    def command(self, role: str) -> list[str]:
        if role == "controller":
            pkg, exe, cfg = "arm_mpc_controller", self.node_names["controller"], "arm_mpc_controller.yaml"
        else:
            pkg, exe, cfg = self.ROLES[role]
        return [str(rexp.executable(pkg, exe)), "--ros-args", "--params-file", str(rexp.CONFIG / cfg),
                "--params-file", str(self.params)]

    def start(self, extra_nodes=(), startup_topics=None) -> None:
        import rclpy
        from usv_motion_player.recorder import Recorder

        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=self.domain)
        self.executor = rexp.make_executor_for(self.context)
        self.recorder = Recorder(self.out / "recording", context=self.context,  # as run_experiment.py records
                                 transient_local_topics=rexp.sim_evaluation_topics(self.sim_overrides),
                                 exclude_topics=rexp.recorder_exclusions(self.sim_overrides))
        self.executor.add_node(self.recorder)
        self.gate = rexp.StartGate(self.context)
        self.executor.add_node(self.gate.node)
        for factory in extra_nodes:
            node = factory(self.context)
            self.extra.append(node)
            self.executor.add_node(node)
        for role in ("observer", "player", "controller", "sim"):  # all at once, as run_experiment.py starts them
            self.group.start(role, self.command(role), self.env, self.out / f"{role}.log")
        fault = rexp.wait_for_publishers(self.executor, self.recorder, self.group,
                                         startup_topics or rexp.STARTUP_TOPICS, 120.0)
        if fault is None:
            fault = rexp.open_gate_once_recorded(self.executor, self.recorder, self.group, self.gate,
                                                 self.sim_topics, 120.0)
        if fault:
            raise RuntimeError(fault)

    @property
    def sim_time(self) -> float:
        return self.recorder.sim_time

    def spin_until(self, pred, wall_timeout_s: float) -> bool:
        """Spin the recorder (and extra nodes) until pred() or the wall timeout; False on timeout."""
        deadline = time.monotonic() + wall_timeout_s
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.02)
            if pred():
                return True
        return False

    def alive(self, role: str) -> bool:
        p = self.group.procs.get(role)
        return p is not None and p.poll() is None

    def kill(self, role: str, sig=signal.SIGKILL) -> float:
        """Kill a role's process; returns the sim time at the kill."""
        t = self.sim_time
        p = self.group.procs[role]
        p.send_signal(sig)
        p.wait(10)
        return t

    def restart(self, role: str) -> None:
        self.restarts += 1
        self.group.start(role, self.command(role), self.env, self.out / f"{role}.{self.restarts}.log")

    def run_to_end(self, wall_timeout_s: float) -> bool:
        """Spin until the sim exits (at duration_s); True if it exited 0."""
        self.spin_until(lambda: not self.alive("sim"), wall_timeout_s)
        rexp.drain_recorder(self.executor, self.recorder, self.sim_topics)  # the last messages reach the recorder
        p = self.group.procs.get("sim")
        return p is not None and p.poll() == 0

    def close(self) -> Path:
        import rclpy

        self.group.stop()
        if self.recorder is not None:
            self.recorder.close()
        for n in self.extra:
            n.destroy_node()
        if self.gate is not None:
            self.gate.node.destroy_node()
        if self.context is not None:
            rclpy.try_shutdown(context=self.context)
        return Path(self.recorder.mcap_path) if self.recorder is not None else None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


# --------------------------------------------------------------------------------------------------
# Fault tools
# --------------------------------------------------------------------------------------------------


def make_relay(src: str, dst: str, drop: float, max_delay_s: float, seed: int = 7):
    """Factory of a node republishing JointState ``src`` on ``dst``: drops a fraction ``drop`` of messages and
    delays each other one by a uniform random wall time in [0, max_delay_s] (so messages may also overtake)."""

    def factory(context):
        from rclpy.clock import Clock, ClockType
        from rclpy.node import Node
        from sensor_msgs.msg import JointState
        from usv_arm_common.node_utils import reliable_qos

        class JointStateRelay(Node):
            def __init__(self):
                super().__init__("fault_relay", context=context)
                self.rng = random.Random(seed)
                self.pending: list[tuple[float, object]] = []
                self.received = self.dropped = self.forwarded = self.reordered = 0
                self._last_out = -1
                self.pub = self.create_publisher(JointState, dst, reliable_qos())
                self.create_subscription(JointState, src, self._on_msg, reliable_qos())
                self.create_timer(0.001, self._release, clock=Clock(clock_type=ClockType.STEADY_TIME))

            def _on_msg(self, msg):
                self.received += 1
                if self.rng.random() < drop:
                    self.dropped += 1
                    return
                self.pending.append((time.monotonic() + self.rng.uniform(0.0, max_delay_s), msg))

            def _release(self):
                now = time.monotonic()
                due = sorted((x for x in self.pending if x[0] <= now), key=lambda x: x[0])
                if not due:
                    return
                self.pending = [x for x in self.pending if x[0] > now]
                for _, m in due:
                    ns = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
                    self.reordered += ns < self._last_out
                    self._last_out = max(self._last_out, ns)
                    self.pub.publish(m)
                    self.forwarded += 1

        return JointStateRelay()

    return factory


def write_base_bag(path: Path, duration_s: float = 4.0, rate: float = 100.0, nan_at=(), backwards_at=(),
                   seed: int = 5) -> Path:
    """A PoseStamped + TwistStamped + AccelStamped base-motion bag of the open sea, with NaN positions at the
    indices ``nan_at`` and stamps going back at ``backwards_at`` (usv_motion_player's own test bag builder)."""
    pkg_tests = str(Path(__file__).resolve().parents[1] / "src" / "usv_motion_player" / "test")
    if pkg_tests not in sys.path:
        sys.path.insert(0, pkg_tests)
    from helpers import truth, write_pose_bag

    write_pose_bag(path, truth(duration_s, rate, seed), rate, nan_at=nan_at, backwards_at=backwards_at)
    return path


# --------------------------------------------------------------------------------------------------
# Reading a recording
# --------------------------------------------------------------------------------------------------


def _ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _by_name(idx: dict, vals) -> list:
    """A message's values in NAMES order (idx: name -> index in vals); NaN where a joint or its value is missing."""
    return [vals[idx[n]] if n in idx and idx[n] < len(vals) else math.nan for n in NAMES]


class Recording:
    """The messages of one run's mcap that the fault checks need, decoded once."""

    FLOAT_TOPICS = ("/joint_states", BATCH_TOPIC, "/arm/joint_velocity_command", "/uncertainty_observer/time_constants",
                    "/arm/end_effector_pose", "/arm/reference_pose", "/usv/pose", "/usv/twist", "/usv/accel")

    def __init__(self, path):
        from usv_motion_player.bag_io import BagReader

        self.path = Path(path)
        self.msgs: dict[str, list] = {}
        self.log_ns: dict[str, list] = {}  # the recorder's sim time when each message arrived
        reader = BagReader(self.path)
        wanted = [t for t in (*self.FLOAT_TOPICS, "/diagnostics") if t in reader.topics]
        for topic, msg, t in reader.messages(wanted):
            self.msgs.setdefault(topic, []).append(msg)
            self.log_ns.setdefault(topic, []).append(t)

    def joint(self, topic: str, field: str):
        """(t [s], (N, 7)) of a JointState topic's field, by joint name, in arrival order. /joint_states: from the
        sim's batches if the recording holds those instead."""
        if topic == "/joint_states" and topic not in self.msgs and BATCH_TOPIC in self.msgs:
            return self._batched(field)
        ts, rows = [], []
        for m in self.msgs.get(topic, []):
            idx = {n: i for i, n in enumerate(m.name)}
            vals = getattr(m, field)
            ts.append(_ns(m.header.stamp) / 1e9)
            rows.append(_by_name(idx, vals))
        return np.array(ts), np.array(rows, dtype=float).reshape(-1, 7)

    def _batched(self, field: str):
        ts, rows = [], []
        k = {"position": 1, "velocity": 2, "effort": 3}[field]
        for m in self.msgs[BATCH_TOPIC]:
            idx = {n: i for i, n in enumerate(m.joint_names)}
            for sample in batch_samples(m):
                ts.append(sample[0] / 1e9)
                rows.append(_by_name(idx, sample[k]))
        return np.array(ts), np.array(rows, dtype=float).reshape(-1, 7)

    def commands(self):
        return self.joint("/arm/joint_velocity_command", "velocity")

    def diags(self, node: str) -> list[tuple[float, int, str, dict]]:
        """(stamp [s], level, message, values) of one node's statuses."""
        out = []
        for m in self.msgs.get("/diagnostics", []):
            for st in m.status:
                if st.name == node:
                    lvl = st.level[0] if isinstance(st.level, (bytes, bytearray)) else int(st.level)
                    out.append((_ns(m.header.stamp) / 1e9, lvl, st.message, {kv.key: kv.value for kv in st.values}))
        return out

    def nan_published(self) -> int:
        """Messages on the graph's numeric topics holding a NaN or inf."""
        bad = 0
        for topic in self.FLOAT_TOPICS:
            for m in self.msgs.get(topic, []):
                if topic.startswith("/usv/") or topic.startswith("/arm/e") or topic.startswith("/arm/r"):
                    vals = _floats(m)
                elif topic == BATCH_TOPIC:
                    vals = [x for _ns_, q, v, e in batch_samples(m) for x in (*q, *v, *e)]
                else:
                    vals = list(m.position) + list(m.velocity) + list(m.effort)
                bad += not all(math.isfinite(x) for x in vals)
        return bad

    def commands_out_of_bounds(self, u_max=U_MAX) -> int:
        _, u = self.commands()
        if u.size == 0:
            return 0
        return int(np.sum(np.any(~np.isfinite(u) | (np.abs(u) > np.asarray(u_max) + 1e-9), axis=1)))


def _floats(m) -> list[float]:
    from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped

    if isinstance(m, PoseStamped):
        p, o = m.pose.position, m.pose.orientation
        return [p.x, p.y, p.z, o.x, o.y, o.z, o.w]
    v = m.twist if isinstance(m, TwistStamped) else m.accel if isinstance(m, AccelStamped) else None
    return [v.linear.x, v.linear.y, v.linear.z, v.angular.x, v.angular.y, v.angular.z] if v is not None else []


def rest_time_after(rec: Recording, t_loss: float) -> float | None:
    """Sim seconds from t_loss until the arm is at rest: all joints slower than REST_VELOCITY, and after that
    never faster than RESIDUAL_VELOCITY (the deck's residual motion under a zero command stays below it; a
    resumed motion does not). None if that never happens in the recording."""
    t, qd = rec.joint("/joint_states", "velocity")
    order = np.argsort(t, kind="stable")
    t, qd = t[order], qd[order]
    after = t > t_loss
    if not after.any():
        return None
    speed = np.max(np.abs(qd[after]), axis=1)
    ta = t[after]
    slow = np.flatnonzero(speed < REST_VELOCITY)
    if not slow.size or np.any(speed[slow[0]:] >= RESIDUAL_VELOCITY):
        return None
    return float(ta[slow[0]] - t_loss)


def _diag_num(entry, key, default=0.0) -> float:
    try:
        return float(entry[3].get(key, default))
    except ValueError:
        return default


def _common(rec: Recording) -> dict:
    return {"nan_published": rec.nan_published(), "commands_out_of_bounds": rec.commands_out_of_bounds()}


def _children_of(pid: int) -> dict[int, str]:
    out = {}
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            stat = (Path("/proc") / d / "stat").read_text()
            ppid = int(stat.rsplit(")", 1)[1].split()[1])
            if ppid == pid:
                out[int(d)] = (Path("/proc") / d / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except (OSError, ValueError, IndexError):
            continue
    return out


# --------------------------------------------------------------------------------------------------
# Scenarios
# --------------------------------------------------------------------------------------------------


def scenario_controller_killed(out: Path, domain: int, kill_at_sim_s: float = 1.0, duration_s: float = 10.0) -> dict:
    """run_experiment.py as the user runs it; SIGKILL its controller process once the sim passed kill_at_sim_s.

    The kill follows the progress lines (one per 2 s of wall time): duration_s must leave the run time to reach
    the kill at its real-time factor (about 2 here; a 4 s run once ended before the kill). The world is the ideal
    one with the sim's lockstep input timeout at 1 s instead of 5 s, a world file of the user's as the README
    describes: the sim then goes on without the dead controller's commands sooner."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    world = out / "ideal_1s_input_timeout.yaml"
    world.write_text(yaml.safe_dump({"base": "ideal", "description": "ideal, the sim's lockstep input timeout 1 s",
                                     "nodes": {"sim_node": {"lockstep_input_timeout_s": 1.0}}}))
    cmd = [sys.executable, str(ROOT / "run_experiment.py"), "--scenario", "open_sea", "--controller", "mpc",
           "--world", str(world), "--duration", str(duration_s), "--warmup", "0.5", "--out", str(out),
           "--domain-base", str(domain)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines: list[str] = []
    err_chunks: list[str] = []
    # Both pipes drained by threads (communicate() would read stdout under the progress reader's feet).
    reader = threading.Thread(target=lambda: lines.extend(iter(proc.stdout.readline, "")), daemon=True)
    err_reader = threading.Thread(target=lambda: err_chunks.extend(iter(proc.stderr.readline, "")), daemon=True)
    reader.start()
    err_reader.start()
    killed_at = None
    try:
        deadline = time.monotonic() + 150
        while time.monotonic() < deadline and proc.poll() is None and killed_at is None:
            time.sleep(0.1)
            sims = [float(m.group(1)) for ln in list(lines) if (m := re.search(r"sim\s+([\d.]+) /", ln))]
            if sims and sims[-1] >= kill_at_sim_s:
                for pid, cmdline in _children_of(proc.pid).items():
                    if "mpc_node" in cmdline:
                        os.kill(pid, signal.SIGKILL)
                        killed_at = sims[-1]
        proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    reader.join(2)
    err_reader.join(2)
    err = "".join(err_chunks)
    err_lines = [ln for ln in err.splitlines() if ln.strip()]
    mcaps = sorted((out / "open_sea_mpc" / "recording").glob("*.mcap"))
    res = {"scenario": "controller_killed", "fault_injected": killed_at is not None, "exit_code": proc.returncode,
           "stderr": err_lines, "recording_kept": bool(mcaps)}
    if not mcaps:
        return {**res, "survived": False}
    rec = Recording(mcaps[0])
    t_cmd, _ = rec.commands()
    t_loss = float(t_cmd.max()) if t_cmd.size else 0.0
    rest = rest_time_after(rec, t_loss)
    t_js, _ = rec.joint("/joint_states", "velocity")
    sim_diag = rec.diags("sim_node")
    res.update(_common(rec), last_command_s=t_loss, recorded_until_s=float(t_js.max()) if t_js.size else 0.0,
               controller_loss_to_rest_s=rest,
               sim_reported_command_timeout=any(d[3].get("command_timeout_active") == "True" for d in sim_diag))
    res["survived"] = bool(rest is not None and rest <= 0.5 and res["nan_published"] == 0
                           and res["commands_out_of_bounds"] == 0)
    return res


def make_probe(topic: str, newest: list):
    """Factory of a node that keeps the newest header stamp [s] heard on a JointState topic in newest[0]."""

    def factory(context):
        from rclpy.node import Node
        from sensor_msgs.msg import JointState
        from usv_arm_common.node_utils import reliable_qos

        node = Node("fault_probe", context=context)
        node.create_subscription(JointState, topic, lambda m: newest.__setitem__(0, max(newest[0], _ns(
            m.header.stamp) / 1e9)), reliable_qos())
        return node

    return factory


def scenario_observer_restarted(out: Path, domain: int, after_resume_s: float = 8.0) -> dict:
    """Kill the observer at 2 s of sim time, restart it once the MPC flagged stale T_m; the MPC goes on.

    The run lasts until after_resume_s of sim time after the new observer's first T_m (however long its start-up
    took), so the recovery is always in the recording. Why 8 s (it was 2): in one clean-clone CI run the restarted
    observer's T_m lagged their stamps by 40-50 ms (its command timeout) for the 2 s the run had left, having
    logged a missing command, while the recorder heard it at once: most likely the controller and the new
    observer had not matched yet (Fast DDS repeats its discovery announcements every 3 s of wall time), so the new
    observer heard no commands. Not confirmed; with 8 s it passed 6 runs in 6, three of them beside a CPU hog."""
    duration_s = 60.0
    newest_tm = [-1.0]
    g = Graph(out, domain, "mpc", duration_s=duration_s,
              overrides={"controller": {"lockstep_input_timeout_s": 1.0, "diagnostics_period_s": 0.25}})
    try:
        g.start(extra_nodes=[make_probe("/uncertainty_observer/time_constants", newest_tm)])
        g.spin_until(lambda: g.sim_time >= 2.0, 90)
        t_kill = g.kill("observer")
        g.spin_until(lambda: g.sim_time >= t_kill + 1.0 or not g.alive("sim"), 30)
        t_restart = g.sim_time
        g.restart("observer")
        g.spin_until(lambda: newest_tm[0] > t_restart or not g.alive("sim"), 90)
        t_end = g.sim_time + after_resume_s
        g.spin_until(lambda: g.sim_time >= t_end or not g.alive("sim"), 60)
        g.spin_until(lambda: False, 0.5)
        sim_ok = g.alive("sim") and g.sim_time >= t_end
        duration_s = g.sim_time
        alive = {r: g.alive(r) for r in ("controller", "observer", "player")}
    finally:
        path = g.close()
    rec = Recording(path)
    t_tm, _ = rec.joint("/uncertainty_observer/time_constants", "position")
    t_cmd, u = rec.commands()
    ticks = np.round(np.unique(t_cmd) / 0.01).astype(int)
    # The new observer is back when it publishes T_m for the current tick. Right after its start-up it works
    # through a backlog of joint states, and its T_m for ticks the MPC already answered arrive too late to use:
    # it is back once a T_m arrives within two control periods of its stamp.
    arrival = np.array(rec.log_ns.get("/uncertainty_observer/time_constants", []), dtype=float) / 1e9
    timely = (t_tm > t_restart) & (arrival - t_tm <= 0.02 + 1e-9)
    resumed_at = float(t_tm[timely].min()) if timely.any() else None
    ctl = rec.diags("mpc_node")
    stale = [(d[0], _diag_num(d, "T_m_stale_ticks"), d[1]) for d in ctl]
    flagged = any(s > 0 and lvl >= 1 for _, s, lvl in stale)
    # Recovered: no T_m-stale tick is added once the observer publishes again (0.5 s margin for diagnostics lag).
    later = [s for t, s, _ in stale if resumed_at is not None and t >= resumed_at + 0.5]
    recovered = bool(later and later[-1] == later[0] and t_tm.max() >= duration_s - 0.5)
    halted = [d for d in ctl if _diag_num(d, "halt_code") != 0]
    res = {"scenario": "observer_restarted", "fault_injected": True, "killed_at_s": t_kill,
           "restarted_at_s": t_restart, "T_m_resumed_at_s": resumed_at, "sim_finished": sim_ok, "alive": alive,
           "commands_every_tick": bool(ticks.size and np.all(np.diff(ticks) == 1) and ticks[-1] >= duration_s / 0.01 - 20),
           "T_m_stale_flagged": flagged, "recovered": recovered, "halted_diagnostics": len(halted),
           "T_m_stale_ticks": stale[-1][1] if stale else None, **_common(rec)}
    res["survived"] = bool(sim_ok and all(alive.values()) and res["commands_every_tick"] and flagged and recovered
                           and not halted and res["nan_published"] == 0 and res["commands_out_of_bounds"] == 0)
    return res


def scenario_player_stopped(out: Path, domain: int, duration_s: float = 5.0) -> dict:
    """Kill the player at 2 s: the sim holds the base (flagged stale), the controller halts with a reason."""
    g = Graph(out, domain, "mpc", duration_s=duration_s,
              overrides={"controller": {"lockstep_input_timeout_s": 0.5, "diagnostics_period_s": 0.25},
                         "sim": {"lockstep_input_timeout_s": 0.5, "diagnostics_period_s": 0.25}})
    try:
        g.start()
        g.spin_until(lambda: g.sim_time >= 2.0, 90)
        t_kill = g.kill("player")
        sim_ok = g.run_to_end(90)
        alive = {r: g.alive(r) for r in ("controller", "observer")}
    finally:
        path = g.close()
    rec = Recording(path)
    t_base = [_ns(m.header.stamp) / 1e9 for m in rec.msgs.get("/usv/pose", [])]
    t_last_base = max(t_base) if t_base else 0.0
    sim = rec.diags("sim_node")
    ctl = rec.diags("mpc_node")
    stale_flag = any(d[3].get("stale_base") == "True" and d[1] >= 1 and "stale" in d[2] for d in sim)
    halt_reasons = sorted({d[3].get("halt_reason") for d in ctl if _diag_num(d, "halt_code") != 0})
    t_cmd, u = rec.commands()
    late = t_cmd > t_last_base + 0.5  # base_timeout_s (0.2) + margin
    zero_after = bool(late.any()) and float(np.max(np.abs(u[late]))) == 0.0
    rest = rest_time_after(rec, t_last_base)
    t_js, _ = rec.joint("/joint_states", "velocity")
    res = {"scenario": "player_stopped", "fault_injected": True, "killed_at_s": t_kill, "last_base_s": t_last_base,
           "sim_finished": sim_ok, "alive": alive, "sim_flagged_stale_base": stale_flag,
           "controller_halt_reasons": halt_reasons, "zero_command_after_stale": zero_after,
           "rest_after_base_loss_s": rest, "recorded_until_s": float(t_js.max()) if t_js.size else 0.0,
           **_common(rec)}
    res["survived"] = bool(sim_ok and all(alive.values()) and stale_flag and "base_motion_stale" in halt_reasons
                           and zero_after and rest is not None and res["nan_published"] == 0
                           and res["commands_out_of_bounds"] == 0)
    return res


def scenario_lossy_joint_states(out: Path, domain: int, duration_s: float = 3.0, drop: float = 0.10,
                                t_c: float = 0.01) -> dict:
    """The sim publishes on /sim/joint_states; a relay drops 10 % and delays the rest by up to 2 t_c (wall).

    The controller reads the lossy full-rate /joint_states too (no control-rate copy), so both the observer and
    the controller see the loss."""
    relay = make_relay("/sim/joint_states", "/joint_states", drop, 2 * t_c)
    g = Graph(out, domain, "mpc", duration_s=duration_s,
              overrides={"sim": {"joint_states_topic": "/sim/joint_states", "lockstep_resend_s": 0.05,
                                 "lockstep_min_subscribers": 1, "control_joint_states_topic": "",
                                 "joint_state_batch_topic": ""},
                         # the observer reads the lossy samples one by one, not the sim's batch
                         "observer": {"joint_state_batch_topic": ""},
                         "controller": {"joint_states_topic": "/joint_states"}})
    try:
        g.start(extra_nodes=[relay])
        sim_ok = g.run_to_end(120)
        alive = {r: g.alive(r) for r in ("controller", "observer", "player")}
        r = g.extra[0]
        relay_counts = {"received": r.received, "dropped": r.dropped, "forwarded": r.forwarded,
                        "reordered": r.reordered}
    finally:
        path = g.close()
    rec = Recording(path)
    from experiment.metrics import read_recording, summarise

    m = summarise(read_recording(path), 0.5)
    sim = rec.diags("sim_node")
    obs = rec.diags("observer_node")
    ctl = rec.diags("mpc_node")
    reported = {"sim_resends": _diag_num(sim[-1], "resends") if sim else None,
                "sim_lockstep_timeouts": _diag_num(sim[-1], "lockstep_timeouts") if sim else None,
                "observer_time_backwards": _diag_num(obs[-1], "time_backwards") if obs else None,
                "observer_stale_commands": _diag_num(obs[-1], "stale_commands") if obs else None,
                "controller_ticks": _diag_num(ctl[-1], "ticks") if ctl else None,
                "controller_resent_commands": _diag_num(ctl[-1], "resent_commands") if ctl else None}
    res = {"scenario": "lossy_joint_states", "fault_injected": True, "sim_finished": sim_ok, "alive": alive,
           "relay": relay_counts, "reported": reported,
           "mean_position_error_cm": m["mean_position_error_cm"], "max_position_error_cm": m["max_position_error_cm"],
           "mean_attitude_error_deg": m["mean_attitude_error_deg"], **_common(rec)}
    res["survived"] = bool(sim_ok and all(alive.values()) and res["nan_published"] == 0
                           and res["commands_out_of_bounds"] == 0 and math.isfinite(m["max_position_error_cm"]))
    return res


def scenario_faulty_looping_bag(out: Path, domain: int, duration_s: float = 6.0) -> dict:
    """A 4 s bag with NaN samples and stamps going backwards, replayed in a loop for 6 s of sim time."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    bag = write_base_bag(out / "faulty_bag", 4.0, nan_at=(50, 51, 220), backwards_at=(120, 300))
    g = Graph(out / "run", domain, "mpc", bag=bag, duration_s=duration_s, overrides={"player": {"loop": True}})
    try:
        g.start()
        sim_ok = g.run_to_end(120)
        alive = {r: g.alive(r) for r in ("controller", "observer", "player")}
    finally:
        path = g.close()
    rec = Recording(path)
    stamps = np.array([_ns(m.header.stamp) for m in rec.msgs.get("/usv/pose", [])])
    gaps = np.diff(stamps) / 1e9 if stamps.size > 1 else np.array([])
    player = rec.diags("player_node")
    sim = rec.diags("sim_node")
    last_p = player[-1][3] if player else {}
    res = {"scenario": "faulty_looping_bag", "fault_injected": True, "sim_finished": sim_ok, "alive": alive,
           "player_loops": int(_diag_num(player[-1], "loops")) if player else 0,
           "player_skipped_reasons": last_p.get("skipped_reasons"),
           "player_samples_skipped": int(_diag_num(player[-1], "samples_skipped")) if player else 0,
           "base_stamps_increasing": bool(gaps.size and np.all(gaps > 0)),
           "max_base_gap_s": float(gaps.max()) if gaps.size else None,
           "sim_stale_base_steps": int(_diag_num(sim[-1], "stale_base_steps")) if sim else None,
           "sim_base_samples_skipped": int(_diag_num(sim[-1], "base_samples_skipped")) if sim else None,
           **_common(rec)}
    res["survived"] = bool(sim_ok and all(alive.values()) and res["player_loops"] >= 1
                           and res["player_samples_skipped"] >= 5 and res["base_stamps_increasing"]
                           and res["sim_stale_base_steps"] == 0 and res["nan_published"] == 0
                           and res["commands_out_of_bounds"] == 0)
    return res


def scenario_clock_backwards(domain: int) -> dict:
    """The lockstep player hears /clock 0.5, 1.0, then 0.3 (backwards), then 1.5 (in this process)."""
    import rclpy
    from geometry_msgs.msg import PoseStamped
    from rosgraph_msgs.msg import Clock
    from usv_arm_common.node_utils import ns_to_stamp, reliable_qos
    from usv_motion_player.player_node import PlayerNode

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    try:
        ex = rexp.make_executor_for(ctx)
        player = PlayerNode(context=ctx, bag_path=str(BAGS["inner_bay"]), mode="lockstep", passthrough=False)
        probe = rclpy.create_node("clock_probe", context=ctx)
        stamps: list[int] = []
        probe.create_subscription(PoseStamped, "/usv/pose", lambda m: stamps.append(_ns(m.header.stamp)),
                                  reliable_qos())
        clock = probe.create_publisher(Clock, "/clock", reliable_qos())
        ex.add_node(player)
        ex.add_node(probe)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and (clock.get_subscription_count() < 1
                                               or player.relay[0].get_subscription_count() < 1):
            ex.spin_once(timeout_sec=0.05)
        counts = []
        for t in (0.5, 1.0, 0.3, 1.5):
            clock.publish(Clock(clock=ns_to_stamp(int(t * 1e9))))
            end = time.monotonic() + 0.5
            while time.monotonic() < end:
                ex.spin_once(timeout_sec=0.02)
            counts.append(len(stamps))
        alive = rclpy.ok(context=ctx)
        player.destroy_node()
        probe.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
    s = np.array(stamps)
    res = {"scenario": "clock_backwards", "fault_injected": True, "published_after_each_clock": counts,
           "stamps_increasing": bool(s.size > 1 and np.all(np.diff(s) > 0)),
           "newest_stamp_s": float(s.max()) / 1e9 if s.size else None, "nan_published": 0,
           "commands_out_of_bounds": 0}
    res["survived"] = bool(alive and res["stamps_increasing"] and counts[0] > 0 and counts[2] == counts[1]
                           and counts[3] > counts[2] and res["newest_stamp_s"] <= 1.5 + 0.05 + 1e-9)
    return res


def scenario_rough_sea(out: Path, domain: int, duration_s: float = 5.0) -> dict:
    """Far beyond sea state 3 (Hs 2.5 m, Tp 8 s): the MPC saturates; bounds hold, nothing diverges."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    bag_dir = out / "bags"
    env = rexp.workspace_env(domain)
    mk = subprocess.run([str(rexp.executable("usv_motion_player", "make_bags")), "--scenario", "open_sea_ss3",
                         "--Hs", "2.5", "--Tp", "8", "--duration", str(duration_s + 5.0), "--out", str(bag_dir)],
                        env=env, capture_output=True, text=True, timeout=120)
    if mk.returncode != 0:
        raise RuntimeError(f"make_bags failed: {mk.stderr.strip()[-300:]}")
    bag = bag_dir / "open_sea_ss3"
    res_run = subprocess.run([sys.executable, str(ROOT / "run_experiment.py"), "--bag", str(bag), "--controller",
                              "mpc", "--world", "ideal", "--duration", str(duration_s), "--warmup", "1", "--quiet", "--out",
                              str(out / "exp"), "--domain-base", str(domain)],
                             capture_output=True, text=True, timeout=240)
    import json

    summary = out / "exp" / "summary.json"
    row = json.loads(summary.read_text())[0] if summary.is_file() else {}
    mcaps = sorted((out / "exp").glob("*_mpc/recording/*.mcap"))
    rec = Recording(mcaps[0]) if mcaps else None
    sim = rec.diags("sim_node") if rec else []
    ctl = rec.diags("mpc_node") if rec else []
    res = {"scenario": "rough_sea", "fault_injected": True, "exit_code": res_run.returncode,
           "stderr_tail": res_run.stderr.strip().splitlines()[-3:],
           "saturated_command_pct": row.get("saturated_command_pct"),
           "max_position_error_cm": row.get("max_position_error_cm"),
           "max_attitude_error_deg": row.get("max_attitude_error_deg"),
           "controller_saturated_ticks": _diag_num(ctl[-1], "saturated_ticks") if ctl else None,
           "sim_velocity_limit_steps": _diag_num(sim[-1], "velocity_limit_steps") if sim else None,
           **(_common(rec) if rec else {"nan_published": None, "commands_out_of_bounds": None})}
    res["survived"] = bool(res_run.returncode == 0 and rec is not None and res["nan_published"] == 0
                           and res["commands_out_of_bounds"] == 0 and (res["saturated_command_pct"] or 0) > 0
                           and (res["controller_saturated_ticks"] or 0) > 0
                           and res["max_position_error_cm"] is not None and res["max_position_error_cm"] < 100.0)
    return res


# --------------------------------------------------------------------------------------------------
# Bad parameter files
# --------------------------------------------------------------------------------------------------

EXECUTABLES = {"sim_node": "gen3_sim", "player_node": "usv_motion_player", "observer_node": "uncertainty_observer",
               "mpc_node": "arm_mpc_controller", "ik_node": "arm_mpc_controller", "dls_node": "arm_mpc_controller"}


def bad_parameter_cases() -> list[tuple[str, str, dict, str, str]]:
    """(case, executable, ros__parameters, key the error must name, phrase of the expected value)."""
    return [
        ("wrong_type", "mpc_node", {"N_p": "twenty"}, "N_p", "an integer"),
        ("unknown_key", "mpc_node", {"horizon": 20}, "horizon", "this node knows"),
        ("negative_time_constant", "mpc_node", {"T_m_nominal": [-0.05] * 7}, "T_m_nominal", "> 0"),
        ("negative_horizon", "mpc_node", {"N_p": -5}, "N_p", "an integer >= 1"),
        ("N_c_above_N_p", "mpc_node", {"N_p": 10, "N_c": 30}, "N_c", "<= N_p"),
        ("wrong_type", "ik_node", {"ik_gain_pos": "fast"}, "ik_gain_pos", "a number"),
        ("unknown_key", "dls_node", {"dls_lambda": 0.1}, "dls_lambda", "this node knows"),
        ("wrong_type", "sim_node", {"physics_dt": [0.001]}, "physics_dt", "a number"),
        ("unknown_key", "sim_node", {"command_timeout": 0.1}, "command_timeout", "this node knows"),
        ("negative_time_constant", "sim_node", {"T_m": [-0.05] * 7}, "T_m", "> 0"),
        ("unknown_key", "observer_node", {"T_nominal": 0.05}, "T_nominal", "this node knows"),
        ("negative_time_constant", "observer_node", {"T_m_nominal": -0.05}, "T_m_nominal", "> 0"),
        ("wrong_type", "player_node", {"loop": "yes"}, "loop", "a boolean"),
        ("negative_time", "player_node", {"start_offset_s": -1.0}, "start_offset_s", ">= 0"),
    ]


def scenario_bad_parameters(out: Path, domain: int, parallel: int = 4) -> dict:
    """Start every executable with each bad file: exit 2, one stderr line naming file, key and expectation."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    env = rexp.workspace_env(domain)
    cases = bad_parameter_cases()
    results = []
    running: list[tuple] = []

    def finish(item):
        (case, exe, _vals, key, phrase), path, proc = item
        try:
            _, err = proc.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            proc.kill()
            _, err = proc.communicate()
        lines = [ln for ln in err.splitlines() if ln.strip()]
        ok = (proc.returncode == 2 and len(lines) == 1 and str(path) in lines[0] and f"'{key}'" in lines[0]
              and phrase in lines[0] and "Traceback" not in err)
        results.append({"case": case, "executable": exe, "exit_code": proc.returncode, "stderr": lines[-3:],
                        "rejected_cleanly": ok})

    for i, (case, exe, vals, key, phrase) in enumerate(cases):
        path = out / f"{i:02d}_{exe}_{case}.yaml"
        path.write_text(yaml.safe_dump({exe: {"ros__parameters": vals}}))
        args = [str(rexp.executable(EXECUTABLES[exe], exe)), "--ros-args", "--params-file", str(path)]
        if exe == "player_node":
            args += ["-p", f"bag_path:={BAGS['inner_bay']}"]
        proc = subprocess.Popen(args, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        running.append(((case, exe, vals, key, phrase), path, proc))
        if len(running) >= parallel:
            finish(running.pop(0))
    while running:
        finish(running.pop(0))
    return {"scenario": "bad_parameters", "cases": results, "bad_inputs_tried": len(results),
            "bad_inputs_rejected_cleanly": sum(r["rejected_cleanly"] for r in results)}
