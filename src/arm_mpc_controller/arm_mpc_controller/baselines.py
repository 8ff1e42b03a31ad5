"""IK baselines the MPC is compared with: pure numpy (no rclpy).

Both take the 6x7 Jacobian of end_effector_link in base_link and the pose error
e = [p_ref - p, log(R_ref R_0ᵀ)] in base_link axes (:func:`pose_error`), and return joint velocities u (7,).

* :class:`JacobianTransposeIK` -- the paper's baseline: u = Jᵀ K e, no feed-forward, saturated at the joint
  velocity limits (which the arm enforces anyway) and nothing else: the paper bounds "the augment of each step"
  for its MPC only. ``du_max`` gives it that bound too (parameter ik_rate_limited), to show what it does.
* :class:`DampedLeastSquaresIK` -- the strong baseline, resolved-rate control as MoveIt Servo does it:
  u = Jᵀ(JJᵀ + λ²I)⁻¹(ẋ_ref + K e), saturated and rate-limited (Servo limits accelerations too).

Saturation scales the whole vector down by its worst joint (u ← u / max_i(|u_i| / u_max_i) when that exceeds 1)
instead of clipping joint by joint: clipping changes the direction of the end-effector motion (the arm would
move off the line to its target), scaling only slows it down.

Gains: from a two-sided search, ``.venv/bin/python bench/ik_gain.py --law ik|dls`` (the pure closed loop with the
nodes' parameters, both sea states, three seeds, each world; docs/comparison.md has its tables and the stability
edge). The defaults below are the ideal world's choice; config/worlds/realistic.yaml sets that world's.
  JT (K_pos, K_rot): (160, 60) in the ideal world, edge at (250, 60) and (160, 120); (100, 30) in the realistic
      world, edge at (160, 60) and (250, 30). The rotational directions are the fast ones (JJᵀ's eigenvalues there
      are ~3, against ~0.1 for translation), so K_rot is the one that meets the edge first. With the MPC's Δu
      limit the high gains fall into a limit cycle (the search with --rate-limited).
  DLS K [1/s]: 15 in both worlds, edge at 30 in the realistic one.
"""
from __future__ import annotations

import numpy as np

from .mpc import MPCParams
from .reference import so3_log

# Defaults from the procedure in the module docstring.
JT_GAIN_POS = 160.0  # [1/(s m^2)]: Jᵀ's position rows are in m, so u = Jᵀ K e is in rad/s
JT_GAIN_ROT = 60.0  # [1/(s rad)] on the rotation-vector error
DLS_GAIN = 15.0  # [1/s]: first-order error dynamics ė = -K e when nothing saturates
DLS_DAMPING = 0.02  # λ [m]: keeps (JJᵀ + λ²I) well conditioned near singularities
# Default bounds: the MPC's (the Gen3's limits from usv_arm_common.model, the rate limit a_max·t_c at its default
# t_c); the controllers pass their own.
_U_MAX, _DU_MAX = MPCParams.u_max, MPCParams.du_max


def pose_error(p, R, p_ref, R_ref) -> np.ndarray:
    """e = [p_ref - p, log(R_ref Rᵀ)] (6,), all in the frame p and R are given in (base_link)."""
    return np.concatenate([np.asarray(p_ref, float) - np.asarray(p, float),
                           so3_log(np.asarray(R_ref, float) @ np.asarray(R, float).T)])


def scale_to_limits(u: np.ndarray, u_max: np.ndarray) -> np.ndarray:
    """u scaled down (direction kept) so that every |u_i| <= u_max_i; unchanged if already inside."""
    s = float(np.max(np.abs(u) / u_max))
    return u / s if s > 1.0 else u


def _vec(v, n, name):
    a = np.asarray(v, dtype=float).reshape(-1)
    if a.size == 1:
        a = np.full(n, float(a[0]))
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: expected {n} finite values, got {v!r}")
    return a


