"""The ground-station end of the MAVLink parameter microservice: list, read and set, blocking.

:class:`ParamClient` talks to one vehicle over a pymavlink connection, of which it uses only
``conn.mav.send(msg)`` and ``conn.recv_match(type=[...], blocking=True, timeout=...)``; the
messages it builds are MAVLink 2 ones (``ground_station.mission_client.mavlink2_connection``
opens a fitting connection). Only messages from the target system and component count.

Protocol (https://mavlink.io/en/services/parameter.html), values bytewise (the vehicle's
MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE, PX4's: an integer's bytes travel in the float
field, ``flightstack.link.parameter_table.int_to_wire``):

* :meth:`ParamClient.list`: PARAM_REQUEST_LIST, then every PARAM_VALUE is collected by its
  ``param_index``. When ``timeout_s`` passes without a new one, each missing index is requested
  by PARAM_REQUEST_READ with that index (the whole list again if nothing arrived at all); after
  ``retries`` such rounds without progress the call raises :class:`ParamError` (TIMEOUT), naming
  how many are missing. A ``param_count`` that changes midway raises PROTOCOL.
* :meth:`ParamClient.get`: PARAM_REQUEST_READ by name (``param_index`` -1), re-sent after each
  ``timeout_s`` without the PARAM_VALUE, up to ``retries`` times.
* :meth:`ParamClient.set`: PARAM_SET, re-sent likewise until a PARAM_VALUE of that name
  arrives; it carries the value now in effect. If that is not the value asked for (decoded,
  a REAL32 as its float32: the wire's precision) the vehicle refused it: :class:`ParamError` (REFUSED) with
  the vehicle's STATUSTEXT (waiting up to ``TEXT_GRACE_S`` for it if the PARAM_VALUE came
  first).

Choices where the spec is silent: a vehicle that does not know a name answers with a
STATUSTEXT only (PX4 does); a warning STATUSTEXT naming the parameter (as a whole word) that
is not followed by its PARAM_VALUE within ``TEXT_GRACE_S`` ends a get or a set at once with
UNKNOWN instead of waiting through every retry. ``set`` sends the parameter's type from the
last list or get (a get first if it has none). A REAL32 value received is returned as the
shortest decimal that rounds to its float32 (0.1, not 0.10000000149).
"""

from __future__ import annotations

import enum
import re
import struct
import time
from collections.abc import Callable

from pymavlink.dialects.v20 import common as mavlink

from flightstack.link.parameter_table import PARAM_ID_CHARS, float32_value
from flightstack.link.parameters import param_id
from ground_station.link_io import VehicleClient

Progress = Callable[[int, int], None]
"""progress callback: (parameters received, total)"""

TEXT_GRACE_S = 0.25
"""longest wait [s] for the STATUSTEXT explaining a refusal, or for the PARAM_VALUE after a STATUSTEXT"""

_REAL_TYPES = (mavlink.MAV_PARAM_TYPE_REAL32, mavlink.MAV_PARAM_TYPE_REAL64)


class ParamFailure(enum.Enum):
    """How a parameter call failed."""

    REFUSED = "refused"
    """the vehicle kept another value than the one asked for"""
    UNKNOWN = "unknown"
    """the vehicle has no parameter of that name"""
    TIMEOUT = "timeout"
    """no answer after every retry"""
    PROTOCOL = "protocol"
    """the vehicle broke the protocol"""


class ParamError(Exception):
    """A parameter call that failed: :attr:`failure` says how, the message why, in words."""

    def __init__(self, failure: ParamFailure, message: str, *, name: str | None = None,
                 requested: float | None = None, value: float | None = None, statustext: str | None = None):
        super().__init__(message)
        self.failure = failure
        self.message = message
        self.name = name
        """the parameter (None for a list)"""
        self.requested = requested
        """the value asked for (a set)"""
        self.value = value
        """the value in effect the vehicle reported (a refused set), else None"""
        self.statustext = statustext
        """the vehicle's STATUSTEXT about it, None if none arrived"""


_INT_FORMATS = {mavlink.MAV_PARAM_TYPE_UINT8: "<B", mavlink.MAV_PARAM_TYPE_INT8: "<b",
                mavlink.MAV_PARAM_TYPE_UINT16: "<H", mavlink.MAV_PARAM_TYPE_INT16: "<h",
                mavlink.MAV_PARAM_TYPE_UINT32: "<I", mavlink.MAV_PARAM_TYPE_INT32: "<i"}
