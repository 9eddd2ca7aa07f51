"""Performance table of the flight stack: ``python -m benchmarks.run``.

Each figure is the median over repeated runs on this machine, after a warm-up (JIT
compile or cache load excluded). Timings are measurements, never test assertions.

Rows:
* plant step: one ``Plant.step`` of 1 ms simulated time, the rotor command changing
  every 4 ms (a 250 Hz controller) or held (steady);
* plant, 4 ms call: one ``Plant.step`` over a whole 250 Hz control period;
* plant interpreted: the same kernels run by the Python interpreter
  (NUMBA_DISABLE_JIT=1, in a subprocess), the alternative to compiling;
* rigid-body derivative, three ways: compiled (timed inside a compiled loop, so without
  call overhead), the same plain-float code interpreted, and written with numpy
  3-vector operations: the alternatives the plant's implementation was chosen from;
* flatness map, trajectory sample and mixer: one call each;
* planning: ``plan(...)`` for the ``spiral`` scenario (129 waypoints) and for a seeded
  50-waypoint random walk, with each planner at its fastest feasible plan (the searches
  included), best of three; then one ``sample(t)`` call on each planned trajectory, and
  the cost per time of a vectorized call with 10 000 times;
* link: one tick's MAVLink traffic encoded and decoded in process (no sockets), frame
  conversions included: sitl to vehicle HIL_SENSOR + ODOMETRY (from and to ``SensorData``),
  vehicle to sitl HIL_ACTUATOR_CONTROLS (from and to rotor commands), through the stack's
  ``HilLink`` (the compiled codec) and, before it, through pymavlink's messages;
* lockstep: ``spiral`` (successive, 250 Hz) flown through ``sitl serve`` and
  ``flightstack run`` as two processes on loopback, on one CPU: real-time factor, the wall
  time per tick above the in-process loop's (the link's overhead), the vehicle's median
  stage times in that flight, and beside them a raw blocking UDP round trip between two
  processes;
* the demo mission: planning ``gcs demo``'s 132 items and computing their references,
  what the vehicle does in the tick that receives the mission's last item;
* control step: one tick of each controller's pipeline (estimate, delay-compensation
  predictor, reference lookup, control law, mixer) inside the in-process closed loop on
  ``spiral`` at 4 m/s with sensor noise, median and 99th percentile over the run, and that
  run's real-time factor (plant, sensors and logging included); the references are
  computed once per run in one vectorized pass (trajectory sample and flatness map), whose
  cost is shown per tick as its own row; and each stage of a tick alone (estimate,
  delay-compensation predictor, control law, per controller, and the mixer), compiled and then
  the same code interpreted (NUMBA_DISABLE_JIT=1, in a subprocess);
* kernels: the first call of every controller's compiled kernels, and of the HIL link's codec,
  in a new process, with numba's cache empty (the compile a new install pays once) and
  loaded from it;
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np


def _median_us(fn, number: int, repeat: int = 5) -> float:
    fn()
    runs = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        runs.append((time.perf_counter() - t0) / number * 1e6)
    return statistics.median(runs)


def plant_rows(steps: int) -> dict[str, float]:
    from flightstack.params import VehicleParams
    from sitl.plant import Plant

    p = VehicleParams()
    wh = p.omega_hover_rad_s
    cmds = [np.full(4, wh) * (1 + 0.01 * np.sin(0.1 * k + np.arange(4))) for k in range(steps)]
    plant = Plant(p)

    def changing():
        plant.reset(pos=(0.0, 0.0, 100.0), rotor_speed=[wh] * 4)
        for k in range(steps):
            plant.step(cmds[k // 4], 1000)

    def steady():
        plant.reset(pos=(0.0, 0.0, 100.0), rotor_speed=[wh] * 4)
        for _ in range(steps):
            plant.step(cmds[0], 1000)

    def per_period():
        plant.reset(pos=(0.0, 0.0, 100.0), rotor_speed=[wh] * 4)
        for k in range(steps // 4):
            plant.step(cmds[k], 4000)

    us_change = _median_us(changing, 1) / steps
    us_steady = _median_us(steady, 1) / steps
    us_period = _median_us(per_period, 1) / (steps // 4)
    return {
        "plant_step_1ms_us": us_change,
        "plant_step_1ms_steady_us": us_steady,
        "plant_step_4ms_us": us_period,
        "plant_real_time_factor": 1000.0 / us_change,
        "plant_real_time_factor_4ms_calls": 4000.0 / us_period,
    }


def model_rows() -> dict[str, float]:
    from flightstack.model.flatness import FlatnessMap
    from flightstack.model.mixer import Mixer
    from flightstack.params import VehicleParams
    from flightstack.trajectory.analytic import Sinusoid

    p = VehicleParams()
    fm, mixer, traj = FlatnessMap(p), Mixer(p), Sinusoid()
    sample = traj.sample(0.7)
    torque = np.array([0.01, -0.02, 0.003])
    return {
        "flatness_us": _median_us(lambda: fm.reference(sample), 5000),
        "trajectory_sample_us": _median_us(lambda: traj.sample(0.7), 5000),
        "mixer_allocate_us": _median_us(lambda: mixer.allocate(5.0, torque), 5000),
    }


def random_walk_waypoints(n: int = 50, seed: int = 0) -> np.ndarray:
    """A seeded 3D walk: n waypoints 2..6 m apart, turning freely, z kept in [1, 10] m."""
    rng = np.random.default_rng(seed)
    pts = [np.array([0.0, 0.0, 2.0])]
    for _ in range(n - 1):
        d = rng.normal(size=3) * [1.0, 1.0, 0.3]
        step = pts[-1] + d / np.linalg.norm(d) * rng.uniform(2.0, 6.0)
        step[2] = 1.0 + abs((step[2] - 1.0 + 9.0) % 18.0 - 9.0)  # reflect into [1, 10]
        pts.append(step)
    return np.array(pts)


def planning_rows(repeat: int) -> dict[str, float]:
    from flightstack.mission.scenarios import load_scenario
    from flightstack.params import VehicleParams
    from flightstack.trajectory.planning import PLANNERS, plan

    p = VehicleParams()
    paths = {"spiral": load_scenario("spiral")[1].positions, "walk50": random_walk_waypoints()}
    rows: dict[str, float] = {}
    for path_name, pts in paths.items():
        for planner in PLANNERS:
            runs = []
            for _ in range(repeat):
                t0 = time.perf_counter()
                result = plan(planner, pts, p)
                runs.append(time.perf_counter() - t0)
            rows[f"plan_{planner}_{path_name}_s"] = min(runs)
            if path_name == "spiral":
                traj = result.trajectory
                rows[f"sample_{planner}_us"] = _median_us(lambda traj=traj: traj.sample(0.37 * traj.duration), 500)
                many = np.linspace(0.0, traj.duration, 10_000)
                rows[f"sample_many_{planner}_us"] = _median_us(lambda traj=traj, t=many: traj.sample(t), 3) / len(many)
    return rows


def control_rows() -> dict[str, float]:
    from flightstack.control.pipeline import ReferenceTable
    from flightstack.control.registry import CONTROLLERS
    from flightstack.mission.scenarios import thesis_flights
    from flightstack.model.flatness import FlatnessMap
    from flightstack.params import VehicleParams
    from sitl.batch import run_closed_loop

    p = VehicleParams()
    traj = thesis_flights(p)["spiral4"]
    rows: dict[str, float] = {}
    for name in CONTROLLERS:
        s = run_closed_loop(name, traj, p).summary()
        rows[f"step_{name}_median_us"] = s["step_us_median"]
        rows[f"step_{name}_p99_us"] = s["step_us_p99"]
        rows[f"loop_{name}_rtf"] = s["real_time_factor"]
    rows.update(stage_rows())
    t0 = time.perf_counter()
    table = ReferenceTable(traj, FlatnessMap(p), 250.0)
    rows["reference_table_per_tick_us"] = (time.perf_counter() - t0) / len(table) * 1e6
    return rows


def stage_rows() -> dict[str, float]:
    """Each stage of a tick alone, per controller, and the mixer (also run interpreted: ``interpreted_stage_rows``)."""
    from flightstack.control.pipeline import ControlPipeline
    from flightstack.control.registry import CONTROLLERS, make_controller
    from flightstack.mission.scenarios import thesis_flights
    from flightstack.params import VehicleParams
    from sitl.world import World

    p = VehicleParams()
    traj = thesis_flights(p)["spiral4"]
    world = World(p, traj.sample(1.0).pos)
    m = world.sample()  # one measurement, as a tick gets it
    rows: dict[str, float] = {}
    for name in CONTROLLERS:
        pipe = ControlPipeline.following(make_controller(name, p, 250.0), traj)
        c, e = pipe.controller, pipe.estimator
        pipe.reset(e.estimate(m))
        state, ref = e.estimate(m), pipe.references.at(1.004)
        rows[f"stage_{name}_estimate_us"] = _median_us(lambda e=e: e.estimate(m), 1000)
        rows[f"stage_{name}_predict_us"] = _median_us(lambda e=e, x=state, u=pipe.applied: e.predict(x, u, 0.004), 1000)
        rows[f"stage_{name}_control_us"] = _median_us(lambda c=c, x=state, r=ref: c.control(x, r), 1000)
    rows["stage_mixer_us"] = _median_us(lambda: pipe.mixer.allocate(p.weight_n, np.array([0.01, -0.01, 0.002])), 2000)
    return rows


def interpreted_stage_rows() -> dict[str, float]:
    """``stage_rows`` with NUMBA_DISABLE_JIT=1 (in a subprocess): the same kernels run by the interpreter, the
    "before" of compiling the vehicle's tick (keys ``..._interpreted_us``)."""
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1"}
    code = "import json; from benchmarks.run import stage_rows; print(json.dumps(stage_rows()))"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=600, check=True)
    rows = json.loads(out.stdout.strip().splitlines()[-1])
    return {key.replace("_us", "_interpreted_us"): value for key, value in rows.items()}


