"""``flightstack`` command line: the vehicle's tools. Subcommands grow with the stack.

    flightstack params [--config FILE] [--json] [--toml]
    flightstack plan WAYPOINTS [--planner spline|linear|minsnap|legs] [--time T | --speed V] [--cubic]
                     [--home LAT,LON,ALT] [--tilt-max DEG] [--rotor-margin F] [--config FILE]
                     [--json] [--plot FILE.png]

    flightstack run [(--scenario NAME | --mission FILE) --autostart] [--gcs LINK ...] [--signing-key K]
                    [--require-signing] [--controller NAME] [--planner P]
                    [--speed V | --time T] [--sitl HOST:PORT] [--rate HZ] [--delay-comp on|off] [--realtime]
                    [--sensor-timeout S] [--settle S] [--log FILE.csv] [--json]

Exit status: 0 done (``plan``: feasible), 1 infeasible or refused, 2 bad input, 3 failsafe.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys

from flightstack import __version__
from flightstack.config import (
    CONTROLLER_NAMES,
    PLANNER_NAMES,
    WAYPOINT_PLANNER,
    Config,
    config_toml,
    load_config,
    vehicle_params,
)
from flightstack.params import ParamError, VehicleParams, field_info

EXIT_INFEASIBLE = 1
EXIT_BAD_INPUT = 2


def _params(args: argparse.Namespace) -> int:
    try:
        config = load_config(args.config) if args.config else Config()
    except ParamError as exc:
        print(f"flightstack params: {exc}", file=sys.stderr)
        return 2
    params = config.vehicle
    if args.toml:
        sys.stdout.write(config_toml(config))
        return 0
    derived = params.derived()
    if args.json:
        print(json.dumps({**params.to_dict(), **derived}, indent=2))
        return 0
    source = args.config or "built-in thesis values"
    print(f"Vehicle parameters ({source})")
    for info in field_info():
        print(f"  {info['name']:<24} {getattr(params, info['name']):<12.6g} {info['unit']:<16} {info['source']}")
    print("Derived limits (computed)")
    for name, value in derived.items():
        print(f"  {name:<28} {value:<12.6g} {VehicleParams.DERIVED_UNITS[name]}")
    return 0


def _plan(args: argparse.Namespace) -> int:
    """A scenario, or a file with --time, is one trajectory through its waypoints; any other file is a mission."""
    from flightstack.mission.scenarios import SCENARIOS

    if args.waypoints in SCENARIOS or args.time is not None:
        return _plan_trajectory(args)
    return _plan_mission(args)


def _failure(args: argparse.Namespace):
    """How ``flightstack plan`` says no: JSON for a script that asked for it, always a line on stderr."""
    def fail(message: str, status: int = EXIT_BAD_INPUT, report=None, shortest=None) -> int:
        if args.json:  # a script asked for JSON: it gets JSON, also when the answer is no
            out = {**(report.summary() if report is not None else {"feasible": False}), "error": message}
            if shortest is not None:
                out["shortest_feasible_time_s"] = shortest
            print(json.dumps(out, indent=2))
        print(f"flightstack plan: {message}", file=sys.stderr)
        return status
    return fail


def _write_plot(args: argparse.Namespace, result, waypoints, checker, title: str) -> int:
    from flightstack.trajectory.plot import plot_plan

    try:
        plot_plan(result, waypoints, checker, args.plot, title=title)
    except (OSError, ValueError) as exc:
        print(f"flightstack plan: cannot write the plot {args.plot}: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return 0


def _print_rows(rows) -> None:
    for name, value in rows:
        print(f"  {name:<18} {value}")


def _report_rows(report, limits) -> list[tuple[str, str]]:
    return [
        ("duration", f"{report.duration_s:.2f} s"),
        ("path length", f"{report.length_m:.2f} m"),
        ("peak speed", f"{report.peak_speed_m_s:.2f} m/s"),
        ("peak acceleration", f"{report.peak_accel_m_s2:.2f} m/s^2"),
        ("peak tilt", f"{report.peak_tilt_deg:.1f} deg (limit {limits.tilt_max_deg:g})"),
        ("rotor speeds", f"{report.rotor_speed_min_rad_s:.1f} .. {report.rotor_speed_max_rad_s:.1f} rad/s"),
        ("feasible", f"{'yes' if report.feasible else 'NO'}: {report.worst.describe()}"),
    ]


def _plan_trajectory(args: argparse.Namespace) -> int:
    # imported here: planning pulls in scipy and mavwp, which `flightstack params` does not need
    from flightstack.mission.scenarios import flight_request
    from flightstack.mission.wpl import WaypointFileError, parse_home
    from flightstack.trajectory.feasibility import FeasibilityChecker, Limits
    from flightstack.trajectory.planning import InfeasibleRequest, NoFeasiblePlan, plan

    fail = _failure(args)
    try:
        params = vehicle_params(args.config)
        limits = Limits(tilt_max_deg=args.tilt_max, rotor_margin=args.rotor_margin)
        home = parse_home(args.home) if args.home else None
        req = flight_request(args.waypoints, args.planner, args.time, args.speed, home)
        wps, planner = req.waypoints, req.planner
        if home is not None and wps.home is None:
            print(f"flightstack plan: note: --home is not used, {args.waypoints} is in a local frame (or a scenario)",
                  file=sys.stderr)
        result = plan(planner, wps.positions, params, limits, time_s=req.time_s, speed_m_s=req.speed_m_s,
                      yaws_rad=wps.yaws, cubic=args.cubic)
    except InfeasibleRequest as exc:
        return fail(f"refused: {exc}", EXIT_INFEASIBLE, exc.report, exc.shortest_time_s)
    except NoFeasiblePlan as exc:
        return fail(str(exc), EXIT_INFEASIBLE)
    except (ParamError, WaypointFileError, ValueError) as exc:
        return fail(str(exc))

    report = result.report
    if args.json:
        print(json.dumps({**report.summary(), "planner": planner, "shortest_feasible_time_s": result.shortest_time_s,
                          "notes": list(result.notes)}, indent=2))
    else:
        kind = {"spline": " (thesis cubic, C2)" if args.cubic else " (quintic, C4)"}.get(planner, "")
        print(f"Plan: {planner}{kind} through {len(wps)} waypoints of {wps.source}")
        rows = _report_rows(report, limits)
        if result.shortest_time_s is not None:
            rows.append(("shortest feasible", f"{result.shortest_time_s:.2f} s"))
        _print_rows(rows + [("note", note) for note in result.notes])
    if args.plot:
        if _write_plot(args, result, wps.positions, FeasibilityChecker(params, limits),
                       f"{wps.source}: {len(wps)} waypoints"):
            return EXIT_BAD_INPUT
        if not args.json:
            print(f"  {'figure':<18} {args.plot}")
    return 0 if report.feasible else EXIT_INFEASIBLE


ENDS = {"land": "lands at item {seq}", "rtl": "returns to launch at item {seq} and lands",
        "hold": "hovers at the last waypoint, then lands (as gcs fly and --autostart end it)",
        "loiter": "loiters at item {seq} until a command (NAV_LOITER_UNLIM): the dry run ends there"}
"""``flightstack plan``'s words for how a mission ends (``PlannedMission.end``)"""


