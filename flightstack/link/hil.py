"""The sitl boundary in MAVLink 2 (after PX4's simulator interface): one conversion module, both ways.

Inside the stack everything is world ENU / body FLU (docs/frames.md); on the wire it is
NED / FRD, with the field meanings of ``common.xml``:

* ``HIL_SENSOR`` (sitl -> vehicle): ``xacc..zacc`` the IMU's specific force [m/s^2] and
  ``xgyro..zgyro`` its rate [rad/s], body FRD (at rest the accelerometer reads -g on z);
  ``fields_updated`` has the accel and gyro bits always (``HIL_SENSOR_UPDATED_FIELDS``), the
  magnetometer's (``xmag..zmag`` [gauss] body FRD) when a magnetometer sample comes with this one,
  and the barometer's (``abs_pressure`` [hPa], ``pressure_alt`` [m AMSL], ``temperature`` [degC])
  when a barometer sample does; fields without their bit are 0 and ignored (``diff_pressure``:
  no airspeed sensor, always 0). The magnetometer and barometer run slower than the IMU
  (``sitl/nav_sensors.py``).
* ``HIL_GPS`` (sitl -> vehicle): a GPS fix, ``time_usec`` its measurement time (it is sent the
  receiver's latency later); ``lat``/``lon`` [degE7], ``alt`` [mm AMSL], ``eph``/``epv`` the
  HDOP/VDOP x 100, ``vel`` [cm/s] ground speed, ``vn, ve, vd`` [cm/s] NED, ``cog`` [cdeg] course
  over ground (UINT16_MAX below 0.1 m/s), ``satellites_visible``; ``yaw`` 0 (not given).
* ``BATTERY_STATUS`` (sitl -> vehicle): the battery monitor (``sitl/battery.py``): ``voltages``
  the voltage of each cell in series [mV] (the pack's shared evenly; UINT16_MAX past the last
  cell, so a client's sum is the pack voltage), ``current_battery`` [cA],
  ``current_consumed`` [mAh], ``energy_consumed`` [hJ], ``battery_remaining`` [%]. The vehicle
  reports it on to the ground station (``link/telemetry.py``).
* The extra messages travel in the datagram of the IMU sample they came with, before it, so
  the vehicle has them when it takes that sample.
* ``ODOMETRY`` (sitl -> vehicle): the pose/twist measurement. ``frame_id``
  ``MAV_FRAME_LOCAL_NED``, ``child_frame_id`` ``MAV_FRAME_BODY_FRD``; ``x, y, z`` the
  position [m] NED; ``q`` (w, x, y, z) the body-FRD-to-NED attitude; ``vx, vy, vz`` the
  velocity [m/s] **in the child frame** (body FRD); ``rollspeed..yawspeed`` [rad/s] body
  FRD; ``pose_covariance`` and ``velocity_covariance`` the upper-right triangles (21 values,
  row-major) of the 6x6 covariances of (x, y, z, roll, pitch, yaw) and (vx, vy, vz,
  rollspeed, pitchspeed, yawspeed), diagonal, from the noise settings;
  ``estimator_type`` ``MAV_ESTIMATOR_TYPE_MOCAP``. Fields are float32 on the wire.
* ``HIL_ACTUATOR_CONTROLS`` (vehicle -> sitl): ``controls[0..3]`` the rotor speed commands
  normalized by omega_max (in [0, 1] of the field's -1..1), the rest 0; ``mode`` has
  ``MAV_MODE_FLAG_SAFETY_ARMED`` when armed; bit 0 of ``flags`` set in lockstep (as PX4
  does); ``time_usec`` the time of the sensor sample it answers, so the sitl can match
  it, while the command takes effect one period later.

The truth is not sent: the sitl writes it to its own log (``sitl/server.py``), so only what
the loop reads every tick crosses the link.
"""

from __future__ import annotations

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from flightstack.estimation.noise import SensorNoise
from flightstack.link import hil_codec
from flightstack.link.hil_codec import HilEncoder
from flightstack.link.telemetry import UINT16_MAX, clip_int, course_over_ground
from flightstack.messages import BaroSample, BatteryStatus, GpsFix, SensorData
from flightstack.model.attitude import rotate_by_quat
from flightstack.model.frames import (
    enu_to_ned,
    flu_to_frd,
    frd_to_flu,
    ned_to_enu,
    quat_enu_flu_to_ned_frd,
    quat_ned_frd_to_enu_flu,
)

