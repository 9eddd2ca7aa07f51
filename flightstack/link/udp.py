"""What each end of the HIL link holds: a UDP socket on loopback and an optional CSV log."""

from __future__ import annotations

import socket


class LoopbackEndpoint:
    """A UDP socket bound to 127.0.0.1:``port`` (0: any free port) and a line-buffered CSV log
    (line-buffered so that a killed process keeps every row it wrote)."""

    def __init__(self, port: int, log_path: str | None, columns: str):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.port = self.sock.getsockname()[1]
        self.log = open(log_path, "w", buffering=1) if log_path else None  # noqa: SIM115 (closed in close())
        if self.log:
            self.log.write(columns + "\n")

    def datagrams(self) -> list[bytes]:
        """Every datagram that has arrived, read without waiting, in order."""
        out = []
        self.sock.setblocking(False)
        try:
            while True:
                try:
                    data, _ = self.sock.recvfrom(65536)
                except BlockingIOError:
                    return out
                out.append(data)
        finally:
            self.sock.setblocking(True)

    def waiting(self, parse) -> list:
        """Every MAVLink message that has arrived, read without waiting, in order; ``parse`` turns a datagram into
        its messages (``HilLink.parse``)."""
        return [msg for data in self.datagrams() for msg in parse(data)]

    def write_row(self, row: str) -> None:
        if self.log:
            self.log.write(row + "\n")

    def close(self) -> None:
        self.sock.close()
        if self.log:
            self.log.close()
