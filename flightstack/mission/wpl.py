"""QGC WPL 110 waypoint files, read through ``pymavlink.mavwp``, as world-ENU waypoint lists.

File format (QGroundControl's and Mission Planner's plain-text mission format): a header line
``QGC WPL 110``, then one mission item per line, 12 columns separated by white space (tabs when
written)::

    seq  current  frame  command  param1  param2  param3  param4  x  y  z  autocontinue

``#`` lines are comments (mavwp attaches them to the next item) and blank lines are skipped.
Like mavwp, the reader ignores the ``seq`` column (items are numbered in file order) and
``current``/``autocontinue``; mavwp also turns a Mission Planner home item with command 0 at
sequence 0 into ``MAV_CMD_NAV_WAYPOINT``.

Commands: only ``MAV_CMD_NAV_WAYPOINT`` (16) is accepted. Its param1 (hold time), param2
(acceptance radius) and param3 (pass radius) are ignored here; param4 is the yaw heading in
degrees, MAVLink/NED convention (clockwise from north), NaN for "none" (the vehicle's own yaw
mode). It becomes the thesis yaw psi = pi/2 - radians(param4), wrapped to (-pi, pi] (psi about
world z, counter-clockwise from east; docs/frames.md).

Frames (``MAV_FRAME``; the waypoints of a file must be all local, or all global):

* ``MAV_FRAME_LOCAL_ENU`` (4): x, y, z are east, north, up in metres, the world frame as is.
* ``MAV_FRAME_LOCAL_NED`` (1): x, y, z are north, east, down in metres -> ENU (y, x, -z).
* ``MAV_FRAME_GLOBAL`` (0) and ``MAV_FRAME_GLOBAL_INT`` (5): x latitude, y longitude [deg],
  z altitude above mean sea level [m]. ``MAV_FRAME_GLOBAL_RELATIVE_ALT`` (3) and
  ``MAV_FRAME_GLOBAL_RELATIVE_ALT_INT`` (6): the same with z above the home altitude. (In a
  file the ``_INT`` frames carry plain degrees too; the scaling applies to MISSION_ITEM_INT
  on the wire.) Global items are converted to ENU about the home point with WGS-84
  (``flightstack.mission.geodesy``), AMSL altitudes taken as ellipsoid heights, which only
  shifts every point by the same geoid height.

Home and item 0 (QGroundControl's rule, shared with the ground station's reader,
``flightstack/mission/files.py``, so that ``flightstack plan``, ``gcs mission upload`` and ``gcs fly``
treat a file alike):

* QGroundControl loads a QGC WPL 110 file with its first item as the *planned home position*,
  never a mission item (``MissionController::_loadTextMissionFile``: "ArduPilot file, planned
  home position is already in position 0"); Mission Planner writes home there and ArduPilot
  keeps it in mission slot 0. So **item 0 is the home position when it is in a global frame**
  (:data:`HOME_FRAMES`: latitude, longitude), whatever its command, and the waypoints are the
  items after it. A file whose item 0 is in a local frame has no home item (QGC and Mission
  Planner write home in MAV_FRAME_GLOBAL only): every item is a waypoint, item 0 included, as
  in the scenario files.
* A home item at latitude 0 and longitude 0 is a placeholder (what this project's ground station
  writes when it knows no home; QGC too ignores a home at 0, 0 that a vehicle reports): it gives
  no home.
* Global waypoints are about the home: an explicit ``home`` (the CLI's ``--home LAT,LON,ALT``)
  or else item 0's coordinates, which must then be in an AMSL frame (0 or 5), since a
  relative-altitude item 0 gives no absolute altitude. Without either: an error asking for
  ``--home LAT,LON,ALT``. Local waypoints are about the world origin; a home item and ``home``
  are not used.

Errors are :class:`WaypointFileError` (a ``ValueError``) whose message starts with the file
name and names the line when one is to blame. Items in messages are numbered from 1 in file
order (item 1 is the first item line, a home item included).

Writing (:func:`write_waypoints`) builds the items as mavwp ``MISSION_ITEM`` messages in a
``MAVWPLoader`` but formats the lines itself: ``MAVWPLoader.save`` writes every float with
``%f``, six decimals, which is 1 um in local metres but 1e-6 deg ~ 0.11 m in latitude, and
never bit-exact. The lines here have mavwp's tab-separated layout with each float in Python's
shortest round-trip form (``repr``), so a local file reads back bit-exactly; NaN is written
``nan`` as mavwp does (mavwp reads it with ``float``).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike
from pymavlink import mavutil, mavwp

from flightstack.mission.geodesy import enu_to_geodetic, geodetic_to_enu
from flightstack.model.attitude import wrap_angle

HEADER = "QGC WPL 110"
"""first line of a QGC WPL 110 file"""

MAV_FRAME_GLOBAL = 0
MAV_FRAME_LOCAL_NED = 1
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3
MAV_FRAME_LOCAL_ENU = 4
MAV_FRAME_GLOBAL_INT = 5
MAV_FRAME_GLOBAL_RELATIVE_ALT_INT = 6
MAV_FRAME_GLOBAL_TERRAIN_ALT = 10
MAV_FRAME_GLOBAL_TERRAIN_ALT_INT = 11
MAV_CMD_NAV_WAYPOINT = 16

LOCAL_FRAMES = frozenset({MAV_FRAME_LOCAL_ENU, MAV_FRAME_LOCAL_NED})
"""local frames: x, y, z in metres about the world origin"""
GLOBAL_AMSL_FRAMES = frozenset({MAV_FRAME_GLOBAL, MAV_FRAME_GLOBAL_INT})
"""global frames whose altitude is above mean sea level"""
GLOBAL_RELATIVE_FRAMES = frozenset({MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT})
"""global frames whose altitude is above home"""
GLOBAL_FRAMES = GLOBAL_AMSL_FRAMES | GLOBAL_RELATIVE_FRAMES
SUPPORTED_FRAMES = LOCAL_FRAMES | GLOBAL_FRAMES
HOME_FRAMES = GLOBAL_FRAMES | {MAV_FRAME_GLOBAL_TERRAIN_ALT, MAV_FRAME_GLOBAL_TERRAIN_ALT_INT}
"""frames (x, y latitude and longitude) in which a file's item 0 is the home position, not a mission item"""

