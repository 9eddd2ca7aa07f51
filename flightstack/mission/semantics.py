"""What a mission means: MAVLink mission items -> the flight the vehicle plans and flies.

Items are read in the order they are flown (``MissionItem``, ``items.py``; positions through
``items_to_enu``, world ENU, global frames about the local origin's geodetic position,
altitudes above it). The plan is a start point and steps: legs (``Segment``) and hovers
(``Hover``, where the last leg ended); each item is reported reached where it is passed.

* ``NAV_TAKEOFF``: the takeoff altitude (its z above home); the climb is vertical, its x, y
  are not used.
* ``NAV_WAYPOINT``: a point to fly through: param1 hold time [s] (a hold ends a leg: the
  vehicle stops there and hovers that long), param2 acceptance radius [m] (0: the default
  ``DEFAULT_RADIUS_M``; within it the item counts as reached), param4 yaw [deg, MAVLink
  heading] (NaN: the yaw mode's own, here: the previous yaw).
* ``NAV_LOITER_TIME``: a waypoint with a hold of param1 [s] (a multicopter loiters by hovering,
  PX4's ``MissionBlock::get_time_inside``); the default acceptance radius; the yaw it had.
* ``NAV_LOITER_UNLIM``: fly to the point and hover there until the operator commands something
  else: the mission goes no further (PX4's ``is_mission_item_reached`` is never true for it, so
  it stays the current item, never reached). Items after it are flown only from a set-current.
* ``NAV_DELAY`` and ``CONDITION_DELAY``: hover where the vehicle is (the last point) param1 [s]
  before the next leg. PX4 flies NAV_DELAY so (``MissionBlock``: reached at once, then
  ``time_inside``) and refuses CONDITION_DELAY (not in ``FeasibilityChecker::checkMissionItemValidity``);
  ArduPilot lets the flight go on and delays only the DO items after it. Here it delays the
  next leg, the MAVLink "delay mission state machine" read for a vehicle without DO actions.
* ``DO_CHANGE_SPEED``: param2 [m/s] the speed of the legs that follow (it ends a leg too, so
  the new speed is flown from a rest at the last waypoint); speed types 0 and 1 only (along
  the path), a climb or descent speed (2, 3) is refused.
* ``DO_JUMP``: param1 the target item, param2 the repeat count: the items from the target on
  are flown again that many more times (PX4's ``Mission::read_mission_item``: a jump is taken
  while its count of jumps taken is below the repeat count, then passed). The jumps are unrolled
  here, into the legs, up to ``MAX_FLOWN_ITEMS`` items flown; every item flown keeps its own seq,
  and a jump taken is reported where it is passed with the item the mission goes on at
  (``Waypoint.jump_to_seq``). A jump before the first waypoint is refused.
* camera and gimbal items (``items.SKIPPED_COMMANDS``): skipped, with a note per kind (the
  vehicle has no camera and no gimbal).
* ``NAV_LAND``: fly to its x, y at the last altitude, then land there; ``NAV_RETURN_TO_LAUNCH``:
  return to home and land. Either ends the mission: items after it are refused.

A mission without LAND, RTL or LOITER_UNLIM ends hovering at its last point. ``first_seq`` and
``last_seq`` plan the part of a mission from one item to another (MISSION_SET_CURRENT, and
MISSION_START's first and last items): the speed of the last DO_CHANGE_SPEED before the first
still holds, a NAV_TAKEOFF before it is done. Each leg (the points between two stops) is
planned with the vehicle's planner (``trajectory/planning.py``) at the leg's speed: the mean
speed for ``linear`` and ``minsnap`` (a total time of length / speed), the cruise speed for
``spline`` and for ``legs``, which also rounds each corner within its waypoint's acceptance
radius and already flies slower wherever the limits need it, so its plan is refused only when
even that is infeasible; a leg the planner cannot fly within the limits at any speed refuses
the whole mission, with the reason. A speed is an upper bound: a leg too fast for the
vehicle's limits at its speed is flown at the fastest speed within them, and the plan says so
in its ``notes``. Pure: no I/O, no clock.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from flightstack.mission.items import (
    CAMERA_COMMANDS,
    DELAY_COMMANDS,
    POSITION_COMMANDS,
    SKIPPED_COMMANDS,
    YAW_COMMANDS,
    MissionItem,
    enum_name,
    items_to_enu,
)
from flightstack.mission.wpl import heading_deg_to_yaw
from flightstack.params import VehicleParams
from flightstack.trajectory.base import Trajectory
from flightstack.trajectory.feasibility import Limits
from flightstack.trajectory.planning import InfeasibleRequest, NoFeasiblePlan, plan

DEFAULT_RADIUS_M = 0.3
"""acceptance radius [m] of a waypoint that gives 0"""
SAME_POINT_M = 1e-3
"""consecutive points closer than this [m] are one point"""
MAX_FLOWN_ITEMS = 1000
"""the most items a mission may fly with its DO_JUMPs unrolled: as many as a mission may hold
(``MissionLimits.max_items``), so that a mission with jumps plans no longer than the largest one without"""
END_COMMANDS = {mavlink.MAV_CMD_NAV_LAND: "land", mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH: "rtl",
                mavlink.MAV_CMD_NAV_LOITER_UNLIM: "loiter"}
"""the items a mission's flight ends at, and how it ends"""


