"""The legs planner: straight legs at the cruise speed, corners inside the acceptance radius, C4 to snap."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flightstack.params import VehicleParams
from flightstack.trajectory.feasibility import FeasibilityChecker, Limits
from flightstack.trajectory.legs import (
    C_A,
    C_J,
    C_S,
    CLOSEST_APPROACH,
    PEAK_PHASES,
    RAMP_SHARE,
    Legs,
    Room,
    plan_legs,
)
from flightstack.trajectory.planning import plan
from flightstack.trajectory.speed_profile import SMOOTHSTEP7

P = VehicleParams()
CHECK = FeasibilityChecker(P)
ROOM = Room.of(P)
FIELDS = ("pos", "vel", "acc", "jerk", "snap")
# a 3D path with every kind of waypoint: fly-through corners of several radii and turns, a stop (radius 0),
# a hold, a point where the path goes straight on, and a reversal
PATH = np.array([[0, 0, 1], [6, 0, 1], [6, 4, 3], [1, 5, 2], [-1, 5.4, 2], [-3, 5.8, 2], [-3, 5.8, 5],
                 [3, -2, 2], [-1, -2, 2], [1, -2, 2]], float)
RADII = np.array([0.5, 1.0, 0.5, 2.0, 1.0, 0.8, 0.0, 1.5, 0.6, 0.3])
HOLDS = np.array([0, 0, 0, 0, 0, 1.5, 0, 0, 0, 0], float)
SPEED = 4.0
TRAJ = Legs(PATH, SPEED, ROOM, RADII, HOLDS)


def survey_grid(rows: int = 10, cols: int = 10, spacing_m: float = 2.0) -> np.ndarray:
    """The issue's lawnmower: rows along x flown the same way, 2 m apart, altitudes 3, 4, 5 m in turn."""
    pts = [(spacing_m * c, spacing_m * r, 3.0 + (r * cols + c) % 3) for r in range(rows) for c in range(cols)]
    return np.array(pts, float)


def _stack(s) -> np.ndarray:
    return np.stack([getattr(s, f) for f in FIELDS])


def _unit(v):
    return v / np.linalg.norm(v)


def _sigma(pts: np.ndarray) -> np.ndarray:
    """sin(theta / 2) of the turn at every interior waypoint, from the geometry."""
    u = np.diff(pts, axis=0)
    u /= np.linalg.norm(u, axis=1)[:, None]
    return np.linalg.norm(u[1:] - u[:-1], axis=1) / 2


