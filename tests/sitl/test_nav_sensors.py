"""The sitl's GPS, magnetometer and barometer (sitl/nav_sensors.py): rates, latency, physics, failures."""

import math

import numpy as np
import pytest

from flightstack.estimation.noise import SensorNoise
from flightstack.mission.geodesy import geodetic_to_enu
from flightstack.model.attitude import quat_from_euler
from flightstack.params import VehicleParams
from sitl.nav_sensors import (
    NavSensors,
    NavSensorSettings,
    SensorFault,
    earth_field_enu,
    isa_pressure_pa,
    parse_fault,
    pressure_altitude_m,
)
from sitl.plant import Plant
from sitl.sensors import SensorModel

HOME = (47.397742, 8.545594, 488.0)
QUIET = {"gps_horizontal_std_m": 0.0, "gps_vertical_std_m": 0.0, "gps_velocity_std_m_s": 0.0, "mag_std_gauss": 0.0,
         "baro_std_hpa": 0.0}


def fly(settings: NavSensorSettings, seconds: float, pos=(3.0, -4.0, 10.0), yaw=0.0, rate_hz=250.0):
    """A plant held at ``pos`` (reset every tick), sampled at ``rate_hz`` for ``seconds``: (t, sample, fixes)."""
    plant = Plant(VehicleParams(), rng=np.random.default_rng(0))
    imu = SensorModel(SensorNoise.off(), np.random.default_rng(0))
    nav = NavSensors(settings, np.random.default_rng(1))
    out, period = [], round(1e6 / rate_hz)
    for k in range(round(seconds * rate_hz)):
        plant.reset(pos=np.array(pos, float), quat=quat_from_euler(np.array([0.0, 0.0, yaw])), rotor_speed=[0.0] * 4)
        plant.time_usec = k * period
        s, fixes = nav.step(plant, imu.sample(plant))
        out.append((k * period, s, fixes))
    return out


@pytest.mark.timeout(10)
def test_the_isa_atmosphere_matches_its_standard_table():
    # ISA table values (ICAO Doc 7488): 101325 Pa at 0 m, 95461 Pa at 500 m, 89875 Pa at 1000 m
    for alt, pressure in ((0.0, 101325.0), (500.0, 95461.0), (1000.0, 89875.0)):
        assert isa_pressure_pa(alt) == pytest.approx(pressure, abs=2.0)
        assert pressure_altitude_m(pressure) == pytest.approx(alt, abs=0.2)


@pytest.mark.timeout(30)
def test_far_above_the_barometers_range_it_reads_its_floor_and_the_sitl_goes_on():
    """A vehicle flown off (the sitl holding its last command after the vehicle is gone) once climbed past 44.3 km,
    where the troposphere's formula has a negative base: the pressure came out complex and the sitl crashed
    encoding HIL_SENSOR. Now the barometer saturates at its floor, as the chip does."""
    assert isa_pressure_pa(50_000.0) == 0.0
    for height in (40_000.0, 60_000.0):
        run = fly(NavSensorSettings(home_lla=HOME), 0.1, pos=(0.0, 0.0, height))
        baro = next(s.baro for _, s, _ in run if s.baro is not None)
        assert baro.pressure_hpa == 10.0 and math.isfinite(baro.altitude_m) and isinstance(baro.altitude_m, float)
    run = fly(NavSensorSettings(home_lla=HOME, **QUIET), 0.1, pos=(0.0, 0.0, 1000.0))  # in range: the ISA value
    assert next(s.baro for _, s, _ in run if s.baro is not None).pressure_hpa == pytest.approx(
        isa_pressure_pa(1488.0) / 100.0)


@pytest.mark.timeout(10)
def test_the_earth_field_points_north_and_down_by_its_inclination():
    f = earth_field_enu(0.5, 60.0, 0.0)
    assert f == pytest.approx([0.0, 0.25, -0.5 * math.sin(math.radians(60.0))])
    assert np.linalg.norm(earth_field_enu(0.48, 63.3, 2.5)) == pytest.approx(0.48)
    assert earth_field_enu(1.0, 0.0, 90.0) == pytest.approx([1.0, 0.0, 0.0], abs=1e-12)  # declination east


