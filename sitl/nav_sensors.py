"""The navigation sensors of the sitl: a GPS receiver, a magnetometer and a barometer, with failures on demand.

Each has its own rate, noise and (the GPS) latency, and each can be failed for a span of
simulated time (``SensorFault``, ``sitl serve --fail``). They draw from a generator of their
own, so adding them leaves the plant's and the IMU's noise, and so every flight, as it was.

* **GPS** (HIL_GPS, 10 Hz by default): the true position about the configurable home
  (``home_lla``, the vehicle's default origin) with white noise (0.3 m horizontal, 0.5 m vertical,
  0.1 m/s per axis), fix type 3D, 12 satellites, HDOP 0.8 and VDOP 1.2. A fix is measured at its
  tick and delivered ``gps_latency_s`` (0.1 s) later, stamped with its measurement time.
  Faults: ``gps`` (no message at all: the receiver is gone) and ``gps-fix`` (messages with
  ``fix_type`` NO_FIX and no satellites: the receiver lost its fix).
* **Magnetometer** (50 Hz): the earth field of ``mag_field_gauss`` (intensity, inclination,
  declination; PX4 SITL's Zurich default: 0.48 gauss, 63.3 deg down, 2.5 deg east) rotated
  into body FLU, with white noise 0.005 gauss. Fault ``mag``: no samples.
* **Barometer** (50 Hz): the ISA pressure at the true altitude above sea level (home altitude
  plus the height), its pressure altitude and the ISA temperature, with white noise 0.01 hPa
  (about 8 cm), read within the sensor's range (``BARO_RANGE_HPA``, an MS5611's 10..1200 hPa:
  a vehicle that flew off far above it reads 10 hPa, as the chip saturates, never an error).
  Fault ``baro``: no samples.

The international standard atmosphere up to 11 km: p = p0 (1 - L h / T0)^(g0 M / (R L)) with
p0 = 101325 Pa, T0 = 288.15 K, L = 0.0065 K/m and the exponent 5.25588; its inverse gives the
pressure altitude. Above the height where the formula's base reaches 0 (44.3 km) the
pressure is 0.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, replace

import numpy as np

from flightstack.messages import BaroSample, GpsFix, SensorData
from flightstack.mission.geodesy import enu_to_geodetic
from flightstack.model.attitude import rotation_from_quat
from sitl.plant import Plant

ISA_P0_PA = 101325.0
ISA_T0_K = 288.15
ISA_LAPSE_K_M = 0.0065
ISA_EXPONENT = 5.25588
"""g0 M / (R L) of the ISA troposphere"""
BARO_RANGE_HPA = (10.0, 1200.0)
"""what the barometer can read [hPa] (an MS5611's range); a reading outside is clamped to it"""
GPS_FIX_3D = 3
GPS_NO_FIX = 1
FAULTS = ("gps", "gps-fix", "mag", "baro", "battery")
"""the sensors ``--fail`` can fail: the GPS (gone, or without fix), the magnetometer, the barometer, the battery
monitor"""


def isa_pressure_pa(altitude_m: float) -> float:
    """ISA static pressure [Pa] at ``altitude_m`` [m] above mean sea level (troposphere)."""
    return ISA_P0_PA * max(1.0 - ISA_LAPSE_K_M * altitude_m / ISA_T0_K, 0.0) ** ISA_EXPONENT


def pressure_altitude_m(pressure_pa: float) -> float:
    """The ISA altitude [m] of a static pressure [Pa] (the inverse of ``isa_pressure_pa``)."""
    return ISA_T0_K / ISA_LAPSE_K_M * (1.0 - (pressure_pa / ISA_P0_PA) ** (1.0 / ISA_EXPONENT))


def earth_field_enu(intensity_gauss: float, inclination_deg: float, declination_deg: float) -> np.ndarray:
    """The earth's magnetic field [gauss] in world ENU: ``inclination`` down from horizontal, ``declination`` east
    of north."""
    inc, dec = math.radians(inclination_deg), math.radians(declination_deg)
    north, east = intensity_gauss * math.cos(inc) * math.cos(dec), intensity_gauss * math.cos(inc) * math.sin(dec)
    down = intensity_gauss * math.sin(inc)
    return np.array([east, north, -down])


@dataclass(frozen=True)
class SensorFault:
    """``sensor`` (one of ``FAULTS``) failed from ``start_s`` to ``end_s`` [s] of simulated time (None: to the end)."""

    sensor: str
    start_s: float
    end_s: float | None = None

    def __post_init__(self):
        if self.sensor not in FAULTS:
            raise ValueError(f"unknown sensor {self.sensor!r} to fail; sensors: {', '.join(FAULTS)}")
        if not (math.isfinite(self.start_s) and self.start_s >= 0.0):
            raise ValueError(f"a fault's start must be a time >= 0 [s], got {self.start_s!r}")
        if self.end_s is not None and not (math.isfinite(self.end_s) and self.end_s > self.start_s):
            raise ValueError(f"a fault's end must come after its start ({self.start_s:g} s), got {self.end_s!r}")

    def active(self, time_usec: int) -> bool:
        """Failed at ``time_usec`` [us] of simulated time (from its start, included, to its end, excluded)."""
        return round(self.start_s * 1e6) <= time_usec and (self.end_s is None or time_usec < round(self.end_s * 1e6))


def parse_fault(text: str) -> SensorFault:
    """``SENSOR@START`` or ``SENSOR@START-END`` (seconds of simulated time), e.g. ``gps@20`` or ``mag@5-15``."""
    sensor, at, span = text.partition("@")
    if not at:
        raise ValueError(f"a fault is SENSOR@START[-END] (e.g. gps@20, mag@5-15), got {text!r}")
    start, dash, end = span.partition("-")
    try:
        return SensorFault(sensor.strip(), float(start), float(end) if dash else None)
    except ValueError as exc:
        raise ValueError(f"fault {text!r}: {exc}") from None


@dataclass(frozen=True)
class NavSensorSettings:
    """Rates [Hz], noise (standard deviations per axis and sample) and the GPS's figures; see the module."""

    home_lla: tuple[float, float, float] = (47.397742, 8.545594, 488.0)
    """where world ENU (0, 0, 0) is: latitude [deg], longitude [deg], altitude [m AMSL]"""
    gps_rate_hz: float = 10.0
    gps_latency_s: float = 0.1
    gps_horizontal_std_m: float = 0.3
    gps_vertical_std_m: float = 0.5
    gps_velocity_std_m_s: float = 0.1
    gps_satellites: int = 12
    gps_hdop: float = 0.8
    gps_vdop: float = 1.2
    mag_rate_hz: float = 50.0
    mag_field_gauss: tuple[float, float, float] = (0.48, 63.3, 2.5)
    """intensity [gauss], inclination [deg down], declination [deg east]"""
    mag_std_gauss: float = 0.005
    baro_rate_hz: float = 50.0
    baro_std_hpa: float = 0.01
    faults: tuple[SensorFault, ...] = field(default_factory=tuple)

    def __post_init__(self):
        for name in ("gps_rate_hz", "mag_rate_hz", "baro_rate_hz"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be a rate > 0 [Hz], got {value!r}")
        for name in ("gps_latency_s", "gps_horizontal_std_m", "gps_vertical_std_m", "gps_velocity_std_m_s",
                     "mag_std_gauss", "baro_std_hpa", "gps_hdop", "gps_vdop"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be finite and >= 0, got {value!r}")

    def failed(self, sensor: str, time_usec: int) -> bool:
        return any(f.sensor == sensor and f.active(time_usec) for f in self.faults)


class _Every:
    """Due once per period [us] of simulated time, from t = 0 on."""

    def __init__(self, rate_hz: float):
        self.period_usec, self.next_usec = round(1e6 / rate_hz), 0

    def due(self, time_usec: int) -> bool:
        if time_usec < self.next_usec:
            return False
        self.next_usec += self.period_usec * max(1, (time_usec - self.next_usec) // self.period_usec + 1)
        return True


class NavSensors:
    """Samples the GPS, magnetometer and barometer of ``plant`` at their rates (``step`` once per sitl tick)."""

    def __init__(self, settings: NavSensorSettings, rng: np.random.Generator):
        self.settings = settings
        self.rng = rng
        self.field_enu = earth_field_enu(*settings.mag_field_gauss)
        self._gps, self._mag, self._baro = (_Every(settings.gps_rate_hz), _Every(settings.mag_rate_hz),
                                            _Every(settings.baro_rate_hz))
        self._in_flight: deque[GpsFix] = deque()
        """fixes measured and not yet delivered (the receiver's latency)"""

    def _noise(self, std: float, n: int = 3) -> np.ndarray:
        return self.rng.normal(0.0, std, n) if std > 0 else np.zeros(n)

    def step(self, plant: Plant, sample: SensorData) -> tuple[SensorData, list[GpsFix]]:
        """``sample`` with the magnetometer and barometer readings due now, and the GPS fixes to deliver now."""
        s, t_usec = self.settings, plant.time_usec
        mag = baro = None
        if self._mag.due(t_usec) and not s.failed("mag", t_usec):
            mag = rotation_from_quat(plant.quat).T @ self.field_enu + self._noise(s.mag_std_gauss)
        if self._baro.due(t_usec) and not s.failed("baro", t_usec):
            altitude = s.home_lla[2] + float(plant.pos[2])
            pressure_hpa = isa_pressure_pa(altitude) / 100.0 + float(self._noise(s.baro_std_hpa, 1)[0])
            pressure_hpa = min(max(pressure_hpa, BARO_RANGE_HPA[0]), BARO_RANGE_HPA[1])
            baro = BaroSample(pressure_hpa, pressure_altitude_m(pressure_hpa * 100.0),
                              ISA_T0_K - ISA_LAPSE_K_M * altitude - 273.15)
        if self._gps.due(t_usec):
            self._in_flight.append(self._fix(plant))
        delivered = []
        while self._in_flight and self._in_flight[0].time_usec + round(s.gps_latency_s * 1e6) <= t_usec:
            fix = self._in_flight.popleft()
            if not s.failed("gps", t_usec):
                delivered.append(fix)
        return replace(sample, mag=mag, baro=baro), delivered

    def _fix(self, plant: Plant) -> GpsFix:
        s = self.settings
        noise = np.concatenate([self._noise(s.gps_horizontal_std_m, 2), self._noise(s.gps_vertical_std_m, 1)])
        lat, lon, alt = enu_to_geodetic(np.asarray(plant.pos, float) + noise, s.home_lla)
        vel = np.asarray(plant.vel, float) + self._noise(s.gps_velocity_std_m_s)
        lost = s.failed("gps-fix", plant.time_usec)
        return GpsFix(plant.time_usec, GPS_NO_FIX if lost else GPS_FIX_3D, float(lat), float(lon), float(alt), vel,
                      99.99 if lost else s.gps_hdop, 99.99 if lost else s.gps_vdop, 0 if lost else s.gps_satellites)
