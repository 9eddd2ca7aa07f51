"""The vehicle's ground-station services (link/ground.py) against an in-memory link, the vehicle in process."""

import itertools
import math
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from flightstack.config import Config, LoopSettings
from flightstack.control.pipeline import ControlPipeline
from flightstack.control.registry import make_controller
from flightstack.estimation.direct import state_from_measurement
from flightstack.estimation.noise import SensorNoise
from flightstack.link.background import BackgroundWork
from flightstack.link.gcs import LinkStats, parse_link
from flightstack.link.ground import GroundLink
from flightstack.link.hil import new_link
from flightstack.link.modes import custom_mode
from flightstack.link.parameter_table import int_to_wire
from flightstack.link.parameters import ParameterStore
from flightstack.messages import BatteryStatus, GpsFix
from flightstack.mission.commander import Mode
from flightstack.mission.flight import FlightExecutive
from flightstack.mission.geodesy import enu_to_geodetic
from flightstack.mission.items import MissionItem
from flightstack.params import VehicleParams
from flightstack.vehicle import Vehicle
from sitl.world import World

P = VehicleParams()
HOME_AMSL_M = LoopSettings().origin_alt_m
"""home's altitude [m AMSL]: a COMMAND_LONG takeoff's param7 is AMSL, as PX4 reads it"""


class FakeEndpoint:
    """Messages in as a ground station (system 255) would send them; what the vehicle sends, collected with the
    link it went to (None: every link)."""

    specs = (parse_link("udp:127.0.0.1:14550"),)
    system_id = 1
    signed = False

    def __init__(self):
        self.gcs = new_link(255, 190)
        self.inbox, self.sent, self.links = [], [], []
        self.lost = False

    def close(self):
        pass

    @property
    def stats(self):
        return (LinkStats(),)

    def give(self, msg, link=0):
        self.inbox.append((link, new_link(255, 190).parse_buffer(msg.pack(self.gcs))[0]))

    def poll(self):
        out, self.inbox = self.inbox, []
        return out

    def send(self, msg, link=None):
        self.sent.append(msg)
        self.links.append(link)
        return 1

    def gcs_lost(self, now_s, timeout_s):
        return self.lost

    def of(self, kind):
        return [m for m in self.sent if m.get_type() == kind]

    def links_of(self, kind):
        return [link for m, link in zip(self.sent, self.links, strict=True) if m.get_type() == kind]

    def clear(self):
        self.sent.clear()
        self.links.clear()


class Rig:
    def __init__(self, config: Config | None = None):
        pipeline = ControlPipeline(make_controller("successive", P, 250.0))
        self.executive = FlightExecutive(pipeline.table, pipeline.period_usec)
        self.vehicle = Vehicle(pipeline, self.executive)
        self.endpoint = FakeEndpoint()
        # planning on a thread here: a test can stand in for the job (the vehicle plans in a process of its own)
        self.ground = GroundLink(self.endpoint, self.vehicle, ParameterStore(config or Config()),
                                 BackgroundWork(in_thread=True))
        self.world = World(P, (0.0, 0.0, 0.0), noise=SensorNoise(), seed=3, airborne=False)
        self.now = 0.0
        self.gps = None
        """time_usec -> the GpsFix that came with that sample (None: none), or None: no GPS at all"""
        self.battery = None
        """time_usec -> the BatteryStatus that came with that sample (None: none), or None: no battery monitor"""
        self.events = []
        """the reasons of every transition and reached item, commanded or automatic"""

    def tick(self, n=1):
        for _ in range(n):
            m = self.world.sample()
            state = state_from_measurement(m)
            gps = self.gps(m.time_usec) if self.gps is not None else None
            battery = self.battery(m.time_usec) if self.battery is not None else None
            made = self.ground.before_tick(m, state, self.now, gps=gps, battery=battery)
            out = self.vehicle.tick(m)
            self.ground.after_tick(m, state, out, self.now)
            self.events += [t.reason for t in (*made, *out.transitions)]
            self.world.advance(4000, out.rotor_speed)
            self.now += 0.004

    def until(self, done, max_s, what):
        for _ in range(round(max_s / 0.004)):
            self.tick()
            if done():
                return
        raise AssertionError(f"no {what} within {max_s:g} s")

    def reached(self):
        return [m.seq for m in self.endpoint.of("MISSION_ITEM_REACHED")]

    def current(self):
        """the latest MISSION_CURRENT as (seq, total, mission_state, mission_mode)"""
        msg = self.endpoint.of("MISSION_CURRENT")[-1]
        return msg.seq, msg.total, msg.mission_state, msg.mission_mode

    def settle(self):
        """The ticks until what the worker plans is back and answered (a set-current's plan, a MISSION_START's)."""
        self.ground.background.wait_idle(60)
        self.tick()

    def command(self, cmd, *params):
        """A COMMAND_LONG's COMMAND_ACK result (``send``)."""
        p = list(params) + [0.0] * (7 - len(params))
        return self.send(mavlink.MAVLink_command_long_message(1, 1, cmd, 0, *p))

    def send(self, msg):
        """The COMMAND_ACK's result of a command; an ACK that waits for a plan on the worker comes at the tick it
        is back."""
        acks = len(self.endpoint.of("COMMAND_ACK"))
        self.endpoint.give(msg)
        self.tick()
        if len(self.endpoint.of("COMMAND_ACK")) == acks:
            self.settle()
        return self.endpoint.of("COMMAND_ACK")[-1].result

    def upload(self, items):
        """The ground station's side of an upload, item by item as the vehicle requests them."""
        self.endpoint.clear()
        self.endpoint.give(mavlink.MAVLink_mission_count_message(1, 1, len(items), 0))
        for _ in range(len(items) + 5):
            self.tick()
            acks = self.endpoint.of("MISSION_ACK")
            if acks:
                return acks[-1].type
            if not self.endpoint.of("MISSION_REQUEST_INT"):  # all items in: the vehicle plans, then answers
                self.ground.background.wait_idle(60)
                continue
            req = self.endpoint.of("MISSION_REQUEST_INT")[-1]
            self.endpoint.clear()
            self.endpoint.give(items[req.seq].to_message(1, 1))
        raise AssertionError("no MISSION_ACK")


def wp(seq, x, y, z):
    return MissionItem(seq, mavlink.MAV_FRAME_LOCAL_ENU, mavlink.MAV_CMD_NAV_WAYPOINT, x=round(x * 1e4),
                       y=round(y * 1e4), z=z)


def texts(endpoint):
    return "".join(m.text for m in endpoint.of("STATUSTEXT"))  # chunks of one text join without a gap


@pytest.mark.timeout(60)
def test_a_feasible_mission_is_accepted_and_an_infeasible_one_refused_keeping_the_first():
    rig = Rig(Config(loop=LoopSettings(planner="spline")))  # legs, the default, flies a cusp: it stops there
    good = [wp(0, 0, 0, 2), wp(1, 3, 0, 2), wp(2, 3, 3, 2)]
    assert rig.upload(good) == mavlink.MAV_MISSION_ACCEPTED
    first = rig.executive.mission
    assert first is not None and np.allclose(first.start.pos, [0, 0, 2])
    rig.endpoint.clear()
    cusp = [wp(0, 0, 0, 2), wp(1, 3, 0, 2), wp(2, 0, 0, 2)]  # there and straight back: no spline flies it
    assert rig.upload(cusp) == mavlink.MAV_MISSION_INVALID
    assert "mission refused" in texts(rig.endpoint) and "turns back" in texts(rig.endpoint)
    assert rig.executive.mission is first and rig.ground.missions.mission == tuple(good)


