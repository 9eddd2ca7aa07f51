"""The feasibility check: which limit, where, and by how much."""

import math

import numpy as np
import pytest

from flightstack.messages import FlatSample
from flightstack.params import VehicleParams
from flightstack.trajectory.analytic import Sinusoid
from flightstack.trajectory.feasibility import MIN_SAMPLES_PER_PIECE, FeasibilityChecker, Limits, check_times
from flightstack.trajectory.piecewise_linear import PiecewiseLinear

P = VehicleParams()
CHECK = FeasibilityChecker(P)
LINE = [[0, 0, 1], [10, 0, 1]]


def test_a_slow_flight_is_feasible_and_reports_its_binding_limit():
    report = CHECK.check(PiecewiseLinear(LINE, 20.0))
    assert report.feasible and report.worst.utilization <= 1.0
    assert report.length_m == pytest.approx(10.0, rel=1e-6)
    assert report.duration_s == pytest.approx(20.0)
    # hover: every rotor near omega_hover
    assert report.rotor_speed_min_rad_s == pytest.approx(P.omega_hover_rad_s, rel=0.05)


def test_a_fast_level_flight_breaks_the_tilt_limit_where_it_accelerates_hardest():
    traj = PiecewiseLinear(LINE, 3.0)
    report = CHECK.check(traj)
    assert not report.feasible and report.worst.kind == "tilt"
    # level straight line: tilt = atan(|a| / g), largest at 2 t_a / 3 or its mirror (docs/errata.md item 13)
    peak_acc = 512 / 405 * traj.a_max
    assert report.peak_tilt_deg == pytest.approx(math.degrees(math.atan(peak_acc / P.gravity_m_s2)), rel=1e-3)
    t_a = traj.duration / 2
    assert min(abs(report.worst.time_s - 2 * t_a / 3), abs(report.worst.time_s - (2 * t_a - 2 * t_a / 3))) < 0.02
    assert "tilt" in report.worst.describe() and "above the limit 45 deg" in report.worst.describe()


def test_a_fast_climb_saturates_rotors_or_thrust_and_a_fast_descent_starves_them():
    # first halves only: speeding up (upwards, then downwards); slowing down would flip the other way
    climb = PiecewiseLinear([[0, 0, 1], [0, 0, 6]], 2.3)
    first_half = np.linspace(0, climb.duration / 2, 201)
    report = CHECK.check(climb, first_half)
    assert not report.feasible and report.worst.kind in ("rotor_speed_high", "thrust_high")
    assert report.thrust_max_n > CHECK.thrust_hi
    descent = CHECK.check(PiecewiseLinear([[0, 0, 6], [0, 0, 1]], 2.3), first_half)
    assert not descent.feasible and descent.worst.kind in ("rotor_speed_low", "thrust_low")
    assert descent.rotor_speed_min_rad_s < CHECK.rotor_lo


class FreeFall:
    duration = 1.0

    def sample(self, t):
        t = np.atleast_1d(t)
        z = np.zeros((len(t), 3))
        acc = z + [0.0, 0.0, -P.gravity_m_s2]
        pos = z + [0.0, 0.0, 10.0]
        pos[:, 2] -= 0.5 * P.gravity_m_s2 * t**2
        vel = z.copy()
        vel[:, 2] = -P.gravity_m_s2 * t
        return FlatSample(t, pos, vel, acc, z, z, 0 * t, 0 * t, 0 * t)


def test_free_fall_is_a_violation_not_a_crash():
    report = CHECK.check(FreeFall())  # no thrust at all: the Euler angles are singular at every sample
    assert not report.feasible and report.thrust_max_n == pytest.approx(0.0, abs=1e-12)
    assert report.worst.kind in ("rotor_speed_low", "thrust_low", "tilt")


def test_tighter_limits_are_harder_to_meet():
    traj = Sinusoid(amplitude_m=(1.0, 0.5, 0.2), duration=3.0)
    loose = FeasibilityChecker(P, Limits(tilt_max_deg=60.0, rotor_margin=0.0)).check(traj)
    tight = FeasibilityChecker(P, Limits(tilt_max_deg=10.0, rotor_margin=0.3)).check(traj)
    assert loose.worst.utilization < tight.worst.utilization
    assert not tight.feasible


def test_the_rotor_band_has_the_margin_at_both_ends():
    c = FeasibilityChecker(P, Limits(rotor_margin=0.1, rotor_speed_min_rad_s=20.0))
    assert c.rotor_hi == pytest.approx(0.9 * P.omega_max_rad_s)
    assert c.rotor_lo == pytest.approx(20.0 + 0.1 * P.omega_max_rad_s)
    assert c.thrust_hi == pytest.approx(4 * P.thrust_coeff_n_s2 * c.rotor_hi**2)


@pytest.mark.parametrize("kwargs", [{"tilt_max_deg": 0.0}, {"tilt_max_deg": 95.0}, {"rotor_margin": 0.6},
                                    {"rotor_speed_min_rad_s": -1.0}, {"grid_s": 0.0}])
def test_bad_limits_are_refused(kwargs):
    with pytest.raises(ValueError):
        Limits(**kwargs)


def test_check_grid_includes_both_ends_and_samples_every_piece():
    t = check_times(3.07, 0.01)
    assert t[0] == 0.0 and t[-1] == 3.07 and np.diff(t).max() <= 0.01 + 1e-12
    t = check_times(10.0, 0.01, breakpoints=[2.0, 2.05, 7.0])
    assert np.sum((t >= 2.0) & (t < 2.05)) >= MIN_SAMPLES_PER_PIECE
    assert {2.0, 2.05, 7.0} <= set(t.tolist()) and np.all(np.diff(t) > 0)
    with pytest.raises(ValueError, match="allowed"):
        check_times(1e7, 0.01)


def test_a_short_segment_between_long_ones_is_not_stepped_over():
    """A 5 cm hop flown in a fraction of a second among long segments: caught at its own scale."""
    traj = PiecewiseLinear([[0, 0, 1], [10, 0, 1], [10.05, 0, 1], [20, 0, 1]], 6.0)
    assert traj.segment_times[1] < 0.25  # 25 samples of a 10 ms grid
    coarse_grid = np.linspace(0, traj.duration, int(traj.duration / 0.01) + 1)
    own = CHECK.check(traj)
    fine = CHECK.check(traj, np.linspace(0, traj.duration, 400_001))
    assert own.worst.utilization == pytest.approx(fine.worst.utilization, rel=1e-3)
    assert CHECK.check(traj, coarse_grid).worst.utilization < own.worst.utilization


def test_a_rotor_that_would_spin_backwards_shows_how_far():
    """Fast yaw swings at hover: the yaw torque asks two rotors for omega^2 < 0, worse the faster."""
    reports = [CHECK.check(Sinusoid(amplitude_m=(0, 0, 0), yaw_amplitude_rad=1.0, yaw_frequency_hz=f))
               for f in (1.0, 2.0)]
    assert all(r.worst.kind == "rotor_speed_low" and r.rotor_speed_min_rad_s < 0 for r in reports)
    assert reports[1].worst.utilization > reports[0].worst.utilization > 1.1  # no longer capped at 1 + margin
