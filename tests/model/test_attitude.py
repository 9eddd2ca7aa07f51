import math

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from flightstack.model.attitude import (
    body_rate_from_euler_rate,
    euler_from_quat,
    euler_from_rotation,
    euler_rate_from_body_rate,
    euler_rate_matrix,
    euler_rate_matrix_dot,
    quat_from_euler,
    quat_from_rotation,
    quat_multiply,
    rotation_from_euler,
    rotation_from_quat,
    thesis_rate_matrix,
    thesis_rate_matrix_dot,
)

angle = st.floats(-math.pi, math.pi)
pitch = st.floats(-1.5, 1.5)  # away from the singularity at +-pi/2
rate = st.floats(-5.0, 5.0)


def vee(S):
    return np.array([S[2, 1], S[0, 2], S[1, 0]])


def body_rate_by_differences(euler, euler_rate, h=1e-6):
    """Omega from R^T dR/dt, dR/dt by central differences."""
    Rp = rotation_from_euler(euler + h * euler_rate)
    Rm = rotation_from_euler(euler - h * euler_rate)
    R = rotation_from_euler(euler)
    return vee(R.T @ (Rp - Rm) / (2 * h))


@given(angle, pitch, angle, rate, rate, rate)
def test_rate_map_matches_finite_differences(phi, theta, psi, dphi, dtheta, dpsi):
    euler, euler_rate = np.array([phi, theta, psi]), np.array([dphi, dtheta, dpsi])
    expected = body_rate_by_differences(euler, euler_rate)
    assert np.allclose(body_rate_from_euler_rate(euler, euler_rate), expected, atol=1e-7)


def test_thesis_rate_map_is_wrong_for_this_rotation_order():
    euler, euler_rate = np.array([0.3, -0.4, 0.9]), np.array([0.5, -0.7, 1.1])
    expected = body_rate_by_differences(euler, euler_rate)
    assert np.allclose(euler_rate_matrix(euler[1], euler[2]) @ euler_rate, expected, atol=1e-8)
    assert np.linalg.norm(thesis_rate_matrix(euler[0], euler[1]) @ euler_rate - expected) > 0.1


@given(pitch, angle, rate, rate)
def test_rate_map_derivative_matches_finite_differences(theta, psi, dtheta, dpsi):
    h = 1e-6
    fd = (euler_rate_matrix(theta + h * dtheta, psi + h * dpsi)
          - euler_rate_matrix(theta - h * dtheta, psi - h * dpsi)) / (2 * h)
    assert np.allclose(euler_rate_matrix_dot(theta, psi, dtheta, dpsi), fd, atol=1e-7)


@given(angle, pitch, angle, rate, rate, rate)
def test_inverse_rate_map(phi, theta, psi, a, b, c):
    euler, omega = np.array([phi, theta, psi]), np.array([a, b, c])
    assert np.allclose(body_rate_from_euler_rate(euler, euler_rate_from_body_rate(euler, omega)), omega, atol=1e-9)


def test_rate_map_singularity_is_reported():
    with pytest.raises(ValueError, match="singular"):
        euler_rate_from_body_rate(np.array([0.0, math.pi / 2, 0.0]), np.ones(3))


@given(angle, pitch, angle)
def test_euler_rotation_round_trip(phi, theta, psi):
    euler = np.array([phi, theta, psi])
    R = rotation_from_euler(euler)
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-12) and np.linalg.det(R) == pytest.approx(1.0)
    back = euler_from_rotation(R)
    assert np.allclose(rotation_from_euler(back), R, atol=1e-12)
    assert np.allclose(back, euler, atol=1e-9) or abs(abs(phi) - math.pi) < 1e-9 or abs(abs(psi) - math.pi) < 1e-9


@given(angle, pitch, angle)
def test_third_column_is_eq_1_5(phi, theta, psi):
    R = rotation_from_euler(np.array([phi, theta, psi]))
    expected = [math.sin(theta), -math.sin(phi) * math.cos(theta), math.cos(phi) * math.cos(theta)]
    assert np.allclose(R[:, 2], expected, atol=1e-12)


