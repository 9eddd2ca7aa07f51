"""The thesis's 7th-order ramp (3.11-3.12), cruise and mirrored ramp."""

import numpy as np
import pytest

from flightstack.trajectory.speed_profile import (
    SMOOTHSTEP7,
    ConstantSpeed,
    RampCruise,
    time_at_distance,
)

PROFILE = RampCruise(30.0, 4.0, 2.5)
H = 1e-5


def test_coefficients_are_those_of_eq_3_12():
    v, ts = PROFILE.v_max, PROFILE.ramp_time
    A, B, C, D = (SMOOTHSTEP7.coef[k] * v / ts**k for k in (7, 6, 5, 4))
    assert (A, B, C, D) == pytest.approx((-20 * v / ts**7, 70 * v / ts**6, -84 * v / ts**5, 35 * v / ts**4))
    assert np.allclose(SMOOTHSTEP7.coef[:4], 0.0)


def test_boundary_conditions_duration_and_distance():
    assert PROFILE.duration == pytest.approx(30.0 / 4.0 + 2.5)
    ts, T = PROFILE.ramp_time, PROFILE.duration
    for t, dist, speed in ((0.0, 0.0, 0.0), (ts, 4.0 * ts / 2, 4.0), (T - ts, 30.0 - 4.0 * ts / 2, 4.0),
                           (T, 30.0, 0.0)):
        s, v, a, j, snap = PROFILE.evaluate(np.array([t]))[:, 0]
        assert (s, v) == pytest.approx((dist, speed), abs=1e-12)
        assert (a, j, snap) == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)


@pytest.mark.parametrize("t", [0.3, 1.2, 2.5 + 1e-3, 5.0, 9.0, 9.9])
def test_derivatives_match_finite_differences(t):
    d0, dp, dm = (PROFILE.evaluate(np.array([x]))[:, 0] for x in (t, t + H, t - H))
    assert np.allclose(d0[1:], (dp[:-1] - dm[:-1]) / (2 * H), rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("t", [2.5, 7.5])
def test_derivatives_match_one_sided_differences_at_the_junctions(t):
    """The 5th derivative jumps there (s is C4, not C5), so each side is differenced on its own."""
    d0 = PROFILE.evaluate(np.array([t]))[:, 0]
    for side in (1.0, -1.0):
        d1, d2 = (PROFILE.evaluate(np.array([t + side * k * H]))[:, 0] for k in (1, 2))
        one_sided = side * (-3 * d0[:-1] + 4 * d1[:-1] - d2[:-1]) / (2 * H)
        assert np.allclose(d0[1:], one_sided, rtol=1e-6, atol=1e-6)


def test_c4_at_the_junctions():
    for t in (PROFILE.ramp_time, PROFILE.duration - PROFILE.ramp_time):
        a, b = PROFILE.evaluate(np.array([t - 1e-9, t + 1e-9])).T
        assert np.allclose(a, b, atol=1e-6)


def test_ramps_longer_than_the_path_are_refused():
    with pytest.raises(ValueError, match="more than the path"):
        RampCruise(10.0, 5.0, 2.5)
    RampCruise(10.0, 5.0, 2.0)  # exactly the path: ramp up, ramp down, no cruise
    with pytest.raises(ValueError, match="positive"):
        RampCruise(10.0, -1.0, 1.0)


def test_time_at_distance_inverts_the_profile():
    s = np.array([0.0, 1.0, 15.0, 29.9, 30.0])
    t = time_at_distance(PROFILE, s)
    assert np.allclose(PROFILE.evaluate(t)[0], s, atol=1e-9)
    assert time_at_distance(ConstantSpeed(30.0, 3.0), np.array([15.0]))[0] == pytest.approx(5.0)


def test_time_at_distance_is_the_inverse_on_ramps_and_cruise():
    s = np.linspace(0.0, 30.0, 301)
    t = time_at_distance(PROFILE, s)
    assert np.all(np.diff(t) > 0) and t[0] == pytest.approx(0.0, abs=1e-12) and t[-1] == pytest.approx(PROFILE.duration)
    assert np.allclose(PROFILE.evaluate(t)[0], s, atol=1e-9)
