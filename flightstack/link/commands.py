"""MAVLink commands (COMMAND_LONG, COMMAND_INT) -> what the vehicle does, and the COMMAND_ACK.

Pure: ``decode_command(msg)`` says what a command asks, ``command_ack(...)`` answers it.
What the vehicle accepts:

| command | params | does |
| --- | --- | --- |
| COMPONENT_ARM_DISARM (400) | p1 1 arm, 0 disarm, p2 21196 forced | ARM (sensor checks, ``estimation/health.py``, refused TEMPORARILY_REJECTED as PX4 does; then at rest and level; armed already: nothing; forced: no sensor checks), DISARM (not airborne; disarmed already: nothing), forced: KILL (motors stop in any mode) |
| NAV_TAKEOFF (22) | p7 altitude AMSL [m], as PX4 reads it (COMMAND_INT: z in its frame, GLOBAL(_INT) AMSL or GLOBAL_RELATIVE_ALT(_INT) above home); at most the mission limit 120 m above home (NaN: the vehicle's takeoff altitude) | TAKEOFF; while disarmed it is accepted and the next ARM climbs (``ground.py``), as PX4 does |
| DO_REPOSITION (192) | p1 ground speed (-1 default), p4 heading [deg] (NaN keep), position: COMMAND_INT x, y degE7 and z in frame GLOBAL (AMSL) or GLOBAL_RELATIVE_ALT; COMMAND_LONG p5, p6 deg, p7 AMSL; NaN where not given | HOLD there, flown straight (MAVSDK goto_location, QGC go to location); all NaN: HOLD where it stops (QGC's Pause) |
| DO_PAUSE_CONTINUE (193) | p1 0 pause, 1 continue | pause: HOLD where it stops; continue: the mission on from the item it was flying to |
| DO_SET_HOME (179) | p1 1 the current position, 0 the given one: COMMAND_INT x, y degE7 in frame GLOBAL or GLOBAL_RELATIVE_ALT; COMMAND_LONG p5, p6 deg | home there, on the ground (the world is flat; p7 and z are not used); kept through arming, as PX4 keeps a commanded home; at most the reposition distance from the vehicle (``ground.py``) |
| DO_CHANGE_SPEED (178) | p1 speed type 0 or 1, p2 speed [m/s] (-1 no change, -2 the configured) | the speed of the moves and plans from now on |
| PREFLIGHT_STORAGE (245) | p1 0 read, 1 write, 2 or 4 reset the parameters (``param_storage.py``) | disarmed only |
| MISSION_START (300) | p1 first, p2 last item (0, 0: the mission as START flies it; p2 0: to its end) | START (on the ground it takes off first; flown already: nothing); with items, that part of the mission (``ground.py``) |
| DO_SET_MISSION_CURRENT (224) | p1 item (-1: the current), p2 reset 0 or 1 | as MISSION_SET_CURRENT (``ground.py``) |
| NAV_LAND (21) | | LAND where it is |
| NAV_RETURN_TO_LAUNCH (20) | | RTL |
| DO_SET_MODE (176) | p1 base mode with MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, p2 PX4 main mode, p3 PX4 sub mode (``modes.py``) | TAKEOFF, HOLD, START, RTL or LAND |
| DO_SET_STANDARD_MODE (262) | p1 MAV_STANDARD_MODE: POSITION_HOLD, SAFE_RECOVERY (RTL), MISSION, LAND, TAKEOFF | as DO_SET_MODE; any other FAILED (common.xml) |
| REQUEST_MESSAGE (512) | p1 message id: AUTOPILOT_VERSION, PROTOCOL_VERSION or any telemetry stream (``ground.py``; others UNSUPPORTED) | sends it |
| REQUEST_AUTOPILOT_CAPABILITIES (520) | | sends AUTOPILOT_VERSION |
| REQUEST_PROTOCOL_VERSION (519) | | sends PROTOCOL_VERSION |

Anything else is MAV_RESULT_UNSUPPORTED; a command the vehicle cannot do now (the mode
table refuses it, the pre-arm check fails) is MAV_RESULT_TEMPORARILY_REJECTED (``ground.py``) with a
STATUSTEXT saying why; a parameter out of range is MAV_RESULT_DENIED.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

from flightstack.link import modes
from flightstack.link.parameter_table import PARAM_CAPABILITIES
from flightstack.link.telemetry import PROTOCOL_VERSION_ID
from flightstack.mission.commander import Event
from flightstack.mission.items import MissionLimits

FORCE_DISARM = 21196
"""COMPONENT_ARM_DISARM p2 that forces: a disarm stops the motors in every mode (the vehicle falls if flying), an
arm skips the sensor checks"""

STANDARD_MODES = {mavlink.MAV_STANDARD_MODE_POSITION_HOLD: Event.HOLD, mavlink.MAV_STANDARD_MODE_SAFE_RECOVERY: Event.RTL,
                  mavlink.MAV_STANDARD_MODE_MISSION: Event.START, mavlink.MAV_STANDARD_MODE_LAND: Event.LAND,
                  mavlink.MAV_STANDARD_MODE_TAKEOFF: Event.TAKEOFF}
"""MAV_CMD_DO_SET_STANDARD_MODE's modes the vehicle has (SAFE_RECOVERY: "return to a safe location", its RTL)"""
INT32_MAX = 2**31 - 1
"""a COMMAND_INT's x or y not given"""
RELATIVE_FRAMES = frozenset({mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT})
"""COMMAND_INT frames whose z is an altitude above home [m]"""
AMSL_FRAMES = frozenset({mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_INT})
"""COMMAND_INT frames whose z is an altitude above mean sea level [m]"""
GLOBAL_FRAMES = RELATIVE_FRAMES | AMSL_FRAMES
"""the COMMAND_INT frames a takeoff or a reposition may come in"""


