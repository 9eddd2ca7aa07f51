"""Mission files: QGC WPL 110 and QGroundControl .plan, exact round trips, the item-0 home rule, every error named."""

from __future__ import annotations

import dataclasses
import json
import math
import types
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink import mavwp
from pymavlink.dialects.v20 import common as mavlink

from flightstack.link.telemetry import home_position
from flightstack.mission.files import (
    Mission,
    MissionFileError,
    is_plan_file,
    read_mission,
    read_mission_file,
    write_mission_file,
)
from flightstack.mission.items import INT32_MAX, MissionItem, float_to_xy, items_to_enu
from flightstack.mission.wpl import load_waypoints
from ground_station import cli

REL = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT
REL_INT = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
WP = mavlink.MAV_CMD_NAV_WAYPOINT
JUMP = mavlink.MAV_CMD_DO_JUMP
HOME = (47.397742, 8.545594, 488.0)
NO_HOME_LINE = "0\t1\t0\t16\t0.0\t0.0\t0.0\t0.0\t0.0\t0.0\t0.0\t1"  # MAV_FRAME_GLOBAL, NAV_WAYPOINT at 0, 0


def write(tmp_path: Path, *lines: str, header: str = "QGC WPL 110", name: str = "m.waypoints") -> Path:
    path = tmp_path / name
    path.write_text("\n".join([header, *lines]) + "\n", encoding="utf-8")
    return path


def write_json(tmp_path: Path, doc, name: str = "m.plan") -> Path:
    path = tmp_path / name
    path.write_text(json.dumps(doc) if not isinstance(doc, str) else doc, encoding="utf-8")
    return path


def error(path: Path) -> str:
    with pytest.raises(MissionFileError) as info:
        read_mission(path)
    assert str(info.value).startswith(str(path))  # every message names the file
    return str(info.value)


def bitwise_equal(a: MissionItem, b: MissionItem) -> bool:
    """Equal, and every float field bit for bit (signed zeros included)."""
    def same(x: float, y: float) -> bool:
        return (math.isnan(x) and math.isnan(y)) or (x == y and math.copysign(1, x) == math.copysign(1, y))
    return a == b and all(same(getattr(a, f), getattr(b, f)) for f in ("param1", "param2", "param3", "param4", "z"))


f64 = st.floats(allow_nan=True, allow_infinity=True)
int32 = st.integers(-(2**31), 2**31 - 1)
commands = st.integers(0, 0xFFFF).filter(lambda c: c != JUMP)  # DO_JUMP's target is renumbered: tested on its own
homes = st.none() | st.tuples(st.floats(-90, 90), st.floats(-180, 180), st.floats(-500, 9000))


@st.composite
def missions(draw, floats=f64, plan: bool = False) -> list[MissionItem]:
    """Any items a WPL file holds; with ``plan``, the ones a .plan holds (current on item 0 only, autocontinue
    a boolean, no infinities: QGC's JSON has null for every non-finite value)."""
    n = draw(st.integers(0, 6))
    return [MissionItem(seq=i, frame=draw(st.integers(0, 255)), command=draw(commands),
                        current=int(i == 0) if plan else draw(st.integers(0, 255)),
                        autocontinue=draw(st.integers(0, 1 if plan else 255)),
                        param1=draw(floats), param2=draw(floats), param3=draw(floats), param4=draw(floats),
                        x=draw(int32), y=draw(int32), z=draw(floats)) for i in range(n)]


# --- QGC WPL 110 ------------------------------------------------------------------------------------------------