DONE_WHEN_CURRENT = frozenset({mavlink.MAV_CMD_NAV_TAKEOFF, mavlink.MAV_CMD_DO_CHANGE_SPEED}) | SKIPPED_COMMANDS
"""items reached as soon as they are current: nothing is flown for them (a DO_CHANGE_SPEED is planned into the
legs; the takeoff is climbed before the mission's START, and in the air there is nothing to climb; the camera and
gimbal items are skipped); PX4's MissionBlock::is_mission_item_reached (src/modules/navigator/mission_block.cpp)
returns true for DO_CHANGE_SPEED and for each camera and gimbal item"""


class MissionRefused(ValueError):
    """A mission the vehicle will not fly; ``seq`` is the item at fault (None: the whole plan)."""

    def __init__(self, message: str, seq: int | None = None):
        super().__init__(message)
        self.seq = seq


@dataclass(frozen=True)
class Waypoint:
    """A mission item where it is reached."""

    seq: int
    """the mission item's seq"""
    pos: np.ndarray
    """[m] world ENU, (3,)"""
    yaw_rad: float
    """thesis yaw [rad]; NaN: none given"""
    radius_m: float
    """it is reached within this distance [m]"""
    jump_to_seq: int | None = None
    """a DO_JUMP taken: the item the mission goes on at (not the next one)"""


@dataclass(frozen=True)
class Segment:
    """One leg, flown from rest to rest."""

    trajectory: Trajectory
    waypoints: tuple[Waypoint, ...]
    """the items reached along the leg, in order, after its first point (which the step before, or the transit,
    reaches); several at one point are reached there one after the other"""


@dataclass(frozen=True)
class Hover:
    """A hover where the last step ended (or at the start): its items are reached as it begins, then it lasts."""

    hold_s: float
    waypoints: tuple[Waypoint, ...] = ()


@dataclass(frozen=True)
class PlannedMission:
    start: Waypoint
    """the first waypoint: the vehicle flies straight to it when the mission starts"""
    steps: tuple[Segment | Hover, ...]
    """what is flown from the start on, in order"""
    takeoff_alt_m: float | None
    """the NAV_TAKEOFF altitude [m] world ENU z (about the local origin), if the mission has one"""
    end: str
    """how the flight ends: "hold" (hover at the last point, done), "loiter" (hover there, not done:
    NAV_LOITER_UNLIM), "land" or "rtl"."""
    end_seq: int | None
    """the seq of the LAND, RTL or LOITER_UNLIM item"""
    length_m: float
    notes: tuple[str, ...] = ()
    """what the planner changed: a leg too fast for the limits is flown at the fastest it can; items skipped"""

    @property
    def segments(self) -> tuple[Segment, ...]:
        """the legs, in order"""
        return tuple(s for s in self.steps if isinstance(s, Segment))

    @property
    def duration_s(self) -> float:
        return sum(s.hold_s if isinstance(s, Hover) else s.trajectory.duration for s in self.steps)


@dataclass
class _Leg:
    """A leg while the route is built: the points its trajectory goes through and the items reached on it."""

    speed_m_s: float | None
    points: list[Waypoint]
    reached: list[Waypoint] = field(default_factory=list)


