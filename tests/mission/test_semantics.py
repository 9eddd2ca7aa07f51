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
    assert [type(s).__name__ for s in m.steps] == ["Segment", "Hover", "Segment", "Segment"]
    assert m.steps[1].hold_s == 2.0 and m.steps[1].waypoints == ()  # item 2 is reached as its leg ends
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
    speed = item(1, mavlink.MAV_CMD_DO_CHANGE_SPEED, param1=1, param2=1.0)
    items = [MissionItem(0, ENU, mavlink.MAV_CMD_NAV_TAKEOFF, z=2.0), speed, wp(2, 0, 0, 2), wp(3, 4, 0, 2),
             wp(4, 4, 4, 2)]
    m = plan_mission(items, P, "linear", 3.0, first_seq=3)
    assert m.start.seq == 3 and m.segments[0].trajectory.duration == pytest.approx(4.0 / 1.0)  # still 1 m/s
    assert m.takeoff_alt_m is None and [w.seq for w in m.segments[0].waypoints] == [4]


def test_a_part_of_the_mission_from_a_first_to_a_last_item_ends_hovering_at_the_last():
    items = [wp(0, 0, 0, 2), wp(1, 4, 0, 2), wp(2, 4, 4, 2), wp(3, 0, 4, 2),
             MissionItem(4, ENU, mavlink.MAV_CMD_NAV_LAND, x=0, y=0, z=0.0)]
    m = plan_mission(items, P, "linear", 2.0, first_seq=1, last_seq=2)
    assert m.start.seq == 1 and [w.seq for s in m.segments for w in s.waypoints] == [2]
    assert m.end == "hold" and m.end_seq is None and m.length_m == pytest.approx(4.0)
    with pytest.raises(MissionRefused, match="no item 7"):
        plan_mission(items, P, "linear", 2.0, first_seq=7)


def reached_in_order(m):
    """(seq, jump_to_seq) of every item the plan reports, in the order flown (the start first)"""
    return [(m.start.seq, None)] + [(w.seq, w.jump_to_seq) for s in m.steps for w in s.waypoints]


def test_loiters_and_delays_hover_for_their_time_where_they_are_reached():
    from flightstack.mission.semantics import Hover

    items = [wp(0, 0, 0, 2), MissionItem(1, ENU, mavlink.MAV_CMD_NAV_LOITER_TIME, param1=3.0, param4=45.0, x=40000,
                                         y=0, z=2),
             item(2, mavlink.MAV_CMD_NAV_DELAY, param1=1.5), wp(3, 4, 4, 2),
             item(4, mavlink.MAV_CMD_CONDITION_DELAY, param1=2.0), wp(5, 0, 4, 2)]
    m = plan_mission(items, P, "linear", 1.0)
    kinds = [(type(s).__name__, s.hold_s if isinstance(s, Hover) else None) for s in m.steps]
    assert kinds == [("Segment", None), ("Hover", 3.0), ("Hover", 1.5), ("Segment", None), ("Hover", 2.0),
                     ("Segment", None)]
    assert reached_in_order(m) == [(0, None), (1, None), (2, None), (3, None), (4, None), (5, None)]
    delay = m.steps[2].waypoints[0]
    assert np.allclose(delay.pos, [4, 0, 2]) and delay.seq == 2  # hovers where the loiter ended
    assert math.isnan(m.steps[0].waypoints[0].yaw_rad)  # LOITER_TIME's param4 is no yaw
    assert m.duration_s == pytest.approx(12.0 / 1.0 + 3.0 + 1.5 + 2.0)  # 12 m at 1 m/s mean, and the hovers


def test_an_unlimited_loiter_ends_the_flight_there_and_leaves_the_items_after_it_to_a_set_current():
    items = [wp(0, 0, 0, 2), MissionItem(1, ENU, mavlink.MAV_CMD_NAV_LOITER_UNLIM, x=30000, y=0, z=2),
             wp(2, 3, 3, 2), MissionItem(3, ENU, mavlink.MAV_CMD_NAV_LAND, x=30000, y=30000, z=0.0)]
    m = plan_mission(items, P, "linear", 1.0)
    assert (m.end, m.end_seq) == ("loiter", 1) and reached_in_order(m) == [(0, None), (1, None)]
    rest = plan_mission(items, P, "linear", 1.0, first_seq=2)
    assert (rest.end, rest.end_seq, rest.start.seq) == ("land", 3, 2)


