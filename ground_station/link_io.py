"""The ground station's receiving end of a link to one vehicle: its STATUSTEXTs, and its next message.

:class:`StatusTexts` reassembles STATUSTEXT lines from the MAVLink 2 chunks the vehicle sends
(``flightstack.link.telemetry.statustext``): a text of up to 50 characters is one message with
``id`` 0; a longer one is chunks of 50 characters sharing a non-zero ``id``, numbered by
``chunk_seq``, the last one shorter than 50 (an empty one if need be). A line is complete when
its last chunk and every chunk before it are in; until then a missing chunk shows as ``...``.
A chunk repeating one of a complete line's chunks (a duplicated datagram) changes nothing but
makes that line the latest; any other chunk of that ``id`` starts a new line (the vehicle
reuses ids: after 65535 texts, or from its start again after a reboot). The telemetry log
reader keeps every line, the blocking clients ask for the latest warning.

:class:`VehicleClient` is what those clients (``mission_client``, ``param_client``) share: the
vehicle's ids, the timeout and retries, and the wait for the vehicle's next message before a
deadline.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavlink

from flightstack.link.telemetry import STATUSTEXT_CHUNK_CHARS

MISSING_CHUNK = "..."
"""what stands for a chunk that has not arrived"""


@dataclass(frozen=True)
class StatusLine:
    """One STATUSTEXT line, its chunks joined."""

    time_s: float
    """vehicle time [s since boot] of its first chunk"""
    severity: int
    """MAV_SEVERITY (0 emergency .. 7 debug)"""
    text: str


@dataclass(eq=False)
class _Line:
    time_s: float
    severity: int
    chunks: dict[int, str] = field(default_factory=dict)
    last_seq: int | None = None
    """chunk_seq of the closing chunk (shorter than STATUSTEXT_CHUNK_CHARS), None until it arrives"""

    @property
    def complete(self) -> bool:
        return self.last_seq is not None and all(i in self.chunks for i in range(self.last_seq + 1))

    @property
    def text(self) -> str:
        return "".join(self.chunks.get(i, MISSING_CHUNK) for i in range(max(self.chunks) + 1))

    def status_line(self) -> StatusLine:
        return StatusLine(self.time_s, self.severity, self.text)


class StatusTexts:
    """STATUSTEXTs of one vehicle reassembled into lines; with ``max_severity`` (a MAV_SEVERITY: the lower, the
    graver) only those of that severity or graver are kept, without it every one."""

    def __init__(self, max_severity: int | None = None) -> None:
        self.max_severity = max_severity
        self._latest: _Line | None = None
        """the line a message last went to"""
        self._open: dict[int, _Line] = {}
        """chunked lines not complete yet, by id"""
        self._done: dict[int, _Line] = {}
        """the last complete chunked line of each id"""

    def add(self, msg, time_s: float = 0.0) -> StatusLine | None:
        """Take one STATUSTEXT received at vehicle time ``time_s`` [s]; the line it completes, else None."""
        if self.max_severity is not None and msg.severity > self.max_severity:
            return None
        text_id = int(getattr(msg, "id", 0))
        if text_id == 0:
            self._latest = _Line(time_s, msg.severity, {0: msg.text}, 0)
            return self._latest.status_line()
        seq = int(msg.chunk_seq)
        done = self._done.get(text_id)
        if text_id not in self._open and done is not None and done.chunks.get(seq) == msg.text:
            self._latest = done  # a repeated chunk of a complete line
            return None
        line = self._open.setdefault(text_id, _Line(time_s, msg.severity))
        line.chunks[seq] = msg.text
        if len(msg.text) < STATUSTEXT_CHUNK_CHARS:
            line.last_seq = seq
        self._latest = line
        if not line.complete:
            return None
        self._done[text_id] = self._open.pop(text_id)
        return line.status_line()

    def latest(self) -> str | None:
        """The text of the line a message last went to (complete or not), None if none did."""
        return None if self._latest is None else self._latest.text

    def unfinished(self) -> list[StatusLine]:
        """The lines not complete yet (a chunk missing), in the order of their first chunk."""
        return [line.status_line() for line in self._open.values()]


class VehicleClient:
    """What the blocking microservice clients share: the vehicle ``target_system``/``target_component`` over
    ``conn``, the wait ``timeout_s`` [s] for an answer before a request is repeated, ``retries`` repeats, and a
    ``clock`` [s] for the deadlines (monotonic).

    ``conn`` is a pymavlink connection, of which it uses ``conn.mav.send(msg)``,
    ``conn.recv_match(type=[...], blocking=True, timeout=...)`` and (where present)
    ``conn.mav.srcSystem``/``srcComponent``. A subclass names the message types it waits for in
    ``RECEIVED``; the vehicle's STATUSTEXTs of severity warning or worse are collected in
    ``_texts`` (a new :class:`StatusTexts` with each call, :meth:`_forget_texts`).
    """

    RECEIVED: tuple[str, ...] = ("STATUSTEXT",)
    """the message types :meth:`_recv` waits for"""

    def __init__(self, conn, target_system: int, target_component: int, timeout_s: float, retries: int, *,
                 clock: Callable[[], float]):
        if not timeout_s > 0.0 or retries < 0:
            raise ValueError("timeout_s must be > 0 and retries >= 0")
        self.conn = conn
        self.target_system = target_system
        self.target_component = target_component
        self.timeout_s = float(timeout_s)
        self.retries = int(retries)
        self._clock = clock
        self._forget_texts()

    @property
    def _who(self) -> str:
        return f"{self.target_system}/{self.target_component}"

    def _send(self, msg) -> None:
        self.conn.mav.send(msg)

    def _forget_texts(self) -> None:
        self._texts = StatusTexts(mavlink.MAV_SEVERITY_WARNING)

    def _addressed_to_us(self, msg) -> bool:
        """Whether ``msg``'s target fields, where it has them, are 0 (broadcast) or our own ids (where known)."""
        mav = self.conn.mav
        for name, own in (("target_system", getattr(mav, "srcSystem", None)),
                          ("target_component", getattr(mav, "srcComponent", None))):
            target = getattr(msg, name, None)
            if target is not None and own is not None and target not in (0, own):
                return False
        return True

    def _recv(self, deadline_s: float):
        """The next message of ``RECEIVED`` from the vehicle and addressed to us, before ``deadline_s``; None on
        timeout. A STATUSTEXT is also collected (:meth:`StatusTexts.add`) before it is returned."""
        vehicle = (self.target_system, self.target_component)
        while True:
            remaining = deadline_s - self._clock()
            if remaining <= 0.0:
                return None
            msg = self.conn.recv_match(type=list(self.RECEIVED), blocking=True, timeout=remaining)
            if msg is None:
                return None
            if (msg.get_srcSystem(), msg.get_srcComponent()) != vehicle:
                continue
            if msg.get_type() == "STATUSTEXT":
                self._texts.add(msg)
                return msg
            if self._addressed_to_us(msg):
                return msg

    def _wait_for_text(self, deadline_s: float, text: Callable[[], str | None]) -> str | None:
        """``text()`` once it is not None, receiving meanwhile; None if nothing more arrives by ``deadline_s``."""
        found = text()
        while found is None and self._recv(deadline_s) is not None:
            found = text()
        return found