@pytest.mark.timeout(60)
def test_commands_are_acknowledged_refusals_say_why_and_home_is_given_before_and_after_arming():
    rig = Rig()
    rig.tick(5)
    assert rig.command(mavlink.MAV_CMD_MISSION_START) == mavlink.MAV_RESULT_TEMPORARILY_REJECTED  # disarmed: a state, not the command
    assert rig.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_HOME_POSITION) == \
        mavlink.MAV_RESULT_ACCEPTED  # where it stands, before it arms (PX4's order; QGC waits for it)
    assert abs(rig.endpoint.of("HOME_POSITION")[-1].latitude - round(Config().loop.origin_lat_deg * 1e7)) < 20
    assert rig.command(mavlink.MAV_CMD_DO_SET_SERVO, 1, 1500) == mavlink.MAV_RESULT_UNSUPPORTED
    assert rig.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_ACCEPTED
    assert rig.executive.mode is Mode.ARMED
    assert rig.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_HOME_POSITION) == \
        mavlink.MAV_RESULT_ACCEPTED
    home = rig.endpoint.of("HOME_POSITION")[-1]
    assert abs(home.latitude - round(Config().loop.origin_lat_deg * 1e7)) < 20  # within about 2 m of the origin
    assert rig.command(mavlink.MAV_CMD_MISSION_START) == mavlink.MAV_RESULT_DENIED
    assert "no mission" in texts(rig.endpoint)
    assert rig.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, HOME_AMSL_M + 1.0) == mavlink.MAV_RESULT_ACCEPTED
    assert rig.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0) == mavlink.MAV_RESULT_TEMPORARILY_REJECTED  # flying
    assert "flying" in texts(rig.endpoint)


@pytest.mark.timeout(60)
def test_telemetry_streams_at_their_rates_and_the_heartbeat_carries_the_mode():
    rig = Rig()
    rig.tick(250)  # one second
    counts = {k: len(rig.endpoint.of(k)) for k in ("HEARTBEAT", "ATTITUDE", "LOCAL_POSITION_NED",
                                                    "GLOBAL_POSITION_INT", "SERVO_OUTPUT_RAW")}
    assert counts == {"HEARTBEAT": 1, "ATTITUDE": 50, "LOCAL_POSITION_NED": 50, "GLOBAL_POSITION_INT": 10,
                      "SERVO_OUTPUT_RAW": 10}
    assert rig.endpoint.of("HEARTBEAT")[-1].custom_mode == custom_mode(Mode.DISARMED)
    assert not rig.endpoint.of("POSITION_TARGET_LOCAL_NED")  # no reference on the ground
    rig.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    rig.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, HOME_AMSL_M + 1.0)
    rig.tick(250)
    hb = rig.endpoint.of("HEARTBEAT")[-1]
    assert hb.custom_mode == custom_mode(Mode.TAKEOFF) and hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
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
    rig.endpoint.give(mavlink.MAVLink_param_set_message(1, 1, b"LOOP_CONTROLLER", int_to_wire(1),
                                                        mavlink.MAV_PARAM_TYPE_INT32))
    rig.tick()
    assert rig.endpoint.of("PARAM_VALUE")[-1].param_value == 0.0  # refused while armed: still successive
    assert "disarm first" in texts(rig.endpoint)
    rig.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, HOME_AMSL_M + 2.0)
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
    rig.tick()
    rig.settle()
    for _ in range(250 * 30):
        rig.tick()
        if rig.executive.mode is Mode.HOLD:
            break
    reached = [m.seq for m in rig.endpoint.of("MISSION_ITEM_REACHED")]
    assert reached == [0, 1, 3]  # item 2 skipped
    assert np.linalg.norm(rig.world.plant.pos - [0.0, 3.0, 2.5]) < 0.05  # hovering at item 3
    assert rig.endpoint.of("MISSION_CURRENT")[-1].seq == 3


def item(seq, command, x=0.0, y=0.0, z=0.0, frame=mavlink.MAV_FRAME_LOCAL_ENU, **params):
    return MissionItem(seq, frame, command, x=round(x * 1e4), y=round(y * 1e4), z=z, **params)


SQUARE = [wp(0, 0, 0, 2), wp(1, 3, 0, 2), wp(2, 3, 3, 2), wp(3, 0, 3, 2.5)]


def flying_square(rig, reached_seq=1):
    """SQUARE uploaded, started on the ground, flown until item ``reached_seq`` is reached."""
    assert rig.upload(SQUARE) == mavlink.MAV_MISSION_ACCEPTED
    rig.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert rig.command(mavlink.MAV_CMD_MISSION_START) == mavlink.MAV_RESULT_ACCEPTED
    rig.until(lambda: reached_seq in rig.reached(), 40.0, f"item {reached_seq} reached")


@pytest.mark.timeout(120)
def test_mission_messages_for_another_vehicle_change_nothing_and_set_current_answers_go_to_every_link():
    """Point 4 and 5: only messages addressed to us act; MISSION_CURRENT after a set-current and its STATUSTEXT on
    failure are broadcast (devguide, Set Current Mission Item: "the Drone must broadcast")."""
    rig = Rig()
    flying_square(rig)
    ex = rig.executive
    flown, phase, plan, events = ex.flown, ex.phase, ex.mission, len(rig.events)
    rig.endpoint.clear()
    for target in ((2, 1), (1, 2)):  # another vehicle, another component of this one
        rig.endpoint.give(mavlink.MAVLink_mission_set_current_message(*target, 3), link=1)
        rig.endpoint.give(mavlink.MAVLink_mission_clear_all_message(*target, 0), link=1)
        rig.tick()
    assert ex.mode is Mode.MISSION and ex.flown is flown and ex.phase is phase and ex.mission is plan
    assert rig.ground.missions.mission == tuple(SQUARE) and rig.ground.missions.current_seq == 2
    assert not rig.endpoint.of("MISSION_ACK") and not rig.endpoint.of("STATUSTEXT")
    assert rig.events[events:] == []  # no restart, nothing reached meanwhile
    rig.endpoint.give(mavlink.MAVLink_mission_set_current_message(1, 1, 9), link=1)  # not in the mission
    rig.tick()
    assert texts(rig.endpoint) == "Cannot make item 9 current: mission has 4."
    assert rig.endpoint.links_of("STATUSTEXT") == [None] and rig.endpoint.links_of("MISSION_CURRENT") == [None]
    assert rig.current()[0] == 2 and ex.phase is phase  # unchanged
    rig.endpoint.clear()
    rig.endpoint.give(mavlink.MAVLink_mission_set_current_message(1, 1, 3), link=1)
    rig.tick()
    assert not rig.endpoint.of("MISSION_CURRENT")  # the answer waits for the plan from item 3, off the tick
    rig.settle()
    assert set(rig.endpoint.links_of("MISSION_CURRENT")) == {None}
    answer = rig.endpoint.of("MISSION_CURRENT")[0]
    assert (answer.seq, answer.total, answer.mission_state, answer.mission_mode) == (
        3, 4, mavlink.MISSION_STATE_ACTIVE, 1)
    assert ex.flown is not flown and ex.flown.start.seq == 3  # flying on to item 3


@pytest.mark.timeout(120)
def test_a_set_current_the_mission_cannot_fly_on_from_is_refused_before_it_is_made():
    """Point 9: a set-current is made only when the mission plans from there, so what is reported is what is flown."""
    rig = Rig()
    mission = [wp(0, 0, 0, 2), wp(1, 3, 0, 2), item(2, mavlink.MAV_CMD_NAV_LAND, 3, 0)]
    assert rig.upload(mission) == mavlink.MAV_MISSION_ACCEPTED
    plan = rig.executive.mission
    rig.endpoint.clear()
    rig.endpoint.give(mavlink.MAVLink_mission_set_current_message(1, 1, 2))  # a LAND with no waypoint before
    rig.tick()
    rig.settle()
    assert "Cannot continue from item 2" in texts(rig.endpoint) and "NAV_LAND needs a waypoint" in texts(rig.endpoint)
    assert rig.current()[0] == 0 and rig.ground.missions.current_seq == 0 and rig.executive.mission is plan
    assert rig.endpoint.links_of("MISSION_CURRENT") == [None]


