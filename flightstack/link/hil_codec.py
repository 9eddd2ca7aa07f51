"""Compiled MAVLink 2 codec for the four messages of the simulator link, byte for byte pymavlink's.

The HIL link (``link/hil.py``) sends HIL_SENSOR, ODOMETRY and HIL_GPS from the sitl to the vehicle
and HIL_ACTUATOR_CONTROLS back, every tick. pymavlink's generated classes pack and parse them in
pure Python; this module does the same work in numba-compiled kernels (``@njit(cache=True)``) and
gives the same bytes (:class:`HilEncoder`) and the same field values (:func:`scan` and the
``decode_*`` functions). pymavlink stays the codec of every other message, and of every frame
handed back to it (below), and is the reference of the tests (``tests/link/test_hil_codec.py``).

Framing (MAVLink 2, unsigned, as pymavlink's ``MAVLink_message._pack`` writes it)::

    0     STX 0xFD
    1     payload length n (after truncation)
    2, 3  incompat_flags 0, compat_flags 0
    4     seq (0..255, the sender's count of frames)
    5, 6  system id, component id
    7..9  message id, 24-bit little endian
    10..  payload: the fields in wire order, little endian, with its trailing zero bytes cut off
          (but at least 1 byte kept)
    +2    CRC-16/MCRF4XX (pymavlink's ``x25crc``) of bytes 1..9+n followed by the message's
          crc_extra byte, little endian

Layouts. Nothing about a message is typed in here: every layout is derived at import time from
pymavlink's class for it (``MAVLink_<name>_message``): ``ordered_fieldnames`` (wire order: the
fields sorted by type size, extension fields last, unsorted), ``fieldtypes`` (in constructor
order), ``array_lengths`` (in wire order), ``id``, ``crc_extra`` and the constructor's
parameters, and is checked against the wire format of pymavlink's own ``unpacker`` (a
``struct.Struct``) and its size (the full payload length). Each :class:`MessageLayout` is a frozen
module constant. The kernels are generic: one packer, one unpacker and one scanner, driven by a
layout's table of rows (one per scalar or array element: wire offset, size, kind, slot, range),
which they receive as an argument rather than compile in, so numba's on-disk cache (kept per
source file) never holds machine code of an older pymavlink's layout.

Between Python and the kernels, the values travel in 8-byte slots, one per scalar or array
element: float64 for ``float``/``double`` fields, int64 for the integer fields, uint64 for
``uint64_t``; the scalar fields first, in constructor order, then each array field's elements.
``struct.Struct``s of those slot formats move the Python numbers in and out (C speed, with
struct's own type checks, as pymavlink's ``pack`` has them; numba cannot unbox Python objects
faster). The kernels do the wire work: rounding to float32 (to nearest, as C's cast in struct
does; NaN payloads and -0.0 kept), range checks, byte layout, truncation, header and CRC; on
decode, zero-filling a truncated payload and widening float32 to float (exactly, as struct does).
Most of a call's time is the crossing into the kernel and the boxing of Python numbers, not the
wire work (``benchmarks/hil_codec.py``).

Where pymavlink's ``pack`` raises, the encoder raises the same type: ``struct.error`` for an
integer outside its field's type (or a float given for an integer field), ``OverflowError`` for a
finite float beyond float32's range (inf and nan are packed; struct.error if it was given as an int,
as struct has it), ``IndexError`` for a short array.
Longer arrays are cut to their length, as pymavlink indexes only their first elements.

What falls back to pymavlink: :func:`scan` splits a datagram into frames as pymavlink's robust
parser does and returns each frame's byte range; frames of the four messages with a valid CRC are
decoded here, all others (other message ids, MAVLink 1 frames, signed frames, frames with unknown
incompat flags, frames of the four with a bad CRC) are the caller's to hand to pymavlink
(``mav.parse_buffer(data[start:end])``), which parses them or reports them as bad data.

Units and frames are those of ``common.xml`` (HIL_SENSOR body FRD, ODOMETRY NED/FRD, ...); this
module converts nothing: frame conversion stays in ``link/hil.py``.

With ``NUMBA_DISABLE_JIT=1`` the same kernels run as plain Python on numpy arrays and give the same
bytes (slowly). :func:`warm` compiles the kernels, or loads them from numba's cache, before a
process's first deadline.

In the loop: both ends of the HIL link (``link/hil.py``, ``HilLink``) send and read the four messages with
this codec, and pymavlink only the rest (HEARTBEAT, BATTERY_STATUS). Called once per message from Python it
is 1.3 to 1.8 times as fast as pymavlink at encoding and 2.0 to 2.3 times at decoding
(``python -m benchmarks.hil_codec``, docs/results.md); compiling the kernels on a cold numba cache takes about
5 s, loading them from the cache a fraction of a second (:func:`warm`, :func:`kernels_cached`: each process
does it before it opens its port).
"""

