"""Minimum-snap trajectory through waypoints without stopping (Mellinger and Kumar 2011).

The closed, unconstrained form of Richter, Bry and Roy, "Polynomial trajectory planning
for aggressive quadrotor flight in dense indoor environments" (ISRR 2013), section 3.

Per axis, segment i (waypoint i to i+1, duration T_i) is a degree-9 polynomial in the
normalized local time u = tau / T_i in [0, 1], so the n-th time derivative is T_i^-n
times the n-th u-derivative::

    p_i(tau) = sum_{k=0..9} c_ik u^k

* **Variables.** d_i (10,): the time derivatives of orders 0..4 of segment i at tau = 0,
  then at tau = T_i. The derivatives at the knots are split into fixed d_F (position at
  every waypoint; orders 1..4 zero at the first and last: rest to rest) and free d_P
  (orders 1..4 at the interior waypoints).
* **A** (the square mapping): d_i = A_i c_i with A_i = S_i A_0, S_i = diag(T_i^-n),
  A_0[n, k] = d^n u^k / du^n at u = 0 (rows 0..4) and u = 1 (rows 5..9).
* **Q**: J_i = int_0^T_i (d^4 p_i / dt^4)^2 dt = c_i^T Q_i c_i, with
  Q_i[j, k] = T_i^-7 j!/(j-4)! k!/(k-4)! / (j + k - 7) for j, k >= 4 (else 0).
  Hence A_i^-T Q_i A_i^-1 = T_i^(n_a + n_b - 7) H_0[a, b], H_0 = A_0^-T Q_0 A_0^-1,
  where n_a is the derivative order of entry a of d_i.
* **C**: the stacked segment derivatives are d = C^T [d_F; d_P]. Each knot's
  derivatives are shared by the two adjoining segments, so the result is C4 at every knot.
* **R** = C A^-T Q A^-1 C^T (A, Q block diagonal over the segments), partitioned as
  [[R_FF, R_FP], [R_PF, R_PP]]. The cost is J = [d_F; d_P]^T R [d_F; d_P]; setting
  dJ / dd_P = 0 gives::

      d_P* = -R_PP^-1 R_FP^T d_F

R_PP is symmetric positive definite: with d_F = 0, J = 0 forces every segment to be a
cubic that starts at rest at 0, hence zero. It is banded (each segment couples only its
two knots), so one banded Cholesky solve with a 3-column right-hand side serves all three
axes, after a symmetric Jacobi scaling (the diagonal of R spans T_i^-5 .. T_i). The
coefficients then follow as c_i = A_0^-1 S_i^-1 d_i.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg
import scipy.optimize

from flightstack.messages import FlatSample
from flightstack.trajectory.base import (
    YawProfile,
    as_times,
    flat_sample,
    rest_after_end,
    validated_waypoints,
)
from flightstack.trajectory.yaw import ConstantYaw

N_COEFFS = 10
"""coefficients per segment and axis (degree 9)"""
N_ORDERS = 5
"""derivative orders 0..4 (position .. snap) fixed at each end of a segment"""


def _falling(k: int, n: int) -> float:
    """k! / (k - n)!: the factor of d^n u^k / du^n (0 for n > k)."""
    return float(math.perm(k, n)) if n <= k else 0.0


def _frozen(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


_ORDER = _frozen(np.tile(np.arange(N_ORDERS), 2))
"""derivative order of each entry of a segment's endpoint derivatives d_i"""


