"""Base-motion predictors over the MPC horizon (pure: numpy only).

All predictors share one interface (:class:`Predictor`): ``add_sample(t, p, quat_xyzw, v_body, w_body)`` with the
vessel's pose in ``world`` and its body-frame twist, ``predict(t, times) -> BasePrediction`` for absolute times
(normally t + k·t_c, k = 1..N_p), and an online measure of their own error at the horizon's end
(:meth:`Predictor.error_stats`): the prediction made at t for t + N_p·t_c is compared with the actual pose when a
sample at or after that time arrives.

* :class:`ARPredictor` - one autoregressive model per DoF, ridge-regularised least squares on a sliding window
  resampled on a fixed grid, refitted every ``refit_interval`` s. Attitude DoFs are the rotation vector relative
  to a slowly updated mean attitude (the window's quaternion mean, renewed at each refit): unlike roll/pitch/yaw
  it has no wrap-around and no gimbal singularity, and for wave motion (a few degrees about a mean heading) it
  is close to linear in the motion, so a linear AR model fits it as well as it fits heave or sway.
* :class:`HoldPredictor` (last pose, zero velocity) and :class:`ConstantVelocityPredictor` (last twist held):
  the naive references every predictor has to beat.
* :class:`OraclePredictor` - the true future read from a recorded track. NOT REALISABLE: for the 'oracle'
  controller, an upper bound on what prediction can buy.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from usv_arm_common.rotations import (matrix_to_quat, quat_conj, quat_mul, quat_normalize, quat_to_matrix,
                                      quat_to_rotvec, rotvec_to_quat, skew)

DOF_NAMES = ("x", "y", "z", "rx", "ry", "rz")


@dataclass
class BasePrediction:
    """The vessel's predicted motion at ``t`` (N,): pose in world, world velocity, body rates."""

    t: np.ndarray       # (N,)
    p: np.ndarray       # (N, 3) usv origin in world
    R: np.ndarray       # (N, 3, 3) usv -> world
    v_world: np.ndarray  # (N, 3) ṗ in world
    w_body: np.ndarray  # (N, 3) angular velocity in usv axes


