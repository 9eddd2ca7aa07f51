"""The vehicle's modes on the wire, as PX4 puts them: what MAVSDK, QGroundControl and MAVProxy decode.

A MAVLink autopilot says its mode in HEARTBEAT.custom_mode, with MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
in base_mode; what the number means is the autopilot's. Clients decode PX4's layout when
HEARTBEAT.autopilot is MAV_AUTOPILOT_PX4 (QGroundControl picks its PX4 plugin by it and offers
that plugin's modes; MAVSDK decodes PX4's layout for every autopilot but ArduPilot), so the
vehicle uses PX4's layout and numbers (PX4 ``src/modules/commander/px4_custom_mode.h``)::

    union px4_custom_mode { struct { uint16_t reserved; uint8_t main_mode; uint8_t sub_mode; }; uint32_t data; };

i.e. custom_mode = main_mode << 16 | sub_mode << 24 (little-endian). Every mode of this vehicle is
one of PX4's AUTO (main mode 4) sub modes:

| vehicle mode | PX4 mode (main, sub) | custom_mode | set by a client |
| --- | --- | --- | --- |
| disarmed, armed | AUTO_READY (4, 1) | 0x01040000 | no (arm and disarm are commands) |
| takeoff | AUTO_TAKEOFF (4, 2) | 0x02040000 | yes: TAKEOFF to the mission's altitude |
| hold | AUTO_LOITER (4, 3) | 0x03040000 | yes: HOLD |
| mission | AUTO_MISSION (4, 4) | 0x04040000 | yes: START |
| rtl | AUTO_RTL (4, 5) | 0x05040000 | yes: RTL |
| land | AUTO_LAND (4, 6) | 0x06040000 | yes: LAND |

Disarmed and armed share AUTO_READY, told apart by MAV_MODE_FLAG_SAFETY_ARMED, as a PX4 vehicle
on the ground. A client sets a mode with MAV_CMD_DO_SET_MODE (param1 base mode with
CUSTOM_MODE_ENABLED, param2 main mode, param3 sub mode: MAVSDK) or with the SET_MODE message
(custom_mode in the layout above, no ACK: QGroundControl's PX4 plugin, which watches the next
HEARTBEAT). Any other mode (PX4's MANUAL, POSCTL, OFFBOARD, ... , AUTO_READY, AUTO_RTGS, ...)
is refused with a sentence that names it and the modes that can be set; it is never taken
for another mode. Pure: tables and functions, no I/O.
"""

from __future__ import annotations

from types import MappingProxyType

from pymavlink.dialects.v20 import common as mavlink

from flightstack.mission.commander import Event, Mode

MAIN_AUTO = 4
"""PX4_CUSTOM_MAIN_MODE_AUTO"""
MAIN_NAMES = MappingProxyType({1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 4: "AUTO", 5: "ACRO", 6: "OFFBOARD",
                               7: "STABILIZED", 8: "RATTITUDE", 9: "SIMPLE", 10: "TERMINATION"})
"""PX4_CUSTOM_MAIN_MODE numbers and names"""
AUTO_NAMES = MappingProxyType({1: "READY", 2: "TAKEOFF", 3: "LOITER", 4: "MISSION", 5: "RTL", 6: "LAND",
                               7: "RTGS", 8: "FOLLOW_TARGET", 9: "PRECLAND", 10: "VTOL_TAKEOFF"})
"""PX4_CUSTOM_SUB_MODE_AUTO numbers and names"""

PX4_MODES = MappingProxyType({
    Mode.DISARMED: (MAIN_AUTO, 1), Mode.ARMED: (MAIN_AUTO, 1), Mode.TAKEOFF: (MAIN_AUTO, 2),
    Mode.HOLD: (MAIN_AUTO, 3), Mode.MISSION: (MAIN_AUTO, 4), Mode.RTL: (MAIN_AUTO, 5), Mode.LAND: (MAIN_AUTO, 6),
})
"""the vehicle's mode -> the PX4 (main, sub) mode it is announced as"""
SETTABLE = MappingProxyType({(MAIN_AUTO, 2): Event.TAKEOFF, (MAIN_AUTO, 3): Event.HOLD, (MAIN_AUTO, 4): Event.START,
                             (MAIN_AUTO, 5): Event.RTL, (MAIN_AUTO, 6): Event.LAND})
"""the PX4 modes a client may ask for, and the executive's event each is"""


def custom_mode(mode: Mode) -> int:
    """HEARTBEAT.custom_mode for ``mode``: PX4's main << 16 | sub << 24."""
    main, sub = PX4_MODES[mode]
    return main << 16 | sub << 24


def split(custom: int) -> tuple[int, int]:
    """(main, sub) of a PX4 custom_mode."""
    return (int(custom) >> 16) & 0xFF, (int(custom) >> 24) & 0xFF


def name(main: int, sub: int) -> str:
    """PX4's name of a mode: ``AUTO_LOITER``, ``POSCTL``, ``main mode 42``."""
    if main not in MAIN_NAMES:
        return f"main mode {main}"
    if main != MAIN_AUTO:
        return MAIN_NAMES[main]
    return f"AUTO_{AUTO_NAMES.get(sub, f'sub mode {sub}')}"


def vehicle_mode(base_mode: int, custom: int) -> Mode | None:
    """The vehicle's mode from a HEARTBEAT (base_mode, custom_mode); None for a mode it never announces."""
    pair = split(custom)
    if not base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED or pair not in PX4_MODES.values():
        return None
    if pair == PX4_MODES[Mode.ARMED]:
        return Mode.ARMED if base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED else Mode.DISARMED
    return next(m for m, p in PX4_MODES.items() if p == pair)


def requested(base_mode: int, main: int, sub: int) -> Event | str:
    """What a client's mode request (DO_SET_MODE's params 1-3, or SET_MODE's base mode and split custom mode)
    asks of the executive, or why it is refused."""
    if not int(base_mode) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return "set mode needs a custom mode (base mode flag MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)"
    event = SETTABLE.get((main, sub))
    if event is None:
        settable = ", ".join(name(*pair) for pair in SETTABLE)
        return f"mode {name(main, sub)} is not supported; this vehicle flies {settable}"
    return event
