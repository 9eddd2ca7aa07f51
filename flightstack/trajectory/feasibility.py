"""Feasibility of a whole trajectory for one vehicle, checked through the flatness map.

A trajectory is sampled on a fine time grid (``Limits.grid_s``, plus both ends) and
every sample goes through the flatness map (one vectorized pass). Checked per sample:

* tilt, the angle between body z and world z: acos(cos phi cos theta) <= tilt_max;
* each rotor's speed from the inverse mixer within [omega_lo, omega_hi], where
  omega_lo = rotor_speed_min + margin omega_max and omega_hi = (1 - margin) omega_max,
  so the controller keeps ``margin`` of the range at both ends; a negative omega^2
  (a rotor that would have to spin backwards) counts as the negative speed
  -sqrt(-omega^2), so how far backwards shows in the utilization;
* total thrust within [4 k omega_lo^2, 4 k omega_hi^2].

Each check is expressed as a utilization u, feasible when u <= 1: tilt / tilt_max for
tilt, and 1 + excess / full range beyond a bound for rotor speeds (full range omega_max)
and thrust (full range 4 f_max). The report names the largest u, its kind, rotor and
time: the worst violation when it exceeds 1, the binding limit otherwise.

The grid is fine, not continuous: a peak between two samples can be missed by a little
(``docs/results.md`` measures it against a 1 ms grid). Trajectories made of pieces say
where they meet (a ``breakpoints`` attribute, times [s]); every piece gets at least
MIN_SAMPLES_PER_PIECE samples, so a short segment is never stepped over.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import scipy.integrate

from flightstack.model.flatness import MIN_THRUST_ACC, FlatnessMap
from flightstack.params import VehicleParams
from flightstack.trajectory.base import Trajectory


@dataclass(frozen=True)
class Limits:
    """What a planned trajectory may ask of the vehicle (defaults documented in docs/running.md)."""

    tilt_max_deg: float = 45.0
    """largest tilt of body z from world z [deg] (PX4's default MPC_TILTMAX_AIR)"""
    rotor_margin: float = 0.1
    """fraction of omega_max kept free for feedback at each end of the rotor range [-]"""
    rotor_speed_min_rad_s: float = 0.0
    """lowest rotor speed the motors hold [rad/s] (the thesis's rotors may stop)"""
    grid_s: float = 0.01
    """spacing of the check's time grid [s]"""

    def __post_init__(self) -> None:
        if not 0.0 < self.tilt_max_deg < 90.0:
            raise ValueError(f"tilt_max_deg must lie in (0, 90), got {self.tilt_max_deg!r}")
        if not 0.0 <= self.rotor_margin < 0.5:
            raise ValueError(f"rotor_margin must lie in [0, 0.5), got {self.rotor_margin!r}")
        if not (math.isfinite(self.rotor_speed_min_rad_s) and self.rotor_speed_min_rad_s >= 0.0):
            raise ValueError(f"rotor_speed_min_rad_s must be >= 0, got {self.rotor_speed_min_rad_s!r}")
        if not (math.isfinite(self.grid_s) and self.grid_s > 0.0):
            raise ValueError(f"grid_s must be positive, got {self.grid_s!r}")

    def rotor_band(self, params: VehicleParams) -> tuple[float, float]:
        """(omega_lo, omega_hi) [rad/s] a plan may use."""
        w_max = params.omega_max_rad_s
        lo = self.rotor_speed_min_rad_s + self.rotor_margin * w_max
        hi = (1.0 - self.rotor_margin) * w_max
        if lo >= hi:
            raise ValueError(f"rotor band is empty: omega_lo {lo:.1f} >= omega_hi {hi:.1f} rad/s")
        return lo, hi


@dataclass(frozen=True)
class Violation:
    """The sample where the trajectory comes closest to (or goes furthest past) a limit."""

    kind: str
    """``tilt``, ``rotor_speed_high``, ``rotor_speed_low``, ``thrust_high`` or ``thrust_low``"""
    time_s: float
    value: float
    """the quantity there: tilt [deg], rotor speed [rad/s] or thrust [N]"""
    limit: float
    """the bound it is compared with, same unit"""
    utilization: float
    """<= 1 within the limits"""
    rotor: int | None = None
    """1-based rotor number for the rotor kinds"""

    def describe(self) -> str:
        """One line for people, e.g. ``tilt 52.3 deg at t = 3.200 s is above the limit 45 deg``."""
        unit = {"tilt": "deg", "thrust_high": "N", "thrust_low": "N"}.get(self.kind, "rad/s")
        what = f"rotor {self.rotor} speed" if self.rotor else self.kind.split("_")[0]
        here = f"{what} {self.value:.4g} {unit} at t = {self.time_s:.3f} s"
        if self.utilization <= 1.0:
            return f"{here} (limit {self.limit:.4g} {unit})"
        side = "below" if self.kind.endswith("low") else "above"
        return f"{here} is {side} the limit {self.limit:.4g} {unit}"


@dataclass(frozen=True)
class FeasibilityReport:
    feasible: bool
    worst: Violation
    """the largest utilization: the violation if infeasible, the binding limit if feasible"""
    duration_s: float
    length_m: float
    """path length: the integral of speed over the check's grid (Simpson's rule)"""
    peak_speed_m_s: float
    peak_accel_m_s2: float
    peak_tilt_deg: float
    rotor_speed_min_rad_s: float
    rotor_speed_max_rad_s: float
    thrust_min_n: float
    thrust_max_n: float

    def summary(self) -> dict:
        """The figures `flightstack plan --json` prints."""
        return {
            "duration_s": self.duration_s,
            "length_m": self.length_m,
            "peak_speed_m_s": self.peak_speed_m_s,
            "peak_accel_m_s2": self.peak_accel_m_s2,
            "peak_tilt_deg": self.peak_tilt_deg,
            "rotor_speed_min_rad_s": self.rotor_speed_min_rad_s,
            "rotor_speed_max_rad_s": self.rotor_speed_max_rad_s,
            "feasible": self.feasible,
            "limit": {
                "kind": self.worst.kind,
                "rotor": self.worst.rotor,
                "time_s": self.worst.time_s,
                "value": self.worst.value,
                "limit": self.worst.limit,
                "utilization": self.worst.utilization,
            },
        }


@dataclass(frozen=True)
class Evaluation:
    """A trajectory's demands sampled at ``time_s`` (N,): what the check compares and the plots show."""

    time_s: np.ndarray
    pos_m: np.ndarray
    """(N, 3) world ENU"""
    speed_m_s: np.ndarray
    accel_m_s2: np.ndarray
    tilt_deg: np.ndarray
    thrust_n: np.ndarray
    rotor_speed_rad_s: np.ndarray
    """(N, 4), signed: -sqrt(-omega^2) where the inverse mixer asks omega^2 < 0 (spinning backwards)"""


MIN_SAMPLES_PER_PIECE = 64
"""the check samples every piece of a trajectory (between its breakpoints) at least this often"""
MAX_CHECK_SAMPLES = 2_000_000
"""a longer grid is refused rather than allowed to exhaust the memory"""


def check_times(duration: float, grid_s: float, breakpoints=None) -> np.ndarray:
    """The check's grid: every piece between breakpoints (and the ends) in equal steps, no longer than
    grid_s and at least MIN_SAMPLES_PER_PIECE of them, so short pieces are not skipped over."""
    edges = np.unique(np.clip(np.concatenate([[0.0, duration], np.asarray(breakpoints if breakpoints is not None
                                                                             else [], float)]), 0.0, duration))
    lengths = np.diff(edges)
    steps = np.maximum(MIN_SAMPLES_PER_PIECE, np.ceil(lengths / grid_s)).astype(int)
    if steps.sum() > MAX_CHECK_SAMPLES:
        raise ValueError(
            f"a flight of {duration:.6g} s needs {int(steps.sum()):,} check samples at {grid_s} s, more than the "
            f"{MAX_CHECK_SAMPLES:,} allowed: ask for a shorter time or a coarser grid"
        )
    pieces = [np.linspace(a, b, n, endpoint=False) for a, b, n in zip(edges[:-1], edges[1:], steps)]
    return np.concatenate([*pieces, [duration]])


class FeasibilityChecker:
    """Checks trajectories against ``limits`` for the vehicle ``params`` (its model)."""

    def __init__(self, params: VehicleParams, limits: Limits | None = None):
        self.params = params
        self.limits = limits if limits is not None else Limits()
        self.flatness = FlatnessMap(params)
        self.rotor_lo, self.rotor_hi = self.limits.rotor_band(params)
        k = params.thrust_coeff_n_s2
        self.thrust_lo, self.thrust_hi = 4 * k * self.rotor_lo**2, 4 * k * self.rotor_hi**2

    def evaluate(self, trajectory: Trajectory, times: np.ndarray) -> Evaluation:
        """What the trajectory asks of the vehicle at ``times``."""
        t = np.asarray(times, dtype=float)
        sample = trajectory.sample(t)
        p = self.params
        thrust_acc = sample.acc + np.array([0.0, 0.0, p.gravity_m_s2])
        # samples where the Euler angles are singular (free fall, horizontal thrust) fail the thrust or
        # tilt check anyway; the flatness map sees a hover there instead, and their thrust stays as it is
        singular = np.hypot(thrust_acc[:, 1], thrust_acc[:, 2]) < MIN_THRUST_ACC
        if np.any(singular):
            sample = _replace_rows(sample, singular)
        ref = self.flatness.reference(sample)
        norm = np.linalg.norm(thrust_acc, axis=1)
        tilt = np.degrees(np.arccos(np.clip(thrust_acc[:, 2] / np.where(singular, 1.0, norm), -1.0, 1.0)))
        tilt[singular] = 90.0  # no thrust direction: counted as tilted over
        return Evaluation(
            time_s=t,
            pos_m=sample.pos,
            speed_m_s=np.linalg.norm(sample.vel, axis=1),
            accel_m_s2=np.linalg.norm(sample.acc, axis=1),
            tilt_deg=tilt,
            thrust_n=p.mass_kg * norm,
            rotor_speed_rad_s=np.sign(ref.rotor_speed_sq) * np.sqrt(np.abs(ref.rotor_speed_sq)),
        )

    def check(self, trajectory: Trajectory, times: np.ndarray | None = None) -> FeasibilityReport:
        """Report on ``trajectory`` over [0, duration] (or at the given times)."""
        if times is None:
            times = check_times(trajectory.duration, self.limits.grid_s, getattr(trajectory, "breakpoints", None))
        t = times
        e = self.evaluate(trajectory, t)
        p = self.params
        w_max, f_full = p.omega_max_rad_s, 4.0 * p.f_max_n
        tilt, thrust, rotor = e.tilt_deg, e.thrust_n, e.rotor_speed_rad_s
        candidates = [
            ("tilt", tilt / self.limits.tilt_max_deg, tilt, self.limits.tilt_max_deg, None),
            ("thrust_high", 1 + (thrust - self.thrust_hi) / f_full, thrust, self.thrust_hi, None),
            ("thrust_low", 1 + (self.thrust_lo - thrust) / f_full, thrust, self.thrust_lo, None),
        ]
        for i in range(4):
            w = rotor[:, i]
            candidates.append(("rotor_speed_high", 1 + (w - self.rotor_hi) / w_max, w, self.rotor_hi, i + 1))
            candidates.append(("rotor_speed_low", 1 + (self.rotor_lo - w) / w_max, w, self.rotor_lo, i + 1))
        kind, u, value, limit, rotor_no = max(candidates, key=lambda c: float(np.max(c[1])))
        k = int(np.argmax(u))
        worst = Violation(kind, float(e.time_s[k]), float(value[k]), float(limit), float(u[k]), rotor_no)
        return FeasibilityReport(
            feasible=worst.utilization <= 1.0,
            worst=worst,
            duration_s=float(trajectory.duration),
            length_m=_simpson(e.speed_m_s, e.time_s),
            peak_speed_m_s=float(e.speed_m_s.max()),
            peak_accel_m_s2=float(e.accel_m_s2.max()),
            peak_tilt_deg=float(tilt.max()),
            rotor_speed_min_rad_s=float(rotor.min()),
            rotor_speed_max_rad_s=float(rotor.max()),
            thrust_min_n=float(thrust.min()),
            thrust_max_n=float(thrust.max()),
        )

    def feasible(self, trajectory: Trajectory, times: np.ndarray | None = None) -> bool:
        return self.check(trajectory, times).feasible


def _replace_rows(sample, rows: np.ndarray):
    """A copy of a stacked sample with a level hover's acceleration, jerk and snap at ``rows``."""
    acc, jerk, snap = sample.acc.copy(), sample.jerk.copy(), sample.snap.copy()
    acc[rows], jerk[rows], snap[rows] = 0.0, 0.0, 0.0
    return replace(sample, acc=acc, jerk=jerk, snap=snap)


def _simpson(y: np.ndarray, t: np.ndarray) -> float:
    """Integral of y over t by Simpson's rule (scipy's, which takes unequal steps)."""
    return float(scipy.integrate.simpson(y, x=t))
