"""The two processes in lockstep over MAVLink HIL on loopback: flight, determinism, failures.

Every process binds 127.0.0.1 only, runs under a timeout and is killed in ``finally``.
"""

import json
import signal
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from flightstack.estimation.noise import SensorNoise
from flightstack.link.hil import actuator_message, new_link
from flightstack.mission.wpl import load_waypoints
from flightstack.params import VehicleParams
from flightstack.trajectory.planning import plan
from sitl.batch import run_closed_loop
from sitl.server import SitlServer
from sitl.world import World

HOP = "QGC WPL 110\n0\t0\t4\t16\t0\t0\t0\tnan\t0\t0\t2\t1\n1\t0\t4\t16\t0\t0\t0\tnan\t2\t1\t2.5\t1\n"
TIMEOUT_S = 120


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start(*args):
    return subprocess.Popen([sys.executable, "-m", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def stop(*procs):
    for p in procs:
        if p.poll() is None:
            p.kill()
        p.communicate(timeout=10)


def wait_for_flight(log, rows=50, timeout_s=60.0):
    """Until the sitl's truth log has ``rows`` ticks: the two processes are flying."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if log.exists() and log.read_text().count("\n") > rows:
            return
        time.sleep(0.05)
    raise AssertionError("the processes did not start flying")


def finish(vehicle, sitl):
    """Both processes to their end: (vehicle stdout, vehicle stderr, sitl stderr); always stopped."""
    try:
        out, err = vehicle.communicate(timeout=TIMEOUT_S)
        _, s_err = sitl.communicate(timeout=TIMEOUT_S)
    finally:
        stop(vehicle, sitl)
    return out, err, s_err


@pytest.fixture
def hop(tmp_path):
    path = tmp_path / "hop.waypoints"
    path.write_text(HOP)
    return path


def serve(port, mission, log, *extra):
    return start("sitl.cli", "serve", "--port", str(port), "--mission", str(mission), "--log", str(log), *extra)


def fly(port, mission, *extra):
    return start("flightstack.cli", "run", "--mission", str(mission), "--planner", "linear", "--time", "3",
                 "--autostart", "--sitl", f"127.0.0.1:{port}", "--settle", "1", *extra)


def test_a_mission_from_the_ground_takes_off_flies_hovers_and_lands(tmp_path, hop):
    port, log, onboard = free_port(), tmp_path / "truth.csv", tmp_path / "onboard.csv"
    sitl = serve(port, hop, log)
    vehicle = fly(port, hop, "--json", "--log", str(onboard))
    v_out, v_err, s_err = finish(vehicle, sitl)
    assert vehicle.returncode == 0, v_err
    assert sitl.returncode == 0 and "the vehicle finished" in s_err, s_err
    summary = json.loads(v_out)
    assert summary["reason"] == "landed and disarmed"
    events = [e["event"].split(":")[0] for e in summary["events"]]
    assert [e for e in events if not e.startswith("reached")] == [
        "arm", "start mission", "takeoff done", "start mission", "mission done", "land", "touchdown"]
    assert [e for e in events if e.startswith("reached")] == ["reached item 0", "reached item 1"]
    assert summary["rmse_m"] < 0.05
    truth = np.loadtxt(log, delimiter=",", skiprows=1)
    assert truth[0, 3] == 0.0 and np.all(truth[0, 14:18] == 0.0)  # it started on the ground, rotors stopped
    top = truth[:, 3].argmax()
    assert truth[top, 3] == pytest.approx(2.5, abs=0.05)  # it flew to the last waypoint's altitude
    assert truth[-1, 3] == 0.0 and np.all(truth[-40:, 3] == 0.0)  # it ended resting on the ground
    assert np.linalg.norm(truth[-1, 1:3] - [2.0, 1.0]) < 0.05  # below the last waypoint
    header, *rows = onboard.read_text().splitlines()
    assert header.split(",")[1] == "mode"
    last = rows[-1].split(",")
    assert last[1] == "disarmed" and [float(v) for v in last[8:12]] == [0.0] * 4  # its last answer: motors stopped


def test_the_two_processes_fly_a_mission_to_the_end_and_match_the_in_process_loop(tmp_path, hop):
    """Both start hovering at the first waypoint, as the in-process loop does: the same trajectory to 1e-9 m."""
    port, log = free_port(), tmp_path / "truth.csv"
    sitl = serve(port, hop, log, "--airborne")
    vehicle = fly(port, hop, "--json", "--airborne")
    v_out, v_err, s_err = finish(vehicle, sitl)
    assert vehicle.returncode == 0, v_err
    assert sitl.returncode == 0 and "the vehicle finished" in s_err, s_err
    assert '"reason": "mission complete"' in v_out
    truth = np.loadtxt(log, delimiter=",", skiprows=1)

    # the same flight in process, through the same message codec: the same trajectory
    p = VehicleParams()
    traj = plan("linear", load_waypoints(hop).positions, p, time_s=3.0).trajectory
    batch = run_closed_loop("successive", traj, p, noise=SensorNoise(), seed=0, settle_s=1.0, through_link=True)
    n = min(len(truth), len(batch.pos_m))
    assert n > 900
    assert np.array_equal(truth[:n, 0], np.round(batch.time_s[:n] * 1e6))
    assert np.abs(truth[:n, 1:4] - batch.pos_m[:n]).max() < 1e-9


@pytest.mark.parametrize("killed, mode", [("sitl", "lockstep"), ("vehicle", "lockstep"),
                                          pytest.param("vehicle", "realtime", marks=pytest.mark.exclusive)])
def test_killing_one_process_mid_flight_is_noticed_by_the_other(tmp_path, hop, killed, mode):
    """The vehicle's sensor-loss failsafe; the sitl reporting the silent vehicle and stopping (lockstep) or
    holding the last command to the end of its duration (real time)."""
    port, log = free_port(), tmp_path / "t.csv"
    extra = ["--realtime", "--duration", "6", "--timeout", "0.5"] if mode == "realtime" else ["--timeout", "1"]
    sitl = serve(port, hop, log, *extra)
    vehicle = fly(port, hop, "--sensor-timeout", "1")
    victim, survivor = (sitl, vehicle) if killed == "sitl" else (vehicle, sitl)
    try:
        wait_for_flight(log)
        victim.kill()
        _, err = survivor.communicate(timeout=TIMEOUT_S)
    finally:
        stop(vehicle, sitl)
    assert "Traceback" not in err
    if killed == "sitl":
        assert vehicle.returncode == 3 and "failsafe: no sensors" in err and "motors stopped" in err
    elif mode == "lockstep":
        assert sitl.returncode == 1 and "no actuator answer" in err and "stopped answering" in err
    else:
        assert sitl.returncode == 0 and "holding the last command" in err and "duration reached" in err
        assert np.loadtxt(log, delimiter=",", skiprows=1)[-1, 0] >= 5.99e6  # it kept simulating to the end


@pytest.mark.exclusive
@pytest.mark.parametrize("frozen", ["both", "sitl"])
def test_a_pause_of_the_whole_machine_is_not_a_sensor_loss_but_a_frozen_simulator_is(tmp_path, hop, frozen):
    """Both processes frozen three times for twice their timeouts (a suspended laptop, a migrated virtual machine:
    the wall clock runs on) fly on when they resume, the vehicle first, neither reporting the other silent; the sitl alone
    frozen as long is a sensor loss to the vehicle, which fails safe. A long real-time run once ended in the
    failsafe after such a pause: the vehicle judged the silence on the wall clock before reading its socket."""
    port, log = free_port(), tmp_path / "t.csv"
    sitl = serve(port, hop, log, "--realtime", "--duration", "60", "--timeout", "1")
    vehicle = fly(port, hop, "--sensor-timeout", "1", "--json")
    frozen_procs = [vehicle, sitl] if frozen == "both" else [sitl]
    try:
        wait_for_flight(log)
        for _ in range(3 if frozen == "both" else 1):  # each caught the old code in about half the runs
            for p in frozen_procs:
                p.send_signal(signal.SIGSTOP)
            time.sleep(2.0)
            for p in frozen_procs:
                p.send_signal(signal.SIGCONT)
            time.sleep(0.5)
        out, err, s_err = finish(vehicle, sitl)
    finally:
        for p in frozen_procs:
            if p.poll() is None:
                p.send_signal(signal.SIGCONT)  # so that stop() can end it
        stop(vehicle, sitl)
    assert "Traceback" not in err + s_err
    if frozen == "both":
        assert vehicle.returncode == 0 and "failsafe" not in err, err
        assert json.loads(out)["reason"] == "landed and disarmed" and "holding the last command" not in s_err, s_err
        assert "the vehicle finished" in s_err
    else:
        assert vehicle.returncode == 3 and "failsafe: no sensors for 1 s" in err, err


class FakeVehicle:
    """Answers the server's samples with crafted HIL_ACTUATOR_CONTROLS: late, duplicated or not at all."""

    def __init__(self, port, misbehave):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(5)
        self.mav, self.port, self.misbehave = new_link(1, 1), port, misbehave

    def send(self, msg):
        self.sock.sendto(msg.pack(self.mav), ("127.0.0.1", self.port))

    def run(self, ticks):
        hb = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_QUADROTOR, 0, 0, 0, mavlink.MAV_STATE_STANDBY, 3)
        self.send(hb)
        history = []
        for k in range(ticks):
            data, _ = self.sock.recvfrom(65536)
            t = self.mav.parse_buffer(data)[0].time_usec
            answer = actuator_message(np.full(4, 196.25), 296.2, t, armed=True, lockstep=True)
            if self.misbehave == "late" and len(history) >= 2:  # an answer to an older sample than the last
                self.send(actuator_message(np.full(4, 100.0), 296.2, history[-2], armed=True, lockstep=True))
            if self.misbehave == "missing" and k == ticks - 1:
                return
            self.send(answer)
            if self.misbehave == "duplicate":
                self.send(answer)
            history.append(t)
        self.send(mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_QUADROTOR, 0, 0, 0, mavlink.MAV_STATE_POWEROFF, 3))


