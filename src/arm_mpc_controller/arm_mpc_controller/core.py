"""What the controller node does with its inputs, without ROS: ticks, halts, status, watchdog, run-time changes.

The node (controller_node.ControllerNode) parses each message and hands it here; this decides when a tick is
computed (lockstep.TickInputs), runs the law (controllers.Controller), brings the arm to rest when an input is bad
or stale, and calls the node back to publish (``out``: publish_tick, resend, publish_status, publish_diagnostics),
in the order the graph relies on. Pure (no rclpy): the logger, the wall clock and the command topic's subscriber
count are passed in.
"""
from __future__ import annotations

import math
import time
from typing import Callable

import numpy as np

from usv_arm_common.node_utils import check_update

from .lockstep import TickInputs
from .params import config_from_params
from .status import (HALT_BAD_JOINT_STATE, HALT_JOINT_STATE_STALE, HALT_NAMES, HALT_NONE, HALT_STATUS,
                     STATUS_DECELERATE_FOR_JOINT_LIMIT, STATUS_DECELERATE_FOR_SINGULARITY, STATUS_OK,
                     STATUS_SATURATED, STATUS_TEXT, STATUS_WAITING)

COUNTS = ("ticks", "halted_ticks", "rejected_joint_states", "rejected_base", "rejected_accel", "rejected_T_m",
          "future_base_held", "base_wait_timeouts", "T_m_wait_timeouts", "T_m_stale_ticks", "resent_commands",
          "late_joint_states", "fallbacks", "saturated_ticks", "overruns", "parameter_updates",
          "parameter_rejections")


def _finite(seq) -> bool:
    return all(math.isfinite(x) for x in seq)


class DurationHistogram:
    """Percentiles of every solve time of a run in bounded memory: log-spaced bins, 0.2 % wide, 1 us .. 10 s."""

    def __init__(self, lo_ms: float = 1e-3, hi_ms: float = 1e4, bins: int = 8000):
        self._log_lo, self._log_hi = math.log(lo_ms), math.log(hi_ms)
        self._counts = np.zeros(bins + 2, dtype=np.int64)  # under- and overflow at the ends
        self._n = 0

    def add(self, ms: float) -> None:
        if not math.isfinite(ms):
            return
        bins = len(self._counts) - 2
        x = (math.log(max(ms, 1e-12)) - self._log_lo) / (self._log_hi - self._log_lo)
        self._counts[min(max(int(x * bins) + 1, 0), bins + 1)] += 1
        self._n += 1

    def percentile(self, pct: float) -> float:
        if self._n == 0:
            return float("nan")
        i = int(np.searchsorted(np.cumsum(self._counts), math.ceil(self._n * pct / 100.0)))
        bins = len(self._counts) - 2
        frac = (min(max(i, 1), bins) - 0.5) / bins  # bin centre
        return float(math.exp(self._log_lo + frac * (self._log_hi - self._log_lo)))