@pytest.mark.timeout(120)
@settings(suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(items=missions(), home=homes)
def test_wpl_round_trip_is_exact(tmp_path, items, home):
    path = tmp_path / "rt.waypoints"
    write_mission_file(path, items, home)
    back = read_mission(path)
    assert len(back.items) == len(items) and all(map(bitwise_equal, items, back.items))
    assert back.home_lla == (None if home is None or home[:2] == (0.0, 0.0) else home)  # 0, 0: no home


@pytest.mark.timeout(10)
def test_a_mission_planner_file_starts_with_its_home(tmp_path):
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
    nan = math.nan
    assert read_mission(path) == Mission((
        MissionItem(0, REL_INT, mavlink.MAV_CMD_NAV_TAKEOFF, 0, 1, 0, 0, 0, nan, 473977419, 85455941, 5.5),
        MissionItem(1, REL, WP, 0, 0, 2.5, 0.5, 0, 90, 473977500, 85456000, 10.0),
        MissionItem(2, mavlink.MAV_FRAME_MISSION, mavlink.MAV_CMD_DO_CHANGE_SPEED, 0, 1, 1, 4.5, -1, 0, 0, 0, 0),
        MissionItem(3, mavlink.MAV_FRAME_LOCAL_NED, WP, 0, 1, 0, 0, 0, nan, 12345, -20000, -3.0),  # metres * 1e4
        MissionItem(4, mavlink.MAV_FRAME_MISSION, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH),
    ), HOME)


@pytest.mark.timeout(10)
def test_qgcs_own_text_mission_test_loads_as_qgc_loads_it(tmp_path):
    """QGroundControl's PlanMasterControllerTest::_testTakeoffTextFileLoad: the file's 3 items are QGC's mission
    settings (the planned home, from item 0), a takeoff to 30 m and a waypoint at 90 m."""
    path = tmp_path / "TakeoffMission.waypoints"
    path.write_bytes(b"QGC WPL 110\r\n"
                     b"0\t1\t0\t16\t0\t0\t0\t0\t34.577822\t-112.469101\t584.380005\t1\r\n"
                     b"1\t0\t3\t22\t20.000000\t0.000000\t0.000000\t0.000000\t0.000000\t0.000000\t30.000000\t1\r\n"
                     b"2\t0\t3\t16\t0.000000\t0.000000\t0.000000\t0.000000\t34.469587\t-112.534801\t90.000000\t1\r\n")
    mission = read_mission(path)
    assert mission.home_lla == (34.577822, -112.469101, 584.380005)
    assert [(it.seq, it.command, it.param1, it.z) for it in mission.items] == [(0, 22, 20.0, 30.0), (1, 16, 0.0, 90.0)]
    assert mission.items[1].x == 344695870 and mission.items[1].y == -1125348010


@pytest.mark.timeout(10)
def test_a_file_whose_item_0_is_local_or_frameless_has_no_home_item(tmp_path):
    local = write(tmp_path, "0\t0\t4\t22\t0\t0\t0\tnan\t0\t0\t2.5\t1", "1\t0\t4\t16\t0\t0\t0\tnan\t4\t0\t2.5\t1")
    assert read_mission(local) == Mission((MissionItem(0, 4, 22, param4=math.nan, z=2.5),
                                           MissionItem(1, 4, 16, param4=math.nan, x=40000, z=2.5)))
    speed_first = write(tmp_path, "0\t0\t2\t178\t1\t3\t-1\t0\t0\t0\t0\t1", name="s.waypoints")
    assert read_mission(speed_first) == Mission((MissionItem(0, 2, 178, param1=1, param2=3, param3=-1),))
    assert read_mission(write(tmp_path, NO_HOME_LINE, name="h.waypoints")) == Mission(())  # only a placeholder home


@pytest.mark.timeout(10)
def test_do_jump_targets_follow_the_home_item(tmp_path):
    """In the file DO_JUMP 3 (param1 1) jumps to file item 1, the first waypoint: item 0 once home is dropped."""
    path = write(tmp_path, "0\t1\t0\t16\t0\t0\t0\t0\t47.1\t8.5\t400\t1", "1\t0\t3\t16\t0\t0\t0\tnan\t47.1\t8.5\t5\t1",
                 "2\t0\t3\t16\t0\t0\t0\tnan\t47.2\t8.5\t5\t1", "3\t0\t2\t177\t1\t2\t0\t0\t0\t0\t0\t1")
    jump = read_mission(path).items[2]
    assert (jump.seq, jump.command, jump.param1, jump.param2) == (2, JUMP, 0.0, 2.0)
    out = tmp_path / "out.waypoints"
    write_mission_file(out, read_mission(path).items, (47.1, 8.5, 400.0))
    assert out.read_text().splitlines()[4].split("\t")[:5] == ["3", "0", "2", "177", "1.0"]


@pytest.mark.timeout(10)
def test_written_file_is_what_mavwp_and_people_read(tmp_path):
    items = [MissionItem(0, REL_INT, WP, current=1, param4=math.nan, x=473977419, y=85455941, z=10.25),
             MissionItem(1, mavlink.MAV_FRAME_LOCAL_ENU, WP, param1=1.5, x=INT32_MAX, y=-5, z=2.0)]
    path = tmp_path / "w.waypoints"
    write_mission_file(path, items, HOME)
    lines = path.read_text(encoding="utf-8").splitlines()
    assert lines == ["QGC WPL 110",
                     "0\t1\t0\t16\t0.0\t0.0\t0.0\t0.0\t47.397742\t8.545594\t488.0\t1",
                     "1\t1\t6\t16\t0.0\t0.0\t0.0\tnan\t47.3977419\t8.5455941\t10.25\t1",
                     "2\t0\t4\t16\t1.5\t0.0\t0.0\t0.0\tnan\t-0.0005\t2.0\t1"]
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(path)) == 3
    w = loader.item(1)
    assert (w.frame, w.command, w.current, w.x, w.y, w.z) == (6, 16, 1, 47.3977419, 8.5455941, 10.25)
    assert math.isnan(loader.item(2).x) and loader.item(2).param1 == 1.5
    write_mission_file(path, items)  # no home known: Mission Planner's placeholder at 0, 0
    assert path.read_text(encoding="utf-8").splitlines()[1] == NO_HOME_LINE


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
    assert path.read_text(encoding="utf-8") == f"QGC WPL 110\n{NO_HOME_LINE}\n"
    assert read_mission(path) == Mission(())


