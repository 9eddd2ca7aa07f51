"""A mission shaped like a user's survey, 1000 items, uploaded to a hovering vehicle in lockstep: the loop never
waits on planning it (real processes on loopback, the sitl's answer timeout at its default)."""

import math
import subprocess
import sys
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from flightstack.mission.items import MissionItem, float_to_xy
from ground_station.client import Session
from ground_station.mission_client import MissionClient
from sitl.processes import free_port, stop_processes

ENU = mavlink.MAV_FRAME_LOCAL_ENU


def survey(rows: int, cols: int, spacing_m: float = 2.0) -> list[MissionItem]:
    """A lawnmower: rows along x, flown back and forth, ``spacing_m`` apart, 3 m up."""
    points = [(spacing_m * (c if r % 2 == 0 else cols - 1 - c), spacing_m * r) for r in range(rows) for c in range(cols)]
    return [MissionItem(i, ENU, mavlink.MAV_CMD_NAV_WAYPOINT, param4=math.nan, x=float_to_xy(ENU, x),
                        y=float_to_xy(ENU, y), z=3.0) for i, (x, y) in enumerate(points)]


@pytest.mark.timeout(240)
def test_a_1000_item_survey_uploaded_in_a_hover_is_planned_off_the_loop(tmp_path):
    sitl_port, gcs_port, log = free_port(), free_port(), tmp_path / "onboard.csv"
    procs = [subprocess.Popen([sys.executable, "-m", "sitl.cli", "serve", "--port", str(sitl_port), "--start", "0,0,0"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)]
    try:
        procs.append(subprocess.Popen(
            [sys.executable, "-m", "flightstack.cli", "run", "--sitl", f"127.0.0.1:{sitl_port}", "--gcs",
             f"udp:127.0.0.1:{gcs_port}", "--planner", "spline", "--log", str(log)],  # the slowest planner
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        with Session(f"udpin:127.0.0.1:{gcs_port}", timeout_s=60) as s:
            s.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
            s.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, 2.0)
            deadline = time.monotonic() + 60
            while s.mode != "hold":
                assert time.monotonic() < deadline, "no hover"
                s.pump(0.2)
            t0 = time.monotonic()
            MissionClient(s.conn, s.target_system, s.target_component).upload(survey(20, 50))
            upload_s = time.monotonic() - t0
            s.pump(5.0)  # the vehicle hovers on while the spline through 1000 points is planned
            assert s.mode == "hold"
        assert procs[0].poll() is None, procs[0].communicate()[1]  # the sitl never missed an answer
    finally:
        stop_processes(procs)
    compute_us = np.genfromtxt(log, delimiter=",", names=True, dtype=None, encoding=None)["compute_us"]
    assert upload_s < 5.0  # accepted at the verdict wait, not after the plan
    assert len(compute_us) > 1500 and compute_us.max() < 100e3  # no tick held a plan (which takes seconds here)