WRITE_FRAMES = {
    "local_enu": MAV_FRAME_LOCAL_ENU,
    "local_ned": MAV_FRAME_LOCAL_NED,
    "global": MAV_FRAME_GLOBAL,
    "global_relative_alt": MAV_FRAME_GLOBAL_RELATIVE_ALT,
}
"""frame names accepted by :func:`write_waypoints` -> MAV_FRAME value"""

DUPLICATE_TOLERANCE_M = 1e-6
"""consecutive waypoints closer than this [m] (in world ENU) count as the same point"""

_HOME_HINT = "pass --home LAT,LON,ALT (degrees, degrees, metres above mean sea level)"
COLUMNS = ("seq", "current", "frame", "command", "param1", "param2", "param3", "param4",
           "x", "y", "z", "autocontinue")
"""the 12 columns of an item line"""
_INT_COLUMNS = frozenset({0, 1, 2, 3, 11})


class WaypointFileError(ValueError):
    """A waypoint file that cannot be read or is not a valid mission; the message names the file (and line)."""


@dataclass(frozen=True)
class WaypointList:
    """Waypoints in the world frame, as a mission file or a scenario gives them."""

    positions: np.ndarray
    """waypoint positions [m], world ENU, (N, 3), read-only"""
    yaws: np.ndarray
    """thesis yaw psi [rad] at each waypoint, (N,), in (-pi, pi]; NaN where none is given"""
    source: str
    """where they came from: the file name or the scenario name"""
    home: tuple[float, float, float] | None = None
    """(lat [deg], lon [deg], alt [m AMSL]) the ENU frame is about, for a global file; None for a local one"""

    def __post_init__(self) -> None:
        pos = np.array(self.positions, dtype=float)
        yaws = np.array(self.yaws, dtype=float)
        if pos.ndim != 2 or pos.shape[1] != 3:
            raise ValueError(f"positions must have shape (N, 3), got {pos.shape}")
        if yaws.shape != (len(pos),):
            raise ValueError(f"yaws must have shape ({len(pos)},), got {yaws.shape}")
        if not np.all(np.isfinite(pos)):
            raise ValueError("positions must be finite")
        if np.any(np.isinf(yaws)):
            raise ValueError("yaws must be finite or NaN")
        pos.setflags(write=False)
        yaws.setflags(write=False)
        object.__setattr__(self, "positions", pos)
        object.__setattr__(self, "yaws", yaws)

    def __len__(self) -> int:
        return len(self.positions)

    # NaN-aware, array-valued equality (the dataclass keeps this one; hashing raises, the fields are arrays)
    def __eq__(self, other: object) -> bool:
        if not isinstance(other, WaypointList):
            return NotImplemented
        return (self.source == other.source and self.home == other.home
                and np.array_equal(self.positions, other.positions)
                and np.array_equal(self.yaws, other.yaws, equal_nan=True))


