"""The benchmark scripts still run and print what the README quotes (tiny sizes: behaviour, not figures).

A bench that breaks silently (sim_step.py once waited forever on a start-up barrier it did not satisfy) leaves
the README quoting numbers nobody can reproduce; these runs catch that. Figures themselves are not asserted.
"""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def run_bench(name, *args, timeout=240):
    env = dict(os.environ)
    # each bench its own domain, apart from the suite's (conftest) and from the others
    env["ROS_DOMAIN_ID"] = str((int(env.get("ROS_DOMAIN_ID", "0")) + 17 + len(name)) % 200 + 1)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    p = subprocess.run([sys.executable, str(ROOT / "bench" / name), *args, "--json"], cwd=ROOT, env=env,
                       capture_output=True, text=True, timeout=timeout)
    assert p.returncode == 0, p.stderr[-2000:]
    return json.loads(p.stdout)


def test_sim_step_bench_measures_core_and_both_node_setups():
    r = run_bench("sim_step.py", "--seconds", "0.3")
    for key in ("core_steps_per_cpu_s", "node_one_process_steps_per_s", "node_two_processes_steps_per_s"):
        assert r[key] > 0, key


def test_mpc_step_bench_prints_the_issue_keys():
    r = run_bench("mpc_step.py", "--steps", "100", "--breakdown")
    assert set(r) >= {"mpc_step_p50_ms", "mpc_step_p99_ms", "naive_step_p50_ms", "speedup"}
    assert r["mpc_step_p50_ms"] > 0 and r["speedup"] > 0
    assert r["mpc_statuses"] == {"solved": 100}
    # the step's parts: each measured, none larger than the step (the build includes the lag's closed forms)
    parts = [r[f"{k}_us_p50"] for k in ("fk_jacobian", "build", "osqp_update", "osqp_solve", "checks_and_result")]
    assert all(0 < p < 1e3 * r["mpc_step_p99_ms"] for p in parts), parts


def test_observer_bench_scores_both_estimators_on_each_cell(tmp_path):
    r = run_bench("observer_tm.py", "--quick", "--duration", "3", "--warmup", "1", "--jobs", "2",
                  "--out", str(tmp_path))
    assert len(r["rows"]) == 4 and (tmp_path / "table.md").exists()
    for row in r["rows"]:
        for est in ("tick_fit", "paper"):
            assert 0 <= row[est]["median_pct"] <= row[est]["worst_pct"] and row[est]["rel_std_pct"] > 0


def test_predictor_bench_scores_each_predictor_on_the_truth_and_on_the_estimate():
    """--world realistic: the predictors see the estimator's output, whose own error the scores then carry."""
    args = ("--bags", str(ROOT / "bags" / "inner_bay_ss1"), "--no-nbp", "--duration", "4", "--warmup", "4",
            "--stride", "5", "--horizons", "0.05")
    truth = run_bench("predictor.py", *args)["results"]["inner_bay_ss1"]
    est = run_bench("predictor.py", *args, "--world", "realistic")["results"]["inner_bay_ss1"]
    for name in ("ar", "hold", "cv", "ca"):
        assert est[name]["predictions"] == truth[name]["predictions"] > 0
        assert len(truth[name]["pose"]["position"]) == len(truth[name]["velocity"]["attitude"]) == 1
        assert est[name]["pose"]["position"][0] > 2 * truth[name]["pose"]["position"][0]


def test_delay_compensation_bench_runs_each_law_both_ways():
    rows = run_bench("delay_compensation.py", "--duration", "1.5", "--warmup", "0.5", "--delays", "0.02",
                     "--laws", "dls")
    assert sorted(r["compensated"] for r in rows) == [False, True]
    assert all(r["law"] == "dls" and r["delay_s"] == 0.02 and r["pos_cm"] > 0 for r in rows)


