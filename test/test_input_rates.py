"""Sparse and gappy vessel logs run in lockstep at full speed: the player always gives the sim a bracket."""
import json
import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "src" / "usv_motion_player" / "test"))
import run_experiment  # noqa: E402
from helpers import truth, write_imu_bag, write_odom_bag, write_pose_bag  # noqa: E402

pytestmark = pytest.mark.integration


def _run(tmp_path, bag, duration="5"):
    out = tmp_path / "out"
    code = run_experiment.main(["--bag", str(bag), "--controller", "dls", "--world", "ideal", "--duration", duration, "--warmup", "1",
                                "--in-process", "--quiet", "--out", str(out),
                                "--domain-base", os.environ["ROS_DOMAIN_ID"]])
    assert code == 0
    (row,) = json.loads((out / "summary.json").read_text())
    from experiment.metrics import last_diag, read_recording

    rec = read_recording(row["recording"])
    return row, rec, last_diag


@pytest.mark.parametrize("kind,rate", [("odometry", 20.0), ("imu", 5.0)])
def test_a_sparse_bag_runs_without_the_sim_waiting_for_base_motion(tmp_path, kind, rate):
    bag = tmp_path / f"{kind}{rate:.0f}"
    m = truth(12.0, rate)
    (write_odom_bag if kind == "odometry" else write_imu_bag)(bag, m, rate=rate)
    row, rec, last_diag = _run(tmp_path, bag)
    # Before, each tick waited out the sim's 5 s input timeout for a sample beyond the player's look-ahead.
    assert last_diag(rec, "sim_node", "base_waits") == 0
    assert last_diag(rec, "sim_node", "base_wait_timeouts") == 0
    assert last_diag(rec, "sim_node", "stale_base_steps") == 0
    assert row["realtime_factor"] > 0.3 and row["fault"] is None


def test_a_bag_with_a_2_s_gap_completes_holds_the_base_and_says_so(tmp_path):
    bag = tmp_path / "gap"
    write_pose_bag(bag, truth(12.0, 100.0), rate=100.0, gap=(2.0, 4.0))
    row, rec, last_diag = _run(tmp_path, bag)
    assert last_diag(rec, "player_node", "gaps") == 1
    assert last_diag(rec, "sim_node", "base_wait_timeouts") == 0
    # held still and flagged for the part of the gap past the 0.2 s staleness limit (1 ms steps)
    assert 1700 <= last_diag(rec, "sim_node", "stale_base_steps") <= 1810
    halts = [d for _, d in rec.diagnostics.get("dls_node", []) if d.get("halt_reason") == "base_motion_stale"]
    assert halts, "the controller did not halt on the stale base"


def test_a_bag_of_the_users_with_no_usable_sample_is_one_line_before_any_node_starts(tmp_path, capsys):
    bag = tmp_path / "all_nan"
    write_pose_bag(bag, truth(1.0, 100.0), rate=100.0, nan_at=tuple(range(100)), twist=False)
    code = run_experiment.main(["--bag", str(bag), "--controller", "dls", "--world", "ideal", "--duration", "1",
                                "--warmup", "0.5", "--quiet", "--out", str(tmp_path / "out"),
                                "--domain-base", os.environ["ROS_DOMAIN_ID"]])
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert code == 1 and len(err) == 1 and "fewer than 2 usable samples" in err[0] and str(bag) in err[0], err
    assert not (tmp_path / "out").exists()  # refused before anything ran
