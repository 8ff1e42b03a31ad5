"""The Gen3 7-DoF model: the one place in the workspace that reads the URDF.

Every package (simulator, observer, controllers, evaluation) gets forward kinematics, Jacobians and
dynamics from here, so that there is one model of the arm and one convention for its frames:

* joint positions ``q`` are 7 angles in rad (continuous joints are not wrapped);
* poses and Jacobians are of ``end_effector_link`` in ``base_link``;
* twists are ordered ``[v; w]`` (linear then angular), both expressed in ``base_link``
  (Pinocchio's LOCAL_WORLD_ALIGNED with the arm's base as the "world").

The continuous joints load in Pinocchio as unbounded revolute joints with a (cos, sin) pair each
(nq = 11, nv = 7); :meth:`Gen3Model.pin_q` hides that from callers.
"""
from __future__ import annotations

import functools
import os
from pathlib import Path

import numpy as np
import pinocchio as pin

PACKAGE = "usv_arm_common"
URDF_NAME = "gen3_7dof.urdf"
END_EFFECTOR_FRAME = "end_effector_link"

# The Gen3's joint limits, stated once: the controllers' and the observer's defaults are taken from here (the
# nodes pass their own bounds from parameters).
# Velocity [rad/s]: the URDF's <limit velocity>, as a constant so that the pure cores need not parse the URDF
# (test_model.py holds it equal to the URDF's, which Gen3Model.velocity_limits reads).
VELOCITY_LIMITS = np.array([1.3963, 1.3963, 1.3963, 1.3963, 1.2218, 1.2218, 1.2218])
# Acceleration [rad/s^2]: not in the URDF; Kinova's user-guide figures (r9.1), see
# ../shared/reference/gen3_7dof_figures.md §3.
ACCELERATION_LIMITS = np.array([5.2, 5.2, 5.2, 5.2, 10.0, 10.0, 10.0])

# The limits of ros2_kortex's stock driver (kortex_description/arms/gen3/7dof/config/joint_limits.yaml), which
# ../shared/reference/gen3_7dof_figures.md §3 quotes: 50 deg/s on every joint; 1 rad/s^2 on
# joints 1-4 and 10 rad/s^2 on joints 5-7. The sim's `limits_profile: kortex_driver` enforces them.
KORTEX_DRIVER_VELOCITY_LIMITS = np.full(7, 0.8727)
KORTEX_DRIVER_ACCELERATION_LIMITS = np.array([1.0, 1.0, 1.0, 1.0, 10.0, 10.0, 10.0])

# Reflected rotor inertia ("armature", kg*m^2) of each actuator, added to the diagonal of M(q) by the
# simulator (gen3_sim.dynamics). Not in the URDF nor in Kinova's public figures; an estimate: a Gen3
# actuator is a frameless BLDC motor behind a ~100:1 harmonic drive, so a rotor of ~1e-5 kg*m^2 (large)
# and ~3e-6 kg*m^2 (small) reflects N^2*J_rotor ~ 0.1 and ~0.03 kg*m^2 at the joint. Without it the wrist
# joints would have link inertias of 1e-4..1e-2 kg*m^2 only, an unrealistically "light" wrist whose
# velocity servo would be strongly coupled to the other joints. MuJoCo models of geared arms use the same
# order of magnitude (0.01-0.1).
ARMATURE = np.array([0.1, 0.1, 0.1, 0.1, 0.03, 0.03, 0.03])

# The home configuration of the workspace: end_effector_link at (0.5, 0, 0.5) m in base_link, R = I.
Q_HOME = np.array([2.493, -1.428, -1.642, 1.632, -1.432, -1.65, -0.973])


def urdf_path() -> Path:
    """Where the URDF is: $GEN3_URDF, else the installed share dir, else the source tree."""
    env = os.environ.get("GEN3_URDF")
    if env:
        return Path(env)
    try:
        from ament_index_python.packages import get_package_share_directory

        installed = Path(get_package_share_directory(PACKAGE)) / "urdf" / URDF_NAME
        if installed.is_file():
            return installed
    except Exception:  # no ament index (a bare source tree): fall back below
        pass
    return Path(__file__).resolve().parent.parent / "urdf" / URDF_NAME


