"""The ground-station end of the MAVLink mission microservice: blocking upload, download, clear and set-current.

:class:`MissionClient` drives one transaction at a time over a pymavlink connection, of which it
uses only ``conn.mav.send(msg)``, ``conn.recv_match(type=[...], blocking=True, timeout=...)`` and
(when present) ``conn.mav.srcSystem``/``srcComponent`` to skip messages addressed to others. The
messages it builds are MAVLink 2 ones (``pymavlink.dialects.v20.common``), so ``conn.mav`` must be
a MAVLink 2 encoder: :func:`mavlink2_connection` opens a mavutil connection that is one without
touching mavutil's process-wide dialect switch.

Protocol (https://mavlink.io/en/services/mission.html): the side waiting for an answer re-sends
its last message after ``timeout_s`` without one (1.5 s by the spec; ``item_timeout_s``, 250 ms,
when it waits for a mission item in a download), up to ``retries`` times (5), then the call
raises :class:`MissionError` with :attr:`MissionResult.TIMEOUT`. Only messages from the target
vehicle count, and a message that is not the awaited one (a duplicate, a stream message) neither
answers nor restarts the timeout; an item out of sequence in a download (not the requested one,
nor a repeat of the one before) makes the client request the awaited one again at once, which
counts as a retry ("the expected item should be re-requested by the GCS"). In an upload every item
request is answered with the requested item (the vehicle re-requests an item that was lost), the
deprecated MISSION_REQUEST with MISSION_ITEM_INT too. A download ends with the client's
MISSION_ACK. A refusal (an error MISSION_ACK) raises :class:`MissionError` with the
MAV_MISSION_RESULT and, when the vehicle sent one, the text of its STATUSTEXT (chunks joined).

Choices where the spec is silent: an ACCEPTED ACK in an upload counts only once the last item
has been sent (an earlier one is stale, say the vehicle repeating the ACK of a previous upload);
a download whose MISSION_COUNT changes midway raises :attr:`MissionResult.PROTOCOL_ERROR`; a
MISSION_SET_CURRENT is done when MISSION_CURRENT shows the new seq, and refused when the vehicle
sent a warning STATUSTEXT and MISSION_CURRENT shows another seq.
"""

from __future__ import annotations

import enum
import time
from collections.abc import Callable, Iterable

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from flightstack.mission.items import MissionItem
from flightstack.mission.protocol import ITEM_TIMEOUT_S, RETRIES, TIMEOUT_S
from ground_station.link_io import VehicleClient

Progress = Callable[[int, int], None]
"""progress callback: (items done, total)"""

TEXT_GRACE_S = 0.25
"""longest wait [s] for the STATUSTEXT of a refusal whose MISSION_ACK came first"""

_MISSION = mavlink.MAV_MISSION_TYPE_MISSION


class MissionResult(enum.IntEnum):
    """How a mission call ended: a MAV_MISSION_RESULT code of the vehicle's MISSION_ACK, or a failure of the link."""

    ACCEPTED = mavlink.MAV_MISSION_ACCEPTED
    ERROR = mavlink.MAV_MISSION_ERROR
    UNSUPPORTED_FRAME = mavlink.MAV_MISSION_UNSUPPORTED_FRAME
    UNSUPPORTED = mavlink.MAV_MISSION_UNSUPPORTED
    NO_SPACE = mavlink.MAV_MISSION_NO_SPACE
    INVALID = mavlink.MAV_MISSION_INVALID
    INVALID_PARAM1 = mavlink.MAV_MISSION_INVALID_PARAM1
    INVALID_PARAM2 = mavlink.MAV_MISSION_INVALID_PARAM2
    INVALID_PARAM3 = mavlink.MAV_MISSION_INVALID_PARAM3
    INVALID_PARAM4 = mavlink.MAV_MISSION_INVALID_PARAM4
    INVALID_PARAM5_X = mavlink.MAV_MISSION_INVALID_PARAM5_X
    INVALID_PARAM6_Y = mavlink.MAV_MISSION_INVALID_PARAM6_Y
    INVALID_PARAM7 = mavlink.MAV_MISSION_INVALID_PARAM7
    INVALID_SEQUENCE = mavlink.MAV_MISSION_INVALID_SEQUENCE
    DENIED = mavlink.MAV_MISSION_DENIED
    OPERATION_CANCELLED = mavlink.MAV_MISSION_OPERATION_CANCELLED
    TIMEOUT = 256
    """no answer after every retry"""
    PROTOCOL_ERROR = 257
    """the vehicle broke the protocol"""

    @classmethod
    def from_ack(cls, code: int) -> MissionResult:
        """The member for a MISSION_ACK ``type``; ERROR for a code this dialect does not know."""
        try:
            return cls(code)
        except ValueError:
            return cls.ERROR


