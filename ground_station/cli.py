"""``gcs``: the ground station's command line.

    gcs [--link udpin:127.0.0.1:14550] [--signing-key K] mission upload FILE | download [FILE] | clear
        (FILE: QGC WPL 110 .waypoints or QGroundControl .plan, flightstack/mission/files.py)
    gcs [--link ...] param list | get NAME | set NAME VALUE
    gcs [--link ...] fly FILE [--log FILE.tlog] [--timeout S]
    gcs log FILE.tlog
    gcs plot FILE.tlog [--out PREFIX]
    gcs replay FILE.tlog [--truth truth.csv] [--out replay.html] [--fps N]
    gcs demo [--out DIR]

Exit status: 0 done, 1 the vehicle refused or did not answer (the message says which and
why), 2 bad input (a file, an argument), 130 stopped with Ctrl-C.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from datetime import datetime
from pathlib import Path

from flightstack import __version__

EXIT_REFUSED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 1, 2, 130


def _session(args, tlog: str | None = None):
    from flightstack.link.gcs import signing_key_from_passphrase
    from ground_station.client import Session

    key = signing_key_from_passphrase(args.signing_key) if args.signing_key else None
    return Session(args.link, tlog=tlog, signing_key=key, timeout_s=args.connect_timeout)


def _progress(done: int, total: int) -> None:
    print(f"\r  {done}/{total} items", end="" if done < total else "\n", file=sys.stderr, flush=True)


def _mission(args) -> int:
    from flightstack.mission.files import read_mission_file, write_mission_file
    from ground_station.mission_client import MissionClient

    items = read_mission_file(args.file) if args.action == "upload" else None
    with _session(args) as s:
        client = MissionClient(s.conn, s.target_system, s.target_component)
        if args.action == "upload":
            client.upload(items, progress=_progress)
            print(f"gcs: uploaded {len(items)} items of {args.file}; the vehicle accepted them")
        elif args.action == "download":
            got = client.download(progress=_progress)
            if args.file:
                write_mission_file(args.file, got, _vehicle_home(s))
                print(f"gcs: downloaded {len(got)} items to {args.file}")
            else:
                for it in got:
                    print(f"{it.seq}\t{it.current}\t{it.frame}\t{it.command}\t{it.param1:g}\t{it.param2:g}\t"
                          f"{it.param3:g}\t{it.param4:g}\t{it.x_value:.8g}\t{it.y_value:.8g}\t{it.z:g}\t"
                          f"{it.autocontinue}")
        else:
            client.clear()
            print("gcs: the vehicle's mission is cleared")
    return 0


def _vehicle_home(s) -> tuple[float, float, float] | None:
    """The home written beside a downloaded mission (lat [deg], lon [deg], alt [m AMSL]): the vehicle's
    HOME_POSITION when it sent one (it has armed), else, disarmed, where it stands (GLOBAL_POSITION_INT),
    which is where it will arm and set its home; None when the session has neither."""
    home = s.latest("HOME_POSITION")
    if home is not None:
        return home.latitude / 1e7, home.longitude / 1e7, home.altitude / 1e3
    pos = s.latest("GLOBAL_POSITION_INT")
    if pos is not None and s.mode == "disarmed":
        return pos.lat / 1e7, pos.lon / 1e7, pos.alt / 1e3
    return None


def _param(args) -> int:
    from ground_station.param_client import ParamClient

    with _session(args) as s:
        client = ParamClient(s.conn, s.target_system, s.target_component)
        if args.action == "list":
            values = client.list()
            for name, (value, _kind) in sorted(values.items()):
                print(f"{name:<18} {value:g}")
        elif args.action == "get":
            print(f"{args.name} = {client.get(args.name):g}")
        else:
            print(f"{args.name} = {client.set(args.name, float(args.value)):g}")
    return 0


def _status_line(s, n_items: int) -> str:
    pos, ref = s.latest("LOCAL_POSITION_NED"), s.latest("POSITION_TARGET_LOCAL_NED")
    cur = s.latest("MISSION_CURRENT")
    alt = f"{-pos.z:6.2f} m" if pos else "     - m"
    speed = f"{math.sqrt(pos.vx**2 + pos.vy**2 + pos.vz**2):5.2f} m/s" if pos else "    - m/s"
    err = (f"{math.dist((pos.x, pos.y, pos.z), (ref.x, ref.y, ref.z)) * 100:6.2f} cm"
           if pos and ref else "     - cm")
    item = f"{cur.seq}/{n_items}" if cur else f"-/{n_items}"
    return f"  mode {s.mode or '-':<9} item {item:<7} altitude {alt}  speed {speed}  tracking error {err}"


def _wait_for(s, done, what: str, timeout_s: float, n_items: int) -> None:
    deadline = time.monotonic() + timeout_s
    shown = 0.0
    while not done():
        if time.monotonic() > deadline:
            raise TimeoutError(f"{what} did not happen within {timeout_s:g} s")
        s.pump(0.1)
        if time.monotonic() - shown > 0.5:
            print("\r" + _status_line(s, n_items), end="", file=sys.stderr, flush=True)
            shown = time.monotonic()
    print("\r" + _status_line(s, n_items), file=sys.stderr, flush=True)


def default_tlog() -> Path:
    return Path(f"flight-{datetime.now().strftime('%Y%m%d-%H%M%S')}.tlog")


def _start_mission(s, timeout_s: float) -> None:
    """MISSION_START, asked again while the vehicle answers TEMPORARILY_REJECTED (it is still planning the
    mission: common.xml's "try again later"), up to ``timeout_s``."""
    from pymavlink.dialects.v20 import common as mavlink

    from ground_station.client import CommandError

    deadline, said = time.monotonic() + timeout_s, False
    while True:
        try:
            s.command(mavlink.MAV_CMD_MISSION_START, 0, 0)
            return
        except CommandError as exc:
            if exc.result != mavlink.MAV_RESULT_TEMPORARILY_REJECTED or time.monotonic() > deadline:
                raise
            if not said:
                print("\ngcs: the vehicle is still planning the mission; waiting to start it", file=sys.stderr,
                      flush=True)
                said = True
            s.pump(0.5)


def _fly(args) -> int:
    from pymavlink.dialects.v20 import common as mavlink

    from flightstack.mission.files import read_mission_file
    from ground_station.client import CommandError
    from ground_station.mission_client import MissionClient

    items = read_mission_file(args.file)
    tlog = Path(args.log) if args.log else default_tlog()
    positions = [it for it in items if it.command in (mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_CMD_NAV_LAND)]
    ends_rtl = any(it.command == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH for it in items)
    ends_landing = ends_rtl or any(it.command == mavlink.MAV_CMD_NAV_LAND for it in items)
    print(f"gcs: flying {args.file} ({len(items)} items); recording {tlog}", file=sys.stderr, flush=True)
    with _session(args, str(tlog)) as s:
        MissionClient(s.conn, s.target_system, s.target_component).upload(items, progress=_progress)
        s.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
        print("gcs: armed; taking off", file=sys.stderr, flush=True)
        s.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, math.nan)
        _wait_for(s, lambda: s.mode == "hold", "the takeoff", args.timeout, len(items))
        _start_mission(s, args.timeout)
        print("gcs: mission started", file=sys.stderr, flush=True)
        last = positions[-1].seq if positions else len(items) - 1

        def finished() -> bool:  # the last position item reached (an RTL has none), then landed or hovering
            reached = s.latest("MISSION_ITEM_REACHED")
            at_end = (reached is not None and reached.seq >= last) or not positions
            if s.mode == "disarmed" and not (at_end or ends_rtl):
                raise CommandError("the vehicle landed and disarmed before the end of the mission (a failsafe?); "
                                   "its messages are in the log", None)
            return s.mode == ("disarmed" if ends_landing else "hold") and (at_end or ends_rtl)

        _wait_for(s, finished, "the end of the mission", args.timeout, len(items))
        s.pump(0.5)  # the last telemetry into the log
    outcome = "landed and disarmed" if ends_landing else "hovering at the last waypoint"
    print(f"gcs: mission complete, {outcome}; telemetry log: {tlog.resolve()}")
    return 0