@dataclass(frozen=True)
class Reposition:
    """DO_REPOSITION's target, as sent (NaN where not given): the caller makes it world ENU."""

    lat_deg: float
    lon_deg: float
    alt_m: float
    """above mean sea level, or above home when ``relative``"""
    relative: bool
    speed_m_s: float | None
    """ground speed; None: the default (the command's -1, 0 or NaN)"""
    heading_deg: float
    """the heading to face [deg from north towards east]; NaN: keep it"""


@dataclass(frozen=True)
class SetHome:
    """DO_SET_HOME's new home: the vehicle's current position (``current``) or the one given [deg]."""

    current: bool
    lat_deg: float = math.nan
    lon_deg: float = math.nan


@dataclass(frozen=True)
class CommandRequest:
    """What a command asks for: an event for the executive, or a message to send."""

    command: int
    event: Event | None = None
    altitude_m: float | None = None
    """TAKEOFF: the altitude [m], above home when ``altitude_amsl`` is False, else above mean sea level (the caller
    makes it one above home and checks it); None: the mission's"""
    altitude_amsl: bool = False
    storage_action: float | None = None
    """PREFLIGHT_STORAGE: its param1 (``link/param_storage.py``)"""
    reposition: Reposition | None = None
    """DO_REPOSITION: where to hold"""
    set_home: SetHome | None = None
    """DO_SET_HOME: where home is to be"""
    pause: bool | None = None
    """DO_PAUSE_CONTINUE: True pause, False continue"""
    speed_m_s: float | None = None
    """DO_CHANGE_SPEED: the ground speed [m/s]; NaN (its -2): the configured speeds again; None (its -1): no
    change"""
    message_id: int | None = None
    """REQUEST_MESSAGE: the message to send"""
    mission_seq: int | None = None
    """DO_SET_MISSION_CURRENT: the item to make current (-1: the current one)"""
    mission_range: tuple[int, int | None] | None = None
    """MISSION_START: the first and the last item to fly (None: to the end); None: the mission as START flies it"""
    forced: bool = False
    """ARM with p2 21196: the sensor checks are skipped (PX4's forced arm)"""
    refusal: str | None = None
    """set when the command is understood but its parameters are not acceptable"""
    refusal_result: int = mavlink.MAV_RESULT_DENIED
    """the MAV_RESULT a refusal is answered with"""
    unsupported: bool = False


