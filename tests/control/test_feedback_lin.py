"""Feedback linearization (thesis 2.3): the derived F(x), G(x) against finite differences of
the model, the singularity guard, the thrust integrators, the discrete design, and closed
loops on the thesis's paths."""

import math

import numpy as np
import pytest

from flightstack.control.feedback_lin import ERROR_NAMES, FeedbackLinearization, error_system
from flightstack.control.feedback_lin_model import (
    decoupling_matrix,
    output_derivatives,
    solve_decoupling,
    thrust_direction,
)
from flightstack.control.registry import make_controller
from flightstack.estimation.base import model_accelerations
from flightstack.messages import FlatSample, SensorData, State
from flightstack.model.attitude import body_rate_from_euler_rate, quat_from_euler, rotation_from_euler
from flightstack.model.dynamics import euler_acc_from_torque
from flightstack.model.flatness import FlatnessMap
from flightstack.params import VehicleParams
from flightstack.trajectory.analytic import Sinusoid
from sitl.batch import run_closed_loop
from sitl.sensors import SensorNoise

P = VehicleParams()
M, G_ACC = P.mass_kg, P.gravity_m_s2
RATE_HZ = 250.0


def model_acc(euler, thrust):
    """xi'' of the model, written independently of feedback_lin_model: (F/m) R(eta) e_z - g e_z."""
    return thrust / M * rotation_from_euler(euler)[:, 2] - np.array([0.0, 0.0, G_ACC])


def acc_along(x, u, t):
    """xi''(t) along the extended dynamics from x = (eta, eta_dot, F, F_dot) with u_new = (u_f, eta_ddot)
    held: eta and F are then quadratics in t, so this is exact."""
    eta, eta_dot, F, F_dot = x
    return model_acc(eta + eta_dot * t + 0.5 * u[1:] * t * t, F + F_dot * t + 0.5 * u[0] * t * t)


def fd_derivatives(x, u, h=1e-3):
    """(xi''', xi'''') at t = 0 by five-point central differences of xi''(t) (error O(h^4))."""
    f = {k: acc_along(x, u, k * h) for k in (-2, -1, 0, 1, 2)}
    first = (f[-2] - 8 * f[-1] + 8 * f[1] - f[2]) / (12 * h)
    second = (-f[-2] + 16 * f[-1] - 30 * f[0] + 16 * f[1] - f[2]) / (12 * h * h)
    return first, second


def random_extended_state(rng):
    eta = np.array([rng.uniform(-0.8, 0.8), rng.uniform(-0.8, 0.8), rng.uniform(-3, 3)])
    eta_dot = rng.uniform(-2.0, 2.0, 3)
    return eta, eta_dot, rng.uniform(1.0, 10.0), rng.uniform(-20.0, 20.0)


def state_of(pos, vel, euler, euler_rate, time_usec=0):
    euler, euler_rate = np.asarray(euler, float), np.asarray(euler_rate, float)
    return State(time_usec, np.asarray(pos, float), np.asarray(vel, float), euler, euler_rate,
                 body_rate_from_euler_rate(euler, euler_rate))


def hover_reference(pos=(0.0, 0.0, 2.0), yaw=0.0):
    z = np.zeros(3)
    return FlatnessMap(P).reference(FlatSample(0.0, np.asarray(pos, float), z, z, z, z, yaw, 0.0, 0.0))


# --- F(x) and G(x) ------------------------------------------------------------------


def test_drift_and_decoupling_match_finite_differences_of_the_model():
    rng = np.random.default_rng(1)
    for _ in range(40):
        x = random_extended_state(rng)
        eta, eta_dot, F, F_dot = x
        od = output_derivatives(M, G_ACC, eta, eta_dot, F, F_dot)
        G = decoupling_matrix(M, od.direction, F)
        assert np.allclose(od.acc, model_acc(eta, F), atol=1e-12)
        for u in (np.zeros(4), rng.uniform(-50, 50, 4), *np.eye(4) * 30.0):
            jerk, snap = fd_derivatives(x, u)
            assert np.allclose(od.jerk, jerk, rtol=0, atol=1e-6)
            assert np.allclose((od.drift + G @ u)[:3], snap, rtol=1e-7, atol=1e-5), u
        # psi'' = the yaw input itself: last row of F is 0, of G is [0, 0, 0, 1] (thesis, under 2.65)
        assert od.drift[3] == 0.0 and np.array_equal(G[3], [0.0, 0.0, 0.0, 1.0])
        assert np.allclose(G[:3, 3], 0.0)  # yaw does not enter the translation (eq. 1.5)


