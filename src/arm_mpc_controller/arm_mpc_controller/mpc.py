"""The paper's MPC (eqs. 5-8) solved with OSQP: pure core (numpy, osqp and usv_arm_common; no rclpy).

Model (paper eqs. 1, 3, 5-7): usv_arm_common.lag, the joints' first-order lag q̈ = (u - q̇)/T_m on the commanded
joint velocity u = q̇_d. Over one control period t_c, with a = exp(-t_c/T_m) (element-wise):

    q̇(k+1) = a⊙q̇(k) + (1-a)⊙u(k)
    Δq over the period = b⊙q̇(k) + c⊙u(k),   b = T_m(1-a),  c = t_c - T_m(1-a)

(the exact integral of eq. 3). With J frozen over the horizon (the paper's assumption), the end-effector state
X = [x, ẋ] follows x(k+1) = x(k) + J(b⊙q̇(k) + c⊙u(k)), ẋ(k) = J q̇(k). This is eqs. (7a)-(7c) written with the
measured q̇_0 instead of J⁻¹ẋ_0: the Gen3 is redundant (J is 6x7), so J⁻¹ does not exist, and the joint-space
form is exact where the paper's is not. The attitude part of x is the rotation vector relative to the current
orientation (x_rot(0) = 0), so the reference supplies log(R_ref(k) R_0ᵀ): no Euler-angle wrap, no gimbal lock.

Because the joint dynamics are diagonal, the condensed ("dense") prediction matrices are built per joint with
vectorised numpy (closed-form step responses of eq. 6, lag.LiftedLag, indexed into Toeplitz matrices, two small
BLAS products for the Hessian): no Python loop over the horizon. Decision variables are the increments
Δu(0..N_c-1) (u held after N_c), cost (8a) with Q on the pose and velocity errors and R on Δu, bounds (8c) on u
and on Δu (which includes u(0) - u_prev).

OSQP is set up once, with a structurally dense upper-triangular Hessian, so every period only
``update(Px=, q=, l=, u=)`` runs (A never changes), warm-started from the previous solution. The part that depends
on T_m only (the Toeplitz arrays and their Gram products) is kept while T_m repeats bit for bit (fixed-T_m laws);
buffers and index tables made once replace per-period allocation, concatenation and fancy indexing.

Departures from the paper, and why:
* ``R_u``: a small weight on u itself (default 1e-3). The paper's cost has none; on a redundant arm a null-space
  joint velocity changes neither x nor ẋ, and with only Δu penalised it would persist forever (self-motion
  drift). On the kinematic plant's circle, 1e-3 cuts the null-space joint speed about tenfold (0.11 -> 0.01
  rad/s) and leaves the tracking error unchanged (0.19 mm either way).
* Commands must stay within both bounds whatever happens: u_prev is first clipped into ±u_max (otherwise the
  problem could be infeasible), and the chosen command is clipped into [u_prev ± du_max] ∩ [±u_max] as a last
  guard against the solver's ε-feasibility; a clip larger than ``guard_tolerance`` is counted.
"""
from __future__ import annotations

import math
import signal
import time
from dataclasses import dataclass, field, fields

import numpy as np
import osqp
import scipy.sparse as sp

from usv_arm_common.lag import LiftedLag, zoh_coefficients
from usv_arm_common.model import ACCELERATION_LIMITS, VELOCITY_LIMITS

_T_C = 0.01  # s, the default control period
# The Gen3's limits as defaults only (the controller node passes its own parameters). _GEN3_U_MAX: what
# controller_node imports; usv_arm_common.model.VELOCITY_LIMITS is the name to use.
_GEN3_U_MAX = tuple(float(x) for x in VELOCITY_LIMITS)


