"""The flight executive: modes, the phases of a flight and the reference the controller follows.

Pure: no I/O and no clock. The vehicle loop calls ``update(state, time_usec)`` once per
tick with the state measured at the sample it answers, and ``command(event, ...)`` for a
command from the ground station; the pipeline reads the reference at the command's apply
time through ``at(time_s)``. Modes and transitions are the commander's table
(``commander.py``); what the vehicle flies on each of them, and what it then gives itself, is
the table of ``behaviour.py`` (its ``Move``s and follow-ups), which this executive runs: one
``_fire`` takes every event, a command or its own follow-up, through both tables, and nothing
calls back into it. The executive's state is the mode, the pieces left to fly, the items to
report, the follow-ups due and the mission paused or ending; the moves are its methods, each
from where the one before ends.

What each mode flies (a phase is a piece of trajectory, or a hold at the last point):

* ARM: pre-arm checks (at rest and level); home is where the vehicle rests.
* TAKEOFF: climb straight up from home to the takeoff altitude (the command's, else
  ``takeoff_alt_m``; for a START on the ground the mission's NAV_TAKEOFF, else its first
  waypoint's; at least ``takeoff_alt_min_m``), then
  HOLD there; a START given on the ground takes off first and then starts the mission.
* START (MISSION): straight to the mission's first waypoint (after a brake if the reference
  moves: a START in MISSION flies on from a new current item), then each step of the planned
  mission (``semantics.py``: legs, hovers, speeds), reporting each item reached within its
  acceptance radius (several at one point one after the other; a hover's items as it begins);
  at the end HOLD, LAND or RTL as the mission says, or for a NAV_LOITER_UNLIM a hover there in
  MISSION until a command takes over (the mission is not done). The mission's
  LAND or RTL item is reported reached at the touchdown that ends it (PX4's
  ``MissionBlock::is_mission_item_reached``: a NAV_LAND is reached when landed), unless a
  command took over before.
* HOLD: stop (a smooth brake if the reference is moving, ``trajectory/moves.Stop``), hover. A HOLD
  in HOLD (a client's repeat) changes nothing, as LAND in LAND and RTL in RTL (PX4's Commander
  accepts a switch to the mode it is in).
* HOLD at a point (``reposition``: MAV_CMD_DO_REPOSITION, MAVSDK's ``goto_location``, QGC's "go to
  location"): stop, then straight to the target at its speed (default the mission speed), turning
  to its yaw if it has one, and hover there in HOLD; without a target (QGC's Pause) stop and hover,
  in HOLD too (a reposition under way stops). PX4's navigator flies DO_REPOSITION so: a HOLD
  (AUTO_LOITER) at the new point (``navigator_main.cpp``, VEHICLE_CMD_DO_REPOSITION), and only when
  armed. Refused on the ground: there is no HOLD there (take off first).
* LAND: stop, descend at ``descent_speed_m_s`` to ``slow_alt_m`` above home, then at
  ``land_speed_m_s`` towards 1 m below the ground, until touchdown is detected; DISARMED.
* RTL: stop, climb to ``rtl_alt_m`` above home if lower, straight to above home, then LAND.

A command that takes over the mission being executed (HOLD, a reposition, LAND, RTL, in MISSION
or in the mission's own landing) leaves ``paused_at_seq``, the item it was flying to (the first
not reached, PX4's current item, kept at ``MissionBase::on_inactivation``). The mission goes on
from there (DO_PAUSE_CONTINUE's continue) with a START of the mission planned from that item
(``set_mission(plan_mission(..., first_seq=paused_at_seq))``, what a set-current loads): a
transit straight to it, then the rest, as PX4 resumes at its current item. A START or a disarm
clears it.

``set_speed`` (MAV_CMD_DO_CHANGE_SPEED in flight) makes a speed [m/s] the mission and transit
speed of ``settings`` until the vehicle disarms: the speed of the repositions without their own,
of the straight moves that start from then on (a transit to a mission's start, RTL's return) and
of the missions planned from then on. What is being flown keeps its speed: a mission already
planned is flown as planned (PX4 changes its cruise speed at once; replanning is the caller's).

With ``autostart`` the executive commands itself: ARM as soon as the pre-arm checks pass,
START, and after the mission (if it ends hovering) ``settle_s`` of HOLD, then LAND.

Every piece is a rest-to-rest move (``trajectory/moves.py``) or a planned leg, which starts
and ends at rest, so the reference is continuous across the joins. A straight move ramps up
over ``ramp_s``, longer when its speed needs it, so that its acceleration stays within
``MOVE_ACCEL_MAX_M_S2``. A phase starts on a tick and lasts a whole number of periods; after
its end the reference rests at its last point until the next phase starts (that is also how a
hold holds).

Touchdown is detected, not assumed: in the final descent the vehicle has touched down
when the reference has been more than ``touchdown_lag_m`` below its estimated position
for ``touchdown_s`` while its mean vertical speed over that time stayed below
``touchdown_speed_m_s`` (the mean, from the positions: a single velocity sample is too
noisy). In the air the vehicle follows the descending reference within millimetres.

``airborne=True`` starts in MISSION at time 0, for a vehicle already hovering at the first
waypoint (the in-process loop's start, used to compare the two): it holds at the end, with
``autostart`` too (it does not land: the run's duration ends it). Its home is on the ground (z = 0)
below that waypoint, so that a LAND or RTL commanded then comes down.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from types import MappingProxyType

import numpy as np

from flightstack.control.pipeline import ReferenceTable
from flightstack.messages import Reference, State
from flightstack.mission.behaviour import (
    AIRBORNE_START,
    AUTOSTART,
    ENTRIES,
    Entry,
    Move,
    Wait,
    mission_end,
    own_landing,
)
from flightstack.mission.commander import CONDITIONS, Event, Mode, Transition, next_mode
from flightstack.mission.items import MissionLimits
from flightstack.mission.semantics import Hover, PlannedMission, Segment, Waypoint
from flightstack.trajectory.base import Trajectory
from flightstack.trajectory.moves import Stop, StraightMove
from flightstack.trajectory.speed_profile import SMOOTHSTEP7

SAME_POINT_M = 0.01
"""a move shorter than this [m] is not flown"""
BELOW_GROUND_M = 1.0
"""the final descent aims this far [m] below home, so that it ends on the ground, not above it"""
AT_REST_M_S = 1e-6
"""a reference slower than this [m/s] is at rest: a hold needs no brake"""
RAMP_PEAK = float(SMOOTHSTEP7.deriv()(0.5))
"""a straight move's peak acceleration per speed / ramp time [-]: 35/16, the ramp's h'(1/2)"""
MOVE_ACCEL_MAX_M_S2 = 5.0
"""a straight move's ramp lasts at least RAMP_PEAK speed / this [s]: its acceleration stays within it [m/s^2]
(a tilt of atan(5 / 9.81) = 27 deg, well inside the planner's 45 deg, ``Limits.tilt_max_deg``); the default
moves (2 m/s, a 1 s ramp: 4.4 m/s^2) keep their ``ramp_s``"""