def _log(args) -> int:
    import numpy as np

    from ground_station.telemetry import read_flight_log

    log = read_flight_log(args.file)
    err = log.position_error_m
    finite = err[np.isfinite(err).all(axis=1)]
    print(f"{args.file}: vehicle {log.system_id}, {log.time_s[0]:.2f} .. {log.time_s[-1]:.2f} s, "
          f"{len(log.time_s)} positions, {len(log.rotor_time_s)} rotor samples")
    if len(finite):
        rms = float((finite**2).sum(axis=1).mean() ** 0.5)
        print(f"  tracking error against the reference: RMS {rms * 100:.2f} cm, max "
              f"{float(((finite**2).sum(axis=1) ** 0.5).max()) * 100:.2f} cm")
    for line in log.status:
        print(f"  t = {line.time_s:8.2f} s  {line.text}")
    return 0


def _plot(args) -> int:
    from ground_station.plots import plot_flight
    from ground_station.telemetry import read_flight_log

    out = args.out if args.out else str(Path(args.file).with_suffix(""))
    for path in plot_flight(read_flight_log(args.file), out):
        print(path)
    return 0


def _replay(args) -> int:
    from ground_station.replay import read_truth, write_replay
    from ground_station.telemetry import read_flight_log

    out = Path(args.out) if args.out else Path(args.file).with_name(f"{Path(args.file).stem}_replay.html")
    log = read_flight_log(args.file)
    truth = read_truth(args.truth) if args.truth else None
    print(write_replay(log, out, truth, fps=args.fps, title=Path(args.file).name))
    return 0