@pytest.mark.parametrize("misbehave", ["late", "duplicate", "missing"])
def test_late_duplicate_and_missing_answers_are_handled_as_documented(misbehave):
    world = World(VehicleParams(), (0.0, 0.0, 2.0), noise=SensorNoise.off())
    server = SitlServer(world, port=0, timeout_s=0.5, connect_timeout_s=5)
    fake = FakeVehicle(server.port, misbehave)
    thread = threading.Thread(target=fake.run, args=(20,), daemon=True)
    thread.start()
    try:
        stats = server.serve()
    finally:
        server.close()
        thread.join(timeout=10)
        fake.sock.close()
    if misbehave == "late":  # stale answers are counted and ignored: the plant keeps hovering
        assert stats.late == 18 and stats.duplicates == 0 and stats.ticks == 20
        assert abs(world.plant.pos[2] - 2.0) < 1e-3
    elif misbehave == "duplicate":
        assert stats.duplicates == 20 and stats.ticks == 20 and stats.reason == "the vehicle finished"
    else:  # no answer to the 20th sample: reported, then the server stops
        assert stats.ticks == 19 and stats.timeouts == 1 and "stopped answering" in stats.reason
        assert any("no actuator answer" in e for e in stats.events)


@pytest.mark.exclusive
@pytest.mark.parametrize("vehicle_clock", ["sensors", "own"])
def test_in_real_time_the_mission_takes_its_own_duration_and_the_timing_is_reported(tmp_path, hop, vehicle_clock):
    """The sitl on the wall clock; the vehicle answering each sample as it comes, or ticking on its own clock."""
    port = free_port()
    sitl = serve(port, hop, tmp_path / "t.csv", "--realtime", "--duration", "30", "--airborne")
    vehicle = fly(port, hop, "--json", "--airborne", *(["--realtime"] if vehicle_clock == "own" else []))
    out, err, s_err = finish(vehicle, sitl)
    assert vehicle.returncode == 0, err
    summary = json.loads(out)
    assert summary["flown_s"] == pytest.approx(4.0, abs=0.01) and summary["wall_s"] >= 3.9  # not faster than life
    assert sitl.returncode == 0 and "the vehicle finished" in s_err
    assert "period error p50" in s_err and "overruns" in s_err
    if vehicle_clock == "own":
        assert summary["timing"]["ticks"] > 500 and summary["ticks"] > 500


