"""What sim_node does without ROS: the plant, sim time, the inputs it takes, the lockstep pump, the outputs due.

The node (sim_node.SimNode) hands each message's numbers here; this checks and buffers them (the lockstep gate:
lockstep.TickGate), integrates the physics (gen3_sim.dynamics) when a tick's inputs are in, and calls the node back
for each output (``out``: joint_state, resend, ee_pose, true_time_constants, clock, sensor_sample, diagnostics,
readers_ready, duration_reached), in the order the graph relies on. Pure (no rclpy): the logger and the wall clock are
passed in.
"""
from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass
from typing import Callable

import numpy as np

from usv_arm_common import node_utils as nu
from usv_arm_common.base_samples import BaseSampleBuffer, BaseState, base_state_from_fields
from usv_arm_common.command_interfaces import TOOL_FRAME
from usv_arm_common.model import KORTEX_DRIVER_ACCELERATION_LIMITS, KORTEX_DRIVER_VELOCITY_LIMITS

from .builtin_motion import SinusoidalBaseMotion
from .command_interfaces import TrajectoryFollower, TwistDrive, trajectory_from_points
from .command_path import CommandPath
from .dynamics import ArmOnMovingBase, plant_errors_from_params
from .lockstep import GO, RESEND, TickGate
from .params import drive_T_m
from .sensors import encoders_from_params, hull_sensors_from_params, joint_state_clock_from_params

COUNTS = (
    "commands_received", "commands_rejected", "commands_clamped", "commands_late_ignored",
    "deadline_misses", "lockstep_waits", "lockstep_timeouts", "resends", "base_samples",
    "base_samples_skipped", "stale_base_steps", "command_timeout_steps", "torque_saturation_steps",
    "velocity_limit_steps", "position_limit_steps", "hard_stop_steps", "imu_samples", "gnss_samples",
    "heading_samples", "mag_samples", "base_waits", "base_wait_timeouts", "realtime_slips", "forward_commands_received", "forward_commands_rejected",
    "forward_commands_unmatched", "twist_commands_received", "twist_commands_rejected",
    "trajectories_received", "trajectories_rejected", "interface_late_ignored", "interface_waits",
    "interface_wait_timeouts", "joint_state_samples_dropped")


def _finite(*xs) -> bool:
    return all(math.isfinite(x) for x in xs)


@dataclass
class Plant:
    """The robot's side built from sim_node's parameters: the arm, its command path and interfaces, its sensors."""

    arm: ArmOnMovingBase
    path: CommandPath
    encoders: object
    js_clock: object            # real time: the joint states' own clock (lockstep: None, on the ticks)
    twist_drive: TwistDrive | None
    follower: TrajectoryFollower | None
    hull_sensors: dict


def plant_from_params(p: dict, model) -> Plant:
    """The plant of sim_node's parameter values (ValueError naming a value that cannot work)."""
    dt_ns = round(p["physics_dt"] * 1e9)
    plant = plant_errors_from_params(p)
    kortex = p["limits_profile"] == "kortex_driver"
    arm = ArmOnMovingBase(
        model, q0=p["initial_joint_positions"], dt=dt_ns * 1e-9,
        base_offset_xyz=p["base_offset_xyz"], base_offset_rpy=p["base_offset_rpy"], T_m=drive_T_m(p),
        T_i=p["servo_T_i"], armature=p["armature"], soft_limit_time=p["soft_limit_time"],
        gravity_compensation=p["gravity_compensation"], plant=plant,
        velocity_limits=KORTEX_DRIVER_VELOCITY_LIMITS if kortex else None,
        acceleration_limits=KORTEX_DRIVER_ACCELERATION_LIMITS if kortex else None)
    path = CommandPath(p["command_delay_s"], p["command_jitter_s"], p["command_hold_period_s"],
                       p["command_hold_phase_s"], step_ns=dt_ns, seed=p["plant_seed"])
    encoders = encoders_from_params(p, len(model.joint_names))
    # Real time: the joint states on their own clock, off the physics grid (lockstep: on the grid).
    js_clock = None if p["mode"] == "lockstep" else joint_state_clock_from_params(p)
    iface = p["command_interface"]
    twist_drive = follower = None
    if iface == "twist":
        twist_drive = TwistDrive(model, CommandPath(
            p["command_delay_s"], p["command_jitter_s"], 1.0 / p["twist_rate_hz"], p["command_hold_phase_s"],
            step_ns=dt_ns, seed=p["plant_seed"]), p["twist_damping"])
    elif iface == "joint_trajectory":
        # JTC on the host sends positions over the low-level path: its delay, no high-level hold.
        follower = TrajectoryFollower(CommandPath(p["command_delay_s"], p["command_jitter_s"],
                                                  step_ns=dt_ns, seed=p["plant_seed"]),
                                      p["trajectory_position_gain"])
    return Plant(arm, path, encoders, js_clock, twist_drive, follower, hull_sensors_from_params(p))


