"""MAVSDK flies the vehicle the way MAVSDK's own examples fly PX4: parameters, a mission, hold, return to launch.

    pip install mavsdk          # MAVSDK 4's native binding (its C++ library is in the wheel)
    python scripts/mavsdk_flight_check.py

Starts ``sitl serve`` and ``flightstack run`` (lockstep, on loopback, the vehicle on the ground)
and drives the vehicle with MAVSDK alone, step by step as a MAVSDK user's script does
(``examples/mission.py``, ``takeoff_and_land.py``, ``params.py``): connect on a UDP port, read the
flight mode and home before arming, read an integer and a float parameter and write one of
each, upload a 4-waypoint mission with the mission plugin, arm, start it, wait for MISSION,
``hold()`` and check that it holds (the mission does not restart), ``return_to_launch()`` and
wait until it has landed at home and disarmed. Each step prints PASS or FAIL with what MAVSDK
saw; the exit status is 0 when all passed; the two programs' logs are left in a folder it names. MAVSDK's ``health_all_ok`` is printed, not counted:
the simulation has no GPS receiver and no magnetometer yet, which MAVSDK's health needs.
Not part of the tests: MAVSDK is a heavy optional dependency.
"""

from __future__ import annotations

import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sitl.processes import free_port, stop_processes

EARTH_M_PER_DEG = 111_195.0


