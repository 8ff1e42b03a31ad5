"""The pure closed loop (experiment.closed_loop): the nodes' laws on the sim core without ROS give the ranking the
experiment gives (feed-forward DLS far ahead of Jacobian-transpose IK on the open sea), and bad input is refused."""
from pathlib import Path

import pytest

from arm_mpc_controller.controllers import ControllerConfig
from experiment.closed_loop import run_closed_loop

BAG = Path(__file__).resolve().parents[1] / "bags" / "open_sea_ss3"


@pytest.fixture(scope="module")
def track():
    from usv_motion_player.base_motion import load_base_motion
    return load_base_motion(BAG)


def test_dls_tracks_the_open_sea_far_better_than_ik(track):
    # after DLS's start-up transient (its tracking gain overshoots the initial error for about a second)
    dls = run_closed_loop(track, ControllerConfig(kind="dls"), 6.0, 2.0)
    ik = run_closed_loop(track, ControllerConfig(kind="ik"), 6.0, 2.0)
    assert dls.ticks == 401  # t = 2.00 ... 6.00 s: the ticks after the warm-up and the pose after the last command
    assert dls.mean_position_error_cm < 1.0
    assert ik.mean_position_error_cm > 3 * dls.mean_position_error_cm
    assert dls.time_constant_error_pct is None and dls.statuses == {"ok": 600}


def test_mpc_with_observer_runs_and_estimates_T_m(track):
    r = run_closed_loop(track, ControllerConfig(kind="mpc"), 1.5, 0.5)
    assert r.time_constant_error_pct is not None and r.time_constant_error_pct < 50
    assert r.mean_position_error_cm < 2.0 and r.step_cpu_ms_mean > 0


def test_bad_durations_are_refused(track):
    with pytest.raises(ValueError, match="duration"):
        run_closed_loop(track, ControllerConfig(kind="dls"), 1.0, 2.0)
