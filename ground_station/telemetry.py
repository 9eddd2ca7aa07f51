"""Telemetry logs: write every MAVLink message the ground station sees to a ``.tlog``, read one into a ``FlightLog``.

The ``.tlog`` format is pymavlink's (and QGroundControl's and Mission Planner's): a sequence of
records, each an 8-byte big-endian timestamp [us] (UNIX epoch time of reception, by
convention) followed by one raw MAVLink 1 or 2 packet. ``mavutil.mavlink_connection(path)``
and ``mavlogdump.py`` read what ``TlogWriter`` writes.

``read_flight_log`` turns the vehicle's telemetry (``flightstack/link/telemetry.py``) back into
the stack's frames and SI units: positions world ENU [m], attitudes in radians, rotor speeds
[rad/s]. Times are the **vehicle's** clock [s since boot] (``time_boot_ms`` or ``time_usec``
fields), not the reception timestamps, so a lockstep flight (faster than real time) plots on
its own time axis. Messages without a time field (STATUSTEXT, HEARTBEAT, MISSION_CURRENT)
take the latest vehicle time of a message logged before them (the first vehicle time in the
log if none was logged yet).
"""

from __future__ import annotations

import os
import struct
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Self

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from flightstack.model.frames import ned_to_enu
from ground_station.link_io import StatusLine, StatusTexts

__all__ = ["FlightLog", "StatusLine", "TelemetryLogError", "TlogWriter", "read_flight_log"]

_TIMESTAMP = struct.Struct(">Q")
_V1, _V2 = mavlink.PROTOCOL_MARKER_V1, mavlink.PROTOCOL_MARKER_V2
_V1_OVERHEAD = 6 + 2
"""MAVLink 1: header 6 bytes, checksum 2"""
_V2_OVERHEAD = 10 + 2
"""MAVLink 2: header 10 bytes, checksum 2 (plus 13 signature bytes when signed)"""
_V2_SIGNATURE = mavlink.MAVLINK_SIGNATURE_BLOCK_LEN
_POSITION_IGNORED = (mavlink.POSITION_TARGET_TYPEMASK_X_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_Y_IGNORE
                     | mavlink.POSITION_TARGET_TYPEMASK_Z_IGNORE)
_ROTORS = 4


class TelemetryLogError(ValueError):
    """A telemetry log that is missing, unreadable, not a tlog, or without the messages asked for."""


def _frozen(a, dtype=float) -> np.ndarray:
    arr = np.array(a, dtype=dtype)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class FlightLog:
    """One vehicle's flight as its telemetry log records it: read-only numpy arrays, world ENU, SI.

    Each stream has its own time axis (the vehicle's clock [s since boot]); the reference is
    matched to the position times.
    """

    system_id: int
    """MAVLink system id of the vehicle the log was read for"""
    time_s: np.ndarray
    """(N,) times [s] of the LOCAL_POSITION_NED messages, increasing"""
    pos_enu_m: np.ndarray
    """(N, 3) position [m], world ENU about the local origin (LOCAL_POSITION_NED x, y, z)"""
    vel_enu_m_s: np.ndarray
    """(N, 3) velocity [m/s], world ENU (LOCAL_POSITION_NED vx, vy, vz)"""
    ref_pos_enu_m: np.ndarray
    """(N, 3) reference position [m], world ENU (POSITION_TARGET_LOCAL_NED) at ``time_s``: the
    reference of the same time, else interpolated linearly between the two around it; NaN
    outside the references' span or across a gap between references longer than the reader's
    ``max_reference_gap_s``"""
    attitude_time_s: np.ndarray
    """(M,) times [s] of the ATTITUDE messages"""
    attitude_rpy_rad: np.ndarray
    """(M, 3) MAVLink (roll, pitch, yaw) [rad]: Z-Y-X angles of R_ned_frd (yaw from north)"""
    rotor_time_s: np.ndarray
    """(K,) times [s] of the ACTUATOR_OUTPUT_STATUS messages"""
    rotor_speed_rad_s: np.ndarray
    """(K, 4) rotor speed commands of rotors 1..4 [rad/s] (ACTUATOR_OUTPUT_STATUS actuator[0..3])"""
    mission_time_s: np.ndarray
    """(L,) times [s] of the MISSION_CURRENT messages"""
    mission_seq: np.ndarray
    """(L,) MISSION_CURRENT.seq, the mission item being flown (int)"""
    heartbeat_time_s: np.ndarray
    """(H,) times [s] of the vehicle's HEARTBEAT messages"""
    base_mode: np.ndarray
    """(H,) HEARTBEAT.base_mode, MAV_MODE_FLAG bits (int)"""
    custom_mode: np.ndarray
    """(H,) HEARTBEAT.custom_mode (int)"""
    system_status: np.ndarray
    """(H,) HEARTBEAT.system_status, MAV_STATE (int)"""
    status: tuple[StatusLine, ...]
    """the vehicle's STATUSTEXT lines in log order, chunked texts joined"""
    skipped_records: int
    """records that were not decodable MAVLink of the common dialect (bad checksum, unknown id, garbage)"""

    @property
    def position_error_m(self) -> np.ndarray:
        """(N, 3) flown minus reference position [m], world ENU (NaN where there is no reference)."""
        return self.pos_enu_m - self.ref_pos_enu_m

    @property
    def armed(self) -> np.ndarray:
        """(H,) bool: MAV_MODE_FLAG_SAFETY_ARMED set in each heartbeat."""
        return (self.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED) != 0

    @classmethod
    def from_tlog(cls, path: str | os.PathLike, **kwargs) -> FlightLog:
        """``read_flight_log(path, **kwargs)``."""
        return read_flight_log(path, **kwargs)