# --- QGroundControl .plan ---------------------------------------------------------------------------------------

# The developer guide's "Plan File Format" example (docs/en/qgc-dev-guide/file_formats/plan.md): its top-level
# "near-minimal" plan with its documented mission object, whose one item is the documented SimpleItem.
QGC_DOCUMENTED_PLAN = """
{
  "fileType": "Plan",
  "geoFence": {
    "circles": [],
    "polygons": [],
    "version": 2
  },
  "groundStation": "QGroundControl",
  "mission": {
        "cruiseSpeed": 15,
        "firmwareType": 12,
        "globalPlanAltitudeMode": 1,
        "hoverSpeed": 5,
        "items": [
            {
                "AMSLAltAboveTerrain": null,
                "Altitude": 50,
                "AltitudeMode": 0,
                "autoContinue": true,
                "command": 22,
                "doJumpId": 1,
                "frame": 3,
                "params": [
                    15,
                    0,
                    0,
                    null,
                    47.3985099,
                    8.5451002,
                    50
                ],
                "type": "SimpleItem"
            }
        ],
        "plannedHomePosition": [
            47.3977419,
            8.545594,
            487.989
        ],
        "vehicleType": 2,
        "version": 2
    },
  "rallyPoints": {
    "points": [],
    "version": 2
  },
  "version": 1
}
"""


def plan(*items, home=(47.3977419, 8.545594, 487.989), fence=None, rally=None) -> dict:
    """A plan as QGC writes it, around ``items``."""
    return {"fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
            "geoFence": fence or {"circles": [], "polygons": [], "version": 2},
            "rallyPoints": rally or {"points": [], "version": 2},
            "mission": {"version": 2, "firmwareType": 12, "vehicleType": 2, "cruiseSpeed": 15, "hoverSpeed": 5,
                        "plannedHomePosition": list(home), "items": list(items)}}


def simple(command=16, frame=3, params=(0, 0, 0, None, 47.39, 8.54, 10), jump_id=None, **extra) -> dict:
    item = {"type": "SimpleItem", "autoContinue": True, "command": command, "frame": frame, "params": list(params)}
    if jump_id is not None:
        item["doJumpId"] = jump_id
    return {**item, **extra}


