"""The fault suite: each test injects one fault into the real graph and checks, from the recording, that the arm is
kept safe and the fault is told. The scenarios live in test/fault_tools.py (bench/fault_suite.py runs
the same ones and prints their figures)."""
import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))  # --import-mode=importlib: test/ is not on sys.path
import fault_tools as ft  # noqa: E402

# serial: each fault is timed against wall-clock timeouts (conftest.py, pytest.ini)
pytestmark = [pytest.mark.integration, pytest.mark.serial]


def _domain(offset: int) -> int:
    # One domain per scenario: a SIGKILLed node's DDS participant lingers until its lease ends; the next
    # scenario must not count it as a listener.
    return (int(os.environ["ROS_DOMAIN_ID"]) + offset) % 232 + 1


def _safe(r):
    assert r["nan_published"] == 0, r
    assert r["commands_out_of_bounds"] == 0, r


def test_controller_killed_arm_comes_to_rest_and_experiment_fails(tmp_path):
    r = ft.scenario_controller_killed(tmp_path, _domain(0), kill_at_sim_s=1.0, duration_s=10.0)
    assert r["fault_injected"], r
    assert r["exit_code"] == 1, r
    (line,) = [ln for ln in r["stderr"] if "FAULT" in ln]
    assert "'controller'" in line and "SIGKILL" in line and "recording kept" in line, r["stderr"]
    assert len(r["stderr"]) == 1 and "Traceback" not in " ".join(r["stderr"]), r["stderr"]
    # The recording holds the run up to the fault and the safe stop after it.
    assert r["recording_kept"] and r["last_command_s"] >= 0.9, r
    assert r["recorded_until_s"] >= r["last_command_s"] + 0.5, r
    assert r["controller_loss_to_rest_s"] is not None and r["controller_loss_to_rest_s"] <= 0.5, r
    assert r["sim_reported_command_timeout"], r
    _safe(r)


def test_observer_killed_and_restarted_mpc_goes_on_flags_and_recovers(tmp_path):
    r = ft.scenario_observer_restarted(tmp_path, _domain(1))
    assert r["sim_finished"] and all(r["alive"].values()), r
    assert r["commands_every_tick"], r            # the MPC never stopped answering
    assert r["halted_diagnostics"] == 0, r          # ... nor halted: last/nominal T_m is a degraded mode
    assert r["T_m_stale_flagged"], r                # flagged (WARN, T_m_stale_ticks) in /diagnostics
    assert r["T_m_resumed_at_s"] is not None, r     # the new observer publishes again
    assert r["recovered"], r                        # ... and the MPC uses it: no stale tick added after
    _safe(r)


def test_player_stopped_sim_holds_base_controller_halts(tmp_path):
    r = ft.scenario_player_stopped(tmp_path, _domain(2))
    assert r["sim_finished"] and all(r["alive"].values()), r
    assert r["sim_flagged_stale_base"], r
    assert "base_motion_stale" in r["controller_halt_reasons"], r
    assert r["zero_command_after_stale"], r
    assert r["rest_after_base_loss_s"] is not None, r
    _safe(r)


def test_lossy_delayed_joint_states_no_crash_bounded(tmp_path):
    r = ft.scenario_lossy_joint_states(tmp_path, _domain(3))
    assert r["relay"]["dropped"] > 0.05 * r["relay"]["received"], r   # the fault did happen
    assert r["relay"]["reordered"] > 0, r
    assert r["sim_finished"] and all(r["alive"].values()), r
    assert r["reported"]["sim_resends"] > 0, r                        # lost tick states were re-sent
    assert r["max_position_error_cm"] < 10.0, r
    _safe(r)


def test_looping_bag_with_nan_and_backwards_stamps(tmp_path):
    r = ft.scenario_faulty_looping_bag(tmp_path, _domain(4))
    assert r["sim_finished"] and all(r["alive"].values()), r
    assert r["player_loops"] >= 1, r
    assert r["player_samples_skipped"] >= 5, r      # 3 NaN + 2 backwards-stamped samples
    assert r["base_stamps_increasing"], r           # across the loop seam too
    assert r["sim_stale_base_steps"] == 0, r         # no hole in the base motion at the seam
    _safe(r)


def test_clock_jumping_backwards_is_ignored_by_the_player():
    r = ft.scenario_clock_backwards(_domain(5))
    c = r["published_after_each_clock"]
    assert c[0] > 0 and c[1] > c[0], r
    assert c[2] == c[1], r                          # backwards: nothing (re)published
    assert c[3] > c[2] and r["stamps_increasing"], r
    assert r["newest_stamp_s"] <= 1.55 + 1e-9, r    # never beyond clock + lookahead
    assert r["survived"], r


def test_bad_parameter_files_are_refused_in_one_line(tmp_path):
    r = ft.scenario_bad_parameters(tmp_path, _domain(6))
    bad = [c for c in r["cases"] if not c["rejected_cleanly"]]
    assert not bad, bad
    assert {c["executable"] for c in r["cases"]} == set(ft.EXECUTABLES)


def test_sea_far_beyond_state_3_saturates_within_bounds(tmp_path):
    r = ft.scenario_rough_sea(tmp_path, _domain(7), duration_s=5.0)
    assert r["exit_code"] == 0, r
    _safe(r)
    assert r["saturated_command_pct"] > 0, r        # in summary.json
    assert r["controller_saturated_ticks"] > 0, r   # in /diagnostics
    assert r["max_position_error_cm"] < 100.0, r    # saturated, but nothing diverges
