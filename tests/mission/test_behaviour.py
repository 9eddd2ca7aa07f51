"""Every (mode, command) pair the vehicle accepts, flown: the executive on a reference it follows exactly, put in each
mode while it moves, given each command, and flown on until it settles. What each command must fly is written here
from the flight rules (``docs/running.md``: HOLD brakes and hovers, LAND comes down where it stops, RTL climbs, goes
home and lands there, a reposition goes to its target, START flies the mission's items in order, ...), never read
from ``behaviour.py``'s table; a refused pair changes nothing."""

import math
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from flightstack.messages import State
from flightstack.mission.behaviour import ENTRIES, table_markdown
from flightstack.mission.commander import CONDITIONS, TRANSITIONS, Event, Mode
from flightstack.mission.flight import FlightExecutive, FlightSettings, Reached
from flightstack.mission.items import MissionItem
from flightstack.mission.semantics import plan_mission
from flightstack.params import VehicleParams

PERIOD_USEC = 20_000
"""the executive ticks at 50 Hz here: its moves do not depend on the rate, and the tests fly five times faster"""
S = FlightSettings()
TARGET = np.array([-2.0, 1.5, 3.5])
"""a reposition's target [m] ENU"""
WAYPOINTS = [(2.0, 0.0, 2.0), (4.0, 0.0, 2.0), (4.0, 2.0, 2.5)]
"""the mission's items [m] ENU, seq 0..2: it starts away from home, ends hovering at the last"""
BRAKE_M = 3.0
"""a brake (HOLD, LAND, RTL mid-flight) from the speeds flown here, about 2 m/s, stops within this [m]: it
decelerates at about 1 m/s^2 on the mean, so from 2.4 m/s (the spline's fastest) in 2.9 m at most"""


class Table:
    """A trajectory's reference at any time, clamped to its span (what the executive's tables give)."""

    def __init__(self, trajectory):
        self.trajectory = trajectory

    def at(self, time_s):
        return SimpleNamespace(sample=self.trajectory.sample(min(max(time_s, 0.0), self.trajectory.duration)))


def mission():
    items = [MissionItem(k, mavlink.MAV_FRAME_LOCAL_ENU, mavlink.MAV_CMD_NAV_WAYPOINT, x=round(x * 1e4),
                         y=round(y * 1e4), z=z, param4=math.nan) for k, (x, y, z) in enumerate(WAYPOINTS)]
    return plan_mission(items, VehicleParams(), "spline", 2.0)


@dataclass
class Follower:
    """The executive driven by a vehicle exactly on its reference (on the ground where the reference is below it)."""

    ex: FlightExecutive
    t_usec: int = 0
    modes: list = None
    reached: list = None

    def __post_init__(self):
        self.modes, self.reached = [self.ex.mode], []

    def state(self) -> State:
        if self.ex.phase is None:
            pos, vel, yaw = np.zeros(3), np.zeros(3), 0.0
        else:
            ref = self.ex.at(self.t_usec * 1e-6).sample
            pos, vel, yaw = np.array(ref.pos, float), np.array(ref.vel, float), float(ref.yaw)
            if pos[2] < 0.0:
                pos[2], vel = 0.0, np.zeros(3)
        zero = np.zeros(3)
        return State(self.t_usec, pos, vel, np.array([0.0, 0.0, yaw]), zero, zero)

    def fly(self, seconds=None, until=None, max_s=90.0):
        """Tick for ``seconds``, or until ``until(executive)`` holds; the reference positions flown."""
        end = self.t_usec + round((seconds if seconds is not None else max_s) * 1e6)
        path = [self.state().pos] if self.ex.phase is not None else []
        while self.t_usec < end and not (until is not None and until(self.ex)):
            for out in self.ex.update(self.state(), self.t_usec):
                if isinstance(out, Reached):
                    self.reached.append(out.seq)
                elif out.accepted and out.mode is not self.modes[-1]:
                    self.modes.append(out.mode)
            self.t_usec += PERIOD_USEC
            if self.ex.phase is not None:
                path.append(self.state().pos)
        assert until is None or until(self.ex), f"not settled within {max_s} s: {self.ex.mode}"
        return np.array(path)

    def give(self, event, **kwargs):
        if event is Event.REPOSITION:
            t = self.ex.reposition(self.state(), self.t_usec, TARGET, **kwargs)
        else:
            t = self.ex.command(event, self.state(), self.t_usec, **kwargs)
        if t.accepted and t.mode is not self.modes[-1]:
            self.modes.append(t.mode)
        return t


    def settled(self) -> bool:
        """Back on the ground, or at rest in the air with nothing left to fly."""
        ex = self.ex
        return ex.mode is Mode.DISARMED or (ex.mode is Mode.HOLD and ex.idle(self.t_usec) and
                                            np.linalg.norm(ex.at(ex.phase.end_usec * 1e-6).sample.vel) < 1e-9)


