"""The console commands as a user runs them (installed entry points, real processes)."""

import json
import os
import shutil
import subprocess
import sys

import pytest

TIMEOUT_S = 120


def run(*args):
    return subprocess.run([sys.executable, "-m", *args], capture_output=True, text=True, timeout=TIMEOUT_S, check=False)


def test_sitl_openloop_json_and_plot(tmp_path):
    png = tmp_path / "ol.png"
    proc = run("sitl.cli", "openloop", "--duration", "1.0", "--json", "--plot", str(png))
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["max_error_m"] < 0.01 and out["duration_s"] == pytest.approx(1.0)
    assert png.stat().st_size > 10_000


def test_sitl_openloop_refuses_bad_arguments(tmp_path):
    proc = run("sitl.cli", "openloop", "--rate", "-5")
    assert proc.returncode == 2 and "positive" in proc.stderr
    bad = tmp_path / "bad.toml"
    bad.write_text("[vehicle]\nmass_kg = 1\n")
    proc = run("sitl.cli", "openloop", "--config", str(bad))
    assert proc.returncode == 2 and "arm_length_m" in proc.stderr


def test_flightstack_params_module_entry():
    proc = run("flightstack", "params", "--json")
    assert proc.returncode == 0 and "omega_max_rad_s" in json.loads(proc.stdout)


@pytest.mark.parametrize("command", ["flightstack", "sitl", "gcs"])
def test_console_scripts_are_installed(command):
    exe = shutil.which(command) or shutil.which(command, path=str(__import__("pathlib").Path(sys.executable).parent))
    assert exe, f"{command} is not installed (pip install -e '.[test]')"
    proc = subprocess.run([exe, "--help"], capture_output=True, text=True, timeout=TIMEOUT_S, check=False)
    assert proc.returncode == 0 and "usage" in proc.stdout


PLAN_KEYS = {"duration_s", "length_m", "peak_speed_m_s", "peak_accel_m_s2", "peak_tilt_deg",
             "rotor_speed_min_rad_s", "rotor_speed_max_rad_s", "feasible"}


def test_plan_a_scenario_prints_the_figures_as_json_and_a_plot(tmp_path):
    png = tmp_path / "plan.png"
    proc = run("flightstack", "plan", "linear63", "--json", "--plot", str(png))
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert PLAN_KEYS <= out.keys() and out["feasible"] is True
    assert out["duration_s"] == pytest.approx(25.0) and out["length_m"] == pytest.approx(63.41, abs=5e-3)
    assert round(out["peak_speed_m_s"], 2) == 8.29  # the thesis's figure for this path in 25 s
    assert png.stat().st_size > 10_000


def test_plan_a_file_with_each_planner(tmp_path):
    wp = tmp_path / "square.waypoints"
    rows = [(0, 0, 1), (4, 0, 1), (4, 4, 2), (0, 4, 2)]
    wp.write_text("QGC WPL 110\n" + "".join(
        f"{i}\t0\t4\t16\t0\t0\t0\tnan\t{x}\t{y}\t{z}\t1\n" for i, (x, y, z) in enumerate(rows)))
    for planner in ("spline", "linear", "minsnap", "legs"):
        proc = run("flightstack", "plan", str(wp), "--planner", planner)
        assert proc.returncode == 0, proc.stderr
        assert "feasible           yes" in proc.stdout and "from arming to touchdown" in proc.stdout
        if planner != "legs":  # legs flies speeds, not times
            proc = run("flightstack", "plan", str(wp), "--planner", planner, "--time", "20")  # one trajectory
            assert proc.returncode == 0, proc.stderr
            assert "feasible           yes" in proc.stdout and "duration           20.00 s" in proc.stdout


