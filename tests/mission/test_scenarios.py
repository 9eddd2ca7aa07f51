"""The named scenarios: geometry, package data, and committed files equal to a fresh generation."""

from __future__ import annotations

import importlib.resources
import tomllib
from pathlib import Path

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from flightstack.mission import scenarios
from flightstack.mission.scenarios import (
    LINEAR63_LENGTH_M,
    LINEAR63_WAYPOINTS,
    SCENARIOS,
    Scenario,
    load_scenario,
    scenario_positions,
    spiral_waypoints,
)

DATA = importlib.resources.files("flightstack") / "data" / "scenarios"


def turn_angles_deg(p: np.ndarray) -> np.ndarray:
    d = np.diff(p, axis=0)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return np.degrees(np.arccos(np.clip(np.sum(d[:-1] * d[1:], axis=1), -1.0, 1.0)))


# --- spiral -------------------------------------------------------------------------------------------------------

def test_spiral_geometry():
    _, wps = load_scenario("spiral")
    p = wps.positions
    assert len(p) == 129 and wps.source == "spiral"
    np.testing.assert_allclose(np.hypot(p[:, 0], p[:, 1]), 4.0, atol=1e-6)          # radius, centred on z
    np.testing.assert_allclose(p[0], [4.0, 0.0, 1.0], atol=1e-12)                   # start
    np.testing.assert_allclose(p[-1], [4.0, 0.0, 9.0], atol=1e-6)                   # 8 turns, 1 m each
    np.testing.assert_allclose(p[16:, 2] - p[:-16, 2], 1.0, atol=1e-12)             # rise per turn
    np.testing.assert_allclose(np.diff(p[:, 2]), 1.0 / 16, atol=1e-12)              # steady climb
    angle = np.unwrap(np.arctan2(p[:, 1], p[:, 0]))
    np.testing.assert_allclose(np.diff(angle), 2 * np.pi / 16, atol=1e-6)          # counter-clockwise
    assert angle[-1] - angle[0] == pytest.approx(8 * 2 * np.pi, abs=1e-6)           # 8 turns
    assert np.all(p[:, 2] >= 1.0)
    assert np.all(np.isnan(wps.yaws))


def test_a_spline_through_the_spiral_approximates_the_helix():
    p = load_scenario("spiral")[1].positions
    k = np.arange(len(p))
    spline = CubicSpline(k, p, bc_type="not-a-knot")
    s = np.linspace(0.0, len(p) - 1, 20 * len(p))
    q = spline(s)
    radial = np.abs(np.hypot(q[:, 0], q[:, 1]) - 4.0)
    inner = (s > 16) & (s < len(p) - 17)  # away from the end conditions
    assert np.max(radial[inner]) < 5e-4 and np.max(radial) < 5e-3
    assert np.max(np.abs(q[:, 2] - (1.0 + s / 16))) < 1e-6


def test_spiral_waypoints_function():
    p = spiral_waypoints(radius=2.0, rise_per_turn=0.5, turns=3, per_turn=8, start_z=2.0)
    assert p.shape == (25, 3)
    np.testing.assert_allclose(p[[0, 8, 24]], [[2, 0, 2], [2, 0, 2.5], [2, 0, 3.5]], atol=1e-12)
    np.testing.assert_allclose(p[2], [0, 2, 2.125], atol=1e-12)  # a quarter turn: north, counter-clockwise
    with pytest.raises(ValueError):
        spiral_waypoints(radius=0.0, rise_per_turn=1.0, turns=1, per_turn=8, start_z=1.0)


# --- linear63 -----------------------------------------------------------------------------------------------------

def test_linear63_geometry():
    _, wps = load_scenario("linear63")
    p = wps.positions
    np.testing.assert_array_equal(p, np.array(LINEAR63_WAYPOINTS))
    assert len(p) == 7
    length = np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1))
    assert abs(length - LINEAR63_LENGTH_M) < 5e-3 and round(length, 2) == 63.41
    assert np.all(p[:, 2] >= 1.0)
    assert np.all(np.ptp(p, axis=0) <= 23.0)
    np.testing.assert_array_equal(np.round(p, 2), p)  # 1 cm grid
    dz = np.diff(p[:, 2])
    assert np.any(dz > 0.5) and np.any(dz < -0.5)    # climbs and descents
    turns = turn_angles_deg(p)
    assert turns.min() < 45.0 and turns.max() > 120.0  # shallow and sharp turns
    assert len(np.unique(np.round(turns))) == len(turns)  # all different


# --- the registry and the files -----------------------------------------------------------------------------------

def test_scenario_defaults():
    spiral, linear = SCENARIOS["spiral"], SCENARIOS["linear63"]
    assert isinstance(spiral, Scenario)
    assert (spiral.planner, spiral.speed_m_s, spiral.time_s) == ("spline", 4.0, None)
    assert (linear.planner, linear.speed_m_s, linear.time_s) == ("linear", None, 25.0)
    assert all(name == sc.name and sc.filename == f"{name}.waypoints" for name, sc in SCENARIOS.items())


def test_scenarios_are_read_only():
    with pytest.raises(TypeError):
        SCENARIOS["new"] = SCENARIOS["spiral"]  # type: ignore[index]


def test_unknown_scenario_lists_the_known_names():
    with pytest.raises(ValueError, match="unknown scenario 'helix'.*linear63, spiral"):
        load_scenario("helix")
    with pytest.raises(ValueError, match="linear63"):
        scenario_positions("helix")


def test_package_data_is_found_through_importlib_resources():
    for sc in SCENARIOS.values():
        ref = DATA / sc.filename
        assert ref.is_file()
        assert ref.read_text(encoding="utf-8").startswith("QGC WPL 110\n")
        frames = {line.split("\t")[2] for line in ref.read_text(encoding="utf-8").splitlines()[1:]}
        assert frames == {"4"}  # MAV_FRAME_LOCAL_ENU


def test_committed_files_equal_a_fresh_generation(tmp_path, capsys):
    assert scenarios.main(["--write", str(tmp_path / "out")]) == 0
    written = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert written == sorted(sc.filename for sc in SCENARIOS.values())
    assert capsys.readouterr().out.count(".waypoints") == len(SCENARIOS)
    for name in written:
        assert (tmp_path / "out" / name).read_bytes() == (DATA / name).read_bytes(), name


def test_pyproject_ships_the_scenario_files():
    pyproject = Path(__file__).resolve().parents[2] / "pyproject.toml"
    data = tomllib.loads(pyproject.read_text(encoding="utf-8"))
    assert "data/scenarios/*.waypoints" in data["tool"]["setuptools"]["package-data"]["flightstack"]
