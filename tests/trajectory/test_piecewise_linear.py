import numpy as np
import pytest

from flightstack.trajectory.piecewise_linear import HALF_DISTANCE, PiecewiseLinear

WAYPOINTS = [[0, 0, 1], [6, 0, 1], [6, 4, 3], [1, 5, 2]]
TRAJ = PiecewiseLinear(WAYPOINTS, 20.0)
H = 2e-5


def test_half_distance_is_512_over_525():
    assert HALF_DISTANCE == pytest.approx(512 / 525, rel=1e-14)


def test_total_time_and_segment_times():
    assert TRAJ.duration == pytest.approx(20.0, rel=1e-12)
    # eq. 3.17
    assert np.allclose(TRAJ.segment_times, 5 / 8 * np.sqrt(21 * TRAJ.lengths / TRAJ.a_max))


def test_rest_at_start_end_and_waypoints():
    for t in TRAJ.starts:
        s = TRAJ.sample(t)
        for v in (s.vel, s.acc, s.jerk, s.snap):
            assert np.allclose(v, 0.0, atol=1e-9)
    assert np.allclose(TRAJ.sample(25.0).pos, WAYPOINTS[-1]) and np.allclose(TRAJ.sample(0.0).pos, WAYPOINTS[0])


def test_peak_acceleration_and_speed_ratios_from_samples():
    t = np.linspace(0, TRAJ.duration, 200_001)
    samples = TRAJ.sample(t)
    acc = np.linalg.norm(samples.acc, axis=1)
    assert acc.max() == pytest.approx(512 / 405 * TRAJ.a_max, rel=1e-6)  # docs/errata.md item 13
    speed = np.linalg.norm(samples.vel, axis=1)
    for i, (t0, t1) in enumerate(zip(TRAJ.starts[:-1], TRAJ.starts[1:])):
        on = (t >= t0) & (t <= t1)
        mean = TRAJ.lengths[i] / TRAJ.segment_times[i]
        assert speed[on].max() == pytest.approx(21 / 8 * mean, rel=1e-6)  # docs/errata.md item 14
        # peak acceleration at 2 t_a / 3 into the segment
        t_peak = t[on][np.argmax(acc[on] * (t[on] < t0 + TRAJ.segment_times[i] / 2))]
        assert t_peak - t0 == pytest.approx(2 / 3 * TRAJ.segment_times[i] / 2, abs=2e-4)


def test_each_segment_meets_the_corrected_conditions_of_3_14_to_3_17():
    """docs/errata.md item 12, checked on the samples: a_max from eq. 3.19 computed here from the waypoints,
    then on every segment |acc| = a_max at t_h = t_i / 4, acc = 0 and snap = 0 at t_a = t_i / 2 (the
    conditions that make the mirrored half C4), half the segment covered by t_a (eq. 3.16) and t_i of
    eq. 3.17. The printed C = 4 a_max / t_h^3 would give |acc(t_h)| = 13.8 a_max and acc(t_a) != 0."""
    lengths = np.linalg.norm(np.diff(np.asarray(WAYPOINTS, float), axis=0), axis=1)
    a_max = 525 / 64 * np.sqrt(lengths).sum() ** 2 / TRAJ.duration**2
    t_seg = 5 / 8 * np.sqrt(21 * lengths / a_max)
    assert np.allclose(TRAJ.segment_times, t_seg, rtol=1e-12)
    for t0, t_i, s_i, a, b in zip(TRAJ.starts, t_seg, lengths, WAYPOINTS[:-1], WAYPOINTS[1:]):
        at_h, at_a = TRAJ.sample(t0 + t_i / 4), TRAJ.sample(t0 + t_i / 2)
        assert np.linalg.norm(at_h.acc) == pytest.approx(a_max, rel=1e-9)
        assert np.allclose(at_a.acc, 0.0, atol=1e-9 * a_max)
        assert np.allclose(at_a.snap, 0.0, atol=1e-9 * a_max / t_i**2)
        assert np.allclose(at_a.pos, (np.asarray(a) + np.asarray(b)) / 2, atol=1e-9 * s_i)


@pytest.mark.parametrize("t", np.concatenate([np.linspace(0.01, 19.99, 37), TRAJ.starts[1:-1],
                                              TRAJ.starts[:-1] + TRAJ.segment_times / 2]))
def test_derivatives_match_finite_differences_including_junctions(t):
    s, sp, sm = TRAJ.sample(t), TRAJ.sample(t + H), TRAJ.sample(t - H)
    scale = 1 + np.abs(sp.snap).max()
    assert np.allclose(s.vel, (sp.pos - sm.pos) / (2 * H), atol=1e-6)
    assert np.allclose(s.acc, (sp.vel - sm.vel) / (2 * H), atol=1e-6)
    assert np.allclose(s.jerk, (sp.acc - sm.acc) / (2 * H), atol=1e-5)
    assert np.allclose(s.snap, (sp.jerk - sm.jerk) / (2 * H), atol=1e-4 * scale)


def test_c4_at_every_junction():
    junctions = np.concatenate([TRAJ.starts[1:-1], TRAJ.starts[:-1] + TRAJ.segment_times / 2])
    for t in junctions:
        a, b = TRAJ.sample(t - 1e-9), TRAJ.sample(t + 1e-9)
        for x, y in ((a.pos, b.pos), (a.vel, b.vel), (a.acc, b.acc), (a.jerk, b.jerk), (a.snap, b.snap)):
            assert np.allclose(x, y, atol=1e-6)


@pytest.mark.parametrize(
    "waypoints, time, match",
    [([[0, 0, 0]], 10.0, "two waypoints"), ([[0, 0, 0], [0, 0, 0]], 10.0, "same point"),
     ([[0, 0, 0], [1, 0, np.nan]], 10.0, "finite"), ([[0, 0, 0], [1, 0, 0]], 0.0, "positive")],
)
def test_bad_input_is_refused(waypoints, time, match):
    with pytest.raises(ValueError, match=match):
        PiecewiseLinear(waypoints, time)


def test_vectorized_sampling_matches_scalar_sampling():
    t = np.concatenate([[-1.0], np.linspace(0, TRAJ.duration, 97), [TRAJ.duration + 3.0]])
    many = TRAJ.sample(t)
    assert many.pos.shape == (len(t), 3) and many.yaw.shape == (len(t),)
    for k, x in enumerate(t):
        one = TRAJ.sample(x)
        for f in ("pos", "vel", "acc", "jerk", "snap"):
            assert np.array_equal(getattr(many, f)[k], getattr(one, f))
        assert many.yaw[k] == one.yaw and one.t == x


def test_holds_the_first_point_before_start_and_hovers_after_end():
    before, after = TRAJ.sample(-2.0), TRAJ.sample(TRAJ.duration + 5.0)
    assert np.array_equal(before.pos, WAYPOINTS[0]) and np.array_equal(after.pos, WAYPOINTS[-1])
    for s in (before, after):
        assert not np.any([s.vel, s.acc, s.jerk, s.snap])


@pytest.mark.parametrize("bad, match", [
    ([[0, 0, 1]], "at least two"),
    ([[0, 0, 1], [1, 0, 1], [1, 0, 1]], "waypoints 2 and 3 are the same point"),
    ([[0, 0, 1], [np.nan, 0, 1]], "finite"),
])
def test_bad_waypoints_are_refused(bad, match):
    with pytest.raises(ValueError, match=match):
        PiecewiseLinear(bad, 10.0)
