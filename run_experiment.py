#!/usr/bin/env python3
"""The experiment: the paper's comparison (Section III) through the real ROS 2 nodes.

For each scenario (bag) and controller it starts player, gen3_sim, observer and controller — as separate processes
from their installed executables (default) or as nodes of this process under one executor (--in-process) — each
run in a ROS domain of its own, with parameters from config/*.yaml; records the run's topics into an mcap; then
computes every figure from the recording (experiment.metrics, experiment.report, experiment.plots) and writes summary.json, summary.md,
fig3_attitude.png and fig4_position.png.

This file is wiring only: options, processes, progress. Physics, control and metrics live in the packages.
"""
from __future__ import annotations

import argparse
import ctypes
import json
import math
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from experiment import placement

ROOT = Path(__file__).resolve().parent
INSTALL = ROOT / "install"
CONFIG = ROOT / "config"
SCENARIOS = {"inner_bay": ROOT / "bags" / "inner_bay_ss1", "open_sea": ROOT / "bags" / "open_sea_ss3"}
CONTROLLERS = ["ik", "dls", "mpc", "mpc_fixed_tm", "mpc_true_tm", "oracle"]
# `--controller all`: the paper's pair, the strong baseline, the observer's value (mpc_fixed_tm without it,
# mpc_true_tm with a perfect one: not realisable) and the bound that perfect preview gives (oracle, not realisable)
ALL_CONTROLLERS = ["ik", "dls", "mpc", "mpc_fixed_tm", "mpc_true_tm", "oracle"]
# Bundled bag directory name -> make_bags scenario (its seed is make_bags' --seed 1 plus the scenario's offset)
BAG_SCENARIO = {"inner_bay": "inner_bay_ss1", "open_sea": "open_sea_ss3"}
# What a real vessel does and the bundled bags do not (make_bags.MANOEUVRES): each bundled sea state under a
# manoeuvre, generated on first use into <out>/bags/seed<N>/ from the same waves as the bundled bag of that seed
# (seed 1: the bundled bag's own), so a turn and the straight course are compared on the same sea.
MANOEUVRE_NAMES = ("straight", "turn", "zigzag", "wander", "transit", "list")
GENERATED = {f"{s}_{m}": f"{BAG_SCENARIO[s]}_{m}" for s in BAG_SCENARIO for m in MANOEUVRE_NAMES}
# controller kind -> package executable. mpc_fixed_tm, mpc_true_tm and oracle are the MPC node with another law.
MPC_CONTROLLERS = ("mpc", "mpc_fixed_tm", "mpc_true_tm", "oracle")
# The metrics' warm-up: the first 20 s of a run, while the slow frame (usv_arm_common.slow_frame) learns the
# vessel's mean from its first wave periods and moves with them (5-10 s: errors 2-3x those after 20 s, bench
# figures in docs/design.md §The frame the plate is held in).
DEFAULT_WARMUP_S = 20.0
CONTROLLER_EXE = {"ik": "ik_node", "dls": "dls_node", "mpc": "mpc_node", "mpc_fixed_tm": "mpc_node",
                  "mpc_true_tm": "mpc_node", "oracle": "mpc_node"}
NODES = {  # role -> (package, executable, node name, config file)
    "player": ("usv_motion_player", "player_node", "player_node", "usv_motion_player.yaml"),
    "estimator": ("usv_motion_player", "usv_state_estimator", "usv_state_estimator", "usv_motion_player.yaml"),
    "sim": ("gen3_sim", "sim_node", "sim_node", "gen3_sim.yaml"),
    "observer": ("uncertainty_observer", "observer_node", "observer_node", "uncertainty_observer.yaml"),
}


class ExperimentError(RuntimeError):
    """A problem the user can act on: printed as one line, exit code 1."""


class SchedulerError(RuntimeError):
    """The Dask scheduler given cannot be reached: one line, exit code 2 (a bad option, like a bad world)."""


# --------------------------------------------------------------------------------------------------
# Workspace
# --------------------------------------------------------------------------------------------------


FASTDDS_PROFILE_ENV = "FASTRTPS_DEFAULT_PROFILES_FILE"  # the name Fast DDS 2.x (ROS 2 Jazzy) reads
FASTDDS_PROFILE = CONFIG / "fastdds.xml"


def workspace_env(domain_id: int | None = None) -> dict[str, str]:
    """The environment of `source install/setup.bash`, computed (so no shell is needed), plus DDS isolation."""
    if not INSTALL.is_dir():
        raise ExperimentError(f"{INSTALL} does not exist: run `make setup` first")
    env = dict(os.environ)
    pkgs = sorted(p for p in INSTALL.iterdir() if (p / "share" / p.name / "package.xml").is_file())
    py = f"python{sys.version_info.major}.{sys.version_info.minor}"
    env["PYTHONPATH"] = os.pathsep.join(
        [str(p / "lib" / py / "site-packages") for p in pkgs] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else [])
    )
    env["AMENT_PREFIX_PATH"] = os.pathsep.join(
        [str(p) for p in pkgs] + ([env["AMENT_PREFIX_PATH"]] if env.get("AMENT_PREFIX_PATH") else [])
    )
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.setdefault(FASTDDS_PROFILE_ENV, str(FASTDDS_PROFILE))  # 50 ms reliability heartbeats (the file says why)
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(domain_id)
    env["PYTHONUNBUFFERED"] = "1"
    return env


def use_workspace_in_this_process() -> None:
    """Import the installed packages here (for --in-process and for the evaluation)."""
    env = workspace_env()
    for p in reversed(env["PYTHONPATH"].split(os.pathsep)):
        if p and p not in sys.path:
            sys.path.insert(0, p)
    os.environ["AMENT_PREFIX_PATH"] = env["AMENT_PREFIX_PATH"]
    os.environ.setdefault(FASTDDS_PROFILE_ENV, env[FASTDDS_PROFILE_ENV])  # read when the first participant is made


def executable(package: str, exe: str) -> Path:
    path = INSTALL / package / "lib" / package / exe
    if not path.is_file():
        raise ExperimentError(f"{path} not found: run `make setup` to build the workspace")
    return path


# --------------------------------------------------------------------------------------------------
# One run
# --------------------------------------------------------------------------------------------------


@dataclass
class Run:
    scenario: str
    bag: Path
    controller: str
    duration_s: float
    mode: str
    out_dir: Path
    domain_id: int
    base_topic: str
    seed: int = 1  # make_bags seed of the bag (1 = the bundled one)
    world: str = "ideal"  # config/worlds/<world>.yaml, or a path
    prefix: str = ""  # put before the name (the world's, when a campaign runs several)
    command_interface: str = "joint_velocity"  # what the controller drives the (simulated) arm through
    placement: str = "shared"  # real time: where the processes run (experiment.placement)

    @property
    def name(self) -> str:
        return self.prefix + f"{self.scenario}_{self.controller}" + ("" if self.seed == 1 else f"_seed{self.seed}")

    @property
    def world_def(self):
        return world_of(self.world)

    @property
    def controller_node(self) -> str:
        return CONTROLLER_EXE[self.controller]


def sim_config(overrides: dict | None = None) -> dict:
    """config/gen3_sim.yaml's sim_node parameters (what the orchestrator needs to know of the sim), with any
    parameter overrides of the sim on top."""
    import yaml

    from gen3_sim.params import PARAMS
    from usv_arm_common.node_utils import defaults

    return {**defaults(PARAMS), **yaml.safe_load((CONFIG / "gen3_sim.yaml").read_text())["sim_node"]["ros__parameters"],
            **(overrides or {})}


def sim_control_joint_states_topic() -> str:
    """The sim's control-rate joint-state topic ('' = none): the orchestrator wires the controllers to it, as a
    launch file would remap them."""
    return str(sim_config().get("control_joint_states_topic", ""))