@dataclass
class MPCParams:
    """Tunables of the MPC (names as in the paper where it has them). Units: SI, rad."""

    N_p: int = 20  # prediction horizon [periods]
    N_c: int = 10  # control horizon [periods]; u is held after N_c
    t_c: float = _T_C  # control period [s]
    Q_pos: tuple = (2000.0, 2000.0, 2000.0)  # weight on position error [1/m^2]
    Q_rot: tuple = (500.0, 500.0, 500.0)  # weight on rotation-vector error [1/rad^2]
    # Weight on ẋ error [v (s/m)^2, w (s/rad)^2]. It damps the approach: with (1, 0.3) a 6 cm step overshoots
    # by 7 % (the 0.2 s horizon sees the target too late at the acceleration limit); (20, 5) gives none and
    # leaves circle tracking at 0.15 mm (test_mpc.py, kinematic plant).
    Q_vel: tuple = (20.0, 20.0, 20.0, 5.0, 5.0, 5.0)
    R: tuple = (0.05,) * 7  # weight on Δu [(s/rad)^2]
    R_u: tuple = (1e-3,) * 7  # weight on u (null-space damping, see module doc)
    u_max: tuple = _GEN3_U_MAX  # joint velocity limits [rad/s]
    du_max: tuple = tuple(float(x) for x in ACCELERATION_LIMITS * _T_C)  # per-period change limits a_max·t_c [rad/s]
    # OSQP time limit per solve [s]; 0 = none. A hit depends on CPU load (→ fallback), so lockstep runs that
    # must repeat exactly should set 0 and rely on max_iter, which bounds the solve deterministically.
    max_solve_time_s: float = 0.005
    # OSQP tolerances (its defaults). 1e-4 costs ~15 iterations a period instead of ~5-10 and leaves the
    # kinematic plant's circle error where it is (0.19 mm): not worth it at 100 Hz.
    eps_abs: float = 1e-3
    eps_rel: float = 1e-3
    max_iter: int = 200
    polish: bool = False
    warm_start: bool = True
    # Ruiz equilibration passes. OSQP re-runs them on every P update: its default 10 cost about as much as the
    # refactorisation itself. With these weights the QP is already well scaled: on the bench sequence 0 passes
    # give the same median iterations (5) and a command 40x closer to the exact optimum than 1 pass
    # (5e-6 vs 2e-4 rad/s median). Raise it if you change the weights by orders of magnitude.
    scaling: int = 0
    check_termination: int = 5  # test convergence every 5 iterations (OSQP's 25 forces >= 25 iterations)
    guard_tolerance: float = 1e-6  # [rad/s] last-guard clips larger than this are counted

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, (list, np.ndarray)):
                setattr(self, f.name, tuple(float(x) for x in v))

    @classmethod
    def from_dict(cls, values: dict) -> "MPCParams":
        """Build from a {name: value} mapping (e.g. ROS parameters); unknown keys are an error."""
        known = {f.name for f in fields(cls)}
        bad = sorted(set(values) - known)
        if bad:
            raise ValueError(f"MPCParams: unknown parameter(s) {bad}; known: {sorted(known)}")
        return cls(**values)


@dataclass
class MPCResult:
    u: np.ndarray  # (n,) command for this period, inside both bounds
    status: str  # 'solved', 'solved_inaccurate', 'fallback_shifted', 'fallback_zero'
    iterations: int = 0
    solve_time_s: float = 0.0  # OSQP run time (update + factorisation + iterations)
    active_constraints: int = 0  # bounds active in the plan (|Δu| or |u| at its limit)
    u_sequence: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))  # (N_c, n) planned u
    reason: str = ""  # why a fallback was taken (solver status or rejected input)
    total_time_s: float = 0.0  # the whole solve() call, model build included
    clipped: bool = False  # the last guard moved the command by more than guard_tolerance


_ACCEPTED = {"solved": "solved", "solved inaccurate": "solved_inaccurate"}


def _vec(v, n: int, name: str) -> np.ndarray:
    a = np.asarray(v, dtype=float).reshape(-1)
    if a.size == 1:
        a = np.full(n, float(a[0]))
    if a.shape != (n,):
        raise ValueError(f"MPCParams.{name}: expected {n} values, got {a.size}")
    return a


def _osqp_settings(p: MPCParams) -> dict:
    return dict(
        eps_abs=p.eps_abs,
        eps_rel=p.eps_rel,
        max_iter=int(p.max_iter),
        polishing=bool(p.polish),
        warm_starting=bool(p.warm_start),
        time_limit=float(p.max_solve_time_s) if p.max_solve_time_s > 0 else 1e10,
        verbose=False,
        # A fixed rho-adaptation interval (not one derived from measured setup time) keeps solutions
        # independent of CPU load.
        adaptive_rho_interval=25,
        scaling=int(p.scaling),
        check_termination=int(p.check_termination),
    )


def check_params(p: MPCParams, n: int) -> dict:
    """Validated numpy views of the parameters; ValueError with one clear line if something is wrong."""
    if int(p.N_p) < 1 or int(p.N_c) < 1 or int(p.N_c) > int(p.N_p):
        raise ValueError(f"MPCParams: need 1 <= N_c <= N_p, got N_c={p.N_c}, N_p={p.N_p}")
    if not (math.isfinite(p.t_c) and p.t_c > 0):
        raise ValueError(f"MPCParams.t_c: expected a period > 0 s, got {p.t_c}")
    out = {
        "Qx": np.concatenate([_vec(p.Q_pos, 3, "Q_pos"), _vec(p.Q_rot, 3, "Q_rot")]),
        "Qv": _vec(p.Q_vel, 6, "Q_vel"),
        "R": _vec(p.R, n, "R"),
        "R_u": _vec(p.R_u, n, "R_u"),
        "u_max": _vec(p.u_max, n, "u_max"),
        "du_max": _vec(p.du_max, n, "du_max"),
    }
    if not (p.eps_abs > 0 and p.eps_rel >= 0 and int(p.max_iter) >= 1 and int(p.check_termination) >= 1
            and int(p.scaling) >= 0 and p.max_solve_time_s >= 0 and p.guard_tolerance >= 0):
        raise ValueError("MPCParams: need eps_abs > 0, eps_rel >= 0, max_iter >= 1, check_termination >= 1, "
                         f"scaling >= 0, max_solve_time_s >= 0, guard_tolerance >= 0 (got {p})")
    for k in ("Qx", "Qv", "R_u"):
        if not np.all(np.isfinite(out[k]) & (out[k] >= 0)):
            raise ValueError(f"MPCParams: weights {k} must be finite and >= 0")
    for k in ("R", "u_max", "du_max"):
        if not np.all(np.isfinite(out[k]) & (out[k] > 0)):
            raise ValueError(f"MPCParams.{k}: expected finite values > 0 (R > 0 keeps the QP strictly convex)")
    return out