def _plan_mission(args: argparse.Namespace) -> int:
    """A mission file as the vehicle flies it once uploaded: the vehicle's checks (``validate_mission``), its
    mission semantics and planner (``plan_mission``), and its flight executive, dry-run (``mission/dry_run.py``)."""
    from pymavlink.dialects.v20 import common as mavlink

    from flightstack.mission.dry_run import dry_run, straight_leg_length_m
    from flightstack.mission.files import MissionFileError, read_mission
    from flightstack.mission.items import POSITION_COMMANDS, MissionLimits, items_to_enu, validate_mission
    from flightstack.mission.semantics import DONE_WHEN_CURRENT, MissionRefused, plan_mission
    from flightstack.mission.wpl import parse_home
    from flightstack.trajectory.feasibility import FeasibilityChecker, Limits
    from flightstack.trajectory.planning import Plan

    fail = _failure(args)
    if args.cubic:
        return fail("--cubic plans a scenario, or a file's waypoints in a --time; a mission file is flown with "
                    "the vehicle's planner")
    try:
        config = load_config(args.config) if args.config else Config()
        params, limits = config.vehicle, Limits(tilt_max_deg=args.tilt_max, rotor_margin=args.rotor_margin)
        mission = read_mission(args.waypoints)
        if args.home:
            home, home_from = parse_home(args.home), "--home"
        elif mission.home_lla is not None:
            home, home_from = mission.home_lla, "the file's home"
        else:
            home, home_from = config.loop.origin_lla, "the vehicle's origin ([loop] origin_lla)"
        speed = args.speed if args.speed is not None else config.flight.mission_speed_m_s
        if not (math.isfinite(speed) and speed > 0):
            raise ValueError(f"--speed must be positive, got {speed:g}")
    except (ParamError, MissionFileError, ValueError) as exc:
        return fail(str(exc))
    planner = args.planner or config.loop.planner or WAYPOINT_PLANNER
    items = mission.items
    rejection = validate_mission(items, MissionLimits(), home)
    if rejection is not None:
        return fail(f"the vehicle refuses this mission: {rejection.message}", EXIT_INFEASIBLE)
    try:
        planned = plan_mission(items, params, planner, speed, limits, home=home)
    except MissionRefused as exc:
        return fail(f"the vehicle refuses this mission: {exc}", EXIT_INFEASIBLE)
    flight = dry_run(planned, config.flight, round(1e6 / config.loop.rate_hz))
    report = FeasibilityChecker(params, limits).check(flight.trajectory)
    modes = flight.mode_times()
    straight_m = straight_leg_length_m(planned)
    reached = flight.reached
    done_when_current = sum(it.command in DONE_WHEN_CURRENT for it in items)
    speed_changes = any(it.command == mavlink.MAV_CMD_DO_CHANGE_SPEED for it in items)
    summary = {**report.summary(), "planner": planner, "speed_m_s": speed, "items": len(items),
               "home_lla": list(home), "mission_s": modes.get("mission", 0.0), "flight_s": flight.duration_s,
               "mission_length_m": planned.length_m, "straight_length_m": straight_m, "end": planned.end,
               "end_seq": planned.end_seq, "items_reached": len(reached), "items_done_when_current": done_when_current, "notes": list(planned.notes),
               "events": [{"time_s": e.time_s, "event": e.text, **({"seq": e.seq} if e.seq is not None else {})}
                          for e in flight.events]}
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(f"Mission: {len(items)} items of {args.waypoints}, planned with {planner} at {speed:g} m/s and flown "
              "as the vehicle flies it (arm, take off, the mission, its end); global items about "
              f"{home_from}")
        spent = ", ".join(f"{mode} {t:.1f} s" for mode, t in modes.items() if t > 0)
        mission_s = modes.get("mission", 0.0)
        ratio = (f"; {mission_s / (straight_m / speed):.2f} x its straight legs at {speed:g} m/s"
                 if straight_m and not speed_changes else "")
        until = "touchdown" if flight.end == "landed" else "the loiter"
        rows = [("flight", f"{flight.duration_s:.1f} s from arming to {until} ({spent})"),
                ("mission", f"{planned.length_m:.1f} m in {mission_s:.1f} s (straight legs {straight_m:.1f} m{ratio})"),
                ("items reached", f"{len(reached)} in flight" + (f", the last at {reached[-1].time_s:.1f} s" if reached
                                                                 else "") + (f"; {done_when_current} when they become "
                 "current (takeoff, speed, camera and gimbal items)" if done_when_current else "")),
                ("end", ENDS[planned.end].format(seq=planned.end_seq))]
        rows += _report_rows(report, limits)[2:]  # the whole flight's peaks and verdict
        _print_rows(rows + [("note", note) for note in planned.notes])
    if args.plot:
        waypoints = items_to_enu([it for it in items if it.command in POSITION_COMMANDS], home)
        result = Plan(planner, flight.trajectory, report, None, planned.notes)
        if _write_plot(args, result, waypoints, FeasibilityChecker(params, limits),
                       f"{args.waypoints}: {len(items)} items, the whole flight"):
            return EXIT_BAD_INPUT
        if not args.json:
            print(f"  {'figure':<18} {args.plot}")
    return 0 if report.feasible else EXIT_INFEASIBLE