class ControllerCore:
    """One law (``controller``) driven by the node's parameter values ``values`` (checked, of table ``spec``)."""

    def __init__(self, controller, values: dict, spec: dict, out, log, command_subscribers: Callable[[], int],
                 wall: Callable[[], float] = time.monotonic):
        v = values
        self.p = v
        self.spec = spec
        self.controller = controller
        self.out = out
        self.log = log
        self.wall = wall
        self.lockstep = v["mode"] == "lockstep"
        self.t_c_ns = int(round(v["t_c"] * 1e9))
        self.interface = v["command_interface"]
        self.counts = {k: 0 for k in COUNTS}
        self.inputs = TickInputs(
            controller, lockstep=self.lockstep, t_c_ns=self.t_c_ns,
            tm_lag_ns=self.t_c_ns if v["T_m_previous_tick"] else 0,
            wants_T_m=self.lockstep and (controller.uses_T_m or v["lockstep_wait_for_observer"]),
            input_timeout_s=v["lockstep_input_timeout_s"], startup_timeout_s=v["lockstep_startup_timeout_s"],
            min_command_subscribers=v["lockstep_min_command_subscribers"],
            js_timeout_ns=int(v["joint_state_timeout_s"] * 1e9), base_timeout_ns=int(v["base_timeout_s"] * 1e9),
            counts=self.counts, command_subscribers=command_subscribers, wall=wall)
        self.js_wall = None
        self.js_latest = None                       # realtime: (stamp, q, qd) of the newest joint state (None q: bad)
        self.js_good = None                         # the newest good (stamp, q, qd): a halt's trajectory starts there
        self.status = STATUS_WAITING
        self.status_counts: dict[int, int] = {}
        self.tick_wall = 0.0                        # realtime: wall time of the newest timer tick
        self.next_diag_ns = 0                       # realtime: ROS time of the next /diagnostics
        self.halt = HALT_NONE
        self.last_status = "none"
        self.last_info: dict = {}
        self.solve_ms = []
        self.solve_hist = DurationHistogram()
        self.diag_period_ns = int(round(v["diagnostics_period_s"] * 1e9))
        self.ticks_since_diag = 0
        self._warn_last = 0.0

    # ------------------------------------------------------------------------------------------
    # Inputs: store, then try to compute
    # ------------------------------------------------------------------------------------------
    def joint_state(self, ns: int, q, qd) -> None:
        """A joint state (q None: a joint missing or a value non-finite); in lockstep one stamped on a tick."""
        self.js_wall = self.wall()
        inp = self.inputs
        if not self.lockstep:
            # Real time: any rate, any phase; the timer takes the newest (an older one arriving late is dropped).
            if ns <= inp.newest_js_ns:
                self.counts["late_joint_states"] += 1
                return
            inp.newest_js_ns = ns
            if q is None:
                self._rejected_joint_state()
            else:
                self.js_good = (ns, q, qd)
            self.js_latest = (ns, q, qd)
            return
        if ns > inp.newest_js_ns:
            inp.newest_js_ns = ns
        good = q is not None
        if not good:
            self._rejected_joint_state()
        if ns <= inp.last_tick_ns:
            if ns == inp.last_tick_ns and self.out.resend():  # the sim re-sent the tick: it may have missed our answer
                self.counts["resent_commands"] += 1
            return
        if good:
            self.js_good = (ns, q, qd)
        inp.ticks[ns] = (q, qd) if good else None
        self.try_compute()

    def joint_state_between_ticks(self, ns: int, good: bool) -> None:
        """Lockstep: a joint state between ticks (9 of 10 at 1 kHz); only its check matters (counted if bad)."""
        self.js_wall = self.wall()
        if ns > self.inputs.newest_js_ns:
            self.inputs.newest_js_ns = ns
        if not good:
            self._rejected_joint_state()

    def _rejected_joint_state(self):
        self.counts["rejected_joint_states"] += 1
        self.warn_throttled("rejected a joint state (missing joints or non-finite values)")

    def pose(self, ns: int, vals) -> None:
        """A base pose: (x, y, z, qx, qy, qz, qw) in world."""
        x, y, z, w = vals[3:]
        good = _finite(vals) and (x * x + y * y + z * z + w * w) >= 1e-12
        if not good:
            self.counts["rejected_base"] += 1
            self.warn_throttled("rejected a base pose (non-finite or zero quaternion)")
        self.inputs.add_pose(ns, (np.array(vals[:3]), np.array(vals[3:])) if good else None)
        self.try_compute()

    def twist(self, ns: int, vals) -> None:
        """A base twist: (vx, vy, vz, wx, wy, wz) in the usv body frame."""
        good = _finite(vals)
        if not good:
            self.counts["rejected_base"] += 1
            self.warn_throttled("rejected a base twist (non-finite)")
        self.inputs.add_twist(ns, (np.array(vals[:3]), np.array(vals[3:])) if good else None)
        self.try_compute()

    def accel(self, ns: int, vals) -> None:
        """A base acceleration: (ax, ay, az, dwx, dwy, dwz) in the usv body frame (its linear part is used)."""
        if not _finite(vals):
            self.counts["rejected_accel"] += 1
            self.warn_throttled("rejected a base acceleration (non-finite)")
            return
        self.inputs.add_accel(ns, np.array(vals[:3]))
        if self.inputs.needs_accel:
            self.try_compute()

    def time_constants(self, ns: int, tm) -> None:
        """The observer's T_m: (T_m, its std or None); None: a message with missing joints or bad values."""
        if tm is None:
            self.counts["rejected_T_m"] += 1
            self.warn_throttled("rejected a T_m message (missing joints, non-finite or non-positive values)")
        self.inputs.add_time_constants(ns, tm)
        self.try_compute()

    def set_parameters(self, changes, origin: str) -> str | None:
        """`ros2 param set` on dynamic parameters ([(name, value)], as given): checked as at start-up, then applied
        to the running law; None, or the reason of the refusal (nothing changed then)."""
        new = dict(self.p)
        for name, value in changes:
            v, why = check_update(self.spec, name, value, origin)
            if why is None and not self.spec[name].dynamic:
                why = f"parameter '{name}' cannot change while the node runs (restart with the new value)"
            if why is not None:
                self.counts["parameter_rejections"] += 1
                return why
            new[name] = v
        try:
            self.controller.reconfigure(config_from_params(new))
        except ValueError as e:
            self.counts["parameter_rejections"] += 1
            return f"{origin}: {e}"
        changed = sorted(k for k in new if new[k] != self.p[k])
        self.p = new
        self.inputs.js_timeout_ns = int(new["joint_state_timeout_s"] * 1e9)
        self.inputs.base_timeout_ns = int(new["base_timeout_s"] * 1e9)
        self.counts["parameter_updates"] += 1
        if changed:
            self.log.info(f"parameters applied: {', '.join(changed)}")
        return None

    # ------------------------------------------------------------------------------------------
    # Timers
    # ------------------------------------------------------------------------------------------
    def watchdog(self) -> None:
        """Wall period: re-try the waiting tick (timeouts); in real time, halt when the joint states stop."""
        self.try_compute()
        inp = self.inputs
        if self.lockstep or self.js_wall is None:
            if inp.last_tick_ns < 0:
                self.set_status(STATUS_WAITING)
            return
        # Real time with a clock that stands still (the /clock source gone with the joint states): the timer no
        # longer fires, so the wall clock decides; the arm is decelerated at the control period's steps.
        wall = self.wall()
        if wall - self.js_wall > self.p["joint_state_timeout_s"] and wall - self.tick_wall >= self.p["t_c"]:
            self.tick_wall = wall
            self.halt_publish(inp.last_tick_ns + self.t_c_ns, HALT_JOINT_STATE_STALE)
            inp.last_tick_ns += self.t_c_ns

    def realtime_tick(self, now: int) -> None:
        """Real time: one control period at ROS time ``now`` [ns], from the newest joint state, base and T_m."""
        inp = self.inputs
        if now <= inp.last_tick_ns:
            return  # the clock went back or stands (sim time): no new period
        if self.js_latest is None:
            self.set_status(STATUS_WAITING)
            return  # nothing to command yet
        t0 = self.wall()
        self.tick_wall = t0
        js_ns, q, qd = self.js_latest
        inp.feed_base(now)
        halt = inp.halt_reason(now, q is not None, now - js_ns)
        self.counts["ticks"] += 1
        inp.last_tick_ns = now
        if halt != HALT_NONE:
            self.halt_publish(now, halt)
        else:
            tm = inp.tm_last[1] if inp.tm_last is not None else None
            if tm is None and self.controller.uses_T_m:
                self.counts["T_m_stale_ticks"] += 1
            try:
                prepared = self.controller.prepare(now * 1e-9, q, qd, state_age=max(now - js_ns, 0) * 1e-9)
                out = self.controller.finish(prepared, *(tm if tm is not None else (None, None)))
            except Exception as e:  # a bug in a law must stop the arm, not the node
                self.log.error(f"control law failed at t={now * 1e-9:.3f} s: {e!r}; decelerating")
                self.halt_publish(now, HALT_BAD_JOINT_STATE)
            else:
                self.finish_tick(now, out)
        if self.wall() - t0 > self.p["t_c"]:
            self.counts["overruns"] += 1  # the computation took longer than a control period

    def diagnostics_timer(self) -> None:
        # Only while no tick is answered (waiting, halted, the sim gone): the sim-time schedule covers the rest.
        if self.ticks_since_diag == 0:
            self.out.publish_diagnostics()
        self.ticks_since_diag = 0

    # ------------------------------------------------------------------------------------------
    # Ticks
    # ------------------------------------------------------------------------------------------
    def try_compute(self) -> None:
        """Lockstep: compute every tick whose inputs are in, in stamp order."""
        k = self.inputs.next_ready()
        while k is not None:
            self._compute(k)
            k = self.inputs.next_ready()

    def _compute(self, k: int) -> None:
        inp = self.inputs
        js, prepared, tm = inp.take(k)
        halt = inp.halt_reason(k, js is not None, inp.newest_js_ns - k)
        self.counts["ticks"] += 1
        if halt != HALT_NONE:
            self.halt_publish(k, halt)
            return
        q, qd = js
        try:
            if prepared is None or prepared[0] != k:
                prepared = (k, self.controller.prepare(k * 1e-9, q, qd, base_view=inp.base_view(k)))
            out = self.controller.finish(prepared[1], *(tm if tm is not None else (None, None)))
        except Exception as e:  # a bug in a law must stop the arm, not the node
            self.log.error(f"control law failed at t={k * 1e-9:.3f} s: {e!r}; commanding zero")
            self.halt_publish(k, HALT_BAD_JOINT_STATE)
            return
        self.finish_tick(k, out)

    def finish_tick(self, k: int, out) -> None:
        """Book-keeping and publishing of a computed tick (both modes)."""
        if self.halt != HALT_NONE:
            self.log.info(f"resuming control at t={k * 1e-9:.3f} s (was halted: {HALT_NAMES[self.halt]})")
            self.halt = HALT_NONE
            self.out.publish_diagnostics()
        self.last_status, self.last_info = out.status, out.info
        if out.status.startswith("fallback") or out.status in ("rejected_input", "law_non_finite"):
            self.counts["fallbacks"] += 1
        # Saturation (a joint at its velocity limit) is the arm's own limit, not a fault: counted, visible.
        self.counts["saturated_ticks"] += bool(np.any(np.abs(out.u) >= self.controller.u_max * (1.0 - 1e-3)))
        self.solve_ms.append(out.info.get("solve_time_ms", 0.0))
        self.solve_hist.add(out.info.get("solve_time_ms", 0.0))
        self.ticks_since_diag += 1
        status = (STATUS_DECELERATE_FOR_SINGULARITY if out.near_singularity else
                  STATUS_DECELERATE_FOR_JOINT_LIMIT if out.near_joint_limit else
                  STATUS_SATURATED if out.saturated else STATUS_OK)
        self.out.publish_tick(k, out.u, out.p_ref_world, out.R_ref_world, out.plan)
        self.set_status(status)
        if (k % self.diag_period_ns == 0) if self.lockstep else (k >= self.next_diag_ns):
            self.next_diag_ns = k + self.diag_period_ns
            self.out.publish_diagnostics()

    def halt_publish(self, k: int, reason: int) -> None:
        """A tick that brings the arm to rest: the command decelerates within the acceleration limits (a_max·t_c
        per period) to zero, and stays there until the inputs are good again."""
        u = self.controller.decelerate()
        if not np.any(u):
            self.controller.reset()  # at rest: the law starts afresh (warm start, predictor state kept)
        self.counts["halted_ticks"] += 1
        changed = reason != self.halt
        self.halt = reason
        self.last_status = "halted"
        plan = None
        if self.js_good is not None and self.interface in ("twist", "joint_trajectory"):
            plan = self.controller.halt_plan(self.js_good[1], self.js_good[2], k * 1e-9, u)
        self.out.publish_tick(k, u, None, None, plan)
        self.set_status(HALT_STATUS[reason])
        if changed:
            self.log.warning(f"halted at t={k * 1e-9:.3f} s: {HALT_NAMES[reason]}; decelerating the arm to rest")
            self.out.publish_diagnostics()

    def set_status(self, code: int) -> None:
        self.status_counts[code] = self.status_counts.get(code, 0) + 1
        changed = code != self.status
        self.status = code
        self.out.publish_status(code)
        if changed and code in (STATUS_DECELERATE_FOR_SINGULARITY,):
            self.warn_throttled(STATUS_TEXT[code])

    def recent_solve_ms(self) -> list:
        """The solve times of the last 1000 ticks (older ones dropped; the histogram keeps the whole run)."""
        self.solve_ms = self.solve_ms[-1000:]
        return self.solve_ms

    def warn_throttled(self, text: str) -> None:
        now = self.wall()
        if now - self._warn_last > 5.0:
            self._warn_last = now
            self.log.warning(text + " (counted in /diagnostics; further ones for 5 s not logged)")