class SimCore:
    """The simulation of one run: parameter values ``p`` (checked), the model, the plant built from them."""

    def __init__(self, p: dict, model, plant: Plant, out, log, wall: Callable[[], float] = time.monotonic):
        self.p = p
        self.out = out
        self.log = log
        self.wall = wall
        self.model = model
        self.names = list(model.joint_names)
        self.dt_ns = round(p["physics_dt"] * 1e9)
        self.tc_ns = round(p["control_period"] * 1e9)
        self.js_ns = round(p["joint_state_period"] * 1e9)
        self.cmd_timeout_ns = round(p["command_timeout_s"] * 1e9)
        self.lockstep = p["mode"] == "lockstep"
        self.arm, self.path, self.encoders = plant.arm, plant.path, plant.encoders
        self.js_clock, self.hull_sensors = plant.js_clock, plant.hull_sensors
        self.twist_drive, self.follower = plant.twist_drive, plant.follower
        self.iface = p["command_interface"]
        self.builtin = None
        if p["base_motion_source"] == "builtin":
            self.builtin = SinusoidalBaseMotion(p["builtin_amplitudes"], p["builtin_periods"], p["builtin_phases"])
        self.t_ns = 0  # sim time of the physics state
        self.steps = 0
        self.done = False
        # Commands
        self.cmd = np.zeros(7)
        self.cmd_time_ns = None  # sim time the current command took effect
        self.last_cmd_stamp = -1
        self.c = {k: 0 for k in COUNTS}
        self.gate = TickGate(self.iface, wait_for_command=p["lockstep_wait_for_command"],
                             builtin_base=self.builtin is not None, tc_ns=self.tc_ns,
                             resend_s=p["lockstep_resend_s"], input_timeout_s=p["lockstep_input_timeout_s"],
                             startup_timeout_s=p["lockstep_startup_timeout_s"], counts=self.c, warn=self.warn,
                             wall=wall)
        # Real-time joint states: every n-th published sample also goes to the control-rate topic.
        self.ctl_every = max(1, round(self.tc_ns / self.js_ns))
        self.js_published = 0
        # Base samples (complete pose+twist+accel triples)
        self.base = BaseSampleBuffer(round(p["base_stale_s"] * 1e9))  # the truth, interpolated (base_samples)
        self.base_partial: dict[int, dict] = {}
        self.stale_base = False
        self.command_timeout_active = False
        self.latency_ms = deque(maxlen=10000)
        # Real time, per command: (effect time, stamp, received on the wall clock) until the step applying it,
        # and the wall time each tick's outputs went out (the command's stamp as the robot lived it).
        self.timing_pending: deque = deque()
        self.tick_wall: dict[int, float] = {}
        self._warn_t: dict[str, float] = {}
        self.next_diag_ns = 0
        self.next_tm_ns = 0
        self.true_tm = None
        # Hull sensors: measured from the truth as soon as the truth covers their sample time. In lockstep they are
        # published at once, ahead of the sim clock (each stamped with its release time, so a consumer that uses
        # only what is stamped <= its tick is still causal, and can tell when it has everything up to it); in real
        # time each is published when the clock reaches its stamp.
        self.sensor_queue: list[tuple[int, int, str, object]] = []
        self.sensor_order = 0
        self.ee_pending = False  # tick 0's end-effector pose waits for the base (publish_tick)
        self.started = False
        self.rt_wall0 = None

    def begin(self) -> None:
        """Tick 0 goes out now unless the start barrier holds it (both modes: lockstep_min_subscribers, the gate)."""
        self.started = not self.p["lockstep_min_subscribers"] > 0 and self.out.gate_open()
        if self.started:
            self.publish_tick(initial=True)
        self.gate.hold()

    def warn(self, kind: str, text: str) -> None:
        now = self.wall()
        if now - self._warn_t.get(kind, -1e9) >= self.p["log_throttle_s"]:
            self._warn_t[kind] = now
            self.log.warning(text)

    # -- hull sensors --------------------------------------------------------------------------------
    def _sense_ahead(self):
        """Measure every hull-sensor sample whose measurement time the truth now covers (in time order)."""
        newest = self.base.newest_ns
        for kind, sensor in self.hull_sensors.items():
            while sensor.next_measured_ns() <= newest:
                sample = sensor.sample(self.truth_at(sensor.next_measured_ns())[0])
                self.sensor_order += 1
                self.sensor_queue.append((sample.stamp_ns, self.sensor_order, kind, sample))
        self.sensor_queue.sort()
        if self.lockstep:
            self._publish_sensors(None)

    def _publish_sensors(self, until_ns: int | None):
        """Publish the queued sensor samples stamped <= until_ns (all of them if None), in stamp order."""
        q = self.sensor_queue
        n = 0
        while n < len(q) and (until_ns is None or q[n][0] <= until_ns):
            _, _, kind, s = q[n]
            self.out.sensor_sample(kind, s)
            self.c[f"{kind}_samples"] += 1
            n += 1
        del q[:n]

    # -- inputs --------------------------------------------------------------------------------------
    def on_command(self, stamp: int, names: list, vel: list) -> None:
        """A JointState command (names and velocities as sent)."""
        try:
            self._command(stamp, names, vel)
        except Exception as e:  # never crash on a message
            self.c["commands_rejected"] += 1
            self.warn("cmd", f"command rejected: {e}")
        self.pump()

    def _command(self, stamp: int, names: list, vel: list):
        self.c["commands_received"] += 1

        def reject(why):
            self.c["commands_rejected"] += 1
            self.warn("cmd", f"command stamped {stamp * 1e-9:.3f}s rejected: {why}")

        if len(vel) != len(names):
            return reject(f"{len(names)} names but {len(vel)} velocities")
        if len(set(names)) != len(names):
            return reject("duplicate joint names")
        unknown = [n for n in names if n not in self.names]
        if unknown:
            return reject(f"unknown joints {unknown}; expected {self.names}")
        missing = [n for n in self.names if n not in names]
        if missing:
            return reject(f"missing joints {missing}")
        v = np.array([vel[names.index(n)] for n in self.names], dtype=float)
        if not np.all(np.isfinite(v)):
            return reject("NaN or infinite velocity")
        if stamp < self.last_cmd_stamp:
            return reject(f"stamp goes backwards (last {self.last_cmd_stamp * 1e-9:.3f}s)")
        if stamp == self.last_cmd_stamp:
            return  # duplicate (a resend answered twice): ignore quietly
        self.last_cmd_stamp = stamp
        self.gate.absent["cmd"] = False
        sent = v
        if self.iface == "joint_velocity":  # the drive's clamp acts on the motion's source (counted once)
            v = self._clamped(v)
        if self.lockstep:
            self.gate.add_command(stamp, v, sent, self.t_ns)
        else:
            if self.t_ns > stamp + self.tc_ns:
                self.c["deadline_misses"] += 1
            self.latency_ms.append((self.t_ns - stamp) * 1e-6)  # the command's age on arrival, in sim time
            self.cmd = v
            self.cmd_time_ns = self.t_ns
            if self.iface == "joint_velocity":  # otherwise the motion comes from the interface's message
                t_eff = self.path.submit(self.t_ns, v)
                # its timing goes out when the physics step at its effect time runs (the arm's cycle applying it)
                self.timing_pending.append((t_eff, stamp, self.wall()))

    def _clamped(self, v: np.ndarray) -> np.ndarray:
        lim = self.arm.vel_lim
        if np.any(np.abs(v) > lim):
            self.c["commands_clamped"] += 1
            self.warn("clamp", "command beyond the joint velocity limits: clamped")
            v = np.clip(v, -lim, lim)
        return v

    # The interfaces' messages: each rejection is one throttled warning and a count, never an exception.
    def on_forward(self, data) -> None:
        """A forward_command_controller array (7 joint velocities, URDF order, no stamp)."""
        self.c["forward_commands_received"] += 1
        try:
            data = list(data)
            v = np.array(data, dtype=float)
            if v.shape != (len(self.names),):
                self._reject_iface("forward", f"{len(data)} values; expected {len(self.names)} joint velocities "
                                   f"[rad/s] in the order {self.names}")
            elif not np.all(np.isfinite(v)):
                self._reject_iface("forward", "NaN or infinite velocity")
            else:
                self.gate.absent["iface"] = False  # heard again: later ticks wait for theirs
                if self.lockstep:
                    self.gate.add_forward(v)
                else:
                    self.path.submit(self.t_ns, self._clamped(v))
        except Exception as e:  # never crash on a message
            self._reject_iface("forward", str(e))
        self.pump()

    def on_twist(self, stamp: int, frame: str, values) -> None:
        """A tool-frame twist command: (vx, vy, vz, wx, wy, wz) in ``frame``."""
        self.c["twist_commands_received"] += 1
        try:
            tw = np.array(values, dtype=float)
            if frame not in ("", TOOL_FRAME):
                self._reject_iface("twist", f"frame_id '{frame}': the twist is taken in the tool frame "
                                   f"'{TOOL_FRAME}' (or '')")
            elif not np.all(np.isfinite(tw)):
                self._reject_iface("twist", "NaN or infinite velocity")
            else:
                self._interface_message(stamp, tw, "twist", self.twist_drive)
        except Exception as e:  # never crash on a message
            self._reject_iface("twist", str(e))
        self.pump()

    def on_trajectory(self, stamp: int, joint_names, points: list) -> None:
        """A joint trajectory: its joint names and [(positions, velocities, time_from_start [ns])]."""
        self.c["trajectories_received"] += 1
        try:
            if not points and len(joint_names):
                # An empty trajectory stops the arm where it is (joint_trajectory_controller's topic interface):
                # a one-point trajectory at the present positions, at rest.
                q_now = self.arm.q.copy()
                order = {n: i for i, n in enumerate(self.names)}
                names = [n for n in joint_names if n in order]
                points = [([float(q_now[order[n]]) for n in names], [0.0] * len(names), 0)]
            try:
                tr = trajectory_from_points(joint_names, points, self.names, start_ns=stamp)
            except ValueError as e:
                self._reject_iface("trajectory", str(e))
            else:
                self._interface_message(stamp, tr, "trajectory", self.follower)
        except Exception as e:  # never crash on a message
            self._reject_iface("trajectory", str(e))
        self.pump()

    def _interface_message(self, stamp: int, content, kind: str, robot):
        """A valid twist or trajectory: lockstep buffers it by stamp for its tick, real time hands it over now."""
        self.gate.absent["iface"] = False  # heard again (even late): later ticks wait for theirs
        if not self.lockstep:
            robot.submit(self.t_ns, content)
            return
        why = self.gate.add_message(kind, stamp, content, self.t_ns)
        if why is not None:
            self._reject_iface(kind, why)

    def _reject_iface(self, kind: str, why: str):
        self.c[("trajectories" if kind == "trajectory" else f"{kind}_commands") + "_rejected"] += 1
        self.warn(kind, f"{kind} command rejected: {why}")

    def on_base(self, stamp: int, kind: str, vals: tuple) -> None:
        """A truth sample of the base: pose (x, y, z, qx, qy, qz, qw), twist or accel (linear, angular)."""
        try:
            if not _finite(*vals) or (kind == "pose" and sum(x * x for x in vals[3:]) < 1e-12):
                self.c["base_samples_skipped"] += 1
                self.warn("base", f"base {kind} sample at {stamp * 1e-9:.3f}s skipped: NaN/inf or zero quaternion")
                return
            if self.base.t and stamp <= self.base.t[-1]:
                self.c["base_samples_skipped"] += 1
                self.warn("base", f"base {kind} sample at {stamp * 1e-9:.3f}s skipped: stamp not after the newest "
                          f"({self.base.t[-1] * 1e-9:.3f}s)")
                return
            part = self.base_partial.setdefault(stamp, {})
            part[kind] = vals
            if len(part) == 3:
                del self.base_partial[stamp]
                for s in [s for s in self.base_partial if s < stamp]:  # incomplete older triples: drop
                    del self.base_partial[s]
                    self.c["base_samples_skipped"] += 1
                self._add_base(stamp, part)
        except Exception as e:  # never crash on a message
            self.c["base_samples_skipped"] += 1
            self.warn("base", f"base sample skipped: {e}")
        self.pump()

    def _add_base(self, stamp, part):
        self.base.add(stamp, base_state_from_fields(part["pose"], part["twist"], part["accel"]))
        self.c["base_samples"] += 1
        self.gate.absent["base"] = False
        if self.hull_sensors:
            self._sense_ahead()
        # Keep ~2 s behind the sim: enough to interpolate, bounded memory.
        self.base.forget_before(self.t_ns - 2_000_000_000)

    def base_at(self, t_ns: int) -> BaseState:
        """Base motion at sim time t: builtin, or interpolated between samples (held still when stale)."""
        if self.builtin is not None:
            self.stale_base = False
            return self.builtin.state(t_ns * 1e-9)
        state, self.stale_base = self.truth_at(t_ns)
        return state

    def truth_at(self, t_ns: int) -> tuple[BaseState, bool]:
        """(the base motion at t from the truth samples, whether it is stale), without side effects."""
        return self.base.at(t_ns)

    # -- lockstep ------------------------------------------------------------------------------------
    def pump(self) -> None:
        """Lockstep: integrate as many ticks as the inputs allow (within a wall budget, so the executor keeps
        serving callbacks); re-send the tick's outputs or give up on an input when its time has come."""
        if not self.lockstep or self.done:
            return
        if not self.start_when_matched():
            return
        gate = self.gate
        budget_end = self.wall() + 0.02
        while not self.done:
            ready = gate.ready(self.t_ns, self.base.t[-1] if self.base.t else None)
            if not all(ready):
                action = gate.wait(self.t_ns, ready, first=self.cmd_time_ns is None)
                if action == RESEND:
                    self.out.resend(self.t_ns)
                if action != GO:
                    return
            cmd = gate.take_command(self.t_ns)
            if cmd is not None:
                self.cmd = cmd
                self.cmd_time_ns = self.t_ns
                if self.iface == "joint_velocity":
                    self.path.submit(self.t_ns, cmd)
            if self.iface != "joint_velocity":
                self._take_interface()
            self._flush_initial_ee()
            self.advance_tick()
            gate.progressed()
            if self.wall() > budget_end:
                return

    def _take_interface(self):
        """Hand tick k's message of the command interface (if any) to the robot's side, at t_k."""
        t = self.t_ns
        if self.iface == "forward_velocity":
            v = self.gate.take_forward(t)
            if v is not None:
                self.path.submit(t, self._clamped(v))
            return
        msg = self.gate.take_message(t)
        if msg is None:
            return
        if self.iface == "twist":
            self.twist_drive.submit(t, msg)
        else:
            self.follower.submit(t, msg)

    def start_when_matched(self) -> bool:
        """The start-up barrier (both modes): True once tick 0 went out, which it does when the readers are there
        (and the start gate, if any, opened)."""
        if self.started:
            return True
        if not self.out.readers_ready():
            self.gate.hold()
            return False
        self.started = True
        self.publish_tick(initial=True)
        return False  # tick 0 is out; the next call integrates

    # -- physics and outputs -------------------------------------------------------------------------
    def advance_tick(self) -> None:
        """Integrate one control period with the current command, publishing the joint states on the way."""
        for _ in range(self.tc_ns // self.dt_ns):
            self._physics_step()
        self._end_of_tick()

    def realtime_step(self) -> None:
        """Real time: the physics steps that the wall clock has reached since tick 0 (1 kHz, as the arm's own
        loop), so a command takes effect at the arm's next 1 ms cycle after it arrives, not at the next control
        period; the tick's outputs (and /clock) at each multiple of t_c. A sim that fell more than 0.1 s behind
        the wall clock (a starved CPU) slips instead of racing to catch up (counted)."""
        if self.done or not self.start_when_matched():
            return
        now = self.wall()
        if self.rt_wall0 is None:
            self.rt_wall0 = now - self.t_ns * 1e-9
            self._flush_initial_ee()
        behind = int((now - self.rt_wall0) * 1e9) - self.t_ns
        if behind > 100_000_000:
            self.c["realtime_slips"] += 1
            self.rt_wall0 += (behind - 100_000_000) * 1e-9
            behind = 100_000_000
        for _ in range(min(behind // self.dt_ns, 20)):
            self._physics_step()
            if self.t_ns % self.tc_ns == 0:
                self._end_of_tick()
                if self.done:
                    return

    def _physics_step(self):
        """One physics step with the command the drive acts on, and the joint states due in it."""
        # The command the drive acts on (after the command path); none yet, or none for command_timeout_s:
        # the servo brings the joints to rest.
        if self.iface in ("joint_velocity", "forward_velocity"):
            v_path, t_eff = self.path.at(self.t_ns)
        elif self.iface == "twist":  # the robot's own conversion, with the joint positions of this cycle
            v_path, t_eff = self.twist_drive.velocity(self.t_ns, self.arm.q)
        else:
            v_path, t_eff = self.follower.velocity(self.t_ns, self.arm.q)
        timed_out = t_eff is None or self.t_ns - t_eff > self.cmd_timeout_ns
        # (v_path None with an effect time: a trajectory has arrived but has not started; the arm waits.)
        v_cmd = np.zeros(7) if timed_out or v_path is None else v_path
        self.command_timeout_active = timed_out
        base = self.base_at(self.t_ns)
        q0, v0 = self.arm.q, self.arm.v  # step() replaces the arrays: these stay the state before it
        info = self.arm.step(v_cmd, base)
        self.t_ns += self.dt_ns
        self.steps += 1
        if self.timing_pending:
            self._command_timing()
        if self.sensor_queue and not self.lockstep:
            self._publish_sensors(self.t_ns)
        if self.js_clock is not None:
            self._sample_joint_states(q0, v0)
        c = self.c
        c["command_timeout_steps"] += timed_out
        c["stale_base_steps"] += self.stale_base
        c["torque_saturation_steps"] += bool(info.torque_saturated.any())
        c["velocity_limit_steps"] += bool(info.velocity_clamped.any())
        c["position_limit_steps"] += bool(info.position_clamped.any())
        c["hard_stop_steps"] += bool(info.hard_stop.any())
        if self.js_clock is None and self.t_ns % self.js_ns == 0 and self.t_ns % self.tc_ns != 0:
            # One message per step, not a burst per period: a burst saved CPU, but a reader that lags then
            # overflows Fast DDS's shared-memory queue, and the lost samples come back only with the next
            # heartbeat, seconds later (a recording lost the sim's topics that way).
            self._publish_js(control=False)

    def _command_timing(self):
        """The commands whose effect time this step reached: when their stamp was on the wall clock, when the
        sim published that tick, when the command came, and now (the cycle applying it)."""
        now = self.wall()
        q = self.timing_pending
        while q and q[0][0] <= self.t_ns - self.dt_ns:
            _, stamp, received = q.popleft()
            if self.rt_wall0 is not None and stamp in self.tick_wall:
                self.out.command_timing(stamp, self.rt_wall0 + stamp * 1e-9, self.tick_wall[stamp], received, now)

    def _end_of_tick(self):
        if self.stale_base:
            self.warn("stale", f"base motion stale at {self.t_ns * 1e-9:.3f}s: holding the base still")
        self.publish_tick()
        d = self.p["duration_s"]
        if d > 0 and self.t_ns >= round(d * 1e9):
            self.publish_diag()
            self.done = True
            self.out.duration_reached()

    def _publish_js(self, control: bool):
        """The joint state at the physics state now, through the encoders (control: also on the control-rate
        topic)."""
        q, v = self.encoders.measure(self.arm.q, self.arm.v)
        self.out.joint_state(self.t_ns, q, v, self.arm.last_tau, control)

    def _sample_joint_states(self, q0=None, v0=None):
        """Real time: publish the joint-state samples stamped in (t - dt, t] (q0, v0: the state at t - dt; None:
        at t = 0, the samples stamped 0). A sample between two steps carries the state interpolated linearly to its
        stamp, its measurement time; every n-th published one also goes to the control-rate topic."""
        clk, t1 = self.js_clock, self.t_ns
        while clk.next_ns <= t1:
            s = clk.next_ns
            q1, v1 = self.arm.q, self.arm.v
            if s == t1 or q0 is None:
                q, v = q1, v1
            else:
                f = (s - (t1 - self.dt_ns)) / self.dt_ns
                q, v = q0 + f * (q1 - q0), v0 + f * (v1 - v0)
            # The drive's difference velocity is over the interval since the sample before (off-grid: not the
            # nominal period); the encoders measure a dropped sample too (the broadcaster drops it, not them).
            gap = None if clk.last_ns is None or s - clk.last_ns == self.js_ns else (s - clk.last_ns) * 1e-9
            q, v = self.encoders.measure(q, v, gap)
            dropped = clk.next_dropped
            clk.advance()
            if dropped:
                self.c["joint_state_samples_dropped"] += 1
                continue
            self.out.joint_state(s, q, v, self.arm.last_tau, self.js_published % self.ctl_every == 0)
            self.js_published += 1

    def publish_tick(self, initial=False) -> None:
        """The outputs of the tick at sim time now: joint state, end-effector pose, true T_m, /clock, diagnostics."""
        if self.js_clock is None:
            self._publish_js(control=True)
        elif initial:
            self._sample_joint_states()
        if initial and self.builtin is None and (not self.base.t or self.base.t[-1] < self.t_ns):
            # Tick 0 goes out before any base sample (the player answers this very /clock): its end-effector
            # pose waits for the base at t_0, and goes out before the first physics step (_flush_initial_ee).
            self.ee_pending = True
        else:
            self._publish_ee()
        if self.t_ns >= self.next_tm_ns:
            self.true_tm = np.array(self.arm.true_time_constants(), dtype=float)
            self.next_tm_ns = self.t_ns + round(self.p["true_time_constants_period_s"] * 1e9)
        self.out.true_time_constants(self.t_ns, self.true_tm)
        self.out.clock(self.t_ns)
        if not self.lockstep:
            self.tick_wall[self.t_ns] = self.wall()
            if len(self.tick_wall) > 200:  # a second of ticks: a command older than that is a fault anyway
                del self.tick_wall[next(iter(self.tick_wall))]  # the oldest: ticks go in in stamp order
        if self.t_ns >= self.next_diag_ns:
            self.publish_diag()
            self.next_diag_ns = self.t_ns + round(self.p["diagnostics_period_s"] * 1e9)

    def _publish_ee(self):
        """The arm's true end-effector pose in world at the sim time now (the evaluation's topic)."""
        self.ee_pending = False
        base = self.base_at(self.t_ns)
        p, R = self.arm.ee_pose_world(base)
        self.out.ee_pose(self.t_ns, p, R, self.arm.q, base)

    def _flush_initial_ee(self):
        """Tick 0's end-effector pose, if it waited for the base motion: now, before the first physics step (with
        the base at t_0 if it came, else as the physics steps get it: held or at rest, flagged stale)."""
        if self.ee_pending:
            self._publish_ee()

    def diagnostics_values(self) -> dict:
        vals = {"sim_time_s": self.t_ns * 1e-9, "steps": self.steps, "mode": self.p["mode"]}
        vals.update(self.c)
        vals["stale_base"] = self.stale_base
        vals["joint_velocity_noise_rad_s"] = self.encoders.velocity_error_rms
        p = self.p
        vals["payload_kg"] = p["payload_mass"]
        vals["command_delay_ms"] = p["command_delay_s"] * 1e3
        vals["command_hold_period_ms"] = p["command_hold_period_s"] * 1e3
        vals["friction"] = self.arm.plant.friction
        vals["limits_profile"] = p["limits_profile"]
        vals["command_timeout_active"] = self.command_timeout_active
        if self.latency_ms:  # real time: how late the commands came (p50, p99 of the last 10000)
            lat = np.asarray(self.latency_ms)
            vals["command_latency_ms_p50"] = float(np.percentile(lat, 50))
            vals["command_latency_ms_p99"] = float(np.percentile(lat, 99))
        vals["command_interface"] = self.iface
        return vals

    def publish_diag(self) -> None:
        bad = self.stale_base or self.command_timeout_active or self.c["lockstep_timeouts"] > 0
        level = nu.WARN if bad else nu.OK
        msg = "stale base motion" if self.stale_base else ("command timeout: joints brought to rest"
                                                          if self.command_timeout_active else "running")
        self.out.diagnostics(self.t_ns, level, msg, self.diagnostics_values())
