"""MAVSDK against the vehicle: mission_raw uploads and downloads, over a clean and over a lossy link.

    pip install mavsdk          # MAVSDK 4's native binding (its C++ library is in the wheel)
    python scripts/mavsdk_mission_check.py [--tries 10] [--items 6] [--loss 0.2 --duplicate 0.1 --reorder 0.1]

Starts ``sitl serve`` and ``flightstack run`` (lockstep, on loopback), puts the test suite's
loopback proxy between the vehicle's ground-station link and MAVSDK (each datagram, each
way, dropped, duplicated or held back and reordered with the given shares, seeded per try),
and for each try uploads a mission of ITEMS local-frame waypoints with MAVSDK's
``MissionRaw.upload_mission`` and downloads it back, as a MAVSDK user's script does. It
prints each try's result and time and, at the end, how many of the tries succeeded; exit
status 0 when all did. Not part of the tests: MAVSDK is a heavy optional dependency.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sitl.processes import free_port, stop_processes
from tests.ground_station.loopback import LossyProxy


def items(n: int, mission_raw):
    """``n`` MAV_FRAME_LOCAL_ENU waypoints 2 m apart, 3 m up (x, y in metres x 1e4, as MISSION_ITEM_INT carries)."""
    return [mission_raw.MissionItem(seq=i, frame=4, command=16, current=int(i == 0), autocontinue=1,
                                    param4=float("nan"), x=(i % 5) * 20_000, y=(i // 5) * 20_000, z=3.0,
                                    mission_type=0) for i in range(n)]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python scripts/mavsdk_mission_check.py", description=__doc__.split("\n")[0])
    parser.add_argument("--tries", type=int, default=10)
    parser.add_argument("--items", type=int, default=6)
    parser.add_argument("--loss", type=float, default=0.2)
    parser.add_argument("--duplicate", type=float, default=0.1)
    parser.add_argument("--reorder", type=float, default=0.1)
    args = parser.parse_args(argv)
    try:
        from mavsdk import ComponentType, Configuration, Mavsdk
        from mavsdk.plugins.mission_raw import mission_raw
    except ImportError:
        print("mavsdk_mission_check: pip install mavsdk first", file=sys.stderr)
        return 2

    sitl_port, mavsdk_port = free_port(), free_port()
    proxy = LossyProxy(mavsdk_port, seed=1, loss=args.loss, duplicate=args.duplicate, reorder=args.reorder)
    procs = [subprocess.Popen([sys.executable, "-m", "sitl.cli", "serve", "--port", str(sitl_port), "--start",
                               "0,0,0"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    ok = 0
    try:
        with proxy:  # the vehicle sends to the proxy's front; the proxy to MAVSDK's port and back
            procs.append(subprocess.Popen([sys.executable, "-m", "flightstack.cli", "run", "--sitl",
                                           f"127.0.0.1:{sitl_port}", "--gcs", f"udp:127.0.0.1:{proxy.port}"],
                                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
            sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
            print(f"MAVSDK {sdk.version()}; link: {args.loss:.0%} loss, {args.duplicate:.0%} duplication, "
                  f"{args.reorder:.0%} reordering each way")
            sdk.add_any_connection(f"udpin://127.0.0.1:{mavsdk_port}")
            system = sdk.first_autopilot(30.0)
            if system is None:
                print("mavsdk_mission_check: MAVSDK found no autopilot within 30 s", file=sys.stderr)
                return 1
            raw = mission_raw.MissionRaw(system)
            mission = items(args.items, mission_raw)
            for k in range(args.tries):
                t0 = time.monotonic()
                try:
                    raw.upload_mission(mission)
                    got = raw.download_mission()
                    same = [(i.seq, i.x, i.y) for i in got] == [(i.seq, i.x, i.y) for i in mission]
                    outcome = "ok" if same else "downloaded another mission"
                    ok += same
                except mission_raw.MissionRawError as exc:
                    outcome = f"failed: {exc}"
                print(f"  try {k + 1}: {outcome} ({time.monotonic() - t0:.2f} s)", flush=True)
            sdk.destroy()
    finally:
        stop_processes(procs)
    print(f"{ok} of {args.tries} uploads and downloads succeeded")
    return 0 if ok == args.tries else 1


if __name__ == "__main__":
    sys.exit(main())
