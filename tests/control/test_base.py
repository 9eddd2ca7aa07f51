"""The controllers by name, and the pipeline's stamping of its commands."""

import numpy as np
import pytest

from flightstack.control.pipeline import ControlPipeline
from flightstack.control.registry import CONTROLLERS, make_controller
from flightstack.messages import SensorData
from flightstack.model.attitude import quat_from_euler
from flightstack.params import VehicleParams
from flightstack.trajectory.analytic import Sinusoid

P = VehicleParams()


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