class TlogWriter:
    """Writes MAVLink messages to a ``.tlog``: each record the 8-byte big-endian time [us] and the packet.

    ``write(msg, time_usec)`` takes a message already on the wire (received or sent: its own
    bytes are written unchanged), a message not packed yet (packed here as MAVLink 2 from
    ``system_id``/``component_id``), or the raw bytes of one packet. ``time_usec`` defaults to
    the current UNIX time in microseconds, the tlog convention. Use it as a context manager, or
    call ``close``.
    """

    def __init__(self, path: str | os.PathLike, *, system_id: int = 255, component_id: int = 190,
                 append: bool = False):
        self.path = Path(path)
        try:
            self._file = open(self.path, "ab" if append else "wb")  # noqa: SIM115 (closed by close() or __exit__)
        except OSError as exc:
            raise TelemetryLogError(f"cannot open telemetry log {self.path} for writing: {exc.strerror}") from exc
        self._link = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=component_id)

    @property
    def closed(self) -> bool:
        return self._file.closed

    def write(self, msg: mavlink.MAVLink_message | bytes, time_usec: int | None = None) -> None:
        """Append one record: ``time_usec`` [us] (default: now, UNIX epoch) and the packet of ``msg``."""
        if self._file.closed:
            raise ValueError(f"telemetry log {self.path} is closed")
        if isinstance(msg, (bytes, bytearray, memoryview)):
            buf = bytes(msg)
            if not buf or buf[0] not in (_V1, _V2):
                raise ValueError("raw bytes must be one MAVLink packet (starting with 0xFE or 0xFD)")
        else:
            buf = bytes(msg.get_msgbuf() or b"") or bytes(msg.pack(self._link))
        stamp = time.time_ns() // 1000 if time_usec is None else int(time_usec)
        if not 0 <= stamp < (1 << 64):
            raise ValueError(f"time_usec must fit in 64 bits unsigned, got {time_usec!r}")
        self._file.write(_TIMESTAMP.pack(stamp) + buf)

    def flush(self) -> None:
        self._file.flush()

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# ----------------------------------------------------------------------------- reading


def _packet_size(data: bytes, at: int) -> int | None:
    """Length of the MAVLink packet starting at ``data[at]``, None if no packet header starts there."""
    if at + 2 >= len(data):
        return None
    if data[at] == _V2:
        signed = data[at + 2] & mavlink.MAVLINK_IFLAG_SIGNED
        return _V2_OVERHEAD + data[at + 1] + (_V2_SIGNATURE if signed else 0)
    if data[at] == _V1:
        return _V1_OVERHEAD + data[at + 1]
    return None


