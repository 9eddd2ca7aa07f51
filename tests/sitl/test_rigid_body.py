import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from flightstack.model.attitude import quat_from_euler
from flightstack.model.mixer import Mixer
from flightstack.params import VehicleParams
from sitl.environment import Environment
from sitl.layout import pack_constants
from sitl.physics import body_derivative, plant_wrench

P = VehicleParams()
CONSTS = pack_constants(P, Environment(), (2e-5, 0.1, 1e-3))
speeds = st.lists(st.floats(0.0, P.omega_max_rad_s), min_size=4, max_size=4).map(np.array)


@given(speeds)
def test_plant_wrench_equals_eq_1_10(omega):
    F, tx, ty, tz = plant_wrench(omega, CONSTS)
    F_ref, tau_ref = Mixer(P).wrench(omega**2)
    assert F == pytest.approx(F_ref, rel=1e-12, abs=1e-15)
    assert np.allclose([tx, ty, tz], tau_ref, rtol=1e-12, atol=1e-15)


@given(speeds, st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), st.floats(-3.0, 3.0))
def test_translational_dynamics_is_eq_1_5(omega, phi, theta, psi):
    x = np.zeros(17)
    x[6:10] = quat_from_euler(np.array([phi, theta, psi]))
    out = np.empty(13)
    body_derivative(x, omega, CONSTS, np.zeros(3), out)
    F = P.thrust_coeff_n_s2 * float(np.sum(omega**2))
    m, g = P.mass_kg, P.gravity_m_s2
    expected = np.array(
        [F * np.sin(theta) / m, -F * np.cos(theta) * np.sin(phi) / m, F * np.cos(theta) * np.cos(phi) / m - g]
    )
    assert np.allclose(out[3:6], expected, atol=1e-12)


def test_euler_equation_gyroscopic_term():
    x = np.zeros(17)
    x[6] = 1.0
    x[10:13] = [1.0, 2.0, 3.0]
    out = np.empty(13)
    body_derivative(x, np.zeros(4), CONSTS, np.zeros(3), out)
    J = P.inertia_kg_m2
    assert np.allclose(out[10:13], np.linalg.solve(J, -np.cross(x[10:13], J @ x[10:13])))