@dataclass(frozen=True)
class FlightSettings:
    """How the vehicle takes off, flies missions and lands (units in the names)."""

    takeoff_alt_min_m: float = 0.5
    """the takeoff climbs at least this high above home"""
    takeoff_alt_m: float = 2.5
    """a TAKEOFF command without an altitude climbs this high above home (PX4's MIS_TAKEOFF_ALT, which MAVSDK's
    ``set_takeoff_altitude`` sets; a START on the ground climbs to the mission's altitude instead)"""
    climb_speed_m_s: float = 1.0
    descent_speed_m_s: float = 1.0
    """descent speed down to ``slow_alt_m`` above home"""
    land_speed_m_s: float = 0.4
    """final descent speed, to touchdown"""
    slow_alt_m: float = 1.0
    ramp_s: float = 1.0
    """time to reach a move's speed from rest (7th-order ramp)"""
    transit_speed_m_s: float = 2.0
    """straight moves to the mission's start and home"""
    mission_speed_m_s: float = 2.0
    """legs without a DO_CHANGE_SPEED (an upper bound: a leg too fast for the limits is flown slower)"""
    rtl_alt_m: float = 3.0
    """RTL returns at least this high above home"""
    settle_s: float = 3.0
    """autostart: hover at the last waypoint this long before landing"""
    touchdown_s: float = 0.5
    touchdown_speed_m_s: float = 0.1
    touchdown_lag_m: float = 0.1
    prearm_speed_m_s: float = 0.2
    """pre-arm: the vehicle must be at rest (speed and body rate below these) and level"""
    prearm_rate_rad_s: float = 0.2
    prearm_tilt_deg: float = 10.0

    def __post_init__(self) -> None:
        for name, value in self.__dict__.items():
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"flight setting {name} must be a positive number, got {value!r}")


