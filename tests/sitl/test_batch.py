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
