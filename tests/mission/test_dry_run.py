"""The dry run: the flight executive on a perfectly tracked reference, against the timeline derived from the flight
settings by hand and against the same mission flown through the truth plant."""

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from flightstack.control.pipeline import ControlPipeline
from flightstack.control.registry import make_controller
from flightstack.estimation.noise import SensorNoise
from flightstack.mission.commander import Mode
from flightstack.mission.dry_run import dry_run, straight_leg_length_m
from flightstack.mission.flight import FlightExecutive, FlightSettings, Reached
from flightstack.mission.items import MissionItem
from flightstack.mission.semantics import plan_mission
from flightstack.params import VehicleParams
from flightstack.vehicle import Vehicle
from sitl.world import World

P = VehicleParams()
S = FlightSettings()
ENU = mavlink.MAV_FRAME_LOCAL_ENU
PERIOD_USEC = 4000


def at(seq, command, x, y, z, **params):
    """An item at (x, y, z) [m] local ENU, with no yaw (param4 NaN: the vehicle keeps its heading) unless given."""
    return MissionItem(seq, ENU, command, x=round(x * 1e4), y=round(y * 1e4), z=z, **{"param4": math.nan, **params})


def rest_to_rest_s(distance_m: float, speed_m_s: float) -> float:
    """A straight move (``trajectory/moves.StraightMove``, ``RampCruise``): distance / speed plus one ramp."""
    return distance_m / speed_m_s + S.ramp_s


def test_a_takeoff_leg_and_rtl_take_the_times_the_settings_give():
    items = [at(0, mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 3.0), at(1, mavlink.MAV_CMD_NAV_WAYPOINT, 0, 0, 3.0),
             at(2, mavlink.MAV_CMD_NAV_WAYPOINT, 6, 0, 3.0),
             MissionItem(3, mavlink.MAV_FRAME_MISSION, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH)]
    mission = plan_mission(items, P, "linear", 2.0)  # linear at a mean speed: 6 m in 3 s exactly
    flight = dry_run(mission, S, PERIOD_USEC)
    assert [e.text for e in flight.events if e.seq is None] == ["armed", "takeoff", "hold", "mission", "hold", "rtl",
                                                                "disarmed"]
    assert [e.seq for e in flight.reached] == [1, 2, 3]  # the RTL item at the touchdown
    # the final descent: at land speed from slow_alt_m through the ground to touchdown_lag_m below the vehicle,
    # after one ramp; then touchdown_s of rest
    final_s = S.ramp_s + (S.slow_alt_m + S.touchdown_lag_m - S.land_speed_m_s * S.ramp_s / 2) / S.land_speed_m_s
    rtl_s = rest_to_rest_s(6.0, S.transit_speed_m_s) + rest_to_rest_s(3.0 - S.slow_alt_m, S.descent_speed_m_s) \
        + final_s + S.touchdown_s
    times = flight.mode_times()
    assert times["takeoff"] == pytest.approx(rest_to_rest_s(3.0, S.climb_speed_m_s), abs=0.005)
    assert times["mission"] == pytest.approx(3.0, abs=0.005)
    assert times["rtl"] == pytest.approx(rtl_s, abs=0.02)  # the touchdown is detected on the tick grid
    assert flight.end == "landed" and flight.duration_s == pytest.approx(sum(times.values()))
    end = flight.trajectory.sample(flight.duration_s)
    assert np.allclose(end.pos[:2], 0.0, atol=1e-9) and end.pos[2] < 0.0  # home; the reference below the ground
    assert flight.trajectory.sample(np.array([0.0])).pos[0, 2] == pytest.approx(0.0)
    assert max(flight.trajectory.sample(np.linspace(0, flight.duration_s, 2000)).pos[:, 2]) == pytest.approx(3.0)