@dataclass(frozen=True)
class Phase:
    mode: Mode
    start_usec: int
    """the table's time origin: the tick (apply time) its piece started at"""
    end_usec: int
    """after it the reference rests at the table's last point; a whole number of periods after the start"""
    table: ReferenceTable


@dataclass(frozen=True)
class Piece:
    """What a mode flies next: a trajectory (with its references, if computed already), or a hold."""

    trajectory: Trajectory | None = None
    """None: hold where the last piece ended"""
    table: ReferenceTable | None = None
    hold_s: float = 0.0
    reached: tuple[Waypoint, ...] = ()
    """waypoints this piece flies to, for MISSION_ITEM_REACHED"""


@dataclass(frozen=True)
class Reached:
    """A mission item reached (within its acceptance radius)."""

    seq: int
    time_usec: int
    jump_to_seq: int | None = None
    """a DO_JUMP taken: the item the mission goes on at"""

    accepted = True
    """(as a Transition's: something that happened, not a refused command)"""

    @property
    def reason(self) -> str:
        return f"reached item {self.seq}"


def prearm_failure(state: State, settings: FlightSettings) -> str | None:
    """Why the vehicle may not arm now, or None: it must rest level."""
    speed, rate = float(np.linalg.norm(state.vel)), float(np.linalg.norm(state.body_rate))
    phi, theta = state.euler[0], state.euler[1]
    tilt = math.degrees(math.acos(max(-1.0, min(1.0, math.cos(phi) * math.cos(theta)))))
    if speed > settings.prearm_speed_m_s:
        return f"pre-arm: moving at {speed:.2f} m/s (must rest, below {settings.prearm_speed_m_s:g} m/s)"
    if rate > settings.prearm_rate_rad_s:
        return f"pre-arm: turning at {rate:.2f} rad/s (must rest, below {settings.prearm_rate_rad_s:g} rad/s)"
    if tilt > settings.prearm_tilt_deg:
        return f"pre-arm: tilted {tilt:.1f} deg (must be level within {settings.prearm_tilt_deg:g} deg)"
    return None


def single_leg_mission(trajectory: Trajectory, waypoints: np.ndarray) -> PlannedMission:
    """A mission of one planned trajectory through ``waypoints`` (seq 0..N-1), ending in a hover."""
    first = trajectory.sample(0.0)
    wps = tuple(Waypoint(i, np.asarray(p, float), math.nan, 0.3) for i, p in enumerate(waypoints))
    length = float(np.linalg.norm(np.diff(waypoints, axis=0), axis=1).sum())
    start = Waypoint(0, np.asarray(first.pos, float), float(first.yaw), 0.3)
    return PlannedMission(start, (Segment(trajectory, wps[1:]),), None, "hold", None, length)


@dataclass
class _Flying:
    """The moves of one entry as they are built, each from where the one before ends."""

    event: Event
    apply_usec: int
    pos: np.ndarray
    yaw: float
    altitude_m: float | None = None
    """TAKEOFF's altitude [m] world ENU, None: the mission's or ``takeoff_alt_m``"""
    goto: tuple[np.ndarray | None, float, float | None] | None = None
    """a reposition's (target, speed, yaw)"""
    pieces: list[Piece] = field(default_factory=list)
    targets: list[Waypoint] = field(default_factory=list)
    """the mission's items to reach before the first piece's"""
    said: str = ""
    """what a reposition flies, for its answer"""


