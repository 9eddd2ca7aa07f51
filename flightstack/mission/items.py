"""Mission items as MAVLink carries them (MISSION_ITEM_INT), their validation and their positions in world ENU.

A :class:`MissionItem` holds exactly the fields of MISSION_ITEM_INT except the two target ids,
so it round-trips through the wire bit-exactly (its float fields are float32 on the wire).
``x`` and ``y`` are MISSION_ITEM_INT's integers:

* global frames (``MAV_FRAME_GLOBAL*``, and every frame that is not local, ``MAV_FRAME_MISSION``
  included): latitude and longitude in degrees * 1e7 (degE7);
* local frames (``MAV_FRAME_LOCAL_NED``, ``_ENU``, ``_OFFSET_NED``, ``_FRD``, ``_FLU`` and the body
  frames): metres * 1e4.

The deprecated MISSION_ITEM carries ``x`` and ``y`` as floats in degrees or metres;
:meth:`MissionItem.from_message` scales and rounds them to the integers above. NaN (and any value
that is not finite) becomes ``INT32_MAX``, the MAVLink marker for "not given" in an integer
coordinate, and :attr:`MissionItem.x_value` gives NaN back for it.

What this stack flies (:func:`validate_item`, :func:`validate_mission`):

* ``MAV_CMD_NAV_WAYPOINT`` (16), frames LOCAL_ENU, LOCAL_NED, GLOBAL_RELATIVE_ALT(_INT): param1 hold
  time [s] >= 0, param2 acceptance radius [m] >= 0, param3 pass radius [m] (finite), param4 yaw
  [deg] (NaN: keep the yaw mode), x, y, z;
* ``MAV_CMD_NAV_LOITER_TIME`` (19), the same frames: param1 loiter time [s] >= 0, x, y, z (param2..4,
  heading, radius and exit of a fixed wing's circle, are not used);
* ``MAV_CMD_NAV_LOITER_UNLIM`` (17), ``MAV_CMD_NAV_TAKEOFF`` (22) and ``MAV_CMD_NAV_LAND`` (21), the
  same frames: param4 yaw [deg] (NaN: keep), x, y, z;
* ``MAV_CMD_NAV_RETURN_TO_LAUNCH`` (20), those frames or MAV_FRAME_MISSION: no field;
* ``MAV_CMD_DO_CHANGE_SPEED`` (178), those frames or MAV_FRAME_MISSION: param1 speed type 0..3,
  param2 speed [m/s] in (0, max];
* ``MAV_CMD_NAV_DELAY`` (93) and ``MAV_CMD_CONDITION_DELAY`` (112), those frames or MAV_FRAME_MISSION:
  param1 delay [s] >= 0 (NAV_DELAY's -1, a time of day in param2..4, is refused: the vehicle has no
  clock of day);
* ``MAV_CMD_DO_JUMP`` (177), those frames or MAV_FRAME_MISSION: param1 the target item (an item of
  the mission), param2 the repeat count, a whole number >= 0 (-1, "forever", is refused: a mission
  is planned whole before it is flown);
* the camera and gimbal items of :data:`SKIPPED_COMMANDS`, any frame, no field checked: accepted and
  skipped (the vehicle has neither), as PX4 does without a camera or gimbal.

Fields a command does not use are not checked (MAVLink senders fill them with 0 or NaN). The
positional commands need x and y (this stack plans through them; "current position" markers are
refused). Altitudes are checked above home: ``z`` in GLOBAL_RELATIVE_ALT(_INT) and LOCAL_ENU,
``-z`` in LOCAL_NED. The horizontal distance from home (the local origin for local frames) is
checked for local items always and for global items when a home is given.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, fields

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from flightstack.mission.geodesy import geodetic_to_enu

INT32_MAX = 2**31 - 1
"""the MISSION_ITEM_INT x/y value that means "not given" (NaN in MISSION_ITEM)"""
INT32_MIN = -(2**31)

DEG_E7 = 1e7
"""x, y scale of global frames: MISSION_ITEM_INT integer = degrees * 1e7"""
METRES_E4 = 1e4
"""x, y scale of local frames: MISSION_ITEM_INT integer = metres * 1e4"""

LOCAL_FRAMES = frozenset({
    mavlink.MAV_FRAME_LOCAL_NED,
    mavlink.MAV_FRAME_LOCAL_ENU,
    mavlink.MAV_FRAME_LOCAL_OFFSET_NED,
    mavlink.MAV_FRAME_BODY_NED,
    mavlink.MAV_FRAME_BODY_OFFSET_NED,
    mavlink.MAV_FRAME_BODY_FRD,
    mavlink.MAV_FRAME_LOCAL_FRD,
    mavlink.MAV_FRAME_LOCAL_FLU,
})
"""frames whose MISSION_ITEM_INT x, y are metres * 1e4; every other frame uses degrees * 1e7"""

GLOBAL_RELATIVE_FRAMES = frozenset({mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT})
"""global frames with z the altitude above home [m]"""
POSITION_FRAMES = frozenset({mavlink.MAV_FRAME_LOCAL_ENU, mavlink.MAV_FRAME_LOCAL_NED}) | GLOBAL_RELATIVE_FRAMES
"""the frames this stack accepts for items with a position"""

POSITION_COMMANDS = frozenset({mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_CMD_NAV_TAKEOFF, mavlink.MAV_CMD_NAV_LAND,
                               mavlink.MAV_CMD_NAV_LOITER_TIME, mavlink.MAV_CMD_NAV_LOITER_UNLIM})
"""commands whose x, y, z are a position (the rows of :func:`items_to_enu`)"""
YAW_COMMANDS = frozenset({mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_CMD_NAV_TAKEOFF, mavlink.MAV_CMD_NAV_LAND,
                          mavlink.MAV_CMD_NAV_LOITER_UNLIM})
"""positional commands whose param4 is a yaw [deg] (NAV_LOITER_TIME's is a fixed wing's exit)"""
DELAY_COMMANDS = frozenset({mavlink.MAV_CMD_NAV_DELAY, mavlink.MAV_CMD_CONDITION_DELAY})
"""commands whose param1 is a delay [s]: a hover where the vehicle is"""
FRAMELESS_COMMANDS = frozenset({mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, mavlink.MAV_CMD_DO_CHANGE_SPEED,
                                mavlink.MAV_CMD_DO_JUMP}) | DELAY_COMMANDS
"""commands that use no position: MAV_FRAME_MISSION is accepted for them too"""
CAMERA_COMMANDS = frozenset({
    mavlink.MAV_CMD_DO_DIGICAM_CONFIGURE, mavlink.MAV_CMD_DO_DIGICAM_CONTROL, mavlink.MAV_CMD_DO_SET_CAM_TRIGG_DIST,
    mavlink.MAV_CMD_DO_SET_CAM_TRIGG_INTERVAL, mavlink.MAV_CMD_DO_TRIGGER_CONTROL, mavlink.MAV_CMD_DO_CONTROL_VIDEO,
    mavlink.MAV_CMD_IMAGE_START_CAPTURE, mavlink.MAV_CMD_IMAGE_STOP_CAPTURE, mavlink.MAV_CMD_VIDEO_START_CAPTURE,
    mavlink.MAV_CMD_VIDEO_STOP_CAPTURE, mavlink.MAV_CMD_OBLIQUE_SURVEY, mavlink.MAV_CMD_SET_CAMERA_MODE,
    mavlink.MAV_CMD_SET_CAMERA_ZOOM, mavlink.MAV_CMD_SET_CAMERA_FOCUS,
})
"""camera items: PX4 accepts them in a mission (``FeasibilityChecker::checkMissionItemValidity``) and passes each
at once (``MissionBlock::is_mission_item_reached``); DO_DIGICAM_CONFIGURE is not in PX4's list, ArduPilot flies it"""
GIMBAL_COMMANDS = frozenset({
    mavlink.MAV_CMD_DO_MOUNT_CONFIGURE, mavlink.MAV_CMD_DO_MOUNT_CONTROL, mavlink.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW,
    mavlink.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE, mavlink.MAV_CMD_DO_SET_ROI, mavlink.MAV_CMD_DO_SET_ROI_LOCATION,
    mavlink.MAV_CMD_DO_SET_ROI_WPNEXT_OFFSET, mavlink.MAV_CMD_DO_SET_ROI_NONE,
})
"""gimbal and region-of-interest items, accepted and passed at once by PX4 as the camera items are"""
SKIPPED_COMMANDS = CAMERA_COMMANDS | GIMBAL_COMMANDS
"""items accepted and skipped: this vehicle has no camera and no gimbal"""
SUPPORTED_COMMANDS = POSITION_COMMANDS | FRAMELESS_COMMANDS | SKIPPED_COMMANDS