def test_each_item_is_reached_where_the_reference_is_within_its_radius():
    items = [at(i, mavlink.MAV_CMD_NAV_WAYPOINT, x, y, 2.0, param2=0.5)
             for i, (x, y) in enumerate([(0, 0), (5, 0), (5, 5), (0, 5)])]
    mission = plan_mission(items, P, "legs", 3.0)
    flight = dry_run(mission, S, PERIOD_USEC)
    assert [e.seq for e in flight.reached] == [0, 1, 2, 3]
    for e in flight.reached:
        where = flight.trajectory.sample(e.time_s).pos
        assert np.linalg.norm(where - [items[e.seq].x_value, items[e.seq].y_value, 2.0]) <= 0.5 + 1e-9
    assert straight_leg_length_m(mission) == pytest.approx(15.0)
    assert mission.length_m < 15.0  # the corners are cut within their radius


def test_an_unlimited_loiter_ends_the_dry_run_hovering_there():
    items = [at(0, mavlink.MAV_CMD_NAV_WAYPOINT, 0, 0, 2.0), at(1, mavlink.MAV_CMD_NAV_LOITER_UNLIM, 4, 0, 2.0)]
    flight = dry_run(plan_mission(items, P, "legs", 2.0), S, PERIOD_USEC)
    assert flight.end == "loitering" and [e.seq for e in flight.reached] == [0]  # a LOITER_UNLIM is never reached
    assert np.allclose(flight.trajectory.sample(flight.duration_s).pos, [4, 0, 2], atol=1e-6)
    assert "land" not in flight.mode_times()


@pytest.mark.timeout(120)
def test_the_dry_run_is_the_flight_the_truth_plant_flies():
    """The same mission with the executive of the vehicle flown through the plant with sensor noise: the same modes
    and items, and their times within 0.1 s (the plant lags its reference by millimetres; the touchdown is sensed)."""
    items = [at(0, mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 2.5), at(1, mavlink.MAV_CMD_NAV_WAYPOINT, 1, 0, 2.5),
             at(2, mavlink.MAV_CMD_NAV_WAYPOINT, 4, 0, 3.0, param1=1.0), at(3, mavlink.MAV_CMD_NAV_WAYPOINT, 4, 3, 3.0),
             at(4, mavlink.MAV_CMD_NAV_LAND, 4, 3, 0.0)]
    mission = plan_mission(items, P, "legs", 2.0)
    dry = dry_run(mission, S, PERIOD_USEC)

    pipeline = ControlPipeline(make_controller("successive", P, 250.0))
    executive = FlightExecutive(pipeline.table, pipeline.period_usec, S, mission=mission, autostart=True)
    vehicle = Vehicle(pipeline, executive)
    world = World(P, (0.0, 0.0, 0.0), 0.0, noise=SensorNoise(), seed=3)
    modes, reached = [], []
    for _ in range(int(2 * dry.duration_s * 250)):
        m = world.sample()
        out = vehicle.tick(m)
        for t in out.transitions:
            if isinstance(t, Reached):
                reached.append((t.seq, t.time_usec * 1e-6))
            elif t.accepted:
                modes.append((t.mode.value, m.time_usec * 1e-6))
        world.advance(pipeline.period_usec, out.rotor_speed)
        if executive.finished:
            break
    assert executive.mode is Mode.DISARMED
    assert [m for m, _ in modes] == [e.text for e in dry.events if e.seq is None]
    assert [s for s, _ in reached] == [e.seq for e in dry.reached]
    # the plant's start (its first sample, the arming) and its touchdown on the real ground
    for (_, t_real), e in zip(modes, [e for e in dry.events if e.seq is None], strict=True):
        assert t_real == pytest.approx(e.time_s, abs=0.1)  # measured: 0.036 s at most (the touchdown)
    for (_, t_real), e in zip(reached, dry.reached, strict=True):
        assert t_real == pytest.approx(e.time_s, abs=0.1)  # measured: 0.036 s at most (the touchdown)