class Gen3Model:
    """Kinematics and dynamics of the Gen3 on its own base (``base_link`` fixed)."""

    def __init__(self, path: str | os.PathLike | None = None):
        path = Path(path) if path is not None else urdf_path()
        if not path.is_file():
            raise FileNotFoundError(f"Gen3 URDF not found at {path}: build the workspace or set GEN3_URDF")
        self.urdf = path
        self.model = pin.buildModelFromUrdf(str(path))
        self.data = self.model.createData()
        self.ee_frame_id = self.model.getFrameId(END_EFFECTOR_FRAME)
        joints = [self.model.joints[i] for i in range(1, self.model.njoints)]
        self.joint_names = tuple(self.model.names[i] for i in range(1, self.model.njoints))
        self.n = len(joints)
        self.continuous = np.array([j.nq == 2 for j in joints])
        self._idx_q = np.array([j.idx_q for j in joints])
        rev, con = np.flatnonzero(~self.continuous), np.flatnonzero(self.continuous)
        self._pin_index = (rev, con, self._idx_q[rev], self._idx_q[con])
        # Limits, as the URDF states them; continuous joints have none (+-inf).
        lo = self.model.lowerPositionLimit
        hi = self.model.upperPositionLimit
        self.lower = np.where(self.continuous, -np.inf, lo[self._idx_q])
        self.upper = np.where(self.continuous, np.inf, hi[self._idx_q])
        self.velocity_limits = np.array(self.model.velocityLimit, dtype=float)
        self.effort_limits = np.array(self.model.effortLimit, dtype=float)
        self.acceleration_limits = ACCELERATION_LIMITS.copy()
        self.armature = ARMATURE.copy()
        self.q_home = Q_HOME.copy()

    # -- configuration ---------------------------------------------------------------------------
    def pin_q(self, q: np.ndarray) -> np.ndarray:
        """7 joint angles -> Pinocchio configuration (cos/sin pairs for continuous joints)."""
        q = np.asarray(q, dtype=float)
        out = np.empty(self.model.nq)
        rev, con, at_rev, at_cos = self._pin_index  # integer index arrays: cheaper than boolean masks
        out[at_rev] = q[rev]
        qc = q[con]
        out[at_cos] = np.cos(qc)
        out[at_cos + 1] = np.sin(qc)
        return out

    def angles(self, q_pin: np.ndarray) -> np.ndarray:
        """Pinocchio configuration -> 7 joint angles (continuous ones in (-pi, pi])."""
        c = self.continuous
        out = np.empty(self.n)
        out[~c] = q_pin[self._idx_q[~c]]
        out[c] = np.arctan2(q_pin[self._idx_q[c] + 1], q_pin[self._idx_q[c]])
        return out

    # -- kinematics ------------------------------------------------------------------------------
    def fk(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """End-effector position (3,) and rotation (3, 3) in base_link."""
        pin.framesForwardKinematics(self.model, self.data, self.pin_q(q))
        M = self.data.oMf[self.ee_frame_id]
        return M.translation.copy(), M.rotation.copy()

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """6x7 geometric Jacobian of end_effector_link: [v; w] in base_link axes."""
        return self.fk_jacobian(q)[2]

    def fk_jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position, rotation and Jacobian from one kinematics pass (the controllers' hot path)."""
        qp = self.pin_q(q)
        J = pin.computeFrameJacobian(self.model, self.data, qp, self.ee_frame_id, pin.LOCAL_WORLD_ALIGNED)
        pin.updateFramePlacement(self.model, self.data, self.ee_frame_id)
        M = self.data.oMf[self.ee_frame_id]
        return M.translation.copy(), M.rotation.copy(), J.copy()

    # -- dynamics (fixed base) -------------------------------------------------------------------
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Joint-space inertia M(q), 7x7, symmetric."""
        M = pin.crba(self.model, self.data, self.pin_q(q))
        return np.triu(M) + np.triu(M, 1).T

    def gravity_torque(self, q: np.ndarray, gravity_in_base=(0.0, 0.0, -9.81)) -> np.ndarray:
        """Joint torques that hold the arm against a gravity vector given in base_link axes."""
        self.model.gravity.linear = np.asarray(gravity_in_base, dtype=float)
        try:
            return pin.computeGeneralizedGravity(self.model, self.data, self.pin_q(q)).copy()
        finally:
            self.model.gravity.linear = np.array([0.0, 0.0, -9.81])

    def build_free_flyer(self) -> pin.Model:
        """The same arm with a free-flyer root joint, for dynamics on a moving base.

        Configuration: [base position (3), base quaternion xyzw (4), pin_q (11)];
        velocity: [base twist in the base's LOCAL frame (6), joint velocities (7)].
        """
        return pin.buildModelFromUrdf(str(self.urdf), pin.JointModelFreeFlyer())


@functools.lru_cache(maxsize=None)
def load_gen3_model(path: str | None = None) -> Gen3Model:
    """A shared Gen3Model per process: the URDF is parsed once."""
    return Gen3Model(path)
