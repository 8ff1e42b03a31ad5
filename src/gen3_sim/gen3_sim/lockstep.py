"""What a lockstep tick of the sim waits for (docs/interfaces.md §Lockstep), and the commands buffered for it.

Integrating t_k -> t_{k+1} needs the JointState command stamped t_k (the tick's token), the command interface's
message of tick k (a twist or trajectory stamped t_k, or the unstamped forward array equal to the token's
velocities) and base samples up to t_{k+1}. An input that does not come within its wall-clock timeout is declared
absent until it is heard again, so later ticks do not wait the timeout each.

Pure (no rclpy): the wall clock and the warning function are passed in, so a test drives it alone.
"""
from __future__ import annotations

import time
from typing import Callable

import numpy as np

GO, RESEND, WAIT = "go", "resend", "wait"


class TickGate:
    """The lockstep gate of sim_node: inputs buffered by tick and the decision to integrate, re-send or wait.

    ``counts`` are the sim's counters (this class adds to the lockstep_*, *_waits, *_wait_timeouts, resends,
    interface_late_ignored and forward_commands_unmatched ones); ``warn(kind, text)`` a throttled warning.
    """

    def __init__(self, iface: str, *, wait_for_command: bool, builtin_base: bool, tc_ns: int, resend_s: float,
                 input_timeout_s: float, startup_timeout_s: float, counts: dict, warn: Callable[[str, str], None],
                 wall: Callable[[], float] = time.monotonic):
        self.iface = iface
        self.wait_for_command = wait_for_command
        self.builtin_base = builtin_base
        self.tc_ns = tc_ns
        self.resend_s = resend_s
        self.input_timeout_s = input_timeout_s
        self.startup_timeout_s = startup_timeout_s
        self.c = counts
        self.warn = warn
        self.wall = wall
        self.cmd_buf: dict[int, np.ndarray] = {}  # JointState commands by stamp (the drive's clamp applied)
        # The interface's messages: by stamp, taken at their tick; forward arrays carry no stamp: queued and
        # matched to the tick's JointState command, whose velocities as sent (URDF order) cmd_sent keeps.
        self.iface_buf: dict[int, object] = {}
        self.fwd_queue: list[np.ndarray] = []
        self.cmd_sent: dict[int, np.ndarray] = {}
        self.last_iface_stamp = -1
        self.absent = {"cmd": False, "base": False, "iface": False}  # inputs given up on after a timeout
        self._waited = self._waited_base = self._waited_iface = False
        self.wall_progress = self.wall_resend = wall()

    # -- buffering -----------------------------------------------------------------------------
    def add_command(self, stamp: int, v: np.ndarray, sent: np.ndarray, t_ns: int) -> None:
        """A valid JointState command (v: as the drive takes it, sent: as it came) while the sim is at t_ns."""
        if stamp < t_ns:
            self.c["commands_late_ignored"] += 1
            self.warn("late", f"command stamped {stamp * 1e-9:.3f}s arrived after the sim passed it")
            return
        self.cmd_buf[stamp] = v
        if self.iface == "forward_velocity":
            self.cmd_sent[stamp] = sent  # the token a forward array of this tick must equal

    def add_forward(self, v: np.ndarray) -> None:
        self.fwd_queue.append(v)
        if len(self.fwd_queue) > 1000:  # bounded: only unmatched ones pile up
            del self.fwd_queue[0]
            self.c["forward_commands_unmatched"] += 1

    def add_message(self, kind: str, stamp: int, content, t_ns: int) -> str | None:
        """A valid twist or trajectory stamped ``stamp`` while the sim is at t_ns; the reason if it is refused."""
        if stamp < self.last_iface_stamp:
            return f"stamp {stamp * 1e-9:.3f}s goes backwards (last {self.last_iface_stamp * 1e-9:.3f}s)"
        if stamp == self.last_iface_stamp:
            return None  # duplicate (a resend answered twice): ignore quietly
        self.last_iface_stamp = stamp
        if stamp < t_ns:
            self.c["interface_late_ignored"] += 1
            self.warn("late", f"{kind} stamped {stamp * 1e-9:.3f}s arrived after the sim passed it")
            return None
        self.iface_buf[stamp] = content
        return None

    # -- readiness -----------------------------------------------------------------------------
    def ready(self, t_ns: int, base_newest_ns: int | None) -> tuple[bool, bool, bool]:
        """(command ready, the interface's message ready, base ready) for integrating from t_k to t_{k+1}."""
        wait = self.wait_for_command
        cmd_ok = (not wait) or self.absent["cmd"] or (t_ns in self.cmd_buf)
        base_ok = (self.builtin_base or self.absent["base"]
                   or (base_newest_ns is not None and base_newest_ns >= t_ns + self.tc_ns))
        return cmd_ok, self.interface_ready(t_ns, wait), base_ok

    def interface_ready(self, t_ns: int, wait: bool) -> bool:
        """The tick's message of the command interface is in: stamped t_k, or (a forward array, unstamped) equal to
        the velocities of the JointState command stamped t_k, the token that identifies it."""
        if self.iface == "joint_velocity" or not wait or self.absent["iface"]:
            return True
        if self.iface != "forward_velocity":
            return t_ns in self.iface_buf
        sent = self.cmd_sent.get(t_ns)
        if sent is None:  # no token to match yet: the command's own wait covers it (or it was given up on)
            return self.absent["cmd"]
        return any(np.array_equal(a, sent) for a in self.fwd_queue)

    def wait(self, t_ns: int, ready: tuple[bool, bool, bool], first: bool) -> str:
        """A tick whose inputs are not all in: GO once the wait timed out (the missing ones declared absent), RESEND
        when the tick's outputs are due again (a late joiner then answers), else WAIT. ``first``: no command has
        taken effect yet, so the longer start-up timeout applies."""
        cmd_ok, iface_ok, base_ok = ready
        now = self.wall()
        if not self._waited:
            self._waited = True
            self.c["lockstep_waits"] += 1
        if cmd_ok and not base_ok and not self._waited_base:
            self._waited_base = True  # the command is in but the base motion is not (once per tick)
            self.c["base_waits"] += 1
        if cmd_ok and not iface_ok and not self._waited_iface:
            self._waited_iface = True  # the JointState token is in but the interface's message is not
            self.c["interface_waits"] += 1
        # Before the first command the other processes may still be importing (seconds on a busy
        # machine): tick 0 waits the longer start-up timeout, so start-up never changes a result.
        limit = self.startup_timeout_s if first else self.input_timeout_s
        if now - self.wall_progress >= limit:
            self.c["lockstep_timeouts"] += 1
            self.c["base_wait_timeouts"] += not base_ok
            self.c["interface_wait_timeouts"] += not iface_ok
            what = (("command" if not cmd_ok else "") + (f" {self.iface} message" if not iface_ok else "")
                    + (" base motion" if not base_ok else ""))
            # Declared absent until it is heard again: later ticks do not wait the timeout each.
            self.absent["cmd"] |= not cmd_ok
            self.absent["iface"] |= not iface_ok
            self.absent["base"] |= not base_ok
            self.warn("timeout", f"lockstep: no {what.strip()} for tick {t_ns * 1e-9:.3f}s after "
                      f"{limit}s wall; proceeding without it")
            return GO
        if now - self.wall_resend >= self.resend_s:
            self.wall_resend = now
            self.c["resends"] += 1
            return RESEND
        return WAIT

    def progressed(self) -> None:
        """A tick was integrated: the next one's waits and timeouts start now."""
        self._waited = self._waited_base = self._waited_iface = False
        self.hold()

    def hold(self) -> None:
        """The timeouts count from now (the start barrier holds tick 0)."""
        self.wall_progress = self.wall_resend = self.wall()

    # -- what the tick takes -------------------------------------------------------------------
    def take_command(self, t_ns: int):
        """The JointState command of tick t_ns (None if it was given up on); older ones are dropped."""
        cmd = self.cmd_buf.pop(t_ns, None)
        for s in [s for s in self.cmd_buf if s < t_ns]:
            del self.cmd_buf[s]
        return cmd

    def take_forward(self, t_ns: int):
        """The forward array of tick t_ns: the one equal to its token, else (not gated) the newest; None if none."""
        sent = self.cmd_sent.pop(t_ns, None)
        for s in [s for s in self.cmd_sent if s < t_ns]:
            del self.cmd_sent[s]
        q = self.fwd_queue
        i = next((i for i, a in enumerate(q) if np.array_equal(a, sent)), None) if sent is not None else None
        if i is not None:  # those ahead of the tick's own array match no token: a resend's duplicates
            self.c["forward_commands_unmatched"] += i
        elif q:
            i = len(q) - 1  # not gated: the newest one, as it would be taken on arrival
        else:
            return None
        v = q[i]
        del q[:i + 1]
        return v

    def take_message(self, t_ns: int):
        """The twist or trajectory stamped t_ns (None if none); older ones are dropped."""
        msg = self.iface_buf.pop(t_ns, None)
        for s in [s for s in self.iface_buf if s < t_ns]:
            del self.iface_buf[s]
        return msg
