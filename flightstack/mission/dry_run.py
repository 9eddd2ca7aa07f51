"""What the vehicle will fly with a mission, found without flying it: the flight executive itself
(``flight.py``), driven tick by tick by a vehicle that follows its reference exactly.

The dry run is a flight as ``gcs fly`` and ``flightstack run --autostart`` fly one: arm at home
(at rest on level ground, world ENU, ``home``), take off, fly the planned mission (``semantics.py``)
from its first item, and end as the mission says: LAND or RTL to touchdown, a hold of ``settle_s``
and a landing for a mission that ends hovering, a hover without end for NAV_LOITER_UNLIM (the dry
run stops when the hover begins). The executive is the vehicle's, with the vehicle's settings and
control period, so the modes, the pieces between the legs (the climb, the transit to the first
waypoint, the return, the descents), the items reached and the touchdown are the vehicle's own;
only the tracking is perfect: the measured state is the reference, at rest on the ground where
the reference goes below it (so the executive's touchdown detection ends the landing as on the
vehicle, a touchdown window after the ground is reached).

The result is the whole flight as one trajectory (``Flight.trajectory``: the reference from
arming to touchdown, which the feasibility checker and the plan figure take as any other) and the
flight's events: each mode change and each item reached, with its time. Pure: no I/O, no clock.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flightstack.messages import FlatSample, State
from flightstack.mission.commander import Mode, Transition
from flightstack.mission.flight import FlightExecutive, FlightSettings, Reached
from flightstack.mission.semantics import PlannedMission
from flightstack.trajectory.base import Trajectory, as_times

MAX_FLIGHT_FACTOR = 4.0
"""a dry run longer than this times the flight's pieces (plus ``MAX_FLIGHT_SLACK_S``) is a fault: it stops"""
MAX_FLIGHT_SLACK_S = 600.0


class _SampleTable:
    """The executive's reference table of one trajectory without the flatness map (the dry run reads ``.sample``
    only): the samples at the control ticks k / rate, computed at once, looked up as ``ReferenceTable`` does."""

    def __init__(self, trajectory: Trajectory, rate_hz: float):
        self.trajectory, self.rate_hz = trajectory, rate_hz
        self._n = int(np.ceil(trajectory.duration * rate_hz)) + 2
        self._stacked = trajectory.sample(np.arange(self._n) / rate_hz)

    def at(self, time_s: float) -> _Sampled:
        k = min(max(round(time_s * self.rate_hz), 0), self._n - 1)
        s = self._stacked
        return _Sampled(FlatSample(float(s.t[k]), s.pos[k], s.vel[k], s.acc[k], s.jerk[k], s.snap[k], float(s.yaw[k]),
                                   float(s.yaw_rate[k]), float(s.yaw_acc[k])))


@dataclass(frozen=True)
class _Sampled:
    sample: FlatSample


@dataclass(frozen=True)
class FlightEvent:
    time_s: float
    """[s] since arming"""
    text: str
    """a mode change (``takeoff``, ``mission``, ...) or ``item N reached``"""
    seq: int | None = None
    """the item reached, None for a mode change"""


class FlownTrajectory:
    """The executive's phases one after the other, as one trajectory: the reference from arming (t = 0) to the end
    of the dry run; each phase is its piece sampled from the piece's start (a hold keeps the piece it holds)."""

    def __init__(self, phases: list[tuple[float, Trajectory]], duration_s: float, home: np.ndarray, home_yaw: float):
        self.starts = np.array([start for start, _ in phases])
        self.pieces = [piece for _, piece in phases]
        self.duration = float(duration_s)
        self._home, self._home_yaw = home, home_yaw

    def sample(self, t: float | np.ndarray) -> FlatSample:
        times, scalar = as_times(t)
        which = np.searchsorted(self.starts, times, side="right") - 1
        n = times.size
        vec = {name: np.zeros((n, 3)) for name in ("pos", "vel", "acc", "jerk", "snap")}
        vec["pos"][:] = self._home
        yaw = {name: np.zeros(n) for name in ("yaw", "yaw_rate", "yaw_acc")}
        yaw["yaw"][:] = self._home_yaw
        for k in np.unique(which[which >= 0]):
            mask = which == k
            s = self.pieces[k].sample(times[mask] - self.starts[k])
            for name, column in (vec | yaw).items():
                column[mask] = getattr(s, name)
        if scalar:
            return FlatSample(float(times[0]), *(v[0] for v in vec.values()), *(float(v[0]) for v in yaw.values()))
        return FlatSample(times, *vec.values(), *yaw.values())


