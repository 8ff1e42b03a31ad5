"""Online estimation of each joint's first-order time constant T_m (pure: numpy and usv_arm_common, no rclpy).

Model (paper eq. 1, 3): joint i follows its command q̇_d,i as the lag 1/(1 + T_m,i s). The real joint (a PI
velocity servo, gen3_sim.dynamics; on a Gen3 the drive's own loop) adds what the lag does not model: the
servo's integrator, gravity the drive does not cancel (a payload), the base's inertial forces, friction, and
the coupling of the joints through the arm's inertia. Commands reach the drive ``command_delay_s`` after their
stamp (transport and the drive's cycle).

Two estimators, selected by ``estimator``; both see only the measured joint velocities and the commands.

``paper`` — the paper's. Eq. (4), Levant's second-order sliding-mode differentiator, per joint on the
uncertainty term z = q̇ − q̇_d: κ1 → z, κ2 → ż. Discretised implicitly at the joint-state period (explicit Euler
chatters: κ2 would jump by ±λ2 L τ every sample): the output injection is evaluated at the a-posteriori error,

    p   = e + τ (q̇_d + κ1 − (q̇_prev + q̇)/2) + τ² κ2
    e⁺  + A ⌊e⁺⌉^{2/3} + B ⌊e⁺⌉^{1/3} + C Sgn(e⁺)  ∋  p,   A = τ λ̃0 L^{1/3}, B = τ² λ̃1 L^{2/3}, C = τ³ λ̃2 L
    κ2⁺ = κ2 − τ λ̃2 L s,   κ1⁺ = κ1 + τ κ2⁺ − τ λ̃1 L^{2/3} ⌊e⁺⌉^{1/3},   s ∈ Sgn(e⁺),

with λ̃ = (λ0, λ1 √λ0, λ2) the non-recursive form of eq. (4)'s gains (Levant 2003) and e = x̂ − x the error on
x = ∫q̇ (trapezoid). The inclusion has one solution (its left side is monotone): e⁺ = 0, s = p/C when |p| ≤ C
(the discrete sliding mode), else :func:`implicit_correction`. References: Brogliato, Polyakov, Efimov, IEEE TAC
65(8) 2020; Carvajal-Rubio et al., Int. J. Robust Nonlinear Control 31(9) 2021. At each command switch z jumps
by −Δq̇_d and ż by +Δq̇_d/T̂_m: both are added to κ1, κ2 so the differentiator never re-converges. L bounds |z̈|:
a_max / T_min (:func:`default_L`). Then, as the paper derives it, within each control period z decays as
e^{−t/T_m} (q̇_0 − q̇_d) (eq. 3), so at the period's end T_m = −t / ln(κ1 / (q̇_0 − q̇_d)) wherever the period
starts excited (|q̇_0 − q̇_d| ≥ ``excitation_threshold``) and the ratio lies in (0, 1); the per-period values of
1/T_m are averaged with weights (q̇_0 − q̇_d)² and forgetting ``fit_window_s``.

``tick_fit`` — the project's (default). Everything that accelerates a joint apart from its servo's response to
the command is continuous in time: gravity, the base's forces, the integrator, Coriolis terms. The command is
not: at each switch (the stamp plus the delay) it steps by Δu, and the joint accelerations jump by Θ Δu with
Θ = M⁻¹ K_p β (the servo's gain on the command through the arm's inertia, all joints coupled). On the samples
within ``window_s`` of a switch, the lag model integrated gives

    q̇(t) = smooth(t) − Θ Z(t),    Z(t) = ∫ (q̇ − q̇_d(s − delay)) ds,

and after removing a quadratic in t (the smooth part: everything continuous) only the kink at the switch is
left to explain. Θ is fitted row by row (7 × 7) by instrumental variables — the instrument is the kink the
command step alone puts into Z, a ramp Δu (t − t_switch)₊, free of measurement noise, so noise on q̇ does not
bias the fit — pooled over the switches with forgetting ``fit_window_s``, with a weak prior Θ₀ = diag(1/T_m
nominal) worth ``prior_ticks`` switches. Then T_m,i = [Θ⁻¹]_ii: with the others held by their servos, joint i
carries M_ii and T_m,i = M_ii / (K_p β)_i — what the simulator's true T_m measures. The coupling is fitted,
not assumed, so a payload or wrong link inertias are found rather than decoupled with the nominal model's
numbers. With ``inertia`` (observer_node's ``decouple_with_model``, default true) the nominal M(q) at each
switch's posture takes out what the pose alone changes: the fit runs on W = M(q) q̇, whose kink F Δu
(F = M_nom M_plant⁻¹ K_p β) does not move with the pose as Θ does, and T_m,i = [F⁻¹ M(q)]_ii at the newest
posture; without it (None) no inertia model enters and Θ is fitted as it is. A joint whose velocity in a window comes near zero (|q̇| < ``stick_velocity``, or
a sign change) sticks in friction there and leaves that window out of its row.
The variance of each T_m is the IV covariance σ²_i Ã⁻¹ U Ã⁻ᵀ of each row (σ²_i the residual level per sample,
Ã the pooled instrument-regressor products, U the instruments' energy) carried to [Θ⁻¹]_ii to first order;
:attr:`TimeConstantObserver.T_m_std`. Before any excitation it is ``T_max`` (no information).
Delay. The switch is placed at stamp + d̂: d̂ starts at ``command_delay_s`` (configured: the robot's measured or
documented command latency) and, with ``estimate_delay``, follows the candidate within ±``delay_search_s``
whose ramp correlates best with the velocity kinks (a matched filter on the same windows, pooled like Θ),
which absorbs jitter and the drive's cycle rounding.

Input handling: samples with a stamp not after the last one are ignored (counted: duplicate or out of order);
samples or commands with NaN/inf are rejected (counted); a gap longer than ``gap_reset_s`` resets the
differentiator and the pending windows (T̂_m and the pooled fits are kept). T_m is bounded to [T_min, T_max]
and never NaN or inf.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from usv_arm_common.lag import LAG_FIT_GRID, NOMINAL_T_M, lag_fit
from usv_arm_common.model import ACCELERATION_LIMITS

N_JOINTS = 7
ESTIMATORS = ("tick_fit", "paper")


def default_L(acceleration_limits, T_min: float) -> np.ndarray:
    """The bound L ≥ |z̈| of eq. (4) per joint: a_max / T_min (see the module docstring)."""
    return np.asarray(acceleration_limits, dtype=float) / float(T_min)


@dataclass
class ObserverParams:
    """Everything tunable about the observer (the node's ROS parameters map one to one onto these)."""

    estimator: str = "tick_fit"  # "tick_fit" (the project's) or "paper" (eq. 4 and T_m from κ1)
    lambda0: float = 2.0  # eq. (4) gains, recursive form; standard set (2, 1.5, 1.1)
    lambda1: float = 1.5
    lambda2: float = 1.1
    L: tuple = tuple(default_L(ACCELERATION_LIMITS, 0.01))  # the Gen3's a_max / the default T_min
    t_c: float = 0.01  # s, control period (the paper's estimator: the period eq. 3 spans)
    T_min: float = 0.01  # s, physical range of T_m
    T_max: float = 0.5
    T_m_nominal: float = NOMINAL_T_M  # s, start value (and the prior of the tick fit)
    command_delay_s: float = 0.0  # s, stamp to effect of a command (the robot's command latency)
    estimate_delay: bool = True  # refine the delay online within ±delay_search_s
    delay_search_s: float = 0.004
    window_s: float = 0.009  # s, half-width of a switch's window in the tick fit (< t_c)
    fit_window_s: float = 20.0  # s, forgetting time constant of the pooled fits
    excitation_threshold: float = 0.005  # rad/s: min |q̇_0 − q̇_d| (paper) / min RMS command step (tick fit)
    prior_ticks: float = 20.0  # weight of the prior diag(1/T_m nominal), in switches of 5 mrad/s steps
    stick_velocity: float = 0.005  # rad/s: below this a joint's window is left out (friction, tick fit)
    feedback_exclusion_s: float = 0.0015  # s: samples this far before a command's stamp are left out (closed loop)
    outlier_ratio: float = 10.0  # a window whose residual exceeds this many times the recent median is down-weighted
    solve_every: int = 10  # tick fit: switch windows between two solutions of the pooled fit
    T_m_filter_s: float = 0.0  # s: first-order low-pass of the published T_m (0 = none)
    gap_reset_s: float = 0.05  # s: a gap between samples longer than this resets the differentiator
    n: int = N_JOINTS

    def check(self) -> None:
        """ValueError with a one-line reason if a value cannot work."""
        bad = []
        if self.estimator not in ESTIMATORS:
            bad.append(f"estimator must be one of {', '.join(ESTIMATORS)} (got {self.estimator!r})")
        for k in ("lambda0", "lambda1", "lambda2", "t_c", "T_min", "T_max", "T_m_nominal", "window_s",
                  "fit_window_s", "gap_reset_s", "prior_ticks", "outlier_ratio"):
            v = getattr(self, k)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                bad.append(f"{k} must be a number > 0 (got {v!r})")
        for k in ("command_delay_s", "delay_search_s", "excitation_threshold", "stick_velocity", "T_m_filter_s",
                  "feedback_exclusion_s"):
            v = getattr(self, k)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                bad.append(f"{k} must be a number >= 0 (got {v!r})")
        L = np.asarray(self.L, dtype=float)
        if L.shape != (self.n,) or not np.all(np.isfinite(L)) or np.any(L <= 0):
            bad.append(f"L must be {self.n} numbers > 0 (got {list(self.L)!r})")
        if not bad and not (self.T_min < self.T_max and self.T_min <= self.T_m_nominal <= self.T_max):
            bad.append("need T_min < T_max and T_min <= T_m_nominal <= T_max")
        if not bad and not self.window_s < self.t_c:
            bad.append(f"window_s ({self.window_s}) must be below t_c ({self.t_c}): one switch per window")
        if not bad and self.delay_search_s >= self.window_s:
            bad.append(f"delay_search_s ({self.delay_search_s}) must be below window_s ({self.window_s})")
        if not (isinstance(self.solve_every, int) and self.solve_every >= 1):
            bad.append(f"solve_every must be an integer >= 1 (got {self.solve_every!r})")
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


def first_order_fit(Theta) -> np.ndarray:
    """Per joint i, the T of the lag closest in least squares to joint i's velocity after a unit step in its own
    command, for the coupled joints v̇ = Θ (u − v): y_i(t) = [I − e^{−Θt}]_ii (one eigendecomposition, then
    usv_arm_common.lag.lag_fit, the definition the simulator's true T_m uses). NaN where Θ is not a stable coupling
    (an eigenvalue with real part <= 0)."""
    lam, V = np.linalg.eig(np.asarray(Theta, dtype=float))
    n = lam.size
    if not np.all(np.isfinite(lam)) or np.any(lam.real <= 0):
        return np.full(n, np.nan)
    try:
        Vi = np.linalg.inv(V)
    except np.linalg.LinAlgError:
        return np.full(n, np.nan)
    # the diagonal of I − V e^{−Λt} V⁻¹ on the grid
    return lag_fit(1.0 - np.real(np.exp(-np.outer(LAG_FIT_GRID, lam)) @ (V.T * Vi)))


@dataclass
class Counters:
    accepted: int = 0
    duplicates: int = 0
    out_of_order: int = 0
    rejected_nan: int = 0
    resets: int = 0
    commands: int = 0
    commands_rejected: int = 0  # NaN/inf, or stamped before the previous command
    switches: int = 0  # command changes seen
    ticks_fitted: int = 0  # switch windows that entered the tick fit
    ticks_short: int = 0  # switch windows with too few samples on a side (gaps, irregular commands)
    stuck_windows: int = 0  # joint-windows left out because the joint came near rest (friction)
    windows_downweighted: int = 0  # windows the lag model explains far worse than the recent ones
    periods_updated: int = 0  # estimates that changed T_m (a tick fit, or a period of the paper's estimator)

    def as_dict(self) -> dict:
        return dict(self.__dict__)


class TimeConstantObserver:
    """Eq. (4) per joint and the selected T_m estimator; feed it commands and joint velocities in time order.

    ``command(t, u)``: the command stamped t (it acts from t + the command delay); ``update(t, qdot)``: a
    joint-state sample at t. A sample at t must come after every command stamped before t minus the delay
    (observer_node orders them). Read ``T_m``, ``T_m_std``, ``command_delay``, ``kappa1``, ``kappa2``,
    ``excitation``, ``counters``.
    """

    def __init__(self, params: ObserverParams | None = None, inertia=None):
        self.p = params or ObserverParams()
        self.p.check()
        self.inertia = inertia  # q -> nominal M(q) (armature included), or None: a pose-independent fit
        self._M = None  # nominal M at the newest window's posture
        p, n = self.p, self.p.n
        lam = np.array([p.lambda0, p.lambda1 * math.sqrt(p.lambda0), p.lambda2])
        L = np.asarray(p.L, dtype=float)
        self._a0 = lam[0] * np.cbrt(L)  # non-recursive injection gains (module docstring)
        self._a1 = lam[1] * np.cbrt(L) ** 2
        self._a2 = lam[2] * L
        self.counters = Counters()
        self.T_m = np.full(n, p.T_m_nominal)
        self.T_m_std = np.full(n, p.T_max)  # no information yet
        self._theta = 1.0 / self.T_m  # for the known κ2 jump
        self.excitation = np.zeros(n)
        # Tick fit: per row i (joint i's equation) the pooled Ã = Σ Δu (−a)ᵀ, B = Σ Δu b_i, U = Σ Δu Δuᵀ r'Pr,
        # the residual sums ZᵀPZ, ZᵀPV_i, V_iᵀPV_i and the degrees of freedom (module docstring).
        self._At = np.zeros((n, n, n))
        self._B = np.zeros((n, n))
        self._U = np.zeros((n, n, n))
        self._SZZ = np.zeros((n, n, n))
        self._SZV = np.zeros((n, n))
        self._SVV = np.zeros(n)
        self._dof = np.zeros(n)
        self._Suu = 0.0  # forgotten Σ ‖Δu‖² and count of the windows (excitation)
        self._nwin = 0.0
        self._t_fit = None  # time of the last window (forgetting is in time: switches need not be regular)
        self._x0 = np.eye(n) / p.T_m_nominal  # prior Θ₀ rows
        self._X = self._x0.copy()  # the current Θ̂
        self._res_hist = deque(maxlen=64)  # recent windows' residual levels per row (robust scale)
        m = max(int(round(p.window_s * 1000.0)), 3)  # the prior's scale: a full window at 1 kHz
        tau = np.arange(-m, m + 1) * 1e-3
        P = self._projector(tau, p.window_s)
        r = np.maximum(tau, 0.0)
        self._lam = p.prior_ticks * 0.005**2 * float(r @ P @ r)
        self._P_cache = {}
        self._since_solve = 0
        # Delay: candidates on an absolute grid around the configured delay, with their matched-filter scores.
        self.command_delay = float(p.command_delay_s)
        if p.estimate_delay and p.delay_search_s > 0:
            k = int(round(p.delay_search_s / 0.0005))
            grid = p.command_delay_s + 0.0005 * np.arange(-k, k + 1)
            self._delays = grid[grid >= 0.0]
        else:
            self._delays = np.array([self.command_delay])
        self._dscore = np.zeros(self._delays.size)
        self._dnorm = 0.0
        # Paper: pooled per-period 1/T_m (weights (q̇_0 − q̇_d)²).
        self._pw = np.zeros(n)
        self._pth = np.zeros(n)
        self._pth2 = np.zeros(n)
        self._pw2 = np.zeros(n)
        self._t = None
        self._cmds = deque()  # (stamp, u): commands not yet superseded in the drive
        self._u_last_cmd = np.zeros(n)  # the newest command (the drive rests before the first)
        self._t_last_cmd = None
        self._pending = deque()  # switches waiting for their window: (stamp, Δu)
        self.reset()

    # -- state -----------------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget the differentiator, the sample history and the pending windows (T̂_m and its fits are kept)."""
        n = self.p.n
        self._t = None
        self._qdot = np.zeros(n)
        self._u = np.zeros(n)
        self._u_key = None  # stamp of the command in force (switch detection)
        self._e = np.zeros(n)
        self.kappa1 = np.zeros(n)
        self.kappa2 = np.zeros(n)
        self._hist = deque()
        self._pending.clear()
        self._prev_sw = -math.inf
        self._tau = None
        self._period = None  # paper: (t0, z0) of the current period

    def reset_estimate(self) -> None:
        """Back to the nominal T_m (e.g. on a clock reset: a new experiment)."""
        self.__init__(self.p, self.inertia)

    @property
    def last_time(self):
        return self._t

    # -- inputs ----------------------------------------------------------------------------------
    def command(self, t: float, u) -> bool:
        """A command stamped t; False if rejected (NaN/inf, or stamped before the previous one)."""
        u = np.array(u, dtype=float)
        if not (math.isfinite(t) and u.shape == (self.p.n,) and math.isfinite(float(u.sum()))):
            self.counters.commands_rejected += 1
            return False
        if self._t_last_cmd is not None and t < self._t_last_cmd:
            self.counters.commands_rejected += 1
            return False
        self.counters.commands += 1
        if self._t_last_cmd is not None and t == self._t_last_cmd:  # the newer of two at one stamp wins
            self._cmds[-1] = (t, u)
            if self._pending and self._pending[-1][0] == t:
                self._pending[-1] = (t, u - self._pending[-1][2], self._pending[-1][2])
            self._u_last_cmd = u
            return True
        du = u - self._u_last_cmd
        if np.any(du != 0.0):
            self.counters.switches += 1
            self._pending.append((t, du, self._u_last_cmd))
        self._cmds.append((t, u))
        self._u_last_cmd = u
        self._t_last_cmd = t
        return True

    def _command_at(self, time: float):
        """(stamp, u) of the command in force at ``time`` (stamp + delay <= time), or (None, zeros)."""
        d = self.command_delay
        cmds = self._cmds
        while len(cmds) > 1 and cmds[1][0] + d <= time:  # superseded: never needed again
            cmds.popleft()
        if cmds and cmds[0][0] + d <= time:
            return cmds[0]
        return None, np.zeros(self.p.n)

    def update(self, t: float, qdot, q=None) -> bool:
        """Process one joint-state sample (q: the joint positions, for M(q) when the fit is decoupled with the
        model; None without them); False if ignored."""
        qdot = np.array(qdot, dtype=float)
        if not (math.isfinite(t) and qdot.shape == (self.p.n,) and math.isfinite(float(qdot.sum()))):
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
        if self._t is None:  # first sample: the differentiator starts on the measurement
            key, u = self._command_at(t)
            self._t, self._qdot, self._u, self._u_key = t, qdot, u.copy(), key
            self.kappa1 = qdot - u
            self.kappa2 = -self._theta * self.kappa1
            self._hist.append((t, qdot, q))
            return True
        # The command over (t_prev, t]: the one in force at the interval's middle.
        key, u = self._command_at(0.5 * (self._t + t))
        if key != self._u_key:
            du = u - self._u
            if self.p.estimator == "paper":
                self._close_period()
            # Known jump of the uncertainty term and of its derivative (module docstring).
            self.kappa1 = self.kappa1 - du
            self.kappa2 = self.kappa2 + self._theta * du
            self._period = (self._t, self._qdot - u)  # the paper's q̇_0 − q̇_d at the period's start
            self._u, self._u_key = u.copy(), key
        self._levant_step(t, qdot)
        self._hist.append((t, qdot, q))
        horizon = t - 2.0 * (self.p.window_s + self.p.delay_search_s) - self.p.t_c
        while self._hist and self._hist[0][0] < horizon:
            self._hist.popleft()
        if self.p.estimator == "tick_fit":
            while self._pending and self._pending[0][0] + self.command_delay + self.p.window_s <= t:
                self._fit_window(*self._pending.popleft())
        else:
            self._pending.clear()
        return True

    # -- eq. (4) ---------------------------------------------------------------------------------
    def _levant_step(self, t: float, qdot) -> None:
        tau = t - self._t
        if tau != self._tau:  # the gains scaled by the step, recomputed only when the spacing changes
            self._tau = tau
            self._ABC = (tau * self._a0, tau**2 * self._a1, tau**3 * self._a2)
            self._ta1, self._ta2 = tau * self._a1, tau * self._a2
        A, B, C = self._ABC
        p = self._e + tau * (self._u + self.kappa1 - 0.5 * (self._qdot + qdot)) + tau**2 * self.kappa2
        e, s = implicit_correction(p, A, B, C)
        self.kappa2 = self.kappa2 - self._ta2 * s
        if e.any():
            self.kappa1 = self.kappa1 + tau * self.kappa2 - self._ta1 * _signed_pow(e, 1.0 / 3.0)
        else:  # in the sliding set e⁺ = 0: no injection into κ1
            self.kappa1 = self.kappa1 + tau * self.kappa2
        self._e = e
        self._t = t
        self._qdot = qdot

    # -- the paper's T_m from κ1 -----------------------------------------------------------------
    def _close_period(self) -> None:
        if self._period is None:
            return
        t0, z0 = self._period
        dt = self._t - t0
        p = self.p
        if dt <= 0:
            return
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = self.kappa1 / z0
            theta = -np.log(ratio) / dt
        ok = (np.abs(z0) >= max(p.excitation_threshold, 1e-12)) & (ratio > 0) & (ratio < 1) & np.isfinite(theta)
        f = math.exp(-dt / p.fit_window_s)
        w = np.where(ok, z0 * z0, 0.0)
        th = np.where(ok, theta, 0.0)
        self._pw = f * self._pw + w
        self._pw2 = f * f * self._pw2 + w * w
        self._pth = f * self._pth + w * th
        self._pth2 = f * self._pth2 + w * th * th
        self.excitation = np.sqrt(self._pw)
        if not ok.any():
            return
        with np.errstate(divide="ignore", invalid="ignore"):
            mean = self._pth / self._pw
            n_eff = self._pw**2 / self._pw2
            var = np.maximum(self._pth2 / self._pw - mean * mean, 0.0) / np.maximum(n_eff - 1.0, 1.0)
        good = (self._pw > 0) & np.isfinite(mean) & (mean > 0) & (n_eff > 2.0)
        T = np.clip(1.0 / np.where(good, mean, 1.0), p.T_min, p.T_max)
        std = np.where(good, np.sqrt(var) / np.where(good, mean, 1.0) ** 2, p.T_max)
        self._publishable(good, T, std)

    # -- the project's tick fit ------------------------------------------------------------------
    @staticmethod
    def _projector(tau, h):
        x = tau / h
        X = np.stack([np.ones_like(x), x, x * x], axis=1)
        return np.eye(tau.size) - X @ np.linalg.pinv(X)

    def _window_projector(self, tau):
        key = np.round(tau * 1e7).astype(np.int64).tobytes()  # the pattern repeats at a steady sample rate
        P = self._P_cache.get(key)
        if P is None:
            if len(self._P_cache) > 256:
                self._P_cache.clear()
            P = self._P_cache[key] = self._projector(tau, self.p.window_s)
        return P

    def _fit_window(self, stamp: float, du, u_before) -> None:
        p, n = self.p, self.p.n
        t_sw = stamp + self.command_delay
        lo, hi = max(t_sw - p.window_s, self._prev_sw), t_sw + p.window_s
        if self._pending:
            hi = min(hi, self._pending[0][0] + self.command_delay)
        self._prev_sw = t_sw
        # Closed loop: the controller made this step from the joint state at its stamp, noise included, so that
        # sample's noise correlates with the instrument (closed-loop bias): samples within feedback_exclusion_s
        # of the stamp are left out (with differenced encoder velocities the next sample shares that noise),
        # as far as they come before the switch (after it they carry the kink).
        ex = p.feedback_exclusion_s
        samples = [x for x in self._hist if lo - 1e-9 <= x[0] <= hi + 1e-9]
        keep = np.array([not (abs(x[0] - stamp) < ex and x[0] <= max(t_sw, stamp) + 1e-9) for x in samples],
                        dtype=bool)
        tw = np.array([x[0] for x in samples])
        if tw.size:  # ∫ q̇ dt over every sample (a gap would make the trapezoid coarse), then the rows out
            Vall = np.stack([x[1] for x in samples])
            Call = np.zeros_like(Vall)
            np.cumsum(0.5 * (Vall[1:] + Vall[:-1]) * np.diff(tw)[:, None], axis=0, out=Call[1:])
            samples = [x for x, k in zip(samples, keep) if k]
            tw, C = tw[keep], Call[keep]
        # The window's model has 4 parameters per joint (a quadratic and the kink): 7 samples, 3 on each side, for a
        # fit with residual degrees of freedom. Within t_c = 10 ms that takes joint states at >= 500 Hz (1 kHz
        # gives ~18); at 250 Hz every window is short and T_m stays nominal (the node's diagnostics say why).
        if tw.size < 7 or np.sum(tw < t_sw - 1e-9) < 3 or np.sum(tw > t_sw + 1e-9) < 3:
            self.counters.ticks_short += 1
            return
        V = np.stack([x[1] for x in samples])
        tau = tw - t_sw
        # Pose: with the nominal M(q) at the switch the fit runs on W = M(q) q̇, whose kink F Δu (F = M_nom
        # M_plant⁻¹ K_p β) does not move with the pose as Θ does; T_m,i = [F⁻¹ M(q)]_ii at the newest posture.
        M = None
        if self.inertia is not None:
            q_sw = next((x[2] for x in reversed(samples) if x[0] <= t_sw + 1e-9 and x[2] is not None), None)
            if q_sw is not None:
                M = np.asarray(self.inertia(np.asarray(q_sw, dtype=float)), dtype=float)
                if M.shape != (n, n) or not np.all(np.isfinite(M)):
                    M = None
            if M is None:
                self.counters.ticks_short += 1
                return
            if self._M is None:  # the prior F₀: each joint the nominal lag on its own nominal inertia
                self._x0 = np.diag(np.diag(M)) / p.T_m_nominal
                if self._nwin == 0:
                    self._X = self._x0.copy()
            self._M = M
            W = V @ M.T
        else:
            W = V
        P = self._window_projector(tau)
        r = np.maximum(tau, 0.0)
        Z = C - np.outer(r, du)  # ∫ q̇ dt (trapezoid) less ∫ q̇_d dt: linear in t but for the step's ramp Δu r
        pr = P @ r
        rpr = float(pr @ r)
        a = pr @ Z
        b = pr @ W
        PZ = P @ Z
        ZPZ = Z.T @ PZ
        PW = P @ W
        ZPV = PZ.T @ W  # [j, i] = Z_jᵀ P W_i
        VPV = np.einsum("ki,ki->i", W, PW)
        stuck = (np.abs(V).min(axis=0) < p.stick_velocity) | ((V.max(axis=0) > 0) & (V.min(axis=0) < 0))
        use = ~stuck
        self.counters.stuck_windows += int(stuck.sum())
        # Robust weight: a window the current Θ̂ explains far worse than the recent ones (a joint held at a
        # position limit, a friction break-away, a dropped command) carries a disturbance the lag model has no
        # term for; every row's regressors share it, so the whole window is down-weighted.
        R = PW + PZ @ self._X.T
        res = np.einsum("ki,ki->i", R, R) / max(tw.size - 3, 1)
        hist = self._res_hist
        scale = np.median(np.stack(hist), axis=0) if len(hist) >= 8 else None
        hist.append(res)
        weight = 1.0
        if scale is not None:
            ratio = float(np.max(np.where(use, res / np.maximum(scale, 1e-300), 0.0)))
            weight = min(1.0, p.outlier_ratio / ratio) if ratio > 0 else 1.0
            if weight < 1.0:
                self.counters.windows_downweighted += 1
        f = 1.0 if self._t_fit is None else math.exp(-(t_sw - self._t_fit) / p.fit_window_s)
        self._t_fit = t_sw
        self.counters.ticks_fitted += 1
        w = use.astype(float) * weight
        self._At = f * self._At + w[:, None, None] * np.outer(du, -a)[None]
        self._B = f * self._B + w[:, None] * (du[None, :] * b[:, None])
        self._U = f * self._U + w[:, None, None] * (np.outer(du, du) * rpr)[None]
        self._SZZ = f * self._SZZ + w[:, None, None] * ZPZ[None]
        self._SZV = f * self._SZV + w[:, None] * ZPV.T
        self._SVV = f * self._SVV + w * VPV
        self._dof = f * self._dof + w * (tw.size - 3)
        self._Suu = f * self._Suu + float(du @ du)
        self._nwin = f * self._nwin + 1.0
        self.excitation = np.full(n, math.sqrt(self._Suu / self._nwin))
        if self._delays.size > 1:
            self._update_delay(tw, stamp, P, W, du, use, weight)
        self._since_solve += 1
        if self._since_solve >= p.solve_every:  # the pooled fit moves slowly (fit_window_s): no need per window
            self._since_solve = 0
            self._solve()

    def _update_delay(self, tw, stamp, P, V, du, use, weight) -> None:
        """Matched filter: which delay's step response explains the kinks best (module docstring, Delay). The
        shape is each joint's lag response T (1 − e^{−(t − t_c)/T}) with the current T̂_m, not its ramp alone:
        the ramp would favour early candidates wherever samples are left out before the switch."""
        R = np.maximum(tw[:, None] - (stamp + self._delays)[None, :], 0.0)  # (N, candidates)
        S = self.T_m[None, None, :] * -np.expm1(-R[:, :, None] / self.T_m[None, None, :])  # (N, c, joints)
        PS = np.einsum("kl,lcj->kcj", P, S)
        norm = np.sqrt(np.maximum(np.einsum("kcj,kcj->cj", PS, S), 1e-300))
        s = weight * (np.einsum("kcj,kj->cj", PS, V) / norm * np.where(use, du, 0.0)[None, :]).sum(axis=1)
        f = math.exp(-self.p.t_c / self.p.fit_window_s)
        self._dscore = f * self._dscore + s
        self._dnorm = f * self._dnorm + 1.0
        if self._dnorm < 20.0:  # a few windows before the estimate moves
            return
        c = int(np.argmax(self._dscore))
        d = self._delays[c]
        if 0 < c < self._delays.size - 1:  # parabolic refinement between the grid points
            y0, y1, y2 = self._dscore[c - 1], self._dscore[c], self._dscore[c + 1]
            den = y0 - 2.0 * y1 + y2
            if den < 0:
                d += 0.5 * (y0 - y2) / den * (self._delays[1] - self._delays[0])
        self.command_delay = float(d)

    def _solve(self) -> None:
        p, n = self.p, self.p.n
        if self._nwin < 5.0 or math.sqrt(self._Suu / self._nwin) < p.excitation_threshold:
            return
        lamI = self._lam * np.eye(n)
        A = self._At + lamI[None]
        rhs = self._B + self._lam * self._x0
        try:
            X = np.linalg.solve(A, rhs[..., None])[..., 0]  # rows of Θ
            H = np.linalg.inv(X)
            self._X = X
        except np.linalg.LinAlgError:
            return
        HM = H if self._M is None else H @ self._M
        T = np.diag(HM).copy()
        if not (np.all(np.isfinite(T)) and np.all(np.isfinite(H))):
            return
        # Variance: σ²_i Ã⁻¹ U Ã⁻ᵀ per row, carried to T_j = [F⁻¹ M]_jj (∂T_j/∂F_ab = −H_ja [H M]_bj).
        res = self._SVV + 2.0 * np.einsum("ij,ij->i", X, self._SZV) + np.einsum("ij,ijk,ik->i", X, self._SZZ, X)
        sig2 = np.maximum(res, 0.0) / np.maximum(self._dof - n, 1.0)
        Ainv = np.linalg.inv(A)
        cov = sig2[:, None, None] * (Ainv @ self._U @ np.transpose(Ainv, (0, 2, 1)))
        G = -np.einsum("ja,bj->jab", H, HM)
        var = np.einsum("jil,ilm,jim->j", G, cov, G)
        good = (T > 0) & np.isfinite(var)
        std = np.where(good, np.sqrt(np.maximum(var, 0.0)), p.T_max)
        # With the joints coupled, each joint's own step response is not one lag: the T_m of eq. (1) is the lag
        # that fits it best (least squares over its first 0.25 s), from Θ = M(q)⁻¹ F of this fit (Θ = F without
        # a model). Its relative uncertainty is taken as that of [F⁻¹ M]_ii.
        T_fit = first_order_fit(X if self._M is None else np.linalg.solve(self._M, X))
        ok = np.isfinite(T_fit) & (T_fit > 0)
        std = np.where(ok & good, std * T_fit / np.where(good, T, 1.0), std)
        T = np.where(ok, T_fit, T)
        self._publishable(good, np.clip(np.where(good, T, p.T_m_nominal), p.T_min, p.T_max), std)

    def _publishable(self, good, T, std) -> None:
        if not np.any(good):
            return
        p = self.p
        self.counters.periods_updated += 1
        alpha = 1.0 if p.T_m_filter_s <= 0 else 1.0 - math.exp(-p.t_c / p.T_m_filter_s)
        self.T_m = np.where(good, self.T_m + alpha * (T - self.T_m), self.T_m)
        self.T_m_std = np.where(good, np.minimum(std, p.T_max), self.T_m_std)
        self._theta = 1.0 / self.T_m

    @property
    def theta(self) -> np.ndarray:
        """The tick fit's Θ = M⁻¹ K_p β estimate (rows per joint, prior included) [1/s], for diagnostics."""
        A = self._At + self._lam * np.eye(self.p.n)[None]
        return np.linalg.solve(A, (self._B + self._lam * self._x0)[..., None])[..., 0]
