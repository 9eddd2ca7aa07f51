"""The vehicle's ground-station services (link/ground.py) against an in-memory link, the vehicle in process."""

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from flightstack.config import Config
from flightstack.control.pipeline import ControlPipeline
from flightstack.control.registry import make_controller
from flightstack.estimation.direct import state_from_measurement
from flightstack.estimation.noise import SensorNoise
from flightstack.link.commands import MODE_NUMBERS
from flightstack.link.ground import GroundLink
from flightstack.link.hil import new_link
from flightstack.link.parameters import ParameterStore
from flightstack.mission.commander import Mode
from flightstack.mission.flight import FlightExecutive
from flightstack.mission.items import MissionItem
from flightstack.params import VehicleParams
from flightstack.vehicle import Vehicle
from sitl.world import World

P = VehicleParams()


class FakeEndpoint:
    """Messages in as a ground station (system 255) would send them; what the vehicle sends, collected."""

    def __init__(self):
        self.gcs = new_link(255, 190)
        self.inbox, self.sent = [], []
        self.lost = False

    def give(self, msg):
        self.inbox.append((0, new_link(255, 190).parse_buffer(msg.pack(self.gcs))[0]))

    def poll(self):
        out, self.inbox = self.inbox, []
        return out

    def send(self, msg, link=None):
        self.sent.append(msg)
        return 1

    def gcs_lost(self, now_s, timeout_s):
        return self.lost

    def of(self, kind):
        return [m for m in self.sent if m.get_type() == kind]


class Rig:
    def __init__(self):
        pipeline = ControlPipeline(make_controller("successive", P, 250.0))
        self.executive = FlightExecutive(pipeline.table, pipeline.period_usec)
        self.vehicle = Vehicle(pipeline, self.executive)
        self.endpoint = FakeEndpoint()
        self.ground = GroundLink(self.endpoint, self.vehicle, ParameterStore(Config()))
        self.world = World(P, (0.0, 0.0, 0.0), noise=SensorNoise(), seed=3, airborne=False)
        self.now = 0.0

    def tick(self, n=1):
        for _ in range(n):
            m = self.world.sample()
            state = state_from_measurement(m)
            self.ground.before_tick(m, state, self.now)
            out = self.vehicle.tick(m)
            self.ground.after_tick(m, state, out, self.now)
            self.world.advance(4000, out.rotor_speed)
            self.now += 0.004

    def command(self, cmd, *params):
        p = list(params) + [0.0] * (7 - len(params))
        self.endpoint.give(mavlink.MAVLink_command_long_message(1, 1, cmd, 0, *p))
        self.tick()
        return self.endpoint.of("COMMAND_ACK")[-1].result

    def upload(self, items):
        """The ground station's side of an upload, item by item as the vehicle requests them."""
        self.endpoint.give(mavlink.MAVLink_mission_count_message(1, 1, len(items), 0))
        for _ in range(len(items) + 5):
            self.tick()
            acks = self.endpoint.of("MISSION_ACK")
            if acks:
                return acks[-1].type
            req = self.endpoint.of("MISSION_REQUEST_INT")[-1]
            self.endpoint.sent.clear()
            self.endpoint.give(items[req.seq].to_message(1, 1))
        raise AssertionError("no MISSION_ACK")


def wp(seq, x, y, z):
    return MissionItem(seq, mavlink.MAV_FRAME_LOCAL_ENU, mavlink.MAV_CMD_NAV_WAYPOINT, x=round(x * 1e4),
                       y=round(y * 1e4), z=z)


def texts(endpoint):
    return "".join(m.text for m in endpoint.of("STATUSTEXT"))  # chunks of one text join without a gap


@pytest.mark.timeout(60)
def test_a_feasible_mission_is_accepted_and_an_infeasible_one_refused_keeping_the_first():
    rig = Rig()
    good = [wp(0, 0, 0, 2), wp(1, 3, 0, 2), wp(2, 3, 3, 2)]
    assert rig.upload(good) == mavlink.MAV_MISSION_ACCEPTED
    first = rig.executive.mission
    assert first is not None and np.allclose(first.start.pos, [0, 0, 2])
    rig.endpoint.sent.clear()
    cusp = [wp(0, 0, 0, 2), wp(1, 3, 0, 2), wp(2, 0, 0, 2)]  # there and straight back: no spline flies it
    assert rig.upload(cusp) == mavlink.MAV_MISSION_INVALID
    assert "mission refused" in texts(rig.endpoint) and "turns back" in texts(rig.endpoint)
    assert rig.executive.mission is first and rig.ground.missions.mission == tuple(good)


