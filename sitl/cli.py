"""``sitl`` command line: the plant's tools. Subcommands grow with the stack.

    sitl openloop [--duration S] [--rate HZ] [--lead S] [--torque-model exact|thesis]
                  [--config FILE] [--json] [--plot FILE.png]
"""

from __future__ import annotations

import argparse
import json
import sys

from flightstack.params import ParamError, VehicleParams, load_vehicle_params
from flightstack.trajectory.analytic import Sinusoid


def _openloop(args: argparse.Namespace) -> int:
    try:
        params = load_vehicle_params(args.config) if args.config else VehicleParams()
    except ParamError as exc:
        print(f"sitl openloop: {exc}", file=sys.stderr)
        return 2
    if not (args.duration > 0 and args.rate > 0):
        print("sitl openloop: --duration and --rate must be positive", file=sys.stderr)
        return 2
    from flightstack.model.flatness import FlatnessMap
    from sitl.openloop import fly_open_loop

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
                   "(eq. 1.2 as printed, to see ERRATA 2-3 in flight)")
    p.add_argument("--config", metavar="FILE", help="vehicle parameter TOML file")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--plot", metavar="FILE.png", help="write a figure: path, error, rotor speeds")
    p.set_defaults(func=_openloop)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