@pytest.mark.timeout(10)
def test_qgcs_documented_plan(tmp_path):
    mission = read_mission(write_json(tmp_path, QGC_DOCUMENTED_PLAN))
    assert mission == Mission((MissionItem(0, REL, mavlink.MAV_CMD_NAV_TAKEOFF, current=1, autocontinue=1, param1=15.0,
                                           param4=math.nan, x=473985099, y=85451002, z=50.0),),
                              (47.3977419, 8.545594, 487.989))


@pytest.mark.timeout(10)
def test_the_older_item_form_with_a_coordinate(tmp_path):
    """Older QGC files give x, y, z as "coordinate" beside 4 params (QGC's MissionItem::_convertJsonV2ToV3)."""
    item = {"type": "SimpleItem", "autoContinue": True, "command": 22, "frame": 3, "doJumpId": 1,
            "params": [0, 0, 0, None], "coordinate": [47.63311996, -122.090763, 20]}
    fence, rally = {"polygon": [], "version": 1}, {"points": [], "version": 1}
    mission = read_mission(write_json(tmp_path, plan(item, fence=fence, rally=rally)))
    assert mission.items == (MissionItem(0, REL, 22, current=1, param4=math.nan, x=476331200, y=-1220907630, z=20.0),)


@pytest.mark.timeout(10)
def test_written_plan_follows_qgcs_format(tmp_path):
    items = [MissionItem(0, REL, mavlink.MAV_CMD_NAV_TAKEOFF, current=1, param4=math.nan, x=473977419, y=85455941,
                         z=10.0),
             MissionItem(1, mavlink.MAV_FRAME_MISSION, mavlink.MAV_CMD_DO_CHANGE_SPEED, param1=1, param2=4.5,
                         param3=-1),
             MissionItem(2, mavlink.MAV_FRAME_LOCAL_NED, WP, autocontinue=0, param4=math.nan, x=INT32_MAX, y=-5,
                         z=math.nan),
             MissionItem(3, mavlink.MAV_FRAME_MISSION, JUMP, param1=0, param2=2)]
    path = tmp_path / "w.plan"
    write_mission_file(path, items, HOME)
    doc = json.loads(path.read_text(encoding="utf-8"))
    assert {k: doc[k] for k in ("fileType", "version", "geoFence", "rallyPoints")} == {
        "fileType": "Plan", "version": 1, "geoFence": {"circles": [], "polygons": [], "version": 2},
        "rallyPoints": {"points": [], "version": 2}}
    assert isinstance(doc["groundStation"], str)
    mission = doc["mission"]
    assert (mission["version"], mission["firmwareType"], mission["vehicleType"]) == (2, 0, 2)  # GENERIC, QUADROTOR
    assert mission["plannedHomePosition"] == [47.397742, 8.545594, 488.0]
    assert mission["items"] == [
        {"AMSLAltAboveTerrain": None, "Altitude": 10.0, "AltitudeMode": 1, "autoContinue": True, "command": 22,
         "doJumpId": 1, "frame": 3, "params": [0.0, 0.0, 0.0, None, 47.3977419, 8.5455941, 10.0],
         "type": "SimpleItem"},
        {"autoContinue": True, "command": 178, "doJumpId": 2, "frame": 2,
         "params": [1.0, 4.5, -1.0, 0.0, 0.0, 0.0, 0.0], "type": "SimpleItem"},
        {"autoContinue": False, "command": 16, "doJumpId": 3, "frame": 1,  # NaN x and z: null
         "params": [0.0, 0.0, 0.0, None, None, -0.0005, None], "type": "SimpleItem"},
        {"autoContinue": True, "command": 177, "doJumpId": 4, "frame": 2,  # to item 0: its doJumpId, 1
         "params": [1.0, 2.0, 0.0, 0.0, 0.0, 0.0, 0.0], "type": "SimpleItem"},
    ]
    assert read_mission(path) == Mission(tuple(items), HOME)
    write_mission_file(path, items)
    assert json.loads(path.read_text())["mission"]["plannedHomePosition"] == [None, None, None]
    assert read_mission(path).home_lla is None


