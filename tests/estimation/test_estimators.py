"""The estimator stage: the model step of the delay compensation, what the pipeline tells the estimator,
and one estimate per sample that the executive and the controller share."""

from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from flightstack.control.base import Controller
from flightstack.control.pipeline import ControlPipeline
from flightstack.control.registry import make_controller
from flightstack.estimation.base import model_accelerations, predict_state
from flightstack.estimation.direct import DirectEstimator
from flightstack.estimation.hover_kalman import KalmanEstimator
from flightstack.estimation.noise import SensorNoise
from flightstack.messages import SensorData, State
from flightstack.mission.flight import FlightExecutive, single_leg_mission
from flightstack.model.attitude import quat_from_euler
from flightstack.params import VehicleParams
from flightstack.trajectory.analytic import Sinusoid
from flightstack.trajectory.planning import plan
from flightstack.vehicle import Vehicle
from sitl.world import World

P = VehicleParams()
STATE = State(0, np.array([1.0, 2.0, 3.0]), np.array([2.0, -1.0, 0.5]), np.array([0.3, -0.2, 0.7]),
              np.array([0.5, 0.4, -0.3]), np.zeros(3))
WRENCH = (6.0, np.array([0.004, -0.003, 0.002]))


def fine(state, wrench, dt):
    def rhs(_, x):
        s = State(0, x[0:3], x[3:6], x[6:9], x[9:12], np.zeros(3))
        acc, eta_acc = model_accelerations(P, s, wrench)
        return np.concatenate([x[3:6], acc, x[9:12], eta_acc])

    x0 = np.concatenate([state.pos, state.vel, state.euler, state.euler_rate])
    return solve_ivp(rhs, (0, dt), x0, rtol=1e-12, atol=1e-12).y[:, -1]


def test_the_one_period_step_is_accurate_far_below_the_sensor_noise():
    """Second-order Taylor step: positions and angles to O(dt^3), velocities and rates to O(dt^2)."""
    errs = {}
    for dt in (0.004, 0.002):
        p = predict_state(P, STATE, WRENCH, dt)
        d = np.abs(np.concatenate([p.pos, p.vel, p.euler, p.euler_rate]) - fine(STATE, WRENCH, dt))
        errs[dt] = [d[0:3].max(), d[3:6].max(), d[6:9].max(), d[9:12].max()]
    pos, vel, ang, rate = errs[0.004]
    assert pos < 1e-6 and ang < 1e-6  # against 1 cm and 0.5 degree of sensor noise
    assert vel < 1e-4 and rate < 1e-4  # against 5 cm/s and 0.01 rad/s
    ratios = np.array(errs[0.004]) / np.array(errs[0.002])
    assert 6.0 < ratios[0] < 10.0 and 6.0 < ratios[2] < 10.0  # third order: 8x per halving
    assert 3.0 < ratios[1] < 5.0 and 3.0 < ratios[3] < 5.0  # second order: 4x


def test_hover_stays_hover():
    s = State(0, np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3))
    p = predict_state(P, s, (P.weight_n, np.zeros(3)), 0.004)
    assert np.allclose(p.pos, 0) and np.allclose(p.vel, 0) and p.time_usec == 4000


def test_the_step_uses_the_mass_the_state_carries():
    heavy = replace(STATE, mass_kg=1.5 * P.mass_kg)
    dt, g = 0.004, np.array([0.0, 0.0, P.gravity_m_s2])
    light, moved = predict_state(P, STATE, WRENCH, dt), predict_state(P, heavy, WRENCH, dt)
    thrust_acc = (light.vel - STATE.vel) / dt + g  # F / m R e_z
    assert np.allclose((moved.vel - STATE.vel) / dt + g, thrust_acc / 1.5, rtol=1e-12)
    assert np.array_equal(moved.euler, light.euler) and moved.mass_kg == heavy.mass_kg


class _Greedy(Controller):
    """Asks for twice what the rotors can give, and a yaw torque."""

    name = "greedy"

    def control(self, state, reference):
        return 8.0 * self.params.f_max_n, np.array([0.0, 0.0, 0.05])


class _Told(DirectEstimator):
    def __init__(self, params, period_s):
        super().__init__(params, period_s)
        self.told, self.steps = [], 0

    def estimate(self, measurement):
        self.steps += 1
        return super().estimate(measurement)

    def applied(self, time_usec, wrench, reference):
        self.told.append((time_usec, wrench, reference))


