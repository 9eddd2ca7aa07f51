import math

import numpy as np
import pytest

from flightstack.model.attitude import quat_from_euler, rotation_from_quat
from flightstack.model.flatness import FlatnessMap
from flightstack.params import VehicleParams
from flightstack.trajectory.analytic import Sinusoid
from sitl.environment import Environment
from sitl.openloop import fly_open_loop
from sitl.plant import DEFAULT_GRID, Plant

P = VehicleParams()


def test_hover_at_exact_hover_speed_holds_for_10_s():
    plant = Plant(P)
    wh = P.omega_hover_rad_s
    plant.reset(pos=(0.0, 0.0, 1.0), rotor_speed=[wh] * 4)
    for _ in range(10_000):
        plant.step([wh] * 4, 1000)
    assert plant.time_s == pytest.approx(10.0)
    assert np.linalg.norm(plant.pos - [0.0, 0.0, 1.0]) < 1e-3
    assert not plant.on_ground


def test_torque_free_body_conserves_momentum_and_energy():
    plant = Plant(P)
    J = P.inertia_kg_m2
    omega0 = np.array([2.0, -1.0, 4.0])  # about no principal axis: the body tumbles
    plant.reset(pos=(0.0, 0.0, 1000.0), quat=quat_from_euler(np.array([0.2, -0.3, 0.5])), body_rate=omega0)

    def momentum_energy():
        R, w = rotation_from_quat(plant.quat), plant.body_rate
        return R @ J @ w, 0.5 * w @ J @ w

    L0, E0 = momentum_energy()
    for _ in range(10_000):
        plant.step(np.zeros(4), 1000)
    L, E = momentum_energy()
    assert np.linalg.norm(L - L0) / np.linalg.norm(L0) < 1e-9
    assert abs(E - E0) / E0 < 1e-9
    assert plant.pos[2] == pytest.approx(1000.0 - 0.5 * P.gravity_m_s2 * 100.0, abs=1e-6)


def _aggressive_flight(grid, seconds=10.0):
    """10 s of the flatness rotor speeds of a >45 degree sinusoid at 250 Hz, open loop."""
    traj = Sinusoid(duration=seconds)
    fm = FlatnessMap(P)
    plant = Plant(P, grid=grid)
    r0 = fm.reference(traj.sample(0.0))
    plant.reset(r0.sample.pos, r0.sample.vel, quat_from_euler(r0.euler), r0.body_rate, r0.rotor_speed)
    for k in range(int(seconds * 250)):
        cmd = fm.reference(traj.sample(k * 0.004 + 0.002)).rotor_speed
        for _ in range(4):
            plant.step(cmd, 1000)
    return plant.pos, plant.x.copy()


def test_halving_the_physics_step_changes_the_final_position_by_less_than_a_micrometre():
    coarse, _ = _aggressive_flight(DEFAULT_GRID)
    fine, _ = _aggressive_flight(tuple(g / 2 for g in DEFAULT_GRID))
    assert np.linalg.norm(coarse - fine) < 1e-6


def test_open_loop_flatness_feed_stays_on_a_30_degree_trajectory():
    result = fly_open_loop(P, Sinusoid(), 3.0, rate_hz=250.0)
    summary = result.summary()
    assert summary["peak_tilt_deg"] > 30.0
    assert summary["max_error_m"] < 0.01


def test_open_loop_with_the_thesis_rate_map_leaves_the_trajectory():
    """docs/errata.md items 2-3 shown in flight: torques from eq. 1.4's W_n (and no gyroscopic term) miss."""
    right = fly_open_loop(P, Sinusoid(), 3.0).summary()["max_error_m"]
    wrong = fly_open_loop(P, Sinusoid(), 3.0, flatness=FlatnessMap(P, torque_model="thesis")).summary()["max_error_m"]
    assert right < 0.01 < wrong


def test_rests_on_the_ground_without_sinking_and_lifts_off_above_weight():
    plant = Plant(P)
    wh = P.omega_hover_rad_s
    plant.reset(rotor_speed=[0.99 * wh] * 4)
    for _ in range(3000):
        plant.step([0.99 * wh] * 4, 1000)
        assert plant.pos[2] == 0.0 and plant.on_ground
    plant.step([1.01 * wh] * 4, 1000)
    for _ in range(1000):
        plant.step([1.01 * wh] * 4, 1000)
    assert not plant.on_ground and plant.pos[2] > 0.01


def test_drop_lands_without_bounce():
    plant = Plant(P)
    plant.reset(pos=(1.0, 2.0, 1.0), quat=quat_from_euler(np.array([0.1, 0.0, 0.8])))
    heights = []
    for _ in range(2000):
        plant.step(np.zeros(4), 1000)
        heights.append(plant.pos[2])
    landed = heights.index(0.0)
    assert all(h == 0.0 for h in heights[landed:]) and min(heights) >= 0.0
    assert plant.on_ground and np.allclose(plant.vel, 0.0)
    assert plant.pos[:2] == pytest.approx([1.0, 2.0])
    # levelled on its legs, heading kept: the body x axis still points where it did, projected
    R = rotation_from_quat(plant.quat)
    assert R[:, 2] == pytest.approx([0.0, 0.0, 1.0])
    nose0 = rotation_from_quat(quat_from_euler(np.array([0.1, 0.0, 0.8])))[:, 0]
    assert math.atan2(R[1, 0], R[0, 0]) == pytest.approx(math.atan2(nose0[1], nose0[0]))


