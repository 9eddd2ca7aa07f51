"""Planners: waypoints and limits in, a checked trajectory out.

Three planners share one feasibility checker (``feasibility.py``):

* ``spline`` (thesis 3.1): a C4 quintic spline (or the thesis's cubic) flown with the
  ramp-cruise-ramp speed profile. Without a request it finds the highest feasible
  cruise speed v_max (the path flown at constant speed, bisection) and then the
  shortest feasible ramp time t_s (bisection; ERRATA 15). A fixed ``speed_m_s`` is
  flown as asked and gets a verdict (the thesis flies its spiral at 4 and 6 m/s): the
  ramp is then the shortest that asks no more of the vehicle than the cruise does.
  A fixed ``time_s`` slows the cruise until the total time is met.
* ``linear`` (thesis 3.2): straight segments, a stop at every waypoint. The total time
  is the request (``time_s``, or the path length over ``speed_m_s``) or, without one, the
  shortest feasible.
* ``minsnap`` (beyond the thesis): a minimum-snap polynomial through the waypoints
  without stopping. The ratios of the segment times minimize the snap cost (Mellinger
  and Kumar's allocation, ``minimum_snap.allocate_times``); then all segment times are
  scaled together: to the shortest feasible total time, or to the request.

A requested time that is too short (``linear``, ``minsnap``, ``spline`` with ``time_s``)
is refused with ``InfeasibleRequest``, whose message gives the shortest feasible time.
Every search is a bisection on a bracket whose feasible end was checked.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from flightstack.params import VehicleParams
from flightstack.trajectory.base import Trajectory, validated_waypoints
from flightstack.trajectory.feasibility import (
    FeasibilityChecker,
    FeasibilityReport,
    Limits,
    check_times,
)
from flightstack.trajectory.minimum_snap import MinimumSnap, allocate_times
from flightstack.trajectory.piecewise_linear import PiecewiseLinear
from flightstack.trajectory.speed_profile import (
    ConstantSpeed,
    RampCruise,
    time_at_distance,
)
from flightstack.trajectory.spline import SplinePath, SplineTrajectory
from flightstack.trajectory.yaw import yaw_through

PLANNERS = ("spline", "linear", "minsnap")
REL_TOL = 1e-3
"""bisections stop when the bracket is this small relative to its feasible end"""
PARAMETER_GRID_M = 0.02
"""spline plans are checked at this spacing of the spline parameter (chord length) [m]"""
RAMP_SAMPLES = 201
"""and at this many equally spaced times on each ramp"""
SEARCH_RESERVE = 1e-3
"""searches stop this fraction short of the limits, so that a final check on a differently
placed grid (a peak between samples) does not tip a plan found feasible over its limit"""


@dataclass(frozen=True)
class Plan:
    planner: str
    trajectory: Trajectory
    report: FeasibilityReport
    shortest_time_s: float | None
    """the shortest feasible total time for this path and planner, where it was searched"""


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
) -> Plan:
    """Plan with ``planner`` through ``waypoints`` (M, 3) world ENU; see the module docstring."""
    if planner not in PLANNERS:
        raise ValueError(f"unknown planner {planner!r}; choose one of {', '.join(PLANNERS)}")
    if time_s is not None and speed_m_s is not None:
        raise ValueError("give a time or a speed, not both")
    for name, value in (("time", time_s), ("speed", speed_m_s)):
        if value is not None and not (math.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a positive number, got {value!r}")
    pts = validated_waypoints(waypoints)
    checker = FeasibilityChecker(params, limits)
    yaw_for = yaw_through(yaws_rad)
    if planner == "spline":
        return _plan_spline(SplinePath(pts, degree=3 if cubic else 5), checker, yaw_for, time_s, speed_m_s)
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


def _fits(report: FeasibilityReport, allowed: float = 1.0) -> bool:
    """A search's test: within ``allowed`` utilization, less the reserve for grid differences."""
    return report.worst.utilization <= allowed * (1.0 - SEARCH_RESERVE)


def _round_up(seconds: float) -> float:
    """A time as people are told it: up to the next 0.01 s, so that asking for it succeeds."""
    return math.ceil(seconds * 100.0 - 1e-9) / 100.0


def _plan_total_time(planner, build: Callable[[float], Trajectory], checker, time_s, guess: float) -> Plan:
    """Plans whose only free quantity is the total time (feasibility improves as it grows)."""
    shortest = _round_up(_shortest(lambda total: _fits(checker.check(build(total))), guess))
    if time_s is None:
        trajectory = build(shortest)
        return Plan(planner, trajectory, checker.check(trajectory), shortest)
    trajectory = build(time_s)
    report = checker.check(trajectory)
    if not report.feasible:
        raise InfeasibleRequest(
            f"a total time of {time_s:.4g} s is too short: {report.worst.describe()}; "
            f"the shortest feasible time is {shortest:.4g} s",
            report,
            shortest,
        )
    return Plan(planner, trajectory, report, shortest)