@pytest.mark.timeout(60)
def test_commands_are_acknowledged_refusals_say_why_and_home_is_given_after_arming():
    rig = Rig()
    rig.tick(5)
    assert rig.command(mavlink.MAV_CMD_MISSION_START) == mavlink.MAV_RESULT_DENIED
    assert rig.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_HOME_POSITION) == \
        mavlink.MAV_RESULT_DENIED
    assert rig.command(mavlink.MAV_CMD_DO_SET_SERVO, 1, 1500) == mavlink.MAV_RESULT_UNSUPPORTED
    assert rig.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_ACCEPTED
    assert rig.executive.mode is Mode.ARMED
    assert rig.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_HOME_POSITION) == \
        mavlink.MAV_RESULT_ACCEPTED
    home = rig.endpoint.of("HOME_POSITION")[-1]
    assert abs(home.latitude - round(Config().loop.origin_lat_deg * 1e7)) < 20  # within about 2 m of the origin
    assert rig.command(mavlink.MAV_CMD_MISSION_START) == mavlink.MAV_RESULT_DENIED
    assert "no mission" in texts(rig.endpoint)
    assert rig.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, 1.0) == mavlink.MAV_RESULT_ACCEPTED
    assert rig.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0) == mavlink.MAV_RESULT_DENIED  # flying
    assert "flying" in texts(rig.endpoint)


@pytest.mark.timeout(60)
def test_telemetry_streams_at_their_rates_and_the_heartbeat_carries_the_mode():
    rig = Rig()
    rig.tick(250)  # one second
    counts = {k: len(rig.endpoint.of(k)) for k in ("HEARTBEAT", "ATTITUDE", "LOCAL_POSITION_NED",
                                                    "GLOBAL_POSITION_INT", "SERVO_OUTPUT_RAW")}
    assert counts == {"HEARTBEAT": 1, "ATTITUDE": 50, "LOCAL_POSITION_NED": 50, "GLOBAL_POSITION_INT": 10,
                      "SERVO_OUTPUT_RAW": 10}
    assert rig.endpoint.of("HEARTBEAT")[-1].custom_mode == MODE_NUMBERS[Mode.DISARMED]
    assert not rig.endpoint.of("POSITION_TARGET_LOCAL_NED")  # no reference on the ground
    rig.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    rig.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, 1.0)
    rig.tick(250)
    hb = rig.endpoint.of("HEARTBEAT")[-1]
    assert hb.custom_mode == MODE_NUMBERS[Mode.TAKEOFF] and hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    target = rig.endpoint.of("POSITION_TARGET_LOCAL_NED")[-1]
    assert target.z < -0.05  # climbing: NED z below zero


@pytest.mark.timeout(60)
def test_losing_the_ground_station_in_flight_holds_and_a_parameter_takes_effect_at_once():
    rig = Rig()
    rig.tick(5)
    rig.endpoint.give(mavlink.MAVLink_param_set_message(1, 1, b"FLT_LAND_M_S", 0.3, mavlink.MAV_PARAM_TYPE_REAL32))
    rig.tick()
    assert rig.executive.settings.land_speed_m_s == pytest.approx(0.3)
    assert rig.endpoint.of("PARAM_VALUE")[-1].param_value == pytest.approx(0.3)
    rig.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    rig.endpoint.give(mavlink.MAVLink_param_set_message(1, 1, b"LOOP_CONTROLLER", 1.0, mavlink.MAV_PARAM_TYPE_INT32))
    rig.tick()
    assert rig.endpoint.of("PARAM_VALUE")[-1].param_value == 0.0  # refused while armed: still successive
    assert "disarm first" in texts(rig.endpoint)
    rig.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, 2.0)
    rig.tick(250)
    assert rig.executive.mode is Mode.TAKEOFF
    rig.endpoint.lost = True
    rig.tick()
    assert rig.executive.mode is Mode.HOLD and "ground station lost" in texts(rig.endpoint)


@pytest.mark.timeout(120)
def test_set_current_in_flight_goes_on_to_that_item_skipping_the_ones_between():
    rig = Rig()
    mission = [wp(0, 0, 0, 2), wp(1, 3, 0, 2), wp(2, 3, 3, 2), wp(3, 0, 3, 2.5)]
    assert rig.upload(mission) == mavlink.MAV_MISSION_ACCEPTED
    rig.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    rig.command(mavlink.MAV_CMD_MISSION_START)  # on the ground: takes off, then flies
    reached = []
    for _ in range(250 * 40):
        rig.tick()
        reached = [m.seq for m in rig.endpoint.of("MISSION_ITEM_REACHED")]
        if 1 in reached:
            break
    assert reached == [0, 1]
    rig.endpoint.give(mavlink.MAVLink_mission_set_current_message(1, 1, 3))
    for _ in range(250 * 30):
        rig.tick()
        if rig.executive.mode is Mode.HOLD:
            break
    reached = [m.seq for m in rig.endpoint.of("MISSION_ITEM_REACHED")]
    assert reached == [0, 1, 3]  # item 2 skipped
    assert np.linalg.norm(rig.world.plant.pos - [0.0, 3.0, 2.5]) < 0.05  # hovering at item 3
    assert rig.endpoint.of("MISSION_CURRENT")[-1].seq == 3
