"""Planners against the feasibility limits: searches find the boundary, requests get verdicts."""

from dataclasses import dataclass

import numpy as np
import pytest

from flightstack.mission.scenarios import load_scenario
from flightstack.params import VehicleParams
from flightstack.trajectory import planning
from flightstack.trajectory.feasibility import FeasibilityChecker, Limits
from flightstack.trajectory.planning import InfeasibleRequest, plan

P = VehicleParams()
CHECK = FeasibilityChecker(P)
LINEAR63 = load_scenario("linear63")[1].positions
SHORT = np.array([[0, 0, 1], [4, 0, 1.5], [5, 3, 2], [2, 5, 1.5]], float)


@pytest.fixture(scope="module")
def linear63_plans():
    return {name: plan(name, LINEAR63, P) for name in ("linear", "minsnap")}


def test_linear_flies_the_time_asked_and_reproduces_the_thesis_peak_speeds():
    for total, thesis_peak in ((25.0, 8.29), (40.0, 5.18)):
        result = plan("linear", LINEAR63, P, time_s=total)
        assert result.trajectory.duration == pytest.approx(total, rel=1e-12)
        t = np.linspace(0, total, 200_001)
        peak = np.linalg.norm(result.trajectory.sample(t).vel, axis=1).max()
        assert round(peak, 2) == thesis_peak and result.report.feasible


def test_linear_refuses_a_time_too_short_and_names_the_shortest(linear63_plans):
    shortest = linear63_plans["linear"].shortest_time_s
    with pytest.raises(InfeasibleRequest, match=f"shortest feasible time is {shortest:.2f} s") as info:
        plan("linear", LINEAR63, P, time_s=0.8 * shortest)
    assert info.value.shortest_time_s == shortest and not info.value.report.feasible
    assert info.value.report.worst.describe() in str(info.value)  # the limit is named, with where and how much
    assert plan("linear", LINEAR63, P, time_s=shortest).report.feasible  # what it says can be flown
    assert linear63_plans["linear"].trajectory.duration == pytest.approx(shortest)  # the default plan is it
    with pytest.raises(InfeasibleRequest):  # and 0.01 s less is not feasible
        plan("linear", LINEAR63, P, time_s=shortest - 0.01)


def test_minimum_snap_flies_linear63_at_least_30_percent_faster(linear63_plans):
    linear, minsnap = linear63_plans["linear"], linear63_plans["minsnap"]
    assert linear.report.feasible and minsnap.report.feasible
    assert minsnap.report.duration_s <= 0.7 * linear.report.duration_s
    # it passes every waypoint, at the times its allocation gives
    traj = minsnap.trajectory
    assert np.allclose(traj.sample(traj.starts).pos, LINEAR63, atol=1e-9)


def test_minimum_snap_refuses_a_time_too_short(linear63_plans):
    shortest = linear63_plans["minsnap"].shortest_time_s
    with pytest.raises(InfeasibleRequest, match="too short"):
        plan("minsnap", LINEAR63, P, time_s=0.7 * shortest)
    slow = plan("minsnap", LINEAR63, P, time_s=2 * shortest)
    assert slow.trajectory.duration == pytest.approx(2 * shortest) and slow.report.feasible


def test_spline_finds_the_fastest_feasible_cruise_and_ramp():
    fast = plan("spline", SHORT, P)
    profile = fast.trajectory.profile
    assert fast.report.feasible and fast.trajectory.duration == pytest.approx(fast.shortest_time_s)
    assert fast.report.peak_speed_m_s == pytest.approx(profile.v_max, rel=1e-9)
    # 1 % faster is over the limit, and it says which
    over = plan("spline", SHORT, P, speed_m_s=profile.v_max * 1.01)
    assert not over.report.feasible and over.report.worst.utilization > 1.0
    assert over.report.worst.kind in ("tilt", "rotor_speed_high", "rotor_speed_low", "thrust_high", "thrust_low")
    # 0.01 s faster than the shortest is refused, naming the limit
    with pytest.raises(InfeasibleRequest, match="above the limit|below the limit"):
        plan("spline", SHORT, P, time_s=fast.shortest_time_s - 0.01)


