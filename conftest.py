"""Shared pytest set-up: the packages' sources on sys.path and an isolated ROS 2 domain per test run."""
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent
for pkg in sorted((ROOT / "src").iterdir()):
    if (pkg / "package.xml").is_file():
        sys.path.insert(0, str(pkg))

# DDS: a test run must not hear other processes. `make test` picks a domain per run; a bare `pytest` gets one too.
os.environ.setdefault("ROS_DOMAIN_ID", str(os.getpid() % 200 + 1))
# Under pytest-xdist (`make test`) each worker gets a range of domains of its own, 220/workers apart: a test
# uses its domain plus offsets of at most about 60 (a campaign's runs, the fault scenarios, the benches), so up to
# three workers never share one.
_worker = os.environ.get("PYTEST_XDIST_WORKER", "")
if _worker.startswith("gw") and _worker[2:].isdigit():
    _spacing = 220 // max(1, int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "2")))
    os.environ["ROS_DOMAIN_ID"] = str((int(os.environ["ROS_DOMAIN_ID"]) - 1 + _spacing * int(_worker[2:])) % 220 + 1)
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
# The workspace's Fast DDS profile (50 ms reliability heartbeats, config/fastdds.xml says why), as run_experiment.py
# gives its nodes; set before any test makes a DDS participant.
from run_experiment import FASTDDS_PROFILE, FASTDDS_PROFILE_ENV  # noqa: E402

os.environ.setdefault(FASTDDS_PROFILE_ENV, str(FASTDDS_PROFILE))
