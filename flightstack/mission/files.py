"""Mission files <-> :class:`~flightstack.mission.items.MissionItem` lists and a home: QGC WPL 110 and QGC ``.plan``.

Two formats, chosen by the file (:func:`is_plan_file`): a ``.plan`` file is QGroundControl's JSON
(``flightstack/mission/plan_files.py``), a ``.waypoints`` or ``.txt`` file is QGC WPL 110 (QGC reads those
two extensions as text, ``PlanMasterController::loadFromFile``), and any other file is a plan when it
holds a JSON object (its first character is ``{``), WPL 110 otherwise. Writing chooses by the
extension alone: ``.plan`` or WPL 110.

QGC WPL 110 is the header ``QGC WPL 110`` and one item per line, 12 columns separated by white space
(tabs when written), through ``pymavlink.mavwp``::

    seq  current  frame  command  param1  param2  param3  param4  x  y  z  autocontinue

``#`` lines are comments and blank lines are skipped (mavwp's rules). x and y are MISSION_ITEM's
floats: degrees in global frames, metres in local ones (the ``_INT`` frames too: the scaling to
MISSION_ITEM_INT integers is done here, :func:`~flightstack.mission.items.float_to_xy`); NaN
stands for "not given" (INT32_MAX in the item).

**Item 0 and home** (QGroundControl's rule, the one ``flightstack plan`` applies too:
``flightstack.mission.wpl``, "Home and item 0"): item 0 of a WPL file in a global frame is the home
position, not a mission item; the mission is the items after it, numbered from 0, with a
DO_JUMP's target (param1, a whole number) one less, as QGC renumbers them when it uploads to a
vehicle that keeps no home item (PX4's kind and this one). A file whose item 0 is not in a global
frame (a local one, MAV_FRAME_MISSION) has no home item. Written files always start with a home
item (MAV_FRAME_GLOBAL, MAV_CMD_NAV_WAYPOINT, current 1: the line of QGC's own test files and of
Mission Planner's; latitude and longitude 0, the placeholder, when no home is known; QGC itself
saves plans only), then the items from 1, DO_JUMP targets one
more, so that ``read_mission(write_mission_file(items, home))`` gives both back. The home is never
uploaded: the vehicle sets its home where it arms.

Otherwise every item is kept as it is: any command, any frame, and ``current`` and
``autocontinue`` as written. Items are numbered in file order, as mavwp does (the seq column is
not used when reading). mavwp turns a command 0 at item 0 (Mission Planner's home) into
MAV_CMD_NAV_WAYPOINT; the reader puts the file's command back, so that every command is kept.
The WPL functions are ``flightstack.mission.wpl``'s (``scan_items``, ``load_items``, ``wpl_text``).

Writing WPL formats each float with Python's shortest round-trip form (``repr``) rather than
``MAVWPLoader.save``'s ``%f`` (six decimals: about 0.1 m in latitude), so that a written file reads
back exactly. Neither format has a mission-type column: only MAV_MISSION_TYPE_MISSION items can be
written.

Errors are :class:`MissionFileError` (a ``ValueError``) whose message starts with the file name and
names the line, item or field to blame; nothing is written when one is raised.
"""

from __future__ import annotations

import dataclasses
import json
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from pymavlink import mavwp
from pymavlink.dialects.v20 import common as mavlink

from flightstack.mission.items import INT32_MAX, INT32_MIN, MissionItem, float_to_xy
from flightstack.mission.plan_files import PlanFormatError, mission_to_plan, not_writable, plan_to_mission
from flightstack.mission.wpl import (
    COLUMNS,
    HEADER,
    HOME_FRAMES,
    check_home,
    file_name,
    home_of_item,
    load_items,
    scan_items,
    wpl_text,
)

__all__ = ["COLUMNS", "HEADER", "Mission", "MissionFileError", "is_plan_file", "read_mission", "read_mission_file",
           "write_mission_file"]

PLAN_SUFFIX = ".plan"
WPL_SUFFIXES = (".waypoints", ".txt")


class MissionFileError(ValueError):
    """A mission file that cannot be read or written; the message names the file (and the line, item or field)."""


@dataclass(frozen=True)
class Mission:
    """What a mission file holds: the mission items, numbered from 0, and the home position it names."""

    items: tuple[MissionItem, ...]
    home_lla: tuple[float, float, float] | None = None
    """(lat [deg], lon [deg], alt [m AMSL]): a WPL file's home item, a plan's plannedHomePosition; None if none"""


