"""Who imports whom: the arrows point down, experiment -> nodes -> cores -> model (docs/design.md §Packages).

Read from the sources (every import, also those inside functions), so a lazy import cannot hide an arrow.
"""
import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = sorted(p.name for p in (ROOT / "src").iterdir() if (p / "package.xml").is_file())
# The modules that do ROS: the nodes, their message building, the recorder, the node plumbing. Everything else in a
# package is a core: numpy, Pinocchio, OSQP, at most rclpy's message codec (rclpy.serialization) for bag files.
ROS_MODULES = {"node_utils.py", "recorder.py", "viz_publisher.py", "messages.py", "intake.py"}


def _imports(path: Path) -> set[str]:
    mods = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            mods |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            mods.add(node.module)
    return mods


def _modules(pkg: str):
    return sorted((ROOT / "src" / pkg / pkg).glob("*.py"))


def test_the_workspace_has_the_packages_the_readme_maps():
    assert PACKAGES == ["arm_mpc_controller", "gen3_sim", "uncertainty_observer", "usv_arm_common",
                        "usv_motion_player"]


@pytest.mark.parametrize("pkg", PACKAGES)
def test_no_package_but_the_simulator_imports_the_simulator_and_none_imports_the_experiment(pkg):
    for f in _modules(pkg):
        tops = {m.split(".")[0] for m in _imports(f)}
        assert "experiment" not in tops and "run_experiment" not in tops, f
        if pkg != "gen3_sim":
            assert "gen3_sim" not in tops, f


def test_the_shared_package_imports_no_other_package_of_the_workspace():
    for f in _modules("usv_arm_common"):
        tops = {m.split(".")[0] for m in _imports(f)}
        assert not tops & (set(PACKAGES) - {"usv_arm_common"}), f


@pytest.mark.parametrize("pkg", PACKAGES)
def test_cores_do_no_ros(pkg):
    for f in _modules(pkg):
        if f.name.endswith("_node.py") or f.name in ROS_MODULES:
            continue
        ros = {m for m in _imports(f) if m.split(".")[0] == "rclpy" and m != "rclpy.serialization"}
        assert not ros, f"{f.relative_to(ROOT)} imports {sorted(ros)}: ROS belongs in a node module"


@pytest.mark.parametrize("pkg", PACKAGES)
def test_package_xml_lists_what_the_code_imports(pkg):
    # Every ROS package and every third-party library a package's code imports is a dependency in its package.xml.
    xml = (ROOT / "src" / pkg / "package.xml").read_text()
    keys = {"numpy": "python3-numpy", "scipy": "python3-scipy", "yaml": "python3-yaml", "pinocchio": "pinocchio",
            "osqp": "python3-osqp", "mcap": "python3-mcap", "mcap_ros2": "python3-mcap-ros2-support",
            "matplotlib": "python3-matplotlib", "pymap3d": "python3-pymap3d", "filterpy": "python3-filterpy",
            "ament_index_python": "ament_index_python"}
    for f in _modules(pkg):
        for m in _imports(f):
            top = m.split(".")[0]
            ros = top.endswith("_msgs") or top in PACKAGES or top in ("rclpy", "builtin_interfaces", "rcl_interfaces")
            need = top if ros else keys.get(top)
            if need is None or need == pkg:
                continue
            assert f"<exec_depend>{need}</exec_depend>" in xml, f"{f.relative_to(ROOT)} imports {m}: " \
                f"add <exec_depend>{need}</exec_depend> to src/{pkg}/package.xml"
