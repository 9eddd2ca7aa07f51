"""What a mission means: MAVLink mission items -> the flight the vehicle plans and flies.

Items are read in order (``MissionItem``, ``items.py``; positions through ``items_to_enu``,
world ENU, global frames about the local origin's geodetic position, altitudes above it):

* ``NAV_TAKEOFF``: the takeoff altitude (its z above home); the climb is vertical, its x, y
  are not used.
* ``NAV_WAYPOINT``: a point to fly through: param1 hold time [s] (a hold ends a leg: the
  vehicle stops there and hovers that long), param2 acceptance radius [m] (0: the default
  ``DEFAULT_RADIUS_M``; within it the item counts as reached), param4 yaw [deg, MAVLink
  heading] (NaN: the yaw mode's own, here: the previous yaw).
* ``DO_CHANGE_SPEED``: param2 [m/s] the speed of the legs that follow (it ends a leg too, so
  the new speed is flown from a rest at the last waypoint); speed types 0 and 1 only (along
  the path), a climb or descent speed (2, 3) is refused.
* ``NAV_LAND``: fly to its x, y at the last altitude, then land there; ``NAV_RETURN_TO_LAUNCH``:
  return to home and land. Either ends the mission: items after it are refused.

A mission without LAND or RTL ends hovering at its last waypoint. Each leg (the waypoints
between two stops) is planned with the vehicle's planner (``trajectory/planning.py``) at
the leg's speed: the mean speed for ``linear`` and ``minsnap`` (a total time of length /
speed), the cruise speed for ``spline`` and for ``legs``, which also rounds each corner
within its waypoint's acceptance radius and already flies slower wherever the limits need
it, so its plan is refused only when even that is infeasible; a leg the planner cannot fly within the limits at
any speed refuses the whole mission, with the reason. A speed is an upper bound: a leg too fast for the
vehicle's limits at its speed is flown at the fastest speed within them, and the plan says so
in its ``notes``. Pure: no I/O, no clock.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from flightstack.mission.items import POSITION_COMMANDS, MissionItem, items_to_enu
from flightstack.mission.wpl import heading_deg_to_yaw
from flightstack.params import VehicleParams
from flightstack.trajectory.base import Trajectory
from flightstack.trajectory.feasibility import Limits
from flightstack.trajectory.planning import InfeasibleRequest, NoFeasiblePlan, plan

DEFAULT_RADIUS_M = 0.3
"""acceptance radius [m] of a waypoint that gives 0"""
SAME_POINT_M = 1e-3
"""consecutive waypoints closer than this [m] are one point"""


class MissionRefused(ValueError):
    """A mission the vehicle will not fly; ``seq`` is the item at fault (None: the whole plan)."""

    def __init__(self, message: str, seq: int | None = None):
        super().__init__(message)
        self.seq = seq


@dataclass(frozen=True)
class Waypoint:
    seq: int
    """the mission item's seq"""
    pos: np.ndarray
    """[m] world ENU, (3,)"""
    yaw_rad: float
    """thesis yaw [rad]; NaN: none given"""
    hold_s: float
    radius_m: float


@dataclass(frozen=True)
class Segment:
    """One leg, flown from rest to rest, then a hold."""

    trajectory: Trajectory
    waypoints: tuple[Waypoint, ...]
    """the leg's waypoints after its first (which the previous leg, or the transit, reaches)"""
    hold_s: float
    """hover at the leg's end this long [s]"""


@dataclass(frozen=True)
class PlannedMission:
    start: Waypoint
    """the first waypoint: the vehicle flies straight to it when the mission starts"""
    start_hold_s: float
    """hover there this long [s] before the first leg"""
    segments: tuple[Segment, ...]
    takeoff_alt_m: float | None
    """the NAV_TAKEOFF altitude [m] world ENU z (about the local origin), if the mission has one"""
    end: str
    """"hold" (hover at the last waypoint), "land" or "rtl\""""
    end_seq: int | None
    """the seq of the LAND or RTL item"""
    length_m: float
    notes: tuple[str, ...] = ()
    """what the planner changed: a leg too fast for the limits is flown at the fastest it can"""

    @property
    def duration_s(self) -> float:
        return self.start_hold_s + sum(s.trajectory.duration + s.hold_s for s in self.segments)