class _Baseline:
    def __init__(self, u_max, du_max=None):
        self.u_max = np.asarray(u_max, dtype=float).reshape(-1)
        if self.u_max.size == 0 or not np.all(np.isfinite(self.u_max) & (self.u_max > 0)):
            raise ValueError(f"u_max: expected finite joint velocity limits > 0, got {u_max!r}")
        self.n = self.u_max.size
        self.du_max = None if du_max is None else _vec(du_max, self.n, "du_max")
        if self.du_max is not None and np.any(self.du_max <= 0):
            raise ValueError(f"du_max: expected values > 0, got {du_max!r}")
        self.saturations = 0  # commands scaled down to the velocity limits
        self.rate_limits = 0  # commands slowed by the rate limit
        self.rejected_inputs = 0  # non-finite inputs answered with a safe command

    def _finish(self, u, u_prev):
        """Saturate (direction kept), then rate-limit from u_prev (direction of the change kept).

        The rate-limited command is a convex combination of u_prev and the saturated u, so it stays inside
        ±u_max whenever u_prev does (u_prev is clipped into ±u_max first).
        """
        s = scale_to_limits(u, self.u_max)
        self.saturations += s is not u
        if self.du_max is None or u_prev is None:
            return s
        u_prev = np.clip(np.asarray(u_prev, dtype=float), -self.u_max, self.u_max)
        d = s - u_prev
        k = float(np.max(np.abs(d) / self.du_max))
        if k > 1.0:
            self.rate_limits += 1
            return u_prev + d / k
        return s

    def _safe(self, u_prev):
        """Answer to non-finite input: stop, ramped at the rate limit if there is one."""
        self.rejected_inputs += 1
        if u_prev is None or self.du_max is None or not np.all(np.isfinite(u_prev)):
            return np.zeros(self.n)
        u_prev = np.clip(np.asarray(u_prev, dtype=float), -self.u_max, self.u_max)
        return u_prev - np.clip(u_prev, -self.du_max, self.du_max)

    @staticmethod
    def _null_space(J, u_null, lam: float = 0.0):
        """(I - J⁺J) u_null, with J⁺ = Jᵀ(JJᵀ + λ²I)⁻¹: a secondary joint motion that leaves the task alone.

        On the 7-DoF arm the 6-D task leaves one self-motion free; without a secondary task the redundancy
        drifts over a cyclic path (the minimum-norm solution does not return to its start) towards limits.
        """
        if u_null is None:
            return 0.0
        u_null = np.asarray(u_null, dtype=float).reshape(-1)
        if u_null.shape != (J.shape[1],) or not np.all(np.isfinite(u_null)):
            return 0.0
        Jp = J.T @ np.linalg.solve(J @ J.T + lam * lam * np.eye(6), np.eye(6))
        return u_null - Jp @ (J @ u_null)

    def _check(self, J, e, xdot_ref):
        J = np.asarray(J, dtype=float)
        e = np.asarray(e, dtype=float).reshape(-1)
        if J.shape != (6, self.n) or e.shape != (6,):
            raise ValueError(f"{type(self).__name__}.command: J must be (6, {self.n}) and e (6,), "
                             f"got {J.shape} and {e.shape}")
        xd = np.zeros(6) if xdot_ref is None else np.asarray(xdot_ref, dtype=float).reshape(-1)
        if xd.shape != (6,):
            raise ValueError(f"{type(self).__name__}.command: xdot_ref must be (6,), got {xd.shape}")
        ok = np.all(np.isfinite(J)) and np.all(np.isfinite(e)) and np.all(np.isfinite(xd))
        return J, e, xd, ok


class JacobianTransposeIK(_Baseline):
    """The paper's IK baseline: u = Jᵀ diag(K_pos, K_pos, K_pos, K_rot, K_rot, K_rot) e, saturated.

    No reference feed-forward (``xdot_ref`` is accepted and ignored, as in the paper). ``du_max`` is optional
    (None: no rate limit, the paper's baseline; given: the MPC's Δu bound as well).
    """

    def __init__(self, gain_pos: float = JT_GAIN_POS, gain_rot: float = JT_GAIN_ROT,
                 u_max=_U_MAX, du_max=None):
        super().__init__(u_max, du_max)
        if not (np.isfinite(gain_pos) and np.isfinite(gain_rot) and gain_pos >= 0 and gain_rot >= 0):
            raise ValueError(f"JacobianTransposeIK: gains must be finite and >= 0, got {gain_pos}, {gain_rot}")
        self.K = np.array([gain_pos] * 3 + [gain_rot] * 3, dtype=float)

    def command(self, J, e, xdot_ref=None, u_prev=None, u_null=None) -> np.ndarray:
        J, e, _, ok = self._check(J, e, xdot_ref)
        if not ok:
            return self._safe(u_prev)
        return self._finish(J.T @ (self.K * e) + self._null_space(J, u_null), u_prev)


class DampedLeastSquaresIK(_Baseline):
    """Resolved-rate control with feed-forward: u = Jᵀ(JJᵀ + λ²I)⁻¹(ẋ_ref + K e), saturated, rate-limited.

    λ is fixed (``damping``) when ``manipulability_threshold`` is 0; otherwise it grows as the manipulability
    w = sqrt(det(JJᵀ)) falls below the threshold w0: λ² = damping² (1 - w/w0)² (Nakamura-Hanafusa), so the
    arm tracks exactly where it is well conditioned and stays bounded near singularities.
    """

    def __init__(self, gain=DLS_GAIN, damping: float = DLS_DAMPING, u_max=_U_MAX, du_max=_DU_MAX,
                 manipulability_threshold: float = 0.0):
        super().__init__(u_max, du_max)
        self.K = _vec(gain, 6, "gain")
        if np.any(self.K < 0) or not (np.isfinite(damping) and damping >= 0):
            raise ValueError(f"DampedLeastSquaresIK: gain and damping must be >= 0, got {gain!r}, {damping!r}")
        if not (np.isfinite(manipulability_threshold) and manipulability_threshold >= 0):
            raise ValueError(f"manipulability_threshold must be >= 0, got {manipulability_threshold!r}")
        self.damping = float(damping)
        self.w0 = float(manipulability_threshold)
        self.last_lambda = self.damping

    def damping_for(self, J) -> float:
        if self.w0 <= 0:
            return self.damping
        w = float(np.sqrt(max(np.linalg.det(J @ J.T), 0.0)))
        return self.damping * max(0.0, 1.0 - w / self.w0)

    def command(self, J, e, xdot_ref=None, u_prev=None, u_null=None) -> np.ndarray:
        J, e, xd, ok = self._check(J, e, xdot_ref)
        if not ok:
            return self._safe(u_prev)
        lam = self.damping_for(J)
        self.last_lambda = lam
        v = xd + self.K * e
        u = J.T @ np.linalg.solve(J @ J.T + lam * lam * np.eye(6), v)
        return self._finish(u + self._null_space(J, u_null, lam), u_prev)
