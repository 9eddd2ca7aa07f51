"""Performance table of the flight stack: ``python -m benchmarks.run``.

Each figure is the median over repeated runs on this machine, after a warm-up (JIT
compile or cache load excluded). Timings are measurements, never test assertions.

Rows:
* plant step: one ``Plant.step`` of 1 ms simulated time, the rotor command changing
  every 4 ms (a 250 Hz controller) or held (steady);
* plant, 4 ms call: one ``Plant.step`` over a whole 250 Hz control period;
* plant interpreted: the same kernels run by the Python interpreter
  (NUMBA_DISABLE_JIT=1, in a subprocess), the alternative to compiling;
* flatness map, trajectory sample and mixer: one call each.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

import numpy as np


def _median_us(fn, number: int, repeat: int = 5) -> float:
    fn()
    runs = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        runs.append((time.perf_counter() - t0) / number * 1e6)
    return statistics.median(runs)


def plant_rows(steps: int) -> dict[str, float]:
    from flightstack.params import VehicleParams
    from sitl.plant import Plant

    p = VehicleParams()
    wh = p.omega_hover_rad_s
    cmds = [np.full(4, wh) * (1 + 0.01 * np.sin(0.1 * k + np.arange(4))) for k in range(steps)]
    plant = Plant(p)

    def changing():
        plant.reset(pos=(0.0, 0.0, 100.0), rotor_speed=[wh] * 4)
        for k in range(steps):
            plant.step(cmds[k // 4], 1000)

    def steady():
        plant.reset(pos=(0.0, 0.0, 100.0), rotor_speed=[wh] * 4)
        for _ in range(steps):
            plant.step(cmds[0], 1000)

    def per_period():
        plant.reset(pos=(0.0, 0.0, 100.0), rotor_speed=[wh] * 4)
        for k in range(steps // 4):
            plant.step(cmds[k], 4000)

    us_change = _median_us(changing, 1) / steps
    us_steady = _median_us(steady, 1) / steps
    us_period = _median_us(per_period, 1) / (steps // 4)
    return {
        "plant_step_1ms_us": us_change,
        "plant_step_1ms_steady_us": us_steady,
        "plant_step_4ms_us": us_period,
        "plant_real_time_factor": 1000.0 / us_change,
        "plant_real_time_factor_4ms_calls": 4000.0 / us_period,
    }


def model_rows() -> dict[str, float]:
    from flightstack.model.flatness import FlatnessMap
    from flightstack.model.mixer import Mixer
    from flightstack.params import VehicleParams
    from flightstack.trajectory.analytic import Sinusoid

    p = VehicleParams()
    fm, mixer, traj = FlatnessMap(p), Mixer(p), Sinusoid()
    sample = traj.sample(0.7)
    torque = np.array([0.01, -0.02, 0.003])
    return {
        "flatness_us": _median_us(lambda: fm.reference(sample), 5000),
        "trajectory_sample_us": _median_us(lambda: traj.sample(0.7), 5000),
        "mixer_allocate_us": _median_us(lambda: mixer.allocate(5.0, torque), 5000),
    }


def interpreted_plant_us() -> float:
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1"}
    code = "import json; from benchmarks.run import plant_rows; print(json.dumps(plant_rows(400)))"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=600, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])["plant_step_1ms_us"]


ROWS = [
    ("plant step, 1 ms, command changing at 250 Hz", "plant_step_1ms_us", "us"),
    ("plant step, 1 ms, command held", "plant_step_1ms_steady_us", "us"),
    ("plant step, one 4 ms control period per call", "plant_step_4ms_us", "us"),
    ("plant real-time factor (1 ms calls)", "plant_real_time_factor", "x"),
    ("plant real-time factor (4 ms calls)", "plant_real_time_factor_4ms_calls", "x"),
    ("plant step, 1 ms, interpreted (NUMBA_DISABLE_JIT=1)", "plant_step_1ms_interpreted_us", "us"),
    ("flatness map evaluation", "flatness_us", "us"),
    ("trajectory sample (analytic sinusoid)", "trajectory_sample_us", "us"),
    ("mixer allocation (prioritized, saturating)", "mixer_allocate_us", "us"),
]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.run", description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    parser.add_argument("--quick", action="store_true", help="fewer steps (for a smoke run)")
    args = parser.parse_args(argv)
    steps = 2000 if args.quick else 20000
    results = {**plant_rows(steps), **model_rows()}
    results["plant_step_1ms_interpreted_us"] = interpreted_plant_us()
    if args.json:
        print(json.dumps(results, indent=2))
        return 0
    print(f"{'measurement':<54} {'value':>10}  unit")
    print("-" * 72)
    for label, key, unit in ROWS:
        print(f"{label:<54} {results[key]:>10.2f}  {unit}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