@pytest.mark.timeout(60)
def test_do_set_mission_current_does_what_the_message_does_with_an_ack():
    """Point 8: MAV_CMD_DO_SET_MISSION_CURRENT; common.xml: "The command will ACK with MAV_RESULT_FAILED if the
    sequence number is out of range (including if there is no mission item)"."""
    rig = Rig()
    assert rig.command(mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, 0) == mavlink.MAV_RESULT_FAILED  # no mission
    assert rig.upload(SQUARE) == mavlink.MAV_MISSION_ACCEPTED
    rig.endpoint.clear()
    assert rig.command(mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, 2) == mavlink.MAV_RESULT_ACCEPTED
    assert rig.current() == (2, 4, mavlink.MISSION_STATE_NOT_STARTED, 2)
    assert rig.endpoint.links_of("MISSION_CURRENT") == [None] and rig.endpoint.links_of("COMMAND_ACK") == [0]
    assert rig.executive.mission.start.seq == 2  # START flies on from item 2, as after MISSION_SET_CURRENT
    assert rig.command(mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, 4) == mavlink.MAV_RESULT_FAILED
    assert "Cannot make item 4 current: mission has 4." in texts(rig.endpoint) and rig.current()[0] == 2
    assert rig.command(mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, -1, 1) == mavlink.MAV_RESULT_ACCEPTED  # the current
    assert rig.current()[0] == 2
    assert rig.command(mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, 1, 2) == mavlink.MAV_RESULT_DENIED  # reset: 0 or 1
    rig.endpoint.clear()
    rig.endpoint.give(mavlink.MAVLink_command_long_message(2, 1, mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, 0,
                                                           1, 0, 0, 0, 0, 0, 0))  # for another vehicle
    rig.tick()
    assert not rig.endpoint.of("COMMAND_ACK") and rig.ground.missions.current_seq == 2


@pytest.mark.timeout(180)
def test_every_item_is_reached_and_a_mission_ending_in_rtl_completes():
    """Point 6 and 2: MISSION_ITEM_REACHED for TAKEOFF, DO_CHANGE_SPEED and RTL too (devguide: "The vehicle must
    broadcast a MISSION_ITEM_REACHED message whenever a new mission item is reached"), so the mission reaches
    MISSION_STATE_COMPLETE; mission_mode 1 while it is executed, 2 otherwise."""
    rig = Rig()
    mission = [item(0, mavlink.MAV_CMD_NAV_TAKEOFF, z=2.0), wp(1, 2, 0, 2),
               item(2, mavlink.MAV_CMD_DO_CHANGE_SPEED, param1=1.0, param2=1.0), wp(3, 2, 2, 2),
               item(4, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH)]
    assert rig.upload(mission) == mavlink.MAV_MISSION_ACCEPTED
    rig.tick(250)
    assert rig.current() == (0, 5, mavlink.MISSION_STATE_NOT_STARTED, 2)
    rig.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert rig.command(mavlink.MAV_CMD_MISSION_START) == mavlink.MAV_RESULT_ACCEPTED
    rig.tick(250)
    assert rig.executive.mode is Mode.TAKEOFF and rig.reached() == []
    assert rig.current() == (0, 5, mavlink.MISSION_STATE_ACTIVE, 1)  # the mission's takeoff is being flown
    rig.until(lambda: 0 in rig.reached(), 20.0, "takeoff item reached")
    assert rig.executive.mode is Mode.MISSION and rig.current()[0] == 1  # reached at the end of the climb
    rig.until(lambda: 3 in rig.reached(), 40.0, "item 3 reached")
    assert rig.reached() == [0, 1, 2, 3] and rig.current() == (4, 5, mavlink.MISSION_STATE_ACTIVE, 1)
    rig.until(lambda: rig.executive.mode is Mode.RTL, 20.0, "RTL")
    rig.tick(250)  # the 1 Hz stream: the RTL is the mission's item 4, being executed
    assert rig.reached() == [0, 1, 2, 3] and rig.current() == (4, 5, mavlink.MISSION_STATE_ACTIVE, 1)
    rig.until(lambda: rig.executive.mode is Mode.DISARMED, 60.0, "touchdown")
    assert rig.reached() == [0, 1, 2, 3, 4]  # the RTL item at the touchdown that ends it
    assert set(rig.endpoint.links_of("MISSION_ITEM_REACHED")) == {None}
    assert rig.current() == (4, 5, mavlink.MISSION_STATE_COMPLETE, 2)  # landed: no longer executing it


@pytest.mark.timeout(180)
def test_a_repeated_mission_start_is_accepted_and_does_not_restart_the_mission():
    """Point 7: what a lost COMMAND_ACK makes a client send; PX4's Commander accepts a switch to AUTO_MISSION while
    in it."""
    rig = Rig()
    assert rig.upload(SQUARE) == mavlink.MAV_MISSION_ACCEPTED
    rig.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert rig.command(mavlink.MAV_CMD_MISSION_START) == mavlink.MAV_RESULT_ACCEPTED
    rig.tick(50)
    assert rig.executive.mode is Mode.TAKEOFF
    assert rig.command(mavlink.MAV_CMD_MISSION_START) == mavlink.MAV_RESULT_ACCEPTED  # in the mission's takeoff
    assert rig.executive.mode is Mode.TAKEOFF and rig.executive.executing is rig.executive.mission
    rig.until(lambda: 1 in rig.reached(), 40.0, "item 1 reached")
    ex = rig.executive
    flown, phase, events = ex.flown, ex.phase, len(rig.events)
    mission_mode = (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4, 4)  # PX4's AUTO_MISSION, as MAVSDK sends it
    for cmd, params in ((mavlink.MAV_CMD_MISSION_START, ()), (mavlink.MAV_CMD_DO_SET_MODE, mission_mode)):
        assert rig.command(cmd, *params) == mavlink.MAV_RESULT_ACCEPTED
        assert ex.mode is Mode.MISSION and ex.flown is flown and ex.phase is phase
    assert not any(e.startswith("start mission") for e in rig.events[events:])
    assert rig.ground.missions.current_seq == 2 and rig.reached() == [0, 1]
    rig.until(lambda: rig.executive.mode is Mode.HOLD, 40.0, "the end of the mission")
    assert rig.reached() == [0, 1, 2, 3]  # flown on, not from item 0 again


@pytest.mark.timeout(180)
def test_progress_after_a_mission_uploaded_in_flight_is_the_new_missions():
    """Point 9: the flight goes on with the mission being flown; its items are not reported against the new one,
    which shows as not started until START flies it."""
    rig = Rig()
    flying_square(rig)
    new = [wp(0, 1, 1, 3), wp(1, 2, 1, 3), wp(2, 2, 2, 3)]
    assert rig.upload(new) == mavlink.MAV_MISSION_ACCEPTED
    assert "the mission being flown goes on" in texts(rig.endpoint)
    assert rig.current() == (0, 3, mavlink.MISSION_STATE_NOT_STARTED, 2)
    rig.endpoint.clear()
    rig.until(lambda: "reached item 3" in rig.events, 40.0, "the old mission's item 3")
    assert rig.reached() == [] and rig.current() == (0, 3, mavlink.MISSION_STATE_NOT_STARTED, 2)
    assert rig.command(mavlink.MAV_CMD_MISSION_START) == mavlink.MAV_RESULT_ACCEPTED  # flies the new one
    assert rig.current() == (0, 3, mavlink.MISSION_STATE_ACTIVE, 1)
    rig.until(lambda: rig.executive.mode is Mode.HOLD, 40.0, "the end of the new mission")
    # complete, and in HOLD no longer executing it: MISSION_CURRENT says so as the mode changes, not a second later
    assert rig.reached() == [0, 1, 2] and rig.current() == (2, 3, mavlink.MISSION_STATE_COMPLETE, 2)
    assert np.linalg.norm(rig.world.plant.pos - [2.0, 2.0, 3.0]) < 0.05


