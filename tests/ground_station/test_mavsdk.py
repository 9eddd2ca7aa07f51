"""MAVSDK from PyPI (in the test extra, its C++ library in the wheel) flies the vehicle the way MAVSDK's examples fly
PX4, through real processes on loopback: ``scripts/mavsdk_flight_check.py``, every one of its steps."""

import subprocess
import sys
from pathlib import Path

import mavsdk  # noqa: F401 - the test extra installs it: an import error here is a broken install, not a skip
import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.exclusive  # MAVSDK's timeouts are on the wall clock, and so is the plan's wait for the upload's ACK
@pytest.mark.timeout(480)
def test_mavsdk_reads_modes_and_parameters_flies_a_mission_holds_and_returns_home():
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "mavsdk_flight_check.py")], capture_output=True,
                          text=True, timeout=450, check=False)
    steps = [line.strip() for line in proc.stdout.splitlines() if line.strip().startswith(("PASS", "FAIL"))]
    assert proc.returncode == 0, "\n".join(steps) + "\n" + proc.stderr[-2000:]
    assert len(steps) == 14 and all(s.startswith("PASS") for s in steps), steps