SPEED_TYPES = frozenset({0, 1, 2, 3})
"""MAV_CMD_DO_CHANGE_SPEED param1: airspeed, ground speed, climb speed, descent speed (SPEED_TYPE)"""

_UINT_RANGES = {"seq": 0xFFFF, "frame": 0xFF, "command": 0xFFFF, "current": 0xFF, "autocontinue": 0xFF,
                "mission_type": 0xFF}
_FLOAT_FIELDS = ("param1", "param2", "param3", "param4", "z")


def enum_name(enum: str, value: int) -> str:
    """The MAVLink name of ``value`` in ``enum`` (``"MAV_CMD_NAV_WAYPOINT"``), or ``"<enum> <value>"`` if unknown."""
    entry = mavlink.enums.get(enum, {}).get(value)
    return entry.name if entry is not None else f"{enum} {value}"


def xy_scale(frame: int) -> float:
    """MISSION_ITEM_INT x/y integer per MISSION_ITEM float unit in ``frame``: 1e4 (local, metres) or 1e7 (degrees)."""
    return METRES_E4 if frame in LOCAL_FRAMES else DEG_E7


def float_to_xy(frame: int, value: float) -> int:
    """A MISSION_ITEM float x or y (degrees or metres, by ``frame``) as the MISSION_ITEM_INT integer.

    Rounded to the nearest integer; NaN, infinities and values too large to scale give
    :data:`INT32_MAX` ("not given"). The result may lie outside int32 (validation refuses it).
    """
    scaled = float(value) * xy_scale(frame)
    if not math.isfinite(scaled):
        return INT32_MAX
    return round(scaled)


