"""MAVProxy against the vehicle: a mission, the parameters, arming and the modes, as a MAVProxy user does it.

    pip install MAVProxy        # heavy (it pulls opencv and vtk): not part of the test extras
    python scripts/mavproxy_check.py

Starts `sitl serve` and `flightstack run` (its ground-station link on a free loopback
port), runs `mavproxy.py --master=udpin:127.0.0.1:PORT` headless and types, one at a time, what
a user types: `wp load`, `wp list`, `param fetch`, `param show`, `param set`, `arm throttle`,
the modes (DO_SET_MODE by `long`, see below), `pause` and `resume`; each step waits for what MAVProxy prints
when the vehicle answered (the mission accepted, the list complete, an INT32 read as an integer, the
mode in the next HEARTBEAT as pymavlink decodes PX4's custom_mode, the landing). PASS or FAIL per
step; exit status 0 when all held. MAVProxy shows the disarmed vehicle's AUTO_READY as "UNKNOWN":
pymavlink's PX4 decoder has no name for it (PX4 itself reads the same).

The mission is in MAV_FRAME_GLOBAL_RELATIVE_ALT about the vehicle's origin: MAVProxy
(pymavlink's mavwp) scales every MISSION_ITEM_INT x and y by 1e7, also in local frames,
where MAVLink says metres * 1e4, so a local-frame file would reach the vehicle 1000 times
too far away (the vehicle refuses it, naming the distance).
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from flightstack.config import LoopSettings
from flightstack.mission.geodesy import enu_to_geodetic
from sitl.processes import free_port, stop_processes


def shows(mode: str) -> str:
    """What MAVProxy prints once the HEARTBEAT shows ``mode``: its prompt becomes ``MODE>`` at once, while its
    "Mode MODE" line can come seconds later (it came after the third of four waypoints in one run)."""
    return rf"(?m)^{mode}>|Mode {mode}$"


TAKEOFF, MISSION, RTL = 2, 4, 5
"""PX4's AUTO sub modes (px4_custom_mode.h), as flightstack/link/modes.py announces them"""
SQUARE_ENU = [(22, 0, 0, 2.5), (16, 0, 0, 2.5), (16, 12, 0, 2.5), (16, 12, 12, 3.0), (21, 12, 12, 0.0)]
"""(command, east, north, up): long enough legs that the pause and the resume each last several of the 1 Hz
HEARTBEATs MAVProxy reads the mode from (with 4 m legs a resume on the last leg finished within one)"""


def mission_file(path: Path) -> int:
    origin = LoopSettings().origin_lla
    lines = ["QGC WPL 110"]
    for seq, (cmd, x, y, z) in enumerate(SQUARE_ENU):
        lat, lon, _ = enu_to_geodetic([x, y, 0.0], origin)
        lines.append(f"{seq}\t0\t3\t{cmd}\t0\t0\t0\tnan\t{lat:.9f}\t{lon:.9f}\t{z}\t1")
    path.write_text("\n".join(lines) + "\n")
    return len(SQUARE_ENU)


class Console:
    """MAVProxy's console: commands to its standard input, its output read on a thread, waited on by text."""

    def __init__(self, proxy: subprocess.Popen):
        self.proxy, self.out, self._lock = proxy, [], threading.Lock()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        """As it comes, not by lines: MAVProxy's prompt (``MISSION>``, which follows the mode at once) ends
        without a newline."""
        raw = self.proxy.stdout.buffer
        while chunk := raw.read1(4096):
            with self._lock:
                self.out.append(chunk.decode(errors="replace"))

    def text(self, since: int = 0) -> str:
        with self._lock:
            return "".join(self.out[since:])

    def mark(self) -> int:
        with self._lock:
            return len(self.out)

    def send(self, command: str) -> int:
        """Send ``command``; the mark of the output after which its answer comes."""
        mark = self.mark()
        self.proxy.stdin.write(command + "\n")
        self.proxy.stdin.flush()
        return mark

    def wait_for(self, pattern: str, since: int, timeout_s: float) -> re.Match | None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            found = re.search(pattern, self.text(since))
            if found:
                return found
            time.sleep(0.1)
        return None


