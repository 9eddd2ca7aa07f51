"""QGC WPL 110 files: frames, the item-0 home convention, yaw, every error, round trips."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil, mavwp

from flightstack.mission.geodesy import (
    enu_to_geodetic,
    geodetic_to_enu,
    meridian_radius_m,
)
from flightstack.mission.wpl import (
    WaypointFileError,
    WaypointList,
    heading_deg_to_yaw,
    load_waypoints,
    parse_home,
    write_waypoints,
    yaw_to_heading_deg,
)

HOME = (47.397742, 8.545594, 488.0)


def item(seq: int, frame: int, x: float, y: float, z: float, yaw: float | str = "nan", command: int = 16) -> str:
    return f"{seq}\t{int(seq == 0)}\t{frame}\t{command}\t0\t0\t0\t{yaw}\t{x}\t{y}\t{z}\t1"


def write(tmp_path: Path, *lines: str, header: str = "QGC WPL 110", name: str = "m.waypoints") -> Path:
    path = tmp_path / name
    path.write_text("\n".join([header, *lines]) + "\n", encoding="utf-8")
    return path


def load_error(path: Path, home=None) -> str:
    with pytest.raises(WaypointFileError) as info:
        load_waypoints(path, home=home)
    assert str(path) in str(info.value)  # every message names the file
    return str(info.value)


# --- frames -------------------------------------------------------------------------------------------------------

def test_local_enu_is_taken_as_is(tmp_path):
    path = write(tmp_path, item(0, 4, 0, 0, 1), item(1, 4, 3.5, -2, 4), item(2, 4, 1e-3, 2, 1.5))
    wps = load_waypoints(path)
    assert isinstance(wps, WaypointList)
    np.testing.assert_array_equal(wps.positions, [[0, 0, 1], [3.5, -2, 4], [1e-3, 2, 1.5]])
    assert np.all(np.isnan(wps.yaws)) and wps.yaws.shape == (3,)
    assert wps.source == str(path)
    assert not wps.positions.flags.writeable


def test_local_ned_becomes_enu(tmp_path):
    # NED (north 1, east 2, down -3) is ENU (east 2, north 1, up 3)
    path = write(tmp_path, item(0, 1, 1, 2, -3), item(1, 1, -4, 0.5, -1))
    np.testing.assert_array_equal(load_waypoints(path).positions, [[2, 1, 3], [0.5, -4, 1]])


def test_local_files_use_every_item_and_ignore_home(tmp_path):
    path = write(tmp_path, item(0, 4, 0, 0, 1), item(1, 4, 1, 0, 1))
    assert len(load_waypoints(path)) == 2
    assert len(load_waypoints(path, home=HOME)) == 2


def test_global_relative_alt_with_home_from_item_0(tmp_path):
    lat, lon, alt = HOME
    dlat = math.degrees(100.0 / (float(meridian_radius_m(lat)) + alt + 10.0))  # 100 m of arc north at that height
    path = write(tmp_path, item(0, 0, lat, lon, alt),            # home, AMSL
                 item(1, 3, lat, lon, 10.0),                     # 10 m above home
                 item(2, 3, lat + dlat, lon, 10.0))
    wps = load_waypoints(path)
    assert len(wps) == 2  # item 0 is home, not a waypoint
    np.testing.assert_allclose(wps.positions[0], [0, 0, 10.0], atol=1e-6)
    np.testing.assert_allclose(wps.positions[1], [0, 100.0, 10.0 - 100.0**2 / 2 / 6.37e6], atol=2e-3)


@pytest.mark.parametrize(("frame", "z"), [(0, HOME[2] + 5.0), (5, HOME[2] + 5.0), (3, 5.0), (6, 5.0)])
def test_global_frames_amsl_and_relative(tmp_path, frame, z):
    lat, lon, _ = HOME
    path = write(tmp_path, item(0, 0, *HOME), item(1, frame, lat, lon, z), item(2, frame, lat, lon + 1e-3, z))
    wps = load_waypoints(path)
    expected = geodetic_to_enu([[lat, lon, HOME[2] + 5.0], [lat, lon + 1e-3, HOME[2] + 5.0]], HOME)
    np.testing.assert_allclose(wps.positions, expected, atol=1e-9)
    np.testing.assert_allclose(wps.positions[0], [0, 0, 5.0], atol=1e-6)
    assert wps.positions[1, 0] == pytest.approx(75.5, abs=0.1)  # 1e-3 deg of longitude east


def test_explicit_home_overrides_item_0(tmp_path):
    lat, lon, _ = HOME
    path = write(tmp_path, item(0, 0, 0.0, 0.0, 0.0), item(1, 3, lat, lon, 10.0), item(2, 3, lat, lon + 1e-3, 10.0))
    wps = load_waypoints(path, home=HOME)
    assert len(wps) == 2
    np.testing.assert_allclose(wps.positions[0], [0, 0, 10.0], atol=1e-6)


def test_explicit_home_allows_a_relative_item_0(tmp_path):
    lat, lon, _ = HOME
    path = write(tmp_path, item(0, 3, lat, lon, 0.0), item(1, 3, lat, lon, 10.0), item(2, 3, lat, lon + 1e-3, 10.0))
    assert "--home LAT,LON,ALT" in load_error(path)
    assert len(load_waypoints(path, home=HOME)) == 2


def test_mavlink_home_item_with_command_0_is_accepted(tmp_path):
    """Mission Planner writes home as command 0 at seq 0; mavwp turns it into NAV_WAYPOINT."""
    lat, lon, alt = HOME
    path = write(tmp_path, item(0, 0, lat, lon, alt, command=0), item(1, 3, lat, lon, 2), item(2, 3, lat, lon, 4))
    np.testing.assert_allclose(load_waypoints(path).positions, [[0, 0, 2], [0, 0, 4]], atol=1e-6)


def test_item_0_in_a_global_frame_is_home_whatever_its_command(tmp_path):
    """QGC takes the first item of a QGC WPL 110 file as the planned home (MissionController::_loadTextMissionFile)."""
    lat, lon, alt = HOME
    path = write(tmp_path, item(0, 0, lat, lon, alt, command=22), item(1, 3, lat, lon, 2), item(2, 3, lat, lon, 4))
    np.testing.assert_allclose(load_waypoints(path).positions, [[0, 0, 2], [0, 0, 4]], atol=1e-6)
    assert load_waypoints(path).home == HOME


def test_a_home_item_before_local_waypoints_is_not_a_waypoint(tmp_path):
    """The ground station writes a home item before a local mission (a download): the waypoints are the rest."""
    path = write(tmp_path, item(0, 0, *HOME), item(1, 4, 0, 0, 1), item(2, 4, 3, 0, 1))
    wps = load_waypoints(path)
    np.testing.assert_array_equal(wps.positions, [[0, 0, 1], [3, 0, 1]])
    assert wps.home is None  # local waypoints are about the world origin


def test_a_home_item_at_latitude_0_longitude_0_is_a_placeholder(tmp_path):
    lat, lon, _ = HOME
    path = write(tmp_path, item(0, 0, 0.0, 0.0, 0.0), item(1, 3, lat, lon, 10.0), item(2, 3, lat, lon + 1e-3, 10.0))
    msg = load_error(path)
    assert "line 2" in msg and "placeholder" in msg and "--home LAT,LON,ALT" in msg
    assert len(load_waypoints(path, home=HOME)) == 2


# --- yaw ----------------------------------------------------------------------------------------------------------

def test_yaw_heading_conversion():
    headings = [0.0, 90.0, 180.0, 270.0, 45.0, -90.0, 360.0, math.nan]
    expected = [math.pi / 2, 0.0, -math.pi / 2, math.pi, math.pi / 4, math.pi, math.pi / 2, math.nan]
    np.testing.assert_allclose(heading_deg_to_yaw(headings), expected, atol=1e-12)
    psi = np.array([-3.0, -math.pi / 2, 0.0, 1.0, math.pi])
    np.testing.assert_allclose(heading_deg_to_yaw(yaw_to_heading_deg(psi)), psi, atol=1e-12)
    assert np.all((yaw_to_heading_deg(psi) >= 0) & (yaw_to_heading_deg(psi) < 360))


def test_yaw_from_param4(tmp_path):
    # north (0 deg) -> psi = pi/2, east (90) -> 0, west (270) -> pi, NaN -> none
    path = write(tmp_path, item(0, 4, 0, 0, 1, yaw=0), item(1, 4, 1, 0, 1, yaw=90), item(2, 4, 2, 0, 1, yaw=270),
                 item(3, 4, 3, 0, 1, yaw="nan"), item(4, 4, 4, 0, 1, yaw="NaN"))
    yaws = load_waypoints(path).yaws
    np.testing.assert_allclose(yaws[:3], [math.pi / 2, 0.0, math.pi], atol=1e-12)
    assert np.isnan(yaws[3]) and np.isnan(yaws[4])


# --- tolerated layout ---------------------------------------------------------------------------------------------

def test_comments_blank_lines_crlf_and_spaces(tmp_path):
    path = tmp_path / "c.waypoints"
    path.write_bytes(b"QGC WPL 110\r\n# first\r\n\r\n0 1 4 16 0 0 0 nan 0 0 1 1\r\n\r\n"
                     b"# second \xc2\xb0 (utf-8)\r\n1\t0\t4\t16\t0\t0\t0\tnan\t2\t0\t1\t1\r\n")
    np.testing.assert_array_equal(load_waypoints(path).positions, [[0, 0, 1], [2, 0, 1]])


def test_reading_goes_through_mavwp_load(tmp_path, monkeypatch):
    calls = []
    original = mavwp.MAVWPLoader.load

    def spy(self, filename):
        calls.append(filename)
        return original(self, filename)

    monkeypatch.setattr(mavwp.MAVWPLoader, "load", spy)
    path = write(tmp_path, item(0, 4, 0, 0, 1), item(1, 4, 1, 0, 1))
    load_waypoints(path)
    assert calls == [str(path)]


def test_a_file_saved_by_mavwp_reads_back(tmp_path):
    loader = mavwp.MAVWPLoader()
    for i, (x, y, z) in enumerate([(0.0, 0.0, 1.0), (1.25, -2.0, 3.0)]):
        loader.add(mavutil.mavlink.MAVLink_mission_item_message(
            0, 0, i, 4, 16, int(i == 0), 1, 0, 0, 0, math.nan, x, y, z))
    path = tmp_path / "mavwp.waypoints"
    loader.save(str(path))
    np.testing.assert_array_equal(load_waypoints(path).positions, [[0, 0, 1], [1.25, -2, 3]])


# --- errors -------------------------------------------------------------------------------------------------------

def test_missing_file(tmp_path):
    assert "no such waypoint file" in load_error(tmp_path / "absent.waypoints")


def test_directory(tmp_path):
    assert "directory" in load_error(tmp_path)


def test_not_utf8(tmp_path):
    path = tmp_path / "latin1.waypoints"
    path.write_bytes(b"QGC WPL 110\n# caf\xe9\n0\t1\t4\t16\t0\t0\t0\tnan\t0\t0\t1\t1\n")
    msg = load_error(path)
    assert "not UTF-8" in msg and "line 2" in msg


@pytest.mark.parametrize(("header", "found"), [("QGC WPL 100", "'QGC WPL 100'"), ("hello", "'hello'"),
                                               ("", "an empty file")])
def test_wrong_header(tmp_path, header, found):
    path = tmp_path / "h.waypoints"
    path.write_text(header + ("\n" + item(0, 4, 0, 0, 1) if header else ""), encoding="utf-8")
    msg = load_error(path)
    assert "line 1" in msg and "QGC WPL 110" in msg and found in msg


def test_wrong_column_count(tmp_path):
    path = write(tmp_path, item(0, 4, 0, 0, 1), "1\t0\t4\t16\t0\t0\t0\tnan\t1\t0\t1")
    msg = load_error(path)
    assert "line 3" in msg and "12 columns" in msg and "found 11" in msg


@pytest.mark.parametrize(("bad", "column"), [("1\t0\t4\t16\t0\t0\t0\tnan\tabc\t0\t1\t1", "column 9 (x)"),
                                             ("1\t0\tfour\t16\t0\t0\t0\tnan\t1\t0\t1\t1", "column 3 (frame)"),
                                             ("1\t0\t4\t16.5\t0\t0\t0\tnan\t1\t0\t1\t1", "column 4 (command)")])
def test_non_numeric(tmp_path, bad, column):
    path = write(tmp_path, item(0, 4, 0, 0, 1), bad)
    msg = load_error(path)
    assert "line 3" in msg and column in msg


@pytest.mark.parametrize("bad", [item(1, 4, "nan", 0, 1), item(1, 4, 0, "inf", 1), item(1, 4, 0, 0, "-inf")])
def test_non_finite_coordinates(tmp_path, bad):
    msg = load_error(write(tmp_path, item(0, 4, 0, 0, 1), bad))
    assert "line 3" in msg and "non-finite" in msg


def test_infinite_yaw(tmp_path):
    msg = load_error(write(tmp_path, item(0, 4, 0, 0, 1), item(1, 4, 1, 0, 1, yaw="inf")))
    assert "line 3" in msg and "yaw" in msg


def test_latitude_out_of_range(tmp_path):
    msg = load_error(write(tmp_path, item(0, 0, *HOME), item(1, 3, 95.0, 0, 1), item(2, 3, 0, 0, 1)))
    assert "line 3" in msg and "latitude" in msg


def test_unsupported_frame(tmp_path):
    msg = load_error(write(tmp_path, item(0, 4, 0, 0, 1), item(1, 2, 1, 0, 1)))
    assert "line 3" in msg and "MAV_FRAME_MISSION (2)" in msg and "MAV_FRAME_LOCAL_ENU" in msg


def test_unsupported_command(tmp_path):
    msg = load_error(write(tmp_path, item(0, 4, 0, 0, 1), item(1, 4, 0, 0, 1), item(2, 4, 1, 0, 1, command=22)))
    assert "line 4" in msg and "MAV_CMD_NAV_TAKEOFF (22)" in msg


def test_mixed_local_and_global(tmp_path):
    msg = load_error(write(tmp_path, item(0, 4, 0, 0, 1), item(1, 3, *HOME)))
    assert "line 3" in msg and "mixes local and global" in msg


@pytest.mark.parametrize("lines", [[], [item(0, 4, 0, 0, 1)], [item(0, 0, *HOME)],
                                   [item(0, 0, *HOME), item(1, 3, HOME[0], HOME[1], 5)]])
def test_fewer_than_two_waypoints(tmp_path, lines):
    assert "fewer than two waypoints" in load_error(write(tmp_path, *lines))


def test_a_single_global_item_is_only_the_home(tmp_path):
    assert "(0 waypoint after the home item 1)" in load_error(write(tmp_path, item(0, 3, *HOME)))


def test_consecutive_identical_waypoints(tmp_path):
    path = write(tmp_path, item(0, 4, 0, 0, 1), "# comment", item(1, 4, 1, 2, 3), item(2, 4, 1, 2, 3),
                 item(3, 4, 0, 0, 1))
    msg = load_error(path)
    assert "items 2 and 3" in msg and "lines 4 and 5" in msg and "same point" in msg


def test_consecutive_identical_waypoints_in_a_global_file_count_the_home_item(tmp_path):
    lat, lon, _ = HOME
    path = write(tmp_path, item(0, 0, *HOME), item(1, 3, lat, lon, 5), item(2, 3, lat, lon + 1e-4, 5),
                 item(3, 0, lat, lon + 1e-4, HOME[2] + 5))  # the same point in AMSL altitude
    msg = load_error(path)
    assert "items 3 and 4" in msg and "lines 4 and 5" in msg


def test_global_needs_home(tmp_path):
    lat, lon, _ = HOME
    path = write(tmp_path, item(0, 6, lat, lon, 0), item(1, 6, lat, lon, 5), item(2, 6, lat, lon, 9))
    msg = load_error(path)
    assert "line 2" in msg and "pass --home LAT,LON,ALT" in msg


def test_bad_explicit_home(tmp_path):
    path = write(tmp_path, item(0, 0, *HOME), item(1, 3, HOME[0], HOME[1], 5), item(2, 3, HOME[0], HOME[1], 9))
    assert "latitude" in load_error(path, home=(123.0, 0.0, 0.0))


def test_error_is_a_value_error():
    assert issubclass(WaypointFileError, ValueError)


def test_parse_home():
    assert parse_home("47.5, 8.25,400") == (47.5, 8.25, 400.0)
    for bad in ("47.5,8.25", "a,b,c", "95,0,0", "nan,0,0"):
        with pytest.raises(ValueError):
            parse_home(bad)


# --- writing and round trips --------------------------------------------------------------------------------------

def _points(rng: np.random.Generator, n: int = 12) -> np.ndarray:
    return np.column_stack([rng.uniform(-500, 500, (n, 2)), rng.uniform(1, 120, n)])


@pytest.mark.parametrize("frame", ["local_enu", "local_ned"])
def test_local_round_trip_is_exact(tmp_path, frame):
    rng = np.random.default_rng(7)
    pos = _points(rng)
    yaws = rng.uniform(-math.pi, math.pi, len(pos))
    yaws[3] = math.nan
    path = tmp_path / "rt.waypoints"
    write_waypoints(path, pos, yaws, frame=frame)
    wps = load_waypoints(path)
    np.testing.assert_array_equal(wps.positions, pos)
    np.testing.assert_allclose(wps.yaws, yaws, atol=1e-12)
    assert np.isnan(wps.yaws[3])
    assert path.read_text().splitlines()[0] == "QGC WPL 110"


@pytest.mark.parametrize(("frame", "code"), [("global", 0), ("global_relative_alt", 3)])
def test_global_round_trip(tmp_path, frame, code):
    pos = _points(np.random.default_rng(8))
    path = tmp_path / "g.waypoints"
    write_waypoints(path, pos, frame=frame, home=HOME)
    rows = [line.split("\t") for line in path.read_text().splitlines()[1:]]
    assert [int(r[2]) for r in rows] == [0] + [code] * len(pos)  # item 0: home, AMSL
    assert tuple(float(v) for v in rows[0][8:11]) == HOME
    np.testing.assert_allclose(load_waypoints(path).positions, pos, atol=1e-6)
    # written with full precision: the latitude column matches the geodetic point to ~1e-15 deg
    lla = enu_to_geodetic(pos, HOME)
    np.testing.assert_array_equal([float(r[8]) for r in rows[1:]], lla[:, 0])


def test_writer_defaults_nan_yaw_and_mavwp_columns(tmp_path):
    path = tmp_path / "d.waypoints"
    write_waypoints(path, [[0, 0, 1], [1, 2, 3]])
    lines = path.read_text().splitlines()
    assert lines[1] == "0\t1\t4\t16\t0.0\t0.0\t0.0\tnan\t0.0\t0.0\t1.0\t1"
    assert lines[2] == "1\t0\t4\t16\t0.0\t0.0\t0.0\tnan\t1.0\t2.0\t3.0\t1"


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"positions_enu": [[0, 0, 1]]}, "at least two"),
    ({"positions_enu": [[0, 0, 1], [0, 0, 1]]}, "same point"),
    ({"positions_enu": [[0, 0, 1], [0, 0, math.inf]]}, "finite"),
    ({"positions_enu": [[0, 0], [1, 1]]}, "shape"),
    ({"positions_enu": [[0, 0, 1], [1, 0, 1]], "frame": "mission"}, "unknown frame"),
    ({"positions_enu": [[0, 0, 1], [1, 0, 1]], "frame": "global"}, "needs home"),
    ({"positions_enu": [[0, 0, 1], [1, 0, 1]], "yaws": [0.0]}, "yaws"),
])
def test_writer_rejects_what_the_reader_would(tmp_path, kwargs, match):
    with pytest.raises(ValueError, match=match):
        write_waypoints(tmp_path / "x.waypoints", **kwargs)


def test_waypoint_list_validation_and_equality():
    a = WaypointList([[0, 0, 1], [1, 0, 1]], [math.nan, 0.0], "a")
    assert a == WaypointList(np.array([[0, 0, 1], [1, 0, 1]]), np.array([math.nan, 0.0]), "a")
    assert a != WaypointList([[0, 0, 1], [1, 0, 2]], [math.nan, 0.0], "a")
    with pytest.raises(ValueError):
        WaypointList([[0, 0, 1]], [0.0, 0.0], "bad")
    with pytest.raises(ValueError):
        WaypointList([[0, 0, math.nan]], [0.0], "bad")
