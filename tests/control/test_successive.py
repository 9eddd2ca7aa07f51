"""Successive input/output linearization (thesis 2.1): designs, feedforward, closed loop."""

import numpy as np
import pytest

from flightstack.control.successive import SuccessiveLinearization, inner_gain_rule
from flightstack.messages import State
from flightstack.model.flatness import FlatnessMap
from flightstack.params import VehicleParams
from flightstack.trajectory.analytic import Sinusoid
from sitl.batch import run_closed_loop
from sitl.sensors import SensorNoise

P = VehicleParams()
CTRL = SuccessiveLinearization(P, 250.0)


def test_discrete_closed_loops_are_stable_and_the_inner_is_faster():
    assert CTRL.outer.spectral_radius < 1 and CTRL.inner.spectral_radius < 1
    # continuous-time equivalents log(z) / dt: the inner loop's slowest pole is faster than the outer's
    slowest = lambda d: np.min(np.abs(np.log(d.poles) * 250.0))
    assert slowest(CTRL.inner) > 3 * slowest(CTRL.outer)


def test_the_printed_inner_gain_rule_would_make_the_inner_loop_the_slow_one():
    """(2.15) as printed sets k1 = sqrt(k2 / 2): s^2 + k2 s + k1 then has a pole near -k1 / k2."""
    k2 = inner_gain_rule(CTRL.outer.K, 0.2)[0, 1]
    printed = np.roots([1.0, k2, np.sqrt(k2 / 2)])
    used = np.roots([1.0, k2, k2**2 / 2])
    outer = np.roots([1.0, CTRL.outer.K[0, 1], CTRL.outer.K[0, 0]])
    assert np.min(np.abs(printed.real)) < 0.2 < np.min(np.abs(outer.real))  # slower than the outer loop
    assert np.allclose(np.abs(used.real), k2 / 2) and np.allclose(np.abs(used.imag), k2 / 2)  # zeta = 1/sqrt(2)


@pytest.mark.parametrize("t", [0.3, 1.1, 2.2])
def test_on_the_reference_it_commands_the_reference_wrench(t):
    ref = FlatnessMap(P).reference(Sinusoid().sample(t))
    s = ref.sample
    state = State(0, s.pos, s.vel, ref.euler, ref.euler_rate, ref.body_rate)
    thrust, torque = CTRL.control(state, ref)
    assert thrust == pytest.approx(ref.thrust, rel=1e-12)
    assert np.allclose(torque, ref.torque, atol=1e-12)


@pytest.mark.parametrize("name", ["spiral4", "linear63_40"])
def test_tracks_to_a_centimetre_without_noise_and_to_five_with_it(flights, name):
    clean = run_closed_loop("successive", flights[name], P, noise=SensorNoise.off()).summary()
    noisy = run_closed_loop("successive", flights[name], P, seed=1).summary()
    assert clean["completed"] and noisy["completed"]
    assert clean["rmse_m"] <= 0.01 and noisy["rmse_m"] <= 0.05


def test_delay_compensation_lowers_the_error_at_6_m_s(flights):
    on = run_closed_loop("successive", flights["spiral6"], P, delay_compensation=True).summary()
    off = run_closed_loop("successive", flights["spiral6"], P, delay_compensation=False).summary()
    assert on["completed"] and off["completed"] and on["rmse_m"] < off["rmse_m"]


def test_with_50_percent_more_mass_and_inertia_it_completes_with_an_altitude_offset(flights):
    """Thesis 4.1.3 and docs/errata.md item 9: no integral action, so the extra weight leaves z low at the end."""
    r = run_closed_loop("successive", flights["spiral4"], P, mass_scale=1.5, inertia_scale=1.5,
                        noise=SensorNoise.off())
    s = r.summary()
    assert s["completed"]
    dz = r.pos_m[-1, 2] - r.ref_pos_m[-1, 2]
    assert dz < -0.05 and abs(r.pos_m[-1, 0] - r.ref_pos_m[-1, 0]) < 0.01  # low, but on x and y
