"""Test links between a MissionClient and a MissionServer: in memory on a fake clock, and real UDP on loopback.

* :class:`MemoryLink` is the client's ``conn``: every message goes through real MAVLink 2 bytes
  to the server and back, time is a number that moves only when the client waits, and a
  ``fault`` hook decides how many copies of each message arrive (0: lost, 2: duplicated).
* :class:`VehicleLoop` runs a server behind a UDP socket on 127.0.0.1 in a thread (handle, poll
  and the 1 Hz MISSION_CURRENT stream on the wall clock).
* :class:`LossyProxy` sits between the two on 127.0.0.1 and drops, duplicates or holds back
  (reorders) a share of the datagrams each way, with a seeded random generator.

All three are test code; the threads stop and the sockets close in ``stop()`` (context managers).
"""

from __future__ import annotations

import random
import select
import socket
import threading
import time
from collections import Counter, deque
from collections.abc import Callable
from typing import Self

from pymavlink.dialects.v20 import common as mavlink

from flightstack.mission.protocol import MissionServer

Fault = Callable[[str, object], int]
"""(direction "up" (to the vehicle) or "down", decoded message) -> number of copies delivered"""


class _Writer:
    def __init__(self, deliver: Callable[[bytes], None]):
        self._deliver = deliver

    def write(self, buf: bytes) -> None:
        self._deliver(bytes(buf))


class MemoryLink:
    """A pymavlink-like connection (``mav.send``, ``recv_match``) to ``server``, in memory, on a fake clock.

    ``now_s`` advances only when the client waits with nothing to read: by the whole timeout it
    asks for, after which the server's ``poll`` and stream run. ``up`` and ``down`` record the
    decoded messages that were sent each way (before faults).
    """

    def __init__(self, server: MissionServer, fault: Fault | None = None, system_id: int = 255,
                 component_id: int = mavlink.MAV_COMP_ID_MISSIONPLANNER, stream: bool = True):
        self.server = server
        self.fault = fault
        self.stream = stream
        self.now_s = 0.0
        self.up: list = []
        self.down: list = []
        self._inbox: deque = deque()
        self._vehicle_mav = mavlink.MAVLink(None, srcSystem=server.system_id, srcComponent=server.component_id)
        self._vehicle_parser = mavlink.MAVLink(None)
        self._gcs_parser = mavlink.MAVLink(None)
        self.mav = mavlink.MAVLink(_Writer(self._to_vehicle), srcSystem=system_id, srcComponent=component_id)

    def clock(self) -> float:
        return self.now_s

    def _copies(self, direction: str, msg) -> int:
        return 1 if self.fault is None else self.fault(direction, msg)

    def _to_vehicle(self, buf: bytes) -> None:
        for msg in self._vehicle_parser.parse_buffer(buf) or []:
            self.up.append(msg)
            for _ in range(self._copies("up", msg)):
                self.to_gcs(self.server.handle(msg, self.now_s))

    def to_gcs(self, msgs: list, src: tuple[int, int] | None = None) -> None:
        """Deliver vehicle messages to the client (through bytes and the fault hook); ``src`` (system, component)
        sends them as another system than the server's."""
        enc = self._vehicle_mav if src is None else mavlink.MAVLink(None, srcSystem=src[0], srcComponent=src[1])
        for out in msgs:
            for msg in self._gcs_parser.parse_buffer(out.pack(enc)) or []:
                self.down.append(msg)
                self._inbox.extend([msg] * self._copies("down", msg))

    def _pop(self, types: set[str] | None):
        while self._inbox:
            msg = self._inbox.popleft()
            if types is None or msg.get_type() in types:
                return msg
        return None

    def recv_match(self, condition=None, type=None, blocking=False, timeout=None):
        types = None if type is None else set([type] if isinstance(type, str) else type)
        msg = self._pop(types)
        if msg is not None or not blocking:
            return msg
        self.now_s += 1.0 if timeout is None else timeout
        self.to_gcs(self.server.poll(self.now_s))
        if self.stream:
            self.to_gcs(self.server.mission_current(self.now_s))
        return self._pop(types)


class _SocketThread:
    """A daemon thread calling ``_tick`` until ``stop()``, which joins it and closes ``sockets``; a context manager
    that starts it. An exception ends the thread and is kept in ``error`` for the test to report."""

    def __init__(self, name: str, *sockets: socket.socket):
        self.error: BaseException | None = None
        self._sockets = sockets
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    def __enter__(self) -> Self:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)
        for sock in self._sockets:
            sock.close()

    def _tick(self) -> None:
        raise NotImplementedError

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                self._tick()
        except Exception as exc:  # kept for the test to report, and shown by the thread's excepthook
            self.error = exc
            raise


