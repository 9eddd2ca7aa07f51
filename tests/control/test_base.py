"""The shared model step of the delay compensation, and the pipeline's timing."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from flightstack.control.base import model_accelerations, predict_state
from flightstack.control.pipeline import ControlPipeline
from flightstack.control.registry import CONTROLLERS, make_controller
from flightstack.messages import SensorData, State
from flightstack.model.attitude import quat_from_euler
from flightstack.params import VehicleParams
from flightstack.trajectory.analytic import Sinusoid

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


def test_registry_names_the_four_controllers():
    assert set(CONTROLLERS) == {"successive", "lqg", "feedback_lin", "geometric"}
    with pytest.raises(ValueError, match="unknown controller"):
        make_controller("pid", P, 250.0)


def measurement(t_usec, pos, vel=(0, 0, 0)):
    return SensorData(t_usec, np.zeros(3), np.array([0, 0, P.gravity_m_s2]), np.asarray(pos, float),
                      np.asarray(vel, float), quat_from_euler(np.zeros(3)), np.zeros(3))


def test_the_command_is_stamped_one_period_after_its_measurement_and_compensation_moves_the_estimate():
    traj = Sinusoid(duration=2.0)
    on = ControlPipeline.following(make_controller("successive", P, 250.0), traj, delay_compensation=True)
    off = ControlPipeline.following(make_controller("successive", P, 250.0), traj, delay_compensation=False)
    m = measurement(8000, traj.sample(0.008).pos, (3.0, 0.0, 0.0))
    a, b = on.tick(m), off.tick(m)
    assert a.time_usec == b.time_usec == 12000
    assert not np.allclose(a.rotor_speed, b.rotor_speed)  # the predicted estimate moved 12 mm east
    assert np.all(a.rotor_speed >= 0) and np.all(a.rotor_speed <= P.omega_max_rad_s)
