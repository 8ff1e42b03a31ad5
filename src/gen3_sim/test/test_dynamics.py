"""Core physics of gen3_sim (no ROS): kinematics, energy, servo, moving-base forces, determinism."""
import numpy as np
import pytest

from gen3_sim.builtin_motion import SinusoidalBaseMotion
from gen3_sim.dynamics import ArmOnMovingBase
from usv_arm_common.base_samples import BaseState
from usv_arm_common.lag import LAG_FIT_GRID, NOMINAL_T_M, lag_fit
from usv_arm_common.rotations import rpy_matrix
from usv_arm_common.model import load_gen3_model

# Joint table of ../shared/reference/gen3_7dof_figures.md §2 (origin xyz, rpy), written out independently.
TABLE = [
    ((0, 0, 0.15643), (3.1416, 2.7629e-18, -4.9305e-36)),
    ((0, 0.005375, -0.12838), (1.5708, 2.1343e-17, -1.1102e-16)),
    ((0, -0.21038, -0.006375), (-1.5708, 1.2326e-32, -2.9122e-16)),
    ((0, 0.006375, -0.21038), (1.5708, -6.6954e-17, -1.6653e-16)),
    ((0, -0.20843, -0.006375), (-1.5708, 2.2204e-16, -6.373e-17)),
    ((0, 0.00017505, -0.10593), (1.5708, 9.2076e-28, -8.2157e-15)),
    ((0, -0.10593, -0.00017505), (-1.5708, -5.5511e-17, 9.6396e-17)),
]
EE = ((0, 0, -0.061525), (3.14159265358979, 0, 0))


def _rot(axis, a):
    c, s = np.cos(a), np.sin(a)
    if axis == "x":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    if axis == "y":
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _T(xyz, rpy):
    T = np.eye(4)
    T[:3, :3] = _rot("z", rpy[2]) @ _rot("y", rpy[1]) @ _rot("x", rpy[0])
    T[:3, 3] = xyz
    return T


def reference_fk(q):
    T = np.eye(4)
    for (xyz, rpy), qi in zip(TABLE, q):
        Tj = np.eye(4)
        Tj[:3, :3] = _rot("z", qi)  # every axis is 0 0 1
        T = T @ _T(xyz, rpy) @ Tj
    return T @ _T(*EE)


@pytest.mark.parametrize("seed", [None, 1, 2, 3, 4])
def test_fk_matches_independent_chain(seed):
    gm = load_gen3_model()
    q = np.zeros(7) if seed is None else np.random.default_rng(seed).uniform(-2.0, 2.0, 7)
    p, R = gm.fk(q)
    T = reference_fk(q)
    assert np.allclose(p, T[:3, 3], atol=2e-4)
    assert np.allclose(R, T[:3, :3], atol=2e-4)


def test_home_pose_and_world_pose():
    arm = ArmOnMovingBase()
    p, R = arm.ee_pose_world(BaseState())
    assert np.allclose(p, [0.5, 0.0, 0.8], atol=2e-3) and np.allclose(R, np.eye(3), atol=2e-3)
    # A base raised 1 m and yawed 90 deg carries the end effector with it.
    base = BaseState(p=np.array([0, 0, 1.0]), R=rpy_matrix([0, 0, np.pi / 2]))
    p2, _ = arm.ee_pose_world(base)
    assert np.allclose(p2, [0.0, 0.5, 1.8], atol=2e-3)


def _energy_drift(dt):
    arm = ArmOnMovingBase(servo=False, position_limits=False, dt=dt)
    arm.v[:] = 0.3
    E0 = arm.mechanical_energy()
    drift, kmax = 0.0, 0.0
    for k in range(int(round(10.0 / dt))):
        arm.step(np.zeros(7))
        if k % 20 == 0:
            drift = max(drift, abs(arm.mechanical_energy() - E0))
            kmax = max(kmax, 0.5 * arm.v @ arm.mass_matrix(arm.q) @ arm.v)
    return drift, kmax


def test_passive_energy_bounded_and_converges():
    # The arm falls freely (servo off, no stops) for 10 s: kinetic energy reaches tens of J.
    d1, kmax = _energy_drift(0.001)
    d2, _ = _energy_drift(0.002)
    assert kmax > 10.0  # it really moved
    assert d1 < 0.05 * kmax  # bounded energy error at the sim's own step
    assert d1 < d2  # and it shrinks with the step (a consistent integrator)


def test_servo_holds_pose_on_still_base():
    arm = ArmOnMovingBase()
    q0 = arm.q.copy()
    for _ in range(1000):
        arm.step(np.zeros(7))
    assert np.max(np.abs(arm.q - q0)) < 1e-6 and np.max(np.abs(arm.v)) < 1e-6


