"""The thesis's spline trajectory (section 3.1): a spatial spline flown with a speed profile.

**Path.** A spline sp(rho) interpolates the waypoints at chord-length parameters
rho_i = sum_{j<i} |xi_{j+1} - xi_j|. Two kinds:

* ``degree=5`` (default): quintic, C4 at every knot, with the quintic's natural end
  conditions sp''' = sp'''' = 0, so the flown trajectory is C4 everywhere;
* ``degree=3``: the thesis's natural cubic (eqs. 3.1-3.4), only C2: jerk jumps at the
  knots and snap is impulsive (docs/errata.md item 11). For reproduction.

Through two waypoints either is their straight line.

**Arc length.** s(rho) = int |sp'(rho)| d rho by Gauss-Legendre quadrature (8 nodes on
each 1/32 of every knot interval; error below 1e-12 m on the scenario paths), not by
chords as in the thesis. Its inverse rho(s) by Newton's method, started from the
breakpoint table: rho <- rho - (s(rho) - s) / |sp'(rho)|.

**Time.** A scalar speed profile gives s(t) and its four derivatives; then, by the
chain rule carried to 4th order (``chain.py``, eqs. 3.8-3.9 continued):

1. S_k = d^k s / d rho^k from q = sp' . sp' (S1 = sqrt q, S2.. by composing sqrt with q);
2. rho(s) derivatives from the inverse-function rule;
3. rho(t) = rho(s(t)) and then xi(t) = sp(rho(t)) by composition.

No finite differences anywhere.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import make_interp_spline

from flightstack.messages import FlatSample
from flightstack.trajectory.base import (
    YawProfile,
    as_times,
    flat_sample,
    rest_after_end,
    validated_waypoints,
)
from flightstack.trajectory.chain import compose, inverse_derivatives
from flightstack.trajectory.speed_profile import time_at_distance
from flightstack.trajectory.yaw import ConstantYaw

_GAUSS_X, _GAUSS_W = np.polynomial.legendre.leggauss(8)
_PIECES_PER_INTERVAL = 32
_NEWTON_TOL_M = 1e-12
_NEWTON_MAX_ITER = 30
MIN_PARAMETRIC_SPEED = 0.01
"""|sp'(rho)| below this anywhere is (nearly) a cusp. With chord-length parameters |sp'| is
about 1 along the path; near 0 the path stops and turns back within a tiny arc, which a
sampled check cannot resolve, so such a spline is refused."""


class SplinePath:
    """The spatial spline through ``waypoints`` (M, 3) and its arc-length map."""

    def __init__(self, waypoints, degree: int = 5):
        pts = validated_waypoints(waypoints)
        if degree not in (3, 5):
            raise ValueError(f"spline degree must be 3 (thesis, C2) or 5 (C4), got {degree!r}")
        if len(pts) < 3 and degree == 5:
            degree = 3 if len(pts) == 3 else degree
        self.waypoints = pts
        self.degree = degree
        self.knots = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
        self._spline = _interpolating_spline(self.knots, pts, degree)
        self._derivs = [self._spline.derivative(n) for n in range(1, min(self._spline.k, 4) + 1)]
        # arc length at breakpoints: every knot interval cut in equal pieces
        self._breaks = np.unique(
            np.concatenate([np.linspace(a, b, _PIECES_PER_INTERVAL + 1)
                            for a, b in zip(self.knots[:-1], self.knots[1:])])
        )
        pieces = [self._quad(a, b) for a, b in zip(self._breaks[:-1], self._breaks[1:])]
        self._break_lengths = np.concatenate([[0.0], np.cumsum(np.concatenate(pieces))])
        self.length = float(self._break_lengths[-1])
        self.knot_lengths = self.arc_length(self.knots)
        self.slowest_parameters = self._local_minima_of_speed()
        speeds = np.linalg.norm(self._derivs[0](self.slowest_parameters), axis=1)
        cusps = speeds < MIN_PARAMETRIC_SPEED
        if np.any(cusps):  # name every one: which of two equal cusps is slower is a rounding tie
            near = sorted({int(np.argmin(np.abs(self.knots - rho))) + 1 for rho in self.slowest_parameters[cusps]})
            names = ", ".join(map(str, near[:-1])) + (" and " if len(near) > 1 else "") + str(near[-1])
            raise ValueError(
                f"the spline through these waypoints almost stops and turns back near waypoint{'s' * (len(near) > 1)} "
                f"{names} (|d sp / d rho| down to {speeds.min():.2g}): add or move waypoints there, or use the "
                "linear or minsnap planner"
            )

    def _local_minima_of_speed(self) -> np.ndarray:
        """Parameters of the smallest |sp'| in each knot interval: 64 samples, then golden-section refinement.

        Where |sp'| is small the path turns hardest (its curvature is largest), so the
        feasibility check samples these points too; near zero the spline has a cusp.
        """
        n = 64
        a, b = self.knots[:-1], self.knots[1:]
        u = np.linspace(0.0, 1.0, n + 1)
        rho = a[:, None] + (b - a)[:, None] * u[None, :]  # (M-1, n+1)
        speed = np.linalg.norm(self._derivs[0](rho.ravel()), axis=1).reshape(rho.shape)
        k = np.argmin(speed, axis=1)
        h = (b - a) / n
        lo = np.maximum(rho[np.arange(len(a)), k] - h, a)
        hi = np.minimum(rho[np.arange(len(a)), k] + h, b)
        ratio = (np.sqrt(5.0) - 1.0) / 2.0
        for _ in range(40):  # golden section on each bracket at once
            x1, x2 = hi - ratio * (hi - lo), lo + ratio * (hi - lo)
            f1 = np.linalg.norm(self._derivs[0](x1), axis=1)
            f2 = np.linalg.norm(self._derivs[0](x2), axis=1)
            lo, hi = np.where(f1 < f2, lo, x1), np.where(f1 < f2, x2, hi)
        return (lo + hi) / 2

    def _quad(self, a: np.ndarray | float, b: np.ndarray | float) -> np.ndarray:
        """int_a^b |sp'| d rho for arrays of interval ends (Gauss-Legendre)."""
        a, b = np.atleast_1d(a), np.atleast_1d(b)
        half, mid = (b - a) / 2, (b + a) / 2
        nodes = mid[:, None] + half[:, None] * _GAUSS_X[None, :]
        speed = np.linalg.norm(self._derivs[0](nodes.ravel()), axis=1).reshape(nodes.shape)
        return half * (speed @ _GAUSS_W)

    def arc_length(self, rho: np.ndarray) -> np.ndarray:
        """s(rho) [m] for parameters rho (N,) in [0, knots[-1]]."""
        rho = np.atleast_1d(np.asarray(rho, dtype=float))
        j = np.clip(np.searchsorted(self._breaks, rho, side="right") - 1, 0, len(self._breaks) - 2)
        return self._break_lengths[j] + self._quad(self._breaks[j], rho)

    def parameter_at(self, s: np.ndarray) -> np.ndarray:
        """rho(s): the inverse of the arc-length map, by Newton's method."""
        s = np.clip(np.atleast_1d(np.asarray(s, dtype=float)), 0.0, self.length)
        rho = np.interp(s, self._break_lengths, self._breaks)
        for _ in range(_NEWTON_MAX_ITER):
            residual = self.arc_length(rho) - s
            if np.max(np.abs(residual), initial=0.0) < _NEWTON_TOL_M:
                break
            rho = np.clip(rho - residual / np.linalg.norm(self._derivs[0](rho), axis=1), 0.0, self.knots[-1])
        return rho

    def derivatives(self, rho: np.ndarray) -> list[np.ndarray]:
        """[sp, sp', sp'', sp''', sp''''] at rho, each (N, 3)."""
        p = [self._spline(rho)] + [d(rho) for d in self._derivs]
        return p + [np.zeros_like(p[0])] * (5 - len(p))  # a cubic's 4th derivative: 0 inside each piece (a line's 2nd)

    def flat_derivatives(self, s_of_t: list[np.ndarray]) -> list[np.ndarray]:
        """Position and its 4 time derivatives (each (N, 3)) from s(t) and its derivatives (5 arrays (N,))."""
        rho = self.parameter_at(s_of_t[0])
        p = self.derivatives(rho)
        dot = _rowdot
        q = [dot(p[1], p[1]), 2 * dot(p[1], p[2]), 2 * (dot(p[2], p[2]) + dot(p[1], p[3])),
             2 * (3 * dot(p[2], p[3]) + dot(p[1], p[4]))]
        root = np.sqrt(q[0])
        sqrt_derivs = [root, 0.5 / root, -0.25 / root**3, 0.375 / root**5, np.zeros_like(root)]
        S = compose(sqrt_derivs, [q[0], q[1], q[2], q[3], np.zeros_like(root)])  # S1 .. S4 as S[0..3]
        R = inverse_derivatives(S[:4])
        rho_t = compose([rho, *R], s_of_t)
        return compose(p, rho_t)