def _measurement(t_usec, pos=(0.0, 0.0, 1.0)):
    return SensorData(t_usec, np.zeros(3), np.array([0, 0, P.gravity_m_s2]), np.asarray(pos, float), np.zeros(3),
                      quat_from_euler(np.zeros(3)), np.zeros(3))


def test_the_estimator_is_told_what_the_mixer_applied_with_the_reference_aimed_at():
    ctrl = _Greedy(P, 250.0)
    ctrl.estimator = lambda: _Told(P, ctrl.period_s)
    pipeline = ControlPipeline.following(ctrl, Sinusoid(duration=1.0))
    told = pipeline.estimator
    cmd = pipeline.tick(_measurement(8000))
    (time_usec, (thrust, torque), reference), = told.told
    assert time_usec == cmd.time_usec == 12000 and told.steps == 1
    assert thrust == pytest.approx(4.0 * P.f_max_n) and thrust == cmd.thrust  # the mixer's, not the request
    assert np.array_equal(torque, cmd.torque)
    assert reference is pipeline.references.at(0.012)
    assert pipeline.applied == (cmd.thrust, cmd.torque)


def test_each_controller_makes_the_estimator_its_design_assumes_and_a_new_controller_a_new_one():
    pipeline = ControlPipeline(make_controller("successive", P, 250.0))
    first = pipeline.estimator
    assert type(first) is DirectEstimator and first.mass_gain is None
    pipeline.controller = make_controller("lqg", P, 250.0)
    assert isinstance(pipeline.estimator, KalmanEstimator)
    pipeline.controller = make_controller("feedback_lin", P, 250.0, mass_tau_s=1.0)
    assert type(pipeline.estimator) is DirectEstimator and pipeline.estimator.mass_gain is not None
    pipeline.controller = make_controller("successive", P, 250.0)
    assert pipeline.estimator is not first


@pytest.mark.timeout(120)
def test_in_flight_the_executive_and_the_controller_see_the_one_estimate_of_each_sample():
    """An LQG flight from the ground: on the ground the executive sees the measurement read directly; from
    takeoff on, the Kalman filter's estimate, the very one the controller gets (delay compensation off, so
    nothing comes between), one filter step per sample."""
    waypoints = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 1.0]])
    pipeline = ControlPipeline(make_controller("lqg", P, 250.0), delay_compensation=False)
    executive = FlightExecutive(pipeline.table, pipeline.period_usec, None, autostart=True,
                                mission=single_leg_mission(plan("spline", waypoints, P).trajectory, waypoints))
    vehicle = Vehicle(pipeline, executive)
    seen, controlled, apart = [], [], []
    update, control = executive.update, pipeline.controller.control

    def seen_by_executive(state, time_usec):
        seen.append(state)
        return update(state, time_usec)

    def seen_by_controller(state, reference):
        controlled.append(state)
        return control(state, reference)

    executive.update, pipeline.controller.control = seen_by_executive, seen_by_controller
    world = World(P, (0.0, 0.0, 0.0), 0.0, noise=SensorNoise(), seed=2)
    flying = 0
    for _ in range(4 * 250):
        m = world.sample()
        estimate = vehicle.estimate(m)
        out = vehicle.tick(m, estimate)
        assert seen[-1] is estimate
        if out.mode.airborne:
            flying += 1
            assert controlled[-1] is estimate and pipeline.estimator.filter.time_usec == m.time_usec
            apart.append(np.linalg.norm(estimate.pos - m.pos))
        world.advance(pipeline.period_usec, out.rotor_speed)
    assert flying > 900 and len(controlled) == flying
    # the executive saw the filter's estimate, not the measurement (1 cm of noise per axis): apart by mm
    assert apart[0] == 0.0 and 1e-3 < np.mean(apart[1:]) < 0.02


def test_the_applied_history_gives_the_wrench_in_force_and_keeps_only_what_is_still_asked_for():
    from flightstack.estimation.base import AppliedHistory

    h = AppliedHistory((1.0, np.zeros(3)))
    assert h.at(0)[0] == 1.0  # before any report: the start's
    for t, f in ((4000, 2.0), (8000, 3.0), (12000, 4.0)):
        h.record(t, (f, np.zeros(3)))
    assert h.at(3999)[0] == 1.0 and h.at(4000)[0] == 2.0 and h.at(11999)[0] == 3.0
    assert len(h._records) == 2  # the one at 4000 us is no longer asked for
    h.start()
    assert h.at(20000)[0] == 1.0  # records forgotten, the start's wrench kept
    h.start((5.0, np.ones(3)))
    assert h.at(0)[0] == 5.0 and np.array_equal(h.at(0)[1], np.ones(3))
