"""``gcs demo``, the README's first command: the three programs fly the spiral and leave their files; Ctrl-C
stops all three."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ground_station.telemetry import read_flight_log


def children_of(pid: int) -> list[int]:
    out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True, check=False)
    return [int(p) for p in out.stdout.split()]


def stop_tree(proc: subprocess.Popen) -> None:
    """Kill what is left of ``proc`` and of the processes it started (they run in sessions of their own)."""
    for pid in children_of(proc.pid):
        subprocess.run(["kill", "-9", str(pid)], capture_output=True, check=False)
    if proc.poll() is None:
        proc.kill()
    proc.communicate()


def alive(pid: int) -> bool:
    return subprocess.run(["kill", "-0", str(pid)], capture_output=True, check=False).returncode == 0


def wait_for(path, text: str, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if path.exists() and text in path.read_text(errors="replace"):
            return True
        time.sleep(0.2)
    return False


@pytest.mark.timeout(300)
def test_the_demo_flies_the_spiral_from_a_cold_start_and_leaves_the_log_and_the_figures(tmp_path):
    """As a new user's first run: numba's cache is empty, so the plant's and the vehicle's kernels compile first,
    each saying so."""
    out = tmp_path / "demo"
    cold = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "empty-numba-cache")}
    proc = subprocess.Popen([sys.executable, "-m", "ground_station.cli", "demo", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=cold)
    try:
        stdout, stderr = proc.communicate(timeout=280)
    finally:
        stop_tree(proc)
    assert proc.returncode == 0, stderr[-2000:]
    assert "gcs demo: sitl serve: compiling the plant's kernels, first run only" in stderr
    assert "gcs demo: flightstack run: compiling the vehicle's kernels, first run only" in stderr
    assert any((tmp_path / "empty-numba-cache").rglob("*.nbi"))  # and left them for the next run
    names = {p.name for p in out.iterdir()}
    assert {"demo.waypoints", "flight.tlog", "flight_path_3d.png", "flight_position_error.png",
            "flight_rotor_speeds.png", "flight_replay.html", "sitl.log", "vehicle.log"} <= names
    log = read_flight_log(out / "flight.tlog")
    assert log.pos_enu_m[:, 2].max() == pytest.approx(9.0, abs=0.2)  # the spiral's top
    assert "touchdown" in " ".join(s.text for s in log.status)
    assert str(out.resolve()) in stdout
    assert f"{out / 'flight_replay.html'}\n" in stdout  # its path said, as the figures' are
    assert not any(p.name.endswith(".tmp") for p in out.iterdir())


def demo(tmp_path) -> subprocess.Popen:
    """``gcs demo`` started, its output in ``tmp_path / "d"``."""
    return subprocess.Popen([sys.executable, "-m", "ground_station.cli", "demo", "--out", str(tmp_path / "d")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def in_flight(tmp_path) -> bool:
    return wait_for(tmp_path / "d" / "vehicle.log", "armed -> takeoff", 60)


@pytest.mark.timeout(120)
def test_ctrl_c_stops_all_three_cleanly(tmp_path):
    proc = demo(tmp_path)
    try:
        assert in_flight(tmp_path)
        kids = children_of(proc.pid)
        assert len(kids) == 2  # sitl and flightstack
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            stop_tree(proc)
    assert proc.returncode == 130 and "stopped" in err and "Traceback" not in err
    time.sleep(0.5)
    assert not any(alive(k) for k in kids)


@pytest.mark.timeout(120)
def test_a_program_that_dies_in_flight_is_reported_at_once_with_its_last_lines(tmp_path):
    proc = demo(tmp_path)
    try:
        assert in_flight(tmp_path)
        sitl = [k for k in children_of(proc.pid) if "sitl.cli" in Path(f"/proc/{k}/cmdline").read_text()]
        assert len(sitl) == 1
        os.kill(sitl[0], signal.SIGKILL)
        t0 = time.monotonic()
        _, err = proc.communicate(timeout=30)
        noticed_s = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            stop_tree(proc)
    assert proc.returncode == 1 and "Traceback" not in err
    assert "gcs demo: sitl serve exited with status -9 during the flight; the last lines of" in err
    assert "sitl serve: lockstep on 127.0.0.1:" in err  # its log's last lines
    assert noticed_s < 10  # not the ground station's 30 s heartbeat wait, nor a command's retries


def gone(pid: int) -> bool:
    """Ended (a zombie waiting for a reaper counts: it runs nothing)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] == "Z"
    except FileNotFoundError:
        return True


@pytest.mark.timeout(120)
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
def test_a_killed_demo_takes_its_simulator_and_vehicle_with_it(tmp_path):
    """kill -9 of the supervisor runs none of its cleanup; its children, flying on in lockstep, must still stop."""
    proc = demo(tmp_path)
    kids = []
    try:
        assert in_flight(tmp_path)
        kids = children_of(proc.pid)
        assert len(kids) == 2
        proc.kill()
        proc.communicate(timeout=10)
        deadline = time.monotonic() + 15
        while time.monotonic() < deadline and not all(gone(k) for k in kids):
            time.sleep(0.2)
        assert all(gone(k) for k in kids)
    finally:
        for k in kids:
            if not gone(k):
                os.kill(k, signal.SIGKILL)
        if proc.poll() is None:
            stop_tree(proc)