from __future__ import annotations

import inspect
import math
import operator
import re
import struct
import sys
import time
from dataclasses import dataclass
from types import MappingProxyType
from typing import NamedTuple

import numpy as np
from numba import njit
from pymavlink.dialects.v20 import common as mavlink

# --- the MAVLink 2 framing (protocol constants, not message layouts; checked against pymavlink below) ----------
STX = 0xFD
"""MAVLink 2 start byte"""
STX_V1 = 0xFE
"""MAVLink 1 start byte (such frames are left to pymavlink)"""
HEADER_LEN = 10
"""STX .. msgid [bytes]"""
HEADER_LEN_V1 = 6
CRC_LEN = 2
SIGNATURE_LEN = 13
IFLAG_SIGNED = 0x01
MAX_PAYLOAD_LEN = 255
MAX_FRAME_LEN = HEADER_LEN + MAX_PAYLOAD_LEN + CRC_LEN
"""the longest unsigned MAVLink 2 frame [bytes]"""
MIN_FRAME_LEN = HEADER_LEN_V1 + CRC_LEN
"""the shortest frame a parser can take from a datagram (MAVLink 1, empty payload) [bytes]"""
CRC_INIT = 0xFFFF
FALLBACK = -1
""":func:`scan`'s message id for a frame this module does not decode; its bytes are pymavlink's to parse"""

if (STX, STX_V1, HEADER_LEN, HEADER_LEN_V1, SIGNATURE_LEN, IFLAG_SIGNED) != (
        mavlink.PROTOCOL_MARKER_V2, mavlink.PROTOCOL_MARKER_V1, mavlink.HEADER_LEN_V2, mavlink.HEADER_LEN_V1,
        mavlink.MAVLINK_SIGNATURE_BLOCK_LEN, mavlink.MAVLINK_IFLAG_SIGNED):
    raise ImportError("pymavlink's MAVLink 2 framing constants differ from this module's")
if sys.byteorder != "little":
    raise ImportError("hil_codec copies numbers byte by byte as MAVLink's little-endian wire order: little-endian "
                      "hosts only")

# --- layouts ------------------------------------------------------------------------------------------------------
KIND_FLOAT, KIND_SIGNED, KIND_UNSIGNED = 0, 1, 2
"""a field element's kind in a layout row"""
ROW_OFFSET, ROW_SIZE, ROW_KIND, ROW_SLOT, ROW_MIN, ROW_MAX = range(6)
"""columns of a layout row: wire offset in the payload [bytes], size [bytes], kind, slot (index of the 8-byte
slot holding the value), least and greatest integer value of the type (integers narrower than 8 bytes)"""
ROW_COLUMNS = 6

_TYPE_CHARS = MappingProxyType({
    "float": "f", "double": "d", "int8_t": "b", "uint8_t": "B", "uint8_t_mavlink_version": "B", "int16_t": "h",
    "uint16_t": "H", "int32_t": "i", "uint32_t": "I", "int64_t": "q", "uint64_t": "Q"})
"""pymavlink's field type names -> the struct format character of the wire (mavgen's own mapping; a message's
layout is checked against its ``unpacker`` format). ``char`` fields (strings) are not supported."""
_SLOT_CHARS = MappingProxyType({"f": "d", "d": "d", "Q": "Q"})
"""wire format character -> slot format character; every other (integer) one is an int64 slot, "q" """
_STRUCT_TOKEN = re.compile(r"(\d*)([a-zA-Z?])")


def _wire_chars(fmt: str) -> list[str]:
    """A struct format ("<Qfff4f...") as one character per scalar or array element."""
    return [char for count, char in _STRUCT_TOKEN.findall(fmt.lstrip("<")) for _ in range(int(count or 1))]