def _decode(link: mavlink.MAVLink, packet: bytes):
    """The message of one packet, None if its checksum fails or its id is not in the common dialect."""
    try:
        msg = link.decode(bytearray(packet))
    except (mavlink.MAVError, struct.error, IndexError):
        return None
    return None if isinstance(msg, mavlink.MAVLink_unknown) else msg


def _decodes_at(link: mavlink.MAVLink, data: bytes, at: int) -> bool:
    size = _packet_size(data, at)
    return size is not None and at + size <= len(data) and _decode(link, data[at:at + size]) is not None


def _messages(data: bytes) -> tuple[list, int]:
    """(decoded messages in log order, skipped records) of a tlog's bytes.

    A record whose packet does not decode is skipped; if the record after it does not start
    where the packet's length says, the reader resynchronizes on the next packet that decodes.
    A truncated last record is skipped.
    """
    link = mavlink.MAVLink(None)
    stamp = _TIMESTAMP.size
    out, skipped, i, n = [], 0, 0, len(data)
    while i + stamp < n:
        at = i + stamp
        size = _packet_size(data, at)
        if size is not None and at + size > n:
            skipped += 1  # truncated last record
            break
        if size is not None:
            msg = _decode(link, data[at:at + size])
            if msg is not None:
                out.append(msg)
                i = at + size
                continue
            if at + size + stamp >= n or _decodes_at(link, data, at + size + stamp):
                skipped += 1  # framing intact, only this packet bad (checksum, unknown id)
                i = at + size
                continue
        skipped += 1
        nxt = next((k for k in range(at + 1, n) if data[k] in (_V1, _V2) and _decodes_at(link, data, k)), None)
        if nxt is None:
            break
        i = nxt - stamp
    return out, skipped


def _vehicle_time_s(msg) -> float | None:
    """The vehicle time [s since boot] a message carries, None if it has no such field."""
    if msg.get_type() == "ACTUATOR_OUTPUT_STATUS":
        return msg.time_usec / 1e6
    ms = getattr(msg, "time_boot_ms", None)
    return None if ms is None else ms / 1000.0


def _match_reference(pos_ms: np.ndarray, ref_ms: np.ndarray, ref_pos: np.ndarray, max_gap_ms: float) -> np.ndarray:
    """Reference positions at the position times ``pos_ms``: same time exactly, else interpolated (NaN over gaps)."""
    out = np.full((pos_ms.size, 3), np.nan)
    if ref_ms.size == 0:
        return out
    order = np.argsort(ref_ms, kind="stable")
    ref_ms, ref_pos = ref_ms[order], ref_pos[order]
    keep = np.append(ref_ms[1:] != ref_ms[:-1], True)  # of references of one time, the last
    ref_ms, ref_pos = ref_ms[keep], ref_pos[keep]
    hi = np.searchsorted(ref_ms, pos_ms, side="left")  # first reference at or after each position time
    for k, (t, j) in enumerate(zip(pos_ms, hi, strict=True)):
        if j < ref_ms.size and ref_ms[j] == t:
            out[k] = ref_pos[j]
        elif 0 < j < ref_ms.size and ref_ms[j] - ref_ms[j - 1] <= max_gap_ms:
            w = (t - ref_ms[j - 1]) / (ref_ms[j] - ref_ms[j - 1])
            out[k] = (1.0 - w) * ref_pos[j - 1] + w * ref_pos[j]
    return out


