"""Lockstep that says when it bent: a run in which a node gave up a wall-clock wait is not deterministic."""
import json
import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import run_experiment  # noqa: E402

pytestmark = pytest.mark.integration


def _domain():
    return int(os.environ["ROS_DOMAIN_ID"])


def _run_in_process(tmp_path, controller, duration="2", name="a"):
    out = tmp_path / name
    code = run_experiment.main(["--scenario", "inner_bay", "--controller", controller, "--duration", duration,
                                "--world", "ideal", "--warmup", "1", "--in-process", "--quiet", "--out", str(out),
                                "--domain-base", str(_domain()), "--no-visualization"])
    assert code == 0
    return json.loads((out / "summary.json").read_text()), out


def test_a_lockstep_run_that_gave_up_a_wait_says_it_is_not_deterministic_and_strict_fails(tmp_path):
    # The observer publishes its T_m where the MPC does not listen: the MPC's first tick waits for it, gives up
    # after its wall-clock timeout and goes on with the nominal T_m. The run still completes, but its numbers now
    # depend on when the timeout fired: the row says deterministic false, summary.md says which node fell back,
    # and --strict exits 1.
    world = tmp_path / "deaf.yaml"
    world.write_text("description: the observer publishes where nobody listens\nbase: ideal\nnodes:\n"
                     "  observer_node:\n    output_topic: /nobody/time_constants\n"
                     "  mpc_node:\n    lockstep_input_timeout_s: 0.3\n    lockstep_startup_timeout_s: 0.5\n")
    out = tmp_path / "bent"
    code = run_experiment.main(["--scenario", "inner_bay", "--controller", "mpc", "--duration", "2", "--world",
                                str(world), "--warmup", "1", "--in-process", "--quiet", "--out", str(out),
                                "--domain-base", str(_domain()), "--no-visualization", "--strict"])
    assert code == 1
    (row,) = json.loads((out / "summary.json").read_text())
    assert row["deterministic"] is False and row["lockstep_fallbacks"].get("mpc_node.T_m_wait_timeouts", 0) >= 1
    assert "Not deterministic: 1 of 1 lockstep runs" in (out / "summary.md").read_text()
    ok, _ = _run_in_process(tmp_path, "dls", name="ok")
    assert ok[0]["deterministic"] is True and ok[0]["lockstep_fallbacks"] == {}