@dataclass
class PredictorParams:
    kind: str = "ar"                 # 'ar' | 'hold' | 'cv' | 'ca'
    order: int = 8                   # AR order (lags per DoF)
    window_s: float = 20.0           # sliding fit window (s): several wave periods of the open sea
    sample_period_s: float = 0.02    # grid the history is resampled on before fitting (s)
    refit_interval_s: float = 1.0    # how often the AR coefficients are re-estimated (s)
    ridge: float = 1e-6              # ridge weight, relative to the mean diagonal of the normal matrix
    min_fit_s: float = 2.0           # history needed before the first fit; constant velocity until then
    # Velocities over the horizon (the velocity part of X_d): 'twist' = an AR model of the measured twist itself,
    # started from the newest twist; 'pose' = the derivative of the predicted poses (also the fallback when the
    # samples carry no twist). 'twist' predicts the velocity 7x better at 0.2 s (bench/predictor.py), yet the
    # closed loop is worse with it on the open sea (bench/sweep.py, README): perhaps because the MPC then gets
    # pose and velocity rows that disagree. Default 'pose' until that is understood.
    velocity_model: str = "pose"

    def __post_init__(self):
        if self.kind not in ("ar", "hold", "cv", "ca"):
            raise ValueError(f"predictor kind is {self.kind!r}; expected 'ar', 'hold', 'cv' or 'ca'")
        if self.velocity_model not in ("twist", "pose"):
            raise ValueError(f"predictor velocity_model is {self.velocity_model!r}; expected 'twist' or 'pose'")
        if not (isinstance(self.order, int) and self.order >= 1):
            raise ValueError(f"predictor order is {self.order!r}; expected an integer >= 1")
        for name in ("window_s", "sample_period_s", "refit_interval_s", "min_fit_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"predictor {name} is {getattr(self, name)!r}; expected a number > 0")
        if not self.ridge >= 0:
            raise ValueError(f"predictor ridge is {self.ridge!r}; expected a number >= 0")
        if self.window_s < (3 * self.order + 2) * self.sample_period_s or self.min_fit_s > self.window_s:
            raise ValueError(
                f"predictor window_s={self.window_s} too short for order={self.order} at sample_period_s="
                f"{self.sample_period_s} (need >= {(3 * self.order + 2) * self.sample_period_s:g} s and >= min_fit_s)")


def _right_jacobian(phi: np.ndarray) -> np.ndarray:
    """SO(3) right Jacobian J_r(φ) for each row of φ (N, 3): body rate ω = J_r(φ) φ̇ for R = R_mean·exp(φ)."""
    th = np.linalg.norm(phi, axis=1)
    K = skew(phi)
    small = th < 1e-6
    ths = np.where(small, 1.0, th)
    a = np.where(small, 0.5 - th**2 / 24.0, (1.0 - np.cos(ths)) / ths**2)
    b = np.where(small, 1.0 / 6.0 - th**2 / 120.0, (ths - np.sin(ths)) / ths**3)
    return np.eye(3) - a[:, None, None] * K + b[:, None, None] * (K @ K)


class Predictor:
    """Common part: history of raw samples, the horizon-end error bookkeeping, the current-state estimate."""

    name = "base"
    realisable = True

    def __init__(self, history_s: float = 1.0):
        self._history_s = float(history_s)
        cap = 256
        self._n = 0
        self._t = np.empty(cap)
        self._p = np.empty((cap, 3))
        self._q = np.empty((cap, 4))
        self._v = np.full((cap, 3), np.nan)   # body linear velocity (nan: not given)
        self._w = np.full((cap, 3), np.nan)   # body angular velocity
        self._a = np.full((cap, 3), np.nan)   # body linear (classical) acceleration, R^T p'' (nan: not given)
        self.rejected = 0                      # samples refused (non-finite, out of order)
        # horizon-end error: pending (target time, p_pred, q_pred)
        self._pending: deque = deque()
        self._err_n = 0
        self._err_sq = np.zeros(6)
        self._act_mean = np.zeros(6)
        self._act_m2 = np.zeros(6)
        self._q_err_ref = None

    # -- history ---------------------------------------------------------------------------------
    @property
    def n_samples(self) -> int:
        return self._n

    @property
    def last_time(self) -> float | None:
        return float(self._t[self._n - 1]) if self._n else None

    def add_sample(self, t, p, quat_xyzw, v_body=None, w_body=None, a_body=None) -> bool:
        """Append one base sample (stamp order). Returns False (and counts it) for non-finite or old samples.

        a_body (R^T p'', the bag's AccelStamped linear part) is kept for the constant-acceleration predictor
        ('ca'); the others do not use it (bench/predictor.py and bench/sweep.py compare them, README).
        """
        t = float(t)
        p = np.asarray(p, dtype=float).reshape(3)
        q = np.asarray(quat_xyzw, dtype=float).reshape(4)
        vb = np.full(3, np.nan) if v_body is None else np.asarray(v_body, dtype=float).reshape(3)
        ab = np.full(3, np.nan) if a_body is None else np.asarray(a_body, dtype=float).reshape(3)
        wb = np.full(3, np.nan) if w_body is None else np.asarray(w_body, dtype=float).reshape(3)
        qn = np.linalg.norm(q)
        bad = not (math.isfinite(t) and np.all(np.isfinite(p)) and np.all(np.isfinite(q)) and qn > 1e-9)
        bad = bad or (v_body is not None and not np.all(np.isfinite(vb)))
        bad = bad or (w_body is not None and not np.all(np.isfinite(wb)))
        bad = bad or (a_body is not None and not np.all(np.isfinite(ab)))
        if bad or (self._n and t <= self._t[self._n - 1]):
            self.rejected += 1
            return False
        q = q / qn
        if self._n and np.dot(q, self._q[self._n - 1]) < 0:  # keep the quaternion sequence continuous
            q = -q
        self._append(t, p, q, vb, wb, ab)
        self._on_sample()
        self._score_pending()
        return True

    def _append(self, t, p, q, vb, wb, ab):
        if self._n == self._t.size:
            # drop what no window needs, else grow
            keep = self._t[: self._n] >= self._t[self._n - 1] - self._history_s
            start = int(np.argmax(keep)) if keep.any() else self._n - 1
            if start > self._n // 4:
                for a in (self._t, self._p, self._q, self._v, self._w, self._a):
                    a[: self._n - start] = a[start: self._n]
                self._n -= start
            else:
                for name in ("_t", "_p", "_q", "_v", "_w", "_a"):
                    a = getattr(self, name)
                    b = np.empty((2 * a.shape[0],) + a.shape[1:])
                    b[: self._n] = a[: self._n]
                    setattr(self, name, b)
        i = self._n
        self._t[i], self._p[i], self._q[i], self._v[i], self._w[i], self._a[i] = t, p, q, vb, wb, ab
        self._n += 1

    def _on_sample(self):
        pass

    def _interp_pose(self, times: np.ndarray):
        """Recorded pose at times within the history (linear in position, normalised lerp in attitude)."""
        t = self._t[: self._n]
        j = np.clip(np.searchsorted(t, times, side="right"), 1, self._n - 1)
        t0, t1 = t[j - 1], t[j]
        a = np.clip((times - t0) / np.where(t1 > t0, t1 - t0, 1.0), 0.0, 1.0)[:, None]
        p = self._p[j - 1] * (1 - a) + self._p[j] * a
        q = quat_normalize(self._q[j - 1] * (1 - a) + self._q[j] * a)
        return p, q

    def _last_twist(self):
        """(v_world, w_body) of the newest sample; finite differences where the twist was not given."""
        i = self._n - 1
        R = quat_to_matrix(self._q[i])
        v = self._v[i]
        w = self._w[i]
        if not np.all(np.isfinite(v)) or not np.all(np.isfinite(w)):
            if self._n >= 2:
                dt = self._t[i] - self._t[i - 1]
                v_w = (self._p[i] - self._p[i - 1]) / dt
                w_fd = quat_to_rotvec(quat_mul(quat_conj(self._q[i - 1]), self._q[i])) / dt
            else:
                v_w, w_fd = np.zeros(3), np.zeros(3)
            v_world = R @ v if np.all(np.isfinite(v)) else v_w
            w = w if np.all(np.isfinite(w)) else w_fd
            return v_world, w
        return R @ v, w

    # -- prediction ------------------------------------------------------------------------------
    def predict(self, t: float, times) -> BasePrediction:
        """Predicted base motion at the absolute ``times``; the last time's pose is kept for error scoring."""
        if self._n == 0:
            raise RuntimeError(f"{self.name} predictor: no base sample yet")
        times = np.atleast_1d(np.asarray(times, dtype=float))
        pred = self._predict(float(t), times)
        self._pending.append((float(times[-1]), pred.p[-1].copy(), matrix_to_quat(pred.R[-1])))
        self._score_pending()
        return pred

    def current(self, t: float) -> BasePrediction:
        """The base state at t from the newest sample (constant velocity over the gap since it), not scored."""
        return self._cv(np.atleast_1d(float(t)))

    def _predict(self, t: float, times: np.ndarray) -> BasePrediction:
        raise NotImplementedError

    def _cv(self, times: np.ndarray) -> BasePrediction:
        i = self._n - 1
        v_world, w = self._last_twist()
        dt = times - self._t[i]
        p = self._p[i] + dt[:, None] * v_world
        q = quat_mul(self._q[i], rotvec_to_quat(dt[:, None] * w))
        n = times.size
        return BasePrediction(times, p, quat_to_matrix(q), np.tile(v_world, (n, 1)), np.tile(w, (n, 1)))

    # -- error at the horizon's end ---------------------------------------------------------------
    def _score_pending(self):
        if not self._pending or self._n == 0:
            return
        t_last = self._t[self._n - 1]
        ready = []
        while self._pending and self._pending[0][0] <= t_last:
            ready.append(self._pending.popleft())
        if not ready:
            return
        tt = np.array([r[0] for r in ready])
        if tt[-1] < self._t[0]:
            return
        p_act, q_act = self._interp_pose(tt)
        if self._q_err_ref is None:  # attitude DoFs measured from the first scored attitude (fixed)
            self._q_err_ref = q_act[0].copy()
        q_ref = self._q_err_ref
        for (ti, p_pred, q_pred), pa, qa in zip(ready, p_act, q_act):
            if ti < self._t[0]:
                continue
            err = np.concatenate([pa - p_pred, quat_to_rotvec(quat_mul(quat_conj(q_pred), qa))])
            act = np.concatenate([pa, quat_to_rotvec(quat_mul(quat_conj(q_ref), qa))])
            self._err_n += 1
            self._err_sq += err**2
            d = act - self._act_mean
            self._act_mean += d / self._err_n
            self._act_m2 += d * (act - self._act_mean)

    def error_stats(self, std_floor: float = 1e-6) -> dict:
        """Running horizon-end error: RMSE and NRMSE (RMSE / std of the actual motion) per DoF and overall.

        DoFs whose motion std is below ``std_floor`` have no meaningful NRMSE (nan) and are left out of the
        overall figure, the RMS of the per-DoF NRMSEs.
        """
        n = self._err_n
        if n < 2:
            nan6 = np.full(6, np.nan)
            return {"n": n, "rmse": nan6, "nrmse": nan6, "nrmse_overall": float("nan"),
                    "rmse_position": float("nan"), "rmse_attitude": float("nan")}
        rmse = np.sqrt(self._err_sq / n)
        std = np.sqrt(self._act_m2 / n)
        nrmse = np.where(std > std_floor, rmse / np.maximum(std, std_floor), np.nan)
        good = np.isfinite(nrmse)
        overall = float(np.sqrt(np.mean(nrmse[good] ** 2))) if good.any() else float("nan")
        return {"n": n, "rmse": rmse, "nrmse": nrmse, "nrmse_overall": overall,
                "rmse_position": float(np.sqrt(np.sum(self._err_sq[:3]) / n)),
                "rmse_attitude": float(np.sqrt(np.sum(self._err_sq[3:]) / n))}


class HoldPredictor(Predictor):
    """Naive: the base stays where it was last seen, at rest."""

    name = "hold"

    def _predict(self, t, times):
        i = self._n - 1
        n = times.size
        R = np.broadcast_to(quat_to_matrix(self._q[i]), (n, 3, 3)).copy()
        return BasePrediction(times, np.tile(self._p[i], (n, 1)), R, np.zeros((n, 3)), np.zeros((n, 3)))


class ConstantVelocityPredictor(Predictor):
    """Naive: the last twist (world linear velocity, body rates) is held over the horizon."""

    name = "cv"

    def _predict(self, t, times):
        return self._cv(times)


class ConstantAccelerationPredictor(Predictor):
    """Naive: the last twist and acceleration held over the horizon (the bag's linear acceleration; the angular
    one from the last two body rates). Falls back to constant velocity without an acceleration."""

    name = "ca"

    def _predict(self, t, times):
        i = self._n - 1
        a_b = self._a[i]
        if self._n < 2 or not np.all(np.isfinite(a_b)):
            return self._cv(times)
        v_world, w = self._last_twist()
        R0 = quat_to_matrix(self._q[i])
        a_world = R0 @ a_b
        w_prev = self._w[i - 1]
        dt_s = self._t[i] - self._t[i - 1]
        dw = (w - w_prev) / dt_s if np.all(np.isfinite(w_prev)) and dt_s > 0 else np.zeros(3)
        dt = (times - self._t[i])[:, None]
        p = self._p[i] + dt * v_world + 0.5 * dt * dt * a_world
        q = quat_mul(self._q[i], rotvec_to_quat(dt * w + 0.5 * dt * dt * dw))
        return BasePrediction(times, p, quat_to_matrix(q), v_world + dt * a_world, w + dt * dw)


class ARPredictor(Predictor):
    """Per-DoF AR(order) model on a fixed-rate resampled sliding window (see the module docstring)."""

    name = "ar"

    def __init__(self, params: PredictorParams | None = None):
        self.params = params or PredictorParams()
        pr = self.params
        super().__init__(history_s=pr.window_s + (pr.order + 2) * pr.sample_period_s)
        self._q_mean = None          # mean attitude (xyzw) the attitude DoFs are measured from
        self._coef = None            # (6, order) AR coefficients of the pose DoFs
        self._icpt = None            # (6,) intercepts
        self._coef_v = None          # (6, order) of the twist [ṗ world; ω body] (velocity_model 'twist')
        self._icpt_v = None
        self._t_fit = -math.inf
        self.fits = 0
        self.fallbacks = 0           # predictions made by constant velocity (warm-up, gaps, unstable fit)

    @property
    def fitted(self) -> bool:
        return self._coef is not None

    def _on_sample(self):
        pr = self.params
        t_last = self._t[self._n - 1]
        if t_last - self._t_fit >= pr.refit_interval_s and t_last - self._t[0] >= pr.min_fit_s:
            self._fit()

    def _dof(self, p, q):
        """Pose (N,3), (N,4) -> the 6 AR DoFs relative to the mean attitude."""
        return np.hstack([p, quat_to_rotvec(quat_mul(quat_conj(self._q_mean), q))])

    def _fit(self):
        pr = self.params
        t_last = self._t[self._n - 1]
        span = min(pr.window_s, t_last - self._t[0])
        m = int(span / pr.sample_period_s) + 1
        grid = t_last - pr.sample_period_s * np.arange(m - 1, -1, -1)
        p, q = self._interp_pose(grid)
        qm = q.sum(axis=0)  # quaternion mean (sequence already sign-continuous)
        self._q_mean = qm / np.linalg.norm(qm)
        self._coef, self._icpt = self._fit_ar(self._dof(p, q))
        # The twist's own AR model (velocity_model 'twist'): only if every sample of the window carried one.
        self._coef_v = self._icpt_v = None
        if pr.velocity_model == "twist":
            tv = self._twist_dof(grid)
            if tv is not None:
                self._coef_v, self._icpt_v = self._fit_ar(tv)
        self._t_fit = t_last
        self.fits += 1

    def _fit_ar(self, x: np.ndarray):
        """Ridge least squares of x[n] = Σ_i a_i x[n-i] + c per column of x (m, D). Returns (D, order), (D,)."""
        pr = self.params
        k = pr.order
        m, D = x.shape
        rows = m - k
        coef = np.zeros((D, k))
        icpt = np.zeros(D)
        for d in range(D):
            xd = x[:, d]
            # regressors: x[n-1] .. x[n-k] and 1
            X = np.empty((rows, k + 1))
            for i in range(k):
                X[:, i] = xd[k - 1 - i: m - 1 - i]
            X[:, k] = 1.0
            y = xd[k:]
            A = X.T @ X
            lam = pr.ridge * max(np.trace(A[:k, :k]) / k, 1e-12)
            A[np.arange(k), np.arange(k)] += lam
            try:
                sol = np.linalg.solve(A, X.T @ y)
            except np.linalg.LinAlgError:
                sol = np.linalg.lstsq(A, X.T @ y, rcond=None)[0]
            coef[d], icpt[d] = sol[:k], sol[k]
        return coef, icpt

    def _twist_dof(self, times: np.ndarray):
        """The measured twist at ``times`` as 6 smooth signals [ṗ in world; ω in usv axes], or None if the
        history lacks a twist there. World ṗ (not the body-frame Rᵀṗ of the message): the MPC needs ṗ, and in
        world the wave motion's velocity is as narrow-band as its position."""
        t = self._t[: self._n]
        j = np.clip(np.searchsorted(t, times, side="right"), 1, self._n - 1)
        lo = max(int(j.min()) - 1, 0)
        if not (np.all(np.isfinite(self._v[lo: self._n])) and np.all(np.isfinite(self._w[lo: self._n]))):
            return None
        t0, t1 = t[j - 1], t[j]
        a = np.clip((times - t0) / np.where(t1 > t0, t1 - t0, 1.0), 0.0, 1.0)[:, None]
        v_w = np.einsum("nij,nj->ni", quat_to_matrix(self._q[lo: self._n]), self._v[lo: self._n])
        v = v_w[j - 1 - lo] * (1 - a) + v_w[j - lo] * a
        w = self._w[j - 1] * (1 - a) + self._w[j] * a
        return np.hstack([v, w])

    @staticmethod
    def _run_ar(x0: np.ndarray, coef: np.ndarray, icpt: np.ndarray, steps: int) -> np.ndarray:
        """x0 (k+1, D) known points, oldest first; returns (k+1+steps, D) with the AR recursion appended."""
        k = coef.shape[1]
        x = np.empty((x0.shape[0] + steps, x0.shape[1]))
        x[: x0.shape[0]] = x0
        for j in range(x0.shape[0], x.shape[0]):
            past = x[j - 1: j - 1 - k: -1]  # lags 1..k (j - 1 - k >= 0 always)
            x[j] = np.einsum("dk,kd->d", coef, past) + icpt
        return x

    def _predict(self, t, times):
        pr = self.params
        k = pr.order
        dt = pr.sample_period_s
        t_a = min(t, self._t[self._n - 1])  # anchor: the newest pose we know (never beyond it)
        if not self.fitted or t_a - (k + 1) * dt < self._t[0]:
            self.fallbacks += 1
            return self._cv(times)
        # one step beyond the last time, so the velocity there is a central difference too
        steps = max(1, int(math.ceil((times[-1] - t_a) / dt - 1e-9))) + 1
        lag_t = t_a - dt * np.arange(k, -1, -1)  # k+1 known points: oldest .. t_a (one spare for the gradient)
        p, q = self._interp_pose(lag_t)
        x = self._run_ar(self._dof(p, q), self._coef, self._icpt, steps)
        if not np.all(np.isfinite(x)) or np.abs(x[k + 1:, 3:]).max() > np.pi:
            self.fallbacks += 1  # an unstable fit: do not let it steer the arm
            return self._cv(times)
        tg = t_a + dt * np.arange(-k, steps + 1)
        X = np.stack([np.interp(times, tg, x[:, d]) for d in range(6)], axis=1)
        qq = quat_mul(self._q_mean, rotvec_to_quat(X[:, 3:]))
        v_world = w_body = None
        if self._coef_v is not None:
            # Velocities from the twist's own AR model, started from the measured twist: at short horizons it
            # is the measurement itself, not a finite difference of the pose grid (bench/predictor.py: at
            # 0.05 s this halves the velocity error of the open sea).
            tv = self._twist_dof(lag_t)
            if tv is not None:
                xv = self._run_ar(tv, self._coef_v, self._icpt_v, steps)
                if np.all(np.isfinite(xv)):
                    V = np.stack([np.interp(times, tg, xv[:, d]) for d in range(6)], axis=1)
                    v_world, w_body = V[:, :3], V[:, 3:]
        if v_world is None:
            xd = np.gradient(x, dt, axis=0)
            Xd = np.stack([np.interp(times, tg, xd[:, d]) for d in range(6)], axis=1)
            v_world = Xd[:, :3]
            w_body = np.einsum("nij,nj->ni", _right_jacobian(X[:, 3:]), Xd[:, 3:])
        return BasePrediction(times, X[:, :3], quat_to_matrix(qq), v_world, w_body)


class OraclePredictor(Predictor):
    """NOT REALISABLE - the true future base motion read from a recorded track (upper bound for 'oracle').

    ``track`` is a usv_motion_player.base_motion.BaseMotionTrack (``sample(t)`` -> dict of p, quat, v_body,
    w_body at bag-relative times);
    ``time_offset`` maps controller time to track time (t_track = t + time_offset).
    """

    name = "oracle"
    realisable = False

    def __init__(self, track, time_offset: float = 0.0):
        super().__init__(history_s=1.0)
        self.track = track
        self.time_offset = float(time_offset)

    def truth(self, times: np.ndarray) -> BasePrediction:
        times = np.atleast_1d(np.asarray(times, dtype=float))
        s = self.track.sample(times + self.time_offset)
        p, q, vb, wb = (np.asarray(s[k], dtype=float).reshape(times.size, -1) for k in ("p", "quat", "v_body", "w_body"))
        R = quat_to_matrix(q)
        return BasePrediction(times, p, R, np.einsum("nij,nj->ni", R, vb), wb)

    def predict(self, t: float, times) -> BasePrediction:
        return self.truth(times)  # exact by construction: nothing to score

    def current(self, t: float) -> BasePrediction:
        return self.truth(np.atleast_1d(float(t)))


def make_predictor(params: PredictorParams) -> Predictor:
    if params.kind == "ar":
        return ARPredictor(params)
    if params.kind == "hold":
        return HoldPredictor()
    if params.kind == "ca":
        return ConstantAccelerationPredictor()
    return ConstantVelocityPredictor()
