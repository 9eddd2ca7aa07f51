"""The two processes of a simulated flight, started together on a free loopback port and always stopped."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from flightstack.process import supervised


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


class CompileLines:
    """Passes on, once each, the complete lines of a process's output file that say it is compiling."""

    def __init__(self, output: Path, echo):
        self.output, self.echo, self.seen = output, echo, 0

    def __call__(self) -> str:
        """Echo the new ones; returns the file's text."""
        text = self.output.read_text(errors="replace") if self.output.exists() else ""
        lines = text.splitlines()
        for line in lines[self.seen:len(lines) - (not text.endswith("\n"))]:  # complete lines only
            self.seen += 1
            if self.echo is not None and "compil" in line:
                self.echo(line)
        return text


def _wait(proc: subprocess.Popen, timeout_s: float, progress, gone=None, grace_s: float = 5.0,
          poll=None) -> tuple[str, str]:
    """``proc.communicate()`` within ``timeout_s``, calling ``progress(elapsed_s)`` about once a second and
    ``poll()`` every 0.2 s. Once ``gone()`` is true (a process ``proc`` depends on has ended), ``proc`` has
    ``grace_s`` left to end by itself, then it is stopped and what it printed is returned."""
    start, gone_at = time.monotonic(), None
    next_progress = start + 1.0
    while True:
        try:
            return proc.communicate(timeout=0.2)
        except subprocess.TimeoutExpired:
            if poll is not None:
                poll()
            now = time.monotonic()
            if now - start >= timeout_s:
                raise
            if gone_at is None and gone is not None and gone():
                gone_at = now
            if gone_at is not None and now - gone_at > grace_s:
                stop_processes([proc], grace_s=2.0)
                return proc.communicate()
            if progress is not None and now >= next_progress:
                next_progress += 1.0
                progress(now - start)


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


READY = "waiting for the vehicle"
"""what ``sitl serve`` prints once its port is open (after its kernels are loaded or compiled)"""
STARTUP_S = 300.0
"""how long a simulator may take to be ready: a cold start compiles the plant's kernels"""


def last_lines(text: str, n: int = 8) -> str:
    """The last ``n`` non-empty lines of a process's output, indented for a message."""
    lines = [ln for ln in text.splitlines() if ln.strip()][-n:]
    return "\n".join(f"    {ln}" for ln in lines) if lines else "    (it printed nothing)"


def wait_until_ready(proc: subprocess.Popen, output: Path, name: str, timeout_s: float = STARTUP_S,
                     echo=None) -> None:
    """Wait until ``proc`` (writing to the file ``output``) prints ``READY``; ``echo(line)`` is called with each
    new line that says it is compiling. Raises RuntimeError at once when the process exits first, with its last
    lines, and after ``timeout_s``."""
    deadline, lines = time.monotonic() + timeout_s, CompileLines(output, echo)
    while True:
        text = lines()
        if READY in text:
            return
        if proc.poll() is not None:
            raise RuntimeError(f"{name} exited with status {proc.returncode} before it was ready:\n"
                               f"{last_lines(text)}")
        if time.monotonic() > deadline:
            raise RuntimeError(f"{name} was not ready within {timeout_s:g} s:\n{last_lines(text)}")
        time.sleep(0.05)


def fly_both(sitl_args: list[str], vehicle_args: list[str], timeout_s: float = 600.0, progress=None,
             echo=None) -> Finished:
    """``sitl serve SITL_ARGS`` and ``flightstack run VEHICLE_ARGS`` on one free port of 127.0.0.1.

    The vehicle starts once the sitl is ready (its kernels loaded or compiled, its port open;
    ``echo(line)`` gets its compile lines, and the vehicle's while it starts). Both are bounded by ``timeout_s`` and killed if
    they are still running at the end, also when something fails in between; when the sitl
    ends first, the vehicle gets a few seconds to notice (its sensor-loss failsafe) and is
    then stopped. ``progress(elapsed_s)`` is called about once a second while the vehicle
    flies."""
    port = free_port()
    procs: list[subprocess.Popen] = []
    with tempfile.TemporaryDirectory(prefix="sitl-") as tmp:
        sitl_err_path, vehicle_err_path = Path(tmp) / "sitl.err", Path(tmp) / "vehicle.err"
        try:
            with open(sitl_err_path, "w") as sitl_err:
                procs.append(subprocess.Popen(
                    [sys.executable, "-m", "sitl.cli", "serve", "--port", str(port), *sitl_args],
                    stdout=subprocess.PIPE, stderr=sitl_err, text=True, env=supervised()))
            sitl = procs[0]
            wait_until_ready(sitl, sitl_err_path, "sitl serve", echo=echo)
            with open(vehicle_err_path, "w") as vehicle_err:
                procs.append(subprocess.Popen(
                    [sys.executable, "-m", "flightstack.cli", "run", "--sitl", f"127.0.0.1:{port}", *vehicle_args],
                    stdout=subprocess.PIPE, stderr=vehicle_err, text=True, env=supervised()))
            vehicle = procs[1]
            v_out, _ = _wait(vehicle, timeout_s, progress, gone=lambda: sitl.poll() is not None,
                             poll=CompileLines(vehicle_err_path, echo))
            s_out, _ = sitl.communicate(timeout=30)
        except subprocess.TimeoutExpired as exc:
            raise RuntimeError(f"the flight did not end within {exc.timeout:g} s; both processes were stopped") from None
        finally:
            stop_processes(procs, grace_s=2.0)  # a no-op when both have ended
        s_err = sitl_err_path.read_text(errors="replace")
        v_err = vehicle_err_path.read_text(errors="replace") if vehicle_err_path.exists() else ""
    return Finished(vehicle.returncode, v_out, v_err, sitl.returncode, s_out, s_err)
