"""What the flight executive does on each accepted (mode, event), as data: the moves it flies, in order, and the
events it then gives itself.

``commander.py`` says which mode an event leads to; this table says what the vehicle flies on the way. Its keys
are exactly the commander's (``TRANSITIONS``), so every (mode, event) pair the vehicle accepts has one row here,
visible and tested (``tests/mission/test_behaviour.py`` flies each), and ``docs/running.md`` shows the table as
``table_markdown()`` renders it. The executive (``flight.py``) runs it: no state of its own here, no numbers (the
speeds and heights are the flight settings'), no I/O.

Each move starts where the one before it ends (the first where the reference is, or at home on the ground):

* ``BRAKE``: a smooth stop, if the reference moves (``trajectory/moves.Stop``); nothing if it rests;
* ``CLIMB``: straight up from home to the takeoff altitude;
* ``TRANSIT``: straight to the mission's first item (its current one), turning to its yaw;
* ``MISSION``: the planned mission's legs and hovers (``semantics.py``), each item reported as it is reached;
* ``GO_TO``: straight to a reposition's target at its speed, turning to its yaw;
* ``RTL_CLIMB``: straight up to ``rtl_alt_m`` above home, if lower; ``RETURN``: straight to above home;
* ``DESCEND``: straight down to ``slow_alt_m`` above home, if higher; ``FINAL_DESCENT``: down at
  ``land_speed_m_s`` towards 1 m below home's height, until the touchdown is detected.

A row without moves changes nothing that is flown: the reference goes on as it was (a condition met, the mode
the vehicle is in already: a client's repeat, PX4's Commander accepts a switch to the current mode), or the flight
ends (DISARMED). A row with moves replaces whatever was being flown, and with nothing to fly rests where its moves
end. Its follow-ups (``then``) are given once its last move has been flown, in order; a ``Wait`` waits that
setting's time first; ``then=None`` is for a mission: what its end says (``mission_end``).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from types import MappingProxyType

from flightstack.mission.commander import Event, Mode, next_mode


class Move(Enum):
    BRAKE = "brake"
    CLIMB = "climb"
    TRANSIT = "transit"
    MISSION = "mission"
    GO_TO = "go to"
    RTL_CLIMB = "climb to the return altitude"
    RETURN = "return above home"
    DESCEND = "descend"
    FINAL_DESCENT = "final descent"


@dataclass(frozen=True)
class Wait:
    """A follow-up's pause: the flight setting (seconds) to wait before the next follow-up."""

    setting: str


@dataclass(frozen=True)
class Entry:
    moves: tuple[Move, ...] = ()
    """flown in order from where the reference is; () : nothing flown changes"""
    then: tuple[Event | Wait, ...] | None = ()
    """given once the moves have been flown; None: as the mission ends (``mission_end``)"""


M, E = Mode, Event
STOP = (Move.BRAKE,)
LANDING = (Move.BRAKE, Move.DESCEND, Move.FINAL_DESCENT)
RETURN = (Move.BRAKE, Move.RTL_CLIMB, Move.RETURN, Move.DESCEND, Move.FINAL_DESCENT)
MISSION = (Move.BRAKE, Move.TRANSIT, Move.MISSION)
FLYING = tuple(m for m in M if m.airborne)