def _ground_link(args, vehicle, config, command_line: frozenset[str] = frozenset()):
    """The MAVLink services to the ground station on the links ``--gcs`` names (None without any).

    The parameters start from ``config`` with the values saved beside the configuration file over them
    (``link/param_storage.py``), except those given on the command line (``command_line``, their names), which
    win; each value refused is reported here and keeps the configuration's. MAV_SYS_ID is read once: the
    system id of every link, and with the configuration file's path the vehicle's uid."""
    from pathlib import Path

    from flightstack.link.gcs import DEFAULT_LINKS, GcsEndpoint, signing_key_from_passphrase
    from flightstack.link.ground import RESTART_ONLY, GroundLink
    from flightstack.link.param_storage import load_saved, read_saved, saved_path
    from flightstack.link.parameters import ParameterStore, vehicle_uid

    links = args.gcs if args.gcs else ([] if args.autostart else list(DEFAULT_LINKS))
    if not links:
        if args.signing_key or args.require_signing:
            raise ValueError("--signing-key and --require-signing need a ground-station link (--gcs)")
        return None
    key = signing_key_from_passphrase(args.signing_key) if args.signing_key else None
    if args.require_signing and key is None:
        raise ValueError("--require-signing needs --signing-key")
    store, params_path = ParameterStore(config), saved_path(args.config)
    data, error = read_saved(params_path)

    def allow(parameter, _value) -> str | None:
        if parameter.name in command_line:
            return "given on the command line"
        return RESTART_ONLY.get(parameter.name)

    for warning in ([error] if error else []) + load_saved(store, data, str(params_path), allow=allow):
        print(f"flightstack run: {warning}", file=sys.stderr)
    system_id = int(store.get("MAV_SYS_ID"))
    uid = vehicle_uid(system_id, str(Path(args.config).resolve()) if args.config else "")
    endpoint = GcsEndpoint(links, signing_key=key, require_signing=args.require_signing, system_id=system_id)
    return GroundLink(endpoint, vehicle, store, params_path=params_path, uid=uid)


