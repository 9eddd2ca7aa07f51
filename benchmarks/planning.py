"""Planning results for the thesis's paths: ``python -m benchmarks.planning``.

For each scenario and planner: the fastest feasible plan (or the thesis's request), its
figures, and its worst utilization re-checked on a grid ten times finer than the plan's
own check (1 ms), which measures what the check's grid can miss. Thesis vehicle, default
limits (tilt 45 degrees, rotor band [0.1, 0.9] omega_max).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from flightstack.mission.scenarios import load_scenario
from flightstack.params import VehicleParams
from flightstack.trajectory.feasibility import FeasibilityChecker, Limits
from flightstack.trajectory.planning import InfeasibleRequest, plan

CASES = [
    ("spiral", "spline", {}),
    ("spiral", "spline", {"speed_m_s": 4.0}),
    ("spiral", "spline", {"speed_m_s": 6.0}),
    ("spiral", "spline", {"speed_m_s": 4.0, "cubic": True}),
    ("spiral", "linear", {}),
    ("spiral", "minsnap", {}),
    ("linear63", "linear", {}),
    ("linear63", "linear", {"time_s": 25.0}),
    ("linear63", "linear", {"time_s": 40.0}),
    ("linear63", "spline", {}),
    ("linear63", "minsnap", {}),
]


def run_case(scenario: str, planner: str, request: dict, params: VehicleParams) -> dict:
    pts = load_scenario(scenario)[1].positions
    t0 = time.perf_counter()
    try:
        result = plan(planner, pts, params, **request)
    except InfeasibleRequest as exc:
        return {"scenario": scenario, "planner": planner, "request": request, "refused": str(exc)}
    seconds = time.perf_counter() - t0
    r = result.report
    fine = FeasibilityChecker(params, Limits(grid_s=0.001)).check(result.trajectory)
    return {
        "scenario": scenario,
        "planner": planner + (" (cubic)" if request.get("cubic") else ""),
        "request": {k: v for k, v in request.items() if k != "cubic"},
        "plan_s": seconds,
        **r.summary(),
        "binding": r.worst.describe(),
        "utilization": r.worst.utilization,
        "utilization_1ms_grid": fine.worst.utilization,
    }


def knot_rate_jump(params: VehicleParams, cubic: bool) -> float:
    """Largest change of the flatness body-rate reference across a knot (ERRATA 11: the cubic's jerk jumps)."""
    from flightstack.model.flatness import FlatnessMap

    traj = plan("spline", load_scenario("spiral")[1].positions, params, speed_m_s=4.0, cubic=cubic).trajectory
    knots = traj.knot_times()[1:-1]
    fm = FlatnessMap(params)
    before, after = fm.reference(traj.sample(knots - 1e-7)), fm.reference(traj.sample(knots + 1e-7))
    return float(np.linalg.norm(after.body_rate - before.body_rate, axis=1).max())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.planning", description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="one JSON list instead of the table")
    args = parser.parse_args(argv)
    params = VehicleParams()
    rows = [run_case(s, p, dict(req), params) for s, p, req in CASES]
    if args.json:
        print(json.dumps(rows, indent=2, default=float))
        return 0
    head = (f"{'scenario':<9} {'planner':<15} {'request':<12} {'T [s]':>7} {'L [m]':>7} {'v^ [m/s]':>8} "
            f"{'a^ [m/s2]':>9} {'tilt^':>6} {'rotor [rad/s]':>13} {'feas':>5} {'u':>6} {'u 1ms':>6} {'plan':>6}")
    print(head)
    print("-" * len(head))
    for row in rows:
        req = ",".join(f"{k.split('_')[0]}={v:g}" for k, v in row["request"].items()) or "fastest"
        if "refused" in row:
            print(f"{row['scenario']:<9} {row['planner']:<15} {req:<12} refused: {row['refused']}")
            continue
        print(f"{row['scenario']:<9} {row['planner']:<15} {req:<12} {row['duration_s']:>7.2f} {row['length_m']:>7.2f} "
              f"{row['peak_speed_m_s']:>8.2f} {row['peak_accel_m_s2']:>9.2f} {row['peak_tilt_deg']:>6.1f} "
              f"{row['rotor_speed_min_rad_s']:>6.0f}..{row['rotor_speed_max_rad_s']:<5.0f} "
              f"{'yes' if row['feasible'] else 'NO':>5} {row['utilization']:>6.4f} {row['utilization_1ms_grid']:>6.4f} "
              f"{row['plan_s']:>5.2f}s")
    for cubic in (False, True):
        jump = knot_rate_jump(params, cubic)
        print(f"spiral at 4 m/s, {'cubic' if cubic else 'quintic'}: largest jump of the reference body rate "
              f"at a knot {jump:.3g} rad/s")
    lin = next(r for r in rows if r["scenario"] == "linear63" and r["planner"] == "linear" and not r["request"])
    ms = next(r for r in rows if r["scenario"] == "linear63" and r["planner"] == "minsnap")
    print(f"\nlinear63: minimum snap {ms['duration_s']:.2f} s against piecewise-linear {lin['duration_s']:.2f} s: "
          f"{100 * (1 - ms['duration_s'] / lin['duration_s']):.0f}% faster")
    return 0


if __name__ == "__main__":
    sys.exit(main())
