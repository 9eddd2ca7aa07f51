"""The spline trajectory: analytic derivatives to snap, C4 (quintic) against C2 (the thesis's cubic)."""

import numpy as np
import pytest

from flightstack.trajectory.speed_profile import RampCruise
from flightstack.trajectory.spline import SplinePath, SplineTrajectory

WAYPOINTS = np.array([[0, 0, 1], [3, 1, 1.5], [5, 4, 2], [3, 7, 3], [-1, 6, 2.5], [-2, 2, 1.5]], float)
H = 1e-5


def trajectory(degree):
    path = SplinePath(WAYPOINTS, degree=degree)
    return SplineTrajectory(path, RampCruise(path.length, 3.0, 2.0))


QUINTIC, CUBIC = trajectory(5), trajectory(3)


def junctions(traj):
    """Knot times and the ends of both ramps."""
    ts, T = traj.profile.ramp_time, traj.duration
    return np.concatenate([traj.knot_times()[1:-1], [ts, T - ts]])


def test_passes_every_waypoint_and_rests_at_both_ends():
    for traj in (QUINTIC, CUBIC):
        assert np.allclose(traj.sample(traj.knot_times()).pos, WAYPOINTS, atol=1e-9)
        for t in (0.0, traj.duration, traj.duration + 4.0):
            s = traj.sample(t)
            assert not np.any(np.abs([s.vel, s.acc, s.jerk, s.snap]) > 1e-9)
        assert np.allclose(traj.sample(-1.0).pos, WAYPOINTS[0])


def test_arc_length_by_quadrature_matches_a_fine_polyline():
    path = QUINTIC.path
    rho = np.linspace(0, path.knots[-1], 400_001)
    pts = path.derivatives(rho)[0]
    chords = np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()
    assert path.length == pytest.approx(chords, rel=1e-9)
    s = np.linspace(0, path.length, 57)
    assert np.allclose(path.arc_length(path.parameter_at(s)), s, atol=1e-11)


def test_the_speed_along_the_path_is_the_profile():
    t = np.linspace(0, QUINTIC.duration, 301)
    speed = np.linalg.norm(QUINTIC.sample(t).vel, axis=1)
    assert np.allclose(speed, QUINTIC.profile.evaluate(t)[1], atol=1e-9)


def _fd_check(traj, t, atol):
    s, sp, sm = traj.sample(t), traj.sample(t + H), traj.sample(t - H)
    names = ["pos", "vel", "acc", "jerk", "snap"]
    for lower, higher, tol in zip(names, names[1:], atol):
        fd = (getattr(sp, lower) - getattr(sm, lower)) / (2 * H)
        assert np.allclose(getattr(s, higher), fd, atol=tol), (higher, t)


@pytest.mark.parametrize("t", np.linspace(0.05, QUINTIC.duration - 0.05, 41))
def test_quintic_derivatives_match_finite_differences(t):
    _fd_check(QUINTIC, t, (1e-7, 1e-6, 1e-5, 1e-4))


@pytest.mark.parametrize("k", range(6))
def test_quintic_derivatives_match_finite_differences_at_knots_and_ramp_ends(k):
    _fd_check(QUINTIC, junctions(QUINTIC)[k], (1e-7, 1e-6, 1e-5, 1e-3))


def test_quintic_is_c4_at_every_knot_and_junction():
    for t in junctions(QUINTIC):
        a, b = QUINTIC.sample(t - 1e-9), QUINTIC.sample(t + 1e-9)
        for f in ("pos", "vel", "acc", "jerk", "snap"):
            assert np.allclose(getattr(a, f), getattr(b, f), atol=1e-5), (f, t)


def test_cubic_jerk_jumps_at_the_knots():
    """docs/errata.md item 11: the thesis's cubic is C2; jerk jumps at each knot, the quintic's does not."""
    jumps = []
    for t in CUBIC.knot_times()[1:-1]:
        a, b = CUBIC.sample(t - 1e-9), CUBIC.sample(t + 1e-9)
        assert np.allclose(a.acc, b.acc, atol=1e-6)
        jumps.append(np.linalg.norm(b.jerk - a.jerk))
    assert min(jumps) > 0.05 and max(jumps) > 1.0
    # away from the knots the cubic's derivatives are right too, to jerk
    t = 0.5 * (CUBIC.knot_times()[2] + CUBIC.knot_times()[3])
    _fd_check(CUBIC, t, (1e-7, 1e-6, 1e-5, 1e-3))


def test_vectorized_sampling_matches_scalar_sampling():
    t = np.linspace(-0.5, QUINTIC.duration + 0.5, 23)
    many = QUINTIC.sample(t)
    for k, x in enumerate(t):
        one = QUINTIC.sample(x)
        for f in ("pos", "vel", "acc", "jerk", "snap"):
            # Newton stops when the worst sample of a call has converged: agreement to round-off, not bits
            assert np.allclose(getattr(many, f)[k], getattr(one, f), rtol=1e-9, atol=1e-9)


def test_bad_paths_are_refused():
    with pytest.raises(ValueError, match="same point"):
        SplinePath([[0, 0, 1], [0, 0, 1], [1, 0, 1]])
    with pytest.raises(ValueError, match="degree"):
        SplinePath(WAYPOINTS, degree=4)
    with pytest.raises(ValueError, match="differs"):
        SplineTrajectory(QUINTIC.path, RampCruise(1.0, 1.0, 0.5))


@pytest.mark.parametrize("degree", [3, 5])
def test_through_two_waypoints_the_path_is_their_line(degree):
    path = SplinePath([[0, 0, 1], [5, 0, 1]], degree=degree)
    rho = np.linspace(0, path.knots[-1], 11)
    pos, _, *higher = path.derivatives(rho)
    assert path.length == pytest.approx(5.0) and np.allclose(pos[:, 1:], [0.0, 1.0])
    assert np.all(np.diff(pos[:, 0]) > 0) and not np.any(higher)


def test_every_cusp_is_found_between_samples_and_named():
    # there and back twice: two cusps of the same depth (which one is slower is a rounding tie)
    with pytest.raises(ValueError, match=r"almost stops and turns back near waypoints 2 and 3 "):
        SplinePath([[0, 0, 1], [5, 0, 1], [0, 0, 1], [5, 0, 1]])
    with pytest.raises(ValueError, match=r"turns back near waypoint 2 "):  # one cusp, named alone
        SplinePath([[0, 0, 1], [5, 0, 1], [0, 0, 1]])