def test_thrust_direction_is_the_third_column_of_R():
    rng = np.random.default_rng(2)
    for _ in range(20):
        eta = rng.uniform(-1.2, 1.2, 3)
        assert np.allclose(thrust_direction(eta[0], eta[1]).b, rotation_from_euler(eta)[:, 2], atol=1e-15)
        acc, _ = model_accelerations(P, state_of(np.zeros(3), np.zeros(3), eta, np.zeros(3)), (3.0, np.zeros(3)))
        assert np.allclose(output_derivatives(M, G_ACC, eta, np.zeros(3), 3.0, 0.0).acc, acc)


def test_G_inverse_closed_form_and_determinant_away_from_zero_thrust():
    rng = np.random.default_rng(3)
    for _ in range(50):
        eta, _, F, _ = random_extended_state(rng)
        d = thrust_direction(eta[0], eta[1])
        G = decoupling_matrix(M, d, F)
        assert np.linalg.det(G) == pytest.approx(F**2 * math.cos(eta[1]) / M**3, rel=1e-9)
        assert np.linalg.cond(G) < 1e6
        rhs = rng.normal(0, 10, 4)
        assert np.allclose(solve_decoupling(M, d, F, rhs), np.linalg.solve(G, rhs), rtol=1e-10, atol=1e-10)


def test_G_is_singular_at_zero_thrust_at_any_attitude():
    # the thesis says the singularity needs phi, theta and F zero together; the derivation
    # (and docs/errata.md item 10) say F = 0 alone suffices
    for phi, theta in ((0.0, 0.0), (0.3, -0.4), (-0.7, 0.6)):
        G = decoupling_matrix(M, thrust_direction(phi, theta), 0.0)
        assert np.linalg.matrix_rank(G) == 2
        assert np.linalg.det(G) == 0.0


# --- the controller ------------------------------------------------------------------


def test_control_makes_the_model_snap_equal_v_and_the_torque_realizes_eta_ddot():
    c = FeedbackLinearization(P, RATE_HZ)
    ref = FlatnessMap(P).reference(Sinusoid().sample(0.7))
    rng = np.random.default_rng(4)
    for _ in range(10):
        eta, eta_dot, F, F_dot = random_extended_state(rng)
        state = state_of(ref.sample.pos + rng.normal(0, 0.1, 3), ref.sample.vel + rng.normal(0, 0.3, 3),
                         eta, eta_dot)
        c.thrust_n, c.thrust_rate_n_s = F, F_dot
        thrust, torque = c.control(state, ref)
        u, v = c.last_u, c.last_v
        _, snap = fd_derivatives((eta, eta_dot, F, F_dot), u)
        assert np.allclose(snap, v[:3], rtol=1e-7, atol=1e-5)  # the loop is linearized: xi^(4) = v
        assert u[3] == pytest.approx(v[3])  # psi'' = v_psi
        assert np.allclose(euler_acc_from_torque(P.inertia_kg_m2, eta, eta_dot, torque), u[1:], atol=1e-8)
        dt = c.period_s
        assert thrust == pytest.approx(F + F_dot * dt / 2 + u[0] * dt**2 / 6)  # the period's mean
        assert c.thrust_n == pytest.approx(F + F_dot * dt + u[0] * dt**2 / 2)
        assert c.thrust_rate_n_s == pytest.approx(F_dot + u[0] * dt)