HIL_SENSOR_UPDATED_FIELDS = 0b111111
"""bits 0-2 accel, 3-5 gyro (HIL_SENSOR_UPDATED_FLAGS)"""
HIL_SENSOR_MAG_FIELDS = (mavlink.HIL_SENSOR_UPDATED_XMAG | mavlink.HIL_SENSOR_UPDATED_YMAG
                         | mavlink.HIL_SENSOR_UPDATED_ZMAG)
HIL_SENSOR_BARO_FIELDS = (mavlink.HIL_SENSOR_UPDATED_ABS_PRESSURE | mavlink.HIL_SENSOR_UPDATED_PRESSURE_ALT
                          | mavlink.HIL_SENSOR_UPDATED_TEMPERATURE)
BATTERY_CELLS_MAX = 10
"""cells BATTERY_STATUS.voltages carries (more go in voltages_ext; not needed here)"""
LOCKSTEP_FLAG = 1
"""bit 0 of HIL_ACTUATOR_CONTROLS.flags: lockstep"""
ROTORS = 4


def _upper_triangle_diagonal(diag: np.ndarray) -> list[float]:
    """The 21 upper-right-triangle entries (row-major) of diag(d) for a 6x6 matrix."""
    out = []
    for i in range(6):
        out.extend([float(diag[i])] + [0.0] * (5 - i))
    return out


def odometry_covariances(noise: SensorNoise) -> tuple[list[float], list[float]]:
    """ODOMETRY's (pose_covariance, velocity_covariance) for these noise settings; computed once, sent every tick."""
    pose = _upper_triangle_diagonal(np.array([noise.pos_std_m] * 3 + [noise.att_std_rad] * 3) ** 2)
    vel = _upper_triangle_diagonal(np.array([noise.vel_std_m_s] * 3 + [noise.rate_std_rad_s] * 3) ** 2)
    return pose, vel


def sensor_fields(sample: SensorData, covariances: tuple[list[float], list[float]]) -> tuple[tuple, tuple]:
    """The arguments of HIL_SENSOR's and ODOMETRY's constructors (pymavlink's order) carrying ``sample``, with
    ``odometry_covariances``: what both encoders (``sensor_messages``, ``HilLink.sensors``) send."""
    accel = flu_to_frd(np.asarray(sample.accel, float))
    gyro = flu_to_frd(np.asarray(sample.gyro, float))
    updated, mag, baro = HIL_SENSOR_UPDATED_FIELDS, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    if sample.mag is not None:
        updated |= HIL_SENSOR_MAG_FIELDS
        mag = tuple(flu_to_frd(np.asarray(sample.mag, float)))
    if sample.baro is not None:
        updated |= HIL_SENSOR_BARO_FIELDS
        baro = (sample.baro.pressure_hpa, sample.baro.altitude_m, sample.baro.temperature_c)
    hil = (sample.time_usec, *accel, *gyro, *mag, baro[0], 0.0, baro[1], baro[2], updated)
    q_ned_frd = quat_enu_flu_to_ned_frd(np.asarray(sample.quat, float))
    v_frd = rotate_by_quat(q_ned_frd, enu_to_ned(np.asarray(sample.vel, float)), inverse=True)
    pos = enu_to_ned(np.asarray(sample.pos, float))
    rate = flu_to_frd(np.asarray(sample.body_rate, float))
    pose_cov, vel_cov = covariances
    odo = (sample.time_usec, mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_BODY_FRD, *pos, list(q_ned_frd), *v_frd,
           *rate, pose_cov, vel_cov, 0, mavlink.MAV_ESTIMATOR_TYPE_MOCAP, 100)
    return hil, odo