class SlowPlanner:
    """The vehicle's own planning job, held until the test lets it go: a plan that takes as long as the test says."""

    def __init__(self, monkeypatch, fail=None):
        import threading

        from flightstack.link import ground

        self.release, self.fail, real = threading.Event(), fail, ground._prepare

        def held(*args):
            assert self.release.wait(30)
            if self.fail is not None:
                raise self.fail
            return real(*args)

        monkeypatch.setattr(ground, "_prepare", held)


def send_all_items(rig, items):
    """Upload every item as the vehicle requests it; return when it has the last one (no ACK awaited)."""
    rig.endpoint.clear()
    rig.endpoint.give(mavlink.MAVLink_mission_count_message(1, 1, len(items), 0))
    for _ in items:
        rig.tick()
        req = rig.endpoint.of("MISSION_REQUEST_INT")[-1]
        rig.endpoint.clear()
        rig.endpoint.give(items[req.seq].to_message(1, 1))
    rig.tick()


@pytest.mark.timeout(60)
def test_the_ack_waits_for_a_plan_ready_within_the_wait_and_carries_its_verdict(monkeypatch):
    from flightstack.link.ground import VERDICT_WAIT_S

    rig = Rig()
    slow = SlowPlanner(monkeypatch)
    send_all_items(rig, SQUARE)
    rig.tick(round(VERDICT_WAIT_S / 0.004) - 10)  # ticks go on while it plans; no ACK yet
    assert rig.endpoint.of("MISSION_ACK") == [] and rig.ground.missions.mission == ()
    slow.release.set()
    rig.ground.background.wait_idle(30)
    rig.tick()
    assert [a.type for a in rig.endpoint.of("MISSION_ACK")] == [mavlink.MAV_MISSION_ACCEPTED]
    assert rig.ground.missions.mission == tuple(SQUARE) and rig.executive.mission is not None
    assert "mission of 4 items planned" in texts(rig.endpoint)


@pytest.mark.timeout(60)
def test_a_plan_refused_within_the_wait_is_refused_in_the_ack_and_the_old_mission_stays(monkeypatch):
    from flightstack.mission.semantics import MissionRefused

    rig = Rig()
    assert rig.upload(SQUARE) == mavlink.MAV_MISSION_ACCEPTED
    first = rig.executive.mission
    slow = SlowPlanner(monkeypatch, fail=MissionRefused("leg from item 0 to 2: too sharp", 1))
    send_all_items(rig, [wp(0, 0, 0, 2), wp(1, 5, 0, 2), wp(2, 5, 5, 2)])
    slow.release.set()
    rig.ground.background.wait_idle(30)
    rig.tick()
    (ack,) = rig.endpoint.of("MISSION_ACK")
    assert ack.type == mavlink.MAV_MISSION_INVALID and "too sharp" in texts(rig.endpoint)
    assert rig.ground.missions.mission == tuple(SQUARE) and rig.executive.mission is first


@pytest.mark.timeout(60)
@pytest.mark.parametrize("verdict", ["planned", "refused"])
def test_a_slow_plan_is_accepted_at_the_wait_and_start_waits_for_its_verdict(monkeypatch, verdict):
    """No client times out waiting for the ACK, whatever the planner takes; a START meanwhile is IN_PROGRESS until
    the plan is there, then ACCEPTED and flown, or DENIED with the planner's reason (MAVSDK starts right after its
    upload)."""
    from flightstack.link.ground import VERDICT_WAIT_S
    from flightstack.mission.semantics import MissionRefused

    rig = Rig()
    slow = SlowPlanner(monkeypatch, fail=MissionRefused("leg from item 0 to 3: no speed flies it", 2)
                       if verdict == "refused" else None)
    send_all_items(rig, SQUARE)
    rig.until(lambda: rig.endpoint.of("MISSION_ACK"), VERDICT_WAIT_S + 0.1, "an ACK at the wait")
    assert [a.type for a in rig.endpoint.of("MISSION_ACK")] == [mavlink.MAV_MISSION_ACCEPTED]
    assert rig.ground.missions.mission == tuple(SQUARE) and "still planning it" in texts(rig.endpoint)
    rig.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert rig.command(mavlink.MAV_CMD_MISSION_START) == mavlink.MAV_RESULT_IN_PROGRESS
    assert "waiting for the plan" in texts(rig.endpoint)
    rig.tick(50)
    assert rig.executive.mode is Mode.ARMED and len(rig.endpoint.of("COMMAND_ACK")) == 2  # arm, IN_PROGRESS
    slow.release.set()
    rig.ground.background.wait_idle(30)
    rig.tick()
    final = rig.endpoint.of("COMMAND_ACK")[-1]
    assert final.command == mavlink.MAV_CMD_MISSION_START
    if verdict == "planned":
        assert "mission of 4 items planned" in texts(rig.endpoint) and rig.executive.mission is not None
        assert final.result == mavlink.MAV_RESULT_ACCEPTED and rig.executive.mode is Mode.TAKEOFF
        rig.until(lambda: 3 in rig.reached(), 60.0, "the end of the mission")
    else:
        assert "mission refused: leg from item 0 to 3: no speed flies it; START is refused" in texts(rig.endpoint)
        assert final.result == mavlink.MAV_RESULT_DENIED
        assert rig.command(mavlink.MAV_CMD_MISSION_START) == mavlink.MAV_RESULT_DENIED
        assert rig.executive.mode is Mode.ARMED


@pytest.mark.timeout(60)
def test_by_default_a_waypoint_mission_is_flown_in_legs_within_its_acceptance_radii():
    rig = Rig()
    corner = MissionItem(1, mavlink.MAV_FRAME_LOCAL_ENU, mavlink.MAV_CMD_NAV_WAYPOINT, param2=1.5, x=30000, y=0, z=2)
    assert rig.upload([wp(0, 0, 0, 2), corner, wp(2, 3, 3, 2)]) == mavlink.MAV_MISSION_ACCEPTED
    (segment,) = rig.executive.mission.segments
    assert type(segment.trajectory).__name__ == "Legs" and list(segment.trajectory.radii_m) == [0.3, 1.5, 0.3]


def fly_recording(rig, done, max_s, what):
    """Tick until ``done()``; return [(time [s], plant position)] and {seq: time [s] of its MISSION_ITEM_REACHED}."""
    track, reached_at = [], {}
    for _ in range(round(max_s / 0.004)):
        rig.tick()
        track.append((rig.now, rig.world.plant.pos.copy()))
        for seq in rig.reached():
            reached_at.setdefault(seq, rig.now)
        if done():
            return track, reached_at
    raise AssertionError(f"no {what} within {max_s:g} s")


def time_near(track, point, within_m=0.05):
    return 0.004 * sum(np.linalg.norm(pos - point) < within_m for _, pos in track)


def currents(rig):
    """the seqs of MISSION_CURRENT, each change once"""
    seqs = [m.seq for m in rig.endpoint.of("MISSION_CURRENT")]
    return [s for k, s in enumerate(seqs) if k == 0 or s != seqs[k - 1]]


def started(rig, mission, *start_params):
    assert rig.upload(mission) == mavlink.MAV_MISSION_ACCEPTED
    rig.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert rig.command(mavlink.MAV_CMD_MISSION_START, *start_params) == mavlink.MAV_RESULT_ACCEPTED