_WARM_UPS = {"vehicle": "from flightstack.control.registry import warm_up",
             "link": "from flightstack.link.hil_codec import warm as warm_up"}
"""what ``compile_rows`` times: the vehicle's kernels (every controller, its estimator and the mixer) and the HIL
link's codec (both ends load it)"""


def compile_rows() -> dict[str, float]:
    """The first-call cost of each set of kernels in ``_WARM_UPS`` with numba's cache empty (a new temporary
    ``NUMBA_CACHE_DIR``) and then loaded from it, each in a new process; the imports (and, for the vehicle, the
    controller designs) the two share are in both."""
    rows = {}
    for what, warm_up in _WARM_UPS.items():
        code = f"import time; t = time.perf_counter(); {warm_up}; warm_up(); print(time.perf_counter() - t)"
        with tempfile.TemporaryDirectory() as cache:
            env = {**os.environ, "NUMBA_CACHE_DIR": cache}
            for key in (f"{what}_kernels_cold_s", f"{what}_kernels_cached_s"):
                out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                                     timeout=600, check=True)
                rows[key] = float(out.stdout.strip().splitlines()[-1])
    return rows


def link_rows() -> dict[str, float]:
    """One tick's HIL traffic both ways, in process: through the stack's link (``HilLink``: the compiled codec
    for the four HIL messages) and, the before, through pymavlink's messages with the same conversions."""
    from flightstack.estimation.noise import SensorNoise
    from flightstack.link import hil_codec
    from flightstack.link.hil import (
        HilLink,
        actuator_message,
        new_link,
        odometry_covariances,
        rotor_command,
        sensor_data,
        sensor_messages,
    )
    from flightstack.messages import SensorData
    from flightstack.model.attitude import quat_from_euler

    hil_codec.warm()
    covariances = odometry_covariances(SensorNoise())
    sample = SensorData(123_456, np.array([0.01, -0.02, 0.3]), np.array([0.5, -0.4, 9.7]), np.array([1.0, 2.0, 3.0]),
                        np.array([1.0, -2.0, 0.5]), quat_from_euler(np.array([0.1, -0.2, 0.7])),
                        np.array([0.2, -0.1, 0.05]))
    rotors = np.array([200.0, 210.0, 190.0, 205.0])
    sitl, vehicle = new_link(1, 200), new_link(1, 1)

    def down_pymavlink():
        hil, odo = sensor_messages(sample, covariances)
        a, b = vehicle.parse_buffer(hil.pack(sitl) + odo.pack(sitl))
        return sensor_data(a, b)

    def up_pymavlink():
        (msg,) = sitl.parse_buffer(actuator_message(rotors, 296.2, 123_456, armed=True, lockstep=True).pack(vehicle))
        return rotor_command(msg, 296.2)

    sitl_end, vehicle_end = HilLink(1, 200), HilLink(1, 1)

    def down():
        a, b = vehicle_end.parse(sitl_end.sensors(sample, covariances))
        return sensor_data(a, b)

    def up():
        (msg,) = sitl_end.parse(vehicle_end.actuators(rotors, 296.2, 123_456, armed=True, lockstep=True))
        return rotor_command(msg, 296.2)

    return {"link_down_us": _median_us(down, 2000), "link_up_us": _median_us(up, 2000),
            "link_down_pymavlink_us": _median_us(down_pymavlink, 2000),
            "link_up_pymavlink_us": _median_us(up_pymavlink, 2000)}