def _run(args: argparse.Namespace) -> int:
    from flightstack.control.pipeline import ControlPipeline
    from flightstack.control.registry import make_controller, prepare_kernels
    from flightstack.loop import VehicleLoop
    from flightstack.mission.flight import FlightExecutive, single_leg_mission
    from flightstack.mission.scenarios import flight_request
    from flightstack.mission.wpl import WaypointFileError
    from flightstack.process import load_link_kernels, pin_to_cpu, stop_on_signals, stop_with_supervisor
    from flightstack.trajectory.planning import InfeasibleRequest, NoFeasiblePlan, plan
    from flightstack.vehicle import Vehicle

    stop_with_supervisor()
    source = args.mission or args.scenario
    if args.autostart and not source:
        print("flightstack run: --autostart needs --mission FILE or --scenario NAME", file=sys.stderr)
        return EXIT_BAD_INPUT
    if source and not args.autostart:
        print("flightstack run: a mission is flown with --autostart; with a ground station, upload it "
              "(gcs mission upload FILE) instead", file=sys.stderr)
        return EXIT_BAD_INPUT
    if not source and (args.speed is not None or args.time is not None):
        print("flightstack run: --speed and --time set how the --mission or --scenario of --autostart is flown; "
              "a mission from a ground station sets its speed with DO_CHANGE_SPEED items", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        if args.cpu is not None:
            pin_to_cpu(args.cpu)
        config = load_config(args.config) if args.config else Config()
        params, settings = config.vehicle, config.loop
        # a flag given on the command line wins over the file
        controller_name = args.controller or settings.controller
        rate_hz = args.rate if args.rate is not None else settings.rate_hz
        delay_comp = (args.delay_comp == "on") if args.delay_comp is not None else settings.delay_compensation
        sensor_timeout_s = args.sensor_timeout if args.sensor_timeout is not None else settings.sensor_timeout_s
        startup_timeout_s = args.startup_timeout if args.startup_timeout is not None else settings.startup_timeout_s
        for name, value in (("--sensor-timeout", sensor_timeout_s), ("--startup-timeout", startup_timeout_s)):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be positive, got {value:g}")
        flight = config.flight if args.settle is None else dataclasses.replace(config.flight, settle_s=args.settle)
        planner_name = args.planner or settings.planner or WAYPOINT_PLANNER
        host, port = args.sitl.rsplit(":", 1)
        rates = settings.rates(rate_hz)
        prepare_kernels("flightstack run")
        load_link_kernels("flightstack run")
        controller = make_controller(controller_name, params, rate_hz, **config.weights(controller_name))
        pipeline = ControlPipeline(controller, delay_compensation=delay_comp)
        end_s, mission = None, None
        if source:
            req = flight_request(source, args.planner or settings.planner or None, args.time, args.speed)
            planner_name = req.planner
            planned = plan(req.planner, req.waypoints.positions, params, time_s=req.time_s,
                           speed_m_s=req.speed_m_s, yaws_rad=req.waypoints.yaws)
            mission = single_leg_mission(planned.trajectory, req.waypoints.positions)
            # in the air the flight ends after the hover at the end; from the ground it ends at touchdown
            end_s = planned.trajectory.duration + flight.settle_s if args.airborne else None
        executive = FlightExecutive(pipeline.table, pipeline.period_usec, flight, mission=mission,
                                    autostart=args.autostart, airborne=args.airborne)
        if args.duration is not None:
            if not args.duration > 0:
                raise ValueError(f"--duration must be positive, got {args.duration:g}")
            end_s = args.duration
        vehicle = Vehicle(pipeline, executive)
        # the flags win over the file, and the parameters start from what is in effect
        effective = dataclasses.replace(config, flight=flight, loop=dataclasses.replace(
            settings, controller=controller_name, rate_hz=rate_hz, delay_compensation=delay_comp,
            sensor_timeout_s=sensor_timeout_s, startup_timeout_s=startup_timeout_s,
            planner=planner_name if args.planner else settings.planner))
        given = {"LOOP_CONTROLLER": args.controller, "LOOP_DELAY_COMP": args.delay_comp,
                 "LOOP_PLANNER": args.planner, "FLT_SETTLE_S": args.settle}
        ground = _ground_link(args, vehicle, effective, frozenset(n for n, v in given.items() if v is not None))
        if ground is not None:  # its planner imports while the vehicle starts; a client's first upload should not
            ground.background.wait_warm(startup_timeout_s)
        loop = VehicleLoop(vehicle, sitl=(host, int(port)), sensor_timeout_s=sensor_timeout_s,
                           startup_timeout_s=startup_timeout_s,
                           end_s=end_s, log_path=args.log, realtime=args.realtime, verbose=not args.json, rates=rates,
                           end_reason="duration reached" if args.duration is not None else "mission complete",
                           ground=ground)
    except (InfeasibleRequest, NoFeasiblePlan) as exc:
        print(f"flightstack run: plan refused: {exc}", file=sys.stderr)
        return EXIT_INFEASIBLE
    except (ParamError, WaypointFileError, ValueError, OSError, TimeoutError) as exc:
        print(f"flightstack run: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT

    stop_on_signals()
    try:
        summary = loop.run()
    finally:
        loop.close()
        if ground is not None:
            ground.close()
    out = {"status": summary.status, "reason": summary.reason, "controller": controller_name, "rate_hz": rate_hz,
           "planner": planner_name, "delay_compensation": delay_comp, "ticks": summary.ticks,
           "flown_s": summary.flown_s, "rmse_m": summary.rmse_m, "compute_us_median": summary.compute_us_median,
           "compute_us_p99": summary.compute_us_p99, "wall_s": summary.wall_s, "timing": summary.timing,
           "dropped_samples": summary.dropped,
           "events": [{"time_s": t * 1e-6, "event": what} for t, what in summary.events],
           "stages_us": summary.stages_us}
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(f"flightstack run: {summary.reason}: {summary.ticks} ticks, {summary.flown_s:.2f} s flown in "
              f"{summary.wall_s:.2f} s; RMSE (measured position against the reference) {summary.rmse_m * 100:.2f} cm; "
              f"compute {summary.compute_us_median:.0f} us median, {summary.compute_us_p99:.0f} us p99")
        if summary.timing:
            t = summary.timing
            print(f"flightstack run: real time: period error p50 {t['period_error_us_p50']:.0f} us, p99 "
                  f"{t['period_error_us_p99']:.0f} us, max {t['period_error_us_max']:.0f} us; overruns "
                  f"{t['overruns']}; spinning {t['spin_fraction'] * 100:.1f} % (margin {t['spin_margin_us']:.0f} us); "
                  f"dropped samples {summary.dropped}")
    return summary.status


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="flightstack", description="The vehicle side of the flight stack.")
    parser.add_argument("--version", action="version", version=f"flightstack {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("params", help="print the vehicle parameters and the limits derived from them")
    p.add_argument("--config", metavar="FILE", help="TOML file with a complete [vehicle] table")
    fmt = p.add_mutually_exclusive_group()
    fmt.add_argument("--json", action="store_true", help="one JSON object: parameters and derived limits")
    fmt.add_argument("--toml", action="store_true", help="a complete parameter file to start from")
    p.set_defaults(func=_params)

    p = sub.add_parser("plan", help="plan a trajectory through waypoints and check it against the vehicle's limits")
    p.add_argument("waypoints", metavar="WAYPOINTS",
                   help="a QGC WPL 110 file, or a scenario name: spiral, linear63")
    p.add_argument("--planner", choices=PLANNER_NAMES[1:],
                   help="default: the scenario's own, else legs")
    req = p.add_mutually_exclusive_group()
    req.add_argument("--time", type=float, metavar="T", help="total time [s]; refused if too short")
    req.add_argument("--speed", type=float, metavar="V",
                     help="spline: cruise speed [m/s], flown as asked with a verdict; linear, minsnap: mean "
                          "speed, i.e. time = length / V")
    p.add_argument("--cubic", action="store_true", help="spline: the thesis's cubic (C2) instead of the C4 quintic")
    p.add_argument("--home", metavar="LAT,LON,ALT", help="home for global-frame files [deg, deg, m AMSL]")
    p.add_argument("--tilt-max", type=float, default=45.0, metavar="DEG", help="tilt limit [deg] (default 45)")
    p.add_argument("--rotor-margin", type=float, default=0.1, metavar="F",
                   help="fraction of omega_max kept free at both ends of the rotor range (default 0.1)")
    p.add_argument("--config", metavar="FILE", help="vehicle parameter TOML file (default: the thesis vehicle)")
    p.add_argument("--json", action="store_true", help="one JSON object with the figures and the verdict")
    p.add_argument("--plot", metavar="FILE.png", help="write a figure: path, speed, tilt, rotor speeds")
    p.set_defaults(func=_plan)

    p = sub.add_parser("run", help="the vehicle process: fly a mission against `sitl serve` over MAVLink HIL")
    what = p.add_mutually_exclusive_group()
    what.add_argument("--scenario", help="with --autostart: spiral or linear63")
    what.add_argument("--mission", metavar="FILE", help="with --autostart: a QGC WPL 110 waypoint file (local frames)")
    p.add_argument("--autostart", action="store_true",
                   help="arm and fly the mission at once; without it the vehicle waits for a ground station")
    p.add_argument("--gcs", action="append", metavar="LINK",
                   help="a ground-station link, udp:HOST:PORT or serial:DEVICE:BAUD (repeatable; default without "
                        "--autostart: udp:127.0.0.1:14550 and udp:127.0.0.1:14540; with it: none)")
    p.add_argument("--signing-key", metavar="PASSPHRASE", help="MAVLink 2 signing: the key is sha256(PASSPHRASE)")
    p.add_argument("--require-signing", action="store_true",
                   help="reject unsigned and wrongly signed messages (needs --signing-key)")
    p.add_argument("--controller", choices=CONTROLLER_NAMES, help="default: the config's [loop], else successive")
    p.add_argument("--planner", choices=PLANNER_NAMES[1:],
                   help="default: the config's, else the scenario's own, else legs")
    req = p.add_mutually_exclusive_group()
    req.add_argument("--speed", type=float, metavar="V",
                     help="with --autostart: fly the mission at this speed [m/s] (as flightstack plan --speed)")
    req.add_argument("--time", type=float, metavar="T", help="with --autostart: in this total time [s]")
    p.add_argument("--sitl", default="127.0.0.1:4560", metavar="HOST:PORT", help="where sitl serve listens")
    p.add_argument("--rate", type=float, metavar="HZ", help="control rate [Hz] (default 250)")
    p.add_argument("--delay-comp", choices=("on", "off"), help="one-step delay compensation (default on)")
    p.add_argument("--realtime", action="store_true", help="tick on the monotonic clock (with sitl serve --realtime)")
    p.add_argument("--sensor-timeout", type=float, metavar="S",
                   help="in flight, no sensors for this long is the failsafe (default 2 s)")
    p.add_argument("--startup-timeout", type=float, metavar="S",
                   help="wait this long for the simulator's first sensors (default 60 s)")
    p.add_argument("--settle", type=float, metavar="S", help="hover at the end this long (default 3 s)")
    p.add_argument("--duration", type=float, metavar="S",
                   help="end the run after this much flight time (a timing test), wherever the flight is")
    p.add_argument("--cpu", type=int, metavar="N",
                   help="run on CPU N only (lockstep: give the sitl the same one; see docs/results.md)")
    p.add_argument("--airborne", action="store_true",
                   help="the vehicle starts hovering at the first waypoint (sitl serve --airborne): no takeoff, "
                        "no landing, the flight the in-process loop flies")
    p.add_argument("--log", metavar="FILE.csv", help="onboard log (see flightstack/loop.py for the columns)")
    p.add_argument("--config", metavar="FILE",
                   help="TOML with [vehicle], [loop] and [flight] tables (flightstack params --toml prints one)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_run)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