def test_a_jump_repeats_the_items_from_its_target_with_their_own_seqs():
    square = [wp(0, 0, 0, 2), wp(1, 3, 0, 2), wp(2, 3, 3, 2), wp(3, 0, 3, 2)]
    jump = item(4, mavlink.MAV_CMD_DO_JUMP, param1=1, param2=2)
    m = plan_mission([*square, jump, wp(5, 0, 0, 2)], P, "linear", 2.0)
    lap = [(1, None), (2, None), (3, None)]
    assert reached_in_order(m) == [(0, None), *lap, (4, 1), *lap, (4, 1), *lap, (4, None), (5, None)]
    # one leg flown through: to item 1, three laps of 6 m, twice the 3 m x 3 m diagonal back to item 1, to item 5
    assert len(m.segments) == 1 and m.length_m == pytest.approx(3.0 + 3 * 6.0 + 2 * math.hypot(3, 3) + 3.0)
    once = plan_mission([*square, item(4, mavlink.MAV_CMD_DO_JUMP, param1=1, param2=0)], P, "linear", 2.0)
    assert reached_in_order(once) == [(0, None), *lap, (4, None)]  # repeat 0: passed


def test_a_jump_after_a_hold_is_taken_when_the_hold_is_over():
    items = [wp(0, 0, 0, 2), wp(1, 3, 0, 2, hold=2.0), item(2, mavlink.MAV_CMD_DO_JUMP, param1=0, param2=1)]
    m = plan_mission(items, P, "linear", 1.0)
    assert [type(s).__name__ for s in m.steps] == ["Segment", "Hover", "Hover", "Segment", "Hover", "Hover"]
    assert [(w.seq, w.jump_to_seq) for w in m.steps[2].waypoints] == [(2, 0)] and m.steps[2].hold_s == 0.0
    assert [(w.seq, w.jump_to_seq) for w in m.steps[5].waypoints] == [(2, None)]
    assert m.duration_s == pytest.approx(3 * 3.0 + 2 * 2.0)  # there, back and there again at 1 m/s, two holds


def test_jumps_that_would_unroll_past_the_bound_or_jump_from_nowhere_are_refused():
    from flightstack.mission.semantics import MAX_FLOWN_ITEMS

    loop = [wp(0, 0, 0, 2), wp(1, 3, 0, 2), wp(2, 3, 3, 2), item(3, mavlink.MAV_CMD_DO_JUMP, param1=0,
                                                                  param2=MAX_FLOWN_ITEMS // 4)]
    with pytest.raises(MissionRefused, match=f"more than {MAX_FLOWN_ITEMS} items; repeat fewer") as err:
        plan_mission(loop, P, "linear", 2.0)
    assert err.value.seq is not None
    first = [item(0, mavlink.MAV_CMD_DO_JUMP, param1=1, param2=1), wp(1, 0, 0, 2)]
    with pytest.raises(MissionRefused, match="DO_JUMP needs a waypoint before it") as err:
        plan_mission(first, P, "linear", 2.0)
    assert err.value.seq == 0
    with pytest.raises(MissionRefused, match="NAV_DELAY needs a waypoint before it"):
        plan_mission([item(0, mavlink.MAV_CMD_NAV_DELAY, param1=1.0), wp(1, 0, 0, 2)], P, "linear", 2.0)


def test_camera_and_gimbal_items_are_skipped_with_a_note_per_kind():
    cam = mavlink.MAV_CMD_IMAGE_START_CAPTURE
    items = [wp(0, 0, 0, 2), item(1, mavlink.MAV_CMD_DO_MOUNT_CONTROL, param1=-90), item(2, cam), wp(3, 3, 0, 2),
             item(4, cam), wp(5, 3, 3, 2), item(6, mavlink.MAV_CMD_IMAGE_STOP_CAPTURE)]
    m = plan_mission(items, P, "linear", 1.0)
    assert reached_in_order(m) == [(0, None), (3, None), (5, None)]  # the ground link passes the others
    assert sorted(m.notes) == ["1 DO_MOUNT_CONTROL item skipped: the vehicle has no gimbal",
                               "1 IMAGE_STOP_CAPTURE item skipped: the vehicle has no camera",
                               "2 IMAGE_START_CAPTURE items skipped: the vehicle has no camera"]
    plain = plan_mission([items[0], items[3], items[5]], P, "linear", 1.0)
    assert m.duration_s == pytest.approx(plain.duration_s)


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
