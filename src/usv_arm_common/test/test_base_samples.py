"""The sim's truth buffer (usv_arm_common.base_samples): what sim_node and the closed loop without ROS share."""
import math

import numpy as np
import pytest

from usv_arm_common.base_samples import BaseSampleBuffer, base_state_from_fields
from usv_arm_common.rotations import matrix_quat_xyzw, quat_xyzw_matrix
from usv_arm_common.base_samples import BaseState
from usv_arm_common.rotations import rpy_matrix


def _sample(yaw, x):
    q = (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))
    return base_state_from_fields((x, 0.0, 0.0, *q), (1.0, 0.0, 0.0, 0.0, 0.0, 0.2), (0.0,) * 6)


def test_quaternion_conversions_are_inverse_and_normalise():
    R = rpy_matrix((0.3, -0.2, 2.5))
    q = matrix_quat_xyzw(R)
    assert np.allclose(quat_xyzw_matrix(*q), R, atol=1e-15)
    assert np.allclose(quat_xyzw_matrix(*(2.0 * np.array(q))), R, atol=1e-15)


def test_interpolation_is_exact_at_the_samples_and_follows_a_constant_rate():
    buf = BaseSampleBuffer(200_000_000)
    for k in range(3):
        buf.add(k * 10_000_000, _sample(0.002 * k, 0.01 * k))
    for k in range(3):  # at a sample's stamp: that sample, bit for bit
        s = buf.interpolate(k * 10_000_000)
        assert np.array_equal(s.R, buf.s[k].R) and np.array_equal(s.p, buf.s[k].p)
    mid = buf.interpolate(15_000_000)
    assert np.allclose(mid.R, rpy_matrix((0.0, 0.0, 0.003)), atol=1e-15) and np.isclose(mid.p[0], 0.015)
    with pytest.raises(ValueError):
        buf.add(20_000_000, _sample(0.0, 0.0))


def test_past_the_newest_sample_or_in_a_long_gap_the_base_is_held_and_flagged():
    buf = BaseSampleBuffer(200_000_000)
    assert buf.at(0)[1] and np.array_equal(buf.at(0)[0].R, BaseState().R)  # nothing yet
    buf.add(0, _sample(0.0, 0.0))
    buf.add(1_000_000_000, _sample(0.1, 1.0))  # a 1 s gap
    state, stale = buf.at(500_000_000)
    assert stale and np.array_equal(state.p, buf.s[0].p) and not state.v_body.any()
    assert buf.at(100_000_000)[1] is False       # within the limit after a sample: interpolated
    assert buf.at(1_300_000_000)[1] and not buf.at(1_100_000_000)[1]
    buf.forget_before(1_100_000_000)
    assert buf.t == [1_000_000_000]
