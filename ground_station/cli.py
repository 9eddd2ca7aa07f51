"""``gcs`` command line. The MAVLink subcommands (mission, fly, param, log, plot) come with
the ground-station issue; today the command only reports its version and help."""

from __future__ import annotations

import argparse
import sys

from flightstack import __version__


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="gcs",
        description="Ground station for the flight stack. Mission, command and telemetry subcommands are "
        "not implemented yet.",
    )
    parser.add_argument("--version", action="version", version=f"gcs {__version__}")
    return parser


def main(argv: list[str] | None = None) -> int:
    build_parser().parse_args(argv)
    build_parser().print_help()
    return 0


if __name__ == "__main__":
    sys.exit(main())
