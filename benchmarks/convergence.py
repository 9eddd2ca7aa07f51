"""Step-size study of the truth plant: ``python -m benchmarks.convergence``.

Flies 10 s of the flatness rotor speeds of the 45-degree sinusoid at 250 Hz, open loop,
with several sub-step grids (h_min [s], growth, h_max [s]) and with each grid halved,
and prints how far the final positions of the two runs lie apart, with the cost.
"""

from __future__ import annotations

import time

import numpy as np

from flightstack.model.attitude import quat_from_euler
from flightstack.model.flatness import FlatnessMap
from flightstack.params import VehicleParams
from flightstack.trajectory.analytic import Sinusoid
from sitl.plant import DEFAULT_GRID, Plant

GRIDS = [(2.5e-4, 1.0, 2.5e-4), (1.25e-4, 1.0, 1.25e-4), (3e-5, 0.3, 1e-3), (1.5e-5, 0.15, 5e-4), DEFAULT_GRID]


def flight(grid, commands, r0, params):
    plant = Plant(params, grid=grid)
    plant.reset(r0.sample.pos, r0.sample.vel, quat_from_euler(r0.euler), r0.body_rate, r0.rotor_speed)
    t0 = time.perf_counter()
    for cmd in commands:
        for _ in range(4):
            plant.step(cmd, 1000)
    return plant.pos, time.perf_counter() - t0


def main() -> int:
    p = VehicleParams()
    fm, traj = FlatnessMap(p), Sinusoid(duration=10.0)
    commands = [fm.reference(traj.sample(k * 0.004 + 0.002)).rotor_speed for k in range(2500)]
    r0 = fm.reference(traj.sample(0.0))
    print(f"{'grid (h_min s, growth, h_max s)':<36} {'|p(h) - p(h/2)| m':>18} {'real time x':>12}")
    for grid in GRIDS:
        a, wall = flight(grid, commands, r0, p)
        b, _ = flight(tuple(g / 2 for g in grid), commands, r0, p)
        tag = "  (default)" if grid == DEFAULT_GRID else ""
        print(f"{grid!s:<36} {np.linalg.norm(a - b):>18.3e} {10.0 / wall:>12.0f}{tag}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