def test_the_controller_and_the_flight_settings_come_from_the_config_file_and_flags_win(tmp_path, hop):
    config = tmp_path / "vehicle.toml"
    config.write_text('[loop]\ncontroller = "geometric"\ndelay_compensation = false\n[flight]\nsettle_s = 0.5\n')
    port = free_port()
    sitl = serve(port, hop, tmp_path / "t.csv", "--airborne")
    vehicle = start("flightstack.cli", "run", "--mission", str(hop), "--planner", "linear", "--time", "3",
                    "--autostart", "--sitl", f"127.0.0.1:{port}", "--airborne", "--config", str(config),
                    "--delay-comp", "on", "--json")
    out, err, _ = finish(vehicle, sitl)
    assert vehicle.returncode == 0, err
    summary = json.loads(out)
    assert summary["controller"] == "geometric" and summary["delay_compensation"] is True
    assert summary["flown_s"] == pytest.approx(3.5, abs=0.01)  # 3 s of mission and the file's 0.5 s of hover


def test_before_the_first_sample_the_vehicle_waits_for_the_simulator_beyond_its_sensor_timeout(tmp_path, hop):
    """A simulator that comes up later than the sensor-loss timeout (a cold start compiling its kernels) is waited
    for, with a line that says so; the flight then flies as usual."""
    port, log = free_port(), tmp_path / "truth.csv"
    vehicle = fly(port, hop, "--sensor-timeout", "1", "--json")
    sitl = None
    try:
        time.sleep(2.5)  # longer than the sensor timeout
        assert vehicle.poll() is None, vehicle.communicate()[1]
        sitl = serve(port, hop, log)
        v_out, v_err, _ = finish(vehicle, sitl)
    finally:
        stop(*(p for p in (vehicle, sitl) if p is not None))
    assert vehicle.returncode == 0, v_err
    assert f"waiting for the simulator's sensors at 127.0.0.1:{port}" in v_err
    assert json.loads(v_out)["reason"] == "landed and disarmed"


