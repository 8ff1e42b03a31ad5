"""The vessel's motion from a hull IMU and RTK GNSS: an error-state Kalman filter, as an INS / MRU does it.

Pure (numpy, Pinocchio's SO(3) maps, filterpy's Kalman filter): no rclpy. ``estimator_node`` is its ROS side.

Nominal state: the IMU's position p and velocity v in `world`, the attitude R (IMU = `usv` axes → world), the
accelerometer and gyro biases b_a, b_g. Error state (15): δp, δv, δθ (body-frame rotation error, R_true =
R·Exp(δθ)), δb_a, δb_g — the formulation of J. Solà, "Quaternion kinematics for the error-state Kalman filter"
(2017), §5–7. filterpy's ``KalmanFilter`` holds the error state and its covariance and does the predict and the
(Joseph-form) update; this module builds F, Q, H and the innovations, and injects the correction into the
nominal state after each update.

Strapdown (each IMU sample, Δt from consecutive stamps):
    ω = ω_m − b_g,  f = f_m − b_a,  a = R f + g,
    p ← p + v Δt + ½ a Δt²,  v ← v + a Δt,  R ← R Exp(ω Δt)
Aiding:
  * RTK GNSS (sensor_msgs/NavSatFix → `world` via the datum): the antenna at lever arm ℓ = r_ant − r_imu,
    z = p + R ℓ. A fix stamped s was measured at s − gnss_latency: its innovation uses the state stored at that
    time, and the correction is applied now (δp then = δp now − δv·latency, so H carries that term).
  * Without a fix (IMU only, or a GNSS outage) the position is not observable: pseudo-measurements of the vessel
    origin's mean position in `world`, once a second — 0 with no fix ever (the frame of the bags moves with the
    vessel's mean course, so the origin's mean position is 0), else its average over the fixes before the outage. Against the accelerometers' small noise this acts as a
    high-pass on the double-integrated acceleration, the "damped" vertical channel of an MRU: heave bounded,
    waves passed; the same for surge and sway. Its σ sets the cut-off (bench/estimator.py measures it).
  * Attitude without GNSS: gravity — the mean specific force is −Rᵀg, waves add zero-mean accelerations, taken as
    noise of `gravity_sigma` (body x and y only: the vertical one is heave).
  * Heading (heading_aiding 'mean_course', always): yaw pulled weakly towards 0 once a second, since world's x is
    the vessel's mean course. A vessel that turns needs a compass or a dual-antenna receiver instead.
Outputs (at each IMU sample, for the time it is stamped with): the pose of the vessel origin, its body velocity
and body acceleration, extrapolated over the IMU's own latency with the measured rates. A fix corrects the state
at once, but the output takes each correction in over `output_smoothing_s` (an exponential blend, its velocity the
blended position's derivative): a controller that differentiates or extrapolates the pose would otherwise see a
step of millimetres every 0.1 s, a velocity spike of tenths of a metre per second.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from usv_arm_common.base_samples import GRAVITY
from usv_arm_common.rotations import rpy_matrix, skew
from usv_arm_common.rotations import rotation_quat_xyzw  # noqa: F401  (estimator_node imports it from here)

_I3 = np.eye(3)


@dataclass(frozen=True)
class EstimatorParams:
    imu_lever_arm: tuple = (0.0, 0.0, 0.0)       # IMU position in usv [m]
    gnss_lever_arm: tuple = (0.0, 0.0, 0.0)      # antenna position in usv [m]
    imu_latency_s: float = 0.0                   # known IMU latency: outputs are extrapolated over it
    gnss_latency_s: float = 0.0                  # known GNSS latency: fixes are placed at stamp - latency
    gyro_noise_density: float = 1.2e-4           # [rad/s/√Hz]   (process noise of the filter)
    accel_noise_density: float = 6e-4            # [m/s²/√Hz]
    gyro_bias_random_walk: float = 1e-5          # [rad/s/√s]
    accel_bias_random_walk: float = 1e-4         # [m/s²/√s]
    initial_attitude_sigma: float = math.radians(5.0)   # roll and pitch
    initial_heading_sigma: float = math.radians(30.0)   # nothing sees the heading at the start
    initial_gyro_bias_sigma: float = math.radians(0.2)
    initial_accel_bias_sigma: float = 0.01           # [m/s²] what is left after the unit's calibration
    initial_position_sigma: float = 1.0
    initial_velocity_sigma: float = 0.5
    gnss_sigma_floor: float = 0.005              # the smallest σ a fix is trusted with [m]
    gnss_gate: float = 100.0                     # NIS above which a fix is rejected (3 dof; a start a few degrees off gives several σ for seconds)
    gnss_max_rejected: int = 10                  # this many rejected in a row: the next fix is taken ungated
    free_rate_hz: float = 1.0                    # rate of the no-GNSS pseudo-measurements
    free_position_sigma: float = 0.05            # [m] sets the heave high-pass (bench/estimator.py measured it)
    mean_position_tau_s: float = 30.0            # averaging time of the origin's mean position (an outage's target)
    outage_position_sigma: float = 1.0           # [m] the same pull in a GNSS outage (dead reckoning first)
    gravity_sigma: float = 1.0                   # [m/s²] wave accelerations seen as gravity-vector noise
    heading_aiding: str = "mean_course"          # 'mean_course' (yaw → 0 weakly) or 'none'
    heading_sigma: float = math.radians(2.0)     # the deck's yaw about its mean course is a fraction of this
    accel_lowpass_s: float = 0.02                # time constant of the angular acceleration output's filter
    history_s: float = 0.5                       # how far back a delayed fix can be placed
    output_smoothing_s: float = 0.3              # corrections reach the output over this time constant (0: at once)

    def __post_init__(self):
        if self.heading_aiding not in ("mean_course", "none"):
            raise ValueError(f"heading_aiding '{self.heading_aiding}': expected 'mean_course' or 'none'")


@dataclass
class Estimate:
    stamp_ns: int
    p: np.ndarray        # vessel origin in world
    R: np.ndarray        # usv -> world
    v_body: np.ndarray   # origin velocity, usv axes
    w_body: np.ndarray
    a_body: np.ndarray   # origin acceleration (Rᵀ p̈), usv axes
    dw_body: np.ndarray


class UsvStateEstimator:
    """Feed ``imu(stamp_ns, gyro, accel)`` and ``gnss(stamp_ns, position_world, sigma)`` in stamp order."""

    def __init__(self, params: EstimatorParams = EstimatorParams(), initial_rpy=None):
        self.prm = params
        self.r_imu = np.asarray(params.imu_lever_arm, float)
        self.ell = np.asarray(params.gnss_lever_arm, float) - self.r_imu
        # Imported here: filterpy loads scipy.stats (0.4 s), and the parameters (EstimatorParams, which every
        # world file's loading reads) need none of it.
        from filterpy.kalman import KalmanFilter

        self.kf = KalmanFilter(dim_x=15, dim_z=3)
        s = params
        self.kf.P = np.diag([s.initial_position_sigma ** 2] * 3 + [s.initial_velocity_sigma ** 2] * 3
                            + [s.initial_attitude_sigma ** 2] * 2 + [s.initial_heading_sigma ** 2]
                            + [s.initial_accel_bias_sigma ** 2] * 3
                            + [s.initial_gyro_bias_sigma ** 2] * 3)
        self.p = np.zeros(3)
        self.v = np.zeros(3)
        self.R = None if initial_rpy is None else rpy_matrix(initial_rpy)
        self.b_a = np.zeros(3)
        self.b_g = np.zeros(3)
        self.t_ns: int | None = None       # stamp of the newest IMU sample used
        self._w = np.zeros(3)
        self._dw = np.zeros(3)
        self._f = np.zeros(3)
        self._hist: deque = deque()        # (measured_ns, p, v, R) of the IMU samples
        self._off_p, self._off_v, self._off_th = np.zeros(3), np.zeros(3), np.zeros(3)  # output blending
        self._mean_p = np.zeros(3)         # the vessel origin's mean position (0 until fixes say otherwise)
        self._had_fix = False
        self._next_free_ns = 0
        self.gnss_ok_ns: int | None = None  # stamp of the newest accepted fix
        self.stats = {"imu_samples": 0, "gnss_fixes": 0, "gnss_rejected": 0, "gnss_no_fix": 0,
                      "gnss_resets": 0, "free_updates": 0, "nis_sum": 0.0, "nis_count": 0}
        self._rejected_streak = 0
        self._gnss_timeout_ns = 1_000_000_000  # no fix for 1 s: the position is free again (pseudo-measurements)

    # -- the filter ------------------------------------------------------------------------------------
    @property
    def initialised(self) -> bool:
        return self.R is not None and self.t_ns is not None

    def _inject(self):
        dx = self.kf.x.reshape(15)
        self.p = self.p + dx[0:3]
        self.v = self.v + dx[3:6]
        self.R = self.R @ pin.exp3(dx[6:9])
        if self.prm.output_smoothing_s > 0:  # the output does not jump with the state: it follows it over τ
            self._off_p -= dx[0:3]
            self._off_v -= dx[3:6]
            self._off_th -= dx[6:9]
        self.b_a = self.b_a + dx[9:12]
        self.b_g = self.b_g + dx[12:15]
        self.kf.x = np.zeros((15, 1))

    def _update(self, y, H, Rm, gate: float | None = None) -> float | None:
        """One update with innovation y; returns its NIS (None if gated out)."""
        P = self.kf.P
        S = H @ P @ H.T + Rm
        nis = float(y @ np.linalg.solve(S, y))
        if gate is not None and nis > gate:
            return None
        self.kf.dim_z = len(y)
        self.kf.update(y.reshape(-1, 1), R=Rm, H=H)
        self._inject()
        return nis

    def imu(self, stamp_ns: int, gyro, accel) -> Estimate:
        gyro = np.asarray(gyro, float)
        accel = np.asarray(accel, float)
        prm = self.prm
        if self.R is None:  # coarse levelling from the first specific force; yaw 0
            f = accel
            roll = math.atan2(f[1], f[2])
            pitch = math.atan2(-f[0], math.hypot(f[1], f[2]))
            self.R = rpy_matrix((roll, pitch, 0.0))
        if self.t_ns is None:
            self.p = self.R @ self.r_imu  # the vessel origin at world's origin until a fix says otherwise
            self.t_ns = stamp_ns
            self._next_free_ns = stamp_ns
            self._w = gyro - self.b_g
            self._f = accel - self.b_a
            self._store(stamp_ns)
            self.stats["imu_samples"] += 1
            return self.output()
        dt = (stamp_ns - self.t_ns) * 1e-9
        if dt <= 0:
            raise ValueError(f"IMU stamp {stamp_ns * 1e-9:.6f} s is not after the previous "
                             f"{self.t_ns * 1e-9:.6f} s")
        w = gyro - self.b_g
        f = accel - self.b_a
        # Midpoint rule: the rate and specific force of the interval are the means of its two samples (the end
        # sample alone puts the estimate half a sample period ahead of the motion).
        w_mid = 0.5 * (w + self._w)
        f_mid = 0.5 * (f + self._f)
        R = self.R
        dR = pin.exp3(w_mid * dt)
        a = 0.5 * (R + R @ dR) @ f_mid + GRAVITY
        self.p = self.p + self.v * dt + 0.5 * a * dt * dt
        self.v = self.v + a * dt
        self.R = R @ dR
        F = np.eye(15)
        F[0:3, 3:6] = _I3 * dt
        F[3:6, 6:9] = -R @ skew(f_mid) * dt
        F[3:6, 9:12] = -R * dt
        F[6:9, 6:9] = dR.T
        F[6:9, 12:15] = -_I3 * dt
        q = np.concatenate([np.full(3, 1e-12), np.full(3, prm.accel_noise_density ** 2 * dt),
                            np.full(3, prm.gyro_noise_density ** 2 * dt),
                            np.full(3, prm.accel_bias_random_walk ** 2 * dt),
                            np.full(3, prm.gyro_bias_random_walk ** 2 * dt)])
        self.kf.predict(F=F, Q=np.diag(q))
        if prm.output_smoothing_s > 0:
            decay = math.exp(-dt / prm.output_smoothing_s)
            self._off_p *= decay
            self._off_v *= decay
            self._off_th *= decay
        # angular acceleration for the output: differenced rate, low-passed
        k = dt / (prm.accel_lowpass_s + dt)
        self._dw = self._dw + k * ((w - self._w) / dt - self._dw)
        self._w, self._f = w, f
        self.t_ns = stamp_ns
        self.stats["imu_samples"] += 1
        if self._gnss_fresh(stamp_ns):  # the origin's mean position while the fixes hold it: an outage's target
            k_m = dt / (prm.mean_position_tau_s + dt)
            self._mean_p = self._mean_p + k_m * ((self.p - self.R @ self.r_imu) - self._mean_p)
        if stamp_ns >= self._next_free_ns:
            if not self._gnss_fresh(stamp_ns):
                self._free_updates(f)
            self._heading_update()
            self._next_free_ns = stamp_ns + int(1e9 / prm.free_rate_hz)
        self._store(stamp_ns)
        return self.output()

    def _gnss_fresh(self, now_ns: int) -> bool:
        return self.gnss_ok_ns is not None and now_ns - self.gnss_ok_ns <= self._gnss_timeout_ns

    def _free_updates(self, f):
        """No GNSS: the damped position channel (the origin held to its mean) and gravity."""
        prm = self.prm
        # the vessel origin's position and velocity (the filter's p, v are the IMU's, at lever arm r)
        r, R = self.r_imu, self.R
        p_o = self.p - R @ r
        H = np.zeros((3, 15))
        H[:, 0:3] = _I3
        H[:, 6:9] = R @ skew(r)
        # IMU only: tight (the heave high-pass). In an outage the velocity is still well known from the fixes
        # before it, so dead reckoning is better for a while: a loose pull to the mean keeps it bounded.
        sig = prm.outage_position_sigma if self._had_fix else prm.free_position_sigma
        self._update(self._mean_p - p_o, H, _I3 * sig ** 2)
        # gravity: the body x and y components of the specific force only (tilt shows there; the vertical one is
        # heave acceleration, which must not leak into the accelerometer bias)
        u = self.R.T @ (-GRAVITY)
        Hg = np.zeros((2, 15))
        Hg[:, 6:9] = skew(u)[0:2]
        Hg[:, 9:11] = np.eye(2)
        self._update(f[0:2] - u[0:2], Hg, np.eye(2) * prm.gravity_sigma ** 2)
        self.stats["free_updates"] += 1

    def _heading_update(self):
        """heading_aiding 'mean_course': yaw is weakly 0 (world's x axis is the mean course). Neither RTK positions
        nor gravity see the heading well on a deck that barely yaws, and a gyro's z bias turns it away slowly."""
        if self.prm.heading_aiding != "mean_course":
            return
        yaw = math.atan2(self.R[1, 0], self.R[0, 0])
        Hh = np.zeros((1, 15))
        Hh[0, 6:9] = self.R[2, :]
        # Huber weighting: an innovation beyond 3 sigma (a wrong start) counts with its sigma scaled up by the
        # excess, so the filter neither takes one big linearised step nor becomes sure of a heading it has not
        # reached yet (which would then make it reject every GNSS fix).
        sig = self.prm.heading_sigma
        k = max(1.0, abs(yaw) / (3.0 * sig))
        self._update(np.array([-yaw]), Hh, np.array([[(sig * k) ** 2]]))

    def _store(self, stamp_ns: int):
        m = stamp_ns - int(round(self.prm.imu_latency_s * 1e9))
        self._hist.append((m, self.p.copy(), self.v.copy(), self.R.copy()))
        cut = m - int(self.prm.history_s * 1e9)
        while len(self._hist) > 2 and self._hist[1][0] < cut:
            self._hist.popleft()

    def gnss(self, stamp_ns: int, position, sigma=None) -> bool | None:
        """A fix (position in world, per-axis σ); None = no fix this epoch. True if used, False if gated out."""
        if position is None:
            self.stats["gnss_no_fix"] += 1
            return None
        if not self.initialised:
            return False
        prm = self.prm
        z = np.asarray(position, float)
        t_m = stamp_ns - int(round(prm.gnss_latency_s * 1e9))
        # the stored state at (or just before) the measurement time, moved on to it with its velocity
        h = self._hist
        i = len(h) - 1
        while i > 0 and h[i][0] > t_m:
            i -= 1
        t_h, p_h, v_h, R_h = h[i]
        lag = (self.t_ns - t_m) * 1e-9
        p_m = p_h + v_h * (t_m - t_h) * 1e-9
        y = z - (p_m + R_h @ self.ell)
        H = np.zeros((3, 15))
        H[:, 0:3] = _I3
        H[:, 3:6] = -_I3 * max(lag, 0.0)
        H[:, 6:9] = -R_h @ skew(self.ell)
        sig = np.maximum(np.asarray(sigma if sigma is not None else [prm.gnss_sigma_floor] * 3, float),
                         prm.gnss_sigma_floor)
        # The first fix after none (start, an outage) is not gated: the free-running position may be far off.
        nis = self._update(y, H, np.diag(sig ** 2), gate=prm.gnss_gate if self._gnss_fresh(stamp_ns) else None)
        if nis is None:
            self.stats["gnss_rejected"] += 1
            self._rejected_streak += 1
            if self._rejected_streak >= prm.gnss_max_rejected:
                # A second of fixes all rejected: the filter, not the receiver, is wrong. Start again from the fixes.
                self.gnss_ok_ns = None
                self.stats["gnss_resets"] += 1
                self._rejected_streak = 0
            return False
        self._rejected_streak = 0
        self.gnss_ok_ns = stamp_ns
        self._had_fix = True
        self.stats["gnss_fixes"] += 1
        self.stats["nis_sum"] += nis
        self.stats["nis_count"] += 1
        return True

    # -- outputs ---------------------------------------------------------------------------------------
    def output(self) -> Estimate:
        """The vessel origin's motion at the newest IMU stamp (extrapolated over the IMU latency)."""
        L = self.prm.imu_latency_s
        w, dw, r = self._w, self._dw, self.r_imu
        a_w = self.R @ self._f + GRAVITY
        tau = self.prm.output_smoothing_s
        R0, p0, v0 = self.R, self.p, self.v
        if tau > 0:  # the corrections not yet passed on; the velocity is the blended position's derivative
            R0 = R0 @ pin.exp3(self._off_th)
            p0 = p0 + self._off_p
            v0 = v0 + self._off_v - self._off_p / tau
        R = R0 @ pin.exp3(w * L) if L > 0 else R0
        p = p0 + v0 * L + 0.5 * a_w * L * L
        v = v0 + a_w * L
        v_body = R.T @ v - np.cross(w, r)
        a_body = R.T @ a_w - np.cross(dw, r) - np.cross(w, np.cross(w, r))
        return Estimate(self.t_ns, p - R @ r, R, v_body, w.copy(), a_body, dw.copy())

    def sigmas(self) -> dict:
        """1-σ of the estimate: position [m], attitude (roll, pitch, yaw) [rad], from the filter's covariance."""
        d = np.sqrt(np.maximum(np.diag(self.kf.P), 0.0))
        att_world = self.R @ np.diag(d[6:9] ** 2) @ self.R.T
        return {"position": d[0:3], "velocity": d[3:6], "attitude": np.sqrt(np.maximum(np.diag(att_world), 0.0)),
                "gyro_bias": d[12:15], "accel_bias": d[9:12]}

    @property
    def mean_nis(self) -> float:
        n = self.stats["nis_count"]
        return self.stats["nis_sum"] / n if n else float("nan")


__all__ = ["EstimatorParams", "UsvStateEstimator", "Estimate"]
