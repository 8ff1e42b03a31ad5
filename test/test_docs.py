"""The documentation that is generated from code is current."""
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_parameter_tables_are_current():
    res = subprocess.run([sys.executable, str(ROOT / "docs" / "generate_parameters.py"), "--check"],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