def test_a_simulator_that_never_comes_is_given_up_after_the_startup_timeout(hop):
    port = free_port()
    vehicle = fly(port, hop, "--sensor-timeout", "0.5", "--startup-timeout", "2")
    t0 = time.monotonic()
    try:
        _, err = vehicle.communicate(timeout=30)
    finally:
        stop(vehicle)
    waited_s = time.monotonic() - t0
    assert vehicle.returncode == 3 and "Traceback" not in err
    assert f"no sensors from the simulator at 127.0.0.1:{port} within 2 s" in err and "sitl serve" in err
    assert waited_s > 2.0  # it waited the startup timeout, not the sensor timeout


@pytest.mark.parametrize("flag", ["--startup-timeout", "--sensor-timeout"])
def test_a_timeout_that_is_not_positive_is_refused(hop, flag):
    vehicle = fly(free_port(), hop, flag, "0")
    _, err = vehicle.communicate(timeout=30)
    assert vehicle.returncode == 2 and f"{flag} must be positive" in err


def test_fly_both_reports_a_simulator_that_exits_before_it_is_ready_at_once():
    from sitl.processes import fly_both

    t0 = time.monotonic()
    with pytest.raises(RuntimeError, match=r"sitl serve exited with status 2 before it was ready:(.|\n)*--rate"):
        fly_both(["--rate", "-1"], ["--scenario", "spiral", "--autostart"], timeout_s=60)
    assert time.monotonic() - t0 < 20  # not the vehicle's startup timeout, nor the flight's
