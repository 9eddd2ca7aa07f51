"""Planning results for the thesis's paths: ``python -m benchmarks.planning``.

For each scenario and planner: the fastest feasible plan (or the thesis's request), its
figures, and its worst utilization re-checked on a grid ten times finer than the plan's
own check (1 ms), which measures what the check's grid can miss. Thesis vehicle, default
limits (tilt 45 degrees, rotor band [0.1, 0.9] omega_max).

The ``legs`` planner also flies lawnmower surveys (``lawnmower``): ``survey`` is issue 12's
10 x 10 grid (rows along x, 2 m apart, altitudes 3, 4, 5 m in turn, 383 m of straight
legs), ``lawn10`` and ``lawn1000`` the same pattern with 1 and 100 rows, for the planning
time against the number of waypoints (the best of three runs; ``lawn1000`` is not
re-checked at 1 ms, a check of 1.4 million samples).

``--missions``: instead, each planner (spline, linear, minsnap, legs) plans surveys of 10, 100
and 1000 mission items through the vehicle's own path, ``plan_mission`` of MissionItems as the
vehicle plans an upload, at 5 m/s: the lawnmower ``survey`` of ``tests/ground_station/
test_large_mission.py`` (rows of 10 waypoints 2 m apart, flown back and forth, 3 m up). Each
row gives the planning time (the best of up to three runs, no more once 1 s is spent),
the plan's flight duration and path length, and the duration against the straight-leg time
(straight-leg length / 5 m/s).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from flightstack.mission.items import items_to_enu
from flightstack.mission.scenarios import load_scenario
from flightstack.mission.semantics import MissionRefused, plan_mission
from flightstack.params import VehicleParams
from flightstack.trajectory.feasibility import FeasibilityChecker, Limits
from flightstack.trajectory.planning import InfeasibleRequest, plan
from tests.ground_station.test_large_mission import survey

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
    ("spiral", "legs", {"speed_m_s": 4.0}),
    ("linear63", "legs", {"speed_m_s": 5.0}),
    ("survey", "legs", {"speed_m_s": 5.0, "radius_m": 2.0}),
    ("survey", "legs", {"speed_m_s": 5.0, "radius_m": 0.3}),
    ("survey", "legs", {"speed_m_s": 2.0, "radius_m": 2.0}),
    ("lawn10", "legs", {"speed_m_s": 5.0, "radius_m": 2.0}),
    ("lawn1000", "legs", {"speed_m_s": 5.0, "radius_m": 2.0}),
]
SURVEY_ROWS = {"lawn10": 1, "survey": 10, "lawn1000": 100}
"""the lawnmower scenarios: rows of 10 waypoints"""
FINE_CHECK_MAX_S = 500.0
"""plans longer than this [s] are not re-checked on the 1 ms grid"""
MISSION_PLANNERS = ("spline", "linear", "minsnap", "legs")
MISSION_SIZES = (10, 100, 1000)
MISSION_SPEED_M_S = 5.0


def lawnmower(rows: int, cols: int = 10, spacing_m: float = 2.0) -> np.ndarray:
    """Rows along x flown the same way, ``spacing_m`` apart in x and y, altitudes 3, 4, 5 m in turn."""
    return np.array([(spacing_m * c, spacing_m * r, 3.0 + (r * cols + c) % 3)
                     for r in range(rows) for c in range(cols)])


def waypoints(scenario: str) -> np.ndarray:
    if scenario in SURVEY_ROWS:
        return lawnmower(SURVEY_ROWS[scenario])
    return load_scenario(scenario)[1].positions


def run_case(scenario: str, planner: str, request: dict, params: VehicleParams) -> dict:
    pts = waypoints(scenario)
    args = {k: v for k, v in request.items() if k != "radius_m"}
    if "radius_m" in request:
        args["radii_m"] = np.full(len(pts), request["radius_m"])
    runs = []
    for _ in range(3 if planner == "legs" else 1):  # fast enough for the best of three
        t0 = time.perf_counter()
        try:
            result = plan(planner, pts, params, **args)
        except InfeasibleRequest as exc:
            return {"scenario": scenario, "planner": planner, "request": request, "refused": str(exc)}
        runs.append(time.perf_counter() - t0)
    seconds = min(runs)
    r = result.report
    fine = (FeasibilityChecker(params, Limits(grid_s=0.001)).check(result.trajectory)
            if result.trajectory.duration <= FINE_CHECK_MAX_S else None)
    return {
        "scenario": scenario,
        "planner": planner + (" (cubic)" if request.get("cubic") else ""),
        "request": {k: v for k, v in request.items() if k != "cubic"},
        "plan_s": seconds,
        **r.summary(),
        "binding": r.worst.describe(),
        "utilization": r.worst.utilization,
        "utilization_1ms_grid": fine.worst.utilization if fine is not None else float("nan"),
        "waypoints": len(pts),
        "straight_m": float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()),
    }


def mission_case(planner: str, n: int, params: VehicleParams) -> dict:
    """Plan an ``n``-item survey (rows of 10) with ``planner`` as the vehicle plans an upload."""
    items = survey(n // 10, 10)
    pts = items_to_enu(items, None)
    row = {"planner": planner, "items": n, "straight_m": float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())}
    runs = []
    while len(runs) < 3 and sum(runs) < 1.0:  # the best of three, fewer for a plan that takes a second
        t0 = time.perf_counter()
        try:
            planned = plan_mission(items, params, planner, MISSION_SPEED_M_S)
        except MissionRefused as exc:
            return {**row, "plan_s": time.perf_counter() - t0, "refused": str(exc)}
        runs.append(time.perf_counter() - t0)
    return {**row, "plan_s": min(runs), "runs": len(runs), "duration_s": planned.duration_s,
            "length_m": planned.length_m, "notes": list(planned.notes)}


def print_missions(rows: list[dict]) -> None:
    print(f"Surveys planned as the vehicle plans an upload (plan_mission, {MISSION_SPEED_M_S:g} m/s): rows of 10 "
          "waypoints 2 m apart, back and forth, 3 m up")
    head = (f"{'planner':<8} {'items':>5} {'plan [s]':>9} {'runs':>4} {'T [s]':>8} {'L [m]':>8} {'straight [m]':>12} "
            f"{'T / straight-leg time':>21} {'notes':>5}")
    print(head)
    print("-" * len(head))
    for row in rows:
        start = f"{row['planner']:<8} {row['items']:>5} {row['plan_s']:>9.3f}"
        if "refused" in row:
            print(f"{start}      refused: {row['refused']}")
            continue
        straight_s = row["straight_m"] / MISSION_SPEED_M_S
        print(f"{start} {row['runs']:>4} {row['duration_s']:>8.1f} {row['length_m']:>8.1f} {row['straight_m']:>12.1f} "
              f"{row['duration_s'] / straight_s:>21.2f} {len(row['notes']):>5}")
    for row in rows:
        for note in row.get("notes", []):
            print(f"  note, {row['planner']}, {row['items']} items: {note}")


def knot_rate_jump(params: VehicleParams, cubic: bool) -> float:
    """Largest change of the flatness body-rate reference across a knot (docs/errata.md item 11: the cubic's
    jerk jumps)."""
    from flightstack.model.flatness import FlatnessMap

    traj = plan("spline", load_scenario("spiral")[1].positions, params, speed_m_s=4.0, cubic=cubic).trajectory
    knots = traj.knot_times()[1:-1]
    fm = FlatnessMap(params)
    before, after = fm.reference(traj.sample(knots - 1e-7)), fm.reference(traj.sample(knots + 1e-7))
    return float(np.linalg.norm(after.body_rate - before.body_rate, axis=1).max())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.planning", description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="one JSON list instead of the table")
    parser.add_argument("--missions", action="store_true",
                        help="instead: surveys of 10, 100, 1000 mission items planned by each planner (plan_mission)")
    args = parser.parse_args(argv)
    params = VehicleParams()
    if args.missions:
        rows = []
        for planner in MISSION_PLANNERS:
            for n in MISSION_SIZES:
                rows.append(mission_case(planner, n, params))
                print(f"{planner}, {n} items: {rows[-1]['plan_s']:.3f} s", file=sys.stderr, flush=True)
        if args.json:
            print(json.dumps(rows, indent=2))
        else:
            print_missions(rows)
        return 0
    rows = [run_case(s, p, dict(req), params) for s, p, req in CASES]
    if args.json:
        print(json.dumps(rows, indent=2, default=float))
        return 0
    head = (f"{'scenario':<9} {'planner':<15} {'request':<18} {'T [s]':>7} {'L [m]':>7} {'v^ [m/s]':>8} "
            f"{'a^ [m/s2]':>9} {'tilt^':>6} {'rotor [rad/s]':>13} {'feas':>5} {'u':>6} {'u 1ms':>6} {'plan':>6}")
    print(head)
    print("-" * len(head))
    for row in rows:
        req = ",".join(f"{k.split('_')[0]}={v:g}" for k, v in row["request"].items()) or "fastest"
        if "refused" in row:
            print(f"{row['scenario']:<9} {row['planner']:<15} {req:<18} refused: {row['refused']}")
            continue
        print(f"{row['scenario']:<9} {row['planner']:<15} {req:<18} {row['duration_s']:>7.2f} {row['length_m']:>7.2f} "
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
    for row in rows:
        if row["scenario"] == "survey" and "refused" not in row:
            speed, radius = row["request"]["speed_m_s"], row["request"]["radius_m"]
            straight_s = row["straight_m"] / speed
            print(f"survey (10 x 10, {row['straight_m']:.0f} m of straight legs) at {speed:g} m/s, "
                  f"radius {radius:g} m: {row['duration_s']:.1f} s, {row['duration_s'] / straight_s:.2f} times the "
                  f"straight-leg time {straight_s:.1f} s")
    lawns = sorted((r for r in rows if r["scenario"] in SURVEY_ROWS and r["request"].get("radius_m") == 2.0
                    and r["request"].get("speed_m_s") == 5.0), key=lambda r: r["waypoints"])
    print("legs planning time (best of 3), lawnmower at 5 m/s, radius 2 m: "
          + ", ".join(f"{r['waypoints']} waypoints {r['plan_s']:.3f} s" for r in lawns))
    return 0


if __name__ == "__main__":
    sys.exit(main())