class _Problem:
    """Shape-dependent constants shared by MPC and NaiveMPC: constraint matrix, index tables."""

    def __init__(self, n: int, N_p: int, N_c: int):
        self.n, self.N_p, self.N_c = n, N_p, N_c
        self.nz = n * N_c  # variable (c, i) at index c*n + i: time-major
        # A = [I ; L ⊗ I]: rows 0..nz-1 bound Δu, rows nz..2nz-1 bound u(c) = u_prev + Σ_{c'<=c} Δu(c').
        L = np.tril(np.ones((N_c, N_c)))
        self.A = sp.vstack([sp.identity(self.nz), sp.kron(L, sp.identity(n))], format="csc")
        self.A.sort_indices()


_sum, _min, _max = np.add.reduce, np.minimum.reduce, np.maximum.reduce  # without np.sum's Python wrapper
_dot = np.dot


def _all_finite(a: np.ndarray) -> bool:
    """np.all(np.isfinite(a)) at under half the cost when it holds: a finite sum means every element is finite."""
    return math.isfinite(_sum(a, axis=None)) or bool(np.isfinite(a).all())


def fallback_command(u_prev, target, u_max, du_max) -> np.ndarray:
    """target moved at most du_max from u_prev, then clipped to ±u_max: inside both bounds if |u_prev| <= u_max."""
    # np.minimum/np.maximum: same result as np.clip at a third of its call overhead (hot path).
    u = np.minimum(np.maximum(target, u_prev - du_max), u_prev + du_max)
    return np.minimum(np.maximum(u, -u_max), u_max)


