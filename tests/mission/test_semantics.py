"""Mission items -> the planned flight: legs, holds, speeds, the end, refusals."""

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from flightstack.mission.items import MissionItem
from flightstack.mission.semantics import DEFAULT_RADIUS_M, MissionRefused, plan_mission
from flightstack.params import VehicleParams

P = VehicleParams()
ENU = mavlink.MAV_FRAME_LOCAL_ENU


def wp(seq, x, y, z, hold=0.0, radius=0.0, yaw=math.nan, frame=ENU):
    return MissionItem(seq, frame, mavlink.MAV_CMD_NAV_WAYPOINT, param1=hold, param2=radius, param4=yaw,
                       x=round(x * 1e4), y=round(y * 1e4), z=z)


def item(seq, command, **kw):
    return MissionItem(seq, mavlink.MAV_FRAME_MISSION, command, **kw)


def test_a_plain_mission_is_one_leg_at_the_default_speed_ending_in_a_hover():
    m = plan_mission([wp(0, 0, 0, 2), wp(1, 3, 0, 2), wp(2, 3, 4, 2)], P, "linear", 1.0)
    assert m.end == "hold" and m.takeoff_alt_m is None and len(m.segments) == 1
    assert np.allclose(m.start.pos, [0, 0, 2]) and [w.seq for w in m.segments[0].waypoints] == [1, 2]
    assert m.length_m == pytest.approx(7.0) and m.duration_s == pytest.approx(7.0 / 1.0)  # mean speed 1 m/s
    assert m.segments[0].waypoints[0].radius_m == DEFAULT_RADIUS_M


def test_holds_and_speed_changes_split_the_legs_and_land_ends_it():
    items = [MissionItem(0, ENU, mavlink.MAV_CMD_NAV_TAKEOFF, z=3.0), wp(1, 0, 0, 3),
             wp(2, 4, 0, 3, hold=2.0, radius=0.5),
             wp(3, 4, 4, 3), item(4, mavlink.MAV_CMD_DO_CHANGE_SPEED, param1=1, param2=1.0), wp(5, 0, 4, 3),
             MissionItem(6, ENU, mavlink.MAV_CMD_NAV_LAND, x=0, y=0, z=0.0)]
    m = plan_mission(items, P, "linear", 1.5)
    assert m.takeoff_alt_m == pytest.approx(3.0) and m.end == "land" and m.end_seq == 6
    legs = [[w.seq for w in s.waypoints] for s in m.segments]
    assert legs == [[2], [3], [5, 6]]
    assert [s.hold_s for s in m.segments] == [2.0, 0.0, 0.0]
    assert m.segments[0].waypoints[0].radius_m == 0.5
    assert m.segments[0].trajectory.duration == pytest.approx(4.0 / 1.5)
    assert m.segments[2].trajectory.duration == pytest.approx(8.0 / 1.0)  # after the speed change: 1 m/s
    assert np.allclose(m.segments[2].waypoints[-1].pos, [0, 0, 3])  # the land point at the last altitude


def test_global_items_are_placed_about_the_home():
    home = (47.0, 8.0, 500.0)
    north = MissionItem(1, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_CMD_NAV_WAYPOINT,
                        x=round((47.0 + 10 / 111_195) * 1e7), y=round(8.0 * 1e7), z=2.0)
    start = MissionItem(0, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_CMD_NAV_WAYPOINT,
                        x=round(47.0 * 1e7), y=round(8.0 * 1e7), z=2.0)
    m = plan_mission([start, north], P, "spline", 2.0, home=home)
    assert np.allclose(m.start.pos, [0, 0, 2], atol=0.01)
    assert np.allclose(m.segments[0].waypoints[0].pos, [0, 10, 2], atol=0.05)  # 10 m north


def test_a_yaw_in_degrees_from_north_becomes_the_thesis_yaw():
    m = plan_mission([wp(0, 0, 0, 2, yaw=90.0), wp(1, 2, 0, 2, yaw=0.0)], P, "linear", 1.0)
    assert m.start.yaw_rad == pytest.approx(0.0, abs=1e-12)  # heading east
    assert m.segments[0].waypoints[0].yaw_rad == pytest.approx(math.pi / 2)  # heading north


