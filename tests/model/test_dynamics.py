import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from flightstack.model.dynamics import euler_acc_from_torque, torque_from_euler, torque_thesis_form
from flightstack.params import VehicleParams

J = VehicleParams().inertia_kg_m2
vec = st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3).map(np.array)
euler = st.tuples(st.floats(-3.0, 3.0), st.floats(-1.4, 1.4), st.floats(-3.0, 3.0)).map(np.array)


@given(euler, vec, vec)
def test_forward_and_inverse_rotational_dynamics_agree(e, ed, edd):
    tau, _, _ = torque_from_euler(J, e, ed, edd)
    assert np.allclose(euler_acc_from_torque(J, e, ed, tau), edd, atol=1e-8)


def test_gyroscopic_term_is_kept():
    e, ed = np.array([0.1, 0.2, 0.3]), np.array([0.4, -0.5, 0.6])
    tau, omega, omega_dot = torque_from_euler(J, e, ed, np.zeros(3))
    assert np.allclose(tau, J @ omega_dot + np.cross(omega, J @ omega))
    assert np.linalg.norm(np.cross(omega, J @ omega)) > 1e-4


def test_thesis_form_differs_from_the_exact_torque():
    e, ed, edd = np.array([0.3, -0.4, 0.9]), np.array([0.5, -0.7, 1.1]), np.array([1.0, 2.0, -3.0])
    exact, _, _ = torque_from_euler(J, e, ed, edd)
    thesis, _, _ = torque_thesis_form(J, e, ed, edd)
    assert np.linalg.norm(exact - thesis) > 1e-3
