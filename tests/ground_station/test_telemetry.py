"""Telemetry logs: a synthetic flight written with TlogWriter from the vehicle's encoders, read back as a FlightLog."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from flightstack.link import telemetry as tm
from flightstack.messages import FlatSample, Reference, State
from ground_station.telemetry import FlightLog, TelemetryLogError, TlogWriter, read_flight_log

RATE_HZ = 50
DURATION_S = 4.0
RADIUS_M, HEIGHT_M, OMEGA_RAD_S = 2.0, 1.5, 1.0
WALL_T0_USEC = 1_700_000_000_000_000
VEHICLE, GCS = 1, 255
LONG_TEXT = "Mission uploaded: 12 waypoints, spline planner, 4.0 m/s cruise, feasible; ready"  # 80 chars


def circle(t):
    """Reference circle, world ENU [m], [m/s], [m/s^2]."""
    c, s = np.cos(OMEGA_RAD_S * t), np.sin(OMEGA_RAD_S * t)
    pos = np.array([RADIUS_M * c, RADIUS_M * s, HEIGHT_M + 0 * t])
    vel = np.array([-RADIUS_M * OMEGA_RAD_S * s, RADIUS_M * OMEGA_RAD_S * c, 0 * t])
    acc = np.array([-RADIUS_M * OMEGA_RAD_S**2 * c, -RADIUS_M * OMEGA_RAD_S**2 * s, 0 * t])
    return pos, vel, acc


def known_error(t):
    """The flown position minus the reference [m], world ENU."""
    return np.array([0.01 * math.sin(3.0 * t), -0.02 * math.cos(2.0 * t), 0.005])


def rotor_speeds(t):
    return np.array([400.0 + 10 * math.sin(t), 401.0, 402.0 - 5 * math.cos(t), 403.5])


def reference_at(t) -> Reference:
    pos, vel, acc = circle(t)
    z3 = np.zeros(3)
    sample = FlatSample(t=t, pos=pos, vel=vel, acc=acc, jerk=z3, snap=z3, yaw=0.0, yaw_rate=0.0, yaw_acc=0.0)
    return Reference(sample=sample, euler=np.array([0.0, 0.0, 0.1 * t]), euler_rate=np.array([0.0, 0.0, 0.1]),
                     euler_acc=z3, body_rate=np.array([0.0, 0.0, 0.1]), body_acc=z3, thrust=5.0, thrust_rate=0.0,
                     thrust_acc=0.0, torque=z3, rotor_speed_sq=np.ones(4), rotor_speed=np.ones(4))


def state_at(t) -> State:
    pos, vel, _ = circle(t)
    return State(time_usec=round(t * 1e6), pos=pos + known_error(t), vel=vel,
                 euler=np.array([0.02 * math.sin(t), -0.01, 0.1 * t]), euler_rate=np.zeros(3),
                 body_rate=np.array([0.0, 0.0, 0.1]))


def write_flight(path, *, reference_every: int = 1, reference_gap_s: tuple[float, float] | None = None) -> dict:
    """A 4 s circle at 50 Hz with heartbeats, status texts and mission progress; returns what was written."""
    vehicle = mavlink.MAVLink(None, srcSystem=VEHICLE, srcComponent=1)
    written = {"t": [], "pos": [], "ref_t": [], "ref": [], "rpy": [], "rotors": []}
    with TlogWriter(path, system_id=GCS) as log:
        def send(msg, t):
            msg.pack(vehicle)  # as received from the vehicle: written with its own bytes
            log.write(msg, WALL_T0_USEC + round(t * 1e6 / 3))  # wall clock: lockstep ran 3x real time

        n = round(DURATION_S * RATE_HZ)
        for k in range(n):
            t = k / RATE_HZ
            ms = k * 1000 // RATE_HZ
            if k % RATE_HZ == 0:
                base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if k else 0)
                send(tm.heartbeat(base, 3 + k // RATE_HZ, mavlink.MAV_STATE_ACTIVE), t)
                # the ground station's own heartbeat, from another system: not the vehicle's
                log.write(mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID,
                                                            0, 0, 0, 3), WALL_T0_USEC + round(t * 1e6 / 3))
                send(mavlink.MAVLink_mission_current_message(k // RATE_HZ, 4), t)
            if k == 10:
                for chunk in tm.statustext(mavlink.MAV_SEVERITY_INFO, LONG_TEXT, chunk_id=9):
                    send(chunk, t)
            if k == 100:
                (short,) = tm.statustext(mavlink.MAV_SEVERITY_WARNING, "Wind gust")
                send(short, t)
            state = state_at(t)
            send(tm.local_position_ned(ms, state), t)
            written["t"].append(ms / 1000)
            written["pos"].append(state.pos)
            in_gap = reference_gap_s is not None and reference_gap_s[0] <= t < reference_gap_s[1]
            if k % reference_every == 0 and not in_gap:
                send(tm.position_target_local_ned(ms, reference_at(t)), t)
                written["ref_t"].append(ms / 1000)
                written["ref"].append(reference_at(t).sample.pos)
            att = tm.attitude(ms, state)
            send(att, t)
            written["rpy"].append((att.roll, att.pitch, att.yaw))
            if k % 5 == 0:
                send(tm.actuator_output_status(round(t * 1e6), rotor_speeds(t)), t)
                written["rotors"].append((t, rotor_speeds(t)))
    return {key: value for key, value in written.items()}


def f32(a):
    return np.asarray(a, dtype=np.float32).astype(float)


@pytest.mark.timeout(60)
def test_circle_round_trip(tmp_path):
    path = tmp_path / "circle.tlog"
    w = write_flight(path)
    log = read_flight_log(path)
    assert isinstance(log, FlightLog) and log.system_id == VEHICLE
    np.testing.assert_array_equal(log.time_s, np.array(w["t"]))
    assert log.time_s[-1] == pytest.approx(DURATION_S - 1 / RATE_HZ)  # vehicle time, not the 3x faster wall clock
    np.testing.assert_array_equal(log.pos_enu_m, f32(w["pos"]))
    np.testing.assert_array_equal(log.ref_pos_enu_m, f32(w["ref"]))  # same times: the references themselves
    expected_error = np.array([known_error(t) for t in w["t"]])
    np.testing.assert_allclose(log.position_error_m, expected_error, atol=1e-6)  # float32 at ~2 m
    np.testing.assert_array_equal(log.attitude_rpy_rad, f32(w["rpy"]))
    np.testing.assert_array_equal(log.attitude_time_s, np.array(w["t"]))
    np.testing.assert_array_equal(log.rotor_speed_rad_s, f32([r for _, r in w["rotors"]]))
    np.testing.assert_allclose(log.rotor_time_s, [t for t, _ in w["rotors"]], atol=1e-9)
    # the vehicle's heartbeats only, 1 Hz; armed from the second one. Each was written just before the
    # tick's position, so it takes the vehicle time of the tick before (the first: the log's first time)
    assert log.heartbeat_time_s.tolist() == [0.0, 0.98, 1.98, 2.98]
    assert log.custom_mode.tolist() == [3, 4, 5, 6]
    assert log.armed.tolist() == [False, True, True, True]
    assert set(log.system_status.tolist()) == {mavlink.MAV_STATE_ACTIVE}
    assert log.mission_seq.tolist() == [0, 1, 2, 3]
    assert log.mission_time_s.tolist() == [0.0, 0.98, 1.98, 2.98]
    # status lines with the vehicle time of the message before them, the 80-char text joined from 2 chunks
    assert [(s.time_s, s.severity, s.text) for s in log.status] == [
        (pytest.approx(0.18), mavlink.MAV_SEVERITY_INFO, LONG_TEXT),
        (pytest.approx(1.98), mavlink.MAV_SEVERITY_WARNING, "Wind gust")]
    assert log.skipped_records == 0
    with pytest.raises(ValueError):
        log.pos_enu_m[0, 0] = 1.0  # read-only


@pytest.mark.timeout(60)
def test_reference_at_a_lower_rate_is_interpolated_and_gaps_stay_empty(tmp_path):
    path = tmp_path / "sparse.tlog"
    w = write_flight(path, reference_every=2, reference_gap_s=(1.0, 2.5))
    log = read_flight_log(path, max_reference_gap_s=0.5)
    ref_t, ref = np.array(w["ref_t"]), f32(w["ref"])
    t = log.time_s
    # at the reference times: the reference; half-way between two: their mean
    at_ref = np.isin(t, ref_t)
    np.testing.assert_array_equal(log.ref_pos_enu_m[at_ref], ref)
    k = int(np.flatnonzero(np.isclose(t, 0.54))[0])  # between the references at 0.52 and 0.56 s
    i = int(np.flatnonzero(np.isclose(ref_t, 0.52))[0])
    assert ref_t[i + 1] == pytest.approx(0.56)
    np.testing.assert_allclose(log.ref_pos_enu_m[k], 0.5 * (ref[i] + ref[i + 1]), rtol=0, atol=1e-12)
    # the 1.5 s gap is longer than 0.5 s: no reference inside it
    inside = (t > ref_t[ref_t < 1.0].max()) & (t < ref_t[ref_t >= 2.5].min())  # 0.98 s .. 2.52 s
    assert inside.sum() > 50 and np.all(np.isnan(log.ref_pos_enu_m[inside]))
    outside = ~inside
    assert np.all(np.isfinite(log.ref_pos_enu_m[outside][:-1]))  # the last position is after the last reference
    assert np.all(np.isnan(log.ref_pos_enu_m[-1]))


@pytest.mark.timeout(120)
def test_mavlogdump_reads_the_log(tmp_path):
    path = tmp_path / "circle.tlog"
    write_flight(path)
    out = subprocess.run([sys.executable, "-m", "pymavlink.tools.mavlogdump", str(path)], capture_output=True,
                         text=True, timeout=100, check=True).stdout
    for kind in ("HEARTBEAT", "LOCAL_POSITION_NED", "POSITION_TARGET_LOCAL_NED", "ATTITUDE", "ACTUATOR_OUTPUT_STATUS",
                 "STATUSTEXT", "MISSION_CURRENT"):
        assert kind in out, kind
    lines = [line for line in out.splitlines() if "LOCAL_POSITION_NED" in line]
    assert len(lines) == round(DURATION_S * RATE_HZ)
    # the circle's start, NED: x (north) = 0 - 0.02, y (east) = 2 + 0, z = -(1.5 + 0.005), vx = 2 m/s north
    fields = dict(item.split(" : ") for item in lines[0].split("{", 1)[1].rstrip("}").split(", "))
    assert float(fields["x"]) == pytest.approx(-0.02, abs=1e-7)
    assert float(fields["y"]) == pytest.approx(2.0, abs=1e-7)
    assert float(fields["z"]) == pytest.approx(-1.505, abs=1e-7)
    assert float(fields["vx"]) == pytest.approx(2.0, abs=1e-7)


@pytest.mark.timeout(60)
def test_corrupt_and_truncated_records_are_skipped(tmp_path):
    path = tmp_path / "circle.tlog"
    write_flight(path)
    data = bytearray(path.read_bytes())
    good = read_flight_log(path)
    data[200] ^= 0xFF  # inside an early packet: its checksum fails
    bad = tmp_path / "bad.tlog"
    bad.write_bytes(bytes(data[:-7]))  # and the last record cut short
    log = read_flight_log(bad)
    assert 1 <= log.skipped_records <= 3
    assert good.time_s.size - 2 <= log.time_s.size <= good.time_s.size


@pytest.mark.timeout(30)
def test_missing_empty_and_positionless_logs(tmp_path):
    with pytest.raises(TelemetryLogError, match="does not exist"):
        read_flight_log(tmp_path / "nope.tlog")
    empty = tmp_path / "empty.tlog"
    empty.write_bytes(b"")
    with pytest.raises(TelemetryLogError, match="no MAVLink messages"):
        read_flight_log(empty)
    garbage = tmp_path / "garbage.tlog"
    garbage.write_bytes(bytes(range(256)) * 8)
    with pytest.raises(TelemetryLogError, match="no MAVLink messages"):
        read_flight_log(garbage)
    with pytest.raises(TelemetryLogError, match="cannot read"):
        read_flight_log(tmp_path)  # a folder
    beats = tmp_path / "beats.tlog"
    with TlogWriter(beats, system_id=VEHICLE) as log:
        for k in range(3):
            log.write(tm.heartbeat(0, 0, mavlink.MAV_STATE_STANDBY), WALL_T0_USEC + k * 1_000_000)
    with pytest.raises(TelemetryLogError, match="no LOCAL_POSITION_NED"):
        read_flight_log(beats)
    assert issubclass(TelemetryLogError, ValueError)


@pytest.mark.timeout(30)
def test_writer_records_and_errors(tmp_path):
    path = tmp_path / "raw.tlog"
    hb = tm.heartbeat(0, 0, mavlink.MAV_STATE_STANDBY)
    raw = tm.extended_sys_state(1).pack(mavlink.MAVLink(None, srcSystem=3, srcComponent=1))
    writer = TlogWriter(path, system_id=7)
    writer.write(hb, 1234)
    writer.write(raw, 5678)
    writer.close()
    data = path.read_bytes()
    assert data[:8] == (1234).to_bytes(8, "big")
    first = data[8:8 + len(hb.get_msgbuf())]
    assert first[0] == 0xFD and first[5] == 7  # MAVLink 2, packed from the writer's system id
    assert data[-len(raw) - 8:-len(raw)] == (5678).to_bytes(8, "big") and data.endswith(bytes(raw))
    assert writer.closed
    with pytest.raises(ValueError, match="closed"):
        writer.write(hb, 1)
    with pytest.raises(TelemetryLogError, match="for writing"):
        TlogWriter(tmp_path / "no" / "such" / "dir.tlog")
    with TlogWriter(tmp_path / "x.tlog") as w2, pytest.raises(ValueError, match="MAVLink packet"):
        w2.write(b"hello", 0)


@pytest.mark.timeout(30)
def test_two_vehicles_in_one_log_are_kept_apart(tmp_path):
    path = tmp_path / "two.tlog"
    links = {sysid: mavlink.MAVLink(None, srcSystem=sysid, srcComponent=1) for sysid in (1, 2)}
    with TlogWriter(path) as log:
        for k in range(10):
            for sysid, link in links.items():
                state = State(time_usec=0, pos=np.array([float(sysid), 0.0, float(k)]), vel=np.zeros(3),
                              euler=np.zeros(3), euler_rate=np.zeros(3), body_rate=np.zeros(3))
                for msg in (tm.heartbeat(0, sysid, mavlink.MAV_STATE_ACTIVE), tm.local_position_ned(k * 20, state)):
                    msg.pack(link)
                    log.write(msg, WALL_T0_USEC + k)
            (text,) = tm.statustext(mavlink.MAV_SEVERITY_INFO, f"vehicle 2 line {k}")
            text.pack(links[2])
            log.write(text, WALL_T0_USEC + k)
    first = read_flight_log(path)
    assert first.system_id == 1
    assert first.pos_enu_m[:, 0].tolist() == [1.0] * 10 and first.pos_enu_m[:, 2].tolist() == list(range(10))
    assert first.custom_mode.tolist() == [1] * 10 and first.status == ()
    second = read_flight_log(path, system_id=2)
    assert second.pos_enu_m[:, 0].tolist() == [2.0] * 10
    assert second.custom_mode.tolist() == [2] * 10
    assert [s.text for s in second.status] == [f"vehicle 2 line {k}" for k in range(10)]
    with pytest.raises(TelemetryLogError, match="system 3"):
        read_flight_log(path, system_id=3)