def heading_deg_to_yaw(heading_deg: ArrayLike) -> np.ndarray:
    """MAVLink yaw heading [deg] (NED: clockwise from north) -> thesis yaw psi [rad] in (-pi, pi]; NaN kept."""
    return wrap_angle(np.pi / 2.0 - np.radians(np.asarray(heading_deg, dtype=float)))


def yaw_to_heading_deg(yaw_rad: ArrayLike) -> np.ndarray:
    """Thesis yaw psi [rad] (counter-clockwise from east) -> MAVLink heading [deg] in [0, 360); NaN kept."""
    return np.mod(np.degrees(np.pi / 2.0 - np.asarray(yaw_rad, dtype=float)), 360.0)


def parse_home(text: str) -> tuple[float, float, float]:
    """``"LAT,LON,ALT"`` (degrees, degrees, metres AMSL) -> a home tuple; ValueError when malformed."""
    parts = [p.strip() for p in text.split(",")]
    try:
        if len(parts) != 3:
            raise ValueError
        lat, lon, alt = (float(p) for p in parts)
    except ValueError:
        raise ValueError(f"home must be LAT,LON,ALT (degrees, degrees, metres), got {text!r}") from None
    return check_home((lat, lon, alt))


def check_home(home: Sequence[float]) -> tuple[float, float, float]:
    """``home`` as (lat [deg], lon [deg], alt [m AMSL]) floats; ValueError unless three finite numbers, lat in [-90, 90]."""
    try:
        lat, lon, alt = (float(v) for v in home)
    except (TypeError, ValueError):
        raise ValueError(f"home must be (lat deg, lon deg, alt m), got {home!r}") from None
    if not all(math.isfinite(v) for v in (lat, lon, alt)):
        raise ValueError(f"home must be finite, got {home!r}")
    if not -90.0 <= lat <= 90.0:
        raise ValueError(f"home latitude must lie in [-90, 90] degrees, got {lat!r}")
    return lat, lon, alt


def _enum_name(enum: str, value: int) -> str:
    entry = mavutil.mavlink.enums.get(enum, {}).get(value)
    return entry.name if entry is not None else f"unknown {enum} {value}"


def home_of_item(lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, float, float] | None:
    """The home a file's home item gives: (lat [deg], lon [deg], alt [m]), or None for the placeholder at
    latitude 0, longitude 0 (see the module docstring, "Home and item 0")."""
    if lat_deg == 0.0 and lon_deg == 0.0:
        return None
    return float(lat_deg), float(lon_deg), float(alt_m)


def file_name(path: str | os.PathLike[str]) -> str:
    """``path`` as the text that starts an error message (a bytes path decoded)."""
    name = os.fspath(path)
    return name if isinstance(name, str) else os.fsdecode(name)