@pytest.mark.timeout(180)
def test_loiters_and_delays_hover_their_time_and_every_item_is_reached_in_turn():
    rig = Rig()
    mission = [item(0, mavlink.MAV_CMD_NAV_TAKEOFF, z=2.0), wp(1, 0, 0, 2),
               item(2, mavlink.MAV_CMD_NAV_LOITER_TIME, 2, 0, 2, param1=2.0),
               item(3, mavlink.MAV_CMD_NAV_DELAY, frame=mavlink.MAV_FRAME_MISSION, param1=1.5), wp(4, 2, 2, 2),
               item(5, mavlink.MAV_CMD_CONDITION_DELAY, frame=mavlink.MAV_FRAME_MISSION, param1=1.0), wp(6, 0, 2, 2)]
    started(rig, mission)
    track, at = fly_recording(rig, lambda: rig.executive.mode is Mode.HOLD, 60.0, "the end of the mission")
    assert rig.reached() == [0, 1, 2, 3, 4, 5, 6]
    assert rig.current() == (6, 7, mavlink.MISSION_STATE_COMPLETE, 2)
    assert currents(rig)[-7:] == [0, 1, 2, 3, 4, 5, 6]
    # the loiter is reached within its radius, as the leg slows to its end; the delay when the 2 s loiter is over
    assert 2.0 <= at[3] - at[2] <= 2.8
    assert at[5] - at[4] == pytest.approx(0.0, abs=0.01)  # the condition delay where item 4 is reached
    assert 3.5 <= time_near(track, [2, 0, 2]) <= 4.3  # 2 s of loiter and 1.5 s of delay, and the way in and out
    assert 1.0 <= time_near(track, [2, 2, 2]) <= 1.8


@pytest.mark.timeout(180)
def test_a_jump_repeated_twice_reports_each_item_with_its_own_seq_and_the_current_item_follows():
    rig = Rig()
    mission = [wp(0, 0, 0, 2), wp(1, 2, 0, 2), wp(2, 2, 2, 2),
               item(3, mavlink.MAV_CMD_DO_JUMP, frame=mavlink.MAV_FRAME_MISSION, param1=1, param2=2), wp(4, 0, 2, 2)]
    started(rig, mission)
    track, _ = fly_recording(rig, lambda: rig.executive.mode is Mode.HOLD, 90.0, "the end of the mission")
    assert rig.reached() == [0, 1, 2, 3, 1, 2, 3, 1, 2, 3, 4]
    assert currents(rig)[-11:] == [0, 1, 2, 3, 1, 2, 3, 1, 2, 3, 4]
    assert rig.current() == (4, 5, mavlink.MISSION_STATE_COMPLETE, 2)
    corner = np.array([2.0, 2.0, 2.0])
    passes = sum(1 for (_, a), (_, b) in itertools.pairwise(track)
                 if np.linalg.norm(a - corner) >= 0.3 > np.linalg.norm(b - corner))
    assert passes == 3  # the corner of the loop flown three times


@pytest.mark.timeout(60)
@pytest.mark.parametrize("bad, code, words", [
    (item(2, mavlink.MAV_CMD_DO_JUMP, frame=mavlink.MAV_FRAME_MISSION, param1=0, param2=-1),
     mavlink.MAV_MISSION_INVALID_PARAM2, "repeating forever"),
    (item(2, mavlink.MAV_CMD_NAV_DELAY, frame=mavlink.MAV_FRAME_MISSION, param1=-1, param2=12),
     mavlink.MAV_MISSION_INVALID_PARAM1, "time of day"),
    (item(2, mavlink.MAV_CMD_DO_JUMP, frame=mavlink.MAV_FRAME_MISSION, param1=0, param2=600),
     mavlink.MAV_MISSION_INVALID, "repeat fewer times"),
])
def test_endless_jumps_time_of_day_delays_and_oversized_loops_are_refused_keeping_the_old_mission(bad, code, words):
    rig = Rig()
    assert rig.upload(SQUARE) == mavlink.MAV_MISSION_ACCEPTED
    first = rig.executive.mission
    assert rig.upload([wp(0, 0, 0, 2), wp(1, 2, 0, 2), bad]) == code
    assert words in texts(rig.endpoint)
    assert rig.ground.missions.mission == tuple(SQUARE) and rig.executive.mission is first


@pytest.mark.timeout(180)
def test_an_unlimited_loiter_hovers_in_the_mission_until_the_operator_moves_it_on():
    rig = Rig()
    mission = [wp(0, 0, 0, 2), item(1, mavlink.MAV_CMD_NAV_LOITER_UNLIM, 2, 0, 2), wp(2, 2, 2, 2)]
    started(rig, mission)
    rig.until(lambda: 0 in rig.reached(), 30.0, "item 0")
    rig.tick(round(15.0 / 0.004))
    assert rig.executive.mode is Mode.MISSION and rig.reached() == [0]  # not reached, the mission not done
    assert rig.current() == (1, 3, mavlink.MISSION_STATE_ACTIVE, 1)
    assert np.linalg.norm(rig.world.plant.pos - [2.0, 0.0, 2.0]) < 0.05
    rig.endpoint.give(mavlink.MAVLink_mission_set_current_message(1, 1, 2))
    rig.until(lambda: rig.executive.mode is Mode.HOLD, 30.0, "the end of the mission")
    assert rig.reached() == [0, 2] and rig.current() == (2, 3, mavlink.MISSION_STATE_COMPLETE, 2)


@pytest.mark.timeout(180)
def test_mission_start_with_a_first_and_last_item_flies_only_those():
    """common.xml MAV_CMD_MISSION_START: "first_item: the first mission item to run", "last_item: the last mission
    item to run (after this item is run, the mission ends)"."""
    rig = Rig()
    assert rig.upload(SQUARE) == mavlink.MAV_MISSION_ACCEPTED
    rig.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert rig.command(mavlink.MAV_CMD_MISSION_START, 2, 7) == mavlink.MAV_RESULT_DENIED
    assert "cannot fly items 2..7: the mission has 4 items" in texts(rig.endpoint)
    assert rig.command(mavlink.MAV_CMD_MISSION_START, 1, 2) == mavlink.MAV_RESULT_ACCEPTED  # takes off first
    rig.until(lambda: 1 in rig.reached(), 40.0, "item 1")
    ex = rig.executive
    flown, phase = ex.flown, ex.phase
    assert rig.command(mavlink.MAV_CMD_MISSION_START, 1, 2) == mavlink.MAV_RESULT_ACCEPTED  # again: no change
    assert ex.flown is flown and ex.phase is phase
    rig.until(lambda: ex.mode is Mode.HOLD, 40.0, "the end of items 1..2")
    rig.tick(250)  # the 1 Hz stream: no longer executing it
    assert rig.reached() == [1, 2] and rig.current() == (3, 4, mavlink.MISSION_STATE_PAUSED, 2)
    assert np.linalg.norm(rig.world.plant.pos - [3.0, 3.0, 2.0]) < 0.05  # hovering at item 2, not 3


@pytest.mark.timeout(180)
def test_a_survey_with_camera_and_gimbal_items_is_flown_skipping_them_with_one_text_per_kind():
    rig = Rig()
    frame = mavlink.MAV_FRAME_MISSION
    mission = [item(0, mavlink.MAV_CMD_NAV_TAKEOFF, z=2.0),
               item(1, mavlink.MAV_CMD_DO_MOUNT_CONTROL, frame=frame, param1=-90.0),
               item(2, mavlink.MAV_CMD_DO_SET_CAM_TRIGG_DIST, frame=frame, param1=2.0), wp(3, 0, 0, 2),
               item(4, mavlink.MAV_CMD_IMAGE_START_CAPTURE, frame=frame), wp(5, 3, 0, 2),
               item(6, mavlink.MAV_CMD_IMAGE_START_CAPTURE, frame=frame), wp(7, 3, 1.5, 2), wp(8, 0, 1.5, 2),
               item(9, mavlink.MAV_CMD_DO_SET_CAM_TRIGG_DIST, frame=frame, param1=0.0)]
    assert rig.upload(mission) == mavlink.MAV_MISSION_ACCEPTED
    chunks = {}
    for m in rig.endpoint.of("STATUSTEXT"):  # texts longer than 50 characters come in chunks of one id
        chunks[m.id] = chunks.get(m.id, "") + m.text
    said = list(chunks.values())
    assert [t for t in said if "skipped" in t] == [
        "1 DO_MOUNT_CONTROL item skipped: the vehicle has no gimbal",
        "2 DO_SET_CAM_TRIGG_DIST items skipped: the vehicle has no camera",
        "2 IMAGE_START_CAPTURE items skipped: the vehicle has no camera"]
    rig.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert rig.command(mavlink.MAV_CMD_MISSION_START) == mavlink.MAV_RESULT_ACCEPTED
    rig.until(lambda: 3 in rig.reached(), 30.0, "the first waypoint")
    assert rig.reached() == [0, 1, 2, 3, 4] and rig.current()[0] == 5  # item 4 passed as soon as it was current
    rig.until(lambda: rig.executive.mode is Mode.HOLD, 40.0, "the end of the survey")
    assert rig.reached() == list(range(10)) and rig.current() == (9, 10, mavlink.MISSION_STATE_COMPLETE, 2)
    assert np.linalg.norm(rig.world.plant.pos - [0.0, 1.5, 2.0]) < 0.05


