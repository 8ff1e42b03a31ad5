"""The plant is not the model: command delay and hold, friction, payload and inertia errors, the driver's limits."""
import copy

import numpy as np
import pinocchio as pin
import pytest

from gen3_sim.command_path import CommandPath
from gen3_sim.dynamics import ArmOnMovingBase, PlantErrors, command_step_response as _response
from usv_arm_common.lag import LAG_FIT_GRID, NOMINAL_T_M, lag_fit
from usv_arm_common.model import KORTEX_DRIVER_ACCELERATION_LIMITS, KORTEX_DRIVER_VELOCITY_LIMITS, load_gen3_model

PAYLOAD = dict(payload_mass=1.0, payload_com=(0.0, 0.0, 0.05), payload_radius=0.15)
FRICTION = dict(coulomb=(0.08,) * 4 + (0.02,) * 3, static=(0.104,) * 4 + (0.026,) * 3,
                viscous=(0.05,) * 4 + (0.01,) * 3)


def test_the_command_delay_shows_in_the_step_response():
    base = _response(ArmOnMovingBase(), CommandPath(), 1, 0.2, 100)
    late = _response(ArmOnMovingBase(), CommandPath(delay_s=0.003), 1, 0.2, 100)
    assert np.all(late[:3] == 0.0) and late[3] > 0
    assert np.array_equal(late[3:], base[:-3])  # the same response, three 1 ms steps later


def test_jitter_stays_in_its_band_and_keeps_the_order():
    path = CommandPath(delay_s=0.002, jitter_s=0.0005, seed=3)
    effects = [path.submit(k * 10_000_000, np.zeros(7)) - k * 10_000_000 for k in range(500)]
    assert set(effects) <= {2_000_000, 3_000_000}  # 1.5-2.5 ms rounded up to the 1 ms step
    assert len(set(effects)) == 2


def test_the_high_level_path_takes_commands_at_40_hz_and_holds_them():
    path = CommandPath(hold_period_s=0.025)
    for k in range(10):  # a command every 10 ms
        path.submit(k * 10_000_000, np.full(7, float(k)))
    # at 25 ms the robot has the command sent at 20 ms; it holds it until 50 ms
    assert path.at(24_000_000)[0][0] == 0.0
    assert path.at(25_000_000)[0][0] == 2.0 and path.at(49_000_000)[0][0] == 2.0
    assert path.at(50_000_000)[0][0] == 5.0


def test_friction_gives_a_dead_band_on_a_slow_command():
    arm = ArmOnMovingBase(plant=PlantErrors(**FRICTION))
    j = 5  # a small wrist joint: Coulomb 0.02 N m against its soft servo
    dead_band = FRICTION["coulomb"][j] / (arm.beta[j] * arm.Kp[j])
    below = _response(arm, CommandPath(), j, 0.5 * dead_band, 100)
    assert np.max(np.abs(below)) < 0.1  # held by friction (for the 0.1 s it takes the integrator to break away)
    above = _response(ArmOnMovingBase(plant=PlantErrors(**FRICTION)), CommandPath(), j, 4 * dead_band, 100)
    assert above[-1] > 0.5
    free = _response(ArmOnMovingBase(), CommandPath(), j, 0.5 * dead_band, 100)
    assert free[-1] > 0.8  # without friction the same small command is followed


def test_the_payload_changes_the_gravity_torque_by_m_g_r():
    nominal = ArmOnMovingBase()
    loaded = ArmOnMovingBase(plant=PlantErrors(**PAYLOAD))
    gm = nominal.gm
    q = gm.q_home + np.array([0.2, 0.3, -0.1, 0.4, 0.2, -0.3, 0.1])
    qp = gm.pin_q(q)
    g0 = pin.computeGeneralizedGravity(nominal.pmodel, nominal.pmodel.createData(), qp)
    g1 = pin.computeGeneralizedGravity(loaded.pmodel, loaded.pmodel.createData(), qp)

    def com_z(qq):  # height of the payload's centre in base_link
        p, R = gm.fk(qq)
        return (p + R @ np.array(PAYLOAD["payload_com"]))[2]

    eps = 1e-6
    dz = np.array([(com_z(q + eps * e) - com_z(q - eps * e)) / (2 * eps) for e in np.eye(7)])
    assert g1 - g0 == pytest.approx(PAYLOAD["payload_mass"] * 9.81 * dz, abs=1e-6)  # m g times each lever


def test_the_published_true_time_constant_fits_the_step_response_with_the_payload_on():
    arm = ArmOnMovingBase(plant=PlantErrors(**PAYLOAD, armature_scale=(1.2, 0.8, 1.1, 0.9, 1.25, 0.75, 1.0)))
    for _ in range(2000):  # let the integrators take up the payload's weight
        arm.step(np.zeros(7))
    true = arm.true_time_constants()
    assert np.median(true) > 1.1 * NOMINAL_T_M  # the payload made the arm slower than the nominal 50 ms
    for j in range(7):
        y = _response(copy.deepcopy(arm), CommandPath(), j, 0.05, LAG_FIT_GRID.size)  # 1 ms steps: the fit's grid
        fit = lag_fit(y[:, None])[0]
        assert abs(fit / true[j] - 1) < 0.10, (j, fit, true[j])


def test_the_plant_errors_never_reach_the_shared_model():
    gm = load_gen3_model()
    masses = [gm.model.inertias[i].mass for i in range(gm.model.njoints)]
    arm = ArmOnMovingBase(plant=PlantErrors(**PAYLOAD, link_mass_scale=(1.05,) * 7, armature_scale=(1.25,) * 7))
    assert [gm.model.inertias[i].mass for i in range(gm.model.njoints)] == masses
    assert np.array_equal(gm.armature, load_gen3_model().armature)
    plant_mass = sum(arm.pmodel.inertias[i].mass for i in range(arm.pmodel.njoints))
    assert plant_mass == pytest.approx(sum(masses) + 0.05 * sum(masses[1:]) + 1.0, rel=1e-9)
    # the drive's gains come from the nominal model: the same with and without the errors
    assert np.array_equal(arm.Kp, ArmOnMovingBase().Kp)


def test_the_kortex_driver_profile_limits_velocity_and_acceleration():
    arm = ArmOnMovingBase(velocity_limits=KORTEX_DRIVER_VELOCITY_LIMITS,
                          acceleration_limits=KORTEX_DRIVER_ACCELERATION_LIMITS)
    refs = [arm.step(np.full(7, 1.3)).v_ref for _ in range(1200)]
    d = np.diff(np.array(refs), axis=0) / arm.dt
    assert np.all(d <= KORTEX_DRIVER_ACCELERATION_LIMITS + 1e-9)
    assert refs[-1] == pytest.approx(KORTEX_DRIVER_VELOCITY_LIMITS)
    assert refs[100][0] == pytest.approx(0.101, abs=1e-9)  # 1 rad/s^2 on joint 1: 0.1 rad/s after 0.1 s


def test_bad_command_paths_are_refused():
    with pytest.raises(ValueError, match="jitter"):
        CommandPath(delay_s=0.001, jitter_s=0.002)
    with pytest.raises(ValueError, match=">= 0"):
        CommandPath(delay_s=-0.001)