def sim_output_topics(overrides: dict | None = None) -> list[str]:
    """The sim's topics the recording must hold from tick 0 on (the sim's start gate waits for them), from
    config/gen3_sim.yaml and any parameter overrides of the sim."""
    cfg = sim_config(overrides)
    keys = ("clock_topic", "joint_state_batch_topic" if cfg.get("joint_state_batch_topic") else "joint_states_topic",
            "control_joint_states_topic", "ee_pose_topic", "true_time_constants_topic")
    return [cfg[k] for k in keys if cfg.get(k)] + [cfg[f"{k}_topic"] for k in ("imu", "gnss")
                                                    if cfg.get(f"{k}_enabled")]


def recorder_exclusions(overrides: dict | None = None) -> tuple[str, ...]:
    """The sim's topics the recorder leaves out: its 1 kHz joint states in real time (their delivery to one more
    reader costs CPU the loop needs on a small machine) and whenever the sim batches them (the batch, recorded,
    holds the same samples)."""
    cfg = sim_config(overrides)
    return (cfg["joint_states_topic"],) if cfg["mode"] == "realtime" or cfg.get("joint_state_batch_topic") else ()


def recorded_sim_topics(overrides: dict | None = None) -> list[str]:
    """sim_output_topics less recorder_exclusions: what the start gate waits to be recorded, and what the end of a
    run waits to fall quiet."""
    excluded = recorder_exclusions(overrides)
    return [t for t in sim_output_topics(overrides) if t not in excluded]


def sim_evaluation_topics(overrides: dict | None = None) -> list[str]:
    """The sim's topics offered transient local, and recorded so (see Recorder): what only the evaluation reads
    (true end-effector pose, true T_m) and the hull sensors it simulates (their reader, the estimator, must get
    them from the first sample on, whenever its match completes)."""
    cfg = sim_config(overrides)
    return ([cfg["ee_pose_topic"], cfg["true_time_constants_topic"]]
            + [cfg[f"{k}_topic"] for k in ("imu", "gnss", "heading", "mag") if cfg.get(f"{k}_enabled")])


def recording_gap(recorder, run: Run) -> str | None:
    """None if the recording holds the sim's end-effector pose of every tick, else why not (one line).

    The metrics come from those poses: a recording that lost some (a lagging recorder whose samples DDS never
    re-sent) would give silently wrong numbers, so the run fails instead.
    """
    cfg = sim_config()
    topic = cfg["ee_pose_topic"]
    ticks = int(round(run.duration_s / float(cfg["control_period"]))) + 1
    got = recorder.topic_counts.get(topic, 0)
    if got >= ticks:
        return None
    first = recorder.topic_first_ns.get(topic)
    where = f", the first at sim time {first / 1e9:.2f} s" if first is not None else ""
    return (f"recording incomplete: {got} of {ticks} messages on {topic} reached the recorder (DDS lost them"
            f"{where}); the metrics would be wrong, run again")


_WORLDS: dict = {}


def world_of(name: str):
    """The world (config/worlds/<name>.yaml, or a path), loaded and checked once. Raises WorldError."""
    from experiment.world import load_world

    if name not in _WORLDS:
        _WORLDS[name] = load_world(name)
    return _WORLDS[name]


def run_overrides(run: Run) -> dict:
    """Per-run parameters on top of config/*.yaml: the world's, then the bag, the duration, the mode and the law."""
    world = run.world_def
    w = {node: dict(vals) for node, vals in world.nodes.items()}
    # The sim and the recorder subscribe to the truth; the controller and the recorder to what the controllers read
    # (the player's relay in a world without an estimator): the player starts when they all listen.
    player = {**w.get("player_node", {}), "bag_path": str(run.bag), "mode": run.mode,
              "duration_s": run.duration_s + 1.0, "min_subscribers": 2}
    if player.get("relay_truth", True):
        player["min_measured_subscribers"] = 2
    if run.base_topic:
        player["base_topic"] = run.base_topic
    if run.mode == "realtime":
        player["follow_clock"] = True  # the sim's wall-paced /clock: one clock for the whole graph
    controller = {**w.get(run.controller_node, {}), "controller": run.controller, "mode": run.mode,
                  "command_interface": run.command_interface,
                  # the sim, the observer and the recorder hear the first command (the observer's T_m needs it)
                  "lockstep_min_command_subscribers": 3,
                  "lockstep_wait_for_observer": True}  # so its T_m is the same every run, whatever the law
    observer = {**w.get("observer_node", {}), "mode": run.mode}
    if run.mode == "realtime":
        # One clock for the graph: the sim's wall-paced /clock. The controller's and the observer's timers run on
        # it, as they would on the system clock of a robot's computer.
        controller["use_sim_time"] = observer["use_sim_time"] = True
        observer.setdefault("command_time", "arrival")  # it runs beside the drive: it sees commands when it does
    sim_batch = {}
    if run.mode == "lockstep":
        # A period's joint states in one message for the observer and the recorder (the same samples; see
        # usv_arm_common.joint_state_batch): the 1 kHz /joint_states was the graph's largest messaging cost.
        from usv_arm_common.joint_state_batch import TOPIC

        sim_batch["joint_state_batch_topic"] = observer["joint_state_batch_topic"] = TOPIC
    control_rate_topic = sim_control_joint_states_topic()
    if control_rate_topic:
        controller["joint_states_topic"] = control_rate_topic  # one joint state per tick
    if run.controller == "mpc_true_tm":  # the simulator's true T_m, as the observer's would come (not realisable)
        controller["time_constants_topic"] = sim_config(w.get("sim_node", {}))["true_time_constants_topic"]
        controller["time_constants_transient_local"] = True  # offered so: tick 0's is not missed
    if run.controller == "oracle":
        controller["oracle_bag_path"] = str(run.bag)
        if run.base_topic:
            controller["oracle_base_topic"] = run.base_topic
    out = {
        "player_node": {"ros__parameters": player},
        "sim_node": {"ros__parameters": {**w.get("sim_node", {}), "mode": run.mode, "duration_s": run.duration_s,
                                         "command_interface": run.command_interface,
                                         "base_motion_source": "topics", **sim_batch,
                                         "start_gate_topic": START_GATE_TOPIC,
                                         # each realisation of a sea state its own sensor noise too
                                         "noise_seed": int(w.get("sim_node", {}).get("noise_seed", 0)) + run.seed,
                                         "plant_seed": int(w.get("sim_node", {}).get("plant_seed", 0)) + run.seed,
                                         # observer, controller and recorder listen before tick 0 goes out
                                         "lockstep_min_subscribers": 3}},
        "observer_node": {"ros__parameters": observer},
        run.controller_node: {"ros__parameters": controller},
    }
    if world.estimator:
        out[run.controller_node]["ros__parameters"]["base_transient_local"] = True  # the estimator offers it so
        # the controller and the recorder listen to the estimate before the first one goes out
        from experiment.world_loop import survey_overrides

        # what the estimator is told of the installation: the world's figures with this run's survey errors
        out[NODES["estimator"][2]] = {"ros__parameters": {**w.get(NODES["estimator"][2], {}),
                                                          **survey_overrides(world, run.seed), "mode": run.mode,
                                                          "min_subscribers": 2}}
    return out


def params_args(run: Run, config_file: str) -> list[str]:
    import yaml

    overrides = run.out_dir / "run_params.yaml"
    overrides.write_text(yaml.safe_dump(run_overrides(run), sort_keys=True))
    return ["--ros-args", "--params-file", str(CONFIG / config_file), "--params-file", str(overrides)]


REALTIME_NICE = 5  # niceness of the simulator and the player in real time (see execute_run)


def _die_with_parent():
    """Children get SIGTERM if this script dies, even by SIGKILL (Linux prctl PR_SET_PDEATHSIG)."""
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)
    except OSError:
        pass


