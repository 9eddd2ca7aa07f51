"""Mission upload time over loopback UDP: 10, 100 and 500 items, with 0 % and 20 % of the datagrams impaired.

    python -m benchmarks.missions [--json] [--timeout S]

The vehicle end is the vehicle's MissionServer in a UDP loop ticking every 2 ms (as the
vehicle's loop would hand it messages), the ground end the ground station's MissionClient,
both with the spec's 5 retries and (default) its 1.5 s timeout. With loss, a loopback proxy
between them drops, duplicates or reorders 20 % of the datagrams each way (seeded); every
loss costs one timeout, so the time is mostly timeouts. Each upload is checked: the
vehicle holds exactly the items sent. The structural checks run, the planner does not
(planning a real mission is the vehicle's, measured in ``benchmarks.run``).
"""

from __future__ import annotations

import argparse
import json
import time

from pymavlink.dialects.v20 import common as mavlink

from flightstack.mission.items import MissionItem
from flightstack.mission.protocol import MissionServer
from ground_station.mission_client import MissionClient, mavlink2_connection
from tests.ground_station.loopback import LossyProxy, VehicleLoop


def items(n: int) -> list[MissionItem]:
    """A zig-zag of ``n`` local-ENU waypoints, 1 m apart, 2..3 m up."""
    return [MissionItem(i, mavlink.MAV_FRAME_LOCAL_ENU, mavlink.MAV_CMD_NAV_WAYPOINT, x=(i % 10) * 10_000,
                        y=(i // 10) * 10_000, z=2.0 + (i % 2)) for i in range(n)]


def upload_s(n: int, loss: float, timeout_s: float, seed: int = 7) -> float:
    server = MissionServer(1, 1, timeout_s=timeout_s, retries=5)
    mission = items(n)
    with VehicleLoop(server) as vehicle:
        proxy = LossyProxy(vehicle.port, rate=loss, seed=seed) if loss > 0 else None
        try:
            if proxy is not None:
                proxy.__enter__()
            conn = mavlink2_connection(f"udpout:127.0.0.1:{(proxy or vehicle).port}", source_system=255)
            try:
                client = MissionClient(conn, 1, 1, timeout_s=timeout_s, retries=5)
                t0 = time.perf_counter()
                client.upload(mission)
                elapsed = time.perf_counter() - t0
            finally:
                conn.close()
        finally:
            if proxy is not None:
                proxy.__exit__(None, None, None)
        with vehicle.lock:
            if server.mission != tuple(mission):
                raise AssertionError(f"the vehicle holds another mission after uploading {n} items")
    return elapsed


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.missions", description=__doc__.split("\n")[0])
    parser.add_argument("--timeout", type=float, default=1.5, metavar="S", help="protocol timeout (spec: 1.5 s)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    rows = {f"{n} items, {round(loss * 100)} % impaired": upload_s(n, loss, args.timeout)
            for loss in (0.0, 0.2) for n in (10, 100, 500)}
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    print(f"Mission upload over loopback UDP (timeout {args.timeout:g} s, 5 retries)")
    for name, seconds in rows.items():
        print(f"  {name:<26} {seconds:8.3f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