@pytest.mark.timeout(120)
def test_a_set_current_and_a_start_with_items_plan_off_the_tick_and_answer_when_the_plan_is_back(monkeypatch):
    """The plan of the mission from an item runs on the worker, as an upload's: the ticks go on meanwhile, the answer
    (MISSION_CURRENT, the COMMAND_ACK) and the change of course come at the tick it is back."""
    rig = Rig()
    flying_square(rig)
    ex = rig.executive
    slow = SlowPlanner(monkeypatch)
    rig.endpoint.clear()
    flown = ex.flown
    rig.endpoint.give(mavlink.MAVLink_mission_set_current_message(1, 1, 3))
    rig.endpoint.give(mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, 0,
                                                           3, 0, 0, 0, 0, 0, 0))  # the same, as a command
    rig.tick(50)  # 0.2 s of flight while the plan is held
    assert {m.seq for m in rig.endpoint.of("MISSION_CURRENT")} <= {2} and not rig.endpoint.of("COMMAND_ACK")
    assert ex.flown is flown and ex.mode is Mode.MISSION and rig.ground.missions.current_seq == 2
    slow.release.set()
    rig.settle()
    assert [a.result for a in rig.endpoint.of("COMMAND_ACK")] == [mavlink.MAV_RESULT_ACCEPTED]
    assert rig.endpoint.of("MISSION_CURRENT")[-1].seq == 3
    assert ex.flown is not flown and ex.flown.start.seq == 3  # one plan served both requests
    rig.until(lambda: ex.mode is Mode.HOLD, 30.0, "the end of the mission")
    assert rig.reached() == [3]  # item 2 skipped

    slow.release.clear()
    rig.endpoint.clear()
    rig.endpoint.give(mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_MISSION_START, 0,
                                                           1, 2, 0, 0, 0, 0, 0))
    rig.tick(50)
    assert not rig.endpoint.of("COMMAND_ACK") and ex.mode is Mode.HOLD
    slow.release.set()
    rig.settle()
    assert [a.result for a in rig.endpoint.of("COMMAND_ACK")] == [mavlink.MAV_RESULT_ACCEPTED]
    assert ex.mode is Mode.MISSION and ex.flown.start.seq == 1


@pytest.mark.timeout(120)
def test_clients_change_modes_px4s_way_and_the_heartbeat_says_so():
    """MAVSDK's DO_SET_MODE (p2 main, p3 sub) and QGC's SET_MODE message (custom_mode = main << 16 | sub << 24, no
    ACK), PX4's AUTO sub modes; a mode the vehicle does not fly is refused by name and changes nothing."""
    rig = Rig()
    flying_square(rig)
    ex = rig.executive
    rig.endpoint.clear()
    loiter = 4 << 16 | 3 << 24
    rig.endpoint.give(mavlink.MAVLink_set_mode_message(1, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, loiter))
    rig.tick(round(1.1 / 0.004))  # the heartbeat's period
    assert ex.mode is Mode.HOLD and not rig.endpoint.of("COMMAND_ACK")  # SET_MODE has no answer
    assert rig.endpoint.of("HEARTBEAT")[-1].custom_mode == loiter
    for main, sub in ((6, 0), (3, 0)):  # OFFBOARD, POSCTL
        rig.endpoint.give(mavlink.MAVLink_set_mode_message(1, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                                           main << 16 | sub << 24))
        rig.tick()
    assert ex.mode is Mode.HOLD
    assert "mode OFFBOARD is not supported" in texts(rig.endpoint) and "mode POSCTL is not" in texts(rig.endpoint)
    assert rig.command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4, 5) \
        == mavlink.MAV_RESULT_ACCEPTED  # MAVSDK's return_to_launch on PX4: AUTO_RTL
    assert ex.mode is Mode.RTL
    assert rig.command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6) \
        == mavlink.MAV_RESULT_DENIED and ex.mode is Mode.RTL
    rig.tick(round(1.1 / 0.004))
    assert rig.endpoint.of("HEARTBEAT")[-1].custom_mode == 4 << 16 | 5 << 24


def test_protocol_version_is_answered_as_qgc_asks_for_it():
    """QGC's Vehicle.cc asks with MAV_CMD_REQUEST_PROTOCOL_VERSION, else falls back to MAVLink 1; REQUEST_MESSAGE
    (300) is the spec's newer form."""
    rig = Rig()
    for params in ((mavlink.MAV_CMD_REQUEST_PROTOCOL_VERSION, 1), (mavlink.MAV_CMD_REQUEST_MESSAGE, 300)):
        rig.endpoint.clear()
        assert rig.command(*params) == mavlink.MAV_RESULT_ACCEPTED
        (answer,) = rig.endpoint.of("PROTOCOL_VERSION")
        assert (answer.version, answer.min_version, answer.max_version) == (200, 100, 200)


@pytest.mark.timeout(120)
def test_arming_twice_is_accepted_and_a_forced_disarm_stops_the_motors_in_the_air():
    """A retried ARM (its ACK lost) or DISARM changes nothing and is ACCEPTED, as PX4's Commander answers; 21196 in
    p2 is the emergency stop (MAVSDK kill(), QGC's), which PX4 obeys in the air too; a plain disarm there is not."""
    rig = Rig()
    arm = (mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert rig.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0) == mavlink.MAV_RESULT_ACCEPTED  # disarmed already
    assert rig.command(*arm) == mavlink.MAV_RESULT_ACCEPTED and rig.command(*arm) == mavlink.MAV_RESULT_ACCEPTED
    assert rig.executive.mode is Mode.ARMED and "arm: armed already" in texts(rig.endpoint)
    assert rig.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, HOME_AMSL_M + 2.0) == mavlink.MAV_RESULT_ACCEPTED
    rig.until(lambda: rig.executive.mode is Mode.HOLD, 20.0, "the takeoff")
    assert rig.command(*arm) == mavlink.MAV_RESULT_ACCEPTED and rig.executive.mode is Mode.HOLD
    assert rig.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0) == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    assert rig.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196) == mavlink.MAV_RESULT_ACCEPTED
    assert rig.executive.mode is Mode.DISARMED
    rig.tick(round(2.0 / 0.004))
    assert rig.world.plant.on_ground  # it fell: nothing held it up


def fix(time_usec, fix_type=3):
    return GpsFix(time_usec, fix_type, 47.397742, 8.545594, 488.0, np.zeros(3), 0.8, 1.2, 12 if fix_type >= 3 else 0)


@pytest.mark.timeout(60)
def test_a_takeoff_before_arming_climbs_once_armed_as_px4_does_for_qgroundcontrol():
    rig = Rig()
    rig.tick(10)
    # QGC: NAV_TAKEOFF with param7 = home's AMSL altitude + the height, then ARM once it is accepted
    assert rig.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, HOME_AMSL_M + 3.0) == \
        mavlink.MAV_RESULT_ACCEPTED
    assert rig.executive.mode is Mode.DISARMED
    assert rig.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_ACCEPTED
    assert rig.executive.mode is Mode.TAKEOFF
    rig.until(lambda: rig.executive.mode is Mode.HOLD, 20.0, "hold after the takeoff")
    assert rig.world.plant.pos[2] == pytest.approx(3.0, abs=0.05)
    # an AMSL altitude above the mission limit, or below home, is refused with the reason
    assert rig.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, HOME_AMSL_M + 130.0) == \
        mavlink.MAV_RESULT_DENIED
    assert "got 130 m above home" in texts(rig.endpoint)