def sensor_messages(sample: SensorData, covariances: tuple[list[float], list[float]]) -> tuple:
    """(HIL_SENSOR, ODOMETRY) carrying ``sample`` as pymavlink messages (``sensor_fields``)."""
    hil, odo = sensor_fields(sample, covariances)
    return mavlink.MAVLink_hil_sensor_message(*hil), mavlink.MAVLink_odometry_message(*odo)


def sensor_data(hil, odometry) -> SensorData:
    """The ``SensorData`` that a HIL_SENSOR and an ODOMETRY of the same time carry (the vehicle-side decoder).

    Raises ValueError if their times differ or the frames are not the documented ones."""
    if hil.time_usec != odometry.time_usec:
        raise ValueError(f"HIL_SENSOR at {hil.time_usec} us and ODOMETRY at {odometry.time_usec} us do not match")
    if (odometry.frame_id, odometry.child_frame_id) != (mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_BODY_FRD):
        raise ValueError(f"ODOMETRY frames {odometry.frame_id}/{odometry.child_frame_id}: expected LOCAL_NED/BODY_FRD")
    q_ned_frd = np.array(odometry.q, dtype=float)
    q_ned_frd /= np.linalg.norm(q_ned_frd)  # float32 on the wire
    v_ned = rotate_by_quat(q_ned_frd, (odometry.vx, odometry.vy, odometry.vz))
    mag = baro = None
    if hil.fields_updated & HIL_SENSOR_MAG_FIELDS == HIL_SENSOR_MAG_FIELDS:
        mag = frd_to_flu(np.array([hil.xmag, hil.ymag, hil.zmag], dtype=float))
    if hil.fields_updated & HIL_SENSOR_BARO_FIELDS == HIL_SENSOR_BARO_FIELDS:
        baro = BaroSample(float(hil.abs_pressure), float(hil.pressure_alt), float(hil.temperature))
    return SensorData(
        time_usec=int(hil.time_usec),
        gyro=frd_to_flu(np.array([hil.xgyro, hil.ygyro, hil.zgyro])),
        accel=frd_to_flu(np.array([hil.xacc, hil.yacc, hil.zacc])),
        pos=ned_to_enu(np.array([odometry.x, odometry.y, odometry.z])),
        vel=ned_to_enu(v_ned),
        quat=quat_ned_frd_to_enu_flu(q_ned_frd),
        body_rate=frd_to_flu(np.array([odometry.rollspeed, odometry.pitchspeed, odometry.yawspeed])),
        mag=mag,
        baro=baro,
    )


def gps_fields(fix: GpsFix) -> tuple:
    """The arguments of HIL_GPS's constructor (pymavlink's order) carrying ``fix``."""
    vn, ve, vd = enu_to_ned(np.asarray(fix.vel, float))
    speed, cog = course_over_ground(fix.vel)
    return (fix.time_usec, fix.fix_type, round(fix.lat_deg * 1e7), round(fix.lon_deg * 1e7), round(fix.alt_m * 1000.0),
            clip_int(fix.hdop * 100.0, 0, UINT16_MAX - 1), clip_int(fix.vdop * 100.0, 0, UINT16_MAX - 1),
            clip_int(speed * 100.0, 0, UINT16_MAX - 1), *(clip_int(v * 100.0, -32767, 32767) for v in (vn, ve, vd)),
            cog, fix.satellites, 0, 0)


def gps_message(fix: GpsFix) -> mavlink.MAVLink_hil_gps_message:
    """HIL_GPS carrying ``fix`` as a pymavlink message (``gps_fields``)."""
    return mavlink.MAVLink_hil_gps_message(*gps_fields(fix))


def gps_fix(msg) -> GpsFix:
    """The ``GpsFix`` a HIL_GPS carries (the vehicle-side decoder)."""
    vel_ned = np.array([msg.vn, msg.ve, msg.vd], dtype=float) / 100.0
    return GpsFix(int(msg.time_usec), int(msg.fix_type), msg.lat * 1e-7, msg.lon * 1e-7, msg.alt / 1000.0,
                  ned_to_enu(vel_ned), msg.eph / 100.0, msg.epv / 100.0, int(msg.satellites_visible))