def scan_items(name: str, path: str | os.PathLike[str], *, error: type[ValueError] = WaypointFileError,
               what: str = "waypoint file") -> list[tuple[int, list[str]]]:
    """Check what mavwp would choke on, naming the line; return (file line number, columns) of each item line.

    The problems raise ``error`` (a ValueError class taking the message) starting with ``name``;
    ``what`` names the kind of file in the messages of a missing file or a directory.
    """
    try:
        raw = Path(path).read_bytes()
    except FileNotFoundError:
        raise error(f"{name}: no such {what}") from None
    except IsADirectoryError:
        raise error(f"{name}: is a directory, not a {what}") from None
    except OSError as exc:
        raise error(f"{name}: cannot read the file: {exc.strerror or exc}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise error(
            f"{name}, line {line}: not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset {exc.start})"
        ) from None
    lines = text.replace("\r\n", "\n").replace("\r", "\n").split("\n")
    header = lines[0].strip()
    if header != HEADER:
        found = "an empty file" if not raw.strip() else repr(header[:60])
        raise error(f"{name}, line 1: expected the header {HEADER!r}, found {found}")
    items = []
    for number, line in enumerate(lines[1:], start=2):
        if line.startswith("#") or not line.strip():
            continue
        cols = line.split()
        if len(cols) != len(COLUMNS):
            raise error(
                f"{name}, line {number}: expected {len(COLUMNS)} columns ({' '.join(COLUMNS)}), found {len(cols)}"
            )
        for i, col in enumerate(cols):
            kind = int if i in _INT_COLUMNS else float
            try:
                kind(col)
            except ValueError:
                what_col = "an integer" if kind is int else "a number"
                raise error(
                    f"{name}, line {number}: column {i + 1} ({COLUMNS[i]}) is not {what_col}: {col!r}"
                ) from None
        items.append((number, cols))
    return items


def load_items(name: str, path: str | os.PathLike[str], count: int, *,
               error: type[ValueError] = WaypointFileError) -> list:
    """The items of the file as ``mavwp.MAVWPLoader.load`` reads them; ``count`` is :func:`scan_items`'s number of
    item lines, which mavwp must agree with. Problems raise ``error`` starting with ``name``."""
    loader = mavwp.MAVWPLoader()
    try:
        loader.load(os.fspath(path))
    except (mavwp.MAVWPError, ValueError, UnicodeError, OSError) as exc:
        raise error(f"{name}: mavwp cannot load it: {getattr(exc, 'message', exc)}") from None
    if loader.count() != count:  # the scan and mavwp disagree on what an item line is
        raise error(f"{name}: mavwp read {loader.count()} items where {count} item lines were found")
    return [loader.item(i) for i in range(loader.count())]


