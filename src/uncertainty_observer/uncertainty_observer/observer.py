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

2. **T_m from the decay** (equation-error least squares). Over each control period the samples (κ1, κ2)
   satisfy κ2 = −θ κ1 + c. A two-state Kalman filter per joint (state (θ, c), random-walk process noise)
   takes each period's samples as one batch measurement (their sufficient statistics). Why not T = −κ1/κ2
   per sample: within a 10 ms period z decays only to e^{−0.2}, so a per-sample ratio is dominated by noise
   and by c; the regression uses every sample of many periods, c absorbs the servo's integrator, gravity and
   base disturbances (which do not decay with T_m), and the forgetting (process noise on θ) lets T_m follow
   pose changes in a few tenths of a second. A period contributes only if its excitation |q̇_0 − q̇_d| reaches
   ``excitation_threshold`` and its command was fresh; otherwise θ is held. T_m = 1/θ is bounded to
   [T_min, T_max], optionally low-passed across periods (``T_m_filter_s``), and is never NaN or inf.

Input handling: samples with a stamp not after the last one are ignored (counted: duplicate or out of
order); samples with NaN/inf are rejected (counted); a gap longer than ``gap_reset_s`` resets the observer
(but keeps T̂_m).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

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
    joint_state_rate: float = 1000.0  # Hz: nominal sample rate (tau for the first sample of a run)
    t_c: float = 0.01  # s, control period: commands change on multiples of t_c
    T_min: float = 0.01  # s, physical range of T_m
    T_max: float = 0.5
    T_m_nominal: float = 0.05  # s, start value (and value published until data says otherwise)
    excitation_threshold: float = 0.005  # rad/s: min |q̇_0 − q̇_d| for a period to update T_m
    settle_samples: int = 1  # samples after a tick not used in the fit (the κ2 jump uses the old T̂_m)
    theta_rate: float = 4.0  # 1/s per sqrt(s): random-walk intensity of θ = 1/T_m (tracking speed)
    c_rate: float = 1.0  # rad/s² per sqrt(s): random-walk intensity of the disturbance acceleration c
    kappa2_noise: float = 1.0  # rad/s²: effective std of κ2 about the model, per sample
    T_m_filter_s: float = 0.0  # s: first-order low-pass of the published T_m across periods (0 = none)
    gap_reset_s: float = 0.05  # s: a gap between samples longer than this resets the observer
    n: int = N_JOINTS

    def check(self) -> None:
        """ValueError with a one-line reason if a value cannot work."""
        bad = []
        for k in ("lambda0", "lambda1", "lambda2", "joint_state_rate", "t_c", "T_min", "T_max", "T_m_nominal",
                  "theta_rate", "c_rate", "kappa2_noise", "gap_reset_s"):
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
        if bad:
            raise ValueError("; ".join(bad))


def _signed_pow(x, p):
    return np.sign(x) * np.abs(x) ** p


def implicit_correction(p, A, B, C, iterations: int = 60):
    """Solve e + A⌊e⌉^{2/3} + B⌊e⌉^{1/3} + C Sgn(e) ∋ p for (e, s), elementwise (A, B, C > 0).

    Returns e and the selection s ∈ Sgn(e) (s = p/C inside the sliding set |p| ≤ C).
    """
    p = np.asarray(p, dtype=float)
    mag = np.abs(p) - C
    inside = mag <= 0.0
    P = np.where(inside, 0.0, mag)
    # Unique positive root of f(y) = y³ + A y² + B y − P: f is increasing and convex on y > 0, so Newton from
    # an upper bound (each term alone is ≤ P) decreases monotonically onto the root.
    with np.errstate(divide="ignore", invalid="ignore"):
        y = np.minimum(np.minimum(np.cbrt(P), np.sqrt(P / A)), P / B)
    y = np.where(np.isfinite(y), y, 0.0)
    for _ in range(iterations):
        f = ((y + A) * y + B) * y - P
        df = (3.0 * y + 2.0 * A) * y + B
        step = f / df
        y = np.maximum(y - step, 0.0)
        if np.all(np.abs(step) <= 1e-15 + 1e-12 * y):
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
    periods: int = 0
    periods_updated: int = 0  # periods that updated T_m for at least one joint
    periods_stale: int = 0  # periods with a stale (held) command: no update

    def as_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass
class _Period:
    """Sufficient statistics of the current control period (per joint) for the fit κ2 = −θ κ1 + c."""

    k: int = -1
    stale: bool = False
    excitation: np.ndarray = field(default_factory=lambda: np.zeros(N_JOINTS))
    s11: np.ndarray = field(default_factory=lambda: np.zeros(N_JOINTS))  # Σ κ1²
    s1: np.ndarray = field(default_factory=lambda: np.zeros(N_JOINTS))  # Σ κ1
    s0: int = 0  # number of samples
    s12: np.ndarray = field(default_factory=lambda: np.zeros(N_JOINTS))  # Σ κ1 κ2
    s2: np.ndarray = field(default_factory=lambda: np.zeros(N_JOINTS))  # Σ κ2
    used: int = 0  # samples seen in this period (for settle_samples)
    closed: bool = False


class TimeConstantObserver:
    """Eq. (4) per joint plus the T_m fit; feed it joint-velocity samples in time order.

    ``update(t, qdot, qdot_d, command_fresh)``: t in s, qdot the measured joint velocities at t, qdot_d the
    command in effect over (t_prev, t] (the command of the tick t_k with t_k < t ≤ t_k + t_c),
    command_fresh False when that command was missing and the last one was held (the period then does not
    update T_m). Read ``T_m``, ``kappa1``, ``kappa2``, ``excitation``, ``counters``.
    """

    def __init__(self, params: ObserverParams | None = None):
        self.p = params or ObserverParams()
        self.p.check()
        n = self.p.n
        lam = np.array([self.p.lambda0, self.p.lambda1 * math.sqrt(self.p.lambda0), self.p.lambda2])
        L = np.asarray(self.p.L, dtype=float)
        self._a0 = lam[0] * np.cbrt(L)  # non-recursive injection gains (module docstring)
        self._a1 = lam[1] * np.cbrt(L) ** 2
        self._a2 = lam[2] * L
        self.counters = Counters()
        theta0 = 1.0 / self.p.T_m_nominal
        self._theta = np.full(n, theta0)  # Kalman state: θ = 1/T_m and c
        self._c = np.zeros(n)
        # Covariance [[Ptt, Ptc], [Ptc, Pcc]]; the prior on θ is loose (nominal T_m is a guess).
        self._Ptt = np.full(n, (0.5 * theta0) ** 2)
        self._Ptc = np.zeros(n)
        self._Pcc = np.full(n, 1.0)
        self.T_m = np.full(n, self.p.T_m_nominal)
        self.excitation = np.zeros(n)
        self._t = None
        self.reset()

    # -- state -----------------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget the observer's state and the current period (T̂_m and its fit are kept)."""
        n = self.p.n
        self._t = None
        self._qdot = np.zeros(n)
        self._u = None
        self._e = np.zeros(n)
        self.kappa1 = np.zeros(n)
        self.kappa2 = np.zeros(n)
        self._period = _Period(excitation=np.zeros(n))

    def reset_estimate(self) -> None:
        """Back to the nominal T_m (e.g. on a clock reset: a new experiment)."""
        self.__init__(self.p)

    @property
    def last_time(self):
        return self._t

    def _period_index(self, t: float) -> int:
        """k with t_k < t ≤ t_k + t_c (tolerant to float stamps)."""
        return int(math.ceil(t / self.p.t_c - 1e-6)) - 1

    # -- main entry ------------------------------------------------------------------------------
    def update(self, t: float, qdot, qdot_d, command_fresh: bool = True) -> bool:
        """Process one sample; False if it was ignored (duplicate, out of order, NaN)."""
        qdot = np.asarray(qdot, dtype=float)
        qdot_d = np.asarray(qdot_d, dtype=float)
        if not (math.isfinite(t) and np.all(np.isfinite(qdot)) and np.all(np.isfinite(qdot_d))):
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
            self._qdot = qdot.copy()
            self._u = qdot_d.copy()
            self.kappa1 = qdot - qdot_d
            self.kappa2 = -self._theta * self.kappa1
            self._period = _Period(k=self._period_index(t) + 1, excitation=np.zeros(self.p.n), stale=True)
            return True

        k = self._period_index(t)
        if k != self._period.k:  # the step (t_prev, t] starts a new control period
            self._close_period()  # (no-op if its tick sample already closed it)
            # Known jump of the uncertainty term and of its derivative (module docstring).
            du = qdot_d - self._u
            self.kappa1 = self.kappa1 - du
            self.kappa2 = self.kappa2 + self._theta * du
            self._period = _Period(k=k, stale=not command_fresh, excitation=np.abs(self._qdot - qdot_d))
            self.excitation = self._period.excitation
        elif not command_fresh:
            self._period.stale = True
        self._u = qdot_d.copy()

        tau = t - self._t
        dx = 0.5 * tau * (self._qdot + qdot)
        p = self._e + tau * (qdot_d + self.kappa1) + tau**2 * self.kappa2 - dx
        A = tau * self._a0
        B = tau**2 * self._a1
        C = tau**3 * self._a2
        e, s = implicit_correction(p, A, B, C)
        self.kappa2 = self.kappa2 - tau * self._a2 * s
        self.kappa1 = self.kappa1 + tau * self.kappa2 - tau * self._a1 * _signed_pow(e, 1.0 / 3.0)
        self._e = e
        self._t = t
        self._qdot = qdot.copy()

        per = self._period
        per.used += 1
        if per.used > self.p.settle_samples:
            k1, k2 = self.kappa1, self.kappa2
            per.s0 += 1
            per.s11 += k1 * k1
            per.s1 += k1
            per.s12 += k1 * k2
            per.s2 += k2
        if self._on_tick(t):  # last sample of the period: T_m is up to date when it is published
            self._close_period()
        return True

    def _on_tick(self, t: float) -> bool:
        x = t / self.p.t_c
        return abs(x - round(x)) < 1e-6

    # -- the T_m fit -----------------------------------------------------------------------------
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
            return
        use = (per.excitation >= p.excitation_threshold) & (per.s0 > 0)
        if not np.any(use):
            return
        self.counters.periods_updated += 1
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
        bt0 = Jtt * self._theta + Jtc * self._c
        bc0 = Jtc * self._theta + Jcc * self._c
        Ntt, Ntc, Ncc = Jtt + I_tt, Jtc + I_tc, Jcc + I_cc
        nb_t, nb_c = bt0 + b_t, bc0 + b_c
        ndet = Ntt * Ncc - Ntc**2
        theta = (Ncc * nb_t - Ntc * nb_c) / ndet
        c = (Ntt * nb_c - Ntc * nb_t) / ndet
        ok = use & np.isfinite(theta) & np.isfinite(c) & (ndet > 0)
        lo, hi = 1.0 / p.T_max, 1.0 / p.T_min
        self._theta = np.where(ok, np.clip(theta, lo, hi), self._theta)
        self._c = np.where(ok, c, self._c)
        self._Ptt = np.where(ok, Ncc / ndet, self._Ptt)
        self._Ptc = np.where(ok, -Ntc / ndet, self._Ptc)
        self._Pcc = np.where(ok, Ntt / ndet, self._Pcc)
        T_new = np.clip(1.0 / self._theta, p.T_min, p.T_max)
        alpha = 1.0 if p.T_m_filter_s <= 0 else 1.0 - math.exp(-p.t_c / p.T_m_filter_s)
        self.T_m = np.where(ok, self.T_m + alpha * (T_new - self.T_m), self.T_m)

    @property
    def theta_std(self) -> np.ndarray:
        """Posterior std of θ = 1/T_m [1/s] (how sure the fit is)."""
        return np.sqrt(np.maximum(self._Ptt, 0.0))

    @property
    def disturbance(self) -> np.ndarray:
        """Estimated non-decaying acceleration c [rad/s²] (servo integrator, gravity, base motion)."""
        return self._c.copy()
