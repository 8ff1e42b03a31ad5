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
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
# The workspace's Fast DDS profile (50 ms reliability heartbeats, config/fastdds.xml says why), as run_experiment.py
# gives its nodes; set before any test makes a DDS participant.
from run_experiment import FASTDDS_PROFILE, FASTDDS_PROFILE_ENV  # noqa: E402

os.environ.setdefault(FASTDDS_PROFILE_ENV, str(FASTDDS_PROFILE))
