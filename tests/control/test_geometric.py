"""The geometric SE(3) controller: feedforward, attitude error, and the closed loop."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.linalg import expm

from flightstack.control.geometric import Geometric, attitude_error, desired_rotation, hat, vee
from flightstack.control.registry import make_controller
from flightstack.messages import Reference, State
from flightstack.model.attitude import (
    body_rate_from_euler_rate,
    euler_from_rotation,
    rot_x,
    rot_y,
    rot_z,
    rotation_from_euler,
)
from flightstack.model.flatness import FlatnessMap
from flightstack.params import VehicleParams
from flightstack.trajectory.analytic import Sinusoid
from sitl.batch import run_closed_loop
from sitl.sensors import SensorNoise

PARAMS = VehicleParams()
RATE_HZ = 250.0
AXIS_ROTATIONS = (rot_x, rot_y, rot_z)


def state_on(reference: Reference, R: np.ndarray | None = None, body_rate: np.ndarray | None = None) -> State:
    """The state exactly on ``reference``, or with attitude ``R`` and body rate ``body_rate`` instead."""
    s = reference.sample
    if R is None:
        euler, euler_rate = reference.euler, reference.euler_rate
        omega = body_rate_from_euler_rate(euler, euler_rate)
    else:
        euler, euler_rate = euler_from_rotation(R), np.zeros(3)
        omega = np.zeros(3) if body_rate is None else np.asarray(body_rate, dtype=float)
    return State(0, np.asarray(s.pos), np.asarray(s.vel), euler, euler_rate, omega)


def hover_reference(yaw_rad: float = 0.7) -> Reference:
    hover = Sinusoid(amplitude_m=(0.0, 0.0, 0.0), yaw0_rad=yaw_rad, yaw_amplitude_rad=0.0)
    return FlatnessMap(PARAMS).reference(hover.sample(1.0))


# --- feedforward -------------------------------------------------------------------------

@pytest.mark.parametrize("t", np.linspace(0.0, 3.0, 7))
def test_on_the_reference_the_law_returns_the_flatness_thrust_and_torque(t):
    reference = FlatnessMap(PARAMS).reference(Sinusoid().sample(t))
    assert np.linalg.norm(reference.torque) > 1e-3  # aggressive: the feedforward torque is not negligible
    assert abs(reference.euler[2]) > 0.05  # and yawed, so the yaw convention of R_d matters
    thrust, torque = Geometric(PARAMS, RATE_HZ).control(state_on(reference), reference)
    assert thrust == pytest.approx(reference.thrust, rel=1e-12)
    np.testing.assert_allclose(torque, reference.torque, rtol=0.0, atol=1e-12)


@given(
    st.floats(-5.0, 5.0), st.floats(-5.0, 5.0), st.floats(0.5, 20.0), st.floats(-math.pi, math.pi),
)
def test_desired_rotation_points_body_z_along_the_force_and_keeps_the_thesis_yaw(fx, fy, fz, yaw):
    force = np.array([fx, fy, fz])
    R_d = desired_rotation(force, yaw)
    np.testing.assert_allclose(R_d.T @ R_d, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(R_d[:, 2], force / np.linalg.norm(force), atol=1e-12)
    assert euler_from_rotation(R_d)[2] == pytest.approx(yaw, abs=1e-9)


# --- attitude error ----------------------------------------------------------------------

def test_hat_and_vee_are_inverse_and_hat_is_the_cross_product():
    a, b = np.array([0.3, -1.2, 2.0]), np.array([-0.7, 0.4, 1.1])
    np.testing.assert_allclose(hat(a) @ b, np.cross(a, b), atol=1e-15)
    np.testing.assert_allclose(vee(hat(a)), a)


@pytest.mark.parametrize("euler", [(0.0, 0.0, 0.0), (0.3, -0.5, 2.0), (-1.0, 1.2, -2.5)])
def test_attitude_error_vanishes_at_the_desired_attitude_and_is_sin_angle_about_the_axis(euler):
    R_d = rotation_from_euler(np.array(euler))
    np.testing.assert_allclose(attitude_error(R_d, R_d), 0.0, atol=1e-15)
    for i, rot in enumerate(AXIS_ROTATIONS):
        for delta in (0.1, -0.4):
            e_R = attitude_error(R_d @ rot(delta), R_d)  # R = R_d Exp(delta e_i): body-frame error
            np.testing.assert_allclose(e_R, math.sin(delta) * np.eye(3)[i], atol=1e-14)


@pytest.mark.parametrize("axis", range(3))
@pytest.mark.parametrize("delta", [0.05, -0.05])
def test_an_attitude_error_about_each_body_axis_gives_a_restoring_torque(axis, delta):
    reference = hover_reference()
    controller = Geometric(PARAMS, RATE_HZ)
    R_d = rotation_from_euler(reference.euler)
    thrust, torque = controller.control(state_on(reference, R_d @ AXIS_ROTATIONS[axis](delta)), reference)
    assert torque[axis] * delta < 0.0
    np.testing.assert_allclose(torque, -controller.kR * math.sin(delta) * np.eye(3)[axis], atol=1e-12)
    # the thrust is the desired force's component along the actual body z axis: cos(tilt) of the weight
    tilt = 0.0 if axis == 2 else delta
    assert thrust == pytest.approx(PARAMS.weight_n * math.cos(tilt), rel=1e-12)


@pytest.mark.parametrize("axis", range(3))
def test_a_body_rate_error_about_each_axis_gives_a_damping_torque(axis):
    reference = hover_reference()
    controller = Geometric(PARAMS, RATE_HZ)
    rate = 0.3 * np.eye(3)[axis]
    _, torque = controller.control(state_on(reference, rotation_from_euler(reference.euler), rate), reference)
    np.testing.assert_allclose(torque, -controller.kOmega * rate, atol=1e-12)


def test_the_rate_error_vanishes_when_the_angular_velocity_in_the_world_is_the_desired_one():
    """e_Omega = Omega - R^T R_d Omega_d: with R off R_d and Omega = R^T R_d Omega_d, k_Omega drops out."""
    reference = FlatnessMap(PARAMS).reference(Sinusoid().sample(1.7))
    R_d = rotation_from_euler(reference.euler)
    assert np.linalg.norm(reference.body_rate) > 0.1
    R = R_d @ rot_x(0.2) @ rot_y(-0.15) @ rot_z(0.3)
    state = state_on(reference, R, R.T @ R_d @ reference.body_rate)
    _, slow = Geometric(PARAMS, RATE_HZ, kOmega=0.01).control(state, reference)
    _, fast = Geometric(PARAMS, RATE_HZ, kOmega=1.0).control(state, reference)
    np.testing.assert_allclose(slow, fast, rtol=0.0, atol=1e-12)


def test_the_torque_makes_the_rate_error_obey_the_papers_linear_error_dynamics():
    """J d(e_Omega)/dt = -k_R e_R - k_Omega e_Omega (the paper's design): central differences of
    e_Omega = Omega - R^T R_d Omega_d along the rigid body under the torque, R_d and Omega_d the reference's."""
    flat, trajectory, t, h = FlatnessMap(PARAMS), Sinusoid(), 1.3, 1e-5
    reference = flat.reference(trajectory.sample(t))
    controller = Geometric(PARAMS, RATE_HZ)
    R = rotation_from_euler(reference.euler) @ rot_x(0.25) @ rot_y(-0.2) @ rot_z(0.4)
    omega = np.array([0.4, -0.9, 0.6])
    _, torque = controller.control(state_on(reference, R, omega), reference)
    J = PARAMS.inertia_kg_m2
    omega_dot = np.linalg.solve(J, torque - np.cross(omega, J @ omega))  # Euler's equation, body frame

    def e_omega(dt: float) -> np.ndarray:
        ref = flat.reference(trajectory.sample(t + dt))
        R_dt = R @ expm(dt * hat(omega))
        return omega + dt * omega_dot - R_dt.T @ rotation_from_euler(ref.euler) @ ref.body_rate

    e_R = attitude_error(R, rotation_from_euler(reference.euler))
    expected = -controller.kR * e_R - controller.kOmega * e_omega(0.0)
    np.testing.assert_allclose(J @ (e_omega(h) - e_omega(-h)) / (2 * h), expected, rtol=0.0, atol=1e-9)
    assert np.linalg.norm(expected) > 0.05


# --- construction --------------------------------------------------------------------------

def test_default_gains_are_the_documented_ones_and_the_registry_builds_the_controller():
    c = make_controller("geometric", PARAMS, RATE_HZ)
    assert isinstance(c, Geometric) and c.name == "geometric"
    m, J = PARAMS.mass_kg, np.diag(PARAMS.inertia_kg_m2)
    assert (c.kx, c.kv) == pytest.approx((16.0 * m, 5.6 * m))
    np.testing.assert_allclose(c.kR, 400.0 * J)
    np.testing.assert_allclose(c.kOmega, 32.0 * J)
    custom = Geometric(PARAMS, RATE_HZ, kx=3.0, kv=2.0, kR=0.5, kOmega=(0.1, 0.2, 0.3))
    assert (custom.kx, custom.kv) == (3.0, 2.0)
    np.testing.assert_array_equal(custom.kR, [0.5, 0.5, 0.5])
    np.testing.assert_array_equal(custom.kOmega, [0.1, 0.2, 0.3])


@pytest.mark.parametrize("gains", [{"kx": 0.0}, {"kv": -1.0}, {"kR": (1.0, -1.0, 1.0)}, {"kOmega": math.nan},
                                   {"kR": (1.0, 2.0)}])
def test_gains_that_are_not_positive_and_finite_are_refused(gains):
    with pytest.raises(ValueError):
        Geometric(PARAMS, RATE_HZ, **gains)


# --- closed loop ----------------------------------------------------------------------------

@pytest.mark.parametrize("scenario", ["spiral4", "linear63_40"])
@pytest.mark.parametrize(("noise", "bound_m"), [(SensorNoise.off(), 0.01), (SensorNoise(), 0.05)], ids=["off", "on"])
def test_closed_loop_tracks_the_thesis_scenarios(flights, scenario, noise, bound_m):
    summary = run_closed_loop("geometric", flights[scenario], PARAMS, noise=noise,
                              delay_compensation=True).summary()
    assert summary["completed"], summary["reason"]
    assert summary["rmse_m"] <= bound_m


def test_delay_compensation_lowers_the_error_on_the_fast_spiral(flights):
    on, off = (run_closed_loop("geometric", flights["spiral6"], PARAMS, delay_compensation=c).summary()
               for c in (True, False))
    assert on["completed"] and off["completed"]
    # Without compensation the vehicle flies about one period ahead (6 m/s * 4 ms = 2.4 cm); with it, ~3 mm.
    assert off["rmse_m"] > 2.0 * on["rmse_m"]


def test_with_mass_and_inertia_50_percent_high_it_completes_and_hovers_at_the_pd_offset(flights):
    result = run_closed_loop("geometric", flights["spiral4"], PARAMS, mass_scale=1.5, inertia_scale=1.5)
    summary = result.summary()
    assert summary["completed"], summary["reason"]
    # No integral action: at hover F_d = 1.5 m g e_z, so k_x e_z + k_v v_z = -0.5 m g. The predictor models the
    # nominal mass, so it sees the true thrust lift by 0.5 g over one period T: v_z = 0.5 g T, e_z += 0.25 g T^2.
    c, g, T = Geometric(PARAMS, RATE_HZ), PARAMS.gravity_m_s2, 1.0 / RATE_HZ
    offset = (0.5 * PARAMS.mass_kg * g + c.kv * 0.5 * g * T) / c.kx + 0.25 * g * T**2
    final = result.pos_m[-1] - result.ref_pos_m[-1]
    assert final[2] == pytest.approx(-offset, rel=0.05)
    assert np.hypot(final[0], final[1]) < 0.02
