"""player_node's parameter table is readable without ROS (the experiment's worlds and the docs load it)."""
import os
import subprocess
import sys


def test_the_parameter_table_imports_without_rclpy():
    code = "import sys, usv_motion_player.player_params; assert 'rclpy' not in sys.modules, 'rclpy imported'"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                       env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    assert r.returncode == 0, r.stderr


def test_subscriber_counts_are_integers_at_least_zero():
    from usv_motion_player.player_params import PARAMS

    for name in ("min_subscribers", "min_measured_subscribers"):
        assert PARAMS[name].problem(0) is None and PARAMS[name].problem(3) is None
        assert PARAMS[name].problem(-1) == "an integer >= 0"
        assert PARAMS[name].problem(1.5) == "an integer >= 0"


def test_vec6_fills_linear_and_angular_as_floats():
    from types import SimpleNamespace as NS

    from usv_motion_player.player_params import vec6

    m = NS(linear=NS(x=0, y=0, z=0), angular=NS(x=0, y=0, z=0))
    vec6(m, (1, 2, 3), [4, 5, 6])
    assert (m.linear.x, m.linear.y, m.linear.z, m.angular.x, m.angular.y, m.angular.z) == (1.0, 2.0, 3.0, 4.0, 5.0, 6.0)
    assert all(type(v) is float for v in (m.linear.x, m.angular.z))
