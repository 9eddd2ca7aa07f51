"""The sitl boundary's messages: both directions, through real MAVLink 2 bytes."""

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink

from flightstack.estimation.noise import SensorNoise
from flightstack.link import hil_codec
from flightstack.link.hil import (
    HIL_SENSOR_UPDATED_FIELDS,
    LOCKSTEP_FLAG,
    HilLink,
    actuator_message,
    battery_message,
    battery_status,
    encode,
    gps_fix,
    gps_message,
    new_link,
    odometry_covariances,
    rotor_command,
    sensor_data,
    sensor_messages,
)
from flightstack.messages import BaroSample, BatteryStatus, GpsFix, SensorData
from flightstack.model.attitude import quat_from_euler

SITL, VEHICLE = new_link(1, 200), new_link(1, 1)
NOISE = SensorNoise()
COV = odometry_covariances(NOISE)
W_MAX = 296.2


def wire(msg, sender=SITL, receiver=VEHICLE):
    """Encode to bytes as the sender would, decode as the receiver would."""
    out = receiver.parse_buffer(msg.pack(sender))
    assert out and len(out) == 1
    return out[0]


def sample(euler=(0.1, -0.2, 0.7), vel=(1.0, -2.0, 0.5)):
    return SensorData(123_456, np.array([0.01, -0.02, 0.3]), np.array([0.5, -0.4, 9.7]), np.array([1.0, 2.0, 3.0]),
                      np.asarray(vel, float), quat_from_euler(np.asarray(euler, float)), np.array([0.2, -0.1, 0.05]))


vec = st.lists(st.floats(-50, 50), min_size=3, max_size=3).map(np.array)
angles = st.tuples(st.floats(-1.4, 1.4), st.floats(-1.4, 1.4), st.floats(-3.1, 3.1))


@given(pos=vec, vel=vec, rate=vec, euler=angles)
def test_a_sample_survives_the_wire_to_float32_precision(pos, vel, rate, euler):
    s = SensorData(10_000, rate * 0.1, vel * 0.2, pos, vel, quat_from_euler(np.array(euler)), rate * 0.1)
    hil, odo = (wire(m) for m in sensor_messages(s, COV))
    back = sensor_data(hil, odo)
    assert back.time_usec == s.time_usec
    for f in ("gyro", "accel", "pos", "vel", "body_rate"):
        assert np.allclose(getattr(back, f), getattr(s, f), rtol=1e-6, atol=1e-5), f
    assert abs(abs(np.dot(back.quat, s.quat)) - 1.0) < 1e-6


def test_fields_mean_what_common_xml_says():
    s = sample(euler=(0.0, 0.0, 0.0), vel=(1.0, 0.0, 0.0))  # nose east, flying east
    hil, odo = (wire(m) for m in sensor_messages(s, COV))
    assert hil.fields_updated == HIL_SENSOR_UPDATED_FIELDS
    assert hil.zacc == pytest.approx(-9.7, rel=1e-6)  # FRD: specific force up reads negative z
    assert (odo.frame_id, odo.child_frame_id) == (mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_BODY_FRD)
    assert (odo.x, odo.y, odo.z) == pytest.approx((2.0, 1.0, -3.0))  # NED: north, east, down
    assert odo.vx == pytest.approx(1.0) and abs(odo.vy) < 1e-6  # body FRD: straight ahead
    # nose east: yaw of 90 degrees in NED, i.e. q = (cos 45, 0, 0, sin 45)
    assert np.allclose(odo.q, [math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)], atol=1e-6)
    pose_var, vel_var = (np.array(cov)[[0, 6, 11, 15, 18, 20]] for cov in (odo.pose_covariance,
                                                                          odo.velocity_covariance))  # the diagonal
    assert np.allclose(pose_var, [1e-4] * 3 + [math.radians(0.5) ** 2] * 3, rtol=1e-5)
    assert np.allclose(vel_var, [0.05**2] * 3 + [1e-4] * 3, rtol=1e-5)