class MPC:
    """The condensed MPC with OSQP set up once and updated in place every period."""

    def __init__(self, n_joints: int, params: MPCParams):
        self.n = int(n_joints)
        self.params = params
        w = check_params(params, self.n)
        self._Qx, self._Qv, self._R, self._Ru = w["Qx"], w["Qv"], w["R"], w["R_u"]
        self.u_max, self.du_max = w["u_max"], w["du_max"]
        n, Np, Nc = self.n, int(params.N_p), int(params.N_c)
        self.N_p, self.N_c, self.t_c = Np, Nc, float(params.t_c)
        self._prob = _Problem(n, Np, Nc)
        nz = self._prob.nz
        # Toeplitz index table: Pd[i, k-1, c] = step_response_i[k-1-c] for k-1 >= c, else the zero column.
        kk = np.arange(Np)[:, None]
        cc = np.arange(Nc)[None, :]
        self._toep = np.where(kk >= cc, kk - cc, Np)  # (Np, Nc)
        self._lag = LiftedLag(self.t_c, Np)
        # u(m) = u_prev + Σ_c M[m, c] Δu(c): Δu(c) acts from period c on; after N_c the last u is held.
        M = (np.arange(Nc)[None, :] <= np.minimum(np.arange(Np), Nc - 1)[:, None]).astype(float)
        self._Mt1 = M.sum(axis=0)  # (Nc,) for the gradient of the R_u term
        self._joint_blocks = self._Ru[:, None, None] * (M.T @ M) + self._R[:, None, None] * np.eye(Nc)
        # Upper triangle of the (dense) Hessian in CSC order: column j holds rows 0..j. Passed with explicit
        # entries everywhere so the sparsity pattern never changes and update(Px=...) always applies.
        cols, rows = np.tril_indices(nz)
        self._triu_rows, self._triu_cols = rows.astype(np.int64), cols
        (cr, ir), (cc_, jc) = np.divmod(rows, n), np.divmod(cols, n)  # variable index = c*n + i
        self._triu_from_H = ((ir * Nc + cr) * n + jc) * Nc + cc_
        blocks = np.zeros((nz, nz))
        for i in range(n):  # set-up only: R on Δu and R_u on u, one (Nc, Nc) block per joint
            blocks[i::n, i::n] = self._joint_blocks[i]
        self._Px_const = blocks[rows, cols]
        self._P_indptr = np.concatenate([[0], np.cumsum(np.arange(1, nz + 1))]).astype(np.int64)
        self._reach = np.arange(1, Nc + 1)[:, None] * self.du_max[None, :]
        self._reach_tmp = np.empty((Nc, n))
        self._l = np.concatenate([-np.tile(self.du_max, Nc), np.zeros(nz)])
        self._u = np.concatenate([np.tile(self.du_max, Nc), np.zeros(nz)])
        self._l_u, self._u_u = self._l[nz:].reshape(Nc, n), self._u[nz:].reshape(Nc, n)  # the u(c) rows
        self._neg_u_max = -self.u_max
        tol = 10.0 * params.eps_abs + 1e-9  # a bound counts as active within the solver's tolerance
        self._active_at = np.stack([self.du_max - tol, self.u_max - tol])[:, None, :]  # |Δu|, |u| above: active
        self._mag = np.empty((2, Nc, n))
        self._mag_active = np.empty((2, Nc, n), dtype=bool)
        self._zeros = np.zeros(n)  # u_pref's default (never written)
        # Hot-path tables and buffers, so that a period neither allocates the prediction arrays nor loops.
        # One gather fills, from [Hc | 0] and [Vc | 0] (self._resp, column N_p stays 0 for k <= c), the Toeplitz
        # arrays in the layouts the products below need: AdT, AvT ((i,c), k), contiguous, and Pd, Pv [i, k, c]
        # as views of (k, c, i) memory, the strides numpy's fancy indexing gave them (numpy's own loop then
        # forms the gradient's sums, not BLAS, in the same order as before).
        Np1 = Np + 1
        idx_T = (np.arange(n)[:, None, None] * Np1 + self._toep.T[None, :, :]).reshape(-1)  # (n, Nc, Np)
        idx_P = (np.arange(n)[None, None, :] * Np1 + self._toep[:, :, None]).reshape(-1)  # (Np, Nc, n)
        self._gather = np.concatenate([idx_T, idx_T + n * Np1, idx_P, idx_P + n * Np1])
        self._resp = np.zeros((2, n, Np1))
        self._toep_arrays = np.empty(self._gather.size)
        m = n * Nc * Np
        self._AdvT = self._toep_arrays[:2 * m].reshape(2, nz, Np)  # AdT and AvT
        self._PdPv = self._toep_arrays[2 * m:].reshape(2, Np, Nc, n).transpose(0, 3, 1, 2)  # [s, i, k, c]
        # G = [AdT AdTᵀ, AvT AvTᵀ], indexed [(i,c), (j,d)]: its entries in the upper triangle of P, for the T_m
        # they were made with.
        self._G_tri = np.concatenate([self._triu_from_H, self._triu_from_H + nz * nz])
        self._G_upper = None
        self._T_m_key = b""
        self._W = np.empty((2, n, n))  # Jᵀ Q_x J and Jᵀ Q_v J
        W_tri = ir * n + jc
        self._W_tri = np.concatenate([W_tri, W_tri + n * n])
        self._ntri = rows.size
        self._gw = np.empty((2, Np, n))  # Q-weighted errors through J, per period and joint
        self._solver: osqp.OSQP | None = None
        self._ext = None  # the compiled solver inside self._solver (see _osqp_solve)
        # Fallback state: last accepted plan and how many periods old it is.
        self._plan: np.ndarray | None = None  # (Nc, n)
        self._plan_age = 0
        self._last_u = np.zeros(n)
        # Counters (read by the node for diagnostics).
        self.solves = 0
        self.failures = 0  # periods answered by a fallback
        self.consecutive_failures = 0
        self.rejected_inputs = 0  # non-finite or non-positive inputs refused before the solver
        self.guard_clips = 0  # last-guard clips larger than guard_tolerance
        self.last_status = "none"

    # -- model -----------------------------------------------------------------------------------
    def build_qp(self, J, x0, qd0, T_m, X_d, u_prev, u_pref=None, u_bounds=None):
        """Condensed QP (cost/2 form): P (nz, nz) dense symmetric, q (nz,), l (2nz,), u (2nz,); variable c*n + i."""
        Px, g, lo, hi = self._build(J, x0, qd0, T_m, X_d, u_prev, self._pref(u_pref), u_bounds)
        nz = self._prob.nz
        P = np.zeros((nz, nz))
        P[self._triu_rows, self._triu_cols] = Px
        return P + np.triu(P, 1).T, g, lo.copy(), hi.copy()

    def _pref(self, u_pref):
        return np.zeros(self.n) if u_pref is None else np.asarray(u_pref, dtype=float).reshape(-1)

    def _build(self, J, x0, qd0, T_m, X_d, u_prev, u_pref, u_bounds=None):
        """The hot path: upper triangle of P in OSQP's CSC order (Px), q, l, u (Px and q new; l, u buffers).

        The lag's closed forms per joint, k = 1..N_p periods ahead (lag.LiftedLag): the q̇ and Δq responses Vc, Hc
        to a unit step of u held from period 0 on, and the free response (u held at u_prev). A Δu applied from
        period c on acts like such a step started c periods later, so the prediction matrices are Toeplitz in
        (k - c) and are filled by indexing these two vectors: no loop, no matrix power.

        Every product keeps its operands' shapes and memory layouts (hence the buffers' shapes), so numpy picks the
        same BLAS routine with the same arguments and each sum is formed in the same order: OSQP gets the same
        doubles, and the commands stay bit for bit those of a plain numpy build of the same formulas
        (test_mpc.py checks the QP against NaiveMPC's).
        """
        n, Np, Nc = self.n, self.N_p, self.N_c
        Vc, Hc, d_free, v_free = self._lag.predict(T_m, qd0, u_prev)  # (n, Np) each
        key = T_m.tobytes()
        if key != self._T_m_key:  # the T_m-only part: redone only when T_m changes (fixed-T_m laws keep it)
            resp = self._resp
            resp[0, :, :Np] = Hc
            resp[1, :, :Np] = Vc
            # AdT[(i,c), k] = Pd[i, k, c]: weight of Δu_i(c) in Δq_i(k) (zero for k <= c); AvT, Pv for q̇_i(k).
            resp.take(self._gather, out=self._toep_arrays, mode="clip")  # "clip": no temporary copy for out=
            AdvT = self._AdvT
            G = np.matmul(AdvT, AdvT.transpose(0, 2, 1))  # one syrk each: A Aᵀ of a contiguous A
            self._G_upper = G.take(self._G_tri)
            self._T_m_key = key
        # Predicted pose and velocity errors (Np, 6). np.dot: the same BLAS call as @ at less overhead.
        e_x = _dot(d_free.T, J.T)
        e_x += x0
        e_x -= X_d[:, :6]
        e_v = _dot(v_free.T, J.T)
        e_v -= X_d[:, 6:]
        # Hessian: H[(c,i),(d,j)] = W_x[i,j] Σ_k Pd[i,k,c] Pd[j,k,d] + (same for v), W = Jᵀ Q J; its upper
        # triangle from the gathered G entries (element-wise products do not care about the order), plus the
        # constant R / R_u blocks.
        W = self._W
        W[0] = _dot(J.T * self._Qx, J)
        W[1] = _dot(J.T * self._Qv, J)
        GW = self._G_upper * W.take(self._W_tri)
        Px = GW[:self._ntri]
        Px += GW[self._ntri:]
        Px += self._Px_const
        # g[c, i] = Σ_k Pd[i, k, c] gx[k, i] + (the same for v), gx = (e_x Q_x) J: batched vector-matrix products
        e_x *= self._Qx
        e_v *= self._Qv
        gw = self._gw
        gw[0] = _dot(e_x, J)
        gw[1] = _dot(e_v, J)
        gg = np.matmul(gw.transpose(0, 2, 1)[:, :, None, :], self._PdPv)  # (2, n, 1, Nc)
        g = np.empty((Nc, n))
        np.add((gg[0] + gg[1])[:, 0, :].T, self._Mt1[:, None] * (self._Ru * (u_prev - u_pref))[None, :], out=g)
        # l and u: the Δu rows never change, the u rows are written in place (build_qp hands out copies).
        lo, hi = self._l, self._u
        if u_bounds is None:
            np.subtract(self._neg_u_max, u_prev, out=self._l_u)
            np.subtract(self.u_max, u_prev, out=self._u_u)
        else:  # tighter command bounds (joint limits), never tighter than what Δu can reach by period c
            reach, t = self._reach, self._reach_tmp  # (Nc, n): (c+1) du_max
            u_lo, u_hi = u_bounds
            np.minimum(np.maximum(u_lo, self._neg_u_max), np.add(u_prev, reach, out=t), out=t)
            np.subtract(t, u_prev, out=self._l_u)
            np.maximum(np.minimum(u_hi, self.u_max), np.subtract(u_prev, reach, out=t), out=t)
            np.subtract(t, u_prev, out=self._u_u)
        return Px, g.reshape(-1), lo, hi

    # -- solve -----------------------------------------------------------------------------------
    def solve(self, J, x0, qd0, T_m, X_d, u_prev, u_pref=None, u_bounds=None) -> MPCResult:
        """One control period: the command u(0) and the plan. Never raises on bad values (→ fallback).

        ``u_pref`` (7,): the joint velocity the R_u term pulls u towards (default 0). The facade passes a
        null-space posture velocity, so the arm's self-motion is steered instead of merely damped.
        ``u_bounds`` (lo, hi), each (7,): command bounds inside ±u_max over the control horizon (the facade's
        joint-limit damper); where the Δu bound cannot reach them by period c, the reachable command is the bound.
        """
        t0 = time.perf_counter()
        n, Nc = self.n, self.N_c
        # C order for J: the products in _build are written for it (a no-op for the node's J).
        J = np.ascontiguousarray(J, dtype=float)
        x0 = np.asarray(x0, dtype=float).reshape(-1)
        qd0 = np.asarray(qd0, dtype=float).reshape(-1)
        T_m = np.asarray(T_m, dtype=float).reshape(-1)
        X_d = np.asarray(X_d, dtype=float)
        u_prev = np.asarray(u_prev, dtype=float).reshape(-1)
        if (J.shape != (6, n) or x0.shape != (6,) or qd0.shape != (n,) or T_m.shape != (n,)
                or X_d.shape != (self.N_p, 12) or u_prev.shape != (n,)):
            expect = {"J": (J, (6, n)), "x0": (x0, (6,)), "qd0": (qd0, (n,)), "T_m": (T_m, (n,)),
                      "X_d": (X_d, (self.N_p, 12)), "u_prev": (u_prev, (n,))}
            for name, (arr, shape) in expect.items():
                if arr.shape != shape:
                    raise ValueError(f"MPC.solve: {name} has shape {arr.shape}, expected {shape}")
        # One sum for the common case (a NaN or inf anywhere makes it non-finite); the checks one by one if not.
        total = _sum(u_prev) + _sum(J, None) + _sum(x0) + _sum(qd0) + _sum(T_m) + _sum(X_d, None)
        if math.isfinite(total) and _min(T_m) > 0:
            bad = ""
        else:
            if not _all_finite(u_prev):
                self.rejected_inputs += 1
                u_prev = self._last_u.copy()
            bad = self._bad_input(J, x0, qd0, T_m, X_d)
        # A previous command outside ±u_max would make the rate bound and the velocity bound conflict.
        u_prev = np.minimum(np.maximum(u_prev, self._neg_u_max), self.u_max)
        if bad:
            self.rejected_inputs += 1
            return self._fallback(u_prev, bad, t0)
        if u_pref is None:
            u_pref = self._zeros
        else:
            u_pref = np.asarray(u_pref, dtype=float).reshape(-1)
            if u_pref.shape != (n,) or not _all_finite(u_pref):
                u_pref = self._zeros
        if u_bounds is not None:
            u_bounds = tuple(np.asarray(b, dtype=float).reshape(-1) for b in u_bounds)
            if (len(u_bounds) != 2 or u_bounds[0].shape != (n,) or u_bounds[1].shape != (n,)
                    or not (_all_finite(u_bounds[0]) and _all_finite(u_bounds[1]))):
                u_bounds = None
        Px, q, lo, hi = self._build(J, x0, qd0, T_m, X_d, u_prev, u_pref, u_bounds)
        try:
            info, z = self._osqp_solve(Px, q, lo, hi)
        except (osqp.OSQPException, ValueError, RuntimeError) as e:  # OSQP refused the data: answer safely
            return self._fallback(u_prev, f"solver error: {type(e).__name__} {e.args}", t0)
        self.solves += 1
        status = _ACCEPTED.get(info.status)
        if status is None or z is None or not _all_finite(z):
            return self._fallback(u_prev, f"solver: {info.status}", t0, info)
        du = z.reshape(Nc, n)
        seq = np.add.accumulate(du, axis=0)  # np.cumsum's loop
        seq += u_prev
        np.maximum(seq, self._neg_u_max, out=seq)
        np.minimum(seq, self.u_max, out=seq)
        # The last guard, fallback_command(u_prev, seq[0], u_max, du_max): its final clip into ±u_max cannot
        # move anything here (seq[0] and u_prev are inside ±u_max), so only the rate clip is done.
        u_cmd = np.minimum(np.maximum(seq[0], u_prev - self.du_max), u_prev + self.du_max)
        clipped = bool(_max(np.abs(u_cmd - seq[0])) > self.params.guard_tolerance)
        self.guard_clips += clipped
        seq[0] = u_cmd
        mag = self._mag
        np.abs(du, out=mag[0])
        np.abs(seq, out=mag[1])
        active = int(np.count_nonzero(np.greater(mag, self._active_at, out=self._mag_active)))
        self._plan, self._plan_age = seq, 0
        self.consecutive_failures = 0
        self._last_u = u_cmd.copy()
        self.last_status = status
        return MPCResult(u=u_cmd, status=status, iterations=int(info.iter), solve_time_s=info.run_time,
                         active_constraints=active, u_sequence=seq, total_time_s=time.perf_counter() - t0,
                         clipped=clipped)

    def _osqp_solve(self, Px, q, lo, hi):
        """OSQP set up on the first call, then updated in place (A never changes) and solved: (info, x).

        The one place that uses OSQP's private compiled solver, ``OSQP._solver`` (the object osqp==1.1.3's wrapper
        calls): the public update/solve add ~30 us a period of bookkeeping we do not use (a derivative cache, an
        info namespace, clipping l/u to OSQP_INFTY, which our finite bounds never reach). Same object, same calls
        (test_compiled_solver_calls_match_the_public_osqp_api); with another wrapper lacking it, the public API.
        OSQP warm-starts from its last iterate (warm_starting=True). Measured on the bench sequence: median 5
        iterations, against 10 when starting from the plan shifted by one period.
        """
        ext = self._ext
        if self._solver is None:
            solver = osqp.OSQP()
            P_csc = sp.csc_matrix((Px, self._triu_rows, self._P_indptr), shape=(self._prob.nz, self._prob.nz))
            solver.setup(P_csc, q, self._prob.A, lo, hi, **_osqp_settings(self.params))
            self._solver = solver
            self._ext = ext = getattr(solver, "_solver", None)
        elif ext is not None:
            ext.update_data_vec(q=q, l=lo, u=hi)
            ext.update_data_mat(P_x=Px, P_i=None, A_x=None, A_i=None)
        else:
            self._solver.update(Px=Px, q=q, l=lo, u=hi)
        if ext is not None:
            ext.solve()
            info, x = ext.info, ext.solution.x
        else:
            res = self._solver.solve(raise_error=False)
            info, x = res.info, res.x
        if info.status == "interrupted":
            # OSQP catches a SIGINT that arrives during its iterations and only reports it: deliver it again,
            # so that a Ctrl-C stops the node whenever it comes (the period itself gets the fallback).
            signal.raise_signal(signal.SIGINT)
        return info, x

    def reset(self) -> None:
        """Forget the plan and the warm start (e.g. after the arm was stopped by someone else)."""
        self._plan, self._plan_age = None, 0
        if self._solver is not None:  # a cold start next time: the last iterate belongs to another motion
            self._solver.warm_start(x=np.zeros(self._prob.nz), y=np.zeros(2 * self._prob.nz))
        self._last_u = np.zeros(self.n)
        self.consecutive_failures = 0

    # -- helpers ---------------------------------------------------------------------------------
    @staticmethod
    def _bad_input(J, x0, qd0, T_m, X_d) -> str:
        # One reduction in the common case (a NaN or inf anywhere makes the sum non-finite), details if not.
        if math.isfinite(J.sum() + x0.sum() + qd0.sum() + T_m.sum() + X_d.sum()) and T_m.min() > 0:
            return ""
        for name, arr in (("J", J), ("x0", x0), ("qd0", qd0), ("T_m", T_m), ("X_d", X_d)):
            if not np.all(np.isfinite(arr)):
                return f"rejected input: non-finite {name}"
        if np.any(T_m <= 0):
            return "rejected input: T_m must be > 0"
        return ""

    def _fallback(self, u_prev, reason: str, t0: float, info=None) -> MPCResult:
        """Shifted previous plan while it lasts, then a ramp to zero at the rate limit; always inside both bounds.

        The zero fallback decelerates by at most du_max per period (|u| only shrinks, so it stays inside ±u_max):
        a velocity-controlled joint is never asked for a step to zero.
        """
        self.failures += 1
        self.consecutive_failures += 1
        self._plan_age += 1
        if self._plan is not None and self._plan_age < self.N_c:
            target = self._plan[self._plan_age]
            status = "fallback_shifted"
            rest = self._plan[self._plan_age:]
            seq = np.vstack([rest, np.repeat(rest[-1:], self.N_c - len(rest), axis=0)])
        else:
            target = np.zeros(self.n)
            status = "fallback_zero"
            steps = np.arange(1, self.N_c + 1)[:, None] * self.du_max
            seq = np.sign(u_prev) * np.maximum(np.abs(u_prev) - steps, 0.0)
        u_cmd = fallback_command(u_prev, target, self.u_max, self.du_max)
        seq = seq.copy()
        seq[0] = u_cmd
        self._last_u = u_cmd.copy()
        self.last_status = status
        return MPCResult(u=u_cmd, status=status,
                         iterations=int(info.iter) if info is not None else 0,
                         solve_time_s=float(info.run_time) if info is not None else 0.0,
                         u_sequence=seq, reason=reason, total_time_s=time.perf_counter() - t0)