@pytest.mark.parametrize("waypoints", [
    # a QGC / Mission Planner file: the home item, then global waypoints 4 m apart, 2 m above home
    ["0\t0\t3\t16\t0\t0\t0\tnan\t47.397742\t8.545594\t2\t1", "0\t0\t3\t16\t0\t0\t0\tnan\t47.397778\t8.545594\t2\t1",
     "0\t0\t3\t16\t0\t0\t0\tnan\t47.397778\t8.545647\t2\t1"],
    # a gcs download of a local mission: the home item, then local ENU waypoints
    ["0\t0\t4\t16\t0\t0\t0\tnan\t0\t0\t2\t1", "0\t0\t4\t16\t0\t0\t0\tnan\t4\t0\t2\t1",
     "0\t0\t4\t16\t0\t0\t0\tnan\t4\t4\t2\t1"],
])
def test_plan_takes_item_0_of_a_file_as_its_home(tmp_path, waypoints):
    """QGC's rule, as gcs mission upload and gcs fly apply it: a global item 0 is the home, not a waypoint."""
    wp = tmp_path / "qgc.waypoints"
    wp.write_text("\n".join(["QGC WPL 110", "0\t1\t0\t16\t0\t0\t0\t0\t47.397742\t8.545594\t488.0\t1", *waypoints])
                  + "\n")
    proc = run("flightstack", "plan", str(wp), "--planner", "linear", "--json")
    assert proc.returncode == 0, proc.stderr
    # 4 m, then 4 m: 3 waypoints, not 4
    assert json.loads(proc.stdout)["mission_length_m"] == pytest.approx(8.0, abs=0.05)


MISSION_LINES = [  # QGC's home line, then what a user's mission holds, every kind the vehicle flies or skips
    "0\t1\t0\t16\t0\t0\t0\t0\t47.397742\t8.545594\t488.0\t1",
    "1\t0\t3\t22\t0\t0\t0\tnan\t47.397742\t8.545594\t5\t1",  # NAV_TAKEOFF to 5 m
    "2\t0\t2\t178\t1\t3\t-1\t0\t0\t0\t0\t1",  # DO_CHANGE_SPEED 3 m/s
    "3\t0\t3\t16\t0\t1\t0\tnan\t47.39783\t8.545594\t5\t1",  # a waypoint 9.8 m north
    "4\t0\t3\t16\t2\t0\t0\tnan\t47.39783\t8.54572\t6\t1",  # 9.5 m east of it, hold 2 s
    "5\t0\t2\t206\t5\t0\t1\t0\t0\t0\t0\t1",  # DO_SET_CAM_TRIGG_DIST: skipped
    "6\t0\t3\t19\t3\t0\t0\tnan\t47.397742\t8.54572\t5\t1",  # NAV_LOITER_TIME 3 s
    "7\t0\t2\t20\t0\t0\t0\t0\t0\t0\t0\t1",  # RTL
]


def test_plan_a_mission_file_as_the_vehicle_flies_it(tmp_path):
    """Takeoff, speed, hold, loiter, a camera item and RTL: the vehicle's semantics and its executive, dry-run."""
    wp = tmp_path / "mission.waypoints"
    wp.write_text("\n".join(["QGC WPL 110", *MISSION_LINES]) + "\n")
    proc = run("flightstack", "plan", str(wp), "--json")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["feasible"] and out["end"] == "rtl" and out["items"] == 7 and out["planner"] == "legs"
    modes = [e["event"] for e in out["events"] if "seq" not in e]
    assert modes == ["armed", "takeoff", "hold", "mission", "hold", "rtl", "disarmed"]
    assert [e["seq"] for e in out["events"] if "seq" in e] == [2, 3, 5, 6]  # waypoints, the loiter, RTL at touchdown
    assert out["items_reached"] + out["items_done_when_current"] == 7  # takeoff, speed, camera: done when current
    assert out["peak_speed_m_s"] == pytest.approx(3.0, abs=0.01)  # the DO_CHANGE_SPEED's, not the default 2 m/s
    assert out["flight_s"] > out["mission_s"] + 2.0 + 3.0  # the mission holds 2 s and loiters 3 s, and more is flown
    assert "DO_SET_CAM_TRIGG_DIST" in " ".join(out["notes"])
    text = run("flightstack", "plan", str(wp), "--plot", str(tmp_path / "m.png"))
    assert text.returncode == 0 and "returns to launch at item 6" in text.stdout
    assert (tmp_path / "m.png").stat().st_size > 10_000


