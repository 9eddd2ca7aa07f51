"""Straight rest-to-rest moves: end points, speed limit, derivatives by finite differences, yaw blend."""

import numpy as np
import pytest

from flightstack.trajectory.moves import MIN_MOVE_S, StraightMove


def test_a_climb_rests_at_both_ends_and_keeps_to_its_speed():
    move = StraightMove([1.0, 2.0, 0.0], [1.0, 2.0, 3.0], 1.0, 1.0)
    t = np.linspace(-0.5, move.duration + 0.5, 4001)
    s = move.sample(t)
    assert np.allclose(s.pos[0], [1, 2, 0]) and np.allclose(s.pos[-1], [1, 2, 3])
    assert np.allclose(s.vel[[0, -1]], 0.0) and np.allclose(s.acc[[0, -1]], 0.0)
    assert np.abs(s.vel[:, 2]).max() == pytest.approx(1.0, rel=1e-6)
    assert np.allclose(s.pos[:, :2], [1, 2])  # straight up
    assert move.duration == pytest.approx(3.0 / 1.0 + 1.0)  # L / v + ramp time


def test_derivatives_are_the_finite_differences_of_the_one_below():
    move = StraightMove([0.0, 0.0, 1.0], [3.0, -2.0, 2.0], 1.5, 0.8)
    t = np.linspace(0.05, move.duration - 0.05, 200)
    h = 1e-5
    up, down, mid = move.sample(t + h), move.sample(t - h), move.sample(t)
    for lower, upper in [("pos", "vel"), ("vel", "acc"), ("acc", "jerk"), ("jerk", "snap")]:
        fd = (getattr(up, lower) - getattr(down, lower)) / (2 * h)
        scale = max(1.0, np.abs(getattr(mid, upper)).max())
        assert np.abs(fd - getattr(mid, upper)).max() < 1e-4 * scale, upper


def test_a_short_move_peaks_lower_and_a_zero_move_only_turns():
    short = StraightMove([0, 0, 0], [0, 0, 0.2], 1.0, 1.0)
    assert np.abs(short.sample(np.linspace(0, short.duration, 1001)).vel).max() < 0.21
    turn = StraightMove([0, 0, 1], [0, 0, 1], 1.0, 1.0, 0.0, 0.5)
    assert turn.duration == 2.0  # two ramps, as a short move: a turn in MIN_MOVE_S would need absurd torques
    assert StraightMove([0, 0, 1], [0, 0, 1], 1.0, 1.0, 0.3).duration == MIN_MOVE_S  # a standstill
    s = turn.sample(np.array([0.0, turn.duration]))
    assert np.allclose(s.pos, [0, 0, 1]) and np.allclose(s.yaw, [0.0, 0.5])


@pytest.mark.parametrize("args", [([0, 0], [0, 0, 1], 1.0, 1.0), ([0, 0, 0], [0, 0, np.nan], 1.0, 1.0),
                                  ([0, 0, 0], [0, 0, 1], 0.0, 1.0), ([0, 0, 0], [0, 0, 1], 1.0, -1.0)])
def test_bad_moves_are_refused(args):
    with pytest.raises(ValueError):
        StraightMove(*args)


def test_a_stop_starts_from_the_moving_state_and_ends_at_rest():
    from flightstack.trajectory.moves import Stop

    p0, v0, a0, j0 = np.array([1.0, 2.0, 3.0]), np.array([2.0, -1.0, 0.5]), np.array([0.3, 0.0, -0.2]), np.ones(3)
    stop = Stop(p0, v0, a0, j0, 0.7)
    s = stop.sample(np.array([0.0, stop.duration, stop.duration + 1.0]))
    assert np.allclose([s.pos[0], s.vel[0], s.acc[0], s.jerk[0]], [p0, v0, a0, j0])
    assert np.allclose(s.vel[1:], 0.0) and np.allclose(s.acc[1:], 0.0) and np.allclose(s.jerk[1:], 0.0)
    assert np.allclose(s.pos[1], stop.end) and np.allclose(s.pos[2], stop.end) and np.allclose(s.yaw, 0.7)
    t = np.linspace(0.05, stop.duration - 0.05, 100)
    h = 1e-5
    up, down, mid = stop.sample(t + h), stop.sample(t - h), stop.sample(t)
    assert np.abs((up.vel - down.vel) / (2 * h) - mid.acc).max() < 1e-4
    assert np.abs((up.jerk - down.jerk) / (2 * h) - mid.snap).max() < 1e-3 * max(1.0, np.abs(mid.snap).max())
