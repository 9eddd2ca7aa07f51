"""The flight executive: modes, the phases of a flight and the reference the controller follows.

Pure: no I/O and no clock. The vehicle loop calls ``update(state, time_usec)`` once per
tick with the estimate of the sample it answers; the executive makes the automatic
transitions of the commander's table (``commander.py``) and the pipeline reads the
reference at the command's apply time through ``at(time_s)``.

A flight with ``autostart`` (``flightstack run --mission FILE --autostart``)::

    DISARMED --pre-arm checks pass--> ARMED (home = where the vehicle rests)
      --START--> TAKEOFF: climb straight up from home to the first waypoint's altitude
                 (at least ``takeoff_alt_min_m`` above home), then straight to the first
                 waypoint if it is not right above home
      --TAKEOFF_DONE--> HOLD --START--> MISSION: the planned trajectory through the waypoints
      --MISSION_DONE--> HOLD at the last waypoint for ``settle_s``
      --LAND--> LAND: straight down at ``descent_speed_m_s`` to ``slow_alt_m`` above home, then
                at ``land_speed_m_s`` towards a point 1 m below the ground
      --TOUCHDOWN--> DISARMED: the flight is over.

Each piece is a rest-to-rest move (``trajectory/moves.py``) or the mission trajectory,
which starts and ends at rest, so the reference is continuous across the joins. A phase
starts on a tick, and lasts a whole number of periods; after its end the reference rests
at its last point until the next phase starts (that is also how HOLD holds).

Touchdown is detected, not assumed: in the final descent the vehicle has touched down
when the reference has been more than ``touchdown_lag_m`` below its estimated position
for ``touchdown_s`` while its mean vertical speed over that time stayed below
``touchdown_speed_m_s`` (the mean, from the positions: a single velocity sample is too
noisy). In
the air the vehicle follows the descending reference within millimetres, so neither
condition holds there; on the ground it stops while the reference goes on down.

Without ``autostart`` nothing happens until a command arrives (the ground station's,
with the MAVLink endpoint). ``airborne=True`` starts in MISSION at time 0, for a vehicle
already hovering at the first waypoint (the in-process loop's start, used to compare the
two): it holds at the end and does not land.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from flightstack.control.pipeline import ReferenceTable
from flightstack.messages import Reference, State
from flightstack.mission.commander import Event, Mode, Transition, next_mode
from flightstack.trajectory.base import Trajectory
from flightstack.trajectory.moves import StraightMove

SAME_POINT_M = 0.01
"""a transit shorter than this [m] is not flown"""
BELOW_GROUND_M = 1.0
"""the final descent aims this far [m] below home, so that it ends on the ground, not above it"""


@dataclass(frozen=True)
class FlightSettings:
    """How the vehicle takes off and lands (units in the names)."""

    takeoff_alt_min_m: float = 0.5
    """the takeoff climbs at least this high above home"""
    climb_speed_m_s: float = 1.0
    descent_speed_m_s: float = 1.0
    """descent speed down to ``slow_alt_m`` above home"""
    land_speed_m_s: float = 0.4
    """final descent speed, to touchdown"""
    slow_alt_m: float = 1.0
    ramp_s: float = 1.0
    """time to reach a move's speed from rest (7th-order ramp)"""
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
    """the tick (apply time) the phase starts at"""
    duration_usec: int
    """a whole number of periods; after it the reference rests at the phase's last point"""
    table: ReferenceTable

    @property
    def end_usec(self) -> int:
        return self.start_usec + self.duration_usec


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