@pytest.mark.parametrize("items, planner, words, seq", [
    ([wp(0, 0, 0, 2), item(1, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH), wp(2, 1, 0, 2)], "linear",
     "after the mission's RTL", 2),
    ([MissionItem(0, ENU, mavlink.MAV_CMD_NAV_TAKEOFF, z=2.0)], "linear", "no waypoint", None),
    ([MissionItem(0, ENU, mavlink.MAV_CMD_NAV_LAND)], "linear", "needs a waypoint before it", 0),
    ([wp(0, 0, 0, 2), wp(1, 3, 0, 2), wp(2, 0, 0, 2)], "spline", "turns back", 0),  # a cusp: no spline flies it
])
def test_missions_the_vehicle_cannot_fly_are_refused_with_the_item(items, planner, words, seq):
    with pytest.raises(MissionRefused, match=words) as err:
        plan_mission(items, P, planner, 2.0)
    assert err.value.seq == seq


@pytest.mark.parametrize("planner", ["spline", "linear", "minsnap"])
def test_a_speed_beyond_the_limits_is_flown_at_the_fastest_feasible_and_said(planner):
    m = plan_mission([wp(0, 0, 0, 2), wp(1, 30, 0, 2)], P, planner, 40.0)
    assert m.notes and "fastest within the limits" in m.notes[0] and "not 40 m/s" in m.notes[0]
    mean = 30.0 / m.segments[0].trajectory.duration
    assert 1.0 < mean < 40.0


def test_continuing_from_an_item_keeps_the_speed_set_before_it():
    from flightstack.mission.semantics import items_from

    speed = item(1, mavlink.MAV_CMD_DO_CHANGE_SPEED, param1=1, param2=1.0)
    items = [MissionItem(0, ENU, mavlink.MAV_CMD_NAV_TAKEOFF, z=2.0), speed, wp(2, 0, 0, 2), wp(3, 4, 0, 2),
             wp(4, 4, 4, 2)]
    rest = items_from(items, 3)
    assert [i.seq for i in rest] == [1, 3, 4]
    m = plan_mission(rest, P, "linear", 3.0)
    assert m.start.seq == 3 and m.segments[0].trajectory.duration == pytest.approx(4.0 / 1.0)  # still 1 m/s


def test_with_the_legs_planner_each_corner_is_rounded_within_its_items_acceptance_radius():
    items = [wp(0, 0, 0, 3), wp(1, 10, 0, 3, radius=2.0), wp(2, 10, 2, 3, radius=0.5), wp(3, 0, 2, 3)]
    m = plan_mission(items, P, "legs", 5.0)
    (segment,) = m.segments
    traj = segment.trajectory
    assert list(traj.radii_m[1:3]) == [2.0, 0.5]
    t = np.linspace(0, traj.duration, 4001)
    pos = traj.sample(t).pos
    corners, radii = np.array([[10, 0, 3], [10, 2, 3]]), np.array([2.0, 0.5])
    near = np.linalg.norm(pos[:, None, :] - corners[None], axis=2)  # (N, 2)
    on_legs = (np.abs(pos[:, 1]) < 1e-9) | (np.abs(pos[:, 1] - 2) < 1e-9) | (np.abs(pos[:, 0] - 10) < 1e-9)
    # off the straight legs only inside a corner's radius, and no corner passed through
    assert np.all(np.any(near[~on_legs] <= radii + 1e-9, axis=1)) and np.sum(~on_legs) > 100
    assert near.min() > 1e-3
    assert traj.sample(t).vel.max() <= 5.0 + 1e-9


def test_with_the_legs_planner_a_leg_too_fast_for_the_limits_is_flown_slower_and_said():
    m = plan_mission([wp(0, 0, 0, 2), wp(1, 30, 0, 2)], P, "legs", 40.0)
    assert any("the cruise of 40 m/s is not reached" in note for note in m.notes)
    assert m.segments[0].trajectory.sample(np.linspace(0, m.duration_s, 500)).vel[:, 0].max() < 40.0
