"""Planners: waypoints and limits in, a checked trajectory out.

Four planners share one feasibility checker (``feasibility.py``):

* ``spline`` (thesis 3.1): a C4 quintic spline (or the thesis's cubic) flown with the
  ramp-cruise-ramp speed profile. Without a request it finds the highest cruise speed
  v_max for which the path flown at constant speed is feasible and a ramp into and out
  of it fits the path, then the shortest feasible ramp time t_s (both by bisection,
  docs/errata.md item 15); that is the thesis's algorithm. A fixed ``speed_m_s`` is flown as asked
  with the shortest ramp that keeps within the limits (or, when the cruise itself breaks
  them, that asks no more than the cruise does) and gets a verdict: the thesis flies its
  spiral at 4 and 6 m/s. A fixed ``time_s`` stretches the fastest plan in time (cruise
  slower, ramps longer, every demand lower).
* ``linear`` (thesis 3.2): straight segments, a stop at every waypoint. The total time
  is the request (``time_s``, or the path length over ``speed_m_s``) or, without one, the
  shortest feasible.
* ``minsnap`` (beyond the thesis): a minimum-snap polynomial through the waypoints
  without stopping. The ratios of the segment times minimize the snap cost (Mellinger
  and Kumar's allocation, ``minimum_snap.allocate_times``); then all segment times are
  scaled together: to the shortest feasible total time, or to the request.
* ``legs`` (beyond the thesis, ``legs.py``): straight legs at the cruise ``speed_m_s`` (an
  upper bound; 5 m/s without one), each corner rounded within its waypoint's acceptance
  radius (``radii_m``), a stop where the radius is 0 or a hold is given (``holds_s``), slower
  where the corners and the limits need it; the notes say when the cruise is not reached.
  It flies a speed, not a total time.

The shortest feasible time is reported to 0.01 s, rounded so that it passes the check
and 0.01 s less does not. A requested time that fails the check is refused with
``InfeasibleRequest``, whose message names the limit and gives the shortest feasible
time. Every search is a bisection on a bracket whose feasible end was checked.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from flightstack.params import VehicleParams
from flightstack.trajectory.base import Trajectory, validated_waypoints
from flightstack.trajectory.feasibility import FeasibilityChecker, FeasibilityReport, Limits
from flightstack.trajectory.legs import plan_legs
from flightstack.trajectory.minimum_snap import MinimumSnap, allocate_times
from flightstack.trajectory.piecewise_linear import PiecewiseLinear
from flightstack.trajectory.speed_profile import ConstantSpeed, RampCruise, time_at_distance
from flightstack.trajectory.spline import SplinePath, SplineTrajectory
from flightstack.trajectory.yaw import yaw_through

PLANNERS = ("spline", "linear", "minsnap", "legs")
REL_TOL = 1e-3
"""bisections stop when the bracket is this small relative to its feasible end"""
TIME_STEP_S = 0.01
"""resolution of the reported shortest feasible time [s]"""
LONGEST_S = 1e4
"""no plan is searched beyond this total time [s]"""
PARAMETER_GRID_M = 0.02
"""spline plans are checked at this spacing of the spline parameter (chord length) [m]"""
RAMP_SAMPLES = 201
"""and at this many equally spaced times on each ramp"""
SEARCH_RESERVE = 1e-3
"""the spline searches stop this fraction short of the limits: their constant-speed check
times a waypoint yaw profile differently from the final plan's"""
CUBIC_NOTE = ("the thesis's cubic is only C2 (docs/errata.md item 11): its jerk jumps at every waypoint, so the "
              "reference body rate jumps and torque and rotor speeds are impulses there, which no sampled check sees")


@dataclass(frozen=True)
class Plan:
    planner: str
    trajectory: Trajectory
    report: FeasibilityReport
    shortest_time_s: float | None
    """the shortest feasible total time for this path and planner, where it was searched"""
    notes: tuple[str, ...] = ()
    """what the user should know beyond the figures"""


class InfeasibleRequest(ValueError):
    """A request the vehicle cannot fly; refused before flight."""

    def __init__(self, message: str, report: FeasibilityReport, shortest_time_s: float | None):
        super().__init__(message)
        self.report = report
        self.shortest_time_s = shortest_time_s


class NoFeasiblePlan(ValueError):
    """Not even the slowest plan tried keeps within the limits."""


