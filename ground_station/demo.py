"""``gcs demo``: the whole stack on loopback, as the README's first command runs it.

Starts ``sitl serve`` (the plant in lockstep, the vehicle on the ground) and ``flightstack
run`` (the vehicle, waiting for a ground station), writes the demo mission (the thesis's
spiral: take off, the 129 waypoints at 4 m/s, land at the top's foot), flies it with
``gcs fly`` (upload, arm, take off, start, progress, a .tlog), writes the figures and, once
the processes have stopped, the replay page, and prints where everything is. Ctrl-C stops all
three cleanly; every process is stopped at the end whatever happened.

The folder it names holds: ``demo.waypoints`` (the mission), ``flight.tlog``, the three
figures (``flight_path_3d.png``, ``flight_position_error.png``, ``flight_rotor_speeds.png``),
the replay page (``flight_replay.html``: ``gcs replay`` of the log with the truth), and the
logs of the two processes (``sitl.log``, ``vehicle.log``, ``truth.csv``, ``onboard.csv``).
"""

from __future__ import annotations

import _thread
import signal
import subprocess
import sys
import threading
from datetime import datetime
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

from flightstack.mission.files import write_mission_file
from flightstack.mission.items import MissionItem, float_to_xy
from flightstack.mission.scenarios import load_scenario
from sitl.processes import CompileLines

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


class ChildEnded(Exception):
    """A program of the demo ended during the flight (raised in the main thread by ``_Watch``)."""


def _child_ended(_signum, _frame):
    raise ChildEnded


class _Watch:
    """Notices at once when a child process ends during the flight and stops the flight: it raises
    ``ChildEnded`` in the main thread, wherever the flight waits (through a SIGUSR1 handler of its own,
    installed while it watches; a plain interrupt would do nothing where SIGINT is ignored, as in a
    background job)."""

    def __init__(self, procs: dict[str, tuple[subprocess.Popen, Path]], echo=None, echo_from: tuple[str, ...] = ()):
        self.procs = procs
        self._compile_lines = {name: CompileLines(procs[name][1], echo) for name in echo_from}
        """``echo`` gets each line of the logs of ``echo_from`` that says it is compiling (the vehicle's kernels
        on a cold cache take seconds before it answers)"""
        self.ended: tuple[str, int, Path] | None = None
        """(which program, its exit status, its log) once one has ended"""
        self._stop = threading.Event()
        self._previous = signal.signal(signal.SIGUSR1, _child_ended)
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(0.1):
            for name, (proc, log) in self.procs.items():
                if name in self._compile_lines:
                    self._compile_lines[name]()
                if proc.poll() is not None:
                    self.ended = (name, proc.returncode, log)
                    _thread.interrupt_main(signal.SIGUSR1)
                    return

    def stop(self) -> None:
        """Stop watching (again: nothing)."""
        if self._stop.is_set():
            return
        self._stop.set()
        self._thread.join(timeout=1.0)
        signal.signal(signal.SIGUSR1, self._previous)

    def report(self) -> str:
        from sitl.processes import last_lines

        name, code, log = self.ended
        return (f"gcs demo: {name} exited with status {code} during the flight; the last lines of {log}:\n"
                f"{last_lines(log.read_text(errors='replace'))}")


def run_demo(out: Path | None = None) -> int:
    from flightstack.process import supervised
    from sitl.processes import STARTUP_S, free_port, lockstep_cpu, stop_processes, wait_until_ready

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
    watch = None
    sitl_path, vehicle_path = out / "sitl.log", out / "vehicle.log"
    with open(sitl_path, "w") as sitl_log, open(vehicle_path, "w") as vehicle_log:
        try:
            procs.append(subprocess.Popen(
                [sys.executable, "-m", "sitl.cli", "serve", "--port", str(sitl_port), "--timeout", "60", "--cpu", cpu,
                 "--start", f"{start.x_value},{start.y_value},0", "--log", str(out / "truth.csv")],
                stdout=sitl_log, stderr=subprocess.STDOUT, start_new_session=True,
                env=supervised()))
            wait_until_ready(procs[0], sitl_path, "sitl serve", STARTUP_S,
                             echo=lambda line: print(f"gcs demo: {line}", file=sys.stderr, flush=True))
            procs.append(subprocess.Popen(
                [sys.executable, "-m", "flightstack.cli", "run", "--cpu", cpu, "--sitl", f"127.0.0.1:{sitl_port}",
                 "--gcs", f"udp:127.0.0.1:{gcs_port}", "--log", str(out / "onboard.csv"),
                 "--planner", "spline"],  # the spiral is a smooth path: the thesis's spline, not legs
                stdout=vehicle_log, stderr=subprocess.STDOUT, start_new_session=True,
                env=supervised()))
            from ground_station.cli import EXIT_INTERRUPTED
            from ground_station.cli import main as gcs

            watch = _Watch({"sitl serve": (procs[0], sitl_path), "flightstack run": (procs[1], vehicle_path)},
                           echo=lambda line: print(f"gcs demo: {line}", file=sys.stderr, flush=True),
                           echo_from=("flightstack run",))
            status = gcs(["--link", f"udpin:127.0.0.1:{gcs_port}", "fly", str(mission), "--log",
                          str(out / "flight.tlog")])
            watch.stop()
            if status == EXIT_INTERRUPTED:  # gcs took the Ctrl-C itself
                raise KeyboardInterrupt
            if status != 0:
                print(f"gcs demo: the flight failed; see {vehicle_path} and {sitl_path}", file=sys.stderr)
                return status
            status = gcs(["plot", str(out / "flight.tlog"), "--out", str(out / "flight")])
            gcs(["log", str(out / "flight.tlog")])
        except RuntimeError as exc:  # the simulator did not start
            print(f"gcs demo: {exc}", file=sys.stderr)
            return 1
        except ChildEnded:
            print(f"\n{watch.report()}", file=sys.stderr)
            return 1
        except KeyboardInterrupt:
            print("\ngcs demo: stopped; stopping sitl and flightstack", file=sys.stderr)
            return 130
        finally:
            if watch is not None:
                watch.stop()
            stop_processes(procs)
    replay = gcs(["replay", str(out / "flight.tlog"), "--truth", str(out / "truth.csv"), "--out",
                  str(out / "flight_replay.html")])  # the truth log complete: sitl has stopped
    print(f"gcs demo: done; the mission, the telemetry log, the figures, the replay page and the process logs are in "
          f"{out.resolve()}")
    return status or replay
