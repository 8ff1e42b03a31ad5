"""usv_state_estimator's parameter table is readable without ROS (the experiment's worlds load it)."""
import os
import subprocess
import sys


def test_the_parameter_table_imports_without_rclpy():
    code = "import sys, usv_motion_player.estimator_params; assert 'rclpy' not in sys.modules, 'rclpy imported'"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                       env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    assert r.returncode == 0, r.stderr