def battery_message(status: BatteryStatus) -> mavlink.MAVLink_battery_status_message:
    """BATTERY_STATUS carrying ``status`` (the sensor-side encoder; also what the vehicle sends on, ``telemetry``)."""
    if not 1 <= status.cells <= BATTERY_CELLS_MAX:
        raise ValueError(f"BATTERY_STATUS carries 1..{BATTERY_CELLS_MAX} cells, got {status.cells!r}")
    cell_mv = clip_int(status.voltage_v / status.cells * 1000.0, 0, UINT16_MAX - 1)
    voltages = [cell_mv] * status.cells + [UINT16_MAX] * (BATTERY_CELLS_MAX - status.cells)
    return mavlink.MAVLink_battery_status_message(
        0, mavlink.MAV_BATTERY_FUNCTION_ALL, mavlink.MAV_BATTERY_TYPE_LIPO, 32767, voltages,
        clip_int(status.current_a * 100.0, -1, 32767), round(status.consumed_mah), round(status.consumed_j / 100.0),
        clip_int(status.remaining * 100.0, 0, 100), 0, mavlink.MAV_BATTERY_CHARGE_STATE_OK, [0, 0, 0, 0], 0, 0)


def battery_status(msg, time_usec: int) -> BatteryStatus:
    """The ``BatteryStatus`` a BATTERY_STATUS carries, taken at ``time_usec`` (the vehicle-side decoder: the
    message has no time stamp). The pack voltage is the sum of the cells given, as clients read it."""
    cells = [v for v in msg.voltages if v != UINT16_MAX]
    return BatteryStatus(int(time_usec), sum(cells) / 1000.0, msg.current_battery / 100.0,
                         float(msg.current_consumed), msg.energy_consumed * 100.0, msg.battery_remaining / 100.0,
                         len(cells))


def actuator_fields(rotor_speed_rad_s: np.ndarray, omega_max_rad_s: float, answers_usec: int, *, armed: bool,
                    lockstep: bool) -> tuple:
    """The arguments of HIL_ACTUATOR_CONTROLS's constructor (pymavlink's order): the rotor commands normalized by
    omega_max. Raises ValueError unless there are 4 finite speeds."""
    w = np.asarray(rotor_speed_rad_s, float)
    if w.shape != (ROTORS,) or not np.all(np.isfinite(w)):
        raise ValueError(f"need {ROTORS} finite rotor speeds, got {rotor_speed_rad_s!r}")
    controls = [min(max(x / omega_max_rad_s, 0.0), 1.0) for x in w.tolist()] + [0.0] * 12  # np.clip's, -0.0 kept
    mode = mavlink.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0
    return int(answers_usec), controls, mode, LOCKSTEP_FLAG if lockstep else 0


def actuator_message(rotor_speed_rad_s: np.ndarray, omega_max_rad_s: float, answers_usec: int, *, armed: bool,
                     lockstep: bool):
    """HIL_ACTUATOR_CONTROLS as a pymavlink message (``actuator_fields``)."""
    return mavlink.MAVLink_hil_actuator_controls_message(
        *actuator_fields(rotor_speed_rad_s, omega_max_rad_s, answers_usec, armed=armed, lockstep=lockstep))


