"""The Gen3 on a moving base, with a velocity servo per joint (pure: numpy + Pinocchio, no rclpy).

Physics
-------
The arm is a Pinocchio free-flyer model (``Gen3Model.build_free_flyer``) whose root (``base_link``) moves
as the USV prescribes: pose, velocity and acceleration of ``usv`` in ``world`` (a :class:`BaseState`) and the
fixed mounting offset ``usv -> base_link``. With the base acceleration prescribed, the joint rows of the
free-flyer equations of motion read

    M_jj(q) q̈ + [M_jb a_b + h_j(q, v_full)] = τ,

and the bracket is exactly ``rnea(q_full, v_full, [a_b; 0])[6:]`` (gravity of ``world`` included). So
gravity rolled with the deck AND the inertial forces of the heaving/rolling base enter the joint dynamics.
The joint inertia is ``M_jj + diag(armature)`` (reflected rotor inertia, see ``model.ARMATURE``). The rotor's
own gyroscopic coupling to the base rotation is neglected (it is tiny next to the link terms).

Velocity servo (a Gen3 in velocity mode)
----------------------------------------
Per joint i:  τ_i = sat( Kp_i (v_ref,i − v_i) + z_i + g_fix,i(q) ),   ż_i = Ki_i (v_ref,i − v_i),
with ``g_fix`` the arm's own gravity compensation for an upright, still base (what the real arm computes:
it does not know the deck rolls), ``sat`` the effort limit and ``z`` an integrator that stops integrating
while its joint is saturated (anti-windup). ``v_ref`` is the command clamped to the velocity limits and,
near a position limit, to ``(limit − q)/soft_limit_time`` so the limit is approached at a decaying speed.

Gain law. For an isolated joint of inertia I the loop is  I s² + Kp s + Ki = 0 (velocity in, velocity out,
with a zero at Ki/Kp). We place its poles at 1/T_m (fast: the paper's first-order lag) and 1/T_i (slow: the
integrator that trims steady disturbances such as the gravity the arm's compensation does not know):

    Kp_i = I_i(q_home) (1/T_m + 1/T_i),      Ki_i = I_i(q_home) / (T_m T_i),

and the command enters the proportional term with the set-point weight β = T_i/(T_i + T_m), which puts the
PI zero Ki/(β Kp) exactly on the slow pole: at q_home an isolated joint is then EXACTLY the paper's lag
1/(1 + T_m s) from command to velocity, while the integrator still rejects steady disturbances (e.g. the
gravity the arm's compensation does not know about). The effective inertia is ``I_i(q) = M_ii(q) + armature_i``
(the diagonal of the joint inertia; the other joints are held by their own servos). We compared it with
``1/[M⁻¹]_ii`` (the inertia felt with the other joints free): fitted step responses of the coupled arm at
several poses match M_ii within ~5 % at q_home and ≲10 % elsewhere, while 1/[M⁻¹]_ii is off by up to 30 %
(the stiff servos of the neighbours make the coupled arm feel the diagonal). Tests check it within 10 %.

True time constant. With fixed gains, the pose changes I_i(q), and the true instantaneous T_m of joint i
is the inverse of the fast root of  I_i(q) s² + Kp_i s + Ki_i = 0  (:meth:`ArmOnMovingBase.true_time_constants`).

Integration (1 kHz)
-------------------
Semi-implicit (symplectic) Euler, implicit in the servo's damping term Kp: with b = bias torques at (q_n, v_n),

    (M + dt·Kp) v_{n+1} = M v_n + dt (Kp v_ref + z_n + g_fix − b),     q_{n+1} = q_n + dt v_{n+1}.

The implicit damping keeps it unconditionally stable in the servo's stiffness (for any Kp, any coupling of
M); saturated joints take their clipped torque explicitly (re-solved). With the servo off (``servo=False``)
the scheme is plain symplectic Euler, whose energy error stays bounded (tests check it over 10 s).
Position limits are a hard stop: a joint that would cross its limit is put on it and its outward velocity
is removed (an inelastic stop).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from usv_arm_common.base_samples import GRAVITY, BaseState
from usv_arm_common.lag import LAG_FIT_GRID, NOMINAL_T_M, lag_fit
from usv_arm_common.model import Gen3Model, load_gen3_model
from usv_arm_common.rotations import cross as _cross, rpy_matrix


@dataclass
class StepInfo:
    """What one physics step did (the node counts these in diagnostics)."""

    tau: np.ndarray  # servo torque applied [N m]
    v_ref: np.ndarray  # velocity the servo tracked after clamping [rad/s]
    torque_saturated: np.ndarray  # bool per joint: torque at the effort limit
    velocity_clamped: np.ndarray  # bool per joint: command clamped to the velocity limit
    position_clamped: np.ndarray  # bool per joint: command reduced by the soft position limit
    hard_stop: np.ndarray  # bool per joint: physics stopped the joint on its limit


@dataclass(frozen=True)
class PlantErrors:
    """How the simulated arm differs from the model the controllers, the observer and the drive's gains use.

    payload_*: a rigid body on the flange the model lacks (the landing plate and its mount): mass [kg], centre of
    mass in end_effector_link [m], a disc of radius payload_radius [m] with its axis along the tool z.
    armature_scale, link_mass_scale: per joint, the plant's armature and the mass and rotational inertia of the
    link the joint moves, as multiples of the model's (drawn by the sim from a seed).
    Friction per joint, unknown to the servo: τ_f = −[F_c + (F_s − F_c) e^{−(v/v_st)²}] tanh(v/v_s) − F_v v, with
    coulomb F_c [N m], static F_s >= F_c [N m] (Stribeck; F_s = F_c: none), viscous F_v [N m s/rad]; v_s
    (smoothing_velocity) makes the sign continuous, and the step takes the friction's slope implicitly, so a small
    v_s costs no stability.
    """

    payload_mass: float = 0.0
    payload_com: tuple = (0.0, 0.0, 0.0)
    payload_radius: float = 0.0
    armature_scale: tuple = (1.0,) * 7
    link_mass_scale: tuple = (1.0,) * 7
    coulomb: tuple = (0.0,) * 7
    static: tuple = (0.0,) * 7
    viscous: tuple = (0.0,) * 7
    stribeck_velocity: float = 0.01
    smoothing_velocity: float = 1e-3

    @property
    def friction(self) -> bool:
        return any(x > 0 for x in (*self.coulomb, *self.static, *self.viscous))

    @property
    def inertia_changed(self) -> bool:
        return (self.payload_mass > 0 or any(x != 1.0 for x in self.armature_scale)
                or any(x != 1.0 for x in self.link_mass_scale))


def plant_errors_from_params(p: dict) -> PlantErrors:
    """The plant's errors from sim_node's parameters (a world's sim_node section over config/gen3_sim.yaml); the
    random ones drawn from plant_seed (one draw per run)."""
    rng = np.random.default_rng([int(p["plant_seed"]), 505])
    arm = 1.0 + rng.uniform(-1.0, 1.0, 7) * p["armature_error"]
    links = 1.0 + rng.uniform(-1.0, 1.0, 7) * p["link_mass_error"]
    return PlantErrors(payload_mass=p["payload_mass"], payload_com=tuple(p["payload_com"]),
                       payload_radius=p["payload_radius"], armature_scale=tuple(arm),
                       link_mass_scale=tuple(links), coulomb=tuple(p["friction_coulomb"]),
                       static=tuple(p["friction_static"]), viscous=tuple(p["friction_viscous"]),
                       stribeck_velocity=p["friction_stribeck_velocity"],
                       smoothing_velocity=p["friction_smoothing_velocity"])


def perturbed_model(model: pin.Model, errors: PlantErrors, ee_frame: str = "end_effector_link",
                    first_joint: int = 1) -> pin.Model:
    """A copy of ``model`` with the link masses scaled and the payload added (``first_joint``: index of joint_1,
    2 in a free-flyer model). The model passed in is not changed: the controllers share it."""
    m = pin.Model(model)
    for i, k in enumerate(errors.link_mass_scale):
        Y = m.inertias[first_joint + i]
        m.inertias[first_joint + i] = pin.Inertia(Y.mass * k, Y.lever.copy(), Y.inertia * k)
    if errors.payload_mass > 0:
        fr = m.frames[m.getFrameId(ee_frame)]
        R = fr.placement.rotation
        c = fr.placement.act(np.asarray(errors.payload_com, dtype=float))  # centre in the parent joint's frame
        mass, r = errors.payload_mass, errors.payload_radius
        I_disc = np.diag([mass * r * r / 4.0, mass * r * r / 4.0, mass * r * r / 2.0])  # axis: tool z
        m.inertias[fr.parentJoint] = m.inertias[fr.parentJoint] + pin.Inertia(mass, c, R @ I_disc @ R.T)
    return m


class ArmOnMovingBase:
    """Gen3 rigid-body dynamics on a prescribed moving base, with the joint velocity servos.

    State: ``q`` (7 joint angles, unwrapped), ``v`` (7 joint velocities), ``z`` (servo integrators), ``t`` [s].
    Call :meth:`step` once per physics step with the commanded joint velocities and the base motion at the
    start of the step.
    """

    def __init__(
        self,
        model: Gen3Model | None = None,
        q0=None,
        dt: float = 0.001,
        base_offset_xyz=(0.0, 0.0, 0.3),
        base_offset_rpy=(0.0, 0.0, 0.0),
        T_m=NOMINAL_T_M,
        T_i=1.0,
        armature=None,
        soft_limit_time: float = 0.1,
        gravity_compensation: bool = True,
        servo: bool = True,
        position_limits: bool = True,
        q_gain=None,
        noise_position: float = 0.0,
        noise_velocity: float = 0.0,
        seed: int = 0,
        plant: PlantErrors | None = None,
        velocity_limits=None,
        acceleration_limits=None,
    ):
        """
        T_m: nominal time constant(s) at q_gain [s] (scalar or 7); T_i: the servo integrator's slow pole [s];
        q_gain: the pose where the gains give exactly T_m (default q_home);
        armature: reflected rotor inertia per joint [kg m^2] (default model.ARMATURE);
        soft_limit_time: near a position limit the command is limited to (limit − q)/soft_limit_time;
        noise_*: std of the Gaussian measurement noise of :meth:`measure` (seeded by ``seed``);
        plant: how the plant differs from the model (PlantErrors; None = not at all). The servo gains and the
        drive's gravity compensation stay the nominal model's, as a real drive's are;
        velocity_limits, acceleration_limits: what the drive enforces on the command (default the URDF's
        velocity limits and no acceleration limit; ros2_kortex's joint_limits.yaml is another profile).
        """
        self.gm = model if model is not None else load_gen3_model()
        self.n = self.gm.n
        self.ff = self.gm.build_free_flyer()
        self.ff.gravity.linear = GRAVITY.copy()
        self.ffd = self.ff.createData()
        self.fixd = self.gm.model.createData()  # own data: the upright gravity compensation
        if dt <= 0:
            raise ValueError(f"physics dt must be > 0, got {dt}")
        self.dt = float(dt)
        self.r_off = np.asarray(base_offset_xyz, dtype=float).reshape(3)
        self.R_off = rpy_matrix(base_offset_rpy)
        self._R_off_identity = bool(np.array_equal(self.R_off, np.eye(3)))
        # The model's armature (the gains' and the controllers'), and the plant's
        self.armature_nominal = np.asarray(self.gm.armature if armature is None else armature,
                                           dtype=float).reshape(self.n)
        self.plant = plant if plant is not None else PlantErrors()
        self.armature = self.armature_nominal * np.asarray(self.plant.armature_scale, dtype=float)
        # The plant's own rigid-body models when it differs from the URDF (copies: the shared one is untouched)
        if self.plant.inertia_changed:
            self.pmodel = perturbed_model(self.gm.model, self.plant)
            self.ff = perturbed_model(self.ff, self.plant, first_joint=2)
            self.ffd = self.ff.createData()
            self.ff.gravity.linear = GRAVITY.copy()
        else:
            self.pmodel = self.gm.model
        self.pdata = self.pmodel.createData()
        self._friction = self.plant.friction
        if self._friction:
            self._Fc = np.asarray(self.plant.coulomb, dtype=float)
            self._Fs = np.maximum(np.asarray(self.plant.static, dtype=float), self._Fc)
            self._Fv = np.asarray(self.plant.viscous, dtype=float)
        self.lower, self.upper = self.gm.lower, self.gm.upper
        self.vel_lim = (self.gm.velocity_limits if velocity_limits is None
                        else np.asarray(velocity_limits, dtype=float).reshape(self.n))
        self.acc_lim = None if acceleration_limits is None else np.asarray(acceleration_limits,
                                                                           dtype=float).reshape(self.n)
        self._v_ref_prev = np.zeros(self.n)
        self.eff_lim = self.gm.effort_limits
        self.soft_limit_time = float(soft_limit_time)
        self.gravity_compensation = bool(gravity_compensation)
        self.servo = bool(servo)
        q0 = self.gm.q_home if q0 is None else q0
        self.q = np.asarray(q0, dtype=float).reshape(self.n).copy()
        self.v = np.zeros(self.n)
        self.t = 0.0
        self.T_m_nominal = np.broadcast_to(np.asarray(T_m, dtype=float), (self.n,)).copy()
        self.T_i = np.broadcast_to(np.asarray(T_i, dtype=float), (self.n,)).copy()
        if np.any(self.T_m_nominal <= 0) or np.any(self.T_i <= self.T_m_nominal):
            raise ValueError("servo time constants must satisfy 0 < T_m < T_i")
        # Gain law (module docstring): poles at 1/T_m and 1/T_i for the inertia each joint feels at q0.
        self.position_limits = bool(position_limits)
        self.q_gain = np.asarray(self.gm.q_home if q_gain is None else q_gain, dtype=float).reshape(self.n)
        I0 = self.nominal_inertia(self.q_gain)
        self.Kp = I0 * (1.0 / self.T_m_nominal + 1.0 / self.T_i)
        self.Ki = I0 / (self.T_m_nominal * self.T_i)
        # Set-point weight: the PI zero Ki/(beta Kp) lands on the slow pole 1/T_i, cancelling it at q_gain.
        self.beta = self.T_i / (self.T_i + self.T_m_nominal)
        self.noise_position = float(noise_position)
        self.noise_velocity = float(noise_velocity)
        self.rng = np.random.default_rng(seed)
        self.z = np.zeros(self.n)  # servo integrators [N m]
        self.last_tau = np.zeros(self.n)
        # Loop invariants of step(), formed in the same order as its expressions (so the results do not change).
        self._Kp_beta = self.Kp * self.beta
        self._dt_Kp = self.dt * self.Kp
        self._dt_Ki = self.dt * self.Ki
        self._diag = np.diag_indices(self.n)
        self._lower = np.tril_indices(self.n, -1)  # np.tril_indices costs ~15 us a call: once, here
        self._zeros = np.zeros(self.n)
        self._no_flags = np.zeros(self.n, dtype=bool)

    # -- base kinematics -------------------------------------------------------------------------
    def base_link_motion(self, base: BaseState):
        """base_link pose in world and its LOCAL velocity/acceleration (Pinocchio's free-flyer convention).

        Returns (p_b, R_b, v6_local, a6_local) with v6 = [v; w] and a6 = [a_classical − w × v; ẇ] in base_link axes.
        """
        r, Ro = self.r_off, self.R_off
        w, dw = base.w_body, base.dw_body
        p_b = base.p + base.R @ r
        if self._R_off_identity:  # the default mounting: Ro.T @ x == x (only a -0.0 could change sign)
            R_b = base.R.copy()
            w_l = w
            v_l = base.v_body + _cross(w, r)
            a_cls = base.a_body + _cross(dw, r) + _cross(w, _cross(w, r))
            dw_l = dw
        else:
            R_b = base.R @ Ro
            w_l = Ro.T @ w
            v_l = Ro.T @ (base.v_body + _cross(w, r))
            a_cls = Ro.T @ (base.a_body + _cross(dw, r) + _cross(w, _cross(w, r)))
            dw_l = Ro.T @ dw
        a6 = np.concatenate([a_cls - _cross(w_l, v_l), dw_l])
        return p_b, R_b, np.concatenate([v_l, w_l]), a6

    def _q_full(self, q, p_b, R_b, q_pin=None):
        quat = pin.Quaternion(R_b)
        quat.normalize()
        return np.concatenate([p_b, quat.coeffs(), self.gm.pin_q(q) if q_pin is None else q_pin])

    # -- dynamics terms --------------------------------------------------------------------------
    def mass_matrix(self, q) -> np.ndarray:
        """The plant's joint inertia M_jj(q) + diag(armature), 7x7 (independent of the base)."""
        M = pin.crba(self.pmodel, self.pdata, self.gm.pin_q(q))
        M = np.triu(M) + np.triu(M, 1).T
        M[np.diag_indices(self.n)] += self.armature
        return M

    def effective_inertia(self, q) -> np.ndarray:
        """I_i(q) = M_ii(q) + armature_i of the plant: the inertia of the true T_m (module doc)."""
        return np.diag(self.mass_matrix(q)).copy()

    def nominal_inertia(self, q) -> np.ndarray:
        """The same from the model (URDF and nominal armature): the inertia the drive's gains are set from."""
        return np.diag(self.gm.mass_matrix(q)).copy() + self.armature_nominal

    def friction_torque(self, v) -> tuple[np.ndarray, np.ndarray]:
        """(τ_f(v), dτ_f/dv) of the plant's joint friction (PlantErrors), the slope clipped to <= 0."""
        pe = self.plant
        v = np.asarray(v, dtype=float)
        th = np.tanh(v / pe.smoothing_velocity)
        ex = np.exp(-(v / pe.stribeck_velocity) ** 2)
        level = self._Fc + (self._Fs - self._Fc) * ex
        tau = -level * th - self._Fv * v
        dlevel = (self._Fs - self._Fc) * ex * (-2.0 * v / pe.stribeck_velocity ** 2)
        slope = -(dlevel * th + level * (1.0 - th * th) / pe.smoothing_velocity) - self._Fv
        return tau, np.minimum(slope, 0.0)

    def bias_torques(self, q, v, base: BaseState) -> np.ndarray:
        """Joint torques that give q̈ = 0 on this moving base: gravity, Coriolis/centrifugal, base inertial forces."""
        p_b, R_b, v6, a6 = self.base_link_motion(base)
        qf = self._q_full(q, p_b, R_b)
        vf = np.concatenate([v6, v])
        af = np.concatenate([a6, np.zeros(self.n)])
        return pin.rnea(self.ff, self.ffd, qf, vf, af)[6:].copy()

    def gravity_compensation_torque(self, q) -> np.ndarray:
        """The arm's own compensation: gravity for an upright, still base (it does not know the deck moves)."""
        return pin.computeGeneralizedGravity(self.gm.model, self.fixd, self.gm.pin_q(q)).copy()

    _TM_GRID = LAG_FIT_GRID  # the step response's first 0.25 s (5 T_m), at the 1 kHz loop

    def step_response(self, q=None) -> np.ndarray:
        """(250, 7): joint i's velocity after a unit step in its own command, at 1 ms steps over 0.25 s, every
        servo active, from the arm's closed loop linearised at pose q on an upright base (the plant's mass
        matrix and gravity; base motion and friction do not depend on the command and drop out).

        The loop: M v̇ = Kp (β u − v) + z − K δq, ż = Ki (u − v), δq̇ = v, with K = ∂(g_plant − g_drive)/∂q the
        stiffness of the gravity that the drive's compensation does not cancel (a payload's, a heavier link's):
        ẋ = A x + B u with x = [v; z; δq], whose step response x(t) = V diag((e^{λt} − 1)/λ) V⁻¹ B u comes from
        one eigendecomposition.
        """
        q = self.q if q is None else q
        M = self.mass_matrix(q)
        n = self.n
        Minv = np.linalg.inv(M)
        qp = self.gm.pin_q(q)
        if self.pmodel is self.gm.model or not self.gravity_compensation:
            K = (pin.computeGeneralizedGravityDerivatives(self.pmodel, self.pdata, qp)
                 if not self.gravity_compensation else np.zeros((n, n)))
        else:
            K = (pin.computeGeneralizedGravityDerivatives(self.pmodel, self.pdata, qp)
                 - pin.computeGeneralizedGravityDerivatives(self.gm.model, self.fixd, qp))
        A = np.zeros((3 * n, 3 * n))
        A[:n, :n] = -Minv * self.Kp
        A[:n, n:2 * n] = Minv
        A[:n, 2 * n:] = -Minv @ K
        A[n:2 * n, :n] = -np.diag(self.Ki)
        A[2 * n:, :n] = np.eye(n)
        B = np.zeros((3 * n, n))
        B[:n, :] = Minv * (self.Kp * self.beta)
        B[n:2 * n, :] = np.diag(self.Ki)
        lam, V = np.linalg.eig(A)
        W = np.linalg.solve(V, B)  # modal inputs
        with np.errstate(divide="ignore", invalid="ignore"):
            E = np.where(np.abs(lam) > 1e-12, (np.exp(np.outer(self._TM_GRID, lam)) - 1.0) / lam,
                         self._TM_GRID[:, None])  # a zero eigenvalue (no stiffness at all): the integral is t
        return np.real(E @ (V[:n, :].T * W))

    def true_time_constants(self, q=None) -> np.ndarray:
        """True instantaneous T_m per joint [s]: the first-order lag 1 − e^{−t/T} that fits joint i's step
        response (:meth:`step_response`) best in least squares over its first 0.25 s — what an observer of the
        paper's model can at best find.

        Where the plant is the model at q_gain an isolated joint would be exactly the lag 1/(1 + T_m s); the
        coupling through M and the inertia the model lacks (a payload, armature errors) move it, which is the
        observer's work. Golden-section search on T in [5 ms, 1 s], all joints at once (about 0.5 ms).
        """
        return lag_fit(self.step_response(q))

    # -- servo -----------------------------------------------------------------------------------
    def clamp_command(self, v_cmd):
        """Velocity limits, then soft position limits. Returns (v_ref, velocity_clamped, position_clamped)."""
        v_cmd = np.asarray(v_cmd, dtype=float)
        v_ref = np.clip(v_cmd, -self.vel_lim, self.vel_lim)
        if self.acc_lim is not None:  # the drive's rate limit on the command (a joint limiter's)
            step = self.acc_lim * self.dt
            v_ref = np.clip(v_ref, self._v_ref_prev - step, self._v_ref_prev + step)
        vel_clamped = v_ref != v_cmd
        # +inf / -inf for continuous joints (q is finite: no inf - inf, so no errstate needed on the hot path)
        hi = (self.upper - self.q) / self.soft_limit_time
        lo = (self.lower - self.q) / self.soft_limit_time
        hi = np.maximum(hi, 0.0)
        lo = np.minimum(lo, 0.0)
        v2 = np.minimum(np.maximum(v_ref, lo), hi)
        pos_clamped = v2 != v_ref
        return v2, vel_clamped, pos_clamped

    # -- integration -----------------------------------------------------------------------------
    def step(self, v_cmd, base: BaseState | None = None) -> StepInfo:
        """Advance one physics step dt with the commanded joint velocities (7) and the base motion at t."""
        base = BaseState() if base is None else base
        dt, n = self.dt, self.n
        # One Pinocchio configuration for the three passes (crba, rnea, gravity): the sim's hot path.
        q_pin = self.gm.pin_q(self.q)
        M = pin.crba(self.pmodel, self.pdata, q_pin).copy()
        lower = self._lower
        M[lower] = M.T[lower]  # crba fills the upper triangle; the same values as mass_matrix()'s triu sum
        M[self._diag] += self.armature
        p_b, R_b, v6, a6 = self.base_link_motion(base)
        qf = self._q_full(self.q, p_b, R_b, q_pin)
        b = pin.rnea(self.ff, self.ffd, qf, np.concatenate([v6, self.v]), np.concatenate([a6, self._zeros]))[6:].copy()
        if self.servo:
            v_ref, vel_c, pos_c = self.clamp_command(v_cmd)
            g = (pin.computeGeneralizedGravity(self.gm.model, self.fixd, q_pin).copy() if self.gravity_compensation
                 else np.zeros(n))
            Mv = M @ self.v
            if self._friction:
                # Friction linearised about v_n, τ_f(v) ≈ f0 + f1 (v − v_n), and taken implicitly like the servo's
                # damping: (M − dt f1) v_{n+1} = (M − dt f1) v_n + dt (τ_servo + f0 − b), f1 <= 0.
                f0, f1 = self.friction_torque(self.v)
                b = b - f0
                M = M.copy()
                M[self._diag] -= dt * f1
                Mv = M @ self.v
            # First pass, every joint free (the usual case): the where()s of the general pass below reduce to this.
            servo_free = self._Kp_beta * v_ref + self.z + g
            A = M.copy()
            A[self._diag] += self._dt_Kp
            v_new = np.linalg.solve(A, Mv + dt * (servo_free - b))
            tau = self.Kp * (self.beta * v_ref - v_new) + self.z + g
            over = np.abs(tau) > self.eff_lim
            free = ~over
            if over.any():
                tau_fixed = np.where(over, np.clip(tau, -self.eff_lim, self.eff_lim), 0.0)
                for _ in range(n):
                    Kp = np.where(free, self.Kp, 0.0)
                    rhs = Mv + dt * (np.where(free, servo_free, tau_fixed) - b)
                    v_new = np.linalg.solve(M + dt * np.diag(Kp), rhs)
                    tau = np.where(free, self.Kp * (self.beta * v_ref - v_new) + self.z + g, tau_fixed)
                    over = free & (np.abs(tau) > self.eff_lim)
                    if not over.any():
                        break
                    tau_fixed = np.where(over, np.clip(tau, -self.eff_lim, self.eff_lim), tau_fixed)
                    free &= ~over
            sat = ~free
            # Conditional integration: a saturated joint's integrator holds (anti-windup).
            self.z = np.where(sat, self.z, self.z + self._dt_Ki * (v_ref - v_new))
        else:
            tau = np.zeros(n)
            v_ref = np.zeros(n)
            vel_c = pos_c = sat = self._no_flags.copy()
            v_new = self.v + dt * np.linalg.solve(M, -b)
        q_new = self.q + dt * v_new
        # Hard stop on the position limits (inelastic).
        stop = ((q_new > self.upper) | (q_new < self.lower)) & self.position_limits
        if stop.any():
            q_new = np.clip(q_new, self.lower, self.upper)
            v_new = np.where(stop, 0.0, v_new)
        self.q, self.v = q_new, v_new
        self._v_ref_prev = v_ref
        self.t += dt
        self.last_tau = tau
        return StepInfo(tau=tau, v_ref=v_ref, torque_saturated=sat, velocity_clamped=vel_c, position_clamped=pos_c, hard_stop=stop)

    # -- outputs ---------------------------------------------------------------------------------
    def measure(self):
        """Measured (q, v): the true state plus the configured Gaussian noise (seeded)."""
        q, v = self.q.copy(), self.v.copy()
        if self.noise_position > 0:
            q += self.rng.normal(0.0, self.noise_position, self.n)
        if self.noise_velocity > 0:
            v += self.rng.normal(0.0, self.noise_velocity, self.n)
        return q, v

    def ee_pose_world(self, base: BaseState, q=None):
        """End effector in world: T_world_usv · T_usv_base · fk(q). Returns (p (3,), R (3, 3))."""
        p_e, R_e = self.gm.fk(self.q if q is None else q)
        R_b = base.R @ self.R_off
        p_b = base.p + base.R @ self.r_off
        return p_b + R_b @ p_e, R_b @ R_e

    def mechanical_energy(self, base: BaseState | None = None) -> float:
        """Kinetic (links + armature) + potential energy in world, for a base held still (energy tests)."""
        base = BaseState() if base is None else base
        p_b, R_b, _, _ = self.base_link_motion(base)
        qf = self._q_full(self.q, p_b, R_b)
        M = self.mass_matrix(self.q)
        kin = 0.5 * self.v @ M @ self.v
        pot = pin.computePotentialEnergy(self.ff, self.ffd, qf)
        return float(kin + pot)


def command_step_response(arm: ArmOnMovingBase, path, joint: int, amp: float, steps: int) -> np.ndarray:
    """Joint ``joint``'s velocity per unit command over ``steps`` physics steps after a step of ``amp`` handed to
    ``path`` (a gen3_sim.command_path.CommandPath) at t = 0, less what a copy of the arm without the command does
    meanwhile (its gravity sag and drift cancel). Advances ``arm``; for tests and benches."""
    import copy

    still = copy.deepcopy(arm)
    u = np.zeros(arm.n)
    u[joint] = amp
    path.submit(0, u)
    out = np.empty(steps)
    step_ns = round(arm.dt * 1e9)
    for k in range(steps):
        v, _ = path.at(k * step_ns)
        arm.step(np.zeros(arm.n) if v is None else v)
        still.step(np.zeros(arm.n))
        out[k] = (arm.v[joint] - still.v[joint]) / amp
    return out
