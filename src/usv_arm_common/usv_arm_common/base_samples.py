"""The base motion the simulator holds: truth samples by stamp, interpolated to any sim time (pure: numpy, no rclpy).

sim_node feeds it from /usv/truth/{pose,twist,accel} (each complete triple of a stamp one sample, built by
:func:`base_state_from_fields`) and asks it for the base at every physics step, every tick's end-effector pose and
every hull-sensor sample; the closed loop without ROS (experiment.closed_loop,
experiment.world_loop) feeds it the same samples with the same stamps (usv_motion_player.playback's, as the player
publishes them), so both get the base bit for bit alike.

Interpolation (:meth:`BaseSampleBuffer.interpolate`): linear in the fraction (t − t0)/(t1 − t0) of integer
nanoseconds for p, v_body, w_body, a_body, dw_body; the attitude on SO(3) along the relative rotation's axis
(exact for a constant rate), clamped to the first and the newest sample. :meth:`BaseSampleBuffer.at` adds the
staleness rule: past the newest sample by more than the limit, or inside a gap of the record longer than it, the
base is held still at the sample before (flagged).
"""
from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field

import numpy as np

from .rotations import quat_xyzw_matrix, skew

_EYE3 = np.eye(3)

# world is ENU (z up): gravity points down its z.
GRAVITY = np.array([0.0, 0.0, -9.81])



@dataclass
class BaseState:
    """Motion of the ``usv`` frame in ``world`` (docs/interfaces.md §Base motion).

    p: origin position in world (3,); R: rotation usv -> world (3, 3);
    v_body = Rᵀ ṗ; w_body = ω in usv axes; a_body = Rᵀ p̈ (classical, not specific force);
    dw_body = ω̇ in usv axes (the time derivative of w_body's components).
    """

    p: np.ndarray = field(default_factory=lambda: np.zeros(3))
    R: np.ndarray = field(default_factory=lambda: np.eye(3))
    v_body: np.ndarray = field(default_factory=lambda: np.zeros(3))
    w_body: np.ndarray = field(default_factory=lambda: np.zeros(3))
    a_body: np.ndarray = field(default_factory=lambda: np.zeros(3))
    dw_body: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def is_finite(self) -> bool:
        return all(np.all(np.isfinite(x)) for x in (self.p, self.R, self.v_body, self.w_body, self.a_body, self.dw_body))

    def held(self) -> "BaseState":
        """The same pose, at rest (what the sim uses when base motion goes stale)."""
        return BaseState(p=self.p.copy(), R=self.R.copy())




def base_state_from_fields(pose, twist, accel) -> BaseState:
    """A BaseState of one truth sample as the messages carry it: pose (x, y, z, qx, qy, qz, qw) in world, twist
    (v_body, w_body) and accel (a_body, dw_body), six numbers each, usv axes."""
    x, y, z, qx, qy, qz, qw = (float(a) for a in pose)
    tw = [float(a) for a in twist]
    ac = [float(a) for a in accel]
    return BaseState(p=np.array([x, y, z]), R=quat_xyzw_matrix(qx, qy, qz, qw), v_body=np.array(tw[:3]),
                     w_body=np.array(tw[3:]), a_body=np.array(ac[:3]), dw_body=np.array(ac[3:]))


class BaseSampleBuffer:
    """Base samples (stamp [ns], BaseState) in increasing stamp order, and the base at any sim time from them.

    stale_ns: how far past the newest sample (and how long a gap between two) the base is still interpolated,
    not held (sim_node's base_stale_s)."""

    def __init__(self, stale_ns: int):
        self.stale_ns = int(stale_ns)
        self.t: list[int] = []
        self.s: list[BaseState] = []
        self._slerp_key, self._slerp = None, None  # the rotation axis of the pair of samples last used

    def __len__(self) -> int:
        return len(self.t)

    @property
    def newest_ns(self) -> int | None:
        return self.t[-1] if self.t else None

    def add(self, stamp_ns: int, state: BaseState) -> None:
        """Append a sample; its stamp must be after the newest (the caller skips one that is not)."""
        if self.t and stamp_ns <= self.t[-1]:
            raise ValueError(f"base sample stamped {stamp_ns} ns is not after the newest ({self.t[-1]} ns)")
        self.t.append(int(stamp_ns))
        self.s.append(state)

    def forget_before(self, t_ns: int) -> None:
        """Drop the samples before t_ns but the last one at or before it (the interpolation needs no others)."""
        cut = bisect.bisect_left(self.t, t_ns) - 1
        if cut > 0:
            del self.t[:cut], self.s[:cut]

    def at(self, t_ns: int) -> tuple[BaseState, bool]:
        """(the base at sim time t, whether it is stale): interpolated, or held still past the newest sample or
        inside a gap of the record longer than the staleness limit (where the motion is unknown)."""
        if not self.t:
            return BaseState(), True
        if t_ns > self.t[-1] + self.stale_ns:
            return self.s[-1].held(), True
        i = bisect.bisect_right(self.t, t_ns)
        if 0 < i < len(self.t) and self.t[i] - self.t[i - 1] > self.stale_ns and t_ns - self.t[i - 1] > self.stale_ns:
            return self.s[i - 1].held(), True
        return self.interpolate(t_ns), False

    def interpolate(self, t_ns: int) -> BaseState:
        """The samples interpolated at t (clamped to the first and the newest sample)."""
        i = bisect.bisect_right(self.t, t_ns)
        if i == 0:
            return self.s[0]
        if i == len(self.t):
            return self.s[-1]
        t0, t1 = self.t[i - 1], self.t[i]
        a, b = self.s[i - 1], self.s[i]
        f = (t_ns - t0) / (t1 - t0)
        # Rotation: interpolate on SO(3) along the relative rotation's axis (exact for constant rate).
        # The axis depends on the pair of samples only: computed once per pair, not once per physics step.
        if self._slerp_key != (t0, t1):
            R_rel = a.R.T @ b.R
            # math.acos, not rotations.rotation_angle: a scalar on the sim's hot path (numpy rounds differently)
            ang = math.acos(max(-1.0, min(1.0, (np.trace(R_rel) - 1.0) / 2.0)))
            K = KK = None
            if ang >= 1e-9:
                k = np.array([R_rel[2, 1] - R_rel[1, 2], R_rel[0, 2] - R_rel[2, 0], R_rel[1, 0] - R_rel[0, 1]])
                k /= 2.0 * math.sin(ang)
                K = skew(k)
                KK = K @ K
            self._slerp_key, self._slerp = (t0, t1), (ang, K, KK)
        ang, K, KK = self._slerp
        if K is None:
            R = a.R
        else:
            th = f * ang
            R = a.R @ (_EYE3 + math.sin(th) * K + (1 - math.cos(th)) * KK)
        lerp = lambda u, w: u + f * (w - u)  # noqa: E731
        return BaseState(p=lerp(a.p, b.p), R=R, v_body=lerp(a.v_body, b.v_body), w_body=lerp(a.w_body, b.w_body),
                         a_body=lerp(a.a_body, b.a_body), dw_body=lerp(a.dw_body, b.dw_body))


__all__ = ["GRAVITY", "BaseState", "BaseSampleBuffer", "base_state_from_fields"]
