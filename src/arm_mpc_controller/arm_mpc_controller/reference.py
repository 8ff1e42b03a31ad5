"""The task reference in ``world`` and the MPC reference X_d seen from the (predicted) base (pure: numpy only).

World reference (the paper's task): the plate level (normal up), its yaw following the circle's angle or fixed,
and the end effector on a horizontal circle (centre, radius 0.5 m, period, start angle). With
``compensate='attitude_only'`` the circle moves with the vessel's translation (only attitude is compensated).

X_d (N_p, 12), row k = time t + k·t_c: ``[p_ref_b, log(R_ref_b(k)·R_0ᵀ), ṗ_ref_b, ω_ref_b]`` all in base_link
axes, where base_link is where the predictor says it will be (T_world_base = T_world_usv · T_usv_base) and
R_0 is the current end-effector rotation in base_link. The velocities are those of the reference *as seen from
the moving base* (what the arm itself must produce):
    ṗ_ref_b = R_bᵀ(ṗ_ref_w − ṗ_b) − ω_b × p_ref_b,    ω_ref_b = R_bᵀ ω_ref_w − ω_b   (ω_b in base_link axes).

Also the small SO(3)/quaternion helpers the package shares (quaternions are ``xyzw`` as in ROS messages).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

# --------------------------------------------------------------------------------------------
# Rotation helpers (vectorised where the predictor needs it)
# --------------------------------------------------------------------------------------------


def skew(v: np.ndarray) -> np.ndarray:
    x, y, z = v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def quat_normalize(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def _components(q):
    """The four components of xyzw quaternion(s) along the last axis (what np.moveaxis(q, -1, 0) unpacks to,
    without its ~10 us of axis bookkeeping: the predictor calls this thousands of times per sim second)."""
    q = np.asarray(q, dtype=float)
    return q[..., 0], q[..., 1], q[..., 2], q[..., 3]


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of xyzw quaternions (broadcasts over leading axes)."""
    ax, ay, az, aw = _components(a)
    bx, by, bz, bw = _components(b)
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=-1,
    )


def quat_conj(q: np.ndarray) -> np.ndarray:
    q = np.array(q, dtype=float)
    q[..., :3] *= -1.0
    return q


def quat_to_rotvec(q: np.ndarray) -> np.ndarray:
    """xyzw quaternion(s) -> rotation vector(s), angle in [0, pi]."""
    q = np.asarray(q, dtype=float)
    q = np.where(q[..., 3:4] < 0.0, -q, q)  # shortest rotation
    v = q[..., :3]
    s = np.linalg.norm(v, axis=-1)
    angle = 2.0 * np.arctan2(s, q[..., 3])
    # angle/s -> 2/w as s -> 0 (first-order series keeps tiny rotations exact)
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where(s > 1e-12, angle / np.where(s > 1e-12, s, 1.0), 2.0 / np.maximum(q[..., 3], 1e-12))
    return v * scale[..., None]