def test_spline_at_a_fixed_speed_flies_it_and_gives_a_verdict():
    slow = plan("spline", SHORT, P, speed_m_s=1.0)
    assert slow.report.feasible and slow.report.peak_speed_m_s == pytest.approx(1.0, rel=1e-9)
    reckless = plan("spline", SHORT, P, speed_m_s=15.0)
    assert not reckless.report.feasible and reckless.report.peak_speed_m_s == pytest.approx(15.0, rel=1e-9)
    assert ("above the limit" in reckless.report.worst.describe()
            or "below the limit" in reckless.report.worst.describe())


def test_spline_at_a_fixed_time():
    fastest = plan("spline", SHORT, P)
    asked = 1.5 * fastest.shortest_time_s
    timed = plan("spline", SHORT, P, time_s=asked)
    assert timed.trajectory.duration == pytest.approx(asked, rel=1e-9) and timed.report.feasible
    assert timed.trajectory.profile.v_max < fastest.trajectory.profile.v_max
    with pytest.raises(InfeasibleRequest, match=f"shortest feasible time is {fastest.shortest_time_s:.2f} s"):
        plan("spline", SHORT, P, time_s=0.8 * fastest.shortest_time_s)


def test_the_thesis_cubic_is_offered():
    cubic = plan("spline", SHORT, P, cubic=True)
    assert cubic.trajectory.path.degree == 3 and cubic.report.feasible


def test_waypoint_yaws_are_flown():
    yaws = np.array([0.0, np.nan, 1.0, -0.5])
    result = plan("linear", SHORT, P, time_s=20.0, yaws_rad=yaws)
    psi = result.trajectory.sample(result.trajectory.starts).yaw
    assert np.allclose(psi, [0.0, 0.0, 1.0, -0.5])


@pytest.mark.parametrize("kwargs, match", [
    ({"planner": "bogus"}, "unknown planner"),
    ({"time_s": 5.0, "speed_m_s": 2.0}, "not both"),
    ({"time_s": -1.0}, "positive"),
    ({"speed_m_s": float("nan")}, "positive"),
])
def test_bad_requests_are_refused(kwargs, match):
    planner = kwargs.pop("planner", "linear")
    with pytest.raises(ValueError, match=match):
        plan(planner, SHORT, P, **kwargs)


def test_the_refusal_reports_the_trajectory_of_the_time_asked():
    fastest = plan("spline", SHORT, P)
    with pytest.raises(InfeasibleRequest) as info:
        plan("spline", SHORT, P, time_s=0.7 * fastest.shortest_time_s)
    assert info.value.report.duration_s == pytest.approx(0.7 * fastest.shortest_time_s)


@pytest.mark.parametrize("pts", [
    [[0, 0, 1], [10, 3, 2]],  # two waypoints: their straight line
    [[0, 0, 1], [0, 0, 6]],  # a vertical climb: any cruise speed is feasible, the ramps bound it
    [[0, 0, 1], [3, 0, 1], [6, 0, 1], [6.001, 0, 1]],  # collinear, with a 1 mm step
])
def test_straight_paths_plan_with_every_planner(pts):
    chord = float(np.linalg.norm(np.diff(np.asarray(pts, float), axis=0), axis=1).sum())
    for planner in ("spline", "linear", "minsnap"):
        result = plan(planner, pts, P)
        assert result.report.feasible, planner
        assert result.report.length_m == pytest.approx(chord, rel=1e-4), planner


def test_a_spline_that_turns_back_on_itself_is_refused_with_the_way_out():
    with pytest.raises(ValueError, match="turns back near waypoint"):
        plan("spline", [[0, 0, 1], [5, 0, 1], [0, 0, 1], [5, 0, 1]], P)
    assert plan("linear", [[0, 0, 1], [5, 0, 1], [0, 0, 1], [5, 0, 1]], P).report.feasible


