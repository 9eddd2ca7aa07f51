"""The vehicle's compiled kernels (``flightstack/compiled.py``): one implementation, compiled or interpreted.

With ``NUMBA_DISABLE_JIT=1`` the same functions run as plain Python; whole flights of every controller must
then give the same positions and rotor commands as the compiled ones (to 1e-9, from rounding alone). The
written-out forms are checked against the general ones they replace on the hot path."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flightstack import compiled
from flightstack.control.registry import CONTROLLERS
from flightstack.model.attitude import euler_from_rotation, rotation_from_euler, rotation_from_quat
from flightstack.trajectory.analytic import Sinusoid
from sitl.batch import run_closed_loop

FLIGHT = """
import json
from flightstack.trajectory.analytic import Sinusoid
from sitl.batch import run_closed_loop
out = {}
for name in %r:
    r = run_closed_loop(name, Sinusoid(amplitude_m=(0.4, 0.3, 0.2), yaw_amplitude_rad=0.3, duration=%r),
                        settle_s=0.0)
    out[name] = {"pos": r.pos_m.tolist(), "rotor": r.rotor_cmd_rad_s.tolist()}
print(json.dumps(out))
"""
DURATION_S = 2.0


def _flights() -> dict:
    path = Sinusoid(amplitude_m=(0.4, 0.3, 0.2), yaw_amplitude_rad=0.3, duration=DURATION_S)
    return {name: run_closed_loop(name, path, settle_s=0.0) for name in CONTROLLERS}


@pytest.mark.timeout(180)
def test_every_controller_flies_the_same_flight_compiled_and_interpreted():
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1"}
    done = subprocess.run([sys.executable, "-c", FLIGHT % (tuple(CONTROLLERS), DURATION_S)], env=env,
                          capture_output=True, text=True, timeout=150, check=True)
    interpreted = json.loads(done.stdout)
    for name, r in _flights().items():
        pos, rotor = np.array(interpreted[name]["pos"]), np.array(interpreted[name]["rotor"])
        assert r.completed and pos.shape == r.pos_m.shape == (501, 3), name
        assert np.max(np.abs(pos - r.pos_m)) < 1e-9, name
        assert np.nanmax(np.abs(rotor - r.rotor_cmd_rad_s)) < 1e-6, name  # rad/s, of about 200
        assert np.ptp(r.pos_m[:, 0]) > 0.1, name  # it flew: the sinusoid moves it


_angle = st.floats(-3.0, 3.0)


@settings(max_examples=200, deadline=None)
@given(_angle, st.floats(-1.5, 1.5), _angle, st.floats(0.5, 2.0))
def test_the_written_out_quaternion_to_euler_is_the_rotation_matrix_path(phi, theta, psi, scale):
    """compiled.euler_from_quat (normalize, five entries of R) against euler_from_rotation(rotation_from_quat)."""
    R = rotation_from_euler(np.array([phi, theta, psi]))
    w = 0.5 * math.sqrt(max(1e-12, 1.0 + R[0, 0] + R[1, 1] + R[2, 2]))
    if w < 0.1:  # the simple branch below is poorly conditioned there; quat_from_euler covers all of it
        return
    q = scale * np.array([w, (R[2, 1] - R[1, 2]) / (4 * w), (R[0, 2] - R[2, 0]) / (4 * w), (R[1, 0] - R[0, 1]) / (4 * w)])
    out = np.empty(3)
    compiled.euler_from_quat(q, out)
    assert np.allclose(out, euler_from_rotation(rotation_from_quat(q)), atol=1e-12)


@settings(max_examples=200, deadline=None)
@given(_angle, _angle, _angle)
def test_the_written_out_rotation_is_rx_ry_rz(phi, theta, psi):
    out = np.empty((3, 3))
    compiled.rotation_from_euler(phi, theta, psi, out)
    assert np.allclose(out, rotation_from_euler(np.array([phi, theta, psi])), atol=1e-15)


def test_the_rate_map_reports_its_singularity_instead_of_dividing_by_zero():
    out = np.full(3, 7.0)
    assert not compiled.euler_rate_from_body_rate(np.array([0.0, math.pi / 2, 0.0]), np.ones(3), out)
    assert np.all(out == 7.0)  # untouched
    x = np.zeros(12)
    x[7] = math.pi / 2
    assert not compiled.predict(1.0, 9.81, np.eye(3), np.eye(3), x, 9.81, np.zeros(3), 0.004, np.empty(12))


def _signatures() -> dict[str, int]:
    return {name: len(f.signatures) for name, f in vars(compiled).items() if hasattr(f, "signatures")}


@pytest.mark.timeout(240)
def test_after_the_warm_up_a_whole_flight_of_each_controller_compiles_nothing():
    """``prepare_kernels`` runs before the vehicle opens its links: every type a flight passes the kernels must
    be among those it compiled, or a cold cache would compile in a tick (a second or more of silence)."""
    from flightstack.control.pipeline import ControlPipeline
    from flightstack.control.registry import make_controller, warm_up
    from flightstack.estimation.noise import SensorNoise
    from flightstack.mission.flight import FlightExecutive, single_leg_mission
    from flightstack.params import VehicleParams
    from flightstack.trajectory.planning import plan
    from flightstack.vehicle import Vehicle
    from sitl.world import World

    warm_up()
    before = _signatures()
    entries = ("euler_from_quat", "euler_rate_from_body_rate", "predict", "allocate", "successive_law", "lqg_law",
               "feedback_lin_law", "geometric_law")
    assert all(before[name] >= 1 for name in entries), before  # compiled (or loaded) by the warm-up
    p = VehicleParams()
    waypoints = np.array([[0.0, 0.0, 1.0], [1.0, 1.0, 1.5]])
    for name in CONTROLLERS:
        pipeline = ControlPipeline(make_controller(name, p, 250.0))
        executive = FlightExecutive(pipeline.table, pipeline.period_usec, None, autostart=True,
                                    mission=single_leg_mission(plan("spline", waypoints, p).trajectory, waypoints))
        vehicle = Vehicle(pipeline, executive)
        world = World(p, (0.0, 0.0, 0.0), 0.0, noise=SensorNoise(), seed=4)
        for _ in range(40 * 250):  # takeoff, the leg, the hover and the landing
            m = world.sample()
            out = vehicle.tick(m, vehicle.estimate(m))
            world.advance(pipeline.period_usec, out.rotor_speed)
            if executive.finished:
                break
        assert executive.finished, name
    assert _signatures() == before