def is_plan_file(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` is a QGC .plan file: by its extension (``.plan``; ``.waypoints`` and ``.txt`` are WPL 110),
    else by its content (a JSON object). A file that cannot be read is not one (the WPL reader says why)."""
    suffix = Path(path).suffix.lower()
    if suffix in (PLAN_SUFFIX, *WPL_SUFFIXES):
        return suffix == PLAN_SUFFIX
    try:
        head = Path(path).read_bytes()[:4096].decode("utf-8", errors="replace")
    except OSError:
        return False
    return head.lstrip("\ufeff \t\r\n").startswith("{")


def read_mission(path: str | os.PathLike[str]) -> Mission:
    """The mission and home of a QGC WPL 110 or .plan file (:func:`is_plan_file`), every command and frame kept.

    Raises :class:`MissionFileError` naming the file and the line, item or field: missing file, bad
    header, a line with the wrong number of columns, a column that is not a number, a value out of its
    field's range; for a plan, what QGC would not load and what this vehicle cannot keep (a geofence,
    rally points, a complex item whose items the file does not store).
    """
    name = file_name(path)
    return _read_plan(name, path) if is_plan_file(path) else _read_wpl(name, path)


def read_mission_file(path: str | os.PathLike[str]) -> list[MissionItem]:
    """The mission items of a file, to upload: ``read_mission(path).items`` (the home is not a mission item)."""
    return list(read_mission(path).items)


def write_mission_file(path: str | os.PathLike[str], items: Sequence[MissionItem],
                       home_lla: Sequence[float] | None = None) -> None:
    """Write ``items`` (numbered 0..n-1 in order, mission type MISSION) and the home (lat [deg], lon [deg],
    alt [m AMSL]; None: unknown) as a .plan file (extension ``.plan``) or a QGC WPL 110 file, exactly.

    Raises :class:`MissionFileError`, before writing anything, for items or a home that cannot be
    written, and for a file that cannot be.
    """
    name = file_name(path)
    if home_lla is not None:
        try:
            home_lla = check_home(home_lla)
        except ValueError as exc:
            raise MissionFileError(f"{name}: {exc}") from None
    if Path(path).suffix.lower() == PLAN_SUFFIX:
        try:
            text = json.dumps(mission_to_plan(items, home_lla), indent=4, sort_keys=True, allow_nan=False) + "\n"
        except PlanFormatError as exc:
            raise MissionFileError(f"{name}: {exc}") from None
    else:
        text = _wpl_text(name, items, home_lla)
    try:
        with open(path, "w", encoding="utf-8", newline="\n") as f:
            f.write(text)
    except OSError as exc:
        raise MissionFileError(f"{name}: cannot write the file: {exc.strerror or exc}") from None


def _shift_seq(items: Sequence[MissionItem], by: int) -> list[MissionItem]:
    """``items`` with their sequence numbers, and a DO_JUMP's target (param1, a whole number), moved by ``by``."""
    def shifted(it: MissionItem) -> MissionItem:
        jump = it.command == mavlink.MAV_CMD_DO_JUMP and it.param1.is_integer()
        return dataclasses.replace(it, seq=it.seq + by, param1=it.param1 + by if jump else it.param1)
    return [shifted(it) for it in items]


def _read_wpl(name: str, path: str | os.PathLike[str]) -> Mission:
    lines = scan_items(name, path, error=MissionFileError, what="mission file")
    loaded = load_items(name, path, len(lines), error=MissionFileError)
    items = []
    for (number, cols), w in zip(lines, loaded, strict=True):
        try:
            items.append(MissionItem(
                seq=w.seq, frame=w.frame, command=int(cols[3]),  # the file's command (mavwp may rewrite a 0)
                current=w.current, autocontinue=w.autocontinue,
                param1=w.param1, param2=w.param2, param3=w.param3, param4=w.param4,
                x=float_to_xy(w.frame, w.x), y=float_to_xy(w.frame, w.y), z=w.z))
        except (TypeError, ValueError) as exc:
            raise MissionFileError(f"{name}, line {number}: {exc}") from None
    if not items or items[0].frame not in HOME_FRAMES:
        return Mission(tuple(items))
    return Mission(tuple(_shift_seq(items[1:], -1)), home_of_item(loaded[0].x, loaded[0].y, loaded[0].z))


def _wpl_text(name: str, items: Sequence[MissionItem], home_lla: tuple[float, float, float] | None) -> str:
    """The WPL 110 text: the home item (see the module docstring), then ``items`` from 1, through a MAVWPLoader."""
    loader = mavwp.MAVWPLoader()
    lat, lon, alt = home_lla if home_lla is not None else (0.0, 0.0, 0.0)
    loader.add(mavlink.MAVLink_mission_item_message(
        0, 0, 0, mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_CMD_NAV_WAYPOINT, 1, 1, 0.0, 0.0, 0.0, 0.0, lat, lon, alt,
        mavlink.MAV_MISSION_TYPE_MISSION))
    for i, it in enumerate(items):
        if (problem := not_writable(i, it)) is not None:
            raise MissionFileError(f"{name}: {problem}")
        if not (INT32_MIN <= it.x <= INT32_MAX and INT32_MIN <= it.y <= INT32_MAX):
            raise MissionFileError(f"{name}: item {i} has x = {it.x}, y = {it.y}; both must fit an int32")
    try:
        numbered = _shift_seq(items, +1)  # after the home item
    except ValueError as exc:
        raise MissionFileError(f"{name}: {exc}") from None
    for it in numbered:
        loader.add(mavlink.MAVLink_mission_item_message(
            0, 0, it.seq, it.frame, it.command, it.current, it.autocontinue,
            it.param1, it.param2, it.param3, it.param4, it.x_value, it.y_value, it.z, it.mission_type))
    return wpl_text(loader)


def _refuse_constant(token: str):
    raise PlanFormatError(f"{token} is not a JSON value (QGroundControl writes null for NaN)")


def _read_plan(name: str, path: str | os.PathLike[str]) -> Mission:
    try:
        raw = Path(path).read_bytes()
    except OSError as exc:
        raise MissionFileError(f"{name}: cannot read the file: {exc.strerror or exc}") from None
    try:
        doc = json.loads(raw.decode("utf-8-sig"), parse_constant=_refuse_constant)
        items, home = plan_to_mission(doc)
    except UnicodeDecodeError as exc:
        raise MissionFileError(f"{name}: not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset {exc.start})") from None
    except json.JSONDecodeError as exc:
        raise MissionFileError(f"{name}, line {exc.lineno}: not JSON: {exc.msg}") from None
    except PlanFormatError as exc:
        raise MissionFileError(f"{name}: {exc}") from None
    return Mission(tuple(items), home)