@pytest.mark.timeout(120)
@settings(suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(items=missions(floats=st.floats(allow_nan=True, allow_infinity=False), plan=True), home=homes)
def test_plan_round_trip_is_exact(tmp_path, items, home):
    path = tmp_path / "rt.plan"
    write_mission_file(path, items, home)
    back = read_mission(path)
    assert len(back.items) == len(items) and all(map(bitwise_equal, items, back.items))
    assert back.home_lla == home


@pytest.mark.timeout(10)
def test_a_survey_flies_the_items_qgc_stored_for_it(tmp_path):
    """SurveyComplexItem::appendMissionItems uploads TransectStyleComplexItem.Items of a loaded plan."""
    generated = [simple(params=(0, 0, 0, None, 47.001, 8.001, 20)),
                 simple(command=206, frame=2, params=(25, 0, 1, 0, 0, 0, 0)),
                 simple(params=(0, 0, 0, None, 47.002, 8.001, 20))]
    survey = {"type": "ComplexItem", "complexItemType": "survey", "version": 5, "angle": 0, "polygon": [],
              "TransectStyleComplexItem": {"version": 2, "Items": generated, "VisualTransectPoints": []}}
    doc = plan(simple(command=22, jump_id=1, params=(0, 0, 0, None, 47.0, 8.0, 20)), survey,
               simple(command=177, frame=2, jump_id=5, params=(1, 1, 0, 0, 0, 0, 0)))
    items = read_mission(write_json(tmp_path, doc)).items
    assert [(it.seq, it.command) for it in items] == [(0, 22), (1, 16), (2, 206), (3, 16), (4, 177)]
    assert (items[1].x, items[3].x, items[2].param1) == (470010000, 470020000, 25.0)
    assert items[4].param1 == 0.0  # DO_JUMP to doJumpId 1: the takeoff, item 0


@pytest.mark.parametrize(("doc", "message"), [
    ("{\"fileType\": \"Plan\",\n \"version\": 1,,}", "line 2: not JSON"),
    (json.dumps(plan()).replace("487.989", "NaN"), "NaN is not a JSON value"),
    ([], "must hold a JSON object"),
    ({**plan(), "fileType": "Mission"}, "fileType is 'Mission'"),
    ({**plan(), "version": 2}, "version is 2"),
    ({k: v for k, v in plan().items() if k != "groundStation"}, "groundStation is missing"),
    ({k: v for k, v in plan().items() if k != "rallyPoints"}, "rallyPoints is missing"),
    ({**plan(), "mission": {**plan()["mission"], "version": 1}}, "mission.version is 1"),
    (plan(home=(47.0, 8.0)), "mission.plannedHomePosition must hold 3 values"),
    (plan(home=(95.0, 8.0, 0.0)), "mission.plannedHomePosition[0]: latitude 95"),
    (plan(simple(), simple(params=(0, 0, 0, 0, 47, 8))), "mission.items[1].params must hold 7 values"),
    (plan(simple(params=(0, "0", 0, 0, 47, 8, 10))), "mission.items[0].params[1] must be a number or null"),
    (plan(simple(frame=3.5)), "mission.items[0].frame must be a whole number, found 3.5"),
    (plan(simple(frame=True)), "mission.items[0].frame must be a whole number, found true"),
    (plan(simple(frame=300)), "mission.items[0]: frame must lie in 0..255, got 300"),
    (plan(simple(autoContinue=1)), "mission.items[0].autoContinue must be true or false, found 1"),
    (plan(simple(params=(0, 0, 0, 0, 1e3, 8, 10))), "mission.items[0]: params[4] = 1000.0 does not fit"),
    (plan(simple(Altitude=50)), "mission.items[0] has Altitude without AltitudeMode, AMSLAltAboveTerrain"),
    (plan({"type": "Waypoint"}), "mission.items[0].type is 'Waypoint'"),
    (plan(simple(command=177, frame=2, params=(7, 1, 0, 0, 0, 0, 0))),
     "mission.items[0]: MAV_CMD_DO_JUMP jumps to doJumpId 7, which no item has"),
    (plan(simple(), {"type": "ComplexItem", "complexItemType": "StructureScan", "version": 3}),
     "mission.items[1] is a ComplexItem (StructureScan) whose mission items the file does not store"),
    (plan({"type": "ComplexItem", "complexItemType": "survey", "TransectStyleComplexItem": {"Items": []}}),
     "mission.items[0] is a ComplexItem (survey) whose mission items the file does not store"),
    (plan({"type": "ComplexItem", "complexItemType": "CorridorScan", "TransectStyleComplexItem": {
        "Items": [simple(params=(0, 0, 0, 0, 47, 8))]}}),
     "mission.items[0].TransectStyleComplexItem.Items[0].params must hold 7 values"),
    (plan(fence={"circles": [], "version": 2,
                 "polygons": [{"inclusion": True, "polygon": [[47.39, 8.54], [47.4, 8.55], [47.39, 8.55]],
                               "version": 1}]}), "geoFence holds 1 polygons; this vehicle has no geofence"),
    (plan(rally={"points": [[47.3976, 8.5509, 50]], "version": 2}),
     "rallyPoints holds 1 points; this vehicle has no rally points"),
])
@pytest.mark.timeout(10)
def test_plan_refusals_name_the_file_and_field(tmp_path, doc, message):
    assert message in error(write_json(tmp_path, doc))


@pytest.mark.timeout(10)
def test_refusals_say_what_to_do(tmp_path):
    structure = plan({"type": "ComplexItem", "complexItemType": "StructureScan", "version": 3})
    assert "Upload this plan from QGroundControl" in error(write_json(tmp_path, structure))
    fence = plan(fence={"circles": [{"circle": {"center": [47.39, 8.54], "radius": 30}, "inclusion": True,
                                     "version": 1}], "polygons": [], "version": 2})
    assert "remove the fence from the plan in QGroundControl" in error(write_json(tmp_path, fence))


# --- the two formats together -----------------------------------------------------------------------------------

@pytest.mark.timeout(10)
def test_waypoints_to_plan_and_back(tmp_path):
    wpl = write(tmp_path, "0\t1\t0\t16\t0\t0\t0\t0\t47.397742\t8.545594\t488.0\t1",
                "1\t0\t3\t22\t0\t0\t0\tnan\t47.3977419\t8.5455941\t5\t1",
                "2\t0\t2\t178\t1\t4\t-1\t0\t0\t0\t0\t1",
                "3\t0\t3\t16\t2\t0.5\t0\tnan\t47.3979\t8.5456\t5\t1",
                "4\t0\t2\t177\t3\t1\t0\t0\t0\t0\t0\t1",  # to file item 3, the waypoint
                "5\t0\t3\t21\t0\t0\t0\tnan\t47.3979\t8.5456\t0\t1")
    original = read_mission(wpl)
    as_plan = tmp_path / "m.plan"
    write_mission_file(as_plan, original.items, original.home_lla)
    jump = json.loads(as_plan.read_text())["mission"]["items"][3]
    assert (jump["command"], jump["params"][0]) == (177, 3)  # the waypoint's doJumpId (QGC numbers from 1)
    # a plan keeps no current flag: item 0 is the current one, as QGC uploads it
    uploaded_as_qgc = Mission(tuple(dataclasses.replace(it, current=int(it.seq == 0)) for it in original.items),
                              original.home_lla)
    assert read_mission(as_plan) == uploaded_as_qgc
    again = tmp_path / "again.waypoints"
    write_mission_file(again, read_mission(as_plan).items, read_mission(as_plan).home_lla)
    assert read_mission(again) == uploaded_as_qgc
    assert again.read_text().splitlines()[5].split("\t")[:5] == ["4", "0", "2", "177", "3.0"]


@pytest.mark.timeout(10)
def test_the_format_is_chosen_by_extension_then_content(tmp_path):
    doc = json.dumps(plan(simple()))
    assert is_plan_file(write_json(tmp_path, doc, "a.PLAN")) and not is_plan_file(tmp_path / "b.waypoints")
    assert is_plan_file(write_json(tmp_path, "\n  " + doc, "mission.json"))
    assert len(read_mission_file(write_json(tmp_path, doc, "mission"))) == 1
    assert not is_plan_file(write(tmp_path, NO_HOME_LINE, name="mission.wpl"))
    assert "expected the header" in error(write_json(tmp_path, doc, "json.txt"))  # .txt is QGC WPL, as QGC reads it
    assert "not JSON" in error(write(tmp_path, NO_HOME_LINE, name="wpl.plan"))
    assert "cannot read the file" in error(tmp_path / "missing.plan")


@pytest.mark.timeout(10)
def test_global_files_agree_with_flightstack_plan(tmp_path):
    """The ground station and flightstack plan drop the same item 0 and put the waypoints in the same place."""
    lat, lon, alt = HOME
    path = write(tmp_path, f"0\t1\t0\t16\t0\t0\t0\t0\t{lat}\t{lon}\t{alt}\t1",
                 f"1\t0\t3\t16\t0\t0\t0\tnan\t{lat + 1e-4}\t{lon}\t5\t1",
                 f"2\t0\t3\t16\t0\t0\t0\tnan\t{lat + 1e-4}\t{lon + 1e-4}\t6\t1")
    mission = read_mission(path)
    np.testing.assert_allclose(items_to_enu(mission.items, mission.home_lla), load_waypoints(path).positions,
                               atol=1e-9)
    local = write(tmp_path, "0\t0\t4\t16\t0\t0\t0\tnan\t0\t0\t2\t1", "1\t0\t4\t16\t0\t0\t0\tnan\t3\t0\t2\t1",
                  name="local.waypoints")
    np.testing.assert_array_equal(items_to_enu(read_mission(local).items), load_waypoints(local).positions)


@pytest.mark.timeout(10)
def test_write_errors_leave_no_file(tmp_path):
    for suffix in (".waypoints", ".plan"):
        path = tmp_path / f"x{suffix}"
        with pytest.raises(MissionFileError, match="item 1 has sequence number 5"):
            write_mission_file(path, [MissionItem(0, 6, 16), MissionItem(5, 6, 16)])
        with pytest.raises(MissionFileError, match="mission type 1"):
            write_mission_file(path, [MissionItem(0, 6, 16, mission_type=mavlink.MAV_MISSION_TYPE_FENCE)])
        with pytest.raises(MissionFileError, match="latitude"):
            write_mission_file(path, [], (91.0, 8.0, 400.0))
        with pytest.raises(MissionFileError, match="cannot write"):
            write_mission_file(tmp_path / "no" / "such" / f"dir{suffix}", [])
        assert not path.exists()
    with pytest.raises(MissionFileError, match="int32"):
        write_mission_file(tmp_path / "x.waypoints", [MissionItem(0, 6, 16, x=2**31)])
    with pytest.raises(MissionFileError, match=r"x.plan: item 0 \(MAV_CMD_DO_JUMP\) jumps to item 3"):
        write_mission_file(tmp_path / "x.plan", [MissionItem(0, 2, JUMP, param1=3)])
    assert not list(tmp_path.glob("x.*"))


# --- gcs mission upload / download and gcs fly, with a stand-in vehicle session ---------------------------------

class FakeSession:
    """What the gcs commands use of a Session: the context, the target ids and the last messages."""

    def __init__(self, messages=(), mode="disarmed"):
        self.messages = {m.get_type(): m for m in messages}
        self.mode, self.conn, self.target_system, self.target_component = mode, None, 1, 1

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return None

    def latest(self, kind):
        return self.messages.get(kind)


@pytest.fixture
def vehicle(monkeypatch):
    """A stand-in vehicle: ``vehicle.uploaded`` is what gcs uploaded, ``vehicle.mission`` what it downloads."""
    from ground_station import mission_client

    state = types.SimpleNamespace(uploaded=None, mission=[], session=FakeSession())

    class Client:
        def __init__(self, *args):
            pass

        def upload(self, items, progress=None):
            state.uploaded = list(items)
            raise TimeoutError("the stand-in vehicle stops here")  # gcs fly then ends (exit 1) before arming

        def download(self, progress=None):
            return list(state.mission)

    monkeypatch.setattr(mission_client, "MissionClient", Client)
    monkeypatch.setattr(cli, "_session", lambda args, tlog=None: state.session)
    return state


QGC_TEXT = ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t34.577822\t-112.469101\t584.380005\t1\n"
            "1\t0\t3\t22\t20\t0\t0\t0\t0\t0\t30\t1\n2\t0\t3\t16\t0\t0\t0\t0\t34.469587\t-112.534801\t90\t1\n")