def _unit_matrices() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A_0^-1, Q_0, D, H_0) for T = 1; D[n] maps coefficients c to those of d^n p / du^n."""
    k = range(N_COEFFS)
    a0 = np.array([[_falling(j, n) * (j == n) for j in k] for n in range(N_ORDERS)]
                  + [[_falling(j, n) for j in k] for n in range(N_ORDERS)])
    q0 = np.array([[_falling(i, 4) * _falling(j, 4) / (i + j - 7) if i >= 4 and j >= 4 else 0.0
                    for j in k] for i in k])
    d = np.zeros((N_ORDERS, N_COEFFS, N_COEFFS))
    for n in range(N_ORDERS):
        for j in range(N_COEFFS - n):
            d[n, j, j + n] = _falling(j + n, n)
    # A_0^-1 diag(n!) is an integer matrix (Hermite blend coefficients): round off the solver's error
    fact = np.array([math.factorial(int(n)) for n in _ORDER], dtype=float)
    a0_inv = np.round(np.linalg.inv(a0) * fact) / fact
    h0 = a0_inv.T @ q0 @ a0_inv
    return a0_inv, q0, d, (h0 + h0.T) / 2


_A0_INV, _Q0, _D, _H0 = (_frozen(m) for m in _unit_matrices())


class MinimumSnap:
    """C4 minimum-snap polynomials through ``waypoints`` (M, 3) with ``segment_times_s`` (M-1,).

    Rests at the first and the last waypoint; passes the interior ones without stopping.
    """

    def __init__(self, waypoints, segment_times_s, yaw: YawProfile | None = None):
        pts = validated_waypoints(waypoints).copy()
        times = np.array(segment_times_s, dtype=float)
        if times.shape != (len(pts) - 1,):
            raise ValueError(f"need {len(pts) - 1} segment times for {len(pts)} waypoints, got shape {times.shape}")
        if not np.all(np.isfinite(times)):
            raise ValueError("segment times must be finite")
        if np.any(times <= 0):
            i = int(np.flatnonzero(times <= 0)[0])
            raise ValueError(f"segment times must be positive, segment {i + 1} has {float(times[i])!r} s")

        self._setup(pts, times, yaw)
        knots = self._knot_derivatives()  # (M, 5, 3)
        d_seg = np.concatenate([knots[:-1], knots[1:]], axis=1)  # (M-1, 10, 3): d_i
        d_unit = d_seg * times[:, None, None] ** _ORDER[None, :, None]  # S_i^-1 d_i
        self._set_coefficients(np.einsum("kj,ija->ika", _A0_INV, d_unit), d_seg)  # c_i, (M-1, 10, 3)

    def _setup(self, pts: np.ndarray, times: np.ndarray, yaw: YawProfile | None) -> None:
        self.waypoints = _frozen(pts)
        """waypoints [m], world ENU, (M, 3)"""
        self.segment_times = _frozen(times)
        """duration of each segment [s], (M-1,)"""
        self.starts = _frozen(np.concatenate([[0.0], np.cumsum(times)]))
        """time of arrival at each waypoint [s], (M,)"""
        self.duration = float(self.starts[-1])
        self.yaw: YawProfile = ConstantYaw(0.0) if yaw is None else yaw

    def _set_coefficients(self, coeffs: np.ndarray, endpoint_derivs: np.ndarray) -> None:
        self._coeffs = _frozen(coeffs)
        self._endpoint_derivs = _frozen(endpoint_derivs)
        # coefficients in u of each time derivative, (5, M-1, 10, 3), zero padded
        self._deriv_coeffs = _frozen(np.einsum("nkj,ija->nika", _D, coeffs) / (
            self.segment_times[None, :, None, None] ** np.arange(N_ORDERS)[:, None, None, None]))

    @property
    def breakpoints(self) -> np.ndarray:
        """Times [s] where the polynomial pieces meet (the waypoints)."""
        return self.starts

    def _knot_derivatives(self) -> np.ndarray:
        """Derivatives of orders 0..4 at every waypoint, (M, 5, 3): d_F given, d_P solved.

        R is assembled straight into the banded storage of R_PP (segment i couples the knot
        derivatives 5i .. 5i + 9, so R_PP has at most 7 sub-diagonals) and solved by a banded
        Cholesky factorization: linear in the number of waypoints.
        """
        m = len(self.waypoints)
        d = np.zeros((m, N_ORDERS, 3))
        d[:, 0, :] = self.waypoints
        d = d.reshape(N_ORDERS * m, 3)
        free = np.zeros((m, N_ORDERS), dtype=bool)
        free[1:-1, 1:] = True
        free = free.ravel()
        if not np.any(free):
            return d.reshape(m, N_ORDERS, 3)
        index = np.cumsum(free) - 1  # position of each free derivative in d_P
        segs = np.arange(len(self.segment_times))[:, None, None]
        rows = N_ORDERS * segs + np.arange(2 * N_ORDERS)[None, :, None]  # (M-1, 10, 1) global indices
        cols = N_ORDERS * segs + np.arange(2 * N_ORDERS)[None, None, :]  # (M-1, 1, 10)
        rows, cols = np.broadcast_arrays(rows, cols)
        values = self.segment_times[:, None, None] ** (_ORDER[:, None] + _ORDER[None, :] - 7.0) * _H0
        rows, cols, values = rows.ravel(), cols.ravel(), values.ravel()
        pp = free[rows] & free[cols] & (rows >= cols)  # lower triangle of R_PP
        pf = free[rows] & ~free[cols]  # R_PF, for the right-hand side -R_PF d_F
        fr, fc = index[rows[pp]], index[cols[pp]]
        band = np.zeros((int((fr - fc).max()) + 1, int(free.sum())))
        np.add.at(band, (fr - fc, fc), values[pp])
        rhs = np.zeros((band.shape[1], 3))
        np.add.at(rhs, index[rows[pf]], -values[pf][:, None] * d[cols[pf]])
        scale = 1.0 / np.sqrt(band[0])  # symmetric Jacobi scaling: R's diagonal spans T^-5 .. T
        k = np.arange(band.shape[0])[:, None]
        j = np.arange(band.shape[1])[None, :]
        scaled = band * scale[None, :] * scale[np.minimum(j + k, band.shape[1] - 1)]
        d[free] = scale[:, None] * _solve_symmetric_banded(scaled, scale[:, None] * rhs)
        return d.reshape(m, N_ORDERS, 3)

    def sample(self, t: float | np.ndarray) -> FlatSample:
        times, scalar = as_times(t)
        tc = np.clip(times, 0.0, self.duration)  # before 0: hold the start (at rest)
        i = np.clip(np.searchsorted(self.starts, tc, side="right") - 1, 0, len(self.segment_times) - 1)
        u = (tc - self.starts[i]) / self.segment_times[i]
        derivs = np.empty((N_ORDERS, len(times), 3))
        for n in range(N_ORDERS):
            c = np.moveaxis(self._deriv_coeffs[n, i, : N_COEFFS - n], 1, 0)  # (10 - n, N, 3)
            derivs[n] = np.polynomial.polynomial.polyval(u[:, None], c, tensor=False)
        derivs = rest_after_end(times, self.duration, derivs, self.waypoints[-1])
        return flat_sample(times, derivs, self.yaw, scalar)

    def scaled(self, factor: float, yaw: YawProfile | None = None) -> MinimumSnap:
        """The same waypoints with every segment time multiplied by ``factor`` (and this yaw, or ``yaw``).

        The optimum is p(t / factor): in the normalized time u the coefficients do not change,
        so nothing is solved again; velocities scale by 1/factor, snap by 1/factor^4.
        """
        if not (math.isfinite(factor) and factor > 0):
            raise ValueError(f"time scale factor must be positive and finite, got {factor!r}")
        out = object.__new__(MinimumSnap)
        out._setup(self.waypoints, self.segment_times * factor, self.yaw if yaw is None else yaw)
        out._set_coefficients(self._coeffs, self._endpoint_derivs / factor ** _ORDER[None, :, None])
        return out

    def snap_cost(self) -> float:
        """int_0^duration |d^4 p / dt^4|^2 dt [m^2 / s^7], summed over the three axes."""
        per_segment = np.einsum("ija,jk,ika->i", self._coeffs, _Q0, self._coeffs)
        return float(np.sum(per_segment / self.segment_times**7))

    def snap_cost_gradient(self) -> np.ndarray:
        """dJ/dT_i [m^2 / s^8] for each segment time, (M-1,).

        J = sum_i d_i^T (T_i^(n_a + n_b - 7) H_0) d_i at the optimal d_P; by the envelope
        theorem (dJ/dd_P = 0 there, d_F does not depend on T) only the explicit T_i enters:
        dJ/dT_i = d_i^T ((n_a + n_b - 7) T_i^(n_a + n_b - 8) H_0) d_i.
        """
        power = _ORDER[:, None] + _ORDER[None, :] - 7.0
        t = self.segment_times[:, None, None]
        blocks = power * t ** (power - 1.0) * _H0  # (M-1, 10, 10)
        return np.einsum("iaj,iab,ibj->i", self._endpoint_derivs, blocks, self._endpoint_derivs)


ALLOCATION_RANGE = 1e3
"""the allocation moves each segment's share of the time by at most this factor either way"""


