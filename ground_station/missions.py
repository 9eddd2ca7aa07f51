"""QGC WPL 110 mission files <-> lists of :class:`~flightstack.mission.items.MissionItem`, through ``pymavlink.mavwp``.

A file is the header ``QGC WPL 110`` and one item per line, 12 columns separated by white space
(tabs when written)::

    seq  current  frame  command  param1  param2  param3  param4  x  y  z  autocontinue

``#`` lines are comments and blank lines are skipped (mavwp's rules). x and y are MISSION_ITEM's
floats: degrees in global frames, metres in local ones (the ``_INT`` frames too: the scaling to
MISSION_ITEM_INT integers is done here, :func:`~flightstack.mission.items.float_to_xy`); NaN
stands for "not given" (INT32_MAX in the item).

Unlike ``flightstack.mission.wpl`` (which turns a file into waypoints to plan through), this module
keeps every item as it is: any command, any frame, item 0 included, and ``current`` and
``autocontinue`` as written. Items are numbered in file order, as mavwp does (the seq column is
not used when reading). mavwp turns a command 0 at item 0 (Mission Planner's home) into
MAV_CMD_NAV_WAYPOINT; the reader puts the file's command back, so that every command is kept.
Both modules check, load and format the lines with the same functions
(``flightstack.mission.wpl.scan_items``, ``load_items``, ``wpl_text``).

Writing formats each float with Python's shortest round-trip form (``repr``) rather than
``MAVWPLoader.save``'s ``%f`` (six decimals: about 0.1 m in latitude), so that
``read_mission_file(write_mission_file(items))`` gives the items back exactly. QGC WPL has no
mission-type column: only MAV_MISSION_TYPE_MISSION items can be written.

Errors are :class:`MissionFileError` (a ``ValueError``) whose message starts with the file name and
names the line when one is to blame.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

from pymavlink import mavwp
from pymavlink.dialects.v20 import common as mavlink

from flightstack.mission.items import INT32_MAX, INT32_MIN, MissionItem, float_to_xy
from flightstack.mission.wpl import COLUMNS, HEADER, file_name, load_items, scan_items, wpl_text

__all__ = ["COLUMNS", "HEADER", "MissionFileError", "read_mission_file", "write_mission_file"]


class MissionFileError(ValueError):
    """A mission file that cannot be read or written; the message names the file (and the line)."""


def read_mission_file(path: str | os.PathLike[str]) -> list[MissionItem]:
    """The items of a QGC WPL 110 file, read with ``mavwp.MAVWPLoader.load``, every command and frame kept.

    Raises :class:`MissionFileError` naming the file and line: missing file, bad header, a line
    with the wrong number of columns, a column that is not a number, a value out of its field's
    range.
    """
    name = file_name(path)
    lines = scan_items(name, path, error=MissionFileError, what="mission file")
    items = []
    for (number, cols), w in zip(lines, load_items(name, path, len(lines), error=MissionFileError), strict=True):
        try:
            items.append(MissionItem(
                seq=w.seq, frame=w.frame, command=int(cols[3]),  # the file's command (mavwp may rewrite a 0)
                current=w.current, autocontinue=w.autocontinue,
                param1=w.param1, param2=w.param2, param3=w.param3, param4=w.param4,
                x=float_to_xy(w.frame, w.x), y=float_to_xy(w.frame, w.y), z=w.z))
        except (TypeError, ValueError) as exc:
            raise MissionFileError(f"{name}, line {number}: {exc}") from None
    return items


def write_mission_file(path: str | os.PathLike[str], items: Sequence[MissionItem]) -> None:
    """Write ``items`` (numbered 0..n-1 in order, mission type MISSION) as a QGC WPL 110 file, exactly.

    The items go into a ``mavwp.MAVWPLoader`` as MISSION_ITEM messages (x, y as degrees or metres)
    and the lines are formatted here (see the module docstring). Raises :class:`MissionFileError`
    for items that cannot be written and for a file that cannot be.
    """
    name = file_name(path)
    loader = mavwp.MAVWPLoader()
    for i, it in enumerate(items):
        if it.seq != i:
            raise MissionFileError(f"{name}: item {i} has sequence number {it.seq}; items must be numbered 0..n-1")
        if it.mission_type != mavlink.MAV_MISSION_TYPE_MISSION:
            raise MissionFileError(f"{name}: item {i} has mission type {it.mission_type}; "
                                   f"a QGC WPL file holds only MAV_MISSION_TYPE_MISSION (0) items")
        if not (INT32_MIN <= it.x <= INT32_MAX and INT32_MIN <= it.y <= INT32_MAX):
            raise MissionFileError(f"{name}: item {i} has x = {it.x}, y = {it.y}; both must fit an int32")
        loader.add(mavlink.MAVLink_mission_item_message(
            0, 0, it.seq, it.frame, it.command, it.current, it.autocontinue,
            it.param1, it.param2, it.param3, it.param4, it.x_value, it.y_value, it.z, it.mission_type))
    text = wpl_text(loader)
    try:
        with open(path, "w", encoding="utf-8", newline="\n") as f:
            f.write(text)
    except OSError as exc:
        raise MissionFileError(f"{name}: cannot write the file: {exc.strerror or exc}") from None