def rotvec_to_quat(r: np.ndarray) -> np.ndarray:
    r = np.asarray(r, dtype=float)
    th = np.linalg.norm(r, axis=-1)
    half = 0.5 * th
    with np.errstate(invalid="ignore", divide="ignore"):
        k = np.where(th > 1e-12, np.sin(half) / np.where(th > 1e-12, th, 1.0), 0.5 - th**2 / 48.0)
    return np.concatenate([r * k[..., None], np.cos(half)[..., None]], axis=-1)


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    x, y, z, w = _components(quat_normalize(q))
    R = np.stack(
        [
            1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
            2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
            2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y),
        ],
        axis=-1,
    )
    return R.reshape(R.shape[:-1] + (3, 3))


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """Rotation matrix -> xyzw quaternion (Shepperd's method, w >= 0)."""
    R = np.asarray(R, dtype=float)
    tr = np.trace(R)
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = np.array([(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, 0.25 * s])
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = np.array([0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s, (R[2, 1] - R[1, 2]) / s])
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = np.array([(R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s, (R[0, 2] - R[2, 0]) / s])
    else:
        s = 2.0 * np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = np.array([(R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s, (R[1, 0] - R[0, 1]) / s])
    q = q / np.linalg.norm(q)
    return -q if q[3] < 0 else q


def so3_exp(r: np.ndarray) -> np.ndarray:
    return quat_to_matrix(rotvec_to_quat(r))


def so3_log(R) -> np.ndarray:
    """Rotation vector(s) of rotation matrix(es) R (..., 3, 3) -> (..., 3); exact near 0 and near pi.

    Vectorised so a whole horizon of references (log(R_ref(k) R_0ᵀ)) costs one call.
    """
    R = np.asarray(R, dtype=float)
    cos = np.clip((np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    theta = np.arccos(cos)
    w = np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], axis=-1)
    sin = np.sin(theta)
    small = theta < 1e-6
    # theta / (2 sin theta), with its series near 0 (avoids 0/0).
    scale = np.where(small, 0.5 + theta**2 / 12.0, theta / (2.0 * np.where(small, 1.0, sin)))
    out = scale[..., None] * w
    near_pi = theta > np.pi - 1e-3
    if np.any(near_pi):
        # There w -> 0 carries no axis: use (R + Rᵀ)/2 - cos I = (1 - cos) a aᵀ and the sign of w.
        Rp = R[near_pi]
        S = (Rp + np.swapaxes(Rp, -1, -2)) / 2.0 - cos[near_pi][..., None, None] * np.eye(3)
        j = np.argmax(np.diagonal(S, axis1=-2, axis2=-1), axis=-1)
        col = np.take_along_axis(S, j[:, None, None], axis=-1)[..., 0]
        axis = col / np.linalg.norm(col, axis=-1, keepdims=True)
        sign = np.where(np.sum(axis * w[near_pi], axis=-1) < 0, -1.0, 1.0)
        out[near_pi] = (sign * theta[near_pi])[:, None] * axis
    return out


def rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rpy_to_matrix(rpy) -> np.ndarray:
    """Fixed-axis roll-pitch-yaw (URDF convention): R = Rz(yaw)·Ry(pitch)·Rx(roll)."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp = np.cos(r), np.sin(r), np.cos(p), np.sin(p)
    Rx = np.array([[1.0, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1.0, 0], [-sp, 0, cp]])
    return rot_z(y) @ Ry @ Rx


def rotation_angle(R: np.ndarray) -> float:
    """Angle of a rotation matrix in [0, pi] (clipped for round-off)."""
    return float(np.arccos(np.clip((np.trace(R) - 1.0) * 0.5, -1.0, 1.0)))


# --------------------------------------------------------------------------------------------
# World reference
# --------------------------------------------------------------------------------------------


@dataclass
class ReferenceParams:
    center_world: tuple = (0.0, 0.0, 0.8)   # m; above the arm's base axis with the vessel at rest
    radius: float = 0.5                      # m (the paper's circle)
    period: float = 20.0                     # s per revolution
    start_angle: float = 0.0                 # rad at t = 0
    yaw_mode: str = "follow"                 # 'follow': yaw = circle angle + yaw_offset; 'fixed': yaw = yaw_offset
    yaw_offset: float = 0.0                  # rad
    compensate: str = "full"                 # 'full' | 'attitude_only' (circle rides with the vessel's translation)

    def __post_init__(self):
        if len(self.center_world) != 3:
            raise ValueError("reference center_world must have 3 values (x, y, z in m)")
        if not self.radius >= 0.0:
            raise ValueError(f"reference radius is {self.radius}; expected a number >= 0 (m)")
        if not self.period > 0.0:
            raise ValueError(f"reference period is {self.period}; expected a number > 0 (s)")
        if self.yaw_mode not in ("follow", "fixed"):
            raise ValueError(f"reference yaw_mode is {self.yaw_mode!r}; expected 'follow' or 'fixed'")
        if self.compensate not in ("full", "attitude_only"):
            raise ValueError(f"reference compensate is {self.compensate!r}; expected 'full' or 'attitude_only'")


@dataclass
class WorldRef:
    """The reference at one or more times (arrays lead with the time axis)."""

    p: np.ndarray   # (N, 3) position in world
    R: np.ndarray   # (N, 3, 3) rotation end_effector -> world
    v: np.ndarray   # (N, 3) linear velocity in world
    w: np.ndarray   # (N, 3) angular velocity in world axes


class WorldReference:
    """Level plate on a horizontal circle in ``world``."""

    def __init__(self, params: ReferenceParams | None = None):
        self.params = params or ReferenceParams()
        self.center = np.asarray(self.params.center_world, dtype=float)

    def at(self, t, usv_p=None, usv_v=None) -> WorldRef:
        """Reference at times t (scalar or (N,)); usv_p / usv_v (N, 3) are the vessel's (predicted) position and
        world velocity, needed only for ``compensate='attitude_only'``."""
        pr = self.params
        t = np.atleast_1d(np.asarray(t, dtype=float))
        omega = 2.0 * np.pi / pr.period
        th = pr.start_angle + omega * t
        c, s = np.cos(th), np.sin(th)
        n = t.size
        p = self.center + pr.radius * np.stack([c, s, np.zeros(n)], axis=1)
        v = pr.radius * omega * np.stack([-s, c, np.zeros(n)], axis=1)
        if pr.compensate == "attitude_only":
            if usv_p is None:
                raise ValueError("compensate='attitude_only' needs the vessel's position")
            p = p + np.asarray(usv_p, dtype=float).reshape(n, 3)
            if usv_v is not None:
                v = v + np.asarray(usv_v, dtype=float).reshape(n, 3)
        yaw = (th if pr.yaw_mode == "follow" else np.zeros(n)) + pr.yaw_offset
        cy, sy = np.cos(yaw), np.sin(yaw)
        R = np.zeros((n, 3, 3))
        R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1], R[:, 2, 2] = cy, -sy, sy, cy, 1.0
        w = np.zeros((n, 3))
        if pr.yaw_mode == "follow":
            w[:, 2] = omega
        return WorldRef(p, R, v, w)


# --------------------------------------------------------------------------------------------
# Base frames and X_d
# --------------------------------------------------------------------------------------------


@dataclass
class BaseOffset:
    """T_usv_base: where base_link sits on the deck."""

    xyz: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 0.3]))
    R: np.ndarray = field(default_factory=lambda: np.eye(3))

    @classmethod
    def from_xyz_rpy(cls, xyz, rpy=(0.0, 0.0, 0.0)) -> "BaseOffset":
        return cls(np.asarray(xyz, dtype=float).reshape(3), rpy_to_matrix(rpy))


def base_frames(usv_p, usv_R, usv_v_world, usv_w_body, offset: BaseOffset):
    """base_link pose and velocity in world from the usv's: (p_b, R_b, ṗ_b world, ω_b in base_link axes).

    Inputs lead with the time axis: (N,3), (N,3,3), (N,3), (N,3).
    """
    usv_p = np.asarray(usv_p, dtype=float).reshape(-1, 3)
    usv_R = np.asarray(usv_R, dtype=float).reshape(-1, 3, 3)
    v = np.asarray(usv_v_world, dtype=float).reshape(-1, 3)
    w = np.asarray(usv_w_body, dtype=float).reshape(-1, 3)
    p_b = usv_p + usv_R @ offset.xyz
    R_b = usv_R @ offset.R
    # velocity of the base_link origin: ṗ_usv + R_usv (ω_body × r_offset)
    v_b = v + np.einsum("nij,nj->ni", usv_R, np.cross(w, offset.xyz))
    w_b = w @ offset.R  # R_offᵀ ω (row-vector form)
    return p_b, R_b, v_b, w_b


def reference_in_base(ref: WorldRef, p_b, R_b, v_b, w_b):
    """The world reference seen from base_link: (p_ref_b, R_ref_b, ṗ_ref_b, ω_ref_b), each leading with time."""
    RbT = np.transpose(R_b, (0, 2, 1))
    p_rb = np.einsum("nij,nj->ni", RbT, ref.p - p_b)
    R_rb = RbT @ ref.R
    v_rb = np.einsum("nij,nj->ni", RbT, ref.v - v_b) - np.cross(w_b, p_rb)
    w_rb = np.einsum("nij,nj->ni", RbT, ref.w) - w_b
    return p_rb, R_rb, v_rb, w_rb


def build_X_d(p_rb, R_rb, v_rb, w_rb, R_0) -> np.ndarray:
    """X_d (N, 12) = [p_ref_b, log(R_ref_b·R_0ᵀ), ṗ_ref_b, ω_ref_b] (the MPC's reference rows)."""
    n = p_rb.shape[0]
    rv = so3_log(R_rb @ np.asarray(R_0, dtype=float).T).reshape(n, 3)
    return np.hstack([p_rb, rv, v_rb, w_rb])


def pose_errors(p, R, p_ref, R_ref) -> tuple[float, float]:
    """Errors in world: |p − p_ref| (m) and the angle of R_refᵀR (rad)."""
    return float(np.linalg.norm(np.asarray(p) - np.asarray(p_ref))), rotation_angle(np.asarray(R_ref).T @ R)