class ProcessGroup:
    """The run's node processes; never outlive the script (terminate on exit, PDEATHSIG on a hard kill)."""

    def __init__(self):
        self.procs: dict[str, subprocess.Popen] = {}
        self.logs: dict[str, Path] = {}

    def start(self, role: str, cmd: list[str], env: dict, log: Path, nice: int = 0, place: dict | None = None) -> None:
        self.logs[role] = log
        fh = open(log, "wb")

        def pre():
            _die_with_parent()
            if nice:
                os.nice(nice)
            if place is not None:
                placement.apply_here(place)

        self.procs[role] = subprocess.Popen(cmd, env=env, stdout=fh, stderr=subprocess.STDOUT,
                                            stdin=subprocess.DEVNULL, preexec_fn=pre)
        fh.close()

    def exited_unreaped(self) -> bool:
        """True if a child has ended but is not reaped yet (its /proc entry still holds its CPU times)."""
        for p in self.procs.values():
            if p.returncode is None:
                try:
                    if os.waitid(os.P_PID, p.pid, os.WEXITED | os.WNOHANG | os.WNOWAIT) is not None:
                        return True
                except ChildProcessError:
                    pass
        return False

    def dead(self) -> list[tuple[str, int]]:
        return [(r, p.returncode) for r, p in self.procs.items() if p.poll() is not None]

    def last_line(self, role: str) -> str:
        try:
            lines = [ln for ln in self.logs[role].read_text(errors="replace").splitlines() if ln.strip()]
            return lines[-1].strip() if lines else "(no output)"
        except OSError:
            return "(no log)"

    def stop(self, timeout: float = 5.0) -> None:
        for p in self.procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        deadline = time.monotonic() + timeout
        for p in self.procs.values():
            try:
                p.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def cpu_seconds(pid: int | None = None) -> float | None:
    """User + system CPU seconds of a process (this one when pid is None), from /proc; None if it is gone.

    Why CPU and not wall time: the machine is shared, so wall time measures the neighbours too, while the CPU a
    node spends per sim second is what the lockstep run costs wherever it runs.
    """
    if pid is None:
        t = os.times()
        return t.user + t.system
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def progress_line(run: Run, sim_t: float, wall: float) -> str:
    rtf = sim_t / wall if wall > 0 else 0.0
    return f"  [{run.name}] sim {sim_t:6.1f} / {run.duration_s:.0f} s   wall {wall:6.1f} s   RTF {rtf:4.2f}"


def execute_run(run: Run, in_process: bool, quiet: bool = False) -> dict:
    """Start the graph, record it until the simulator reaches the run's duration, stop everything."""
    import rclpy
    from usv_motion_player.recorder import Recorder

    run.out_dir.mkdir(parents=True, exist_ok=True)
    bag_out = run.out_dir / "recording"
    context = rclpy.Context()
    ros_args = params_args(run, "arm_mpc_controller.yaml")
    if in_process:
        args = ["run_experiment", "--ros-args"]
        for cfg in dict.fromkeys(c for (_pkg, _exe, _node, c) in NODES.values()):
            args += ["--params-file", str(CONFIG / cfg)]
        args += ros_args[1:]
    else:
        args = None
    rclpy.init(args=args, context=context, domain_id=run.domain_id)
    group = ProcessGroup()
    nodes = []
    fault = None
    pinned = None  # this process's affinity before a split placement pinned it
    placed = None  # real time: each process's placement as read back
    wall0 = time.monotonic()
    recorder = None
    try:
        executor = make_executor_for(context)
        sim_ov = run_overrides(run)["sim_node"]["ros__parameters"]
        recorder = Recorder(bag_out, context=context, transient_local_topics=sim_evaluation_topics(sim_ov),
                            exclude_topics=recorder_exclusions(sim_ov))
        sim_topics = recorded_sim_topics(sim_ov)
        executor.add_node(recorder)
        gate = StartGate(context)
        executor.add_node(gate.node)
        nodes.append(gate.node)
        if in_process:
            sim_nodes = make_in_process_nodes(run, context)
            nodes += sim_nodes
            for n in sim_nodes:
                executor.add_node(n)
            fault = open_gate_once_recorded(executor, recorder, group, gate, sim_topics)
        else:
            env = workspace_env(run.domain_id)
            # Every node at once, so their start-ups (imports, mostly) overlap: the sim, the clock master, holds
            # tick 0 until its start gate opens, once the recorder hears every node and the sim, so the recording
            # holds every message from tick 0 on. (Started last, the sim's start-up added about 1 s to each run.)
            # Real time: the stand-ins for the sea and the arm's hardware (player, sim), which a robot's computer does
            # not run, yield the CPU to the nodes that would run there (observer, estimator, controller).
            # With --placement shared they only yield by niceness; split gives each side its own cores.
            split = run.mode == "realtime" and run.placement == "split"
            nice = {"player": REALTIME_NICE, "sim": REALTIME_NICE} if run.mode == "realtime" and not split else {}
            place = placement.plan(run.placement) if split else {}
            if split:
                pinned = placement.pin_this_process(place["recorder"]["cpus"])
            for role in ("observer", "player") + (("estimator",) if run.world_def.estimator else ()):
                pkg, exe, _node, cfg = NODES[role]
                group.start(role, [str(executable(pkg, exe)), *params_args(run, cfg)], env, run.out_dir / f"{role}.log",
                            nice=nice.get(role, 0), place=place.get(role))
            group.start("controller", [str(executable("arm_mpc_controller", run.controller_node)), *ros_args], env,
                        run.out_dir / "controller.log", place=place.get("controller"))
            pkg, exe, _node, cfg = NODES["sim"]
            group.start("sim", [str(executable(pkg, exe)), *params_args(run, cfg)], env, run.out_dir / "sim.log",
                        nice=nice.get("sim", 0), place=place.get("sim"))
            if run.mode == "realtime":
                if not quiet:
                    print(f"  [{run.name}] placement {run.placement}" + (
                        f": robot's side on cores {place['sim']['cpus']}, robot computer's on "
                        f"{place['controller']['cpus']} (controller, estimator, observer SCHED_FIFO)" if split else
                        ": every process on every core"), flush=True)
                placed = {r: placement.read_back(p.pid) for r, p in group.procs.items()}
                placed["recorder"] = placement.read_back(os.getpid())
                refused = placement.refusals(place, placed) if split else []
                if refused:
                    print(f"  [{run.name}] placement not as asked: {'; '.join(refused)}", flush=True)
            fault = wait_for_publishers(executor, recorder, group, STARTUP_TOPICS, STARTUP_TIMEOUT_S)
            if fault is None:
                fault = open_gate_once_recorded(executor, recorder, group, gate, sim_topics)
        last_print = 0.0
        sim_done = fault is not None
        cpu0 = None  # CPU seconds per role at the first tick past 0 (start-up, i.e. imports, excluded)
        cpu_end: dict[str, float] = {}
        next_check = 0.0
        while not sim_done:
            executor.spin_once(timeout_sec=0.05)
            wall = time.monotonic() - wall0
            # The graph's state every PROCESS_CHECK_S, not after every message: polling the four children once
            # per recorded message (about 2000 a sim second) was a third of this process's CPU.
            if wall < next_check:
                continue
            next_check = wall + PROCESS_CHECK_S
            if cpu0 is None and recorder.first_tick_wall is not None:
                cpu0 = role_cpu(group)
            if cpu0 is not None and group.exited_unreaped():
                cpu_end.update(role_cpu(group))  # a node that just ended: read its CPU before poll() reaps it
            if not in_process:  # in-process, the sim's end is its duration (below)
                for role, code in group.dead():
                    if role == "sim" and code == 0:
                        sim_done = True
                    elif fault is None:
                        fault = f"node '{role}' {exit_text(code)} at sim time {recorder.sim_time:.2f} s" + (
                            f": {group.last_line(role)}" if code is not None and code > 0 else "")
                        if role != "sim" and group.procs.get("sim") is not None:
                            # Record what the rest of the graph does about it (the sim's command timeout
                            # bringing the arm to rest): the recording is the evidence of a safe stop.
                            record_after_fault(executor, recorder, group)
                if fault:
                    break
            if recorder.sim_time >= run.duration_s:
                sim_done = sim_done or in_process
            if not quiet and wall - last_print >= 2.0:
                print(progress_line(run, recorder.sim_time, wall), flush=True)
                last_print = wall
            if wall > 60.0 + 20.0 * run.duration_s:
                fault = f"no progress: sim time {recorder.sim_time:.2f} s after {wall:.0f} s of wall time"
                break
        t_stop = time.monotonic()
        wall = t_stop - wall0
        sim_t = recorder.sim_time
        # Real-time factor of the run proper: from the first tick past 0 (process start-up excluded) to the end.
        # The run proper ends with its last tick, not when the sim process exits (it first waits for its readers'
        # acknowledgements, see sim_node's final_ack_timeout_s).
        rtf = None
        t_last = recorder.newest_tick_wall
        if recorder.first_tick_wall is not None and t_last is not None and t_last > recorder.first_tick_wall:
            rtf = (recorder.sim_time_ns - recorder.first_tick_sim_ns) / 1e9 / (t_last - recorder.first_tick_wall)
        cpu_end.update(role_cpu(group))
        cpu = cpu_per_sim_second(cpu0, cpu_end, (recorder.sim_time_ns - recorder.first_tick_sim_ns) / 1e9)
        drain_recorder(executor, recorder, sim_topics)
        if fault is None:
            fault = recording_gap(recorder, run)
    finally:
        group.stop()
        if pinned is not None:
            placement.restore_this_process(pinned)
        if recorder is not None:
            recorder.close()
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown(context=context)
    if not quiet:
        print(progress_line(run, sim_t, wall), flush=True)
    return {"fault": fault, "wall_s": wall, "sim_s": sim_t, "rtf": rtf, "recording": str(recorder.mcap_path),
            "cpu": cpu, "placement": placed}


