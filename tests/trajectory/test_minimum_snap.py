import math

import numpy as np
import pytest

from flightstack.trajectory.minimum_snap import MinimumSnap, allocate_times
from flightstack.trajectory.yaw import ConstantYaw, WaypointYaw

WAYPOINTS = np.array([[0, 0, 1], [3, 0, 1.5], [4, 3, 2.5], [1, 4, 2], [-1, 1, 1], [0, -1, 1.2]], dtype=float)
TIMES = np.array([2.0, 1.5, 2.5, 1.8, 1.2])
TRAJ = MinimumSnap(WAYPOINTS, TIMES)
FIELDS = ("pos", "vel", "acc", "jerk", "snap")
H = 1e-5


def _rng_case(seed: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return rng.uniform(-5, 5, (m, 3)), rng.uniform(0.5, 3.0, m - 1)


CASES = [(WAYPOINTS, TIMES), (WAYPOINTS[:2], TIMES[:1]), (WAYPOINTS[:3], TIMES[:2]), _rng_case(1, 9),
         (WAYPOINTS[:4], np.array([0.3, 4.0, 0.8]))]


def _derivs(s) -> np.ndarray:
    return np.stack([getattr(s, f) for f in FIELDS])


def _peak(traj: MinimumSnap, field: str, t: np.ndarray) -> float:
    return float(np.linalg.norm(getattr(traj.sample(t), field), axis=-1).max())


# --- an independent solution: the equality-constrained QP over all coefficients ----------------


def _row(n: int, tau: float) -> np.ndarray:
    """d^n/dt^n of the monomials tau^0 .. tau^9 (local physical time), at tau."""
    return np.array([math.perm(k, n) * tau ** (k - n) if k >= n else 0.0 for k in range(10)])


def _hessian(t_seg: float) -> np.ndarray:
    """int_0^T phi''''(tau) phi''''(tau)^T dtau by Gauss-Legendre (exact for degree 10)."""
    x, w = np.polynomial.legendre.leggauss(8)
    tau = (x + 1) * t_seg / 2
    snaps = np.array([_row(4, s) for s in tau])  # (8, 10)
    return (snaps.T * (w * t_seg / 2)) @ snaps


def _kkt(waypoints: np.ndarray, times: np.ndarray) -> tuple[float, np.ndarray]:
    """(cost, coefficients (S, 10, 3) in tau) of min sum int snap^2 s.t. the fixed and continuity constraints."""
    s = len(times)
    rows, rhs = [], []

    def constrain(entries, value):
        row = np.zeros(10 * s)
        for seg, coef in entries:
            row[10 * seg: 10 * seg + 10] += coef
        rows.append(row)
        rhs.append(value)

    zero = np.zeros(3)
    for i, t_i in enumerate(times):
        constrain([(i, _row(0, 0.0))], waypoints[i])
        constrain([(i, _row(0, t_i))], waypoints[i + 1])
    for n in range(1, 5):
        constrain([(0, _row(n, 0.0))], zero)
        constrain([(s - 1, _row(n, times[-1]))], zero)
        for i in range(s - 1):  # derivative n continuous at the knot between segments i and i + 1
            constrain([(i, _row(n, times[i])), (i + 1, -_row(n, 0.0))], zero)
    a, b = np.array(rows), np.array(rhs)
    q = np.zeros((10 * s, 10 * s))
    for i, t_i in enumerate(times):
        q[10 * i: 10 * i + 10, 10 * i: 10 * i + 10] = _hessian(t_i)
    kkt = np.block([[2 * q, a.T], [a, np.zeros((len(a), len(a)))]])
    x = np.linalg.solve(kkt, np.vstack([np.zeros((10 * s, 3)), b]))[: 10 * s]
    return float(np.einsum("ia,ij,ja->", x, q, x)), x.reshape(s, 10, 3)


def _cost_from_knots(knots: np.ndarray, times: np.ndarray) -> float:
    """Snap cost of the piecewise degree-9 polynomial with derivatives 0..4 ``knots`` (M, 5, 3) at the knots."""
    total = 0.0
    for i, t_i in enumerate(times):
        a = np.array([_row(n, 0.0) for n in range(5)] + [_row(n, t_i) for n in range(5)])
        c = np.linalg.solve(a, np.concatenate([knots[i], knots[i + 1]]))
        total += float(np.einsum("ia,ij,ja->", c, _hessian(t_i), c))
    return total


# --- tests ---------------------------------------------------------------------------------------


def test_starts_and_duration():
    assert np.allclose(TRAJ.starts, np.concatenate([[0], np.cumsum(TIMES)]), rtol=0, atol=1e-14)
    assert TRAJ.duration == pytest.approx(TIMES.sum(), rel=1e-14)
    assert TRAJ.waypoints.shape == (6, 3) and TRAJ.segment_times.shape == (5,)


@pytest.mark.parametrize("waypoints, times", CASES)
def test_passes_every_waypoint_at_its_time(waypoints, times):
    traj = MinimumSnap(waypoints, times)
    inside = traj.starts[:-1]  # the last knot is the hover's, check it just before
    assert np.allclose(traj.sample(inside).pos, waypoints[:-1], rtol=0, atol=1e-10)
    assert np.allclose(traj.sample(traj.duration - 1e-12).pos, waypoints[-1], rtol=0, atol=1e-9)


@pytest.mark.parametrize("waypoints, times", CASES)
def test_rest_at_start_and_end(waypoints, times):
    traj = MinimumSnap(waypoints, times)
    scale = max(_peak(traj, f, np.linspace(0, traj.duration, 2001)) for f in FIELDS[1:])
    for t in (0.0, traj.duration - 1e-9):
        d = _derivs(traj.sample(t))
        assert np.allclose(d[1:], 0.0, rtol=0, atol=1e-7 * scale), t


def test_hover_after_the_end_and_hold_before_the_start():
    before = TRAJ.sample(np.array([-100.0, -1.0, -1e-6]))
    after = TRAJ.sample(np.array([TRAJ.duration, TRAJ.duration + 1e-6, TRAJ.duration + 50.0]))
    for s, point in ((before, WAYPOINTS[0]), (after, WAYPOINTS[-1])):
        assert np.array_equal(s.pos, np.tile(point, (3, 1)))
        assert np.array_equal(_derivs(s)[1:], np.zeros((4, 3, 3)))
    assert np.array_equal(before.t, [-100.0, -1.0, -1e-6])
    assert np.array_equal(after.yaw, np.zeros(3)) and np.array_equal(after.yaw_rate, np.zeros(3))


@pytest.mark.parametrize("waypoints, times", CASES)
def test_derivatives_match_finite_differences_inside_and_at_knots(waypoints, times):
    traj = MinimumSnap(waypoints, times)
    grid = np.linspace(0, traj.duration, 4001)
    scales = [_peak(traj, f, grid) for f in FIELDS]
    t = np.random.default_rng(7).uniform(2 * H, traj.duration - 2 * H, 40)
    s, sp, sm = (_derivs(traj.sample(x)) for x in (t, t + H, t - H))
    for n in range(1, 5):  # central differences at random times
        fd = (sp[n - 1] - sm[n - 1]) / (2 * H)
        assert np.allclose(s[n], fd, rtol=0, atol=1e-7 * (scales[n] + scales[n - 1])), FIELDS[n]
    # exactly at the knots the 5th derivative may jump, so a central difference of jerk is off by
    # O(H) there: use second-order one-sided differences from each side instead
    k = traj.starts[1:-1]
    s0, p1, p2, m1, m2 = (_derivs(traj.sample(x)) for x in (k, k + H, k + 2 * H, k - H, k - 2 * H))
    for n in range(1, 5):
        ahead = (-3 * s0[n - 1] + 4 * p1[n - 1] - p2[n - 1]) / (2 * H)
        behind = (3 * s0[n - 1] - 4 * m1[n - 1] + m2[n - 1]) / (2 * H)
        for fd in (ahead, behind):
            assert np.allclose(s0[n], fd, rtol=0, atol=1e-6 * (scales[n] + scales[n - 1])), FIELDS[n]


@pytest.mark.parametrize("waypoints, times", CASES)
def test_c4_at_every_interior_knot(waypoints, times):
    traj = MinimumSnap(waypoints, times)
    knots = traj.starts[1:-1]
    left, right = _derivs(traj.sample(knots - 1e-9)), _derivs(traj.sample(knots + 1e-9))
    grid = np.linspace(0, traj.duration, 4001)
    for n, f in enumerate(FIELDS):
        assert np.allclose(left[n], right[n], rtol=0, atol=1e-7 * (1 + _peak(traj, f, grid))), f


def test_the_fifth_derivative_is_not_continuous_at_knots():
    """C4 and not more: a sanity check that the knot test above looks at real junctions."""
    k = TRAJ.starts[2]
    h = 1e-4
    left = (TRAJ.sample(k - 1e-7).snap - TRAJ.sample(k - 1e-7 - h).snap) / h
    right = (TRAJ.sample(k + 1e-7 + h).snap - TRAJ.sample(k + 1e-7).snap) / h
    assert np.linalg.norm(left - right) > 1e-2 * np.linalg.norm(left)


@pytest.mark.parametrize("waypoints, times", CASES)
def test_cost_equals_that_of_the_kkt_solution_over_all_coefficients(waypoints, times):
    traj = MinimumSnap(waypoints, times)
    cost, coeffs = _kkt(waypoints, times)
    assert traj.snap_cost() == pytest.approx(cost, rel=1e-8)
    # and it is the same trajectory
    for i, (t0, t_i) in enumerate(zip(traj.starts[:-1], times)):
        tau = np.linspace(0, t_i, 7)[:-1]
        phi = np.array([_row(0, x) for x in tau])
        assert np.allclose(traj.sample(t0 + tau).pos, phi @ coeffs[i], rtol=0, atol=1e-7)


@pytest.mark.parametrize("waypoints, times", [c for c in CASES if len(c[0]) > 2])
def test_perturbing_the_free_derivatives_raises_the_cost(waypoints, times):
    traj = MinimumSnap(waypoints, times)
    knots = np.moveaxis(_derivs(traj.sample(traj.starts[:-1])), 0, 1)  # (M-1, 5, 3)
    knots = np.concatenate([knots, [[waypoints[-1], *np.zeros((4, 3))]]])  # (M, 5, 3)
    j0 = _cost_from_knots(knots, times)
    assert j0 == pytest.approx(traj.snap_cost(), rel=1e-8)  # the knot derivatives are the solution's
    rng = np.random.default_rng(3)
    for _ in range(10):
        delta = np.zeros_like(knots)
        delta[1:-1, 1:] = rng.normal(size=(len(knots) - 2, 4, 3)) * 1e-3
        up, down = _cost_from_knots(knots + delta, times), _cost_from_knots(knots - delta, times)
        assert up > j0 and down > j0
        # stationary: the first-order term (up - down) / 2 vanishes beside the second-order one
        assert abs(up - down) < 1e-4 * (up + down - 2 * j0)


@pytest.mark.parametrize("waypoints, times", CASES)
def test_snap_cost_matches_quadrature_of_the_samples(waypoints, times):
    traj = MinimumSnap(waypoints, times)
    x, w = np.polynomial.legendre.leggauss(8)  # exact for |snap|^2, degree 10 per segment
    t = (traj.starts[:-1, None] + (x + 1) / 2 * times[:, None]).ravel()
    weights = (w * times[:, None] / 2).ravel()
    quad = float(np.sum(weights * np.sum(traj.sample(t).snap ** 2, axis=1)))
    assert traj.snap_cost() == pytest.approx(quad, rel=1e-10)
    # and a plain trapezoid on a fine grid, which does not know where the knots are
    grid = np.linspace(0, traj.duration, 200_001)
    trap = float(np.trapezoid(np.sum(traj.sample(grid).snap ** 2, axis=1), grid))
    assert traj.snap_cost() == pytest.approx(trap, rel=1e-6)


@pytest.mark.parametrize("factor", [0.5, 2.0, 3.7])
def test_scaled_time_scales_duration_acceleration_and_snap(factor):
    fast = TRAJ.scaled(factor)
    assert fast.duration == pytest.approx(factor * TRAJ.duration, rel=1e-14)
    assert np.array_equal(fast.waypoints, TRAJ.waypoints) and fast.yaw is TRAJ.yaw
    assert np.allclose(fast.segment_times, factor * TIMES, rtol=1e-15)
    grid = np.linspace(0, TRAJ.duration, 20_001)
    assert _peak(fast, "acc", factor * grid) == pytest.approx(_peak(TRAJ, "acc", grid) / factor**2, rel=1e-9)
    assert _peak(fast, "snap", factor * grid) == pytest.approx(_peak(TRAJ, "snap", grid) / factor**4, rel=1e-9)
    assert fast.snap_cost() == pytest.approx(TRAJ.snap_cost() / factor**7, rel=1e-9)


def test_vector_samples_equal_scalar_samples():
    rng = np.random.default_rng(11)
    t = np.concatenate([[-2.0, 0.0], TRAJ.starts, rng.uniform(0, TRAJ.duration, 20), [TRAJ.duration + 3]])
    yaw = WaypointYaw([0.0, 4.0, 9.0], [0.0, 1.0, -0.5])
    traj = MinimumSnap(WAYPOINTS, TIMES, yaw)
    batch = traj.sample(t)
    assert batch.pos.shape == (len(t), 3) and batch.yaw.shape == (len(t),)
    for k, tk in enumerate(t):
        one = traj.sample(float(tk))
        assert isinstance(one.t, float) and one.pos.shape == (3,) and isinstance(one.yaw, float)
        for f in FIELDS:
            assert np.array_equal(getattr(one, f), getattr(batch, f)[k]), (f, tk)
        assert (one.yaw, one.yaw_rate, one.yaw_acc) == (batch.yaw[k], batch.yaw_rate[k], batch.yaw_acc[k])
    psi, psi_d, psi_dd = yaw.evaluate(t)
    assert np.array_equal(batch.yaw, psi) and np.array_equal(batch.yaw_rate, psi_d)
    assert np.array_equal(batch.yaw_acc, psi_dd)


def test_default_yaw_is_constant_zero():
    assert TRAJ.yaw == ConstantYaw(0.0)
    s = TRAJ.sample(np.linspace(-1, 12, 5))
    assert np.array_equal(s.yaw, np.zeros(5)) and np.array_equal(s.yaw_acc, np.zeros(5))


def test_two_waypoints_give_the_rest_to_rest_ninth_order_blend():
    a, b = np.array([1.0, -2.0, 0.5]), np.array([4.0, 2.0, 3.0])
    traj = MinimumSnap([a, b], [2.5])
    u = np.linspace(0, 1, 11)
    blend = 126 * u**5 - 420 * u**6 + 540 * u**7 - 315 * u**8 + 70 * u**9
    assert np.allclose(traj.sample(2.5 * u).pos, a + blend[:, None] * (b - a), rtol=0, atol=1e-12)


@pytest.mark.parametrize(
    "waypoints, times, match",
    [
        ([[0, 0, 0]], [], "at least two waypoints"),
        ([[0, 0], [1, 1]], [1.0], "three coordinates"),
        ([0, 0, 0], [1.0], "at least two waypoints"),
        ([[0, 0, 0], [1, 0, np.nan]], [1.0], "finite"),
        ([[0, 0, 0], [1, 0, np.inf]], [1.0], "finite"),
        ([[0, 0, 0], [1, 0, 0], [2, 0, 0], [2, 0, 0]], [1, 1, 1], "waypoints 3 and 4 are the same point"),
        ([[0, 0, 0], [0, 0, 0]], [1.0], "waypoints 1 and 2 are the same point"),
        ([[0, 0, 0], [1, 0, 0], [2, 0, 0]], [1.0], "need 2 segment times for 3 waypoints"),
        ([[0, 0, 0], [1, 0, 0]], [[1.0]], "need 1 segment times"),
        ([[0, 0, 0], [1, 0, 0], [2, 0, 0]], [1.0, np.nan], "segment times must be finite"),
        ([[0, 0, 0], [1, 0, 0], [2, 0, 0]], [1.0, 0.0], "segment 2 has 0.0"),
        ([[0, 0, 0], [1, 0, 0], [2, 0, 0]], [-1.0, 1.0], "must be positive, segment 1"),
    ],
)
def test_bad_input_is_refused(waypoints, times, match):
    with pytest.raises(ValueError, match=match):
        MinimumSnap(waypoints, times)


@pytest.mark.parametrize("factor", [0.0, -1.0, math.nan, math.inf])
def test_bad_scale_factor_is_refused(factor):
    with pytest.raises(ValueError, match="factor"):
        TRAJ.scaled(factor)


def test_snap_cost_gradient_matches_finite_differences():
    rng = np.random.default_rng(7)
    pts = rng.normal(size=(6, 3)) * 3
    times = np.array([1.0, 2.0, 0.7, 1.5, 2.2])
    grad = MinimumSnap(pts, times).snap_cost_gradient()
    h = 1e-4  # smaller steps lose to the round-off of two costs ~40 times the difference
    fd = [(MinimumSnap(pts, times + h * e).snap_cost() - MinimumSnap(pts, times - h * e).snap_cost()) / (2 * h)
          for e in np.eye(len(times))]
    assert np.allclose(grad, fd, rtol=1e-5)


def test_allocated_times_sum_to_the_total_and_lower_the_cost():
    pts = np.array([[0, 0, 1], [8, 0, 1], [8.5, 1, 1], [9, 8, 2], [0, 8, 2]], float)
    times = allocate_times(pts, 10.0)
    assert times.sum() == pytest.approx(10.0) and np.all(times > 0)
    lengths = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    constant_speed = MinimumSnap(pts, 10.0 * lengths / lengths.sum())
    optimal = MinimumSnap(pts, times)
    assert optimal.snap_cost() < constant_speed.snap_cost()
    # stationary on the simplex: the gradient is the same for every segment (a Lagrange multiplier)
    g = optimal.snap_cost_gradient()
    assert np.ptp(g) < 1e-3 * np.abs(g).max()


def test_the_lu_fallback_solves_the_same_system_as_cholesky(monkeypatch):
    """Rounding can make the near-singular R_PP of extreme segment-time ratios fail Cholesky on one LAPACK build
    and not another; the fallback must give the same optimum wherever Cholesky works."""
    import scipy.linalg

    pts = [[0, 0, 1], [2, 0, 1], [2, 3, 2], [-1, 4, 1], [0, 0, 3], [1, 1, 1]]
    times = [1.0, 1.7, 0.6, 2.2, 1.1]
    expected = MinimumSnap(pts, times).sample(np.linspace(0, sum(times), 101))

    def indefinite(*_args, **_kwargs):
        raise np.linalg.LinAlgError("6th leading minor not positive definite")

    monkeypatch.setattr(scipy.linalg, "solveh_banded", indefinite)
    got = MinimumSnap(pts, times).sample(np.linspace(0, sum(times), 101))
    for name in ("pos", "vel", "acc", "jerk", "snap"):
        assert np.allclose(getattr(got, name), getattr(expected, name), rtol=1e-9, atol=1e-9), name
