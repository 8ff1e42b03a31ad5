"""The joints' first-order lag: the one model of it that the MPC, its naive reference, the delay compensation, the
kinematic test plant, the observer and the simulator's true T_m share (pure numpy).

Model (the paper's eq. 1): each joint follows its commanded velocity u = q̇_d as the lag 1/(1 + T_m s),

    q̈ = (u − q̇) / T_m.

Zero-order hold. Under u held for a time d from q̇(0) = q̇0 the exact solution (eq. 3 integrated) is

    q̇(d) = a q̇0 + (1 − a) u,    Δq = b q̇0 + c u,    a = e^{−d/T_m},  b = T_m (1 − a),  c = d − b,

i.e. the exact ZOH discretisation of the state [q, q̇]: A = [[1, b], [0, a]], B = [c, 1 − a]
(:func:`zoh_coefficients`, :func:`lag_response`). Over k periods t_c of a unit step of u held from rest, the same
closed form with d = k t_c gives q̇(k) = 1 − a^k and Δq(k) = k t_c − T_m (1 − a^k), a^k = e^{−k t_c/T_m}: the MPC's
lifted prediction (:class:`LiftedLag`) without matrix powers.

A coupled joint's step response is not one lag; its T_m is the lag closest to it in least squares over its first
0.25 s (5 nominal T_m) at the 1 kHz loop (:data:`LAG_FIT_GRID`, :func:`lag_fit`): the simulator's true T_m and the
observer's estimate are both defined so.

Element-wise over joints throughout: T_m, q̇0 and u broadcast as numpy arrays.
"""
from __future__ import annotations

import numpy as np

# s: the Gen3 joints' nominal time constant (the simulator's servo gains give it at q_home), the controllers'
# fixed T_m and the observer's start value.
NOMINAL_T_M = 0.05


def zoh_coefficients(T_m, duration: float):
    """(a, b, c) of the lag under a command held for ``duration``: q̇ ← a q̇ + (1 − a) u, Δq = b q̇ + c u."""
    T_m = np.asarray(T_m, dtype=float)
    d = float(duration)
    a = np.exp(-d / T_m)
    b = T_m * (1.0 - a)
    return a, b, d - b


def lag_response(T_m, qd0, u, duration: float):
    """(Δq, q̇ at the end) of the lag under u held for ``duration`` from velocity qd0: the exact integral."""
    a, b, c = zoh_coefficients(T_m, duration)
    return b * qd0 + c * u, a * qd0 + (1.0 - a) * u


class LiftedLag:
    """The lag over a horizon of N periods t_c, in closed form per joint (vectorised, no loop over the horizon)."""

    def __init__(self, t_c: float, N: int):
        self.t_c, self.N = float(t_c), int(N)
        self.k = np.arange(1, self.N + 1, dtype=float)
        self.k_t_c = self.k * self.t_c  # computed once: the MPC calls predict every period

    def predict(self, T_m, qd0, u):
        """Rows joints, columns k = 1..N periods ahead, each (n, N):

        V, H  the q̇ and Δq responses to a unit step of u held from period 0 on, from rest;
        dq, qd the free response: Δq and q̇ from qd0 under u held.

        A step of u starting c periods later responds as V, H shifted by c (the MPC's Toeplitz matrices).
        T_m, qd0, u: (n,) arrays.
        """
        pw = np.exp(np.outer(-self.t_c / T_m, self.k))  # a^k
        V = 1.0 - pw
        H = self.k_t_c - T_m[:, None] * V
        dq = (T_m * qd0)[:, None] * V + u[:, None] * H
        qd = qd0[:, None] * pw + u[:, None] * V
        return V, H, dq, qd


class LagJointPlant:
    """Joints as exact lags under a zero-order-hold command, with given kinematics: a kinematic test plant for
    closed-loop checks of the control laws (tests, bench), the MPC's own model integrated at the physics step, not
    the dynamic simulator (gen3_sim). ``fk_jacobian(q) -> (p, R, J)``.
    """

    def __init__(self, fk_jacobian, q0, T_m, dt: float = 0.001, qd0=None):
        self.fk_jacobian = fk_jacobian
        self.q = np.array(q0, dtype=float)
        self.qd = np.zeros_like(self.q) if qd0 is None else np.array(qd0, dtype=float)
        self.T_m = np.array(T_m, dtype=float)
        self.dt = float(dt)

    def step(self, u, duration: float) -> None:
        """Hold u for ``duration`` (a multiple of dt), integrating exactly per step."""
        for _ in range(int(round(duration / self.dt))):
            dq, self.qd = lag_response(self.T_m, self.qd, u, self.dt)
            self.q += dq

    def state(self):
        p, R, J = self.fk_jacobian(self.q)
        return p, R, J


# The fit's time grid: 1 ms samples over the first 0.25 s of the step response.
LAG_FIT_GRID = np.arange(1, 251) * 1e-3


def lag_fit(y) -> np.ndarray:
    """Per column j of y (len(LAG_FIT_GRID) × n, a unit-step response sampled on LAG_FIT_GRID), the T of the lag
    1 − e^{−t/T} closest to it in least squares: golden-section search on T in [5 ms, 1 s], all columns at once
    (the bracket shrinks to 0.618^28 of 1 s: 1.4 us)."""
    y = np.asarray(y, dtype=float)
    n = y.shape[1]
    t = LAG_FIT_GRID[:, None]

    def cost(T):
        return np.sum((y - (1.0 - np.exp(-t / T))) ** 2, axis=0)

    lo, hi = np.full(n, 0.005), np.full(n, 1.0)
    g = (5.0 ** 0.5 - 1.0) / 2.0
    a, b = hi - g * (hi - lo), lo + g * (hi - lo)
    fa, fb = cost(a), cost(b)
    for _ in range(28):
        left = fa < fb  # the minimum is in [lo, b]: b becomes hi, a becomes b, a new a
        hi = np.where(left, b, hi)
        lo = np.where(left, lo, a)
        keep = np.where(left, a, b)  # the interior point that stays, with its cost
        f_keep = np.where(left, fa, fb)
        new = np.where(left, hi - g * (hi - lo), lo + g * (hi - lo))
        f_new = cost(new)
        a = np.where(left, new, keep)
        b = np.where(left, keep, new)
        fa = np.where(left, f_new, f_keep)
        fb = np.where(left, f_keep, f_new)
    return 0.5 * (lo + hi)
