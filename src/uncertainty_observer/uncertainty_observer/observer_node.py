"""ROS wrapper of the T_m observer: /joint_states + /arm/joint_velocity_command -> /uncertainty_observer/time_constants.

Only ROS here (parameters, topics, buffering, when to publish); the estimation is observer.py, the parameter table
params.py. With ``joint_state_batch_topic`` (the lockstep sim's batch, usv_arm_common.joint_state_batch) a
period's samples come in one message, and each is taken exactly as if it had come alone.
Pairing (both modes): joint states are processed in stamp order, each after every command stamped before it has
been handed to the estimator, which holds the latest one (zero-order hold; the command's own transport delay is
the estimator's command_delay_s). A command stamped exactly at a sample was computed from it, so it cannot
have acted there. Joint states wait in a bounded buffer for those commands:
* realtime: until a command stamped at or after the sample has arrived (each topic is in order, so then every
  earlier one is in), or ``command_timeout_s`` of ROS time has passed (the last one is held: counted as stale).
  Joint states may come at any rate and phase. A timer at t_c on ROS time (wall, or /clock with use_sim_time)
  publishes the estimate once per control period, stamped with that time. With ``realtime_batching`` (default)
  that timer also takes the period's joint states and commands (usv_arm_common.intake), in the order they were
  received, and reads the joint states from their bytes (usv_arm_common.cdr): the sequence the callbacks would
  have seen, without an executor wake-up per sample.
* lockstep (docs/interfaces.md §Lockstep 3): commands come exactly at the ticks t_k, so a joint state stamped in
  (t_k, t_{k+1}] needs the one stamped t_k; if a newer command shows it never will, or none comes for
  LOCKSTEP_COMMAND_WAIT_S of wall time, the last one is held (stale): evidence, not the order in which the two
  topics happen to be delivered, so a loaded machine gives the same estimates. While no command publisher is
  matched at all, ``command_timeout_s`` of sim time (measured by newer joint states) holds it. The estimate of
  tick t_k is published stamped t_k once every joint state up to t_k is in: at the one stamped t_k, or, off the
  grid, before the first one after it (t = 0 included: nominal T_m).
Message: position = T_m [s], velocity = its standard deviation [s] (T_max while nothing is known), effort = κ1.
Pose (``decouple_with_model``, default true): the joint positions of /joint_states feed M(q) of the shared
Gen3 model (the nominal one the controllers use, armature included) into the tick fit (observer.py).
"""
from __future__ import annotations

import sys
import time
from collections import deque

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory

from uncertainty_observer.observer import TimeConstantObserver
from uncertainty_observer.params import NODE_NAME, PARAMS, check_values, model_inertia, observer_params
from usv_arm_common.cdr import JointStateDecoder
from usv_arm_common.intake import Intake
from usv_arm_common.joint_state_batch import batch_samples
from usv_arm_common.node_utils import (OK, WARN, ParameterError, declare, diagnostic_array, ns_to_stamp, reliable_qos,
                                       run_node, stamp_to_ns)
from usv_arm_common.timing import OBSERVER_FIELDS, now_s, timing_array

# Lockstep: how long (wall s) a joint state waits for its tick's command when no controller answers (a graph
# without one), and how many times max_buffer joint states it may hold meanwhile: the observer is off the
# lockstep's critical path for laws that do not wait for its T_m, so it may fall behind the sim for a while.
LOCKSTEP_COMMAND_WAIT_S = 2.0
LOCKSTEP_BUFFER_FACTOR = 100
# Lockstep: the depth of the input queues. A law that takes its T_m elsewhere (mpc_true_tm: the sim's) does not
# wait for this node, which may then fall behind the sim on a loaded machine; a keep-last queue that overflows
# drops the oldest samples, and the estimate would differ between identical runs. 20 s of 1 kHz joint states.
LOCKSTEP_QUEUE_DEPTH = 20000


