"""Online estimation of each joint's first-order time constant T_m (pure: numpy only, no rclpy).

Model (paper eq. 1, 3). Within a control period the joint follows q̇ = q̇_d + z with the uncertainty term
z = q̇ − q̇_d decaying as ż = −z/T_m (z(0) = q̇_0 − q̇_d). The real joint (a PI velocity servo, see
gen3_sim.dynamics) adds a slowly varying acceleration c from its integrator, unknown gravity and the base's
inertial forces, so the estimator below works with

    ż = −θ z + c,       θ = 1/T_m,       c slowly varying (a random walk across control periods).

Two stages, both vectorised over the joints:

1. **Uncertainty observer (paper eq. 4).** Eq. (4) is Levant's second-order differentiator in recursive
   form applied to x = ∫q̇ dt with the known input q̇_d: x̂' = q̇_d + v0, κ1' = v1, κ2' = −λ2 L sgn(κ2 − v1),
   so κ1 → z and κ2 → ż. Substituting v0 into v1 shows it equals the non-recursive form
   x̂' = q̇_d + κ1 − λ̃0 L^{1/3} ⌊e⌉^{2/3},  κ1' = κ2 − λ̃1 L^{2/3} ⌊e⌉^{1/3},  κ2' = −λ̃2 L Sgn(e),  e = x̂ − x,
   with λ̃ = (λ0, λ1 √λ0, λ2) (e.g. (2, 1.5, 1.1) -> (2, 2.12, 1.1), Levant 2003). x is the trapezoidal integral
   of the *measured* joint velocity (the paper observes q̇; integrating it makes eq. 4 dimensionally exact and
   is independent of encoder offsets or position wrapping).

   Discretisation at the joint-state period τ (explicit Euler chatters: κ2 would jump by ±λ2 L τ every
   sample). We use an **implicit (backward) evaluation of the output injection** with the **exact
   (Taylor) propagation of the nominal chain of integrators**: the injection terms are evaluated at the
   a-posteriori error e⁺ and enter through the integrated transition matrix,

       p   = e + τ (q̇_d + κ1) + τ²/2 κ2 − Δx,                Δx = τ (q̇_prev + q̇)/2
       e⁺  + A ⌊e⁺⌉^{2/3} + B ⌊e⁺⌉^{1/3} + C Sgn(e⁺)  ∋  p,   A = τ λ̃0 L^{1/3}, B = τ²/2 λ̃1 L^{2/3}, C = τ³/6 λ̃2 L
       κ1⁺ = κ1 + τ κ2 − τ λ̃1 L^{2/3} ⌊e⁺⌉^{1/3} − τ²/2 λ̃2 L s,   κ2⁺ = κ2 − τ λ̃2 L s,   s ∈ Sgn(e⁺).

   The left side is monotone in e⁺, so the inclusion has one solution: e⁺ = 0 and s = p/C when |p| ≤ C
   (the discrete sliding mode: no chattering, κ2 moves smoothly), else s = sgn p and |e⁺| = y³ with y the
   positive root of y³ + A y² + B y = |p| − C (Newton from above; the cubic is convex for y > 0).
   References: Brogliato, Polyakov, Efimov, "The implicit discretization of the super-twisting sliding-mode
   control algorithm", IEEE TAC 65(8), 2020; Carvajal-Rubio, Sánchez-Torres, Loukianov, Defoort, Djemai,
   "Implicit and explicit discrete-time realizations of homogeneous differentiators", Int. J. Robust
   Nonlinear Control 31(9), 2021; Livne & Levant, "Proper discretization of homogeneous differentiators",
   Automatica 50(8), 2014 (the Taylor terms τ²/2 κ2, τ³/6 that keep the accuracy order).

   Known jumps. q̇_d changes at every control tick, so z jumps by −Δq̇_d and ż = −z/T_m by +Δq̇_d/T_m. Both are
   known (the latter with the current T̂_m), so they are added to κ1, κ2 at the tick: the observer's error
   stays continuous and it never has to re-converge after a command change (a sliding-mode observer would
   otherwise spend the 10 ms period recovering from a jump, with T_m ≈ 50 ms).

   Choosing L. Eq. (4) needs a bound L ≥ |z̈| between ticks. With ż = −z/T_m + c: z̈ = −ż/T_m + ċ and |ż| ≤
   |q̈| ≤ a_max (the joint's acceleration limit), so L = a_max / T_min bounds it for every admissible T_m
   (:func:`default_L`); e.g. 5.2 rad/s² / 0.01 s = 520 rad/s³ for joints 1–4. Larger L converges faster but
   passes more noise into κ2 (accuracy ∝ L^{2/3} of the noise^{1/3}).

2. **T_m: two fits of θ = 1/T_m, fused by their information.** Both are vectorised over the joints.

   a. *Within-period fit* (equation-error least squares on eq. 4's output). Over each control period the
      samples (κ1, κ2) satisfy κ2 = −θ κ1 + c. A two-state Kalman filter per joint (state (θ, c), random-walk
      process noise ``theta_rate``, ``c_rate``) takes each period's samples as one batch measurement (their
      sufficient statistics). It is informative when the command steps are large against the noise (the
      uncertainty term then decays visibly within the period) and c is nearly constant over a period. A
      period contributes only if its excitation |q̇_0 − q̇_d| reaches ``excitation_threshold`` and its command
      was fresh. With ``inertia`` it regresses the decoupled acceleration D⁻¹M κ2 (see *Coupling* below) on
      κ1. Its variance is the filter's posterior variance of θ scaled by how well the model fits: the
      forgotten (``fit_window_s``) mean squared residual of κ2 + θ κ1 − c over ``kappa2_noise``² (as σ̂²(HᵀH)⁻¹
      of least squares). With the smooth commands of the controllers (|Δu| of a few mrad/s per tick) a
      disturbance that drifts inside the period (servo integrator, gravity, base motion) dominates the
      residual and biases this fit; the large residual then hands the weight to b.

   b. *Tick-jump fit.* At a tick t_k the command steps by Δu. By eq. (3) z = q̇ − q̇_d jumps by −Δu and its
      derivative ż = −z/T_m by +Δu/T_m, while everything else that accelerates the joint (the servo's
      integrator, gravity, the base's inertial forces, Coriolis terms) is continuous in time. Integrated
      around the tick: q̇(t) = q̇(t_k) − θ ∫_{t_k}^{t} z dt + (smooth), so over ``jump_fit_samples`` samples each
      side the least-squares slope of the velocity on Z(t) = ∫_{t_k}^{t} (q̇ − q̇_d) dt, after projecting both
      onto the complement of a quadratic in t (the smooth part: a constant, a drift, a curvature), is −θ;
      only the kink at the tick, which the command step causes, is left to explain. The slope is pooled over
      the ticks with exponential forgetting (``fit_window_s``) so that T_m follows the pose; its variance is
      the residual variance (of the same pooled, projected samples) over the pooled regressor energy.
      A tick enters only if both its periods had fresh commands and its samples are evenly spaced.
      *Coupling.* A joint's servo torque also accelerates the other joints through the arm's inertia matrix
      M(q), so the raw kink of joint i holds Σ_j [M⁻¹ K]_ij Δu_j (K the servo gains): with coordinated
      commands an independent estimate of joints 2 or 3 comes out ~25 % fast. When the caller gives M(q)
      (``inertia``), the fit runs on the decoupled velocity w = D⁻¹ M q̇, D = diag(M), whose kink is
      K_i/M_ii Δu_i, joint by joint: the per-joint time constant of eq. (1) for the inertia the joint itself
      carries (rotor armature included). This is legitimate for the observer: M(q) comes from the same URDF
      model the controllers already use for their kinematics and prediction, evaluated at the *measured* q;
      no simulator state or true T_m enters. Without ``inertia`` the estimate is the paper's independent
      per-joint one.

   Variance of b: the larger of two estimates, the scatter of the per-tick slopes about the pooled one and
   the residual level within the tick windows (2m+1 samples less the quadratic each); the slope is taken with
   the noise-free command ramp as instrument (not Z itself, an integral of the noisy q̇), so measurement noise
   does not bias it.

   Fusion: θ̂ = (θ_a/σ_a² + θ_b/σ_b²)/(1/σ_a² + 1/σ_b²) per joint, so each fit dominates where it is
   informative (a: large, noise-dominated steps, as in a system-identification test; b: smooth commands on a
   disturbed, coupled arm). A fit without excitation has σ² = ∞. T_m = 1/θ̂ is bounded to [T_min, T_max],
   optionally low-passed across periods (``T_m_filter_s``), held while neither fit is excited, and is never
   NaN or inf; it is updated at the end of every period (on the tick sample, before it is published).

Input handling: samples with a stamp not after the last one are ignored (counted: duplicate or out of
order); samples with NaN/inf are rejected (counted); a gap longer than ``gap_reset_s`` resets the observer
(but keeps T̂_m and both fits).
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

N_JOINTS = 7


def default_L(acceleration_limits, T_min: float) -> np.ndarray:
    """The bound L ≥ |z̈| of eq. (4) per joint: a_max / T_min (see the module docstring)."""
    return np.asarray(acceleration_limits, dtype=float) / float(T_min)


@dataclass
class ObserverParams:
    """Everything tunable about the observer (the node's ROS parameters map one to one onto these)."""

    lambda0: float = 2.0  # eq. (4) gains, recursive form; standard set (2, 1.5, 1.1)
    lambda1: float = 1.5
    lambda2: float = 1.1
    L: tuple = tuple(default_L([5.2, 5.2, 5.2, 5.2, 10.0, 10.0, 10.0], 0.01))
    joint_state_rate: float = 1000.0  # Hz: nominal sample rate (the spacing the tick-jump fit expects)
    t_c: float = 0.01  # s, control period: commands change on multiples of t_c
    T_min: float = 0.01  # s, physical range of T_m
    T_max: float = 0.5
    T_m_nominal: float = 0.05  # s, start value (and value published until data says otherwise)
    # Fit a (within the periods):
    excitation_threshold: float = 0.005  # rad/s: min |q̇_0 − q̇_d| of a period (fit a) / min sqrt(forgotten ΣΔu²) (b)
    settle_samples: int = 1  # samples after a tick not used in fit a (the κ2 jump uses the old T̂_m)
    theta_rate: float = 4.0  # 1/s per sqrt(s): random-walk intensity of θ = 1/T_m in fit a (tracking speed)
    c_rate: float = 1.0  # rad/s² per sqrt(s): random-walk intensity of the disturbance acceleration c (fit a)
    kappa2_noise: float = 1.0  # rad/s²: nominal std of κ2 about the model, per sample (fit a)
    # Fit b (at the ticks):
    jump_fit_samples: int = 9  # samples each side of a tick in the kink fit (2 .. t_c·rate − 1)
    fit_window_s: float = 0.3  # s: forgetting time constant of fit b's sums and of fit a's residual level
    T_m_filter_s: float = 0.0  # s: first-order low-pass of the published T_m across periods (0 = none)
    gap_reset_s: float = 0.05  # s: a gap between samples longer than this resets the observer
    n: int = N_JOINTS

    def check(self) -> None:
        """ValueError with a one-line reason if a value cannot work."""
        bad = []
        for k in ("lambda0", "lambda1", "lambda2", "joint_state_rate", "t_c", "T_min", "T_max", "T_m_nominal",
                  "theta_rate", "c_rate", "kappa2_noise", "fit_window_s", "gap_reset_s"):
            v = getattr(self, k)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                bad.append(f"{k} must be a number > 0 (got {v!r})")
        L = np.asarray(self.L, dtype=float)
        if L.shape != (self.n,) or not np.all(np.isfinite(L)) or np.any(L <= 0):
            bad.append(f"L must be {self.n} numbers > 0 (got {list(self.L)!r})")
        if not bad and not (self.T_min < self.T_max and self.T_min <= self.T_m_nominal <= self.T_max):
            bad.append("need T_min < T_max and T_min <= T_m_nominal <= T_max")
        if self.excitation_threshold < 0 or self.T_m_filter_s < 0 or self.settle_samples < 0:
            bad.append("excitation_threshold, T_m_filter_s and settle_samples must be >= 0")
        if not bad:
            per = int(round(self.t_c * self.joint_state_rate))
            if not (isinstance(self.jump_fit_samples, int) and 2 <= self.jump_fit_samples <= per - 1):
                bad.append(f"jump_fit_samples must be an integer in [2, {per - 1}] (samples per period − 1; "
                           f"got {self.jump_fit_samples!r})")
        if bad:
            raise ValueError("; ".join(bad))


def smooth_projector(m: int) -> np.ndarray:
    """(2m+1)² projector onto the complement of {1, t, t²} on 2m+1 evenly spaced samples centred on a tick.

    It removes from a tick's samples everything a smooth (quadratic) disturbance can produce, leaving what
    only the kink at the tick explains (module docstring, fit b).
    """
    t = np.arange(-m, m + 1) / max(m, 1)  # scaled for conditioning
    X = np.stack([np.ones_like(t), t, t * t], axis=1)
    return np.eye(2 * m + 1) - X @ np.linalg.pinv(X)


def _signed_pow(x, p):
    return np.sign(x) * np.abs(x) ** p


def implicit_correction(p, A, B, C, iterations: int = 60):
    """Solve e + A⌊e⌉^{2/3} + B⌊e⌉^{1/3} + C Sgn(e) ∋ p for (e, s), elementwise (A, B, C > 0).

    Returns e and the selection s ∈ Sgn(e) (s = p/C inside the sliding set |p| ≤ C).
    """
    p = np.asarray(p, dtype=float)
    mag = np.abs(p) - C
    inside = mag <= 0.0
    if inside.all():  # the discrete sliding mode (the usual case once converged): no root to find
        return np.zeros_like(p), p / C
    P = np.where(inside, 0.0, mag)
    # Unique positive root of f(y) = y³ + A y² + B y − P (f is increasing and convex on y > 0). Closed form
    # first (Cardano; it is most of the observer's cost per sample otherwise: on noisy joint velocities almost
    # every sample is outside the sliding set and Newton needs 5–6 vectorised steps): with y = x − A/3 the
    # depressed cubic x³ + a x + b = 0 has one real root where its discriminant D = (b/2)² + (a/3)³ > 0, taken
    # in the cancellation-free form x = w − a/(3w), w = cbrt(−b/2 − sgn(b)√D). Elsewhere (other gains) start
    # from the upper bound min(cbrt P, sqrt(P/A), P/B), each term alone being ≤ P. Newton then polishes to
    # full precision (from the closed form one step suffices).
    A3 = A / 3.0
    a = B - A * A3
    b = A3 * (2.0 * A3 * A3 - B) - P
    D = 0.25 * b * b + a * a * a / 27.0
    with np.errstate(divide="ignore", invalid="ignore"):
        w = np.cbrt(-0.5 * b - np.copysign(np.sqrt(np.maximum(D, 0.0)), b))
        y = w - a / (3.0 * w) - A3
        bound = np.minimum(np.minimum(np.cbrt(P), np.sqrt(P / A)), P / B)
    good = (D > 0) & np.isfinite(y) & (y >= 0) & (y <= bound)
    y = np.where(good, y, np.where(np.isfinite(bound), bound, 0.0))
    for _ in range(iterations):
        f = ((y + A) * y + B) * y - P
        df = (3.0 * y + 2.0 * A) * y + B
        step = f / df
        y = np.maximum(y - step, 0.0)
        if (np.abs(step) <= 1e-15 + 1e-12 * y).all():
            break
    e = np.where(inside, 0.0, np.sign(p) * y**3)
    s = np.where(inside, p / C, np.sign(p))
    return e, s


@dataclass
class Counters:
    accepted: int = 0
    duplicates: int = 0
    out_of_order: int = 0
    rejected_nan: int = 0
    resets: int = 0
    periods: int = 0  # control periods closed
    periods_updated: int = 0  # periods whose end updated T_m for at least one joint
    periods_stale: int = 0  # periods with a stale (held) command: no update from them
    ticks_fitted: int = 0  # ticks that entered fit b
    ticks_uneven: int = 0  # ticks skipped by fit b: samples around them missing or unevenly spaced

    def as_dict(self) -> dict:
        return dict(self.__dict__)


class _Period:
    """Sufficient statistics of the current control period (per joint) for fit a: κ2 = −θ κ1 + c."""

    def __init__(self, n: int, k: int = -1, stale: bool = False, excitation=None):
        self.k = k
        self.stale = stale
        self.excitation = np.zeros(n) if excitation is None else excitation
        self.s11 = np.zeros(n)  # Σ κ1²
        self.s1 = np.zeros(n)  # Σ κ1
        self.s0 = 0  # number of samples
        self.s12 = np.zeros(n)  # Σ κ1 κ2
        self.s2 = np.zeros(n)  # Σ κ2
        self.s22 = np.zeros(n)  # Σ κ2² (for the residual level)
        self.used = 0  # samples seen in this period (for settle_samples)
        self.closed = False


class TimeConstantObserver:
    """Eq. (4) per joint plus the fused T_m fits; feed it joint-velocity samples in time order.

    ``update(t, qdot, qdot_d, command_fresh, q)``: t in s, qdot the measured joint velocities at t, qdot_d the
    command in effect over (t_prev, t] (the command of the tick t_k with t_k < t ≤ t_k + t_c),
    command_fresh False when that command was missing and the last one was held (that period and its ticks
    then do not update T_m), q the measured joint positions at t (used only with ``inertia``; None: fit b
    runs without decoupling for that tick). ``inertia``: optional callable q -> M(q) (n×n joint-space
    inertia, rotor armature included) for the decoupling of fit b (module docstring); None = the paper's
    independent per-joint estimate. Read ``T_m``, ``kappa1``, ``kappa2``, ``excitation``, ``counters``,
    ``theta_std``, ``fit_weight``.
    """

    def __init__(self, params: ObserverParams | None = None, inertia=None):
        self.p = params or ObserverParams()
        self.p.check()
        self.inertia = inertia
        n = self.p.n
        lam = np.array([self.p.lambda0, self.p.lambda1 * math.sqrt(self.p.lambda0), self.p.lambda2])
        L = np.asarray(self.p.L, dtype=float)
        self._a0 = lam[0] * np.cbrt(L)  # non-recursive injection gains (module docstring)
        self._a1 = lam[1] * np.cbrt(L) ** 2
        self._a2 = lam[2] * L
        self._m = int(self.p.jump_fit_samples)
        self._dt = 1.0 / self.p.joint_state_rate
        self._P = smooth_projector(self._m)
        ramp = np.maximum(np.arange(-self._m, self._m + 1), 0) * self._dt  # (t − t_k)₊ on the tick window
        self._ramp_p = self._P @ ramp  # its part no quadratic explains
        self._ramp_pp = float(self._ramp_p @ self._ramp_p)
        self._forget = math.exp(-self.p.t_c / self.p.fit_window_s)
        self.counters = Counters()
        theta0 = 1.0 / self.p.T_m_nominal
        # Fit a: Kalman state (θ, c), covariance [[Ptt, Ptc], [Ptc, Pcc]]; the prior on θ is loose.
        self._theta_a = np.full(n, theta0)
        self._c = np.zeros(n)
        self._Ptt = np.full(n, (0.5 * theta0) ** 2)
        self._Ptc = np.zeros(n)
        self._Pcc = np.full(n, 1.0)
        self._a_excited = np.zeros(n, dtype=bool)  # joints fit a has updated at least once
        self._res_sum = np.zeros(n)  # forgotten Σ squared residuals of fit a and their count
        self._res_n = 0.0
        # Fit b: forgotten sums over the ticks (per joint) of Δu², Z², −Z·w (projected) and of szz_k θ_k².
        self._Suu = np.zeros(n)
        self._Szz = np.zeros(n)
        self._Szw = np.zeros(n)
        self._Sq = np.zeros(n)
        self._Rzz = np.zeros(n)  # forgotten Σ Zp², Zp·Wp, Wp², Kp² (residual level of the pooled fit)
        self._Rzw = np.zeros(n)
        self._Rww = np.zeros(n)
        self._Skk = np.zeros(n)
        self._n1 = 0.0  # forgotten Σ w and Σ w² of the tick weights (effective number of ticks)
        self._n2 = 0.0
        self.T_m = np.full(n, self.p.T_m_nominal)
        self._theta = 1.0 / self.T_m  # the fused θ (used for the known κ2 jump)
        self._var = np.full(n, np.inf)  # variance of the fused θ
        self.fit_weight = np.zeros(n)  # share of fit b in the fused θ (diagnostics)
        self.excitation = np.zeros(n)
        self._t = None
        self.reset()

    # -- state -----------------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget the observer's state, the current period and the pending tick (T̂_m and its fits are kept)."""
        n = self.p.n
        self._t = None
        self._qdot = np.zeros(n)
        self._u = None
        self._e = np.zeros(n)
        self.kappa1 = np.zeros(n)
        self.kappa2 = np.zeros(n)
        self._period = _Period(n)
        self._hist = deque(maxlen=2 * self._m + 1)  # (t, qdot) of the newest samples
        self._tick = None  # pending tick of fit b (see _start_tick)
        self._tau = None  # the last sample spacing and the gains scaled by it
        self._R = None  # decoupling D⁻¹M(q) of the current period (None: independent joints)

    def reset_estimate(self) -> None:
        """Back to the nominal T_m (e.g. on a clock reset: a new experiment)."""
        self.__init__(self.p, self.inertia)

    @property
    def last_time(self):
        return self._t

    def _period_index(self, t: float) -> int:
        """k with t_k < t ≤ t_k + t_c (tolerant to float stamps)."""
        return int(math.ceil(t / self.p.t_c - 1e-6)) - 1

    # -- main entry ------------------------------------------------------------------------------
    def update(self, t: float, qdot, qdot_d, command_fresh: bool = True, q=None) -> bool:
        """Process one sample; False if it was ignored (duplicate, out of order, NaN)."""
        qdot = np.array(qdot, dtype=float)  # a copy: kept in the history
        qdot_d = np.asarray(qdot_d, dtype=float)
        # One reduction instead of two isfinite passes (cost per sample): a NaN or inf anywhere makes the sum
        # non-finite (a finite overflow to inf, |values| ~ 1e308, is rejected too, rightly).
        if not (math.isfinite(t) and math.isfinite(float(qdot.sum() + qdot_d.sum()))):
            self.counters.rejected_nan += 1
            return False
        if self._t is not None:
            if t == self._t:
                self.counters.duplicates += 1
                return False
            if t < self._t:
                self.counters.out_of_order += 1
                return False
            if t - self._t > self.p.gap_reset_s:
                self.counters.resets += 1
                self.reset()
        self.counters.accepted += 1
        if self._t is None:  # first sample: the observer starts on the measurement
            self._t = t
            self._qdot = qdot
            self._u = qdot_d.copy()
            self.kappa1 = qdot - qdot_d
            self.kappa2 = -self._theta * self.kappa1
            self._period = _Period(self.p.n, k=self._period_index(t) + 1, stale=True)
            self._hist.append((t, qdot))
            if self._on_tick(t):
                self._start_tick(t, q)
            return True

        k = self._period_index(t)
        if k != self._period.k:  # the step (t_prev, t] starts a new control period
            self._close_period()  # (no-op if its tick sample already closed it)
            # Known jump of the uncertainty term and of its derivative (module docstring).
            du = qdot_d - self._u
            self.kappa1 = self.kappa1 - du
            self.kappa2 = self.kappa2 + self._theta * du
            self._period = _Period(self.p.n, k=k, stale=not command_fresh, excitation=np.abs(self._qdot - qdot_d))
            tick = self._tick
            if tick is not None:
                if k * self.p.t_c - tick["t"] > 0.5 * self.p.t_c:  # the tick sample was not t_k: no fit
                    self._tick = None
                else:
                    tick["du"] = du
        elif not command_fresh:
            self._period.stale = True
        self._u = qdot_d.copy()

        tau = t - self._t
        if tau != self._tau:  # the gains scaled by the step, recomputed only when the spacing changes
            self._tau = tau
            self._ABC = (tau * self._a0, tau**2 * self._a1, tau**3 * self._a2)
            self._ta1, self._ta2 = tau * self._a1, tau * self._a2
        A, B, C = self._ABC
        p = self._e + tau * (qdot_d + self.kappa1 - 0.5 * (self._qdot + qdot)) + tau**2 * self.kappa2
        e, s = implicit_correction(p, A, B, C)
        self.kappa2 = self.kappa2 - self._ta2 * s
        if e.any():
            self.kappa1 = self.kappa1 + tau * self.kappa2 - self._ta1 * _signed_pow(e, 1.0 / 3.0)
        else:  # in the sliding set e⁺ = 0: no injection into κ1
            self.kappa1 = self.kappa1 + tau * self.kappa2
        self._e = e
        self._t = t
        self._qdot = qdot

        per = self._period
        per.used += 1
        if per.used > self.p.settle_samples:
            # Decoupled (with M(q)): ẇ = D⁻¹M q̈ = R κ2 obeys ẇ_i = −θ_i z_i + c_i joint by joint (fit a).
            k1, k2 = self.kappa1, (self.kappa2 if self._R is None else self._R @ self.kappa2)
            per.s0 += 1
            per.s11 += k1 * k1
            per.s1 += k1
            per.s12 += k1 * k2
            per.s2 += k2
            per.s22 += k2 * k2
        self._hist.append((t, qdot))
        tick = self._tick
        if tick is not None and tick["du"] is not None:
            tick["fresh"] = tick["fresh"] and not per.stale
            tick["after"] += 1
            if tick["after"] == self._m:
                self._tick = None
                self._fit_tick(tick)
        if self._on_tick(t):  # last sample of the period: T_m is up to date when it is published
            self._close_period()
            self._start_tick(t, q)
        return True

    def _on_tick(self, t: float) -> bool:
        x = t / self.p.t_c
        return abs(x - round(x)) < 1e-6

    # -- fit a: within the periods ---------------------------------------------------------------
    def _close_period(self) -> None:
        per = self._period
        p = self.p
        if per.closed or per.k < 0 or per.used == 0:
            return
        per.closed = True
        self.counters.periods += 1
        # Prediction: θ and c are random walks over one period.
        self._Ptt = np.minimum(self._Ptt + p.theta_rate**2 * p.t_c, (1.0 / p.T_min) ** 2)
        self._Pcc = np.minimum(self._Pcc + p.c_rate**2 * p.t_c, 1e6)
        if per.stale:
            self.counters.periods_stale += 1
        else:
            self._update_fit_a(per)
        self._fuse()

    def _update_fit_a(self, per: _Period) -> None:
        p = self.p
        use = (per.excitation >= p.excitation_threshold) & (per.s0 > 0)
        if not np.any(use):
            return
        # Residual level of the model κ2 = −θ κ1 + c on this period (with the prior θ, c), from the sums.
        th, c = self._theta_a, self._c
        res = (per.s22 + th * th * per.s11 + c * c * per.s0 + 2 * th * per.s12 - 2 * c * per.s2
               - 2 * th * c * per.s1)
        f = self._forget
        self._res_sum = np.where(use, f * self._res_sum + np.maximum(res, 0.0), self._res_sum)
        self._res_n = f * self._res_n + per.s0
        # Batch measurement κ2 = h·x with h = [−κ1, 1], x = (θ, c), noise variance r per sample:
        # information matrix Σ h hᵀ / r and vector Σ h κ2 / r from the period's sums.
        r = p.kappa2_noise**2
        I_tt = per.s11 / r
        I_tc = -per.s1 / r
        I_cc = per.s0 / r
        b_t = -per.s12 / r
        b_c = per.s2 / r
        # Prior in information form.
        det = self._Ptt * self._Pcc - self._Ptc**2
        Jtt, Jtc, Jcc = self._Pcc / det, -self._Ptc / det, self._Ptt / det
        bt0 = Jtt * self._theta_a + Jtc * self._c
        bc0 = Jtc * self._theta_a + Jcc * self._c
        Ntt, Ntc, Ncc = Jtt + I_tt, Jtc + I_tc, Jcc + I_cc
        nb_t, nb_c = bt0 + b_t, bc0 + b_c
        ndet = Ntt * Ncc - Ntc**2
        with np.errstate(divide="ignore", invalid="ignore"):
            theta = (Ncc * nb_t - Ntc * nb_c) / ndet
            c = (Ntt * nb_c - Ntc * nb_t) / ndet
        ok = use & np.isfinite(theta) & np.isfinite(c) & (ndet > 0)
        lo, hi = 1.0 / p.T_max, 1.0 / p.T_min
        self._theta_a = np.where(ok, np.clip(theta, lo, hi), self._theta_a)
        self._c = np.where(ok, c, self._c)
        with np.errstate(divide="ignore", invalid="ignore"):
            self._Ptt = np.where(ok, Ncc / ndet, self._Ptt)
            self._Ptc = np.where(ok, -Ntc / ndet, self._Ptc)
            self._Pcc = np.where(ok, Ntt / ndet, self._Pcc)
        self._a_excited |= ok

    def _var_a(self) -> np.ndarray:
        """Variance of fit a's θ: its posterior variance scaled by the residual level over the nominal one."""
        if self._res_n <= 0:
            return np.full(self.p.n, np.inf)
        # Least-squares style σ̂² (HᵀH)⁻¹: the filter assumed kappa2_noise²; the residuals say how large it is.
        scale = self._res_sum / self._res_n / self.p.kappa2_noise**2
        return np.where(self._a_excited, self._Ptt * scale, np.inf)

    # -- fit b: the kink at the ticks ------------------------------------------------------------
    def _start_tick(self, t: float, q) -> None:
        R = None
        if self.inertia is not None and q is not None:
            M = np.asarray(self.inertia(np.asarray(q, dtype=float)), dtype=float)
            d = np.diag(M)
            if M.shape == (self.p.n, self.p.n) and np.all(np.isfinite(M)) and np.all(d > 0):
                R = M / d[:, None]  # w = D⁻¹ M q̇ (module docstring)
        self._R = R  # for fit a over the period that starts here
        self._tick = {"t": t, "R": R, "fresh": not self._period.stale, "du": None, "after": 0,
                      "u_before": self._u.copy()}

    def _fit_tick(self, tick) -> None:
        m = self._m
        if not tick["fresh"]:
            return
        h = self._hist
        span = h[-1][0] - h[0][0]
        if len(h) != 2 * m + 1 or abs(h[m][0] - tick["t"]) > 1e-9 or abs(span - 2 * m * self._dt) > 0.01 * self._dt:
            self.counters.ticks_uneven += 1
            return
        u_before, du, R = tick["u_before"], tick["du"], tick["R"]
        # Z(t) = ∫_{t_k}^t (q̇ − q̇_d) dt (trapezoid), the command stepping at t_k (module docstring, fit b).
        V = np.stack([v for _, v in h])  # (2m+1, n)
        steps = 0.5 * (V[1:] + V[:-1]) * self._dt
        steps[:m] -= self._dt * u_before
        steps[m:] -= self._dt * (u_before + du)
        Z = np.zeros_like(V)
        np.cumsum(steps[m:], axis=0, out=Z[m + 1:])
        Z[:m] = -np.cumsum(steps[:m][::-1], axis=0)[::-1]
        W = V if R is None else V @ R.T
        # Instrument: the kink the command step alone puts into Z (a ramp −Δu (t − t_k) after the tick). It is
        # free of measurement noise, so unlike Z itself (an integral of the noisy q̇) it does not correlate
        # with the noise of W: the slope is not biased towards zero by the noise (instrumental variables).
        # With Kp = P ramp ⊗ (−Δu) and P symmetric idempotent every sum below is one product with P's column.
        szz = -du * (self._ramp_p @ Z)  # Σ Kp·Zp
        szw = du * (self._ramp_p @ W)  # −Σ Kp·Wp
        skk = du * du * self._ramp_pp  # Σ Kp²
        Zp = self._P @ Z
        Wp = self._P @ W
        rzz = (Zp * Z).sum(axis=0)  # Σ Zp², Zp·Wp, Wp²: residual level W + θ Z of the pooled fit
        rzw = (Zp * W).sum(axis=0)
        rww = (Wp * W).sum(axis=0)
        if not all(np.all(np.isfinite(x)) for x in (szz, szw, rzz, rzw, rww)):
            return
        f = self._forget
        self.counters.ticks_fitted += 1
        self._Suu = f * self._Suu + du * du
        self._Szz = f * self._Szz + szz
        self._Szw = f * self._Szw + szw
        with np.errstate(divide="ignore", invalid="ignore"):
            self._Sq = f * self._Sq + np.where(szz > 0, szw * szw / szz, 0.0)  # Σ szz_k θ_k² (weights szz_k)
        self._Rzz = f * self._Rzz + rzz
        self._Rzw = f * self._Rzw + rzw
        self._Rww = f * self._Rww + rww
        self._Skk = f * self._Skk + skk
        self._n1 = f * self._n1 + 1.0
        self._n2 = f * f * self._n2 + 1.0
        self.excitation = np.sqrt(self._Suu)

    def _fit_b(self):
        """(θ_b, σ_b²) of the pooled tick fit; σ² = ∞ where it is not excited or not a decay."""
        n_eff = self._n1 * self._n1 / self._n2 if self._n2 > 0 else 0.0
        with np.errstate(divide="ignore", invalid="ignore"):
            theta = self._Szw / self._Szz
            # Scatter of the per-tick slopes θ_k (weights szz_k) about the pooled one: it holds measurement
            # noise in both the velocity and its integral, and whatever the projection leaves of a disturbance.
            s2 = np.maximum(self._Sq - theta * self._Szw, 0.0) / max(n_eff - 1.0, 1.0)
            var = s2 / self._Szz
            # ... and the residual level within the tick windows (2m+1 samples less the quadratic, per tick):
            # whichever is larger is the honest one (the ticks share measurement noise with fit a).
            dof = max(self._n1 * (2 * self._m + 1 - 3) - 1.0, 1.0)
            r2 = np.maximum(self._Rww + 2.0 * theta * self._Rzw + theta * theta * self._Rzz, 0.0) / dof
            var = np.maximum(var, r2 * self._Skk / (self._Szz * self._Szz))
        ok = (self.excitation >= max(self.p.excitation_threshold, 1e-12)) & (theta > 0) & np.isfinite(var) \
            & (n_eff > 2.0)
        return np.where(ok, theta, 0.0), np.where(ok, np.maximum(var, 1e-300), np.inf)

    # -- fusion ----------------------------------------------------------------------------------
    def _fuse(self) -> None:
        p = self.p
        var_a = self._var_a()
        theta_b, var_b = self._fit_b()
        with np.errstate(divide="ignore", invalid="ignore"):
            ia, ib = 1.0 / var_a, 1.0 / var_b
            info = ia + ib
            theta = (ia * self._theta_a + ib * theta_b) / info
        ok = (info > 0) & np.isfinite(theta)
        if not np.any(ok):
            return
        self.counters.periods_updated += 1
        self.fit_weight = np.where(ok, ib / np.where(info > 0, info, 1.0), self.fit_weight)
        self._var = np.where(ok, 1.0 / np.where(ok, info, 1.0), self._var)
        T_new = np.clip(1.0 / np.clip(np.where(ok, theta, 1.0), 1e-12, None), p.T_min, p.T_max)
        alpha = 1.0 if p.T_m_filter_s <= 0 else 1.0 - math.exp(-p.t_c / p.T_m_filter_s)
        self.T_m = np.where(ok, self.T_m + alpha * (T_new - self.T_m), self.T_m)
        self._theta = 1.0 / self.T_m

    def fits(self) -> dict:
        """θ = 1/T_m and its variance per joint of each fit: {"a": (θ, σ²), "b": (θ, σ²)} (σ² = inf: no data)."""
        return {"a": (self._theta_a.copy(), self._var_a()), "b": self._fit_b()}

    @property
    def theta_std(self) -> np.ndarray:
        """Std of the fused θ = 1/T_m [1/s] (how sure the estimate is; inf before any excitation)."""
        return np.sqrt(self._var)

    @property
    def disturbance(self) -> np.ndarray:
        """Fit a's non-decaying acceleration c [rad/s²] (servo integrator, gravity, base motion)."""
        return self._c.copy()