class NaiveMPC:
    """The same QP built the textbook way: Python loops over the horizon, a fresh OSQP setup every period.

    It exists as the benchmark's point of comparison and as an independent check of MPC's vectorised
    condensing (the tests require the same solution). It simulates the joint-space state s = [Δq, q̇] with
    14x14 matrices from the lag's one-period coefficients (lag.zoh_coefficients), lifts it with loops, and forms
    ΦᵀQΦ explicitly. No fallback logic: it returns the raw OSQP solution with its status.
    """

    def __init__(self, n_joints: int, params: MPCParams):
        self.n = int(n_joints)
        self.params = params
        w = check_params(params, self.n)
        self._Qx, self._Qv, self._R, self._Ru = w["Qx"], w["Qv"], w["R"], w["R_u"]
        self.u_max, self.du_max = w["u_max"], w["du_max"]
        self.N_p, self.N_c, self.t_c = int(params.N_p), int(params.N_c), float(params.t_c)

    def build_qp(self, J, x0, qd0, T_m, X_d, u_prev, u_pref=None, u_bounds=None):
        n, Np, Nc, tc = self.n, self.N_p, self.N_c, self.t_c
        a, b, c = zoh_coefficients(T_m, tc)
        Ad = np.block([[np.eye(n), np.diag(b)], [np.zeros((n, n)), np.diag(a)]])
        Bd = np.vstack([np.diag(c), np.diag(1 - a)])
        C = np.block([[J, np.zeros((6, n))], [np.zeros((6, n)), J]])  # y = [J Δq; J q̇]
        # Lifted map from U = [u(0); ...; u(Np-1)] to Y = [y(1); ...; y(Np)], and the free response.
        Phi_U = np.zeros((12 * Np, n * Np))
        free = np.zeros(12 * Np)
        s = np.concatenate([np.zeros(n), qd0])
        CAB = []  # C A^p B, p = 0..Np-1: the Markov parameters
        AB = Bd
        for _ in range(Np):
            CAB.append(C @ AB)
            AB = Ad @ AB
        for k in range(1, Np + 1):
            s = Ad @ s
            free[12 * (k - 1):12 * k] = C @ s
            for j in range(k):
                Phi_U[12 * (k - 1):12 * k, n * j:n * (j + 1)] = CAB[k - 1 - j]
        # U = 1 ⊗ u_prev + T Z with Z = [Δu(0); ...; Δu(Nc-1)].
        T = np.zeros((n * Np, n * Nc))
        for m in range(Np):
            for cc in range(min(m, Nc - 1) + 1):
                T[n * m:n * (m + 1), n * cc:n * (cc + 1)] = np.eye(n)
        U0 = np.tile(u_prev, Np)
        Phi = Phi_U @ T
        ref = np.zeros(12 * Np)
        q_w = np.zeros(12 * Np)
        for k in range(Np):
            ref[12 * k:12 * k + 6] = X_d[k, :6] - x0
            ref[12 * k + 6:12 * k + 12] = X_d[k, 6:]
            q_w[12 * k:12 * k + 6] = self._Qx
            q_w[12 * k + 6:12 * k + 12] = self._Qv
        e0 = free + Phi_U @ U0 - ref
        P = Phi.T @ (q_w[:, None] * Phi) + np.diag(np.tile(self._R, Nc))
        Ru_big = np.diag(np.tile(self._Ru, Np))
        P += T.T @ Ru_big @ T
        U_pref = np.tile(np.zeros(self.n) if u_pref is None else np.asarray(u_pref, dtype=float), Np)
        q = Phi.T @ (q_w * e0) + T.T @ (Ru_big @ (U0 - U_pref))
        L = np.zeros((n * Nc, n * Nc))
        for r in range(Nc):
            for cc in range(r + 1):
                L[n * r:n * (r + 1), n * cc:n * (cc + 1)] = np.eye(n)
        A = np.vstack([np.eye(n * Nc), L])
        lo = np.concatenate([-np.tile(self.du_max, Nc), -np.tile(self.u_max, Nc) - np.tile(u_prev, Nc)])
        hi = np.concatenate([np.tile(self.du_max, Nc), np.tile(self.u_max, Nc) - np.tile(u_prev, Nc)])
        if u_bounds is not None:  # command bounds, relaxed to what Δu can reach by period c (as MPC does)
            reach = np.repeat(np.arange(1, Nc + 1), n) * np.tile(self.du_max, Nc)
            U_prev, U_max = np.tile(u_prev, Nc), np.tile(self.u_max, Nc)
            lo[n * Nc:] = np.minimum(np.maximum(np.tile(u_bounds[0], Nc), -U_max), U_prev + reach) - U_prev
            hi[n * Nc:] = np.maximum(np.minimum(np.tile(u_bounds[1], Nc), U_max), U_prev - reach) - U_prev
        return P, q, A, lo, hi

    def solve(self, J, x0, qd0, T_m, X_d, u_prev, u_pref=None, u_bounds=None) -> MPCResult:
        t0 = time.perf_counter()
        u_prev = np.clip(np.asarray(u_prev, dtype=float), -self.u_max, self.u_max)
        P, q, A, lo, hi = self.build_qp(np.asarray(J, float), np.asarray(x0, float), np.asarray(qd0, float),
                                        np.asarray(T_m, float), np.asarray(X_d, float), u_prev, u_pref, u_bounds)
        solver = osqp.OSQP()
        solver.setup(sp.csc_matrix(np.triu(P)), q, sp.csc_matrix(A), lo, hi, **_osqp_settings(self.params))
        res = solver.solve(raise_error=False)
        status = _ACCEPTED.get(res.info.status, res.info.status)
        seq = u_prev + np.cumsum(res.x.reshape(self.N_c, self.n), axis=0)
        return MPCResult(u=seq[0].copy(), status=status, iterations=int(res.info.iter),
                         solve_time_s=res.info.run_time, u_sequence=seq, total_time_s=time.perf_counter() - t0)