def rotor_command(msg, omega_max_rad_s: float) -> tuple[np.ndarray, bool]:
    """(rotor speed commands [rad/s] (4,), armed) from a HIL_ACTUATOR_CONTROLS (the sitl-side decoder).

    Unarmed, or with a control outside [0, 1] or not finite, the command is all zeros (motors
    stopped) and ValueError names the bad field, so the caller can report it and hold safe."""
    armed = bool(msg.mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
    c = [float(x) for x in msg.controls[:ROTORS]]
    if not all(0.0 <= x <= 1.0 for x in c):  # NaN too
        raise ValueError(f"HIL_ACTUATOR_CONTROLS.controls[0..3] = {c} outside [0, 1]")
    return (np.array(c) * omega_max_rad_s if armed else np.zeros(ROTORS)), armed


def encode(mav: mavlink.MAVLink, *messages) -> bytes:
    """``messages`` packed for one datagram, each with the link's next sequence number (``pack`` alone does
    not count them, as ``MAVLink.send`` does, and a receiver counts the gaps as lost packets)."""
    out = []
    for msg in messages:
        out.append(msg.pack(mav))
        mav.seq = (mav.seq + 1) % 256
    return b"".join(out)


def new_link(system_id: int, component_id: int) -> mavlink.MAVLink:
    """A MAVLink 2 encoder/decoder without a file: ``pack`` for bytes, ``parse_buffer`` for messages."""
    mav = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
    mav.robust_parsing = True
    return mav


class HilLink:
    """One end of the HIL link: its frames out under one sequence count, and its datagrams in.

    HIL_SENSOR, ODOMETRY, HIL_GPS and HIL_ACTUATOR_CONTROLS go through the compiled codec (``link/hil_codec.py``,
    byte for byte pymavlink's), every other message through pymavlink (``mav``): ``pack`` takes pymavlink
    messages, the other methods what the stack has. Decoded, the four come back as the codec's NamedTuples,
    with the attribute names and ``get_type()`` of pymavlink's messages, so the decoders above take either.
    ``seq`` (the codec's) counts every frame this end sends, through either codec."""

    def __init__(self, system_id: int, component_id: int):
        self.mav = new_link(system_id, component_id)
        self.codec = HilEncoder(system_id, component_id)

    def pack(self, *messages) -> bytes:
        """pymavlink ``messages`` for one datagram (``encode``)."""
        self.mav.seq = self.codec.seq
        data = encode(self.mav, *messages)
        self.codec.seq = self.mav.seq
        return data

    def sensors(self, sample: SensorData, covariances: tuple[list[float], list[float]]) -> bytes:
        """HIL_SENSOR + ODOMETRY carrying ``sample`` (``sensor_fields``)."""
        hil, odo = sensor_fields(sample, covariances)
        return self.codec.hil_sensor(*hil) + self.codec.odometry(*odo)

    def gps(self, fix: GpsFix) -> bytes:
        """HIL_GPS carrying ``fix`` (``gps_fields``)."""
        return self.codec.hil_gps(*gps_fields(fix))

    def actuators(self, rotor_speed_rad_s: np.ndarray, omega_max_rad_s: float, answers_usec: int, *, armed: bool,
                  lockstep: bool) -> bytes:
        """HIL_ACTUATOR_CONTROLS (``actuator_fields``)."""
        return self.codec.hil_actuator_controls(
            *actuator_fields(rotor_speed_rad_s, omega_max_rad_s, answers_usec, armed=armed, lockstep=lockstep))

    def parse(self, data: bytes) -> list:
        """The messages of one datagram, in order: the four HIL messages decoded by the compiled codec, every other
        frame by pymavlink, and so are the bytes between frames, which pymavlink reports as bad data
        (``MAVLink_bad_data``) as it does a corrupted frame. A frame cut off by the end of the datagram is dropped
        (pymavlink would wait for its rest in the next datagram)."""
        out, done = [], 0
        for msgid, start, end in hil_codec.scan(data):
            decode = hil_codec.DECODERS.get(msgid)
            if decode is not None and start == done:
                out.append(decode(data, start))
            else:
                out.extend(self.mav.parse_buffer(data[done:end]) or [])
            done = end
        return out


class WireCodec:
    """Both ends of the HIL link in one process: every sample and command through real MAVLink 2 bytes.

    The in-process loop uses it to see exactly what the two-process stack sees (float32 fields,
    normalized rotor commands, the same codec), so both give the same flight.
    """

    def __init__(self, omega_max_rad_s: float, noise: SensorNoise):
        self.omega_max = omega_max_rad_s
        self.covariances = odometry_covariances(noise)
        self.sitl, self.vehicle = HilLink(1, 200), HilLink(1, 1)

    def sensors(self, sample: SensorData) -> SensorData:
        a, b = self.vehicle.parse(self.sitl.sensors(sample, self.covariances))
        return sensor_data(a, b)

    def actuators(self, rotor_speed: np.ndarray, answers_usec: int) -> np.ndarray:
        data = self.vehicle.actuators(rotor_speed, self.omega_max, answers_usec, armed=True, lockstep=True)
        (back,) = self.sitl.parse(data)
        return rotor_command(back, self.omega_max)[0]
