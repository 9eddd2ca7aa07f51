"""Yaw profiles: C2 (here C3), rest at every target, the short way round."""

import math

import numpy as np
import pytest

from flightstack.trajectory.yaw import ConstantYaw, WaypointYaw, yaw_through

TIMES = np.array([0.0, 2.0, 3.5, 6.0])
YAWS = np.array([0.0, 1.0, -0.5, 3.0])
PROFILE = WaypointYaw(TIMES, YAWS)
H = 1e-6


def test_passes_each_target_at_rest():
    psi, rate, acc = PROFILE.evaluate(TIMES)
    assert np.allclose(np.unwrap(psi), np.unwrap(YAWS))
    assert np.allclose(rate, 0.0) and np.allclose(acc, 0.0)


@pytest.mark.parametrize("t", np.concatenate([np.linspace(-1, 7, 33), TIMES]))
def test_rate_and_acceleration_are_the_derivatives(t):
    (_, r0, a0), (pp, rp, _), (pm, rm, _) = (PROFILE.evaluate(np.array([x])) for x in (t, t + H, t - H))
    assert r0[0] == pytest.approx((pp[0] - pm[0]) / (2 * H), abs=1e-6)
    assert a0[0] == pytest.approx((rp[0] - rm[0]) / (2 * H), abs=1e-5)


def test_turns_the_short_way_round():
    psi, _, _ = WaypointYaw([0.0, 1.0], [math.radians(170), math.radians(-170)]).evaluate(np.linspace(0, 1, 11))
    assert np.ptp(psi) == pytest.approx(math.radians(20))


def test_yaw_through_fills_gaps_and_defaults_to_zero():
    assert isinstance(yaw_through([np.nan, np.nan])(np.array([0.0, 1.0])), ConstantYaw)
    assert yaw_through(None)(np.array([0.0]))
    profile = yaw_through([np.nan, 0.5, np.nan, 1.0])(np.array([0.0, 1.0, 2.0, 3.0]))
    psi, _, _ = profile.evaluate(np.array([0.0, 1.0, 2.0, 3.0]))
    assert np.allclose(psi, [0.5, 0.5, 0.5, 1.0])
    with pytest.raises(ValueError, match="increase"):
        WaypointYaw([0.0, 0.0], [0.0, 1.0])
