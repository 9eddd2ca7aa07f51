"""``flightstack`` command line: the vehicle's tools. Subcommands grow with the stack.

    flightstack params [--config FILE] [--json] [--toml]
"""

from __future__ import annotations

import argparse
import json
import sys

from flightstack import __version__
from flightstack.params import ParamError, VehicleParams, field_info, load_vehicle_params, to_toml


def _params(args: argparse.Namespace) -> int:
    try:
        params = load_vehicle_params(args.config) if args.config else VehicleParams()
    except ParamError as exc:
        print(f"flightstack params: {exc}", file=sys.stderr)
        return 2
    if args.toml:
        sys.stdout.write(to_toml(params))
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
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