def _plan_spline(path: SplinePath, checker: FeasibilityChecker, yaw_for, time_s, speed_m_s) -> Plan:
    L = path.length

    # The check's samples: RAMP_SAMPLES uniform in time on each ramp, and the points every PARAMETER_GRID_M
    # of the spline parameter (dense in arc length where the path turns sharply), at the times the profile
    # reaches them. The v_max search at constant speed sees the same points, the t_s search the same ramps,
    # so the final check repeats exactly what the searches saw.
    rho = np.linspace(0.0, path.knots[-1], max(2, math.ceil(path.knots[-1] / PARAMETER_GRID_M)) + 1)
    s_grid = path.arc_length(rho)

    def ramp_times(profile: RampCruise) -> np.ndarray:
        up = np.linspace(0.0, profile.ramp_time, RAMP_SAMPLES)
        s = s_grid[(s_grid <= profile.v_max * profile.ramp_time / 2) | (s_grid >= L - profile.v_max * profile.ramp_time / 2)]
        return np.unique(np.concatenate([up, profile.duration - up, time_at_distance(profile, s)]))

    def check_spline(profile) -> tuple[SplineTrajectory, FeasibilityReport]:
        trajectory = build(profile)
        times = np.unique(np.concatenate([ramp_times(profile), time_at_distance(profile, s_grid)]))
        return trajectory, checker.check(trajectory, times)

    def build(profile) -> SplineTrajectory:
        return SplineTrajectory(path, profile, yaw=yaw_for(time_at_distance(profile, path.knot_lengths)))

    def full(v: float, ts: float) -> tuple[SplineTrajectory, FeasibilityReport]:
        return check_spline(RampCruise(L, v, ts))

    def cruise(v: float) -> FeasibilityReport:
        return checker.check(build(ConstantSpeed(L, v)), s_grid / v)

    def ramp_time(v: float, allowed: float) -> float | None:
        """Shortest t_s whose ramps stay within ``allowed`` utilization; None if even L / v does not."""
        def ok(ts: float) -> bool:  # the cruise between the ramps was checked by cruise()
            profile = RampCruise(L, v, ts)
            return _fits(checker.check(build(profile), ramp_times(profile)), allowed)
        t_hi = L / v
        if not ok(t_hi):
            return None
        return _bisect(ok, t_hi, 0.0)

    if speed_m_s is not None:
        allowed = max(1.0, cruise(speed_m_s).worst.utilization)
        ts = ramp_time(speed_m_s, allowed)
        trajectory, report = full(speed_m_s, ts if ts is not None else L / speed_m_s)
        return Plan("spline", trajectory, report, None)

    v_max = _largest(lambda v: _fits(cruise(v)), 1.0)
    ts = ramp_time(v_max, 1.0)
    if ts is None:  # the path is too short to reach v_max and stop again: ramp straight into the stop
        v_max = _largest(lambda u: _fits(full(u, L / u)[1]), v_max)
        ts = L / v_max
    shortest = _round_up(L / v_max + ts)
    if time_s is None:
        trajectory, report = full(v_max, ts)
        return Plan("spline", trajectory, report, shortest)
    if time_s < shortest:
        v = 2 * L / time_s if time_s <= 2 * L / v_max else L / (time_s - ts)
        trajectory, report = full(v, min(ts, time_s / 2))
        raise InfeasibleRequest(
            f"a total time of {time_s:.4g} s is too short for this path: the fastest feasible spline plan "
            f"takes {shortest:.4g} s (cruise {v_max:.4g} m/s)",
            report,
            shortest,
        )

    def fits_in_time(v: float) -> bool:
        """Whether cruising at v with its shortest feasible ramp arrives within time_s."""
        ramp = ramp_time(v, 1.0)
        return ramp is not None and L / v + ramp <= time_s

    # the fastest cruise whose shortest feasible plan still fits in time_s; its ramp takes what is left
    v = _bisect(fits_in_time, v_max, L / time_s)
    ts = time_s - L / v
    if ts > L / v:  # no room to cruise at v: ramp up and straight down again, peaking at 2 L / time_s
        v, ts = 2 * L / time_s, time_s / 2
    trajectory, report = full(v, ts)
    return Plan("spline", trajectory, report, shortest)


def _bisect(ok: Callable[[float], bool], good: float, bad: float) -> float:
    """The boundary between a value where ``ok`` holds and one where it fails, returned on the good side."""
    while abs(good - bad) > REL_TOL * abs(good):
        mid = (good + bad) / 2
        good, bad = (mid, bad) if ok(mid) else (good, mid)
    return good


def _shortest(feasible: Callable[[float], bool], guess: float, limit: float = 1e6) -> float:
    """Shortest feasible total time, for a feasibility that improves with time."""
    hi = guess
    while not feasible(hi):
        hi *= 2.0
        if hi > limit:
            raise NoFeasiblePlan(f"no total time up to {limit:.0f} s keeps within the limits")
    lo = hi / 2.0
    while feasible(lo):
        hi, lo = lo, lo / 2.0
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