def test_plan_says_why_the_vehicle_would_refuse_a_mission(tmp_path):
    wp = tmp_path / "jump.waypoints"
    wp.write_text("\n".join(["QGC WPL 110", *MISSION_LINES[:4], "4\t0\t2\t177\t9\t1\t0\t0\t0\t0\t0\t1"]) + "\n")
    proc = run("flightstack", "plan", str(wp), "--json")
    assert proc.returncode == 1 and "refuses" in proc.stderr and "target" in json.loads(proc.stdout)["error"]
    proc = run("flightstack", "plan", str(wp), "--cubic")
    assert proc.returncode == 2 and "--cubic" in proc.stderr


def test_plan_refuses_a_time_too_short_with_the_shortest_feasible_time():
    proc = run("flightstack", "plan", "linear63", "--planner", "linear", "--time", "10")
    assert proc.returncode == 1
    assert "too short" in proc.stderr and "shortest feasible time is" in proc.stderr


@pytest.mark.parametrize("content, message, extra", [
    (None, "no such", ()),
    (b"\xff\xfe\x00garbage", "UTF-8", ()),
    (b"not a mission\n", "header", ()),
    (b"not a mission\n", "header", ("--time", "10")),
    # one trajectory through the waypoints in a time needs two different ones (a mission of one is flown)
    (b"QGC WPL 110\n0\t0\t4\t16\t0\t0\t0\tnan\t0\t0\t1\t1\n", "two", ("--time", "10")),
    (b"QGC WPL 110\n0\t0\t4\t16\t0\t0\t0\tnan\t0\t0\t1\t1\n1\t0\t4\t16\t0\t0\t0\tnan\t0\t0\t1\t1\n", "same",
     ("--time", "10")),
])
def test_plan_bad_files_get_a_clear_error(tmp_path, content, message, extra):
    path = tmp_path / "bad.waypoints"
    if content is not None:
        path.write_bytes(content)
    proc = run("flightstack", "plan", str(path), *extra)
    assert proc.returncode == 2, proc.stdout
    assert "bad.waypoints" in proc.stderr and message.lower() in proc.stderr.lower(), proc.stderr
    assert "Traceback" not in proc.stderr


def test_plan_answers_json_also_when_it_refuses(tmp_path):
    proc = run("flightstack", "plan", "linear63", "--planner", "linear", "--time", "10", "--json")
    out = json.loads(proc.stdout)
    assert proc.returncode == 1 and out["feasible"] is False and out["shortest_feasible_time_s"] > 10
    assert "too short" in out["error"]
    proc = run("flightstack", "plan", "linear63", "--planner", "linear", "--cubic", "--json")
    assert proc.returncode == 2 and "spline" in json.loads(proc.stdout)["error"]


def test_plan_reports_an_unwritable_plot_without_a_traceback(tmp_path):
    proc = run("flightstack", "plan", "linear63", "--plot", str(tmp_path / "missing" / "a.png"))
    assert proc.returncode == 2 and "cannot write the plot" in proc.stderr and "Traceback" not in proc.stderr
    assert "duration" in proc.stdout  # the plan itself is still printed


def test_sitl_run_prints_the_metrics_as_json(tmp_path):
    png = tmp_path / "run.png"
    proc = run("sitl.cli", "run", "--controller", "successive", "--scenario", "linear63", "--planner", "linear",
               "--time", "30", "--noise", "off", "--json", "--plot", str(png))
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert {"rmse_m", "max_error_m", "final_error_m", "saturation_fraction", "peak_tilt_deg", "completed"} <= set(out)
    assert out["completed"] is True and out["rmse_m"] < 0.01
    assert png.stat().st_size > 10_000


@pytest.mark.parametrize("args, message", [
    (["--controller", "pid"], "unknown controller"),
    (["--scenario", "moon"], "unknown scenario"),
    (["--rate", "0"], "positive"),
    (["--scenario", "linear63", "--planner", "linear", "--time", "5"], "refused"),
])
def test_sitl_run_refuses_bad_requests_clearly(args, message):
    proc = run("sitl.cli", "run", *args)
    assert proc.returncode in (1, 2) and message in proc.stderr and "Traceback" not in proc.stderr


