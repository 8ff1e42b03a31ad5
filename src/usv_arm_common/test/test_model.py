"""The Gen3 model's stated limits: the velocity limits are the URDF's, and the model hands out the same ones."""
import numpy as np

from usv_arm_common.model import ACCELERATION_LIMITS, VELOCITY_LIMITS, load_gen3_model


def test_velocity_limits_are_the_urdfs():
    gm = load_gen3_model()
    assert np.array_equal(VELOCITY_LIMITS, np.array(gm.model.velocityLimit, dtype=float))
    assert np.array_equal(gm.velocity_limits, VELOCITY_LIMITS)
    assert np.array_equal(gm.acceleration_limits, ACCELERATION_LIMITS)
    assert VELOCITY_LIMITS.shape == ACCELERATION_LIMITS.shape == (gm.n,)