@pytest.mark.timeout(30)
def test_rates_latency_and_the_truth_without_noise():
    settings = NavSensorSettings(home_lla=HOME, **QUIET)
    run = fly(settings, 1.0, yaw=math.pi / 2)  # nose north
    mags = [s.mag for _, s, _ in run if s.mag is not None]
    baros = [s.baro for _, s, _ in run if s.baro is not None]
    fixes = [(t, f) for t, _, fs in run for f in fs]
    assert (len(mags), len(baros)) == (50, 50)
    assert [f.time_usec for _, f in fixes] == [k * 100_000 for k in range(9)]  # 10 Hz, the last still in flight
    assert all(t - f.time_usec == 100_000 for t, f in fixes)  # delivered 0.1 s after it was measured
    f = fixes[0][1]
    assert geodetic_to_enu((f.lat_deg, f.lon_deg, f.alt_m), HOME) == pytest.approx([3.0, -4.0, 10.0], abs=1e-6)
    assert (f.fix_type, f.satellites, f.hdop, f.vdop) == (3, 12, 0.8, 1.2)
    # nose north, body FLU: x north, y west, z up; the field: horizontal h = F cos(inclination), declination east
    h, down, dec = 0.48 * math.cos(math.radians(63.3)), 0.48 * math.sin(math.radians(63.3)), math.radians(2.5)
    assert mags[0] == pytest.approx([h * math.cos(dec), -h * math.sin(dec), -down], abs=1e-9)
    assert baros[0].altitude_m == pytest.approx(498.0, abs=1e-6)
    assert baros[0].pressure_hpa == pytest.approx(isa_pressure_pa(498.0) / 100.0)
    assert baros[0].temperature_c == pytest.approx(15.0 - 6.5 * 0.498)


@pytest.mark.timeout(30)
def test_the_noise_has_its_standard_deviation():
    settings = NavSensorSettings(home_lla=HOME)
    run = fly(settings, 20.0, rate_hz=50.0)
    east = [geodetic_to_enu((f.lat_deg, f.lon_deg, f.alt_m), HOME)[0] for _, _, fs in run for f in fs]
    alt = [s.baro.altitude_m for _, s, _ in run if s.baro is not None]
    assert len(east) > 190
    assert np.std(east) == pytest.approx(0.3, rel=0.15)
    assert np.std(alt) == pytest.approx(0.01 * 100 / 12.0, rel=0.2)  # 0.01 hPa at ~12 Pa/m about 500 m


@pytest.mark.timeout(30)
def test_failures_stop_a_sensor_over_their_span():
    faults = (SensorFault("gps", 0.5), SensorFault("mag", 0.2, 0.4), SensorFault("baro", 0.0, 0.1))
    run = fly(NavSensorSettings(home_lla=HOME, faults=faults, **QUIET), 1.0)
    delivered = [t for t, _, fs in run for _ in fs]
    assert delivered and max(delivered) < 500_000
    mag_times = [t for t, s, _ in run if s.mag is not None]
    assert not [t for t in mag_times if 200_000 <= t < 400_000] and min(mag_times) == 0 and max(mag_times) >= 400_000
    assert min(t for t, s, _ in run if s.baro is not None) == 100_000
    lost = fly(NavSensorSettings(home_lla=HOME, faults=(SensorFault("gps-fix", 0.0),), **QUIET), 0.5)
    fixes = [f for _, _, fs in lost for f in fs]
    assert fixes and all(f.fix_type == 1 and f.satellites == 0 for f in fixes)


@pytest.mark.timeout(10)
def test_faults_are_parsed_or_refused_clearly():
    assert parse_fault("gps@20") == SensorFault("gps", 20.0, None)
    assert parse_fault("mag@5-15") == SensorFault("mag", 5.0, 15.0)
    for bad, words in (("gps", "SENSOR@START"), ("lidar@3", "unknown sensor"), ("mag@5-2", "after its start"),
                       ("baro@x", "fault 'baro@x'")):
        with pytest.raises(ValueError, match=words):
            parse_fault(bad)