@pytest.mark.timeout(60)
def test_sys_status_reports_the_gps_that_arrives_and_arming_waits_for_it_unless_forced():
    rig = Rig()
    gps, bit, prearm = {"on": True}, 32, 268435456  # common.xml MAV_SYS_STATUS_SENSOR_GPS, PREARM_CHECK
    rig.gps = lambda t: fix(t) if gps["on"] and t % 100_000 == 0 else None  # 10 Hz
    rig.tick(260)
    status = rig.endpoint.of("SYS_STATUS")[-1]
    assert status.onboard_control_sensors_present & bit and status.onboard_control_sensors_health & bit
    assert status.onboard_control_sensors_health & prearm
    gps["on"] = False
    rig.tick(300)  # 1.2 s without a fix: lost
    rig.endpoint.clear()
    rig.tick(250)
    status = rig.endpoint.of("SYS_STATUS")[-1]
    assert status.onboard_control_sensors_present & bit and not status.onboard_control_sensors_health & bit
    assert not status.onboard_control_sensors_health & prearm
    assert rig.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    assert "arming refused: GPS lost" in texts(rig.endpoint) and rig.executive.mode is Mode.DISARMED
    assert rig.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, 21196) == mavlink.MAV_RESULT_ACCEPTED  # forced
    assert rig.executive.mode is Mode.ARMED


@pytest.mark.timeout(60)
def test_message_intervals_are_per_link_and_any_stream_can_be_requested():
    rig = Rig()
    rig.tick(5)
    assert rig.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_VFR_HUD) == mavlink.MAV_RESULT_ACCEPTED
    assert rig.endpoint.links_of("VFR_HUD")[-1] == 0  # to the link that asked
    assert rig.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_RAW_IMU) == \
        mavlink.MAV_RESULT_UNSUPPORTED
    # ATTITUDE at 50 Hz by default; 100 ms asked: 10 Hz (25 ticks at 250 Hz)
    assert rig.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ATTITUDE, 100_000) == \
        mavlink.MAV_RESULT_ACCEPTED
    rig.endpoint.clear()
    rig.tick(250)
    assert len(rig.endpoint.of("ATTITUDE")) == 10
    assert rig.command(mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ATTITUDE) == \
        mavlink.MAV_RESULT_ACCEPTED
    assert rig.endpoint.of("MESSAGE_INTERVAL")[-1].interval_us == 100_000
    assert rig.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ATTITUDE, -1) == \
        mavlink.MAV_RESULT_ACCEPTED
    rig.endpoint.clear()
    rig.tick(250)
    assert not rig.endpoint.of("ATTITUDE") and len(rig.endpoint.of("HEARTBEAT")) == 1


@pytest.mark.timeout(60)
def test_timesync_is_answered_with_our_time_and_theirs_mirrored():
    rig = Rig()
    rig.endpoint.give(mavlink.MAVLink_timesync_message(0, 123_456_789))
    rig.tick()
    (reply,) = rig.endpoint.of("TIMESYNC")
    assert reply.ts1 == 123_456_789 and reply.tc1 > 0


@pytest.mark.timeout(60)
def test_preflight_storage_writes_the_parameters_set_and_resets_them(tmp_path):
    rig = Rig()
    path = tmp_path / "vehicle.params.toml"
    rig.ground.close()
    rig.ground = GroundLink(rig.endpoint, rig.vehicle, ParameterStore(Config()), BackgroundWork(in_thread=True),
                            params_path=path)
    rig.tick()
    rig.endpoint.give(mavlink.MAVLink_param_set_message(1, 1, b"FLT_LAND_M_S", 0.3, mavlink.MAV_PARAM_TYPE_REAL32))
    rig.tick()
    deadline = time.monotonic() + 10.0
    while "FLT_LAND_M_S = 0.3" not in (path.read_text() if path.exists() else ""):  # saved off the tick
        assert time.monotonic() < deadline, "the set value was not saved"
        time.sleep(0.05)
        rig.tick()
    assert rig.command(mavlink.MAV_CMD_PREFLIGHT_STORAGE, 2) == mavlink.MAV_RESULT_ACCEPTED  # reset
    assert rig.ground.store.get("FLT_LAND_M_S") == pytest.approx(0.4)
    rig.ground.close()  # the writer finishes what it was given
    assert "FLT_LAND_M_S" not in path.read_text()


@pytest.mark.timeout(60)
def test_the_battery_warns_at_its_low_level_and_returns_home_at_the_critical_one():
    rig = Rig()
    level = {"remaining": 0.5}
    rig.battery = lambda t: BatteryStatus(t, 11.1, 4.0, 0.0, 0.0, level["remaining"], 3) if t % 100_000 == 0 else None
    rig.tick(10)
    rig.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    rig.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, HOME_AMSL_M + 2.0)
    rig.until(lambda: rig.executive.mode is Mode.HOLD, 20.0, "hold after the takeoff")
    status = rig.endpoint.of("SYS_STATUS")[-1]
    assert (status.battery_remaining, status.voltage_battery, status.current_battery) == (50, 11100, 400)
    level["remaining"] = 0.12  # below FS_BAT_LOW 0.15: a warning, the flight goes on
    rig.tick(30)
    assert "battery low: 12% left, 11.10 V" in texts(rig.endpoint) and rig.executive.mode is Mode.HOLD
    level["remaining"] = 0.06  # below FS_BAT_CRIT 0.07: FS_BAT_ACTION, rtl by default
    rig.tick(30)
    assert rig.executive.mode is Mode.RTL and "battery critical: 6% left" in texts(rig.endpoint)
    rig.tick(30)
    assert texts(rig.endpoint).count("battery critical") == 1  # once


def command_int(rig, frame, cmd, p1, p2, p3, p4, x, y, z):
    return rig.send(mavlink.MAVLink_command_int_message(1, 1, frame, cmd, 0, 0, p1, p2, p3, p4, x, y, z))


@pytest.mark.timeout(120)
def test_reposition_goes_there_and_holds_pause_holds_and_continue_flies_on_from_the_item():
    rig = Rig()
    rig.tick(10)
    assert rig.upload([wp(0, 0, 0, 2), wp(1, 6, 0, 2), wp(2, 6, 6, 2), wp(3, 0, 6, 2)]) == mavlink.MAV_MISSION_ACCEPTED
    rig.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert rig.command(mavlink.MAV_CMD_MISSION_START) == mavlink.MAV_RESULT_ACCEPTED
    rig.until(lambda: 1 in rig.reached(), 30.0, "item 1 reached")
    # QGC's Pause: DO_REPOSITION with no position (PX4FirmwarePlugin::pauseVehicle)
    assert rig.command(mavlink.MAV_CMD_DO_REPOSITION, -1, mavlink.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, 0, math.nan,
                       math.nan, math.nan, math.nan) == mavlink.MAV_RESULT_ACCEPTED
    assert rig.executive.mode is Mode.HOLD
    rig.tick(500)
    stopped = rig.world.plant.pos.copy()
    rig.tick(250)
    assert np.linalg.norm(rig.world.plant.pos - stopped) < 0.03  # it holds where it stopped
    assert rig.command(mavlink.MAV_CMD_DO_PAUSE_CONTINUE, 1) == mavlink.MAV_RESULT_ACCEPTED
    assert rig.executive.mode is Mode.MISSION and rig.current()[0] == 2  # on from the item it was flying to
    rig.until(lambda: 2 in rig.reached(), 30.0, "item 2 reached after continuing")
    # MAVSDK's goto_location: COMMAND_INT in GLOBAL_INT, z AMSL; to 3 m north of home, 4 m up
    lat, lon, _ = enu_to_geodetic([0.0, 3.0, 0.0], LoopSettings().origin_lla)
    assert command_int(rig, mavlink.MAV_FRAME_GLOBAL_INT, mavlink.MAV_CMD_DO_REPOSITION, -1, 1, 0, math.nan,
                       round(lat * 1e7), round(lon * 1e7), HOME_AMSL_M + 4.0) == mavlink.MAV_RESULT_ACCEPTED
    rig.until(lambda: np.linalg.norm(rig.world.plant.pos - [0.0, 3.0, 4.0]) < 0.05, 30.0, "the reposition's target")
    assert rig.executive.mode is Mode.HOLD
    too_high = command_int(rig, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_CMD_DO_REPOSITION, -1, 1, 0,
                           math.nan, round(lat * 1e7), round(lon * 1e7), 150.0)
    assert too_high == mavlink.MAV_RESULT_DENIED and rig.executive.mode is Mode.HOLD