class MissionError(Exception):
    """A mission call that failed: :attr:`result` says how, the message says why in words."""

    def __init__(self, result: MissionResult, message: str, statustext: str | None = None):
        super().__init__(message)
        self.result = result
        """how the call ended (a refusal's MAV_MISSION_RESULT, TIMEOUT or PROTOCOL_ERROR)"""
        self.message = message
        """what went wrong, with the vehicle's STATUSTEXT when it sent one"""
        self.statustext = statustext
        """the vehicle's STATUSTEXT about the refusal, None if none arrived"""


def mavlink2_connection(device: str, source_system: int = 255,
                        source_component: int = mavlink.MAV_COMP_ID_MISSIONPLANNER, **kwargs):
    """``mavutil.mavlink_connection(device, ...)`` speaking MAVLink 2 (common dialect) from the start.

    mavutil starts in MAVLink 1 unless the process environment says otherwise, and switches the
    whole process when it first sees a MAVLink 2 packet; this gives the one connection a MAVLink 2
    encoder and parser instead (``device`` as mavutil takes it, e.g. ``udpout:127.0.0.1:14550``).
    """
    conn = mavutil.mavlink_connection(device, source_system=source_system, source_component=source_component, **kwargs)
    conn.mav = mavlink.MAVLink(conn, srcSystem=source_system, srcComponent=source_component)
    conn.mav.robust_parsing = True
    conn.WIRE_PROTOCOL_VERSION = "2.0"
    conn.first_byte = False  # no automatic protocol switch
    return conn


_DONE = object()
_AGAIN = object()
"""a step's answer: re-send the last message now, as after a timeout"""