def role_cpu(group: "ProcessGroup") -> dict[str, float]:
    """CPU seconds so far of every live node process, and of this process ('recorder': it runs the recorder;
    in-process runs have all nodes there)."""
    out = {"recorder": cpu_seconds()}
    for role, p in group.procs.items():
        c = cpu_seconds(p.pid) if p.returncode is None else None  # /proc still has an exited, unreaped child
        if c is not None:
            out[role] = c
    return out


def cpu_per_sim_second(before: dict | None, after: dict, sim_s: float) -> dict[str, float] | None:
    """CPU seconds each process spent per sim second between two role_cpu() snapshots (None without both)."""
    if before is None or sim_s <= 0:
        return None
    return {r: round((after[r] - before[r]) / sim_s, 4) for r in after if r in before}


FAULT_RECORD_SIM_S = 1.0    # sim seconds recorded after a node died
FAULT_RECORD_WALL_S = 15.0  # ... within this wall time (the sim first waits its lockstep_input_timeout_s)


def exit_text(code: int | None) -> str:
    if code is not None and code < 0:
        try:
            return f"was killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"was killed by signal {-code}"
    return f"exited with code {code}"


def drain_recorder(executor, recorder, topics, quiet_s: float = 0.5, cap_s: float = 10.0) -> None:
    """Spin until no message on ``topics`` (the sim's) reached the recorder for quiet_s (at most cap_s): a recorder
    that lagged still has messages queued when the sim exits, and closing it then would drop them. The sim's
    topics, not all: they stop with the sim, while a controller that lost its inputs goes on commanding rest on
    its wall-clock watchdog (the recorder would never fall quiet), and the executor takes the queued messages
    in the order they came, so once the sim's have stopped coming the others queued with them are in too."""
    def count():
        return sum(recorder.topic_counts.get(t, 0) for t in topics)

    t_cap = time.monotonic() + cap_s
    last_n, t_quiet = count(), time.monotonic() + quiet_s
    while time.monotonic() < min(t_quiet, t_cap):
        executor.spin_once(timeout_sec=0.05)
        if count() != last_n:
            last_n, t_quiet = count(), time.monotonic() + quiet_s


def record_after_fault(executor, recorder, group: "ProcessGroup") -> None:
    """Keep recording after a node died until the sim has run FAULT_RECORD_SIM_S further (or stopped)."""
    t_fault = recorder.sim_time
    deadline = time.monotonic() + FAULT_RECORD_WALL_S
    sim = group.procs["sim"]
    while time.monotonic() < deadline and sim.poll() is None and recorder.sim_time < t_fault + FAULT_RECORD_SIM_S:
        executor.spin_once(timeout_sec=0.05)


STARTUP_TOPICS = ["/usv/truth/pose", "/usv/pose", "/uncertainty_observer/time_constants",
                  "/arm/joint_velocity_command", "/arm/reference_pose"]
STARTUP_TIMEOUT_S = 90.0
PROCESS_CHECK_S = 0.02  # wall seconds between two looks at the child processes and the run's progress


START_GATE_TOPIC = "/run_experiment/start_gate"


class StartGate:
    """The orchestrator's side of the sim's start_gate_topic: one latched std_msgs/Empty that lets tick 0 out."""

    def __init__(self, context):
        import rclpy
        from std_msgs.msg import Empty

        from usv_arm_common.node_utils import latched_qos

        self.node = rclpy.create_node("run_experiment", context=context)
        self._pub = self.node.create_publisher(Empty, START_GATE_TOPIC, latched_qos())
        self._msg = Empty()

    def open(self) -> None:
        self._pub.publish(self._msg)


def open_gate_once_recorded(executor, recorder, group: "ProcessGroup", gate: StartGate, topics,
                            timeout_s: float | None = None) -> str | None:
    """Wait until the recorder's subscriptions are matched to the sim's publishers on ``topics`` (the run's
    recorded_sim_topics), then open the sim's start gate: the sim's own barrier
    sees only its writers' side of a match, and what a writer sends before the reader's side matched too is lost
    to a volatile reader (README, Robustness). A fault text, or None."""
    fault = wait_for_publishers(executor, recorder, group, topics,
                                STARTUP_TIMEOUT_S if timeout_s is None else timeout_s)
    if fault is None:
        gate.open()
    return fault