class VehicleLoop(_SocketThread):
    """``server`` behind a UDP socket on 127.0.0.1 (``port``), run by a thread on the wall clock."""

    def __init__(self, server: MissionServer, period_s: float = 0.002):
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        super().__init__("vehicle-loop", self._sock)
        self.server = server
        self.period_s = period_s
        self.lock = threading.Lock()
        """held while the thread touches the server; take it to read the server from a test"""
        self._sock.bind(("127.0.0.1", 0))
        self.port = self._sock.getsockname()[1]
        self._mav = mavlink.MAVLink(None, srcSystem=server.system_id, srcComponent=server.component_id)
        self._parser = mavlink.MAVLink(None)
        self._parser.robust_parsing = True
        self._peers: dict[tuple[int, int], tuple[str, int]] = {}

    def _send(self, msgs: list, reply_to: tuple[str, int] | None) -> None:
        for msg in msgs:
            buf = msg.pack(self._mav)
            target = getattr(msg, "target_system", None), getattr(msg, "target_component", None)
            if target[0] is None:
                dests = list(self._peers.values())
            elif target in self._peers:
                dests = [self._peers[target]]
            else:
                dests = [reply_to] if reply_to is not None else []
            for dest in dests:
                self._sock.sendto(buf, dest)

    def _tick(self) -> None:
        ready, _, _ = select.select([self._sock], [], [], self.period_s)
        now_s = time.monotonic()
        with self.lock:
            if ready:
                data, addr = self._sock.recvfrom(65536)
                for msg in self._parser.parse_buffer(data) or []:
                    if msg.get_type() != "BAD_DATA":
                        self._peers[(msg.get_srcSystem(), msg.get_srcComponent())] = addr
                        self._send(self.server.handle(msg, now_s), addr)
            self._send(self.server.poll(now_s), None)
            self._send(self.server.mission_current(now_s), None)


class LossyProxy(_SocketThread):
    """A UDP proxy on 127.0.0.1 (``port`` for the client) to the vehicle at ``vehicle_port``.

    Each datagram, each way, is impaired with probability ``rate``: dropped, duplicated, or held
    back and sent after the next datagram of that direction (at the latest after ``hold_s``),
    the three equally likely, from ``random.Random(seed)``. ``counts`` tallies what was done.
    Separate rates instead: ``loss``, ``duplicate`` and ``reorder`` (any given replaces ``rate``;
    one not given is 0), the shares of the datagrams dropped, duplicated and held back, at most
    one of the three per datagram (so their sum is at most 1).
    """

    KINDS = ("drop", "duplicate", "reorder")

    def __init__(self, vehicle_port: int, rate: float = 0.2, seed: int = 1, hold_s: float = 0.005, *,
                 loss: float | None = None, duplicate: float | None = None, reorder: float | None = None):
        separate = (loss, duplicate, reorder)
        if all(r is None for r in separate):
            rates = (rate / 3,) * 3
        else:
            rates = tuple(0.0 if r is None else float(r) for r in separate)
            rate = sum(rates)
        if min(rates) < 0 or rate > 1:
            raise ValueError(f"impairment rates {rates} must be >= 0 and add up to at most 1")
        self._front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        super().__init__("lossy-proxy", self._front, self._back)
        self.rate = rate
        """the share of the datagrams impaired in any way"""
        self.rates = rates
        """the shares dropped, duplicated and held back (``KINDS``)"""
        self.hold_s = hold_s
        self.counts: Counter = Counter()
        self._rng = random.Random(seed)
        self._vehicle = ("127.0.0.1", vehicle_port)
        self._client: tuple[str, int] | None = None
        self._front.bind(("127.0.0.1", 0))
        self._back.bind(("127.0.0.1", 0))
        self.port = self._front.getsockname()[1]
        self._held: dict[str, list[tuple[float, bytes]]] = {"up": [], "down": []}

    def _emit(self, direction: str, data: bytes) -> None:
        if direction == "up":
            self._back.sendto(data, self._vehicle)
        elif self._client is not None:
            self._front.sendto(data, self._client)

    def _forward(self, direction: str, data: bytes, now_s: float) -> None:
        held, self._held[direction] = self._held[direction], []
        self.counts[direction, "datagrams"] += 1
        if self._rng.random() < self.rate:
            if len(set(self.rates)) == 1:  # equally likely (``rate`` alone): the draw it has always made
                kind = self._rng.choice(self.KINDS)
            else:
                kind = self._rng.choices(self.KINDS, weights=self.rates)[0]
            self.counts[direction, kind] += 1
            if kind == "duplicate":
                self._emit(direction, data)
                self._emit(direction, data)
            elif kind == "reorder":
                self._held[direction].append((now_s + self.hold_s, data))
        else:
            self._emit(direction, data)
        for _, old in held:  # what was held back goes out after this datagram
            self._emit(direction, old)

    def _tick(self) -> None:
        ready, _, _ = select.select([self._front, self._back], [], [], 0.002)
        now_s = time.monotonic()
        for sock in ready:
            data, addr = sock.recvfrom(65536)
            if sock is self._front:
                self._client = addr
                self._forward("up", data, now_s)
            else:
                self._forward("down", data, now_s)
        for direction, held in self._held.items():
            due = [d for t, d in held if t <= now_s]
            self._held[direction] = [(t, d) for t, d in held if t > now_s]
            for data in due:
                self._emit(direction, data)