def test_mismatched_or_misframed_odometry_is_refused():
    hil, odo = (wire(m) for m in sensor_messages(sample(), COV))
    later = wire(sensor_messages(SensorData(**{**sample().__dict__, "time_usec": 999}), COV)[1])
    with pytest.raises(ValueError, match="do not match"):
        sensor_data(hil, later)
    odo.child_frame_id = mavlink.MAV_FRAME_BODY_FLU if hasattr(mavlink, "MAV_FRAME_BODY_FLU") else 99
    with pytest.raises(ValueError, match="BODY_FRD"):
        sensor_data(hil, odo)


def test_actuator_commands_round_trip_and_carry_the_answered_time():
    w = np.array([150.0, 200.0, 250.0, 296.2])
    msg = wire(actuator_message(w, W_MAX, 123_456, armed=True, lockstep=True), VEHICLE, SITL)
    assert msg.time_usec == 123_456 and msg.flags & LOCKSTEP_FLAG
    assert msg.mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    back, armed = rotor_command(msg, W_MAX)
    assert armed and np.allclose(back, w, rtol=1e-6) and all(c == 0 for c in msg.controls[4:])


def test_disarmed_means_motors_stopped_and_bad_controls_are_refused():
    msg = wire(actuator_message(np.full(4, 200.0), W_MAX, 0, armed=False, lockstep=False), VEHICLE, SITL)
    back, armed = rotor_command(msg, W_MAX)
    assert not armed and not np.any(back) and not msg.flags & LOCKSTEP_FLAG
    bad = mavlink.MAVLink_hil_actuator_controls_message(0, [1.5] + [0.0] * 15, mavlink.MAV_MODE_FLAG_SAFETY_ARMED, 1)
    with pytest.raises(ValueError, match="outside"):
        rotor_command(wire(bad, VEHICLE, SITL), W_MAX)
    with pytest.raises(ValueError, match="finite"):
        actuator_message(np.array([1.0, np.nan, 1.0, 1.0]), W_MAX, 0, armed=True, lockstep=True)


def test_magnetometer_and_barometer_travel_in_hil_sensor_with_their_bits():
    plain = sensor_messages(sample(), COV)[0]
    assert plain.fields_updated == HIL_SENSOR_UPDATED_FIELDS  # nothing new of them: their bits clear
    back = sensor_data(*(wire(m) for m in sensor_messages(sample(), COV)))
    assert back.mag is None and back.baro is None
    s = dataclasses.replace(sample(), mag=np.array([0.2, 0.05, -0.4]), baro=BaroSample(955.25, 488.5, 11.75))
    hil, odo = (wire(m) for m in sensor_messages(s, COV))
    # common.xml HIL_SENSOR_UPDATED_FLAGS: 6-8 mag, 9 abs_pressure, 11 pressure_alt, 12 temperature
    assert hil.fields_updated == 0b111111 | 0b111 << 6 | 1 << 9 | 1 << 11 | 1 << 12
    assert (hil.xmag, hil.ymag, hil.zmag) == pytest.approx((0.2, -0.05, 0.4))  # FRD
    assert (hil.abs_pressure, hil.pressure_alt, hil.temperature) == (955.25, 488.5, 11.75)
    back = sensor_data(hil, odo)
    assert back.mag == pytest.approx([0.2, 0.05, -0.4]) and back.baro == BaroSample(955.25, 488.5, 11.75)


def test_a_gps_fix_survives_hil_gps():
    fix = GpsFix(1_234_567, 3, 47.3977421, 8.5455941, 498.25, np.array([3.0, 4.0, -0.5]), 0.8, 1.2, 12)
    msg = wire(gps_message(fix))
    # NED velocity in cm/s, course from north towards east: east 3, north 4 -> atan2(3, 4) = 36.87 deg
    assert (msg.vn, msg.ve, msg.vd, msg.vel, msg.cog) == (400, 300, 50, 500, 3687)
    assert (msg.lat, msg.lon, msg.alt, msg.eph, msg.epv) == (473977421, 85455941, 498250, 80, 120)
    back = gps_fix(msg)
    assert (back.time_usec, back.fix_type, back.satellites) == (1_234_567, 3, 12)
    assert back.vel == pytest.approx([3.0, 4.0, -0.5]) and back.alt_m == 498.25
    assert (back.lat_deg, back.lon_deg) == pytest.approx((47.3977421, 8.5455941), abs=1e-9)
    still = wire(gps_message(dataclasses.replace(fix, vel=np.zeros(3))))
    assert still.cog == 65535  # common.xml: UINT16_MAX if unknown


