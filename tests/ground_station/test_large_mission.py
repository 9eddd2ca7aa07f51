"""A mission shaped like a user's survey, 1000 items, uploaded to a hovering vehicle in lockstep: the loop never
waits on planning it (real processes on loopback, the sitl's answer timeout at its default)."""

import json
import math
import subprocess
import sys

import pytest
from pymavlink.dialects.v20 import common as mavlink

from flightstack.mission.items import MissionItem, float_to_xy
from sitl.processes import free_port, stop_processes

ENU = mavlink.MAV_FRAME_LOCAL_ENU


def survey(rows: int, cols: int, spacing_m: float = 2.0) -> list[MissionItem]:
    """A lawnmower: rows along x, flown back and forth, ``spacing_m`` apart, 3 m up."""
    points = [(spacing_m * (c if r % 2 == 0 else cols - 1 - c), spacing_m * r) for r in range(rows) for c in range(cols)]
    return [MissionItem(i, ENU, mavlink.MAV_CMD_NAV_WAYPOINT, param4=math.nan, x=float_to_xy(ENU, x),
                        y=float_to_xy(ENU, y), z=3.0) for i, (x, y) in enumerate(points)]


@pytest.mark.exclusive  # the largest tick time of the loop
@pytest.mark.timeout(240)
def test_a_1000_item_survey_uploaded_in_a_hover_is_planned_off_the_loop(tmp_path):
    """The slowest planner, the spline, takes tens of seconds for it (``python -m benchmarks.planning --missions``):
    a tick that held the plan would last that long. ``python -m benchmarks.upload_ticks`` prints the tick times."""
    from benchmarks.upload_ticks import hover_and_upload

    run = hover_and_upload(survey(20, 50), "spline", tmp_path / "onboard.csv")
    assert run.sitl_up and run.mode_after == "hold"  # the sitl never missed an answer; the vehicle hovers on
    assert run.upload_s < 5.0  # accepted at the verdict wait, not after the plan
    assert len(run.compute_us) > 1500 and run.compute_us.max() < 100e3  # no tick held the plan


def waypoints_file(path, items: list[MissionItem]) -> None:
    from flightstack.mission.files import write_mission_file

    write_mission_file(path, items)


@pytest.mark.timeout(300)
def test_a_survey_flies_end_to_end_with_autostart_in_about_its_straight_leg_time(tmp_path):
    """6 rows of 10 waypoints 2 m apart: what a survey user flies, from the ground, planned with legs (the default)."""
    from sitl.processes import fly_both

    path = tmp_path / "survey.waypoints"
    grid = survey(6, 10)
    waypoints_file(path, grid)
    done = fly_both(["--mission", str(path)], ["--mission", str(path), "--autostart", "--speed", "3", "--json"],
                    timeout_s=240)
    assert done.vehicle_code == 0, done.vehicle_err[-2000:]
    summary = json.loads(done.vehicle_out)
    assert summary["reason"] == "landed and disarmed" and summary["planner"] == "legs"
    assert summary["rmse_m"] < 0.05
    straight_m = 6 * 18 + 5 * 2  # six rows of 18 m and five steps of 2 m between them
    events = {e["event"].split(":")[0]: e["time_s"] for e in summary["events"]}
    flown_s = events["mission done"] - events["start mission"]
    # at 3 m/s at most, the corners cut by at most their 0.3 m radius, the 10 turns at the row ends slowed:
    # within 1.5x of straight length / speed
    assert 0.95 * straight_m / 3.0 < flown_s < 1.5 * straight_m / 3.0


@pytest.mark.timeout(300)
def test_gcs_flies_a_survey_mission_with_takeoff_speed_and_land(tmp_path):
    enu = mavlink.MAV_FRAME_LOCAL_ENU
    grid = survey(4, 10)
    items = [MissionItem(0, enu, mavlink.MAV_CMD_NAV_TAKEOFF, z=3.0),
             MissionItem(1, mavlink.MAV_FRAME_MISSION, mavlink.MAV_CMD_DO_CHANGE_SPEED, param1=1.0, param2=3.0,
                         param3=-1.0)]
    items += [MissionItem(len(items) + i, enu, it.command, param4=math.nan, x=it.x, y=it.y, z=it.z)
              for i, it in enumerate(grid)]
    items.append(MissionItem(len(items), enu, mavlink.MAV_CMD_NAV_LAND, x=grid[-1].x, y=grid[-1].y, z=0.0))
    path = tmp_path / "survey.waypoints"
    waypoints_file(path, items)
    sitl_port, gcs_port = free_port(), free_port()
    procs = [subprocess.Popen([sys.executable, "-m", "sitl.cli", "serve", "--port", str(sitl_port), "--start", "0,0,0"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        procs.append(subprocess.Popen([sys.executable, "-m", "flightstack.cli", "run", "--sitl",
                                       f"127.0.0.1:{sitl_port}", "--gcs", f"udp:127.0.0.1:{gcs_port}"],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        fly = subprocess.run([sys.executable, "-m", "ground_station.cli", "--link", f"udpin:127.0.0.1:{gcs_port}",
                              "fly", str(path), "--log", str(tmp_path / "survey.tlog")],
                             capture_output=True, text=True, timeout=240, check=False)
    finally:
        stop_processes(procs)
    assert fly.returncode == 0, fly.stderr[-2000:]
    assert "mission complete, landed and disarmed" in fly.stdout