class FlightExecutive:
    def __init__(self, mission: Trajectory, mission_table: ReferenceTable,
                 tables: Callable[[Trajectory], ReferenceTable], period_usec: int,
                 settings: FlightSettings | None = None, *, autostart: bool = True, airborne: bool = False):
        """``mission_table``: the mission's references (computed before the flight: it is the
        expensive one); ``tables`` makes the references of a takeoff or landing move."""
        self.mission = mission
        self.mission_table = mission_table
        self._tables = tables
        self.period_usec = int(period_usec)
        self.settings = settings if settings is not None else FlightSettings()
        self.autostart = autostart
        self.home: np.ndarray | None = None
        """where the vehicle armed [m] ENU; the ground is taken to be level at its height"""
        self.finished = False
        """the flight is over (landed and disarmed)"""
        self.prearm: str | None = None
        """the last pre-arm refusal, None when the checks passed"""
        self._home_yaw = 0.0
        self._legs: list[StraightMove] = []
        self._hold_until = 0
        self._touchdown_since: tuple[int, float] | None = None
        if airborne:
            self.mode = Mode.MISSION
            self.phase: Phase | None = Phase(Mode.MISSION, 0, self._whole_periods(mission.duration), mission_table)
        else:
            self.mode = Mode.DISARMED
            self.phase = None

    # --- the reference ------------------------------------------------------------
    def at(self, time_s: float) -> Reference:
        """The reference at ``time_s`` [s] (the pipeline's lookup)."""
        if self.phase is None:
            raise RuntimeError(f"no reference in {self.mode.value}: the vehicle is not flying")
        return self.phase.table.at(time_s - self.phase.start_usec * 1e-6)

    # --- transitions ----------------------------------------------------------------
    def _whole_periods(self, seconds: float) -> int:
        return math.ceil(round(seconds * 1e6) / self.period_usec) * self.period_usec

    def _apply(self, event: Event) -> Transition:
        t = next_mode(self.mode, event)
        self.mode = t.mode
        return t

    def _start_phase(self, mode: Mode, trajectory: Trajectory, start_usec: int, table=None) -> None:
        table = table if table is not None else self._tables(trajectory)
        self.phase = Phase(mode, start_usec, self._whole_periods(trajectory.duration), table)

    def _start_legs(self, mode: Mode, legs: list[StraightMove], start_usec: int) -> None:
        self._legs = legs[1:]
        self._start_phase(mode, legs[0], start_usec)

    def _takeoff_legs(self) -> list[StraightMove]:
        s, home = self.settings, self.home
        first = self.mission.sample(0.0)
        top = np.array([home[0], home[1], max(first.pos[2], home[2] + s.takeoff_alt_min_m)])
        yaw0 = float(self._home_yaw)
        legs = [StraightMove(home, top, s.climb_speed_m_s, s.ramp_s, yaw0, float(first.yaw))]
        if np.linalg.norm(first.pos - top) > SAME_POINT_M:
            legs.append(StraightMove(top, first.pos, s.climb_speed_m_s, s.ramp_s, float(first.yaw)))
        return legs

    def _landing_legs(self, at: Reference) -> list[StraightMove]:
        s, home = self.settings, self.home
        here, yaw = np.asarray(at.sample.pos, float), float(at.sample.yaw)
        legs = []
        slow = home[2] + s.slow_alt_m
        if here[2] > slow + SAME_POINT_M:
            legs.append(StraightMove(here, [here[0], here[1], slow], s.descent_speed_m_s, s.ramp_s, yaw))
            here = legs[-1].end
        legs.append(StraightMove(here, [here[0], here[1], home[2] - BELOW_GROUND_M], s.land_speed_m_s, s.ramp_s, yaw))
        return legs

    def _touched_down(self, state: State) -> bool:
        s = self.settings
        if self._legs:  # not yet in the final descent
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

    def update(self, state: State, time_usec: int) -> list[Transition]:
        """The automatic transitions at the tick answering the sample at ``time_usec`` [us].

        The command computed at this tick is applied one period later; the phases are
        laid out in apply time."""
        apply_usec = time_usec + self.period_usec
        done: list[Transition] = []
        if self.mode is Mode.DISARMED and self.autostart and not self.finished:
            self.prearm = prearm_failure(state, self.settings)
            if self.prearm is None:
                done.append(self._apply(Event.ARM))
                self.home, self._home_yaw = np.array(state.pos, float), float(state.euler[2])
        if self.mode is Mode.ARMED and self.autostart:
            done.append(self._apply(Event.START))
            self._start_legs(Mode.TAKEOFF, self._takeoff_legs(), apply_usec)
            return done
        if self.phase is not None and apply_usec >= self.phase.end_usec:
            done += self._phase_ended(apply_usec)
        if self.mode is Mode.LAND and self._touched_down(state):
            done.append(self._apply(Event.TOUCHDOWN))
            self.finished, self.phase = True, None
        return done

    def _phase_ended(self, apply_usec: int) -> list[Transition]:
        """The current phase has ended: start its next leg, or end its mode."""
        if self._legs:
            self._start_phase(self.phase.mode, self._legs.pop(0), self.phase.end_usec)
            return []
        done: list[Transition] = []
        if self.mode is Mode.TAKEOFF:
            done.append(self._apply(Event.TAKEOFF_DONE))
            done.append(self._apply(Event.START))
            self._start_phase(Mode.MISSION, self.mission, self.phase.end_usec, self.mission_table)
        elif self.mode is Mode.MISSION:
            done.append(self._apply(Event.MISSION_DONE))
            self.phase = Phase(Mode.HOLD, self.phase.start_usec, self.phase.duration_usec, self.phase.table)
            self._hold_until = apply_usec + self._whole_periods(self.settings.settle_s)
        elif self.mode is Mode.HOLD and self.autostart and self.home is not None and apply_usec >= self._hold_until:
            done.append(self._apply(Event.LAND))
            self._start_legs(Mode.LAND, self._landing_legs(self.at(apply_usec * 1e-6)), apply_usec)
        return done