def wait_for_publishers(executor, recorder, group: "ProcessGroup", topics, timeout_s: float) -> str | None:
    """Spin until the recorder's subscriptions are matched to a publisher on each topic (seen in the graph is not
    enough: the match can lag, and the recording would miss the first ticks); a fault text if a node dies or
    time runs out."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
        for role, code in group.dead():
            return f"node '{role}' died during start-up (exit {code}): {group.last_line(role)}"
        missing = [t for t in topics if recorder.matched_publishers(t) == 0]
        if not missing:
            return None
    return f"start-up: no publisher on {', '.join(missing)} after {timeout_s:.0f} s"


def make_executor_for(context):
    try:
        from rclpy.experimental.events_executor import EventsExecutor

        return EventsExecutor(context=context)
    except ImportError:  # pragma: no cover
        from rclpy.executors import SingleThreadedExecutor

        return SingleThreadedExecutor(context=context)


def make_in_process_nodes(run: Run, context) -> list:
    """The four nodes of the graph as objects of this process (their parameters come from the context's args)."""
    from arm_mpc_controller.controller_node import ControllerNode
    from gen3_sim.sim_node import SimNode
    from uncertainty_observer.observer_node import ObserverNode
    from usv_motion_player.player_node import PlayerNode

    nodes = [
        SimNode(context=context),
        PlayerNode(context=context),
        ObserverNode(context=context),
        ControllerNode(run.controller_node, context=context),
    ]
    if run.world_def.estimator:
        from usv_motion_player.estimator_node import EstimatorNode

        nodes.append(EstimatorNode(context=context))
    return nodes


# --------------------------------------------------------------------------------------------------
# Main
# --------------------------------------------------------------------------------------------------


def parse_args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    src = ap.add_mutually_exclusive_group()
    src.add_argument("--scenario", metavar="NAME[,NAME...]",
                     help="a bundled bag (inner_bay, open_sea), or a bundled sea state under a manoeuvre "
                          "(<sea>_straight, _turn, _zigzag, _wander, _transit, _list: generated into <out>/bags/), "
                          "comma-separated; all = the bundled two (default), manoeuvres = every manoeuvre of both")
    src.add_argument("--bag", type=Path, help="a rosbag2 directory or .mcap file of your own")
    ap.add_argument("--base-topic", default="", help="the base-motion topic, when its type alone does not decide")
    ap.add_argument("--controller", default="all", metavar="LAW[,LAW...]",
                    help=f"control law(s), comma-separated, of {', '.join(CONTROLLERS)}; all = every one "
                         "(default)")
    ap.add_argument("--seeds", type=int, default=1,
                    help="realisations per bundled scenario: the bundled bag plus N-1 bags generated with make_bags "
                         "seeds 2..N (same sea state) into <out>/bags/ (default 1)")
    ap.add_argument("--duration", type=float, default=60.0, help="sim seconds per run (default 60)")
    ap.add_argument("--mode", choices=["lockstep", "realtime"], default="lockstep",
                    help="lockstep: the sim waits for every tick's inputs (deterministic, as fast as the machine "
                         "allows); realtime: paced by the wall clock, every node on its own timer (default lockstep)")
    ap.add_argument("--placement", choices=list(placement.PLACEMENTS), default=None,
                    help="real time: split (default) pins the robot's side (sim, player, recorder) to one core and "
                         "the robot computer's (estimator, observer, controller) to the others, at SCHED_FIFO; shared: every process on every core (experiment.placement)")
    ap.add_argument("--command-interface", default="joint_velocity",
                    choices=["joint_velocity", "forward_velocity", "twist", "joint_trajectory"],
                    help="what the controller drives the arm through (ros2_kortex's interfaces; README 'On a real "
                         "Gen3'); the sim takes each (default joint_velocity)")
    ap.add_argument("--world", nargs="+", default=["realistic"], metavar="WORLD",
                    help="what lies between the truth and the controllers: a name of config/worlds/ (ideal: the "
                         "truth relayed; realistic: sensors and an estimator) or the path of your own world file; "
                         "several run one after the other (default realistic)")
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "experiment", help="output directory")
    ap.add_argument("--in-process", action="store_true", help="all nodes in this process under one executor")
    ap.add_argument("--warmup", type=float, default=None,
                    help=f"sim seconds left out of the metrics (default {DEFAULT_WARMUP_S:g}, or a third of a shorter "
                         "--duration than three times that: the estimator aligns and the slow frame the task is set "
                         "in learns the vessel's mean motion; a system on a vessel engages after them)")
    ap.add_argument("--domain-base", type=int, default=None, help="first ROS domain id (default from the PID)")
    ap.add_argument("--quiet", action="store_true", help="no progress lines")
    ap.add_argument("--jobs", type=int, default=1, metavar="K",
                    help="runs at once, each in its own process and ROS domain (default 1); the metrics are the "
                         "same as one at a time (lockstep)")
    ap.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="send the runs to a Dask distributed cluster (e.g. tcp://10.0.0.5:8786) whose workers have "
                         "this workspace at the same path and see --out; the metrics are the same as here")
    ap.add_argument("--scheduler-timeout", type=float, default=10.0, metavar="S",
                    help="seconds to keep trying to reach the --scheduler before giving up (default 10)")
    ap.add_argument("--strict", action="store_true",
                    help="exit 1 if a lockstep run took a wall-clock fallback (its row: deterministic false): the "
                         "benches and the README's campaigns use it, so a loaded machine cannot bend a table")
    ap.add_argument("--force", action="store_true",
                    help="run again the runs that finished before (their summary_row.json is there); without it a "
                         "campaign resumes where it stopped")
    ap.add_argument("--only", default=None, help=argparse.SUPPRESS)  # a --jobs child: the one run of this name
    ap.add_argument("--no-visualization", action="store_true",
                    help="leave /tf, /robot_description and the markers out of the recordings (saves a few seconds "
                         "per run)")
    args = ap.parse_args(argv)
    if args.duration <= 0:
        ap.error(f"--duration must be > 0 seconds, got {args.duration}")
    known = [*SCENARIOS, *GENERATED, "all", "manoeuvres"]
    for name in (args.scenario or "all").split(","):
        if name.strip() not in known:
            ap.error(f"--scenario {args.scenario}: unknown scenario '{name.strip()}'; use {', '.join(known)}")
    if args.warmup is None:
        args.warmup = min(DEFAULT_WARMUP_S, args.duration / 3.0)
    if args.warmup < 0 or args.warmup >= args.duration:
        ap.error(f"--warmup must be in [0, duration), got {args.warmup}")
    if args.seeds < 1:
        ap.error(f"--seeds must be >= 1, got {args.seeds}")
    if args.seeds > 1 and args.bag is not None:
        ap.error("--seeds generates other realisations of the bundled sea states; it does not apply to --bag")
    if args.jobs < 1:
        ap.error(f"--jobs must be >= 1, got {args.jobs}")
    if not args.scheduler_timeout > 0:
        ap.error(f"--scheduler-timeout must be > 0 seconds, got {args.scheduler_timeout}")
    if args.placement is None:
        args.placement = "split" if args.mode == "realtime" else "shared"
    elif args.mode != "realtime" and args.placement != "shared":
        ap.error("--placement split is for --mode realtime (lockstep waits for every node each tick: where they "
                 "run changes its speed, not its numbers)")
    if args.mode == "realtime" and args.placement == "split" and not args.in_process:
        try:
            placement.plan("split")
        except placement.PlacementError as e:
            ap.error(str(e))
    if args.in_process and args.mode == "realtime" and args.placement == "split":
        args.placement = "shared"  # one process: nothing to place
    return args


def seed_bags(scenario: str, seeds: int, duration_s: float, out: Path) -> list[tuple[int, Path]]:
    """The bundled bag (make_bags seed 1) and bags of the same sea state from make_bags seeds 2..seeds.

    Generated once into <out>/bags/seed<N>/<bag name> (reused if present: same seed -> same file), just long
    enough for the run (duration + 5 s margin for the player's start-up and lookahead).
    """
    from usv_motion_player import make_bags

    name = GENERATED.get(scenario) or BAG_SCENARIO[scenario]
    sea, manoeuvre = make_bags.scenario_parts(name)
    bags = [] if scenario in GENERATED else [(1, SCENARIOS[scenario])]
    for seed in range(1 if scenario in GENERATED else 2, seeds + 1):
        path = out / "bags" / f"seed{seed}" / name
        if not (path / "metadata.yaml").is_file():
            s = seed + make_bags.SCENARIO_SEED_OFFSET[sea]
            print(f"generating {path} (make_bags seed {seed}: generator seed {s}, {duration_s + 5:.0f} s)", flush=True)
            path.parent.mkdir(parents=True, exist_ok=True)
            make_bags.generate(make_bags.SCENARIOS[sea], s, duration_s + 5.0, 100.0, path, manoeuvre=manoeuvre)
        bags.append((seed, path))
    return bags