class _Route:
    """The start and the steps of a flight, built item by item in the order flown."""

    def __init__(self, speed_m_s: float | None):
        self.speed_m_s = speed_m_s
        self.start: Waypoint | None = None
        self.here: Waypoint | None = None
        """the last point flown to (with the yaw and radius it ends with)"""
        self.steps: list[_Leg | Hover] = []
        self._open = False
        """the next point extends the last leg (no stop since)"""

    def fly_to(self, wp: Waypoint, hold_s: float) -> None:
        """A point to fly to (through, without a hold), then a hover of ``hold_s`` [s] there."""
        if self.here is not None and np.linalg.norm(wp.pos - self.here.pos) < SAME_POINT_M:
            self.stay(wp, hold_s)
            return
        if self.start is None:
            self.start = wp
        elif self._open:
            self.steps[-1].points.append(wp)
            self.steps[-1].reached.append(wp)
        else:
            self.steps.append(_Leg(self.speed_m_s, [self.here, wp], [wp]))
            self._open = True
        self.here = wp
        self.hover(hold_s)

    def stay(self, wp: Waypoint, hold_s: float) -> None:
        """An item reached where the last point is (a delay, a jump, another item there), then a hover."""
        if self._open:  # reached as the leg ends there; a yaw or radius it gives is the leg's end
            leg = self.steps[-1]
            leg.reached.append(wp)
            leg.points[-1] = self.here = replace(wp, pos=leg.points[-1].pos, jump_to_seq=None)
            self.hover(hold_s)
        else:  # after a hover: reached when it is over
            self.steps.append(Hover(hold_s, (wp,)))

    def hover(self, hold_s: float) -> None:
        if hold_s > 0:
            self.steps.append(Hover(hold_s))
            self._open = False

    def change_speed(self, speed_m_s: float) -> None:
        """The legs from here on fly at ``speed_m_s``, the next from a rest at the last point."""
        self.speed_m_s, self._open = speed_m_s, False


def _flown(items: Sequence[MissionItem], first_seq: int, last_seq: int | None) -> list[tuple[MissionItem, int | None]]:
    """The items in the order flown from ``first_seq`` to ``last_seq`` (None: the last), DO_JUMPs unrolled:
    (item, the target of a DO_JUMP taken there, else None). The flight ends at LAND, RTL or LOITER_UNLIM."""
    ordered = sorted(items, key=lambda i: i.seq)
    index = {it.seq: k for k, it in enumerate(ordered)}
    if first_seq not in index:
        raise MissionRefused(f"the mission has no item {first_seq} to start from", first_seq)
    last = ordered[-1].seq if last_seq is None else last_seq
    speeds = [it for it in ordered if it.seq < first_seq and it.command == mavlink.MAV_CMD_DO_CHANGE_SPEED]
    flown: list[tuple[MissionItem, int | None]] = [(it, None) for it in speeds[-1:]]  # its speed still holds
    jumps_taken: Counter[int] = Counter()
    k = index[first_seq]
    while k < len(ordered):
        it = ordered[k]
        if len(flown) >= MAX_FLOWN_ITEMS:
            raise MissionRefused(f"with its jumps the mission flies more than {MAX_FLOWN_ITEMS} items; "
                                 "repeat fewer times", it.seq)
        taken = it.command == mavlink.MAV_CMD_DO_JUMP and jumps_taken[it.seq] < int(it.param2)
        if taken:
            target = int(it.param1)
            if target not in index:
                raise MissionRefused(f"item {it.seq}: DO_JUMP to item {target}, which is not in the mission", it.seq)
            jumps_taken[it.seq] += 1
            flown.append((it, target))
            k = index[target]
            continue
        flown.append((it, None))
        if it.command in END_COMMANDS or it.seq == last:
            after = ordered[k + 1].seq if k + 1 < len(ordered) else None
            if it.command != mavlink.MAV_CMD_NAV_LOITER_UNLIM and after is not None and after <= last:
                name = END_COMMANDS.get(it.command, "")
                raise MissionRefused(f"item {after} comes after the mission's {name.upper()}: it would not be flown",
                                     after)
            break
        k += 1
    return flown


def _route(flown: list[tuple[MissionItem, int | None]], home) -> tuple[_Route, float | None, str, int | None]:
    positional = {it.seq: it for it, _ in flown if it.command in POSITION_COMMANDS}
    positions = dict(zip(positional, items_to_enu(positional.values(), home), strict=True))
    route = _Route(None)
    takeoff_alt, end, end_seq, yaw = None, "hold", None, math.nan
    for it, jump_to in flown:
        cmd, here = it.command, route.here
        if cmd == mavlink.MAV_CMD_DO_CHANGE_SPEED:
            if it.param1 not in (0.0, 1.0):  # SPEED_TYPE 2, 3: climb and descent speeds, which legs do not have
                raise MissionRefused(f"item {it.seq}: DO_CHANGE_SPEED of speed type {it.param1:g} (climb or descent) "
                                     "is not supported; use 0 or 1 (the speed along the path)", it.seq)
            route.change_speed(float(it.param2))
        elif cmd == mavlink.MAV_CMD_NAV_TAKEOFF:
            takeoff_alt = float(positions[it.seq][2]) if takeoff_alt is None else takeoff_alt
        elif cmd in DELAY_COMMANDS or cmd == mavlink.MAV_CMD_DO_JUMP:
            if here is None:
                raise MissionRefused(f"item {it.seq}: {enum_name('MAV_CMD', cmd).removeprefix('MAV_CMD_')} needs a "
                                     "waypoint before it (to hover at, or to repeat from)", it.seq)
            hold_s = float(it.param1) if cmd in DELAY_COMMANDS else 0.0
            route.stay(replace(here, seq=it.seq, jump_to_seq=jump_to), hold_s)
        elif cmd in POSITION_COMMANDS:
            pos = positions[it.seq]
            if cmd in YAW_COMMANDS and math.isfinite(it.param4):
                yaw = float(heading_deg_to_yaw(it.param4))
            if cmd == mavlink.MAV_CMD_NAV_LAND:
                if here is None:
                    raise MissionRefused("NAV_LAND needs a waypoint before it to fly from", it.seq)
                pos = np.array([pos[0], pos[1], here.pos[2]])  # fly there at the last altitude, then land
            waypoint = cmd == mavlink.MAV_CMD_NAV_WAYPOINT
            radius = float(it.param2) if waypoint and it.param2 > 0 else DEFAULT_RADIUS_M
            hold_s = float(it.param1) if waypoint or cmd == mavlink.MAV_CMD_NAV_LOITER_TIME else 0.0
            route.fly_to(Waypoint(it.seq, pos, yaw, radius), hold_s)
        if cmd in END_COMMANDS:
            end, end_seq = END_COMMANDS[cmd], it.seq
    return route, takeoff_alt, end, end_seq


