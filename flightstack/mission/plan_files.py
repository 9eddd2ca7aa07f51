"""QGroundControl's ``.plan`` format (JSON) <-> mission items and a home position, as QGC reads and writes it.

The layout is QGC's own (``src/MissionManager`` of QGroundControl: ``PlanMasterController::loadFromFile``
and ``saveToJson``, ``MissionController::_loadJsonMissionFileV2`` and ``save``, ``MissionItem::load`` and
``save``, ``SimpleMissionItem::save``, ``TransectStyleComplexItem::_load`` and ``_save``; the developer
guide's "Plan File Format")::

    {"fileType": "Plan", "version": 1, "groundStation": "...",
     "mission": {"version": 2, "firmwareType": MAV_AUTOPILOT, "vehicleType": MAV_TYPE,
                 "cruiseSpeed": m/s, "hoverSpeed": m/s, "globalPlanAltitudeMode": 0..5,
                 "plannedHomePosition": [lat deg, lon deg, alt m AMSL], "items": [...]},
     "geoFence": {"circles": [], "polygons": [], "version": 2},
     "rallyPoints": {"points": [], "version": 2}}

``mission.items``, in order:

* ``"type": "SimpleItem"``: one MISSION_ITEM: ``command``, ``frame``, ``autoContinue`` (true/false),
  ``params`` [param1, param2, param3, param4, x, y, z] (7 values, ``null`` for NaN; x, y in degrees in
  global frames, metres in local ones, as in a QGC WPL file), ``doJumpId`` (QGC numbers the items from
  1; a DO_JUMP's param1 is its target's doJumpId) and, on items with an altitude, the editor's
  ``AltitudeMode``, ``Altitude`` and ``AMSLAltAboveTerrain`` (QGC reads all three or none; what flies is
  ``params``, these only restore QGC's editor). Older QGC files give x, y, z as ``coordinate``
  [x, y, z] beside 4 ``params``; QGC still reads them so, and so does this reader.
* ``"type": "ComplexItem"``: a survey or corridor scan (``complexItemType`` ``"survey"`` or
  ``"CorridorScan"``) stores the items QGC generated for it in ``TransectStyleComplexItem.Items``
  (SimpleItems), and QGC uploads exactly those when it loads the file
  (``SurveyComplexItem::appendMissionItems``: "We have mission items from the loaded plan, use those"):
  they are used here the same way. Every other complex item (``StructureScan``, the fixed-wing and
  VTOL landing patterns) stores only its parameters, from which only QGC's own algorithm makes the
  items: it is refused, naming the item.

Numbering: the items are numbered from 0, as the vehicle holds them, and DO_JUMP's param1 becomes the
target's sequence number, as QGC does when it uploads to a vehicle without a home item (PX4's kind and
this one; ``PlanManager::writeMissionItems``). ``current`` is 1 for item 0 only, as QGC uploads them.

The home is no mission item: ``plannedHomePosition`` is read and written beside the items; it is None
here unless its three values are numbers (QGC accepts nulls there).

Geofences and rally points: this vehicle has neither (it answers MAV_MISSION_UNSUPPORTED for
MAV_MISSION_TYPE_FENCE and _RALLY), so a plan with any fence or rally point is refused rather than
uploaded without them (a fence the operator believes in would silently not exist); written plans carry
the empty ``geoFence`` and ``rallyPoints`` objects QGC requires.

Writing gives every item as a SimpleItem (a downloaded mission is simple items; a survey read here
comes back as its generated items). ``firmwareType`` and ``vehicleType`` are the vehicle's HEARTBEAT
values (MAV_AUTOPILOT_GENERIC, MAV_TYPE_QUADROTOR), ``cruiseSpeed`` and ``hoverSpeed`` the values of
QGC's documented example (QGC uses them only for its time estimates; the vehicle flies the mission's
DO_CHANGE_SPEED items or its own mission speed), ``globalPlanAltitudeMode`` 0 ("mixed", what QGC sets
for a mission from a vehicle). NaN and infinite values are written ``null``, as Qt's JSON writer does.

Errors are :class:`PlanFormatError` (a ``ValueError``) naming the field, as a path into the document
(``mission.items[2].params[4]``) for reading, by item number for writing; ``flightstack/mission/files.py``
adds the file name.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Sequence

from pymavlink.dialects.v20 import common as mavlink

from flightstack.mission.items import INT32_MAX, INT32_MIN, MissionItem, float_to_xy

FILE_TYPE = "Plan"
PLAN_VERSION = 1
"""the file's ``version`` (QGC's kPlanFileVersion)"""
MISSION_VERSION = 2
"""``mission.version``"""
GROUND_STATION = "flightstack gcs"
"""``groundStation`` of the files written here (QGC only checks that it is a string)"""
CRUISE_SPEED_M_S = 15.0
HOVER_SPEED_M_S = 5.0
"""``cruiseSpeed`` and ``hoverSpeed`` written: the values of QGC's documented example"""
ALTITUDE_MODE_MIXED = 0
ALTITUDE_MODES = {  # QGroundControlQmlGlobal::AltMode of the frames QGC writes an altitude mode for
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT: 1, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: 1,  # AltitudeModeRelative
    mavlink.MAV_FRAME_GLOBAL: 2, mavlink.MAV_FRAME_GLOBAL_INT: 2,  # AltitudeModeAbsolute
    mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT: 4, mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: 4,  # AltitudeModeTerrainFrame
}
"""frame -> the ``AltitudeMode`` written with it"""
ALTITUDE_KEYS = ("AltitudeMode", "Altitude", "AMSLAltAboveTerrain")
TRANSECT_ITEM_TYPES = frozenset({"survey", "CorridorScan"})
"""complex items whose generated items the file stores (``TransectStyleComplexItem.Items``)"""
FENCE_LISTS = ("polygons", "circles", "polygon")
"""the geofence lists of ``geoFence`` version 2 (``polygons``, ``circles``) and version 1 (``polygon``)"""

