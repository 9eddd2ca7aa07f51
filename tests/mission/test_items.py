"""Mission items: the MISSION_ITEM_INT round trip, the deprecated MISSION_ITEM, every validation rule, ENU positions."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink

from flightstack.mission.geodesy import meridian_radius_m, prime_vertical_radius_m
from flightstack.mission.items import (
    INT32_MAX,
    MissionItem,
    MissionLimits,
    MissionRejection,
    float_to_xy,
    items_to_enu,
    validate_item,
    validate_mission,
    xy_to_float,
)

HOME = (47.397742, 8.545594, 488.0)
LAT_E7, LON_E7 = 473977420, 85455940  # HOME in degE7

WP = mavlink.MAV_CMD_NAV_WAYPOINT
TAKEOFF = mavlink.MAV_CMD_NAV_TAKEOFF
LAND = mavlink.MAV_CMD_NAV_LAND
RTL = mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH
SPEED = mavlink.MAV_CMD_DO_CHANGE_SPEED
LOITER_TIME = mavlink.MAV_CMD_NAV_LOITER_TIME
LOITER_UNLIM = mavlink.MAV_CMD_NAV_LOITER_UNLIM
JUMP = mavlink.MAV_CMD_DO_JUMP
MISSION = mavlink.MAV_FRAME_MISSION
REL_INT = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
REL = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT
ENU = mavlink.MAV_FRAME_LOCAL_ENU
NED = mavlink.MAV_FRAME_LOCAL_NED


def wire(msg):
    """``msg`` through MAVLink 2 bytes: packed by system 255 and parsed back."""
    (parsed,) = mavlink.MAVLink(None).parse_buffer(msg.pack(mavlink.MAVLink(None, srcSystem=255, srcComponent=190)))
    return parsed


def waypoint(seq=0, frame=REL_INT, x=LAT_E7, y=LON_E7, z=10.0, **kw) -> MissionItem:
    return MissionItem(seq=seq, frame=frame, command=WP, x=x, y=y, z=z, **kw)


# --- the wire ------------------------------------------------------------------------------------------------------

f32 = st.floats(width=32, allow_nan=True, allow_infinity=True)
items_st = st.builds(
    MissionItem,
    seq=st.integers(0, 0xFFFF), frame=st.integers(0, 0xFF), command=st.integers(0, 0xFFFF),
    current=st.integers(0, 0xFF), autocontinue=st.integers(0, 0xFF),
    param1=f32, param2=f32, param3=f32, param4=f32,
    x=st.integers(-(2**31), 2**31 - 1), y=st.integers(-(2**31), 2**31 - 1), z=f32,
    mission_type=st.integers(0, 0xFF),
)


@pytest.mark.timeout(60)
@given(item=items_st, target=st.tuples(st.integers(0, 255), st.integers(0, 255)))
def test_mission_item_int_round_trip_through_bytes(item, target):
    msg = wire(item.to_message(*target))
    assert msg.get_type() == "MISSION_ITEM_INT"
    assert (msg.target_system, msg.target_component) == target
    back = MissionItem.from_message(msg)
    assert back == item
    for f in dataclasses.fields(MissionItem):  # field by field too, NaN where NaN
        a, b = getattr(item, f.name), getattr(back, f.name)
        assert a == b or (isinstance(a, float) and math.isnan(a) and math.isnan(b)), f.name


@pytest.mark.timeout(10)
def test_deprecated_mission_item_is_scaled_and_rounded():
    g = wire(mavlink.MAVLink_mission_item_message(1, 1, 3, REL, WP, 0, 1, 0, 2, 0, math.nan,
                                                  47.3977419, -8.5455941, 12.5, 0))
    item = MissionItem.from_message(g)
    # float32 on the wire: 47.3977419 arrives as 47.397743225097656, -8.5455941 as -8.545594215393066
    assert float(np.float32(47.3977419)) == 47.397743225097656
    assert (item.x, item.y) == (473977432, -85455942)
    assert (item.seq, item.frame, item.command, item.param2, item.z) == (3, REL, WP, 2.0, 12.5)
    assert math.isnan(item.param4)
    local = MissionItem.from_message(wire(mavlink.MAVLink_mission_item_message(
        1, 1, 0, NED, WP, 0, 1, 0, 0, 0, 0, 1.25, -3.5, -4.0, 0)))
    assert (local.x, local.y, local.z) == (12500, -35000, -4.0)  # metres * 1e4
    nan = MissionItem.from_message(wire(mavlink.MAVLink_mission_item_message(
        1, 1, 0, REL, WP, 0, 1, 0, 0, 0, 0, math.nan, math.inf, 5.0, 0)))
    assert nan.x == INT32_MAX and nan.y == INT32_MAX and math.isnan(nan.x_value)


@pytest.mark.timeout(10)
def test_xy_scaling_per_frame():
    assert float_to_xy(REL, 47.3977419) == 473977419
    assert float_to_xy(mavlink.MAV_FRAME_MISSION, 1.0) == 10_000_000
    assert float_to_xy(ENU, 1.0) == 10_000 and float_to_xy(NED, -0.00005) == 0  # round half to even
    assert xy_to_float(REL_INT, 473977419) == 47.3977419 and xy_to_float(ENU, 12345) == 1.2345
    assert math.isnan(xy_to_float(ENU, INT32_MAX))


@pytest.mark.timeout(10)
def test_item_field_checks_and_nan_equality():
    with pytest.raises(ValueError, match="frame must lie in 0..255"):
        MissionItem(0, 256, WP)
    with pytest.raises(ValueError, match="seq"):
        MissionItem(-1, 6, WP)
    with pytest.raises(TypeError, match="x must be an integer"):
        MissionItem(0, 6, WP, x=1.5)
    with pytest.raises(ValueError, match="int32"):
        MissionItem(0, 6, WP, x=2**31).to_message(1, 1)
    a, b = waypoint(param4=math.nan), waypoint(param4=float("nan"))
    assert a == b and hash(a) == hash(b) and len({a, b}) == 1
    assert a != waypoint(param4=0.0)
    with pytest.raises(TypeError, match="MISSION_ITEM_INT or MISSION_ITEM"):
        MissionItem.from_message(mavlink.MAVLink_mission_count_message(1, 1, 3, 0))


# --- validation: every rule gives its code ---------------------------------------------------------------------------

LIMITS = MissionLimits(max_items=5, altitude_min_m=0.0, altitude_max_m=100.0, max_speed_m_s=12.0, max_distance_m=500.0)
R = mavlink
CASES = {
    "unsupported command": (MissionItem(0, REL_INT, mavlink.MAV_CMD_DO_SET_SERVO), R.MAV_MISSION_UNSUPPORTED),
    "unsupported condition": (MissionItem(0, MISSION, mavlink.MAV_CMD_CONDITION_YAW), R.MAV_MISSION_UNSUPPORTED),
    "loiter time negative": (MissionItem(0, REL_INT, LOITER_TIME, param1=-2.0, x=LAT_E7, y=LON_E7, z=5.0),
                             R.MAV_MISSION_INVALID_PARAM1),
    "loiter time NaN": (MissionItem(0, REL_INT, LOITER_TIME, param1=math.nan, x=LAT_E7, y=LON_E7, z=5.0),
                        R.MAV_MISSION_INVALID_PARAM1),
    "loiter without a position": (MissionItem(0, REL_INT, LOITER_UNLIM, x=INT32_MAX, y=LON_E7, z=5.0),
                                  R.MAV_MISSION_INVALID_PARAM5_X),
    "loiter in MAV_FRAME_MISSION": (MissionItem(0, MISSION, LOITER_TIME, param1=3.0), R.MAV_MISSION_UNSUPPORTED_FRAME),
    "unlimited loiter yaw inf": (MissionItem(0, REL_INT, LOITER_UNLIM, param4=math.inf, x=LAT_E7, y=LON_E7, z=5.0),
                                 R.MAV_MISSION_INVALID_PARAM4),
    "delay negative": (MissionItem(0, MISSION, mavlink.MAV_CMD_NAV_DELAY, param1=-2.0), R.MAV_MISSION_INVALID_PARAM1),
    "condition delay NaN": (MissionItem(0, MISSION, mavlink.MAV_CMD_CONDITION_DELAY, param1=math.nan),
                            R.MAV_MISSION_INVALID_PARAM1),
    "delay in a body frame": (MissionItem(0, mavlink.MAV_FRAME_BODY_FRD, mavlink.MAV_CMD_NAV_DELAY, param1=1.0),
                              R.MAV_MISSION_UNSUPPORTED_FRAME),
    "jump target -1": (MissionItem(0, MISSION, JUMP, param1=-1.0, param2=1.0), R.MAV_MISSION_INVALID_PARAM1),
    "jump target 1.5": (MissionItem(0, MISSION, JUMP, param1=1.5, param2=1.0), R.MAV_MISSION_INVALID_PARAM1),
    "jump repeat 0.5": (MissionItem(0, MISSION, JUMP, param1=0.0, param2=0.5), R.MAV_MISSION_INVALID_PARAM2),
    "fence item": (waypoint(mission_type=mavlink.MAV_MISSION_TYPE_FENCE), R.MAV_MISSION_UNSUPPORTED),
    "AMSL frame": (waypoint(frame=mavlink.MAV_FRAME_GLOBAL_INT), R.MAV_MISSION_UNSUPPORTED_FRAME),
    "waypoint in MAV_FRAME_MISSION": (waypoint(frame=mavlink.MAV_FRAME_MISSION), R.MAV_MISSION_UNSUPPORTED_FRAME),
    "RTL in body frame": (MissionItem(0, mavlink.MAV_FRAME_BODY_FRD, RTL), R.MAV_MISSION_UNSUPPORTED_FRAME),
    "hold NaN": (waypoint(param1=math.nan), R.MAV_MISSION_INVALID_PARAM1),
    "hold negative": (waypoint(param1=-1.0), R.MAV_MISSION_INVALID_PARAM1),
    "radius inf": (waypoint(param2=math.inf), R.MAV_MISSION_INVALID_PARAM2),
    "radius negative": (waypoint(param2=-0.5), R.MAV_MISSION_INVALID_PARAM2),
    "pass radius NaN": (waypoint(param3=math.nan), R.MAV_MISSION_INVALID_PARAM3),
    "yaw inf": (waypoint(param4=-math.inf), R.MAV_MISSION_INVALID_PARAM4),
    "takeoff yaw inf": (MissionItem(0, REL_INT, TAKEOFF, param4=math.inf, x=LAT_E7, y=LON_E7, z=5.0),
                        R.MAV_MISSION_INVALID_PARAM4),
    "latitude 90.0000001": (waypoint(x=900000001), R.MAV_MISSION_INVALID_PARAM5_X),
    "latitude not given": (waypoint(x=INT32_MAX), R.MAV_MISSION_INVALID_PARAM5_X),
    "longitude -180.0000001": (waypoint(y=-1800000001), R.MAV_MISSION_INVALID_PARAM6_Y),
    "local x not given": (waypoint(frame=ENU, x=INT32_MAX, y=0), R.MAV_MISSION_INVALID_PARAM5_X),
    "local y beyond int32": (waypoint(frame=NED, x=0, y=-(2**31) - 1), R.MAV_MISSION_INVALID_PARAM6_Y),
    "altitude NaN": (waypoint(z=math.nan), R.MAV_MISSION_INVALID_PARAM7),
    "altitude too high": (waypoint(z=100.5), R.MAV_MISSION_INVALID_PARAM7),
    "below home": (waypoint(z=-0.1), R.MAV_MISSION_INVALID_PARAM7),
    "NED down is up": (waypoint(frame=NED, x=0, y=0, z=0.5), R.MAV_MISSION_INVALID_PARAM7),
    "land altitude inf": (MissionItem(0, REL_INT, LAND, x=LAT_E7, y=LON_E7, z=math.inf), R.MAV_MISSION_INVALID_PARAM7),
    "too far (local)": (waypoint(frame=ENU, x=4_000_000, y=3_000_001, z=5.0), R.MAV_MISSION_INVALID),
    "speed zero": (MissionItem(0, R.MAV_FRAME_MISSION, SPEED, param1=1, param2=0.0), R.MAV_MISSION_INVALID_PARAM2),
    "speed -1": (MissionItem(0, REL_INT, SPEED, param1=1, param2=-1.0), R.MAV_MISSION_INVALID_PARAM2),
    "speed too high": (MissionItem(0, REL_INT, SPEED, param1=1, param2=12.5), R.MAV_MISSION_INVALID_PARAM2),
    "speed NaN": (MissionItem(0, REL_INT, SPEED, param1=1, param2=math.nan), R.MAV_MISSION_INVALID_PARAM2),
    "speed type 4": (MissionItem(0, REL_INT, SPEED, param1=4, param2=5.0), R.MAV_MISSION_INVALID_PARAM1),
}


@pytest.mark.timeout(10)
@pytest.mark.parametrize("case", sorted(CASES))
def test_each_rule_gives_its_code(case):
    item, code = CASES[case]
    got = validate_item(dataclasses.replace(item, seq=2), LIMITS)
    assert isinstance(got, MissionRejection)
    assert (got.result, got.seq) == (code, 2), got.message
    assert got.message.startswith("Item 2 (") and got.message.endswith(".")


VALID = {
    "waypoint": waypoint(param1=2.0, param2=0.5, param3=-1.0, param4=math.nan),
    "waypoint at the limits": waypoint(x=900000000, y=-1800000000, z=100.0),
    "relative float frame": waypoint(frame=REL),
    "local ENU": waypoint(frame=ENU, x=3_000_000, y=-3_999_999, z=0.0),
    "local NED": waypoint(frame=NED, x=10_000, y=0, z=-100.0),
    "takeoff": MissionItem(0, REL_INT, TAKEOFF, param1=math.nan, x=LAT_E7, y=LON_E7, z=5.0),
    "land": MissionItem(0, REL_INT, LAND, param1=math.nan, param2=math.nan, x=LAT_E7, y=LON_E7, z=0.0),
    "RTL in MAV_FRAME_MISSION": MissionItem(0, mavlink.MAV_FRAME_MISSION, RTL, param1=math.nan, z=math.nan),
    "RTL in a global frame": MissionItem(0, REL_INT, RTL),
    "speed": MissionItem(0, mavlink.MAV_FRAME_MISSION, SPEED, param1=1, param2=12.0, param3=-1.0, z=math.nan),
    "loiter time (fixed-wing params unused)": MissionItem(0, REL_INT, LOITER_TIME, param1=5.0, param2=1.0,
                                                          param3=-20.0, param4=math.inf, x=LAT_E7, y=LON_E7, z=5.0),
    "unlimited loiter": MissionItem(0, ENU, LOITER_UNLIM, param3=10.0, param4=math.nan, x=10_000, y=0, z=3.0),
    "delay": MissionItem(0, MISSION, mavlink.MAV_CMD_NAV_DELAY, param1=4.0, param2=-1, param3=-1, param4=-1),
    "condition delay": MissionItem(0, REL_INT, mavlink.MAV_CMD_CONDITION_DELAY, param1=0.0),
    "jump": MissionItem(0, MISSION, JUMP, param1=3.0, param2=2.0, param3=math.nan),
    "camera trigger distance": MissionItem(0, MISSION, mavlink.MAV_CMD_DO_SET_CAM_TRIGG_DIST, param1=25.0),
    "image capture, any frame": MissionItem(0, mavlink.MAV_FRAME_GLOBAL_INT, mavlink.MAV_CMD_IMAGE_START_CAPTURE,
                                            param1=math.nan, x=INT32_MAX, z=math.inf),
    "gimbal": MissionItem(0, MISSION, mavlink.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, param1=-90.0, param2=math.nan),
    "region of interest": MissionItem(0, REL_INT, mavlink.MAV_CMD_DO_SET_ROI_LOCATION, x=LAT_E7, y=LON_E7, z=2.0),
}


@pytest.mark.timeout(10)
def test_time_of_day_delays_and_endless_jumps_are_refused_saying_why():
    """NAV_DELAY param1 -1 waits for a time of day (param2..4), DO_JUMP param2 -1 repeats forever: neither is flown."""
    clock = validate_item(MissionItem(2, MISSION, mavlink.MAV_CMD_NAV_DELAY, param1=-1.0, param2=14.0), LIMITS)
    assert clock.result == mavlink.MAV_MISSION_INVALID_PARAM1 and "time of day" in clock.message
    forever = validate_item(MissionItem(2, MISSION, JUMP, param1=0.0, param2=-1.0), LIMITS)
    assert forever.result == mavlink.MAV_MISSION_INVALID_PARAM2 and "repeating forever" in forever.message


@pytest.mark.timeout(10)
def test_a_jump_must_target_an_item_of_the_mission():
    items = [waypoint(seq=0, z=5.0), waypoint(seq=1, z=6.0), MissionItem(2, MISSION, JUMP, param1=3.0, param2=1.0)]
    got = validate_mission(items, LIMITS)
    assert (got.result, got.seq) == (mavlink.MAV_MISSION_INVALID_PARAM1, 2) and "items 0..2" in got.message
    assert validate_mission([*items[:2], dataclasses.replace(items[2], param1=0.0)], LIMITS) is None


@pytest.mark.timeout(10)
@pytest.mark.parametrize("case", sorted(VALID))
def test_valid_items_pass(case):
    assert validate_item(VALID[case], LIMITS) is None


@pytest.mark.timeout(10)
def test_global_distance_is_checked_with_a_home():
    north = waypoint(x=LAT_E7 + 50_000)  # 0.005 deg north of home: about 556 m
    assert validate_item(north, LIMITS) is None  # no home: the distance cannot be known
    got = validate_item(north, LIMITS, home=HOME)
    assert got.result == mavlink.MAV_MISSION_INVALID and "556 m from home" in got.message
    assert validate_item(waypoint(x=LAT_E7 + 40_000), LIMITS, home=HOME) is None  # about 445 m


@pytest.mark.timeout(10)
def test_validate_mission_size_sequence_and_first_bad_item():
    good = [waypoint(seq=i, z=5.0 + i) for i in range(5)]
    assert validate_mission(good, LIMITS) is None
    assert validate_mission([], LIMITS) is None
    too_many = validate_mission([*good, waypoint(seq=5)], LIMITS)
    assert (too_many.result, too_many.seq) == (mavlink.MAV_MISSION_NO_SPACE, None)
    assert "6 items" in too_many.message and "at most 5" in too_many.message
    swapped = validate_mission([good[0], good[2], good[1]], LIMITS)
    assert (swapped.result, swapped.seq) == (mavlink.MAV_MISSION_INVALID_SEQUENCE, 2)
    gap = validate_mission([good[0], dataclasses.replace(good[1], seq=2)], LIMITS)
    assert (gap.result, gap.seq) == (mavlink.MAV_MISSION_INVALID_SEQUENCE, 2)
    bad = [*good[:3], dataclasses.replace(good[3], z=200.0), dataclasses.replace(good[4], param1=-1.0)]
    first = validate_mission(bad, LIMITS)
    assert (first.result, first.seq) == (mavlink.MAV_MISSION_INVALID_PARAM7, 3)
    assert validate_mission([waypoint(seq=0, z=119.0)]) is None  # the default limits: up to 120 m


@pytest.mark.timeout(10)
def test_limits_are_checked():
    for bad in ({"max_items": -1}, {"altitude_min_m": 5.0, "altitude_max_m": 1.0}, {"max_speed_m_s": 0.0},
                {"max_distance_m": -1.0}):
        with pytest.raises(ValueError):
            MissionLimits(**bad)


# --- positions in world ENU ------------------------------------------------------------------------------------------

@pytest.mark.timeout(10)
def test_items_to_enu_local_frames():
    items = [
        waypoint(seq=0, frame=ENU, x=35_000, y=-20_000, z=4.0),   # east 3.5, north -2, up 4
        waypoint(seq=1, frame=NED, x=10_000, y=20_000, z=-3.0),   # north 1, east 2, down -3
        MissionItem(2, mavlink.MAV_FRAME_MISSION, RTL),            # no position: no row
        MissionItem(3, mavlink.MAV_FRAME_MISSION, SPEED, param1=1, param2=3.0),
        MissionItem(4, ENU, LAND, x=1, y=2, z=0.0),
    ]
    np.testing.assert_array_equal(items_to_enu(items), [[3.5, -2.0, 4.0], [2.0, 1.0, 3.0], [1e-4, 2e-4, 0.0]])
    assert items_to_enu([]).shape == (0, 3)


@pytest.mark.timeout(10)
def test_items_to_enu_global_relative_about_home():
    lat = HOME[0]
    d_e7 = 1000  # 1e-4 deg
    items = [
        MissionItem(0, REL_INT, TAKEOFF, x=LAT_E7, y=LON_E7, z=5.0),
        waypoint(seq=1, x=LAT_E7 + d_e7, y=LON_E7, z=10.0),
        waypoint(seq=2, frame=REL, x=LAT_E7, y=LON_E7 - d_e7, z=0.0),
    ]
    enu = items_to_enu(items, HOME)
    np.testing.assert_allclose(enu[0], [0.0, 0.0, 5.0], atol=1e-6)  # home itself, 5 m up
    north_m = meridian_radius_m(lat) * math.radians(1e-4)  # about 11.1 m
    np.testing.assert_allclose(enu[1], [0.0, north_m, 10.0], atol=1e-3)
    west_m = prime_vertical_radius_m(lat) * math.cos(math.radians(lat)) * math.radians(1e-4)  # about 7.5 m
    np.testing.assert_allclose(enu[2], [-west_m, 0.0, 0.0], atol=1e-3)
    assert 11.0 < north_m < 11.2 and 7.4 < west_m < 7.6
    with pytest.raises(ValueError, match="home"):
        items_to_enu(items)
    with pytest.raises(ValueError, match="MAV_FRAME_GLOBAL_INT"):
        items_to_enu([waypoint(frame=mavlink.MAV_FRAME_GLOBAL_INT)], HOME)
    with pytest.raises(ValueError, match="no position"):
        items_to_enu([waypoint(frame=ENU, x=INT32_MAX)])