def _read_only(values) -> np.ndarray:
    """``values`` as a read-only int64 array (a module constant)."""
    a = np.array(values, dtype=np.int64)
    a.flags.writeable = False
    return a


@dataclass(frozen=True)
class MessageLayout:
    """One message on the wire and in the codec's buffers, derived from its pymavlink class (see :func:`layout`).

    ``rows`` (elements, ROW_COLUMNS) int64, read-only, one row per scalar or array element in wire order;
    ``row_names`` names them (``"q[2]"``) for error messages. The slots (``slot_bytes`` long) hold the scalar
    fields first, packed by ``scalar_slots``, whose arguments (constructor order) are ``scalar_fields``; then
    each array field, ``array_slots`` giving (argument index, byte offset in the slots, length, ``struct.Struct``
    of its elements) in constructor order."""

    name: str
    msgid: int
    crc_extra: int
    payload_len: int
    """the full (untruncated) payload [bytes], the size of pymavlink's unpacker"""
    rows: np.ndarray
    row_names: tuple[str, ...]
    scalar_slots: struct.Struct
    scalar_fields: tuple[int, ...]
    array_slots: tuple[tuple[int, int, int, struct.Struct], ...]
    slot_bytes: int
    signature: inspect.Signature
    """pymavlink's constructor's, without ``self``"""
    message_type: type
    """the NamedTuple the decoder returns"""

    def zero_fields(self) -> tuple:
        """All fields zero, in constructor order (arrays as lists), e.g. to warm the kernels."""
        fields = [0] * len(self.signature.parameters)
        for index, _, n, _ in self.array_slots:
            fields[index] = [0] * n
        return tuple(fields)


def _message_type(cls, array_lengths: dict[str, int]) -> type:
    """A NamedTuple with the fields of pymavlink's class ``cls`` (its names, constructor order) and its get_type()."""
    annotations = []
    for name, ftype in zip(cls.fieldnames, cls.fieldtypes):
        scalar = float if _TYPE_CHARS[ftype] in "fd" else int
        annotations.append((name, tuple[scalar, ...] if array_lengths[name] else scalar))
    type_name = "".join(part.capitalize() for part in cls.msgname.split("_"))
    msgname = cls.msgname

    def get_type(self) -> str:
        """pymavlink's name of the message, as its ``get_type()`` gives it."""
        return msgname

    doc = (f"A decoded {msgname} (id {cls.id}): pymavlink's field names in constructor order, values as pymavlink "
           "parses them (floats are the float32 values widened; array fields are tuples); units and frames those "
           "of common.xml.")
    return type(type_name, (NamedTuple(type_name, annotations),),
                {"__slots__": (), "__doc__": doc, "__module__": __name__, "get_type": get_type})


def layout(cls) -> MessageLayout:
    """The layout of the message of pymavlink class ``cls`` (``mavlink.MAVLink_<name>_message``).

    Raises ValueError for a message this codec cannot carry (char fields) or whose attributes disagree with its
    own ``unpacker`` (the format pymavlink packs with)."""
    types = dict(zip(cls.fieldnames, cls.fieldtypes))  # fieldtypes are in constructor order ...
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths))  # ... array_lengths in wire order
    unsupported = sorted(t for t in types.values() if t not in _TYPE_CHARS)
    if unsupported:
        raise ValueError(f"{cls.msgname}: field types {unsupported} not supported")
    signature = inspect.signature(cls.__init__)
    signature = signature.replace(parameters=list(signature.parameters.values())[1:])
    if list(signature.parameters) != list(cls.fieldnames):
        raise ValueError(f"{cls.msgname}: constructor parameters {list(signature.parameters)} are not its fieldnames")

    slot_char = {name: _SLOT_CHARS.get(_TYPE_CHARS[types[name]], "q") for name in cls.fieldnames}
    scalars = [name for name in cls.fieldnames if not lengths[name]]
    first_slot = {name: k for k, name in enumerate(scalars)}
    array_slots, n_slots = [], len(scalars)
    for index, name in enumerate(cls.fieldnames):
        if lengths[name]:
            first_slot[name] = n_slots
            array_slots.append((index, 8 * n_slots, lengths[name], struct.Struct(f"<{lengths[name]}{slot_char[name]}")))
            n_slots += lengths[name]

    rows, row_names, wire_chars, offset = [], [], [], 0
    for name in cls.ordered_fieldnames:
        char, n = _TYPE_CHARS[types[name]], lengths[name]
        size = struct.calcsize("<" + char)
        kind = KIND_FLOAT if char in "fd" else KIND_SIGNED if char.islower() else KIND_UNSIGNED
        lo, hi = (int(np.iinfo(char).min), int(np.iinfo(char).max)) if kind != KIND_FLOAT and size < 8 else (0, 0)
        for k in range(max(n, 1)):
            rows.append((offset, size, kind, first_slot[name] + k, lo, hi))
            row_names.append(f"{name}[{k}]" if n else name)
            wire_chars.append(char)
            offset += size
    if wire_chars != _wire_chars(cls.unpacker.format) or offset != cls.unpacker.size:
        raise ValueError(f"{cls.msgname}: derived wire format {''.join(wire_chars)} ({offset} bytes) is not "
                         f"pymavlink's {cls.unpacker.format} ({cls.unpacker.size} bytes)")
    if not 0 < offset <= MAX_PAYLOAD_LEN:
        raise ValueError(f"{cls.msgname}: payload of {offset} bytes")
    return MessageLayout(cls.msgname, cls.id, cls.crc_extra, offset, _read_only(rows), tuple(row_names),
                         struct.Struct("<" + "".join(slot_char[name] for name in scalars)),
                         tuple(cls.fieldnames.index(name) for name in scalars), tuple(array_slots), 8 * n_slots,
                         signature, _message_type(cls, lengths))