def udp_round_trip_us(cpus: tuple[int, int], n: int = 5000) -> float:
    """A blocking UDP round trip of a 200-byte datagram between two processes on loopback (the floor of a
    lockstep hand-over pair), this process on ``cpus[0]`` and the echo on ``cpus[1]``."""
    import socket

    here, there = (socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(2))
    for s in (here, there):
        s.bind(("127.0.0.1", 0))
    mine = os.sched_getaffinity(0)
    os.sched_setaffinity(0, {cpus[0]})
    pid = os.fork()
    if pid == 0:  # the echo
        os.sched_setaffinity(0, {cpus[1]})
        for _ in range(n + 100):
            data, _ = there.recvfrom(2048)
            there.sendto(data, here.getsockname())
        os._exit(0)
    try:
        for k in range(n + 100):
            if k == 100:  # warmed up
                t0 = time.perf_counter()
            here.sendto(b"x" * 200, there.getsockname())
            here.recvfrom(2048)
        return (time.perf_counter() - t0) / n * 1e6
    finally:
        os.waitpid(pid, 0)
        os.sched_setaffinity(0, mine)
        here.close()
        there.close()


def _round_trips() -> dict[str, float]:
    cpus = sorted(os.sched_getaffinity(0))
    rows = {"udp_round_trip_one_cpu_us": udp_round_trip_us((cpus[0], cpus[0]))}
    rows["udp_round_trip_two_cpus_us"] = udp_round_trip_us((cpus[0], cpus[-1])) if len(cpus) > 1 else float("nan")
    return rows