@dataclass(frozen=True)
class Flight:
    trajectory: FlownTrajectory
    """the reference from arming to the end (touchdown, or the start of a NAV_LOITER_UNLIM's hover)"""
    events: tuple[FlightEvent, ...]
    end: str
    """``landed`` (touchdown: disarmed) or ``loitering`` (NAV_LOITER_UNLIM: hovering until commanded)"""

    @property
    def duration_s(self) -> float:
        return self.trajectory.duration

    @property
    def reached(self) -> tuple[FlightEvent, ...]:
        return tuple(e for e in self.events if e.seq is not None)

    def mode_times(self) -> dict[str, float]:
        """[s] the time from each mode's first start to the next mode's, summed over the flight, by mode name."""
        changes = [e for e in self.events if e.seq is None]
        spent: dict[str, float] = {}
        for here, after in zip(changes, [*changes[1:], None], strict=True):
            end = after.time_s if after is not None else self.duration_s
            spent[here.text] = spent.get(here.text, 0.0) + end - here.time_s
        return spent


def _state(time_usec: int, pos, vel, yaw: float, ground_z: float) -> State:
    """A level vehicle at ``pos`` moving at ``vel``, standing on the ground where ``pos`` is below it."""
    pos, vel = np.array(pos, float), np.array(vel, float)
    if pos[2] < ground_z:
        pos[2], vel = ground_z, np.zeros(3)
    zero = np.zeros(3)
    return State(time_usec, pos, vel, np.array([0.0, 0.0, yaw]), zero, zero)


def dry_run(mission: PlannedMission, settings: FlightSettings, period_usec: int,
            home: np.ndarray | None = None, home_yaw: float = 0.0) -> Flight:
    """Fly ``mission`` with the flight executive (autostart: arm, take off, the mission, its end) at the control
    period ``period_usec`` [us], from ``home`` [m] world ENU (default the origin) on the ground."""
    home = np.zeros(3) if home is None else np.asarray(home, float)
    rate_hz = 1e6 / period_usec
    ex = FlightExecutive(lambda trajectory: _SampleTable(trajectory, rate_hz), period_usec, settings, mission=mission, autostart=True)
    travel_m = 3.0 * float(np.linalg.norm(mission.start.pos - home)) + settings.rtl_alt_m
    slowest = min(settings.climb_speed_m_s, settings.descent_speed_m_s, settings.land_speed_m_s,
                  settings.transit_speed_m_s)
    limit_usec = round((MAX_FLIGHT_FACTOR * (mission.duration_s + travel_m / slowest) + MAX_FLIGHT_SLACK_S) * 1e6)
    events: list[FlightEvent] = []
    phases: list[tuple[float, Trajectory]] = []
    phase = None
    state = _state(0, home, np.zeros(3), home_yaw, float(home[2]))
    t_usec = 0
    while True:
        for out in ex.update(state, t_usec):
            if isinstance(out, Reached):
                events.append(FlightEvent(out.time_usec * 1e-6, f"item {out.seq} reached", out.seq))
            elif isinstance(out, Transition) and out.accepted:
                events.append(FlightEvent(t_usec * 1e-6, out.mode.value))
        if ex.phase is not None and ex.phase is not phase:
            if phase is None or ex.phase.table is not phase.table:  # a hold keeps the table of the piece it holds
                phases.append((ex.phase.start_usec * 1e-6, ex.phase.table.trajectory))
            phase = ex.phase
        if ex.finished:
            end = "landed"
            break
        if ex.mode is Mode.MISSION and mission.end == "loiter" and ex.idle(t_usec):
            end = "loitering"
            break
        if t_usec > limit_usec:
            raise RuntimeError(f"the dry run did not end within {limit_usec * 1e-6:.0f} s of flight")
        t_usec += period_usec
        if ex.phase is None:  # armed, not flying yet: at rest
            state = _state(t_usec, state.pos, np.zeros(3), float(state.euler[2]), float(home[2]))
        else:  # on its reference
            ref = ex.at(t_usec * 1e-6).sample
            state = _state(t_usec, ref.pos, ref.vel, float(ref.yaw), float(home[2]))
    duration = t_usec * 1e-6
    return Flight(FlownTrajectory(phases, duration, home, home_yaw), tuple(events), end)


def straight_leg_length_m(mission: PlannedMission) -> float:
    """[m] the mission's waypoints joined by straight lines, from its start (corners not rounded)."""
    points = [mission.start.pos] + [wp.pos for seg in mission.segments for wp in seg.waypoints]
    return float(np.linalg.norm(np.diff(np.array(points), axis=0), axis=1).sum()) if len(points) > 1 else 0.0
