"""The full path with real processes on loopback: sitl serve, flightstack run with its MAVLink endpoint, gcs.

Every process binds 127.0.0.1, runs under a timeout and is stopped in the fixture's finally.
"""

import dataclasses
import os
import subprocess
import sys
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from flightstack.link.gcs import signing_key_from_passphrase
from flightstack.link.hil import new_link
from flightstack.mission.files import read_mission_file
from ground_station.telemetry import read_flight_log
from sitl.processes import free_port, stop_processes

SQUARE = """QGC WPL 110
0\t0\t4\t22\t0\t0\t0\tnan\t0\t0\t2.5\t1
1\t0\t4\t16\t0\t0.3\t0\tnan\t0\t0\t2.5\t1
2\t0\t4\t16\t1\t0.3\t0\tnan\t4\t0\t2.5\t1
3\t0\t4\t16\t0\t0.3\t0\tnan\t4\t4\t3\t1
4\t0\t4\t21\t0\t0\t0\tnan\t4\t4\t0\t1
"""
TIMEOUT_S = 120


def start(*args):
    return subprocess.Popen([sys.executable, "-m", *args], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


@pytest.fixture
def stack(tmp_path):
    """Start sitl and the vehicle (its GCS link on a free port, extra vehicle args); yield the gcs link spec."""
    procs = []

    def launch(*vehicle_args, gcs=None):
        sitl_port, gcs_port = free_port(), free_port()
        procs.append(start("sitl.cli", "serve", "--port", str(sitl_port), "--start", "0,0,0", "--timeout", "30"))
        procs.append(start("flightstack.cli", "run", "--sitl", f"127.0.0.1:{sitl_port}", "--gcs",
                           gcs or f"udp:127.0.0.1:{gcs_port}", *vehicle_args))
        return f"udpin:127.0.0.1:{gcs_port}"

    try:
        yield launch
    finally:
        stop_processes(procs)


def as_wire(items):
    """The items as MISSION_ITEM_INT carries them: floats in float32 (0.3 in a file is 0.30000001 after a trip)."""
    return [tuple(str(np.float32(v)) if isinstance(v, float) else v for v in dataclasses.astuple(it)) for it in items]


def gcs(link, *args, timeout=TIMEOUT_S, cwd=None):
    return subprocess.run([sys.executable, "-m", "ground_station.cli", "--link", link, "--connect-timeout", "20",
                           *args], capture_output=True, text=True, timeout=timeout, check=False, cwd=cwd)


@pytest.mark.timeout(180)
def test_gcs_flies_a_mission_and_records_a_tlog_that_plots_and_mavlogdump_read(stack, tmp_path):
    mission = tmp_path / "square.waypoints"
    mission.write_text(SQUARE)
    link = stack()
    proc = gcs(link, "fly", str(mission), cwd=tmp_path)  # no --log: a default name, here, said where
    assert proc.returncode == 0, proc.stderr
    (tlog,) = tmp_path.glob("flight-*.tlog")
    assert "landed and disarmed" in proc.stdout and str(tlog.resolve()) in proc.stdout
    log = read_flight_log(tlog)
    err = np.linalg.norm(log.position_error_m, axis=1)
    flying = np.isfinite(err) & (log.pos_enu_m[:, 2] > 0.3)
    assert np.sqrt(np.mean(err[flying] ** 2)) < 0.05  # measured position against the reference, in flight
    assert log.pos_enu_m[:, 2].max() == pytest.approx(3.0, abs=0.1)
    assert np.linalg.norm(log.pos_enu_m[-1, :2] - [4.0, 4.0]) < 0.1  # landed at the LAND item
    texts = " ".join(s.text for s in log.status)
    assert "touchdown" in texts
    dump = subprocess.run([sys.executable, "-m", "pymavlink.tools.mavlogdump", "--types", "HEARTBEAT", str(tlog)],
                          capture_output=True, text=True, timeout=60, check=False)
    assert dump.returncode == 0 and "HEARTBEAT" in dump.stdout
    plots = gcs(link, "plot", str(tlog), "--out", str(tmp_path / "fig"))
    assert plots.returncode == 0 and len(list(tmp_path.glob("fig_*.png"))) == 3


@pytest.mark.timeout(180)
def test_a_bad_mission_is_refused_and_the_old_one_stays(stack, tmp_path):
    good, bad, back = tmp_path / "good.waypoints", tmp_path / "bad.waypoints", tmp_path / "back.waypoints"
    good.write_text(SQUARE)
    bad.write_text("QGC WPL 110\n0\t0\t4\t16\t0\t0\t0\tnan\t0\t0\t2\t1\n1\t0\t4\t183\t1\t1500\t0\t0\t0\t0\t0\t1\n")
    link = stack("--planner", "spline")  # the default, legs, flies the cusp below: it stops there
    assert gcs(link, "mission", "upload", str(good)).returncode == 0
    refused = gcs(link, "mission", "upload", str(bad))
    assert refused.returncode == 1 and "MAV_MISSION_UNSUPPORTED" in refused.stderr
    assert gcs(link, "mission", "download", str(back)).returncode == 0
    # downloaded items carry current 1 on the vehicle's current item, item 0 after an upload (mission protocol)
    expected = [dataclasses.replace(it, current=int(it.seq == 0)) for it in read_mission_file(good)]
    assert as_wire(read_mission_file(back)) == as_wire(expected)
    cusp = tmp_path / "cusp.waypoints"
    cusp.write_text("QGC WPL 110\n0\t0\t4\t16\t0\t0\t0\tnan\t0\t0\t2\t1\n1\t0\t4\t16\t0\t0\t0\tnan\t3\t0\t2\t1\n"
                    "2\t0\t4\t16\t0\t0\t0\tnan\t0\t0\t2\t1\n")
    infeasible = gcs(link, "mission", "upload", str(cusp))
    assert infeasible.returncode == 1 and "MAV_MISSION_INVALID" in infeasible.stderr
    assert "turns back" in infeasible.stderr  # the planner's reason reaches the operator


@pytest.mark.timeout(120)
def test_with_signing_required_an_unsigned_command_is_rejected_and_a_signed_one_accepted(stack):
    from ground_station.client import CommandError, Session

    link = stack("--signing-key", "open sesame", "--require-signing")
    with Session(link, timeout_s=20) as unsigned, pytest.raises(CommandError, match="no COMMAND_ACK"):
        unsigned.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, timeout_s=0.5, retries=1)
    with Session(link, signing_key=signing_key_from_passphrase("open sesame"), timeout_s=20) as signed:
        signed.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)  # raises if refused or unanswered
        signed.pump(1.5)
        assert signed.mode == "armed"


@pytest.mark.timeout(120)
def test_the_vehicle_speaks_mavlink_on_a_serial_port(stack):
    master, slave = os.openpty()
    try:
        os.set_blocking(master, False)
        stack(gcs=f"serial:{os.ttyname(slave)}:57600")
        gcs_link = new_link(255, 190)
        deadline, seen, acked = time.monotonic() + 60, set(), None
        while time.monotonic() < deadline and acked is None:
            os.write(master, mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, 8, 0, 0, 4, 3).pack(gcs_link))
            if "HEARTBEAT" in seen:
                os.write(master, mavlink.MAVLink_command_long_message(
                    1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0).pack(gcs_link))
            time.sleep(0.2)
            try:
                data = os.read(master, 65536)
            except BlockingIOError:
                continue
            for msg in gcs_link.parse_buffer(data) or []:
                seen.add(msg.get_type())
                if msg.get_type() == "COMMAND_ACK":
                    acked = msg
        assert acked is not None, f"no COMMAND_ACK; received {sorted(seen)}"
        assert acked.result == mavlink.MAV_RESULT_ACCEPTED and {"HEARTBEAT", "ATTITUDE"} <= seen
    finally:
        os.close(master)
        os.close(slave)
