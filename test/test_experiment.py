"""run_experiment.py end to end: the whole graph in-process and as processes, determinism, bad input, clean-up."""
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
import run_experiment  # noqa: E402

pytestmark = pytest.mark.integration
SCRIPT = [sys.executable, str(ROOT / "run_experiment.py")]
KEYS = ["scenario", "controller", "duration_s", "mean_position_error_cm", "rms_position_error_cm",
        "max_position_error_cm", "mean_attitude_error_deg", "rms_attitude_error_deg", "max_attitude_error_deg",
        "mpc_solve_ms_p50", "mpc_solve_ms_p99", "deadline_misses", "time_constant_error_pct", "prediction_nrmse",
        "wall_s", "realtime_factor", "mean_tilt_error_deg", "published_reference_offset_position_cm",
        "baseline_gains"]
# Figures that depend on the wall clock, not on the simulation.
WALL_KEYS = {"wall_s", "realtime_factor", "cpu_s_per_sim_s", "mpc_solve_ms_p50", "mpc_solve_ms_p99", "recording"}


def _domain():
    return int(os.environ["ROS_DOMAIN_ID"])


# A stored golden row is compared to a relative 1e-6 (absolute 1e-12 for values that are zero to rounding, such as
# the published reference's offset, ~1e-15): numpy's BLAS and libm give other last bits on other CPUs, and 2 s of
# closed loop with OSQP's iterations carry them to a relative 6e-9 (measured against a row stored on another
# machine), while the smallest real change tried, the MPC's R weight 0.1 % up, moves the errors by 1e-3 to 2e-2.
# Two runs on one machine are still compared exactly (--jobs against one at a time, and the pure loop against the graph).
GOLDEN_RTOL, GOLDEN_ATOL = 1e-6, 1e-12


def golden_moved(golden: dict, row: dict) -> dict:
    """The golden row's keys whose value in row differs: exactly for non-floats, within the tolerance for floats."""
    def same(a, b):
        if isinstance(a, float) and isinstance(b, (float, int)) and not isinstance(b, bool):
            return math.isclose(a, b, rel_tol=GOLDEN_RTOL, abs_tol=GOLDEN_ATOL)
        return a == b
    return {k: (v, row.get(k)) for k, v in golden.items() if not same(v, row.get(k))}