@pytest.mark.parametrize("q0", [None, [0.3, 0.5, -0.4, 1.9, 0.5, -0.8, 0.2]])
def test_velocity_step_matches_true_time_constant(q0):
    for i in range(7):
        arm = ArmOnMovingBase(q0=q0)
        for _ in range(200):  # settle the integrators against the pose's own gravity
            arm.step(np.zeros(7))
        T_true = arm.true_time_constants()[i]
        v_d = np.zeros(7)
        v_d[i] = 0.3
        y = []
        for _ in LAG_FIT_GRID:  # the sim's 1 ms steps are the fit's grid
            arm.step(v_d)
            y.append(arm.v[i] / 0.3)
        T_fit = lag_fit(np.array(y)[:, None])[0]
        assert abs(T_fit / T_true - 1) < 0.10, (i, T_fit, T_true)


def test_true_time_constant_is_nominal_at_home_and_changes_with_pose():
    arm = ArmOnMovingBase()
    # the gains give each joint alone exactly 50 ms at home; the coupling through M moves it by a few %
    assert np.allclose(arm.true_time_constants(), NOMINAL_T_M, rtol=0.06)
    other = arm.true_time_constants(np.array([0.3, 0.5, -0.4, 1.9, 0.5, -0.8, 0.2]))
    assert np.max(np.abs(other - NOMINAL_T_M)) > 0.005


def test_rolled_base_rotates_gravity():
    arm = ArmOnMovingBase()
    gm = arm.gm
    q = gm.q_home
    for roll, pitch in [(0.2, 0.0), (0.0, -0.3), (0.1, 0.15)]:
        R = rpy_matrix([roll, pitch, 0.4])
        b = arm.bias_torques(q, np.zeros(7), BaseState(p=np.array([1.0, 2.0, 0.0]), R=R))
        expected = gm.gravity_torque(q, R.T @ np.array([0, 0, -9.81]))  # gravity seen in base_link axes
        assert np.allclose(b, expected, atol=1e-9)
        assert not np.allclose(b, gm.gravity_torque(q), atol=1e-3)


def test_upward_acceleration_acts_like_stronger_gravity():
    arm = ArmOnMovingBase()
    q = arm.gm.q_home
    b = arm.bias_torques(q, np.zeros(7), BaseState(a_body=np.array([0, 0, 2.0])))
    assert np.allclose(b, arm.gm.gravity_torque(q, (0, 0, -11.81)), atol=1e-9)
    # and a forward acceleration like gravity tilted backwards
    b = arm.bias_torques(q, np.zeros(7), BaseState(a_body=np.array([1.5, 0, 0])))
    assert np.allclose(b, arm.gm.gravity_torque(q, (-1.5, 0, -9.81)), atol=1e-9)


def test_rolling_base_disturbs_but_servo_keeps_joints_near_pose():
    motion = SinusoidalBaseMotion([0, 0, 0.1, 0.05, 0.05, 0], [5, 5, 4, 6, 7, 10])
    arm = ArmOnMovingBase()
    q0 = arm.q.copy()
    dev = 0.0
    for k in range(2000):
        arm.step(np.zeros(7), motion.state(arm.t))
        dev = max(dev, np.max(np.abs(arm.q - q0)))
    # A velocity servo does not hold position: the disturbance (rolled gravity, heave) lets joints drift a
    # little until the integrator catches up; the drift stays small and bounded.
    assert 1e-4 < dev < 0.15


def test_limits_velocity_and_position():
    arm = ArmOnMovingBase()
    for _ in range(500):
        info = arm.step([5.0, 0, 0, 0, 0, 0, 0])
    assert info.velocity_clamped[0] and abs(arm.v[0]) <= arm.vel_lim[0] + 1e-9
    # Drive joint_2 at its upper limit for 3 s: it slows down and never crosses it.
    q0 = load_gen3_model().q_home.copy()
    q0[1] = 1.8
    arm = ArmOnMovingBase(q0=q0)
    qmax = -np.inf
    for _ in range(3000):
        info = arm.step([0, 1.0, 0, 0, 0, 0, 0])
        qmax = max(qmax, arm.q[1])
    assert qmax <= arm.upper[1] and arm.upper[1] - arm.q[1] < 0.01 and info.position_clamped[1]


def test_torque_saturates_at_effort_limit():
    # A violent heave (about 5 g) asks more than joint_2 can give: the torque is clipped at the limit.
    arm = ArmOnMovingBase()
    info = arm.step(np.zeros(7), BaseState(a_body=np.array([0, 0, 50.0])))
    for _ in range(50):
        info = arm.step(np.zeros(7), BaseState(a_body=np.array([0, 0, 50.0])))
    assert info.torque_saturated.any()
    assert np.all(np.abs(info.tau) <= arm.eff_lim + 1e-9)