def xy_to_float(frame: int, value: int) -> float:
    """A MISSION_ITEM_INT x or y integer as MISSION_ITEM's float (degrees or metres, by ``frame``); INT32_MAX: NaN."""
    if value == INT32_MAX:
        return math.nan
    return value / xy_scale(frame)


def _as_uint(name: str, value: object, top: int) -> int:
    try:
        v = operator.index(value)
    except TypeError:
        raise TypeError(f"{name} must be an integer, got {value!r}") from None
    if not 0 <= v <= top:
        raise ValueError(f"{name} must lie in 0..{top}, got {v}")
    return v


@dataclass(frozen=True, eq=False)
class MissionItem:
    """One mission item: the fields of MAVLink's MISSION_ITEM_INT without the target ids.

    Equality and hashing treat NaN as equal to NaN (NaN is a common value of param4, "no yaw"),
    so an item equals its own round trip through the wire or a file.
    """

    seq: int
    """position in the mission, 0..count-1 (uint16)"""
    frame: int
    """MAV_FRAME of x, y, z (uint8)"""
    command: int
    """MAV_CMD (uint16)"""
    current: int = 0
    """1 for the current item when uploading (MAVLink: "false:0, true:1"; uint8)"""
    autocontinue: int = 1
    """1: continue to the next item when this one is done (uint8)"""
    param1: float = 0.0
    """command parameter 1 (NAV_WAYPOINT: hold time [s]; DO_CHANGE_SPEED: speed type)"""
    param2: float = 0.0
    """command parameter 2 (NAV_WAYPOINT: acceptance radius [m]; DO_CHANGE_SPEED: speed [m/s])"""
    param3: float = 0.0
    """command parameter 3 (NAV_WAYPOINT: pass radius [m]; DO_CHANGE_SPEED: throttle [%])"""
    param4: float = 0.0
    """command parameter 4 (NAV_*: yaw heading [deg], clockwise from north, NaN: keep the yaw mode)"""
    x: int = 0
    """param5: latitude [degE7] in global frames, x [m * 1e4] in local ones (LOCAL_NED north, LOCAL_ENU east)"""
    y: int = 0
    """param6: longitude [degE7] in global frames, y [m * 1e4] in local ones (LOCAL_NED east, LOCAL_ENU north)"""
    z: float = 0.0
    """param7: altitude [m]: above home (GLOBAL_RELATIVE_ALT*), AMSL (GLOBAL*), up (LOCAL_ENU) or down (LOCAL_NED)"""
    mission_type: int = mavlink.MAV_MISSION_TYPE_MISSION
    """MAV_MISSION_TYPE (uint8); this stack holds only MAV_MISSION_TYPE_MISSION (0)"""

    def __post_init__(self) -> None:
        for name, top in _UINT_RANGES.items():
            object.__setattr__(self, name, _as_uint(name, getattr(self, name), top))
        for name in ("x", "y"):
            try:
                object.__setattr__(self, name, operator.index(getattr(self, name)))
            except TypeError:
                raise TypeError(f"{name} must be an integer (degE7 or m * 1e4), got {getattr(self, name)!r}") from None
        for name in _FLOAT_FIELDS:
            object.__setattr__(self, name, float(getattr(self, name)))

    def _key(self) -> tuple:
        return tuple("nan" if isinstance(v, float) and math.isnan(v) else v
                     for v in (getattr(self, f.name) for f in fields(self)))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, MissionItem):
            return NotImplemented
        return self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    @property
    def x_value(self) -> float:
        """x as MISSION_ITEM's float: latitude [deg] (global frames) or metres (local frames); NaN if not given."""
        return xy_to_float(self.frame, self.x)

    @property
    def y_value(self) -> float:
        """y as MISSION_ITEM's float: longitude [deg] (global frames) or metres (local frames); NaN if not given."""
        return xy_to_float(self.frame, self.y)

    @classmethod
    def from_message(cls, msg) -> MissionItem:
        """The item of a decoded MISSION_ITEM_INT, or of a deprecated MISSION_ITEM (float x, y scaled and rounded)."""
        kind = msg.get_type()
        if kind == "MISSION_ITEM_INT":
            x, y = int(msg.x), int(msg.y)
        elif kind == "MISSION_ITEM":
            x, y = float_to_xy(msg.frame, msg.x), float_to_xy(msg.frame, msg.y)
        else:
            raise TypeError(f"expected MISSION_ITEM_INT or MISSION_ITEM, got {kind}")
        return cls(seq=msg.seq, frame=msg.frame, command=msg.command, current=msg.current,
                   autocontinue=msg.autocontinue, param1=msg.param1, param2=msg.param2, param3=msg.param3,
                   param4=msg.param4, x=x, y=y, z=msg.z,
                   mission_type=getattr(msg, "mission_type", mavlink.MAV_MISSION_TYPE_MISSION))

    def to_message(self, target_system: int, target_component: int) -> mavlink.MAVLink_mission_item_int_message:
        """This item as a MISSION_ITEM_INT to ``target_system``/``target_component``.

        Raises ValueError if x or y do not fit MISSION_ITEM_INT's int32.
        """
        for name in ("x", "y"):
            if not INT32_MIN <= getattr(self, name) <= INT32_MAX:
                raise ValueError(f"item {self.seq}: {name} = {getattr(self, name)} does not fit an int32")
        return mavlink.MAVLink_mission_item_int_message(
            target_system, target_component, self.seq, self.frame, self.command, self.current, self.autocontinue,
            self.param1, self.param2, self.param3, self.param4, self.x, self.y, self.z, self.mission_type)