def test_ik_gain_bench_searches_both_ways_and_names_the_best_point_and_the_edge(tmp_path):
    r = run_bench("ik_gain.py", "--seeds", "1", "--pos-scales", "0.5,1", "--rot-scales", "1", "--duration", "1.5",
                  "--warmup", "0.5", "--worlds", "ideal", "--scenarios", "open_sea", "--out", str(tmp_path))
    assert r["law"] == "ik" and not r["rate_limited"]
    pts = r["worlds"]["ideal"]["points"]
    assert [p["gains"]["ik_gain_rot"] for p in pts] == [pts[0]["gains"]["ik_gain_rot"]] * 2
    assert pts[1]["gains"]["ik_gain_pos"] == 2 * pts[0]["gains"]["ik_gain_pos"]
    assert all(p["scenarios"]["open_sea"]["seeds"]["seed1"]["pos_cm"] > 0 for p in pts)
    assert min(p["score"] for p in pts) >= 1.0 - 1e-12  # each error divided by the lowest over the grid
    assert r["worlds"]["ideal"]["best"] in [p["gains"] for p in pts]
    d = run_bench("ik_gain.py", "--law", "dls", "--seeds", "1", "--scales", "1", "--duration", "1.5", "--warmup",
                  "0.5", "--worlds", "ideal", "--scenarios", "inner_bay", "--out", str(tmp_path))
    assert list(d["worlds"]["ideal"]["best"]) == ["dls_gain"]


def test_ik_gain_bench_refuses_an_unwritable_out_in_one_line():
    p = subprocess.run([sys.executable, str(ROOT / "bench" / "ik_gain.py"), "--seeds", "2", "--duration", "2",
                        "--warmup", "1", "--out", "/proc/no_such_dir"], cwd=ROOT, capture_output=True, text=True,
                       timeout=120)
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert p.returncode == 2 and len(lines) == 1 and "--out /proc/no_such_dir" in lines[0], p.stderr[-1500:]