def in_mode(mode: Mode) -> Follower:
    """An executive in ``mode``, moving if the mode moves (mid-climb, mid-mission, mid-descent, mid-return)."""
    f = Follower(FlightExecutive(Table, PERIOD_USEC, S, mission=mission()))
    if mode is Mode.DISARMED:
        return f
    assert f.give(Event.ARM).accepted
    if mode is Mode.ARMED:
        return f
    if mode is Mode.MISSION or mode is Mode.RTL:
        assert f.give(Event.START).accepted
        f.fly(until=lambda ex: ex.mode is Mode.MISSION)
        f.fly(2.5)
        if mode is Mode.RTL:
            assert f.give(Event.RTL).accepted
            f.fly(1.0)
    else:
        assert f.give(Event.TAKEOFF, altitude_m=3.0).accepted
        f.fly(1.0)
        if mode in (Mode.HOLD, Mode.LAND):
            f.fly(until=lambda ex: ex.mode is Mode.HOLD)
            f.fly(0.5)
        if mode is Mode.LAND:
            assert f.give(Event.LAND).accepted
            f.fly(1.0)
    assert f.ex.mode is mode
    return f


COMMANDS = [e for e in Event if e not in CONDITIONS]
ACCEPTED = sorted(((m, e) for (m, e) in TRANSITIONS if e not in CONDITIONS), key=lambda p: (p[0].value, p[1].value))
REFUSED = [(m, e) for m in Mode for e in COMMANDS if (m, e) not in TRANSITIONS]


def test_the_table_has_a_row_for_every_pair_the_commander_accepts_and_docs_show_it():
    assert set(ENTRIES) == set(TRANSITIONS)
    running = Path(__file__).resolve().parents[2] / "docs" / "running.md"
    assert table_markdown() in running.read_text(encoding="utf-8")


@pytest.mark.timeout(60)
@pytest.mark.parametrize("mode, event", ACCEPTED, ids=lambda x: x.value)
def test_each_accepted_command_flies_what_the_rules_say(mode, event):
    f = in_mode(mode)
    ex = f.ex
    phase = ex.phase
    was = ex.at((f.t_usec + PERIOD_USEC) * 1e-6).sample.pos.copy() if phase is not None else None
    t = f.give(event)
    assert t.accepted, t.reason
    if event in (Event.KILL, Event.DISARM):  # the motors stop at once, in the air too (KILL)
        assert ex.mode is Mode.DISARMED and ex.phase is None
        return
    if event is Event.ARM:
        assert ex.mode is Mode.ARMED and np.allclose(ex.home, 0.0) and ex.phase is None
        return
    if ex.mode is mode and event is not Event.REPOSITION and event is not Event.START:  # a client's repeat
        assert ex.phase is phase  # nothing new is flown
    path = f.fly(until=lambda ex: f.settled())
    home = np.zeros(3)
    if event is Event.HOLD:  # brakes and hovers near where it was
        assert f.modes[-1] is Mode.HOLD
        assert np.linalg.norm(path[-1] - was) < BRAKE_M
        assert np.ptp(f.fly(0.5), axis=0).max() < 1e-6  # and stays there, at rest (within a micrometre)
    elif event is Event.REPOSITION:
        assert f.modes[-1] is Mode.HOLD and np.allclose(path[-1], TARGET, atol=1e-6)
    elif event is Event.LAND:  # comes down where it stops, and disarms at the touchdown
        assert f.modes[-2:] == [Mode.LAND, Mode.DISARMED]
        assert path[-1][2] == 0.0 and np.linalg.norm(path[-1][:2] - was[:2]) < BRAKE_M
        assert np.all(np.diff(path[-int(1e6 / PERIOD_USEC):, 2]) <= 1e-12)  # straight down at the end
    elif event is Event.RTL:  # climbs to the return altitude, goes home and lands there
        assert f.modes[-2:] == [Mode.RTL, Mode.DISARMED]
        assert path[:, 2].max() >= S.rtl_alt_m - 1e-9
        assert np.allclose(path[-1], home, atol=1e-6)
    elif event is Event.TAKEOFF:  # straight up above home to MIS_TAKEOFF_ALT, then hovers
        assert f.modes[-2:] == [Mode.TAKEOFF, Mode.HOLD]
        assert np.allclose(path[:, :2], 0.0, atol=1e-9)
        assert path[-1][2] == pytest.approx(S.takeoff_alt_m, abs=1e-6)
    elif event is Event.START:  # (from the ground: a takeoff first) every item in order, then a hover at the last
        expected = [Mode.TAKEOFF, Mode.HOLD, Mode.MISSION, Mode.HOLD] if mode is Mode.ARMED else [Mode.MISSION,
                                                                                                  Mode.HOLD]
        assert f.modes[-len(expected):] == expected
        assert f.reached[-3:] == [0, 1, 2] and f.reached.count(2) == 1
        assert np.allclose(path[-1], WAYPOINTS[-1], atol=1e-6)
    else:
        pytest.fail(f"no rule written for {event}")


