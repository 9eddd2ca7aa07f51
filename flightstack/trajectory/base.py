"""The trajectory interface and the pieces every trajectory shares.

A trajectory is anything with a ``duration`` [s] and ``sample(t)``:

* ``t`` a float gives a ``FlatSample`` of 3-vectors and float yaw terms;
* ``t`` an array of shape (N,) gives the same fields stacked: (N, 3) and (N,), for
  plots and for the feasibility check (one vectorized pass, no Python loop).

Before ``t = 0`` a trajectory holds its first sample; after ``duration`` it rests
(hovers) at its last point with every derivative zero. A trajectory made of pieces may
also have ``breakpoints``, the times [s] where they meet, for the feasibility grid. Each trajectory computes on
arrays only; ``sample`` of a float is the N = 1 case squeezed, so there is one code
path.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from flightstack.messages import FlatSample


class Trajectory(Protocol):
    duration: float
    """time [s] from the start to the arrival at the last point"""

    def sample(self, t: float | np.ndarray) -> FlatSample: ...


class YawProfile(Protocol):
    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(psi [rad], dpsi/dt [rad/s], d2psi/dt2 [rad/s^2]) at times t (N,)."""
        ...


def as_times(t: float | np.ndarray) -> tuple[np.ndarray, bool]:
    """(times as a 1-D float array, whether the caller passed a scalar)."""
    arr = np.asarray(t, dtype=float)
    if arr.ndim > 1:
        raise ValueError(f"sample times must be a scalar or 1-D, got shape {arr.shape}")
    return np.atleast_1d(arr), arr.ndim == 0


def flat_sample(
    t: np.ndarray, derivs: np.ndarray, yaw: YawProfile, scalar: bool
) -> FlatSample:
    """Pack position derivatives ``derivs`` (5, N, 3): pos .. snap, and the yaw profile."""
    psi, psi_d, psi_dd = yaw.evaluate(t)
    if scalar:
        return FlatSample(float(t[0]), *derivs[:, 0, :], float(psi[0]), float(psi_d[0]), float(psi_dd[0]))
    return FlatSample(t, *derivs, psi, psi_d, psi_dd)


def rest_after_end(t: np.ndarray, duration: float, derivs: np.ndarray, end: np.ndarray) -> np.ndarray:
    """Overwrite ``derivs`` (5, N, 3) with a hover at ``end`` wherever t >= duration."""
    after = t >= duration
    if np.any(after):
        derivs[:, after, :] = 0.0
        derivs[0, after, :] = end
    return derivs


def validated_waypoints(waypoints) -> np.ndarray:
    """Waypoints as an (M, 3) float array; ValueError for too few, non-finite or repeated points."""
    pts = np.asarray(waypoints, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 2:
        raise ValueError(f"need at least two waypoints of three coordinates each, got shape {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise ValueError("waypoints must be finite")
    same = np.flatnonzero(np.all(np.diff(pts, axis=0) == 0.0, axis=1))
    if len(same):
        raise ValueError(f"waypoints {same[0] + 1} and {same[0] + 2} are the same point")
    return pts
