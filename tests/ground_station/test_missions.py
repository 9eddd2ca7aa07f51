"""QGC WPL 110 mission files: exact round trips, what mavwp makes of them, every error naming file and line."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink import mavwp
from pymavlink.dialects.v20 import common as mavlink

from flightstack.mission.items import INT32_MAX, MissionItem
from ground_station.missions import MissionFileError, read_mission_file, write_mission_file

REL_INT = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
WP = mavlink.MAV_CMD_NAV_WAYPOINT


def write(tmp_path: Path, *lines: str, header: str = "QGC WPL 110", name: str = "m.waypoints") -> Path:
    path = tmp_path / name
    path.write_text("\n".join([header, *lines]) + "\n", encoding="utf-8")
    return path


def error(path: Path) -> str:
    with pytest.raises(MissionFileError) as info:
        read_mission_file(path)
    assert str(info.value).startswith(str(path))  # every message names the file
    return str(info.value)


f64 = st.floats(allow_nan=True, allow_infinity=True)
int32 = st.integers(-(2**31), 2**31 - 1)


@st.composite
def missions(draw) -> list[MissionItem]:
    n = draw(st.integers(0, 6))
    return [MissionItem(seq=i, frame=draw(st.integers(0, 255)), command=draw(st.integers(0, 0xFFFF)),
                        current=draw(st.integers(0, 255)), autocontinue=draw(st.integers(0, 255)),
                        param1=draw(f64), param2=draw(f64), param3=draw(f64), param4=draw(f64),
                        x=draw(int32), y=draw(int32), z=draw(f64)) for i in range(n)]


@pytest.mark.timeout(120)
@settings(suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(items=missions())
def test_round_trip_is_exact(tmp_path, items):
    path = tmp_path / "rt.waypoints"
    write_mission_file(path, items)
    back = read_mission_file(path)
    assert back == items
    for a, b in zip(items, back, strict=True):  # bit for bit, signed zeros included
        for name in ("param1", "param2", "param3", "param4", "z"):
            va, vb = getattr(a, name), getattr(b, name)
            assert (math.isnan(va) and math.isnan(vb)) or (va == vb and math.copysign(1, va) == math.copysign(1, vb))


@pytest.mark.timeout(10)
def test_a_hand_written_file(tmp_path):
    path = write(
        tmp_path,
        "# home, as Mission Planner writes it: command 0",
        "0\t1\t0\t0\t0\t0\t0\t0\t47.397742\t8.545594\t488.0\t1",
        "",
        "1 0 6 22 0 0 0 nan 47.3977419 8.5455941 5.5 1",
        "2\t0\t3\t16\t2.5\t0.5\t0\t90\t47.39775\t8.5456\t10\t0",
        "3\t0\t2\t178\t1\t4.5\t-1\t0\t0\t0\t0\t1",
        "4\t0\t1\t16\t0\t0\t0\tnan\t1.2345\t-2\t-3\t1",
        "5\t0\t2\t20\t0\t0\t0\t0\t0\t0\t0\t1",
    )
    items = read_mission_file(path)
    nan = math.nan
    assert items == [
        MissionItem(0, 0, 0, current=1, x=473977420, y=85455940, z=488.0),  # command 0 kept (mavwp makes it 16)
        MissionItem(1, REL_INT, mavlink.MAV_CMD_NAV_TAKEOFF, 0, 1, 0, 0, 0, nan, 473977419, 85455941, 5.5),
        MissionItem(2, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, WP, 0, 0, 2.5, 0.5, 0, 90, 473977500, 85456000, 10.0),
        MissionItem(3, mavlink.MAV_FRAME_MISSION, mavlink.MAV_CMD_DO_CHANGE_SPEED, 0, 1, 1, 4.5, -1, 0, 0, 0, 0),
        MissionItem(4, mavlink.MAV_FRAME_LOCAL_NED, WP, 0, 1, 0, 0, 0, nan, 12345, -20000, -3.0),  # metres * 1e4
        MissionItem(5, mavlink.MAV_FRAME_MISSION, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH),
    ]


@pytest.mark.timeout(10)
def test_written_file_is_what_mavwp_and_people_read(tmp_path):
    items = [MissionItem(0, REL_INT, WP, current=1, param4=math.nan, x=473977419, y=85455941, z=10.25),
             MissionItem(1, mavlink.MAV_FRAME_LOCAL_ENU, WP, param1=1.5, x=INT32_MAX, y=-5, z=2.0)]
    path = tmp_path / "w.waypoints"
    write_mission_file(path, items)
    lines = path.read_text(encoding="utf-8").splitlines()
    assert lines == ["QGC WPL 110",
                     "0\t1\t6\t16\t0.0\t0.0\t0.0\tnan\t47.3977419\t8.5455941\t10.25\t1",
                     "1\t0\t4\t16\t1.5\t0.0\t0.0\t0.0\tnan\t-0.0005\t2.0\t1"]
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(path)) == 2
    w = loader.item(0)
    assert (w.frame, w.command, w.current, w.x, w.y, w.z) == (6, 16, 1, 47.3977419, 8.5455941, 10.25)
    assert math.isnan(loader.item(1).x) and loader.item(1).param1 == 1.5


@pytest.mark.timeout(10)
def test_read_errors_name_file_and_line(tmp_path):
    assert "no such mission file" in error(tmp_path / "missing.waypoints")
    assert "is a directory" in error(tmp_path)
    assert "line 1: expected the header 'QGC WPL 110', found an empty file" in error(write(tmp_path, header=""))
    assert "line 1: expected the header 'QGC WPL 110', found 'QGC WPL 100'" in error(
        write(tmp_path, "0 1 0 16 0 0 0 0 1 2 3 1", header="QGC WPL 100"))
    good = "0\t1\t6\t16\t0\t0\t0\t0\t47.1\t8.5\t10\t1"
    assert "line 4: expected 12 columns" in error(write(tmp_path, good, "# comment", "0 1 6 16 0 0 0 0 47 8 10"))
    assert "line 3: column 9 (x) is not a number: 'north'" in error(
        write(tmp_path, good, "1 0 6 16 0 0 0 0 north 8 10 1"))
    assert "line 2: column 3 (frame) is not an integer: '6.5'" in error(write(tmp_path, "0 1 6.5 16 0 0 0 0 1 2 3 1"))
    assert "line 3: frame must lie in 0..255, got 300" in error(write(tmp_path, good, "1 0 300 16 0 0 0 0 1 2 3 1"))
    bad_utf8 = tmp_path / "b.waypoints"
    bad_utf8.write_bytes(b"QGC WPL 110\n0 1 6 16 0 0 0 0 1 2 3 1\n\xff\n")
    assert "line 3: not UTF-8" in error(bad_utf8)


@pytest.mark.timeout(10)
def test_empty_mission_file(tmp_path):
    path = tmp_path / "empty.waypoints"
    write_mission_file(path, [])
    assert path.read_text(encoding="utf-8") == "QGC WPL 110\n"
    assert read_mission_file(path) == []


@pytest.mark.timeout(10)
def test_write_errors(tmp_path):
    path = tmp_path / "x.waypoints"
    with pytest.raises(MissionFileError, match="item 1 has sequence number 5"):
        write_mission_file(path, [MissionItem(0, 6, 16), MissionItem(5, 6, 16)])
    with pytest.raises(MissionFileError, match="mission type 1"):
        write_mission_file(path, [MissionItem(0, 6, 16, mission_type=mavlink.MAV_MISSION_TYPE_FENCE)])
    with pytest.raises(MissionFileError, match="int32"):
        write_mission_file(path, [MissionItem(0, 6, 16, x=2**31)])
    with pytest.raises(MissionFileError, match="cannot write"):
        write_mission_file(tmp_path / "no" / "such" / "dir.waypoints", [])
    assert not path.exists()
