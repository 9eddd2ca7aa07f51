"""``sitl`` command line: the plant's tools. Subcommands grow with the stack.

    sitl openloop [--duration S] [--rate HZ] [--lead S] [--torque-model exact|thesis]
                  [--config FILE] [--json] [--plot FILE.png]
    sitl run --controller NAME --scenario NAME [--planner P] [--speed V | --time T]
             [--mass-scale S] [--inertia-scale S] [--noise on|off] [--delay-comp on|off]
             [--rate HZ] [--seed N] [--config FILE] [--json] [--plot FILE.png]
    sitl serve [--port 4560] [--scenario NAME | --mission FILE | --start X,Y,Z] [--realtime] [--rate HZ] [--seed N]
               [--noise on|off] [--mass-scale S] [--inertia-scale S] [--timeout S] [--on-timeout stop|wait]
               [--duration S] [--log FILE.csv] [--config FILE] [--airborne] [--link-latency MS]
               [--link-jitter MS] [--link-drop P] [--timing-log FILE.csv] [--json]
    sitl timing [--scenario NAME | --mission FILE] [--controller NAME] [--rate HZ] [--duration S] [--vehicle-clock C]
                [--link-latency MS] [--link-jitter MS] [--link-drop P] [--seed N] [--json] [--plot FILE.png]
    sitl reproduce [--out DIR] [--jobs N] [--quick]
    sitl sweep SPEC.toml [--jobs N | --dask ADDRESS] [--out DIR] [--resume] [--run INDEX] | --example
    sitl demo [--scenario spiral] [--controller NAME] [--json]

Exit status: 0 done (``run``: control kept), 1 control lost or the plan refused, 2 bad input.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

from flightstack.config import PLANNER_NAMES, Config, load_config, vehicle_params
from flightstack.params import ParamError
from flightstack.trajectory.analytic import Sinusoid


def prepare_kernels(prog: str) -> None:
    """Load the plant's compiled kernels, or compile them with a line that says so and how long it took.

    Run before anything waits on the plant (``sitl serve`` opens its port only after this),
    so that a cold cache costs startup time, never a sensor timeout."""
    from flightstack.process import load_kernels
    from sitl.physics import kernels_cached, warm_up

    load_kernels(prog, "the plant's kernels", kernels_cached(), warm_up)


def _openloop(args: argparse.Namespace) -> int:
    try:
        params = vehicle_params(args.config)
    except ParamError as exc:
        print(f"sitl openloop: {exc}", file=sys.stderr)
        return 2
    if not (args.duration > 0 and args.rate > 0):
        print("sitl openloop: --duration and --rate must be positive", file=sys.stderr)
        return 2
    from flightstack.model.flatness import FlatnessMap
    from sitl.openloop import fly_open_loop

    prepare_kernels("sitl openloop")

    trajectory = Sinusoid(duration=args.duration)
    flatness = FlatnessMap(params, torque_model=args.torque_model)
    result = fly_open_loop(params, trajectory, args.duration, args.rate, args.lead, flatness)
    summary = result.summary()
    if args.plot:
        from sitl.plots import plot_open_loop

        plot_open_loop(result, args.plot)
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    print(f"Open-loop flight: flatness rotor speeds ({args.torque_model} torque model) of a "
          f"{args.duration:g} s sinusoidal trajectory, held at {args.rate:g} Hz, no feedback")
    print(f"  peak reference tilt     {summary['peak_tilt_deg']:8.2f} deg")
    print(f"  rotor speed range       {summary['rotor_speed_min_rad_s']:8.1f} .. "
          f"{summary['rotor_speed_max_rad_s']:.1f} rad/s (limit {params.omega_max_rad_s:.1f})")
    print(f"  max position error      {summary['max_error_m'] * 1000:8.3f} mm")
    print(f"  final position error    {summary['final_error_m'] * 1000:8.3f} mm")
    print(f"  real-time factor        {summary['real_time_factor']:8.1f} x (flatness map, plant and logging)")
    if args.plot:
        print(f"  plot written to         {args.plot}")
    return 0


def _run(args: argparse.Namespace) -> int:
    from flightstack.control.registry import CONTROLLERS
    from flightstack.control.registry import prepare_kernels as prepare_vehicle_kernels
    from flightstack.estimation.noise import SensorNoise
    from flightstack.mission.scenarios import SCENARIOS, flight_request
    from flightstack.trajectory.planning import InfeasibleRequest, NoFeasiblePlan, plan
    from sitl.batch import run_closed_loop

    def fail(message: str, status: int = 2) -> int:
        if args.json:
            print(json.dumps({"completed": False, "error": message}, indent=2))
        print(f"sitl run: {message}", file=sys.stderr)
        return status

    if args.controller not in CONTROLLERS:
        return fail(f"unknown controller {args.controller!r}; choose one of {', '.join(CONTROLLERS)}")
    if args.scenario not in SCENARIOS:
        return fail(f"unknown scenario {args.scenario!r}; choose one of {', '.join(SCENARIOS)}")
    for name in ("rate", "mass_scale", "inertia_scale"):
        if not getattr(args, name) > 0:
            return fail(f"--{name.replace('_', '-')} must be positive")
    try:
        config = load_config(args.config) if args.config else Config()
        params = config.vehicle
        req = flight_request(args.scenario, args.planner, args.time, args.speed)
        planner = req.planner
        if args.spline == "cubic" and planner != "spline":
            raise ValueError(f"--spline cubic goes with the spline planner, not {planner!r}")
        planned = plan(planner, req.waypoints.positions, params, time_s=req.time_s, speed_m_s=req.speed_m_s,
                       yaws_rad=req.waypoints.yaws, cubic=args.spline == "cubic")
    except (InfeasibleRequest, NoFeasiblePlan) as exc:
        return fail(f"plan refused: {exc}", 1)
    except (ParamError, ValueError) as exc:
        return fail(str(exc))

    prepare_kernels("sitl run")
    prepare_vehicle_kernels("sitl run")
    result = run_closed_loop(
        args.controller, planned.trajectory, params, rate_hz=args.rate, mass_scale=args.mass_scale,
        inertia_scale=args.inertia_scale, noise=SensorNoise() if args.noise == "on" else SensorNoise.off(),
        delay_compensation=args.delay_comp == "on", seed=args.seed, weights=config.weights(args.controller),
    )
    summary = result.summary()
    if args.plot:
        from sitl.plots import plot_run

        try:
            plot_run(result, args.plot, f"{args.controller} on {args.scenario} ({planner})")
        except (OSError, ValueError) as exc:
            print(f"sitl run: cannot write the plot {args.plot}: {exc}", file=sys.stderr)
            return 2
    if args.json:
        print(json.dumps({**summary, "controller": args.controller, "scenario": args.scenario,
                          "planner": planner, "spline": args.spline if planner == "spline" else None,
                          "plan_feasible": planned.report.feasible}, indent=2))
    else:
        shape = f"{planner}, {args.spline}" if planner == "spline" else planner
        print(f"Closed loop: {args.controller} on {args.scenario} ({shape}, {planned.report.duration_s:.2f} s, "
              f"plan {'feasible' if planned.report.feasible else 'INFEASIBLE'}), {args.rate:g} Hz, "
              f"noise {args.noise}, delay compensation {args.delay_comp}, mass x{args.mass_scale:g}, "
              f"inertia x{args.inertia_scale:g}")
        rows = [
            ("completed", "yes" if summary["completed"] else f"NO: {summary['reason']}"),
            ("position RMSE", (f"{summary['rmse_m'] * 100:.2f} cm (x {summary['rmse_axis_m'][0] * 100:.2f}, "
                              f"y {summary['rmse_axis_m'][1] * 100:.2f}, z {summary['rmse_axis_m'][2] * 100:.2f})")),
            ("max error", f"{summary['max_error_m'] * 100:.2f} cm"),
            ("final error", f"{summary['final_error_m'] * 100:.2f} cm"),
            ("rotor saturation", f"{summary['saturation_fraction'] * 100:.1f} % of ticks"),
            ("peak tilt", f"{summary['peak_tilt_deg']:.1f} deg"),
            ("peak rotor speed", f"{summary['peak_rotor_speed_rad_s']:.1f} rad/s"),
            ("control step", f"{summary['step_us_median']:.0f} us median, {summary['step_us_p99']:.0f} us p99"),
            ("real-time factor", f"{summary['real_time_factor']:.1f} x"),
        ]
        if args.plot:
            rows.append(("figure", args.plot))
        for name, value in rows:
            print(f"  {name:<18} {value}")
    return 0 if summary["completed"] else 1


def _serve(args: argparse.Namespace) -> int:
    import numpy as np

    from flightstack.estimation.noise import SensorNoise
    from flightstack.mission.scenarios import flight_request
    from flightstack.mission.wpl import WaypointFileError
    from flightstack.process import load_link_kernels, pin_to_cpu, stop_on_signals, stop_with_supervisor
    from flightstack.trajectory.yaw import initial_yaw
    from sitl.impairment import LinkImpairment
    from sitl.processes import READY
    from sitl.server import SitlServer
    from sitl.world import World

    stop_with_supervisor()
    try:
        if args.cpu is not None:
            pin_to_cpu(args.cpu)
        params = vehicle_params(args.config)
        yaw = 0.0
        if args.start:
            start = np.array([float(v) for v in args.start.split(",")])
            if start.shape != (3,) or not np.all(np.isfinite(start)):
                raise ValueError(f"--start must be X,Y,Z in metres, got {args.start!r}")
        else:  # where the vehicle's trajectory through this mission starts
            wps = flight_request(args.mission or args.scenario).waypoints
            start, yaw = wps.positions[0], initial_yaw(wps.yaws)
        if not (args.rate > 0 and args.timeout > 0 and args.mass_scale > 0 and args.inertia_scale > 0):
            raise ValueError("--rate, --timeout, --mass-scale and --inertia-scale must be positive")
        prepare_kernels("sitl serve")  # before the port opens: a vehicle waiting on it never sees a compile
        load_link_kernels("sitl serve")
        world = World(params, start, yaw, mass_scale=args.mass_scale, inertia_scale=args.inertia_scale,
                      noise=SensorNoise() if args.noise == "on" else SensorNoise.off(), seed=args.seed,
                      airborne=args.airborne)
        impairment = LinkImpairment(args.link_latency * 1e-3, args.link_jitter * 1e-3, args.link_drop, args.seed)
        nav, battery = _nav_and_battery(args, params)
        server = SitlServer(world, port=args.port, rate_hz=args.rate, timeout_s=args.timeout,
                            on_timeout=args.on_timeout, duration_s=args.duration, log_path=args.log,
                            realtime=args.realtime, impairment=impairment, timing_log_path=args.timing_log,
                            nav=nav, battery=battery)
    except (ParamError, WaypointFileError, ValueError, OSError) as exc:
        print(f"sitl serve: {exc}", file=sys.stderr)
        return 2

    stop_on_signals()
    try:
        mode = "real time" if args.realtime else "lockstep"
        print(f"sitl serve: {mode} on 127.0.0.1:{server.port} at {args.rate:g} Hz, {READY}",
              file=sys.stderr, flush=True)
        stats = server.serve()
    except KeyboardInterrupt as exc:
        print(f"sitl serve: stopped ({exc or 'SIGINT'}) after {server.stats.ticks} ticks", file=sys.stderr)
        return 0
    finally:
        server.close()
    print(f"sitl serve: {stats.reason}: {stats.ticks} ticks ({stats.ticks / args.rate:.2f} s simulated) in "
          f"{stats.wall_s:.2f} s; late {stats.late}, duplicate {stats.duplicates}, bad {stats.bad_commands}, "
          f"timeouts {stats.timeouts}", file=sys.stderr)
    if stats.timing:
        t = stats.timing
        print(f"sitl serve: real time: period error p50 {t['period_error_us_p50']:.0f} us, p99 "
              f"{t['period_error_us_p99']:.0f} us, max {t['period_error_us_max']:.0f} us; overruns {t['overruns']}; "
              f"missed answers {stats.missed}; spinning {t['spin_fraction'] * 100:.1f} % (margin "
              f"{t['spin_margin_us']:.0f} us); compute p50 {t['compute_us_p50']:.0f} us; answer latency p50 "
              f"{t['latency_us_p50']:.0f} us, p99 {t['latency_us_p99']:.0f} us", file=sys.stderr)
    if args.json:
        print(json.dumps({"reason": stats.reason, "ticks": stats.ticks, "late": stats.late,
                          "duplicates": stats.duplicates, "bad_commands": stats.bad_commands,
                          "timeouts": stats.timeouts, "missed": stats.missed, "wall_s": stats.wall_s,
                          "timing": stats.timing}, indent=2))
    return 0 if stats.reason in ("the vehicle finished", "duration reached") else 1


def _nav_and_battery(args: argparse.Namespace, params):
    """``sitl serve``'s GPS, magnetometer and barometer, and battery, from its options (None: off)."""
    import numpy as np

    from sitl.battery import Battery, BatteryParams
    from sitl.nav_sensors import NavSensors, NavSensorSettings, parse_fault

    faults = tuple(parse_fault(text) for text in args.fail or [])
    home = tuple(float(v) for v in args.home.split(","))
    if len(home) != 3 or not all(math.isfinite(v) for v in home) or abs(home[0]) > 90 or abs(home[1]) > 180:
        raise ValueError(f"--home must be LAT,LON,ALT (degrees, degrees, metres AMSL), got {args.home!r}")
    nav = None
    if args.nav_sensors == "on":
        noise = {} if args.noise == "on" else {"gps_horizontal_std_m": 0.0, "gps_vertical_std_m": 0.0,
                                               "gps_velocity_std_m_s": 0.0, "mag_std_gauss": 0.0, "baro_std_hpa": 0.0}
        nav = NavSensors(NavSensorSettings(home_lla=home, faults=faults, **noise),
                         np.random.default_rng([args.seed, 1]))  # its own stream: the plant's and IMU's stay as they were
    elif faults:
        raise ValueError("--fail needs the navigation sensors (--nav-sensors on)")
    battery = None
    if args.battery == "on":
        if not 0.0 < args.battery_soc <= 1.0:
            raise ValueError(f"--battery-soc must be a state of charge in (0, 1], got {args.battery_soc!r}")
        battery = Battery(params, BatteryParams(capacity_mah=args.battery_capacity), initial_soc=args.battery_soc)
    return nav, battery


