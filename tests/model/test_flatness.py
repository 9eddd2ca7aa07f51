import math

import numpy as np
import pytest

from flightstack.messages import FlatSample
from flightstack.model.attitude import rotation_from_euler
from flightstack.model.flatness import FlatnessMap
from flightstack.params import VehicleParams
from flightstack.trajectory.analytic import Sinusoid

P = VehicleParams()
FM = FlatnessMap(P)
TRAJ = Sinusoid()
TIMES = np.linspace(0.05, 2.95, 30)
H = 1e-4


def ref(t):
    return FM.reference(TRAJ.sample(t))


def vee(S):
    return np.array([S[2, 1], S[0, 2], S[1, 0]])


def test_trajectory_tilts_past_30_degrees():
    tilt = [math.degrees(math.acos(math.cos(ref(t).euler[0]) * math.cos(ref(t).euler[1])))
            for t in np.linspace(0, 3, 301)]
    assert max(tilt) > 30.0


@pytest.mark.parametrize("t", TIMES)
def test_euler_rates_and_accelerations_match_finite_differences(t):
    r, rp, rm = ref(t), ref(t + H), ref(t - H)
    assert np.allclose(r.euler_rate, (rp.euler - rm.euler) / (2 * H), atol=1e-6)
    assert np.allclose(r.euler_acc, (rp.euler_rate - rm.euler_rate) / (2 * H), atol=1e-5)
    assert np.allclose(r.euler_acc, (rp.euler - 2 * r.euler + rm.euler) / H**2, atol=1e-3)
    assert r.thrust_rate == pytest.approx((rp.thrust - rm.thrust) / (2 * H), abs=1e-6)
    assert r.thrust_acc == pytest.approx((rp.thrust_rate - rm.thrust_rate) / (2 * H), abs=1e-5)


@pytest.mark.parametrize("t", TIMES[::3])
def test_body_rate_and_torque_against_rotation_differences(t):
    """Omega from R^T dR/dt and tau from Euler's equation, independently of W."""
    r, rp, rm = ref(t), ref(t + H), ref(t - H)
    R = rotation_from_euler(r.euler)
    omega_fd = vee(R.T @ (rotation_from_euler(rp.euler) - rotation_from_euler(rm.euler)) / (2 * H))
    assert np.allclose(r.body_rate, omega_fd, atol=1e-6)
    omega_dot_fd = (rp.body_rate - rm.body_rate) / (2 * H)
    J = P.inertia_kg_m2
    tau = J @ omega_dot_fd + np.cross(r.body_rate, J @ r.body_rate)
    assert np.allclose(r.torque, tau, atol=1e-8)


@pytest.mark.parametrize("t", TIMES[::3])
def test_thrust_and_attitude_reproduce_the_acceleration(t):
    """Eq. 1.1: R e_z F / m - g e_z equals the sample's acceleration."""
    r = ref(t)
    acc = rotation_from_euler(r.euler)[:, 2] * r.thrust / P.mass_kg - np.array([0, 0, P.gravity_m_s2])
    assert np.allclose(acc, r.sample.acc, atol=1e-12)
    F, tau = FM.mixer.wrench(r.rotor_speed_sq)
    assert F == pytest.approx(r.thrust) and np.allclose(tau, r.torque)


@pytest.mark.parametrize("t", TIMES[::3])
def test_corrected_eq_3_10_closed_form(t):
    """docs/errata.md item 7: theta = atan(x_dd cos(phi) / (z_dd + g)) with the sign the thesis lost."""
    r = ref(t)
    xdd, ydd, zdd = r.sample.acc
    g = P.gravity_m_s2
    phi = math.atan(-ydd / (zdd + g))
    theta = math.atan(xdd * math.cos(phi) / (zdd + g))
    F = P.mass_kg * (zdd + g) / (math.cos(theta) * math.cos(phi))
    assert r.euler[:2] == pytest.approx([phi, theta]) and r.thrust == pytest.approx(F)


def test_hover_sample():
    z = np.zeros(3)
    r = FM.reference(FlatSample(0.0, np.array([0, 0, 1.0]), z, z, z, z, 0.7, 0.0, 0.0))
    assert np.allclose(r.euler, [0, 0, 0.7]) and r.thrust == pytest.approx(P.weight_n)
    assert np.allclose(r.rotor_speed, P.omega_hover_rad_s)


def test_free_fall_is_refused():
    z = np.zeros(3)
    with pytest.raises(ValueError, match="singular"):
        FM.reference(FlatSample(0.0, z, z, np.array([0, 0, -P.gravity_m_s2]), z, z, 0.0, 0.0, 0.0))


def test_stacked_samples_give_the_per_sample_references():
    samples = [TRAJ.sample(t) for t in TIMES]
    stacked = FlatSample(
        TIMES, *(np.array([getattr(s, f) for s in samples]) for f in ("pos", "vel", "acc", "jerk", "snap",
                                                                       "yaw", "yaw_rate", "yaw_acc"))
    )
    for name in ("euler", "euler_rate", "euler_acc", "body_rate", "body_acc", "torque", "rotor_speed_sq"):
        many = getattr(FM.reference(stacked), name)
        assert many.shape == (len(TIMES), len(getattr(ref(0.1), name)))
        assert np.allclose(many, [getattr(ref(t), name) for t in TIMES], rtol=1e-12, atol=1e-12)
    thesis_form = FlatnessMap(P, torque_model="thesis")
    assert np.allclose(thesis_form.reference(stacked).torque, [thesis_form.reference(s).torque for s in samples])
    assert np.allclose(FM.reference(stacked).thrust, [ref(t).thrust for t in TIMES])