def test_sweep_quick_writes_its_table_and_names_the_best_point(tmp_path):
    p = subprocess.run([sys.executable, str(ROOT / "bench" / "sweep.py"), "--quick", "--duration", "1.5",
                        "--warmup", "0.5", "--out", str(tmp_path)], cwd=ROOT, capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    md = (tmp_path / "sweep.md").read_text()
    assert "score (pos/DLS + att/DLS)" in md and "Lowest score of the realisable MPC points" in md
    doc = json.loads((tmp_path / "sweep.json").read_text())
    assert {r["kind"] for r in doc["runs"]} == {"dls", "oracle", "mpc_fixed_tm", "mpc"}
    assert {"N_p", "N_c", "ar_order"} <= set(doc["chosen"]) and len(doc["points"]) == 6
    assert (tmp_path / "sweep.png").stat().st_size > 0


def test_the_config_holds_the_realistic_sweeps_chosen_point():
    """docs/sweep_realistic.json is bench/sweep.py --world realistic --seeds 3: the controller's defaults (with
    the realistic world's) are its lowest-scoring MPC point in every swept knob."""
    sys.path.insert(0, str(ROOT / "bench"))
    import sweep

    doc = json.loads((ROOT / "docs" / "sweep_realistic.json").read_text())
    assert doc["world"] == "realistic" and doc["seeds"] == 3
    now = sweep.controller_values("mpc", "realistic")
    for key, value in doc["chosen"].items():
        assert now[key] == value, f"{key}: config holds {now[key]}, the sweep chose {value}"


def test_estimator_bench_prints_its_errors():
    rows = run_bench("estimator.py", "--bags", str(ROOT / "bags" / "inner_bay_ss1"), "--duration", "8",
                     "--cases", "imu+gnss", "imu_only", "--scenarios", "open_sea_ss3_turn", "--no-ship")
    assert [(r["bag"], r["case"]) for r in rows] == [("inner_bay_ss1", "imu+gnss"), ("inner_bay_ss1", "imu_only"),
                                                     ("open_sea_ss3_turn", "imu+gnss"), ("open_sea_ss3_turn", "imu_only")]
    for r in rows[::2]:
        assert 0 < r["attitude_rms_deg"] < 1.0 and 0 < r["position_rms_cm"] < 10.0 and r["heading_rms_deg"] < 1.0


def test_servo_response_bench_shows_the_delay_of_the_realistic_world():
    rows = run_bench("servo_response.py", "--joints", "2")
    by = {r["world"]: r for r in rows}
    assert by["ideal"]["delay_ms"] == 0 and by["realistic"]["delay_ms"] >= 2
    assert by["realistic"]["T_m_true_ms"] > by["ideal"]["T_m_true_ms"]  # the plate slows the joint


def test_input_rates_bench_runs_a_sparse_log():
    rows = run_bench("input_rates.py", "--duration", "2", "--rates", "20", "--kinds", "odometry", "--nan-pct", "5")
    assert len(rows) == 1 and rows[0]["exit"] == 0 and rows[0]["base_wait_timeouts"] == 0
    assert rows[0]["samples_skipped"] > 0  # the NaN samples were skipped, not used


def test_render_run_draws_two_runs_side_by_side_as_a_gif_and_refuses_a_missing_dir_in_one_line(tmp_path):
    from PIL import Image

    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    domain = (int(env.get("ROS_DOMAIN_ID", "0")) + 37) % 200 + 1
    env["ROS_DOMAIN_ID"] = str(domain)
    p = subprocess.run([sys.executable, str(ROOT / "run_experiment.py"), "--world", "ideal", "--scenario", "open_sea",
                        "--controller", "mpc", "--duration", "2.5", "--warmup", "1", "--in-process", "--quiet",
                        "--out", str(tmp_path / "runs"), "--domain-base", str(domain)],
                       cwd=ROOT, env=env, capture_output=True, text=True, timeout=180)
    assert p.returncode == 0, p.stderr[-2000:]
    run = tmp_path / "runs" / "open_sea_mpc"
    (mcap,) = (run / "recording").glob("*.mcap")
    gif = tmp_path / "gif" / "run.gif"
    # the run dir beside its own mcap: two panels, 1 s at 5 fps
    p = subprocess.run([sys.executable, str(ROOT / "bench" / "render_run.py"), str(run), str(mcap), "--out", str(gif),
                        "--start", "1", "--seconds", "1", "--fps", "5"], cwd=ROOT, env=env, capture_output=True,
                       text=True, timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    assert str(gif) in p.stdout and "5 frames" in p.stdout
    with Image.open(gif) as im:
        assert im.format == "GIF" and im.n_frames == 5 and im.size[0] == 900
    missing = tmp_path / "no_such_run"
    p = subprocess.run([sys.executable, str(ROOT / "bench" / "render_run.py"), str(missing), "--out",
                        str(tmp_path / "x.gif")], cwd=ROOT, env=env, capture_output=True, text=True, timeout=60)
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert p.returncode == 2 and len(lines) == 1 and str(missing) in lines[0], p.stderr[-1500:]
    assert not (tmp_path / "x.gif").exists()


def test_tm_mismatch_bench_runs_the_three_laws_on_a_slower_drive_and_prints_its_rows(tmp_path):
    p = subprocess.run([sys.executable, str(ROOT / "bench" / "tm_mismatch.py"), "--scales", "2", "--scenarios",
                        "inner_bay", "--seeds", "1", "--duration", "3", "--warmup", "1", "--out", str(tmp_path),
                        "--json"], cwd=ROOT, capture_output=True, text=True, timeout=240)
    assert p.returncode == 0, p.stderr[-2000:]
    rows = json.loads(p.stdout.strip().splitlines()[-1])
    assert sorted(r["controller"] for r in rows) == ["mpc", "mpc_fixed_tm", "mpc_true_tm"]
    assert all(r["scale"] == 2.0 and r["scenario"] == "inner_bay" and r["seed"] == 1 for r in rows)
    assert all(r["mean_position_error_cm"] > 0 and r["mean_tilt_error_deg"] > 0 for r in rows)
    (obs,) = [r for r in rows if r["controller"] == "mpc"]
    assert obs["time_constant_error_pct"] is not None  # the observer's error against the (slower) true T_m
    assert "| 2 |" in p.stdout and "gap recovered" in p.stdout
    bad = subprocess.run([sys.executable, str(ROOT / "bench" / "tm_mismatch.py"), "--scales", "50"], cwd=ROOT,
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1