HIL_SENSOR_LAYOUT = layout(mavlink.MAVLink_hil_sensor_message)
ODOMETRY_LAYOUT = layout(mavlink.MAVLink_odometry_message)
HIL_GPS_LAYOUT = layout(mavlink.MAVLink_hil_gps_message)
HIL_ACTUATOR_CONTROLS_LAYOUT = layout(mavlink.MAVLink_hil_actuator_controls_message)
LAYOUTS = MappingProxyType({lay.msgid: lay for lay in (HIL_SENSOR_LAYOUT, ODOMETRY_LAYOUT, HIL_GPS_LAYOUT,
                                                        HIL_ACTUATOR_CONTROLS_LAYOUT)})
"""message id -> layout, for the four messages"""

HilSensor = HIL_SENSOR_LAYOUT.message_type
Odometry = ODOMETRY_LAYOUT.message_type
HilGps = HIL_GPS_LAYOUT.message_type
HilActuatorControls = HIL_ACTUATOR_CONTROLS_LAYOUT.message_type


_SCAN_MSGIDS = _read_only([lay.msgid for lay in LAYOUTS.values()])
_SCAN_CRC_EXTRAS = _read_only([lay.crc_extra for lay in LAYOUTS.values()])
_SLOT_BYTES = max(lay.slot_bytes for lay in LAYOUTS.values())


# --- kernels ------------------------------------------------------------------------------------------------------
@njit(cache=True)
def _crc_add(crc, byte):
    """CRC-16/MCRF4XX (X.25, pymavlink's ``x25crc``) ``crc`` with one more ``byte`` (0..255)."""
    tmp = (byte ^ crc) & 0xFF
    tmp = (tmp ^ (tmp << 4)) & 0xFF
    return ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF


@njit(cache=True)
def _frame_crc(buf, start, stop, crc_extra):
    """The CRC of ``buf[start:stop]`` (a frame's bytes after STX, up to its CRC) and the message's crc_extra."""
    crc = CRC_INIT
    for i in range(start, stop):
        crc = _crc_add(crc, np.int64(buf[i]))
    return _crc_add(crc, crc_extra)