def test_battery_status_carries_each_cell_and_clients_sum_them():
    status = BatteryStatus(0, 11.52, 4.37, 123.4, 5555.0, 0.734, 3)
    msg = wire(battery_message(status))
    assert list(msg.voltages) == [3840, 3840, 3840] + [65535] * 7
    assert (msg.current_battery, msg.current_consumed, msg.energy_consumed, msg.battery_remaining) == (437, 123, 56, 73)
    back = battery_status(msg, 42)
    assert (back.time_usec, back.cells, back.voltage_v, back.current_a) == (42, 3, 11.52, 4.37)
    with pytest.raises(ValueError, match="cells"):
        battery_message(dataclasses.replace(status, cells=0))


def _stream(link: HilLink | None, mav=None) -> list[bytes]:
    """The sitl's and the vehicle's datagrams of a few ticks, through ``link`` or, as pymavlink messages, ``mav``:
    GPS fixes and a battery reading before samples (as the sitl sends them), a heartbeat, actuator answers."""
    fix = GpsFix(1_234_567, 3, 47.3977421, 8.5455941, 498.25, np.array([3.0, 4.0, -0.5]), 0.8, 1.2, 12)
    battery = battery_message(BatteryStatus(0, 11.52, 4.37, 123.4, 5555.0, 0.734, 3))
    heartbeat = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_GENERIC, 0, 0,
                                                  mavlink.MAV_STATE_STANDBY, 3)
    s = dataclasses.replace(sample(), mag=np.array([0.2, -0.4, 0.05]), baro=BaroSample(955.25, 488.5, 11.75))
    out = []
    for k in range(300):  # past 255: the sequence number wraps
        t = dataclasses.replace(s, time_usec=4000 * k, pos=s.pos + 0.01 * k)
        rotors = np.array([100.0, 150.0, 200.0, 296.2 * 1.5 if k % 7 == 0 else 10.0 * k % 296.2])
        if link is not None:
            out.append(link.gps(fix) + link.pack(battery) + link.sensors(t, COV))
            out.append(link.pack(heartbeat) + link.actuators(rotors, W_MAX, t.time_usec, armed=k % 2 == 0,
                                                               lockstep=True))
        else:
            out.append(encode(mav, gps_message(fix), battery, *sensor_messages(t, COV)))
            out.append(encode(mav, heartbeat, actuator_message(rotors, W_MAX, t.time_usec, armed=k % 2 == 0,
                                                               lockstep=True)))
    return out


def test_hil_link_sends_pymavlinks_bytes_with_one_sequence_count():
    """The compiled codec and pymavlink's messages interleaved on one link: the bytes of pymavlink alone."""
    assert _stream(HilLink(1, 200)) == _stream(None, new_link(1, 200))


def test_hil_link_parses_what_pymavlink_parses():
    """Every datagram of the stream, parsed by HilLink and by pymavlink: the same messages with the same values;
    a frame with a bad CRC is pymavlink's bad data, and what follows it still arrives."""
    reference, link = new_link(1, 1), HilLink(1, 1)
    datagrams = _stream(None, new_link(1, 200))
    corrupted = bytearray(b"garbage" + datagrams[2])  # HIL_GPS, BATTERY_STATUS, HIL_SENSOR, ODOMETRY
    (_, _, _), (_, _, _), (msgid, start, _), _ = hil_codec.scan(bytes(corrupted))
    assert msgid == mavlink.MAVLINK_MSG_ID_HIL_SENSOR
    corrupted[start + 20] ^= 0x55
    for data in [*datagrams, bytes(corrupted)]:
        ours, theirs = link.parse(data), reference.parse_buffer(data) or []
        assert [m.get_type() for m in ours] == [m.get_type() for m in theirs]
        for a, b in zip(ours, theirs, strict=True):
            if b.get_type() == "BAD_DATA":
                continue
            for name in b.get_fieldnames():
                va, vb = getattr(a, name), getattr(b, name)
                assert (list(va) if isinstance(va, tuple) else va) == vb, (b.get_type(), name)
    kinds = [m.get_type() for m in link.parse(bytes(corrupted))]
    assert kinds[-3:] == ["BATTERY_STATUS", "BAD_DATA", "ODOMETRY"]