def _solve_symmetric_banded(lower_band: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Solve R y = rhs for a symmetric positive definite banded R given by its lower band.

    Cholesky first. Between a very short and a very long segment (as the time allocation's
    search may try) R is positive definite in exact arithmetic but so ill-conditioned
    (condition numbers of 1e16 were seen) that rounding can make a leading minor negative;
    whether it does depends on the LAPACK build (scipy 1.17's did where 1.16's did not).
    Then banded LU with partial pivoting solves the same system."""
    try:
        return scipy.linalg.solveh_banded(lower_band, rhs, lower=True)
    except np.linalg.LinAlgError:
        k, n = lower_band.shape[0] - 1, lower_band.shape[1]
        full = np.zeros((2 * k + 1, n))  # solve_banded's layout: full[k + i - j, j] = R[i, j]
        for offset in range(k + 1):
            full[k + offset, : n - offset] = lower_band[offset, : n - offset]  # below the diagonal
            full[k - offset, offset:] = lower_band[offset, : n - offset]  # its mirror above
        return scipy.linalg.solve_banded((k, k), full, rhs)


def allocate_times(waypoints, total_time_s: float, initial=None) -> np.ndarray:
    """Segment times summing to ``total_time_s`` that minimize the snap cost (Mellinger and Kumar 2011).

    Under a common scaling T -> a T the cost scales as a^-7, so J(T) (sum T)^7 depends on the
    ratios only. It is minimized over log-times by L-BFGS-B with the analytic gradient,
    starting from ``initial`` (default: proportional to segment length, a constant speed),
    each share bounded to ALLOCATION_RANGE times its start either way, with the times
    normalized to sum 1 inside (so the solves stay well scaled); then scaled to the total.
    If the optimizer fails to improve on the start, the start is kept.
    """
    pts = validated_waypoints(waypoints)
    lengths = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    start = lengths / lengths.sum() if initial is None else np.asarray(initial, float) / np.sum(initial)
    if len(lengths) == 1:
        return np.array([float(total_time_s)])

    def cost(x: np.ndarray) -> tuple[float, np.ndarray]:
        times = np.exp(x - x.max())
        times /= times.sum()  # the cost depends on the ratios only: evaluate at total 1
        traj = MinimumSnap(pts, times)
        j = traj.snap_cost()
        grad = (traj.snap_cost_gradient() + 7.0 * j) * times  # d(J S^7)/dx_i at S = 1
        return math.log(j), grad / j  # log keeps the scale of J out of the line search

    x0 = np.log(start)
    bounds = [(x - math.log(ALLOCATION_RANGE), x + math.log(ALLOCATION_RANGE)) for x in x0]
    result = scipy.optimize.minimize(cost, x0, jac=True, method="L-BFGS-B", bounds=bounds,
                                     options={"maxiter": 200})
    x = result.x if np.isfinite(result.fun) and result.fun <= cost(x0)[0] else x0
    times = np.exp(x - x.max())
    return times * (total_time_s / times.sum())
