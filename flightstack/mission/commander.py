"""The vehicle's flight modes as a pure transition table: ``next_mode(mode, event)``.

No I/O, no clock and no state of its own: the executive (``mission/flight.py``) owns the
current mode and feeds events in; a refused event leaves the mode as it was and says
why, so that a command can be answered with a clear refusal (COMMAND_ACK DENIED and a
STATUSTEXT, with the ground station).

Modes::

    DISARMED  on the ground, motors stopped
    ARMED     on the ground, motors armed (stopped until takeoff)
    TAKEOFF   climbing from the ground to the takeoff point, then on to the mission's start
    HOLD      hovering at rest at a point
    MISSION   flying the planned trajectory through the waypoints
    LAND      descending until touchdown is detected
    RTL       returning to above home, then descending until touchdown

Events are commands (ARM, DISARM, KILL, TAKEOFF, START, HOLD, REPOSITION, LAND, RTL) and conditions
the executive detects (TAKEOFF_DONE, MISSION_DONE, TOUCHDOWN, SENSOR_LOSS: ``CONDITIONS``). REPOSITION
(MAV_CMD_DO_REPOSITION, MAVSDK's ``goto_location``, QGC's "go to location") holds at a new point: HOLD
from every flying mode, HOLD too (a new point is not a repeat). SENSOR_LOSS stops the motors in
every mode: without a position the vehicle cannot fly (in SITL the failsafe is a motor stop,
reported, with a non-zero exit). KILL is the operator's emergency
stop (a forced disarm: COMPONENT_ARM_DISARM with 21196, MAVSDK's ``kill()``, QGC's emergency
stop): the motors stop in every mode, in the air too, as PX4 does.

HOLD in HOLD, LAND in LAND and RTL in RTL are accepted: a client repeats a mode switch whose
answer it missed, and PX4's Commander accepts a switch to the mode it is in (the executive
then changes nothing).

What the vehicle flies on each of these transitions is the table of ``behaviour.py``, keyed as this one.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from types import MappingProxyType


class Mode(Enum):
    DISARMED = "disarmed"
    ARMED = "armed"
    TAKEOFF = "takeoff"
    HOLD = "hold"
    MISSION = "mission"
    LAND = "land"
    RTL = "rtl"

    @property
    def airborne(self) -> bool:
        """The controller flies the vehicle in this mode (it may still be on the ground at its start or end)."""
        return self in (Mode.TAKEOFF, Mode.HOLD, Mode.MISSION, Mode.LAND, Mode.RTL)


class Event(Enum):
    ARM = "arm"
    DISARM = "disarm"
    TAKEOFF = "takeoff"
    START = "start mission"
    HOLD = "hold"
    REPOSITION = "reposition"
    LAND = "land"
    RTL = "return to launch"
    TAKEOFF_DONE = "takeoff done"
    MISSION_DONE = "mission done"
    TOUCHDOWN = "touchdown"
    SENSOR_LOSS = "sensor loss"
    KILL = "kill"


CONDITIONS = frozenset({Event.TAKEOFF_DONE, Event.MISSION_DONE, Event.TOUCHDOWN, Event.SENSOR_LOSS})
"""the events the vehicle detects; every other event is a command"""

M, E = Mode, Event
TRANSITIONS = MappingProxyType({
    (M.DISARMED, E.ARM): M.ARMED,
    (M.ARMED, E.DISARM): M.DISARMED,
    (M.ARMED, E.TAKEOFF): M.TAKEOFF,
    (M.ARMED, E.START): M.TAKEOFF,  # a mission started on the ground takes off first
    (M.TAKEOFF, E.TAKEOFF_DONE): M.HOLD,
    (M.TAKEOFF, E.HOLD): M.HOLD,
    (M.TAKEOFF, E.LAND): M.LAND,
    (M.TAKEOFF, E.RTL): M.RTL,
    (M.HOLD, E.START): M.MISSION,
    (M.HOLD, E.HOLD): M.HOLD,  # the mode it is in: accepted (a client's repeat)
    (M.HOLD, E.LAND): M.LAND,
    (M.HOLD, E.RTL): M.RTL,
    (M.MISSION, E.START): M.MISSION,  # again, from the (new) current item: MISSION_SET_CURRENT in flight
    (M.MISSION, E.MISSION_DONE): M.HOLD,
    (M.MISSION, E.HOLD): M.HOLD,
    (M.MISSION, E.LAND): M.LAND,
    (M.MISSION, E.RTL): M.RTL,
    (M.LAND, E.HOLD): M.HOLD,
    (M.LAND, E.LAND): M.LAND,  # the mode it is in: accepted, nothing changes
    (M.LAND, E.TOUCHDOWN): M.DISARMED,
    (M.RTL, E.HOLD): M.HOLD,
    (M.RTL, E.LAND): M.LAND,
    (M.RTL, E.RTL): M.RTL,  # the mode it is in: accepted, nothing changes
    (M.RTL, E.TOUCHDOWN): M.DISARMED,
    **{(mode, E.REPOSITION): M.HOLD for mode in M if mode.airborne},  # HOLD at the new point
    **{(mode, E.SENSOR_LOSS): M.DISARMED for mode in M},
    **{(mode, E.KILL): M.DISARMED for mode in M},
})
"""(mode, event) -> the next mode; every pair not listed is refused"""


@dataclass(frozen=True)
class Transition:
    mode: Mode
    """the mode after the event (the same mode when refused)"""
    accepted: bool
    reason: str
    """what happened, or why the event was refused: a sentence for a person"""


def _refusal(mode: Mode, event: Event) -> str:
    if event is Event.DISARM and mode.airborne:
        return f"cannot disarm in {mode.value}: the vehicle is flying (land first)"
    if event is Event.ARM:
        return f"already {mode.value}"
    if event in (Event.TAKEOFF, Event.START) and mode is Mode.DISARMED:
        return f"cannot {event.value} while disarmed: arm first"
    if event in (Event.HOLD, Event.REPOSITION, Event.LAND, Event.RTL) and not mode.airborne:
        first = " (take off first)" if event is Event.REPOSITION else ""
        return f"cannot {event.value} in {mode.value}: the vehicle is not flying{first}"
    if event is Event.TAKEOFF and mode.airborne:
        return f"cannot take off in {mode.value}: the vehicle is flying already"
    return f"{event.value} does not apply in {mode.value}"


def next_mode(mode: Mode, event: Event) -> Transition:
    """The transition ``event`` makes from ``mode``, or its refusal."""
    after = TRANSITIONS.get((mode, event))
    if after is None:
        return Transition(mode, False, _refusal(mode, event))
    return Transition(after, True, f"{event.value}: {mode.value} -> {after.value}")