"""how an integer type's value sits in the first bytes of the float field (bytewise encoding)"""


def decode_value(param_value: float, param_type: int) -> int | float:
    """The value a bytewise ``param_value`` carries: the integer of its first bytes for the integer types, the
    float for REAL32/REAL64 (the shortest decimal of the float32)."""
    if param_type in _REAL_TYPES or param_type not in _INT_FORMATS:
        return float32_value(float(param_value))
    fmt = _INT_FORMATS[param_type]
    return struct.unpack(fmt, struct.pack("<f", float(param_value))[:struct.calcsize(fmt)])[0]


def encode_value(value: float, param_type: int) -> float:
    """``param_value`` of ``value`` bytewise (an integer type's bytes in the float field, zero-padded)."""
    if param_type in _REAL_TYPES or param_type not in _INT_FORMATS:
        return float(value)
    if float(value) != int(value):
        raise ValueError(f"{value} is not a whole number, and the parameter is an integer")
    packed = struct.pack(_INT_FORMATS[param_type], int(value)).ljust(4, b"\0")
    return struct.unpack("<f", packed)[0]


class ParamClient(VehicleClient):
    """Parameter calls to the vehicle ``target_system``/``target_component`` over ``conn``.

    ``timeout_s`` [s] is the wait for an answer before a request is repeated, ``retries`` the
    number of repeats; ``clock`` gives seconds for the deadlines (monotonic).
    """

    RECEIVED = ("PARAM_VALUE", "STATUSTEXT")

    def __init__(self, conn, target_system: int = 1, target_component: int = 1, timeout_s: float = 1.0,
                 retries: int = 3, *, clock: Callable[[], float] = time.monotonic):
        super().__init__(conn, target_system, target_component, timeout_s, retries, clock=clock)
        self.types: dict[str, int] = {}
        """the MAV_PARAM_TYPE of each parameter seen (from list, get and set)"""

    # --- the calls --------------------------------------------------------------------------------------------------

    def list(self, progress: Progress | None = None) -> dict[str, tuple[int | float, int]]:
        """Every parameter of the vehicle: name -> (value, MAV_PARAM_TYPE), in index order. Raises ParamError."""
        self._forget_texts()
        got: dict[int, tuple[str, int | float, int]] = {}
        count: int | None = None
        self._send(mavlink.MAVLink_param_request_list_message(self.target_system, self.target_component))
        rounds = 0
        deadline_s = self._clock() + self.timeout_s
        while count is None or len(got) < count:
            msg = self._recv(deadline_s)
            if msg is None:
                if rounds >= self.retries:
                    what = "no parameter" if count is None else f"{count - len(got)} of {count} parameters missing"
                    raise ParamError(ParamFailure.TIMEOUT,
                                     f"No answer from vehicle {self._who} to the parameter list: {what} after "
                                     f"{rounds + 1} waits of {self.timeout_s:g} s.")
                rounds += 1
                if count is None:
                    self._send(mavlink.MAVLink_param_request_list_message(self.target_system, self.target_component))
                else:
                    for i in range(count):
                        if i not in got:
                            self._send(self._read_message("", i))
                deadline_s = self._clock() + self.timeout_s
                continue
            if msg.get_type() != "PARAM_VALUE" or msg.param_index >= msg.param_count:
                continue  # a text, or a value outside the list (param_index 65535)
            if count is None:
                count = int(msg.param_count)
            elif msg.param_count != count:
                raise ParamError(ParamFailure.PROTOCOL,
                                 f"Vehicle {self._who} announced {count} parameters, then {msg.param_count}.")
            if msg.param_index not in got:
                name = self._remember(msg)
                got[int(msg.param_index)] = (name, decode_value(msg.param_value, msg.param_type), msg.param_type)
                rounds = 0
                deadline_s = self._clock() + self.timeout_s
                if progress is not None:
                    progress(len(got), count)
        return {name: (value, kind) for name, value, kind in (got[i] for i in range(count))}

    def get(self, name: str) -> int | float:
        """The value in effect of ``name``. Raises ParamError (UNKNOWN, TIMEOUT)."""
        msg = self._await_value(name, self._read_message(name, -1), "read")
        return decode_value(msg.param_value, msg.param_type)

    def set(self, name: str, value: float, param_type: int | None = None) -> int | float:
        """Set ``name`` to ``value``; the value in effect, which is ``value``. Raises ParamError (REFUSED with the
        vehicle's reason, UNKNOWN, TIMEOUT).

        ``param_type`` (a MAV_PARAM_TYPE) defaults to the type last seen for ``name``, read first if none was.
        """
        _check_name(name)
        if param_type is None:
            if name not in self.types:
                self.get(name)
            param_type = self.types[name]
        try:
            wire = encode_value(value, param_type)
        except (ValueError, struct.error) as exc:
            raise ParamError(ParamFailure.REFUSED, f"{name}: {exc}", name=name, requested=value) from None
        request = mavlink.MAVLink_param_set_message(self.target_system, self.target_component, name.encode("ascii"),
                                                    wire, param_type)
        msg = self._await_value(name, request, "set")
        in_effect = decode_value(msg.param_value, msg.param_type)
        if in_effect == decode_value(wire, param_type):
            return in_effect
        text = self._text_about(name) or self._wait_text(name)
        message = f"Vehicle {self._who} kept {name} at {in_effect} (asked for {value})"
        raise ParamError(ParamFailure.REFUSED, f"{message}: {text}" if text else f"{message}.", name=name,
                         requested=value, value=in_effect, statustext=text)

    # --- machinery --------------------------------------------------------------------------------------------------

    def _read_message(self, name: str, index: int):
        return mavlink.MAVLink_param_request_read_message(self.target_system, self.target_component,
                                                          name.encode("ascii"), index)

    def _remember(self, msg) -> str:
        name = param_id(msg.param_id)
        self.types[name] = int(msg.param_type)
        return name

    def _text_about(self, name: str) -> str | None:
        """The latest warning text from the vehicle if it names ``name`` (as a whole word), else None."""
        text = self._texts.latest()
        if text is not None and re.search(rf"(?<![A-Z0-9_]){re.escape(name)}(?![A-Z0-9_])", text):
            return text
        return None

    def _wait_text(self, name: str) -> str | None:
        return self._wait_for_text(self._clock() + min(self.timeout_s, TEXT_GRACE_S), lambda: self._text_about(name))

    def _await_value(self, name: str, request, operation: str):
        """Send ``request`` until the PARAM_VALUE of ``name`` arrives (re-sent after each timeout, ``retries`` times);
        a text naming ``name`` without that PARAM_VALUE within TEXT_GRACE_S raises UNKNOWN."""
        _check_name(name)
        self._forget_texts()
        self._send(request)
        tries = 1
        deadline_s = self._clock() + self.timeout_s
        text_deadline_s: float | None = None
        while True:
            wait_until = deadline_s if text_deadline_s is None else min(deadline_s, text_deadline_s)
            msg = self._recv(wait_until)
            if msg is None:
                if text_deadline_s is not None and self._clock() >= text_deadline_s:
                    text = self._text_about(name)
                    raise ParamError(ParamFailure.UNKNOWN,
                                     f"Vehicle {self._who} did not {operation} {name}: {text}", name=name,
                                     statustext=text)
                if tries > self.retries:
                    raise ParamError(ParamFailure.TIMEOUT,
                                     f"No answer from vehicle {self._who} to the parameter {operation} of {name}: "
                                     f"waited {tries} times {self.timeout_s:g} s.", name=name)
                self._send(request)
                tries += 1
                deadline_s = self._clock() + self.timeout_s
                continue
            if msg.get_type() == "STATUSTEXT":
                if text_deadline_s is None and self._text_about(name) is not None:
                    text_deadline_s = self._clock() + min(self.timeout_s, TEXT_GRACE_S)
                continue
            if param_id(msg.param_id) == name:
                self._remember(msg)
                return msg


def _check_name(name: str) -> None:
    if not isinstance(name, str) or not name or len(name) > PARAM_ID_CHARS or not name.isascii():
        raise ValueError(f"a parameter name is 1..{PARAM_ID_CHARS} ASCII characters, got {name!r}")