def test_impact_speed_is_reported():
    plant = Plant(P)
    plant.reset(pos=(0.0, 0.0, 1.0))
    speeds = []
    for _ in range(600):
        plant.step(np.zeros(4), 1000)
        if plant.last_impact_speed_m_s is not None:
            speeds.append(plant.last_impact_speed_m_s)
    assert speeds and speeds[0] == pytest.approx(math.sqrt(2 * P.gravity_m_s2 * 1.0), rel=0.01)


def test_bad_command_is_refused_and_state_kept():
    plant = Plant(P)
    plant.reset(pos=(0.0, 0.0, 5.0), rotor_speed=[100.0] * 4)
    before = plant.x.copy()
    for bad in ([np.nan, 0, 0, 0], [np.inf, 0, 0, 0], [1, 2, 3]):
        with pytest.raises(ValueError):
            plant.step(bad, 1000)
    assert np.array_equal(plant.x, before) and plant.time_usec == 0


def test_commands_are_clamped_to_the_rotor_range():
    plant = Plant(P)
    plant.reset(pos=(0.0, 0.0, 50.0))
    plant.step([-100.0, 1e4, 100.0, 100.0], 1000)
    assert np.array_equal(plant.rotor_cmd, [0.0, P.omega_max_rad_s, 100.0, 100.0])
    for _ in range(50):
        plant.step([-100.0, 1e4, 100.0, 100.0], 1000)
    assert plant.rotor_speed[0] == pytest.approx(0.0, abs=1e-6)
    assert plant.rotor_speed[1] == pytest.approx(P.omega_max_rad_s, rel=1e-6)


def test_constant_wind_force_and_drag():
    wind = (0.3, 0.0, 0.0)
    plant = Plant(P, Environment(wind_force_n=wind))
    wh = P.omega_hover_rad_s
    plant.reset(pos=(0.0, 0.0, 10.0), rotor_speed=[wh] * 4)
    for _ in range(1000):
        plant.step([wh] * 4, 1000)
    assert plant.pos[0] == pytest.approx(0.5 * 0.3 / P.mass_kg * 1.0, rel=1e-9)
    # with drag D, the wind-driven speed approaches F / D
    plant = Plant(P, Environment(wind_force_n=wind, drag_kg_s=(0.3, 0.3, 0.3)))
    plant.reset(pos=(0.0, 0.0, 10.0), rotor_speed=[wh] * 4)
    for _ in range(20_000):
        plant.step([wh] * 4, 1000)
    assert plant.vel[0] == pytest.approx(1.0, rel=1e-3)


def test_gusts_are_seeded():
    def run(seed):
        plant = Plant(P, Environment(gust_std_n=0.2, gust_time_constant_s=0.5), rng=np.random.default_rng(seed))
        plant.reset(pos=(0.0, 0.0, 10.0), rotor_speed=[P.omega_hover_rad_s] * 4)
        for _ in range(2000):
            plant.step([P.omega_hover_rad_s] * 4, 1000)
        return plant.pos

    assert np.array_equal(run(3), run(3))
    assert not np.allclose(run(3), run(4))
    assert np.linalg.norm(run(3) - [0, 0, 10]) > 1e-3


def test_bad_environment_is_refused():
    with pytest.raises(ValueError, match="drag"):
        Environment(drag_kg_s=(-1.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="wind_force_n"):
        Environment(wind_force_n=(math.nan, 0.0, 0.0))


def test_slower_rotors_follow_the_same_transient_stretched_in_time():
    """``rotor_time`` s: J_act s and k_c / s divide the motor's w' by s at every speed, so the rotor speed after a
    command step at time s t equals the nominal one at t (the time-scaled solution of the same equation)."""
    s = 3.0
    nominal, slow = Plant(P), Plant(P.scaled(rotor_time=s))
    start = [0.5 * P.omega_hover_rad_s] * 4
    for plant in (nominal, slow):
        plant.reset(pos=(0.0, 0.0, 50.0), rotor_speed=start)
    cmd = np.full(4, 0.9 * P.omega_max_rad_s)  # a large step: the torque saturates at first
    for _ in range(5):
        nominal.step(cmd, 100)
        for _ in range(3):
            slow.step(cmd, 100)
        assert slow.rotor_speed == pytest.approx(nominal.rotor_speed, rel=1e-9)
    assert nominal.rotor_speed[0] > 0.8 * P.omega_max_rad_s  # the transient was under way