def decode_command(msg) -> CommandRequest:
    """What a COMMAND_LONG or COMMAND_INT asks for (its ``command`` and ``param1``..``param7``)."""
    cmd = int(msg.command)
    p = [msg.param1, msg.param2, msg.param3, msg.param4]
    z = msg.param7 if msg.get_type() == "COMMAND_LONG" else msg.z
    if cmd == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
        if p[0] == 1.0:
            return CommandRequest(cmd, Event.ARM, forced=p[1] == FORCE_DISARM)
        if p[0] == 0.0:  # p2 21196: forced, in the air too (PX4's Commander; MAVSDK kill(), QGC's emergency stop)
            return CommandRequest(cmd, Event.KILL if p[1] == FORCE_DISARM else Event.DISARM)
        return CommandRequest(cmd, refusal=f"arm/disarm param1 must be 1 or 0, got {p[0]:g}")
    if cmd == mavlink.MAV_CMD_NAV_TAKEOFF:
        # PX4's Commander reads a COMMAND_LONG takeoff's param7 as an altitude AMSL (QGroundControl sends home's plus
        # the takeoff height; MAVSDK and gcs send NaN: the vehicle's takeoff altitude); a COMMAND_INT's z is in its
        # frame, an AMSL altitude read as one above home would climb hundreds of metres
        if msg.get_type() == "COMMAND_INT" and msg.frame not in GLOBAL_FRAMES:
            return CommandRequest(cmd, refusal=_frame_refusal("takeoff", msg.frame))
        if math.isnan(z):
            return CommandRequest(cmd, Event.TAKEOFF)
        if not math.isfinite(z):
            return CommandRequest(cmd, refusal=f"takeoff altitude must be a number of metres, got {z:g}")
        amsl = msg.get_type() == "COMMAND_LONG" or msg.frame in AMSL_FRAMES
        if not amsl:
            refusal = takeoff_refusal(float(z))
            if refusal is not None:
                return CommandRequest(cmd, refusal=refusal)
        return CommandRequest(cmd, Event.TAKEOFF, altitude_m=float(z), altitude_amsl=amsl)
    if cmd == mavlink.MAV_CMD_MISSION_START:
        # common.xml: p1 "first_item: the first mission item to run", p2 "last_item: the last mission item to run
        # (after this item is run, the mission ends)"; clients send 0, 0 (or NaN) for the whole mission
        first, last = (0.0 if math.isnan(v) else v for v in p[:2])
        for number, value in ((1, first), (2, last)):
            if not (math.isfinite(value) and value >= 0 and value == int(value)):
                return CommandRequest(cmd, refusal=f"start mission: param{number} must be an item number, "
                                                    f"got {value:g}")
        if (first, last) == (0.0, 0.0):
            return CommandRequest(cmd, Event.START)
        if 0 < last < first:
            return CommandRequest(cmd, refusal=f"start mission: the last item {last:g} comes before the first "
                                                f"{first:g}")
        return CommandRequest(cmd, Event.START, mission_range=(int(first), int(last) if last else None))
    if cmd == mavlink.MAV_CMD_DO_SET_MISSION_CURRENT:
        # common.xml: p1 "Mission sequence value to set. -1 for the current mission item", p2 "Reset mission
        # (MAV_BOOL_TRUE). Values not equal to 0 or 1 are invalid" (PX4's navigator_main.cpp DENIES them); there
        # are no jump counters to reset here, and a new current item ends COMPLETE either way
        if not (math.isfinite(p[0]) and p[0] == int(p[0]) and p[0] >= -1):
            return CommandRequest(cmd, refusal=f"set mission current: param1 must be an item number or -1, "
                                                f"got {p[0]:g}")
        if p[1] not in (0.0, 1.0):
            return CommandRequest(cmd, refusal=f"set mission current: param2 (reset) must be 0 or 1, got {p[1]:g}")
        return CommandRequest(cmd, mission_seq=int(p[0]))
    if cmd == mavlink.MAV_CMD_NAV_LAND:
        return CommandRequest(cmd, Event.LAND)
    if cmd == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
        return CommandRequest(cmd, Event.RTL)
    if cmd == mavlink.MAV_CMD_DO_SET_STANDARD_MODE:
        # common.xml: "If the specified mode is not supported, the vehicle should ACK with MAV_RESULT_FAILED"
        wanted = STANDARD_MODES.get(int(p[0])) if math.isfinite(p[0]) and p[0] == int(p[0]) else None
        if wanted is None:
            names = ", ".join(mavlink.enums["MAV_STANDARD_MODE"][m].name for m in STANDARD_MODES)
            return CommandRequest(cmd, refusal=f"standard mode {p[0]:g} is not supported; supported: {names}",
                                  refusal_result=mavlink.MAV_RESULT_FAILED)
        return CommandRequest(cmd, wanted)
    if cmd == mavlink.MAV_CMD_DO_SET_MODE:  # MAVSDK's set_flight_mode: PX4's main and sub mode in p2 and p3
        for number, value in ((1, p[0]), (2, p[1]), (3, p[2])):
            if not (math.isfinite(value) and value == int(value) and value >= 0):
                return CommandRequest(cmd, refusal=f"set mode: param{number} must be a whole number, got {value:g}")
        wanted = modes.requested(int(p[0]), int(p[1]), int(p[2]))
        if isinstance(wanted, str):
            return CommandRequest(cmd, refusal=wanted)
        return CommandRequest(cmd, wanted)
    if cmd == mavlink.MAV_CMD_REQUEST_MESSAGE:
        if not (math.isfinite(p[0]) and p[0] == int(p[0]) and p[0] >= 0):
            return CommandRequest(cmd, refusal=f"request message: param1 must be a message id, got {p[0]:g}")
        return CommandRequest(cmd, message_id=int(p[0]))
    if cmd == mavlink.MAV_CMD_DO_REPOSITION:
        return _reposition(msg, cmd, p)
    if cmd == mavlink.MAV_CMD_DO_PAUSE_CONTINUE:
        if p[0] not in (0.0, 1.0):
            return CommandRequest(cmd, refusal=f"pause/continue: param1 must be 0 (pause) or 1 (continue), got {p[0]:g}")
        return CommandRequest(cmd, pause=p[0] == 0.0)
    if cmd == mavlink.MAV_CMD_DO_CHANGE_SPEED:
        # common.xml: p1 speed type (SPEED_TYPE: 0 airspeed, 1 ground speed, 2 climb, 3 descent), p2 speed [m/s]
        # ("-1 indicates no change, -2 indicates return to default vehicle speed"); PX4 reads any p2 <= 0 as the
        # default: the spec's two values are kept, anything else below 0 is refused
        if p[0] not in (mavlink.SPEED_TYPE_AIRSPEED, mavlink.SPEED_TYPE_GROUNDSPEED):
            return CommandRequest(cmd, refusal=f"change speed: speed type {p[0]:g} is not supported (0 airspeed or "
                                                f"1 ground speed; climb and descent are FLT_CLIMB_M_S and FLT_DESC_M_S)")
        if p[1] in (-1.0, -2.0):
            return CommandRequest(cmd, speed_m_s=None if p[1] == -1.0 else math.nan)
        if not (math.isfinite(p[1]) and p[1] > 0.0):
            return CommandRequest(cmd, refusal=f"change speed: param2 must be a speed > 0 [m/s], -1 (no change) or -2 "
                                                f"(the default), got {p[1]:g}")
        return CommandRequest(cmd, speed_m_s=float(p[1]))
    if cmd == mavlink.MAV_CMD_DO_SET_HOME:
        return _set_home(msg, cmd, p)
    if cmd == mavlink.MAV_CMD_PREFLIGHT_STORAGE:  # its param2 (missions) and param3 (logs): nothing kept to do
        return CommandRequest(cmd, storage_action=float(p[0]))
    if cmd == mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
        return CommandRequest(cmd, message_id=mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    if cmd == mavlink.MAV_CMD_REQUEST_PROTOCOL_VERSION:  # QGC asks this way (Vehicle.cc), the spec's older form
        return CommandRequest(cmd, message_id=PROTOCOL_VERSION_ID)
    return CommandRequest(cmd, unsupported=True)


def _frame_refusal(what: str, frame: int) -> str:
    """Why a COMMAND_INT in ``frame`` is refused: the frames it may come in, by name (the dialect has no MAV_RESULT
    for an unsupported frame)."""
    names = ", ".join(mavlink.enums["MAV_FRAME"][f].name for f in sorted(GLOBAL_FRAMES))
    return f"{what} in frame {mavlink.enums['MAV_FRAME'][frame].name} is not supported; send it in {names}"


def _reposition(msg, cmd: int, p: list[float]) -> CommandRequest:
    """DO_REPOSITION (common.xml): p1 ground speed (-1: default), p2 MAV_DO_REPOSITION_FLAGS, p4 yaw heading [deg]
    (NaN: keep), then the position: a COMMAND_INT's x, y [degE7] and z in its frame (GLOBAL: AMSL,
    GLOBAL_RELATIVE_ALT: above home), a COMMAND_LONG's p5, p6 [deg] and p7 [m AMSL], as PX4's navigator reads them;
    NaN (or a COMMAND_INT's INT32_MAX) where not given. The vehicle holds at the target whatever p2's
    CHANGE_MODE bit says (PX4 applies the target only with the bit set or in HOLD already)."""
    if msg.get_type() == "COMMAND_INT":
        if msg.frame not in GLOBAL_FRAMES:
            return CommandRequest(cmd, refusal=_frame_refusal("reposition", msg.frame))
        lat, lon = (math.nan if v == INT32_MAX else v * 1e-7 for v in (msg.x, msg.y))
        alt, relative = float(msg.z), msg.frame in RELATIVE_FRAMES
    else:
        lat, lon, alt, relative = float(msg.param5), float(msg.param6), float(msg.param7), False
    if math.isnan(lat) != math.isnan(lon) or not (math.isnan(lat) or (abs(lat) <= 90.0 and abs(lon) <= 180.0)):
        return CommandRequest(cmd, refusal=f"reposition: latitude {lat:g} and longitude {lon:g} must both be given, "
                                            f"within +-90 and +-180 deg, or both NaN")
    if math.isinf(alt) or math.isinf(p[3]):
        return CommandRequest(cmd, refusal="reposition: the altitude and the yaw must be finite or NaN")
    speed = None if not math.isfinite(p[0]) or p[0] <= 0.0 else float(p[0])
    return CommandRequest(cmd, reposition=Reposition(lat, lon, alt, relative, speed, float(p[3])))


def _set_home(msg, cmd: int, p: list[float]) -> CommandRequest:
    """DO_SET_HOME (common.xml): p1 1 "use current location", 0 the location given (a COMMAND_INT's x, y [degE7]
    in a global frame, a COMMAND_LONG's p5, p6 [deg]); PX4's Commander reads it so and refuses a location that is
    not finite. The altitude is not used: home is on the ground, which is flat in this vehicle's world."""
    if p[0] > 0.5:
        return CommandRequest(cmd, set_home=SetHome(True))
    if msg.get_type() == "COMMAND_INT":
        if msg.frame not in GLOBAL_FRAMES:
            return CommandRequest(cmd, refusal=_frame_refusal("set home", msg.frame))
        lat, lon = (math.nan if v == INT32_MAX else v * 1e-7 for v in (msg.x, msg.y))
    else:
        lat, lon = float(msg.param5), float(msg.param6)
    if not (math.isfinite(lat) and math.isfinite(lon) and abs(lat) <= 90.0 and abs(lon) <= 180.0):
        return CommandRequest(cmd, refusal=f"set home: latitude {lat:g} and longitude {lon:g} must be given, within "
                                            f"+-90 and +-180 deg (or param1 1: the current position)")
    return CommandRequest(cmd, set_home=SetHome(False, lat, lon))


def takeoff_refusal(above_home_m: float) -> str | None:
    """Why a takeoff to ``above_home_m`` [m] above home is refused (outside (0, the mission altitude limit]), or
    None."""
    top = MissionLimits().altitude_max_m
    if 0.0 < above_home_m <= top:
        return None
    return (f"takeoff altitude must be in (0, {top:g}] m above home (the mission altitude limit), got "
            f"{above_home_m:g} m above home")


def command_ack(msg, result: int):
    """COMMAND_ACK answering ``msg`` (addressed to its sender)."""
    return mavlink.MAVLink_command_ack_message(int(msg.command), result, 0, 0, msg.get_srcSystem(),
                                              msg.get_srcComponent())


CAPABILITIES = (mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | PARAM_CAPABILITIES | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2)
"""AUTOPILOT_VERSION capabilities: MISSION_INT, COMMAND_INT, bytewise parameters (as PX4), MAVLink 2"""
PX4_INTERFACE_VERSION = (1, 15, 0)
"""the PX4 release whose MAVLink interface the vehicle follows (modes, parameters, commands): AUTOPILOT_VERSION's
flight_sw_version. QGroundControl's PX4 plugin warns about anything older than 1.4.1 ("QGroundControl supports
PX4 Pro firmware Version 1.4.1 and above", PX4FirmwarePlugin.cc), so the stack's own 0.x version cannot go there;
it is in middleware_sw_version and, as text, flight_custom_version"""
FIRMWARE_VERSION_TYPE_OFFICIAL = 255


def _sw_version(version: tuple[int, int, int], kind: int) -> int:
    """A uint32 software version as common.xml lays it out: major, minor, patch, then the FIRMWARE_VERSION_TYPE."""
    major, minor, patch = version
    return (major << 24) | (minor << 16) | (patch << 8) | kind


def autopilot_version(version: tuple[int, int, int], uid: int = 1):
    """AUTOPILOT_VERSION: the capabilities; ``flight_sw_version`` the PX4 interface followed
    (``PX4_INTERFACE_VERSION``, official), ``middleware_sw_version`` the stack's own ``version`` (major, minor,
    patch; release type 0, development) and ``flight_custom_version`` its text (8 ASCII bytes); ``uid`` the
    vehicle's (``link/parameters.vehicle_uid``)."""
    text = ".".join(str(v) for v in version).encode("ascii")[:8].ljust(8, b"\0")
    return mavlink.MAVLink_autopilot_version_message(
        CAPABILITIES, _sw_version(PX4_INTERFACE_VERSION, FIRMWARE_VERSION_TYPE_OFFICIAL),
        _sw_version(version, 0), 0, 0, list(text), [0] * 8, [0] * 8, 0, 0, int(uid), [0] * 18)
