"""The in-process closed loop: timing, metrics and the loss of control."""

import numpy as np
import pytest

from flightstack.params import VehicleParams
from flightstack.trajectory.piecewise_linear import PiecewiseLinear
from sitl.batch import run_closed_loop
from sitl.sensors import SensorNoise

P = VehicleParams()
HOP = PiecewiseLinear([[0, 0, 2], [2, 1, 2.5]], 3.0)


def test_a_short_hop_is_flown_and_measured():
    r = run_closed_loop("successive", HOP, P, noise=SensorNoise.off(), settle_s=1.0)
    s = r.summary()
    assert s["completed"] and s["rmse_m"] < 0.005 and s["final_error_m"] < 0.002
    # ticks every 4 ms from 0 through the trajectory and the settling time
    assert np.allclose(np.diff(r.time_s), 0.004) and r.time_s[-1] == pytest.approx(4.0, abs=0.005)
    assert np.allclose(r.pos_m[0], [0, 0, 2]) and 0.0 <= s["saturation_fraction"] < 0.01
    assert np.all(r.step_us > 0)


def test_the_same_seed_gives_the_same_flight_and_another_seed_another():
    a, b = (run_closed_loop("successive", HOP, P, seed=3, settle_s=0.5) for _ in range(2))
    c = run_closed_loop("successive", HOP, P, seed=4, settle_s=0.5)
    assert np.array_equal(a.pos_m, b.pos_m) and not np.array_equal(a.pos_m, c.pos_m)


def test_a_vehicle_too_heavy_to_fly_counts_as_lost_not_as_a_crash_of_the_program():
    r = run_closed_loop("successive", HOP, P, mass_scale=3.0, noise=SensorNoise.off(), settle_s=1.0)
    s = r.summary()
    assert not s["completed"] and ("ground" in s["reason"] or "error beyond" in s["reason"])


@pytest.mark.parametrize("delay", [0, 1, 2, 3])
def test_a_computation_delay_of_d_samples_holds_each_command_d_periods_later(delay):
    """Noise off: the command computed from the sample at t_k acts over [t_{k+d}, t_{k+d+1}]; until the first one
    does, the actuators hold the hover trim. The first command comes from the first sample, the same whatever the
    delay: without delay it acts at once, with d it is the one held from the d-th period on."""
    r = run_closed_loop("geometric", HOP, P, noise=SensorNoise.off(), delay_samples=delay, settle_s=0.5)
    first = run_closed_loop("geometric", HOP, P, noise=SensorNoise.off(), delay_samples=0, settle_s=0.5)
    assert r.completed
    held = r.rotor_cmd_rad_s
    assert np.all(held[:delay] == P.omega_hover_rad_s)
    assert np.array_equal(held[delay], first.rotor_cmd_rad_s[0])
    assert not np.allclose(held[delay], P.omega_hover_rad_s, rtol=0, atol=1e-9)
    assert r.summary()["rmse_m"] < 0.001


def test_a_delay_beyond_the_one_sample_compensated_costs_accuracy():
    """The compensation predicts over one sample: it pays at the one-sample delay, and a second sample it does not
    predict over costs accuracy (noise off: 0.10 mm at one sample, 0.30 mm at two, here)."""
    rmse = {(d, c): run_closed_loop("successive", HOP, P, noise=SensorNoise.off(), delay_samples=d,
                                    delay_compensation=c, settle_s=0.5).summary()["rmse_m"]
            for d in (1, 2) for c in (True, False)}
    assert rmse[1, True] < rmse[1, False] / 10
    assert 2 * rmse[1, True] < rmse[2, True] < rmse[1, False]


def test_a_bad_delay_is_refused():
    with pytest.raises(ValueError, match="delay_samples"):
        run_closed_loop("geometric", HOP, P, delay_samples=-1)


def test_the_world_hands_its_plant_the_wind_and_the_scaled_truth():
    from sitl.environment import Environment
    from sitl.world import World

    world = World(P, (0.0, 0.0, 5.0), env=Environment(wind_force_n=(0.5, -0.2, 0.0)), mass_scale=1.25,
                  thrust_scale=1.25)
    # the rotors start at the true hover speed: thrust carries the heavier plant, the wind alone accelerates it
    assert world.plant.acceleration() == pytest.approx([0.5 / (1.25 * P.mass_kg), -0.2 / (1.25 * P.mass_kg), 0.0],
                                                       abs=1e-9)
    assert world.truth.omega_hover_rad_s == pytest.approx(P.omega_hover_rad_s, rel=1e-12)