@given(angle, pitch, angle)
def test_quaternion_rotation_euler_agree(phi, theta, psi):
    euler = np.array([phi, theta, psi])
    q = quat_from_euler(euler)
    assert np.linalg.norm(q) == pytest.approx(1.0)
    assert np.allclose(rotation_from_quat(q), rotation_from_euler(euler), atol=1e-12)
    q2 = quat_from_rotation(rotation_from_euler(euler))
    assert np.allclose(q2, q, atol=1e-9) or np.allclose(q2, -q, atol=1e-9)
    assert np.allclose(rotation_from_euler(euler_from_quat(q)), rotation_from_euler(euler), atol=1e-9)


@given(st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(lambda v: np.linalg.norm(v) > 0.1))
def test_quaternion_round_trip(v):
    q = np.array(v) / np.linalg.norm(v)
    q2 = quat_from_rotation(rotation_from_quat(q))
    assert np.allclose(q2, q, atol=1e-9) or np.allclose(q2, -q, atol=1e-9)


def test_quaternion_product_composes_rotations():
    a, b = quat_from_euler(np.array([0.1, 0.2, 0.3])), quat_from_euler(np.array([-0.5, 0.4, 1.2]))
    assert np.allclose(rotation_from_quat(quat_multiply(a, b)), rotation_from_quat(a) @ rotation_from_quat(b))


def test_known_poses():
    # yaw pi/2 about world z: the nose (body x) points north (world y)
    R = rotation_from_euler(np.array([0.0, 0.0, math.pi / 2]))
    assert np.allclose(R @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    # positive phi about x lifts the left (body +y) side: right side down
    R = rotation_from_euler(np.array([0.3, 0.0, 0.0]))
    assert (R @ [0, 1, 0])[2] > 0
    # positive theta tips the thrust axis towards +x (eq. 1.5: x_dd = F sin theta / m)
    R = rotation_from_euler(np.array([0.0, 0.3, 0.0]))
    assert (R @ [0, 0, 1])[0] > 0


def test_thesis_rate_map_is_the_z_y_x_map():
    """W_n (eq. 1.4) is right for R = Rz(psi) Ry(theta) Rx(phi), the other order."""
    euler, euler_rate = np.array([0.3, -0.4, 0.9]), np.array([0.5, -0.7, 1.1])
    h = 1e-6

    def zyx(e):
        from flightstack.model.attitude import rot_x, rot_y, rot_z

        return rot_z(e[2]) @ rot_y(e[1]) @ rot_x(e[0])

    R = zyx(euler)
    omega = vee(R.T @ (zyx(euler + h * euler_rate) - zyx(euler - h * euler_rate)) / (2 * h))
    assert np.allclose(thesis_rate_matrix(euler[0], euler[1]) @ euler_rate, omega, atol=1e-8)


@given(angle, pitch, rate, rate)
def test_thesis_rate_map_derivative_matches_finite_differences(phi, theta, dphi, dtheta):
    h = 1e-6
    fd = (thesis_rate_matrix(phi + h * dphi, theta + h * dtheta)
          - thesis_rate_matrix(phi - h * dphi, theta - h * dtheta)) / (2 * h)
    assert np.allclose(thesis_rate_matrix_dot(phi, theta, dphi, dtheta), fd, atol=1e-7)


@given(st.lists(st.floats(-1, 1), min_size=4, max_size=4), st.lists(st.floats(-10, 10), min_size=3, max_size=3))
def test_rotating_by_a_quaternion_is_multiplying_by_its_matrix(q, v):
    from flightstack.model.attitude import rotate_by_quat

    q = np.array(q)
    assume(np.linalg.norm(q) > 0.1)
    q /= np.linalg.norm(q)
    R = rotation_from_quat(q)
    assert np.allclose(rotate_by_quat(q, v), R @ v, atol=1e-12)
    assert np.allclose(rotate_by_quat(q, v, inverse=True), R.T @ v, atol=1e-12)


@given(st.floats(-1.4, 1.4), st.floats(-3, 3), st.lists(st.floats(-5, 5), min_size=3, max_size=3))
def test_the_written_out_body_rate_is_the_rate_matrix_times_the_euler_rates(theta, psi, rate):
    from flightstack.model.attitude import euler_rate_matrix

    euler = np.array([0.3, theta, psi])
    assert np.allclose(body_rate_from_euler_rate(euler, rate), euler_rate_matrix(theta, psi) @ rate, atol=1e-12)
