"""Whole flights of two versions of the code, compared to the last bit: the check that a rewrite changed no flight.

    python scripts/golden_flights.py capture OUT.npz     # in each checkout (PYTHONPATH=that checkout)
    python scripts/golden_flights.py compare A.npz B.npz

``capture`` flies 16 flights in the in-process loop (``sitl/batch.py``): the spiral at 4 m/s, each of the four
controllers, sensor noise off and on (seed 3), straight and through the HIL link's bytes (``through_link=True``),
and keeps each flight's true positions and held rotor commands. ``compare`` prints, per array, the largest
difference and whether the two are bit for bit equal, then the worst; exit status 1 if any array differs in shape.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

CONTROLLERS = ("successive", "lqg", "feedback_lin", "geometric")


def capture(out: str) -> None:
    from flightstack.estimation.noise import SensorNoise
    from flightstack.mission.scenarios import thesis_flights
    from flightstack.params import VehicleParams
    from sitl.batch import run_closed_loop

    arrays = {}
    trajectory = thesis_flights(VehicleParams())["spiral4"]
    for name in CONTROLLERS:
        for noisy in (False, True):
            for link in (False, True):
                r = run_closed_loop(name, trajectory, noise=SensorNoise() if noisy else SensorNoise.off(), seed=3,
                                    through_link=link)
                key = f"{name}_{'noise' if noisy else 'clean'}_{'link' if link else 'direct'}"
                arrays[f"{key}_pos"], arrays[f"{key}_cmd"] = r.pos_m, r.rotor_cmd_rad_s
                print(f"{key}: RMSE {r.summary()['rmse_m'] * 1000:.4f} mm", flush=True)
    np.savez(out, **arrays)


def compare(a_path: str, b_path: str) -> int:
    a, b = np.load(a_path), np.load(b_path)
    worst, status = 0.0, 0
    for key in a.files:
        if key not in b.files or a[key].shape != b[key].shape:
            print(f"{key:40s} differs in shape")
            status = 1
            continue
        diff = float(np.nanmax(np.abs(a[key] - b[key]))) if a[key].size else 0.0
        worst = max(worst, diff)
        same = "bit for bit" if np.array_equal(a[key], b[key], equal_nan=True) else ""
        print(f"{key:40s} max |diff| {diff:.3e} {same}")
    print(f"worst {worst:.3e}")
    return status


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("capture").add_argument("out")
    p = sub.add_parser("compare")
    p.add_argument("a")
    p.add_argument("b")
    args = parser.parse_args(argv)
    if args.command == "capture":
        capture(args.out)
        return 0
    return compare(args.a, args.b)


if __name__ == "__main__":
    sys.exit(main())