def plan_runs(args) -> list[Run]:
    from usv_motion_player.bag_io import BagError
    from usv_motion_player.base_motion import check_bag, load_base_motion

    if args.bag is not None:
        scenarios = {args.bag.stem if args.bag.suffix == ".mcap" else args.bag.name: args.bag}
    else:
        scenarios = {}
        for sel in (x.strip() for x in (args.scenario or "all").split(",")):
            scenarios.update(dict(SCENARIOS) if sel == "all" else {k: None for k in GENERATED}
                             if sel == "manoeuvres" else {sel: SCENARIOS.get(sel)})
        for name in scenarios:  # a manoeuvre's bag is made before anything else is checked
            if name in GENERATED:
                scenarios[name] = seed_bags(name, 1, args.duration, args.out)[0][1]
    for name, path in scenarios.items():
        try:  # fail before starting any node: the bag must open and hold a usable base-motion topic
            # A bag of the user's is decoded and its samples checked (a second, in one line if bad); the bundled
            # ones, which the tests check, only by their summary: decoding them cost every run a second.
            (load_base_motion if args.bag is not None else check_bag)(path, base_topic=args.base_topic or None)
        except BagError as e:
            raise ExperimentError(str(e)) from None
    controllers = ALL_CONTROLLERS if args.controller == "all" else [c.strip() for c in args.controller.split(",")]
    unknown = [c for c in controllers if c not in CONTROLLERS]
    if unknown or not controllers:
        raise ExperimentError(f"--controller {args.controller}: unknown law {', '.join(unknown) or '(none)'}; "
                              f"use all or a comma-separated list of {', '.join(CONTROLLERS)}")
    base = args.domain_base if args.domain_base is not None else 100 + os.getpid() % 60
    worlds = [world_of(w).name for w in args.world]  # checked before any node starts
    runs = []
    for world_arg, world in zip(args.world, worlds):
        prefix = f"{world}_" if len(worlds) > 1 else ""
        for s, path in scenarios.items():
            bags = ([(1, path)] if args.seeds == 1 or (s not in BAG_SCENARIO and s not in GENERATED) else
                    seed_bags(s, args.seeds, args.duration, args.out))
            for seed, bag in bags:
                suffix = "" if seed == 1 else f"_seed{seed}"
                for c in controllers:
                    runs.append(Run(s, Path(bag).resolve(), c, args.duration, args.mode,
                                    args.out / f"{prefix}{s}_{c}{suffix}", (base + len(runs)) % 232 + 1,
                                    args.base_topic, seed, world_arg, prefix, args.command_interface,
                                    args.placement))
    return runs


def evaluate(run: Run, result: dict, warmup: float) -> dict:
    from experiment.metrics import (base_estimate_rms, last_diag, read_recording,
                                                       saturated_command_pct, solve_times_ms, summarise,
                                                       true_time_constant_median_ms)

    rec = read_recording(result["recording"])
    rec.task = task_reference_params(run)
    m = summarise(rec, warmup)
    solve = solve_times_ms(rec)
    base_err = base_estimate_rms(rec, warmup)
    row = {
        "world": run.world_def.name,
        "scenario": run.scenario,
        "controller": run.controller,
        "seed": run.seed,
        "bag": str(run.bag),
        "duration_s": run.duration_s,
        **{k: m[k] for k in ("mean_position_error_cm", "rms_position_error_cm", "max_position_error_cm",
                             "mean_attitude_error_deg", "rms_attitude_error_deg", "max_attitude_error_deg",
                             "mean_tilt_error_deg", "sensing_floor_position_cm", "sensing_floor_attitude_deg",
                             "sensing_floor_tilt_deg", "published_reference_offset_position_cm",
                             "published_reference_offset_attitude_deg")},
        "mpc_solve_ms_p50": solve[0] if run.controller in MPC_CONTROLLERS else None,
        "mpc_solve_ms_p99": solve[1] if run.controller in MPC_CONTROLLERS else None,
        "deadline_misses": int(last_diag(rec, "sim_node", "deadline_misses") or 0),
        # real time: the share of control periods the observer published an estimate in (None in lockstep, where it
        # publishes every tick and only the recorder's stop decides whether the last one is in), and the
        # controller's ticks that took longer than a period
        "observer_periods_published_pct": (None if rec.tm_est is None or run.mode != "realtime" else
                                           100.0 * len(rec.tm_est[0]) / (run.duration_s / float(sim_config()["control_period"]) + 1)),
        "controller_overruns": last_diag(rec, run.controller_node, "overruns"),
        "command_latency_ms_p50": last_diag(rec, "sim_node", "command_latency_ms_p50"),
        "command_latency_ms_p99": last_diag(rec, "sim_node", "command_latency_ms_p99"),
        "command_interface": run.command_interface,
        "baseline_gains": baseline_gains(run),
        "time_constant_error_pct": m["time_constant_error_pct"],
        # what the controllers saw of the vessel against the truth, and the joint-velocity noise the world applied
        "base_estimate_rms_position_cm": base_err["position_cm"],
        "base_estimate_rms_attitude_deg": base_err["attitude_deg"],
        "base_estimate_rms_heading_deg": base_err["heading_deg"],
        "joint_velocity_noise_rad_s": last_diag(rec, "sim_node", "joint_velocity_noise_rad_s"),
        # how the plant differed from the model (the world's figures) and the true T_m that resulted
        "true_T_m_median_ms": true_time_constant_median_ms(rec, warmup),
        **plant_figures(run),
        "prediction_nrmse": last_diag(rec, run.controller_node, "prediction_nrmse"),
        "wall_s": result["wall_s"],
        "realtime_factor": result["rtf"],
        # CPU seconds per sim second of each process over the run proper (robust to a loaded machine).
        "cpu_s_per_sim_s": result.get("cpu"),
        # real time: where each process ran (read back from the kernel), the CPU the graph asked against the
        # cores it had, and each command's latency in parts (experiment.metrics.latency_parts)
        "placement": ({"placement": run.placement, "processes": result.get("placement")}
                      if run.mode == "realtime" else None),
        "machine_load": machine_load(result.get("cpu"), result.get("placement"), run.placement,
                                     last_diag(rec, "sim_node", "realtime_slips")) if run.mode == "realtime" else None,
        **realtime_timing(run, result, warmup),
        "mode": run.mode,
        "warmup_s": warmup,
        "ticks_evaluated": m["ticks_evaluated"],
        "command_clamps": last_diag(rec, run.controller_node, "command_clamps"),
        "saturated_command_pct": saturated_command_pct(rec, controller_u_max(run), warmup),
        # lockstep: every wall-clock fallback a node took (its numbers then depend on the machine's load)
        "lockstep_fallbacks": lockstep_fallbacks(rec, run.controller_node) if run.mode == "lockstep" else None,
        "fault": result["fault"],
        "recording": result["recording"],
    }
    # the same command gives the same numbers: lockstep with no fallback (real time never does)
    row["deterministic"] = run.mode == "lockstep" and not row["lockstep_fallbacks"]
    return row


# Lockstep's wall-clock fallbacks by node (the counters each node keeps in /diagnostics): a wait given up, a
# sample held stale, a queue that overflowed. Any of them makes the run's numbers depend on the machine's load.
LOCKSTEP_FALLBACKS = {
    "sim_node": ("lockstep_timeouts",),                       # a tick that went on without an input
    "usv_state_estimator": ("gnss_timeouts", "heading_timeouts", "mag_timeouts"),
    "observer_node": ("stale_commands", "buffer_overflows"),
    "controller": ("base_wait_timeouts", "T_m_wait_timeouts"),
}


def lockstep_fallbacks(rec, controller_node: str) -> dict[str, int]:
    from experiment.metrics import last_diag

    out = {}
    for node, keys in LOCKSTEP_FALLBACKS.items():
        name = controller_node if node == "controller" else node
        for k in keys:
            v = last_diag(rec, name, k)
            if v:
                out[f"{name}.{k}"] = int(v)
    return out


ROBOT_KEEPS_UP = 0.8  # of its cores: the share of CPU the robot's side may ask and still keep the 1 kHz cycle


def machine_load(cpu: dict | None, placed: dict | None, where: str, slips) -> dict | None:
    """The CPU each side of the graph asked (CPU-s per sim-s) against the cores it had; ``robot_kept_up``: the
    robot's side (split: alone on its core; shared: the whole graph on all cores) within ROBOT_KEEPS_UP of them
    and the sim never slipped behind the wall clock. A run that did not keep up measured the machine, not the law."""
    if not cpu or not placed:
        return None
    side = {"robot": placement.ROBOT_SIDE, "computer": placement.COMPUTER_SIDE}
    out = {"cpu_asked": round(sum(cpu.values()), 3), "cores": len(os.sched_getaffinity(0)), "realtime_slips": slips}
    for name, roles in side.items():
        cores = set()
        for r in roles:
            if placed.get(r):
                cores |= set(placed[r]["cpus"])
        out[f"{name}_side_cpu"] = round(sum(cpu.get(r, 0.0) for r in roles), 3)
        out[f"{name}_side_cores"] = len(cores)
    if where == "split":
        ok = out["robot_side_cpu"] <= ROBOT_KEEPS_UP * max(out["robot_side_cores"], 1)
    else:
        ok = out["cpu_asked"] <= ROBOT_KEEPS_UP * out["cores"]
    out["robot_kept_up"] = bool(ok and not slips)
    return out