@dataclass(frozen=True)
class MissionLimits:
    """What the vehicle accepts in a mission."""

    max_items: int = 1000
    """most items a mission may have (more: MAV_MISSION_NO_SPACE); a survey of a field runs to hundreds"""
    altitude_min_m: float = 0.0
    """lowest altitude above home [m] of a positional item"""
    altitude_max_m: float = 120.0
    """highest altitude above home [m] of a positional item"""
    max_speed_m_s: float = 15.0
    """highest speed [m/s] a MAV_CMD_DO_CHANGE_SPEED may ask for"""
    max_distance_m: float = 1000.0
    """largest horizontal distance [m] of a positional item from home (world ENU origin)"""

    def __post_init__(self) -> None:
        if operator.index(self.max_items) < 0:
            raise ValueError(f"max_items must be >= 0, got {self.max_items}")
        if not self.altitude_min_m <= self.altitude_max_m:
            raise ValueError(f"altitude range [{self.altitude_min_m}, {self.altitude_max_m}] m is empty")
        if not self.max_speed_m_s > 0.0:
            raise ValueError(f"max_speed_m_s must be > 0, got {self.max_speed_m_s}")
        if not self.max_distance_m > 0.0:
            raise ValueError(f"max_distance_m must be > 0, got {self.max_distance_m}")