def _children_of_workspace(domain: int) -> list[str]:
    """Running node processes of this workspace in ROS domain `domain` (other runs on the machine are not ours)."""
    found = []
    needle = str(ROOT / "install")
    for pid in os.listdir("/proc"):
        if not pid.isdigit():
            continue
        try:
            cmd = (Path("/proc") / pid / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            env = (Path("/proc") / pid / "environ").read_bytes().split(b"\0")
        except OSError:
            continue
        if needle in cmd and "run_experiment" not in cmd and f"ROS_DOMAIN_ID={domain}".encode() in env:
            found.append(f"{pid}: {cmd[:160]}")
    return found


def _run_in_process(tmp_path, controller, duration="3", scenario="open_sea", name="a", extra=()):
    out = tmp_path / name
    code = run_experiment.main(["--scenario", scenario, "--controller", controller, "--duration", duration,
                                "--world", "ideal",
                                "--warmup", "1", "--in-process", "--quiet", "--out", str(out),
                                "--domain-base", str(_domain()), *extra])
    assert code == 0
    return json.loads((out / "summary.json").read_text()), out


def test_in_process_graph_tracks_the_reference(tmp_path):
    rows, out = _run_in_process(tmp_path, "mpc")
    (row,) = rows
    assert set(KEYS) <= set(row)
    assert row["scenario"] == "open_sea" and row["controller"] == "mpc"
    # A few seconds of open sea: the arm must be holding the plate, not merely running.
    assert row["mean_position_error_cm"] < 5.0
    assert row["mean_attitude_error_deg"] < 2.0
    assert row["mpc_solve_ms_p50"] is not None and row["mpc_solve_ms_p50"] > 0
    for f in ("summary.md", "fig3_attitude.png", "fig4_position.png"):
        assert (out / f).is_file()
    assert list((out / "open_sea_mpc" / "recording").glob("*.mcap"))


@pytest.mark.parametrize("interface", ["twist", "joint_trajectory"])
def test_the_loop_runs_through_the_robots_command_interfaces(tmp_path, interface):
    # The controller drives the sim through ros2_kortex's twist / trajectory paths instead of joint velocities
    # (the 40 Hz high-level hold and the robot's own resolved rate; JTC on a position servo): still tracking.
    rows, _ = _run_in_process(tmp_path, "mpc", extra=("--command-interface", interface))
    (row,) = rows
    assert row["command_interface"] == interface
    assert row["mean_position_error_cm"] < 5.0 and row["mean_attitude_error_deg"] < 2.0, row


def test_a_baselines_gains_are_in_its_row_and_the_summary(tmp_path):
    # (That a lockstep run is deterministic: the in-process graph equals the pure loop number for number,
    # test_world_loop; a run across processes reproduces a stored result, the realistic test below.)
    a, out = _run_in_process(tmp_path, "dls", duration="2", name="a")
    assert a[0]["baseline_gains"] == {"dls_gain": 15.0}
    assert "DLS + velocity feed-forward (MoveIt-Servo-like): gains K 15 /s" in (out / "summary.md").read_text()


@pytest.mark.serial  # wall-clock timing (pytest.ini)
def test_real_time_across_processes_runs_on_one_clock(tmp_path):
    # Real time: the sim paces /clock on the wall clock and the player follows it (one clock, not two started
    # at different moments), so the arm tracks as in lockstep and the run takes about its duration.
    out = tmp_path / "rt"
    res = subprocess.run([*SCRIPT, "--scenario", "inner_bay", "--controller", "dls", "--duration", "3", "--world", "ideal",
                          "--warmup", "1", "--mode", "realtime", "--placement", "shared", "--out", str(out),
                          "--domain-base", str(_domain())],
                         capture_output=True, text=True, timeout=240)
    assert res.returncode == 0, res.stdout[-1500:] + res.stderr[-1500:]
    (row,) = json.loads((out / "summary.json").read_text())
    assert row["mode"] == "realtime" and row["placement"]["placement"] == "shared"
    assert 0.7 < row["realtime_factor"] < 1.3
    # where the simulated robot kept up with the wall clock the arm tracks as in lockstep; where it did not, the
    # run says so (its misses then measure the machine, not the law)
    if row["machine_load"]["robot_kept_up"]:
        assert row["mean_position_error_cm"] < 1.0 and row["mean_attitude_error_deg"] < 1.0, row
    else:
        assert "the simulated robot did not keep up" in res.stdout, res.stdout[-1500:]
        assert row["mean_position_error_cm"] < 5.0, row
    # the observer publishes on its own timer (ROS time, the sim's /clock): most periods, whatever the load
    assert row["observer_periods_published_pct"] > 50.0, row
    # every command's latency in parts, which add up to its age at the arm; the observer's timing beside it
    lat = row["latency_ms"]
    assert lat["ticks"] > 100 and lat["parts_sum_error_ms"] < 1e-6, lat
    assert lat["pickup"]["p50"] >= 0 and lat["compute"]["p50"] > 0
    assert sum(lat["deadline_misses_by_cause"].values()) == lat["deadline_misses"]
    assert row["observer_timing"]["periods_published_pct"] > 50.0


@pytest.mark.serial  # wall-clock timing (pytest.ini)
def test_a_controller_slow_on_purpose_has_its_misses_charged_to_compute(tmp_path):
    # The test hook sleeps 30 ms in each 10 ms tick: every command comes late, and for its compute, not for the
    # transport or the sim (the latency's parts say which).
    world = tmp_path / "slow.yaml"
    world.write_text("description: the ideal world with a controller that sleeps 30 ms a tick\nbase: ideal\n"
                     "nodes:\n  dls_node:\n    test_compute_delay_s: 0.03\n")
    out = tmp_path / "slow"
    res = subprocess.run([*SCRIPT, "--scenario", "inner_bay", "--controller", "dls", "--duration", "3",
                          "--world", str(world), "--warmup", "1", "--mode", "realtime", "--out", str(out),
                          "--domain-base", str(_domain()), "--no-visualization"],
                         capture_output=True, text=True, timeout=240)
    assert res.returncode == 0, res.stdout[-1500:] + res.stderr[-1500:]
    (row,) = json.loads((out / "summary.json").read_text())
    # placed as deployed (the default in real time), read back from the kernel: the two sides on their own cores
    assert row["placement"]["placement"] == "split"
    procs = row["placement"]["processes"]
    robot = {c for r in ("sim", "player", "recorder") for c in procs[r]["cpus"]}
    computer = {c for r in ("estimator", "observer", "controller") if r in procs for c in procs[r]["cpus"]}
    assert robot and computer and not robot & computer, procs
    assert {"cpu_asked", "robot_side_cpu", "robot_kept_up"} <= set(row["machine_load"])
    lat = row["latency_ms"]
    assert lat["compute"]["p50"] > 25.0, lat
    assert lat["deadline_misses"] > 0.5 * lat["ticks"], lat
    assert lat["deadline_misses_by_cause"]["compute"] >= 0.85 * lat["deadline_misses"], lat


@pytest.mark.serial  # wall-clock timing (pytest.ini)
@pytest.mark.parametrize("jobs", [1, 2])
def test_interrupted_run_leaves_no_process(tmp_path, jobs):
    # --jobs 2: two runs at once, each in a child run_experiment.py: the children and their nodes stop too
    controllers = "mpc" if jobs == 1 else "ik,mpc"
    proc = subprocess.Popen([*SCRIPT, "--scenario", "open_sea", "--controller", controllers, "--duration", "600",
                             "--world", "ideal", "--jobs", str(jobs), "--out", str(tmp_path / "int"),
                             "--domain-base", str(_domain())],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    domains = [(_domain() + i) % 232 + 1 for i in range(jobs)]
    try:
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and min(len(_children_of_workspace(d)) for d in domains) < 4:
            time.sleep(0.2)
        assert min(len(_children_of_workspace(d)) for d in domains) >= 4, "the graphs did not start"
        time.sleep(1.0)
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode != 0
    time.sleep(0.5)
    assert all(_children_of_workspace(d) == [] for d in domains)
    assert _campaign_children(tmp_path / "int") == []
    # every node stopped on the orchestrator's SIGINT mid-run in one line: no abort, no traceback
    logs = list((tmp_path / "int").rglob("*.log"))
    assert len(logs) >= 4 * jobs
    for log in logs:
        text = log.read_text(errors="replace")
        for bad in ("Traceback", "terminate called", "Aborted", "Fatal Python error"):
            assert bad not in text, f"{log.name}: {text[-1200:]}"


def _campaign_children(out: Path) -> list[str]:
    """run_experiment.py processes (a --jobs child) writing into ``out``."""
    found = []
    for pid in os.listdir("/proc"):
        if pid.isdigit():
            try:
                cmd = (Path("/proc") / pid / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            except OSError:
                continue
            if "run_experiment.py" in cmd and str(out) in cmd:
                found.append(f"{pid}: {cmd[:160]}")
    return found


@pytest.mark.parametrize("argv,needle", [
    (["--bag", "/nonexistent/bag"], "/nonexistent/bag"),
    (["--bag", str(ROOT / "README.md")], "README.md"),
])
def test_bad_bag_gives_one_line_and_non_zero_exit(argv, needle, tmp_path):
    res = subprocess.run([*SCRIPT, *argv, "--out", str(tmp_path)], capture_output=True, text=True, timeout=60)
    assert res.returncode == 1
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and needle in lines[0], res.stderr
    assert "Traceback" not in res.stderr


def test_bad_option_is_refused(tmp_path):
    res = subprocess.run([*SCRIPT, "--duration", "-3", "--out", str(tmp_path)], capture_output=True, text=True,
                         timeout=60)
    assert res.returncode == 2 and "--duration" in res.stderr and "Traceback" not in res.stderr


def test_an_unknown_law_in_the_controller_list_is_one_line(tmp_path):
    res = subprocess.run([*SCRIPT, "--controller", "mpc,mpc_magic", "--out", str(tmp_path)], capture_output=True,
                         text=True, timeout=60)
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.returncode == 1 and len(lines) == 1 and "mpc_magic" in lines[0], res.stderr


def test_only_mpc_true_tm_is_wired_to_the_true_time_constants(tmp_path):
    def controller_params(kind):
        run = run_experiment.Run("open_sea", ROOT / "bags" / "open_sea_ss3", kind, 2.0, "lockstep", tmp_path,
                                 _domain(), "", world="realistic")
        return run_experiment.run_overrides(run)[run.controller_node]["ros__parameters"]

    true = controller_params("mpc_true_tm")
    assert true["time_constants_topic"] == "/gen3_sim/true_time_constants" and true["time_constants_transient_local"]
    for kind in ("mpc", "mpc_fixed_tm", "oracle", "dls"):
        assert "time_constants_topic" not in controller_params(kind), kind


def test_a_recording_that_lost_end_effector_poses_is_a_fault(tmp_path):
    # DDS can lose a lagging recorder's samples; metrics from such a recording would be silently wrong.
    class Rec:
        topic_counts = {"/arm/end_effector_pose": 201}
        topic_first_ns = {"/arm/end_effector_pose": 0}

    run = run_experiment.Run("inner_bay", ROOT / "bags" / "inner_bay_ss1", "mpc", 2.0, "lockstep", tmp_path, 1, "")
    assert run_experiment.recording_gap(Rec(), run) is None
    Rec.topic_counts = {"/arm/end_effector_pose": 82}
    Rec.topic_first_ns = {"/arm/end_effector_pose": 1_190_000_000}
    msg = run_experiment.recording_gap(Rec(), run)
    assert msg.startswith("recording incomplete: 82 of 201") and "\n" not in msg
    assert "the first at sim time 1.19 s" in msg, msg  # a late match, not a loss mid-run


def test_realistic_runs_across_processes_are_deterministic_leave_nothing_behind_and_record_truth_sensors_and_estimate(
        tmp_path):
    from mcap.reader import make_reader

    out = tmp_path / "a"
    res = subprocess.run([*SCRIPT, "--scenario", "inner_bay", "--controller", "mpc", "--duration", "2",
                          "--warmup", "0.5", "--world", "realistic", "--out", str(out),
                          "--domain-base", str(_domain())], capture_output=True, text=True, timeout=240)
    assert res.returncode == 0, res.stdout[-1500:] + res.stderr[-1500:]
    (row,) = json.loads((out / "summary.json").read_text())
    assert row["controller"] == "mpc" and row["realtime_factor"] > 0
    assert _children_of_workspace(_domain() % 232 + 1) == []  # the run's domain: --domain-base + 0
    row = {k: v for k, v in row.items() if k not in WALL_KEYS}
    assert row["world"] == "realistic"
    # the controllers saw an estimate, not the truth: small but not zero errors; the joints were noisy
    assert 0.0 < row["base_estimate_rms_position_cm"] < 10.0
    assert 0.0 < row["base_estimate_rms_attitude_deg"] < 2.0
    assert 1e-4 < row["joint_velocity_noise_rad_s"] < 1e-2
    # the plant is not the model: a payload, a command delay, friction; the true T_m is off the nominal 50 ms
    assert row["payload_kg"] == 1.0 and row["command_delay_ms"] == 2.0 and row["friction"] == "on"
    assert row["limits_profile"] == "urdf" and row["true_T_m_median_ms"] > 55.0
    # Six processes (sensors, estimator and all) and a recorder, scheduled however the OS likes, give the numbers
    # stored from an earlier run: a refactor or a speed-up must not move a lockstep result. A change that means to
    # (a new model, new defaults) rewrites the file with this run's row, and says why in its commit.
    golden = json.loads((Path(__file__).parent / "golden" / "realistic_inner_bay_mpc_2s.json").read_text())
    moved = golden_moved(golden, row)
    assert not moved, moved
    with open(row_path := Path(json.loads((tmp_path / "a" / "summary.json").read_text())[0]["recording"]),
              "rb") as f:
        topics = {c.topic for c in make_reader(f).get_summary().channels.values()}
    assert {"/usv/truth/pose", "/usv/truth/twist", "/usv/truth/accel", "/usv/imu", "/usv/gnss", "/usv/pose",
            "/usv/twist", "/usv/accel"} <= topics, (row_path, topics)


def test_in_the_realistic_world_only_the_sim_reads_the_truth(tmp_path):
    import rclpy

    from usv_arm_common.model import load_gen3_model

    run = run_experiment.Run("open_sea", ROOT / "bags" / "open_sea_ss3", "mpc", 2.0, "lockstep", tmp_path,
                             _domain(), "", world="realistic")
    tmp_path.mkdir(parents=True, exist_ok=True)
    args = ["test", "--ros-args"]
    for cfg in dict.fromkeys(c for (_p, _e, _n, c) in run_experiment.NODES.values()):
        args += ["--params-file", str(run_experiment.CONFIG / cfg)]
    args += run_experiment.params_args(run, "arm_mpc_controller.yaml")[1:]
    run_experiment.use_workspace_in_this_process()
    ctx = rclpy.Context()
    rclpy.init(args=args, context=ctx, domain_id=_domain())
    nodes = []
    try:
        nodes = run_experiment.make_in_process_nodes(run, ctx)
        probe = rclpy.create_node("probe", context=ctx)
        nodes.append(probe)
        ex = run_experiment.make_executor_for(ctx)
        for n in nodes:
            ex.add_node(n)

        def readers(topic):
            return sorted(i.node_name for i in probe.get_subscriptions_info_by_topic(topic))

        def writers(topic):
            return sorted(i.node_name for i in probe.get_publishers_info_by_topic(topic))

        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and not (readers("/usv/pose") and writers("/usv/imu")):
            ex.spin_once(timeout_sec=0.05)
        for topic in ("/usv/truth/pose", "/usv/truth/twist", "/usv/truth/accel"):
            assert readers(topic) == ["sim_node"], (topic, readers(topic))
            assert writers(topic) == ["player_node"]
        for topic in ("/usv/pose", "/usv/twist", "/usv/accel"):
            assert writers(topic) == ["usv_state_estimator"], (topic, writers(topic))  # not the player's relay
            assert "mpc_node" in readers(topic)
        assert writers("/usv/imu") == ["sim_node"]  # the bag's own IMU stream is kept off it: one publisher
        assert writers("/usv/gnss") == ["sim_node"]
        assert readers("/usv/imu") == readers("/usv/gnss") == ["usv_state_estimator"]
        # the plant carries the plate and its drawn errors; the controller's and the observer's models do not
        sim = next(n for n in nodes if n.get_name() == "sim_node")
        ctl = next(n for n in nodes if n.get_name() == "mpc_node")
        urdf = sum(i.mass for i in load_gen3_model().model.inertias)
        assert sum(i.mass for i in sim.arm.pmodel.inertias) > urdf + 0.9
        assert sum(i.mass for i in ctl.controller.model.model.inertias) == urdf
        obs = next(n for n in nodes if n.get_name() == "observer_node")
        q = load_gen3_model().q_home
        nominal = load_gen3_model().mass_matrix(q) + np.diag(load_gen3_model().armature)
        assert np.allclose(obs.obs.inertia(q), nominal, rtol=0, atol=1e-12)  # the observer decouples with it
        assert not np.allclose(sim.arm.mass_matrix(q), nominal, rtol=0.02)
    finally:
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown(context=ctx)


@pytest.mark.parametrize("text,needle", [
    ("estimator: false\nnodes:\n  sim_node:\n    imu_latency_s: -0.01\n", "imu_latency_s"),
    ("estimator: false\nnodes:\n  sim_node:\n    imu_lattency_s: 0.01\n", "imu_lattency_s"),
    ("estimator: false\nnodes:\n  nobody: {}\n", "nobody"),
    ("nodes:\n  sim_node:\n    command_delay_s: -0.002\n", "command_delay_s"),
    ("nodes:\n  sim_node:\n    payload_mass: 12.0\n", "payload_mass"),
    ("base: no_such_world\n", "no_such_world"),
    ("estimator: maybe\n", "estimator"),
    ("noodles: 1\n", "noodles"),
])
def test_a_bad_world_file_is_one_line_naming_the_file_and_key(tmp_path, text, needle, capsys):
    world = tmp_path / "mine.yaml"
    world.write_text(text)
    code = run_experiment.main(["--world", str(world), "--scenario", "inner_bay", "--controller", "dls",
                                "--duration", "1", "--warmup", "0.5", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == 2 and len(lines) == 1, err
    assert str(world) in lines[0] and needle in lines[0] and "Traceback" not in err
    assert not (tmp_path / "o").exists()  # refused before anything ran


CAMPAIGN = ["--scenario", "open_sea", "--controller", "ik,dls", "--world", "ideal", "--duration", "2", "--warmup", "0.5",
            "--no-visualization"]


def _stripped(rows):
    return [{k: v for k, v in r.items() if k not in WALL_KEYS} for r in rows]


@pytest.fixture(scope="module")
def serial_campaign(tmp_path_factory):
    """CAMPAIGN run one at a time here: the reference of the --jobs and the Dask campaigns."""
    out = tmp_path_factory.mktemp("serial")
    res = subprocess.run([*SCRIPT, *CAMPAIGN, "--domain-base", str(_domain()), "--out", str(out)],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout[-1500:] + res.stderr[-1500:]
    return out, json.loads((out / "summary.json").read_text())


def test_jobs_give_the_serial_metrics_and_a_campaign_resumes(tmp_path, serial_campaign):
    # --jobs 2: each run in its own process and domain, two at a time; the same figures as one at a time. Run again
    # on the same directory, the finished runs are skipped (their summary_row.json), unless --force.
    ser_dir, ser = serial_campaign
    common = [*CAMPAIGN, "--domain-base", str(_domain())]
    a = subprocess.run([*SCRIPT, *common, "--jobs", "2", "--out", str(tmp_path / "par")], capture_output=True,
                       text=True, timeout=300)
    assert a.returncode == 0, a.stdout[-1500:] + a.stderr[-1500:]
    par = json.loads((tmp_path / "par" / "summary.json").read_text())
    assert [r["controller"] for r in par] == ["ik", "dls"]
    for a_row, b_row in zip(par, ser):
        differ = {k: (a_row[k], b_row.get(k)) for k in a_row if k not in WALL_KEYS and a_row[k] != b_row.get(k)}
        assert not differ, differ
    again = subprocess.run([*SCRIPT, *common, "--out", str(ser_dir)], capture_output=True, text=True, timeout=120)
    assert again.returncode == 0 and again.stdout.count("skipped; --force runs it again") == 2, again.stdout[-800:]
    assert json.loads((ser_dir / "summary.json").read_text()) == ser


def test_a_campaign_on_a_dask_cluster_gives_the_serial_metrics(tmp_path, serial_campaign):
    # --scheduler: the runs as tasks of a Dask LocalCluster started here (workers on this machine, this workspace);
    # the same figures as run here. An unreachable scheduler: one line, exit 2.
    from distributed import LocalCluster

    _, ser = serial_campaign
    common = [*CAMPAIGN[:3], "dls", *CAMPAIGN[4:], "--domain-base", str(_domain())]  # the serial campaign's dls run
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        a = subprocess.run([*SCRIPT, *common, "--scheduler", cluster.scheduler_address, "--out",
                            str(tmp_path / "dask")], capture_output=True, text=True, timeout=300)
    assert a.returncode == 0, a.stdout[-1500:] + a.stderr[-1500:]
    assert "done on the cluster (exit 0)" in a.stdout
    assert _stripped(json.loads((tmp_path / "dask" / "summary.json").read_text())) == _stripped(
        [r for r in ser if r["controller"] == "dls"])
    bad = subprocess.run([*SCRIPT, *common, "--scheduler", "tcp://127.0.0.1:9", "--scheduler-timeout", "1",
                          "--out", str(tmp_path / "bad")],
                         capture_output=True, text=True, timeout=120)
    lines = [ln for ln in bad.stderr.splitlines() if ln.strip()]
    assert bad.returncode == 2 and len(lines) == 1 and "--scheduler tcp://127.0.0.1:9" in lines[0], bad.stderr[-800:]


def test_a_manoeuvre_scenario_is_generated_from_the_bundled_waves_and_a_list_of_scenarios_plans_them_all(tmp_path):
    """--scenario open_sea_turn makes its bag on first use (make_bags seed 1: the bundled open sea's waves, carried
    along the turn) and reuses it; names are comma-separated; an unknown one is one line and exit code 2."""
    from usv_motion_player.base_motion import load_base_motion

    args = run_experiment.parse_args(["--scenario", "open_sea_turn,inner_bay", "--controller", "dls",
                                      "--duration", "3", "--out", str(tmp_path), "--domain-base", str(_domain())])
    runs = run_experiment.plan_runs(args)
    assert [(r.scenario, r.bag.name) for r in runs] == [("open_sea_turn", "open_sea_ss3_turn"),
                                                       ("inner_bay", "inner_bay_ss1")]
    track = load_base_motion(runs[0].bag)
    yaw = np.degrees(track.euler()[:, 2])
    assert abs(yaw[0] - 30.0) < 2.0 and track.duration >= 7.0  # its course, and the run's length plus margin
    assert np.linalg.norm(track.p[-1, :2] - track.p[0, :2]) > 6.0  # under way at 1 m/s for 8 s
    mtime = runs[0].bag.stat().st_mtime
    assert run_experiment.plan_runs(args)[0].bag.stat().st_mtime == mtime  # reused
    assert args.warmup == 1.0  # a third of a 3 s run (20 s for a run of 60 s or more)
    res = subprocess.run([*SCRIPT, "--scenario", "open_sea_tornado", "--out", str(tmp_path)], capture_output=True,
                         text=True, timeout=60)
    assert res.returncode == 2 and "open_sea_tornado" in res.stderr and "Traceback" not in res.stderr
