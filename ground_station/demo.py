"""``gcs demo``: the whole stack on loopback, as the README's first command runs it.

Starts ``sitl serve`` (the plant in lockstep, the vehicle on the ground) and ``flightstack
run`` (the vehicle, waiting for a ground station), writes the demo mission (the thesis's
spiral: take off, the 129 waypoints at 4 m/s, land at the top's foot), flies it with
``gcs fly`` (upload, arm, take off, start, progress, a .tlog), writes the figures, and
prints where everything is. Ctrl-C stops all three cleanly; every process is stopped at
the end whatever happened.

The folder it names holds: ``demo.waypoints`` (the mission), ``flight.tlog``, the three
figures (``flight_path_3d.png``, ``flight_position_error.png``, ``flight_rotor_speeds.png``),
and the logs of the two processes (``sitl.log``, ``vehicle.log``, ``truth.csv``,
``onboard.csv``).
"""

from __future__ import annotations

import subprocess
import sys
from datetime import datetime
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

from flightstack.mission.items import MissionItem, float_to_xy
from flightstack.mission.scenarios import load_scenario
from ground_station.missions import write_mission_file

DEMO_SPEED_M_S = 4.0
"""the thesis's spiral speed"""


def demo_mission() -> list[MissionItem]:
    """Take off, 4 m/s, the spiral's waypoints, land below the last one (local ENU)."""
    _, wps = load_scenario("spiral")
    enu = mavlink.MAV_FRAME_LOCAL_ENU

    def xy(v: float) -> int:
        return float_to_xy(enu, v)

    first, last = wps.positions[0], wps.positions[-1]
    items = [MissionItem(0, enu, mavlink.MAV_CMD_NAV_TAKEOFF, x=xy(first[0]), y=xy(first[1]), z=float(first[2])),
             MissionItem(1, mavlink.MAV_FRAME_MISSION, mavlink.MAV_CMD_DO_CHANGE_SPEED, param1=1.0,
                         param2=DEMO_SPEED_M_S, param3=-1.0)]
    for p in wps.positions:
        items.append(MissionItem(len(items), enu, mavlink.MAV_CMD_NAV_WAYPOINT, param4=float("nan"), x=xy(p[0]),
                                 y=xy(p[1]), z=float(p[2])))
    items.append(MissionItem(len(items), enu, mavlink.MAV_CMD_NAV_LAND, x=xy(last[0]), y=xy(last[1]), z=0.0))
    return items


def run_demo(out: Path | None = None) -> int:
    from sitl.processes import free_port, lockstep_cpu, stop_processes

    out = out if out is not None else Path(f"demo-{datetime.now().strftime('%Y%m%d-%H%M%S')}")
    out.mkdir(parents=True, exist_ok=True)
    mission = out / "demo.waypoints"
    items = demo_mission()
    write_mission_file(mission, items)
    sitl_port, gcs_port = free_port(), free_port()
    cpu = str(lockstep_cpu())  # lockstep: the two take turns, one CPU hands over fastest
    start = items[2]
    print(f"gcs demo: the thesis's spiral from the ground, through sitl, flightstack and gcs on loopback; "
          f"everything goes to {out}/", file=sys.stderr, flush=True)
    procs: list[subprocess.Popen] = []
    with open(out / "sitl.log", "w") as sitl_log, open(out / "vehicle.log", "w") as vehicle_log:
        try:
            procs.append(subprocess.Popen(
                [sys.executable, "-m", "sitl.cli", "serve", "--port", str(sitl_port), "--timeout", "60", "--cpu", cpu,
                 "--start", f"{start.x_value},{start.y_value},0", "--log", str(out / "truth.csv")],
                stdout=sitl_log, stderr=subprocess.STDOUT, start_new_session=True))
            procs.append(subprocess.Popen(
                [sys.executable, "-m", "flightstack.cli", "run", "--cpu", cpu, "--sitl", f"127.0.0.1:{sitl_port}",
                 "--gcs", f"udp:127.0.0.1:{gcs_port}", "--log", str(out / "onboard.csv")],
                stdout=vehicle_log, stderr=subprocess.STDOUT, start_new_session=True))
            from ground_station.cli import EXIT_INTERRUPTED
            from ground_station.cli import main as gcs

            status = gcs(["--link", f"udpin:127.0.0.1:{gcs_port}", "fly", str(mission), "--log",
                          str(out / "flight.tlog")])
            if status == EXIT_INTERRUPTED:  # gcs took the Ctrl-C itself
                raise KeyboardInterrupt
            if status != 0:
                print(f"gcs demo: the flight failed; see {out / 'vehicle.log'} and {out / 'sitl.log'}",
                      file=sys.stderr)
                return status
            status = gcs(["plot", str(out / "flight.tlog"), "--out", str(out / "flight")])
            gcs(["log", str(out / "flight.tlog")])
        except KeyboardInterrupt:
            print("\ngcs demo: stopped; stopping sitl and flightstack", file=sys.stderr)
            return 130
        finally:
            stop_processes(procs)
    print(f"gcs demo: done; the mission, the telemetry log, the figures and the process logs are in {out.resolve()}")
    return status