def lockstep_flight(scenario: str, controller: str, extra: list[str] | None = None,
                    timeout_s: float = 600.0, airborne: bool = False, echo=None) -> tuple[dict, str]:
    """Fly ``scenario`` from the ground (or ``airborne``, from a hover at its first waypoint)
    with ``sitl serve`` and ``flightstack run`` in lockstep.

    Returns (the vehicle's JSON summary, the sitl's last line); ``echo(line)`` gets both processes' compile lines."""
    from sitl.processes import fly_both, last_lines, lockstep_cpu

    start = ["--airborne"] if airborne else []
    cpu = ["--cpu", str(lockstep_cpu())]  # the two take turns: one CPU hands over fastest
    done = fly_both(["--scenario", scenario, *start, *cpu], ["--scenario", scenario, "--controller", controller,
                                                             "--autostart", "--json", *start, *cpu, *(extra or [])],
                    timeout_s, echo=echo)
    if done.vehicle_code not in (0, 3) or not done.vehicle_out.strip():
        raise RuntimeError(f"the vehicle failed (status {done.vehicle_code}):\n{last_lines(done.vehicle_err)}\n"
                           f"  sitl serve (status {done.sitl_code}):\n{last_lines(done.sitl_err)}")
    lines = [ln for ln in done.sitl_err.strip().splitlines() if ln]
    return json.loads(done.vehicle_out), lines[-1] if lines else ""