class MissionClient(VehicleClient):
    """Mission transactions with the vehicle ``target_system``/``target_component`` over ``conn``.

    ``timeout_s`` [s], ``item_timeout_s`` [s] (the wait for a requested item) and ``retries`` as in the spec
    (1.5 s, 0.25 s, 5); ``clock`` gives seconds for the deadlines (monotonic).
    """

    RECEIVED = ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK", "MISSION_COUNT", "MISSION_ITEM_INT",
                "MISSION_ITEM", "MISSION_CURRENT", "STATUSTEXT")

    def __init__(self, conn, target_system: int = 1, target_component: int = 1, timeout_s: float = TIMEOUT_S,
                 retries: int = RETRIES, *, item_timeout_s: float = ITEM_TIMEOUT_S,
                 clock: Callable[[], float] = time.monotonic):
        super().__init__(conn, target_system, target_component, timeout_s, retries, clock=clock)
        if not item_timeout_s > 0.0:
            raise ValueError("item_timeout_s must be > 0")
        self.item_timeout_s = float(item_timeout_s)

    # --- the calls --------------------------------------------------------------------------------------------------

    def upload(self, items: Iterable[MissionItem], progress: Progress | None = None) -> None:
        """Replace the vehicle's mission with ``items`` (numbered 0..n-1; none: clear). Raises :class:`MissionError`."""
        items = tuple(items)
        for i, it in enumerate(items):
            if it.seq != i:
                raise ValueError(f"item {i} has sequence number {it.seq}; items must be numbered 0..n-1")
        n = len(items)
        state = {"requested": -1, "sent_last": n == 0}

        def step(msg):
            kind = msg.get_type()
            if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
                if getattr(msg, "mission_type", _MISSION) != _MISSION or not 0 <= msg.seq < n:
                    return None
                if msg.seq > state["requested"]:
                    state["requested"] = msg.seq
                    if progress is not None:
                        progress(msg.seq, n)
                state["sent_last"] = state["sent_last"] or msg.seq == n - 1
                return items[msg.seq].to_message(self.target_system, self.target_component)
            if kind == "MISSION_ACK" and getattr(msg, "mission_type", _MISSION) == _MISSION:
                if msg.type != mavlink.MAV_MISSION_ACCEPTED:
                    self._refused(msg, "mission upload")
                return _DONE if state["sent_last"] else None
            return None

        def waiting() -> str:
            if state["sent_last"]:
                return "the acknowledgement of the last item"
            return f"a request for item {state['requested'] + 1} of {n}"

        self._exchange(mavlink.MAVLink_mission_count_message(self.target_system, self.target_component, n, _MISSION),
                       step, "mission upload", waiting)
        if progress is not None:
            progress(n, n)

    def download(self, progress: Progress | None = None) -> list[MissionItem]:
        """The vehicle's mission, item by item. Raises :class:`MissionError`."""
        state: dict[str, int | None] = {"count": None}
        items: list[MissionItem] = []

        def finish():
            self._send(mavlink.MAVLink_mission_ack_message(self.target_system, self.target_component,
                                                           mavlink.MAV_MISSION_ACCEPTED, _MISSION))
            return _DONE

        def step(msg):
            kind = msg.get_type()
            mission_type = getattr(msg, "mission_type", _MISSION)
            if kind == "MISSION_ACK":
                if mission_type == _MISSION and msg.type != mavlink.MAV_MISSION_ACCEPTED:
                    self._refused(msg, "mission download")
                return None
            if mission_type != _MISSION:
                return None
            if kind == "MISSION_COUNT":
                if state["count"] is None:
                    state["count"] = msg.count
                    if progress is not None:
                        progress(0, msg.count)
                    return finish() if msg.count == 0 else self._request(0)
                if msg.count != state["count"]:
                    raise MissionError(MissionResult.PROTOCOL_ERROR,
                                       f"Vehicle {self._who}: the mission download announced {state['count']} items, "
                                       f"then {msg.count}.")
                return None
            if kind in ("MISSION_ITEM_INT", "MISSION_ITEM") and state["count"] is not None:
                if msg.seq == len(items) - 1:
                    return None  # a repeat of the item just received: its request crossed it
                if msg.seq != len(items):
                    return _AGAIN  # out of sequence: dropped, the awaited one requested again
                items.append(MissionItem.from_message(msg))
                if progress is not None:
                    progress(len(items), state["count"])
                return finish() if len(items) == state["count"] else self._request(len(items))
            return None

        def waiting() -> str:
            if state["count"] is None:
                return "the item count"
            return f"item {len(items)} of {state['count']}"

        self._exchange(mavlink.MAVLink_mission_request_list_message(self.target_system, self.target_component,
                                                                    _MISSION),
                       step, "mission download", waiting)
        return list(items)

    def clear(self) -> None:
        """Clear the vehicle's mission (MISSION_CLEAR_ALL). Raises :class:`MissionError`."""

        def step(msg):
            if msg.get_type() == "MISSION_ACK" and getattr(msg, "mission_type", _MISSION) == _MISSION:
                if msg.type != mavlink.MAV_MISSION_ACCEPTED:
                    self._refused(msg, "mission clear")
                return _DONE
            return None

        self._exchange(mavlink.MAVLink_mission_clear_all_message(self.target_system, self.target_component, _MISSION),
                       step, "mission clear", lambda: "the acknowledgement")

    def set_current(self, seq: int) -> None:
        """Make item ``seq`` the vehicle's current item (MISSION_SET_CURRENT). Raises :class:`MissionError`."""

        def step(msg):
            if msg.get_type() != "MISSION_CURRENT":
                return None
            if msg.seq == seq:
                return _DONE
            text = self._texts.latest()
            if text is not None:
                raise MissionError(MissionResult.INVALID_SEQUENCE,
                                   f"Vehicle {self._who} refused to make item {seq} current: {text}", text)
            return None

        self._exchange(mavlink.MAVLink_mission_set_current_message(self.target_system, self.target_component, seq),
                       step, "set current item", lambda: f"MISSION_CURRENT with item {seq}")

    # --- machinery --------------------------------------------------------------------------------------------------

    def _request(self, seq: int):
        return mavlink.MAVLink_mission_request_int_message(self.target_system, self.target_component, seq, _MISSION)

    def _wait_s(self, sent) -> float:
        """How long [s] to wait for the answer to ``sent``: an item request waits ``item_timeout_s``."""
        return self.item_timeout_s if sent.get_type() == "MISSION_REQUEST_INT" else self.timeout_s

    def _exchange(self, first, step: Callable, operation: str, waiting: Callable[[], str]) -> None:
        """Send ``first``, then feed each message to ``step`` until it returns _DONE; a message it returns is sent
        (the next request or item) and restarts the timeout; a timeout, or _AGAIN, re-sends the last message
        sent, up to ``retries`` times."""
        self._forget_texts()
        last = first
        self._send(last)
        tries = 1
        deadline_s = self._clock() + self._wait_s(last)
        while True:
            msg = self._recv(deadline_s)
            reply = None if msg is None or msg.get_type() == "STATUSTEXT" else step(msg)
            if reply is _DONE:
                return
            if msg is None or reply is _AGAIN:
                if tries > self.retries:
                    raise MissionError(MissionResult.TIMEOUT,
                                       f"No answer from vehicle {self._who} in the {operation}: waited for "
                                       f"{waiting()} {tries} times {self._wait_s(last):g} s.")
                self._send(last)
                tries += 1
                deadline_s = self._clock() + self._wait_s(last)
            elif reply is not None:
                last = reply
                self._send(last)
                tries = 1
                deadline_s = self._clock() + self._wait_s(last)

    def _refused(self, ack, operation: str) -> None:
        """Raise the MissionError of an error MISSION_ACK, with the vehicle's STATUSTEXT (waiting briefly for it)."""
        text = self._wait_for_text(self._clock() + min(self.timeout_s, TEXT_GRACE_S), self._texts.latest)
        result = MissionResult.from_ack(ack.type)
        name = mavlink.enums["MAV_MISSION_RESULT"].get(ack.type)
        message = f"Vehicle {self._who} refused the {operation}: {name.name if name else ack.type}"
        raise MissionError(result, f"{message}: {text}" if text else f"{message}.", text)