@dataclass(frozen=True)
class MissionRejection:
    """Why a mission is refused: the MISSION_ACK result, the item at fault and a sentence for a person."""

    result: int
    """MAV_MISSION_RESULT of the refusal (never MAV_MISSION_ACCEPTED)"""
    seq: int | None
    """sequence number of the item at fault, None when the mission as a whole is"""
    message: str
    """why, in a sentence a person understands"""


def _reject(result: int, item: MissionItem | None, text: str) -> MissionRejection:
    if item is None:
        return MissionRejection(result, None, text)
    return MissionRejection(result, item.seq, f"Item {item.seq} ({enum_name('MAV_CMD', item.command)}): {text}")


_PARAM_CODES = {
    "param1": mavlink.MAV_MISSION_INVALID_PARAM1,
    "param2": mavlink.MAV_MISSION_INVALID_PARAM2,
    "param3": mavlink.MAV_MISSION_INVALID_PARAM3,
    "param4": mavlink.MAV_MISSION_INVALID_PARAM4,
    "z": mavlink.MAV_MISSION_INVALID_PARAM7,
}


def _finite(item: MissionItem, name: str, what: str, nan_ok: bool = False) -> MissionRejection | None:
    v = getattr(item, name)
    if math.isfinite(v) or (nan_ok and math.isnan(v)):
        return None
    return _reject(_PARAM_CODES[name], item, f"{what} ({name}) is {v!r}, not a finite number.")


def _non_negative(item: MissionItem, what: str, unit: str) -> MissionRejection | None:
    """param1 as a finite quantity >= 0 (a time)."""
    if (bad := _finite(item, "param1", what)) is not None:
        return bad
    if item.param1 < 0.0:
        return _reject(mavlink.MAV_MISSION_INVALID_PARAM1, item,
                       f"{what} (param1) is {item.param1:g} {unit}; it must not be negative.")
    return None


def _is_count(value: float) -> bool:
    return math.isfinite(value) and value >= 0.0 and value == int(value)


def _check_jump(item: MissionItem) -> MissionRejection | None:
    if not _is_count(item.param1):
        return _reject(mavlink.MAV_MISSION_INVALID_PARAM1, item,
                       f"the target (param1) is {item.param1:g}; it must be an item number.")
    if item.param2 == -1.0:
        return _reject(mavlink.MAV_MISSION_INVALID_PARAM2, item,
                       "repeating forever (param2 -1) is not supported: the vehicle plans a mission whole before it "
                       "flies it; give a repeat count.")
    if not _is_count(item.param2):
        return _reject(mavlink.MAV_MISSION_INVALID_PARAM2, item,
                       f"the repeat count (param2) is {item.param2:g}; it must be a whole number >= 0.")
    return None