def test_error_uses_the_model_derivatives_and_wraps_yaw():
    c = FeedbackLinearization(P, RATE_HZ)
    ref = hover_reference(yaw=math.pi - 0.05)
    c.thrust_n, c.thrust_rate_n_s = 5.0, 2.0
    eta, eta_dot = np.array([0.1, -0.2, -math.pi + 0.05]), np.array([0.3, 0.1, 0.2])
    e = c.error(state_of([0.0, 0.0, 2.0], [0.0, 0.0, 0.0], eta, eta_dot), ref)
    assert len(e) == len(ERROR_NAMES) == 14
    assert np.allclose(e[6:9], model_acc(eta, 5.0))  # xi'' from the model with the controller's F
    jerk, _ = fd_derivatives((eta, eta_dot, 5.0, 2.0), np.zeros(4))
    assert np.allclose(e[10:13], jerk, rtol=0, atol=1e-6)  # xi''' from the model with F, F_dot
    assert e[9] == pytest.approx(0.1)  # wrapped across +-pi
    assert e[13] == pytest.approx(0.2)


def test_guard_near_zero_thrust_bounds_the_attitude_command():
    c = FeedbackLinearization(P, RATE_HZ)
    assert c.f_min == pytest.approx(0.1 * P.weight_n)
    ref = hover_reference()
    state = state_of([0.3, -0.2, 1.5], [0.5, 0.0, -1.0], [0.2, -0.3, 0.1], [0.5, -0.4, 0.2])
    for F in (1e-12, 0.0, 0.5 * c.f_min):
        c.reset(state)
        c.thrust_n, c.thrust_rate_n_s = F, 0.0
        thrust, torque = c.control(state, ref)
        assert np.all(np.isfinite(c.last_u)) and np.all(np.isfinite(torque)) and math.isfinite(thrust)
        # exactly the inverse of G evaluated at f_min instead of F
        od = output_derivatives(M, G_ACC, state.euler, state.euler_rate, F, 0.0)
        expected = solve_decoupling(M, od.direction, c.f_min, c.last_v - od.drift)
        assert np.allclose(c.last_u, expected)
        bound = M * np.linalg.norm(c.last_v[:3] - od.drift[:3]) / (c.f_min * math.cos(state.euler[1]) ** 2)
        assert np.linalg.norm(c.last_u[1:3]) <= bound
    # without the guard the same request asks for an absurd angular acceleration
    tiny = FeedbackLinearization(P, RATE_HZ, f_min=1e-9)
    tiny.thrust_n = 1e-9
    tiny.control(state, ref)
    assert np.linalg.norm(tiny.last_u[1:3]) > 1e6