def load_waypoints(path: str | os.PathLike[str], home: Sequence[float] | None = None) -> WaypointList:
    """Read a QGC WPL 110 file (through ``mavwp.MAVWPLoader.load``) into world-ENU waypoints.

    ``home`` is (lat [deg], lon [deg], alt [m AMSL]), the world origin for global-frame files;
    without it a global file's item 0 is the home (see the module docstring for the item-0
    convention, the frames and the yaw). Local files ignore ``home``. Raises
    :class:`WaypointFileError` naming the file and line for every problem.
    """
    name = file_name(path)
    lines = [number for number, _ in scan_items(name, path)]
    items = load_items(name, path, len(lines))

    def where(i: int) -> str:
        return f"{name}, line {lines[i]} (item {i + 1})"

    if not items:
        raise WaypointFileError(f"{name}: fewer than two waypoints (the file has no items)")
    first = 1 if items[0].frame in HOME_FRAMES else 0  # item 0 in a global frame is the home position
    for i, w in enumerate(items):
        if w.frame not in SUPPORTED_FRAMES:
            supported = ", ".join(f"{_enum_name('MAV_FRAME', f)} ({f})" for f in sorted(SUPPORTED_FRAMES))
            raise WaypointFileError(
                f"{where(i)}: unsupported frame {_enum_name('MAV_FRAME', w.frame)} ({w.frame}); use one of {supported}"
            )
        if i >= first and w.command != MAV_CMD_NAV_WAYPOINT:  # the home item's command does not matter
            raise WaypointFileError(
                f"{where(i)}: unsupported command {_enum_name('MAV_CMD', w.command)} ({w.command}); "
                f"only MAV_CMD_NAV_WAYPOINT ({MAV_CMD_NAV_WAYPOINT}) is accepted"
            )
        if not all(math.isfinite(v) for v in (w.x, w.y, w.z)):
            raise WaypointFileError(f"{where(i)}: non-finite coordinates x={w.x!r} y={w.y!r} z={w.z!r}")
        if math.isinf(w.param4):
            raise WaypointFileError(f"{where(i)}: yaw (param4) must be a finite heading in degrees or NaN, "
                                    f"got {w.param4!r}")
        if w.frame in GLOBAL_FRAMES and not -90.0 <= w.x <= 90.0:
            raise WaypointFileError(f"{where(i)}: latitude {w.x!r} outside [-90, 90] degrees")

    wps = items[first:]
    if len(wps) < 2:
        extra = " after the home item 1" if first else ""
        raise WaypointFileError(f"{name}: fewer than two waypoints ({len(wps)} waypoint{extra})")
    is_global = wps[0].frame in GLOBAL_FRAMES
    for i, w in enumerate(wps, start=first):
        if (w.frame in GLOBAL_FRAMES) != is_global:
            raise WaypointFileError(
                f"{where(i)}: frame {_enum_name('MAV_FRAME', w.frame)} mixes local and global frames "
                f"(item {first + 1} is in {_enum_name('MAV_FRAME', wps[0].frame)})"
            )

    raw = np.array([[w.x, w.y, w.z] for w in wps], dtype=float)
    if is_global:
        if home is not None:
            try:
                home_t = check_home(home)
            except ValueError as exc:
                raise WaypointFileError(f"{name}: {exc}") from None
        elif (home_t := home_of_item(items[0].x, items[0].y, items[0].z)) is None:  # item 0 is home (first == 1)
            raise WaypointFileError(f"{where(0)}: item 1 is the home position, but at latitude 0, longitude 0 it is "
                                    f"a placeholder that gives none; {_HOME_HINT}")
        elif items[0].frame not in GLOBAL_AMSL_FRAMES:
            raise WaypointFileError(
                f"{where(0)}: item 1 is the home position, but in frame {_enum_name('MAV_FRAME', items[0].frame)} "
                f"it has no altitude above mean sea level; {_HOME_HINT}"
            )
        relative = np.array([w.frame in GLOBAL_RELATIVE_FRAMES for w in wps])
        lla = raw.copy()
        lla[relative, 2] += home_t[2]
        pos = geodetic_to_enu(lla, home_t)
    else:
        ned = np.array([w.frame == MAV_FRAME_LOCAL_NED for w in wps])
        pos = raw.copy()
        pos[ned] = raw[ned][:, [1, 0, 2]] * np.array([1.0, 1.0, -1.0])

    gaps = np.linalg.norm(np.diff(pos, axis=0), axis=1)
    same = np.flatnonzero(gaps < DUPLICATE_TOLERANCE_M)
    if same.size:
        j = int(same[0]) + first
        raise WaypointFileError(
            f"{name}, lines {lines[j]} and {lines[j + 1]}: items {j + 1} and {j + 2} are the same point "
            f"(consecutive waypoints must differ)"
        )
    yaws = heading_deg_to_yaw([w.param4 for w in wps])
    return WaypointList(positions=pos, yaws=yaws, source=name, home=home_t if is_global else None)


def _mission_item(seq: int, frame: int, heading_deg: float, x: float, y: float, z: float):
    """A MISSION_ITEM message for MAV_CMD_NAV_WAYPOINT in whichever dialect mavutil has loaded."""
    cls = mavutil.mavlink.MAVLink_mission_item_message
    args = [0, 0, seq, frame, MAV_CMD_NAV_WAYPOINT, 1 if seq == 0 else 0, 1, 0.0, 0.0, 0.0, heading_deg, x, y, z]
    if "mission_type" in cls.fieldnames:
        args.append(mavutil.mavlink.MAV_MISSION_TYPE_MISSION)
    return cls(*args)