def test_builtin_motion_is_consistent():
    m = SinusoidalBaseMotion([0.1, 0.2, 0.3, 0.1, 0.15, 0.2], [3, 4, 5, 6, 7, 8], [0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    h = 1e-5
    for t in (0.3, 1.7, 4.2):
        s, sp, sm = m.state(t), m.state(t + h), m.state(t - h)
        assert np.allclose(s.R @ s.v_body, (sp.p - sm.p) / (2 * h), atol=1e-6)
        assert np.allclose(s.R @ s.a_body, (sp.p - 2 * s.p + sm.p) / h**2, atol=1e-3)
        dR = (sp.R - sm.R) / (2 * h)
        W = s.R.T @ dR  # = skew(w_body)
        assert np.allclose([W[2, 1], W[0, 2], W[1, 0]], s.w_body, atol=1e-6)
        assert np.allclose(s.dw_body, (sp.w_body - sm.w_body) / (2 * h), atol=1e-5)


def _run_core(seed):
    motion = SinusoidalBaseMotion([0.05, 0.0, 0.1, 0.05, 0.03, 0.02], [5, 5, 4, 6, 7, 10])
    arm = ArmOnMovingBase(noise_position=1e-4, noise_velocity=1e-3, seed=seed)
    out = []
    for k in range(300):
        cmd = 0.2 * np.sin(0.01 * k + np.arange(7))
        arm.step(cmd, motion.state(arm.t))
        out.append(np.concatenate(arm.measure()))
    return np.array(out)


def test_core_is_deterministic():
    a, b = _run_core(3), _run_core(3)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, _run_core(4))  # the seed matters: the noise is really there


@pytest.mark.parametrize("rpy", [(0.0, 0.0, 0.0), (0.2, -0.3, 0.7)])
def test_step_is_the_documented_scheme_from_the_public_terms(rpy):
    """step() (one Pinocchio configuration, no np.cross) equals the module doc's integration written out with
    mass_matrix, bias_torques (an independent np.cross formulation of the base motion) and the compensation."""
    arm = ArmOnMovingBase(base_offset_rpy=rpy)
    motion = SinusoidalBaseMotion([0.1, 0.2, 0.3, 0.15, 0.13, 0.1], [5, 5, 4, 6, 7, 10])
    Ro, r = rpy_matrix(rpy), arm.r_off
    for i in range(300):
        base = motion.state(i * 1e-3)
        cmd = 0.3 * np.sin(np.arange(7) + 0.01 * i)
        q, v, z = arm.q.copy(), arm.v.copy(), arm.z.copy()
        # Base link motion with numpy's own cross product (LOCAL frame, docs/interfaces.md).
        w, dw = base.w_body, base.dw_body
        w_l, v_l = Ro.T @ w, Ro.T @ (base.v_body + np.cross(w, r))
        a_cls = Ro.T @ (base.a_body + np.cross(dw, r) + np.cross(w, np.cross(w, r)))
        a6 = np.concatenate([a_cls - np.cross(w_l, v_l), Ro.T @ dw])
        np.testing.assert_allclose(arm.base_link_motion(base)[3], a6, rtol=1e-13, atol=1e-13)
        M, b = arm.mass_matrix(q), arm.bias_torques(q, v, base)
        g = arm.gravity_compensation_torque(q)
        v_ref = arm.clamp_command(cmd)[0]
        dt = arm.dt
        v_new = np.linalg.solve(M + dt * np.diag(arm.Kp), M @ v + dt * (arm.Kp * arm.beta * v_ref + z + g - b))
        info = arm.step(cmd, base)
        assert not info.torque_saturated.any()
        np.testing.assert_allclose(arm.v, v_new, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(arm.q, q + dt * v_new, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(arm.z, z + dt * arm.Ki * (v_ref - v_new), rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("scale", [0.5, 2.0])
def test_the_drive_scale_makes_the_true_T_m_that_many_times_the_model_s(scale):
    """sim_node's drive_T_m_scale: the plant's gains are set for scale x T_m, so a velocity step's response (the
    fitted lag) is that many times slower or faster, while the parameter T_m (the model's) is unchanged."""
    from gen3_sim.core import plant_from_params
    from gen3_sim.params import PARAMS

    p = {k: v.default for k, v in PARAMS.items()}
    model = load_gen3_model()
    ref = plant_from_params(p, model).arm
    arm = plant_from_params({**p, "drive_T_m_scale": scale}, model).arm
    assert np.allclose(arm.true_time_constants() / ref.true_time_constants(), scale, rtol=0.05)
    v_d = np.zeros(7)
    v_d[3] = 0.3
    y = []
    for _ in LAG_FIT_GRID:
        arm.step(v_d)
        y.append(arm.v[3] / 0.3)
    assert lag_fit(np.array(y)[:, None])[0] == pytest.approx(scale * NOMINAL_T_M, rel=0.10)