def uploaded_mission_rows() -> dict[str, float]:
    """What the vehicle does in the tick that receives the last item of ``gcs demo``'s mission (132 items):
    plan it, then compute its references."""
    from flightstack.control.pipeline import ControlPipeline
    from flightstack.control.registry import make_controller
    from flightstack.mission.flight import FlightExecutive
    from flightstack.mission.semantics import plan_mission
    from flightstack.params import VehicleParams
    from ground_station.demo import demo_mission

    p, items = VehicleParams(), demo_mission()
    plans, tables = [], []
    for _ in range(3):
        pipeline = ControlPipeline(make_controller("successive", p, 250.0))
        executive = FlightExecutive(pipeline.table, pipeline.period_usec)
        t0 = time.perf_counter()
        planned = plan_mission(items, p, "spline", 2.0)
        t1 = time.perf_counter()
        executive.set_mission(planned)
        plans.append(t1 - t0)
        tables.append(time.perf_counter() - t1)
    return {"demo_mission_plan_s": min(plans), "demo_mission_references_s": min(tables)}


def lockstep_rows() -> dict[str, float]:
    from flightstack.mission.scenarios import load_scenario
    from flightstack.params import VehicleParams
    from flightstack.trajectory.planning import plan
    from sitl.batch import run_closed_loop
    from sitl.cli import lockstep_flight

    summary, _ = lockstep_flight("spiral", "successive", airborne=True)  # the in-process loop's flight
    p = VehicleParams()
    traj = plan("spline", load_scenario("spiral")[1].positions, p, speed_m_s=4.0).trajectory
    inproc = run_closed_loop("successive", traj, p)
    per_tick_two = summary["wall_s"] / summary["ticks"] * 1e6
    per_tick_one = inproc.wall_s / len(inproc.time_s) * 1e6
    return {"lockstep_rtf": summary["flown_s"] / summary["wall_s"], "lockstep_tick_us": per_tick_two,
            "link_overhead_per_tick_us": per_tick_two - per_tick_one, **_round_trips(),
            **{f"lockstep_stage_{k}_us": v["p50"] for k, v in summary["stages_us"].items()}}