def _demo(args) -> int:
    from ground_station.demo import run_demo

    return run_demo(args.out)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="gcs", description="The ground station: missions, parameters, flights, "
                                     "telemetry logs and plots, over MAVLink 2.")
    parser.add_argument("--version", action="version", version=f"gcs {__version__}")
    parser.add_argument("--link", default="udpin:127.0.0.1:14550",
                        help="where to meet the vehicle: udpin:HOST:PORT (default udpin:127.0.0.1:14550, where "
                             "the vehicle sends) or serial:DEVICE:BAUD")
    parser.add_argument("--signing-key", metavar="PASSPHRASE", help="MAVLink 2 signing with key sha256(PASSPHRASE)")
    parser.add_argument("--connect-timeout", type=float, default=30.0, metavar="S",
                        help="wait this long for the vehicle's heartbeat (default 30 s)")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("mission", help="upload, download or clear the vehicle's mission (QGC WPL 110 .waypoints or "
                                       "QGroundControl .plan files, by the file's extension or content)")
    p.add_argument("action", choices=("upload", "download", "clear"))
    p.add_argument("file", nargs="?", metavar="FILE")
    p.set_defaults(func=_mission)

    p = sub.add_parser("param", help="list, read or set the vehicle's parameters")
    p.add_argument("action", choices=("list", "get", "set"))
    p.add_argument("name", nargs="?")
    p.add_argument("value", nargs="?")
    p.set_defaults(func=_param)

    p = sub.add_parser("fly", help="upload a mission, arm, take off, fly it and record the flight as a .tlog")
    p.add_argument("file", metavar="FILE")
    p.add_argument("--log", metavar="FILE.tlog", help="where to record (default flight-DATE-TIME.tlog here)")
    p.add_argument("--timeout", type=float, default=600.0, metavar="S", help="give up a phase after this long")
    p.set_defaults(func=_fly)

    p = sub.add_parser("demo", help="start sitl and flightstack, fly the thesis's spiral from the ground, and "
                                    "leave the mission, the .tlog, the figures and the logs in a folder")
    p.add_argument("--out", type=Path, metavar="DIR", help="the folder (default demo-DATE-TIME here)")
    p.set_defaults(func=_demo)

    p = sub.add_parser("log", help="summarize a .tlog: time span, tracking error, the vehicle's messages")
    p.add_argument("file", metavar="FILE.tlog")
    p.set_defaults(func=_log)

    p = sub.add_parser("plot", help="figures of a .tlog: 3D path against the reference, error per axis, rotors")
    p.add_argument("file", metavar="FILE.tlog")
    p.add_argument("--out", metavar="PREFIX", help="a folder, or a prefix for the PNG files (default: the log's name)")
    p.set_defaults(func=_plot)

    p = sub.add_parser("replay", help="a self-contained HTML page that replays a .tlog in 3D: the vehicle at its "
                                      "attitude, the paths, modes, mission items and tracking error over time")
    p.add_argument("file", metavar="FILE.tlog")
    p.add_argument("--truth", metavar="truth.csv", help="the simulator's truth log (sitl serve --log), drawn as a "
                                                        "third path")
    p.add_argument("--out", metavar="FILE.html", help="where to write the page (default: the log's name with "
                                                      "_replay.html, beside it); replay.html#t=12.5 opens at 12.5 s")
    p.add_argument("--fps", type=float, default=20.0, metavar="N",
                   help="frames per second of flight, 1..50 (default 20)")
    p.set_defaults(func=_replay)
    return parser


def main(argv: list[str] | None = None) -> int:
    from flightstack.mission.files import MissionFileError
    from ground_station.client import CommandError, NoVehicle
    from ground_station.mission_client import MissionError
    from ground_station.param_client import ParamError
    from ground_station.plots import PlotOutputError
    from ground_station.replay import ReplayOutputError, TruthLogError
    from ground_station.telemetry import TelemetryLogError

    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command == "mission" and args.action == "upload" and not args.file:
        parser.error("mission upload needs a FILE")
    if args.command == "param" and ((args.action in ("get", "set") and not args.name)
                                    or (args.action == "set" and args.value is None)):
        parser.error(f"param {args.action} needs a NAME" + (" and a VALUE" if args.action == "set" else ""))
    try:
        return args.func(args)
    except (MissionError, CommandError, ParamError, NoVehicle,
            TimeoutError) as exc:  # first: TimeoutError is an OSError
        print(f"\ngcs: {exc}", file=sys.stderr)
        return EXIT_REFUSED
    except (MissionFileError, TelemetryLogError, PlotOutputError, ReplayOutputError, TruthLogError, ValueError,
            OSError) as exc:
        print(f"\ngcs: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("\ngcs: stopped", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