def _check_params(item: MissionItem, limits: MissionLimits) -> MissionRejection | None:
    cmd = item.command
    if cmd == mavlink.MAV_CMD_NAV_WAYPOINT:
        for name, what in (("param1", "hold time"), ("param2", "acceptance radius"), ("param3", "pass radius")):
            if (bad := _finite(item, name, what)) is not None:
                return bad
        if item.param1 < 0.0:
            return _reject(mavlink.MAV_MISSION_INVALID_PARAM1, item,
                           f"hold time (param1) is {item.param1:g} s; it must not be negative.")
        if item.param2 < 0.0:
            return _reject(mavlink.MAV_MISSION_INVALID_PARAM2, item,
                           f"acceptance radius (param2) is {item.param2:g} m; it must not be negative.")
    if cmd == mavlink.MAV_CMD_NAV_LOITER_TIME:
        return _non_negative(item, "loiter time", "s")
    if cmd in DELAY_COMMANDS:
        if cmd == mavlink.MAV_CMD_NAV_DELAY and item.param1 == -1.0:
            return _reject(mavlink.MAV_MISSION_INVALID_PARAM1, item,
                           "a delay until a time of day (param1 -1) is not supported; give the delay in seconds.")
        return _non_negative(item, "delay", "s")
    if cmd == mavlink.MAV_CMD_DO_JUMP:
        return _check_jump(item)
    if cmd in YAW_COMMANDS:
        return _finite(item, "param4", "yaw", nan_ok=True)
    if cmd == mavlink.MAV_CMD_DO_CHANGE_SPEED:
        if not (math.isfinite(item.param1) and item.param1 in SPEED_TYPES):
            return _reject(mavlink.MAV_MISSION_INVALID_PARAM1, item,
                           f"speed type (param1) is {item.param1!r}; use 0 (air), 1 (ground), 2 (climb), 3 (descent).")
        if (bad := _finite(item, "param2", "speed")) is not None:
            return bad
        if not 0.0 < item.param2 <= limits.max_speed_m_s:
            return _reject(mavlink.MAV_MISSION_INVALID_PARAM2, item,
                           f"speed (param2) is {item.param2:g} m/s; it must lie in (0, {limits.max_speed_m_s:g}] m/s.")
    return None


def _check_position(item: MissionItem, limits: MissionLimits,
                    home: Sequence[float] | None) -> MissionRejection | None:
    if item.frame in LOCAL_FRAMES:
        for name, code in (("x", mavlink.MAV_MISSION_INVALID_PARAM5_X), ("y", mavlink.MAV_MISSION_INVALID_PARAM6_Y)):
            v = getattr(item, name)
            if v == INT32_MAX or not INT32_MIN <= v <= INT32_MAX:
                return _reject(code, item, f"{name} is not given or out of range ({v} in m * 1e4).")
    else:
        lat, lon = item.x_value, item.y_value
        if math.isnan(lat):
            return _reject(mavlink.MAV_MISSION_INVALID_PARAM5_X, item, "latitude (x) is not given.")
        if not -90.0 <= lat <= 90.0:
            return _reject(mavlink.MAV_MISSION_INVALID_PARAM5_X, item,
                           f"latitude {lat:.7f} deg lies outside -90..90 deg.")
        if math.isnan(lon):
            return _reject(mavlink.MAV_MISSION_INVALID_PARAM6_Y, item, "longitude (y) is not given.")
        if not -180.0 <= lon <= 180.0:
            return _reject(mavlink.MAV_MISSION_INVALID_PARAM6_Y, item,
                           f"longitude {lon:.7f} deg lies outside -180..180 deg.")
    if (bad := _finite(item, "z", "altitude")) is not None:
        return bad
    alt_m = -item.z if item.frame == mavlink.MAV_FRAME_LOCAL_NED else item.z
    if not limits.altitude_min_m <= alt_m <= limits.altitude_max_m:
        return _reject(mavlink.MAV_MISSION_INVALID_PARAM7, item,
                       f"altitude {alt_m:g} m above home lies outside "
                       f"{limits.altitude_min_m:g}..{limits.altitude_max_m:g} m.")
    if item.frame in LOCAL_FRAMES or home is not None:
        east_m, north_m, _ = items_to_enu([item], home)[0]
        dist_m = math.hypot(east_m, north_m)
        if dist_m > limits.max_distance_m:
            return _reject(mavlink.MAV_MISSION_INVALID, item,
                           f"it lies {dist_m:.0f} m from home, more than the {limits.max_distance_m:g} m allowed.")
    return None