class FlightExecutive:
    def __init__(self, tables: Callable[[Trajectory], ReferenceTable], period_usec: int,
                 settings: FlightSettings | None = None, *, mission: PlannedMission | None = None,
                 autostart: bool = False, airborne: bool = False):
        """``tables`` makes the references of a trajectory (the pipeline's ``table``)."""
        if (autostart or airborne) and mission is None:
            raise ValueError("an autostart or airborne start needs a mission to fly")
        self._tables = tables
        self.period_usec = int(period_usec)
        self.commanded_speed_m_s: float | None = None
        """the speed [m/s] of the last accepted ``set_speed``, until the vehicle disarms; None: the configured ones"""
        self.settings = settings if settings is not None else FlightSettings()
        self.limits = MissionLimits()
        """what a reposition may ask: its altitude above home, distance from home and speed"""
        self.paused_at_seq: int | None = None
        """the item the mission was flying to when a command took over (see the module docstring); None: none"""
        self.autostart = autostart
        self.mode = Mode.DISARMED
        self.phase: Phase | None = None
        self.home: np.ndarray | None = None
        """where the vehicle armed [m] ENU (an airborne start: on the ground, z = 0, below the mission's start), or
        where a ground station set it (``set_home``); the ground is taken to be level at its height"""
        self.home_commanded = False
        """home was set by a command: arming keeps it (as PX4 keeps a home set by MAV_CMD_DO_SET_HOME)"""
        self._armed_at: np.ndarray | None = None
        """where the vehicle armed [m] ENU: a takeoff climbs from there (home, unless a command moved it)"""
        self.finished = False
        """autostart: the flight is over (landed and disarmed)"""
        self.prearm: str | None = None
        """the last pre-arm refusal, None when the checks passed"""
        self.mission: PlannedMission | None = None
        self._mission_tables: list[ReferenceTable] = []
        self._pieces: list[Piece] = []
        """what is left to fly of the current entry's moves"""
        self._targets: list[Waypoint] = []
        """in MISSION: the items to report reached, in order"""
        self._then: tuple[Event | Wait, ...] = ()
        """the current entry's follow-ups, given once its pieces have been flown (``behaviour.ENTRIES``)"""
        self._waiting: tuple[int, tuple[Event | Wait, ...]] | None = None
        """follow-ups after a ``Wait``: (the apply time [us] they are due, the follow-ups)"""
        self.flown: PlannedMission | None = None
        """the mission the last START flies (or flew); ``mission`` may have been replaced since"""
        self._ending_seq: int | None = None
        """the seq of the mission's LAND or RTL item while the landing it began is flown"""
        self._home_yaw = 0.0
        self._touchdown_since: tuple[int, float] | None = None
        if mission is not None:
            self.set_mission(mission)
        if airborne:
            self.mode = Mode.MISSION
            start = self.mission.start
            self.home = np.array([start.pos[0], start.pos[1], 0.0])  # on the ground (z = 0) below: LAND, RTL
            self._armed_at = self.home
            # it hovers at the end, with autostart too: it stands for the in-process loop's flight, which ends so
            self._enter(AIRBORNE_START, _Flying(Event.START, 0, start.pos, start.yaw_rad if math.isfinite(start.yaw_rad)
                                                else 0.0), autostart=False)

    @property
    def settings(self) -> FlightSettings:
        """The settings in effect: the configured ones (assign those here) with ``commanded_speed_m_s``, if any, as
        their mission and transit speed."""
        return self._settings

    @settings.setter
    def settings(self, configured: FlightSettings) -> None:
        self._configured = configured
        v = self.commanded_speed_m_s
        self._settings = configured if v is None else replace(configured, mission_speed_m_s=v, transit_speed_m_s=v)

    # --- the reference ----------------------------------------------------------------
    def at(self, time_s: float) -> Reference:
        """The reference at ``time_s`` [s] (the pipeline's lookup)."""
        if self.phase is None:
            raise RuntimeError(f"no reference in {self.mode.value}: the vehicle is not flying")
        return self.phase.table.at(time_s - self.phase.start_usec * 1e-6)

    @property
    def executing(self) -> PlannedMission | None:
        """The mission being executed: the one flown in MISSION or in the LAND or RTL that ends it, or the one a
        START given on the ground flies after its takeoff; None in every other case."""
        if self.mode is Mode.MISSION or self._ending_seq is not None:
            return self.flown
        if self.mode is Mode.TAKEOFF and Event.START in self._then:
            return self.mission
        return None

    def idle(self, time_usec: int) -> bool:
        """Nothing is left to fly at the tick answering ``time_usec``: the last piece has ended (a hover at its end,
        as at a NAV_LOITER_UNLIM, lasts until a command)."""
        return self.phase is not None and not self._pieces and time_usec + self.period_usec >= self.phase.end_usec

    def mission_tables(self, mission: PlannedMission) -> list[ReferenceTable]:
        """The references of ``mission``'s segments: the expensive part of loading it, pure computation (the
        vehicle computes them off its tick, with the plan)."""
        return [self._tables(s.trajectory) for s in mission.segments]

    def set_mission(self, mission: PlannedMission | None, tables: list[ReferenceTable] | None = None) -> None:
        """The mission START flies, with its references (``mission_tables``; computed now when not given)."""
        self.mission = mission
        if mission is None:
            tables = []
        elif tables is None:
            tables = self.mission_tables(mission)
        self._mission_tables = tables

    # --- commands -------------------------------------------------------------------
    def command(self, event: Event, state: State, time_usec: int, altitude_m: float | None = None) -> Transition:
        """A command (ARM, DISARM, KILL, TAKEOFF, START, HOLD, LAND, RTL) at the tick answering ``time_usec``.

        ``altitude_m``: TAKEOFF's altitude [m] world ENU z (None: the mission's). A refusal leaves everything as
        it was and says why; so does a HOLD, LAND or RTL in the mode it names (accepted: a client's repeat)."""
        return self._fire(event, state, time_usec, altitude_m=altitude_m)

    def set_home(self, xy: np.ndarray, ground_z: float) -> None:
        """Home moved to ``xy`` [m] ENU on the ground at ``ground_z`` [m], kept through the next arming. A return
        under way keeps flying to where it set out for (as PX4's RTL does)."""
        self.home = np.array([float(xy[0]), float(xy[1]), float(ground_z)])
        self.home_commanded = True

    def reposition(self, state: State, time_usec: int, target_m: np.ndarray | None = None,
                   speed_m_s: float | None = None, yaw_rad: float | None = None) -> Transition:
        """MAV_CMD_DO_REPOSITION at the tick answering ``time_usec``: HOLD at ``target_m`` [m] world ENU, flown
        straight from where the reference stops at ``speed_m_s`` [m/s] (None: ``settings.mission_speed_m_s``),
        turning to ``yaw_rad`` (thesis yaw [rad]; None or NaN: keep the yaw). A NaN coordinate is that of where the
        reference stops (x and y together); ``target_m`` None: hold where it stops (QGC's Pause).

        Accepted in every flying mode, HOLD too (a new target, from where the reference stops); refused, with
        nothing changed, on the ground, and for a target or a speed outside ``limits``."""
        refusal = self._reposition_refusal(target_m, speed_m_s, yaw_rad) if self.mode.airborne else None
        if refusal is not None:
            return Transition(self.mode, False, refusal)
        target = None if target_m is None else np.asarray(target_m, float)
        yaw = None if yaw_rad is None or math.isnan(yaw_rad) else float(yaw_rad)
        speed = self.settings.mission_speed_m_s if speed_m_s is None else float(speed_m_s)
        return self._fire(Event.REPOSITION, state, time_usec, goto=(target, speed, yaw))

    def set_speed(self, speed_m_s: float | None) -> Transition:
        """MAV_CMD_DO_CHANGE_SPEED as a command: ``speed_m_s`` [m/s] becomes the mission and transit speed of
        ``settings`` until the vehicle disarms (None, the command's -1: the configured speeds again). The moves
        that start from now on fly it, and the missions planned from now on; what is being flown keeps its speed.
        Refused, with nothing changed, unless 0 < ``speed_m_s`` <= ``limits.max_speed_m_s``; the mode stays."""
        most = self.limits.max_speed_m_s
        if speed_m_s is not None and not (math.isfinite(speed_m_s) and 0.0 < speed_m_s <= most):
            return Transition(self.mode, False, f"cannot change the speed to {speed_m_s:g} m/s: "
                                                f"it must lie in (0, {most:g}] m/s")
        self.commanded_speed_m_s = None if speed_m_s is None else float(speed_m_s)
        self.settings = self._configured
        configured = " (the configured one)" if speed_m_s is None else ""
        return Transition(self.mode, True, f"speed: {self.settings.mission_speed_m_s:g} m/s{configured}")

    def _reposition_refusal(self, target_m, speed_m_s: float | None, yaw_rad: float | None) -> str | None:
        lim = self.limits
        if speed_m_s is not None and not (math.isfinite(speed_m_s) and 0.0 < speed_m_s <= lim.max_speed_m_s):
            return f"cannot reposition at {speed_m_s:g} m/s: the speed must lie in (0, {lim.max_speed_m_s:g}] m/s"
        if yaw_rad is not None and math.isinf(yaw_rad):
            return "cannot reposition: the yaw must be finite (None or NaN: keep the yaw)"
        if target_m is None:
            return None
        target = np.asarray(target_m, float)
        if target.shape != (3,) or np.any(np.isinf(target)) or np.isnan(target[0]) != np.isnan(target[1]):
            return ("cannot reposition: the target must be 3 finite coordinates [m] ENU "
                    "(NaN: where the vehicle stops, x and y together)")
        home = self.home
        above = float(target[2] - home[2])
        if math.isfinite(above) and not lim.altitude_min_m <= above <= lim.altitude_max_m:
            return (f"cannot reposition to {above:.1f} m above home: the target must lie "
                    f"{lim.altitude_min_m:g}..{lim.altitude_max_m:g} m above home (not below the ground)")
        distance = math.hypot(target[0] - home[0], target[1] - home[1])
        if math.isfinite(distance) and distance > lim.max_distance_m:
            return f"cannot reposition {distance:.0f} m from home: more than the {lim.max_distance_m:g} m allowed"
        return None

    def _fire(self, event: Event, state: State, time_usec: int, altitude_m: float | None = None,
              goto: tuple[np.ndarray | None, float, float | None] | None = None) -> Transition:
        """``event`` at the tick answering ``time_usec``: the commander's transition, then its row of
        ``behaviour.ENTRIES``. Commands and the executive's own follow-ups alike come here, and nothing here calls
        back into it."""
        if event is Event.ARM and self.mode is Mode.DISARMED:
            self.prearm = prearm_failure(state, self.settings)
            if self.prearm is not None:
                return Transition(self.mode, False, self.prearm)
        if event is Event.START and self.mission is None:
            return Transition(self.mode, False, "cannot start the mission: no mission is loaded")
        t = next_mode(self.mode, event)
        if not t.accepted:
            return t
        entry = ENTRIES[(self.mode, event)]
        if t.mode is self.mode is not Mode.DISARMED and not entry.moves:
            return t  # the mode it is in already: PX4's Commander accepts the switch, and nothing changes
        if event not in CONDITIONS:  # a command takes over the mission being executed, even its own landing
            interrupted = self._next_item()
            self._ending_seq = None
            self.paused_at_seq = None if event is Event.START else (
                interrupted if interrupted is not None else self.paused_at_seq)
        self.mode = t.mode
        if self.mode is not Mode.MISSION:
            self._targets = []
        if event is Event.ARM:
            self._armed_at = np.array(state.pos, float)
            if not self.home_commanded:
                self.home = self._armed_at
            self._home_yaw, self.finished = float(state.euler[2]), False
        elif self.mode is Mode.DISARMED:
            self._end_flight()
        elif entry.moves:
            here = self._here(time_usec + self.period_usec).sample if self.phase is not None else None
            pos, yaw = (np.asarray(here.pos, float), float(here.yaw)) if here is not None else (self._armed_at,
                                                                                             self._home_yaw)
            flying = _Flying(event, time_usec + self.period_usec, pos, yaw, altitude_m, goto)
            self._enter(entry, flying)
            if flying.said:
                return Transition(t.mode, True, f"{t.reason}, {flying.said}")
        return t

    def _enter(self, entry: Entry, flying: _Flying, autostart: bool | None = None) -> None:
        """Fly ``entry``'s moves from ``flying``'s point, then its follow-ups (a mission's end as with ``autostart``,
        default the executive's); with nothing to fly, rest where the moves end."""
        for move in entry.moves:
            self._MOVES[move](self, flying)
        self._targets = flying.targets
        autostart = self.autostart if autostart is None else autostart
        self._then = mission_end(self.flown.end, autostart) if entry.then is None else entry.then
        self._waiting = None
        self._begin(self.mode, flying.pieces or [self._standstill(flying.pos, flying.yaw)], flying.apply_usec)

    def _next_item(self) -> int | None:
        """The item the mission being executed flies to (the first not reached yet); None when none is executed."""
        if self._ending_seq is not None:
            return self._ending_seq
        if self.mode is not Mode.MISSION:
            return None
        if self._targets:
            return self._targets[0].seq
        upcoming = next((p.reached[0].seq for p in self._pieces if p.reached), None)
        return upcoming if upcoming is not None else self.flown.end_seq

    def _end_flight(self) -> None:
        """Disarmed: nothing to fly; a paused mission, the follow-ups and a commanded speed end with the flight."""
        self.phase, self.paused_at_seq, self.commanded_speed_m_s = None, None, None
        self._pieces, self._then, self._waiting = [], (), None
        self.settings = self._configured

    # --- the moves (``behaviour.Move``), each from where the one before ends ----------------
    def _brake(self, f: _Flying) -> None:
        ref = self._here(f.apply_usec).sample
        if np.linalg.norm(ref.vel) >= AT_REST_M_S:
            stop = Stop(ref.pos, ref.vel, ref.acc, ref.jerk, f.yaw)
            f.pieces.append(Piece(stop))
            f.pos = stop.end

    def _climb(self, f: _Flying) -> None:
        """Straight up from where the vehicle armed, to an altitude above home's ground."""
        s, ground, start, altitude_m = self.settings, self.home[2], self._armed_at, f.altitude_m
        if altitude_m is None and f.event is not Event.START:
            altitude_m = ground + s.takeoff_alt_m
        if altitude_m is None:
            altitude_m = (self.mission.takeoff_alt_m if self.mission.takeoff_alt_m is not None
                          else float(self.mission.start.pos[2]))
        top = np.array([start[0], start[1], max(altitude_m, ground + s.takeoff_alt_min_m)])
        self._fly_to(f, top, s.climb_speed_m_s, start=start)

    def _transit(self, f: _Flying) -> None:
        start = self.mission.start
        yaw = start.yaw_rad if math.isfinite(start.yaw_rad) else f.yaw
        transit = self._move(f.pos, start.pos, self.settings.transit_speed_m_s, f.yaw, yaw)
        f.pieces += [Piece(p.trajectory, reached=(start,)) for p in transit]
        f.targets = [] if transit else [start]  # already there: the start is reached as soon as the vehicle is
        f.pos, f.yaw = start.pos, yaw

    def _fly_mission(self, f: _Flying) -> None:
        self.flown = self.mission  # a mission uploaded meanwhile is the next START's, not this flight's
        tables = iter(self._mission_tables)
        for step in self.flown.steps:
            if isinstance(step, Hover):
                if not f.pieces:  # something to hold after: a standstill at the start
                    f.pieces.append(self._standstill(f.pos, f.yaw))
                f.pieces.append(Piece(hold_s=step.hold_s, reached=step.waypoints))
            else:
                f.pieces.append(Piece(step.trajectory, next(tables), reached=step.waypoints))

    def _go_to(self, f: _Flying) -> None:
        target, speed, yaw = f.goto
        end = f.pos if target is None else np.where(np.isnan(target), f.pos, target)
        self._fly_to(f, end, speed, yaw)
        f.said = "where it stops" if target is None else \
            f"to ({end[0]:.2f}, {end[1]:.2f}, {end[2]:.2f}) m at {speed:g} m/s"

    def _rtl_climb(self, f: _Flying) -> None:
        top = np.array([f.pos[0], f.pos[1], max(f.pos[2], self.home[2] + self.settings.rtl_alt_m)])
        self._fly_to(f, top, self.settings.climb_speed_m_s)
        f.pos = top

    def _return(self, f: _Flying) -> None:
        above = np.array([self.home[0], self.home[1], f.pos[2]])
        self._fly_to(f, above, self.settings.transit_speed_m_s)
        f.pos = above

    def _descend(self, f: _Flying) -> None:
        slow = self.home[2] + self.settings.slow_alt_m
        if f.pos[2] > slow + SAME_POINT_M:
            self._fly_to(f, np.array([f.pos[0], f.pos[1], slow]), self.settings.descent_speed_m_s)

    def _final_descent(self, f: _Flying) -> None:
        s = self.settings
        end = [f.pos[0], f.pos[1], self.home[2] - BELOW_GROUND_M]
        f.pieces.append(Piece(StraightMove(f.pos, end, s.land_speed_m_s, s.ramp_s, f.yaw)))

    _MOVES: Mapping[Move, Callable[[FlightExecutive, _Flying], None]] = MappingProxyType({
        Move.BRAKE: _brake, Move.CLIMB: _climb, Move.TRANSIT: _transit, Move.MISSION: _fly_mission,
        Move.GO_TO: _go_to, Move.RTL_CLIMB: _rtl_climb, Move.RETURN: _return, Move.DESCEND: _descend,
        Move.FINAL_DESCENT: _final_descent,
    })

    def _fly_to(self, f: _Flying, end: np.ndarray, speed: float, yaw_end: float | None = None,
                start: np.ndarray | None = None) -> None:
        """A straight move from ``start`` (default where the moves are) to ``end``; where the moves are is then its
        end, unless it was too short to fly."""
        moves = self._move(f.pos if start is None else start, end, speed, f.yaw, yaw_end)
        if moves:
            f.pieces += moves
            f.pos, f.yaw = np.asarray(end, float), f.yaw if yaw_end is None else yaw_end

    # --- pieces and phases ----------------------------------------------------------
    def _whole_periods(self, seconds: float) -> int:
        return math.ceil(round(seconds * 1e6) / self.period_usec) * self.period_usec

    def _standstill(self, pos, yaw: float) -> Piece:
        return Piece(StraightMove(pos, pos, 1.0, self.settings.ramp_s, yaw))

    def _begin(self, mode: Mode, pieces: list[Piece], start_usec: int) -> None:
        self._pieces, self._touchdown_since = list(pieces), None
        self._next_piece(mode, start_usec)

    def _next_piece(self, mode: Mode, start_usec: int) -> None:
        piece = self._pieces.pop(0)
        if piece.trajectory is None:  # hold where the last piece ended
            last = self.phase
            self.phase = Phase(mode, last.start_usec, start_usec + self._whole_periods(piece.hold_s), last.table)
        else:
            table = piece.table if piece.table is not None else self._tables(piece.trajectory)
            self.phase = Phase(mode, start_usec, start_usec + self._whole_periods(piece.trajectory.duration), table)
        if mode is Mode.MISSION:  # a waypoint not reached yet stays the next one to reach
            self._targets += piece.reached

    def _here(self, apply_usec: int) -> Reference:
        return self.at(apply_usec * 1e-6)

    def _move(self, start, end, speed: float, yaw0: float, yaw1: float | None = None) -> list[Piece]:
        if np.linalg.norm(np.asarray(end) - np.asarray(start)) < SAME_POINT_M and yaw1 in (None, yaw0):
            return []
        ramp_s = max(self.settings.ramp_s, RAMP_PEAK * speed / MOVE_ACCEL_MAX_M_S2)
        return [Piece(StraightMove(start, end, speed, ramp_s, yaw0, yaw1))]

    # --- the automatic transitions ----------------------------------------------------
    def update(self, state: State, time_usec: int) -> list[Transition | Reached]:
        """The automatic transitions and reached waypoints at the tick answering the sample at ``time_usec``."""
        apply_usec = time_usec + self.period_usec
        done: list[Transition | Reached] = []
        while self.autostart and not self.finished and self.mode in AUTOSTART:
            t = self._fire(AUTOSTART[self.mode], state, time_usec)
            if not t.accepted:
                break  # the pre-arm checks have not passed yet (``prearm`` says why): again on the next tick
            done.append(t)
        if self.mode is Mode.MISSION:
            done += self._reached(state, time_usec)
        if self.phase is not None and apply_usec >= self.phase.end_usec:
            if self._pieces:
                self._next_piece(self.mode, self.phase.end_usec)
            elif self._then:
                then, self._then = self._then, ()
                done += self._follow(then, state, time_usec)
            elif self._waiting is not None and apply_usec >= self._waiting[0]:
                then, self._waiting = self._waiting[1], None
                done += self._follow(then, state, time_usec)
        if self.mode in (Mode.LAND, Mode.RTL) and self._touched_down(state):
            if self._ending_seq is not None:  # the mission's LAND or RTL item is done
                done.append(Reached(self._ending_seq, time_usec))
            done.append(self._fire(Event.TOUCHDOWN, state, time_usec))
            self._ending_seq = None
            self.finished = True
        return done

    def _follow(self, then: tuple[Event | Wait, ...], state: State, time_usec: int) -> list[Transition]:
        """Give the follow-ups ``then`` in order, up to a ``Wait`` (the rest is due after it)."""
        done = []
        for k, step in enumerate(then):
            if isinstance(step, Wait):
                due = time_usec + self.period_usec + self._whole_periods(getattr(self.settings, step.setting))
                self._waiting = (due, then[k + 1:])
                break
            done.append(self._fire(step, state, time_usec))
            if own_landing(then, k):
                self._ending_seq = self.flown.end_seq
        return done

    def _reached(self, state: State, time_usec: int) -> list[Reached]:
        out = []
        while self._targets and np.linalg.norm(state.pos - self._targets[0].pos) <= self._targets[0].radius_m:
            target = self._targets.pop(0)
            # the NAV_LAND's point: the item is reached at the touchdown; a NAV_LOITER_UNLIM's: never
            if target.seq != self.flown.end_seq:
                out.append(Reached(target.seq, time_usec, target.jump_to_seq))
        return out

    def _touched_down(self, state: State) -> bool:
        s = self.settings
        if self._pieces or self.phase is None:  # not yet in the final descent (always the last piece)
            return False
        below = self.at(state.time_usec * 1e-6).sample.pos[2] < state.pos[2] - s.touchdown_lag_m
        if not below:
            self._touchdown_since = None
            return False
        if self._touchdown_since is None:
            self._touchdown_since = (state.time_usec, float(state.pos[2]))
        t0, z0 = self._touchdown_since
        held_s = (state.time_usec - t0) * 1e-6
        # the mean vertical speed over the window: the measured velocity alone is too noisy
        if abs(state.pos[2] - z0) > s.touchdown_speed_m_s * max(held_s, s.touchdown_s):
            self._touchdown_since = (state.time_usec, float(state.pos[2]))
            return False
        return held_s >= s.touchdown_s
