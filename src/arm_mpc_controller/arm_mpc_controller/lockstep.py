"""Which inputs a controller tick waits for (docs/interfaces.md §Lockstep 4), and what the law is given of them.

Lockstep: tick k (stamp t_k, a multiple of t_c) is computed once it holds
  * the joint state stamped t_k,
  * T_m stamped t_k (or t_{k-1} with T_m_previous_tick), if the law uses T_m and the observer is alive (never
    heard for lockstep_input_timeout_s of wall time after the first tick started waiting, or silent for that
    long → last/nominal T_m, flagged),
  * pose AND twist samples stamped >= t_k (each topic is in order, so every sample <= t_k has then arrived);
    after lockstep_input_timeout_s of wall time it computes anyway and the halt rule judges the base's age.
Only base samples stamped <= t_k are given to the law, in stamp order, so the result does not depend on the order
in which messages of different topics arrive. Real time uses the same base buffer and the newest T_m.

Pure (no rclpy): the wall clock and the command topic's subscriber count are passed in, so a test drives it alone.
"""
from __future__ import annotations

import time
from typing import Callable

from .status import HALT_BAD_JOINT_STATE, HALT_BASE_STALE, HALT_JOINT_STATE_STALE, HALT_NO_BASE, HALT_NONE


class TickInputs:
    """The inputs of the ticks to come and the decision which tick is ready.

    ``law`` is the arm_mpc_controller.controllers.Controller the base samples are fed to (and that prepares a tick
    ahead of its last input); ``counts`` the node's counters (this class adds to base_wait_timeouts,
    T_m_wait_timeouts, T_m_stale_ticks, future_base_held).
    """

    def __init__(self, law, *, lockstep: bool, t_c_ns: int, tm_lag_ns: int, wants_T_m: bool, input_timeout_s: float,
                 startup_timeout_s: float, min_command_subscribers: int, js_timeout_ns: int, base_timeout_ns: int,
                 counts: dict, command_subscribers: Callable[[], int], wall: Callable[[], float] = time.monotonic):
        self.law = law
        self.lockstep = lockstep
        self.t_c_ns = t_c_ns
        self.tm_lag_ns = tm_lag_ns                  # tick k uses T_m stamped k - lag
        self.wants_T_m = wants_T_m
        self.input_timeout_s = input_timeout_s
        self.startup_timeout_s = startup_timeout_s
        self.min_command_subscribers = min_command_subscribers
        self.js_timeout_ns = js_timeout_ns          # both may change at run time (parameters)
        self.base_timeout_ns = base_timeout_ns
        self.counts = counts
        self.command_subscribers = command_subscribers
        self.wall = wall

        self.ticks: dict[int, tuple | None] = {}    # tick stamp -> (q, qd), None = a bad joint state
        self.prepared = None                        # (tick, law.prepare's result) made while waiting for T_m
        self.base_ahead = None                      # (tick, law.prepare_base's result) made before its joint state
        self.waits_only_for_T_m = False
        self.last_tick_ns = -1                      # newest answered tick
        self.newest_js_ns = -1
        self.tm: dict[int, tuple | None] = {}       # T_m by stamp (None = a rejected message)
        self.tm_last = None                         # (stamp, T_m) of the newest good one
        self.tm_wall = None
        self.observer_absent = False
        self.base_absent = False                    # base motion given up on after a timeout, until heard again
        self.base: dict[int, dict] = {}             # stamp -> {'pose': (p, q), 'twist': (v, w), 'accel': a}
        self.pose_max_ns = -1
        self.twist_max_ns = -1
        self.accel_max_ns = -1
        # Lockstep waits for the acceleration only when the law's predictor uses it (IK/DLS always get 'cv').
        self.needs_accel = law.predictor.name == "ca"
        self.base_fed_ns = -1
        self.wait_k = None
        self.wait_since = 0.0

    # -- inputs --------------------------------------------------------------------------------
    def add_pose(self, ns: int, pose) -> None:
        """A pose sample, (p, quat); None: rejected, but the topic has reached ns."""
        self.base_absent &= ns <= self.pose_max_ns
        self.pose_max_ns = max(self.pose_max_ns, ns)
        if pose is not None and ns > self.base_fed_ns:
            self.base.setdefault(ns, {})["pose"] = pose

    def add_twist(self, ns: int, twist) -> None:
        """A twist sample, (v, w); None: rejected, but the topic has reached ns."""
        self.base_absent &= ns <= self.twist_max_ns
        self.twist_max_ns = max(self.twist_max_ns, ns)
        if twist is not None and ns > self.base_fed_ns:
            self.base.setdefault(ns, {})["twist"] = twist

    def add_accel(self, ns: int, accel) -> None:
        """A good acceleration sample (the 'ca' predictor's input, kept beside the pose and twist of its stamp)."""
        self.accel_max_ns = max(self.accel_max_ns, ns)
        if ns > self.base_fed_ns:
            self.base.setdefault(ns, {})["accel"] = accel

    def add_time_constants(self, ns: int, tm) -> None:
        """The observer's T_m stamped ns: (T_m, std or None); None: a rejected message (the observer is alive)."""
        self.tm_wall = self.wall()
        self.observer_absent = False
        if self.lockstep and ns > self.last_tick_ns - self.tm_lag_ns:  # still wanted by a tick to come
            self.tm[ns] = tm
        if tm is not None:
            self.tm_last = (ns, tm)

    # -- readiness -----------------------------------------------------------------------------
    def next_ready(self) -> int | None:
        """The oldest tick whose inputs are in (compute it, then ask again), else None. While a tick waits for T_m
        alone, its T_m-free part is prepared; with no tick waiting, the next one's base part."""
        if not self.ticks:
            self.prepare_base_ahead()
            return None
        k = min(self.ticks)
        if not self.ready(k):
            if self.waits_only_for_T_m and self.prepared is None:
                self.prepare_early(k)
            return None
        return k

    def ready(self, k: int) -> bool:
        self.waits_only_for_T_m = False
        if not self.lockstep:
            return True
        now = self.wall()
        if self.wait_k != k:
            self.wait_k, self.wait_since = k, now
        # Until the first tick is answered the other nodes may still be starting: wait the start-up timeout.
        limit = self.startup_timeout_s if self.last_tick_ns < 0 else self.input_timeout_s
        timed_out = now - self.wait_since >= limit
        if (self.last_tick_ns < 0 and not timed_out
                and self.command_subscribers() < self.min_command_subscribers):
            return False  # the sim re-sends tick 0 until it is answered: the next one asks again
        base_ok = (not self.law.needs_base) or self.base_complete(k)
        if not base_ok and not timed_out and not self.base_absent:
            return False
        if not base_ok and not self.base_absent:
            # Given up on until a new sample comes: a stopped player must not cost this wait on every tick
            # (the node would fall ever further behind the sim); the halt rule then judges the base's age.
            self.counts["base_wait_timeouts"] += 1
            self.base_absent = True
        if self.wants_T_m and self.tm_stamp(k) not in self.tm:
            alive = (self.tm_wall is not None and now - self.tm_wall < limit)
            self.waits_only_for_T_m = base_ok
            if self.tm_wall is None and not self.observer_absent and not timed_out:
                return False  # never heard yet: give it one timeout to appear
            if alive and not timed_out:
                return False
            self.waits_only_for_T_m = False
            if self.tm_wall is None:
                self.observer_absent = True
            self.counts["T_m_wait_timeouts"] += int(timed_out)
        return True

    def base_complete(self, k: int) -> bool:
        """Every base sample <= k is in (each topic arrives in stamp order): pose and twist, and the
        acceleration when the predictor uses it."""
        return (self.pose_max_ns >= k and self.twist_max_ns >= k
                and (not self.needs_accel or self.accel_max_ns >= k))

    def base_fresh(self, k: int) -> bool:
        """The law has a base sample no older than base_timeout_s at tick k (else the tick halts)."""
        return self.base_fed_ns >= 0 and k - self.base_fed_ns <= self.base_timeout_ns

    def halt_reason(self, t_ns: int, good_joint_state: bool, joint_state_age_ns: int) -> int:
        """Why tick t must bring the arm to rest (HALT_NONE: it need not); ages in the tick's own time."""
        if not good_joint_state:
            return HALT_BAD_JOINT_STATE
        if joint_state_age_ns > self.js_timeout_ns:
            return HALT_JOINT_STATE_STALE
        if self.law.needs_base:
            if self.base_fed_ns < 0:
                return HALT_NO_BASE
            if t_ns - self.base_fed_ns > self.base_timeout_ns:
                return HALT_BASE_STALE
        return HALT_NONE

    # -- what the law is given -----------------------------------------------------------------
    def take(self, k: int):
        """Tick k's inputs, as it is computed: (joint state, what was prepared early, T_m); the base fed up to k."""
        js = self.ticks.pop(k)
        prepared, self.prepared = self.prepared, None  # used unless the tick halts
        self.feed_base(k)
        tm = self.pick_T_m(k)
        self.wait_k = None
        self.last_tick_ns = k
        return js, prepared, tm

    def feed_base(self, k: int) -> None:
        """Give the law every complete base sample with stamp <= k, in stamp order."""
        for s in sorted(x for x in self.base if x <= k):
            d = self.base.pop(s)
            if "pose" not in d:
                continue
            p, q = d["pose"]
            v, w = d.get("twist", (None, None))
            if self.law.add_base_sample(s * 1e-9, p, q, v, w, d.get("accel")):
                self.base_fed_ns = s
        self.counts["future_base_held"] = sum(1 for x in self.base if x > k)

    def tm_stamp(self, k: int) -> int:
        """The stamp of the T_m tick k uses: k itself, or the tick before (T_m_previous_tick; tick 0 its own)."""
        return max(k - self.tm_lag_ns, 0)

    def pick_T_m(self, k: int):
        k_tm = self.tm_stamp(k)
        tm = self.tm.get(k_tm)
        for s in [s for s in self.tm if s < k_tm]:  # k_tm itself may serve the next tick too (tick 0 and 1)
            del self.tm[s]
        if tm is not None:
            return tm
        if self.law.uses_T_m:
            self.counts["T_m_stale_ticks"] += 1
        if self.tm_last is not None and self.tm_last[0] <= k_tm:
            return self.tm_last[1]  # last good estimate (flagged by the counter above)
        return None                  # the law uses its nominal T_m (and counts it)

    def base_view(self, k: int):
        """The base part prepared ahead for tick k, if any (used once)."""
        view, self.base_ahead = self.base_ahead, None
        return view[1] if view is not None and view[0] == k else None

    # -- work done while waiting ---------------------------------------------------------------
    def prepare_base_ahead(self) -> None:
        """Lockstep, between ticks: the next tick's base prediction and reference, while the sim integrates.

        The player runs ahead of the sim, so every base sample <= t_{k+1} is usually in before the joint state
        of t_{k+1}; feeding them now or at t_{k+1} gives the law the same samples in the same order (a topic's
        samples arrive in stamp order), so the command is the same, only sooner.
        """
        if not (self.lockstep and self.law.needs_base) or self.last_tick_ns < 0:
            return
        k = self.last_tick_ns + self.t_c_ns
        if (self.base_ahead is not None and self.base_ahead[0] == k) or k in self.ticks:
            return
        if not self.base_complete(k):
            return
        self.feed_base(k)
        if not self.base_fresh(k):
            return  # a halt is coming: the tick decides it
        self.base_ahead = (k, self.law.prepare_base(k * 1e-9))

    def prepare_early(self, k: int) -> None:
        """Everything of tick k that needs no T_m, while the observer still works on the tick (lockstep only).

        The same work in the same order as computing the tick would do it (the base fed up to k, then
        Controller.prepare): the observer's latency then overlaps the predictor and X_d instead of adding to them.
        """
        js = self.ticks[k]
        if js is None or self.newest_js_ns - k > self.js_timeout_ns:
            return  # a halt: the tick decides it
        if self.law.needs_base:
            self.feed_base(k)
            if not self.base_fresh(k):
                return
        self.prepared = (k, self.law.prepare(k * 1e-9, *js, base_view=self.base_view(k)))