def read_flight_log(path: str | os.PathLike, *, system_id: int | None = None,
                    max_reference_gap_s: float = 0.5) -> FlightLog:
    """Read a ``.tlog`` into a ``FlightLog`` of the vehicle ``system_id``.

    ``system_id`` None takes the sender of the first LOCAL_POSITION_NED (the ground station's
    own messages in the log, from another system id, are left out). ``max_reference_gap_s``
    [s]: references further apart than this are not interpolated between. Raises
    ``TelemetryLogError`` for a missing or unreadable file, a file without MAVLink packets, or
    a log without LOCAL_POSITION_NED from the vehicle.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError as exc:
        raise TelemetryLogError(f"telemetry log {path} does not exist") from exc
    except OSError as exc:
        raise TelemetryLogError(f"cannot read telemetry log {path}: {exc.strerror or exc}") from exc
    messages, skipped = _messages(data)
    if not messages:
        raise TelemetryLogError(f"telemetry log {path} holds no MAVLink messages ({len(data)} bytes)")
    if system_id is None:
        first = next((m for m in messages if m.get_type() == "LOCAL_POSITION_NED"), None)
        if first is None:
            raise TelemetryLogError(f"telemetry log {path} has no LOCAL_POSITION_NED: no positions to read")
        system_id = first.get_srcSystem()
    messages = [m for m in messages if m.get_srcSystem() == system_id]

    times = [_vehicle_time_s(m) for m in messages]
    first_time = next((t for t in times if t is not None), 0.0)
    pos_ms, pos, vel, ref_ms, ref = [], [], [], [], []
    att_t, att, rot_t, rot, mis_t, mis, hb_t, hb = [], [], [], [], [], [], [], []
    status: list[StatusLine] = []
    texts = StatusTexts()
    now = first_time
    for msg, t in zip(messages, times, strict=True):
        now = now if t is None else t
        kind = msg.get_type()
        if kind == "LOCAL_POSITION_NED":
            pos_ms.append(msg.time_boot_ms)
            pos.append((msg.x, msg.y, msg.z))
            vel.append((msg.vx, msg.vy, msg.vz))
        elif kind == "POSITION_TARGET_LOCAL_NED":
            if msg.coordinate_frame == mavlink.MAV_FRAME_LOCAL_NED and not msg.type_mask & _POSITION_IGNORED:
                ref_ms.append(msg.time_boot_ms)
                ref.append((msg.x, msg.y, msg.z))
        elif kind == "ATTITUDE":
            att_t.append(t)
            att.append((msg.roll, msg.pitch, msg.yaw))
        elif kind == "ACTUATOR_OUTPUT_STATUS":
            rot_t.append(t)
            rot.append(msg.actuator[:_ROTORS])
        elif kind == "MISSION_CURRENT":
            mis_t.append(now)
            mis.append(msg.seq)
        elif kind == "HEARTBEAT" and msg.type != mavlink.MAV_TYPE_GCS:
            hb_t.append(now)
            hb.append((msg.base_mode, msg.custom_mode, msg.system_status))
        elif kind == "STATUSTEXT":
            line = texts.add(msg, now)
            if line is not None:
                status.append(line)
    status.extend(texts.unfinished())  # a chunk never arrived

    if not pos_ms:
        raise TelemetryLogError(f"telemetry log {path} has no LOCAL_POSITION_NED from system {system_id}")
    order = np.argsort(np.asarray(pos_ms), kind="stable")
    pos_ms_arr = np.asarray(pos_ms, dtype=float)[order]
    pos_enu = ned_to_enu(np.asarray(pos, dtype=float)[order])
    vel_enu = ned_to_enu(np.asarray(vel, dtype=float)[order])
    ref_enu = ned_to_enu(np.asarray(ref, dtype=float).reshape(-1, 3))
    ref_at_pos = _match_reference(pos_ms_arr, np.asarray(ref_ms, dtype=float), ref_enu, max_reference_gap_s * 1e3)
    hb_arr = np.asarray(hb, dtype=np.int64).reshape(-1, 3)
    return FlightLog(
        system_id=int(system_id),
        time_s=_frozen(pos_ms_arr / 1000.0),
        pos_enu_m=_frozen(pos_enu),
        vel_enu_m_s=_frozen(vel_enu),
        ref_pos_enu_m=_frozen(ref_at_pos),
        attitude_time_s=_frozen(att_t),
        attitude_rpy_rad=_frozen(np.asarray(att, dtype=float).reshape(-1, 3)),
        rotor_time_s=_frozen(rot_t),
        rotor_speed_rad_s=_frozen(np.asarray(rot, dtype=float).reshape(-1, _ROTORS)),
        mission_time_s=_frozen(mis_t),
        mission_seq=_frozen(mis, dtype=np.int64),
        heartbeat_time_s=_frozen(hb_t),
        base_mode=_frozen(hb_arr[:, 0], dtype=np.int64),
        custom_mode=_frozen(hb_arr[:, 1], dtype=np.int64),
        system_status=_frozen(hb_arr[:, 2], dtype=np.int64),
        status=tuple(status),
        skipped_records=skipped,
    )