def plan(
    planner: str,
    waypoints,
    params: VehicleParams,
    limits: Limits | None = None,
    *,
    time_s: float | None = None,
    speed_m_s: float | None = None,
    yaws_rad=None,
    cubic: bool = False,
    radii_m=None,
    holds_s=None,
) -> Plan:
    """Plan with ``planner`` through ``waypoints`` (M, 3) world ENU; see the module docstring.

    ``radii_m`` and ``holds_s`` (M,), the waypoints' acceptance radii [m] and hold times [s], shape the
    ``legs`` planner's corners and stops; the other planners pass through every waypoint (within any
    radius) and take no holds.
    """
    if planner not in PLANNERS:
        raise ValueError(f"unknown planner {planner!r}; choose one of {', '.join(PLANNERS)}")
    if time_s is not None and speed_m_s is not None:
        raise ValueError("give a time or a speed, not both")
    if cubic and planner != "spline":
        raise ValueError("the cubic is a spline: it goes with the spline planner only")
    for name, value in (("time", time_s), ("speed", speed_m_s)):
        if value is not None and not (math.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a positive number, got {value!r}")
    if holds_s is not None and planner != "legs":
        raise ValueError("holds go with the legs planner only")
    pts = validated_waypoints(waypoints)
    checker = FeasibilityChecker(params, limits)
    yaw_for = yaw_through(yaws_rad)
    if planner == "legs":
        if time_s is not None:
            raise ValueError("the legs planner flies a cruise speed, not a total time: give a speed")
        trajectory, report, notes = plan_legs(pts, checker, speed_m_s, radii_m, holds_s, yaw_for)
        return Plan(planner, trajectory, report, None, notes)
    if planner == "spline":
        result = _plan_spline(SplinePath(pts, degree=3 if cubic else 5), checker, yaw_for, time_s, speed_m_s)
        return Plan(result.planner, result.trajectory, result.report, result.shortest_time_s,
                    (CUBIC_NOTE,) if cubic else ())
    length = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
    if speed_m_s is not None:
        time_s = length / speed_m_s
    if planner == "linear":
        def build(total: float) -> Trajectory:
            shape = PiecewiseLinear(pts, total)
            return PiecewiseLinear(pts, total, yaw=yaw_for(shape.starts))
    else:
        unit = MinimumSnap(pts, allocate_times(pts, 1.0))  # the snap-optimal ratios, total 1 s

        def build(total: float) -> Trajectory:
            return unit.scaled(total, yaw=yaw_for(unit.starts * total))
    return _plan_total_time(planner, build, checker, time_s, guess=length / 2.0)


def _plan_total_time(planner, build: Callable[[float], Trajectory], checker, time_s, guess: float) -> Plan:
    """Plans whose only free quantity is the total time (feasibility improves as it grows)."""
    def feasible(total: float) -> bool:
        return checker.check(build(total)).feasible

    shortest = _on_time_grid(feasible, _shortest(feasible, guess))
    if time_s is None:
        trajectory = build(shortest)
        return Plan(planner, trajectory, checker.check(trajectory), shortest)
    trajectory = build(time_s)
    report = checker.check(trajectory)
    if not report.feasible:
        raise InfeasibleRequest(
            f"a total time of {time_s:.4g} s is too short: {report.worst.describe()}; "
            f"the shortest feasible time is {shortest:.2f} s",
            report,
            shortest,
        )
    return Plan(planner, trajectory, report, shortest)


def _plan_spline(path: SplinePath, checker: FeasibilityChecker, yaw_for, time_s, speed_m_s) -> Plan:
    L = path.length
    # The check's samples: RAMP_SAMPLES uniform in time on each ramp, and the points every PARAMETER_GRID_M
    # of the spline parameter plus the sharpest point of every knot interval (dense in arc length where the
    # path turns hard), at the times the profile reaches them. The v_max search at constant speed sees the
    # same points, the t_s search the same ramps, so the final check repeats what the searches saw.
    rho = np.linspace(0.0, path.knots[-1], max(2, math.ceil(path.knots[-1] / PARAMETER_GRID_M)) + 1)
    s_grid = np.unique(path.arc_length(np.concatenate([rho, path.slowest_parameters])))

    def build(profile) -> SplineTrajectory:
        return SplineTrajectory(path, profile, yaw=yaw_for(time_at_distance(profile, path.knot_lengths)))

    def ramp_times(profile: RampCruise) -> np.ndarray:
        up = np.linspace(0.0, profile.ramp_time, RAMP_SAMPLES)
        ramp_distance = profile.v_max * profile.ramp_time / 2
        s = s_grid[(s_grid <= ramp_distance) | (s_grid >= L - ramp_distance)]
        return np.unique(np.concatenate([up, profile.duration - up, time_at_distance(profile, s)]))

    def full(profile: RampCruise) -> tuple[SplineTrajectory, FeasibilityReport]:
        trajectory = build(profile)
        times = np.unique(np.concatenate([ramp_times(profile), time_at_distance(profile, s_grid)]))
        return trajectory, checker.check(trajectory, times)

    def cruise(v: float) -> FeasibilityReport:
        return checker.check(build(ConstantSpeed(L, v)), s_grid / v)

    def ramps_fit(v: float, ts: float, allowed: float) -> bool:
        profile = RampCruise(L, v, ts)  # the cruise between the ramps was checked by cruise()
        return checker.check(build(profile), ramp_times(profile)).worst.utilization <= allowed * (1 - SEARCH_RESERVE)

    def ramp_time(v: float, allowed: float) -> float | None:
        """Shortest t_s whose ramps stay within ``allowed`` utilization; None if even L / v does not."""
        if not ramps_fit(v, L / v, allowed):
            return None
        return _bisect(lambda ts: ramps_fit(v, ts, allowed), L / v, 0.0)

    if speed_m_s is not None:
        allowed = max(1.0, cruise(speed_m_s).worst.utilization)
        ts = ramp_time(speed_m_s, allowed)
        trajectory, report = full(RampCruise(L, speed_m_s, ts if ts is not None else L / speed_m_s))
        return Plan("spline", trajectory, report, None)

    def fast_enough(v: float) -> bool:
        return cruise(v).worst.utilization <= 1 - SEARCH_RESERVE and ramps_fit(v, L / v, 1.0)

    v_max = _largest(fast_enough, 1.0)
    ts = ramp_time(v_max, 1.0)
    fastest = L / v_max + ts

    def stretched(total: float) -> RampCruise:
        """The fastest plan slowed down uniformly in time to ``total``."""
        return RampCruise(L, v_max * fastest / total, ts * total / fastest)

    shortest = _on_time_grid(lambda total: full(stretched(total))[1].feasible, fastest)
    trajectory, report = full(stretched(shortest if time_s is None else time_s))
    if time_s is not None and not report.feasible:
        raise InfeasibleRequest(
            f"a total time of {time_s:.4g} s is too short: {report.worst.describe()}; "
            f"the shortest feasible time is {shortest:.2f} s (cruise {v_max * fastest / shortest:.4g} m/s)",
            report,
            shortest,
        )
    return Plan("spline", trajectory, report, shortest)


def _bisect(ok: Callable[[float], bool], good: float, bad: float) -> float:
    """The boundary between a value where ``ok`` holds and one where it fails, returned on the good side."""
    while abs(good - bad) > REL_TOL * abs(good):
        mid = (good + bad) / 2
        good, bad = (mid, bad) if ok(mid) else (good, mid)
    return good


def _on_time_grid(feasible: Callable[[float], bool], found: float) -> float:
    """The smallest multiple of TIME_STEP_S that is feasible while one step less is not, near ``found``.

    From ``found`` rounded up, steps of 1, 2, 4, ... down find an infeasible multiple, then an integer
    bisection between the two: a few checks however far the search's tolerance left ``found`` off.
    """
    hi = math.ceil(found / TIME_STEP_S - 1e-9)
    if not feasible(hi * TIME_STEP_S):  # not monotone here: keep what the search verified
        return found
    gap = 1
    while hi - gap > 0 and feasible((hi - gap) * TIME_STEP_S):
        hi, gap = hi - gap, 2 * gap
    lo = max(hi - gap, 0)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (lo, mid) if feasible(mid * TIME_STEP_S) else (mid, hi)
    return round(hi * TIME_STEP_S, 10)


def _shortest(feasible: Callable[[float], bool], guess: float) -> float:
    """Shortest feasible total time, for a feasibility that improves with time."""
    hi = min(guess, LONGEST_S)
    while not feasible(hi):
        if hi >= LONGEST_S:
            raise NoFeasiblePlan(f"no total time up to {LONGEST_S:.0f} s keeps within the limits")
        hi = min(2.0 * hi, LONGEST_S)
    lo = hi / 2.0
    while feasible(lo):
        hi, lo = lo, lo / 2.0
        if lo < 1e-6:
            raise NoFeasiblePlan("every total time checks feasible: the path is too short to check")
    return _bisect(feasible, hi, lo)


def _largest(feasible: Callable[[float], bool], guess: float, floor: float = 1e-3, ceiling: float = 1e3) -> float:
    """Largest feasible speed, for a feasibility that degrades with speed."""
    lo = guess
    while not feasible(lo):
        lo /= 2.0
        if lo < floor:
            raise NoFeasiblePlan(f"not even {floor} m/s keeps within the limits on this path")
    hi = 2.0 * lo
    while feasible(hi):
        lo, hi = hi, 2.0 * hi
        if lo > ceiling:
            raise NoFeasiblePlan(f"every speed up to {ceiling:.0f} m/s checks feasible: the check cannot be right")
    return _bisect(feasible, lo, hi)