def validate_item(item: MissionItem, limits: MissionLimits = MissionLimits(),
                  home: Sequence[float] | None = None) -> MissionRejection | None:
    """Why this one item cannot be flown (see the module docstring for the rules), or None if it can.

    ``home`` is (lat [deg], lon [deg], alt [m AMSL]), used only for the distance check of global items.
    """
    if item.mission_type != mavlink.MAV_MISSION_TYPE_MISSION:
        return _reject(mavlink.MAV_MISSION_UNSUPPORTED, item,
                       f"mission type {enum_name('MAV_MISSION_TYPE', item.mission_type)} is not supported.")
    if item.command not in SUPPORTED_COMMANDS:
        flown = POSITION_COMMANDS | FRAMELESS_COMMANDS
        names = ", ".join(enum_name("MAV_CMD", c).removeprefix("MAV_CMD_") for c in sorted(flown))
        return _reject(mavlink.MAV_MISSION_UNSUPPORTED, item,
                       f"this command is not supported; use one of {names} (or a camera or gimbal item, skipped).")
    if item.command in SKIPPED_COMMANDS:  # not flown: nothing of it is used
        return None
    frames = POSITION_FRAMES | ({mavlink.MAV_FRAME_MISSION} if item.command in FRAMELESS_COMMANDS else set())
    if item.frame not in frames:
        names = ", ".join(enum_name("MAV_FRAME", f).removeprefix("MAV_FRAME_") for f in sorted(frames))
        return _reject(mavlink.MAV_MISSION_UNSUPPORTED_FRAME, item,
                       f"frame {enum_name('MAV_FRAME', item.frame)} is not supported; use one of {names}.")
    if (bad := _check_params(item, limits)) is not None:
        return bad
    if item.command in POSITION_COMMANDS:
        return _check_position(item, limits, home)
    return None


def validate_mission(items: Sequence[MissionItem], limits: MissionLimits = MissionLimits(),
                     home: Sequence[float] | None = None) -> MissionRejection | None:
    """Why this mission cannot be flown, or None if it can: size, sequence numbers, then every item in order.

    An empty mission is valid (it clears). ``home`` as in :func:`validate_item`.
    """
    if len(items) > limits.max_items:
        return MissionRejection(mavlink.MAV_MISSION_NO_SPACE, None,
                                f"Mission too big: {len(items)} items, at most {limits.max_items}.")
    for i, item in enumerate(items):
        if item.seq != i:
            return MissionRejection(mavlink.MAV_MISSION_INVALID_SEQUENCE, item.seq,
                                    f"Item {i} of the mission has sequence number {item.seq}; "
                                    f"items must be numbered 0..{len(items) - 1} in order.")
    for item in items:
        if (bad := validate_item(item, limits, home)) is not None:
            return bad
        if item.command == mavlink.MAV_CMD_DO_JUMP and item.param1 >= len(items):
            return _reject(mavlink.MAV_MISSION_INVALID_PARAM1, item,
                           f"the target (param1) is item {item.param1:g}; the mission has items 0..{len(items) - 1}.")
    return None


def items_to_enu(items: Iterable[MissionItem], home: Sequence[float] | None = None) -> np.ndarray:
    """Positions [m] in world ENU (x east, y north, z up), shape (N, 3), of the positional items in order.

    Only items whose command is in :data:`POSITION_COMMANDS` give a row (RTL, delays and DO_* items
    have no position). LOCAL_ENU is taken as is, LOCAL_NED becomes (y, x, -z); GLOBAL_RELATIVE_ALT(_INT)
    items are converted with WGS-84 about ``home`` = (lat [deg], lon [deg], alt [m AMSL]), their
    altitude being above home. Raises ValueError for another frame, a missing coordinate, or a
    global item without ``home``.
    """
    rows = []
    for item in items:
        if item.command not in POSITION_COMMANDS:
            continue
        x, y = item.x_value, item.y_value
        if math.isnan(x) or math.isnan(y):
            raise ValueError(f"item {item.seq} has no position (x or y not given)")
        if item.frame == mavlink.MAV_FRAME_LOCAL_ENU:
            rows.append((x, y, item.z))
        elif item.frame == mavlink.MAV_FRAME_LOCAL_NED:
            rows.append((y, x, -item.z))
        elif item.frame in GLOBAL_RELATIVE_FRAMES:
            if home is None:
                raise ValueError(f"item {item.seq} is in a global frame; a home (lat deg, lon deg, alt m) is needed")
            rows.append(tuple(geodetic_to_enu((x, y, float(home[2]) + item.z), home)))
        else:
            raise ValueError(f"item {item.seq}: frame {enum_name('MAV_FRAME', item.frame)} has no ENU conversion")
    return np.array(rows, dtype=float).reshape(len(rows), 3)