def write_waypoints(
    path: str | os.PathLike[str],
    positions_enu: ArrayLike,
    yaws: ArrayLike | None = None,
    frame: str = "local_enu",
    home: Sequence[float] | None = None,
) -> None:
    """Write waypoints ``positions_enu`` [m] (N, 3), world ENU, as a QGC WPL 110 file.

    ``yaws``: thesis yaw psi [rad] per waypoint (N,), NaN for none (all NaN when omitted),
    written as param4 headings in degrees [0, 360). ``frame`` is one of :data:`WRITE_FRAMES`:
    ``"local_enu"`` and ``"local_ned"`` write metres about the world origin; ``"global"``
    (AMSL altitudes) and ``"global_relative_alt"`` need ``home`` (lat deg, lon deg, alt m AMSL)
    and write it as item 0 (frame MAV_FRAME_GLOBAL), the home convention :func:`load_waypoints`
    reads. Floats are written in shortest round-trip form (not mavwp's ``%f``, see the module
    docstring), so a local file reads back bit-exactly (yaws to ~1e-15 rad) and a global one to
    well below a micrometre. Raises ValueError for what :func:`load_waypoints` would reject.
    """
    if frame not in WRITE_FRAMES:
        raise ValueError(f"unknown frame {frame!r}; use one of {', '.join(WRITE_FRAMES)}")
    pos = np.asarray(positions_enu, dtype=float)
    if pos.ndim != 2 or pos.shape[1] != 3:
        raise ValueError(f"positions must have shape (N, 3), got {pos.shape}")
    if len(pos) < 2:
        raise ValueError(f"need at least two waypoints, got {len(pos)}")
    if not np.all(np.isfinite(pos)):
        raise ValueError("positions must be finite")
    gaps = np.linalg.norm(np.diff(pos, axis=0), axis=1)
    if np.any(gaps < DUPLICATE_TOLERANCE_M):
        i = int(np.flatnonzero(gaps < DUPLICATE_TOLERANCE_M)[0])
        raise ValueError(f"waypoints {i + 1} and {i + 2} are the same point")
    psi = np.full(len(pos), np.nan) if yaws is None else np.asarray(yaws, dtype=float)
    if psi.shape != (len(pos),):
        raise ValueError(f"yaws must have shape ({len(pos)},), got {psi.shape}")
    if np.any(np.isinf(psi)):
        raise ValueError("yaws must be finite or NaN")
    heading = yaw_to_heading_deg(psi)
    code = WRITE_FRAMES[frame]

    loader = mavwp.MAVWPLoader()
    if code in GLOBAL_FRAMES:
        if home is None:
            raise ValueError(f"frame {frame!r} needs home=(lat deg, lon deg, alt m AMSL)")
        home_t = check_home(home)
        loader.add(_mission_item(0, MAV_FRAME_GLOBAL, 0.0, *home_t))
        coords = enu_to_geodetic(pos, home_t)
        if code in GLOBAL_RELATIVE_FRAMES:
            coords[:, 2] -= home_t[2]
    elif code == MAV_FRAME_LOCAL_NED:
        coords = pos[:, [1, 0, 2]] * np.array([1.0, 1.0, -1.0])
    else:
        coords = pos
    for (x, y, z), hdg in zip(coords, heading, strict=True):
        loader.add(_mission_item(loader.count(), code, float(hdg), float(x), float(y), float(z)))

    with open(path, "w", encoding="utf-8", newline="\n") as f:
        f.write(wpl_text(loader))


def _fmt(v: float) -> str:
    return repr(float(v))  # NaN: 'nan', as mavwp writes it and reads it back


def wpl_text(loader: mavwp.MAVWPLoader) -> str:
    """The QGC WPL 110 text of ``loader``'s items: the header, then one tab-separated line per item, floats in
    shortest round-trip form (see the module docstring), a newline after each line."""
    out = [HEADER]
    for i in range(loader.count()):
        w = loader.item(i)
        out.append("\t".join([
            str(w.seq), str(w.current), str(w.frame), str(w.command),
            _fmt(w.param1), _fmt(w.param2), _fmt(w.param3), _fmt(w.param4),
            _fmt(w.x), _fmt(w.y), _fmt(w.z), str(w.autocontinue),
        ]))
    return "\n".join(out) + "\n"