ENTRIES = MappingProxyType({
    (M.DISARMED, E.ARM): Entry(),  # home is where the vehicle rests
    (M.ARMED, E.DISARM): Entry(),
    (M.ARMED, E.TAKEOFF): Entry((Move.CLIMB,), (E.TAKEOFF_DONE,)),  # to the command's altitude, else MIS_TAKEOFF_ALT
    (M.ARMED, E.START): Entry((Move.CLIMB,), (E.TAKEOFF_DONE, E.START)),  # to the mission's altitude, then the mission
    (M.TAKEOFF, E.TAKEOFF_DONE): Entry(),  # resting at the top
    (M.HOLD, E.START): Entry(MISSION, None),
    (M.MISSION, E.START): Entry(MISSION, None),  # again, from the (new) current item: MISSION_SET_CURRENT in flight
    (M.MISSION, E.MISSION_DONE): Entry(),  # resting at the mission's end
    **{(m, E.HOLD): Entry(STOP) for m in (M.TAKEOFF, M.MISSION, M.LAND, M.RTL)},
    (M.HOLD, E.HOLD): Entry(),  # the mode it is in: a client's repeat
    **{(m, E.REPOSITION): Entry((Move.BRAKE, Move.GO_TO)) for m in FLYING},  # a new target in HOLD too
    **{(m, E.LAND): Entry(LANDING) for m in (M.TAKEOFF, M.HOLD, M.MISSION, M.RTL)},
    (M.LAND, E.LAND): Entry(),
    **{(m, E.RTL): Entry(RETURN) for m in (M.TAKEOFF, M.HOLD, M.MISSION)},
    (M.RTL, E.RTL): Entry(),
    (M.LAND, E.TOUCHDOWN): Entry(),
    (M.RTL, E.TOUCHDOWN): Entry(),
    **{(m, E.SENSOR_LOSS): Entry() for m in M},
    **{(m, E.KILL): Entry() for m in M},
})
"""(mode, event) -> what the executive flies and then gives itself; the keys are ``commander.TRANSITIONS``'"""

MISSION_ENDS = MappingProxyType({
    "hold": (E.MISSION_DONE,),
    "land": (E.MISSION_DONE, E.LAND),  # the mission's own landing: its NAV_LAND is reached at the touchdown
    "rtl": (E.MISSION_DONE, E.RTL),  # so is its NAV_RETURN_TO_LAUNCH
    "loiter": (),  # NAV_LOITER_UNLIM: it hovers there, in MISSION, until a command takes over
})
"""a mission's end (``PlannedMission.end``) -> the follow-ups once it has been flown"""

AUTOSTART = MappingProxyType({M.DISARMED: E.ARM, M.ARMED: E.START})
"""autostart: the command the executive gives itself in these modes (ARM as soon as the pre-arm checks pass)"""

AUTOSTART_MISSION_ENDS = MappingProxyType({**MISSION_ENDS, "hold": (E.MISSION_DONE, Wait("settle_s"), E.LAND)})
"""autostart: a mission that ends hovering hovers ``settle_s``, then lands"""

AIRBORNE_START = Entry((Move.TRANSIT, Move.MISSION), None)
"""an airborne start (``FlightExecutive(airborne=True)``): already at rest at the mission's start, in MISSION; its
mission ends as without autostart (``mission_end(end, False)``): it hovers there"""


def mission_end(end: str, autostart: bool) -> tuple[Event | Wait, ...]:
    """The follow-ups once a mission that ends ``end`` (hold, land, rtl, loiter) has been flown."""
    return (AUTOSTART_MISSION_ENDS if autostart else MISSION_ENDS)[end]


def own_landing(then: tuple[Event | Wait, ...], k: int) -> bool:
    """Follow-up ``k`` of ``then`` is a mission's own landing (a LAND or RTL right after its MISSION_DONE)."""
    return then[k] in (E.LAND, E.RTL) and k > 0 and then[k - 1] is E.MISSION_DONE


def _words(steps) -> str:
    return ", ".join(s.value if isinstance(s, (Move, Event)) else f"wait {s.setting}" for s in steps) or "-"


def table_markdown() -> str:
    """The table as docs/running.md shows it: one row per accepted (mode, event), in the commander's modes' order."""
    rows = ["| mode | event | next mode | flies | then |", "|---|---|---|---|---|"]
    for (mode, event), entry in sorted(ENTRIES.items(), key=lambda kv: (list(M).index(kv[0][0]),
                                                                       list(E).index(kv[0][1]))):
        then = "as the mission ends" if entry.then is None else _words(entry.then)
        after = next_mode(mode, event).mode
        flies = _words(entry.moves) if entry.moves else "motors stopped" if after is M.DISARMED else "nothing new"
        rows.append(f"| {mode.value} | {event.value} | {after.value} | {flies} | {then} |")
    return "\n".join(rows) + "\n"
