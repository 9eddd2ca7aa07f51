import numpy as np
import pytest
from hypothesis import assume, example, given
from hypothesis import strategies as st

from flightstack.model.mixer import Mixer
from flightstack.params import VehicleParams

P = VehicleParams()
MIX = Mixer(P)
W = MIX.omega_sq_max
unit = st.floats(0.0, 1.0)


def test_inverse_is_the_inverse():
    assert np.allclose(MIX.matrix @ MIX.inverse, np.eye(4), atol=1e-12)
    assert np.allclose(np.linalg.inv(MIX.matrix), MIX.inverse, rtol=1e-12)


def test_hover():
    out = MIX.allocate(P.weight_n, np.zeros(3))
    assert np.allclose(out.rotor_speed, P.omega_hover_rad_s) and not out.saturated


@given(unit, unit, unit, unit)
@example(0.0, 0.0, 0.0, 5e-324)  # a denormal request: the scale's ratio was noise, and read as saturation
def test_feasible_requests_are_exact(a, b, c, d):
    sq = np.array([a, b, c, d]) * W
    F, tau = MIX.wrench(sq)
    out = MIX.allocate(F, tau)
    assert np.allclose(out.rotor_speed_sq, sq, atol=1e-9 * W)
    assert not out.saturated and out.limits() == []


requests = st.tuples(
    st.floats(-2.0, 14.0), st.floats(-1.5, 1.5), st.floats(-1.5, 1.5), st.floats(-0.5, 0.5)
)


@given(requests)
def test_outputs_always_within_limits(req):
    F, tx, ty, tz = req
    out = MIX.allocate(F, np.array([tx, ty, tz]))
    assert np.all(out.rotor_speed_sq >= 0) and np.all(out.rotor_speed_sq <= W)
    assert np.allclose(MIX.wrench(out.rotor_speed_sq)[1], out.torque)


@given(requests)
def test_priority_thrust_then_roll_pitch_then_yaw(req):
    F, tx, ty, tz = req
    out = MIX.allocate(F, np.array([tx, ty, tz]))
    F_clamped = min(max(F, 0.0), 4 * P.f_max_n)
    assert out.thrust == pytest.approx(F_clamped, abs=1e-9)
    assert out.thrust_limited == (F != F_clamped)
    s = out.roll_pitch_scale
    assert 0.0 <= s <= 1.0
    assert out.torque[0] == pytest.approx(s * tx, abs=1e-9)
    assert out.torque[1] == pytest.approx(s * ty, abs=1e-9)
    if s == 1.0 and not out.yaw_limited:
        assert out.torque[2] == pytest.approx(tz, abs=1e-9)


@given(requests)
def test_roll_pitch_scale_is_the_largest_feasible(req):
    F, tx, ty, tz = req
    out = MIX.allocate(F, np.array([tx, ty, tz]))
    assume(out.roll_pitch_scale < 1.0 and abs(tx) + abs(ty) > 1e-6)
    s_more = out.roll_pitch_scale * 1.01 + 1e-3
    # with more roll/pitch no yaw torque keeps every rotor in range (checked on a fine yaw grid)
    F_c = out.thrust
    for tz_try in np.linspace(-1.0, 1.0, 2001):
        sq = MIX.rotor_speed_sq(F_c, np.array([s_more * tx, s_more * ty, tz_try]))
        assert not (np.all(sq >= -1e-12 * W) and np.all(sq <= W * (1 + 1e-12)))


@given(st.floats(3.0, 7.0), st.floats(-0.3, 0.3), st.floats(-0.3, 0.3), st.floats(-1.0, 1.0))
def test_yaw_is_given_up_first_and_moved_to_nearest_feasible(F, tx, ty, tz):
    out = MIX.allocate(F, np.array([tx, ty, tz]))
    assume(out.roll_pitch_scale == 1.0)
    if out.yaw_limited:
        # any yaw torque closer to the request is infeasible
        closer = out.torque[2] + 1e-4 * np.sign(tz - out.torque[2])
        sq = MIX.rotor_speed_sq(F, np.array([tx, ty, closer]))
        assert np.any(sq < 0) or np.any(sq > W)
        assert "yaw" in out.limits()
    else:
        assert out.torque[2] == pytest.approx(tz, abs=1e-9)


def test_limit_report_names_rotors():
    out = MIX.allocate(12.0, np.array([0.0, 0.0, 0.0]))
    assert out.thrust_limited and out.limits() == ["thrust"] and out.rotor_at_max.all()
    out = MIX.allocate(0.0, np.zeros(3))
    assert out.rotor_at_min.all() and not out.saturated