def wait(what: str, done, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if done():
            return True
        time.sleep(0.1)
    print(f"    (no {what} within {timeout_s:g} s)")
    return False


def main() -> int:
    try:
        from mavsdk import ComponentType, Configuration, Mavsdk
        from mavsdk.plugins.action import action
        from mavsdk.plugins.mission import mission
        from mavsdk.plugins.param import param
        from mavsdk.plugins.telemetry import telemetry
    except ImportError:
        print("mavsdk_flight_check: pip install mavsdk first", file=sys.stderr)
        return 2

    results: list[tuple[str, bool, str]] = []

    def step(name: str, ok: bool, seen: str = "") -> bool:
        results.append((name, ok, seen))
        print(f"  {'PASS' if ok else 'FAIL'}  {name}{f': {seen}' if seen else ''}", flush=True)
        return ok

    sitl_port, gcs_port = free_port(), free_port()
    logs = Path(tempfile.mkdtemp(prefix="mavsdk-flight-check-"))
    with open(logs / "sitl.log", "w") as sitl_log, open(logs / "vehicle.log", "w") as vehicle_log:
        procs = [subprocess.Popen([sys.executable, "-m", "sitl.cli", "serve", "--port", str(sitl_port), "--start",
                                   "0,0,0"], stdout=sitl_log, stderr=sitl_log)]
        try:
            procs.append(subprocess.Popen([sys.executable, "-m", "flightstack.cli", "run", "--sitl",
                                           f"127.0.0.1:{sitl_port}", "--gcs", f"udp:127.0.0.1:{gcs_port}"],
                                          stdout=vehicle_log, stderr=vehicle_log))
            sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
            print(f"MAVSDK {sdk.version()}")
            sdk.add_any_connection(f"udpin://127.0.0.1:{gcs_port}")
            system = sdk.first_autopilot(60.0)
            if not step("an autopilot is found", system is not None):
                return 1
            tel, act, mis, par = (telemetry.Telemetry(system), action.Action(system), mission.Mission(system),
                                  param.Param(system))
            wait("flight mode", lambda: tel.flight_mode() != telemetry.FlightMode.UNKNOWN, 10.0)
            step("flight mode before arming is READY", tel.flight_mode() == telemetry.FlightMode.READY,
                 tel.flight_mode().name)
            wait("home", lambda: math.isfinite(tel.home().latitude_deg) and tel.home().latitude_deg != 0.0, 10.0)
            home = tel.home()
            step("home is known before arming", math.isfinite(home.latitude_deg) and home.latitude_deg != 0.0,
                 f"{home.latitude_deg:.7f}, {home.longitude_deg:.7f}")
            print(f"    health_all_ok: {tel.health_all_ok()} (not counted: {tel.health()})")

            controller = par.get_param_int("LOOP_CONTROLLER")
            step("integer parameter read", controller == 0, f"LOOP_CONTROLLER = {controller}")
            land = par.get_param_float("FLT_LAND_M_S")
            step("float parameter read", abs(land - 0.4) < 1e-6, f"FLT_LAND_M_S = {land:g}")
            try:
                par.set_param_int("FS_GCS_ACTION", 2)
                written = par.get_param_int("FS_GCS_ACTION")
                par.set_param_int("FS_GCS_ACTION", 1)
                step("integer parameter written", written == 2, f"FS_GCS_ACTION = {written}")
            except param.ParamError as exc:
                step("integer parameter written", False, str(exc))
            try:
                par.set_param_float("FLT_LAND_M_S", 0.5)
                written = par.get_param_float("FLT_LAND_M_S")
                par.set_param_float("FLT_LAND_M_S", 0.4)
                step("float parameter written", abs(written - 0.5) < 1e-6, f"FLT_LAND_M_S = {written:g}")
            except param.ParamError as exc:
                step("float parameter written", False, str(exc))

            lat0, lon0 = home.latitude_deg, home.longitude_deg
            east = 1.0 / (EARTH_M_PER_DEG * math.cos(math.radians(lat0)))
            square = [(0.0, 0.0), (8.0, 0.0), (8.0, 8.0), (0.0, 8.0)]  # (north, east) [m] about home
            items = [mission.MissionItem(latitude_deg=lat0 + n / EARTH_M_PER_DEG, longitude_deg=lon0 + e * east,
                                         relative_altitude_m=3.0, speed_m_s=2.0, is_fly_through=True,
                                         acceptance_radius_m=0.5)
                     for n, e in square]
            try:
                mis.upload_mission(mission.MissionPlan(items))
                step("mission uploaded with the mission plugin", True, f"{len(items)} waypoints")
            except mission.MissionError as exc:
                step("mission uploaded with the mission plugin", False, str(exc))
                return 1
            try:
                act.arm()
                step("armed", True)
                mis.start_mission()
                step("mission started", True)
            except (action.ActionError, mission.MissionError) as exc:
                step("armed and mission started", False, str(exc))
                return 1
            step("flight mode reads MISSION",
                 wait("MISSION", lambda: tel.flight_mode() == telemetry.FlightMode.MISSION, 60.0),
                 tel.flight_mode().name)
            wait("item 2", lambda: mis.mission_progress().current >= 2, 120.0)
            progress = mis.mission_progress()
            act.hold()
            held = wait("HOLD", lambda: tel.flight_mode() == telemetry.FlightMode.HOLD, 10.0)
            time.sleep(2.0)
            again = mis.mission_progress()
            step("hold() holds and does not restart the mission",
                 held and tel.flight_mode() == telemetry.FlightMode.HOLD and again.current >= progress.current,
                 f"{tel.flight_mode().name}, item {progress.current} -> {again.current}")
            act.return_to_launch()
            step("flight mode reads RETURN_TO_LAUNCH",
                 wait("RETURN_TO_LAUNCH", lambda: tel.flight_mode() == telemetry.FlightMode.RETURN_TO_LAUNCH, 10.0),
                 tel.flight_mode().name)
            landed = wait("landing", lambda: not tel.armed(), 180.0)
            where = tel.position()
            off_m = math.hypot((where.latitude_deg - lat0) * EARTH_M_PER_DEG,
                               (where.longitude_deg - lon0) / east)
            step("came home, landed and disarmed", landed and off_m < 1.0, f"{off_m:.2f} m from home, "
                 f"armed {tel.armed()}")
            sdk.destroy()
        finally:
            stop_processes(procs)
    passed = sum(ok for _, ok, _ in results)
    print(f"{passed} of {len(results)} steps passed; the logs of sitl serve and flightstack run are in {logs}")
    return 0 if passed == len(results) else 1


if __name__ == "__main__":
    sys.exit(main())