def _distance_to_segments(x: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Distance of each point x (N, 3) to the polyline through pts."""
    a, b = pts[:-1], pts[1:]
    ab = b - a
    t = np.clip(np.einsum("nsk,sk->ns", x[:, None, :] - a[None], ab) / np.einsum("sk,sk->s", ab, ab), 0.0, 1.0)
    nearest = a[None] + t[..., None] * ab[None]
    return np.linalg.norm(x[:, None, :] - nearest, axis=2).min(axis=1)


def test_the_blend_peak_constants_are_the_ramps_peaks():
    u = np.linspace(0.0, 1.0, 2_000_001)
    assert np.abs(SMOOTHSTEP7.deriv(1)(u)).max() == pytest.approx(C_A, rel=1e-12) == 35 / 16
    assert np.abs(SMOOTHSTEP7.deriv(2)(u)).max() == pytest.approx(C_J, rel=1e-9)
    assert np.abs(SMOOTHSTEP7.deriv(3)(u)).max() == pytest.approx(C_S, rel=1e-12) == 52.5
    assert CLOSEST_APPROACH == pytest.approx(35 / 128, rel=1e-14)
    # the phases of the check's samples are where the jerk and the snap have their extremes
    jerk, snap = np.abs(SMOOTHSTEP7.deriv(2)(u)), SMOOTHSTEP7.deriv(3)(u)
    assert u[np.argmax(jerk * (u < 0.5))] == pytest.approx(PEAK_PHASES[1], abs=1e-6)
    assert u[np.argmax(snap * (u < 0.5))] == pytest.approx(PEAK_PHASES[0], abs=1e-6)
    assert u[np.argmin(snap)] == pytest.approx(PEAK_PHASES[2], abs=1e-6)


def _random_times(traj, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.sort(rng.uniform(0.0, traj.duration, n))


def test_derivatives_match_finite_differences_including_across_the_joins():
    h = 1e-5
    joins = TRAJ.breakpoints[1:-1]
    dense = _stack(TRAJ.sample(np.linspace(0.0, TRAJ.duration, 100_001)))
    inside = _random_times(TRAJ, 400, 1)
    s, plus, minus = (_stack(TRAJ.sample(x)) for x in (inside, inside + h, inside - h))
    crackle = np.abs((plus[4] - minus[4]) / (2 * h)).max()  # the 5th derivative, for the error across a join
    for n in range(1, 5):
        scale = 1.0 + np.abs(dense[n]).max()
        fd = (plus[n - 1] - minus[n - 1]) / (2 * h)
        assert np.abs(s[n] - fd).max() <= 1e-6 * scale, FIELDS[n]  # error h^2 |d^(n+2) p| / 6 in a piece
    # stencils across a join between two pieces: C4, so up to jerk the error stays h^2-small; the snap's is
    # at most h times the largest 5th derivative (which jumps there)
    straddling = np.concatenate([joins + h / 3, joins - h / 3])
    s, plus, minus = (_stack(TRAJ.sample(x)) for x in (straddling, straddling + h, straddling - h))
    for n in range(1, 5):
        scale = 1.0 + np.abs(dense[n]).max()
        fd = (plus[n - 1] - minus[n - 1]) / (2 * h)
        allowed = 1e-6 * scale + (h * crackle if n == 4 else 0.0)
        assert np.abs(s[n] - fd).max() <= allowed, FIELDS[n]


def test_every_derivative_is_continuous_at_every_breakpoint():
    joins = TRAJ.breakpoints[1:-1]
    right = _stack(TRAJ.sample(joins))
    left = _stack(TRAJ.sample(np.nextafter(joins, -np.inf)))  # the piece before, one ulp before its end
    dense = _stack(TRAJ.sample(np.linspace(0.0, TRAJ.duration, 20_001)))
    for n, field in enumerate(FIELDS):
        scale = 1.0 + np.abs(dense[n]).max()
        jump = np.abs(right[n] - left[n]).max()
        assert jump <= 1e-9 * scale, f"{field} jumps by {jump:.3g} at a breakpoint (scale {scale:.3g})"
    # and acceleration, jerk and snap vanish at every join: the pieces are velocity blends
    assert np.abs(right[2:]).max() <= 1e-9 * (1 + np.abs(dense[2:]).max())


def test_corners_stay_within_the_acceptance_radius_and_the_rest_is_the_straight_legs():
    t = np.linspace(0.0, TRAJ.duration, 200_001)
    s = TRAJ.sample(t)
    off_legs = _distance_to_segments(s.pos, PATH)
    fly_through = np.array([k for k in range(1, len(PATH) - 1) if RADII[k] > 0 and HOLDS[k] == 0])
    near = np.linalg.norm(s.pos[:, None, :] - PATH[fly_through][None], axis=2) <= RADII[fly_through] * (1 + 1e-12)
    on_a_leg = off_legs <= 1e-9
    assert np.all(on_a_leg | near.any(axis=1))  # on a straight leg, or inside the ball of a corner
    # on a leg, away from the corners, the vehicle flies along it
    outside = ~near.any(axis=1)
    seg = np.diff(PATH, axis=0)
    lines = seg / np.linalg.norm(seg, axis=1)[:, None]
    speed = np.linalg.norm(s.vel, axis=1)
    for i, u in enumerate(lines):
        a, b = PATH[i], PATH[i + 1]
        along = np.einsum("nk,k->n", s.pos - a, u)
        on_this = (np.linalg.norm(s.pos - a - along[:, None] * u, axis=1) <= 1e-9) & (along > 0) & (
            along < np.linalg.norm(b - a)) & (speed > 1e-6) & outside
        leg_points = a + np.linspace(0, 1, 1001)[:, None] * (b - a)
        free = np.all(np.linalg.norm(leg_points[:, None, :] - PATH[fly_through][None], axis=2)
                      > RADII[fly_through] * 1.01, axis=1)
        assert on_this.any() == free[1:-1].any()  # the leg is flown wherever no corner's ball covers it
        if not on_this.any():
            continue
        cross = np.linalg.norm(np.cross(s.vel[on_this], u), axis=1)
        assert cross.max() <= 1e-9 * (1 + speed.max())
    # each corner passes its waypoint in the middle of its blend at the derived closest approach
    # (35/128) sigma d, within the radius; no sample comes closer
    sigma = _sigma(PATH)
    apex = TRAJ.sample(TRAJ.waypoint_times).pos
    for k in fly_through:
        assert TRAJ.cut_m[k] <= RADII[k] * (1 + 1e-12)
        passing = np.linalg.norm(apex[k] - PATH[k])
        assert passing == pytest.approx(35 / 128 * sigma[k - 1] * TRAJ.cut_m[k], rel=1e-9, abs=1e-12)
        assert np.linalg.norm(s.pos - PATH[k], axis=1).min() >= passing * (1 - 1e-9)


def test_a_corner_is_passed_at_the_middle_of_its_blend_at_v_cos_half_the_turn():
    sigma = _sigma(PATH)
    passing = TRAJ.sample(TRAJ.waypoint_times)
    for k in range(1, len(PATH) - 1):
        v = TRAJ.corner_speeds_m_s[k]
        assert np.linalg.norm(passing.vel[k]) == pytest.approx(v * math.sqrt(1 - sigma[k - 1] ** 2), abs=1e-9)
        # on the bisector, inside the corner
        toward = _unit(PATH[k - 1] - PATH[k]) + _unit(PATH[k + 1] - PATH[k])
        offset = passing.pos[k] - PATH[k]
        if v > 0 and np.linalg.norm(toward) > 1e-9:
            assert np.linalg.norm(np.cross(offset, toward)) <= 1e-9
            assert offset @ toward > 0


def test_a_stop_is_a_rest_on_the_waypoint_and_a_hold_lasts_its_time():
    at = TRAJ.waypoint_times
    for k in (6, 5):  # radius 0: a stop; a hold of 1.5 s
        assert TRAJ.corner_speeds_m_s[k] == 0.0
    k = 6
    s = TRAJ.sample(at[k])
    assert np.allclose(s.pos, PATH[k], atol=1e-9)
    assert np.abs(_stack(s)[1:]).max() <= 1e-9
    k = 5
    during = TRAJ.sample(np.linspace(at[k], at[k] + HOLDS[k], 101))
    assert np.allclose(during.pos, PATH[k], atol=1e-9)
    assert np.abs(_stack(during)[1:]).max() <= 1e-9
    after = TRAJ.sample(at[k] + HOLDS[k] + 0.2)
    assert np.linalg.norm(after.vel) > 1e-3  # and then it leaves
    # the path turns there without a blend: it goes through the waypoint exactly
    t = np.linspace(0.0, TRAJ.duration, 200_001)
    assert np.linalg.norm(TRAJ.sample(t).pos - PATH[6], axis=1).min() <= 1e-3


def test_it_starts_and_ends_at_rest_and_hovers_after():
    for t, point in ((-1.0, PATH[0]), (0.0, PATH[0]), (TRAJ.duration, PATH[-1]), (TRAJ.duration + 5.0, PATH[-1])):
        s = TRAJ.sample(t)
        assert np.allclose(s.pos, point, atol=1e-9)
        assert np.abs(_stack(s)[1:]).max() <= 1e-9


def test_the_speed_never_exceeds_the_cruise_and_reaches_it_on_a_long_leg():
    t = np.concatenate([np.linspace(0.0, TRAJ.duration, 200_001),
                        (TRAJ.breakpoints[:-1, None] + np.diff(TRAJ.breakpoints)[:, None] * PEAK_PHASES).ravel()])
    speed = np.linalg.norm(TRAJ.sample(t).vel, axis=1)
    assert speed.max() <= SPEED * (1 + 1e-12)
    assert speed.max() == pytest.approx(SPEED, rel=1e-9)  # the 8 m leg is long enough


def test_sampling_a_float_gives_the_array_sample_element_by_element():
    times = np.concatenate([_random_times(TRAJ, 25, 7), TRAJ.breakpoints[:12], [-0.5, TRAJ.duration + 1.0]])
    stacked = TRAJ.sample(times)
    for i, t in enumerate(times):
        one = TRAJ.sample(float(t))
        assert one.t == t and np.ndim(one.yaw) == 0
        for field in FIELDS:
            assert np.array_equal(getattr(one, field), getattr(stacked, field)[i]), field


def test_a_zero_radius_everywhere_stops_at_every_waypoint_like_linear():
    traj = Legs(PATH, SPEED, ROOM, np.zeros(len(PATH)))
    assert np.all(traj.corner_speeds_m_s == 0.0)
    s = traj.sample(traj.waypoint_times)
    assert np.allclose(s.pos, PATH, atol=1e-9)
    assert np.abs(_stack(s)[1:]).max() <= 1e-9
    # and a fly-through is faster than stopping
    assert TRAJ.duration - HOLDS.sum() < traj.duration


# --- the budgets: what the limits leave a blend ----------------------------------------------------------------


@given(st.floats(-1.0, 1.0), st.floats(0.0, 2 * math.pi), st.sampled_from([20.0, 35.0, 45.0, 60.0]))
def test_the_acceleration_limit_puts_tilt_or_thrust_exactly_at_its_bound(e_z, azimuth, tilt_deg):
    limits = Limits(tilt_max_deg=tilt_deg)
    room = Room.of(P, limits)
    e_h = math.sqrt(1 - e_z**2)
    e = np.array([e_h * math.cos(azimuth), e_h * math.sin(azimuth), e_z])
    a_max = float(room.accel_limit(e_z))
    check = FeasibilityChecker(P, limits)
    g = P.gravity_m_s2

    def tilt_and_thrust(a):
        f = a * e + [0, 0, g]
        return math.degrees(math.acos(min(1.0, f[2] / np.linalg.norm(f)))), P.mass_kg * np.linalg.norm(f)

    # every acceleration up to the limit keeps tilt and thrust within the checker's bounds ...
    for a in np.linspace(0, a_max, 50):
        tilt, thrust = tilt_and_thrust(a)
        assert tilt <= tilt_deg * (1 + 1e-9)
        assert check.thrust_lo * (1 - 1e-9) <= thrust <= check.thrust_hi * (1 + 1e-9)
    # ... and at the limit one of them is exactly at its bound
    tilt, thrust = tilt_and_thrust(a_max)
    assert min(abs(tilt - tilt_deg) / tilt_deg, abs(thrust - check.thrust_hi) / check.thrust_hi,
               abs(thrust - check.thrust_lo) / check.thrust_lo) < 1e-9


def test_the_budget_leaves_the_rotor_band_to_the_torque_a_blend_needs():
    # a level blend along x uses no Euler yaw coupling: the budget is the documented closed form
    budget = ROOM.budget(np.array([1.0, 0.0, 0.0]), 0.5)
    g = P.gravity_m_s2
    accel = 0.5 * g * math.tan(math.radians(45.0))  # the tilt binds along a level direction
    f_max, f_min = math.hypot(g, accel), g
    k, m = P.thrust_coeff_n_s2, P.mass_kg
    lo, hi = Limits().rotor_band(P)
    spare = min(hi**2 - m * f_max / (4 * k), m * f_min / (4 * k) - lo**2)
    alpha = spare * 2 * P.arm_length_m * k / P.inertia_xx_kg_m2
    assert float(budget.accel_m_s2) == pytest.approx(accel, rel=1e-12)
    assert float(budget.snap_m_s4) == pytest.approx(alpha * f_min / 2, rel=1e-12)
    assert float(budget.jerk_m_s3) == pytest.approx(f_min * math.sqrt(alpha) / 2, rel=1e-12)
    # a diagonal direction pays for the Euler angles' yaw coupling
    diagonal = ROOM.budget(np.array([1.0, 1.0, 0.0]) / math.sqrt(2), 0.5)
    assert float(diagonal.jerk_m_s3) < float(budget.jerk_m_s3)
    assert float(diagonal.snap_m_s4) < float(budget.snap_m_s4)


# --- property tests over random paths --------------------------------------------------------------------------

point = st.tuples(st.floats(-8, 8), st.floats(-8, 8), st.floats(0.5, 6))


@settings(max_examples=40, deadline=None)
@given(st.lists(point, min_size=2, max_size=7), st.floats(0.3, 12.0), st.integers(0, 2**31 - 1))
def test_random_paths_are_c4_at_rest_at_the_ends_within_the_radii_and_the_cruise(points, speed, seed):
    pts = np.array(points, float)
    steps = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    if np.any(steps < 1e-2):
        return  # repeated or nearly repeated points (validated_waypoints refuses exact repeats)
    rng = np.random.default_rng(seed)
    radii = rng.uniform(0.0, 3.0, len(pts)) * (rng.uniform(size=len(pts)) > 0.2)  # some stops
    traj, report, _ = plan_legs(pts, CHECK, speed, radii)
    assert report.feasible, report.worst.describe()
    t = np.concatenate([np.linspace(0, traj.duration, 4001),
                        (traj.breakpoints[:-1, None] + np.diff(traj.breakpoints)[:, None] * PEAK_PHASES).ravel()])
    s = traj.sample(t)
    assert np.linalg.norm(s.vel, axis=1).max() <= speed * (1 + 1e-12)
    ends = traj.sample(np.array([0.0, traj.duration]))
    assert np.allclose(ends.pos, pts[[0, -1]], atol=1e-9) and np.abs(_stack(ends)[1:]).max() <= 1e-9
    # within the radius of a fly-through waypoint, or on a leg
    flies = [k for k in range(1, len(pts) - 1) if traj.corner_speeds_m_s[k] > 0]
    near = np.zeros(len(t), bool)
    for k in flies:
        near |= np.linalg.norm(s.pos - pts[k], axis=1) <= radii[k] * (1 + 1e-9)
    assert np.all(near | (_distance_to_segments(s.pos, pts) <= 1e-8))
    # continuity of every derivative at the joins
    joins = traj.breakpoints[1:-1]
    if len(joins):
        right, left = _stack(traj.sample(joins)), _stack(traj.sample(np.nextafter(joins, -np.inf)))
        dense = _stack(s)
        for n in range(5):
            assert np.abs(right[n] - left[n]).max() <= 1e-9 * (1 + np.abs(dense[n]).max())


# --- the planner: registration, limits, the survey grid ---------------------------------------------------------


@pytest.fixture(scope="module")
def survey():
    pts = survey_grid()
    return pts, plan("legs", pts, P, speed_m_s=5.0, radii_m=np.full(len(pts), 2.0))


def test_the_survey_grid_is_the_issues_383_m_of_straight_legs():
    pts = survey_grid()
    assert len(pts) == 100
    assert round(float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())) == 383


def test_the_plan_is_feasible_and_a_1_ms_check_agrees(survey):
    _, result = survey
    assert result.planner == "legs" and result.report.feasible and result.shortest_time_s is None
    fine = FeasibilityChecker(P, Limits(grid_s=0.001)).check(result.trajectory)  # 1 ms, 64 per piece at least
    assert fine.feasible
    assert fine.worst.utilization <= result.report.worst.utilization * 1.01  # the phases see the peaks
    assert result.report.peak_speed_m_s == pytest.approx(5.0, rel=1e-6)
    # the derived budgets suffice as they are: no flight had to be flown again with smaller ones
    assert not any("flown again" in note for note in result.notes)
    direct = CHECK.check(TRAJ)  # the checker's own grid, 64 samples per piece at least
    assert direct.feasible, direct.worst.describe()


def _ramp_time(direction: np.ndarray, dv: float) -> float:
    """T(dv) = max(C_A dv / a, sqrt(C_J dv / j), cbrt(C_S dv / s)) of a speed change along a leg."""
    budget = ROOM.budget(direction, RAMP_SHARE)
    a, j, s = (float(x) for x in (budget.accel_m_s2, budget.jerk_m_s3, budget.snap_m_s4))
    return max(C_A * dv / a, math.sqrt(C_J * dv / j), (C_S * dv / s) ** (1 / 3))


def _time_bounds(pts: np.ndarray, traj: Legs, speed: float) -> tuple[float, float]:
    """(lower, upper) bounds on the duration from the geometry, the corner speeds and cut-backs (checked
    against the samples above) and the ramp law of the documented budgets:

    * lower: nothing is flown faster than the cruise V, so T >= path length / V;
    * upper: on the straight part l_i of leg i between corner speeds v and w the speed rises to a peak
      p <= V and falls. When it reaches V it takes l_i / V plus what the ramps lose, each less than its
      own time: <= l_i / V + T(V - v) + T(V - w); when it does not, there is no cruise and it takes
      T(p - v) + T(p - w) <= T(V - v) + T(V - w). It never falls below min(v, w), so it also takes at most
      l_i / min(v, w). A corner's blend covers 2 d at the corner speed v_k in 2 d / v_k.
    """
    t = np.linspace(0.0, traj.duration, 400_001)
    path_length = float(np.linalg.norm(np.diff(traj.sample(t).pos, axis=0), axis=1).sum())
    seg = np.diff(pts, axis=0)
    lengths = np.linalg.norm(seg, axis=1)
    v, d = traj.corner_speeds_m_s, traj.cut_m
    upper = 0.0
    for i, u in enumerate(seg / lengths[:, None]):
        straight = lengths[i] - d[i] - d[i + 1]
        leg = straight / speed + _ramp_time(u, speed - v[i]) + _ramp_time(-u, speed - v[i + 1])
        if min(v[i], v[i + 1]) > 0:
            leg = min(leg, straight / min(v[i], v[i + 1]))
        upper += leg
    upper += sum(2 * d[k] / v[k] for k in range(len(pts)) if v[k] > 0)
    return path_length / speed, upper + traj.holds_s.sum()


def test_the_survey_grid_flies_in_the_time_its_legs_and_corners_account_for(survey):
    pts, result = survey
    lower, upper = _time_bounds(pts, result.trajectory, 5.0)
    assert lower <= result.trajectory.duration <= upper
    # Not within 1.3 times the straight-leg time (383 m / 5 m/s = 76.5 s): the grid zigzags 1 to 2 m in
    # altitude every 2 m, so most of its 72-degree corners have a cut-back of at most 1.41 m (half the
    # 2.83 m leg), which at the budgets' 5 to 6 m/s^2 allows about 2.5 m/s; see the benchmark's figure.


def test_a_survey_with_long_legs_flies_in_about_its_straight_time():
    # a photogrammetry pattern: 40 m rows 8 m apart at one altitude, the usual 2 m acceptance radius
    pts = np.array([(40.0 * (r % 2 if c == 0 else 1 - r % 2), 8.0 * r, 20.0) for r in range(6) for c in range(2)])
    speed = 5.0
    result = plan("legs", pts, P, speed_m_s=speed, radii_m=np.full(len(pts), 2.0))
    straight_time = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()) / speed
    assert result.report.feasible
    lower, upper = _time_bounds(pts, result.trajectory, speed)
    assert lower <= result.trajectory.duration <= upper
    # The legs are long enough for full ramps, so the time is the straight-leg time plus what each waypoint
    # loses: a ramp between v and V loses T(V - v) (V - v) / (2 V) < T(V - v) / 2 against the cruise, a
    # corner has one on each side and its blend covers 2 d in 2 d / v instead of 2 d / V; the ends lose a
    # ramp from rest each. With the corner speeds it flies (about 3 m/s through the 2 m cut-backs) that is
    # a second or so per corner, well within 1.3 times the 56 s of straight legs.
    traj, v, d = result.trajectory, result.trajectory.corner_speeds_m_s, result.trajectory.cut_m
    seg = np.diff(pts, axis=0)
    units = seg / np.linalg.norm(seg, axis=1)[:, None]
    loss = (_ramp_time(units[0], speed) + _ramp_time(-units[-1], speed)) / 2
    for k in range(1, len(pts) - 1):
        assert 0 < v[k] < speed  # every corner is flown through, slower than the cruise
        loss += (_ramp_time(-units[k - 1], speed - v[k]) + _ramp_time(units[k], speed - v[k])) / 2
        loss += 2 * d[k] * (1 / v[k] - 1 / speed)
    assert traj.duration <= straight_time + loss <= 1.3 * straight_time


def test_the_planner_is_registered_and_refuses_what_it_cannot_do():
    result = plan("legs", PATH, P, speed_m_s=SPEED, radii_m=RADII, holds_s=HOLDS)
    assert result.trajectory.duration == pytest.approx(TRAJ.duration, rel=1e-12)
    with pytest.raises(ValueError, match="cruise speed, not a total time"):
        plan("legs", PATH, P, time_s=30.0)
    with pytest.raises(ValueError, match="holds go with the legs planner only"):
        plan("minsnap", PATH, P, holds_s=HOLDS)
    with pytest.raises(ValueError, match="acceptance radii"):
        plan("legs", PATH, P, radii_m=[1.0, 2.0])
    default = plan("legs", PATH, P)  # no speed: the default cruise, said in the notes
    assert any("no speed given" in note for note in default.notes) and default.report.feasible


def test_a_cruise_the_corners_do_not_allow_is_flown_slower_with_a_note():
    zigzag = np.array([[2.0 * i, 1.5 * (i % 2), 2.0] for i in range(12)])
    result = plan("legs", zigzag, P, speed_m_s=15.0, radii_m=np.full(12, 0.5))
    assert result.report.feasible
    assert result.report.peak_speed_m_s < 15.0
    assert any("not reached" in note for note in result.notes)


def test_yaw_follows_the_waypoint_yaws_at_their_passage():
    yaws = np.array([0.0, 0.5, np.nan, -0.5, 0.0, 0.3, 0.3, 1.0, 0.0, 0.0])
    result = plan("legs", PATH, P, speed_m_s=SPEED, radii_m=RADII, holds_s=HOLDS, yaws_rad=yaws)
    traj = result.trajectory
    s = traj.sample(traj.waypoint_times)
    filled = np.array([0.0, 0.5, 0.5, -0.5, 0.0, 0.3, 0.3, 1.0, 0.0, 0.0])
    assert np.allclose(s.yaw, filled, atol=1e-12) and np.allclose(s.yaw_rate, 0.0, atol=1e-9)
    assert result.report == FeasibilityChecker(P).check(traj, traj.check_times(Limits().grid_s))
