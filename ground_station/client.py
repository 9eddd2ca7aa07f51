"""The ground station's session with one vehicle: connect, heartbeats, commands with their ACK.

A ``Session`` listens where a vehicle sends (``udpin:127.0.0.1:14550``, QGroundControl's
and MAVProxy's default; or ``serial:DEVICE:BAUD``), waits for the vehicle's HEARTBEAT,
sends its own HEARTBEAT (MAV_TYPE_GCS) once a second from a background thread so that
the vehicle knows its ground station is there, and records every message it receives in
a ``.tlog`` when asked (``ground_station/telemetry.TlogWriter``, pymavlink's log format:
``mavlogdump.py`` reads it).

``command(...)`` sends a COMMAND_LONG and waits for its COMMAND_ACK (``timeout_s``, with
``retries`` re-sends); a result other than ACCEPTED raises ``CommandError`` with the
vehicle's STATUSTEXT when one came. The mode names and numbers are the vehicle's
(``flightstack/link/commands.py``).
"""

from __future__ import annotations

import threading
import time
from typing import Self

from pymavlink.dialects.v20 import common as mavlink

from flightstack.link.gcs import parse_link
from flightstack.link.modes import vehicle_mode
from ground_station.link_io import VehicleClient
from ground_station.mission_client import mavlink2_connection
from ground_station.telemetry import TlogWriter


class NoVehicle(Exception):
    """No vehicle could be reached."""


class CommandError(Exception):
    """A command the vehicle refused, or did not answer: ``result`` (MAV_RESULT or None for no answer)."""

    def __init__(self, message: str, result: int | None):
        super().__init__(message)
        self.result = result


def gcs_heartbeat():
    """The ground station's HEARTBEAT (MAV_TYPE_GCS, no autopilot, active)."""
    return mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                             mavlink.MAV_STATE_ACTIVE, 3)


def connect(link: str):
    """A MAVLink 2 connection for ``udpin:``/``udpout:``/``tcp:`` HOST:PORT (as mavutil takes them) or
    ``serial:DEVICE:BAUD`` (parsed as the vehicle parses its own links, ``flightstack/link/gcs.py``)."""
    if link.startswith("serial:"):
        spec = parse_link(link)
        return mavlink2_connection(spec.device, baud=spec.baud)
    if not link.startswith(("udpin:", "udpout:", "tcp:")):
        raise ValueError(f"a link is udpin:HOST:PORT, udpout:HOST:PORT or serial:DEVICE:BAUD, got {link!r}")
    return mavlink2_connection(link)


class Session:
    def __init__(self, link: str = "udpin:127.0.0.1:14550", *, tlog: str | None = None,
                 signing_key: bytes | None = None, timeout_s: float = 30.0):
        self.conn = connect(link)
        # the heartbeat thread and the caller both send: one at a time, or two signed packets can share a
        # signing timestamp and the vehicle refuses the second as a replay
        lock, send = threading.Lock(), self.conn.mav.send

        def locked_send(msg, *args, **kwargs):
            with lock:
                send(msg, *args, **kwargs)

        self.conn.mav.send = locked_send
        if signing_key is not None:
            self.conn.setup_signing(signing_key, sign_outgoing=True)
        self.tlog = TlogWriter(tlog) if tlog else None
        if self.tlog is not None:  # every message received, stamped on arrival (mavutil's UDP path logs none)
            self.conn.message_hooks.append(lambda _conn, msg: msg.get_type() == "BAD_DATA" or self.tlog.write(msg))
        self._stop = threading.Event()
        self._beat = threading.Thread(target=self._heartbeats, daemon=True)
        self.target_system, self.target_component = self._wait_for_vehicle(timeout_s)
        self._beat.start()

    def _heartbeats(self) -> None:
        while not self._stop.wait(1.0):
            self.conn.mav.send(gcs_heartbeat())

    def _wait_for_vehicle(self, timeout_s: float) -> tuple[int, int]:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            # the vehicle sends first; a heartbeat of ours tells a listening vehicle (serial) we are here
            self.conn.mav.send(gcs_heartbeat())
            msg = self.conn.recv_match(type="HEARTBEAT", blocking=True, timeout=1.0)
            if msg is not None and msg.type != mavlink.MAV_TYPE_GCS:
                return msg.get_srcSystem(), msg.get_srcComponent()
        self.close()
        raise NoVehicle(f"no vehicle heartbeat within {timeout_s:g} s")

    def close(self) -> None:
        self._stop.set()
        if self._beat.is_alive():
            self._beat.join(timeout=2.0)
        self.conn.close()
        if self.tlog is not None:
            self.tlog.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # --- state the vehicle reports --------------------------------------------------
    def latest(self, kind: str):
        """The last message of ``kind`` received from the vehicle, or None."""
        return self.conn.messages.get(kind)

    @property
    def mode(self) -> str | None:
        hb = self.conn.messages.get("HEARTBEAT")
        if hb is None or hb.get_srcSystem() != self.target_system or hb.type == mavlink.MAV_TYPE_GCS:
            return None
        mode = vehicle_mode(hb.base_mode, hb.custom_mode)
        return mode.value if mode is not None else f"0x{hb.custom_mode:08x}"

    def pump(self, seconds: float) -> None:
        """Receive (and log) whatever arrives for ``seconds``."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.conn.recv_match(blocking=True, timeout=max(deadline - time.monotonic(), 0.0))

    # --- commands -------------------------------------------------------------------
    def command(self, command: int, *params: float, timeout_s: float = 1.5, retries: int = 3) -> None:
        CommandClient(self.conn, self.target_system, self.target_component, timeout_s, retries).send(command, *params)


class CommandClient(VehicleClient):
    """COMMAND_LONG and its COMMAND_ACK, re-sent on timeout (``confirmation`` counts the tries)."""

    RECEIVED = ("COMMAND_ACK", "STATUSTEXT")
    IN_PROGRESS_S = 120.0
    """how long a command answered IN_PROGRESS may take to its final ACK [s] (a START waiting for a long plan)"""

    def __init__(self, conn, target_system: int, target_component: int, timeout_s: float = 1.5, retries: int = 3):
        super().__init__(conn, target_system, target_component, timeout_s, retries, clock=time.monotonic)

    def send(self, command: int, *params: float) -> None:
        """Raise CommandError unless the vehicle ACCEPTED ``command`` (its reason, from the STATUSTEXT, included)."""
        p = [float(v) for v in params] + [0.0] * (7 - len(params))
        name = mavlink.enums["MAV_CMD"][command].name
        self._forget_texts()
        for attempt in range(self.retries + 1):
            self._send(mavlink.MAVLink_command_long_message(self.target_system, self.target_component, command,
                                                            attempt, *p))
            deadline = self._clock() + self.timeout_s
            while (msg := self._recv(deadline)) is not None:
                if msg.get_type() != "COMMAND_ACK" or msg.command != command:
                    continue
                if msg.result == mavlink.MAV_RESULT_IN_PROGRESS:  # the final ACK follows (common.xml); keep waiting
                    deadline = self._clock() + self.IN_PROGRESS_S
                    continue
                if msg.result == mavlink.MAV_RESULT_ACCEPTED:
                    return
                # the reason comes in a STATUSTEXT just before the ACK; give a late one a moment
                text = self._wait_for_text(self._clock() + 0.2, self._texts.latest)
                result = mavlink.enums["MAV_RESULT"][msg.result].name
                raise CommandError(f"{name} refused: {result}" + (f": {text}" if text else ""), msg.result)
        raise CommandError(f"{name}: no COMMAND_ACK after {self.retries + 1} tries of {self.timeout_s:g} s", None)