def _numpy_body_derivative(x, omega, J, m, g, k, positions, yaw_sign, b):
    """The rigid-body derivative in numpy 3-vector style, measured as the alternative only."""
    f = k * omega**2
    F = f.sum()
    tau = (np.cross(positions, np.outer(f, [0.0, 0.0, 1.0])).sum(axis=0)
           + np.array([0.0, 0.0, yaw_sign @ (b * omega**2)]))
    q, w = x[6:10], x[10:13]
    z_body = np.array([2 * (q[1] * q[3] + q[0] * q[2]), 2 * (q[2] * q[3] - q[0] * q[1]),
                       1 - 2 * (q[1] ** 2 + q[2] ** 2)])
    acc = F * z_body / m - np.array([0.0, 0.0, g])
    qdot = 0.5 * np.array([-q[1:] @ w, *(q[0] * w + np.cross(q[1:], w))])
    wdot = (tau - np.cross(w, J * w)) / J
    return np.concatenate([x[3:6], acc, qdot, wdot])


def body_derivative_rows() -> dict[str, float]:
    from numba import njit

    from flightstack.params import VehicleParams
    from sitl.environment import Environment
    from sitl.layout import pack_constants, rotor_geometry
    from sitl.physics import body_derivative
    from sitl.plant import DEFAULT_GRID

    p = VehicleParams()
    consts = pack_constants(p, Environment(), DEFAULT_GRID)
    x = np.zeros(17)
    x[6:10] = [0.9, 0.1, -0.2, 0.37]
    x[10:13] = [0.3, -0.2, 0.5]
    omega, f_ext, out = np.full(4, 200.0), np.zeros(3), np.empty(13)

    @njit
    def compiled_loop(n, x, omega, consts, f_ext, out):
        for _ in range(n):
            body_derivative(x, omega, consts, f_ext, out)
            x[0] += out[0] * 1e-12  # keep the call from being optimized away

    n = 200_000
    compiled_loop(10, x, omega, consts, f_ext, out)
    compiled = _median_us(lambda: compiled_loop(n, x, omega, consts, f_ext, out), 1) / n
    positions, yaw_sign = rotor_geometry(p)
    J = np.diag(p.inertia_kg_m2)
    args = (x, omega, J, p.mass_kg, p.gravity_m_s2, p.thrust_coeff_n_s2, positions, yaw_sign, p.drag_coeff_nm_s2)
    return {
        "body_derivative_compiled_us": compiled,
        "body_derivative_interpreted_us": _median_us(
            lambda: body_derivative.py_func(x, omega, consts, f_ext, out), 2000
        ),
        "body_derivative_numpy_us": _median_us(lambda: _numpy_body_derivative(*args), 2000),
    }


def interpreted_plant_us() -> float:
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1"}
    code = "import json; from benchmarks.run import plant_rows; print(json.dumps(plant_rows(400)))"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=600, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])["plant_step_1ms_us"]