def _skipped_notes(flown: list[tuple[MissionItem, int | None]]) -> list[str]:
    """One note per kind of camera or gimbal item the flight skips."""
    kinds = Counter(it.command for it in {it.seq: it for it, _ in flown if it.command in SKIPPED_COMMANDS}.values())
    return [f"{count} {enum_name('MAV_CMD', cmd).removeprefix('MAV_CMD_')} item{'s' if count > 1 else ''} skipped: "
            f"the vehicle has no {'camera' if cmd in CAMERA_COMMANDS else 'gimbal'}" for cmd, count in kinds.items()]


def plan_mission(items: Sequence[MissionItem], params: VehicleParams, planner: str, default_speed_m_s: float,
                 limits: Limits | None = None, home=None, first_seq: int = 0,
                 last_seq: int | None = None) -> PlannedMission:
    """Plan ``items`` (a validated mission) with ``planner``, from item ``first_seq`` to ``last_seq`` (None: to its
    end); MissionRefused says why it cannot be flown."""
    flown = _flown(items, first_seq, last_seq)
    route, takeoff_alt, end, end_seq = _route(flown, home)
    if route.start is None:
        raise MissionRefused("the mission has no waypoint to fly to")
    steps: list[Segment | Hover] = []
    notes, length = _skipped_notes(flown), 0.0
    for step in route.steps:
        if isinstance(step, Hover):
            steps.append(step)
            continue
        merged = step.points
        pts = np.array([wp.pos for wp in merged])
        yaws = np.array([wp.yaw_rad for wp in merged])
        speed = step.speed_m_s
        v = speed if speed is not None else default_speed_m_s
        leg = f"leg from item {merged[0].seq} to {merged[-1].seq}"
        # legs rounds each corner within its waypoint's acceptance radius; the other planners pass through them
        radii = [wp.radius_m for wp in merged] if planner == "legs" else None
        try:
            result = plan(planner, pts, params, limits, speed_m_s=v, yaws_rad=yaws, radii_m=radii)
        except InfeasibleRequest:
            result = None
        except (NoFeasiblePlan, ValueError) as exc:
            raise MissionRefused(f"{leg}: {exc}", merged[0].seq) from None
        if planner == "legs":  # it already flies slower wherever the limits need it: no faster retry
            if not result.report.feasible:
                raise MissionRefused(f"{leg} cannot be flown within the limits: {result.report.worst.describe()}",
                                     merged[0].seq)
            notes.extend(f"{leg}: {note}" for note in result.notes)
        elif result is None or not result.report.feasible:  # too fast for the limits: the fastest it can fly
            try:
                result = plan(planner, pts, params, limits, yaws_rad=yaws)
            except (InfeasibleRequest, NoFeasiblePlan, ValueError) as exc:
                raise MissionRefused(f"{leg} cannot be flown within the limits: {exc}", merged[0].seq) from None
            if not result.report.feasible:
                raise MissionRefused(f"{leg} cannot be flown within the limits: {result.report.worst.describe()}",
                                     merged[0].seq)
            notes.append(f"{leg} flown at {result.report.length_m / result.trajectory.duration:.2f} m/s mean, the "
                         f"fastest within the limits, not {v:g} m/s")
        length += result.report.length_m
        steps.append(Segment(result.trajectory, tuple(step.reached)))
    return PlannedMission(route.start, tuple(steps), takeoff_alt, end, end_seq, length, tuple(notes))