def _legs(items: Sequence[MissionItem],
          home) -> tuple[list[list[Waypoint]], list[float | None], float | None, str, int]:
    ordered = sorted(items, key=lambda i: i.seq)
    positions = items_to_enu([it for it in ordered if it.command in POSITION_COMMANDS], home)
    legs: list[list[Waypoint]] = [[]]
    speeds: list[float | None] = [None]
    takeoff_alt, end, end_seq, k = None, "hold", None, 0
    last_yaw, last_z = math.nan, None
    for it in ordered:
        if end != "hold":
            raise MissionRefused(f"item {it.seq} comes after the mission's {end.upper()}: it would not be flown",
                                 it.seq)
        if it.command == mavlink.MAV_CMD_DO_CHANGE_SPEED:
            if it.param1 not in (0.0, 1.0):  # SPEED_TYPE 2, 3: climb and descent speeds, which legs do not have
                raise MissionRefused(f"item {it.seq}: DO_CHANGE_SPEED of speed type {it.param1:g} (climb or descent) "
                                     "is not supported; use 0 or 1 (the speed along the path)", it.seq)
            if legs[-1]:
                legs.append([legs[-1][-1]])
                speeds.append(float(it.param2))
            else:
                speeds[-1] = float(it.param2)
            continue
        if it.command == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            end, end_seq = "rtl", it.seq
            continue
        pos = positions[k]
        k += 1
        if it.command == mavlink.MAV_CMD_NAV_TAKEOFF:
            takeoff_alt = float(pos[2])
            continue
        yaw = float(heading_deg_to_yaw(it.param4)) if math.isfinite(it.param4) else last_yaw
        last_yaw = yaw
        if it.command == mavlink.MAV_CMD_NAV_LAND:
            if last_z is None:
                raise MissionRefused("NAV_LAND needs a waypoint before it to fly from", it.seq)
            pos = np.array([pos[0], pos[1], last_z])  # fly there at the last altitude, then land
            end, end_seq = "land", it.seq
        last_z = float(pos[2])
        wp = Waypoint(it.seq, pos, yaw, float(it.param1) if it.command == mavlink.MAV_CMD_NAV_WAYPOINT else 0.0,
                      float(it.param2) if it.command == mavlink.MAV_CMD_NAV_WAYPOINT and it.param2 > 0
                      else DEFAULT_RADIUS_M)
        legs[-1].append(wp)
        if wp.hold_s > 0:
            legs.append([wp])
            speeds.append(speeds[-1])
    return legs, speeds, takeoff_alt, end, end_seq


def items_from(items: Sequence[MissionItem], seq: int) -> list[MissionItem]:
    """The items a mission continues with from item ``seq`` (MISSION_SET_CURRENT): those from ``seq`` on,
    after the last DO_CHANGE_SPEED before it (its speed still holds); a NAV_TAKEOFF before it is done."""
    ordered = sorted(items, key=lambda i: i.seq)
    speeds = [it for it in ordered if it.seq < seq and it.command == mavlink.MAV_CMD_DO_CHANGE_SPEED]
    return speeds[-1:] + [it for it in ordered if it.seq >= seq]


def plan_mission(items: Sequence[MissionItem], params: VehicleParams, planner: str, default_speed_m_s: float,
                 limits: Limits | None = None, home=None) -> PlannedMission:
    """Plan ``items`` (a validated mission) with ``planner``; MissionRefused says why it cannot be flown."""
    legs, speeds, takeoff_alt, end, end_seq = _legs(items, home)
    points = [wp for leg in legs for wp in leg]
    if not points:
        raise MissionRefused("the mission has no waypoint to fly to")
    segments, notes = [], []
    length, start_hold = 0.0, 0.0
    for leg, speed in zip(legs, speeds, strict=True):
        # consecutive items at the same point are one point (the later one is reported reached there)
        merged = [leg[0]] if leg else []
        for wp in leg[1:]:
            if np.linalg.norm(wp.pos - merged[-1].pos) < SAME_POINT_M:
                merged[-1] = Waypoint(wp.seq, merged[-1].pos, wp.yaw_rad, max(wp.hold_s, merged[-1].hold_s),
                                      wp.radius_m)
            else:
                merged.append(wp)
        if len(merged) < 2:  # nothing to fly: a hold at the start, or after a leg whose end it is
            if segments and merged:
                last = segments[-1]
                segments[-1] = Segment(last.trajectory, last.waypoints, max(last.hold_s, merged[-1].hold_s))
            elif merged:
                start_hold = max(start_hold, merged[-1].hold_s)
            continue
        pts = np.array([wp.pos for wp in merged])
        yaws = np.array([wp.yaw_rad for wp in merged])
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
        segments.append(Segment(result.trajectory, tuple(merged[1:]), merged[-1].hold_s))
    return PlannedMission(points[0], start_hold, tuple(segments), takeoff_alt, end, end_seq, length, tuple(notes))