@pytest.mark.parametrize("action", [["mission", "upload"], ["fly"]])
@pytest.mark.timeout(10)
def test_upload_and_fly_leave_the_home_item_out(tmp_path, vehicle, action):
    path = tmp_path / "qgc.waypoints"
    path.write_text(QGC_TEXT)
    cli.main([*action, str(path), *(["--log", str(tmp_path / "f.tlog")] if action == ["fly"] else [])])
    assert [(it.seq, it.command, it.z) for it in vehicle.uploaded] == [(0, 22, 30.0), (1, 16, 90.0)]


@pytest.mark.timeout(10)
def test_upload_of_the_documented_plan(tmp_path, vehicle):
    cli.main(["mission", "upload", str(write_json(tmp_path, QGC_DOCUMENTED_PLAN))])
    assert [(it.seq, it.command, it.x, it.z) for it in vehicle.uploaded] == [(0, 22, 473985099, 50.0)]


@pytest.mark.timeout(10)
def test_a_refused_file_uploads_nothing(tmp_path, vehicle, capsys):
    fenced = plan(simple(), rally={"points": [[47.3976, 8.5509, 50]], "version": 2})
    path = write_json(tmp_path, fenced)
    assert cli.main(["mission", "upload", str(path)]) == cli.EXIT_BAD_INPUT
    assert vehicle.uploaded is None and f"{path}: rallyPoints holds 1 points" in capsys.readouterr().err