def test_sitl_demo_flies_through_both_processes(tmp_path):
    """From a cold numba cache: both processes say they compile, and the flight is still flown."""
    cold = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "empty-numba-cache")}
    proc = subprocess.run([sys.executable, "-m", "sitl.cli", "demo", "--scenario", "linear63", "--json"],
                          capture_output=True, text=True, timeout=TIMEOUT_S, check=False, env=cold)
    assert proc.returncode == 0, proc.stderr
    assert "sitl serve: compiling the plant's kernels, first run only" in proc.stderr
    assert "flightstack run: compiling the vehicle's kernels, first run only" in proc.stderr
    # the link's kernels are the same file at both ends: whichever comes first compiles them, the other may load them
    assert any(f"{program}: compiling the HIL link's kernels, first run only" in proc.stderr
               for program in ("sitl serve", "flightstack run"))
    out = json.loads(proc.stdout)
    assert out["reason"] == "landed and disarmed" and out["rmse_m"] < 0.05 and out["ticks"] > 6000
    assert [e["event"].split(":")[0] for e in out["events"]][-1] == "touchdown"


@pytest.mark.parametrize("program", [("sitl.cli", "serve"), ("flightstack.cli", "run")])
def test_a_cpu_the_process_may_not_use_is_refused_by_name(program):
    proc = run(*program, "--cpu", "4096")
    assert proc.returncode == 2 and "--cpu 4096" in proc.stderr and "Traceback" not in proc.stderr


@pytest.mark.parametrize("flag", [["--speed", "3"], ["--time", "20"]])
def test_a_speed_or_time_that_would_be_ignored_is_refused(flag):
    """Waiting for a ground station, the vehicle has no mission of its own to fly at that speed or time."""
    proc = run("flightstack.cli", "run", *flag)
    assert proc.returncode == 2 and "DO_CHANGE_SPEED" in proc.stderr and "Traceback" not in proc.stderr


@pytest.mark.timeout(60)
def test_saved_parameters_load_at_start_except_those_given_on_the_command_line(tmp_path, capsys):
    """``flightstack run --config vehicle.toml`` loads vehicle.params.toml over the configuration; a flag wins and a
    bad entry is reported and skipped, the other values kept; MAV_SYS_ID becomes the links' system id."""
    import argparse

    from flightstack.cli import _ground_link
    from flightstack.config import Config

    config = tmp_path / "vehicle.toml"
    config.write_text("[loop]\ncontroller = \"successive\"\n")
    (tmp_path / "vehicle.params.toml").write_text(
        "[parameters]\nFLT_LAND_M_S = 0.3\nLOOP_CONTROLLER = 1\nNO_SUCH_PARAM = 2\nMAV_SYS_ID = 7\n")
    args = argparse.Namespace(gcs=["udp:127.0.0.1:9"], autostart=False, signing_key=None, require_signing=False,
                              config=str(config))
    vehicle = _vehicle()
    ground = _ground_link(args, vehicle, Config(), frozenset({"LOOP_CONTROLLER"}))
    try:
        said = capsys.readouterr().err
        assert ground.store.get("FLT_LAND_M_S") == pytest.approx(0.3)
        assert vehicle.executive.settings.land_speed_m_s == pytest.approx(0.3)  # in effect, not only stored
        assert ground.store.get("LOOP_CONTROLLER") == 0 and "LOOP_CONTROLLER = 1 skipped: given on the command" in said
        assert "NO_SUCH_PARAM" in said
        assert ground.system_id == 7 and ground.endpoint.mav(0).srcSystem == 7
        assert ground.params_path == tmp_path / "vehicle.params.toml"
    finally:
        ground.close()


def _vehicle():
    from flightstack.control.pipeline import ControlPipeline
    from flightstack.control.registry import make_controller
    from flightstack.mission.flight import FlightExecutive
    from flightstack.params import VehicleParams
    from flightstack.vehicle import Vehicle

    pipeline = ControlPipeline(make_controller("successive", VehicleParams(), 250.0))
    return Vehicle(pipeline, FlightExecutive(pipeline.table, pipeline.period_usec))