class SplineTrajectory:
    """``path`` flown with the speed ``profile`` (``speed_profile.py``), hovering at the end."""

    def __init__(self, path: SplinePath, profile, yaw: YawProfile | None = None):
        if abs(profile.length - path.length) > 1e-9 * max(1.0, path.length):
            raise ValueError(f"profile length {profile.length} m differs from the path's {path.length} m")
        self.path = path
        self.profile = profile
        self.duration = float(profile.duration)
        self.yaw = yaw if yaw is not None else ConstantYaw()

    def knot_times(self) -> np.ndarray:
        """Times [s] at which the trajectory passes each waypoint."""
        return time_at_distance(self.profile, self.path.knot_lengths)

    def sample(self, t: float | np.ndarray) -> FlatSample:
        times, scalar = as_times(t)
        s = self.profile.evaluate(times)  # (5, N)
        derivs = np.array(self.path.flat_derivatives(list(s)))
        derivs = rest_after_end(times, self.duration, derivs, self.path.waypoints[-1])
        return flat_sample(times, derivs, self.yaw, scalar)


def _rowdot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("ij,ij->i", a, b)


def _interpolating_spline(knots: np.ndarray, pts: np.ndarray, degree: int):
    zero = np.zeros(3)
    if len(pts) == 2:  # the end conditions would be singular: through two points the path is their line
        return make_interp_spline(knots, pts, k=1)
    if degree == 3:
        return make_interp_spline(knots, pts, k=3, bc_type="natural")
    ends = [(3, zero), (4, zero)]
    return make_interp_spline(knots, pts, k=5, bc_type=(ends, ends))