@njit(cache=True)
def _pack_frame(frame, rows, slots, payload_len, msgid, crc_extra, seq, system_id, component_id):
    """Write the frame of the values in ``slots`` (uint8, 8-byte slots, see the module docstring) laid out by
    ``rows`` into ``frame`` (uint8, at least MAX_FRAME_LEN).

    Returns the frame's length [bytes]; 0 if seq, system_id or component_id is not 0..255; -(r + 1) if the
    value of row r does not fit its type (an integer out of range, a finite float beyond float32)."""
    for byte in (seq, system_id, component_id):
        if byte < 0 or byte > 255:
            return 0
    as_float = slots.view(np.float64)
    as_int = slots.view(np.int64)
    scratch = np.zeros(4, np.uint8)
    as_float32 = scratch.view(np.float32)
    for r in range(rows.shape[0]):
        size, kind, slot = rows[r, ROW_SIZE], rows[r, ROW_KIND], rows[r, ROW_SLOT]
        out = HEADER_LEN + rows[r, ROW_OFFSET]
        if kind == KIND_FLOAT and size == 4:
            x = as_float[slot]
            as_float32[0] = x  # round to nearest float32, as C's (float) cast in struct's pack
            if math.isinf(as_float32[0]) and not math.isinf(x):
                return -(r + 1)
            frame[out:out + 4] = scratch
        else:  # a double or an integer: the low bytes of its slot, little endian (two's complement)
            if kind != KIND_FLOAT and size < 8 and not rows[r, ROW_MIN] <= as_int[slot] <= rows[r, ROW_MAX]:
                return -(r + 1)
            frame[out:out + size] = slots[8 * slot:8 * slot + size]
    n = payload_len
    while n > 1 and frame[HEADER_LEN + n - 1] == 0:
        n -= 1
    frame[0] = STX
    frame[1] = n
    frame[2] = 0
    frame[3] = 0
    frame[4] = seq
    frame[5] = system_id
    frame[6] = component_id
    frame[7] = msgid & 0xFF
    frame[8] = (msgid >> 8) & 0xFF
    frame[9] = (msgid >> 16) & 0xFF
    end = HEADER_LEN + n
    crc = _frame_crc(frame, 1, end, crc_extra)
    frame[end] = crc & 0xFF
    frame[end + 1] = crc >> 8
    return end + CRC_LEN


@njit(cache=True)
def _scan(data, msgids, crc_extras, found):
    """The number of complete frames in ``data`` (bytes), their (message id or FALLBACK, start, end) written to
    the rows of ``found`` ((len(data) // MIN_FRAME_LEN + 1, 3) int64, enough for the shortest frames).

    Split as pymavlink's robust parser splits: bytes other than a start byte (0xFD, 0xFE) are skipped; a frame
    takes the length its header gives (with the signature if its incompat flags say signed), whatever its CRC;
    a frame that the end of ``data`` cuts off, and what follows it, are dropped. An unsigned MAVLink 2 frame
    (incompat flags 0) gives its message id, after a check of its CRC if the id is in ``msgids`` (the CRC extra
    is the same entry of ``crc_extras``); every other frame, and one of ``msgids`` with a bad CRC, FALLBACK."""
    n = len(data)
    count = 0
    i = 0
    while i < n:
        stx = np.int64(data[i])
        if stx != STX and stx != STX_V1:
            i += 1
            continue
        if i + 3 > n:
            break
        payload_len = np.int64(data[i + 1])
        flags = np.int64(data[i + 2])
        if stx == STX:
            end = i + HEADER_LEN + payload_len + CRC_LEN + (SIGNATURE_LEN if flags & IFLAG_SIGNED else 0)
        else:
            end = i + HEADER_LEN_V1 + payload_len + CRC_LEN
        if end > n:
            break
        msgid = FALLBACK
        if stx == STX and flags == 0:
            msgid = np.int64(data[i + 7]) | (np.int64(data[i + 8]) << 8) | (np.int64(data[i + 9]) << 16)
            for k in range(len(msgids)):
                if msgids[k] == msgid:
                    crc = np.int64(data[end - 2]) | (np.int64(data[end - 1]) << 8)
                    if crc != _frame_crc(data, i + 1, end - CRC_LEN, crc_extras[k]):
                        msgid = FALLBACK
        found[count, 0] = msgid
        found[count, 1] = i
        found[count, 2] = end
        count += 1
        i = end
    return count


