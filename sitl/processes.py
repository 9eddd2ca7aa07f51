"""The two processes of a simulated flight, started together on a free loopback port and always stopped."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass


@dataclass(frozen=True)
class Finished:
    """What each process printed and returned."""

    vehicle_code: int
    vehicle_out: str
    vehicle_err: str
    sitl_code: int
    sitl_out: str
    sitl_err: str


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _wait(proc: subprocess.Popen, timeout_s: float, progress) -> tuple[str, str]:
    """``proc.communicate()`` within ``timeout_s``, calling ``progress(elapsed_s)`` about once a second."""
    start = time.monotonic()
    while True:
        left = timeout_s - (time.monotonic() - start)
        try:
            return proc.communicate(timeout=max(min(left, 1.0), 0.01) if progress else max(left, 0.01))
        except subprocess.TimeoutExpired:
            if time.monotonic() - start >= timeout_s:
                raise
            progress(time.monotonic() - start)


def lockstep_cpu() -> int:
    """The CPU to put both processes of a lockstep flight on: the first this process may use."""
    return min(os.sched_getaffinity(0))


def stop_processes(procs: list[subprocess.Popen], grace_s: float = 10.0) -> None:
    """SIGTERM each still running (the last started first: the vehicle tells the sitl it is done), then kill
    what has not ended within ``grace_s``."""
    for p in reversed(procs):
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
            try:
                p.wait(timeout=grace_s)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def fly_both(sitl_args: list[str], vehicle_args: list[str], timeout_s: float = 600.0, progress=None) -> Finished:
    """``sitl serve SITL_ARGS`` and ``flightstack run VEHICLE_ARGS`` on one free port of 127.0.0.1.

    Both are bounded by ``timeout_s`` and killed if they are still running at the end,
    also when something fails in between. ``progress(elapsed_s)`` is called about once a
    second while the vehicle flies."""
    port = free_port()
    procs: list[subprocess.Popen] = []
    try:
        procs.append(subprocess.Popen([sys.executable, "-m", "sitl.cli", "serve", "--port", str(port), *sitl_args],
                                      stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))
        procs.append(subprocess.Popen([sys.executable, "-m", "flightstack.cli", "run", "--sitl", f"127.0.0.1:{port}",
                                       *vehicle_args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))
        sitl, vehicle = procs
        v_out, v_err = _wait(vehicle, timeout_s, progress)
        s_out, s_err = sitl.communicate(timeout=30)
    except subprocess.TimeoutExpired as exc:
        raise RuntimeError(f"the flight did not end within {exc.timeout:g} s; both processes were stopped") from None
    finally:
        stop_processes(procs, grace_s=2.0)  # a no-op when both have ended
    return Finished(vehicle.returncode, v_out, v_err, sitl.returncode, s_out, s_err)