def realtime_timing(run: Run, result: dict, warmup: float) -> dict:
    """The real-time run's latency in parts and the observer's timing, from the recorded timing topics."""
    if run.mode != "realtime":
        return {"latency_ms": None, "observer_timing": None}
    from experiment.metrics import latency_parts, observer_timing, read_timing

    tc = float(sim_config()["control_period"])
    timing = read_timing(result["recording"])
    return {"latency_ms": latency_parts(timing.get(f"/{run.controller_node}/timing"),
                                        timing.get("/sim_node/command_timing"), tc, warmup),
            "observer_timing": observer_timing(timing.get("/uncertainty_observer/timing"), tc, run.duration_s,
                                               warmup)}


def visualization_args(world, controller: str = "mpc", sim_overrides: dict | None = None) -> dict:
    """experiment.visualization.add_visualization's arguments for a run in ``world``: the sim's base offset, plate
    and staleness, and the task."""
    from arm_mpc_controller.params import reference_from_params
    from experiment import world_loop

    cfg = {**world_loop.sim_values(world), **(sim_overrides or {})}
    return {"task": reference_from_params(world_loop.controller_values(world, controller)),
            "base_offset_xyz": tuple(cfg["base_offset_xyz"]), "base_offset_rpy": tuple(cfg["base_offset_rpy"]),
            # the plate the sim carries; a viewer's 15 cm disc where the world has none
            "plate_radius": float(cfg.get("payload_radius", 0.0)) or 0.15,
            "base_stale_s": float(cfg.get("base_stale_s", 0.2))}


def add_run_visualization(run: Run, result: dict) -> None:
    """/tf, /robot_description and the markers into the run's recording (experiment/visualization.py)."""
    from experiment.visualization import add_visualization
    from usv_motion_player.bag_io import BagError

    try:
        add_visualization(Path(result["recording"]).parent,
                          **visualization_args(run.world_def, run.controller,
                                               run_overrides(run)["sim_node"]["ros__parameters"]))
    except BagError as e:
        print(f"run_experiment: {run.name}: no visualization added ({e})", file=sys.stderr)


def baseline_gains(run: Run) -> dict | None:
    """The gains the run's IK or DLS ran with (its node's table, config, the world), for the summary."""
    from experiment import world_loop

    keys = {"ik": ("ik_gain_pos", "ik_gain_rot", "ik_rate_limited"), "dls": ("dls_gain",)}.get(run.controller)
    if keys is None:
        return None
    v = world_loop.controller_values(run.world_def, run.controller, node=run.controller_node)
    return {k: v[k] for k in keys}


def task_reference_params(run: Run):
    """The task every controller of the run is scored against (ReferenceParams): the reference_* parameters and
    `compensate` as the controller node got them (its table, config/arm_mpc_controller.yaml, the world)."""
    from arm_mpc_controller.params import reference_from_params
    from experiment import world_loop

    v = world_loop.controller_values(run.world_def, run.controller, node=run.controller_node)
    return reference_from_params(v)


def plant_figures(run: Run) -> dict:
    """The run's plant against the model, from the sim's parameters (config, world, run)."""
    cfg = sim_config(run_overrides(run)["sim_node"]["ros__parameters"])
    friction = any(float(x) > 0 for k in ("friction_coulomb", "friction_static", "friction_viscous")
                   for x in cfg.get(k, []))
    return {"payload_kg": float(cfg.get("payload_mass", 0.0)), "command_delay_ms": 1e3 * float(cfg.get(
        "command_delay_s", 0.0)), "command_hold_period_ms": 1e3 * float(cfg.get("command_hold_period_s", 0.0)),
            "friction": "on" if friction else "off", "limits_profile": cfg.get("limits_profile", "urdf")}


def controller_u_max(run: Run) -> list[float]:
    """The joint velocity limits the run's controller was given (its table, config/arm_mpc_controller.yaml, the
    world, the run)."""
    from experiment import world_loop

    given = run_overrides(run)[run.controller_node]["ros__parameters"].get("u_max")
    if given is not None:
        return given
    return world_loop.controller_values(run.world_def, run.controller, node=run.controller_node)["u_max"]


def _terminate(signum, _frame):
    # SIGTERM unwinds like Ctrl-C, so every run's `finally` stops its child processes.
    raise KeyboardInterrupt