@njit(cache=True)
def _unpack_frame(data, start, msgid, rows, slots):
    """Read the fields of the frame at ``data[start:]`` (bytes) laid out by ``rows`` into ``slots`` (uint8,
    8-byte slots); a truncated payload reads as zero-filled to its full length, a longer one's extra bytes
    are ignored (as pymavlink does). The CRC is not checked here (:func:`scan` does).

    Returns 0, or the index of the reason in ``_UNPACK_ERRORS``."""
    if start < 0 or start + HEADER_LEN + CRC_LEN > len(data):
        return 1
    if np.int64(data[start]) != STX or np.int64(data[start + 2]) != 0:
        return 2
    if np.int64(data[start + 7]) | (np.int64(data[start + 8]) << 8) | (np.int64(data[start + 9]) << 16) != msgid:
        return 3
    payload_len = np.int64(data[start + 1])
    if start + HEADER_LEN + payload_len + CRC_LEN > len(data):
        return 1
    scratch = np.zeros(8, np.uint8)
    as_float32 = scratch.view(np.float32)
    as_float = slots.view(np.float64)
    payload = start + HEADER_LEN
    for r in range(rows.shape[0]):
        offset, size, kind, slot = rows[r, ROW_OFFSET], rows[r, ROW_SIZE], rows[r, ROW_KIND], rows[r, ROW_SLOT]
        scratch[:] = 0
        for b in range(min(size, max(payload_len - offset, 0))):
            scratch[b] = data[payload + offset + b]
        if kind == KIND_SIGNED and size < 8 and scratch[size - 1] >= 0x80:
            scratch[size:] = 0xFF  # sign extension to the int64 slot
        if kind == KIND_FLOAT and size == 4:
            as_float[slot] = as_float32[0]  # exact
        else:
            slots[8 * slot:8 * slot + 8] = scratch
    return 0


_UNPACK_ERRORS = ("", "the frame is not complete", "not an unsigned MAVLink 2 frame", "another message id")


# --- encoding -----------------------------------------------------------------------------------------------------
def _getter(indices: tuple[int, ...]):
    """fields -> the tuple of ``fields[i] for i in indices`` (operator.itemgetter, also for 0 or 1 index)."""
    if len(indices) > 1:
        return operator.itemgetter(*indices)
    return lambda fields: tuple(fields[i] for i in indices)


def _pack_slots(lay: MessageLayout, take_scalars, fields: tuple, slots: np.ndarray) -> None:
    """Put ``fields`` (constructor order) into ``slots``; raises as pymavlink's pack for non-numbers or an array
    shorter than its field (a longer one is cut, as pymavlink indexes only its first elements)."""
    lay.scalar_slots.pack_into(slots, 0, *(take_scalars(fields) if lay.array_slots else fields))
    for index, offset, n, elements in lay.array_slots:
        values = fields[index]
        if type(values) is np.ndarray:
            values = values.tolist()  # Python numbers: much faster to unpack than numpy scalars
        if len(values) != n:
            if len(values) < n:
                name = list(lay.signature.parameters)[index]
                raise IndexError(f"{lay.name}.{name} has {len(values)} elements, needs {n}")
            values = values[:n]
        elements.pack_into(slots, offset, *values)