def _demo(args: argparse.Namespace) -> int:
    print(f"sitl demo: {args.scenario} with {args.controller}: sitl serve and flightstack run in lockstep "
          "over MAVLink HIL on loopback ...", file=sys.stderr, flush=True)
    try:
        summary, sitl_line = lockstep_flight(args.scenario, args.controller,
                                             echo=lambda line: print(line, file=sys.stderr, flush=True))
    except (RuntimeError, OSError, ValueError) as exc:
        print(f"sitl demo: {exc}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        for event in summary["events"]:
            print(f"  t = {event['time_s']:7.3f} s  {event['event']}")
        print(f"  {summary['reason']}: {summary['flown_s']:.2f} s flown in {summary['wall_s']:.2f} s "
              f"({summary['flown_s'] / summary['wall_s']:.1f}x real time), {summary['ticks']} ticks")
        print(f"  RMSE of the measured position against the reference: {summary['rmse_m'] * 100:.2f} cm")
        print(f"  vehicle compute per tick: {summary['compute_us_median']:.0f} us median, "
              f"{summary['compute_us_p99']:.0f} us p99")
        print(f"  {sitl_line}")
    return summary["status"]


def _timing(args: argparse.Namespace) -> int:
    from sitl.timing import measure, plot_report, print_report

    problems = [f"--{name} must be positive" for name in ("rate", "duration") if not getattr(args, name) > 0]
    if not (args.link_latency >= 0 and args.link_jitter >= 0 and 0 <= args.link_drop < 1):
        problems.append("--link-latency and --link-jitter must be >= 0 and --link-drop in [0, 1)")
    if problems:
        print(f"sitl timing: {'; '.join(problems)}", file=sys.stderr)
        return 2

    def progress(elapsed_s: float) -> None:
        if not args.json:
            print(f"\rsitl timing: {elapsed_s:4.0f} s elapsed; the flight lasts {args.duration:g} s in real time",
                  end="", file=sys.stderr, flush=True)

    try:
        report = measure(args.mission or args.scenario, args.controller, args.rate, args.duration, args.link_latency,
                         args.link_jitter, args.link_drop, args.seed, args.vehicle_clock, progress=progress)
    except (RuntimeError, OSError, ValueError) as exc:
        print(f"\nsitl timing: {exc}", file=sys.stderr)
        return 1
    if not args.json:
        print(file=sys.stderr)
    if args.plot:
        try:
            plot_report(report, args.plot)
        except (OSError, ValueError) as exc:
            print(f"sitl timing: cannot write the plot {args.plot}: {exc}", file=sys.stderr)
            return 2
    if args.json:
        print(json.dumps(report.summary(), indent=2))
    else:
        print_report(report)
        if args.plot:
            print(f"  figure: {args.plot}")
    return 0 if report.vehicle["status"] == 0 else 1


def _plant_arguments(p: argparse.ArgumentParser) -> None:
    """The options of a simulated flight's plant side, the same for ``run`` and ``serve``."""
    p.add_argument("--rate", type=float, default=250.0, metavar="HZ", help="loop and sensor rate [Hz] (default 250)")
    p.add_argument("--seed", type=int, default=0, metavar="N", help="noise seed (default 0)")
    p.add_argument("--noise", choices=("on", "off"), default="on", help="sensor noise (default on)")
    p.add_argument("--mass-scale", type=float, default=1.0, metavar="S", help="true mass / model mass")
    p.add_argument("--inertia-scale", type=float, default=1.0, metavar="S", help="true inertia / model inertia")
    p.add_argument("--config", metavar="FILE", help="configuration TOML file: its [vehicle] (the model; the plant is "
                   "scaled) and, for run, its [controller.NAME] weights")


def _link_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--link-latency", type=float, default=0.0, metavar="MS",
                   help="real time: delay every datagram, each way, by this much [ms]")
    p.add_argument("--link-jitter", type=float, default=0.0, metavar="MS",
                   help="real time: and by a uniform random 0..MS on top [ms]")
    p.add_argument("--link-drop", type=float, default=0.0, metavar="P",
                   help="real time: lose each datagram with this probability")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="sitl", description="The plant: truth dynamics, sensors, simulators.")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser(
        "openloop",
        help="fly the truth plant open loop with the flatness map's rotor speeds and report the drift",
    )
    p.add_argument("--duration", type=float, default=3.0, metavar="S", help="flight time [s] (default 3)")
    p.add_argument("--rate", type=float, default=250.0, metavar="HZ", help="command rate [Hz] (default 250)")
    p.add_argument("--lead", type=float, default=None, metavar="S",
                   help="command lead [s] (default: the rotor time constant at hover)")
    p.add_argument("--torque-model", choices=["exact", "thesis"], default="exact",
                   help="flatness torques: exact (corrected W, gyroscopic term; default) or thesis "
                   "(eq. 1.2 as printed, to see docs/errata.md items 2-3 in flight)")
    p.add_argument("--config", metavar="FILE", help="vehicle parameter TOML file")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--plot", metavar="FILE.png", help="write a figure: path, error, rotor speeds")
    p.set_defaults(func=_openloop)

    p = sub.add_parser("run", help="fly a scenario in closed loop with a controller, in process, and report errors")
    p.add_argument("--controller", default="successive", help="successive, lqg, feedback_lin or geometric")
    p.add_argument("--scenario", default="spiral", help="spiral or linear63")
    p.add_argument("--planner", choices=PLANNER_NAMES[1:], help="default: the scenario's own")
    req = p.add_mutually_exclusive_group()
    req.add_argument("--speed", type=float, metavar="V", help="spline cruise speed [m/s] (else mean speed)")
    req.add_argument("--time", type=float, metavar="T", help="total time [s]")
    p.add_argument("--spline", choices=("quintic", "cubic"), default="quintic",
                   help="the spline planner's path: the C4 quintic (default) or the thesis's cubic (C2 only)")
    p.add_argument("--delay-comp", choices=("on", "off"), default="on", help="one-step delay compensation")
    _plant_arguments(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--plot", metavar="FILE.png", help="write a figure: path, error per axis, rotor speeds, tilt")
    p.set_defaults(func=_run)

    p = sub.add_parser("serve", help="the plant process: truth plant and sensors behind MAVLink HIL on UDP (lockstep)")
    p.add_argument("--port", type=int, default=4560, help="UDP port on 127.0.0.1 (default 4560)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--scenario", default="spiral",
                       help="start below (or with --airborne at) this scenario's first waypoint (default spiral)")
    where.add_argument("--mission", metavar="FILE", help="start below (or at) this waypoint file's first waypoint")
    where.add_argument("--start", metavar="X,Y,Z", help="start position [m] ENU (on the ground: Z is not used)")
    p.add_argument("--airborne", action="store_true",
                   help="start hovering at the start point, rotors at hover speed (default: resting on the ground "
                        "below it, rotors stopped)")
    _plant_arguments(p)
    p.add_argument("--timeout", type=float, default=2.0, metavar="S", help="wait for an answer this long (2 s)")
    p.add_argument("--on-timeout", choices=("stop", "wait"), default="stop", help="after a timeout (default stop)")
    p.add_argument("--duration", type=float, metavar="S", help="stop after this much simulated time")
    p.add_argument("--realtime", action="store_true", help="tick on the wall clock instead of in lockstep")
    p.add_argument("--log", metavar="FILE.csv", help="truth log (see sitl/server.py for the columns)")
    _link_arguments(p)
    p.add_argument("--cpu", type=int, metavar="N",
                   help="run on CPU N only (lockstep: give the vehicle the same one; see docs/results.md)")
    p.add_argument("--timing-log", metavar="FILE.csv",
                   help="real time: per tick the period error, compute time and answer latency [us]")
    p.add_argument("--json", action="store_true", help="print the statistics as one JSON object on stdout")
    p.add_argument("--home", default="47.397742,8.545594,488.0", metavar="LAT,LON,ALT",
                   help="where the GPS puts world ENU (0, 0, 0) [deg, deg, m AMSL] (default PX4 SITL's, the "
                        "vehicle's default origin)")
    p.add_argument("--nav-sensors", choices=("on", "off"), default="on",
                   help="simulate the GPS (HIL_GPS), magnetometer and barometer (default on)")
    p.add_argument("--fail", action="append", metavar="SENSOR@START[-END]",
                   help="fail a sensor over a span of simulated time [s]: gps (gone), gps-fix (no fix), mag, baro, "
                        "battery (its monitor); e.g. gps@20 or mag@5-15; repeatable")
    p.add_argument("--battery", choices=("on", "off"), default="on", help="simulate the battery (default on)")
    p.add_argument("--battery-capacity", type=float, default=850.0, metavar="MAH",
                   help="battery capacity [mAh] (default 850, about 12 min of hover)")
    p.add_argument("--battery-soc", type=float, default=1.0, metavar="F",
                   help="state of charge at the start, (0, 1] (default 1: full)")
    p.set_defaults(func=_serve)

    p = sub.add_parser("timing", help="fly in real time through both processes and report the loop's timing")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--scenario", default="spiral", help="spiral or linear63 (default spiral)")
    where.add_argument("--mission", metavar="FILE", help="a QGC WPL 110 waypoint file")
    p.add_argument("--controller", default="successive", help="successive, lqg, feedback_lin or geometric")
    p.add_argument("--rate", type=float, default=250.0, metavar="HZ", help="loop rate of both (default 250)")
    p.add_argument("--duration", type=float, default=20.0, metavar="S", help="flight time [s] (default 20)")
    p.add_argument("--seed", type=int, default=0, metavar="N", help="noise and link seed (default 0)")
    p.add_argument("--vehicle-clock", choices=("sensors", "own"), default="sensors",
                   help="the vehicle answers each sample as it arrives (default), or ticks on its own monotonic clock "
                        "(two free-running clocks: a study of their phase offset)")
    _link_arguments(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--plot", metavar="FILE.png", help="histograms of the period error and the latency")
    p.set_defaults(func=_timing)

    p = sub.add_parser("reproduce", help="fly every study of the thesis's chapter 4 on all cores and write a report "
                       "that judges each of its claims (report.md, report.html)")
    from sitl.reproduce import add_arguments as reproduce_arguments
    from sitl.reproduce import run_command as reproduce

    reproduce_arguments(p)
    p.set_defaults(func=reproduce)

    p = sub.add_parser("sweep", help="Monte Carlo: fly the runs a spec draws (plant errors, wind, noise, delays) on "
                       "every core or a dask cluster, and write a table and a report")
    from sitl.sweep import add_arguments as sweep_arguments
    from sitl.sweep import run_command as sweep

    sweep_arguments(p)
    p.set_defaults(func=sweep)

    p = sub.add_parser("demo", help="fly a scenario through both processes in lockstep and print the summary")
    p.add_argument("--scenario", default="spiral", help="spiral or linear63 (default spiral)")
    p.add_argument("--controller", default="successive", help="successive, lqg, feedback_lin or geometric")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_demo)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
