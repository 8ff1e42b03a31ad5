"""Every node executable sits where `ros2 run <pkg> <exe>` looks (install/<pkg>/lib/<pkg>/<exe>) and starts."""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
import run_experiment  # noqa: E402  (the one place that knows the install layout and its environment)

EXECUTABLES = [
    ("gen3_sim", "sim_node"),
    ("usv_motion_player", "player_node"),
    ("usv_motion_player", "usv_state_estimator"),
    ("uncertainty_observer", "observer_node"),
    ("arm_mpc_controller", "mpc_node"),
    ("arm_mpc_controller", "ik_node"),
    ("arm_mpc_controller", "dls_node"),
]
TOOLS = [("usv_motion_player", "make_bags"), ("usv_motion_player", "import_csv")]

# serial: signals sent at chosen moments of a start-up (pytest.ini)
pytestmark = [pytest.mark.integration, pytest.mark.serial]


@pytest.fixture(scope="module")
def env():
    return run_experiment.workspace_env(domain_id=int(os.environ["ROS_DOMAIN_ID"]))


@pytest.mark.parametrize("pkg,exe", EXECUTABLES + TOOLS)
def test_installed_where_ros2_run_looks(pkg, exe):
    path = ROOT / "install" / pkg / "lib" / pkg / exe
    assert path.is_file(), f"{path} missing: ros2 run {pkg} {exe} would not find it"
    assert os.access(path, os.X_OK)


def _node_args(pkg, exe):
    """The installed executable with what it needs to start on its defaults (the player: a bag)."""
    args = [str(ROOT / "install" / pkg / "lib" / pkg / exe), "--ros-args"]
    if exe == "player_node":
        args += ["-p", f"bag_path:={ROOT / 'bags' / 'inner_bay_ss1'}"]
    return args


def _signal_after(args, env, delay, sig, timeout):
    """Start the node, send it ``sig`` after ``delay`` s, and return (its exit code, its output); never leaves it."""
    proc = subprocess.Popen(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        time.sleep(delay)
        proc.send_signal(sig)
        out, _ = proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return proc.returncode, out.decode(errors="replace")


def test_every_node_starts_and_stops_on_sigint(env):
    """Each node comes up (runs with its default parameters, logging no error) and exits 0 on Ctrl-C. All at
    once: the waits overlap. A node is up once run_node says it spins ("built; spinning", at debug level, which is
    asked for here for the node's own logger)."""
    import select

    procs = {}
    try:
        for pkg, exe in EXECUTABLES:
            args = _node_args(pkg, exe) + ["--log-level", f"{exe}:=debug"]  # each node is named as its executable
            procs[exe] = subprocess.Popen(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        out = {exe: b"" for exe in procs}
        up = set()
        deadline = time.monotonic() + 60
        while len(up) < len(procs) and time.monotonic() < deadline:
            streams = {p.stdout: exe for exe, p in procs.items() if exe not in up}
            ready, _, _ = select.select(list(streams), [], [], 0.2)
            for st in ready:
                exe = streams[st]
                chunk = os.read(st.fileno(), 65536)
                out[exe] += chunk
                if b"spinning" in out[exe] or not chunk:
                    up.add(exe)
        for exe, p in procs.items():
            assert exe in up and p.poll() is None, f"{exe} not up or exited early: {out[exe][-600:]!r}"
        time.sleep(0.5)  # up and running for a while
        for p in procs.values():
            p.send_signal(signal.SIGINT)
        for exe, p in procs.items():
            rest, _ = p.communicate(timeout=20)
            text = (out[exe] + rest).decode(errors="replace")
            assert p.returncode == 0, f"{exe} exit {p.returncode}: {text[-600:]}"
            assert "Traceback" not in text, text[-1200:]
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
                p.wait()


@pytest.mark.parametrize("pkg,exe", TOOLS)
def test_tools_answer_help(pkg, exe, env):
    path = ROOT / "install" / pkg / "lib" / pkg / exe
    res = subprocess.run([str(path), "--help"], env=env, capture_output=True, text=True, timeout=60)
    assert res.returncode == 0 and "usage" in res.stdout.lower()


def test_the_fastdds_profile_loads_without_parser_errors():
    # A profile Fast DDS cannot parse is reported on stderr and then ignored: the heartbeats would silently be 3 s.
    env = dict(os.environ, **{run_experiment.FASTDDS_PROFILE_ENV: str(run_experiment.FASTDDS_PROFILE)})
    code = ("import rclpy; from std_msgs.msg import Empty; rclpy.init(); n = rclpy.create_node('profile_check'); "
            "n.create_publisher(Empty, '/profile_check', 10); n.destroy_node(); rclpy.shutdown()")
    p = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60)
    out = p.stdout + p.stderr  # Fast DDS logs to stdout
    assert p.returncode == 0 and "XMLPARSER" not in out and "Error" not in out, out[-1500:]


@pytest.mark.parametrize("pkg,exe,sig,delays", [("gen3_sim", "sim_node", signal.SIGINT, (0.3,)),
                                                ("arm_mpc_controller", "mpc_node", signal.SIGINT, (0.3, 1.0)),
                                                ("arm_mpc_controller", "mpc_node", signal.SIGTERM, (0.6,)),
                                                ("uncertainty_observer", "observer_node", signal.SIGINT, (0.3,)),
                                                ("usv_motion_player", "usv_state_estimator", signal.SIGINT, (0.3,)),
                                                ("usv_motion_player", "player_node", signal.SIGINT, (0.3,))])
def test_a_signal_at_any_moment_of_start_up_stops_the_node_in_one_line(pkg, exe, sig, delays, env):
    """A signal while the node imports Pinocchio, OSQP and rclpy or builds itself (0.3-1.5 s after the process
    started here) raised KeyboardInterrupt inside an import (a traceback, exit -2) or a C++ extension (an abort);
    now it is noted and acted on. The running node's own stop is test_node_starts_and_stops_on_sigint."""
    args = _node_args(pkg, exe)
    for delay in delays:
        code, text = _signal_after(args, env, delay, sig, 20)
        assert code in (0, 130), f"{exe} after {delay} s: exit {code}: {text[-800:]}"
        for bad in ("Traceback", "terminate called", "Aborted", "core dumped"):
            assert bad not in text, f"{exe} after {delay} s: {text[-1200:]}"
