"""MAVProxy against the vehicle: upload a mission (`wp load`), list it back (`wp list`) and arm (`arm throttle`).

    pip install MAVProxy        # heavy (it pulls opencv and vtk): not part of the test extras
    python scripts/mavproxy_check.py

Starts `sitl serve` and `flightstack run` (its ground-station link on a free loopback
port), runs `mavproxy.py --master=udpin:127.0.0.1:PORT` headless with the three commands
on its standard input, and checks what MAVProxy printed: the mission accepted, listed back
with as many items, and the arming acknowledged. Exit status 0 when all three held.

The mission is in MAV_FRAME_GLOBAL_RELATIVE_ALT about the vehicle's origin: MAVProxy
(pymavlink's mavwp) scales every MISSION_ITEM_INT x and y by 1e7, also in local frames,
where MAVLink says metres * 1e4, so a local-frame file would reach the vehicle 1000 times
too far away (the vehicle refuses it, naming the distance).
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from flightstack.config import LoopSettings
from flightstack.mission.geodesy import enu_to_geodetic
from sitl.processes import free_port, stop_processes

SQUARE_ENU = [(22, 0, 0, 2.5), (16, 0, 0, 2.5), (16, 4, 0, 2.5), (16, 4, 4, 3.0), (21, 4, 4, 0.0)]


def mission_file(path: Path) -> int:
    origin = LoopSettings().origin_lla
    lines = ["QGC WPL 110"]
    for seq, (cmd, x, y, z) in enumerate(SQUARE_ENU):
        lat, lon, _ = enu_to_geodetic([x, y, 0.0], origin)
        lines.append(f"{seq}\t0\t3\t{cmd}\t0\t0\t0\tnan\t{lat:.9f}\t{lon:.9f}\t{z}\t1")
    path.write_text("\n".join(lines) + "\n")
    return len(SQUARE_ENU)


def main() -> int:
    mavproxy = shutil.which("mavproxy.py") or shutil.which("mavproxy.py", path=str(Path(sys.executable).parent))
    if mavproxy is None:
        print("mavproxy_check: mavproxy.py is not installed (pip install MAVProxy)", file=sys.stderr)
        return 2
    sitl_port, gcs_port = free_port(), free_port()
    with tempfile.TemporaryDirectory() as tmp:
        wp = Path(tmp) / "square.waypoints"
        n = mission_file(wp)
        procs = [subprocess.Popen([sys.executable, "-m", "sitl.cli", "serve", "--port", str(sitl_port), "--start",
                                   "0,0,0", "--timeout", "60"], stderr=subprocess.DEVNULL),
                 subprocess.Popen([sys.executable, "-m", "flightstack.cli", "run", "--sitl", f"127.0.0.1:{sitl_port}",
                                   "--gcs", f"udp:127.0.0.1:{gcs_port}"], stderr=subprocess.DEVNULL,
                                  stdout=subprocess.DEVNULL)]
        try:
            procs.append(proxy := subprocess.Popen([mavproxy, f"--master=udpin:127.0.0.1:{gcs_port}", "--nowait",
                                      f"--state-basedir={tmp}"], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True, cwd=tmp))
            for command, wait_s in ((None, 5), (f"wp load {wp}", 6), ("wp list", 5), ("arm throttle", 4),
                                    ("exit", 0)):
                if command:
                    proxy.stdin.write(command + "\n")
                    proxy.stdin.flush()
                time.sleep(wait_s)
            out, _ = proxy.communicate(timeout=30)
        finally:
            stop_processes(procs)
    checks = {f"wp load: {n} items accepted": f"Loaded {n} waypoints" in out
              and "MISSION_ACK: TYPE_MISSION: ACCEPTED" in out,
              f"wp list: {n} items listed back": f"Requesting {n} waypoints" in out,
              "arm throttle: ACCEPTED": "COMPONENT_ARM_DISARM: ACCEPTED" in out}
    for what, ok in checks.items():
        print(f"  {'ok  ' if ok else 'FAIL'} {what}")
    if not all(checks.values()):
        print(out[-3000:])
    return 0 if all(checks.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