def _argument(lay: MessageLayout, fields: tuple, slot: int):
    """The argument in ``fields`` whose value is in ``slot``."""
    if slot < len(lay.scalar_fields):
        return fields[lay.scalar_fields[slot]]
    for index, offset, n, _ in lay.array_slots:
        if 0 <= slot - offset // 8 < n:
            return fields[index][slot - offset // 8]
    raise IndexError(slot)


def _pack_error(lay: MessageLayout, status: int, fields: tuple, encoder: HilEncoder) -> Exception:
    """The exception pymavlink's pack raises where :func:`_pack_frame` returned ``status`` <= 0 for ``fields``."""
    if status == 0:
        return struct.error(f"seq {encoder.seq!r}, system id and component id must be 0..255 (ubyte)")
    row = lay.rows[-status - 1]
    value = _argument(lay, fields, int(row[ROW_SLOT]))
    name = f"{lay.name}.{lay.row_names[-status - 1]} = {value!r}"
    if row[ROW_KIND] != KIND_FLOAT:
        return struct.error(f"{name}: outside {row[ROW_MIN]}..{row[ROW_MAX]}")
    if isinstance(value, int):  # struct says so for an int beyond float32, OverflowError for a float
        return struct.error(f"{name}: int too large to convert")
    return OverflowError(f"{name}: float too large to pack with f format")


def _encoder_method(lay: MessageLayout):
    """HilEncoder's method for the message of ``lay``: the arguments of pymavlink's constructor, frame bytes back."""
    params = tuple(lay.signature.parameters.values())
    n_params = len(params)
    n_required = sum(p.default is inspect.Parameter.empty for p in params)
    defaults = tuple(p.default for p in params[n_required:])
    take_scalars = _getter(lay.scalar_fields)

    def encode(self, *fields, **by_name) -> bytes:
        if by_name or not n_required <= len(fields) <= n_params:
            bound = lay.signature.bind(*fields, **by_name)
            bound.apply_defaults()
            fields = bound.args
        elif len(fields) < n_params:
            fields += defaults[len(fields) - n_required:]
        _pack_slots(lay, take_scalars, fields, self._slots)
        n = _pack_frame(self._frame, lay.rows, self._slots, lay.payload_len, lay.msgid, lay.crc_extra, self.seq,
                        self.system_id, self.component_id)
        if n <= 0:
            raise _pack_error(lay, n, fields, self)
        self.seq = (self.seq + 1) % 256
        return self._frame[:n].tobytes()

    encode.__name__ = lay.name.lower()
    encode.__qualname__ = f"HilEncoder.{encode.__name__}"
    encode.__signature__ = inspect.Signature(
        [inspect.Parameter("self", inspect.Parameter.POSITIONAL_OR_KEYWORD), *params], return_annotation=bytes)
    encode.__doc__ = (
        f"The {lay.name} frame (id {lay.msgid}) of these fields, as ``hil.encode`` packs pymavlink's "
        f"``MAVLink_{lay.name.lower()}_message(...)`` of the same arguments; the next seq.\n\n"
        f"Fields (constructor order, common.xml's units): {_units(lay)}.")
    return encode


def _units(lay: MessageLayout) -> str:
    """The fields of ``lay`` with pymavlink's units, "time_usec [us], xacc [m/s/s], ..." (for docstrings)."""
    cls = mavlink.mavlink_map[lay.msgid]
    return ", ".join(f"{name} [{cls.fieldunits_by_name[name]}]" if name in cls.fieldunits_by_name else name
                     for name in cls.fieldnames)


class HilEncoder:
    """MAVLink 2 frames of the four HIL messages from one sender, byte for byte pymavlink's.

    ``encoder.hil_sensor(...)`` equals ``hil.encode(mav, mavlink.MAVLink_hil_sensor_message(...))`` for a
    ``mav = hil.new_link(system_id, component_id)`` whose ``seq`` is the encoder's: each method takes the
    arguments of pymavlink's constructor of its message (arrays as sequences or numpy arrays), returns the frame
    and counts ``seq`` on (mod 256). Invalid values raise as pymavlink's ``pack`` does (module docstring),
    and leave ``seq`` where it was.

    Attributes: ``system_id``, ``component_id`` (0..255), ``seq`` (int 0..255, the next frame's). An encoder
    writes its frames into buffers of its own: one encoder per sender and thread."""

    def __init__(self, system_id: int, component_id: int):
        for name, value in (("system_id", system_id), ("component_id", component_id)):
            if not 0 <= operator.index(value) <= 255:
                raise ValueError(f"{name} must be 0..255, got {value!r}")
        self.system_id, self.component_id = int(system_id), int(component_id)
        self.seq = 0
        self._frame = np.zeros(MAX_FRAME_LEN, np.uint8)
        self._slots = np.zeros(_SLOT_BYTES, np.uint8)

    hil_sensor = _encoder_method(HIL_SENSOR_LAYOUT)
    odometry = _encoder_method(ODOMETRY_LAYOUT)
    hil_gps = _encoder_method(HIL_GPS_LAYOUT)
    hil_actuator_controls = _encoder_method(HIL_ACTUATOR_CONTROLS_LAYOUT)


# --- decoding -----------------------------------------------------------------------------------------------------
def scan(data: bytes) -> list[tuple[int, int, int]]:
    """The frames in the datagram ``data``: (msgid, start, end) each, in order, ``data[start:end]`` the frame.

    ``msgid`` is the message id of an unsigned MAVLink 2 frame. For HIL_SENSOR, ODOMETRY, HIL_GPS and
    HIL_ACTUATOR_CONTROLS (the keys of :data:`DECODERS`) it is given only with a valid CRC, and
    ``DECODERS[msgid](data, start)`` decodes the frame. Any other id (CRC not checked here) and FALLBACK (-1)
    mean "not ours": hand ``data[start:end]`` to pymavlink (``mav.parse_buffer``). FALLBACK is given for a
    MAVLink 1 frame (0xFE), a signed MAVLink 2 frame (incompat flag 0x01; this module checks no signatures),
    one with other incompat flags, and one of the four messages with a bad CRC, which pymavlink then reports
    as bad data.

    The split is that of pymavlink's robust parser: garbage bytes before a start byte (0xFD or 0xFE) are
    skipped (and not listed); a frame takes the length its header claims, valid or not, so a corrupted frame
    is listed (as FALLBACK or its id) with its claimed length and scanning goes on after it; a frame that the
    end of the datagram cuts off is dropped with whatever follows its start (a datagram does not continue)."""
    if type(data) is not bytes:
        data = bytes(data)
    found = np.empty((len(data) // MIN_FRAME_LEN + 1, 3), np.int64)
    count = _scan(data, _SCAN_MSGIDS, _SCAN_CRC_EXTRAS, found)
    return list(map(tuple, found[:count].tolist()))


def _decoder(lay: MessageLayout):
    """The decode function of the message of ``lay``: (data, start) -> its NamedTuple."""
    make = lay.message_type._make

    def decode(data: bytes, start: int):
        if type(data) is not bytes:
            data = bytes(data)
        slots = np.empty(lay.slot_bytes, np.uint8)
        status = _unpack_frame(data, start, lay.msgid, lay.rows, slots)
        if status:
            raise ValueError(f"no {lay.name} frame at byte {start}: {_UNPACK_ERRORS[status]}")
        values = lay.scalar_slots.unpack_from(slots)
        if lay.array_slots:
            values = list(values)
            for index, offset, _, elements in lay.array_slots:  # constructor order: each goes to its final place
                values.insert(index, elements.unpack_from(slots, offset))
        return make(values)

    decode.__name__ = decode.__qualname__ = f"decode_{lay.name.lower()}"
    decode.__doc__ = (
        f"The {lay.name} frame at ``data[start:]`` (as :func:`scan` gives it: the CRC is not checked again) as a "
        f":class:`{lay.message_type.__name__}`: pymavlink's field names and values (array fields as tuples), units "
        f"those of common.xml; a truncated payload reads zero-filled.\n\n"
        f"Raises ValueError if no complete unsigned MAVLink 2 {lay.name} frame starts at ``start``.")
    return decode


decode_hil_sensor = _decoder(HIL_SENSOR_LAYOUT)
decode_odometry = _decoder(ODOMETRY_LAYOUT)
decode_hil_gps = _decoder(HIL_GPS_LAYOUT)
decode_hil_actuator_controls = _decoder(HIL_ACTUATOR_CONTROLS_LAYOUT)
DECODERS = MappingProxyType({
    HIL_SENSOR_LAYOUT.msgid: decode_hil_sensor, ODOMETRY_LAYOUT.msgid: decode_odometry,
    HIL_GPS_LAYOUT.msgid: decode_hil_gps, HIL_ACTUATOR_CONTROLS_LAYOUT.msgid: decode_hil_actuator_controls})
"""message id -> decode function (data, start), for the ids :func:`scan` decodes here"""


def kernels_cached() -> bool | None:
    """Whether numba's on-disk cache holds this file's machine code for this source and CPU (then :func:`warm`
    loads it in well under a second). One kernel stands for all (the cache of a source file is invalidated as a
    whole); None when this numba cannot tell (the check reads the dispatcher's cache, not public API)."""
    try:
        from numba import typeof

        encoder, lay = HilEncoder(0, 0), HIL_SENSOR_LAYOUT
        args = (encoder._frame, lay.rows, encoder._slots, lay.payload_len, lay.msgid, lay.crc_extra, 0, 0, 0)
        return _pack_frame._cache.load_overload(tuple(typeof(a) for a in args), _pack_frame.targetctx) is not None
    except Exception:  # noqa: BLE001 - any change of numba's internals means "cannot tell"
        return None


def warm() -> float:
    """Compile every kernel, or load it from numba's cache, by encoding, scanning and decoding each message once
    (all fields zero) with the argument types of real use; the seconds it took."""
    t0 = time.perf_counter()
    encoder = HilEncoder(0, 0)
    methods = {lay.msgid: getattr(encoder, lay.name.lower()) for lay in LAYOUTS.values()}
    data = b"".join(methods[msgid](*lay.zero_fields()) for msgid, lay in LAYOUTS.items())
    for msgid, start, _ in scan(data):
        DECODERS[msgid](data, start)
    return time.perf_counter() - t0