@pytest.mark.timeout(60)
@pytest.mark.parametrize("mode, event", REFUSED, ids=lambda x: x.value)
def test_each_refused_command_says_why_and_changes_nothing(mode, event):
    f = in_mode(mode)
    ex = f.ex
    phase, home, paused, settings = ex.phase, ex.home, ex.paused_at_seq, ex.settings
    t = f.give(event)
    assert not t.accepted and t.mode is mode and t.reason
    assert ex.mode is mode and ex.phase is phase and ex.home is home and ex.paused_at_seq == paused
    assert ex.settings == settings


@pytest.mark.timeout(60)
def test_the_conditions_come_in_a_flight_in_order_and_a_takeoff_for_a_start_goes_on_with_the_mission():
    f = in_mode(Mode.ARMED)
    f.give(Event.START)
    f.fly(until=lambda ex: f.settled())
    assert f.modes == [Mode.DISARMED, Mode.ARMED, Mode.TAKEOFF, Mode.HOLD, Mode.MISSION, Mode.HOLD]
    f.give(Event.LAND)
    f.fly(until=lambda ex: f.settled())
    assert f.modes[-2:] == [Mode.LAND, Mode.DISARMED] and f.ex.phase is None


@pytest.mark.timeout(60)
@pytest.mark.parametrize("event", [Event.LAND, Event.RTL])
def test_an_airborne_start_has_a_home_on_the_ground_below_it_to_land_and_return_to(event):
    f = Follower(FlightExecutive(Table, PERIOD_USEC, S, mission=mission(), airborne=True))
    assert np.allclose(f.ex.home, [WAYPOINTS[0][0], WAYPOINTS[0][1], 0.0])
    f.fly(3.0)
    assert f.give(event).accepted
    path = f.fly(until=lambda ex: f.settled())
    assert f.ex.mode is Mode.DISARMED and path[-1][2] == 0.0  # on the ground, disarmed
    if event is Event.RTL:
        assert np.allclose(path[-1], [WAYPOINTS[0][0], WAYPOINTS[0][1], 0.0], atol=1e-6)  # at home


@pytest.mark.timeout(60)
def test_an_airborne_start_with_autostart_hovers_at_the_end_and_does_not_land():
    f = Follower(FlightExecutive(Table, PERIOD_USEC, S, mission=mission(), autostart=True, airborne=True))
    f.fly(until=lambda ex: ex.mode is Mode.HOLD)
    path = f.fly(3 * S.settle_s)  # long past the settle time an autostart from the ground lands after
    assert f.modes == [Mode.MISSION, Mode.HOLD] and f.reached == [0, 1, 2]
    assert np.allclose(path, WAYPOINTS[-1], atol=1e-6)