def main(argv=None) -> int:
    from experiment.world import WorldError

    args = parse_args(argv)
    if argv is None:  # as a script (not when a test calls main() in its own process)
        signal.signal(signal.SIGTERM, _terminate)
    try:
        use_workspace_in_this_process()
        runs = plan_runs(args)
        args.out.mkdir(parents=True, exist_ok=True)
        if args.only is not None:  # a child of --jobs: this one run
            runs = [r for r in runs if r.name == args.only]
            if not runs:
                raise ExperimentError(f"--only {args.only}: no such run in this campaign")
        rows_by_name, faults, todo = {}, [], []
        for run in runs:
            done = load_row(run)
            if done is not None and not args.force:
                print(f"run {run.name}: done before ({run.out_dir / ROW_FILE}), skipped; --force runs it again",
                      flush=True)
                rows_by_name[run.name] = done
            else:
                todo.append(run)
        if args.scheduler and todo:
            faults += run_on_cluster(todo, args, argv if argv is not None else sys.argv[1:])
            for run in todo:
                row = load_row(run)
                if row is not None:
                    rows_by_name[run.name] = row
        elif args.jobs > 1 and len(todo) > 1:
            faults += run_in_children(todo, args, argv if argv is not None else sys.argv[1:])
            for run in todo:
                row = load_row(run)
                if row is not None:
                    rows_by_name[run.name] = row
        else:
            for run in todo:
                row, fault = run_one(run, args)
                faults += fault
                if row is not None:
                    rows_by_name[run.name] = row
        if args.only is not None:
            return 1 if faults and _print_faults(faults) else 0
        rows = [rows_by_name[r.name] for r in runs if r.name in rows_by_name]
        recs = figure_recordings(runs, rows_by_name, args)
        write_outputs(args, rows, recs)
        bent = [r for r in rows if r.get("mode") == "lockstep" and r.get("lockstep_fallbacks")]
        if bent and args.strict:
            faults += [f"{r['scenario']} {r['controller']} seed {r['seed']}: lockstep bent "
                       f"({', '.join(f'{k} {v}' for k, v in r['lockstep_fallbacks'].items())}); --strict"
                       for r in bent]
    except ExperimentError as e:
        print(f"run_experiment: {e}", file=sys.stderr)
        return 1
    except (WorldError, SchedulerError) as e:
        print(f"run_experiment: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("run_experiment: interrupted; child processes stopped", file=sys.stderr)
        return 130
    if faults:
        _print_faults(faults)
        return 1
    return 0


def _print_faults(faults: list[str]) -> bool:
    for f in faults:
        print(f"run_experiment: FAULT {f}", file=sys.stderr)
    return True


ROW_FILE = "summary_row.json"  # a finished run's row of summary.json, beside its recording: what resume reads


def load_row(run: Run) -> dict | None:
    """The row a finished run left (None: not run, or not to the end)."""
    try:
        return json.loads((run.out_dir / ROW_FILE).read_text())
    except (OSError, ValueError):
        return None


def run_one(run: Run, args) -> tuple[dict | None, list[str]]:
    """Execute one run, add the viewer's topics, evaluate it and leave its row beside it."""
    print(f"run {run.name}: {run.controller} on {run.bag.name}, {run.duration_s:.0f} s, {run.mode}, "
          f"{'in-process' if args.in_process else 'processes'}, ROS domain {run.domain_id}", flush=True)
    (run.out_dir / ROW_FILE).unlink(missing_ok=True)
    result = execute_run(run, args.in_process, args.quiet)
    faults = []
    if result["fault"]:
        faults.append(f"{run.name}: {result['fault']} (recording kept: {result['recording']})")
    elif not args.no_visualization:
        add_run_visualization(run, result)
    try:
        row = evaluate(run, result, args.warmup)
    except ValueError as e:
        return None, faults + [f"{run.name}: {e}"]
    load = row.get("machine_load")
    if load and not load["robot_kept_up"]:
        print(f"run {run.name}: the simulated robot did not keep up (its side asked {load['robot_side_cpu']:.2f} "
              f"CPU-s/s of {load['robot_side_cores']} core(s), the graph {load['cpu_asked']:.2f} of "
              f"{load['cores']}; sim slips {load['realtime_slips']}): its deadline misses measure this machine, "
              "not the law", flush=True)
    if not faults:  # only a run that went to its end counts as done
        (run.out_dir / ROW_FILE).write_text(json.dumps(_json_safe(row), indent=2, allow_nan=False) + "\n")
    return row, faults


def run_in_children(runs: list[Run], args, argv: list[str]) -> list[str]:
    """--jobs K: each run in its own run_experiment.py process (its own ROS domain already), K at a time. On an
    interrupt every child gets SIGTERM (and stops its nodes), then the parent returns."""
    import subprocess

    pending, running, faults = list(runs), {}, []
    try:
        while pending or running:
            while pending and len(running) < args.jobs:
                run = pending.pop(0)
                running[run.name] = subprocess.Popen(child_command(argv, run))
            time.sleep(0.2)
            for name, proc in list(running.items()):
                if proc.poll() is not None:
                    del running[name]
                    if proc.returncode not in (0, 1):
                        faults.append(f"{name}: its process exited with {proc.returncode} (see {name}/*.log)")
                    elif proc.returncode == 1 and not any(f.startswith(name + ":") for f in faults):
                        faults.append(f"{name}: failed (its FAULT line above)")
    except KeyboardInterrupt:
        for proc in running.values():
            proc.terminate()
        for proc in running.values():
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
        raise
    return faults


def child_command(argv: list[str], run: Run, python: str | None = None) -> list[str]:
    """The command that runs one run of this campaign alone (a --jobs child, or a Dask task)."""
    base = [a for a in argv if a != "--force"]
    for opt in ("--jobs", "--scheduler", "--scheduler-timeout"):
        base = _drop_option(base, opt)
    return [python or sys.executable, str(ROOT / "run_experiment.py"), *base, "--jobs", "1", "--force",
            "--only", run.name]


def _cluster_task(cmd: list[str], row_path: str) -> tuple[int, str | None, str]:
    """On a Dask worker: run one run's command; its exit code, its summary row (JSON text) and its last output."""
    import subprocess as sp

    p = sp.run(cmd, capture_output=True, text=True)
    try:
        row = Path(row_path).read_text()
    except OSError:
        row = None
    return p.returncode, row, (p.stdout + p.stderr)[-2000:]


def run_on_cluster(runs: list[Run], args, argv: list[str]) -> list[str]:
    """--scheduler ADDRESS: each run as a task on a Dask distributed cluster whose workers have this workspace at
    the same path (ROOT) and see the output directory (a shared file system, or the same machine). The rows come
    back with the tasks and are written beside the runs here too."""
    try:
        from distributed import Client
    except ImportError:
        raise ExperimentError("--scheduler needs dask[distributed] (requirements.txt): run make setup") from None
    try:
        client = Client(args.scheduler, timeout=f"{args.scheduler_timeout}s")
    except (OSError, TimeoutError) as e:
        raise SchedulerError(f"--scheduler {args.scheduler}: cannot reach the Dask scheduler ({e}); start one with "
                             "`dask scheduler` and workers with `dask worker ADDRESS` in this workspace") from None
    python = str(ROOT / ".venv" / "bin" / "python") if (ROOT / ".venv" / "bin" / "python").exists() else None
    faults = []
    try:
        futures = {run.name: client.submit(_cluster_task, child_command(argv, run, python),
                                           str(run.out_dir / ROW_FILE), key=f"run-{run.name}-{run.domain_id}",
                                           pure=False) for run in runs}
        for run in runs:
            code, row, tail = futures[run.name].result()
            print(f"run {run.name}: done on the cluster (exit {code})", flush=True)
            if row is not None:
                run.out_dir.mkdir(parents=True, exist_ok=True)
                (run.out_dir / ROW_FILE).write_text(row)
            if code != 0 or row is None:
                last = tail.strip().splitlines()[-1] if tail.strip() else "no output"
                faults.append(f"{run.name}: failed on the cluster (exit {code}): {last}")
    except KeyboardInterrupt:
        for f in futures.values():
            f.cancel()
        raise
    finally:
        client.close()
    return faults


def _drop_option(argv: list[str], name: str) -> list[str]:
    out, skip = [], False
    for a in argv:
        if skip:
            skip = False
            continue
        if a == name:
            skip = True
            continue
        if a.startswith(name + "="):
            continue
        out.append(a)
    return out


def figure_recordings(runs: list[Run], rows_by_name: dict, args) -> dict:
    """The recordings the figures draw: seed 1 (the bundled bag) of the first world, each with its task."""
    from experiment.metrics import read_recording

    recs = {}
    for run in runs:
        row = rows_by_name.get(run.name)
        if row is not None and run.seed == 1 and run.world == args.world[0]:
            if not Path(row["recording"]).is_file():  # a cluster's worker without a shared --out: no figure
                print(f"run_experiment: {run.name}: its recording {row['recording']} is not here; left out of "
                      "the figures", file=sys.stderr)
                continue
            rec = read_recording(row["recording"])
            rec.task = task_reference_params(run)
            recs[(run.scenario, run.controller)] = rec
    return recs


def _json_safe(row: dict) -> dict:
    """NaN and inf are not JSON: a figure that does not exist (IK has no prediction) is null."""
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in row.items()}


def write_outputs(args, rows: list[dict], recs: dict) -> None:
    from experiment.plots import plot_attitude, plot_position
    from experiment.report import summary_markdown

    command = "python run_experiment.py " + " ".join(sys.argv[1:])
    (args.out / "summary.json").write_text(json.dumps([_json_safe(r) for r in rows], indent=2, allow_nan=False) + "\n")
    md = summary_markdown(rows, command)
    seeds = sorted({(r["scenario"], r.get("seed", 1), r.get("bag", "")) for r in rows if r.get("seed", 1) != 1})
    if seeds:  # say which realisations the ± figures come from
        from usv_motion_player.make_bags import SCENARIO_SEED_OFFSET

        md += ("\n## Seeds\n\nEach scenario ran on the bundled bag (make_bags seed 1) and on these bags of the same "
               "sea state, generated by `usv_motion_player.make_bags.generate` (generator seed = make_bags seed + the "
               "scenario's offset):\n\n| scenario | make_bags seed | generator seed | bag |\n|---|---|---|---|\n")
        for sc, seed, bag in seeds:
            off = SCENARIO_SEED_OFFSET.get(BAG_SCENARIO.get(sc) or GENERATED.get(sc, "").rpartition("_")[0], 0)
            md += f"| {sc} | {seed} | {seed + off} | `{bag}` |\n"
    (args.out / "summary.md").write_text(md)
    if recs:
        plot_attitude(recs, args.out / "fig3_attitude.png")
        plot_position(recs, args.out / "fig4_position.png")
    if seeds:
        from experiment.plots import plot_seed_distributions

        plot_seed_distributions(rows, args.out / "fig_seeds.png")
    print(f"outputs in {args.out}: summary.json, summary.md, fig3_attitude.png, fig4_position.png, "
          f"one recording per run (<run>/recording/)")


if __name__ == "__main__":
    sys.exit(main())