ROWS = [
    ("plant step, 1 ms, command changing at 250 Hz", "plant_step_1ms_us", "us"),
    ("plant step, 1 ms, command held", "plant_step_1ms_steady_us", "us"),
    ("plant step, one 4 ms control period per call", "plant_step_4ms_us", "us"),
    ("plant real-time factor (1 ms calls)", "plant_real_time_factor", "x"),
    ("plant real-time factor (4 ms calls)", "plant_real_time_factor_4ms_calls", "x"),
    ("plant step, 1 ms, interpreted (NUMBA_DISABLE_JIT=1)", "plant_step_1ms_interpreted_us", "us"),
    ("rigid-body derivative, compiled", "body_derivative_compiled_us", "us"),
    ("rigid-body derivative, plain floats interpreted", "body_derivative_interpreted_us", "us"),
    ("rigid-body derivative, numpy 3-vectors", "body_derivative_numpy_us", "us"),
    ("flatness map evaluation", "flatness_us", "us"),
    ("trajectory sample (analytic sinusoid)", "trajectory_sample_us", "us"),
    ("mixer allocation (prioritized, saturating)", "mixer_allocate_us", "us"),
    *[(f"plan {path}, {planner} (fastest feasible)", f"plan_{planner}_{path}_s", "s")
      for path, planner in itertools.product(("spiral", "walk50"), ("spline", "linear", "minsnap"))],
    *[(f"trajectory sample, {planner} on spiral, one time", f"sample_{planner}_us", "us")
      for planner in ("spline", "linear", "minsnap")],
    *[(f"trajectory sample, {planner} on spiral, per time of 10 000", f"sample_many_{planner}_us", "us")
      for planner in ("spline", "linear", "minsnap")],
    *[row for name in ("successive", "lqg", "feedback_lin", "geometric") for row in (
        (f"control step, {name}, median (spiral 4 m/s, noise)", f"step_{name}_median_us", "us"),
        (f"control step, {name}, 99th percentile", f"step_{name}_p99_us", "us"),
        (f"closed loop real-time factor, {name}", f"loop_{name}_rtf", "x"))],
    *[(f"control stage, {name}: {stage}", f"stage_{name}_{stage}_us", "us")
      for name in ("successive", "lqg", "feedback_lin", "geometric") for stage in ("estimate", "predict", "control")],
    ("control stage: mixer", "stage_mixer_us", "us"),
    *[(f"  the same, interpreted (NUMBA_DISABLE_JIT=1): {name} {stage}", f"stage_{name}_{stage}_interpreted_us", "us")
      for name in ("successive", "lqg", "feedback_lin", "geometric") for stage in ("estimate", "predict", "control")],
    ("  the same, interpreted: mixer", "stage_mixer_interpreted_us", "us"),
    ("vehicle kernels, first call with numba's cache empty", "vehicle_kernels_cold_s", "s"),
    ("vehicle kernels, first call loaded from the cache", "vehicle_kernels_cached_s", "s"),
    ("HIL link codec kernels, first call with numba's cache empty", "link_kernels_cold_s", "s"),
    ("HIL link codec kernels, first call loaded from the cache", "link_kernels_cached_s", "s"),
    ("reference table (sample + flatness, vectorized), per tick", "reference_table_per_tick_us", "us"),
    ("link, HIL_SENSOR + ODOMETRY out and decoded, pymavlink", "link_down_pymavlink_us", "us"),
    ("link, HIL_SENSOR + ODOMETRY out and decoded, compiled", "link_down_us", "us"),
    ("link, HIL_ACTUATOR_CONTROLS back and decoded, pymavlink", "link_up_pymavlink_us", "us"),
    ("link, HIL_ACTUATOR_CONTROLS back and decoded, compiled", "link_up_us", "us"),
    ("lockstep two processes, spiral 250 Hz: real-time factor", "lockstep_rtf", "x"),
    ("lockstep two processes: wall time per tick", "lockstep_tick_us", "us"),
    ("lockstep: wall time per tick above the in-process loop", "link_overhead_per_tick_us", "us"),
    *[(f"lockstep: vehicle stage {stage}, median", f"lockstep_stage_{stage}_us", "us")
      for stage in ("estimate", "predict", "reference", "control", "mixer", "link")],
    ("UDP round trip between two processes, one CPU", "udp_round_trip_one_cpu_us", "us"),
    ("UDP round trip between two processes, two CPUs", "udp_round_trip_two_cpus_us", "us"),
    ("gcs demo mission (132 items): plan, best of three", "demo_mission_plan_s", "s"),
    ("gcs demo mission: its references, best of three", "demo_mission_references_s", "s"),
]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.run", description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    parser.add_argument("--quick", action="store_true", help="fewer steps (for a smoke run)")
    args = parser.parse_args(argv)
    steps = 2000 if args.quick else 20000
    results = {**plant_rows(steps), **body_derivative_rows(), **model_rows(), **planning_rows(1 if args.quick else 3),
               **control_rows(), **link_rows(), **lockstep_rows(), **uploaded_mission_rows()}
    results["plant_step_1ms_interpreted_us"] = interpreted_plant_us()
    results.update(interpreted_stage_rows())
    results.update(compile_rows())
    if args.json:
        print(json.dumps(results, indent=2))
        return 0
    print(f"{'measurement':<54} {'value':>10}  unit")
    print("-" * 72)
    for label, key, unit in ROWS:
        print(f"{label:<54} {results[key]:>10.2f}  {unit}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