class ObserverNode(Node):
    """The observer as a ROS node; usable in-process (``parameter_overrides``) by tests."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self.cfg = declare(self, PARAMS)
        c = self.cfg
        self.joints = list(c["joint_names"])
        try:
            check_values(c)
            self.obs = TimeConstantObserver(observer_params(c),
                                            inertia=model_inertia() if c["decouple_with_model"] else None)
        except ValueError as e:
            raise ParameterError(f"node '{NODE_NAME}': {e}") from None
        self.tc_ns = int(round(c["t_c"] * 1e9))
        self.lockstep = c["mode"] == "lockstep"
        self.by_arrival = c["command_time"] == "arrival"
        self.timeout_ns = int(round(c["command_timeout_s"] * 1e9))
        self.reset_ns = int(round(c["clock_reset_s"] * 1e9))
        self.diag_ns = int(round(c["diagnostics_period_s"] * 1e9))
        self.last_msg = None  # the newest T_m message (re-sent with a re-sent tick)
        self.count = dict(joint_states=0, commands=0, rejected_names=0, rejected_nan=0, duplicates=0,
                          time_backwards=0, clock_resets=0, stale_commands=0, buffer_overflows=0,
                          published=0, no_positions=0)
        self._warned = set()
        self._reset_state()
        qos = reliable_qos()
        self.pub = self.create_publisher(JointState, c["output_topic"], qos)
        self.diag_pub = self.create_publisher(DiagnosticArray, c["diagnostics_topic"], qos)
        in_qos = reliable_qos(LOCKSTEP_QUEUE_DEPTH) if c["mode"] == "lockstep" else qos
        self.intake = None
        self.js_received = None  # when the newest joint state came (timing.now_s)
        self.pub_timing = None
        if not self.lockstep and c["timing_topic"]:
            self.pub_timing = self.create_publisher(Float64MultiArray, c["timing_topic"], qos)
        if not self.lockstep and c["realtime_batching"]:
            # Taken on the timer, in reception order: the joint states as bytes, read by JointStateDecoder.
            self.intake = Intake(self)
            self._decoder = JointStateDecoder()
            self._js_layout = None  # (names, {name: index}) of the decoder's last good layout
            self.intake.subscribe(JointState, c["joint_states_topic"], self._on_joint_state_bytes, qos, raw=True)
            self.cmd_sub = self.intake.subscribe(JointState, c["command_topic"], lambda m, _t: self._on_command(m),
                                                 qos)
        else:
            if c["joint_state_batch_topic"]:  # the lockstep sim's batch: the same samples, one message a period
                self.create_subscription(JointTrajectory, c["joint_state_batch_topic"], self._on_batch, in_qos)
            else:
                self.create_subscription(JointState, c["joint_states_topic"], self._on_joint_state, in_qos)
            self.cmd_sub = self.create_subscription(JointState, c["command_topic"], self._on_command, in_qos)
        if not self.lockstep:
            self.create_timer(c["t_c"], self._on_timer)  # ROS time: the node's clock
        else:  # the wall-clock wait for a command no controller sends (LOCKSTEP_COMMAND_WAIT_S)
            self.create_timer(0.25, self._on_lockstep_wait, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def destroy_node(self):
        if self.intake is not None:
            self.intake.destroy()
        return super().destroy_node()

    # -- state -------------------------------------------------------------------------------
    def _reset_state(self):
        self.buffer = deque()  # (stamp_ns, (qdot, q)) in stamp order, waiting for commands
        self.commands = {}  # stamp_ns -> qdot_d
        self.newest_cmd_ns = None
        self.fed_cmd_ns = None  # newest command stamp handed to the estimator
        self.last_js_ns = None  # newest accepted joint-state stamp
        self.stale_now = False
        self.stale_k_ns = None
        self.wait_k = None  # lockstep: (the tick whose command the buffer waits for, since when: wall s)
        self.last_diag_ns = None
        self.next_tick_ns = None  # lockstep: the next tick whose estimate is published

    def _warn(self, key, text):
        if key not in self._warned:  # one line per kind; the counters carry the rest
            self._warned.add(key)
            self.get_logger().warning(text + " (further ones are only counted in /diagnostics)")

    def _order(self, names, n_velocity, what):
        """{name: index} of a message's names if they are our joints one to one and velocity has their length,
        else None (counted, warned)."""
        idx = {n: i for i, n in enumerate(names)}
        if len(idx) != len(names) or any(j not in idx for j in self.joints) or n_velocity != len(names):
            self._reject_names(names, what)
            return None
        if len(names) != len(self.joints):  # extra unknown names: rejected too (a wiring mistake)
            self.count["rejected_names"] += 1
            self._warn("extra_" + what, f"{what}: unknown joint names "
                       f"{sorted(set(names) - set(self.joints))}; message ignored")
            return None
        return idx

    def _reject_names(self, names, what):
        self.count["rejected_names"] += 1
        self._warn("names_" + what, f"{what}: names {names} do not match {self.joints} one to one "
                   "(or velocity has another length); message ignored")

    def _extract(self, msg, what):
        """7 velocities in our joint order (joint states: with the positions, or None), or None (bad message:
        counted, warned)."""
        idx = self._order(list(msg.name), len(msg.velocity), what)
        if idx is None:
            return None
        return self._values(idx, msg.velocity, msg.position if what == "joint_states" else None, what)

    def _values(self, idx, velocity, position, what):
        """velocity (and position, if not None: then (v, q)) of a message whose names gave ``idx``, in our joint
        order; None if a velocity is not finite."""
        v = np.array([velocity[idx[j]] for j in self.joints], dtype=float)
        if not np.all(np.isfinite(v)):
            self.count["rejected_nan"] += 1
            self._warn("nan_" + what, f"{what}: NaN/inf velocity; message ignored")
            return None
        if position is None:
            return v
        # Positions only feed M(q) of the tick fit: a switch without them (or NaN) is not fitted.
        q = None
        if len(position) == len(idx):
            q = np.array([position[idx[j]] for j in self.joints], dtype=float)
            if not np.all(np.isfinite(q)):
                q = None
        if q is None and self.obs.inertia is not None:
            self.count["no_positions"] += 1
            self._warn("pos", "joint_states without finite positions: a command switch there is not fitted")
        return v, q

    # -- callbacks ---------------------------------------------------------------------------
    def _on_command(self, msg):
        try:
            v = self._extract(msg, "command")
            if v is None:
                return
            ns = stamp_to_ns(msg.header.stamp)
            if self.by_arrival and self.last_js_ns is not None:
                # It reached this computer after the newest joint state: it acts after that sample.
                ns = max(ns, self.last_js_ns + 1)
            self.count["commands"] += 1
            self.commands[ns] = v
            if self.newest_cmd_ns is None or ns > self.newest_cmd_ns:
                self.newest_cmd_ns = ns
            if len(self.commands) > 64:
                # Bounded: those already handed to the estimator go first; the unfed ones only past the
                # memory guard (a lockstep observer behind the sim still needs each of them).
                fed = self.fed_cmd_ns if self.fed_cmd_ns is not None else -1
                done = sorted(c for c in self.commands if c <= fed)
                for c in done[:-1]:
                    del self.commands[c]
                if len(self.commands) > LOCKSTEP_BUFFER_FACTOR * 64:
                    for c in sorted(self.commands)[:-32]:
                        del self.commands[c]
            self._drain()
        except Exception as e:  # never crash on a message
            self._warn("cmd_exc", f"command callback failed: {e}")

    def _on_joint_state(self, msg):
        try:
            self.js_received = now_s()
            vq = self._extract(msg, "joint_states")
            if vq is not None:
                self._on_sample(stamp_to_ns(msg.header.stamp), vq)
        except Exception as e:
            self._warn("js_exc", f"joint_states callback failed: {e}")

    def _on_joint_state_bytes(self, data, received):
        """A serialized joint state taken by the intake: the same checks as _on_joint_state, on the arrays."""
        try:
            self.js_received = received
            ns, names, pos, vel, _eff = self._decoder.decode(data)
            lay = self._js_layout  # the names' {name: index} of the decoder's last layout, checked once
            if lay is not None and lay[0] is names and len(vel) == len(names):
                idx = lay[1]
            else:
                idx = self._order(list(names), len(vel), "joint_states")
                if idx is None:
                    return
                self._js_layout = (names, idx)
            vq = self._values(idx, vel, pos, "joint_states")
            if vq is not None:
                self._on_sample(ns, vq)
        except Exception as e:
            self._warn("js_exc", f"joint_states intake failed: {e}")

    def _on_batch(self, msg):
        """A period's samples (usv_arm_common.joint_state_batch), each as if it had come alone; a re-sent batch
        (its last stamp the newest one taken) only as its last sample: the re-sent tick."""
        try:
            names = list(msg.joint_names)
            idx = self._order(names, len(names), "joint_states")
            if idx is None:
                return
            samples = batch_samples(msg)
            if samples and samples[-1][0] == self.last_js_ns:
                samples = samples[-1:]
            for ns, q, v, _tau in samples:
                if len(v) != len(idx):  # this point's velocities do not fit the names: it alone is dropped
                    self._reject_names(names, "joint_states")
                    continue
                vq = self._values(idx, v, q, "joint_states")
                if vq is not None:
                    self._on_sample(ns, vq)
        except Exception as e:
            self._warn("js_exc", f"joint_states callback failed: {e}")

    def _on_sample(self, ns, vq):
        """One joint-state sample (stamp, (velocities, positions)) in our joint order."""
        if self.last_js_ns is not None and ns <= self.last_js_ns:
            if ns == self.last_js_ns:
                self.count["duplicates"] += 1  # lockstep re-sends: expected, silent
                if self.last_msg is not None and stamp_to_ns(self.last_msg.header.stamp) == ns:
                    # The sim re-sends a tick when someone has not answered; a controller that
                    # joined late may lack this tick's T_m, so it is re-sent too.
                    self.pub.publish(self.last_msg)
                return
            if self.last_js_ns - ns > self.reset_ns:
                self.count["clock_resets"] += 1
                self.get_logger().warning(
                    f"joint_states stamp jumped back {(self.last_js_ns - ns) / 1e9:.3f} s: clock reset, "
                    "observer restarts from nominal T_m")
                self.obs.reset_estimate()
                self._reset_state()  # also the next tick to publish
            else:
                self.count["time_backwards"] += 1
                self._warn("back", "joint_states stamp went backwards; sample dropped")
                return
        self.count["joint_states"] += 1
        self.last_js_ns = ns
        self.buffer.append((ns, vq))
        if len(self.buffer) > self.cfg["max_buffer"] * (LOCKSTEP_BUFFER_FACTOR if self.lockstep else 1):
            self.count["buffer_overflows"] += 1
        self._drain()

    # -- processing --------------------------------------------------------------------------
    def _drain(self, now_ns=None):
        while self.buffer:
            ns, (v, q) = self.buffer[0]
            if self.obs.last_time is not None:
                if not self.lockstep:
                    if not self._feed_realtime(ns, now_ns):
                        return  # wait for the commands before it
                else:
                    k_ns = ((ns - 1) // self.tc_ns) * self.tc_ns  # t_k < stamp <= t_k + t_c
                    if self.fed_cmd_ns is None or self.fed_cmd_ns < k_ns:
                        if not self._feed_commands(k_ns, ns):
                            return  # wait for the command
            self.buffer.popleft()
            if self.lockstep:
                if self.next_tick_ns is None:
                    self.next_tick_ns = -(-ns // self.tc_ns) * self.tc_ns
                while self.next_tick_ns < ns:  # ticks without a sample on them: every sample up to them is in
                    self._publish(self.next_tick_ns)
                    self.next_tick_ns += self.tc_ns
            self.obs.update(ns * 1e-9, v, q)
            if self.lockstep and ns == self.next_tick_ns:
                self._publish(ns)
                self.next_tick_ns += self.tc_ns

    def _feed_realtime(self, ns, now_ns) -> bool:
        """Real time: hand the estimator every command stamped before ns once they are all in (a command at
        or after ns has come) or the wait timed out on ROS time (the last one is held: stale)."""
        # By arrival, every command placed before ns came before the sample at ns did: nothing to wait for.
        complete = self.by_arrival or (self.newest_cmd_ns is not None and self.newest_cmd_ns >= ns)
        now = now_ns if now_ns is not None else self.last_js_ns
        if not complete and now - ns < self.timeout_ns and len(self.buffer) <= self.cfg["max_buffer"]:
            return False
        for c_ns in sorted(c for c in self.commands if c < ns and (self.fed_cmd_ns is None
                                                                   or c > self.fed_cmd_ns)):
            self.obs.command(c_ns * 1e-9, self.commands[c_ns])
            self.fed_cmd_ns = c_ns
        self.stale_now = not complete
        if not complete:
            k_ns = (ns // self.tc_ns) * self.tc_ns
            if k_ns != self.stale_k_ns:  # counted once per period
                self.stale_k_ns = k_ns
                self.count["stale_commands"] += 1
                self._warn("stale", f"no command after {ns / 1e9:.3f} s within command_timeout_s: the last "
                           "one is held")
        return True

    def _on_lockstep_wait(self):
        try:
            if self.buffer:
                self._drain()
        except Exception as e:
            self._warn("timer_exc", f"timer callback failed: {e}")

    def _on_timer(self):
        """Real time: once per control period of ROS time, whatever the joint states' stamps."""
        try:
            if self.intake is not None:
                self.intake.take()
            now = self.get_clock().now().nanoseconds
            self._drain(now)
            self._publish(now)
            if self.pub_timing is not None and self.js_received is not None:
                self.pub_timing.publish(timing_array(now, (self.js_received, now_s()), OBSERVER_FIELDS))
        except Exception as e:
            self._warn("timer_exc", f"timer callback failed: {e}")

    def _feed_commands(self, k_ns, ns) -> bool:
        """Hand the estimator every command stamped up to t_k, in order; False: wait for the one of t_k."""
        for c_ns in sorted(c for c in self.commands if c <= k_ns and (self.fed_cmd_ns is None
                                                                       or c > self.fed_cmd_ns)):
            self.obs.command(c_ns * 1e-9, self.commands[c_ns])
            self.fed_cmd_ns = c_ns
        if self.fed_cmd_ns == k_ns:
            self.stale_now = False
            return True
        # Lockstep decides on evidence alone, so that a run gives the same estimate however the messages
        # interleave on a loaded machine: a newer command (in-order topic: the one of t_k will not come), or,
        # with no controller answering at all, command_timeout_s of WALL time; the buffer bound only
        # guards memory (lockstep_buffer_factor x max_buffer). Real time uses ROS time (_feed_realtime).
        # While no controller's publisher is matched yet (discovery, or none at all), nothing is on its way:
        # then command_timeout_s of sim time, measured by newer joint states, as before a controller exists.
        if self.wait_k is None or self.wait_k[0] != k_ns:
            self.wait_k = (k_ns, time.monotonic())
        waited = time.monotonic() - self.wait_k[1]
        unmatched = self.cmd_sub.get_publisher_count() == 0
        if (self.newest_cmd_ns is not None and self.newest_cmd_ns > k_ns) \
                or (unmatched and self.last_js_ns - ns >= self.timeout_ns) \
                or waited >= max(self.cfg["command_timeout_s"], LOCKSTEP_COMMAND_WAIT_S) \
                or len(self.buffer) > LOCKSTEP_BUFFER_FACTOR * self.cfg["max_buffer"]:
            # It will not come: the drive holds the last command (no switch to fit there).
            if k_ns != self.stale_k_ns:  # counted once per period
                self.stale_k_ns = k_ns
                self.count["stale_commands"] += 1
                self._warn("stale", f"no command stamped {k_ns / 1e9:.3f} s: the last one is held there")
            self.stale_now = True
            self.fed_cmd_ns = k_ns
            return True
        return False

    def _publish(self, ns):
        m = JointState()
        m.header.stamp = ns_to_stamp(ns)
        m.header.frame_id = "T_m"
        m.name = list(self.joints)
        m.position = [float(x) for x in self.obs.T_m]
        m.velocity = [float(x) for x in self.obs.T_m_std]
        m.effort = [float(x) for x in self.obs.kappa1]
        self.pub.publish(m)
        self.last_msg = m
        self.count["published"] += 1
        if self.last_diag_ns is None or ns - self.last_diag_ns >= self.diag_ns or ns < self.last_diag_ns:
            self.last_diag_ns = ns
            self._diagnostics(ns)

    def _diagnostics(self, ns):
        T = self.obs.T_m
        oc = self.obs.counters
        stale = self.stale_now
        level = WARN if stale else OK
        msg = "commands stale: T_m held" if stale else "ok"
        rel = self.obs.T_m_std / T
        unsure = [j for j, r in zip(self.joints, rel) if r > 0.5]
        if unsure and not stale:  # not a fault: the MPC's gate keeps these joints near the nominal T_m
            msg = (f"T_m uncertain (std > 50 %) on {', '.join(unsure)}: too little excitation for the noise"
                   if self.obs.counters.periods_updated else "T_m not yet estimated: nominal")
        if oc.switches > 20 and oc.ticks_short > 0.5 * oc.switches:
            level = WARN  # the joint states are too sparse for the tick fit: it never gets a window
            msg = (f"joint states too sparse for the tick fit: {oc.ticks_short} of {oc.switches} command "
                   "switches had fewer than 7 samples (3 on each side) within window_s; T_m held nominal "
                   "(publish joint states at >= 500 Hz)")
        vals = dict(self.count)
        vals.update({"observer_" + k: v for k, v in oc.as_dict().items()})
        vals.update(commands_stale=stale, buffered=len(self.buffer),
                    excitation=[float(x) for x in self.obs.excitation],
                    T_m=[float(x) for x in T], T_m_spread=float(T.max() - T.min()),
                    T_m_std=[float(x) for x in self.obs.T_m_std],
                    command_delay_estimate_s=float(self.obs.command_delay),
                    estimator=self.obs.p.estimator, decoupled=self.obs.inertia is not None)
        self.diag_pub.publish(diagnostic_array(ns, NODE_NAME, "uncertainty_observer", level, msg, vals))


def main(args=None):
    sys.exit(run_node(ObserverNode, NODE_NAME, PARAMS, args))


if __name__ == "__main__":
    main()
