import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from flightstack.params import VehicleParams
from sitl.layout import motor_constants
from sitl.physics import motor_torque_accel, rotor_accel, rotor_speed_after

P = VehicleParams(esc_gain_1_s=20000.0)  # a stiff ESC, so that command steps saturate the motor
C, ALPHA, KC = motor_constants(P)
WMAX = P.omega_max_rad_s


def speed(w0, cmd, t, params=P):
    c, alpha, kc = motor_constants(params)
    return rotor_speed_after(w0, cmd, t, c, alpha, kc)


def rk4_reference(w0, cmd, t, n=20000):
    """Independent check: integrate eq. 1.11 with 1.13 by RK4 on a fine grid."""
    h, w = t / n, w0
    for _ in range(n):
        k1 = rotor_accel(w, cmd, C, ALPHA, KC)
        k2 = rotor_accel(w + h / 2 * k1, cmd, C, ALPHA, KC)
        k3 = rotor_accel(w + h / 2 * k2, cmd, C, ALPHA, KC)
        k4 = rotor_accel(w + h * k3, cmd, C, ALPHA, KC)
        w += h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return w


@pytest.mark.parametrize(
    "w0, cmd", [(0.0, WMAX), (WMAX, 0.0), (150.0, 200.0), (200.0, 196.0), (296.0, 20.0), (10.0, 290.0)]
)
def test_closed_form_matches_numerical_integration(w0, cmd):
    for t in (5e-5, 2e-4, 1e-3, 4e-3):
        assert speed(w0, cmd, t) == pytest.approx(rk4_reference(w0, cmd, t), rel=1e-9, abs=1e-9)


@given(st.floats(0.0, 1.2 * WMAX), st.floats(0.0, WMAX), st.floats(1e-6, 0.02))
def test_closed_form_obeys_eq_1_11(w0, cmd, t):
    """Its time derivative (central difference) equals (T_mot - b w^2) / J_act."""
    h = 1e-8
    fd = (speed(w0, cmd, t + h) - speed(w0, cmd, t - h)) / (2 * h)
    w = speed(w0, cmd, t)
    # the saturation switch is a kink in w(t): skip a difference that straddles it
    kink = abs(speed(w0, cmd, t + 2 * h) - 2 * w + speed(w0, cmd, t - 2 * h)) > 1e-5
    if not kink:
        assert fd == pytest.approx(rotor_accel(w, cmd, C, ALPHA, KC), rel=1e-5, abs=1e-2)


def test_saturated_acceleration_is_exactly_eq_1_11():
    # a full step up saturates at +T_max, a full step down at -T_max
    for w0, cmd, sign in ((0.0, WMAX, 1.0), (WMAX, 0.0, -1.0)):
        for t in (0.0, 2e-5, 5e-5):
            w = speed(w0, cmd, t)
            assert motor_torque_accel(w, cmd, C, ALPHA, KC) == sign * ALPHA
            expected = (sign * P.motor_torque_max_nm - P.drag_coeff_nm_s2 * w * w) / P.rotor_inertia_kg_m2
            assert rotor_accel(w, cmd, C, ALPHA, KC) == pytest.approx(expected, rel=1e-12)
            h = 1e-9
            fd = (speed(w0, cmd, t + h) - speed(w0, cmd, max(t - h, 0.0))) / (h + min(t, h))
            assert fd == pytest.approx(expected, rel=1e-4)


@given(
    st.floats(0.0, 2 * WMAX),
    st.one_of(st.floats(0.0, WMAX), st.sampled_from([0.0, WMAX])),
    st.floats(0.0, 1.0),
    st.one_of(st.floats(0.0, 50000.0), st.just(0.0)),
)
def test_rotor_never_spins_backwards(w0, cmd, t, kc):
    p = VehicleParams(esc_gain_1_s=kc)
    w = speed(w0, cmd, t, p)
    assert w >= 0.0 and math.isfinite(w)
    # and it moves monotonically towards the command
    assert min(w0, cmd) - 1e-9 <= w <= max(w0, cmd) + 1e-9


def test_converges_to_command_with_the_hover_time_constant():
    p = VehicleParams()
    wh = p.omega_hover_rad_s
    tau = p.rotor_time_constant_hover_s
    w = speed(wh - 1.0, wh, tau, p)
    assert wh - w == pytest.approx(math.exp(-1.0), rel=0.02)
    assert speed(0.0, wh, 0.05, p) == pytest.approx(wh, abs=1e-9)


def test_without_esc_gain_the_motor_never_saturates():
    p = VehicleParams(esc_gain_1_s=0.0)
    c, alpha, kc = motor_constants(p)
    for w in np.linspace(0.0, WMAX, 7):
        for cmd in np.linspace(0.0, WMAX, 7):
            assert abs(motor_torque_accel(w, cmd, c, alpha, kc)) <= alpha
            assert motor_torque_accel(w, cmd, c, alpha, kc) == pytest.approx(c * cmd * cmd)