@pytest.mark.timeout(60)
def test_change_speed_is_taken_for_what_comes_next_and_refuses_what_it_cannot_do():
    rig = Rig()
    rig.tick(5)
    assert rig.command(mavlink.MAV_CMD_DO_CHANGE_SPEED, 1, 1.5) == mavlink.MAV_RESULT_ACCEPTED
    assert rig.executive.settings.mission_speed_m_s == 1.5
    assert rig.command(mavlink.MAV_CMD_DO_CHANGE_SPEED, 1, 99.0) == mavlink.MAV_RESULT_DENIED
    assert rig.command(mavlink.MAV_CMD_DO_CHANGE_SPEED, 2, 1.0) == mavlink.MAV_RESULT_DENIED  # a climb speed
    assert "speed type 2 is not supported" in texts(rig.endpoint)
    assert rig.command(mavlink.MAV_CMD_DO_CHANGE_SPEED, 1, -1) == mavlink.MAV_RESULT_ACCEPTED  # no change
    assert rig.executive.settings.mission_speed_m_s == 1.5
    assert rig.command(mavlink.MAV_CMD_DO_CHANGE_SPEED, 1, -2) == mavlink.MAV_RESULT_ACCEPTED  # the default again
    assert rig.executive.settings.mission_speed_m_s == 2.0


@pytest.mark.timeout(120)
def test_a_mode_change_to_mission_after_hold_resumes_where_it_paused():
    rig = Rig()
    rig.tick(10)
    assert rig.upload([wp(0, 0, 0, 2), wp(1, 6, 0, 2), wp(2, 6, 6, 2), wp(3, 0, 6, 2)]) == mavlink.MAV_MISSION_ACCEPTED
    rig.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    rig.command(mavlink.MAV_CMD_MISSION_START)
    rig.until(lambda: 1 in rig.reached(), 30.0, "item 1 reached")
    custom = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert rig.command(mavlink.MAV_CMD_DO_SET_MODE, custom, 4, 3) == mavlink.MAV_RESULT_ACCEPTED  # MAVSDK's hold()
    rig.tick(250)
    # MAVSDK's start_mission() on PX4 is a mode change to AUTO_MISSION: the mission goes on at item 2
    assert rig.command(mavlink.MAV_CMD_DO_SET_MODE, custom, 4, 4) == mavlink.MAV_RESULT_ACCEPTED
    assert rig.executive.mode is Mode.MISSION and rig.current()[0] == 2
    rig.until(lambda: 2 in rig.reached(), 30.0, "item 2 reached after resuming")
    assert rig.reached().count(1) == 1  # item 1 was not flown again
    # QGC's Hold then Mission by SET_MODE (no ACK): the same
    rig.endpoint.give(mavlink.MAVLink_set_mode_message(1, custom, 4 << 16 | 3 << 24))
    rig.tick(250)
    rig.endpoint.give(mavlink.MAVLink_set_mode_message(1, custom, 4 << 16 | 4 << 24))
    rig.tick()
    rig.settle()
    assert rig.executive.mode is Mode.MISSION and rig.current()[0] == 3


@pytest.mark.timeout(60)
def test_a_fault_in_a_service_is_said_and_contained_and_the_vehicle_flies_on(capsys):
    rig = Rig()
    rig.tick(5)

    def broken(msg):
        raise RuntimeError("a bug")

    rig.ground.parameters.handle = broken
    rig.endpoint.give(mavlink.MAVLink_param_request_read_message(1, 1, b"FLT_LAND_M_S", -1))
    rig.endpoint.give(mavlink.MAVLink_param_request_read_message(1, 1, b"FLT_LAND_M_S", -1))
    rig.tick()
    assert rig.ground.service_faults == 2
    assert texts(rig.endpoint).count("internal fault handling PARAM_REQUEST_READ, dropped: RuntimeError('a bug')") == 1
    assert "Traceback" in capsys.readouterr().err
    # the messages after it in the same tick, and the ticks after, are served
    assert rig.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_ACCEPTED
    rig.tick(260)
    assert rig.endpoint.of("HEARTBEAT") and rig.executive.mode is Mode.ARMED


@pytest.mark.timeout(120)
def test_set_home_moves_where_a_return_lands_is_kept_through_arming_and_refuses_what_it_cannot_do():
    """MAV_CMD_DO_SET_HOME: a given location before arming stays home when the vehicle arms (PX4 keeps a commanded
    home); RTL then lands there; in flight 'use current' makes the hover point home; a location beyond the
    reposition distance, or none, is refused with the reason and home stays."""
    rig = Rig()
    rig.tick(10)
    origin = LoopSettings().origin_lla
    lat, lon, _ = enu_to_geodetic([4.0, -3.0, 0.0], origin)
    assert command_int(rig, mavlink.MAV_FRAME_GLOBAL_INT, mavlink.MAV_CMD_DO_SET_HOME, 0, 0, 0, math.nan,
                       round(lat * 1e7), round(lon * 1e7), HOME_AMSL_M) == mavlink.MAV_RESULT_ACCEPTED
    home = rig.endpoint.of("HOME_POSITION")[-1]
    assert abs(home.latitude - round(lat * 1e7)) <= 1 and abs(home.longitude - round(lon * 1e7)) <= 1
    assert np.allclose(rig.executive.home, [4.0, -3.0, 0.0], atol=0.02)  # degE7: about a centimetre
    set_at = rig.executive.home.copy()
    far_lat, far_lon, _ = enu_to_geodetic([5000.0, 0.0, 0.0], origin)
    assert rig.command(mavlink.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, far_lat, far_lon, HOME_AMSL_M) == \
        mavlink.MAV_RESULT_DENIED
    assert "set home refused: 5000 m from the vehicle" in texts(rig.endpoint)
    assert rig.command(mavlink.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, math.nan, math.nan, 0) == mavlink.MAV_RESULT_DENIED
    assert np.array_equal(rig.executive.home, set_at)  # the refusals kept it
    rig.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert np.array_equal(rig.executive.home, set_at)  # arming kept it
    rig.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, HOME_AMSL_M + 2.0)
    rig.until(lambda: rig.executive.mode is Mode.HOLD, 20.0, "hold after the takeoff")
    assert rig.command(mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH) == mavlink.MAV_RESULT_ACCEPTED
    rig.until(lambda: rig.executive.mode is Mode.DISARMED, 60.0, "the return's touchdown")
    assert np.linalg.norm(rig.world.plant.pos[:2] - [4.0, -3.0]) < 0.1 and rig.world.plant.on_ground
    # in flight, the current position
    rig.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    rig.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, HOME_AMSL_M + 2.0)
    rig.until(lambda: rig.executive.mode is Mode.HOLD, 20.0, "hold after the second takeoff")
    here = rig.world.plant.pos.copy()
    assert rig.command(mavlink.MAV_CMD_DO_SET_HOME, 1) == mavlink.MAV_RESULT_ACCEPTED
    assert np.allclose(rig.executive.home[:2], here[:2], atol=0.05) and rig.executive.home[2] == set_at[2]
