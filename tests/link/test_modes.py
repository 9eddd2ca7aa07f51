"""PX4's mode layout, checked against its C union (px4_custom_mode.h) laid out with struct, and the refusals."""

import struct

import pytest
from pymavlink.dialects.v20 import common as mavlink

from flightstack.link.modes import PX4_MODES, SETTABLE, custom_mode, name, requested, split, vehicle_mode
from flightstack.mission.commander import Event, Mode

CUSTOM = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED


def px4_union(main: int, sub: int) -> int:
    """union px4_custom_mode { struct { uint16_t reserved; uint8_t main_mode; uint8_t sub_mode; }; uint32_t data; }"""
    return struct.unpack("<I", struct.pack("<HBB", 0, main, sub))[0]


@pytest.mark.parametrize("mode, main, sub", [(Mode.TAKEOFF, 4, 2), (Mode.HOLD, 4, 3), (Mode.MISSION, 4, 4),
                                             (Mode.RTL, 4, 5), (Mode.LAND, 4, 6), (Mode.DISARMED, 4, 1)])
def test_each_mode_is_announced_in_px4s_layout(mode, main, sub):
    assert custom_mode(mode) == px4_union(main, sub) and split(custom_mode(mode)) == (main, sub)
    base = CUSTOM | (ARMED if mode.airborne else 0)
    assert vehicle_mode(base, custom_mode(mode)) is mode


def test_disarmed_and_armed_share_auto_ready_and_the_armed_flag_tells_them_apart():
    assert custom_mode(Mode.ARMED) == custom_mode(Mode.DISARMED) == 0x01040000
    assert vehicle_mode(CUSTOM | ARMED, 0x01040000) is Mode.ARMED and vehicle_mode(CUSTOM, 0x01040000) is Mode.DISARMED
    assert vehicle_mode(0, 0x01040000) is None and vehicle_mode(CUSTOM, px4_union(3, 0)) is None  # POSCTL: not ours


def test_mavsdk_and_qgc_requests_map_to_the_executive_and_nothing_else_does():
    assert requested(CUSTOM, 4, 3) is Event.HOLD and requested(CUSTOM, 4, 4) is Event.START
    assert requested(CUSTOM, 4, 5) is Event.RTL and requested(CUSTOM, 4, 6) is Event.LAND
    assert requested(CUSTOM, 4, 2) is Event.TAKEOFF
    assert set(SETTABLE.values()) == {Event.TAKEOFF, Event.HOLD, Event.START, Event.RTL, Event.LAND}
    for main, sub, words in ((6, 0, "OFFBOARD"), (3, 0, "POSCTL"), (4, 1, "AUTO_READY"), (4, 7, "AUTO_RTGS"),
                             (42, 0, "main mode 42"), (4, 99, "AUTO_sub mode 99")):
        refusal = requested(CUSTOM, main, sub)
        assert isinstance(refusal, str) and words in refusal and "AUTO_LOITER" in refusal
    assert "CUSTOM_MODE_ENABLED" in requested(0, 4, 3)
    assert {name(*p) for p in PX4_MODES.values()} == {"AUTO_READY", "AUTO_TAKEOFF", "AUTO_LOITER", "AUTO_MISSION",
                                                       "AUTO_RTL", "AUTO_LAND"}