_KINDS = {dict: "an object", list: "an array", str: "a string", bool: "true or false", int: "a whole number",
          float: "a number or null"}


class PlanFormatError(ValueError):
    """A document that is not a plan QGC would load, or a mission that cannot be written as one; names the field."""


def _shown(value: object) -> str:
    text = json.dumps(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _check(value: object, path: str, kind: type):
    """``value`` as ``kind``: dict, list, str, bool, int (a whole number) or float (a number, null giving NaN)."""
    number = isinstance(value, (int, float)) and not isinstance(value, bool)
    if kind is float and (value is None or number):
        return math.nan if value is None else float(value)
    if kind is int and number and float(value).is_integer():
        return int(value)
    if kind in (dict, list, str, bool) and isinstance(value, kind):
        return value
    raise PlanFormatError(f"{path} must be {_KINDS[kind]}, found {_shown(value)}")


def _field(obj: dict, key: str, where: str, kind: type, *, required: bool = True):
    """``obj[key]`` checked by :func:`_check` (path ``where.key``); None when absent and not required."""
    path = f"{where}.{key}" if where else key
    if key not in obj:
        if required:
            raise PlanFormatError(f"{path} is missing")
        return None
    return _check(obj[key], path, kind)


def _home(values: list, path: str) -> tuple[float, float, float] | None:
    if len(values) != 3:
        raise PlanFormatError(f"{path} must hold 3 values (latitude, longitude, altitude), found {len(values)}")
    lat, lon, alt = (_check(v, f"{path}[{i}]", float) for i, v in enumerate(values))
    if not all(math.isfinite(v) for v in (lat, lon, alt)):
        return None
    if not -90.0 <= lat <= 90.0:
        raise PlanFormatError(f"{path}[0]: latitude {lat:g} lies outside -90..90 degrees")
    return lat, lon, alt


def _simple_item(obj: object, path: str, seq: int) -> tuple[MissionItem, int | None]:
    """The MissionItem (number ``seq``) of a SimpleItem object, and its doJumpId (None if it has none)."""
    if not isinstance(obj, dict):
        raise PlanFormatError(f"{path} must be an object, found {_shown(obj)}")
    if (kind := _field(obj, "type", path, str)) != "SimpleItem":
        raise PlanFormatError(f"{path}.type is {kind!r}; QGC stores generated items as \"SimpleItem\"")
    frame = _field(obj, "frame", path, int)
    command = _field(obj, "command", path, int)
    autocontinue = _field(obj, "autoContinue", path, bool)
    jump_id = _field(obj, "doJumpId", path, int, required=False)
    values = [(v, f"{path}.params[{i}]") for i, v in enumerate(_field(obj, "params", path, list))]
    if "coordinate" in obj:  # QGC's older item form (MissionItem::_convertJsonV2ToV3): param1-4, then the coordinate
        values += [(v, f"{path}.coordinate[{i}]") for i, v in enumerate(_field(obj, "coordinate", path, list))]
    if len(values) != 7:
        raise PlanFormatError(f"{path}.params must hold 7 values (param1-param4, x, y, z), or 4 beside a "
                              f"coordinate [x, y, z]; found {len(values)}")
    p = [_check(v, where, float) for v, where in values]
    present = [key for key in ALTITUDE_KEYS if _field(obj, key, path, float, required=False) is not None]
    if present and len(present) != len(ALTITUDE_KEYS):
        raise PlanFormatError(f"{path} has {', '.join(present)} without "
                              f"{', '.join(k for k in ALTITUDE_KEYS if k not in present)}; QGC reads all three or none")
    try:
        x, y = float_to_xy(frame, p[4]), float_to_xy(frame, p[5])
        for i, v in ((4, x), (5, y)):
            if not INT32_MIN <= v <= INT32_MAX:
                raise ValueError(f"params[{i}] = {p[i]!r} does not fit MISSION_ITEM_INT's int32 x, y")
        item = MissionItem(seq=seq, frame=frame, command=command, current=int(seq == 0),
                           autocontinue=int(autocontinue), param1=p[0], param2=p[1], param3=p[2], param4=p[3],
                           x=x, y=y, z=p[6])
    except (TypeError, ValueError) as exc:
        raise PlanFormatError(f"{path}: {exc}") from None
    return item, jump_id


def _generated_items(obj: dict, path: str) -> list[tuple[object, str]]:
    """The stored items of a complex item (with their paths), or a refusal naming it."""
    kind = _field(obj, "complexItemType", path, str)
    if kind in TRANSECT_ITEM_TYPES:
        inner = _field(obj, "TransectStyleComplexItem", path, dict)
        where = f"{path}.TransectStyleComplexItem"
        stored = _field(inner, "Items", where, list)
        if stored:
            return [(entry, f"{where}.Items[{j}]") for j, entry in enumerate(stored)]
    raise PlanFormatError(
        f"{path} is a ComplexItem ({kind}) whose mission items the file does not store: QGroundControl makes them "
        f"with its own algorithm when it uploads the plan. Upload this plan from QGroundControl (then `gcs mission "
        f"download FILE` saves its items), or replace the {kind} with simple items")


def _refuse_fence_and_rally(fence: dict, rally: dict) -> None:
    counts = [f"{len(v)} {key}" for key in FENCE_LISTS
              if (v := _field(fence, key, "geoFence", list, required=False))]
    if counts:
        raise PlanFormatError(f"geoFence holds {', '.join(counts)}; this vehicle has no geofence "
                              f"(MAV_MISSION_TYPE_FENCE), so the plan would fly without it: remove the fence from the "
                              f"plan in QGroundControl to upload the mission")
    if points := _field(rally, "points", "rallyPoints", list, required=False):
        raise PlanFormatError(f"rallyPoints holds {len(points)} points; this vehicle has no rally points "
                              f"(MAV_MISSION_TYPE_RALLY), so the plan would fly without them: remove them from the plan "
                              f"in QGroundControl to upload the mission")


def plan_to_mission(doc: object) -> tuple[list[MissionItem], tuple[float, float, float] | None]:
    """The mission items (numbered from 0) and the planned home (lat [deg], lon [deg], alt [m AMSL], or None) of
    a parsed .plan document; :class:`PlanFormatError` for what QGC would not load or this vehicle cannot keep."""
    if not isinstance(doc, dict):
        raise PlanFormatError(f"the file must hold a JSON object, found {_shown(doc)}")
    if (file_type := _field(doc, "fileType", "", str)) != FILE_TYPE:
        raise PlanFormatError(f"fileType is {file_type!r}; a QGroundControl plan has \"{FILE_TYPE}\"")
    if (version := _field(doc, "version", "", int)) != PLAN_VERSION:
        raise PlanFormatError(f"version is {version}; QGroundControl plans are version {PLAN_VERSION}")
    _field(doc, "groundStation", "", str)
    mission = _field(doc, "mission", "", dict)
    _refuse_fence_and_rally(_field(doc, "geoFence", "", dict), _field(doc, "rallyPoints", "", dict))
    if (version := _field(mission, "version", "mission", int)) != MISSION_VERSION:
        raise PlanFormatError(f"mission.version is {version}; QGroundControl reads version {MISSION_VERSION}")
    _field(mission, "firmwareType", "mission", float)
    for key in ("vehicleType", "cruiseSpeed", "hoverSpeed", "globalPlanAltitudeMode"):
        _field(mission, key, "mission", float, required=False)
    home = _home(_field(mission, "plannedHomePosition", "mission", list), "mission.plannedHomePosition")

    items: list[MissionItem] = []
    simple: list[tuple[str, MissionItem]] = []  # the top-level SimpleItems: DO_JUMPs and their targets
    targets: dict[int, int] = {}  # doJumpId -> sequence number
    for i, entry in enumerate(_field(mission, "items", "mission", list)):
        path = f"mission.items[{i}]"
        kind = _field(entry, "type", path, str) if isinstance(entry, dict) else None
        if kind == "ComplexItem":
            for sub, sub_path in _generated_items(entry, path):
                items.append(_simple_item(sub, sub_path, len(items))[0])
            continue
        if kind not in ("SimpleItem", None):
            raise PlanFormatError(f"{path}.type is {kind!r}; QGC writes \"SimpleItem\" or \"ComplexItem\"")
        item, jump_id = _simple_item(entry, path, len(items))
        items.append(item)
        simple.append((path, item))
        if jump_id is not None:
            targets.setdefault(jump_id, item.seq)
    for path, item in simple:  # MissionController: "Fix up the DO_JUMP commands jump sequence number"
        if item.command == mavlink.MAV_CMD_DO_JUMP:
            target = targets.get(item.param1) if math.isfinite(item.param1) else None
            if target is None:
                raise PlanFormatError(f"{path}: MAV_CMD_DO_JUMP jumps to doJumpId {item.param1:g}, which no item has")
            items[item.seq] = dataclasses.replace(item, param1=float(target))
    return items, home


def _json_number(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def not_writable(index: int, item: MissionItem) -> str | None:
    """Why item ``index`` of a mission cannot go into a mission file (.plan or WPL 110), or None."""
    if item.seq != index:
        return f"item {index} has sequence number {item.seq}; items must be numbered 0..n-1"
    if item.mission_type != mavlink.MAV_MISSION_TYPE_MISSION:
        return (f"item {index} has mission type {item.mission_type}; a mission file holds only "
                "MAV_MISSION_TYPE_MISSION (0) items")
    return None


def mission_to_plan(items: Sequence[MissionItem], home_lla: Sequence[float] | None) -> dict:
    """The .plan document of ``items`` (numbered 0..n-1, mission type MISSION) and the planned home
    (lat [deg], lon [deg], alt [m AMSL]; None: nulls); :class:`PlanFormatError` for items it cannot hold."""
    entries = []
    for i, it in enumerate(items):
        if (problem := not_writable(i, it)) is not None:
            raise PlanFormatError(problem)
        param1 = it.param1
        if it.command == mavlink.MAV_CMD_DO_JUMP:
            if not (param1.is_integer() and 0 <= param1 < len(items)):
                raise PlanFormatError(f"item {i} (MAV_CMD_DO_JUMP) jumps to item {param1:g}, which the mission "
                                      f"does not have")
            param1 += 1.0  # the target's doJumpId
        entry = {"autoContinue": bool(it.autocontinue), "command": it.command, "doJumpId": i + 1, "frame": it.frame,
                 "params": [_json_number(v) for v in (param1, it.param2, it.param3, it.param4, it.x_value,
                                                      it.y_value, it.z)],
                 "type": "SimpleItem"}
        if (mode := ALTITUDE_MODES.get(it.frame)) is not None:
            entry.update({"AltitudeMode": mode, "Altitude": _json_number(it.z), "AMSLAltAboveTerrain": None})
        entries.append(entry)
    home = [None, None, None] if home_lla is None else [_json_number(v) for v in home_lla]
    return {
        "fileType": FILE_TYPE,
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "groundStation": GROUND_STATION,
        "mission": {"cruiseSpeed": CRUISE_SPEED_M_S, "firmwareType": mavlink.MAV_AUTOPILOT_GENERIC,
                    "globalPlanAltitudeMode": ALTITUDE_MODE_MIXED, "hoverSpeed": HOVER_SPEED_M_S, "items": entries,
                    "plannedHomePosition": home, "vehicleType": mavlink.MAV_TYPE_QUADROTOR,
                    "version": MISSION_VERSION},
        "rallyPoints": {"points": [], "version": 2},
        "version": PLAN_VERSION,
    }
