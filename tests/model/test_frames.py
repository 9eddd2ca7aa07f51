import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from flightstack.model.attitude import quat_from_euler, quat_from_rotation, rotation_from_euler, rotation_from_quat
from flightstack.model.frames import (
    enu_to_ned,
    flu_to_frd,
    frd_to_flu,
    mavlink_rpy_from_rotation,
    ned_to_enu,
    quat_enu_flu_to_ned_frd,
    quat_ned_frd_to_enu_flu,
    rotation_enu_flu_to_ned_frd,
    rotation_from_mavlink_rpy,
    rotation_ned_frd_to_enu_flu,
)

vec = st.lists(st.floats(-1e3, 1e3), min_size=3, max_size=3).map(np.array)
angle = st.floats(-math.pi, math.pi)
pitch = st.floats(-1.5, 1.5)


def test_quaternion_conversion_at_a_half_turn_in_yaw():
    q = quat_from_euler(np.array([0.0, 0.0, -math.pi / 2]))  # nose south: w + z = 0 in the closed form
    q_ned = quat_enu_flu_to_ned_frd(q)
    assert np.allclose(rotation_from_quat(q_ned), rotation_enu_flu_to_ned_frd(rotation_from_quat(q)), atol=1e-12)


def test_vector_conversions():
    assert np.allclose(enu_to_ned([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0])  # east 1, north 2, up 3
    assert np.allclose(flu_to_frd([1.0, 2.0, 3.0]), [1.0, -2.0, -3.0])
    assert enu_to_ned(np.ones((5, 3))).shape == (5, 3)


@given(vec)
def test_vector_round_trips(v):
    assert np.allclose(ned_to_enu(enu_to_ned(v)), v)
    assert np.allclose(frd_to_flu(flu_to_frd(v)), v)


@given(angle, pitch, angle, vec)
def test_rotation_conversion_transforms_vectors_consistently(phi, theta, psi, v_flu):
    R = rotation_from_euler(np.array([phi, theta, psi]))
    R_ned = rotation_enu_flu_to_ned_frd(R)
    assert np.allclose(R_ned @ flu_to_frd(v_flu), enu_to_ned(R @ v_flu), atol=1e-9)
    assert np.allclose(rotation_ned_frd_to_enu_flu(R_ned), R)
    assert np.linalg.det(R_ned) == pytest.approx(1.0)


@given(angle, pitch, angle)
def test_quaternion_conversion_round_trip(phi, theta, psi):
    q = quat_from_euler(np.array([phi, theta, psi]))
    q_ned = quat_enu_flu_to_ned_frd(q)
    assert np.allclose(rotation_from_quat(q_ned), rotation_enu_flu_to_ned_frd(rotation_from_quat(q)), atol=1e-12)
    back = quat_ned_frd_to_enu_flu(q_ned)
    assert np.allclose(back, q, atol=1e-9) or np.allclose(back, -q, atol=1e-9)
    # the closed form is the matrix path, sign included (w >= 0; either sign where w = 0)
    ref = quat_from_rotation(rotation_enu_flu_to_ned_frd(rotation_from_quat(q)))
    assert np.allclose(q_ned, ref, atol=1e-12) or (abs(ref[0]) < 1e-9 and np.allclose(q_ned, -ref, atol=1e-12))
    assert q_ned[0] >= 0 and np.linalg.norm(q_ned) == pytest.approx(1.0)


@given(angle, st.floats(-1.5, 1.5), angle)
def test_mavlink_rpy_round_trip(roll, pitch_, yaw):
    R = rotation_from_mavlink_rpy(roll, pitch_, yaw)
    assert np.allclose(rotation_from_mavlink_rpy(*mavlink_rpy_from_rotation(R)), R, atol=1e-9)


@pytest.mark.parametrize(
    "thesis_yaw, mav_yaw", [(math.pi / 2, 0.0), (0.0, math.pi / 2), (math.pi, -math.pi / 2), (-math.pi / 2, math.pi)]
)
def test_heading_known_poses(thesis_yaw, mav_yaw):
    """Nose north, east, west, south: thesis yaw is from east counter-clockwise, MAVLink's from north clockwise."""
    roll, pitch_, yaw = mavlink_rpy_from_rotation(rotation_from_euler(np.array([0.0, 0.0, thesis_yaw])))
    assert roll == pytest.approx(0.0, abs=1e-12) and pitch_ == pytest.approx(0.0, abs=1e-12)
    assert math.cos(yaw - mav_yaw) == pytest.approx(1.0)


def test_rolled_right_and_pitched_up():
    # nose north, rotated about the nose so the right wing (body -y in FLU) goes down
    R_north = rotation_from_euler(np.array([0.0, 0.0, math.pi / 2]))
    c, s = math.cos(0.2), math.sin(0.2)
    about_nose = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    R = R_north @ about_nose
    assert (R @ [0, -1, 0])[2] < 0
    roll, pitch_, yaw = mavlink_rpy_from_rotation(R)
    assert (roll == pytest.approx(0.2) and pitch_ == pytest.approx(0.0, abs=1e-12)
            and yaw == pytest.approx(0.0, abs=1e-12))
    # nose east and raised: positive MAVLink pitch
    about_right_wing = np.array([[c, 0, -s], [0, 1, 0], [s, 0, c]])  # rotation about body +y by -0.2 lifts the nose
    R = about_right_wing
    assert (R @ [1, 0, 0])[2] > 0
    roll, pitch_, yaw = mavlink_rpy_from_rotation(R)
    assert pitch_ == pytest.approx(0.2) and roll == pytest.approx(0.0, abs=1e-12) and yaw == pytest.approx(math.pi / 2)


def test_the_scalar_quaternion_conversion_is_the_numpy_formula_bit_for_bit():
    """quat_enu_flu_to_ned_frd runs in scalar arithmetic (it is on every tick of the HIL link); the vector form it
    replaced, ``-s (w + z, x + y, x - y, w - z)`` of the normalized quaternion with numpy's norm, gives the same
    bits, so flights through the link did not move."""
    rng = np.random.default_rng(7)
    for q in rng.standard_normal((2000, 4)) * 10.0 ** rng.integers(-3, 3, (2000, 1)):
        w, x, y, z = q / np.linalg.norm(q)
        expected = np.array([w + z, x + y, x - y, w - z]) * math.sqrt(0.5)
        expected = -expected if expected[0] < 0 else expected
        assert quat_enu_flu_to_ned_frd(q).tobytes() == expected.tobytes()