def run_steps(console: Console, wp: Path, n: int) -> list[tuple[str, bool, str]]:
    """The steps, each a MAVProxy command and what MAVProxy prints when the vehicle answered as PX4 would."""
    results = []

    def step(what: str, command: str | None, pattern: str, timeout_s: float) -> re.Match | None:
        mark = console.send(command) if command else 0
        found = console.wait_for(pattern, mark, timeout_s)
        results.append((what, found is not None, found.group(0).strip() if found else f"no /{pattern}/"))
        return found

    step("the vehicle is online", None, r"online system 1", 90)
    step(f"wp load: {n} items accepted", f"wp load {wp}", r"MISSION_ACK: TYPE_MISSION: ACCEPTED", 20)
    step(f"wp list: {n} items listed back", "wp list", rf"Requesting {n} waypoints", 10)
    step("param fetch: the whole list", "param fetch", r"Received (\d+) parameters", 40)
    found = step("param show: an INT32 decoded as an integer (bytewise, as PX4)", "param show LOOP_DELAY_COMP",
                 r"LOOP_DELAY_COMP\s+\S+", 10)
    if found and not re.fullmatch(r"LOOP_DELAY_COMP\s+1(\.0+)?", found.group(0).strip()):
        results[-1] = (results[-1][0], False, f"{found.group(0).strip()} (LOOP_DELAY_COMP is 1)")
    step("param set: a float written, and read back", "param set FLT_LAND_M_S 0.5", r"FLT_LAND_M_S = 0\.5", 10)
    step("param show: the value MAVProxy holds now", "param show FLT_LAND_M_S", r"FLT_LAND_M_S\s+0\.5", 10)
    step("arm throttle: ACCEPTED", "arm throttle", r"COMPONENT_ARM_DISARM: ACCEPTED", 10)
    # MAVProxy's own `mode LOITER` fails against any PX4 vehicle (MAVProxy 1.8.75, pymavlink 2.4.50: set_mode_px4 is
    # handed px4_map's (base, main, sub) tuple as one float, "required argument is not a float"); the command it
    # means to send is DO_SET_MODE with base CUSTOM_MODE_ENABLED and PX4's main and sub mode, sent here with `long`
    step("DO_SET_MODE AUTO/TAKEOFF: the heartbeat shows it", f"long MAV_CMD_DO_SET_MODE 1 4 {TAKEOFF}",
         shows("TAKEOFF"), 10)
    step("LOITER (hold) after the climb", None, shows("LOITER"), 30)
    step("DO_SET_MODE AUTO/MISSION: the mission flown", f"long MAV_CMD_DO_SET_MODE 1 4 {MISSION}", shows("MISSION"),
         10)
    step("pause (DO_PAUSE_CONTINUE 0): holds", "pause", shows("LOITER"), 10)
    step("resume (DO_PAUSE_CONTINUE 1): the mission goes on", "resume", shows("MISSION"), 10)
    step("DO_SET_MODE AUTO/RTL: returns", f"long MAV_CMD_DO_SET_MODE 1 4 {RTL}", shows("RTL"), 10)
    step("landed at home and disarmed", None, r"DISARMED", 90)
    return results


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
                                                    f"--state-basedir={tmp}"], stdin=subprocess.PIPE,
                                                   stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                                   cwd=tmp))
            console = Console(proxy)
            results = run_steps(console, wp, n)
            console.send("exit")
        finally:
            stop_processes(procs)
    for what, ok, seen in results:
        print(f"  {'PASS' if ok else 'FAIL'}  {what}: {seen}")
    passed = sum(ok for _, ok, _ in results)
    print(f"{passed} of {len(results)} steps passed")
    if passed < len(results):
        print(console.text()[-3000:])
    return 0 if passed == len(results) else 1


if __name__ == "__main__":
    sys.exit(main())