@pytest.mark.parametrize(("messages", "mode", "home"), [
    ([home_position((47.1, 8.25, 401.5))], "armed", [47.1, 8.25, 401.5]),
    ([mavlink.MAVLink_global_position_int_message(0, 471000000, 82500000, 399250, 0, 0, 0, 0, 0)], "disarmed",
     [47.1, 8.25, 399.25]),  # disarmed: where it stands is where it will arm
    ([mavlink.MAVLink_global_position_int_message(0, 471000000, 82500000, 399250, 0, 0, 0, 0, 0)], "mission",
     [None, None, None]),  # flying without a HOME_POSITION seen: its position is not its home
    ([], "disarmed", [None, None, None]),
])
@pytest.mark.timeout(10)
def test_download_writes_the_vehicles_home(tmp_path, vehicle, messages, mode, home):
    vehicle.session = FakeSession(messages, mode)
    vehicle.mission = [MissionItem(0, REL_INT, WP, current=1, param4=math.nan, x=float_to_xy(REL_INT, 47.1001),
                                   y=float_to_xy(REL_INT, 8.25), z=5.0)]
    out = tmp_path / "down.plan"
    assert cli.main(["mission", "download", str(out)]) == 0
    assert json.loads(out.read_text())["mission"]["plannedHomePosition"] == home
    assert read_mission(out).items == tuple(vehicle.mission)
    wpl = tmp_path / "down.waypoints"
    assert cli.main(["mission", "download", str(wpl)]) == 0
    assert read_mission(wpl) == Mission(tuple(vehicle.mission), tuple(home) if home[0] is not None else None)