@pytest.mark.parametrize("planner", ["linear", "minsnap"])
def test_tiny_and_mixed_segments_plan_and_check_honestly(planner):
    for pts in ([[0, 0, 1], [0.001, 0, 1], [0.002, 0.001, 1]],
                [[0, 0, 1], [30, 0, 1], [30.05, 0, 1], [30.05, 30, 1], [30.06, 30, 1]]):
        result = plan(planner, pts, P)
        fine = FeasibilityChecker(P, Limits(grid_s=1e-4)).check(result.trajectory)
        assert result.report.feasible
        assert fine.worst.utilization <= 1.0 + 2e-3  # what it reports holds on a grid 100 times finer


def test_a_flight_too_long_to_check_is_refused_clearly():
    with pytest.raises(ValueError, match="check samples"):
        plan("linear", LINEAR63, P, time_s=1e7)


# --- the searches against a brute-force scan (docs/errata.md item 15) ---------------------------

@dataclass
class Search:
    """One search of the spline planner: its feasibility check, its answer, the values it checked."""

    feasible: object
    answer: float
    checked: list


def _counting(feasible, checked: list):
    def counted(x: float) -> bool:
        checked.append(x)
        return feasible(x)
    return counted


@pytest.fixture(scope="module")
def spline_searches():
    """Plan SHORT with the spline planner, recording its v_max search (``_largest``, bracket and bisection)
    and its t_s search (the ``_bisect`` from t_s = L / v_max towards 0) with the very checks they use."""
    searches = {}
    real_largest, real_bisect = planning._largest, planning._bisect

    def largest(feasible, guess, *args, **kwargs):
        checked = []
        answer = real_largest(_counting(feasible, checked), guess, *args, **kwargs)
        searches["v_max"] = Search(feasible, answer, checked)
        return answer

    def bisect(ok, good, bad):
        checked = []
        answer = real_bisect(_counting(ok, checked), good, bad)
        if bad == 0.0:  # only the ramp-time search bisects towards 0
            searches["t_s"] = Search(ok, answer, checked)
        return answer

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(planning, "_largest", largest)
        mp.setattr(planning, "_bisect", bisect)
        plan("spline", SHORT, P)
    return searches


def _scan_boundary(feasible, grid: np.ndarray) -> tuple[float, float]:
    """(last, first): the grid's values either side of its one change of verdict, in grid order.

    The scan must see one change only (the monotone verdict the bisection relies on)."""
    verdicts = np.array([feasible(x) for x in grid])
    changes = np.flatnonzero(verdicts[1:] != verdicts[:-1])
    assert len(changes) == 1, f"the verdict changes {len(changes)} times along the scan"
    return float(grid[changes[0]]), float(grid[changes[0] + 1])


@pytest.mark.parametrize("name, grid", [
    ("v_max", np.arange(1, 301) * 0.025),  # cruise speeds 0.025 .. 7.5 m/s: feasible, then not
    ("t_s", np.arange(1, 151) * 0.02),  # ramp times 0.02 .. 3 s (up to about L / v_max): infeasible, then feasible
])
def test_the_bisection_finds_the_boundary_a_brute_force_scan_finds(spline_searches, name, grid):
    """Thesis 3.1.1 steps v_max (t_s) until a limit breaks; the planner bisects a bracket instead. Scanning
    the same check on a fixed grid finds the boundary between two grid values; the bisection's answer must
    pass the check and lie between the scan's last value on the answer's side minus the bisection's
    tolerance (REL_TOL of its feasible end) and the scan's first value on the other side, i.e. within one
    grid step, with a tenth of the scan's evaluations or fewer."""
    search = spline_searches[name]
    step = float(grid[1] - grid[0])
    tol = planning.REL_TOL * search.answer
    assert tol < step  # the grid is the coarser resolution
    before, after = _scan_boundary(search.feasible, grid)
    assert search.feasible(search.answer)
    if name == "v_max":  # feasible below the boundary
        assert search.feasible(before) and before - tol <= search.answer < after
    else:  # feasible above it
        assert search.feasible(after) and before < search.answer <= after + tol
    assert 10 * len(search.checked) <= len(grid)