def test_thrust_state_stays_in_the_mixer_range_without_windup():
    c = FeedbackLinearization(P, RATE_HZ)
    lo, hi = c.thrust_range
    assert hi == pytest.approx(4 * P.f_max_n)
    ref = hover_reference()
    below = state_of([0.0, 0.0, -1.0], [0.0, 0.0, -2.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    for _ in range(300):
        thrust, _ = c.control(below, ref)
        assert lo <= thrust <= hi and lo <= c.thrust_n <= hi
    assert c.thrust_n == hi and c.thrust_rate_n_s <= 0.0  # clamped, F_dot not wound up
    above = state_of([0.0, 0.0, 5.0], [0.0, 0.0, 2.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    c.control(above, ref)
    c.control(above, ref)
    assert c.thrust_n < hi  # comes off the bound at once
    for _ in range(300):
        c.control(above, ref)
        assert lo <= c.thrust_n
    assert c.thrust_n == lo and c.thrust_rate_n_s >= 0.0


def test_reset_starts_at_hover_thrust():
    c = FeedbackLinearization(P, RATE_HZ)
    c.thrust_n, c.thrust_rate_n_s = 1.0, 5.0
    c.reset(state_of([0, 0, 1], [0, 0, 0], [0, 0, 0], [0, 0, 0]))
    assert c.thrust_n == P.weight_n and c.thrust_rate_n_s == 0.0
    thrust, torque = c.control(state_of([0, 0, 2], [0, 0, 0], [0, 0, 0], [0, 0, 0]), hover_reference())
    assert thrust == pytest.approx(P.weight_n) and np.allclose(torque, 0.0)  # at rest on the reference


def test_discrete_design_is_stable_and_has_the_structure_of_2_64():
    A, B = error_system()
    assert A.shape == (14, 14) and B.shape == (14, 4)
    assert np.array_equal(B[10:], np.eye(4)) and not B[:10].any()
    assert not np.linalg.matrix_power(A, 4).any()  # chains of (at most) four integrators
    ctrb = np.hstack([np.linalg.matrix_power(A, k) @ B for k in range(4)])
    assert np.linalg.matrix_rank(ctrb) == 14
    for rate in (100.0, 250.0, 1000.0):
        c = FeedbackLinearization(P, rate)
        assert c.design.poles.shape == (14,)
        assert np.all(np.abs(c.design.poles) < 1.0)
        assert np.allclose(c.design.A, np.eye(14) + A / rate + A @ A / (2 * rate**2) + A @ A @ A / (6 * rate**3))


def test_constructor_checks_and_registry():
    assert isinstance(make_controller("feedback_lin", P, RATE_HZ), FeedbackLinearization)
    assert FeedbackLinearization.name == "feedback_lin"
    with pytest.raises(ValueError):
        FeedbackLinearization(P, RATE_HZ, q=(1.0,) * 13)
    with pytest.raises(ValueError):
        FeedbackLinearization(P, RATE_HZ, f_min=0.0)
    with pytest.raises(ValueError):
        FeedbackLinearization(P, RATE_HZ, mass_tau_s=-1.0)


def test_mass_estimate_from_the_accelerometer_converges():
    c = FeedbackLinearization(P, RATE_HZ, mass_tau_s=0.5).estimator()
    off = FeedbackLinearization(P, RATE_HZ).estimator()
    z = np.zeros(3)
    q = quat_from_euler(z)
    hover = (P.weight_n, z)
    for e in (c, off):
        e.reset(state_of(z, z, z, z), hover)
    # a vehicle 1.5 times heavier: the model's hover thrust gives only g / 1.5 of specific force
    for k in range(1000):  # 4 s = 8 time constants, the hover thrust held throughout
        m = SensorData(k * 4000, z, np.array([0.0, 0.0, G_ACC / 1.5]), np.array([0.0, 0.0, 1.0]), z, q, z)
        for e in (c, off):
            state = e.estimate(m)
            e.applied(m.time_usec + 4000, hover, None)
    assert c.mass_kg == pytest.approx(1.5 * M, rel=1e-3) and state.mass_kg is None
    assert c.estimate(m).mass_kg == pytest.approx(1.5 * M, rel=1e-3)
    assert off.mass_kg == M


def test_the_mass_estimate_takes_the_thrust_held_before_the_sample_and_skips_stopped_rotors():
    """The specific force at t_k is the work of the thrust applied before t_k (not the one applied from t_k on);
    with the rotors stopped (a takeoff from the ground) there is nothing to learn."""
    e = FeedbackLinearization(P, RATE_HZ, mass_tau_s=0.5).estimator()
    z = np.zeros(3)
    q = quat_from_euler(z)
    e.reset(state_of(z, z, z, z), (0.0, z))
    m0 = SensorData(0, z, np.array([0.0, 0.0, G_ACC]), z, z, q, z)
    e.estimate(m0)
    e.applied(4000, (2.0 * P.weight_n, z), None)  # from t = 4 ms on
    assert e.mass_kg == M  # stopped rotors before t = 0: skipped
    e.estimate(SensorData(4000, z, np.array([0.0, 0.0, G_ACC]), z, z, q, z))
    assert e.mass_kg == M  # at t = 4 ms the stopped rotors were still what had acted
    e.estimate(SensorData(8000, z, np.array([0.0, 0.0, G_ACC]), z, z, q, z))
    gain = 1.0 - math.exp(-0.004 / 0.5)
    expected = 1.0 / M + gain * (G_ACC / (2.0 * P.weight_n) - 1.0 / M)  # twice the thrust for the same force
    assert 1.0 / e.mass_kg == pytest.approx(expected, rel=1e-12)


# --- closed loop -----------------------------------------------------------------------


@pytest.mark.parametrize("path", ["spiral4", "linear63_40"])
def test_closed_loop_tracks_within_a_centimetre_without_noise(flights, path):
    s = run_closed_loop("feedback_lin", flights[path], P, noise=SensorNoise.off()).summary()
    assert s["completed"], s["reason"]
    assert s["rmse_m"] <= 0.01 and s["final_error_m"] <= 1e-3, s


@pytest.mark.parametrize("path", ["spiral4", "linear63_40"])
def test_closed_loop_tracks_within_five_centimetres_with_default_noise(flights, path):
    s = run_closed_loop("feedback_lin", flights[path], P).summary()
    assert s["completed"], s["reason"]
    assert s["rmse_m"] <= 0.05, s


def test_heavier_vehicle_settles_at_the_predicted_offset_with_the_model_mass(flights):
    # docs/errata.md item 10's model-based xi'' cannot see a mass error: the vehicle does NOT hold the end
    # point; it settles where K's position and acceleration terms cancel (steady_offset)
    r = run_closed_loop("feedback_lin", flights["spiral4"], P, mass_scale=1.5, inertia_scale=1.5,
                        noise=SensorNoise.off())
    s = r.summary()
    assert s["completed"], s["reason"]
    predicted = FeedbackLinearization(P, RATE_HZ).steady_offset(1.5 * P.weight_n)
    final = r.pos_m[-1] - r.ref_pos_m[-1]
    assert predicted < -0.5
    assert final[2] == pytest.approx(predicted, abs=0.01)
    assert np.hypot(final[0], final[1]) < 0.01


@pytest.mark.parametrize("noise", [SensorNoise.off(), None], ids=["noise_off", "default_noise"])
def test_heavier_vehicle_holds_the_end_point_with_the_mass_estimate(flights, noise):
    r = run_closed_loop("feedback_lin", flights["spiral4"], P, mass_scale=1.5, inertia_scale=1.5, noise=noise,
                        weights={"mass_tau_s": 1.0})
    s = r.summary()
    assert s["completed"], s["reason"]
    assert s["final_error_m"] <= 0.01, s
    last_s = r.time_s > r.time_s[-1] - 1.0  # hovering: the last second, not one sample
    assert np.linalg.norm(np.mean(r.pos_m[last_s] - r.ref_pos_m[last_s], axis=0)) <= 0.01


def test_delay_compensation_lowers_the_error_on_the_fast_spiral(flights):
    on = run_closed_loop("feedback_lin", flights["spiral6"], P).summary()
    off = run_closed_loop("feedback_lin", flights["spiral6"], P, delay_compensation=False).summary()
    assert on["completed"] and off["completed"], (on["reason"], off["reason"])
    assert off["rmse_m"] > 2.0 * on["rmse_m"], (on, off)


def test_heavier_vehicle_holds_the_end_point_when_told_the_plants_mass(flights):
    """The thesis's set-up (appendix A.3.1: the plant's own xi'' and xi''' fed back): told the true mass, its
    acceleration and jerk are the plant's up to the rotors' lag, e_xi'' is zero at rest, and the two thrust
    integrators hold the end point, where the model's mass leaves it 0.64 m low (the test above)."""
    r = run_closed_loop("feedback_lin", flights["spiral4"], P, mass_scale=1.5, inertia_scale=1.5,
                        noise=SensorNoise.off(), weights={"plant_mass_kg": 1.5 * P.mass_kg})
    s = r.summary()
    assert s["completed"], s["reason"]
    assert s["final_error_m"] <= 0.001, s
    controller = FeedbackLinearization(P, RATE_HZ, plant_mass_kg=0.7)
    m = SensorData(0, np.zeros(3), np.array([0.0, 0.0, P.gravity_m_s2]), np.zeros(3), np.zeros(3),
                   quat_from_euler(np.zeros(3)), np.zeros(3))
    assert controller.estimator().estimate(m).mass_kg == 0.7  # every estimate carries it
    for bad in ({"plant_mass_kg": -1.0}, {"plant_mass_kg": 0.7, "mass_tau_s": 1.0}):
        with pytest.raises(ValueError, match="plant_mass_kg"):
            FeedbackLinearization(P, RATE_HZ, **bad)
